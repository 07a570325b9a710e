//! The Markovian GearInsertion expert: it solves seeded episodes through the demo generator,
//! passes through its phases in order, is re-creatable from the newest frames (Markovian),
//! stays within the action spec, and with noise on is reproducible per seed.

use olx_core::env::{Env, Observation};
use olx_experts::demos::generate;
use olx_experts::gear::{GearExpertConfig, GearNoise, GearPhase, GearView, MarkovianGearExpert};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::gear::GearInsertion;

fn noisy() -> MarkovianGearExpert {
    MarkovianGearExpert::with_config(GearExpertConfig {
        noise: Some(GearNoise::default()),
        ..GearExpertConfig::default()
    })
}

#[test]
fn expert_solves_seeded_episodes() {
    let seeds: Vec<u64> = (1000..1010).collect();
    let batch = generate(&seeds, GearInsertion::new, MarkovianGearExpert::new).unwrap();
    let wins = batch.episodes.len();
    for a in &batch.attempts {
        eprintln!(
            "seed {}: success {} in {} steps {:?}",
            a.seed, a.success, a.steps, a.failure
        );
        assert!(a.failure.is_none(), "seed {}: {:?}", a.seed, a.failure);
    }
    assert!(wins >= 9, "the expert solved only {wins} of 10 episodes");
}

#[test]
fn phases_follow_the_pick_and_insert_order() {
    let mut env = GearInsertion::new().unwrap();
    let mut expert = MarkovianGearExpert::new();
    let ep = run_episode(&mut env, &mut expert, 7).unwrap();
    assert!(ep.outcome.success, "{:?}", ep.outcome);
    let mut phases: Vec<GearPhase> = ep.observations[..ep.actions.len()]
        .iter()
        .map(|o| expert.phase(&GearView::of(o).unwrap()))
        .collect();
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
    let mut next = 0;
    for p in &phases {
        if next < order.len() && *p == order[next] {
            next += 1;
        }
    }
    assert_eq!(next, order.len(), "phases {phases:?}");
    // The clean expert's actions lie inside the action spec ([-1, 1]^7).
    for a in &ep.actions {
        assert!(env.spec().action.contains(a), "{a:?}");
    }
}

#[test]
fn a_fresh_expert_acts_like_the_running_one() {
    let mut env = GearInsertion::new().unwrap();
    let mut running = MarkovianGearExpert::new();
    let mut history: Vec<Observation> = vec![env.reset(11).unwrap()];
    let mut checked = 0;
    loop {
        let a = running.act(&history);
        let tail = &history[history.len().saturating_sub(2)..];
        let b = MarkovianGearExpert::new().act(tail);
        assert_eq!(
            a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "step {}",
            history.len() - 1
        );
        checked += 1;
        let s = env.step(&a).unwrap();
        history.push(s.obs);
        if s.done {
            break;
        }
    }
    assert!(checked > 50, "only {checked} steps checked");
}

#[test]
fn noise_is_reproducible_per_seed_and_changes_the_actions() {
    let mut env = GearInsertion::new().unwrap();
    let obs = vec![env.reset(2).unwrap()];
    let draw = |expert: &mut MarkovianGearExpert, seed: u64| {
        expert.reset(seed);
        (0..5).map(|_| expert.act(&obs)).collect::<Vec<_>>()
    };
    let mut a = noisy();
    let first = draw(&mut a, 5);
    assert_eq!(first, draw(&mut noisy(), 5));
    assert_ne!(first, draw(&mut a, 6));
    let clean = MarkovianGearExpert::new().act(&obs);
    assert!(first.iter().all(|x| *x != clean));
    // Successive draws differ (i.i.d. per step, not one offset per episode).
    assert_ne!(first[0], first[1]);
    // Unreadable input gives the fallback, never a panic.
    let mut e = MarkovianGearExpert::new();
    assert_eq!(e.act(&[]), MarkovianGearExpert::fallback_action());
    assert_eq!(
        e.act(&[Observation::default()]),
        MarkovianGearExpert::fallback_action()
    );
}
