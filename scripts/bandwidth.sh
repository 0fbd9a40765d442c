#!/usr/bin/env bash
# Bytes per frame of view-dependent streaming (thesis §5.2.3, toward Fig 6.5b): builds the
# bunny and lion-takanawa archives with the release binaries, serves them on loopback and flies
# `cas-desktop probe` along an orbit and an approach at 1024×1024, one CSV per run
# (frame,bytes_in,nodes_in_cut,points_to_generate,update_ms), then prints the totals.
#
# Usage: scripts/bandwidth.sh [OUT_DIR]                  (default OUT_DIR: out/bandwidth)
# Env:   DATA       data folder (default ../shared/data)
#        SIZE       viewport (default 1024x1024)
#        FRAMES     frames per path (default 120)
#        BUDGET     per-update byte budget passed to the probe (default: none)
#        FPS        Views per second (default 25, under the server's default rate limit)
#        PORT       loopback TCP port (default 17979)
#        REBUILD=1  rebuild archives that already exist
#        NO_BUILD=1 skip `cargo build --release`
# Writes: OUT_DIR/MODEL-PATH.csv, OUT_DIR/MODEL-PATH.jsonl (probe output), OUT_DIR/summary.csv.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/out/bandwidth}"
data="${DATA:-$root/../shared/data}"
size="${SIZE:-1024x1024}"
frames="${FRAMES:-120}"
fps="${FPS:-25}"
port="${PORT:-17979}"
server="${CARGO_TARGET_DIR:-$root/target}/release/cas-server"
probe="${CARGO_TARGET_DIR:-$root/target}/release/cas-desktop"
mkdir -p "$out"

if [ "${NO_BUILD:-0}" != 1 ]; then
  cargo build --release -p cas-server -p cas-desktop
fi

input_of() {
  case "$1" in
    bunny) if [ -f "$root/data/bunny.obj" ]; then echo "$root/data/bunny.obj"; else echo "$data/meshes/bunny.obj"; fi ;;
    lion-takanawa) echo "$data/lidar/lion-takanawa.copc.laz" ;;
  esac
}
# Up axis of each model's camera paths: meshes are y-up, the scan is z-up.
axis_of() { case "$1" in lion-takanawa) echo ",axis=z" ;; *) echo "" ;; esac; }

archives=()
models=()
for model in bunny lion-takanawa; do
  input="$(input_of "$model")"
  [ -f "$input" ] || { echo "skip $model: $input missing" >&2; continue; }
  archive="$out/$model.cas"
  if [ ! -f "$archive" ] || [ "${REBUILD:-0}" = 1 ]; then
    echo "== build $model" >&2
    "$server" -q build "$input" -o "$archive" --no-point-map
  fi
  archives+=("$archive")
  models+=("$model")
done
[ "${#archives[@]}" -gt 0 ] || { echo "no models to stream" >&2; exit 1; }

if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
  echo "port $port is already in use; set PORT" >&2
  exit 1
fi
"$server" -q serve "${archives[@]}" --tcp "127.0.0.1:$port" --no-http &
server_pid=$!
trap 'kill "$server_pid" 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break
  sleep 0.1
done

budget_args=()
[ -n "${BUDGET:-}" ] && budget_args=(--budget "$BUDGET")
summary="$out/summary.csv"
echo "model,path,frames,startup_bytes,frame_bytes,mean_bytes_per_frame,max_bytes_per_frame,final_cut,max_cut,mean_points_to_generate,mean_update_ms,max_update_ms,frames_not_converged" > "$summary"
field() { grep -o "\"$1\":[^,}]*" | head -1 | sed 's/^[^:]*://; s/"//g'; }
for model in "${models[@]}"; do
  axis="$(axis_of "$model")"
  for spec in "orbit:2.5,$frames" "approach:6,1.2,$frames"; do
    name="$model-${spec%%:*}"
    echo "== $name ($spec$axis, $size)" >&2
    "$probe" probe --server "tcp://127.0.0.1:$port" --model "$model" --path "$spec$axis" \
      --size "$size" --fps "$fps" --csv "$out/$name.csv" "${budget_args[@]}" > "$out/$name.jsonl"
    line="$(grep '"summary":true' "$out/$name.jsonl")"
    # The path's own commas become semicolons in the CSV.
    printf '%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s\n' "$model" "${spec//,/;}${axis//,/;}" \
      "$(echo "$line" | field frames)" "$(echo "$line" | field startup_bytes_in)" \
      "$(echo "$line" | field frame_bytes_in)" "$(echo "$line" | field mean_bytes_per_frame)" \
      "$(echo "$line" | field max_bytes_per_frame)" "$(echo "$line" | field final_cut)" \
      "$(echo "$line" | field max_cut)" "$(echo "$line" | field mean_points_to_generate)" \
      "$(echo "$line" | field mean_update_ms)" "$(echo "$line" | field max_update_ms)" \
      "$(echo "$line" | field frames_not_converged)" >> "$summary"
  done
done
column -s, -t < "$summary" 2>/dev/null || cat "$summary"
