#!/usr/bin/env bash
# Everything the commands of the README need beyond the Rust toolchain:
# - Mesa's software Vulkan driver for the renderer (scripts/ensure-vulkan.sh);
# - pkg-config, fontconfig's headers and a font for the build and the plots
#   (scripts/ensure-build-deps.sh);
# - for the tests, Python 3 with pycocotools, numpy and pillow (the COCO export is
#   read back with the reference COCO API).
# Installs what is missing when it can (root with apt-get / pip), otherwise says how.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
"$here/ensure-vulkan.sh"
"$here/ensure-build-deps.sh"
[ "${1:-}" = "--run-only" ] && exit 0
if ! command -v python3 >/dev/null 2>&1 || ! python3 -m pip --version >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "harvest-twin: installing python3 and pip for the COCO round-trip test..." >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3 python3-pip >/dev/null
  else
    echo "harvest-twin's tests read the COCO export with pycocotools: install Python 3 and pip ('sudo apt-get install python3 python3-pip') and run the command again." >&2
    exit 1
  fi
fi
if ! python3 -c "import pycocotools, numpy, PIL" >/dev/null 2>&1; then
  echo "harvest-twin: installing pycocotools, numpy and pillow (pip) for the COCO round-trip test..." >&2
  python3 -m pip install -q pycocotools numpy pillow 2>/dev/null \
    || python3 -m pip install -q --break-system-packages pycocotools numpy pillow \
    || { echo "harvest-twin's tests need pycocotools, numpy and pillow: run 'python3 -m pip install pycocotools numpy pillow' and run the command again." >&2; exit 1; }
fi
