#!/usr/bin/env python3
"""Crash safety: pelletdemd is killed with SIGKILL at random moments, 20 times, while
runs compute, checkpoint (every 0.2 s of wall time) and have their files written (every 0.1 s).
Each restart uses --resume-interrupted, so the runs that were queued or running when it died go
on - from their last checkpoint where they have one, else from the beginning. After each restart
every run must be listed once and its file must open with an independent HDF5 reader (h5py) and
read back the series the server serves; a run a client saw finished before a kill must still be
finished, with the same samples, after it; no temporary file may be left in the store. At the
end every run must have SUCCEEDED (none lost), and every run of one scenario - resumed or not,
once or many times - must have exactly the same time series.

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
# the same can for 4 s: about two seconds of wall time (a 1 s can takes about 0.5 s, and the
# kills, 0.05-1.5 s after the submissions, would then never find one running), killed mid-way
# and resumed from checkpoints
LONGER = ('{"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 4.0, '
          '"steadyStart": 0.2, "sampleMass": 0.1}')


def start(pelletdemd, store, log):
    return start_daemon(pelletdemd, store, ["--workers", "2", "--threads-per-run", "1", "--persist-interval", "0.1",
                                            "--checkpoint-interval", "0.2", "--resume-interrupted"],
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
    terminal = {"SUCCEEDED", "FAILED", "CANCELLED"}  # INTERRUPTED runs go on at the next start
    scenario_of = {}  # run id -> "short" | "longer"
    problems = []
    kills = submitted = 0

    def check(stub, round_no):
        runs = stub.ListRuns(service_pb2.ListRunsRequest(), timeout=20).runs
        ids = [r.run_id for r in runs]
        if len(ids) != len(set(ids)):
            problems.append("round %d: a run is listed twice" % round_no)
        listed = {r.run_id: service_pb2.RunState.Name(r.state).replace("RUN_STATE_", "") for r in runs}
        for rid in scenario_of:
            if rid not in listed:
                problems.append("round %d: submitted run %s is not listed" % (round_no, rid))
        for rid, (state, samples) in finished.items():
            if listed.get(rid) != state:
                problems.append("round %d: finished run %s was %s, now %s" % (round_no, rid, state, listed.get(rid)))
        for rid, state in listed.items():
            path = os.path.join(store, "runs", rid + ".h5")
            try:
                with h5py.File(path, "r") as f:
                    if state not in terminal:
                        continue  # it opens; it goes on (resumed) and is checked once it ends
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
        # the temporaries a kill left must be gone (resumed runs write new ones meanwhile)
        leftovers = [f for f in stale_temporaries() if f in stale_before]
        if leftovers:
            problems.append("round %d: files left in the store: %s" % (round_no, leftovers))

    def stale_temporaries():
        # (name, inode, mtime): a resumed run's next write reuses its temporary's name
        out = []
        for sub, keep in (("runs", (".h5", ".xdmf")), ("checkpoints", (".ckpt",))):
            d = os.path.join(store, sub)
            for f in (os.listdir(d) if os.path.isdir(d) else []):
                if f.endswith(keep):
                    continue
                try:
                    st = os.stat(os.path.join(d, f))
                except FileNotFoundError:
                    continue  # renamed meanwhile
                out.append((os.path.join(sub, f), st.st_ino, st.st_mtime_ns))
        return out

    stale_before = []
    for round_no in range(args.kills + 1):
        server, address = start(args.pelletdemd, store, log)
        channel = grpc.insecure_channel(address)
        grpc.channel_ready_future(channel).result(timeout=20)
        stub = service_pb2_grpc.SimulationServiceStub(channel)
        check(stub, round_no)
        if round_no == args.kills:
            # the last start: every run (resumed ones included) must end SUCCEEDED
            deadline = time.time() + 600
            while time.time() < deadline:
                runs = stub.ListRuns(service_pb2.ListRunsRequest(), timeout=20).runs
                if all(service_pb2.RunState.Name(r.state).replace("RUN_STATE_", "") in terminal for r in runs):
                    break
                time.sleep(0.5)
            stale_before = stale_temporaries()  # nothing is being written now: none may exist
            check(stub, round_no)
            channel.close()
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=30)
            break
        for k in range(3):
            which = "longer" if k == 0 and round_no % 2 == 0 else "short"
            r = stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=LONGER if which == "longer" else SHORT),
                               timeout=20)
            scenario_of[r.run.run_id] = which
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
        stale_before = stale_temporaries()
    log.close()

    # every run of one scenario has the same series, whether it was resumed or not
    import numpy as np
    series, resumed_ckpt, resumed_start, resumes = {}, 0, 0, 0
    for rid, which in scenario_of.items():
        with h5py.File(os.path.join(store, "runs", rid + ".h5"), "r") as f:
            if f.attrs["state"] != "SUCCEEDED":
                problems.append("%s (%s) ended %s" % (rid, which, f.attrs["state"]))
                continue
            cols = {c: np.array(f["timeseries/" + c]) for c in ("time", "mean_normal_force", "mean_tangential_force",
                                                                 "kinetic_energy")}
            n = int(f.attrs.get("resumes", "0"))
            if n:
                resumes += n
                try:
                    float(f.attrs["resumed_from"])
                    resumed_ckpt += 1
                except ValueError:
                    resumed_start += 1
        ref = series.setdefault(which, (rid, cols))
        for c, v in cols.items():
            if len(v) != len(ref[1][c]) or not np.array_equal(v, ref[1][c]):
                problems.append("%s: %s differs from %s's (%s)" % (rid, c, ref[0], which))
                break
    lost = sum(1 for rid in scenario_of if finished.get(rid, ("", 0))[0] != "SUCCEEDED")
    states = {}
    for state, _ in finished.values():
        states[state] = states.get(state, 0) + 1
    print("[kill] kills %d, runs submitted %d, finished %s, resumed runs %d (last from a checkpoint %d, from "
          "the start %d; %d resumes in all), lost %d; problems %d"
          % (kills, submitted, states, resumed_ckpt + resumed_start, resumed_ckpt, resumed_start, resumes, lost,
             len(problems)))
    for p in problems:
        print("  " + p)
    shutil.rmtree(tmp, ignore_errors=True)
    if problems or lost or len(finished) != submitted or resumed_ckpt == 0:
        print("FAILED: %d problems, %d of %d runs accounted for" % (len(problems), len(finished), submitted))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
