//! The paper's model, as parts: networks ([`nets`]), latent distributions
//! ([`distributions`]), Lagrangian dynamics ([`lagrangian`]), integrators
//! ([`integrate`]), the spatial transformer ([`spatial`]), and the
//! coordinate-aware encoder ([`encoder`]) and decoder ([`decoder`]), and
//! the PAIG baseline's mask encoder and translation decoder ([`paig`]);
//! [`kernels`] holds the fused CPU operations they use on flex.
//! [`CaVae`] composes them for any system the [`crate::system`] tables
//! describe.
pub mod cavae;
pub mod decoder;
pub mod distributions;
pub mod encoder;
pub mod flops;
pub mod hgn;
pub mod init;
pub mod integrate;
pub mod kernels;
pub mod lagrangian;
pub mod nets;
pub mod paig;
pub mod spatial;
pub mod true_parts;

use burn::tensor::Device;
pub use cavae::{CaVae, Forward};
use lagrangian::{InputMatrix, PartsHidden};

thread_local! {
    static FUSED: std::cell::Cell<bool> = const { std::cell::Cell::new(true) };
}

/// Turns the fused CPU kernels off (or back on) for the calling thread: the
/// generic tensor-op versions then run on flex too, as on a GPU. For tests
/// that compare the two; the model's ops run on the thread that calls them.
pub fn use_fused_kernels(on: bool) {
    FUSED.with(|f| f.set(on));
}

/// Whether `device` is burn's flex CPU backend, where the fused kernels of
/// [`kernels`] apply.
pub(crate) fn is_flex(device: &Device) -> bool {
    FUSED.with(std::cell::Cell::get)
        && matches!(
            device.clone().without_autodiff().as_dispatch(),
            burn::backend::DispatchDevice::Flex(_)
        )
}

/// Sizes and choices of the model (the `model:` section of a config).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// `stochastic` (sampled latents and their KL: the caVAE) or
    /// `deterministic` (the encoders' means, no KL: the caAE).
    pub latent: Latent,
    /// Hidden width of the encoder MLPs.
    pub encoder_hidden: usize,
    /// Hidden width of the content MLPs.
    pub content_hidden: usize,
    /// Hidden widths of the M, V and g nets (the MLP dynamics use `mass`).
    pub dynamics_hidden: PartsHidden,
    /// `coordinate_aware` (one MLP per object on its channel, attention
    /// windows) or `mlp` (one MLP over the whole image: tradEncoder).
    #[serde(default)]
    pub encoder: EncoderKind,
    /// `coordinate_aware` (content images placed by the spatial transformer)
    /// or `mlp` (one MLP from the latent embedding to the whole image:
    /// tradDecoder).
    #[serde(default)]
    pub decoder: DecoderKind,
    /// `lagrangian` (M, V, g) or `mlp` (accelerations from an MLP of the
    /// embedding, velocities and controls: the MLP-dynamics baseline).
    #[serde(default)]
    pub dynamics: DynamicsKind,
    /// Where a link hanging from another is attached (the acrobot's elbow):
    /// `learned_point` (a free point of the parent's content frame) or
    /// `content_end` (twice the centroid of the parent's content image: the
    /// far end of a rod hinged at the pivot).
    #[serde(default)]
    pub elbow: Elbow,
    /// Where an object on a track hangs from its carrier (the cartpole's
    /// pole on the cart): `frame_origin` (the carrier's position, the
    /// paper's) or `content_centre` (the centroid of the carrier's content
    /// image, which is free to sit anywhere in its own frame).
    #[serde(default)]
    pub pivot: Pivot,
    /// How a position coordinate's Gaussian mean is read from its encoder:
    /// `tanh` (bounded to the view, the paper's) or `linear` (unbounded; the
    /// KL to the prior then still pulls a mean that left the object back).
    /// PAIG's Cartesian positions always use tanh.
    #[serde(default)]
    pub position_mean: PositionMean,
    /// Widths of the PAIG U-Net's three levels (only with `encoder: paig`).
    #[serde(default = "default_unet")]
    pub unet: [usize; 3],
    /// How the PAIG decoder's object masks start (only with `decoder: paig`):
    /// `blob` (a small disc at the object's position) or `uniform` (about
    /// 0.5 over the whole frame).
    #[serde(default)]
    pub paig_mask: PaigMask,
    /// Which convolutions the PAIG U-Net runs (only with `encoder: paig`):
    /// `fused` (our gemm kernels on the flex CPU backend, burn's elsewhere)
    /// or `burn` (burn's own everywhere, for comparison).
    #[serde(default)]
    pub conv: ConvImpl,
    /// Which first layer the PAIG heads run on a masked frame (only with
    /// `encoder: paig`): `sparse` (skips the frame's black pixels on the
    /// flex CPU backend) or `dense` (burn's linear layer everywhere).
    #[serde(default)]
    pub paig_head: HeadImpl,
    /// How the Lagrangian's input matrix depends on q: `learned` (g(q), an
    /// MLP: the paper's) or `constant` (one learned matrix: joint motors).
    #[serde(default)]
    pub input_matrix: InputMatrix,
    /// Ignorable coordinates, by name: the learned M and V (and a learned
    /// g) do not see them, as the cartpole's Lagrangian does not depend on
    /// where the cart stands on a flat track (only with the Lagrangian).
    #[serde(default)]
    pub ignorable: Vec<String>,
    /// Width of each of HGN's abstract q and p (only with `encoder: hgn`);
    /// its Hamiltonian net's hidden width is `dynamics_hidden.mass`.
    #[serde(default = "default_hgn_latent")]
    pub hgn_latent: usize,
    /// How the rollout's starting velocity is read from the first two
    /// frames: `difference` ((q1 - q0) / dt, the paper's) or `corrected`
    /// (that, less dt/2 times the learned dynamics' acceleration).
    #[serde(default)]
    pub start_velocity: StartVelocity,
}

/// The starting velocity of a rollout from two frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartVelocity {
    /// (q1 - q0) / dt, the paper's: the mean velocity over the first step,
    /// which is off the velocity at frame 0 by about dt/2 times the
    /// acceleration.
    #[default]
    Difference,
    /// (q1 - q0) / dt - dt/2 * qddot(q0, (q1 - q0) / dt, u), the
    /// acceleration from the learned dynamics: exact to second order for a
    /// smooth motion, so the dynamics need not absorb the first one's lag.
    Corrected,
}

fn default_hgn_latent() -> usize {
    4
}

/// The PAIG U-Net's convolution implementation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConvImpl {
    /// [`kernels::conv`] on flex (bias and ReLU fused in), burn's elsewhere.
    #[default]
    Fused,
    /// burn's conv2d and relu.
    Burn,
}

/// The PAIG heads' first-layer implementation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadImpl {
    /// [`kernels::linear::masked_linear`] on flex: only the frame's non-zero
    /// pixels enter the product, its backward and the mask's gradient.
    #[default]
    Sparse,
    /// The mask times the frame, then burn's dense linear layer.
    Dense,
}

/// The PAIG decoder's starting object masks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PaigMask {
    /// A Gaussian disc at the object's position, so that from the first
    /// step an object covers a small part of the frame and moving it
    /// changes the loss.
    #[default]
    Blob,
    /// Logits of small noise: every mask about 0.5 over the whole frame
    /// (the object's translated template covers the frame).
    Uniform,
}

fn default_unet() -> [usize; 3] {
    paig::DEFAULT_UNET
}

impl ModelConfig {
    /// Whether the latent coordinates are the objects' Cartesian positions
    /// (x, y per object: PAIG) rather than the system's coordinates.
    pub fn cartesian(&self) -> bool {
        self.encoder == EncoderKind::Paig
    }

    /// Whether the latent is an abstract phase space (HGN) that no fit
    /// relates to the system's coordinates one by one.
    pub fn abstract_latent(&self) -> bool {
        self.encoder == EncoderKind::Hgn
    }

    /// The first part of this model that assumes flat frames (each object
    /// alone in its own channel, on black), as (key, why); None where every
    /// part reads and draws whole images (encoder and decoder `mlp`).
    pub fn flat_frame_part(&self) -> Option<(&'static str, &'static str)> {
        match (self.encoder, self.decoder) {
            (EncoderKind::CoordinateAware, _) => Some((
                "model.encoder",
                "coordinate_aware reads each object from its own channel",
            )),
            (EncoderKind::Paig, _) => Some((
                "model.encoder",
                "paig is evaluated by fitting each object's position to where its own channel is lit",
            )),
            (_, DecoderKind::CoordinateAware) => Some((
                "model.decoder",
                "coordinate_aware draws each object into its own channel over black",
            )),
            _ => None,
        }
    }

    /// Why these parts cannot be composed, as (key, reason).
    pub fn incompatibility(&self) -> Option<(&'static str, &'static str)> {
        let hgn = self.encoder == EncoderKind::Hgn;
        if hgn != (self.dynamics == DynamicsKind::Hamiltonian) {
            return Some((
                "model.dynamics",
                "hamiltonian flows HGN's abstract (q, p), which only encoder: hgn gives; they go together",
            ));
        }
        if hgn && self.decoder != DecoderKind::Mlp {
            return Some((
                "model.decoder",
                "HGN's abstract q is drawn by a whole-image decoder: use mlp",
            ));
        }
        if self.input_matrix != InputMatrix::Learned && self.dynamics != DynamicsKind::Lagrangian {
            return Some((
                "model.input_matrix",
                "only the Lagrangian dynamics has an input matrix g (use learned, the default)",
            ));
        }
        if !self.ignorable.is_empty() && self.dynamics != DynamicsKind::Lagrangian {
            return Some((
                "model.ignorable",
                "only the Lagrangian dynamics has an M and V to hide coordinates from (leave it empty)",
            ));
        }
        if hgn && self.start_velocity == StartVelocity::Corrected {
            return Some((
                "model.start_velocity",
                "HGN's encoder gives its (q, p) itself, with no two-frame velocity to correct (use difference)",
            ));
        }
        if hgn && self.hgn_latent == 0 {
            return Some(("model.hgn_latent", "must be at least 1"));
        }
        match (self.encoder, self.decoder) {
            (EncoderKind::Paig, DecoderKind::CoordinateAware) => Some((
                "model.decoder",
                "coordinate_aware draws the system's coordinates; with encoder: paig (Cartesian positions) use paig or mlp",
            )),
            (e, DecoderKind::Paig) if e != EncoderKind::Paig => Some((
                "model.decoder",
                "paig draws Cartesian object positions, which only encoder: paig gives",
            )),
            // Only the coordinate-aware encoder needs the elbow without the
            // coordinate-aware decoder that has the content images.
            (EncoderKind::CoordinateAware, d)
                if d != DecoderKind::CoordinateAware && self.elbow == Elbow::ContentEnd =>
            {
                Some((
                    "model.elbow",
                    "content_end reads the parent link's content image, which only decoder: coordinate_aware has (use learned_point)",
                ))
            }
            (EncoderKind::CoordinateAware, d)
                if d != DecoderKind::CoordinateAware && self.pivot == Pivot::ContentCentre =>
            {
                Some((
                    "model.pivot",
                    "content_centre reads the carrier's content image, which only decoder: coordinate_aware has (use frame_origin)",
                ))
            }
            _ => None,
        }
    }
}

/// Which encoder.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncoderKind {
    /// One MLP per object on its own channel (attention windows for objects
    /// with an anchor).
    #[default]
    CoordinateAware,
    /// One MLP over all channels giving every coordinate.
    Mlp,
    /// PAIG: U-Net object masks, then an MLP per masked image giving that
    /// object's Cartesian (x, y).
    Paig,
    /// HGN: one MLP over the first two frames giving a Gaussian posterior
    /// of an abstract phase-space state (q, p), `hgn_latent` wide each.
    Hgn,
}

/// Which decoder.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecoderKind {
    /// One learned content image per object, placed by the spatial transformer.
    #[default]
    CoordinateAware,
    /// One MLP from the latent embedding to the whole image.
    Mlp,
    /// PAIG: learned content, mask and background, objects translated (never
    /// rotated) to their Cartesian positions.
    Paig,
}

/// How the end of a parent link (the point a child link hangs from) is found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Elbow {
    /// A learned point a of the parent's content frame (the paper's
    /// l1 (sin q, cos q) is a = (0, l1)).
    #[default]
    LearnedPoint,
    /// Twice the centroid of the parent's content image: a uniform rod
    /// hinged at the pivot ends there. Needs the coordinate-aware decoder.
    ContentEnd,
}

/// Where an object on a track is attached to its carrier.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pivot {
    /// The carrier's frame origin (r, 0).
    #[default]
    FrameOrigin,
    /// The centroid of the carrier's content image, drawn at (r, 0).
    /// Needs the coordinate-aware decoder.
    ContentCentre,
}

/// The map from an encoder's output to a position's Gaussian mean.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionMean {
    /// tanh(.), in (-1, 1): the view in normalised image units.
    #[default]
    Tanh,
    /// The output itself. A saturated tanh has no gradient, and a carrier
    /// drawn where the object is not gets none from the image either, so a
    /// tanh mean stuck at +-1 stays there (measured on the cartpole).
    Linear,
}

/// Which latent dynamics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsKind {
    /// The Lagrangian with learned M, V, g.
    #[default]
    Lagrangian,
    /// qddot = MLP(e(q), qdot, u).
    Mlp,
    /// HGN: a learned Hamiltonian H(q, p, u) on the abstract phase space,
    /// dq/dt = dH/dp, dp/dt = -dH/dq.
    Hamiltonian,
}

/// Sampled or deterministic latents (`model.latent`; configs written
/// before it was renamed say `model.variant: cavae|caae`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Latent {
    /// Sampled latents and their KL: the coordinate-aware VAE.
    Stochastic,
    /// The encoders' means, no KL: the coordinate-aware autoencoder.
    Deterministic,
}

/// One of a model's three parts, or the input matrix within the
/// dynamics, for training some of them alone (`train.freeze`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    /// Images to coordinates: every encoder kind.
    Encoder,
    /// Coordinates to images: every decoder kind, with the learned link end
    /// (it places the objects).
    Decoder,
    /// The latent dynamics: M, V and g, the MLP dynamics or HGN's H.
    Dynamics,
    /// The Lagrangian's input matrix g alone (part of `dynamics`): short
    /// windows see little of the controls' effect, which grows as t^2.
    InputMatrix,
}
