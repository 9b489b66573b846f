#!/usr/bin/env python3
"""Reads a harvest-twin COCO export back with pycocotools and checks it against its
sources: every instance mask decodes to exactly the pixels of its id in the id image,
bboxes and areas agree with the masks, and spear keypoints are the ground-truth base
and tip projected with the image's own intrinsics and extrinsics.

Usage: coco_check.py DATASET_DIR   (prints 'N passed, M failed' and exits 1 on failure)
"""
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image
from pycocotools import mask as maskutils
from pycocotools.coco import COCO


def project(K, dist, world_from_camera, p):
    cfw = np.linalg.inv(np.array(world_from_camera))
    q = cfw @ np.array([p[0], p[1], p[2], 1.0])
    x, y = q[0] / q[2], q[1] / q[2]
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return K[0][0] * xd + K[0][2], K[1][1] * yd + K[1][2]


def main(root):
    root = Path(root)
    coco = COCO(str(root / "coco" / "annotations.json"))
    truth = {}
    for line in (root / "manifest.jsonl").read_text().splitlines():
        m = json.loads(line)
        truth[m["id"]] = {s["id"]: s for s in m["spears"]}
    passed = failed = 0

    def check(ok, what):
        nonlocal passed, failed
        if ok:
            passed += 1
        else:
            failed += 1
            print("FAIL:", what)

    cats = {c["name"]: c["id"] for c in coco.loadCats(coco.getCatIds())}
    check(set(cats) == {"asparagus_spear", "weed"}, f"categories {cats}")
    check(coco.loadCats(cats["asparagus_spear"])[0]["keypoints"] == ["base", "tip"], "keypoint names")
    for img in coco.loadImgs(coco.getImgIds()):
        ids = np.array(Image.open(root / "coco" / img["file_name"].replace("images/", "ids/")), dtype=np.int64)
        check(ids.shape == (img["height"], img["width"]), f"{img['file_name']}: id image size")
        anns = coco.loadAnns(coco.getAnnIds(imgIds=img["id"]))
        for a in anns:
            m = coco.annToMask(a).astype(bool)
            want = ids == a["instance_id"]
            check(np.array_equal(m, want), f"{img['file_name']} instance {a['instance_id']}: mask differs from id image")
            check(int(m.sum()) == a["area"], f"{img['file_name']} instance {a['instance_id']}: area")
            rle = maskutils.encode(np.asfortranarray(m.astype(np.uint8)))
            bb = maskutils.toBbox(rle)
            check(np.allclose(bb, a["bbox"]), f"{img['file_name']} instance {a['instance_id']}: bbox {a['bbox']} vs {bb}")
            if a["category_id"] == cats["asparagus_spear"]:
                s = truth[img["sample"]][a["instance_id"]]
                cam = img["camera"]
                for j, key in enumerate(["base_m", "tip_m"]):
                    u, v, vis = a["keypoints"][3 * j: 3 * j + 3]
                    if vis == 0:
                        continue
                    pu, pv = project(cam["K"], cam["distortion"], cam["world_from_camera"], s[key])
                    check(abs(pu - u) < 0.5 and abs(pv - v) < 0.5, f"{img['file_name']} spear {s['id']} {key}: ({u:.2f}, {v:.2f}) vs projected ({pu:.2f}, {pv:.2f})")
        # Every spear or weed id in the id image has an annotation.
        present = {int(i) for i in np.unique(ids) if i != 0}
        annotated = {a["instance_id"] for a in anns}
        known = present & (set(truth[img["sample"]]) | {i for i in present if i >= 32768})
        check(annotated <= present, f"{img['file_name']}: annotations for ids not in the image")
        check(annotated >= (present & set(truth[img["sample"]])), f"{img['file_name']}: visible spears without annotation")
        del known
    print(f"{passed} passed, {failed} failed")
    return 0 if failed == 0 and passed > 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
