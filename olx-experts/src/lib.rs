//! olx-experts: scripted experts and demonstration generation.
//!
//! - [`Expert`]: the expert interface (observation history → action).
//! - [`pusht::MarkovianPushExpert`]: a deterministic contact-point pushing planner for Push-T.
//! - [`rollout::run_episode`]: one seeded expert episode in an [`olx_core::env::Env`].
//! - [`demos::generate`]: seeded demos across threads (rayon), successful episodes only.
//!
//! Still to come: the Markovian FSM experts of the Panda scenes, their non-Markovian variants
//! with injected hidden state (latent plans, sticky transitions, latent-count alignment
//! maneuvers), Kitchen's chained subtask experts, HG-DAgger corrections, exploratory noise
//! injection.

pub mod demos;
pub mod expert;
pub mod pusht;
pub mod rollout;

pub use expert::Expert;
