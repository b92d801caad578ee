//! throng-shared: what throng's processes must agree on.
//!
//! - [`wire`]: the `#[repr(C)]` types that travel through shared memory — [`Transition`]
//!   batches, the [`WeightsHeader`], [`EpisodeStats`], sample requests and responses.
//! - [`services`]: each iceoryx2 service declared once (name, payload, QoS) and opened by one
//!   generic opener, inside a run's [`RunNamespace`].
//! - [`config`]: the run [`Config`], one file per part of the system with each section's
//!   checks, its embedded defaults, and the `--config`/`--set`/`--seed` options of every binary.
//! - [`seed`]: seed derivation from the run seed and the [`Rng`] every process uses.
//! - [`checksum`]: the checksum of weights, checkpoints and snapshots.
//! - [`backoff`]: the sleeps of every poll loop, short at first and doubling while idle;
//!   [`periodic`]: the clocks of its periodic tasks.
//! - [`run`]: the files a run leaves (roles, reports, metrics records, checkpoint layout),
//!   and crash-safe writes.
//! - [`stop`]: the one stop signal every process's loops and threads check.
//! - [`plot`] (feature `plot`): the font every picture uses; [`logging`]: the log set-up of
//!   every binary.
//!
//! The networks and their weights are `throng-networks`: the replay server and the supervisor
//! build no burn.
#![deny(missing_docs)]

pub mod backoff;
pub mod checksum;
pub mod config;
pub mod logging;
pub mod periodic;
#[cfg(feature = "plot")]
pub mod plot;
pub mod run;
pub mod seed;
pub mod services;
pub mod stop;
pub mod wire;

pub use config::{Algorithm, Config, ConfigError};
pub use seed::{Rng, Stream};
pub use services::{Ipc, RunNamespace, ServiceError};
pub use stop::Stop;
pub use wire::{EpisodeStats, Observation, Outcome, Transition, TransitionBatch, WeightsHeader};
