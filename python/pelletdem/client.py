"""`Client`: pelletdemd's gRPC API (proto/pelletdem/v1/service.proto) as Python calls returning
plain dicts (the proto's field names; enums as their names, e.g. "RUN_STATE_SUCCEEDED")."""
import json
import os

import grpc
from google.protobuf import json_format

from ._stubs import service_pb2 as pb
from ._stubs import service_pb2_grpc as pb_grpc

DEFAULT_ADDRESS = "127.0.0.1:50051"
FINAL_STATES = ("RUN_STATE_SUCCEEDED", "RUN_STATE_FAILED", "RUN_STATE_CANCELLED", "RUN_STATE_INTERRUPTED",
                "RUN_STATE_DAMAGED")


class RunError(RuntimeError):
    """A run ended in a state other than SUCCEEDED (`run` holds it)."""

    def __init__(self, run):
        super().__init__(f"run {run.get('run_id')} ended {run.get('state')}: {run.get('error', '')}".rstrip(": "))
        self.run = run


def _dict(message):
    return json_format.MessageToDict(message, preserving_proto_field_name=True,
                                     including_default_value_fields=True)


class Client:
    """A connection to pelletdemd.

    address: HOST:PORT (default $PELLETDEM_SERVER or 127.0.0.1:50051); token / token_file: the
    server's bearer token (default: the first line of $PELLETDEM_TOKEN_FILE); tls_ca: a PEM file of
    root certificates to connect with TLS (default $PELLETDEM_TLS_CA); timeout: seconds per unary
    call. Usable as a context manager (closes the channel).
    """

    def __init__(self, address=None, *, token=None, token_file=None, tls_ca=None, timeout=30.0):
        self.address = address or os.environ.get("PELLETDEM_SERVER") or DEFAULT_ADDRESS
        token_file = token_file or os.environ.get("PELLETDEM_TOKEN_FILE")
        if token is None and token_file:
            with open(token_file) as f:
                token = f.readline().strip()
        tls_ca = tls_ca or os.environ.get("PELLETDEM_TLS_CA")
        if tls_ca:
            with open(tls_ca, "rb") as f:
                self._channel = grpc.secure_channel(self.address, grpc.ssl_channel_credentials(f.read()))
        else:
            self._channel = grpc.insecure_channel(self.address)
        self._metadata = (("authorization", "Bearer " + token),) if token else ()
        self._timeout = timeout
        self._stub = pb_grpc.SimulationServiceStub(self._channel)

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _call(self, method, request, timeout=None):
        return method(request, timeout=timeout or self._timeout, metadata=self._metadata)

    def submit(self, scenario):
        """Queues a scenario; returns its run id. `scenario`: a dict (the proto's JSON mapping, as a
        scenario file holds it), a JSON text, or the path of a scenario file."""
        if isinstance(scenario, dict):
            text = json.dumps(scenario)
        elif isinstance(scenario, str) and not scenario.lstrip().startswith("{") and os.path.isfile(scenario):
            with open(scenario) as f:
                text = f.read()
        else:
            text = scenario
        r = self._call(self._stub.SubmitRun, pb.SubmitRunRequest(scenario_json=text))
        return r.run.run_id

    def get(self, run_id):
        """The run as a dict (state, progress, summary, warnings ...)."""
        return _dict(self._call(self._stub.GetRun, pb.GetRunRequest(run_id=run_id)).run)

    def list(self, states=()):
        """Every run (newest first), or those in `states` (names such as "RUN_STATE_RUNNING")."""
        req = pb.ListRunsRequest(states=[pb.RunState.Value(s) for s in states])
        return [_dict(r) for r in self._call(self._stub.ListRuns, req).runs]

    def watch(self, run_id, callback=None, timeout=None):
        """Follows a run until it ends; calls callback(event) for each event (a dict: type, run,
        progress, simulated_time, eta_seconds, phase, sample, replay ...). Returns the final run;
        raises RunError if it did not succeed."""
        final = None
        stream = self._stub.WatchRun(pb.WatchRunRequest(run_id=run_id), timeout=timeout, metadata=self._metadata)
        for event in stream:
            if callback is not None:
                callback(_dict(event))
            if event.type == pb.WATCH_EVENT_TYPE_FINISHED:
                final = _dict(event.run)
        if final is None:
            final = self.get(run_id)
        if final.get("state") != "RUN_STATE_SUCCEEDED":
            raise RunError(final)
        return final

    def cancel(self, run_id):
        """Cancels a queued or running run; returns it."""
        return _dict(self._call(self._stub.CancelRun, pb.CancelRunRequest(run_id=run_id)).run)

    def series(self, run_id):
        """The run's force time series, every page: a dict of field -> list (numpy arrays where
        numpy is installed), one entry per sample."""
        samples, start = [], 0
        while True:
            r = self._call(self._stub.GetTimeSeries, pb.GetTimeSeriesRequest(run_id=run_id, start_index=start))
            samples.extend(r.samples)
            if r.next_index >= r.total or r.next_index == start:
                break
            start = r.next_index
        # a repeated field (the zones') as one list per sample
        out = {f.name: [list(getattr(x, f.name)) if f.label == f.LABEL_REPEATED else getattr(x, f.name)
                        for x in samples]
               for f in pb.ForceSample.DESCRIPTOR.fields}
        try:
            import numpy as np
            return {k: np.asarray(v) for k, v in out.items()}
        except ImportError:
            return out

    # ---- sweeps: a calibration grid, a parameter grid or a list of scenarios, run by the server

    def submit_sweep(self, request):
        """Submits a sweep; `request` is a SubmitSweepRequest as a dict in the proto's JSON mapping
        (e.g. {"kind": "SWEEP_KIND_GRID", "base": {...}, "muS": {"start": 0.3, "stop": 0.4,
        "step": 0.1}, "muR": {...}}). Returns the sweep (a dict)."""
        req = json_format.ParseDict(request, pb.SubmitSweepRequest())
        return _dict(self._call(self._stub.SubmitSweep, req).sweep)

    def calibrate(self, mu_s, mu_r, *, base=None, fidelity="quick", replicates=1, max_concurrent=0, name=""):
        """Submits the friction calibration (pelletdem calibrate as a sweep the server runs and
        ranks): mu_s and mu_r as (start, stop, step); `base` a scenario dict with the common fields
        and its "ledgeTest" / "liftingCan" settings. Returns the sweep's id (watch_sweep follows it)."""
        base = dict(base or {})
        ledge = {k: v for k, v in base.items() if k != "liftingCan"}
        lift = {k: v for k, v in base.items() if k != "ledgeTest"}
        ledge.setdefault("ledgeTest", {})
        lift.setdefault("liftingCan", {})
        grid = lambda g: {"start": g[0], "stop": g[1], "step": g[2]}  # noqa: E731
        request = {"kind": "SWEEP_KIND_CALIBRATION", "muS": grid(mu_s), "muR": grid(mu_r), "fidelity": fidelity,
                   "replicates": replicates, "maxConcurrent": max_concurrent, "name": name,
                   "ledgeBase": ledge, "liftingCanBase": lift}
        return self.submit_sweep(request)["sweep_id"]

    def get_sweep(self, sweep_id):
        """The sweep (state, progress, its runs; a calibration's ranked points and best point)."""
        return _dict(self._call(self._stub.GetSweep, pb.GetSweepRequest(sweep_id=sweep_id)).sweep)

    def list_sweeps(self):
        return [_dict(w) for w in self._call(self._stub.ListSweeps, pb.ListSweepsRequest()).sweeps]

    def watch_sweep(self, sweep_id, callback=None, timeout=None):
        """Follows a sweep until every run has ended; calls callback(sweep) on each update and
        returns the final sweep (a calibration's points ranked by the server)."""
        final = None
        stream = self._stub.WatchSweep(pb.WatchSweepRequest(sweep_id=sweep_id), timeout=timeout,
                                       metadata=self._metadata)
        for event in stream:
            sweep = _dict(event.sweep)
            if callback is not None:
                callback(sweep)
            if event.finished:
                final = sweep
        return final if final is not None else self.get_sweep(sweep_id)

    def cancel_sweep(self, sweep_id):
        return _dict(self._call(self._stub.CancelSweep, pb.CancelSweepRequest(sweep_id=sweep_id)).sweep)

    def table(self, run_ids=()):
        """The comparison table: a list of row dicts (the latest SUCCEEDED run per row key, or the
        runs named), each with its ratios to the reference can row."""
        r = self._call(self._stub.GetComparisonTable, pb.GetComparisonTableRequest(run_ids=list(run_ids)))
        return [_dict(row) for row in r.rows]
