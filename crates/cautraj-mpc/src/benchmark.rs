//! The MPC benchmark scenario (`fixtures/mpc-benchmark/scenario_lane_change.json`):
//! reading it and running its closed loop.

use serde::Deserialize;

use crate::config::{Iteration, Limits, MpcConfig, SolverConfig, Weights};
use crate::error::MpcError;
use crate::model::State;
use crate::mpc::{Mpc, PlanRow, Stats, TableReference, closed_loop};

#[derive(Debug, Clone, Deserialize)]
struct JsState {
    x: f64,
    y: f64,
    v: f64,
    yaw: f64,
}

#[derive(Debug, Clone, Deserialize)]
struct JsInput {
    a: f64,
    delta: f64,
}

#[derive(Debug, Clone, Deserialize)]
struct JsWeights {
    #[serde(rename = "Q")]
    q: [f64; 4],
    #[serde(rename = "Qf")]
    qf: [f64; 4],
    #[serde(rename = "R")]
    r: [f64; 2],
    #[serde(rename = "Rd")]
    rd: [f64; 2],
    slack: f64,
    #[serde(default)]
    order_state: Option<Vec<String>>,
    #[serde(default)]
    order_input: Option<Vec<String>>,
}

#[derive(Debug, Clone, Deserialize)]
struct JsLimits {
    max_steer: f64,
    max_steer_rate: f64,
    max_accel: f64,
    max_decel: f64,
    min_speed: f64,
    max_speed: f64,
    max_yaw: f64,
}

#[derive(Debug, Clone, Deserialize)]
struct JsIteration {
    max_iter: usize,
    du_th: f64,
    #[serde(default)]
    prox_weight: Option<[f64; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
struct JsRefTraj {
    x: Vec<f64>,
    y: Vec<f64>,
    v: Vec<f64>,
    yaw: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize)]
struct JsScenario {
    #[serde(default)]
    name: String,
    dt: f64,
    horizon: usize,
    n_steps: usize,
    wheelbase: f64,
    initial_state: JsState,
    initial_input: JsInput,
    weights: JsWeights,
    limits: JsLimits,
    iteration: JsIteration,
    reference_trajectory: JsRefTraj,
}

/// A parsed benchmark scenario: the MPC configuration it defines, the initial state/input
/// and the time-indexed reference table (row k = reference for x_k at t = k Δt).
#[derive(Debug, Clone, PartialEq)]
pub struct BenchmarkScenario {
    pub name: String,
    pub config: MpcConfig,
    pub n_steps: usize,
    pub x0: State,
    pub u0: [f64; 2],
    pub reference: Vec<State>,
}

impl BenchmarkScenario {
    /// Parse the scenario JSON; the solver settings are `solver` (the formulation does not
    /// fix them).
    pub fn from_json(json: &str, solver: SolverConfig) -> Result<Self, MpcError> {
        let s: JsScenario =
            serde_json::from_str(json).map_err(|e| MpcError::Scenario(e.to_string()))?;
        if let Some(o) = &s.weights.order_state
            && o.iter().map(String::as_str).ne(["x", "y", "v", "yaw"])
        {
            return Err(MpcError::Scenario(format!(
                "weights.order_state must be [x, y, v, yaw], got {o:?}"
            )));
        }
        if let Some(o) = &s.weights.order_input
            && o.iter().map(String::as_str).ne(["a", "delta"])
        {
            return Err(MpcError::Scenario(format!(
                "weights.order_input must be [a, delta], got {o:?}"
            )));
        }
        let config = MpcConfig {
            horizon: s.horizon,
            dt: s.dt,
            wheelbase: s.wheelbase,
            weights: Weights {
                q: s.weights.q,
                qf: s.weights.qf,
                r: s.weights.r,
                rd: s.weights.rd,
                slack: s.weights.slack,
            },
            limits: Limits {
                max_steer: s.limits.max_steer,
                max_steer_rate: s.limits.max_steer_rate,
                max_accel: s.limits.max_accel,
                max_decel: s.limits.max_decel,
                min_speed: s.limits.min_speed,
                max_speed: s.limits.max_speed,
                max_yaw: s.limits.max_yaw,
            },
            iteration: Iteration {
                max_iter: s.iteration.max_iter,
                du_th: s.iteration.du_th,
                prox_weight: s.iteration.prox_weight.unwrap_or([0.0, 0.0]),
            },
            solver,
        };
        config
            .validate()
            .map_err(|e| MpcError::Scenario(e.to_string()))?;
        let r = &s.reference_trajectory;
        let n = r.x.len();
        if r.y.len() != n || r.v.len() != n || r.yaw.len() != n {
            return Err(MpcError::Scenario(
                "reference_trajectory columns differ in length".into(),
            ));
        }
        if n < s.n_steps + s.horizon + 1 {
            return Err(MpcError::Scenario(format!(
                "reference_trajectory has {n} rows, need n_steps + horizon + 1 = {}",
                s.n_steps + s.horizon + 1
            )));
        }
        let reference: Vec<State> = (0..n).map(|i| [r.x[i], r.y[i], r.v[i], r.yaw[i]]).collect();
        let x0 = [
            s.initial_state.x,
            s.initial_state.y,
            s.initial_state.v,
            s.initial_state.yaw,
        ];
        let u0 = [s.initial_input.a, s.initial_input.delta];
        if !reference
            .iter()
            .flatten()
            .chain(&x0)
            .chain(&u0)
            .all(|x| x.is_finite())
        {
            return Err(MpcError::Scenario("non-finite number in scenario".into()));
        }
        Ok(Self {
            name: s.name,
            config,
            n_steps: s.n_steps,
            x0,
            u0,
            reference,
        })
    }

    /// Run the closed loop of the scenario.
    pub fn run(&self) -> Result<(Vec<PlanRow>, Stats), MpcError> {
        let mut mpc = Mpc::new(&self.config)?;
        let mut reference = TableReference(self.reference.clone());
        closed_loop(&mut mpc, self.x0, self.u0, self.n_steps, &mut reference)
    }
}

/// `cautraj plan --scenario FILE`: parse the benchmark JSON and run its closed loop with the
/// default solver settings. Returns `n_steps + 1` rows `t,x,y,v,yaw,a,delta` and the solver
/// statistics.
pub fn run_benchmark_scenario(json: &str) -> Result<(Vec<PlanRow>, Stats), MpcError> {
    BenchmarkScenario::from_json(json, SolverConfig::default())?.run()
}

fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> Result<(), MpcError> {
    cautraj_io::write_bytes(path, bytes)
        .map_err(|e| MpcError::Io(format!("{}: {e}", path.display())))
}

/// The whole `cautraj plan --scenario FILE --out plan.csv [--stats stats.json]` command:
/// read the scenario, run it, write the plan CSV (columns of `reference_solution.csv`) and
/// optionally the statistics JSON, each through a temporary file renamed into place.
pub fn plan_command(
    scenario: &std::path::Path,
    out: &std::path::Path,
    stats_out: Option<&std::path::Path>,
) -> Result<Stats, MpcError> {
    let json = std::fs::read_to_string(scenario)
        .map_err(|e| MpcError::Io(format!("{}: {e}", scenario.display())))?;
    let (rows, stats) = run_benchmark_scenario(&json)?;
    let mut csv = Vec::new();
    crate::mpc::write_plan_csv(&rows, &mut csv)
        .map_err(|e| MpcError::Io(format!("{}: {e}", out.display())))?;
    write_atomic(out, &csv)?;
    if let Some(p) = stats_out {
        let js = serde_json::to_vec_pretty(&stats)
            .map_err(|e| MpcError::Io(format!("{}: {e}", p.display())))?;
        write_atomic(p, &js)?;
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_command_writes_csv_and_stats() {
        let dir = std::env::temp_dir().join(format!("cautraj-mpc-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scen = dir.join("scenario.json");
        std::fs::write(
            &scen,
            include_str!("../../../fixtures/mpc-benchmark/scenario_lane_change.json"),
        )
        .unwrap();
        let out = dir.join("plan.csv");
        let st = dir.join("stats.json");
        let stats = plan_command(&scen, &out, Some(&st)).unwrap();
        assert_eq!(stats.steps, 35);
        let csv = std::fs::read_to_string(&out).unwrap();
        assert_eq!(csv.lines().count(), 37);
        assert!(csv.starts_with("t,x,y,v,yaw,a,delta\n"));
        let js: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&st).unwrap()).unwrap();
        assert_eq!(js["fallbacks"], 0);
        let missing = plan_command(&dir.join("nope.json"), &out, None);
        assert!(matches!(missing, Err(MpcError::Io(m)) if m.contains("nope.json")));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
