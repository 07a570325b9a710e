//! Small dense quadratic programs through Clarabel: the one place the controllers call the solver.
//!
//! Problem: minimize `½ xᵀ P x + cᵀ x` subject to `A x ≤ b`, with `P` symmetric positive
//! semidefinite (n × n) and `A` (m × n), both dense row-major. Clarabel takes `P` as its upper
//! triangle in compressed-column form and `A x + s = b, s ≥ 0` for the inequalities.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT::NonnegativeConeT,
};

use super::error::{ControlError, Result};

/// Interior-point settings shared by the OSC and IK QPs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct QpSettings {
    /// Absolute and relative duality-gap and feasibility tolerance (Clarabel's `tol_gap_abs`,
    /// `tol_gap_rel`, `tol_feas`); Clarabel's default is 1e-8.
    pub tolerance: f64,
    /// Interior-point iteration cap (Clarabel's default is 200).
    pub max_iter: u32,
}

impl Default for QpSettings {
    fn default() -> Self {
        QpSettings {
            tolerance: 1e-9,
            max_iter: 100,
        }
    }
}

impl QpSettings {
    /// Errors with [`ControlError::InvalidConfig`] unless the tolerance is in (0, 1) and at
    /// least one iteration is allowed.
    pub fn validate(&self) -> Result<()> {
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(ControlError::InvalidConfig {
                what: "qp.tolerance".into(),
                value: self.tolerance,
                why: "must be in (0, 1)".into(),
            });
        }
        if self.max_iter == 0 {
            return Err(ControlError::InvalidConfig {
                what: "qp.max_iter".into(),
                value: 0.0,
                why: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// A solved QP: the minimizer and what the solve cost.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct QpSolution {
    /// The minimizer, length n.
    pub x: Vec<f64>,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Why a QP did not give a solution: infeasible (the caller may relax constraints) or any
/// other failure.
pub(crate) enum QpFailure {
    /// Clarabel proved the constraints infeasible (possibly at reduced accuracy).
    Infeasible(ControlError),
    /// Setup failed or the solver stopped without a solution.
    Other(ControlError),
}

impl From<QpFailure> for ControlError {
    fn from(f: QpFailure) -> Self {
        match f {
            QpFailure::Infeasible(e) | QpFailure::Other(e) => e,
        }
    }
}

/// Upper triangle of a dense symmetric n × n row-major matrix, compressed by column.
fn csc_upper(n: usize, p: &[f64]) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(n * (n + 1) / 2);
    let mut nzval = Vec::with_capacity(n * (n + 1) / 2);
    colptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            // Average the two halves so a slightly asymmetric input is used symmetrically.
            nzval.push(0.5 * (p[i * n + j] + p[j * n + i]));
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// A dense m × n row-major matrix, compressed by column (zeros kept, so the pattern is fixed).
fn csc_dense(m: usize, n: usize, a: &[f64]) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::with_capacity(m * n);
    let mut nzval = Vec::with_capacity(m * n);
    colptr.push(0);
    for j in 0..n {
        for i in 0..m {
            rowval.push(i);
            nzval.push(a[i * n + j]);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// Solves `min ½ xᵀPx + cᵀx  s.t.  A x ≤ b` (dense inputs, row-major, `n = c.len()`,
/// `m = b.len()`). `problem` names the QP in errors.
pub(crate) fn solve(
    problem: &'static str,
    p: &[f64],
    c: &[f64],
    a: &[f64],
    b: &[f64],
    settings: &QpSettings,
) -> std::result::Result<QpSolution, QpFailure> {
    let n = c.len();
    let m = b.len();
    debug_assert_eq!(p.len(), n * n);
    debug_assert_eq!(a.len(), m * n);
    let p_csc = csc_upper(n, p);
    let a_csc = csc_dense(m, n, a);
    let cones = [NonnegativeConeT(m)];
    let clarabel_settings = DefaultSettings {
        verbose: false,
        max_iter: settings.max_iter,
        tol_gap_abs: settings.tolerance,
        tol_gap_rel: settings.tolerance,
        tol_feas: settings.tolerance,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&p_csc, c, &a_csc, b, &cones, clarabel_settings).map_err(|e| {
            QpFailure::Other(ControlError::SolverSetup {
                problem,
                message: e.to_string(),
            })
        })?;
    solver.solve();
    let sol = &solver.solution;
    let not_solved = || ControlError::NotSolved {
        problem,
        status: format!("{:?}", sol.status),
        iterations: sol.iterations,
        r_prim: sol.r_prim,
        r_dual: sol.r_dual,
    };
    match sol.status {
        SolverStatus::Solved => Ok(QpSolution {
            x: sol.x.clone(),
            iterations: sol.iterations,
        }),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Err(QpFailure::Infeasible(not_solved()))
        }
        _ => Err(QpFailure::Other(not_solved())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_constrained_qp_hits_its_bound() {
        // min (x0 - 2)² + (x1 + 1)²  s.t. x0 ≤ 1, -x1 ≤ 0.5  →  x = (1, -0.5).
        let p = [2.0, 0.0, 0.0, 2.0];
        let c = [-4.0, 2.0];
        let a = [1.0, 0.0, 0.0, -1.0];
        let b = [1.0, 0.5];
        let sol = solve("test", &p, &c, &a, &b, &QpSettings::default())
            .map_err(ControlError::from)
            .unwrap();
        assert!((sol.x[0] - 1.0).abs() < 1e-7, "{:?}", sol.x);
        assert!((sol.x[1] + 0.5).abs() < 1e-7, "{:?}", sol.x);
    }

    #[test]
    fn infeasible_constraints_are_reported_as_such() {
        // x ≤ -1 and -x ≤ -1 (x ≥ 1) cannot both hold.
        let r = solve(
            "test",
            &[1.0],
            &[0.0],
            &[1.0, -1.0],
            &[-1.0, -1.0],
            &QpSettings::default(),
        );
        match r {
            Err(QpFailure::Infeasible(ControlError::NotSolved { status, .. })) => {
                assert!(status.contains("Infeasible"), "{status}")
            }
            Err(QpFailure::Other(e)) => panic!("expected infeasible, got {e}"),
            Err(QpFailure::Infeasible(e)) => panic!("unexpected error {e}"),
            Ok(s) => panic!("expected infeasible, got {:?}", s.x),
        }
    }

    #[test]
    fn bad_settings_are_rejected() {
        let s = QpSettings {
            tolerance: 0.0,
            ..QpSettings::default()
        };
        assert!(matches!(
            s.validate(),
            Err(ControlError::InvalidConfig { .. })
        ));
    }
}
