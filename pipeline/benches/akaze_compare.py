#!/usr/bin/env python3
"""Compares pipeline::akaze with OpenCV's AKAZE (same defaults) on a rendered image.

    pip install "opencv-python-headless<5"            # 4.x; the 5.x wheel lacks AKAZE_create
    cargo run --release -p scenarios -- render scenarios/default.toml --out /tmp/ak/r --frames 1
    cargo build --release -p pipeline --example akaze_dump
    python3 pipeline/benches/akaze_compare.py --bin $CARGO_TARGET_DIR/release/examples/akaze_dump \
        --image /tmp/ak/r/frames/000000/cam1.png

Per size (the grey image resized with INTER_AREA/INTER_LINEAR) and detector threshold, both
run on the same PNG (after CLAHE, as the calibration does, unless --clahe 0):
  keypoint counts; the fraction of OpenCV's keypoints with one of ours within 2 px (all
  keypoints, and the 200 strongest of each side, the calibration's budget); for keypoints
  at the same place (0.5 px) and octave, the mean Hamming distance between the two
  descriptors (486 bits, same bit order) and the median orientation difference;
  the median ms per image of each (both with their default threads, or --threads N).
"""
import argparse
import json
import math
import os
import subprocess
import sys
import time

import cv2
import numpy as np


def opencv_run(img, threshold, repeat):
    ak = cv2.AKAZE_create(threshold=threshold)
    kps, desc = ak.detectAndCompute(img, None)
    ms = []
    for _ in range(repeat):
        t = time.perf_counter()
        ak.detectAndCompute(img, None)
        ms.append((time.perf_counter() - t) * 1e3)
    return kps, desc, float(np.median(ms))


def ours_run(binary, path, threshold, repeat):
    out = subprocess.run([binary, path, "0", str(repeat), str(threshold)], check=True, capture_output=True, text=True).stdout
    d = json.loads(out)
    desc = np.array([np.frombuffer(bytes.fromhex(h), dtype=np.uint8) for h in d["descriptors_hex"]]).reshape(-1, 61)
    return d["keypoints"], desc, d["ms_median"]


def nearest(points, q):
    if len(points) == 0:
        return -1, math.inf
    d = np.hypot(points[:, 0] - q[0], points[:, 1] - q[1])
    j = int(d.argmin())
    return j, float(d[j])


def agreement(cv_pts, our_pts, radius):
    if len(cv_pts) == 0:
        return float("nan")
    return sum(1 for p in cv_pts if nearest(our_pts, p)[1] <= radius) / len(cv_pts)


def top(order_key, n):
    return sorted(range(len(order_key)), key=lambda i: -order_key[i])[:n]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True, help="the akaze_dump example binary")
    ap.add_argument("--image", default="/tmp/ak/r/frames/000000/cam1.png")
    ap.add_argument("--sizes", default="1024x768,2048x1536")
    ap.add_argument("--thresholds", default="0.001,0.0002")
    ap.add_argument("--clahe", type=float, default=2.0, help="CLAHE clip limit (8x8 tiles); 0 = none")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="threads for both (cv2.setNumThreads, RAYON_NUM_THREADS); 0: their defaults")
    ap.add_argument("--workdir", default="/tmp/akaze_compare")
    a = ap.parse_args()
    if a.threads > 0:
        cv2.setNumThreads(a.threads)
        os.environ["RAYON_NUM_THREADS"] = str(a.threads)
    os.makedirs(a.workdir, exist_ok=True)
    src = cv2.imread(a.image, cv2.IMREAD_GRAYSCALE)
    if src is None:
        sys.exit(f"cannot read {a.image}")
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads; image {a.image} ({src.shape[1]}x{src.shape[0]}); CLAHE clip {a.clahe}")
    hdr = f"{'size':>10} {'thresh':>7} {'n_cv':>6} {'n_ours':>6} {'cv<=2px':>8} {'top200':>7} {'same':>5} {'hamming':>8} {'d_angle':>8} {'ms_cv':>7} {'ms_ours':>7} {'ratio':>6}"
    print(hdr)
    for size in a.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        interp = cv2.INTER_AREA if w < src.shape[1] else cv2.INTER_LINEAR
        img = src if (w, h) == (src.shape[1], src.shape[0]) else cv2.resize(src, (w, h), interpolation=interp)
        if a.clahe > 0:
            img = cv2.createCLAHE(clipLimit=a.clahe, tileGridSize=(8, 8)).apply(img)
        path = os.path.join(a.workdir, f"input_{w}x{h}.png")
        cv2.imwrite(path, img)
        for th in (float(t) for t in a.thresholds.split(",")):
            ck, cd, cms = opencv_run(img, th, a.repeat)
            ok, od, oms = ours_run(a.bin, path, th, a.repeat)
            cv_pts = np.array([k.pt for k in ck]).reshape(-1, 2)
            our_pts = np.array([[k["x_px"], k["y_px"]] for k in ok]).reshape(-1, 2)
            frac = agreement(cv_pts, our_pts, 2.0)
            ct = top([k.response for k in ck], 200)
            ot = top([k["response"] for k in ok], 200)
            frac_top = agreement(cv_pts[ct], our_pts[ot], 2.0) if ct and ot else float("nan")
            ham, dang = [], []
            for i, k in enumerate(ck):
                j, d = nearest(our_pts, k.pt)
                if d <= 0.5 and ok[j]["octave"] == k.octave:
                    ham.append(int(np.unpackbits(np.bitwise_xor(cd[i], od[j])).sum()))
                    da = (math.degrees(ok[j]["angle_rad"]) - k.angle + 180.0) % 360.0 - 180.0
                    dang.append(abs(da))
            mham = float(np.mean(ham)) if ham else float("nan")
            mang = float(np.median(dang)) if dang else float("nan")
            print(
                f"{size:>10} {th:>7.4f} {len(ck):>6} {len(ok):>6} {frac:>8.3f} {frac_top:>7.3f} {len(ham):>5} {mham:>8.1f} {mang:>8.2f} "
                f"{cms:>7.1f} {oms:>7.1f} {oms / cms:>6.2f}"
            )


if __name__ == "__main__":
    main()
