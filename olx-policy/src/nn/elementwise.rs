//! One CPU pass of a scalar function over a contiguous tensor, in the tensor's own precision:
//! the shared body of the fused activations ([`super::mish`], [`super::gelu`]).
//!
//! Large tensors are split over candle's own worker pool (`candle_core::utils::barrier_pool`,
//! the threads candle's element-wise ops run on) with candle's thresholds, so a fused
//! activation uses the cores an unfused one would have.

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};
use std::marker::PhantomData;
use std::sync::Mutex;

/// A scalar function in both precisions (each computed in its own: an `f32` tensor never
/// goes through `f64`). A trait rather than function pointers, so that the loop inlines it.
pub(crate) trait Scalar: 'static {
    /// The op's name in candle (and in errors).
    const NAME: &'static str;
    fn f32(x: f32) -> f32;
    fn f64(x: f64) -> f64;
}

/// `scalar!(Type, "name", f32_fn, f64_fn)`: a unit type whose [`Scalar`] is the two functions.
macro_rules! scalar {
    ($ty:ident, $name:literal, $f32:path, $f64:path) => {
        struct $ty;

        impl $crate::nn::elementwise::Scalar for $ty {
            const NAME: &'static str = $name;
            #[inline(always)]
            fn f32(x: f32) -> f32 {
                $f32(x)
            }
            #[inline(always)]
            fn f64(x: f64) -> f64 {
                $f64(x)
            }
        }
    };
}
pub(crate) use scalar;

/// An element-wise activation `F` as one CPU pass, with `grad · D(x)` as its backward (`D`
/// its derivative, one more pass).
struct Activation<F, D>(PhantomData<fn() -> (F, D)>);

/// `D` alone, element-wise, with no backward of its own.
struct Pointwise<D>(PhantomData<fn() -> D>);

impl<F: Scalar, D: Scalar> CustomOp1 for Activation<F, D> {
    fn name(&self) -> &'static str {
        F::NAME
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        map_cpu::<F>(s, l)
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        let d = arg
            .contiguous()?
            .apply_op1_no_bwd(&Pointwise::<D>(PhantomData))?;
        Ok(Some(grad_res.mul(&d)?))
    }
}

impl<D: Scalar> CustomOp1 for Pointwise<D> {
    fn name(&self) -> &'static str {
        D::NAME
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        map_cpu::<D>(s, l)
    }
}

/// The activation `F` with derivative `D` as one fused CPU op when `x` is an f32 or f64 CPU
/// tensor; `None` otherwise (the caller composes it from candle ops).
pub(crate) fn fused_activation<F: Scalar, D: Scalar>(x: &Tensor) -> Option<Result<Tensor>> {
    let fusable = x.device().is_cpu() && matches!(x.dtype(), DType::F32 | DType::F64);
    fusable.then(|| x.contiguous()?.apply_op1(Activation::<F, D>(PhantomData)))
}

/// `eʸ` in f32, branch-free so that a loop over it vectorizes (glibc's `expf` is a call per
/// element): `y = n ln 2 + r` with `n` rounded to nearest (by adding and subtracting 1.5·2²³,
/// as `round` is a libm call on baseline x86-64) and `|r| ≤ ln 2 / 2`, ln 2 split in two so
/// that `n ln 2` is exact, `eʳ` by its Taylor series to `r⁷` (below 6e-9 relative), times `2ⁿ`
/// built from its bits. `y` is clamped to `[−87, 88]` (e⁻⁸⁷ is near the smallest normal
/// `f32`, e⁸⁸ near the largest); NaN stays NaN. Within a few ulp of the true value (tested).
#[inline(always)]
pub(crate) fn exp_f32(y: f32) -> f32 {
    const LN2_HI: f32 = 0.693_115_23;
    const LN2_LO: f32 = 3.194_618_3e-5;
    const ROUND: f32 = 12_582_912.0;
    let y = y.clamp(-87.0, 88.0);
    let nf = (y * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = (y - nf * LN2_HI) - nf * LN2_LO;
    let mut p = 1.0 / 5040.0;
    for k in [720.0, 120.0, 24.0, 6.0, 2.0, 1.0, 1.0] {
        p = p * r + 1.0 / k;
    }
    p * f32::from_bits(((nf as i32 + 127) as u32) << 23)
}

/// Below this many elements a map runs on the calling thread (candle's `PAR_ELEMWISE_MIN`).
pub(crate) const PARALLEL_FROM: usize = 64 * 1024;

/// Elements per unit of work handed to a worker (candle's `PAR_ELEMWISE_CHUNK`).
const CHUNK: usize = 16 * 1024;

/// Runs `f(i, chunk)` for every `chunk_len`-long chunk `i` of `out` (the last may be shorter):
/// on candle's workers when `out` holds at least [`PARALLEL_FROM`] elements and has two or
/// more chunks, else in order on the calling thread. Also in order inside a one-thread rayon
/// pool (a job given one core of several, as `olx::training::train_policies` runs side-by-side
/// trainings): candle's workers are shared by the whole process, and two jobs would queue for
/// them.
pub(crate) fn for_each_chunk_mut<T: Send>(
    out: &mut [T],
    chunk_len: usize,
    f: impl Fn(usize, &mut [T]) + Sync,
) {
    let chunk_len = chunk_len.max(1);
    if out.len() < PARALLEL_FROM || out.len() <= chunk_len || rayon::current_num_threads() == 1 {
        out.chunks_mut(chunk_len)
            .enumerate()
            .for_each(|(i, c)| f(i, c));
        return;
    }
    // Each chunk behind its own (never contended) lock: disjoint writes from the workers
    // without unsafe code.
    let units: Vec<Mutex<&mut [T]>> = out.chunks_mut(chunk_len).map(Mutex::new).collect();
    candle_core::utils::barrier_pool().execute_chunked(units.len(), |range| {
        for i in range {
            let mut dst = units[i].lock().unwrap_or_else(|p| p.into_inner());
            f(i, &mut dst);
        }
    });
}

/// `f` over `src`, on candle's workers when `src` is large.
fn map_slice<T: Copy + Default + Send + Sync>(src: &[T], f: impl Fn(T) -> T + Sync) -> Vec<T> {
    if src.len() < PARALLEL_FROM {
        return src.iter().map(|&x| f(x)).collect();
    }
    let mut out = vec![T::default(); src.len()];
    for_each_chunk_mut(&mut out, CHUNK, |i, dst| {
        for (d, &x) in dst.iter_mut().zip(&src[i * CHUNK..]) {
            *d = f(x);
        }
    });
    out
}

/// Applies `F` to every element of `s` under layout `l`. Errors when the layout is not
/// contiguous or the dtype is neither `f32` nor `f64`, naming `F`.
pub(crate) fn map_cpu<F: Scalar>(s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
    let op = F::NAME;
    let (start, end) = l
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::msg(format!("{op}: input must be contiguous")))?;
    let out = match s {
        CpuStorage::F32(v) => CpuStorage::F32(map_slice(&v[start..end], F::f32)),
        CpuStorage::F64(v) => CpuStorage::F64(map_slice(&v[start..end], F::f64)),
        _ => candle_core::bail!("{op}: only f32 and f64 are supported"),
    };
    Ok((out, l.shape().clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Square;

    impl Scalar for Square {
        const NAME: &'static str = "square";
        fn f32(x: f32) -> f32 {
            x * x
        }
        fn f64(x: f64) -> f64 {
            x * x
        }
    }

    #[test]
    fn exp_f32_is_within_a_few_ulp_over_its_range() {
        // Inside the clamp (−87.00001 in f32 is outside it).
        for i in -86_999..=87_999 {
            let y = i as f32 * 1e-3;
            let (got, want) = (exp_f32(y) as f64, (y as f64).exp());
            assert!(
                (got - want).abs() <= 4.0 * f32::EPSILON as f64 * want,
                "exp({y}) = {got}, want {want}"
            );
        }
        assert_eq!(exp_f32(0.0), 1.0);
        assert!(exp_f32(-1e9) < 1e-37 && exp_f32(1e9) > 1e38);
        assert!(exp_f32(f32::NAN).is_nan());
    }

    #[test]
    fn a_large_map_on_the_workers_is_the_serial_one() -> Result<()> {
        // Not a multiple of the chunk, above the parallel threshold, and with an offset.
        let n = PARALLEL_FROM + 3 * CHUNK + 17;
        let v: Vec<f32> = (0..n + 5).map(|i| i as f32 * 0.5 - 3.0).collect();
        let l = Layout::contiguous_with_offset(n, 5);
        let (CpuStorage::F32(out), shape) = map_cpu::<Square>(&CpuStorage::F32(v.clone()), &l)?
        else {
            panic!("f32 in, f32 out");
        };
        assert_eq!(shape.elem_count(), n);
        let want: Vec<f32> = v[5..].iter().map(|x| x * x).collect();
        assert_eq!(out, want);
        // Inside a one-thread pool the same map runs on the calling thread, with the same result.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let (CpuStorage::F32(alone), _) =
            pool.install(|| map_cpu::<Square>(&CpuStorage::F32(v.clone()), &l))?
        else {
            panic!("f32 in, f32 out");
        };
        assert_eq!(alone, want);
        let small = Layout::contiguous(4);
        assert!(map_cpu::<Square>(&CpuStorage::U8(vec![1; 4]), &small).is_err());
        Ok(())
    }
}
