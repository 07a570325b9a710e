//! The job pipeline end to end at toy size: demos → store → training → sweep, through the same
//! functions the `olx` CLI and the quick start call.

use olx::catalog::{ExpertName, TaskName};
use olx::core::dataset::EpisodeStore;
use olx::core::env::Env;
use olx::demos::{generate_demos, DemosConfig, DemosError, IfExists};
use olx::eval::{PolicyEntry, SweepConfig};
use olx::evaluate::{
    expand_checkpoints, load_policy, record_policy_gifs, run_sweep, SweepJobConfig, SweepJobError,
    VideoSettings,
};
use olx::training::{train_policy, NetSettings, TrainJobConfig, TrainJobError};
use std::path::Path;

fn demos(out: &Path, episodes: usize, threads: usize) -> DemosConfig {
    DemosConfig {
        task: TaskName::PushTM,
        expert: ExpertName::Markovian,
        episodes,
        seed_base: 11,
        threads: Some(threads),
        out: out.to_path_buf(),
        ..DemosConfig::default()
    }
}

#[test]
fn demo_store_holds_what_the_policy_will_see_and_is_thread_count_independent() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.zarr");
    let b = dir.path().join("b.zarr");
    let ra = generate_demos(&demos(&a, 3, 1)).unwrap();
    generate_demos(&demos(&b, 3, 2)).unwrap();
    assert_eq!(ra.episodes, 3);
    let (sa, sb) = (
        EpisodeStore::open(&a).unwrap(),
        EpisodeStore::open(&b).unwrap(),
    );
    assert_eq!(sa.content_hash().unwrap(), sb.content_hash().unwrap());
    assert_eq!(sa.n_steps(), ra.steps);
    // Step 0 of the first episode is the reset observation of its seed, encoded as the
    // policy's inputs encode it.
    let ep = sa.episode(0).unwrap();
    assert_eq!(ep.meta().expert, "pusht-m/markovian");
    let seed = ep.meta().seed;
    let mut env = TaskName::PushTM.make_env().unwrap();
    let obs = env.reset(seed).unwrap();
    let want = TaskName::PushTM
        .policy_inputs()
        .env_obs(&obs)
        .low_dim
        .unwrap();
    let agent = ep.f32("agent_pos").unwrap();
    let tee = ep.f32("tee_pose").unwrap();
    let got: Vec<f32> = agent
        .index_axis(ndarray::Axis(0), 0)
        .iter()
        .chain(tee.index_axis(ndarray::Axis(0), 0).iter())
        .copied()
        .collect();
    assert_eq!(got, want);
}

#[test]
fn existing_stores_are_kept_reused_or_replaced_only_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.zarr");
    generate_demos(&demos(&out, 2, 2)).unwrap();
    let hash = EpisodeStore::open(&out).unwrap().content_hash().unwrap();
    // Default: refuse.
    let e = generate_demos(&demos(&out, 2, 2)).unwrap_err();
    assert!(matches!(e, DemosError::Exists { .. }), "{e}");
    // Reuse: fine with fewer episodes, refused with more.
    let reuse = DemosConfig {
        if_exists: IfExists::Reuse,
        ..demos(&out, 1, 2)
    };
    assert!(generate_demos(&reuse).unwrap().reused);
    let e = generate_demos(&DemosConfig {
        episodes: 5,
        ..reuse.clone()
    })
    .unwrap_err();
    assert!(e.to_string().contains("holds 2 episodes"), "{e}");
    // …and with another seed base, whose episodes would be other ones.
    let e = generate_demos(&DemosConfig {
        seed_base: 12,
        ..reuse.clone()
    })
    .unwrap_err();
    assert!(matches!(e, DemosError::Mismatch { .. }), "{e}");
    assert!(e.to_string().contains("seed_base"), "{e}");
    // Overwrite: a failing run leaves the old store intact…
    let failing = DemosConfig {
        if_exists: IfExists::Overwrite,
        max_attempts: Some(1),
        ..demos(&out, 3, 2)
    };
    let e = generate_demos(&failing).unwrap_err();
    assert!(matches!(e, DemosError::TooFewSuccesses { .. }), "{e}");
    assert_eq!(
        EpisodeStore::open(&out).unwrap().content_hash().unwrap(),
        hash
    );
    // …a complete one replaces it.
    let r = generate_demos(&DemosConfig {
        if_exists: IfExists::Overwrite,
        ..demos(&out, 3, 2)
    })
    .unwrap();
    assert_eq!(r.episodes, 3);
    assert_eq!(EpisodeStore::open(&out).unwrap().n_episodes(), 3);
    assert!(!dir.path().join("d.zarr.partial").exists());
}

#[test]
fn demos_train_sweep_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("demos.zarr");
    generate_demos(&demos(&store, 4, 2)).unwrap();

    let mut tc = TrainJobConfig {
        dataset: store.clone(),
        out: dir.path().join("run"),
        t_o: 2,
        t_p: 6,
        steps: Some(12),
        val_ratio: 0.25,
        net: NetSettings {
            down_dims: vec![16, 32],
            diffusion_step_embed_dim: 16,
            ..NetSettings::default()
        },
        ..TrainJobConfig::default()
    };
    tc.train.batch_size = 16;
    tc.train.val_batch_size = 8;
    tc.train.warmup_steps = 2;
    tc.train.val_every = 1;
    tc.train.checkpoint_every = 1;
    tc.train.top_k = 2;
    tc.train.progress = false;
    let r = train_policy(&tc).unwrap();
    assert!(r.steps >= 12, "{r:?}");
    assert!(r.final_loss.is_finite());
    assert!(r.checkpoints.len() >= 2, "{:?}", r.checkpoints);
    assert!(r
        .checkpoints
        .iter()
        .all(|c| c.join("config.json").is_file()));
    // The run directory expands to the ranked checkpoints, best first.
    let ranked = expand_checkpoints(&r.checkpoint_dir, 0).unwrap();
    assert_eq!(ranked, r.checkpoints[..r.checkpoints.len() - 1]);
    assert_eq!(expand_checkpoints(&r.checkpoint_dir, 1).unwrap().len(), 1);
    let e = expand_checkpoints(dir.path(), 1).unwrap_err();
    assert!(matches!(e, SweepJobError::NotACheckpoint { .. }), "{e}");

    let out = dir.path().join("sweep");
    let cfg = SweepJobConfig {
        task: TaskName::PushTM,
        out: out.clone(),
        max_checkpoints: 1,
        sweep: SweepConfig {
            t_exec: vec![2, 6],
            episodes: 2,
            n_envs: 2,
            max_steps: Some(12),
            print_table: false,
            policies: vec![PolicyEntry {
                name: "markovian".into(),
                checkpoints: vec![r.checkpoint_dir.to_string_lossy().into_owned()],
            }],
            ..SweepConfig::default()
        },
        slurm: Default::default(),
    };
    let s = run_sweep(&cfg).unwrap();
    assert_eq!(s.n_episodes, 4);
    let csv = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(
        csv.lines().nth(1).unwrap().starts_with("markovian,2,"),
        "{csv}"
    );
    let table = std::fs::read_to_string(out.join("success_horizon.csv")).unwrap();
    assert_eq!(table.lines().count(), 3, "{table}");
    assert!(out.join("success_horizon.png").is_file());
    // A T_exec beyond the predicted chunk is an error naming it, not a silent clip.
    let too_long = SweepJobConfig {
        sweep: SweepConfig {
            t_exec: vec![7],
            ..cfg.sweep.clone()
        },
        out: dir.path().join("bad"),
        ..cfg.clone()
    };
    let e = run_sweep(&too_long).unwrap_err();
    assert!(e.to_string().contains('7'), "{e}");
    // A time limit longer than the task's (Push-T (M): 200 steps) holds: the env is made with
    // it, so a failing episode runs to it rather than to the task's.
    let longer = SweepJobConfig {
        sweep: SweepConfig {
            t_exec: vec![6],
            episodes: 1,
            n_envs: 1,
            max_steps: Some(230),
            ..cfg.sweep.clone()
        },
        out: dir.path().join("longer"),
        ..cfg
    };
    let s = run_sweep(&longer).unwrap();
    let ep = &s.records[0];
    assert_eq!((ep.success, ep.steps), (false, 230), "{ep:?}");

    // Rollout videos of the best checkpoint: one GIF per seed and T_exec, a frame per step.
    let video = VideoSettings {
        seeds: vec![5, 6],
        t_exec: vec![3],
        size: 32,
        max_steps: Some(7),
        ..VideoSettings::default()
    };
    let gifs = record_policy_gifs(
        TaskName::PushTM,
        &r.checkpoints[0],
        "markovian",
        &video,
        &dir.path().join("videos"),
    )
    .unwrap();
    assert_eq!(gifs.len(), 2);
    for g in &gifs {
        let bytes = std::fs::read(&g.path).unwrap();
        let mut dec = gif::DecodeOptions::new().read_info(&bytes[..]).unwrap();
        assert_eq!((dec.width(), dec.height()), (32, 32));
        let mut frames = 0;
        while dec.read_next_frame().unwrap().is_some() {
            frames += 1;
        }
        // The reset frame, then one per step.
        assert_eq!(frames, g.outcome.steps + 1, "{:?}", g.outcome);
    }
    assert!(gifs[1].path.ends_with("markovian_texec3_seed6.gif"));
    let bad = VideoSettings {
        camera: Some("ceiling".into()),
        ..video
    };
    let e =
        record_policy_gifs(TaskName::PushTM, &r.checkpoints[0], "m", &bad, dir.path()).unwrap_err();
    assert!(e.to_string().contains("ceiling"), "{e}");
}

#[test]
fn a_policy_reads_the_keys_it_was_trained_on() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("demos.zarr");
    generate_demos(&demos(&store, 3, 1)).unwrap();
    let mut tc = TrainJobConfig {
        dataset: store,
        out: dir.path().join("run"),
        t_p: 4,
        steps: Some(2),
        val_ratio: 0.0,
        obs_keys: Some(vec!["tee_pose".into()]),
        net: NetSettings {
            down_dims: vec![8, 16],
            diffusion_step_embed_dim: 8,
            ..NetSettings::default()
        },
        ..TrainJobConfig::default()
    };
    tc.train.batch_size = 8;
    tc.train.warmup_steps = 1;
    tc.train.progress = false;
    let r = train_policy(&tc).unwrap();
    let meta = olx::policy::checkpoint::read_meta::<olx::policy::net::NetConfig>(
        r.checkpoints.last().unwrap(),
    )
    .unwrap();
    assert_eq!(meta.model.low_dim, 4, "tee_pose alone");
    assert_eq!(meta.inputs.unwrap().low_dim, ["tee_pose"]);
    // The sweep feeds it the T pose only (all of Push-T's keys would be 7 values wide).
    let cfg = SweepJobConfig {
        task: TaskName::PushTM,
        out: dir.path().join("sweep"),
        max_checkpoints: 1,
        sweep: SweepConfig {
            t_exec: vec![2],
            episodes: 1,
            n_envs: 1,
            max_steps: Some(3),
            print_table: false,
            policies: vec![PolicyEntry {
                name: "tee".into(),
                checkpoints: vec![r.checkpoint_dir.to_string_lossy().into_owned()],
            }],
            ..SweepConfig::default()
        },
        slurm: Default::default(),
    };
    assert_eq!(run_sweep(&cfg).unwrap().n_episodes, 1);
    // A checkpoint naming a key the task lacks is refused by name.
    let e = load_policy(TaskName::GearInsertion, r.checkpoints.last().unwrap())
        .err()
        .unwrap();
    assert!(e.to_string().contains("tee_pose"), "{e}");
    // So is a config naming one.
    tc.obs_keys = Some(vec!["agent_pos".into(), "gear_state".into()]);
    let e = train_policy(&tc).unwrap_err();
    assert!(matches!(e, TrainJobError::UnknownKey(_)), "{e}");
    assert!(e.to_string().contains("gear_state"), "{e}");
}

#[test]
fn non_markovian_demos_record_their_injections_and_reuse_checks_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nm.zarr");
    let cfg = DemosConfig {
        expert: ExpertName::NonMarkovian,
        ..demos(&out, 2, 2)
    };
    generate_demos(&cfg).unwrap();
    let store = EpisodeStore::open(&out).unwrap();
    let meta = &store.metas()[0];
    assert_eq!(meta.expert, "pusht-m/non_markovian");
    assert_eq!(
        meta.expert_config,
        serde_json::to_value(olx::experts::pusht::NonMarkovianConfig::default()).unwrap()
    );
    // Same settings: reused. Other injections: refused, the store untouched.
    let reuse = DemosConfig {
        if_exists: IfExists::Reuse,
        ..cfg.clone()
    };
    assert!(generate_demos(&reuse).unwrap().reused);
    let mut other = reuse.clone();
    other.non_markovian = toml::from_str("sticky = { enabled = false }").unwrap();
    let e = generate_demos(&other).unwrap_err();
    assert!(matches!(e, DemosError::Mismatch { .. }), "{e}");
    // A Markovian config does not reuse non-Markovian demos.
    let e = generate_demos(&DemosConfig {
        expert: ExpertName::Markovian,
        ..reuse
    })
    .unwrap_err();
    assert!(e.to_string().contains("non_markovian"), "{e}");
}

#[test]
fn noisy_demos_record_the_clean_expert_actions_and_reuse_checks_the_noise() {
    use olx_experts::noise::ExecutionNoise;
    use olx_experts::Expert;

    let dir = tempfile::tempdir().unwrap();
    let (clean_path, noisy_path) = (dir.path().join("clean.zarr"), dir.path().join("noisy.zarr"));
    let noise = ExecutionNoise {
        std: vec![0.01],
        clean_fraction: 0.0,
    };
    generate_demos(&demos(&clean_path, 2, 2)).unwrap();
    let noisy = DemosConfig {
        noise: Some(noise.clone()),
        ..demos(&noisy_path, 2, 2)
    };
    generate_demos(&noisy).unwrap();
    let (clean, store) = (
        EpisodeStore::open(&clean_path).unwrap(),
        EpisodeStore::open(&noisy_path).unwrap(),
    );
    assert_eq!(
        store.metas()[0].extra["execution_noise"],
        serde_json::to_value(&noise).unwrap()
    );
    // The noise changed what was executed: the same seed visits other states.
    let first = |s: &EpisodeStore| s.episode(0).unwrap().f32("agent_pos").unwrap().to_owned();
    assert_eq!(clean.metas()[0].seed, store.metas()[0].seed);
    assert_ne!(first(&clean), first(&store));

    // Replaying the noisy episode's executed actions is not possible from the store, but the
    // recorded labels can be checked: the Markovian expert acts on the last two frames only,
    // so a fresh expert given frames t−1 and t of a real noisy rollout must reproduce label t.
    let task = TaskName::PushTM;
    let mut env = task.make_env().unwrap();
    let mut expert = ExpertName::Markovian.make(task);
    let seed = store.metas()[0].seed;
    let ep =
        olx_experts::rollout::run_episode_with(&mut env, &mut expert, seed, Some(&noise)).unwrap();
    let mut labelled = 0;
    for t in 1..ep.actions.len() {
        let mut fresh = ExpertName::Markovian.make(task);
        fresh.reset(seed);
        let again = fresh.act(&ep.observations[t - 1..=t]);
        assert_eq!(
            again, ep.actions[t],
            "step {t}: the record is not the clean label"
        );
        labelled += 1;
    }
    assert!(labelled > 5);
    // The store holds exactly that episode's labels.
    let actions = store
        .episode(0)
        .unwrap()
        .f32(task.action_key())
        .unwrap()
        .to_owned()
        .into_dimensionality::<ndarray::Ix2>()
        .unwrap();
    assert_eq!(actions.nrows(), ep.actions.len());
    for (row, a) in actions.rows().into_iter().zip(&ep.actions) {
        let want: Vec<f32> = a.iter().map(|&v| v as f32).collect();
        assert_eq!(row.to_vec(), want);
    }

    // Reuse checks the noise: other settings are refused, the same ones reused.
    let reuse = DemosConfig {
        if_exists: IfExists::Reuse,
        ..noisy.clone()
    };
    assert!(generate_demos(&reuse).unwrap().reused);
    let e = generate_demos(&DemosConfig {
        noise: None,
        ..reuse.clone()
    })
    .unwrap_err();
    assert!(e.to_string().contains("noise"), "{e}");
    // A noise that does not fit the action is named.
    let e = generate_demos(&DemosConfig {
        noise: Some(ExecutionNoise {
            std: vec![0.01; 3],
            clean_fraction: 0.0,
        }),
        out: dir.path().join("bad.zarr"),
        ..noisy
    })
    .unwrap_err();
    assert!(
        matches!(e, DemosError::Noise(_)) && e.to_string().contains("3 values"),
        "{e}"
    );
    assert!(!dir.path().join("bad.zarr").exists());
}

#[test]
fn policies_trained_side_by_side_equal_those_trained_one_by_one() {
    use olx::training::train_policies;
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("demos.zarr");
    generate_demos(&demos(&store, 3, 2)).unwrap();
    let job = |name: &str, seed: u64, tag: &str| {
        let mut tc = TrainJobConfig {
            dataset: store.clone(),
            out: dir.path().join(tag).join(name),
            t_p: 6,
            steps: Some(8),
            val_ratio: 0.0,
            net: NetSettings {
                down_dims: vec![16, 32],
                diffusion_step_embed_dim: 16,
                ..NetSettings::default()
            },
            ..TrainJobConfig::default()
        };
        tc.train.seed = seed;
        tc.train.batch_size = 16;
        tc.train.val_batch_size = 8;
        tc.train.warmup_steps = 2;
        tc.train.progress = false;
        (name.to_string(), tc)
    };
    let jobs = |tag: &str| vec![job("a", 1, tag), job("b", 2, tag), job("c", 3, tag)];
    let one = train_policies(&jobs("one"), Some(1));
    let two = train_policies(&jobs("two"), Some(2));
    assert_eq!(one.len(), 3);
    for (p, q) in one.iter().zip(&two) {
        let (p, q) = (p.as_ref().unwrap(), q.as_ref().unwrap());
        assert_eq!(p.steps, q.steps);
        assert_eq!(
            p.final_loss.to_bits(),
            q.final_loss.to_bits(),
            "{p:?} vs {q:?}"
        );
        let weights = |r: &olx::training::TrainJobReport| {
            std::fs::read(r.checkpoint_dir.join("latest").join("model.safetensors")).unwrap()
        };
        assert_eq!(weights(p), weights(q));
    }
    // Different seeds train different policies, and each result is in its job's place.
    let a = one[0].as_ref().unwrap();
    let b = one[1].as_ref().unwrap();
    assert_ne!(a.final_loss, b.final_loss);
    assert!(a
        .checkpoint_dir
        .starts_with(dir.path().join("one").join("a")));
    // A failing job reports its own error; the others still train.
    let mut bad = jobs("bad");
    bad[1].1.dataset = dir.path().join("missing.zarr");
    let r = train_policies(&bad, Some(2));
    assert!(r[0].is_ok() && r[2].is_ok());
    let e = r[1].as_ref().unwrap_err().to_string();
    assert!(e.contains("missing.zarr"), "{e}");
}

#[test]
fn an_interrupted_training_run_resumes_and_ends_as_the_uninterrupted_one() {
    use olx::training::resumable_run;
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("demos.zarr");
    generate_demos(&demos(&store, 3, 2)).unwrap();
    let job = |name: &str| {
        let mut tc = TrainJobConfig {
            dataset: store.clone(),
            out: dir.path().join(name),
            t_p: 6,
            val_ratio: 0.3,
            resume: true,
            net: NetSettings {
                down_dims: vec![16, 32],
                diffusion_step_embed_dim: 16,
                ..NetSettings::default()
            },
            ..TrainJobConfig::default()
        };
        tc.train.num_epochs = 4;
        tc.train.batch_size = 32;
        tc.train.val_batch_size = 8;
        tc.train.warmup_steps = 2;
        tc.train.val_every = 1;
        tc.train.checkpoint_every = 1;
        tc.train.top_k = 10;
        tc.train.progress = false;
        tc
    };
    let (whole, cut) = (job("whole"), job("cut"));
    assert_eq!(
        resumable_run(&whole).unwrap(),
        None,
        "nothing to resume yet"
    );
    let full = train_policy(&whole).unwrap();
    train_policy(&cut).unwrap();

    // Interrupt `cut` after its second epoch: `latest` is that epoch's checkpoint and the
    // later checkpoints were never written.
    let root = cut.out.join("checkpoints");
    let epoch_dir = |e: usize| {
        std::fs::read_dir(&root)
            .unwrap()
            .map(|d| d.unwrap().path())
            .find(|p| {
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                name.starts_with(&format!("epoch={e:04}-"))
            })
            .unwrap_or_else(|| panic!("no checkpoint of epoch {e} in {}", root.display()))
    };
    let second = epoch_dir(1);
    let latest = root.join("latest");
    std::fs::remove_dir_all(&latest).unwrap();
    std::fs::create_dir(&latest).unwrap();
    for f in std::fs::read_dir(&second).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, latest.join(f.file_name().unwrap())).unwrap();
    }
    for e in 2..4 {
        std::fs::remove_dir_all(epoch_dir(e)).unwrap();
    }
    assert_eq!(resumable_run(&cut).unwrap(), Some(latest.clone()));

    // Other settings do not continue it: a fresh run would.
    let mut other = cut.clone();
    other.train.seed += 1;
    assert_eq!(resumable_run(&other).unwrap(), None);
    other.train.seed -= 1;
    other.t_o = 3;
    assert_eq!(resumable_run(&other).unwrap(), None);

    // The resumed run ends bit-exactly where the uninterrupted one did.
    let resumed = train_policy(&cut).unwrap();
    assert_eq!(resumed.steps, full.steps);
    assert_eq!(resumed.epochs, 4);
    assert_eq!(resumed.final_loss.to_bits(), full.final_loss.to_bits());
    assert_eq!(resumed.best_val_mse, full.best_val_mse);
    let bytes = |run: &Path, file: &str| {
        std::fs::read(run.join("checkpoints").join("latest").join(file)).unwrap()
    };
    for file in ["model.safetensors", "optimizer.safetensors"] {
        assert!(
            bytes(&whole.out, file) == bytes(&cut.out, file),
            "{file} differs after resuming"
        );
    }
    // A finished run is not redone (its `latest` is not rewritten); without `resume` it is.
    let written = || {
        std::fs::metadata(latest.join("model.safetensors"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = written();
    let again = train_policy(&cut).unwrap();
    assert_eq!(again.steps, full.steps);
    assert_eq!(again.final_loss.to_bits(), full.final_loss.to_bits());
    assert_eq!(written(), before, "a finished run was trained again");
    train_policy(&TrainJobConfig {
        resume: false,
        ..cut.clone()
    })
    .unwrap();
    assert_ne!(written(), before, "`resume = false` reused the old run");
}

#[test]
fn kitchen_demos_carry_the_plan_and_keep_only_non_oscillating_chains() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("kitchen.zarr");
    let cfg = DemosConfig {
        task: TaskName::Kitchen,
        out: out.clone(),
        ..demos(&out, 2, 2)
    };
    let report = generate_demos(&cfg).unwrap();
    let store = EpisodeStore::open(&out).unwrap();
    assert_eq!(store.n_episodes(), 2);
    // More than 280 steps (the evaluation limit) are allowed for demos: 800.
    assert!(report.steps <= 2 * 800, "{}", report.steps);
    for i in 0..2 {
        let ep = store.episode(i).unwrap();
        let plan = ep.f32("subtask_sequence").unwrap();
        assert_eq!(plan.shape()[1], 28);
        // The plan is the same one-hot of 4 distinct subtasks at every step.
        let first = plan.index_axis(ndarray::Axis(0), 0).to_owned();
        assert_eq!(first.iter().sum::<f32>(), 4.0);
        assert!(plan.outer_iter().all(|row| row == first));
        assert_eq!(ep.f32("object_state").unwrap().shape()[1], 21);
        assert_eq!(ep.f32("agent_pos").unwrap().shape()[1], 9);
        // Replaying the kept seed, the expert never re-entered a phase it had left.
        let seed = ep.meta().seed;
        let mut env = TaskName::Kitchen.make_env_with(None, Some(800)).unwrap();
        let mut expert = ExpertName::Markovian.make(TaskName::Kitchen);
        let run = olx::experts::rollout::run_episode(&mut env, &mut expert, seed).unwrap();
        assert!(run.outcome.success);
        assert!(olx::experts::Expert::keep_episode(&expert), "seed {seed}");
    }
}
