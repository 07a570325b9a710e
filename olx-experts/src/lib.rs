//! olx-experts: scripted experts and demonstration generation.
//!
//! - [`Expert`]: the expert interface (observation history → action; `reset(seed)` starts an
//!   episode and draws the expert's latent variables, if any, from [`expert::latent_rng`]).
//! - [`pusht::MarkovianPushExpert`]: a deterministic contact-point pushing planner for Push-T.
//! - [`pusht::NonMarkovianPushExpert`]: that planner plus injected hidden state (latent plan,
//!   sticky transitions, latent-count alignment maneuvers, idle pauses), each switchable in
//!   [`pusht::NonMarkovianConfig`].
//! - [`gear::MarkovianGearExpert`]: IsaacLab's scripted GearInsertion state machine, recomputed
//!   from the newest observation (optional per-step target and action noise), and
//!   [`gear::NonMarkovianGearExpert`], its non-Markovian variant.
//! - [`furniture::MarkovianOneLegExpert`] and [`furniture::NonMarkovianOneLegExpert`]:
//!   FurnitureSimOneLeg's pre-assembly, insertion and screw state machines, Markovian and with
//!   FurnitureBench's non-Markovian injections.
//! - [`kitchen::KitchenExpert`]: the seven Kitchen subtask state machines chained by
//!   return-to-home, with the oscillation flag the originals discard episodes by.
//! - [`rollout::run_episode`]: one seeded expert episode in an [`olx_core::env::Env`].
//! - [`demos::generate`]: seeded demos across threads (rayon), successful episodes only;
//!   [`demos::generate_with`] executes them with [`noise::ExecutionNoise`] ("record clean,
//!   execute noisy").
//!
//! Still to come: Kitchen's non-Markovian variant, HG-DAgger corrections.

pub mod baggie;
pub mod demos;
pub mod expert;
pub mod furniture;
pub mod gear;
pub mod kitchen;
pub mod noise;
pub mod pill;
pub mod pusht;
pub mod rollout;

pub use expert::{derive_seed, latent_rng, Expert};
