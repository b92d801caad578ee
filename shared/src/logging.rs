//! Logging set-up shared by every binary: `tracing` to stderr, filtered by `RUST_LOG`
//! (default `info`), each line tagged with the process's role.

use tracing_subscriber::prelude::*;
use tracing_subscriber::{EnvFilter, Layer, Registry};

/// A layer of the subscriber besides the log's (boxed: each binary adds its own).
pub type ExtraLayer = Box<dyn Layer<Registry> + Send + Sync>;

/// Installs the subscriber and quiets iceoryx2's own logger (it would print "No config file
/// was loaded" otherwise; its errors surface through our error types).
pub fn init(role: &str) {
    init_with(role, Vec::new());
}

/// As [`init`], with `extra` layers beside the log, each with its own filter (the log's
/// `RUST_LOG` filter does not apply to them).
pub fn init_with(role: &str, extra: Vec<ExtraLayer>) {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let log = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .with_filter(filter)
        .boxed();
    let mut layers = vec![log];
    layers.extend(extra);
    let _ = tracing_subscriber::registry().with(layers).try_init();
    tracing::debug!(role, "logging started");
}
