#!/usr/bin/env python3
"""pelletdemd --executor slurm against the one-machine cluster (deploy/slurm/local-cluster.sh,
started by the ctest fixture; SLURM_CONF names it):

- bad input: an unknown executor, and --executor slurm without a reachable controller, each
  refused at start with one line naming it;
- four runs on the Slurm executor give HDF5 files whose /timeseries and /summary equal those of
  the local executor bit for bit (and the figures: wall time, submission to start, end to result
  visible); so does a 4-run sweep through SubmitSweep (one job array, at most 2 tasks at once),
  watched with WatchSweep, and submitted again it reuses its 4 runs; an empty grid, a zero step
  and a sweep over --max-sweep-runs are refused with the field named;
- `pelletdem calibrate --detach`, then `pelletdem sweep watch ID` from a second client, then the
  ranked table the server computed, and the same from the Python package (`Client.calibrate`, a
  second client's `watch_sweep`); `compare --detach` likewise ends with the comparison table;
- cancels of a pending and of a running job end CANCELLED with no partial file; a job failing
  at set-up on the node (its custom chute's STL gone) ends FAILED with the reason;
- pelletdemd killed (SIGKILL) while jobs run and restarted loses no run and shows true states;
- a job signalled (USR1, as Slurm does before the time limit) checkpoints, is requeued, goes on
  from the checkpoint and finishes with the series of an uninterrupted run.

Exit status 77 (ctest: skipped) without the Slurm packages or the cluster.
  test_slurm.py --pelletdemd BIN --pelletdem BIN --protoc protoc --grpc-python-plugin PLUGIN
                --proto-dir proto/
"""
import argparse
import glob
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_service  # noqa: E402  (generate_stubs)
from daemon import start_daemon  # noqa: E402

SKIP = 77


def can(duration, seed=1, settle=0.05):
    """The test can of the Python tests (36 pellets): about 0.4 s of wall time a simulated s."""
    return json.dumps({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": settle, "duration": duration,
                       "steadyStart": 0.02, "sampleMass": 0.1, "seed": seed})


def fail(msg):
    print("FAIL: " + msg, flush=True)
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)


class Harness:
    def __init__(self, args, tmp):
        self.args = args
        self.tmp = tmp
        import grpc
        from pelletdem.v1 import service_pb2, service_pb2_grpc
        self.grpc, self.pb, self.pb_grpc = grpc, service_pb2, service_pb2_grpc
        self.servers = {}

    def start(self, name, store, extra):
        log = open(os.path.join(self.tmp, name + ".log"), "a")
        p, address = start_daemon(self.args.pelletdemd, store, extra, stderr=log)
        channel = self.grpc.insecure_channel(address)
        self.grpc.channel_ready_future(channel).result(timeout=20)
        self.servers[name] = (p, address, channel, self.pb_grpc.SimulationServiceStub(channel), log)
        return self.servers[name][3]

    def stop(self, name, kill=False):
        p, _, channel, _, log = self.servers.pop(name)
        channel.close()
        if kill:
            p.kill()
        else:
            p.send_signal(signal.SIGTERM)
        p.wait(timeout=60)
        log.close()

    def address(self, name):
        return self.servers[name][1]

    def submit(self, stub, text):
        return stub.SubmitRun(self.pb.SubmitRunRequest(scenario_json=text), timeout=30).run.run_id

    def get(self, stub, run_id):
        return stub.GetRun(self.pb.GetRunRequest(run_id=run_id), timeout=30).run

    def wait(self, stub, run_id, pred, what, timeout=120):
        t0 = time.time()
        while time.time() - t0 < timeout:
            r = self.get(stub, run_id)
            if pred(r):
                return r
            time.sleep(0.05)
        r = self.get(stub, run_id)
        fail("run %s: not %s within %d s (state %s, error %r)" % (run_id, what, timeout,
                                                                   self.pb.RunState.Name(r.state), r.error))

    def finished(self, stub, run_id, timeout=180):
        terminal = {self.pb.RUN_STATE_SUCCEEDED, self.pb.RUN_STATE_FAILED, self.pb.RUN_STATE_CANCELLED,
                    self.pb.RUN_STATE_INTERRUPTED}
        return self.wait(stub, run_id, lambda r: r.state in terminal, "finished", timeout)


def h5_contents(path):
    import h5py
    with h5py.File(path, "r") as f:
        series = {k: f["timeseries"][k][()].tobytes() for k in f["timeseries"]}
        summary = {k: (v.tobytes() if hasattr(v, "tobytes") else v) for k, v in f["summary"].attrs.items()}
        root = {k: (v.decode() if isinstance(v, bytes) else str(v)) for k, v in f.attrs.items()}
    return series, summary, root


def same_results(a, b, what):
    sa, ma, _ = h5_contents(a)
    sb, mb, _ = h5_contents(b)
    check(sa.keys() == sb.keys(), "%s: /timeseries columns differ: %s vs %s" % (what, sorted(sa), sorted(sb)))
    for k in sa:
        check(sa[k] == sb[k], "%s: /timeseries/%s differs" % (what, k))
    check(ma.keys() == mb.keys(), "%s: /summary attributes differ" % what)
    for k in ma:
        check(ma[k] == mb[k], "%s: /summary %s differs: %r vs %r" % (what, k, ma[k], mb[k]))


def no_temporaries(store, what):
    left = glob.glob(os.path.join(store, "runs", ".*")) + glob.glob(os.path.join(store, "checkpoints", ".*"))
    check(not left, "%s: temporaries left in the store: %s" % (what, left))


def iso_seconds(text):
    import datetime
    return datetime.datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").replace(
        tzinfo=datetime.timezone.utc).timestamp()


def check_bad_input(args, tmp):
    p = subprocess.run([args.pelletdemd, "--listen", "127.0.0.1:0", "--store", os.path.join(tmp, "bad"),
                        "--executor", "kubernetes"], capture_output=True, text=True, timeout=30)
    check(p.returncode != 0 and "--executor" in p.stderr, "unknown executor accepted: %r" % p.stderr)
    conf = os.path.join(tmp, "dead-slurm.conf")
    with open(os.environ["SLURM_CONF"]) as f:
        text = f.read()
    with open(conf, "w") as f:  # the same cluster on a port where no controller listens
        f.write(re.sub(r"^SlurmctldPort=\d+", "SlurmctldPort=1", text, flags=re.M))
    env = dict(os.environ, SLURM_CONF=conf)
    p = subprocess.run([args.pelletdemd, "--listen", "127.0.0.1:0", "--store", os.path.join(tmp, "bad"),
                        "--executor", "slurm"], capture_output=True, text=True, timeout=60, env=env)
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    check(p.returncode == 1 and len(lines) == 1 and "controller cannot be reached" in lines[0]
          and "--executor slurm" in lines[0], "no controller: %d %r" % (p.returncode, p.stderr))
    print("bad input: %s" % lines[0], flush=True)


def check_same_results(h, local, slurm, local_store, slurm_store):
    texts = [can(0.1, seed) for seed in (1, 2, 3, 4)]
    timings = {}
    for name, stub in (("local", local), ("slurm", slurm)):
        t0 = time.time()
        ids = [h.submit(stub, t) for t in texts]
        visible = {}
        while len(visible) < len(ids):
            for i in ids:
                if i not in visible and h.get(stub, i).state == h.pb.RUN_STATE_SUCCEEDED:
                    visible[i] = time.time()
            time.sleep(0.02)
        runs = [h.get(stub, i) for i in ids]
        timings[name] = (time.time() - t0, runs, visible)
        for r in runs:
            check(r.state == h.pb.RUN_STATE_SUCCEEDED, "%s run %s: %s" % (name, r.run_id, r.error))
            check(r.executor == name, "run %s: executor %r" % (r.run_id, r.executor))
        timings[name + "_ids"] = ids
    for a, b in zip(timings["local_ids"], timings["slurm_ids"]):
        same_results(os.path.join(local_store, "runs", a + ".h5"), os.path.join(slurm_store, "runs", b + ".h5"),
                     "local %s vs slurm %s" % (a, b))
        _, _, root = h5_contents(os.path.join(slurm_store, "runs", b + ".h5"))
        check(root.get("executor") == "slurm" and root.get("slurm_job_id"), "slurm file attributes: %r" % root)
    wall_local, _, _ = timings["local"]
    wall_slurm, runs, visible = timings["slurm"]
    start = [iso_seconds(r.started_at) - iso_seconds(r.created_at) for r in runs]
    seen = [visible[r.run_id] - iso_seconds(r.finished_at) for r in runs]
    print("same results: 4 runs, /timeseries and /summary bit-identical (local vs slurm)", flush=True)
    print("figures: 4 runs of 0.15 s simulated (36 pellets): wall local %.2f s, slurm %.2f s; per job "
          "submission to start %.2f s (max %.2f), end to result visible %.2f s (max %.2f)"
          % (wall_local, wall_slurm, sum(start) / 4, max(start), sum(seen) / 4, max(seen)), flush=True)
    # status --json names the executor and the job
    p = subprocess.run([h.args.pelletdem, "--server", h.address("slurm"), "status", runs[0].run_id, "--json"],
                       capture_output=True, text=True, timeout=30)
    st = json.loads(p.stdout)
    check(st["executor"] == "slurm" and st["slurm_job_id"] == runs[0].slurm_job_id, "status --json: %r" % st)


def check_sweeps(h, local, slurm, local_store, slurm_store):
    from pelletdem.v1 import scenario_pb2
    from google.protobuf import json_format
    base = json_format.Parse(can(0.1, 41), scenario_pb2.Scenario())

    def request(mu_s=(0.3, 0.4, 0.1), mu_r=(0.01, 0.02, 0.01), **kw):
        return h.pb.SubmitSweepRequest(kind=h.pb.SWEEP_KIND_GRID, base=base, name="t",
                                       mu_s=h.pb.ParameterGrid(start=mu_s[0], stop=mu_s[1], step=mu_s[2]),
                                       mu_r=h.pb.ParameterGrid(start=mu_r[0], stop=mu_r[1], step=mu_r[2]), **kw)

    # refused whole, the field named
    for req, code, field in ((request(mu_s=(0.4, 0.3, 0.1)), h.grpc.StatusCode.INVALID_ARGUMENT, "mu_s is an empty grid"),
                             (request(mu_r=(0.01, 0.02, 0)), h.grpc.StatusCode.INVALID_ARGUMENT, "mu_r.step"),
                             (request(mu_s=(0.1, 0.5, 0.1)), h.grpc.StatusCode.RESOURCE_EXHAUSTED,
                              "--max-sweep-runs 8")):
        try:
            slurm.SubmitSweep(req, timeout=30)
            fail("sweep accepted: %s" % field)
        except h.grpc.RpcError as e:
            check(e.code() == code and field in e.details(), "sweep refusal: %s %r" % (e.code(), e.details()))
            print("refused: %s: %s" % (e.code().name, e.details()), flush=True)
    sweeps = {}
    for name, stub in (("local", local), ("slurm", slurm)):
        t0 = time.time()
        sw = stub.SubmitSweep(request(max_concurrent=2), timeout=30).sweep
        check(sw.runs == 4 and len(sw.points) == 4, "sweep of 4 runs: %r" % sw)
        events = list(stub.WatchSweep(h.pb.WatchSweepRequest(sweep_id=sw.sweep_id), timeout=120))
        last = events[-1]
        check(last.finished and last.sweep.state == h.pb.SWEEP_STATE_SUCCEEDED,
              "%s sweep: %s %r" % (name, h.pb.SweepState.Name(last.sweep.state), list(last.sweep.failures)))
        sweeps[name] = (last.sweep, time.time() - t0, len(events))
        for i in last.sweep.run_ids:
            check(h.get(stub, i).sweep_id == sw.sweep_id, "run %s does not name its sweep" % i)
    s_local, t_local, _ = sweeps["local"]
    s_slurm, t_slurm, n_events = sweeps["slurm"]
    check(s_slurm.slurm_array_job_id != "", "the slurm sweep is no job array")
    jobs = {h.get(slurm, i).slurm_job_id for i in s_slurm.run_ids}
    check(all(j.startswith(s_slurm.slurm_array_job_id + "_") for j in jobs), "array tasks: %r" % jobs)
    for a, b in zip(s_local.run_ids, s_slurm.run_ids):
        same_results(os.path.join(local_store, "runs", a + ".h5"), os.path.join(slurm_store, "runs", b + ".h5"),
                     "sweep run local %s vs slurm %s" % (a, b))
    again = slurm.SubmitSweep(request(), timeout=30).sweep
    check(again.runs_reused == 4 and list(again.run_ids) == list(s_slurm.run_ids)
          and again.state == h.pb.SWEEP_STATE_SUCCEEDED, "reuse: %r" % again)
    listed = [x.sweep_id for x in slurm.ListSweeps(h.pb.ListSweepsRequest(), timeout=30).sweeps]
    check(s_slurm.sweep_id in listed and again.sweep_id in listed, "ListSweeps: %r" % listed)
    print("sweep: 4 runs through SubmitSweep, Slurm job array %s (at most 2 at once), bit-identical to the local "
          "executor's; wall local %.2f s, slurm %.2f s; %d WatchSweep events; submitted again: 4 of 4 reused"
          % (s_slurm.slurm_array_job_id, t_local, t_slurm, n_events), flush=True)


CALIBRATION_BASE = {"pelletModel": "sphere_equivalent",
                    "ledgeTest": {"width": 0.16, "depth": 0.06, "height": 0.20, "doorHeight": 0.16,
                                  "fillHeight": 0.11, "flowTime": 1.0},
                    "liftingCan": {"diameter": 0.20, "height": 0.16, "fillHeight": 0.13, "restTime": 0.3}}


def check_calibrate_detach(h, tmp):
    """calibrate --detach on the Slurm executor, then `sweep watch ID` from a second client."""
    base = os.path.join(tmp, "calibrate-base.json")
    with open(base, "w") as f:
        json.dump(CALIBRATION_BASE, f)
    server = ["--server", h.address("slurm")]
    p = subprocess.run([h.args.pelletdem, *server, "calibrate", "--mu-s", "0.3:0.4:0.1", "--mu-r", "0.04:0.04:0.01",
                        "--file", base, "--detach", "--json", "--max-concurrent", "2"],
                       capture_output=True, text=True, timeout=60)
    check(p.returncode == 0, "calibrate --detach: %s" % p.stderr)
    sweep_id = json.loads(p.stdout)["sweep_id"]
    t0 = time.time()
    w = subprocess.run([h.args.pelletdem, *server, "sweep", "watch", sweep_id, "--json"], capture_output=True,
                       text=True, timeout=240)
    check(w.returncode == 0, "sweep watch: %s" % w.stderr)
    table = json.loads(w.stdout)
    check(len(table["points"]) == 2 and all(isinstance(x["ledge_angle_deg"], float) and
                                            isinstance(x["lifting_can_angle_deg"], float) for x in table["points"]),
          "ranked table: %r" % table)
    text = subprocess.run([h.args.pelletdem, *server, "sweep", "get", sweep_id], capture_output=True, text=True,
                          timeout=30).stdout
    check("Calibration (paper 3.1)" in text and "best:" in text, "sweep get: %r" % text)
    print("calibrate --detach: sweep %s on a Slurm job array; `sweep watch` from a second client got the ranked "
          "table after %.1f s:" % (sweep_id, time.time() - t0), flush=True)
    print(text.rstrip(), flush=True)


PYTHON_CALIBRATION = r'''
import json, sys
import pelletdem
address, base = sys.argv[1], json.loads(sys.argv[2])
updates = []
with pelletdem.Client(address) as c:
    sweep_id = c.calibrate((0.3, 0.4, 0.1), (0.04, 0.04, 0.01), base=base, max_concurrent=2, name="python")
with pelletdem.Client(address) as second:  # another client follows it
    final = second.watch_sweep(sweep_id, callback=lambda s: updates.append(s["progress"]))
print(json.dumps({"sweep_id": sweep_id, "state": final["state"], "updates": len(updates),
                  "points": [[p["mu_s"], p.get("ledge_angle_deg"), p.get("lifting_can_angle_deg"), p["within_both"]]
                             for p in final["points"]]}))
'''


def check_calibrate_python(h, tmp):
    """The same from the Python package (python/, run from the source tree): the calibration
    submitted as a sweep by one client, followed to its ranked points by a second one."""
    env = {**os.environ, "PYTHONPATH": os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"),
           "PROTOC": h.args.protoc, "GRPC_PYTHON_PLUGIN": h.args.grpc_python_plugin}
    p = subprocess.run([sys.executable, "-c", PYTHON_CALIBRATION, h.address("slurm"), json.dumps(CALIBRATION_BASE)],
                       capture_output=True, text=True, timeout=300, env=env)
    check(p.returncode == 0, "the Python calibration: %s %s" % (p.stdout[-500:], p.stderr[-1500:]))
    out = json.loads(p.stdout.strip().splitlines()[-1])
    check(out["state"] == "SWEEP_STATE_SUCCEEDED" and out["updates"] >= 1, "Python sweep: %r" % out)
    check(len(out["points"]) == 2 and all(isinstance(x[1], float) and isinstance(x[2], float) for x in out["points"]),
          "Python ranked points: %r" % out)
    print("Python: pelletdem.Client.calibrate submitted sweep %s, a second client's watch_sweep got the ranked "
          "points %r" % (out["sweep_id"], out["points"]), flush=True)


def check_compare_detach(h, tmp):
    """compare --detach on the Slurm executor (the seven can models as one job array), then the
    comparison table from `sweep watch ID`."""
    base = os.path.join(tmp, "compare-base.json")
    with open(base, "w") as f:
        f.write(can(0.1))
    server = ["--server", h.address("slurm")]
    p = subprocess.run([h.args.pelletdem, *server, "compare", "--no-chutes", "--file", base, "--detach"],
                       capture_output=True, text=True, timeout=60)
    check(p.returncode == 0, "compare --detach: %s" % p.stderr)
    sweep_id = p.stdout.strip()
    w = subprocess.run([h.args.pelletdem, *server, "sweep", "watch", sweep_id, "--json"], capture_output=True,
                       text=True, timeout=240)
    check(w.returncode == 0, "sweep watch: %s" % w.stderr)
    rows = json.loads(w.stdout)["rows"]
    check(len(rows) == 7 and all(r["ratio_to_can"] is not None for r in rows), "comparison table: %r" % rows)
    print("compare --detach: sweep %s (7 runs, one job array); `sweep watch` ended with the 7-row table" % sweep_id,
          flush=True)


def check_cancel_and_setup(h, slurm, store, tmp):
    busy = [h.submit(slurm, can(30, seed)) for seed in (11, 12)]  # both cores
    for i in busy:
        h.wait(slurm, i, lambda r: r.state == h.pb.RUN_STATE_RUNNING, "RUNNING", 60)
    stl = os.path.join(tmp, "c.stl")
    subprocess.run([h.args.pelletdem, "chute", "export", "--type", "sloped", "--out", stl], check=True,
                   capture_output=True)
    setup = h.submit(slurm, json.dumps({"fidelity": "quick", "chute": {"type": "custom", "customStlPath": stl}}))
    pending = h.submit(slurm, can(1.0, 13))
    h.wait(slurm, pending, lambda r: r.slurm_job_id != "", "submitted", 30)
    os.remove(stl)  # the node will not find it
    time.sleep(1.0)
    check(h.get(slurm, pending).state == h.pb.RUN_STATE_QUEUED, "the third job is not pending")
    slurm.CancelRun(h.pb.CancelRunRequest(run_id=pending), timeout=30)
    r = h.finished(slurm, pending, 30)
    check(r.state == h.pb.RUN_STATE_CANCELLED, "pending job: %s %r" % (h.pb.RunState.Name(r.state), r.error))
    slurm.CancelRun(h.pb.CancelRunRequest(run_id=busy[0]), timeout=30)
    r = h.finished(slurm, busy[0], 30)
    check(r.state == h.pb.RUN_STATE_CANCELLED, "running job: %s %r" % (h.pb.RunState.Name(r.state), r.error))
    r = h.finished(slurm, setup, 60)
    check(r.state == h.pb.RUN_STATE_FAILED and "invalid set-up" in r.error and "custom_stl_path" in r.error,
          "set-up failure: %s %r" % (h.pb.RunState.Name(r.state), r.error))
    print("set-up failure: FAILED: %s" % r.error, flush=True)
    slurm.CancelRun(h.pb.CancelRunRequest(run_id=busy[1]), timeout=30)
    h.finished(slurm, busy[1], 30)
    no_temporaries(store, "after the cancels")
    import h5py
    for i in (pending, busy[0]):
        with h5py.File(os.path.join(store, "runs", i + ".h5"), "r") as f:
            state = f.attrs["state"]
            state = state.decode() if isinstance(state, bytes) else str(state)
        check(state == "CANCELLED", "file of %s says %s" % (i, state))
    print("cancel: a pending and a running job CANCELLED, their files whole, no temporaries", flush=True)


def check_kill_and_restart(h, store, extra):
    slurm = h.servers["slurm"][3]
    ids = [h.submit(slurm, can(d, 20 + k)) for k, d in enumerate((1.0, 1.0, 6.0, 6.0))]
    h.wait(slurm, ids[0], lambda r: r.state == h.pb.RUN_STATE_RUNNING, "RUNNING", 60)
    h.stop("slurm", kill=True)
    time.sleep(3.0)  # jobs go on and end while no server watches
    slurm = h.start("slurm", store, extra)
    listed = {r.run_id for r in slurm.ListRuns(h.pb.ListRunsRequest(), timeout=30).runs}
    check(set(ids) <= listed, "runs lost over the restart: %s" % (set(ids) - listed))
    states = {i: h.pb.RunState.Name(h.get(slurm, i).state) for i in ids}
    check(all(s != "RUN_STATE_INTERRUPTED" for s in states.values()), "restart shows %r" % states)
    for i in ids:
        r = h.finished(slurm, i, 120)
        check(r.state == h.pb.RUN_STATE_SUCCEEDED, "run %s after the restart: %s %r"
              % (i, h.pb.RunState.Name(r.state), r.error))
    print("kill and restart: 4 runs, none lost; right after the restart %s; all SUCCEEDED" % sorted(
        states.values()), flush=True)
    return slurm


def check_requeue(h, local, slurm, local_store, slurm_store):
    text = can(8.0, 31)
    ref = h.submit(local, text)
    run = h.submit(slurm, text)
    r = h.wait(slurm, run, lambda r: r.state == h.pb.RUN_STATE_RUNNING and r.phase == "rotate"
               and r.progress > 0.3, "in its measured phase", 120)
    subprocess.run(["scancel", "--signal=USR1", "--batch", r.slurm_job_id], check=True)
    r = h.finished(slurm, run, 180)
    check(r.state == h.pb.RUN_STATE_SUCCEEDED, "requeued run: %s %r" % (h.pb.RunState.Name(r.state), r.error))
    check(r.resumes >= 1 and r.resumed_from and not r.resumed_from.startswith("start"),
          "not resumed from a checkpoint: resumes %d, resumed_from %r" % (r.resumes, r.resumed_from))
    check(h.finished(local, ref).state == h.pb.RUN_STATE_SUCCEEDED, "local reference failed")
    same_results(os.path.join(local_store, "runs", ref + ".h5"), os.path.join(slurm_store, "runs", run + ".h5"),
                 "requeued run vs uninterrupted run")
    print("requeue: USR1 at progress %.2f, checkpoint at %s s, requeued, resumed; series equal the "
          "uninterrupted run's" % (0.3, r.resumed_from), flush=True)


def main():
    ap = argparse.ArgumentParser()
    for a in ("--pelletdemd", "--pelletdem", "--protoc", "--grpc-python-plugin", "--proto-dir"):
        ap.add_argument(a, required=True)
    args = ap.parse_args()
    conf = os.environ.get("SLURM_CONF", "")
    if not shutil.which("sbatch") or not conf or not os.path.exists(conf):
        print("SKIP: no Slurm cluster (the Slurm packages are missing, or the ctest fixture did not start "
              "deploy/slurm/local-cluster.sh)")
        return SKIP
    test_service.ARGS = args
    tmp = tempfile.mkdtemp(prefix="pelletdem-slurm-")
    test_service.generate_stubs(tmp)
    h = Harness(args, tmp)
    local_store, slurm_store = os.path.join(tmp, "local"), os.path.join(tmp, "slurm")
    slurm_extra = ["--executor", "slurm", "--slurm-poll-interval", "0.2", "--slurm-cores-per-run", "1",
                   "--threads-per-run", "1", "--max-sweep-runs", "8"]
    ok = False
    try:
        check_bad_input(args, tmp)
        local = h.start("local", local_store, ["--workers", "2", "--threads-per-run", "1", "--fixed-threads"])
        slurm = h.start("slurm", slurm_store, slurm_extra)
        check_same_results(h, local, slurm, local_store, slurm_store)
        check_sweeps(h, local, slurm, local_store, slurm_store)
        check_calibrate_detach(h, tmp)
        check_calibrate_python(h, tmp)
        check_compare_detach(h, tmp)
        check_cancel_and_setup(h, slurm, slurm_store, tmp)
        slurm = check_kill_and_restart(h, slurm_store, slurm_extra)
        check_requeue(h, local, slurm, local_store, slurm_store)
        ok = True
    finally:
        for name in list(h.servers):
            h.stop(name)
        if not ok:
            for name in ("local", "slurm"):
                path = os.path.join(tmp, name + ".log")
                if os.path.exists(path):
                    print("---- %s log (tail)" % name)
                    print("".join(open(path).readlines()[-40:]))
            for log in sorted(glob.glob(os.path.join(slurm_store, "jobs", "*.log")))[-3:]:
                print("---- " + log)
                print("".join(open(log).readlines()[-10:]))
        shutil.rmtree(tmp, ignore_errors=True)
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
