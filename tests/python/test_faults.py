#!/usr/bin/env python3
"""Faults the service must survive, against the real pelletdemd:

- a full store: a small tmpfs (root; else a folder made read-only) filled while a run computes.
  Health turns NOT_SERVING, SubmitRun answers UNAVAILABLE without server paths, the run ends
  FAILED ("could not be stored") and stays FAILED after a SIGKILL and a restart, with exactly the
  samples it served before; a finished run keeps its series; stderr has no HDF5 error stack; once
  there is room again health is SERVING without a restart.
- WatchRun streams limited per client and in all: a second client (IPv6 loopback against the
  IPv4 one, on a dual-stack listener) gets streams that the first cannot take.

Run by ctest (tests/server/CMakeLists.txt), with the arguments of test_service.py:
  test_faults.py --pelletdemd BIN --protoc protoc --grpc-python-plugin grpc_python_plugin --proto-dir proto/
"""
import argparse
import errno
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_service  # noqa: E402  (generate_stubs)
from daemon import start_daemon  # noqa: E402

ARGS = None
SHORT = test_service.SHORT
# a few seconds of wall time, sampled every 0.01 s (cancelled once the store is full)
MID = ('{"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 20, '
       '"sampleMass": 0.1}')


def all_samples(stub, service_pb2, run_id):
    """Every sample of a run, page by page (GetTimeSeries pages at most 10000)."""
    out, start = [], 0
    while True:
        page = stub.GetTimeSeries(service_pb2.GetTimeSeriesRequest(run_id=run_id, start_index=start), timeout=20)
        out += list(page.samples)
        if not page.samples or start + len(page.samples) >= page.total:
            return out, page.total
        start += len(page.samples)


def wait(pred, timeout, what):
    end = time.time() + timeout
    while time.time() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError("timed out: " + what)


class FaultTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="pelletdem-faults-")
        test_service.ARGS = ARGS
        test_service.generate_stubs(cls.tmp)
        global grpc, service_pb2, service_pb2_grpc, health_pb2, health_pb2_grpc
        import grpc  # noqa: F401
        from pelletdem.v1 import service_pb2, service_pb2_grpc
        from pdtest import health_pb2, health_pb2_grpc

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def state(self, stub, run_id):
        return service_pb2.RunState.Name(stub.GetRun(service_pb2.GetRunRequest(run_id=run_id), timeout=20).run.state)

    def health(self, channel):
        r = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(service=""), timeout=10)
        return r.status

    def test_full_store_keeps_what_it_reported(self):
        mnt = os.path.join(self.tmp, "small")
        os.makedirs(mnt)
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", mnt],
                                 stderr=subprocess.DEVNULL).returncode == 0
        store = os.path.join(mnt, "store")
        log_path = os.path.join(self.tmp, "full.log")
        filler = os.path.join(mnt, "filler")
        server = None
        try:
            log = open(log_path, "w")
            server, address = start_daemon(ARGS.pelletdemd, store, ["--persist-interval", "0.2"], stderr=log)
            channel = grpc.insecure_channel(address)
            stub = service_pb2_grpc.SimulationServiceStub(channel)
            done = stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=SHORT), timeout=20).run.run_id
            wait(lambda: self.state(stub, done) == "RUN_STATE_SUCCEEDED", 60, "the short run")
            done_series, _ = all_samples(stub, service_pb2, done)
            self.assertGreater(len(done_series), 5)
            mid = stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=MID), timeout=20).run.run_id
            wait(lambda: stub.GetRun(service_pb2.GetRunRequest(run_id=mid), timeout=20).run.samples >= 30, 60,
                 "the long run's samples")
            self.assertEqual(self.health(channel), health_pb2.HealthCheckResponse.SERVING)
            # the store fills up
            if mounted:
                fd = os.open(filler, os.O_WRONLY | os.O_CREAT, 0o644)
                for size in (1 << 20, 4096, 512):
                    try:
                        while True:
                            os.write(fd, b"\0" * size)
                    except OSError as e:
                        self.assertEqual(e.errno, errno.ENOSPC)
                os.close(fd)
            else:  # not root: a store that cannot be written looks the same to the server
                os.chmod(os.path.join(store, "runs"), 0o555)
            wait(lambda: self.health(channel) == health_pb2.HealthCheckResponse.NOT_SERVING, 20, "NOT_SERVING")
            with self.assertRaises(grpc.RpcError) as e:
                stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=SHORT), timeout=20)
            self.assertEqual(e.exception.code(), grpc.StatusCode.UNAVAILABLE, e.exception.details())
            self.assertRegex(e.exception.details(), r"^the store cannot be written \((No space left on device|"
                                                     r"Permission denied)\); try again later$")
            self.assertNotIn(store, e.exception.details())
            # the run ends: its end state cannot go into its file, only into the journal
            stub.CancelRun(service_pb2.CancelRunRequest(run_id=mid), timeout=20)
            final = wait(lambda: (lambda r: r if r.state not in (service_pb2.RUN_STATE_RUNNING,
                                                                  service_pb2.RUN_STATE_QUEUED) else None)(
                stub.GetRun(service_pb2.GetRunRequest(run_id=mid), timeout=20).run), 20, "the run's end")
            self.assertEqual(final.state, service_pb2.RUN_STATE_FAILED)
            self.assertTrue(final.error.startswith("the result could not be stored ("), final.error)
            served, total = all_samples(stub, service_pb2, mid)
            self.assertEqual(len(served), total)
            self.assertEqual(final.samples, total)  # what it says is what it serves
            # room again: health comes back without a restart (the probe)
            if mounted:
                os.remove(filler)
            else:
                os.chmod(os.path.join(store, "runs"), 0o755)
            wait(lambda: self.health(channel) == health_pb2.HealthCheckResponse.SERVING, 20, "SERVING again")
            channel.close()
            server.kill()  # SIGKILL: what a restart finds is what was durable
            server.wait()
            server.stdout.close()
            log.close()
            with open(log_path) as f:
                text = f.read()
            self.assertNotIn("HDF5-DIAG", text)
            self.assertFalse(re.search(r"^\s+#\d+: ", text, re.M), "an HDF5 error stack on stderr")
            # every line of the log is one event: a failed write is one line
            for line in text.splitlines():
                self.assertRegex(line, r"^\d{4}-\d\d-\d\dT", line)
            log = open(log_path, "a")
            server, address = start_daemon(ARGS.pelletdemd, store, ["--resume-interrupted"], stderr=log)
            channel = grpc.insecure_channel(address)
            stub = service_pb2_grpc.SimulationServiceStub(channel)
            again = stub.GetRun(service_pb2.GetRunRequest(run_id=mid), timeout=20).run
            self.assertEqual(again.state, service_pb2.RUN_STATE_FAILED, "not INTERRUPTED, not requeued")
            self.assertEqual(again.error, final.error)
            after, _ = all_samples(stub, service_pb2, mid)
            self.assertEqual([s.time for s in after], [s.time for s in served])
            self.assertEqual([s.mean_normal_force for s in after], [s.mean_normal_force for s in served])
            self.assertEqual(self.state(stub, done), "RUN_STATE_SUCCEEDED")
            self.assertEqual([s.time for s in all_samples(stub, service_pb2, done)[0]], [s.time for s in done_series])
            self.assertEqual(self.health(channel), health_pb2.HealthCheckResponse.SERVING)
            stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=SHORT), timeout=20)
            channel.close()
            print("[faults] full store: %s; %d samples served and kept; %s" %
                  ("tmpfs of 16 MiB" if mounted else "read-only folder (not root)", total, final.error))
        finally:
            if server and server.poll() is None:
                server.send_signal(signal.SIGTERM)
                server.wait(timeout=30)
            if server and server.stdout:
                server.stdout.close()
            if not log.closed:
                log.close()
            if mounted:
                subprocess.run(["umount", "-l", mnt])

    def test_watch_streams_are_shared_fairly(self):
        store = os.path.join(self.tmp, "streams")
        log = open(os.path.join(self.tmp, "streams.log"), "w")
        p = subprocess.Popen([ARGS.pelletdemd, "--listen", "[::]:0", "--insecure", "--store", store,
                              "--max-streams", "3", "--max-streams-per-client", "2"],
                             stdout=subprocess.PIPE, stderr=log, text=True)
        try:
            m = re.match(r"listening on \[::\]:(\d+)", p.stdout.readline())
            self.assertTrue(m)
            port = m.group(1)
            a = grpc.insecure_channel("127.0.0.1:" + port)
            b = grpc.insecure_channel("[::1]:" + port)
            sa, sb = service_pb2_grpc.SimulationServiceStub(a), service_pb2_grpc.SimulationServiceStub(b)
            run = sa.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=MID), timeout=20).run.run_id
            streams = []

            def open_stream(stub):
                it = stub.WatchRun(service_pb2.WatchRunRequest(run_id=run), timeout=60)
                next(it)  # the first event: the stream is open on the server
                streams.append(it)
                return it

            open_stream(sa)
            open_stream(sa)
            with self.assertRaises(grpc.RpcError) as e:
                next(sa.WatchRun(service_pb2.WatchRunRequest(run_id=run), timeout=20))
            self.assertEqual(e.exception.code(), grpc.StatusCode.RESOURCE_EXHAUSTED)
            self.assertIn("this client has 2 WatchRun streams open", e.exception.details())
            open_stream(sb)  # the other client is not shut out by the first
            with self.assertRaises(grpc.RpcError) as e:
                next(sb.WatchRun(service_pb2.WatchRunRequest(run_id=run), timeout=20))
            self.assertIn("the server has 3 WatchRun streams open, the most it allows (--max-streams)",
                          e.exception.details())
            for s in streams:
                s.cancel()
            sa.CancelRun(service_pb2.CancelRunRequest(run_id=run), timeout=20)
            a.close()
            b.close()
        finally:
            p.send_signal(signal.SIGTERM)
            p.wait(timeout=30)
            p.stdout.close()
            log.close()


def main():
    global ARGS
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--pelletdemd", required=True)
    p.add_argument("--protoc", default="protoc")
    p.add_argument("--grpc-python-plugin", default="grpc_python_plugin")
    p.add_argument("--proto-dir", required=True)
    ARGS, rest = p.parse_known_args()
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()
