#!/usr/bin/env python3
"""The contact statistics of `pelletdem bench CASE --contacts N`, from LIGGGHTS' local dumps.

Reads two `dump local` files of `compute pair/gran/local force_normal force_tangential` and
`compute wall/gran/local force_normal force_tangential` (three columns each: the normal and the
tangential force vectors) and prints, per dump and as the mean over dumps, for pair and wall
contacts apart: the contacts, the mean of |Ft| / (mu_s |Fn|) capped at 1, the fraction at or
over the Coulomb limit (within the dumps' six digits), the fraction over it (LIGGGHTS adds the
tangential damping to a sticking spring after its Coulomb test, so a total may exceed mu_s |Fn|),
and the spheres' sum of |Fn| over their sum of |Ft| (a pair contact on both spheres), as dumped
and with each |Ft| capped at mu_s |Fn|.

Usage: liggghts_contacts.py PAIR_DUMP WALL_DUMP [--mu 0.4] [--after STEP] [--json]
"""
import argparse
import json
import math


def read_dump(path):
    """[(step, [(fn, ft), ...]), ...] of a LIGGGHTS dump local of six force columns."""
    out = []
    with open(path) as f:
        lines = f.read().split("\n")
    i = 0
    while i < len(lines):
        if not lines[i].startswith("ITEM: TIMESTEP"):
            i += 1
            continue
        step = int(lines[i + 1])
        n = int(lines[i + 3])
        start = i + 9  # TIMESTEP, step, NUMBER OF ENTRIES, n, BOX BOUNDS + 3 lines, ENTRIES
        rows = []
        for line in lines[start:start + n]:
            v = [float(x) for x in line.split()]
            rows.append((math.hypot(v[0], v[1], v[2]), math.hypot(v[3], v[4], v[5])))
        out.append((step, rows))
        i = start + n
    return out


class Tally:
    def __init__(self):
        self.contacts = 0
        self.mobilisation = 0.0
        self.at_limit = 0
        self.over_limit = 0

    def add(self, fn, ft, mu):
        if not fn > 0:
            return
        m = ft / (mu * fn)
        self.contacts += 1
        self.mobilisation += min(m, 1.0)
        if m >= 1 - 1e-4:
            self.at_limit += 1
        if m > 1 + 1e-3:
            self.over_limit += 1

    def merge(self, o):
        self.contacts += o.contacts
        self.mobilisation += o.mobilisation
        self.at_limit += o.at_limit
        self.over_limit += o.over_limit

    def fields(self, prefix, samples):
        c = max(self.contacts, 1)
        return {prefix + "_contacts_per_sample": round(self.contacts / samples, 1),
                prefix + "_mobilisation": round(self.mobilisation / c, 4),
                prefix + "_at_coulomb_limit": round(self.at_limit / c, 4),
                prefix + "_over_coulomb_limit": round(self.over_limit / c, 4)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("pair_dump")
    ap.add_argument("wall_dump")
    ap.add_argument("--mu", type=float, default=0.4, help="static friction of every pair (the bench cases': 0.4)")
    ap.add_argument("--after", type=int, default=-1, help="only the dumps of steps after this one (the segment's start)")
    ap.add_argument("--json", action="store_true", help="print only the mean, as JSON")
    a = ap.parse_args()
    pairs = [d for d in read_dump(a.pair_dump) if d[0] > a.after]
    walls = [d for d in read_dump(a.wall_dump) if d[0] > a.after]
    if not pairs or len(pairs) != len(walls):
        raise SystemExit(f"liggghts_contacts: {len(pairs)} pair dumps and {len(walls)} wall dumps: want the same, > 0")
    P, W = Tally(), Tally()
    fn_sum = ft_sum = ft_capped = 0.0
    for (step, pr), (_, wr) in zip(pairs, walls):
        p, w = Tally(), Tally()
        fn = ft = cap = 0.0
        for weight, rows, t in ((2, pr, p), (1, wr, w)):
            for n, f in rows:
                t.add(n, f, a.mu)
                fn += weight * n
                ft += weight * f
                cap += weight * min(f, a.mu * n)
        if not a.json:
            print(step, json.dumps({**p.fields("pair", 1), **w.fields("wall", 1), "fn_over_ft": round(fn / ft, 4)}))
        P.merge(p)
        W.merge(w)
        fn_sum, ft_sum, ft_capped = fn_sum + fn, ft_sum + ft, ft_capped + cap
    mean = {"samples": len(pairs), **P.fields("pair", len(pairs)), **W.fields("wall", len(pairs)),
            "fn_over_ft": round(fn_sum / ft_sum, 4), "fn_over_ft_capped": round(fn_sum / ft_capped, 4)}
    print(json.dumps(mean) if a.json else "mean: " + json.dumps(mean))


if __name__ == "__main__":
    main()
