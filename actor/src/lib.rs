//! throng-actor: the crowd simulator, the policies that act in it, and the actor process.
//!
//! - [`sim`]: the simulator, usable alone (geometry, crowd, ORCA, robot, laser, scenario,
//!   env, reward).
//! - [`process`]: the processes of a run: the actor (its loop, n-step returns, exploration,
//!   transition sender) and the greedy evaluator.
//! - [`evaluation`] and [`policy`]: a policy on seeded episodes, summarised; the policies.
//! - [`record`] and [`card`]: an evaluation's record; a shipped model's card and the table of
//!   models/README.md made from the cards and records.
//! - [`tools`]: what `actor render`, `bench-sim`, `tune-sfm` and `--protocol` do.
//!
//! The simulator: a [`Scenario`] (static geometry in a parry2d BVH, where the robot starts and
//! where people walk) holds a [`Crowd`] of pedestrians moving by the Helbing–Molnár social
//! force or by ORCA, a holonomic [`Robot`] and its [`Laser`]; an [`Env`] steps them together and turns
//! the result into an observation and a [`reward()`]. [`NStepBuffer`] assembles n-step
//! transitions. [`Policy`] is what drives the robot in evaluation (the Social Force baseline,
//! random, or a learned network); [`Actor`] is the training-time loop that explores, sends
//! transitions and pulls weights.
#![deny(missing_docs)]

pub mod card;
pub mod cli;
pub mod evaluation;
pub mod policy;
pub mod process;
pub mod record;
pub mod sim;
pub mod tools;

pub use policy::Policy;
pub use process::actor::{Actor, ActorIdentity};
pub use process::nstep::NStepBuffer;
pub use sim::{Crowd, Env, Laser, Robot, Scenario, reward};
