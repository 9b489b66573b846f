#!/usr/bin/env bash
# The main job: the closed loop on the default scenario. The three cameras are rendered
# at 30 Hz as the harvester moves along the bed, the perception pipeline finds the
# harvest targets in the images, the delta robot cuts and throws them, and the harvest
# and the perception are scored against ground truth. Prints where report.html is.
# Usage: scripts/run-default.sh [SCENARIO] [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
scenario="${1:-scenarios/default.toml}"
out="${2:-out/default}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
scripts/ensure-vulkan.sh
scripts/ensure-build-deps.sh
cargo build --release -q -p scenarios
target/release/harvest-twin run "$scenario" --out "$out"
echo "open $out/report.html (report.json, events.jsonl, perception.json, plots and overlays/ beside it)"
