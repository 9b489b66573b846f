#!/usr/bin/env python3
"""Times OpenCV on the inputs `cargo bench --bench bench_stages` wrote and prints our
time / OpenCV's time per stage.

    pip install "opencv-python-headless<5"      # 5.x lacks AKAZE, needed later
    CARGO_TARGET_DIR=/work/target-pipeline cargo bench -p pipeline --bench bench_stages
    python3 pipeline/benches/opencv_compare.py --criterion /work/target-pipeline/criterion

Stages compared (same images, same sizes, one camera unless noted):
  cvtColor RGB2YCrCb (full image)        vs ycbcr_full_image
  cvtColor + LUT + transform (full image) vs probability_map_crop (the pixels the ROI warp samples)
  warpPerspective onto the 1000x600 ROI  vs warp_map_roi (precomputed map) and warp_imageproc_roi
  threshold + morphologyEx CLOSE line    vs threshold_close
  connectedComponentsWithStats           vs blobs (labels + moments + TLS lines)
  calcOpticalFlowPyrLK (+ pyramid)       vs flow_lk
OpenCV runs with its default threads (cv2.setNumThreads) unless --threads is given.
"""
import argparse
import json
import os
import sys
import time

import cv2
import numpy as np


def timeit(fn, repeat=30, warmup=3):
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    ts.sort()
    return 1e3 * ts[len(ts) // 2]


def criterion_ms(root, group, bench):
    path = os.path.join(root, group, bench, "new", "estimates.json")
    try:
        with open(path) as f:
            est = json.load(f)
    except OSError:
        return None
    return est["median"]["point_estimate"] / 1e6


def line_kernel(length, angle):
    k = np.zeros((length, length), np.uint8)
    c = (length - 1) / 2.0
    steps = length * 4
    for s in range(steps + 1):
        t = -c + s * (2 * c) / max(steps, 1)
        x, y = round(c + t * np.cos(angle)), round(c + t * np.sin(angle))
        if 0 <= x < length and 0 <= y < length:
            k[y, x] = 1
    return k


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--inputs", default=os.environ.get("PIPELINE_BENCH_DIR", "/tmp/pipeline-bench"))
    ap.add_argument("--criterion", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "criterion"))
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    print(f"OpenCV {cv2.__version__}, threads {cv2.getNumThreads()}")
    for res in ["2048x1536", "1024x768"]:
        d = os.path.join(args.inputs, res)
        if not os.path.isdir(d):
            print(f"{res}: no inputs in {d} (run the cargo bench first)", file=sys.stderr)
            continue
        meta = json.load(open(os.path.join(d, "meta.json")))
        rgb = cv2.cvtColor(cv2.imread(os.path.join(d, "cam1.png")), cv2.COLOR_BGR2RGB)
        prob = cv2.imread(os.path.join(d, "prob_cam1.png"), cv2.IMREAD_GRAYSCALE)
        binary = cv2.imread(os.path.join(d, "binary_cam1.png"), cv2.IMREAD_GRAYSCALE)
        closed = cv2.imread(os.path.join(d, "closed_cam1.png"), cv2.IMREAD_GRAYSCALE)
        prev = cv2.imread(os.path.join(d, "flow_prev.png"), cv2.IMREAD_GRAYSCALE)
        nxt = cv2.imread(os.path.join(d, "flow_next.png"), cv2.IMREAD_GRAYSCALE)
        H = np.array(meta["image_from_cell"], np.float64)
        gw, gh = meta["grid"]
        kernel = line_kernel(meta["closing_length_px"], meta["toe_angle_rad"])
        fw, fh = meta["flow_grid"]
        cols, rows = meta["flow_points"]
        m = 12.0
        pts = np.array([[m + (fw - 2 * m) * (c + 0.5) / cols, m + (fh - 2 * m) * (r + 0.5) / rows]
                        for r in range(rows) for c in range(cols)], np.float32).reshape(-1, 1, 2)
        gamma_lut = np.array([round(255.0 * (v / 255.0) ** (1 / 1.5)) for v in range(256)], np.uint8)
        # A 1x4 affine colour transform (axis weights and offset), saturated to u8 like ours.
        axis = np.array([[0.2 * 4, -0.7 * 4, 0.6 * 4, -100.0]], np.float32)

        def probability():
            ycc = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)
            g = cv2.LUT(ycc, gamma_lut)
            return cv2.transform(g, axis)

        ocv = {
            "ycbcr_full_image": timeit(lambda: cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)),
            "probability_map_crop": timeit(probability, repeat=10),
            "warp_map_roi": timeit(lambda: cv2.warpPerspective(prob, H, (gw, gh), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)),
            "threshold_close": timeit(lambda: cv2.morphologyEx(cv2.threshold(binary, 127, 255, cv2.THRESH_BINARY)[1], cv2.MORPH_CLOSE, kernel)),
            "blobs": timeit(lambda: cv2.connectedComponentsWithStats(closed, connectivity=8)),
            "flow_lk": timeit(lambda: cv2.calcOpticalFlowPyrLK(prev, nxt, pts, None, winSize=(21, 21), maxLevel=meta["pyramid_levels"])),
        }
        print(f"\n{res}: stage                  ours ms   OpenCV ms   ours/OpenCV")
        for k, v in ocv.items():
            ours = criterion_ms(args.criterion, res, k)
            ratio = f"{ours / v:8.2f}" if ours else "     n/a"
            ours_s = f"{ours:9.3f}" if ours else "      n/a"
            print(f"  {k:24s} {ours_s}   {v:9.3f}   {ratio}")
        for k in ["warp_imageproc_roi", "probability_fit", "hypotheses_3cam", "timestep_3cam"]:
            ours = criterion_ms(args.criterion, res, k)
            if ours:
                print(f"  {k:24s} {ours:9.3f}   (no OpenCV counterpart)")
    print("\nprobability_map_crop: OpenCV maps the whole image, ours only the crop the ROI covers;"
          "\nwarp_map_roi: ours gathers a precomputed map, OpenCV recomputes the homography per pixel.")


if __name__ == "__main__":
    main()
