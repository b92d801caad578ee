//! `[pedestrians]` and `[crowd]`: the people, and the model that moves them.

use serde::{Deserialize, Serialize};

use super::checker::Checker;

/// `[pedestrians]`: the people and their Helbing–Molnár social force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PedestrianConfig {
    /// Body radius (m).
    pub radius: f64,
    /// Relaxation time toward the desired velocity (s).
    pub tau: f64,
    /// Strength V0 of the pedestrian repulsion V0·exp(−b/σ) (m²/s²).
    pub v0: f64,
    /// Range σ of the pedestrian repulsion (m).
    pub sigma: f64,
    /// The other's step Δt taken into the repulsion's ellipse (s).
    pub step_time_ellipse: f64,
    /// Strength U0 of the wall repulsion U0·exp(−d/R) (m²/s²).
    pub u0: f64,
    /// Range R of the wall repulsion (m).
    pub wall_range: f64,
    /// Field of view (degrees); forces from behind it are weakened.
    pub fov_deg: f64,
    /// Weight of forces from outside the field of view.
    pub out_of_view_factor: f64,
    /// Mean of the desired speed's normal distribution (m/s).
    pub speed_mean: f64,
    /// Standard deviation of the desired speed (m/s).
    pub speed_std: f64,
    /// Lower clip of the desired speed (m/s).
    pub speed_min: f64,
    /// Upper clip of the desired speed (m/s).
    pub speed_max: f64,
    /// Speed cap as a multiple of the desired speed.
    pub max_speed_factor: f64,
    /// Interactions beyond this centre distance are skipped (m).
    pub interaction_range: f64,
    /// Integration sub-steps per control step.
    pub substeps: u32,
    /// A pedestrian within this distance of its goal picks the next one (m).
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
