//! Validation of incoming transitions: anything that could poison training is rejected and
//! counted by reason, never stored.

use throng_shared::config::{Algorithm, Config};
use throng_shared::wire::{
    LAYOUT_VERSION, MAX_PRIORITY, NO_ACTION_INDEX, NO_PRIORITY, RejectReason,
    TRANSITIONS_PER_BATCH, Transition, TransitionBatch,
};

/// The rules a transition of this run must follow.
#[derive(Debug, Clone)]
pub struct Validator {
    beams: usize,
    max_range_mm: u16,
    algorithm: Algorithm,
    discrete_actions: u32,
    action_dim: usize,
    n_step: u32,
    gamma: f64,
    max_actors: u32,
}

impl Validator {
    /// The rules of `config`.
    pub fn new(config: &Config) -> Self {
        Self {
            beams: config.laser.beams(),
            // The laser rounds to the nearest millimetre.
            max_range_mm: (config.laser.max_range * 1000.0).round() as u16,
            algorithm: config.run.algorithm,
            discrete_actions: config.discrete_actions() as u32,
            action_dim: config.continuous_action_dim(),
            n_step: config.n_step() as u32,
            gamma: config.gamma(),
            max_actors: config.services.max_actors as u32,
        }
    }

    /// Whether the batch itself can be read: the right layout, a sane length and actor id.
    pub fn check_batch(&self, batch: &TransitionBatch) -> Result<(), RejectReason> {
        if batch.layout_version != LAYOUT_VERSION {
            return Err(RejectReason::LayoutVersion);
        }
        if batch.len as usize > TRANSITIONS_PER_BATCH || batch.actor_id >= self.max_actors {
            return Err(RejectReason::MalformedBatch);
        }
        Ok(())
    }

    /// Whether `t` may be stored.
    pub fn check(&self, t: &Transition) -> Result<(), RejectReason> {
        // The scans first: they begin the transition, so reading it front to back lets the
        // CPU stream the whole of it in.
        if range_excess(t, self.beams, self.max_range_mm) != 0 {
            return Err(RejectReason::RangeOutOfBounds);
        }
        let floats = t
            .obs
            .state
            .iter()
            .chain(&t.next_obs.state)
            .chain(&t.action)
            .chain([&t.reward, &t.discount, &t.priority]);
        for v in floats {
            if !v.is_finite() {
                return Err(RejectReason::NonFinite);
            }
        }
        let in_space = match self.algorithm {
            Algorithm::Dqn => t.action_index < self.discrete_actions,
            Algorithm::Ddpg | Algorithm::Td3 => {
                t.action_index == NO_ACTION_INDEX
                    && t.action[..self.action_dim]
                        .iter()
                        .all(|a| a.abs() <= 1.0 + 1e-6)
                    && t.action[self.action_dim..].iter().all(|&a| a == 0.0)
            }
        };
        if !in_space {
            return Err(RejectReason::ActionOutOfSpace);
        }
        if t.steps == 0 || t.steps > self.n_step || !self.discount_fits(t.discount, t.steps) {
            return Err(RejectReason::BadDiscount);
        }
        if t.priority != NO_PRIORITY && !(0.0..=MAX_PRIORITY).contains(&t.priority) {
            return Err(RejectReason::BadPriority);
        }
        Ok(())
    }
}

impl Validator {
    /// Whether `discount` is 0 (a terminal state) or γ^k for k = `steps` (to f32 rounding).
    fn discount_fits(&self, discount: f32, steps: u32) -> bool {
        let expected = self.gamma.powi(steps as i32);
        discount == 0.0 || (f64::from(discount) - expected).abs() <= 1e-5 * expected.max(1e-30)
    }
}

/// Non-zero when a range among the first `beams` of any frame of `t` exceeds `max`: an OR of
/// saturating differences, which the compiler turns into two SIMD operations per vector of
/// ranges, with AVX2 (16 ranges a vector) where the CPU has it and SSE2 (8) otherwise.
fn range_excess(t: &Transition, beams: usize, max: u16) -> u16 {
    #[inline(always)]
    fn portable(t: &Transition, beams: usize, max: u16) -> u16 {
        let mut excess = 0;
        for frames in [&t.obs.scans, &t.next_obs.scans] {
            for frame in frames {
                for &r in &frame[..beams] {
                    excess |= r.saturating_sub(max);
                }
            }
        }
        excess
    }
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        fn avx2(t: &Transition, beams: usize, max: u16) -> u16 {
            portable(t, beams, max)
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { avx2(t, beams, max) };
        }
    }
    portable(t, beams, max)
}
