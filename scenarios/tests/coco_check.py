#!/usr/bin/env python3
"""Reads a harvest-twin COCO export back with pycocotools and checks it against its
sources: every instance mask decodes to exactly the pixels of its id in the id image,
bboxes and areas agree with the masks, every spear and weed visible in an id image is
annotated with its category (fern stubs, the other ids >= 32768, are not), and spear
keypoints are the ground-truth base and tip projected with the image's own intrinsics
and extrinsics.

Usage: coco_check.py DATASET_DIR [MIN_IMAGES]
Prints 'N passed, M failed' and the counts of images, masks and keypoints checked; exits
1 on a failure, or when fewer than MIN_IMAGES (default 1) images, or no spear mask, weed
mask or keypoint were checked.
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


def main(root, min_images):
    root = Path(root)
    coco = COCO(str(root / "coco" / "annotations.json"))
    spears, weeds = {}, {}
    for line in (root / "manifest.jsonl").read_text().splitlines():
        m = json.loads(line)
        spears[m["id"]] = {s["id"]: s for s in m["spears"]}
        weeds[m["id"]] = {w["id"] for w in m["weeds"]}
    passed = failed = 0
    counts = {"images": 0, "spear masks": 0, "weed masks": 0, "keypoints": 0}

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
        counts["images"] += 1
        name = img["file_name"]
        ids = np.array(Image.open(root / "coco" / name.replace("images/", "ids/")), dtype=np.int64)
        check(ids.shape == (img["height"], img["width"]), f"{name}: id image size")
        sample_spears, sample_weeds = spears[img["sample"]], weeds[img["sample"]]
        anns = coco.loadAnns(coco.getAnnIds(imgIds=img["id"]))
        for a in anns:
            inst = a["instance_id"]
            m = coco.annToMask(a).astype(bool)
            check(np.array_equal(m, ids == inst), f"{name} instance {inst}: mask differs from id image")
            check(int(m.sum()) == a["area"], f"{name} instance {inst}: area")
            rle = maskutils.encode(np.asfortranarray(m.astype(np.uint8)))
            bb = maskutils.toBbox(rle)
            check(np.allclose(bb, a["bbox"]), f"{name} instance {inst}: bbox {a['bbox']} vs {bb}")
            if inst in sample_spears:
                check(a["category_id"] == cats["asparagus_spear"], f"{name} spear {inst}: category {a['category_id']}")
                counts["spear masks"] += 1
            elif inst in sample_weeds:
                check(a["category_id"] == cats["weed"], f"{name} weed {inst}: category {a['category_id']}")
                counts["weed masks"] += 1
            else:
                check(False, f"{name} instance {inst}: neither a spear nor a weed of sample {img['sample']}")
            if a["category_id"] == cats["asparagus_spear"] and inst in sample_spears:
                s = sample_spears[inst]
                cam = img["camera"]
                for j, key in enumerate(["base_m", "tip_m"]):
                    u, v, vis = a["keypoints"][3 * j: 3 * j + 3]
                    if vis == 0:
                        continue
                    counts["keypoints"] += 1
                    pu, pv = project(cam["K"], cam["distortion"], cam["world_from_camera"], s[key])
                    check(abs(pu - u) < 0.5 and abs(pv - v) < 0.5, f"{name} spear {inst} {key}: ({u:.2f}, {v:.2f}) vs projected ({pu:.2f}, {pv:.2f})")
        # Every spear and weed in the id image has an annotation; nothing else has one.
        present = {int(i) for i in np.unique(ids) if i != 0}
        annotated = {a["instance_id"] for a in anns}
        wanted = present & (set(sample_spears) | sample_weeds)
        check(annotated == wanted, f"{name}: annotated {sorted(annotated)}, visible spears and weeds {sorted(wanted)}")
    print(f"{passed} passed, {failed} failed")
    print(", ".join(f"{v} {k}" for k, v in counts.items()))
    enough = counts["images"] >= min_images and all(counts[k] > 0 for k in ("spear masks", "weed masks", "keypoints"))
    if not enough:
        print(f"FAIL: too little checked (at least {min_images} images and one spear mask, weed mask and keypoint needed)")
    return 0 if failed == 0 and enough else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 1))
