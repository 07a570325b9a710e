//! `olx sweep --slurm` on a real SLURM: a private one-node cluster (munged, slurmctld, slurmd
//! from Debian's packages, started by `scripts/slurm_local.sh` in a temporary folder and
//! stopped at the end) runs a tiny sweep as a job array and a merge job, and the merged files
//! equal those of the same sweep run locally.

use olx::catalog::{ExpertName, TaskName};
use olx::demos::{generate_demos, DemosConfig};
use olx::training::{train_policy, NetSettings, TrainJobConfig};
use std::io::Read;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/slurm_local.sh");

/// The private cluster; stopped when dropped, also when the test fails.
struct Cluster {
    dir: tempfile::TempDir,
}

impl Cluster {
    fn start() -> Self {
        let dir = tempfile::tempdir().unwrap();
        // Two free ports: bound by the OS, then let go for the daemons.
        let ports: Vec<String> = (0..2)
            .map(|_| TcpListener::bind("127.0.0.1:0").unwrap())
            .collect::<Vec<_>>()
            .iter()
            .map(|l| l.local_addr().unwrap().port().to_string())
            .collect();
        let out = Command::new("bash")
            .arg(SCRIPT)
            .arg("start")
            .arg(dir.path())
            .args(&ports)
            .output()
            .expect("run bash");
        assert!(
            out.status.success(),
            "the local SLURM cluster did not start (install its packages with scripts/setup.sh):\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        Self { dir }
    }

    fn conf(&self) -> PathBuf {
        self.dir.path().join("slurm.conf")
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(SCRIPT)
            .arg("stop")
            .arg(self.dir.path())
            .status();
    }
}

/// Runs `olx` in `cwd` against the cluster at `conf`: (success, stdout, stderr). A run past
/// 5 minutes (a job left pending by a node that went down, say) is killed and fails the test
/// rather than hang the suite.
fn olx(cwd: &Path, conf: Option<&Path>, args: &[&str]) -> (bool, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_olx"));
    cmd.current_dir(cwd)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(c) = conf {
        cmd.env("SLURM_CONF", c);
    }
    let mut child = cmd.spawn().expect("run olx");
    let read = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_string(&mut s);
            }
            s
        })
    };
    let out = read(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = read(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait for olx") {
            break s;
        }
        if started.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "olx {args:?} ran past 5 minutes and was killed:\n{}{}",
                out.join().unwrap_or_default(),
                err.join().unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    (
        status.success(),
        out.join().unwrap_or_default(),
        err.join().unwrap_or_default(),
    )
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_sweep_runs_as_a_slurm_job_array_resumes_and_merges_into_the_local_sweeps_files() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    generate_demos(&DemosConfig {
        task: TaskName::PushTM,
        expert: ExpertName::Markovian,
        episodes: 4,
        seed_base: 11,
        threads: Some(2),
        out: root.join("demos.zarr"),
        ..DemosConfig::default()
    })
    .unwrap();
    let mut tc = TrainJobConfig {
        dataset: root.join("demos.zarr"),
        out: root.join("run"),
        t_o: 2,
        t_p: 6,
        steps: Some(8),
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
    train_policy(&tc).unwrap();

    // Relative paths, as a user writes them: the jobs run in the folder submitted from.
    let config = |out: &str| {
        format!(
            "task = \"pusht-m\"\nout = \"{out}\"\nmax_checkpoints = 2\n\
             [sweep]\nt_exec = [2, 6]\nepisodes = 2\nn_envs = 2\nmax_steps = 12\nprint_table = false\n\
             [[sweep.policies]]\nname = \"markovian\"\ncheckpoints = [\"run/checkpoints\"]\n\
             [slurm]\njob_name = \"olx-test\"\ncpus_per_task = 1\n"
        )
    };
    std::fs::write(root.join("local.toml"), config("local")).unwrap();
    std::fs::write(root.join("cluster.toml"), config("cluster")).unwrap();
    let (ok, _, err) = olx(root, None, &["sweep", "--config", "local.toml"]);
    assert!(ok, "{err}");

    // A dry run prints the scripts and writes nothing.
    let (ok, out, err) = olx(
        root,
        None,
        &["sweep", "--config", "cluster.toml", "--slurm", "--dry-run"],
    );
    assert!(ok, "{err}");
    assert!(out.contains("# 4 of 4 points to run"), "{out}");
    assert!(out.contains("#SBATCH --array=0-3\n"), "{out}");
    assert!(out.contains("#SBATCH --job-name=olx-test\n"), "{out}");
    assert!(out.contains("sweep-point --plan"), "{out}");
    assert!(out.contains("sweep-merge --plan"), "{out}");
    assert!(!root.join("cluster").exists());

    let cluster = Cluster::start();
    let conf = cluster.conf();
    let submit = || {
        let (ok, out, err) = olx(
            root,
            Some(&conf),
            &["sweep", "--config", "cluster.toml", "--slurm", "--wait"],
        );
        let logs = std::fs::read_dir(root.join("cluster/slurm/logs"))
            .map(|d| {
                d.flatten()
                    .map(|e| format!("{}:\n{}", e.path().display(), read(&e.path())))
                    .collect::<Vec<_>>()
                    .join("\n")
            })
            .unwrap_or_default();
        assert!(ok, "{out}{err}\njob logs:\n{logs}");
        out
    };
    let out = submit();
    assert!(
        out.contains("submitted 4 of 4 points as job array"),
        "{out}"
    );
    let same = |file: &str| {
        assert_eq!(
            read(&root.join("cluster").join(file)),
            read(&root.join("local").join(file)),
            "{file}"
        );
    };
    same("episodes.csv");
    same("success_horizon.csv");
    assert!(root.join("cluster/success_horizon.png").is_file());
    assert_eq!(
        read(&root.join("local/episodes.csv")).lines().count(),
        1 + 8
    );

    // A lost point is run again, alone; the others keep their records.
    let kept = std::fs::metadata(root.join("cluster/slurm/points/0/episodes.csv"))
        .unwrap()
        .modified()
        .unwrap();
    std::fs::remove_file(root.join("cluster/slurm/points/2/summary.json")).unwrap();
    std::fs::remove_file(root.join("cluster/episodes.csv")).unwrap();
    let out = submit();
    assert!(out.contains("submitted 1 of 4 points"), "{out}");
    let script = read(&root.join("cluster/slurm/points.sbatch"));
    assert!(script.contains("#SBATCH --array=2\n"), "{script}");
    same("episodes.csv");
    let again = std::fs::metadata(root.join("cluster/slurm/points/0/episodes.csv"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(kept, again);

    // Nothing left to run: the merge runs here.
    let out = submit();
    assert!(out.contains("all 4 points have their records"), "{out}");
    same("episodes.csv");

    // A merge with a point missing names it and writes nothing.
    std::fs::remove_file(root.join("cluster/slurm/points/1/episodes.csv")).unwrap();
    std::fs::remove_file(root.join("cluster/episodes.csv")).unwrap();
    let plan = root.join("cluster/slurm/plan.json");
    let (ok, _, err) = olx(
        root,
        None,
        &["sweep-merge", "--plan", plan.to_str().unwrap()],
    );
    assert!(!ok);
    assert!(
        err.contains("1 of 4 points have no records yet: [1]"),
        "{err}"
    );
    assert!(!root.join("cluster/episodes.csv").exists());
    // A point outside the plan is named.
    let (ok, _, err) = olx(
        root,
        None,
        &[
            "sweep-point",
            "--plan",
            plan.to_str().unwrap(),
            "--index",
            "9",
        ],
    );
    assert!(!ok);
    assert!(
        err.contains("task index 9 is outside the plan's 4 points"),
        "{err}"
    );
    drop(cluster);
}
