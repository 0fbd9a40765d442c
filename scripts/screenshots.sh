#!/usr/bin/env bash
# Regenerates README's pictures of the two front ends streaming the bundled bunny from a local
# server: the desktop viewer's whole window under Xvfb (docs/screenshots/desktop-viewer.png)
# and the browser page in the system's headless Chromium (docs/screenshots/browser-page.png).
# Installs what it needs the way CI does; builds the release binaries and the browser client.
#   bash scripts/screenshots.sh
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/ci-deps.sh xvfb xauth imagemagick mesa-vulkan-drivers chromium
command -v node >/dev/null && command -v npm >/dev/null || bash scripts/ci-deps.sh nodejs npm
(cd tests/browser && npm ci --no-audit --no-fund --loglevel=error)
bash client-web/build.sh
cargo build --release --locked -p cas-server -p cas-desktop
bin="${CARGO_TARGET_DIR:-target}/release"

work="$(mktemp -d)"
pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

"$bin/cas-server" build data/bunny.obj -o "$work/bunny.cas"
tcp=127.0.0.1:17878
http=127.0.0.1:18080
"$bin/cas-server" serve "$work/bunny.cas" --tcp "$tcp" --http "$http" --static client-web/dist \
  >"$work/server.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do
  (exec 3<>"/dev/tcp/${http%:*}/${http#*:}") 2>/dev/null && break
  sleep 0.2
done

mkdir -p docs/screenshots
display=:47
Xvfb "$display" -screen 0 1280x800x24 -nolisten tcp >/dev/null 2>&1 &
pids+=($!)
sleep 2
DISPLAY="$display" "$bin/cas-desktop" view --server "tcp://$tcp" --model bunny --exit-after-s 20 \
  >"$work/viewer.log" 2>&1 &
viewer=$!
pids+=("$viewer")
sleep 15
import -display "$display" -window root docs/screenshots/desktop-viewer.png
wait "$viewer"

node tests/browser/run.mjs --url "http://$http/?model=bunny" --gpu webgpu --timeout-s 240 \
  --page-screenshot docs/screenshots/browser-page.png >"$work/browser.log"
echo "wrote docs/screenshots/desktop-viewer.png and docs/screenshots/browser-page.png"
