//! One MPC step with iterated linearisation, fallback, and the closed loop around the plant.

use serde::{Deserialize, Serialize};

use crate::config::MpcConfig;
use crate::error::MpcError;
use crate::model::{Bicycle, Input, Linearisation, State};
use crate::qp::{ExtraStateCost, MpcQp, QpData, QpStatus};

/// Statistics of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QpStat {
    pub status: QpStatus,
    pub iterations: u32,
    /// The unconstrained minimiser was the optimum; clarabel was not called.
    pub unconstrained: bool,
    /// clarabel `solve()` (or unconstrained solve and row check) wall time, µs (timed
    /// here, not clarabel's own figure).
    pub solve_us: f64,
    /// Assembly + data update wall time, µs.
    pub update_us: f64,
    /// Σ|u − ū| of this iterate (0 when the solve failed).
    pub du: f64,
}

/// Statistics of one MPC step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    pub step: usize,
    /// Status of the iterate whose inputs were used, or of the last failed solve when the
    /// step fell back.
    pub status: QpStatus,
    pub fallback: bool,
    pub qps: Vec<QpStat>,
    /// Largest slack of the used plan (0 when the soft bounds were met).
    pub max_slack: f64,
}

/// Result of one MPC step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// Input to apply now (clamped to the hard bounds).
    pub input: Input,
    /// Planned inputs u_0..u_{T−1} and predicted states x_1..x_T (nonlinear rollout).
    pub inputs: Vec<Input>,
    pub states: Vec<State>,
    pub slacks: Vec<f64>,
    pub stats: StepStats,
}

/// The receding-horizon controller: keeps one reusable QP and the previous plan.
#[derive(Debug)]
pub struct Mpc {
    cfg: MpcConfig,
    model: Bicycle,
    qp: MpcQp,
    prev_plan: Option<Vec<Input>>,
    steps: usize,
    lin: Vec<Linearisation>,
}

/// Clamp that never panics (NaN maps into the interval, `lo > hi` gives `hi`).
fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    let x = if x.is_nan() { 0.0 } else { x };
    x.max(lo).min(hi)
}

impl Mpc {
    pub fn new(cfg: &MpcConfig) -> Result<Self, MpcError> {
        let qp = MpcQp::new(cfg)?;
        Ok(Self {
            cfg: cfg.clone(),
            model: Bicycle::new(cfg.wheelbase),
            qp,
            prev_plan: None,
            steps: 0,
            lin: Vec::with_capacity(cfg.horizon),
        })
    }

    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    pub fn model(&self) -> &Bicycle {
        &self.model
    }

    /// Forget the previous plan (start of a new scenario). The solver is kept.
    pub fn reset(&mut self) {
        self.prev_plan = None;
        self.steps = 0;
    }

    /// Clamp an input sequence to the hard bounds (accel, steer, steer rate from `u_prev`).
    fn clamp_plan(&self, plan: &mut [Input], u_prev: &Input) {
        let l = &self.cfg.limits;
        let rate = l.max_steer_rate * self.cfg.dt;
        let mut prev_d = if u_prev[1].is_finite() {
            u_prev[1]
        } else {
            0.0
        };
        for u in plan.iter_mut() {
            u[0] = clamp(u[0], -l.max_decel, l.max_accel);
            let lo = (prev_d - rate).max(-l.max_steer);
            let hi = (prev_d + rate).min(l.max_steer);
            u[1] = if lo <= hi {
                clamp(u[1], lo, hi)
            } else {
                clamp(u[1], -l.max_steer, l.max_steer)
            };
            prev_d = u[1];
        }
    }

    /// The previous plan shifted by one step (last input repeated); `u_prev` repeated when
    /// there is no previous plan.
    fn shifted_plan(&self, u_prev: &Input) -> Vec<Input> {
        let t = self.cfg.horizon;
        match &self.prev_plan {
            Some(p) if p.len() == t => {
                let mut s: Vec<Input> = p[1..].to_vec();
                s.push(p[t - 1]);
                s
            }
            _ => vec![*u_prev; t],
        }
    }

    /// One MPC step: iterated linearisation (≤ `iteration.max_iter` QPs, stop when
    /// Σ|u − ū| ≤ `du_th`) around the nonlinear rollout of ū (first iterate: the previous
    /// plan shifted by one). On failure the previous plan shifted by one is used and the
    /// step is marked as a fallback. `refs` are r_1..r_T; `extra` is empty or one
    /// [`ExtraStateCost`] per stage. Errors only on wrong slice lengths.
    pub fn step(
        &mut self,
        x0: &State,
        u_prev: &Input,
        refs: &[State],
        extra: &[ExtraStateCost],
    ) -> Result<StepResult, MpcError> {
        let t_h = self.cfg.horizon;
        if refs.len() != t_h {
            return Err(MpcError::Input(format!(
                "need {t_h} reference states, got {}",
                refs.len()
            )));
        }
        if !(extra.is_empty() || extra.len() == t_h) {
            return Err(MpcError::Input(format!(
                "extra cost must have 0 or {t_h} stages, got {}",
                extra.len()
            )));
        }
        let step = self.steps;
        self.steps += 1;
        let u_prev_safe = if u_prev.iter().all(|x| x.is_finite()) {
            *u_prev
        } else {
            [0.0, 0.0]
        };
        let mut ubar = self.shifted_plan(&u_prev_safe);
        self.clamp_plan(&mut ubar, &u_prev_safe);
        let mut qps = Vec::with_capacity(self.cfg.iteration.max_iter);
        let mut best: Option<(Vec<Input>, Vec<f64>, QpStatus)> = None;
        let mut last_status = QpStatus::InvalidData;
        let inputs_ok = x0.iter().all(|x| x.is_finite())
            && refs.iter().flatten().all(|x| x.is_finite())
            && extra.iter().all(|e| {
                e.weight
                    .iter()
                    .chain(&e.weighted_target)
                    .all(|x| x.is_finite())
            });
        if inputs_ok {
            for _ in 0..self.cfg.iteration.max_iter {
                let xbar = self.model.rollout(x0, &ubar, self.cfg.dt);
                self.lin.clear();
                for t in 0..t_h {
                    self.lin
                        .push(self.model.linearise(&xbar[t], &ubar[t], self.cfg.dt));
                }
                let data = QpData {
                    x0: *x0,
                    u_prev: u_prev_safe,
                    lin: &self.lin,
                    refs,
                    ubar: &ubar,
                    extra,
                };
                let sol = self.qp.solve(&data);
                last_status = sol.status;
                if !sol.status.is_ok() {
                    qps.push(QpStat {
                        status: sol.status,
                        iterations: sol.iterations,
                        unconstrained: sol.unconstrained,
                        solve_us: sol.solve_us,
                        update_us: sol.update_us,
                        du: 0.0,
                    });
                    break;
                }
                let du: f64 = sol
                    .inputs
                    .iter()
                    .zip(&ubar)
                    .map(|(u, b)| (u[0] - b[0]).abs() + (u[1] - b[1]).abs())
                    .sum();
                qps.push(QpStat {
                    status: sol.status,
                    iterations: sol.iterations,
                    unconstrained: sol.unconstrained,
                    solve_us: sol.solve_us,
                    update_us: sol.update_us,
                    du,
                });
                ubar = sol.inputs.clone();
                best = Some((sol.inputs, sol.slacks, sol.status));
                if du <= self.cfg.iteration.du_th {
                    break;
                }
            }
        }
        let (mut plan, slacks, status, fallback) = match best {
            Some((u, e, s)) => (u, e, s, false),
            None => {
                let p = self.shifted_plan(&u_prev_safe);
                (p, vec![0.0; t_h], last_status, true)
            }
        };
        self.clamp_plan(&mut plan, &u_prev_safe);
        let states = if x0.iter().all(|x| x.is_finite()) {
            self.model.rollout(x0, &plan, self.cfg.dt)[1..].to_vec()
        } else {
            Vec::new()
        };
        let max_slack = slacks.iter().fold(0.0_f64, |m, &e| m.max(e.max(0.0)));
        self.prev_plan = Some(plan.clone());
        Ok(StepResult {
            input: plan[0],
            inputs: plan,
            states,
            slacks,
            stats: StepStats {
                step,
                status,
                fallback,
                qps,
                max_slack,
            },
        })
    }
}

/// Where the closed loop gets its reference states (and optional extra cost) each step.
pub trait ReferenceProvider {
    /// Reference states r_1..r_T (`horizon` of them) for the step at time `t` from `state`.
    fn reference(
        &mut self,
        step: usize,
        t: f64,
        state: &State,
        horizon: usize,
        dt: f64,
    ) -> Result<Vec<State>, MpcError>;

    /// Extra per-stage state cost (eq. 41 hook); empty = none.
    fn extra_cost(
        &mut self,
        _step: usize,
        _t: f64,
        _state: &State,
        _horizon: usize,
        _dt: f64,
    ) -> Vec<ExtraStateCost> {
        Vec::new()
    }
}

/// A time-indexed table of reference states: at step k the horizon uses rows
/// k+1..k+T (rows past the end repeat the last row).
#[derive(Debug, Clone, PartialEq)]
pub struct TableReference(pub Vec<State>);

impl ReferenceProvider for TableReference {
    fn reference(
        &mut self,
        step: usize,
        _t: f64,
        _state: &State,
        horizon: usize,
        _dt: f64,
    ) -> Result<Vec<State>, MpcError> {
        let Some(last) = self.0.last() else {
            return Err(MpcError::Reference("empty reference table".into()));
        };
        Ok((1..=horizon)
            .map(|i| *self.0.get(step + i).unwrap_or(last))
            .collect())
    }
}

/// A closure `(step, t, state, horizon, dt) -> refs` as a reference provider.
pub struct FnReference<F>(pub F);

impl<F> ReferenceProvider for FnReference<F>
where
    F: FnMut(usize, f64, &State, usize, f64) -> Result<Vec<State>, MpcError>,
{
    fn reference(
        &mut self,
        step: usize,
        t: f64,
        state: &State,
        horizon: usize,
        dt: f64,
    ) -> Result<Vec<State>, MpcError> {
        (self.0)(step, t, state, horizon, dt)
    }
}

/// One row of a closed-loop plan: state at `t` and the input applied from `t` (none on the
/// final row). Columns as in the benchmark's `reference_solution.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanRow {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub v: f64,
    pub yaw: f64,
    pub a: Option<f64>,
    pub delta: Option<f64>,
}

/// Solver statistics of a closed loop (serialisable for `--stats stats.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub steps: usize,
    pub qp_solves: usize,
    /// Solves whose optimum was the unconstrained minimiser (clarabel not called).
    #[serde(default)]
    pub unconstrained_solves: usize,
    pub fallbacks: usize,
    pub solve_us_median: f64,
    pub solve_us_max: f64,
    /// Median wall time of a whole MPC step (all iterates, assembly, rollout), µs.
    pub step_us_median: f64,
    /// Mean interior-point iterations per solve (unconstrained solves count 0).
    pub iterations_mean: f64,
    /// Steps whose plan used a positive slack.
    pub slack_steps: usize,
    pub per_step: Vec<StepStats>,
}

/// Median of solve times; 0 when there were none.
fn median(v: &[f64]) -> f64 {
    cautraj_core::stats::or(cautraj_core::stats::median(v), 0.0)
}

impl Stats {
    pub fn from_steps(per_step: Vec<StepStats>, step_us: &mut [f64]) -> Self {
        let solve: Vec<f64> = per_step
            .iter()
            .flat_map(|s| s.qps.iter().map(|q| q.solve_us))
            .collect();
        let qp_solves = solve.len();
        let iters: f64 = per_step
            .iter()
            .flat_map(|s| s.qps.iter().map(|q| q.iterations as f64))
            .sum();
        let solve_us_max = solve.iter().cloned().fold(0.0, f64::max);
        Self {
            steps: per_step.len(),
            qp_solves,
            unconstrained_solves: per_step
                .iter()
                .flat_map(|s| &s.qps)
                .filter(|q| q.unconstrained)
                .count(),
            fallbacks: per_step.iter().filter(|s| s.fallback).count(),
            solve_us_median: median(&solve),
            solve_us_max,
            step_us_median: median(step_us),
            iterations_mean: if qp_solves > 0 {
                iters / qp_solves as f64
            } else {
                0.0
            },
            slack_steps: per_step.iter().filter(|s| s.max_slack > 1e-6).count(),
            per_step,
        }
    }
}

/// Plant step: forward Euler of eqs. 16–19 with the steering angle clamped to ±max_steer.
pub fn plant_step(model: &Bicycle, cfg: &MpcConfig, s: &State, u: &Input) -> State {
    let d = clamp(u[1], -cfg.limits.max_steer, cfg.limits.max_steer);
    model.step(s, &[u[0], d], cfg.dt)
}

/// Run `n_steps` closed-loop MPC steps from `x0` with `u0` as the input applied before
/// the start. Returns `n_steps + 1` rows (the last without input) and the statistics.
pub fn closed_loop(
    mpc: &mut Mpc,
    x0: State,
    u0: Input,
    n_steps: usize,
    reference: &mut dyn ReferenceProvider,
) -> Result<(Vec<PlanRow>, Stats), MpcError> {
    if !x0.iter().chain(&u0).all(|x| x.is_finite()) {
        return Err(MpcError::Input(
            "initial state and input must be finite".into(),
        ));
    }
    mpc.reset();
    let dt = mpc.cfg.dt;
    let t_h = mpc.cfg.horizon;
    let mut rows = Vec::with_capacity(n_steps + 1);
    let mut per_step = Vec::with_capacity(n_steps);
    let mut step_us = Vec::with_capacity(n_steps);
    let mut s = x0;
    let mut u_prev = u0;
    for k in 0..n_steps {
        let t = k as f64 * dt;
        let start = std::time::Instant::now();
        let refs = reference.reference(k, t, &s, t_h, dt)?;
        let extra = reference.extra_cost(k, t, &s, t_h, dt);
        let res = mpc.step(&s, &u_prev, &refs, &extra)?;
        step_us.push(start.elapsed().as_secs_f64() * 1e6);
        let u = res.input;
        rows.push(PlanRow {
            t,
            x: s[0],
            y: s[1],
            v: s[2],
            yaw: s[3],
            a: Some(u[0]),
            delta: Some(u[1]),
        });
        per_step.push(res.stats);
        let next = plant_step(&mpc.model, &mpc.cfg, &s, &u);
        if !next.iter().all(|x| x.is_finite()) {
            return Err(MpcError::Input(format!(
                "plant state became non-finite at step {k}"
            )));
        }
        s = next;
        u_prev = u;
    }
    rows.push(PlanRow {
        t: n_steps as f64 * dt,
        x: s[0],
        y: s[1],
        v: s[2],
        yaw: s[3],
        a: None,
        delta: None,
    });
    Ok((rows, Stats::from_steps(per_step, &mut step_us)))
}

/// Write plan rows as CSV with header `t,x,y,v,yaw,a,delta` (the final row leaves the
/// input columns empty).
pub fn write_plan_csv<W: std::io::Write>(rows: &[PlanRow], mut w: W) -> std::io::Result<()> {
    writeln!(w, "t,x,y,v,yaw,a,delta")?;
    let opt = |x: Option<f64>| x.map(|v| format!("{v}")).unwrap_or_default();
    for r in rows {
        writeln!(
            w,
            "{},{},{},{},{},{},{}",
            r.t,
            r.x,
            r.y,
            r.v,
            r.yaw,
            opt(r.a),
            opt(r.delta)
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_has_the_reference_columns_and_an_open_last_row() {
        let rows = vec![
            PlanRow {
                t: 0.0,
                x: 1.0,
                y: 2.0,
                v: 3.0,
                yaw: 0.5,
                a: Some(0.25),
                delta: Some(-0.125),
            },
            PlanRow {
                t: 0.2,
                x: 1.5,
                y: 2.0,
                v: 3.0,
                yaw: 0.5,
                a: None,
                delta: None,
            },
        ];
        let mut out = Vec::new();
        write_plan_csv(&rows, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "t,x,y,v,yaw,a,delta");
        assert_eq!(lines[1], "0,1,2,3,0.5,0.25,-0.125");
        assert_eq!(lines[2], "0.2,1.5,2,3,0.5,,");
    }

    #[test]
    fn stats_serialise_and_count() {
        let mut cfg = MpcConfig::default();
        cfg.limits.max_speed = 30.0;
        let mut mpc = Mpc::new(&cfg).unwrap();
        let mut r = TableReference(
            (0..20)
                .map(|k| [5.0 * k as f64 * 0.2, 1.0, 35.0, 0.0])
                .collect(),
        );
        let (rows, stats) =
            closed_loop(&mut mpc, [0.0, 0.0, 25.0, 0.0], [0.0, 0.0], 10, &mut r).unwrap();
        assert_eq!(rows.len(), 11);
        assert_eq!(stats.steps, 10);
        assert!(stats.qp_solves >= 10);
        assert!(
            stats.slack_steps > 0,
            "reference above the speed bound uses the slack"
        );
        let json = serde_json::to_string(&stats).unwrap();
        assert!(json.contains("\"status\":\"solved\""));
        assert!(closed_loop(&mut mpc, [f64::NAN; 4], [0.0; 2], 3, &mut r).is_err());
        assert!(
            TableReference(vec![])
                .reference(0, 0.0, &[0.0; 4], 5, 0.2)
                .is_err()
        );
    }
}
