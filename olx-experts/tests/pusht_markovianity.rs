//! Markovianity as a tested property of the Push-T experts: the Markovian expert can be
//! re-created from the last two frames at every step, the non-Markovian one cannot; both stay
//! within the action spec; the non-Markovian expert's demos are bit-reproducible; each of its
//! injections changes behaviour on its own, and with all of them off it is the Markovian one.

use olx_core::env::{Env, Observation};
use olx_experts::demos::{generate, DemoBatch};
use olx_experts::pusht::non_markovian::Mode;
use olx_experts::pusht::{MarkovianPushExpert, NonMarkovianConfig, NonMarkovianPushExpert};
use olx_experts::Expert;
use olx_tasks::pusht::{PushT, PushTConfig, Variant};
use proptest::prelude::*;

/// Observations and actions of (at most `max_steps` steps of) one episode.
struct Trace {
    observations: Vec<Observation>,
    actions: Vec<Vec<f64>>,
}

/// Runs `expert` (reset with `seed`) in `env` (reset with `seed`) for at most `max_steps`.
fn trace(env: &mut PushT, expert: &mut dyn Expert, seed: u64, max_steps: usize) -> Trace {
    expert.reset(seed);
    let mut observations = vec![env.reset(seed).unwrap()];
    let mut actions = Vec::new();
    while actions.len() < max_steps {
        let a = expert.act(&observations);
        let s = env.step(&a).unwrap();
        actions.push(a);
        observations.push(s.obs);
        if s.done {
            break;
        }
    }
    Trace {
        observations,
        actions,
    }
}

/// The last two frames of `obs[..=t]` (one at `t = 0`).
fn last_two(obs: &[Observation], t: usize) -> &[Observation] {
    &obs[t.saturating_sub(1)..=t]
}

fn nm(variant: Variant, cfg: NonMarkovianConfig) -> NonMarkovianPushExpert {
    NonMarkovianPushExpert::new(PushTConfig::of(variant), cfg).unwrap()
}

fn bits(actions: &[Vec<f64>]) -> Vec<Vec<u64>> {
    actions
        .iter()
        .map(|a| a.iter().map(|x| x.to_bits()).collect())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3, ..ProptestConfig::default() })]

    /// At every step of a seeded episode, a fresh Markovian expert given only the last two
    /// observations returns the running expert's action, bit for bit.
    #[test]
    fn markovian_expert_restarts_from_the_last_two_frames(seed in 0u64..10_000) {
        let mut env = PushT::new(Variant::M).unwrap();
        let mut running = MarkovianPushExpert::new(PushTConfig::m());
        let tr = trace(&mut env, &mut running, seed, 120);
        prop_assert!(!tr.actions.is_empty());
        for (t, a) in tr.actions.iter().enumerate() {
            let mut fresh = MarkovianPushExpert::new(PushTConfig::m());
            fresh.reset(seed);
            let b = fresh.act(last_two(&tr.observations, t));
            prop_assert_eq!(bits(std::slice::from_ref(a)), bits(&[b]), "seed {} step {}", seed, t);
        }
    }

}

/// The first step of a seeded non-Markovian episode at which a fresh expert, reset with the
/// same seed and given only the last two frames, disagrees with the running one (`None` if
/// the episode ends without one).
fn first_violation(seed: u64) -> Option<(usize, String)> {
    let mut env = PushT::new(Variant::M).unwrap();
    let mut running = nm(Variant::M, NonMarkovianConfig::default());
    running.reset(seed);
    let mut observations = vec![env.reset(seed).unwrap()];
    for t in 0..200 {
        let a = running.act(&observations);
        let mut fresh = nm(Variant::M, NonMarkovianConfig::default());
        fresh.reset(seed);
        let b = fresh.act(last_two(&observations, t));
        if a != b {
            return Some((
                t,
                format!("{:?}: running {a:?} vs fresh {b:?}", running.last_mode()),
            ));
        }
        let s = env.step(&a).unwrap();
        observations.push(s.obs);
        if s.done {
            break;
        }
    }
    None
}

/// The non-Markovian expert fails that law: on fixed seeds, searching each episode's steps
/// finds one where a fresh expert, reset with the same seed and given the last two frames,
/// disagrees. (Not on every seed: an episode may end before any hidden state shows, so the
/// test asks for most of them, on seeds fixed so that it cannot flake.)
#[test]
fn non_markovian_expert_violates_two_frame_markovianity() {
    let seeds: Vec<u64> = (0..12).map(|i| 997 * i + 5).collect();
    let mut found = 0;
    for &seed in &seeds {
        match first_violation(seed) {
            Some((t, what)) => {
                found += 1;
                println!("seed {seed}: step {t} ({what})");
            }
            None => println!("seed {seed}: no step breaks Markovianity"),
        }
    }
    assert!(
        found >= 10,
        "only {found} of {} seeds break Markovianity",
        seeds.len()
    );
}

/// Both experts on both variants emit actions inside the env's action spec, and the pause
/// actions are holds (zero delta for M, the measured pusher position for D).
#[test]
fn actions_stay_within_the_action_spec() {
    for variant in [Variant::M, Variant::D] {
        let mut env = PushT::new(variant).unwrap();
        let spec = env.spec().action.clone();
        let experts: Vec<(&str, Box<dyn Expert>)> = vec![
            (
                "Markovian",
                Box::new(MarkovianPushExpert::new(PushTConfig::of(variant))),
            ),
            (
                "non-Markovian",
                Box::new(nm(variant, NonMarkovianConfig::default())),
            ),
        ];
        for (name, mut expert) in experts {
            let tr = trace(&mut env, expert.as_mut(), 11, 200);
            for (t, a) in tr.actions.iter().enumerate() {
                assert!(
                    spec.contains(a),
                    "{variant:?} {name} step {t}: action {a:?} out of the spec"
                );
                if variant == Variant::D {
                    let p = &tr.observations[t].proprio;
                    let lim = 0.05 + 1e-12;
                    assert!(
                        (a[0] - p[0]).abs() <= lim && (a[1] - p[1]).abs() <= lim,
                        "{name} step {t}: target {a:?} beyond one step's travel of {p:?}"
                    );
                }
            }
        }
    }
    // Pauses are holds.
    let mut cfg = NonMarkovianConfig::none();
    cfg.pauses.enabled = true;
    // Frequent pauses: variant D's episodes can be short (~40 steps).
    (cfg.pauses.gap_min, cfg.pauses.gap_max) = (5, 12);
    for variant in [Variant::M, Variant::D] {
        let mut env = PushT::new(variant).unwrap();
        let mut expert = nm(variant, cfg.clone());
        let mut paused = 0;
        for seed in 0..3u64 {
            expert.reset(seed);
            let mut obs = vec![env.reset(seed).unwrap()];
            for _ in 0..100 {
                let a = expert.act(&obs);
                if expert.last_mode() == Mode::Pause {
                    paused += 1;
                    let want = match variant {
                        Variant::M => vec![0.0, 0.0],
                        Variant::D => obs.last().unwrap().proprio[..2].to_vec(),
                    };
                    assert_eq!(a, want, "{variant:?} seed {seed}: a pause must hold");
                }
                let s = env.step(&a).unwrap();
                obs.push(s.obs);
                if s.done {
                    break;
                }
            }
        }
        assert!(paused > 0, "{variant:?}: no pause in 3 episodes");
    }
}

fn nm_batch(threads: usize, seeds: &[u64]) -> DemoBatch {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        generate(
            seeds,
            || PushT::new(Variant::M),
            || nm(Variant::M, NonMarkovianConfig::default()),
        )
        .unwrap()
    })
}

/// Same seeds ⇒ the same non-Markovian demos, bit for bit, run twice and on 1 or 2 threads.
#[test]
fn non_markovian_demos_are_bit_reproducible_across_runs_and_threads() {
    let seeds = [40u64, 41, 42];
    let one = nm_batch(1, &seeds);
    let again = nm_batch(1, &seeds);
    let two = nm_batch(2, &seeds);
    assert_eq!(one.attempts.len(), seeds.len());
    assert!(
        !one.episodes.is_empty(),
        "no episode succeeded: nothing compared"
    );
    for other in [&again, &two] {
        assert_eq!(one.attempts, other.attempts);
        assert_eq!(one.episodes.len(), other.episodes.len());
        for (a, b) in one.episodes.iter().zip(&other.episodes) {
            assert_eq!(
                bits(&a.actions),
                bits(&b.actions),
                "seed {}",
                a.outcome.seed
            );
            let ob = |e: &olx_experts::rollout::Episode| -> Vec<Vec<u64>> {
                e.observations
                    .iter()
                    .map(|o| {
                        o.proprio
                            .iter()
                            .chain(&o.privileged)
                            .map(|x| x.to_bits())
                            .collect()
                    })
                    .collect()
            };
            assert_eq!(ob(a), ob(b), "seed {}", a.outcome.seed);
        }
    }
}

/// Each injection on its own makes the expert act differently from the Markovian one on
/// some seed and step.
#[test]
fn each_injection_alone_changes_behaviour() {
    let mut env = PushT::new(Variant::M).unwrap();
    let mut markovian = MarkovianPushExpert::new(PushTConfig::m());
    type Switch = fn(&mut NonMarkovianConfig);
    let switches: [(&str, Switch); 4] = [
        ("latent plan", |c| c.latent_plan.enabled = true),
        ("sticky transitions", |c| c.sticky.enabled = true),
        ("alignment maneuvers", |c| c.alignment.enabled = true),
        ("idle pauses", |c| c.pauses.enabled = true),
    ];
    for (name, on) in switches {
        let mut cfg = NonMarkovianConfig::none();
        on(&mut cfg);
        let mut expert = nm(Variant::M, cfg);
        let mut differs = None;
        for seed in 0..4u64 {
            let m = trace(&mut env, &mut markovian, seed, 120);
            let n = trace(&mut env, &mut expert, seed, 120);
            if let Some(t) =
                (0..m.actions.len().min(n.actions.len())).find(|&t| m.actions[t] != n.actions[t])
            {
                differs = Some((seed, t));
                break;
            }
        }
        let (seed, t) = differs.unwrap_or_else(|| panic!("{name} alone never changed an action"));
        println!("{name}: first differs from the Markovian expert at seed {seed}, step {t}");
    }
}

/// With every injection off, the non-Markovian expert is the Markovian one, bit for bit.
#[test]
fn all_injections_off_is_the_markovian_expert() {
    for (variant, seed, steps) in [
        (Variant::M, 5u64, 200),
        (Variant::M, 6, 200),
        (Variant::D, 7, 150),
    ] {
        let mut env = PushT::new(variant).unwrap();
        let mut markovian = MarkovianPushExpert::new(PushTConfig::of(variant));
        let mut expert = nm(variant, NonMarkovianConfig::none());
        let m = trace(&mut env, &mut markovian, seed, steps);
        let n = trace(&mut env, &mut expert, seed, steps);
        assert_eq!(
            bits(&m.actions),
            bits(&n.actions),
            "{variant:?} seed {seed}"
        );
    }
}
