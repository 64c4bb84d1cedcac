// Aerial graph: free voxels of a 3D lattice inside an altitude band,
// obstacles (every map point: ground, walls, ceilings) inflated by the
// drone's circumscribed radius, 26-connected.
#include "graph_detail.hpp"
#include "mmnav/validation.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace mmnav::detail {

namespace {

// Points sorted into a 3D bucket grid aligned with the voxel lattice.
struct Buckets3 {
  double x0, y0, z0, b;
  long nx, ny, nz;
  std::vector<int> start;
  std::vector<double> x, y, z;

  long index(long ix, long iy, long iz) const { return (iz * ny + iy) * nx + ix; }

  template <class Fn>
  void for_box(double cx, double cy, double cz, double r, Fn&& fn) const {
    const long ix0 = std::max(0L, static_cast<long>(std::floor((cx - r - x0) / b)));
    const long ix1 = std::min(nx - 1, static_cast<long>(std::floor((cx + r - x0) / b)));
    const long iy0 = std::max(0L, static_cast<long>(std::floor((cy - r - y0) / b)));
    const long iy1 = std::min(ny - 1, static_cast<long>(std::floor((cy + r - y0) / b)));
    const long iz0 = std::max(0L, static_cast<long>(std::floor((cz - r - z0) / b)));
    const long iz1 = std::min(nz - 1, static_cast<long>(std::floor((cz + r - z0) / b)));
    for (long iz = iz0; iz <= iz1; ++iz)
      for (long iy = iy0; iy <= iy1; ++iy)
        for (long ix = ix0; ix <= ix1; ++ix) {
          const long c = index(ix, iy, iz);
          for (int i = start[c]; i < start[c + 1]; ++i) fn(i);
        }
  }

  // Nearest point within `radius` of (px, py, pz) by Chebyshev shells.
  double nearest(double px, double py, double pz, double radius) const {
    const long cx = static_cast<long>(std::floor((px - x0) / b));
    const long cy = static_cast<long>(std::floor((py - y0) / b));
    const long cz = static_cast<long>(std::floor((pz - z0) / b));
    const long rmax = static_cast<long>(std::ceil(radius / b)) + 1;
    double best2 = radius * radius;
    bool found = false;
    for (long r = 0; r <= rmax; ++r) {
      const double lower = (r - 1.0) * b;
      if (lower > 0 && lower * lower > best2) break;
      for (long iz = cz - r; iz <= cz + r; ++iz)
        for (long iy = cy - r; iy <= cy + r; ++iy)
          for (long ix = cx - r; ix <= cx + r; ++ix) {
            if (std::max({std::abs(ix - cx), std::abs(iy - cy), std::abs(iz - cz)}) != r) continue;
            if (ix < 0 || iy < 0 || iz < 0 || ix >= nx || iy >= ny || iz >= nz) continue;
            const long c = index(ix, iy, iz);
            for (int i = start[c]; i < start[c + 1]; ++i) {
              const double dx = x[i] - px, dy = y[i] - py, dz = z[i] - pz;
              const double d2 = dx * dx + dy * dy + dz * dz;
              if (d2 <= best2) {
                best2 = d2;
                found = true;
              }
            }
          }
    }
    return found ? std::sqrt(best2) : kInf;
  }
};

}  // namespace

TraversabilityGraph build_aerial_graph(const TraversabilityMap& map, const RobotProfile& robot,
                                       const GraphConfig& config, CancelToken& cancel) {
  TraversabilityGraph g;
  g.kind = GraphKind::Aerial;
  g.robot = robot;
  g.config = config;
  g.num_dirs = 26;
  const double res = config.aerial_resolution;
  g.resolution = res;
  const int nthreads = config.num_threads > 0 ? config.num_threads : omp_get_max_threads();

  std::vector<int> pts;
  for (Eigen::Index i = 0; i < map.points.rows(); ++i)
    if (map.points.row(i).allFinite()) pts.push_back(static_cast<int>(i));
  const TraversabilityGrid& gr = map.grid;
  // xy extent: the points' bounding box (what the drone must avoid), else
  // the map grid's.
  double xmin, xmax, ymin, ymax;
  if (!pts.empty()) {
    xmin = ymin = kInf;
    xmax = ymax = -kInf;
    for (int i : pts) {
      xmin = std::min(xmin, map.points(i, 0));
      xmax = std::max(xmax, map.points(i, 0));
      ymin = std::min(ymin, map.points(i, 1));
      ymax = std::max(ymax, map.points(i, 1));
    }
  } else if (gr.nx > 0 && gr.ny > 0) {
    xmin = gr.x0;
    ymin = gr.y0;
    xmax = gr.x0 + gr.nx * gr.resolution;
    ymax = gr.y0 + gr.ny * gr.resolution;
  } else {
    g.nx = g.ny = g.nz = 0;
    build_cell_index(g);
    return g;  // nothing to fly over: empty graph
  }
  double zmin_pts = 0.0;
  if (!pts.empty()) {
    zmin_pts = kInf;
    for (int i : pts) zmin_pts = std::min(zmin_pts, map.points(i, 2));
  }
  const Eigen::Vector4d& gp = map.ground_plane;
  const bool plane = map.ground_plane_found && std::abs(gp[2]) > 1e-6;
  auto z_ref = [&](double x, double y) { return plane ? -(gp[0] * x + gp[1] * y + gp[3]) / gp[2] : zmin_pts; };
  double zlo = kInf, zhi = -kInf;
  for (double x : {xmin, xmax})
    for (double y : {ymin, ymax}) {
      zlo = std::min(zlo, z_ref(x, y) + config.aerial_min_altitude);
      zhi = std::max(zhi, z_ref(x, y) + config.aerial_max_altitude);
    }
  const double wx = xmax - xmin, wy = ymax - ymin, wz = zhi - zlo;
  const double cells = std::ceil(wx / res) * std::ceil(wy / res) * (std::floor(wz / res) + 1);
  if (!(cells < 5e7))
    validation::fail("aerial lattice would have " + std::to_string(cells) +
                     " voxels (more than 5e7); increase graph.aerial_resolution (got " + std::to_string(res) + " m)");
  g.nx = std::max(1, static_cast<int>(std::ceil(wx / res)));
  g.ny = std::max(1, static_cast<int>(std::ceil(wy / res)));
  g.nz = static_cast<int>(std::floor(wz / res)) + 1;
  g.x0 = xmin;
  g.y0 = ymin;
  g.z0 = zlo - 0.5 * res;  // first voxel centre at zlo
  const long NX = g.nx, NY = g.ny, NZ = g.nz;

  const double margin = config.obstacle_margin;
  const double r = robot.circumscribed_radius();
  const double R = std::max(config.clearance_search_radius, r);
  const long P = static_cast<long>(std::ceil((R + margin) / res)) + 2;

  // Points into buckets over the padded lattice; farther ones cannot matter.
  Buckets3 bk;
  bk.b = res;
  bk.x0 = g.x0 - P * res;
  bk.y0 = g.y0 - P * res;
  bk.z0 = g.z0 - P * res;
  bk.nx = NX + 2 * P;
  bk.ny = NY + 2 * P;
  bk.nz = NZ + 2 * P;
  const std::size_t nb = static_cast<std::size_t>(bk.nx * bk.ny * bk.nz);
  std::vector<long> where;
  std::vector<int> kept;
  bk.start.assign(nb + 1, 0);
  std::vector<float> occ(nb, std::numeric_limits<float>::infinity());
  for (int i : pts) {
    const double fx = std::floor((map.points(i, 0) - bk.x0) / res);
    const double fy = std::floor((map.points(i, 1) - bk.y0) / res);
    const double fz = std::floor((map.points(i, 2) - bk.z0) / res);
    if (fx < 0 || fy < 0 || fz < 0 || fx >= bk.nx || fy >= bk.ny || fz >= bk.nz) continue;
    const long c = bk.index(static_cast<long>(fx), static_cast<long>(fy), static_cast<long>(fz));
    where.push_back(c);
    kept.push_back(i);
    ++bk.start[static_cast<std::size_t>(c) + 1];
    occ[static_cast<std::size_t>(c)] = 0.0f;
  }
  std::partial_sum(bk.start.begin(), bk.start.end(), bk.start.begin());
  {
    std::vector<int> fill(bk.start.begin(), bk.start.end() - 1);
    bk.x.resize(kept.size());
    bk.y.resize(kept.size());
    bk.z.resize(kept.size());
    for (std::size_t j = 0; j < kept.size(); ++j) {
      const int s = fill[static_cast<std::size_t>(where[j])]++;
      bk.x[s] = map.points(kept[j], 0);
      bk.y[s] = map.points(kept[j], 1);
      bk.z[s] = map.points(kept[j], 2);
    }
  }
  squared_edt(occ, {static_cast<int>(bk.nz), static_cast<int>(bk.ny), static_cast<int>(bk.nx)}, &cancel);

  // Clearance of every voxel in the altitude band.
  const std::size_t nvox = static_cast<std::size_t>(NX * NY * NZ);
  std::vector<double> clear(nvox, -1.0);  // -1: outside the band
  const double half_diag = res * std::sqrt(3.0) / 2.0;
#pragma omp parallel for schedule(dynamic, 64) num_threads(nthreads)
  for (long c = 0; c < static_cast<long>(nvox); ++c) {
    if (cancel.cancelled_at(c)) continue;
    const long ix = c % NX, iy = (c / NX) % NY, iz = c / (NX * NY);
    const double x = g.x0 + (ix + 0.5) * res, y = g.y0 + (iy + 0.5) * res, z = g.z0 + (iz + 0.5) * res;
    const double alt = z - z_ref(x, y);
    if (alt < config.aerial_min_altitude - 1e-9 || alt > config.aerial_max_altitude + 1e-9) continue;
    const float d2 = occ[static_cast<std::size_t>(bk.index(ix + P, iy + P, iz + P))];
    const double lower = std::isfinite(d2) ? std::sqrt(static_cast<double>(d2)) * res - half_diag : kInf;
    double cl = kInf;
    if (lower <= R + margin) {
      const double d = bk.nearest(x, y, z, R + margin);
      if (std::isfinite(d)) cl = std::max(d - margin, 0.0);
    }
    clear[static_cast<std::size_t>(c)] = cl;
  }
  cancel.throw_if_cancelled();

  std::vector<int> vertex_of(nvox, -1);
  int V = 0;
  for (std::size_t c = 0; c < nvox; ++c)
    if (clear[c] > r) vertex_of[c] = V++;
  g.positions.resize(V, 3);
  g.cost.resize(V);
  g.slope = Eigen::VectorXd::Zero(V);
  g.normals.resize(V, 3);
  g.clearance.resize(V);
  g.vertex_cell.resize(V);
  g.heading_mask.assign(static_cast<std::size_t>(V), 0xFF);
  for (std::size_t c = 0; c < nvox; ++c) {
    const int v = vertex_of[c];
    if (v < 0) continue;
    const long ix = static_cast<long>(c) % NX, iy = (static_cast<long>(c) / NX) % NY, iz = static_cast<long>(c) / (NX * NY);
    g.positions.row(v) << g.x0 + (ix + 0.5) * res, g.y0 + (iy + 0.5) * res, g.z0 + (iz + 0.5) * res;
    g.normals.row(v) << 0.0, 0.0, 1.0;
    g.clearance[v] = clear[c];
    g.vertex_cell[v] = static_cast<int>(c);
    g.cost[v] = config.collision_weight * soft_penalty(config, clear[c]);
  }
  build_cell_index(g);

  // 26-connectivity; the inflated segment must stay clear.
  const Dirs26& D = dirs26();
  g.neighbors.assign(static_cast<std::size_t>(V) * 26, -1);
#pragma omp parallel for schedule(dynamic, 256) num_threads(nthreads)
  for (int v = 0; v < V; ++v) {
    if (cancel.cancelled_at(v)) continue;
    const long c = g.vertex_cell[v];
    const long ix = c % NX, iy = (c / NX) % NY, iz = c / (NX * NY);
    for (int d = 0; d < 26; ++d) {
      const long jx = ix + D.dx[d], jy = iy + D.dy[d], jz = iz + D.dz[d];
      if (jx < 0 || jy < 0 || jz < 0 || jx >= NX || jy >= NY || jz >= NZ) continue;
      const int u = vertex_of[static_cast<std::size_t>((jz * NY + jy) * NX + jx)];
      if (u < 0) continue;
      const Eigen::Vector3d a = g.positions.row(v).transpose(), b = g.positions.row(u).transpose();
      const double len = (b - a).norm();
      const double ca = std::min(g.clearance[v], R), cb = std::min(g.clearance[u], R);
      bool ok = 0.5 * (ca + cb - len) > r;  // distance is 1-Lipschitz along the segment
      if (!ok) {
        ok = true;
        const Eigen::Vector3d mid = 0.5 * (a + b), ab = b - a;
        const double reach = r + margin + 0.5 * len;
        bk.for_box(mid.x(), mid.y(), mid.z(), reach, [&](int i) {
          if (!ok) return;
          const Eigen::Vector3d p(bk.x[i], bk.y[i], bk.z[i]);
          const double t = std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
          if ((a + t * ab - p).norm() - margin <= r) ok = false;
        });
      }
      if (ok) g.neighbors[static_cast<std::size_t>(v) * 26 + d] = u;
    }
  }
  cancel.throw_if_cancelled();
  return g;
}

}  // namespace mmnav::detail
