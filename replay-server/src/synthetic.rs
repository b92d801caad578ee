//! Synthetic actor streams for tests and benchmarks: n-step transitions, as an actor under a
//! given config sends them (its beams, n and discount γⁿ, so the server's validator accepts
//! them), whose consecutive observations share scans exactly as an environment's do, with scan
//! ids unique per stream and step.

use throng_shared::config::{Algorithm, Config};
use throng_shared::seed::{Rng, mix64};
use throng_shared::wire::{
    ACTION_DIM, FRAMES, MAX_BEAMS, NO_ACTION_INDEX, NO_PRIORITY, Observation, STATE_DIM, Transition,
};

/// Distinct scan contents cycled through (the content does not matter, the sharing does).
const DISTINCT: usize = 64;

/// One environment's stream of transitions.
pub struct SyntheticStream {
    scans: Vec<[u16; MAX_BEAMS]>,
    step: u64,
    seed: u64,
    /// n of the n-step returns.
    steps: u32,
    /// γⁿ.
    discount: f32,
    /// The DQN action count; `None` for a continuous-action algorithm.
    discrete_actions: Option<u32>,
}

impl SyntheticStream {
    /// Stream `seed` of an actor under `config` (ranges up to 10 m).
    pub fn new(seed: u64, config: &Config) -> Self {
        let beams = config.laser.beams();
        let steps = config.n_step() as u32;
        let scans = (0..DISTINCT as u64)
            .map(|i| {
                let mut rng = Rng::new(mix64(seed ^ (i << 20)));
                let mut s = [0u16; MAX_BEAMS];
                for r in &mut s[..beams] {
                    *r = rng.below(10_001) as u16;
                }
                s
            })
            .collect();
        Self {
            scans,
            step: 0,
            seed,
            steps,
            discount: config.gamma().powi(steps as i32) as f32,
            discrete_actions: (config.run.algorithm == Algorithm::Dqn)
                .then(|| config.discrete_actions() as u32),
        }
    }

    /// Writes the observation whose newest frame is step `newest` into `obs`.
    fn write_obs(&self, newest: u64, obs: &mut Observation) {
        for f in 0..FRAMES {
            let step = (newest + f as u64).saturating_sub(FRAMES as u64 - 1);
            obs.scans[f] = self.scans[(step % DISTINCT as u64) as usize];
            obs.scan_ids[f] = mix64(self.seed.wrapping_mul(0x9e37_79b9) ^ step);
        }
        obs.state = [newest as f32 * 1e-3; STATE_DIM];
    }

    /// The next n-step transition (its reward is its step number).
    pub fn next_transition(&mut self) -> Transition {
        let mut t = Transition::ZERO;
        self.write_next(&mut t);
        t
    }

    /// [`SyntheticStream::next_transition`] written in place (as into a loaned sample).
    pub fn write_next(&mut self, t: &mut Transition) {
        let step = self.step;
        self.step += 1;
        self.write_obs(step, &mut t.obs);
        self.write_obs(step + u64::from(self.steps), &mut t.next_obs);
        t.action = [0.0; ACTION_DIM];
        t.action_index = match self.discrete_actions {
            Some(n) => (step % u64::from(n)) as u32,
            None => NO_ACTION_INDEX,
        };
        t.reward = step as f32;
        t.discount = self.discount;
        t.priority = if step.is_multiple_of(2) {
            0.5
        } else {
            NO_PRIORITY
        };
        t.steps = self.steps;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::Validator;

    /// The benches insert only what the validator accepts; a stream it rejects never fills a
    /// table (the ingest and replay benches once ran forever so).
    #[test]
    fn the_validator_accepts_every_synthetic_transition() {
        for text in [
            "",
            "[run]\nalgorithm = \"td3\"\n",
            "[dqn]\nn_step = 1\ngamma = 0.9\n",
        ] {
            let config = Config::from_toml(text, "t").unwrap();
            let validator = Validator::new(&config);
            let mut stream = SyntheticStream::new(7, &config);
            for _ in 0..100 {
                let t = stream.next_transition();
                assert!(
                    validator.check(&t).is_ok(),
                    "{text:?}: {:?}",
                    validator.check(&t)
                );
            }
        }
    }
}
