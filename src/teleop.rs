//! Human teleoperation of Push-T (`olx teleop`): a window shows the scene from the overhead
//! camera while a person drives the pusher at the control rate (10 Hz), and every kept
//! episode goes into a demo store with the same schema and metadata as the scripted experts'
//! demos (`expert = "<task>/human"`), so the paper's human-expert data can be collected by
//! anyone and used by the same pipeline.
//!
//! Controls: the arrow keys or WASD move the pusher as seen in the window (`speed` × the
//! largest step per key press held for one step); with `input = "mouse"`, holding the left
//! button drags the pusher toward the cursor; with `input = "gamepad"` (the `gamepad` feature,
//! through gilrs), the left stick or the D-pad moves it, the stick's deflection setting the
//! speed. Backspace discards the episode and starts the
//! next one, Escape (or closing the window) stops, keeping the episodes already saved. An
//! episode ends as the scripted ones do: on success, failure or the time limit; only
//! successful ones are kept unless `keep_failures` is set.
//!
//! ```no_run
//! use olx::teleop::{run_teleop, TeleopConfig};
//!
//! let r = run_teleop(&TeleopConfig { episodes: 5, ..TeleopConfig::default() })?;
//! println!("kept {} of {} episodes", r.kept, r.played);
//! # Ok::<(), olx::teleop::TeleopError>(())
//! ```

use crate::catalog::TaskName;
use crate::demos::{demo_schema, to_dataset_episode};
use minifb::{Key, KeyRepeat, MouseButton, MouseMode, Window, WindowOptions};
use olx_core::dataset::{DatasetError, EpisodeMeta, EpisodeStore};
use olx_core::env::{Env, EnvError, Observation};
use olx_experts::rollout::{Episode as ExpertEpisode, EpisodeOutcome};
use olx_tasks::pusht::ImageObsConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// How the person drives the pusher.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Input {
    /// Arrow keys or WASD.
    Keys,
    /// The cursor, while the left button is held.
    Mouse,
    /// The first connected gamepad's left stick or D-pad (the `gamepad` feature).
    Gamepad,
}

/// Settings of `olx teleop` (TOML; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeleopConfig {
    /// The task: `"pusht-m"` (default) or `"pusht-d"`.
    pub task: TaskName,
    /// Episodes to play (default 10).
    pub episodes: usize,
    /// The store to write (default `"demos/teleop.zarr"`). An existing store of the same
    /// task's schema is appended to.
    pub out: PathBuf,
    /// Episode `i` resets with seed `seed_base + i` (default 0).
    pub seed_base: u64,
    /// Keys (default), mouse or gamepad.
    pub input: Input,
    /// Fraction of the largest step (`max_delta`, 5 cm) a held key moves the pusher per
    /// control step (default 0.4).
    pub speed: f64,
    /// Side of the square view in pixels (default 384; at most 480).
    pub view: u32,
    /// Control steps per second, the rate the window paces the episode at (default 10).
    pub fps: f64,
    /// Time limit in control steps; `None` (default) uses the task's.
    pub max_steps: Option<usize>,
    /// Keep episodes that did not succeed (default `false`, as the scripted demos).
    pub keep_failures: bool,
}

impl Default for TeleopConfig {
    fn default() -> Self {
        Self {
            task: TaskName::PushTM,
            episodes: 10,
            out: PathBuf::from("demos/teleop.zarr"),
            seed_base: 0,
            input: Input::Keys,
            speed: 0.4,
            view: 384,
            fps: 10.0,
            max_steps: None,
            keep_failures: false,
        }
    }
}

/// What a teleoperation session did.
#[derive(Debug, Clone, PartialEq)]
pub struct TeleopReport {
    /// Episodes played to their end.
    pub played: usize,
    /// Episodes written to the store.
    pub kept: usize,
    /// Episodes discarded with Backspace.
    pub discarded: usize,
    /// The store.
    pub out: PathBuf,
}

/// Why teleoperation failed.
#[derive(Debug, thiserror::Error)]
pub enum TeleopError {
    /// A setting is invalid.
    #[error("teleop {key}: {why}")]
    Config {
        /// The setting.
        key: &'static str,
        /// What is wrong.
        why: String,
    },
    /// No gamepad to read: none connected, no access to the input devices, or a build
    /// without the `gamepad` feature.
    #[error("teleop input = \"gamepad\": {0}")]
    Gamepad(String),
    /// The window could not be opened (no display: set DISPLAY, or run under Xvfb).
    #[error("cannot open the teleop window (is DISPLAY set? under no display, run Xvfb): {0}")]
    Window(String),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The store could not be written or does not fit.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

fn config_error(key: &'static str, why: impl Into<String>) -> TeleopError {
    TeleopError::Config {
        key,
        why: why.into(),
    }
}

/// Runs a teleoperation session (see the module docs). Errors: [`TeleopError::Config`] for a
/// task other than Push-T or a bad setting, [`TeleopError::Window`] without a display,
/// [`TeleopError::Dataset`] when `out` holds a store of another schema or cannot be written,
/// and [`TeleopError::Env`].
pub fn run_teleop(cfg: &TeleopConfig) -> Result<TeleopReport, TeleopError> {
    if !matches!(cfg.task, TaskName::PushTM | TaskName::PushTD) {
        return Err(config_error(
            "task",
            format!(
                "{} is not teleoperable yet; use pusht-m or pusht-d",
                cfg.task
            ),
        ));
    }
    if !(cfg.speed.is_finite() && cfg.speed > 0.0 && cfg.speed <= 1.0) {
        return Err(config_error(
            "speed",
            format!("{} is not in (0, 1]", cfg.speed),
        ));
    }
    if !(cfg.fps.is_finite() && cfg.fps > 0.0) {
        return Err(config_error("fps", format!("{} is not positive", cfg.fps)));
    }
    if cfg.view == 0 || cfg.view > 480 {
        return Err(config_error(
            "view",
            format!("{} is not in 1..=480", cfg.view),
        ));
    }
    // The gamepad first: without one, nothing is written.
    let mut pad = match cfg.input {
        Input::Gamepad => Some(gamepad::Pad::open()?),
        _ => None,
    };
    let schema = demo_schema(cfg.task)?;
    let images = ImageObsConfig::new(cfg.view, cfg.view, &["overhead"]);
    let mut env = cfg.task.make_env_with(Some(images), cfg.max_steps)?;
    // The window first: without a display, nothing is written.
    let side = cfg.view as usize;
    let mut window = Window::new(
        &format!("olx teleop {}", cfg.task),
        side,
        side,
        WindowOptions::default(),
    )
    .map_err(|e| TeleopError::Window(e.to_string()))?;
    window.set_target_fps(cfg.fps.round().max(1.0) as usize);
    let mut store = if cfg.out.join(".zattrs").is_file() {
        let store = EpisodeStore::open(&cfg.out)?;
        if store.schema() != &schema {
            return Err(DatasetError::SchemaMismatch {
                detail: format!(
                    "{} holds another schema than {}'s demos",
                    cfg.out.display(),
                    cfg.task
                ),
            }
            .into());
        }
        store
    } else {
        if let Some(dir) = cfg.out.parent() {
            std::fs::create_dir_all(dir).map_err(|e| DatasetError::Io {
                path: dir.to_path_buf(),
                source: e,
            })?;
        }
        EpisodeStore::create(&cfg.out, schema.clone())?
    };

    let max_delta = 0.05 * cfg.speed;
    let mut buffer = vec![0u32; side * side];
    let mut report = TeleopReport {
        played: 0,
        kept: 0,
        discarded: 0,
        out: cfg.out.clone(),
    };
    let label = format!("{}/human", cfg.task);
    'episodes: for i in 0..cfg.episodes {
        let seed = cfg.seed_base.wrapping_add(i as u64);
        let mut observations = vec![env.reset(seed)?];
        let mut actions: Vec<Vec<f64>> = Vec::new();
        let outcome = loop {
            let obs = observations.last().expect("the reset observation");
            draw(obs, &mut buffer);
            window
                .update_with_buffer(&buffer, side, side)
                .map_err(|e| TeleopError::Window(e.to_string()))?;
            if !window.is_open() || window.is_key_down(Key::Escape) {
                break 'episodes;
            }
            if window.is_key_pressed(Key::Backspace, KeyRepeat::No) {
                report.discarded += 1;
                continue 'episodes;
            }
            let (dx, dy) = match cfg.input {
                Input::Keys => keys_direction(&window),
                Input::Mouse => mouse_direction(&window, obs, side),
                Input::Gamepad => pad.as_mut().map_or((0.0, 0.0), |p| p.direction()),
            };
            // The overhead camera looks down with the image's up along world +x and its
            // right along world −y.
            let (wx, wy) = (dy * max_delta, -dx * max_delta);
            let action = match cfg.task {
                TaskName::PushTD => vec![obs.proprio[0] + wx, obs.proprio[1] + wy],
                _ => vec![wx, wy],
            };
            let action = env.spec().action.clip(&action);
            let step = env.step(&action)?;
            actions.push(action);
            observations.push(step.obs);
            if step.done {
                break EpisodeOutcome {
                    seed,
                    success: step.success,
                    steps: actions.len(),
                    failure: step.failure,
                };
            }
        };
        report.played += 1;
        if !(outcome.success || cfg.keep_failures) {
            continue;
        }
        let meta = EpisodeMeta {
            seed,
            expert: label.clone(),
            expert_config: serde_json::json!({
                "input": cfg.input,
                "speed": cfg.speed,
                "fps": cfg.fps,
            }),
            success: outcome.success,
            extra: serde_json::json!({
                "task": cfg.task,
                "steps": outcome.steps,
                "failure": outcome.failure,
                "seed_base": cfg.seed_base,
            }),
        };
        let episode = ExpertEpisode {
            outcome,
            observations,
            actions,
        };
        store.append_episode(&to_dataset_episode(cfg.task, &schema, &episode, meta)?)?;
        report.kept += 1;
    }
    Ok(report)
}

/// The observation's first camera image into the window's `0RGB` buffer.
fn draw(obs: &Observation, buffer: &mut [u32]) {
    if let Some(f) = obs.images.first() {
        for (px, rgb) in buffer.iter_mut().zip(f.rgb.chunks_exact(3)) {
            *px = (rgb[0] as u32) << 16 | (rgb[1] as u32) << 8 | rgb[2] as u32;
        }
    }
}

/// Stick deflections below this (of 1) count as none.
pub const STICK_DEADZONE: f64 = 0.15;

/// A gamepad's direction in the image (right, up), each in −1..=1, from its left stick
/// (`x` right, `y` up, each in −1..=1) and D-pad (`right`, `left`, `up`, `down` held). A
/// held D-pad button gives a full step along its axis; otherwise the stick gives a step
/// growing from 0 at [`STICK_DEADZONE`] to full at full deflection, in the stick's direction.
pub fn gamepad_direction(x: f64, y: f64, dpad: [bool; 4]) -> (f64, f64) {
    let [right, left, up, down] = dpad;
    if dpad.iter().any(|&b| b) {
        let axis = |plus: bool, minus: bool| plus as i8 as f64 - minus as i8 as f64;
        return (axis(right, left), axis(up, down));
    }
    let (x, y) = (finite_or_zero(x), finite_or_zero(y));
    let n = x.hypot(y);
    if n <= STICK_DEADZONE {
        return (0.0, 0.0);
    }
    let s = ((n - STICK_DEADZONE) / (1.0 - STICK_DEADZONE)).min(1.0) / n;
    ((x * s).clamp(-1.0, 1.0), (y * s).clamp(-1.0, 1.0))
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

#[cfg(feature = "gamepad")]
mod gamepad {
    use super::{gamepad_direction, TeleopError};
    use gilrs::{Axis, Button, Gilrs};

    /// The connected gamepads, read through gilrs.
    pub(super) struct Pad {
        gilrs: Gilrs,
    }

    impl Pad {
        /// Opens gilrs; errors when it cannot read input devices or finds no gamepad.
        pub(super) fn open() -> Result<Self, TeleopError> {
            let gilrs = Gilrs::new()
                .map_err(|e| TeleopError::Gamepad(format!("cannot read the input devices: {e}")))?;
            if gilrs.gamepads().next().is_none() {
                return Err(TeleopError::Gamepad(
                    "no gamepad is connected (gilrs found none)".into(),
                ));
            }
            Ok(Self { gilrs })
        }

        /// The first connected gamepad's direction now ([`gamepad_direction`]); none when
        /// it was unplugged.
        pub(super) fn direction(&mut self) -> (f64, f64) {
            while self.gilrs.next_event().is_some() {}
            let Some((_, pad)) = self.gilrs.gamepads().next() else {
                return (0.0, 0.0);
            };
            let dpad = [
                Button::DPadRight,
                Button::DPadLeft,
                Button::DPadUp,
                Button::DPadDown,
            ]
            .map(|b| pad.is_pressed(b));
            gamepad_direction(
                pad.value(Axis::LeftStickX) as f64,
                pad.value(Axis::LeftStickY) as f64,
                dpad,
            )
        }
    }
}

#[cfg(not(feature = "gamepad"))]
mod gamepad {
    use super::TeleopError;

    pub(super) struct Pad;

    impl Pad {
        pub(super) fn open() -> Result<Self, TeleopError> {
            Err(TeleopError::Gamepad(
                "olx was built without the `gamepad` feature (build it with `--features gamepad`)"
                    .into(),
            ))
        }

        pub(super) fn direction(&mut self) -> (f64, f64) {
            (0.0, 0.0)
        }
    }
}

/// The held keys' direction in the image (right, up), each in −1..=1.
fn keys_direction(window: &Window) -> (f64, f64) {
    let held = |a: Key, b: Key| window.is_key_down(a) || window.is_key_down(b);
    let axis = |plus: bool, minus: bool| plus as i8 as f64 - minus as i8 as f64;
    (
        axis(held(Key::Right, Key::D), held(Key::Left, Key::A)),
        axis(held(Key::Up, Key::W), held(Key::Down, Key::S)),
    )
}

/// Toward the cursor while the left button is held: the direction from the pusher's pixel
/// (found as the image centre offset by its position; see [`pusher_pixel`]) to the cursor,
/// scaled so that a cursor 40 px or more away gives a full step.
fn mouse_direction(window: &Window, obs: &Observation, side: usize) -> (f64, f64) {
    if !window.get_mouse_down(MouseButton::Left) {
        return (0.0, 0.0);
    }
    let Some((mx, my)) = window.get_mouse_pos(MouseMode::Clamp) else {
        return (0.0, 0.0);
    };
    let (px, py) = pusher_pixel(obs, side);
    let (dx, dy) = (mx as f64 - px, py - my as f64);
    let n = (dx * dx + dy * dy).sqrt();
    if n < 1.0 {
        return (0.0, 0.0);
    }
    let s = (n / 40.0).min(1.0) / n;
    (dx * s, dy * s)
}

/// The pusher's pixel in the overhead view: `models/pusht.xml`'s camera at (−0.12, 0.05,
/// 0.85) looking straight down with a 50° vertical field of view, image up along +x.
fn pusher_pixel(obs: &Observation, side: usize) -> (f64, f64) {
    let (x, y) = (obs.proprio[0], obs.proprio[1]);
    let half = side as f64 / 2.0;
    // Metres per half image at the table (z ≈ 0.02 under the camera).
    let half_m = (0.85 - 0.02) * (25f64).to_radians().tan();
    let right = -(y - 0.05) / half_m;
    let up = (x + 0.12) / half_m;
    (half + right * half, half - up * half)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stick_has_a_deadzone_and_keeps_its_direction() {
        let none = [false; 4];
        assert_eq!(gamepad_direction(0.1, -0.1, none), (0.0, 0.0));
        assert_eq!(gamepad_direction(f64::NAN, 0.05, none), (0.0, 0.0));
        let (x, y) = gamepad_direction(1.0, 0.0, none);
        assert!((x - 1.0).abs() < 1e-12 && y == 0.0);
        // Half way between the deadzone and full deflection: half a step, same direction.
        let n = (1.0 + STICK_DEADZONE) / 2.0;
        let (x, y) = gamepad_direction(-n * 0.6, n * 0.8, none);
        assert!((x.hypot(y) - 0.5).abs() < 1e-12, "{x} {y}");
        assert!((x / y + 0.75).abs() < 1e-12);
        // A diagonal at full deflection stays within the unit square.
        let (x, y) = gamepad_direction(1.0, 1.0, none);
        assert!(x <= 1.0 && y <= 1.0 && x > 0.7 && y > 0.7);
    }

    #[test]
    fn the_dpad_gives_full_steps_over_the_stick() {
        assert_eq!(
            gamepad_direction(0.0, 0.0, [true, false, false, false]),
            (1.0, 0.0)
        );
        assert_eq!(
            gamepad_direction(0.9, 0.9, [false, true, false, true]),
            (-1.0, -1.0)
        );
        assert_eq!(
            gamepad_direction(0.0, 0.0, [true, true, true, false]),
            (0.0, 1.0)
        );
    }

    #[test]
    fn a_gamepad_session_without_a_gamepad_names_the_problem_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("human.zarr");
        let cfg = TeleopConfig {
            input: Input::Gamepad,
            out: out.clone(),
            ..TeleopConfig::default()
        };
        // This machine has no gamepad (and with the feature off, no gamepad support).
        let e = run_teleop(&cfg).unwrap_err();
        assert!(matches!(e, TeleopError::Gamepad(_)), "{e}");
        assert!(e.to_string().contains("gamepad"), "{e}");
        assert!(!out.exists());
    }
}
