//! Small networks with forward-mode tangents: an MLP, and the positive-definite
//! mass-matrix nets built on it. burn has no double backward, so derivatives
//! of V(q) and M(q) with respect to q are pushed forward through the layers
//! (JVPs) as ordinary tensor ops; one ordinary backward then trains them.
use super::init::InitRng;
use super::kernels::activation::{self as fused_activation, Kind};
use super::spatial::{sample_each, Pose};
use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::activation;
use burn::tensor::{Device, Tensor};

/// Hidden-layer nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Act {
    /// tanh (the dynamics nets).
    Tanh,
    /// ELU with alpha = 1 (the encoders and content nets).
    Elu,
}

impl Act {
    fn apply(self, z: Tensor<2>) -> Tensor<2> {
        if super::is_flex(&z.device()) {
            let kind = match self {
                Act::Tanh => Kind::Tanh,
                Act::Elu => Kind::Elu,
            };
            return fused_activation::apply(kind, z);
        }
        match self {
            Act::Tanh => z.tanh(),
            Act::Elu => activation::elu(z, 1.0),
        }
    }

    /// Derivative at the pre-activation, as a function of the output `h`.
    fn deriv(self, h: Tensor<2>) -> Tensor<2> {
        match self {
            Act::Tanh => h.clone().mul(h).neg().add_scalar(1.0),
            // elu'(z) = 1 for z > 0 (h > 0), e^z = h + 1 <= 1 otherwise.
            Act::Elu => h.add_scalar(1.0).clamp_max(1.0),
        }
    }
}

/// A multilayer perceptron: `dims[0] -> dims[1] -> ... -> dims[last]`, the
/// nonlinearity after every hidden layer (and after the last one too when
/// `act_last`).
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    #[module(skip)]
    act: Act,
    #[module(skip)]
    act_last: bool,
}

/// How to initialise the weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Init {
    /// burn's default (Kaiming uniform, like PyTorch's default Linear).
    Default,
    /// Orthogonal weights (the reference's dynamics nets), default biases.
    Orthogonal,
}

impl Mlp {
    /// A new MLP on `device`.
    pub fn new(
        dims: &[usize],
        act: Act,
        act_last: bool,
        init: Init,
        rng: &mut InitRng,
        device: &Device,
    ) -> Self {
        assert!(dims.len() >= 2, "an MLP needs input and output sizes");
        let layers = dims
            .windows(2)
            .map(|w| rng.linear(w[0], w[1], init == Init::Orthogonal, device))
            .collect();
        Self {
            layers,
            act,
            act_last,
        }
    }

    /// Input size.
    pub fn d_in(&self) -> usize {
        self.layers[0].weight.dims()[0]
    }

    /// Output size.
    pub fn d_out(&self) -> usize {
        self.layers[self.layers.len() - 1].weight.dims()[1]
    }

    fn activated(&self, i: usize) -> bool {
        i + 1 < self.layers.len() || self.act_last
    }

    /// `x`: [B, d_in] -> [B, d_out].
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.run(x, true)
    }

    /// [`Self::forward`] of a constant or data input (no gradient to `x`;
    /// this only changes what [`super::flops`] counts).
    pub fn forward_const(&self, x: Tensor<2>) -> Tensor<2> {
        self.run(x.detach(), false)
    }

    /// The layers on x, counting their products ([`super::flops`]).
    fn run(&self, x: Tensor<2>, input_tracked: bool) -> Tensor<2> {
        let mut h = x;
        for (i, layer) in self.layers.iter().enumerate() {
            count_dense(layer, &h, input_tracked || i > 0);
            let z = layer.forward(h);
            h = if self.activated(i) {
                self.act.apply(z)
            } else {
                z
            };
        }
        h
    }

    /// [`Self::forward`] for data inputs (frames): no gradient flows to `x`,
    /// and on flex the first layer skips x's zeros
    /// ([`super::kernels::linear`]). Same values as `forward(x.detach())`.
    pub fn forward_data(&self, x: Tensor<2>) -> Tensor<2> {
        let first = &self.layers[0];
        let (Some(bias), true) = (first.bias.as_ref(), super::is_flex(&x.device())) else {
            return self.forward_const(x);
        };
        let z = super::kernels::linear::linear_of_data(x, first.weight.val(), bias.val());
        self.rest(z)
    }

    /// [`Self::forward`] of the attention window of data frames `images`
    /// [B, h*w] at `pose` (the window's gradient flows to the pose only). On
    /// flex the window and the first layer are one fused operation
    /// ([`super::kernels::linear::window_linear_of_data`]).
    pub fn forward_window(
        &self,
        images: Tensor<2>,
        pose: &Pose,
        size: (usize, usize),
    ) -> Tensor<2> {
        let first = &self.layers[0];
        let (Some(bias), true) = (first.bias.as_ref(), super::is_flex(&images.device())) else {
            return self.forward(sample_each(images.detach(), pose, size.0, size.1));
        };
        let z = super::kernels::linear::window_linear_of_data(
            images,
            pose.packed(),
            first.weight.val(),
            bias.val(),
            size,
        );
        self.rest(z)
    }

    /// [`Self::forward`] of data frames x [B, c*hw] masked by m [B, hw]
    /// (one mask for the c channels; the gradient flows to m, not x). With
    /// `sparse` on flex the masking and the first layer are one fused
    /// operation that skips x's zeros ([`super::kernels::linear::masked_linear`]).
    pub fn forward_masked(&self, x: Tensor<2>, m: Tensor<2>, sparse: bool) -> Tensor<2> {
        let first = &self.layers[0];
        match (first.bias.as_ref(), sparse && super::is_flex(&x.device())) {
            (Some(bias), true) => {
                let z = super::kernels::linear::masked_linear(x, m, first.weight.val(), bias.val());
                self.rest(z)
            }
            _ => {
                let [b, d] = x.dims();
                let hw = m.dims()[1];
                let masked = x
                    .detach()
                    .reshape([b, d / hw, hw])
                    .mul(m.reshape([b, 1, hw]))
                    .reshape([b, d]);
                // The mask carries a gradient, so the input gradient is taken.
                self.forward(masked)
            }
        }
    }

    /// Layers 1.. applied to the first layer's pre-activation `z`.
    fn rest(&self, z: Tensor<2>) -> Tensor<2> {
        let mut h = if self.activated(0) {
            self.act.apply(z)
        } else {
            z
        };
        for (i, layer) in self.layers.iter().enumerate().skip(1) {
            count_dense(layer, &h, true);
            let z = layer.forward(h);
            h = if self.activated(i) {
                self.act.apply(z)
            } else {
                z
            };
        }
        h
    }

    /// Output and its directional derivatives: `x` [B, d_in] and `k` tangent
    /// directions `t` [K, B, d_in] give ([B, d_out], [K, B, d_out]).
    pub fn forward_jvp(&self, x: Tensor<2>, t: Tensor<3>) -> (Tensor<2>, Tensor<3>) {
        let [k, b, _] = t.dims();
        let mut h = x;
        let mut t = t;
        for (i, layer) in self.layers.iter().enumerate() {
            count_dense(layer, &h, true);
            let z = layer.forward(h);
            let d_in = t.dims()[2];
            let w = layer.weight.val();
            let d_out = w.dims()[1];
            super::flops::dense(k * b, d_in, d_out, true);
            t = t.reshape([k * b, d_in]).matmul(w).reshape([k, b, d_out]);
            if self.activated(i) {
                let hz = self.act.apply(z);
                let d = self.act.deriv(hz.clone());
                t = t.mul(d.unsqueeze::<3>());
                h = hz;
            } else {
                h = z;
            }
        }
        (h, t)
    }

    /// A scalar net's output [B, 1] and its gradient with respect to the
    /// input [B, d_in], the backward pass written as tensor ops (matmuls by
    /// the transposed weights), so a loss of the gradient trains the net:
    /// burn has no double backward.
    pub fn forward_input_grad(&self, x: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        assert_eq!(self.d_out(), 1, "an input gradient of a scalar net");
        let mut h = x;
        let mut slopes = Vec::with_capacity(self.layers.len());
        for (i, layer) in self.layers.iter().enumerate() {
            count_dense(layer, &h, true);
            let z = layer.forward(h);
            if self.activated(i) {
                let hz = self.act.apply(z);
                slopes.push(Some(self.act.deriv(hz.clone())));
                h = hz;
            } else {
                slopes.push(None);
                h = z;
            }
        }
        let mut g = h.ones_like();
        for (layer, slope) in self.layers.iter().zip(slopes).rev() {
            if let Some(d) = slope {
                g = g.mul(d);
            }
            let [d_in, d_out] = layer.weight.dims();
            super::flops::dense(g.dims()[0], d_out, d_in, true);
            g = g.matmul(layer.weight.val().transpose());
        }
        (h, g)
    }
}

/// Counts `layer` on the input `h` ([`super::flops`]).
fn count_dense(layer: &Linear, h: &Tensor<2>, input_tracked: bool) {
    let [d_in, d_out] = layer.weight.dims();
    super::flops::dense(h.dims()[0], d_in, d_out, input_tracked);
}

/// A positive-definite mass matrix M(e) of an n-DOF system on its embedding e.
#[derive(Module, Debug)]
pub struct MassNet {
    net: Mlp,
    #[module(skip)]
    n: usize,
}

impl MassNet {
    /// The reference's nets: for n = 1, three tanh layers giving h and
    /// M = h^2 + 0.1; for n > 1, three tanh layers and a linear one giving the
    /// lower-triangular L and M = L L^T + 0.1 I.
    pub fn new(d_in: usize, hidden: usize, n: usize, rng: &mut InitRng, device: &Device) -> Self {
        let net = if n == 1 {
            Mlp::new(
                &[d_in, hidden, hidden, 1],
                Act::Tanh,
                true,
                Init::Orthogonal,
                rng,
                device,
            )
        } else {
            let out = n * (n + 1) / 2;
            Mlp::new(
                &[d_in, hidden, hidden, hidden, out],
                Act::Tanh,
                false,
                Init::Orthogonal,
                rng,
                device,
            )
        };
        Self { net, n }
    }

    /// Degrees of freedom.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Input size.
    pub fn d_in(&self) -> usize {
        self.net.d_in()
    }

    /// M(e) [B, n, n] and its derivatives along `t` [K, B, d_in]: [K, B, n, n].
    pub fn forward_jvp(&self, e: Tensor<2>, t: Tensor<3>) -> (Tensor<3>, Tensor<4>) {
        let [k, b, _] = t.dims();
        let n = self.n;
        let (h, dh) = self.net.forward_jvp(e, t);
        if n == 1 {
            let m = h.clone().mul(h.clone()).add_scalar(0.1).reshape([b, 1, 1]);
            let dm = dh
                .mul(h.unsqueeze::<3>())
                .mul_scalar(2.0)
                .reshape([k, b, 1, 1]);
            return (m, dm);
        }
        let device = h.device();
        let scatter = tril_scatter(n, &device);
        let l = h.matmul(scatter.clone()).reshape([b, n, n]);
        let dl = dh
            .reshape([k * b, n * (n + 1) / 2])
            .matmul(scatter)
            .reshape([k * b, n, n]);
        let eye = Tensor::<2>::eye(n, &device)
            .unsqueeze::<3>()
            .mul_scalar(0.1);
        let m = l.clone().matmul(l.clone().swap_dims(1, 2)).add(eye);
        let lk = l
            .unsqueeze::<4>()
            .expand([k as i64, b as i64, n as i64, n as i64])
            .reshape([k * b, n, n]);
        // dM = dL L^T + L dL^T = A^T + A with A = L dL^T: one product, and
        // never the transpose of the broadcast L as a matmul operand, whose
        // backward burn's wgpu backend gets wrong (tests/gpu.rs).
        let a = lk.matmul(dl.swap_dims(1, 2));
        let dm = a.clone().swap_dims(1, 2).add(a).reshape([k, b, n, n]);
        (m, dm)
    }
}

/// [n(n+1)/2, n*n] 0/1 matrix placing the net's outputs into a lower
/// triangle: first the n diagonal entries, then the entries below it row by row.
fn tril_scatter(n: usize, device: &Device) -> Tensor<2> {
    let rows = n * (n + 1) / 2;
    let mut s = vec![0f32; rows * n * n];
    for i in 0..n {
        s[i * n * n + i * n + i] = 1.0;
    }
    let mut r = n;
    for i in 0..n {
        for j in 0..i {
            s[r * n * n + i * n + j] = 1.0;
            r += 1;
        }
    }
    Tensor::<1>::from_floats(s.as_slice(), device).reshape([rows, n * n])
}
