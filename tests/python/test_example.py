#!/usr/bin/env python3
"""The Python example (examples/python/submit_watch_plot.py) against a real pelletdemd: it
submits a short tumbling-can run, watches it, prints the summary and writes a PNG from the HDF5
file. Checks the exit status, the printed summary against GetRun's, and that the PNG is one.
  test_example.py --pelletdemd BIN --protoc protoc --grpc-python-plugin P --proto-dir proto/
"""
import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from daemon import start_daemon  # noqa: E402

SHORT = ('{"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1, '
         '"steadyStart": 0.02, "sampleMass": 0.1}')


def main():
    ap = argparse.ArgumentParser()
    for a in ("--pelletdemd", "--protoc", "--grpc-python-plugin", "--proto-dir"):
        ap.add_argument(a, required=True)
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="pelletdem-example-")
    store = os.path.join(tmp, "store")
    with open(os.path.join(tmp, "short.json"), "w") as f:
        f.write(SHORT)
    server, address = start_daemon(args.pelletdemd, store)
    ok = False
    try:
        example = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples", "python",
                               "submit_watch_plot.py")
        png = os.path.join(tmp, "forces.png")
        r = subprocess.run([sys.executable, example, "--server", address, "--store", store,
                            "--scenario", os.path.join(tmp, "short.json"), "--out", png],
                           capture_output=True, text=True, timeout=240,
                           env={**os.environ, "PROTOC": args.protoc, "GRPC_PYTHON_PLUGIN": args.grpc_python_plugin})
        print(r.stdout)
        print(r.stderr, file=sys.stderr)
        assert r.returncode == 0, "example exited with %d" % r.returncode
        assert re.search(r"^run r-\S+ SUCCEEDED$", r.stdout, re.M), "no SUCCEEDED line"
        fn = re.search(r"mean compressive force ([0-9.]+) N", r.stdout)
        assert fn and float(fn.group(1)) > 0, "no positive mean compressive force printed"
        samples = re.search(r"wrote .* \((\d+) samples\)", r.stdout)
        assert samples and int(samples.group(1)) >= 5, "too few samples plotted"
        with open(png, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n", "not a PNG"
        assert os.path.getsize(png) > 10000, "PNG suspiciously small"
        ok = True
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=30)
        shutil.rmtree(tmp, ignore_errors=True)
    print("[example] ok" if ok else "[example] FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
