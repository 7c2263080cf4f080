//! The float data of flex tensors for the fused kernels: the kernels are
//! generic over f32 (training) and f64 (gradient checks), and these helpers
//! hand them the tensors' slices in whichever type they hold.
use burn::backend::autodiff::{grads::Gradients, NodeId};
use burn::backend::flex::FlexTensor;
use burn::backend::Flex;
use burn::tensor::{DType, TensorData};

/// Float types the kernels run in (f32 for training, f64 for gradient checks).
pub trait Real:
    num_traits::Float + num_traits::AsPrimitive<i32> + Default + Send + Sync + Copy + 'static
{
}
impl Real for f32 {}
impl Real for f64 {}

/// Runs `f32_op` or `f64_op` on the tensors' (contiguous) data, whichever
/// type the first one holds.
pub fn with_data<R>(
    ts: &[&FlexTensor],
    f32_op: impl FnOnce(&[&[f32]]) -> R,
    f64_op: impl FnOnce(&[&[f64]]) -> R,
) -> R {
    let ts: Vec<FlexTensor> = ts.iter().map(|t| t.to_contiguous()).collect();
    match ts[0].dtype() {
        DType::F32 => f32_op(
            &ts.iter()
                .map(|t| t.as_slice::<f32>().expect("f32 tensor"))
                .collect::<Vec<_>>(),
        ),
        DType::F64 => f64_op(
            &ts.iter()
                .map(|t| t.as_slice::<f64>().expect("f64 tensor"))
                .collect::<Vec<_>>(),
        ),
        other => panic!("fused kernels: unsupported float type {other:?}"),
    }
}

/// [`with_data`] with one body for both float types (the body is generic
/// code instantiated twice).
macro_rules! on_floats {
    ($ts:expr, |$d:ident| $body:expr) => {
        $crate::model::kernels::flex_data::with_data($ts, |$d| $body, |$d| $body)
    };
}
pub(crate) use on_floats;

/// A flex tensor of `shape` holding `v`.
pub fn tensor<T: Real + burn::tensor::Element>(v: Vec<T>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(v, shape))
}

/// Hands each tracked parent of a custom operation its gradient (a parent
/// that is None takes none; its value, if any, is dropped).
pub fn register_tracked<const N: usize>(
    grads: &mut Gradients,
    parents: [Option<NodeId>; N],
    values: [Option<FlexTensor>; N],
) {
    for (id, grad) in parents.into_iter().zip(values) {
        if let (Some(id), Some(grad)) = (id, grad) {
            grads.register::<Flex>(id, grad);
        }
    }
}
