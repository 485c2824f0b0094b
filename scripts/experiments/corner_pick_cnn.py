#!/usr/bin/env python3
"""Can the corner pick be learned? A measurement beside drape, not part of it (docs/flattening.md,
"Which runs a check could save, and a learned corner pick").

Reads the corner-pick clouds of `drape sim survey --clouds` (each `step-NNN.json` whose feature is
`corner`, with the simulator's ground truth), keeps those where the holding gripper is on a corner,
turns each into a 32 x 32 image of the search region at 2 cm (the camera-facing point's depth, a
mask, two coordinate channels), trains a small fully convolutional network to score each pixel for
"within 5 cm of a corner next to the held one" on the garments whose seed is not a multiple of 5,
and counts on the others how often its best pixel is such a corner, against the library's rule
(the record's `picked` point) and the ceiling (such a corner among the pixels at all).

    PY=~/.cache/drape/venv-torch-2.15.0/bin/python   # scripts/setup.d/torch.sh installs it
    $PY scripts/experiments/corner_pick_cnn.py TRACES_DIR [--seeds 3] [--epochs 30] [--no-flip]
"""
import argparse
import glob
import json
import os

import numpy as np
import torch
import torch.nn as nn

NEAR = 0.05  # a pick within 5 cm of a corner counts (as runtime/examples/feature_reach.rs)
RES = 0.02  # metres per pixel
N = 32  # pixels per side: 64 cm, the search region and a margin


def corners_of(truth):
    """The mesh vertex at each corner of the flat garment, in the order (0,0), (w,0), (w,h), (0,h):
    neighbours in that cycle share an edge."""
    w, h = truth["flat_size"]
    flat = np.array(truth["flat"])
    verts = np.array(truth["vertices"])
    return np.array([verts[np.argmin(((flat - np.array(k)) ** 2).sum(1))] for k in [[0, 0], [w, 0], [w, h], [0, h]]])


def record(path):
    c = json.load(open(path))
    if c["feature"] != "corner" or c.get("truth") is None or c.get("holder") is None:
        return None
    corners = corners_of(c["truth"])
    d = np.linalg.norm(corners - np.array(c["holder"]), axis=1)
    held = int(np.argmin(d))
    if d[held] >= NEAR:
        return None
    nxt = corners[[(held + 1) % 4, (held + 3) % 4]]
    pts = np.array(c["garment"])
    designed, search = np.array(c["designed"]), np.array(c["search"])
    pts = pts[np.all(np.abs(pts - designed) <= search, axis=1)]
    y0, z0 = designed[1] - N * RES / 2, designed[2] - N * RES / 2
    iy = np.floor((pts[:, 1] - y0) / RES).astype(int)
    iz = np.floor((pts[:, 2] - z0) / RES).astype(int)
    ok = (iy >= 0) & (iy < N) & (iz >= 0) & (iz < N)
    pts, iy, iz = pts[ok], iy[ok], iz[ok]
    depth = np.full((N, N), -1.0)
    point = np.zeros((N, N, 3))
    # The camera looks along -x: the point with the largest x in a pixel faces it.
    for j in np.argsort(pts[:, 0]):
        depth[N - 1 - iz[j], iy[j]] = pts[j, 0]
        point[N - 1 - iz[j], iy[j]] = pts[j]
    mask = (depth > -0.5).astype(np.float32)
    x = np.stack([np.where(mask > 0, (depth - designed[0]) / 0.25, 0.0).astype(np.float32), mask])
    dist = np.min(np.linalg.norm(point[:, :, None, :] - nxt[None, None], axis=3), axis=2)
    label = ((dist < NEAR) & (mask > 0)).astype(np.float32)
    library_hit = bool(np.min(np.linalg.norm(nxt - np.array(c["picked"]), axis=1)) < NEAR)
    run = os.path.basename(os.path.dirname(path))  # towel-6-random40127-s3501.clouds
    seed = int(run.split("random")[1].split("-")[0])
    return dict(x=x, label=label, point=point, nxt=nxt, library_hit=library_hit, ceiling=bool(label.sum() > 0), seed=seed)


class Net(nn.Module):
    def __init__(self, coords, c=16):
        super().__init__()
        layers, cin = [], 4
        for dilation, cout in [(1, c), (1, c), (2, 2 * c), (4, 2 * c), (8, 2 * c), (1, 2 * c)]:
            layers += [nn.Conv2d(cin, cout, 3, padding=dilation, dilation=dilation), nn.BatchNorm2d(cout), nn.ReLU()]
            cin = cout
        layers += [nn.Dropout2d(0.1), nn.Conv2d(cin, 1, 1)]
        self.f = nn.Sequential(*layers)
        self.coords = coords

    def forward(self, x):
        return self.f(torch.cat([x, self.coords.expand(x.shape[0], -1, -1, -1)], 1))[:, 0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("traces")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--no-flip", action="store_true", help="do not mirror images in training")
    a = ap.parse_args()
    torch.set_num_threads(1)
    recs = [r for f in sorted(glob.glob(a.traces + "/**/step-*.json", recursive=True)) if (r := record(f))]
    X = torch.tensor(np.array([r["x"] for r in recs]))
    Y = torch.tensor(np.array([r["label"] for r in recs]))
    test = np.array([r["seed"] % 5 == 0 for r in recs])
    tr, te = np.where(~test)[0], np.where(test)[0]
    lib = sum(recs[i]["library_hit"] for i in te)
    ceiling = sum(recs[i]["ceiling"] for i in te)
    print(f"{len(recs)} corner picks with the holder on a corner: {len(tr)} to train, {len(te)} to test")
    print(f"test: the library's rule hit {lib}, a corner next to the held one faced the camera in {ceiling}")
    yy, xx = torch.meshgrid(torch.linspace(-1, 1, N), torch.linspace(-1, 1, N), indexing="ij")
    coords = torch.stack([yy, xx])[None]

    def hits(scores):
        n = 0
        for k, i in enumerate(te):
            s = scores[k].clone()
            s[X[i, 1] == 0] = -1e9
            p = recs[i]["point"].reshape(-1, 3)[int(torch.argmax(s))]
            n += int(np.min(np.linalg.norm(recs[i]["nxt"] - p, axis=1)) < NEAR)
        return n

    total = None
    for seed in range(a.seeds):
        torch.manual_seed(seed)
        np.random.seed(seed)
        net = Net(coords)
        opt = torch.optim.Adam(net.parameters(), lr=2e-3, weight_decay=1e-4)
        pos = Y[tr].sum()
        bce = nn.BCEWithLogitsLoss(reduction="none", pos_weight=(X[tr, 1].sum() - pos) / pos)
        for _ in range(a.epochs):
            perm = np.random.permutation(tr)
            for b in range(0, len(perm), 16):
                i = perm[b : b + 16]
                x, y = X[i].clone(), Y[i].clone()
                if not a.no_flip and np.random.rand() < 0.5:
                    x, y = torch.flip(x, [3]), torch.flip(y, [2])
                m = x[:, 1]
                loss = (bce(net(x), y) * m).sum() / m.sum()
                opt.zero_grad()
                loss.backward()
                opt.step()
        net.eval()
        with torch.no_grad():
            out = torch.sigmoid(net(X[te]))
        total = out if total is None else total + out
        print(f"training seed {seed}: {hits(out)} of {len(te)} test picks hit; the seeds so far averaged: {hits(total)}")


if __name__ == "__main__":
    main()
