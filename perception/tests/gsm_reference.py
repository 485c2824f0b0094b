#!/usr/bin/env python3
"""Independent reference of the GSM decision rule (thesis section 4.2.1) with scipy.

Written from the rule's description, not from drape's Rust code, to check `drape perception
gsm-eval`. For each garment of an embeddings file (the thesis authors' format: columns
no,x,y,shape_labels,video_labels; 60-row runs are videos; videos whose label climbs 1..10 are one
garment), fit per shape a `scipy.stats.gaussian_kde` (Scott's bandwidth, full covariance) to the
other garments' points scaled x10; a shape's region is where its density is at least the 5th
percentile of the density at its own training points. Along each of the garment's videos the
decision point is the running mean; it votes for the region holding it (nearest class mean if
several, none if none); from frame 20 on, a shape with >= 80% of the votes over all frames so far
is the answer. Rows with an empty cell are dropped.

Usage: gsm_reference.py FILE.csv  -> prints one JSON object like gsm-eval's.
"""

import csv
import json
import sys

import numpy as np
from scipy.stats import gaussian_kde

SHAPES = ["jeans", "shirt", "sweater", "towel", "tshirt"]
SCALE, PERCENTILE, MIN_FRAMES, SHARE = 10.0, 5.0, 20, 0.8


def read(path):
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            cells = [r.get(k, "").strip() for k in ("x", "y", "shape_labels", "video_labels")]
            if any(c == "" for c in cells):
                continue
            rows.append((float(cells[0]), float(cells[1]), int(float(cells[2])), int(float(cells[3]))))
    # Group: video = run of equal (shape, video label); garment = run of videos of one shape
    # whose label keeps increasing.
    garments = []
    prev = None
    for x, y, s, v in rows:
        if prev is None or s != prev[0] or v < prev[1]:
            garments.append({"shape": s - 1, "videos": [[(x, y)]]})
        elif v != prev[1]:
            garments[-1]["videos"].append([(x, y)])
        else:
            garments[-1]["videos"][-1].append((x, y))
        prev = (s, v)
    return garments


def fit(train):
    regions = []
    for pts in train:
        data = np.asarray(pts).T * SCALE  # (2, n)
        kde = gaussian_kde(data)  # Scott's rule is scipy's default
        level = np.percentile(kde(data), PERCENTILE)
        regions.append((kde, level, data.mean(axis=1)))
    return regions


def decision_points(video):
    pts = np.asarray(video) * SCALE
    return np.cumsum(pts, axis=0) / np.arange(1, len(pts) + 1)[:, None]


def decide(regions, means, inside):
    """`inside[t, c]`: whether class c's region holds decision point t."""
    dist = np.stack([np.hypot(*(means - m).T) for _, _, m in regions], axis=1)
    votes = np.zeros(len(regions), dtype=int)
    for t in range(len(means)):
        if inside[t].any():
            d = np.where(inside[t], dist[t], np.inf)
            votes[int(np.argmin(d))] += 1
        n = t + 1
        if n >= MIN_FRAMES and votes.max() / n >= SHARE:
            return int(np.argmax(votes)), n
    return None, len(means)


def main(path):
    garments = read(path)
    results = []
    for i, g in enumerate(garments):
        train = [[] for _ in SHAPES]
        for j, o in enumerate(garments):
            if j != i:
                for v in o["videos"]:
                    train[o["shape"]].extend(v)
        regions = fit(train)
        # One density evaluation per class over all of this garment's decision points (fast).
        means = [decision_points(v) for v in g["videos"]]
        stacked = np.concatenate(means)
        inside = np.stack([kde(stacked.T) >= level for kde, level, _ in regions], axis=1)
        start = 0
        for m in means:
            results.append((g["shape"],) + decide(regions, m, inside[start:start + len(m)]))
            start += len(m)
    videos = len(results)
    correct = sum(1 for s, p, _ in results if p == s)
    decided = [n for _, p, n in results if p is not None]
    per_shape = {}
    for k, name in enumerate(SHAPES):
        of = [(s, p) for s, p, _ in results if s == k]
        if of:
            per_shape[name] = 100.0 * sum(1 for s, p in of if p == s) / len(of)
    print(json.dumps({
        "accuracy": 100.0 * correct / videos,
        "per_shape": per_shape,
        "mean_frames_to_decision": (sum(decided) / len(decided)) if decided else None,
        "unknown": videos - len(decided),
        "videos": videos,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
