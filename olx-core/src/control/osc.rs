//! Operational-space control (OSC) of an arm's end effector, closed form and as a Clarabel QP.
//!
//! Task: the end-effector site tracks a target pose. The desired task acceleration is, per
//! axis of `[position xyz, orientation xyz]` (world frame),
//!
//! ```text
//! a = a_ff + kp ∘ e + kv ∘ (v_des − J q̇) − J̇ q̇        (m/s², rad/s²)
//! ```
//!
//! with `e` the [`pose_error`] (m, rad) and FurnitureBench's gains by default
//! (`kp = [90, 90, 90, 70, 60, 80]`, `kv = 2√kp`). A joint-space posture acceleration
//! `q̈₀ = kp_null (q_ref − q) − kv_null q̇` (FurnitureBench: 10 and 2√10) fills the nullspace.
//!
//! **Closed form** ([`Osc::closed_form`]): with `Λ = (J M⁻¹ Jᵀ)⁻¹` and `J̄ = M⁻¹ Jᵀ Λ`,
//!
//! ```text
//! q̈ = q̈₀ + J̄ (a − J q̈₀),     τ = M q̈ + h = Jᵀ Λ a + (I − Jᵀ J̄ᵀ) M q̈₀ + h
//! ```
//!
//! (`h` = MuJoCo's `qfrc_bias`), the usual OSC with dynamically consistent nullspace; `q̈` is the
//! M-weighted least change from `q̈₀` that achieves `J q̈ = a`.
//!
//! **QP** ([`Osc::solve_qp`]): decision variables `q̈` (N), cost
//!
//! ```text
//! w ‖J q̈ − a′‖²_Λ + ‖q̈ − q̈₀‖²_M,      a′ = a + (a − J q̈₀)/w
//! ```
//!
//! subject to the torque limits `τ_min ≤ M q̈ + h ≤ τ_max` and joint-limit avoidance over a
//! horizon `T`: `q + q̇ T + ½ q̈ T² ∈ [q_min + margin, q_max − margin]` and
//! `|q̇ + q̈ T| ≤ q̇_max`. The M-weighted posture term is the nullspace task and keeps the QP
//! strictly convex (the regularizer). With the Λ weight the unconstrained minimizer is
//! `q̈₀ + w/(1+w) J̄ (a′ − J q̈₀)`; the shift from `a` to `a′` makes it **exactly** the closed
//! form, so the two agree whenever no limit binds, and `w` (default 100) only sets how task
//! error trades against posture once limits bind. If the joint-limit rows conflict with the
//! torque limits (the arm is already past a margin too fast to stop), the QP is solved again
//! with the torque limits only and the command says so ([`OscPath::Qp`]).
//!
//! **Fast path** ([`Osc::compute`]): the closed form first (a 7×7 and a 6×6 Cholesky); the QP
//! only when that command would violate a torque or joint-limit bound. When nothing binds the
//! QP's answer is the closed form, so this changes the cost, not the command (to the QP's
//! tolerance). `examples/bench_osc.rs` measures both.

use nalgebra::{SMatrix, SVector, Vector6};

use super::arm::{ArmLimits, ArmState};
use super::error::{check_finite, ControlError, Result};
use super::pose::{pose_error, Pose};
use super::qp::{self, QpFailure, QpSettings};

/// Gains and limit handling of the [`Osc`]. `Default` is FurnitureBench's OSC.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct OscConfig {
    /// Task stiffness per axis `[x, y, z, rx, ry, rz]` (1/s²: m/s² per m, rad/s² per rad).
    pub kp: [f64; 6],
    /// Task damping per axis (1/s).
    pub kv: [f64; 6],
    /// Nullspace posture stiffness (1/s²).
    pub null_kp: f64,
    /// Nullspace posture damping (1/s).
    pub null_kv: f64,
    /// Weight `w` of the task term against the M-weighted posture term in the QP (> 0).
    pub task_weight: f64,
    /// Horizon `T` (s) of the joint position and speed limits.
    pub limit_horizon: f64,
    /// Distance (rad) kept from each joint limit.
    pub limit_margin: f64,
    /// Solve the closed form first and the QP only when a limit would bind.
    pub fast_path: bool,
    /// Clarabel settings.
    pub qp: QpSettings,
}

impl Default for OscConfig {
    fn default() -> Self {
        let kp = [90.0, 90.0, 90.0, 70.0, 60.0, 80.0];
        OscConfig {
            kp,
            kv: kp.map(|k: f64| 2.0 * k.sqrt()),
            null_kp: 10.0,
            null_kv: 2.0 * 10f64.sqrt(),
            task_weight: 100.0,
            limit_horizon: 0.05,
            limit_margin: 0.05,
            fast_path: true,
            qp: QpSettings::default(),
        }
    }
}

impl OscConfig {
    /// Errors with [`ControlError::InvalidConfig`] for negative or non-finite gains, a
    /// non-positive task weight or horizon, or a negative margin.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String, value: f64, why: &str| {
            Err(ControlError::InvalidConfig {
                what,
                value,
                why: why.into(),
            })
        };
        for (name, gains) in [("kp", &self.kp), ("kv", &self.kv)] {
            for (i, &g) in gains.iter().enumerate() {
                if !(g >= 0.0 && g.is_finite()) {
                    return bad(format!("{name}[{i}]"), g, "gains must be finite and >= 0");
                }
            }
        }
        for (name, g) in [("null_kp", self.null_kp), ("null_kv", self.null_kv)] {
            if !(g >= 0.0 && g.is_finite()) {
                return bad(name.into(), g, "gains must be finite and >= 0");
            }
        }
        if !(self.task_weight > 0.0 && self.task_weight.is_finite()) {
            return bad("task_weight".into(), self.task_weight, "must be > 0");
        }
        if !(self.limit_horizon > 0.0 && self.limit_horizon.is_finite()) {
            return bad("limit_horizon".into(), self.limit_horizon, "must be > 0 s");
        }
        if !(self.limit_margin >= 0.0 && self.limit_margin.is_finite()) {
            return bad("limit_margin".into(), self.limit_margin, "must be >= 0 rad");
        }
        self.qp.validate()
    }
}

/// What the end effector should do: reach `pose`, moving with `twist` and feed-forward
/// acceleration `accel` there (both `[linear; angular]`, world frame; zero to hold a pose).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OscTarget {
    /// Target pose of the end-effector site (world frame).
    pub pose: Pose,
    /// Desired twist (m/s, rad/s, world frame).
    pub twist: [f64; 6],
    /// Feed-forward task acceleration (m/s², rad/s², world frame).
    pub accel: [f64; 6],
}

impl OscTarget {
    /// Hold `pose` (zero desired twist and acceleration).
    pub fn hold(pose: Pose) -> OscTarget {
        OscTarget {
            pose,
            twist: [0.0; 6],
            accel: [0.0; 6],
        }
    }
}

/// How an [`OscCommand`] was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OscPath {
    /// The closed form, no limit binding.
    ClosedForm,
    /// The Clarabel QP.
    Qp {
        /// Interior-point iterations.
        iterations: u32,
        /// The joint-limit rows were dropped because they conflicted with the torque limits.
        joint_limits_relaxed: bool,
    },
}

/// Joint torques from the OSC and the accelerations they are meant to produce.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OscCommand<const N: usize> {
    /// Joint torques for the arm's motors (N·m), within the torque limits.
    pub tau: [f64; N],
    /// Joint accelerations `q̈` (rad/s²) with `τ = M q̈ + h`.
    pub qacc: [f64; N],
    /// Desired task acceleration `a` (m/s², rad/s², world frame).
    pub task_accel: [f64; 6],
    /// Closed form or QP.
    pub path: OscPath,
}

/// Joint acceleration bounds (rad/s²) from the joint position and speed limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelBounds<const N: usize> {
    /// Lower bounds.
    pub lower: [f64; N],
    /// Upper bounds.
    pub upper: [f64; N],
}

/// The quantities both forms share.
struct Terms<const N: usize> {
    a: Vector6<f64>,
    lambda: SMatrix<f64, 6, 6>,
    jbar: SMatrix<f64, N, 6>,
    qacc0: SVector<f64, N>,
}

/// Operational-space controller of an `N`-joint arm (see the module doc for the math).
#[derive(Debug, Clone)]
pub struct Osc<const N: usize> {
    config: OscConfig,
    limits: ArmLimits<N>,
    posture: SVector<f64, N>,
}

impl<const N: usize> Osc<N> {
    /// A controller with the arm's limits and a nullspace reference posture (rad).
    ///
    /// Errors: [`ControlError::InvalidConfig`] from [`OscConfig::validate`], or when a joint's
    /// range is narrower than twice the margin or a torque range is empty;
    /// [`ControlError::NonFinite`] for a NaN posture.
    pub fn new(config: OscConfig, limits: ArmLimits<N>, posture: [f64; N]) -> Result<Osc<N>> {
        config.validate()?;
        check_finite("posture", &posture)?;
        for i in 0..N {
            let width = limits.q_max[i] - limits.q_min[i];
            if width.is_nan() || width <= 2.0 * config.limit_margin {
                return Err(ControlError::InvalidConfig {
                    what: format!("limit_margin (joint {i} range {width} rad)"),
                    value: config.limit_margin,
                    why: "twice the margin must be less than every joint's range".into(),
                });
            }
            if limits.tau_max[i].is_nan() || limits.tau_max[i] <= limits.tau_min[i] {
                return Err(ControlError::InvalidConfig {
                    what: format!("torque range of joint {i}"),
                    value: limits.tau_max[i] - limits.tau_min[i],
                    why: "tau_max must exceed tau_min".into(),
                });
            }
        }
        Ok(Osc {
            config,
            limits,
            posture: SVector::from(posture),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &OscConfig {
        &self.config
    }

    /// The nullspace reference posture (rad).
    pub fn posture(&self) -> [f64; N] {
        self.posture.into()
    }

    /// Changes the nullspace reference posture (rad). Errors on NaN/Inf.
    pub fn set_posture(&mut self, posture: [f64; N]) -> Result<()> {
        check_finite("posture", &posture)?;
        self.posture = SVector::from(posture);
        Ok(())
    }

    /// The desired task acceleration `a` (module doc) for this state and target.
    /// Errors on NaN/Inf in the state or target.
    pub fn task_accel(&self, state: &ArmState<N>, target: &OscTarget) -> Result<Vector6<f64>> {
        check_finite("target twist", &target.twist)?;
        check_finite("target accel", &target.accel)?;
        let e = pose_error(&state.pose, &target.pose)?;
        let v = state.twist();
        Ok(Vector6::from_fn(|i, _| {
            target.accel[i]
                + self.config.kp[i] * e[i]
                + self.config.kv[i] * (target.twist[i] - v[i])
                - state.jdot_qdot[i]
        }))
    }

    /// Joint acceleration bounds from the joint position limits (minus the margin) over the
    /// horizon and the speed limits. Where the two conflict (the joint is already past its
    /// margin faster than it may move), the position bound alone is kept.
    pub fn accel_bounds(&self, state: &ArmState<N>) -> AccelBounds<N> {
        let t = self.config.limit_horizon;
        let m = self.config.limit_margin;
        let mut lower = [0.0; N];
        let mut upper = [0.0; N];
        for i in 0..N {
            let (q, qd) = (state.q[i], state.qd[i]);
            let drift = q + qd * t;
            let lo_p = 2.0 * (self.limits.q_min[i] + m - drift) / (t * t);
            let hi_p = 2.0 * (self.limits.q_max[i] - m - drift) / (t * t);
            let lo_v = (-self.limits.qd_max[i] - qd) / t;
            let hi_v = (self.limits.qd_max[i] - qd) / t;
            let (lo, hi) = (lo_p.max(lo_v), hi_p.min(hi_v));
            if lo <= hi {
                lower[i] = lo;
                upper[i] = hi;
            } else {
                lower[i] = lo_p;
                upper[i] = hi_p;
            }
        }
        AccelBounds { lower, upper }
    }

    fn terms(&self, state: &ArmState<N>, target: &OscTarget) -> Result<Terms<N>> {
        state.check_finite()?;
        let a = self.task_accel(state, target)?;
        let chol_m = state
            .mass
            .cholesky()
            .ok_or_else(|| ControlError::NotPositiveDefinite {
                what: "mass matrix".into(),
                min_diagonal: state.mass.diagonal().min(),
            })?;
        let minv_jt: SMatrix<f64, N, 6> = chol_m.solve(&state.jac.transpose());
        let op_inv: SMatrix<f64, 6, 6> = state.jac * minv_jt;
        let lambda = op_inv
            .cholesky()
            .ok_or_else(|| ControlError::NotPositiveDefinite {
                what: "task-space inverse inertia J M⁻¹ Jᵀ (singular Jacobian)".into(),
                min_diagonal: op_inv.diagonal().min(),
            })?
            .inverse();
        let lambda = 0.5 * (lambda + lambda.transpose());
        let jbar = minv_jt * lambda;
        let qacc0 = self.posture_accel(state);
        Ok(Terms {
            a,
            lambda,
            jbar,
            qacc0,
        })
    }

    fn posture_accel(&self, state: &ArmState<N>) -> SVector<f64, N> {
        (self.posture - state.q) * self.config.null_kp - state.qd * self.config.null_kv
    }

    fn command(
        state: &ArmState<N>,
        qacc: &SVector<f64, N>,
        a: &Vector6<f64>,
        path: OscPath,
    ) -> OscCommand<N> {
        let tau = state.mass * qacc + state.bias;
        OscCommand {
            tau: tau.into(),
            qacc: (*qacc).into(),
            task_accel: (*a).into(),
            path,
        }
    }

    /// The closed-form OSC, ignoring every limit (the reference; module doc).
    ///
    /// Errors: [`ControlError::NonFinite`] for NaN/Inf inputs,
    /// [`ControlError::NotPositiveDefinite`] for a singular mass matrix or Jacobian.
    pub fn closed_form(&self, state: &ArmState<N>, target: &OscTarget) -> Result<OscCommand<N>> {
        let t = self.terms(state, target)?;
        let qacc = t.qacc0 + t.jbar * (t.a - state.jac * t.qacc0);
        Ok(Self::command(state, &qacc, &t.a, OscPath::ClosedForm))
    }

    /// The QP OSC with torque and joint limits (module doc), always solved by Clarabel.
    ///
    /// Errors: as [`Osc::closed_form`], plus [`ControlError::NotSolved`] when Clarabel ends
    /// with any status but `Solved` (after relaxing the joint-limit rows if they were
    /// infeasible) and [`ControlError::SolverSetup`].
    pub fn solve_qp(&self, state: &ArmState<N>, target: &OscTarget) -> Result<OscCommand<N>> {
        let t = self.terms(state, target)?;
        self.qp_from_terms(state, &t)
    }

    fn qp_from_terms(&self, state: &ArmState<N>, t: &Terms<N>) -> Result<OscCommand<N>> {
        let w = self.config.task_weight;
        let j = &state.jac;
        let m = &state.mass;
        let a_shift = t.a + (t.a - j * t.qacc0) / w;
        let jt_lambda = j.transpose() * t.lambda;
        let p: SMatrix<f64, N, N> = jt_lambda * j * w + m;
        let c: SVector<f64, N> = -(jt_lambda * a_shift * w + m * t.qacc0);
        // Row-major copies for the dense QP helper (nalgebra stores by column).
        let p_rows: Vec<f64> = p.transpose().as_slice().to_vec();
        let bounds = self.accel_bounds(state);
        let mut a_rows = Vec::with_capacity(4 * N * N);
        let mut b = Vec::with_capacity(4 * N);
        for i in 0..N {
            a_rows.extend((0..N).map(|k| m[(i, k)]));
            b.push(self.limits.tau_max[i] - state.bias[i]);
        }
        for i in 0..N {
            a_rows.extend((0..N).map(|k| -m[(i, k)]));
            b.push(state.bias[i] - self.limits.tau_min[i]);
        }
        let torque_rows = 2 * N;
        for (sign, bound) in [(1.0, &bounds.upper), (-1.0, &bounds.lower)] {
            for (i, &limit) in bound.iter().enumerate() {
                a_rows.extend((0..N).map(|k| if k == i { sign } else { 0.0 }));
                b.push(sign * limit);
            }
        }
        let settings = &self.config.qp;
        let (sol, relaxed) = match qp::solve("osc", &p_rows, c.as_slice(), &a_rows, &b, settings) {
            Ok(sol) => (sol, false),
            Err(QpFailure::Infeasible(_)) => {
                let sol = qp::solve(
                    "osc (torque limits only)",
                    &p_rows,
                    c.as_slice(),
                    &a_rows[..torque_rows * N],
                    &b[..torque_rows],
                    settings,
                )?;
                (sol, true)
            }
            Err(QpFailure::Other(e)) => return Err(e),
        };
        let qacc = SVector::<f64, N>::from_column_slice(&sol.x);
        let mut cmd = Self::command(
            state,
            &qacc,
            &t.a,
            OscPath::Qp {
                iterations: sol.iterations,
                joint_limits_relaxed: relaxed,
            },
        );
        // An interior-point solution can overshoot a bound by the solver tolerance.
        for i in 0..N {
            cmd.tau[i] = cmd.tau[i].clamp(self.limits.tau_min[i], self.limits.tau_max[i]);
        }
        Ok(cmd)
    }

    /// The OSC command: with `fast_path`, the closed form when it respects every torque and
    /// joint-limit bound, else the QP; without it, always the QP. Errors as [`Osc::solve_qp`].
    pub fn compute(&self, state: &ArmState<N>, target: &OscTarget) -> Result<OscCommand<N>> {
        let t = self.terms(state, target)?;
        if self.config.fast_path {
            let qacc = t.qacc0 + t.jbar * (t.a - state.jac * t.qacc0);
            let cmd = Self::command(state, &qacc, &t.a, OscPath::ClosedForm);
            if self.within_limits(state, &cmd) {
                return Ok(cmd);
            }
        }
        self.qp_from_terms(state, &t)
    }

    /// Whether a command respects the torque limits and the joint-limit acceleration bounds.
    pub fn within_limits(&self, state: &ArmState<N>, cmd: &OscCommand<N>) -> bool {
        let bounds = self.accel_bounds(state);
        (0..N).all(|i| {
            cmd.tau[i] >= self.limits.tau_min[i]
                && cmd.tau[i] <= self.limits.tau_max[i]
                && cmd.qacc[i] >= bounds.lower[i]
                && cmd.qacc[i] <= bounds.upper[i]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic pseudo-random numbers in [-1, 1).
    fn noise(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    fn synthetic(seed: u64) -> ArmState<7> {
        let mut r = noise(seed);
        let b = SMatrix::<f64, 7, 7>::from_fn(|_, _| r());
        ArmState {
            q: SVector::from_fn(|_, _| 0.5 * r()),
            qd: SVector::from_fn(|_, _| 0.2 * r()),
            pose: Pose::new([0.5, 0.0, 0.4], [0.0, 1.0, 0.0, 0.0]),
            jac: SMatrix::from_fn(|_, _| 0.5 * r()),
            jdot_qdot: SVector::from_fn(|_, _| 0.1 * r()),
            mass: b * b.transpose() * 0.3 + SMatrix::identity() * 0.2,
            bias: SVector::from_fn(|_, _| 5.0 * r()),
        }
    }

    fn wide_limits() -> ArmLimits<7> {
        ArmLimits {
            q_min: [-3.0; 7],
            q_max: [3.0; 7],
            tau_min: [-1e4; 7],
            tau_max: [1e4; 7],
            qd_max: [10.0; 7],
        }
    }

    #[test]
    fn qp_matches_closed_form_on_random_unconstrained_problems() {
        let cfg = OscConfig {
            qp: QpSettings {
                tolerance: 1e-10,
                max_iter: 200,
            },
            ..OscConfig::default()
        };
        let osc = Osc::new(cfg, wide_limits(), [0.1; 7]).unwrap();
        for seed in 1..6 {
            let s = synthetic(seed);
            let target = OscTarget::hold(
                s.pose
                    .offset([0.01, -0.02, 0.01], [0.02, 0.0, 0.01])
                    .unwrap(),
            );
            let cf = osc.closed_form(&s, &target).unwrap();
            assert!(osc.within_limits(&s, &cf));
            let qp = osc.solve_qp(&s, &target).unwrap();
            for i in 0..7 {
                assert!(
                    (qp.qacc[i] - cf.qacc[i]).abs() < 1e-6 * (1.0 + cf.qacc[i].abs()),
                    "seed {seed} joint {i}: {} vs {}",
                    qp.qacc[i],
                    cf.qacc[i]
                );
            }
        }
    }

    #[test]
    fn binding_torque_limit_is_respected() {
        let mut lim = wide_limits();
        let s = synthetic(7);
        let osc_free = Osc::new(OscConfig::default(), lim, [0.0; 7]).unwrap();
        let target = OscTarget::hold(s.pose.offset([0.3, 0.2, -0.2], [0.5, 0.0, 0.0]).unwrap());
        let cf = osc_free.closed_form(&s, &target).unwrap();
        // Limit every torque to half of what the closed form wants (but at least the bias).
        for i in 0..7 {
            let t = (0.5 * cf.tau[i].abs()).max(s.bias[i].abs() + 1.0);
            lim.tau_min[i] = -t;
            lim.tau_max[i] = t;
        }
        let osc = Osc::new(OscConfig::default(), lim, [0.0; 7]).unwrap();
        let cmd = osc.compute(&s, &target).unwrap();
        assert!(matches!(cmd.path, OscPath::Qp { .. }));
        for i in 0..7 {
            assert!(cmd.tau[i] <= lim.tau_max[i] && cmd.tau[i] >= lim.tau_min[i]);
        }
    }

    #[test]
    fn accel_bounds_follow_the_horizon_formula() {
        let osc = Osc::new(OscConfig::default(), wide_limits(), [0.0; 7]).unwrap();
        let mut s = synthetic(3);
        s.q[0] = 2.9;
        s.qd[0] = 0.5;
        let b = osc.accel_bounds(&s);
        let (t, m) = (0.05, 0.05);
        let want = 2.0 * (3.0 - m - 2.9 - 0.5 * t) / (t * t);
        assert!((b.upper[0] - want).abs() < 1e-9, "{} vs {want}", b.upper[0]);
        assert!(b.lower[0] < b.upper[0]);
    }

    #[test]
    fn invalid_configs_are_rejected_with_values() {
        let bad = OscConfig {
            limit_horizon: -1.0,
            ..OscConfig::default()
        };
        match Osc::new(bad, wide_limits(), [0.0; 7]) {
            Err(ControlError::InvalidConfig { what, value, .. }) => {
                assert_eq!(what, "limit_horizon");
                assert_eq!(value, -1.0);
            }
            other => panic!("{other:?}"),
        }
        let bad = OscConfig {
            limit_margin: 3.5,
            ..OscConfig::default()
        };
        assert!(Osc::new(bad, wide_limits(), [0.0; 7]).is_err());
        assert!(Osc::new(OscConfig::default(), wide_limits(), [f64::NAN; 7]).is_err());
    }
}
