//! throng-deploy: the supervisor that runs a training run's processes, and the scaling
//! experiment.
//!
//! [`supervisor::run`] starts the replay server, the learner and the actors as [`Process`]es,
//! shows the run's [`Status`], restarts what crashes and stops everything in order;
//! [`scaling`] runs one timed run per actor count and plots the rates.
#![deny(missing_docs)]

pub mod process;
pub mod results;
pub mod scaling;
pub mod signals;
pub mod status;
pub mod supervisor;

pub use process::Process;
pub use status::Status;
