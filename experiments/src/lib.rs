//! throng-experiments: what is measured with whole runs.
//!
//! [`results`] trains each recipe on each seed and rewrites RESULTS.md's table; [`scaling`] runs
//! one timed run per actor count and plots the rates; [`link_bench`] measures the bridge between
//! hosts against local shared memory. Each drives the supervisor's [`throng_supervisor::
//! supervisor::run`].
#![deny(missing_docs)]

pub mod cli;
pub mod link_bench;
pub mod results;
pub mod scaling;
