//! Lagrangian dynamics with control on the embedding e(q) of the coordinates
//! (cos, sin for angles, r for positions), the corrected equation of
//! docs/paper.md:
//!
//!   qddot = M^-1 ( g(q) u - Mdot qdot + 1/2 d(qdot^T M qdot)/dq - dV/dq ).
//!
//! The parts M, V and g sit behind [`LagrangianParts`], so a learned model and
//! known physics (tests, control) run through the same equation. Derivatives
//! with respect to q are forward-mode tangents, so one backward trains all.
use crate::model::init::InitRng;
use crate::model::nets::{Act, Init, MassNet, Mlp};
use crate::system::CoordKind;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// How the coordinates are embedded: one (cos, sin) pair per angle, the value
/// itself per position, in the order of the coordinates.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Embedding {
    kinds: Vec<CoordKind>,
}

impl Embedding {
    /// The embedding of coordinates of these kinds.
    pub fn new(kinds: &[CoordKind]) -> Self {
        Self {
            kinds: kinds.to_vec(),
        }
    }

    /// Degrees of freedom n.
    pub fn n(&self) -> usize {
        self.kinds.len()
    }

    /// Size of e(q).
    pub fn dim(&self) -> usize {
        self.kinds
            .iter()
            .map(|k| match k {
                CoordKind::Angle => 2,
                CoordKind::Position => 1,
            })
            .sum()
    }

    /// Coordinate kinds.
    pub fn kinds(&self) -> &[CoordKind] {
        &self.kinds
    }

    /// e(0) [d]: (1, 0) per angle, 0 per position.
    pub fn origin(&self) -> Vec<f32> {
        self.kinds
            .iter()
            .flat_map(|k| match k {
                CoordKind::Angle => vec![1.0, 0.0],
                CoordKind::Position => vec![0.0],
            })
            .collect()
    }

    /// Offset of coordinate j in e.
    pub fn offset(&self, j: usize) -> usize {
        Embedding::new(&self.kinds[..j]).dim()
    }

    /// e(q) from coordinates q [B, n].
    pub fn embed(&self, q: Tensor<2>) -> Tensor<2> {
        let parts = self
            .kinds
            .iter()
            .enumerate()
            .flat_map(|(j, k)| {
                let qj = q.clone().narrow(1, j, 1);
                match k {
                    CoordKind::Angle => vec![qj.clone().cos(), qj.sin()],
                    CoordKind::Position => vec![qj],
                }
            })
            .collect();
        Tensor::cat(parts, 1)
    }

    /// q [B, n] back from e (angles by atan2).
    pub fn coordinates(&self, e: Tensor<2>) -> Tensor<2> {
        let parts = self
            .kinds
            .iter()
            .enumerate()
            .map(|(j, k)| {
                let o = self.offset(j);
                match k {
                    CoordKind::Angle => e
                        .clone()
                        .narrow(1, o + 1, 1)
                        .atan2(e.clone().narrow(1, o, 1)),
                    CoordKind::Position => e.clone().narrow(1, o, 1),
                }
            })
            .collect();
        Tensor::cat(parts, 1)
    }

    /// de/dq_j for every j: [n, B, dim]. For an angle (-sin, cos) in its slots.
    pub fn tangents(&self, e: Tensor<2>) -> Tensor<3> {
        let [b, _] = e.dims();
        let device = e.device();
        let per_j: Vec<Tensor<2>> = (0..self.n())
            .map(|j| {
                let parts = self
                    .kinds
                    .iter()
                    .enumerate()
                    .map(|(i, k)| {
                        let o = self.offset(i);
                        match (k, i == j) {
                            (CoordKind::Angle, true) => {
                                let c = e.clone().narrow(1, o, 1);
                                let s = e.clone().narrow(1, o + 1, 1);
                                Tensor::cat(vec![s.neg(), c], 1)
                            }
                            (CoordKind::Position, true) => Tensor::<2>::ones([b, 1], &device),
                            (CoordKind::Angle, false) => Tensor::<2>::zeros([b, 2], &device),
                            (CoordKind::Position, false) => Tensor::<2>::zeros([b, 1], &device),
                        }
                    })
                    .collect();
                Tensor::cat(parts, 1)
            })
            .collect();
        Tensor::stack(per_j, 0)
    }

    /// de/dt = sum_j de/dq_j qdot_j: [B, dim].
    pub fn rate(&self, e: Tensor<2>, qdot: Tensor<2>) -> Tensor<2> {
        let parts = self
            .kinds
            .iter()
            .enumerate()
            .flat_map(|(j, k)| {
                let o = self.offset(j);
                let w = qdot.clone().narrow(1, j, 1);
                match k {
                    CoordKind::Angle => {
                        let c = e.clone().narrow(1, o, 1);
                        let s = e.clone().narrow(1, o + 1, 1);
                        vec![s.neg().mul(w.clone()), c.mul(w)]
                    }
                    CoordKind::Position => vec![w],
                }
            })
            .collect();
        Tensor::cat(parts, 1)
    }
}

/// M(q), V(q) and g(q) of a controlled Lagrangian system, as functions of the
/// embedding e [B, dim], with directional derivatives along tangents
/// t [K, B, dim].
pub trait LagrangianParts {
    /// M [B, n, n] and dM along each tangent [K, B, n, n].
    fn mass_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<3>, Tensor<4>);
    /// V [B, 1] and dV along each tangent [K, B, 1].
    fn potential_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<2>, Tensor<3>);
    /// g [B, n, m].
    fn input_matrix(&self, e: Tensor<2>) -> Tensor<3>;
}

/// The learned parts: the reference's nets for M, V and g.
#[derive(Module, Debug)]
pub struct LearnedParts {
    mass: MassNet,
    potential: Mlp,
    input: Mlp,
    #[module(skip)]
    input_kind: InputMatrix,
    /// e(0), where a constant g is read.
    #[module(skip)]
    origin: Vec<f32>,
    /// 0 on the embedding entries of ignorable coordinates, 1 elsewhere;
    /// None when there are none.
    #[module(skip)]
    seen: Option<Vec<f32>>,
    #[module(skip)]
    n: usize,
    #[module(skip)]
    m: usize,
}

/// How the input matrix g depends on the coordinates (`model.input_matrix`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputMatrix {
    /// g(q), a tanh MLP of the embedding (the paper's).
    #[default]
    Learned,
    /// One learned n x m matrix, the same at every q: the truth for motors on
    /// the joints (MuJoCo's joint transmission: g is the gear), as on every
    /// system shipped here. It is the g net at the origin, g(e(q = 0)), so
    /// it learns at the net's pace, the weights keep their layout, and a run
    /// started from a g(q) model's weights starts from that model's g at
    /// q = 0 (a bare n x m parameter, which Adam moves by about the learning
    /// rate a step at most, was still near its zero start after 830 steps on
    /// the cartpole: results/cartpole_input_matrix.md).
    Constant,
}

/// Hidden sizes of the three dynamics nets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartsHidden {
    /// Mass-matrix net.
    pub mass: usize,
    /// Potential net.
    pub potential: usize,
    /// Input-matrix net.
    pub input: usize,
}

impl LearnedParts {
    /// Nets for the system of embedding `emb` with m inputs, g as
    /// `input_matrix` says, blind to the coordinates `ignorable` (indices).
    pub fn new(
        emb: &Embedding,
        m: usize,
        hidden: PartsHidden,
        (input_matrix, ignorable): (InputMatrix, &[usize]),
        rng: &mut InitRng,
        device: &Device,
    ) -> Self {
        let (d_in, n) = (emb.dim(), emb.n());
        let mlp = |h: usize, out: usize, rng: &mut InitRng| {
            Mlp::new(
                &[d_in, h, h, out],
                Act::Tanh,
                false,
                Init::Orthogonal,
                rng,
                device,
            )
        };
        let mass = MassNet::new(d_in, hidden.mass, n, rng, device);
        let potential = mlp(hidden.potential, 1, rng);
        let input = mlp(hidden.input, n * m, rng);
        Self {
            mass,
            potential,
            input,
            input_kind: input_matrix,
            origin: emb.origin(),
            seen: (!ignorable.is_empty()).then(|| {
                let mut seen = vec![1.0; d_in];
                for &j in ignorable {
                    let width = Embedding::new(&emb.kinds()[j..=j]).dim();
                    let at = emb.offset(j);
                    seen[at..at + width].fill(0.0);
                }
                seen
            }),
            n,
            m,
        }
    }

    /// Visits the input matrix's parameters alone.
    pub fn visit_input<V: burn::module::ModuleVisitor>(&self, visitor: &mut V) {
        self.input.visit(visitor);
    }

    /// How g depends on q in this model.
    pub fn input_kind(&self) -> InputMatrix {
        self.input_kind
    }

    /// V(e) [B, 1] alone.
    pub fn potential(&self, e: Tensor<2>) -> Tensor<2> {
        self.potential.forward(self.hide(e))
    }

    /// e [B, d] or tangents [k, B, d] with the ignorable coordinates'
    /// entries zeroed (a net of the hidden e has zero derivative along them).
    fn hide<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        match &self.seen {
            Some(seen) => {
                let mut shape = [1; D];
                shape[D - 1] = seen.len();
                let mask = Tensor::<1>::from_floats(seen.as_slice(), &x.device());
                x.mul(mask.reshape(shape))
            }
            None => x,
        }
    }
}

impl LagrangianParts for LearnedParts {
    fn mass_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<3>, Tensor<4>) {
        self.mass.forward_jvp(self.hide(e), self.hide(t))
    }

    fn potential_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<2>, Tensor<3>) {
        self.potential.forward_jvp(self.hide(e), self.hide(t))
    }

    fn input_matrix(&self, e: Tensor<2>) -> Tensor<3> {
        let [b, d] = e.dims();
        match self.input_kind {
            InputMatrix::Constant => {
                let origin = Tensor::<1>::from_floats(self.origin.as_slice(), &e.device());
                self.input
                    .forward(origin.reshape([1, d]))
                    .reshape([1, self.n, self.m])
                    .expand([b as i64, self.n as i64, self.m as i64])
            }
            InputMatrix::Learned => self
                .input
                .forward(self.hide(e))
                .reshape([b, self.n, self.m]),
        }
    }
}

/// The equation of motion for given parts. The latent state is z = [e, qdot].
pub fn derivative(
    parts: &impl LagrangianParts,
    emb: &Embedding,
    z: Tensor<2>,
    u: Tensor<2>,
) -> Tensor<2> {
    let de = emb.dim();
    let n = emb.n();
    let [b, _] = z.dims();
    let e = z.clone().narrow(1, 0, de);
    let qd = z.narrow(1, de, n);
    let t = emb.tangents(e.clone());
    let (m, dm) = parts.mass_jvp(e.clone(), t.clone());
    let (_, dv) = parts.potential_jvp(e.clone(), t);
    let g = parts.input_matrix(e.clone());
    // dm[j] = dM/dq_j, [n, B, n, n].
    let qd_col = qd.clone().reshape([b, n, 1]);
    let qd_j = qd.clone().swap_dims(0, 1).reshape([n, b, 1, 1]);
    let m_dot = dm.clone().mul(qd_j).sum_dim(0).reshape([b, n, n]);
    let m_dot_qd = m_dot.matmul(qd_col.clone()).reshape([b, n]);
    // qdot^T dM/dq_j qdot for every j: [n, B].
    let qd_rep = qd_col
        .clone()
        .unsqueeze::<4>()
        .expand([n as i64, b as i64, n as i64, 1]);
    let dm_qd = dm.matmul(qd_rep.clone());
    let quad = dm_qd.mul(qd_rep).sum_dim(2).reshape([n, b]).swap_dims(0, 1);
    let dv_dq = dv.reshape([n, b]).swap_dims(0, 1);
    let mu = u.dims()[1];
    let gu = g.matmul(u.reshape([b, mu, 1])).reshape([b, n]);
    let rhs = gu.sub(m_dot_qd).add(quad.mul_scalar(0.5)).sub(dv_dq);
    let qdd = solve(m, rhs);
    Tensor::cat(vec![emb.rate(e, qd), qdd], 1)
}

/// Solves M x = rhs for each sample: M [B, n, n] symmetric positive definite,
/// rhs [B, n]; closed form for the one- and two-DOF systems of the paper,
/// Cholesky beyond.
pub fn solve(m: Tensor<3>, rhs: Tensor<2>) -> Tensor<2> {
    let [b, n, _] = m.dims();
    match n {
        1 => rhs.div(m.reshape([b, 1])),
        2 => {
            let at = |i: usize, j: usize| m.clone().narrow(1, i, 1).narrow(2, j, 1).reshape([b, 1]);
            let (a, bb, d) = (at(0, 0), at(0, 1), at(1, 1));
            let det = a.clone().mul(d.clone()).sub(bb.clone().powi_scalar(2));
            let r0 = rhs.clone().narrow(1, 0, 1);
            let r1 = rhs.narrow(1, 1, 1);
            let x0 = d.mul(r0.clone()).sub(bb.clone().mul(r1.clone()));
            let x1 = a.mul(r1).sub(bb.mul(r0));
            Tensor::cat(vec![x0, x1], 1).div(det)
        }
        _ => cholesky_solve(m, rhs),
    }
}

/// M x = rhs by a Cholesky factorisation written with per-entry [B, 1]
/// tensors, so autodiff sees plain ops; for the few degrees of freedom of a
/// Cartesian latent (PAIG: 2 per object).
// Indices as in the textbook recurrences, which read l[i][j] and l[j][k].
#[allow(clippy::needless_range_loop)]
fn cholesky_solve(m: Tensor<3>, rhs: Tensor<2>) -> Tensor<2> {
    let [b, n, _] = m.dims();
    let at = |i: usize, j: usize| m.clone().narrow(1, i, 1).narrow(2, j, 1).reshape([b, 1]);
    // l[i][j] for j <= i.
    let mut l: Vec<Vec<Tensor<2>>> = Vec::with_capacity(n);
    for i in 0..n {
        let mut row: Vec<Tensor<2>> = Vec::with_capacity(i + 1);
        for j in 0..=i {
            let mut s = at(i, j);
            let lj = if j == i { &row } else { &l[j] };
            for k in 0..j {
                s = s.sub(row[k].clone().mul(lj[k].clone()));
            }
            row.push(if i == j {
                s.sqrt()
            } else {
                s.div(l[j][j].clone())
            });
        }
        l.push(row);
    }
    let r = |i: usize| rhs.clone().narrow(1, i, 1);
    let mut y: Vec<Tensor<2>> = Vec::with_capacity(n);
    for i in 0..n {
        let mut s = r(i);
        for (k, yk) in y.iter().enumerate() {
            s = s.sub(l[i][k].clone().mul(yk.clone()));
        }
        y.push(s.div(l[i][i].clone()));
    }
    let mut x: Vec<Option<Tensor<2>>> = vec![None; n];
    for i in (0..n).rev() {
        let mut s = y[i].clone();
        for (k, xk) in x.iter().enumerate().skip(i + 1) {
            let xk = xk.clone().expect("solved from the bottom up");
            s = s.sub(l[k][i].clone().mul(xk));
        }
        x[i] = Some(s.div(l[i][i].clone()));
    }
    Tensor::cat(x.into_iter().map(|v| v.expect("solved")).collect(), 1)
}
