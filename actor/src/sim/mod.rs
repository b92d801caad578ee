//! The crowd simulator, usable on its own: a [`Scenario`] (static geometry in a parry2d BVH,
//! where the robot starts and where people walk) holds a [`Crowd`] of pedestrians moving by
//! social forces or by ORCA, a holonomic [`Robot`] and its [`Laser`]; an [`Env`] steps them
//! together and turns the result into an observation and a [`reward()`]; `conduct` measures
//! how the robot moved among the people.

pub mod conduct;
pub mod crowd;
pub mod env;
pub mod geometry;
pub mod laser;
pub mod orca;
pub mod reward;
pub mod robot;
pub mod scenario;

pub use crowd::Crowd;
pub use env::Env;
pub use laser::Laser;
pub use reward::reward;
pub use robot::Robot;
pub use scenario::Scenario;
