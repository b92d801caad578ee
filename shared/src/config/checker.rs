//! The checks of values that parse but cannot work, by key: each section checks its own
//! fields under keys relative to it, and the checker carries the prefix.

/// Collects the first failed check; keys are relative to the section being checked.
#[derive(Debug, Default)]
pub struct Checker {
    prefix: String,
    first: Option<(String, String)>,
}

impl Checker {
    /// Runs `check` on the section `name` below the current one (`scenario`, then `hallway`).
    pub fn section(&mut self, name: &str, check: impl FnOnce(&mut Checker)) {
        let inner = self.key(name);
        let outer = std::mem::replace(&mut self.prefix, inner);
        check(self);
        self.prefix = outer;
    }

    /// The dotted key of `name` in the current section.
    fn key(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.prefix)
        }
    }

    /// Records `message` against `name` unless `ok` (or an earlier check failed).
    pub fn require(&mut self, name: &str, ok: bool, message: &str) {
        if !ok && self.first.is_none() {
            self.first = Some((self.key(name), message.to_string()));
        }
    }

    /// `value` must be finite and above zero.
    pub fn positive(&mut self, name: &str, value: f64) {
        self.require(
            name,
            value > 0.0 && value.is_finite(),
            &format!("must be a positive number (got {value})"),
        );
    }

    /// `value` must be finite and not below zero.
    pub fn non_negative(&mut self, name: &str, value: f64) {
        self.require(
            name,
            value >= 0.0 && value.is_finite(),
            &format!("must be zero or positive (got {value})"),
        );
    }

    /// `value` must be a count of at least one.
    pub fn at_least_one(&mut self, name: &str, value: u64) {
        self.require(name, value >= 1, "must be at least 1");
    }

    /// `value` must lie in [0, 1].
    pub fn unit(&mut self, name: &str, value: f64) {
        self.require(name, (0.0..=1.0).contains(&value), "must be in [0, 1]");
    }

    /// The first failure: its dotted key and message.
    pub fn finish(self) -> Result<(), (String, String)> {
        self.first.map_or(Ok(()), Err)
    }
}
