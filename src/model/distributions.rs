//! The latent distributions: von Mises on the circle for angles (with its KL
//! to the uniform distribution) and Gaussians for translations.
//!
//! Sampling is reparameterised and never returns NaN: the acceptance step of
//! Wood's algorithm runs on the host with a bounded number of proposals, and
//! the accepted proposal becomes a smooth function of kappa and the mean.
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;

/// Proposals per sample before the last one is kept regardless (the
/// acceptance rate on S^1 is above 0.6 at every kappa, so 64 failures in a row
/// has probability below 1e-25).
const MAX_PROPOSALS: usize = 64;

/// von Mises distributions with mean direction `mean` ([B, 2] unit (cos, sin))
/// and concentration `kappa` ([B, 1], > 0).
#[derive(Debug, Clone)]
pub struct VonMises {
    /// Mean direction as (cos, sin), unit length.
    pub mean: Tensor<2>,
    /// Concentration.
    pub kappa: Tensor<2>,
}

impl VonMises {
    /// Reparameterised samples [B, 2] on the unit circle.
    pub fn rsample(&self, rng: &mut impl Rng) -> Tensor<2> {
        let device = self.kappa.device();
        let kappas: Vec<f32> = self
            .kappa
            .clone()
            .try_into_vec_as::<f32>()
            .expect("kappa is a float tensor");
        let b = kappas.len();
        let mut eps = Vec::with_capacity(b);
        let mut sign = Vec::with_capacity(b);
        for &k in &kappas {
            eps.push(wood_proposal(k as f64, rng) as f32);
            sign.push(if rng.random::<bool>() { 1.0f32 } else { -1.0 });
        }
        let eps = Tensor::<2>::from_data(TensorData::new(eps, [b, 1]), &device);
        let sign = Tensor::<2>::from_data(TensorData::new(sign, [b, 1]), &device);
        let w = wood_w(self.kappa.clone(), eps);
        let sin_t = w
            .clone()
            .powi_scalar(2)
            .neg()
            .add_scalar(1.0)
            .clamp_min(1e-12)
            .sqrt()
            .mul(sign);
        let c = self.mean.clone().narrow(1, 0, 1);
        let s = self.mean.clone().narrow(1, 1, 1);
        // Rotate the mean direction by the sampled angle (cos = w).
        let x = c.clone().mul(w.clone()).sub(s.clone().mul(sin_t.clone()));
        let y = s.mul(w).add(c.mul(sin_t));
        Tensor::cat(vec![x, y], 1)
    }

    /// KL(vM(kappa) || uniform on S^1) per sample, [B, 1].
    pub fn kl_to_uniform(&self) -> Tensor<2> {
        kl_vm_uniform(self.kappa.clone())
    }
}

/// b(kappa) of Wood's algorithm on S^1 in the cancellation-free form
/// 1 / (2 kappa + sqrt(4 kappa^2 + 1)).
fn wood_b_f64(k: f64) -> f64 {
    1.0 / (2.0 * k + (4.0 * k * k + 1.0).sqrt())
}

/// w = cos(angle) from a Beta(1/2, 1/2) proposal `eps`, differentiable in kappa.
fn wood_w(kappa: Tensor<2>, eps: Tensor<2>) -> Tensor<2> {
    let k2 = kappa.clone().mul_scalar(2.0);
    let b = k2
        .clone()
        .mul(k2.clone())
        .add_scalar(1.0)
        .sqrt()
        .add(k2)
        .recip();
    let num = b
        .clone()
        .add_scalar(1.0)
        .mul(eps.clone())
        .neg()
        .add_scalar(1.0);
    let den = b.neg().add_scalar(1.0).mul(eps).neg().add_scalar(1.0);
    num.div(den)
}

/// Host side of Wood's rejection sampler on S^1: the accepted Beta(1/2, 1/2)
/// proposal for concentration `k`.
fn wood_proposal(k: f64, rng: &mut impl Rng) -> f64 {
    let b = wood_b_f64(k);
    let x0 = (1.0 - b) / (1.0 + b);
    let c = k * x0 + (1.0 - x0 * x0).ln();
    let mut eps = 0.0;
    for _ in 0..MAX_PROPOSALS {
        // Beta(1/2, 1/2) is the arcsine law: sin^2(pi u / 2).
        let u: f64 = rng.random();
        eps = (std::f64::consts::FRAC_PI_2 * u).sin().powi(2);
        let w = (1.0 - (1.0 + b) * eps) / (1.0 - (1.0 - b) * eps);
        let v: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
        if k * w + (1.0 - x0 * w).ln() - c >= v.ln() {
            break;
        }
    }
    eps
}

/// Coefficients of Abramowitz & Stegun 9.8.1-9.8.4.
const I0_SMALL: [f64; 7] = [
    1.0, 3.5156229, 3.0899424, 1.2067492, 0.2659732, 0.0360768, 0.0045813,
];
const I1_SMALL: [f64; 7] = [
    0.5, 0.87890594, 0.51498869, 0.15084934, 0.02658733, 0.00301532, 0.00032411,
];
const I0_LARGE: [f64; 9] = [
    0.39894228,
    0.01328592,
    0.00225319,
    -0.00157565,
    0.00916281,
    -0.02057706,
    0.02635537,
    -0.01647633,
    0.00392377,
];
const I1_LARGE: [f64; 9] = [
    0.39894228,
    -0.03988024,
    -0.00362018,
    0.00163801,
    -0.01031555,
    0.02282967,
    -0.02895312,
    0.01787654,
    -0.00420059,
];

fn poly(x: Tensor<2>, c: &[f64]) -> Tensor<2> {
    let mut acc = x.zeros_like().add_scalar(c[c.len() - 1]);
    for &ci in c[..c.len() - 1].iter().rev() {
        acc = acc.mul(x.clone()).add_scalar(ci);
    }
    acc
}

/// log I0(k) and I1(k) / I0(k) for k > 0 (elementwise), from the
/// exponentially scaled polynomial forms, so neither overflows.
pub fn log_i0_and_ratio(k: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let small = k.clone().lower_elem(3.75);
    // Small branch (k < 3.75): t = (k / 3.75)^2; clamp keeps the unused
    // branch finite.
    let ks = k.clone().clamp_max(3.75);
    let t = ks.clone().div_scalar(3.75).powi_scalar(2);
    let i0s = poly(t.clone(), &I0_SMALL);
    let i1s = poly(t, &I1_SMALL).mul(ks);
    let log_i0_s = i0s.clone().log();
    let ratio_s = i1s.div(i0s);
    // Large branch: u = 3.75 / k, both scaled by sqrt(k) e^-k.
    let kl = k.clone().clamp_min(3.75);
    let u = kl.clone().recip().mul_scalar(3.75);
    let i0l = poly(u.clone(), &I0_LARGE);
    let i1l = poly(u, &I1_LARGE);
    let log_i0_l = i0l
        .clone()
        .log()
        .add(kl.clone())
        .sub(kl.log().mul_scalar(0.5));
    let ratio_l = i1l.div(i0l);
    (
        log_i0_l.mask_where(small.clone(), log_i0_s),
        ratio_l.mask_where(small, ratio_s),
    )
}

/// KL(vM(k) || U(S^1)) = k I1(k)/I0(k) - log I0(k), elementwise.
pub fn kl_vm_uniform(k: Tensor<2>) -> Tensor<2> {
    let (log_i0, ratio) = log_i0_and_ratio(k.clone());
    k.mul(ratio).sub(log_i0)
}

/// Host (f64) log I0 and I1/I0 with the same approximation, for tests and
/// evaluation.
pub fn log_i0_and_ratio_f64(k: f64) -> (f64, f64) {
    let p = |x: f64, c: &[f64]| c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci);
    if k < 3.75 {
        let t = (k / 3.75).powi(2);
        let i0 = p(t, &I0_SMALL);
        (i0.ln(), p(t, &I1_SMALL) * k / i0)
    } else {
        let u = 3.75 / k;
        let (i0, i1) = (p(u, &I0_LARGE), p(u, &I1_LARGE));
        (i0.ln() + k - 0.5 * k.ln(), i1 / i0)
    }
}

/// Gaussians N(mean, var) for translational coordinates ([B, 1] each).
#[derive(Debug, Clone)]
pub struct Gaussian {
    /// Mean.
    pub mean: Tensor<2>,
    /// Variance (> 0).
    pub var: Tensor<2>,
}

impl Gaussian {
    /// Reparameterised samples mean + sqrt(var) * N(0, 1).
    pub fn rsample(&self, rng: &mut impl Rng) -> Tensor<2> {
        let [b, d] = self.mean.dims();
        let noise: Vec<f32> = (0..b * d).map(|_| standard_normal(rng) as f32).collect();
        let noise = Tensor::<2>::from_data(TensorData::new(noise, [b, d]), &self.mean.device());
        self.mean.clone().add(self.var.clone().sqrt().mul(noise))
    }

    /// KL(N(mean, var) || N(0, 1)) per sample, [B, 1].
    pub fn kl_to_standard(&self) -> Tensor<2> {
        let v = self.var.clone();
        v.clone()
            .add(self.mean.clone().powi_scalar(2))
            .sub_scalar(1.0)
            .sub(v.log())
            .mul_scalar(0.5)
            .sum_dim(1)
    }
}

/// Box-Muller standard normal.
fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A device-side constant from host values, [B, D].
pub fn constant(values: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::<2>::from_data(TensorData::new(values, shape), device)
}
