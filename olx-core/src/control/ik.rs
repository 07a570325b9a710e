//! Differential inverse kinematics as a Clarabel QP: joint velocities that track an
//! end-effector twist within joint speed and position limits over one control period.
//!
//! Decision variables: joint velocities `q̇` (N). Cost and bounds:
//!
//! ```text
//! min  ‖J q̇ − v‖²_W + λ² ‖q̇‖²
//! s.t. max(−q̇_max, (q_min + m − q)/Δt) ≤ q̇ ≤ min(q̇_max, (q_max − m − q)/Δt)
//! ```
//!
//! with `v` the desired twist `[m/s; rad/s]` (world frame, the rows of MuJoCo's site Jacobian),
//! `W` diagonal task weights, `λ` the damping, `Δt` the control period and `m` a margin. With no
//! bound active the minimizer is the damped least-squares solution
//! `q̇ = (Jᵀ W J + λ² I)⁻¹ Jᵀ W v` (for `W = I`: the damped pseudo-inverse
//! `Jᵀ (J Jᵀ + λ² I)⁻¹ v`); [`DiffIk::solve`] returns it directly when it respects the bounds
//! and asks Clarabel otherwise. If a joint is already outside its margin, its bounds move it
//! back inward at up to its speed limit, so the QP is always feasible.

use nalgebra::{SMatrix, SVector, Vector6};

use super::arm::ArmLimits;
use super::error::{check_finite, ControlError, Result};
use super::qp::{self, QpSettings};

/// Settings of [`DiffIk`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct IkConfig {
    /// Control period `Δt` (s): the joint targets are `q + q̇ Δt`.
    pub dt: f64,
    /// Damping `λ` (rad/s per unit twist; ≥ 0; > 0 keeps singular poses solvable).
    pub damping: f64,
    /// Task weights `W` per twist axis `[vx, vy, vz, wx, wy, wz]` (≥ 0).
    pub weights: [f64; 6],
    /// Distance (rad or m) kept from each joint limit.
    pub limit_margin: f64,
    /// Solve the damped least squares first and the QP only when a bound is violated.
    pub fast_path: bool,
    /// Clarabel settings.
    pub qp: QpSettings,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            dt: 0.008,
            damping: 0.01,
            weights: [1.0; 6],
            limit_margin: 0.02,
            fast_path: true,
            qp: QpSettings::default(),
        }
    }
}

impl IkConfig {
    /// Errors with [`ControlError::InvalidConfig`] for a non-positive period, negative damping,
    /// weights or margin.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String, value: f64, why: &str| {
            Err(ControlError::InvalidConfig {
                what,
                value,
                why: why.into(),
            })
        };
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return bad("dt".into(), self.dt, "the control period must be > 0 s");
        }
        if !(self.damping >= 0.0 && self.damping.is_finite()) {
            return bad("damping".into(), self.damping, "must be finite and >= 0");
        }
        for (i, &w) in self.weights.iter().enumerate() {
            if !(w >= 0.0 && w.is_finite()) {
                return bad(format!("weights[{i}]"), w, "must be finite and >= 0");
            }
        }
        if !(self.limit_margin >= 0.0 && self.limit_margin.is_finite()) {
            return bad("limit_margin".into(), self.limit_margin, "must be >= 0");
        }
        self.qp.validate()
    }
}

/// Joint velocities from [`DiffIk::solve`] and the joint targets they lead to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkCommand<const N: usize> {
    /// Joint velocities (rad/s), within the speed and position bounds.
    pub qd: [f64; N],
    /// Joint position targets after one period, `q + q̇ Δt` (rad).
    pub q_next: [f64; N],
    /// Interior-point iterations, or `None` when the damped least squares was used.
    pub qp_iterations: Option<u32>,
}

/// Joint velocity bounds (rad/s) for one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityBounds<const N: usize> {
    /// Lower bounds.
    pub lower: [f64; N],
    /// Upper bounds.
    pub upper: [f64; N],
}

/// Differential IK of an `N`-joint arm (see the module doc).
#[derive(Debug, Clone)]
pub struct DiffIk<const N: usize> {
    config: IkConfig,
    limits: ArmLimits<N>,
}

impl<const N: usize> DiffIk<N> {
    /// Differential IK for an arm with these limits (only `q_min`, `q_max` and `qd_max` are
    /// used). Errors as [`IkConfig::validate`], and with [`ControlError::InvalidConfig`] when a
    /// joint's range is not wider than twice the margin.
    pub fn new(config: IkConfig, limits: ArmLimits<N>) -> Result<DiffIk<N>> {
        config.validate()?;
        for i in 0..N {
            let width = limits.q_max[i] - limits.q_min[i];
            if width.is_nan() || width <= 2.0 * config.limit_margin {
                return Err(ControlError::InvalidConfig {
                    what: format!("limit_margin (joint {i} range {width})"),
                    value: config.limit_margin,
                    why: "twice the margin must be less than every joint's range".into(),
                });
            }
        }
        Ok(DiffIk { config, limits })
    }

    /// The configuration.
    pub fn config(&self) -> &IkConfig {
        &self.config
    }

    /// The speed and position bounds on `q̇` at joint positions `q` (module doc).
    pub fn bounds(&self, q: &[f64; N]) -> VelocityBounds<N> {
        let dt = self.config.dt;
        let m = self.config.limit_margin;
        let mut lower = [0.0; N];
        let mut upper = [0.0; N];
        for i in 0..N {
            let v = self.limits.qd_max[i];
            let lo = (-v).max((self.limits.q_min[i] + m - q[i]) / dt);
            let hi = v.min((self.limits.q_max[i] - m - q[i]) / dt);
            // Outside the margin the position bound excludes every allowed speed: move back in
            // as fast as allowed.
            (lower[i], upper[i]) = if lo <= hi {
                (lo, hi)
            } else if hi < -v {
                (-v, -v)
            } else {
                (v, v)
            };
        }
        VelocityBounds { lower, upper }
    }

    /// The damped least-squares joint velocities for twist `v`, ignoring the bounds.
    fn least_squares(&self, jac: &SMatrix<f64, 6, N>, v: &Vector6<f64>) -> Result<SVector<f64, N>> {
        let (h, g) = self.normal_equations(jac, v);
        let chol = h
            .cholesky()
            .ok_or_else(|| ControlError::NotPositiveDefinite {
                what: "IK normal matrix Jᵀ W J + λ² I (singular Jacobian and zero damping)".into(),
                min_diagonal: h.diagonal().min(),
            })?;
        Ok(chol.solve(&g))
    }

    /// `H = Jᵀ W J + λ² I` and `g = Jᵀ W v`.
    fn normal_equations(
        &self,
        jac: &SMatrix<f64, 6, N>,
        v: &Vector6<f64>,
    ) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
        let w = SMatrix::<f64, 6, 6>::from_diagonal(&Vector6::from(self.config.weights));
        let jtw = jac.transpose() * w;
        let h = jtw * jac
            + SMatrix::<f64, N, N>::identity() * (self.config.damping * self.config.damping);
        (h, jtw * v)
    }

    /// Joint velocities that track `twist` (`[m/s; rad/s]`, world frame) from joint positions
    /// `q` (rad) with the site Jacobian `jac` (rows `[linear; angular]`, world frame).
    ///
    /// Errors: [`ControlError::NonFinite`] for NaN/Inf inputs,
    /// [`ControlError::NotPositiveDefinite`] for a singular problem with zero damping,
    /// [`ControlError::NotSolved`]/[`ControlError::SolverSetup`] from Clarabel.
    pub fn solve(
        &self,
        q: &[f64; N],
        jac: &SMatrix<f64, 6, N>,
        twist: &[f64; 6],
    ) -> Result<IkCommand<N>> {
        check_finite("joint positions", q)?;
        check_finite("jacobian", jac.as_slice())?;
        check_finite("twist", twist)?;
        let v = Vector6::from(*twist);
        let bounds = self.bounds(q);
        if self.config.fast_path {
            let qd = self.least_squares(jac, &v)?;
            if (0..N).all(|i| qd[i] >= bounds.lower[i] && qd[i] <= bounds.upper[i]) {
                return Ok(self.command(q, &qd, None));
            }
        }
        self.solve_qp_with(q, jac, &v, &bounds)
    }

    /// As [`DiffIk::solve`], but always through Clarabel (for tests and benchmarks).
    pub fn solve_qp(
        &self,
        q: &[f64; N],
        jac: &SMatrix<f64, 6, N>,
        twist: &[f64; 6],
    ) -> Result<IkCommand<N>> {
        check_finite("joint positions", q)?;
        check_finite("jacobian", jac.as_slice())?;
        check_finite("twist", twist)?;
        self.solve_qp_with(q, jac, &Vector6::from(*twist), &self.bounds(q))
    }

    fn solve_qp_with(
        &self,
        q: &[f64; N],
        jac: &SMatrix<f64, 6, N>,
        v: &Vector6<f64>,
        bounds: &VelocityBounds<N>,
    ) -> Result<IkCommand<N>> {
        // ‖J q̇ − v‖²_W + λ²‖q̇‖² = q̇ᵀ H q̇ − 2 gᵀ q̇ + const  →  P = 2H, c = −2g.
        let (h, g) = self.normal_equations(jac, v);
        let p_rows: Vec<f64> = (h * 2.0).transpose().as_slice().to_vec();
        let c: Vec<f64> = g.iter().map(|x| -2.0 * x).collect();
        let mut a_rows = Vec::with_capacity(2 * N * N);
        let mut b = Vec::with_capacity(2 * N);
        for (sign, bound) in [(1.0, &bounds.upper), (-1.0, &bounds.lower)] {
            for (i, &limit) in bound.iter().enumerate() {
                a_rows.extend((0..N).map(|k| if k == i { sign } else { 0.0 }));
                b.push(sign * limit);
            }
        }
        let sol = qp::solve("diff_ik", &p_rows, &c, &a_rows, &b, &self.config.qp)?;
        let mut qd = SVector::<f64, N>::from_column_slice(&sol.x);
        // An interior-point solution can overshoot a bound by the solver tolerance.
        for i in 0..N {
            qd[i] = qd[i].clamp(bounds.lower[i], bounds.upper[i]);
        }
        Ok(self.command(q, &qd, Some(sol.iterations)))
    }

    fn command(&self, q: &[f64; N], qd: &SVector<f64, N>, iters: Option<u32>) -> IkCommand<N> {
        let mut q_next = [0.0; N];
        for i in 0..N {
            q_next[i] = q[i] + qd[i] * self.config.dt;
        }
        IkCommand {
            qd: (*qd).into(),
            q_next,
            qp_iterations: iters,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> ArmLimits<3> {
        ArmLimits {
            q_min: [-1.0; 3],
            q_max: [1.0; 3],
            tau_min: [-1.0; 3],
            tau_max: [1.0; 3],
            qd_max: [0.5, 1.0, 2.0],
        }
    }

    #[test]
    fn bounds_combine_speed_and_position_limits() {
        let ik = DiffIk::new(IkConfig::default(), limits()).unwrap();
        let b = ik.bounds(&[0.0, 0.975, 1.5]);
        let dt = 0.008;
        assert_eq!((b.lower[0], b.upper[0]), (-0.5, 0.5));
        assert!((b.upper[1] - (1.0 - 0.02 - 0.975) / dt).abs() < 1e-12);
        assert_eq!(b.lower[1], -1.0);
        // Past the upper margin: move back in at full speed.
        assert_eq!((b.lower[2], b.upper[2]), (-2.0, -2.0));
    }

    #[test]
    fn a_redundant_arm_tracks_within_bounds() {
        // A 3-joint arm whose Jacobian maps q̇ to a planar twist (vx, vy, wz).
        let mut jac = SMatrix::<f64, 6, 3>::zeros();
        jac[(0, 0)] = 1.0;
        jac[(0, 1)] = 0.5;
        jac[(1, 1)] = 1.0;
        jac[(1, 2)] = 0.5;
        jac[(5, 0)] = 1.0;
        jac[(5, 1)] = 1.0;
        jac[(5, 2)] = 1.0;
        let ik = DiffIk::new(IkConfig::default(), limits()).unwrap();
        let slow = [0.1, 0.05, 0.0, 0.0, 0.0, 0.1];
        let cmd = ik.solve(&[0.0; 3], &jac, &slow).unwrap();
        assert_eq!(cmd.qp_iterations, None);
        let got = jac * SVector::<f64, 3>::from(cmd.qd);
        assert!((got - Vector6::from(slow)).norm() < 0.01, "{got:?}");
        let fast = [5.0, -5.0, 0.0, 0.0, 0.0, 3.0];
        let cmd = ik.solve(&[0.0; 3], &jac, &fast).unwrap();
        assert!(cmd.qp_iterations.is_some());
        for (qd, max) in cmd.qd.iter().zip(limits().qd_max) {
            assert!(qd.abs() <= max + 1e-12, "{:?}", cmd.qd);
        }
    }
}
