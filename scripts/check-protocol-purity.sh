#!/usr/bin/env bash
# cas-protocol is the contract between server and clients: it must not pull in any runtime,
# GPU, UI or HTTP crate (GUIDE §1). Fails when its dependency tree names one.
set -euo pipefail
cd "$(dirname "$0")/.."
tree=$(cargo tree -p cas-protocol --edges normal,build --prefix none --locked)
bad=$(printf '%s\n' "$tree" | awk '{print $1}' | grep -E '^(tokio|wgpu|egui|eframe|winit|axum|hyper|tungstenite|tokio-tungstenite)$' | sort -u || true)
if [ -n "$bad" ]; then
  echo "cas-protocol depends on forbidden crates:" $bad
  exit 1
fi
echo "cas-protocol is pure ($(printf '%s\n' "$tree" | sort -u | wc -l) crates)"
