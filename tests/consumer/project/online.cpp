// A robot stack's online loop on the installed mmnav: scans and sensor poses
// in, plans out, no Python.  A floor is seen first; then a box appears across
// the route, the planner reports the path blocked, and the replan goes
// around it.  Exits non-zero if any step misbehaves.
#include <mmnav/online_planner.hpp>

#include <cmath>
#include <iostream>
#include <vector>

namespace {

/// Floor points on a 4 cm lattice over [-4, 4] x [-3, 3] m within `range` of
/// (sx, sy), except under the box; the box's top and faces when `box`.
mmnav::Points3 scan(double sx, double sy, double range, bool box) {
  std::vector<Eigen::Vector3d> p;
  auto in_box = [](double x, double y) { return x >= -0.2 && x <= 0.6 && y >= -1.0 && y <= 1.0; };
  for (double x = -4.0; x <= 4.0; x += 0.04)
    for (double y = -3.0; y <= 3.0; y += 0.04) {
      if (std::hypot(x - sx, y - sy) > range) continue;
      if (box && in_box(x, y)) p.emplace_back(x, y, 0.6);
      else p.emplace_back(x, y, 0.0);
    }
  if (box)
    for (double z = 0.0; z < 0.6; z += 0.04)
      for (double t = 0.0; t <= 1.0; t += 0.02) {
        p.emplace_back(-0.2, -1.0 + 2.0 * t, z);
        p.emplace_back(0.6, -1.0 + 2.0 * t, z);
        p.emplace_back(-0.2 + 0.8 * t, -1.0, z);
        p.emplace_back(-0.2 + 0.8 * t, 1.0, z);
      }
  mmnav::Points3 m(static_cast<Eigen::Index>(p.size()), 3);
  for (std::size_t i = 0; i < p.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = p[i].transpose();
  return m;
}

Eigen::Matrix<double, 7, 1> pose(double x, double y, double z) {
  Eigen::Matrix<double, 7, 1> q;
  q << x, y, z, 1.0, 0.0, 0.0, 0.0;  // x, y, z, qw, qx, qy, qz
  return q;
}

int fail(const char* what) {
  std::cout << "online consumer failed: " << what << "\n";
  return 1;
}

}  // namespace

int main() {
  mmnav::OnlinePlanner planner(mmnav::RobotProfile::builtin("artaban"));
  planner.insert(scan(0.0, 0.0, 10.0, false), pose(0.0, 0.0, 1.0), 0.0);
  const Eigen::Vector3d start(-3.5, 0.0, 0.0);
  planner.set_goal(Eigen::Vector3d(3.5, 0.0, 0.0));
  if (planner.needs_replan(start) != mmnav::ReplanReason::NewGoal) return fail("no new_goal trigger");
  const mmnav::PlanResult first = planner.replan(start, 0.0);
  if (!first.found()) return fail(first.message.c_str());
  // The box appears; a scan from near it sees it.
  planner.insert(scan(-1.0, 0.0, 3.0, true), pose(-1.0, 0.0, 1.0), 0.1);
  const mmnav::GraphUpdateStats& st = planner.update_graph();
  if (st.full_rebuild || st.num_vertices_recomputed >= st.num_vertices) return fail("the update was not local");
  const mmnav::ReplanReason why = planner.needs_replan(Eigen::Vector3d(-1.5, 0.0, 0.0));
  if (why != mmnav::ReplanReason::Blocked) return fail("the box did not block the path");
  const mmnav::PlanResult second = planner.replan(start, 0.0);
  if (!second.found() || !(second.cost > first.cost)) return fail("no detour");
  for (Eigen::Index i = 0; i < second.path.rows(); ++i)
    if (second.path(i, 0) > -0.3 && second.path(i, 0) < 0.7 && std::abs(second.path(i, 1)) < 1.1)
      return fail("the detour crosses the box");
  std::cout << "online: cost " << first.cost << " -> " << second.cost << " after the path was "
            << mmnav::to_string(why) << "; " << st.num_vertices_recomputed << " of " << st.num_vertices
            << " vertices recomputed\n";
  return 0;
}
