"""pelletdem: a client of the pelletdem DEM service (pelletdemd) and readers of its results.

    import pelletdem
    with pelletdem.Client("127.0.0.1:50051") as c:
        run_id = c.submit({"fidelity": "quick", "pelletModel": "simple", "tumblingCan": {}})
        run = c.watch(run_id, callback=lambda e: print(e["type"], e.get("progress", 0)))
        series = c.series(run_id)          # numpy arrays per field
    r = pelletdem.read_run(store + "/runs/" + run_id + ".h5")   # the HDF5 file (h5py)
"""
from .client import DEFAULT_ADDRESS, FINAL_STATES, Client, RunError  # noqa: F401
from .results import RunFile, read_run  # noqa: F401

__all__ = ["Client", "RunError", "RunFile", "read_run", "DEFAULT_ADDRESS", "FINAL_STATES"]
