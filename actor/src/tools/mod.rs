//! The command-line tools beside training: named evaluation protocols, pictures of episodes,
//! the simulator benchmark and the Social Force robot's tuning.

pub mod bench;
pub mod protocol;
pub mod render;
pub mod tune;
