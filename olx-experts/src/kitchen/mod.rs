//! The Markovian Kitchen expert: per-subtask state machines chained by returning home (the
//! authors' `experts/` for Franka Kitchen), recomputed from the newest observation.
//!
//! **Which subtask.** The observation's stage (`privileged[layout::STAGE]`, the env's oracle
//! label) names the plan's current subtask; the env advances it only when that subtask is done
//! and the arm is home, so the expert needs no memory of the chain. With the plan through, the
//! expert holds the arm home.
//!
//! **What to do.** The subtask's state machine ([`fsm`]) picks a phase from the true state in
//! the observation (`privileged[layout::QPOS]`, `privileged[layout::QVEL]`: the original
//! expert also reads the simulator's state, while the recorded observation is the noisy one)
//! and a command, an end-effector target or the joint-space return home, which the
//! controllers ([`control`]) turn into the env's 9-D action.
//!
//! **Differences from the authors' expert** (their numbers where the scene allows): the light
//! lever is pushed between the open fingers rather than grasped; the slide and hinge approaches
//! avoid an open hinge door (slide: under its pre-grasp point first); the door pulls yaw the
//! tool with the door (hinge: 1.1 rad behind it, microwave 0.15 rad ahead, so the handle
//! presses into a pad); the microwave and the slide go home straight from the release; the kettle is
//! grasped by its left post mid-height with the tool yawed −0.4 rad and carried at 1.72 m;
//! the authors' "approach only while" gates are replaced by the finish hysteresis (a joint that
//! springs back after the release does not call the grasp back); the arm's velocity commands
//! are doubled to make up for the servos' lag ([`control::SERVO_LAG_GAIN`]) and scaled
//! together rather than clipped per joint, the door pulls are capped (microwave target within
//! 4 cm of the tool; the hinge's within 6 cm, its orientation within 0.15 rad) so the faster
//! arm does not tear the handle out of the grip; free-space moves run at up to 0.8 m/s, the
//! knobs turn at up to 2 rad/s, the manipulations stop 0.1–0.2 past the env's done test
//! rather than at the authors' thresholds, and the retreat aims past its depth so that the
//! first step home does not call it back. The differential IK is
//! olx-core's [`olx_core::control::DiffIk`]: the authors' damped least squares (damping 0.1)
//! whenever it respects the joint limits, a Clarabel QP otherwise.
//!
//! **Markovian.** [`Expert::act`] is a function of the newest observation alone (a forward
//! pass of the model at its state; no noise, no stored state), so a fresh expert given that
//! frame acts identically (tested). The expert also *records* the phases it passes through,
//! which does not influence its actions: [`KitchenExpert::oscillated`] tells whether a
//! subtask re-entered a phase it had left (the authors discard such demos).
//!
//! **Non-Markovian.** [`NonMarkovianKitchenExpert`] ([`non_markovian`]) follows the same plan
//! with the same machines plus sticky decisions and idle pauses; the policy trained on its
//! demos is not given the plan (the analogue of the original's human data).

pub mod control;
pub mod fsm;
pub mod non_markovian;
pub mod scene;

pub use control::{Controller, Fingers};
pub use fsm::{Command, KitchenPhase};
pub use non_markovian::{
    KitchenExpertError, KitchenMode, NonMarkovianKitchenConfig, NonMarkovianKitchenExpert,
};
pub use scene::{Scene, SceneReader};

use crate::expert::Expert;
use olx_core::env::Observation;
use olx_core::mj::{self, Model};
use olx_tasks::kitchen::Subtask;
use std::sync::Arc;

/// The Markovian Kitchen expert (see the module docs).
#[derive(Debug)]
pub struct KitchenExpert {
    reader: SceneReader,
    controller: Controller,
    last: Option<(Option<Subtask>, KitchenPhase)>,
    visited: Vec<(Option<Subtask>, KitchenPhase)>,
    oscillated: bool,
}

impl KitchenExpert {
    /// An expert for the Kitchen `model` (the env's, from `olx_tasks::kitchen::load_model`).
    /// Errors with [`mj::Error`] when the model lacks the Kitchen's sites.
    pub fn new(model: &Arc<Model>) -> Result<Self, mj::Error> {
        Ok(Self {
            reader: SceneReader::new(model)?,
            controller: Controller::default(),
            last: None,
            visited: Vec::new(),
            oscillated: false,
        })
    }

    /// The scene of an observation. Errors as [`SceneReader::read`].
    pub fn scene(&mut self, obs: &Observation) -> Result<Scene, mj::Error> {
        self.reader.read(obs)
    }

    /// The current subtask (`None` once the plan is through), its phase in `scene` and the
    /// phase's command: one evaluation of the subtask's state machine.
    pub fn decide(&self, scene: &Scene) -> ((Option<Subtask>, KitchenPhase), Command) {
        match scene.stage {
            Some(task) => {
                let (phase, command) = fsm::command(task, scene);
                ((Some(task), phase), command)
            }
            None => ((None, KitchenPhase::Home), Command::Home),
        }
    }

    /// The current subtask (`None` once the plan is through) and its phase in `scene`.
    pub fn phase(&self, scene: &Scene) -> (Option<Subtask>, KitchenPhase) {
        self.decide(scene).0
    }

    /// The action for `scene` (pure: no bookkeeping).
    pub fn action(&self, scene: &Scene) -> Vec<f64> {
        self.execute(scene, self.decide(scene).1)
    }

    /// The action that carries out `command` in `scene`.
    pub fn execute(&self, scene: &Scene, command: Command) -> Vec<f64> {
        match command {
            Command::Pose {
                pos,
                rot,
                fingers,
                speed,
            } => self.controller.cartesian(scene, pos, &rot, fingers, speed),
            Command::Home => self.controller.home(scene),
        }
    }

    /// Whether, since the last [`Expert::reset`], a subtask re-entered a phase it had left.
    pub fn oscillated(&self) -> bool {
        self.oscillated
    }

    /// The (subtask, phase) pairs in the order they were first entered this episode.
    pub fn visited(&self) -> &[(Option<Subtask>, KitchenPhase)] {
        &self.visited
    }

    fn record(&mut self, now: (Option<Subtask>, KitchenPhase)) {
        if self.last != Some(now) {
            if self.visited.contains(&now) {
                self.oscillated = true;
            } else {
                self.visited.push(now);
            }
            self.last = Some(now);
        }
    }
}

impl Expert for KitchenExpert {
    /// The action for the newest observation; an empty history or an observation that is not
    /// the Kitchen's yields zero velocity (hold).
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        let Some(obs) = obs_history.last() else {
            return vec![0.0; 9];
        };
        let Ok(scene) = self.reader.read(obs) else {
            return vec![0.0; 9];
        };
        let (now, command) = self.decide(&scene);
        self.record(now);
        self.execute(&scene, command)
    }

    /// Clears the phase record (the expert is deterministic: `seed` is unused).
    /// False when the episode re-entered a phase it had left ([`KitchenExpert::oscillated`]):
    /// the originals discard such demos.
    fn keep_episode(&self) -> bool {
        !self.oscillated
    }

    fn reset(&mut self, _seed: u64) {
        self.last = None;
        self.visited.clear();
        self.oscillated = false;
    }

    /// The subtask and phase of the last step ([`stage_label`]: `"Kettle/Grasp"`, `"Home"`
    /// once the plan is through).
    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        obs_history.last()?;
        self.last.map(stage_label)
    }
}

/// A (subtask, phase) pair as a label: `"Microwave/Pull"`, or the phase alone (`"Home"`)
/// once the plan is through.
pub fn stage_label((task, phase): (Option<Subtask>, KitchenPhase)) -> String {
    match task {
        Some(t) => format!("{t:?}/{phase:?}"),
        None => format!("{phase:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use olx_tasks::kitchen::load_model;

    #[test]
    fn re_entering_a_left_phase_is_flagged() {
        let mut e = KitchenExpert::new(&load_model().unwrap()).unwrap();
        let light = Some(Subtask::Light);
        for p in [
            KitchenPhase::PreGrasp,
            KitchenPhase::PreGrasp,
            KitchenPhase::Grasp,
            KitchenPhase::Manipulate,
        ] {
            e.record((light, p));
        }
        // The next subtask may use the same phases.
        e.record((Some(Subtask::Slide), KitchenPhase::PreGrasp));
        assert!(!e.oscillated());
        e.record((Some(Subtask::Slide), KitchenPhase::Grasp));
        e.record((Some(Subtask::Slide), KitchenPhase::PreGrasp));
        assert!(e.oscillated());
        assert_eq!(e.visited().len(), 5);
        e.reset(0);
        assert!(!e.oscillated() && e.visited().is_empty());
    }
}
