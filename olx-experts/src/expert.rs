//! The interface of every scripted expert.

use olx_core::env::Observation;

/// A scripted expert: maps the observation history of an episode to the next action.
///
/// A *Markovian* expert's action depends only on the last two observations of the history
/// (current and previous), so a fresh expert given those two frames acts exactly as one that
/// saw the whole episode (tested by property tests).
pub trait Expert: Send {
    /// The action for the newest observation `obs_history.last()` (oldest first). An empty
    /// history yields the expert's documented fallback action (of the env's action length).
    fn act(&mut self, obs_history: &[Observation]) -> Vec<f64>;

    /// Forgets everything about the current episode.
    fn reset(&mut self);
}
