// Oriented-box footprint vs obstacle spheres: FCL narrow phase and the
// equivalent closed form, over a uniform xy bucket grid broad phase.
#include "mmnav/footprint.hpp"

#include "mmnav/validation.hpp"

#include <fcl/narrowphase/collision.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/sphere.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace mmnav {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}  // namespace

struct FootprintChecker::Impl {
  double length = 0, width = 0, margin = 0;
  double bucket = 0;       // [m] bucket edge
  double bx0 = 0, by0 = 0; // [m] min corner of bucket (0,0)
  int nbx = 0, nby = 0;
  std::vector<int> start;  // (nbx*nby + 1) CSR offsets
  std::vector<double> px, py, pz;  // points sorted by bucket
  // Columns: each bucket's points grouped by equal (x, y), so nearest_xy
  // measures a column once and reads its z values only when it is closer.
  std::vector<int> col_start;       // (nbx*nby + 1) CSR offsets into col_x, col_y
  std::vector<double> col_x, col_y;
  std::vector<int> col_z_start;     // (columns + 1) CSR offsets into col_z
  std::vector<double> col_z;

  void build_columns();
  // Has column c a point with z in [zl, zh]?
  bool column_meets(int c, double zl, double zh) const {
    for (int i = col_z_start[c]; i < col_z_start[c + 1]; ++i)
      if (!(col_z[i] < zl || col_z[i] > zh)) return true;
    return false;
  }

  int bucket_of(double v, double o, int n) const {
    const double f = std::floor((v - o) / bucket);
    if (f < 0) return -1;
    if (f >= n) return n;
    return static_cast<int>(f);
  }

  // Smallest max(|z - zc| - hz, 0) over column c's points.
  double column_z_excess(int c, double zc, double hz) const {
    double e = kInf;
    for (int i = col_z_start[c]; i < col_z_start[c + 1]; ++i) e = std::min(e, std::max(std::abs(col_z[i] - zc) - hz, 0.0));
    return e;
  }

  // Calls fn(j) for each entry j of the buckets that intersect the xy square
  // of half-size r around (x, y), where bucket b holds the entries
  // [offsets[b], offsets[b+1]) and a row's buckets are consecutive; stops
  // early when fn returns true.
  template <class Fn>
  bool any_entry_in_square(const std::vector<int>& offsets, double x, double y, double r, Fn&& fn) const {
    if (nbx == 0) return false;
    const int ix0 = std::max(0, static_cast<int>(std::floor((x - r - bx0) / bucket)));
    const int ix1 = std::min(nbx - 1, static_cast<int>(std::floor((x + r - bx0) / bucket)));
    const int iy0 = std::max(0, static_cast<int>(std::floor((y - r - by0) / bucket)));
    const int iy1 = std::min(nby - 1, static_cast<int>(std::floor((y + r - by0) / bucket)));
    for (int iy = iy0; iy <= iy1; ++iy)
      for (int j = offsets[iy * nbx + ix0]; j < offsets[iy * nbx + ix1 + 1]; ++j)
        if (fn(j)) return true;
    return false;
  }

  // fn(c) for each column c near (x, y) (any_entry_in_square).
  template <class Fn>
  bool any_column_in_square(double x, double y, double r, Fn&& fn) const {
    return any_entry_in_square(col_start, x, y, r, fn);
  }

  // fn(i) for each point index i near (x, y) (any_entry_in_square).
  template <class Fn>
  bool any_in_square(double x, double y, double r, Fn&& fn) const {
    return any_entry_in_square(start, x, y, r, fn);
  }
};

void FootprintChecker::Impl::build_columns() {
  const std::size_t nb = start.size() - 1;
  col_start.assign(nb + 1, 0);
  col_x.clear();
  col_y.clear();
  col_z.clear();
  col_z_start.assign(1, 0);
  std::vector<int> order;
  for (std::size_t b = 0; b < nb; ++b) {
    order.resize(static_cast<std::size_t>(start[b + 1] - start[b]));
    std::iota(order.begin(), order.end(), start[b]);
    std::stable_sort(order.begin(), order.end(),
                     [&](int i, int j) { return px[i] < px[j] || (px[i] == px[j] && py[i] < py[j]); });
    for (std::size_t k = 0; k < order.size(); ++k) {
      const int i = order[k];
      if (k == 0 || px[i] != col_x.back() || py[i] != col_y.back()) {
        col_x.push_back(px[i]);
        col_y.push_back(py[i]);
        col_z_start.push_back(col_z_start.back());
      }
      col_z.push_back(pz[i]);
      ++col_z_start.back();
    }
    col_start[b + 1] = static_cast<int>(col_x.size());
  }
}

FootprintChecker::FootprintChecker(const Points3& points, double length, double width, double margin,
                                   double bucket_size)
    : impl_(std::make_unique<Impl>()) {
  using namespace validation;
  require_positive("footprint.length", length, "m");
  require_positive("footprint.width", width, "m");
  require_non_negative("footprint.margin", margin, "m");
  require_positive("footprint.bucket_size", bucket_size, "m");
  Impl& m = *impl_;
  m.length = length;
  m.width = width;
  m.margin = margin;
  m.bucket = bucket_size;
  std::vector<int> keep;
  keep.reserve(static_cast<std::size_t>(points.rows()));
  double xmin = kInf, ymin = kInf, xmax = -kInf, ymax = -kInf;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const double x = points(i, 0), y = points(i, 1), z = points(i, 2);
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
    keep.push_back(static_cast<int>(i));
    xmin = std::min(xmin, x);
    xmax = std::max(xmax, x);
    ymin = std::min(ymin, y);
    ymax = std::max(ymax, y);
  }
  if (keep.empty()) {
    m.start.assign(1, 0);
    m.build_columns();
    return;
  }
  m.bx0 = xmin;
  m.by0 = ymin;
  const double span = std::max(xmax - xmin, ymax - ymin);
  if (span / bucket_size > 1e5)  // keep the bucket count bounded for far-apart points
    m.bucket = span / 1e5;
  m.nbx = static_cast<int>(std::floor((xmax - xmin) / m.bucket)) + 1;
  m.nby = static_cast<int>(std::floor((ymax - ymin) / m.bucket)) + 1;
  const std::size_t nb = static_cast<std::size_t>(m.nbx) * static_cast<std::size_t>(m.nby);
  if (nb > 200'000'000ULL) validation::fail("footprint: obstacle points span too large an area for the bucket grid");
  std::vector<int> bucket_of(keep.size());
  m.start.assign(nb + 1, 0);
  for (std::size_t j = 0; j < keep.size(); ++j) {
    const int ix = std::min(m.nbx - 1, m.bucket_of(points(keep[j], 0), m.bx0, m.nbx));
    const int iy = std::min(m.nby - 1, m.bucket_of(points(keep[j], 1), m.by0, m.nby));
    bucket_of[j] = iy * m.nbx + ix;
    ++m.start[static_cast<std::size_t>(bucket_of[j]) + 1];
  }
  std::partial_sum(m.start.begin(), m.start.end(), m.start.begin());
  std::vector<int> fill(m.start.begin(), m.start.end() - 1);
  m.px.resize(keep.size());
  m.py.resize(keep.size());
  m.pz.resize(keep.size());
  for (std::size_t j = 0; j < keep.size(); ++j) {  // stable: deterministic order
    const int slot = fill[static_cast<std::size_t>(bucket_of[j])]++;
    m.px[slot] = points(keep[j], 0);
    m.py[slot] = points(keep[j], 1);
    m.pz[slot] = points(keep[j], 2);
  }
  m.build_columns();
}

FootprintChecker::~FootprintChecker() = default;
FootprintChecker::FootprintChecker(FootprintChecker&&) noexcept = default;
FootprintChecker& FootprintChecker::operator=(FootprintChecker&&) noexcept = default;

double FootprintChecker::length() const { return impl_->length; }
double FootprintChecker::width() const { return impl_->width; }
double FootprintChecker::margin() const { return impl_->margin; }

bool FootprintChecker::collides(double x, double y, double z_lo, double z_hi, double heading) const {
  const Impl& m = *impl_;
  const double hz = 0.5 * std::max(z_hi - z_lo, 1e-9);
  const double zc = 0.5 * (z_lo + z_hi);
  const double reach = std::hypot(0.5 * m.length, 0.5 * m.width) + m.margin;
  // FCL geometry: the body box and one sphere per obstacle point.  A zero
  // margin becomes a tiny sphere (FCL needs a positive radius); 1e-9 m is far
  // below any map resolution.
  const fcl::Boxd box(m.length, m.width, 2.0 * hz);
  const fcl::Sphered sphere(std::max(m.margin, 1e-9));
  fcl::Transform3d tf_box = fcl::Transform3d::Identity();
  tf_box.translation() << x, y, zc;
  tf_box.linear() = Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const fcl::CollisionRequestd request;  // boolean answer, one contact
  return m.any_in_square(x, y, reach, [&](int i) {
    if (m.pz[i] < z_lo - m.margin || m.pz[i] > z_hi + m.margin) return false;
    const double dx = m.px[i] - x, dy = m.py[i] - y;
    if (dx * dx + dy * dy > reach * reach) return false;
    fcl::Transform3d tf_pt = fcl::Transform3d::Identity();
    tf_pt.translation() << m.px[i], m.py[i], m.pz[i];
    fcl::CollisionResultd result;
    return fcl::collide(&box, tf_box, &sphere, tf_pt, request, result) > 0;
  });
}

bool FootprintChecker::collides_fast(double x, double y, double z_lo, double z_hi, double heading) const {
  const Impl& m = *impl_;
  const double hl = 0.5 * m.length, hw = 0.5 * m.width;
  const double zc = 0.5 * (z_lo + z_hi), hz = 0.5 * std::max(z_hi - z_lo, 1e-9);
  const double reach = std::hypot(hl, hw) + m.margin;
  const double c = std::cos(heading), s = std::sin(heading);
  const double m2 = m.margin * m.margin;
  return m.any_in_square(x, y, reach, [&](int i) {
    const double ez = std::max(std::abs(m.pz[i] - zc) - hz, 0.0);
    if (ez > m.margin) return false;
    const double dx = m.px[i] - x, dy = m.py[i] - y;
    // Point in the body frame (x forward along the heading, y left).
    const double bx = c * dx + s * dy, by = -s * dx + c * dy;
    const double ex = std::max(std::abs(bx) - hl, 0.0), ey = std::max(std::abs(by) - hw, 0.0);
    return ex * ex + ey * ey + ez * ez <= m2;
  });
}

std::uint32_t FootprintChecker::colliding_headings(double x, double y, double z_lo, double z_hi,
                                                   const double* headings, int n) const {
  const Impl& m = *impl_;
  const double hl = 0.5 * m.length, hw = 0.5 * m.width;
  const double zc = 0.5 * (z_lo + z_hi), hz = 0.5 * std::max(z_hi - z_lo, 1e-9);
  const double reach = std::hypot(hl, hw) + m.margin;
  const double m2 = m.margin * m.margin;
  double c[32], s[32], exy[32];
  for (int k = 0; k < n; ++k) {
    c[k] = std::cos(headings[k]);
    s[k] = std::sin(headings[k]);
  }
  const std::uint32_t all = n >= 32 ? ~0u : (1u << n) - 1u;
  std::uint32_t hit = 0;
  // A column's points share dx, dy, so the box distance of its point with
  // the smallest z excess decides for all of them.
  m.any_column_in_square(x, y, reach, [&](int col) {
    const double dx = m.col_x[col] - x, dy = m.col_y[col] - y;
    bool near = false;
    for (int k = 0; k < n; ++k) {
      const double bx = c[k] * dx + s[k] * dy, by = -s[k] * dx + c[k] * dy;
      const double ex = std::max(std::abs(bx) - hl, 0.0), ey = std::max(std::abs(by) - hw, 0.0);
      exy[k] = ex * ex + ey * ey;
      near = near || exy[k] <= m2;
    }
    if (!near) return false;
    const double ez = m.column_z_excess(col, zc, hz);
    if (ez > m.margin) return false;
    for (int k = 0; k < n; ++k)
      if (exy[k] + ez * ez <= m2) hit |= 1u << k;
    return hit == all;
  });
  return hit;
}

namespace {

constexpr double kPiF = 3.14159265358979323846;

/// Does the closed interval [u, v] [rad] meet the set of relative angles at
/// which a point lies in the box, {a : amin <= |a - k pi| <= amax for some k}?
bool meets_inside_angles(double u, double v, double amin, double amax) {
  const long k0 = static_cast<long>(std::floor(u / kPiF)) - 1, k1 = static_cast<long>(std::ceil(v / kPiF)) + 1;
  for (long k = k0; k <= k1; ++k) {
    const double c = static_cast<double>(k) * kPiF;
    if (c + amin <= v && c + amax >= u) return true;
    if (c - amax <= v && c - amin >= u) return true;
  }
  return false;
}

}  // namespace

bool FootprintChecker::sweep_collides(double x, double y, double z_lo, double z_hi, double from, double delta) const {
  const Impl& m = *impl_;
  const double hl = 0.5 * m.length + m.margin, hw = 0.5 * m.width + m.margin;
  const double reach = std::hypot(hl, hw);
  const double lo = delta >= 0 ? from : from + delta, span = std::abs(delta);  // headings [lo, lo + span]
  return m.any_in_square(x, y, reach, [&](int i) {
    if (m.pz[i] < z_lo - m.margin || m.pz[i] > z_hi + m.margin) return false;
    const double dx = m.px[i] - x, dy = m.py[i] - y, rho = std::hypot(dx, dy);
    if (rho > reach) return false;
    if (rho <= std::min(hl, hw)) return true;
    // In the body frame the point lies at angle a = phi - heading; it is in
    // the box iff |rho cos a| <= hl and |rho sin a| <= hw, i.e. when |a|
    // reduced to [0, pi/2] lies in [acos(hl/rho), asin(hw/rho)].
    const double amin = hl >= rho ? 0.0 : std::acos(hl / rho);
    const double amax = hw >= rho ? 0.5 * kPiF : std::asin(hw / rho);
    if (amin > amax) return false;
    const double phi = std::atan2(dy, dx);
    return meets_inside_angles(phi - lo - span, phi - lo, amin, amax);
  });
}

std::uint32_t FootprintChecker::colliding_sweeps(double x, double y, double z_lo, double z_hi, const double* from,
                                                 int n, double delta) const {
  const Impl& m = *impl_;
  const double hl = 0.5 * m.length + m.margin, hw = 0.5 * m.width + m.margin;
  const double reach = std::hypot(hl, hw);
  const double span = std::abs(delta);
  double lo[32];
  for (int k = 0; k < n; ++k) lo[k] = delta >= 0 ? from[k] : from[k] + delta;
  const std::uint32_t all = n >= 32 ? ~0u : (1u << n) - 1u;
  std::uint32_t hit = 0;
  m.any_column_in_square(x, y, reach, [&](int col) {
    if (!m.column_meets(col, z_lo - m.margin, z_hi + m.margin)) return false;
    const double dx = m.col_x[col] - x, dy = m.col_y[col] - y, rho = std::hypot(dx, dy);
    if (rho > reach) return false;
    if (rho <= std::min(hl, hw)) {
      hit = all;
      return true;
    }
    const double amin = hl >= rho ? 0.0 : std::acos(hl / rho);
    const double amax = hw >= rho ? 0.5 * kPiF : std::asin(hw / rho);
    if (amin > amax) return false;
    const double phi = std::atan2(dy, dx);
    for (int k = 0; k < n; ++k)
      if (!((hit >> k) & 1u) && meets_inside_angles(phi - lo[k] - span, phi - lo[k], amin, amax)) hit |= 1u << k;
    return hit == all;
  });
  return hit;
}

std::uint32_t FootprintChecker::colliding_translations(double x, double y, double z_lo, double z_hi,
                                                       const double* headings, const double* lengths,
                                                       const double* rises, int n) const {
  const Impl& m = *impl_;
  const double hl = 0.5 * m.length, hw = 0.5 * m.width, mg = m.margin;
  double c[32], s[32], lmax = 0.0;
  for (int k = 0; k < n; ++k) {
    c[k] = std::cos(headings[k]);
    s[k] = std::sin(headings[k]);
    lmax = std::max(lmax, lengths[k]);
  }
  const double reach = lmax + std::hypot(hl, hw) + mg;
  const std::uint32_t all = n >= 32 ? ~0u : (1u << n) - 1u;
  std::uint32_t hit = 0;
  m.any_column_in_square(x, y, reach, [&](int col) {
    const double dx = m.col_x[col] - x, dy = m.col_y[col] - y;
    for (int k = 0; k < n; ++k) {
      if ((hit >> k) & 1u) continue;
      // Body frame of the start pose: a along the heading, b to the left.
      const double a = c[k] * dx + s[k] * dy, b = std::abs(-s[k] * dx + c[k] * dy);
      if (b > hw + mg) continue;
      // Half extent along the axis of the margin-rounded box at lateral offset b.
      const double e = b <= hw ? hl + mg : hl + std::sqrt(std::max(mg * mg - (b - hw) * (b - hw), 0.0));
      // The box centre at parameter t in [0, 1] sits at t * length along the axis.
      const double t0 = std::max(0.0, (a - e) / lengths[k]), t1 = std::min(1.0, (a + e) / lengths[k]);
      if (t0 > t1) continue;
      const double r0 = t0 * rises[k], r1 = t1 * rises[k];
      if (m.column_meets(col, z_lo + std::min(r0, r1) - mg, z_hi + std::max(r0, r1) + mg)) hit |= 1u << k;
    }
    return hit == all;
  });
  return hit;
}

double FootprintChecker::nearest_xy(double x, double y, double z_lo, double z_hi, double radius) const {
  const Impl& m = *impl_;
  if (m.nbx == 0 || !(radius > 0)) return kInf;
  // Ring search around the bucket containing (x, y): ring r holds buckets at
  // Chebyshev distance r, whose points are at least (r - 1) * bucket away.
  const double fx = (x - m.bx0) / m.bucket, fy = (y - m.by0) / m.bucket;
  if (!std::isfinite(fx) || !std::isfinite(fy)) return kInf;
  const long cx = static_cast<long>(std::floor(fx)), cy = static_cast<long>(std::floor(fy));
  const long rmax = static_cast<long>(std::ceil(radius / m.bucket)) + 1;
  double best2 = radius * radius;
  bool found = false;
  const double zl = z_lo - m.margin, zh = z_hi + m.margin;
  auto scan = [&](long ix, long iy) {
    if (ix < 0 || iy < 0 || ix >= m.nbx || iy >= m.nby) return;
    const int b = static_cast<int>(iy) * m.nbx + static_cast<int>(ix);
    for (int c = m.col_start[b]; c < m.col_start[b + 1]; ++c) {
      const double dx = m.col_x[c] - x, dy = m.col_y[c] - y;
      const double d2 = dx * dx + dy * dy;
      if (d2 <= best2 && m.column_meets(c, zl, zh)) {
        best2 = d2;
        found = true;
      }
    }
  };
  for (long r = 0; r <= rmax; ++r) {
    const double lower = (static_cast<double>(r) - 1.0) * m.bucket;
    if (lower > 0 && lower * lower > best2) break;
    if (r == 0) {
      scan(cx, cy);
      continue;
    }
    for (long ix = cx - r; ix <= cx + r; ++ix) {
      scan(ix, cy - r);
      scan(ix, cy + r);
    }
    for (long iy = cy - r + 1; iy <= cy + r - 1; ++iy) {
      scan(cx - r, iy);
      scan(cx + r, iy);
    }
  }
  return found ? std::sqrt(best2) : kInf;
}

}  // namespace mmnav
