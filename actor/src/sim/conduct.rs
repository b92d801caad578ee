//! The field's measures of how the robot moved among people (Francis et al. 2023, "Principles
//! and Guidelines for Evaluating Social Robot Navigation Algorithms"; SocNavBench), accumulated
//! step by step from the robot's and the people's states, allocation-free. Definitions (the
//! one place they are made; docs/METRICS.md repeats them for readers):
//!
//! - **SPL**: success weighted by path length, S · ℓ / max(p, ℓ), with ℓ the straight line from
//!   start to waypoint and p the path driven (Anderson et al. 2018); 0 for a failure.
//! - **Path irregularity**: the mean, over steps in which the robot moves, of the angle between
//!   its velocity and the direction to its waypoint (radians; 0 = straight at it).
//! - **Acceleration, jerk**: |Δv| / Δt and |Δa| / Δt of the robot's world velocity between
//!   control steps (the first step's acceleration from rest counts; its jerk does not); mean
//!   over steps and maximum, m/s² and m/s³.
//! - **Minimum time to collision**: the least, over steps and people, of the time until the
//!   two discs would touch if both kept their velocities (∞ when no one is on a collision
//!   course; 0 in contact).
//! - **Intrusions by whom**: steps with a person inside the personal space (edge gap under
//!   `DISCOMFORT_DISTANCE`, 0.5 m), split by who closed the gap faster along the line between
//!   them, the robot or the person (as collisions are blamed, `env::blame`): the robot
//!   approaching the person, or the person approaching the robot.
//! - **Time stalled**: seconds in which the robot closed the distance to its waypoint by less
//!   than [`STALL_SPEED`] × Δt (failure to progress).

use crate::sim::geometry::Vec2;

/// Progress toward the waypoint below this speed counts as stalled (m/s).
pub const STALL_SPEED: f64 = 0.1;

/// Running sums of one episode's measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conduct {
    /// Straight line from start to waypoint (m).
    pub straight: f64,
    /// Steps in which the robot moved (the irregularity's denominator).
    pub moving_steps: u32,
    /// Sum of the irregularity angles of those steps (rad).
    pub irregularity_sum: f64,
    /// Steps with an acceleration (all steps).
    pub accel_steps: u32,
    /// Sum and maximum of |a| (m/s²).
    pub accel_sum: f64,
    /// Largest |a|.
    pub accel_max: f64,
    /// Steps with a jerk (all but the first).
    pub jerk_steps: u32,
    /// Sum of |j| (m/s³).
    pub jerk_sum: f64,
    /// Largest |j|.
    pub jerk_max: f64,
    /// Least time to collision (s).
    pub min_ttc: f64,
    /// Steps with a person in the personal space that the robot approached.
    pub intrusions_by_robot: u32,
    /// … that the person approached.
    pub intrusions_by_person: u32,
    /// Seconds without progress.
    pub stalled_time: f64,
    last_velocity: Vec2,
    last_accel: Option<Vec2>,
}

/// One person as the measures see them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Person {
    /// Centre.
    pub position: Vec2,
    /// Velocity.
    pub velocity: Vec2,
}

/// The robot's state after a step, as the measures see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotStep {
    /// Centre after the step.
    pub position: Vec2,
    /// World velocity after the step.
    pub velocity: Vec2,
    /// Distance to the waypoint before and after the step.
    pub distance: [f64; 2],
}

impl Conduct {
    /// The sums at the start of an episode whose waypoint is `straight` metres away, the robot
    /// at rest.
    pub fn start(straight: f64) -> Self {
        Self {
            straight,
            moving_steps: 0,
            irregularity_sum: 0.0,
            accel_steps: 0,
            accel_sum: 0.0,
            accel_max: 0.0,
            jerk_steps: 0,
            jerk_sum: 0.0,
            jerk_max: 0.0,
            min_ttc: f64::INFINITY,
            intrusions_by_robot: 0,
            intrusions_by_person: 0,
            stalled_time: 0.0,
            last_velocity: Vec2::zeros(),
            last_accel: None,
        }
    }

    /// Adds a step of `dt` seconds: the robot (radius `robot_radius`) after it, heading for
    /// `goal`, among `people` of radius `person_radius`; `personal_space` is the edge gap
    /// that counts as an intrusion.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        dt: f64,
        robot: RobotStep,
        goal: Vec2,
        robot_radius: f64,
        people: impl Iterator<Item = Person>,
        person_radius: f64,
        personal_space: f64,
    ) {
        let v = robot.velocity;
        let to_goal = goal - robot.position;
        if v.norm() > 1e-6 && to_goal.norm() > 1e-9 {
            let cos = v.dot(&to_goal) / (v.norm() * to_goal.norm());
            self.irregularity_sum += cos.clamp(-1.0, 1.0).acos();
            self.moving_steps += 1;
        }
        let accel = (v - self.last_velocity) / dt;
        self.accel_steps += 1;
        self.accel_sum += accel.norm();
        self.accel_max = self.accel_max.max(accel.norm());
        if let Some(last) = self.last_accel {
            let jerk = ((accel - last) / dt).norm();
            self.jerk_steps += 1;
            self.jerk_sum += jerk;
            self.jerk_max = self.jerk_max.max(jerk);
        }
        self.last_velocity = v;
        self.last_accel = Some(accel);
        if robot.distance[0] - robot.distance[1] < STALL_SPEED * dt {
            self.stalled_time += dt;
        }
        let contact = robot_radius + person_radius;
        let mut intruder: Option<(f64, Person)> = None;
        for person in people {
            let offset = person.position - robot.position;
            self.min_ttc =
                self.min_ttc
                    .min(time_to_collision(offset, v - person.velocity, contact));
            let gap = offset.norm() - contact;
            if gap < personal_space && intruder.is_none_or(|(g, _)| gap < g) {
                intruder = Some((gap, person));
            }
        }
        if let Some((_, person)) = intruder {
            let offset = person.position - robot.position;
            let normal = offset / offset.norm().max(1e-12);
            let robot_closing = v.dot(&normal);
            let person_closing = -person.velocity.dot(&normal);
            if robot_closing > 0.0 && robot_closing > person_closing {
                self.intrusions_by_robot += 1;
            } else {
                self.intrusions_by_person += 1;
            }
        }
    }

    /// SPL of the episode, which drove `path` metres and did (`success`) or did not arrive.
    pub fn spl(&self, success: bool, path: f64) -> f64 {
        if success {
            self.straight / path.max(self.straight).max(1e-12)
        } else {
            0.0
        }
    }

    /// Mean path irregularity (rad); 0 when the robot never moved.
    pub fn irregularity(&self) -> f64 {
        self.irregularity_sum / f64::from(self.moving_steps.max(1))
    }

    /// Mean |a| (m/s²).
    pub fn mean_accel(&self) -> f64 {
        self.accel_sum / f64::from(self.accel_steps.max(1))
    }

    /// Mean |j| (m/s³).
    pub fn mean_jerk(&self) -> f64 {
        self.jerk_sum / f64::from(self.jerk_steps.max(1))
    }
}

/// The time until discs `contact` apart (sum of radii) touch, one at `offset` from the other
/// and approaching at `closing` (the first's velocity minus the second's): the least t ≥ 0
/// with |offset − closing · t| = contact; 0 in contact, ∞ if they never touch.
pub fn time_to_collision(offset: Vec2, closing: Vec2, contact: f64) -> f64 {
    let c = offset.norm_squared() - contact * contact;
    if c <= 0.0 {
        return 0.0;
    }
    let a = closing.norm_squared();
    let b = offset.dot(&closing);
    if a < 1e-12 || b <= 0.0 {
        return f64::INFINITY;
    }
    let disc = b * b - a * c;
    if disc < 0.0 {
        return f64::INFINITY;
    }
    (b - disc.sqrt()) / a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(position: [f64; 2], velocity: [f64; 2], distance: [f64; 2]) -> RobotStep {
        RobotStep {
            position: Vec2::new(position[0], position[1]),
            velocity: Vec2::new(velocity[0], velocity[1]),
            distance,
        }
    }

    #[test]
    fn time_to_collision_of_hand_computed_cases() {
        // 5 m apart centre to centre, 0.6 m contact, closing at 2 m/s head-on: (5 - 0.6) / 2.
        let t = time_to_collision(Vec2::new(5.0, 0.0), Vec2::new(2.0, 0.0), 0.6);
        assert!((t - 2.2).abs() < 1e-12, "{t}");
        // Moving apart, or passing 1 m to the side of a 0.6 m contact: never.
        assert!(time_to_collision(Vec2::new(5.0, 0.0), Vec2::new(-1.0, 0.0), 0.6).is_infinite());
        assert!(time_to_collision(Vec2::new(5.0, 1.0), Vec2::new(1.0, 0.0), 0.6).is_infinite());
        // Offset (3, 0.36): touches when |x| reaches sqrt(0.36 - 0.1296) = 0.48 → t = 2.52 s.
        let t = time_to_collision(Vec2::new(3.0, 0.36), Vec2::new(1.0, 0.0), 0.6);
        assert!((t - 2.52).abs() < 1e-9, "{t}");
        assert_eq!(
            time_to_collision(Vec2::new(0.5, 0.0), Vec2::new(0.0, 0.0), 0.6),
            0.0
        );
    }

    /// One 1 s step of the robot toward `goal` with nobody around.
    fn alone(c: &mut Conduct, robot: RobotStep, goal: [f64; 2]) {
        c.step(
            1.0,
            robot,
            Vec2::new(goal[0], goal[1]),
            0.3,
            std::iter::empty(),
            0.3,
            0.5,
        );
    }

    #[test]
    fn a_straight_run_at_constant_speed_has_spl_one_and_no_irregularity_or_jerk() {
        // Start at the origin, goal 4 m ahead; 1 m/s from the first 1 s step on.
        let mut c = Conduct::start(4.0);
        for k in 0..4 {
            let x = f64::from(k + 1);
            alone(
                &mut c,
                step([x, 0.0], [1.0, 0.0], [4.0 - x + 1.0, 4.0 - x]),
                [4.0, 0.0],
            );
        }
        assert_eq!(c.spl(true, 4.0), 1.0);
        assert_eq!(c.spl(false, 4.0), 0.0);
        // A detour: 5 m driven for 4 straight.
        assert!((c.spl(true, 5.0) - 0.8).abs() < 1e-12);
        // The last step stands on the goal: no direction, not counted.
        assert_eq!(c.moving_steps, 3);
        assert_eq!(c.irregularity(), 0.0);
        // 1 m/s² on the first step, then none: mean 0.25, max 1; jerk -1 once of three.
        assert!((c.mean_accel() - 0.25).abs() < 1e-12 && c.accel_max == 1.0);
        assert!((c.mean_jerk() - 1.0 / 3.0).abs() < 1e-12 && c.jerk_max == 1.0);
        assert_eq!(c.stalled_time, 0.0);
        assert!(c.min_ttc.is_infinite());
    }

    #[test]
    fn sideways_driving_is_irregular_and_waiting_is_stalled() {
        let mut c = Conduct::start(4.0);
        // Driving at right angles to the goal for 2 s, then standing for 1 s.
        alone(&mut c, step([0.0, 1.0], [0.0, 1.0], [4.0, 4.1]), [4.0, 1.0]);
        alone(&mut c, step([0.0, 2.0], [0.0, 1.0], [4.1, 4.4]), [4.0, 2.0]);
        alone(&mut c, step([0.0, 2.0], [0.0, 0.0], [4.4, 4.4]), [4.0, 2.0]);
        assert!((c.irregularity() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(c.stalled_time, 3.0);
    }

    #[test]
    fn intrusions_go_to_whoever_closes_the_gap() {
        let mut c = Conduct::start(10.0);
        let robot = step([0.0, 0.0], [1.0, 0.0], [10.0, 9.0]);
        let goal = Vec2::new(10.0, 0.0);
        // 0.9 m centre to centre: a 0.3 m gap, inside 0.5 m. A person standing still: the robot's
        // doing; a person walking at it faster than the robot drives: theirs.
        let still = Person {
            position: Vec2::new(0.9, 0.0),
            velocity: Vec2::zeros(),
        };
        c.step(1.0, robot, goal, 0.3, [still].into_iter(), 0.3, 0.5);
        let running = Person {
            position: Vec2::new(0.9, 0.0),
            velocity: Vec2::new(-2.0, 0.0),
        };
        c.step(1.0, robot, goal, 0.3, [running].into_iter(), 0.3, 0.5);
        // Far away: no intrusion.
        let far = Person {
            position: Vec2::new(5.0, 3.0),
            velocity: Vec2::zeros(),
        };
        c.step(1.0, robot, goal, 0.3, [far].into_iter(), 0.3, 0.5);
        assert_eq!((c.intrusions_by_robot, c.intrusions_by_person), (1, 1));
        // Head-on at 3 m/s closing with 0.3 m of gap: 0.1 s.
        assert!((c.min_ttc - 0.1).abs() < 1e-12, "{}", c.min_ttc);
    }
}
