//! `actor`: runs one actor of a training run, or evaluates, renders and benchmarks policies.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Parser;
use throng_actor::card;
use throng_actor::cli::{
    BenchSimArgs, Cli, Command, EvalArgs, EvaluateArgs, ModelsArgs, PolicyConfig, RenderArgs,
    RunArgs, TuneSfmArgs,
};
use throng_actor::evaluation::{evaluate, failures, summarize};
use throng_actor::policy::{OrcaRobot, Policy, SocialForceRobot, load_learned};
use throng_actor::process::actor::check_identity;
use throng_actor::process::{evaluator, yield_to_learner};
use throng_actor::sim::robot::ActionGrid;
use throng_actor::tools::{bench, render, tune};
use throng_actor::{Actor, ActorIdentity, Env};
use throng_networks::network::device;
use throng_shared::config::Protocol;
use throng_shared::run::RunDir;
use throng_shared::seed::Rng;
use throng_shared::{Config, RunNamespace, Stop};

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
        Command::Run(args) => run_actor(args),
        Command::Eval(args) => eval(args),
        Command::Models(args) => models(args),
        Command::Render(args) => render_episode(args),
        Command::BenchSim(args) => bench_sim(args),
        Command::TuneSfm(args) => tune_sfm(args),
        Command::Evaluate(args) => run_evaluator(args),
    }
}

/// `actor run`: one actor of a training run, until SIGINT/SIGTERM.
fn run_actor(args: RunArgs) -> Result<()> {
    let config = args.config.load()?;
    yield_to_learner_if_configured(&config);
    let identity = ActorIdentity {
        actor_id: args.actor_id,
        actors: args.actors,
        incarnation: args.incarnation.unwrap_or_else(default_incarnation),
    };
    check_identity(&config, &identity)?;
    let _span = tracing::info_span!("actor", id = args.actor_id).entered();
    let ns = RunNamespace::in_domain(&args.run_id, args.domain.as_deref())?;
    let run_dir = RunDir::new(&config.run.runs_dir, &args.run_id);
    let stop = Stop::from_signals().context("installing the SIGINT/SIGTERM handler")?;
    let result = Actor::new(&config, identity, run_dir).run(&ns, &stop);
    throng_shared::services::remove_run_files_if_last(&ns);
    result.context("actor failed")?;
    Ok(())
}

/// `actor eval`: a policy on seeded episodes, one table (or JSON), and its record.
fn eval(args: EvalArgs) -> Result<()> {
    let protocol = args.scenario.protocol;
    let episodes = args
        .episodes
        .unwrap_or(protocol.map_or(200, Protocol::episodes));
    let config = args.scenario.apply(&args.config.load_for(&args.policy)?)?;
    let make = make_policy(&args.policy, &config)?;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = indicatif::ProgressBar::new(episodes as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} episodes {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let seed = args.seed;
    let results = evaluate(&config, &*make, episodes, seed, threads, &|| bar.inc(1));
    bar.finish_and_clear();
    let summary = summarize(&results, &args.policy, &config, seed);
    let failures = failures(&results, seed);
    if let Some(file) = args.record {
        write_record(
            &file,
            &args.policy,
            protocol,
            &config,
            seed,
            &summary,
            &results,
        )?;
    }
    if args.json {
        let mut value = serde_json::to_value(&summary)?;
        value["failures"] = serde_json::to_value(&failures)?;
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    print!("{}", summary.table());
    if !failures.is_empty() {
        println!("Not reached (draw one with `actor render --seed SEED`, same options):");
        for f in &failures {
            println!(
                "  episode {:>4}  seed {:>20}  {:?}",
                f.episode, f.seed, f.outcome
            );
        }
    }
    Ok(())
}

/// `actor models`: the tables made from the shipped models' cards and records.
fn models(args: ModelsArgs) -> Result<()> {
    let models = card::read_models(&args.dir)?;
    let mut rows = card::model_rows(&models, &args.dir.display().to_string());
    rows.extend(card::baseline_rows(
        &args.baselines,
        &args.baselines.display().to_string(),
    )?);
    let parts = [
        (
            args.dir.join("README.md"),
            card::MODELS_README,
            card::readme_section(&models),
        ),
        (
            args.results.clone(),
            card::RESULTS_TABLE,
            card::results_table(&rows),
        ),
        (
            args.results,
            card::RECIPES_TABLE,
            card::recipe_table(&models, &args.dir.display().to_string()),
        ),
    ];
    for (file, markers, body) in parts {
        if !args.write {
            println!("{}:\n\n{body}", file.display());
            continue;
        }
        let text = std::fs::read_to_string(&file)
            .with_context(|| format!("reading {}", file.display()))?;
        std::fs::write(&file, card::with_section(&text, markers, &body))
            .with_context(|| format!("writing {}", file.display()))?;
        println!("wrote {}", file.display());
    }
    Ok(())
}

/// `actor render`: one episode drawn top-down, as a PNG or a GIF.
fn render_episode(args: RenderArgs) -> Result<()> {
    let config = args.scenario.apply(&args.config.load_for(&args.policy)?)?;
    let mut policy = make_policy(&args.policy, &config)?();
    let mut env = Env::new(&config);
    let trace = render::record(&mut env, &mut policy, args.seed);
    // The policy's name, not its whole path, titles the picture.
    let name = Path::new(&args.policy)
        .file_name()
        .map_or(args.policy.clone(), |n| n.to_string_lossy().into_owned());
    let what = format!(
        "{name} | {:?} | {} people | seed {}",
        config.scenario.name, config.scenario.pedestrians, args.seed
    );
    let out = &args.out;
    match out.extension().and_then(|e| e.to_str()) {
        Some("gif") => render::gif(&env, &trace, &what, out, args.frame_steps)?,
        Some("png") => render::png(&env, &trace, &what, out)?,
        _ => bail!("--out must end in .png or .gif"),
    }
    println!(
        "wrote {} ({:?} after {} steps)",
        out.display(),
        trace.outcome,
        trace.robot.len() - 1
    );
    Ok(())
}

/// `actor bench-sim`: env steps/s and laser scans/s on one core.
fn bench_sim(args: BenchSimArgs) -> Result<()> {
    let config = args.scenario.apply(&args.config.load()?)?;
    let result = bench::run(&config, args.steps, args.scans);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
        return Ok(());
    }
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
    Ok(())
}

/// `actor tune-sfm`: the Social Force baseline's grid search.
fn tune_sfm(args: TuneSfmArgs) -> Result<()> {
    let config = args.scenario.apply(&args.config.load()?)?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let points = tune::grid(
        &config,
        &args.strengths,
        &args.ranges,
        &args.crowds,
        args.episodes,
        args.seed,
        threads,
    );
    println!(
        "Social Force baseline grid: {:?}, {} episodes per point and crowd size, seed {}",
        config.scenario.name, args.episodes, args.seed
    );
    print!("{}", tune::table(&points, &args.crowds));
    Ok(())
}

/// `actor evaluate`: a training run's greedy evaluator, until SIGINT/SIGTERM.
fn run_evaluator(args: EvaluateArgs) -> Result<()> {
    let config = args.config.load()?;
    let _span = tracing::info_span!("evaluator").entered();
    let ns = RunNamespace::new(&args.run_id)?;
    let stop = Stop::from_signals().context("installing the SIGINT/SIGTERM handler")?;
    let result = evaluator::run(&config, &ns, &stop);
    throng_shared::services::remove_run_files_if_last(&ns);
    result
}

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

/// [`yield_to_learner`] when `actor.yield_to_learner` asks for it; a refusal only costs speed.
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
