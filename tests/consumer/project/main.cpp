// Uses the installed mmnav headers and library: validates a built-in profile.
#include <mmnav/robot_profile.hpp>
#include <iostream>

int main() {
  const mmnav::RobotProfile robot = mmnav::RobotProfile::builtin("artaban");
  robot.validate();
  std::cout << "artaban circumscribed radius " << robot.circumscribed_radius() << " m\n";
  return robot.circumscribed_radius() > 0.0 ? 0 : 1;
}
