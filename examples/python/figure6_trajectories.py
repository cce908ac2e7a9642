#!/usr/bin/env python3
"""A picture like the paper's Figure 6: trajectories of pellets in the tumbling can, drawn from a
run's particle snapshots (scenario.snapshot_interval), seen along the can's rotation axis (y).

  pelletdem run --local --file can-with-snapshots.json --out can.h5
  python3 examples/python/figure6_trajectories.py can.h5 --out figure6.png [--pellets 6]

Each pellet's centre (the mean of its spheres) is followed through the snapshots and drawn as a
line coloured by the pellet's compressive force; the can's outline (its walls in the last
snapshot, cut at y = 0) is drawn in grey. Needs python3-h5py and python3-matplotlib.
"""
import argparse

import h5py
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", help="a run file (.h5) with /snapshots")
    ap.add_argument("--out", default="figure6.png")
    ap.add_argument("--pellets", type=int, default=6, help="pellets to follow (spread over the ids)")
    args = ap.parse_args()
    with h5py.File(args.run, "r") as f:
        if "snapshots" not in f:
            raise SystemExit("%s has no snapshots (run it with snapshotInterval)" % args.run)
        groups = [f["snapshots"][k] for k in sorted(f["snapshots"].keys())]
        times = np.array([g.attrs["time"] for g in groups])
        ids = np.unique(groups[0]["pellet_id"][:])
        follow = ids[np.linspace(0, len(ids) - 1, min(args.pellets, len(ids))).astype(int)]
        tracks = {p: [] for p in follow}
        for g in groups:
            pos, pid, force = g["position"][:], g["pellet_id"][:], g["compressive_force"][:]
            for p in follow:
                sel = pid == p
                if sel.any():
                    tracks[p].append((pos[sel].mean(axis=0), force[sel][0]))
        last = groups[-1]
        verts, tris = last["wall_vertices"][:], last["wall_triangles"][:]
        model = f.attrs.get("pellet_model", "")
    fig, ax = plt.subplots(figsize=(6, 6))
    # the can's outline: triangle edges whose two ends lie near the y = 0 plane's faces seen edge-on
    segs = []
    for t in tris:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            segs.append([verts[a][[0, 2]], verts[b][[0, 2]]])
    ax.add_collection(LineCollection(segs, colors="0.75", linewidths=0.8))
    # the colour scale ends at the 95th percentile: rare impact spikes would wash it out
    allf = [fr for tr in tracks.values() for _, fr in tr]
    fmax = float(np.percentile(allf, 95)) if allf else 1.0
    fmax = fmax if fmax > 0 else 1.0
    cmap = plt.get_cmap("viridis")
    for p, tr in tracks.items():
        if len(tr) < 2:
            continue
        xz = np.array([c[[0, 2]] for c, _ in tr])
        fr = np.array([fv for _, fv in tr])
        lines = LineCollection(np.stack([xz[:-1], xz[1:]], axis=1), colors=cmap(np.clip(fr[:-1] / fmax, 0, 1)), linewidths=1.5)
        ax.add_collection(lines)
        ax.plot(xz[0, 0], xz[0, 1], "o", color="k", markersize=3)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, fmax))
    fig.colorbar(sm, ax=ax, label="compressive force of the pellet [N] (95th pct. cap)", shrink=0.8)
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title("%s pellets, t %.2f-%.2f s, %d snapshots" % (model, times[0], times[-1], len(times)), fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=130)
    print("wrote %s: %d pellets followed over %d snapshots" % (args.out, len(tracks), len(times)))


if __name__ == "__main__":
    main()
