//! Properties of one QP: every constraint holds at the solution, slacks vanish when the
//! soft bounds are inactive, an infeasible start still gives a plan.
#![allow(clippy::needless_range_loop)]

use cautraj_mpc::{
    Bicycle, ExtraStateCost, Formulation, Input, Limits, Mpc, MpcConfig, MpcQp, QpData, QpSolution,
    SolverConfig, State,
};
use proptest::prelude::*;

const TOL: f64 = 1e-6;

#[derive(Debug, Clone)]
struct Case {
    cfg: MpcConfig,
    x0: State,
    u_prev: Input,
    refs: Vec<State>,
    ubar: Vec<Input>,
}

fn solve(
    case: &Case,
    extra: &[ExtraStateCost],
) -> (QpSolution, Vec<cautraj_mpc::Linearisation>, usize) {
    let m = Bicycle::new(case.cfg.wheelbase);
    let xbar = m.rollout(&case.x0, &case.ubar, case.cfg.dt);
    let lin: Vec<_> = (0..case.cfg.horizon)
        .map(|t| m.linearise(&xbar[t], &case.ubar[t], case.cfg.dt))
        .collect();
    let mut qp = MpcQp::new(&case.cfg).unwrap();
    let data = QpData {
        x0: case.x0,
        u_prev: case.u_prev,
        lin: &lin,
        refs: &case.refs,
        ubar: &case.ubar,
        extra,
    };
    let sol = qp.solve(&data);
    let viol = qp.pattern_violations();
    (sol, lin, viol)
}

/// Check every constraint of eqs. 36–40 (and the rate limits) at a solution.
fn check_constraints(
    case: &Case,
    sol: &QpSolution,
    lin: &[cautraj_mpc::Linearisation],
) -> Result<(), TestCaseError> {
    let l = &case.cfg.limits;
    let t_h = case.cfg.horizon;
    prop_assert_eq!(sol.inputs.len(), t_h);
    prop_assert_eq!(sol.states.len(), t_h);
    prop_assert_eq!(sol.slacks.len(), t_h);
    let rate = l.max_steer_rate * case.cfg.dt;
    let mut prev = case.x0;
    let mut prev_d = case.u_prev[1];
    for t in 0..t_h {
        let u = sol.inputs[t];
        let x = sol.states[t];
        let e = sol.slacks[t];
        prop_assert!(
            u[0] <= l.max_accel + TOL && u[0] >= -l.max_decel - TOL,
            "accel {}",
            u[0]
        );
        prop_assert!(u[1].abs() <= l.max_steer + TOL, "steer {}", u[1]);
        prop_assert!(
            (u[1] - prev_d).abs() <= rate + TOL,
            "rate {} at {t}",
            u[1] - prev_d
        );
        prop_assert!(e >= -TOL, "slack {e}");
        prop_assert!(
            x[2] <= l.max_speed + e + TOL && x[2] >= l.min_speed - e - TOL,
            "speed {} slack {e}",
            x[2]
        );
        prop_assert!(x[3].abs() <= l.max_yaw + e + TOL, "yaw {} slack {e}", x[3]);
        // eq. 36: the states follow the linear model
        let pred = lin[t].apply(&prev, &u);
        for k in 0..4 {
            prop_assert!(
                (pred[k] - x[k]).abs() <= 1e-6 * (1.0 + x[k].abs()),
                "dynamics t={t} k={k}"
            );
        }
        prev = x;
        prev_d = u[1];
    }
    Ok(())
}

/// Eq. 41 terms on every stage of `case`: weight `alpha` on the position and `beta` on the
/// speed, pulling toward the reference shifted by `dx` and `dv`.
fn eq41_terms(case: &Case, (alpha, beta, dx, dv): (f64, f64, f64, f64)) -> Vec<ExtraStateCost> {
    case.refs
        .iter()
        .map(|r| ExtraStateCost::with_x_v(alpha, r[0] + dx, beta, r[2] + dv))
        .collect()
}

fn arb_case(form: Formulation) -> impl Strategy<Value = Case> {
    (
        (0.0..45.0f64, -4.0..4.0f64, -0.5..0.5f64),
        (
            0.1..0.78f64,
            0.1..1.0f64,
            0.5..8.0f64,
            0.5..9.0f64,
            5.0..45.0f64,
            0.0..3.0f64,
            0.1..0.8f64,
        ),
        (-1.0..1.0f64, -1.0..1.0f64),
        (0.0..45.0f64, -4.0..4.0f64, -0.3..0.3f64, 1.5..4.0f64),
        (any::<bool>(), 0.0..2.0f64),
    )
        .prop_map(
            move |(
                (v0, y0, phi0),
                (st, rt, acc, dec, vmax, vmin, yaw),
                (fa, fd),
                (vr, yr, phr, wb),
                (eq, prox),
            )| {
                let limits = Limits {
                    max_steer: st,
                    max_steer_rate: rt,
                    max_accel: acc,
                    max_decel: dec,
                    min_speed: vmin,
                    max_speed: vmax.max(vmin),
                    max_yaw: yaw,
                };
                let mut cfg = MpcConfig {
                    wheelbase: wb,
                    limits,
                    solver: SolverConfig {
                        formulation: form,
                        equilibrate: eq,
                        ..SolverConfig::default()
                    },
                    ..MpcConfig::default()
                };
                cfg.iteration.prox_weight = [prox, prox];
                let u_prev = [if fa >= 0.0 { fa * acc } else { fa * dec }, fd * st];
                let x0 = [0.0, y0, v0, phi0];
                let refs = (1..=cfg.horizon)
                    .map(|t| [vr * 0.2 * t as f64, yr, vr, phr])
                    .collect();
                let ubar = vec![u_prev; cfg.horizon];
                Case {
                    cfg,
                    x0,
                    u_prev,
                    refs,
                    ubar,
                }
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 96,
        rng_seed: proptest::test_runner::RngSeed::Fixed(2026),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn condensed_solution_satisfies_every_constraint(case in arb_case(Formulation::Condensed)) {
        let (sol, lin, viol) = solve(&case, &[]);
        prop_assert_eq!(viol, 0);
        prop_assert!(sol.status.is_ok(), "status {:?}", sol.status);
        check_constraints(&case, &sol, &lin)?;
    }

    #[test]
    fn sparse_solution_satisfies_every_constraint(case in arb_case(Formulation::Sparse)) {
        let (sol, lin, viol) = solve(&case, &[]);
        prop_assert_eq!(viol, 0);
        prop_assert!(sol.status.is_ok(), "status {:?}", sol.status);
        check_constraints(&case, &sol, &lin)?;
    }

    #[test]
    fn formulations_agree(case in arb_case(Formulation::Sparse)) {
        // Far outside a soft bound the slack penalty dominates the objective and the
        // relative gap tolerance no longer pins the steering down; compare inside only.
        let l = &case.cfg.limits;
        prop_assume!(case.x0[2] <= l.max_speed && case.x0[2] >= l.min_speed && case.x0[3].abs() <= l.max_yaw);
        let (a, _, _) = solve(&case, &[]);
        let mut c2 = Case { cfg: case.cfg.clone(), x0: case.x0, u_prev: case.u_prev, refs: case.refs.clone(), ubar: case.ubar.clone() };
        c2.cfg.solver.formulation = Formulation::Condensed;
        let (b, _, _) = solve(&c2, &[]);
        prop_assert!(a.status.is_ok() && b.status.is_ok());
        // Agreement is limited by the relative gap tolerance (1e-8): when a soft bound is
        // active the slack penalty makes the objective ~1e4–1e5, and the weakly weighted
        // acceleration is then pinned to only ~1e-3.
        for (ua, ub) in a.inputs.iter().zip(&b.inputs) {
            prop_assert!((ua[0] - ub[0]).abs() < 5e-3 && (ua[1] - ub[1]).abs() < 5e-3, "{ua:?} vs {ub:?}: {:?} {} / {:?} {}", a.status, a.iterations, b.status, b.iterations);
        }
    }

    #[test]
    fn row_screening_is_exact(case in arb_case(Formulation::Condensed), eq in any::<bool>()) {
        let l = &case.cfg.limits;
        prop_assume!(case.x0[2] <= l.max_speed && case.x0[2] >= l.min_speed && case.x0[3].abs() <= l.max_yaw);
        let mut on = case.clone();
        on.cfg.solver.screen_rows = true;
        on.cfg.solver.equilibrate = eq;
        let mut off = on.clone();
        off.cfg.solver.screen_rows = false;
        let (a, _, _) = solve(&on, &[]);
        let (b, _, _) = solve(&off, &[]);
        prop_assert!(a.status.is_ok() && b.status.is_ok());
        prop_assert!(a.rows <= b.rows);
        for (ua, ub) in a.inputs.iter().zip(&b.inputs) {
            prop_assert!((ua[0] - ub[0]).abs() < 1e-3 && (ua[1] - ub[1]).abs() < 1e-3, "{ua:?} vs {ub:?}");
        }
    }

    #[test]
    fn the_unconstrained_shortcut_is_exact(
        case in arb_case(Formulation::Condensed),
        w in (0.0..3.0f64, 0.0..3.0f64, -3.0..3.0f64, -2.0..2.0f64),
    ) {
        let extra = eq41_terms(&case, w);
        let mut on = case.clone();
        on.cfg.solver.unconstrained_first = true;
        let mut off = case.clone();
        off.cfg.solver.unconstrained_first = false;
        let (a, lin, _) = solve(&on, &extra);
        let (b, _, _) = solve(&off, &extra);
        prop_assert!(a.status.is_ok() && b.status.is_ok(), "{:?} {:?}", a.status, b.status);
        prop_assert!(!b.unconstrained && b.iterations > 0);
        check_constraints(&on, &a, &lin)?;
        if a.unconstrained {
            // no constraint is active: clarabel's interior point reaches the same optimum
            prop_assert_eq!(a.iterations, 0);
            for (ua, ub) in a.inputs.iter().zip(&b.inputs) {
                prop_assert!((ua[0] - ub[0]).abs() < 1e-6 && (ua[1] - ub[1]).abs() < 1e-6, "{ua:?} vs {ub:?}");
            }
            prop_assert!(a.slacks.iter().all(|e| *e == 0.0));
        } else {
            // something is active (or H is not positive definite): clarabel solved it
            prop_assert!(a.iterations > 0);
            prop_assert_eq!(&a.inputs, &b.inputs);
        }
    }

    #[test]
    fn the_unconstrained_shortcut_agrees_with_clarabel_on_lane_changes(
        v0 in 8.0..35.0f64, dv in -1.5..1.5f64, y in -3.5..3.5f64, phi in -0.05..0.05f64,
        w in (0.0..3.0f64, 0.0..3.0f64, -3.0..3.0f64, -2.0..2.0f64),
        steer in -0.02..0.02f64,
    ) {
        // a lane-change-sized step of the default MPC (Table 4 limits), with eq. 41 terms
        let cfg = MpcConfig::default();
        let refs: Vec<State> = (1..=cfg.horizon).map(|t| [v0 * 0.2 * t as f64, y * t as f64 / 5.0, v0 + dv, phi]).collect();
        let case = Case { x0: [0.0, 0.0, v0, 0.0], u_prev: [0.0, steer], ubar: vec![[0.0, steer]; cfg.horizon], refs, cfg };
        let extra = eq41_terms(&case, w);
        let mut off = case.clone();
        off.cfg.solver.unconstrained_first = false;
        let (a, lin, _) = solve(&case, &extra);
        let (b, _, _) = solve(&off, &extra);
        prop_assert!(a.status.is_ok() && b.status.is_ok());
        check_constraints(&case, &a, &lin)?;
        prop_assert!(a.unconstrained || a.inputs == b.inputs);
        for (ua, ub) in a.inputs.iter().zip(&b.inputs) {
            prop_assert!((ua[0] - ub[0]).abs() < 1e-6 && (ua[1] - ub[1]).abs() < 1e-6, "{ua:?} vs {ub:?}");
        }
    }

    #[test]
    fn slacks_vanish_when_soft_bounds_are_inactive(
        v0 in 8.0..30.0f64, dv in -2.0..2.0f64, y in -1.0..1.0f64, phi in -0.05..0.05f64,
        form in prop_oneof![Just(Formulation::Sparse), Just(Formulation::Condensed)],
    ) {
        // speed stays within [v0 − 6, v0 + 6] ⊂ [0, 45] over 1 s; yaw references tiny
        let cfg = MpcConfig { limits: Limits { max_speed: 45.0, ..Limits::default() }, solver: SolverConfig { formulation: form, ..SolverConfig::default() }, ..MpcConfig::default() };
        let refs: Vec<State> = (1..=cfg.horizon).map(|t| [v0 * 0.2 * t as f64, y, v0 + dv, phi]).collect();
        let case = Case { x0: [0.0, 0.0, v0, 0.0], u_prev: [0.0, 0.0], ubar: vec![[0.0, 0.0]; cfg.horizon], refs, cfg };
        let (sol, lin, _) = solve(&case, &[]);
        prop_assert!(sol.status.is_ok());
        check_constraints(&case, &sol, &lin)?;
        for e in &sol.slacks {
            prop_assert!(e.abs() < 1e-6, "slack {e}");
        }
    }

    #[test]
    fn extra_state_cost_pulls_towards_its_target(
        v0 in 10.0..30.0f64, target in -5.0..5.0f64,
    ) {
        let cfg = MpcConfig::default();
        let refs: Vec<State> = (1..=cfg.horizon).map(|t| [v0 * 0.2 * t as f64, 0.0, v0, 0.0]).collect();
        let case = Case { x0: [0.0, 0.0, v0, 0.0], u_prev: [0.0, 0.0], ubar: vec![[0.0, 0.0]; cfg.horizon], refs, cfg };
        let (base, _, _) = solve(&case, &[]);
        let extra: Vec<ExtraStateCost> = (0..case.cfg.horizon).map(|_| ExtraStateCost::with_x_v(0.0, 0.0, 5.0, v0 + target)).collect();
        let (pulled, lin, _) = solve(&case, &extra);
        prop_assert!(pulled.status.is_ok());
        check_constraints(&case, &pulled, &lin)?;
        let vb = base.states.last().unwrap()[2];
        let vp = pulled.states.last().unwrap()[2];
        // the terminal speed moves towards v0 + target
        prop_assert!((vp - (v0 + target)).abs() <= (vb - (v0 + target)).abs() + 1e-9);
        if target.abs() > 0.5 {
            prop_assert!((vp - vb).abs() > 1e-3);
        }
    }
}

#[test]
fn start_above_the_speed_bound_still_plans() {
    for form in [Formulation::Sparse, Formulation::Condensed] {
        let cfg = MpcConfig {
            solver: SolverConfig {
                formulation: form,
                ..SolverConfig::default()
            },
            ..MpcConfig::default()
        };
        // 10 m/s above the bound: braking at the 6 m/s² limit cannot get below it in 1 s
        let v0 = cfg.limits.max_speed + 10.0;
        let refs: Vec<State> = (1..=cfg.horizon)
            .map(|t| [v0 * 0.2 * t as f64, 0.0, 30.0, 0.0])
            .collect();
        let mut mpc = Mpc::new(&cfg).unwrap();
        let r = mpc
            .step(&[0.0, 0.0, v0, 0.0], &[0.0, 0.0], &refs, &[])
            .unwrap();
        assert!(!r.stats.fallback, "{form:?}: {:?}", r.stats.status);
        assert!(r.stats.status.is_ok());
        assert!(r.stats.max_slack > 1.0, "slack {}", r.stats.max_slack);
        assert!(
            (r.input[0] + cfg.limits.max_decel).abs() < 1e-4,
            "brakes fully: {:?}",
            r.input
        );
        assert!(r.states.iter().flatten().all(|x| x.is_finite()));
    }
}

#[test]
fn infeasible_hard_constraints_fall_back_without_panic() {
    // previous steering far outside the bound: the rate limit and |δ| ≤ δmax cannot both hold
    let cfg = MpcConfig::default();
    let refs: Vec<State> = (1..=cfg.horizon)
        .map(|t| [4.0 * t as f64, 0.0, 20.0, 0.0])
        .collect();
    let mut mpc = Mpc::new(&cfg).unwrap();
    let r = mpc
        .step(&[0.0, 0.0, 20.0, 0.0], &[0.0, 1.4], &refs, &[])
        .unwrap();
    assert!(r.stats.fallback);
    assert!(!r.stats.status.is_ok());
    assert!(r.input.iter().all(|x| x.is_finite()));
    assert!(r.input[1].abs() <= cfg.limits.max_steer + 1e-12);
    // non-finite state: fallback, no NaN out
    let r = mpc
        .step(&[f64::NAN, 0.0, 20.0, 0.0], &[0.0, 0.0], &refs, &[])
        .unwrap();
    assert!(r.stats.fallback);
    assert!(r.input.iter().all(|x| x.is_finite()));
    // the controller recovers on good data
    let r = mpc
        .step(&[0.0, 0.0, 20.0, 0.0], &[0.0, 0.0], &refs, &[])
        .unwrap();
    assert!(!r.stats.fallback && r.stats.status.is_ok());
}

#[test]
fn wrong_lengths_are_errors_not_panics() {
    let cfg = MpcConfig::default();
    let mut mpc = Mpc::new(&cfg).unwrap();
    assert!(mpc.step(&[0.0; 4], &[0.0; 2], &[[0.0; 4]; 3], &[]).is_err());
    assert!(
        mpc.step(
            &[0.0; 4],
            &[0.0; 2],
            &[[0.0; 4]; 5],
            &[ExtraStateCost::default(); 2]
        )
        .is_err()
    );
}

/// A gentle reference leaves every bound inactive (closed form, no clarabel iteration); a
/// reference far ahead needs more than the acceleration bound allows, so clarabel solves
/// it and the bound is active.
#[test]
fn the_shortcut_is_taken_exactly_when_no_bound_is_active() {
    let cfg = MpcConfig::default();
    let v0 = 20.0;
    let case = |gain: f64| Case {
        x0: [0.0, 0.0, v0, 0.0],
        u_prev: [0.0, 0.0],
        ubar: vec![[0.0, 0.0]; cfg.horizon],
        refs: (1..=cfg.horizon)
            .map(|t| {
                let s = 0.2 * t as f64;
                [v0 * s + gain * s * s, 0.1 * s, v0 + 2.0 * gain * s, 0.0]
            })
            .collect(),
        cfg: cfg.clone(),
    };
    let (gentle, lin, _) = solve(&case(0.5), &[]);
    assert!(gentle.status.is_ok() && gentle.unconstrained, "{gentle:?}");
    assert_eq!(gentle.iterations, 0);
    check_constraints(&case(0.5), &gentle, &lin).unwrap();
    let (hard, lin, _) = solve(&case(40.0), &[]);
    assert!(hard.status.is_ok() && !hard.unconstrained, "{hard:?}");
    assert!(hard.iterations > 0);
    check_constraints(&case(40.0), &hard, &lin).unwrap();
    let a_max = cfg.limits.max_accel;
    assert!(
        hard.inputs.iter().any(|u| (u[0] - a_max).abs() < 1e-5),
        "the acceleration bound is active: {:?}",
        hard.inputs
    );
}
