//! Mixed precision by autocast: inside [`with_autocast`], the networks' matrix products and 2-D
//! convolutions run in a lower precision (bf16) while everything else — weights, optimizer
//! state, normalizations, activations, the loss — stays `f32`.
//!
//! This is PyTorch's `torch.autocast(dtype=torch.bfloat16)` as the paper trains with it: the
//! `f32` inputs of each matmul are cast down, the product is computed in bf16 and cast back, and
//! the gradients flow back through the casts, so the parameters receive `f32` gradients. The
//! setting is per thread (as PyTorch's is) and scoped: it is restored when the closure returns,
//! also on an error or a panic.
//!
//! bf16 pays off on a GPU with bf16 tensor cores; on a CPU candle's bf16 matmul is slower than
//! its `f32` one (see `BENCHMARKS.md`), so [`crate::config::Precision::F32`] is the default, and
//! candle's CPU 2-D convolution has no bf16 kernel at all, so [`conv2d`] stays `f32` there.
//!
//! ```
//! use candle_core::{DType, Device, Tensor};
//! use olx_policy::autocast::{matmul, with_autocast};
//!
//! let a = Tensor::new(&[[1.0f32, 0.1]], &Device::Cpu)?;
//! let b = Tensor::new(&[[1.0f32], [1.0]], &Device::Cpu)?;
//! let exact = matmul(&a, &b)?.to_vec2::<f32>()?[0][0];
//! let low = with_autocast(Some(DType::BF16), || matmul(&a, &b))?;
//! assert_eq!(low.dtype(), DType::F32); // the result comes back as f32
//! let low = low.to_vec2::<f32>()?[0][0];
//! assert!((low - exact).abs() < 0.01 && low != exact); // 1.1 against bf16's 1.1015625
//! # Ok::<(), candle_core::Error>(())
//! ```

use std::cell::Cell;

use candle_core::{DType, Module, Result, Tensor};
use candle_nn::Conv2d;

thread_local! {
    static AUTOCAST: Cell<Option<DType>> = const { Cell::new(None) };
}

/// The dtype matrix products run in on this thread, `None` when autocast is off.
pub fn autocast_dtype() -> Option<DType> {
    AUTOCAST.with(Cell::get)
}

/// Runs `f` with this thread's matmuls and 2-D convolutions in `dtype` (`None`: full
/// precision), then restores the previous setting, also when `f` panics.
pub fn with_autocast<R>(dtype: Option<DType>, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<DType>);
    impl Drop for Restore {
        fn drop(&mut self) {
            AUTOCAST.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(AUTOCAST.with(|c| c.replace(dtype)));
    f()
}

/// The autocast dtype that applies to `x`: only `f32` tensors are cast down.
fn cast_to(x: &Tensor) -> Option<DType> {
    autocast_dtype().filter(|&dt| x.dtype() == DType::F32 && dt != DType::F32)
}

/// `a.matmul(b)`, computed in the autocast dtype when one is set (the result is `f32` again).
/// Errors as `Tensor::matmul` does (shape or dtype mismatch).
pub fn matmul(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    match cast_to(a) {
        Some(dt) => a
            .to_dtype(dt)?
            .matmul(&b.to_dtype(dt)?)?
            .to_dtype(DType::F32),
        None => a.matmul(b),
    }
}

/// `conv.forward(x)`, computed in the autocast dtype when one is set and the device has a
/// low-precision convolution (the result is `f32` again). candle's CPU convolution has no bf16
/// kernel, so on a CPU this stays `f32`. Errors as the convolution does.
pub fn conv2d(conv: &Conv2d, x: &Tensor) -> Result<Tensor> {
    match cast_to(x).filter(|_| !x.device().is_cpu()) {
        Some(dt) => {
            let low = Conv2d::new(
                conv.weight().to_dtype(dt)?,
                conv.bias().map(|b| b.to_dtype(dt)).transpose()?,
                *conv.config(),
            );
            low.forward(&x.to_dtype(dt)?)?.to_dtype(DType::F32)
        }
        None => conv.forward(x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn tensor(rows: usize, cols: usize, seed: u64) -> Tensor {
        let v: Vec<f32> = (0..rows * cols)
            .map(|i| (((i as u64 * 2654435761 + seed * 97) % 1000) as f32 / 500.0) - 1.0)
            .collect();
        Tensor::from_vec(v, (rows, cols), &Device::Cpu).unwrap()
    }

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        a.sub(b)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar()
            .unwrap()
    }

    #[test]
    fn setting_is_scoped_and_restored_after_a_panic() {
        assert_eq!(autocast_dtype(), None);
        with_autocast(Some(DType::BF16), || {
            assert_eq!(autocast_dtype(), Some(DType::BF16));
            with_autocast(None, || assert_eq!(autocast_dtype(), None));
            assert_eq!(autocast_dtype(), Some(DType::BF16));
        });
        assert_eq!(autocast_dtype(), None);
        let caught = std::panic::catch_unwind(|| {
            with_autocast(Some(DType::BF16), || panic!("inside"));
        });
        assert!(caught.is_err());
        assert_eq!(autocast_dtype(), None);
        // Other threads never see this thread's setting.
        with_autocast(Some(DType::BF16), || {
            let other = std::thread::spawn(autocast_dtype).join().unwrap();
            assert_eq!(other, None);
        });
    }

    #[test]
    fn bf16_matmul_is_close_to_f32_but_not_equal() {
        let (a, b) = (tensor(16, 64, 1), tensor(64, 24, 2));
        let full = matmul(&a, &b).unwrap();
        let low = with_autocast(Some(DType::BF16), || matmul(&a, &b)).unwrap();
        assert_eq!(low.dtype(), DType::F32);
        let scale: f32 = full.abs().unwrap().max_all().unwrap().to_scalar().unwrap();
        let d = max_diff(&full, &low);
        assert!(d > 0.0, "bf16 gave the f32 product exactly");
        assert!(d < 0.02 * scale, "bf16 product off by {d} (scale {scale})");
    }

    #[test]
    fn gradients_flow_back_as_f32_through_the_casts() {
        let a = Var::from_tensor(&tensor(8, 32, 3)).unwrap();
        let b = tensor(32, 4, 4);
        let grad_of = |dt: Option<DType>| {
            let y = with_autocast(dt, || matmul(a.as_tensor(), &b)).unwrap();
            let g = y.sqr().unwrap().sum_all().unwrap().backward().unwrap();
            g.get(a.as_tensor()).unwrap().clone()
        };
        let (full, low) = (grad_of(None), grad_of(Some(DType::BF16)));
        assert_eq!(low.dtype(), DType::F32);
        let scale: f32 = full.abs().unwrap().max_all().unwrap().to_scalar().unwrap();
        let d = max_diff(&full, &low);
        assert!(
            d > 0.0 && d < 0.03 * scale,
            "gradient off by {d} (scale {scale})"
        );
    }

    #[test]
    fn conv2d_stays_f32_on_a_cpu_under_autocast() {
        let vm = candle_nn::VarMap::new();
        let vb = candle_nn::VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let cfg = candle_nn::Conv2dConfig {
            padding: 1,
            ..Default::default()
        };
        let conv = candle_nn::conv2d(3, 5, 3, cfg, vb).unwrap();
        let x = tensor(2 * 3, 64, 5).reshape((2, 3, 8, 8)).unwrap();
        let full = conv2d(&conv, &x).unwrap();
        let low = with_autocast(Some(DType::BF16), || conv2d(&conv, &x)).unwrap();
        assert_eq!(low.dtype(), DType::F32);
        assert_eq!(max_diff(&full, &low), 0.0);
        // What it avoids: candle's CPU convolution refuses bf16.
        let bf = x.to_dtype(DType::BF16).unwrap();
        let w = conv.weight().to_dtype(DType::BF16).unwrap();
        assert!(bf.conv2d(&w, 1, 1, 1, 1).is_err());
    }
}
