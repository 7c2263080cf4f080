//! The reference equations of motion of the paper's three systems in closed
//! form (docs/paper.md): mass matrix M(q), its derivatives, potential V(q)
//! and input matrix g(q). The test oracle: the MJCF files must reproduce
//! these, and the truth read off MuJoCo ([`crate::sim::truth::TrueModel`],
//! what the library compares against for any system) must equal them.
use crate::system::SystemKind;
use nalgebra::{DMatrix, DVector};

/// Pendulum: rod mass, length, gravity.
const PEND: (f64, f64, f64) = (1.0, 1.0, 10.0);
/// CartPole: cart mass, pole mass, pole half-length, gravity, hinge gear.
const CART: (f64, f64, f64, f64, f64) = (0.2, 0.5, 0.7, 9.8, 0.35);
/// Acrobot: link mass, link length, centre of mass, inertia about the COM, gravity.
const ACRO: (f64, f64, f64, f64, f64) = (1.0, 1.0, 0.5, 1.0, 9.8);

/// Closed-form Lagrangian model of one of the paper's systems.
#[derive(Debug, Clone, Copy)]
pub struct ClosedForm {
    kind: SystemKind,
    paper: Paper,
}

/// The systems with closed-form equations.
#[derive(Debug, Clone, Copy)]
enum Paper {
    Pendulum,
    Cartpole,
    Acrobot,
}

impl ClosedForm {
    /// The reference model of `kind`, if it is one of the paper's systems.
    pub fn new(kind: SystemKind) -> Option<Self> {
        let paper = match kind {
            SystemKind::Pendulum => Paper::Pendulum,
            SystemKind::Cartpole => Paper::Cartpole,
            SystemKind::Acrobot => Paper::Acrobot,
            _ => return None,
        };
        Some(Self { kind, paper })
    }

    /// Which system.
    pub fn kind(&self) -> SystemKind {
        self.kind
    }

    /// Mass matrix M(q).
    pub fn mass(&self, q: &[f64]) -> DMatrix<f64> {
        match self.paper {
            Paper::Pendulum => {
                let (m, l, _) = PEND;
                DMatrix::from_element(1, 1, m * l * l / 3.0)
            }
            Paper::Cartpole => {
                let (mc, mp, l, _, _) = CART;
                let i_com = mp * (2.0 * l) * (2.0 * l) / 12.0;
                let c = mp * l * q[1].cos();
                DMatrix::from_row_slice(2, 2, &[mc + mp, c, c, i_com + mp * l * l])
            }
            Paper::Acrobot => {
                let (m, l, lc, i, _) = ACRO;
                let c2 = q[1].cos();
                let d11 = m * lc * lc + m * (l * l + lc * lc + 2.0 * l * lc * c2) + 2.0 * i;
                let d12 = m * (lc * lc + l * lc * c2) + i;
                let d22 = m * lc * lc + i;
                DMatrix::from_row_slice(2, 2, &[d11, d12, d12, d22])
            }
        }
    }

    /// dM/dq_k for every k.
    pub fn mass_grad(&self, q: &[f64]) -> Vec<DMatrix<f64>> {
        match self.paper {
            Paper::Pendulum => vec![DMatrix::zeros(1, 1)],
            Paper::Cartpole => {
                let (_, mp, l, _, _) = CART;
                let s = -mp * l * q[1].sin();
                vec![
                    DMatrix::zeros(2, 2),
                    DMatrix::from_row_slice(2, 2, &[0.0, s, s, 0.0]),
                ]
            }
            Paper::Acrobot => {
                let (m, l, lc, _, _) = ACRO;
                let s = -m * l * lc * q[1].sin();
                vec![
                    DMatrix::zeros(2, 2),
                    DMatrix::from_row_slice(2, 2, &[2.0 * s, s, s, 0.0]),
                ]
            }
        }
    }

    /// Potential energy V(q).
    pub fn potential(&self, q: &[f64]) -> f64 {
        match self.paper {
            Paper::Pendulum => {
                let (m, l, g) = PEND;
                m * g * 0.5 * l * q[0].cos()
            }
            Paper::Cartpole => {
                let (_, mp, l, g, _) = CART;
                mp * g * l * q[1].cos()
            }
            Paper::Acrobot => {
                let (m, l, lc, _, g) = ACRO;
                -(m * lc + m * l) * g * q[0].cos() - m * lc * g * (q[0] + q[1]).cos()
            }
        }
    }

    /// dV/dq.
    pub fn potential_grad(&self, q: &[f64]) -> DVector<f64> {
        match self.paper {
            Paper::Pendulum => {
                let (m, l, g) = PEND;
                DVector::from_element(1, -m * g * 0.5 * l * q[0].sin())
            }
            Paper::Cartpole => {
                let (_, mp, l, g, _) = CART;
                DVector::from_row_slice(&[0.0, -mp * g * l * q[1].sin()])
            }
            Paper::Acrobot => {
                let (m, l, lc, _, g) = ACRO;
                let s12 = m * lc * g * (q[0] + q[1]).sin();
                DVector::from_row_slice(&[(m * lc + m * l) * g * q[0].sin() + s12, s12])
            }
        }
    }

    /// Input matrix g(q): generalised force = g(q) u.
    pub fn input_matrix(&self, _q: &[f64]) -> DMatrix<f64> {
        match self.paper {
            Paper::Pendulum => DMatrix::identity(1, 1),
            Paper::Cartpole => DMatrix::from_diagonal(&DVector::from_row_slice(&[1.0, CART.4])),
            Paper::Acrobot => DMatrix::identity(2, 2),
        }
    }

    /// qddot = M^-1 (g u - Mdot qdot + 1/2 d(qdot^T M qdot)/dq - dV/dq): the
    /// corrected Lagrangian equation of docs/paper.md.
    pub fn acceleration(&self, state: &[f64], u: &[f64]) -> Vec<f64> {
        let n = state.len() / 2;
        let (q, qd) = state.split_at(n);
        let qd_v = DVector::from_row_slice(qd);
        let dm = self.mass_grad(q);
        let mut m_dot = DMatrix::zeros(n, n);
        for (k, dmk) in dm.iter().enumerate() {
            m_dot += dmk * qd[k];
        }
        let quad =
            DVector::from_iterator(n, dm.iter().map(|dmk| (qd_v.transpose() * dmk * &qd_v)[0]));
        let rhs = self.input_matrix(q) * DVector::from_row_slice(u) - m_dot * &qd_v + quad * 0.5
            - self.potential_grad(q);
        let qdd = self
            .mass(q)
            .cholesky()
            .expect("the mass matrix is positive definite")
            .solve(&rhs);
        qdd.iter().copied().collect()
    }

    /// Total energy T + V.
    pub fn energy(&self, state: &[f64]) -> f64 {
        let n = state.len() / 2;
        let (q, qd) = state.split_at(n);
        let qd_v = DVector::from_row_slice(qd);
        0.5 * (qd_v.transpose() * self.mass(q) * &qd_v)[0] + self.potential(q)
    }

    /// One classical RK4 step of length h with constant control.
    pub fn rk4_step(&self, state: &[f64], u: &[f64], h: f64) -> Vec<f64> {
        let f = |s: &[f64]| -> Vec<f64> {
            let n = s.len() / 2;
            let mut d = s[n..].to_vec();
            d.extend(self.acceleration(s, u));
            d
        };
        let add = |s: &[f64], k: &[f64], a: f64| -> Vec<f64> {
            s.iter().zip(k).map(|(x, y)| x + a * y).collect()
        };
        let k1 = f(state);
        let k2 = f(&add(state, &k1, h / 2.0));
        let k3 = f(&add(state, &k2, h / 2.0));
        let k4 = f(&add(state, &k3, h));
        (0..state.len())
            .map(|i| state[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
            .collect()
    }
}
