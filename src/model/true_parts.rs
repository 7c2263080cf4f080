//! Known physics behind the [`LagrangianParts`] trait: the M, V and g of
//! [`TrueModel`] (read off MuJoCo) on the embedding of the joint coordinates. Lets the
//! tests (and the controller's checks) run the same Lagrangian layer on the
//! true system. Computed on the host in f64; no gradients flow through it.
use crate::error::Result;
use crate::model::lagrangian::{Embedding, LagrangianParts};
use crate::sim::truth::TrueModel;
use crate::system::{CoordKind, SystemKind};
use burn::tensor::{Tensor, TensorData};

/// The true parts of one system, on the embedding of its joint coordinates.
#[derive(Debug, Clone)]
pub struct TrueParts {
    model: TrueModel,
    emb: Embedding,
}

impl TrueParts {
    /// The parts of `kind` (coordinates as in the state layout).
    pub fn new(kind: SystemKind) -> Result<Self> {
        Ok(Self {
            model: TrueModel::new(kind)?,
            emb: Embedding::new(&kind.spec().kinds()),
        })
    }

    /// The embedding these parts read.
    pub fn embedding(&self) -> &Embedding {
        &self.emb
    }

    /// Coordinates of each row of e, and the coordinate change each tangent
    /// row stands for (de = sum_j de/dq_j dq_j, read back per slot).
    fn decode(&self, e: &[f64], dim: usize) -> Vec<Vec<f64>> {
        e.chunks(dim)
            .map(|row| {
                self.emb
                    .kinds()
                    .iter()
                    .enumerate()
                    .map(|(j, k)| {
                        let o = self.emb.offset(j);
                        match k {
                            CoordKind::Angle => row[o + 1].atan2(row[o]),
                            CoordKind::Position => row[o],
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// dq of tangent row `t` at embedding row `e`: for an angle slot (c, s)
    /// a tangent (-s, c) dq gives dq = -s t0 + c t1.
    fn dq(&self, e: &[f64], t: &[f64]) -> Vec<f64> {
        self.emb
            .kinds()
            .iter()
            .enumerate()
            .map(|(j, k)| {
                let o = self.emb.offset(j);
                match k {
                    CoordKind::Angle => -e[o + 1] * t[o] + e[o] * t[o + 1],
                    CoordKind::Position => t[o],
                }
            })
            .collect()
    }
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.try_into_vec_as::<f64>().expect("float tensor")
}

fn device_tensor<const D: usize>(v: Vec<f64>, shape: [usize; D], like: &Tensor<2>) -> Tensor<D> {
    let v: Vec<f32> = v.into_iter().map(|x| x as f32).collect();
    Tensor::<D>::from_data(TensorData::new(v, shape), &like.device())
}

impl LagrangianParts for TrueParts {
    fn mass_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<3>, Tensor<4>) {
        let [k, b, dim] = t.dims();
        let n = self.emb.n();
        let (eh, th) = (host(e.clone()), host(t));
        let qs = self.decode(&eh, dim);
        let mut m = Vec::with_capacity(b * n * n);
        let mut dm = vec![0.0; k * b * n * n];
        for (i, q) in qs.iter().enumerate() {
            m.extend(self.model.mass(q).transpose().iter());
            let grads = self.model.mass_grad(q);
            for kk in 0..k {
                let row = &th[(kk * b + i) * dim..(kk * b + i + 1) * dim];
                let dq = self.dq(&eh[i * dim..(i + 1) * dim], row);
                let out = &mut dm[(kk * b + i) * n * n..(kk * b + i + 1) * n * n];
                for (g, d) in grads.iter().zip(&dq) {
                    // Row-major copy of the n x n matrix (nalgebra is column-major).
                    for (o, v) in out.iter_mut().zip(g.transpose().iter()) {
                        *o += v * d;
                    }
                }
            }
        }
        (
            device_tensor(m, [b, n, n], &e),
            device_tensor(dm, [k, b, n, n], &e),
        )
    }

    fn potential_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<2>, Tensor<3>) {
        let [k, b, dim] = t.dims();
        let (eh, th) = (host(e.clone()), host(t));
        let qs = self.decode(&eh, dim);
        let v: Vec<f64> = qs.iter().map(|q| self.model.potential(q)).collect();
        let mut dv = vec![0.0; k * b];
        for (i, q) in qs.iter().enumerate() {
            let grad = self.model.potential_grad(q);
            for kk in 0..k {
                let row = &th[(kk * b + i) * dim..(kk * b + i + 1) * dim];
                let dq = self.dq(&eh[i * dim..(i + 1) * dim], row);
                dv[kk * b + i] = grad.iter().zip(&dq).map(|(g, d)| g * d).sum();
            }
        }
        (
            device_tensor(v, [b, 1], &e),
            device_tensor(dv, [k, b, 1], &e),
        )
    }

    fn input_matrix(&self, e: Tensor<2>) -> Tensor<3> {
        let [b, dim] = e.dims();
        let eh = host(e.clone());
        let qs = self.decode(&eh, dim);
        let n = self.emb.n();
        let mut g = Vec::new();
        let mut m = 0;
        for q in &qs {
            let gq = self.model.input_matrix(q);
            m = gq.ncols();
            g.extend(gq.transpose().iter());
        }
        device_tensor(g, [b, n, m], &e)
    }
}
