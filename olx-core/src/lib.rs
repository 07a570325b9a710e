//! olx-core: the layer every other olx crate stands on.
//!
//! - [`mj`]: the safe MuJoCo 2.2.2 wrapper (`Model`, `Data`, typed ids, Jacobians, state).
//! - [`control`]: OSC and differential IK as Clarabel QPs, the gripper PID.
//! - `render` (feature `render`): offscreen RGB and depth rendering.
//! - [`dataset`]: episode stores in the diffusion_policy Zarr layout, samplers, normalizers.
//! - [`env`](mod@env): the environment API (specs, observations, steps, snapshots) every scene implements.
//! - [`stats`]: success rates with Wilson confidence intervals.
//! - [`progress`]: where progress bars draw (a terminal, or log lines in a batch job).

pub mod control;
pub mod dataset;
pub mod env;
pub mod fsio;
pub mod mj;
pub mod progress;
#[cfg(feature = "render")]
pub mod render;
pub mod stats;
