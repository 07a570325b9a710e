//! The Markovian Kitchen expert: it completes a subtask (light, slide, kettle) and returns home
//! (the stage advances),
//! is re-creatable from the newest frame (Markovian) and deterministic, stays within the
//! action spec, and its phase record flags re-entered phases.

use olx_core::env::{Env, Observation};
use olx_experts::kitchen::{KitchenExpert, KitchenPhase};
use olx_experts::Expert;
use olx_tasks::kitchen::{load_model, Kitchen, KitchenConfig, Plan, Subtask};
use proptest::prelude::*;

/// Runs the expert on `task` alone from the reset state for at most `steps` steps; returns the
/// observations (first at the reset) and actions, and whether the stage advanced.
fn run(
    task: Subtask,
    seed: u64,
    steps: usize,
) -> (Vec<Observation>, Vec<Vec<f64>>, bool, KitchenExpert) {
    let model = load_model().unwrap();
    let config = KitchenConfig {
        max_steps: steps,
        end_on_success: false,
        ..KitchenConfig::default()
    };
    let mut env = Kitchen::with_model(config, model.clone()).unwrap();
    env.reset(seed).unwrap();
    let home = env.data().qpos().to_vec();
    let mut obs = vec![env
        .reset_with(seed, Plan::starting_with(task), &home)
        .unwrap()];
    let mut expert = KitchenExpert::new(&model).unwrap();
    expert.reset(seed);
    let mut actions = Vec::new();
    for _ in 0..steps {
        let a = expert.act(&obs);
        let s = env.step(&a).unwrap();
        assert!(s.failure.is_none(), "{:?}", s.failure);
        actions.push(a);
        obs.push(s.obs);
        if env.current_subtask() != Some(task) {
            return (obs, actions, true, expert);
        }
    }
    (obs, actions, false, expert)
}

#[test]
fn light_is_flipped_and_the_arm_returns_home() {
    let (obs, _, advanced, expert) = run(Subtask::Light, 3, 200);
    assert!(
        advanced,
        "the stage did not advance in {} steps",
        obs.len() - 1
    );
    assert!(Subtask::Light.is_done(&obs.last().unwrap().privileged[21..51]));
    // The phases come in the state machine's order.
    let phases: Vec<KitchenPhase> = expert.visited().iter().map(|v| v.1).collect();
    use KitchenPhase::*;
    let order = [PreGrasp, Grasp, Manipulate, Retreat, Home];
    let mut next = 0;
    for p in &phases {
        if next < order.len() && *p == order[next] {
            next += 1;
        }
    }
    assert_eq!(next, order.len(), "phases {phases:?}");
}

#[test]
fn slide_cabinet_is_opened_and_the_arm_returns_home() {
    let (obs, _, advanced, _) = run(Subtask::Slide, 4, 220);
    assert!(
        advanced,
        "the stage did not advance in {} steps",
        obs.len() - 1
    );
}

#[test]
fn kettle_is_carried_to_the_back_burner_and_the_arm_returns_home() {
    let (obs, _, advanced, expert) = run(Subtask::Kettle, 6, 160);
    assert!(
        advanced,
        "the stage did not advance in {} steps",
        obs.len() - 1
    );
    let q = &obs.last().unwrap().privileged[21..51];
    assert!(Subtask::Kettle.is_done(q), "kettle at {:?}", &q[23..30]);
    let phases: Vec<KitchenPhase> = expert.visited().iter().map(|v| v.1).collect();
    for p in [
        KitchenPhase::Lift,
        KitchenPhase::Carry,
        KitchenPhase::Lower,
        KitchenPhase::Release,
    ] {
        assert!(phases.contains(&p), "{p:?} missing from {phases:?}");
    }
}

#[test]
fn expert_is_markovian_deterministic_and_bounded() {
    let (obs, actions, _, _) = run(Subtask::Microwave, 5, 90);
    let model = load_model().unwrap();
    for (t, a) in actions.iter().enumerate() {
        assert_eq!(a.len(), 9);
        assert!(a.iter().all(|v| v.is_finite() && v.abs() <= 1.0), "{a:?}");
        // A fresh expert given only the newest frame (or the last two) acts identically.
        let mut fresh = KitchenExpert::new(&model).unwrap();
        assert_eq!(&fresh.act(&obs[t..=t]), a, "step {t}");
        let from = t.saturating_sub(1);
        assert_eq!(&fresh.act(&obs[from..=t]), a, "step {t}");
    }
    // The same seed gives the same episode.
    let (obs2, actions2, _, _) = run(Subtask::Microwave, 5, 90);
    assert_eq!(actions, actions2);
    assert_eq!(obs, obs2);
}

#[test]
fn empty_or_foreign_histories_hold() {
    let model = load_model().unwrap();
    let mut expert = KitchenExpert::new(&model).unwrap();
    assert_eq!(expert.act(&[]), vec![0.0; 9]);
    assert_eq!(expert.act(&[Observation::default()]), vec![0.0; 9]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(8))]

    /// Markovianity at random frames of random seeds and subtasks.
    #[test]
    fn recreated_mid_episode_the_expert_acts_the_same(
        seed in 0u64..1000,
        task in 0usize..7,
        frac in 0.0f64..1.0,
    ) {
        let task = Subtask::ALL[task];
        let (obs, actions, _, _) = run(task, seed, 40);
        let t = ((actions.len() - 1) as f64 * frac) as usize;
        let model = load_model().unwrap();
        let mut fresh = KitchenExpert::new(&model).unwrap();
        prop_assert_eq!(&fresh.act(&obs[..=t]), &actions[t]);
    }
}
