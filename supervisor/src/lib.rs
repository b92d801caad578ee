//! throng-supervisor: the process that runs a training run's processes.
//!
//! [`supervisor::run`] starts the replay server, the learner and the actors as [`Process`]es
//! (and, for actors on other hosts, the bridge of `throng-bridge` as `supervisor link`), shows
//! the run's [`Status`], restarts what crashes and stops everything in order; [`cli`] is its
//! command line.
#![deny(missing_docs)]

pub mod cli;
pub mod process;
pub mod status;
pub mod supervisor;

pub use process::Process;
pub use status::Status;
