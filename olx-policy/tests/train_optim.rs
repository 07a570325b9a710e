//! AdamW, gradient clipping, the LR schedule, EMA decay, seeded RNG and seeded init.

use std::collections::BTreeMap;

use candle_core::{Device, Tensor, Var};
use candle_nn::VarMap;
use olx_policy::train::init::SeededVarMap;
use olx_policy::train::optim::{
    clip_grad_norm, cosine_with_warmup, AdamW, AdamWConfig, Ema, EmaConfig,
};
use olx_policy::train::rng::SeededRng;

#[test]
fn cosine_with_warmup_matches_diffusers_formula() {
    // diffusers: step/warmup during warmup, then 0.5·(1 + cos(π·progress)).
    assert_eq!(cosine_with_warmup(0, 500, 10_500), 0.0);
    assert!((cosine_with_warmup(250, 500, 10_500) - 0.5).abs() < 1e-12);
    assert!((cosine_with_warmup(500, 500, 10_500) - 1.0).abs() < 1e-12);
    assert!((cosine_with_warmup(5_500, 500, 10_500) - 0.5).abs() < 1e-12);
    let q = 0.5 * (1.0 + (std::f64::consts::PI * 0.25).cos());
    assert!((cosine_with_warmup(3_000, 500, 10_500) - q).abs() < 1e-12);
    assert!(cosine_with_warmup(10_500, 500, 10_500).abs() < 1e-12);
    assert_eq!(
        cosine_with_warmup(0, 0, 100),
        1.0,
        "no warmup starts at full LR"
    );
}

#[test]
fn ema_decay_follows_diffusion_policy() {
    let c = EmaConfig::default();
    assert_eq!(c.decay(0), 0.0);
    assert_eq!(c.decay(1), 0.0);
    let d2 = 1.0 - 2f64.powf(-0.75);
    assert!((c.decay(2) - d2).abs() < 1e-12);
    // ≈ 0.999 at ~10k steps, capped at 0.9999.
    assert!(
        (c.decay(10_001) - 0.999).abs() < 1e-4,
        "{}",
        c.decay(10_001)
    );
    assert_eq!(c.decay(10_000_000), 0.9999);
    let late = EmaConfig {
        update_after_step: 5,
        ..EmaConfig::default()
    };
    assert_eq!(late.decay(6), 0.0);
    assert!(late.decay(7) > 0.0);
}

fn var(v: &[f32]) -> Var {
    Var::from_tensor(&Tensor::from_slice(v, v.len(), &Device::Cpu).unwrap()).unwrap()
}

#[test]
fn adamw_matches_torch_update_rule() {
    // Minimize sum(w²)/2 (gradient = w) for two steps and compare with the closed-form AdamW
    // update computed here in f64 (torch.optim.AdamW order: decay, moments, bias-corrected step).
    let w = var(&[1.0, -2.0]);
    let mut params = BTreeMap::new();
    params.insert("w".to_string(), w.clone());
    let cfg = AdamWConfig {
        lr: 0.1,
        weight_decay: 0.01,
        ..AdamWConfig::default()
    };
    let mut opt = AdamW::new(params, cfg.clone()).unwrap();
    let mut want = [1.0f64, -2.0];
    let (mut m, mut v) = ([0f64; 2], [0f64; 2]);
    for k in 1..=2 {
        let loss = (w.as_tensor().sqr().unwrap().sum_all().unwrap() * 0.5).unwrap();
        let grads = loss.backward().unwrap();
        opt.step(&grads, cfg.lr).unwrap();
        for i in 0..2 {
            let g = want[i];
            want[i] *= 1.0 - cfg.lr * cfg.weight_decay;
            m[i] = cfg.beta1 * m[i] + (1.0 - cfg.beta1) * g;
            v[i] = cfg.beta2 * v[i] + (1.0 - cfg.beta2) * g * g;
            let bc1 = 1.0 - cfg.beta1.powi(k);
            let bc2 = 1.0 - cfg.beta2.powi(k);
            want[i] -= cfg.lr / bc1 * m[i] / (v[i].sqrt() / bc2.sqrt() + cfg.eps);
        }
        let got: Vec<f32> = w.as_tensor().to_vec1().unwrap();
        for i in 0..2 {
            assert!(
                (got[i] as f64 - want[i]).abs() < 1e-5,
                "step {k} w[{i}]: {} vs {}",
                got[i],
                want[i]
            );
        }
    }
    assert_eq!(opt.step_count(), 2);
    let names: Vec<String> = opt.state_tensors().into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, vec!["m.w".to_string(), "v.w".to_string()]);
}

#[test]
fn grad_clipping_scales_to_max_norm() {
    let w = var(&[3.0, 4.0]);
    let loss = w.as_tensor().sqr().unwrap().sum_all().unwrap(); // grad = 2w = (6, 8), norm 10
    let mut grads = loss.backward().unwrap();
    let params = vec![("w".to_string(), w.clone())];
    let norm = clip_grad_norm(&mut grads, &params, 1.0).unwrap();
    assert!((norm - 10.0).abs() < 1e-5);
    let g: Vec<f32> = grads.get(w.as_tensor()).unwrap().to_vec1().unwrap();
    let n = (g[0] * g[0] + g[1] * g[1]).sqrt();
    assert!((n - 1.0).abs() < 1e-5, "clipped norm {n}");
    // Below the limit nothing changes.
    let norm = clip_grad_norm(&mut grads, &params, 5.0).unwrap();
    assert!((norm - 1.0).abs() < 1e-5);
    let g2: Vec<f32> = grads.get(w.as_tensor()).unwrap().to_vec1().unwrap();
    assert_eq!(g, g2);
}

#[test]
fn ema_tracks_parameters() {
    let w = var(&[0.0]);
    let params = vec![("w".to_string(), w.clone())];
    let mut ema = Ema::new(&params, EmaConfig::default()).unwrap();
    let mut want = 0f64;
    for step in 0..5u64 {
        w.set(&Tensor::from_slice(&[step as f32 + 1.0], 1, &Device::Cpu).unwrap())
            .unwrap();
        ema.update(&params).unwrap();
        let d = EmaConfig::default().decay(step);
        want = d * want + (1.0 - d) * (step as f64 + 1.0);
        let got: Vec<f32> = ema.weights()[0].1.to_vec1().unwrap();
        assert!(
            (got[0] as f64 - want).abs() < 1e-6,
            "update {step}: {} vs {want}",
            got[0]
        );
    }
    assert_eq!(ema.updates(), 5);
}

#[test]
fn rng_is_deterministic_and_roughly_normal() {
    let mut a = SeededRng::new(7);
    let mut b = SeededRng::new(7);
    assert_eq!(a.normals(11), b.normals(11));
    assert_ne!(SeededRng::new(8).next_u64(), SeededRng::new(7).next_u64());
    let x = SeededRng::new(1).normals(20_000);
    let mean = x.iter().map(|&v| v as f64).sum::<f64>() / x.len() as f64;
    let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / x.len() as f64;
    assert!(
        mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
        "mean {mean}, var {var}"
    );
    let mut v: Vec<usize> = (0..50).collect();
    SeededRng::new(3).shuffle(&mut v);
    let mut s = v.clone();
    s.sort();
    assert_eq!(s, (0..50).collect::<Vec<_>>());
    assert_ne!(v, s);
    // State survives a JSON round trip.
    let mut r = SeededRng::new(9);
    r.next_u64();
    let mut r2: SeededRng = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    assert_eq!(r.next_u64(), r2.next_u64());
}

#[test]
fn seeded_init_is_reproducible_and_follows_hints() {
    let build = |seed| {
        let vm = VarMap::new();
        let vb = SeededVarMap::var_builder(&vm, seed, &Device::Cpu);
        candle_nn::linear(64, 32, vb.pp("l")).unwrap();
        let get = |n: &str| -> Vec<f32> {
            vm.data().lock().unwrap()[n]
                .as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap()
        };
        (get("l.weight"), get("l.bias"))
    };
    let (w, b) = build(1);
    assert_eq!((w.clone(), b.clone()), build(1));
    assert_ne!(w, build(2).0);
    // candle's linear: weight Kaiming normal (std = sqrt(2)/sqrt(fan_in)), bias U(±1/sqrt(fan_in)).
    let std = (w.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / w.len() as f64).sqrt();
    let want = 2f64.sqrt() / 8.0;
    assert!(
        (std - want).abs() < 0.15 * want,
        "weight std {std} vs {want}"
    );
    assert!(b.iter().all(|v| v.abs() <= 0.125 + 1e-6));
    assert!(b.iter().any(|v| v.abs() > 0.06));
}

/// The optimizer's moments and the EMA weights must not record a computation graph: each would
/// keep the previous step's tensors (and the gradients' graph) alive, so memory would grow with
/// every step of a long run.
#[test]
fn optimizer_and_ema_state_hold_no_graph() {
    let w = var(&[1.0, -2.0]);
    let mut params = BTreeMap::new();
    params.insert("w".to_string(), w.clone());
    let mut opt = AdamW::new(params, AdamWConfig::default()).unwrap();
    let list = vec![("w".to_string(), w.clone())];
    let mut ema = Ema::new(&list, EmaConfig::default()).unwrap();
    for _ in 0..3 {
        let loss = (w.as_tensor().sqr().unwrap().sum_all().unwrap() * 0.5).unwrap();
        let grads = loss.backward().unwrap();
        opt.step(&grads, 1e-2).unwrap();
        ema.update(&list).unwrap();
    }
    for (name, t) in opt.state_tensors() {
        assert!(!t.track_op(), "optimizer state {name} tracks a graph");
    }
    for (name, t) in ema.weights() {
        assert!(!t.track_op(), "EMA weight {name} tracks a graph");
    }
}

#[test]
fn the_fused_cpu_step_is_the_composed_tensor_ops_bit_for_bit() {
    // AdamW and the EMA run one pass per parameter on contiguous f32 CPU tensors; their values
    // must be exactly those of the tensor-op formulas (the path of every other tensor).
    let dev = Device::Cpu;
    let theta0 = Tensor::randn(0f32, 1.0, (37, 5), &dev).unwrap();
    let w = Var::from_tensor(&theta0).unwrap();
    let mut params = BTreeMap::new();
    params.insert("w".to_string(), w.clone());
    let cfg = AdamWConfig {
        lr: 3e-3,
        weight_decay: 0.1,
        ..AdamWConfig::default()
    };
    let mut opt = AdamW::new(params, cfg.clone()).unwrap();
    let list = vec![("w".to_string(), w.clone())];
    let mut ema = Ema::new(&list, EmaConfig::default()).unwrap();
    let (mut theta, mut m, mut v) = (
        theta0.clone(),
        theta0.zeros_like().unwrap(),
        theta0.zeros_like().unwrap(),
    );
    let mut avg = theta0.copy().unwrap();
    let target = Tensor::randn(0f32, 1.0, (37, 5), &dev).unwrap();
    for k in 1..=4 {
        let lr = cfg.lr * k as f64 / 4.0;
        let d = EmaConfig::default().decay(ema.updates());
        let loss = (w.as_tensor() - &target)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap();
        let grads = loss.backward().unwrap();
        let g = grads.get(w.as_tensor()).unwrap().clone();
        opt.step(&grads, lr).unwrap();
        ema.update(&list).unwrap();
        // The composed formulas, as AdamW::step and Ema::update write them.
        let bc1 = 1.0 - cfg.beta1.powi(k);
        let bc2_sqrt = (1.0 - cfg.beta2.powi(k)).sqrt();
        m = (m.affine(cfg.beta1, 0.0).unwrap() + g.affine(1.0 - cfg.beta1, 0.0).unwrap()).unwrap();
        v = (v.affine(cfg.beta2, 0.0).unwrap()
            + g.sqr().unwrap().affine(1.0 - cfg.beta2, 0.0).unwrap())
        .unwrap();
        let denom = v.sqrt().unwrap().affine(1.0 / bc2_sqrt, cfg.eps).unwrap();
        let upd = m.div(&denom).unwrap().affine(lr / bc1, 0.0).unwrap();
        theta = (theta.affine(1.0 - lr * cfg.weight_decay, 0.0).unwrap() - upd).unwrap();
        avg = if d == 0.0 {
            theta.copy().unwrap()
        } else {
            (avg.affine(d, 0.0).unwrap() + theta.affine(1.0 - d, 0.0).unwrap()).unwrap()
        };
        let same = |a: &Tensor, b: &Tensor| {
            let a: Vec<f32> = a.flatten_all().unwrap().to_vec1().unwrap();
            let b: Vec<f32> = b.flatten_all().unwrap().to_vec1().unwrap();
            a == b
        };
        assert!(same(w.as_tensor(), &theta), "step {k}: parameters");
        let state = opt.state_tensors();
        assert!(
            same(&state[0].1, &m) && same(&state[1].1, &v),
            "step {k}: moments"
        );
        assert!(same(&ema.weights()[0].1, &avg), "step {k}: EMA");
    }
}
