#include "client/report_html.hpp"

#include <google/protobuf/util/json_util.h>
#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace pelletdem::client::report {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
const std::array<const char*, 8> kColours = {"#4477aa", "#ee6677", "#228833", "#ccbb44",
                                             "#66ccee", "#aa3377", "#bbbbbb", "#000000"};
const std::array<const char*, 5> kZones = {"feed_belt", "free_fall", "chute", "landing", "receiving_belt"};

std::string num(double v, int digits = 3) {
  if (!std::isfinite(v)) return "&ndash;";
  return fmt::format("{:.{}g}", v, digits);
}

double summaryValue(const v1::ComparisonRow& r, const std::string& key) {
  const auto it = r.summary().find(key);
  return it == r.summary().end() ? kNaN : it->second;
}

std::string label(const v1::ComparisonRow& r) {
  std::string s = r.scenario() == "chute" ? r.chute_type() : r.scenario();
  std::replace(s.begin(), s.end(), '_', ' ');
  if (r.scenario() != "chute") s += ", " + r.pellet_model();
  return s;
}

bool drawn(const v1::ComparisonRow& r) {
  return r.state() == v1::RUN_STATE_SUCCEEDED && (r.scenario() == "tumbling_can" || r.scenario() == "chute");
}

// ---- SVG ----

// Ticks at 1, 2 or 5 times a power of ten covering [lo, hi].
std::vector<double> niceTicks(double lo, double hi, int target = 5) {
  if (!(hi > lo)) hi = lo + 1;
  const double raw = (hi - lo) / target;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  double step = p;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * p >= raw) {
      step = m * p;
      break;
    }
  std::vector<double> t;
  for (double v = std::ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step) t.push_back(std::abs(v) < 1e-12 * step ? 0 : v);
  return t;
}

struct Frame {
  double w = 720, h = 300, left = 64, right = 16, top = 28, bottom = 48;
  double x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  [[nodiscard]] double X(double x) const { return left + (x - x0) / (x1 - x0) * (w - left - right); }
  [[nodiscard]] double Y(double y) const { return h - bottom - (y - y0) / (y1 - y0) * (h - top - bottom); }
};

std::string svgOpen(const Frame& f, const std::string& title) {
  return fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {0} {1}\" width=\"{0}\" height=\"{1}\" role=\"img\" "
      "aria-label=\"{2}\"><rect width=\"100%\" height=\"100%\" fill=\"white\"/>"
      "<text x=\"{3}\" y=\"18\" font-size=\"14\" font-weight=\"bold\">{2}</text>",
      f.w, f.h, escapeHtml(title), f.left);
}

std::string axes(const Frame& f, const std::string& xlabel, const std::string& ylabel, bool xTicks = true) {
  std::string s;
  for (double t : niceTicks(f.y0, f.y1)) {
    s += fmt::format("<line x1=\"{}\" x2=\"{}\" y1=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#e4e4e4\"/>", f.left, f.w - f.right,
                     f.Y(t), f.Y(t));
    s += fmt::format("<text x=\"{}\" y=\"{:.1f}\" font-size=\"11\" text-anchor=\"end\">{}</text>", f.left - 6,
                     f.Y(t) + 4, num(t, 4));
  }
  if (xTicks)
    for (double t : niceTicks(f.x0, f.x1, 8))
      s += fmt::format("<text x=\"{:.1f}\" y=\"{}\" font-size=\"11\" text-anchor=\"middle\">{}</text>", f.X(t),
                       f.h - f.bottom + 16, num(t, 4));
  s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#444\"/>", f.left, f.top,
                   f.w - f.left - f.right, f.h - f.top - f.bottom);
  s += fmt::format("<text x=\"{:.1f}\" y=\"{}\" font-size=\"12\" text-anchor=\"middle\">{}</text>",
                   0.5 * (f.left + f.w - f.right), f.h - 8, escapeHtml(xlabel));
  s += fmt::format("<text transform=\"translate(14,{:.1f}) rotate(-90)\" font-size=\"12\" text-anchor=\"middle\">{}</text>",
                   0.5 * (f.top + f.h - f.bottom), escapeHtml(ylabel));
  return s;
}

std::string polyline(const Frame& f, const std::vector<double>& x, const std::vector<double>& y, const char* colour,
                     const char* dash = nullptr) {
  std::string pts;
  for (std::size_t i = 0; i < x.size() && i < y.size(); ++i)
    if (std::isfinite(x[i]) && std::isfinite(y[i])) pts += fmt::format("{:.1f},{:.1f} ", f.X(x[i]), f.Y(y[i]));
  return fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\"{} points=\"{}\"/>", colour,
                     dash ? fmt::format(" stroke-dasharray=\"{}\"", dash) : "", pts);
}

std::string legend(const Frame& f, const std::vector<std::pair<std::string, std::string>>& entries) {
  std::string s;
  double y = f.top + 14;
  for (const auto& [name, colour] : entries) {
    s += fmt::format("<line x1=\"{0}\" x2=\"{1}\" y1=\"{2:.1f}\" y2=\"{2:.1f}\" stroke=\"{3}\" stroke-width=\"2\"/>"
                     "<text x=\"{4}\" y=\"{5:.1f}\" font-size=\"11\">{6}</text>",
                     f.left + 10, f.left + 30, y, colour, f.left + 36, y + 4, escapeHtml(name));
    y += 15;
  }
  return s;
}

// The words of `parameters` that `base` does not have ("mu_s=0.2"): what sets a row apart.
std::string differing(const std::string& parameters, const std::string& base) {
  std::vector<std::string> baseWords;
  std::string w, out;
  for (std::size_t i = 0; i <= base.size(); ++i)
    if (i == base.size() || base[i] == ' ') {
      if (!w.empty()) baseWords.push_back(w);
      w.clear();
    } else {
      w += base[i];
    }
  for (std::size_t i = 0; i <= parameters.size(); ++i)
    if (i == parameters.size() || parameters[i] == ' ') {
      if (!w.empty() && std::find(baseWords.begin(), baseWords.end(), w) == baseWords.end())
        out += (out.empty() ? "" : " ") + w;
      w.clear();
    } else {
      w += parameters[i];
    }
  return out;
}

// Figure 7: the can's domain mean compressive force per pellet model with its 95 % CI.
std::string figure7(const std::vector<const ReportRun*>& cans, const ReportRun* reference) {
  Frame f;
  f.w = 720;
  f.h = 340;
  f.bottom = 96;
  f.x0 = -0.5;
  f.x1 = static_cast<double>(cans.size()) - 0.5;
  double top = 0;
  for (const auto* r : cans) top = std::max({top, r->row.domain_normal_ci95_high(), r->row.domain_mean_normal_force()});
  f.y1 = top > 0 ? 1.1 * top : 1;
  std::string s = svgOpen(f, "Figure 7. Tumbling can: mean compressive force per pellet (every pellet, 95 % CI)");
  s += axes(f, "pellet model", "mean compressive force [N]", false);
  const double bw = 0.6 * (f.X(1) - f.X(0));
  for (std::size_t i = 0; i < cans.size(); ++i) {
    const auto& r = cans[i]->row;
    const double x = f.X(static_cast<double>(i));
    s += fmt::format("<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"#4477aa\" fill-opacity=\"0.6\" stroke=\"#223\"/>",
                     x - bw / 2, f.Y(r.domain_mean_normal_force()), bw, f.Y(0) - f.Y(r.domain_mean_normal_force()));
    s += fmt::format("<line x1=\"{0:.1f}\" x2=\"{0:.1f}\" y1=\"{1:.1f}\" y2=\"{2:.1f}\" stroke=\"black\" stroke-width=\"1.5\"/>"
                     "<line x1=\"{3:.1f}\" x2=\"{4:.1f}\" y1=\"{1:.1f}\" y2=\"{1:.1f}\" stroke=\"black\"/>"
                     "<line x1=\"{3:.1f}\" x2=\"{4:.1f}\" y1=\"{2:.1f}\" y2=\"{2:.1f}\" stroke=\"black\"/>",
                     x, f.Y(std::clamp(r.domain_normal_ci95_low(), f.y0, f.y1)),
                     f.Y(std::clamp(r.domain_normal_ci95_high(), f.y0, f.y1)), x - 6, x + 6);
    std::string name = r.pellet_model();
    std::replace(name.begin(), name.end(), '_', ' ');
    // a model shown more than once (isolation runs) is told apart by what its parameters change
    const auto same = std::count_if(cans.begin(), cans.end(), [&](const ReportRun* c) {
      return c->row.pellet_model() == r.pellet_model();
    });
    if (same > 1 && reference && &r != &reference->row) {
      const std::string extra = differing(r.parameters(), reference->row.parameters());
      if (!extra.empty()) name += " (" + extra + ")";
    }
    s += fmt::format("<text transform=\"translate({:.1f},{:.1f}) rotate(-25)\" font-size=\"11\" text-anchor=\"end\">{}</text>",
                     x + 4, f.h - f.bottom + 14, escapeHtml(name));
  }
  return s + "</svg>";
}

// Figure 8: each chute's domain mean compressive force against time; the reference can dashed.
std::string figure8(const std::vector<const ReportRun*>& chutes, const ReportRun* reference) {
  Frame f;
  f.x1 = 0;
  double top = reference ? reference->row.domain_mean_normal_force() : 0;
  for (const auto* r : chutes)
    for (const auto& p : r->series) {
      f.x1 = std::max(f.x1, p.time());
      top = std::max(top, p.domain_mean_normal_force());
    }
  if (!(f.x1 > 0)) f.x1 = 1;
  f.y1 = top > 0 ? 1.1 * top : 1;
  std::string s = svgOpen(f, "Figure 8. Chutes: mean compressive force per pellet against time (every pellet)");
  s += axes(f, "time [s]", "mean compressive force [N]");
  std::vector<std::pair<std::string, std::string>> keys;
  for (std::size_t i = 0; i < chutes.size(); ++i) {
    std::vector<double> t, y;
    for (const auto& p : chutes[i]->series) {
      t.push_back(p.time());
      y.push_back(p.domain_mean_normal_force());
    }
    const char* c = kColours[i % kColours.size()];
    s += polyline(f, t, y, c);
    keys.emplace_back(label(chutes[i]->row), c);
  }
  if (reference) {
    const double v = reference->row.domain_mean_normal_force();
    s += polyline(f, {0, f.x1}, {v, v}, "#000000", "6,4");
    keys.emplace_back("tumbling can (" + reference->row.pellet_model() + ")", "#000000");
  }
  return s + legend(f, keys) + "</svg>";
}

// One run's series: domain and region compressive force and the domain tangential force, the
// averaging window shaded.
std::string seriesFigure(const ReportRun& r) {
  Frame f;
  f.w = 560;
  f.h = 240;
  f.x1 = 0;
  std::vector<double> t, dn, rn, dt;
  double top = 0;
  for (const auto& p : r.series) {
    t.push_back(p.time());
    dn.push_back(p.domain_mean_normal_force());
    rn.push_back(p.mean_normal_force());
    dt.push_back(p.domain_mean_tangential_force());
    top = std::max({top, p.domain_mean_normal_force(), p.mean_normal_force()});
    f.x1 = std::max(f.x1, p.time());
  }
  f.y1 = top > 0 ? 1.1 * top : 1;
  if (!(f.x1 > 0)) f.x1 = 1;
  std::string s = svgOpen(f, label(r.row) + " (" + r.row.run_id() + ")");
  const auto& sum = r.run.summary();
  if (sum.window_end() > sum.window_start())
    s += fmt::format("<rect x=\"{:.1f}\" y=\"{}\" width=\"{:.1f}\" height=\"{}\" fill=\"#f1ecd8\"/>",
                     f.X(sum.window_start()), f.top, f.X(sum.window_end()) - f.X(sum.window_start()),
                     f.h - f.top - f.bottom);
  s += axes(f, "time [s]", "force per pellet [N]");
  s += polyline(f, t, dn, kColours[0]) + polyline(f, t, rn, kColours[1], "4,3") + polyline(f, t, dt, kColours[2]);
  s += legend(f, {{"compressive, every pellet", kColours[0]},
                  {"compressive, region", kColours[1]},
                  {"tangential, every pellet", kColours[2]}});
  return s + "</svg>";
}

// an optional ratio to the can: a dash where the row has none
std::string ratio(bool has, double v) { return has ? num(v, 3) : "&ndash;"; }

std::string comparisonTable(const ReportData& d) {
  std::string s =
      "<table><thead><tr><th>run</th><th>parameters</th><th>Fn every pellet [N] (95 % CI)</th><th>&times; can</th>"
      "<th>Fn region [N] (95 % CI)</th><th>&times; can</th><th>Fn touching [N]</th><th>&times; can</th>"
      "<th>touching</th><th>Ft every pellet [N]</th><th>Fn/Ft (sum of |Ft|)</th><th>Fn/Ft (vector sum)</th>"
      "<th>mobilisation</th><th>at Coulomb limit</th><th>angle [deg]</th><th>state</th><th>run id</th></tr></thead><tbody>";
  for (const auto& rr : d.runs) {
    const auto& r = rr.row;
    const bool ref = r.run_id() == d.referenceRunId;
    const double ft = r.domain_mean_tangential_force();
    s += fmt::format("<tr{}>", ref ? " class=\"reference\"" : "");
    s += "<td>" + escapeHtml(label(r)) + (ref ? " (reference)" : "") + "</td>";
    s += "<td class=\"params\">" + escapeHtml(r.parameters()) + "</td>";
    s += fmt::format("<td>{} ({}&ndash;{})</td>", num(r.domain_mean_normal_force(), 4), num(r.domain_normal_ci95_low(), 4),
                     num(r.domain_normal_ci95_high(), 4));
    s += "<td>" + ratio(r.has_domain_ratio_to_can(), r.domain_ratio_to_can()) + "</td>";
    s += fmt::format("<td>{} ({}&ndash;{})</td>", num(r.mean_normal_force(), 4), num(r.normal_ci95_low(), 4),
                     num(r.normal_ci95_high(), 4));
    s += "<td>" + ratio(r.has_ratio_to_can(), r.ratio_to_can()) + "</td>";
    s += "<td>" + num(r.touching_mean_normal_force(), 4) + "</td>";
    s += "<td>" + ratio(r.has_touching_ratio_to_can(), r.touching_ratio_to_can()) + "</td>";
    s += "<td>" + num(r.touching_fraction(), 3) + "</td>";
    s += "<td>" + num(ft, 4) + "</td>";
    s += "<td>" + (ft > 0 ? num(r.domain_mean_normal_force() / ft, 3) : std::string("&ndash;")) + "</td>";
    s += "<td>" + (r.tangential_to_normal_vector() > 0 ? num(1 / r.tangential_to_normal_vector(), 3) : std::string("&ndash;")) +
         "</td>";
    s += "<td>" + num(summaryValue(r, "mobilisation_mean"), 3) + "</td>";
    s += "<td>" + num(summaryValue(r, "coulomb_fraction"), 3) + "</td>";
    s += "<td>" + num(summaryValue(r, "angle_of_repose_deg"), 3) + "</td>";
    std::string state = v1::RunState_Name(r.state());
    if (state.rfind("RUN_STATE_", 0) == 0) state = state.substr(10);
    s += "<td>" + escapeHtml(state) + "</td><td class=\"id\">" + escapeHtml(r.run_id()) + "</td></tr>";
  }
  return s + "</tbody></table>";
}

std::string zoneTable(const std::vector<const ReportRun*>& chutes) {
  std::string s = "<table><thead><tr><th>chute</th>";
  for (const char* z : kZones) s += fmt::format("<th>{}</th>", escapeHtml(z));
  s += "</tr></thead><tbody>";
  for (const auto* rr : chutes) {
    s += "<tr><td>" + escapeHtml(label(rr->row)) + "</td>";
    for (const char* z : kZones) {
      const std::string k = std::string("zone_") + z;
      s += fmt::format("<td>{} / {} N / {} s</td>", num(summaryValue(rr->row, k + "_pellets"), 4),
                       num(summaryValue(rr->row, k + "_mean_normal_force"), 3),
                       num(summaryValue(rr->row, k + "_residence_time"), 2));
    }
    s += "</tr>";
  }
  return s + "</tbody></table>";
}

std::string calibrationTable(const Calibration& c) {
  std::vector<const solver::scenarios::CalibrationPoint*> order;
  for (const auto& p : c.points) order.push_back(&p);
  std::stable_sort(order.begin(), order.end(), [](const auto* a, const auto* b) {
    if (a->withinBoth != b->withinBoth) return a->withinBoth;
    const int ra = a->rankSum.value_or(1 << 20), rb = b->rankSum.value_or(1 << 20);
    if (ra != rb) return ra < rb;
    return std::tie(a->muS, a->muR) < std::tie(b->muS, b->muR);
  });
  std::string s = fmt::format(
      "<p>Experiments (95 % intervals): ledge test {}&ndash;{} deg, lifting can {}&ndash;{} deg. Points inside both "
      "first, ranked by the sum of their ranks of distance to each experiment's mean.</p>",
      num(c.ledge.low), num(c.ledge.high), num(c.liftingCan.low), num(c.liftingCan.high));
  s += "<table><thead><tr><th>mu_s</th><th>mu_r</th><th>ledge angle [deg]</th><th>lifting-can angle [deg]</th>"
       "<th>inside both</th><th>rank sum</th></tr></thead><tbody>";
  for (const auto* p : order)
    s += fmt::format("<tr{}><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                     p->withinBoth ? " class=\"reference\"" : "", num(p->muS), num(p->muR),
                     p->ledgeValid ? num(p->ledgeAngleDeg) : "&ndash;",
                     p->liftingCanValid ? num(p->liftingCanAngleDeg) : "&ndash;", p->withinBoth ? "yes" : "no",
                     p->rankSum ? std::to_string(*p->rankSum) : "&ndash;");
  return s + "</tbody></table>";
}

std::string parameters(const ReportRun& rr) {
  std::string json;
  google::protobuf::util::JsonPrintOptions o;
  o.add_whitespace = true;
  o.preserve_proto_field_names = false;
  if (!google::protobuf::util::MessageToJsonString(rr.run.scenario(), &json, o).ok()) json = "(not printable)";
  std::string s = "<details><summary>" + escapeHtml(label(rr.row)) + " &mdash; " + escapeHtml(rr.row.run_id()) +
                  (rr.run.scenario().name().empty() ? "" : " &mdash; &ldquo;" + escapeHtml(rr.run.scenario().name()) + "&rdquo;") +
                  "</summary>";
  s += fmt::format("<p>solver {}, finished {}, {} s of wall-clock time, {} samples</p>",
                   escapeHtml(rr.run.solver_version()), escapeHtml(rr.run.finished_at()), num(rr.run.wall_seconds(), 4),
                   rr.run.samples());
  if (!rr.run.warnings().empty()) {
    s += "<ul class=\"warnings\">";
    for (const auto& w : rr.run.warnings()) s += "<li>" + escapeHtml(w) + "</li>";
    s += "</ul>";
  }
  return s + "<pre>" + escapeHtml(json) + "</pre></details>";
}

constexpr const char* kStyle =
    "body{font-family:sans-serif;margin:24px;color:#222;max-width:1500px}"
    "h1{font-size:22px}h2{font-size:18px;margin-top:28px;border-bottom:1px solid #ccc}"
    "table{border-collapse:collapse;font-size:12px;margin:8px 0}"
    "th,td{border:1px solid #ccc;padding:3px 6px;text-align:right}th{background:#f2f2f2}"
    "td:first-child,td.params,td.id{text-align:left}tr.reference td{background:#eef4fb}"
    ".figures{display:flex;flex-wrap:wrap;gap:12px}.figures svg{border:1px solid #ddd}"
    "pre{background:#f7f7f7;padding:8px;font-size:11px;overflow:auto;max-height:320px}"
    ".meta td{text-align:left}.warnings{color:#a33;font-size:12px}";

}  // namespace

std::string escapeHtml(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (unsigned char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default:
        if ((c < 0x20 && c != '\t' && c != '\n') || c == 0x7f)
          out += "\xEF\xBF\xBD";  // U+FFFD
        else
          out += static_cast<char>(c);
    }
  }
  return out;
}

std::string renderReport(const ReportData& d) {
  std::vector<const ReportRun*> cans, chutes;
  const ReportRun* reference = nullptr;
  for (const auto& r : d.runs) {
    if (r.row.run_id() == d.referenceRunId) reference = &r;
    if (!drawn(r.row)) continue;
    (r.row.scenario() == "chute" ? chutes : cans).push_back(&r);
  }
  std::vector<std::string> versions;
  for (const auto& r : d.runs)
    if (!r.run.solver_version().empty() &&
        std::find(versions.begin(), versions.end(), r.run.solver_version()) == versions.end())
      versions.push_back(r.run.solver_version());
  std::string versionText;
  for (const auto& v : versions) versionText += (versionText.empty() ? "" : ", ") + v;

  std::string h = "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + escapeHtml(d.title) +
                  "</title><style>" + kStyle + "</style></head><body>\n";
  h += "<h1>" + escapeHtml(d.title) + "</h1>\n";
  h += "<table class=\"meta\"><tbody>";
  h += "<tr><th>generated</th><td>" + escapeHtml(d.generatedAt) + " by pelletdem " + escapeHtml(d.clientVersion) +
       "</td></tr>";
  h += "<tr><th>from</th><td>" + escapeHtml(d.source) + "</td></tr>";
  h += "<tr><th>runs</th><td>" + std::to_string(d.runs.size()) + " (" + std::to_string(cans.size()) +
       " tumbling-can, " + std::to_string(chutes.size()) + " chute)</td></tr>";
  h += "<tr><th>solver versions</th><td>" + escapeHtml(versionText.empty() ? "-" : versionText) + "</td></tr>";
  h += "</tbody></table>\n";
  h += "<p>Every pellet: the mean over every pellet in the simulation, zeros included (the paper's average "
       "compressive force, the sum of a pellet's contact normal force magnitudes); region: the pellets in the "
       "scenario's region of interest; touching: the pellets with a contact. Ratios divide by the reference "
       "tumbling-can row. 95 % intervals are batch means over the averaging window.</p>\n";
  h += "<h2 id=\"table\">Comparison table</h2>\n" + comparisonTable(d) + "\n";
  if (!chutes.empty()) h += "<h2 id=\"zones\">Chute zones (pellets at once / mean force / residence time)</h2>\n" + zoneTable(chutes) + "\n";
  h += "<h2 id=\"figures\">Figures 7 and 8</h2>\n<div class=\"figures\">";
  h += cans.empty() ? "<p>No tumbling-can run: Figure 7 not drawn.</p>" : figure7(cans, reference);
  h += chutes.empty() ? "<p>No chute run: Figure 8 not drawn.</p>" : figure8(chutes, reference);
  h += "</div>\n";
  if (!cans.empty() || !chutes.empty()) {
    h += "<h2 id=\"series\">Force series per run (the averaging window shaded)</h2>\n<div class=\"figures\">";
    for (const auto* r : cans) h += seriesFigure(*r);
    for (const auto* r : chutes) h += seriesFigure(*r);
    h += "</div>\n";
  }
  if (d.calibration && !d.calibration->points.empty())
    h += "<h2 id=\"calibration\">Calibration ranking</h2>\n" + calibrationTable(*d.calibration) + "\n";
  h += "<h2 id=\"parameters\">Parameters of each run</h2>\n";
  for (const auto& r : d.runs) h += parameters(r) + "\n";
  return h + "</body></html>\n";
}

}  // namespace pelletdem::client::report
