//! Proofs that the diffusion machinery learns, on toy tasks with the MLP denoiser (CPU, seeded).

use candle_core::Device;
use olx_policy::config::TrainConfig;
use olx_policy::policy::{EnvObs, Policy};
use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
use olx_policy::train::toy::{clock_task, history_task, reach_task};
use olx_policy::train::{Episode, InMemoryEpisodes, Trainer};

fn quick_cfg(epochs: usize, batch: usize) -> TrainConfig {
    let mut c = TrainConfig::laptop();
    c.num_epochs = epochs;
    c.batch_size = batch;
    c.val_batch_size = 64;
    c.warmup_steps = 50;
    c.optimizer.lr = 3e-3;
    c.ema.max_value = 0.99;
    c.val_every = epochs;
    c.checkpoint_every = epochs;
    c.top_k = 1;
    c.progress = false;
    c
}

/// Trains an MLP policy and loads it back from the `latest` checkpoint.
fn train_policy(
    episodes: Vec<Episode>,
    obs_dim: usize,
    action_dim: usize,
    t_o: usize,
    t_p: usize,
    cfg: TrainConfig,
    dir: &std::path::Path,
) -> (Policy<MlpDenoiserConfig>, Vec<f64>) {
    let horizon = t_o + t_p - 1;
    let src = InMemoryEpisodes::new(episodes, obs_dim, action_dim, t_o, horizon, t_p - 1).unwrap();
    let mut m = MlpDenoiserConfig::small(t_o, horizon, action_dim, obs_dim);
    m.hidden = 256;
    let mut trainer = Trainer::new(m, cfg, &src, dir, Device::Cpu).unwrap();
    let report = trainer.train(&src, None, None).unwrap();
    let losses = report.history.iter().map(|r| r.train_loss).collect();
    let policy = Policy::<MlpDenoiserConfig>::load(&report.latest).unwrap();
    (policy, losses)
}

/// Rolls the policy along held-out episodes (all in one batch) and returns the MSE of the first
/// executed action against the episode's action at each step.
fn rollout_mse(
    policy: &mut Policy<MlpDenoiserConfig>,
    episodes: &[Episode],
    obs_dim: usize,
    action_dim: usize,
) -> f64 {
    let len = episodes[0].action.len() / action_dim;
    policy.reset(episodes.len());
    policy.set_seed(5);
    let (mut se, mut n) = (0f64, 0usize);
    for t in 0..len {
        let obs: Vec<EnvObs> = episodes
            .iter()
            .map(|e| EnvObs::low_dim(e.obs[t * obs_dim..(t + 1) * obs_dim].to_vec()))
            .collect();
        let chunk = policy.act(&obs).unwrap();
        for (i, e) in episodes.iter().enumerate() {
            for (a, b) in chunk
                .action(i, 0)
                .iter()
                .zip(&e.action[t * action_dim..(t + 1) * action_dim])
            {
                se += ((a - b) as f64).powi(2);
                n += 1;
            }
        }
    }
    se / n as f64
}

#[test]
fn long_context_beats_short_context_on_history_task() {
    let dir = tempfile::tempdir().unwrap();
    let (len, period) = (24, 8);
    let train = history_task(60, len, period, 1);
    let test = history_task(48, len, period, 2);
    let mean = train
        .iter()
        .flat_map(|e| e.action.iter())
        .map(|&a| a as f64)
        .sum::<f64>()
        / train.iter().map(|e| e.action.len()).sum::<usize>() as f64;
    let mean_mse = test
        .iter()
        .flat_map(|e| e.action.iter())
        .map(|&a| (a as f64 - mean).powi(2))
        .sum::<f64>()
        / test.iter().map(|e| e.action.len()).sum::<usize>() as f64;
    let cfg = quick_cfg(20, 64);
    let (mut p8, _) = train_policy(
        train.clone(),
        3,
        1,
        8,
        4,
        cfg.clone(),
        &dir.path().join("to8"),
    );
    let (mut p2, _) = train_policy(train, 3, 1, 2, 4, cfg, &dir.path().join("to2"));
    let mse8 = rollout_mse(&mut p8, &test, 3, 1);
    let mse2 = rollout_mse(&mut p2, &test, 3, 1);
    eprintln!(
        "held-out action MSE: T_o=8 {mse8:.4}, T_o=2 {mse2:.4}, mean predictor {mean_mse:.4}"
    );
    assert!(
        mse8 < 0.5 * mse2,
        "T_o=8 ({mse8}) must clearly beat T_o=2 ({mse2})"
    );
    assert!(
        mse2 < 0.8 * mean_mse,
        "T_o=2 ({mse2}) must beat the mean ({mean_mse})"
    );
    assert!(
        mse8 < 0.25 * mean_mse,
        "T_o=8 ({mse8}) must beat the mean ({mean_mse})"
    );
}

#[test]
fn overfits_a_handful_of_trajectories() {
    let dir = tempfile::tempdir().unwrap();
    let episodes = reach_task(3, 8, 3);
    let var = {
        let a: Vec<f64> = episodes
            .iter()
            .flat_map(|e| e.action.iter().map(|&x| x as f64))
            .collect();
        let m = a.iter().sum::<f64>() / a.len() as f64;
        a.iter().map(|x| (x - m).powi(2)).sum::<f64>() / a.len() as f64
    };
    let (t_o, t_p) = (2, 4);
    let mut cfg = quick_cfg(300, 8);
    cfg.warmup_steps = 20;
    cfg.optimizer.lr = 6e-3;
    let (mut policy, losses) = train_policy(episodes.clone(), 2, 2, t_o, t_p, cfg, dir.path());
    let first = losses[0];
    let last = *losses.last().unwrap();
    let mse = rollout_mse(&mut policy, &episodes, 2, 2);
    eprintln!(
        "overfit: loss {first:.4} -> {last:.4}, rollout MSE {mse:.5} (action variance {var:.3})"
    );
    assert!(
        last < 0.2 * first,
        "loss must fall towards zero: first {first}, last {last}"
    );
    assert!(
        mse < 0.1 * var,
        "DDIM samples must reproduce training actions: MSE {mse}, variance {var}"
    );
}

#[test]
fn executed_slice_is_the_future_actions() {
    let dir = tempfile::tempdir().unwrap();
    let len = 10;
    let episodes = clock_task(16, len, 4);
    let (t_o, t_p) = (3, 4);
    let horizon = t_o + t_p - 1;
    let cfg = quick_cfg(60, 32);
    let (mut policy, _) = train_policy(episodes.clone(), 2, 2, t_o, t_p, cfg, dir.path());
    policy.set_exec_horizon(t_p).unwrap();
    let dt = 1.0 / len as f64;
    // Mean |error| of the executed slice and of the past tokens against the clock shifted by
    // s ∈ {−1, 0, +1} steps: the true alignment (s = 0) must fit best, and well.
    let (mut exec_err, mut past_err) = ([0f64; 3], [0f64; 3]);
    let (mut n_exec, mut n_past) = (0usize, 0usize);
    for ep in episodes.iter().take(4) {
        policy.reset(1);
        for t in 0..=len - t_p {
            let pred = policy
                .predict_subset(&[0], &[EnvObs::low_dim(ep.obs[2 * t..2 * t + 2].to_vec())])
                .unwrap();
            assert_eq!(pred.exec_start, t_o - 1);
            assert_eq!((pred.full.steps, pred.exec.steps), (horizon, t_p));
            if t + 1 < t_o {
                continue; // history still padded with the first frame
            }
            for k in 0..t_p {
                let a = pred.exec.action(0, k)[0] as f64;
                assert_eq!(pred.exec.action(0, k), pred.full.action(0, t_o - 1 + k));
                for (j, s) in [-1.0, 0.0, 1.0].iter().enumerate() {
                    exec_err[j] += (a - ((t + k) as f64 + s) * dt).abs();
                }
                n_exec += 1;
            }
            for k in 0..t_o - 1 {
                let a = pred.full.action(0, k)[0] as f64;
                for (j, s) in [-1.0, 0.0, 1.0].iter().enumerate() {
                    past_err[j] += (a - ((t + k + 1 - t_o) as f64 + s) * dt).abs();
                }
                n_past += 1;
            }
        }
    }
    let exec_err = exec_err.map(|e| e / n_exec as f64 / dt);
    let past_err = past_err.map(|e| e / n_past as f64 / dt);
    eprintln!("clock task, mean error in steps for shifts -1/0/+1: executed {exec_err:.3?}, past {past_err:.3?}");
    for (what, e) in [("executed slice", exec_err), ("past tokens", past_err)] {
        assert!(
            e[1] < 0.5 && e[1] < 0.6 * e[0].min(e[2]),
            "{what} misaligned: {e:?}"
        );
    }
}
