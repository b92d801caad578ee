//! `actor`: runs one actor of a training run, or evaluates, renders and benchmarks policies.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use throng_actor::card;
use throng_actor::evaluation::{evaluate, failures, summarize};
use throng_actor::policy::{OrcaRobot, Policy, SocialForceRobot, load_learned};
use throng_actor::process::actor::check_identity;
use throng_actor::process::{evaluator, yield_to_learner};
use throng_actor::sim::robot::ActionGrid;
use throng_actor::tools::{bench, render, tune};
use throng_actor::{Actor, ActorIdentity, Env};
use throng_networks::network::device;
use throng_shared::config::{ConfigArgs, ConfigFiles, Protocol, ScenarioKind};
use throng_shared::run::RunDir;
use throng_shared::seed::Rng;
use throng_shared::{Config, RunNamespace, Stop};

#[derive(Parser)]
#[command(
    name = "actor",
    version,
    about = "throng's actor: simulate the crowd, act, explore, evaluate"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The configuration of a tool (`--config`, `--set`) for a policy.
trait PolicyConfig {
    /// The configuration to run `policy` in.
    fn load_for(&self, policy: &str) -> Result<Config>;
}

impl PolicyConfig for ConfigFiles {
    /// The configuration to run `policy` in: without `--config`, a learned policy's own
    /// training configuration (its scenario, robot and laser: a shipped model needs nothing
    /// handed in), with the `--set` overrides on top; otherwise as [`ConfigFiles::load`].
    fn load_for(&self, policy: &str) -> Result<Config> {
        let file = match (&self.config, policy) {
            (Some(_), _) | (None, "sfm" | "orca" | "random") => None,
            (None, path) => throng_actor::policy::find_policy_file(Path::new(path)),
        };
        let Some(file) = file else {
            return Ok(self.load()?);
        };
        let trained = throng_networks::weights::PolicyFile::read(&file)?.config;
        Ok(Config::from_toml_with(
            &trained.to_toml(),
            &file.display().to_string(),
            &self.overrides,
        )?)
    }
}

/// Scenario options of eval, render and bench-sim.
#[derive(clap::Args, Clone)]
struct ScenarioArgs {
    /// A named protocol laid over the configuration before --scenario and --pedestrians:
    /// `crowdnav` = CrowdNav's test (circle crossing, radius 4 m, 5 ORCA humans who do not see
    /// the robot, 25 s limit); `crowdnav-plus` = CrowdNav++'s (open 12 x 12 m arena, 20 ORCA
    /// humans who do not see the robot and are replaced when they arrive, 49 s limit);
    /// `square-crossing` = CrowdNav's square crossing with 10 such humans; `hallway` = the
    /// thesis's hallway (10 social-force people who see the robot, 60 s). All but the hallway
    /// pin the robot's speed limit to 1.0 m/s; eval runs 500 test cases (the hallway 200)
    /// unless --episodes says otherwise.
    #[arg(long, value_enum)]
    protocol: Option<Protocol>,
    /// The scenario (default: the configuration's).
    #[arg(long, value_enum)]
    scenario: Option<ScenarioKind>,
    /// Pedestrians per episode (default: the configuration's).
    #[arg(long)]
    pedestrians: Option<usize>,
}

impl ScenarioArgs {
    fn apply(&self, config: &Config) -> Result<Config> {
        let mut config = match self.protocol {
            Some(protocol) => protocol.apply(config),
            None => config.clone(),
        };
        if let Some(name) = self.scenario {
            config.scenario.name = name;
            // CrowdNav's crossings have 5 people unless asked otherwise.
            let crossing = matches!(
                config.scenario.name,
                ScenarioKind::CircleCrossing | ScenarioKind::SquareCrossing
            );
            if crossing && self.pedestrians.is_none() && self.protocol.is_none() {
                config.scenario.pedestrians = 5;
            }
        }
        if let Some(n) = self.pedestrians {
            config.scenario.pedestrians = n;
        }
        config.validate()?;
        Ok(config)
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run as actor ACTOR_ID of a training run until SIGINT/SIGTERM.
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        /// The run's id (its namespace for services and its directory under runs/).
        #[arg(long)]
        run_id: String,
        /// This actor's index, 0-based.
        #[arg(long)]
        actor_id: u32,
        /// Number of actors in the run.
        #[arg(long)]
        actors: u32,
        /// Tells restarts apart (default: from the clock and pid).
        #[arg(long)]
        incarnation: Option<u64>,
        /// The iceoryx2 domain of this host, for an actor on a host of actors only (`supervisor
        /// actors --domain`); default: the learner host's.
        #[arg(long)]
        domain: Option<String>,
    },
    /// Evaluate a policy on seeded episodes and print one table.
    Eval {
        #[command(flatten)]
        config: ConfigFiles,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// sfm (the Social Force baseline), orca (the ORCA baseline), random, or a path: a
        /// .weights file, a checkpoint directory, or a run directory (its newest complete
        /// checkpoint).
        #[arg(long)]
        policy: String,
        /// Episodes to run (default 200, or the protocol's).
        #[arg(long)]
        episodes: Option<usize>,
        /// Evaluation seed (keep it apart from training seeds).
        #[arg(long, default_value_t = 1000)]
        seed: u64,
        /// Threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Also write the evaluation record to FILE: the policy's checksum, the protocol, the
        /// seed, the summary, one line per episode and the resolved configuration (text).
        #[arg(long, value_name = "FILE")]
        record: Option<PathBuf>,
    },
    /// Draw one episode top-down: a PNG, or an animated GIF.
    Render {
        #[command(flatten)]
        config: ConfigFiles,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// sfm, orca, random, or a policy path (as for eval).
        #[arg(long)]
        policy: String,
        /// The episode's seed.
        #[arg(long, default_value_t = 1000)]
        seed: u64,
        /// FILE.png or FILE.gif.
        #[arg(long)]
        out: PathBuf,
        /// GIF: steps per frame.
        #[arg(long, default_value_t = 3)]
        frame_steps: usize,
    },
    /// Write the tables made from the shipped models' cards (model.toml), policy files and
    /// evaluation records: models/README.md's table and cards, and RESULTS.md's first table
    /// (every model and baseline record in every protocol). Without --write, print them.
    Models {
        /// The folder of shipped models.
        #[arg(long, default_value = "models")]
        dir: PathBuf,
        /// The baselines' records.
        #[arg(long, default_value = "docs/results/records")]
        baselines: PathBuf,
        /// The results page whose first table is written.
        #[arg(long, default_value = "RESULTS.md")]
        results: PathBuf,
        /// Replace the generated parts of DIR/README.md and RESULTS instead of printing them.
        #[arg(long)]
        write: bool,
    },
    /// Measure env steps/s and laser scans/s on one core.
    BenchSim {
        #[command(flatten)]
        config: ConfigFiles,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Env steps to time.
        #[arg(long, default_value_t = 200_000)]
        steps: u64,
        /// Laser scans to time.
        #[arg(long, default_value_t = 200_000)]
        scans: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Grid-search the Social Force baseline's person strength A and range B.
    TuneSfm {
        #[command(flatten)]
        config: ConfigFiles,
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Strengths A to try.
        #[arg(long, value_delimiter = ',', default_value = "2.1,5,10,20")]
        strengths: Vec<f64>,
        /// Ranges B (m) to try.
        #[arg(long, value_delimiter = ',', default_value = "0.3,0.6,1.0,1.5")]
        ranges: Vec<f64>,
        /// Crowd sizes to tune over.
        #[arg(long, value_delimiter = ',', default_value = "5,10")]
        crowds: Vec<usize>,
        /// Episodes per grid point and crowd size.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Tuning seed: keep it apart from the evaluation seeds (eval's default is 1000).
        #[arg(long, default_value_t = 500)]
        seed: u64,
    },
    /// Run the greedy evaluator of a training run until SIGINT/SIGTERM.
    Evaluate {
        #[command(flatten)]
        config: ConfigFiles,
        /// The run's id.
        #[arg(long)]
        run_id: String,
    },
}

fn main() {
    throng_shared::logging::init("actor");
    if let Err(e) = run(Cli::parse()) {
        tracing::error!("{e:#}");
        eprintln!("actor: error: {e:#}");
        std::process::exit(1);
    }
}

/// The policy `spec` names: `sfm`, `orca`, `random`, or a learned policy's path.
fn make_policy(spec: &str, config: &Config) -> Result<Box<dyn Fn() -> Policy + Sync>> {
    match spec {
        "sfm" => {
            let config = config.clone();
            Ok(Box::new(move || {
                Policy::SocialForce(SocialForceRobot::new(&config))
            }))
        }
        "orca" => {
            let config = config.clone();
            Ok(Box::new(move || Policy::Orca(OrcaRobot::new(&config))))
        }
        "random" => {
            let grid = ActionGrid::new(config);
            Ok(Box::new(move || Policy::Random(grid.clone(), Rng::new(0))))
        }
        path => {
            let path = PathBuf::from(path);
            // Load once now so a bad path fails before any episode runs.
            load_learned(&path, config, device(config.learner.backend))?;
            let config = config.clone();
            Ok(Box::new(move || {
                let learned = load_learned(&path, &config, device(config.learner.backend));
                // Loaded successfully a moment ago; the file is read-only to us.
                Policy::Learned(Box::new(
                    learned.unwrap_or_else(|e| panic!("policy reload failed: {e}")),
                ))
            }))
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            config,
            run_id,
            actor_id,
            actors,
            incarnation,
            domain,
        } => {
            let config = config.load()?;
            yield_to_learner_if_configured(&config);
            let identity = ActorIdentity {
                actor_id,
                actors,
                incarnation: incarnation.unwrap_or_else(default_incarnation),
            };
            check_identity(&config, &identity)?;
            let _span = tracing::info_span!("actor", id = actor_id).entered();
            let ns = RunNamespace::in_domain(&run_id, domain.as_deref())?;
            let run_dir = RunDir::new(&config.run.runs_dir, &run_id);
            let stop = Stop::from_signals().context("installing the SIGINT/SIGTERM handler")?;
            let result = Actor::new(&config, identity, run_dir).run(&ns, &stop);
            throng_shared::services::remove_run_files_if_last(&ns);
            result.context("actor failed")?;
        }
        Command::Eval {
            config,
            scenario,
            policy,
            episodes,
            seed,
            threads,
            json,
            record,
        } => {
            let protocol = scenario.protocol;
            let episodes = episodes.unwrap_or(scenario.protocol.map_or(200, Protocol::episodes));
            let config = scenario.apply(&config.load_for(&policy)?)?;
            let make = make_policy(&policy, &config)?;
            let threads = threads
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let bar = indicatif::ProgressBar::new(episodes as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} episodes {elapsed}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            let results = evaluate(&config, &*make, episodes, seed, threads, &|| bar.inc(1));
            bar.finish_and_clear();
            let summary = summarize(&results, &policy, &config, seed);
            let failures = failures(&results, seed);
            if let Some(file) = record {
                write_record(&file, &policy, protocol, &config, seed, &summary, &results)?;
            }
            if json {
                let mut value = serde_json::to_value(&summary)?;
                value["failures"] = serde_json::to_value(&failures)?;
                println!("{}", serde_json::to_string_pretty(&value)?);
            } else {
                print!("{}", summary.table());
                if !failures.is_empty() {
                    println!(
                        "Not reached (draw one with `actor render --seed SEED`, same options):"
                    );
                    for f in &failures {
                        println!(
                            "  episode {:>4}  seed {:>20}  {:?}",
                            f.episode, f.seed, f.outcome
                        );
                    }
                }
            }
        }
        Command::Models {
            dir,
            baselines,
            results,
            write,
        } => {
            let models = card::read_models(&dir)?;
            let mut rows = card::model_rows(&models, &dir.display().to_string());
            rows.extend(card::baseline_rows(
                &baselines,
                &baselines.display().to_string(),
            )?);
            let parts = [
                (
                    dir.join("README.md"),
                    card::MODELS_README,
                    card::readme_section(&models),
                ),
                (results, card::RESULTS_TABLE, card::results_table(&rows)),
            ];
            for (file, markers, body) in parts {
                if !write {
                    println!("{}:\n\n{body}", file.display());
                    continue;
                }
                let text = std::fs::read_to_string(&file)
                    .with_context(|| format!("reading {}", file.display()))?;
                std::fs::write(&file, card::with_section(&text, markers, &body))
                    .with_context(|| format!("writing {}", file.display()))?;
                println!("wrote {}", file.display());
            }
        }
        Command::Render {
            config,
            scenario,
            policy,
            seed,
            out,
            frame_steps,
        } => {
            let config = scenario.apply(&config.load_for(&policy)?)?;
            let mut policy_now = make_policy(&policy, &config)?();
            let mut env = Env::new(&config);
            let trace = render::record(&mut env, &mut policy_now, seed);
            // The policy's name, not its whole path, titles the picture.
            let name = Path::new(&policy)
                .file_name()
                .map_or(policy.clone(), |n| n.to_string_lossy().into_owned());
            let what = format!(
                "{name} | {:?} | {} people | seed {seed}",
                config.scenario.name, config.scenario.pedestrians
            );
            match out.extension().and_then(|e| e.to_str()) {
                Some("gif") => render::gif(&env, &trace, &what, &out, frame_steps)?,
                Some("png") => render::png(&env, &trace, &what, &out)?,
                _ => bail!("--out must end in .png or .gif"),
            }
            println!(
                "wrote {} ({:?} after {} steps)",
                out.display(),
                trace.outcome,
                trace.robot.len() - 1
            );
        }
        Command::BenchSim {
            config,
            scenario,
            steps,
            scans,
            json,
        } => {
            let config = scenario.apply(&config.load()?)?;
            let result = bench::run(&config, steps, scans);
            if json {
                println!("{}", serde_json::to_string_pretty(&result)?);
            } else {
                println!(
                    "env steps: {:.0}/s ({:.2} µs/step, {:?}, {} pedestrians, {} beams, one core)",
                    result.steps_per_second,
                    result.micros_per_step,
                    config.scenario.name,
                    config.scenario.pedestrians,
                    config.laser.beams()
                );
                println!(
                    "laser scans: {:.0}/s ({:.2} µs/scan, {} beams, 20 discs, 10 segments)",
                    result.scans_per_second,
                    result.micros_per_scan,
                    config.laser.beams()
                );
            }
        }
        Command::TuneSfm {
            config,
            scenario,
            strengths,
            ranges,
            crowds,
            episodes,
            seed,
        } => {
            let config = scenario.apply(&config.load()?)?;
            let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
            let points = tune::grid(
                &config, &strengths, &ranges, &crowds, episodes, seed, threads,
            );
            println!(
                "Social Force baseline grid: {:?}, {episodes} episodes per point and crowd size, seed {seed}",
                config.scenario.name
            );
            print!("{}", tune::table(&points, &crowds));
        }
        Command::Evaluate { config, run_id } => {
            let config = config.load()?;
            let _span = tracing::info_span!("evaluator").entered();
            let ns = RunNamespace::new(&run_id)?;
            let stop = Stop::from_signals().context("installing the SIGINT/SIGTERM handler")?;
            let result = evaluator::run(&config, &ns, &stop);
            throng_shared::services::remove_run_files_if_last(&ns);
            result?;
        }
    }
    Ok(())
}

/// [`yield_to_learner`] when `actor.yield_to_learner` asks for it; a refusal only costs speed.
/// Writes the evaluation record of `results` to `file` (see `throng_actor::record`).
fn write_record(
    file: &Path,
    policy: &str,
    protocol: Option<Protocol>,
    config: &Config,
    seed: u64,
    summary: &throng_shared::run::EvalSummary,
    results: &[throng_actor::evaluation::EpisodeResult],
) -> Result<()> {
    let policy_xxh3 = match throng_actor::policy::find_policy_file(Path::new(policy)) {
        Some(path) if !matches!(policy, "sfm" | "orca" | "random") => {
            let bytes = std::fs::read(&path)
                .with_context(|| format!("reading {} for its checksum", path.display()))?;
            Some(throng_shared::checksum::checksum(&bytes))
        }
        _ => None,
    };
    let command = std::env::args()
        .map(|a| if a.contains(' ') { format!("'{a}'") } else { a })
        .collect::<Vec<_>>()
        .join(" ");
    let header = throng_actor::record::RecordHeader {
        command: &command,
        policy,
        policy_xxh3,
        protocol: protocol.map(Protocol::name),
        config,
        seed,
    };
    let text = throng_actor::record::render(&header, summary, results);
    if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    // Written beside and renamed, so a failed write never leaves half a record.
    let partial = file.with_extension("partial");
    std::fs::write(&partial, text).with_context(|| format!("writing {}", partial.display()))?;
    std::fs::rename(&partial, file).with_context(|| format!("writing {}", file.display()))?;
    Ok(())
}

fn yield_to_learner_if_configured(config: &Config) {
    if config.actor.yield_to_learner
        && let Err(e) = yield_to_learner()
    {
        tracing::warn!("could not yield the CPU to the learner (SCHED_IDLE): {e}");
    }
}

fn default_incarnation() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    throng_shared::seed::mix64(nanos ^ u64::from(std::process::id()))
}
