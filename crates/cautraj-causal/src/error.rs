//! Error type of the causal crate.

use thiserror::Error;

/// Everything that can go wrong while building a graph or estimating an effect.
#[derive(Debug, Error, PartialEq)]
pub enum CausalError {
    #[error("unknown variable `{0}`")]
    UnknownVariable(String),
    #[error("duplicate variable `{0}`")]
    DuplicateVariable(String),
    #[error("edge {from} -> {to} goes against the tiers ({from_tier} -> {to_tier})")]
    TierViolation {
        from: String,
        to: String,
        from_tier: usize,
        to_tier: usize,
    },
    #[error("the graph has a cycle through `{0}`")]
    Cycle(String),
    #[error("column `{0}` is missing from the table")]
    MissingColumn(String),
    #[error("non-finite value in column `{column}` at row {row}")]
    NonFinite { column: String, row: usize },
    #[error("column `{0}` is constant: it cannot be normalised or used as a treatment")]
    Constant(String),
    #[error("too few rows: {got}, need at least {need}")]
    TooFewRows { got: usize, need: usize },
    #[error("shape mismatch: {0}")]
    Shape(String),
    #[error("invalid setting: {0}")]
    Config(String),
    #[error("singular or ill-conditioned system in {0}")]
    Singular(String),
    #[error("nuisance model failed: {0}")]
    Nuisance(String),
    /// An [`cautraj_core::EffectEstimator`] failed (the analysis reaches every estimator,
    /// its own included, through the trait).
    #[error("{0}")]
    Estimator(cautraj_core::EstimateError),
}

impl From<cautraj_core::EstimateError> for CausalError {
    fn from(e: cautraj_core::EstimateError) -> Self {
        CausalError::Estimator(e)
    }
}

impl From<CausalError> for cautraj_core::EstimateError {
    fn from(e: CausalError) -> Self {
        match e {
            CausalError::Shape(s) => cautraj_core::EstimateError::Shape(s),
            CausalError::NonFinite { column, .. } => cautraj_core::EstimateError::NonFinite(column),
            CausalError::TooFewRows { got: 0, .. } => cautraj_core::EstimateError::Empty,
            other => cautraj_core::EstimateError::Failed(other.to_string()),
        }
    }
}
