#!/usr/bin/env bash
# Installs Mesa's software Vulkan driver (lavapipe) so that dcirnet runs, and its tests pass, on a
# machine with no GPU. On Debian 12 it takes Mesa 25 from bookworm-backports (its compute shaders
# run 3-7x faster than bookworm's Mesa 22); elsewhere it installs the distribution's packages.
# Idempotent; needs root (or sudo).
set -euo pipefail
icd() { ls /usr/share/vulkan/icd.d/lvp_icd*.json 2>/dev/null | head -n1; }
if [[ -n "$(icd)" && -z "${DCIRNET_REINSTALL_LAVAPIPE:-}" ]]; then
  echo "lavapipe already installed: $(icd)"
  exit 0
fi
SUDO=""
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "setup-lavapipe: run this as root (sudo is not installed)" >&2; exit 1; }
  SUDO=sudo
fi
if ! command -v apt-get >/dev/null; then
  echo "setup-lavapipe: no apt-get here; install your distribution's Mesa Vulkan drivers (lavapipe)" >&2
  exit 1
fi
suite=()
. /etc/os-release
if [[ "${VERSION_CODENAME:-}" == bookworm ]]; then
  list=/etc/apt/sources.list.d/bookworm-backports.sources
  if [[ ! -f $list ]] && ! grep -rqs bookworm-backports /etc/apt/sources.list /etc/apt/sources.list.d/; then
    # Reuse the mirror that the system's own Debian source names.
    mirror=$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)
    mirror=${mirror:-http://deb.debian.org/debian}
    printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' "$mirror" | $SUDO tee $list >/dev/null
  fi
  suite=(-t bookworm-backports)
fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${suite[@]}" mesa-vulkan-drivers libvulkan1 >/dev/null
[[ -n "$(icd)" ]] || { echo "setup-lavapipe: the lavapipe ICD did not appear" >&2; exit 1; }
echo "lavapipe installed: $(icd)"
