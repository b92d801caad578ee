//! Deep deterministic policy gradient (Lillicrap et al. 2015; the thesis's Algorithm 3).
//!
//! One update, in the algorithm's order:
//! 1. a minibatch of transitions (s, a, R, γ^k, s') from the replay;
//! 2. the critic's target y = R + γ^k · Q'(s', μ'(s')), from the target networks;
//! 3. a critic step on the importance-weighted squared error of y − Q(s, a);
//! 4. an actor step along ∇_θ Q(s, μ_θ(s)), i.e. on the loss −mean Q(s, μ(s));
//! 5. soft target updates θ' ← τθ + (1 − τ)θ' for both networks.
//!
//! μ's output is already the action the robot executes (`project_actions`, the projection
//! the actors apply to μ(s) + noise before they store a transition), so the critic is trained
//! on, and the actor climbs, only actions the robot can perform.
//!
//! Where this differs from the paper:
//! 1. n-step returns and prioritized replay (Ape-X DPG; the actors send no initial priorities:
//!    they hold no critic, so new transitions take the replay's maximum).
//! 2. Exploration noise (Gaussian or Ornstein–Uhlenbeck, `ddpg.noise`) is added on the actors.
//! 3. No L2 weight decay on the critic; gradients clipped by their global norm instead.
//! 4. The actor's loss adds a small penalty on μ's values before its tanh
//!    (`ddpg.pre_activation_weight`), so that the tanh cannot saturate (see [`actor_step`]).
//! 5. Q'(s', μ'(s')) is capped at the most a return from s' can pay ([`ReturnCap`]), so that the
//!    single critic's overestimation cannot feed on itself.
//! 6. Where `ddpg.target_smoothing` asks for it, μ'(s') is smoothed as TD3 smooths it
//!    ([`TargetSmoothing`]): TD3's other pieces (twin critics, delayed updates) left out.
//!
//! The critic and actor steps are shared with TD3 (`td3.rs`).

use burn::prelude::*;

use crate::batch::DeviceBatch;
use crate::checkpoint::{CheckpointError, CheckpointReader, CheckpointWriter};
use crate::dqn::UpdateOutput;
use crate::optim::{Adam, gradients_by_parts, map_parts, soft_update};
use crate::td3::TargetSmoothing;
use throng_networks::network::{CriticNetwork, NetworkSpec, PolicyNetwork, initialize};
use throng_shared::config::{Config, DdpgConfig};
use throng_shared::seed::Rng;

/// A freshly initialised μ, its output layer drawn in ±`ddpg.output_init`.
pub fn new_policy(config: &Config, device: &Device, rng: &mut Rng) -> PolicyNetwork {
    initialize(
        PolicyNetwork::new(&NetworkSpec::policy(config), device),
        rng,
    )
    .with_small_output(rng, config.ddpg.output_init)
}

/// A freshly initialised critic, its output layer drawn in ±`ddpg.output_init`.
pub fn new_critic(config: &Config, device: &Device, rng: &mut Rng) -> CriticNetwork {
    initialize(
        CriticNetwork::new(&NetworkSpec::critic(config), device),
        rng,
    )
    .with_small_output(rng, config.ddpg.output_init)
}

/// The most a return from a state can pay (`ddpg.return_cap`), from the distance d left to the
/// waypoint alone. The robot covers at most v = max_speed · step_time per control step, so it
/// cannot arrive before step K = ⌈(d − tol) / v⌉ − 1 (counted from 0: the arrival step's reward
/// holds the bonus), and its progress, p per metre, is worth the most when it comes first:
/// Σ_{t<⌈d/v⌉} γ^t p v, and never more than p d (the discounted progress telescopes,
/// Σ γ^t p (d_t − d_{t+1}) ≤ p d_0). Every other term (time, discomfort, collisions) is a cost, as
/// the config checks. So no return pays more than
///
/// ```text
/// min(p d, p v (1 − γ^⌈d/v⌉) / (1 − γ)) + γ^K · arrival,
/// ```
///
/// and a target above it is an overestimate by construction. The discounting matters: at the
/// start of a hallway episode (d ≈ 15 m, γ 0.99, v 0.3 m) the bound is about 21 where p d +
/// arrival is 30, and where a critic sits on the bound, an n-step toward the waypoint is worth
/// (1 − γ^n) · 21 ≈ 0.6 more than waiting (n = 3), where under p d + arrival it was worth p v n
/// (1 − γ^n) ≈ 0.03: next to nothing, so that waiting looked as good as driving.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnCap {
    arrival: f64,
    progress: f64,
    gamma: f64,
    /// The farthest the robot gets in one control step, m.
    step: f64,
    goal_tolerance: f64,
    /// The state's first entry is the distance over the laser's range.
    max_range: f64,
}

impl ReturnCap {
    /// The cap of `config`'s reward, if `ddpg.return_cap` asks for one.
    pub fn new(config: &Config) -> Option<Self> {
        config.ddpg.return_cap.then(|| Self::of(config))
    }

    /// The cap of `config`'s reward, whether or not `ddpg.return_cap` asks for it.
    pub fn of(config: &Config) -> Self {
        Self {
            arrival: config.reward.arrival.max(0.0),
            progress: config.reward.progress,
            gamma: config.ddpg.gamma,
            step: config.robot.max_speed * config.episode.step_time,
            goal_tolerance: config.episode.goal_tolerance,
            max_range: config.laser.max_range,
        }
    }

    /// The most a return from a state at `distance` (m) from the waypoint can pay.
    pub fn at(&self, distance: f64) -> f64 {
        let d = distance.max(0.0);
        let steps = (d / self.step).ceil();
        let discounted_steps = if self.gamma < 1.0 {
            (1.0 - self.gamma.powf(steps)) / (1.0 - self.gamma)
        } else {
            steps
        };
        let progress = (self.progress * d).min(self.progress * self.step * discounted_steps);
        // Less a hair, so that rounding cannot put the first arrival a step too late.
        let first_arrival = (((d - self.goal_tolerance) / self.step - 1e-9).ceil() - 1.0).max(0.0);
        progress + self.gamma.powf(first_arrival) * self.arrival
    }

    /// `next_q` `[B, 1]`, each row capped at the most a return from that row of `next_state`
    /// `[B, STATE_DIM]` can pay.
    pub fn apply(&self, next_q: Tensor<2>, next_state: Tensor<2>) -> Tensor<2> {
        let distance = next_state.narrow(1, 0, 1);
        let device = distance.device();
        let caps: Vec<f32> = distance
            .into_data()
            .iter::<f32>()
            .map(|feature| self.at(f64::from(feature) * self.max_range) as f32)
            .collect();
        let rows = caps.len();
        next_q.min_pair(Tensor::from_data(TensorData::new(caps, [rows, 1]), &device))
    }
}

/// `next_q` capped by `cap`, if there is one.
pub fn capped(cap: Option<ReturnCap>, next_q: Tensor<2>, next_state: Tensor<2>) -> Tensor<2> {
    match cap {
        Some(cap) => cap.apply(next_q, next_state),
        None => next_q,
    }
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

/// The critic's optimiser.
pub fn critic_adam(config: &DdpgConfig) -> Adam {
    Adam::new(config.critic_learning_rate, config.grad_clip_norm)
}

/// The actor's optimiser.
pub fn actor_adam(config: &DdpgConfig) -> Adam {
    Adam::new(config.actor_learning_rate, config.grad_clip_norm)
}

/// The DDPG agent.
pub struct Ddpg {
    config: DdpgConfig,
    actor: PolicyNetwork,
    critic: CriticNetwork,
    actor_target: PolicyNetwork,
    critic_target: CriticNetwork,
    actor_optimizer: Adam,
    critic_optimizer: Adam,
    return_cap: Option<ReturnCap>,
    smoothing: Option<TargetSmoothing>,
    updates: u64,
}

impl Ddpg {
    /// A fresh agent on `device` (autodiff), targets equal to the networks.
    pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Self {
        let actor = new_policy(config, device, rng);
        let critic = new_critic(config, device, rng);
        Self {
            config: config.ddpg.clone(),
            actor_target: actor.valid(),
            critic_target: critic.valid(),
            actor,
            critic,
            actor_optimizer: actor_adam(&config.ddpg),
            critic_optimizer: critic_adam(&config.ddpg),
            return_cap: ReturnCap::new(config),
            smoothing: config
                .ddpg
                .target_smoothing
                .then(|| TargetSmoothing::new(config)),
            updates: 0,
        }
    }

    /// Updates performed.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// One update on `batch` (see the module docs). The loss reported is the critic's.
    pub fn update(&mut self, batch: &DeviceBatch) -> UpdateOutput {
        let c = &self.config;
        // 2. y = R + γ^k Q'(s', μ'(s')), μ'(s') smoothed if asked and Q' capped, on the
        // batch's pieces at once.
        let noise = self.smoothing.as_mut().map(|s| s.draw(&batch.action));
        let (actor_target, critic_target) = (&self.actor_target, &self.critic_target);
        let return_cap = self.return_cap;
        let y = map_parts(batch, |piece, start| {
            let next_action =
                actor_target.forward(piece.next_scans.clone(), piece.next_state.clone());
            let next_action = match &noise {
                Some(noise) => noise.smooth(next_action, start),
                None => next_action,
            };
            let next_q = critic_target.forward(
                piece.next_scans.clone(),
                piece.next_state.clone(),
                next_action,
            );
            let next_q = capped(return_cap, next_q, piece.next_state.clone());
            piece.reward.clone() + piece.discount.clone() * next_q
        });

        // 3. Critic step.
        let (critic, step) = critic_step(self.critic.clone(), &mut self.critic_optimizer, batch, y);
        self.critic = critic;

        // 4. Actor step.
        self.actor = actor_step(
            self.actor.clone(),
            &mut self.actor_optimizer,
            &self.critic,
            batch,
            self.config.pre_activation_weight,
        );

        // 5. Soft target updates.
        (self.actor_target, self.critic_target) = rayon::join(
            || soft_update(self.actor_target.clone(), &self.actor.valid(), c.tau),
            || soft_update(self.critic_target.clone(), &self.critic.valid(), c.tau),
        );
        self.updates += 1;
        step
    }

    /// The network the actors act with (a plain copy of μ).
    pub fn acting_network(&self) -> PolicyNetwork {
        self.actor.valid()
    }

    /// Mean Q(s, μ(s)) over the given states.
    pub fn mean_q_of_policy(&self, scans: Tensor<3>, state: Tensor<2>) -> f32 {
        mean_q_of_policy(&self.actor, &self.critic, scans, state)
    }

    /// μ against the critic on the given states.
    pub fn policy_diagnostics(&self, scans: Tensor<3>, state: Tensor<2>) -> PolicyDiagnostics {
        policy_diagnostics(&self.actor, &self.critic, scans, state)
    }

    /// Writes the agent's parts into a checkpoint.
    pub fn save(&self, w: &mut CheckpointWriter) -> Result<(), CheckpointError> {
        w.module("actor.bpk", &self.actor)?;
        w.module("critic.bpk", &self.critic)?;
        w.module("actor_target.bpk", &self.actor_target)?;
        w.module("critic_target.bpk", &self.critic_target)?;
        w.optimizer("actor_adam.state", &self.actor_optimizer)?;
        w.optimizer("critic_adam.state", &self.critic_optimizer)?;
        match &self.smoothing {
            Some(smoothing) => smoothing.save(w),
            None => Ok(()),
        }
    }

    /// Restores the agent's parts from a checkpoint taken after `updates` updates.
    pub fn load(&mut self, r: &CheckpointReader, updates: u64) -> Result<(), CheckpointError> {
        self.actor = r.module("actor.bpk", self.actor.clone())?;
        self.critic = r.module("critic.bpk", self.critic.clone())?;
        self.actor_target = r.module("actor_target.bpk", self.actor_target.clone())?;
        self.critic_target = r.module("critic_target.bpk", self.critic_target.clone())?;
        r.optimizer("actor_adam.state", &mut self.actor_optimizer, &self.actor)?;
        r.optimizer(
            "critic_adam.state",
            &mut self.critic_optimizer,
            &self.critic,
        )?;
        if let Some(smoothing) = &mut self.smoothing {
            smoothing.load(r)?;
        }
        self.updates = updates;
        Ok(())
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

/// How μ stands against its critic on a set of states: whether the critic would rather drive
/// straight at the goal, and how steep the critic is where μ acts. A policy that stalls while
/// the critic ranks the goal higher (a positive advantage) and the gradient has vanished is
/// stuck in the actor step, not misled by the critic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyDiagnostics {
    /// Mean Q(s, a_goal) − Q(s, μ(s)), a_goal full speed straight at the goal (the state's
    /// goal bearing).
    pub goal_advantage: f32,
    /// Mean ‖∂Q(s, a)/∂a‖ at a = μ(s).
    pub action_gradient: f32,
    /// Mean Q(s, μ(s)).
    pub policy_value: f32,
    /// Share of μ's output components whose tanh is saturated (|tanh z| > 0.99, where its slope
    /// is under 0.02).
    pub saturation: f32,
}

/// |z| beyond which tanh z is saturated: |tanh z| > 0.99.
const SATURATED: f32 = 2.647;

/// [`PolicyDiagnostics`] of `actor` against `critic` on `scans`/`state`.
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
    // The goal bearing (cos, sin) is the state's second and third entry; a turn rate, if μ has
    // one, is 0.
    let bearing = state.clone().inner().narrow(1, 1, 2);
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
    use crate::batch::HostBatch;
    use crate::optim::training_device;
    use throng_networks::weights::flatten;
    use throng_shared::config::Backend;
    use throng_shared::wire::{NO_ACTION_INDEX, STATE_DIM, SampledTransition, Transition};

    /// A tiny continuous-action configuration (90 beams, 4/6 channels, 16 hidden).
    pub(crate) fn tiny_config(algorithm: &str) -> Config {
        Config::from_toml(
            &format!(
                "[run]\nalgorithm = \"{algorithm}\"\n[laser]\nfov_deg = 90.0\n[network]\nconv_channels = [4, 6]\nconv_kernels = [5, 3]\nconv_strides = [2, 2]\nhidden = [16]\n"
            ),
            "test",
        )
        .unwrap()
    }

    /// A batch of `n` seeded transitions with importance weight `weight`.
    pub(crate) fn tiny_batch(config: &Config, n: usize, weight: f32, seed: u64) -> DeviceBatch {
        let mut rng = Rng::new(seed);
        let beams = config.laser.beams();
        let items: Vec<SampledTransition> = (0..n)
            .map(|i| {
                let mut t = Transition::ZERO;
                for obs in [&mut t.obs, &mut t.next_obs] {
                    for frame in &mut obs.scans {
                        for r in &mut frame[..beams] {
                            *r = rng.below(10_001) as u16;
                        }
                    }
                    for s in &mut obs.state {
                        *s = rng.range(-1.0, 1.0) as f32;
                    }
                }
                t.action_index = NO_ACTION_INDEX;
                t.action[0] = rng.range(-0.7, 0.7) as f32;
                t.action[1] = rng.range(-0.7, 0.7) as f32;
                t.reward = rng.range(-1.0, 1.0) as f32;
                t.discount = 0.97;
                SampledTransition {
                    key: i as u64,
                    weight,
                    reserved: 0,
                    transition: t,
                }
            })
            .collect();
        let mut host = HostBatch::new(config);
        host.fill(&items);
        host.to_device(&training_device(Backend::Flex))
    }

    #[test]
    fn the_return_cap_holds_a_target_to_what_the_distance_left_can_pay() {
        let mut config = tiny_config("ddpg");
        let device = training_device(Backend::Flex);
        let cap = ReturnCap::new(&config).expect("on by default");
        // γ 0.99, 0.3 m per step (1.2 m/s for 0.25 s), arrival 15 within 0.3 m, progress 1 per m.
        // 5 m: progress over ⌈5 / 0.3⌉ = 17 steps, 30 (1 − 0.99^17) = 4.713 (under 5 m's 5), the
        // arrival at step 15 at the earliest, 15 · 0.99^15 = 12.900. 16 m: 30 (1 − 0.99^54) =
        // 12.565, 15 · 0.99^52 = 8.895. 0.31 m: the whole 0.31, the arrival in the first step.
        // 0.9 m: 0.3 (1 + 0.99 + 0.99²) = 0.891, the arrival in the second step, 15 · 0.99 =
        // 14.85, though (0.9 − 0.3) / 0.3 rounds to 2.0000000000000004.
        for (distance, expected) in [
            (5.0, 17.6126),
            (16.0, 21.4595),
            (0.31, 15.31),
            (0.9, 15.741),
            (0.0, 15.0),
        ] {
            let at = cap.at(distance);
            assert!(
                (at - expected).abs() < 1e-4,
                "{distance} m: {at}, not {expected}"
            );
        }
        // On a batch, from the distance feature (over the 10 m range): capped rows and not.
        let mut state = vec![0.0_f32; 2 * STATE_DIM];
        (state[0], state[STATE_DIM]) = (0.5, 1.6);
        let state = Tensor::<2>::from_data(TensorData::new(state, [2, STATE_DIM]), &device);
        let next_q = Tensor::<2>::from_data(TensorData::new(vec![25.0_f32, 10.0], [2, 1]), &device);
        let values: Vec<f32> = cap.apply(next_q, state).into_data().iter::<f32>().collect();
        assert!(
            (values[0] - 17.6126).abs() < 1e-4 && values[1] == 10.0,
            "{values:?}"
        );
        config.ddpg.return_cap = false;
        assert_eq!(ReturnCap::new(&config), None);
    }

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
                let target = if config.ddpg.return_cap {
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

    /// A DDPG agent (initialised from `seed`) whose target critic varies strongly with its
    /// inputs (output layer drawn in ±500), a batch of 32 (seed + 1), the priorities its next
    /// update must report when the target action is `target_action(μ'(s'))`, and how many targets
    /// lie above the cap ([`expected_priorities`]).
    fn steep_target_case(
        config: &Config,
        seed: u64,
        target_action: impl FnOnce(Tensor<2>) -> Tensor<2>,
    ) -> (Ddpg, DeviceBatch, Vec<f32>, usize) {
        let device = training_device(Backend::Flex);
        let batch = tiny_batch(config, 32, 1.0, seed + 1);
        let mut agent = Ddpg::new(config, &device, &mut Rng::new(seed));
        agent.critic_target = agent
            .critic_target
            .clone()
            .with_small_output(&mut Rng::new(seed + 2), 500.0);
        let next_action = agent
            .actor_target
            .forward(batch.next_scans.clone(), batch.next_state.clone());
        let next_q = agent.critic_target.forward(
            batch.next_scans.clone(),
            batch.next_state.clone(),
            target_action(next_action),
        );
        let q = agent.critic.forward(
            batch.scans.clone(),
            batch.state.clone(),
            batch.action.clone(),
        );
        let (expected, above) = expected_priorities(config, &batch, &[next_q], q);
        (agent, batch, expected, above)
    }

    #[test]
    fn the_update_caps_the_target_critic_at_what_a_return_can_pay() {
        // A target critic far above any return (its output layer drawn in ±500): with the cap,
        // the priorities are those of the capped target; without it, of the raw one.
        for return_cap in [true, false] {
            let mut config = tiny_config("ddpg");
            config.ddpg.return_cap = return_cap;
            let (mut agent, batch, expected, above) = steep_target_case(&config, 41, |a| a);
            assert_close(&agent.update(&batch).td_abs, &expected);
            assert!(above > 0, "no target above the cap");
        }
    }

    #[test]
    fn the_update_smooths_the_target_action_only_when_asked() {
        // A target critic that varies strongly with the action (output layer in ±500), no cap:
        // the priorities are those of y = R + γ^k Q'(s', ã), ã μ'(s') smoothed by the noise
        // the run seed's generator draws first, or μ'(s') itself with smoothing off.
        let mut priorities = Vec::new();
        for target_smoothing in [false, true] {
            let mut config = tiny_config("ddpg");
            config.ddpg.return_cap = false;
            config.ddpg.target_smoothing = target_smoothing;
            let (mut agent, batch, expected, _) = steep_target_case(&config, 61, |a| {
                if target_smoothing {
                    TargetSmoothing::new(&config).draw(&a).smooth(a, 0)
                } else {
                    a
                }
            });
            assert_close(&agent.update(&batch).td_abs, &expected);
            priorities.push(expected);
        }
        let moved = priorities[0]
            .iter()
            .zip(&priorities[1])
            .filter(|(a, b)| (*a - *b).abs() > 1e-2)
            .count();
        assert!(moved > 16, "smoothing moved only {moved} of 32 targets");
    }

    #[test]
    fn a_smoothing_agent_resumed_from_a_checkpoint_updates_as_the_original() {
        // The smoothing generator is part of the checkpoint: after a save and a load into a
        // fresh agent (another initial seed), the next update reports the same priorities.
        let device = training_device(Backend::Flex);
        let mut config = tiny_config("ddpg");
        config.ddpg.target_smoothing = true;
        let batch = tiny_batch(&config, 16, 1.0, 72);
        let mut agent = Ddpg::new(&config, &device, &mut Rng::new(71));
        agent.update(&batch);
        let root = std::env::temp_dir().join(format!("throng-ddpg-smooth-{}", std::process::id()));
        let mut w = CheckpointWriter::create(&root, agent.updates()).unwrap();
        agent.save(&mut w).unwrap();
        let dir = w.finish().unwrap();
        let mut resumed = Ddpg::new(&config, &device, &mut Rng::new(99));
        resumed
            .load(&CheckpointReader::open(&dir).unwrap(), agent.updates())
            .unwrap();
        let _ = std::fs::remove_dir_all(&root);
        assert_eq!(
            resumed.update(&batch).td_abs,
            agent.update(&batch).td_abs,
            "the resumed agent drew other noise or holds other networks"
        );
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
    fn an_update_fits_the_critic_and_raises_the_policys_q() {
        let config = tiny_config("ddpg");
        let device = training_device(Backend::Flex);
        let mut agent = Ddpg::new(&config, &device, &mut Rng::new(3));
        let batch = tiny_batch(&config, 32, 1.0, 4);
        let first = agent.update(&batch);
        let q_before = agent.mean_q_of_policy(batch.scans.clone(), batch.state.clone());
        let mut last = first.clone();
        for _ in 0..60 {
            last = agent.update(&batch);
        }
        assert!(last.loss < first.loss, "{} → {}", first.loss, last.loss);
        let q_after = agent.mean_q_of_policy(batch.scans.clone(), batch.state.clone());
        // The actor climbs the critic (the critic moves too, but toward the same rewards).
        assert!(q_after > q_before - 1e-3, "{q_before} → {q_after}");
        assert_eq!(agent.updates(), 61);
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
            let mut optimizer = actor_adam(&config.ddpg);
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
        let (critic, step) = critic_step(critic, &mut critic_adam(&config.ddpg), &batch, y);
        assert_eq!(step.loss, 0.0);
        assert_eq!(flatten(&critic.valid()), before);
        // and weight 1 moves it.
        let batch = tiny_batch(&config, 16, 1.0, 6);
        let (critic, _) = critic_step(
            critic,
            &mut critic_adam(&config.ddpg),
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
        let (_, step) = critic_step(critic, &mut critic_adam(&config.ddpg), &batch, y);
        assert!(
            (step.loss - expected).abs() < 1e-5,
            "{} vs {expected}",
            step.loss
        );
    }
}
