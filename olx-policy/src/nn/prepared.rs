//! Weights in the form a layer's product needs, made once for a frozen network.
//!
//! [`Conv1d`](super::Conv1d) multiplies by its weight reordered to `(k·C_in, C_out)` and
//! [`Upsample1d`](super::Upsample1d) by a block matrix assembled from its weight; both are
//! copies of the parameters. While training, the parameters are variables that change every
//! step and the copy must be part of the graph, so it is made at every call. A network loaded
//! for inference ([`crate::checkpoint::load_frozen_model`]) holds its parameters as constants:
//! there the copy is made at the first call and kept, which at batch 1 is most of the time a
//! call takes (the paper-size U-Net copies 260 MB of weights per evaluation otherwise).

use candle_core::{Result, Tensor};
use std::sync::OnceLock;

/// A value derived from parameters, kept after its first use when none of them is tracked
/// (a variable, or computed from one) and remade at every use otherwise.
#[derive(Debug, Clone)]
pub(crate) struct Prepared<T>(OnceLock<T>);

impl<T> Default for Prepared<T> {
    fn default() -> Self {
        Self(OnceLock::new())
    }
}

impl<T: Clone> Prepared<T> {
    /// The kept value, or `make()`'s, kept when no tensor of `params` tracks gradients.
    pub(crate) fn get_or_make(
        &self,
        params: &[&Tensor],
        make: impl FnOnce() -> Result<T>,
    ) -> Result<T> {
        if let Some(v) = self.0.get() {
            return Ok(v.clone());
        }
        let v = make()?;
        if params.iter().all(|p| !p.track_op()) {
            // Another thread may have kept its (equal) value first; either serves.
            let _ = self.0.set(v.clone());
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn a_constant_is_prepared_once_and_a_variable_at_every_call() {
        let dev = Device::Cpu;
        let calls = std::cell::Cell::new(0);
        let make = |t: &Tensor| {
            calls.set(calls.get() + 1);
            t.affine(2.0, 0.0)
        };
        let constant = Tensor::new(&[1f32, 2.0], &dev).unwrap();
        let p = Prepared::default();
        for _ in 0..3 {
            let v = p.get_or_make(&[&constant], || make(&constant)).unwrap();
            assert_eq!(v.to_vec1::<f32>().unwrap(), [2.0, 4.0]);
        }
        assert_eq!(calls.get(), 1);

        // A variable that changes between calls: every call sees its current value.
        let var = Var::new(&[1f32, 2.0], &dev).unwrap();
        let p = Prepared::default();
        let first = p.get_or_make(&[&constant, var.as_tensor()], || make(var.as_tensor()));
        assert_eq!(first.unwrap().to_vec1::<f32>().unwrap(), [2.0, 4.0]);
        var.set(&Tensor::new(&[5f32, 6.0], &dev).unwrap()).unwrap();
        let second = p.get_or_make(&[var.as_tensor()], || make(var.as_tensor()));
        assert_eq!(second.unwrap().to_vec1::<f32>().unwrap(), [10.0, 12.0]);
        assert_eq!(calls.get(), 3);
    }
}
