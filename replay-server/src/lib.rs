//! throng-replay: the replay server.
//!
//! A [`Table`] holds n-step transitions in a capacity-bounded FIFO with compact, shared scan
//! storage and samples them uniformly or by priority through a [`SumTree`]; a [`RateLimiter`]
//! keeps the learner's samples and the actors' inserts at the configured ratio; a
//! [`Validator`] keeps anything malformed out; [`snapshot`] saves and restores the whole state;
//! [`ReplayServer`] runs the iceoryx2 service loop around them.
#![deny(missing_docs)]

pub mod blocks;
pub mod rate_limiter;
pub mod server;
pub mod snapshot;
pub mod sum_tree;
pub mod synthetic;
pub mod table;
pub mod validate;

pub use rate_limiter::RateLimiter;
pub use server::ReplayServer;
pub use sum_tree::SumTree;
pub use table::Table;
pub use validate::Validator;
