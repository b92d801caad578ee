//! throng-networks: the networks, apart from the protocol (`throng-shared`) so that what needs
//! no network (the replay server, the supervisor) builds no burn.
//!
//! - [`network`]: the burn networks the learner trains and the actors run.
//! - [`weights`]: a network's parameters as a flat `[f32]` with layout id and checksum, and the
//!   policy file that holds them with the configuration they were trained under.
#![deny(missing_docs)]

pub mod network;
pub mod weights;

pub use network::{CriticNetwork, NetworkSpec, ObservationBatch, PolicyNetwork, QNetwork};
