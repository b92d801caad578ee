//! What every agent needs around burn's optimiser: the training device, gradients computed on
//! both cores, Adam, global gradient-norm clipping, the Huber loss, and soft target updates.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use throng_shared::config::Backend;

use crate::batch::DeviceBatch;

/// Makes this thread and burn's worker threads (rayon's global pool, built here) treat
/// subnormal floats as zero. Adam's second moments of parameters whose gradients are (nearly)
/// always zero decay geometrically into the subnormal range, where every multiplication takes
/// about a hundred times longer on x86: in a real run Adam's `mul_scalar` was then 37 % of the
/// learner's time (BENCHMARKS.md, Learner). Call it before anything touches burn; results stay
/// a function of the seed (every thread flushes alike).
pub fn start_compute_threads() -> Result<(), rayon::ThreadPoolBuildError> {
    flush_subnormals_to_zero();
    rayon::ThreadPoolBuilder::new()
        .start_handler(|_| flush_subnormals_to_zero())
        .build_global()
}

/// Sets this thread's flush-to-zero and denormals-are-zero modes (x86-64: MXCSR bits 15 and 6;
/// aarch64: FPCR.FZ).
fn flush_subnormals_to_zero() {
    #[cfg(target_arch = "aarch64")]
    // SAFETY: mrs/msr read and write this thread's floating-point control register only.
    unsafe {
        let mut fpcr: u64;
        std::arch::asm!("mrs {}, fpcr", out(reg) fpcr, options(nomem, nostack));
        fpcr |= 1 << 24;
        std::arch::asm!("msr fpcr, {}", in(reg) fpcr, options(nomem, nostack));
    }
    #[cfg(target_arch = "x86_64")]
    {
        let mut csr: u32 = 0;
        // SAFETY: stmxcsr/ldmxcsr read and write this thread's SSE control register only.
        unsafe {
            std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack));
            csr |= (1 << 15) | (1 << 6);
            std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, readonly));
        }
    }
}

/// The training device: `backend` with autodiff.
pub fn training_device(backend: Backend) -> Device {
    throng_shared::network::device(backend).autodiff()
}

/// The gradients of a loss that sums over a batch, computed on the batch's two halves at once
/// (one per core) and added: the whole batch's gradients, rounded the same way every time, in
/// about half the time. burn's own threading splits each operation instead, and on layers this
/// small waking the second thread for each of an update's hundreds of operations costs more
/// than it saves (BENCHMARKS.md, Learner); the halves wake it once.
///
/// `loss(network, half, start)` returns the share of the loss of `half` (rows `start..` of
/// `batch`): its sum divided by the whole batch's size, so the two shares add up to the loss.
/// It also returns whatever else the caller needs of the half. Each half runs on its own leaf
/// copy of `module` (the same parameter tensors, nothing copied), so burn records two graphs
/// that do not share a node and can be differentiated side by side.
///
/// Returns the gradients, the loss, and the halves' extras in batch order.
pub fn gradients_by_halves<M, R, F>(
    module: &M,
    batch: &DeviceBatch,
    loss: F,
) -> (GradientsParams, f32, [R; 2])
where
    M: Module + Sync,
    R: Send,
    F: Fn(&M, &DeviceBatch, usize) -> (Tensor<1>, R) + Sync,
{
    struct FreshLeaves;
    impl ModuleMapper for FreshLeaves {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (id, tensor, mapper) = param.consume();
            Param::from_mapped_value(id, tensor.detach().require_grad(), mapper)
        }
    }
    struct Add<'a> {
        sum: &'a mut GradientsParams,
        other: &'a mut GradientsParams,
    }
    impl ModuleVisitor for Add<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(b) = self.other.remove::<D>(param.id) {
                let sum = match self.sum.remove::<D>(param.id) {
                    Some(a) => a + b,
                    None => b,
                };
                self.sum.register(param.id, sum);
            }
        }
    }
    let [first, second] = batch.halves();
    let start = first.len();
    let half = |rows: &DeviceBatch, start: usize| {
        let network = module.clone().map(&mut FreshLeaves);
        let (share, extra) = loss(&network, rows, start);
        let value = share.clone().into_scalar::<f32>();
        (
            GradientsParams::from_grads(share.backward(), &network),
            value,
            extra,
        )
    };
    let ((mut grads, a, first), (mut other, b, second)) =
        rayon::join(|| half(&first, 0), || half(&second, start));
    module.visit(&mut Add {
        sum: &mut grads,
        other: &mut other,
    });
    (grads, a + b, [first, second])
}

/// `f` on the batch's two halves at once (one per core), its `[rows, ·]` results joined in batch
/// order: for what needs no gradients, such as the targets. `f(half, start)` sees rows
/// `start..` of `batch`.
pub fn map_halves<F>(batch: &DeviceBatch, f: F) -> Tensor<2>
where
    F: Fn(&DeviceBatch, usize) -> Tensor<2> + Sync,
{
    let [first, second] = batch.halves();
    let start = first.len();
    let (a, b) = rayon::join(|| f(&first, 0), || f(&second, start));
    Tensor::cat(vec![a, b], 0)
}

/// Adam with burn's defaults except ε = 1e-8 (PyTorch's and the DQN literature's).
pub fn adam() -> ModuleOptimizer {
    AdamConfig::new().with_epsilon(1e-8).init()
}

/// Scales every gradient of `module` by min(1, max_norm / ‖g‖), ‖g‖ the norm over all of them
/// together (PyTorch's `clip_grad_norm_`; burn's own clipping is per tensor). Returns ‖g‖.
/// `max_norm` 0 leaves the gradients alone (the norm is still computed, for the metrics).
pub fn clip_global_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    struct SquaredNorm<'a> {
        grads: &'a GradientsParams,
        total: Option<Tensor<1>>,
    }
    impl ModuleVisitor for SquaredNorm<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                let s = g.square().sum();
                self.total = Some(match self.total.take() {
                    Some(t) => t + s,
                    None => s,
                });
            }
        }
    }
    struct Scale<'a> {
        grads: &'a mut GradientsParams,
        factor: f64,
    }
    impl ModuleVisitor for Scale<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(param.id) {
                self.grads.register(param.id, g.mul_scalar(self.factor));
            }
        }
    }
    let mut norm = SquaredNorm { grads, total: None };
    module.visit(&mut norm);
    let total = norm
        .total
        .map_or(0.0, |t| f64::from(t.into_scalar::<f32>()).sqrt());
    if max_norm > 0.0 && total > max_norm {
        module.visit(&mut Scale {
            grads,
            factor: max_norm / total,
        });
    }
    total
}

/// The Huber loss of `td` with threshold `delta`, element-wise: ½x² for |x| ≤ δ, else
/// δ(|x| − ½δ).
pub fn huber(td: Tensor<2>, delta: f64) -> Tensor<2> {
    let abs = td.abs();
    let quadratic = abs.clone().clamp_max(delta);
    let linear = abs - quadratic.clone();
    quadratic.square().mul_scalar(0.5) + linear.mul_scalar(delta)
}

/// θ' ← τ θ + (1 − τ) θ' for every parameter of `target`, `online` visited in the same order.
/// Both must be networks of the same shape; `online` should be a plain (non-autodiff) copy.
pub fn soft_update<M: Module>(target: M, online: &M, tau: f64) -> M {
    struct Collect(Vec<Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val();
            let n = t.shape().num_elements();
            self.0.push(t.reshape([n]));
        }
    }
    struct Blend {
        online: std::vec::IntoIter<Tensor<1>>,
        tau: f64,
    }
    impl ModuleMapper for Blend {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (id, target, mapper) = param.consume();
            let shape = target.shape();
            let Some(online) = self.online.next() else {
                unreachable!("soft_update of networks with different layouts")
            };
            let online: Tensor<D> = online.reshape(shape);
            let blended = online.mul_scalar(self.tau) + target.mul_scalar(1.0 - self.tau);
            Param::from_mapped_value(id, blended, mapper)
        }
    }
    let mut collect = Collect(Vec::new());
    online.visit(&mut collect);
    target.map(&mut Blend {
        online: collect.0.into_iter(),
        tau,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::config::Config;
    use throng_shared::network::{NetworkSpec, QNetwork, initialize};
    use throng_shared::seed::Rng;
    use throng_shared::weights::flatten;

    #[test]
    fn a_soft_update_moves_every_parameter_by_tau_of_the_difference() {
        let config = Config::default();
        let device = Device::flex();
        let spec = NetworkSpec::q_network(&config);
        let online = initialize(QNetwork::new(&spec, &device), &mut Rng::new(1));
        let target = initialize(QNetwork::new(&spec, &device), &mut Rng::new(2));
        let (before, theta) = (flatten(&target), flatten(&online));
        let tau = 0.05;
        let after = flatten(&soft_update(target, &online, tau));
        assert_eq!(after.len(), before.len());
        for ((a, b), o) in after.iter().zip(&before).zip(&theta) {
            let expected = b + (tau as f32) * (o - b);
            assert!(
                (a - expected).abs() <= 1e-6 * (1.0 + expected.abs()),
                "{a} vs {expected}"
            );
        }
    }

    #[test]
    fn huber_is_quadratic_inside_and_linear_outside() {
        let device = Device::flex();
        let td = Tensor::<2>::from_data(
            TensorData::new(vec![0.5f32, -2.0, 3.0, 0.0], [4, 1]),
            &device,
        );
        let loss: Vec<f32> = huber(td, 1.0).into_data().iter::<f32>().collect();
        assert_eq!(loss, vec![0.125, 1.5, 2.5, 0.0]);
    }
}
