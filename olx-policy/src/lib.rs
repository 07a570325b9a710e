//! olx-policy: the Diffusion Policy in candle.
//!
//! [`noise_model`] is the contract between the networks and the diffusion machinery.

pub mod autocast;
pub mod checkpoint;
pub mod config;
pub mod device;
pub mod encoder;
pub mod error;
pub mod export;
pub mod net;
pub mod nn;
pub mod noise_model;
pub mod policy;
pub mod ppo;
pub mod scheduler;
pub mod train;
pub mod unet;
