//! SlipIntoBaggie: resets, snapshots, the success and crease rules, and both experts.

use olx_core::env::{Env, EnvError};
use olx_experts::baggie::{
    BaggieExpert, BaggieExpertConfig, BaggieInjections, BaggiePhase, NonMarkovianBaggieExpert,
};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::arx5::baggie::{BaggieConfig, SlipIntoBaggie};
use olx_tasks::arx5::baggie_scene::BaggieSceneConfig;

fn env() -> SlipIntoBaggie {
    SlipIntoBaggie::new(BaggieConfig::default()).unwrap()
}

/// The slip's grid points (baggie frame) of an observation.
fn grid(obs: &olx_core::env::Observation) -> Vec<[f64; 3]> {
    obs.privileged[2..]
        .chunks(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

#[test]
fn a_reset_hangs_the_flat_slip_beside_the_mouth_and_is_reproducible() {
    let mut e = env();
    let obs = e.reset(3).unwrap();
    assert_eq!(obs.proprio.len(), 16);
    assert_eq!(obs.privileged.len(), 2 + 3 * 56);
    // Flat, out of the baggie, wholly above its mouth (127 mm).
    assert!(obs.privileged[0] < 0.05, "bend {}", obs.privileged[0]);
    assert_eq!(obs.privileged[1], 0.0);
    let pts = grid(&obs);
    assert!(pts.iter().all(|p| p[2] > 0.14), "{pts:?}");
    // The grid spans the slip: 73.8 mm across less the spheres, about 84 mm down.
    let across = pts[6][0] - pts[0][0];
    let down = pts[3][2] - pts[7 * 7 + 3][2];
    assert!((across - 0.0718).abs() < 0.002, "across {across}");
    assert!((down - 0.0849).abs() < 0.003, "down {down}");
    assert_eq!(env().reset(3).unwrap(), obs);
    assert_ne!(env().reset(4).unwrap(), obs);
}

#[test]
fn a_restored_snapshot_repeats_the_episode() {
    let mut e = env();
    let mut expert = BaggieExpert::default();
    let mut history = vec![e.reset(1).unwrap()];
    for _ in 0..10 {
        let a = expert.act(&history);
        history.push(e.step(&a).unwrap().obs);
    }
    let snap = e.snapshot().unwrap();
    let actions: Vec<Vec<f64>> = (0..5)
        .map(|k| {
            let mut a = expert.act(&history);
            a[9] -= 0.002 * k as f64;
            a
        })
        .collect();
    let first: Vec<_> = actions.iter().map(|a| e.step(a).unwrap().obs).collect();
    e.restore(&snap).unwrap();
    let second: Vec<_> = actions.iter().map(|a| e.step(a).unwrap().obs).collect();
    assert_eq!(first, second);
    let mut other = snap.clone();
    other.task.pop();
    assert!(matches!(e.restore(&other), Err(EnvError::ForeignState(_))));
}

#[test]
fn the_markovian_expert_slides_the_slip_in_without_a_crease() {
    let mut e = env();
    let mut expert = BaggieExpert::default();
    for seed in [0, 7] {
        let ep = run_episode(&mut e, &mut expert, seed).unwrap();
        assert!(ep.outcome.success, "seed {seed}: {:?}", ep.outcome);
        let last = ep.observations.last().unwrap();
        assert_eq!(last.privileged[1], 1.0);
        assert!(last.privileged[0] < 1.0);
        assert!(ep.outcome.steps < 120, "{} steps", ep.outcome.steps);
    }
}

#[test]
fn pushing_the_slip_onto_a_seam_creases_it() {
    let mut e = env();
    let obs = e.reset(2).unwrap();
    // Line the grasp up 3 cm to the side of the middle (the bottom corner lands on the seam's
    // lip), between the faces, then push straight down.
    let pts = grid(&obs);
    let mut a = vec![0.0; 14];
    (a[6], a[13]) = (0.016, 0.002);
    let mut step = |a: &[f64]| e.step(a).unwrap();
    let mut last = None;
    let (mut dx, mut dy) = (0.03 - pts[3][0], -pts[3][1]);
    for _ in 0..10 {
        a[7] = dx.clamp(-0.01, 0.01);
        a[8] = dy.clamp(-0.01, 0.01);
        dx -= a[7];
        dy -= a[8];
        last = Some(step(&a));
    }
    (a[7], a[8], a[9]) = (0.0, 0.0, -0.006);
    for _ in 0..60 {
        let s = step(&a);
        let done = s.done;
        last = Some(s);
        if done {
            break;
        }
    }
    let s = last.unwrap();
    assert!(s.done && !s.success, "{:?}", s.failure);
    assert_eq!(s.failure.as_deref(), Some("creased"));
}

#[test]
fn bad_settings_and_actions_are_named() {
    let even = BaggieConfig {
        scene: BaggieSceneConfig {
            cols: 6,
            ..Default::default()
        },
        ..Default::default()
    };
    let e = SlipIntoBaggie::new(even).unwrap_err().to_string();
    assert!(e.contains("odd number of columns"), "{e}");
    let wide = BaggieSceneConfig {
        slip_width: 0.08,
        ..Default::default()
    };
    let e = wide.validate().unwrap_err();
    assert!(e.contains("cannot fit"), "{e}");
    let flat = BaggieConfig {
        crease_angle: 0.0,
        ..Default::default()
    };
    let e = SlipIntoBaggie::new(flat).unwrap_err().to_string();
    assert!(e.contains("crease_angle"), "{e}");
    let mut e = env();
    assert!(matches!(e.step(&[0.0; 14]), Err(EnvError::NotReset)));
    e.reset(0).unwrap();
    assert!(e.step(&[0.0; 13]).is_err());
    assert!(e.step(&[f64::NAN; 14]).is_err());
}

#[test]
fn the_non_markovian_expert_shakes_and_pauses_by_latent_counts() {
    let mut e = env();
    let obs = e.reset(5).unwrap();
    let off = BaggieInjections {
        shake_probability: 0.0,
        pause_probability: 0.0,
        ..BaggieInjections::default()
    };
    let mut plain = NonMarkovianBaggieExpert::new(BaggieExpertConfig::default(), off);
    plain.reset(5);
    assert_eq!(
        plain.act(std::slice::from_ref(&obs)),
        BaggieExpert::default().act(std::slice::from_ref(&obs))
    );
    let always = BaggieInjections {
        shake_probability: 1.0,
        pause_probability: 1.0,
        ..BaggieInjections::default()
    };
    let run = |nm: &mut NonMarkovianBaggieExpert, e: &mut SlipIntoBaggie| {
        let ep = run_episode(e, nm, 5).unwrap();
        (ep.observations, ep.actions, ep.outcome)
    };
    let mut nm = NonMarkovianBaggieExpert::new(BaggieExpertConfig::default(), always.clone());
    let (history, actions, outcome) = run(&mut nm, &mut e);
    assert!(outcome.success, "{outcome:?}");
    // Markovianity fails: at some steps the same observation gets another action than the
    // rules give (a shake or a pause the observation does not show).
    let mut rules = BaggieExpert::default();
    let differs = history
        .iter()
        .zip(&actions)
        .filter(|(o, a)| rules.act(std::slice::from_ref(*o)) != **a)
        .count();
    assert!(differs >= 5, "{differs} steps differ");
    assert!(history
        .iter()
        .any(|o| rules.phase(o) == BaggiePhase::Insert));
    assert!(actions.iter().all(|a| e.spec().action.contains(a)));
    let mut fresh = NonMarkovianBaggieExpert::new(BaggieExpertConfig::default(), always);
    assert_eq!(run(&mut fresh, &mut e).1, actions);
}
