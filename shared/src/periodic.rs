//! The clock of a periodic task in a poll loop (publish the stats every 100 ms, snapshot every
//! minute): due once its period has passed since it last ran.

use std::time::{Duration, Instant};

/// When a periodic task runs next.
#[derive(Debug, Clone)]
pub struct Every {
    period: Duration,
    last: Instant,
}

impl Every {
    /// A task of `period`, counted as run now.
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            last: Instant::now(),
        }
    }

    /// Whether the period has passed since the task last ran.
    pub fn passed(&self) -> bool {
        self.last.elapsed() >= self.period
    }

    /// The task ran now.
    pub fn restart(&mut self) {
        self.last = Instant::now();
    }

    /// Whether the task is due; if it is, it counts as run now.
    pub fn due(&mut self) -> bool {
        let due = self.passed();
        if due {
            self.restart();
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_task_is_due_once_per_period() {
        let mut every = Every::new(Duration::from_millis(30));
        assert!(!every.due(), "not at once");
        std::thread::sleep(Duration::from_millis(35));
        assert!(every.passed());
        assert!(every.due());
        assert!(!every.due(), "due counts it as run");
        let mut never = Every::new(Duration::MAX);
        assert!(!never.due());
        let mut always = Every::new(Duration::ZERO);
        assert!(always.due() && always.due());
    }
}
