//! The non-Markovian Kitchen expert: the Markovian subtask machines with hidden state
//! injected, the scripted analogue of the original's human demonstrations.
//!
//! The paper's Kitchen comparison sets the Markovian scripted expert, whose plan the policy
//! is given (the 28-D one-hot), against the original human data, whose plan the robot cannot
//! see. [`NonMarkovianKitchenExpert`] stands in for the human: it follows the same seeded
//! 4-subtask plan with the same state machines ([`super::fsm`]), and adds the paper's
//! injections, each on its own switch in [`NonMarkovianKitchenConfig`] (both on by default):
//!
//! 0. **Hidden plan** (not an injection of the expert's: the catalog's
//!    `TaskName::policy_keys` leaves `subtask_sequence` out of a policy trained on these
//!    demos). With the plan hidden, the next subtask after a return home is latent: the same
//!    home state leads to any of the remaining subtasks.
//! 1. **Sticky transitions** ([`KitchenStickyConfig`], Push-T's switch, range and coin) at
//!    a subtask's two decisions: starting it (the stage advanced after the return home) and
//!    closing the fingers on its handle (entering `Close`). When the state machine's
//!    (subtask, phase) changes so from the one the expert last acted in, a latent coin
//!    decides whether the change is sticky; if so the expert draws `k ~ U{k_min..=k_max}`
//!    (2..16, the paper's "up to 16") and holds for `k` steps (arm still, the fingers as the
//!    old phase commands them) before acting in the new phase. If the old phase comes back
//!    during the wait, the wait is dropped. (Every one of a chain's ~30 phase changes made
//!    sticky slowed the chains from 316 to 472 steps on average.) *Why non-Markovian:* the
//!    steps waited are hidden.
//! 2. **Idle pauses** ([`KitchenPauseConfig`], Push-T's): after `U{gap_min..=gap_max}`
//!    acting steps the expert holds (arm still, the current phase's fingers) for
//!    `U{len_min..=len_max}` steps. *Why:* the schedule is hidden.
//!
//! A hold is the joint-velocity action `0` plus the controller's gravity feed-forward
//! ([`super::Controller::hold`]). Each injection draws from its own ChaCha stream of the episode
//! seed ([`crate::expert::latent_rng`]), so the expert is deterministic given (seed,
//! observation sequence). The Markovian expert's phase record runs underneath, fed the
//! phases the expert acts in (not those it holds through, where the state may dither across
//! a phase boundary), so [`Expert::keep_episode`] drops oscillating episodes as the
//! Markovian expert's demos do. Call [`Expert::act`] exactly once per control step.
//!
//! ```
//! use olx_core::env::Env;
//! use olx_experts::kitchen::{NonMarkovianKitchenConfig, NonMarkovianKitchenExpert};
//! use olx_experts::Expert;
//! use olx_tasks::kitchen::{load_model, Kitchen, KitchenConfig};
//!
//! let model = load_model()?;
//! let mut env = Kitchen::with_model(KitchenConfig::default(), model.clone())?;
//! let mut expert = NonMarkovianKitchenExpert::new(&model, NonMarkovianKitchenConfig::default())?;
//! expert.reset(7); // draws this episode's delays and pause schedule
//! let obs = vec![env.reset(7)?];
//! let action = expert.act(&obs);
//! assert!(env.spec().action.contains(&action));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::control::Fingers;
use super::fsm::{Command, KitchenPhase};
use super::KitchenExpert;
use crate::expert::{latent_rng, Expert};
use crate::pusht::non_markovian::{NonMarkovianConfigError, PauseConfig, StickyConfig};
use olx_core::env::Observation;
use olx_core::mj::{self, Model};
use olx_tasks::kitchen::Subtask;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Stream tags of the two injections (distinct from the env's stream 0 and the other
/// experts' streams).
const STREAM_STICKY: u64 = 0x6b74_0001;
const STREAM_PAUSE: u64 = 0x6b74_0002;

/// Sticky transitions: a phase change waits `U{k_min..=k_max}` steps (defaults: on, 2–16
/// steps, probability 0.5).
pub type KitchenStickyConfig = StickyConfig;

/// Idle pauses on a hidden schedule (counts in control steps).
pub type KitchenPauseConfig = PauseConfig;

/// The non-Markovian injections of the Kitchen expert (see the module docs). `Default`: both
/// on, pauses every 30–90 acting steps for 2–8 steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NonMarkovianKitchenConfig {
    /// Delayed phase changes.
    pub sticky: KitchenStickyConfig,
    /// Idle pauses.
    pub pauses: KitchenPauseConfig,
}

impl Default for NonMarkovianKitchenConfig {
    fn default() -> Self {
        Self {
            sticky: KitchenStickyConfig::default(),
            pauses: KitchenPauseConfig {
                gap_min: 30,
                gap_max: 90,
                ..KitchenPauseConfig::default()
            },
        }
    }
}

impl NonMarkovianKitchenConfig {
    /// Both injections off: the expert then acts as the Markovian one.
    pub fn none() -> Self {
        let mut c = Self::default();
        c.sticky.enabled = false;
        c.pauses.enabled = false;
        c
    }

    /// Checks the parameters (also of switched-off injections): the sticky probability in
    /// [0, 1], `k_min ≤ k_max`, pause gaps and lengths at least 1 step with `min ≤ max`.
    /// Errors with [`NonMarkovianConfigError`] naming the field.
    pub fn validate(&self) -> Result<(), NonMarkovianConfigError> {
        NonMarkovianConfigError::check_probabilities(&[(
            "sticky.probability",
            self.sticky.probability,
        )])?;
        let (s, q) = (&self.sticky, &self.pauses);
        let ranges = [
            ("sticky.k_min..=k_max", s.k_min, s.k_max, 0),
            ("pauses.gap_min..=gap_max", q.gap_min, q.gap_max, 1),
            ("pauses.len_min..=len_max", q.len_min, q.len_max, 1),
        ];
        NonMarkovianConfigError::check_ranges(&ranges)
    }
}

/// What the expert did at its last step (for inspection and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum KitchenMode {
    /// Acted as the state machine commands.
    Fsm,
    /// Held at a phase change (sticky).
    Sticky,
    /// Held still (idle pause).
    Pause,
    /// Could not read the observation: zero velocity.
    Fallback,
}

/// (subtask, phase): `None` once the plan is through.
type Stage = (Option<Subtask>, KitchenPhase);

/// The non-Markovian Kitchen expert (see the module docs). Actions are the env's 9-D
/// normalized joint velocities, within `[-1, 1]^9`.
#[derive(Debug)]
pub struct NonMarkovianKitchenExpert {
    base: KitchenExpert,
    cfg: NonMarkovianKitchenConfig,
    rng_sticky: ChaCha8Rng,
    rng_pause: ChaCha8Rng,
    /// The stage the expert last acted in (not held).
    acted: Option<Stage>,
    /// The fingers of the last action (kept through a sticky hold).
    fingers: Fingers,
    /// Steps left of a sticky hold, and the stage it holds back.
    sticky_left: Option<(u32, Stage)>,
    until_pause: u32,
    pause_left: u32,
    mode: KitchenMode,
}

impl NonMarkovianKitchenExpert {
    /// An expert for the Kitchen `model` with the injections `cfg`, reset with seed 0.
    /// Errors with [`KitchenExpertError`] when `cfg` is invalid
    /// ([`NonMarkovianKitchenConfig::validate`]) or the model lacks the Kitchen's sites.
    pub fn new(
        model: &Arc<Model>,
        cfg: NonMarkovianKitchenConfig,
    ) -> Result<Self, KitchenExpertError> {
        cfg.validate()?;
        let mut out = Self {
            base: KitchenExpert::new(model)?,
            cfg,
            rng_sticky: latent_rng(0, STREAM_STICKY),
            rng_pause: latent_rng(0, STREAM_PAUSE),
            acted: None,
            fingers: Fingers::Open,
            sticky_left: None,
            until_pause: 0,
            pause_left: 0,
            mode: KitchenMode::Fsm,
        };
        out.reset(0);
        Ok(out)
    }

    /// The injections.
    pub fn config(&self) -> &NonMarkovianKitchenConfig {
        &self.cfg
    }

    /// The Markovian expert underneath (its phase record included).
    pub fn base(&self) -> &KitchenExpert {
        &self.base
    }

    /// What the last [`Expert::act`] did.
    pub fn last_mode(&self) -> KitchenMode {
        self.mode
    }

    fn draw_gap(&mut self) -> u32 {
        let p = &self.cfg.pauses;
        self.rng_pause.random_range(p.gap_min..=p.gap_max)
    }

    /// Whether this step is a pause step (and advances the schedule).
    fn pausing(&mut self) -> bool {
        if !self.cfg.pauses.enabled {
            return false;
        }
        if self.pause_left > 0 {
            self.pause_left -= 1;
            if self.pause_left == 0 {
                self.until_pause = self.draw_gap();
            }
            return true;
        }
        self.until_pause = self.until_pause.saturating_sub(1);
        if self.until_pause == 0 {
            let p = &self.cfg.pauses;
            let len = self.rng_pause.random_range(p.len_min..=p.len_max);
            // This step is the first of the pause.
            self.pause_left = len - 1;
            if self.pause_left == 0 {
                self.until_pause = self.draw_gap();
            }
            return true;
        }
        false
    }

    /// Whether a change from the last acted stage to `now` is held back this step.
    fn sticky(&mut self, now: Stage) -> bool {
        let Some(acted) = self.acted else {
            return false;
        };
        let decision = now.0 != acted.0 || now.1 == KitchenPhase::Close;
        if !self.cfg.sticky.enabled || now == acted || !decision {
            self.sticky_left = None;
            return false;
        }
        if self.sticky_left.map(|(_, held)| held) != Some(now) {
            let c = &self.cfg.sticky;
            // Both draws always happen, so the stream does not depend on the coin.
            let k = self.rng_sticky.random_range(c.k_min..=c.k_max);
            let k = if self.rng_sticky.random_bool(c.probability) {
                k
            } else {
                0
            };
            self.sticky_left = Some((k, now));
        }
        match &mut self.sticky_left {
            Some((left, _)) if *left > 0 => {
                *left -= 1;
                true
            }
            _ => false,
        }
    }

    /// The fingers `command` asks for (open for the return home).
    fn fingers_of(command: &Command) -> Fingers {
        match command {
            Command::Pose { fingers, .. } => *fingers,
            Command::Home => Fingers::Open,
        }
    }
}

impl Expert for NonMarkovianKitchenExpert {
    /// The action for the newest observation (see the module docs); an empty history or an
    /// observation that is not the Kitchen's yields zero velocity.
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let Some(obs) = obs_history.last() else {
            self.mode = KitchenMode::Fallback;
            return vec![0.0; 9];
        };
        let Ok(scene) = self.base.scene(obs) else {
            self.mode = KitchenMode::Fallback;
            return vec![0.0; 9];
        };
        let (now, command) = self.base.decide(&scene);
        if self.sticky(now) {
            self.mode = KitchenMode::Sticky;
            return self.base.controller.hold(&scene, self.fingers);
        }
        if self.pausing() {
            self.mode = KitchenMode::Pause;
            let fingers = Self::fingers_of(&command);
            return self.base.controller.hold(&scene, fingers);
        }
        self.mode = KitchenMode::Fsm;
        self.base.record(now);
        self.acted = Some(now);
        self.fingers = Self::fingers_of(&command);
        self.base.execute(&scene, command)
    }

    /// False when the episode re-entered a phase it had left (as the Markovian expert).
    fn keep_episode(&self) -> bool {
        self.base.keep_episode()
    }

    /// The stage the expert last acted in ([`super::stage_label`]), with what the last step
    /// did when it was not the state machine's command (`"Kettle/Lift (sticky)"`).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        obs_history.last()?;
        if self.mode == KitchenMode::Fallback {
            return None;
        }
        let state = self
            .acted
            .map_or_else(|| "start".to_string(), super::stage_label);
        Some(crate::expert::with_mode(
            state,
            &self.mode,
            self.mode == KitchenMode::Fsm,
        ))
    }

    /// Clears the phase record and draws the episode's latent streams from `seed`.
    fn reset(&mut self, seed: u64) {
        self.base.reset(seed);
        self.rng_sticky = latent_rng(seed, STREAM_STICKY);
        self.rng_pause = latent_rng(seed, STREAM_PAUSE);
        self.acted = None;
        self.fingers = Fingers::Open;
        self.sticky_left = None;
        self.pause_left = 0;
        self.until_pause = if self.cfg.pauses.enabled {
            self.draw_gap()
        } else {
            0
        };
        self.mode = KitchenMode::Fsm;
    }
}

/// Why a [`NonMarkovianKitchenExpert`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum KitchenExpertError {
    /// The injections are invalid.
    #[error(transparent)]
    Config(#[from] NonMarkovianConfigError),
    /// The model is not the Kitchen's.
    #[error("kitchen model: {0}")]
    Model(#[from] mj::Error),
}
