//! The Lagrangian coordinate-aware VAE, composed for any system from the
//! data of its [`SystemSpec`]: one encoder and one content image per object,
//! each object's coordinate either an angle (von Mises, rotates the object)
//! or a position (Gaussian, moves it along x), each object hanging from an
//! [`Anchor`] computed from the coordinates encoded before it.
//!
//! image -> per-object coordinates -> Lagrangian rollout -> per-object
//! content placed by the spatial transformer.
use crate::error::{Error, Result};
use crate::model::decoder::ContentNet;
use crate::model::encoder::{code_of, code_width};
use crate::model::encoder::{velocity, Code, CoordEncoder};
use crate::model::hgn::hamiltonian_flow;
use crate::model::init::InitRng;
use crate::model::integrate::{rollout, shifted_velocity, Integrator};
use crate::model::lagrangian::{derivative, Embedding, LagrangianParts, LearnedParts};
use crate::model::nets::{Act, Init, Mlp};
use crate::model::paig::{MaskEncoder, TranslationDecoder};
use crate::model::spatial::{base_grid, sample_each, sample_shared, sq_error_shared, Pose};
use crate::model::{
    DecoderKind, DynamicsKind, Elbow, EncoderKind, Latent, ModelConfig, Part, Pivot, PositionMean,
    StartVelocity,
};
use crate::system::{Anchor, CoordKind, ObjectSpec, Style, SystemKind, SystemSpec, DT};
use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::tensor::{Device, Tensor};
use rand::Rng;

/// The model. Built by [`CaVae::new`], which checks the system description
/// and the config once, so the forward pass has no shape surprises.
#[derive(Module, Debug)]
pub struct CaVae {
    /// One per object, in the spec's object order.
    encoders: Vec<CoordEncoder>,
    /// One per object.
    contents: Vec<ContentNet>,
    parts: LearnedParts,
    /// The link end (elbow) in the parent link's content frame, (a_x, a_y)
    /// in normalised units, for systems with a link end. The paper's l1
    /// (sin phi1, cos phi1) is the case a = (0, l1); a learned point also
    /// absorbs the free orientation of the parent's content image (rotating
    /// that content and offsetting its angle draw the same picture), which a
    /// fixed direction would force the content to find.
    link: Option<Param<Tensor<1>>>,
    /// `model.elbow: content_end`: the link end is twice the centroid of the
    /// parent's content image instead of `link`.
    #[module(skip)]
    elbow_from_content: bool,
    /// `model.pivot: content_centre`: an object on a track hangs from the
    /// centroid of its carrier's content image instead of the carrier's
    /// frame origin.
    #[module(skip)]
    pivot_from_content: bool,
    #[module(skip)]
    position_mean: PositionMean,
    /// tradEncoder: one MLP over all channels, in place of `encoders`.
    image_encoder: Option<Mlp>,
    /// tradDecoder: one MLP from the embedding to all channels, in place of
    /// `contents`.
    image_decoder: Option<Mlp>,
    /// MLP dynamics: qddot = MLP(e, qdot, u), in place of `parts`.
    mlp_dynamics: Option<Mlp>,
    /// PAIG: U-Net masks and per-object position heads, in place of
    /// `encoders` (the latent is then every object's Cartesian (x, y)).
    mask_encoder: Option<MaskEncoder>,
    /// PAIG: translated contents and masks over a background, in place of
    /// `contents`.
    translation_decoder: Option<TranslationDecoder>,
    /// HGN: one MLP over the first two frames giving the posterior of the
    /// abstract (q, p), in place of `encoders`.
    pair_encoder: Option<Mlp>,
    /// HGN: the Hamiltonian H(q, p, u), in place of `parts`.
    hamiltonian: Option<Mlp>,
    #[module(skip)]
    emb: Embedding,
    #[module(skip)]
    system: SystemKind,
    #[module(skip)]
    variational: bool,
    #[module(skip)]
    start_velocity: StartVelocity,
}

/// The terms of the loss for one batch.
#[derive(Debug, Clone)]
pub struct Forward {
    /// Squared error summed over frames, channels and pixels, mean over the batch.
    pub recon: Tensor<1>,
    /// KL of the frame-0 latents to the prior, summed over coordinates, mean
    /// over the batch (0 for caAE).
    pub kl: Tensor<1>,
    /// Sum over angles of (mean ||(alpha, beta)|| - 1)^2 of frame 0.
    pub norm_penalty: Tensor<1>,
}

/// The encoder a model has, as its parts: exactly one kind per model.
pub enum Encoder<'a> {
    /// One encoder per object on its channel, attention windows at anchors.
    CoordinateAware(&'a [CoordEncoder]),
    /// tradEncoder: one MLP over the whole image.
    Mlp(&'a Mlp),
    /// PAIG: U-Net masks and per-object position heads.
    Paig(&'a MaskEncoder),
    /// HGN: one MLP over a pair of frames to an abstract (q, p).
    Hgn(&'a Mlp),
}

/// The decoder a model has.
pub enum Decoder<'a> {
    /// One content image per object, placed by the spatial transformer.
    CoordinateAware(&'a [ContentNet]),
    /// tradDecoder: one MLP from the embedding to the whole image.
    Mlp(&'a Mlp),
    /// PAIG: translated contents and masks over a learned background.
    Paig(&'a TranslationDecoder),
}

/// The latent dynamics a model has.
pub enum Dynamics<'a> {
    /// Learned M(q), V(q), g(q) and the Euler-Lagrange equations.
    Lagrangian(&'a LearnedParts),
    /// qddot = MLP(e(q), qdot, u).
    Mlp(&'a Mlp),
    /// HGN: dq/dt = dH/dp, dp/dt = -dH/dq of a learned H(q, p, u).
    Hamiltonian(&'a Mlp),
}

/// The attention window of an object hanging from an anchor: image n of
/// `channel` [B, H*W] moved so that (x_n, y_n) ([B, 1] each, normalised
/// units) lands in the centre, zeros shifted in. Differentiable in the anchor.
pub fn attention_window(
    channel: Tensor<2>,
    x: Tensor<2>,
    y: Tensor<2>,
    h: usize,
    w: usize,
) -> Tensor<2> {
    sample_each(channel, &Pose::window(x, y), h, w)
}

/// A point (x, y) [2] as two [1, 1] tensors, to broadcast over a batch.
fn columns(p: Tensor<1>) -> (Tensor<2>, Tensor<2>) {
    (
        p.clone().narrow(0, 0, 1).reshape([1, 1]),
        p.narrow(0, 1, 1).reshape([1, 1]),
    )
}

impl CaVae {
    /// A freshly initialised model of `system`, its weights drawn from `rng`,
    /// building only the parts the config chooses; an inconsistent system table or an invalid
    /// combination of parts is an error naming the config key.
    pub fn new(
        cfg: &ModelConfig,
        system: SystemKind,
        rng: &mut InitRng,
        device: &Device,
    ) -> Result<Self> {
        let spec = system.spec();
        spec.check_objects().map_err(|why| {
            Error::invalid(
                "system",
                format!("{}: cannot build the model: {why}", spec.name),
            )
        })?;
        if let Some((key, why)) = cfg.incompatibility() {
            return Err(Error::invalid(key, why));
        }
        if spec.image.style == Style::Shaded {
            if let Some((key, why)) = cfg.flat_frame_part() {
                return Err(Error::invalid(
                    key,
                    format!(
                        "{why}, which needs flat frames; {} draws shaded RGB frames (image.style: shaded): use encoder: mlp and decoder: mlp (the plain_vae variant)",
                        spec.name
                    ),
                ));
            }
        }
        let kinds: Vec<CoordKind> = if cfg.cartesian() {
            vec![CoordKind::Position; 2 * spec.objects.len()]
        } else if cfg.abstract_latent() {
            vec![CoordKind::Position; cfg.hgn_latent]
        } else {
            spec.kinds()
        };
        let emb = Embedding::new(&kinds);
        let hw = spec.image.height * spec.image.width;
        let shape = [spec.image.channels, spec.image.height, spec.image.width];
        let k = spec.objects.len();
        let px = spec.image.len();
        // Built in a fixed order (encoder, decoder, dynamics, link), each
        // only when chosen, so a variant's initial weights do not depend on
        // parts it does not have.
        let (mut encoders, mut image_encoder, mut mask_encoder) = (Vec::new(), None, None);
        let mut pair_encoder = None;
        match cfg.encoder {
            EncoderKind::CoordinateAware => {
                encoders = spec
                    .objects
                    .iter()
                    .map(|o| {
                        CoordEncoder::new(
                            kinds[o.coordinate],
                            cfg.position_mean,
                            hw,
                            cfg.encoder_hidden,
                            rng,
                            device,
                        )
                    })
                    .collect();
            }
            EncoderKind::Mlp => {
                let out = kinds.iter().map(|&k| code_width(k)).sum();
                let h = cfg.encoder_hidden;
                image_encoder = Some(Mlp::new(
                    &[px, h, h, out],
                    Act::Elu,
                    false,
                    Init::Default,
                    rng,
                    device,
                ));
            }
            EncoderKind::Hgn => {
                // A Gaussian code for each entry of q and of p.
                let out = 2 * kinds.len() * code_width(CoordKind::Position);
                let h = cfg.encoder_hidden;
                pair_encoder = Some(Mlp::new(
                    &[2 * px, h, h, out],
                    Act::Elu,
                    false,
                    Init::Default,
                    rng,
                    device,
                ));
            }
            EncoderKind::Paig => {
                mask_encoder = Some(MaskEncoder::new(
                    shape,
                    k,
                    cfg.unet,
                    cfg.encoder_hidden,
                    (cfg.conv, cfg.paig_head),
                    rng,
                    device,
                ));
            }
        }
        let (mut contents, mut image_decoder, mut translation_decoder) = (Vec::new(), None, None);
        match cfg.decoder {
            DecoderKind::CoordinateAware => {
                contents = spec
                    .objects
                    .iter()
                    .map(|_| ContentNet::new(hw, cfg.content_hidden, rng, device))
                    .collect();
            }
            DecoderKind::Mlp => {
                let h = cfg.encoder_hidden;
                image_decoder = Some(Mlp::new(
                    &[emb.dim(), h, h, px],
                    Act::Elu,
                    false,
                    Init::Default,
                    rng,
                    device,
                ));
            }
            DecoderKind::Paig => {
                translation_decoder = Some(TranslationDecoder::new(
                    shape,
                    k,
                    cfg.paig_mask,
                    rng,
                    device,
                ));
            }
        }
        let mlp_dynamics = (cfg.dynamics == DynamicsKind::Mlp).then(|| {
            let h = cfg.dynamics_hidden.mass;
            let d_in = emb.dim() + emb.n() + spec.control_dim();
            Mlp::new(
                &[d_in, h, h, emb.n()],
                Act::Tanh,
                false,
                Init::Orthogonal,
                rng,
                device,
            )
        });
        let hamiltonian = (cfg.dynamics == DynamicsKind::Hamiltonian).then(|| {
            let h = cfg.dynamics_hidden.mass;
            Mlp::new(
                &[2 * emb.n() + spec.control_dim(), h, h, 1],
                Act::Tanh,
                false,
                Init::Orthogonal,
                rng,
                device,
            )
        });
        // The checkpoints' layout has the Lagrangian nets in every model, so
        // a model with MLP dynamics carries them unused.
        let ignorable: Vec<usize> = cfg
            .ignorable
            .iter()
            .filter_map(|name| spec.coordinate_index(name))
            .collect();
        let parts = LearnedParts::new(
            &emb,
            spec.control_dim(),
            cfg.dynamics_hidden,
            (cfg.input_matrix, &ignorable),
            rng,
            device,
        );
        // Only the coordinate-aware parts hang objects from link ends (a
        // Cartesian latent, PAIG, places every object itself).
        let uses_anchors = cfg.encoder == EncoderKind::CoordinateAware
            || cfg.decoder == DecoderKind::CoordinateAware;
        let has_link = uses_anchors
            && spec
                .objects
                .iter()
                .any(|o| matches!(o.anchor, Anchor::LinkEnd(_)));
        let elbow_from_content = has_link && cfg.elbow == Elbow::ContentEnd;
        let pivot_from_content = uses_anchors
            && cfg.pivot == Pivot::ContentCentre
            && spec
                .objects
                .iter()
                .any(|o| matches!(o.anchor, Anchor::Track(_)));
        // a = (0, 0.5): the paper's starting length, sigmoid(0), along +y.
        let link = (has_link && !elbow_from_content)
            .then(|| Param::from_tensor(Tensor::<1>::from_floats([0.0f32, 0.5], device)));
        Ok(Self {
            encoders,
            contents,
            image_encoder,
            image_decoder,
            mlp_dynamics,
            mask_encoder,
            translation_decoder,
            pair_encoder,
            hamiltonian,
            parts,
            link,
            elbow_from_content,
            pivot_from_content,
            position_mean: cfg.position_mean,
            emb,
            system,
            variational: cfg.latent == Latent::Stochastic,
            start_velocity: cfg.start_velocity,
        })
    }

    /// The model's encoder. (Stored as optional fields, the layout its
    /// checkpoints were written in; [`CaVae::new`] fills exactly one.)
    pub fn encoder(&self) -> Encoder<'_> {
        match (&self.mask_encoder, &self.image_encoder, &self.pair_encoder) {
            (Some(m), _, _) => Encoder::Paig(m),
            (None, Some(net), _) => Encoder::Mlp(net),
            (None, None, Some(net)) => Encoder::Hgn(net),
            (None, None, None) => Encoder::CoordinateAware(&self.encoders),
        }
    }

    /// The model's decoder.
    pub fn decoder(&self) -> Decoder<'_> {
        match (&self.translation_decoder, &self.image_decoder) {
            (Some(d), _) => Decoder::Paig(d),
            (None, Some(net)) => Decoder::Mlp(net),
            (None, None) => Decoder::CoordinateAware(&self.contents),
        }
    }

    /// The model's latent dynamics.
    pub fn dynamics(&self) -> Dynamics<'_> {
        match (&self.mlp_dynamics, &self.hamiltonian) {
            (Some(net), _) => Dynamics::Mlp(net),
            (None, Some(net)) => Dynamics::Hamiltonian(net),
            (None, None) => Dynamics::Lagrangian(&self.parts),
        }
    }

    /// The ids of `part`'s parameters (its fields of every kind, used or
    /// not: a field of another kind holds none).
    pub fn part_ids(&self, part: Part) -> Vec<ParamId> {
        struct Ids(Vec<ParamId>);
        impl ModuleVisitor for Ids {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0.push(param.id);
            }
        }
        let mut ids = Ids(Vec::new());
        match part {
            Part::Encoder => {
                self.encoders.visit(&mut ids);
                self.image_encoder.visit(&mut ids);
                self.mask_encoder.visit(&mut ids);
                self.pair_encoder.visit(&mut ids);
            }
            Part::Decoder => {
                self.contents.visit(&mut ids);
                self.image_decoder.visit(&mut ids);
                self.translation_decoder.visit(&mut ids);
                self.link.visit(&mut ids);
            }
            Part::Dynamics => {
                self.parts.visit(&mut ids);
                self.mlp_dynamics.visit(&mut ids);
                self.hamiltonian.visit(&mut ids);
            }
            Part::InputMatrix => self.parts.visit_input(&mut ids),
        }
        ids.0
    }

    /// The ids of every parameter outside the `frozen` parts.
    pub fn trainable_ids(&self, frozen: &[Part]) -> Vec<ParamId> {
        let frozen: std::collections::HashSet<ParamId> =
            frozen.iter().flat_map(|&p| self.part_ids(p)).collect();
        [Part::Encoder, Part::Decoder, Part::Dynamics]
            .into_iter()
            .flat_map(|p| self.part_ids(p))
            .filter(|id| !frozen.contains(id))
            .collect()
    }

    /// The description of the system this model was built for.
    pub fn spec(&self) -> &'static SystemSpec {
        self.system.spec()
    }

    fn hw(&self) -> usize {
        let img = self.spec().image;
        img.height * img.width
    }

    /// The learned Lagrangian parts (None with MLP dynamics).
    pub fn parts(&self) -> Option<&LearnedParts> {
        match self.dynamics() {
            Dynamics::Lagrangian(p) => Some(p),
            Dynamics::Mlp(_) | Dynamics::Hamiltonian(_) => None,
        }
    }

    /// The latent state embedding.
    pub fn embedding(&self) -> &Embedding {
        &self.emb
    }

    /// The learned energy 1/2 qdot^T M(q) qdot + V(q) of latent states
    /// [N, dim + n], [N, 1] (None with MLP dynamics, which have no M or V).
    pub fn energy(&self, z: Tensor<2>) -> Option<Tensor<2>> {
        let parts = self.parts()?;
        let (de, n) = (self.emb.dim(), self.emb.n());
        let rows = z.dims()[0];
        let e = z.clone().narrow(1, 0, de);
        let qd = z.narrow(1, de, n);
        // Values only: one (zero) tangent direction.
        let t0 = Tensor::<3>::zeros([1, rows, de], &e.device());
        let (m, _) = parts.mass_jvp(e.clone(), t0.clone());
        let (v, _) = parts.potential_jvp(e, t0);
        let kinetic = qd
            .clone()
            .reshape([rows, 1, n])
            .matmul(m)
            .matmul(qd.reshape([rows, n, 1]))
            .reshape([rows, 1])
            .mul_scalar(0.5);
        Some(kinetic.add(v))
    }

    /// Whether the latent coordinates are Cartesian object positions (PAIG)
    /// rather than the system's coordinates.
    pub fn cartesian(&self) -> bool {
        matches!(self.encoder(), Encoder::Paig(_))
    }

    /// Whether the latent is an abstract phase space (HGN's q, p) rather
    /// than coordinates a fit could relate to the system's.
    pub fn abstract_latent(&self) -> bool {
        matches!(self.encoder(), Encoder::Hgn(_))
    }

    /// The link end a in its parent's content frame, normalised image units
    /// (None without a link): the learned point, or twice the centroid of
    /// the parent's content image.
    pub fn link_point(&self) -> Option<Tensor<1>> {
        if self.cartesian() || self.abstract_latent() {
            return None;
        }
        let parent = self.spec().objects.iter().find_map(|o| match o.anchor {
            Anchor::LinkEnd(k) => Some(k),
            _ => None,
        })?;
        let device = self.parts.devices()[0].clone();
        self.link_end(parent, &device)
    }

    /// The end of the link of coordinate k in that link's content frame.
    fn link_end(&self, k: usize, device: &Device) -> Option<Tensor<1>> {
        if self.elbow_from_content {
            Some(self.content_centroid(k, device).mul_scalar(2.0))
        } else {
            self.link.as_ref().map(|a| a.val())
        }
    }

    /// The centroid (x, y) [2] of the content image of the object with
    /// coordinate k, in its own frame (normalised units, negative pixels
    /// ignored). No gradient flows back through it: the carrier's content
    /// is shaped by its own channel only, and the objects hanging from it
    /// follow (letting their losses move the centroid made the first epochs
    /// diverge: the loss rose from 453 to 727 within two acrobot epochs).
    fn content_centroid(&self, k: usize, device: &Device) -> Tensor<1> {
        let spec = self.spec();
        let idx = spec
            .objects
            .iter()
            .position(|o| o.coordinate == k)
            .expect("every coordinate has an object (checked at construction)");
        let content = self.contents[idx].content(device).detach().clamp_min(0.0);
        let (h, w) = (spec.image.height, spec.image.width);
        let (gx, gy) = base_grid(h, w, device);
        let (gx, gy) = (gx.reshape([h * w]), gy.reshape([h * w]));
        let mass = content.clone().sum().add_scalar(1e-6);
        let cx = content.clone().mul(gx).sum().div(mass.clone());
        let cy = content.mul(gy).sum().div(mass);
        Tensor::cat(vec![cx, cy], 0)
    }

    /// The link length |a| in normalised image units (None without a link).
    pub fn link_length(&self) -> Option<Tensor<1>> {
        self.link_point().map(|a| a.powi_scalar(2).sum().sqrt())
    }

    /// Embedding of coordinate k, sliced out of e [N, dim].
    fn slot(&self, e: &Tensor<2>, k: usize) -> Tensor<2> {
        let width = match self.emb.kinds()[k] {
            CoordKind::Angle => 2,
            CoordKind::Position => 1,
        };
        e.clone().narrow(1, self.emb.offset(k), width)
    }

    /// Where `obj` hangs, (x, y) [N, 1] each, from the embedding of the
    /// coordinates it depends on (`slot(k)` gives coordinate k's embedding).
    fn anchor(
        &self,
        obj: &ObjectSpec,
        slot: &dyn Fn(usize) -> Tensor<2>,
        n: usize,
        device: &Device,
    ) -> (Tensor<2>, Tensor<2>) {
        let zero = || Tensor::<2>::zeros([n, 1], device);
        match obj.anchor {
            Anchor::Centre => (zero(), zero()),
            Anchor::Track(k) if self.pivot_from_content => {
                // On the carrier at the centre of what it draws: its frame
                // origin moved by its content's centroid.
                let (cx, cy) = columns(self.content_centroid(k, device));
                (slot(k).add(cx), zero().add(cy))
            }
            Anchor::Track(k) => (slot(k), zero()),
            Anchor::LinkEnd(k) => {
                // The content point a drawn by the parent's pose: R(-q_k) a,
                // = l1 (sin q_k, cos q_k) for a = (0, l1).
                let cs = slot(k);
                let (c, s) = (cs.clone().narrow(1, 0, 1), cs.narrow(1, 1, 1));
                let a = self
                    .link_end(k, device)
                    .expect("a link-end anchor has a link point");
                let (ax, ay) = columns(a);
                (
                    c.clone().mul(ax.clone()).add(s.clone().mul(ay.clone())),
                    c.mul(ay).sub(s.mul(ax)),
                )
            }
        }
    }

    /// HGN's posterior codes of the frame pairs (x0, x1) ([B, C*H*W] each):
    /// one Gaussian per entry of q, then of p.
    fn encode_pair(&self, net: &Mlp, x0: Tensor<2>, x1: Tensor<2>) -> Vec<Code> {
        let out = net.forward_data(Tensor::cat(vec![x0, x1], 1));
        let w = code_width(CoordKind::Position);
        (0..2 * self.emb.n())
            .map(|i| {
                code_of(
                    CoordKind::Position,
                    PositionMean::Linear,
                    out.clone().narrow(1, i * w, w),
                )
            })
            .collect()
    }

    /// tradEncoder: every coordinate's code from one MLP of the image.
    fn encode_whole(&self, net: &Mlp, x: Tensor<2>) -> Vec<Code> {
        let out = net.forward_data(x);
        let mut at = 0;
        self.emb
            .kinds()
            .iter()
            .map(|&k| {
                let w = code_width(k);
                let code = code_of(k, self.position_mean, out.clone().narrow(1, at, w));
                at += w;
                code
            })
            .collect()
    }

    /// Encodes frames [B, C*H*W]: one code per coordinate, in coordinate
    /// order. Objects hanging from another read an attention window centred
    /// on their anchor at the encoded means. (HGN reads frame pairs: its
    /// codes of each frame paired with itself, q's then p's.)
    pub fn encode(&self, x: Tensor<2>) -> Vec<Code> {
        let encoders = match self.encoder() {
            Encoder::Paig(enc) => return enc.encode(x),
            Encoder::Mlp(net) => return self.encode_whole(net, x),
            Encoder::Hgn(net) => return self.encode_pair(net, x.clone(), x),
            Encoder::CoordinateAware(encoders) => encoders,
        };
        let spec = self.spec();
        let [b, _] = x.dims();
        let hw = self.hw();
        let (h, w) = (spec.image.height, spec.image.width);
        let device = x.device();
        let mut codes: Vec<Option<Code>> = vec![None; self.emb.n()];
        for (obj, enc) in spec.objects.iter().zip(encoders) {
            let channel = x.clone().narrow(1, obj.channel * hw, hw);
            let code = if obj.anchor == Anchor::Centre {
                enc.forward(channel)
            } else {
                let slot = |k: usize| {
                    codes[k]
                        .as_ref()
                        .expect("anchors come from earlier objects (checked at construction)")
                        .mean_embedding()
                };
                let (ax, ay) = self.anchor(obj, &slot, b, &device);
                enc.forward_window(channel, &Pose::window(ax, ay), (h, w))
            };
            codes[obj.coordinate] = Some(code);
        }
        codes
            .into_iter()
            .map(|c| c.expect("every coordinate has an object"))
            .collect()
    }

    /// Learned coordinates of frames [B, C*H*W]: angles (atan2 of the mean
    /// direction) and positions (the mean), [B, n].
    pub fn coordinates(&self, x: Tensor<2>) -> Tensor<2> {
        let codes = self.encode(x);
        Tensor::cat(codes.iter().map(Code::mean_coordinate).collect(), 1)
    }

    /// The initial latent state z0 = [e(q0), qdot] from the first two frames
    /// (q0 sampled for the VAE when `rng` is given, the mean otherwise) under
    /// controls u [B, m], and the codes of frame 0.
    pub fn initial_state<R: Rng>(
        &self,
        x0: Tensor<2>,
        x1: Tensor<2>,
        u: &Tensor<2>,
        rng: Option<&mut R>,
    ) -> (Tensor<2>, Vec<Code>) {
        if let Encoder::Hgn(net) = self.encoder() {
            // The posterior of (q0, p0) itself: z0 = [q0, p0].
            let codes = self.encode_pair(net, x0, x1);
            let parts: Vec<Tensor<2>> = match rng {
                Some(rng) if self.variational => codes.iter().map(|c| c.sample(rng)).collect(),
                _ => codes.iter().map(Code::mean_embedding).collect(),
            };
            return (Tensor::cat(parts, 1), codes);
        }
        // Both frames through the encoders as one batch: one larger matmul
        // per layer instead of two.
        let b = x0.dims()[0];
        let both = self.encode(Tensor::cat(vec![x0, x1], 0));
        let c0: Vec<Code> = both.iter().map(|c| c.rows(0, b)).collect();
        let c1: Vec<Code> = both.iter().map(|c| c.rows(b, b)).collect();
        let e0: Vec<Tensor<2>> = match rng {
            Some(rng) if self.variational => c0.iter().map(|c| c.sample(rng)).collect(),
            _ => c0.iter().map(Code::mean_embedding).collect(),
        };
        let qdot: Vec<Tensor<2>> = c0
            .iter()
            .zip(&c1)
            .map(|(a, b)| velocity(a, b, DT))
            .collect();
        let z0 = Tensor::cat(vec![Tensor::cat(e0, 1), Tensor::cat(qdot, 1)], 1);
        (self.start_state(z0, u), c0)
    }

    /// z0 = [e(q0), (q1 - q0) / dt] with its velocity moved from the first
    /// step's mean to frame 0 under controls u, as `model.start_velocity`
    /// says (unchanged for `difference`).
    pub fn start_state(&self, z0: Tensor<2>, u: &Tensor<2>) -> Tensor<2> {
        self.shift_velocity(z0, u, -DT / 2.0)
    }

    /// z = [e(q), v] with v, the mean velocity over a step, moved `by`
    /// seconds under controls u where `model.start_velocity` is `corrected`
    /// (-dt/2 from the step's start, +dt/2 from its end); unchanged for
    /// `difference`.
    pub fn shift_velocity(&self, z: Tensor<2>, u: &Tensor<2>, by: f64) -> Tensor<2> {
        if self.start_velocity == StartVelocity::Difference {
            return z;
        }
        let f = |z: Tensor<2>| self.flow(z, u.clone());
        shifted_velocity(&f, z, self.emb.n(), by)
    }

    /// How this model reads a starting velocity (`model.start_velocity`).
    pub fn start_velocity(&self) -> StartVelocity {
        self.start_velocity
    }

    /// The latent state's time derivative under controls u [B, m].
    fn flow(&self, z: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
        match self.dynamics() {
            Dynamics::Mlp(net) => self.mlp_derivative(net, z, u),
            Dynamics::Lagrangian(parts) => derivative(parts, &self.emb, z, u),
            Dynamics::Hamiltonian(net) => hamiltonian_flow(net, z, u),
        }
    }

    /// Rolls the latent state forward `steps` frames under controls u [B, m].
    pub fn rollout(
        &self,
        z0: Tensor<2>,
        u: Tensor<2>,
        steps: usize,
        method: Integrator,
    ) -> Vec<Tensor<2>> {
        let f = |z: Tensor<2>| self.flow(z, u.clone());
        rollout(&f, z0, DT, steps, method)
    }

    /// The MLP-dynamics baseline: exact kinematics de/dt from qdot, and
    /// qddot = MLP(e, qdot, u).
    fn mlp_derivative(&self, net: &Mlp, z: Tensor<2>, u: Tensor<2>) -> Tensor<2> {
        let (de, n) = (self.emb.dim(), self.emb.n());
        let e = z.clone().narrow(1, 0, de);
        let qd = z.clone().narrow(1, de, n);
        let qdd = net.forward(Tensor::cat(vec![z, u], 1));
        Tensor::cat(vec![self.emb.rate(e, qd), qdd], 1)
    }

    /// The pose of every object for latent states z [N, dim + n].
    fn poses(&self, z: &Tensor<2>) -> Vec<Pose> {
        let [n, _] = z.dims();
        let device = z.device();
        let e = z.clone().narrow(1, 0, self.emb.dim());
        let slot = |k: usize| self.slot(&e, k);
        self.spec()
            .objects
            .iter()
            .map(|obj| {
                let (mut ax, ay) = self.anchor(obj, &slot, n, &device);
                let own = slot(obj.coordinate);
                match self.emb.kinds()[obj.coordinate] {
                    CoordKind::Angle => {
                        Pose::placing(own.clone().narrow(1, 0, 1), own.narrow(1, 1, 1), ax, ay)
                    }
                    CoordKind::Position => {
                        ax = ax.add(own);
                        Pose::placing(ax.ones_like(), ax.zeros_like(), ax, ay)
                    }
                }
            })
            .collect()
    }

    /// Decodes latent states [N, dim + n] into frames [N, C*H*W] (channels
    /// without an object stay black).
    pub fn decode(&self, z: Tensor<2>) -> Tensor<2> {
        let contents = match self.decoder() {
            Decoder::Mlp(net) => return net.forward(z.narrow(1, 0, self.emb.dim())),
            Decoder::Paig(dec) => return dec.decode(z.narrow(1, 0, self.emb.dim())),
            Decoder::CoordinateAware(contents) => contents,
        };
        let spec = self.spec();
        let (h, w) = (spec.image.height, spec.image.width);
        let [n, _] = z.dims();
        let device = z.device();
        let poses = self.poses(&z);
        let mut channels: Vec<Option<Tensor<2>>> = vec![None; spec.image.channels];
        for ((obj, content), pose) in spec.objects.iter().zip(contents).zip(&poses) {
            channels[obj.channel] = Some(sample_shared(content.content(&device), pose, h, w));
        }
        let channels = channels
            .into_iter()
            .map(|c| c.unwrap_or_else(|| Tensor::<2>::zeros([n, h * w], &device)))
            .collect();
        Tensor::cat(channels, 1)
    }

    /// Deterministic prediction: encodes the means of frames x0 and x1
    /// ([B, C*H*W] each), rolls the dynamics `steps` frames under u [B, m]
    /// and decodes them all: [(steps + 1) * B, C*H*W], time-major.
    pub fn predict(
        &self,
        x0: Tensor<2>,
        x1: Tensor<2>,
        u: Tensor<2>,
        steps: usize,
        method: Integrator,
    ) -> Tensor<2> {
        let (z0, _) = self.initial_state::<rand_chacha::ChaCha8Rng>(x0, x1, &u, None);
        self.decode(Tensor::cat(self.rollout(z0, u, steps, method), 0))
    }

    /// The training forward pass on a window x [T+1, B, C*H*W] with
    /// controls u [B, m]: encode frames 0 and 1, roll out T steps, and the
    /// squared error of every decoded frame, without keeping the frames.
    pub fn forward<R: Rng>(
        &self,
        x: Tensor<3>,
        u: Tensor<2>,
        method: Integrator,
        rng: &mut R,
    ) -> Forward {
        self.forward_weighted(x, u, method, rng, None)
    }

    /// [`Self::forward`] with frame `t`'s squared error weighted by
    /// `weights[t]` (one per frame of the window; None: every frame 1).
    pub fn forward_weighted<R: Rng>(
        &self,
        x: Tensor<3>,
        u: Tensor<2>,
        method: Integrator,
        rng: &mut R,
        weights: Option<&[f32]>,
    ) -> Forward {
        let spec = self.spec();
        let (h, w) = (spec.image.height, spec.image.width);
        let hw = h * w;
        let [t1, b, px] = x.dims();
        let frame = |i: usize| x.clone().narrow(0, i, 1).reshape([b, px]);
        let (z0, code0) = self.initial_state(frame(0), frame(1), &u, Some(rng));
        let z = Tensor::cat(self.rollout(z0, u, t1 - 1, method), 0);
        let device = z.device();
        let target = x.reshape([t1 * b, px]);
        // Squared error per decoded frame [N]: of the whole image for a
        // plain or PAIG decoder, else summed over the objects' channels (fused, the
        // frames never materialised).
        let per_frame = if let Decoder::Mlp(_) | Decoder::Paig(_) = self.decoder() {
            self.decode(z)
                .sub(target)
                .powi_scalar(2)
                .sum_dim(1)
                .reshape([t1 * b])
        } else {
            spec.objects
                .iter()
                .zip(&self.contents)
                .zip(&self.poses(&z))
                .map(|((obj, content), pose)| {
                    let t = target.clone().narrow(1, obj.channel * hw, hw);
                    sq_error_shared(content.content(&device), pose, t, h, w)
                })
                .reduce(|a, b| a.add(b))
                .expect("a system has objects")
        };
        let per_frame = per_frame.reshape([t1, b]);
        let per_frame = match weights {
            Some(w) => {
                assert_eq!(w.len(), t1, "one weight per frame of the window");
                let w = burn::tensor::TensorData::new(w.to_vec(), [t1, 1]);
                per_frame.mul(Tensor::<2>::from_data(w, &device))
            }
            None => per_frame,
        };
        let recon = per_frame.sum_dim(0).mean();
        let kl = if self.variational {
            let total = code0
                .iter()
                .map(Code::kl)
                .reduce(|a, b| a.add(b))
                .expect("a system has coordinates");
            total.mean()
        } else {
            recon.zeros_like()
        };
        let norm_penalty = code0
            .iter()
            .filter_map(Code::norm_penalty)
            .reduce(|a, b| a.add(b))
            .unwrap_or_else(|| recon.zeros_like());
        Forward {
            recon: recon.reshape([1]),
            kl: kl.reshape([1]),
            norm_penalty: norm_penalty.reshape([1]),
        }
    }
}
