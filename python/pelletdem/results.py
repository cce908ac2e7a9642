"""Readers of a run's HDF5 file (the store's layout, docs/manual.md "HDF5 layout"): the run's
attributes, /summary's attributes and /timeseries's datasets as numpy arrays; pandas where it is
installed. Needs h5py (Debian: python3-h5py)."""
import json


class RunFile:
    """One run's file, read at once and closed.

    attrs: the root attributes (run_id, state, scenario_json, solver_version, ...);
    scenario: the scenario as a dict; summary: /summary's attributes (floats);
    timeseries: /timeseries's datasets (numpy arrays, one entry per sample; zone and other 2-d
    fields keep their shape); snapshots: the number of particle snapshots stored (0: none).
    """

    def __init__(self, path):
        import h5py
        self.path = path
        with h5py.File(path, "r") as f:
            self.attrs = {k: _plain(v) for k, v in f.attrs.items()}
            self.summary = {k: _plain(v) for k, v in f["summary"].attrs.items()} if "summary" in f else {}
            self.timeseries = {k: f["timeseries"][k][()] for k in f["timeseries"]} if "timeseries" in f else {}
            self.snapshots = len(f["snapshots"]) if "snapshots" in f else 0
        text = self.attrs.get("scenario_json") or "{}"
        self.scenario = json.loads(text) if isinstance(text, str) else {}

    @property
    def run_id(self):
        return self.attrs.get("run_id")

    @property
    def state(self):
        return self.attrs.get("state")

    def dataframe(self):
        """The 1-d time series as a pandas DataFrame indexed by time (needs pandas)."""
        import pandas as pd
        cols = {k: v for k, v in self.timeseries.items() if getattr(v, "ndim", 1) == 1}
        return pd.DataFrame(cols).set_index("time")


def _plain(v):
    """An HDF5 attribute as a Python value: bytes decoded, one-element arrays unwrapped."""
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if hasattr(v, "shape") and getattr(v, "shape", None) in ((), (1,)):
        v = v.reshape(-1)[0] if v.shape else v[()]
        if isinstance(v, bytes):
            return v.decode("utf-8", "replace")
        return v.item() if hasattr(v, "item") else v
    return v


def read_run(path):
    """Reads a run's HDF5 file: a RunFile."""
    return RunFile(path)
