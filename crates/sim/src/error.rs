//! Why a scenario cannot be simulated.

/// Reasons a scenario cannot be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A value of the scenario is invalid (the message names the key).
    #[error("{0}")]
    BadScenario(String),
    /// The scenario's geometry cannot be realised (unreachable pose, marks out of view at the start).
    #[error("{0}")]
    Infeasible(String),
}
