//! The Markovian Push-T expert: Markovianity (restart from the last two observations), bounds
//! of its actions, and that it solves episodes.

use olx_core::env::{Env, Observation};
use olx_experts::pusht::MarkovianPushExpert;
use olx_experts::rollout::run_episode;
use olx_experts::Expert;
use olx_tasks::pusht::{PushT, PushTConfig, Variant};
use proptest::prelude::*;

fn variant_of(d: bool) -> Variant {
    if d {
        Variant::D
    } else {
        Variant::M
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    /// A fresh expert given only the last two observations of a running episode chooses the
    /// same action as the expert that saw the whole history.
    #[test]
    fn restarted_expert_acts_like_the_running_one(seed in 0u64..1000, cut in 1usize..60, d in any::<bool>()) {
        let variant = variant_of(d);
        let mut env = PushT::new(variant).unwrap();
        let mut running = MarkovianPushExpert::new(PushTConfig::of(variant));
        let mut history: Vec<Observation> = vec![env.reset(seed).unwrap()];
        for _ in 0..cut {
            let a = running.act(&history);
            let s = env.step(&a).unwrap();
            history.push(s.obs);
            if s.done {
                break;
            }
        }
        let expected = running.act(&history);
        let mut fresh = MarkovianPushExpert::new(PushTConfig::of(variant));
        let tail = &history[history.len().saturating_sub(2)..];
        prop_assert_eq!(fresh.act(tail), expected);
    }
}

#[test]
fn actions_respect_the_action_spec() {
    for variant in [Variant::M, Variant::D] {
        let mut env = PushT::new(variant).unwrap();
        let mut expert = MarkovianPushExpert::new(PushTConfig::of(variant));
        let ep = run_episode(&mut env, &mut expert, 5).unwrap();
        for a in &ep.actions {
            assert!(
                env.spec().action.contains(a),
                "{variant:?}: action {a:?} out of the spec"
            );
        }
        if variant == Variant::M {
            assert!(
                ep.actions.iter().any(|a| a[0].abs() + a[1].abs() > 0.01),
                "the expert never moves"
            );
        }
    }
}

#[test]
fn expert_solves_a_few_episodes_of_each_variant() {
    for variant in [Variant::M, Variant::D] {
        let mut env = PushT::new(variant).unwrap();
        let mut expert = MarkovianPushExpert::new(PushTConfig::of(variant));
        let mut wins = 0;
        for seed in 100..104 {
            let ep = run_episode(&mut env, &mut expert, seed).unwrap();
            assert!(
                ep.outcome.failure.is_none(),
                "{variant:?} seed {seed}: {:?}",
                ep.outcome.failure
            );
            wins += usize::from(ep.outcome.success);
        }
        assert!(wins >= 3, "{variant:?}: {wins}/4 solved");
    }
}
