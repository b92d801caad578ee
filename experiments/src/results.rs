//! The results table, reproducible with one command: trains every requested recipe (a named
//! configuration: `deploy/configs/<name>.toml`, or the defaults for DQN) on every seed (timed
//! runs, as a user runs them), evaluates each final policy and the Social Force and ORCA robots
//! in every protocol with `actor eval` (each evaluation's record under `<figures>/records/results/`,
//! linked from its row), and writes the tables, with 95 % confidence intervals, and one
//! learning-curve figure per recipe into RESULTS.md between its markers.
//!
//! A run already trained (its learner wrote its exit report) is evaluated, not trained again,
//! so an interrupted experiment continues where it stopped.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use throng_shared::Stop;
use throng_shared::config::{Algorithm, Config};
use throng_shared::run::{EvalSummary, Record, Role, RunDir, read_metrics};

use throng_supervisor::supervisor::{self, Host, Launch};

/// Where the generated part of RESULTS.md starts and ends.
const BEGIN: &str =
    "<!-- results:begin (written by `experiments results`; edits here are lost) -->";
const END: &str = "<!-- results:end -->";

/// One evaluation setting of the table.
#[derive(Debug, Clone, Copy)]
struct Setting {
    /// The table's heading.
    title: &'static str,
    /// Its name in record file names.
    name: &'static str,
    /// `actor eval` options beyond the policy, seed and episodes.
    args: &'static [&'static str],
    /// Whether the protocol fixes its own number of test cases.
    own_episodes: bool,
}

/// The hallway of the hallway recipes (default.toml's: Social Force people, 60 s), pinned so
/// that a policy trained elsewhere (a CrowdNav recipe: ORCA people, 25 s, an invisible robot)
/// is measured in the same hallway as the others rather than with its own config's crowd.
const SETTINGS: [Setting; 3] = [
    Setting {
        title: "Hallway, 10 people who see the robot (the training scenario)",
        name: "hallway",
        args: &[
            "--scenario",
            "hallway",
            "--pedestrians",
            "10",
            "--set",
            "crowd.model=social_force",
            "--set",
            "episode.max_time=60",
            "--set",
            "scenario.robot_visible=true",
        ],
        own_episodes: false,
    },
    Setting {
        title: "Hallway, 10 people who do not see the robot",
        name: "hallway-invisible",
        args: &[
            "--scenario",
            "hallway",
            "--pedestrians",
            "10",
            "--set",
            "crowd.model=social_force",
            "--set",
            "episode.max_time=60",
            "--set",
            "scenario.robot_visible=false",
        ],
        own_episodes: false,
    },
    Setting {
        title: "CrowdNav protocol (`actor eval --protocol crowdnav`: circle crossing, 5 ORCA humans, invisible robot, 25 s, 500 test cases)",
        name: "crowdnav",
        args: &["--protocol", "crowdnav"],
        own_episodes: true,
    },
];

/// CrowdNav's published test figures (Chen et al. 2019, table 1; 5 humans, 500 cases): the
/// policies see every human's exact position and velocity.
const PUBLISHED: [(&str, f64); 5] = [
    ("ORCA", 0.43),
    ("CADRL", 0.78),
    ("LSTM-RL", 0.95),
    ("SARL", 0.99),
    ("LM-SARL", 1.00),
];

/// One recipe: a named training configuration.
#[derive(Debug, Clone)]
pub struct Recipe {
    /// Its name: a file `<name>.toml` of the recipe folder ("td3", "dqn-crowdnav"), or an
    /// algorithm trained on the defaults ("dqn").
    pub name: String,
    /// Its configuration.
    pub config: Config,
    /// The file it was laid from ("the embedded defaults" if none) and the overrides.
    pub source: String,
}

impl Recipe {
    /// Recipe `name`: `<folder>/<name>.toml` laid over the embedded defaults where that file
    /// exists (td3.toml, ddpg.toml, dqn-crowdnav.toml), else, if `name` is an algorithm, the
    /// defaults with that algorithm (DQN's recipe is the defaults); then `overrides`.
    pub fn load(name: &str, folder: &Path, overrides: &[String]) -> Result<Recipe> {
        if !folder.is_dir() {
            bail!(
                "{}: no such directory (--recipe-dir: where the recipes' <name>.toml are)",
                folder.display()
            );
        }
        let file = folder.join(format!("{name}.toml"));
        let (config, mut source) = if file.exists() {
            (
                Config::load(Some(file.as_path()), overrides)?,
                file.display().to_string(),
            )
        } else if let Ok(algorithm) = <Algorithm as clap::ValueEnum>::from_str(name, false) {
            let mut config = Config::load(None, overrides)?;
            config.run.algorithm = algorithm;
            (config, "the embedded defaults".to_string())
        } else {
            bail!(
                "no recipe {name}: neither {} nor an algorithm (dqn, ddpg, td3)",
                file.display()
            );
        };
        config.validate()?;
        for item in overrides {
            source.push_str(&format!(" --set {item}"));
        }
        Ok(Recipe {
            name: name.to_string(),
            config,
            source,
        })
    }
}

/// What to train and how to evaluate it.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Actor processes per training run.
    pub actors: u32,
    /// Where the actor, learner and replay-server binaries are.
    pub bin_dir: PathBuf,
    /// What to train.
    pub recipes: Vec<Recipe>,
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// Training time per run.
    pub duration: Duration,
    /// Episodes per hallway evaluation.
    pub episodes: usize,
    /// Evaluation seed (the test cases).
    pub eval_seed: u64,
    /// The results file to update.
    pub results_file: PathBuf,
    /// Where the figures go.
    pub figures_dir: PathBuf,
}

/// One evaluated policy: its label and one `actor eval --json` summary per setting.
struct Row {
    label: String,
    summaries: Vec<EvalSummary>,
    /// The evaluation record of each setting.
    records: Vec<PathBuf>,
}

/// Runs the plan: training (where not done yet), evaluation, figures, RESULTS.md.
pub fn run(plan: &Plan, stop: &Stop) -> Result<()> {
    let mut groups: Vec<(&Recipe, Vec<Row>)> = Vec::new();
    for recipe in &plan.recipes {
        let mut rows = Vec::new();
        let mut run_dirs = Vec::new();
        for &seed in &plan.seeds {
            let run_dir = train(plan, recipe, seed, stop)?;
            let label = format!("{} seed {seed}", recipe.name);
            eprintln!("results: evaluating {label}");
            rows.push(evaluate(
                plan,
                &run_dir.root().display().to_string(),
                label,
            )?);
            run_dirs.push(run_dir.root().to_path_buf());
        }
        figure(plan, &recipe.name, &run_dirs)?;
        groups.push((recipe, rows));
    }
    let baselines = vec![
        evaluate(plan, "sfm", "Social Force robot".into())?,
        evaluate(plan, "orca", "ORCA robot".into())?,
    ];
    let markdown = render(plan, &groups, &baselines);
    write_between_markers(&plan.results_file, &markdown)?;
    eprintln!("results: wrote {}", plan.results_file.display());
    Ok(())
}

/// The run of `recipe` on `seed`: its id and directory.
fn run_of(recipe: &Recipe, seed: u64) -> (String, RunDir) {
    let run_id = format!("results-{}-s{seed}", recipe.name);
    let run_dir = RunDir::new(&recipe.config.run.runs_dir, &run_id);
    (run_id, run_dir)
}

/// Trains `recipe` on `seed` for the plan's duration unless that run already finished.
fn train(plan: &Plan, recipe: &Recipe, seed: u64, stop: &Stop) -> Result<RunDir> {
    let mut config = recipe.config.clone();
    config.run.seed = seed;
    let (run_id, run_dir) = run_of(recipe, seed);
    if run_dir.report_file(Role::Learner).exists() {
        eprintln!("results: {run_id} is trained already; evaluating it");
        return Ok(run_dir);
    }
    if run_dir.root().exists() {
        bail!(
            "{} exists but its learner never finished (no reports/learner.json): remove it to train it again",
            run_dir.root().display()
        );
    }
    eprintln!(
        "results: training {run_id} for {} s with {}",
        plan.duration.as_secs(),
        recipe.source
    );
    let launch = Launch {
        config,
        run_id: run_id.clone(),
        actors: plan.actors,
        host: Host::LOCAL,
        duration: Some(plan.duration),
        bin_dir: plan.bin_dir.clone(),
    };
    let outcome = supervisor::run(&launch, stop)?;
    if stop.requested() {
        bail!("interrupted while training {run_id}; run again to continue");
    }
    if !outcome.clean {
        bail!("{run_id} did not end cleanly; see its logs");
    }
    Ok(run_dir)
}

/// Evaluates `policy` in every setting.
fn evaluate(plan: &Plan, policy: &str, label: String) -> Result<Row> {
    let mut summaries = Vec::new();
    let mut records = Vec::new();
    for setting in SETTINGS {
        let record = plan
            .figures_dir
            .join("records")
            .join("results")
            .join(format!(
                "{}-{}-seed{}.txt",
                label.replace(' ', "-"),
                setting.name,
                plan.eval_seed
            ));
        let mut command = Command::new(plan.bin_dir.join("actor"));
        command
            .args(["eval", "--json", "--policy", policy])
            .args(["--seed", &plan.eval_seed.to_string()])
            .arg("--record")
            .arg(&record)
            .args(setting.args);
        if !setting.own_episodes {
            command.args(["--episodes", &plan.episodes.to_string()]);
        }
        let output = command
            .output()
            .with_context(|| format!("running {}", plan.bin_dir.join("actor").display()))?;
        if !output.status.success() {
            bail!(
                "actor eval of {policy} ({}) failed: {}",
                setting.title,
                String::from_utf8_lossy(&output.stderr).trim()
            );
        }
        summaries.push(
            serde_json::from_slice(&output.stdout)
                .with_context(|| format!("actor eval of {policy} printed no JSON"))?,
        );
        records.push(record);
    }
    Ok(Row {
        label,
        summaries,
        records,
    })
}

/// Where the learning-curve figure of `recipe` goes.
fn figure_file(plan: &Plan, recipe: &str) -> PathBuf {
    plan.figures_dir.join(format!("results-{recipe}.png"))
}

/// The learning curves of one recipe's seeds (`learner compare`).
fn figure(plan: &Plan, recipe: &str, run_dirs: &[PathBuf]) -> Result<()> {
    std::fs::create_dir_all(&plan.figures_dir)
        .with_context(|| format!("creating {}", plan.figures_dir.display()))?;
    let out = figure_file(plan, recipe);
    let status = Command::new(plan.bin_dir.join("learner"))
        .args(["compare", "--title", recipe, "--out"])
        .arg(&out)
        .args(run_dirs)
        .status()
        .context("running learner compare")?;
    if !status.success() {
        bail!("learner compare for {recipe} failed");
    }
    Ok(())
}

/// Minutes from the start of a run to its first greedy evaluation with ≥ 90 % success at its
/// last curriculum stage's crowd (None if it never got there).
fn minutes_to_90(run_dir: &Path) -> Option<f64> {
    let (records, _) = read_metrics(&run_dir.join("metrics.jsonl")).ok()?;
    let evals = records.iter().filter_map(|r| match r {
        Record::Eval(e) => Some(e),
        _ => None,
    });
    let most = evals.clone().map(|e| e.pedestrians).max()?;
    let updates = evals
        .filter(|e| e.pedestrians == most)
        .find(|e| e.success_rate >= 0.9)?
        .updates;
    records
        .iter()
        .filter_map(|r| match r {
            Record::Learner(l) if l.updates <= updates => Some(l.wall.time_s / 60.0),
            _ => None,
        })
        .next_back()
}

/// A rate in % with its 95 % interval.
fn rate(value: f64, [lo, hi]: [f64; 2]) -> String {
    format!(
        "{:.1} [{:.1}, {:.1}]",
        100.0 * value,
        100.0 * lo,
        100.0 * hi
    )
}

fn time(summary: &EvalSummary) -> String {
    match (summary.mean_time_to_goal, summary.mean_time_to_goal_ci95) {
        (Some(t), Some([lo, hi])) => format!("{t:.2} [{lo:.2}, {hi:.2}]"),
        _ => "–".to_string(),
    }
}

fn percent(value: f64) -> String {
    format!("{:.1}", 100.0 * value)
}

/// One table row of `summary`.
fn table_row(label: &str, summary: &EvalSummary, record: &Path) -> String {
    format!(
        "| {label} | {} | {} | {} | {} | {} | {} | [record]({}) |\n",
        rate(summary.success_rate, summary.success_rate_ci95),
        rate(
            summary.person_collision_rate,
            summary.person_collision_rate_ci95
        ),
        rate(summary.timeout_rate, summary.timeout_rate_ci95),
        time(summary),
        percent(summary.discomfort_frequency),
        percent(summary.danger_frequency),
        record.display(),
    )
}

/// Mean and min–max of `field` over `rows`' summaries of setting `s`.
fn spread(rows: &[Row], s: usize, field: fn(&EvalSummary) -> f64) -> String {
    let values: Vec<f64> = rows.iter().map(|r| field(&r.summaries[s])).collect();
    if values.is_empty() {
        return "–".to_string();
    }
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    format!(
        "**{:.1}** ({:.1}–{:.1})",
        100.0 * mean,
        100.0 * lo,
        100.0 * hi
    )
}

/// The generated part of RESULTS.md.
fn render(plan: &Plan, groups: &[(&Recipe, Vec<Row>)], baselines: &[Row]) -> String {
    let mut md = format!(
        "`experiments results --recipes {} --seeds {} --duration {} \
         --episodes {} --eval-seed {}` ({} actors per run; {} cores; configurations: {}). Rates \
         in %, with 95 % confidence intervals (Wilson); time to goal in s over successes \
         (bootstrap interval); discomfort: share of steps with a person within {} m (edge to \
         edge); CrowdNav's: within 0.2 m.\n\n",
        groups
            .iter()
            .map(|(recipe, _)| recipe.name.as_str())
            .collect::<Vec<_>>()
            .join(","),
        plan.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(","),
        plan.duration.as_secs(),
        plan.episodes,
        plan.eval_seed,
        plan.actors,
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        groups
            .iter()
            .map(|(recipe, _)| format!("{} {}", recipe.name, recipe.source))
            .collect::<Vec<_>>()
            .join(", "),
        throng_shared::run::DISCOMFORT_DISTANCE,
    );
    for (s, setting) in SETTINGS.iter().enumerate() {
        md.push_str(&format!("### {}\n\n", setting.title));
        md.push_str(
            "| policy | success | person collisions | timeouts | time to goal | discomfort | CrowdNav discomfort | record |\n|---|---|---|---|---|---|---|---|\n",
        );
        for (recipe, rows) in groups {
            for row in rows {
                md.push_str(&table_row(&row.label, &row.summaries[s], &row.records[s]));
            }
            md.push_str(&format!(
                "| {} mean (min–max) of {} seeds | {} | {} | {} | | {} | | |\n",
                recipe.name,
                rows.len(),
                spread(rows, s, |e| e.success_rate),
                spread(rows, s, |e| e.person_collision_rate),
                spread(rows, s, |e| e.timeout_rate),
                spread(rows, s, |e| e.discomfort_frequency),
            ));
        }
        for row in baselines {
            md.push_str(&table_row(&row.label, &row.summaries[s], &row.records[s]));
        }
        if setting.own_episodes {
            for (method, success) in PUBLISHED {
                md.push_str(&format!(
                    "| {method} (published, full human states) | {:.1} | | | | | | |\n",
                    100.0 * success
                ));
            }
        }
        md.push('\n');
    }
    md.push_str(
        "### Training\n\n| run | minutes to 90 % greedy success at the last stage |\n|---|---|\n",
    );
    for (recipe, rows) in groups {
        for (row, &seed) in rows.iter().zip(&plan.seeds) {
            let minutes = minutes_to_90(run_of(recipe, seed).1.root())
                .map_or("never".to_string(), |m| format!("{m:.1}"));
            md.push_str(&format!("| {} | {minutes} |\n", row.label));
        }
    }
    md.push('\n');
    for (recipe, _) in groups {
        let figure = figure_file(plan, &recipe.name);
        md.push_str(&format!(
            "![{0}: greedy success of each seed (thin) and their mean (bold)]({1})\n\n",
            recipe.name,
            figure.display()
        ));
    }
    md
}

/// Replaces what lies between the markers of `file` with `markdown` (appends the markers when
/// the file has none), atomically.
fn write_between_markers(file: &Path, markdown: &str) -> Result<()> {
    let text = match std::fs::read_to_string(file) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", file.display())),
    };
    let block = format!("{BEGIN}\n{markdown}{END}");
    let updated = match (text.find(BEGIN), text.find(END)) {
        (Some(begin), Some(end)) if end > begin => {
            format!("{}{block}{}", &text[..begin], &text[end + END.len()..])
        }
        (None, None) => format!("{text}\n{block}\n"),
        _ => bail!(
            "{}: its results markers are broken (one without the other, or out of order); fix them by hand",
            file.display()
        ),
    };
    throng_shared::run::write_atomic(file, updated.as_bytes())
        .with_context(|| format!("writing {}", file.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generated_block_replaces_the_old_one_and_keeps_the_rest() {
        let dir = std::env::temp_dir().join(format!("throng-results-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("RESULTS.md");
        std::fs::write(&file, "# Results\n\nnarrative\n").unwrap();
        write_between_markers(&file, "first table\n").unwrap();
        write_between_markers(&file, "second table\n").unwrap();
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.starts_with("# Results\n\nnarrative\n"), "{text}");
        assert!(
            text.contains("second table") && !text.contains("first table"),
            "{text}"
        );
        assert_eq!(text.matches(BEGIN).count(), 1);
        std::fs::write(&file, format!("{END} then {BEGIN}")).unwrap();
        let error = write_between_markers(&file, "x").unwrap_err().to_string();
        assert!(error.contains("markers are broken"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn each_recipe_trains_on_its_own_configuration() {
        let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/configs");
        let defaults = Config::load(None, &[]).unwrap();
        let td3 = Recipe::load("td3", &folder, &[]).unwrap();
        let td3_file = folder.join("td3.toml");
        assert_eq!(
            td3.config,
            Config::load(Some(td3_file.as_path()), &[]).unwrap()
        );
        assert_eq!(td3.config.run.algorithm, Algorithm::Td3);
        assert_ne!(
            td3.config.replay.samples_per_insert, defaults.replay.samples_per_insert,
            "the test needs a recipe that differs from the defaults"
        );
        assert_eq!(td3.source, td3_file.display().to_string());
        let crowdnav = Recipe::load("dqn-crowdnav", &folder, &[]).unwrap();
        assert_eq!(crowdnav.config.run.algorithm, Algorithm::Dqn);
        assert!(!crowdnav.config.scenario.robot_visible);
        let dqn = Recipe::load("dqn", &folder, &["run.seed=7".into()]).unwrap();
        let mut seven = defaults.clone();
        seven.run.seed = 7;
        assert_eq!(dqn.config, seven, "dqn has no file: the defaults");
        assert_eq!(dqn.source, "the embedded defaults --set run.seed=7");
        let error = Recipe::load("sarl", &folder, &[]).unwrap_err().to_string();
        assert!(error.contains("no recipe sarl"), "{error}");
        let error = Recipe::load("td3", Path::new("no/such/dir"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("no/such/dir") && error.contains("--recipe-dir"),
            "{error}"
        );
    }

    #[test]
    fn rates_are_printed_with_their_intervals() {
        assert_eq!(rate(0.95, [0.8883, 0.9785]), "95.0 [88.8, 97.9]");
    }
}
