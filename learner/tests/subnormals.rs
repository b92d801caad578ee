//! The learner's compute threads treat subnormal floats as zero (`optim::start_compute_threads`):
//! Adam's decaying moments otherwise reach the subnormal range, where x86 multiplies slowly.

use std::hint::black_box;

#[test]
fn the_learner_and_its_worker_threads_flush_subnormals_to_zero() {
    throng_learner::cpu::start_compute_threads().expect("the first global pool of this process");
    let tiny = black_box(f32::MIN_POSITIVE / 4.0);
    assert_eq!(
        black_box(tiny) * black_box(1.0f32),
        0.0,
        "on the calling thread"
    );
    let workers = rayon::broadcast(|_| black_box(f32::MIN_POSITIVE / 4.0) * black_box(1.0f32));
    assert_eq!(workers.len(), rayon::current_num_threads());
    assert!(
        workers.iter().all(|&x| x == 0.0),
        "on the pool's threads: {workers:?}"
    );
}
