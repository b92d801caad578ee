//! throng-actor: the crowd simulator and the actors that run it.
#![deny(missing_docs)]

pub mod crowd;
pub mod env;
pub mod geometry;
pub mod laser;
pub mod reward;
pub mod robot;
pub mod scenario;
