#!/bin/bash
# Binaries side by side: cold README main job (empty Mesa cache), then warm bench on that cache.
# usage: bash xtask/side-by-side.sh NAME=BINARY... (e.g. old=/tmp/dcirnet-old new=target/release/dcirnet)
# Each binary runs the README main job with its own empty MESA_SHADER_CACHE_DIR, then
# `dcirnet bench --size 240 320 --runs 5` on the cache that run filled; the EXR outputs are compared.
set -u
export VK_DRIVER_FILES=${VK_DRIVER_FILES:-$(ls /usr/share/vulkan/icd.d/lvp_icd*.json | head -n1)}
cd "$(dirname "$0")/.."
names=()
for arg in "$@"; do
  run=${arg%%=*}; bin=${arg#*=}; names+=($run)
  cache=$(mktemp -d)
  out=/tmp/side-$run; rm -rf $out; mkdir -p $out
  echo "$run load: $(cut -d' ' -f1-3 /proc/loadavg)"
  s=$(date +%s.%N)
  MESA_SHADER_CACHE_DIR=$cache $bin complete --rgb assets/sample/rgb.png --depth assets/sample/depth.png \
    --intrinsics assets/sample/intrinsics.json \
    -o $out/out.exr --preview $out/out.png --ply $out/out.ply > $out/cold.log 2>&1
  rc=$?
  e=$(date +%s.%N)
  echo "$run cold: $(echo "$e - $s" | bc) s (rc $rc)"
  MESA_SHADER_CACHE_DIR=$cache $bin bench --size 240 320 --runs 5 2>&1 | grep -A2 "warm frame" | sed "s/^/$run /"
done
for r in "${names[@]:1}"; do
  cmp /tmp/side-${names[0]}/out.exr /tmp/side-$r/out.exr && echo "EXR ${names[0]} = $r"
done
