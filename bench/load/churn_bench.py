#!/usr/bin/env python3
"""Long load benchmark of pelletdemd: many concurrent clients that submit small runs,
watch each to its end, then get it and its time series, over and over for --seconds (a few
minutes); the server's memory (VmRSS) every second gives the memory curve.

Each client thread loops: SubmitRun (--scenario, a small tumbling can that finishes in well under
a second) -> WatchRun until FINISHED -> GetRun -> GetTimeSeries -> ListRuns (every
--list-every loops; the newest --page-size runs, as a client showing a list would ask).
Every call's latency is recorded by kind; the runs finished per second, the watch streams' event
counts, errors by code and the RSS curve are reported. A flat memory curve is the claim to
check: the server keeps finished runs' series on disk, not in memory (only running runs' samples
and a small record per run stay resident).

  /usr/bin/python3 bench/load/churn_bench.py --pelletdemd build/server/pelletdemd \
      --clients 16 --seconds 180 --csv /tmp/churn-memory.csv --png /tmp/churn-memory.png

(The stubs are generated with Debian's protoc + grpc_python_plugin, as load_bench.py does.)
"""
import argparse
import json
import os
import random
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import load_bench as lb  # noqa: E402  (stubs, /proc sampler, percentiles, server start/stop)

SMALL = ('{"tumblingCan": {}, "pelletModel": "simple", "timeStep": 1e-5, "settleTime": 0.02, '
         '"duration": 0.05, "steadyStart": 0.01, "outputInterval": 0.005, "sampleMass": 0.05}')


class Client(threading.Thread):
    def __init__(self, idx, stub, scenario, stop_at, list_every=10, page_size=100):
        super().__init__(daemon=True, name="client-%d" % idx)
        self.idx, self.stub, self.scenario, self.stop_at = idx, stub, scenario, stop_at
        self.list_every, self.page_size = list_every, page_size
        self.fixed = []  # --fixed-runs: run ids to read instead of submitting
        self.lat = {"SubmitRun": [], "WatchRun": [], "GetRun": [], "GetTimeSeries": [], "ListRuns": []}
        self.errors = {}
        self.runs = 0
        self.events = 0
        self.samples_mismatch = 0
        self.finished_at = []  # monotonic time of each run's FINISHED event

    def timed(self, kind, fn):
        t = time.monotonic()
        try:
            return fn()
        except lb.grpc.RpcError as e:
            self.errors[e.code().name] = self.errors.get(e.code().name, 0) + 1
            return None
        finally:
            self.lat[kind].append(time.monotonic() - t)

    def run(self):
        loop = 0
        rng = random.Random(self.idx)
        while time.monotonic() < self.stop_at:
            loop += 1
            if self.fixed:  # read-only load on the runs made beforehand
                rid = rng.choice(self.fixed)
            else:
                r = self.timed("SubmitRun", lambda: self.stub.SubmitRun(
                    lb.pb.SubmitRunRequest(scenario_json=self.scenario), timeout=30))
                if r is None:
                    time.sleep(0.05)
                    continue
                rid = r.run.run_id

            def watch():
                n, fin = 0, None
                for ev in self.stub.WatchRun(lb.pb.WatchRunRequest(run_id=rid), timeout=300):
                    n += 1
                    if ev.type == lb.pb.WATCH_EVENT_TYPE_FINISHED:
                        fin = ev.run
                return n, fin

            w = self.timed("WatchRun", watch)
            if w is None:
                continue
            self.events += w[0]
            self.finished_at.append(time.monotonic())
            g = self.timed("GetRun", lambda: self.stub.GetRun(lb.pb.GetRunRequest(run_id=rid), timeout=30))
            ts = self.timed("GetTimeSeries", lambda: self.stub.GetTimeSeries(
                lb.pb.GetTimeSeriesRequest(run_id=rid), timeout=30))
            if g is not None and ts is not None and (g.run.samples != ts.total or len(ts.samples) != ts.total):
                self.samples_mismatch += 1
            if self.list_every and loop % self.list_every == 0:
                self.timed("ListRuns", lambda: self.stub.ListRuns(lb.pb.ListRunsRequest(page_size=self.page_size),
                                                                  timeout=60))
            self.runs += 1


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pelletdemd", default=os.path.join(lb.ROOT, "build/server/pelletdemd"))
    p.add_argument("--protoc", default="protoc")
    p.add_argument("--grpc-python-plugin", default="grpc_python_plugin")
    p.add_argument("--proto-dir", default=os.path.join(lb.ROOT, "proto"))
    p.add_argument("--clients", type=int, default=16)
    p.add_argument("--seconds", type=float, default=180.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scenario", default=SMALL)
    p.add_argument("--list-every", type=int, default=10, help="ListRuns every N loops of a client (0: never)")
    p.add_argument("--page-size", type=int, default=100, help="ListRuns page_size (0: every run in one answer)")
    p.add_argument("--fixed-runs", type=int, default=0,
                   help="submit this many runs first, then only watch / get / list them (no new runs: the memory "
                        "curve of a read load)")
    p.add_argument("--csv", help="memory curve: t_s, rss_mb, hwm_mb, threads, cpu_s, runs_finished")
    p.add_argument("--png", help="memory curve plotted (matplotlib)")
    p.add_argument("--json", help="raw numbers")
    args = p.parse_args()
    tmp = tempfile.mkdtemp(prefix="pelletdem-churn-")
    lb.generate_stubs(args, tmp)
    store = os.path.join(tmp, "store")
    proc, log, address = lb.start_server(args, store, os.path.join(tmp, "pelletdemd.log"),
                                         max(4 * args.clients, args.fixed_runs + 16))
    t0 = time.monotonic()
    sampler = lb.Sampler(proc.pid, t0)
    sampler.start()
    channel = lb.grpc.insecure_channel(address)
    lb.grpc.channel_ready_future(channel).result(timeout=20)
    stub = lb.pbg.SimulationServiceStub(channel)
    fixed = []
    if args.fixed_runs:
        for _ in range(args.fixed_runs):
            fixed.append(stub.SubmitRun(lb.pb.SubmitRunRequest(scenario_json=args.scenario), timeout=30).run.run_id)
        for rid in fixed:  # all finished before the load starts
            for _ in stub.WatchRun(lb.pb.WatchRunRequest(run_id=rid), timeout=600):
                pass
        print("churn: %d runs made and finished in %.0f s; read-only load from now on"
              % (len(fixed), time.monotonic() - t0))
    stop_at = time.monotonic() + args.seconds
    clients = [Client(k, stub, args.scenario, stop_at, args.list_every, args.page_size) for k in range(args.clients)]
    for c in clients:
        c.fixed = fixed
    for c in clients:
        c.start()
    for c in clients:
        c.join()
    t_end = time.monotonic() - t0
    sampler.stop_ev.set()
    sampler.join()
    rc, stop_s = lb.stop_server(proc)
    log.close()
    channel.close()

    lat = {k: lb.lat_stats(sum((c.lat[k] for c in clients), [])) for k in clients[0].lat}
    runs = sum(c.runs for c in clients)
    errors = {}
    for c in clients:
        for k, v in c.errors.items():
            errors[k] = errors.get(k, 0) + v
    finished = sorted(t - t0 for c in clients for t in c.finished_at)
    curve = []
    for s in sampler.samples:
        done = sum(1 for t in finished if t <= s["t"])
        curve.append((s["t"], s["rss_kb"] / 1024.0, s["hwm_kb"] / 1024.0, s["threads"], s["cpu_s"], done))
    # memory at the start of the load (after 10 s, once the clients are going), and at the end
    load_t0 = stop_at - args.seconds - t0
    early = [c for c in curve if load_t0 + 10 <= c[0] <= load_t0 + 20]
    late = [c for c in curve if c[0] >= t_end - 10]
    mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")  # noqa: E731
    rss_early, rss_late = mean([c[1] for c in early]), mean([c[1] for c in late])
    runs_early, runs_late = mean([c[5] for c in early]), mean([c[5] for c in late])
    per_run_kb = (rss_late - rss_early) * 1024 / (runs_late - runs_early) if runs_late > runs_early else float("nan")

    print("churn: %d clients, %.0f s, %d runs finished (%.1f runs/s), %d watch events, errors %s, "
          "series mismatches %d" % (args.clients, t_end, runs, runs / max(t_end, 1e-9),
                                    sum(c.events for c in clients), errors or "none",
                                    sum(c.samples_mismatch for c in clients)))
    print("%-14s %8s %9s %9s %9s %9s" % ("call", "count", "p50 ms", "p90 ms", "p99 ms", "max ms"))
    for k, s in lat.items():
        if s["count"]:
            print("%-14s %8d %9.2f %9.2f %9.2f %9.2f" % (k, s["count"], s["p50_ms"], s["p90_ms"], s["p99_ms"],
                                                         s["max_ms"]))
    print("memory: RSS %.1f MB at 10-20 s of the load (%.0f runs done), %.1f MB in the last 10 s (%.0f runs done): "
          "%.2f kB per finished run; peak %.1f MB; server exit %s after %.1f s"
          % (rss_early, runs_early, rss_late, runs_late, per_run_kb, max(c[2] for c in curve), rc, stop_s))
    if args.csv:
        with open(args.csv, "w") as f:
            f.write("t_s,rss_mb,hwm_mb,threads,cpu_s,runs_finished\n")
            for c in curve:
                f.write("%.2f,%.2f,%.2f,%d,%.2f,%d\n" % c)
    if args.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot([c[0] for c in curve], [c[1] for c in curve], label="VmRSS")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("pelletdemd memory (MB)")
        ax.set_ylim(bottom=0)
        ax2 = ax.twinx()
        ax2.plot([c[0] for c in curve], [c[5] for c in curve], color="tab:orange", label="runs finished")
        ax2.set_ylabel("runs finished")
        ax.set_title("churn: %d clients submitting, watching, getting" % args.clients)
        fig.legend(loc="upper left", bbox_to_anchor=(0.12, 0.88))
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"latency": lat, "runs": runs, "errors": errors, "curve": curve, "exit": str(rc)}, f)
    return 0 if not errors and rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
