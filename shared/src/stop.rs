//! One stop signal for every process, as tokio's mini-redis threads one `Shutdown` through its
//! loops. [`Stop`] is made once in a binary's `main` from SIGINT and SIGTERM
//! ([`Stop::from_signals`]), cloned into every loop and thread, and checked the same way
//! everywhere ([`Stop::requested`]); looking does not consume it. A loop may also ask for the
//! stop itself ([`Stop::request`]): every clone then sees it. The supervisor counts the
//! signals ([`Stop::signals`]): the first asks for an orderly stop, a second forces one.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};

/// SIGINT and SIGTERM received by the process: the signal handler's only state.
static SIGNALS: AtomicU32 = AtomicU32::new(0);

extern "C" fn on_signal(_: libc::c_int) {
    // Only an atomic increment: async-signal-safe.
    SIGNALS.fetch_add(1, Ordering::SeqCst);
}

/// The process's stop signal; clones share it.
#[derive(Debug, Clone)]
pub struct Stop {
    /// Set by [`Stop::request`], seen by every clone.
    requested: Arc<AtomicBool>,
    /// Whether SIGINT and SIGTERM stop it.
    on_signals: bool,
}

impl Stop {
    /// The process's stop: SIGINT and SIGTERM request it (the handler is installed here, and
    /// interrupted system calls restart, so a signal never fails a blocking call).
    pub fn from_signals() -> std::io::Result<Self> {
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: `sigaction` with a zeroed struct, an empty mask and a handler that only
            // touches an atomic is the documented way to install a handler; no Rust state is
            // shared with it.
            let result = unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
                action.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut action.sa_mask);
                libc::sigaction(signal, &action, std::ptr::null_mut())
            };
            if result != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(Self {
            requested: Arc::new(AtomicBool::new(false)),
            on_signals: true,
        })
    }

    /// A stop only [`Stop::request`] sets: for a helper thread's own end, tests and benches.
    pub fn manual() -> Self {
        Self {
            requested: Arc::new(AtomicBool::new(false)),
            on_signals: false,
        }
    }

    /// Whether the stop was requested (by a signal or by [`Stop::request`]).
    pub fn requested(&self) -> bool {
        self.requested.load(Ordering::Relaxed)
            || (self.on_signals && SIGNALS.load(Ordering::Relaxed) > 0)
    }

    /// Requests the stop: every clone sees it.
    pub fn request(&self) {
        self.requested.store(true, Ordering::Relaxed);
    }

    /// SIGINT and SIGTERM received by the process so far.
    pub fn signals() -> u32 {
        SIGNALS.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_is_seen_by_every_clone_and_looking_does_not_consume_it() {
        let stop = Stop::manual();
        let other = stop.clone();
        assert!(!other.requested());
        stop.request();
        assert!(other.requested() && other.requested() && stop.requested());
        assert!(!Stop::manual().requested(), "a new stop is its own");
    }

    #[test]
    fn a_signal_stops_the_process_s_stop_and_not_a_manual_one() {
        let stop = Stop::from_signals().expect("the handler installs");
        let before = Stop::signals();
        // SAFETY: raising a signal whose handler was just installed; it only counts.
        assert_eq!(unsafe { libc::raise(libc::SIGTERM) }, 0);
        assert_eq!(Stop::signals(), before + 1);
        assert!(stop.requested() && stop.clone().requested());
        assert!(!Stop::manual().requested());
    }
}
