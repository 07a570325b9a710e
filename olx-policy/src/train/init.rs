//! Seeded weight initialization for any network built from a `VarBuilder`.
//!
//! `candle_nn::VarMap` draws initial weights from candle's unseedable CPU RNG. [`SeededVarMap`]
//! is a `VarBuilder` backend that creates the same trainable [`Var`]s, but draws each one from a
//! stream derived from `(seed, variable name)`, so the same seed gives the same initial network
//! whatever the construction order, and it follows each layer's own `Init` hint (Kaiming uniform
//! for linear weights, constants for norms, ...).

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};

use super::rng::SeededRng;

/// A `VarBuilder` backend that fills a [`VarMap`] with seeded initial values.
pub struct SeededVarMap {
    varmap: VarMap,
    seed: u64,
}

impl SeededVarMap {
    /// A backend that adds variables to `varmap` (existing names are returned unchanged).
    pub fn new(varmap: VarMap, seed: u64) -> Self {
        Self { varmap, seed }
    }

    /// A `VarBuilder` (f32 on `device`) over a fresh seeded backend writing into `varmap`.
    pub fn var_builder(varmap: &VarMap, seed: u64, device: &Device) -> VarBuilder<'static> {
        VarBuilder::from_backend(
            Box::new(Self::new(varmap.clone(), seed)),
            DType::F32,
            device.clone(),
        )
    }
}

fn init_values(init: Init, shape: &Shape, rng: &mut SeededRng) -> Vec<f32> {
    let n = shape.elem_count();
    let uniform = |rng: &mut SeededRng, lo: f64, up: f64| -> Vec<f32> {
        (0..n)
            .map(|_| (lo + (up - lo) * rng.uniform()) as f32)
            .collect()
    };
    match init {
        Init::Const(c) => vec![c as f32; n],
        Init::Uniform { lo, up } => uniform(rng, lo, up),
        Init::Randn { mean, stdev } => rng
            .normals(n)
            .into_iter()
            .map(|z| (mean + stdev * z as f64) as f32)
            .collect(),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
            match dist {
                candle_nn::init::NormalOrUniform::Uniform => {
                    let b = 3f64.sqrt() * std;
                    uniform(rng, -b, b)
                }
                candle_nn::init::NormalOrUniform::Normal => rng
                    .normals(n)
                    .into_iter()
                    .map(|z| (std * z as f64) as f32)
                    .collect(),
            }
        }
    }
}

impl SimpleBackend for SeededVarMap {
    fn get(
        &self,
        s: Shape,
        name: &str,
        h: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("variable map lock poisoned".into()))?;
        if let Some(v) = data.get(name) {
            if v.shape() != &s {
                candle_core::bail!("shape mismatch on {name}: {s:?} <> {:?}", v.shape());
            }
            return Ok(v.as_tensor().clone());
        }
        let mut rng = SeededRng::derived(self.seed, name);
        let vals = init_values(h, &s, &mut rng);
        let t = Tensor::from_vec(vals, s, dev)?.to_dtype(dtype)?;
        let var = Var::from_tensor(&t)?;
        let out = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(out)
    }

    fn get_unchecked(
        &self,
        name: &str,
        _dtype: DType,
        _dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("variable map lock poisoned".into()))?;
        match data.get(name) {
            Some(v) => Ok(v.as_tensor().clone()),
            None => candle_core::bail!("variable {name} not created yet (no shape known)"),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap
            .data()
            .lock()
            .map(|d| d.contains_key(name))
            .unwrap_or(false)
    }
}
