#!/usr/bin/env python3
"""The Python package (python/) as a user installs it: `pip install ./python` into a fresh
virtual environment with the system's site packages (offline: Debian's grpcio, protobuf, h5py,
numpy), then a script run by that environment's interpreter submits the quick can to a real
pelletdemd, watches it to the end and reads its series, over gRPC and from the HDF5 file.
  test_package.py --pelletdemd BIN --python /usr/bin/python3
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.normpath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, HERE)
from daemon import start_daemon  # noqa: E402

SCRIPT = r'''
import json, sys
import pelletdem
address, store = sys.argv[1], sys.argv[2]
events = []
with pelletdem.Client(address) as c:
    run_id = c.submit({"fidelity": "quick", "pelletModel": "simple", "tumblingCan": {}})
    run = c.watch(run_id, callback=lambda e: events.append(e["type"]))
    series = c.series(run_id)
    table = c.table([run_id])
r = pelletdem.read_run(store + "/runs/" + run_id + ".h5")
print(json.dumps({
    "module": pelletdem.__file__, "run_id": run_id, "state": run["state"],
    "events": sorted(set(events)), "samples": len(series["time"]),
    "domain_mean_last": float(series["domain_mean_normal_force"][-1]),
    "file_samples": int(len(r.timeseries["time"])), "file_state": r.state,
    "file_domain_mean_last": float(r.timeseries["domain_mean_normal_force"][-1]),
    "summary_mean": float(run["summary"]["normal"]["mean"]),
    "file_summary_mean": float(r.summary["mean_normal_force"]),
    "table_rows": len(table), "scenario_fidelity": r.scenario.get("fidelity"),
}))
'''


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pelletdemd", required=True)
    ap.add_argument("--python", default="/usr/bin/python3", help="the system interpreter (Debian's packages)")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="pelletdem-package-")
    ok = False
    server = None
    try:
        # a copy of the package's sources and the schema: the build writes build/ and egg-info
        # next to setup.py, which must not land in the repository
        src = os.path.join(tmp, "src")
        shutil.copytree(os.path.join(REPO, "python"), os.path.join(src, "python"),
                        ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
        shutil.copytree(os.path.join(REPO, "proto"), os.path.join(src, "proto"))
        shutil.copy(os.path.join(REPO, "CMakeLists.txt"), os.path.join(src, "CMakeLists.txt"))
        venv = os.path.join(tmp, "venv")
        subprocess.run([args.python, "-m", "venv", "--system-site-packages", venv], check=True)
        py = os.path.join(venv, "bin", "python")
        r = subprocess.run([py, "-m", "pip", "install", "--no-index", "./python"], cwd=src,
                           capture_output=True, text=True, timeout=300)
        print(r.stdout[-2000:])
        print(r.stderr[-2000:], file=sys.stderr)
        assert r.returncode == 0, "pip install ./python failed"
        shutil.rmtree(src)  # the installed package must not need its sources

        store = os.path.join(tmp, "store")
        server, address = start_daemon(args.pelletdemd, store)
        r = subprocess.run([py, "-c", SCRIPT, address, store], capture_output=True, text=True, timeout=240,
                           cwd=tmp)
        print(r.stdout)
        print(r.stderr, file=sys.stderr)
        assert r.returncode == 0, "the script failed"
        out = json.loads(r.stdout.strip().splitlines()[-1])
        assert out["module"].startswith(venv), "pelletdem imported from %s, not the venv" % out["module"]
        assert out["state"] == "RUN_STATE_SUCCEEDED", out
        assert {"WATCH_EVENT_TYPE_STATE", "WATCH_EVENT_TYPE_SAMPLE", "WATCH_EVENT_TYPE_FINISHED"} <= set(out["events"]), out
        assert out["samples"] >= 100 and out["samples"] == out["file_samples"], out  # 2 s at 0.01 s
        assert out["domain_mean_last"] == out["file_domain_mean_last"] and out["domain_mean_last"] > 0, out
        assert out["summary_mean"] == out["file_summary_mean"] and out["summary_mean"] > 0, out
        assert out["file_state"] == "SUCCEEDED" and out["table_rows"] == 1, out
        assert out["scenario_fidelity"] == "quick", out
        ok = True
        print("OK: pip install ./python, then submit, watch and series of a quick can from the installed package")
    finally:
        if server is not None:
            server.terminate()
            server.wait(timeout=30)
        if ok:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            print("kept", tmp, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
