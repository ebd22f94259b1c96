//! The reproduction report's comparison of the two surrounding-vehicle rules: the paper's
//! (FO / FT / BT fixed at the start of the manoeuvre, `ExtractConfig::consistency_checks`
//! false, the default) and the strict one (every SV keeps its role up to `t_e + 1 s`):
//! the valid cases and the DML ATE of every treatment under each, on the same recordings.

use anyhow::Result;
use cautraj_causal::{Analysis, CausalConfig};
use cautraj_core::table::TREATMENTS;
use cautraj_ingest::{Aggregate, Extraction, feature_table};
use cautraj_risk::{AnyField, InteractionStrength};
use serde::{Deserialize, Serialize};

use crate::effects::run_analysis;
use crate::report::{Report, num};

/// Fewest strict cases for which the effects are estimated.
const MIN_CASES: usize = 20;

pub use cautraj_pipeline::strict_rule as strict;

/// One treatment under both rules (DML, normalised scale and raw units).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RuleEffect {
    pub treatment: String,
    pub default_ate: f64,
    pub default_lower: f64,
    pub default_upper: f64,
    pub default_raw: f64,
    /// `None` when the strict rule leaves too few cases.
    pub strict_ate: Option<f64>,
    pub strict_lower: Option<f64>,
    pub strict_upper: Option<f64>,
    pub strict_raw: Option<f64>,
}

/// Valid cases and effects under both rules (part of `summary.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RuleComparison {
    pub default_valid: usize,
    pub strict_valid: usize,
    /// Cases the strict rule rejects as `sv_changed`.
    pub sv_changed: usize,
    pub effects: Vec<RuleEffect>,
}

/// Estimates the effects on the strict cases with the main analysis' settings (no
/// refuters) and sets them beside the default analysis.
pub fn compare(
    default_valid: usize,
    default: &Analysis,
    strict_ex: &Extraction,
    risk: &InteractionStrength<AnyField>,
    ccfg: &CausalConfig,
    quiet: bool,
) -> Result<RuleComparison> {
    let strict_an = if strict_ex.lane_changes.len() >= MIN_CASES {
        let table = feature_table(&strict_ex.lane_changes, Aggregate::Mean, Some(risk));
        let mut cfg = ccfg.clone();
        cfg.refute.placebo = 0;
        cfg.refute.random_common_cause = 0;
        cfg.refute.subset = 0;
        Some(run_analysis(&table, &[], &cfg, quiet)?)
    } else {
        None
    };
    let effects = TREATMENTS
        .iter()
        .filter_map(|t| {
            let d = default.get(t)?;
            let s = strict_an.as_ref().and_then(|a| a.get(t));
            Some(RuleEffect {
                treatment: t.to_string(),
                default_ate: d.dml.ate.estimate,
                default_lower: d.dml.ate.lower,
                default_upper: d.dml.ate.upper,
                default_raw: d.dml.ate_raw.estimate,
                strict_ate: s.map(|s| s.dml.ate.estimate),
                strict_lower: s.map(|s| s.dml.ate.lower),
                strict_upper: s.map(|s| s.dml.ate.upper),
                strict_raw: s.map(|s| s.dml.ate_raw.estimate),
            })
        })
        .collect();
    Ok(RuleComparison {
        default_valid,
        strict_valid: strict_ex.lane_changes.len(),
        sv_changed: strict_ex.rejection_counts()["sv_changed"],
        effects,
    })
}

/// The report section.
pub fn section(r: &mut Report, c: &RuleComparison) {
    r.h(
        3,
        "Surrounding vehicles: the paper's rule versus the strict rule",
    );
    r.p(format!(
        "The paper fixes FO, FT and BT at the start of the manoeuvre (the default). The strict rule (`consistency_checks: true`) also requires each of them to keep its role up to 1 s after the completion, and rejects the other cases as `sv_changed`: on the same recordings it keeps {} of the {} valid lane changes ({:.0} %; {} rejected as `sv_changed`). DML ATE [95 % CI] on each rule's own normalised scale (min–max over its cases), and raw (per unit of the treatment, in units of y), with the main analysis' settings and no refuters.",
        c.strict_valid,
        c.default_valid,
        100.0 * c.strict_valid as f64 / c.default_valid.max(1) as f64,
        c.sv_changed
    ));
    if c.effects.iter().all(|e| e.strict_ate.is_none()) {
        r.p(format!(
            "The strict rule leaves fewer than {MIN_CASES} cases: no effects estimated."
        ));
    }
    let ci = |e: f64, lo: f64, hi: f64| format!("{} [{}, {}]", num(e, 3), num(lo, 3), num(hi, 3));
    let rows = c
        .effects
        .iter()
        .map(|e| {
            vec![
                format!("`{}`", e.treatment),
                ci(e.default_ate, e.default_lower, e.default_upper),
                match (e.strict_ate, e.strict_lower, e.strict_upper) {
                    (Some(a), Some(l), Some(u)) => ci(a, l, u),
                    _ => "–".into(),
                },
                num(e.default_raw, 4),
                e.strict_raw.map_or("–".into(), |v| num(v, 4)),
            ]
        })
        .collect();
    r.table(
        &[
            "treatment",
            "DML ATE, paper's rule (default)",
            "DML ATE, strict rule",
            "raw, paper's rule",
            "raw, strict rule",
        ],
        rows,
    );
}
