//! The sweep on the mock 1-D environment: output files, their headers and rows, atomic
//! replacement, config defaults and errors.

mod eval_support;

use eval_support::{plan, PointEnv};
use olx::eval::{
    sweep, sweep_seeds, ChunkPolicy, EvalError, HistoryPolicy, PolicyEntry, SweepConfig,
};
use olx::report::read_episodes_csv;
use olx_core::env::Observation;
use std::convert::Infallible;

fn config(t_exec: Vec<usize>) -> SweepConfig {
    SweepConfig {
        t_exec,
        episodes: 4,
        n_envs: 2,
        print_table: false,
        title: "point".into(),
        policies: vec![
            PolicyEntry {
                name: "planner".into(),
                checkpoints: vec!["a".into(), "b".into()],
            },
            PolicyEntry {
                name: "short".into(),
                checkpoints: vec!["c".into()],
            },
        ],
        ..SweepConfig::default()
    }
}

/// Checkpoint "b" is a worse planner (half speed), "short" plans 10-step chunks.
fn load(name: &str, ckpt: &str) -> Result<Box<dyn ChunkPolicy>, Infallible> {
    let slow = ckpt == "b";
    let len = if name == "short" { 10 } else { 15 };
    Ok(Box::new(
        HistoryPolicy::new(2, move |_, h: &[Observation]| {
            let mut c = plan(h.last().unwrap(), len);
            if slow {
                c.iter_mut().for_each(|a| a[0] *= 0.5);
            }
            Ok(c)
        })
        .with_chunk_len(len),
    ))
}

fn make_env(_: usize) -> Result<PointEnv, Infallible> {
    Ok(PointEnv::new(80, true))
}

#[test]
fn sweep_writes_every_file_with_headers_and_rows() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let cfg = config(vec![1, 10]);
    let summary = sweep(&cfg, &out, make_env, load).unwrap();

    // 3 (policy, checkpoint) pairs × 2 horizons × 4 episodes.
    assert_eq!(summary.n_episodes, 24);
    let records = read_episodes_csv(&out.join("episodes.csv")).unwrap();
    assert_eq!(records, summary.records);
    assert_eq!(records.len(), 24);
    let seeds = sweep_seeds(cfg.seed_base, 4);
    for r in &records {
        assert!(seeds.contains(&r.seed));
        assert_eq!(r.t_o, 2);
    }
    // Closed loop succeeds, the 10-step open loop falls off the cliff.
    assert!(records.iter().filter(|r| r.t_exec == 1).all(|r| r.success));
    // ("b" moves at half speed, so its 10-step chunks stop short of the cliff.)
    let fast_open = records
        .iter()
        .filter(|r| r.t_exec == 10 && r.checkpoint != "b");
    assert!(
        fast_open.clone().count() == 8
            && fast_open
                .clone()
                .all(|r| r.failure.as_deref() == Some("fell_off"))
    );

    let text = std::fs::read_to_string(out.join("success_horizon.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "policy,t_o,t_exec,checkpoint,n,successes,rate,ci_low,ci_high"
    );
    // One row per policy and T_exec (best checkpoint): planner@1, planner@10, short@1, short@10.
    assert_eq!(lines.len(), 5, "{text}");
    assert!(lines[1].starts_with("planner,2,1,"), "{}", lines[1]);
    assert!(lines[1].contains(",4,4,1.0000,"), "{}", lines[1]);
    assert!(
        lines[4].starts_with("short,2,10,c,4,0,0.0000,"),
        "{}",
        lines[4]
    );

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["n_episodes"], 24);
    assert_eq!(json["points"].as_array().unwrap().len(), 4);
    assert_eq!(json["config"]["t_exec"], serde_json::json!([1, 10]));
    assert_eq!(summary.plot_error, None);
    for f in ["success_horizon.png", "success_horizon.svg"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 100, "{f}");
    }
    assert_eq!(summary.files.len(), 5);
}

#[test]
fn a_task_made_of_subtasks_has_them_recorded_and_tabled() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let staged = |_: usize| {
        let mut env = PointEnv::new(80, true);
        env.staged = true;
        Ok::<_, Infallible>(env)
    };
    let summary = sweep(&config(vec![1, 10]), &out, staged, load).unwrap();
    let records = read_episodes_csv(&out.join("episodes.csv")).unwrap();
    assert_eq!(records, summary.records);
    // A success passed the trigger and reached the goal; a fall off the cliff passed the
    // trigger only.
    for r in &records {
        let want = match (r.success, r.failure.as_deref()) {
            (true, _) => 2,
            (false, Some("fell_off")) => 1,
            (false, _) => r.subtasks_done.unwrap().min(1),
        };
        assert_eq!(r.subtasks_done, Some(want), "{r:?}");
    }
    // One row per (policy, T_o, T_exec, checkpoint), all episodes counted.
    assert_eq!(summary.subtasks.len(), 6);
    assert_eq!(summary.subtasks.iter().map(|p| p.n).sum::<u64>(), 24);
    let text = std::fs::read_to_string(out.join("subtasks.csv")).unwrap();
    assert!(
        text.starts_with("policy,t_o,t_exec,checkpoint,n,mean,at_least_1,at_least_2\n"),
        "{text}"
    );
    assert_eq!(text.lines().count(), 7, "{text}");
    assert!(summary.files.contains(&out.join("subtasks.csv")));
    // The plain environment has neither the column nor the file.
    let plain = dir.path().join("plain");
    sweep(&config(vec![1]), &plain, make_env, load).unwrap();
    let text = std::fs::read_to_string(plain.join("episodes.csv")).unwrap();
    assert!(!text.contains("subtasks_done"), "{text}");
    assert!(!plain.join("subtasks.csv").exists());
}

#[test]
fn a_failed_sweep_leaves_the_old_results_and_a_new_one_replaces_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_path_buf();
    std::fs::write(out.join("episodes.csv"), "old").unwrap();
    // T_exec 12 exceeds the "short" policy's 10-step chunks: a clear error, nothing written.
    let err = sweep(&config(vec![1, 12]), &out, make_env, load).unwrap_err();
    assert!(
        matches!(
            err,
            EvalError::ChunkTooShort {
                len: 10,
                t_exec: 12,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("episodes.csv")).unwrap(),
        "old"
    );
    assert!(!out.join("success_horizon.csv").exists());

    sweep(&config(vec![2]), &out, make_env, load).unwrap();
    let text = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert!(text.starts_with("policy,t_o,t_exec,checkpoint,seed,success,steps,failure\n"));
    assert_eq!(text.lines().count(), 1 + 12);
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains("tmp")), "{names:?}");
}

#[test]
fn sweep_is_the_same_with_one_or_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let run = |threads, sub: &str| {
        let cfg = SweepConfig {
            threads: Some(threads),
            workers: Some(1),
            ..config(vec![3, 6])
        };
        sweep(&cfg, &dir.path().join(sub), make_env, load)
            .unwrap()
            .records
    };
    assert_eq!(run(1, "one"), run(2, "two"));
}

#[test]
fn sweep_is_the_same_with_one_or_three_workers() {
    let dir = tempfile::tempdir().unwrap();
    let run = |workers, sub: &str| {
        let cfg = SweepConfig {
            workers: Some(workers),
            ..config(vec![1, 3, 10])
        };
        let out = dir.path().join(sub);
        let summary = sweep(&cfg, &out, make_env, load).unwrap();
        let csv = std::fs::read_to_string(out.join("success_horizon.csv")).unwrap();
        (summary.records, csv)
    };
    let (one, one_csv) = run(1, "one");
    let (three, three_csv) = run(3, "three");
    // 3 (policy, checkpoint) pairs × 3 horizons × 4 episodes, in the same order.
    assert_eq!(one.len(), 36);
    assert_eq!(one, three);
    assert_eq!(one_csv, three_csv);
    // A failing checkpoint stops every worker with its error.
    let failing = |name: &str, ckpt: &str| {
        if ckpt == "c" {
            Err(std::io::Error::other("corrupt weights"))
        } else {
            Ok(load(name, ckpt).unwrap())
        }
    };
    let cfg = SweepConfig {
        workers: Some(2),
        ..config(vec![1, 3])
    };
    let err = sweep(&cfg, &dir.path().join("bad"), make_env, failing).unwrap_err();
    assert!(
        matches!(err, EvalError::Setup { .. }) && err.to_string().contains("checkpoint c"),
        "{err}"
    );
    assert!(!dir.path().join("bad").join("episodes.csv").exists());
}

#[test]
fn config_defaults_and_errors() {
    let d = SweepConfig::default();
    assert_eq!(d.t_exec, vec![1, 2, 3, 4, 5, 6, 8, 10, 12, 15]);
    assert_eq!(
        (d.episodes, d.n_envs, d.seed_base, d.batched),
        (50, 8, 100_000, true)
    );
    // A partial config fills in the defaults.
    let c: SweepConfig = serde_json::from_str(
        r#"{"episodes": 3, "policies": [{"name": "m", "checkpoints": ["e5"]}]}"#,
    )
    .unwrap();
    assert_eq!(
        (c.episodes, c.t_exec.len(), c.policies[0].name.as_str()),
        (3, 10, "m")
    );
    assert_eq!(sweep_seeds(10, 3), vec![10, 11, 12]);

    let dir = tempfile::tempdir().unwrap();
    let no_policies = SweepConfig::default();
    assert!(matches!(
        sweep(&no_policies, dir.path(), make_env, load),
        Err(EvalError::InvalidConfig {
            field: "policies",
            ..
        })
    ));
    let zero = SweepConfig {
        episodes: 0,
        ..config(vec![1])
    };
    assert!(matches!(
        sweep(&zero, dir.path(), make_env, load),
        Err(EvalError::InvalidConfig {
            field: "episodes",
            ..
        })
    ));
    let no_workers = SweepConfig {
        workers: Some(0),
        ..config(vec![1])
    };
    assert!(matches!(
        sweep(&no_workers, dir.path(), make_env, load),
        Err(EvalError::InvalidConfig {
            field: "workers",
            ..
        })
    ));
    let bad_env =
        |_: usize| -> Result<PointEnv, std::io::Error> { Err(std::io::Error::other("no scene")) };
    let err = sweep(&config(vec![1]), dir.path(), bad_env, load).unwrap_err();
    assert!(
        matches!(err, EvalError::Setup { .. }) && err.to_string().contains("environment 0"),
        "{err}"
    );
}
