//! The quick start on Kitchen at toy size: both experts' demos, one policy each, the sweep;
//! the policy of the non-Markovian demos does not see the plan, the Markovian one does; the
//! sweep records the subtasks each episode achieved.

use olx::catalog::TaskName;
use olx::eval::SweepConfig;
use olx::policy::checkpoint::read_meta;
use olx::policy::net::NetConfig;
use olx::quickstart::{run_quickstart, QuickstartConfig};

#[test]
fn kitchen_quickstart_hides_the_plan_from_the_non_markovian_policy() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = QuickstartConfig {
        out: dir.path().to_path_buf(),
        task: TaskName::Kitchen,
        demos: 1,
        train_jobs: Some(1),
        videos: None,
        sweep: SweepConfig {
            t_exec: vec![4],
            episodes: 1,
            n_envs: 1,
            max_steps: Some(4),
            print_table: false,
            ..SweepConfig::default()
        },
        ..QuickstartConfig::default()
    };
    cfg.train.t_p = 4;
    cfg.train.steps = Some(1);
    cfg.train.val_ratio = 0.0;
    cfg.train.net.down_dims = vec![8, 16];
    cfg.train.net.diffusion_step_embed_dim = 8;
    cfg.train.train.batch_size = 8;
    cfg.train.train.warmup_steps = 1;
    cfg.train.train.progress = false;
    let report = run_quickstart(&cfg).unwrap();
    assert_eq!(report.sweep.n_episodes, 2);
    // Kitchen is made of subtasks: every episode records how many it achieved (none in 4
    // steps from the start), and the sweep tables them.
    let records = olx::report::read_episodes_csv(&dir.path().join("episodes.csv")).unwrap();
    assert_eq!(records.len(), 2);
    assert!(
        records.iter().all(|r| r.subtasks_done == Some(0)),
        "{records:?}"
    );
    assert_eq!(report.sweep.subtasks.len(), 2);
    assert!(dir.path().join("subtasks.csv").is_file());
    let inputs: Vec<(Vec<String>, usize)> = report
        .training
        .iter()
        .map(|r| {
            let meta = read_meta::<NetConfig>(r.checkpoints.last().unwrap()).unwrap();
            (meta.inputs.unwrap().low_dim, meta.model.low_dim)
        })
        .collect();
    assert_eq!(
        inputs[0],
        (
            vec![
                "agent_pos".to_string(),
                "object_state".into(),
                "subtask_sequence".into()
            ],
            9 + 21 + 28
        )
    );
    assert_eq!(
        inputs[1],
        (vec!["agent_pos".to_string(), "object_state".into()], 9 + 21)
    );
}
