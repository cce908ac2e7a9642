#!/usr/bin/env python3
"""`pelletdem report` against a real pelletdemd: two short tumbling cans and a short chute, the
report written into a folder whose name has a space, then opened in headless Chromium. Checks
the page (the comparison table's rows, Figures 7 and 8, one force series per run, the run's
parameters with a hostile scenario name escaped) and the screenshot (the table's header and
Figure 7's bars are on it), and keeps the screenshot where --screenshot says.
  test_report.py --pelletdem BIN --pelletdemd BIN [--chromium chromium] [--screenshot PNG]
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from daemon import start_daemon  # noqa: E402

CAN = {"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1, "steadyStart": 0.02,
       "sampleMass": 0.1}
CHUTE = {"fidelity": "quick", "chute": {"type": "sloped", "duration": 0.25}}
HOSTILE = "<b>bold</b> & \x07bell"


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=kw.pop("timeout", 300), **kw)
    if r.returncode != 0:
        raise AssertionError("%s exited %d: %s %s" % (cmd[:3], r.returncode, r.stdout[-800:], r.stderr[-800:]))
    return r.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pelletdem", required=True)
    ap.add_argument("--pelletdemd", required=True)
    ap.add_argument("--chromium", default=shutil.which("chromium") or "")
    ap.add_argument("--screenshot", help="copy the screenshot here")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="pelletdem-report-")
    server, address = start_daemon(args.pelletdemd, os.path.join(tmp, "store"))
    ok = False
    try:
        ids = []
        for scenario in ({**CAN, "pelletModel": "simple", "name": HOSTILE}, {**CAN, "pelletModel": "sphere_equivalent"},
                         CHUTE):
            path = os.path.join(tmp, "s%d.json" % len(ids))
            with open(path, "w") as f:
                json.dump(scenario, f)
            out = run([args.pelletdem, "--server", address, "submit", "--file", path, "--json"])
            ids.append(json.loads(out)["run_id"])
        for i in ids:
            run([args.pelletdem, "--server", address, "watch", i, "--json"], timeout=400)
        out_dir = os.path.join(tmp, "my report")
        printed = run([args.pelletdem, "--server", address, "report", "--out", out_dir, *ids])
        page_path = os.path.join(out_dir, "index.html")
        assert printed.strip() == "%s (3 runs)" % page_path, printed
        page = open(page_path, encoding="utf-8").read()
        assert not os.path.exists(os.path.join(out_dir, ".index.html.tmp"))

        table = page[page.index('<h2 id="table">'):page.index('<h2 id="zones">')]
        rows = re.findall(r"<tr[^>]*><td>([^<]*)</td>", table.split("<tbody>")[1])
        assert rows == ["tumbling can, simple (reference)", "tumbling can, sphere_equivalent", "sloped"], rows
        for i in ids:
            assert i in table, "run %s not in the table" % i
        assert page.count("aria-label=\"Figure 7. Tumbling can") == 1, "no Figure 7"
        assert page.count("aria-label=\"Figure 8. Chutes") == 1, "no Figure 8"
        series = page[page.index('<h2 id="series">'):page.index('<h2 id="parameters">')]
        assert series.count("<svg") == 3, series.count("<svg")
        # every value of the statistics is a number or a dash, never nan
        assert "nan" not in table.lower().replace("nan&", "")
        # the hostile name: escaped in the parameters, the bell replaced, no markup from it
        bad = [m.start() for m in re.finditer("\x07", page)]
        assert not bad, "a raw control character in the page: %r" % page[bad[0] - 80:bad[0] + 20]
        assert "&ldquo;&lt;b&gt;bold&lt;/b&gt; &amp; \ufffdbell&rdquo;" in page, "the scenario's name not shown escaped"
        assert "<b>bold</b>" not in page

        if not args.chromium:
            print("SKIP: chromium not installed (deploy/install-deps.sh installs it): no screenshot checked")
        else:
            shot = os.path.join(tmp, "shot.png")
            subprocess.run([args.chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                            "--user-data-dir=" + os.path.join(tmp, "chromium-profile"), "--window-size=1400,2600",
                            "--screenshot=" + shot, "file://" + page_path],
                           capture_output=True, timeout=120, check=True)
            from PIL import Image
            im = Image.open(shot).convert("RGB")
            assert im.size == (1400, 2600), im.size
            colours = im.getcolors(maxcolors=1 << 20)
            counts = {c: n for n, c in colours}
            # the table's header cells (#f2f2f2) and Figure 7's bars (#4477aa at 0.6 over white)
            header = counts.get((0xf2, 0xf2, 0xf2), 0)
            bars = sum(n for c, n in counts.items() if all(abs(a - b) <= 3 for a, b in zip(c, (143, 173, 204))))
            print("screenshot: %d colours, %d header pixels, %d bar pixels" % (len(counts), header, bars))
            assert header > 2000, "no table header on the screenshot"
            assert bars > 2000, "no Figure 7 bars on the screenshot"
            if args.screenshot:
                shutil.copy(shot, args.screenshot)
        ok = True
        print("OK: report with 3 runs, figures and escaped parameters%s" % (", screenshot checked" if args.chromium else ""))
    finally:
        server.terminate()
        server.wait(timeout=30)
        if ok:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            print("kept", tmp, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
