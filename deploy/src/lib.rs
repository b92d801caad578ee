//! throng-deploy: the supervisor that runs a training run's processes, and the scaling
//! experiment.
//!
//! [`supervisor::run`] starts the replay server, the learner and the actors as [`Process`]es,
//! shows the run's [`Status`], restarts what crashes and stops everything in order;
//! [`scaling`] runs one timed run per actor count and plots the rates; [`link`] is the bridge
//! that carries an actor's services to another host, [`keys`] makes the run's certificates
//! and [`seal`] signs the weights that cross hosts, and [`link_bench`] measures the link.
#![deny(missing_docs)]

pub mod cli;
pub mod keys;
pub mod link;
pub mod link_bench;
pub mod process;
pub mod results;
pub mod scaling;
pub mod seal;
pub mod status;
pub mod supervisor;

pub use process::Process;
pub use status::Status;
