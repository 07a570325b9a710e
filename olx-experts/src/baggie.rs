//! Scripted experts for SlipIntoBaggie (`olx_tasks::arx5::baggie`).
//!
//! Both read the slip's grid in the baggie frame (the task's privileged observation) and move
//! the right hand; the left hand holds the baggie still.
//!
//! **Markovian** ([`BaggieExpert`]), a function of the newest observation:
//! - *Align*: while the slip's bottom edge is more than [`BaggieExpertConfig::entry_height`]
//!   above the mouth, move the grasp over the middle of the mouth (across the baggie) and the
//!   sheet's mean plane onto the baggie's middle plane (between its faces), and turn the slip
//!   square to the baggie; descend only while aligned within
//!   [`BaggieExpertConfig::align_tolerance`].
//! - *Insert*: below that, descend [`BaggieExpertConfig::insert_speed`] per step while
//!   re-centring, with a *shimmy*: a sideways offset that is a sine of the depth reached
//!   (amplitude [`BaggieExpertConfig::shimmy_amplitude`], one period per
//!   [`BaggieExpertConfig::shimmy_period`] of descent), so the corners work past the seams.
//! - *Back off*: a slip that bends more than [`BaggieExpertConfig::back_off_bend`] while going
//!   in is caught on the mouth: lift and re-centre.
//! - *Done*: with the top edge [`BaggieExpertConfig::done_margin`] below the mouth, hold.
//!
//! **Non-Markovian** ([`NonMarkovianBaggieExpert`]): the same rules with the paper's
//! injections, whose counts are latent (drawn per episode): at the mouth it *shakes* the slip
//! sideways (±`shake_amplitude` per step, a latent number of half-periods) before going in,
//! and it *pauses* (holds still) a latent number of steps at a latent depth. An observation
//! does not tell how much of either is left.

use crate::expert::{latent_rng, Expert, ShakePauseDraw, ShakesAndPause};
use olx_core::control::nalgebra::{Quaternion, UnitQuaternion, Vector3};
use olx_core::env::Observation;
use serde::{Deserialize, Serialize};

/// Tuning of the baggie experts (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaggieExpertConfig {
    /// Grid rows and columns of the slip (the scene's, default 8 × 7).
    pub grid: [usize; 2],
    /// Inner depth of the baggie (m; the scene's, default 0.127).
    pub bag_depth: f64,
    /// Height of the bottom edge above the mouth where the insertion starts (m; default 0.008).
    pub entry_height: f64,
    /// Alignment needed to descend to the mouth: across, between the faces (m), and in yaw
    /// (rad) (default 1.5 mm, 2.5 mm, 0.03).
    pub align_tolerance: [f64; 3],
    /// Largest move per step while aligning (m; default 0.012).
    pub approach_speed: f64,
    /// Descent per step while inserting (m; default 0.004).
    pub insert_speed: f64,
    /// Largest sideways correction per step while inserting (m; default 0.002).
    pub insert_correction: f64,
    /// Shimmy amplitude (m; default 0.001).
    pub shimmy_amplitude: f64,
    /// Descent per shimmy period (m; default 0.012).
    pub shimmy_period: f64,
    /// Bend (rad) at which the insertion backs off (default 0.5).
    pub back_off_bend: f64,
    /// Lift per step while backing off (m; default 0.004).
    pub back_off_speed: f64,
    /// How far below the mouth the top edge must be to stop (m; default 0.004).
    pub done_margin: f64,
    /// Largest turn per step (rad; default 0.05).
    pub turn_speed: f64,
    /// Gripper gaps of the left (baggie) and right (slip) hands (m).
    pub gaps: [f64; 2],
}

impl Default for BaggieExpertConfig {
    fn default() -> Self {
        Self {
            grid: [8, 7],
            bag_depth: 0.127,
            entry_height: 0.008,
            align_tolerance: [0.0015, 0.0025, 0.03],
            approach_speed: 0.012,
            insert_speed: 0.004,
            insert_correction: 0.002,
            shimmy_amplitude: 0.001,
            shimmy_period: 0.012,
            back_off_bend: 0.5,
            back_off_speed: 0.004,
            done_margin: 0.004,
            turn_speed: 0.05,
            gaps: [0.016, 0.002],
        }
    }
}

/// What the Markovian rules decide for one observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaggiePhase {
    /// Above the mouth: lining up, descending once lined up.
    Align,
    /// Going in with the shimmy.
    Insert,
    /// Caught on the mouth: lifting.
    BackOff,
    /// In: holding.
    Done,
}

/// The parts of an observation the experts use (baggie frame unless said).
struct View {
    bend: f64,
    /// The grasped point (the middle of the top edge).
    grasp: Vector3<f64>,
    /// Lowest and highest grid point heights.
    bottom: f64,
    top: f64,
    /// Mean distance of the sheet from the baggie's middle plane.
    mean_y: f64,
    /// Yaw of the top edge about the baggie's z.
    yaw: f64,
    /// The baggie's rotation in the world.
    bag_rot: UnitQuaternion<f64>,
}

fn view(c: &BaggieExpertConfig, obs: &Observation) -> View {
    let [rows, cols] = c.grid;
    let q = &obs.privileged;
    let point = |i: usize, j: usize| {
        let k = 2 + 3 * (i * cols + j);
        match q.get(k..k + 3) {
            Some(s) => Vector3::new(s[0], s[1], s[2]),
            None => Vector3::zeros(),
        }
    };
    let n = rows * cols;
    let (mut bottom, mut top, mut mean_y) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for i in 0..rows {
        for j in 0..cols {
            let p = point(i, j);
            bottom = bottom.min(p.z);
            top = top.max(p.z);
            mean_y += p.y / n as f64;
        }
    }
    let edge = point(0, cols - 1) - point(0, 0);
    let p = &obs.proprio;
    View {
        bend: q.first().copied().unwrap_or(0.0),
        grasp: point(0, cols / 2),
        bottom,
        top,
        mean_y,
        yaw: edge.y.atan2(edge.x),
        bag_rot: UnitQuaternion::from_quaternion(Quaternion::new(p[3], p[4], p[5], p[6])),
    }
}

/// The Markovian expert (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct BaggieExpert {
    config: BaggieExpertConfig,
}

impl BaggieExpert {
    /// An expert with `config`.
    pub fn new(config: BaggieExpertConfig) -> Self {
        Self { config }
    }

    /// The settings.
    pub fn config(&self) -> &BaggieExpertConfig {
        &self.config
    }

    /// The phase the rules pick for `obs`.
    pub fn phase(&self, obs: &Observation) -> BaggiePhase {
        phase(&self.config, &view(&self.config, obs))
    }
}

fn phase(c: &BaggieExpertConfig, v: &View) -> BaggiePhase {
    if v.top < c.bag_depth - c.done_margin {
        BaggiePhase::Done
    } else if v.bottom > c.bag_depth + c.entry_height {
        BaggiePhase::Align
    } else if v.bend > c.back_off_bend {
        BaggiePhase::BackOff
    } else {
        BaggiePhase::Insert
    }
}

/// The action of `phase` for `v`.
fn action(c: &BaggieExpertConfig, v: &View, phase: BaggiePhase) -> Vec<f64> {
    let mut a = vec![0.0; 14];
    a[6] = c.gaps[0];
    a[13] = c.gaps[1];
    let clip = |x: f64, m: f64| x.clamp(-m, m);
    // Sideways errors of the grasp (across) and of the sheet's plane (between the faces).
    let ex = v.grasp.x;
    let ey = v.mean_y;
    let (dx, dy, dz, turn) = match phase {
        BaggiePhase::Done => return a,
        BaggiePhase::Align => {
            let [tx, ty, tyaw] = c.align_tolerance;
            let lined_up = ex.abs() < tx && ey.abs() < ty && v.yaw.abs() < tyaw;
            let dz = if lined_up {
                // Down to the entry height, at most the approach speed.
                -(v.bottom - c.bag_depth - c.entry_height * 0.5).clamp(0.0, c.approach_speed)
            } else {
                0.0
            };
            (
                clip(-ex, c.approach_speed),
                clip(-ey, c.approach_speed),
                dz,
                clip(-v.yaw, c.turn_speed),
            )
        }
        BaggiePhase::Insert => {
            let depth = c.bag_depth + c.entry_height - v.bottom;
            let shimmy = c.shimmy_amplitude
                * (std::f64::consts::TAU * depth / c.shimmy_period.max(1e-6)).sin();
            (
                clip(-ex + shimmy, c.insert_correction),
                clip(-ey, c.insert_correction),
                -c.insert_speed,
                clip(-v.yaw, c.turn_speed),
            )
        }
        BaggiePhase::BackOff => (
            clip(-ex, c.insert_correction),
            clip(-ey, c.insert_correction),
            c.back_off_speed,
            clip(-v.yaw, c.turn_speed),
        ),
    };
    let d = v.bag_rot * Vector3::new(dx, dy, dz);
    let r = v.bag_rot * Vector3::new(0.0, 0.0, turn);
    a[7..10].copy_from_slice(d.as_slice());
    a[10..13].copy_from_slice(r.as_slice());
    a
}

impl Expert for BaggieExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        match obs_history.last() {
            Some(obs) => {
                let v = view(&self.config, obs);
                action(&self.config, &v, phase(&self.config, &v))
            }
            None => vec![0.0; 14],
        }
    }

    fn reset(&mut self, _seed: u64) {}

    /// The phase of the newest observation.
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let v = view(&self.config, obs_history.last()?);
        Some(format!("{:?}", phase(&self.config, &v)))
    }
}

/// The paper's injections for the baggie task (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaggieInjections {
    /// Probability of shaking at the mouth (default 0.7).
    pub shake_probability: f64,
    /// Half-periods of shaking, drawn uniformly (default 2..=8).
    pub shake_half_periods: [u32; 2],
    /// Steps per half-period (default 2).
    pub shake_steps: u32,
    /// Sideways move of a shake (m per step; default 0.002).
    pub shake_amplitude: f64,
    /// Probability of one pause (default 0.6).
    pub pause_probability: f64,
    /// Pause length in steps, drawn uniformly (default 3..=12).
    pub pause_steps: [u32; 2],
}

impl Default for BaggieInjections {
    fn default() -> Self {
        Self {
            shake_probability: 0.7,
            shake_half_periods: [2, 8],
            shake_steps: 2,
            shake_amplitude: 0.002,
            pause_probability: 0.6,
            pause_steps: [3, 12],
        }
    }
}

/// Stream tag of the baggie expert's latent draws.
const BAGGIE_STREAM: u64 = 0x6261_6767; // "bagg"

/// The non-Markovian expert (see the module docs).
#[derive(Debug, Clone)]
pub struct NonMarkovianBaggieExpert {
    rules: BaggieExpert,
    injections: BaggieInjections,
    /// Latent: the shake steps and the pause (at a depth below the entry height) left.
    latent: ShakesAndPause,
}

impl NonMarkovianBaggieExpert {
    /// An expert with `rules` and `injections`. Call [`Expert::reset`] before an episode.
    pub fn new(rules: BaggieExpertConfig, injections: BaggieInjections) -> Self {
        Self {
            rules: BaggieExpert::new(rules),
            injections,
            latent: ShakesAndPause::none(),
        }
    }

    /// The injections.
    pub fn injections(&self) -> &BaggieInjections {
        &self.injections
    }
}

impl Expert for NonMarkovianBaggieExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let Some(obs) = obs_history.last() else {
            return vec![0.0; 14];
        };
        self.latent.begin_step();
        let c = &self.rules.config;
        let v = view(c, obs);
        let ph = phase(c, &v);
        let depth = c.bag_depth + c.entry_height - v.bottom;
        if ph != BaggiePhase::Done && self.latent.pause(depth) {
            return action(c, &v, BaggiePhase::Done);
        }
        if ph == BaggiePhase::Insert {
            if let Some(side) = self.latent.shake(self.injections.shake_amplitude) {
                // Shake in place: sideways only, no descent, no re-centring.
                let mut out = action(c, &v, BaggiePhase::Done);
                let d = v.bag_rot * Vector3::new(side, 0.0, 0.0);
                out[7..10].copy_from_slice(d.as_slice());
                return out;
            }
        }
        action(c, &v, ph)
    }

    /// The phase of the newest observation, with `" (pause)"` or `" (shake)"` when the last
    /// step was an injection.
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let c = &self.rules.config;
        let v = view(c, obs_history.last()?);
        Some(self.latent.label(&phase(c, &v)))
    }

    fn reset(&mut self, seed: u64) {
        let i = &self.injections;
        self.latent = ShakesAndPause::draw(
            &mut latent_rng(seed, BAGGIE_STREAM),
            &ShakePauseDraw {
                shake_probability: i.shake_probability,
                shake_half_periods: i.shake_half_periods,
                shake_steps: i.shake_steps,
                pause_probability: i.pause_probability,
                pause_steps: i.pause_steps,
                pause_at: -0.04..0.06,
            },
        );
    }
}
