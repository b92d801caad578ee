//! The wire types: plain `#[repr(C)]` data of fixed size that travels through iceoryx2's shared
//! memory between processes.
//!
//! Rules on every type here: fixed size, explicit discriminants for anything enum-like (carried
//! as `u32`), no pointers, and a layout pinned by a test. A change of any layout bumps
//! [`LAYOUT_VERSION`], which every transition batch carries and the replay server checks.
//!
//! The types that cross hosts (`supervisor link`) are also [`Pod`]: no padding, so every byte
//! is a field's and a value can travel as its bytes ([`bytemuck::bytes_of`], [`copy_parts`]).

use std::mem::MaybeUninit;

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// Version of the transition layout; the replay server refuses batches with another.
/// 2: the state vector gained the clipped goal vector (8 values; 1 had 6).
pub const LAYOUT_VERSION: u32 = 2;
/// Largest number of beams a scan can have on the wire (360° at 1°).
pub const MAX_BEAMS: usize = 360;
/// Scans stacked into one observation (oldest first).
pub const FRAMES: usize = 3;
/// Length of the observation's state vector: goal distance / max range, cos and sin of the
/// goal bearing, the goal vector in the robot frame with its length clipped to 1 m (metres:
/// fine near the goal, where the distance feature barely changes), and the body-frame velocity
/// (v_x, v_y, ω) in units of its limits.
pub const STATE_DIM: usize = 8;

/// Where each feature sits in [`Observation::state`]: the one layout the simulator writes and
/// the learner's task reads.
pub mod state {
    /// The goal distance over the laser's range.
    pub const GOAL_DISTANCE: usize = 0;
    /// The goal bearing's cos and sin, at this index and the next.
    pub const GOAL_BEARING: usize = 1;
    /// The goal vector in the robot frame, its length clipped to 1 m (x, y).
    pub const NEAR_GOAL: usize = 3;
    /// The body-frame velocity (v_x, v_y, ω) over its limits.
    pub const VELOCITY: usize = 5;
}
/// Length of a continuous command (v_x, v_y, ω), in units of the robot's limits.
pub const ACTION_DIM: usize = 3;
/// Transitions in one `transitions` message.
pub const TRANSITIONS_PER_BATCH: usize = 32;
/// `Transition::action_index` of a continuous-action transition.
pub const NO_ACTION_INDEX: u32 = u32::MAX;
/// `Transition::priority` when the actor computed none: the replay uses its current maximum.
pub const NO_PRIORITY: f32 = -1.0;

/// The largest priority |δ| the replay accepts or stores. This task's returns are tens at most,
/// so a larger |δ| is a fault; one unbounded value would inflate the replay's maximum priority,
/// which every new transition without a priority receives, for ever.
pub const MAX_PRIORITY: f32 = 1.0e4;

/// What the robot perceives at one control step: the last [`FRAMES`] laser scans and its goal
/// and velocity.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct Observation {
    /// Ranges in millimetres, `scans[FRAMES - 1]` the newest; beams past the configured count
    /// are 0. At an episode's start the first scan fills every frame.
    pub scans: [[u16; MAX_BEAMS]; FRAMES],
    /// Identity of each frame's scan, unique within a run: equal ids mean the same scan, so a
    /// consumer may store a scan shared by consecutive observations once.
    pub scan_ids: [u64; FRAMES],
    /// See [`STATE_DIM`].
    pub state: [f32; STATE_DIM],
}

impl Observation {
    /// All zeros.
    pub const ZERO: Observation = Observation {
        scans: [[0; MAX_BEAMS]; FRAMES],
        scan_ids: [0; FRAMES],
        state: [0.0; STATE_DIM],
    };
}

/// One n-step transition (s_t, a_t, R_t, γ^k, s_{t+k}), k ≤ n, assembled on the actor.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct Transition {
    /// s_t.
    pub obs: Observation,
    /// s_{t+k}; when `discount` is 0 (terminal) it is the final observation, never bootstrapped.
    pub next_obs: Observation,
    /// The command a_t in units of the limits, each component in [-1, 1]; unused ones 0.
    pub action: [f32; ACTION_DIM],
    /// Index into the discrete grid, or [`NO_ACTION_INDEX`] for a continuous action.
    pub action_index: u32,
    /// R_t = Σ_{i<k} γ^i r_{t+i}.
    pub reward: f32,
    /// γ^k when s_{t+k} is not terminal, 0 when it is.
    pub discount: f32,
    /// The actor's initial priority |δ| (Ape-X), or [`NO_PRIORITY`].
    pub priority: f32,
    /// k, the number of rewards summed into `reward`.
    pub steps: u32,
}

impl Transition {
    /// All zeros (and no priority).
    pub const ZERO: Transition = Transition {
        obs: Observation::ZERO,
        next_obs: Observation::ZERO,
        action: [0.0; ACTION_DIM],
        action_index: 0,
        reward: 0.0,
        discount: 0.0,
        priority: NO_PRIORITY,
        steps: 0,
    };
}

/// Flag of [`TransitionBatch::flags`]: the last batch of the actor's lockstep round.
pub const END_OF_ROUND: u32 = 1;

/// One `transitions` message: up to [`TRANSITIONS_PER_BATCH`] transitions from one actor.
#[derive(Debug, Clone, Copy, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct TransitionBatch {
    /// Must equal [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// The sending actor.
    pub actor_id: u32,
    /// A number fixed for one run of an actor process; a new one (a restart) restarts `sequence`.
    pub incarnation: u64,
    /// Consecutive per actor incarnation from 0, so the receiver can count gaps.
    pub sequence: u64,
    /// Transitions this incarnation sent before this batch: the receiver counts any it never
    /// got as lost.
    pub sent_before: u64,
    /// Version of the weights that chose the actions.
    pub policy_version: u64,
    /// Lockstep round (0 in asynchronous mode).
    pub round: u64,
    /// Valid entries of `transitions`.
    pub len: u32,
    /// [`END_OF_ROUND`] or 0.
    pub flags: u32,
    /// The transitions; entries past `len` are unspecified.
    pub transitions: [Transition; TRANSITIONS_PER_BATCH],
}

impl TransitionBatch {
    /// A batch of `actor_id` in its life `incarnation` holding nothing yet (sequence 0, policy
    /// version 0, every transition zero), boxed: it is 140 KB.
    pub fn empty(actor_id: u32, incarnation: u64) -> Box<TransitionBatch> {
        Box::new(TransitionBatch {
            layout_version: LAYOUT_VERSION,
            actor_id,
            incarnation,
            sequence: 0,
            sent_before: 0,
            policy_version: 0,
            round: 0,
            len: 0,
            flags: 0,
            transitions: [Transition::ZERO; TRANSITIONS_PER_BATCH],
        })
    }
}

/// The user header of a `weights` message, whose payload is the flat `[f32]` parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct WeightsHeader {
    /// Counts publications from 1.
    pub version: u64,
    /// The learner's update count when the weights were taken.
    pub learner_step: u64,
    /// `checksum` of the payload's bytes.
    pub checksum: u64,
    /// Identity of the network's parameter layout (see `weights::layout_id`).
    pub layout_id: u64,
    /// Lockstep round these weights close (0 in asynchronous mode).
    pub round: u64,
    /// Number of `f32` in the payload.
    pub len: u64,
    /// The curriculum's current crowd size: actors use it for their next episodes.
    pub pedestrians: u32,
    /// The curriculum stage (0 without a curriculum).
    pub stage: u32,
}

/// How an episode ended. Carried as `u32` on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u32)]
pub enum Outcome {
    /// The waypoint was reached.
    Success = 0,
    /// The robot ran into a person: it closed the gap faster along the contact normal than the
    /// person did (`env::blame`).
    PersonCollision = 1,
    /// A person walked into the robot: they closed the gap faster than the robot did (from
    /// behind, or running into a slow robot).
    StruckFromBehind = 2,
    /// The robot hit a wall or obstacle.
    WallCollision = 3,
    /// Time ran out.
    Timeout = 4,
}

impl Outcome {
    /// Every outcome, in discriminant order.
    pub const ALL: [Outcome; 5] = [
        Outcome::Success,
        Outcome::PersonCollision,
        Outcome::StruckFromBehind,
        Outcome::WallCollision,
        Outcome::Timeout,
    ];

    /// The outcome with discriminant `value`, if any.
    pub fn from_u32(value: u32) -> Option<Outcome> {
        Outcome::ALL.get(value as usize).copied()
    }

    /// Whether the episode ended in any collision with a person.
    pub fn is_person_collision(self) -> bool {
        matches!(self, Outcome::PersonCollision | Outcome::StruckFromBehind)
    }
}

/// One `episodes` message: the statistics of a finished episode.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct EpisodeStats {
    /// The actor that ran it.
    pub actor_id: u32,
    /// The environment within the actor.
    pub env_id: u32,
    /// The environment's episode counter.
    pub episode: u64,
    /// Version of the weights at the episode's end.
    pub policy_version: u64,
    /// [`Outcome`] discriminant.
    pub outcome: u32,
    /// Control steps taken.
    pub steps: u32,
    /// Undiscounted sum of rewards.
    pub total_reward: f32,
    /// Simulated seconds.
    pub duration: f32,
    /// Metres the robot travelled.
    pub path_length: f32,
    /// Smallest edge-to-edge gap to any person over the episode (metres; max range if none).
    pub min_gap: f32,
    /// Steps with a person's edge within `run::DISCOMFORT_DISTANCE` of the robot's.
    pub discomfort_steps: u32,
    /// Pedestrians in the scenario.
    pub pedestrians: u32,
    /// The actor's exploration rate (ε or noise scale) during the episode.
    pub exploration: f32,
    /// The lockstep round it ended in (0 in asynchronous mode).
    pub round: u32,
}

/// A `sample` request: the learner asks for `batch_size` transitions.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct SampleRequest {
    /// Transitions wanted (≤ the server's maximum batch).
    pub batch_size: u32,
    /// Explicit padding (always 0).
    pub reserved: u32,
    /// Importance-sampling exponent β; negative asks the server to use its own annealed β.
    pub beta: f64,
    /// Lockstep: answer only once every actor's round `min_round` is inserted (0 = now).
    pub min_round: u64,
    /// Priority updates the learner has sent so far; the server applies that many before it
    /// samples (lockstep ordering; asynchronous learners send 0).
    pub priority_updates_sent: u64,
}

/// Why a `sample` response carries no transitions, or that it does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum SampleStatus {
    /// The payload holds the batch.
    Ok = 0,
    /// The table holds fewer than `replay.min_size` transitions.
    NotEnoughData = 1,
    /// The samples-per-insert limiter holds the learner back until more is inserted.
    RateLimited = 2,
    /// The requested lockstep round is not inserted yet, or priorities are still in flight.
    NotReady = 3,
    /// The request was malformed (e.g. a batch larger than the server's maximum).
    Refused = 4,
}

/// The user header of a `sample` response.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct SampleResponseHeader {
    /// [`SampleStatus`] discriminant.
    pub status: u32,
    /// Explicit padding (always 0).
    pub reserved: u32,
    /// Transitions in the table.
    pub size: u64,
    /// Transitions inserted since the start.
    pub inserted: u64,
    /// The β the weights were computed with.
    pub beta: f64,
}

/// One sampled transition with the key to update its priority and its importance weight.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct SampledTransition {
    /// The key a priority update names; stale once the slot is reused.
    pub key: u64,
    /// Importance-sampling weight (N·P(i))^-β divided by the largest any stored transition
    /// could have (Schaul 2016), so it lies in (0, 1].
    pub weight: f32,
    /// Explicit padding (always 0).
    pub reserved: u32,
    /// The transition as the actor sent it.
    pub transition: Transition,
}

/// One entry of a `priorities` message (payload `[PriorityUpdate]`).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct PriorityUpdate {
    /// The key from the sample.
    pub key: u64,
    /// The new priority |δ| (before ε and α).
    pub priority: f32,
    /// Explicit padding (always 0).
    pub reserved: u32,
}

/// Reasons a transition is rejected, indexing [`ReplayStats::rejected`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RejectReason {
    /// NaN or infinity in a float field.
    NonFinite = 0,
    /// A range above the laser's maximum.
    RangeOutOfBounds = 1,
    /// A batch with another [`LAYOUT_VERSION`] (all its transitions).
    LayoutVersion = 2,
    /// An action outside the action space.
    ActionOutOfSpace = 3,
    /// A discount that is neither 0 nor γ^k for the transition's k steps, or k outside [1, n].
    BadDiscount = 4,
    /// A batch whose `len` exceeds its capacity, or an actor id past the limit.
    MalformedBatch = 5,
    /// An initial priority that is neither [`NO_PRIORITY`] nor within [0, [`MAX_PRIORITY`]].
    BadPriority = 6,
}

impl RejectReason {
    /// The name used in logs and metrics.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::NonFinite => "non_finite",
            RejectReason::RangeOutOfBounds => "range_out_of_bounds",
            RejectReason::LayoutVersion => "layout_version",
            RejectReason::ActionOutOfSpace => "action_out_of_space",
            RejectReason::BadDiscount => "bad_discount",
            RejectReason::MalformedBatch => "malformed_batch",
            RejectReason::BadPriority => "bad_priority",
        }
    }
}

/// Number of [`RejectReason`]s (the discriminants run from 0 to the last one).
pub const REJECT_REASONS: usize = RejectReason::BadPriority as usize + 1;

/// One `replay-stats` message: the replay server's counters.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Default,
    ZeroCopySend,
    Pod,
    Zeroable,
    serde::Serialize,
    serde::Deserialize,
)]
#[repr(C)]
pub struct ReplayStats {
    /// Transitions in the table.
    pub size: u64,
    /// Table capacity.
    pub capacity: u64,
    /// Transitions received from actors (valid or not).
    pub received: u64,
    /// Transitions stored.
    pub inserted: u64,
    /// Transitions evicted (FIFO).
    pub evicted: u64,
    /// Transitions rejected, by [`RejectReason`].
    pub rejected: [u64; REJECT_REASONS],
    /// Batches missing from the actors' sequences.
    pub sequence_gaps: u64,
    /// Transitions the actors sent that never arrived (from `TransitionBatch::sent_before`).
    pub lost: u64,
    /// Transitions handed out to the learner.
    pub sampled: u64,
    /// Priority updates applied.
    pub priority_updates: u64,
    /// Priority updates ignored because their slot was reused since.
    pub stale_updates: u64,
    /// Bytes the table's storage holds.
    pub bytes: u64,
    /// Seconds the ingest side was held back by the rate limiter.
    pub insert_wait: f64,
    /// Seconds sample requests were refused by the rate limiter.
    pub sample_wait: f64,
    /// Highest lockstep round fully inserted.
    pub round: u64,
}

/// One `evaluations` message: a greedy evaluation of the weights after `updates` updates.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct EvaluationResult {
    /// The learner's update count of the evaluated weights.
    pub updates: u64,
    /// Their version.
    pub weights_version: u64,
    /// Episodes run.
    pub episodes: u32,
    /// Pedestrians per episode.
    pub pedestrians: u32,
    /// Episodes that reached the waypoint (the exact count: thresholds are judged on it, since
    /// 45 of 50 as an f32 share is 0.89999998, short of a 0.9 threshold).
    pub successes: u32,
    /// Share that reached the waypoint.
    pub success_rate: f32,
    /// Share that hit a person (both kinds).
    pub person_collision_rate: f32,
    /// Share that hit a wall.
    pub wall_collision_rate: f32,
    /// Share that timed out.
    pub timeout_rate: f32,
    /// Mean undiscounted return.
    pub mean_return: f32,
    /// Share of steps with a person within `run::DISCOMFORT_DISTANCE`.
    pub discomfort: f32,
    /// Mean |Q(s, a) − discounted return from s| over the steps (thesis Fig. 4.4); negative
    /// when the policy has no Q-values (DDPG's actor).
    pub q_return_gap: f32,
    /// Mean seconds to the waypoint over successes (0 without any).
    pub mean_time_to_goal: f32,
}

/// One `learner-status` message: what the supervisor shows of the learner.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct LearnerStatus {
    /// Updates performed (continues across resumes).
    pub updates: u64,
    /// Latest published weights version.
    pub weights_version: u64,
    /// Mean loss over the last report period.
    pub loss: f32,
    /// Share of the last report period spent waiting for data.
    pub data_wait: f32,
}

/// Copies `parts`, which hold `len` bytes in all, into `dst` as its bytes: one copy from a
/// received (possibly fragmented) message into a loaned shared-memory sample. Returns whether
/// the parts filled `dst` exactly; when `len` is not its size nothing is copied, and when the
/// parts do not add up to `len` the values must not be used.
pub fn copy_parts<'a, T: Pod>(
    dst: &mut [MaybeUninit<T>],
    len: usize,
    parts: impl Iterator<Item = &'a [u8]>,
) -> bool {
    if len != std::mem::size_of_val(dst) {
        return false;
    }
    // SAFETY: `dst` is `len` writable bytes; writing bytes into `MaybeUninit` is always sound,
    // and every byte pattern is a valid `T` (Pod), so once all `len` bytes are written the
    // values are initialised.
    let out = unsafe { std::slice::from_raw_parts_mut(dst.as_mut_ptr().cast::<u8>(), len) };
    let mut at = 0;
    for part in parts {
        let Some(room) = out.get_mut(at..at + part.len()) else {
            return false;
        };
        room.copy_from_slice(part);
        at += part.len();
    }
    at == len
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, size_of};

    #[test]
    fn layouts_are_pinned() {
        // A change here changes the wire: bump LAYOUT_VERSION with it.
        assert_eq!(
            size_of::<Observation>(),
            2 * MAX_BEAMS * FRAMES + 8 * FRAMES + 4 * STATE_DIM
        );
        assert_eq!(size_of::<Observation>(), 2216);
        assert_eq!(align_of::<Observation>(), 8);
        assert_eq!(size_of::<Transition>(), 4464);
        assert_eq!(align_of::<Transition>(), 8);
        assert_eq!(
            size_of::<TransitionBatch>(),
            56 + TRANSITIONS_PER_BATCH * 4464
        );
        assert_eq!(align_of::<TransitionBatch>(), 8);
        assert_eq!(size_of::<WeightsHeader>(), 56);
        assert_eq!(size_of::<EpisodeStats>(), 64);
        assert_eq!(size_of::<SampleRequest>(), 32);
        assert_eq!(size_of::<SampleResponseHeader>(), 32);
        assert_eq!(size_of::<SampledTransition>(), 16 + 4464);
        assert_eq!(size_of::<PriorityUpdate>(), 16);
        assert_eq!(size_of::<ReplayStats>(), 8 * (14 + REJECT_REASONS));
        assert_eq!(size_of::<ReplayStats>(), 168);
        assert_eq!(size_of::<LearnerStatus>(), 24);
        assert_eq!(size_of::<EvaluationResult>(), 64);
    }

    #[test]
    fn values_cross_as_their_bytes_in_any_fragments() {
        let stats = LearnerStatus {
            updates: 7,
            weights_version: 3,
            loss: 0.5,
            data_wait: 0.25,
        };
        let bytes = bytemuck::bytes_of(&stats).to_vec();
        for cut in [0, 1, 9, bytes.len()] {
            let mut dst = [MaybeUninit::<LearnerStatus>::uninit()];
            let (a, b) = bytes.split_at(cut);
            assert!(copy_parts(&mut dst, bytes.len(), [a, b].into_iter()));
            // SAFETY: copy_parts filled it.
            assert_eq!(unsafe { dst[0].assume_init() }, stats);
        }
        let mut dst = [MaybeUninit::<LearnerStatus>::uninit()];
        assert!(!copy_parts(
            &mut dst,
            bytes.len() - 1,
            [&bytes[1..]].into_iter()
        ));
        assert!(!copy_parts(
            &mut dst,
            bytes.len(),
            [&bytes[..4]].into_iter()
        ));
    }

    #[test]
    fn outcome_discriminants_round_trip() {
        for outcome in Outcome::ALL {
            assert_eq!(Outcome::from_u32(outcome as u32), Some(outcome));
        }
        assert_eq!(Outcome::from_u32(5), None);
        assert_eq!(Outcome::Timeout as u32, 4);
    }
}
