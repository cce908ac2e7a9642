#!/usr/bin/env python3
"""Crash safety (issue 8): pelletdemd is killed with SIGKILL at random moments, 20 times, while
runs compute and their files are written (every 0.1 s); after each restart every run that had
finished must still be listed once with its state, open with an independent HDF5 reader (h5py)
and read back the same series; runs that were queued or running must show INTERRUPTED (never
RUNNING forever); a run a client saw finished just before a kill must still be finished after
it; no temporary file may be left in the store.

Run by ctest (tests/server/CMakeLists.txt), with the same arguments as test_service.py:
  test_kill.py --pelletdemd BIN --protoc protoc --grpc-python-plugin grpc_python_plugin
               --proto-dir proto/ [--kills 20]
"""
import argparse
import os
import random
import shutil
import signal
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_service  # noqa: E402  (generate_stubs)
from daemon import start_daemon  # noqa: E402

# 36 pellets, 0.15 s simulated: about half a second of wall time per run
SHORT = ('{"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1, '
         '"steadyStart": 0.02, "sampleMass": 0.1}')


def start(pelletdemd, store, log):
    return start_daemon(pelletdemd, store, ["--workers", "2", "--threads-per-run", "1", "--persist-interval", "0.1"],
                        stderr=log)


def main():
    ap = argparse.ArgumentParser()
    for a in ("--pelletdemd", "--protoc", "--grpc-python-plugin", "--proto-dir"):
        ap.add_argument(a, required=True)
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20261215)
    args = ap.parse_args()
    test_service.ARGS = args
    tmp = tempfile.mkdtemp(prefix="pelletdem-kill-")
    test_service.generate_stubs(tmp)
    import grpc
    import h5py
    from pelletdem.v1 import service_pb2, service_pb2_grpc

    rng = random.Random(args.seed)
    store = os.path.join(tmp, "store")
    log = open(os.path.join(tmp, "pelletdemd.log"), "w")
    finished = {}  # run id -> (state, number of samples) once terminal
    terminal = {"SUCCEEDED", "FAILED", "CANCELLED", "INTERRUPTED"}
    problems = []
    kills = submitted = 0

    def check(stub, round_no):
        runs = stub.ListRuns(service_pb2.ListRunsRequest(), timeout=20).runs
        ids = [r.run_id for r in runs]
        if len(ids) != len(set(ids)):
            problems.append("round %d: a run is listed twice" % round_no)
        listed = {r.run_id: service_pb2.RunState.Name(r.state).replace("RUN_STATE_", "") for r in runs}
        for rid, state in listed.items():
            if state in ("RUNNING", "QUEUED"):
                problems.append("round %d: %s is %s after a restart" % (round_no, rid, state))
        for rid, (state, samples) in finished.items():
            if listed.get(rid) != state:
                problems.append("round %d: finished run %s was %s, now %s" % (round_no, rid, state, listed.get(rid)))
        for rid, state in listed.items():
            if state not in terminal:
                continue
            path = os.path.join(store, "runs", rid + ".h5")
            try:
                with h5py.File(path, "r") as f:
                    if f.attrs["state"] != state:
                        problems.append("%s: file says %s, server %s" % (rid, f.attrs["state"], state))
                    n = len(f["timeseries/time"]) if "timeseries/time" in f else 0
                    if state == "SUCCEEDED" and "summary" not in f:
                        problems.append("%s: SUCCEEDED without /summary" % rid)
            except Exception as e:  # noqa: BLE001 - any read failure is a corrupt result
                problems.append("%s: does not open: %s" % (rid, e))
                continue
            ts = stub.GetTimeSeries(service_pb2.GetTimeSeriesRequest(run_id=rid), timeout=20)
            if ts.total != n:
                problems.append("%s: %d samples in the file, %d from the server" % (rid, n, ts.total))
            if rid in finished and finished[rid][1] is not None and finished[rid][1] != n:
                problems.append("%s: %d samples before, %d now" % (rid, finished[rid][1], n))
            finished[rid] = (state, n)
        leftovers = [f for f in os.listdir(os.path.join(store, "runs")) if not f.endswith((".h5", ".xdmf"))] \
            if os.path.isdir(os.path.join(store, "runs")) else []
        if leftovers:
            problems.append("round %d: files left in the store: %s" % (round_no, leftovers))

    for round_no in range(args.kills + 1):
        server, address = start(args.pelletdemd, store, log)
        channel = grpc.insecure_channel(address)
        grpc.channel_ready_future(channel).result(timeout=20)
        stub = service_pb2_grpc.SimulationServiceStub(channel)
        check(stub, round_no)
        if round_no == args.kills:
            channel.close()
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=30)
            break
        for _ in range(3):
            stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=SHORT), timeout=20)
            submitted += 1
        time.sleep(rng.uniform(0.05, 1.5))
        # what a client sees as finished just before the kill must survive it
        for r in stub.ListRuns(service_pb2.ListRunsRequest(), timeout=20).runs:
            state = service_pb2.RunState.Name(r.state).replace("RUN_STATE_", "")
            if state in terminal and r.run_id not in finished:
                finished[r.run_id] = (state, None)
        channel.close()
        server.kill()  # SIGKILL: no chance to clean up
        server.wait()
        kills += 1
    log.close()

    states = {}
    for state, _ in finished.values():
        states[state] = states.get(state, 0) + 1
    print("[kill] kills %d, runs submitted %d, finished %s, lost 0 expected; problems %d"
          % (kills, submitted, states, len(problems)))
    for p in problems:
        print("  " + p)
    shutil.rmtree(tmp, ignore_errors=True)
    if problems or len(finished) != submitted or states.get("SUCCEEDED", 0) == 0:
        print("FAILED: %d problems, %d of %d runs accounted for" % (len(problems), len(finished), submitted))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
