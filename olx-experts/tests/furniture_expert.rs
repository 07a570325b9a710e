//! The Markovian FurnitureSimOneLeg expert: it screws the leg home on seeded episodes, passes
//! through its phases in order, is re-creatable from the newest two frames (Markovian), is
//! deterministic, and stays within the action spec.

use olx_core::env::{Env, Observation};
use olx_experts::furniture::{MarkovianOneLegExpert, OneLegPhase, OneLegView};
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::furniture::FurnitureOneLeg;

#[test]
fn expert_screws_the_leg_home_and_its_phases_come_in_order() {
    let mut env = FurnitureOneLeg::new().unwrap();
    let mut expert = MarkovianOneLegExpert::new();
    for seed in [1, 2] {
        let ep = run_episode(&mut env, &mut expert, seed).unwrap();
        assert!(ep.outcome.success, "seed {seed}: {:?}", ep.outcome);
        let mut phases: Vec<OneLegPhase> = ep.observations[..ep.actions.len()]
            .iter()
            .map(|o| expert.phase(&OneLegView::of(o).unwrap()))
            .collect();
        phases.dedup();
        use OneLegPhase::*;
        let order = [
            TopPush,
            ReachLegXy,
            PickLeg,
            CarryLeg,
            InsertLeg,
            InsertRelease,
            PreScrew,
            ScrewGrasp,
            Screw,
            ScrewRelease,
            PreScrew,
            ScrewGrasp,
            Screw,
        ];
        let mut next = 0;
        for p in &phases {
            if next < order.len() && *p == order[next] {
                next += 1;
            }
        }
        assert_eq!(next, order.len(), "seed {seed}: phases {phases:?}");
        for a in &ep.actions {
            assert!(env.spec().action.contains(a), "{a:?}");
        }
    }
}

#[test]
fn a_fresh_expert_acts_like_the_running_one_and_repeats_itself() {
    let mut env = FurnitureOneLeg::new().unwrap();
    let mut running = MarkovianOneLegExpert::new();
    let mut history: Vec<Observation> = vec![env.reset(4).unwrap()];
    let mut actions = Vec::new();
    loop {
        let a = running.act(&history);
        let tail = &history[history.len().saturating_sub(2)..];
        let b = MarkovianOneLegExpert::new().act(tail);
        assert_eq!(
            a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            b.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "step {}",
            history.len() - 1
        );
        let s = env.step(&a).unwrap();
        actions.push(a);
        history.push(s.obs);
        if s.done || history.len() > 250 {
            break;
        }
    }
    // The same seed gives the same episode, bit for bit.
    let mut again = Vec::new();
    let mut obs = vec![env.reset(4).unwrap()];
    let mut expert = MarkovianOneLegExpert::new();
    for _ in 0..actions.len() {
        let a = expert.act(&obs);
        obs = vec![env.step(&a).unwrap().obs];
        again.push(a);
    }
    assert_eq!(actions, again);
    // Unreadable input gives the fallback, never a panic.
    let mut e = MarkovianOneLegExpert::new();
    assert_eq!(e.act(&[]), MarkovianOneLegExpert::fallback_action());
    assert_eq!(
        e.act(&[Observation::default()]),
        MarkovianOneLegExpert::fallback_action()
    );
}
