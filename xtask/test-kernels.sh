#!/bin/bash
# Rewrites tests/golden/test-kernels.txt: the pipelines (kernel variant and binding signature)
# that the README's test command builds, which `tests/adapter.rs` compiles ahead on every core.
# Run it after adding tests or kernels: a kernel missing from the list only makes a cold test
# phase slower, but a listed one that no op builds any more (a changed variant or interface)
# fails tests/adapter.rs. So the suite runs here without that check, which runs on the new list.
# usage: bash xtask/test-kernels.sh
export VK_DRIVER_FILES=${VK_DRIVER_FILES:-$(ls /usr/share/vulkan/icd.d/lvp_icd*.json | head -n1)}
cd "$(dirname "$0")/.." || exit 1
log=$(mktemp)
check=every_listed_kernel_is_a_variant_of_the_ops
DCIRNET_PIPELINE_LOG=$log cargo test --release --workspace -- --test-threads=1 --skip $check || exit 1
{
    echo "# The pipelines the test suite builds, one per line: variant, tab, binding signature."
    echo "# Made by bash xtask/test-kernels.sh; tests/adapter.rs compiles these first."
    sort -u "$log"
} > tests/golden/test-kernels.txt
rm -f "$log"
cargo test --release --test adapter -- --exact $check || exit 1
echo "tests/golden/test-kernels.txt: $(grep -vc '^#' tests/golden/test-kernels.txt) pipelines"
