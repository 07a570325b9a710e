//! The tasks and experts that configs and the `olx` CLI name, and what each task feeds a
//! policy.
//!
//! A [`TaskName`] (`"pusht-m"`, `"pusht-d"` in TOML) gives the environment, the dataset keys
//! demos are written under ([`TaskName::obs_keys`]) and the matching [`PolicyInputs`], so that
//! the features a policy is trained on and the features it is evaluated on come from one
//! definition. An [`ExpertName`] (`"markovian"`, `"non_markovian"`) gives the scripted expert.
//!
//! ```
//! use olx::catalog::{ExpertName, TaskName};
//! use olx::core::env::Env;
//!
//! let task: TaskName = "pusht-m".parse()?;
//! let mut env = task.make_env()?;
//! let obs = env.reset(3)?;
//! let keys = task.obs_keys();
//! assert_eq!(keys[0].name, "agent_pos");
//! assert_eq!(keys.iter().map(|k| k.dim).sum::<usize>(), task.policy_inputs().low_dim_width(&obs));
//! let _expert = ExpertName::Markovian.make(task);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::eval::{ObsField, PolicyInputs};
use olx_core::env::{EnvError, Observation};
use olx_core::mj::Model;
use olx_experts::pusht::non_markovian::NonMarkovianConfigError;
use olx_experts::pusht::{MarkovianPushExpert, NonMarkovianConfig, NonMarkovianPushExpert};
use olx_experts::Expert;
use olx_tasks::pusht::{self, ImageObsConfig, PushT, PushTConfig, Variant};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use std::sync::{Arc, OnceLock};

/// A benchmark task known by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum TaskName {
    /// Push-T, ManiSkill-like: delta xy actions, overlap success, 200 steps.
    #[serde(rename = "pusht-m")]
    PushTM,
    /// Push-T, Drake-like: absolute xy actions, pose + return success, 75 s.
    #[serde(rename = "pusht-d")]
    PushTD,
}

/// Every task name, in the order `--help` lists them.
pub const TASKS: [TaskName; 2] = [TaskName::PushTM, TaskName::PushTD];

/// The environment type of the tasks (all Push-T variants today).
pub type TaskEnv = PushT;

/// A low-dim dataset key and the observation field it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObsKey {
    /// Key in the Zarr store (`data/<name>`).
    pub name: &'static str,
    /// The observation field, encoded as [`ObsField::write`] does.
    pub field: ObsField,
    /// Values per step.
    pub dim: usize,
}

/// Why a name could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {kind} `{name}` (known: {known})")]
pub struct UnknownName {
    /// `"task"` or `"expert"`.
    pub kind: &'static str,
    /// The name given.
    pub name: String,
    /// The names that exist, comma-separated.
    pub known: String,
}

impl TaskName {
    /// The name used in configs (`"pusht-m"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::PushTM => "pusht-m",
            Self::PushTD => "pusht-d",
        }
    }

    /// The Push-T variant of this task.
    pub fn variant(self) -> Variant {
        match self {
            Self::PushTM => Variant::M,
            Self::PushTD => Variant::D,
        }
    }

    /// The task's default configuration.
    pub fn config(self) -> PushTConfig {
        PushTConfig::of(self.variant())
    }

    /// A fresh environment of this task. All environments of the process share one compiled
    /// model. Errors with [`EnvError::Physics`] if the model does not load.
    pub fn make_env(self) -> Result<TaskEnv, EnvError> {
        self.make_env_with_images(None)
    }

    /// [`TaskName::make_env`] with camera images in every observation (`None`: state only).
    /// Errors also for an unknown camera or size, or without the `render` feature.
    pub fn make_env_with_images(self, images: Option<ImageObsConfig>) -> Result<TaskEnv, EnvError> {
        static MODEL: OnceLock<Result<Arc<Model>, olx_core::mj::Error>> = OnceLock::new();
        let model = MODEL.get_or_init(pusht::load_model).clone()?;
        let mut config = self.config();
        config.images = images;
        PushT::with_model(config, model)
    }

    /// The low-dim keys demos are stored under, in the order the policy concatenates them:
    /// `agent_pos` (pusher x, y, yaw; 3) and `tee_pose` (T x, y, cos yaw, sin yaw; 4).
    pub fn obs_keys(self) -> Vec<ObsKey> {
        vec![
            ObsKey {
                name: "agent_pos",
                field: ObsField::Proprio,
                dim: 3,
            },
            ObsKey {
                name: "tee_pose",
                field: ObsField::PrivilegedPlanar,
                dim: 4,
            },
        ]
    }

    /// The dataset key of the actions (`"action"`).
    pub fn action_key(self) -> &'static str {
        "action"
    }

    /// Action width (2: x, y).
    pub fn action_dim(self) -> usize {
        2
    }

    /// What a low-dim policy of this task reads: the fields of [`TaskName::obs_keys`], in order.
    pub fn policy_inputs(self) -> PolicyInputs {
        PolicyInputs {
            low_dim: self.obs_keys().iter().map(|k| k.field).collect(),
            extra: Vec::new(),
            images: false,
        }
    }
}

impl PolicyInputs {
    /// Width of the low-dim vector these inputs build from `obs`.
    pub fn low_dim_width(&self, obs: &Observation) -> usize {
        self.low_dim.iter().map(|f| f.values(obs).len()).sum()
    }
}

impl fmt::Display for TaskName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for TaskName {
    type Err = UnknownName;
    fn from_str(s: &str) -> Result<Self, UnknownName> {
        TASKS
            .into_iter()
            .find(|t| t.as_str() == s)
            .ok_or_else(|| UnknownName {
                kind: "task",
                name: s.to_string(),
                known: TASKS.map(TaskName::as_str).join(", "),
            })
    }
}

/// A scripted expert known by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExpertName {
    /// The deterministic, Markovian planner of the task.
    Markovian,
    /// The Markovian planner with injected hidden state (latent plan, sticky transitions,
    /// latent-count alignment maneuvers, idle pauses; see
    /// [`olx_experts::pusht::NonMarkovianConfig`]).
    NonMarkovian,
}

/// Every expert name.
pub const EXPERTS: [ExpertName; 2] = [ExpertName::Markovian, ExpertName::NonMarkovian];

impl ExpertName {
    /// The name used in configs (`"markovian"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Markovian => "markovian",
            Self::NonMarkovian => "non_markovian",
        }
    }

    /// A fresh expert for `task` with the default injections.
    pub fn make(self, task: TaskName) -> TaskExpert {
        self.make_with(task, &NonMarkovianConfig::default())
            .expect("the default non-Markovian injections are valid (tested)")
    }

    /// A fresh expert for `task`; `non_markovian` configures the injections of
    /// [`ExpertName::NonMarkovian`] (ignored by the others). Errors when it is invalid.
    pub fn make_with(
        self,
        task: TaskName,
        non_markovian: &NonMarkovianConfig,
    ) -> Result<TaskExpert, NonMarkovianConfigError> {
        Ok(match self {
            Self::Markovian => {
                TaskExpert::Markovian(Box::new(MarkovianPushExpert::new(task.config())))
            }
            Self::NonMarkovian => TaskExpert::NonMarkovian(Box::new(NonMarkovianPushExpert::new(
                task.config(),
                non_markovian.clone(),
            )?)),
        })
    }
}

impl fmt::Display for ExpertName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ExpertName {
    type Err = UnknownName;
    fn from_str(s: &str) -> Result<Self, UnknownName> {
        EXPERTS
            .into_iter()
            .find(|t| t.as_str() == s)
            .ok_or_else(|| UnknownName {
                kind: "expert",
                name: s.to_string(),
                known: EXPERTS.map(ExpertName::as_str).join(", "),
            })
    }
}

/// One of the scripted experts (a concrete type, so demo generation stays generic).
#[derive(Debug, Clone)]
pub enum TaskExpert {
    /// See [`ExpertName::Markovian`].
    Markovian(Box<MarkovianPushExpert>),
    /// See [`ExpertName::NonMarkovian`].
    NonMarkovian(Box<NonMarkovianPushExpert>),
}

impl TaskExpert {
    /// The expert's configuration as JSON, for the per-episode dataset metadata (the
    /// injections of a non-Markovian expert; `{}` for a Markovian one).
    pub fn config_json(&self) -> serde_json::Value {
        match self {
            Self::Markovian(_) => serde_json::json!({}),
            Self::NonMarkovian(e) => serde_json::to_value(e.config()).unwrap_or_default(),
        }
    }
}

impl Expert for TaskExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        match self {
            Self::Markovian(e) => e.act(obs_history),
            Self::NonMarkovian(e) => e.act(obs_history),
        }
    }

    fn reset(&mut self, seed: u64) {
        match self {
            Self::Markovian(e) => e.reset(seed),
            Self::NonMarkovian(e) => e.reset(seed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_list_the_known_ones() {
        for t in TASKS {
            assert_eq!(t.as_str().parse::<TaskName>().unwrap(), t);
            let toml = format!("t = \"{t}\"");
            #[derive(Deserialize)]
            struct W {
                t: TaskName,
            }
            assert_eq!(toml::from_str::<W>(&toml).unwrap().t, t);
        }
        let e = "pusht-x".parse::<TaskName>().unwrap_err();
        assert!(e.to_string().contains("pusht-m, pusht-d"), "{e}");
        let e = "greedy".parse::<ExpertName>().unwrap_err();
        assert!(e.to_string().contains("markovian"), "{e}");
    }

    #[test]
    fn every_expert_builds_with_its_defaults_and_records_its_settings() {
        for t in TASKS {
            for e in EXPERTS {
                let x = e.make_with(t, &NonMarkovianConfig::default()).unwrap();
                let json = x.config_json();
                match e {
                    ExpertName::Markovian => assert_eq!(json, serde_json::json!({})),
                    ExpertName::NonMarkovian => assert!(json.get("sticky").is_some(), "{json}"),
                }
            }
        }
        let mut bad = NonMarkovianConfig::default();
        bad.latent_plan.contact_sigma = -1.0;
        assert!(ExpertName::NonMarkovian
            .make_with(TaskName::PushTM, &bad)
            .is_err());
    }

    #[test]
    fn obs_keys_match_the_policy_inputs() {
        let obs = Observation {
            proprio: vec![0.1, 0.2, 0.0],
            privileged: vec![0.3, -0.1, std::f64::consts::FRAC_PI_2],
            images: Vec::new(),
        };
        for t in TASKS {
            let keys = t.obs_keys();
            let inputs = t.policy_inputs();
            let feats = inputs.env_obs(&obs).low_dim.unwrap();
            assert_eq!(feats.len(), keys.iter().map(|k| k.dim).sum::<usize>());
            // The planar encoding: (x, y, cos, sin).
            assert!((feats[5] - 0.0).abs() < 1e-6 && (feats[6] - 1.0).abs() < 1e-6);
        }
    }
}
