//! `olx ppo` end to end at a tiny size: the job trains, saves, draws its curve and evaluates;
//! the saved agent is a Markovian expert whose demos go through `olx demos` like the
//! scripted experts'.

use olx::catalog::{ExpertName, TaskName};
use olx::core::dataset::EpisodeStore;
use olx::core::env::Env;
use olx::demos::{generate_demos, DemosConfig, DemosError};
use olx::ppo_expert::{train_ppo_expert, PpoExpert, PpoJobConfig, PpoJobReport};
use olx_experts::Expert;
use olx_policy::ppo::PpoConfig;

fn tiny_job(out: &std::path::Path) -> PpoJobConfig {
    PpoJobConfig {
        out: out.to_path_buf(),
        n_envs: 2,
        minutes: None,
        eval_episodes: 2,
        threads: Some(2),
        ppo: PpoConfig {
            total_steps: 2 * 16 * 2,
            n_steps: 16,
            epochs: 1,
            minibatches: 2,
            hidden: vec![16, 16],
            ..PpoConfig::default()
        },
        ..PpoJobConfig::default()
    }
}

#[test]
fn a_ppo_agent_trains_saves_and_records_demos_as_an_expert() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ppo");
    let r = train_ppo_expert(&tiny_job(&out)).unwrap();
    assert_eq!((r.steps, r.iterations), (64, 2));
    assert_eq!(r.success.n, 2);
    let csv = std::fs::read_to_string(&r.curve).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2, "{csv}");
    assert!(csv.starts_with("steps,episodes,success_rate"));
    let report: PpoJobReport =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report, r);
    assert!(r.agent.join("agent.safetensors").is_file());

    // The agent acts on the newest observation only: Markovian by construction.
    let mut expert = PpoExpert::load(TaskName::PushTM, &r.agent).unwrap();
    let mut env = TaskName::PushTM.make_env().unwrap();
    let o0 = env.reset(5).unwrap();
    let first = expert.act(std::slice::from_ref(&o0));
    assert_eq!(first.len(), 2);
    let o1 = env.step(&first).unwrap().obs;
    let a1 = expert.act(&[o0.clone(), o1.clone()]);
    assert_eq!(
        a1,
        PpoExpert::load(TaskName::PushTM, &r.agent)
            .unwrap()
            .act(&[o1])
    );

    // Its demos: failures kept (a 64-step agent does not push the T home), the agent
    // recorded per episode, the first action the agent's on the reset observation.
    let demos = DemosConfig {
        task: TaskName::PushTM,
        expert: ExpertName::Ppo,
        ppo_agent: Some(r.agent.clone()),
        keep_failures: true,
        episodes: 2,
        seed_base: 5,
        threads: Some(2),
        out: dir.path().join("ppo.zarr"),
        ..DemosConfig::default()
    };
    let rep = generate_demos(&demos).unwrap();
    assert_eq!((rep.episodes, rep.attempts), (2, 2));
    let store = EpisodeStore::open(&demos.out).unwrap();
    let meta = &store.metas()[0];
    assert_eq!(meta.expert, "pusht-m/ppo");
    assert_eq!(meta.seed, 5);
    assert_eq!(meta.expert_config["trained_steps"], 64);
    assert_eq!(meta.extra["keep_failures"], true);
    let e = store.episode(0).unwrap();
    assert_eq!(e.meta().success, meta.success);
    let a = e.f32("action").unwrap();
    assert_eq!([a[[0, 0]], a[[0, 1]]], [first[0] as f32, first[1] as f32]);
    // Made again with the same settings: reused; asked without failures: refused by name.
    let again = generate_demos(&DemosConfig {
        if_exists: olx::demos::IfExists::Reuse,
        ..demos.clone()
    })
    .unwrap();
    assert!(again.reused);
    let e = generate_demos(&DemosConfig {
        if_exists: olx::demos::IfExists::Reuse,
        keep_failures: false,
        ..demos.clone()
    })
    .unwrap_err();
    assert!(e.to_string().contains("keep_failures"), "{e}");

    // The ppo expert needs its agent, and the agent must be one.
    let e = generate_demos(&DemosConfig {
        ppo_agent: None,
        out: dir.path().join("none.zarr"),
        ..demos.clone()
    })
    .unwrap_err();
    assert!(e.to_string().contains("ppo_agent"), "{e}");
    let e = generate_demos(&DemosConfig {
        ppo_agent: Some(dir.path().join("nowhere")),
        out: dir.path().join("none.zarr"),
        ..demos.clone()
    })
    .unwrap_err();
    assert!(matches!(e, DemosError::Ppo(_)), "{e}");
    assert!(e.to_string().contains("agent.json"), "{e}");
    assert!(!dir.path().join("none.zarr").exists());
}

#[test]
fn olx_ppo_runs_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_olx"))
        .current_dir(dir.path())
        .args([
            "ppo",
            "--set",
            "minutes=0.02",
            "--set",
            "n_envs=2",
            "--set",
            "eval_episodes=1",
            "--set",
            "ppo.n_steps=8",
            "--set",
            "ppo.hidden=[8]",
            "--set",
            "out=p",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("PPO on pusht-m"), "{text}");
    assert!(dir.path().join("p/agent/agent.json").is_file());
    let e = std::process::Command::new(env!("CARGO_BIN_EXE_olx"))
        .args(["ppo", "--set", "task=kitchen"])
        .output()
        .unwrap();
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("pusht-m and pusht-d"));
}
