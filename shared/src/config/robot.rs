//! `[robot]`, `[laser]`, `[reward]` and `[baseline]`: the robot, what it senses, what it is
//! paid, and the Social Force robot it must beat.

use serde::{Deserialize, Serialize};

use super::checker::Checker;
use crate::wire::MAX_BEAMS;

/// `[robot]`: the robot's body and limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Body radius (m).
    pub radius: f64,
    /// Speed limit (m/s).
    pub max_speed: f64,
    /// Turn-rate limit (rad/s).
    pub max_turn_rate: f64,
    /// Acceleration limit (m/s²).
    pub max_accel: f64,
    /// Angular acceleration limit (rad/s²).
    pub max_turn_accel: f64,
    /// The discrete command grid (DQN).
    pub actions: ActionGridConfig,
}

/// `[robot.actions]`: the discrete command grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionGridConfig {
    /// Forward speeds (m/s), each at every heading.
    pub speeds: Vec<f64>,
    /// Forward headings, body frame (degrees, 0 = ahead, 90 = left).
    pub headings_deg: Vec<f64>,
    /// Speed of the reverse commands (m/s).
    pub reverse_speed: f64,
    /// Reverse headings (degrees).
    pub reverse_headings_deg: Vec<f64>,
}

impl RobotConfig {
    /// Checks `[robot]`.
    pub fn check(&self, c: &mut Checker) {
        c.positive("radius", self.radius);
        c.positive("max_speed", self.max_speed);
        c.non_negative("max_turn_rate", self.max_turn_rate);
        c.positive("max_accel", self.max_accel);
        c.positive("max_turn_accel", self.max_turn_accel);
        let a = &self.actions;
        c.section("actions", |c| {
            for (i, v) in a.speeds.iter().enumerate() {
                c.require(
                    &format!("speeds[{i}]"),
                    *v > 0.0 && *v <= self.max_speed,
                    "must be in (0, robot.max_speed]",
                );
            }
            c.require(
                "reverse_speed",
                a.reverse_speed > 0.0 && a.reverse_speed <= self.max_speed,
                "must be in (0, robot.max_speed]",
            );
        });
    }
}

/// `[laser]`: the 2D laser scanner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserConfig {
    /// Field of view (degrees).
    pub fov_deg: f64,
    /// Angle between beams (degrees).
    pub resolution_deg: f64,
    /// Range (m); a beam that hits nothing reads this.
    pub max_range: f64,
    /// Standard deviation of Gaussian range noise (m).
    pub noise_std: f64,
    /// Probability that a beam returns nothing.
    pub dropout: f64,
    /// Control steps between the scans stacked into an observation: its frames are the scans
    /// of steps t, t − k, t − 2k (1: the last three).
    pub frame_interval: usize,
}

impl LaserConfig {
    /// Number of beams per scan: the field of view divided by the resolution.
    pub fn beams(&self) -> usize {
        (self.fov_deg / self.resolution_deg).round() as usize
    }

    /// Checks `[laser]`.
    pub fn check(&self, c: &mut Checker) {
        c.require(
            "fov_deg",
            self.fov_deg > 0.0 && self.fov_deg <= 360.0,
            "must be in (0, 360]",
        );
        c.positive("resolution_deg", self.resolution_deg);
        if self.fov_deg > 0.0 && self.resolution_deg > 0.0 {
            c.require(
                "resolution_deg",
                (1..=MAX_BEAMS).contains(&self.beams()),
                &format!(
                    "gives {} beams over laser.fov_deg; the wire format holds 1 to {MAX_BEAMS}",
                    self.beams()
                ),
            );
        }
        c.require(
            "max_range",
            self.max_range > 0.0 && self.max_range * 1000.0 < f64::from(u16::MAX),
            "must be in (0, 65.5) m (ranges travel as u16 millimetres)",
        );
        c.non_negative("noise_std", self.noise_std);
        c.require(
            "dropout",
            (0.0..1.0).contains(&self.dropout),
            "must be in [0, 1)",
        );
        c.require(
            "frame_interval",
            (1..=MAX_FRAME_INTERVAL).contains(&self.frame_interval),
            &format!("must be in [1, {MAX_FRAME_INTERVAL}] control steps"),
        );
    }
}

/// The largest `laser.frame_interval`: the oldest stacked scan is at most 5 s old at 0.25 s
/// steps.
pub const MAX_FRAME_INTERVAL: usize = 10;

/// `[reward]`: the reward function.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardConfig {
    /// Per metre closed toward the waypoint.
    pub progress: f64,
    /// On reaching the waypoint.
    pub arrival: f64,
    /// On touching a person (the episode ends).
    pub person_collision: f64,
    /// On touching a wall (the episode ends).
    pub wall_collision: f64,
    /// Edge gap under which discomfort is paid (m).
    pub discomfort_distance: f64,
    /// Discomfort per step: −(distance − gap) · weight.
    pub discomfort_weight: f64,
    /// Paid every step.
    pub time_penalty: f64,
}

impl RewardConfig {
    /// Checks `[reward]`.
    pub fn check(&self, c: &mut Checker) {
        let penalty = "must be negative (a collision is a penalty)";
        c.require("person_collision", self.person_collision < 0.0, penalty);
        c.require("wall_collision", self.wall_collision < 0.0, penalty);
        c.non_negative("discomfort_distance", self.discomfort_distance);
        c.non_negative("discomfort_weight", self.discomfort_weight);
        // The critics' return cap (`ddpg.return_cap`) counts on progress and time being priced so.
        c.non_negative("progress", self.progress);
        c.require(
            "time_penalty",
            self.time_penalty <= 0.0,
            "must not be positive (a reward for waiting)",
        );
    }
}

/// `[baseline]`: the Social Force robot (its relaxation time and wall repulsion are fixed in
/// `actor/src/policy.rs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineConfig {
    /// A of the repulsion A·exp((r − d)/B) from people (m/s²).
    pub person_strength: f64,
    /// B of the repulsion from people (m).
    pub person_range: f64,
    /// The Social Force and ORCA robots see people whose edge is within this (m; 0 = everyone).
    pub sensor_range: f64,
}

impl BaselineConfig {
    /// Checks `[baseline]`.
    pub fn check(&self, c: &mut Checker) {
        c.non_negative("sensor_range", self.sensor_range);
        c.non_negative("person_strength", self.person_strength);
        c.positive("person_range", self.person_range);
    }
}
