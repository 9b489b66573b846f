#!/usr/bin/env bash
# The main job on the default scenario: render the three cameras over the bed, run the
# perception on the rendered frames, and run the robot over the bed; prints where the
# reports are. Usage: scripts/run-default.sh [SCENARIO] [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
scenario="${1:-scenarios/default.toml}"
out="${2:-out/default}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
scripts/ensure-vulkan.sh
cargo build --release -q -p scenarios
bin=target/release/harvest-twin
"$bin" render "$scenario" --out "$out/render"
"$bin" perceive --images "$out/render/frames" --calib "$out/render/calibration.toml" --out "$out/perception"
"$bin" run "$scenario" --perception oracle --out "$out/harvest"
echo
echo "images, ground truth, calibration: $out/render/"
echo "perception (harvest targets, overlays): $out/perception/tracks.json, $out/perception/overlays/"
echo "harvest with ground-truth targets: $out/harvest/report.json, $out/harvest/success_along_bed.svg"
