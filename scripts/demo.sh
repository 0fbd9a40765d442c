#!/usr/bin/env bash
# One command for a fresh Debian machine: installs what is missing (Rust, the wasm32 target,
# wasm-bindgen-cli), builds the browser client and the release binaries, turns the bundled
# Stanford Bunny (data/bunny.obj) into an archive and serves it with the browser client. Open
# the printed address in a browser, or run the desktop viewer against the TCP address.
#   bash scripts/demo.sh            # serve bunny on 127.0.0.1:7878 (TCP) and :8080 (HTTP/WebSocket)
#   MODEL=path/to/scan.laz bash scripts/demo.sh
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq curl build-essential; fi
  curl --proto '=https' --tlsv1.2 -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal
  # shellcheck disable=SC1091
  . "$HOME/.cargo/env"
fi

model_in=${MODEL:-data/bunny.obj}
name=$(basename "${model_in%.*}")
name=${name%.copc}
mkdir -p out
archive="out/${name}.cas"

# The browser client, rebuilt when its sources changed (cargo decides), so the page always
# speaks the server's protocol version.
bash client-web/build.sh
cargo build --release --locked -p cas-server -p cas-desktop
bin="${CARGO_TARGET_DIR:-target}/release"
if [ ! -f "$archive" ] || [ "$model_in" -nt "$archive" ]; then
  "$bin/cas-server" build "$model_in" -o "$archive"
fi
# A mesh also gives differential points (served beside it as NAME-dp).
archives=("$archive")
case "$model_in" in
  *.obj | *.ply | *.off)
    dp_archive="out/${name}-dp.cas"
    if [ ! -f "$dp_archive" ] || [ "$model_in" -nt "$dp_archive" ]; then
      "$bin/cas-server" build --kind differential "$model_in" -o "$dp_archive"
    fi
    archives+=("$dp_archive")
    ;;
esac
echo
echo "Serving ${archives[*]} — browser: http://127.0.0.1:8080/?model=${name}   TCP: tcp://127.0.0.1:7878"
echo "Desktop viewer: $bin/cas-desktop view --server tcp://127.0.0.1:7878 --model ${name}"
echo "Headless probe: $bin/cas-desktop probe --server tcp://127.0.0.1:7878 --model ${name} --path orbit:3,36 --size 1024x1024"
[ ${#archives[@]} -gt 1 ] && echo "Differential points: http://127.0.0.1:8080/?model=${name}-dp"
exec "$bin/cas-server" serve "${archives[@]}" --tcp 127.0.0.1:7878 --http 127.0.0.1:8080 --static client-web/dist
