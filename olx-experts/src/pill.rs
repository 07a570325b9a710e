//! Scripted experts for SinglePillDispense (`olx_tasks::arx5::pill`).
//!
//! **Markovian** ([`PillExpert`]), a function of the newest observation:
//! - *Pour*: while no pill is out and none is at the bottle's mouth, tip the bottle toward the
//!   cap (a rotation about the world −x axis: the mouth swings toward +y), fast up to
//!   [`PillExpertConfig::fast_until`] and slowly after.
//! - *Right*: once a pill is dispensed or the leading pill (largest coordinate along the
//!   bottle's axis) is within [`PillExpertConfig::lip_margin`] of the mouth, rotate the bottle
//!   back toward upright, fast. A pill that slid back in makes it pour again.
//! - *Catch*: the cap always servos to [`PillExpertConfig::cap_offset`] from the bottle (below
//!   its mouth's side), at most [`PillExpertConfig::cap_speed`] per step.
//!
//! **Non-Markovian** ([`NonMarkovianPillExpert`]): the same rules with the paper's injections,
//! whose counts are latent (drawn per episode): before the slow pour it *shakes* the bottle
//! (a roll oscillation of ±`shake_amplitude`, a latent number of half-periods) and it *pauses*
//! (holds everything) a latent number of steps at a latent tilt. An observation does not tell
//! how much of either is left.

use crate::expert::{latent_rng, Expert, ShakePauseDraw, ShakesAndPause};
use olx_core::control::nalgebra::{UnitQuaternion, Vector3};
use olx_core::env::Observation;
use serde::{Deserialize, Serialize};

/// Tuning of the pill experts (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PillExpertConfig {
    /// Tilt (rad) up to which the bottle tips fast (default 1.3).
    pub fast_until: f64,
    /// Tip rate before `fast_until` (rad per step; default 0.15).
    pub fast_rate: f64,
    /// Tip rate after it (rad per step; default 0.01).
    pub slow_rate: f64,
    /// Righting rate (rad per step; default 0.6, limited by the wrist speed to 0.63).
    pub right_rate: f64,
    /// A pill this close to the mouth (m, along the axis) ends the pour (default 0.004).
    pub lip_margin: f64,
    /// Bottle length (m; the scene's, default 71.1 mm).
    pub bottle_length: f64,
    /// Where the cap waits relative to the bottle's tool point (m, world; default 4.5 cm
    /// toward +y, 6 cm below).
    pub cap_offset: [f64; 3],
    /// Largest cap move per step (m; default 0.02).
    pub cap_speed: f64,
    /// Gripper gaps of the left (cap) and right (bottle) hands (m).
    pub gaps: [f64; 2],
}

impl Default for PillExpertConfig {
    fn default() -> Self {
        Self {
            fast_until: 1.3,
            fast_rate: 0.15,
            slow_rate: 0.01,
            right_rate: 0.6,
            lip_margin: 0.004,
            bottle_length: 0.0711,
            cap_offset: [0.0, 0.045, -0.06],
            cap_speed: 0.02,
            gaps: [0.048, 0.0432],
        }
    }
}

/// What the Markovian rules decide for one observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PillPhase {
    /// Tipping fast toward the cap.
    PourFast,
    /// Tipping slowly: a pill may come out.
    PourSlow,
    /// Rotating back upright.
    Right,
    /// Upright with the pill out: holding.
    Done,
}

/// The parts of an observation the experts use.
struct View {
    tilt: f64,
    dispensed: usize,
    lead: f64,
    bottle: Vector3<f64>,
    bottle_rot: UnitQuaternion<f64>,
    cap: Vector3<f64>,
}

fn view(obs: &Observation) -> View {
    let p = &obs.proprio;
    let q = &obs.privileged;
    let n = q.get(3).copied().unwrap_or(0.0) as usize;
    let lead = (0..n)
        .filter_map(|i| q.get(4 + 3 * i + 2).copied())
        .fold(f64::NEG_INFINITY, f64::max);
    let quat = |s: &[f64]| {
        UnitQuaternion::from_quaternion(olx_core::control::nalgebra::Quaternion::new(
            s[0], s[1], s[2], s[3],
        ))
    };
    View {
        tilt: q.first().copied().unwrap_or(0.0),
        dispensed: q.get(1).copied().unwrap_or(0.0) as usize,
        lead,
        bottle: Vector3::new(p[8], p[9], p[10]),
        bottle_rot: quat(&p[11..15]),
        cap: Vector3::new(p[0], p[1], p[2]),
    }
}

/// The Markovian expert (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct PillExpert {
    config: PillExpertConfig,
}

impl PillExpert {
    /// An expert with `config`.
    pub fn new(config: PillExpertConfig) -> Self {
        Self { config }
    }

    /// The settings.
    pub fn config(&self) -> &PillExpertConfig {
        &self.config
    }

    /// The phase the rules pick for `obs`.
    pub fn phase(&self, obs: &Observation) -> PillPhase {
        phase(&self.config, &view(obs))
    }

    /// The action for `obs` in `phase` (the bottle's rotation of that phase, the cap's catch
    /// move, the grip gaps), with an extra roll `roll` (rad, about the world −x, the pour
    /// direction) added to the bottle's rotation.
    pub fn action(&self, obs: &Observation, phase: PillPhase, roll: f64) -> Vec<f64> {
        action(&self.config, &view(obs), phase, roll)
    }
}

fn phase(c: &PillExpertConfig, v: &View) -> PillPhase {
    let at_lip = v.lead > c.bottle_length / 2.0 - c.lip_margin;
    if v.dispensed >= 1 || at_lip {
        if v.tilt > 0.02 {
            PillPhase::Right
        } else {
            PillPhase::Done
        }
    } else if v.tilt < c.fast_until {
        PillPhase::PourFast
    } else {
        PillPhase::PourSlow
    }
}

fn action(c: &PillExpertConfig, v: &View, phase: PillPhase, roll: f64) -> Vec<f64> {
    let mut a = vec![0.0; 14];
    // Left hand: the cap follows the bottle.
    let want = v.bottle + Vector3::from(c.cap_offset);
    let d = want - v.cap;
    for i in 0..3 {
        a[i] = d[i].clamp(-c.cap_speed, c.cap_speed);
    }
    a[6] = c.gaps[0];
    a[13] = c.gaps[1];
    // Right hand: the bottle's rotation (world frame rotation vector).
    let rot = match phase {
        PillPhase::PourFast => Vector3::new(-c.fast_rate, 0.0, 0.0),
        PillPhase::PourSlow => Vector3::new(-c.slow_rate, 0.0, 0.0),
        PillPhase::Right => {
            // The rotation taking the bottle's axis to upright.
            let axis = v.bottle_rot * Vector3::z();
            let cross = axis.cross(&Vector3::z());
            let angle = axis.z.clamp(-1.0, 1.0).acos();
            if cross.norm() < 1e-9 {
                Vector3::new(c.right_rate.min(angle), 0.0, 0.0)
            } else {
                cross.normalize() * c.right_rate.min(angle)
            }
        }
        PillPhase::Done => Vector3::zeros(),
    } + Vector3::new(-roll, 0.0, 0.0);
    a[10..13].copy_from_slice(rot.as_slice());
    a
}

impl Expert for PillExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        match obs_history.last() {
            Some(obs) => {
                let v = view(obs);
                action(&self.config, &v, phase(&self.config, &v), 0.0)
            }
            None => vec![0.0; 14],
        }
    }

    fn reset(&mut self, _seed: u64) {}

    /// The phase of the newest observation.
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let v = view(obs_history.last()?);
        Some(format!("{:?}", phase(&self.config, &v)))
    }
}

/// The paper's injections for the pill task (TOML table; every field has a default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PillInjections {
    /// Probability of shaking before the slow pour (default 0.7).
    pub shake_probability: f64,
    /// Half-periods of shaking, drawn uniformly (default 2..=8).
    pub shake_half_periods: [u32; 2],
    /// Steps per half-period (default 2).
    pub shake_steps: u32,
    /// Roll of a shake (rad per step; default 0.06).
    pub shake_amplitude: f64,
    /// Probability of one pause during the pour (default 0.6).
    pub pause_probability: f64,
    /// Pause length in steps, drawn uniformly (default 3..=12).
    pub pause_steps: [u32; 2],
}

impl Default for PillInjections {
    fn default() -> Self {
        Self {
            shake_probability: 0.7,
            shake_half_periods: [2, 8],
            shake_steps: 2,
            shake_amplitude: 0.06,
            pause_probability: 0.6,
            pause_steps: [3, 12],
        }
    }
}

/// Stream tag of the pill expert's latent draws.
const PILL_STREAM: u64 = 0x7069_6c6c; // "pill"

/// The non-Markovian expert (see the module docs).
#[derive(Debug, Clone)]
pub struct NonMarkovianPillExpert {
    rules: PillExpert,
    injections: PillInjections,
    /// Latent: the shake steps and the pause (at a tilt) left.
    latent: ShakesAndPause,
}

impl NonMarkovianPillExpert {
    /// The injections.
    pub fn injections(&self) -> &PillInjections {
        &self.injections
    }

    /// An expert with `rules` and `injections`. Call [`Expert::reset`] before an episode.
    pub fn new(rules: PillExpertConfig, injections: PillInjections) -> Self {
        Self {
            rules: PillExpert::new(rules),
            injections,
            latent: ShakesAndPause::none(),
        }
    }
}

impl Expert for NonMarkovianPillExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let Some(obs) = obs_history.last() else {
            return vec![0.0; 14];
        };
        self.latent.begin_step();
        let c = &self.rules.config;
        let v = view(obs);
        let ph = phase(c, &v);
        let pouring = matches!(ph, PillPhase::PourFast | PillPhase::PourSlow);
        if pouring && self.latent.pause(v.tilt) {
            // Hold: the cap still follows, the bottle does not turn.
            return action(c, &v, PillPhase::Done, 0.0);
        }
        if ph == PillPhase::PourSlow {
            if let Some(roll) = self.latent.shake(self.injections.shake_amplitude) {
                return action(c, &v, PillPhase::Done, roll);
            }
        }
        action(c, &v, ph, 0.0)
    }

    /// The phase of the newest observation, with `" (pause)"` or `" (shake)"` when the last
    /// step was an injection.
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        let v = view(obs_history.last()?);
        Some(self.latent.label(&phase(&self.rules.config, &v)))
    }

    fn reset(&mut self, seed: u64) {
        let i = &self.injections;
        // An even number of half-periods returns the bottle to where the shake began.
        self.latent = ShakesAndPause::draw(
            &mut latent_rng(seed, PILL_STREAM),
            &ShakePauseDraw {
                shake_probability: i.shake_probability,
                shake_half_periods: i.shake_half_periods,
                shake_steps: i.shake_steps,
                pause_probability: i.pause_probability,
                pause_steps: i.pause_steps,
                pause_at: 0.3..self.rules.config.fast_until + 0.3,
            },
        );
    }
}
