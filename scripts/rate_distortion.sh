#!/usr/bin/env bash
# Rate–distortion of statistical point archives (thesis §6.2.3): builds each model once (wall
# time and peak memory from /usr/bin/time -v), then evaluates it at a sweep of cut levels.
#
# Usage: scripts/rate_distortion.sh [OUT_DIR]          (default OUT_DIR: out/rd)
# Env:   CAS_SERVER  binary (default target/release/cas-server; build it with
#                    `cargo build --release -p cas-server`)
#        DATA        data folder (default ../shared/data)
#        MODELS      space-separated subset of: bunny lion autzen-trim autzen (default: bunny lion autzen)
#        REBUILD=1   rebuild archives that already exist
#        BUILD_ARGS  extra arguments for `build` (e.g. "--no-beta")
#        BPV         bit budgets of the greedy cuts (default 0.5,1,1.67,2.5,3.33,5; empty: none)
# Writes: OUT_DIR/rd.csv (one row per model and level), OUT_DIR/builds.csv, OUT_DIR/*.cas,
#         and OUT_DIR/rd.png when python3 has matplotlib.
set -euo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/out/rd}"
bin="${CAS_SERVER:-${CARGO_TARGET_DIR:-$root/target}/release/cas-server}"
data="${DATA:-$root/../shared/data}"
models="${MODELS:-bunny lion autzen}"
mkdir -p "$out"

[ -x "$bin" ] || { echo "no binary at $bin: cargo build --release -p cas-server" >&2; exit 1; }

input_of() {
  case "$1" in
    bunny) echo "$data/meshes/bunny.obj" ;;
    lion) echo "$data/lidar/lion-takanawa.copc.laz" ;;
    autzen-trim) echo "$data/lidar/autzen-trim.laz" ;;
    autzen) echo "$data/lidar/autzen-full.laz" ;;
    *) echo "unknown model $1" >&2; return 1 ;;
  esac
}

# Pulls one number out of `inspect --json` output.
json_field() { grep -o "\"$1\": *[0-9.eE+-]*" | head -1 | sed 's/.*: *//'; }

rd_csv="$out/rd.csv"
builds_csv="$out/builds.csv"
echo "model,level,nodes_in_cut,generated_points,rms,psnr_db,rms_plane,psnr_plane_db,rms_reverse,psnr_reverse_db,bits_per_vertex,codebook_bytes,peak,matching,selection" > "$rd_csv"
[ -f "$builds_csv" ] || echo "model,input_points,nodes,max_depth,apr,sigma_apr,archive_bytes,bits_per_input_point,build_wall_s,build_peak_rss_mb" > "$builds_csv"

for model in $models; do
  input="$(input_of "$model")"
  [ -f "$input" ] || { echo "skip $model: $input missing" >&2; continue; }
  archive="$out/$model.cas"
  if [ ! -f "$archive" ] || [ "${REBUILD:-0}" = 1 ]; then
    echo "== build $model" >&2
    # shellcheck disable=SC2086
    /usr/bin/time -v "$bin" -q build "$input" -o "$archive" ${BUILD_ARGS:-} 2> "$out/$model.build.time"
    wall="$(grep 'Elapsed (wall clock)' "$out/$model.build.time" | sed 's/.*: //' \
      | awk -F: '{ s = 0; for (i = 1; i <= NF; i++) s = s * 60 + $i; print s }')"
    rss_kb="$(grep 'Maximum resident set size' "$out/$model.build.time" | sed 's/.*: //')"
    info="$("$bin" inspect "$archive" --json)"
    printf '%s,%s,%s,%s,%s,%s,%s,%s,%s,%s\n' "$model" \
      "$(echo "$info" | json_field input_points)" "$(echo "$info" | json_field nodes)" \
      "$(echo "$info" | json_field max_depth)" "$(echo "$info" | json_field apr)" \
      "$(echo "$info" | json_field sigma_apr)" "$(echo "$info" | json_field archive_bytes)" \
      "$(echo "$info" | json_field bits_per_input_point)" "$wall" "$((rss_kb / 1024))" >> "$builds_csv"
  fi
  depth="$("$bin" inspect "$archive" --json | json_field max_depth)"
  # Every second level over the last 16, then the leaves.
  levels=""
  for ((l = (depth > 18 ? depth - 16 : 2); l < depth; l += 2)); do levels="$levels$l,"; done
  levels="${levels}leaves"
  echo "== eval $model at $levels" >&2
  "$bin" -q eval "$archive" --against "$input" --levels "$levels" --csv | tail -n +2 \
    | sed "s/^/$model,/" >> "$rd_csv"
  # Greedy bit-budget cuts (largest points × σ_p³² split first) at the same kind of rates.
  if [ -n "${BPV:-0.5,1,1.67,2.5,3.33,5}" ]; then
    echo "== eval $model greedy at ${BPV:-0.5,1,1.67,2.5,3.33,5} bpv" >&2
    "$bin" -q eval "$archive" --against "$input" --bpv "${BPV:-0.5,1,1.67,2.5,3.33,5}" --csv \
      | tail -n +2 | sed "s/^/$model,/" >> "$rd_csv"
  fi
done

echo "wrote $rd_csv and $builds_csv" >&2
if python3 -c 'import matplotlib' 2>/dev/null; then
  python3 - "$rd_csv" "$out/rd.png" <<'EOF'
import csv, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
rows = list(csv.DictReader(open(sys.argv[1])))
fig, ax = plt.subplots(figsize=(7, 4.5))
for model in dict.fromkeys(r["model"] for r in rows):
    for sel in dict.fromkeys(r["selection"] for r in rows):
        rs = [r for r in rows if r["model"] == model and r["selection"] == sel]
        if not rs:
            continue
        x = [float(r["bits_per_vertex"]) for r in rs]
        keys = [("psnr_db", "-o")] if sel != "level" else [
            ("psnr_db", "-o"), ("psnr_plane_db", "--s"), ("psnr_reverse_db", ":^")]
        for key, style in keys:
            ax.plot(x, [float(r[key]) for r in rs], style, label=f"{model} {sel} {key}")
ax.set_xlabel("bits per vertex (node records of the cut)")
ax.set_ylabel("PSNR (dB)")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=120)
EOF
  echo "wrote $out/rd.png" >&2
else
  echo "python3 has no matplotlib: no plot" >&2
fi
