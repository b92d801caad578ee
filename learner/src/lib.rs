//! throng-learner: trains the run's algorithm on batches from the replay server and publishes
//! its weights.
//!
//! - [`algo`]: DQN, DDPG and TD3, each behind one [`algo::Algorithm`], each update read as its
//!   paper's pseudocode.
//! - [`train`]: what drives them: the [`Learner`] (updates, priorities, weights, checkpoints,
//!   metrics, plots, evaluation), the sampling thread ([`train::sampling`]), checkpoints and
//!   metrics.
//! - [`cpu`]: what they compute with: the training device and its compute threads, Adam fused
//!   with gradient clipping, and losses over a batch computed on its pieces at once.
//! - [`batch`]: a sampled batch on the host and on the device; [`bench`]: `learner bench`.
#![deny(missing_docs)]

pub mod algo;
pub mod batch;
pub mod bench;
pub mod cpu;
pub mod train;

pub use train::learner::Learner;
