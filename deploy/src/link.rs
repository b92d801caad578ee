//! The bridge between the hosts of one run (`supervisor link`): exactly the services an actor on
//! another host needs, carried over Zenoh. Toward the learner's host go `transitions/<i>` of
//! the remote actors and `episodes`; toward the actors' hosts go `weights`, `replay-stats` and
//! `learner-status`. The sample and priorities services never leave the learner's host.
//!
//! Why not iceoryx2's own tunnel (`iceoryx2-link-tunnel` over its Zenoh carrier): measured, it
//! drops what does not fit its 64-frame inbox and has no back-pressure, and its propagation
//! deadlocks on a lossless service (BENCHMARKS.md, "Remote actors"). Here each value crosses
//! as its bytes in one Zenoh message on one key per service (`throng/<run-id>/<service>`, the
//! iceoryx2 service name). The lossless direction blocks instead of dropping: the learner
//! host's side publishes into a full `transitions/<i>` with the actors' own back-pressure, which
//! holds Zenoh's receive path, then TCP, then the remote side's Zenoh publisher (congestion
//! control `Block`) and the remote actors. Only the newest value matters the other way: those
//! publishers drop under congestion, and the newest value of each is sent again every
//! [`RESEND_PERIOD`], so a host that connects late still gets the current weights.
//!
//! Accounting holds across hosts: a batch that never arrives is counted lost by the replay
//! server from the next batch's `sent_before`, per actor. A remote actor whose batches stop for
//! [`GONE_AFTER`] is reported gone; the run goes on.

use std::collections::HashMap;
use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::ops::Range;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use bytemuck::Pod;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{PortFactory as _, ZeroCopySend};
use throng_shared::Stop;
use throng_shared::config::Config;
use throng_shared::services::{self, Ipc, RunNamespace};
use throng_shared::wire::{self, WeightsHeader};
use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

/// How often the newest weights and statuses are sent again, for hosts that connected since.
pub const RESEND_PERIOD: Duration = Duration::from_secs(1);
/// A remote actor whose batches stop for this long is reported gone.
pub const GONE_AFTER: Duration = Duration::from_secs(30);
/// The sleep of the outgoing side when nothing was waiting.
const IDLE: Duration = Duration::from_millis(1);
/// After a stop request, how long the bridge goes on carrying what is still under way (the
/// actors on its host stopped before it).
const DRAIN: Duration = Duration::from_millis(500);
/// Messages received from Zenoh and not yet published here; a full inbox holds Zenoh's receive
/// path (back-pressure), so it is small.
const INBOX: usize = 4;
/// How long a publication toward a remote host may wait for a stopping host's actors.
const STOP_TIMEOUT: Duration = Duration::from_secs(1);

/// Which side of the Zenoh connection this host is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// The learner's host: accept the actor hosts at this Zenoh endpoint (`tcp/0.0.0.0:7447`).
    Listen(String),
    /// An actor host: connect to the learner's host at this endpoint (`tcp/10.0.0.1:7447`).
    Connect(String),
}

impl Endpoint {
    /// The Zenoh configuration: this one endpoint and nothing else. Multicast scouting and
    /// gossip are off, so no address but the given one is ever contacted.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        let mut z = zenoh::Config::default();
        let set = |z: &mut zenoh::Config, key: &str, value: String| {
            z.insert_json5(key, &value)
                .map_err(|e| anyhow!("zenoh configuration `{key}` = {value}: {e}"))
        };
        set(&mut z, "scouting/multicast/enabled", "false".into())?;
        set(&mut z, "scouting/gossip/enabled", "false".into())?;
        let (listen, connect) = match self {
            Endpoint::Listen(e) => (vec![e.as_str()], vec![]),
            Endpoint::Connect(e) => (vec![], vec![e.as_str()]),
        };
        set(&mut z, "listen/endpoints", serde_json::to_string(&listen)?)?;
        set(
            &mut z,
            "connect/endpoints",
            serde_json::to_string(&connect)?,
        )?;
        Ok(z)
    }

    /// Whether this is the learner's host.
    fn is_learner_host(&self) -> bool {
        matches!(self, Endpoint::Listen(_))
    }
}

/// Runs the bridge of run `ns` at `endpoint` for the remote actors `actors` until `stop`
/// (SIGINT or SIGTERM), then carries what is under way for [`DRAIN`] more.
pub fn run(
    ns: &RunNamespace,
    config: &Config,
    endpoint: &Endpoint,
    actors: Range<u32>,
    stop: &Stop,
) -> Result<()> {
    let node = ns.node("link")?;
    let session = zenoh::open(endpoint.zenoh_config()?)
        .wait()
        .map_err(|e| anyhow!("opening the Zenoh session at {endpoint:?}: {e}"))?;
    let stopping = stop.clone();
    let outgoing = {
        let (ns, config, session, stopping) = (
            ns.clone(),
            config.clone(),
            session.clone(),
            stopping.clone(),
        );
        let (learner_host, actors) = (endpoint.is_learner_host(), actors.clone());
        std::thread::Builder::new()
            .name("link-out".into())
            .spawn(move || {
                let sent = send_outgoing(&ns, &config, &session, learner_host, actors, &stopping);
                // A failed sending side stops the process (its supervisor restarts it).
                stopping.request();
                sent
            })
            .context("starting the link's sending thread")?
    };
    tracing::info!(?endpoint, ?actors, "link up");
    let result = receive_incoming(ns, config, &node, &session, endpoint, actors, &stopping);
    stopping.request();
    let sent = outgoing
        .join()
        .map_err(|_| anyhow!("the link's sending thread panicked"))?;
    session
        .close()
        .wait()
        .map_err(|e| anyhow!("closing the Zenoh session: {e}"))?;
    tracing::info!("link down");
    result.and(sent)
}

/// A service the bridge carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Bridged {
    /// `transitions/<actor>` of a remote actor (toward the learner's host).
    Transitions(u32),
    /// Toward the learner's host.
    Episodes,
    /// Toward the actors' hosts, as are the two statuses.
    Weights,
    ReplayStats,
    LearnerStatus,
}

impl Bridged {
    /// The services that go toward the other side, from this side.
    fn outgoing(learner_host: bool, actors: Range<u32>) -> Vec<Bridged> {
        if learner_host {
            vec![
                Bridged::Weights,
                Bridged::ReplayStats,
                Bridged::LearnerStatus,
            ]
        } else {
            actors
                .map(Bridged::Transitions)
                .chain([Bridged::Episodes])
                .collect()
        }
    }

    /// The Zenoh key: the service's iceoryx2 name in the run.
    fn key(self, ns: &RunNamespace) -> String {
        ns.service_name(&match self {
            Bridged::Transitions(i) => format!("{}/{i}", services::TRANSITIONS.name),
            Bridged::Episodes => services::EPISODES.name.to_string(),
            Bridged::Weights => services::WEIGHTS.name.to_string(),
            Bridged::ReplayStats => services::REPLAY_STATS.name.to_string(),
            Bridged::LearnerStatus => services::LEARNER_STATUS.name.to_string(),
        })
    }
}

/// One local service whose samples go to the other side.
trait Outgoing {
    /// Sends what arrived since the last call (and, for a newest-only service, the newest value
    /// again after [`RESEND_PERIOD`]); returns how many samples it sent.
    fn forward(&mut self) -> Result<usize>;
}

/// A single-value service carried toward the other host.
struct OutgoingValue<T: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<Ipc, T, ()>,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// Newest-only services: the last value and when it was sent.
    newest: Option<(ZBytes, Instant)>,
    resend: bool,
}

impl<T: Debug + ZeroCopySend + Pod> Outgoing for OutgoingValue<T> {
    fn forward(&mut self) -> Result<usize> {
        let mut sent = 0;
        while let Some(sample) = self.subscriber.receive().context("receiving to forward")? {
            let bytes = ZBytes::from(bytemuck::bytes_of(sample.payload()).to_vec());
            if self.resend {
                // A ZBytes clone shares the buffer.
                self.newest = Some((bytes.clone(), Instant::now()));
            }
            sent += put(&self.publisher, bytes)?;
        }
        sent += resend_due(&self.publisher, &mut self.newest)?;
        Ok(sent)
    }
}

/// The weights, carried as their header's bytes followed by the parameters'.
struct OutgoingWeights {
    subscriber: Subscriber<Ipc, [f32], WeightsHeader>,
    publisher: zenoh::pubsub::Publisher<'static>,
    newest: Option<(ZBytes, Instant)>,
}

impl Outgoing for OutgoingWeights {
    fn forward(&mut self) -> Result<usize> {
        let mut sent = 0;
        while let Some(sample) = self.subscriber.receive().context("receiving weights")? {
            let header = bytemuck::bytes_of(sample.user_header());
            let values: &[u8] = bytemuck::cast_slice(sample.payload());
            let mut bytes = Vec::with_capacity(header.len() + values.len());
            bytes.extend_from_slice(header);
            bytes.extend_from_slice(values);
            let bytes = ZBytes::from(bytes);
            self.newest = Some((bytes.clone(), Instant::now()));
            sent += put(&self.publisher, bytes)?;
        }
        sent += resend_due(&self.publisher, &mut self.newest)?;
        Ok(sent)
    }
}

/// Publishes `bytes` on Zenoh; returns 1.
fn put(publisher: &zenoh::pubsub::Publisher<'static>, bytes: ZBytes) -> Result<usize> {
    publisher
        .put(bytes)
        .wait()
        .map_err(|e| anyhow!("sending {} over Zenoh: {e}", publisher.key_expr()))?;
    Ok(1)
}

/// Sends the newest value again if [`RESEND_PERIOD`] has passed since it was last sent.
fn resend_due(
    publisher: &zenoh::pubsub::Publisher<'static>,
    newest: &mut Option<(ZBytes, Instant)>,
) -> Result<usize> {
    match newest {
        Some((bytes, at)) if at.elapsed() >= RESEND_PERIOD => {
            *at = Instant::now();
            put(publisher, bytes.clone())
        }
        _ => Ok(0),
    }
}

/// The sending side (its own thread, with its own node): forwards the local services that go
/// toward the other host until `stopping` has been set for [`DRAIN`].
fn send_outgoing(
    ns: &RunNamespace,
    config: &Config,
    session: &zenoh::Session,
    learner_host: bool,
    actors: Range<u32>,
    stopping: &Stop,
) -> Result<()> {
    let node = ns.node("link-out")?;
    let mut outgoing: Vec<Box<dyn Outgoing>> = Vec::new();
    // Toward the actors' hosts only the newest value matters; toward the learner's nothing may
    // be dropped.
    let congestion = if learner_host {
        CongestionControl::Drop
    } else {
        CongestionControl::Block
    };
    for service in Bridged::outgoing(learner_host, actors) {
        let publisher = session
            .declare_publisher(service.key(ns))
            .congestion_control(congestion)
            .wait()
            .map_err(|e| anyhow!("declaring the Zenoh publisher of {service:?}: {e}"))?;
        let subscribed = |e| anyhow!("subscribing to {service:?} to forward it: {e:?}");
        // Toward the actors' hosts the newest value is sent again for late hosts.
        let resend = learner_host;
        let entry: Box<dyn Outgoing> = match service {
            Bridged::Weights => Box::new(OutgoingWeights {
                subscriber: services::WEIGHTS
                    .open(&node, ns, config)?
                    .subscriber_builder()
                    .create()
                    .map_err(subscribed)?,
                publisher,
                newest: None,
            }),
            Bridged::ReplayStats => {
                let port = services::REPLAY_STATS.open(&node, ns, config)?;
                outgoing_value(port, publisher, resend).map_err(subscribed)?
            }
            Bridged::LearnerStatus => {
                let port = services::LEARNER_STATUS.open(&node, ns, config)?;
                outgoing_value(port, publisher, resend).map_err(subscribed)?
            }
            Bridged::Episodes => {
                let port = services::EPISODES.open(&node, ns, config)?;
                outgoing_value(port, publisher, resend).map_err(subscribed)?
            }
            Bridged::Transitions(actor) => {
                let port = services::open_transitions(&node, ns, config, actor)?;
                outgoing_value(port, publisher, resend).map_err(subscribed)?
            }
        };
        outgoing.push(entry);
    }
    let mut stopped_at: Option<Instant> = None;
    loop {
        let mut sent = 0;
        for entry in &mut outgoing {
            sent += entry.forward()?;
        }
        if stopping.requested() {
            let at = *stopped_at.get_or_insert_with(Instant::now);
            if at.elapsed() >= DRAIN {
                return Ok(());
            }
        }
        if sent == 0 {
            std::thread::sleep(IDLE);
        }
    }
}

fn outgoing_value<T: Debug + ZeroCopySend + Pod>(
    service: services::PubSubPort<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
    resend: bool,
) -> Result<Box<dyn Outgoing>, iceoryx2::port::subscriber::SubscriberCreateError> {
    let subscriber = service.subscriber_builder().create()?;
    Ok(Box::new(OutgoingValue {
        subscriber,
        publisher,
        newest: None,
        resend,
    }))
}

/// One local service into which what arrives from the other host is published.
trait Incoming {
    /// Publishes `payload`; returns false when it is malformed (wrong size) and was dropped.
    fn deliver(&mut self, payload: &ZBytes) -> Result<bool>;
}

impl<T: Debug + ZeroCopySend + Pod> Incoming for Publisher<Ipc, T, ()> {
    fn deliver(&mut self, payload: &ZBytes) -> Result<bool> {
        let mut sample = self.loan_uninit().context("loaning a sample")?;
        if !wire::copy_parts(
            std::slice::from_mut(sample.payload_mut()),
            payload.len(),
            payload.slices(),
        ) {
            return Ok(false);
        }
        // SAFETY: copy_parts wrote every byte of the payload, and any bytes are a valid T (Pod).
        let sample = unsafe { sample.assume_init() };
        sample
            .send()
            .map_err(|e| anyhow!("publishing what arrived: {e:?}"))?;
        Ok(true)
    }
}

/// A publisher into `service` for what arrives from the other host.
fn incoming_value<T: Debug + ZeroCopySend + Pod>(
    service: services::PubSubPort<T>,
) -> Result<Box<dyn Incoming>> {
    let publisher = service
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("publishing {} from the other host: {e:?}", service.name()))?;
    Ok(Box::new(publisher))
}

/// Where the messages of one Zenoh key go.
struct Route {
    /// The remote actor whose batches these are (`transitions/<i>`).
    actor: Option<u32>,
    entry: Box<dyn Incoming>,
}

/// The weights, received as their header's bytes followed by the parameters'. The publisher is
/// created with the first weights, whose length it must hold.
struct IncomingWeights {
    service: services::PubSubPort<[f32], WeightsHeader>,
    publisher: Option<Publisher<Ipc, [f32], WeightsHeader>>,
    /// The parameters the publisher was created for.
    len: usize,
}

impl Incoming for IncomingWeights {
    fn deliver(&mut self, payload: &ZBytes) -> Result<bool> {
        let total = payload.len();
        let header_len = std::mem::size_of::<WeightsHeader>();
        let Some(values_len) = total.checked_sub(header_len) else {
            return Ok(false);
        };
        let mut header = [MaybeUninit::<WeightsHeader>::uninit()];
        let parts = byte_range(payload.slices(), 0, header_len);
        if values_len % 4 != 0 || !wire::copy_parts(&mut header, header_len, parts) {
            return Ok(false);
        }
        // SAFETY: copy_parts filled it.
        let header = unsafe { header[0].assume_init() };
        let len = values_len / 4;
        if header.len != len as u64 {
            return Ok(false);
        }
        if self.publisher.is_none() || self.len != len {
            let publisher = self
                .service
                .publisher_builder()
                .initial_max_slice_len(len)
                .create()
                .map_err(|e| anyhow!("publishing weights: {e:?}"))?;
            self.publisher = Some(publisher);
            self.len = len;
        }
        let Some(publisher) = &self.publisher else {
            return Ok(false);
        };
        let mut sample = publisher
            .loan_slice_uninit(len)
            .context("loaning weights")?;
        *sample.user_header_mut() = header;
        let parts = byte_range(payload.slices(), header_len, total);
        if !wire::copy_parts(sample.payload_mut(), values_len, parts) {
            return Ok(false);
        }
        // SAFETY: copy_parts wrote every value.
        let sample = unsafe { sample.assume_init() };
        sample
            .send()
            .map_err(|e| anyhow!("publishing weights: {e:?}"))?;
        Ok(true)
    }
}

/// The bytes `start..end` of a message held in `parts`, as parts.
fn byte_range<'a>(
    parts: impl Iterator<Item = &'a [u8]>,
    start: usize,
    end: usize,
) -> impl Iterator<Item = &'a [u8]> {
    let mut at = 0;
    parts.filter_map(move |part| {
        let (from, to) = (at, at + part.len());
        at = to;
        let (lo, hi) = (start.max(from), end.min(to));
        (lo < hi).then(|| &part[lo - from..hi - from])
    })
}

/// The receiving side (this process's main thread): publishes
/// what arrives from the other host into the local services, until a stop request plus
/// [`DRAIN`]; on the learner's host it also reports remote actors that have gone silent.
fn receive_incoming(
    ns: &RunNamespace,
    config: &Config,
    node: &iceoryx2::node::Node<Ipc>,
    session: &zenoh::Session,
    endpoint: &Endpoint,
    actors: Range<u32>,
    stopping: &Stop,
) -> Result<()> {
    let learner_host = endpoint.is_learner_host();
    let timeout = Duration::from_secs_f64(config.services.send_timeout).min(STOP_TIMEOUT);
    let mut routes: HashMap<String, Route> = HashMap::new();
    for service in Bridged::outgoing(!learner_host, actors.clone()) {
        let entry: Box<dyn Incoming> = match service {
            Bridged::Weights => Box::new(IncomingWeights {
                service: services::WEIGHTS.open(node, ns, config)?,
                publisher: None,
                len: 0,
            }),
            Bridged::ReplayStats => incoming_value(services::REPLAY_STATS.open(node, ns, config)?)?,
            Bridged::LearnerStatus => {
                incoming_value(services::LEARNER_STATUS.open(node, ns, config)?)?
            }
            Bridged::Episodes => incoming_value(services::EPISODES.open(node, ns, config)?)?,
            Bridged::Transitions(actor) => {
                let port = services::open_transitions(node, ns, config, actor)?;
                Box::new(services::transitions_publisher(
                    &port,
                    stopping.clone(),
                    timeout,
                )?)
            }
        };
        let actor = match service {
            Bridged::Transitions(actor) => Some(actor),
            _ => None,
        };
        routes.insert(service.key(ns), Route { actor, entry });
    }
    let (inbox, arrivals): (SyncSender<Sample>, Receiver<Sample>) = sync_channel(INBOX);
    let _subscribers = routes
        .keys()
        .map(|k| {
            let inbox = inbox.clone();
            session
                .declare_subscriber(k.clone())
                .callback(move |sample| {
                    // Blocks while the inbox is full: Zenoh's back-pressure.
                    let _ = inbox.send(sample);
                })
                .wait()
                .map_err(|e| anyhow!("subscribing to {k} over Zenoh: {e}"))
        })
        .collect::<Result<Vec<_>>>()?;
    drop(inbox);

    let mut heard: HashMap<u32, (Instant, bool)> = HashMap::new();
    let mut malformed = 0u64;
    let mut stopped_at: Option<Instant> = None;
    loop {
        if stopping.requested() {
            let at = *stopped_at.get_or_insert_with(Instant::now);
            if at.elapsed() >= DRAIN {
                break;
            }
        }
        let sample = match arrivals.recv_timeout(Duration::from_millis(50)) {
            Ok(sample) => sample,
            Err(RecvTimeoutError::Timeout) => {
                report_gone(&mut heard);
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let key = sample.key_expr().as_str();
        let Some(route) = routes.get_mut(key) else {
            continue;
        };
        match route.entry.deliver(sample.payload()) {
            Ok(true) => {}
            Ok(false) => {
                malformed += 1;
                tracing::warn!(
                    key,
                    bytes = sample.payload().len(),
                    malformed,
                    "dropped a message of the wrong size"
                );
            }
            Err(e) if stopping.requested() => {
                tracing::warn!("while stopping: {e:#}");
            }
            Err(e) => return Err(e),
        }
        if let Some(actor) = route.actor {
            let (at, gone) = heard.entry(actor).or_insert((Instant::now(), false));
            if *gone {
                tracing::info!(actor, "remote actor is back");
            }
            *at = Instant::now();
            *gone = false;
        }
    }
    Ok(())
}

/// Reports once each remote actor whose batches stopped arriving [`GONE_AFTER`] ago.
fn report_gone(heard: &mut HashMap<u32, (Instant, bool)>) {
    for (actor, (at, gone)) in heard.iter_mut() {
        if !*gone && at.elapsed() >= GONE_AFTER {
            *gone = true;
            tracing::warn!(
                actor,
                "remote actor gone: no batch for {} s (the run goes on without it)",
                GONE_AFTER.as_secs()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_side_sends_what_the_other_receives() -> Result<()> {
        let to_learner = Bridged::outgoing(false, 2..4);
        assert_eq!(
            to_learner,
            [
                Bridged::Transitions(2),
                Bridged::Transitions(3),
                Bridged::Episodes
            ]
        );
        let ns = RunNamespace::new("keys")?;
        assert_eq!(
            Bridged::Transitions(3).key(&ns),
            "throng/keys/transitions/3"
        );
        assert_eq!(Bridged::Weights.key(&ns), "throng/keys/weights");
        let to_actors = Bridged::outgoing(true, 2..4);
        assert!(to_actors.contains(&Bridged::Weights));
        assert!(to_actors.iter().all(|s| !to_learner.contains(s)));
        Ok(())
    }

    #[test]
    fn a_byte_range_spans_the_parts_it_overlaps() {
        let parts: [&[u8]; 3] = [&[0, 1, 2], &[3], &[4, 5, 6, 7]];
        let range = |a, b| {
            byte_range(parts.into_iter(), a, b)
                .flatten()
                .copied()
                .collect::<Vec<u8>>()
        };
        assert_eq!(range(0, 8), [0, 1, 2, 3, 4, 5, 6, 7]);
        assert_eq!(range(2, 5), [2, 3, 4]);
        assert_eq!(range(3, 4), [3]);
        assert!(range(8, 8).is_empty());
    }

    #[test]
    fn the_zenoh_configuration_names_only_the_given_endpoint() -> Result<()> {
        let config = Endpoint::Connect("tcp/127.0.0.1:7447".into()).zenoh_config()?;
        let get = |key: &str| config.get_json(key).map_err(|e| anyhow!("{key}: {e}"));
        assert_eq!(get("connect/endpoints")?, r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(get("listen/endpoints")?, "[]");
        assert_eq!(get("scouting/multicast/enabled")?, "false");
        Ok(())
    }
}
