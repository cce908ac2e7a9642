#!/usr/bin/env python3
"""pelletdemd from Python: the standard health service, server reflection, SubmitRun and a
streamed WatchRun, with stubs generated at test time by Debian's protoc and grpc_python_plugin
(python3-grpcio; python3-grpc-tools is too old for this and is not used).

Run by ctest (tests/server/CMakeLists.txt):
  test_service.py --pelletdemd BIN --protoc protoc --grpc-python-plugin grpc_python_plugin
                  --proto-dir proto/
"""
import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

ARGS = None

# The standard health and reflection protos (grpc/src/proto), trimmed to the messages used. They
# keep their proto packages (the service names on the wire) but live under a `pdtest/` path so
# that the generated modules do not shadow the `grpc` Python package.
HEALTH_PROTO = """
syntax = "proto3";
package grpc.health.v1;
message HealthCheckRequest { string service = 1; }
message HealthCheckResponse {
  enum ServingStatus { UNKNOWN = 0; SERVING = 1; NOT_SERVING = 2; SERVICE_UNKNOWN = 3; }
  ServingStatus status = 1;
}
service Health {
  rpc Check(HealthCheckRequest) returns (HealthCheckResponse);
}
"""

REFLECTION_PROTO = """
syntax = "proto3";
package grpc.reflection.v1alpha;
message ServerReflectionRequest {
  string host = 1;
  oneof message_request {
    string file_by_filename = 3;
    string file_containing_symbol = 4;
    string all_extension_numbers_of_type = 6;
    string list_services = 7;
  }
}
message FileDescriptorResponse { repeated bytes file_descriptor_proto = 1; }
message ServiceResponse { string name = 1; }
message ListServiceResponse { repeated ServiceResponse service = 1; }
message ErrorResponse { int32 error_code = 1; string error_message = 2; }
message ServerReflectionResponse {
  string valid_host = 1;
  ServerReflectionRequest original_request = 2;
  oneof message_response {
    FileDescriptorResponse file_descriptor_response = 4;
    ListServiceResponse list_services_response = 6;
    ErrorResponse error_response = 7;
  }
}
service ServerReflection {
  rpc ServerReflectionInfo(stream ServerReflectionRequest) returns (stream ServerReflectionResponse);
}
"""

SHORT = ('{"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1, '
         '"steadyStart": 0.02, "sampleMass": 0.1}')


def generate_stubs(out):
    extra = os.path.join(out, "extra")
    os.makedirs(os.path.join(extra, "pdtest"))
    with open(os.path.join(extra, "pdtest", "health.proto"), "w") as f:
        f.write(HEALTH_PROTO)
    with open(os.path.join(extra, "pdtest", "reflection.proto"), "w") as f:
        f.write(REFLECTION_PROTO)
    gen = os.path.join(out, "gen")
    os.makedirs(gen)
    subprocess.run(
        [ARGS.protoc, "-I", ARGS.proto_dir, "-I", extra, "--python_out=" + gen, "--grpc_out=" + gen,
         "--plugin=protoc-gen-grpc=" + ARGS.grpc_python_plugin,
         "pelletdem/v1/scenario.proto", "pelletdem/v1/service.proto",
         "pdtest/health.proto", "pdtest/reflection.proto"],
        check=True)
    sys.path.insert(0, gen)


class ServiceTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="pelletdem-py-")
        generate_stubs(cls.tmp)
        global grpc, service_pb2, service_pb2_grpc, scenario_pb2, health_pb2, health_pb2_grpc
        global reflection_pb2, reflection_pb2_grpc
        import grpc  # noqa: F401  (python3-grpcio)
        from pelletdem.v1 import scenario_pb2, service_pb2, service_pb2_grpc
        from pdtest import health_pb2, health_pb2_grpc, reflection_pb2, reflection_pb2_grpc
        cls.log = open(os.path.join(cls.tmp, "pelletdemd.log"), "w")
        from daemon import start_daemon
        cls.server, cls.address = start_daemon(ARGS.pelletdemd, os.path.join(cls.tmp, "store"), stderr=cls.log)
        cls.channel = grpc.insecure_channel(cls.address)
        grpc.channel_ready_future(cls.channel).result(timeout=20)
        cls.stub = service_pb2_grpc.SimulationServiceStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        cls.server.send_signal(signal.SIGTERM)
        try:
            rc = cls.server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            cls.server.kill()
            rc = cls.server.wait()
        cls.log.close()
        shutil.rmtree(cls.tmp, ignore_errors=True)
        if rc != 0:
            raise RuntimeError("pelletdemd exited with %d" % rc)

    def test_health(self):
        health = health_pb2_grpc.HealthStub(self.channel)
        for service in ("", "pelletdem.v1.SimulationService"):
            r = health.Check(health_pb2.HealthCheckRequest(service=service), timeout=10)
            self.assertEqual(r.status, health_pb2.HealthCheckResponse.SERVING, service)

    def test_reflection_lists_the_services(self):
        refl = reflection_pb2_grpc.ServerReflectionStub(self.channel)
        requests = [reflection_pb2.ServerReflectionRequest(list_services=""),
                    reflection_pb2.ServerReflectionRequest(
                        file_containing_symbol="pelletdem.v1.SimulationService")]
        responses = list(refl.ServerReflectionInfo(iter(requests), timeout=10))
        self.assertEqual(len(responses), 2)
        names = {s.name for s in responses[0].list_services_response.service}
        self.assertIn("pelletdem.v1.SimulationService", names)
        self.assertIn("grpc.health.v1.Health", names)
        self.assertTrue(responses[1].file_descriptor_response.file_descriptor_proto)

    def test_submit_and_watch(self):
        scenario = scenario_pb2.Scenario()
        scenario.tumbling_can.SetInParent()
        scenario.time_step = 1e-5
        scenario.settle_time = 0.05
        scenario.duration = 0.1
        scenario.steady_start = 0.02
        scenario.sample_mass = 0.1
        scenario.pellet_model = "simple"
        run = self.stub.SubmitRun(service_pb2.SubmitRunRequest(scenario=scenario), timeout=10).run
        self.assertRegex(run.run_id, r"^r-\d{8}T\d{6}-[0-9a-f]{6}$")
        self.assertEqual(run.state, service_pb2.RUN_STATE_QUEUED)
        self.assertAlmostEqual(run.scenario.tumbling_can.rpm, 50.0)  # default filled in

        events = list(self.stub.WatchRun(service_pb2.WatchRunRequest(run_id=run.run_id), timeout=120))
        self.assertEqual(events[0].type, service_pb2.WATCH_EVENT_TYPE_STATE)
        self.assertEqual(events[-1].type, service_pb2.WATCH_EVENT_TYPE_FINISHED)
        final = events[-1].run
        self.assertEqual(final.state, service_pb2.RUN_STATE_SUCCEEDED, final.error)
        samples = [e for e in events if e.type == service_pb2.WATCH_EVENT_TYPE_SAMPLE]
        self.assertEqual(len(samples), final.samples)
        self.assertEqual([e.sample_index for e in samples], list(range(len(samples))))
        self.assertGreaterEqual(len(samples), 9)
        self.assertTrue(all(e.sample.particles > 0 for e in samples))
        self.assertGreater(final.summary.normal.mean, 0)
        self.assertLessEqual(final.summary.normal.ci95_low, final.summary.normal.mean)

        # a late watcher gets the whole series again, flagged as replay
        late = list(self.stub.WatchRun(service_pb2.WatchRunRequest(run_id=run.run_id), timeout=60))
        replayed = [e for e in late if e.type == service_pb2.WATCH_EVENT_TYPE_SAMPLE]
        self.assertEqual(len(replayed), final.samples)
        self.assertTrue(all(e.replay for e in replayed))

        series = self.stub.GetTimeSeries(service_pb2.GetTimeSeriesRequest(run_id=run.run_id), timeout=10)
        self.assertEqual(series.total, final.samples)
        self.assertAlmostEqual(series.samples[-1].time, samples[-1].sample.time)

        table = self.stub.GetComparisonTable(
            service_pb2.GetComparisonTableRequest(run_ids=[run.run_id]), timeout=10)
        self.assertEqual(table.rows[0].run_id, run.run_id)
        self.assertAlmostEqual(table.rows[0].ratio_to_can, 1.0)

    def test_list_runs_in_pages(self):
        # five queued-or-finished runs of our own, then page through every run two at a time
        for _ in range(5):
            self.stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=SHORT), timeout=10)
        everything = [r.run_id for r in self.stub.ListRuns(service_pb2.ListRunsRequest(), timeout=10).runs]
        self.assertGreaterEqual(len(everything), 5)
        paged, token, pages = [], "", 0
        while True:
            page = self.stub.ListRuns(service_pb2.ListRunsRequest(page_size=2, page_token=token), timeout=10)
            self.assertLessEqual(len(page.runs), 2)
            paged += [r.run_id for r in page.runs]
            pages += 1
            token = page.next_page_token
            if not token:
                break
        self.assertEqual(paged, everything)  # the same runs, newest first, none twice
        self.assertEqual(pages, (len(everything) + 1) // 2)
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.ListRuns(service_pb2.ListRunsRequest(page_size=2, page_token="../etc"), timeout=10)
        self.assertEqual(e.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(e.exception.details(), "page_token is not a page token of this server")

    def test_time_series_pages(self):
        # 30000 samples (every 1e-5 s for 0.3 s): more than a page, and more than a default
        # client's 4 MiB in one answer
        long = ('{"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.3, '
                '"outputInterval": 1e-5, "sampleMass": 0.1}')
        run = self.stub.SubmitRun(service_pb2.SubmitRunRequest(scenario_json=long), timeout=10).run
        final = list(self.stub.WatchRun(service_pb2.WatchRunRequest(run_id=run.run_id), timeout=300))[-1].run
        self.assertEqual(final.state, service_pb2.RUN_STATE_SUCCEEDED)
        self.assertEqual(final.samples, 30000)
        first = self.stub.GetTimeSeries(service_pb2.GetTimeSeriesRequest(run_id=run.run_id), timeout=30)
        self.assertEqual(first.total, 30000)
        self.assertEqual(len(first.samples), 10000)  # the server's page
        self.assertEqual(first.next_index, 10000)
        self.assertLess(first.ByteSize(), 4 << 20)
        got, start, pages = [], 0, 0
        while start < first.total:
            page = self.stub.GetTimeSeries(service_pb2.GetTimeSeriesRequest(run_id=run.run_id, start_index=start,
                                                                            max_samples=7000), timeout=30)
            self.assertLessEqual(len(page.samples), 7000)
            got += page.samples
            start = page.next_index
            pages += 1
        self.assertEqual(pages, 5)
        self.assertEqual(len(got), 30000)
        times = [s.time for s in got]
        self.assertEqual(times, sorted(times))
        self.assertAlmostEqual(times[-1], 0.3, places=6)
        past = self.stub.GetTimeSeries(service_pb2.GetTimeSeriesRequest(run_id=run.run_id, start_index=40000),
                                       timeout=30)
        self.assertEqual((len(past.samples), past.next_index), (0, 30000))

    def test_bad_scenario_is_invalid_argument(self):
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.SubmitRun(service_pb2.SubmitRunRequest(
                scenario_json='{"tumblingCan": {"rpm": -5}}'), timeout=10)
        self.assertEqual(e.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(e.exception.details(), "scenario.tumbling_can.rpm must be > 0, got -5")

    def test_unknown_run_is_not_found(self):
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.GetRun(service_pb2.GetRunRequest(run_id="r-20000101T000000-000000"), timeout=10)
        self.assertEqual(e.exception.code(), grpc.StatusCode.NOT_FOUND)
        with self.assertRaises(grpc.RpcError) as e:
            list(self.stub.WatchRun(service_pb2.WatchRunRequest(run_id="nope"), timeout=10))
        self.assertEqual(e.exception.code(), grpc.StatusCode.NOT_FOUND)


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
