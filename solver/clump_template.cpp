#include "solver/clump_template.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace pelletdem::solver {

UnionProperties integrateUnion(const std::vector<SphereSpec>& spheres, int resolution) {
  if (spheres.empty()) throw SetupError("clump needs at least one sphere");
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  for (const auto& s : spheres) {
    if (!(s.radius > 0)) throw SetupError("clump sphere radius must be > 0");
    lo = lo.cwiseMin(s.centre - Vec3::Constant(s.radius));
    hi = hi.cwiseMax(s.centre + Vec3::Constant(s.radius));
  }
  const double hx = (hi.x() - lo.x()) / resolution;
  const double hy = (hi.y() - lo.y()) / resolution;
  const double cell = hx * hy;
  // Raw moments: M0 = V, M1 = sum r, M2 = sum r r^T.
  double m0 = 0;
  Vec3 m1 = Vec3::Zero();
  Mat3 m2 = Mat3::Zero();
  std::vector<std::pair<double, double>> iv;
  iv.reserve(spheres.size());
  for (int ix = 0; ix < resolution; ++ix) {
    const double x = lo.x() + (ix + 0.5) * hx;
    for (int iy = 0; iy < resolution; ++iy) {
      const double y = lo.y() + (iy + 0.5) * hy;
      iv.clear();
      for (const auto& s : spheres) {
        const double dx = x - s.centre.x(), dy = y - s.centre.y();
        const double h2 = s.radius * s.radius - dx * dx - dy * dy;
        if (h2 > 0) {
          const double h = std::sqrt(h2);
          iv.emplace_back(s.centre.z() - h, s.centre.z() + h);
        }
      }
      if (iv.empty()) continue;
      std::sort(iv.begin(), iv.end());
      double a = iv[0].first, b = iv[0].second;
      auto flush = [&](double z0, double z1) {
        const double l = z1 - z0, s1 = (z1 * z1 - z0 * z0) / 2, s2 = (z1 * z1 * z1 - z0 * z0 * z0) / 3;
        m0 += l * cell;
        m1 += Vec3(x * l, y * l, s1) * cell;
        m2(0, 0) += x * x * l * cell;
        m2(1, 1) += y * y * l * cell;
        m2(2, 2) += s2 * cell;
        m2(0, 1) += x * y * l * cell;
        m2(0, 2) += x * s1 * cell;
        m2(1, 2) += y * s1 * cell;
      };
      for (std::size_t k = 1; k < iv.size(); ++k) {
        if (iv[k].first <= b) {
          b = std::max(b, iv[k].second);
        } else {
          flush(a, b);
          a = iv[k].first;
          b = iv[k].second;
        }
      }
      flush(a, b);
    }
  }
  m2(1, 0) = m2(0, 1);
  m2(2, 0) = m2(0, 2);
  m2(2, 1) = m2(1, 2);
  UnionProperties u;
  u.volume = m0;
  u.centroid = m1 / m0;
  const Mat3 cov = m2 - m0 * u.centroid * u.centroid.transpose();  // second moment about centroid
  u.inertiaPerDensity = cov.trace() * Mat3::Identity() - cov;
  return u;
}

ClumpTemplate ClumpTemplate::fromSpheres(std::string name, const std::vector<SphereSpec>& spheres,
                                         double density) {
  if (!(density > 0)) throw SetupError("clump density must be > 0");
  ClumpTemplate t;
  t.name = std::move(name);
  UnionProperties u;
  if (spheres.size() == 1) {  // exact for a lone sphere
    const double r = spheres[0].radius;
    u.volume = 4.0 / 3.0 * 3.14159265358979323846 * r * r * r;
    u.centroid = spheres[0].centre;
    u.inertiaPerDensity = Mat3::Identity() * (0.4 * u.volume * r * r);
  } else {
    u = integrateUnion(spheres);
  }
  t.volume = u.volume;
  t.mass = density * u.volume;
  t.comInInput = u.centroid;
  const Mat3 inertia = density * u.inertiaPerDensity;
  Eigen::SelfAdjointEigenSolver<Mat3> eig(inertia);
  Mat3 axes = eig.eigenvectors();
  if (axes.determinant() < 0) axes.col(2) *= -1.0;  // proper rotation
  t.principalInertia = eig.eigenvalues();  // ascending
  // Moments closer than the union integration's accuracy (~1e-6 relative; a body with a
  // three-fold or higher symmetry axis has two exactly equal ones) are made equal, so that such
  // a body is an exact symmetric top (or isotropic) and the drift turns it in closed form.
  Vec3& in = t.principalInertia;
  const double tol = kEqualMomentsTolerance * in.maxCoeff();
  const double spread = in.maxCoeff() - in.minCoeff();
  if (spread < tol) {
    in.setConstant(in.sum() / 3);
    axes = Mat3::Identity();  // a single sphere (or isotropic clump): keep the input frame
  } else if (in.y() - in.x() < tol) {
    in.x() = in.y() = 0.5 * (in.x() + in.y());
  } else if (in.z() - in.y() < tol) {
    in.y() = in.z() = 0.5 * (in.y() + in.z());
  }
  t.principalToInput = Quat(axes).normalized();
  const Mat3 toPrincipal = axes.transpose();
  t.boundingRadius = 0;
  for (const auto& s : spheres) {
    SphereSpec p{toPrincipal * (s.centre - u.centroid), s.radius};
    t.boundingRadius = std::max(t.boundingRadius, p.centre.norm() + p.radius);
    t.spheres.push_back(p);
  }
  return t;
}

}  // namespace pelletdem::solver
