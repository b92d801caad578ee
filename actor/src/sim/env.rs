//! One environment: a scenario with its crowd, the robot, its laser and its observation, stepped
//! one control step at a time. An episode is a pure function of its seed and the commands.
//!
//! A step: the robot and the pedestrians advance together in `pedestrians.substeps` sub-steps
//! (collisions and arrival are checked after each), the laser scans, the observation shifts in the new
//! scan, and the reward and the episode's statistics are updated. Nothing is allocated per step.

use crate::sim::crowd::{Body, Crowd};
use crate::sim::geometry::{Vec2, rotate};
use crate::sim::laser::{Disc, Laser};
use crate::sim::reward::{StepEvents, reward};
use crate::sim::robot::{Command, Robot};
use crate::sim::scenario::Scenario;
use throng_shared::config::{Config, EpisodeConfig, RewardConfig};
use throng_shared::run::DISCOMFORT_DISTANCE;
use throng_shared::seed::{Rng, mix64};
use throng_shared::wire::{FRAMES, MAX_BEAMS, Observation, Outcome, STATE_DIM};

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// The step's reward.
    pub reward: f64,
    /// How the episode ended, if it did in this step.
    pub outcome: Option<Outcome>,
}

impl StepResult {
    /// Whether the next observation is terminal (no bootstrapping): arrival or a collision.
    pub fn terminal(&self) -> bool {
        self.outcome.is_some_and(|o| o != Outcome::Timeout)
    }
}

/// CrowdNav's discomfort distance (edge to edge): its "frequency of being in danger" counts
/// the steps closer than this.
pub const DANGER_DISTANCE: f64 = 0.2;

impl EpisodeSummary {
    /// The statistics of an episode that starts with `min_gap` to the nearest of
    /// `pedestrians` people.
    fn start(min_gap: f64, pedestrians: u32) -> Self {
        Self {
            steps: 0,
            total_reward: 0.0,
            path_length: 0.0,
            min_gap,
            discomfort_steps: 0,
            danger_steps: 0,
            danger_gap_sum: 0.0,
            outcome: None,
            pedestrians,
        }
    }
}

/// Statistics of the current (or just finished) episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSummary {
    /// Control steps taken.
    pub steps: u32,
    /// Sum of rewards.
    pub total_reward: f64,
    /// Metres travelled by the robot.
    pub path_length: f64,
    /// Smallest edge-to-edge gap to a person (infinite with nobody around).
    pub min_gap: f64,
    /// Steps with a person within [`DISCOMFORT_DISTANCE`] (not the reward's distance).
    pub discomfort_steps: u32,
    /// Steps with a person within CrowdNav's discomfort distance, [`DANGER_DISTANCE`].
    pub danger_steps: u32,
    /// The sum over those steps of the smallest gap.
    pub danger_gap_sum: f64,
    /// The ending, once there is one.
    pub outcome: Option<Outcome>,
    /// Pedestrians in the episode.
    pub pedestrians: u32,
}

/// One simulated environment.
#[derive(Debug, Clone)]
pub struct Env {
    episode: EpisodeConfig,
    reward: RewardConfig,
    substeps: u32,
    max_steps: u32,
    robot_visible: bool,
    scenario: Scenario,
    crowd: Crowd,
    robot: Robot,
    goal: Vec2,
    laser: Laser,
    pedestrians: usize,
    goal_tolerance_ped: f64,
    rng: Rng,
    seed: u64,
    observation: Observation,
    scan: [f32; MAX_BEAMS],
    discs: Vec<Disc>,
    near: Vec<u32>,
    distance: f64,
    summary: EpisodeSummary,
}

impl Env {
    /// An environment of `config`; call [`Env::reset`] before stepping.
    pub fn new(config: &Config) -> Self {
        let scenario = Scenario::new(config);
        let pedestrians = config.scenario.pedestrians;
        let episode = config.episode.clone();
        let max_steps = (episode.max_time / episode.step_time).round() as u32;
        Self {
            reward: config.reward.clone(),
            substeps: config.pedestrians.substeps,
            max_steps,
            robot_visible: config.scenario.robot_visible,
            crowd: Crowd::new(&config.pedestrians, &config.crowd),
            robot: Robot::new(&config.robot, Vec2::zeros(), 0.0),
            goal: Vec2::zeros(),
            laser: Laser::new(&config.laser),
            pedestrians,
            goal_tolerance_ped: config.pedestrians.goal_tolerance,
            rng: Rng::new(0),
            seed: 0,
            observation: Observation {
                scans: [[0; MAX_BEAMS]; FRAMES],
                scan_ids: [0; FRAMES],
                state: [0.0; STATE_DIM],
            },
            scan: [0.0; MAX_BEAMS],
            discs: Vec::with_capacity(pedestrians + 1),
            near: Vec::new(),
            distance: 0.0,
            summary: EpisodeSummary::start(f64::INFINITY, 0),
            episode,
            scenario,
        }
    }

    /// Sets the crowd size of the following episodes (the curriculum).
    pub fn set_pedestrians(&mut self, n: usize) {
        self.pedestrians = n;
    }

    /// Starts the episode of `seed` and returns its first observation.
    pub fn reset(&mut self, seed: u64) -> &Observation {
        self.seed = seed;
        self.rng = Rng::new(seed);
        let layout = self
            .scenario
            .spawn(&mut self.rng, self.pedestrians, &mut self.crowd);
        self.robot.place(layout.start, layout.heading);
        self.goal = layout.goal;
        self.distance = (self.goal - self.robot.position).norm();
        self.summary = EpisodeSummary::start(self.min_gap(), self.crowd.len() as u32);
        self.scan_into_newest_frame();
        let newest = self.observation.scans[FRAMES - 1];
        let id = self.observation.scan_ids[FRAMES - 1];
        for f in 0..FRAMES - 1 {
            self.observation.scans[f] = newest;
            self.observation.scan_ids[f] = id;
        }
        self.write_state();
        &self.observation
    }

    /// Advances one control step under `command`. Must not be called after the episode ended.
    pub fn step(&mut self, command: Command) -> StepResult {
        debug_assert!(
            self.summary.outcome.is_none(),
            "step after the episode ended"
        );
        let dt = self.episode.step_time / f64::from(self.substeps);
        let before = self.robot.position;
        let mut outcome = None;
        for _ in 0..self.substeps {
            self.robot.step(command, dt);
            let body = self.robot_visible.then(|| Body {
                position: self.robot.position,
                velocity: self.robot.world_velocity(),
                radius: self.robot.radius(),
            });
            self.crowd.step(dt, body, self.scenario.map());
            self.retarget_pedestrians();
            outcome = self.collision();
            // The waypoint counts as reached when the robot passes within the tolerance at any
            // sub-step, not only where the control step happens to end (at 1.2 m/s a 0.25 s
            // step covers the whole 0.3 m tolerance).
            if outcome.is_none()
                && (self.goal - self.robot.position).norm() <= self.episode.goal_tolerance
            {
                outcome = Some(Outcome::Success);
            }
            if outcome.is_some() {
                break;
            }
        }
        self.summary.steps += 1;
        let distance = (self.goal - self.robot.position).norm();
        if outcome.is_none() && self.summary.steps >= self.max_steps {
            outcome = Some(Outcome::Timeout);
        }
        let min_gap = self.min_gap();
        let r = reward(
            &self.reward,
            &StepEvents {
                progress: self.distance - distance,
                min_gap,
                outcome,
            },
        );
        self.distance = distance;

        let s = &mut self.summary;
        s.total_reward += r;
        s.path_length += (self.robot.position - before).norm();
        s.min_gap = s.min_gap.min(min_gap);
        if min_gap < DISCOMFORT_DISTANCE {
            s.discomfort_steps += 1;
        }
        if min_gap < DANGER_DISTANCE {
            s.danger_steps += 1;
            s.danger_gap_sum += min_gap;
        }
        s.outcome = outcome;

        self.observation.scans.copy_within(1.., 0);
        self.observation.scan_ids.copy_within(1.., 0);
        self.scan_into_newest_frame();
        self.write_state();
        StepResult { reward: r, outcome }
    }

    /// Seconds per control step.
    pub fn step_time(&self) -> f64 {
        self.episode.step_time
    }

    /// The current observation.
    pub fn observation(&self) -> &Observation {
        &self.observation
    }

    /// The current episode's statistics.
    pub fn summary(&self) -> &EpisodeSummary {
        &self.summary
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The pedestrians.
    pub fn crowd(&self) -> &Crowd {
        &self.crowd
    }

    /// The waypoint.
    pub fn goal(&self) -> Vec2 {
        self.goal
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The laser.
    pub fn laser(&self) -> &Laser {
        &self.laser
    }

    /// The latest scan in metres (one value per beam).
    pub fn scan(&self) -> &[f32] {
        &self.scan[..self.laser.beams()]
    }

    /// Pedestrians that reached their goal walk on to their next one.
    fn retarget_pedestrians(&mut self) {
        for i in 0..self.crowd.len() {
            if (self.crowd.goal[i] - self.crowd.position[i]).norm() < self.goal_tolerance_ped {
                self.crowd.goal[i] = self.scenario.next_goal(self.crowd.goal[i], &mut self.rng);
            }
        }
    }

    /// The collision the robot is in, if any: a wall first, then the first person touched.
    fn collision(&mut self) -> Option<Outcome> {
        let p = self.robot.position;
        let r = self.robot.radius();
        let map = self.scenario.map();
        map.near(p, r, &mut self.near);
        if map.nearest(p, &self.near).is_some_and(|(d, _)| d < r) {
            return Some(Outcome::WallCollision);
        }
        let contact = r + self.crowd.radius();
        let velocity = self.robot.world_velocity();
        let crowd = &self.crowd;
        crowd
            .position
            .iter()
            .zip(&crowd.velocity)
            .find_map(|(q, person_velocity)| {
                let d = q - p;
                let dist = d.norm();
                (dist < contact).then(|| blame(velocity, *person_velocity, d))
            })
    }

    /// Edge-to-edge gap between the robot and the nearest person.
    fn min_gap(&self) -> f64 {
        let contact = self.robot.radius() + self.crowd.radius();
        self.crowd
            .position
            .iter()
            .map(|q| (q - self.robot.position).norm() - contact)
            .fold(f64::INFINITY, f64::min)
    }

    fn scan_into_newest_frame(&mut self) {
        self.discs.clear();
        let radius = self.crowd.radius();
        self.discs.extend(
            self.crowd
                .position
                .iter()
                .map(|&center| Disc { center, radius }),
        );
        self.laser.scan(
            self.robot.position,
            self.robot.heading,
            &self.discs,
            self.scenario.map(),
            &mut self.rng,
            &mut self.scan,
        );
        let frame = &mut self.observation.scans[FRAMES - 1];
        for (mm, &r) in frame.iter_mut().zip(&self.scan[..self.laser.beams()]) {
            // Ranges are within [0, max_range] and max_range < 65.5 m (validated).
            *mm = (r * 1000.0).round() as u16;
        }
        self.observation.scan_ids[FRAMES - 1] =
            mix64(self.seed ^ u64::from(self.summary.steps).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    }

    fn write_state(&mut self) {
        let limits = self.robot.limits();
        let to_goal = rotate(self.goal - self.robot.position, -self.robot.heading);
        let distance = to_goal.norm();
        let (cos, sin) = if distance > 1e-9 {
            (to_goal.x / distance, to_goal.y / distance)
        } else {
            (1.0, 0.0)
        };
        let v = self.robot.velocity;
        let turn = if limits.max_turn_rate > 0.0 {
            v.omega / limits.max_turn_rate
        } else {
            0.0
        };
        // The goal vector clipped to 1 m: near the goal, where arriving is decided, it moves by
        // the metre while distance / max range moves by the tenth of one.
        let near = distance.min(1.0);
        self.observation.state = [
            (distance / self.laser.max_range()) as f32,
            cos as f32,
            sin as f32,
            (cos * near) as f32,
            (sin * near) as f32,
            (v.vx / limits.max_speed) as f32,
            (v.vy / limits.max_speed) as f32,
            turn as f32,
        ];
    }
}

/// Who caused a contact between the robot (velocity `robot`) and a person (velocity `person`)
/// at `offset` from the robot: whoever closes the gap faster along the contact normal. The
/// robot is at fault (`PersonCollision`) when it moves toward the person and faster than the
/// person moves toward it; otherwise the person walked into it (`StruckFromBehind`), so a
/// running pedestrian hitting a nearly stopped robot is the pedestrian's doing, and a robot at
/// rest is never at fault.
pub fn blame(robot: Vec2, person: Vec2, offset: Vec2) -> Outcome {
    let norm = offset.norm();
    if norm <= 1e-12 {
        return Outcome::StruckFromBehind;
    }
    let normal = offset / norm;
    let robot_closing = robot.dot(&normal);
    let person_closing = -person.dot(&normal);
    if robot_closing > 0.0 && robot_closing > person_closing {
        Outcome::PersonCollision
    } else {
        Outcome::StruckFromBehind
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        env: &mut Env,
        seed: u64,
        command: Command,
        steps: usize,
    ) -> Vec<(Observation, StepResult)> {
        env.reset(seed);
        let mut trace = Vec::new();
        for _ in 0..steps {
            let result = env.step(command);
            trace.push((*env.observation(), result));
            if result.outcome.is_some() {
                break;
            }
        }
        trace
    }

    #[test]
    fn the_same_seed_gives_the_same_episode_and_another_seed_another() {
        let config = Config::default();
        let mut env = Env::new(&config);
        let forward = Command {
            vx: 0.8,
            vy: 0.1,
            omega: 0.0,
        };
        let a = run(&mut env, 5, forward, 200);
        let b = run(&mut env, 5, forward, 200);
        let c = run(&mut env, 6, forward, 200);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn driving_straight_at_the_goal_arrives_and_earns_the_arrival_reward() {
        let config = Config::from_toml("[scenario]\npedestrians = 0\n", "t").unwrap();
        let mut env = Env::new(&config);
        env.reset(1);
        let mut last = None;
        for _ in 0..1000 {
            let to_goal = rotate(env.goal() - env.robot().position, -env.robot().heading);
            let v = to_goal.normalize() * config.robot.max_speed.min(to_goal.norm() / 0.1);
            let result = env.step(Command {
                vx: v.x,
                vy: v.y,
                omega: 0.0,
            });
            if result.outcome.is_some() {
                last = Some(result);
                break;
            }
        }
        let last = last.expect("episode ended");
        assert_eq!(last.outcome, Some(Outcome::Success));
        assert!(last.reward > config.reward.arrival * 0.9);
        let s = env.summary();
        // Progress paid about the start distance in total.
        let expected = config.reward.arrival
            + config.reward.progress * (s.path_length - config.episode.goal_tolerance)
            + config.reward.time_penalty * f64::from(s.steps);
        assert!(
            (s.total_reward - expected).abs() < 0.3,
            "{} vs {expected}",
            s.total_reward
        );
    }

    #[test]
    fn driving_into_the_wall_ends_in_a_wall_collision() {
        let config = Config::from_toml("[scenario]\npedestrians = 0\n", "t").unwrap();
        let mut env = Env::new(&config);
        let left = Command {
            vx: 0.0,
            vy: 1.2,
            omega: 0.0,
        };
        let trace = run(&mut env, 2, left, 100);
        let (_, last) = trace.last().unwrap();
        assert_eq!(last.outcome, Some(Outcome::WallCollision));
        assert!(last.reward <= config.reward.wall_collision);
        assert!(last.terminal());
    }

    #[test]
    fn standing_still_in_a_crowd_gets_struck_from_behind_or_times_out() {
        let config = Config::default();
        let mut env = Env::new(&config);
        let mut outcomes = std::collections::HashSet::new();
        for seed in 0..20 {
            let trace = run(&mut env, seed, Command::default(), 1000);
            outcomes.insert(trace.last().unwrap().1.outcome.unwrap());
        }
        // A robot that never moves is never at fault.
        assert!(
            !outcomes.contains(&Outcome::PersonCollision),
            "{outcomes:?}"
        );
        assert!(!outcomes.contains(&Outcome::WallCollision), "{outcomes:?}");
        assert!(!outcomes.contains(&Outcome::Success), "{outcomes:?}");
    }

    #[test]
    fn discomfort_steps_count_within_half_a_metre_whatever_the_rewards_distance() {
        let summary = |distance: f64| {
            let mut config = Config::default();
            config.reward.discomfort_distance = distance;
            let mut env = Env::new(&config);
            run(&mut env, 7, Command::default(), 1000);
            *env.summary()
        };
        let (default, wider) = (summary(0.5), summary(2.0));
        assert!(default.discomfort_steps > 0, "{default:?}");
        assert_eq!(default.discomfort_steps, wider.discomfort_steps);
        // The wider penalty is paid, the yardstick stays.
        assert!(wider.total_reward < default.total_reward);
    }

    #[test]
    fn no_pedestrian_leaves_the_hallway_in_10000_steps() {
        let config = Config::default();
        let mut env = Env::new(&config);
        env.reset(3);
        let h = &config.scenario.hallway;
        let r = config.pedestrians.radius;
        // The robot stays home (invisible would be easier; visible is the default).
        for step in 0..10_000 {
            if env.step(Command::default()).outcome.is_some() {
                env.reset(3 + step);
            }
            for p in &env.crowd().position {
                assert!(p.x >= r - 1e-6 && p.x <= h.length - r + 1e-6, "x {p}");
                assert!(p.y.abs() <= h.width / 2.0 - r + 1e-6, "y {p}");
            }
        }
    }

    #[test]
    fn blame_goes_to_whoever_closes_the_gap_faster() {
        let ahead = Vec2::new(0.5, 0.0); // the person is 0.5 m in front of the robot
        // A running pedestrian hits a robot creeping toward them: the pedestrian's doing.
        assert_eq!(
            blame(Vec2::new(0.1, 0.0), Vec2::new(-2.0, 0.0), ahead),
            Outcome::StruckFromBehind
        );
        // The robot drives into a person walking slowly toward it: the robot's.
        assert_eq!(
            blame(Vec2::new(1.2, 0.0), Vec2::new(-0.5, 0.0), ahead),
            Outcome::PersonCollision
        );
        // The robot catches up with a slower person walking away: the robot's.
        assert_eq!(
            blame(Vec2::new(1.2, 0.0), Vec2::new(0.8, 0.0), ahead),
            Outcome::PersonCollision
        );
        // A faster person catches up with the robot from behind: theirs.
        assert_eq!(
            blame(
                Vec2::new(0.6, 0.0),
                Vec2::new(1.5, 0.0),
                Vec2::new(-0.5, 0.0)
            ),
            Outcome::StruckFromBehind
        );
        // Sideways motion does not close the gap.
        assert_eq!(
            blame(Vec2::new(0.0, 1.2), Vec2::new(-0.3, 0.0), ahead),
            Outcome::StruckFromBehind
        );
    }

    #[test]
    fn the_observation_stacks_the_last_scans() {
        let config = Config::default();
        let mut env = Env::new(&config);
        let first = *env.reset(4);
        assert!(first.scans.iter().all(|f| *f == first.scans[0]));
        assert!(first.scan_ids.iter().all(|&id| id == first.scan_ids[0]));
        env.step(Command {
            vx: 1.0,
            vy: 0.0,
            omega: 0.0,
        });
        let second = *env.observation();
        assert_eq!(second.scans[0], first.scans[2]);
        assert_eq!(second.scans[1], first.scans[2]);
        assert_eq!(second.scan_ids[1], first.scan_ids[2]);
        assert_ne!(second.scan_ids[2], first.scan_ids[2]);
        // Goal straight ahead-ish, distance normalised by the laser range.
        assert!(second.state[0] > 1.0 && second.state[1] > 0.9);
    }
}
