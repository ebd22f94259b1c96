//! The causal-prior experiment's section of the reproduction report: the arms table of
//! every driver behaviour and information setting, and two box plots per behaviour (per
//! case, and every sample pooled). The experiment itself runs in
//! `cautraj_pipeline::experiment`.

use std::path::Path;

use anyhow::Result;
use cautraj_pipeline::ArmsRun;

use crate::figures::{self, BoxGroup};
use crate::report::{Report, num};

/// The paper's figures for the comparison (section V): maximum position deviation 1.2 m
/// (baseline) against 0.2 m (causal), mean lateral-speed deviation 0.3 against 0.12 m/s.
const PAPER_NOTE: &str = "The paper reports, for its causal MPC against its baseline, a maximum position deviation of 1.2 m → 0.2 m and a mean lateral-speed deviation of 0.3 → 0.12 m/s; its baseline is not ours (ours is tuned to be human-like before any prior is added).";

/// Writes `planning_arms.json` (every run, with the per-case deviations) into `dir`.
pub fn write_json(dir: &Path, runs: &[ArmsRun]) -> Result<()> {
    let json = serde_json::to_vec_pretty(runs)?;
    cautraj_ingest::output::write_atomic(&dir.join("planning_arms.json"), |f| {
        std::io::Write::write_all(f, &json).map_err(|e| e.to_string())
    })?;
    Ok(())
}

/// Adds the experiment's section to `r`.
pub fn report_section(r: &mut Report, runs: &[ArmsRun]) -> Result<()> {
    r.h(
        2,
        "Does causal knowledge make plans more human-like? (arms on held-out cases)",
    );
    r.p(format!(
        "Each driver behaviour's cases are split three ways (seeded): the DML analysis and the prior are fitted on the training split only, the eq. 41 gains are searched on the validation split, and every arm plans the same test cases. *av*: the planner knows what an automated vehicle knows at t_s (its state, the SVs replayed, the target lane's centre and the stage-1 mean speed as desired speed) but not where or how fast the human ends up; *destination*: it is also given the human's position and speed at the settling. Arms: *literal_mapping* α_i = β_i = the predicted normalised θ_i (gains 1, no tuning); *tuned* the gains the search takes (they stay 0 unless the grid minimum beats the baseline by {} paired standard errors on the validation split); *grid_min* the grid minimum's gains, taken or not; *uniform* those gains split equally; *permuted* predicted θ shuffled across the test cases; *oracle* the simulator's true per-case θ (uniform, permuted and oracle use the safe-gap grid minimum). The weights use θ in raw units (per m/s of each SV's longitudinal speed, in units of y), one unit for all three SVs, so eq. 41's normalisation w_i = |θ_i| / Σ|θ_k| compares like with like; it keeps the size of the effects relative to each other and drops their sign. p: two-sided paired sign test against the baseline on the per-case mean position deviation; *vs uniform*: the same against the uniform arm, i.e. what the weights' causal content adds beyond the extra eq. 41 terms themselves. {PAPER_NOTE}",
        cautraj_pipeline::ArmSettings::default().grid.min_improvement_se
    ));
    let o = |x: Option<f64>| x.map_or("–".to_string(), |p| format!("{p:.2e}"));
    for run in runs {
        let baseline = run.rows.first().map_or("tuned", |a| a.baseline.as_str());
        let grid = run.searches.first().map_or(String::new(), |(_, _, s)| {
            let list = |v: &[f64]| {
                v.iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            format!(
                " Gain grid: α0 ∈ {{{}}}, β0 ∈ {{{}}}.",
                list(&s.alpha_grid),
                list(&s.beta_grid)
            )
        });
        r.p(format!(
            "**{}** drivers, {} baseline: {} training, {} validation, {} test cases ({} with true effects).{grid}",
            run.behaviour, baseline, run.n_train, run.n_validation, run.n_test, run.n_with_truth
        ));
        let rows = run
            .rows
            .iter()
            .map(|a| {
                vec![
                    a.information.clone(),
                    a.arm.clone(),
                    a.target.clone().unwrap_or_else(|| "–".into()),
                    num(a.alpha0, 4),
                    num(a.beta0, 3),
                    a.n.to_string(),
                    num(a.pos_dev_max_median, 3),
                    num(a.pos_dev_mean_mean, 3),
                    num(a.lat_speed_dev_mean_mean, 3),
                    num(a.yaw_rate_std_mean, 4),
                    num(a.max_is_mean, 3),
                    num(a.pos_dev_mean_diff, 4),
                    a.closer_than_baseline.to_string(),
                    o(a.p_vs_baseline),
                    a.diff_vs_uniform.map_or("–".into(), |d| num(d, 4)),
                    o(a.p_vs_uniform),
                ]
            })
            .collect();
        r.table(
            &[
                "information",
                "arm",
                "target",
                "α0",
                "β0",
                "n",
                "max pos dev median (m)",
                "mean pos dev (m)",
                "mean lat-speed dev (m/s)",
                "yaw-rate std (rad/s)",
                "max IS mean",
                "Δ mean pos dev vs baseline (m)",
                "cases closer than baseline",
                "p",
                "Δ vs uniform (m)",
                "p vs uniform",
            ],
            rows,
        );
        let searches = run
            .searches
            .iter()
            .map(|(info, target, s)| {
                let (a, b, d) = s.grid_minimum.unwrap_or((f64::NAN, f64::NAN, f64::NAN));
                vec![
                    info.clone(),
                    target.clone(),
                    format!("{} / {}", num(a, 4), num(b, 3)),
                    num(d, 4),
                    s.baseline_deviation.map_or("–".into(), |v| num(v, 4)),
                    s.improvement_z.map_or("–".into(), |z| num(z, 2)),
                    format!("{} / {}", num(s.alpha0, 4), num(s.beta0, 3)),
                    match s.minimum_on_edge() {
                        (true, true) => "α0, β0".into(),
                        (true, false) => "α0".into(),
                        (false, true) => "β0".into(),
                        (false, false) => "–".to_string(),
                    },
                ]
            })
            .collect();
        let edges = run
            .searches
            .iter()
            .filter(|(_, _, s)| s.minimum_on_edge() != (false, false))
            .count();
        r.table(
            &[
                "information",
                "target",
                "grid minimum α0 / β0",
                "its mean pos dev (m)",
                "baseline (m)",
                "z",
                "taken α0 / β0",
                "minimum on the grid's edge",
            ],
            searches,
        );
        if edges > 0 {
            let wide = cautraj_pipeline::ArmSettings::default().wide_grid().grid;
            let is_wide = run
                .searches
                .first()
                .is_some_and(|(_, _, s)| s.alpha_grid == wide.alpha0 && s.beta_grid == wide.beta0);
            let wider = if is_wide {
                "This is already the wide grid; a wider one is `ArmSettings::grid` of the pipeline library."
            } else {
                "`cautraj reproduce --arm-grid wide` searches up to α0 = β0 = 3 (about twice the search time)."
            };
            r.p(format!(
                "{edges} of {} searches find their minimum on the largest gain of the grid, so larger gains may do better still: the tuned arms and the arms that take the safe-gap minimum's gains (uniform, permuted, oracle) may understate what the extra eq. 41 terms can do. {wider}",
                run.searches.len()
            ));
        }
        // one box per arm, one sample per information setting
        let infos: Vec<String> = {
            let mut v: Vec<String> = Vec::new();
            for a in &run.rows {
                if !v.contains(&a.information) {
                    v.push(a.information.clone());
                }
            }
            v
        };
        for (pooled, values, what) in [
            (
                false,
                &run.pos_dev_mean,
                "one value per test case (its mean)",
            ),
            (
                true,
                &run.pos_dev_samples,
                "every sample of every test case pooled",
            ),
        ] {
            arm_boxes(r, run, baseline, &infos, values, pooled, what)?;
        }
    }
    Ok(())
}

/// One box per arm, one sample per information setting.
fn arm_boxes(
    r: &mut Report,
    run: &ArmsRun,
    baseline: &str,
    infos: &[String],
    values: &[Vec<f64>],
    pooled: bool,
    what: &str,
) -> Result<()> {
    {
        let mut groups: Vec<BoxGroup> = Vec::new();
        for (a, dev) in run.rows.iter().zip(values) {
            let label = match &a.target {
                Some(t) if a.arm == "tuned" || a.arm == "grid_min" => format!("{} {t}", a.arm),
                _ => a.arm.clone(),
            };
            let k = infos.iter().position(|i| *i == a.information).unwrap_or(0);
            let g = match groups.iter_mut().find(|g| g.label == label) {
                Some(g) => g,
                None => {
                    groups.push(BoxGroup {
                        label: label.clone(),
                        samples: vec![Vec::new(); infos.len()],
                        marker: None,
                    });
                    groups.last_mut().expect("just pushed")
                }
            };
            g.samples[k] = dev.clone();
        }
        let series: Vec<&str> = infos.iter().map(String::as_str).collect();
        let svg = figures::box_plot(
            &format!(
                "Position deviation by arm ({}, {baseline} baseline{})",
                run.behaviour,
                if pooled {
                    ", pooled samples"
                } else {
                    ", per case"
                }
            ),
            "position deviation from the human (m)",
            &groups,
            &series,
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        r.figure(
            &format!(
                "arms_{}_{baseline}{}.svg",
                run.behaviour,
                if pooled { "_pooled" } else { "" }
            ),
            format!(
                "Fig. 12-style comparison of the arms ({} drivers, {baseline} baseline): {what}, per information setting",
                run.behaviour
            ),
            svg,
        );
    }
    Ok(())
}
