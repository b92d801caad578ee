//! The command-line tools beside training: pictures of episodes, the simulator benchmark and the
//! Social Force robot's tuning. (The named evaluation protocols are configuration:
//! `throng_shared::config::Protocol`.)

pub mod bench;
pub mod render;
pub mod tune;
