//! The non-Markovian FurnitureSimOneLeg expert: it is *not* re-creatable from the newest
//! frames (its hidden state shows), it is deterministic per seed, its actions stay in the
//! action spec, and its config is validated and round-trips through JSON.

use olx_core::env::{Env, Observation};
use olx_experts::furniture::non_markovian::OneLegMode;
use olx_experts::furniture::{NonMarkovianOneLegConfig, NonMarkovianOneLegExpert};
use olx_experts::Expert;
use olx_tasks::furniture::FurnitureOneLeg;

fn run(seed: u64, steps: usize) -> (Vec<Observation>, Vec<Vec<f64>>, Vec<OneLegMode>) {
    let mut env = FurnitureOneLeg::new().unwrap();
    let mut expert = NonMarkovianOneLegExpert::new(NonMarkovianOneLegConfig::default()).unwrap();
    expert.reset(seed);
    let mut obs = vec![env.reset(seed).unwrap()];
    let (mut actions, mut modes) = (Vec::new(), Vec::new());
    for _ in 0..steps {
        let a = expert.act(&obs);
        modes.push(expert.last_mode());
        assert!(env.spec().action.contains(&a), "{a:?}");
        let s = env.step(&a).unwrap();
        actions.push(a);
        obs.push(s.obs);
        if s.done {
            break;
        }
    }
    (obs, actions, modes)
}

#[test]
fn a_fresh_expert_given_the_last_two_frames_acts_differently() {
    let (obs, actions, modes) = run(3, 260);
    // Sticky waits happened in this stretch (the pre-assembly's pushes).
    assert!(modes.contains(&OneLegMode::Sticky), "{modes:?}");
    let mut differing = 0;
    for (k, a) in actions.iter().enumerate() {
        let mut fresh = NonMarkovianOneLegExpert::new(NonMarkovianOneLegConfig::default()).unwrap();
        fresh.reset(3);
        let b = fresh.act(&obs[k.saturating_sub(1)..=k]);
        if &b != a {
            differing += 1;
        }
    }
    assert!(
        differing > 20,
        "only {differing} of {} actions depend on hidden state",
        actions.len()
    );
}

#[test]
fn episodes_repeat_per_seed_and_differ_across_seeds() {
    let (_, a, _) = run(5, 120);
    let (_, b, _) = run(5, 120);
    assert_eq!(a, b);
    let (_, c, _) = run(6, 120);
    assert_ne!(a, c);
}

#[test]
fn configs_are_validated_and_round_trip() {
    let c = NonMarkovianOneLegConfig::default();
    c.validate().unwrap();
    NonMarkovianOneLegConfig::none().validate().unwrap();
    let json = serde_json::to_string(&c).unwrap();
    let back: NonMarkovianOneLegConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back, c);
    let partial: NonMarkovianOneLegConfig =
        serde_json::from_str(r#"{"sticky": {"enabled": false}}"#).unwrap();
    assert!(!partial.sticky.enabled && partial.latent_plan.enabled);
    let mut bad = c.clone();
    bad.latent_plan.fine_pos = -0.001;
    assert!(NonMarkovianOneLegExpert::new(bad).is_err());
    let mut bad = c.clone();
    bad.sticky.push_to_lift = [16, 9];
    assert!(bad.validate().is_err());
    let mut bad = c;
    bad.alignment.pick_steps = [0, 10];
    assert!(bad.validate().is_err());
    // Unreadable input gives the fallback, never a panic.
    let mut e = NonMarkovianOneLegExpert::new(NonMarkovianOneLegConfig::default()).unwrap();
    assert_eq!(e.act(&[]).len(), 10);
    assert_eq!(e.last_mode(), OneLegMode::Fallback);
}
