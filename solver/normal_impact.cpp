#include "solver/normal_impact.hpp"

#include <cmath>
#include <map>
#include <mutex>
#include <numbers>
#include <utility>

namespace pelletdem::solver {

namespace {
// the scale-free force: the elastic term and the damping of the overlap rate w = u'
double scaledForce(double u, double w, double gamma, bool clamped) {
  if (!(u > 0)) return 0.0;
  const double f = u * std::sqrt(u) + gamma * std::sqrt(std::sqrt(u)) * w;
  return clamped && f < 0 ? 0.0 : f;
}

struct Crossing {
  double speed, time;  // |u'| and tau where u returns to 0
};

Crossing integrate(double dampingFactor, bool clamped) {
  const double gamma = std::sqrt(1.5) * dampingFactor;
  // tau step: the elastic contact lasts 3.218 scaled units; 1e-3 resolves it 3000 times (the
  // restitution converges to 1e-6 of its step-halved value); the loop ends at u = 0 or tau = 1e5
  constexpr double h = 1e-3;
  double u = 0, w = 1, t = 0;
  auto acc = [&](double uu, double ww) { return -scaledForce(uu, ww, gamma, clamped); };
  for (long k = 0; k < 100'000'000L; ++k) {
    const double k1u = w, k1w = acc(u, w);
    const double k2u = w + 0.5 * h * k1w, k2w = acc(u + 0.5 * h * k1u, w + 0.5 * h * k1w);
    const double k3u = w + 0.5 * h * k2w, k3w = acc(u + 0.5 * h * k2u, w + 0.5 * h * k2w);
    const double k4u = w + h * k3w, k4w = acc(u + h * k3u, w + h * k3w);
    const double un = u + h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u);
    const double wn = w + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w);
    if (un <= 0 && k > 0) {
      const double f = u / (u - un);  // linear interpolation of the crossing within the step
      return {-(w + f * (wn - w)), t + f * h};
    }
    u = un;
    w = wn;
    t += h;
  }
  return {0.0, t};  // (never: an overdamped contact still ends, slowly)
}

double elasticDuration() {
  static const double tau = integrate(0.0, false).time;
  return tau;
}
}  // namespace

NormalImpact scaleFreeImpact(double dampingFactor, NormalLaw law) {
  const Crossing c = integrate(dampingFactor, law == NormalLaw::HertzTsujiClamped);
  return {c.speed, c.time / elasticDuration()};
}

double dampingFactorFor(double restitution, NormalLaw law) {
  if (restitution >= 1.0) return 0.0;
  if (law == NormalLaw::HertzTsuji) return 2.0 * std::sqrt(5.0 / 6.0) * std::abs(dampingBeta(restitution));
  // solved once per restitution (a few material pairs a world; each solve ~60 impacts)
  static std::mutex mutex;
  static std::map<double, double> solved;
  {
    const std::lock_guard<std::mutex> lock(mutex);
    if (const auto it = solved.find(restitution); it != solved.end()) return it->second;
  }
  // e(D) falls monotonically from 1 at D = 0 towards 0; bracket, then bisect to 1e-10 of D
  double lo = 0, hi = 1;
  while (scaleFreeImpact(hi, law).restitution > restitution) {
    lo = hi;
    hi *= 2;
  }
  for (int k = 0; k < 60 && hi - lo > 1e-10 * hi; ++k) {
    const double mid = 0.5 * (lo + hi);
    (scaleFreeImpact(mid, law).restitution > restitution ? lo : hi) = mid;
  }
  const double d = 0.5 * (lo + hi);
  const std::lock_guard<std::mutex> lock(mutex);
  solved.emplace(restitution, d);
  return d;
}

}  // namespace pelletdem::solver
