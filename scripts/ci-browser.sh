#!/usr/bin/env bash
# Prepares the browser tests (tests/tests/browser_client.rs): the system Chromium (apt, when
# missing; never a downloaded browser), node and playwright-core (`npm ci` in tests/browser),
# wasm-bindgen-cli of exactly the wasm-bindgen version in Cargo.lock (installed only when
# missing), then builds the web client into client-web/dist. Idempotent. Afterwards
#   CAS_BROWSER_REQUIRED=1 cargo test -p cas-tests --test browser_client
# runs the browser tests and fails, instead of skipping, if anything is still missing.
set -euo pipefail
cd "$(dirname "$0")/.."

command -v chromium >/dev/null || bash scripts/ci-deps.sh chromium
command -v node >/dev/null && command -v npm >/dev/null || bash scripts/ci-deps.sh nodejs npm
(cd tests/browser && npm ci --no-audit --no-fund --loglevel=error)

rustup target add wasm32-unknown-unknown >/dev/null
want="$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)"
have="$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" || true
if [ "$have" != "$want" ]; then
  echo "installing wasm-bindgen-cli $want (found: ${have:-none})"
  cargo install wasm-bindgen-cli --version "$want"
fi

bash client-web/build.sh
