#include "solver/scenarios/chute_layout.hpp"

#include "solver/number_text.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

namespace pelletdem::solver::scenarios {

using V2 = Eigen::Vector2d;

namespace {
constexpr double kG = 9.81;
constexpr double kDeg = std::numbers::pi / 180.0;

// one edge of the stream in flight: a parabola from p0 with velocity v
struct Parabola {
  V2 p0, v;
  [[nodiscard]] double z(double x) const {
    const double t = (x - p0.x()) / v.x();
    return p0.y() + v.y() * t - 0.5 * kG * t * t;
  }
  [[nodiscard]] double x(double z) const {  // the descending branch
    // p0.z + vz t - g t^2 / 2 = z  ->  t = (vz + sqrt(vz^2 + 2 g (p0.z - z))) / g
    const double disc = v.y() * v.y() + 2 * kG * (p0.y() - z);
    const double t = (v.y() + std::sqrt(std::max(0.0, disc))) / kG;
    return p0.x() + v.x() * t;
  }
  [[nodiscard]] double xAtSlope(double a) const {  // dz/dx = -tan(a)
    const double t = (v.y() + v.x() * std::tan(a)) / kG;
    return p0.x() + v.x() * std::max(0.0, t);
  }
  [[nodiscard]] V2 velocityAt(double x) const {
    const double t = (x - p0.x()) / v.x();
    return {v.x(), v.y() - kG * t};
  }
};

Parabola lowerEdge(const DischargeTrajectory& d) { return {d.release, d.velocity}; }
Parabola upperEdge(const DischargeTrajectory& d) {
  // the bed's top leaves at the same angle, bedDepth further out along the pulley's radius
  const V2 out(std::sin(d.releaseAngle), std::cos(d.releaseAngle));
  return {d.release + d.bedDepth * out, d.velocity};
}

std::vector<V2> arcPoints(const V2& c, double r, double fromDeg, double toDeg, double stepDeg = 2.0) {
  const int n = std::max(2, static_cast<int>(std::ceil(std::abs(toDeg - fromDeg) / stepDeg)));
  std::vector<V2> p;
  for (int k = 0; k <= n; ++k) {
    const double a = (fromDeg + (toDeg - fromDeg) * k / n) * kDeg;
    p.emplace_back(c.x() + r * std::cos(a), c.y() + r * std::sin(a));
  }
  return p;
}

// free flight from p with velocity v down to height z: where and how fast it arrives
std::pair<double, V2> fallTo(const V2& p, const V2& v, double z) {
  const double disc = v.y() * v.y() + 2 * kG * (p.y() - z);
  const double t = (v.y() + std::sqrt(std::max(0.0, disc))) / kG;
  return {p.x() + v.x() * t, V2(v.x(), v.y() - kG * t)};
}

std::string xmlEscaped(const std::string& t) {
  std::string o;
  for (char ch : t) {
    if (ch == '<') o += "&lt;";
    else if (ch == '>') o += "&gt;";
    else if (ch == '&') o += "&amp;";
    else o += ch;
  }
  return o;
}

std::string fmt(double v, int precision = 3) { return numberText(v, precision); }
}  // namespace

double DischargeTrajectory::lowerZ(double x) const { return lowerEdge(*this).z(x); }
double DischargeTrajectory::upperZ(double x) const { return upperEdge(*this).z(x); }
double DischargeTrajectory::lowerX(double z) const { return lowerEdge(*this).x(z); }
double DischargeTrajectory::upperX(double z) const { return upperEdge(*this).x(z); }
double DischargeTrajectory::lowerXAtSlope(double a) const { return lowerEdge(*this).xAtSlope(a); }
double DischargeTrajectory::upperXAtSlope(double a) const { return upperEdge(*this).xAtSlope(a); }

DischargeTrajectory dischargeTrajectory(const ChuteSpec& c) {
  DischargeTrajectory d;
  const double ratePerWidth = c.massFlowRate * 1000.0 / 3600.0 / c.beltWidth;  // kg/s per m
  d.bedDepth = ratePerWidth / (kDesignBulkDensity * c.beltSpeed);
  // CEMA: the bed's centre of mass (radius R + h/2) leaves the pulley where gravity's radial
  // part can no longer hold it on the curve, cos(theta) = v^2 / (g r); at the top already
  // when v^2 / (g r) >= 1 (4 m/s over a 0.4 m pulley: 3.7)
  const double r = c.pulleyRadius + 0.5 * d.bedDepth;
  const double ratio = c.beltSpeed * c.beltSpeed / (kG * r);
  d.releaseAngle = ratio >= 1 ? 0.0 : std::acos(ratio);
  const V2 centre(0.0, c.dropHeight - c.pulleyRadius);
  d.release = centre + c.pulleyRadius * V2(std::sin(d.releaseAngle), std::cos(d.releaseAngle));
  d.velocity = c.beltSpeed * V2(std::cos(d.releaseAngle), -std::sin(d.releaseAngle));
  return d;
}

SlideResult slideAlong(const std::vector<V2>& path, double v0, double mu, bool underside) {
  SlideResult r;
  double v2 = v0 * v0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const V2 seg = path[i + 1] - path[i];
    const double len = seg.norm();
    if (!(len > 0)) continue;
    const V2 dir = seg / len;
    // curvature from the turn to the next segment (positive: towards the stream's side)
    double kappa = 0;
    if (i + 2 < path.size()) {
      const V2 next = (path[i + 2] - path[i + 1]).normalized();
      const double turn = std::atan2(dir.x() * next.y() - dir.y() * next.x(), dir.dot(next));
      // a top face (the stream above it) is loaded by a turn upwards (counter-clockwise when
      // it runs in +x), an underside (a hood) by a turn downwards
      kappa = (underside ? -turn : turn) / len;
    }
    // the normal load per unit mass: gravity's part into the surface (a top face) or away from
    // it (an underside), plus v^2 kappa
    const double gIn = kG * std::abs(dir.x());  // g cos(slope)
    const double load = (underside ? -gIn : gIn) + v2 * kappa;
    if (load < 0 && underside) {
      r.stayedOn = false;
      r.exitDirection = dir;
      break;
    }
    const double drop = -seg.y();
    v2 += 2 * (kG * drop - mu * std::max(0.0, load) * len);
    if (v2 < 0) v2 = 0;
    r.length += len;
    r.exitDirection = dir;
  }
  r.exitSpeed = std::sqrt(v2);
  return r;
}

HelixLayout helixLayout(const ChuteSpec& c) {
  HelixLayout x;
  const double width = c.beltWidth + 0.1;
  x.centreRadius = std::max(0.8, 0.5 * width + 0.3);
  x.inner = x.centreRadius - 0.5 * width;
  x.outer = x.centreRadius + 0.5 * width;
  x.axisY = x.centreRadius;
  // the trough starts just past the pulley (5 cm), 4 cm under the stream's lower edge there, so
  // that every pellet of the stream, those that fall short included, lands in it
  x.axisX = c.pulleyRadius + 0.05;
  x.zTop = dischargeTrajectory(c).lowerZ(x.axisX) - 0.04;
  return x;
}

ChuteLayout chuteLayout(const ChuteSpec& c) {
  ChuteLayout L;
  L.trajectory = dischargeTrajectory(c);
  const DischargeTrajectory& d = L.trajectory;
  const Parabola lower = lowerEdge(d), upper = upperEdge(d);
  const double H = c.dropHeight, h = d.bedDepth, v = c.beltSpeed, mu = kDesignWallFriction;
  const double k = H / 4.7;  // positions that describe the fall scale with the drop height
  auto dim = [&](std::string name, double value, std::string units, std::string reason) {
    L.dimensions.push_back({std::move(name), value, std::move(units), std::move(reason)});
  };
  dim("bed_depth", h, "m", "rate per metre of belt width / (" + fmt(kDesignBulkDensity) + " kg/m^3 x belt speed)");
  dim("release_angle", d.releaseAngle / kDeg, "deg",
      "CEMA: the bed leaves the pulley where v^2 / (g r) = cos(angle); " + fmt(v * v / (kG * (c.pulleyRadius + h / 2))) +
          " >= 1 means at the top");
  // the stream's centre line in flight, for the figure (cut where it meets a surface)
  auto flight = [&](double xEnd) {
    L.flightEnd = xEnd;
    std::vector<V2> p;
    const Parabola mid{0.5 * (lower.p0 + upper.p0), d.velocity};
    for (int i = 0; i <= 40; ++i) {
      const double x = mid.p0.x() + (xEnd - mid.p0.x()) * i / 40.0;
      p.emplace_back(x, mid.z(x));
    }
    return p;
  };
  // arrival on the receiving belt (the top of its bed) and the landing zone behind it: belt
  // friction mu g brings the horizontal speed to the belt's over |v_b^2 - v_x^2| / (2 mu g)
  auto arrive = [&](const V2& from, const V2& vel) {
    const auto [x, va] = fallTo(from, vel, h);
    L.arrivalX = x;
    L.arrivalVelocity = va;
    const double accel = std::abs(v * v - va.x() * va.x()) / (2 * mu * kG);
    L.landingEnd = x + std::max(0.5, accel);
    L.minReceivingLength = L.landingEnd + 0.5 - (c.type == ChuteType::Tralix ? helixLayout(c).axisX - 0.6 : -0.5);
    dim("landing_zone_end", L.landingEnd, "m",
        "arrival at x = " + fmt(x) + " m with " + fmt(va.x()) + " m/s along the belt, " + fmt(-va.y()) +
            " m/s down; belt friction (mu " + fmt(mu) + ") brings it to belt speed over " + fmt(accel) + " m");
    L.streamPath.push_back(from);
    L.streamPath.emplace_back(x, h);
  };

  switch (c.type) {
    case ChuteType::Sloped: {
      // a straight plate tangent to the stream's lower edge where the edge falls at the plate's
      // angle: the stream lands on it without impact, soon after the pulley
      const double angle = 45.0 * kDeg;
      const double xt = lower.xAtSlope(angle), zt = lower.z(xt);
      const double zEnd = 0.3;
      const double xEnd = xt + (zt - zEnd) / std::tan(angle);
      // a lead-in under the stream before the tangent point (a chord from 0.1 m below the lower
      // edge 0.6 m upstream: under the parabola all along), so that pellets below the nominal
      // edge (those the pulley carried a little way round) land on the plate, not behind it
      const double xq = std::max(0.5 * xt, xt - 0.6), zq = lower.z(xq) - 0.1;
      L.surfaces.push_back({"slope", {{xEnd, zEnd}, {xt, zt}, {xq, zq}}});  // bottom-up: thickness underneath
      dim("plate_angle", 45.0, "deg", "twice the pellet-steel friction angle (" + fmt(std::atan(mu) / kDeg) + " deg): the bed keeps sliding");
      dim("plate_top_x", xt, "m", "where the stream's lower edge falls at 45 deg: the plate is tangent to it there");
      dim("plate_top_z", zt, "m", fmt(H - zt) + " m below the belt: the stream meets the plate " + fmt(xt) + " m past the pulley");
      dim("plate_end_z", zEnd, "m", "clears the receiving belt's bed (" + fmt(h) + " m) with room for the stream");
      dim("lead_in_x", xq, "m", "the plate's lead-in starts here, 0.1 m under the stream's lower edge, and meets the plate at its tangent point");
      const V2 vt = lower.velocityAt(xt);
      const SlideResult s = slideAlong({{xt, zt}, {xEnd, zEnd}}, vt.norm(), mu, false);
      dim("plate_exit_speed", s.exitSpeed, "m/s", "the bed sliding 45 deg down the plate (mu " + fmt(mu) + ")");
      L.streamPath = flight(xt);
      L.streamPath.emplace_back(xEnd, zEnd);
      arrive({xEnd, zEnd}, s.exitSpeed * V2(std::cos(angle), -std::sin(angle)));
      break;
    }
    case ChuteType::Hood:
    case ChuteType::HoodSpoon: {
      // hood: an arc of radius R over the stream, tangent to its upper edge where that edge
      // falls at 20 deg (high on the curve), turning it down to vertical; before it a straight
      // lead-in along the tangent back over the pulley's axis (the arc itself would cut into the
      // stream there) and a roof 0.5 m further back at its height, so that what flies above the
      // stream (pellets thrown up as the bed goes over the pulley) stays inside the hood
      const double phi = 20.0 * kDeg, R = 1.3;
      const double xp = upper.xAtSlope(phi), zp = upper.z(xp);
      const V2 P(xp, zp), dir(std::cos(phi), -std::sin(phi)), n(-std::sin(phi), -std::cos(phi));
      const V2 C = P + R * n;
      const V2 overAxis = P - (xp / dir.x()) * dir;  // the tangent line at x = 0
      std::vector<V2> arc{overAxis - V2(0.5, 0.0), overAxis};
      for (int deg = 20; deg <= 90; deg += 2) {
        const double psi = deg * kDeg;
        arc.push_back(C + R * V2(std::sin(psi), std::cos(psi)));
      }
      const double xv = C.x() + R;  // the vertical face
      const double xs = xv - 0.5 * h;  // the stream's centre on it
      const V2 vp = upper.velocityAt(xp);
      const double radiusOfStream = std::pow(vp.squaredNorm(), 1.5) / (kG * std::abs(vp.x()));
      dim("hood_radius", R, "m", "tighter than the stream's own radius of curvature at the tangent point (" +
                                     fmt(radiusOfStream) + " m): the stream presses on the hood from there on");
      dim("hood_tangent_x", xp, "m", "where the stream's upper edge falls at 20 deg: the hood takes it tangentially, high on its curve");
      dim("hood_tangent_z", zp, "m", fmt(H - zp) + " m below the feed belt");
      dim("hood_roof_z", overAxis.y(), "m", "the lead-in's height over the pulley's axis (" + fmt(overAxis.y() - H - h) +
                                                " m over the stream's top), the roof at it back to x = -0.5 m");
      dim("hood_vertical_x", xv, "m", "the arc turned through 70 deg to vertical");
      // the hood (without its lead-in) down to zEnd, and the speed of the bed sliding under it
      auto hoodTo = [&](double zEnd) {
        std::vector<V2> onHood(arc.begin() + 2, arc.end());
        onHood.emplace_back(xv, zEnd);
        return onHood;
      };
      auto hoodProfile = [&](double zEnd) {
        std::vector<V2> p = arc;
        p.emplace_back(xv, zEnd);
        return p;  // thickness above / outside
      };
      L.streamPath = flight(xp);
      if (c.type == ChuteType::Hood) {
        const double zEnd = 1.3 * k;
        L.surfaces.push_back({"hood", hoodProfile(zEnd)});
        const SlideResult s = slideAlong(hoodTo(zEnd), vp.norm(), mu, true);
        dim("hood_end_z", zEnd, "m", "1.3 m above the receiving belt (scaled with the drop): the stream falls the rest");
        dim("hood_exit_speed", s.exitSpeed, "m/s",
            std::string("the bed sliding under the hood (mu ") + fmt(mu) + (s.stayedOn ? ")" : "; it leaves the hood early)"));
        for (const V2& p : hoodTo(zEnd)) L.streamPath.emplace_back(std::min(p.x(), xs), p.y());
        arrive({xs, zEnd}, V2(0, -s.exitSpeed));
        break;
      }
      // hood & spoon: the spoon, an arc of radius Rs, catches the falling stream on its concave
      // face (upper end vertical at xv - h: the far side of the bed) and lays it onto the belt
      // 10 deg below the horizontal, in the belt's direction, its exit 0.3 m over the belt; the
      // hood ends where the spoon begins. Rs is the one (0.5-1.5 m in 5 cm: the spoon in the
      // lowest third of the drop) whose exit speed along the belt is nearest the belt's: a larger
      // spoon starts higher (the stream falls less before it) and turns it over a longer arc.
      const double delta = 10.0, zExit = 0.3;
      struct Spoon {
        double rs, zTop, meetBeta, hoodExit;
        std::vector<V2> onSpoon;
        V2 exitVelocity;
      };
      auto spoonOf = [&](double rs) {
        Spoon sp;
        sp.rs = rs;
        sp.zTop = zExit + rs * std::cos(delta * kDeg);
        const V2 cs(xv - h + rs, sp.zTop);
        sp.meetBeta = std::acos(std::clamp(1.0 - 0.5 * h / rs, -1.0, 1.0));  // swept from the top to xs
        const double zMeet = cs.y() - rs * std::sin(sp.meetBeta);
        sp.hoodExit = slideAlong(hoodTo(sp.zTop), vp.norm(), mu, true).exitSpeed;
        const double vMeet = std::sqrt(sp.hoodExit * sp.hoodExit + 2 * kG * (sp.zTop - zMeet));
        sp.onSpoon = arcPoints(cs, rs, 180.0 + sp.meetBeta / kDeg, 270.0 - delta, 1.0);
        const SlideResult r = slideAlong(sp.onSpoon, vMeet, mu, false);
        sp.exitVelocity = r.exitSpeed * r.exitDirection;
        return sp;
      };
      Spoon best = spoonOf(0.5);
      const Spoon largest = spoonOf(3.0);
      for (double rs = 0.55; rs <= 1.5 + 1e-9; rs += 0.05) {
        if (zExit + rs > zp - 0.5) break;  // the spoon's top stays under the hood's curve
        Spoon sp = spoonOf(rs);
        if (std::abs(sp.exitVelocity.x() - v) < std::abs(best.exitVelocity.x() - v)) best = std::move(sp);
      }
      L.surfaces.push_back({"hood", hoodProfile(best.zTop)});
      const V2 cs(xv - h + best.rs, best.zTop);
      L.surfaces.push_back({"spoon", arcPoints(cs, best.rs, 270.0 - delta, 180.0)});  // from the exit up: thickness outside
      dim("hood_end_z", best.zTop, "m", "the spoon begins here");
      dim("hood_exit_speed", best.hoodExit, "m/s", "the bed sliding under the hood (mu " + fmt(mu) + ")");
      dim("spoon_radius", best.rs, "m",
          "of 0.5-1.5 m, the one whose exit speed along the belt is nearest the belt's (a 3 m spoon: " +
              fmt(largest.exitVelocity.x()) + " m/s; the drop leaves the stream faster than the belt)");
      dim("spoon_exit_z", zExit, "m", "over the receiving belt's bed (" + fmt(h) + " m)");
      dim("spoon_meets_stream", best.meetBeta / kDeg, "deg", "the falling stream meets the spoon this far from tangent");
      dim("spoon_exit_angle", delta, "deg", "below the horizontal, in the belt's direction");
      dim("spoon_exit_speed_along_belt", best.exitVelocity.x(), "m/s",
          "the bed sliding over the spoon (mu " + fmt(mu) + "), against the belt's " + fmt(v) + " m/s");
      for (const V2& p : hoodTo(best.zTop)) L.streamPath.emplace_back(std::min(p.x(), xs), p.y());
      for (const V2& p : best.onSpoon) L.streamPath.push_back(p);
      arrive(best.onSpoon.back(), best.exitVelocity);
      break;
    }
    case ChuteType::Rockbox: {
      // a ledge that holds a dead bed under the stream: the whole stream falls between the lip
      // and the back wall, so the box fills and the stream then lands on pellets, not steel,
      // and spills over the lip onto the belt
      const double zL = 0.5 * H, depth = 0.8, lip = 0.15;
      const Parabola mid{0.5 * (lower.p0 + upper.p0), d.velocity};
      const double xc = mid.x(zL + 0.3);
      const double xb = xc + 0.5 * depth, xLip = xb - depth;
      L.surfaces.push_back({"rockbox", {{xb, H + 0.6}, {xb, zL}, {xLip, zL}, {xLip, zL + lip}}});
      L.surfaces.push_back({"front_wall", {{-0.5, H + 0.6}, {xb, H + 0.6}}});  // the roof
      dim("ledge_z", zL, "m", "half the drop");
      dim("ledge_depth", depth, "m", "the stream (" + fmt(h) + " m deep, " + fmt(upper.x(zL) - lower.x(zL + lip)) +
                                         " m wide where it reaches the ledge) falls inside it");
      dim("back_wall_x", xb, "m", "the stream's centre line crosses the bed's mid-height (0.3 m over the ledge) at the ledge's middle");
      dim("lip_height", lip, "m", "holds the dead bed's toe");
      dim("stream_over_lip", lower.z(xLip) - (zL + lip), "m", "the lower edge clears the lip by this much");
      dim("upper_edge_at_ledge", upper.x(zL), "m", "< back_wall_x: the stream lands on the bed before the wall");
      L.streamPath = flight(xc);
      arrive({xLip, zL + lip}, V2(-0.3, 0.0));
      break;
    }
    case ChuteType::Tralix: {
      const HelixLayout x = helixLayout(c);
      dim("helix_start_x", x.axisX, "m", "the trough starts 5 cm past the pulley, tangent to the belt's direction");
      dim("helix_top_z", x.zTop, "m", "4 cm under the stream's lower edge there: the whole stream, what falls short too, lands in it");
      dim("helix_end_z", x.zEnd, "m", "the trough's end 0.3 m over the receiving belt, tangent to it");
      dim("helix_floor_width", x.outer - x.inner, "m", "the belt's width + 0.1 m: the whole stream lands in it");
      dim("helix_centre_radius", x.centreRadius, "m", "0.8 m, or half the floor + 0.3 m for a wider trough");
      const double pitch = (x.zTop - x.zEnd) / x.turns;
      dim("helix_outer_slope", std::atan(pitch / (2 * std::numbers::pi * x.outer)) / kDeg, "deg",
          "the floor's slope at the outer wall, where the stream runs (two turns): above the pellet-steel friction angle " +
              fmt(std::atan(mu) / kDeg) + " deg");
      L.streamPath = flight(x.axisX + 1.0);
      arrive({x.axisX, x.zEnd}, V2(v, -1.0));
      break;
    }
    case ChuteType::Custom:
      L.streamPath = flight(lower.x(h));
      arrive(L.streamPath.back(), lower.velocityAt(L.streamPath.back().x()));
      break;
  }
  return L;
}

std::string chuteFigureSvg(const ChuteSpec& c, const ChuteLayout& L) {
  // world box -> pixels (z up)
  double x0 = -c.feedLength * 0.5 - 0.3, x1 = L.landingEnd + 1.2, z0 = -0.4, z1 = c.dropHeight + 1.0;
  for (const auto& s : L.surfaces)
    for (const auto& p : s.profile) x1 = std::max(x1, p.x() + 0.3);
  const double scale = 900.0 / (x1 - x0);
  // the caption's longest line decides the width (~6.6 px a character at 12 px sans)
  std::size_t longest = 90;
  for (const auto& dm : L.dimensions) longest = std::max(longest, dm.name.size() + dm.reason.size() + 24);
  const double width = std::max(900.0, 6.6 * static_cast<double>(longest)), height = (z1 - z0) * scale,
               caption = 18.0 * (L.dimensions.size() + 4);
  auto px = [&](double x) { return (x - x0) * scale; };
  auto pz = [&](double z) { return (z1 - z) * scale; };
  std::ostringstream o;
  o.precision(5);
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height + caption
    << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  auto rect = [&](double xa, double za, double xb, double zb, const char* fill, const char* label) {
    o << "<rect x=\"" << px(xa) << "\" y=\"" << pz(zb) << "\" width=\"" << (xb - xa) * scale << "\" height=\""
      << (zb - za) * scale << "\" fill=\"" << fill << "\" fill-opacity=\"0.25\"/>\n";
    if (label) o << "<text x=\"" << px(xa) + 3 << "\" y=\"" << pz(zb) + 13 << "\">" << label << "</text>\n";
  };
  auto line = [&](const std::vector<V2>& p, const char* colour, double w, const char* dash) {
    o << "<polyline fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"" << w << "\"";
    if (dash) o << " stroke-dasharray=\"" << dash << "\"";
    o << " points=\"";
    for (const auto& q : p) o << px(q.x()) << "," << pz(q.y()) << " ";
    o << "\"/>\n";
  };
  // zones: feed belt (x < 0 over the belt), landing and receiving belt (the band over the belt)
  rect(x0, c.dropHeight - 0.05, 0.0, c.dropHeight + 0.4, "#4a90d9", "feed belt");
  const double xr0 = c.type == ChuteType::Tralix ? helixLayout(c).axisX - 0.6 : -0.5, xr1 = xr0 + c.receivingLength;
  rect(xr0, -0.05, std::min(L.landingEnd, xr1), 0.3, "#e8a33d", "landing");
  if (L.landingEnd < xr1) rect(L.landingEnd, -0.05, xr1, 0.3, "#7bc47f", "receiving belt");
  // belts and pulley
  line({{-c.feedLength, c.dropHeight}, {0.0, c.dropHeight}}, "black", 3, nullptr);
  line({{xr0, 0.0}, {xr1, 0.0}}, "black", 3, nullptr);
  o << "<circle cx=\"" << px(0) << "\" cy=\"" << pz(c.dropHeight - c.pulleyRadius) << "\" r=\"" << c.pulleyRadius * scale
    << "\" fill=\"none\" stroke=\"black\" stroke-width=\"2\"/>\n";
  // the stream's edges in flight and its path
  const DischargeTrajectory& d = L.trajectory;
  for (bool up : {false, true}) {
    std::vector<V2> e;
    for (int i = 0; i <= 60; ++i) {
      const double x = d.release.x() + (L.flightEnd - d.release.x()) * i / 60.0;
      const double z = up ? d.upperZ(x) : d.lowerZ(x);
      if (z < 0) break;
      e.emplace_back(x, z);
    }
    line(e, "#c0392b", 1, "4,3");
  }
  line(L.streamPath, "#c0392b", 2.5, nullptr);
  for (const auto& s : L.surfaces) line(s.profile, "#333333", 4, nullptr);
  if (c.type == ChuteType::Tralix)
    o << "<text x=\"" << px(1.0) << "\" y=\"" << pz(c.dropHeight / 2) << "\">helix (2 turns, side view not drawn)</text>\n";
  // caption: every dimension with its reason
  double y = height + 18;
  o << "<text x=\"8\" y=\"" << y << "\" font-weight=\"bold\">" << chuteTypeName(c.type) << ": drop " << c.dropHeight
    << " m, belts " << c.beltSpeed << " m/s, " << c.massFlowRate << " t/h over " << c.beltWidth
    << " m (solid: the stream's path; dashed: its edges in flight off the pulley)</text>\n";
  y += 18;
  o << "<text x=\"8\" y=\"" << y << "\">zones: feed belt, landing and receiving belt by place (shaded); chute: "
       "pellets touching the chute, directly or through other pellets; free fall: touching nothing past the pulley</text>\n";
  for (const auto& dm : L.dimensions) {
    y += 18;
    o << "<text x=\"8\" y=\"" << y << "\">" << dm.name << " = " << fmt(dm.value, 4) << " " << dm.units << ": "
      << xmlEscaped(dm.reason) << "</text>\n";
  }
  o << "</svg>\n";
  return o.str();
}

}  // namespace pelletdem::solver::scenarios
