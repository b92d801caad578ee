//! Which algorithm a run trains (`run.algorithm`).

use burn::prelude::*;

use super::Algorithm;
use super::ddpg::Ddpg;
use super::dqn::Dqn;
use super::td3::Td3;
use throng_shared::config::{Algorithm as Kind, Config};
use throng_shared::seed::Rng;

/// A fresh algorithm of `config.run.algorithm` on the (autodiff) `device`.
pub fn new(config: &Config, device: &Device, rng: &mut Rng) -> Box<dyn Algorithm> {
    match config.run.algorithm {
        Kind::Dqn => Box::new(Dqn::new(config, device, rng)),
        Kind::Ddpg => Box::new(Ddpg::new(config, device, rng)),
        Kind::Td3 => Box::new(Td3::new(config, device, rng)),
    }
}
