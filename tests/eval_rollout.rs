//! The rollout loop on a mock 1-D environment: queue refills, batching, history padding,
//! determinism over thread counts, failure modes, latency and interpolation.

mod eval_support;

use eval_support::{plan, t_of, PointEnv};
use olx::eval::{rollout, Chunk, ChunkPolicy, EvalError, HistoryPolicy, RolloutConfig};
use olx_core::env::Observation;

/// A planning policy that records every call: (slot, step counter of the frame).
#[derive(Default)]
struct Recorder {
    chunk_len: usize,
    n_envs: usize,
    calls: Vec<Vec<(usize, usize)>>,
    observed: Vec<Vec<(usize, usize)>>,
    resets: Vec<usize>,
    /// Small deterministic "noise" added to actions, from a seeded LCG (to test determinism).
    noise: Option<u64>,
}

impl Recorder {
    fn new(chunk_len: usize) -> Self {
        Self {
            chunk_len,
            ..Self::default()
        }
    }
    fn lcg(&mut self) -> f64 {
        let s = self.noise.get_or_insert(0);
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.04
    }
}

impl ChunkPolicy for Recorder {
    fn n_obs_steps(&self) -> usize {
        1
    }
    fn reset(&mut self, n_envs: usize) -> Result<(), EvalError> {
        self.n_envs = n_envs;
        Ok(())
    }
    fn reset_env(&mut self, env: usize) -> Result<(), EvalError> {
        if env >= self.n_envs {
            return Err(EvalError::EnvIndex {
                index: env,
                n_envs: self.n_envs,
            });
        }
        self.resets.push(env);
        Ok(())
    }
    fn set_seed(&mut self, seed: u64) {
        if self.noise.is_some() {
            self.noise = Some(seed);
        }
    }
    fn observe(&mut self, envs: &[usize], obs: &[&Observation]) -> Result<(), EvalError> {
        self.observed
            .push(envs.iter().zip(obs).map(|(&e, o)| (e, t_of(o))).collect());
        Ok(())
    }
    fn act_subset(
        &mut self,
        envs: &[usize],
        obs: &[&Observation],
    ) -> Result<Vec<Chunk>, EvalError> {
        self.calls
            .push(envs.iter().zip(obs).map(|(&e, o)| (e, t_of(o))).collect());
        let mut out = Vec::new();
        for o in obs {
            let mut c = plan(o, self.chunk_len);
            if self.noise.is_some() {
                for a in &mut c {
                    a[0] += self.lcg();
                }
            }
            out.push(c);
        }
        Ok(out)
    }
}

fn envs(n: usize, max_steps: usize, moving_goal: bool) -> Vec<PointEnv> {
    (0..n)
        .map(|_| PointEnv::new(max_steps, moving_goal))
        .collect()
}

fn cfg(t_exec: usize) -> RolloutConfig {
    RolloutConfig {
        t_exec,
        ..RolloutConfig::default()
    }
}

#[test]
fn queue_is_refilled_exactly_every_t_exec_steps() {
    for t_exec in [1, 3, 5, 15] {
        let mut envs = envs(3, 40, false);
        let mut p = Recorder::new(15);
        let seeds = [0, 1, 2, 3, 4];
        let out = rollout(&mut envs, &mut p, &seeds, &cfg(t_exec)).unwrap();
        assert_eq!(out.episodes.len(), seeds.len());
        // Per slot, queries come at t = 0 (a new episode) or T_exec after the previous one.
        let mut last: Vec<Option<usize>> = vec![None; 3];
        for call in &p.calls {
            for &(slot, t) in call {
                if t != 0 {
                    assert_eq!(
                        Some(t),
                        last[slot].map(|l| l + t_exec),
                        "slot {slot}, T_exec {t_exec}"
                    );
                }
                last[slot] = Some(t);
            }
        }
        let queries: usize = p.calls.iter().map(Vec::len).sum();
        let expected: usize = out.episodes.iter().map(|e| e.steps.div_ceil(t_exec)).sum();
        assert_eq!(queries, expected, "T_exec = {t_exec}");
        assert_eq!(out.stats.queried_envs, expected);
        // Frames that did not trigger a query were observed, each exactly once.
        let observed: usize = p.observed.iter().map(Vec::len).sum();
        let frames: usize = out.episodes.iter().map(|e| e.steps).sum();
        // Every frame but the final one of an episode goes to act or observe.
        assert!(observed > 0 || t_exec == 1);
        assert_eq!(queries + observed, frames, "T_exec = {t_exec}");
        assert_eq!(p.resets.len(), seeds.len());
    }
}

#[test]
fn one_batched_call_for_exactly_the_envs_that_need_actions() {
    // Identical episodes (same seed, 40 steps, no success): slots stay in lockstep, so every
    // refill is one call serving all slots.
    let mut lock = envs(4, 40, false);
    let mut p = Recorder::new(15);
    let out = rollout(&mut lock, &mut p, &[7, 7, 7, 7], &cfg(4)).unwrap();
    assert!(out.episodes.iter().all(|e| e.steps == 40 && !e.success));
    assert_eq!(p.calls.len(), 10);
    for call in &p.calls {
        let slots: Vec<usize> = call.iter().map(|&(e, _)| e).collect();
        assert_eq!(slots, vec![0, 1, 2, 3]);
    }
    // Mixed episode lengths: each call holds distinct slots, all of which are at a refill point.
    let mut mixed = envs(3, 30, true);
    let mut p = Recorder::new(15);
    let seeds: Vec<u64> = (0..9).collect();
    let batched = rollout(&mut mixed, &mut p, &seeds, &cfg(3)).unwrap();
    for call in &p.calls {
        let mut slots: Vec<usize> = call.iter().map(|&(e, _)| e).collect();
        slots.dedup();
        assert_eq!(
            slots.len(),
            call.len(),
            "a slot asked twice in one call: {call:?}"
        );
    }
    assert!(
        batched.stats.policy_calls < batched.stats.queried_envs,
        "{:?}",
        batched.stats
    );
    // Unbatched mode: one call per env and refill, same episodes.
    let mut p1 = Recorder::new(15);
    let unbatched = rollout(
        &mut mixed,
        &mut p1,
        &seeds,
        &RolloutConfig {
            batched: false,
            ..cfg(3)
        },
    )
    .unwrap();
    assert_eq!(unbatched.stats.policy_calls, unbatched.stats.queried_envs);
    assert!(p1.calls.iter().all(|c| c.len() == 1));
    assert_eq!(unbatched.episodes, batched.episodes);
}

#[test]
fn history_is_padded_with_the_first_frame_and_holds_consecutive_frames() {
    let t_o = 3;
    let t_exec = 4;
    let mut seen: Vec<Vec<usize>> = Vec::new();
    let mut p = HistoryPolicy::new(t_o, |_env, h: &[Observation]| {
        seen.push(h.iter().map(t_of).collect());
        Ok(plan(h.last().unwrap(), 15))
    });
    let mut e = envs(1, 13, false);
    rollout(&mut e, &mut p, &[3], &cfg(t_exec)).unwrap();
    drop(p);
    assert_eq!(
        seen,
        vec![
            vec![0, 0, 0],
            vec![2, 3, 4],
            vec![6, 7, 8],
            vec![10, 11, 12]
        ]
    );

    // A new episode in the same slot starts a fresh padded history.
    let mut seen: Vec<Vec<usize>> = Vec::new();
    let mut p = HistoryPolicy::new(2, |_env, h: &[Observation]| {
        seen.push(h.iter().map(t_of).collect());
        Ok(plan(h.last().unwrap(), 15))
    });
    rollout(&mut e, &mut p, &[3, 4], &cfg(5)).unwrap();
    drop(p);
    assert_eq!(seen[0], vec![0, 0]);
    assert_eq!(seen[1], vec![4, 5]);
    assert_eq!(seen[3], vec![0, 0], "{seen:?}");
}

#[test]
fn long_open_loop_fails_where_closed_loop_succeeds() {
    let seeds: Vec<u64> = (0..8).collect();
    let run = |t_exec| {
        let mut e = envs(4, 60, true);
        let mut p =
            HistoryPolicy::new(1, |_, h: &[Observation]| Ok(plan(&h[0], 15))).with_chunk_len(15);
        rollout(&mut e, &mut p, &seeds, &cfg(t_exec))
            .unwrap()
            .episodes
    };
    let closed = run(1);
    assert!(
        closed.iter().all(|e| e.success && e.failure.is_none()),
        "{closed:?}"
    );
    let open = run(12);
    assert!(
        open.iter()
            .all(|e| !e.success && e.failure.as_deref() == Some("fell_off")),
        "{open:?}"
    );
    // Outcomes come in seed order.
    assert_eq!(open.iter().map(|e| e.seed).collect::<Vec<_>>(), seeds);
}

#[test]
fn time_limit_is_a_timeout() {
    let mut e = envs(2, 1000, false);
    let mut p = Recorder::new(15);
    let out = rollout(
        &mut e,
        &mut p,
        &[0, 1, 2],
        &RolloutConfig {
            max_steps: Some(7),
            ..cfg(2)
        },
    )
    .unwrap();
    for ep in &out.episodes {
        assert_eq!(
            (ep.success, ep.steps, ep.failure.as_deref()),
            (false, 7, Some("timeout"))
        );
    }
    // The env's own limit (truncated) is reported the same way.
    let mut e = envs(1, 5, false);
    let out = rollout(&mut e, &mut p, &[0], &cfg(2)).unwrap();
    assert_eq!(
        (out.episodes[0].steps, out.episodes[0].failure.as_deref()),
        (5, Some("timeout"))
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let seeds: Vec<u64> = (0..12).collect();
    let run = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut e = envs(5, 50, true);
            let mut p = Recorder {
                noise: Some(0),
                ..Recorder::new(15)
            };
            let c = RolloutConfig {
                policy_seed: seed,
                ..cfg(3)
            };
            let out = rollout(&mut e, &mut p, &seeds, &c).unwrap();
            let logs: Vec<Vec<Vec<f64>>> = e.into_iter().map(|e| e.log).collect();
            (out, p.calls, logs)
        })
    };
    let a = run(1, 42);
    let b = run(2, 42);
    assert_eq!(a, b);
    // The noise matters (the comparison could fail): another policy seed changes the actions.
    let c = run(2, 7);
    assert_ne!(a.2, c.2);
}

#[test]
fn t_exec_longer_than_the_chunk_is_a_clear_error() {
    let mut e = envs(2, 20, false);
    // Declared chunk length: rejected before any step.
    let mut p = HistoryPolicy::new(1, |_, h: &[Observation]| Ok(plan(&h[0], 4))).with_chunk_len(4);
    match rollout(&mut e, &mut p, &[0], &cfg(5)) {
        Err(EvalError::ChunkTooShort {
            len: 4,
            t_exec: 5,
            needed: 5,
            ..
        }) => {}
        other => panic!("expected ChunkTooShort, got {other:?}"),
    }
    // Undeclared: the first short chunk is rejected, and the message names the numbers.
    let mut p = HistoryPolicy::new(1, |_, h: &[Observation]| Ok(plan(&h[0], 4)));
    let err = rollout(&mut e, &mut p, &[0], &cfg(6)).unwrap_err();
    assert!(
        matches!(
            err,
            EvalError::ChunkTooShort {
                len: 4,
                t_exec: 6,
                ..
            }
        ),
        "{err:?}"
    );
    let msg = err.to_string();
    assert!(msg.contains('4') && msg.contains("T_exec = 6"), "{msg}");
    // Other bad settings.
    assert!(matches!(
        rollout(&mut e, &mut p, &[0], &cfg(0)),
        Err(EvalError::InvalidConfig {
            field: "t_exec",
            ..
        })
    ));
    let lat = RolloutConfig {
        latency_steps: 3,
        ..cfg(3)
    };
    assert!(matches!(
        rollout(&mut e, &mut p, &[0], &lat),
        Err(EvalError::InvalidConfig {
            field: "latency_steps",
            ..
        })
    ));
    let mut none: Vec<PointEnv> = Vec::new();
    assert!(matches!(
        rollout(&mut none, &mut p, &[0], &cfg(1)),
        Err(EvalError::InvalidConfig {
            field: "n_envs",
            ..
        })
    ));
    // A policy error comes through.
    let mut bad = HistoryPolicy::new(1, |_, _: &[Observation]| {
        Err(eval_support::policy_err("no weights"))
    });
    let err = rollout(&mut e, &mut bad, &[0], &cfg(1)).unwrap_err();
    assert!(err.to_string().contains("no weights"), "{err}");
}

/// A policy whose chunk computed at step `t` is `[100·t + j]` (never moves the point much).
fn stamp_policy() -> HistoryPolicy<impl FnMut(usize, &[Observation]) -> Result<Chunk, EvalError>> {
    HistoryPolicy::new(1, |_, h: &[Observation]| {
        let t = t_of(&h[0]) as f64;
        Ok((0..15)
            .map(|j| vec![1e-3 * (100.0 * t + j as f64)])
            .collect())
    })
}

#[test]
fn latency_applies_each_chunk_k_steps_late() {
    let mut e = envs(1, 13, false);
    let mut p = stamp_policy();
    rollout(
        &mut e,
        &mut p,
        &[0],
        &RolloutConfig {
            latency_steps: 1,
            ..cfg(4)
        },
    )
    .unwrap();
    let applied: Vec<f64> = e[0].log.iter().map(|a| (a[0] * 1e3).round()).collect();
    // First chunk (t = 0) runs 0..3; the chunk asked at t = 3 runs from its action 1 at t = 4.
    assert_eq!(
        applied,
        vec![0., 1., 2., 3., 301., 302., 303., 304., 701., 702., 703., 704., 1101.]
    );
}

#[test]
fn transition_interpolation_ramps_from_the_last_action() {
    let mut e = envs(1, 8, false);
    let mut p = stamp_policy();
    // 180 ms at 10 Hz → a 2-step ramp towards action 2 of the new chunk.
    rollout(
        &mut e,
        &mut p,
        &[0],
        &RolloutConfig {
            transition_ms: Some(180.0),
            ..cfg(4)
        },
    )
    .unwrap();
    let applied: Vec<f64> = e[0].log.iter().map(|a| a[0] * 1e3).collect();
    let last = 3.0;
    let target = 402.0;
    let expected = [
        0.0,
        1.0,
        2.0,
        3.0,
        last + (target - last) / 3.0,
        last + 2.0 * (target - last) / 3.0,
        402.0,
        403.0,
    ];
    for (a, b) in applied.iter().zip(&expected) {
        assert!((a - b).abs() < 1e-9, "{applied:?} vs {expected:?}");
    }
    assert_eq!(applied.len(), expected.len());
}

/// `DiffusionAdapter::observe` appends frames without sampling: the chunk after
/// act, observe, observe, act equals that of a `Policy` whose history was built by predictions
/// on the same frames (the old, discarded-DDIM behaviour), bit for bit.
#[test]
fn diffusion_adapter_observe_builds_the_same_history_as_predictions() {
    use olx::eval::{DiffusionAdapter, PolicyInputs};
    use olx_policy::config::TrainConfig;
    use olx_policy::policy::{EnvObs, Policy};
    use olx_policy::train::mlp_denoiser::MlpDenoiserConfig;
    use olx_policy::train::toy::reach_task;
    use olx_policy::train::{InMemoryEpisodes, Trainer};

    let (t_o, horizon) = (3, 6);
    let dir = tempfile::tempdir().unwrap();
    let src = InMemoryEpisodes::new(reach_task(4, 12, 1), 2, 2, t_o, horizon, 3).unwrap();
    let mut model = MlpDenoiserConfig::small(t_o, horizon, 2, 2);
    model.hidden = 32;
    let mut tc = TrainConfig::laptop();
    tc.num_epochs = 1;
    tc.batch_size = 8;
    tc.progress = false;
    let ckpt = Trainer::new(model, tc, &src, dir.path(), candle_core::Device::Cpu)
        .unwrap()
        .train(&src, None, None)
        .unwrap()
        .latest;
    let obs = |k: usize| Observation {
        proprio: vec![0.1 * k as f64, 1.0 - 0.05 * k as f64],
        ..Default::default()
    };
    let mut adapter = DiffusionAdapter::new(
        Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap(),
        PolicyInputs::default(),
    )
    .unwrap();
    adapter.reset(1).unwrap();
    adapter.reset_env(0).unwrap();
    adapter.act_subset(&[0], &[&obs(0)]).unwrap();
    adapter.observe(&[0], &[&obs(1)]).unwrap();
    adapter.observe(&[0], &[&obs(2)]).unwrap();
    adapter.set_seed(5);
    let got = adapter.act_subset(&[0], &[&obs(3)]).unwrap();

    let mut reference = Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap();
    reference
        .set_exec_horizon(reference.max_exec_horizon())
        .unwrap();
    reference.reset(1);
    let f = |k: usize| {
        EnvObs::low_dim(vec![
            (0.1 * k as f64) as f32,
            (1.0 - 0.05 * k as f64) as f32,
        ])
    };
    for k in 0..3 {
        reference.act(&[f(k)]).unwrap();
    }
    reference.set_seed(5);
    let want = reference.act(&[f(3)]).unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].len(), want.steps);
    for (k, a) in got[0].iter().enumerate() {
        let w: Vec<f64> = want.action(0, k).iter().map(|&v| f64::from(v)).collect();
        assert_eq!(a, &w, "action {k}");
    }
    // With query_frames_only the observed frames are dropped: another context, another chunk.
    let mut strided = DiffusionAdapter::new(
        Policy::<MlpDenoiserConfig>::load(&ckpt).unwrap(),
        PolicyInputs::default(),
    )
    .unwrap()
    .query_frames_only(true);
    strided.reset(1).unwrap();
    strided.act_subset(&[0], &[&obs(0)]).unwrap();
    strided.observe(&[0], &[&obs(1)]).unwrap();
    strided.observe(&[0], &[&obs(2)]).unwrap();
    strided.set_seed(5);
    assert_ne!(strided.act_subset(&[0], &[&obs(3)]).unwrap(), got);
}
