//! n-step transitions, assembled on the actor so the replay stores them ready to learn from.
//!
//! After each step of an environment, the oldest pending step becomes a transition once n
//! rewards have followed it: (s_t, a_t, R_t = Σ_{i<n} γ^i r_{t+i}, γ^n, s_{t+n}). When the
//! episode ends, every pending step is flushed with the rewards it has (k < n of them); after a
//! terminal step (arrival, collision) the discount is 0, after a timeout it stays γ^k, since the
//! state after a timeout is not terminal and its value must still be bootstrapped.

use std::collections::VecDeque;
use throng_shared::wire::{ACTION_DIM, NO_PRIORITY, Observation, Transition};

/// One step taken, waiting for its n rewards.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    /// The observation the action was chosen in.
    pub obs: Observation,
    /// The command in units of the limits.
    pub action: [f32; ACTION_DIM],
    /// The discrete index, or `NO_ACTION_INDEX`.
    pub action_index: u32,
    /// The reward that followed.
    pub reward: f64,
    /// The acting network's Q(s_t, a_t), for the initial priority (0 when unknown).
    pub q_taken: f32,
}

/// How an episode ended, as the n-step sums see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// Arrival or collision: nothing follows, no bootstrapping.
    Terminal,
    /// Time ran out: the last state is bootstrapped.
    Truncated,
}

/// The pending steps of one environment.
#[derive(Debug, Clone)]
pub struct NStepBuffer {
    n: usize,
    gamma: f64,
    pending: VecDeque<Step>,
}

impl NStepBuffer {
    /// A buffer for n-step returns with discount `gamma`.
    pub fn new(n: usize, gamma: f64) -> Self {
        Self {
            n,
            gamma,
            pending: VecDeque::with_capacity(n),
        }
    }

    /// Records `step`, after which the environment is in `next_obs` (the final observation if
    /// the episode ended), and hands every transition that is now complete to `emit`, oldest
    /// first, together with its Q(s_t, a_t).
    pub fn push(
        &mut self,
        step: Step,
        next_obs: &Observation,
        ending: Option<Ending>,
        mut emit: impl FnMut(Transition, f32),
    ) {
        self.pending.push_back(step);
        match ending {
            None => {
                if self.pending.len() == self.n {
                    emit(
                        self.front_transition(next_obs, None),
                        self.pending[0].q_taken,
                    );
                    self.pending.pop_front();
                }
            }
            Some(ending) => {
                while !self.pending.is_empty() {
                    emit(
                        self.front_transition(next_obs, Some(ending)),
                        self.pending[0].q_taken,
                    );
                    self.pending.pop_front();
                }
            }
        }
    }

    /// Hands every pending step to `emit` as a truncated transition (k < n rewards, bootstrapped
    /// from `next_obs`, the environment's current observation): what an actor that stops in
    /// the middle of an episode still owes the replay.
    pub fn truncate(&mut self, next_obs: &Observation, mut emit: impl FnMut(Transition, f32)) {
        while !self.pending.is_empty() {
            emit(
                self.front_transition(next_obs, Some(Ending::Truncated)),
                self.pending[0].q_taken,
            );
            self.pending.pop_front();
        }
    }

    /// Steps pending (fewer than n).
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// Whether nothing is pending.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// The transition of the oldest pending step over every reward pending.
    fn front_transition(&self, next_obs: &Observation, ending: Option<Ending>) -> Transition {
        let first = &self.pending[0];
        let mut ret = 0.0;
        let mut discount = 1.0;
        for step in &self.pending {
            ret += discount * step.reward;
            discount *= self.gamma;
        }
        if ending == Some(Ending::Terminal) {
            discount = 0.0;
        }
        Transition {
            obs: first.obs,
            next_obs: *next_obs,
            action: first.action,
            action_index: first.action_index,
            reward: ret as f32,
            discount: discount as f32,
            priority: NO_PRIORITY,
            steps: self.pending.len() as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::wire::{FRAMES, MAX_BEAMS, STATE_DIM};

    fn obs(tag: u16) -> Observation {
        Observation {
            scans: [[tag; MAX_BEAMS]; FRAMES],
            scan_ids: [u64::from(tag); FRAMES],
            state: [f32::from(tag); STATE_DIM],
        }
    }

    fn step(tag: u16, reward: f64) -> Step {
        Step {
            obs: obs(tag),
            action: [0.0; ACTION_DIM],
            action_index: u32::from(tag),
            reward,
            q_taken: 0.0,
        }
    }

    fn collect(
        buffer: &mut NStepBuffer,
        tag: u16,
        reward: f64,
        ending: Option<Ending>,
    ) -> Vec<Transition> {
        let mut out = Vec::new();
        buffer.push(step(tag, reward), &obs(tag + 1), ending, |t, _| out.push(t));
        out
    }

    #[test]
    fn three_step_returns_match_hand_computed_values() {
        let mut b = NStepBuffer::new(3, 0.9);
        assert!(collect(&mut b, 0, 1.0, None).is_empty());
        assert!(collect(&mut b, 1, 2.0, None).is_empty());
        let t = collect(&mut b, 2, 3.0, None);
        assert_eq!(t.len(), 1);
        // R = 1 + 0.9·2 + 0.81·3 = 5.23, bootstrapped with 0.9³ = 0.729 from s_3.
        assert!((t[0].reward - 5.23).abs() < 1e-5);
        assert!((t[0].discount - 0.729).abs() < 1e-6);
        assert_eq!(t[0].obs, obs(0));
        assert_eq!(t[0].next_obs, obs(3));
        assert_eq!(t[0].steps, 3);
        let t = collect(&mut b, 3, 4.0, None);
        // R = 2 + 0.9·3 + 0.81·4 = 7.94 from s_1.
        assert!((t[0].reward - 7.94).abs() < 1e-5);
        assert_eq!(t[0].action_index, 1);
    }

    #[test]
    fn a_terminal_step_flushes_everything_without_bootstrapping() {
        let mut b = NStepBuffer::new(3, 0.9);
        collect(&mut b, 0, 1.0, None);
        let t = collect(&mut b, 1, -25.0, Some(Ending::Terminal));
        assert_eq!(t.len(), 2);
        assert!((t[0].reward - (1.0 - 0.9 * 25.0)).abs() < 1e-4);
        assert!((t[1].reward + 25.0).abs() < 1e-6);
        assert!(t.iter().all(|t| t.discount == 0.0 && t.next_obs == obs(2)));
        assert_eq!((t[0].steps, t[1].steps), (2, 1));
        assert!(b.is_empty());
    }

    #[test]
    fn a_timeout_flushes_with_bootstrapping() {
        let mut b = NStepBuffer::new(3, 0.5);
        collect(&mut b, 0, 1.0, None);
        let t = collect(&mut b, 1, 1.0, Some(Ending::Truncated));
        assert!((t[0].discount - 0.25).abs() < 1e-7);
        assert!((t[1].discount - 0.5).abs() < 1e-7);
    }

    #[test]
    fn one_step_transitions_are_emitted_at_once() {
        let mut b = NStepBuffer::new(1, 0.99);
        let t = collect(&mut b, 0, 0.5, None);
        assert_eq!(t.len(), 1);
        assert!((t[0].discount - 0.99).abs() < 1e-7 && t[0].reward == 0.5);
    }
}
