#pragma once
/// Load balance of the threads of one step: each thread owns a contiguous share of the spheres
/// (in their spatial order), and a share's cost is not its size - a dense heap at the bottom of
/// a can has ten times the contacts of the spray above it. The shares are moved with the busy
/// time the threads measured (LAMMPS' `fix balance ... weight time` does the same for ranks).
/// Results do not depend on the shares (every sum takes its terms in one order), only speed.
#include <algorithm>
#include <cstddef>
#include <vector>

namespace pelletdem::solver {

/// The shares after one rebalance. `split` holds nt + 1 ascending fractions of the spheres
/// (0 first, 1 last), `busy` the time each of the nt threads spent on its share (any unit,
/// positive). Within a share the cost per sphere is taken as uniform; each inner boundary moves
/// halfway (damping: the timings are noisy) toward the point that splits the total cost evenly,
/// and no share gets less than a quarter of an even one. Returns `split` unchanged when the
/// sizes disagree, a share is empty or a time is not positive.
inline std::vector<double> rebalancedSplit(const std::vector<double>& split, const std::vector<double>& busy) {
  const std::size_t nt = busy.size();
  if (nt < 2 || split.size() != nt + 1) return split;
  double total = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    if (!(busy[t] > 0) || !(split[t + 1] > split[t])) return split;
    total += busy[t];
  }
  std::vector<double> out(split);
  std::size_t u = 0;
  double before = 0;  // the cost of the shares before u
  for (std::size_t t = 1; t < nt; ++t) {
    const double target = total * static_cast<double>(t) / static_cast<double>(nt);
    while (u + 1 < nt && before + busy[u] < target) before += busy[u++];
    const double even = split[u] + (target - before) / busy[u] * (split[u + 1] - split[u]);
    out[t] = split[t] + 0.5 * (even - split[t]);
  }
  // at least a quarter of an even share each (forward, then backward from the end)
  const double minShare = 0.25 / static_cast<double>(nt);
  for (std::size_t t = 1; t < nt; ++t) out[t] = std::max(out[t], out[t - 1] + minShare);
  for (std::size_t t = nt - 1; t >= 1; --t) out[t] = std::min(out[t], out[t + 1] - minShare);
  return out;
}

}  // namespace pelletdem::solver
