//! What both agents need around burn's optimiser: the training device, Adam, global
//! gradient-norm clipping, the Huber loss, and soft target updates.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use throng_shared::config::Backend;

/// The training device: `backend` with autodiff.
pub fn training_device(backend: Backend) -> Device {
    throng_shared::network::device(backend).autodiff()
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
