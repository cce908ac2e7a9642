#!/usr/bin/env python3
"""Particle snapshots: a run with scenario.snapshot_interval stores its snapshots in
the HDF5 file with an XDMF sidecar, and `pelletdem export` writes VTK files. Checked with
independent readers: meshio's XDMF time-series reader (python3-meshio) and VTK's XML PolyData
reader (the vtkmodules of python3-paraview): the snapshot count, the sphere count, and a value: the mean over pellets of
the snapshots' compressive force equals the time series' mean_normal_force at that time; the
exported VTK XML files (.vtp) hold the file's values to the bit.
  test_snapshots.py --pelletdem CLI --pelletdemd BIN
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from daemon import start_daemon  # noqa: E402

SHORT = {"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1, "steadyStart": 0.02,
         "sampleMass": 0.1}


def check(cond, what):
    if not cond:
        raise AssertionError(what)


def pellet_mean(force, pellet):
    per = {}
    for f, p in zip(force, pellet):
        per[int(p)] = float(f)
    return sum(per.values()) / len(per)


def check_xdmf(xdmf, h5, steps):
    import h5py
    import meshio
    with h5py.File(h5, "r") as f:
        t_series = f["timeseries/time"][:]
        fn_series = f["timeseries/mean_normal_force"][:]
        spheres = int(f.attrs["spheres"])
    with meshio.xdmf.TimeSeriesReader(xdmf) as r:
        points, cells = r.read_points_cells()
        check(r.num_steps == steps, "%d snapshots in the XDMF, want %d" % (r.num_steps, steps))
        check(points.shape == (spheres, 3), "points %s, want (%d, 3)" % (points.shape, spheres))
        check(cells[0].type == "vertex", "topology %s" % cells[0].type)
        for k in range(r.num_steps):
            t, pd, _ = r.read_data(k)
            i = min(range(len(t_series)), key=lambda j: abs(t_series[j] - t))
            check(abs(t_series[i] - t) < 1e-9, "snapshot time %g is not a sample time" % t)
            mean = pellet_mean(pd["compressive_force"], pd["pellet_id"])
            check(abs(mean - fn_series[i]) <= 1e-9 * max(1.0, abs(fn_series[i])),
                  "t %g: mean compressive force %g in the snapshot, %g in the series" % (t, mean, fn_series[i]))
            check(pd["velocity"].shape == (spheres, 3) and pd["orientation"].shape == (spheres, 4), "shapes")
    return spheres


def check_vtk(folder, steps, spheres, h5):
    import h5py
    import vtk
    names = sorted(os.listdir(folder))
    for kind in ("particles", "walls", "contacts"):
        check(len([n for n in names if n.startswith(kind + "_") and n.endswith(".vtp")]) == steps and
              kind + ".pvd" in names, "VTK files: %s" % names)
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(os.path.join(folder, "particles_00001.vtp"))
    r.Update()
    out = r.GetOutput()
    check(out.GetNumberOfPoints() == spheres, "VTK points %d" % out.GetNumberOfPoints())
    arr = out.GetPointData().GetArray("compressive_force")
    with h5py.File(h5, "r") as f:
        want = f["snapshots/00001/compressive_force"][:]
        want_fn = f["snapshots/00001/contact_normal_force"][:]
    check(all(arr.GetValue(i) == want[i] for i in range(spheres)), "VTK compressive_force differs from the HDF5 file")
    w = vtk.vtkXMLPolyDataReader()
    w.SetFileName(os.path.join(folder, "walls_00001.vtp"))
    w.Update()
    check(w.GetOutput().GetNumberOfCells() > 0, "no wall triangles")
    c = vtk.vtkXMLPolyDataReader()
    c.SetFileName(os.path.join(folder, "contacts_00001.vtp"))
    c.Update()
    fn = c.GetOutput().GetCellData().GetArray("normal_force")
    check(c.GetOutput().GetNumberOfCells() == len(want_fn) and
          all(fn.GetValue(i) == want_fn[i] for i in range(len(want_fn))), "VTK contact normal_force")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pelletdem", required=True)
    ap.add_argument("--pelletdemd", required=True)
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="pelletdem-snap-")
    try:
        # 1. run --local: 0.1 s with a snapshot every 0.02 s (samples every 0.01 s from 0.01 s)
        local = dict(SHORT, snapshotInterval=0.02)
        with open(os.path.join(tmp, "snap.json"), "w") as f:
            json.dump(local, f)
        h5 = os.path.join(tmp, "local", "run.h5")
        r = subprocess.run([args.pelletdem, "run", "--local", "--file", os.path.join(tmp, "snap.json"), "--out", h5],
                           capture_output=True, text=True, timeout=120)
        check(r.returncode == 0, "run --local: " + r.stderr)
        spheres = check_xdmf(os.path.join(tmp, "local", "run.xdmf"), h5, 5)
        r = subprocess.run([args.pelletdem, "export", h5, "--vtk", os.path.join(tmp, "vtk")], capture_output=True,
                           text=True, timeout=60)
        check(r.returncode == 0, "export: " + r.stderr)
        check_vtk(os.path.join(tmp, "vtk"), 5, spheres, h5)

        # 2. through the server: submit --snapshot-interval, the sidecar in the store, export by id
        store = os.path.join(tmp, "store")
        server, address = start_daemon(args.pelletdemd, store)
        try:
            with open(os.path.join(tmp, "short.json"), "w") as f:
                json.dump(SHORT, f)
            cli = [args.pelletdem, "--server", address]
            r = subprocess.run(cli + ["submit", "--file", os.path.join(tmp, "short.json"), "--snapshot-interval", "0.05",
                                      "--watch", "--json"], capture_output=True, text=True, timeout=120)
            check(r.returncode == 0, "submit: " + r.stderr)
            run_id = json.loads(r.stdout)["run_id"]
            check_xdmf(os.path.join(store, "runs", run_id + ".xdmf"), os.path.join(store, "runs", run_id + ".h5"), 2)
            r = subprocess.run([args.pelletdem, "export", run_id, "--store", store, "--vtk", os.path.join(tmp, "vtk2")],
                               capture_output=True, text=True, timeout=60)
            check(r.returncode == 0 and "2 snapshots" in r.stdout, "export by id: " + r.stdout + r.stderr)
            # bad values: one line naming the field
            r = subprocess.run(cli + ["submit", "--file", os.path.join(tmp, "short.json"), "--snapshot-interval",
                                      "0.001"], capture_output=True, text=True, timeout=60)
            check(r.returncode != 0 and "INVALID_ARGUMENT: scenario.snapshot_interval must be 0 or >= output_interval"
                  in r.stderr, "small interval: " + r.stderr)
            r = subprocess.run([args.pelletdem, "export", "r-none", "--store", store, "--vtk", os.path.join(tmp, "x")],
                               capture_output=True, text=True, timeout=60)
            check(r.returncode != 0 and "is not in the store" in r.stderr, "unknown run: " + r.stderr)
        finally:
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=30)
        print("[snapshots] ok: %d spheres, XDMF read by meshio, VTK XML by vtkXMLPolyDataReader" % spheres)
        return 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
