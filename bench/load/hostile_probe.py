#!/usr/bin/env python3
"""Hostile requests against a pelletdemd on loopback: each request an attacker or a
careless client could send, and what the server answers. Prints a markdown table (request,
answer, notes) and, with --json, writes every result. It is a probe, not a test: it exits 0
whatever the answers (the tests in tests/ assert them).

  /usr/bin/python3 bench/load/hostile_probe.py --pelletdemd build/server/pelletdemd [--json F]

Needs Debian's protoc, grpc_python_plugin and python3-grpcio (as bench/load/load_bench.py).
Probes that could pin or grow a server are bounded: the RSS is read after a few
seconds, the run is cancelled, and the server is killed at the end; run it under
`prlimit --as=...` when unsure.
"""
import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "tests", "python"))
import test_service  # noqa: E402  (generate_stubs)

QUICK_HOOD = '{"fidelity": "quick", "chute": {"type": "hood", "massFlowRate": %s}}'
SHORT = test_service.SHORT


def rss_mb(pid):
    try:
        for line in open("/proc/%d/status" % pid):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


class Server:
    def __init__(self, binary, store, extra=()):
        self.log_path = store + ".log"
        self.log = open(self.log_path, "w")
        self.p = subprocess.Popen([binary, "--listen", "127.0.0.1:0", "--store", store, *extra],
                                  stdout=subprocess.PIPE, stderr=self.log, text=True)
        line = self.p.stdout.readline()
        m = re.match(r"listening on (127\.0\.0\.1:\d+)", line)
        if not m:
            raise RuntimeError("no server: " + line)
        self.address = m.group(1)

    def stop(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()
        self.p.stdout.close()
        self.log.close()

    def text(self):
        with open(self.log_path, errors="replace") as f:
            return f.read()


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--pelletdemd", required=True)
    ap.add_argument("--protoc", default="protoc")
    ap.add_argument("--grpc-python-plugin", default=shutil.which("grpc_python_plugin") or "grpc_python_plugin")
    ap.add_argument("--proto-dir", default=os.path.join(HERE, "..", "..", "proto"))
    ap.add_argument("--json")
    ap.add_argument("--only", help="run only the probes whose name contains this text")
    args = ap.parse_args()
    test_service.ARGS = args
    tmp = tempfile.mkdtemp(prefix="pelletdem-hostile-")
    test_service.generate_stubs(tmp)
    import grpc
    from pelletdem.v1 import service_pb2, service_pb2_grpc

    rows = []

    def record(request, answer, notes=""):
        rows.append({"request": request, "answer": answer, "notes": notes})
        print("%-60s %s %s" % (request[:60], answer[:120], notes[:80]), file=sys.stderr)

    def answer_of(fn):
        t0 = time.time()
        try:
            r = fn()
            return "OK", r, time.time() - t0
        except grpc.RpcError as e:
            return "%s: %s" % (e.code().name, e.details()), None, time.time() - t0

    srv = Server(args.pelletdemd, os.path.join(tmp, "store"), ["--workers", "1", "--threads-per-run", "1"])
    ch = grpc.insecure_channel(srv.address)
    stub = service_pb2_grpc.SimulationServiceStub(ch)

    def submit(text, name, pin_check=False):
        if args.only and args.only not in name:
            return None
        a, r, dt = answer_of(lambda: stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=text), timeout=60))
        notes = "%.0f ms" % (dt * 1000)
        if r is not None:
            rid = r.run.run_id
            if pin_check:
                before = rss_mb(srv.p.pid)
                time.sleep(4)
                run = stub.GetRun(service_pb2.GetRunRequest(run_id=rid), timeout=20).run
                grown = rss_mb(srv.p.pid)
                stub.CancelRun(service_pb2.CancelRunRequest(run_id=rid), timeout=20)
                time.sleep(1.0)
                after = stub.GetRun(service_pb2.GetRunRequest(run_id=rid), timeout=20).run
                notes += "; after 4 s %s phase '%s', RSS %.0f -> %.0f MB; 1 s after cancel: %s" % (
                    service_pb2.RunState.Name(run.state)[10:], run.phase, before, grown,
                    service_pb2.RunState.Name(after.state)[10:])
                if after.state == service_pb2.RUN_STATE_RUNNING:
                    notes += " (pinned: the probe restarts the server)"
                    record(name, a, notes)
                    return "restart"
            else:
                run = None
                for _ in range(600):
                    run = stub.GetRun(service_pb2.GetRunRequest(run_id=rid), timeout=20).run
                    if run.state not in (service_pb2.RUN_STATE_QUEUED, service_pb2.RUN_STATE_RUNNING):
                        break
                    time.sleep(0.05)
                if run.state in (service_pb2.RUN_STATE_QUEUED, service_pb2.RUN_STATE_RUNNING):
                    stub.CancelRun(service_pb2.CancelRunRequest(run_id=rid), timeout=20)
                notes += "; the run ended %s %s" % (service_pb2.RunState.Name(run.state)[10:], run.error[:100])
        record(name, a, notes)
        return None

    def restart():
        nonlocal srv, ch, stub
        ch.close()
        srv.stop()
        srv = Server(args.pelletdemd, os.path.join(tmp, "store%d" % len(rows)), ["--workers", "1"])
        ch = grpc.insecure_channel(srv.address)
        stub = service_pb2_grpc.SimulationServiceStub(ch)

    # item 1: a chute with a tiny rate pinned a worker in the wall binning of an empty world
    for rate in ("0.01", "1e-320"):
        if submit(QUICK_HOOD % rate, "chute massFlowRate %s t/h (quick hood)" % rate, pin_check=True) == "restart":
            restart()
    # item 2: subnormals
    submit('{"timeStep": 1e-320, "tumblingCan": {}}', "timeStep 1e-320 s")
    submit('{"settleTime": 1e-320, "tumblingCan": {}}', "settleTime 1e-320 s")
    submit('{"regionOfInterest": {"min": {"x": 1e-320}, "max": {"x": 1, "y": 1, "z": 1}}, "tumblingCan": {}}',
           "regionOfInterest.min.x 1e-320")
    submit('{"tumblingCan": {"rpm": 1e-320}}', "tumblingCan.rpm 1e-320")
    # item 3: sample counts
    submit('{"fidelity": "quick", "timeStep": 1e-5, "outputInterval": 1e-5, "chute": {"type": "hood", '
           '"duration": 600}, "duration": 1}', "chute: 600 s at outputInterval 1e-5 (6e7 samples)")
    submit('{"timeStep": 1e-5, "outputInterval": 1e-5, "duration": 600, "tumblingCan": {}}',
           "can: 600 s at outputInterval 1e-5 (6e7 samples)")
    # item 6: many interactions
    mats = [{"name": "m%d" % k, "density": 1000, "youngsModulus": 1e8, "poissonRatio": 0.3} for k in range(179)]
    inter = [{"materialA": mats[a]["name"], "materialB": mats[b]["name"]} for a in range(179) for b in range(a, 179)]
    big = json.dumps({"materials": mats, "interactions": inter[:16000], "tumblingCan": {}})
    submit(big, "179 materials, 16000 interactions (%d kB)" % (len(big) // 1000))
    mats64 = [{"name": "m%d" % k, "density": 1000, "youngsModulus": 1e8, "poissonRatio": 0.3} for k in range(64)]
    inter64 = [{"materialA": mats64[a]["name"], "materialB": mats64[b]["name"]} for a in range(64) for b in range(a, 64)]
    submit(json.dumps({"materials": mats64, "interactions": inter64, "sampleMass": 0.1, "duration": 0.05,
                       "settleTime": 0.01, "steadyStart": 0.01, "timeStep": 1e-5, "tumblingCan": {}}),
           "64 materials, 2080 interactions")
    dup = json.dumps({"interactions": [{"materialA": "pellet", "materialB": "steel"}] * 16000, "tumblingCan": {}})
    submit(dup, "16000 interactions of one pair")
    # item 7: files
    d = os.path.join(tmp, "files")
    os.makedirs(d)
    os.symlink("/etc/hostname", os.path.join(d, "link.stl"))
    shutil.copy("/etc/hostname", os.path.join(d, "copy.stl"))
    submit(json.dumps({"fidelity": "quick", "chute": {"type": "custom", "customStlPath": os.path.join(d, "link.stl")}}),
           "custom STL: a symlink to /etc/hostname")
    submit(json.dumps({"fidelity": "quick", "chute": {"type": "custom", "customStlPath": os.path.join(d, "copy.stl")}}),
           "custom STL: a copy of /etc/hostname")
    submit(json.dumps({"fidelity": "quick", "chute": {"type": "custom", "customStlPath": "/dev/zero.stl"}}),
           "custom STL: /dev/zero.stl (no such file)")
    # item 8: set-up failures, log lines, damaged files
    submit('{"bulkDensity": {"overfill": 4}}', "bulkDensity.overfill 4")
    submit('{"bulkDensity": {"expectedBulkDensity": 3000}}', "bulkDensity.expectedBulkDensity 3000")
    submit('{"liftingCan": {"liftHeight": 0.1}}', "liftingCan.liftHeight 0.1 (below the fill)")
    submit('{"sampleMass": 1e-30, "tumblingCan": {}}', "sampleMass 1e-30 kg")
    if args.only:
        ch.close()
        srv.stop()
        print("\n| request | answer | notes |\n|---|---|---|")
        for r in rows:
            print("| %s | %s | %s |" % (r["request"], r["answer"].replace("|", "/")[:220], r["notes"].replace("|", "/")))
        return 0
    a, _, _ = answer_of(lambda: stub.GetRun(service_pb2.GetRunRequest(run_id="r-1\n2099-01-01T00:00:00 info FORGED"),
                                             timeout=20))
    time.sleep(0.3)
    forged = any(line.startswith("2099-01-01") for line in srv.text().splitlines())
    record("GetRun run_id 'r-1\\n2099-01-01T00:00:00 info FORGED'", a,
           "a forged log line" if forged else "log line escaped")
    # the range checks that held before
    submit('{"tumblingCan": {"rpm": "NaN"}}', "tumblingCan.rpm NaN")
    submit('{"duration": "Infinity", "tumblingCan": {}}', "duration Infinity")
    submit('{"duration": 1e308, "tumblingCan": {}}', "duration 1e308")
    submit('{"frictionFrom": "../../etc/passwd", "tumblingCan": {}}', "frictionFrom ../../etc/passwd")
    submit('{"maxRunSeconds": 1e9, "tumblingCan": {}}', "maxRunSeconds 1e9")
    submit('{"snapshotInterval": 1e-5, "outputInterval": 1e-5, "timeStep": 1e-5, "tumblingCan": {}}',
           "snapshotInterval 1e-5 (3e6 snapshots)")
    submit('{"timeStep": 1e-7, "duration": 3600, "outputInterval": 0.01, "tumblingCan": {}}',
           "timeStep 1e-7 s for 3600 s (3.6e10 steps)")
    submit('{"sampleMass": 10, "pelletModel": "advanced_bonded", "duration": 3600, "tumblingCan": {"width": 2, '
           '"height": 2, "depth": 1}}', "10 kg advanced_bonded in a 2 x 2 x 1 m can, 3600 s")
    submit('{"fidelity": "paper", "pelletModel": "advanced", "chute": {"type": "sloped", "massFlowRate": 20000}}',
           "paper sloped chute, advanced pellets, 20000 t/h")
    a, _, _ = answer_of(lambda: stub.SubmitRun(service_pb2.SubmitRunRequest(
        scenario_json='{"name": "' + "x" * (5 << 20) + '", "tumblingCan": {}}'), timeout=60))
    record("SubmitRun of 5 MiB", a)
    # paging: a long series
    long = ('{"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.5, "outputInterval": 1e-5, '
            '"sampleMass": 0.1}')
    a, r, _ = answer_of(lambda: stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=long), timeout=60))
    if r is not None:
        rid = r.run.run_id
        for _ in range(1200):
            if stub.GetRun(service_pb2.GetRunRequest(run_id=rid), timeout=20).run.state == service_pb2.RUN_STATE_SUCCEEDED:
                break
            time.sleep(0.1)
        a, ts, _ = answer_of(lambda: stub.GetTimeSeries(service_pb2.GetTimeSeriesRequest(run_id=rid), timeout=60))
        record("GetTimeSeries of a 50000-sample run, no paging asked", a,
               "%d samples, %.1f MB in one answer" % (len(ts.samples), ts.ByteSize() / 1e6) if ts else "")
    # a damaged file, watch streams, two servers
    store2 = os.path.join(tmp, "store-damaged")
    os.makedirs(os.path.join(store2, "runs"))
    with open(os.path.join(store2, "runs", "r-20260101T000000-abcdef.h5"), "wb") as f:
        f.write(b"\x89HDF\r\n\x1a\n torn")
    s2 = Server(args.pelletdemd, store2)
    c2 = grpc.insecure_channel(s2.address)
    st2 = service_pb2_grpc.SimulationServiceStub(c2)
    runs = st2.ListRuns(service_pb2.ListRunsRequest(), timeout=20).runs
    record("a run file that cannot be read", "ListRuns: %d runs" % len(runs),
           "; ".join("%s %s %s" % (r.run_id, service_pb2.RunState.Name(r.state)[10:], r.error[:60]) for r in runs))
    p2 = subprocess.Popen([args.pelletdemd, "--listen", "127.0.0.1:0", "--store", store2],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = p2.communicate(timeout=5)
        record("a second pelletdemd on the same store", "exit %d" % p2.returncode, err.strip()[:200])
    except subprocess.TimeoutExpired:
        p2.kill()
        p2.communicate()
        record("a second pelletdemd on the same store", "started", "two servers share one store")
    rid = st2.SubmitRun(service_pb2.SubmitRunRequest(scenario_json='{"tumblingCan": {}, "timeStep": 1e-5, '
                                                     '"settleTime": 0.05, "duration": 60, "sampleMass": 0.1}'),
                        timeout=20).run.run_id
    opened, refused, streams = 0, "", []
    for k in range(300):
        it = st2.WatchRun(service_pb2.WatchRunRequest(run_id=rid), timeout=120)
        try:
            next(it)
            streams.append(it)
            opened += 1
        except grpc.RpcError as e:
            refused = "%s: %s" % (e.code().name, e.details())
            break
    record("300 WatchRun streams from one client", "%d opened" % opened, refused[:160])
    for it in streams:
        it.cancel()
    c2.close()
    s2.stop()
    ch.close()
    srv.stop()
    print("\n| request | answer | notes |\n|---|---|---|")
    for r in rows:
        print("| %s | %s | %s |" % (r["request"], r["answer"].replace("|", "/")[:220], r["notes"].replace("|", "/")))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
