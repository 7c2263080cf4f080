//! Initial weights from an explicit, seeded generator: a model's first
//! weights are a function of its config and seed alone, not of what else
//! the process drew from burn's device-wide generator before, so trainings
//! and tests can share a process.
use burn::module::Param;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The generator every part of a new model draws its weights from, in the
/// order the parts are built.
pub struct InitRng(ChaCha8Rng);

impl InitRng {
    /// A generator for a model trained with `seed` (its own stream, apart
    /// from the training's data order and latent samples).
    pub fn seeded(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x696e_6974_6c61_6776);
        rng.set_stream(1);
        Self(rng)
    }

    /// `n` values uniform in (-bound, bound).
    fn uniform(&mut self, n: usize, bound: f64) -> Vec<f32> {
        (0..n)
            .map(|_| ((self.0.random::<f64>() * 2.0 - 1.0) * bound) as f32)
            .collect()
    }

    /// `n` standard normal values (Box-Muller).
    fn standard_normal(&mut self, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| {
                let u1 = 1.0 - self.0.random::<f64>(); // (0, 1]
                let u2 = self.0.random::<f64>();
                (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
            })
            .collect()
    }

    /// A tensor of `shape` with normal entries of standard deviation `std`.
    pub fn normal<const D: usize>(
        &mut self,
        shape: [usize; D],
        std: f64,
        device: &Device,
    ) -> Tensor<D> {
        let n = shape.iter().product();
        let v: Vec<f32> = self
            .standard_normal(n)
            .into_iter()
            .map(|x| (x * std) as f32)
            .collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    /// A [rows, cols] matrix with orthonormal rows or columns (whichever
    /// are fewer): Q of the QR decomposition of a normal matrix, signs fixed
    /// by R's diagonal so the distribution is uniform (Haar).
    pub fn orthogonal(&mut self, [rows, cols]: [usize; 2], device: &Device) -> Tensor<2> {
        let (tall, wide) = (rows.max(cols), rows.min(cols));
        let a = nalgebra::DMatrix::from_vec(tall, wide, self.standard_normal(tall * wide));
        let qr = a.qr();
        let (mut q, r) = (qr.q(), qr.r());
        for j in 0..wide {
            if r[(j, j)] < 0.0 {
                q.column_mut(j).neg_mut();
            }
        }
        // q: [tall, wide] with orthonormal columns; as [rows, cols].
        let m = if rows >= cols { q } else { q.transpose() };
        let v: Vec<f32> = (0..rows)
            .flat_map(|i| (0..cols).map(move |j| (i, j)))
            .map(|(i, j)| m[(i, j)] as f32)
            .collect();
        Tensor::from_data(TensorData::new(v, [rows, cols]), device)
    }

    /// A dense layer d_in -> d_out as PyTorch and burn initialise one by
    /// default: weight and bias uniform in +-1/sqrt(d_in); with
    /// `orthogonal`, orthogonal weights instead.
    pub fn linear(
        &mut self,
        d_in: usize,
        d_out: usize,
        orthogonal: bool,
        device: &Device,
    ) -> Linear {
        let mut layer = LinearConfig::new(d_in, d_out).init(device);
        let bound = 1.0 / (d_in as f64).sqrt();
        let weight = if orthogonal {
            self.orthogonal([d_in, d_out], device)
        } else {
            Tensor::from_data(
                TensorData::new(self.uniform(d_in * d_out, bound), [d_in, d_out]),
                device,
            )
        };
        let bias = Tensor::from_data(TensorData::new(self.uniform(d_out, bound), [d_out]), device);
        layer.weight = Param::from_tensor(weight);
        layer.bias = Some(Param::from_tensor(bias));
        layer
    }

    /// A k x k convolution c_in -> c_out with "same" padding, initialised
    /// like PyTorch's default: weight and bias uniform in +-1/sqrt(c_in k k).
    pub fn conv2d(&mut self, c_in: usize, c_out: usize, k: usize, device: &Device) -> Conv2d {
        let config = Conv2dConfig::new([c_in, c_out], [k, k]);
        // A 1x1 kernel needs no padding (and keeps burn's default).
        let config = if k > 1 {
            config.with_padding(PaddingConfig2d::Same)
        } else {
            config
        };
        let mut layer = config.init(device);
        let bound = 1.0 / ((c_in * k * k) as f64).sqrt();
        let shape = [c_out, c_in, k, k];
        let weight = Tensor::from_data(
            TensorData::new(self.uniform(shape.iter().product(), bound), shape),
            device,
        );
        let bias = Tensor::from_data(TensorData::new(self.uniform(c_out, bound), [c_out]), device);
        layer.weight = Param::from_tensor(weight);
        layer.bias = Some(Param::from_tensor(bias));
        layer
    }
}
