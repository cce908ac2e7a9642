"""Run by ParaView's own interpreter (pvpython or pvbatch), not by python3: opens a run's
snapshots with ParaView's readers and prints what they read as one JSON line for
test_paraview.py to judge against the HDF5 file.
  pvpython paraview_read.py --vtp-dir DIR --xdmf RUN.xdmf --step K
For each source (the .pvd collections of `pelletdem export`: particles, walls, contacts; the
XDMF sidecar through the Xdmf3 reader): its time steps and, at step K, the point and cell
counts of each dataset and the values of the force arrays.
"""
import argparse
import json
import os

from paraview import servermanager as sm
from paraview import simple


def datasets(obj):
    """The datasets of a fetched data object (a composite one's leaves, in order)."""
    if obj is None:
        return []
    if not obj.IsA("vtkCompositeDataSet"):
        return [obj]
    out, it = [], obj.NewIterator()
    it.InitTraversal()
    while not it.IsDoneWithTraversal():
        out.append(it.GetCurrentDataObject())
        it.GoToNextItem()
    return out


def values(arrays, name):
    a = arrays.GetArray(name)
    if a is None:
        return None
    n, c = a.GetNumberOfTuples(), a.GetNumberOfComponents()
    return [[a.GetComponent(i, j) for j in range(c)] if c > 1 else a.GetValue(i) for i in range(n)]


def strings(arrays, name):
    a = arrays.GetAbstractArray(name)
    return None if a is None else [a.GetValue(i) for i in range(a.GetNumberOfValues())]


def describe(source, step):
    times = [float(t) for t in source.TimestepValues]
    source.UpdatePipeline(times[step])
    out = {"times": times, "datasets": []}
    for d in datasets(sm.Fetch(source)):
        pd, cd = d.GetPointData(), d.GetCellData()
        out["datasets"].append({
            "points": d.GetNumberOfPoints(),
            "cells": d.GetNumberOfCells(),
            "point_arrays": sorted(pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays())),
            "cell_arrays": sorted(cd.GetArrayName(i) for i in range(cd.GetNumberOfArrays())),
            "wall_names": strings(d.GetFieldData(), "wall_names"),
            # the force arrays under either name (the .vtp files' short ones, the XDMF's)
            "compressive_force": values(pd, "compressive_force"),
            "normal_force": values(cd, "normal_force") or values(cd, "contact_normal_force"),
            "tangential_force": values(cd, "tangential_force") or values(cd, "contact_tangential_force"),
        })
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vtp-dir", required=True)
    ap.add_argument("--xdmf", required=True)
    ap.add_argument("--step", type=int, default=1)
    args = ap.parse_args()
    result = {"version": str(simple.GetParaViewVersion())}
    for name in ("particles", "walls", "contacts"):
        result[name] = describe(simple.PVDReader(FileName=os.path.join(args.vtp_dir, name + ".pvd")), args.step)
    result["xdmf"] = describe(simple.Xdmf3ReaderS(FileName=[args.xdmf]), args.step)
    print("PARAVIEW-JSON " + json.dumps(result))


if __name__ == "__main__":
    main()
