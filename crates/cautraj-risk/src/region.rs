//! The influence region of a vehicle (docs/DESIGN.md section 5).
//!
//! In the road frame, for a vehicle of length `l` and width `w` at `(s, d)` with
//! longitudinal speed `v`, acceleration `a` and lateral speed `u`:
//!
//! ```text
//! s ∈ [s − l/2 − L_r,  s + l/2 + L_f]      L_f = max(0, v T_f + ½ a T_f²),  L_r = c_r max(0, v) T_r
//! d ∈ [d − w/2 − W − max(0, −u) T_l,  d + w/2 + W + max(0, u) T_l]          W = f_W · lane width
//! ```
//!
//! The paper's reference \[25\], which defines the region, is not available; this is the
//! project's documented choice. Negative speeds (which a road-frame reader never produces)
//! are clamped so that the region always contains the vehicle's body.

use cautraj_core::VehicleState;
use serde::{Deserialize, Serialize};

use crate::error::{RiskError, check_param, validate_lane_width};
use crate::geometry::Rect;

/// Parameters of the influence region. Every field has a documented default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegionConfig {
    /// Look-ahead time of the front reach `L_f` (s). Default 2.
    pub t_front: f64,
    /// Time of the rear reach `L_r` (s). Default 1.
    pub t_rear: f64,
    /// Factor of the rear reach, `L_r = c_r v T_r`. Default 0.5.
    pub c_rear: f64,
    /// Lateral margin as a fraction of the lane width, `W = f_W · lane_width`. Default 0.5.
    pub lateral_fraction: f64,
    /// Look-ahead time of the lateral extension in the direction of the lateral speed (s).
    /// Default 1.
    pub t_lateral: f64,
    /// Lane width used for `W` (m). Default 3.75 (the German motorway standard; highD's
    /// lanes measure 3.5–4 m). `cautraj risk` takes it per row instead.
    pub lane_width: f64,
}

impl Default for RegionConfig {
    fn default() -> Self {
        Self {
            t_front: 2.0,
            t_rear: 1.0,
            c_rear: 0.5,
            lateral_fraction: 0.5,
            t_lateral: 1.0,
            lane_width: 3.75,
        }
    }
}

/// The extents of a region measured from the vehicle's centre (all ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// `l/2 + L_r`: from the centre to the rear edge.
    pub back: f64,
    /// `l/2 + L_f`: from the centre to the front edge.
    pub front: f64,
    /// `w/2 + W`: the lateral half-extent without the speed extension.
    pub half_width: f64,
    /// `w/2 + W + max(0, −u) T_l`: from the centre to the right edge.
    pub right: f64,
    /// `w/2 + W + max(0, u) T_l`: from the centre to the left edge.
    pub left: f64,
}

impl RegionConfig {
    /// Checks every parameter.
    pub fn validate(&self) -> Result<(), RiskError> {
        check_param("region.t_front", self.t_front, false)?;
        check_param("region.t_rear", self.t_rear, false)?;
        check_param("region.c_rear", self.c_rear, false)?;
        check_param("region.lateral_fraction", self.lateral_fraction, false)?;
        check_param("region.t_lateral", self.t_lateral, false)?;
        validate_lane_width(self.lane_width)
    }

    /// The lateral margin `W`.
    pub fn margin(&self) -> f64 {
        self.lateral_fraction * self.lane_width
    }

    /// Reaches of the region of `v` from its centre.
    #[inline]
    pub fn reach(&self, v: &VehicleState) -> Reach {
        let tf = self.t_front;
        let speed = v.vs.max(0.0);
        let l_f = (speed * tf + 0.5 * v.a_s * tf * tf).max(0.0);
        let l_r = self.c_rear * speed * self.t_rear;
        let half_width = 0.5 * v.width + self.margin();
        Reach {
            back: 0.5 * v.length + l_r,
            front: 0.5 * v.length + l_f,
            half_width,
            right: half_width + (-v.vd).max(0.0) * self.t_lateral,
            left: half_width + v.vd.max(0.0) * self.t_lateral,
        }
    }

    /// The influence rectangle `R` of `v`.
    #[inline]
    pub fn rect(&self, v: &VehicleState) -> Rect {
        let r = self.reach(v);
        Rect::new(v.s - r.back, v.s + r.front, v.d - r.right, v.d + r.left)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(vs: f64, a_s: f64, vd: f64) -> VehicleState {
        VehicleState {
            t: 0.0,
            s: 100.0,
            d: 2.0,
            vs,
            vd,
            a_s,
            a_d: 0.0,
            length: 4.0,
            width: 2.0,
            lane: 2,
        }
    }

    #[test]
    fn region_matches_the_design_formulas() {
        let c = RegionConfig::default();
        // v = 30, a = 1: L_f = 60 + 2 = 62, L_r = 15; W = 1.875; u = 0.5 to the left
        let r = c.rect(&car(30.0, 1.0, 0.5));
        assert!((r.s0 - (100.0 - 2.0 - 15.0)).abs() < 1e-12);
        assert!((r.s1 - (100.0 + 2.0 + 62.0)).abs() < 1e-12);
        assert!((r.d0 - (2.0 - 1.0 - 1.875)).abs() < 1e-12);
        assert!((r.d1 - (2.0 + 1.0 + 1.875 + 0.5)).abs() < 1e-12);
        // hard braking cannot make the front reach negative
        let r = c.rect(&car(10.0, -20.0, -1.0));
        assert!((r.s1 - 102.0).abs() < 1e-12);
        assert!((r.d0 - (2.0 - 1.0 - 1.875 - 1.0)).abs() < 1e-12);
    }
}
