//! The processes of a training run that live in this crate: the [`actor`] (explores, sends
//! n-step transitions, pulls weights) and the greedy [`evaluator`] of the learner's weights.

pub mod actor;
pub mod evaluator;
pub mod exploration;
pub mod nstep;
pub mod sender;

/// Puts this process under Linux's `SCHED_IDLE` policy (`actor.yield_to_learner`): it then runs
/// on the CPU the learner leaves and never preempts the learner's threads, whose fork-joins
/// stall when another process takes one of their cores for a moment (BENCHMARKS.md, Learner).
/// The rate limiter keeps the data coming: a learner ahead of the actors waits, and its cores
/// are then the actors'. Threads started afterwards inherit the policy, so call it first.
/// Elsewhere than Linux: nothing.
pub fn yield_to_learner() -> std::io::Result<()> {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: sets the calling thread's scheduling policy from a valid, initialised
        // parameter; no memory is handed over.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    #[test]
    fn a_yielding_thread_and_the_threads_it_starts_run_under_sched_idle() {
        let policies = std::thread::spawn(|| {
            yield_to_learner().expect("SCHED_IDLE needs no privilege");
            // SAFETY: reads the calling thread's policy.
            let own = unsafe { libc::sched_getscheduler(0) };
            let child = std::thread::spawn(|| unsafe { libc::sched_getscheduler(0) })
                .join()
                .unwrap();
            (own, child)
        })
        .join()
        .unwrap();
        assert_eq!(policies, (libc::SCHED_IDLE, libc::SCHED_IDLE));
        // SAFETY: as above; this thread was left alone.
        assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_OTHER);
    }
}
