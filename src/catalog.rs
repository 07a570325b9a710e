//! The tasks and experts that configs and the `olx` CLI name, and what each task feeds a
//! policy.
//!
//! A [`TaskName`] (`"pusht-m"`, `"pusht-d"`, `"gear-insertion"`, `"furniture-one-leg"`,
//! `"kitchen"` in TOML) gives the
//! environment ([`TaskEnv`]), the dataset keys demos are written under
//! ([`TaskName::obs_keys`]) and the matching [`PolicyInputs`], so that the features a policy
//! is trained on and the features it is evaluated on come from one definition. An
//! [`ExpertName`] (`"markovian"`, `"non_markovian"`) gives the task's scripted expert; the
//! non-Markovian expert's injections come from a config's `[non_markovian]` table
//! ([`Injections`]), read as the chosen task's own injection config. `"ppo"` names Push-T's
//! trained reinforcement-learning expert, loaded from its agent's folder
//! ([`TaskExpert::ppo`]).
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
//!
//! let gear: TaskName = "gear-insertion".parse()?;
//! assert_eq!((gear.action_dim(), gear.make_env()?.spec().control_hz.round()), (7, 30.0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::eval::{ObsField, PolicyInputs};
use crate::ppo_expert::{PpoExpert, PpoJobError};
use olx_core::env::{Env, EnvError, EnvSpec, EnvState, Observation, Step};
use olx_core::mj::Model;
use olx_experts::baggie::{
    BaggieExpert, BaggieExpertConfig, BaggieInjections, NonMarkovianBaggieExpert,
};
use olx_experts::furniture::non_markovian::NonMarkovianOneLegConfig;
use olx_experts::furniture::{MarkovianOneLegExpert, NonMarkovianOneLegExpert};
use olx_experts::gear::non_markovian::NonMarkovianGearConfig;
use olx_experts::gear::{MarkovianGearExpert, NonMarkovianGearExpert};
use olx_experts::kitchen::{
    KitchenExpert, KitchenExpertError, NonMarkovianKitchenConfig, NonMarkovianKitchenExpert,
};
use olx_experts::pill::{NonMarkovianPillExpert, PillExpert, PillExpertConfig, PillInjections};
use olx_experts::pusht::non_markovian::NonMarkovianConfigError;
use olx_experts::pusht::{MarkovianPushExpert, NonMarkovianConfig, NonMarkovianPushExpert};
use olx_experts::Expert;
use olx_tasks::arx5::baggie::{self, BaggieConfig, SlipIntoBaggie};
use olx_tasks::arx5::pill::{self, PillDispenseConfig, SinglePillDispense};
use olx_tasks::furniture::{self, FurnitureOneLeg, OneLegConfig};
use olx_tasks::gear::{self, GearConfig, GearInsertion};
use olx_tasks::kitchen::{self, layout, Kitchen, KitchenConfig};
use olx_tasks::pusht::{self, ImageObsConfig, PushT, PushTConfig, Variant};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;
use std::str::FromStr;
use std::sync::{Arc, OnceLock};

/// A benchmark task known by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum TaskName {
    /// Push-T, ManiSkill-like: delta xy actions, overlap success, 200 steps.
    #[serde(rename = "pusht-m")]
    PushTM,
    /// Push-T, Drake-like: absolute xy actions, pose + return success, 75 s.
    #[serde(rename = "pusht-d")]
    PushTD,
    /// GearInsertion (IsaacLab-like): a Panda slides the large gear onto its shaft; 7-D
    /// delta-pose + gripper actions at 30 Hz, OSC in the loop, 400 steps.
    #[serde(rename = "gear-insertion")]
    GearInsertion,
    /// FurnitureSimOneLeg (FurnitureBench-like): a Panda pushes the table top into its
    /// fixture, inserts the leg and screws it in; 10-D delta-pose (rot6d) + gripper actions,
    /// 0.05 s steps, OSC in the loop, 700 steps (900 for non-Markovian demos).
    #[serde(rename = "furniture-one-leg")]
    FurnitureOneLeg,
    /// Franka Kitchen (relay-policy-learning-like): ≥ 4 of 7 subtasks in 280 steps; 9-D
    /// joint-velocity actions at 12.5 Hz; the episode's 4-subtask plan is a policy input.
    #[serde(rename = "kitchen")]
    Kitchen,
    /// SinglePillDispense (the paper's ARX-5 hardware task, simulated): tip exactly one pill
    /// from the bottle into the cap and right the bottle within 300 steps of 0.1 s; 14-D
    /// bimanual delta-pose + gripper actions through the 125 Hz IK stack.
    #[serde(rename = "single-pill-dispense")]
    SinglePillDispense,
    /// SlipIntoBaggie (the paper's other ARX-5 hardware task, simulated): slide a paper slip
    /// (a composite cloth) fully into a baggie barely wider than it without creasing it,
    /// within 1200 steps of 0.1 s; 14-D bimanual delta-pose + gripper actions.
    #[serde(rename = "slip-into-baggie")]
    SlipIntoBaggie,
}

/// Every task name, in the order `--help` lists them.
pub const TASKS: [TaskName; 7] = [
    TaskName::PushTM,
    TaskName::PushTD,
    TaskName::GearInsertion,
    TaskName::FurnitureOneLeg,
    TaskName::Kitchen,
    TaskName::SinglePillDispense,
    TaskName::SlipIntoBaggie,
];

/// The environment of a task: one of the scene types, behind one [`Env`] implementation.
#[derive(Debug)]
pub enum TaskEnv {
    /// A Push-T variant.
    PushT(Box<PushT>),
    /// GearInsertion.
    Gear(Box<GearInsertion>),
    /// FurnitureSimOneLeg.
    Furniture(Box<FurnitureOneLeg>),
    /// Franka Kitchen.
    Kitchen(Box<Kitchen>),
    /// SinglePillDispense.
    Pill(Box<SinglePillDispense>),
    /// SlipIntoBaggie.
    Baggie(Box<SlipIntoBaggie>),
}

impl TaskEnv {
    /// The Push-T env, if this is one.
    pub fn as_pusht(&self) -> Option<&PushT> {
        match self {
            Self::PushT(e) => Some(e.as_ref()),
            _ => None,
        }
    }

    /// The GearInsertion env, if this is one.
    pub fn as_gear(&self) -> Option<&GearInsertion> {
        match self {
            Self::Gear(e) => Some(e.as_ref()),
            _ => None,
        }
    }

    /// The Kitchen env, if this is one.
    pub fn as_kitchen(&self) -> Option<&Kitchen> {
        match self {
            Self::Kitchen(e) => Some(e.as_ref()),
            _ => None,
        }
    }

    /// The FurnitureSimOneLeg env, if this is one.
    pub fn as_furniture(&self) -> Option<&FurnitureOneLeg> {
        match self {
            Self::Furniture(e) => Some(e.as_ref()),
            _ => None,
        }
    }

    /// The simulation of whichever scene this is (read-only), e.g. to render it.
    pub fn data(&self) -> &olx_core::mj::Data {
        match self {
            Self::PushT(e) => e.data(),
            Self::Gear(e) => e.data(),
            Self::Furniture(e) => e.data(),
            Self::Kitchen(e) => e.data(),
            Self::Pill(e) => e.data(),
            Self::Baggie(e) => e.data(),
        }
    }

    fn env(&self) -> &dyn Env {
        match self {
            Self::PushT(e) => e.as_ref(),
            Self::Gear(e) => e.as_ref(),
            Self::Furniture(e) => e.as_ref(),
            Self::Kitchen(e) => e.as_ref(),
            Self::Pill(e) => e.as_ref(),
            Self::Baggie(e) => e.as_ref(),
        }
    }

    fn env_mut(&mut self) -> &mut dyn Env {
        match self {
            Self::PushT(e) => e.as_mut(),
            Self::Gear(e) => e.as_mut(),
            Self::Furniture(e) => e.as_mut(),
            Self::Kitchen(e) => e.as_mut(),
            Self::Pill(e) => e.as_mut(),
            Self::Baggie(e) => e.as_mut(),
        }
    }
}

impl Env for TaskEnv {
    fn spec(&self) -> &EnvSpec {
        self.env().spec()
    }
    fn reset(&mut self, seed: u64) -> Result<Observation, EnvError> {
        self.env_mut().reset(seed)
    }
    fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        self.env_mut().step(action)
    }
    fn observation(&self) -> Result<Observation, EnvError> {
        self.env().observation()
    }
    fn snapshot(&self) -> Result<EnvState, EnvError> {
        self.env().snapshot()
    }
    fn restore(&mut self, state: &EnvState) -> Result<Observation, EnvError> {
        self.env_mut().restore(state)
    }
    fn subtasks_done(&self) -> Option<usize> {
        self.env().subtasks_done()
    }
}

/// A low-dim dataset key and the observation field it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObsKey {
    /// Key in the Zarr store (`data/<name>`).
    pub name: &'static str,
    /// The observation field, encoded as [`ObsField::write`] does.
    pub field: ObsField,
    /// Values per step.
    pub dim: usize,
    /// Whether a policy reads it unless told otherwise ([`TaskName::policy_keys`]); the keys
    /// that are not read by default are stored for ablations (e.g. FurnitureSimOneLeg's
    /// `robot_pose`, its robot state without the velocities).
    pub default: bool,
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
            Self::GearInsertion => "gear-insertion",
            Self::FurnitureOneLeg => "furniture-one-leg",
            Self::Kitchen => "kitchen",
            Self::SinglePillDispense => "single-pill-dispense",
            Self::SlipIntoBaggie => "slip-into-baggie",
        }
    }

    /// The name plots and tables show (`"Push-T (M)"`, `"Push-T (D)"`, `"GearInsertion"`,
    /// `"FurnitureSimOneLeg"`, `"Kitchen"`).
    pub fn title(self) -> &'static str {
        match self {
            Self::PushTM => "Push-T (M)",
            Self::PushTD => "Push-T (D)",
            Self::GearInsertion => "GearInsertion",
            Self::FurnitureOneLeg => "FurnitureSimOneLeg",
            Self::Kitchen => "Kitchen",
            Self::SinglePillDispense => "SinglePillDispense",
            Self::SlipIntoBaggie => "SlipIntoBaggie",
        }
    }

    /// The Push-T variant of this task (`None` for the other scenes).
    pub fn variant(self) -> Option<Variant> {
        match self {
            Self::PushTM => Some(Variant::M),
            Self::PushTD => Some(Variant::D),
            Self::GearInsertion
            | Self::FurnitureOneLeg
            | Self::Kitchen
            | Self::SinglePillDispense
            | Self::SlipIntoBaggie => None,
        }
    }

    /// The Push-T configuration of this task (`None` for the other scenes).
    pub fn pusht_config(self) -> Option<PushTConfig> {
        self.variant().map(PushTConfig::of)
    }

    /// The camera rollout videos show by default (`"overhead"` for Push-T, `"front"` for the
    /// Panda scenes, `"scene_cam"` for Kitchen).
    pub fn video_camera(self) -> &'static str {
        match self {
            Self::PushTM | Self::PushTD => "overhead",
            Self::GearInsertion | Self::FurnitureOneLeg => "front",
            Self::Kitchen => "scene_cam",
            Self::SinglePillDispense | Self::SlipIntoBaggie => "overhead",
        }
    }

    /// The task's end effectors: the pusher (Push-T), the Panda's `tcp` site, Kitchen's
    /// `end_effector` site, both ARX-5 tools (left first).
    pub fn end_effector_names(self) -> &'static [&'static str] {
        match self {
            Self::PushTM | Self::PushTD => &["pusher"],
            Self::GearInsertion | Self::FurnitureOneLeg => &["tcp"],
            Self::Kitchen => &["end_effector"],
            Self::SinglePillDispense | Self::SlipIntoBaggie => &["left_tool", "right_tool"],
        }
    }

    /// The world positions (m) of [`TaskName::end_effector_names`] in `obs`'s `proprio`, in
    /// that order: the pusher's `(x, y)` at height 0, the Panda's `proprio[0..3]`, each
    /// ARX-5 arm's first three of its eight values. Empty when `proprio` is too short, and
    /// for Kitchen, whose `proprio` holds joint angles (its tool position needs the model's
    /// forward kinematics: [`crate::rollout_log::EndEffectorReader`]).
    pub fn end_effectors(self, obs: &Observation) -> Vec<[f64; 3]> {
        let p = &obs.proprio;
        let at = |i: usize| p.get(i..i + 3).map(|v| [v[0], v[1], v[2]]);
        let found: Option<Vec<[f64; 3]>> = match self {
            Self::PushTM | Self::PushTD => p.get(0..2).map(|v| vec![[v[0], v[1], 0.0]]),
            Self::GearInsertion | Self::FurnitureOneLeg => at(0).map(|v| vec![v]),
            Self::Kitchen => Some(Vec::new()),
            Self::SinglePillDispense | Self::SlipIntoBaggie => {
                at(0).zip(at(8)).map(|(l, r)| vec![l, r])
            }
        };
        found.unwrap_or_default()
    }

    /// The time limit of `expert`'s demos when it differs from the task's own (`None`): 900
    /// steps for the non-Markovian FurnitureSimOneLeg expert, FurnitureBench's cap for that
    /// data (its episodes are longer; evaluation keeps the task's 700), and 800 for Kitchen
    /// demos, the originals' 200 steps per subtask of a 4-subtask chain (evaluation keeps the
    /// paper's 280).
    pub fn demo_max_steps(self, expert: ExpertName) -> Option<usize> {
        match (self, expert) {
            (Self::FurnitureOneLeg, ExpertName::NonMarkovian) => Some(900),
            (Self::Kitchen, _) => Some(800),
            _ => None,
        }
    }

    /// A fresh environment of this task. All environments of a scene share one compiled
    /// model. Errors with [`EnvError::Physics`] if the model does not load.
    pub fn make_env(self) -> Result<TaskEnv, EnvError> {
        self.make_env_with_images(None)
    }

    /// [`TaskName::make_env`] with camera images in every observation (`None`: state only).
    /// Errors also for an unknown camera or size, or without the `render` feature.
    pub fn make_env_with_images(self, images: Option<ImageObsConfig>) -> Result<TaskEnv, EnvError> {
        self.make_env_with(images, None)
    }

    /// A fresh environment with camera images (`None`: state only) and a time limit in
    /// control steps (`None`: the task's). Errors as [`TaskName::make_env_with_images`], and
    /// for a zero time limit.
    pub fn make_env_with(
        self,
        images: Option<ImageObsConfig>,
        max_steps: Option<usize>,
    ) -> Result<TaskEnv, EnvError> {
        type Shared = OnceLock<Result<Arc<Model>, olx_core::mj::Error>>;
        match self {
            Self::PushTM | Self::PushTD => {
                static MODEL: Shared = OnceLock::new();
                let model = MODEL.get_or_init(pusht::load_model).clone()?;
                let mut config = self.pusht_config().expect("a Push-T task");
                config.images = images;
                config.max_steps = max_steps.unwrap_or(config.max_steps);
                Ok(TaskEnv::PushT(Box::new(PushT::with_model(config, model)?)))
            }
            Self::GearInsertion => {
                static MODEL: Shared = OnceLock::new();
                let model = MODEL.get_or_init(gear::load_model).clone()?;
                let default = GearConfig::default();
                let config = GearConfig {
                    images,
                    max_steps: max_steps.unwrap_or(default.max_steps),
                    ..default
                };
                let env = GearInsertion::with_model(config, model)?;
                Ok(TaskEnv::Gear(Box::new(env)))
            }
            Self::FurnitureOneLeg => {
                static MODEL: Shared = OnceLock::new();
                let model = MODEL.get_or_init(furniture::load_model).clone()?;
                let default = OneLegConfig::default();
                let config = OneLegConfig {
                    images,
                    max_steps: max_steps.unwrap_or(default.max_steps),
                    ..default
                };
                let env = FurnitureOneLeg::with_model(config, model)?;
                Ok(TaskEnv::Furniture(Box::new(env)))
            }
            Self::Kitchen => {
                let model = kitchen_model()?;
                let default = KitchenConfig::default();
                let config = KitchenConfig {
                    images,
                    max_steps: max_steps.unwrap_or(default.max_steps),
                    ..default
                };
                Ok(TaskEnv::Kitchen(Box::new(Kitchen::with_model(
                    config, model,
                )?)))
            }
            Self::SinglePillDispense => {
                static MODEL: Shared = OnceLock::new();
                let default = PillDispenseConfig::default();
                let model = MODEL
                    .get_or_init(|| pill::load_model(&default.scene))
                    .clone()?;
                let config = PillDispenseConfig {
                    images,
                    max_steps: max_steps.unwrap_or(default.max_steps),
                    ..default
                };
                Ok(TaskEnv::Pill(Box::new(SinglePillDispense::with_model(
                    config, model,
                )?)))
            }
            Self::SlipIntoBaggie => {
                static MODEL: Shared = OnceLock::new();
                let default = BaggieConfig::default();
                let model = MODEL
                    .get_or_init(|| baggie::load_model(&default.scene))
                    .clone()?;
                let config = BaggieConfig {
                    images,
                    max_steps: max_steps.unwrap_or(default.max_steps),
                    ..default
                };
                Ok(TaskEnv::Baggie(Box::new(SlipIntoBaggie::with_model(
                    config, model,
                )?)))
            }
        }
    }

    /// The low-dim keys demos are stored under, in the order the policy concatenates them.
    /// Push-T: `agent_pos` (pusher x, y, yaw; 3) and `tee_pose` (T x, y, cos yaw, sin yaw;
    /// 4). GearInsertion: `robot_state` (end-effector position, quaternion w-x-y-z, the two
    /// finger positions; 9) and `gear_state` (large gear position and quaternion, shaft foot,
    /// medium gear yaw; 11), the env's `proprio` and `privileged` vectors.
    /// FurnitureSimOneLeg: `robot_state` (FurnitureBench's 16-D: end-effector position, rot6d,
    /// linear and angular velocity, gripper width) and `parts_poses` (leg then table-top
    /// pose; 14), and, not read by default, `robot_pose` (`robot_state` without the two
    /// velocities; 10: the noise-injection experiment's velocity-free input). Kitchen: `agent_pos` (the noisy robot joint positions, 9), `object_state`
    /// (the noisy object joint positions, 21) and `subtask_sequence` (the plan one-hot, 4
    /// slots × 7 subtasks, 28). SinglePillDispense: `robot_state` (per arm the tool position,
    /// quaternion and gripper gap; 16) and `pill_state` (bottle tilt, pills dispensed, in the
    /// cap and in play, then each pill's position in the bottle frame; 4 + 3·24).
    /// SlipIntoBaggie: `robot_state` (as SinglePillDispense's; 16) and `slip_state` (the
    /// slip's largest bend, the fraction of it inside the baggie, then its 8 × 7 grid points
    /// in the baggie frame; 2 + 3·56).
    pub fn obs_keys(self) -> Vec<ObsKey> {
        let key = |name, field, dim| ObsKey {
            name,
            field,
            dim,
            default: true,
        };
        match self {
            Self::PushTM | Self::PushTD => vec![
                key("agent_pos", ObsField::Proprio, 3),
                key("tee_pose", ObsField::PrivilegedPlanar, 4),
            ],
            Self::GearInsertion => vec![
                key("robot_state", ObsField::Proprio, 9),
                key("gear_state", ObsField::Privileged, 11),
            ],
            Self::FurnitureOneLeg => vec![
                key("robot_state", ObsField::Proprio, 16),
                key("parts_poses", ObsField::Privileged, 14),
                ObsKey {
                    default: false,
                    ..key(
                        "robot_pose",
                        ObsField::ProprioWithout { start: 9, len: 6 },
                        10,
                    )
                },
            ],
            Self::Kitchen => {
                let slice = |r: std::ops::Range<usize>| ObsField::PrivilegedSlice {
                    start: r.start,
                    len: r.len(),
                };
                vec![
                    key("agent_pos", ObsField::Proprio, layout::ROBOT_DOF),
                    key(
                        "object_state",
                        slice(layout::OBJ_NOISY),
                        layout::OBJ_NOISY.len(),
                    ),
                    key("subtask_sequence", slice(layout::PLAN), layout::PLAN.len()),
                ]
            }
            Self::SinglePillDispense => {
                let pills = PillDispenseConfig::default().scene.pills;
                vec![
                    key("robot_state", ObsField::Proprio, 16),
                    key("pill_state", ObsField::Privileged, 4 + 3 * pills),
                ]
            }
            Self::SlipIntoBaggie => {
                let s = BaggieConfig::default().scene;
                vec![
                    key("robot_state", ObsField::Proprio, 16),
                    key("slip_state", ObsField::Privileged, 2 + 3 * s.rows * s.cols),
                ]
            }
        }
    }

    /// The dataset key of the actions (`"action"`).
    pub fn action_key(self) -> &'static str {
        "action"
    }

    /// Action width (Push-T 2: x, y; GearInsertion 7: delta pose and gripper;
    /// FurnitureSimOneLeg 10: delta position, rot6d, gripper; Kitchen 9: joint velocities).
    pub fn action_dim(self) -> usize {
        match self {
            Self::PushTM | Self::PushTD => 2,
            Self::GearInsertion => 7,
            Self::FurnitureOneLeg => 10,
            Self::Kitchen => 9,
            Self::SinglePillDispense | Self::SlipIntoBaggie => 14,
        }
    }

    /// What a low-dim policy of this task reads by default: the fields of the default keys of
    /// [`TaskName::obs_keys`], in order.
    pub fn policy_inputs(self) -> PolicyInputs {
        PolicyInputs {
            low_dim: self
                .obs_keys()
                .iter()
                .filter(|k| k.default)
                .map(|k| k.field)
                .collect(),
            extra: Vec::new(),
            images: false,
        }
    }

    /// The keys a policy trained on `expert`'s demos reads by default: the default keys of
    /// [`TaskName::obs_keys`], except that a Kitchen policy trained on the non-Markovian
    /// expert's demos does not see `subtask_sequence` (the expert follows a plan the policy
    /// cannot observe, as the robot cannot see the plan of the original human data).
    pub fn policy_keys(self, expert: ExpertName) -> Vec<ObsKey> {
        let mut keys = self.obs_keys();
        keys.retain(|k| k.default);
        if self == Self::Kitchen && expert == ExpertName::NonMarkovian {
            keys.retain(|k| k.name != "subtask_sequence");
        }
        keys
    }

    /// The low-dim inputs named `names`, in that order, each one of [`TaskName::obs_keys`].
    /// Errors with the first name that is not one of the task's keys.
    pub fn policy_inputs_of<S: AsRef<str>>(self, names: &[S]) -> Result<PolicyInputs, UnknownKey> {
        let keys = self.obs_keys();
        let low_dim = names
            .iter()
            .map(|n| {
                let n = n.as_ref();
                keys.iter()
                    .find(|k| k.name == n)
                    .map(|k| k.field)
                    .ok_or_else(|| UnknownKey {
                        task: self,
                        key: n.to_string(),
                        available: keys.iter().map(|k| k.name).collect(),
                    })
            })
            .collect::<Result<_, _>>()?;
        Ok(PolicyInputs {
            low_dim,
            extra: Vec::new(),
            images: false,
        })
    }
}

/// A low-dim key that is not one of the task's ([`TaskName::obs_keys`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{key}` is not an observation key of {task} (keys: {available:?})")]
pub struct UnknownKey {
    /// The task.
    pub task: TaskName,
    /// The key asked for.
    pub key: String,
    /// The task's keys.
    pub available: Vec<&'static str>,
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

/// An expert known by name: a scripted one, or Push-T's trained PPO agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExpertName {
    /// The task's deterministic, Markovian state machine or planner.
    Markovian,
    /// The Markovian expert with injected hidden state (latent plan, sticky transitions,
    /// latent-count alignment maneuvers, idle pauses; see
    /// [`olx_experts::pusht::NonMarkovianConfig`], [`NonMarkovianGearConfig`],
    /// [`NonMarkovianOneLegConfig`] and, for Kitchen, sticky transitions and pauses with the
    /// plan hidden from the policy, [`NonMarkovianKitchenConfig`]).
    NonMarkovian,
    /// Push-T's reinforcement-learning expert (Markovian): a PPO agent trained by `olx ppo`
    /// ([`crate::ppo_expert`]), loaded from its folder, so it is built by
    /// [`TaskExpert::ppo`] rather than [`ExpertName::make_with`].
    Ppo,
}

/// The scripted experts, which every task has (the default experts of experiment grids).
pub const EXPERTS: [ExpertName; 2] = [ExpertName::Markovian, ExpertName::NonMarkovian];

/// Every expert name a config may give.
const EXPERT_NAMES: [ExpertName; 3] = [
    ExpertName::Markovian,
    ExpertName::NonMarkovian,
    ExpertName::Ppo,
];

/// A config's `[non_markovian]` table: the injections of the non-Markovian expert of the
/// config's task, kept as written and read as that task's own config when the expert is
/// built ([`NonMarkovianConfig`] for Push-T, [`NonMarkovianGearConfig`] for
/// GearInsertion, [`NonMarkovianOneLegConfig`] for FurnitureSimOneLeg,
/// [`NonMarkovianKitchenConfig`] for Kitchen), so an unknown key is an error that names it.
/// Empty (the default): the expert's default injections.
///
/// ```
/// use olx::catalog::{ExpertName, Injections, TaskName};
///
/// let injections: Injections = toml::from_str("sticky = { enabled = false }")?;
/// let expert = ExpertName::NonMarkovian.make_with(TaskName::GearInsertion, &injections)?;
/// assert_eq!(expert.config_json()["sticky"]["enabled"], false);
/// let typo: Injections = toml::from_str("stiky = { enabled = false }")?;
/// let err = ExpertName::NonMarkovian.make_with(TaskName::PushTM, &typo).unwrap_err();
/// assert!(err.to_string().contains("stiky"), "{err}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Injections(pub toml::Table);

/// Why an expert could not be built from its settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExpertConfigError {
    /// The `[non_markovian]` table does not parse as the task's injection config.
    #[error("the {task} injections: {message}")]
    Parse {
        /// The task whose config was expected.
        task: TaskName,
        /// The parser's message (names the key).
        message: String,
    },
    /// A value is out of range.
    #[error(transparent)]
    Invalid(#[from] NonMarkovianConfigError),
    /// The expert's model of the scene did not load.
    #[error("the {task} expert's scene model: {message}")]
    Model {
        /// The task.
        task: TaskName,
        /// MuJoCo's message.
        message: String,
    },
    /// The PPO expert is a trained agent: it is loaded from its folder.
    #[error("the ppo expert is loaded from a trained agent: set `ppo_agent` to the folder `olx ppo` wrote (its `agent`)")]
    NeedsAgent,
}

/// The Kitchen model shared by its envs and experts.
fn kitchen_model() -> Result<Arc<Model>, olx_core::mj::Error> {
    static MODEL: OnceLock<Result<Arc<Model>, olx_core::mj::Error>> = OnceLock::new();
    MODEL.get_or_init(kitchen::load_model).clone()
}

/// One injection of a non-Markovian expert, by its name in the task's injection config, or
/// all of them: the values of an experiment's `grid.injections`
/// (`crate::experiment::Grid::injections`), which trains one policy per injection switched
/// on alone to see which of them a short-context policy cannot imitate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Injection {
    /// Every injection as configured (the non-Markovian expert itself).
    All,
    /// Episode-level offsets of the expert's waypoints or contact points.
    LatentPlan,
    /// Sticky transitions: a latent wait before the expert advances.
    Sticky,
    /// Latent-count alignment maneuvers.
    Alignment,
    /// Idle pauses.
    Pauses,
}

impl Injection {
    /// The injections that can be switched on alone (all but [`Injection::All`]).
    pub const SWITCHES: [Injection; 4] = [
        Injection::LatentPlan,
        Injection::Sticky,
        Injection::Alignment,
        Injection::Pauses,
    ];

    /// The name used in configs, which is also the injection's table in the task's config
    /// (`"latent_plan"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::All => "all",
            Self::LatentPlan => "latent_plan",
            Self::Sticky => "sticky",
            Self::Alignment => "alignment",
            Self::Pauses => "pauses",
        }
    }
}

impl fmt::Display for Injection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Injections {
    /// The table of a typed injection config (e.g. a modified [`NonMarkovianConfig`]).
    /// Errors with [`ExpertConfigError::Parse`] if it does not serialize as a TOML table.
    pub fn of<T: Serialize>(task: TaskName, config: &T) -> Result<Self, ExpertConfigError> {
        toml::Table::try_from(config)
            .map(Self)
            .map_err(|e| ExpertConfigError::Parse {
                task,
                message: e.to_string(),
            })
    }

    /// The injections of `task`'s non-Markovian expert that have an on/off switch (a table
    /// with an `enabled` key in its config), in [`Injection::SWITCHES`] order; empty for the
    /// ARX-5 tasks, whose injections are probabilities. Errors as
    /// [`ExpertName::make_with`] with the default injections (a Kitchen model that does not
    /// load).
    pub fn switchable(task: TaskName) -> Result<Vec<Injection>, ExpertConfigError> {
        let config = ExpertName::NonMarkovian
            .make_with(task, &Self::default())?
            .config_json();
        Ok(Injection::SWITCHES
            .into_iter()
            .filter(|i| config[i.as_str()]["enabled"].is_boolean())
            .collect())
    }

    /// These injections with only `only` switched on and every other switchable one off
    /// (each injection's other settings kept); [`Injection::All`] leaves them as they are.
    /// Errors with [`ExpertConfigError::Parse`] when `task` has no such switch (naming the
    /// ones it has) or the table gives an injection a value that is not a table.
    ///
    /// ```
    /// use olx::catalog::{ExpertName, Injection, Injections, TaskName};
    ///
    /// let sticky = Injections::default().only(TaskName::PushTM, Injection::Sticky)?;
    /// let expert = ExpertName::NonMarkovian.make_with(TaskName::PushTM, &sticky)?;
    /// assert_eq!(expert.config_json()["sticky"]["enabled"], true);
    /// assert_eq!(expert.config_json()["pauses"]["enabled"], false);
    /// assert!(Injections::default().only(TaskName::Kitchen, Injection::Alignment).is_err());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn only(&self, task: TaskName, only: Injection) -> Result<Self, ExpertConfigError> {
        if only == Injection::All {
            return Ok(self.clone());
        }
        let switches = Self::switchable(task)?;
        if !switches.contains(&only) {
            let names: Vec<&str> = switches.iter().map(|i| i.as_str()).collect();
            return Err(ExpertConfigError::Parse {
                task,
                message: format!(
                    "no injection `{only}` to switch on alone (its switchable injections: {})",
                    if names.is_empty() {
                        "none".to_owned()
                    } else {
                        names.join(", ")
                    }
                ),
            });
        }
        let mut table = self.0.clone();
        for s in switches {
            let entry = table
                .entry(s.as_str())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            let toml::Value::Table(t) = entry else {
                return Err(ExpertConfigError::Parse {
                    task,
                    message: format!("`{s}` must be a table of that injection's settings"),
                });
            };
            t.insert("enabled".into(), toml::Value::Boolean(s == only));
        }
        Ok(Self(table))
    }

    /// The table read as `task`'s injection config `T`. Errors with
    /// [`ExpertConfigError::Parse`] naming an unknown key or a wrongly typed value.
    pub fn parse<T: DeserializeOwned>(&self, task: TaskName) -> Result<T, ExpertConfigError> {
        toml::Value::Table(self.0.clone())
            .try_into()
            .map_err(|e: toml::de::Error| ExpertConfigError::Parse {
                task,
                message: e.message().to_string(),
            })
    }
}

impl ExpertName {
    /// The name used in configs (`"markovian"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Markovian => "markovian",
            Self::NonMarkovian => "non_markovian",
            Self::Ppo => "ppo",
        }
    }

    /// A fresh expert for `task` with the default injections. Panics where
    /// [`ExpertName::make_with`] errors with the defaults: a scene model that does not load.
    pub fn make(self, task: TaskName) -> TaskExpert {
        self.make_with(task, &Injections::default())
            .unwrap_or_else(|e| panic!("{e}"))
    }

    /// A fresh expert for `task`; `injections` configures the injections of
    /// [`ExpertName::NonMarkovian`] (ignored by the others). Errors when they do not parse
    /// as the task's injection config or are out of range, with
    /// [`ExpertConfigError::Model`] if the Kitchen model does not load, and with
    /// [`ExpertConfigError::NeedsAgent`] for [`ExpertName::Ppo`] (see [`TaskExpert::ppo`]).
    pub fn make_with(
        self,
        task: TaskName,
        injections: &Injections,
    ) -> Result<TaskExpert, ExpertConfigError> {
        if self == Self::Ppo {
            return Err(ExpertConfigError::NeedsAgent);
        }
        let nm = matches!(self, Self::NonMarkovian);
        Ok(match task {
            TaskName::PushTM | TaskName::PushTD => {
                let config = task.pusht_config().expect("a Push-T task");
                if nm {
                    let injections = injections.parse::<NonMarkovianConfig>(task)?;
                    TaskExpert::PushNonMarkovian(Box::new(NonMarkovianPushExpert::new(
                        config, injections,
                    )?))
                } else {
                    TaskExpert::PushMarkovian(Box::new(MarkovianPushExpert::new(config)))
                }
            }
            TaskName::GearInsertion if nm => TaskExpert::GearNonMarkovian(Box::new(
                NonMarkovianGearExpert::new(injections.parse::<NonMarkovianGearConfig>(task)?)?,
            )),
            TaskName::GearInsertion => TaskExpert::GearMarkovian(Box::default()),
            TaskName::FurnitureOneLeg if nm => {
                let injections = injections.parse::<NonMarkovianOneLegConfig>(task)?;
                TaskExpert::OneLegNonMarkovian(Box::new(NonMarkovianOneLegExpert::new(injections)?))
            }
            TaskName::FurnitureOneLeg => {
                TaskExpert::OneLegMarkovian(Box::new(MarkovianOneLegExpert::new()))
            }
            TaskName::SinglePillDispense if nm => {
                TaskExpert::PillNonMarkovian(Box::new(NonMarkovianPillExpert::new(
                    PillExpertConfig::default(),
                    injections.parse::<PillInjections>(task)?,
                )))
            }
            TaskName::SinglePillDispense => TaskExpert::PillMarkovian(Box::default()),
            TaskName::SlipIntoBaggie if nm => {
                TaskExpert::BaggieNonMarkovian(Box::new(NonMarkovianBaggieExpert::new(
                    BaggieExpertConfig::default(),
                    injections.parse::<BaggieInjections>(task)?,
                )))
            }
            TaskName::SlipIntoBaggie => TaskExpert::BaggieMarkovian(Box::<BaggieExpert>::default()),
            TaskName::Kitchen => {
                let model_error = |message: String| ExpertConfigError::Model { task, message };
                let model = kitchen_model().map_err(|e| model_error(e.to_string()))?;
                if nm {
                    let injections = injections.parse::<NonMarkovianKitchenConfig>(task)?;
                    match NonMarkovianKitchenExpert::new(&model, injections) {
                        Ok(e) => TaskExpert::KitchenNonMarkovian(Box::new(e)),
                        Err(KitchenExpertError::Config(e)) => return Err(e.into()),
                        Err(KitchenExpertError::Model(e)) => {
                            return Err(model_error(e.to_string()))
                        }
                    }
                } else {
                    let e = KitchenExpert::new(&model).map_err(|e| model_error(e.to_string()))?;
                    TaskExpert::Kitchen(Box::new(e))
                }
            }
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
        EXPERT_NAMES
            .into_iter()
            .find(|t| t.as_str() == s)
            .ok_or_else(|| UnknownName {
                kind: "expert",
                name: s.to_string(),
                known: EXPERT_NAMES.map(ExpertName::as_str).join(", "),
            })
    }
}

/// One of the scripted experts (a concrete type, so demo generation stays generic).
#[derive(Debug)]
pub enum TaskExpert {
    /// The Markovian Push-T planner.
    PushMarkovian(Box<MarkovianPushExpert>),
    /// The non-Markovian Push-T expert.
    PushNonMarkovian(Box<NonMarkovianPushExpert>),
    /// The Markovian GearInsertion state machine.
    GearMarkovian(Box<MarkovianGearExpert>),
    /// The non-Markovian GearInsertion expert.
    GearNonMarkovian(Box<NonMarkovianGearExpert>),
    /// The Markovian FurnitureSimOneLeg state machine.
    OneLegMarkovian(Box<MarkovianOneLegExpert>),
    /// The non-Markovian FurnitureSimOneLeg expert.
    OneLegNonMarkovian(Box<NonMarkovianOneLegExpert>),
    /// The Kitchen subtask experts chained by return-to-home (Markovian).
    Kitchen(Box<KitchenExpert>),
    /// The non-Markovian Kitchen expert (sticky transitions, pauses; its policies do not see
    /// the plan, [`TaskName::policy_keys`]).
    KitchenNonMarkovian(Box<NonMarkovianKitchenExpert>),
    /// The Markovian SinglePillDispense expert.
    PillMarkovian(Box<PillExpert>),
    /// The non-Markovian SinglePillDispense expert (latent shakes and pauses).
    PillNonMarkovian(Box<NonMarkovianPillExpert>),
    /// The Markovian SlipIntoBaggie expert.
    BaggieMarkovian(Box<BaggieExpert>),
    /// The non-Markovian SlipIntoBaggie expert (latent shakes and pauses).
    BaggieNonMarkovian(Box<NonMarkovianBaggieExpert>),
    /// Push-T's PPO agent.
    Ppo(Box<PpoExpert>),
}

impl TaskExpert {
    /// The PPO expert of `task` from the agent folder `agent` (written by `olx ppo`). Errors
    /// as [`PpoExpert::load`]: a task other than Push-T, a missing or corrupt agent, or one
    /// trained for another task's features.
    pub fn ppo(task: TaskName, agent: &Path) -> Result<Self, PpoJobError> {
        Ok(Self::Ppo(Box::new(PpoExpert::load(task, agent)?)))
    }

    /// The expert's configuration as JSON, for the per-episode dataset metadata (the
    /// injections of a non-Markovian expert; the agent's folder and training steps for the
    /// PPO expert; `{}` for a Markovian one).
    pub fn config_json(&self) -> serde_json::Value {
        match self {
            Self::PushMarkovian(_)
            | Self::GearMarkovian(_)
            | Self::OneLegMarkovian(_)
            | Self::Kitchen(_)
            | Self::PillMarkovian(_)
            | Self::BaggieMarkovian(_) => serde_json::json!({}),
            Self::PushNonMarkovian(e) => serde_json::to_value(e.config()).unwrap_or_default(),
            Self::GearNonMarkovian(e) => serde_json::to_value(e.config()).unwrap_or_default(),
            Self::OneLegNonMarkovian(e) => serde_json::to_value(e.config()).unwrap_or_default(),
            Self::KitchenNonMarkovian(e) => serde_json::to_value(e.config()).unwrap_or_default(),
            Self::PillNonMarkovian(e) => serde_json::to_value(e.injections()).unwrap_or_default(),
            Self::BaggieNonMarkovian(e) => serde_json::to_value(e.injections()).unwrap_or_default(),
            Self::Ppo(e) => e.config_json(),
        }
    }

    fn expert_ref(&self) -> &dyn Expert {
        match self {
            Self::PushMarkovian(e) => e.as_ref(),
            Self::PushNonMarkovian(e) => e.as_ref(),
            Self::GearMarkovian(e) => e.as_ref(),
            Self::GearNonMarkovian(e) => e.as_ref(),
            Self::OneLegMarkovian(e) => e.as_ref(),
            Self::OneLegNonMarkovian(e) => e.as_ref(),
            Self::Kitchen(e) => e.as_ref(),
            Self::KitchenNonMarkovian(e) => e.as_ref(),
            Self::PillMarkovian(e) => e.as_ref(),
            Self::PillNonMarkovian(e) => e.as_ref(),
            Self::BaggieMarkovian(e) => e.as_ref(),
            Self::BaggieNonMarkovian(e) => e.as_ref(),
            Self::Ppo(e) => e.as_ref(),
        }
    }

    fn expert(&mut self) -> &mut dyn Expert {
        match self {
            Self::PushMarkovian(e) => e.as_mut(),
            Self::PushNonMarkovian(e) => e.as_mut(),
            Self::GearMarkovian(e) => e.as_mut(),
            Self::GearNonMarkovian(e) => e.as_mut(),
            Self::OneLegMarkovian(e) => e.as_mut(),
            Self::OneLegNonMarkovian(e) => e.as_mut(),
            Self::Kitchen(e) => e.as_mut(),
            Self::KitchenNonMarkovian(e) => e.as_mut(),
            Self::PillMarkovian(e) => e.as_mut(),
            Self::PillNonMarkovian(e) => e.as_mut(),
            Self::BaggieMarkovian(e) => e.as_mut(),
            Self::BaggieNonMarkovian(e) => e.as_mut(),
            Self::Ppo(e) => e.as_mut(),
        }
    }
}

impl Expert for TaskExpert {
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64> {
        self.expert().act(obs_history)
    }

    fn reset(&mut self, seed: u64) {
        self.expert().reset(seed)
    }

    fn keep_episode(&self) -> bool {
        self.expert_ref().keep_episode()
    }

    fn state_label(&self, obs_history: &[Observation]) -> Option<String> {
        self.expert_ref().state_label(obs_history)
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
        assert!(
            e.to_string()
                .contains("pusht-m, pusht-d, gear-insertion, furniture-one-leg, kitchen"),
            "{e}"
        );
        let e = "greedy".parse::<ExpertName>().unwrap_err();
        assert!(e.to_string().contains("markovian"), "{e}");
    }

    #[test]
    fn every_expert_builds_with_its_defaults_and_records_its_settings() {
        for t in TASKS {
            for e in EXPERTS {
                let x = e.make_with(t, &Injections::default()).unwrap();
                let json = x.config_json();
                match e {
                    ExpertName::Markovian => assert_eq!(json, serde_json::json!({})),
                    ExpertName::NonMarkovian
                        if matches!(t, TaskName::SinglePillDispense | TaskName::SlipIntoBaggie) =>
                    {
                        assert!(json.get("shake_probability").is_some(), "{json}")
                    }
                    ExpertName::NonMarkovian => assert!(json.get("sticky").is_some(), "{json}"),
                    ExpertName::Ppo => unreachable!("not a scripted expert"),
                }
            }
        }
        // The PPO expert is a trained agent, named but loaded from its folder.
        let ppo: ExpertName = "ppo".parse().unwrap();
        let err = ppo
            .make_with(TaskName::PushTM, &Injections::default())
            .unwrap_err();
        assert!(err.to_string().contains("ppo_agent"), "{err}");
        let mut bad = NonMarkovianConfig::default();
        bad.latent_plan.contact_sigma = -1.0;
        let bad = Injections::of(TaskName::PushTM, &bad).unwrap();
        let err = ExpertName::NonMarkovian
            .make_with(TaskName::PushTM, &bad)
            .unwrap_err();
        assert!(matches!(err, ExpertConfigError::Invalid(_)), "{err}");
        // A Push-T key is not a GearInsertion one.
        let err = ExpertName::NonMarkovian
            .make_with(TaskName::GearInsertion, &bad)
            .unwrap_err();
        assert!(
            err.to_string().contains("gear-insertion injections"),
            "{err}"
        );
    }

    #[test]
    fn injections_round_trip_a_typed_config() {
        let mut c = NonMarkovianGearConfig::default();
        c.sticky.enabled = false;
        let t = TaskName::GearInsertion;
        let back: NonMarkovianGearConfig = Injections::of(t, &c).unwrap().parse(t).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn obs_keys_match_the_policy_inputs() {
        for t in TASKS {
            let mut env = t.make_env().unwrap();
            let obs = env.reset(0).unwrap();
            let keys = t.obs_keys();
            for k in &keys {
                assert_eq!(k.field.values(&obs).len(), k.dim, "{t} {}", k.name);
            }
            let feats = t.policy_inputs().env_obs(&obs).low_dim.unwrap();
            assert_eq!(
                feats.len(),
                keys.iter()
                    .filter(|k| k.default)
                    .map(|k| k.dim)
                    .sum::<usize>(),
                "{t}"
            );
            assert_eq!(env.spec().action.len(), t.action_dim(), "{t}");
        }
        let obs = Observation {
            proprio: vec![0.1, 0.2, 0.0],
            privileged: vec![0.3, -0.1, std::f64::consts::FRAC_PI_2],
            images: Vec::new(),
        };
        // The planar encoding of Push-T: (x, y, cos, sin).
        let feats = TaskName::PushTM
            .policy_inputs()
            .env_obs(&obs)
            .low_dim
            .unwrap();
        assert!((feats[5] - 0.0).abs() < 1e-6 && (feats[6] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn furniture_robot_pose_is_the_robot_state_without_velocities() {
        let t = TaskName::FurnitureOneLeg;
        let obs = t.make_env().unwrap().reset(4).unwrap();
        let keys = t.obs_keys();
        let of = |name| keys.iter().find(|k| k.name == name).unwrap();
        let state = of("robot_state").field.values(&obs);
        let pose = of("robot_pose").field.values(&obs);
        assert_eq!([&state[..9], &state[15..]].concat(), pose);
        assert!(!of("robot_pose").default);
        assert!(!t
            .policy_keys(ExpertName::Markovian)
            .contains(of("robot_pose")));
    }

    #[test]
    fn only_kitchen_non_markovian_policies_lose_a_key() {
        for t in TASKS {
            for e in EXPERTS {
                let names: Vec<_> = t.policy_keys(e).iter().map(|k| k.name).collect();
                let all: Vec<_> = t
                    .obs_keys()
                    .iter()
                    .filter(|k| k.default)
                    .map(|k| k.name)
                    .collect();
                if (t, e) == (TaskName::Kitchen, ExpertName::NonMarkovian) {
                    assert_eq!(names, ["agent_pos", "object_state"]);
                } else {
                    assert_eq!(names, all, "{t} {e}");
                }
                let inputs = t.policy_inputs_of(&names).unwrap();
                assert_eq!(inputs.low_dim.len(), names.len());
            }
        }
        let e = TaskName::Kitchen
            .policy_inputs_of(&["agent_pos", "tee_pose"])
            .unwrap_err();
        assert_eq!(e.key, "tee_pose");
        assert!(e.to_string().contains("subtask_sequence"), "{e}");
    }

    #[test]
    fn every_scripted_expert_names_its_state_and_none_without_an_observation() {
        for task in TASKS {
            let mut env = task.make_env().unwrap();
            let first = env.reset(7).unwrap();
            for expert in EXPERTS {
                let mut x = expert.make(task);
                x.reset(7);
                assert_eq!(x.state_label(&[]), None, "{task} {expert}");
                let mut history = vec![first.clone()];
                let mut labels = Vec::new();
                for _ in 0..3 {
                    let action = x.act(&history);
                    let label = x.state_label(&history);
                    assert!(
                        label.as_deref().is_some_and(|l| !l.is_empty()),
                        "{task} {expert}: {label:?}"
                    );
                    labels.push(label.unwrap());
                    history.push(env.step(&action).unwrap().obs);
                }
                // Restart the env for the next expert.
                env.reset(7).unwrap();
                println!("{task} {expert}: {labels:?}");
            }
        }
    }

    #[test]
    fn each_switchable_injection_can_be_switched_on_alone() {
        use Injection::*;
        let want = [
            (
                TaskName::PushTM,
                vec![LatentPlan, Sticky, Alignment, Pauses],
            ),
            (
                TaskName::GearInsertion,
                vec![LatentPlan, Sticky, Alignment, Pauses],
            ),
            (
                TaskName::FurnitureOneLeg,
                vec![LatentPlan, Sticky, Alignment],
            ),
            (TaskName::Kitchen, vec![Sticky, Pauses]),
            (TaskName::SinglePillDispense, vec![]),
        ];
        // Settings other than the switches stay as written.
        let pusht: Injections = toml::from_str("sticky = { probability = 0.5 }").unwrap();
        for (task, switches) in want {
            let base = if task == TaskName::PushTM {
                pusht.clone()
            } else {
                Injections::default()
            };
            assert_eq!(Injections::switchable(task).unwrap(), switches, "{task}");
            for &on in &switches {
                let only = base.only(task, on).unwrap();
                let expert = ExpertName::NonMarkovian.make_with(task, &only);
                let config = expert.unwrap().config_json();
                for &s in &switches {
                    assert_eq!(config[s.as_str()]["enabled"], s == on, "{task} {on}: {s}");
                }
                if task == TaskName::PushTM {
                    assert_eq!(config["sticky"]["probability"], 0.5);
                }
            }
            assert_eq!(base.only(task, All).unwrap(), base);
        }
        let e = Injections::default()
            .only(TaskName::FurnitureOneLeg, Pauses)
            .unwrap_err();
        assert!(
            e.to_string().contains("latent_plan, sticky, alignment"),
            "{e}"
        );
        let bad: Injections = toml::from_str("pauses = 3").unwrap();
        let e = bad.only(TaskName::PushTM, Sticky).unwrap_err();
        assert!(e.to_string().contains("`pauses` must be a table"), "{e}");
    }
}
