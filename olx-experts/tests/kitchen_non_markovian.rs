//! The non-Markovian Kitchen expert: with both injections off it is the Markovian expert bit
//! for bit, each injection alone changes its actions, it completes seeded chains, it is
//! bit-reproducible per seed, it stays within the action spec, and it fails two-frame
//! Markovianity (a fresh expert given the last two frames acts differently at some step).

use olx_core::env::{Env, Observation};
use olx_experts::kitchen::{
    KitchenExpert, KitchenMode, NonMarkovianKitchenConfig, NonMarkovianKitchenExpert,
};
use olx_experts::Expert;
use olx_tasks::kitchen::layout::QPOS;
use olx_tasks::kitchen::{load_model, Kitchen, KitchenConfig};

/// Observations (the reset first), actions and the outcome of at most `steps` steps of the
/// seeded chain.
struct Trace {
    observations: Vec<Observation>,
    actions: Vec<Vec<f64>>,
    modes: Vec<KitchenMode>,
    success: bool,
}

fn nm(cfg: NonMarkovianKitchenConfig) -> NonMarkovianKitchenExpert {
    NonMarkovianKitchenExpert::new(&load_model().unwrap(), cfg).unwrap()
}

fn trace(expert: &mut dyn Expert, seed: u64, steps: usize) -> Trace {
    let config = KitchenConfig {
        max_steps: steps,
        ..KitchenConfig::default()
    };
    let mut env = Kitchen::with_model(config, load_model().unwrap()).unwrap();
    expert.reset(seed);
    let mut observations = vec![env.reset(seed).unwrap()];
    let (mut actions, mut success) = (Vec::new(), false);
    while actions.len() < steps {
        let a = expert.act(&observations);
        let s = env.step(&a).unwrap();
        assert!(s.failure.is_none(), "{:?}", s.failure);
        actions.push(a);
        observations.push(s.obs);
        if s.done {
            success = s.success;
            break;
        }
    }
    Trace {
        observations,
        actions,
        modes: Vec::new(),
        success,
    }
}

fn run_nm(cfg: NonMarkovianKitchenConfig, seed: u64, steps: usize) -> Trace {
    let mut e = nm(cfg);
    let mut t = trace(&mut e, seed, steps);
    // Replay the actions to read the modes (the expert is deterministic).
    let mut again = nm(e.config().clone());
    again.reset(seed);
    t.modes = (0..t.actions.len())
        .map(|i| {
            again.act(&t.observations[..=i]);
            again.last_mode()
        })
        .collect();
    t
}

fn markovian(seed: u64, steps: usize) -> Trace {
    let mut e = KitchenExpert::new(&load_model().unwrap()).unwrap();
    trace(&mut e, seed, steps)
}

fn bits(actions: &[Vec<f64>]) -> Vec<Vec<u64>> {
    actions
        .iter()
        .map(|a| a.iter().map(|x| x.to_bits()).collect())
        .collect()
}

#[test]
fn with_both_injections_off_it_is_the_markovian_expert() {
    let m = markovian(4, 120);
    let n = run_nm(NonMarkovianKitchenConfig::none(), 4, 120);
    assert_eq!(bits(&m.actions), bits(&n.actions));
    assert!(n.modes.iter().all(|m| *m == KitchenMode::Fsm));
}

#[test]
fn each_injection_alone_changes_the_actions() {
    let m = markovian(5, 150);
    let mut sticky = NonMarkovianKitchenConfig::none();
    sticky.sticky.enabled = true;
    sticky.sticky.probability = 1.0;
    let mut pauses = NonMarkovianKitchenConfig::none();
    pauses.pauses.enabled = true;
    for (name, cfg, mode) in [
        ("sticky", sticky, KitchenMode::Sticky),
        ("pauses", pauses, KitchenMode::Pause),
    ] {
        let n = run_nm(cfg, 5, 150);
        assert_ne!(bits(&m.actions), bits(&n.actions), "{name}");
        let held = n.modes.iter().filter(|x| **x == mode).count();
        assert!(held >= 2, "{name}: {held} held steps in {:?}", n.modes);
        // A hold keeps the arm nearly still: the true arm joints move far less per held
        // step than per acting step.
        let speed = |held: bool| {
            let steps: Vec<f64> = (0..n.actions.len())
                .filter(|&i| (n.modes[i] == mode) == held)
                .map(|i| {
                    let (q0, q1) = (
                        &n.observations[i].privileged,
                        &n.observations[i + 1].privileged,
                    );
                    (QPOS.start..QPOS.start + 7)
                        .map(|j| (q1[j] - q0[j]).abs())
                        .fold(0.0, f64::max)
                })
                .collect();
            steps.iter().sum::<f64>() / steps.len() as f64
        };
        let (held, acting) = (speed(true), speed(false));
        assert!(
            held < 0.5 * acting,
            "{name}: held {held} vs acting {acting} rad/step"
        );
    }
}

#[test]
fn it_completes_seeded_chains_reproducibly_within_the_action_spec() {
    for seed in [1, 2] {
        let a = run_nm(NonMarkovianKitchenConfig::default(), seed, 800);
        assert!(
            a.success,
            "seed {seed}: no success in {} steps",
            a.actions.len()
        );
        assert!(a
            .actions
            .iter()
            .all(|x| x.len() == 9 && x.iter().all(|v| v.is_finite() && v.abs() <= 1.0)));
        let held = a.modes.iter().filter(|m| **m != KitchenMode::Fsm).count();
        assert!(held > 0, "seed {seed}: no injected step");
        if seed == 1 {
            let b = run_nm(NonMarkovianKitchenConfig::default(), seed, 800);
            assert_eq!(bits(&a.actions), bits(&b.actions));
            assert_eq!(a.observations, b.observations);
        }
    }
}

#[test]
fn a_fresh_expert_given_the_last_two_frames_acts_differently_somewhere() {
    // The same episode seed, so a difference comes from the expert's hidden state (a hold
    // under way, the pause schedule), not from other draws.
    let seed = 3;
    let t = run_nm(NonMarkovianKitchenConfig::default(), seed, 200);
    let differs = (1..t.actions.len()).find(|&i| {
        let mut fresh = nm(NonMarkovianKitchenConfig::default());
        fresh.reset(seed);
        fresh.act(&t.observations[i - 1..=i]) != t.actions[i]
    });
    assert!(
        differs.is_some(),
        "every step was reproduced from two frames"
    );
}

#[test]
fn invalid_injections_are_named() {
    let mut c = NonMarkovianKitchenConfig::default();
    c.sticky.k_min = 9;
    c.sticky.k_max = 3;
    let e = NonMarkovianKitchenExpert::new(&load_model().unwrap(), c).unwrap_err();
    assert!(e.to_string().contains("sticky.k_min"), "{e}");
    let mut c = NonMarkovianKitchenConfig::default();
    c.pauses.len_min = 0;
    let e = c.validate().unwrap_err();
    assert!(e.to_string().contains("pauses.len_min"), "{e}");
    let mut c = NonMarkovianKitchenConfig::default();
    c.sticky.probability = 1.5;
    assert!(c
        .validate()
        .unwrap_err()
        .to_string()
        .contains("probability"));
}
