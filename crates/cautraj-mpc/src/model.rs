//! Kinematic bicycle model at the rear axle (eqs. 14–19), its forward-Euler discretisation
//! (eq. 20) and the linearisation around a trajectory (eqs. 21–25, corrected).

/// State `[x, y, v, φ]` at the rear axle (eq. 14).
pub type State = [f64; 4];
/// Input `[a, δ]`: acceleration and front-wheel steering angle (eq. 15).
pub type Input = [f64; 2];

/// Index of each state component.
pub const IX: usize = 0;
pub const IY: usize = 1;
pub const IV: usize = 2;
pub const IPHI: usize = 3;

/// One-step affine model `s(t+1) = A s(t) + B u(t) + C` (eq. 21).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearisation {
    pub a: [[f64; 4]; 4],
    pub b: [[f64; 2]; 4],
    pub c: [f64; 4],
}

impl Linearisation {
    /// Apply the affine model to a state and input.
    pub fn apply(&self, s: &State, u: &Input) -> State {
        let mut out = self.c;
        for (i, o) in out.iter_mut().enumerate() {
            for j in 0..4 {
                *o += self.a[i][j] * s[j];
            }
            for j in 0..2 {
                *o += self.b[i][j] * u[j];
            }
        }
        out
    }
}

/// Kinematic bicycle with wheelbase `L` (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bicycle {
    pub wheelbase: f64,
}

impl Bicycle {
    pub fn new(wheelbase: f64) -> Self {
        Self { wheelbase }
    }

    /// Continuous-time dynamics, eqs. 16–19:
    /// ẋ = v cos φ, ẏ = v sin φ, v̇ = a, φ̇ = v tan δ / L.
    pub fn derivative(&self, s: &State, u: &Input) -> State {
        let (v, phi) = (s[IV], s[IPHI]);
        [
            v * phi.cos(),
            v * phi.sin(),
            u[0],
            v * u[1].tan() / self.wheelbase,
        ]
    }

    /// Forward-Euler step `s(t+1) = s(t) + ṡ Δt`, eq. 20. This is the discretisation the
    /// plant uses and the one the QP linearises, so the linear model is exact to first order.
    pub fn step(&self, s: &State, u: &Input, dt: f64) -> State {
        let d = self.derivative(s, u);
        [
            s[0] + d[0] * dt,
            s[1] + d[1] * dt,
            s[2] + d[2] * dt,
            s[3] + d[3] * dt,
        ]
    }

    /// Roll the Euler model forward from `s0` under `inputs`; returns `inputs.len() + 1`
    /// states starting with `s0`.
    pub fn rollout(&self, s0: &State, inputs: &[Input], dt: f64) -> Vec<State> {
        let mut out = Vec::with_capacity(inputs.len() + 1);
        out.push(*s0);
        let mut s = *s0;
        for u in inputs {
            s = self.step(&s, u, dt);
            out.push(s);
        }
        out
    }

    /// Linearisation of the Euler step around `(s̄, ū)`, eqs. 21–25 with the Jacobians
    /// derived from eq. 20 (the paper's eq. 23 A\[3,2\] and eq. 25 C\[3\] are misprinted):
    ///
    /// ```text
    /// A = I + Δt ∂f/∂s:   A[0,2] = cos φ̄ Δt,  A[0,3] = −v̄ sin φ̄ Δt,
    ///                     A[1,2] = sin φ̄ Δt,  A[1,3] =  v̄ cos φ̄ Δt,
    ///                     A[3,2] = tan δ̄ / L Δt            (paper: v̄ tan δ̄ / L Δt)
    /// B = Δt ∂f/∂u:       B[2,0] = Δt,  B[3,1] = v̄ / (L cos² δ̄) Δt
    /// C = f_d(s̄,ū) − A s̄ − B ū:
    ///     C = [v̄ φ̄ sin φ̄ Δt, −v̄ φ̄ cos φ̄ Δt, 0, −v̄ δ̄ / (L cos² δ̄) Δt]
    ///                                              (paper C[3]: +v̄ δ̄ / (L cos² φ̄) Δt)
    /// ```
    pub fn linearise(&self, s: &State, u: &Input, dt: f64) -> Linearisation {
        let (v, phi, delta) = (s[IV], s[IPHI], u[1]);
        let l = self.wheelbase;
        let (sp, cp) = phi.sin_cos();
        let cd = delta.cos();
        let cd2 = cd * cd;
        let mut a = [[0.0; 4]; 4];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        a[0][2] = cp * dt;
        a[0][3] = -v * sp * dt;
        a[1][2] = sp * dt;
        a[1][3] = v * cp * dt;
        a[3][2] = delta.tan() / l * dt;
        let mut b = [[0.0; 2]; 4];
        b[2][0] = dt;
        b[3][1] = v / (l * cd2) * dt;
        let c = [
            v * sp * phi * dt,
            -v * cp * phi * dt,
            0.0,
            -v * delta / (l * cd2) * dt,
        ];
        Linearisation { a, b, c }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn fd_check(model: &Bicycle, s: State, u: Input, dt: f64) -> Result<(), TestCaseError> {
        let lin = model.linearise(&s, &u, dt);
        // The affine model reproduces the nonlinear step at the linearisation point.
        let f0 = model.step(&s, &u, dt);
        let f_lin = lin.apply(&s, &u);
        for i in 0..4 {
            prop_assert!((f0[i] - f_lin[i]).abs() < 1e-9 * (1.0 + f0[i].abs()));
        }
        // Central differences for A and B.
        let h = 1e-6;
        for j in 0..4 {
            let mut sp = s;
            let mut sm = s;
            sp[j] += h;
            sm[j] -= h;
            let fp = model.step(&sp, &u, dt);
            let fm = model.step(&sm, &u, dt);
            for i in 0..4 {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                prop_assert!(
                    (fd - lin.a[i][j]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "A[{i},{j}] analytic {} fd {}",
                    lin.a[i][j],
                    fd
                );
            }
        }
        for j in 0..2 {
            let mut up = u;
            let mut um = u;
            up[j] += h;
            um[j] -= h;
            let fp = model.step(&s, &up, dt);
            let fm = model.step(&s, &um, dt);
            for i in 0..4 {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                prop_assert!(
                    (fd - lin.b[i][j]).abs() < 1e-6 * (1.0 + fd.abs()),
                    "B[{i},{j}] analytic {} fd {}",
                    lin.b[i][j],
                    fd
                );
            }
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]
        #[test]
        fn jacobians_match_finite_differences(
            x in -100.0..100.0f64, y in -10.0..10.0f64, v in 0.0..45.0f64,
            phi in -1.0..1.0f64, a in -6.0..6.0f64, delta in -0.78..0.78f64,
            l in 1.5..4.0f64, dt in 0.05..0.5f64,
        ) {
            fd_check(&Bicycle::new(l), [x, y, v, phi], [a, delta], dt)?;
        }
    }

    #[test]
    fn paper_a32_and_c3_are_not_the_jacobian() {
        // At v = 20, δ = 0.3 the paper's A[3,2] = v tan δ / L Δt differs from the derivative.
        let m = Bicycle::new(2.5);
        let (s, u, dt) = ([0.0, 0.0, 20.0, 0.1], [0.0, 0.3], 0.2);
        let lin = m.linearise(&s, &u, dt);
        let paper_a32 = s[2] * u[1].tan() / m.wheelbase * dt;
        assert!((lin.a[3][2] - paper_a32).abs() > 0.1);
        let paper_c3 = s[2] * u[1] / (m.wheelbase * s[3].cos().powi(2)) * dt;
        assert!((lin.c[3] - paper_c3).abs() > 0.1);
        // and ours reproduces the step exactly at the linearisation point
        let f = m.step(&s, &u, dt);
        let g = lin.apply(&s, &u);
        for i in 0..4 {
            assert!((f[i] - g[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn straight_line_rollout() {
        let m = Bicycle::new(2.7);
        let traj = m.rollout(&[0.0, 1.0, 10.0, 0.0], &[[1.0, 0.0]; 3], 0.5);
        assert_eq!(traj.len(), 4);
        assert!((traj[3][0] - (5.0 + 5.25 + 5.5)).abs() < 1e-12);
        assert!((traj[3][2] - 11.5).abs() < 1e-12);
        assert_eq!(traj[3][1], 1.0);
    }
}
