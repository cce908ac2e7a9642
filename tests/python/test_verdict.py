#!/usr/bin/env python3
"""examples/python/paper_verdict.py on a hand-made table: each finding judged by its rule."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples", "python", "paper_verdict.py")


def row(scenario, model, chute, domain, region, touching, ft_ratio, ft_domain, vec_ratio):
    return {"scenario": scenario, "pellet_model": model, "chute_type": chute, "domain_mean_normal_force": domain,
            "mean_normal_force": region, "touching_mean_normal_force": touching, "tangential_to_normal": ft_ratio,
            "domain_mean_tangential_force": ft_domain, "tangential_to_normal_vector": vec_ratio}


class Verdict(unittest.TestCase):
    def findings(self, rows):
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump({"rows": rows}, f)
        out = subprocess.run([sys.executable, SCRIPT, f.name, "--format", "json"], check=True,
                             capture_output=True, text=True).stdout
        os.unlink(f.name)
        return {r["finding"]: r for r in json.loads(out)["findings"]}

    def test_paper_like_table_reproduces_and_a_contrary_one_does_not(self):
        can = [row("tumbling_can", "simple", None, 0.1, 0.1, 0.1, 1 / 6.5, 0.1 / 6.5, 1 / 6.5),
               row("tumbling_can", "simple_bonded", None, 0.105, 0.105, 0.105, 1 / 6.5, 0.105 / 6.5, 1 / 6.5),
               row("tumbling_can", "advanced", None, 0.12, 0.12, 0.12, 1 / 6.5, 0.12 / 6.5, 1 / 6.5)]
        paperlike = can + [row("chute", "simple", c, v, v, v, 1 / 7.5, v / 7.5, 1 / 7.5) for c, v in
                           (("rockbox", 1.9), ("sloped", 1.0), ("hood", 1.05), ("hood_spoon", 1.1), ("tralix", 0.95))]
        f = self.findings(paperlike)
        self.assertEqual(f["rockbox about twice the others (domain)"]["reproduced"], "yes")
        self.assertEqual(f["Tralix the lowest (domain)"]["reproduced"], "yes")
        self.assertEqual(f["hood, hood & spoon and sloped nearly identical (domain)"]["reproduced"], "yes")
        self.assertEqual(f["chutes 10-20x the tumbling can (domain)"]["reproduced"], "partly")  # tralix 9.5x
        self.assertEqual(f["advanced shape at the high end (rigid can models)"]["reproduced"], "yes")
        self.assertEqual(f["bonded slightly above rigid (tumbling can)"]["reproduced"], "yes")
        self.assertEqual(f["Ft 7-8x below Fn in the chutes (|vector sum of Ft|, domain)"]["reproduced"], "yes")
        contrary = can + [row("chute", "simple", c, v, v, v, 1 / 3, v / 3, 1 / 3) for c, v in
                          (("rockbox", 0.45), ("sloped", 0.016), ("hood", 0.017), ("hood_spoon", 0.077), ("tralix", 0.135))]
        f = self.findings(contrary)
        self.assertEqual(f["chutes 10-20x the tumbling can (domain)"]["reproduced"], "no")
        self.assertEqual(f["Tralix the lowest (domain)"]["reproduced"], "no")
        self.assertEqual(f["rockbox about twice the others (domain)"]["reproduced"], "no")
        self.assertIn("rockbox 4.5x", f["chutes 10-20x the tumbling can (domain)"]["ours"])


if __name__ == "__main__":
    unittest.main()
