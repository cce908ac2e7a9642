#!/usr/bin/env python3
"""A sweep on the Slurm executor against the local one: wall time of the whole sweep, and per
job the overhead of Slurm - submission to start (a run's started_at minus its created_at) and
end to result visible (when a client polling GetRun every 20 ms first saw SUCCEEDED, minus the
finished_at the job wrote).

Needs a running cluster (SLURM_CONF; deploy/slurm/local-cluster.sh start --dir DIR) and a build:
  bench/slurm-sweep.py --build build [--runs 8] [--duration 2.0] [--cores 2]
The local executor gets --workers CORES, the Slurm executor --slurm-cores-per-run 1 (CORES jobs
at once on a CORES-core node): the same parallelism.
"""
import argparse
import datetime
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "tests", "python"))
import test_service  # noqa: E402
from daemon import start_daemon  # noqa: E402


def iso(t):
    return datetime.datetime.strptime(t, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=datetime.timezone.utc).timestamp()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="pelletdem-bench-")
    test_service.ARGS = argparse.Namespace(protoc=shutil.which("protoc"),
                                           grpc_python_plugin=shutil.which("grpc_python_plugin"),
                                           proto_dir=os.path.join(here, "..", "proto"))
    test_service.generate_stubs(tmp)
    import grpc
    from google.protobuf import json_format
    from pelletdem.v1 import scenario_pb2, service_pb2 as pb, service_pb2_grpc
    daemon = os.path.join(args.build, "server", "pelletdemd")
    base = json_format.Parse(json.dumps({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05,
                                         "duration": args.duration, "steadyStart": 0.02, "sampleMass": 0.1}),
                             scenario_pb2.Scenario())
    n_r = args.runs // 2
    req = pb.SubmitSweepRequest(kind=pb.SWEEP_KIND_GRID, base=base, name="bench",
                                mu_s=pb.ParameterGrid(start=0.3, stop=0.4, step=0.1),
                                mu_r=pb.ParameterGrid(start=0.01, stop=0.01 * n_r, step=0.01), no_reuse=True)
    figures = {}
    try:
        for name, extra in (("local", ["--workers", str(args.cores), "--threads-per-run", "1", "--fixed-threads"]),
                            ("slurm", ["--executor", "slurm", "--slurm-poll-interval", "0.2",
                                       "--slurm-cores-per-run", "1", "--threads-per-run", "1"])):
            log = open(os.path.join(tmp, name + ".log"), "w")
            p, address = start_daemon(daemon, os.path.join(tmp, name), extra, stderr=log)
            channel = grpc.insecure_channel(address)
            stub = service_pb2_grpc.SimulationServiceStub(channel)
            t0 = time.time()
            sweep = stub.SubmitSweep(req, timeout=60).sweep
            seen = {}
            while len(seen) < sweep.runs:
                for i in sweep.run_ids:
                    if i not in seen:
                        r = stub.GetRun(pb.GetRunRequest(run_id=i), timeout=30).run
                        if r.state in (pb.RUN_STATE_SUCCEEDED, pb.RUN_STATE_FAILED):
                            seen[i] = (time.time(), r)
                time.sleep(0.02)
            wall = time.time() - t0
            runs = [r for _, r in seen.values()]
            start = [iso(r.started_at) - iso(r.created_at) for r in runs]
            visible = [t - iso(r.finished_at) for t, r in seen.values()]
            figures[name] = {"wall_s": round(wall, 2), "runs": len(runs),
                             "succeeded": sum(r.state == pb.RUN_STATE_SUCCEEDED for r in runs),
                             "run_wall_s_mean": round(sum(r.wall_seconds for r in runs) / len(runs), 3),
                             "submit_to_start_s_mean": round(sum(start) / len(start), 3),
                             "submit_to_start_s_max": round(max(start), 3),
                             "submit_to_first_start_s": round(min(start), 3),
                             "end_to_visible_s_mean": round(sum(visible) / len(visible), 3),
                             "end_to_visible_s_max": round(max(visible), 3)}
            channel.close()
            p.terminate()
            p.wait(timeout=60)
            log.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    figures["slurm_overhead_per_run_s"] = round(
        (figures["slurm"]["wall_s"] - figures["local"]["wall_s"]) / max(1, args.runs / args.cores), 3)
    print(json.dumps({"runs": args.runs, "duration_s": args.duration, "cores": args.cores, **figures}, indent=1))


if __name__ == "__main__":
    main()
