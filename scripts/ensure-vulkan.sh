#!/usr/bin/env bash
# Makes sure a Vulkan driver is present for the off-screen renderer: Mesa's software
# rasteriser (lavapipe) from Debian/Ubuntu's mesa-vulkan-drivers. Installs it when
# missing and we are root with apt-get; otherwise says in one sentence how.
set -euo pipefail
have_driver() {
  ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 && { ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'; }
}
if have_driver; then
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "harvest-twin: installing Mesa's software Vulkan driver (mesa-vulkan-drivers)..." >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >/dev/null
  apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
  have_driver && exit 0
fi
echo "harvest-twin needs a Vulkan driver: install Mesa's software one with 'sudo apt-get install mesa-vulkan-drivers' and run the command again." >&2
exit 1
