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
//! `[services] link_silence` seconds is reported gone; the run goes on.
//!
//! Who may join ([`Security`]): with the run's keys (`supervisor keys`, [`crate::keys`]) the
//! hosts speak mutual TLS and present certificates of the run's CA, so a peer without one is
//! refused at the handshake. The learner host's Zenoh access control then lets an actor host
//! publish only under `throng/<run-id>/from/<its name>/` and subscribe only to what actor hosts
//! read; its bridge publishes an actor host's batches only for that host's own actor ids (the
//! others are refused, logged and counted), and it seals the weights it sends ([`crate::seal`]),
//! which actor hosts verify. Plain TCP (`--insecure`) checks none of this: its actor hosts all
//! send as [`INSECURE`].

use std::collections::HashMap;
use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use bytemuck::Pod;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{PortFactory as _, ZeroCopySend};
use throng_shared::Stop;
use throng_shared::config::Config;
use throng_shared::logging::ExtraLayer;
use throng_shared::run::{LinkReport, Role, RunDir};
use throng_shared::services::{self, Ipc, RunNamespace};
use throng_shared::wire::{self, WeightsHeader};
use tracing_subscriber::Layer;
use tracing_subscriber::filter::Targets;
use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::qos::CongestionControl;

use zenoh::sample::Sample;

use crate::keys::{self, ActorHost, HostFile, HostKeys};
use crate::seal::{self, Refusal, Sealer, Verifier};

/// How often the newest weights and statuses are sent again, for hosts that connected since.
pub const RESEND_PERIOD: Duration = Duration::from_secs(1);
/// The name every actor host sends as over plain TCP, where names are not checked.
pub const INSECURE: &str = "insecure";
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

/// TLS handshakes this process's listener refused. Zenoh tells the application nothing of them
/// (eclipse-zenoh/zenoh#2712): its TLS link logs each as a warning, which
/// [`refused_handshakes_layer`] counts.
static REFUSED_HANDSHAKES: AtomicU64 = AtomicU64::new(0);

/// What Zenoh 1.10.2's TLS listener logs when an accept fails, a refused handshake above all
/// (file descriptors running out would count too).
const REFUSED_ACCEPT: &str = "Hint: increase the system open file limit";

/// A layer of the log that counts the refused handshakes (install it with
/// `throng_shared::logging::init_with`).
pub fn refused_handshakes_layer() -> ExtraLayer {
    struct Count;
    struct Refused(bool);
    impl tracing::field::Visit for Refused {
        fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn Debug) {
            if field.name() == "message" {
                self.0 |= format!("{value:?}").contains(REFUSED_ACCEPT);
            }
        }
    }
    impl<S: tracing::Subscriber> Layer<S> for Count {
        fn on_event(
            &self,
            event: &tracing::Event<'_>,
            _: tracing_subscriber::layer::Context<'_, S>,
        ) {
            let mut refused = Refused(false);
            event.record(&mut refused);
            if refused.0 {
                REFUSED_HANDSHAKES.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
    let targets = Targets::new().with_target("zenoh_link_tls::unicast", tracing::Level::WARN);
    Count.with_filter(targets).boxed()
}

/// Which side of the Zenoh connection this host is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// The learner's host: accept the actor hosts at this Zenoh endpoint (`tls/0.0.0.0:7447`).
    Listen(String),
    /// An actor host: connect to the learner's host at this endpoint (`tls/10.0.0.1:7447`).
    Connect(String),
}

/// Who may join the link, and how what crosses it is checked.
#[derive(Debug, Clone)]
pub enum Security {
    /// Plain TCP (`--insecure`): whoever reaches the port joins, and nothing is signed.
    Insecure,
    /// Mutual TLS with this host's keys of the run, access control, and sealed weights.
    Tls(HostKeys),
}

impl Security {
    /// From the command line: `--keys DIR` or `--insecure`, exactly one.
    pub fn from_args(keys: Option<&std::path::Path>, insecure: bool) -> Result<Security> {
        match (keys, insecure) {
            (Some(_), true) => bail!("--keys and --insecure exclude each other"),
            (Some(dir), false) => Ok(Security::Tls(HostKeys::load(dir)?)),
            (None, true) => Ok(Security::Insecure),
            (None, false) => bail!(
                "the link between hosts needs --keys DIR (this host's directory of \
                 `supervisor keys`, for a tls/ endpoint) or --insecure (plain tcp/, which \
                 anyone who reaches the port can join)"
            ),
        }
    }

    /// How the status line and the summary name it.
    pub fn describe(&self) -> &'static str {
        match self {
            Security::Insecure => "INSECURE (plain TCP, no authentication)",
            Security::Tls(_) => "mutual TLS",
        }
    }
}

impl Endpoint {
    /// The endpoint's text.
    fn address(&self) -> &str {
        match self {
            Endpoint::Listen(e) | Endpoint::Connect(e) => e,
        }
    }

    /// The Zenoh configuration: this one endpoint and nothing else (multicast scouting and
    /// gossip are off, so no other address is ever contacted), with TLS and, on the learner's
    /// host, the access control of [`access_control`].
    pub fn zenoh_config(&self, security: &Security, ns: &RunNamespace) -> Result<zenoh::Config> {
        self.check_scheme(security)?;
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
        let Security::Tls(keys) = security else {
            return Ok(z);
        };
        let path = |name: &str| serde_json::to_string(&keys.file(name));
        let side = if self.is_learner_host() {
            "listen"
        } else {
            "connect"
        };
        let tls = "transport/link/tls";
        set(
            &mut z,
            &format!("{tls}/root_ca_certificate"),
            path(keys::CA_FILE)?,
        )?;
        set(
            &mut z,
            &format!("{tls}/{side}_certificate"),
            path(keys::CERT_FILE)?,
        )?;
        set(
            &mut z,
            &format!("{tls}/{side}_private_key"),
            path(keys::KEY_FILE)?,
        )?;
        set(&mut z, &format!("{tls}/enable_mtls"), "true".into())?;
        // An actor host checks that the learner host's certificate names the address it dials.
        set(
            &mut z,
            &format!("{tls}/verify_name_on_connect"),
            "true".into(),
        )?;
        if let HostFile::Learner { actor_hosts, .. } = &keys.host {
            let acl = access_control(ns, actor_hosts);
            set(&mut z, "access_control", acl.to_string())?;
        }
        Ok(z)
    }

    /// Refuses an endpoint whose protocol does not match the security: tls/ needs keys, tcp/
    /// needs --insecure.
    pub fn check_scheme(&self, security: &Security) -> Result<()> {
        let address = self.address();
        match (address.split_once('/').map(|(scheme, _)| scheme), security) {
            (Some("tls"), Security::Tls(_)) | (Some("tcp"), Security::Insecure) => Ok(()),
            (Some("tcp"), Security::Tls(_)) => {
                bail!("{address}: with --keys the link speaks TLS; write tls/ instead of tcp/")
            }
            (Some("tls"), Security::Insecure) => {
                bail!("{address}: a tls/ endpoint needs --keys (made by `supervisor keys`)")
            }
            _ => bail!(
                "{address}: the link's endpoints are tls/HOST:PORT (with --keys) or \
                 tcp/HOST:PORT (with --insecure)"
            ),
        }
    }

    /// Whether this is the learner's host.
    fn is_learner_host(&self) -> bool {
        matches!(self, Endpoint::Listen(_))
    }
}

/// The learner host's access control: everything is denied but, for each actor host (named by
/// its certificate's common name), publishing under `throng/<run-id>/from/<name>/` and
/// subscribing to the weights and statuses; toward it, the weights and statuses and this
/// host's subscriptions to what it sends.
pub fn access_control(ns: &RunNamespace, actor_hosts: &[ActorHost]) -> serde_json::Value {
    let toward_actors: Vec<String> = Bridged::outgoing(true, 0..0)
        .into_iter()
        .map(|s| s.key(ns, ""))
        .collect();
    let rule = |id: &str, keys: &[String], message: &str, flow: &str| {
        serde_json::json!({
            "id": id, "key_exprs": keys, "messages": [message], "flows": [flow],
            "permission": "allow",
        })
    };
    let mut rules = vec![
        rule("statuses-out", &toward_actors, "put", "egress"),
        rule(
            "statuses-subscribed",
            &toward_actors,
            "declare_subscriber",
            "ingress",
        ),
    ];
    let mut subjects = vec![serde_json::json!({
        "id": "actor-hosts",
        "cert_common_names": actor_hosts.iter().map(|h| &h.name).collect::<Vec<_>>(),
    })];
    let mut policies = vec![serde_json::json!({
        "rules": ["statuses-out", "statuses-subscribed"], "subjects": ["actor-hosts"],
    })];
    for host in actor_hosts {
        let own = [format!("{}/**", from_prefix(ns, &host.name))];
        let (sends, heard) = (
            format!("{}-sends", host.name),
            format!("{}-heard", host.name),
        );
        rules.push(rule(&sends, &own, "put", "ingress"));
        rules.push(rule(&heard, &own, "declare_subscriber", "egress"));
        subjects.push(serde_json::json!({"id": host.name, "cert_common_names": [host.name]}));
        policies.push(serde_json::json!({"rules": [sends, heard], "subjects": [host.name]}));
    }
    serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Where actor host `name` publishes: `throng/<run-id>/from/<name>`.
fn from_prefix(ns: &RunNamespace, name: &str) -> String {
    ns.service_name(&format!("from/{name}"))
}

/// The actor hosts the learner host accepts: the keys' list, or over plain TCP one nameless
/// host holding every remote id.
fn senders(security: &Security, remote: Range<u32>) -> Vec<ActorHost> {
    match security {
        Security::Tls(HostKeys {
            host: HostFile::Learner { actor_hosts, .. },
            ..
        }) => actor_hosts.clone(),
        _ => vec![ActorHost {
            name: INSECURE.into(),
            first_actor: remote.start,
            actors: remote.len() as u32,
        }],
    }
}

/// The name an actor host sends as.
fn own_name(security: &Security) -> &str {
    match security {
        Security::Tls(HostKeys {
            host: HostFile::Actors { host, .. },
            ..
        }) => &host.name,
        _ => INSECURE,
    }
}

/// Runs the bridge of run `ns` at `endpoint` for the remote actors `actors` until `stop`
/// (SIGINT or SIGTERM), then carries what is under way for [`DRAIN`] more; writes the link's
/// report into `run_dir` at the end.
pub fn run(
    ns: &RunNamespace,
    config: &Config,
    endpoint: &Endpoint,
    security: &Security,
    actors: Range<u32>,
    run_dir: &RunDir,
    stop: &Stop,
) -> Result<()> {
    let node = ns.node("link")?;
    let session = zenoh::open(endpoint.zenoh_config(security, ns)?)
        .wait()
        .map_err(|e| anyhow!("opening the Zenoh session at {endpoint:?}: {e}"))?;
    let sealer = match security {
        Security::Tls(keys) if endpoint.is_learner_host() => Some(
            Sealer::new(&keys.read(keys::SIGNING_KEY_FILE)?, ns.run_id())
                .map_err(|e| anyhow!("{}: {e}", keys.file(keys::SIGNING_KEY_FILE).display()))?,
        ),
        _ => None,
    };
    let stopping = stop.clone();
    let outgoing = {
        let (ns, config, session, stopping) = (
            ns.clone(),
            config.clone(),
            session.clone(),
            stopping.clone(),
        );
        let learner_host = endpoint.is_learner_host();
        let (actors, name) = (actors.clone(), own_name(security).to_string());
        std::thread::Builder::new()
            .name("link-out".into())
            .spawn(move || {
                let sides = Sides {
                    learner_host,
                    actors,
                    name,
                };
                let sent = send_outgoing(&ns, &config, &session, &sides, sealer, &stopping);
                // A failed sending side stops the process (its supervisor restarts it).
                stopping.request();
                sent
            })
            .context("starting the link's sending thread")?
    };
    tracing::info!(
        ?endpoint,
        ?actors,
        security = security.describe(),
        "link up"
    );
    let mut report = LinkReport {
        secure: matches!(security, Security::Tls(_)),
        ..LinkReport::default()
    };
    let result = Inbound::open(ns, config, &node, endpoint, security, actors, &stopping)
        .and_then(|inbound| receive_incoming(config, &session, inbound, &mut report, &stopping));
    stopping.request();
    let sent = outgoing
        .join()
        .map_err(|_| anyhow!("the link's sending thread panicked"))?;
    session
        .close()
        .wait()
        .map_err(|e| anyhow!("closing the Zenoh session: {e}"))?;
    report.refused_handshakes = REFUSED_HANDSHAKES.load(Ordering::Relaxed);
    if let Err(e) = run_dir.write_report(Role::Link, &report) {
        tracing::warn!("cannot write the link's report: {e}");
    }
    tracing::info!(?report, "link down");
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

    /// The Zenoh key: toward the actors' hosts the service's iceoryx2 name in the run; toward
    /// the learner's host, the same under the sending host's [`from_prefix`].
    fn key(self, ns: &RunNamespace, from: &str) -> String {
        let to_learner = |service: String| format!("{}/{service}", from_prefix(ns, from));
        match self {
            Bridged::Transitions(i) => to_learner(format!("{}/{i}", services::TRANSITIONS.name)),
            Bridged::Episodes => to_learner(services::EPISODES.name.to_string()),
            Bridged::Weights => ns.service_name(services::WEIGHTS.name),
            Bridged::ReplayStats => ns.service_name(services::REPLAY_STATS.name),
            Bridged::LearnerStatus => ns.service_name(services::LEARNER_STATUS.name),
        }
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
    /// Toward the actors' hosts: send the newest value again every [`RESEND_PERIOD`]. Toward
    /// the learner's host: send only while its bridge subscribes (Zenoh drops what no
    /// subscriber matches), holding the rest here and so the actors, while it is away.
    resend: bool,
}

impl<T: Debug + ZeroCopySend + Pod> Outgoing for OutgoingValue<T> {
    fn forward(&mut self) -> Result<usize> {
        let mut sent = 0;
        if !self.resend && !matched(&self.publisher)? {
            return Ok(0);
        }
        while let Some(sample) = self.subscriber.receive().context("receiving to forward")? {
            let bytes = ZBytes::from(bytemuck::bytes_of(sample.payload()).to_vec());
            if self.resend {
                // A ZBytes clone shares the buffer.
                self.newest = Some((bytes.clone(), Instant::now()));
            }
            sent += put(&self.publisher, bytes)?;
        }
        if let Some((bytes, at)) = &mut self.newest
            && at.elapsed() >= RESEND_PERIOD
        {
            *at = Instant::now();
            sent += put(&self.publisher, bytes.clone())?;
        }
        Ok(sent)
    }
}

/// The weights, carried as their header's bytes followed by the parameters' (and, with the
/// run's keys, the seal). Only the newest matter: each is sent when it arrives and again every
/// [`RESEND_PERIOD`], sealed afresh each time.
struct OutgoingWeights {
    subscriber: Subscriber<Ipc, [f32], WeightsHeader>,
    publisher: zenoh::pubsub::Publisher<'static>,
    sealer: Option<Sealer>,
    /// The newest weights, and when they were last sent (None: not yet).
    newest: Option<(ZBytes, Option<Instant>)>,
}

impl Outgoing for OutgoingWeights {
    fn forward(&mut self) -> Result<usize> {
        while let Some(sample) = self.subscriber.receive().context("receiving weights")? {
            let header = bytemuck::bytes_of(sample.user_header());
            let values: &[u8] = bytemuck::cast_slice(sample.payload());
            let mut bytes = Vec::with_capacity(header.len() + values.len());
            bytes.extend_from_slice(header);
            bytes.extend_from_slice(values);
            self.newest = Some((ZBytes::from(bytes), None));
        }
        let Some((message, sent_at)) = &mut self.newest else {
            return Ok(0);
        };
        if sent_at.is_some_and(|at| at.elapsed() < RESEND_PERIOD) {
            return Ok(0);
        }
        *sent_at = Some(Instant::now());
        // A ZBytes clone shares the buffer; the seal is a second slice after it.
        let bytes = match &mut self.sealer {
            Some(sealer) => {
                let trailer = sealer.seal(message.slices());
                let mut writer = ZBytes::writer();
                writer.append(message.clone());
                writer.append(ZBytes::from(trailer.to_vec()));
                writer.finish()
            }
            None => message.clone(),
        };
        put(&self.publisher, bytes)
    }
}

/// Whether a subscriber on the other host matches `publisher` now.
fn matched(publisher: &zenoh::pubsub::Publisher<'static>) -> Result<bool> {
    let status = publisher.matching_status().wait().map_err(|e| {
        anyhow!(
            "asking Zenoh who subscribes to {}: {e}",
            publisher.key_expr()
        )
    })?;
    Ok(status.matching())
}

/// Publishes `bytes` on Zenoh; returns 1.
fn put(publisher: &zenoh::pubsub::Publisher<'static>, bytes: ZBytes) -> Result<usize> {
    publisher
        .put(bytes)
        .wait()
        .map_err(|e| anyhow!("sending {} over Zenoh: {e}", publisher.key_expr()))?;
    Ok(1)
}

/// Which side a bridge is and what it carries.
struct Sides {
    /// Whether this is the learner's host.
    learner_host: bool,
    /// The remote actors: on an actor host, its own.
    actors: Range<u32>,
    /// The name an actor host sends as.
    name: String,
}

/// The sending side (its own thread, with its own node): forwards the local services that go
/// toward the other host until `stopping` has been set for [`DRAIN`].
fn send_outgoing(
    ns: &RunNamespace,
    config: &Config,
    session: &zenoh::Session,
    sides: &Sides,
    sealer: Option<Sealer>,
    stopping: &Stop,
) -> Result<()> {
    let node = ns.node("link-out")?;
    let mut outgoing = Vec::new();
    let mut sealer = sealer;
    for service in Bridged::outgoing(sides.learner_host, sides.actors.clone()) {
        outgoing.push(open_outgoing(
            ns,
            config,
            &node,
            session,
            sides,
            service,
            &mut sealer,
        )?);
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

/// The Zenoh publisher and local subscriber that carry `service` toward the other host.
fn open_outgoing(
    ns: &RunNamespace,
    config: &Config,
    node: &iceoryx2::node::Node<Ipc>,
    session: &zenoh::Session,
    sides: &Sides,
    service: Bridged,
    sealer: &mut Option<Sealer>,
) -> Result<Box<dyn Outgoing>> {
    // Toward the actors' hosts only the newest value matters; toward the learner's nothing may
    // be dropped.
    let congestion = if sides.learner_host {
        CongestionControl::Drop
    } else {
        CongestionControl::Block
    };
    let publisher = session
        .declare_publisher(service.key(ns, &sides.name))
        .congestion_control(congestion)
        .wait()
        .map_err(|e| anyhow!("declaring the Zenoh publisher of {service:?}: {e}"))?;
    let subscribed = |e| anyhow!("subscribing to {service:?} to forward it: {e:?}");
    // Toward the actors' hosts the newest value is sent again for late hosts.
    let resend = sides.learner_host;
    Ok(match service {
        Bridged::Weights => Box::new(OutgoingWeights {
            subscriber: services::WEIGHTS
                .open(node, ns, config)?
                .subscriber_builder()
                .create()
                .map_err(subscribed)?,
            publisher,
            sealer: sealer.take(),
            newest: None,
        }),
        Bridged::ReplayStats => {
            let port = services::REPLAY_STATS.open(node, ns, config)?;
            outgoing_value(port, publisher, resend).map_err(subscribed)?
        }
        Bridged::LearnerStatus => {
            let port = services::LEARNER_STATUS.open(node, ns, config)?;
            outgoing_value(port, publisher, resend).map_err(subscribed)?
        }
        Bridged::Episodes => {
            let port = services::EPISODES.open(node, ns, config)?;
            outgoing_value(port, publisher, resend).map_err(subscribed)?
        }
        Bridged::Transitions(actor) => {
            let port = services::open_transitions(node, ns, config, actor)?;
            outgoing_value(port, publisher, resend).map_err(subscribed)?
        }
    })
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

/// Why a message from the other host was not published here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dropped {
    /// Not the size its service's values have.
    Malformed,
    /// Weights whose seal was refused.
    Sealed(Refusal),
    /// Transitions of an actor id that is not the sending host's.
    ForeignActor,
}

impl Dropped {
    /// Counts it in `report`; returns the new count of its kind.
    fn count(self, report: &mut LinkReport) -> u64 {
        let counter = match self {
            Dropped::Malformed => &mut report.malformed,
            Dropped::Sealed(Refusal::Forged) => &mut report.forged_weights,
            Dropped::Sealed(Refusal::Stale) => &mut report.stale_weights,
            Dropped::ForeignActor => &mut report.foreign_actor_ids,
        };
        *counter += 1;
        *counter
    }
}

/// One local service into which what arrives from the other host is published.
trait Incoming {
    /// Publishes `payload` here, or says why it was dropped.
    fn deliver(&mut self, payload: &ZBytes) -> Result<Result<(), Dropped>>;
}

impl<T: Debug + ZeroCopySend + Pod> Incoming for Publisher<Ipc, T, ()> {
    fn deliver(&mut self, payload: &ZBytes) -> Result<Result<(), Dropped>> {
        let mut sample = self.loan_uninit().context("loaning a sample")?;
        if !wire::copy_parts(
            std::slice::from_mut(sample.payload_mut()),
            payload.len(),
            payload.slices(),
        ) {
            return Ok(Err(Dropped::Malformed));
        }
        // SAFETY: copy_parts wrote every byte of the payload, and any bytes are a valid T (Pod).
        let sample = unsafe { sample.assume_init() };
        sample
            .send()
            .map_err(|e| anyhow!("publishing what arrived: {e:?}"))?;
        Ok(Ok(()))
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

/// The weights, received as their header's bytes followed by the parameters' (and the seal,
/// verified when this host has the run's keys). The publisher is created with the first
/// weights, whose length it must hold.
struct IncomingWeights {
    service: services::PubSubPort<[f32], WeightsHeader>,
    publisher: Option<Publisher<Ipc, [f32], WeightsHeader>>,
    /// The parameters the publisher was created for.
    len: usize,
    verifier: Option<Verifier>,
}

impl Incoming for IncomingWeights {
    fn deliver(&mut self, payload: &ZBytes) -> Result<Result<(), Dropped>> {
        let trailer_len = if self.verifier.is_some() {
            seal::TRAILER
        } else {
            0
        };
        let header_len = std::mem::size_of::<WeightsHeader>();
        let total = payload.len();
        let Some(values_len) = total.checked_sub(header_len + trailer_len) else {
            return Ok(Err(Dropped::Malformed));
        };
        let body = header_len + values_len;
        let mut header = [MaybeUninit::<WeightsHeader>::uninit()];
        let parts = byte_range(payload.slices(), 0, header_len);
        if values_len % 4 != 0 || !wire::copy_parts(&mut header, header_len, parts) {
            return Ok(Err(Dropped::Malformed));
        }
        // SAFETY: copy_parts filled it.
        let header = unsafe { header[0].assume_init() };
        let len = values_len / 4;
        if header.len != len as u64 {
            return Ok(Err(Dropped::Malformed));
        }
        if let Some(verifier) = &mut self.verifier {
            let mut trailer = [MaybeUninit::<[u8; seal::TRAILER]>::uninit()];
            let parts = byte_range(payload.slices(), body, total);
            if !wire::copy_parts(&mut trailer, trailer_len, parts) {
                return Ok(Err(Dropped::Malformed));
            }
            // SAFETY: copy_parts filled it.
            let trailer = unsafe { trailer[0].assume_init() };
            if let Err(refusal) = verifier.verify(byte_range(payload.slices(), 0, body), &trailer) {
                return Ok(Err(Dropped::Sealed(refusal)));
            }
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
            return Ok(Err(Dropped::Malformed));
        };
        let mut sample = publisher
            .loan_slice_uninit(len)
            .context("loaning weights")?;
        *sample.user_header_mut() = header;
        let parts = byte_range(payload.slices(), header_len, body);
        if !wire::copy_parts(sample.payload_mut(), values_len, parts) {
            return Ok(Err(Dropped::Malformed));
        }
        // SAFETY: copy_parts wrote every value.
        let sample = unsafe { sample.assume_init() };
        sample
            .send()
            .map_err(|e| anyhow!("publishing weights: {e:?}"))?;
        Ok(Ok(()))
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

/// Where what arrives from the other host goes.
struct Inbound {
    /// The local publishers.
    entries: Vec<Box<dyn Incoming>>,
    /// By Zenoh key: the entry, and the remote actor whose batches these are.
    routes: HashMap<String, (usize, Option<u32>)>,
    /// The key expressions subscribed to.
    subscriptions: Vec<String>,
    /// On the learner's host, what every actor host publishes under: a key there without a
    /// route is an actor id that is not the sender's.
    from: Option<String>,
}

impl Inbound {
    /// The routes of this side: on the learner's host each accepted actor host's actors and
    /// episodes, on an actor host the weights and statuses.
    fn open(
        ns: &RunNamespace,
        config: &Config,
        node: &iceoryx2::node::Node<Ipc>,
        endpoint: &Endpoint,
        security: &Security,
        actors: Range<u32>,
        stopping: &Stop,
    ) -> Result<Inbound> {
        let mut inbound = Inbound {
            entries: Vec::new(),
            routes: HashMap::new(),
            subscriptions: Vec::new(),
            from: None,
        };
        if endpoint.is_learner_host() {
            let timeout = Duration::from_secs_f64(config.services.send_timeout).min(STOP_TIMEOUT);
            let episodes = inbound.add(incoming_value(services::EPISODES.open(node, ns, config)?)?);
            for host in senders(security, actors) {
                for actor in host.ids() {
                    let port = services::open_transitions(node, ns, config, actor)?;
                    let publisher =
                        services::transitions_publisher(&port, stopping.clone(), timeout)?;
                    let entry = inbound.add(Box::new(publisher));
                    let key = Bridged::Transitions(actor).key(ns, &host.name);
                    inbound.routes.insert(key, (entry, Some(actor)));
                }
                let key = Bridged::Episodes.key(ns, &host.name);
                inbound.routes.insert(key, (episodes, None));
                inbound
                    .subscriptions
                    .push(format!("{}/**", from_prefix(ns, &host.name)));
            }
            inbound.from = Some(format!("{}/", ns.service_name("from")));
            return Ok(inbound);
        }
        let verifier = match security {
            Security::Tls(keys) => Some(Verifier::new(
                &keys.read(keys::VERIFYING_KEY_FILE)?,
                ns.run_id(),
            )),
            Security::Insecure => None,
        };
        let weights = IncomingWeights {
            service: services::WEIGHTS.open(node, ns, config)?,
            publisher: None,
            len: 0,
            verifier,
        };
        let statuses = [
            (Bridged::Weights, Box::new(weights) as Box<dyn Incoming>),
            (
                Bridged::ReplayStats,
                incoming_value(services::REPLAY_STATS.open(node, ns, config)?)?,
            ),
            (
                Bridged::LearnerStatus,
                incoming_value(services::LEARNER_STATUS.open(node, ns, config)?)?,
            ),
        ];
        for (service, entry) in statuses {
            let key = service.key(ns, "");
            let entry = inbound.add(entry);
            inbound.routes.insert(key.clone(), (entry, None));
            inbound.subscriptions.push(key);
        }
        Ok(inbound)
    }

    /// Adds a publisher; returns its index.
    fn add(&mut self, entry: Box<dyn Incoming>) -> usize {
        self.entries.push(entry);
        self.entries.len() - 1
    }

    /// Publishes what arrived on `key` where it goes. Returns the remote actor it came from,
    /// or why it was dropped; Ok(Ok(None)) for what is not this bridge's.
    fn deliver(&mut self, key: &str, payload: &ZBytes) -> Result<Result<Option<u32>, Dropped>> {
        let Some(&(entry, actor)) = self.routes.get(key) else {
            let foreign = self.from.as_ref().is_some_and(|from| key.starts_with(from));
            return Ok(if foreign {
                Err(Dropped::ForeignActor)
            } else {
                Ok(None)
            });
        };
        Ok(self.entries[entry].deliver(payload)?.map(|()| actor))
    }
}

/// The receiving side (this process's main thread): publishes what arrives from the other host
/// into the local services, until a stop request plus [`DRAIN`]; counts what it drops into
/// `report`, and on the learner's host reports remote actors that have gone silent.
fn receive_incoming(
    config: &Config,
    session: &zenoh::Session,
    mut inbound: Inbound,
    report: &mut LinkReport,
    stopping: &Stop,
) -> Result<()> {
    let (inbox, arrivals): (SyncSender<Sample>, Receiver<Sample>) = sync_channel(INBOX);
    let _subscribers = inbound
        .subscriptions
        .iter()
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

    let silence = Duration::from_secs_f64(config.services.link_silence);
    let mut heard: HashMap<u32, (Instant, bool)> = HashMap::new();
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
                report_gone(&mut heard, silence);
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let key = sample.key_expr().as_str();
        match inbound.deliver(key, sample.payload()) {
            Ok(Ok(actor)) => {
                report.delivered += 1;
                if let Some(actor) = actor {
                    heard_from(&mut heard, actor);
                }
            }
            Ok(Err(dropped)) => {
                let count = dropped.count(report);
                if count.is_power_of_two() {
                    let bytes = sample.payload().len();
                    tracing::warn!(key, bytes, ?dropped, count, "refused a message");
                }
            }
            Err(e) if stopping.requested() => {
                tracing::warn!("while stopping: {e:#}");
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Notes a batch of remote actor `actor`.
fn heard_from(heard: &mut HashMap<u32, (Instant, bool)>, actor: u32) {
    let (at, gone) = heard.entry(actor).or_insert((Instant::now(), false));
    if *gone {
        tracing::info!(actor, "remote actor is back");
    }
    *at = Instant::now();
    *gone = false;
}

/// Reports once each remote actor whose batches stopped arriving `silence` ago.
fn report_gone(heard: &mut HashMap<u32, (Instant, bool)>, silence: Duration) {
    for (actor, (at, gone)) in heard.iter_mut() {
        if !*gone && at.elapsed() >= silence {
            *gone = true;
            tracing::warn!(
                actor,
                "remote actor gone: no batch for {:.0} s (the run goes on without it)",
                silence.as_secs_f64()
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
            Bridged::Transitions(3).key(&ns, "actors-1"),
            "throng/keys/from/actors-1/transitions/3"
        );
        assert_eq!(Bridged::Weights.key(&ns, "actors-1"), "throng/keys/weights");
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
        let ns = RunNamespace::new("config")?;
        let config = Endpoint::Connect("tcp/127.0.0.1:7447".into())
            .zenoh_config(&Security::Insecure, &ns)?;
        let get = |key: &str| config.get_json(key).map_err(|e| anyhow!("{key}: {e}"));
        assert_eq!(get("connect/endpoints")?, r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(get("listen/endpoints")?, "[]");
        assert_eq!(get("scouting/multicast/enabled")?, "false");
        assert_eq!(get("access_control/enabled")?, "false");
        Ok(())
    }

    #[test]
    fn plain_tcp_needs_insecure_and_tls_needs_keys() -> Result<()> {
        let ns = RunNamespace::new("schemes")?;
        let tls = Endpoint::Listen("tls/0.0.0.0:7447".into());
        let refused = tls.zenoh_config(&Security::Insecure, &ns).map(|_| ());
        assert!(format!("{:#}", refused.unwrap_err()).contains("needs --keys"));
        let unknown = Endpoint::Listen("udp/0.0.0.0:7447".into());
        assert!(unknown.zenoh_config(&Security::Insecure, &ns).is_err());
        let neither = Security::from_args(None, false).map(|_| ());
        assert!(format!("{:#}", neither.unwrap_err()).contains("--insecure"));
        Ok(())
    }

    /// Zenoh accepts the configuration of both sides, and the learner host's access control
    /// lets each actor host publish under its own name only.
    #[test]
    fn with_keys_both_sides_speak_tls_and_the_learner_host_enforces_access() -> Result<()> {
        let out = std::env::temp_dir().join(format!("throng-link-keys-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let plan = keys::KeysPlan {
            run_id: "acl".into(),
            learner_actors: 1,
            actor_hosts: 2,
            actors_per_host: 2,
            learner_names: vec!["127.0.0.1".into()],
        };
        keys::make(&plan, &out)?;
        let ns = RunNamespace::new("acl")?;
        let learner = Security::Tls(HostKeys::load(&out.join(keys::LEARNER))?);
        let get = |config: &zenoh::Config, key: &str| {
            config.get_json(key).map_err(|e| anyhow!("{key}: {e}"))
        };
        let listen = Endpoint::Listen("tls/127.0.0.1:7447".into()).zenoh_config(&learner, &ns)?;
        assert_eq!(get(&listen, "access_control/enabled")?, "true");
        assert_eq!(
            get(&listen, "access_control/default_permission")?,
            r#""deny""#
        );
        assert_eq!(get(&listen, "transport/link/tls/enable_mtls")?, "true");
        let actors = Security::Tls(HostKeys::load(&out.join("actors-1"))?);
        let connect = Endpoint::Connect("tls/127.0.0.1:7447".into()).zenoh_config(&actors, &ns)?;
        assert_eq!(get(&connect, "access_control/enabled")?, "false");
        assert_eq!(
            get(&connect, "transport/link/tls/verify_name_on_connect")?,
            "true"
        );
        assert_eq!(own_name(&actors), "actors-1");

        let acl = access_control(&ns, &plan.hosts());
        let policy = |subject: &str| {
            acl["policies"]
                .as_array()
                .into_iter()
                .flatten()
                .find(|p| p["subjects"][0] == subject)
                .map(|p| p["rules"].clone())
        };
        let rule = |id: &serde_json::Value| {
            acl["rules"]
                .as_array()
                .into_iter()
                .flatten()
                .find(|r| &r["id"] == id)
                .cloned()
        };
        let sends = policy("actors-1").and_then(|rules| rule(&rules[0]));
        assert_eq!(
            sends.map(|r| r["key_exprs"].clone()),
            Some(serde_json::json!(["throng/acl/from/actors-1/**"]))
        );
        std::fs::remove_dir_all(&out)?;
        Ok(())
    }
}
