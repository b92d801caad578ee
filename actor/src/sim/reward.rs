//! The reward: one function, every constant in `[reward]`.
//!
//! ```text
//! r = progress · (metres closed toward the waypoint)
//!   + arrival                            on reaching the waypoint
//!   + person_collision | wall_collision  on a collision (negative)
//!   − (discomfort_distance − g) · discomfort_weight
//!                                        while the edge gap g to the nearest person is
//!                                        below discomfort_distance
//!   + time_penalty                       every step (negative)
//! ```
//!
//! A collision costs more than a whole run's progress earns (25 against ~15 m of hallway): a
//! probe that paid 2.5 per metre against −15 learned to rush.

use throng_shared::config::RewardConfig;
use throng_shared::wire::Outcome;

/// What happened in one control step, as the reward sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvents {
    /// Decrease of the distance to the waypoint (metres; negative when moving away).
    pub progress: f64,
    /// Edge-to-edge gap to the nearest person (metres; infinite when there is none).
    pub min_gap: f64,
    /// How the episode ended in this step, if it did.
    pub outcome: Option<Outcome>,
}

/// The reward for one step.
pub fn reward(config: &RewardConfig, events: &StepEvents) -> f64 {
    let mut r = config.progress * events.progress + config.time_penalty;
    match events.outcome {
        Some(Outcome::Success) => r += config.arrival,
        Some(Outcome::PersonCollision | Outcome::StruckFromBehind) => r += config.person_collision,
        Some(Outcome::WallCollision) => r += config.wall_collision,
        Some(Outcome::Timeout) | None => {}
    }
    if !events.outcome.is_some_and(Outcome::is_person_collision)
        && events.min_gap < config.discomfort_distance
    {
        r -= (config.discomfort_distance - events.min_gap.max(0.0)) * config.discomfort_weight;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use throng_shared::config::Config;

    fn config() -> RewardConfig {
        Config::default().reward
    }

    fn calm(progress: f64) -> StepEvents {
        StepEvents {
            progress,
            min_gap: f64::INFINITY,
            outcome: None,
        }
    }

    #[test]
    fn progress_pays_per_metre_and_time_costs() {
        let c = config();
        assert!((reward(&c, &calm(0.1)) - (0.1 * c.progress + c.time_penalty)).abs() < 1e-12);
        assert!((reward(&c, &calm(0.0)) - c.time_penalty).abs() < 1e-12);
        assert!(reward(&c, &calm(-0.1)) < reward(&c, &calm(0.0)));
    }

    #[test]
    fn arrival_and_collisions_fire() {
        let c = config();
        let with = |outcome| {
            reward(
                &c,
                &StepEvents {
                    outcome: Some(outcome),
                    ..calm(0.0)
                },
            )
        };
        assert!((with(Outcome::Success) - (c.arrival + c.time_penalty)).abs() < 1e-12);
        assert!(
            (with(Outcome::PersonCollision) - (c.person_collision + c.time_penalty)).abs() < 1e-12
        );
        assert!(
            (with(Outcome::StruckFromBehind) - (c.person_collision + c.time_penalty)).abs() < 1e-12
        );
        assert!((with(Outcome::WallCollision) - (c.wall_collision + c.time_penalty)).abs() < 1e-12);
        assert!((with(Outcome::Timeout) - c.time_penalty).abs() < 1e-12);
    }

    #[test]
    fn discomfort_grows_as_the_gap_closes() {
        let c = config();
        let at = |gap| {
            reward(
                &c,
                &StepEvents {
                    min_gap: gap,
                    ..calm(0.0)
                },
            ) - c.time_penalty
        };
        assert_eq!(at(c.discomfort_distance + 0.01), 0.0);
        assert!((at(0.2) + (c.discomfort_distance - 0.2) * c.discomfort_weight).abs() < 1e-12);
        assert!(at(0.1) < at(0.3));
    }

    #[test]
    fn a_collision_costs_more_than_a_whole_run_earns() {
        let c = config();
        let hallway = Config::default().scenario.hallway;
        assert!(-c.person_collision > c.progress * hallway.goal_distance_max);
        assert!(-c.wall_collision > c.progress * hallway.goal_distance_max);
    }
}
