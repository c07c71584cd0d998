#!/usr/bin/env bash
# Runs the spinning pool's tests (tests/spec/pool.rs) under ThreadSanitizer: a
# throwaway crate holding only src/pool.rs (it depends on the standard
# library alone), built with the nightly toolchain's -Zsanitizer=thread and
# an instrumented standard library (-Zbuild-std). Needs
# `rustup toolchain install nightly` and `rustup component add rust-src
# --toolchain nightly`; Miri is not used (not installed here). Exits
# non-zero on a data race TSan reports.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
mkdir -p "$WORK/src" "$WORK/tests"
cat > "$WORK/Cargo.toml" <<TOML
[package]
name = "neuroretract"
version = "0.0.0"
edition = "2021"
[lib]
path = "src/lib.rs"
[workspace]
TOML
printf '#[path = "%s/src/pool.rs"]\npub mod pool;\n' "$ROOT" > "$WORK/src/lib.rs"
cp "$ROOT/tests/spec/pool.rs" "$WORK/tests/pool.rs"
cd "$WORK"
RUSTFLAGS="-Zsanitizer=thread" TSAN_OPTIONS="halt_on_error=1" \
  cargo +nightly test -Zbuild-std --target x86_64-unknown-linux-gnu --test pool -- --test-threads 1
