//! Pedestrians moving by the Helbing–Molnár (1995) social force model.
//!
//! Each pedestrian α relaxes toward its desired velocity v⁰_α e_α with time constant τ, is
//! repelled by every other body β (pedestrians, and the robot when they can see it) through the
//! elliptical potential V(b) = V0 exp(−b/σ), where 2b = √((|r| + |r − s e_β|)² − s²) with
//! r = r_α − r_β and s = |v_β| Δt the other's step, and by walls through U(d) = U0 exp(−d/R).
//! Forces from bodies outside the field of view (200°) are weighted by 0.5. Speeds are capped at
//! 1.3 × the desired speed. The defaults are those of PySocialForce and svenkreiss/socialforce.
//!
//! Where this differs from the paper:
//! 1. Interactions beyond `interaction_range` (3 m) are skipped; the force there is < 1e-3 m/s².
//! 2. The potential is taken over edge-to-edge distances: b is reduced by the sum of the two
//!    bodies' radii (so b is the gap between the discs when the other stands still). The 1995
//!    model treats people as points; with σ 0.3 m its push at a centre distance of 0.6 m (two
//!    0.3 m discs touching) is under 1 m/s², and discs walk through each other head-on.
//! 3. Walls are also hard constraints: a pedestrian pushed within its radius of a segment is put
//!    back on the surface and loses the velocity component into it (the potential alone keeps
//!    them off walls at our speeds; the constraint makes it a guarantee).

use crate::geometry::{StaticMap, Vec2};
use throng_shared::config::PedestrianConfig;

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
    force: Vec<Vec2>,
    near: Vec<u32>,
    params: ForceParams,
}

/// The model's constants, pre-computed from the configuration.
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

impl Crowd {
    /// An empty crowd with the model of `config`.
    pub fn new(config: &PedestrianConfig) -> Self {
        Self {
            position: Vec::new(),
            velocity: Vec::new(),
            goal: Vec::new(),
            desired_speed: Vec::new(),
            force: Vec::new(),
            near: Vec::new(),
            params: ForceParams {
                radius: config.radius,
                tau: config.tau,
                v0_over_sigma: config.v0 / config.sigma,
                sigma: config.sigma,
                step_time: config.step_time_ellipse,
                u0_over_r: config.u0 / config.wall_range,
                wall_range: config.wall_range,
                cos_half_fov: (config.fov_deg.to_radians() / 2.0).cos(),
                out_of_view: config.out_of_view_factor,
                max_speed_factor: config.max_speed_factor,
                range2: config.interaction_range * config.interaction_range,
                range: config.interaction_range,
            },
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

    /// Advances every pedestrian by `dt`, reacting to each other, to `robot` (if given) and to
    /// the walls of `map`. All forces are computed from the state at the start of the step.
    pub fn step(&mut self, dt: f64, robot: Option<Body>, map: &StaticMap) {
        let p = self.params;
        let n = self.len();
        self.force.clear();
        for a in 0..n {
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

            for b in 0..n {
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
            self.force.push(f);
        }

        for a in 0..n {
            let mut v = self.velocity[a] + self.force[a] * dt;
            let cap = p.max_speed_factor * self.desired_speed[a];
            let speed = v.norm();
            if speed > cap {
                v *= cap / speed;
            }
            let mut pos = self.position[a] + v * dt;
            // Hard wall constraint (see the module docs).
            map.near(pos, p.radius, &mut self.near);
            for &i in &self.near {
                let q = map.segments()[i as usize].closest_point(pos);
                let d_vec = pos - q;
                let d = d_vec.norm();
                if d < p.radius && d > 1e-12 {
                    let normal = d_vec / d;
                    pos = q + normal * p.radius;
                    let into = v.dot(&normal);
                    if into < 0.0 {
                        v -= normal * into;
                    }
                }
            }
            self.position[a] = pos;
            self.velocity[a] = v;
        }
    }
}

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
    use crate::geometry::Segment;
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
        let mut crowd = Crowd::new(&cfg);
        crowd.push(Vec2::new(0.0, 0.0), Vec2::new(1000.0, 0.0), 1.34);
        let dt = 0.001;
        let map = StaticMap::new(Vec::new());
        // After one τ the speed is (1 − 1/e) of the desired speed.
        let steps = (cfg.tau / dt).round() as usize;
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
        let mut crowd = Crowd::new(&cfg);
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
        let mut crowd = Crowd::new(&cfg);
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
        let mut crowd = Crowd::new(&cfg);
        // Aimed at the wall.
        crowd.push(Vec2::new(0.0, 0.0), Vec2::new(0.0, 100.0), 1.8);
        for _ in 0..400 {
            crowd.step(0.05, None, &map);
            assert!(crowd.position[0].y <= 1.0 - cfg.radius + 1e-9);
        }
    }
}
