//! throng-bridge: the link that carries an actor host's services to the learner's host.
//!
//! [`link`] is the bridge itself (iceoryx2 on each host, Zenoh between them, one bridge process
//! per host started by the supervisor as `supervisor link`); [`keys`] makes the run's
//! certificate authority and host certificates (`supervisor keys`); [`seal`] signs the weights
//! that cross hosts and checks them on arrival.
#![deny(missing_docs)]

pub mod keys;
pub mod link;
pub mod seal;
