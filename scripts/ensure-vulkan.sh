#!/usr/bin/env bash
# Makes sure a Vulkan driver is present for the off-screen renderer: Mesa's software
# rasteriser (lavapipe) from Debian/Ubuntu's mesa-vulkan-drivers. Installs it when
# missing and we are root with apt-get; otherwise says in one sentence how.
set -euo pipefail
. "$(dirname "$0")/apt-ensure.sh"
have_driver() {
  ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 && { ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1'; }
}
apt_ensure have_driver "a Vulkan driver (Mesa's software rasteriser)" mesa-vulkan-drivers libvulkan1
