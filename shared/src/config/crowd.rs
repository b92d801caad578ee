//! `[pedestrians]` and `[crowd]`: the people, and the model that moves them.

use serde::{Deserialize, Serialize};

use super::checker::Checker;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PedestrianConfig {
    pub radius: f64,
    pub tau: f64,
    pub v0: f64,
    pub sigma: f64,
    pub step_time_ellipse: f64,
    pub u0: f64,
    pub wall_range: f64,
    pub fov_deg: f64,
    pub out_of_view_factor: f64,
    pub speed_mean: f64,
    pub speed_std: f64,
    pub speed_min: f64,
    pub speed_max: f64,
    pub max_speed_factor: f64,
    pub interaction_range: f64,
    pub substeps: u32,
    pub goal_tolerance: f64,
}

impl PedestrianConfig {
    /// Checks `[pedestrians]`.
    pub fn check(&self, c: &mut Checker) {
        c.positive("radius", self.radius);
        c.positive("tau", self.tau);
        c.non_negative("v0", self.v0);
        c.positive("sigma", self.sigma);
        c.non_negative("step_time_ellipse", self.step_time_ellipse);
        c.non_negative("u0", self.u0);
        c.positive("wall_range", self.wall_range);
        c.require(
            "fov_deg",
            self.fov_deg > 0.0 && self.fov_deg <= 360.0,
            "must be in (0, 360]",
        );
        c.unit("out_of_view_factor", self.out_of_view_factor);
        c.positive("speed_mean", self.speed_mean);
        c.non_negative("speed_std", self.speed_std);
        c.positive("speed_min", self.speed_min);
        c.require(
            "speed_max",
            self.speed_max >= self.speed_min,
            "must be at least speed_min",
        );
        c.require(
            "max_speed_factor",
            self.max_speed_factor >= 1.0,
            "must be at least 1",
        );
        c.positive("interaction_range", self.interaction_range);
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CrowdConfig {
    pub model: CrowdModel,
    pub orca: OrcaConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct OrcaConfig {
    pub preferred_speed: f64,
    pub neighbor_distance: f64,
    pub max_neighbors: u32,
    pub time_horizon: f64,
    pub time_horizon_walls: f64,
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
