//! One environment: a scenario with its crowd, the robot, its laser and its observation, stepped
//! one control step at a time. An episode is a pure function of its seed and the commands.
//!
//! A step: the robot and the pedestrians advance together in `pedestrians.substeps` sub-steps
//! (collisions and arrival are checked after each), the laser scans, the observation stacks the
//! new scan over older ones (`laser.frame_interval` steps apart), and the reward and the
//! episode's statistics are updated. Nothing is allocated per step.
//!
//! An environment holds one world (a scenario with its crowd, visibility and limits), or with
//! `[mix]` several, and lays each episode in one of them, drawn by weight from the episode's
//! seed; the robot, laser and reward are the same in every world.

use crate::sim::conduct::{Conduct, Person, RobotStep};
use crate::sim::crowd::{Body, Crowd};
use crate::sim::geometry::{Vec2, rotate};
use crate::sim::laser::{Disc, Laser};
use crate::sim::reward::{StepEvents, reward};
use crate::sim::robot::{Command, Robot};
use crate::sim::scenario::Scenario;
use throng_shared::config::{Config, RewardConfig};
use throng_shared::run::DISCOMFORT_DISTANCE;
use throng_shared::seed::{Rng, mix64};
use throng_shared::wire::{FRAMES, MAX_BEAMS, Observation, Outcome, STATE_DIM, state};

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

/// CrowdNav++'s discomfort distance (edge to edge): its "intrusion ratio" is the share of an
/// episode's steps closer than this.
pub const INTRUSION_DISTANCE: f64 = 0.25;

impl EpisodeSummary {
    /// The statistics of an episode that starts with `min_gap` to the nearest of
    /// `pedestrians` people.
    fn start(min_gap: f64, pedestrians: u32, straight: f64) -> Self {
        Self {
            steps: 0,
            total_reward: 0.0,
            path_length: 0.0,
            min_gap,
            discomfort_steps: 0,
            danger_steps: 0,
            danger_gap_sum: 0.0,
            intrusion_steps: 0,
            conduct: Conduct::start(straight),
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
    /// Steps with a person within CrowdNav++'s discomfort distance, [`INTRUSION_DISTANCE`].
    pub intrusion_steps: u32,
    /// The field's measures of the robot's motion (SPL, irregularity, jerk, time to collision,
    /// intrusions by whom, time stalled).
    pub conduct: Conduct,
    /// The ending, once there is one.
    pub outcome: Option<Outcome>,
    /// Pedestrians in the episode.
    pub pedestrians: u32,
}

/// One world an environment lays episodes in: a scenario with its crowd and its limits.
#[derive(Debug, Clone)]
struct World {
    scenario: Scenario,
    crowd: Crowd,
    robot_visible: bool,
    substeps: u32,
    max_steps: u32,
    goal_tolerance: f64,
    goal_tolerance_ped: f64,
    /// A mixture's world: its crowd range and weight (`[mix]`); none for the only world.
    mix: Option<([usize; 2], f64)>,
}

impl World {
    fn new(config: &Config, mix: Option<([usize; 2], f64)>) -> Self {
        let episode = &config.episode;
        Self {
            scenario: Scenario::new(config),
            crowd: Crowd::new(&config.pedestrians, &config.crowd),
            robot_visible: config.scenario.robot_visible,
            substeps: config.pedestrians.substeps,
            max_steps: (episode.max_time / episode.step_time).round() as u32,
            goal_tolerance: episode.goal_tolerance,
            goal_tolerance_ped: config.pedestrians.goal_tolerance,
            mix,
        }
    }
}

/// The scans of the last `(FRAMES - 1) * interval + 1` control steps, from which an
/// observation stacks every `interval`-th (`laser.frame_interval`), the newest last.
#[derive(Debug, Clone)]
struct ScanHistory {
    scans: Vec<[u16; MAX_BEAMS]>,
    ids: Vec<u64>,
    /// The slot of the newest scan.
    newest: usize,
    interval: usize,
}

impl ScanHistory {
    fn new(interval: usize) -> Self {
        let len = (FRAMES - 1) * interval + 1;
        Self {
            scans: vec![[0; MAX_BEAMS]; len],
            ids: vec![0; len],
            newest: 0,
            interval,
        }
    }

    /// At an episode's start: `observation`'s newest frame becomes every step's scan, so that
    /// the first scan fills every frame.
    fn start(&mut self, observation: &mut Observation) {
        self.scans.fill(observation.scans[FRAMES - 1]);
        self.ids.fill(observation.scan_ids[FRAMES - 1]);
        self.stack_into(observation);
    }

    /// After a step: keeps `observation`'s newest frame as the newest scan.
    fn push(&mut self, observation: &mut Observation) {
        self.newest = (self.newest + 1) % self.scans.len();
        self.scans[self.newest] = observation.scans[FRAMES - 1];
        self.ids[self.newest] = observation.scan_ids[FRAMES - 1];
        self.stack_into(observation);
    }

    /// Writes `observation`'s older frames from the history.
    fn stack_into(&self, observation: &mut Observation) {
        let len = self.scans.len();
        for f in 0..FRAMES - 1 {
            let back = (FRAMES - 1 - f) * self.interval;
            let slot = (self.newest + len - back) % len;
            observation.scans[f] = self.scans[slot];
            observation.scan_ids[f] = self.ids[slot];
        }
    }
}

/// Mixed into an episode's seed for the generator that draws its world and crowd size.
const WORLD_STREAM: u64 = 0x776f_726c_645f_6d69;

/// One simulated environment.
#[derive(Debug, Clone)]
pub struct Env {
    step_time: f64,
    reward: RewardConfig,
    worlds: Vec<World>,
    /// The world of the current episode.
    world: usize,
    robot: Robot,
    goal: Vec2,
    laser: Laser,
    /// The crowd size of the following episodes (a mixture's cap).
    pedestrians: usize,
    rng: Rng,
    seed: u64,
    observation: Observation,
    history: ScanHistory,
    scan: [f32; MAX_BEAMS],
    discs: Vec<Disc>,
    near: Vec<u32>,
    distance: f64,
    summary: EpisodeSummary,
}

impl Env {
    /// An environment of `config` (of its `[mix]`'s worlds, if any); call [`Env::reset`]
    /// before stepping.
    pub fn new(config: &Config) -> Self {
        let pedestrians = config.scenario.pedestrians;
        let worlds: Vec<World> = if config.mix.worlds.is_empty() {
            vec![World::new(config, None)]
        } else {
            config
                .mix
                .worlds
                .iter()
                .map(|w| World::new(&w.apply(config), Some((w.pedestrians, w.weight))))
                .collect()
        };
        Self {
            step_time: config.episode.step_time,
            reward: config.reward.clone(),
            worlds,
            world: 0,
            robot: Robot::new(&config.robot, Vec2::zeros(), 0.0),
            goal: Vec2::zeros(),
            laser: Laser::new(&config.laser),
            pedestrians,
            rng: Rng::new(0),
            seed: 0,
            observation: Observation {
                scans: [[0; MAX_BEAMS]; FRAMES],
                scan_ids: [0; FRAMES],
                state: [0.0; STATE_DIM],
            },
            history: ScanHistory::new(config.laser.frame_interval),
            scan: [0.0; MAX_BEAMS],
            discs: Vec::with_capacity(pedestrians + 1),
            near: Vec::new(),
            distance: 0.0,
            summary: EpisodeSummary::start(f64::INFINITY, 0, 0.0),
        }
    }

    /// Sets the crowd size of the following episodes (the curriculum); in a mixture, the most
    /// any world's draw may give.
    pub fn set_pedestrians(&mut self, n: usize) {
        self.pedestrians = n;
    }

    /// The world and crowd size of the episode of `seed`: the only world with the set crowd,
    /// or a mixture's world drawn by weight with its crowd drawn from its range (capped).
    fn draw_world(&self, seed: u64) -> (usize, usize) {
        if self.worlds.len() == 1 && self.worlds[0].mix.is_none() {
            return (0, self.pedestrians);
        }
        let mut rng = Rng::new(mix64(seed ^ WORLD_STREAM));
        let total: f64 = self.worlds.iter().filter_map(|w| w.mix).map(|m| m.1).sum();
        let mut at = rng.range(0.0, total);
        let mut index = self.worlds.len() - 1;
        for (i, w) in self.worlds.iter().enumerate() {
            let weight = w.mix.map_or(0.0, |m| m.1);
            if at < weight {
                index = i;
                break;
            }
            at -= weight;
        }
        let [lo, hi] = self.worlds[index].mix.map_or([0, 0], |m| m.0);
        let n = lo + rng.below((hi - lo + 1) as u64) as usize;
        (index, n.min(self.pedestrians))
    }

    /// Starts the episode of `seed` and returns its first observation.
    pub fn reset(&mut self, seed: u64) -> &Observation {
        self.seed = seed;
        self.rng = Rng::new(seed);
        let (world, pedestrians) = self.draw_world(seed);
        self.world = world;
        let w = &mut self.worlds[world];
        let layout = w.scenario.spawn(&mut self.rng, pedestrians, &mut w.crowd);
        self.robot.place(layout.start, layout.heading);
        self.goal = layout.goal;
        self.distance = (self.goal - self.robot.position).norm();
        self.summary =
            EpisodeSummary::start(self.min_gap(), self.crowd().len() as u32, self.distance);
        self.scan_into_newest_frame();
        self.history.start(&mut self.observation);
        self.write_state();
        &self.observation
    }

    /// Advances one control step under `command`. Must not be called after the episode ended.
    pub fn step(&mut self, command: Command) -> StepResult {
        debug_assert!(
            self.summary.outcome.is_none(),
            "step after the episode ended"
        );
        let (substeps, goal_tolerance, max_steps) = {
            let w = &self.worlds[self.world];
            (w.substeps, w.goal_tolerance, w.max_steps)
        };
        let dt = self.step_time / f64::from(substeps);
        let before = self.robot.position;
        let mut outcome = None;
        for _ in 0..substeps {
            self.robot.step(command, dt);
            let w = &mut self.worlds[self.world];
            let body = w.robot_visible.then(|| Body {
                position: self.robot.position,
                velocity: self.robot.world_velocity(),
                radius: self.robot.radius(),
            });
            w.crowd.step(dt, body, w.scenario.map());
            self.retarget_pedestrians();
            outcome = self.collision();
            // The waypoint counts as reached when the robot passes within the tolerance at any
            // sub-step, not only where the control step happens to end (at 1.2 m/s a 0.25 s
            // step covers the whole 0.3 m tolerance).
            if outcome.is_none() && (self.goal - self.robot.position).norm() <= goal_tolerance {
                outcome = Some(Outcome::Success);
            }
            if outcome.is_some() {
                break;
            }
        }
        self.summary.steps += 1;
        let distance = (self.goal - self.robot.position).norm();
        if outcome.is_none() && self.summary.steps >= max_steps {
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
        let previous = std::mem::replace(&mut self.distance, distance);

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
        if min_gap < INTRUSION_DISTANCE {
            s.intrusion_steps += 1;
        }
        let crowd = &self.worlds[self.world].crowd;
        s.conduct.step(
            self.step_time,
            RobotStep {
                position: self.robot.position,
                velocity: self.robot.world_velocity(),
                distance: [previous, distance],
            },
            self.goal,
            self.robot.radius(),
            crowd
                .position
                .iter()
                .zip(&crowd.velocity)
                .map(|(&position, &velocity)| Person { position, velocity }),
            crowd.radius(),
            DISCOMFORT_DISTANCE,
        );
        s.outcome = outcome;

        self.scan_into_newest_frame();
        self.history.push(&mut self.observation);
        self.write_state();
        StepResult { reward: r, outcome }
    }

    /// Seconds per control step.
    pub fn step_time(&self) -> f64 {
        self.step_time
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
        &self.worlds[self.world].crowd
    }

    /// The waypoint.
    pub fn goal(&self) -> Vec2 {
        self.goal
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.worlds[self.world].scenario
    }

    /// The laser.
    pub fn laser(&self) -> &Laser {
        &self.laser
    }

    /// The latest scan in metres (one value per beam).
    pub fn scan(&self) -> &[f32] {
        &self.scan[..self.laser.beams()]
    }

    /// Pedestrians that reached their goal walk on to their next one, or are replaced by new
    /// ones where the scenario says so.
    fn retarget_pedestrians(&mut self) {
        let w = &mut self.worlds[self.world];
        for i in 0..w.crowd.len() {
            if (w.crowd.goal[i] - w.crowd.position[i]).norm() < w.goal_tolerance_ped {
                if w.scenario.replaces_arrivals() {
                    let (robot, goal) = (self.robot.position, self.goal);
                    w.scenario
                        .replace(&mut self.rng, &mut w.crowd, i, robot, goal);
                } else {
                    w.crowd.goal[i] = w.scenario.next_goal(w.crowd.goal[i], &mut self.rng);
                }
            }
        }
    }

    /// The collision the robot is in, if any: a wall first, then the first person touched.
    fn collision(&mut self) -> Option<Outcome> {
        let p = self.robot.position;
        let r = self.robot.radius();
        let w = &self.worlds[self.world];
        let map = w.scenario.map();
        map.near(p, r, &mut self.near);
        if map.nearest(p, &self.near).is_some_and(|(d, _)| d < r) {
            return Some(Outcome::WallCollision);
        }
        let contact = r + w.crowd.radius();
        let velocity = self.robot.world_velocity();
        let crowd = &w.crowd;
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
        let crowd = self.crowd();
        let contact = self.robot.radius() + crowd.radius();
        crowd
            .position
            .iter()
            .map(|q| (q - self.robot.position).norm() - contact)
            .fold(f64::INFINITY, f64::min)
    }

    fn scan_into_newest_frame(&mut self) {
        self.discs.clear();
        let w = &self.worlds[self.world];
        let radius = w.crowd.radius();
        self.discs.extend(
            w.crowd
                .position
                .iter()
                .map(|&center| Disc { center, radius }),
        );
        self.laser.scan(
            self.robot.position,
            self.robot.heading,
            &self.discs,
            w.scenario.map(),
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
        let s = &mut self.observation.state;
        s[state::GOAL_DISTANCE] = (distance / self.laser.max_range()) as f32;
        s[state::GOAL_BEARING] = cos as f32;
        s[state::GOAL_BEARING + 1] = sin as f32;
        s[state::NEAR_GOAL] = (cos * near) as f32;
        s[state::NEAR_GOAL + 1] = (sin * near) as f32;
        s[state::VELOCITY] = (v.vx / limits.max_speed) as f32;
        s[state::VELOCITY + 1] = (v.vy / limits.max_speed) as f32;
        s[state::VELOCITY + 2] = turn as f32;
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
    fn crowdnav_plus_has_20_humans_a_robot_of_one_metre_per_second_and_195_steps() {
        use throng_shared::config::Protocol;
        let config = Protocol::CrowdNavPlus.apply(&Config::default());
        config.validate().unwrap();
        assert_eq!(config.robot.max_speed, 1.0);
        assert_eq!(
            Protocol::CrowdNav.apply(&Config::default()).robot.max_speed,
            1.0
        );
        let mut env = Env::new(&config);
        env.reset(1);
        assert_eq!(env.crowd().len(), 20);
        assert!(env.scenario().map().segments().is_empty());
        // A robot that stays home in an empty arena times out at step 195 (48.75 s).
        let mut empty = config.clone();
        empty.scenario.pedestrians = 0;
        let trace = run(&mut Env::new(&empty), 1, Command::default(), 1000);
        assert_eq!(trace.len(), 195);
        assert_eq!(trace.last().unwrap().1.outcome, Some(Outcome::Timeout));
    }

    #[test]
    fn a_mixture_draws_each_episodes_world_and_crowd_from_its_seed() {
        let config = Config::from_toml(
            "[scenario]\npedestrians = 12\n[mix]\nworlds = [\n{ protocol = \"crowdnav-plus\", pedestrians = [20, 20], weight = 1.0 },\n{ protocol = \"hallway\", pedestrians = [3, 6], weight = 1.0 },\n]\n",
            "t",
        )
        .unwrap();
        let mut env = Env::new(&config);
        let (mut arena, mut hallway) = (0, 0);
        for seed in 0..60 {
            env.reset(seed);
            let walls = !env.scenario().map().segments().is_empty();
            let n = env.crowd().len();
            if walls {
                hallway += 1;
                assert!((3..=6).contains(&n), "{n}");
            } else {
                arena += 1;
                // 20 drawn, capped at the 12 of the set crowd.
                assert_eq!(n, 12);
            }
            let first = *env.observation();
            assert_eq!(*env.reset(seed), first);
        }
        assert!(arena > 15 && hallway > 15, "{arena} {hallway}");
        // The curriculum's empty stage empties every world.
        env.set_pedestrians(0);
        for seed in 0..10 {
            env.reset(seed);
            assert_eq!(env.crowd().len(), 0);
        }
        let bad = Config::from_toml(
            "[mix]\nworlds = [{ protocol = \"crowdnav\", pedestrians = [5, 2], weight = 1.0 }]\n",
            "t.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(bad.contains("t.toml: `mix.worlds[0].pedestrians`"), "{bad}");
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

    #[test]
    fn the_observation_stacks_scans_frame_interval_steps_apart() {
        let config = Config::from_toml("[laser]\nframe_interval = 2\n", "t").unwrap();
        let mut env = Env::new(&config);
        let mut newest = vec![*env.reset(4)];
        for t in 1..=6usize {
            env.step(Command {
                vx: 0.5,
                vy: 0.0,
                omega: 0.0,
            });
            let observation = *env.observation();
            newest.push(observation);
            for f in 0..FRAMES {
                // Frame f is step t - (FRAMES - 1 - f) * 2's scan, the first before step 0.
                let at = t.saturating_sub((FRAMES - 1 - f) * 2);
                let scan = newest[at];
                assert_eq!(
                    observation.scan_ids[f],
                    scan.scan_ids[FRAMES - 1],
                    "t {t} f {f}"
                );
                assert_eq!(observation.scans[f], scan.scans[FRAMES - 1], "t {t} f {f}");
            }
        }
        assert_ne!(newest[6].scans[0], newest[6].scans[2], "the robot moved");
    }
}
