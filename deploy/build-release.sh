# Sourced by launch.sh, scaling.sh and results.sh: go to the repository root and build the release
# binaries (only what changed; the first build, burn and Zenoh most of it, takes 15 to 40 minutes
# on 2 cores).
# `tool` names the calling script in messages.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

if ! command -v cargo >/dev/null 2>&1; then
  echo "$tool: cargo not found; install Rust from https://rustup.rs" >&2
  exit 1
fi
if [ ! -x "$root/target/release/supervisor" ]; then
  echo "$tool: building the release binaries first: actor, learner, replay-server, supervisor, experiments (15 to 40 minutes on 2 cores the first time, burn and Zenoh most of it; later starts rebuild only what changed)" >&2
fi
# cargo's own progress (crates compiled, the one compiling) shows on a terminal.
if ! cargo build --release --workspace --bins; then
  echo "$tool: the release build failed" >&2
  exit 1
fi
