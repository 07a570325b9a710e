//! The quick start on the two ARX-5 scenes at toy size: SinglePillDispense and SlipIntoBaggie
//! each run through the whole pipeline (both experts' demos, one policy each, the sweep) from
//! a config.

use olx::catalog::TaskName;
use olx::policy::checkpoint::read_meta;
use olx::policy::net::NetConfig;
use olx::quickstart::{run_quickstart, QuickstartConfig};

/// Runs the toy quick start of `task` and checks the policies' inputs: 16 robot values plus
/// `task_dim` task values, 14 actions.
fn runs_demos_training_and_a_sweep(task: TaskName, task_dim: usize) {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg: QuickstartConfig = toml::from_str(&format!(
        r#"
        task = "{task}"
        demos = 1
        train_jobs = 1
        [sweep]
        t_exec = [2]
        episodes = 1
        n_envs = 1
        max_steps = 3
        print_table = false
        "#
    ))
    .unwrap();
    cfg.out = dir.path().to_path_buf();
    cfg.videos = None;
    cfg.train.t_p = 4;
    cfg.train.steps = Some(1);
    cfg.train.val_ratio = 0.0;
    cfg.train.net.down_dims = vec![8, 16];
    cfg.train.net.diffusion_step_embed_dim = 8;
    cfg.train.train.batch_size = 8;
    cfg.train.train.warmup_steps = 1;
    cfg.train.train.progress = false;
    assert_eq!(cfg.task, task);
    let report = run_quickstart(&cfg).unwrap();
    assert_eq!(report.sweep.n_episodes, 2);
    for r in &report.training {
        let meta = read_meta::<NetConfig>(r.checkpoints.last().unwrap()).unwrap();
        assert_eq!(meta.model.low_dim, 16 + task_dim);
        assert_eq!(meta.action_dim, 14);
    }
}

#[test]
fn the_pill_task_runs_demos_training_and_a_sweep() {
    runs_demos_training_and_a_sweep(TaskName::SinglePillDispense, 4 + 3 * 24);
}

#[test]
fn the_baggie_task_runs_demos_training_and_a_sweep() {
    runs_demos_training_and_a_sweep(TaskName::SlipIntoBaggie, 2 + 3 * 56);
}
