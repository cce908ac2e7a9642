// The service end to end: the real pelletdemd on port 0 with a temporary store, driven by the
// real pelletdem client binary (paths from CMake). Scenarios are tiny (36 pellets, 0.1 s).
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "server/store/results_store.hpp"

#include "tests/server/process_harness.hpp"

namespace {

using namespace pelletdem::testing;

/// 36 pellets, settle 0.05 s, 0.1 s of tumbling; time_step 1e-5 s.
const char* kShort = R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1,
  "steadyStart": 0.02, "sampleMass": 0.1})";
/// A few seconds of wall time: long enough to be killed after its first checkpoint.
const char* kMid = R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 4,
  "steadyStart": 0.5, "sampleMass": 0.1})";
/// Like kShort but 60 s of tumbling: runs until cancelled.
const char* kLong = R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 60,
  "sampleMass": 0.1})";

std::string jsonField(const std::string& json, const std::string& key) {
  const std::regex re("\"" + key + "\"\\s*:\\s*\"([^\"]*)\"");
  std::smatch m;
  return std::regex_search(json, m, re) ? m[1].str() : "";
}

double jsonNumber(const std::string& json, const std::string& key) {
  const std::regex re("\"" + key + "\"\\s*:\\s*([-0-9.eE+]+)");
  std::smatch m;
  return std::regex_search(json, m, re) ? std::stod(m[1].str()) : -1;
}

class Service : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = tempDir("svc");
    store_ = root_ / "store";
    std::ofstream(root_ / "short.json") << kShort;
    std::ofstream(root_ / "long.json") << kLong;
  }
  void TearDown() override { fs::remove_all(root_); }

  std::string file(const char* name) const { return (root_ / name).string(); }

  std::string submit(const Daemon& d, const char* scenario) {
    const Result r = cli(d.address(), {"submit", "--file", file(scenario), "--json"});
    EXPECT_EQ(r.rc, 0) << r.err;
    const std::string id = jsonField(r.out, "run_id");
    EXPECT_FALSE(id.empty()) << r.out;
    EXPECT_EQ(jsonField(r.out, "state"), "QUEUED") << r.out;
    return id;
  }

  /// Polls `status ID --json` until `pred(json)` or the timeout; returns the last json.
  template <class P>
  std::string waitStatus(const Daemon& d, const std::string& id, P pred,
                         std::chrono::seconds timeout = 60s) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    std::string json;
    while (std::chrono::steady_clock::now() < end) {
      const Result r = cli(d.address(), {"status", id, "--json"});
      json = r.out;
      if (r.rc == 0 && pred(json)) return json;
      std::this_thread::sleep_for(50ms);
    }
    ADD_FAILURE() << "status never matched: " << json;
    return json;
  }

  std::string waitRunningWithSamples(const Daemon& d, const std::string& id) {
    return waitStatus(d, id, [](const std::string& j) {
      return jsonField(j, "state") == "RUNNING" && jsonNumber(j, "samples") >= 2;
    });
  }

  fs::path root_, store_;
};

TEST_F(Service, SubmitWatchStatusTable) {
  Daemon d(store_, {"--workers", "2"});
  const std::string id = submit(d, "short.json");
  ASSERT_FALSE(id.empty());
  EXPECT_TRUE(std::regex_match(id, std::regex(R"(r-\d{8}T\d{6}-[0-9a-f]{6})"))) << id;

  const Result w = cli(d.address(), {"watch", id});
  EXPECT_EQ(w.rc, 0) << w.err;
  EXPECT_NE(w.out.find("SUCCEEDED"), std::string::npos) << w.out;
  EXPECT_NE(w.out.find("mean compressive force"), std::string::npos) << w.out;
  EXPECT_NE(w.err.find("100%"), std::string::npos) << w.err;  // the progress line

  const Result s = cli(d.address(), {"status", id, "--json"});
  EXPECT_EQ(s.rc, 0) << s.err;
  EXPECT_EQ(jsonField(s.out, "state"), "SUCCEEDED");
  EXPECT_EQ(jsonField(s.out, "scenario_kind"), "tumbling_can");
  EXPECT_EQ(jsonNumber(s.out, "progress"), 1.0);
  EXPECT_GT(jsonNumber(s.out, "mean_normal_force"), 0.0) << s.out;
  EXPECT_NE(s.out.find("\"scenario\""), std::string::npos);

  const Result list = cli(d.address(), {"status"});
  EXPECT_EQ(list.rc, 0);
  EXPECT_NE(list.out.find(id), std::string::npos);

  // a late watcher gets the samples so far and the end; several watchers at once
  std::vector<pid_t> watchers;
  const fs::path wdir = tempDir("watchers");
  const std::vector<std::string> outs = {"o0", "o1", "o2"}, errs = {"e0", "e1", "e2"};
  for (int i = 0; i < 3; ++i)
    watchers.push_back(spawn({PELLETDEM_BIN, "--server", d.address(), "watch", id, "--json"},
                             wdir / outs[i], wdir / errs[i]));
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(waitFor(watchers[i], 60s), 0);
    EXPECT_EQ(jsonField(readAll(wdir / outs[i]), "state"), "SUCCEEDED");
  }
  fs::remove_all(wdir);

  for (const char* fmt : {"json", "csv", "md", "text"}) {
    const Result t = cli(d.address(), {"table", "--format", fmt});
    EXPECT_EQ(t.rc, 0) << t.err;
    EXPECT_NE(t.out.find(id), std::string::npos) << fmt << ": " << t.out;
  }
  const Result t = cli(d.address(), {"table", id, "--format", "json"});
  EXPECT_NE(t.out.find("\"rows\""), std::string::npos);
  EXPECT_EQ(jsonField(t.out, "pellet_model"), "simple");
  EXPECT_EQ(jsonField(t.out, "scenario"), "tumbling_can");
  EXPECT_NEAR(jsonNumber(t.out, "ratio_to_can"), 1.0, 1e-12) << t.out;
  EXPECT_NE(t.out.find("\"normal_ci95\""), std::string::npos);

  // submit --watch prints the id and ends with the summary
  const Result sw = cli(d.address(), {"submit", "--file", file("short.json"), "--pellet",
                                      "sphere_equivalent", "--seed", "7", "--watch"});
  EXPECT_EQ(sw.rc, 0) << sw.err;
  EXPECT_NE(sw.out.find("sphere_equivalent"), std::string::npos) << sw.out;
}

TEST_F(Service, CancelStopsARunningRunAndKeepsItsSeries) {
  Daemon d(store_);
  const std::string id = submit(d, "long.json");
  waitRunningWithSamples(d, id);
  const auto t0 = std::chrono::steady_clock::now();
  const Result c = cli(d.address(), {"cancel", id, "--json"});
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(c.rc, 0) << c.err;
  EXPECT_EQ(jsonField(c.out, "state"), "CANCELLED") << c.out;
  EXPECT_LT(seconds, 1.5) << "cancel took " << seconds << " s";

  // the partial time series is stored and readable
  pelletdem::server::ResultsStore store(store_);
  const auto run = store.read(id);
  EXPECT_EQ(run.state, "CANCELLED");
  EXPECT_GE(run.timeseries.size(), 2u);
  EXPECT_FALSE(run.finishedAt.empty());

  // cancelling it again: FAILED_PRECONDITION, one line
  const Result again = cli(d.address(), {"cancel", id});
  EXPECT_NE(again.rc, 0);
  EXPECT_NE(again.err.find("FAILED_PRECONDITION"), std::string::npos) << again.err;
  EXPECT_EQ(lines(again.err), 1) << again.err;
}

// With 2 workers x 1 thread, a run alone borrows the idle worker's thread; when a second run
// starts it gives it back; with --fixed-threads it never borrows.
TEST_F(Service, IdleWorkersLendTheirThreads) {
  {
    Daemon d(store_, {"--workers", "2", "--threads-per-run", "1"});
    const std::string a = submit(d, "long.json");
    std::string j = waitRunningWithSamples(d, a);
    j = waitStatus(d, a, [](const std::string& s) { return jsonNumber(s, "threads") == 2; }, 10s);
    EXPECT_EQ(jsonNumber(j, "threads"), 2) << j;
    const std::string b = submit(d, "long.json");
    waitRunningWithSamples(d, b);
    j = waitStatus(d, a, [](const std::string& s) { return jsonNumber(s, "threads") == 1; }, 10s);
    EXPECT_EQ(jsonNumber(j, "threads"), 1) << j;
    EXPECT_EQ(jsonNumber(cli(d.address(), {"status", b, "--json"}).out, "threads"), 1);
    // the second run ends: the first gets both threads again
    EXPECT_EQ(cli(d.address(), {"cancel", b}).rc, 0);
    j = waitStatus(d, a, [](const std::string& s) { return jsonNumber(s, "threads") == 2; }, 10s);
    EXPECT_EQ(jsonNumber(j, "threads"), 2) << j;
    EXPECT_EQ(cli(d.address(), {"cancel", a}).rc, 0);
    EXPECT_EQ(jsonNumber(cli(d.address(), {"status", a, "--json"}).out, "threads"), 0);
  }
  Daemon fixed(store_, {"--workers", "2", "--threads-per-run", "1", "--fixed-threads"});
  const std::string c = submit(fixed, "long.json");
  const std::string j = waitRunningWithSamples(fixed, c);
  EXPECT_EQ(jsonNumber(j, "threads"), 1) << j;
  EXPECT_EQ(cli(fixed.address(), {"cancel", c}).rc, 0);
}

// `plot` draws Figure 7 from the stored can runs through gnuplot, as PNG and SVG, with its data
// and script beside it; without chute runs it says that Figure 8 is not drawn.
TEST_F(Service, PlotWritesFigureSevenAsPngAndSvg) {
  Daemon d(store_, {"--workers", "2"});
  const std::string id = submit(d, "short.json");
  ASSERT_EQ(cli(d.address(), {"watch", id}).rc, 0);
  const fs::path out = root_ / "my figures";  // (a space: no shell sees the path)
  const Result p = cli(d.address(), {"plot", "--out", out.string()});
  ASSERT_EQ(p.rc, 0) << p.err << p.out;
  EXPECT_NE(p.out.find("no chute runs: figure 8 not drawn"), std::string::npos) << p.out;
  const std::string png = readAll(out / "figure7.png");
  ASSERT_GT(png.size(), 1000u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  EXPECT_NE(readAll(out / "figure7.svg").find("<svg"), std::string::npos);
  const std::string dat = readAll(out / "figure7.dat");
  EXPECT_NE(dat.find(id), std::string::npos) << dat;  // the plotted row is the run's
  EXPECT_TRUE(fs::exists(out / "plots.gp"));
  EXPECT_FALSE(fs::exists(out / "figure8.png"));
  // the script names its files relative to its folder: gnuplot run there redraws them
  fs::remove(out / "figure7.png");
  ASSERT_EQ(std::system(("cd '" + out.string() + "' && gnuplot plots.gp").c_str()), 0);
  EXPECT_GT(fs::file_size(out / "figure7.png"), 1000u);
  // a missing gnuplot is one clear line
  const Result bad = cli(d.address(), {"plot", "--out", out.string(), "--gnuplot", "/nonexistent/gnuplot"});
  EXPECT_NE(bad.rc, 0);
  EXPECT_NE(bad.err.find("install gnuplot-nox"), std::string::npos) << bad.err;
  EXPECT_EQ(lines(bad.err), 1) << bad.err;
}

// `status --json` prints its keys in one order (the documented one, the same every time) and
// escapes control characters in the run's name; `pellets --json` too, in its own order.
TEST_F(Service, JsonOutputKeepsItsKeyOrderAndEscapesControlCharacters) {
  Daemon d(store_);
  std::ofstream(root_ / "named.json") << R"({"name": "can\u0001\ttab \"q\"", "tumblingCan": {}, "timeStep": 1e-5,
    "settleTime": 0.05, "duration": 0.1, "steadyStart": 0.02, "sampleMass": 0.1})";
  const std::string id = submit(d, "named.json");
  ASSERT_EQ(cli(d.address(), {"watch", id}).rc, 0);
  const Result a = cli(d.address(), {"status", id, "--json"});
  const Result b = cli(d.address(), {"status", id, "--json"});
  ASSERT_EQ(a.rc, 0) << a.err;
  EXPECT_EQ(a.out, b.out);
  std::size_t last = 0;
  for (const char* key : {"\"run_id\"", "\"state\"", "\"progress\"", "\"phase\"", "\"created_at\"", "\"samples\"",
                          "\"warnings\"", "\"summary\"", "\"scenario\""}) {
    const std::size_t at = a.out.find(key);
    ASSERT_NE(at, std::string::npos) << key << " in " << a.out;
    EXPECT_GT(at, last) << key << " out of order in " << a.out;
    last = at;
  }
  EXPECT_EQ(a.out.find('\x01'), std::string::npos) << "a raw control character";
  EXPECT_NE(a.out.find("can\\u0001\\ttab \\\"q\\\""), std::string::npos) << a.out;
  const Result p = cli(d.address(), {"pellets", "--json"});
  ASSERT_EQ(p.rc, 0) << p.err;
  EXPECT_LT(p.out.find("\"density\""), p.out.find("\"models\"")) << p.out;
  EXPECT_LT(p.out.find("\"name\""), p.out.find("\"variants\"")) << p.out;
}

// Once queued, `submit` says which fidelity it runs and the work it expects; without --fidelity
// it says that the scenario's own fields (the paper's full set-up by default) run.
TEST_F(Service, SubmitSaysItsFidelityAndExpectedWork) {
  Daemon d(store_);
  const Result quick = cli(d.address(), {"submit", "--file", file("short.json"), "--fidelity", "quick"});
  ASSERT_EQ(quick.rc, 0) << quick.err;
  EXPECT_NE(quick.err.find("submit: fidelity quick; 0.15 s simulated, "), std::string::npos) << quick.err;
  EXPECT_NE(quick.err.find(" on one thread"), std::string::npos) << quick.err;
  const Result none = cli(d.address(), {"submit", "--file", file("short.json")});
  ASSERT_EQ(none.rc, 0) << none.err;
  EXPECT_NE(none.err.find("submit: no fidelity given: the scenario's own fields (their defaults are the paper's "
                          "full set-up; --fidelity quick scales it down); 0.15 s simulated"),
            std::string::npos)
      << none.err;
  // status says it too, and whether the run keeps snapshots
  const Result st = cli(d.address(), {"status", quick.out.substr(0, quick.out.find('\n'))});  // (the run id)
  ASSERT_EQ(st.rc, 0) << st.err;
  EXPECT_NE(st.out.find("fidelity  quick\n"), std::string::npos) << st.out;
  EXPECT_NE(st.out.find("snapshots none\n"), std::string::npos) << st.out;
}

TEST_F(Service, CancellingAFinishedRunIsAFailedPrecondition) {
  Daemon d(store_);
  const std::string id = submit(d, "short.json");
  EXPECT_EQ(cli(d.address(), {"watch", id}).rc, 0);
  const Result c = cli(d.address(), {"cancel", id});
  EXPECT_NE(c.rc, 0);
  EXPECT_EQ(c.err.rfind("pelletdem: error: FAILED_PRECONDITION: ", 0), 0u) << c.err;
  EXPECT_NE(c.err.find("SUCCEEDED"), std::string::npos) << c.err;
  EXPECT_EQ(lines(c.err), 1);
}

TEST_F(Service, UnknownRunIsNotFound) {
  Daemon d(store_);
  for (const char* cmd : {"status", "watch", "cancel"}) {
    const Result r = cli(d.address(), {cmd, "r-20000101T000000-000000"});
    EXPECT_NE(r.rc, 0) << cmd;
    EXPECT_EQ(r.err.rfind("pelletdem: error: NOT_FOUND: ", 0), 0u) << cmd << ": " << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
  }
  const Result bad = cli(d.address(), {"status", "../../etc/passwd"});
  EXPECT_NE(bad.rc, 0);
  EXPECT_NE(bad.err.find("INVALID_ARGUMENT: run_id must be"), std::string::npos) << bad.err;
  const Result table = cli(d.address(), {"table", "r-20000101T000000-000000"});
  EXPECT_NE(table.err.find("NOT_FOUND"), std::string::npos) << table.err;
}

TEST_F(Service, FullQueueIsResourceExhausted) {
  Daemon d(store_, {"--workers", "1", "--max-queue", "1"});
  const std::string a = submit(d, "long.json");
  waitStatus(d, a, [](const std::string& j) { return jsonField(j, "state") == "RUNNING"; });
  const std::string b = submit(d, "long.json");  // waits in the queue
  const Result c = cli(d.address(), {"submit", "--file", file("long.json")});
  EXPECT_NE(c.rc, 0);
  EXPECT_NE(c.err.find("RESOURCE_EXHAUSTED"), std::string::npos) << c.err;
  EXPECT_EQ(lines(c.err), 1);
  // a queued run is cancelled at once, which frees the slot
  const Result cb = cli(d.address(), {"cancel", b, "--json"});
  EXPECT_EQ(jsonField(cb.out, "state"), "CANCELLED") << cb.out << cb.err;
  const std::string e = submit(d, "long.json");
  EXPECT_EQ(cli(d.address(), {"cancel", e}).rc, 0);
  EXPECT_EQ(cli(d.address(), {"cancel", a}).rc, 0);
}

TEST_F(Service, BadRequestsAreInvalidArgument) {
  Daemon d(store_);
  const Result mu = cli(d.address(), {"submit", "tumbling-can", "--mu-s", "12"});
  EXPECT_NE(mu.rc, 0);
  EXPECT_NE(mu.err.find("INVALID_ARGUMENT: scenario.interactions[0].static_friction must be <= 10, got 12"),
            std::string::npos)
      << mu.err;
  std::ofstream(root_ / "rpm.json") << R"({"tumblingCan": {"rpm": -5}})";
  const Result rpm = cli(d.address(), {"submit", "--file", file("rpm.json")});
  EXPECT_NE(rpm.err.find("INVALID_ARGUMENT: scenario.tumbling_can.rpm must be > 0, got -5"), std::string::npos)
      << rpm.err;
  const Result model = cli(d.address(), {"submit", "tumbling-can", "--pellet", "cube"});
  EXPECT_NE(model.err.find("INVALID_ARGUMENT: scenario.pellet_model must be one of"), std::string::npos)
      << model.err;
  EXPECT_EQ(lines(model.err), 1);
  // nothing was queued
  const Result list = cli(d.address(), {"status", "--json"});
  EXPECT_EQ(list.out.find("run_id"), std::string::npos) << list.out;
}

TEST_F(Service, FrictionFromTakesTheFrictionOfAFinishedRun) {
  // the calibration's chosen pair used by reference: a run with mu_s 0.31, mu_r 0.023, then a
  // run that names it
  Daemon d(store_);
  // not finished yet: refused, naming the field (a run that cannot finish meanwhile: the short
  // one could, the solver being fast enough, before the second submit arrives)
  const Result running = cli(d.address(), {"submit", "--file", file("long.json"), "--json"});
  ASSERT_EQ(running.rc, 0) << running.err;
  const std::string busy = jsonField(running.out, "run_id");
  const Result early = cli(d.address(), {"submit", "--file", file("short.json"), "--friction-from", busy});
  EXPECT_NE(early.err.find("INVALID_ARGUMENT: scenario.friction_from run " + busy + " is"), std::string::npos)
      << early.err;
  EXPECT_EQ(cli(d.address(), {"cancel", busy}).rc, 0);
  const Result first = cli(d.address(), {"submit", "--file", file("short.json"), "--mu-s", "0.31", "--mu-r",
                                         "0.023", "--json"});
  ASSERT_EQ(first.rc, 0) << first.err;
  const std::string ref = jsonField(first.out, "run_id");
  waitStatus(d, ref, [](const std::string& j) { return jsonField(j, "state") == "SUCCEEDED"; });
  const Result second = cli(d.address(), {"submit", "--file", file("short.json"), "--friction-from", ref, "--json"});
  ASSERT_EQ(second.rc, 0) << second.err;
  const std::string id = jsonField(second.out, "run_id");
  const std::string json = waitStatus(d, id, [](const std::string& j) { return jsonField(j, "state") == "SUCCEEDED"; });
  // every pellet interaction carries the referenced pair (the complete scenario holds the
  // values, not the reference, so that it can be submitted again as it is; the reference is a
  // root attribute friction_from of the run's file)
  EXPECT_TRUE(jsonField(json, "frictionFrom").empty() && jsonField(json, "friction_from").empty()) << json;
  // (the status JSON's keys come in no fixed order: look at each interaction object alone)
  int pelletPairs = 0;
  const std::regex object(R"(\{[^{}]*\})");
  for (auto it = std::sregex_iterator(json.begin(), json.end(), object); it != std::sregex_iterator(); ++it) {
    const std::string o = it->str();
    if (o.find("\"static_friction\"") == std::string::npos && o.find("\"staticFriction\"") == std::string::npos)
      continue;
    if (o.find("\"pellet\"") == std::string::npos) continue;
    ++pelletPairs;
    EXPECT_TRUE(std::regex_search(o, std::regex(R"(static_?[Ff]riction"\s*:\s*0\.31\b)"))) << o;
    EXPECT_TRUE(std::regex_search(o, std::regex(R"(rolling_?[Ff]riction"\s*:\s*0\.023\b)"))) << o;
  }
  EXPECT_GE(pelletPairs, 2) << json;  // pellet-pellet and pellet-steel
  // unknown run, bad id, and both a reference and a friction: one line naming the field
  const Result unknown = cli(d.address(), {"submit", "--file", file("short.json"), "--friction-from", "r-nope"});
  EXPECT_NE(unknown.err.find("INVALID_ARGUMENT: scenario.friction_from names no run of this server: r-nope"),
            std::string::npos)
      << unknown.err;
  EXPECT_EQ(lines(unknown.err), 1);
  const Result bad = cli(d.address(), {"submit", "--file", file("short.json"), "--friction-from", "../x"});
  EXPECT_NE(bad.err.find("scenario.friction_from must be a run id"), std::string::npos) << bad.err;
  std::ofstream(root_ / "both.json") << R"({"tumblingCan": {}, "frictionFrom": ")" << ref
                                     << R"(", "interactions": [{"materialA": "pellet", "materialB": "pellet",
    "staticFriction": 0.5}]})";
  const Result both = cli(d.address(), {"submit", "--file", file("both.json")});
  EXPECT_NE(both.err.find("INVALID_ARGUMENT: scenario.interactions[0] sets a pellet friction"), std::string::npos)
      << both.err;
}

TEST_F(Service, TlsAndBearerToken) {
  // a self-signed certificate for 127.0.0.1 made here with Debian's openssl, and a token file
  const fs::path cert = root_ / "cert.pem", key = root_ / "key.pem";
  const std::string gen = "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=pelletdem-test "
                          "-addext subjectAltName=IP:127.0.0.1 -keyout '" + key.string() + "' -out '" +
                          cert.string() + "' >/dev/null 2>&1";
  ASSERT_EQ(std::system(gen.c_str()), 0) << gen;
  std::ofstream(root_ / "token") << "s3cret-token-0123456789abcdef\n";
  std::ofstream(root_ / "wrong") << "not-the-token-0123456789abcdef\n";
  Daemon d(store_, {"--tls-cert", cert.string(), "--tls-key", key.string(), "--token-file", file("token")});
  const std::string ca = cert.string();
  // TLS without a token, with a wrong one: UNAUTHENTICATED, one line
  const Result none = cli(d.address(), {"--tls-ca", ca, "status"});
  EXPECT_NE(none.rc, 0);
  EXPECT_NE(none.err.find("UNAUTHENTICATED"), std::string::npos) << none.err;
  EXPECT_EQ(lines(none.err), 1) << none.err;
  const Result wrong = cli(d.address(), {"--tls-ca", ca, "--token-file", file("wrong"), "status"});
  EXPECT_NE(wrong.err.find("UNAUTHENTICATED: the bearer token is not valid"), std::string::npos) << wrong.err;
  const Result watchWrong = cli(d.address(), {"--tls-ca", ca, "--token-file", file("wrong"), "watch", "r-x"});
  EXPECT_NE(watchWrong.err.find("UNAUTHENTICATED"), std::string::npos) << watchWrong.err;
  // the right token over TLS: a run submitted, watched to its end and listed
  const Result sub = cli(d.address(), {"--tls-ca", ca, "--token-file", file("token"), "submit", "--file",
                                       file("short.json"), "--watch", "--json"});
  EXPECT_EQ(sub.rc, 0) << sub.err;
  EXPECT_EQ(jsonField(sub.out, "state"), "SUCCEEDED") << sub.out;
  const Result list = cli(d.address(), {"--tls-ca", ca, "--token-file", file("token"), "status", "--json"});
  EXPECT_EQ(list.rc, 0) << list.err;
  EXPECT_NE(list.out.find(jsonField(sub.out, "run_id")), std::string::npos) << list.out;
  // plaintext to the TLS port: not reachable
  const Result plain = cli(d.address(), {"--token-file", file("token"), "status"});
  EXPECT_NE(plain.rc, 0);
  EXPECT_NE(plain.err.find("cannot reach pelletdemd"), std::string::npos) << plain.err;
}

TEST_F(Service, UnwritableStoreFailsTheRunAndKeepsServing) {
  // the store's folder replaced by a file while a run computes (a full disk or a lost mount
  // look the same to the server: every write fails; root ignores permissions, so not chmod)
  Daemon d(store_);
  std::ofstream(root_ / "mid.json") << R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05,
    "duration": 1.0, "sampleMass": 0.1})";
  const std::string id = submit(d, "mid.json");
  waitStatus(d, id, [](const std::string& j) { return jsonField(j, "state") == "RUNNING"; });
  fs::rename(store_ / "runs", store_ / "runs.away");
  std::ofstream(store_ / "runs") << "not a folder";
  const std::string json =
      waitStatus(d, id, [](const std::string& j) { return jsonField(j, "state") == "FAILED"; }, 120s);
  EXPECT_NE(json.find("the result could not be stored"), std::string::npos) << json;
  // still serving, and the earlier files are intact once the folder is back
  const Result list = cli(d.address(), {"status", "--json"});
  EXPECT_EQ(list.rc, 0) << list.err;
  fs::remove(store_ / "runs");
  fs::rename(store_ / "runs.away", store_ / "runs");
  EXPECT_TRUE(fs::exists(store_ / "runs" / (id + ".h5")));  // the file of its start
}

TEST_F(Service, StreamsPerClientAreLimited) {
  Daemon d(store_, {"--max-streams-per-client", "2"});
  const std::string id = submit(d, "long.json");
  waitRunningWithSamples(d, id);
  // two watchers hold their streams open (the run lasts 60 s)
  std::vector<pid_t> watchers;
  for (const char* k : {"0", "1"}) {
    const fs::path out = root_ / (std::string("watch-out-") + k), err = root_ / (std::string("watch-err-") + k);
    watchers.push_back(spawn({PELLETDEM_BIN, "--server", d.address(), "watch", id}, out, err));
  }
  std::this_thread::sleep_for(1500ms);
  const Result third = cli(d.address(), {"watch", id});
  EXPECT_NE(third.rc, 0);
  EXPECT_NE(third.err.find("RESOURCE_EXHAUSTED: this client has 2 WatchRun streams open"), std::string::npos)
      << third.err;
  EXPECT_EQ(lines(third.err), 1) << third.err;
  // the run ends, the streams close, and the count with them
  EXPECT_EQ(cli(d.address(), {"cancel", id}).rc, 0);
  for (pid_t w : watchers) waitFor(w, 20s);
  const Result again = cli(d.address(), {"watch", id});
  EXPECT_EQ(again.err.find("RESOURCE_EXHAUSTED"), std::string::npos) << again.err;
}

TEST(Daemon, RefusesNonLoopbackWithoutTls) {
  const fs::path dir = tempDir("nontls");
  const fs::path store = dir / "store";
  const pid_t pid = spawn({PELLETDEMD_BIN, "--listen", "0.0.0.0:0", "--store", store.string()}, dir / "out",
                          dir / "err");
  EXPECT_EQ(waitFor(pid, 20s), 1);
  EXPECT_NE(readAll(dir / "err").find("--listen 0.0.0.0:0 is beyond loopback: give --tls-cert and --tls-key, "
                                      "or --insecure"),
            std::string::npos)
      << readAll(dir / "err");
  fs::remove_all(dir);
}

TEST_F(Service, RestartFindsEveryRun) {
  std::string done, cancelled, interrupted, killed;
  {
    Daemon d(store_);
    done = submit(d, "short.json");
    EXPECT_EQ(cli(d.address(), {"watch", done}).rc, 0);
    cancelled = submit(d, "long.json");
    waitRunningWithSamples(d, cancelled);
    EXPECT_EQ(cli(d.address(), {"cancel", cancelled}).rc, 0);
    interrupted = submit(d, "long.json");
    waitRunningWithSamples(d, interrupted);
    EXPECT_EQ(d.stop(SIGTERM), 0) << d.log();  // graceful: the running run is stored INTERRUPTED
  }
  {
    pelletdem::server::ResultsStore store(store_);
    EXPECT_EQ(store.read(interrupted).state, "INTERRUPTED");
    EXPECT_GE(store.read(interrupted).timeseries.size(), 2u);
  }
  {
    Daemon d(store_);
    killed = submit(d, "long.json");
    waitRunningWithSamples(d, killed);
    std::this_thread::sleep_for(300ms);  // a periodic write (--persist-interval 0.2)
    d.stop(SIGKILL);  // the server dies: the file still says RUNNING
  }
  {
    pelletdem::server::ResultsStore store(store_);
    EXPECT_EQ(store.read(killed).state, "RUNNING");
  }
  Daemon d(store_);
  const Result list = cli(d.address(), {"status", "--json"});
  ASSERT_EQ(list.rc, 0) << list.err;
  for (const auto& id : {done, cancelled, interrupted, killed})
    EXPECT_NE(list.out.find(id), std::string::npos) << id;
  auto state = [&](const std::string& id) { return jsonField(cli(d.address(), {"status", id, "--json"}).out, "state"); };
  EXPECT_EQ(state(done), "SUCCEEDED");
  EXPECT_EQ(state(cancelled), "CANCELLED");
  EXPECT_EQ(state(interrupted), "INTERRUPTED");
  EXPECT_EQ(state(killed), "INTERRUPTED");
  // the finished run is still in the table after the restart
  const Result t = cli(d.address(), {"table", "--format", "json"});
  EXPECT_NE(t.out.find(done), std::string::npos) << t.out;
  EXPECT_EQ(t.out.find(cancelled), std::string::npos);
}

// A tumbling can killed (SIGKILL) after a checkpoint goes on from it when the server
// comes back with --resume-interrupted, and ends with exactly the series and summary of the same
// scenario run without interruption; its checkpoint is removed once it has SUCCEEDED.
TEST_F(Service, KilledRunResumesFromItsCheckpointWithTheSameResult) {
  std::ofstream(root_ / "mid.json") << kMid;
  std::string killed, reference;
  const fs::path checkpoint = [&] {
    Daemon d(store_, {"--checkpoint-interval", "0.3"});
    killed = submit(d, "mid.json");
    const std::string j = waitStatus(d, killed, [](const std::string& j) { return jsonNumber(j, "checkpoint_time") > 0; });
    EXPECT_EQ(jsonField(j, "state"), "RUNNING") << j;  // still running: killed mid-way
    d.stop(SIGKILL);
    return store_ / "checkpoints" / (killed + ".ckpt");
  }();
  EXPECT_TRUE(fs::exists(checkpoint));
  {
    Daemon d(store_, {"--checkpoint-interval", "0.3", "--resume-interrupted"});
    const std::string j = waitStatus(
        d, killed,
        [](const std::string& j) {
          const std::string s = jsonField(j, "state");
          return s != "QUEUED" && s != "RUNNING" && s != "INTERRUPTED";
        },
        180s);
    EXPECT_EQ(jsonField(j, "state"), "SUCCEEDED") << j;
    EXPECT_EQ(jsonNumber(j, "resumes"), 1) << j;
    const std::string from = jsonField(j, "resumed_from");
    EXPECT_GT(std::atof(from.c_str()), 0.05) << "resumed from " << from;  // a checkpoint, not the start
    reference = submit(d, "mid.json");
    EXPECT_EQ(cli(d.address(), {"watch", reference}, 180s).rc, 0);
    // only INTERRUPTED runs resume
    const Result again = cli(d.address(), {"resume", killed});
    EXPECT_NE(again.rc, 0);
    EXPECT_NE(again.err.find("FAILED_PRECONDITION"), std::string::npos) << again.err;
    EXPECT_NE(again.err.find("only INTERRUPTED runs can be resumed"), std::string::npos) << again.err;
  }
  EXPECT_FALSE(fs::exists(checkpoint));
  pelletdem::server::ResultsStore store(store_);
  const auto a = store.read(killed), b = store.read(reference);
  ASSERT_EQ(a.timeseries.size(), b.timeseries.size());
  ASSERT_GT(a.timeseries.size(), 100u);
  for (std::size_t i = 0; i < a.timeseries.size(); ++i) {  // identical numbers, not close ones
    ASSERT_EQ(a.timeseries[i].time, b.timeseries[i].time) << i;
    ASSERT_EQ(a.timeseries[i].meanNormalForce, b.timeseries[i].meanNormalForce) << i;
    ASSERT_EQ(a.timeseries[i].meanTangentialForce, b.timeseries[i].meanTangentialForce) << i;
    ASSERT_EQ(a.timeseries[i].contacts, b.timeseries[i].contacts) << i;
    ASSERT_EQ(a.timeseries[i].kineticEnergy, b.timeseries[i].kineticEnergy) << i;
  }
  ASSERT_TRUE(a.summary && b.summary);
  EXPECT_EQ(a.summary->normal.mean, b.summary->normal.mean);
  EXPECT_EQ(a.summary->normal.low, b.summary->normal.low);
  EXPECT_EQ(a.summary->tangential.mean, b.summary->tangential.mean);
  EXPECT_EQ(a.attributes.at("steps"), b.attributes.at("steps"));
  EXPECT_EQ(a.attributes.at("resumes"), "1");
}

// ---- no request pins a worker, one store has one server, a failed run stays failed ----

/// Like kShort, but its settle advances in chunks of 5e6 steps (time_step 1e-8 s): a run that
/// shows no progress for a long time (no sample, no progress event), cheaply (36 pellets).
// (a settle chunk of 0.05 s is 5e6 steps: of 182 pellets, so that the run shows no progress
// for the 5 s the stall rule asks on an idle machine too; with 36 pellets the stall test failed
// on an idle 2-core host, passing only on a loaded one)
const char* kQuiet = R"({"tumblingCan": {}, "timeStep": 1e-8, "settleTime": 0.05, "duration": 0.1,
  "sampleMass": 0.5})";

TEST_F(Service, HostileScenariosAreRefusedBeforeTheyAreQueued) {
  Daemon d(store_);
  struct Case {
    const char* name;
    const char* json;
    const char* error;  // a part of the one-line error
  };
  const Case cases[] = {
      {"tiny_rate", R"({"fidelity": "quick", "chute": {"type": "hood", "massFlowRate": 0.01}})",
       "INVALID_ARGUMENT: scenario.chute.mass_flow_rate must be >= 0.1314 t/h"},
      {"subnormal_rate", R"({"fidelity": "quick", "chute": {"type": "hood", "massFlowRate": 1e-320}})",
       "INVALID_ARGUMENT: scenario.chute.mass_flow_rate must be 0 or a normal number"},
      {"subnormal_step", R"({"timeStep": 1e-320, "tumblingCan": {}})",
       "INVALID_ARGUMENT: scenario.time_step must be >= 1e-08, got 1e-320"},
      {"chute_samples", R"({"fidelity": "quick", "timeStep": 1e-5, "outputInterval": 1e-5, "duration": 1, "chute": {"type": "hood", "duration": 600}})",
       "RESOURCE_EXHAUSTED: scenario.output_interval gives 6e+07 samples"},
      {"bulk_overfill", R"({"bulkDensity": {"overfill": 4}})", "INVALID_ARGUMENT: scenario.bulk_density.overfill must be <= 3"},
      {"lift_below_fill", R"({"liftingCan": {"liftHeight": 0.1}})", "INVALID_ARGUMENT: scenario.lifting_can.lift_height"},
  };
  for (const auto& c : cases) {
    std::ofstream(root_ / (std::string(c.name) + ".json")) << c.json;
    const Result r = cli(d.address(), {"submit", "--file", file((std::string(c.name) + ".json").c_str())});
    EXPECT_EQ(r.rc, 1) << c.name << ": " << r.out;
    EXPECT_NE(r.err.find(c.error), std::string::npos) << c.name << ": " << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
  }
  const Result list = cli(d.address(), {"status", "--json"});
  EXPECT_EQ(list.out.find("\"run_id\""), std::string::npos) << "nothing was queued: " << list.out;
}

TEST_F(Service, CancelReachesAQuietPhaseWithinASecond) {
  std::ofstream(root_ / "quiet.json") << kQuiet;
  Daemon d(store_);
  const std::string id = submit(d, "quiet.json");
  waitStatus(d, id, [](const std::string& j) { return jsonField(j, "phase") == "settle"; });
  std::this_thread::sleep_for(500ms);  // inside a chunk of 5e6 steps (tens of seconds)
  const auto t0 = std::chrono::steady_clock::now();
  const Result c = cli(d.address(), {"cancel", id, "--json"});  // waits until the run stopped
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(jsonField(c.out, "state"), "CANCELLED") << c.out << c.err;
  EXPECT_LT(seconds, 1.0) << "cancel took " << seconds << " s";
}

TEST_F(Service, RunPastItsWallTimeLimitEndsFailedWithTheReason) {
  std::ofstream(root_ / "limited.json") << R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 60,
    "sampleMass": 0.1, "maxRunSeconds": 1})";
  Daemon d(store_);
  const std::string id = submit(d, "limited.json");
  const std::string j = waitStatus(d, id, [](const std::string& j) { return jsonField(j, "state") == "FAILED"; }, 60s);
  EXPECT_NE(jsonField(j, "error").find("ran past its wall-time limit of 1 s"), std::string::npos) << j;
  EXPECT_GE(jsonNumber(j, "wall_seconds"), 1.0) << j;
  EXPECT_GE(jsonNumber(j, "samples"), 1) << "its partial series is kept: " << j;
  // and the server's own limit caps the scenario's
  Daemon tight(root_ / "store2", {"--max-run-seconds", "10"});
  const Result r = cli(tight.address(), {"submit", "--file", file("limited.json")});
  EXPECT_EQ(r.rc, 0) << r.err;
  std::ofstream(root_ / "over.json") << R"({"tumblingCan": {}, "maxRunSeconds": 11})";
  const Result over = cli(tight.address(), {"submit", "--file", file("over.json")});
  EXPECT_NE(over.err.find("scenario.max_run_seconds must be <= 10 (the server's --max-run-seconds), got 11"),
            std::string::npos) << over.err;
}

TEST_F(Service, SecondServerOnTheSameStoreIsRefusedAndTheFirstKeepsItsRun) {
  Daemon first(store_);
  const std::string id = submit(first, "long.json");
  waitRunningWithSamples(first, id);
  const fs::path dir = tempDir("second");
  const pid_t second = spawn({PELLETDEMD_BIN, "--listen", "127.0.0.1:0", "--store", store_.string()}, dir / "out",
                             dir / "err");
  EXPECT_EQ(waitFor(second, 20s), 1);
  const std::string err = readAll(dir / "err");
  EXPECT_NE(err.find("pelletdemd: error: store " + store_.string() + " is in use by pelletdemd pid "), std::string::npos)
      << err;
  EXPECT_NE(err.find("listening on " + first.address()), std::string::npos) << err;
  EXPECT_EQ(lines(err), 1) << err;
  fs::remove_all(dir);
  // the first server's run goes on, untouched (not marked INTERRUPTED, not computed twice)
  std::this_thread::sleep_for(500ms);
  const std::string j = cli(first.address(), {"status", id, "--json"}).out;
  EXPECT_EQ(jsonField(j, "state"), "RUNNING") << j;
  pelletdem::server::ResultsStore reader(store_);  // (no lock: a reader)
  EXPECT_EQ(reader.read(id).state, "RUNNING");
  EXPECT_EQ(first.log().find("now INTERRUPTED"), std::string::npos) << first.log();
}

TEST_F(Service, SymlinkedStlIsRefusedAndNothingOfTheFileIsTold) {
  Daemon d(store_);
  { std::ofstream(root_ / "secret") << "TOPSECRET password line\n"; }
  fs::create_symlink(root_ / "secret", root_ / "chute.stl");
  std::ofstream(root_ / "custom.json") << R"({"fidelity": "quick", "chute": {"type": "custom", "customStlPath": ")"
                                       << (root_ / "chute.stl").string() << R"("}})";
  const Result r = cli(d.address(), {"submit", "--file", file("custom.json")});
  EXPECT_EQ(r.rc, 1);
  EXPECT_NE(r.err.find("INVALID_ARGUMENT: scenario.chute.custom_stl_path names no regular file the server can read "
                       "without following a symbolic link"),
            std::string::npos) << r.err;
  for (const char* leak : {"TOPSECRET", "password", "24"}) EXPECT_EQ(r.err.find(leak), std::string::npos) << r.err;
  // the file itself, not a link: no STL, and still nothing of its content or size
  fs::remove(root_ / "chute.stl");
  fs::copy_file(root_ / "secret", root_ / "chute.stl");
  const Result plain = cli(d.address(), {"submit", "--file", file("custom.json")});
  EXPECT_NE(plain.err.find("does not hold a valid STL mesh"), std::string::npos) << plain.err;
  for (const char* leak : {"TOPSECRET", "password", "24"}) EXPECT_EQ(plain.err.find(leak), std::string::npos) << plain.err;
}

TEST_F(Service, ClientTextIsEscapedInTheLog) {
  Daemon d(store_);
  const Result r = cli(d.address(), {"status", "r-1\n2099-01-01T00:00:00.000 info FORGED line"});
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.err.find("INVALID_ARGUMENT: run_id must be 1-64 characters"), std::string::npos) << r.err;
  EXPECT_EQ(lines(r.err), 1) << "the client's line too: " << r.err;
  std::ofstream(root_ / "model.json") << "{\"pelletModel\": \"x\\nFORGED model\", \"tumblingCan\": {}}";
  EXPECT_NE(cli(d.address(), {"submit", "--file", file("model.json")}).rc, 0);
  std::this_thread::sleep_for(200ms);
  const std::string log = d.log();
  EXPECT_EQ(log.find("\n2099-01-01"), std::string::npos) << "a forged line: " << log;
  EXPECT_EQ(log.find("\nFORGED"), std::string::npos) << log;
  EXPECT_NE(log.find("r-1\\n2099-01-01"), std::string::npos) << log;
  EXPECT_NE(log.find("x\\nFORGED model"), std::string::npos) << log;
}

TEST_F(Service, DamagedRunFileIsListedAsDamaged) {
  fs::create_directories(store_ / "runs");
  const std::string id = "r-20260101T000000-abcdef";
  { std::ofstream(store_ / "runs" / (id + ".h5")) << "\x89HDF\r\n\x1a\n torn by a disk"; }
  Daemon d(store_);
  const Result list = cli(d.address(), {"status", "--json"});
  EXPECT_NE(list.out.find(id), std::string::npos) << list.out;
  const Result one = cli(d.address(), {"status", id, "--json"});
  EXPECT_EQ(one.rc, 0) << one.err;
  EXPECT_EQ(jsonField(one.out, "state"), "DAMAGED") << one.out;
  EXPECT_NE(jsonField(one.out, "error").find("the run's file cannot be read: "), std::string::npos) << one.out;
  EXPECT_EQ(jsonField(one.out, "error").find(store_.string()), std::string::npos) << "no server path: " << one.out;
  const Result text = cli(d.address(), {"status"});
  EXPECT_NE(text.out.find("DAMAGED"), std::string::npos) << text.out;
  // left as it is: not cancelled, not resumed, not rewritten
  EXPECT_NE(cli(d.address(), {"cancel", id}).err.find("FAILED_PRECONDITION"), std::string::npos);
  EXPECT_NE(cli(d.address(), {"resume", id}).err.find("FAILED_PRECONDITION"), std::string::npos);
  EXPECT_EQ(readAll(store_ / "runs" / (id + ".h5")), "\x89HDF\r\n\x1a\n torn by a disk");
}

// The crash loop: a run that stalls its server (no progress) while the server dies is not resumed
// for ever. Here the run is killed twice in a quiet settle (chunks of 5e6 steps); the third
// server keeps it FAILED with the reason. A run that dies while it visibly computes is resumed
// (KilledRunResumesFromItsCheckpointWithTheSameResult, python_kill_test).
TEST_F(Service, RunThatStallsItsServerTwiceIsNotResumedAgain) {
  std::ofstream(root_ / "quiet.json") << kQuiet;
  std::string id;
  auto stallAndKill = [&](Daemon& d) {
    waitStatus(d, id, [](const std::string& j) { return jsonField(j, "phase") == "settle"; });
    std::this_thread::sleep_for(6500ms);  // > --stall 5 s, and a heartbeat (0.5 s) after it
    d.stop(SIGKILL);
  };
  {
    Daemon d(store_);
    id = submit(d, "quiet.json");
    stallAndKill(d);
  }
  {
    Daemon d(store_, {"--resume-interrupted"});
    EXPECT_NE(d.log().find("INTERRUPTED"), std::string::npos) << "once: resumed";
    stallAndKill(d);
  }
  Daemon d(store_, {"--resume-interrupted"});
  const std::string j = cli(d.address(), {"status", id, "--json"}).out;
  EXPECT_EQ(jsonField(j, "state"), "FAILED") << j;
  EXPECT_NE(jsonField(j, "error").find("the server died twice in a row while this run showed no progress"),
            std::string::npos) << j;
}

TEST(Client, CompareStartsAnEmbeddedServer) {
  const fs::path dir = tempDir("compare");
  std::ofstream(dir / "short.json") << kShort;
  unsetenv("PELLETDEM_SERVER");
  const Result r = cli("", {"compare", "--file", (dir / "short.json").string(), "--store",
                            (dir / "store").string(), "--workers", "2", "--format", "json", "--no-chutes"},
                       300s);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("embedded pelletdemd on 127.0.0.1:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("quick: 2 s of rotation"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("kept as given: duration, settle_time, steady_start"), std::string::npos) << r.err;
  EXPECT_EQ(jsonField(r.out, "fidelity"), "quick");
  for (const char* model : {"simple", "simple_bonded", "advanced", "advanced_bonded", "distribution",
                            "distribution_bonded", "sphere_equivalent"})
    EXPECT_NE(r.out.find(std::string("\"") + model + "\""), std::string::npos) << model;
  EXPECT_NE(r.out.find("\"ratio_to_can\""), std::string::npos);
  // the seven runs are in the store and the embedded server was stopped cleanly
  pelletdem::server::ResultsStore store(dir / "store");
  EXPECT_EQ(store.readAll().size(), 7u);
  EXPECT_NE(readAll(dir / "store" / "pelletdemd.log").find("stopped"), std::string::npos);
  fs::remove_all(dir);
}

TEST(Client, UnreachableServerIsOneLine) {
  const Result r = cli("127.0.0.1:1", {"status"}, 30s);
  EXPECT_NE(r.rc, 0);
  EXPECT_EQ(r.err.rfind("pelletdem: error: cannot reach pelletdemd at 127.0.0.1:1", 0), 0u) << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
}

// run --local writes its result beside --out and renames it onto it: an --out that is a device
// or a folder is refused before anything runs, and left as it was.
TEST(Client, RunLocalRefusesAnOutThatIsNotARegularFile) {
  const fs::path dir = fs::temp_directory_path() / ("pelletdem-out-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "s.json") << kShort;
  for (const fs::path& out : {fs::path("/dev/null"), dir}) {
    const Result r = cli("127.0.0.1:1", {"run", "--local", "--file", (dir / "s.json").string(), "--out", out.string()}, 30s);
    EXPECT_NE(r.rc, 0) << out;
    EXPECT_NE(r.err.find("--out " + out.string() + " is not a regular file"), std::string::npos) << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
  }
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
  EXPECT_TRUE(fs::is_directory(dir));
  fs::remove_all(dir);
}

TEST(Client, RunLocalWritesTheStoreLayout) {
  const fs::path dir = tempDir("local");
  std::ofstream(dir / "short.json") << kShort;
  const Result r = cli("", {"run", "--local", "--file", (dir / "short.json").string(), "--out",
                            (dir / "result.h5").string(), "--json"});
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_EQ(jsonField(r.out, "state"), "SUCCEEDED");
  EXPECT_NE(r.err.find("sim-s/s"), std::string::npos) << r.err;  // speed on the progress line
  const std::string id = jsonField(r.out, "run_id");
  // the file has the store's layout: a store can read it under its id
  fs::create_directories(dir / "store" / "runs");
  fs::copy_file(dir / "result.h5", dir / "store" / "runs" / (id + ".h5"));
  pelletdem::server::ResultsStore store(dir / "store");
  const auto run = store.read(id);
  EXPECT_EQ(run.state, "SUCCEEDED");
  EXPECT_EQ(run.scenarioKind, "tumbling_can");
  EXPECT_GE(run.timeseries.size(), 9u);
  ASSERT_TRUE(run.summary.has_value());
  EXPECT_GT(run.summary->normal.mean, 0);
  // no temporary left beside the result
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".pelletdem-run-"), std::string::npos);
  const Result bad = cli("", {"run", "--local", "--file", (dir / "missing.json").string(), "--out", "x.h5"});
  EXPECT_NE(bad.rc, 0);
  EXPECT_EQ(lines(bad.err), 1);
  fs::remove_all(dir);
}

}  // namespace
