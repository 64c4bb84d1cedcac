#include "mmnav/robot_profile.hpp"

#include "mmnav/validation.hpp"

#include <algorithm>
#include <cmath>

namespace mmnav {

double RobotProfile::circumscribed_radius() const {
  return std::hypot(0.5 * length, 0.5 * width);
}

double RobotProfile::inscribed_radius() const { return 0.5 * std::min(length, width); }

void RobotProfile::validate() const {
  using namespace validation;
  require_positive("robot.length", length, "m");
  require_positive("robot.width", width, "m");
  require_positive("robot.height", height, "m");
  require_positive("robot.max_step", max_step, "m");
  require_in_range("robot.max_slope", max_slope, 1e-6, 1.5707963267948966, "rad");
  require_positive("robot.max_speed", max_speed, "m/s");
  require_positive("robot.max_yaw_rate", max_yaw_rate, "rad/s");
  require_non_negative("robot.min_turning_radius", min_turning_radius, "m");
  if (!unicycle && !omnidirectional)
    fail("robot '" + name + "' must support at least one kinematic model (unicycle or omnidirectional)");
  if (aerial && !omnidirectional)
    fail("robot '" + name + "' is aerial, so it must support the omnidirectional model");
}

RobotProfile RobotProfile::builtin(const std::string& name) {
  RobotProfile r;
  if (name == "artaban") {
    // Artaban quadruped (Panza Robotics; Durikovic & Macicova, NTSP 2024).
    // No public datasheet gives its dimensions; these are stated estimates
    // for a ~0.9 m-long, medium-size quadruped in the class of ANYmal/Spot:
    // body 0.90 x 0.45 m, standing height 0.55 m, a 15 cm step and 25 deg
    // slope limit (conservative for a blind global plan), 0.8 m/s trot.
    r.name = "artaban";
    r.length = 0.90;
    r.width = 0.45;
    r.height = 0.55;
    r.max_step = 0.15;
    r.max_slope = 25.0 * M_PI / 180.0;
    r.max_speed = 0.8;
    r.max_yaw_rate = 1.0;
    r.min_turning_radius = 0.0;  // turns in place
    r.unicycle = true;
    r.omnidirectional = true;
    r.aerial = false;
    return r;
  }
  if (name == "x3") {
    // X3 quadrotor: the "X3 UAV" of the Gazebo/Ignition model library used in
    // the paper's drone experiment.  Estimates: 0.47 m rotor-tip to rotor-tip
    // square footprint, 0.15 m tall, 2 m/s cruise.  max_step/max_slope do
    // not limit a flying robot; they are set for completeness (e.g. landing).
    r.name = "x3";
    r.length = 0.47;
    r.width = 0.47;
    r.height = 0.15;
    r.max_step = 0.5;
    r.max_slope = 30.0 * M_PI / 180.0;
    r.max_speed = 2.0;
    r.max_yaw_rate = 1.5;
    r.min_turning_radius = 0.0;
    r.unicycle = false;
    r.omnidirectional = true;
    r.aerial = true;
    return r;
  }
  if (name == "go2") {
    // Unitree Go2, from the vendored MJCF (python/mmnav/sim/models/go2) and
    // its trot controller (mmnav.sim.legged; docs/legged.md).  Box: the
    // standing robot's collision geoms span x from -0.371 m (rear knees) to
    // +0.340 m (head), the feet reach +-(0.193 hip + 0.14 stride + 0.022
    // foot) = +-0.36 m; hips and feet span y = +-0.164 m, plus sideways
    // steps; trunk top 0.36 m above the ground at the 0.30 m walking height.
    // Step/slope: 10 cm and 15 deg are what a feasibility run of such a
    // controller climbed with known terrain heights; mmnav's tests prove the
    // 15 deg ramp, crest included, with heights from the robot's own map, not
    // yet 10 cm stairs (docs/legged.md).  Speeds: the range the
    // flat-ground benchmark tracks within 10% (0.5 m/s, 1 rad/s).
    r.name = "go2";
    r.length = 0.76;
    r.width = 0.36;
    r.height = 0.40;
    r.max_step = 0.10;
    r.max_slope = 15.0 * M_PI / 180.0;
    r.max_speed = 0.5;
    r.max_yaw_rate = 1.0;
    r.min_turning_radius = 0.0;  // turns in place by stepping
    r.unicycle = true;
    r.omnidirectional = true;
    r.aerial = false;
    return r;
  }
  std::string known;
  for (const auto& n : builtin_names()) known += (known.empty() ? "" : ", ") + ("'" + n + "'");
  validation::fail("unknown built-in robot profile '" + name + "'; choose one of " + known);
}

std::vector<std::string> RobotProfile::builtin_names() { return {"artaban", "x3", "go2"}; }

}  // namespace mmnav
