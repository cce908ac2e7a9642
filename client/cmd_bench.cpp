// pelletdem bench CASE [--threads N] [--steps N] [--json]: solver throughput on the cases that
// mirror the LIGGGHTS baseline (shared/bench/README.md; set-up in solver/bench_cases.hpp).
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>
#include <algorithm>

#include "client/commands.hpp"
#include "solver/bench_cases.hpp"

namespace pelletdem::client {

namespace {

struct BenchArgs {
  std::string caseName;
  int threads = 1;
  std::uint64_t steps = 0;      // 0: the case's timed steps
  std::uint64_t prepSteps = 0;  // 0: the case's preparation
  bool prepGiven = false;
  bool json = false;
  std::uint32_t spheres = 0;  // scaling cases
  std::uint64_t contactsEvery = 0;  // > 0: sample the contacts instead of timing
};

std::string number(double v, const char* fmt) {
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

/// Peak resident set of this process (VmHWM), bytes; 0 if unknown.
double peakResidentBytes() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return 0;
  char line[256];
  double kb = 0;
  while (std::fgets(line, sizeof line, f))
    if (std::sscanf(line, "VmHWM: %lf kB", &kb) == 1) break;
  std::fclose(f);
  return kb * 1024;
}

void runScalingCommand(const BenchArgs& a) {
  namespace b = solver::bench;
  const b::ScalingCase c = a.caseName == "scale-dense" ? b::ScalingCase::Dense : b::ScalingCase::Flowing;
  if (a.spheres == 0) throw CommandError("--spheres N is required for " + a.caseName);
  // the default steps keep each size near a few seconds: ~2e7 sphere-steps timed, and at least
  // 20 (dense) or 200 steps (flowing: enough for neighbour rebuilds to count)
  const std::uint64_t minSteps = c == b::ScalingCase::Dense ? 20 : 200;
  const std::uint64_t steps = a.steps > 0 ? a.steps : std::max<std::uint64_t>(minSteps, 20'000'000ull / a.spheres);
  const std::uint64_t prep = a.prepGiven ? a.prepSteps : std::max<std::uint64_t>(5, steps / 4);
  const double before = peakResidentBytes();
  const b::ScalingResult r = b::runScaling(c, a.spheres, a.threads, prep, steps);
  const double peak = peakResidentBytes();
  const double bytesPerSphere = (peak - before) / r.spheres;
  if (a.json) {
    std::printf(
        "{\"case\": \"%s\", \"spheres\": %u, \"steps\": %llu, \"threads\": %d, \"seconds\": %s, "
        "\"seconds_per_step\": %s, \"ns_per_sphere_step\": %s, \"sphere_steps_per_s\": %s, "
        "\"contacts_per_sphere\": %s, \"neighbor_rebuilds\": %llu, \"peak_rss_bytes\": %s, "
        "\"bytes_per_sphere\": %s}\n",
        r.caseName.c_str(), r.spheres, static_cast<unsigned long long>(r.steps), r.threads,
        number(r.seconds, "%.6f").c_str(), number(r.secondsPerStep, "%.6g").c_str(),
        number(r.nanosecondsPerSphereStep, "%.4g").c_str(),
        number(r.spheres * static_cast<double>(r.steps) / r.seconds, "%.6g").c_str(),
        number(r.contactsPerSphere, "%.3f").c_str(), static_cast<unsigned long long>(r.neighborRebuilds),
        number(peak, "%.0f").c_str(), number(bytesPerSphere, "%.0f").c_str());
  } else {
    std::printf("%s: %u spheres, %llu steps, %d thread%s: %.4g s/step, %.4g ns per sphere-step, %.2f contacts "
                "per sphere, %llu rebuilds; peak RSS %.1f MiB (%.0f bytes per sphere above the start)\n",
                r.caseName.c_str(), r.spheres, static_cast<unsigned long long>(r.steps), r.threads,
                r.threads == 1 ? "" : "s", r.secondsPerStep, r.nanosecondsPerSphereStep, r.contactsPerSphere,
                static_cast<unsigned long long>(r.neighborRebuilds), peak / 1048576.0, bytesPerSphere);
  }
}

// The contacts of one instant, pair and wall contacts apart: |Ft| / (mu_s |Fn|) and the fraction
// at the Coulomb limit over those with Fn > 0, and the spheres' sums of |Fn| and |Ft| (each pair
// contact counts on both of its spheres: the paper's per-particle sums).
struct ContactTally {
  double mobilisation = 0;
  std::uint64_t contacts = 0, atLimit = 0;
  void add(double fn, double ft) {
    if (!(fn > 0)) return;
    const double m = ft / (solver::bench::kBenchInteraction.staticFriction * fn);
    mobilisation += m;
    ++contacts;
    // (the tolerance of LIGGGHTS' six printed digits, which its side of the comparison reads)
    if (m >= 1.0 - 1e-4) ++atLimit;
  }
};

void runContactsCommand(const BenchArgs& a) {
  namespace b = solver::bench;
  const b::BenchCase c = b::parseBenchCase(a.caseName);
  const b::BenchCaseSpec spec = b::benchCaseSpec(c);
  const std::uint64_t prep = a.prepGiven ? a.prepSteps : spec.prepSteps;
  const std::uint64_t steps = a.steps > 0 ? a.steps : spec.timedSteps;
  std::unique_ptr<solver::Simulation> sim = b::makeBenchWorld(c, a.threads);
  sim->advance(prep);
  b::startBenchSegment(c, *sim);
  ContactTally pairs, walls;
  double sumFn = 0, sumFt = 0, spheres = 0;
  int samples = 0;
  if (!a.json) std::printf("step  pair_contacts  pair_mobilisation  pair_at_limit  wall_contacts  wall_mobilisation  wall_at_limit  fn_over_ft\n");
  for (std::uint64_t done = 0; done + a.contactsEvery <= steps; done += a.contactsEvery) {
    sim->advance(a.contactsEvery);
    ContactTally p, w;
    double fn = 0, ft = 0;
    sim->forEachPairContact([&](std::uint32_t, std::uint32_t, double n, double t) {
      p.add(n, t);
      fn += 2 * std::abs(n);
      ft += 2 * t;
    });
    const std::size_t n = sim->spheres().position.size();
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < sim->wallContactCount(static_cast<solver::SphereIndex>(i)); ++k) {
        const solver::WallContact& wc = sim->wallContact(static_cast<solver::SphereIndex>(i), k);
        w.add(wc.normalForce, wc.tangentialForce);
        fn += std::abs(wc.normalForce);
        ft += wc.tangentialForce;
      }
    if (!a.json)
      std::printf("%llu  %llu  %.4f  %.4f  %llu  %.4f  %.4f  %.3f\n", static_cast<unsigned long long>(done + a.contactsEvery),
                  static_cast<unsigned long long>(p.contacts), p.contacts ? p.mobilisation / p.contacts : 0.0,
                  p.contacts ? double(p.atLimit) / p.contacts : 0.0, static_cast<unsigned long long>(w.contacts),
                  w.contacts ? w.mobilisation / w.contacts : 0.0, w.contacts ? double(w.atLimit) / w.contacts : 0.0,
                  ft > 0 ? fn / ft : 0.0);
    pairs.mobilisation += p.mobilisation, pairs.contacts += p.contacts, pairs.atLimit += p.atLimit;
    walls.mobilisation += w.mobilisation, walls.contacts += w.contacts, walls.atLimit += w.atLimit;
    sumFn += fn, sumFt += ft, spheres += static_cast<double>(n);
    ++samples;
  }
  if (samples == 0) throw CommandError("--contacts " + std::to_string(a.contactsEvery) + " is more than the " +
                                       std::to_string(steps) + " steps of the segment: no sample");
  auto ratio = [](double x, std::uint64_t d) { return d ? x / static_cast<double>(d) : 0.0; };
  std::printf(
      "%s{\"case\": \"%s\", \"samples\": %d, \"every\": %llu, \"pair_contacts_per_sample\": %s, "
      "\"pair_mobilisation\": %s, \"pair_at_coulomb_limit\": %s, \"wall_contacts_per_sample\": %s, "
      "\"wall_mobilisation\": %s, \"wall_at_coulomb_limit\": %s, \"fn_over_ft\": %s, \"spheres\": %s}\n",
      a.json ? "" : "mean: ", b::benchCaseName(c), samples, static_cast<unsigned long long>(a.contactsEvery),
      number(double(pairs.contacts) / samples, "%.1f").c_str(), number(ratio(pairs.mobilisation, pairs.contacts), "%.4f").c_str(),
      number(ratio(double(pairs.atLimit), pairs.contacts), "%.4f").c_str(),
      number(double(walls.contacts) / samples, "%.1f").c_str(), number(ratio(walls.mobilisation, walls.contacts), "%.4f").c_str(),
      number(ratio(double(walls.atLimit), walls.contacts), "%.4f").c_str(),
      number(sumFt > 0 ? sumFn / sumFt : 0.0, "%.4f").c_str(), number(spheres / samples, "%.1f").c_str());
}

void runBenchCommand(const BenchArgs& a) {
  namespace b = solver::bench;
  if (a.contactsEvery > 0) {
    if (a.caseName == "scale-dense" || a.caseName == "scale-flow")
      throw CommandError("--contacts applies to drum-179, drum-6000, stream and drum-pellets, not " + a.caseName);
    return runContactsCommand(a);
  }
  if (a.caseName == "scale-dense" || a.caseName == "scale-flow") return runScalingCommand(a);
  const b::BenchCase c = b::parseBenchCase(a.caseName);
  b::BenchOptions o;
  o.threads = a.threads;
  if (a.steps > 0) o.timedSteps = a.steps;
  if (a.prepGiven) o.prepSteps = a.prepSteps;
  // progress on a terminal only: scripts read stdout, and stderr stays quiet for them
  std::function<void(const char*, double)> progress;
  if (::isatty(STDERR_FILENO)) {
    progress = [](const char* phase, double f) {
      std::fprintf(stderr, "\r%s %5.1f %%", phase, 100 * f);
      std::fflush(stderr);
    };
  }
  const b::BenchResult r = b::runBench(c, o, progress);
  if (progress) std::fprintf(stderr, "\r%*s\r", 20, "");
  const double spheres = std::round(r.spheres * 10) / 10;
  if (a.json) {
    std::printf(
        "{\"case\": \"%s\", \"spheres\": %s, \"steps\": %llu, \"threads\": %d, \"seconds\": %s, "
        "\"sphere_steps_per_s\": %s}\n",
        r.caseName.c_str(), number(spheres, "%.10g").c_str(),
        static_cast<unsigned long long>(r.steps), r.threads, number(r.seconds, "%.6f").c_str(),
        number(r.sphereStepsPerSecond, "%.6g").c_str());
  } else {
    std::printf(
        "%s: %s spheres (mean; %u -> %u), %llu steps, %d thread%s: %.3f s, %.4g sphere-steps/s "
        "(prep %llu steps in %.1f s, %llu neighbour rebuilds timed)\n",
        r.caseName.c_str(), number(spheres, "%.10g").c_str(), r.spheresAtStart, r.spheresAtEnd,
        static_cast<unsigned long long>(r.steps), r.threads, r.threads == 1 ? "" : "s", r.seconds,
        r.sphereStepsPerSecond, static_cast<unsigned long long>(r.prepSteps), r.prepSeconds,
        static_cast<unsigned long long>(r.neighborRebuilds));
  }
}

}  // namespace

void addBenchCommand(CLI::App& app) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = app.add_subcommand(
      "bench", "solver throughput on the LIGGGHTS comparison cases (sphere-steps per second)");
  std::vector<std::string> cases = solver::bench::benchCaseNames();
  cases.push_back("scale-dense");
  cases.push_back("scale-flow");
  cmd->add_option("CASE", args->caseName,
                  "drum-179, drum-6000 or stream (the LIGGGHTS cases), drum-pellets (500 rigid 3-sphere pellets in the drum: for --contacts), or scale-dense / scale-flow with --spheres N "
                  "(cost per step and memory per sphere against N)")
      ->required()
      ->check(CLI::IsMember(cases));
  cmd->add_option("--spheres", args->spheres, "scale-dense / scale-flow: spheres (100 - 20000000)")
      ->check(CLI::Range(100u, 20'000'000u));
  cmd->add_option("--threads", args->threads, "OpenMP threads of the run (default 1)")
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--steps", args->steps,
                  "timed steps instead of the case's (100000 drum-179, 20000 drum-6000 and "
                  "stream; for quick checks)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--prep-steps", args->prepSteps,
                  "untimed preparation steps instead of the case's (20000 drums, 57804 stream; for "
                  "quick checks only: the figures then differ from the baseline's)")
      ->check(CLI::NonNegativeNumber)
      ->each([args](const std::string&) { args->prepGiven = true; });
  cmd->add_option("--contacts", args->contactsEvery,
                  "instead of timing: every N steps of the segment, the contacts' friction mobilisation "
                  "|Ft| / (mu_s |Fn|), the fraction at the Coulomb limit (pair and wall contacts apart) and the "
                  "spheres' sum of |Fn| over their sum of |Ft|; bench/liggghts-contacts.sh computes the same in LIGGGHTS")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--json", args->json,
                "print {\"case\", \"spheres\", \"steps\", \"threads\", \"seconds\", "
                "\"sphere_steps_per_s\"}");
  cmd->callback([args] { runBenchCommand(*args); });
}

}  // namespace pelletdem::client
