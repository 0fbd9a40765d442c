#!/usr/bin/env bash
# wasm32 build of the web client crate (the browser bundle is built by client-web/build.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --locked -p cas-web --target wasm32-unknown-unknown
