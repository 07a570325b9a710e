//! Gradient checks against central finite differences, used by the layer tests.
//!
//! Run them in `f64` on the CPU: with `h = 1e-5` the central difference is accurate to about
//! `1e-9`, far below any real gradient bug. The loss is `Σ f(x) ⊙ R` with a fixed, non-constant
//! `R`, so every output element contributes with a different weight.

use candle_core::{DType, Result, Tensor, Var};
use candle_nn::VarMap;

/// Step of the central differences.
const H: f64 = 1e-5;
/// At most this many elements of one tensor are checked (evenly spread), to keep tests fast.
const MAX_CHECKED: usize = 48;

/// A deterministic, non-constant `f64` test tensor on the CPU:
/// element `i` is `sin(0.37·i + phase) + 0.1·cos(1.3·i)`.
pub fn test_tensor(shape: &[usize], phase: f64) -> Result<Tensor> {
    let n: usize = shape.iter().product();
    let v: Vec<f64> = (0..n)
        .map(|i| {
            let i = i as f64;
            (0.37 * i + phase).sin() + 0.1 * (1.3 * i).cos()
        })
        .collect();
    Tensor::from_vec(v, shape, &candle_core::Device::Cpu)
}

fn weighted_loss(y: &Tensor) -> Result<Tensor> {
    let r = test_tensor(y.dims(), 1.234)?.to_dtype(y.dtype())?;
    (y * r)?.sum_all()
}

fn loss_value(y: &Tensor) -> Result<f64> {
    weighted_loss(y)?.to_dtype(DType::F64)?.to_scalar::<f64>()
}

fn compare(what: &str, idx: usize, analytic: f64, numeric: f64, tol: f64) -> Result<()> {
    let err = (analytic - numeric).abs();
    if err.is_nan() || err > tol * (1.0 + numeric.abs()) {
        candle_core::bail!(
            "gradient check failed for {what}[{idx}]: analytic {analytic:.9e}, numeric {numeric:.9e} (|diff| {err:.3e}, tol {tol:.1e})"
        );
    }
    Ok(())
}

fn checked_indices(n: usize) -> Vec<usize> {
    if n <= MAX_CHECKED {
        (0..n).collect()
    } else {
        (0..MAX_CHECKED).map(|i| i * n / MAX_CHECKED).collect()
    }
}

/// Checks `d loss / d x` of `loss = Σ f(x) ⊙ R` against central differences.
///
/// `x` must be an `f64` CPU tensor; errors (with the offending element and both values) when an
/// analytic and a numeric derivative differ by more than `tol·(1 + |numeric|)`, when the
/// gradient is missing (the graph does not reach `x`), or when `f` fails.
pub fn check_input_grad<F>(f: F, x: &Tensor, tol: f64) -> Result<()>
where
    F: Fn(&Tensor) -> Result<Tensor>,
{
    let var = Var::from_tensor(x)?;
    let grads = weighted_loss(&f(var.as_tensor())?)?.backward()?;
    let analytic = match grads.get(var.as_tensor()) {
        Some(g) => g.flatten_all()?.to_vec1::<f64>()?,
        None => candle_core::bail!("gradient check: no gradient reaches the input"),
    };
    let base = x.flatten_all()?.to_vec1::<f64>()?;
    for i in checked_indices(base.len()) {
        let mut plus = base.clone();
        plus[i] += H;
        let mut minus = base.clone();
        minus[i] -= H;
        let lp = loss_value(&f(&Tensor::from_vec(plus, x.dims(), x.device())?)?)?;
        let lm = loss_value(&f(&Tensor::from_vec(minus, x.dims(), x.device())?)?)?;
        compare("input", i, analytic[i], (lp - lm) / (2.0 * H), tol)?;
    }
    Ok(())
}

/// Checks `d loss / d θ` for every variable `θ` of `map` against central differences, where
/// `loss = Σ f() ⊙ R` and `f` reads the variables of `map`.
///
/// Variables must be `f64`; errors as [`check_input_grad`], naming the variable. A variable
/// without a gradient counts as a zero gradient (and fails if the numeric one is not zero).
pub fn check_var_grads<F>(f: F, map: &VarMap, tol: f64) -> Result<()>
where
    F: Fn() -> Result<Tensor>,
{
    let vars: Vec<(String, Var)> = {
        let data = map
            .data()
            .lock()
            .map_err(|e| candle_core::Error::msg(e.to_string()))?;
        let mut v: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    };
    check_named_var_grads(f, &vars, tol)
}

/// As [`check_var_grads`] for an explicit list of `(name, variable)` pairs.
pub fn check_named_var_grads<F>(f: F, vars: &[(String, Var)], tol: f64) -> Result<()>
where
    F: Fn() -> Result<Tensor>,
{
    let grads = weighted_loss(&f()?)?.backward()?;
    for (name, var) in vars {
        let base = var.as_tensor().flatten_all()?.to_vec1::<f64>()?;
        let analytic = match grads.get(var.as_tensor()) {
            Some(g) => g.flatten_all()?.to_vec1::<f64>()?,
            None => vec![0.0; base.len()],
        };
        for i in checked_indices(base.len()) {
            let mut v = base.clone();
            v[i] += H;
            var.set(&Tensor::from_vec(v.clone(), var.dims(), var.device())?)?;
            let lp = loss_value(&f()?)?;
            v[i] -= 2.0 * H;
            var.set(&Tensor::from_vec(v, var.dims(), var.device())?)?;
            let lm = loss_value(&f()?)?;
            var.set(&Tensor::from_vec(base.clone(), var.dims(), var.device())?)?;
            compare(name, i, analytic[i], (lp - lm) / (2.0 * H), tol)?;
        }
    }
    Ok(())
}
