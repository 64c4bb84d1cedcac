#include "mmnav/robot_profile.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>

using mmnav::RobotProfile;

TEST(RobotProfile, BuiltinsAreValidAndMatchTheirDescription) {
  for (const auto& name : RobotProfile::builtin_names()) {
    const RobotProfile r = RobotProfile::builtin(name);
    EXPECT_NO_THROW(r.validate()) << name;
    EXPECT_EQ(r.name, name);
  }
  const RobotProfile a = RobotProfile::builtin("artaban");
  EXPECT_NEAR(a.length, 0.9, 0.05);
  EXPECT_TRUE(a.unicycle && a.omnidirectional && !a.aerial);
  const RobotProfile x3 = RobotProfile::builtin("x3");
  EXPECT_TRUE(x3.aerial && x3.omnidirectional && !x3.unicycle);
  const RobotProfile go2 = RobotProfile::builtin("go2");
  EXPECT_TRUE(go2.unicycle && go2.omnidirectional && !go2.aerial);
  EXPECT_DOUBLE_EQ(go2.min_turning_radius, 0.0);
  // a small quadruped: its box fits inside the artaban's, so a door sized to
  // the artaban is easier for the go2
  EXPECT_LT(go2.length, a.length);
  EXPECT_LT(go2.width, a.width);
  EXPECT_LT(go2.circumscribed_radius(), a.circumscribed_radius());
  EXPECT_LE(go2.max_step, a.max_step);
  EXPECT_LE(go2.max_slope, a.max_slope);
}

TEST(RobotProfile, RadiiFollowPaperDefinition) {
  RobotProfile r;
  r.length = 0.8;
  r.width = 0.6;
  EXPECT_DOUBLE_EQ(r.circumscribed_radius(), 0.5);  // sqrt(0.4^2 + 0.3^2)
  EXPECT_DOUBLE_EQ(r.inscribed_radius(), 0.3);
}

TEST(RobotProfile, UnknownBuiltinNamesTheChoices) {
  try {
    RobotProfile::builtin("spot");
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("spot"), std::string::npos);
    EXPECT_NE(msg.find("artaban"), std::string::npos);
    EXPECT_NE(msg.find("x3"), std::string::npos);
  }
}

TEST(RobotProfile, BadFieldsAreNamedWithBoundAndValue) {
  RobotProfile r;
  r.width = -0.1;
  try {
    r.validate();
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "robot.width must be > 0 [m], got -0.1");
  }
  RobotProfile s;
  s.max_slope = 2.0;
  EXPECT_THROW(s.validate(), std::invalid_argument);
  RobotProfile t;
  t.height = std::nan("");
  EXPECT_THROW(t.validate(), std::invalid_argument);
  RobotProfile u;
  u.unicycle = false;
  u.omnidirectional = false;
  EXPECT_THROW(u.validate(), std::invalid_argument);
}
