//! The evaluation record (`actor eval --record FILE`): what was evaluated and what happened, as
//! small diff-able text. A record names the policy and its checksum, the protocol, the seed and
//! the episode count, holds the summary, one line per episode (index, outcome, who was at
//! fault, simulated time, smallest gap, steps) and the whole resolved configuration, so that
//! [`Record::replay_config`] and the episode's index are all it takes to run an episode again.
//!
//! ```text
//! # throng evaluation record; re-run: actor eval --policy models/x --protocol crowdnav ...
//! policy: models/x
//! policy_xxh3: 5d1c0e2a9b7f3c11
//! protocol: crowdnav
//! seed: 1000
//! episodes: 500
//! summary: {"policy":"models/x",...}
//! #   episode outcome              fault   time_s  min_gap_m  steps
//! episode 0 success - 9.50 0.412 38
//! ...
//! config:
//!   [run]
//!   ...
//! ```

use std::fmt::Write as _;

use crate::evaluation::EpisodeResult;
use throng_shared::config::Config;
use throng_shared::run::EvalSummary;
use throng_shared::wire::Outcome;

/// How a record begins: the command that made it follows.
const COMMAND_PREFIX: &str = "# throng evaluation record; re-run: ";

/// One episode's line of a record.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLine {
    /// Its index among the evaluation's episodes (its seed is `episode_seed(seed, index)`).
    pub index: usize,
    /// How it ended.
    pub outcome: Outcome,
    /// Simulated seconds, as written (two decimals).
    pub time: String,
    /// Smallest edge gap to a person in metres, as written (three decimals, `inf` alone).
    pub min_gap: String,
    /// Control steps.
    pub steps: u32,
}

/// A parsed record.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// The command that made it (and makes it again).
    pub command: String,
    /// The policy as it was named on the command line.
    pub policy: String,
    /// XXH3-64 of the policy file (`-` for a built-in baseline).
    pub policy_xxh3: String,
    /// The protocol, or `-`.
    pub protocol: String,
    /// The evaluation seed.
    pub seed: u64,
    /// The summary `actor eval` printed.
    pub summary: EvalSummary,
    /// The episodes, in index order.
    pub episodes: Vec<EpisodeLine>,
    /// The resolved configuration the episodes ran in, as TOML.
    pub config: String,
}

/// Why a record could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// A line is not what the format says.
    #[error("{origin}: line {line}: {message}")]
    Malformed {
        /// The file.
        origin: String,
        /// Its 1-based line.
        line: usize,
        /// What was expected.
        message: String,
    },
    /// The configuration it holds does not parse.
    #[error("{0}")]
    Config(#[from] throng_shared::config::ConfigError),
}

/// What a record says about what was evaluated, besides its results.
#[derive(Debug, Clone)]
pub struct RecordHeader<'a> {
    /// The command line that made it.
    pub command: &'a str,
    /// The policy as named on the command line.
    pub policy: &'a str,
    /// XXH3-64 of the policy file, if it is one.
    pub policy_xxh3: Option<u64>,
    /// The protocol's name, if one was laid over the configuration.
    pub protocol: Option<&'a str>,
    /// The resolved configuration.
    pub config: &'a Config,
    /// The evaluation seed.
    pub seed: u64,
}

/// The text of the record of `results`.
pub fn render(
    header: &RecordHeader<'_>,
    summary: &EvalSummary,
    results: &[EpisodeResult],
) -> String {
    let mut out = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(out, "{COMMAND_PREFIX}{}", header.command);
    let _ = writeln!(out, "policy: {}", header.policy);
    let _ = writeln!(
        out,
        "policy_xxh3: {}",
        header
            .policy_xxh3
            .map_or("-".to_string(), |c| format!("{c:016x}"))
    );
    let _ = writeln!(out, "protocol: {}", header.protocol.unwrap_or("-"));
    let _ = writeln!(out, "seed: {}", header.seed);
    let _ = writeln!(out, "episodes: {}", results.len());
    let _ = writeln!(
        out,
        "summary: {}",
        serde_json::to_string(summary).unwrap_or_default()
    );
    let _ = writeln!(out, "# episode index outcome fault time_s min_gap_m steps");
    for (i, r) in results.iter().enumerate() {
        let _ = writeln!(
            out,
            "episode {i} {} {} {:.2} {} {}",
            outcome_name(r.outcome),
            fault(r.outcome),
            r.duration,
            gap(r.summary.min_gap),
            r.summary.steps
        );
    }
    out.push_str("config:\n");
    for line in header.config.to_toml().lines() {
        if line.is_empty() {
            out.push('\n');
        } else {
            let _ = writeln!(out, "  {line}");
        }
    }
    out
}

fn gap(g: f64) -> String {
    if g.is_finite() {
        format!("{g:.3}")
    } else {
        "inf".to_string()
    }
}

/// Who caused a person collision: `robot`, `person`, or `-`.
fn fault(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::PersonCollision => "robot",
        Outcome::StruckFromBehind => "person",
        _ => "-",
    }
}

/// The outcome as the configuration and JSON spell it (`person_collision`).
fn outcome_name(outcome: Outcome) -> String {
    serde_json::to_value(outcome)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

impl EpisodeLine {
    /// The line `result` of episode `index` would get.
    pub fn of(index: usize, result: &EpisodeResult) -> Self {
        Self {
            index,
            outcome: result.outcome,
            time: format!("{:.2}", result.duration),
            min_gap: gap(result.summary.min_gap),
            steps: result.summary.steps,
        }
    }
}

impl Record {
    /// Reads the record `text` (from `origin`, for messages).
    pub fn parse(text: &str, origin: &str) -> Result<Self, RecordError> {
        let bad = |line: usize, message: &str| RecordError::Malformed {
            origin: origin.to_string(),
            line: line + 1,
            message: message.to_string(),
        };
        let (mut policy, mut policy_xxh3, mut protocol) =
            (String::new(), String::new(), String::new());
        let (mut seed, mut summary) = (None, None);
        let mut episodes = Vec::new();
        let mut command = String::new();
        let mut lines = text.lines().enumerate();
        for (n, line) in lines.by_ref() {
            if let Some(rest) = line.strip_prefix(COMMAND_PREFIX) {
                command = rest.to_string();
                continue;
            }
            if line.starts_with('#') || line.is_empty() {
                continue;
            }
            if line == "config:" {
                break;
            }
            let (key, value) = line
                .split_once(": ")
                .or_else(|| line.split_once(' '))
                .ok_or_else(|| bad(n, "expected `key: value` or an episode line"))?;
            match key {
                "policy" => policy = value.to_string(),
                "policy_xxh3" => policy_xxh3 = value.to_string(),
                "protocol" => protocol = value.to_string(),
                "seed" => {
                    seed = Some(
                        value
                            .parse()
                            .map_err(|_| bad(n, "seed: expected an integer"))?,
                    )
                }
                "summary" => {
                    summary = Some(serde_json::from_str(value).map_err(|e| {
                        bad(n, &format!("summary: expected actor eval's JSON ({e})"))
                    })?)
                }
                "episodes" => {}
                "episode" => episodes.push(parse_episode(value).ok_or_else(|| {
                    bad(
                        n,
                        "expected `episode INDEX OUTCOME FAULT TIME MIN_GAP STEPS`",
                    )
                })?),
                _ => return Err(bad(n, &format!("unknown key `{key}`"))),
            }
        }
        let mut config = String::new();
        for (_, line) in lines {
            config.push_str(line.strip_prefix("  ").unwrap_or(line));
            config.push('\n');
        }
        Ok(Record {
            command,
            policy,
            policy_xxh3,
            protocol,
            seed: seed.ok_or_else(|| bad(0, "no `seed:` line"))?,
            summary: summary.ok_or_else(|| bad(0, "no `summary:` line"))?,
            episodes,
            config,
        })
    }

    /// The configuration the episodes ran in.
    pub fn replay_config(&self, origin: &str) -> Result<Config, RecordError> {
        Ok(Config::from_saved_toml(&self.config, origin)?)
    }
}

fn parse_episode(value: &str) -> Option<EpisodeLine> {
    let mut fields = value.split(' ');
    let index = fields.next()?.parse().ok()?;
    let outcome_text = fields.next()?;
    let outcome = Outcome::ALL
        .into_iter()
        .find(|o| outcome_name(*o) == outcome_text)?;
    let _fault = fields.next()?;
    let time = fields.next()?.to_string();
    let min_gap = fields.next()?.to_string();
    let steps = fields.next()?.parse().ok()?;
    fields.next().is_none().then_some(EpisodeLine {
        index,
        outcome,
        time,
        min_gap,
        steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::{evaluate, summarize};
    use crate::policy::{Policy, SocialForceRobot};

    #[test]
    fn a_record_reads_back_what_was_written_and_its_config_replays_the_episodes() {
        let config = Config::from_toml("[scenario]\npedestrians = 6\n", "t").unwrap();
        let make = || Policy::SocialForce(SocialForceRobot::new(&config));
        let results = evaluate(&config, &make, 6, 3, 2, &|| {});
        let summary = summarize(&results, "sfm", &config, 3);
        let header = RecordHeader {
            command: "actor eval --policy sfm",
            policy: "sfm",
            policy_xxh3: None,
            protocol: None,
            config: &config,
            seed: 3,
        };
        let text = render(&header, &summary, &results);
        let record = Record::parse(&text, "r").unwrap();
        assert_eq!(record.command, "actor eval --policy sfm");
        assert_eq!(record.policy, "sfm");
        assert_eq!(record.seed, 3);
        // The rates the model cards show read back exactly (serde_json's float parsing may
        // differ from the written value in the last bit of other fields).
        let rates = |s: &EvalSummary| {
            (
                s.episodes,
                s.success_rate,
                s.person_collision_rate,
                s.timeout_rate,
            )
        };
        assert_eq!(rates(&record.summary), rates(&summary));
        let lines: Vec<EpisodeLine> = results
            .iter()
            .enumerate()
            .map(|(i, r)| EpisodeLine::of(i, r))
            .collect();
        assert_eq!(record.episodes, lines);
        assert_eq!(record.replay_config("r").unwrap(), config);
        // The same evaluation writes the same bytes.
        let again = evaluate(&config, &make, 6, 3, 1, &|| {});
        assert_eq!(
            render(&header, &summarize(&again, "sfm", &config, 3), &again),
            text
        );
    }

    #[test]
    fn a_malformed_episode_line_names_its_line() {
        let text = "policy: sfm\nseed: 1\nepisode 0 flying - 1.00 0.1 4\n";
        let e = Record::parse(text, "rec.txt").unwrap_err().to_string();
        assert!(e.contains("rec.txt: line 3"), "{e}");
    }
}
