#!/usr/bin/env bash
# Builds the C ABI (release), writes paper-preset model files and the Rust
# forecaster's outputs for them, compiles the C example against the static
# and against the shared library with the system C compiler, and runs both
# on every model (Linux). Exits non-zero on any failure. Needs only cargo and
# a C compiler (cc or gcc, or $CC); honours CARGO_TARGET_DIR.
#
#   crates/dram-capi/run-c-example.sh
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cd "$root"

target="${CARGO_TARGET_DIR:-$root/target}"
case "$target" in /*) ;; *) target="$root/$target" ;; esac
lib="$target/release"
cc="${CC:-$(command -v cc || command -v gcc || echo cc)}"

work="$(mktemp -d "${TMPDIR:-/tmp}/dram-c-example.XXXXXX")"
trap 'rm -rf "$work"' EXIT

echo "== cargo build -p dram-capi --release"
cargo build -p dram-capi --release
echo "== writing models and expected outputs to $work"
cargo run -p dram-capi --release --quiet --example write_fixture -- "$work"

# The system libraries Rust's std needs on Linux, as printed by
# `cargo rustc -p dram-capi --release --lib --crate-type staticlib -- --print native-static-libs`
# (run that on another platform to get its list).
static_libs=(-lgcc_s -lutil -lrt -lpthread -lm -ldl)
cflags=(-std=c11 -O2 -Wall -Wextra -Wpedantic -Werror -I "$root/include")
src="$here/examples/c/stream.c"

echo "== $cc: static and shared builds of examples/c/stream.c"
"$cc" "${cflags[@]}" "$src" "$lib/libdram_capi.a" "${static_libs[@]}" -o "$work/stream-static"
"$cc" "${cflags[@]}" "$src" -L "$lib" -ldram_capi -Wl,-rpath,"$lib" -lm -o "$work/stream-shared"
# The header also compiles as C++ (Unreal), where a C++ compiler is installed.
if command -v "${CXX:-c++}" >/dev/null 2>&1; then
    echo '#include "dram.h"' | "${CXX:-c++}" -x c++ -std=c++11 -Wall -Wextra -Werror -I "$root/include" -fsyntax-only -
fi

for model in tcn lstm; do
    for build in static shared; do
        echo "== stream-$build dram_$model"
        # The shared build must load the library just built: its RUNPATH
        # yields to LD_LIBRARY_PATH, which `cargo run` (so `cargo xtask`)
        # points at target/*/deps, where an older libdram_capi.so may lie.
        LD_LIBRARY_PATH="$lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" \
            "$work/stream-$build" "$work/dram_$model.safetensors" "$work/dram_$model.fixture"
    done
done
echo "== C example: all runs passed"
