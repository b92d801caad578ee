//! throng-learner: trains the agent on batches from the replay server and publishes weights.
//!
//! [`Dqn`], [`Ddpg`] and [`Td3`] each hold their networks, target networks and optimisers and perform
//! one update the way their paper's pseudocode reads; [`Agent`] is whichever of them the run
//! trains. The [`Pipeline`] fetches and prepares the next batch on a background thread; the
//! [`Learner`] loop updates, sends priorities, publishes weights, checkpoints
//! ([`checkpoint`]) and writes the metrics ([`metrics`]).
#![deny(missing_docs)]

pub mod agent;
pub mod batch;
pub mod bench;
pub mod checkpoint;
pub mod ddpg;
pub mod dqn;
pub mod learner_loop;
pub mod metrics;
pub mod optim;
pub mod pipeline;
pub mod plots;
pub mod td3;

pub use agent::Agent;
pub use ddpg::Ddpg;
pub use dqn::Dqn;
pub use learner_loop::Learner;
pub use pipeline::Pipeline;
pub use td3::Td3;
