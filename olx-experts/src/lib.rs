//! olx-experts: scripted experts and demonstration generation.
//!
//! - [`Expert`]: the expert interface (observation history → action; `reset(seed)` starts an
//!   episode and draws the expert's latent variables, if any, from [`expert::latent_rng`]).
//! - [`pusht::MarkovianPushExpert`]: a deterministic contact-point pushing planner for Push-T.
//! - [`pusht::NonMarkovianPushExpert`]: that planner plus injected hidden state (latent plan,
//!   sticky transitions, latent-count alignment maneuvers, idle pauses), each switchable in
//!   [`pusht::NonMarkovianConfig`].
//! - [`gear::MarkovianGearExpert`]: IsaacLab's scripted GearInsertion state machine, recomputed
//!   from the newest observation (optional per-step target and action noise).
//! - [`rollout::run_episode`]: one seeded expert episode in an [`olx_core::env::Env`].
//! - [`demos::generate`]: seeded demos across threads (rayon), successful episodes only;
//!   [`demos::generate_with`] executes them with [`noise::ExecutionNoise`] ("record clean,
//!   execute noisy").
//!
//! Still to come: the Markovian FSM experts of the other Panda scenes, their non-Markovian variants
//! (the same injections plus a sequential stored FSM state), Kitchen's chained subtask
//! experts, HG-DAgger corrections.

pub mod demos;
pub mod expert;
pub mod furniture;
pub mod gear;
pub mod kitchen;
pub mod noise;
pub mod pusht;
pub mod rollout;

pub use expert::{derive_seed, latent_rng, Expert};
