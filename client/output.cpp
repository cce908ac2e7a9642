#include "client/output.hpp"

#include <google/protobuf/util/json_util.h>
#include <spdlog/fmt/fmt.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "server/api/scenario_api.hpp"
#include "solver/scenarios/chutes.hpp"

namespace pelletdem::client {

// ---- text ----

std::string stateName(v1::RunState s) { return server::api::runStateName(s); }

std::string clockText(double seconds) {
  if (!(seconds >= 0) || !std::isfinite(seconds)) return "?";
  const long s = std::lround(seconds);
  if (s >= 3600) return fmt::format("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60);
  return fmt::format("{}:{:02}", s / 60, s % 60);
}

std::string progressBar(double fraction, int width) {
  const int n = std::clamp(static_cast<int>(std::floor(fraction * width + 1e-9)), 0, width);
  std::string bar;
  bar.reserve(static_cast<std::size_t>(width) + 2);
  bar.push_back('[');
  bar.append(static_cast<std::size_t>(n), '#');
  bar.append(static_cast<std::size_t>(width - n), '-');
  bar.push_back(']');
  return bar;
}

ProgressLine::ProgressLine() : tty_(isatty(STDERR_FILENO) == 1) {}
ProgressLine::~ProgressLine() { clear(); }

void ProgressLine::update(double fraction, const std::string& text, bool force) {
  const auto now = std::chrono::steady_clock::now();
  if (tty_) {
    if (!force && shown_ && now - last_ < std::chrono::milliseconds(100)) return;
    std::fprintf(stderr, "\r\033[K%s", text.c_str());
    std::fflush(stderr);
    shown_ = true;
    last_ = now;
    return;
  }
  const int tenth = static_cast<int>(std::floor(std::clamp(fraction, 0.0, 1.0) * 10 + 1e-9));
  if (!force && tenth <= lastTenth_) return;
  lastTenth_ = std::max(lastTenth_, tenth);
  std::fprintf(stderr, "%s\n", text.c_str());
  std::fflush(stderr);
}

void ProgressLine::message(const std::string& line) {
  clear();
  std::fprintf(stderr, "%s\n", line.c_str());
  std::fflush(stderr);
}

void ProgressLine::clear() {
  if (tty_ && shown_) {
    std::fprintf(stderr, "\r\033[K");
    std::fflush(stderr);
  }
  shown_ = false;
}

// ---- runs ----

JsonValue summaryJson(const v1::ForceSummary& s) {
  std::vector<std::pair<std::string, JsonValue>> extras;
  for (const auto& [k, v] : s.extras()) extras.emplace_back(k, jsonNumber(v));
  std::sort(extras.begin(), extras.end(), [](const auto& a, const auto& b) { return a.first < b.first; });  // (a map: any order)
  return jsonObject({
      {"mean_normal_force", jsonNumber(s.normal().mean())},
      {"normal_ci95", jsonList({jsonNumber(s.normal().ci95_low()), jsonNumber(s.normal().ci95_high())})},
      {"mean_tangential_force", jsonNumber(s.tangential().mean())},
      {"tangential_ci95",
       jsonList({jsonNumber(s.tangential().ci95_low()), jsonNumber(s.tangential().ci95_high())})},
      {"tangential_to_normal", jsonNumber(s.tangential_to_normal())},
      {"batches", jsonNumber(s.normal().batches())},
      {"window_start", jsonNumber(s.window_start())},
      {"window_end", jsonNumber(s.window_end())},
      {"extras", jsonObject(std::move(extras))},
  });
}

JsonValue runJson(const v1::Run& r, bool withScenario) {
  std::vector<JsonValue> warnings;
  for (const auto& w : r.warnings()) warnings.push_back(jsonString(w));
  std::vector<std::pair<std::string, JsonValue>> f = {
      {"run_id", jsonString(r.run_id())},
      {"state", jsonString(stateName(r.state()))},
      {"progress", jsonNumber(r.progress())},
      {"phase", jsonString(r.phase())},
      {"simulated_time", jsonNumber(r.simulated_time())},
      {"duration", jsonNumber(r.duration())},
      {"eta_seconds", r.eta_seconds() >= 0 ? jsonNumber(r.eta_seconds()) : jsonNull()},
      {"wall_seconds", jsonNumber(r.wall_seconds())},
      {"scenario_kind", jsonString(r.scenario_kind())},
      {"pellet_model", jsonString(r.pellet_model())},
      {"chute_type", r.chute_type().empty() ? jsonNull() : jsonString(r.chute_type())},
      {"created_at", jsonString(r.created_at())},
      {"started_at", r.started_at().empty() ? jsonNull() : jsonString(r.started_at())},
      {"finished_at", r.finished_at().empty() ? jsonNull() : jsonString(r.finished_at())},
      {"error", r.error().empty() ? jsonNull() : jsonString(r.error())},
      {"samples", jsonNumber(r.samples())},
      {"threads", jsonNumber(r.threads())},
      {"cancel_requested", jsonBool(r.cancel_requested())},
      {"resumes", jsonNumber(r.resumes())},
      {"checkpoint_time", r.checkpoint_time() > 0 ? jsonNumber(r.checkpoint_time()) : jsonNull()},
      {"resumed_from", r.resumed_from().empty() ? jsonNull() : jsonString(r.resumed_from())},
      {"executor", jsonString(r.executor().empty() ? "local" : r.executor())},
      {"slurm_job_id", r.slurm_job_id().empty() ? jsonNull() : jsonString(r.slurm_job_id())},
      {"slurm_node", r.slurm_node().empty() ? jsonNull() : jsonString(r.slurm_node())},
      {"warnings", jsonList(std::move(warnings))},
      {"summary", r.has_summary() ? summaryJson(r.summary()) : jsonNull()},
  };
  if (withScenario) {
    std::string s;
    google::protobuf::util::JsonPrintOptions opts;
    opts.preserve_proto_field_names = true;
    (void)google::protobuf::util::MessageToJsonString(r.scenario(), &s, opts);
    f.emplace_back("scenario", jsonParse(s));
  }
  return jsonObject(std::move(f));
}

std::string summaryText(const v1::Run& r) {
  std::string s = fmt::format("run {}  {}  {}{}{} / {}  ({} wall)\n", r.run_id(), stateName(r.state()),
                              r.scenario_kind(), r.chute_type().empty() ? "" : " ", r.chute_type(),
                              r.pellet_model(), clockText(r.wall_seconds()));
  if (!r.error().empty()) s += "  error: " + r.error() + "\n";
  if (r.has_summary()) {
    const auto& m = r.summary();
    s += fmt::format("  steady window            {:.3f} - {:.3f} s ({} batches)\n", m.window_start(),
                     m.window_end(), m.normal().batches());
    s += fmt::format("  mean compressive force   {:.5g} N  (95 % CI {:.5g} - {:.5g})\n", m.normal().mean(),
                     m.normal().ci95_low(), m.normal().ci95_high());
    s += fmt::format("  mean tangential force    {:.5g} N  (95 % CI {:.5g} - {:.5g})\n",
                     m.tangential().mean(), m.tangential().ci95_low(), m.tangential().ci95_high());
    s += fmt::format("  tangential / compressive {:.4g}\n", m.tangential_to_normal());
    std::string extras;
    const std::map<std::string, double> sorted(m.extras().begin(), m.extras().end());  // (a map: any order)
    for (const auto& [k, v] : sorted) extras += fmt::format("{}{}={:.6g}", extras.empty() ? "" : ", ", k, v);
    if (!extras.empty()) s += "  " + extras + "\n";
  } else if (r.samples() > 0) {
    s += fmt::format("  {} samples stored (partial time series, no summary)\n", r.samples());
  }
  for (const auto& w : r.warnings()) s += "  warning: " + w + "\n";
  return s;
}

// ---- the comparison table ----

namespace {

std::string g(double v) { return fmt::format("{:.4g}", v); }

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

}  // namespace

std::string tableText(const v1::GetComparisonTableResponse& t, const std::string& format,
                      std::vector<std::pair<std::string, JsonValue>> extra) {
  auto summaryValue = [](const v1::ComparisonRow& r, const std::string& name) {
    const auto f = r.summary().find(name);
    return f == r.summary().end() ? std::nan("") : f->second;
  };
  if (format == "json") {
    std::vector<JsonValue> rows;
    for (const auto& r : t.rows()) {
      // chutes: each zone's pellets, mean compressive force and residence time
      std::vector<std::pair<std::string, JsonValue>> zones;
      for (const auto& z : solver::scenarios::chuteZoneNames()) {
        const std::string n = "zone_" + z;
        if (!r.summary().contains(n + "_pellets")) continue;
        zones.emplace_back(z, jsonObject({{"pellets", jsonNumber(summaryValue(r, n + "_pellets"))},
                                          {"mean_normal_force", jsonNumber(summaryValue(r, n + "_mean_normal_force"))},
                                          {"residence_time", jsonNumber(summaryValue(r, n + "_residence_time"))}}));
      }
      rows.push_back(jsonObject({
          {"run_id", jsonString(r.run_id())},
          {"scenario", jsonString(r.scenario())},
          {"pellet_model", jsonString(r.pellet_model())},
          {"chute_type", r.chute_type().empty() ? jsonNull() : jsonString(r.chute_type())},
          {"parameters", jsonString(r.parameters())},
          {"mean_normal_force", jsonNumber(r.mean_normal_force())},
          {"normal_ci95", jsonList({jsonNumber(r.normal_ci95_low()), jsonNumber(r.normal_ci95_high())})},
          {"mean_tangential_force", jsonNumber(r.mean_tangential_force())},
          {"tangential_ci95",
           jsonList({jsonNumber(r.tangential_ci95_low()), jsonNumber(r.tangential_ci95_high())})},
          {"tangential_to_normal", jsonNumber(r.tangential_to_normal())},
          {"ratio_to_can", r.has_ratio_to_can() ? jsonNumber(r.ratio_to_can()) : jsonNull()},
          {"domain_mean_normal_force", jsonNumber(r.domain_mean_normal_force())},
          {"domain_normal_ci95",
           jsonList({jsonNumber(r.domain_normal_ci95_low()), jsonNumber(r.domain_normal_ci95_high())})},
          {"domain_ratio_to_can", r.has_domain_ratio_to_can() ? jsonNumber(r.domain_ratio_to_can()) : jsonNull()},
          {"domain_mean_tangential_force", jsonNumber(r.domain_mean_tangential_force())},
          {"touching_mean_normal_force", jsonNumber(r.touching_mean_normal_force())},
          {"touching_fraction", jsonNumber(r.touching_fraction())},
          {"touching_ratio_to_can", r.has_touching_ratio_to_can() ? jsonNumber(r.touching_ratio_to_can()) : jsonNull()},
          {"tangential_vector_mean", jsonNumber(r.tangential_vector_mean())},
          {"tangential_to_normal_vector", jsonNumber(r.tangential_to_normal_vector())},
          {"mobilisation_mean", jsonNumber(summaryValue(r, "mobilisation_mean"))},
          {"coulomb_fraction", jsonNumber(summaryValue(r, "coulomb_fraction"))},
          {"zones", zones.empty() ? jsonNull() : jsonObject(std::move(zones))},
          {"finished_at", jsonString(r.finished_at())},
      }));
    }
    std::vector<std::pair<std::string, JsonValue>> top = {
        {"rows", jsonList(std::move(rows))},
        {"reference_run_id",
         t.reference_run_id().empty() ? jsonNull() : jsonString(t.reference_run_id())}};
    for (auto& e : extra) top.push_back(std::move(e));
    return jsonText(jsonObject(std::move(top))) + "\n";
  }

  // domain (the paper's statistic), region and touching side by side, each with its ratio to the can
  auto ratio = [](bool has, double v) { return has ? g(v) : std::string("-"); };
  const std::vector<std::string> head = {"scenario", "pellet_model", "chute_type", "Fn domain [N]",
                                         "domain 95% CI", "x can", "Fn region [N]", "region 95% CI",
                                         "x can", "Fn touching [N]", "x can", "touching", "Ft/Fn",
                                         "|sum Ft|/Fn", "parameters", "run_id"};
  std::vector<std::vector<std::string>> cells;
  for (const auto& r : t.rows())
    cells.push_back({r.scenario(), r.pellet_model(), r.chute_type().empty() ? "-" : r.chute_type(),
                     g(r.domain_mean_normal_force()),
                     g(r.domain_normal_ci95_low()) + " - " + g(r.domain_normal_ci95_high()),
                     ratio(r.has_domain_ratio_to_can(), r.domain_ratio_to_can()), g(r.mean_normal_force()),
                     g(r.normal_ci95_low()) + " - " + g(r.normal_ci95_high()),
                     ratio(r.has_ratio_to_can(), r.ratio_to_can()), g(r.touching_mean_normal_force()),
                     ratio(r.has_touching_ratio_to_can(), r.touching_ratio_to_can()), g(r.touching_fraction()),
                     g(r.tangential_to_normal()), g(r.tangential_to_normal_vector()), r.parameters(), r.run_id()});
  std::string out;
  if (format == "csv") {
    const std::vector<std::string> csvHead = {
        "scenario", "pellet_model", "chute_type", "mean_normal_force", "normal_ci95_low",
        "normal_ci95_high", "mean_tangential_force", "tangential_ci95_low", "tangential_ci95_high",
        "tangential_to_normal", "ratio_to_can", "domain_mean_normal_force", "domain_normal_ci95_low",
        "domain_normal_ci95_high", "domain_ratio_to_can", "touching_mean_normal_force", "touching_fraction",
        "touching_ratio_to_can", "tangential_vector_mean", "tangential_to_normal_vector", "parameters", "run_id"};
    for (std::size_t i = 0; i < csvHead.size(); ++i) {
      if (i) out.push_back(',');
      out.append(csvHead[i]);
    }
    out.push_back('\n');
    for (const auto& r : t.rows()) {
      const std::vector<std::string> f = {
          r.scenario(), r.pellet_model(), r.chute_type(), fmt::format("{}", r.mean_normal_force()),
          fmt::format("{}", r.normal_ci95_low()), fmt::format("{}", r.normal_ci95_high()),
          fmt::format("{}", r.mean_tangential_force()), fmt::format("{}", r.tangential_ci95_low()),
          fmt::format("{}", r.tangential_ci95_high()), fmt::format("{}", r.tangential_to_normal()),
          r.has_ratio_to_can() ? fmt::format("{}", r.ratio_to_can()) : "",
          fmt::format("{}", r.domain_mean_normal_force()), fmt::format("{}", r.domain_normal_ci95_low()),
          fmt::format("{}", r.domain_normal_ci95_high()),
          r.has_domain_ratio_to_can() ? fmt::format("{}", r.domain_ratio_to_can()) : "",
          fmt::format("{}", r.touching_mean_normal_force()), fmt::format("{}", r.touching_fraction()),
          r.has_touching_ratio_to_can() ? fmt::format("{}", r.touching_ratio_to_can()) : "",
          fmt::format("{}", r.tangential_vector_mean()), fmt::format("{}", r.tangential_to_normal_vector()),
          r.parameters(), r.run_id()};
      for (std::size_t i = 0; i < f.size(); ++i) {
        if (i) out.push_back(',');
        out.append(csvField(f[i]));
      }
      out.push_back('\n');
    }
    return out;
  }
  if (format == "md") {
    auto line = [&](const std::vector<std::string>& c) {
      std::string l = "|";
      for (const auto& x : c) l += " " + x + " |";
      return l + "\n";
    };
    out += line(head);
    out += line(std::vector<std::string>(head.size(), "---"));
    for (const auto& c : cells) out += line(c);
    return out;
  }
  // text: aligned columns
  std::vector<std::size_t> w(head.size());
  for (std::size_t i = 0; i < head.size(); ++i) w[i] = head[i].size();
  for (const auto& c : cells)
    for (std::size_t i = 0; i < c.size(); ++i) w[i] = std::max(w[i], c[i].size());
  auto line = [&](const std::vector<std::string>& c) {
    std::string l;
    for (std::size_t i = 0; i < c.size(); ++i) {
      l.append(c[i]);
      if (i + 1 < c.size()) l.append(w[i] - c[i].size() + 2, ' ');
    }
    l.push_back('\n');
    return l;
  };
  out += line(head);
  for (const auto& c : cells) out += line(c);
  if (t.rows().empty()) out += "(no SUCCEEDED runs)\n";
  out += "Fn domain: mean compressive force over every pellet in the simulation, zeros included (the paper's); "
         "region: over the region of interest; touching: over pellets with a contact (touching: their fraction)\n";
  if (!t.reference_run_id().empty())
    out += "x can: each mean / the same mean of run " + t.reference_run_id() + " (tumbling can)\n";
  return out;
}

}  // namespace pelletdem::client
