//! PPO learns: on a 2-D reaching task (no MuJoCo) an agent that starts at chance reaches the
//! target from almost every start after a few thousand updates' worth of steps.

use olx_core::env::{ArraySpec, Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_policy::error::PolicyError;
use olx_policy::ppo::{
    evaluate_ppo, train_ppo, ActorCritic, PpoConfig, AGENT_CONFIG, AGENT_WEIGHTS,
};

/// A point that must come within 0.1 of the origin; it starts on a circle of radius 0.8 at
/// an angle drawn from the seed, moves by the action (clipped to ±0.1 per axis) and has 40
/// steps.
struct Reach {
    spec: EnvSpec,
    p: [f64; 2],
    t: usize,
}

impl Reach {
    fn new() -> Self {
        Self {
            spec: EnvSpec {
                name: "Reach2D".into(),
                action: ArraySpec::new("action", vec![-0.1; 2], vec![0.1; 2]).unwrap(),
                observation: vec![ArraySpec::unbounded("proprio", 2)],
                control_hz: 10.0,
                max_steps: 40,
            },
            p: [0.0; 2],
            t: 0,
        }
    }
    fn obs(&self) -> Observation {
        Observation {
            proprio: self.p.to_vec(),
            ..Default::default()
        }
    }
}

impl Env for Reach {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        let angle = (seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64
            * std::f64::consts::TAU;
        self.p = [0.8 * angle.cos(), 0.8 * angle.sin()];
        self.t = 0;
        Ok(self.obs())
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let a = self.spec.action.clip(action);
        self.p[0] += a[0];
        self.p[1] += a[1];
        self.t += 1;
        let success = self.p[0].hypot(self.p[1]) < 0.1;
        let truncated = !success && self.t >= self.spec.max_steps;
        Ok(Step {
            obs: self.obs(),
            success,
            done: success || truncated,
            truncated,
            failure: None,
        })
    }
    fn observation(&self) -> Result<Observation, EnvError> {
        Ok(self.obs())
    }
    fn snapshot(&self) -> Result<EnvState, EnvError> {
        Err(EnvError::ForeignState("no snapshots".into()))
    }
    fn restore(&mut self, _: &EnvState) -> Result<Observation, EnvError> {
        Err(EnvError::ForeignState("no snapshots".into()))
    }
}

fn features(obs: &Observation) -> Vec<f32> {
    obs.proprio.iter().map(|&v| v as f32).collect()
}

/// Dense reward: progress toward the origin, and a bonus on success.
fn reward(obs: &Observation, step: &Step) -> f64 {
    let d = obs.proprio[0].hypot(obs.proprio[1]);
    -d + if step.success { 10.0 } else { 0.0 }
}

#[test]
fn ppo_learns_to_reach_the_target() {
    let mut envs: Vec<Reach> = (0..8).map(|_| Reach::new()).collect();
    let cfg = PpoConfig {
        total_steps: 8 * 64 * 30,
        n_steps: 64,
        minibatches: 4,
        epochs: 4,
        hidden: vec![32, 32],
        lr: 1e-3,
        ..PpoConfig::default()
    };
    let seeds: Vec<u64> = (1000..1040).collect();
    let mut curve = Vec::new();
    let (agent, report) = train_ppo(&mut envs, features, reward, &cfg, |it| {
        curve.push(it.success_rate)
    })
    .unwrap();
    assert_eq!(report.iterations.len(), 30);
    assert!(report.iterations.iter().all(|it| it.approx_kl.is_finite()));
    let mut env = Reach::new();
    let after = evaluate_ppo(&agent, &mut env, features, &seeds).unwrap();
    // Chance (the untrained, near-zero mean action) never reaches the target from 0.8 away.
    let untrained = {
        let cfg0 = PpoConfig {
            total_steps: 1,
            n_steps: 1,
            ..cfg.clone()
        };
        let mut one = vec![Reach::new()];
        let (a0, _) = train_ppo(&mut one, features, reward, &cfg0, |_| {}).unwrap();
        evaluate_ppo(&a0, &mut env, features, &seeds).unwrap()
    };
    assert!(untrained < 0.2, "untrained {untrained}");
    assert!(after >= 0.8, "after training {after}; curve {curve:?}");
    // Bad settings are named.
    let e = train_ppo(
        &mut envs,
        features,
        reward,
        &PpoConfig {
            minibatches: 0,
            ..cfg.clone()
        },
        |_| {},
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("minibatches"), "{e}");
    assert!(agent.act(&[0.0]).is_err());
}

#[test]
fn a_saved_agent_loads_back_to_the_same_actions_and_bad_folders_are_named() {
    let mut envs: Vec<Reach> = (0..4).map(|_| Reach::new()).collect();
    let cfg = PpoConfig {
        total_steps: 4 * 16 * 3,
        n_steps: 16,
        minibatches: 2,
        epochs: 2,
        hidden: vec![16, 16],
        ..PpoConfig::default()
    };
    let (agent, _) = train_ppo(&mut envs, features, reward, &cfg, |_| {}).unwrap();
    assert_eq!(agent.trained_steps(), 4 * 16 * 3);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("agent");
    agent.save(&path).unwrap();
    let back = ActorCritic::load(&path).unwrap();
    assert_eq!(back.config(), agent.config());
    for x in [[0.0f32, 0.0], [0.5, -0.3], [-0.8, 0.1]] {
        assert_eq!(back.act(&x).unwrap(), agent.act(&x).unwrap());
    }
    let mut env = Reach::new();
    let seeds: Vec<u64> = (0..10).collect();
    assert_eq!(
        evaluate_ppo(&back, &mut env, features, &seeds).unwrap(),
        evaluate_ppo(&agent, &mut env, features, &seeds).unwrap()
    );
    // Saving again replaces the folder whole.
    agent.save(&path).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["agent"]);

    // Another network's settings: the weights do not fit, by name.
    let json = path.join(AGENT_CONFIG);
    let text = std::fs::read_to_string(&json).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["hidden"] = serde_json::json!([16, 8]);
    std::fs::write(&json, v.to_string()).unwrap();
    let e = ActorCritic::load(&path).unwrap_err();
    assert!(
        matches!(e, PolicyError::TensorShapeMismatch { ref name, .. } if name.starts_with("actor.1.")),
        "{e}"
    );
    // A normalizer of the wrong width, truncated weights, and no folder at all.
    v["hidden"] = serde_json::json!([16, 16]);
    v["obs_dim"] = serde_json::json!(3);
    std::fs::write(&json, v.to_string()).unwrap();
    let e = ActorCritic::load(&path).unwrap_err();
    assert!(e.to_string().contains("normalizer"), "{e}");
    std::fs::write(&json, text).unwrap();
    let weights = path.join(AGENT_WEIGHTS);
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() / 2]).unwrap();
    let e = ActorCritic::load(&path).unwrap_err();
    assert!(matches!(e, PolicyError::CorruptFile { .. }), "{e}");
    let e = ActorCritic::load(&dir.path().join("none")).unwrap_err();
    assert!(matches!(e, PolicyError::MissingFile { .. }), "{e}");
}

/// Environments step in parallel, yet a run repeats bit for bit on any thread count: the
/// weights are seeded, and seeds go to the ended episodes in environment order, whichever
/// thread finishes first.
#[test]
fn a_run_repeats_exactly_whatever_the_thread_count() {
    let cfg = PpoConfig {
        total_steps: 6 * 16 * 3,
        n_steps: 16,
        minibatches: 2,
        epochs: 2,
        hidden: vec![16],
        ..PpoConfig::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut envs: Vec<Reach> = (0..6).map(|_| Reach::new()).collect();
            let (agent, report) = train_ppo(&mut envs, features, reward, &cfg, |_| {}).unwrap();
            let episodes: Vec<(usize, u64, u64)> = report
                .iterations
                .iter()
                .map(|it| {
                    (
                        it.episodes,
                        it.mean_return.to_bits(),
                        it.approx_kl.to_bits(),
                    )
                })
                .collect();
            (agent.act(&[0.3, 0.4]).unwrap(), episodes)
        })
    };
    assert_eq!(run(1), run(2));
}
