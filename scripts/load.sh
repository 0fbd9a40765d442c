#!/usr/bin/env bash
# Loopback load test of the streaming server (issue "streaming server", Benchmarks): serves
# lion-takanawa with the release binary and runs `cas-bench load`: CLIENTS concurrent probe
# sessions (default 200), each orbiting the model at FPS Views per second, for DURATION seconds. Prints
# one JSON line: p50/p99 update latency as the clients see it and as the server's /metrics
# histogram does, updates/s, bytes/s, server CPU cores (from /proc), RSS, and how many of the
# slow updates came in shared stalls (all sessions late at once) and what a pause meter (a
# thread waking every millisecond) saw of the machine's own stalls. Every timed update goes to
# OUT_DIR/load-MODEL-latencies.csv. Loopback only; clients and duration are bounded by the tool.
#
# Usage: scripts/load.sh [OUT_DIR]                       (default OUT_DIR: out/bandwidth, shared
#                                                        with scripts/bandwidth.sh for the archive)
# Env:   DATA, CLIENTS (200), DURATION (seconds, 20), FPS (10), SIZE (1024x1024), PATH_SPEC
#        (orbit:2.5,120,axis=z), PORT (17980; PORT+1 serves /metrics and /ws), MODEL
#        (lion-takanawa, autzen-full or bunny), TRANSPORT (tcp, or ws for WebSocket sessions),
#        NO_BUILD=1 to skip `cargo build --release`, SERVER_CPUS / TOOL_CPUS (taskset CPU lists,
#        e.g. 0 and 1) to keep the server and the probe sessions off each other's cores.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/out/bandwidth}"
data="${DATA:-$root/../shared/data}"
model="${MODEL:-lion-takanawa}"
port="${PORT:-17980}"
server="${CARGO_TARGET_DIR:-$root/target}/release/cas-server"
tool="${CARGO_TARGET_DIR:-$root/target}/release/cas-bench"
mkdir -p "$out"

if [ "${NO_BUILD:-0}" != 1 ]; then
  cargo build --release -p cas-server -p cas-bench
fi
archive="$out/$model.cas"
if [ ! -f "$archive" ]; then
  case "$model" in
    lion-takanawa) input="$data/lidar/lion-takanawa.copc.laz" ;;
    autzen-full) input="$data/lidar/autzen-full.laz" ;;
    bunny) input="$data/meshes/bunny.obj" ;;
    *) echo "unknown model $model" >&2; exit 1 ;;
  esac
  "$server" -q build "$input" -o "$archive" --no-point-map
fi

http_port=$((port + 1))
for p in "$port" "$http_port"; do
  if (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
    echo "port $p is already in use; set PORT" >&2
    exit 1
  fi
done
# taskset execs the command, so $! stays the server's pid (its CPU time is read from /proc).
server_pin=() tool_pin=()
[ -n "${SERVER_CPUS:-}" ] && server_pin=(taskset -c "$SERVER_CPUS")
[ -n "${TOOL_CPUS:-}" ] && tool_pin=(taskset -c "$TOOL_CPUS")
"${server_pin[@]}" "$server" -q serve "$archive" --tcp "127.0.0.1:$port" \
  --http "127.0.0.1:$http_port" --max-clients 1000 --handshakes-per-ip 1000 --sessions-per-ip 1000 &
server_pid=$!
trap 'kill "$server_pid" 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break
  sleep 0.1
done

case "${TRANSPORT:-tcp}" in
  tcp) url="tcp://127.0.0.1:$port" ;;
  ws) url="ws://127.0.0.1:$http_port/ws" ;;
  *) echo "TRANSPORT must be tcp or ws" >&2; exit 1 ;;
esac
"${tool_pin[@]}" "$tool" load --server "$url" --model "$model" \
  --path "${PATH_SPEC:-orbit:2.5,120,axis=z}" --size "${SIZE:-1024x1024}" \
  --clients "${CLIENTS:-200}" --seconds "${DURATION:-20}" --fps "${FPS:-10}" \
  --server-pid "$server_pid" --metrics "http://127.0.0.1:$http_port/metrics" \
  --latencies "$out/load-$model-latencies.csv" --pause-meter | tee "$out/load-$model.json"
