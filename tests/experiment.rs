//! An experiment grid at toy size: every arm trained and swept, the tables, plot and
//! RESULTS.md written; a rerun redoes nothing, and a lost point is the only thing redone.

use olx::catalog::{ExpertName, TaskName};
use olx::eval::SweepConfig;
use olx::experiment::{run_experiment, Expectation, ExperimentConfig, Grid, NoiseLevel, Shape};
use std::path::Path;

fn toy(out: &Path) -> ExperimentConfig {
    let mut cfg = ExperimentConfig {
        name: "toy".into(),
        out: out.to_path_buf(),
        grid: Grid {
            tasks: vec![TaskName::PushTM],
            experts: vec![ExpertName::Markovian],
            demos: vec![2, 3],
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
        expect: vec![Expectation {
            task: None,
            expert: Some(ExpertName::Markovian),
            demos: None,
            t_o: None,
            double_encoder: None,
            injection: None,
            shape: Shape::Decreasing,
        }],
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
fn a_grid_runs_once_and_resumes_only_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = toy(dir.path());
    let r = run_experiment(&ExperimentConfig {
        sweep_jobs: Some(3),
        ..cfg.clone()
    })
    .unwrap();
    assert_eq!(r.trained.len(), 2);
    // Three points at a time, reported in the grid's order.
    assert_eq!(
        r.swept,
        [
            "pusht-m_markovian_d2_to2_s0/texec2",
            "pusht-m_markovian_d2_to2_s0/texec4",
            "pusht-m_markovian_d3_to2_s0/texec2",
            "pusht-m_markovian_d3_to2_s0/texec4"
        ]
    );
    // One store for both arms, as large as the larger.
    assert_eq!(r.demos.len(), 1);
    assert_eq!(r.demos[0].episodes, 3);
    assert_eq!(r.arms.len(), 2);
    assert_eq!(r.arms[0].label, "2 demos");
    for a in &r.arms {
        assert_eq!(a.points.len(), 2, "{a:?}");
        assert!(a.points.iter().all(|p| p.rate.n == 2));
        assert_eq!(a.expected, Some(Shape::Decreasing));
    }
    for f in [
        "episodes.csv",
        "success_horizon.csv",
        "RESULTS.md",
        "experiment.json",
    ] {
        assert!(dir.path().join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 2 * 2, "{csv}");
    let md = std::fs::read_to_string(dir.path().join("RESULTS.md")).unwrap();
    assert!(md.contains("| 3 demos |"), "{md}");

    // A rerun trains and sweeps nothing and gives the same table.
    let again = run_experiment(&cfg).unwrap();
    assert!(
        again.trained.is_empty() && again.swept.is_empty(),
        "{again:?}"
    );
    assert_eq!(again.arms, r.arms);
    // …and leaves the record of the run that did the work.
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("experiment.json")).unwrap())
            .unwrap();
    assert_eq!(record["trained"].as_array().unwrap().len(), 2);

    // A lost point is swept again, and only it; so is every point of a changed sweep.
    let lost = dir.path().join("points/pusht-m_markovian_d3_to2_s0/texec4");
    std::fs::remove_dir_all(&lost).unwrap();
    let third = run_experiment(&cfg).unwrap();
    assert!(third.trained.is_empty());
    assert_eq!(third.swept, ["pusht-m_markovian_d3_to2_s0/texec4"]);
    assert_eq!(third.arms, r.arms);
    // A run interrupted before its report continues from its last checkpoint (here the final
    // one, so nothing is trained again) and its points are swept again.
    let arm = dir.path().join("runs/pusht-m_markovian_d3_to2_s0");
    let model = arm.join("checkpoints/latest/model.safetensors");
    let written = || std::fs::metadata(&model).unwrap().modified().unwrap();
    let before = written();
    std::fs::remove_file(arm.join("train.json")).unwrap();
    let resumed = run_experiment(&cfg).unwrap();
    assert_eq!(resumed.trained, ["pusht-m_markovian_d3_to2_s0"]);
    assert_eq!(resumed.swept.len(), 2, "{resumed:?}");
    assert_eq!(
        written(),
        before,
        "the finished checkpoint was trained again"
    );
    assert_eq!(resumed.arms, r.arms);
    let mut longer = cfg.clone();
    longer.sweep.max_steps = Some(6);
    assert_eq!(run_experiment(&longer).unwrap().swept.len(), 4);
    // A finished run trained with other settings than asked for now is trained anew, with its
    // points; back at the old settings, the same happens again.
    let mut warmer = longer.clone();
    warmer.train.train.warmup_steps = 2;
    let retrained = run_experiment(&warmer).unwrap();
    assert_eq!((retrained.trained.len(), retrained.swept.len()), (2, 4));
    let back = run_experiment(&longer).unwrap();
    assert_eq!((back.trained.len(), back.swept.len()), (2, 4));
    assert!(run_experiment(&longer).unwrap().trained.is_empty());
    // A finished run whose checkpoints were deleted cannot say what it was trained with: it
    // stands with its points (its tables are rebuilt from them), nothing is trained or swept.
    let kept = dir
        .path()
        .join("runs/pusht-m_markovian_d2_to2_s0/checkpoints");
    std::fs::remove_dir_all(&kept).unwrap();
    let tables = run_experiment(&longer).unwrap();
    assert_eq!((tables.trained.len(), tables.swept.len()), (0, 0));
    assert_eq!(tables.arms, back.arms);

    // Demos made again with the same content (as in a fresh clone) keep the finished runs and
    // their points; demos of other content make every policy of that store, and its points, new.
    std::fs::remove_dir_all(dir.path().join("demos")).unwrap();
    let remade = run_experiment(&longer).unwrap();
    assert_eq!((remade.trained.len(), remade.swept.len()), (0, 0));
    // (A 4-demo arm makes the store anew with a fourth episode: the 2-demo arm's store hash
    // no longer matches and it retrains, though its first two episodes are the same.)
    let mut other = longer.clone();
    other.grid.demos = vec![2, 4];
    let fresh = run_experiment(&other).unwrap();
    assert_eq!((fresh.trained.len(), fresh.swept.len()), (2, 4));
    // A report written before the store hash was recorded gets it on a rerun.
    let report = dir
        .path()
        .join("runs/pusht-m_markovian_d4_to2_s0/train.json");
    let mut r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let hash = r["store_hash"].clone();
    assert!(hash.is_string(), "{r}");
    r.as_object_mut().unwrap().remove("store_hash");
    std::fs::write(&report, r.to_string()).unwrap();
    assert!(run_experiment(&other).unwrap().trained.is_empty());
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["store_hash"], hash);
}

#[test]
fn a_bad_grid_is_named_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = toy(&dir.path().join("never"));
    cfg.grid.demos = vec![];
    let e = run_experiment(&cfg).unwrap_err();
    assert!(e.to_string().contains("grid.demos"), "{e}");
    let mut cfg = toy(&dir.path().join("never"));
    cfg.sweep_jobs = Some(0);
    let e = run_experiment(&cfg).unwrap_err();
    assert!(e.to_string().contains("sweep_jobs"), "{e}");
    assert!(!dir.path().join("never").exists());
}

#[test]
fn each_noise_setting_gets_its_own_store_executed_with_its_noise() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = toy(dir.path());
    cfg.grid.demos = vec![2];
    cfg.grid.t_o = vec![1];
    cfg.grid.noise = vec![
        NoiseLevel {
            scale: 0.0,
            clean_fraction: 1.0,
        },
        NoiseLevel {
            scale: 1.0,
            clean_fraction: 0.0,
        },
    ];
    cfg.sweep.t_exec = vec![2];
    let r = run_experiment(&cfg).unwrap();
    assert_eq!((r.demos.len(), r.trained.len(), r.swept.len()), (2, 2, 2));
    let store = |name: &str| {
        olx::core::dataset::EpisodeStore::open(dir.path().join("demos").join(name)).unwrap()
    };
    let clean = store("pusht-m_markovian_n0_a1.zarr");
    let noisy = store("pusht-m_markovian_n1_a0.zarr");
    let noise_of =
        |s: &olx::core::dataset::EpisodeStore| s.metas()[0].extra["execution_noise"].clone();
    assert_eq!(noise_of(&clean), serde_json::Value::Null);
    assert_eq!(noise_of(&noisy)["std"], serde_json::json!([0.01]));
    assert_eq!(r.arms[1].label, "sigma_u=1, alpha=0");
    assert!(dir
        .path()
        .join("runs/pusht-m_markovian_d2_to1_n1_a0_s0/train.json")
        .is_file());
}

#[test]
fn another_experiments_finished_run_of_the_same_arm_is_reused_and_only_then() {
    let dir = tempfile::tempdir().unwrap();
    let mut first = toy(&dir.path().join("first"));
    first.grid.demos = vec![2];
    let done = run_experiment(&first).unwrap();
    assert_eq!(done.trained.len(), 1);

    // Same arm, same settings and demos: the run is taken, the points are swept here.
    let second = ExperimentConfig {
        out: dir.path().join("second"),
        reuse_runs_from: vec![first.out.clone()],
        ..first.clone()
    };
    let r = run_experiment(&second).unwrap();
    assert!(r.trained.is_empty(), "{r:?}");
    let arm = "pusht-m_markovian_d2_to2_s0";
    assert_eq!(
        r.reused_runs.get(arm),
        Some(&first.out.join("runs").join(arm))
    );
    assert_eq!(r.swept.len(), 2);
    assert!(second.out.join("points").join(arm).is_dir());
    assert!(!second.out.join("runs").join(arm).exists());
    assert_eq!(r.arms, done.arms);

    // Other training settings: the run there does not stand in, the arm trains here.
    let mut third = ExperimentConfig {
        out: dir.path().join("third"),
        ..second.clone()
    };
    third.train.train.seed += 1;
    let r = run_experiment(&third).unwrap();
    assert_eq!(r.trained, [arm]);
    assert!(r.reused_runs.is_empty());
}
