//! The reports each process writes at exit (`reports/<role>.json`), and the summary `actor
//! eval` writes: structs that both sides share, so a renamed field fails to compile.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// The replay server's report: its `replay-stats` counters at exit.
pub use crate::wire::ReplayStats as ReplayReport;

/// A process of a run: its name in logs, reports, `pids.json` and iceoryx2 nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The replay server.
    ReplayServer,
    /// The learner.
    Learner,
    /// Actor `i`.
    Actor(u32),
    /// The greedy evaluator.
    Evaluator,
    /// The bridge to the other hosts of the run (`supervisor link`).
    Link,
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Role::ReplayServer => f.write_str("replay-server"),
            Role::Learner => f.write_str("learner"),
            Role::Actor(i) => write!(f, "actor-{i}"),
            Role::Evaluator => f.write_str("evaluator"),
            Role::Link => f.write_str("link"),
        }
    }
}

/// A report a process writes at exit, tied to the role that writes it.
pub trait Report: Serialize + for<'de> Deserialize<'de> {}

/// The counters an actor reports (`reports/actor-<id>.json` at exit).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ActorReport {
    /// The actor.
    pub actor_id: u32,
    /// Its incarnation.
    pub incarnation: u64,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Episodes that reached the waypoint.
    pub successes: u64,
    /// Transitions handed to the transitions service (sealed into numbered batches).
    pub transitions_sent: u64,
    /// Batches sealed.
    pub batches_sent: u64,
    /// Transitions dropped because the retry buffer overflowed while no replay server listened.
    pub transitions_dropped: u64,
    /// Weights versions loaded.
    pub weights_loaded: u64,
    /// Weights messages refused (wrong layout, length or checksum).
    pub weights_rejected: u64,
    /// The version acting at exit.
    pub weights_version: u64,
    /// Mean number of versions the acting weights were behind when new ones were pulled.
    pub mean_weights_lag: f64,
    /// Seconds spent blocked sending (back-pressure).
    pub send_wait: f64,
    /// Env steps per second over the run.
    pub steps_per_second: f64,
    /// Lockstep rounds completed.
    pub rounds: u64,
    /// Env steps whose transitions were never sent: the steps pending in the n-step buffers
    /// when a lockstep run ended (its last round was complete without them). Asynchronous
    /// actors send those at exit, truncated. env_steps = transitions_sent + this.
    pub transitions_held_at_exit: u64,
}

/// What the learner reports at exit (`reports/learner.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerReport {
    /// Updates performed, including before a resume.
    pub updates: u64,
    /// Updates performed by this process.
    pub updates_this_run: u64,
    /// Latest weights version published.
    pub weights_version: u64,
    /// Episodes reported by the actors.
    pub episodes: u64,
    /// Share of this process's time spent waiting for batches.
    pub data_wait: f64,
    /// Updates per second in this process.
    pub updates_per_second: f64,
    /// The update count of the checkpoint this process resumed from (0: a fresh start).
    pub resumed_from: u64,
}

/// What a bridge between hosts reports at exit (`reports/link.json`): what it published here
/// from the other host, and what it refused.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    /// Whether the link spoke mutual TLS with the run's keys (false: plain TCP, `--insecure`).
    pub secure: bool,
    /// Messages published into this host's services.
    pub delivered: u64,
    /// Messages of the wrong size.
    pub malformed: u64,
    /// Learner host: batches an actor host sent for actor ids that are not its own.
    pub foreign_actor_ids: u64,
    /// Actor host: weights whose signature did not verify.
    pub forged_weights: u64,
    /// Actor host: weights sealed before weights already taken (replays).
    pub stale_weights: u64,
    /// Learner host: TLS handshakes its listener refused (peers without a certificate of the
    /// run's CA), as Zenoh logged them.
    #[serde(default)]
    pub refused_handshakes: u64,
}

impl Report for ActorReport {}
impl Report for LinkReport {}
impl Report for LearnerReport {}
impl Report for ReplayReport {}
impl Report for EvalSummary {}

/// Why a run file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RunFileError {
    /// The file is missing or unreadable.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not what its writer writes.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the field's path.
        message: String,
    },
}

/// The table `actor eval` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// What was evaluated.
    pub policy: String,
    /// The scenario.
    pub scenario: String,
    /// Pedestrians per episode.
    pub pedestrians: usize,
    /// How they move ("social_force" or "orca").
    pub crowd: String,
    /// Whether they see the robot.
    pub robot_visible: bool,
    /// Episodes.
    pub episodes: usize,
    /// The evaluation seed.
    pub seed: u64,
    /// Share that reached the waypoint.
    pub success_rate: f64,
    /// Its 95 % confidence interval (Wilson).
    pub success_rate_ci95: [f64; 2],
    /// Share that ended in a collision with a person (both kinds).
    pub person_collision_rate: f64,
    /// Its 95 % confidence interval (Wilson).
    pub person_collision_rate_ci95: [f64; 2],
    /// … of which the robot ran into the person.
    pub robot_at_fault_rate: f64,
    /// … of which a person walked into a still or retreating robot.
    pub struck_from_behind_rate: f64,
    /// Share that hit a wall or obstacle.
    pub wall_collision_rate: f64,
    /// Share that ran out of time.
    pub timeout_rate: f64,
    /// Its 95 % confidence interval (Wilson).
    pub timeout_rate_ci95: [f64; 2],
    /// Mean seconds to the waypoint, over successes.
    pub mean_time_to_goal: Option<f64>,
    /// Its 95 % confidence interval (percentile bootstrap over the successes).
    pub mean_time_to_goal_ci95: Option<[f64; 2]>,
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Share of all steps with a person's edge within `DISCOMFORT_DISTANCE`.
    pub discomfort_frequency: f64,
    /// CrowdNav's discomfort: the share of all steps with a person's edge within 0.2 m.
    pub danger_frequency: f64,
    /// CrowdNav's "average min separate distance in danger": the mean smallest gap over
    /// those steps.
    pub mean_gap_in_danger: Option<f64>,
    /// CrowdNav++'s "average intrusion ratio": the mean over episodes of the share of an
    /// episode's steps with a person's edge within 0.25 m.
    pub intrusion_ratio: f64,
    /// Mean over episodes (with people) of the smallest edge gap to a person.
    pub mean_min_gap: Option<f64>,
    /// Mean path length over successes.
    pub mean_path_length: Option<f64>,
    /// The field's measures (defined in docs/METRICS.md and `actor/src/sim/conduct.rs`), each
    /// a mean over episodes: success weighted by path length.
    pub spl: f64,
    /// Angle between the robot's velocity and the direction to its waypoint (rad).
    pub path_irregularity: f64,
    /// The robot's acceleration |a| (m/s²): each episode's mean, and each episode's largest.
    pub mean_acceleration: f64,
    /// … each episode's largest, averaged.
    pub max_acceleration: f64,
    /// The robot's jerk |j| (m/s³): each episode's mean.
    pub mean_jerk: f64,
    /// … each episode's largest, averaged.
    pub max_jerk: f64,
    /// The least time to collision of each episode (constant velocities), averaged over the
    /// episodes that had one (s).
    pub min_time_to_collision: Option<f64>,
    /// Share of all steps with a person inside 0.5 m that the robot approached …
    pub intrusions_robot_approached: f64,
    /// … and that the person approached.
    pub intrusions_person_approached: f64,
    /// Seconds per episode in which the robot closed less than 0.1 m/s toward its waypoint.
    pub time_stalled: f64,
}

impl EvalSummary {
    /// The table as text.
    pub fn table(&self) -> String {
        let opt =
            |v: Option<f64>, unit: &str| v.map_or("-".to_string(), |v| format!("{v:.2} {unit}"));
        let pct = |v: f64| format!("{:.1}%", 100.0 * v);
        let pct_ci = |v: f64, [lo, hi]: [f64; 2]| {
            format!("{} [{:.1}, {:.1}]", pct(v), 100.0 * lo, 100.0 * hi)
        };
        let time = match (self.mean_time_to_goal, self.mean_time_to_goal_ci95) {
            (Some(t), Some([lo, hi])) => format!("{t:.2} s [{lo:.2}, {hi:.2}]"),
            _ => "-".to_string(),
        };
        let rows = [
            (
                "success rate",
                pct_ci(self.success_rate, self.success_rate_ci95),
            ),
            (
                "person collisions",
                pct_ci(self.person_collision_rate, self.person_collision_rate_ci95),
            ),
            ("  robot at fault", pct(self.robot_at_fault_rate)),
            ("  struck from behind", pct(self.struck_from_behind_rate)),
            ("wall collisions", pct(self.wall_collision_rate)),
            (
                "timeouts",
                pct_ci(self.timeout_rate, self.timeout_rate_ci95),
            ),
            ("mean time to goal", time),
            ("mean return", format!("{:.2}", self.mean_return)),
            ("discomfort frequency", pct(self.discomfort_frequency)),
            ("  within 0.2 m (CrowdNav)", pct(self.danger_frequency)),
            ("  mean gap there", opt(self.mean_gap_in_danger, "m")),
            ("  within 0.25 m (CrowdNav++)", pct(self.intrusion_ratio)),
            ("mean minimum gap", opt(self.mean_min_gap, "m")),
            ("mean path length", opt(self.mean_path_length, "m")),
            ("SPL", format!("{:.3}", self.spl)),
            (
                "path irregularity",
                format!("{:.3} rad", self.path_irregularity),
            ),
            (
                "acceleration mean / max",
                format!(
                    "{:.2} / {:.2} m/s²",
                    self.mean_acceleration, self.max_acceleration
                ),
            ),
            (
                "jerk mean / max",
                format!("{:.1} / {:.1} m/s³", self.mean_jerk, self.max_jerk),
            ),
            (
                "min time to collision",
                opt(self.min_time_to_collision, "s"),
            ),
            (
                "intrusions: robot / person",
                format!(
                    "{} / {}",
                    pct(self.intrusions_robot_approached),
                    pct(self.intrusions_person_approached)
                ),
            ),
            ("time stalled", format!("{:.2} s", self.time_stalled)),
        ];
        let mut out = format!(
            "policy {} | scenario {} | {} pedestrians ({}, robot {}) | {} episodes | seed {}\n",
            self.policy,
            self.scenario,
            self.pedestrians,
            self.crowd,
            if self.robot_visible {
                "visible"
            } else {
                "invisible"
            },
            self.episodes,
            self.seed
        );
        for (name, value) in rows {
            out.push_str(&format!("  {name:<28} {value:>22}\n"));
        }
        out.push_str("  [95 % confidence intervals: Wilson for rates, bootstrap for means]\n");
        out
    }
}
