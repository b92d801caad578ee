//! The processes of a training run that live in this crate: the [`actor`] (explores, sends
//! n-step transitions, pulls weights) and the greedy [`evaluator`] of the learner's weights.

pub mod actor;
pub mod evaluator;
pub mod exploration;
pub mod nstep;
pub mod sender;
