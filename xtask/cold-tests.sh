#!/bin/bash
# The README's test command with an empty Mesa shader cache: the test phase of a cold CI run on a
# new machine (the build excluded: run `cargo test --release --workspace --no-run` first).
# usage: bash xtask/cold-tests.sh > cold-tests.log 2>&1
export VK_DRIVER_FILES=${VK_DRIVER_FILES:-$(ls /usr/share/vulkan/icd.d/lvp_icd*.json | head -n1)}
MESA_SHADER_CACHE_DIR=$(mktemp -d)
export MESA_SHADER_CACHE_DIR
cd "$(dirname "$0")/.." || exit 1
echo "commit $(git rev-parse --short HEAD) load $(cut -d' ' -f1-3 /proc/loadavg) cache $MESA_SHADER_CACHE_DIR"
s=$(date +%s)
cargo test --release --workspace -- --test-threads=1
echo "rc $? test phase $(($(date +%s) - s)) s"
