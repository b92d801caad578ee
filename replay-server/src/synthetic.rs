//! Synthetic actor streams for tests and benchmarks: n-step transitions (n = 3) whose
//! consecutive observations share scans exactly as an environment's do, with scan ids unique
//! per stream and step.

use throng_shared::seed::{Rng, mix64};
use throng_shared::wire::{
    ACTION_DIM, FRAMES, MAX_BEAMS, NO_PRIORITY, Observation, STATE_DIM, Transition,
};

/// Distinct scan contents cycled through (the content does not matter, the sharing does).
const DISTINCT: usize = 64;

/// One environment's stream of transitions.
pub struct SyntheticStream {
    scans: Vec<[u16; MAX_BEAMS]>,
    step: u64,
    seed: u64,
}

impl SyntheticStream {
    /// Stream `seed` with `beams` beams per scan (ranges up to 10 m).
    pub fn new(seed: u64, beams: usize) -> Self {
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

    /// The next 3-step transition (its reward is its step number).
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
        self.write_obs(step + 3, &mut t.next_obs);
        t.action = [0.0; ACTION_DIM];
        t.action_index = (step % 18) as u32;
        t.reward = step as f32;
        t.discount = 0.97;
        t.priority = if step.is_multiple_of(2) {
            0.5
        } else {
            NO_PRIORITY
        };
        t.steps = 3;
    }
}
