// The report's page (client/report_html.hpp) rendered from plain data: every text escaped, the
// table's rows in order with their statistics, the figures drawn only when there is something
// to draw, the calibration ranking with the points inside both intervals first.
#include <gtest/gtest.h>

#include "client/report_html.hpp"

namespace {

using namespace pelletdem;
using client::report::ReportData;
using client::report::ReportRun;

ReportRun can(const std::string& id, const std::string& model, double fn) {
  ReportRun r;
  r.row.set_run_id(id);
  r.row.set_scenario("tumbling_can");
  r.row.set_pellet_model(model);
  r.row.set_state(v1::RUN_STATE_SUCCEEDED);
  r.row.set_parameters("mu_s=0.4 mu_r=0.04");
  r.row.set_domain_mean_normal_force(fn);
  r.row.set_domain_normal_ci95_low(fn - 0.01);
  r.row.set_domain_normal_ci95_high(fn + 0.01);
  r.row.set_domain_mean_tangential_force(fn / 4);
  r.run.set_run_id(id);
  r.run.set_solver_version("9.9.9");
  for (int i = 0; i < 5; ++i) {
    v1::ForceSample s;
    s.set_time(0.1 * i);
    s.set_domain_mean_normal_force(fn);
    r.series.push_back(s);
  }
  return r;
}

TEST(ReportHtml, EscapesEveryTextAndReplacesControlCharacters) {
  EXPECT_EQ(client::report::escapeHtml("<a href=\"x\">&'</a>"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;&lt;/a&gt;");
  EXPECT_EQ(client::report::escapeHtml("a\x01" "b\tc\n"), "a\xEF\xBF\xBD" "b\tc\n");
  ReportData d;
  d.title = "<script>alert(1)</script>";
  d.runs.push_back(can("r-1", "simple", 0.12));
  d.runs[0].run.mutable_scenario()->set_name("x\x07<b>");
  d.runs[0].run.add_warnings("<warn>");
  const std::string page = client::report::renderReport(d);
  EXPECT_EQ(page.find("<script>"), std::string::npos);
  EXPECT_NE(page.find("&lt;script&gt;alert(1)&lt;/script&gt;"), std::string::npos);
  EXPECT_NE(page.find("&ldquo;x\xEF\xBF\xBD&lt;b&gt;&rdquo;"), std::string::npos);
  EXPECT_NE(page.find("<li>&lt;warn&gt;</li>"), std::string::npos);
  EXPECT_EQ(page.find('\x07'), std::string::npos);
}

TEST(ReportHtml, TheTableHoldsEveryRowAndTheFiguresWhatThereIs) {
  ReportData d;
  d.referenceRunId = "r-1";
  d.runs.push_back(can("r-1", "simple", 0.12));
  d.runs.push_back(can("r-2", "sphere_equivalent", 0.14));
  d.runs[1].row.set_domain_ratio_to_can(0.14 / 0.12);
  const std::string page = client::report::renderReport(d);
  const auto first = page.find("tumbling can, simple (reference)"), second = page.find("tumbling can, sphere_equivalent");
  ASSERT_NE(first, std::string::npos);
  ASSERT_NE(second, std::string::npos);
  EXPECT_LT(first, second) << "rows keep the table's order";
  EXPECT_NE(page.find("<td>1.17</td>"), std::string::npos) << "the domain ratio to the can";
  EXPECT_NE(page.find("<td>4</td>"), std::string::npos) << "Fn/Ft of the sums: 0.12 / 0.03";
  EXPECT_NE(page.find("aria-label=\"Figure 7."), std::string::npos);
  EXPECT_EQ(page.find("aria-label=\"Figure 8."), std::string::npos) << "no chute: no Figure 8";
  EXPECT_NE(page.find("No chute run: Figure 8 not drawn."), std::string::npos);
  EXPECT_EQ(page.find("id=\"calibration\""), std::string::npos) << "no calibration runs: no ranking";
  EXPECT_NE(page.find("9.9.9"), std::string::npos) << "the solver version";
}

TEST(ReportHtml, TheCalibrationRankingListsThePointsInsideBothFirst) {
  ReportData d;
  client::report::Calibration c;
  c.ledge = solver::scenarios::kLedgeExperiment;
  c.liftingCan = solver::scenarios::kLiftingCanExperiment;
  solver::scenarios::CalibrationPoint out, in;
  out.muS = 0.2;
  out.ledgeAngleDeg = 25;
  out.liftingCanAngleDeg = 12;
  in.muS = 0.45;
  in.muR = 0.05;
  in.ledgeAngleDeg = 40.4;
  in.liftingCanAngleDeg = 24;
  c.points = {out, in};
  solver::scenarios::rankCalibration(c.points, c.ledge, c.liftingCan);
  d.calibration = c;
  const std::string page = client::report::renderReport(d);
  const auto ranking = page.find("id=\"calibration\"");
  ASSERT_NE(ranking, std::string::npos);
  const auto a = page.find("<td>0.45</td>", ranking), b = page.find("<td>0.2</td>", ranking);
  ASSERT_NE(a, std::string::npos);
  ASSERT_NE(b, std::string::npos);
  EXPECT_LT(a, b) << "the point inside both intervals first";
  EXPECT_NE(page.find("39.9&ndash;42.3 deg"), std::string::npos) << "the experiments' intervals";
}

}  // namespace
