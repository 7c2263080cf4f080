//! The paper's model, as parts: networks ([`nets`]), latent distributions
//! ([`distributions`]), Lagrangian dynamics ([`lagrangian`]), integrators
//! ([`integrate`]), the spatial transformer ([`spatial`]), and the
//! coordinate-aware encoder ([`encoder`]) and decoder ([`decoder`]).
//! [`PendulumVae`] composes them for the pendulum.
pub mod activation_fused;
pub mod decoder;
pub mod distributions;
pub mod encoder;
pub mod integrate;
pub mod lagrangian;
pub mod nets;
pub mod spatial;
pub mod spatial_fused;

use crate::system::{CoordKind, DT};
use burn::module::Module;
use burn::tensor::{Device, Tensor};
use decoder::{draw_rotated, ContentNet};
use distributions::VonMises;
use encoder::{angular_velocity, AngleCode, AngleEncoder};
use integrate::{rollout, Integrator};
use lagrangian::{derivative, Embedding, LearnedParts, PartsHidden};
use rand::Rng;
use spatial::{sq_error_shared, Pose};

/// Whether `device` is burn's flex CPU backend, where the fused kernels of
/// [`spatial_fused`] and [`activation_fused`] apply.
pub(crate) fn is_flex(device: &Device) -> bool {
    matches!(
        device.clone().without_autodiff().as_dispatch(),
        burn::backend::DispatchDevice::Flex(_)
    )
}

/// Sizes and choices of the model (the `model:` section of a config).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// `cavae` (sampled von Mises latents and their KL) or `caae`
    /// (deterministic means, no KL).
    pub variant: Variant,
    /// Hidden width of the encoder MLPs.
    pub encoder_hidden: usize,
    /// Hidden width of the content MLPs.
    pub content_hidden: usize,
    /// Hidden widths of the M, V and g nets.
    pub dynamics_hidden: PartsHidden,
}

/// Probabilistic or deterministic latents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// Coordinate-aware VAE.
    Cavae,
    /// Coordinate-aware autoencoder.
    Caae,
}

/// The Lagrangian caVAE of the pendulum: image -> angle -> Lagrangian
/// rollout -> rotated content image.
#[derive(Module, Debug)]
pub struct PendulumVae {
    encoder: AngleEncoder,
    parts: LearnedParts,
    content: ContentNet,
    #[module(skip)]
    emb: Embedding,
    #[module(skip)]
    variational: bool,
    #[module(skip)]
    side: usize,
}

/// The terms of the loss for one batch.
#[derive(Debug, Clone)]
pub struct Forward {
    /// Squared error summed over frames and pixels, mean over the batch.
    pub recon: Tensor<1>,
    /// KL of the frame-0 latent to the prior, mean over the batch (0 for caAE).
    pub kl: Tensor<1>,
    /// (mean ||(alpha, beta)|| - 1)^2 of frame 0.
    pub norm_penalty: Tensor<1>,
}

impl PendulumVae {
    /// A freshly initialised model for `side` x `side` grey frames.
    pub fn new(cfg: &ModelConfig, side: usize, device: &Device) -> Self {
        let emb = Embedding::new(&[CoordKind::Angle]);
        Self {
            encoder: AngleEncoder::new(side * side, cfg.encoder_hidden, device),
            parts: LearnedParts::new(emb.dim(), 1, 1, cfg.dynamics_hidden, device),
            content: ContentNet::new(side * side, cfg.content_hidden, device),
            emb,
            variational: cfg.variant == Variant::Cavae,
            side,
        }
    }

    /// Encodes frames [B, H*W].
    pub fn encode(&self, x: Tensor<2>) -> AngleCode {
        self.encoder.forward(x)
    }

    /// The learned dynamics parts.
    pub fn parts(&self) -> &LearnedParts {
        &self.parts
    }

    /// The latent state embedding.
    pub fn embedding(&self) -> &Embedding {
        &self.emb
    }

    /// The initial latent state z0 = [cos, sin, phidot] from the first two
    /// frames (sampled for the VAE when `rng` is given, the mean otherwise).
    pub fn initial_state<R: Rng>(
        &self,
        x0: Tensor<2>,
        x1: Tensor<2>,
        rng: Option<&mut R>,
    ) -> (Tensor<2>, AngleCode) {
        // Both frames through the encoder as one batch: one larger matmul per
        // layer instead of two.
        let b = x0.dims()[0];
        let both = self.encode(Tensor::cat(vec![x0, x1], 0));
        let (c0, c1) = (both.rows(0, b), both.rows(b, b));
        let q0 = match rng {
            Some(rng) if self.variational => VonMises {
                mean: c0.mean.clone(),
                kappa: c0.kappa.clone(),
            }
            .rsample(rng),
            _ => c0.mean.clone(),
        };
        let qdot = angular_velocity(c0.mean.clone(), c1.mean, DT);
        (Tensor::cat(vec![q0, qdot], 1), c0)
    }

    /// Rolls the latent state forward `steps` frames under controls u [B, 1].
    pub fn rollout(
        &self,
        z0: Tensor<2>,
        u: Tensor<2>,
        steps: usize,
        method: Integrator,
    ) -> Vec<Tensor<2>> {
        let f = |z: Tensor<2>| derivative(&self.parts, &self.emb, z, u.clone());
        rollout(&f, z0, DT, steps, method)
    }

    /// Decodes latent states [N, 3] into frames [N, H*W].
    pub fn decode(&self, z: Tensor<2>) -> Tensor<2> {
        let content = self.content.content(&z.device());
        draw_rotated(content, z.narrow(1, 0, 2), self.side, self.side)
    }

    /// Deterministic prediction: encodes the means of frames x0 and x1
    /// ([B, H*W] each), rolls the dynamics `steps` frames under u [B, m] and
    /// decodes them all: [(steps + 1) * B, H*W], time-major.
    pub fn predict(
        &self,
        x0: Tensor<2>,
        x1: Tensor<2>,
        u: Tensor<2>,
        steps: usize,
        method: Integrator,
    ) -> Tensor<2> {
        let (z0, _) = self.initial_state::<rand_chacha::ChaCha8Rng>(x0, x1, None);
        self.decode(Tensor::cat(self.rollout(z0, u, steps, method), 0))
    }

    /// The training forward pass on a window x [T+1, B, H*W] with controls
    /// u [B, 1]: encode frames 0 and 1, roll out T steps, decode all.
    pub fn forward<R: Rng>(
        &self,
        x: Tensor<3>,
        u: Tensor<2>,
        method: Integrator,
        rng: &mut R,
    ) -> Forward {
        let [t1, b, px] = x.dims();
        let frame = |i: usize| x.clone().narrow(0, i, 1).reshape([b, px]);
        let (z0, code0) = self.initial_state(frame(0), frame(1), Some(rng));
        let states = self.rollout(z0, u, t1 - 1, method);
        let z = Tensor::cat(states, 0);
        // Squared error per decoded frame, without keeping the frames.
        let content = self.content.content(&z.device());
        let angle = z.clone().narrow(1, 0, 2);
        let pose = Pose::rotation(angle.clone().narrow(1, 0, 1), angle.narrow(1, 1, 1));
        let target = x.reshape([t1 * b, px]);
        let recon = sq_error_shared(content, &pose, target, self.side, self.side)
            .reshape([t1, b])
            .sum_dim(0)
            .mean();
        let kl = if self.variational {
            VonMises {
                mean: code0.mean.clone(),
                kappa: code0.kappa.clone(),
            }
            .kl_to_uniform()
            .mean()
        } else {
            recon.zeros_like()
        };
        let norm_penalty = code0
            .raw
            .powi_scalar(2)
            .sum_dim(1)
            .sqrt()
            .mean()
            .sub_scalar(1.0)
            .powi_scalar(2);
        Forward {
            recon: recon.reshape([1]),
            kl: kl.reshape([1]),
            norm_penalty: norm_penalty.reshape([1]),
        }
    }
}
