//! The PAIG baseline's parts (Physics-as-Inverse-Graphics, Jaques et al.,
//! ICLR 2020; docs/paper.md): a U-Net gives one soft mask per object
//! (plus the background), a small MLP reads each masked image and gives that
//! object's 2-D Cartesian position; the decoder moves each object's learned
//! content and mask there by translation only and composites them over a
//! learned background. Translation only is the point of the ablation: these
//! parts cannot draw a rotating rod.
use crate::model::encoder::{code_of, Code};
use crate::model::init::InitRng;
use crate::model::kernels::conv as fused_conv;
use crate::model::nets::{Act, Init, Mlp};
use crate::model::spatial::{base_grid, sample_shared, Pose};
use crate::model::{ConvImpl, HeadImpl, PaigMask, PositionMean};
use crate::system::CoordKind;
use burn::module::{Module, Param};
use burn::nn::conv::Conv2d;
use burn::nn::interpolate::{Interpolate2d, Interpolate2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::tensor::activation::{relu, sigmoid, softmax};
use burn::tensor::{Device, Tensor};

/// Widths of the U-Net's three levels (full, half and quarter resolution).
pub const DEFAULT_UNET: [usize; 3] = [8, 16, 32];

/// Standard deviation of the starting blob mask, in normalised image units
/// (the frame spans [-1, 1]): about 3 pixels of 32.
const BLOB_SIGMA: f32 = 0.2;

/// Logits of the blob mask run from this at its centre to minus this far
/// away (sigmoid 0.98 and 0.02).
const BLOB_LOGIT: f32 = 4.0;

/// Two 3x3 convolutions with ReLU, resolution kept.
#[derive(Module, Debug)]
struct DoubleConv {
    a: Conv2d,
    b: Conv2d,
}

impl DoubleConv {
    fn new(c_in: usize, c_out: usize, rng: &mut InitRng, device: &Device) -> Self {
        let a = rng.conv2d(c_in, c_out, 3, device);
        let b = rng.conv2d(c_out, c_out, 3, device);
        Self { a, b }
    }

    /// `data` when x is a data frame (no gradient to it).
    fn forward(&self, x: Tensor<4>, imp: ConvImpl, data: bool) -> Tensor<4> {
        let a = conv(&self.a, x, true, imp, !data);
        conv(&self.b, a, true, imp, true)
    }
}

/// `layer` applied to x, then ReLU'd when `relu_after`
/// (`input_tracked` when x carries a gradient, for the count): the fused flex kernel
/// where it computes exactly the same thing, burn's convolution otherwise.
fn conv(
    layer: &Conv2d,
    x: Tensor<4>,
    relu_after: bool,
    imp: ConvImpl,
    input_tracked: bool,
) -> Tensor<4> {
    count_conv(layer, &x, input_tracked);
    if let (ConvImpl::Fused, true, true, Some(bias)) = (
        imp,
        crate::model::is_flex(&x.device()),
        fused_conv::handles(layer),
        layer.bias.as_ref(),
    ) {
        return fused_conv::conv_same(x, layer.weight.val(), bias.val(), relu_after);
    }
    let y = layer.forward(x);
    if relu_after {
        relu(y)
    } else {
        y
    }
}

/// Counts the convolution's products ([`crate::model::flops`]): forward,
/// the weight gradient, and the input gradient when x carries one.
fn count_conv(layer: &Conv2d, x: &Tensor<4>, input_tracked: bool) {
    let [n, _, h, w] = x.dims();
    let [c_out, c_in, kh, kw] = layer.weight.dims();
    let macs = (n * h * w * c_out * c_in * kh * kw) as u64;
    crate::model::flops::add(macs, macs * (1 + u64::from(input_tracked)));
}

/// A three-level U-Net from an image [B, C, H, W] to per-pixel logits
/// [B, K + 1, H, W] (K objects and the background).
#[derive(Module, Debug)]
struct MaskUnet {
    down0: DoubleConv,
    down1: DoubleConv,
    bottom: DoubleConv,
    up1: DoubleConv,
    up0: DoubleConv,
    head: Conv2d,
    pool: MaxPool2d,
    upsample: Interpolate2d,
    #[module(skip)]
    conv: ConvImpl,
}

impl MaskUnet {
    fn new(
        channels: usize,
        masks: usize,
        widths: [usize; 3],
        conv: ConvImpl,
        rng: &mut InitRng,
        device: &Device,
    ) -> Self {
        let [w0, w1, w2] = widths;
        Self {
            down0: DoubleConv::new(channels, w0, rng, device),
            down1: DoubleConv::new(w0, w1, rng, device),
            bottom: DoubleConv::new(w1, w2, rng, device),
            up1: DoubleConv::new(w2 + w1, w1, rng, device),
            up0: DoubleConv::new(w1 + w0, w0, rng, device),
            head: rng.conv2d(w0, masks, 1, device),
            pool: MaxPool2dConfig::new([2, 2]).init(),
            upsample: Interpolate2dConfig::new()
                .with_scale_factor(Some([2.0, 2.0]))
                .init(),
            conv,
        }
    }

    /// Every convolution: its name and how many times its images are
    /// smaller than the frame on each side (the order [`Self::forward`]
    /// runs them).
    fn layers(&self) -> [(&'static str, &Conv2d, usize); 11] {
        [
            ("down0.a", &self.down0.a, 1),
            ("down0.b", &self.down0.b, 1),
            ("down1.a", &self.down1.a, 2),
            ("down1.b", &self.down1.b, 2),
            ("bottom.a", &self.bottom.a, 4),
            ("bottom.b", &self.bottom.b, 4),
            ("up1.a", &self.up1.a, 2),
            ("up1.b", &self.up1.b, 2),
            ("up0.a", &self.up0.a, 1),
            ("up0.b", &self.up0.b, 1),
            ("head", &self.head, 1),
        ]
    }

    fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let imp = self.conv;
        let d0 = self.down0.forward(x, imp, true);
        let d1 = self
            .down1
            .forward(self.pool.forward(d0.clone()), imp, false);
        let b = self
            .bottom
            .forward(self.pool.forward(d1.clone()), imp, false);
        let up = |b: Tensor<4>, skip| Tensor::cat(vec![self.upsample.forward(b), skip], 1);
        let u1 = self.up1.forward(up(b, d1), imp, false);
        let u0 = self.up0.forward(up(u1, d0), imp, false);
        conv(&self.head, u0, false, imp, true)
    }
}

/// The PAIG encoder: masks from the U-Net, then per object an MLP of the
/// masked image giving (x, y) as two position codes (tanh means,
/// normalised image units).
#[derive(Module, Debug)]
pub struct MaskEncoder {
    unet: MaskUnet,
    heads: Vec<Mlp>,
    #[module(skip)]
    shape: [usize; 3],
    #[module(skip)]
    head: HeadImpl,
}

impl MaskEncoder {
    /// An encoder of `objects` objects from [C, H, W] frames, with the
    /// U-Net's convolutions and the heads' first layers `imp` says.
    pub fn new(
        shape: [usize; 3],
        objects: usize,
        unet: [usize; 3],
        hidden: usize,
        imp: (ConvImpl, HeadImpl),
        rng: &mut InitRng,
        device: &Device,
    ) -> Self {
        let [c, h, w] = shape;
        assert!(
            h % 4 == 0 && w % 4 == 0,
            "the U-Net halves the frame twice: {h}x{w} is not a multiple of 4"
        );
        let heads = (0..objects)
            .map(|_| {
                Mlp::new(
                    &[c * h * w, hidden, hidden, 4],
                    Act::Elu,
                    false,
                    Init::Default,
                    rng,
                    device,
                )
            })
            .collect();
        Self {
            unet: MaskUnet::new(c, objects + 1, unet, imp.0, rng, device),
            heads,
            shape,
            head: imp.1,
        }
    }

    /// The U-Net's convolutions: name, weight shape [c_out, c_in, k, k], and
    /// how many times their images are smaller than the frame on each side.
    pub fn conv_layers(&self) -> Vec<(&'static str, [usize; 4], usize)> {
        self.unet
            .layers()
            .iter()
            .map(|&(name, layer, scale)| (name, layer.weight.dims(), scale))
            .collect()
    }

    /// The soft masks of frames [B, C*H*W]: [B, K + 1, H, W], summing to one
    /// over objects and background at every pixel.
    pub fn masks(&self, x: Tensor<2>) -> Tensor<4> {
        let [c, h, w] = self.shape;
        let b = x.dims()[0];
        softmax(self.unet.forward(x.reshape([b, c, h, w])), 1)
    }

    /// Codes (x_k, y_k) for every object k, in that order: 2K position codes.
    pub fn encode(&self, x: Tensor<2>) -> Vec<Code> {
        let [_, h, w] = self.shape;
        let b = x.dims()[0];
        let masks = self.masks(x.clone());
        let sparse = self.head == HeadImpl::Sparse;
        let mut codes = Vec::with_capacity(2 * self.heads.len());
        for (k, head) in self.heads.iter().enumerate() {
            let mask = masks.clone().narrow(1, k, 1).reshape([b, h * w]);
            let out = head.forward_masked(x.clone(), mask, sparse);
            codes.push(code_of(
                CoordKind::Position,
                PositionMean::Tanh,
                out.clone().narrow(1, 0, 2),
            ));
            codes.push(code_of(
                CoordKind::Position,
                PositionMean::Tanh,
                out.narrow(1, 2, 2),
            ));
        }
        codes
    }
}

/// Mask logits [H*W] of a Gaussian disc at the template's centre (where
/// the object's position puts it): +BLOB_LOGIT there, -BLOB_LOGIT far off.
fn blob_logits(h: usize, w: usize, device: &Device) -> Tensor<1> {
    let (x, y) = base_grid(h, w, device);
    let d2 = x.powi_scalar(2).add(y.powi_scalar(2));
    d2.div_scalar(-2.0 * BLOB_SIGMA * BLOB_SIGMA)
        .exp()
        .mul_scalar(2.0 * BLOB_LOGIT)
        .sub_scalar(BLOB_LOGIT)
        .reshape([h * w])
}

/// `content` [h*w] moved to each of the positions `xy` [N, 2]: on flex the
/// translation-only kernel ([`crate::model::kernels::translate`]), elsewhere
/// the spatial transformer with an identity rotation.
fn translated(content: Tensor<1>, xy: &Tensor<2>, h: usize, w: usize) -> Tensor<2> {
    if crate::model::is_flex(&content.device()) {
        return crate::model::kernels::translate::translate(content, xy.clone(), h, w);
    }
    let x = xy.clone().narrow(1, 0, 1);
    let y = xy.clone().narrow(1, 1, 1);
    let pose = Pose::placing(x.ones_like(), x.zeros_like(), x, y);
    sample_shared(content, &pose, h, w)
}

/// The PAIG decoder: per object a learned content [C, H, W] and mask [H, W]
/// (sigmoids of free parameters), translated to the object's (x, y) and
/// alpha-composited in object order over a learned background.
#[derive(Module, Debug)]
pub struct TranslationDecoder {
    contents: Vec<Param<Tensor<1>>>,
    masks: Vec<Param<Tensor<1>>>,
    background: Param<Tensor<1>>,
    #[module(skip)]
    shape: [usize; 3],
}

impl TranslationDecoder {
    /// A decoder of `objects` objects into [C, H, W] frames, its masks
    /// starting as `start` says.
    pub fn new(
        shape: [usize; 3],
        objects: usize,
        start: PaigMask,
        rng: &mut InitRng,
        device: &Device,
    ) -> Self {
        let [c, h, w] = shape;
        let contents = (0..objects)
            .map(|_| Param::from_tensor(rng.normal([c * h * w], 0.1, device)))
            .collect();
        let masks = (0..objects)
            .map(|_| {
                let noise = rng.normal([h * w], 0.1, device);
                Param::from_tensor(match start {
                    PaigMask::Uniform => noise,
                    PaigMask::Blob => blob_logits(h, w, device).add(noise),
                })
            })
            .collect();
        Self {
            contents,
            masks,
            // A dark start: the frames are mostly black.
            background: Param::from_tensor(Tensor::<1>::full([c * h * w], -4.0, device)),
            shape,
        }
    }

    /// Frames [N, C*H*W] from object positions [N, 2K] ((x_k, y_k) pairs).
    pub fn decode(&self, positions: Tensor<2>) -> Tensor<2> {
        let [c, h, w] = self.shape;
        let hw = h * w;
        let n = positions.dims()[0];
        let background = sigmoid(self.background.val()).reshape([1, c, hw]);
        let mut frame = background.expand([n, c, hw]);
        for (k, (content, mask)) in self.contents.iter().zip(&self.masks).enumerate() {
            let xy = positions.clone().narrow(1, 2 * k, 2);
            let content = sigmoid(content.val());
            let alpha = translated(sigmoid(mask.val()), &xy, h, w).reshape([n, 1, hw]);
            let drawn: Vec<Tensor<2>> = (0..c)
                .map(|ch| translated(content.clone().narrow(0, ch * hw, hw), &xy, h, w))
                .collect();
            let drawn = Tensor::cat(drawn, 1).reshape([n, c, hw]);
            // Over-compositing, frame (1 - a) + drawn a, as frame + a (drawn
            // - frame): one pass fewer over the frames, and the mask is
            // broadcast over the channels instead of copied.
            frame = frame.clone().add(drawn.sub(frame).mul(alpha));
        }
        frame.reshape([n, c * hw])
    }
}
