//! Success rates of the Markovian Kitchen expert, per subtask alone and chained over seeded
//! plans, with the env's default observation noise.
//!
//! ```text
//! cargo run --release -p olx-experts --example kitchen_expert -- [WHAT] [EPISODES] [STEPS] [-v] [--non-markovian] [--from=SEED]
//! ```
//! `WHAT` is a subtask name (`microwave`, `kettle`, `slide`, `light`, `topknob`, `bottomknob`,
//! `hinge`), `all` (each subtask alone; the default), `chain` (the seeded 4-subtask plans) or
//! `floor` (how close each subtask alone comes to the arm's top joint speeds, and the chains'
//! length at that bound).
//! Alone, an episode succeeds when the subtask is done and the arm is back home (the stage
//! advances) within `STEPS` (default 200); chained, when the env's success test holds within
//! `STEPS` (default 280). Episode `k` uses seed `k` (observation noise; the plan, chained);
//! `--from=SEED` starts the chained episodes at that seed (e.g. `chain 1 450 --from=82` replays
//! one chain).
//! `--non-markovian` runs the chains with the non-Markovian expert (default injections).
//! `-v` prints each episode's phases; the environment variable `KITCHEN_TRACE` prints every
//! step's phase and state, `KITCHEN_CONTACTS` every step's contacts. The chained run
//! reports how many episodes the expert's phase record flags as oscillating (re-entered a
//! phase it had left), the episodes demo generation would discard, and the mean steps each
//! subtask spends in each phase; with `-v` it names the first phase each episode re-entered.

use olx_core::env::Env;
use olx_core::stats::{wilson_interval, Z_95};
use olx_experts::kitchen::control::{ARM_TOP_SPEED, DT};
use olx_experts::kitchen::{
    KitchenExpert, KitchenPhase, NonMarkovianKitchenConfig, NonMarkovianKitchenExpert,
};
use olx_experts::Expert;
use olx_tasks::kitchen::{load_model, Kitchen, KitchenConfig, Plan, Subtask};

fn alone(task: Subtask, episodes: u64, steps: usize, verbose: bool) {
    let model = load_model().unwrap();
    let config = KitchenConfig {
        max_steps: steps,
        end_on_success: false,
        ..KitchenConfig::default()
    };
    let mut env = Kitchen::with_model(config, model.clone()).unwrap();
    let mut expert = KitchenExpert::new(&model).unwrap();
    let (mut wins, mut oscillations, mut total_steps) = (0u64, 0u64, 0usize);
    for seed in 0..episodes {
        let home = {
            env.reset(seed).unwrap();
            env.data().qpos().to_vec()
        };
        let mut history = vec![env
            .reset_with(seed, Plan::starting_with(task), &home)
            .unwrap()];
        expert.reset(seed);
        let mut won = false;
        let mut n = 0;
        while n < steps {
            let a = expert.act(&history[history.len().saturating_sub(2)..]);
            if std::env::var_os("KITCHEN_TRACE").is_some() {
                let sc = expert.scene(history.last().unwrap()).unwrap();
                let h = sc.handle(task);
                println!(
                    "    {n:3} {:?} q7 {:.3} ee {:.3} {:.3} {:.3} h {:.3} {:.3} {:.3} w {:.3} q {:.3} a {:.2?}",
                    expert.phase(&sc).1, sc.q[6], sc.ee_pos.x, sc.ee_pos.y, sc.ee_pos.z, h.x, h.y, h.z,
                    sc.width(), olx_experts::kitchen::fsm::progress(task, &sc.q), a
                );
            }
            let s = env.step(&a).unwrap();
            if std::env::var_os("KITCHEN_CONTACTS").is_some() {
                print_contacts(&env);
            }
            n += 1;
            if s.failure.is_some() {
                println!("  seed {seed}: failure {:?}", s.failure);
                break;
            }
            history.push(s.obs);
            if env.current_subtask() != Some(task) {
                won = true;
                break;
            }
            if s.done {
                break;
            }
        }
        wins += u64::from(won);
        oscillations += u64::from(expert.oscillated());
        total_steps += n;
        if verbose || !won {
            let done = task.is_done(env.data().qpos());
            println!(
                "  seed {seed}: {} in {n} steps (done {done}, distance {:.3}), oscillated {}, phases {:?}",
                if won { "ok" } else { "FAILED" },
                task.distance(env.data().qpos()),
                expert.oscillated(),
                expert.visited().iter().map(|v| v.1).collect::<Vec<_>>()
            );
        }
    }
    let ci = wilson_interval(wins, episodes, Z_95);
    let (lo, hi) = (ci.low, ci.high);
    println!(
        "{:<10} alone: {wins}/{episodes} = {:.1}% (95% CI {:.1}–{:.1}%), oscillated {oscillations}, \
         mean {:.0} steps",
        task.name(),
        100.0 * wins as f64 / episodes as f64,
        100.0 * lo,
        100.0 * hi,
        total_steps as f64 / episodes as f64
    );
}

fn chain(seeds: std::ops::Range<u64>, steps: usize, verbose: bool, non_markovian: bool) {
    let model = load_model().unwrap();
    let config = KitchenConfig {
        max_steps: steps,
        ..KitchenConfig::default()
    };
    let mut env = Kitchen::with_model(config, model.clone()).unwrap();
    let mut expert: Box<dyn Expert> = if non_markovian {
        let cfg = NonMarkovianKitchenConfig::default();
        Box::new(NonMarkovianKitchenExpert::new(&model, cfg).unwrap())
    } else {
        Box::new(KitchenExpert::new(&model).unwrap())
    };
    // Reads the phase for the trace (the Markovian machine's, also under the injections).
    let mut tracer = KitchenExpert::new(&model).unwrap();
    let (mut wins, mut oscillations, mut win_steps) = (0u64, 0u64, 0usize);
    // Steps spent per (subtask, phase), over all episodes.
    let mut phase_steps: std::collections::BTreeMap<(&str, String), usize> = Default::default();
    let mut in_plans: std::collections::BTreeMap<&str, usize> = Default::default();
    let episodes = seeds.end - seeds.start;
    for seed in seeds {
        let mut history = vec![env.reset(seed).unwrap()];
        for t in env.plan().tasks() {
            *in_plans.entry(t.name()).or_default() += 1;
        }
        expert.reset(seed);
        let mut last;
        // The phases entered, in order, and the first one re-entered after it was left.
        let mut entered: Vec<(Option<Subtask>, KitchenPhase)> = Vec::new();
        let mut reentered = None;
        loop {
            let a = expert.act(&history[history.len().saturating_sub(2)..]);
            let sc = tracer.scene(history.last().unwrap()).unwrap();
            let (task, phase) = tracer.phase(&sc);
            if entered.last() != Some(&(task, phase)) {
                if reentered.is_none() && entered.contains(&(task, phase)) {
                    reentered = Some((task, *entered.last().unwrap(), phase, env.steps()));
                }
                entered.push((task, phase));
            }
            let key = (task.map_or("done", |t| t.name()), format!("{phase:?}"));
            *phase_steps.entry(key).or_default() += 1;
            if std::env::var_os("KITCHEN_TRACE").is_some() {
                println!(
                    "    {:3} {:?} {:?} ee {:.3} {:.3} {:.3} w {:.3} p {:.3} q {:.2?}",
                    env.steps(),
                    task,
                    phase,
                    sc.ee_pos.x,
                    sc.ee_pos.y,
                    sc.ee_pos.z,
                    sc.width(),
                    task.map_or(0.0, |t| olx_experts::kitchen::fsm::progress(t, &sc.q)),
                    &sc.q[..7]
                );
            }
            let s = env.step(&a).unwrap();
            if std::env::var_os("KITCHEN_CONTACTS").is_some() {
                print_contacts(&env);
            }
            let done = s.done;
            last = Some((s.success, s.failure.clone()));
            history.push(s.obs);
            if done {
                break;
            }
        }
        let (success, failure) = last.unwrap();
        wins += u64::from(success);
        if success {
            win_steps += env.steps();
        }
        let oscillated = !expert.keep_episode();
        oscillations += u64::from(oscillated);
        if verbose || !success {
            if let Some((task, (_, from), to, step)) = reentered {
                println!(
                    "  seed {seed}: {} re-entered {to:?} from {from:?} at step {step}",
                    task.map_or("done", |t| t.name())
                );
            }
            println!(
                "  seed {seed}: plan {:?}: {} after {} steps, achieved {:?}, oscillated {}, {failure:?}",
                env.plan().tasks().map(|t| t.name()),
                if success { "ok" } else { "FAILED" },
                env.steps(),
                Subtask::ALL
                    .into_iter()
                    .filter(|t| env.achieved().contains(*t))
                    .map(|t| t.name())
                    .collect::<Vec<_>>(),
                oscillated
            );
        }
    }
    let ci = wilson_interval(wins, episodes, Z_95);
    let (lo, hi) = (ci.low, ci.high);
    println!(
        "{}chain ({steps} steps): {wins}/{episodes} = {:.1}% (95% CI {:.1}–{:.1}%), oscillated \
         {oscillations}, successes after {:.0} steps on average",
        if non_markovian { "non-Markovian " } else { "" },
        100.0 * wins as f64 / episodes as f64,
        100.0 * lo,
        100.0 * hi,
        win_steps as f64 / wins.max(1) as f64
    );
    println!("mean steps by subtask and phase (per plan that holds the subtask):");
    for ((task, phase), n) in &phase_steps {
        let plans = in_plans.get(task).copied().unwrap_or(episodes as usize);
        println!(
            "  {task:<10} {phase:<12} {:6.1}",
            *n as f64 / plans.max(1) as f64
        );
    }
}

/// Control steps the arm needs at its top joint speeds to go from `a` to `b` (joints 1–7).
fn steps_at_top_speed(a: &[f64], b: &[f64]) -> f64 {
    (0..7)
        .map(|i| (b[i] - a[i]).abs() / ARM_TOP_SPEED[i] / DT)
        .fold(0.0, f64::max)
}

/// The segments of a subtask done alone: out to the handle (until the grasp phase), onto it
/// (grasp and close), the manipulation, and back (release, retreat, home).
const SEGMENTS: [&str; 4] = ["out", "onto", "manipulate", "back"];

/// Per segment of one subtask alone (seed `seed`): the steps it took, and for the free-space
/// segments and the manipulation the steps the arm's joint travel needs at top speed (the
/// contact segment has no such bound: `None`). `None` when the episode fails.
fn segments(
    env: &mut Kitchen,
    expert: &mut KitchenExpert,
    task: Subtask,
    seed: u64,
) -> Option<[(usize, Option<f64>); 4]> {
    let home = {
        env.reset(seed).unwrap();
        env.data().qpos().to_vec()
    };
    let mut history = vec![env
        .reset_with(seed, Plan::starting_with(task), &home)
        .unwrap()];
    expert.reset(seed);
    // The segment of each step and the arm's joints before it.
    let mut trace: Vec<(usize, Vec<f64>)> = Vec::new();
    let mut segment = 0;
    loop {
        let scene = expert.scene(history.last().unwrap()).unwrap();
        let phase = expert.phase(&scene).1;
        segment = segment.max(match phase {
            KitchenPhase::PrePreGrasp | KitchenPhase::PreGrasp => 0,
            KitchenPhase::Grasp | KitchenPhase::Close => 1,
            KitchenPhase::Manipulate
            | KitchenPhase::Lift
            | KitchenPhase::Carry
            | KitchenPhase::Lower => 2,
            KitchenPhase::Release | KitchenPhase::Retreat | KitchenPhase::Home => 3,
        });
        trace.push((segment, scene.q[..7].to_vec()));
        let a = expert.act(&history[history.len().saturating_sub(2)..]);
        let s = env.step(&a).unwrap();
        history.push(s.obs);
        if env.current_subtask() != Some(task) {
            break;
        }
        if s.done || s.failure.is_some() {
            return None;
        }
    }
    let end = env.data().qpos()[..7].to_vec();
    Some(std::array::from_fn(|k| {
        let steps: Vec<&(usize, Vec<f64>)> = trace.iter().filter(|(s, _)| *s == k).collect();
        let Some(first) = steps.first() else {
            return (0, Some(0.0));
        };
        let last = trace
            .iter()
            .find(|(s, _)| *s > k)
            .map_or(end.as_slice(), |(_, q)| q.as_slice());
        let bound = (k != 1).then(|| steps_at_top_speed(&first.1, last));
        (steps.len(), bound)
    }))
}

/// Each subtask alone against the arm's top joint speeds, then the seeded chains' length if
/// every free-space move and manipulation ran at top speed (the contact segments as measured).
fn floor(episodes: u64, chains: u64) {
    let model = load_model().unwrap();
    let config = KitchenConfig {
        max_steps: 250,
        end_on_success: false,
        ..KitchenConfig::default()
    };
    let mut env = Kitchen::with_model(config, model.clone()).unwrap();
    let mut expert = KitchenExpert::new(&model).unwrap();
    println!(
        "mean steps per segment, measured / at top joint speed ({:?} rad/s):",
        ARM_TOP_SPEED
    );
    println!(
        "  {:<10} {:>14} {:>14} {:>14} {:>14} {:>14}",
        "subtask", SEGMENTS[0], SEGMENTS[1], SEGMENTS[2], SEGMENTS[3], "total"
    );
    let mut bound_of = std::collections::BTreeMap::new();
    for task in Subtask::ALL {
        let runs: Vec<_> = (0..episodes)
            .filter_map(|seed| segments(&mut env, &mut expert, task, seed))
            .collect();
        let n = runs.len().max(1) as f64;
        let measured: Vec<f64> = (0..4)
            .map(|k| runs.iter().map(|r| r[k].0 as f64).sum::<f64>() / n)
            .collect();
        // The contact segment counts as measured in the bound.
        let bound: Vec<f64> = (0..4)
            .map(|k| {
                runs.iter()
                    .map(|r| r[k].1.unwrap_or(r[k].0 as f64))
                    .sum::<f64>()
                    / n
            })
            .collect();
        let cell = |k: usize| format!("{:.0} / {:.0}", measured[k], bound[k]);
        let (m, b) = (measured.iter().sum::<f64>(), bound.iter().sum::<f64>());
        println!(
            "  {:<10} {:>14} {:>14} {:>14} {:>14} {:>14}   ({} of {episodes} done)",
            task.name(),
            cell(0),
            format!("{:.0} / —", measured[1]),
            cell(2),
            cell(3),
            format!("{m:.0} / {b:.0}"),
            runs.len()
        );
        bound_of.insert(task, (m, b, measured[3], bound[3]));
    }
    // A chain ends when its fourth subtask is done: that one does not go back home.
    let chain_length = |seed: u64, bounded: bool| -> f64 {
        let plan = Plan::sample(seed);
        let tasks = plan.tasks();
        let of = |t: &Subtask| {
            let (m, b, mb, bb) = bound_of[t];
            if bounded {
                (b, bb)
            } else {
                (m, mb)
            }
        };
        tasks.iter().map(|t| of(t).0).sum::<f64>() - of(&tasks[3]).1
    };
    for (label, bounded) in [("as measured alone", false), ("at top joint speed", true)] {
        let lengths: Vec<f64> = (0..chains).map(|s| chain_length(s, bounded)).collect();
        let within = lengths.iter().filter(|&&l| l <= 280.0).count();
        let mean = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
        println!(
            "chains of seeds 0–{}, summed from the subtasks {label}: {mean:.0} steps on average, \
             {within}/{chains} within 280",
            chains.saturating_sub(1)
        );
    }
}

/// Prints every contact of the env's current state, by geom names.
fn print_contacts(env: &Kitchen) {
    let m = env.data().model().clone();
    for c in env.data().contacts() {
        println!(
            "      contact {} - {}",
            m.name_of(c.geom1).unwrap_or("?"),
            m.name_of(c.geom2).unwrap_or("?")
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let verbose = args.iter().any(|a| a == "-v");
    let non_markovian = args.iter().any(|a| a == "--non-markovian");
    let pos: Vec<&String> = args.iter().filter(|a| !a.starts_with('-')).collect();
    let what = pos.first().map(|s| s.as_str()).unwrap_or("all");
    let episodes: u64 = pos
        .get(1)
        .map(|s| s.parse().expect("EPISODES"))
        .unwrap_or(20);
    let steps: Option<usize> = pos.get(2).map(|s| s.parse().expect("STEPS"));
    let from: u64 = args
        .iter()
        .find_map(|a| a.strip_prefix("--from="))
        .map_or(0, |s| s.parse().expect("--from=SEED"));
    match what {
        "chain" => chain(
            from..from + episodes,
            steps.unwrap_or(280),
            verbose,
            non_markovian,
        ),
        "floor" => floor(episodes, steps.map_or(50, |s| s as u64)),
        "all" => {
            for t in Subtask::ALL {
                alone(t, episodes, steps.unwrap_or(200), verbose);
            }
        }
        name => {
            let task = Subtask::ALL
                .into_iter()
                .find(|t| t.name() == name)
                .unwrap_or_else(|| panic!("unknown subtask {name:?}"));
            alone(task, episodes, steps.unwrap_or(200), verbose);
        }
    }
}
