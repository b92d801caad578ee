//! Pedestrians moving by the Helbing–Molnár (1995) social force model, or by ORCA (`orca.rs`,
//! with `crowd.model = "orca"`).
//!
//! Each pedestrian α relaxes toward its desired velocity v⁰_α e_α with time constant τ, is
//! repelled by every other body β (pedestrians, and the robot when they can see it) through the
//! elliptical potential V(b) = V0 exp(−b/σ), where 2b = √((|r| + |r − s e_β|)² − s²) with
//! r = r_α − r_β and s = |v_β| Δt the other's step, and by walls through U(d) = U0 exp(−d/R).
//! Forces from bodies outside the field of view (200°) are weighted by 0.5. Speeds are capped at
//! 1.3 × the desired speed. The constants ([`helbing_molnar`]) are those of PySocialForce and
//! svenkreiss/socialforce.
//!
//! Where this differs from the paper:
//! 1. Interactions beyond `INTERACTION_RANGE` (3 m) are skipped; the force there is < 1e-3 m/s².
//! 2. The potential is taken over edge-to-edge distances: b is reduced by the sum of the two
//!    bodies' radii (so b is the gap between the discs when the other stands still). The 1995
//!    model treats people as points; with σ 0.3 m its push at a centre distance of 0.6 m (two
//!    0.3 m discs touching) is under 1 m/s², and discs walk through each other head-on.
//! 3. Walls are also hard constraints: a pedestrian pushed within its radius of a segment is put
//!    back on the surface and loses the velocity component into it (the potential alone keeps
//!    them off walls at our speeds; the constraint makes it a guarantee).
//!
//! With ORCA the walls are the same hard constraint, and so is contact between pedestrians:
//! overlapping discs are pushed apart after each step (see [`Crowd::step`]).

use crate::sim::geometry::{StaticMap, Vec2};
use crate::sim::orca::{Neighbour, Orca};
use throng_shared::config::{CrowdConfig, CrowdModel, PedestrianConfig};

/// The social force's constants: Helbing and Molnár's (1995), as PySocialForce and
/// svenkreiss/socialforce set them, and the desired speeds of Helbing's measurements.
pub mod helbing_molnar {
    /// Relaxation time toward the desired velocity (s).
    pub const TAU: f64 = 0.5;
    /// Strength V0 of the pedestrian repulsion V0·exp(−b/σ) (m²/s²).
    pub const V0: f64 = 2.1;
    /// Range σ of the pedestrian repulsion (m).
    pub const SIGMA: f64 = 0.3;
    /// The other's step Δt taken into the repulsion's ellipse (s).
    pub const STEP_TIME: f64 = 0.4;
    /// Strength U0 of the wall repulsion U0·exp(−d/R) (m²/s²).
    pub const U0: f64 = 10.0;
    /// Range R of the wall repulsion (m).
    pub const WALL_RANGE: f64 = 0.2;
    /// Field of view (degrees); forces from behind it are weighted by `OUT_OF_VIEW`.
    pub const FOV_DEG: f64 = 200.0;
    /// Weight of forces from outside the field of view.
    pub const OUT_OF_VIEW: f64 = 0.5;
    /// Speed cap as a multiple of the desired speed.
    pub const MAX_SPEED_FACTOR: f64 = 1.3;
    /// Interactions beyond this centre distance are skipped (m): the force there is under
    /// 1e-3 m/s².
    pub const INTERACTION_RANGE: f64 = 3.0;
    /// The desired speed's normal distribution (m/s), clipped to [`SPEED_MIN`, `SPEED_MAX`].
    pub const SPEED_MEAN: f64 = 1.34;
    /// Its standard deviation (m/s).
    pub const SPEED_STD: f64 = 0.26;
    /// Lower clip of the desired speed (m/s).
    pub const SPEED_MIN: f64 = 0.5;
    /// Upper clip of the desired speed (m/s).
    pub const SPEED_MAX: f64 = 1.8;
}

/// Another body the pedestrians react to (the robot, when visible).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Position.
    pub position: Vec2,
    /// Velocity.
    pub velocity: Vec2,
    /// Radius of its disc.
    pub radius: f64,
}

/// The pedestrians of one environment, as separate arrays (the force loop reads them densely).
#[derive(Debug, Clone)]
pub struct Crowd {
    /// Positions.
    pub position: Vec<Vec2>,
    /// Velocities.
    pub velocity: Vec<Vec2>,
    /// Current goals.
    pub goal: Vec<Vec2>,
    /// Desired speeds v⁰.
    pub desired_speed: Vec<f64>,
    /// Velocities at the end of the step being computed.
    next_velocity: Vec<Vec2>,
    near: Vec<u32>,
    model: CrowdModel,
    params: ForceParams,
    orca: Orca,
    /// ORCA's view of the pedestrians and the robot.
    bodies: Vec<Neighbour>,
}

/// The model's constants, pre-computed.
#[derive(Debug, Clone, Copy)]
struct ForceParams {
    radius: f64,
    tau: f64,
    v0_over_sigma: f64,
    sigma: f64,
    step_time: f64,
    u0_over_r: f64,
    wall_range: f64,
    cos_half_fov: f64,
    out_of_view: f64,
    max_speed_factor: f64,
    range2: f64,
    range: f64,
}

impl ForceParams {
    /// Helbing and Molnár's constants for people of `radius`.
    fn new(radius: f64) -> Self {
        use helbing_molnar::*;
        Self {
            radius,
            tau: TAU,
            v0_over_sigma: V0 / SIGMA,
            sigma: SIGMA,
            step_time: STEP_TIME,
            u0_over_r: U0 / WALL_RANGE,
            wall_range: WALL_RANGE,
            cos_half_fov: (FOV_DEG.to_radians() / 2.0).cos(),
            out_of_view: OUT_OF_VIEW,
            max_speed_factor: MAX_SPEED_FACTOR,
            range2: INTERACTION_RANGE * INTERACTION_RANGE,
            range: INTERACTION_RANGE,
        }
    }
}

impl Crowd {
    /// An empty crowd moving by `crowd.model`, with the pedestrians of `config`.
    pub fn new(config: &PedestrianConfig, crowd: &CrowdConfig) -> Self {
        Self {
            position: Vec::new(),
            velocity: Vec::new(),
            goal: Vec::new(),
            desired_speed: Vec::new(),
            next_velocity: Vec::new(),
            near: Vec::new(),
            model: crowd.model,
            orca: Orca::new(&crowd.orca),
            bodies: Vec::new(),
            params: ForceParams::new(config.radius),
        }
    }

    /// Number of pedestrians.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Pedestrians' radius.
    pub fn radius(&self) -> f64 {
        self.params.radius
    }

    /// Removes every pedestrian, keeping the memory.
    pub fn clear(&mut self) {
        self.position.clear();
        self.velocity.clear();
        self.goal.clear();
        self.desired_speed.clear();
    }

    /// Adds a pedestrian at rest.
    pub fn push(&mut self, position: Vec2, goal: Vec2, desired_speed: f64) {
        self.position.push(position);
        self.velocity.push(Vec2::zeros());
        self.goal.push(goal);
        self.desired_speed.push(desired_speed);
    }

    /// Puts a new pedestrian at rest in place of pedestrian `index`.
    pub fn replace(&mut self, index: usize, position: Vec2, goal: Vec2, desired_speed: f64) {
        self.position[index] = position;
        self.velocity[index] = Vec2::zeros();
        self.goal[index] = goal;
        self.desired_speed[index] = desired_speed;
    }

    /// Advances every pedestrian by `dt`, reacting to each other, to `robot` (if given) and to
    /// the walls of `map`. Every new velocity is computed from the state at the start of the
    /// step.
    pub fn step(&mut self, dt: f64, robot: Option<Body>, map: &StaticMap) {
        self.next_velocity.clear();
        match self.model {
            CrowdModel::SocialForce => self.social_force_velocities(dt, robot, map),
            CrowdModel::Orca => self.orca_velocities(dt, robot, map),
        }
        for a in 0..self.len() {
            self.velocity[a] = self.next_velocity[a];
            self.position[a] += self.velocity[a] * dt;
        }
        if self.model == CrowdModel::Orca {
            self.separate_overlaps();
        }
        // Hard wall constraint (see the module docs).
        let radius = self.params.radius;
        for a in 0..self.len() {
            map.near(self.position[a], radius, &mut self.near);
            for &i in &self.near {
                let q = map.segments()[i as usize].closest_point(self.position[a]);
                let d_vec = self.position[a] - q;
                let d = d_vec.norm();
                if d < radius && d > 1e-12 {
                    let normal = d_vec / d;
                    self.position[a] = q + normal * radius;
                    let into = self.velocity[a].dot(&normal);
                    if into < 0.0 {
                        self.velocity[a] -= normal * into;
                    }
                }
            }
        }
    }

    /// Pushes overlapping pedestrians apart, each by half the overlap along the line between
    /// them, in up to [`SEPARATION_PASSES`] sweeps. ORCA's velocities avoid contact whenever
    /// its linear program is feasible; in a jam its fallback only keeps the violation least
    /// (overlaps of up to 1 cm were seen among 20 people crossing a circle).
    fn separate_overlaps(&mut self) {
        let contact = 2.0 * self.params.radius;
        for _ in 0..SEPARATION_PASSES {
            let mut moved = false;
            for a in 0..self.len() {
                for b in a + 1..self.len() {
                    let d_vec = self.position[a] - self.position[b];
                    let d = d_vec.norm();
                    if d < contact && d > 1e-12 {
                        // A micrometre beyond contact, so a jam's sweeps settle.
                        let push = d_vec * ((contact + 1e-6 - d) / (2.0 * d));
                        self.position[a] += push;
                        self.position[b] -= push;
                        moved = true;
                    }
                }
            }
            if !moved {
                break;
            }
        }
    }

    /// The social force model's velocities after `dt`, into `next_velocity`.
    fn social_force_velocities(&mut self, dt: f64, robot: Option<Body>, map: &StaticMap) {
        let p = self.params;
        for a in 0..self.len() {
            let pos = self.position[a];
            let vel = self.velocity[a];
            let to_goal = self.goal[a] - pos;
            let dist = to_goal.norm();
            let e = if dist > 1e-9 {
                to_goal / dist
            } else {
                Vec2::zeros()
            };
            let mut f = (e * self.desired_speed[a] - vel) / p.tau;

            for b in 0..self.len() {
                if b != a {
                    f += p.repulsion(pos, e, self.position[b], self.velocity[b], 2.0 * p.radius);
                }
            }
            if let Some(body) = robot {
                f += p.repulsion(pos, e, body.position, body.velocity, p.radius + body.radius);
            }

            map.near(pos, p.range, &mut self.near);
            for &i in &self.near {
                let q = map.segments()[i as usize].closest_point(pos);
                let d_vec = pos - q;
                let d = d_vec.norm();
                if d > 1e-9 && d < p.range {
                    f += d_vec * (p.u0_over_r * (-d / p.wall_range).exp() / d);
                }
            }
            let mut v = vel + f * dt;
            let cap = p.max_speed_factor * self.desired_speed[a];
            let speed = v.norm();
            if speed > cap {
                v *= cap / speed;
            }
            self.next_velocity.push(v);
        }
    }

    /// ORCA's velocities, into `next_velocity`: the robot, when visible, is one more body to
    /// avoid (the pedestrians take half the responsibility, as with each other).
    fn orca_velocities(&mut self, dt: f64, robot: Option<Body>, map: &StaticMap) {
        self.bodies.clear();
        for a in 0..self.len() {
            self.bodies.push(Neighbour {
                position: self.position[a],
                velocity: self.velocity[a],
                radius: self.params.radius,
            });
        }
        if let Some(body) = robot {
            self.bodies.push(Neighbour {
                position: body.position,
                velocity: body.velocity,
                radius: body.radius,
            });
        }
        for a in 0..self.len() {
            let v = self.orca.velocity(
                a,
                &self.bodies,
                self.goal[a],
                self.desired_speed[a],
                dt,
                map,
            );
            self.next_velocity.push(v);
        }
    }
}

/// Sweeps of [`Crowd::separate_overlaps`] per step.
const SEPARATION_PASSES: usize = 16;

impl ForceParams {
    /// The force on a pedestrian at `pos` with desired direction `e` from a body at `other`
    /// moving with `other_vel`: −∇V(b), weighted by the field of view.
    fn repulsion(&self, pos: Vec2, e: Vec2, other: Vec2, other_vel: Vec2, contact: f64) -> Vec2 {
        let r = pos - other;
        let n1_2 = r.norm_squared();
        if n1_2 > self.range2 || n1_2 == 0.0 {
            return Vec2::zeros();
        }
        let n1 = n1_2.sqrt();
        let other_speed = other_vel.norm();
        let s = other_speed * self.step_time;
        let r2 = if other_speed > 1e-12 {
            r - other_vel * (self.step_time)
        } else {
            r
        };
        let n2 = r2.norm();
        let sum = n1 + n2;
        let b = 0.5 * (sum * sum - s * s).max(0.0).sqrt();
        if b < 1e-9 || n2 < 1e-12 {
            return Vec2::zeros();
        }
        // ∇_r b = (n1 + n2)(r̂ + r̂₂) / (4b); the force is −V'(b) ∇b.
        let grad_b = (r / n1 + r2 / n2) * (sum / (4.0 * b));
        let f = grad_b * (self.v0_over_sigma * (-(b - contact) / self.sigma).exp());
        // The other is in view when the direction toward it (−f) is within the half-angle.
        let in_view = e.dot(&(-f)) >= f.norm() * self.cos_half_fov;
        if in_view { f } else { f * self.out_of_view }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Segment;
    use throng_shared::config::Config;

    fn config() -> PedestrianConfig {
        Config::default().pedestrians
    }

    fn corridor(width: f64) -> StaticMap {
        StaticMap::new(vec![
            Segment::new(-50.0, -width / 2.0, 50.0, -width / 2.0),
            Segment::new(-50.0, width / 2.0, 50.0, width / 2.0),
        ])
    }

    #[test]
    fn a_lone_pedestrian_relaxes_to_its_desired_speed_with_time_constant_tau() {
        let cfg = config();
        let mut crowd = Crowd::new(&cfg, &Config::default().crowd);
        crowd.push(Vec2::new(0.0, 0.0), Vec2::new(1000.0, 0.0), 1.34);
        let dt = 0.001;
        let map = StaticMap::new(Vec::new());
        // After one τ the speed is (1 − 1/e) of the desired speed.
        let steps = (helbing_molnar::TAU / dt).round() as usize;
        for _ in 0..steps {
            crowd.step(dt, None, &map);
        }
        let expected = 1.34 * (1.0 - (-1.0f64).exp());
        let speed = crowd.velocity[0].norm();
        assert!(
            (speed - expected).abs() / expected < 0.05,
            "{speed} vs {expected}"
        );
        for _ in 0..10 * steps {
            crowd.step(dt, None, &map);
        }
        assert!((crowd.velocity[0].norm() - 1.34).abs() / 1.34 < 0.01);
    }

    #[test]
    fn two_pedestrians_walking_head_on_in_a_corridor_pass_without_contact() {
        let cfg = config();
        let map = corridor(3.0);
        let mut crowd = Crowd::new(&cfg, &Config::default().crowd);
        crowd.push(Vec2::new(-6.0, 0.05), Vec2::new(20.0, 0.05), 1.3);
        crowd.push(Vec2::new(6.0, -0.05), Vec2::new(-20.0, -0.05), 1.3);
        let mut min_gap = f64::INFINITY;
        for _ in 0..400 {
            crowd.step(0.05, None, &map);
            let gap = (crowd.position[0] - crowd.position[1]).norm() - 2.0 * cfg.radius;
            min_gap = min_gap.min(gap);
        }
        assert!(min_gap > 0.0, "they touched: min gap {min_gap}");
        // And they did pass each other.
        assert!(crowd.position[0].x > 6.0 && crowd.position[1].x < -6.0);
    }

    #[test]
    fn a_pedestrian_overtakes_the_slow_visible_robot_without_contact() {
        let cfg = config();
        let map = corridor(4.0);
        let mut crowd = Crowd::new(&cfg, &Config::default().crowd);
        // Slightly off the robot's line: exactly behind it, symmetry leaves no side to pass on.
        crowd.push(Vec2::new(-5.0, 0.1), Vec2::new(40.0, 0.1), 1.5);
        let robot_radius = 0.3;
        let mut robot = Body {
            position: Vec2::new(0.0, 0.0),
            velocity: Vec2::new(0.4, 0.0),
            radius: robot_radius,
        };
        let mut min_gap = f64::INFINITY;
        for _ in 0..600 {
            crowd.step(0.05, Some(robot), &map);
            robot.position += robot.velocity * 0.05;
            let gap = (crowd.position[0] - robot.position).norm() - cfg.radius - robot_radius;
            min_gap = min_gap.min(gap);
        }
        assert!(min_gap > 0.0, "contact: min gap {min_gap}");
        assert!(
            crowd.position[0].x > robot.position.x + 2.0,
            "did not overtake"
        );
    }

    #[test]
    fn walls_push_and_hold_pedestrians_back() {
        let cfg = config();
        let map = corridor(2.0);
        let mut crowd = Crowd::new(&cfg, &Config::default().crowd);
        // Aimed at the wall.
        crowd.push(Vec2::new(0.0, 0.0), Vec2::new(0.0, 100.0), 1.8);
        for _ in 0..400 {
            crowd.step(0.05, None, &map);
            assert!(crowd.position[0].y <= 1.0 - cfg.radius + 1e-9);
        }
    }

    fn orca_crowd() -> Crowd {
        let mut crowd = Config::default().crowd;
        crowd.model = CrowdModel::Orca;
        Crowd::new(&config(), &crowd)
    }

    /// The smallest edge-to-edge gap between any two pedestrians.
    fn min_pair_gap(crowd: &Crowd) -> f64 {
        let mut gap = f64::INFINITY;
        for a in 0..crowd.len() {
            for b in a + 1..crowd.len() {
                let d = (crowd.position[a] - crowd.position[b]).norm();
                gap = gap.min(d - 2.0 * crowd.radius());
            }
        }
        gap
    }

    #[test]
    fn orca_pedestrians_never_overlap_in_random_circle_crossings() {
        // CrowdNav's hardest case for reciprocal avoidance: everyone crossing the centre of a
        // circle at once, at 5, 10 and 20 people, from jittered starts to jittered goals, for
        // 80 s each.
        let map = StaticMap::new(Vec::new());
        for seed in 0..20u64 {
            let mut rng = throng_shared::seed::Rng::new(seed);
            let people = [5, 10, 20][seed as usize % 3];
            let mut crowd = orca_crowd();
            for i in 0..people {
                let angle =
                    std::f64::consts::TAU * (i as f64 + 0.3 * rng.uniform()) / people as f64;
                let (sin, cos) = angle.sin_cos();
                let jitter = Vec2::new(rng.range(-0.2, 0.2), rng.range(-0.2, 0.2));
                let start = Vec2::new(4.0 * cos, 4.0 * sin);
                crowd.push(start, -start + jitter, 1.0);
            }
            assert!(
                min_pair_gap(&crowd) > 0.0,
                "seed {seed}: overlapping starts"
            );
            for step in 0..1600 {
                crowd.step(0.05, None, &map);
                let gap = min_pair_gap(&crowd);
                assert!(
                    gap >= -1e-9,
                    "seed {seed}, step {step}: overlap of {:.2e} m",
                    -gap
                );
                for v in &crowd.velocity {
                    assert!(v.norm() <= 1.0 + 1e-9, "faster than the preferred speed");
                }
            }
            // CrowdNav's five get across; ten or twenty, all aiming at the centre, can jam there
            // and circle slowly for a minute or more (ORCA's known reciprocal deadlock: the
            // RVO2 library does the same).
            for a in 0..crowd.len() {
                if people > 5 {
                    break;
                }
                let left = (crowd.goal[a] - crowd.position[a]).norm();
                assert!(
                    left < 0.5,
                    "seed {seed}: pedestrian {a} is {left:.2} m short"
                );
            }
        }
    }

    #[test]
    fn orca_pedestrians_pass_the_visible_robot_and_keep_off_the_walls() {
        let map = corridor(3.0);
        let mut crowd = orca_crowd();
        crowd.push(Vec2::new(-5.0, 0.05), Vec2::new(40.0, 0.05), 1.0);
        let mut robot = Body {
            position: Vec2::new(0.0, 0.0),
            velocity: Vec2::new(-0.3, 0.0),
            radius: 0.3,
        };
        let mut min_gap = f64::INFINITY;
        for _ in 0..600 {
            crowd.step(0.05, Some(robot), &map);
            robot.position += robot.velocity * 0.05;
            let gap = (crowd.position[0] - robot.position).norm() - 0.6;
            min_gap = min_gap.min(gap);
            assert!(crowd.position[0].y.abs() <= 1.5 - crowd.radius() + 1e-9);
        }
        assert!(min_gap > 0.0, "contact: min gap {min_gap}");
        assert!(crowd.position[0].x > robot.position.x + 2.0, "did not pass");
    }
}
