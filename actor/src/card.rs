//! Shipped models and their cards. Each `models/<name>/` holds a `policy.weights`, a card
//! (`model.toml`: how it was trained — run, commit, command, minutes, updates, environment
//! steps, CPU — and whether today's code trains it again) and its evaluation records
//! (`records/*.txt`). A model's figures are its records' and its recipe is the configuration
//! inside its policy file, shown as the keys that differ from the defaults, so the table
//! `actor models` writes into models/README.md holds nothing typed by hand but the card.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use throng_networks::weights::PolicyFile;

use crate::record::{Record, RecordError};
use throng_shared::run::checkpoint::POLICY_FILE;

/// A model's card file, beside its policy.
pub const CARD_FILE: &str = "model.toml";
/// The lines that enclose a generated part of a Markdown file.
#[derive(Debug, Clone, Copy)]
pub struct Markers {
    /// The line before it.
    pub begin: &'static str,
    /// The line after it.
    pub end: &'static str,
}

/// models/README.md's generated part: the table and the cards.
pub const MODELS_README: Markers = Markers {
    begin: "<!-- models:begin (written by `actor models --write` from the cards; edits here are lost) -->",
    end: "<!-- models:end -->",
};

/// RESULTS.md's first table: every shipped model and baseline in every protocol.
pub const RESULTS_TABLE: Markers = Markers {
    begin: "<!-- shipped:begin (written by `actor models --write` from the records; edits here are lost) -->",
    end: "<!-- shipped:end -->",
};

/// RESULTS.md's second table: every shipped model's recipe over its training seeds.
pub const RECIPES_TABLE: Markers = Markers {
    begin: "<!-- recipes:begin (written by `actor models --write` from the records; edits here are lost) -->",
    end: "<!-- recipes:end -->",
};

/// How a model was trained, as its card says.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCard {
    /// The algorithm and what of its recipe matters.
    pub algorithm: String,
    /// The training run's id (its directory under runs/).
    pub run_id: String,
    /// The commit whose code trained it.
    pub commit: String,
    /// The exact training command.
    pub command: String,
    /// Minutes of training.
    pub minutes: f64,
    /// Learner updates.
    pub updates: u64,
    /// Environment steps of all actors.
    pub env_steps: u64,
    /// The CPU and whether the run had the machine alone.
    pub cpu: String,
    /// Whether this commit's code and recipe train it again; if not, what differs.
    pub reproducible: String,
    /// Anything else a user should know (other seeds, what it is not for).
    #[serde(default)]
    pub notes: String,
    /// The record folders of every training seed of its recipe, this model's `records` among
    /// them, relative to the repository's root (the models folder's parent). Empty: this
    /// model's seed alone.
    #[serde(default)]
    pub seeds: Vec<String>,
}

/// A model folder read whole.
#[derive(Debug, Clone)]
pub struct ShippedModel {
    /// The folder's name.
    pub name: String,
    /// Its card.
    pub card: ModelCard,
    /// The training configuration's differences from today's defaults (`key = value`).
    pub config_diff: Vec<String>,
    /// Its records, by file name.
    pub records: Vec<(String, Record)>,
    /// The records of each training seed of its recipe (the card's `seeds`).
    pub seeds: Vec<Vec<Record>>,
}

/// Why the models could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CardError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A card is not what [`ModelCard`] says.
    #[error("{path}: {message}")]
    Card {
        /// The card.
        path: PathBuf,
        /// What is wrong, with the key.
        message: String,
    },
    /// A policy file is refused.
    #[error(transparent)]
    Policy(#[from] throng_networks::weights::PolicyFileError),
    /// A record is malformed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A model has no record, so no figure.
    #[error("{0}: no evaluation record under records/ (actor eval --record)")]
    NoRecord(PathBuf),
}

fn read_text(path: &Path) -> Result<String, CardError> {
    std::fs::read_to_string(path).map_err(|source| CardError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The entries of `dir` that `keep` accepts, sorted.
fn entries(dir: &Path, keep: impl Fn(&Path) -> bool) -> Result<Vec<PathBuf>, CardError> {
    let read = std::fs::read_dir(dir).map_err(|source| CardError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = read
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| keep(p))
        .collect();
    paths.sort();
    Ok(paths)
}

/// `path`'s last component.
fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The records (`*.txt`) in `dir`, by file name.
fn read_records(dir: &Path) -> Result<Vec<(String, Record)>, CardError> {
    entries(dir, |p| p.extension().is_some_and(|x| x == "txt"))?
        .iter()
        .map(|path| {
            let record = Record::parse(&read_text(path)?, &path.display().to_string())?;
            Ok((file_name(path), record))
        })
        .collect()
}

/// Every model under `dir` (each folder holding a policy file), by name.
pub fn read_models(dir: &Path) -> Result<Vec<ShippedModel>, CardError> {
    entries(dir, |p| p.join(POLICY_FILE).is_file())?
        .iter()
        .map(|folder| read_model(folder))
        .collect()
}

/// The model in `folder`.
pub fn read_model(folder: &Path) -> Result<ShippedModel, CardError> {
    let card_path = folder.join(CARD_FILE);
    let card: ModelCard = toml::from_str(&read_text(&card_path)?).map_err(|e| CardError::Card {
        path: card_path.clone(),
        message: e.message().to_string(),
    })?;
    let policy = PolicyFile::read(&folder.join(POLICY_FILE))?;
    let record_dir = folder.join("records");
    let records = if record_dir.is_dir() {
        read_records(&record_dir)?
    } else {
        Vec::new()
    };
    if records.is_empty() {
        return Err(CardError::NoRecord(folder.to_path_buf()));
    }
    let root = folder.join("../..");
    let same = |a: &Path, b: &Path| a.canonicalize().ok() == b.canonicalize().ok();
    if !card.seeds.is_empty() && !card.seeds.iter().any(|d| same(&root.join(d), &record_dir)) {
        return Err(CardError::Card {
            path: card_path,
            message: format!(
                "`seeds` must name this model's own records ({}) among its recipe's seeds",
                record_dir.display()
            ),
        });
    }
    let seeds = if card.seeds.is_empty() {
        vec![records.iter().map(|(_, r)| r.clone()).collect()]
    } else {
        card.seeds
            .iter()
            .map(|dir| {
                let records = read_records(&root.join(dir))?;
                Ok(records.into_iter().map(|(_, r)| r).collect())
            })
            .collect::<Result<_, CardError>>()?
    };
    Ok(ShippedModel {
        name: file_name(folder),
        card,
        config_diff: policy.config.differences_from_defaults(),
        records,
        seeds,
    })
}

/// What a record evaluated, in a few words: its protocol, or its scenario and crowd.
fn evaluated(record: &Record) -> String {
    let s = &record.summary;
    let world = if record.protocol == "-" {
        format!("{} with {} people", s.scenario, s.pedestrians)
    } else {
        format!("`--protocol {}`", record.protocol)
    };
    format!("{world}, {} episodes of seed {}", s.episodes, s.seed)
}

/// `n` with thousands separated by commas.
fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// models/README.md's generated part: one table line per model, then each model's card.
pub fn readme_section(models: &[ShippedModel]) -> String {
    let mut out = String::new();
    // Writing to a String cannot fail.
    out.push_str("| model | algorithm | training | figures (each from its record) |\n");
    out.push_str("|---|---|---|---|\n");
    for model in models {
        let c = &model.card;
        let figures: Vec<String> = model
            .records
            .iter()
            .map(|(file, record)| {
                let s = &record.summary;
                format!(
                    "{}: {:.1} % success, {:.1} % person collisions, {:.1} % timeouts ([record]({}/records/{file}))",
                    evaluated(record),
                    100.0 * s.success_rate,
                    100.0 * s.person_collision_rate,
                    100.0 * s.timeout_rate,
                    model.name
                )
            })
            .collect();
        let _ = writeln!(
            out,
            "| [`{name}`](#{name}) | {} | {:.0} min, {} updates, {} env steps; {} | {} |",
            c.algorithm,
            c.minutes,
            thousands(c.updates),
            thousands(c.env_steps),
            c.cpu,
            figures.join("; "),
            name = model.name,
        );
    }
    for model in models {
        let c = &model.card;
        let _ = writeln!(out, "\n### {}\n", model.name);
        let _ = writeln!(out, "- run `{}`, commit {}", c.run_id, c.commit);
        let _ = writeln!(out, "- trained with `{}`", c.command);
        let _ = writeln!(out, "- reproducible from this commit: {}", c.reproducible);
        if !c.notes.is_empty() {
            let _ = writeln!(out, "- {}", c.notes);
        }
        if !c.seeds.is_empty() {
            let seeds: Vec<String> = c.seeds.iter().map(|d| format!("`{d}`")).collect();
            let _ = writeln!(
                out,
                "- its recipe's training seeds, in RESULTS.md's recipe table: {}",
                seeds.join(", ")
            );
        }
        for (file, record) in &model.records {
            let command = record.command.as_str();
            let _ = writeln!(out, "- `{file}`: `{command}`");
        }
        if model.config_diff.is_empty() {
            out.push_str(
                "\nIts training configuration is today's defaults (deploy/configs/default.toml).\n",
            );
            continue;
        }
        out.push_str(
            "\nIts training configuration, where it differs from today's defaults:\n\n```toml\n",
        );
        for line in &model.config_diff {
            let _ = writeln!(out, "{line}");
        }
        out.push_str("```\n");
    }
    out
}

/// A row of the results table: what acted, and its records with their paths.
pub struct ResultsRow {
    /// The row's label (Markdown).
    pub label: String,
    /// Its records, each with its path relative to the repository's root.
    pub records: Vec<(String, Record)>,
}

/// The world a record evaluated, as a column of the results table: its protocol, or its
/// scenario when it ran in the policy's own.
fn column(record: &Record) -> String {
    if record.protocol == "-" {
        record.summary.scenario.clone()
    } else {
        record.protocol.clone()
    }
}

/// The columns in the order the field reads them: the hallway, then CrowdNav's protocols.
const COLUMN_ORDER: [&str; 4] = ["hallway", "crowdnav", "crowdnav-plus", "square-crossing"];

/// The worlds `records` evaluated, in [`COLUMN_ORDER`] (others after).
fn columns<'a>(records: impl Iterator<Item = &'a Record>) -> Vec<String> {
    let mut columns: Vec<String> = Vec::new();
    for record in records {
        let c = column(record);
        if !columns.contains(&c) {
            columns.push(c);
        }
    }
    let rank = |c: &String| {
        COLUMN_ORDER
            .iter()
            .position(|o| o == c)
            .unwrap_or(COLUMN_ORDER.len())
    };
    columns.sort_by_key(rank);
    columns
}

/// A table's header: `first`, then one column per world.
fn header(first: &str, columns: &[String]) -> String {
    let mut out = format!("| {first} |");
    for c in columns {
        let _ = write!(out, " {c} |");
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(columns.len()));
    out.push('\n');
    out
}

/// RESULTS.md's first table: success and person collisions of each row in each world, each
/// cell linked to its record.
pub fn results_table(rows: &[ResultsRow]) -> String {
    let columns = columns(rows.iter().flat_map(|r| &r.records).map(|(_, r)| r));
    let mut out = header("policy", &columns);
    for row in rows {
        let _ = write!(out, "| {} |", row.label);
        for c in &columns {
            let cell = row
                .records
                .iter()
                .find(|(_, r)| &column(r) == c)
                .map(|(path, r)| {
                    let s = &r.summary;
                    format!(
                        " [{:.1} / {:.1}]({path}) |",
                        100.0 * s.success_rate,
                        100.0 * s.person_collision_rate
                    )
                })
                .unwrap_or_else(|| " |".to_string());
            out.push_str(&cell);
        }
        out.push('\n');
    }
    out
}

/// RESULTS.md's second table: each shipped model's recipe over its training seeds, in each
/// world of the model's first record there: success mean (min–max) / person collisions mean,
/// and the seeds, each seed's record being the one of the same protocol and evaluation seed.
pub fn recipe_table(models: &[ShippedModel], shown: &str) -> String {
    let columns = columns(models.iter().flat_map(|m| &m.records).map(|(_, r)| r));
    let mut out = header("recipe (its shipped model)", &columns);
    for model in models {
        let _ = write!(out, "| [`{0}`]({shown}/README.md#{0}) |", model.name);
        for c in &columns {
            let Some((_, own)) = model.records.iter().find(|(_, r)| &column(r) == c) else {
                out.push_str(" |");
                continue;
            };
            let per_seed: Vec<&Record> = model
                .seeds
                .iter()
                .filter_map(|records| {
                    records
                        .iter()
                        .find(|r| column(r) == *c && r.summary.seed == own.summary.seed)
                })
                .collect();
            // The model's own seed is among them (read_model checks), so there is one at least.
            let n = per_seed.len() as f64;
            let success: Vec<f64> = per_seed
                .iter()
                .map(|r| 100.0 * r.summary.success_rate)
                .collect();
            let mean = success.iter().sum::<f64>() / n;
            let lo = success.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = success.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let collisions = per_seed
                .iter()
                .map(|r| 100.0 * r.summary.person_collision_rate)
                .sum::<f64>()
                / n;
            let cell = match per_seed.len() {
                1 => format!("{mean:.1} / {collisions:.1} (1 seed)"),
                k => format!("{mean:.1} ({lo:.1}–{hi:.1}) / {collisions:.1} ({k} seeds)"),
            };
            let _ = write!(out, " {cell} |");
        }
        out.push('\n');
    }
    out
}

/// The baselines' rows: the records in `dir` (paths shown as under `shown`), one row per
/// policy they evaluated.
pub fn baseline_rows(dir: &Path, shown: &str) -> Result<Vec<ResultsRow>, CardError> {
    let mut rows: Vec<ResultsRow> = Vec::new();
    for (file, record) in read_records(dir)? {
        let label = match record.policy.as_str() {
            "sfm" => "Social Force robot (from positions)".to_string(),
            "orca" => "ORCA robot (from positions and velocities)".to_string(),
            other => format!("`{other}`"),
        };
        let shown = format!("{shown}/{file}");
        match rows.iter_mut().find(|r| r.label == label) {
            Some(row) => row.records.push((shown, record)),
            None => rows.push(ResultsRow {
                label,
                records: vec![(shown, record)],
            }),
        }
    }
    Ok(rows)
}

/// The shipped models' rows, their record paths shown as under `shown` (the models folder
/// as the results page reaches it).
pub fn model_rows(models: &[ShippedModel], shown: &str) -> Vec<ResultsRow> {
    models
        .iter()
        .map(|m| ResultsRow {
            label: format!("[`{0}`]({shown}/README.md#{0}) (laser)", m.name),
            records: m
                .records
                .iter()
                .map(|(file, r)| (format!("{shown}/{}/records/{file}", m.name), r.clone()))
                .collect(),
        })
        .collect()
}

/// `text` with the part between `markers` replaced by `body` (appended, with its markers,
/// when `text` has none).
pub fn with_section(text: &str, markers: Markers, body: &str) -> String {
    let block = format!("{}\n\n{body}\n{}", markers.begin, markers.end);
    match (text.find(markers.begin), text.find(markers.end)) {
        (Some(begin), Some(end)) if end > begin => {
            format!(
                "{}{block}{}",
                &text[..begin],
                &text[end + markers.end.len()..]
            )
        }
        _ => format!("{text}\n{block}\n"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thousands_are_separated() {
        assert_eq!(thousands(0), "0");
        assert_eq!(thousands(999), "999");
        assert_eq!(thousands(245_516), "245,516");
        assert_eq!(thousands(1_234_567), "1,234,567");
    }

    #[test]
    fn the_generated_part_is_replaced_and_the_rest_kept() {
        let m = MODELS_README;
        let readme = format!("# Models\n\nintro\n{}\n\nold\n{}\nafter\n", m.begin, m.end);
        assert_eq!(
            with_section(&readme, m, "new\n"),
            format!(
                "# Models\n\nintro\n{}\n\nnew\n\n{}\nafter\n",
                m.begin, m.end
            )
        );
        assert_eq!(
            with_section("# M\n", m, "S\n"),
            format!("# M\n\n{}\n\nS\n\n{}\n", m.begin, m.end)
        );
    }

    fn record(protocol: &str, success: f64) -> Record {
        let config = throng_shared::config::Config::default();
        let summary = crate::evaluation::summarize(&[], "p", &config, 1);
        let mut r = Record {
            command: String::new(),
            policy: "p".to_string(),
            policy_xxh3: "-".to_string(),
            protocol: protocol.to_string(),
            seed: 1,
            summary,
            episodes: Vec::new(),
            config: String::new(),
        };
        r.summary.success_rate = success;
        r
    }

    fn model(name: &str, records: Vec<Record>, seeds: Vec<Vec<Record>>) -> ShippedModel {
        ShippedModel {
            name: name.to_string(),
            card: ModelCard {
                algorithm: String::new(),
                run_id: String::new(),
                commit: String::new(),
                command: String::new(),
                minutes: 0.0,
                updates: 0,
                env_steps: 0,
                cpu: String::new(),
                reproducible: String::new(),
                notes: String::new(),
                seeds: Vec::new(),
            },
            config_diff: Vec::new(),
            records: records
                .into_iter()
                .enumerate()
                .map(|(i, r)| (format!("{i}.txt"), r))
                .collect(),
            seeds,
        }
    }

    #[test]
    fn the_recipe_table_gives_each_world_s_mean_and_range_over_the_seeds_of_one_test() {
        let mut other_test = record("crowdnav-plus", 0.1);
        other_test.summary.seed = 2000;
        let seeds = vec![
            vec![record("crowdnav-plus", 0.8)],
            vec![
                other_test,
                record("crowdnav-plus", 0.7),
                record("crowdnav", 0.5),
            ],
            vec![record("crowdnav-plus", 0.9)],
        ];
        let models = [
            model("a", vec![record("crowdnav-plus", 0.8)], seeds),
            model(
                "b",
                vec![record("crowdnav", 0.25)],
                vec![vec![record("crowdnav", 0.25)]],
            ),
        ];
        assert_eq!(
            recipe_table(&models, "m"),
            "| recipe (its shipped model) | crowdnav | crowdnav-plus |\n|---|---|---|\n\
             | [`a`](m/README.md#a) | | 80.0 (70.0–90.0) / 0.0 (3 seeds) |\n\
             | [`b`](m/README.md#b) | 25.0 / 0.0 (1 seed) | |\n"
        );
    }

    #[test]
    fn a_model_trained_with_the_defaults_says_so_instead_of_an_empty_diff() {
        let mut changed = model("b", vec![record("-", 0.9)], Vec::new());
        changed.config_diff = vec!["run.seed = 2".to_string()];
        let section = readme_section(&[model("a", vec![record("-", 0.9)], Vec::new()), changed]);
        let (a, b) = section.split_at(section.find("### b").expect("b's section"));
        assert!(a.contains("Its training configuration is today's defaults"));
        assert!(!a.contains("```toml"));
        assert!(b.contains("```toml\nrun.seed = 2\n```"));
    }

    #[test]
    fn the_results_table_puts_each_record_in_its_world_s_column_in_the_field_s_order() {
        let rows = [
            ResultsRow {
                label: "a".to_string(),
                records: vec![
                    ("a/plus.txt".to_string(), record("crowdnav-plus", 0.5)),
                    ("a/hall.txt".to_string(), record("-", 0.99)),
                ],
            },
            ResultsRow {
                label: "b".to_string(),
                records: vec![("b/cn.txt".to_string(), record("crowdnav", 0.25))],
            },
        ];
        assert_eq!(
            results_table(&rows),
            "| policy | hallway | crowdnav | crowdnav-plus |\n|---|---|---|---|\n\
             | a | [99.0 / 0.0](a/hall.txt) | | [50.0 / 0.0](a/plus.txt) |\n\
             | b | | [25.0 / 0.0](b/cn.txt) | |\n"
        );
    }
}
