#!/usr/bin/env bash
# Runs the fuzz targets (fuzz/src) under libFuzzer on the pinned stable toolchain (cargo fuzz
# with --sanitizer none: no sanitizer is needed to find panics, aborts and runaway memory in
# safe Rust, and stable is what CI has).
#
#   bash scripts/fuzz.sh [--seconds N | --runs N | --smoke] [TARGET...]
#
# Default: every target for 60 s. --smoke (what CI runs): 10,000 inputs per target from a
# fixed seed, at most 30 s each, so a clean tree gives the same verdict every time.
# New inputs go to target/fuzz/corpus/TARGET (the committed seeds in fuzz/corpus are only
# read); a failing input is written to target/fuzz/artifacts/TARGET/ and the script exits
# non-zero. Copy such an input into fuzz/regressions/TARGET/ once it is fixed: the
# workspace tests replay every one.
set -euo pipefail
cd "$(dirname "$0")/.."

limit=(-max_total_time=60)
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) limit=(-max_total_time="$2"); shift 2 ;;
    --runs) limit=(-runs="$2"); shift 2 ;;
    --smoke) limit=(-runs=10000 -seed=1 -max_total_time=30); shift ;;
    -h|--help) sed -n 2,14p "$0"; exit 0 ;;
    -*) echo "unknown option $1" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(sed -n 's/^name = "\(.*\)"$/\1/p' fuzz/libfuzzer/Cargo.toml | grep -v '^cas-fuzz')
fi

command -v cargo-fuzz >/dev/null 2>&1 || cargo install --locked cargo-fuzz@0.13.2
dir=(--fuzz-dir fuzz/libfuzzer)
cargo fuzz build "${dir[@]}" -s none -O

failed=()
for t in "${targets[@]}"; do
  mkdir -p "target/fuzz/corpus/$t" "target/fuzz/artifacts/$t"
  echo "=== fuzz $t ${limit[*]}"
  # 2 GiB per process: an input that makes a decoder allocate past that is a finding.
  log="target/fuzz/$t.log"
  status=0
  cargo fuzz run "${dir[@]}" -s none -O "$t" "target/fuzz/corpus/$t" "fuzz/corpus/$t" -- \
    "${limit[@]}" -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 \
    -artifact_prefix="target/fuzz/artifacts/$t/" -print_final_stats=1 >"$log" 2>&1 || status=$?
  grep -E '^(stat::number_of_executed_units|stat::peak_rss_mb|==[0-9]+== ERROR|SUMMARY|thread .* panicked)|Test unit written' "$log" || true
  if [ "$status" -ne 0 ]; then
    tail -n 40 "$log" >&2
    failed+=("$t")
  fi
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz targets that failed: ${failed[*]} (inputs in target/fuzz/artifacts/)" >&2
  exit 1
fi
echo "fuzz: ${#targets[@]} targets ran clean"
