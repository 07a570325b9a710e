//! `olx teleop` under a virtual X server: Xvfb (started by the test on a free display) shows
//! the window, xdotool presses the keys a person would, and the episodes land in a demo
//! store with the scripted demos' schema and metadata.

use olx::catalog::TaskName;
use olx::core::dataset::EpisodeStore;
use olx::demos::demo_schema;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A virtual X server, killed when dropped.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Self {
        // A display number no other server holds. `-noreset`: by default the server resets
        // when its last client leaves, and a client connecting then fails.
        let n = (90..400)
            .find(|n| {
                !Path::new(&format!("/tmp/.X{n}-lock")).exists()
                    && !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
            })
            .expect("a free X display number");
        let display = format!(":{n}");
        let child = Command::new("Xvfb")
            .args([
                &display,
                "-screen",
                "0",
                "640x480x24",
                "-nolisten",
                "tcp",
                "-noreset",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start Xvfb (install it with scripts/setup.sh)");
        let socket = format!("/tmp/.X11-unix/X{n}");
        let t = Instant::now();
        while !Path::new(&socket).exists() {
            assert!(t.elapsed() < Duration::from_secs(20), "Xvfb did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        Self { child, display }
    }

    fn xdotool(&self, args: &[&str]) -> String {
        let out = Command::new("xdotool")
            .args(args)
            .env("DISPLAY", &self.display)
            .output()
            .expect("run xdotool (install it with scripts/setup.sh)");
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    /// Waits for the teleop window of `child` and gives it the keyboard; returns its id.
    fn focus_window(&self, child: &mut Child) -> String {
        let t = Instant::now();
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                let mut err = String::new();
                if let Some(mut e) = child.stderr.take() {
                    let _ = std::io::Read::read_to_string(&mut e, &mut err);
                }
                panic!("olx teleop ended ({status}) before its window showed: {err}");
            }
            let id = self.xdotool(&["search", "--name", "olx teleop"]);
            if let Some(id) = id.lines().next().filter(|l| !l.is_empty()) {
                self.xdotool(&["windowfocus", "--sync", id]);
                return id.to_string();
            }
            assert!(t.elapsed() < Duration::from_secs(60), "no teleop window");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn hold(&self, key: &str, for_s: f64) {
        self.xdotool(&["keydown", key]);
        std::thread::sleep(Duration::from_secs_f64(for_s));
        self.xdotool(&["keyup", key]);
    }

    fn teleop(&self, args: &[String]) -> Child {
        Command::new(env!("CARGO_BIN_EXE_olx"))
            .arg("teleop")
            .args(args)
            .env("DISPLAY", &self.display)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run olx")
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn finish(child: Child) -> String {
    let out = child.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    text
}

#[test]
fn keys_drive_the_pusher_and_the_episodes_become_demos() {
    let x = Xvfb::start();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("human.zarr");
    let set = |kv: &str| ["--set".to_string(), kv.to_string()];
    let args: Vec<String> = [
        set("episodes=1"),
        set("max_steps=30"),
        set("keep_failures=true"),
        set(&format!("out={}", out.display())),
    ]
    .concat();
    let mut child = x.teleop(&args);
    x.focus_window(&mut child);
    // Up in the window is world +x: the pusher's delta action is (+speed · 5 cm, 0).
    x.hold("Up", 1.0);
    let text = finish(child);
    assert!(text.contains("played 1 episodes: kept 1"), "{text}");

    let store = EpisodeStore::open(&out).unwrap();
    assert_eq!(store.schema(), &demo_schema(TaskName::PushTM).unwrap());
    let e = store.episode(0).unwrap();
    assert_eq!(e.len(), 30);
    assert_eq!(e.meta().expert, "pusht-m/human");
    assert_eq!(e.meta().seed, 0);
    assert!(!e.meta().success);
    let a = e.f32("action").unwrap();
    let pushed: Vec<usize> = (0..e.len()).filter(|&t| a[[t, 0]] > 0.0).collect();
    // About 10 of the 30 steps at 10 Hz, while the key was held; none sideways or back.
    assert!((5..=20).contains(&pushed.len()), "{pushed:?}");
    assert!((0..e.len()).all(|t| a[[t, 1]] == 0.0 && a[[t, 0]] >= 0.0));
    assert!(pushed.iter().all(|&t| (a[[t, 0]] - 0.02).abs() < 1e-6));
    // The pusher moved along +x by about that much.
    let pos = e.f32("agent_pos").unwrap();
    assert!(pos[[29, 0]] - pos[[0, 0]] > 0.05, "{pos:?}");

    // A second session appends; Escape ends it at once, keeping what was saved.
    let args: Vec<String> = [set("episodes=5"), set(&format!("out={}", out.display()))].concat();
    let mut child = x.teleop(&args);
    x.focus_window(&mut child);
    x.hold("Escape", 0.5);
    let text = finish(child);
    assert!(text.contains("played 0 episodes"), "{text}");
    assert_eq!(EpisodeStore::open(&out).unwrap().n_episodes(), 1);

    // The mouse: holding the button at the top of the view drags the pusher up (world +x).
    let mouse = dir.path().join("mouse.zarr");
    let args: Vec<String> = [
        set("episodes=1"),
        set("max_steps=20"),
        set("keep_failures=true"),
        set("input=mouse"),
        set(&format!("out={}", mouse.display())),
    ]
    .concat();
    let mut child = x.teleop(&args);
    let id = x.focus_window(&mut child);
    x.xdotool(&["mousemove", "--window", &id, "192", "2"]);
    x.xdotool(&["mousedown", "1"]);
    std::thread::sleep(Duration::from_secs_f64(1.0));
    x.xdotool(&["mouseup", "1"]);
    finish(child);
    let e = EpisodeStore::open(&mouse).unwrap().episode(0).unwrap();
    let a = e.f32("action").unwrap();
    let (sx, sy): (f32, f32) =
        (0..e.len()).fold((0.0, 0.0), |(x, y), t| (x + a[[t, 0]], y + a[[t, 1]]));
    assert!(sx > 0.05 && sy.abs() < sx, "sum of actions ({sx}, {sy})");
}

#[test]
fn teleop_refuses_what_it_cannot_drive() {
    let out = Command::new(env!("CARGO_BIN_EXE_olx"))
        .args(["teleop", "--set", "task=gear-insertion"])
        .env_remove("DISPLAY")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("pusht-m or pusht-d"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_olx"))
        .args(["teleop", "--set", "speed=2.0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("speed") && err.contains("(0, 1]"), "{err}");
    // No display: the error says so, and no store is left behind.
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("t.zarr");
    let out = Command::new(env!("CARGO_BIN_EXE_olx"))
        .args(["teleop", "--set", &format!("out={}", store.display())])
        .env_remove("DISPLAY")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("DISPLAY"), "{err}");
    assert!(!store.exists());
}
