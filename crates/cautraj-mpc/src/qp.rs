//! The QP of one MPC iterate (eq. 35 with constraints 36–40) on clarabel.
//!
//! The problem is assembled into small dense buffers, then copied into CSC arrays whose
//! sparsity pattern is fixed when the [`MpcQp`] is created (explicit zeros included), so a
//! single clarabel solver is reused through its data-update calls (presolve off).
//!
//! Cost (clarabel minimises ½ zᵀPz + qᵀz; we assemble `zᵀHz + gᵀz` and pass P = 2H):
//!
//! ```text
//! Σ_{t=1}^{T−1} (x_t−r_t)ᵀQ(x_t−r_t) + (x_T−r_T)ᵀQf(x_T−r_T)          J1–J4 (eqs. 29–32)
//! + Σ_{t=0}^{T−1} u_tᵀ R u_t                                           input cost
//! + Σ_{t=0}^{T−2} Δu_tᵀ Rd Δu_t + (u_0−u_prev)ᵀ Rd (u_0−u_prev)      J5–J6 (eqs. 33–34)
//! + ρ Σ_t ε_t²                                                         slack penalty
//! + Σ_t (u_t−ū_t)ᵀ W (u_t−ū_t)                                         proximal damping
//! + Σ_t Σ_k w_{t,k} (x_{t,k} − target)²                                extension (eq. 41)
//! ```

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use serde::{Deserialize, Serialize};

use crate::config::{Formulation, MpcConfig};
use crate::error::MpcError;
use crate::model::{IPHI, IV, Input, Linearisation, State};

/// Extra separable quadratic cost on the states of one horizon stage: the extension point
/// for the causal-prior cost (eq. 41: Σ_i α_i (x − xo_i)² + β_i (v − vo_i)²).
///
/// Stored as `Σ_j w_j (s_k − target_j)²` reduced to its weight sum and weighted target sum
/// per state component `k` (order x, y, v, φ); the constant is dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ExtraStateCost {
    /// Σ_j w_j per state component.
    pub weight: [f64; 4],
    /// Σ_j w_j target_j per state component.
    pub weighted_target: [f64; 4],
}

impl ExtraStateCost {
    /// Add the term `weight (s[state] − target)²`. Non-finite or negative weights and
    /// non-finite targets are ignored (the cost stays convex and finite).
    pub fn add(&mut self, state: usize, weight: f64, target: f64) {
        if state < 4 && weight.is_finite() && weight > 0.0 && target.is_finite() {
            self.weight[state] += weight;
            self.weighted_target[state] += weight * target;
        }
    }

    /// Convenience for eq. 41: `α (x − xo)² + β (v − vo)²`.
    pub fn with_x_v(alpha: f64, xo: f64, beta: f64, vo: f64) -> Self {
        let mut c = Self::default();
        c.add(crate::model::IX, alpha, xo);
        c.add(IV, beta, vo);
        c
    }
}

/// Data of one QP: everything that changes between solves.
#[derive(Debug, Clone, Copy)]
pub struct QpData<'a> {
    /// Measured state x_0.
    pub x0: State,
    /// Input applied at the previous step (rate terms and the first rate limit).
    pub u_prev: Input,
    /// Linear model of stage t → t+1, t = 0..T−1.
    pub lin: &'a [Linearisation],
    /// Reference states r_1..r_T.
    pub refs: &'a [State],
    /// Centre of the proximal term (the linearisation inputs ū); may be empty when the
    /// proximal weight is zero.
    pub ubar: &'a [Input],
    /// Extra cost per stage 1..T; empty = none.
    pub extra: &'a [ExtraStateCost],
}

/// Solver outcome of one QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpStatus {
    Solved,
    AlmostSolved,
    PrimalInfeasible,
    DualInfeasible,
    MaxIterations,
    NumericalError,
    InsufficientProgress,
    /// Any other clarabel status (time limit, callback, unsolved).
    OtherFailure,
    /// The data contained NaN/∞; the solver was not called.
    InvalidData,
    /// clarabel panicked; the solver is rebuilt on the next call.
    SolverPanicked,
    /// The solution contained non-finite numbers.
    NonFiniteSolution,
}

impl QpStatus {
    /// Whether the solution can be used.
    pub fn is_ok(self) -> bool {
        matches!(self, QpStatus::Solved | QpStatus::AlmostSolved)
    }

    fn from_clarabel(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::PrimalInfeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                QpStatus::DualInfeasible
            }
            SolverStatus::MaxIterations => QpStatus::MaxIterations,
            SolverStatus::NumericalError => QpStatus::NumericalError,
            SolverStatus::InsufficientProgress => QpStatus::InsufficientProgress,
            _ => QpStatus::OtherFailure,
        }
    }
}

/// Solution of one QP. On failure the vectors are empty.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSolution {
    pub status: QpStatus,
    /// Inputs u_0..u_{T−1}.
    pub inputs: Vec<Input>,
    /// States x_1..x_T predicted by the linear model.
    pub states: Vec<State>,
    /// Slacks ε_1..ε_T.
    pub slacks: Vec<f64>,
    /// Interior-point iterations (0 when the unconstrained minimiser was the optimum).
    pub iterations: u32,
    /// The solution is the minimiser of the cost alone, which satisfied every row
    /// ([`crate::SolverConfig::unconstrained_first`]); clarabel was not called.
    pub unconstrained: bool,
    /// Constraint rows of the row set used (after screening).
    pub rows: usize,
    /// Wall time of clarabel's `solve()`, or of the unconstrained solve and its row check
    /// (µs), measured here.
    pub solve_us: f64,
    /// Wall time of assembling and updating the data (µs).
    pub update_us: f64,
}

/// Dense row-major buffer.
#[derive(Debug, Clone)]
struct Dense {
    rows: usize,
    cols: usize,
    v: Vec<f64>,
}

impl Dense {
    fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            v: vec![0.0; rows * cols],
        }
    }
    fn clear(&mut self) {
        self.v.iter_mut().for_each(|x| *x = 0.0);
    }
    #[inline]
    fn at(&mut self, r: usize, c: usize) -> &mut f64 {
        &mut self.v[r * self.cols + c]
    }
    #[inline]
    fn get(&self, r: usize, c: usize) -> f64 {
        self.v[r * self.cols + c]
    }
}

/// Fixed CSC pattern extracted from a dense mask.
#[derive(Debug, Clone)]
struct Pattern {
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    /// Position of each stored entry in the dense row-major buffer.
    pos: Vec<usize>,
    rows: usize,
    cols: usize,
}

impl Pattern {
    /// Entries with a non-zero probe value; `upper` keeps only r ≤ c.
    /// Only the first `rows` rows are used.
    fn from_probe(d: &Dense, upper: bool, rows: usize) -> Self {
        let mut colptr = Vec::with_capacity(d.cols + 1);
        let mut rowval = Vec::new();
        let mut pos = Vec::new();
        colptr.push(0);
        for c in 0..d.cols {
            for r in 0..rows.min(d.rows) {
                if upper && r > c {
                    continue;
                }
                if d.get(r, c) != 0.0 {
                    rowval.push(r);
                    pos.push(r * d.cols + c);
                }
            }
            colptr.push(rowval.len());
        }
        Self {
            colptr,
            rowval,
            pos,
            rows: rows.min(d.rows),
            cols: d.cols,
        }
    }

    fn gather(&self, d: &Dense, out: &mut Vec<f64>, scale: f64) {
        out.clear();
        out.extend(self.pos.iter().map(|&p| d.v[p] * scale));
    }

    fn csc(&self, vals: Vec<f64>) -> CscMatrix<f64> {
        CscMatrix::new(
            self.rows,
            self.cols,
            self.colptr.clone(),
            self.rowval.clone(),
            vals,
        )
    }

    /// Number of non-zero dense entries outside the pattern (0 when the pattern is complete).
    fn violations(&self, d: &Dense, upper: bool) -> usize {
        let mut inside = vec![false; d.v.len()];
        for &p in &self.pos {
            inside[p] = true;
        }
        let mut n = 0;
        for r in 0..self.rows {
            for c in 0..d.cols {
                if upper && r > c {
                    continue;
                }
                if !inside[r * d.cols + c] && d.get(r, c) != 0.0 {
                    n += 1;
                }
            }
        }
        n
    }
}

/// Problem dimensions and row layout.
#[derive(Debug, Clone, Copy)]
struct Layout {
    t: usize,
    form: Formulation,
    slack_rows: bool,
    /// |δ_t| ≤ δ_max rows present (dropped when the rate limits imply them).
    steer_rows: bool,
    /// soft speed rows present (dropped when the acceleration bounds imply them).
    speed_rows: bool,
}

impl Layout {
    /// Number of decision variables.
    fn n(&self) -> usize {
        match self.form {
            Formulation::Sparse => 7 * self.t,
            Formulation::Condensed => 3 * self.t,
        }
    }
    fn n_eq(&self) -> usize {
        match self.form {
            Formulation::Sparse => 4 * self.t,
            Formulation::Condensed => 0,
        }
    }
    fn n_ineq(&self) -> usize {
        let t = self.t;
        6 * t
            + if self.steer_rows { 2 * t } else { 0 }
            + if self.speed_rows { 2 * t } else { 0 }
            + if self.slack_rows { t } else { 0 }
    }
    fn m(&self) -> usize {
        self.n_eq() + self.n_ineq()
    }
    /// Column of input k at stage t (0-based).
    fn u(&self, t: usize, k: usize) -> usize {
        match self.form {
            Formulation::Sparse => 4 * self.t + 2 * t + k,
            Formulation::Condensed => 2 * t + k,
        }
    }
    /// Column of slack of stage t = 1..T.
    fn e(&self, t: usize) -> usize {
        match self.form {
            Formulation::Sparse => 6 * self.t + t - 1,
            Formulation::Condensed => 2 * self.t + t - 1,
        }
    }
    /// Column of state k at stage t = 1..T (sparse form only).
    fn x(&self, t: usize, k: usize) -> usize {
        4 * (t - 1) + k
    }
}

/// One MPC QP with a reusable clarabel solver.
pub struct MpcQp {
    cfg: MpcConfig,
    /// Layout with every row (buffer sizes).
    lay: Layout,
    /// One reusable solver per row set, index `2·steer_rows + speed_rows`.
    inst: [Option<Instance>; 4],
    h: Dense,
    g: Vec<f64>,
    a: Dense,
    b: Vec<f64>,
    /// Condensed prediction x = G u + h (rows 4T, cols 2T) and offset.
    gm: Dense,
    hv: Vec<f64>,
    p_vals: Vec<f64>,
    a_vals: Vec<f64>,
    b_used: Vec<f64>,
    /// Row set of the last assembly.
    last: usize,
}

/// A row set with its fixed pattern and (once solved) its clarabel solver.
struct Instance {
    lay: Layout,
    p_pat: Pattern,
    a_pat: Pattern,
    solver: Option<DefaultSolver<f64>>,
}

impl std::fmt::Debug for MpcQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpcQp")
            .field("n", &self.lay.n())
            .field("m", &self.lay.m())
            .finish()
    }
}

/// Deterministic probe values in (0.5, 1.5) at every structurally non-zero position of the
/// bicycle linearisation (rows 0,1: [1,0,*,*]; row 2: [0,0,1,0]; row 3: [0,0,*,1];
/// B[2,0], B[3,1]).
fn probe_lin(t: usize) -> Linearisation {
    let mut k = t as f64 * 0.137 + 0.31;
    let mut next = || {
        k = (k * 7.77 + 0.123).fract();
        0.5 + k
    };
    let mut a = [[0.0; 4]; 4];
    for (i, row) in a.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    a[0][2] = next();
    a[0][3] = next();
    a[1][2] = next();
    a[1][3] = next();
    a[3][2] = next();
    let mut b = [[0.0; 2]; 4];
    b[2][0] = next();
    b[3][1] = next();
    Linearisation {
        a,
        b,
        c: [next(), next(), next(), next()],
    }
}

impl MpcQp {
    /// Fix the sparsity pattern for `cfg` (the solver itself is created on the first solve
    /// so that its equilibration sees real data).
    pub fn new(cfg: &MpcConfig) -> Result<Self, MpcError> {
        cfg.validate()?;
        let lay = Layout {
            t: cfg.horizon,
            form: cfg.solver.formulation,
            slack_rows: cfg.solver.slack_nonneg_rows,
            steer_rows: true,
            speed_rows: true,
        };
        let (n, m) = (lay.n(), lay.m());
        let mut qp = Self {
            cfg: cfg.clone(),
            lay,
            inst: [None, None, None, None],
            h: Dense::zeros(n, n),
            g: vec![0.0; n],
            a: Dense::zeros(m, n),
            b: vec![0.0; m],
            gm: Dense::zeros(4 * lay.t, 2 * lay.t),
            hv: vec![0.0; 4 * lay.t],
            p_vals: Vec::new(),
            a_vals: Vec::new(),
            b_used: Vec::new(),
            last: 3,
        };
        // the full row set always exists (fallback when screening cannot drop rows)
        let full = qp.make_instance(lay)?;
        qp.inst[3] = Some(full);
        Ok(qp)
    }

    /// Fix the sparsity pattern of one row set by assembling probe data in which every
    /// weight is positive and every structurally non-zero entry is non-zero.
    fn make_instance(&mut self, lay: Layout) -> Result<Instance, MpcError> {
        let t = lay.t;
        let mut pcfg = self.cfg.clone();
        pcfg.weights.q = [1.1, 1.2, 1.3, 1.4];
        pcfg.weights.qf = [1.5, 1.6, 1.7, 1.8];
        pcfg.weights.r = [0.7, 0.8];
        pcfg.weights.rd = [0.9, 1.9];
        pcfg.iteration.prox_weight = [0.3, 0.4];
        let lins: Vec<Linearisation> = (0..t).map(probe_lin).collect();
        let refs = vec![[0.5; 4]; t];
        let ubar = vec![[0.2, 0.1]; t];
        let mut ex = ExtraStateCost::default();
        for k in 0..4 {
            ex.add(k, 0.25 + 0.1 * k as f64, 1.0);
        }
        let extra = vec![ex; t];
        let data = QpData {
            x0: [0.3, 0.2, 0.9, 0.1],
            u_prev: [0.1, 0.05],
            lin: &lins,
            refs: &refs,
            ubar: &ubar,
            extra: &extra,
        };
        let saved = std::mem::replace(&mut self.cfg, pcfg);
        let res = self.assemble(&data, lay);
        self.cfg = saved;
        res?;
        Ok(Instance {
            lay,
            p_pat: Pattern::from_probe(&self.h, true, lay.n()),
            a_pat: Pattern::from_probe(&self.a, false, lay.m()),
            solver: None,
        })
    }

    /// Number of variables, constraint rows, and stored non-zeros of P and A of the full
    /// row set.
    pub fn size(&self) -> (usize, usize, usize, usize) {
        match &self.inst[3] {
            Some(i) => (i.lay.n(), i.lay.m(), i.p_pat.pos.len(), i.a_pat.pos.len()),
            None => (self.lay.n(), self.lay.m(), 0, 0),
        }
    }

    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// Row set for `d`: steering-bound rows are dropped when |δ_prev| + T δ̇_max Δt ≤ δ_max
    /// (the rate limits then imply them); speed rows are dropped when the speed model is
    /// the integrator v_{t+1} = v_t + Δt a_t and v_0 ± T Δt a_max stays inside the bounds.
    /// Both are exact: the dropped rows cannot be active, so the optimum is unchanged.
    fn screen(&self, d: &QpData) -> Layout {
        let mut lay = self.lay;
        if !self.cfg.solver.screen_rows {
            return lay;
        }
        let l = &self.cfg.limits;
        let t = lay.t as f64;
        let dt = self.cfg.dt;
        lay.steer_rows = d.u_prev[1].abs() + t * l.max_steer_rate * dt > l.max_steer;
        let integrator = d
            .lin
            .iter()
            .all(|li| li.a[IV] == [0.0, 0.0, 1.0, 0.0] && li.b[IV][1] == 0.0 && li.c[IV] == 0.0);
        if integrator {
            let step = d.lin.iter().map(|li| li.b[IV][0].abs()).sum::<f64>();
            let v0 = d.x0[IV];
            let lo = v0 - step * l.max_decel;
            let hi = v0 + step * l.max_accel;
            lay.speed_rows = !(lo >= l.min_speed && hi <= l.max_speed);
        }
        lay
    }

    fn check(&self, d: &QpData) -> Result<(), MpcError> {
        let t = self.lay.t;
        if d.lin.len() != t || d.refs.len() != t {
            return Err(MpcError::Input(format!(
                "expected {t} linearisations and references, got {} and {}",
                d.lin.len(),
                d.refs.len()
            )));
        }
        if !(d.extra.is_empty() || d.extra.len() == t) {
            return Err(MpcError::Input(format!(
                "extra state cost must have 0 or {t} stages, got {}",
                d.extra.len()
            )));
        }
        let prox = self.cfg.iteration.prox_weight;
        if (prox[0] > 0.0 || prox[1] > 0.0) && d.ubar.len() != t {
            return Err(MpcError::Input(format!(
                "proximal term needs {t} centre inputs, got {}",
                d.ubar.len()
            )));
        }
        Ok(())
    }

    /// Fill `h, g` (and, sparse form, the dynamics rows) with the cost in the full variable
    /// space, then write the constraint rows; condense if asked.
    fn assemble(&mut self, d: &QpData, lay: Layout) -> Result<(), MpcError> {
        self.check(d)?;
        let t_h = lay.t;
        let w = &self.cfg.weights;
        let lim = &self.cfg.limits;
        let prox = self.cfg.iteration.prox_weight;
        let dt = self.cfg.dt;
        self.h.clear();
        self.g.iter_mut().for_each(|x| *x = 0.0);
        self.a.clear();
        self.b.iter_mut().for_each(|x| *x = 0.0);

        // --- state cost per stage: diagonal weight and linear term on x_t -------------
        let mut sw = vec![[0.0; 4]; t_h];
        let mut sg = vec![[0.0; 4]; t_h];
        for t in 1..=t_h {
            let q = if t == t_h { &w.qf } else { &w.q };
            let r = &d.refs[t - 1];
            for k in 0..4 {
                let mut wk = q[k];
                let mut gk = -2.0 * q[k] * r[k];
                if let Some(ex) = d.extra.get(t - 1) {
                    wk += ex.weight[k];
                    gk -= 2.0 * ex.weighted_target[k];
                }
                sw[t - 1][k] = wk;
                sg[t - 1][k] = gk;
            }
        }

        // --- input cost, rates, proximal term ------------------------------------------
        for t in 0..t_h {
            for k in 0..2 {
                let c = lay.u(t, k);
                *self.h.at(c, c) += w.r[k] + prox[k];
                if prox[k] > 0.0 {
                    self.g[c] -= 2.0 * prox[k] * d.ubar[t][k];
                }
                // (u_t − u_{t−1})ᵀ Rd (u_t − u_{t−1}), u_{−1} = u_prev
                *self.h.at(c, c) += w.rd[k];
                if t == 0 {
                    self.g[c] -= 2.0 * w.rd[k] * d.u_prev[k];
                } else {
                    let p = lay.u(t - 1, k);
                    *self.h.at(p, p) += w.rd[k];
                    *self.h.at(p, c) -= w.rd[k];
                    *self.h.at(c, p) -= w.rd[k];
                }
            }
        }
        for t in 1..=t_h {
            let e = lay.e(t);
            *self.h.at(e, e) += w.slack;
        }

        // --- condensed prediction x = G u + h --------------------------------------------
        if lay.form == Formulation::Condensed {
            self.gm.clear();
            // stage 1
            let mut prev: State = d.x0;
            for t in 0..t_h {
                let l = &d.lin[t];
                // h_{t+1} = A_t h_t + C_t (h_0 = x0)
                let mut hn = l.c;
                for i in 0..4 {
                    for j in 0..4 {
                        hn[i] += l.a[i][j] * prev[j];
                    }
                }
                for i in 0..4 {
                    self.hv[4 * t + i] = hn[i];
                }
                prev = hn;
                // G_{t+1} = A_t G_t + B_t e_t
                for i in 0..4 {
                    let row = 4 * t + i;
                    if t > 0 {
                        for col in 0..2 * t {
                            let mut s = 0.0;
                            for j in 0..4 {
                                s += l.a[i][j] * self.gm.get(4 * (t - 1) + j, col);
                            }
                            *self.gm.at(row, col) = s;
                        }
                    }
                    for k in 0..2 {
                        *self.gm.at(row, 2 * t + k) = l.b[i][k];
                    }
                }
            }
            // H_uu += Gᵀ diag(sw) G ; g_u += Gᵀ (2 diag(sw) h + sg)
            let nu = 2 * t_h;
            for t in 0..t_h {
                for k in 0..4 {
                    let row = 4 * t + k;
                    let wk = sw[t][k];
                    let lin = 2.0 * wk * self.hv[row] + sg[t][k];
                    // columns of G in this row that can be non-zero: 0..2(t+1)
                    let ncol = 2 * (t + 1);
                    for a in 0..ncol {
                        let ga = self.gm.get(row, a);
                        if ga == 0.0 {
                            continue;
                        }
                        self.g[a] += ga * lin;
                        if wk != 0.0 {
                            for b in 0..ncol {
                                let gb = self.gm.get(row, b);
                                *self.h.at(a, b) += wk * ga * gb;
                            }
                        }
                    }
                }
            }
            debug_assert!(nu <= self.h.cols);
        } else {
            for t in 1..=t_h {
                for k in 0..4 {
                    let c = lay.x(t, k);
                    *self.h.at(c, c) += sw[t - 1][k];
                    self.g[c] += sg[t - 1][k];
                }
            }
            // dynamics: x_{t+1} − A_t x_t − B_t u_t = C_t (+ A_0 x0 for t = 0)
            for t in 0..t_h {
                let l = &d.lin[t];
                for i in 0..4 {
                    let row = 4 * t + i;
                    *self.a.at(row, lay.x(t + 1, i)) += 1.0;
                    let mut rhs = l.c[i];
                    for j in 0..4 {
                        if t == 0 {
                            rhs += l.a[i][j] * d.x0[j];
                        } else if l.a[i][j] != 0.0 {
                            *self.a.at(row, lay.x(t, j)) -= l.a[i][j];
                        }
                    }
                    for k in 0..2 {
                        if l.b[i][k] != 0.0 {
                            *self.a.at(row, lay.u(t, k)) -= l.b[i][k];
                        }
                    }
                    self.b[row] = rhs;
                }
            }
        }

        // --- inequality rows G z ≤ h --------------------------------------------------
        let mut row = lay.n_eq();
        let rate = lim.max_steer_rate * dt;
        for t in 0..t_h {
            let (ca, cd) = (lay.u(t, 0), lay.u(t, 1));
            let bounds = [
                (ca, 1.0, lim.max_accel),
                (ca, -1.0, lim.max_decel),
                (cd, 1.0, lim.max_steer),
                (cd, -1.0, lim.max_steer),
            ];
            let nb = if lay.steer_rows { 4 } else { 2 };
            for &(col, sign, rhs) in &bounds[..nb] {
                *self.a.at(row, col) = sign;
                self.b[row] = rhs;
                row += 1;
            }
            // steering rate, including the applied δ at t = 0
            for sign in [1.0, -1.0] {
                *self.a.at(row, cd) = sign;
                if t == 0 {
                    self.b[row] = rate + sign * d.u_prev[1];
                } else {
                    *self.a.at(row, lay.u(t - 1, 1)) = -sign;
                    self.b[row] = rate;
                }
                row += 1;
            }
        }
        // soft speed and yaw bounds, one slack per stage shared by both (benchmark):
        //   v_t − ε_t ≤ v_max, −v_t − ε_t ≤ −v_min, φ_t − ε_t ≤ φ_max, −φ_t − ε_t ≤ φ_max
        for t in 1..=t_h {
            let e = lay.e(t);
            for (k, sign, rhs) in [
                (IV, 1.0, lim.max_speed),
                (IV, -1.0, -lim.min_speed),
                (IPHI, 1.0, lim.max_yaw),
                (IPHI, -1.0, lim.max_yaw),
            ] {
                if k == IV && !lay.speed_rows {
                    continue;
                }
                *self.a.at(row, e) = -1.0;
                match lay.form {
                    Formulation::Sparse => {
                        *self.a.at(row, lay.x(t, k)) = sign;
                        self.b[row] = rhs;
                    }
                    Formulation::Condensed => {
                        let srow = 4 * (t - 1) + k;
                        for col in 0..2 * t {
                            *self.a.at(row, col) = sign * self.gm.get(srow, col);
                        }
                        self.b[row] = rhs - sign * self.hv[srow];
                    }
                }
                row += 1;
            }
        }
        if lay.slack_rows {
            for t in 1..=t_h {
                *self.a.at(row, lay.e(t)) = -1.0;
                self.b[row] = 0.0;
                row += 1;
            }
        }
        debug_assert_eq!(row, lay.m());
        let m = lay.m();
        let finite = self.h.v.iter().all(|x| x.is_finite())
            && self.g.iter().all(|x| x.is_finite())
            && self.a.v[..m * self.a.cols].iter().all(|x| x.is_finite())
            && self.b[..m].iter().all(|x| x.is_finite());
        if !finite {
            return Err(MpcError::Input("non-finite QP data".into()));
        }
        Ok(())
    }

    fn settings(&self) -> DefaultSettings<f64> {
        let s = &self.cfg.solver;
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            equilibrate_enable: s.equilibrate,
            iterative_refinement_enable: s.iterative_refinement,
            tol_gap_abs: s.tol,
            tol_gap_rel: s.tol,
            tol_feas: s.tol,
            max_iter: s.max_iter,
            max_step_fraction: s.max_step_fraction,
            ..DefaultSettings::default()
        }
    }

    /// Number of non-zero entries the last assembly put outside the fixed pattern of the
    /// row set it used (a diagnostic for tests: must always be 0).
    pub fn pattern_violations(&self) -> usize {
        match self.inst.get(self.last).and_then(|i| i.as_ref()) {
            Some(i) => i.p_pat.violations(&self.h, true) + i.a_pat.violations(&self.a, false),
            None => 0,
        }
    }

    /// Assemble, update the solver data and solve. Never panics; failures are reported in
    /// the status with empty vectors.
    pub fn solve(&mut self, d: &QpData) -> QpSolution {
        let t0 = Instant::now();
        let fail = |status, update_us| QpSolution {
            status,
            inputs: Vec::new(),
            states: Vec::new(),
            slacks: Vec::new(),
            iterations: 0,
            unconstrained: false,
            rows: 0,
            solve_us: 0.0,
            update_us,
        };
        let finite_in = d.x0.iter().chain(&d.u_prev).all(|x| x.is_finite());
        if !finite_in || self.check(d).is_err() {
            return fail(QpStatus::InvalidData, 0.0);
        }
        let lay = self.screen(d);
        let idx = 2 * usize::from(lay.steer_rows) + usize::from(lay.speed_rows);
        if self.inst[idx].is_none() {
            match self.make_instance(lay) {
                Ok(i) => self.inst[idx] = Some(i),
                Err(_) => return fail(QpStatus::InvalidData, 0.0),
            }
        }
        if self.assemble(d, lay).is_err() {
            return fail(QpStatus::InvalidData, 0.0);
        }
        self.last = idx;
        if self.cfg.solver.unconstrained_first && lay.form == Formulation::Condensed {
            let update_us = t0.elapsed().as_secs_f64() * 1e6;
            let t1 = Instant::now();
            if let Some(z) = self.unconstrained_optimum(lay) {
                let (inputs, states, slacks) = unpack(&self.gm, &self.hv, &z, lay);
                return QpSolution {
                    status: QpStatus::Solved,
                    inputs,
                    states,
                    slacks,
                    iterations: 0,
                    unconstrained: true,
                    rows: lay.m(),
                    solve_us: t1.elapsed().as_secs_f64() * 1e6,
                    update_us,
                };
            }
        }
        let settings = self.settings();
        let mut p_vals = std::mem::take(&mut self.p_vals);
        let mut a_vals = std::mem::take(&mut self.a_vals);
        let m = lay.m();
        let q = &self.g;
        let mut b_used = std::mem::take(&mut self.b_used);
        b_used.clear();
        b_used.extend_from_slice(&self.b[..m]);
        let b = &b_used;
        let Some(inst) = self.inst[idx].as_mut() else {
            return fail(QpStatus::OtherFailure, 0.0);
        };
        inst.p_pat.gather(&self.h, &mut p_vals, 2.0);
        inst.a_pat.gather(&self.a, &mut a_vals, 1.0);
        let mut ok = true;
        match inst.solver.as_mut() {
            Some(s) => {
                ok &= s.update_P(&p_vals).is_ok();
                ok &= s.update_A(&a_vals).is_ok();
                ok &= s.update_q(q).is_ok();
                ok &= s.update_b(b).is_ok();
            }
            None => {
                let p = inst.p_pat.csc(p_vals.clone());
                let a = inst.a_pat.csc(a_vals.clone());
                let mut cones: Vec<SupportedConeT<f64>> = Vec::with_capacity(2);
                if lay.n_eq() > 0 {
                    cones.push(ZeroConeT(lay.n_eq()));
                }
                cones.push(NonnegativeConeT(lay.n_ineq()));
                let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    DefaultSolver::new(&p, q, &a, b, &cones, settings)
                }));
                match built {
                    Ok(Ok(s)) => inst.solver = Some(s),
                    _ => ok = false,
                }
            }
        }
        self.p_vals = p_vals;
        self.a_vals = a_vals;
        self.b_used = b_used;
        let update_us = t0.elapsed().as_secs_f64() * 1e6;
        if !ok {
            inst.solver = None;
            return fail(QpStatus::OtherFailure, update_us);
        }
        let Some(solver) = inst.solver.as_mut() else {
            return fail(QpStatus::OtherFailure, update_us);
        };
        let t1 = Instant::now();
        let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| solver.solve()));
        let solve_us = t1.elapsed().as_secs_f64() * 1e6;
        if run.is_err() {
            inst.solver = None;
            let mut f = fail(QpStatus::SolverPanicked, update_us);
            f.solve_us = solve_us;
            return f;
        }
        let sol = &solver.solution;
        let mut status = QpStatus::from_clarabel(sol.status);
        let iterations = sol.iterations;
        if status.is_ok() && !sol.x.iter().all(|x| x.is_finite()) {
            status = QpStatus::NonFiniteSolution;
        }
        if !status.is_ok() {
            let mut f = fail(status, update_us);
            f.solve_us = solve_us;
            f.iterations = iterations;
            f.rows = m;
            return f;
        }
        let (inputs, states, slacks) = unpack(&self.gm, &self.hv, &sol.x, lay);
        QpSolution {
            status,
            inputs,
            states,
            slacks,
            iterations,
            unconstrained: false,
            rows: m,
            solve_us,
            update_us,
        }
    }

    /// The minimiser of the assembled cost `zᵀHz + gᵀz` alone, `z = −H⁻¹g / 2` (Cholesky),
    /// if H is positive definite and `z` satisfies every inequality row `A z ≤ b` of `lay`
    /// (condensed form: there are no equality rows). A convex QP whose unconstrained
    /// minimiser is feasible has it as its optimum, with every multiplier zero.
    fn unconstrained_optimum(&self, lay: Layout) -> Option<Vec<f64>> {
        let n = lay.n();
        let h = nalgebra::DMatrix::from_row_slice(n, n, &self.h.v[..n * n]);
        let rhs = nalgebra::DVector::from_iterator(n, self.g[..n].iter().map(|g| -0.5 * g));
        let z = h.cholesky()?.solve(&rhs);
        if !z.iter().all(|x| x.is_finite()) {
            return None;
        }
        let cols = self.a.cols;
        let feasible = (0..lay.m()).all(|r| {
            let row = &self.a.v[r * cols..r * cols + n];
            row.iter().zip(z.iter()).map(|(a, z)| a * z).sum::<f64>() <= self.b[r]
        });
        feasible.then(|| z.iter().copied().collect())
    }
}

/// Inputs, predicted states and slacks of a solution vector `z` of `lay`.
fn unpack(gm: &Dense, hv: &[f64], z: &[f64], lay: Layout) -> (Vec<Input>, Vec<State>, Vec<f64>) {
    let t_h = lay.t;
    let inputs: Vec<Input> = (0..t_h).map(|t| [z[lay.u(t, 0)], z[lay.u(t, 1)]]).collect();
    let slacks: Vec<f64> = (1..=t_h).map(|t| z[lay.e(t)]).collect();
    let states: Vec<State> = match lay.form {
        Formulation::Sparse => (1..=t_h)
            .map(|t| {
                [
                    z[lay.x(t, 0)],
                    z[lay.x(t, 1)],
                    z[lay.x(t, 2)],
                    z[lay.x(t, 3)],
                ]
            })
            .collect(),
        Formulation::Condensed => (0..t_h)
            .map(|t| {
                let mut s = [0.0; 4];
                for (k, sk) in s.iter_mut().enumerate() {
                    let row = 4 * t + k;
                    let mut v = hv[row];
                    for col in 0..2 * (t + 1) {
                        v += gm.get(row, col) * z[col];
                    }
                    *sk = v;
                }
                s
            })
            .collect(),
    };
    (inputs, states, slacks)
}
