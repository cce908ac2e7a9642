#!/usr/bin/env python3
"""pelletdem from Python: submit a run to pelletdemd, watch it compute, then plot its force time
series from the run's HDF5 file, with the `pelletdem` package (python/).

Needs the package (`pip install ./python` in a virtual environment made with
--system-site-packages; or, from the repository, nothing: it is then imported from python/ and
generates its gRPC stubs with protoc and grpc_python_plugin) and Debian's python3-grpcio,
python3-protobuf, python3-h5py and python3-matplotlib.

  pelletdemd --store ~/pelletdem-store &
  python3 examples/python/submit_watch_plot.py --server 127.0.0.1:50051 --store ~/pelletdem-store \\
      --scenario my-scenario.json --out forces.png

Without --scenario it submits the quick tumbling can with simple pellets. Prints one progress
line per second, then the run's summary, and writes the PNG (mean compressive and tangential
force per pellet against time, the averaging window shaded).
"""
import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
try:
    import pelletdem
except ImportError:  # not installed: the repository's package
    sys.path.insert(0, os.path.normpath(os.path.join(HERE, "..", "..", "python")))
    import pelletdem

QUICK_CAN = {"pelletModel": "simple", "fidelity": "quick", "tumblingCan": {}}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--server", default=os.environ.get("PELLETDEM_SERVER", pelletdem.DEFAULT_ADDRESS))
    ap.add_argument("--store", required=True, help="the server's --store folder (to read the HDF5 file)")
    ap.add_argument("--scenario", help="scenario JSON file (default: the quick tumbling can)")
    ap.add_argument("--out", default="forces.png", help="PNG to write")
    args = ap.parse_args()

    import grpc
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with pelletdem.Client(args.server) as client:
        try:
            run_id = client.submit(args.scenario or QUICK_CAN)
        except grpc.RpcError as e:
            sys.exit("submit refused: %s: %s" % (e.code().name, e.details()))
        print("submitted", run_id)

        # WatchRun streams the state, progress, ETA and the latest force sample until the end
        last = [0.0]

        def progress(event):
            now = time.monotonic()
            sample = event.get("sample")
            if sample and now - last[0] >= 1.0:
                last[0] = now
                print("  %5.1f %%  t = %.3f s  Fn = %.4f N  Ft = %.4f N" % (
                    100 * event["progress"], sample["time"], sample["mean_normal_force"],
                    sample["mean_tangential_force"]))

        try:
            final = client.watch(run_id, callback=progress)
        except pelletdem.RunError as e:
            print("run %s %s" % (run_id, e.run["state"].replace("RUN_STATE_", "")))
            sys.exit("the run did not succeed: %s" % e.run.get("error", ""))
    print("run %s %s" % (run_id, final["state"].replace("RUN_STATE_", "")))
    s = final["summary"]
    print("mean compressive force %.4f N [%.4f, %.4f], tangential %.4f N, Ft/Fn %.3f" % (
        s["normal"]["mean"], s["normal"]["ci95_low"], s["normal"]["ci95_high"], s["tangential"]["mean"],
        s["tangential_to_normal"]))

    # the time series from the run's HDF5 file (docs/manual.md, "HDF5 layout")
    r = pelletdem.read_run(os.path.join(args.store, "runs", run_id + ".h5"))
    t = r.timeseries["time"]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t, r.timeseries["mean_normal_force"], label="compressive (normal)")
    ax.plot(t, r.timeseries["mean_tangential_force"], label="tangential")
    if "window_start" in r.summary:
        ax.axvspan(r.summary["window_start"], r.summary["window_end"], color="0.9", label="averaging window")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mean force per pellet [N]")
    ax.set_title("%s, %s (run %s)" % (r.attrs.get("scenario_kind"), r.attrs.get("pellet_model"), run_id))
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print("wrote", args.out, "(%d samples)" % len(t))


if __name__ == "__main__":
    main()
