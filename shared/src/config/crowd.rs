//! `[pedestrians]` and `[crowd]`: the people, and the model that moves them.

use serde::{Deserialize, Serialize};

use super::checker::Checker;

/// `[pedestrians]`: the people. Their social force is Helbing and Molnár's with its published
/// constants (`actor/src/sim/crowd.rs`, `helbing_molnar`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PedestrianConfig {
    /// Body radius (m).
    pub radius: f64,
    /// Integration sub-steps per control step.
    pub substeps: u32,
    /// A pedestrian within this distance of its goal picks the next one (m).
    pub goal_tolerance: f64,
}

impl PedestrianConfig {
    /// Checks `[pedestrians]`.
    pub fn check(&self, c: &mut Checker) {
        c.positive("radius", self.radius);
        c.at_least_one("substeps", u64::from(self.substeps));
        c.positive("goal_tolerance", self.goal_tolerance);
    }
}

/// How pedestrians move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrowdModel {
    /// Helbing–Molnár social forces (`[pedestrians]`).
    SocialForce,
    /// Optimal reciprocal collision avoidance (`[crowd.orca]`).
    Orca,
}

/// `[crowd]`: the model that moves the people.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrowdConfig {
    /// Social force or ORCA.
    pub model: CrowdModel,
    /// ORCA's parameters.
    pub orca: OrcaConfig,
}

/// `[crowd.orca]`: optimal reciprocal collision avoidance (van den Berg et al. 2011).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrcaConfig {
    /// Every pedestrian's preferred speed, also their limit (m/s).
    pub preferred_speed: f64,
    /// Only others within this distance are avoided (m).
    pub neighbor_distance: f64,
    /// Only this many nearest others are avoided.
    pub max_neighbors: u32,
    /// Velocities are collision-free against others for this long (s).
    pub time_horizon: f64,
    /// ... and against walls for this long (s).
    pub time_horizon_walls: f64,
    /// Added to every body's radius in the avoidance, not in contact (m).
    pub safety_space: f64,
}

impl CrowdConfig {
    /// Checks `[crowd]`.
    pub fn check(&self, c: &mut Checker) {
        let o = &self.orca;
        c.section("orca", |c| {
            c.positive("preferred_speed", o.preferred_speed);
            c.non_negative("neighbor_distance", o.neighbor_distance);
            c.positive("time_horizon", o.time_horizon);
            c.positive("time_horizon_walls", o.time_horizon_walls);
            c.non_negative("safety_space", o.safety_space);
        });
    }
}
