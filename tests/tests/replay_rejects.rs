//! Every reason the replay server rejects input for, sent through its real `transitions`
//! service: each bad transition is counted under its reason and never stored.

use std::time::{Duration, Instant};

use throng_shared::Stop;
use throng_shared::config::Config;
use throng_shared::run::{ReplayReport, Role};
use throng_shared::services::{self, RunNamespace};
use throng_shared::wire::{
    LAYOUT_VERSION, NO_PRIORITY, RejectReason, TRANSITIONS_PER_BATCH, Transition, TransitionBatch,
};
use throng_tests::{SMALL, TestRun};

/// A transition the SMALL config accepts (one step: its discount is γ).
fn valid() -> Transition {
    Transition {
        action_index: 1,
        reward: 0.5,
        discount: Config::default().gamma() as f32,
        priority: NO_PRIORITY,
        steps: 1,
        ..Transition::ZERO
    }
}

/// A batch of `transitions` with `sequence`, counting `sent_before` earlier transitions.
fn batch(sequence: u64, sent_before: u64, transitions: &[Transition]) -> Box<TransitionBatch> {
    let mut batch = Box::new(TransitionBatch {
        layout_version: LAYOUT_VERSION,
        actor_id: 0,
        incarnation: 42,
        sequence,
        sent_before,
        policy_version: 0,
        round: 0,
        len: transitions.len() as u32,
        flags: 0,
        transitions: [Transition::ZERO; TRANSITIONS_PER_BATCH],
    });
    batch.transitions[..transitions.len()].copy_from_slice(transitions);
    batch
}

#[test]
fn each_reject_reason_is_counted_through_the_service_and_nothing_bad_is_stored() {
    let run = TestRun::new("rejects", SMALL);
    let mut replay = run.spawn("replay-server", &["--actors", "1"], "replay");

    let config = Config::load(Some(&run.config), &[]).expect("the test config loads");
    let ns = RunNamespace::new(&run.run_id).expect("a valid run id");
    let node = ns.node("reject-test").expect("an iceoryx2 node");
    let service = services::open_transitions(&node, &ns, &config, 0).expect("transitions/0");
    let publisher =
        services::transitions_publisher(&service, Stop::manual(), Duration::from_secs(2))
            .expect("a transitions publisher");

    let beams = config.laser.beams();
    let max_mm = (config.laser.max_range * 1000.0) as u16;
    let mut non_finite = valid();
    non_finite.next_obs.state[2] = f32::NAN;
    let mut infinite = valid();
    infinite.reward = f32::INFINITY;
    let mut too_far = valid();
    too_far.obs.scans[1][beams - 1] = max_mm + 1;
    let mut bad_action = valid();
    bad_action.action_index = config.discrete_actions() as u32;
    let mut bad_discount = valid();
    bad_discount.discount = 1.5;
    let mut no_steps = valid();
    no_steps.steps = 0;
    let mut not_gamma_to_the_k = valid();
    not_gamma_to_the_k.discount = 0.5; // in [0, 1], but not γ¹
    let mut huge_priority = valid();
    huge_priority.priority = 1e9;
    let mut negative_priority = valid();
    negative_priority.priority = -3.0;

    // Each batch mixes good transitions with bad ones; whole-batch rejects come last.
    let mixed: Vec<Vec<Transition>> = vec![
        vec![valid(), non_finite, valid(), infinite],
        vec![too_far, valid()],
        vec![bad_action, valid(), bad_discount, no_steps],
        vec![not_gamma_to_the_k, huge_priority, negative_priority],
    ];
    let valid_count = 4u64;
    let mut batches: Vec<Box<TransitionBatch>> = Vec::new();
    let mut sent = 0u64;
    for (i, transitions) in mixed.iter().enumerate() {
        batches.push(batch(i as u64, sent, transitions));
        sent += transitions.len() as u64;
    }
    let mut wrong_layout = batch(4, sent, &[valid(), valid()]);
    wrong_layout.layout_version = LAYOUT_VERSION + 1;
    let mut foreign_actor = batch(5, sent + 2, &[valid()]);
    foreign_actor.actor_id = config.services.max_actors as u32;
    batches.push(wrong_layout);
    batches.push(foreign_actor);

    // The first batch is resent until the replay server's subscriber exists.
    let deadline = Instant::now() + Duration::from_secs(60);
    while services::send_retrying(&publisher, &*batches[0]).expect("sending") == 0 {
        assert!(
            Instant::now() < deadline,
            "the replay server never subscribed; its log:\n{}",
            replay.log_text()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    for b in &batches[1..] {
        assert_eq!(
            services::send_retrying(&publisher, &**b).expect("sending"),
            1
        );
    }

    // The server drains its subscribers before it stops.
    std::thread::sleep(Duration::from_millis(500));
    replay.signal(libc::SIGTERM);
    assert!(
        replay.wait(Duration::from_secs(30)).success(),
        "replay failed:\n{}",
        replay.log_text()
    );
    drop(publisher);
    drop(service);
    drop(node);
    // The test's node outlived the server's, so the last one out here clears the run's files.
    services::remove_run_files_if_last(&ns);
    assert_eq!(
        run.shm_files(),
        Vec::<std::path::PathBuf>::new(),
        "nothing of the run stays in /dev/shm"
    );

    let report = run.report::<ReplayReport>(Role::ReplayServer);
    let rejected = |reason: RejectReason| report.rejected[reason as usize];
    assert_eq!(rejected(RejectReason::NonFinite), 2, "NaN and inf");
    assert_eq!(rejected(RejectReason::RangeOutOfBounds), 1);
    assert_eq!(rejected(RejectReason::ActionOutOfSpace), 1);
    assert_eq!(
        rejected(RejectReason::BadDiscount),
        3,
        "discount > 1, zero steps, a discount that is not γ^k"
    );
    assert_eq!(
        rejected(RejectReason::BadPriority),
        2,
        "above MAX_PRIORITY, negative"
    );
    assert_eq!(rejected(RejectReason::LayoutVersion), 2, "the whole batch");
    assert_eq!(rejected(RejectReason::MalformedBatch), 1);
    assert_eq!(report.inserted, valid_count);
    assert_eq!(
        report.size, valid_count,
        "only valid transitions are stored"
    );
    assert_eq!(report.received, sent + 3);
    let log = replay.log_text();
    assert!(
        log.contains("rejected transitions"),
        "rejections are logged:\n{log}"
    );
}
