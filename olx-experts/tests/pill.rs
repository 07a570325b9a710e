//! SinglePillDispense: resets, snapshots, the success and failure rules, and both experts.

use olx_core::env::Env;
use olx_experts::pill::{NonMarkovianPillExpert, PillExpert, PillExpertConfig, PillInjections};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::arx5::pill::{PillDispenseConfig, SinglePillDispense};

fn env() -> SinglePillDispense {
    SinglePillDispense::new(PillDispenseConfig::default()).unwrap()
}

#[test]
fn a_reset_fills_the_upright_bottle_and_is_reproducible() {
    let mut e = env();
    let obs = e.reset(3).unwrap();
    let n = e.pills_in_play();
    assert!((12..=24).contains(&n), "{n}");
    assert_eq!(obs.privileged[3], n as f64);
    assert_eq!(obs.proprio.len(), 16);
    assert_eq!(obs.privileged.len(), 4 + 3 * 24);
    // Upright, nothing out, every pill inside the bottle (its frame: |z| < half the length).
    assert!(obs.privileged[0] < 0.1, "tilt {}", obs.privileged[0]);
    assert_eq!((obs.privileged[1], obs.privileged[2]), (0.0, 0.0));
    for i in 0..n {
        let z = obs.privileged[4 + 3 * i + 2];
        assert!(z.abs() < 0.0356, "pill {i} at z {z}");
    }
    let again = env().reset(3).unwrap();
    assert_eq!(again, obs);
}

#[test]
fn a_restored_snapshot_repeats_the_episode() {
    let mut e = env();
    e.reset(1).unwrap();
    let mut expert = PillExpert::default();
    let mut history = vec![e.observation().unwrap()];
    for _ in 0..8 {
        let a = expert.act(&history);
        history.push(e.step(&a).unwrap().obs);
    }
    let snap = e.snapshot().unwrap();
    let actions: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            let mut a = expert.act(&history);
            a[10] -= 0.01 * k as f64;
            a
        })
        .collect();
    let first: Vec<_> = actions.iter().map(|a| e.step(a).unwrap().obs).collect();
    e.restore(&snap).unwrap();
    let second: Vec<_> = actions.iter().map(|a| e.step(a).unwrap().obs).collect();
    assert_eq!(first, second);
    // A snapshot of another env kind is refused.
    let mut other = snap.clone();
    other.task.pop();
    assert!(e.restore(&other).is_err());
}

#[test]
fn the_markovian_expert_dispenses_one_pill_and_rights_the_bottle() {
    let mut e = env();
    let mut expert = PillExpert::default();
    // Seed 11 is one of the expert's successes (27 of seeds 0-29:
    // `cargo run --release -p olx-experts --example pill_expert -- 30 0`).
    let ep = run_episode(&mut e, &mut expert, 11).unwrap();
    assert!(ep.outcome.success, "{:?}", ep.outcome);
    let last = ep.observations.last().unwrap();
    assert_eq!((last.privileged[1], last.privileged[2]), (1.0, 1.0));
    assert!(last.privileged[0] < 0.35);
    assert!(ep.actions.iter().all(|a| e.spec().action.contains(a)));
    // Markovian: a fresh expert acts the same on any frame of the episode.
    let mid = &ep.observations[..ep.observations.len() / 2];
    assert_eq!(PillExpert::default().act(mid), expert.act(mid));
}

#[test]
fn tipping_the_bottle_over_dispenses_too_many() {
    let mut e = env();
    e.reset(2).unwrap();
    let mut a = vec![0.0; 14];
    (a[6], a[13]) = (0.048, 0.0432);
    a[10] = -0.4;
    let mut last = None;
    for _ in 0..40 {
        let s = e.step(&a).unwrap();
        let done = s.done;
        last = Some(s);
        if done {
            break;
        }
    }
    let s = last.unwrap();
    assert!(s.done && !s.success);
    assert_eq!(s.failure.as_deref(), Some("dispensed_too_many"));
}

#[test]
fn the_non_markovian_expert_shakes_and_pauses_by_latent_counts() {
    let mut e = env();
    let obs = e.reset(4).unwrap();
    // Without injections it is the Markovian expert.
    let off = PillInjections {
        shake_probability: 0.0,
        pause_probability: 0.0,
        ..PillInjections::default()
    };
    let mut plain = NonMarkovianPillExpert::new(PillExpertConfig::default(), off);
    plain.reset(4);
    assert_eq!(
        plain.act(std::slice::from_ref(&obs)),
        PillExpert::default().act(std::slice::from_ref(&obs))
    );
    // With them, some seeds shake or pause where the rules would tip: run the episode and
    // compare with the Markovian action at every step.
    let always = PillInjections {
        shake_probability: 1.0,
        pause_probability: 1.0,
        ..PillInjections::default()
    };
    let mut nm = NonMarkovianPillExpert::new(PillExpertConfig::default(), always.clone());
    // The first 30 steps (the pour, where shakes and pauses happen).
    let run = |nm: &mut NonMarkovianPillExpert, e: &mut SinglePillDispense| {
        nm.reset(4);
        let mut history = vec![e.reset(4).unwrap()];
        let mut actions = Vec::new();
        for _ in 0..30 {
            let a = nm.act(&history);
            let s = e.step(&a).unwrap();
            actions.push(a);
            history.push(s.obs);
            if s.done {
                break;
            }
        }
        (history, actions)
    };
    let (history, actions) = run(&mut nm, &mut e);
    let rules = PillExpert::default();
    let differs = history
        .iter()
        .zip(&actions)
        .filter(|(o, a)| rules.action(o, rules.phase(o), 0.0) != **a)
        .count();
    assert!(differs >= 5, "{differs} steps differ");
    assert!(actions.iter().all(|a| e.spec().action.contains(a)));
    // The latent counts come from the seed: the same seed, the same episode.
    let mut fresh = NonMarkovianPillExpert::new(PillExpertConfig::default(), always);
    assert_eq!(run(&mut fresh, &mut e).1, actions);
}
