//! The interaction-strength model of a data set: one instance, built here, serves the
//! outcome `y`, the planners' evaluation and the truth re-runs alike.

use cautraj_core::LaneChange;
use cautraj_risk::{AnyField, FieldKind, InteractionStrength, RiskConfig};

use crate::PipelineError;

/// The interaction-strength model with the field `kind` of `config`, its lateral margin set
/// to the mean width of the cases' target lanes (the field's default, 3.75 m, when there
/// are no cases).
pub fn risk_for_cases(
    kind: FieldKind,
    config: &RiskConfig,
    cases: &[LaneChange],
) -> Result<InteractionStrength<AnyField>, PipelineError> {
    let model = InteractionStrength::new(config.build_kind(kind)?);
    if cases.is_empty() {
        return Ok(model);
    }
    let w = cases.iter().map(|c| c.target_lane.width()).sum::<f64>() / cases.len() as f64;
    Ok(model.with_lane_width(w)?)
}

/// The model of simulated data: the Gaussian field of `config` with the simulated road's
/// mean lane width.
pub fn risk_for_simulation(
    config: &RiskConfig,
    sim: &cautraj_sim::SimConfig,
) -> Result<InteractionStrength<AnyField>, PipelineError> {
    let model = InteractionStrength::new(config.build_kind(FieldKind::Gaussian)?);
    Ok(model.with_lane_width(crate::data::lane_width_of(sim))?)
}
