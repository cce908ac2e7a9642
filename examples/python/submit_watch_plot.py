#!/usr/bin/env python3
"""pelletdem from Python: submit a run to pelletdemd, watch it compute, then plot its force time
series from the run's HDF5 file.

Needs Debian's python3-grpcio, python3-protobuf, python3-h5py and python3-matplotlib, and the
protoc / grpc_python_plugin of protobuf-compiler-grpc: the client stubs are generated from
proto/ into a temporary folder at start (Debian's python3-grpc-tools is too old to use).

  pelletdemd --store ~/pelletdem-store &
  python3 examples/python/submit_watch_plot.py --server 127.0.0.1:50051 --store ~/pelletdem-store \\
      --scenario my-scenario.json --out forces.png

Without --scenario it submits the quick tumbling can with simple pellets. Prints one progress
line per second, then the run's summary, and writes the PNG (mean compressive and tangential
force per pellet against time, the averaging window shaded).
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PROTO = os.path.normpath(os.path.join(HERE, "..", "..", "proto"))
QUICK_CAN = {"pelletModel": "simple", "fidelity": "quick", "tumblingCan": {}}


def load_stubs(proto_dir, protoc="protoc", plugin=None):
    """Generates the pelletdem.v1 Python modules into a temporary folder and imports them."""
    plugin = plugin or shutil.which("grpc_python_plugin")
    if not plugin:
        sys.exit("grpc_python_plugin not found (Debian package protobuf-compiler-grpc)")
    out = tempfile.mkdtemp(prefix="pelletdem-stubs-")
    subprocess.run([protoc, "-I", proto_dir, "--python_out=" + out, "--grpc_out=" + out,
                    "--plugin=protoc-gen-grpc=" + plugin,
                    "pelletdem/v1/scenario.proto", "pelletdem/v1/service.proto"], check=True)
    sys.path.insert(0, out)
    from pelletdem.v1 import service_pb2, service_pb2_grpc  # noqa: E402
    return service_pb2, service_pb2_grpc


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--server", default=os.environ.get("PELLETDEM_SERVER", "127.0.0.1:50051"))
    ap.add_argument("--store", required=True, help="the server's --store folder (to read the HDF5 file)")
    ap.add_argument("--scenario", help="scenario JSON file (default: the quick tumbling can)")
    ap.add_argument("--out", default="forces.png", help="PNG to write")
    ap.add_argument("--proto-dir", default=DEFAULT_PROTO)
    ap.add_argument("--protoc", default="protoc")
    ap.add_argument("--grpc-python-plugin")
    args = ap.parse_args()

    import grpc
    import h5py
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pb, pb_grpc = load_stubs(args.proto_dir, args.protoc, args.grpc_python_plugin)

    scenario_json = open(args.scenario).read() if args.scenario else json.dumps(QUICK_CAN)
    channel = grpc.insecure_channel(args.server)
    grpc.channel_ready_future(channel).result(timeout=20)
    stub = pb_grpc.SimulationServiceStub(channel)
    try:
        run = stub.SubmitRun(pb.SubmitRunRequest(scenario_json=scenario_json), timeout=30).run
    except grpc.RpcError as e:
        sys.exit("submit refused: %s: %s" % (e.code().name, e.details()))
    print("submitted", run.run_id)

    # WatchRun streams the state, progress, ETA and the latest force sample until the end
    last = 0.0
    for ev in stub.WatchRun(pb.WatchRunRequest(run_id=run.run_id)):
        now = time.monotonic()
        if ev.HasField("sample") and now - last >= 1.0:
            last = now
            print("  %5.1f %%  t = %.3f s  Fn = %.4f N  Ft = %.4f N" % (
                100 * ev.progress, ev.sample.time, ev.sample.mean_normal_force, ev.sample.mean_tangential_force))
    final = stub.GetRun(pb.GetRunRequest(run_id=run.run_id), timeout=30).run
    state = pb.RunState.Name(final.state).replace("RUN_STATE_", "")
    print("run %s %s" % (run.run_id, state))
    if state != "SUCCEEDED":
        sys.exit("the run did not succeed: %s" % final.error)
    s = final.summary
    print("mean compressive force %.4f N [%.4f, %.4f], tangential %.4f N, Ft/Fn %.3f" % (
        s.normal.mean, s.normal.ci95_low, s.normal.ci95_high, s.tangential.mean, s.tangential_to_normal))

    # the time series from the run's HDF5 file (hdf5-store.md)
    path = os.path.join(args.store, "runs", run.run_id + ".h5")
    with h5py.File(path, "r") as f:
        t = f["timeseries/time"][:]
        fn = f["timeseries/mean_normal_force"][:]
        ft = f["timeseries/mean_tangential_force"][:]
        window = (f["summary"].attrs["window_start"], f["summary"].attrs["window_end"]) if "summary" in f else None
        label = "%s, %s" % (f.attrs["scenario_kind"], f.attrs["pellet_model"])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t, fn, label="compressive (normal)")
    ax.plot(t, ft, label="tangential")
    if window:
        ax.axvspan(window[0], window[1], color="0.9", label="averaging window")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mean force per pellet [N]")
    ax.set_title("%s (run %s)" % (label, run.run_id))
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print("wrote", args.out, "(%d samples)" % len(t))


if __name__ == "__main__":
    main()
