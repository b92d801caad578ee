//! What DDPG and TD3 share: their networks' initialisation, the critic step and the actor step,
//! target-policy smoothing, and the diagnostics of μ against its critic. `ddpg.rs` and `td3.rs`
//! compose these in their papers' orders.

use burn::prelude::*;

use super::task::goal_bearing;
use super::{PolicyDiagnostics, UpdateOutput};
use crate::batch::DeviceBatch;
use crate::cpu::{Adam, gradients_by_parts};
use crate::train::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use throng_networks::network::{
    CriticNetwork, NetworkSpec, PolicyNetwork, initialize, project_actions,
};
use throng_shared::config::Config;
use throng_shared::seed::{Rng, Stream, derive};

/// A freshly initialised μ, its output layer drawn in ±`actor_critic.output_init`.
pub fn new_policy(config: &Config, device: &Device, rng: &mut Rng) -> PolicyNetwork {
    initialize(
        PolicyNetwork::new(&NetworkSpec::policy(config), device),
        rng,
    )
    .with_small_output(rng, config.actor_critic.output_init)
}

/// A freshly initialised critic, its output layer drawn in ±`actor_critic.output_init`.
pub fn new_critic(config: &Config, device: &Device, rng: &mut Rng) -> CriticNetwork {
    initialize(
        CriticNetwork::new(&NetworkSpec::critic(config), device),
        rng,
    )
    .with_small_output(rng, config.actor_critic.output_init)
}

/// A critic step toward the target `y` `[B, 1]`: the importance-weighted squared error
/// mean(w · (y − Q(s, a))²), clipped, one Adam step. Returns the new critic and what the step
/// reports: that loss, the mean Q(s, a) before the step, |y − Q| per transition (the new
/// priorities) and the gradient norm before clipping. The gradients are computed on the batch's
/// pieces at once ([`gradients_by_parts`]).
pub fn critic_step(
    critic: CriticNetwork,
    optimizer: &mut Adam,
    batch: &DeviceBatch,
    y: Tensor<2>,
) -> (CriticNetwork, UpdateOutput) {
    let n = batch.len() as f64;
    let (grads, loss, parts) = gradients_by_parts(&critic, batch, |critic, piece, start| {
        let q = critic.forward(
            piece.scans.clone(),
            piece.state.clone(),
            piece.action.clone(),
        );
        let td = y.clone().narrow(0, start, piece.len()) - q.clone();
        let loss = (td.clone().square() * piece.weight.clone())
            .sum()
            .div_scalar(n);
        (loss, (q.detach(), td.detach()))
    });
    let (critic, grad_norm) = optimizer.step(critic, grads);
    let step = UpdateOutput::from_parts(loss, grad_norm, parts);
    (critic, step)
}

/// An actor step: ascend Q(s, μ(s)), on the loss mean(−Q(s, μ(s)) + λ‖z(s)‖²), z μ's values
/// before its tanh and λ `pre_activation_weight`, on the batch's pieces at once. The penalty
/// (rlkit's `policy_pre_activation_weight`) keeps the tanh from saturating: a saturated μ
/// outputs a corner of the action square whatever the state, and the critic's gradient no
/// longer reaches through the flat tanh to move it (RESULTS.md, TD3). The critic is a plain
/// copy: the gradient reaches the action through its weights without computing its own.
pub fn actor_step(
    actor: PolicyNetwork,
    optimizer: &mut Adam,
    critic: &CriticNetwork,
    batch: &DeviceBatch,
    pre_activation_weight: f64,
) -> PolicyNetwork {
    let critic = critic.valid();
    let n = batch.len() as f64;
    let (grads, _, _) = gradients_by_parts(&actor, batch, |actor, piece, _| {
        let (action, pre_activation) =
            actor.forward_with_pre_activation(piece.scans.clone(), piece.state.clone());
        let q = critic.forward(piece.scans.clone(), piece.state.clone(), action);
        let penalty = pre_activation
            .square()
            .sum()
            .mul_scalar(pre_activation_weight);
        ((penalty - q.sum()).div_scalar(n), ())
    });
    optimizer.step(actor, grads).0
}

/// An actor's or a critic's optimiser at `learning_rate`, with `[actor_critic]`'s clipping.
pub fn adam(learning_rate: f64, config: &Config) -> Adam {
    Adam::new(learning_rate, config.actor_critic.grad_clip_norm)
}

/// The target action ã = project(μ'(s') + clip(noise, −clip, clip)), `[B, action_dim]`.
pub fn smoothed_target_action(next_action: Tensor<2>, noise: Tensor<2>, clip: f64) -> Tensor<2> {
    project_actions(next_action + noise.clamp(-clip, clip))
}

/// Target-policy smoothing (TD3's, and DDPG's where `ablation.ddpg_target_smoothing` asks for it): noise
/// N(0, `td3.policy_noise`) clipped to ±`td3.noise_clip` on μ'(s'), drawn from a generator of
/// its own, seeded from the run seed and kept in checkpoints.
#[derive(Debug, Clone)]
pub struct TargetSmoothing {
    sigma: f64,
    clip: f64,
    rng: Rng,
}

/// One batch's smoothing noise, drawn before the batch is split into pieces.
pub struct SmoothingNoise {
    noise: Tensor<2>,
    clip: f64,
}

impl TargetSmoothing {
    /// The checkpoint file of the generator (named for TD3, which had it first, so that its
    /// checkpoints still resume).
    const RNG_FILE: &str = "td3_rng.json";

    /// The smoothing of `config`.
    pub fn new(config: &Config) -> Self {
        Self {
            sigma: config.td3.policy_noise,
            clip: config.td3.noise_clip,
            rng: Rng::new(derive(config.run.seed, Stream::TargetSmoothing, &[])),
        }
    }

    /// Noise for a batch of actions shaped like `like`, on its device.
    pub fn draw(&mut self, like: &Tensor<2>) -> SmoothingNoise {
        let [rows, cols] = like.dims();
        let values: Vec<f32> = (0..rows * cols)
            .map(|_| (self.sigma * self.rng.normal()) as f32)
            .collect();
        SmoothingNoise {
            noise: Tensor::from_data(TensorData::new(values, [rows, cols]), &like.device()),
            clip: self.clip,
        }
    }

    /// Writes the generator into a checkpoint.
    pub fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        w.json(Self::RNG_FILE, &self.rng)
    }

    /// Restores the generator from a checkpoint.
    pub fn load(&mut self, r: &CheckpointReader) -> Result<(), CheckpointError> {
        self.rng = r.json(Self::RNG_FILE)?;
        Ok(())
    }
}

impl SmoothingNoise {
    /// ã for the piece of the batch that starts at row `start`: `next_action` smoothed by the
    /// noise's rows from there.
    pub fn smooth(&self, next_action: Tensor<2>, start: usize) -> Tensor<2> {
        let rows = next_action.dims()[0];
        let noise = self.noise.clone().narrow(0, start, rows);
        smoothed_target_action(next_action, noise, self.clip)
    }
}

/// Mean Q(s, μ(s)) of `critic` over the given states (the Q diagnostic of DDPG and TD3).
pub fn mean_q_of_policy(
    actor: &PolicyNetwork,
    critic: &CriticNetwork,
    scans: Tensor<3>,
    state: Tensor<2>,
) -> f32 {
    let action = actor.valid().forward(scans.clone(), state.clone());
    critic
        .valid()
        .forward(scans, state, action)
        .mean()
        .into_scalar::<f32>()
}

/// |z| beyond which tanh z is saturated: |tanh z| > 0.99.
const SATURATED: f32 = 2.647;

/// The [`PolicyDiagnostics`] of `actor` against `critic` on `scans`/`state`.
pub fn policy_diagnostics(
    actor: &PolicyNetwork,
    critic: &CriticNetwork,
    scans: Tensor<3>,
    state: Tensor<2>,
) -> PolicyDiagnostics {
    let (action, pre_activation) = actor
        .valid()
        .forward_with_pre_activation(scans.clone(), state.clone());
    let action = action.inner();
    let [rows, dims] = action.dims();
    let saturation = pre_activation
        .inner()
        .abs()
        .greater_elem(SATURATED)
        .float()
        .mean()
        .into_scalar::<f32>();
    // Straight at the goal: its bearing (cos, sin), and a turn rate, if μ has one, of 0.
    let bearing = goal_bearing(state.clone().inner());
    let goal = match dims {
        2 => bearing,
        _ => Tensor::cat(
            vec![bearing, Tensor::zeros([rows, dims - 2], &action.device())],
            1,
        ),
    };
    let plain = critic.valid();
    let q_goal = plain.forward(scans.clone(), state.clone(), goal);
    let action = Tensor::from_inner(action).require_grad();
    let q = critic.forward(scans, state, action.clone());
    let policy_value = q.clone().inner().mean().into_scalar::<f32>();
    let advantage = (q_goal - q.clone().inner()).mean().into_scalar::<f32>();
    let grads = q.sum().backward();
    let gradient = action.grad(&grads).map_or(0.0, |g| {
        g.square().sum_dim(1).sqrt().mean().into_scalar::<f32>()
    });
    PolicyDiagnostics {
        goal_advantage: advantage,
        action_gradient: gradient,
        policy_value,
        saturation,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::algo::task::ReturnCap;
    use crate::algo::tests::t;
    use crate::batch::tests::{tiny_batch, tiny_config};
    use crate::cpu::training_device;
    use throng_networks::weights::flatten;
    use throng_shared::config::Backend;
    use throng_shared::wire::STATE_DIM;

    /// Row by row, the |y − Q(s, a)| an update must report for target critic values `next_q`
    /// `[B, 1]` (TD3: each twin's) and critic values `q`: y = R + γ^k · min(Q', cap), the cap
    /// at the distance feature of s' read here (its bound is the test above), or y = R + γ^k · Q'
    /// with the cap off;
    /// and in how many rows Q' is above the cap (with the cap off too).
    pub(crate) fn expected_priorities(
        config: &Config,
        batch: &DeviceBatch,
        next_q: &[Tensor<2>],
        q: Tensor<2>,
    ) -> (Vec<f32>, usize) {
        let rows = |x: Tensor<2>| x.into_data().iter::<f32>().collect::<Vec<f32>>();
        let next_state = rows(batch.next_state.clone());
        let (reward, discount, q) = (
            rows(batch.reward.clone()),
            rows(batch.discount.clone()),
            rows(q),
        );
        let next_q: Vec<Vec<f32>> = next_q.iter().cloned().map(rows).collect();
        let bound = ReturnCap::of(config);
        let mut above = 0;
        let priorities = (0..q.len())
            .map(|i| {
                let cap = bound.at(config.laser.max_range * f64::from(next_state[i * STATE_DIM]));
                let twin = next_q.iter().map(|v| v[i]).fold(f32::INFINITY, f32::min);
                above += usize::from(f64::from(twin) > cap);
                let target = if config.ablation.return_cap {
                    twin.min(cap as f32)
                } else {
                    twin
                };
                (reward[i] + discount[i] * target - q[i]).abs()
            })
            .collect();
        (priorities, above)
    }

    /// `actual` equals `expected` within f32 rounding of values of a few hundred.
    pub(crate) fn assert_close(actual: &[f32], expected: &[f32]) {
        assert_eq!(actual.len(), expected.len());
        for (a, e) in actual.iter().zip(expected) {
            assert!(
                (a - e).abs() <= 1e-4 * (1.0 + e.abs()),
                "{actual:?} vs {expected:?}"
            );
        }
    }

    #[test]
    fn the_output_layers_start_small() {
        let config = tiny_config("ddpg");
        let device = training_device(Backend::Flex);
        let mut rng = Rng::new(1);
        let actor = new_policy(&config, &device, &mut rng);
        let batch = tiny_batch(&config, 8, 1.0, 2);
        let action: Vec<f32> = actor
            .forward(batch.scans.clone(), batch.state.clone())
            .into_data()
            .iter::<f32>()
            .collect();
        // Output weights within ±3e-3 over 16 hidden ReLU units of O(1): |a| well below 0.1.
        assert!(action.iter().all(|a| a.abs() < 0.1), "{action:?}");
        let critic = new_critic(&config, &device, &mut rng);
        let q: Vec<f32> = critic
            .forward(batch.scans, batch.state, batch.action)
            .into_data()
            .iter::<f32>()
            .collect();
        assert!(q.iter().all(|q| q.abs() < 0.1), "{q:?}");
    }

    #[test]
    fn the_action_gradient_matches_finite_differences() {
        let config = tiny_config("ddpg");
        let device = training_device(Backend::Flex);
        let mut rng = Rng::new(21);
        let actor = new_policy(&config, &device, &mut rng);
        // A critic with its usual output layer (not the small one), for a slope to measure.
        let critic = initialize(
            CriticNetwork::new(&NetworkSpec::critic(&config), &device),
            &mut rng,
        );
        let batch = tiny_batch(&config, 1, 1.0, 22);
        let (scans, state) = (batch.scans.clone(), batch.state.clone());
        let d = policy_diagnostics(&actor, &critic, scans.clone(), state.clone());
        let q = |action: Vec<f32>| {
            let n = action.len();
            let action = Tensor::<2>::from_data(TensorData::new(action, [1, n]), &device);
            critic
                .valid()
                .forward(scans.clone(), state.clone(), action)
                .into_scalar::<f32>()
        };
        let mu: Vec<f32> = actor
            .valid()
            .forward(scans.clone(), state.clone())
            .into_data()
            .iter::<f32>()
            .collect();
        let h = 1e-2;
        let slope: Vec<f32> = (0..mu.len())
            .map(|i| {
                let (mut up, mut down) = (mu.clone(), mu.clone());
                up[i] += h;
                down[i] -= h;
                (q(up) - q(down)) / (2.0 * h)
            })
            .collect();
        let norm = slope.iter().map(|g| g * g).sum::<f32>().sqrt();
        assert!(norm > 1e-2, "a slope to measure: {norm}");
        assert!(
            (d.action_gradient - norm).abs() <= 1e-2 * norm,
            "{} vs {norm}",
            d.action_gradient
        );
        let state_values: Vec<f32> = state.clone().into_data().iter::<f32>().collect();
        let goal = state_values[1..3].to_vec();
        let expected = q(goal) - q(mu.clone());
        assert!(
            (d.goal_advantage - expected).abs() <= 1e-5,
            "{} vs {expected}",
            d.goal_advantage
        );
        assert!((d.policy_value - q(mu)).abs() <= 1e-5);
    }

    #[test]
    fn the_pre_activation_penalty_pulls_a_saturated_policy_back() {
        // μ's output layer drawn in ±30, so that its tanh is flat on most of the batch, where
        // the critic's gradient no longer reaches through it; the penalty must pull μ back.
        let mut config = tiny_config("ddpg");
        config.ddpg.actor_learning_rate = 0.5;
        let device = training_device(Backend::Flex);
        let batch = tiny_batch(&config, 16, 1.0, 31);
        let saturation_after = |weight: f64| {
            let mut rng = Rng::new(30);
            let mut actor =
                new_policy(&config, &device, &mut rng).with_small_output(&mut rng, 30.0);
            let critic = new_critic(&config, &device, &mut rng);
            let saturation = |actor: &PolicyNetwork| {
                policy_diagnostics(actor, &critic, batch.scans.clone(), batch.state.clone())
                    .saturation
            };
            let before = saturation(&actor);
            let mut optimizer = adam(config.ddpg.actor_learning_rate, &config);
            for _ in 0..200 {
                actor = actor_step(actor, &mut optimizer, &critic, &batch, weight);
            }
            (before, saturation(&actor))
        };
        let (before, without) = saturation_after(0.0);
        let (_, with) = saturation_after(1e-3);
        assert!(before >= 0.5, "saturated to begin with: {before}");
        assert!(
            without >= before - 0.1,
            "the critic alone: {before} → {without}"
        );
        assert!(
            with <= 0.1,
            "the penalty pulls μ off the flat tanh: {before} → {with}"
        );
    }

    #[test]
    fn zero_importance_weights_leave_the_critic_unchanged() {
        let config = tiny_config("ddpg");
        let device = training_device(Backend::Flex);
        let mut rng = Rng::new(5);
        let critic = new_critic(&config, &device, &mut rng);
        let before = flatten(&critic.valid());
        let batch = tiny_batch(&config, 16, 0.0, 6);
        let y = batch.reward.clone();
        let (critic, step) = critic_step(
            critic,
            &mut adam(config.ddpg.critic_learning_rate, &config),
            &batch,
            y,
        );
        assert_eq!(step.loss, 0.0);
        assert_eq!(flatten(&critic.valid()), before);
        // and weight 1 moves it.
        let batch = tiny_batch(&config, 16, 1.0, 6);
        let (critic, _) = critic_step(
            critic,
            &mut adam(config.ddpg.critic_learning_rate, &config),
            &batch,
            batch.reward.clone(),
        );
        assert_ne!(flatten(&critic.valid()), before);
    }

    #[test]
    fn the_loss_weighs_each_squared_error_by_its_importance_weight() {
        let config = tiny_config("ddpg");
        let device = training_device(Backend::Flex);
        let critic = new_critic(&config, &device, &mut Rng::new(7));
        let batch = tiny_batch(&config, 4, 0.5, 8);
        let q: Vec<f32> = critic
            .forward(
                batch.scans.clone(),
                batch.state.clone(),
                batch.action.clone(),
            )
            .into_data()
            .iter::<f32>()
            .collect();
        let y = [1.0f32, -2.0, 0.5, 3.0];
        let expected: f32 = q
            .iter()
            .zip(&y)
            .map(|(q, y)| 0.5 * (y - q) * (y - q))
            .sum::<f32>()
            / 4.0;
        let y = Tensor::<2>::from_data(TensorData::new(y.to_vec(), [4, 1]), &device);
        let (_, step) = critic_step(
            critic,
            &mut adam(config.ddpg.critic_learning_rate, &config),
            &batch,
            y,
        );
        assert!(
            (step.loss - expected).abs() < 1e-5,
            "{} vs {expected}",
            step.loss
        );
    }

    fn values(x: Tensor<2>) -> Vec<f32> {
        x.into_data().iter::<f32>().collect()
    }

    #[test]
    fn smoothing_noise_is_clipped_and_the_action_projected() {
        let a = smoothed_target_action(
            t(&[0.1, 0.2, 0.5, 0.0, 0.9, 0.9], 3),
            t(&[0.3, -2.0, 0.1, 0.1, 0.5, 0.5], 3),
            0.5,
        );
        let v = values(a);
        // Row 1: (0.1 + 0.3, 0.2 − 0.5): the −2 is clipped to −0.5.
        assert!(
            (v[0] - 0.4).abs() < 1e-6 && (v[1] + 0.3).abs() < 1e-6,
            "{v:?}"
        );
        // Row 2: (0.6, 0.1), inside the disc: unchanged.
        assert!(
            (v[2] - 0.6).abs() < 1e-6 && (v[3] - 0.1).abs() < 1e-6,
            "{v:?}"
        );
        // Row 3: (1.4, 1.4) → clamped to (1, 1) → onto the unit disc (1/√2, 1/√2).
        let s = std::f32::consts::FRAC_1_SQRT_2;
        assert!((v[4] - s).abs() < 1e-5 && (v[5] - s).abs() < 1e-5, "{v:?}");
    }
}
