//! The `olx` binary: help, resolved configs, and errors that name the bad input.

use std::path::Path;
use std::process::Command;

fn olx(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_olx"))
        .args(args)
        .output()
        .expect("run olx");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn help_lists_every_command_and_their_keys() {
    let (ok, out, _) = olx(&["--help"]);
    assert!(ok);
    for cmd in [
        "demos",
        "train",
        "sweep",
        "eval",
        "plot",
        "quickstart",
        "experiment",
        "sweep-point",
        "sweep-merge",
        "export-lerobot",
        "import-lerobot",
    ] {
        assert!(out.contains(cmd), "{cmd} missing from\n{out}");
    }
    let (ok, out, _) = olx(&["sweep", "--help"]);
    assert!(ok);
    assert!(
        out.contains("--slurm") && out.contains("--dry-run"),
        "{out}"
    );
    let (ok, out, _) = olx(&["train", "--help"]);
    assert!(ok);
    assert!(
        out.contains("--print-config") && out.contains("t_o"),
        "{out}"
    );
}

#[test]
fn print_config_shows_defaults_with_overrides_applied() {
    let (ok, out, err) = olx(&[
        "quickstart",
        "--print-config",
        "--set",
        "demos=7",
        "--set",
        "sweep.t_exec=[1,4]",
    ]);
    assert!(ok, "{err}");
    let cfg: toml::Table = toml::from_str(&out).unwrap();
    assert_eq!(cfg["demos"].as_integer(), Some(7));
    assert_eq!(cfg["sweep"]["t_exec"].as_array().unwrap().len(), 2);
    assert_eq!(cfg["experts"].as_array().unwrap().len(), 2);
    // The printed config is a valid config file.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("q.toml");
    std::fs::write(&file, &out).unwrap();
    let (ok, again, err) = olx(&[
        "quickstart",
        "--print-config",
        "--config",
        file.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert_eq!(again, out);
}

#[test]
fn bad_input_fails_with_a_message_naming_it() {
    let (ok, _, err) = olx(&["demos", "--set", "expert=greedy", "--print-config"]);
    assert!(!ok);
    assert!(err.contains("greedy"), "{err}");
    let (ok, _, err) = olx(&["train", "--set", "dataset=/nonexistent/demos.zarr"]);
    assert!(!ok);
    assert!(err.contains("/nonexistent/demos.zarr"), "{err}");
    let (ok, _, err) = olx(&["plot", "/nonexistent/sweep"]);
    assert!(!ok);
    assert!(err.contains("/nonexistent/sweep"), "{err}");
}

#[test]
fn plot_prints_the_subtasks_of_a_task_made_of_them() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("episodes.csv"),
        "policy,t_o,t_exec,checkpoint,seed,success,steps,failure,subtasks_done\n\
         k,2,1,c,0,false,450,timeout,1\n\
         k,2,1,c,1,true,300,,4\n",
    )
    .unwrap();
    let (ok, out, err) = olx(&["plot", dir.path().to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("subtasks done"), "{out}");
    assert!(out.contains("k (2), 1, c: 2.50; 2 1 1 1 of 2"), "{out}");
}

#[test]
fn experiment_size_counts_a_paper_preset_without_running_it() {
    let preset =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/experiments/context_length/paper.toml");
    let out = tempfile::tempdir().unwrap();
    let (ok, text, err) = olx(&[
        "experiment",
        "--config",
        preset.to_str().unwrap(),
        "--set",
        &format!("out=\"{}\"", out.path().join("paper").display()),
        "--size",
    ]);
    assert!(ok, "{err}");
    // 2 demo sizes x 6 context lengths, 200 000 steps each; 5 checkpoints x 10 T_exec x 500.
    assert!(text.contains("12 arms"), "{text}");
    assert!(
        text.contains("= 2 400 000 steps (0 arms finished)"),
        "{text}"
    );
    assert!(
        text.contains("= 300 000 episodes (0 points finished)"),
        "{text}"
    );
    assert!(
        !out.path().join("paper").exists(),
        "--size wrote {}",
        out.path().display()
    );
}

#[test]
fn shipped_presets_are_valid_configs() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let (ok, out, err) = olx(&[
                "quickstart",
                "--print-config",
                "--config",
                path.to_str().unwrap(),
            ]);
            assert!(ok, "{}: {err}", path.display());
            let cfg: toml::Table = toml::from_str(&out).unwrap();
            assert!(cfg["task"].is_str(), "{}", path.display());
            seen += 1;
        }
    }
    assert!(seen > 0, "no presets in {}", dir.display());
    // The experiment presets, one folder per experiment.
    let mut experiments = 0;
    for entry in std::fs::read_dir(dir.join("experiments")).unwrap() {
        let folder = entry.unwrap().path();
        // HG-DAgger presets are `olx dagger` configs on top of an experiment config.
        let dagger = folder.ends_with("hg_dagger");
        for file in std::fs::read_dir(&folder).unwrap() {
            let path = file.unwrap().path();
            let command = if dagger { "dagger" } else { "experiment" };
            let (ok, out, err) = olx(&[
                command,
                "--print-config",
                "--config",
                path.to_str().unwrap(),
            ]);
            assert!(ok, "{}: {err}", path.display());
            let cfg: toml::Table = toml::from_str(&out).unwrap();
            if dagger {
                let base = cfg["base"].as_str().unwrap();
                assert!(
                    Path::new(env!("CARGO_MANIFEST_DIR")).join(base).is_file(),
                    "{}: base {base}",
                    path.display()
                );
            } else {
                assert!(cfg["grid"]["tasks"].is_array(), "{}", path.display());
                let cfg: olx::experiment::ExperimentConfig = toml::from_str(&out).unwrap();
                if let Err(e) = cfg.validate() {
                    panic!("{}: {e}", path.display());
                }
            }
            experiments += 1;
        }
    }
    assert!(experiments >= 5, "{experiments} experiment presets");
    // Stand-alone sweeps, e.g. re-checks of a finished experiment's checkpoints.
    for entry in std::fs::read_dir(dir.join("sweeps")).unwrap() {
        let path = entry.unwrap().path();
        let (ok, out, err) = olx(&[
            "sweep",
            "--print-config",
            "--config",
            path.to_str().unwrap(),
        ]);
        assert!(ok, "{}: {err}", path.display());
        let cfg: toml::Table = toml::from_str(&out).unwrap();
        let policies = cfg["sweep"]["policies"].as_array().unwrap();
        assert!(!policies.is_empty(), "{}: no policies", path.display());
    }
}

#[test]
fn an_unknown_injection_key_is_named_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never.zarr");
    let (ok, _, err) = olx(&[
        "demos",
        "--set",
        "task=gear-insertion",
        "--set",
        "expert=non_markovian",
        "--set",
        "non_markovian.stiky.enabled=false",
        "--set",
        format!("out={}", out.display()).as_str(),
    ]);
    assert!(!ok);
    assert!(err.contains("stiky"), "{err}");
    assert!(!out.exists());
}
