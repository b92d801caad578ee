//! What drives an algorithm: the [`Learner`](learner::Learner) (its asynchronous and lockstep
//! loops), the sampling thread that fetches and prepares the next batch, checkpoints, metrics
//! and plots.

pub mod checkpoint;
pub mod learner;
pub mod metrics;
pub mod plots;
pub mod sampling;
