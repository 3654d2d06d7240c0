#!/usr/bin/env python3
"""Make the mAP fixture of tests/detector.rs and its pycocotools reference.

Writes tests/ref/map_fixture/annotations.json (COCO ground truth),
dets.json (COCO results) and pycocotools_ref.json (COCOeval bbox stats[0]
= mAP@0.5:0.95, stats[1] = mAP@0.5). Synthetic, seeded: 3 categories with
ground truth, one category with detections only, jittered true positives,
duplicates, false positives and misses, distinct scores.

    python3 -m venv /tmp/refvenv && /tmp/refvenv/bin/pip install pycocotools numpy
    /tmp/refvenv/bin/python tests/ref/make_map_ref.py
"""
import json, os, random
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "map_fixture")
os.makedirs(here, exist_ok=True)
rng = random.Random(8)
images, anns, dets = [], [], []
cats = [{"id": i, "name": f"c{i}"} for i in (1, 2, 3, 7)]
aid = 1
used_scores = set()
def score():
    while True:
        s = round(rng.uniform(0.05, 0.99), 6)
        if s not in used_scores:
            used_scores.add(s)
            return s
for im in range(1, 13):
    W, H = 640, 480
    images.append({"id": im, "file_name": f"img{im:02}.jpg", "width": W, "height": H})
    for _ in range(rng.randint(1, 6)):
        c = rng.choice((1, 2, 3))
        w, h = rng.uniform(20, 200), rng.uniform(20, 200)
        x, y = rng.uniform(0, W - w), rng.uniform(0, H - h)
        anns.append({"id": aid, "image_id": im, "category_id": c, "bbox": [x, y, w, h],
                     "area": w * h, "iscrowd": 0})
        aid += 1
        r = rng.random()
        if r < 0.8:  # detected, with jitter
            j = rng.uniform(0.0, 0.25)
            dx, dy = rng.uniform(-j, j) * w, rng.uniform(-j, j) * h
            dw, dh = w * (1 + rng.uniform(-j, j)), h * (1 + rng.uniform(-j, j))
            dets.append({"image_id": im, "category_id": c, "bbox": [x + dx, y + dy, dw, dh], "score": score()})
            if rng.random() < 0.2:  # duplicate
                dets.append({"image_id": im, "category_id": c, "bbox": [x + dy, y + dx, w, h], "score": score()})
    for _ in range(rng.randint(0, 3)):  # false positives, some of a class without ground truth
        c = rng.choice((1, 2, 3, 7))
        w, h = rng.uniform(20, 150), rng.uniform(20, 150)
        dets.append({"image_id": im, "category_id": c,
                     "bbox": [rng.uniform(0, W - w), rng.uniform(0, H - h), w, h], "score": score()})
gt = {"images": images, "annotations": anns, "categories": cats}
json.dump(gt, open(os.path.join(here, "annotations.json"), "w"), indent=1)
json.dump(dets, open(os.path.join(here, "dets.json"), "w"), indent=1)
coco = COCO(os.path.join(here, "annotations.json"))
res = coco.loadRes(os.path.join(here, "dets.json"))
ev = COCOeval(coco, res, "bbox")
ev.evaluate(); ev.accumulate(); ev.summarize()
from importlib.metadata import version
json.dump({"pycocotools": version("pycocotools"),
           "map50_95": ev.stats[0], "map50": ev.stats[1],
           "ground_truth": len(anns), "detections": len(dets)},
          open(os.path.join(here, "pycocotools_ref.json"), "w"), indent=1)
