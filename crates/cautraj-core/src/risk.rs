//! Interaction risk between two vehicles, and the potential one vehicle spreads.

use std::fmt;
use std::sync::Arc;

use crate::types::VehicleState;

/// Interaction strength between two vehicles at the same instant (paper eq. 1), and the
/// potential field one vehicle spreads over the road (the per-vehicle term of eq. 26).
///
/// One model serves every stage that needs risk: the outcome `y` (the largest strength in
/// stage 3), the planners' evaluation metrics and the reference path's potential, so that a
/// model plugged in once changes all three consistently.
///
/// Implementations must be symmetric in `strength` and return a finite value in `[0, 1]`;
/// `potential` must be finite and non-negative for valid states.
pub trait InteractionRisk: Send + Sync {
    fn strength(&self, a: &VehicleState, b: &VehicleState) -> f64;

    /// The potential vehicle `v` spreads at road point `(s, d)` (eq. 26's per-vehicle
    /// term): what the reference-path search avoids. A model without a spatial field of its
    /// own still has to say how a planner should keep clear of a vehicle, so there is no
    /// default.
    fn potential(&self, v: &VehicleState, s: f64, d: f64) -> f64;

    /// A short description for reports and debug output.
    fn describe(&self) -> String {
        std::any::type_name::<Self>().to_string()
    }
}

/// One risk model shared by every stage of a run (cheap to clone).
///
/// Equality is identity: two `SharedRisk`s are equal when they hold the same instance,
/// which is what a configuration that carries one needs to compare.
#[derive(Clone)]
pub struct SharedRisk(pub Arc<dyn InteractionRisk>);

impl SharedRisk {
    pub fn new(risk: impl InteractionRisk + 'static) -> Self {
        Self(Arc::new(risk))
    }
}

impl std::ops::Deref for SharedRisk {
    type Target = dyn InteractionRisk;
    fn deref(&self) -> &Self::Target {
        self.0.as_ref()
    }
}

impl fmt::Debug for SharedRisk {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_tuple("SharedRisk")
            .field(&self.0.describe())
            .finish()
    }
}

impl PartialEq for SharedRisk {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}
