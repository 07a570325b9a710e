//! The non-Markovian GearInsertion expert: it solves seeded episodes with every injection on,
//! each injection alone changes its actions against the Markovian expert, it is
//! bit-reproducible per seed, its stored phase only advances in a clean episode, it stays
//! within the action spec, and it fails two-frame Markovianity (a property test finds a step
//! where a fresh expert given the last two frames acts differently).

use olx_core::env::{Env, Observation};
use olx_experts::demos::generate;
use olx_experts::gear::non_markovian::GearMode;
use olx_experts::gear::{
    GearPhase, MarkovianGearExpert, NonMarkovianGearConfig, NonMarkovianGearExpert,
};
use olx_experts::Expert;
use olx_tasks::gear::GearInsertion;
use proptest::prelude::*;

/// Observations, actions and the outcome of at
/// most `max_steps` steps of one episode.
struct Trace {
    observations: Vec<Observation>,
    actions: Vec<Vec<f64>>,
    success: bool,
}

fn trace(env: &mut GearInsertion, expert: &mut dyn Expert, seed: u64, max_steps: usize) -> Trace {
    expert.reset(seed);
    let mut observations = vec![env.reset(seed).unwrap()];
    let (mut actions, mut success) = (Vec::new(), false);
    while actions.len() < max_steps {
        let a = expert.act(&observations);
        let s = env.step(&a).unwrap();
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
        success,
    }
}

fn nm(cfg: NonMarkovianGearConfig) -> NonMarkovianGearExpert {
    NonMarkovianGearExpert::new(cfg).unwrap()
}

fn bits(actions: &[Vec<f64>]) -> Vec<Vec<u64>> {
    actions
        .iter()
        .map(|a| a.iter().map(|x| x.to_bits()).collect())
        .collect()
}

#[test]
fn non_markovian_expert_solves_seeded_episodes() {
    let seeds: Vec<u64> = (1000..1010).collect();
    let batch = generate(&seeds, GearInsertion::new, || {
        nm(NonMarkovianGearConfig::default())
    })
    .unwrap();
    for a in &batch.attempts {
        eprintln!(
            "seed {}: success {} in {} steps {:?}",
            a.seed, a.success, a.steps, a.failure
        );
        assert!(a.failure.is_none(), "seed {}: {:?}", a.seed, a.failure);
    }
    let wins = batch.episodes.len();
    assert!(wins >= 8, "the expert solved only {wins} of 10 episodes");
}

/// Each injection on its own makes the expert act differently from the Markovian one, and
/// from the sequential FSM with every injection off (so the change is the injection's).
#[test]
fn each_injection_alone_changes_the_actions() {
    let mut env = GearInsertion::new().unwrap();
    let m = trace(&mut env, &mut MarkovianGearExpert::new(), 3, 200);
    let seq = trace(&mut env, &mut nm(NonMarkovianGearConfig::none()), 3, 200);
    type Switch = fn(&mut NonMarkovianGearConfig);
    let switches: [(&str, Switch); 4] = [
        ("latent plan", |c| c.latent_plan.enabled = true),
        ("sticky transitions", |c| c.sticky.enabled = true),
        ("alignment maneuvers", |c| c.alignment.enabled = true),
        ("idle pauses", |c| c.pauses.enabled = true),
    ];
    for (name, on) in switches {
        let mut cfg = NonMarkovianGearConfig::none();
        on(&mut cfg);
        let n = trace(&mut env, &mut nm(cfg), 3, 200);
        let t = (0..m.actions.len().min(n.actions.len()))
            .find(|&t| m.actions[t] != n.actions[t])
            .unwrap_or_else(|| panic!("{name} alone never changed an action"));
        let u = (0..seq.actions.len().min(n.actions.len()))
            .find(|&t| seq.actions[t] != n.actions[t])
            .unwrap_or_else(|| panic!("{name} alone acts as the bare sequential FSM"));
        println!(
            "{name}: first differs from the Markovian expert at step {t}, from the sequential \
             FSM at step {u}"
        );
    }
}

/// Same seed ⇒ the same actions bit for bit (a fresh expert and a reused one); another seed
/// ⇒ other actions.
#[test]
fn same_seed_gives_the_same_actions() {
    let mut env = GearInsertion::new().unwrap();
    let mut reused = nm(NonMarkovianGearConfig::default());
    let a = trace(&mut env, &mut reused, 21, 150);
    let _ = trace(&mut env, &mut reused, 22, 50);
    let b = trace(&mut env, &mut reused, 21, 150);
    let c = trace(
        &mut env,
        &mut nm(NonMarkovianGearConfig::default()),
        21,
        150,
    );
    assert_eq!(bits(&a.actions), bits(&b.actions));
    assert_eq!(bits(&a.actions), bits(&c.actions));
    // The latent plan differs per seed: the same start state gets another first action.
    let mut e = nm(NonMarkovianGearConfig::default());
    let obs = vec![env.reset(21).unwrap()];
    e.reset(21);
    let first = e.act(&obs);
    e.reset(23);
    assert_ne!(first, e.act(&obs));
}

/// In a clean episode the stored phase visits the pick-and-insert order without going back,
/// every action lies inside the action spec, and both maneuvers, sticky waits and pauses all
/// occur.
#[test]
fn stored_phase_only_advances_and_actions_stay_in_the_spec() {
    let mut env = GearInsertion::new().unwrap();
    let spec = env.spec().action.clone();
    let mut expert = nm(NonMarkovianGearConfig::default());
    let seed = 7;
    expert.reset(seed);
    let mut obs = vec![env.reset(seed).unwrap()];
    let (mut phases, mut modes) = (Vec::new(), Vec::new());
    let mut success = false;
    for _ in 0..400 {
        let a = expert.act(&obs);
        assert!(spec.contains(&a), "step {}: {a:?}", obs.len() - 1);
        phases.push(expert.phase());
        modes.push((expert.phase(), expert.last_mode()));
        let s = env.step(&a).unwrap();
        obs.push(s.obs);
        if s.done {
            success = s.success;
            break;
        }
    }
    assert!(success, "seed {seed} not solved");
    phases.dedup();
    use GearPhase::*;
    let order = [
        MoveToGearXy,
        MoveToGearZ,
        GraspGear,
        RaiseGear,
        MoveToPegXy,
        Insert,
        Release,
    ];
    let rank = |p: &GearPhase| order.iter().position(|q| q == p).unwrap_or(order.len());
    assert!(
        phases.windows(2).all(|w| rank(&w[0]) < rank(&w[1])),
        "phases {phases:?}"
    );
    assert_eq!(&phases[..order.len()], &order[..], "phases {phases:?}");
    for m in [GearMode::Sticky, GearMode::Pause] {
        assert!(
            modes.iter().any(|(_, x)| *x == m),
            "no {m:?} step in seed {seed}"
        );
    }
    // Both maneuvers: hovering before the pick, dithering over the shaft before the insertion.
    for p in [MoveToGearZ, MoveToPegXy] {
        assert!(
            modes.contains(&(p, GearMode::Align)),
            "no alignment maneuver in {p:?} in seed {seed}"
        );
    }
    // Unreadable input gives the fallback, never a panic.
    assert_eq!(expert.act(&[]), MarkovianGearExpert::fallback_action());
    assert_eq!(expert.last_mode(), GearMode::Fallback);
    // A fallback advances nothing.
    assert_eq!(expert.phase(), *phases.last().unwrap());
}

proptest! {
    // An existence claim (some step of the episode breaks the law), not a law for all seeds:
    // the seeds are drawn from a fixed RNG seed so that the test cannot flake.
    #![proptest_config(ProptestConfig {
        cases: 3,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_213),
        ..ProptestConfig::default()
    })]

    /// The non-Markovian expert fails two-frame Markovianity: along a seeded episode, some
    /// step has a fresh expert, reset with the same seed and given only the last two
    /// observations, disagree with the running one.
    #[test]
    fn non_markovian_expert_violates_two_frame_markovianity(seed in 0u64..10_000) {
        let mut env = GearInsertion::new().unwrap();
        let mut running = nm(NonMarkovianGearConfig::default());
        running.reset(seed);
        let mut observations = vec![env.reset(seed).unwrap()];
        let mut found = None;
        for t in 0..400usize {
            let a = running.act(&observations);
            let mut fresh = nm(NonMarkovianGearConfig::default());
            fresh.reset(seed);
            let b = fresh.act(&observations[t.saturating_sub(1)..=t]);
            if a != b {
                found = Some((t, running.phase(), running.last_mode(), a.clone(), b));
                break;
            }
            let s = env.step(&a).unwrap();
            observations.push(s.obs);
            if s.done {
                break;
            }
        }
        prop_assert!(found.is_some(), "seed {}: no step breaks Markovianity", seed);
        let (t, phase, mode, a, b) = found.unwrap();
        println!("seed {seed}: step {t} ({phase:?}, {mode:?}): running {a:?} vs fresh {b:?}");
    }
}

/// With every injection off the expert is still the sequential FSM: it solves the episode,
/// but a fresh one restarted from the last two frames disagrees with it somewhere (the
/// stored phase alone is hidden state).
#[test]
fn sequential_fsm_alone_solves_and_is_not_markovian() {
    let mut env = GearInsertion::new().unwrap();
    let tr = trace(&mut env, &mut nm(NonMarkovianGearConfig::none()), 5, 400);
    assert!(tr.success, "seed 5 not solved by the sequential FSM");
    let differs = (0..tr.actions.len()).find(|&t| {
        let mut fresh = nm(NonMarkovianGearConfig::none());
        fresh.reset(5);
        fresh.act(&tr.observations[t.saturating_sub(1)..=t]) != tr.actions[t]
    });
    let t = differs.expect("the sequential FSM restarted from two frames always agreed");
    println!("sequential FSM: first two-frame disagreement at step {t}");
}
