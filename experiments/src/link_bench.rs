//! `experiments bench-link`: what the bridge between hosts carries, against local shared memory,
//! measured in one run on this machine. Two bridge processes (`supervisor link`, one per
//! iceoryx2 domain, as two hosts would run them) are joined over 127.0.0.1; then, alternating:
//!
//! - **transitions/s**: a publisher sends full transition batches as fast as the path takes
//!   them (lossless, with back-pressure), and a subscriber in the learner host's domain reads
//!   each batch as it arrives (its sequence and every transition's reward), once from the
//!   same domain (shared memory) and once from the other domain through both bridges, while
//!   the learner host publishes weights every 100 ms, as a run's learner does (so that the
//!   link carries traffic both ways, and a missing batch fails the bench);
//! - **weight latency**: the learner host publishes weights of the default network's size
//!   every 100 ms, and subscribers in both domains note when each version arrives.
//!
//! The bridges speak mutual TLS with keys made for the bench, and seal the weights, as a run's
//! do; `--insecure` measures plain TCP.

use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use throng_shared::Stop;
use throng_shared::config::Config;
use throng_shared::services::{self, RunNamespace};
use throng_shared::wire::{TRANSITIONS_PER_BATCH, TransitionBatch, WeightsHeader};

use throng_bridge::keys;
use throng_supervisor::supervisor::bin_dir_or_own;

/// The remote side's domain.
const DOMAIN: &str = "bench";
/// Weights publications per second.
const WEIGHTS_PERIOD: Duration = Duration::from_millis(100);

/// One measurement of both paths.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct LinkFigures {
    /// Transitions per second read from shared memory on one host.
    pub local_transitions_per_s: f64,
    /// The same, sent on the other host and carried by the bridge.
    pub bridged_transitions_per_s: f64,
    /// Median and 99th percentile of the weights' delivery, one host (ms).
    pub local_weights_ms: (f64, f64),
    /// The same across the bridge (ms).
    pub bridged_weights_ms: (f64, f64),
    /// Parameters per weights publication.
    pub weights_values: usize,
    /// Whether the bridges spoke mutual TLS (and sealed the weights).
    pub secure: bool,
}

/// Runs `rounds` rounds of `seconds` per path and figure; prints and returns each round.
pub fn run(
    config: &Config,
    seconds: f64,
    rounds: u32,
    weights_values: usize,
    secure: bool,
) -> Result<Vec<LinkFigures>> {
    let run_id = format!("bench-link-{}", std::process::id());
    let main = RunNamespace::new(&run_id)?;
    let remote = RunNamespace::in_domain(&run_id, Some(DOMAIN))?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("choosing a free port on 127.0.0.1")?
        .port();
    let keys = std::env::temp_dir().join(format!("throng-{run_id}-keys"));
    let (endpoint, learner_side, actor_side) = if secure {
        let plan = keys::KeysPlan {
            run_id: run_id.clone(),
            learner_actors: 1,
            actor_hosts: 1,
            actors_per_host: 1,
            learner_names: vec!["127.0.0.1".into()],
        };
        keys::make(&plan, &keys)?;
        let dir = |name: &str| keys.join(name).display().to_string();
        (
            format!("tls/127.0.0.1:{port}"),
            vec!["--keys".to_string(), dir(keys::LEARNER)],
            vec!["--keys".to_string(), dir("actors-0")],
        )
    } else {
        let insecure = vec!["--insecure".to_string()];
        (format!("tcp/127.0.0.1:{port}"), insecure.clone(), insecure)
    };
    let links = [
        spawn_link(&run_id, &["--listen", &endpoint], &learner_side),
        spawn_link(
            &run_id,
            &["--connect", &endpoint, "--domain", DOMAIN],
            &actor_side,
        ),
    ];
    let mut links = Links(links.into_iter().collect::<Result<_>>()?);
    let paths = Paths {
        main: &main,
        remote: &remote,
        secure,
    };
    let figures = measure(config, &paths, seconds, rounds, weights_values);
    // However the measurement ended: the bridges stopped, then no file of the bench left.
    let stopped = links.stop();
    drop(links);
    services::remove_run_files_if_last(&main);
    services::remove_run_files_if_last(&remote);
    if secure {
        let _ = std::fs::remove_dir_all(&keys);
    }
    stopped?;
    figures
}

/// The two hosts' namespaces, joined by the bridges.
struct Paths<'a> {
    main: &'a RunNamespace,
    remote: &'a RunNamespace,
    /// Whether the bridges speak TLS.
    secure: bool,
}

/// The rounds of [`run`], with the bridges between the two hosts up.
fn measure(
    config: &Config,
    paths: &Paths,
    seconds: f64,
    rounds: u32,
    weights_values: usize,
) -> Result<Vec<LinkFigures>> {
    let (main, remote) = (paths.main, paths.remote);
    let duration = Duration::from_secs_f64(seconds);
    let mut figures = Vec::new();
    for round in 1..=rounds {
        let local = transitions_per_s(config, paths, false, duration, round, weights_values)?;
        let bridged = transitions_per_s(config, paths, true, duration, round, weights_values)?;
        let (local_weights_ms, bridged_weights_ms) =
            weights_latency(config, main, remote, duration, weights_values, round)?;
        let f = LinkFigures {
            local_transitions_per_s: local,
            bridged_transitions_per_s: bridged,
            local_weights_ms,
            bridged_weights_ms,
            weights_values,
            secure: paths.secure,
        };
        let security = if paths.secure { "TLS" } else { "plain TCP" };
        println!(
            "round {round} ({security}): transitions/s local {:.0}, bridged {:.0} ({:.2} of local); weights ({} values) median / p99 local {:.2} / {:.2} ms, bridged {:.2} / {:.2} ms",
            f.local_transitions_per_s,
            f.bridged_transitions_per_s,
            f.bridged_transitions_per_s / f.local_transitions_per_s,
            weights_values,
            f.local_weights_ms.0,
            f.local_weights_ms.1,
            f.bridged_weights_ms.0,
            f.bridged_weights_ms.1
        );
        figures.push(f);
    }
    Ok(figures)
}

/// The bridge processes, stopped (SIGINT, then waited for) however the bench ends.
struct Links(Vec<Child>);

impl Links {
    fn stop(&mut self) -> Result<()> {
        for child in &mut self.0 {
            // SAFETY: kill(2) on our own child's pid.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGINT);
            }
        }
        for mut child in self.0.drain(..) {
            let status = child.wait().context("waiting for a bridge process")?;
            if !status.success() {
                return Err(anyhow!("a bridge process failed: {status}"));
            }
        }
        Ok(())
    }
}

impl Drop for Links {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn spawn_link(run_id: &str, side: &[&str], security: &[String]) -> Result<Child> {
    let exe = bin_dir_or_own(None)?.join("supervisor");
    Command::new(exe)
        .args([
            "link",
            "--run-id",
            run_id,
            "--first-actor",
            "1",
            "--actors",
            "1",
        ])
        .args(side)
        .args(security)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .context("starting a bridge process")
}

/// Full batches per second from a publisher to a reader in the learner host's domain, over
/// `duration` from the first arrival; × [`TRANSITIONS_PER_BATCH`]. The publisher is in the other
/// domain when `bridged`, and the learner host publishes weights of `weights_values` meanwhile.
/// Batches of an earlier measurement (another incarnation) still under way are skipped.
fn transitions_per_s(
    config: &Config,
    paths: &Paths,
    bridged: bool,
    duration: Duration,
    round: u32,
    weights_values: usize,
) -> Result<f64> {
    let to = paths.main;
    let from = if bridged { paths.remote } else { paths.main };
    let incarnation = 2 * u64::from(round) + u64::from(bridged);
    // Actor 1 is the one both bridges carry; actor 0 stays on its host.
    let actor = u32::from(bridged);
    let node = to.node("bench-reader")?;
    let subscriber = services::open_transitions(&node, to, config, actor)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("subscribing to transitions: {e:?}"))?;
    let stopping = Stop::manual();
    let sender = {
        let (from, config, stopping) = (from.clone(), config.clone(), stopping.clone());
        std::thread::spawn(move || send_batches(&from, &config, actor, incarnation, stopping))
    };
    let weights = {
        let (to, config, stopping) = (to.clone(), config.clone(), stopping.clone());
        // Versions below the next weights_latency round's.
        let base = weights_base(round) - (1 << 31);
        std::thread::spawn(move || {
            publish_weights(
                &to,
                &config,
                weights_values,
                base,
                || stopping.requested(),
                |_| Ok(()),
            )
        })
    };
    let mut first: Option<Instant> = None;
    let (mut batches, mut expected, mut checksum) = (0u64, None, 0.0f64);
    let deadline = Instant::now() + duration * 4;
    while first.is_none_or(|t| t.elapsed() < duration) && Instant::now() < deadline {
        let Some(sample) = subscriber.receive().context("receiving a batch")? else {
            std::thread::yield_now();
            continue;
        };
        let batch = sample.payload();
        if batch.incarnation != incarnation {
            continue;
        }
        if expected.is_some_and(|s| s != batch.sequence) {
            return Err(anyhow!(
                "batch {} arrived where {expected:?} was due",
                batch.sequence
            ));
        }
        expected = Some(batch.sequence + 1);
        checksum += batch
            .transitions
            .iter()
            .map(|t| f64::from(t.reward))
            .sum::<f64>();
        if first.is_none() {
            first = Some(Instant::now());
        } else {
            batches += 1;
        }
    }
    stopping.request();
    let elapsed = first.map_or(Duration::ZERO, |t| t.elapsed()).as_secs_f64();
    sender
        .join()
        .map_err(|_| anyhow!("the sending thread panicked"))??;
    weights
        .join()
        .map_err(|_| anyhow!("the weights thread panicked"))??;
    drop(subscriber);
    std::hint::black_box(checksum);
    if batches == 0 {
        return Err(anyhow!("no batch arrived within {:?}", duration * 4));
    }
    Ok(batches as f64 * TRANSITIONS_PER_BATCH as f64 / elapsed)
}

/// Sends full batches on `transitions/<actor>` of `ns` until `stopping`.
fn send_batches(
    ns: &RunNamespace,
    config: &Config,
    actor: u32,
    incarnation: u64,
    stopping: Stop,
) -> Result<()> {
    let node = ns.node("bench-sender")?;
    let service = services::open_transitions(&node, ns, config, actor)?;
    let publisher =
        services::transitions_publisher(&service, stopping.clone(), Duration::from_millis(200))?;
    let mut batch = TransitionBatch::empty(actor, incarnation);
    batch.len = TRANSITIONS_PER_BATCH as u32;
    for t in &mut batch.transitions {
        t.reward = 1.0;
    }
    while !stopping.requested() {
        let mut sample = publisher.loan_uninit().context("loaning a batch")?;
        sample.payload_mut().write(*batch);
        // SAFETY: written just above.
        let sample = unsafe { sample.assume_init() };
        if sample.send().is_err() {
            // Only when stopping: the reader has gone.
            break;
        }
        batch.sequence += 1;
        batch.sent_before += TRANSITIONS_PER_BATCH as u64;
    }
    Ok(())
}

/// Median and 99th-percentile delivery times (ms) of weights published in `main` to a
/// subscriber in `main` and to one in `remote`. Round `round` numbers its versions after every
/// earlier round's, so that the last one of an earlier round (history) is never taken for one
/// of this round's.
fn weights_latency(
    config: &Config,
    main: &RunNamespace,
    remote: &RunNamespace,
    duration: Duration,
    values: usize,
    round: u32,
) -> Result<((f64, f64), (f64, f64))> {
    let base = weights_base(round);
    let sent: Arc<Mutex<Vec<Instant>>> = Arc::new(Mutex::new(Vec::new()));
    let stopping = Stop::manual();
    let readers: Vec<_> = [main.clone(), remote.clone()]
        .into_iter()
        .map(|ns| {
            let (config, sent, stopping) = (config.clone(), sent.clone(), stopping.clone());
            std::thread::spawn(move || read_weights(&ns, &config, &sent, base, &stopping))
        })
        .collect();
    // The readers and the bridge's remote side connect first.
    std::thread::sleep(Duration::from_millis(500));
    let started = Instant::now();
    publish_weights(
        main,
        config,
        values,
        base,
        || started.elapsed() >= duration,
        |at| {
            sent.lock().map_err(|_| anyhow!("poisoned"))?.push(at);
            Ok(())
        },
    )?;
    std::thread::sleep(Duration::from_millis(500));
    stopping.request();
    let mut figures = Vec::new();
    for reader in readers {
        let mut ms = reader.join().map_err(|_| anyhow!("a reader panicked"))??;
        if ms.is_empty() {
            return Err(anyhow!("a weights reader got nothing"));
        }
        ms.sort_by(f64::total_cmp);
        let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
        figures.push((at(0.5), at(0.99)));
    }
    Ok((figures[0], figures[1]))
}

/// The versions of round `round`'s weights measurement follow this one.
fn weights_base(round: u32) -> u64 {
    u64::from(round) << 32
}

/// Publishes weights of `values` parameters in `ns` every [`WEIGHTS_PERIOD`] until `done`,
/// versions from `base + 1`; `sent` gets each one's time of publication, just before it is sent.
fn publish_weights(
    ns: &RunNamespace,
    config: &Config,
    values: usize,
    base: u64,
    done: impl Fn() -> bool,
    mut sent: impl FnMut(Instant) -> Result<()>,
) -> Result<()> {
    let node = ns.node("bench-weights")?;
    let publisher = services::WEIGHTS
        .open(&node, ns, config)?
        .publisher_builder()
        .initial_max_slice_len(values)
        .create()
        .map_err(|e| anyhow!("publishing weights: {e:?}"))?;
    let parameters = vec![0.5f32; values];
    let mut version = base;
    while !done() {
        version += 1;
        let mut sample = publisher
            .loan_slice_uninit(values)
            .context("loaning weights")?;
        *sample.user_header_mut() = WeightsHeader {
            version,
            len: values as u64,
            ..WeightsHeader::default()
        };
        let sample = sample.write_from_slice(&parameters);
        sent(Instant::now())?;
        sample
            .send()
            .map_err(|e| anyhow!("publishing weights: {e:?}"))?;
        std::thread::sleep(WEIGHTS_PERIOD);
    }
    Ok(())
}

/// Milliseconds from each version's publication (`sent[version - base - 1]`) to its arrival
/// here (first arrival only).
fn read_weights(
    ns: &RunNamespace,
    config: &Config,
    sent: &Mutex<Vec<Instant>>,
    base: u64,
    stopping: &Stop,
) -> Result<Vec<f64>> {
    let node = ns.node("bench-weights-reader")?;
    let subscriber = services::WEIGHTS
        .open(&node, ns, config)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("subscribing to weights: {e:?}"))?;
    let mut seen = base;
    let mut ms = Vec::new();
    while !stopping.requested() {
        let Some(sample) = subscriber.receive().context("receiving weights")? else {
            std::thread::sleep(Duration::from_micros(20));
            continue;
        };
        let arrived = Instant::now();
        let version = sample.user_header().version;
        if version <= seen || sample.payload().len() as u64 != sample.user_header().len {
            continue;
        }
        seen = version;
        let sent = sent.lock().map_err(|_| anyhow!("poisoned"))?;
        if let Some(at) = usize::try_from(version - base - 1)
            .ok()
            .and_then(|i| sent.get(i))
        {
            ms.push(arrived.duration_since(*at).as_secs_f64() * 1e3);
        }
    }
    Ok(ms)
}
