#!/usr/bin/env python3
"""Load benchmark of pelletdemd: 32 concurrent WatchRun streams on one run plus 100
queued submissions; GetRun latency while two runs compute, and the server's memory.

What it does, in order:
  1. generates the Python stubs of proto/pelletdem/v1 with Debian's protoc + grpc_python_plugin
     (python3-grpcio; run it with /usr/bin/python3, not a Python without grpc);
  2. starts pelletdemd on 127.0.0.1:0 with a temporary store, --workers 2, --threads-per-run 1,
     --max-queue QUEUED+16, and samples its /proc/PID/status (VmRSS, VmHWM, Threads) and
     /proc/PID/stat CPU time every second from then on;
  3. submits two compute-bound tumbling-can runs (--scenario) and waits until both are RUNNING;
  4. opens --watchers WatchRun streams on the first run (one thread each, one shared channel),
     counting the messages each receives and the longest gap between two of them;
  5. submits --queued more runs (--queued-scenario; they wait for a worker), timing each
     SubmitRun;
  6. for --seconds, --getrun-threads client threads call GetRun in a loop (round robin over the
     two running runs and one queued run, --getrun-interval pause between calls) and record
     every call's latency; ListRuns is timed once before and once after the window;
  7. cancels one queued run and the second compute run (timing how long the running one takes to
     reach CANCELLED), then sends SIGTERM with the rest still queued/running and the watchers
     attached: how long until every watcher has its FINISHED event and the process has exited,
     and with which status;
  8. restarts pelletdemd on the same store once and checks that every run is now terminal
     (INTERRUPTED or CANCELLED), then stops it again (--no-restart-check skips this).

Prints a table; --json FILE writes the raw numbers (every latency, every memory sample).

  /usr/bin/python3 bench/load/load_bench.py --pelletdemd build/server/pelletdemd \
      --seconds 30 --json /tmp/load.json
"""
import argparse
import json
import math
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
ROOT = os.path.dirname(os.path.dirname(HERE))

# Compute-bound: the paper's tumbling can with the default 0.5 kg fill, 60 s of rotation (several
# minutes of wall time on one core), so both runs compute during the whole measurement.
DEFAULT_SCENARIO = '{"tumblingCan": {}, "pelletModel": "simple", "duration": 60}'
# The queued runs never start while the two above compute; they are small so that the benchmark
# does not depend on them otherwise.
DEFAULT_QUEUED = ('{"tumblingCan": {}, "pelletModel": "simple", "timeStep": 1e-5, '
                  '"settleTime": 0.05, "duration": 0.1, "steadyStart": 0.02, "sampleMass": 0.1}')

pb = pbg = grpc = None  # service_pb2, service_pb2_grpc, grpc (imported after stub generation)


# ------------------------------------------------------------------------------------------ util

def generate_stubs(args, out):
    gen = os.path.join(out, "gen")
    os.makedirs(gen)
    plugin = shutil.which(args.grpc_python_plugin)  # protoc wants a path for --plugin
    protoc = shutil.which(args.protoc)
    if not plugin or not protoc:
        sys.exit("load_bench: needs protoc and grpc_python_plugin (Debian: protobuf-compiler, "
                 "protobuf-compiler-grpc); not found: %s" % (args.protoc if not protoc else
                                                             args.grpc_python_plugin))
    subprocess.run(
        [protoc, "-I", args.proto_dir, "--python_out=" + gen, "--grpc_out=" + gen,
         "--plugin=protoc-gen-grpc=" + os.path.abspath(plugin),
         "pelletdem/v1/scenario.proto", "pelletdem/v1/service.proto"],
        check=True)
    sys.path.insert(0, gen)
    global pb, pbg, grpc
    try:
        import grpc as grpc_mod
    except ImportError:
        sys.exit("load_bench: this Python (%s) has no grpc module; run it with /usr/bin/python3 "
                 "(Debian's python3-grpcio)" % sys.executable)
    grpc = grpc_mod
    from pelletdem.v1 import service_pb2, service_pb2_grpc
    pb, pbg = service_pb2, service_pb2_grpc


def percentile(values, q):
    """Nearest-rank percentile of a list (q in 0..100); None for an empty list."""
    if not values:
        return None
    v = sorted(values)
    k = max(0, min(len(v) - 1, math.ceil(q / 100.0 * len(v)) - 1))
    return v[k]


def lat_stats(seconds):
    ms = [s * 1000.0 for s in seconds]
    if not ms:
        return {"count": 0}
    return {"count": len(ms), "p50_ms": percentile(ms, 50), "p90_ms": percentile(ms, 90),
            "p99_ms": percentile(ms, 99), "max_ms": max(ms), "mean_ms": sum(ms) / len(ms)}


def state_name(s):
    return pb.RunState.Name(s).replace("RUN_STATE_", "")


CLK_TCK = os.sysconf("SC_CLK_TCK")


def read_proc(pid):
    """(VmRSS kB, VmHWM kB, threads, cpu seconds) of a live process; None once it is gone."""
    try:
        with open("/proc/%d/status" % pid) as f:
            status = f.read()
        with open("/proc/%d/stat" % pid) as f:
            stat = f.read()
    except OSError:
        return None
    vals = {}
    for key in ("VmRSS", "VmHWM", "Threads"):
        m = re.search(r"^%s:\s+(\d+)" % key, status, re.M)
        vals[key] = int(m.group(1)) if m else None
    if vals["VmRSS"] is None:  # a zombie: exited, not yet reaped
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
    cpu = (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime
    return vals["VmRSS"], vals["VmHWM"], vals["Threads"], cpu


class Sampler(threading.Thread):
    """/proc samples of the server every `interval` seconds, with event marks."""

    def __init__(self, pid, t0, interval=1.0):
        super().__init__(daemon=True)
        self.pid, self.t0, self.interval = pid, t0, interval
        self.samples = []  # dicts t, rss_kb, hwm_kb, threads, cpu_s
        self.stop_ev = threading.Event()
        self.lock = threading.Lock()

    def sample(self):
        r = read_proc(self.pid)
        if r is None:
            return None
        s = {"t": time.monotonic() - self.t0, "rss_kb": r[0], "hwm_kb": r[1], "threads": r[2],
             "cpu_s": r[3]}
        with self.lock:
            self.samples.append(s)
        return s

    def run(self):
        while not self.stop_ev.is_set():
            if self.sample() is None:
                return
            self.stop_ev.wait(self.interval)


class Watcher(threading.Thread):
    """One WatchRun stream; counts messages by type and the gaps between them."""

    def __init__(self, idx, stub, run_id):
        super().__init__(daemon=True, name="watch-%d" % idx)
        self.idx, self.stub, self.run_id = idx, stub, run_id
        self.lock = threading.Lock()
        self.count = 0
        self.by_type = {}
        self.times = []  # monotonic arrival of every message
        self.first_latency = None
        self.error = None  # (code, details) of a broken stream
        self.finished = None  # final state name of the FINISHED event
        self.ended_at = None
        self.call = None
        self.last_index = -1
        self.index_errors = 0  # a SAMPLE whose index is not last + 1

    def run(self):
        start = time.monotonic()
        try:
            self.call = self.stub.WatchRun(pb.WatchRunRequest(run_id=self.run_id))
            for ev in self.call:
                now = time.monotonic()
                with self.lock:
                    if self.first_latency is None:
                        self.first_latency = now - start
                    self.count += 1
                    self.times.append(now)
                    t = pb.WatchEventType.Name(ev.type).replace("WATCH_EVENT_TYPE_", "")
                    self.by_type[t] = self.by_type.get(t, 0) + 1
                    if ev.type == pb.WATCH_EVENT_TYPE_SAMPLE:
                        if ev.sample_index != self.last_index + 1:
                            self.index_errors += 1
                        self.last_index = ev.sample_index
                    if ev.type == pb.WATCH_EVENT_TYPE_FINISHED:
                        self.finished = state_name(ev.run.state)
        except grpc.RpcError as e:
            with self.lock:
                self.error = (e.code().name, e.details())
        except Exception as e:  # noqa: BLE001  a client-side failure is a result too
            with self.lock:
                self.error = ("CLIENT", repr(e))
        self.ended_at = time.monotonic()

    def between(self, a, b):
        """Messages received in [a, b) and the longest gap between messages in that window
        (the window's edges count as message times)."""
        with self.lock:
            ts = [t for t in self.times if a <= t < b]
        edges = [a] + ts + [b]
        gap, at = max((y - x, x) for x, y in zip(edges, edges[1:]))
        return len(ts), gap, at


# ------------------------------------------------------------------------------------------ main

STARTED = []  # every pelletdemd started, killed on the way out if still running


def start_server(args, store, log_path, max_queue):
    log = open(log_path, "a")
    proc = subprocess.Popen(
        [args.pelletdemd, "--listen", "127.0.0.1:0", "--store", store, "--workers",
         str(args.workers), "--threads-per-run", "1", "--max-queue", str(max_queue)],
        stdout=subprocess.PIPE, stderr=log, text=True)
    STARTED.append(proc)
    line = proc.stdout.readline()
    m = re.match(r"listening on (127\.0\.0\.1:\d+)", line)
    if not m:
        proc.kill()
        proc.wait()
        log.close()
        raise RuntimeError("pelletdemd did not start: %r (log %s)" % (line, log_path))
    return proc, log, m.group(1)


def stop_server(proc, timeout=30):
    t = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        rc = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = "killed after %d s" % timeout
        proc.wait()
    return rc, time.monotonic() - t


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pelletdemd", default=os.path.join(ROOT, "build/server/pelletdemd"))
    p.add_argument("--protoc", default="protoc")
    p.add_argument("--grpc-python-plugin", default="grpc_python_plugin")
    p.add_argument("--proto-dir", default=os.path.join(ROOT, "proto"))
    p.add_argument("--seconds", type=float, default=30.0, help="GetRun measurement window")
    p.add_argument("--watchers", type=int, default=32)
    p.add_argument("--queued", type=int, default=100)
    p.add_argument("--workers", type=int, default=2, help="pelletdemd --workers (= compute runs)")
    p.add_argument("--getrun-threads", type=int, default=2)
    p.add_argument("--getrun-interval", type=float, default=0.005,
                   help="s of pause after each GetRun of a thread (0: closed loop)")
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, help="JSON of the compute runs")
    p.add_argument("--queued-scenario", default=DEFAULT_QUEUED, help="JSON of the queued runs")
    p.add_argument("--json", help="write the raw numbers here")
    p.add_argument("--keep", action="store_true", help="keep the temporary folder (store, log)")
    p.add_argument("--no-restart-check", action="store_true")
    args = p.parse_args()

    tmp = tempfile.mkdtemp(prefix="pelletdem-load-")
    generate_stubs(args, tmp)
    store = os.path.join(tmp, "store")
    log_path = os.path.join(tmp, "pelletdemd.log")
    max_queue = args.queued + 16
    res = {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "config": vars(args).copy(),
           "max_queue": max_queue, "cores": os.cpu_count(), "problems": []}
    problems = res["problems"]
    with open("/proc/loadavg") as f:
        res["loadavg_start"] = f.read().split()[:3]

    t0 = time.monotonic()
    marks = {}

    def mark(name):
        marks[name] = time.monotonic() - t0

    proc, log, address = start_server(args, store, log_path, max_queue)
    res["address"] = address
    sampler = Sampler(proc.pid, t0)
    sampler.sample()
    mark("server_up")
    sampler.start()

    channel = grpc.insecure_channel(address)
    grpc.channel_ready_future(channel).result(timeout=20)
    stub = pbg.SimulationServiceStub(channel)
    wchannel = grpc.insecure_channel(address)  # the watchers' own connection
    wstub = pbg.SimulationServiceStub(wchannel)
    rss_idle = sampler.sample()

    # 3. the compute runs
    compute = []
    for _ in range(args.workers):
        r = stub.SubmitRun(pb.SubmitRunRequest(scenario_json=args.scenario), timeout=30).run
        compute.append(r.run_id)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        states = [stub.GetRun(pb.GetRunRequest(run_id=i), timeout=10).run.state for i in compute]
        if all(s == pb.RUN_STATE_RUNNING for s in states):
            break
        time.sleep(0.2)
    else:
        problems.append("compute runs not RUNNING after 60 s: %s" % [state_name(s) for s in states])
    mark("compute_running")
    res["compute_runs"] = compute

    # 4. the watchers
    watchers = [Watcher(i, wstub, compute[0]) for i in range(args.watchers)]
    for w in watchers:
        w.start()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(w.first_latency is None and w.error is None
                                              for w in watchers):
        time.sleep(0.05)
    mark("watchers_open")
    rss_watchers = sampler.sample()

    # 5. the queued submissions
    sub_lat, sub_err, queued = [], {}, []
    for _ in range(args.queued):
        t = time.monotonic()
        try:
            r = stub.SubmitRun(pb.SubmitRunRequest(scenario_json=args.queued_scenario), timeout=30).run
            sub_lat.append(time.monotonic() - t)
            queued.append(r.run_id)
        except grpc.RpcError as e:
            sub_err[e.code().name] = sub_err.get(e.code().name, 0) + 1
    mark("queued_submitted")
    rss_queued = sampler.sample()
    if sub_err:
        problems.append("queued submissions refused: %s" % sub_err)

    def list_counts():
        t = time.monotonic()
        runs = stub.ListRuns(pb.ListRunsRequest(), timeout=30).runs
        dt = time.monotonic() - t
        counts = {}
        for r in runs:
            counts[state_name(r.state)] = counts.get(state_name(r.state), 0) + 1
        return counts, dt

    res["list_before"], res["listruns_before_s"] = list_counts()

    # 6. the GetRun window
    targets = compute + queued[:1]
    lat = {i: [] for i in targets}
    all_lat, get_err = [], {}
    lat_lock = threading.Lock()
    stop_get = threading.Event()
    resp_bytes = {}

    def getrun_loop(k):
        n = k
        while not stop_get.is_set():
            rid = targets[n % len(targets)]
            n += 1
            t = time.monotonic()
            try:
                r = stub.GetRun(pb.GetRunRequest(run_id=rid), timeout=30)
                dt = time.monotonic() - t
                with lat_lock:
                    lat[rid].append(dt)
                    all_lat.append((t - t0, dt))
                    resp_bytes[rid] = r.ByteSize()
            except grpc.RpcError as e:
                with lat_lock:
                    get_err[e.code().name] = get_err.get(e.code().name, 0) + 1
            if args.getrun_interval > 0:
                stop_get.wait(args.getrun_interval)

    cpu_a = read_proc(proc.pid)[3]
    win_a = time.monotonic()
    mark("window_start")
    phases_start = {i: stub.GetRun(pb.GetRunRequest(run_id=i), timeout=10).run for i in compute}
    threads = [threading.Thread(target=getrun_loop, args=(k,), daemon=True)
               for k in range(args.getrun_threads)]
    for th in threads:
        th.start()
    time.sleep(args.seconds)
    stop_get.set()
    for th in threads:
        th.join(timeout=60)
    win_b = time.monotonic()
    mark("window_end")
    cpu_b = read_proc(proc.pid)[3]
    rss_end = sampler.sample()
    phases_end = {i: stub.GetRun(pb.GetRunRequest(run_id=i), timeout=10).run for i in compute}
    res["list_after"], res["listruns_after_s"] = list_counts()
    if get_err:
        problems.append("GetRun errors: %s" % get_err)
    for i in compute:
        if phases_end[i].state != pb.RUN_STATE_RUNNING:
            problems.append("compute run %s was %s at the end of the window, not RUNNING"
                            % (i, state_name(phases_end[i].state)))

    res["getrun"] = lat_stats([d for _, d in all_lat])
    res["getrun"]["errors"] = get_err
    res["getrun"]["per_second"] = len(all_lat) / (win_b - win_a)
    res["getrun_by_target"] = {
        i: dict(lat_stats(lat[i]), role=("watched compute" if i == compute[0] else
                                         "compute" if i in compute else "queued"),
                response_bytes=resp_bytes.get(i)) for i in targets}
    res["getrun_raw"] = all_lat
    res["submit"] = lat_stats(sub_lat)
    res["submit"]["errors"] = sub_err
    res["submit_raw"] = sub_lat
    res["server_cpu_window_s"] = cpu_b - cpu_a
    res["window_s"] = win_b - win_a
    res["compute_progress"] = {
        i: {"phase_start": phases_start[i].phase, "phase_end": phases_end[i].phase,
            "simulated_time_start": phases_start[i].simulated_time,
            "simulated_time_end": phases_end[i].simulated_time,
            "samples_end": phases_end[i].samples, "progress_end": phases_end[i].progress}
        for i in compute}

    wstats = []
    for w in watchers:
        n, gap, at = w.between(win_a, win_b)
        with w.lock:
            wstats.append({"idx": w.idx, "total": w.count, "window": n, "max_gap_s": gap,
                           "max_gap_from_s": at - t0,
                           "first_latency_s": w.first_latency, "by_type": dict(w.by_type),
                           "error": w.error, "index_errors": w.index_errors})
    res["watchers_window"] = wstats
    broken = [s for s in wstats if s["error"]]
    if broken:
        problems.append("%d watcher streams broke during the window: %s"
                        % (len(broken), broken[0]["error"]))
    if any(s["index_errors"] for s in wstats):
        problems.append("a watcher saw SAMPLE indices out of order")

    # 7. cancel, then SIGTERM
    t = time.monotonic()
    try:
        stub.CancelRun(pb.CancelRunRequest(run_id=queued[-1]), timeout=30)
        res["cancel_queued_s"] = time.monotonic() - t
        st = stub.GetRun(pb.GetRunRequest(run_id=queued[-1]), timeout=10).run.state
        if st != pb.RUN_STATE_CANCELLED:
            problems.append("cancelled queued run is %s" % state_name(st))
    except (grpc.RpcError, IndexError) as e:
        problems.append("CancelRun of a queued run: %r" % e)
    t = time.monotonic()
    try:
        stub.CancelRun(pb.CancelRunRequest(run_id=compute[-1]), timeout=30)
        res["cancel_running_rpc_s"] = time.monotonic() - t
        while time.monotonic() - t < 30:
            st = stub.GetRun(pb.GetRunRequest(run_id=compute[-1]), timeout=10).run.state
            if st != pb.RUN_STATE_RUNNING:
                break
            time.sleep(0.02)
        res["cancel_running_s"] = time.monotonic() - t
        res["cancel_running_state"] = state_name(st)
    except grpc.RpcError as e:
        problems.append("CancelRun of a running run: %r" % e)

    before_term = {w.idx: w.count for w in watchers}
    sampler.sample()
    mark("sigterm")
    t_term = time.monotonic()
    wall_term = time.time()
    proc.send_signal(signal.SIGTERM)
    try:
        rc = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        problems.append("pelletdemd still running 60 s after SIGTERM; killed")
        proc.kill()
        rc = proc.wait()
    res["shutdown_exit_s"] = time.monotonic() - t_term
    res["shutdown_rc"] = rc
    sampler.stop_ev.set()
    if rc != 0:
        problems.append("pelletdemd exited with status %s after SIGTERM" % rc)
    for w in watchers:
        w.join(timeout=10)
    ends = [w.ended_at - t_term for w in watchers if w.ended_at]
    res["watchers_end"] = {
        "finished_states": {}, "errors": {}, "last_stream_end_s": max(ends) if ends else None,
        "still_open": sum(1 for w in watchers if w.is_alive()),
        "after_sigterm_messages": [w.count - before_term[w.idx] for w in watchers],
        "totals": [w.count for w in watchers]}
    for w in watchers:
        if w.finished:
            d = res["watchers_end"]["finished_states"]
            d[w.finished] = d.get(w.finished, 0) + 1
        if w.error:
            d = res["watchers_end"]["errors"]
            d[w.error[0]] = d.get(w.error[0], 0) + 1
    no_fin = sum(1 for w in watchers if not w.finished)
    if no_fin:
        problems.append("%d of %d watchers got no FINISHED event at shutdown" % (no_fin, len(watchers)))
    channel.close()
    wchannel.close()
    log.close()

    with sampler.lock:
        mem = list(sampler.samples)
    res["memory_raw"] = mem
    res["memory"] = {
        "rss_start_mb": rss_idle["rss_kb"] / 1024,
        "rss_after_watchers_mb": rss_watchers["rss_kb"] / 1024,
        "rss_after_queued_mb": rss_queued["rss_kb"] / 1024,
        "rss_end_mb": rss_end["rss_kb"] / 1024,
        "rss_peak_sampled_mb": max(s["rss_kb"] for s in mem) / 1024,
        "hwm_mb": max(s["hwm_kb"] for s in mem) / 1024,
        "threads_max": max(s["threads"] for s in mem),
    }
    win = [s for s in mem if marks["window_start"] <= s["t"] <= marks["window_end"] + 0.5]
    if win:
        res["memory"]["rss_peak_window_mb"] = max(s["rss_kb"] for s in win) / 1024
    # growth over the window's second half (the first seconds hold the runs' own warm-up)
    half = [s for s in win if s["t"] >= (marks["window_start"] + marks["window_end"]) / 2]
    if len(half) >= 2 and half[-1]["t"] - half[0]["t"] >= 5:  # too noisy on shorter spans
        res["memory"]["rss_growth_second_half_mb_per_min"] = (
            (half[-1]["rss_kb"] - half[0]["rss_kb"]) / 1024 / (half[-1]["t"] - half[0]["t"]) * 60)
    res["marks"] = marks
    with open("/proc/loadavg") as f:
        res["loadavg_end"] = f.read().split()[:3]
    with open(log_path) as f:
        logtext = f.read()
    res["log_errors"] = [l for l in logtext.splitlines() if " error " in l][:20]
    # the shutdown's phases from the log's (local time) stamps, relative to the SIGTERM
    first_life = logtext.split(" info stopped", 1)[0].splitlines()
    def stamp(line):
        try:
            return time.mktime(time.strptime(line[:19], "%Y-%m-%dT%H:%M:%S")) + float(line[19:23])
        except ValueError:
            return None
    ends = [stamp(l) for l in first_life if "INTERRUPTED after" in l]
    stopped = [stamp(l) for l in logtext.splitlines() if l.endswith(" info stopped")]
    res["shutdown_log"] = {
        "runs_stored_interrupted_s": (max(ends) - wall_term) if ends and None not in ends else None,
        "stopped_logged_s": (stopped[0] - wall_term) if stopped and stopped[0] else None}
    res["log_warnings"] = sum(1 for l in logtext.splitlines() if " warning " in l or " warn " in l)
    if res["log_errors"]:
        problems.append("%d error lines in the server log, first: %s"
                        % (len(res["log_errors"]), res["log_errors"][0]))

    # 8. restart on the same store: every run must now be terminal
    if not args.no_restart_check:
        t = time.monotonic()
        proc2, log2, address2 = start_server(args, store, log_path, max_queue)
        res["restart_listen_s"] = time.monotonic() - t
        ch = grpc.insecure_channel(address2)
        grpc.channel_ready_future(ch).result(timeout=20)
        runs = pbg.SimulationServiceStub(ch).ListRuns(pb.ListRunsRequest(), timeout=30).runs
        counts = {}
        for r in runs:
            counts[state_name(r.state)] = counts.get(state_name(r.state), 0) + 1
        res["after_restart"] = counts
        ch.close()
        rc2, dt2 = stop_server(proc2)
        log2.close()
        res["restart_stop"] = {"rc": rc2, "s": dt2}
        bad = {k: v for k, v in counts.items() if k not in ("INTERRUPTED", "CANCELLED")}
        if bad or sum(counts.values()) != len(compute) + len(queued):
            problems.append("after a restart the store holds %s (expected %d INTERRUPTED or "
                            "CANCELLED runs)" % (counts, len(compute) + len(queued)))

    report(res)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
        print("raw numbers: %s" % args.json)
    if args.keep:
        print("kept %s (store, pelletdemd.log)" % tmp)
    else:
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if problems else 0


def fmt(x, nd=1):
    return "-" if x is None else ("%.*f" % (nd, x))


def report(res):
    c = res["config"]
    print()
    print("pelletdemd load benchmark: %d watchers on one run, %d queued submissions, "
          "%d compute runs, GetRun for %.0f s from %d threads (%s cores, load %s -> %s)"
          % (c["watchers"], c["queued"], c["workers"], res["window_s"], c["getrun_threads"],
             res["cores"], " ".join(res["loadavg_start"]), " ".join(res["loadavg_end"])))
    print("times t are from the server's start; the GetRun window is t=%.1f..%.1f s"
          % (res["marks"]["window_start"], res["marks"]["window_end"]))
    print()
    print("| measure | count | p50 ms | p90 ms | p99 ms | max ms |")
    print("|---|---|---|---|---|---|")
    g = res["getrun"]
    print("| GetRun, all (%.0f calls/s) | %d | %s | %s | %s | %s |"
          % (g.get("per_second", 0), g["count"], fmt(g.get("p50_ms"), 2), fmt(g.get("p90_ms"), 2),
             fmt(g.get("p99_ms"), 2), fmt(g.get("max_ms"), 2)))
    for rid, s in res["getrun_by_target"].items():
        print("| GetRun, %s run (%s B) | %d | %s | %s | %s | %s |"
              % (s["role"], s.get("response_bytes"), s["count"], fmt(s.get("p50_ms"), 2),
                 fmt(s.get("p90_ms"), 2), fmt(s.get("p99_ms"), 2), fmt(s.get("max_ms"), 2)))
    s = res["submit"]
    print("| SubmitRun, queued runs | %d | %s | %s | %s | %s |"
          % (s["count"], fmt(s.get("p50_ms"), 2), fmt(s.get("p90_ms"), 2), fmt(s.get("p99_ms"), 2),
             fmt(s.get("max_ms"), 2)))
    print()
    ws = res["watchers_window"]
    win = [w["window"] for w in ws]
    gaps = [w["max_gap_s"] for w in ws]
    first = [w["first_latency_s"] for w in ws if w["first_latency_s"] is not None]
    print("| watchers (%d) | value |" % len(ws))
    print("|---|---|")
    print("| messages in the window per watcher, min / mean / max | %d / %.1f / %d |"
          % (min(win), sum(win) / len(win), max(win)))
    print("| messages per watcher, whole stream, min / max | %d / %d |"
          % (min(res["watchers_end"]["totals"]), max(res["watchers_end"]["totals"])))
    types = {}
    for w in ws:
        for k, v in w["by_type"].items():
            types[k] = types.get(k, 0) + v
    print("| message types up to the window's end, all watchers | %s |"
          % ", ".join("%s %d" % kv for kv in sorted(types.items())))
    worst = max(ws, key=lambda w: w["max_gap_s"])
    print("| longest gap between two messages in the window, worst watcher | %.2f s (from t=%.1f s) |"
          % (worst["max_gap_s"], worst["max_gap_from_s"]))
    print("| the same, median over the watchers | %.2f s |" % percentile(gaps, 50))
    print("| time to the first message, max | %s ms |" % fmt(max(first) * 1000 if first else None))
    print("| streams broken during the window | %d |" % sum(1 for w in ws if w["error"]))
    e = res["watchers_end"]
    print("| at SIGTERM: FINISHED events / errors / still open | %s / %s / %d |"
          % (e["finished_states"] or "none", e["errors"] or "none", e["still_open"]))
    print()
    m = res["memory"]
    print("| server | value |")
    print("|---|---|")
    print("| VmRSS idle / +watchers / +%d queued / window end | %.1f / %.1f / %.1f / %.1f MB |"
          % (c["queued"], m["rss_start_mb"], m["rss_after_watchers_mb"], m["rss_after_queued_mb"],
             m["rss_end_mb"]))
    print("| VmRSS peak in the window / whole life (1 s samples) / VmHWM | %s / %.1f / %.1f MB |"
          % (fmt(m.get("rss_peak_window_mb")), m["rss_peak_sampled_mb"], m["hwm_mb"]))
    if "rss_growth_second_half_mb_per_min" in m:
        print("| VmRSS growth over the window's second half | %+.2f MB/min |"
              % m["rss_growth_second_half_mb_per_min"])
    print("| threads, max | %d |" % m["threads_max"])
    print("| CPU in the window | %.1f s of %.1f s (%.0f %% of one core) |"
          % (res["server_cpu_window_s"], res["window_s"], 100 * res["server_cpu_window_s"] / res["window_s"]))
    print("| ListRuns before / after the window | %s (%.0f ms) / %s (%.0f ms) |"
          % (res["list_before"], res["listruns_before_s"] * 1000, res["list_after"],
             res["listruns_after_s"] * 1000))
    for rid, p in res["compute_progress"].items():
        print("| compute run %s in the window | %s %.3f s -> %s %.3f s simulated, %d samples |"
              % (rid, p["phase_start"], p["simulated_time_start"], p["phase_end"],
                 p["simulated_time_end"], p["samples_end"]))
    print("| CancelRun: queued run / running run until not RUNNING | %s ms / %s ms (%s) |"
          % (fmt(res.get("cancel_queued_s", 0) * 1000), fmt(res.get("cancel_running_s", 0) * 1000),
             res.get("cancel_running_state")))
    sl = res.get("shutdown_log", {})
    print("| SIGTERM: running runs stored INTERRUPTED (log) / last watcher stream end / "
          "'stopped' (log) / process exit, status | %s s / %s s / %s s / %.2f s, %s |"
          % (fmt(sl.get("runs_stored_interrupted_s"), 2), fmt(e["last_stream_end_s"], 2),
             fmt(sl.get("stopped_logged_s"), 2), res["shutdown_exit_s"], res["shutdown_rc"]))
    if "after_restart" in res:
        print("| after a restart on the store | %s (listening after %.2f s) |"
              % (res["after_restart"], res["restart_listen_s"]))
    print()
    if res["problems"]:
        print("PROBLEMS:")
        for pr in res["problems"]:
            print("  - " + pr)
    else:
        print("no problems found")


if __name__ == "__main__":
    try:
        sys.exit(main())
    finally:
        for server in STARTED:  # a benchmark that failed half-way leaves no server behind
            if server.poll() is None:
                server.kill()
                server.wait()
