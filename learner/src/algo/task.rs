//! The task as the learner sees it: the one file of the learner that knows the reward and reads
//! the state (through its layout, `throng_shared::wire::state`).

use burn::prelude::*;

use throng_shared::config::Config;
use throng_shared::wire::state as layout;

/// The most a return from a state can pay (`ablation.return_cap`), from the distance d left to the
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
    /// The state's goal distance is over the laser's range.
    max_range: f64,
}

impl ReturnCap {
    /// The cap of `config`'s reward, if `ablation.return_cap` asks for one.
    pub fn new(config: &Config) -> Option<Self> {
        config.ablation.return_cap.then(|| Self::of(config))
    }

    /// The cap of `config`'s reward, whether or not `ablation.return_cap` asks for it.
    pub fn of(config: &Config) -> Self {
        Self {
            arrival: config.reward.arrival.max(0.0),
            progress: config.reward.progress,
            gamma: config.gamma(),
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
        let distance = next_state.narrow(1, layout::GOAL_DISTANCE, 1);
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

/// The goal bearing (cos, sin) of each state of `state` `[B, STATE_DIM]`, `[B, 2]`.
pub fn goal_bearing(state: Tensor<2>) -> Tensor<2> {
    state.narrow(1, layout::GOAL_BEARING, 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::tests::tiny_config;
    use crate::cpu::training_device;
    use throng_shared::config::Backend;
    use throng_shared::wire::STATE_DIM;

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
        config.ablation.return_cap = false;
        assert_eq!(ReturnCap::new(&config), None);
    }
}
