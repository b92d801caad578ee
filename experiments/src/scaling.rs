//! The scaling experiment: one timed run per actor count, then a CSV and a plot of env
//! steps/s, transitions ingested/s and learner updates/s against the number of actors.
//! With [`RemoteActors`], every run also has actors on another host (or, by default, in a second
//! iceoryx2 domain of this machine) joined through the bridge; the CSV's `actors` counts both.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use throng_shared::Stop;
use throng_shared::run::{ActorReport, LearnerReport, ReplayReport, Role, RunDir};

use throng_bridge::keys;
use throng_bridge::link::Security;
use throng_supervisor::supervisor::{self, Host, Launch};

/// CSV header of [`Row`]s, plus the machine's core count.
const HEADER: &str = "actors,env_steps_per_s,ingested_per_s,updates_per_s,cores";

/// The actors each run of the experiment adds on another host (`base.host` says how many and
/// where the bridge listens).
#[derive(Debug, Clone)]
pub struct RemoteActors {
    /// The endpoint the actor host connects to (the learner host's address).
    pub connect: String,
    /// The command that runs `supervisor` on the actor host, such as `ssh host2
    /// /opt/throng/target/release/supervisor`; empty: this machine's supervisor, in a domain and
    /// a runs directory of its own. The experiment's configuration is passed as `--config`, a
    /// file in the output directory, which the actor host must see at the same path.
    pub command: Vec<String>,
    /// Whether the link speaks mutual TLS: each run's keys are made under `<out>/keys/<run-id>/`
    /// (the actor host reads its directory there, at the same path). False: plain TCP.
    pub secure: bool,
}

/// Runs `base` for `duration` once per entry of `actor_counts` (run ids `<prefix>-a<N>`) and
/// writes `<out>/scaling.csv` and `<out>/scaling.png`. Rates are totals over the run's
/// duration, start-up included, as a user would see them.
pub fn experiment(
    base: &Launch,
    actor_counts: &[u32],
    duration: Duration,
    prefix: &str,
    out: &Path,
    remote: Option<&RemoteActors>,
    stop: &Stop,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let config_file = out.join("config.toml");
    throng_shared::run::write_atomic(&config_file, base.config.to_toml().as_bytes())
        .with_context(|| format!("writing {}", config_file.display()))?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let csv = out.join("scaling.csv");
    let mut text = format!("{HEADER}\n");
    for &actors in actor_counts {
        let mut launch = Launch {
            run_id: format!("{prefix}-a{actors}"),
            actors,
            duration: Some(duration),
            ..base.clone()
        };
        let remote_count = launch.all_actors() - actors;
        let actor_keys = match remote {
            Some(r) if r.secure => Some(make_run_keys(&mut launch, r, out)?),
            _ => None,
        };
        eprintln!(
            "scaling: {actors} actor(s) here and {remote_count} remote for {} s",
            duration.as_secs()
        );
        let actor_host = remote
            .map(|r| start_actor_host(&launch, r, actor_keys.as_deref(), &config_file, duration))
            .transpose()?;
        let outcome = supervisor::run(&launch, stop);
        if let Some(mut host) = actor_host {
            let status = host.wait().context("waiting for the actor host")?;
            if !status.success() {
                bail!("the actor host of the run with {actors} actor(s) failed: {status}");
            }
        }
        let outcome = outcome?;
        if stop.requested() {
            bail!(
                "interrupted; {} holds the rows measured so far",
                csv.display()
            );
        }
        if !outcome.clean {
            bail!("the run with {actors} actor(s) did not end cleanly; see its logs");
        }
        let row = measure(&launch, duration)?;
        eprintln!(
            "scaling: {} actor(s) in all: {:.0} env steps/s, {:.0} ingested/s, {:.1} updates/s",
            row.actors, row.env_steps_per_s, row.ingested_per_s, row.updates_per_s
        );
        text.push_str(&format!(
            "{},{:.1},{:.1},{:.2},{cores}\n",
            row.actors, row.env_steps_per_s, row.ingested_per_s, row.updates_per_s
        ));
        // Written after every run, so an interrupted experiment keeps what it measured.
        throng_shared::run::write_atomic(&csv, text.as_bytes())
            .with_context(|| format!("writing {}", csv.display()))?;
    }
    plot(&csv, &out.join("scaling.png"))
}

/// Makes the keys of `launch`'s run under `<out>/keys/<run-id>/` for one actor host reached at
/// `remote.connect`, and gives the learner host's to `launch`; returns the actor host's.
fn make_run_keys(launch: &mut Launch, remote: &RemoteActors, out: &Path) -> Result<PathBuf> {
    let address = remote.connect.split_once('/').map_or("", |(_, a)| a);
    let host = address.rsplit_once(':').map_or(address, |(h, _)| h);
    let plan = keys::KeysPlan {
        run_id: launch.run_id.clone(),
        learner_actors: launch.actors,
        actor_hosts: 1,
        actors_per_host: launch.all_actors() - launch.actors,
        learner_names: vec![host.trim_matches(['[', ']']).to_string()],
    };
    let dir = out.join("keys").join(&launch.run_id);
    keys::make(&plan, &dir)?;
    if let Host::Main {
        listen: Some(listen),
        ..
    } = &mut launch.host
    {
        listen.security = Security::Tls(keys::HostKeys::load(&dir.join(keys::LEARNER))?);
    }
    Ok(dir.join("actors-0"))
}

/// Starts the actor host of `launch`'s remote actors for `duration`, with its keys when the
/// link is secure.
fn start_actor_host(
    launch: &Launch,
    remote: &RemoteActors,
    keys: Option<&Path>,
    config_file: &Path,
    duration: Duration,
) -> Result<std::process::Child> {
    let (program, mut args): (PathBuf, Vec<String>) = match remote.command.split_first() {
        Some((program, args)) => (program.into(), args.to_vec()),
        None => (launch.bin_dir.join("supervisor"), Vec::new()),
    };
    let first = launch.actors;
    args.extend(
        [
            "actors",
            "--run-id",
            &launch.run_id,
            "--connect",
            &remote.connect,
            "--actors",
            &(launch.all_actors() - first).to_string(),
            "--first-actor",
            &first.to_string(),
            "--all-actors",
            &launch.all_actors().to_string(),
            "--duration",
            &duration.as_secs_f64().to_string(),
            "--config",
            &config_file.display().to_string(),
        ]
        .map(str::to_string),
    );
    match keys {
        Some(dir) => args.extend(["--keys".into(), dir.display().to_string()]),
        None => args.push("--insecure".into()),
    }
    if remote.command.is_empty() {
        let runs = launch
            .config
            .run
            .runs_dir
            .join(format!("{}.actors", launch.run_id));
        args.extend(["--set".into(), format!("run.runs_dir={}", runs.display())]);
    }
    Command::new(&program)
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .with_context(|| format!("starting the actor host: {}", program.display()))
}

/// The rates of a finished run, from its processes' reports. Remote actors' env steps are
/// counted by their transitions the replay server received (one per env step).
fn measure(launch: &Launch, duration: Duration) -> Result<Row> {
    let run_dir = RunDir::new(&launch.config.run.runs_dir, &launch.run_id);
    let mut env_steps = 0.0;
    for i in 0..launch.actors {
        env_steps += run_dir
            .read_report::<ActorReport>(Role::Actor(i))?
            .env_steps as f64;
    }
    let replay: ReplayReport = run_dir.read_report(Role::ReplayServer)?;
    let learner: LearnerReport = run_dir.read_report(Role::Learner)?;
    if launch.all_actors() > launch.actors {
        let (local_sent, _) = run_dir.transitions_sent();
        env_steps += replay.received.saturating_sub(local_sent) as f64;
    }
    let secs = duration.as_secs_f64();
    Ok(Row {
        actors: launch.all_actors(),
        env_steps_per_s: env_steps / secs,
        ingested_per_s: replay.received as f64 / secs,
        updates_per_s: learner.updates as f64 / secs,
    })
}

/// One row of the CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Actor processes.
    pub actors: u32,
    /// Env steps per second (all actors).
    pub env_steps_per_s: f64,
    /// Transitions the replay server took in per second.
    pub ingested_per_s: f64,
    /// Learner updates per second.
    pub updates_per_s: f64,
}

/// Reads a CSV written by [`experiment`].
pub fn read(csv: &Path) -> Result<(Vec<Row>, u32)> {
    let text =
        std::fs::read_to_string(csv).with_context(|| format!("reading {}", csv.display()))?;
    let mut rows = Vec::new();
    let mut cores = 0;
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() < 5 {
            bail!(
                "{}:{}: expected 5 columns, found {}",
                csv.display(),
                n + 1,
                f.len()
            );
        }
        let num = |i: usize| -> Result<f64> {
            f[i].parse::<f64>().with_context(|| {
                format!(
                    "{}:{}: column {} is not a number",
                    csv.display(),
                    n + 1,
                    i + 1
                )
            })
        };
        rows.push(Row {
            actors: num(0)? as u32,
            env_steps_per_s: num(1)?,
            ingested_per_s: num(2)?,
            updates_per_s: num(3)?,
        });
        cores = num(4)? as u32;
    }
    if rows.is_empty() {
        bail!("{}: no rows", csv.display());
    }
    Ok((rows, cores))
}

/// Reads one figure of a row.
type Column = fn(&Row) -> f64;

/// Writes the plot of `csv` to `png`.
pub fn plot(csv: &Path, png: &Path) -> Result<()> {
    use plotters::prelude::*;
    let (rows, cores) = read(csv)?;
    throng_shared::plot::register_font();
    let root = BitMapBackend::new(png, (900, 560)).into_drawing_area();
    root.fill(&WHITE).context("drawing")?;
    let max_actors = rows.iter().map(|r| r.actors).max().unwrap_or(1);
    let max_y = rows
        .iter()
        .flat_map(|r| [r.env_steps_per_s, r.ingested_per_s, r.updates_per_s])
        .fold(1.0f64, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("throng scaling on a {cores}-core machine"),
            ("sans-serif", 24),
        )
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(0u32..max_actors + 1, (0.5f64..max_y * 2.0).log_scale())
        .context("drawing")?;
    chart
        .configure_mesh()
        .x_desc("actor processes")
        .y_desc("per second (log scale)")
        .draw()
        .context("drawing")?;
    let series: [(&str, RGBColor, Column); 3] = [
        ("env steps/s", BLUE, |r| r.env_steps_per_s),
        ("transitions ingested/s", GREEN, |r| r.ingested_per_s),
        ("learner updates/s", RED, |r| r.updates_per_s),
    ];
    for (label, color, value) in series {
        let points: Vec<(u32, f64)> = rows.iter().map(|r| (r.actors, value(r).max(0.5))).collect();
        chart
            .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
            .context("drawing")?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(
                points
                    .into_iter()
                    .map(|p| Circle::new(p, 4, color.filled())),
            )
            .context("drawing")?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .context("drawing")?;
    root.present().context("writing the PNG")?;
    Ok(())
}
