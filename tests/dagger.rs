//! HG-DAgger by rule at toy size: replays are exact, corrections restart the expert from a
//! saved state, and a whole run (base, rounds, tables) resumes without redoing rounds.

use olx::catalog::{ExpertName, TaskName};
use olx::core::dataset::EpisodeStore;
use olx::dagger::{correct, replay, run_dagger, DaggerConfig};
use olx::eval::SweepConfig;
use olx::experiment::{ExperimentConfig, Grid};
use olx::experts::expert::Expert;
use olx::experts::rollout::run_episode;
use std::path::Path;

#[test]
fn a_replay_retraces_the_episode_and_a_correction_starts_from_its_state() {
    let task = TaskName::PushTM;
    let mut env = task.make_env().unwrap();
    let mut expert = ExpertName::Markovian.make(task);
    let ep = run_episode(&mut env, &mut expert, 5).unwrap();
    assert!(ep.outcome.success);
    let r = replay(&mut env, 5, &ep.actions).unwrap();
    assert_eq!(r.observations, ep.observations);
    assert_eq!(r.states.len(), ep.actions.len());

    // From a state halfway, the expert finishes in fewer steps than the whole episode took,
    // and the correction starts at that state's observation.
    let mid = ep.actions.len() / 2;
    let fix = correct(&mut env, &mut expert, &r.states[mid], 9)
        .unwrap()
        .expect("the expert finishes from halfway");
    assert_eq!(fix.observations[0], ep.observations[mid]);
    assert!(
        fix.actions.len() < ep.actions.len(),
        "{}",
        fix.actions.len()
    );
    assert_eq!(fix.observations.len(), fix.actions.len() + 1);
    // Deterministic expert, same state: the same correction.
    let again = correct(&mut env, &mut expert, &r.states[mid], 9)
        .unwrap()
        .unwrap();
    assert_eq!(again.actions, fix.actions);
    // A state of another task is refused.
    let mut other = TaskName::PushTD.make_env().unwrap();
    let mut judge = ExpertName::Markovian.make(TaskName::PushTD);
    judge.reset(0);
    assert!(correct(&mut other, &mut judge, &r.states[mid], 0).is_err());
}

fn toy_base(dir: &Path) -> ExperimentConfig {
    let mut cfg = ExperimentConfig {
        name: "toy base".into(),
        out: dir.join("base"),
        grid: Grid {
            tasks: vec![TaskName::PushTM],
            experts: vec![ExpertName::Markovian],
            demos: vec![2],
            ..Grid::default()
        },
        train_jobs: Some(1),
        sweep: SweepConfig {
            t_exec: vec![2, 4],
            episodes: 2,
            n_envs: 2,
            max_steps: Some(5),
            print_table: false,
            ..SweepConfig::default()
        },
        ..ExperimentConfig::default()
    };
    cfg.train.t_p = 4;
    cfg.train.steps = Some(1);
    cfg.train.val_ratio = 0.0;
    cfg.train.net.down_dims = vec![8, 16];
    cfg.train.net.diffusion_step_embed_dim = 8;
    cfg.train.train.batch_size = 4;
    cfg.train.train.warmup_steps = 1;
    cfg.train.train.progress = false;
    cfg
}

#[test]
fn rounds_add_corrections_fine_tune_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let base_path = dir.path().join("base.toml");
    std::fs::write(&base_path, toml::to_string(&toy_base(dir.path())).unwrap()).unwrap();
    let cfg = DaggerConfig {
        name: "toy dagger".into(),
        out: dir.path().join("dagger"),
        base: base_path,
        t_exec: vec![2],
        rounds: 2,
        failures: 2,
        max_rollouts: 4,
        corrections: 1,
        tries: 2,
        finetune_steps: 1,
        ..DaggerConfig::default()
    };
    let r = run_dagger(&cfg).unwrap();
    // A 5-step time limit: every rollout of the toy policy fails.
    assert_eq!(r.rounds.len(), 2);
    assert_eq!(r.ran.len(), 2);
    for (i, round) in r.rounds.iter().enumerate() {
        assert_eq!(round.round, i + 1);
        assert_eq!((round.rollouts, round.failures), (4, 4));
        assert_eq!(round.corrections.len(), 1, "{round:?}");
        // Demos + one correction per round so far.
        assert_eq!(round.data_episodes, 2 + i + 1);
        assert_eq!(round.point.rate.n, 2);
    }
    // Round 2 rolls out round 1's best checkpoint.
    assert_eq!(r.rounds[1].rolled_out, r.rounds[0].point.checkpoint);
    let data = EpisodeStore::open(
        cfg.out
            .join("branches/pusht-m_markovian_d2_to2_s0/texec2/round2/data.zarr"),
    )
    .unwrap();
    assert_eq!(data.n_episodes(), 4);
    let extra = &data.metas()[3].extra["hg_dagger"];
    assert_eq!(extra["round"], 2);
    assert_eq!(r.arms.len(), 1);
    assert_eq!(r.arms[0].rounds.len(), 3);
    assert!(r.arms[0].rounds.iter().all(|p| p.len() == 1));
    let md = std::fs::read_to_string(cfg.out.join("RESULTS.md")).unwrap();
    assert!(md.contains("round 2"), "{md}");
    assert!(cfg.out.join("success_horizon.csv").is_file());

    // A rerun redoes nothing; a lost round is redone, and only it.
    let again = run_dagger(&cfg).unwrap();
    assert!(again.ran.is_empty(), "{:?}", again.ran);
    std::fs::remove_file(
        cfg.out
            .join("branches/pusht-m_markovian_d2_to2_s0/texec2/round2/round.json"),
    )
    .unwrap();
    let third = run_dagger(&cfg).unwrap();
    assert_eq!(third.ran, ["pusht-m_markovian_d2_to2_s0/texec2/round2"]);
}

#[test]
fn a_base_without_the_branch_horizon_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let base_path = dir.path().join("base.toml");
    std::fs::write(&base_path, toml::to_string(&toy_base(dir.path())).unwrap()).unwrap();
    let cfg = DaggerConfig {
        out: dir.path().join("dagger"),
        base: base_path,
        t_exec: vec![3],
        ..DaggerConfig::default()
    };
    let e = run_dagger(&cfg).unwrap_err();
    assert!(e.to_string().contains("T_exec 3"), "{e}");
    assert!(!dir.path().join("base").exists());
    let missing = DaggerConfig {
        base: dir.path().join("nope.toml"),
        ..cfg
    };
    let e = run_dagger(&missing).unwrap_err();
    assert!(e.to_string().contains("nope.toml"), "{e}");
}
