//! Scenarios: the static geometry, where the robot starts and where its waypoint is, where
//! pedestrians appear and where they walk.
//!
//! - `hallway`: a closed L × W corridor; people walk toward the far end and, on reaching it,
//!   turn to walk back; the robot starts near the left end with its waypoint further along.
//! - `circle_crossing`: CrowdNav's test, people on a circle each crossing to the opposite point
//!   (and back); the robot crosses from (0, −R) to (0, R). No walls unless drawn.
//! - `arena`: CrowdNav++'s open arena (`crowd_sim_var_num.py`): the robot between two random
//!   points of a square at least `arena::MIN_START_GOAL` apart; people start on a wider circle around
//!   it (shifted by a one-sided noise) and cross to the opposite point, and one who arrives is
//!   replaced by a new one (`Scenario::replaces_arrivals`). No walls.
//! - `custom`: the geometry of `scenario.segments` / `scenario.polygons`, the robot's start and
//!   waypoint from the config, people walking between the configured waypoints.

use crate::sim::crowd::{Crowd, helbing_molnar};
use crate::sim::geometry::{Segment, StaticMap, Vec2, polygon_segments};
use throng_shared::config::{Config, CrowdModel, PedestrianConfig, ScenarioConfig, ScenarioKind};
use throng_shared::seed::Rng;

/// Where the robot starts and where it must go in one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// The robot's start.
    pub start: Vec2,
    /// The robot's initial heading (toward the waypoint).
    pub heading: f64,
    /// The waypoint.
    pub goal: Vec2,
}

/// A scenario built from the configuration.
#[derive(Debug, Clone)]
pub struct Scenario {
    config: ScenarioConfig,
    pedestrian: PedestrianConfig,
    /// Every pedestrian's desired speed when it is not drawn (ORCA's preferred speed).
    fixed_speed: Option<f64>,
    robot_radius: f64,
    map: StaticMap,
    /// Closed shapes nobody may spawn inside (pillars and polygons).
    solids: Vec<Vec<[f64; 2]>>,
}

/// Attempts to place one pedestrian before accepting an overlapping spot.
const PLACEMENT_ATTEMPTS: usize = 500;
/// Gap kept between pedestrians (and from walls) at spawn.
const SPAWN_GAP: f64 = 0.1;
/// Uniform jitter (± m) of each person's start and goal on CrowdNav's circle, as in CrowdNav.
const CIRCLE_JITTER: f64 = 0.5;

/// CrowdNav++'s open arena (`crowd_sim_var_num.py`, holonomic robot, `arena_size` 6).
mod arena {
    /// Half the side of the square the robot's start and waypoint are drawn from (m).
    pub const HALF_SIZE: f64 = 6.0;
    /// Least distance between the robot's start and its waypoint (m).
    pub const MIN_START_GOAL: f64 = 8.0;
    /// Radius of the circle people start on (m); each walks to the opposite point.
    pub const CIRCLE_RADIUS: f64 = HALF_SIZE * std::f64::consts::SQRT_2;
    /// Each start is moved by uniform [0, SPAWN_NOISE) m in x and in y (their noise is
    /// one-sided).
    pub const SPAWN_NOISE: f64 = 2.0;
    /// Least edge-to-edge gap between a new person and every other body and goal (m).
    pub const SPAWN_CLEARANCE: f64 = 0.25;
}

impl Scenario {
    /// The scenario of `config.scenario`.
    pub fn new(config: &Config) -> Self {
        let s = &config.scenario;
        let mut segments = Vec::new();
        let mut solids: Vec<Vec<[f64; 2]>> = s.polygons.clone();
        if s.name == ScenarioKind::Hallway {
            let (l, w) = (s.hallway.length, s.hallway.width / 2.0);
            segments.push(Segment::new(0.0, -w, l, -w));
            segments.push(Segment::new(0.0, w, l, w));
            segments.push(Segment::new(0.0, -w, 0.0, w));
            segments.push(Segment::new(l, -w, l, w));
            for &[x, y, h] in &s.hallway.pillars {
                solids.push(vec![
                    [x - h, y - h],
                    [x + h, y - h],
                    [x + h, y + h],
                    [x - h, y + h],
                ]);
            }
        }
        for &[x0, y0, x1, y1] in &s.segments {
            segments.push(Segment::new(x0, y0, x1, y1));
        }
        for solid in &solids {
            segments.extend(polygon_segments(solid));
        }
        Self {
            config: s.clone(),
            pedestrian: config.pedestrians.clone(),
            fixed_speed: (config.crowd.model == CrowdModel::Orca)
                .then_some(config.crowd.orca.preferred_speed),
            robot_radius: config.robot.radius,
            map: StaticMap::new(segments),
            solids,
        }
    }

    /// The static geometry.
    pub fn map(&self) -> &StaticMap {
        &self.map
    }

    /// Which scenario this is.
    pub fn kind(&self) -> ScenarioKind {
        self.config.name
    }

    /// A box holding everything of interest: (min corner, max corner).
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = -lo;
        let mut include = |p: Vec2| {
            lo = lo.inf(&p);
            hi = hi.sup(&p);
        };
        for s in self.map.segments() {
            include(s.a);
            include(s.b);
        }
        match self.config.name {
            ScenarioKind::Hallway => {}
            ScenarioKind::CircleCrossing => {
                let r = self.config.circle_crossing.radius + CIRCLE_JITTER + 1.0;
                include(Vec2::new(-r, -r));
                include(Vec2::new(r, r));
            }
            ScenarioKind::SquareCrossing => {
                let r = (self.config.square_crossing.width / 2.0)
                    .max(self.config.circle_crossing.radius)
                    + 1.0;
                include(Vec2::new(-r, -r));
                include(Vec2::new(r, r));
            }
            ScenarioKind::Arena => {
                let r = arena::CIRCLE_RADIUS + arena::SPAWN_NOISE;
                include(Vec2::new(-r, -r));
                include(Vec2::new(r, r));
            }
            ScenarioKind::Custom => {
                let c = &self.config.custom;
                for p in c.waypoints.iter().chain([&c.robot_start, &c.robot_goal]) {
                    include(Vec2::new(p[0], p[1]));
                }
            }
        }
        if self.config.name == ScenarioKind::Custom {
            let margin = Vec2::new(1.0, 1.0);
            return (lo - margin, hi + margin);
        }
        (lo, hi)
    }

    /// Lays out one episode: the robot's start and waypoint, and `pedestrians` people (into
    /// `crowd`, which is cleared first).
    pub fn spawn(&self, rng: &mut Rng, pedestrians: usize, crowd: &mut Crowd) -> Layout {
        crowd.clear();
        let layout = self.robot_layout(rng);
        for _ in 0..pedestrians {
            let (position, goal) = self.place_pedestrian(rng, crowd, layout.start, layout.goal);
            let speed = self.desired_speed(rng);
            crowd.push(position, goal, speed);
        }
        layout
    }

    /// Whether a pedestrian who reaches its goal is replaced by a new one (CrowdNav++'s arena)
    /// rather than walking on to a next goal.
    pub fn replaces_arrivals(&self) -> bool {
        self.config.name == ScenarioKind::Arena
    }

    /// Replaces pedestrian `index` of `crowd` by a new one, placed as at the episode's start
    /// around the robot at `robot` heading for `robot_goal`.
    pub fn replace(
        &self,
        rng: &mut Rng,
        crowd: &mut Crowd,
        index: usize,
        robot: Vec2,
        robot_goal: Vec2,
    ) {
        let (position, goal) = self.place_pedestrian(rng, crowd, robot, robot_goal);
        let speed = self.desired_speed(rng);
        crowd.replace(index, position, goal, speed);
    }

    fn desired_speed(&self, rng: &mut Rng) -> f64 {
        self.fixed_speed.unwrap_or_else(|| {
            use helbing_molnar::*;
            (SPEED_MEAN + SPEED_STD * rng.normal()).clamp(SPEED_MIN, SPEED_MAX)
        })
    }

    fn robot_layout(&self, rng: &mut Rng) -> Layout {
        let (start, goal) = match self.config.name {
            ScenarioKind::Hallway => {
                let h = &self.config.hallway;
                let lat = h.lateral_offset_max;
                let start = Vec2::new(h.start_margin, rng.range(-lat, lat));
                let along = rng.range(h.goal_distance_min, h.goal_distance_max);
                (
                    start,
                    Vec2::new(h.start_margin + along, rng.range(-lat, lat)),
                )
            }
            ScenarioKind::CircleCrossing | ScenarioKind::SquareCrossing => {
                let r = self.config.circle_crossing.radius;
                (Vec2::new(0.0, -r), Vec2::new(0.0, r))
            }
            ScenarioKind::Arena => {
                let h = arena::HALF_SIZE;
                loop {
                    let start = Vec2::new(rng.range(-h, h), rng.range(-h, h));
                    let goal = Vec2::new(rng.range(-h, h), rng.range(-h, h));
                    if (goal - start).norm() >= arena::MIN_START_GOAL {
                        break (start, goal);
                    }
                }
            }
            ScenarioKind::Custom => {
                let c = &self.config.custom;
                let j = c.jitter;
                let start = Vec2::new(
                    c.robot_start[0] + rng.range(-j, j),
                    c.robot_start[1] + rng.range(-j, j),
                );
                let goal = Vec2::new(
                    c.robot_goal[0] + rng.range(-j, j),
                    c.robot_goal[1] + rng.range(-j, j),
                );
                (start, goal)
            }
        };
        let to_goal = goal - start;
        Layout {
            start,
            heading: to_goal.y.atan2(to_goal.x),
            goal,
        }
    }

    /// A free spot for one more pedestrian, and its first goal, with the robot at `robot` and
    /// its waypoint at `robot_goal`. In the arena, CrowdNav++'s rule: the spot keeps
    /// `arena::SPAWN_CLEARANCE` (edge to edge) from every body and every goal.
    fn place_pedestrian(
        &self,
        rng: &mut Rng,
        crowd: &Crowd,
        robot: Vec2,
        robot_goal: Vec2,
    ) -> (Vec2, Vec2) {
        let r = self.pedestrian.radius;
        let (keep_from_robot, keep_from_robot_goal, keep_apart, keep_from_goals) =
            if self.config.name == ScenarioKind::Arena {
                let gap = arena::SPAWN_CLEARANCE;
                let from_robot = r + self.robot_radius + gap;
                (from_robot, from_robot, 2.0 * r + gap, 2.0 * r + gap)
            } else {
                let from_robot_goal = r + self.robot_radius + SPAWN_GAP;
                (
                    r + self.robot_radius + 1.0,
                    from_robot_goal,
                    2.0 * r + SPAWN_GAP,
                    0.0,
                )
            };
        let mut candidate = (Vec2::zeros(), Vec2::zeros());
        for _ in 0..PLACEMENT_ATTEMPTS {
            candidate = self.candidate(rng);
            let p = candidate.0;
            let free = crowd.position.iter().all(|q| (p - q).norm() >= keep_apart)
                && crowd.goal.iter().all(|g| (p - g).norm() >= keep_from_goals)
                && (p - robot).norm() >= keep_from_robot
                && (p - robot_goal).norm() >= keep_from_robot_goal
                && self.is_free(p, r + SPAWN_GAP);
            if free {
                return candidate;
            }
        }
        // Validation keeps crowds well below jamming density, so this is only reached for a
        // custom scenario drawn too tight; the last candidate is used rather than failing the
        // episode.
        candidate
    }

    fn candidate(&self, rng: &mut Rng) -> (Vec2, Vec2) {
        match self.config.name {
            ScenarioKind::Hallway => {
                let h = &self.config.hallway;
                let margin = self.pedestrian.radius + SPAWN_GAP;
                let w = h.width / 2.0 - margin;
                let p = Vec2::new(rng.range(margin, h.length - margin), rng.range(-w, w));
                let heading_right = rng.chance(0.5);
                (p, self.hallway_goal(heading_right, rng))
            }
            ScenarioKind::CircleCrossing => {
                let angle = rng.range(0.0, std::f64::consts::TAU);
                let base = Vec2::new(angle.cos(), angle.sin()) * self.config.circle_crossing.radius;
                let j = CIRCLE_JITTER;
                let p = base + Vec2::new(rng.range(-j, j), rng.range(-j, j));
                let goal = -base + Vec2::new(rng.range(-j, j), rng.range(-j, j));
                (p, goal)
            }
            ScenarioKind::SquareCrossing => {
                let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
                let p = self.square_point(side, rng);
                (p, self.square_point(-side, rng))
            }
            ScenarioKind::Arena => {
                let angle = rng.range(0.0, std::f64::consts::TAU);
                let n = arena::SPAWN_NOISE;
                let p = Vec2::new(angle.cos(), angle.sin()) * arena::CIRCLE_RADIUS
                    + Vec2::new(rng.range(0.0, n), rng.range(0.0, n));
                (p, -p)
            }
            ScenarioKind::Custom => {
                let w = &self.config.custom.waypoints;
                let from = rng.below(w.len() as u64) as usize;
                let mut to = rng.below(w.len() as u64 - 1) as usize;
                if to >= from {
                    to += 1;
                }
                let j = self.config.custom.jitter;
                let p = Vec2::new(w[from][0] + rng.range(-j, j), w[from][1] + rng.range(-j, j));
                (p, Vec2::new(w[to][0], w[to][1]))
            }
        }
    }

    fn hallway_goal(&self, heading_right: bool, rng: &mut Rng) -> Vec2 {
        let h = &self.config.hallway;
        let margin = self.pedestrian.radius + SPAWN_GAP;
        let w = h.width / 2.0 - margin;
        let x = if heading_right {
            h.length - margin
        } else {
            margin
        };
        Vec2::new(x, rng.range(-w, w))
    }

    /// A random point of the square crossing's half on `side` (+1 right of the robot's path,
    /// −1 left).
    fn square_point(&self, side: f64, rng: &mut Rng) -> Vec2 {
        let w = self.config.square_crossing.width;
        Vec2::new(side * rng.range(0.0, w / 2.0), rng.range(-w / 2.0, w / 2.0))
    }

    /// The next goal of a pedestrian that reached `goal`.
    pub fn next_goal(&self, goal: Vec2, rng: &mut Rng) -> Vec2 {
        match self.config.name {
            ScenarioKind::Hallway => {
                self.hallway_goal(goal.x < self.config.hallway.length / 2.0, rng)
            }
            ScenarioKind::CircleCrossing => {
                let j = CIRCLE_JITTER;
                -goal + Vec2::new(rng.range(-j, j), rng.range(-j, j))
            }
            ScenarioKind::SquareCrossing => self.square_point(-goal.x.signum(), rng),
            // Arrivals are replaced (`replace`); a goal of its own would be the opposite point.
            ScenarioKind::Arena => -goal,
            ScenarioKind::Custom => {
                let w = &self.config.custom.waypoints;
                let current = w
                    .iter()
                    .position(|p| (Vec2::new(p[0], p[1]) - goal).norm() < 1e-9)
                    .unwrap_or(0);
                let mut next = rng.below(w.len() as u64 - 1) as usize;
                if next >= current {
                    next += 1;
                }
                Vec2::new(w[next][0], w[next][1])
            }
        }
    }

    /// Whether a disc of `radius` at `p` clears every wall and lies outside every solid.
    pub fn is_free(&self, p: Vec2, radius: f64) -> bool {
        let clear_of_walls = self
            .map
            .segments()
            .iter()
            .all(|s| (p - s.closest_point(p)).norm() >= radius);
        clear_of_walls && !self.solids.iter().any(|poly| contains(poly, p))
    }
}

/// Whether the closed polygon `poly` contains `p` (even–odd rule).
fn contains(poly: &[[f64; 2]], p: Vec2) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let [xi, yi] = poly[i];
        let [xj, yj] = poly[(i + n - 1) % n];
        if (yi > p.y) != (yj > p.y) && p.x < (xj - xi) * (p.y - yi) / (yj - yi) + xi {
            inside = !inside;
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hallway_spawns_everyone_inside_apart_and_away_from_the_robot() {
        let config = Config::default();
        let scenario = Scenario::new(&config);
        let mut crowd = Crowd::new(&config.pedestrians, &config.crowd);
        for seed in 0..50 {
            let layout = scenario.spawn(&mut Rng::new(seed), 10, &mut crowd);
            assert_eq!(crowd.len(), 10);
            let h = &config.scenario.hallway;
            assert!(layout.goal.x - layout.start.x >= h.goal_distance_min);
            for (i, p) in crowd.position.iter().enumerate() {
                assert!(scenario.is_free(*p, config.pedestrians.radius));
                assert!((p - layout.start).norm() > 1.0);
                for q in &crowd.position[..i] {
                    assert!((p - q).norm() >= 2.0 * config.pedestrians.radius);
                }
            }
        }
    }

    #[test]
    fn pillars_are_solid() {
        let config =
            Config::from_toml("[scenario.hallway]\npillars = [[10.0, 0.0, 0.5]]\n", "t").unwrap();
        let scenario = Scenario::new(&config);
        assert_eq!(scenario.map().segments().len(), 8);
        assert!(!scenario.is_free(Vec2::new(10.0, 0.0), 0.01));
        assert!(scenario.is_free(Vec2::new(12.0, 0.0), 0.3));
    }

    fn arena() -> Config {
        Config::from_toml(
            "[scenario]\nname = \"arena\"\npedestrians = 20\nrobot_visible = false\n[crowd]\nmodel = \"orca\"\n",
            "t",
        )
        .unwrap()
    }

    /// Whether `p` is a point of the arena's circle moved by [0, noise) in x and in y (to
    /// within the 0.1° grid searched).
    fn on_the_circle(p: Vec2) -> bool {
        let noise = 0.0..arena::SPAWN_NOISE + 0.02;
        (0..3600).any(|k| {
            let t = f64::from(k) * std::f64::consts::TAU / 3600.0;
            let d = p - Vec2::new(t.cos(), t.sin()) * arena::CIRCLE_RADIUS;
            noise.contains(&d.x) && noise.contains(&d.y)
        })
    }

    #[test]
    fn the_arena_lays_out_crowdnav_plus_episodes() {
        let config = arena();
        let scenario = Scenario::new(&config);
        assert!(scenario.map().segments().is_empty());
        let mut crowd = Crowd::new(&config.pedestrians, &config.crowd);
        let r = config.pedestrians.radius;
        for seed in 0..50 {
            let layout = scenario.spawn(&mut Rng::new(seed), 20, &mut crowd);
            for p in [layout.start, layout.goal] {
                assert!(
                    p.x.abs() <= arena::HALF_SIZE && p.y.abs() <= arena::HALF_SIZE,
                    "{p}"
                );
            }
            assert!((layout.goal - layout.start).norm() >= arena::MIN_START_GOAL);
            assert_eq!(crowd.len(), 20);
            for (i, (p, g)) in crowd.position.iter().zip(&crowd.goal).enumerate() {
                // On the circle, moved by [0, noise) in x and y; the goal is the opposite point.
                assert!((p + g).norm() < 1e-12);
                assert!(
                    on_the_circle(*p),
                    "{p} is not on the circle plus a one-sided noise"
                );
                let keep = 2.0 * r + arena::SPAWN_CLEARANCE;
                for (q, h) in crowd.position[..i].iter().zip(&crowd.goal[..i]) {
                    assert!((p - q).norm() >= keep && (p - h).norm() >= keep);
                }
                let keep_robot = r + config.robot.radius + arena::SPAWN_CLEARANCE;
                assert!((p - layout.start).norm() >= keep_robot);
                assert!((p - layout.goal).norm() >= keep_robot);
            }
        }
    }

    #[test]
    fn an_arrival_in_the_arena_is_replaced_by_a_new_circle_crossing_person() {
        let config = arena();
        let scenario = Scenario::new(&config);
        assert!(scenario.replaces_arrivals());
        assert!(!Scenario::new(&Config::default()).replaces_arrivals());
        let mut crowd = Crowd::new(&config.pedestrians, &config.crowd);
        let mut rng = Rng::new(4);
        let layout = scenario.spawn(&mut rng, 20, &mut crowd);
        let arrived = crowd.goal[3];
        crowd.position[3] = arrived;
        crowd.velocity[3] = Vec2::new(1.0, 0.0);
        scenario.replace(&mut rng, &mut crowd, 3, layout.start, layout.goal);
        let (p, g) = (crowd.position[3], crowd.goal[3]);
        assert!((p - arrived).norm() > 1.0, "{p} stayed at its goal");
        assert!((p + g).norm() < 1e-12);
        assert!(on_the_circle(p), "{p}");
        assert_eq!(crowd.velocity[3], Vec2::zeros());
        assert_eq!(crowd.len(), 20);
    }

    #[test]
    fn circle_crossing_goals_are_opposite() {
        let config = Config::from_toml(
            "[scenario]\nname = \"circle_crossing\"\npedestrians = 5\n",
            "t",
        )
        .unwrap();
        let scenario = Scenario::new(&config);
        let mut crowd = Crowd::new(&config.pedestrians, &config.crowd);
        let layout = scenario.spawn(&mut Rng::new(1), 5, &mut crowd);
        assert_eq!(layout.start, Vec2::new(0.0, -4.0));
        // Start and goal are opposite points of the 4 m circle, each jittered by ±0.5 m.
        let j = CIRCLE_JITTER;
        for (p, g) in crowd.position.iter().zip(&crowd.goal) {
            let sum = p + g;
            assert!(sum.x.abs() <= 2.0 * j && sum.y.abs() <= 2.0 * j, "{p} {g}");
            assert!(
                (p.norm() - 4.0).abs() <= j * std::f64::consts::SQRT_2,
                "{p}"
            );
        }
    }
}
