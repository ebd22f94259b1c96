//! Interaction strength `IS_ij = ROL_ij (RE_i + RE_j) / 2` (paper eq. 1, docs/DESIGN.md section 5).
//!
//! `ROL = area(R_i ∩ R_j) / min(area R_i, area R_j)` uses the general rectangle
//! intersection (the paper's eq. 2 numerator is the special placement where `j` lies ahead
//! and to the left of `i`), and `RE_i = ∫_O E_i / ∫_{R_i} E_i`. Both ratios lie in `[0, 1]`,
//! so IS does too (the paper states the bounds the wrong way round). The computation is
//! symmetric bit for bit: swapping the vehicles swaps `RE_i` and `RE_j` and leaves `ROL`
//! and `IS` unchanged.

use cautraj_core::{InteractionRisk, VehicleState};
use serde::{Deserialize, Serialize};

use crate::error::{RiskError, validate_lane_width, validate_state};
use crate::field::{AnyField, Field, GaussianField, RiskConfig};

/// The parts of one interaction strength.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Interaction {
    /// Area share of the overlap, `ROL_ij`.
    pub rol: f64,
    /// Potential share of the overlap in `i`'s field, `RE_i`.
    pub re_i: f64,
    /// Potential share of the overlap in `j`'s field, `RE_j`.
    pub re_j: f64,
    /// `IS_ij = ROL (RE_i + RE_j) / 2`.
    pub is: f64,
}

/// Interaction strength over a [`Field`]; implements [`InteractionRisk`].
#[derive(Debug, Clone, PartialEq)]
pub struct InteractionStrength<F = GaussianField> {
    field: F,
}

impl Default for InteractionStrength<GaussianField> {
    fn default() -> Self {
        Self::new(GaussianField::default())
    }
}

impl InteractionStrength<AnyField> {
    /// The model of a configuration file's field section.
    pub fn from_config(config: &RiskConfig) -> Result<Self, RiskError> {
        Ok(Self::new(config.build()?))
    }
}

impl<F: Field> InteractionStrength<F> {
    pub fn new(field: F) -> Self {
        Self { field }
    }

    pub fn field(&self) -> &F {
        &self.field
    }

    /// The same model with the region's lateral margin computed from another lane width.
    pub fn with_lane_width(&self, lane_width: f64) -> Result<Self, RiskError>
    where
        F: Clone,
    {
        validate_lane_width(lane_width)?;
        let mut field = self.field.clone();
        field.set_lane_width(lane_width);
        Ok(Self { field })
    }

    /// IS and its parts, after checking both states (finite kinematics, positive size).
    pub fn interaction(
        &self,
        a: &VehicleState,
        b: &VehicleState,
    ) -> Result<Interaction, RiskError> {
        validate_state(a)?;
        validate_state(b)?;
        Ok(self.interaction_unchecked(a, b))
    }

    /// IS and its parts for states already known to be valid (see [`validate_state`]).
    #[inline]
    pub fn interaction_unchecked(&self, a: &VehicleState, b: &VehicleState) -> Interaction {
        interaction_unchecked(&self.field, a, b)
    }
}

/// `IS_ij = ROL_ij (RE_i + RE_j) / 2` over `field` (eqs. 1–4) for states already known to
/// be valid (see [`validate_state`]); invalid states give unspecified values, never NaN.
#[inline]
pub fn interaction_unchecked<F: Field + ?Sized>(
    field: &F,
    a: &VehicleState,
    b: &VehicleState,
) -> Interaction {
    let ri = field.region(a);
    let rj = field.region(b);
    let Some(o) = ri.intersection(&rj) else {
        return Interaction::default();
    };
    // eq. 2 with the general intersection
    let denom = ri.area().min(rj.area());
    let rol = if denom > 0.0 {
        (o.area() / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    // eqs. 3–4
    let re_i = field.relative_energy(a, &ri, &o);
    let re_j = field.relative_energy(b, &rj, &o);
    // eq. 1
    let is = rol * 0.5 * (re_i + re_j);
    if !is.is_finite() {
        return Interaction::default();
    }
    Interaction {
        rol,
        re_i,
        re_j,
        is: is.clamp(0.0, 1.0),
    }
}

impl<F: Field> InteractionRisk for InteractionStrength<F> {
    /// IS of two states; `0` when either state is invalid (use
    /// [`InteractionStrength::interaction`] to get the typed error instead).
    fn strength(&self, a: &VehicleState, b: &VehicleState) -> f64 {
        self.interaction(a, b).map_or(0.0, |i| i.is)
    }
    /// The field's own potential ([`Field::potential`]), the one the strength integrates.
    fn potential(&self, v: &VehicleState, s: f64, d: f64) -> f64 {
        self.field.potential(v, s, d)
    }
}
