//! The whole loop as separate processes: 1 replay server, 1 learner, 2 actors.

use std::time::Duration;
use throng_shared::run::{ActorReport, LearnerReport, Record, ReplayReport, Role};
use throng_tests::{SMALL, TestRun, wait_until};

#[test]
fn transitions_flow_without_loss_the_learner_updates_and_weights_reach_the_actors() {
    let run = TestRun::new("loop", SMALL);
    let mut replay = run.spawn("replay-server", &["--actors", "2"], "replay");
    let mut learner = run.spawn("learner", &["run"], "learner");
    let mut actors: Vec<_> = (0..2)
        .map(|i| {
            let id = i.to_string();
            run.spawn(
                "actor",
                &["run", "--actor-id", &id, "--actors", "2"],
                &format!("actor-{i}"),
            )
        })
        .collect();

    // Run until the learner has made a good number of updates (it reports every second).
    let learned = wait_until(Duration::from_secs(240), || run.learner_updates() >= 60);
    assert!(
        learned,
        "the learner made too few updates; its log:\n{}",
        learner.log_text()
    );

    // Orderly shutdown: actors (they flush), then the learner, then the replay server.
    for a in &actors {
        a.signal(libc::SIGTERM);
    }
    for a in &mut actors {
        assert!(
            a.wait(Duration::from_secs(30)).success(),
            "actor failed:\n{}",
            a.log_text()
        );
    }
    learner.signal(libc::SIGTERM);
    assert!(
        learner.wait(Duration::from_secs(60)).success(),
        "learner failed:\n{}",
        learner.log_text()
    );
    replay.signal(libc::SIGTERM);
    assert!(
        replay.wait(Duration::from_secs(30)).success(),
        "replay failed:\n{}",
        replay.log_text()
    );

    let sent = run.transitions_sent(2);
    let replay_report = run.report::<ReplayReport>(Role::ReplayServer);
    assert!(sent > 0);
    assert_eq!(
        replay_report.received, sent,
        "every sent transition was received"
    );
    assert_eq!(replay_report.lost, 0);
    assert_eq!(replay_report.sequence_gaps, 0);
    let rejected: u64 = replay_report.rejected.iter().sum();
    assert_eq!(replay_report.inserted + rejected, sent);
    for i in 0..2 {
        let actor = run.report::<ActorReport>(Role::Actor(i));
        assert_eq!(actor.transitions_dropped, 0);
        assert!(
            actor.weights_loaded >= 2,
            "actor {i} loaded {}",
            actor.weights_loaded
        );
    }
    assert!(run.report::<LearnerReport>(Role::Learner).updates > 0);
    // Each record says where the learner's time went: the updates' share is their count times
    // their mean time, and the shares add up to no more than the period.
    let periods: Vec<_> = run
        .metrics()
        .into_iter()
        .filter_map(|r| match r {
            Record::Learner(l) if l.wall.updates_per_s > 0.0 => Some(l.wall),
            _ => None,
        })
        .collect();
    assert!(!periods.is_empty());
    for wall in &periods {
        let s = &wall.spent;
        let shares = [
            s.update,
            s.data_wait,
            s.priorities,
            s.weights,
            s.checkpoints,
            s.records,
        ];
        assert!(wall.update_ms > 0.0, "{wall:?}");
        let expected = wall.update_ms * wall.updates_per_s / 1e3;
        assert!(
            (s.update - expected).abs() < 1e-6 + 1e-3 * expected,
            "{wall:?}"
        );
        assert!(shares.iter().all(|v| *v >= 0.0), "{wall:?}");
        assert!(shares.iter().sum::<f64>() <= 1.01, "{wall:?}");
    }
    assert!(
        periods
            .iter()
            .any(|w| w.spent.priorities > 0.0 && w.spent.weights > 0.0)
    );
    assert!(
        run.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        run.shm_files()
    );
}
