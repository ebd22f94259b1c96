//! The `reactive` lane-changer behaviour: during stages 1 and 2 of a lane change (the
//! preparation before the lateral move and the move itself) the lane changer (LC) adapts
//! its speed and its timing to the vehicles around the target gap: the leader in its own
//! lane (FO), the leader (FT) and the follower (BT) in the target lane.
//!
//! The default behaviour, [`DriverBehaviour::LeaderOnly`], decides with MOBIL and then only
//! follows its leaders (IDM on every lane its box occupies); BT plays no part in it. The
//! reactive behaviour keeps MOBIL as the *desire* to change (Kesting, Treiber & Helbing
//! 2007) and adds, following the structure of the integrated lane-change models reviewed by
//! Zheng (2014):
//!
//! 1. **Preparation and gap acceptance** (Toledo, Koutsopoulos & Ben-Akiva 2007, 2009;
//!    Ahmed et al. 1996). MOBIL's choice starts a plan, not the move. The driver keeps the
//!    plan while MOBIL's incentive for that lane stays positive (safety is not required to
//!    keep it: a blocked driver waits), and starts the lateral move at a decision instant
//!    once it has prepared for at least its own preparation time `t_prep`, MOBIL's safety
//!    criteria hold and both the lead gap (to FT) and the lag gap (to BT) exceed critical
//!    gaps of the log-linear form of Toledo et al. (2009), with the driver's lane-change
//!    desire `d` lowering them as in Schakel, Knoop & van Arem (2012) (`critical_gaps`).
//!    A plan whose incentive vanishes, or that waited `max_wait_s`, is abandoned: that is
//!    the postponed or aborted lane change.
//! 2. **Synchronisation** (Schakel et al. 2012). While preparing, the LC does not drive
//!    past a slower FT in the adjacent lane: its acceleration is capped by IDM behind FT,
//!    braking at most `max_sync_decel` for it (`sync_accel`).
//! 3. **Headway relaxation and attention shift** (Laval & Leclercq 2008; Schakel et al.
//!    2012). A driver with a strong desire accepts a shorter time headway to FO and FT
//!    during stages 1 and 2, `T_d = T (1 − ρ d)` (`headway_factor`); during the move the
//!    headway kept to FO shrinks further with the lateral progress `p(τ)` of the move,
//!    `T_d (1 − p)`, as the driver's attention moves from the lane it leaves to the target
//!    gap; after the move the headway relaxes linearly back to `T` over
//!    `relaxation_time_s` (`relaxed_factor`).
//! 4. **Responding to BT during the move** (the lane changer's acceleration with respect to
//!    the lag vehicle in forced and cooperative merging: Hidas 2005; Choudhury et al.
//!    2007; Toledo et al. 2007). Once committed, the LC accelerates to keep BT out of its
//!    critical lag gap and to reduce BT's closing speed,
//!    `a_lag = 2ω max(0, v_BT − v) + ω² max(0, G_lag − g_lag)` (`lag_accel`); this may
//!    exceed the car-following acceleration but not its hard limits: IDM behind FT with
//!    zero time headway, and for FO the acceleration that still leaves FO's minimum gap
//!    when the box leaves FO's lane (`clearance_accel`), nor the driver's maximum
//!    acceleration.
//! 5. **Yielding to a closing BT in timing** (Hidas 2005's forced and cooperative changes;
//!    MOBIL's safety criterion used as a continuous measure). Until its centre has crossed
//!    the lane marking, the LC slows its lateral move when BT would have to brake harder
//!    than the driver tolerates (`hesitation_target`); the rate multiplier follows its
//!    target with a time constant of `hesitation_time_s`.
//!
//! The sensitivities are driver-specific (traits drawn once per vehicle from a random
//! stream of its own, `Traits`, so the IDM and MOBIL parameters stay those of the
//! leader-only run) and depend on the conditions at the start of the move, i.e. in stage 1:
//! the desire `d` (MOBIL's margin, which sets the relaxation, the critical gaps and the
//! tolerance of BT's braking) and the response frequency `ω`, scaled by the lag time gap in
//! the stimulus–sensitivity form of the GM family used by Ahmed (1999) and Toledo et al.
//! (2007), `ω = ω_n (τ_ref / τ_lag)^γ` (`response_frequency`). The effects of the
//! surrounding vehicles' speeds on the outcome therefore differ from driver to driver.
//!
//! References: Ahmed, Ben-Akiva, Koutsopoulos & Mishalani (1996), Models of freeway lane
//! changing and gap acceptance behavior, ISTTT 13, 501–515; Ahmed (1999), Modeling drivers'
//! acceleration and lane changing behavior, PhD thesis, MIT; Choudhury, Ben-Akiva, Toledo,
//! Lee & Rao (2007), Modeling cooperative lane changing and forced merging behavior, TRB
//! 86th Annual Meeting; Hidas (2005), Modelling vehicle interactions in microscopic
//! simulation of merging and weaving, Transportation Research Part C 13(1), 37–62; Kesting,
//! Treiber & Helbing (2007), General lane-changing model MOBIL for car-following models,
//! Transportation Research Record 1999, 86–94; Laval & Leclercq (2008), Microscopic modeling
//! of the relaxation phenomenon using a macroscopic lane-changing model, Transportation
//! Research Part B 42(6), 511–522; Schakel, Knoop & van Arem (2012), Integrated lane change
//! model with relaxation and synchronization, Transportation Research Record 2316, 47–57;
//! Toledo, Koutsopoulos & Ben-Akiva (2007), Integrated driving behavior modeling,
//! Transportation Research Part C 15(2), 96–112; Toledo, Koutsopoulos & Ben-Akiva (2009),
//! Estimation of an integrated driving behavior model, Transportation Research Part C
//! 17(4), 365–380; Zheng (2014), Recent developments and research needs in modeling lane
//! changing, Transportation Research Part B 60, 16–32.
//!
//! The functional forms come from these papers; the coefficients are ours (the papers
//! estimate theirs on other roads and with other car-following models), chosen to be
//! plausible for free-flowing motorway traffic and checked only against highD 01's
//! published statistics ([`crate::calibration_table`]). Nothing here is tuned to any
//! estimator's result.

use std::str::FromStr;

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::config::Dist;
use crate::driver::{Driver, idm};

/// How lane changers drive during stages 1 and 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriverBehaviour {
    /// MOBIL decides, the move starts at once, and the lane changer only follows its
    /// leaders (IDM on FO while its box is in the original lane, on FT from the start of
    /// the move). The negative control: BT has no influence on the lane changer.
    #[default]
    LeaderOnly,
    /// Preparation, gap acceptance, synchronisation, headway relaxation, response to BT
    /// and yielding to BT ([`ReactiveConfig`]).
    Reactive,
}

impl DriverBehaviour {
    /// Both behaviours, leader-only first.
    pub const ALL: [DriverBehaviour; 2] = [DriverBehaviour::LeaderOnly, DriverBehaviour::Reactive];

    /// The name used in configurations and on the command line (`leader-only`, `reactive`).
    pub fn name(self) -> &'static str {
        match self {
            DriverBehaviour::LeaderOnly => "leader-only",
            DriverBehaviour::Reactive => "reactive",
        }
    }

    pub fn is_leader_only(&self) -> bool {
        *self == DriverBehaviour::LeaderOnly
    }
}

impl FromStr for DriverBehaviour {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        DriverBehaviour::ALL
            .into_iter()
            .find(|b| b.name() == s.trim())
            .ok_or_else(|| {
                SimError::Config(format!(
                    "unknown driver behaviour `{s}` (expected leader-only or reactive)"
                ))
            })
    }
}

/// Parameters of the reactive behaviour (unused by leader-only). Dimensionless unless a
/// unit is given; `Dist` fields are drawn once per driver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ReactiveConfig {
    /// MOBIL margin (incentive minus threshold, m/s²) at which the desire reaches 1:
    /// `d = clamp(margin / desire_scale, 0, 1)`.
    pub desire_scale: f64,
    /// Subtracted from every reactive driver's MOBIL switching threshold Δa_th (m/s², the
    /// result floored at 0). Preparation, gap acceptance and abandoned plans turn some of
    /// MOBIL's choices into no lane change; this offset is the one parameter fitted so that
    /// the reactive drivers change lanes as often as highD 01's (the calibration table),
    /// as each lane-change model is calibrated on its own.
    pub threshold_offset: f64,
    /// Minimum preparation time `t_prep` between MOBIL's choice and the lateral move (s).
    pub prep_time: Dist,
    /// A plan is kept while MOBIL's margin for its lane stays above `−plan_hysteresis`
    /// (m/s²): a driver does not drop a decision at the first dip of the incentive.
    pub plan_hysteresis: f64,
    /// A plan not started after this long is abandoned (s); the driver then waits one
    /// cooldown before the next decision.
    pub max_wait_s: f64,
    /// Critical lead time gap `τ_lead` at zero relative speed and zero desire (s).
    pub lead_critical_headway_s: f64,
    /// Critical lag time gap `τ_lag` at zero relative speed and zero desire (s).
    pub lag_critical_headway_s: f64,
    /// `β_lead`: growth of ln τ_lead per m/s by which the LC is faster than FT (s/m).
    pub lead_speed_coef: f64,
    /// `β_lag`: growth of ln τ_lag per m/s by which BT is faster than the LC (s/m).
    pub lag_speed_coef: f64,
    /// `β_open`: fall of ln τ per m/s by which the gap opens (FT faster than the LC, or BT
    /// slower), for both gaps (s/m).
    pub opening_speed_coef: f64,
    /// `σ`: weight of the driver's standard-normal gap-acceptance trait `ν` in ln τ (the
    /// driver-specific term of Toledo et al. 2009).
    pub critical_gap_sd: f64,
    /// `c_d`: ln τ is lowered by `c_d d` (an eager driver accepts smaller gaps).
    pub desire_gap_reduction: f64,
    /// `ρ`: at desire `d` the IDM time headway to FO and FT is `T (1 − ρ d)`.
    pub headway_relaxation: f64,
    /// Time over which the headway returns to `T` after the move (s).
    pub relaxation_time_s: f64,
    /// Largest deceleration for synchronising with FT while preparing (m/s²; done with
    /// comfortable braking, not with the driver's full `b`).
    pub max_sync_decel: f64,
    /// Response frequency `ω_n` of the driver's reaction to BT during the move (rad/s).
    pub response_frequency: Dist,
    /// `γ`: the response frequency scales as `(τ_ref / τ_lag)^γ` with the lag time gap at
    /// the start of the move.
    pub lag_sensitivity_exponent: f64,
    /// `τ_ref` of that scaling (s).
    pub lag_reference_headway_s: f64,
    /// Deceleration of BT (m/s²) that the driver tolerates at zero desire before it slows
    /// its lateral move; at desire `d` it tolerates `(1 + d)` times as much.
    pub hesitation_decel: Dist,
    /// Smallest lateral rate multiplier when yielding (at BT's safe deceleration).
    pub hesitation_min_rate: f64,
    /// Time constant of the lateral rate multiplier (s).
    pub hesitation_time_s: f64,
}

impl Default for ReactiveConfig {
    fn default() -> Self {
        ReactiveConfig {
            desire_scale: 1.0,
            threshold_offset: 0.15,
            prep_time: Dist::new(0.6, 0.3, 0.2, 2.0),
            plan_hysteresis: 0.5,
            max_wait_s: 8.0,
            lead_critical_headway_s: 0.3,
            lag_critical_headway_s: 0.4,
            lead_speed_coef: 0.1,
            lag_speed_coef: 0.15,
            opening_speed_coef: 0.1,
            critical_gap_sd: 0.3,
            desire_gap_reduction: 0.5,
            headway_relaxation: 0.4,
            relaxation_time_s: 4.0,
            max_sync_decel: 1.0,
            response_frequency: Dist::new(0.15, 0.05, 0.05, 0.3),
            lag_sensitivity_exponent: 0.5,
            lag_reference_headway_s: 1.5,
            hesitation_decel: Dist::new(1.0, 0.4, 0.2, 2.5),
            hesitation_min_rate: 0.3,
            hesitation_time_s: 0.5,
        }
    }
}

impl ReactiveConfig {
    pub fn is_default(&self) -> bool {
        *self == ReactiveConfig::default()
    }

    /// Checks every value (called by [`crate::SimConfig::validate`]).
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |m: &str| Err(SimError::Config(format!("reactive.{m}")));
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        for (name, d) in [
            ("prep_time", &self.prep_time),
            ("response_frequency", &self.response_frequency),
            ("hesitation_decel", &self.hesitation_decel),
        ] {
            let ok = [d.mean, d.sd, d.min, d.max].iter().all(|v| v.is_finite())
                && d.sd >= 0.0
                && d.min <= d.max;
            if !ok {
                return bad(&format!(
                    "{name}: need finite mean/sd/min/max with sd >= 0 and min <= max"
                ));
            }
        }
        if !(self.threshold_offset.is_finite() && (0.0..=2.0).contains(&self.threshold_offset)) {
            return bad("threshold_offset must lie in [0, 2] m/s²");
        }
        if !pos(self.desire_scale) {
            return bad("desire_scale must be positive");
        }
        if self.prep_time.min < 0.0 || !pos(self.max_wait_s) || !nonneg(self.plan_hysteresis) {
            return bad("prep_time and plan_hysteresis must be >= 0 and max_wait_s positive");
        }
        if !pos(self.lead_critical_headway_s) || !pos(self.lag_critical_headway_s) {
            return bad("critical headways must be positive");
        }
        let coefs = [
            self.lead_speed_coef,
            self.lag_speed_coef,
            self.opening_speed_coef,
            self.critical_gap_sd,
            self.desire_gap_reduction,
            self.lag_sensitivity_exponent,
        ];
        if !coefs.iter().all(|&c| nonneg(c) && c <= 5.0) {
            return bad(
                "speed coefficients, critical_gap_sd, desire_gap_reduction and \
                 lag_sensitivity_exponent must lie in [0, 5]",
            );
        }
        if !(0.0..0.9).contains(&self.headway_relaxation) || !pos(self.relaxation_time_s) {
            return bad(
                "headway_relaxation must lie in [0, 0.9) and relaxation_time_s be positive",
            );
        }
        if self.response_frequency.min <= 0.0 || self.response_frequency.max > 3.0 {
            return bad("response_frequency must lie in (0, 3] rad/s");
        }
        if !pos(self.lag_reference_headway_s) || !pos(self.max_sync_decel) {
            return bad("lag_reference_headway_s and max_sync_decel must be positive");
        }
        if self.hesitation_decel.min <= 0.0
            || !(self.hesitation_min_rate > 0.0 && self.hesitation_min_rate <= 1.0)
            || !pos(self.hesitation_time_s)
        {
            return bad(
                "hesitation_decel must be positive, hesitation_min_rate in (0, 1] and \
                 hesitation_time_s positive",
            );
        }
        Ok(())
    }
}

/// One driver's reactive traits, drawn once from the vehicle's reactive random stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Traits {
    /// Gap-acceptance trait ν (standard normal).
    pub nu: f64,
    /// Minimum preparation time (s).
    pub prep_s: f64,
    /// Response frequency ω_n (rad/s).
    pub omega: f64,
    /// Tolerated deceleration of BT at zero desire (m/s²).
    pub hes_decel: f64,
}

impl Traits {
    pub fn draw(cfg: &ReactiveConfig, rng: &mut ChaCha8Rng) -> Traits {
        let mut z = || -> f64 { StandardNormal.sample(rng) };
        let nu = z().clamp(-3.0, 3.0);
        Traits {
            nu,
            prep_s: cfg.prep_time.at(z()),
            omega: cfg.response_frequency.at(z()),
            hes_decel: cfg.hesitation_decel.at(z()),
        }
    }
}

/// Lane-change desire from MOBIL's margin (incentive minus threshold):
/// `d = clamp(margin / desire_scale, 0, 1)`.
pub(crate) fn desire(cfg: &ReactiveConfig, margin: f64) -> f64 {
    (margin / cfg.desire_scale).clamp(0.0, 1.0)
}

/// Factor on the IDM time headway during stages 1 and 2: `1 − ρ d`.
pub(crate) fn headway_factor(cfg: &ReactiveConfig, desire: f64) -> f64 {
    1.0 - cfg.headway_relaxation * desire
}

/// Headway factor `elapsed_s` after the end of the move: linear from `at_end` back to 1
/// over the relaxation time (Laval & Leclercq 2008 relax the accepted short gap at a
/// constant rate).
pub(crate) fn relaxed_factor(cfg: &ReactiveConfig, at_end: f64, elapsed_s: f64) -> f64 {
    let u = (elapsed_s / cfg.relaxation_time_s).clamp(0.0, 1.0);
    at_end + (1.0 - at_end) * u
}

/// Critical lead and lag gaps (m, bumper to bumper), the log-linear form of Toledo et al.
/// (2009) in time-gap units:
///
/// `G_lead = s0 + v τ_lead0 exp(β_lead max(0, v − v_FT) − β_open max(0, v_FT − v) + σ ν − c_d d)`,
/// `G_lag = s0_BT + v_BT τ_lag0 exp(β_lag max(0, v_BT − v) − β_open max(0, v − v_BT) + σ ν − c_d d)`
///
/// (a closing gap asks for more room, an opening one for less).
pub(crate) fn critical_gaps(
    cfg: &ReactiveConfig,
    tr: &Traits,
    desire: f64,
    (v, s0): (f64, f64),
    ft_v: f64,
    (bt_v, bt_s0): (f64, f64),
) -> (f64, f64) {
    let common = cfg.critical_gap_sd * tr.nu - cfg.desire_gap_reduction * desire;
    let rel = |closing: f64, beta: f64| {
        beta * closing.max(0.0) - cfg.opening_speed_coef * (-closing).max(0.0)
    };
    let tau_lead =
        cfg.lead_critical_headway_s * (rel(v - ft_v, cfg.lead_speed_coef) + common).exp();
    let tau_lag = cfg.lag_critical_headway_s * (rel(bt_v - v, cfg.lag_speed_coef) + common).exp();
    (s0 + v * tau_lead, bt_s0 + bt_v * tau_lag)
}

/// Response frequency for the move: `ω = ω_n clamp((τ_ref / τ_lag)^γ, 1/2, 2)` with the lag
/// time gap `τ_lag = gap_BT / v_BT` at the start of the move (the GM stimulus–sensitivity
/// form: the closer BT, the stronger the response to it).
pub(crate) fn response_frequency(cfg: &ReactiveConfig, omega_n: f64, lag_time_gap: f64) -> f64 {
    let ratio = cfg.lag_reference_headway_s / lag_time_gap.max(0.05);
    omega_n * ratio.powf(cfg.lag_sensitivity_exponent).clamp(0.5, 2.0)
}

/// Synchronisation with FT while preparing: IDM behind FT (with the relaxed headway in
/// `drv`), braking at most `max_sync_decel`. `ft` is (gap to FT's rear, FT's speed).
pub(crate) fn sync_accel(cfg: &ReactiveConfig, drv: &Driver, v: f64, ft: (f64, f64)) -> f64 {
    idm(drv, v, Some((ft.0, v - ft.1))).max(-drv.b.min(cfg.max_sync_decel))
}

/// The lane changer's acceleration in response to BT during the move:
/// `a_lag = 2ω max(0, v_BT − v) + ω² max(0, G_lag − g_lag)` (≥ 0; 0 when BT is slower and
/// outside the critical lag gap). `bt` is (lag gap, BT's speed).
pub(crate) fn lag_accel(omega: f64, v: f64, bt: (f64, f64), critical_lag_gap: f64) -> f64 {
    let (gap, bt_v) = bt;
    2.0 * omega * (bt_v - v).max(0.0) + omega * omega * (critical_lag_gap - gap).max(0.0)
}

/// Progress `τ` of the minimum-jerk profile at which it reaches `p` (bisection; `p` in
/// [0, 1]).
pub(crate) fn min_jerk_inverse(p: f64) -> f64 {
    let p = p.clamp(0.0, 1.0);
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if crate::driver::min_jerk(mid).0 < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The hard limit FO sets during the move: the largest constant acceleration that still
/// leaves the minimum gap `s0` to FO when the LC's box leaves FO's lane `t_clear` seconds
/// from now (FO at constant speed): `2 (g − s0 + (v_FO − v) t_clear) / t_clear²`.
pub(crate) fn clearance_accel(gap: f64, v: f64, fo_v: f64, t_clear: f64, s0: f64) -> f64 {
    let t = t_clear.max(0.5);
    2.0 * (gap - s0 + (fo_v - v) * t) / (t * t)
}

/// Deceleration BT would need behind the LC (m/s², positive = braking): MOBIL's safety
/// measure, from BT's own IDM.
pub(crate) fn lag_braking(bt: &Driver, bt_v: f64, gap: f64, lc_v: f64) -> f64 {
    (-idm(bt, bt_v, Some((gap, bt_v - lc_v)))).max(0.0)
}

/// Target of the lateral rate multiplier while the LC's centre is still in its original
/// lane: 1 while BT's required braking is below the tolerated `b_ok = hes_decel (1 + d)`,
/// falling linearly to `hesitation_min_rate` at MOBIL's safe deceleration.
pub(crate) fn hesitation_target(
    cfg: &ReactiveConfig,
    hes_decel: f64,
    desire: f64,
    bt_braking: f64,
    safe_decel: f64,
) -> f64 {
    let b_ok = (hes_decel * (1.0 + desire)).min(0.9 * safe_decel);
    let u = ((bt_braking - b_ok) / (safe_decel - b_ok)).clamp(0.0, 1.0);
    1.0 - (1.0 - cfg.hesitation_min_rate) * u
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn drv() -> Driver {
        Driver {
            v0: 36.0,
            t_headway: 1.0,
            s0: 2.0,
            a: 1.5,
            b: 2.5,
            politeness: 0.3,
            threshold: 1.0,
            bias: 0.3,
            lc_duration: 5.0,
            wander_amp: 0.0,
            wander_omega: 0.1,
            wander_phase: 0.0,
        }
    }

    #[test]
    fn names_parse_and_the_default_is_leader_only() {
        for b in DriverBehaviour::ALL {
            assert_eq!(b.name().parse::<DriverBehaviour>().unwrap(), b);
            let json = serde_json::to_string(&b).unwrap();
            assert_eq!(json, format!("\"{}\"", b.name()));
        }
        assert!("both".parse::<DriverBehaviour>().is_err());
        assert!(DriverBehaviour::default().is_leader_only());
        ReactiveConfig::default().validate().unwrap();
        assert!(ReactiveConfig::default().is_default());
    }

    #[test]
    fn invalid_parameters_are_refused() {
        let bad = [
            ReactiveConfig {
                desire_scale: 0.0,
                ..ReactiveConfig::default()
            },
            ReactiveConfig {
                headway_relaxation: 0.95,
                ..ReactiveConfig::default()
            },
            ReactiveConfig {
                response_frequency: Dist::new(0.2, 0.1, -0.2, 0.8),
                ..ReactiveConfig::default()
            },
            ReactiveConfig {
                lag_speed_coef: f64::NAN,
                ..ReactiveConfig::default()
            },
            ReactiveConfig {
                hesitation_min_rate: 0.0,
                ..ReactiveConfig::default()
            },
        ];
        for c in bad {
            assert!(matches!(c.validate(), Err(SimError::Config(_))), "{c:?}");
        }
    }

    #[test]
    fn critical_gaps_grow_with_closing_speed_and_shrink_with_desire() {
        let cfg = ReactiveConfig::default();
        let tr = Traits {
            nu: 0.0,
            prep_s: 1.0,
            omega: 0.3,
            hes_decel: 1.0,
        };
        let at = |d: f64, ft_v: f64, bt_v: f64| {
            critical_gaps(&cfg, &tr, d, (30.0, 2.0), ft_v, (bt_v, 2.0))
        };
        let (lead0, lag0) = at(0.0, 30.0, 30.0);
        assert!((lead0 - (2.0 + 30.0 * 0.3)).abs() < 1e-12);
        assert!((lag0 - (2.0 + 30.0 * 0.4)).abs() < 1e-12);
        // a slower FT or a faster BT asks for more room, an opening gap for less
        assert!(at(0.0, 25.0, 30.0).0 > lead0);
        assert!(at(0.0, 35.0, 30.0).0 < lead0);
        assert!(at(0.0, 30.0, 25.0).1 < lag0);
        assert!(at(0.0, 30.0, 35.0).1 > lag0 + 35.0 * 0.4 * 0.5);
        // desire lowers both
        let (lead1, lag1) = at(1.0, 30.0, 30.0);
        assert!(lead1 < lead0 && lag1 < lag0);
        // the driver trait scales both the same way
        let bold = Traits { nu: -1.0, ..tr };
        let (lb, gb) = critical_gaps(&cfg, &bold, 0.0, (30.0, 2.0), 30.0, (30.0, 2.0));
        assert!(lb < lead0 && gb < lag0);
    }

    #[test]
    fn synchronisation_holds_back_behind_a_slower_ft_with_comfortable_braking() {
        let cfg = ReactiveConfig::default();
        let d = drv();
        // far ahead and faster: nothing to synchronise with beyond the free road
        let free = sync_accel(&cfg, &d, 30.0, (200.0, 34.0));
        assert!(free > 0.0 && free <= d.a);
        // close and slower: brake, but only up to the synchronisation limit
        let close = sync_accel(&cfg, &d, 30.0, (8.0, 24.0));
        assert_eq!(close, -cfg.max_sync_decel);
        let mid = sync_accel(&cfg, &d, 30.0, (40.0, 29.0));
        assert!(mid > close && mid < free, "{mid}");
    }

    #[test]
    fn the_response_to_bt_grows_with_its_closing_speed_and_intrusion() {
        // no response to a slower BT outside the critical lag gap
        assert_eq!(lag_accel(0.3, 30.0, (40.0, 28.0), 20.0), 0.0);
        // a faster BT: 2ω per m/s of closing speed
        let a1 = lag_accel(0.3, 30.0, (40.0, 32.0), 20.0);
        assert!((a1 - 1.2).abs() < 1e-12, "{a1}");
        // inside the critical gap: ω² per m of intrusion on top
        let a2 = lag_accel(0.3, 30.0, (10.0, 32.0), 20.0);
        assert!((a2 - (1.2 + 0.09 * 10.0)).abs() < 1e-12, "{a2}");
        // a stronger responder reacts more
        assert!(lag_accel(0.5, 30.0, (40.0, 32.0), 20.0) > a1);
    }

    #[test]
    fn the_clearance_limit_leaves_the_minimum_gap_when_the_box_leaves_the_lane() {
        // inverse of the profile
        for p in [0.0, 0.1, 0.5, 0.76, 1.0] {
            let tau = min_jerk_inverse(p);
            assert!((crate::driver::min_jerk(tau).0 - p).abs() < 1e-6, "{p}");
        }
        // with a = clearance_accel the gap after t_clear is exactly s0
        let (gap, v, fo_v, t, s0) = (30.0, 32.0, 28.0, 2.0, 2.0);
        let a = clearance_accel(gap, v, fo_v, t, s0);
        let end = gap + (fo_v - v) * t - 0.5 * a * t * t;
        assert!((end - s0).abs() < 1e-9, "{end}");
        // a far FO or an almost cleared lane hardly limits; a close, slow one does
        assert!(clearance_accel(80.0, 30.0, 30.0, 2.0, 2.0) > 10.0);
        assert!(clearance_accel(6.0, 30.0, 25.0, 3.0, 2.0) < -2.0);
    }

    #[test]
    fn sensitivity_scales_with_the_lag_gap() {
        let cfg = ReactiveConfig::default();
        let at = |tau: f64| response_frequency(&cfg, 0.3, tau);
        assert!((at(1.5) - 0.3).abs() < 1e-12);
        assert!(at(0.75) > at(1.5) && at(1.5) > at(3.0));
        assert_eq!(at(0.01), 0.6);
        assert_eq!(at(100.0), 0.15);
    }

    #[test]
    fn hesitation_starts_at_the_tolerated_braking_and_is_bounded() {
        let cfg = ReactiveConfig::default();
        let h = |b: f64, d: f64| hesitation_target(&cfg, 1.0, d, b, 3.0);
        assert_eq!(h(0.5, 0.0), 1.0);
        assert_eq!(h(1.0, 0.0), 1.0);
        assert!(h(2.0, 0.0) < 1.0 && h(2.0, 0.0) > cfg.hesitation_min_rate);
        assert!((h(3.0, 0.0) - cfg.hesitation_min_rate).abs() < 1e-12);
        assert!((h(9.0, 0.0) - cfg.hesitation_min_rate).abs() < 1e-12);
        // an eager driver tolerates more before yielding
        assert!(h(1.8, 1.0) > h(1.8, 0.0));
        // BT's braking from its IDM: a close, fast BT brakes, a far slow one does not
        let d = drv();
        assert!(lag_braking(&d, 34.0, 10.0, 28.0) > 3.0);
        assert_eq!(lag_braking(&d, 25.0, 80.0, 30.0), 0.0);
    }

    #[test]
    fn relaxation_and_desire_are_bounded() {
        let cfg = ReactiveConfig::default();
        assert_eq!(desire(&cfg, -0.3), 0.0);
        assert_eq!(desire(&cfg, 0.5), 0.5);
        assert_eq!(desire(&cfg, 3.0), 1.0);
        let f = headway_factor(&cfg, 1.0);
        assert!((f - 0.6).abs() < 1e-12);
        assert_eq!(relaxed_factor(&cfg, f, 0.0), f);
        assert!((relaxed_factor(&cfg, f, 2.0) - 0.8).abs() < 1e-12);
        assert_eq!(relaxed_factor(&cfg, f, 10.0), 1.0);
    }

    #[test]
    fn traits_are_drawn_within_their_bounds() {
        let cfg = ReactiveConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let t = Traits::draw(&cfg, &mut rng);
            assert!((-3.0..=3.0).contains(&t.nu));
            assert!((cfg.prep_time.min..=cfg.prep_time.max).contains(&t.prep_s));
            assert!(t.omega > 0.0 && t.hes_decel > 0.0);
        }
    }
}
