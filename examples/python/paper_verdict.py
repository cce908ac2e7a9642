#!/usr/bin/env python3
"""The paper's findings, one row each, against a comparison table.

    pelletdem compare --json > table.json        (or: pelletdem table --format json)
    python3 examples/python/paper_verdict.py table.json [--format md|json]

For every finding of the paper (PHYSICS.md section 8) it prints our number under each force
statistic the table carries (domain: every pellet, the paper's; region; touching) and whether the
finding is reproduced. The tolerances are stated in each row's rule.
"""
import argparse
import json
import sys

STATS = [("domain", "domain_mean_normal_force"), ("region", "mean_normal_force"),
         ("touching", "touching_mean_normal_force")]


def g(x):
    return "%.3g" % x


def findings(rows):
    cans = {r["pellet_model"]: r for r in rows if r["scenario"] == "tumbling_can"}
    chutes = {r["chute_type"]: r for r in rows if r["scenario"] == "chute"}
    can = cans.get("simple")
    out = []

    def add(finding, paper, rule, ours, reproduced):
        out.append({"finding": finding, "paper": paper, "rule": rule, "ours": ours, "reproduced": reproduced})

    for name, key in STATS:
        if can and can[key] > 0 and chutes:
            ratios = {c: r[key] / can[key] for c, r in sorted(chutes.items())}
            inside = [10 <= v <= 20 for v in ratios.values()]
            add("chutes 10-20x the tumbling can (%s)" % name, "10-20x", "every chute's ratio in [10, 20]",
                ", ".join("%s %sx" % (c, g(v)) for c, v in ratios.items()),
                "yes" if all(inside) else ("partly" if any(inside) else "no"))
        others = [chutes[c][key] for c in ("sloped", "hood", "hood_spoon") if c in chutes]
        if "rockbox" in chutes and others and sum(others) > 0:
            x = chutes["rockbox"][key] / (sum(others) / len(others))
            add("rockbox about twice the others (%s)" % name, "~2x", "in [1.6, 2.5] x the mean of sloped, hood, hood_spoon",
                g(x) + "x", "yes" if 1.6 <= x <= 2.5 else "no")
        if "tralix" in chutes and len(chutes) > 1:
            order = sorted(chutes, key=lambda c: chutes[c][key])
            add("Tralix the lowest (%s)" % name, "lowest", "the lowest of the chutes",
                " < ".join("%s %s" % (c, g(chutes[c][key])) for c in order), "yes" if order[0] == "tralix" else "no")
        three = [chutes[c][key] for c in ("hood", "hood_spoon", "sloped") if c in chutes]
        if len(three) == 3 and min(three) > 0:
            spread = max(three) / min(three)
            add("hood, hood & spoon and sloped nearly identical (%s)" % name, "almost identical",
                "max / min <= 1.25", "max / min " + g(spread), "yes" if spread <= 1.25 else "no")
    for label, group, lo, hi in (("tumbling can", {"can " + m: r for m, r in cans.items()}, 6, 7),
                                 ("chutes", chutes, 7, 8)):
        ways = (("sum of |Ft|, region", lambda r: 1 / r["tangential_to_normal"] if r["tangential_to_normal"] > 0 else None),
                ("sum of |Ft|, domain", lambda r: r["domain_mean_normal_force"] / r["domain_mean_tangential_force"]
                 if r.get("domain_mean_tangential_force") else None),
                ("|vector sum of Ft|, domain", lambda r: 1 / r["tangential_to_normal_vector"]
                 if r.get("tangential_to_normal_vector") else None))
        for way, f in ways:
            v = [x for x in (f(r) for r in group.values()) if x]
            if v:
                add("Ft %d-%dx below Fn in the %s (%s)" % (lo, hi, label, way), "%d-%dx" % (lo, hi),
                    "every Fn/Ft in [%g, %g]" % (lo - 0.5, hi + 0.5), "%s-%sx" % (g(min(v)), g(max(v))),
                    "yes" if all(lo - 0.5 <= x <= hi + 0.5 for x in v) else "no")
    key = "domain_mean_normal_force"
    for family, models, adv in (("rigid", ["simple", "advanced", "distribution", "sphere_equivalent"], "advanced"),
                                ("bonded", ["simple_bonded", "advanced_bonded", "distribution_bonded"], "advanced_bonded")):
        present = [m for m in models if m in cans]
        if len(present) > 1:
            order = sorted(present, key=lambda m: -cans[m][key])
            add("advanced shape at the high end (%s can models)" % family, "highest", "the advanced model the highest",
                " > ".join("%s %s" % (m, g(cans[m][key])) for m in order), "yes" if order[0] == adv else "no")
    cells, ok = [], []
    for rigid, bonded in (("simple", "simple_bonded"), ("advanced", "advanced_bonded"), ("distribution", "distribution_bonded")):
        if rigid in cans and bonded in cans and cans[rigid][key] > 0:
            x = cans[bonded][key] / cans[rigid][key]
            cells.append("%s %sx" % (bonded, g(x)))
            ok.append(1.0 < x <= 1.15)
    if cells:
        add("bonded slightly above rigid (tumbling can)", "slightly higher", "bonded / rigid in (1, 1.15]",
            ", ".join(cells), "yes" if all(ok) else ("partly" if any(ok) else "no"))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("table", help="JSON of pelletdem compare --json or table --format json")
    p.add_argument("--format", choices=["md", "json"], default="md")
    a = p.parse_args()
    with open(a.table) as f:
        rows = json.load(f)["rows"]
    out = findings(rows)
    if a.format == "json":
        json.dump({"findings": out}, sys.stdout, indent=1)
        print()
        return
    print("| finding of the paper | paper | rule | ours | reproduced |")
    print("|---|---|---|---|---|")
    for r in out:
        print("| %s | %s | %s | %s | %s |" % (r["finding"], r["paper"], r["rule"], r["ours"], r["reproduced"]))


if __name__ == "__main__":
    main()
