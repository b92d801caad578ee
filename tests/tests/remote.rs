//! Remote actors: a second iceoryx2 domain on this machine, as a second host would have, joined
//! to the learner's only by the Zenoh bridge over 127.0.0.1.

use std::time::Duration;

use throng_shared::run::{ActorReport, ReplayReport, Role};
use throng_shared::services::{self, RunNamespace};
use throng_tests::{SMALL, TestRun, wait_until};

/// A TCP port on 127.0.0.1 that nothing listens at (the kernel's choice).
fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("binding 127.0.0.1:0");
    listener.local_addr().expect("a bound address").port()
}

#[test]
fn remote_actors_deliver_every_transition_through_the_bridge() {
    let main = TestRun::new("remote", SMALL);
    let actor_host = main.on_host("actors", SMALL);
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut learner_host = main.spawn(
        "supervisor",
        &[
            "run",
            "--actors",
            "1",
            "--remote-actors",
            "2",
            "--listen",
            &endpoint,
        ],
        "learner-host",
    );
    let config = actor_host.config.to_str().expect("utf-8 path").to_string();
    let mut remote = actor_host.spawn(
        "supervisor",
        &[
            "actors",
            "--run-id",
            &main.run_id,
            "--config",
            &config,
            "--connect",
            &endpoint,
            "--actors",
            "2",
            "--first-actor",
            "1",
        ],
        "actor-host",
    );
    // The learner trains on the local actor's data from the start, so count from the moment both
    // remote actors act (the learner can be hundreds of updates in by then). Weights are
    // published every 5 updates: 100 updates more are 20 versions for the remote actors.
    assert!(
        wait_until(Duration::from_secs(240), || actor_host.actor_acts(1)
            && actor_host.actor_acts(2)),
        "the remote actors never acted\nlearner host:\n{}\nactor host:\n{}",
        learner_host.log_text(),
        remote.log_text()
    );
    let first = main.learner_updates();
    assert!(
        wait_until(Duration::from_secs(240), || main.learner_updates()
            >= first + 100),
        "the learner did not make 100 updates with the remote actors on\nlearner host:\n{}\nactor host:\n{}",
        learner_host.log_text(),
        remote.log_text()
    );
    // The actors' host stops first (its bridge carries its last batches), then the learner's.
    remote.interrupt();
    std::thread::sleep(Duration::from_secs(1));
    learner_host.interrupt();

    let local_sent = main.transitions_sent(1);
    let remote_reports: Vec<ActorReport> =
        (1..3).map(|i| actor_host.report(Role::Actor(i))).collect();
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
    let domain = RunNamespace::in_domain(&main.run_id, Some("actors")).expect("a usable id");
    assert!(
        services::shm_files(&domain).is_empty(),
        "the actor host left files"
    );
    assert!(main.shm_files().is_empty(), "the learner host left files");
}
