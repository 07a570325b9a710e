//! olx-experts: scripted experts and demonstration generation.
//!
//! Not built yet. This crate will hold the Markovian finite-state-machine experts (whose
//! action is a function of the last two observations), their non-Markovian variants with
//! injected hidden state (latent plans, sticky transitions, latent-count alignment
//! maneuvers), Kitchen's chained subtask experts, HG-DAgger corrections, exploratory noise
//! injection and parallel, seeded demo generation.
