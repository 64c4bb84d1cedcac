// Robot profile: the body dimensions and mobility limits every stage uses.
#pragma once

#include <string>
#include <vector>

namespace mmnav {

/// Geometry and limits of one robot.  Plain value type; `validate()` is the
/// single place its invariants are checked.
///
/// The body is a box of `length` (along body x) x `width` (body y) x `height`
/// (body z) [m].  Paper Sec. 2.1: r_robot = sqrt((L/2)^2 + (W/2)^2).
struct RobotProfile {
  std::string name = "custom";
  double length = 0.9;       ///< [m] L_robot, body x extent
  double width = 0.45;       ///< [m] W_robot, body y extent
  double height = 0.6;       ///< [m] vertical clearance the body needs above the ground
  double max_step = 0.15;    ///< [m] highest step the robot can climb
  double max_slope = 0.4363323129985824;  ///< [rad] steepest traversable slope (25 deg)
  double max_speed = 0.6;    ///< [m/s] top linear speed
  double max_yaw_rate = 1.0; ///< [rad/s] top yaw rate
  /// [m] smallest turning radius in unicycle motion; 0 means it turns in place.
  double min_turning_radius = 0.0;
  bool unicycle = true;        ///< can follow the unicycle model (Eqs. 8-10)
  bool omnidirectional = true; ///< can follow the omnidirectional model (Eqs. 11-13)
  bool aerial = false;         ///< flies: uses the 3D aerial graph, not the ground graph

  /// [m] circumscribed XY radius r_robot = sqrt((L/2)^2 + (W/2)^2).
  double circumscribed_radius() const;
  /// [m] inscribed XY radius: half the smaller of length and width.
  double inscribed_radius() const;

  /// Throws std::invalid_argument naming the field, the bound and the value,
  /// e.g. "robot.width must be > 0 [m], got -0.1".
  void validate() const;

  /// Built-in profiles: "artaban" (quadruped) and "x3" (quadrotor).  Throws
  /// std::invalid_argument listing the known names for any other name.
  static RobotProfile builtin(const std::string& name);
  /// Names accepted by builtin().
  static std::vector<std::string> builtin_names();
};

}  // namespace mmnav
