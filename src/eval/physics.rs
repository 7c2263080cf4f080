//! The learned physics against the true: V, the input response M^-1 g, and
//! the control warning it gives.
use super::fits::{affine_fit, learned_coordinates, object_truth};
use super::report::{CoordFit, EvalReport, InputResponse};
use crate::data::DataSet;
use crate::model::lagrangian::{Embedding, LagrangianParts};
use crate::model::CaVae;
use crate::sim::truth::TrueModel;
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::{DMatrix, DVector};
use std::path::Path;

/// Pearson correlation and least-squares scale of the learned V against the
/// true V at the true configurations of up to 2048 frames of `ds`, each
/// mapped to learned coordinates through the inverse fits (None without a
/// learned V: the MLP dynamics). The true V is MuJoCo's, whose zero is
/// arbitrary, which neither number sees.
pub fn potential_fit(
    model: &CaVae,
    truth: &TrueModel,
    fits: &[CoordFit],
    ds: &DataSet,
    device: &Device,
) -> Option<(f64, f64)> {
    let parts = model.parts()?;
    let spec = ds.spec();
    let (s, n) = (spec.state_dim(), spec.nq());
    let frames = ds.n_controls * ds.n_traj * ds.n_frames;
    let step = frames.div_ceil(2048).max(1);
    let picked: Vec<usize> = (0..frames).step_by(step).collect();
    let mut learned = Vec::with_capacity(picked.len() * n);
    let mut true_v = Vec::with_capacity(picked.len());
    for &i in &picked {
        let q = &ds.states[i * s..i * s + n];
        learned.extend(learned_coordinates(spec, fits, q).iter().map(|&x| x as f32));
        let qf: Vec<f64> = q.iter().map(|&v| v as f64).collect();
        true_v.push(truth.potential(&qf));
    }
    let q = Tensor::<2>::from_data(TensorData::new(learned, [picked.len(), n]), device);
    let e = model.embedding().embed(q);
    let v: Vec<f64> = parts
        .potential(e)
        .try_into_vec_as::<f32>()
        .expect("float tensor")
        .into_iter()
        .map(|x| x as f64)
        .collect();
    Some((pearson(&v, &true_v), affine_fit(&true_v, &v).0))
}

/// [`InputResponse`] of `parts` (on embedding `emb`, coordinates related to
/// the truth by `fits`) at the true configuration `q`, against `truth`'s.
pub fn input_response(
    parts: &dyn LagrangianParts,
    emb: &Embedding,
    fits: &[CoordFit],
    truth: &TrueModel,
    q: &[f64],
    device: &Device,
) -> InputResponse {
    let spec = truth.kind().spec();
    let n = fits.len();
    let learned_q: Vec<f32> = learned_coordinates(spec, fits, q)
        .iter()
        .map(|&x| x as f32)
        .collect();
    let e = emb.embed(Tensor::<2>::from_data(
        TensorData::new(learned_q, [1, n]),
        device,
    ));
    let (m, _) = parts.mass_jvp(e.clone(), emb.tangents(e.clone()));
    let g = parts.input_matrix(e);
    let inputs = g.dims()[2];
    let host = |t: Tensor<3>, rows: usize, cols: usize| {
        let v: Vec<f32> = t.try_into_vec_as::<f32>().expect("float tensor");
        DMatrix::from_row_iterator(rows, cols, v.into_iter().map(f64::from))
    };
    let (m, g) = (host(m, n, n), host(g, n, inputs));
    let solve = |m: DMatrix<f64>, g: &DMatrix<f64>| {
        m.lu()
            .solve(g)
            .unwrap_or_else(|| DMatrix::from_element(g.nrows(), g.ncols(), f64::NAN))
    };
    // Learned coordinate j = (object_truth_j(q) - offset_j) / scale_j, and
    // object_truth is linear in q (a sum of joint angles up the chain): so
    // learned accelerations are D T qddot with D = diag(1 / scale) and T
    // that sum; their true-coordinate rows are T^-1 D^-1 times the learned.
    let mut t = DMatrix::<f64>::zeros(n, n);
    for k in 0..n {
        let mut unit = vec![0.0; n];
        unit[k] = 1.0;
        for j in 0..n {
            t[(j, k)] = object_truth(spec, j, &unit);
        }
    }
    let d_inv = DMatrix::from_diagonal(&DVector::from_iterator(n, fits.iter().map(|f| f.scale)));
    let to_true = t
        .try_inverse()
        .expect("a chain of joint angles is invertible")
        * d_inv;
    let learned = to_true * solve(m, &g);
    let truth = solve(truth.mass(q), &truth.input_matrix(q));
    let rows = |a: &DMatrix<f64>| {
        (0..a.nrows())
            .map(|i| (0..a.ncols()).map(|j| a[(i, j)]).collect())
            .collect()
    };
    let det = |a: &DMatrix<f64>| a.is_square().then(|| a.determinant());
    InputResponse {
        at: q.to_vec(),
        det_learned: det(&learned),
        det_true: det(&truth),
        alignment: alignment(&learned, &truth),
        learned: rows(&learned),
        truth: rows(&truth),
    }
}

/// min over unit x of x . P x / |P|_2 for P = truth learned^-1: how much of
/// an acceleration the controller commands through the learned response the
/// plant realises along it, at worst; 1 when P is a positive multiple of the
/// identity, <= 0 when some command is not realised or reversed. None where
/// the response is not square or the learned one is singular.
pub fn alignment(learned: &DMatrix<f64>, truth: &DMatrix<f64>) -> Option<f64> {
    if !learned.is_square() {
        return None;
    }
    let p = truth * learned.clone().try_inverse()?;
    let sym = (&p + p.transpose()) * 0.5;
    let lowest = sym.symmetric_eigenvalues().min();
    let norm = p.singular_values().max();
    (norm > 0.0 && lowest.is_finite()).then(|| lowest / norm)
}

/// A warning for a controller aimed at `goal`, when the run's saved
/// `eval.json` found the learned forced response there turned the other way
/// round from the true one; None when it did not, or says nothing of that
/// goal (no report, an older one, another goal).
pub fn orientation_warning(run: &Path, goal: &[f64]) -> Option<String> {
    let path = run.join("eval.json");
    let report: EvalReport = serde_json::from_slice(&std::fs::read(&path).ok()?).ok()?;
    let ir = report.input_response?;
    let same_goal =
        ir.at.len() == goal.len() && ir.at.iter().zip(goal).all(|(a, b)| (a - b).abs() < 1e-9);
    let (learned, truth) = (ir.det_learned?, ir.det_true?);
    (same_goal && ir.turned_round()?).then(|| {
        format!(
            "{}: the learned forced response M^-1 g at this goal has the opposite orientation to the true one (det {learned:+.3} against {truth:+.3}); the controller inverts the learned g there, so expect it to fail whatever the gains",
            path.display()
        )
    })
}

/// Pearson correlation coefficient.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}
