//! `[episode]` and `[scenario]`: how long an episode runs, and the world it runs in.

use serde::{Deserialize, Serialize};

use super::checker::Checker;

/// `[episode]`: the control step and when an episode ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Control step (s).
    pub step_time: f64,
    /// Simulated time after which an episode times out (s).
    pub max_time: f64,
    /// The waypoint counts as reached within this distance of the robot's centre (m).
    pub goal_tolerance: f64,
}

impl EpisodeConfig {
    /// Checks `[episode]`.
    pub fn check(&self, c: &mut Checker) {
        c.positive("step_time", self.step_time);
        c.positive("max_time", self.max_time);
        c.positive("goal_tolerance", self.goal_tolerance);
        c.require(
            "max_time",
            self.max_time >= self.step_time,
            "must be at least one step",
        );
    }
}

/// Which scenario an environment builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum ScenarioKind {
    /// A straight hallway with people walking both ways.
    Hallway,
    /// CrowdNav's circle crossing.
    CircleCrossing,
    /// CrowdNav's square crossing.
    SquareCrossing,
    /// CrowdNav++'s open arena: the robot between random points of a square, people crossing
    /// a wider circle around it and replaced by new ones when they arrive.
    Arena,
    /// User-drawn geometry and routes.
    Custom,
}

/// `[scenario]`: the world the robot crosses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Which world.
    pub name: ScenarioKind,
    /// People in it (the curriculum's stage overrides this).
    pub pedestrians: usize,
    /// Whether people see the robot and steer around it.
    pub robot_visible: bool,
    /// Extra wall segments [x0, y0, x1, y1] (m).
    pub segments: Vec<[f64; 4]>,
    /// Extra closed polygons [[x, y], ...] (m).
    pub polygons: Vec<Vec<[f64; 2]>>,
    /// `[scenario.hallway]`.
    pub hallway: HallwayConfig,
    /// `[scenario.circle_crossing]`.
    pub circle_crossing: CircleCrossingConfig,
    /// `[scenario.square_crossing]`.
    pub square_crossing: SquareCrossingConfig,
    /// `[scenario.custom]`.
    pub custom: CustomConfig,
}

/// `[scenario.hallway]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HallwayConfig {
    /// Length (m).
    pub length: f64,
    /// Width (m).
    pub width: f64,
    /// The robot starts this far from the left end (m).
    pub start_margin: f64,
    /// The waypoint is at least this far along from the start (m).
    pub goal_distance_min: f64,
    /// ... and at most this far (m).
    pub goal_distance_max: f64,
    /// Start and waypoint are uniform within ± this of the centre line (m).
    pub lateral_offset_max: f64,
    /// Square pillars [x, y, half_side] (m).
    pub pillars: Vec<[f64; 3]>,
}

/// `[scenario.circle_crossing]`: CrowdNav's circle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleCrossingConfig {
    /// Radius of the people's circle and the robot's crossing (m).
    pub radius: f64,
}

/// `[scenario.square_crossing]`: CrowdNav's square.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SquareCrossingConfig {
    /// Side of the square (m).
    pub width: f64,
}

/// `[scenario.custom]`: a world from geometry and routes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CustomConfig {
    /// The robot's start (m).
    pub robot_start: [f64; 2],
    /// The robot's waypoint (m).
    pub robot_goal: [f64; 2],
    /// Uniform jitter of start and waypoint (m).
    pub jitter: f64,
    /// Points people walk between (m).
    pub waypoints: Vec<[f64; 2]>,
}

impl ScenarioConfig {
    /// Checks `[scenario]` for a robot of `robot_radius` among people of `person_radius`.
    pub fn check(&self, c: &mut Checker, robot_radius: f64, person_radius: f64) {
        let hallway = self.name == ScenarioKind::Hallway;
        c.section("hallway", |c| self.hallway.check(c, robot_radius, hallway));
        let h = &self.hallway;
        if hallway && h.width > 0.0 && h.length > 0.0 {
            // Random placement stops working long before discs touch; a quarter of the free
            // area is a generous bound (random sequential packing jams near 0.55).
            let disc = std::f64::consts::PI * (person_radius + 0.1).powi(2);
            let needed = self.pedestrians as f64 * disc;
            let area = h.length * h.width;
            c.require(
                "pedestrians",
                needed <= 0.25 * area,
                &format!(
                    "is too many for a {:.0} m² hallway ({} pedestrians need {:.1} m²; at most {} fit)",
                    area,
                    self.pedestrians,
                    needed / 0.25,
                    (0.25 * area / disc).floor()
                ),
            );
        }
        c.section("circle_crossing", |c| {
            c.positive("radius", self.circle_crossing.radius);
        });
        c.section("square_crossing", |c| {
            c.positive("width", self.square_crossing.width);
        });
        if self.name == ScenarioKind::CircleCrossing {
            let r = self.circle_crossing.radius;
            let spacing = 2.0 * std::f64::consts::PI * r / self.pedestrians.max(1) as f64;
            c.require(
                "pedestrians",
                spacing > 2.0 * person_radius + 0.1,
                "is too many for the circle: neighbours would overlap at their starts",
            );
        }
        c.section("custom", |c| {
            c.non_negative("jitter", self.custom.jitter);
            if self.name == ScenarioKind::Custom {
                c.require(
                    "waypoints",
                    self.custom.waypoints.len() >= 2 || self.pedestrians == 0,
                    "needs at least two points for pedestrians to walk between",
                );
            }
        });
        for (i, poly) in self.polygons.iter().enumerate() {
            c.require(
                &format!("polygons[{i}]"),
                poly.len() >= 3,
                "needs at least three corners",
            );
        }
    }
}

impl HallwayConfig {
    /// Checks `[scenario.hallway]`; the room it leaves a robot of `robot_radius` only when
    /// the scenario is the hallway (`in_use`).
    fn check(&self, c: &mut Checker, robot_radius: f64, in_use: bool) {
        c.positive("length", self.length);
        c.positive("width", self.width);
        c.non_negative("start_margin", self.start_margin);
        c.positive("goal_distance_min", self.goal_distance_min);
        c.require(
            "goal_distance_max",
            self.goal_distance_max >= self.goal_distance_min,
            "must be at least goal_distance_min",
        );
        c.non_negative("lateral_offset_max", self.lateral_offset_max);
        if in_use && self.width > 0.0 && self.length > 0.0 {
            c.require(
                "width",
                self.width > 2.0 * robot_radius,
                "must leave room for the robot (more than twice robot.radius)",
            );
            c.require(
                "lateral_offset_max",
                self.lateral_offset_max + robot_radius < self.width / 2.0,
                "puts the robot into a wall: keep it below width / 2 - robot.radius",
            );
            c.require(
                "goal_distance_max",
                self.start_margin + self.goal_distance_max < self.length,
                "puts the waypoint beyond the hallway's end: keep start_margin + goal_distance_max below length",
            );
        }
        for (i, p) in self.pillars.iter().enumerate() {
            c.positive(&format!("pillars[{i}] half_side"), p[2]);
        }
    }
}
