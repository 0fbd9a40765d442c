#!/usr/bin/env bash
# Prepares the browser tests (tests/tests/browser_client.rs): the system Chromium (apt, when
# missing; never a downloaded browser), node and playwright-core (`npm ci` in tests/browser),
# then builds the web client into client-web/dist with client-web/build.sh (which installs the
# wasm32 target and wasm-bindgen-cli when missing, as scripts/demo.sh does). Idempotent. Afterwards
#   CAS_BROWSER_REQUIRED=1 cargo test -p cas-tests --test browser_client
# runs the browser tests and fails, instead of skipping, if anything is still missing.
set -euo pipefail
cd "$(dirname "$0")/.."

command -v chromium >/dev/null || bash scripts/ci-deps.sh chromium
command -v node >/dev/null && command -v npm >/dev/null || bash scripts/ci-deps.sh nodejs npm
(cd tests/browser && npm ci --no-audit --no-fund --loglevel=error)

bash client-web/build.sh
