//! The reproduction report's comparison of the two surrounding-vehicle rules: the paper's
//! (FO / FT / BT fixed at the start of the manoeuvre, `ExtractConfig::consistency_checks`
//! false, the default) and the strict one (every SV keeps its role up to `t_e + 1 s`):
//! the valid cases and the DML ATE of every treatment under each, on the same recordings
//! ([`cautraj_pipeline::reproduce::compare_rules`] estimates them).

use cautraj_pipeline::reproduce::{MIN_STRICT_CASES as MIN_CASES, RuleComparison};

use crate::report::{Report, num};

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
