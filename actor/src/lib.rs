//! throng-actor: the crowd simulator, the policies that act in it, and the actor process.
//!
//! The simulator: a [`Scenario`] (static geometry in a parry2d BVH, where the robot starts and
//! where people walk) holds a [`Crowd`] of pedestrians moving by the Helbing–Molnár social
//! force or by ORCA, a holonomic [`Robot`] and its [`Laser`]; an [`Env`] steps them together and turns
//! the result into an observation and a [`reward`]. [`NStepBuffer`] assembles n-step
//! transitions. [`Policy`] is what drives the robot in evaluation (the Social Force baseline,
//! random, or a learned network); [`Actor`] is the training-time loop that explores, sends
//! transitions and pulls weights.
#![deny(missing_docs)]

pub mod actor_loop;
pub mod bench;
pub mod crowd;
pub mod env;
pub mod eval;
pub mod evaluator;
pub mod geometry;
pub mod laser;
pub mod nstep;
pub mod orca;
pub mod policy;
pub mod protocol;
pub mod render;
pub mod reward;
pub mod robot;
pub mod scenario;
pub mod tune;

pub use actor_loop::{Actor, ActorIdentity};
pub use crowd::Crowd;
pub use env::Env;
pub use laser::Laser;
pub use nstep::NStepBuffer;
pub use policy::Policy;
pub use reward::reward;
pub use robot::Robot;
pub use scenario::Scenario;
