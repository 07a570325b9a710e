//! Evaluation: rollouts with a context of `T_o` observation frames and an execution horizon
//! `T_exec`, over many environments with one batched policy call per refill, and the
//! success-horizon sweep that writes every episode and the table built from them.
//!
//! - [`ChunkPolicy`] is what the loop drives: given the newest observation of some environments,
//!   it returns one chunk of actions per environment. Adapters: [`DiffusionAdapter`] for
//!   `olx_policy::policy::Policy`, [`HistoryPolicy`] for any closure acting on an observation
//!   history, [`ExpertPolicy`] for scripted [`olx_experts::Expert`]s.
//! - [`rollout`] runs a list of seeded episodes on `N` environments stepped in parallel (rayon),
//!   each with its own action queue; whenever some queues run out, one batched
//!   [`ChunkPolicy::act_subset`] call serves exactly those environments.
//! - [`sweep`] runs policies × checkpoints × `T_exec` × episodes and writes `episodes.csv`,
//!   `success_horizon.csv`, `summary.json` and `success_horizon.png/.svg` into a folder.
//!
//! # Where the observation history lives
//! In the **policy**, never in the loop. `olx_policy::policy::Policy` keeps each environment's
//! history of encoder features (so only the newest frame is encoded per call); keeping raw frames
//! in the loop as well would hold the history twice. The loop therefore hands every observation
//! of every environment to the policy exactly once, in time order: the frame of a step at which
//! the environment needs a new chunk goes through [`ChunkPolicy::act_subset`], every other frame
//! through [`ChunkPolicy::observe`]. The first frame after a reset pads the history (`T_o` copies),
//! as in diffusion_policy's `MultiStepWrapper`.
//!
//! # Time indices
//! A chunk returned at step `t` is aligned with the observation of step `t`: `chunk[0]` is applied
//! at step `t` (for a diffusion policy `chunk[j] = pred[T_o − 1 + j]`). The loop executes
//! `chunk[0 .. T_exec]` open loop and asks again at step `t + T_exec` (or, with latency emulation
//! of `k` steps, asks at `t + T_exec − k` and applies `chunk[k .. k + T_exec]` from `t + T_exec`).

mod error;
mod policy;
mod record;
mod rollout;
mod sweep;

pub use error::EvalError;
pub use policy::{
    Chunk, ChunkPolicy, DiffusionAdapter, ExpertPolicy, HistoryPolicy, ObsField, PolicyInputs,
};
pub use record::{ActionLogEnv, RecordingEnv, TraceEnv};
pub use rollout::{rollout, EpisodeOutcome, RolloutConfig, RolloutOutput, RolloutStats};
pub(crate) use sweep::validate as validate_sweep;
pub use sweep::{sweep, sweep_seeds, write_sweep_outputs, PolicyEntry, SweepConfig, SweepSummary};
