//! Remote actors: a second iceoryx2 domain on this machine, as a second host would have, joined
//! to the learner's only by the bridge over 127.0.0.1 with the run's keys (mutual TLS): what
//! crosses it, its faults (a cut connection, a killed bridge, a killed actor host), the peers
//! nobody invited, and traffic at full speed both ways.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use throng_bridge::keys::HostKeys;
use throng_bridge::link::{Endpoint, Security};
use throng_shared::run::{ActorReport, LinkReport, Record, ReplayReport, Role, RunDir};
use throng_shared::services::{self, RunNamespace};
use throng_shared::wire::TRANSITIONS_PER_BATCH;
use throng_tests::{Proc, SMALL, TestRun, bin_dir, wait_until};
use zenoh::Wait;

/// SMALL, with a short silence before a remote actor or the learner's host counts as gone.
fn config() -> String {
    format!("{SMALL}\n[services]\nlink_silence = 10.0\n")
}

/// A TCP port on 127.0.0.1 that nothing listens at (the kernel's choice).
fn free_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("binding 127.0.0.1:0");
    listener.local_addr().expect("a bound address").port()
}

/// `supervisor keys` for `run_id` into `out`: the learner host with `learner_actors` actors and
/// `hosts` actor hosts of `per_host` actors each.
fn make_keys(run_id: &str, learner_actors: u32, hosts: u32, per_host: u32, out: &Path) {
    let output = std::process::Command::new(bin_dir().join("supervisor"))
        .args(["keys", "--run-id", run_id, "--learner-names", "127.0.0.1"])
        .args(["--learner-actors", &learner_actors.to_string()])
        .args(["--actor-hosts", &hosts.to_string()])
        .args(["--actors-per-host", &per_host.to_string()])
        .arg("--out")
        .arg(out)
        .output()
        .expect("running supervisor keys");
    assert!(
        output.status.success(),
        "supervisor keys failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The learner's host with one local actor, accepting the actor hosts of `keys/learner`.
fn learner_host(main: &TestRun, keys: &Path, endpoint: &str) -> Proc {
    let keys = keys.join("learner");
    let args = ["run", "--actors", "1", "--listen", endpoint, "--keys"];
    let args = [&args[..], &[keys.to_str().expect("utf-8 path")]].concat();
    main.spawn("supervisor", &args, "learner-host")
}

/// The actor host whose keys are `keys/<name>`, joining at `endpoint`.
fn actor_host(host: &TestRun, keys: &Path, name: &str, endpoint: &str, log: &str) -> Proc {
    let keys = keys.join(name);
    let args = [
        "actors",
        "--config",
        host.config.to_str().expect("utf-8 path"),
        "--connect",
        endpoint,
        "--keys",
        keys.to_str().expect("utf-8 path"),
    ];
    host.spawn("supervisor", &args, log)
}

/// Episodes of actors `actors` the learner's host has recorded (they crossed the bridge).
fn episodes_of(main: &TestRun, actors: std::ops::Range<u32>) -> usize {
    main.metrics()
        .iter()
        .filter(|r| matches!(r, Record::Episode(e) if actors.contains(&e.actor)))
        .count()
}

/// Waits until episodes of `actors` beyond `count` have crossed; panics with the logs otherwise.
fn wait_for_more_episodes(
    main: &TestRun,
    actors: std::ops::Range<u32>,
    count: usize,
    what: &str,
    logs: &[&Proc],
) {
    let more = wait_until(Duration::from_secs(180), || {
        episodes_of(main, actors.clone()) > count
    });
    let logs: Vec<String> = logs.iter().map(|p| p.log_text()).collect();
    assert!(
        more,
        "no remote episode crossed {what}\n{}",
        logs.join("\n----\n")
    );
}

/// sent = received + lost, across hosts: the replay server's counts against every actor
/// process's counter file on both hosts (killed ones too). Returns what the killed processes
/// lost at their end (sent, never received, and no later batch of theirs told of it).
fn accounting(main: &TestRun, hosts: &[&TestRun]) -> u64 {
    let replay: ReplayReport = main.report(Role::ReplayServer);
    let count = |run: &TestRun| {
        RunDir::new(&run.dir.join("runs"), &run.run_id)
            .transitions_sent()
            .0
    };
    let sent: u64 = count(main) + hosts.iter().map(|h| count(h)).sum::<u64>();
    assert!(
        replay.received + replay.lost <= sent,
        "received {} + lost {} is more than the {sent} sent",
        replay.received,
        replay.lost
    );
    sent - replay.received - replay.lost
}

/// While the run goes on, peers nobody invited try to join at `port`, and the invited actor
/// host's own certificate (`keys/actors-0`, actors 1 and 2) is used to send what it may not:
/// batches for actor 3 (actors-1's, a host that never comes), under its own name and under
/// actors-1's, and the weights it heard, sent again toward the learner host (which would
/// forward them to every actor host). Returns how many of each it sent.
fn uninvited_peers(run_id: &str, port: u16, keys: &Path, strangers: &Path) -> u64 {
    let ns = RunNamespace::new(run_id).expect("a usable id");
    let tls = format!("tls/127.0.0.1:{port}");
    let batch = vec![0u8; std::mem::size_of::<throng_shared::wire::TransitionBatch>()];
    let transitions =
        |host: &str, actor: u32| format!("throng/{run_id}/from/{host}/transitions/{actor}");
    // No certificate (plain TCP to the TLS port), and a certificate of another CA: refused at
    // the handshake.
    let plain = peer(&ns, &format!("tcp/127.0.0.1:{port}"), None);
    let stranger = peer(&ns, &tls, Some(&strangers.join("actors-0")));
    assert!(!joined(&plain), "a peer without a certificate joined");
    assert!(
        !joined(&stranger),
        "a peer with another CA's certificate joined"
    );
    for session in [&plain, &stranger] {
        session
            .put(transitions("actors-0", 1), batch.clone())
            .wait()
            .expect("a put");
    }
    let rogue = peer(&ns, &tls, Some(&keys.join("actors-0")));
    assert!(
        joined(&rogue),
        "the invited actor host's certificate was refused"
    );
    let heard = rogue
        .declare_subscriber(format!("throng/{run_id}/weights"))
        .wait()
        .expect("subscribing to the weights");
    let weights = heard
        .recv_timeout(Duration::from_secs(30))
        .ok()
        .flatten()
        .expect("an invited host hears the weights");
    let sent = 20;
    for _ in 0..sent {
        let put = |key: String, payload: zenoh::bytes::ZBytes| {
            rogue.put(key, payload).wait().expect("a put");
        };
        put(transitions("actors-0", 3), batch.clone().into());
        put(transitions("actors-1", 3), batch.clone().into());
        put(
            format!("throng/{run_id}/weights"),
            weights.payload().clone(),
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(1));
    for session in [plain, stranger, rogue] {
        session.close().wait().expect("closing a session");
    }
    sent
}

#[test]
fn remote_actors_deliver_every_transition_and_uninvited_peers_are_refused() {
    let main = TestRun::new("remote", &config());
    let host = main.on_host("actors", &config());
    let keys = main.dir.join("keys");
    // Two actor hosts are invited (actors 1-2 and 3-4); only the first comes. A second set for
    // the same run id comes from another CA.
    make_keys(&main.run_id, 1, 2, 2, &keys);
    let strangers = main.dir.join("other-keys");
    make_keys(&main.run_id, 1, 2, 2, &strangers);
    let port = free_port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let mut learner = learner_host(&main, &keys, &endpoint);
    let mut remote = actor_host(&host, &keys, "actors-0", &endpoint, "actor-host");
    // The learner trains on the local actor's data from the start, so count from the moment both
    // remote actors act (the learner can be hundreds of updates in by then). Weights are
    // published every 5 updates: 100 updates more are 20 versions for the remote actors.
    assert!(
        wait_until(Duration::from_secs(240), || host.actor_acts(1)
            && host.actor_acts(2)),
        "the remote actors never acted\nlearner host:\n{}\nactor host:\n{}",
        learner.log_text(),
        remote.log_text()
    );
    let foreign = uninvited_peers(&main.run_id, port, &keys, &strangers);
    let first = main.learner_updates();
    assert!(
        wait_until(Duration::from_secs(240), || main.learner_updates()
            >= first + 100),
        "the learner did not make 100 updates with the remote actors on\nlearner host:\n{}\nactor host:\n{}",
        learner.log_text(),
        remote.log_text()
    );
    // The actors' host stops first (its bridge carries its last batches), then the learner's.
    remote.interrupt();
    std::thread::sleep(Duration::from_secs(1));
    learner.interrupt();

    let local_sent = main.transitions_sent(1);
    let remote_reports: Vec<ActorReport> = (1..3).map(|i| host.report(Role::Actor(i))).collect();
    let remote_sent: u64 = remote_reports.iter().map(|r| r.transitions_sent).sum();
    let replay: ReplayReport = main.report(Role::ReplayServer);
    assert_eq!(
        local_sent + remote_sent,
        replay.received + replay.lost,
        "sent (local {local_sent}, remote {remote_sent}) != received {} + lost {}",
        replay.received,
        replay.lost
    );
    assert_eq!(replay.lost, 0, "the bridge is lossless");
    assert!(
        replay.received > local_sent && remote_reports.iter().all(|r| r.transitions_sent > 0),
        "the remote actors' transitions did not arrive: local {local_sent}, remote {remote_sent}, received {}",
        replay.received
    );
    for r in &remote_reports {
        assert!(
            r.weights_loaded > 1,
            "remote actor {} loaded {} weight versions",
            r.actor_id,
            r.weights_loaded
        );
    }
    // Both bridges spoke TLS. The learner host's refused every batch for another host's actor
    // (sent = received + lost above holds without them: nothing of theirs was stored); the
    // access control kept the rest from it, and the replayed weights from the actor host, whose
    // bridge verified every weights message it took.
    let learner_link: LinkReport = main.report(Role::Link);
    let actor_link: LinkReport = host.report(Role::Link);
    assert!(learner_link.secure && actor_link.secure);
    // The peers without a certificate of the run's CA (each tries again while it runs).
    assert!(
        learner_link.refused_handshakes >= 2,
        "refused handshakes counted: {}",
        learner_link.refused_handshakes
    );
    assert_eq!(
        (learner_link.foreign_actor_ids, learner_link.malformed),
        (foreign, 0),
        "batches for another host's actor refused, malformed messages"
    );
    assert_eq!(
        (actor_link.forged_weights, actor_link.stale_weights),
        (0, 0)
    );
    assert!(actor_link.delivered > 0 && learner_link.delivered > 0);
    assert_no_files_left(&main);
}

/// Neither host left shared memory behind (the actor host's domain is `actors`).
fn assert_no_files_left(main: &TestRun) {
    let domain = RunNamespace::in_domain(&main.run_id, Some("actors")).expect("a usable id");
    assert!(
        services::shm_files(&domain).is_empty(),
        "the actor host left files"
    );
    assert!(main.shm_files().is_empty(), "the learner host left files");
}

/// A TCP proxy on 127.0.0.1 that can be cut (every connection closed, new ones refused) and
/// restored: the network between the hosts.
struct Proxy {
    port: u16,
    target: u16,
    cut: Arc<AtomicBool>,
    connections: Arc<Mutex<Vec<TcpStream>>>,
    accepting: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl Proxy {
    fn start(target: u16) -> Proxy {
        let proxy = Proxy {
            port: free_port(),
            target,
            cut: Arc::new(AtomicBool::new(false)),
            connections: Arc::new(Mutex::new(Vec::new())),
            accepting: Mutex::new(None),
        };
        proxy.listen();
        proxy
    }

    /// Accepts connections until cut.
    fn listen(&self) {
        let listener = TcpListener::bind(("127.0.0.1", self.port)).expect("binding the proxy");
        listener
            .set_nonblocking(true)
            .expect("a non-blocking listener");
        let (cut, connections, target) = (self.cut.clone(), self.connections.clone(), self.target);
        let accepting = std::thread::spawn(move || {
            while !cut.load(Ordering::SeqCst) {
                let Ok((client, _)) = listener.accept() else {
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                };
                let Ok(server) = TcpStream::connect(("127.0.0.1", target)) else {
                    continue;
                };
                let _ = client.set_nonblocking(false);
                for (from, to) in [(&client, &server), (&server, &client)] {
                    let (mut from, mut to) = (
                        from.try_clone().expect("a socket handle"),
                        to.try_clone().expect("a socket handle"),
                    );
                    std::thread::spawn(move || {
                        let mut buffer = [0u8; 65536];
                        while let Ok(n @ 1..) = from.read(&mut buffer) {
                            if to.write_all(&buffer[..n]).is_err() {
                                break;
                            }
                        }
                        let _ = to.shutdown(Shutdown::Both);
                    });
                }
                let mut held = connections.lock().expect("the proxy's connections");
                held.extend([client, server]);
            }
        });
        *self.accepting.lock().expect("the accepting thread") = Some(accepting);
    }

    /// Refuses new connections (the accepting thread ends and drops the listener), then
    /// closes every open one.
    fn cut(&self) {
        self.cut.store(true, Ordering::SeqCst);
        if let Some(accepting) = self.accepting.lock().expect("the accepting thread").take() {
            accepting.join().expect("the accepting thread ended");
        }
        for stream in self
            .connections
            .lock()
            .expect("the proxy's connections")
            .drain(..)
        {
            let _ = stream.shutdown(Shutdown::Both);
        }
    }

    fn restore(&self) {
        self.cut.store(false, Ordering::SeqCst);
        self.listen();
    }
}

/// kill -9 of `pid`.
fn kill9(pid: u64) {
    // SAFETY: kill(2) on a pid a supervisor of this test reported as its child, or our child.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGKILL);
    }
}

/// Whether process `pid` has exited: gone, or a zombie nobody has reaped yet whose threads
/// have all ended (until the last one has, its files, and so its locks, are still open).
fn dead(pid: u64) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return true;
    };
    // The state follows the command's closing parenthesis.
    let zombie = stat
        .rsplit_once(") ")
        .is_some_and(|(_, rest)| rest.starts_with('Z'));
    let threads = std::fs::read_dir(format!("/proc/{pid}/task")).map_or(0, |d| d.count());
    zombie && threads <= 1
}

/// The processes of run `run_id` in iceoryx2 domain `domain` (their command lines name both).
fn processes_of(run_id: &str, domain: &str) -> Vec<u64> {
    let wanted = [format!("\0{run_id}\0"), format!("--domain\0{domain}\0")];
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|entry| {
            let pid: u64 = entry.file_name().to_str()?.parse().ok()?;
            let cmdline = std::fs::read(entry.path().join("cmdline")).ok()?;
            let cmdline = String::from_utf8_lossy(&cmdline);
            (wanted.iter().all(|w| cmdline.contains(w.as_str())) && !dead(pid)).then_some(pid)
        })
        .collect()
}

/// The pids a supervisor wrote into `processes.json`, by role.
fn pids(run: &TestRun) -> serde_json::Map<String, serde_json::Value> {
    std::fs::read_to_string(run.run_dir().join("processes.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default()
}

#[test]
fn the_run_goes_on_through_a_cut_connection_a_killed_bridge_and_a_killed_actor_host() {
    let main = TestRun::new("faults", &config());
    let host = main.on_host("actors", &config());
    let keys = main.dir.join("keys");
    make_keys(&main.run_id, 1, 1, 1, &keys);
    let port = free_port();
    let proxy = Proxy::start(port);
    let learner = learner_host(&main, &keys, &format!("tls/127.0.0.1:{port}"));
    let through_proxy = format!("tls/127.0.0.1:{}", proxy.port);
    let remote = actor_host(&host, &keys, "actors-0", &through_proxy, "actor-host");
    wait_for_more_episodes(&main, 1..2, 0, "at the start", &[&learner, &remote]);

    // The network between the hosts goes away for 3 s and comes back.
    proxy.cut();
    // What crossed before the cut reaches metrics.jsonl within the learner's report interval.
    std::thread::sleep(Duration::from_secs(2));
    let before = episodes_of(&main, 1..2);
    std::thread::sleep(Duration::from_secs(3));
    let count = episodes_of(&main, 1..2);
    assert_eq!(count, before, "remote episodes crossed a cut connection");
    proxy.restore();
    wait_for_more_episodes(&main, 1..2, count, "after the cut", &[&learner, &remote]);

    // The learner host's bridge is killed; its supervisor starts it again.
    let link = pids(&main)
        .get("link")
        .and_then(|p| p.as_u64())
        .expect("the link's pid");
    kill9(link);
    let count = episodes_of(&main, 1..2);
    wait_for_more_episodes(
        &main,
        1..2,
        count,
        "after the learner host's bridge was killed",
        &[&learner, &remote],
    );

    // The actor host dies whole (its supervisor, actors and bridge) and is started again.
    // Its supervisor is frozen first (it restarts nothing, and its children get no SIGTERM
    // from its death), then every process of its domain is killed, then the supervisor.
    let mut remote = remote;
    remote.signal(libc::SIGSTOP);
    let children = processes_of(&main.run_id, "actors");
    assert!(!children.is_empty(), "no process of the actor host found");
    children.iter().copied().for_each(kill9);
    let gone = wait_until(Duration::from_secs(10), || {
        children.iter().all(|&p| dead(p))
    });
    assert!(
        gone,
        "the actor host's processes {children:?} outlived kill -9"
    );
    kill9(u64::from(remote.child.id()));
    let _ = remote.child.wait();
    let count = episodes_of(&main, 1..2);
    let mut remote = actor_host(&host, &keys, "actors-0", &through_proxy, "actor-host-again");
    wait_for_more_episodes(
        &main,
        1..2,
        count,
        "after the actor host restarted",
        &[&learner, &remote],
    );

    remote.interrupt();
    std::thread::sleep(Duration::from_secs(1));
    let mut learner = learner;
    learner.interrupt();
    let at_kill = accounting(&main, &[&host]);
    let replay: ReplayReport = main.report(Role::ReplayServer);
    eprintln!(
        "received {}, lost {} (gaps: batches sent while the other side was away), {at_kill} at the end of killed processes",
        replay.received, replay.lost
    );
    // What one killed actor process can have had under way: its retry buffer, the bridge's
    // subscriber buffer and inbox, and Zenoh's queues; a few batches of 32 transitions each.
    let config = throng_shared::config::Config::load(Some(&host.config), &[]).expect("the config");
    let batches = 2 * config.services.transitions_buffer as u64;
    assert!(
        at_kill <= batches * TRANSITIONS_PER_BATCH as u64,
        "{at_kill} transitions lost at the end of killed processes\n{}",
        learner.log_text()
    );
    assert_no_files_left(&main);
}

/// Traffic at full speed both ways over mutual TLS (`experiments bench-link`: transitions toward
/// the learner's host as fast as the path takes them, while it sends the default network's weights
/// back every second): every batch arrives, in order. Zenoh's own TLS link closed under this load
/// and lost the batches in flight, about 65, in every invocation's second round
/// (vendor/zenoh-link-tls/README.md); the bench fails on the first missing batch.
#[test]
fn the_link_over_tls_loses_nothing_under_load_in_both_directions() {
    let dir = std::env::temp_dir().join(format!("throng-e2e-bench-link-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("creating the test directory");
    let output = std::process::Command::new(bin_dir().join("experiments"))
        .args(["bench-link", "--seconds", "2", "--rounds", "3"])
        .current_dir(&dir)
        .output()
        .expect("running experiments bench-link");
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "bench-link failed: {}\n{stdout}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(
        stdout.matches("(TLS)").count(),
        3,
        "three rounds over TLS: {stdout}"
    );
}

/// A Zenoh session that joins at `endpoint` as an actor host would: with `keys` (one host's
/// directory), or over plain TCP.
fn peer(ns: &RunNamespace, endpoint: &str, keys: Option<&Path>) -> zenoh::Session {
    let security = match keys {
        Some(dir) => Security::Tls(HostKeys::load(dir).expect("a key directory")),
        None => Security::Insecure,
    };
    let config = Endpoint::Connect(endpoint.into())
        .zenoh_config(&security, ns)
        .expect("a Zenoh configuration");
    zenoh::open(config).wait().expect("a Zenoh session")
}

/// Whether `session` has a peer after a few seconds.
fn joined(session: &zenoh::Session) -> bool {
    wait_until(Duration::from_secs(5), || {
        session.info().peers_zid().wait().next().is_some()
    })
}
