//! The run's iceoryx2 services, each declared once: its name, payload type and settings.
//!
//! Every process opens a service through the opener here, so all sides agree on the quality of
//! service (iceoryx2 refuses to open a service whose settings differ from its creator's). The
//! names carry the run's namespace, `throng/<run-id>/<service>`, and every node of a run uses a
//! [`RunNamespace`]'s iceoryx2 configuration, whose file prefix and root directory are the run's
//! own: two runs on one machine never see each other's services, and the run's files in
//! `/dev/shm` can be found (and must be gone after shutdown) by their prefix.
//!
//! iceoryx2's defaults do not fit here: 2 publishers per service, subscriber buffers of 2, and
//! safe overflow on (silently overwriting unread samples). The transitions path is lossless:
//! safe overflow off, the publisher retries until delivered, and both ends count.

use std::fmt::Debug;
use std::marker::PhantomData;
use std::path::PathBuf;

use iceoryx2::config::Config as IoxConfig;
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{self, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::request_response;

use crate::backoff::Backoff;
use crate::config::{Config, ServicesConfig};
use crate::wire::{
    EpisodeStats, EvaluationResult, LearnerStatus, PriorityUpdate, ReplayStats, SampleRequest,
    SampleResponseHeader, SampledTransition, TransitionBatch, WeightsHeader,
};

/// The iceoryx2 service type throng uses: inter-process, one thread per port.
pub type Ipc = ipc::Service;

/// Largest batch the `sample` service can carry.
pub const MAX_SAMPLE_BATCH: usize = 1024;
/// Largest number of entries in one `priorities` message.
pub const MAX_PRIORITY_UPDATES: usize = MAX_SAMPLE_BATCH;
/// Requests a learner keeps in flight (its prefetch depth is capped by this).
pub const MAX_REQUESTS_IN_FLIGHT: usize = 4;

/// Why a service or node could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The run id cannot be part of a service name or file prefix.
    #[error("run id `{0}` is not usable: use 1 to 48 characters from A-Z, a-z, 0-9, '-' and '_'")]
    BadRunId(String),
    /// The directory above every run's iceoryx2 root is not private to this user.
    #[error("{}: {reason}; remove it (or have its owner remove it) and start again", path.display())]
    UnsafeRoot {
        /// The directory.
        path: std::path::PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// iceoryx2 refused to create the node.
    #[error("cannot create iceoryx2 node `{name}`: {message}")]
    Node {
        /// The node's name.
        name: String,
        /// iceoryx2's error.
        message: String,
    },
    /// iceoryx2 refused to open or create the service.
    #[error("cannot open service `{service}`: {message}")]
    Open {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        message: String,
    },
}

/// The directory holding every run's iceoryx2 root (`<ROOTS>/<run-id>/`), private to its user.
pub const ROOTS: &str = "/tmp/iceoryx2/throng";

/// One run's namespace on one host: the service-name prefix and the iceoryx2 configuration.
///
/// A run spans one shared-memory domain per host. The main host's domain has no name; a host
/// that runs only actors may name its own (`--domain`), so that two domains can share one
/// machine (as the tests do) with their own files and records. Service names do not depend on
/// the domain: the bridge (`supervisor link`) joins the domains by name.
#[derive(Debug, Clone)]
pub struct RunNamespace {
    run_id: String,
    domain: Option<String>,
    iceoryx: IoxConfig,
}

/// Whether `id` can be part of a service name and a file prefix.
fn usable_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 48
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl RunNamespace {
    /// The namespace of run `run_id` in the main host's domain.
    pub fn new(run_id: &str) -> Result<Self, ServiceError> {
        Self::in_domain(run_id, None)
    }

    /// The namespace of run `run_id` in `domain` (None: the main host's).
    pub fn in_domain(run_id: &str, domain: Option<&str>) -> Result<Self, ServiceError> {
        let bad = || {
            ServiceError::BadRunId(
                domain.map_or(run_id.to_string(), |d| format!("{run_id} (domain {d})")),
            )
        };
        if !usable_id(run_id) || !domain.is_none_or(usable_id) {
            return Err(bad());
        }
        let mut ns = Self {
            run_id: run_id.to_string(),
            domain: domain.map(str::to_string),
            iceoryx: IoxConfig::default(),
        };
        ns.iceoryx.global.prefix = FileName::new(ns.file_prefix().as_bytes()).map_err(|_| bad())?;
        let root = ns.root_dir();
        let root = Path::new(root.to_string_lossy().as_bytes()).map_err(|_| bad())?;
        ns.iceoryx.global.set_root_path(&root);
        Ok(ns)
    }

    /// The run id.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    /// The prefix of every file the run's iceoryx2 nodes create in `/dev/shm`:
    /// `throng_<run-id>.` (`throng-<domain>_<run-id>.` in a named domain). Ids have no '.', so
    /// no run's prefix is the start of another's (with `_` as the end, run `p` would own the
    /// files of run `p_x`), nor a domain's the start of another domain's.
    pub fn file_prefix(&self) -> String {
        match &self.domain {
            None => format!("throng_{}.", self.run_id),
            Some(d) => format!("throng-{d}_{}.", self.run_id),
        }
    }

    /// The directory under which iceoryx2 keeps the run's node and service records.
    pub fn root_dir(&self) -> PathBuf {
        match &self.domain {
            None => PathBuf::from(format!("{ROOTS}/{}/", self.run_id)),
            Some(d) => PathBuf::from(format!("{ROOTS}/{}.{d}/", self.run_id)),
        }
    }

    /// Creates `path` (for [`ROOTS`]) owner-only (0700) if it is missing, closes it to others if
    /// it is ours, and refuses one that another user owns: a predictable path in /tmp that
    /// someone else controls could read or spoof every run's services.
    pub fn secure_dir(path: &std::path::Path) -> Result<(), ServiceError> {
        use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
        let unsafe_root = |reason: String| ServiceError::UnsafeRoot {
            path: path.to_path_buf(),
            reason,
        };
        if !path.exists() {
            // Another process may create it at the same moment: the checks below decide.
            let _ = std::fs::DirBuilder::new()
                .recursive(true)
                .mode(0o700)
                .create(path);
        }
        let meta = std::fs::symlink_metadata(path)
            .map_err(|e| unsafe_root(format!("cannot be created or read: {e}")))?;
        // /proc/self belongs to this process's effective user.
        let me = std::fs::metadata("/proc/self")
            .map_err(|e| unsafe_root(format!("cannot tell who this process runs as: {e}")))?
            .uid();
        if !meta.is_dir() {
            return Err(unsafe_root("is not a directory".to_string()));
        }
        if meta.uid() != me {
            return Err(unsafe_root(format!(
                "is owned by user {}, not by this user ({me})",
                meta.uid()
            )));
        }
        if meta.mode() & 0o077 != 0 {
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o700)).map_err(
                |e| unsafe_root(format!("is open to other users and cannot be closed: {e}")),
            )?;
        }
        Ok(())
    }

    /// The full name of `service` in this run: `throng/<run-id>/<service>`.
    pub fn service_name(&self, service: &str) -> String {
        format!("throng/{}/{service}", self.run_id)
    }

    /// The iceoryx2 configuration every node of the run uses.
    pub fn iceoryx_config(&self) -> &IoxConfig {
        &self.iceoryx
    }

    /// Creates a node named `name` in the run. iceoryx2 leaves the signals alone: SIGINT and
    /// SIGTERM reach the process's [`Stop`](crate::stop::Stop), which every loop checks (a node
    /// is not `Send`, so each thread that talks to iceoryx2 creates its own).
    pub fn node(&self, name: &str) -> Result<Node<Ipc>, ServiceError> {
        let err = |message: String| ServiceError::Node {
            name: name.to_string(),
            message,
        };
        Self::secure_dir(std::path::Path::new(ROOTS))?;
        let node_name = NodeName::new(name).map_err(|e| err(format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&self.iceoryx)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| err(format!("{e:?}")))?;
        Ok(node)
    }
}

/// What a publish-subscribe service allows: ports, buffered samples, history, loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PubSubQos {
    /// Publishers at once.
    pub publishers: usize,
    /// Subscribers at once.
    pub subscribers: usize,
    /// Samples a subscriber's buffer holds.
    pub buffer: usize,
    /// Samples a subscriber may hold borrowed at once.
    pub borrowed: usize,
    /// Samples a subscriber that connects late still receives.
    pub history: usize,
    /// A full buffer holds the publisher back (safe overflow off) instead of overwriting the
    /// oldest unread sample.
    pub lossless: bool,
}

/// A publish-subscribe service: its name in the run, payload `P`, user header `H` and QoS,
/// declared once below and opened by every side with [`PubSub::open`].
pub struct PubSub<P: ?Sized, H = ()> {
    /// The name inside the run's namespace.
    pub name: &'static str,
    /// The QoS, from the run's `[services]` settings.
    pub qos: fn(&ServicesConfig) -> PubSubQos,
    _types: PhantomData<fn(&P) -> H>,
}

/// A port factory of a publish-subscribe service.
pub type PubSubPort<P, H = ()> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, P, H>;

/// The one call of iceoryx2's service builder: `name` inside the run's namespace.
fn service_builder(
    node: &Node<Ipc>,
    ns: &RunNamespace,
    name: &str,
) -> Result<iceoryx2::service::builder::Builder<Ipc>, ServiceError> {
    let full = ns.service_name(name);
    let service_name = ServiceName::new(&full).map_err(|e| ServiceError::Open {
        service: full.clone(),
        message: format!("{e:?}"),
    })?;
    Ok(node.service_builder(&service_name))
}

fn open_error(ns: &RunNamespace, service: &str, e: impl std::fmt::Debug) -> ServiceError {
    ServiceError::Open {
        service: ns.service_name(service),
        message: format!("{e:?}"),
    }
}

/// Upper bound on nodes of one run: actors, learner (and its sampling thread), replay server
/// (and its snapshot thread), evaluator, supervisor, janitors.
fn max_nodes(config: &Config) -> usize {
    2 * config.services.max_actors + 16
}

/// Both kinds of payload a publish-subscribe service carries: one value or a slice of them
/// (iceoryx2 opens each through its own `open_or_create`).
pub trait Payload<H: Debug + ZeroCopySend>: Debug + IceoryxSend {
    /// Opens or creates the service `builder` describes.
    fn open_or_create(
        builder: publish_subscribe::Builder<Self, H, Ipc>,
    ) -> Result<PubSubPort<Self, H>, PublishSubscribeOpenOrCreateError>;
}

impl<T: Debug + ZeroCopySend, H: Debug + ZeroCopySend> Payload<H> for T {
    fn open_or_create(
        builder: publish_subscribe::Builder<T, H, Ipc>,
    ) -> Result<PubSubPort<T, H>, PublishSubscribeOpenOrCreateError> {
        builder.open_or_create()
    }
}

impl<T: Debug + ZeroCopySend, H: Debug + ZeroCopySend> Payload<H> for [T] {
    fn open_or_create(
        builder: publish_subscribe::Builder<[T], H, Ipc>,
    ) -> Result<PubSubPort<[T], H>, PublishSubscribeOpenOrCreateError> {
        builder.open_or_create()
    }
}

impl<P: ?Sized + Payload<H>, H: Debug + ZeroCopySend> PubSub<P, H> {
    /// Opens the service (or creates it, if this side is first).
    pub fn open(
        &self,
        node: &Node<Ipc>,
        ns: &RunNamespace,
        config: &Config,
    ) -> Result<PubSubPort<P, H>, ServiceError> {
        self.open_named(node, ns, config, self.name)
    }

    /// Opens the service under `name` (one of a family, such as `transitions/3`).
    fn open_named(
        &self,
        node: &Node<Ipc>,
        ns: &RunNamespace,
        config: &Config,
        name: &str,
    ) -> Result<PubSubPort<P, H>, ServiceError> {
        let qos = (self.qos)(&config.services);
        let builder = service_builder(node, ns, name)?
            .publish_subscribe::<P>()
            .user_header::<H>()
            .max_publishers(qos.publishers)
            .max_subscribers(qos.subscribers)
            .max_nodes(max_nodes(config))
            .subscriber_max_buffer_size(qos.buffer)
            .subscriber_max_borrowed_samples(qos.borrowed)
            .history_size(qos.history)
            .enable_safe_overflow(!qos.lossless);
        P::open_or_create(builder).map_err(|e| open_error(ns, name, e))
    }
}

/// iceoryx2's default number of samples a subscriber may hold borrowed.
const BORROWED: usize = 2;

/// The publisher and the subscriber the bridge (`supervisor link`) holds on each service it
/// bridges between hosts, on both sides: counted in those services' limits.
const LINK: usize = 1;

impl PubSubQos {
    /// Every sample kept until read, `buffer` per subscriber; no history.
    const fn lossless(publishers: usize, subscribers: usize, buffer: usize) -> Self {
        Self {
            publishers,
            subscribers,
            buffer,
            borrowed: BORROWED,
            history: 0,
            lossless: true,
        }
    }

    /// Only the newest sample matters: a buffer of one, and that one kept for late subscribers.
    const fn newest(publishers: usize, subscribers: usize) -> Self {
        Self {
            publishers,
            subscribers,
            buffer: 1,
            borrowed: BORROWED,
            history: 1,
            lossless: false,
        }
    }
}

impl<P: ?Sized, H> PubSub<P, H> {
    const fn new(name: &'static str, qos: fn(&ServicesConfig) -> PubSubQos) -> Self {
        Self {
            name,
            qos,
            _types: PhantomData,
        }
    }
}

/// `transitions/<actor>`: actor → replay server, lossless with back-pressure; one service per
/// actor, opened with [`open_transitions`].
///
/// One service per actor: an iceoryx2 subscriber takes samples from its publishers in a fixed
/// order, so with one shared service and a replay server holding ingest back (the rate
/// limiter), the first actor would get all the bandwidth and the others none. With one
/// service each, the replay server reads them round-robin. Two publishers are allowed so that a
/// restarted actor can open its service before its dead predecessor is cleaned up; the replay
/// server may hold its whole buffer borrowed. The bridge of a remote actor adds its own ports on both hosts.
pub const TRANSITIONS: PubSub<TransitionBatch> = PubSub::new("transitions", |s| PubSubQos {
    borrowed: s.transitions_buffer,
    ..PubSubQos::lossless(2 + LINK, 2 + LINK, s.transitions_buffer)
});

/// Opens `transitions/<actor>`.
pub fn open_transitions(
    node: &Node<Ipc>,
    ns: &RunNamespace,
    config: &Config,
    actor: u32,
) -> Result<PubSubPort<TransitionBatch>, ServiceError> {
    let name = format!("{}/{actor}", TRANSITIONS.name);
    TRANSITIONS.open_named(node, ns, config, &name)
}

/// `episodes`: actors → learner (and the supervisor), finished-episode statistics.
pub const EPISODES: PubSub<EpisodeStats> = PubSub::new("episodes", |s| {
    PubSubQos::lossless(s.max_actors + 1 + LINK, 4 + LINK, 4096)
});

/// `weights`: learner → actors; a late or restarted actor gets the latest, and an actor only
/// ever wants the newest.
pub const WEIGHTS: PubSub<[f32], WeightsHeader> = PubSub::new("weights", |s| {
    PubSubQos::newest(1 + LINK, s.max_actors + 4 + LINK)
});

/// `priorities`: learner → replay server, new priorities for sampled keys (lossless).
pub const PRIORITIES: PubSub<[PriorityUpdate]> =
    PubSub::new("priorities", |_| PubSubQos::lossless(1, 1, 64));

/// `replay-stats`: replay server → anyone, its counters; only the newest matters.
pub const REPLAY_STATS: PubSub<ReplayStats> =
    PubSub::new("replay-stats", |_| PubSubQos::newest(1 + LINK, 8 + LINK));

/// `learner-status`: learner → anyone, its progress; only the newest matters.
pub const LEARNER_STATUS: PubSub<LearnerStatus> =
    PubSub::new("learner-status", |_| PubSubQos::newest(1 + LINK, 8 + LINK));

/// `evaluations`: evaluator → learner, greedy evaluation results (lossless, rare).
pub const EVALUATIONS: PubSub<EvaluationResult> =
    PubSub::new("evaluations", |_| PubSubQos::lossless(1, 4, 64));

/// The `sample` service's port factory.
pub type SamplePort = request_response::PortFactory<
    Ipc,
    SampleRequest,
    (),
    [SampledTransition],
    SampleResponseHeader,
>;

/// `sample`: learner → replay server → learner, the one request-response service: a learner
/// keeps up to [`MAX_REQUESTS_IN_FLIGHT`] requests open, each answered by one batch; nothing
/// is overwritten either way.
pub fn open_sample(
    node: &Node<Ipc>,
    ns: &RunNamespace,
    config: &Config,
) -> Result<SamplePort, ServiceError> {
    const NAME: &str = "sample";
    service_builder(node, ns, NAME)?
        .request_response::<SampleRequest, [SampledTransition]>()
        .response_user_header::<SampleResponseHeader>()
        .max_servers(1)
        .max_clients(2)
        .max_nodes(max_nodes(config))
        .max_active_requests_per_client(MAX_REQUESTS_IN_FLIGHT)
        .max_response_buffer_size(1)
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(false)
        .open_or_create()
        .map_err(|e| open_error(ns, NAME, e))
}

/// Retries of a blocked transitions send that only yield before each retry sleeps.
const BACKPRESSURE_YIELDS: u64 = 16;
/// The sleeps before the later retries: 100 µs, doubling to 1 ms.
const BACKPRESSURE_SLEEP: Backoff = Backoff::new(
    std::time::Duration::from_micros(100),
    std::time::Duration::from_millis(1),
);

/// The publisher side of `transitions`: blocks (back-pressure) rather than dropping, except
/// once the process is stopping: then a send that has waited `timeout` for buffer space gives
/// up (`SendError::UnableToDeliver`), so a stopping actor is never held forever by a replay
/// server that no longer takes data in.
pub fn transitions_publisher(
    service: &PubSubPort<TransitionBatch>,
    stop: crate::stop::Stop,
    timeout: std::time::Duration,
) -> Result<iceoryx2::port::publisher::Publisher<Ipc, TransitionBatch, ()>, ServiceError> {
    use iceoryx2::port::BackpressureAction;
    service
        .publisher_builder()
        .max_loaned_samples(2)
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
            if stop.requested() && info.elapsed_time >= timeout {
                return BackpressureAction::DiscardDataAndFail;
            }
            // iceoryx2 yields between retries, thousands of times before it sleeps: on a
            // machine with fewer cores than processes that spinning takes the CPU from the
            // replay server that would make room. A blocked actor sleeps instead (the buffer
            // holds many batches, so a wake-up late costs the server nothing), longer the
            // longer it is held back: an actor the rate limiter holds waits for the learner,
            // whose compute threads each wake-up would preempt (see `backoff`).
            if let Some(beyond) = info.retries.checked_sub(BACKPRESSURE_YIELDS) {
                let empty_polls = u32::try_from(beyond).unwrap_or(u32::MAX);
                std::thread::sleep(BACKPRESSURE_SLEEP.delay(empty_polls));
            }
            BackpressureAction::Retry
        })
        .create()
        .map_err(|e| ServiceError::Open {
            service: service.name().as_str().to_string(),
            message: format!("{e:?}"),
        })
}

/// Sends a copy of `value`, retrying when a signal interrupted a send that was waiting for
/// buffer space (iceoryx2 then reports `InternalError` and has delivered nothing). Returns the
/// number of subscribers it reached.
pub fn send_retrying<T: std::fmt::Debug + Copy + ZeroCopySend>(
    publisher: &iceoryx2::port::publisher::Publisher<Ipc, T, ()>,
    value: &T,
) -> Result<usize, iceoryx2::port::SendError> {
    loop {
        let sample = publisher.loan_uninit()?;
        match sample.write_payload(*value).send() {
            Err(iceoryx2::port::SendError::InternalError) => continue,
            other => return other,
        }
    }
}

/// Removes the run's remaining iceoryx2 files when no process of the run is alive any more.
///
/// iceoryx2 keeps one management file (`…global_mgmt`) and its directories after the last node
/// of a configuration closes cleanly; every throng process calls this after it has dropped all
/// its iceoryx2 objects, so the last one out leaves nothing of the run in `/dev/shm`. Returns
/// how many files it removed.
pub fn remove_run_files_if_last(ns: &RunNamespace) -> usize {
    let mut alive = 0;
    let _ = Node::<Ipc>::list(ns.iceoryx_config(), |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    });
    if alive > 0 {
        return 0;
    }
    let files = shm_files(ns);
    let removed = files
        .iter()
        .filter(|f| std::fs::remove_file(f).is_ok())
        .count();
    let _ = std::fs::remove_dir_all(ns.root_dir());
    removed
}

/// Files in `/dev/shm` that belong to the run (by their prefix).
pub fn shm_files(ns: &RunNamespace) -> Vec<PathBuf> {
    let prefix = ns.file_prefix();
    std::fs::read_dir("/dev/shm")
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default()
}

/// A thread that runs iceoryx2's dead-node cleanup for the run every `period`.
///
/// A lossless publisher whose subscriber was SIGKILLed blocks in `send()` until some process
/// cleans the dead node; with a janitor in the publisher's own process it recovers within a
/// period (measured: 14 ms after the kill at a 50 ms period). Dropping the janitor stops it.
pub struct Janitor {
    stop: crate::stop::Stop,
    cleaned: std::sync::Arc<std::sync::atomic::AtomicU64>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Janitor {
    /// Starts the janitor of `ns`; its node is named `name`.
    pub fn spawn(ns: &RunNamespace, name: &str, period: std::time::Duration) -> Self {
        use std::sync::atomic::{AtomicU64, Ordering};
        let stop = crate::stop::Stop::manual();
        let cleaned = std::sync::Arc::new(AtomicU64::new(0));
        let (ns, name) = (ns.clone(), name.to_string());
        let (stop_flag, counter) = (stop.clone(), cleaned.clone());
        let handle = std::thread::spawn(move || {
            // A node is not Send: the janitor's is created on its own thread.
            let node = match ns.node(&name) {
                Ok(node) => node,
                Err(e) => {
                    tracing::warn!("janitor disabled: {e}");
                    return;
                }
            };
            while !stop_flag.requested() {
                let state = node.try_cleanup_dead_nodes();
                if state.cleanups > 0 {
                    counter.fetch_add(state.cleanups, Ordering::Relaxed);
                    tracing::info!("cleaned up {} dead iceoryx2 node(s)", state.cleanups);
                }
                std::thread::sleep(period);
            }
        });
        Self {
            stop,
            cleaned,
            handle: Some(handle),
        }
    }

    /// Dead nodes cleaned so far.
    pub fn cleaned(&self) -> u64 {
        self.cleaned.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl Drop for Janitor {
    fn drop(&mut self) {
        self.stop.request();
        if let Some(handle) = self.handle.take() {
            let _ = handle.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_carry_the_run_namespace() {
        let ns = RunNamespace::new("exp-7_a").unwrap();
        assert_eq!(ns.service_name("transitions"), "throng/exp-7_a/transitions");
        assert_eq!(ns.file_prefix(), "throng_exp-7_a.");
        // No run's prefix starts another's, whatever the ids.
        let other = RunNamespace::new("exp-7_a_x").unwrap();
        assert!(!other.file_prefix().starts_with(&ns.file_prefix()));
        assert!(!ns.file_prefix().starts_with(&other.file_prefix()));
        // A named domain keeps the service names and owns its own files and records.
        let remote = RunNamespace::in_domain("exp-7_a", Some("host-b")).unwrap();
        assert_eq!(remote.service_name("weights"), ns.service_name("weights"));
        assert_eq!(remote.file_prefix(), "throng-host-b_exp-7_a.");
        for p in [ns.file_prefix(), other.file_prefix()] {
            assert!(!remote.file_prefix().starts_with(&p) && !p.starts_with(&remote.file_prefix()));
        }
        assert_ne!(remote.root_dir(), ns.root_dir());
        assert!(RunNamespace::in_domain("exp", Some("a.b")).is_err());
    }

    #[test]
    fn the_roots_directory_is_private_and_another_users_is_refused() {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        let dir = std::env::temp_dir().join(format!("throng-roots-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let roots = dir.join("iceoryx2").join("throng");
        RunNamespace::secure_dir(&roots).unwrap();
        assert_eq!(std::fs::metadata(&roots).unwrap().mode() & 0o777, 0o700);
        // Ours but open to others: closed.
        std::fs::set_permissions(&roots, std::fs::Permissions::from_mode(0o777)).unwrap();
        RunNamespace::secure_dir(&roots).unwrap();
        assert_eq!(std::fs::metadata(&roots).unwrap().mode() & 0o777, 0o700);
        // Someone else's: as root, ours handed to nobody (65534); as anyone else, a directory
        // root owns (only root can hand a directory to another user).
        let me = std::fs::metadata("/proc/self").unwrap().uid();
        let (theirs, owner) = if me == 0 {
            let c = std::ffi::CString::new(roots.to_str().unwrap()).unwrap();
            // SAFETY: chown(2) on a NUL-terminated path we own.
            assert_eq!(unsafe { libc::chown(c.as_ptr(), 65534, 65534) }, 0);
            (roots.clone(), 65534)
        } else {
            (std::path::PathBuf::from("/usr"), 0)
        };
        assert_eq!(std::fs::metadata(&theirs).unwrap().uid(), owner);
        let err = RunNamespace::secure_dir(&theirs).unwrap_err();
        assert!(matches!(err, ServiceError::UnsafeRoot { .. }), "{err}");
        assert!(
            err.to_string().contains(&format!("owned by user {owner}")),
            "{err}"
        );
        // A file where the directory should be.
        let file = dir.join("file");
        std::fs::write(&file, b"x").unwrap();
        assert!(RunNamespace::secure_dir(&file).is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_refused_open_names_the_service_of_the_family() {
        let ns = RunNamespace::new(&format!("svc-test-{}", std::process::id())).unwrap();
        let node = ns.node("svc-test").unwrap();
        let mut config = Config::default();
        config.services.transitions_buffer = 4;
        let created = open_transitions(&node, &ns, &config, 3).unwrap();
        assert_eq!(
            created.name().as_str(),
            ns.service_name("transitions/3").as_str()
        );
        // A second side asking for more than the creator allowed is refused, by full name.
        config.services.transitions_buffer = 64;
        let err = open_transitions(&node, &ns, &config, 3).err().unwrap();
        let expected = format!("`throng/{}/transitions/3`", ns.run_id());
        assert!(err.to_string().contains(&expected), "{err}");
        drop((created, node));
        remove_run_files_if_last(&ns);
    }

    #[test]
    fn unusable_run_ids_are_refused() {
        for id in ["", "a/b", "has space", &"x".repeat(49)] {
            assert!(
                matches!(RunNamespace::new(id), Err(ServiceError::BadRunId(_))),
                "{id:?}"
            );
        }
    }
}
