#!/usr/bin/env bash
# Builds the browser client into client-web/dist/: cas-web for wasm32 with the size-tuned
# `wasm-release` profile, the JS glue from wasm-bindgen (`--target web`, no bundler), wasm-opt
# -Oz when asked for, and index.html. Prints the wasm size raw and gzipped.
# Installs what it needs when missing, the same way for CI, scripts/demo.sh and a developer:
# the wasm32-unknown-unknown target and wasm-bindgen-cli of exactly the wasm-bindgen version
# in Cargo.lock.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
profile="${CAS_WEB_PROFILE:-wasm-release}"
out="client-web/dist"

rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown ||
  rustup target add wasm32-unknown-unknown
want="$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)"
have="$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" || true
if [ "$have" != "$want" ]; then
  # The JS glue must come from the same version as the crate, or the page fails to load.
  echo "installing wasm-bindgen-cli $want (found: ${have:-none})"
  cargo install wasm-bindgen-cli --version "$want"
fi

# SIMD128 (every current browser has it) turns egui's glyph rasteriser (vello_cpu over
# fearless_simd) from ~2 MB of scalar emulation into wasm vector code.
export CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUSTFLAGS="${CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUSTFLAGS:--C target-feature=+simd128}"
nice -n 19 cargo build --locked -p cas-web --target wasm32-unknown-unknown --profile "$profile"
dir="$profile"
[ "$profile" = dev ] && dir=debug
# Cargo honours CARGO_TARGET_DIR; so must we.
wasm="${CARGO_TARGET_DIR:-target}/wasm32-unknown-unknown/$dir/cas_web.wasm"

rm -rf "$out"
mkdir -p "$out"
wasm-bindgen --target web --no-typescript --out-dir "$out" "$wasm"
# binaryen's wasm-opt shrinks the file ~10 % more, but version 108 (Debian 12) breaks
# wasm-bindgen's externref table ("WebAssembly.Table.set(): Argument 1 is invalid"), so it
# runs only when asked for (CAS_WEB_WASM_OPT=1) with a newer binaryen.
if [ "${CAS_WEB_WASM_OPT:-0}" = 1 ] && command -v wasm-opt >/dev/null; then
  wasm-opt -Oz --enable-bulk-memory --enable-nontrapping-float-to-int --enable-sign-ext \
    --enable-mutable-globals --enable-reference-types --enable-multivalue \
    -o "$out/cas_web_bg.opt.wasm" "$out/cas_web_bg.wasm"
  mv "$out/cas_web_bg.opt.wasm" "$out/cas_web_bg.wasm"
  echo "wasm-opt -Oz applied ($(wasm-opt --version))"
fi
cp client-web/index.html client-web/main.js "$out/"

raw=$(stat -c %s "$out/cas_web_bg.wasm")
gz=$(gzip -9 -c "$out/cas_web_bg.wasm" | wc -c)
echo "dist: $out  wasm ${raw} B raw, ${gz} B gzip -9 (profile $profile)"
