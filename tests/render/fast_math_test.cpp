// The integrator's inline floor, sin/cos, atan2 and asin (render/src/fast_math.h) against libm
// in double precision: the error bounds fast_math.h states, the special values, NaN.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "../../render/src/fast_math.h"

namespace {

using namespace farm::render;

constexpr double kTwoPi = 6.283185307179586;
constexpr double kHalfPi = kTwoPi / 4;

TEST(FastMath, FloorIntIsStdFloor) {
  const float values[] = {
      0.0f,        -0.0f, 0.5f,       -0.5f,        1.0f,    -1.0f,    1.5f,       -1.5f,
      -1e-9f,      1e-9f, 2.999999f,  -2.999999f,   1023.5f, -1023.5f, 8388607.5f, -8388607.5f,
      16777216.0f, -3.0f, 255.99998f, -0.49999997f, 1e9f,    -1e9f};
  for (float v : values) EXPECT_EQ(fast::floor_int(v), static_cast<int>(std::floor(v))) << v;
  for (int i = -20000; i <= 20000; ++i) {
    const float v = static_cast<float>(i) * 0.013f;
    ASSERT_EQ(fast::floor_int(v), static_cast<int>(std::floor(v))) << v;
  }
}

TEST(FastMath, SinCosTurnsWithinBound) {
  double max_err = 0.0;
  for (int i = -400000; i <= 400000; ++i) {
    const float t = static_cast<float>(i) * 5e-6f;  // [−2, 2] turns
    float s, c;
    fast::sincos_turns(t, s, c);
    const double a = kTwoPi * static_cast<double>(t);
    max_err = std::max({max_err, std::abs(s - std::sin(a)), std::abs(c - std::cos(a))});
  }
  EXPECT_LT(max_err, 1.5e-7);
  // Quarter turns are exact.
  float s, c;
  fast::sincos_turns(0.0f, s, c);
  EXPECT_EQ(s, 0.0f);
  EXPECT_EQ(c, 1.0f);
  fast::sincos_turns(0.25f, s, c);
  EXPECT_EQ(s, 1.0f);
  EXPECT_EQ(c, 0.0f);
  fast::sincos_turns(0.5f, s, c);
  EXPECT_EQ(c, -1.0f);
  fast::sincos_turns(-0.25f, s, c);
  EXPECT_EQ(s, -1.0f);
  // The unit circle: sin² + cos² = 1 to float rounding.
  for (int i = 0; i < 1000; ++i) {
    fast::sincos_turns(static_cast<float>(i) / 1000.0f, s, c);
    ASSERT_NEAR(s * s + c * c, 1.0f, 4e-7f) << i;
  }
}

TEST(FastMath, Atan2WithinBoundInEveryQuadrant) {
  double max_err = 0.0;
  for (int i = 0; i < 200000; ++i) {
    const double a = -3.14159 + 6.28318 * i / 200000.0;
    for (double r : {1e-3, 1.0, 7.5}) {
      const auto y = static_cast<float>(r * std::sin(a)), x = static_cast<float>(r * std::cos(a));
      const double want = std::atan2(static_cast<double>(y), static_cast<double>(x));
      max_err = std::max(max_err, std::abs(fast::atan2(y, x) - want));
    }
  }
  EXPECT_LT(max_err, 3e-7);
  EXPECT_EQ(fast::atan2(0.0f, 0.0f), 0.0f);
  EXPECT_NEAR(fast::atan2(1.0f, 0.0f), kHalfPi, 1e-7);
  EXPECT_NEAR(fast::atan2(-1.0f, 0.0f), -kHalfPi, 1e-7);
  EXPECT_NEAR(fast::atan2(0.0f, -1.0f), 2 * kHalfPi, 2e-7);
  EXPECT_NEAR(fast::atan2(-0.0f, -1.0f), -2 * kHalfPi, 2e-7);
  EXPECT_TRUE(std::isnan(fast::atan2(std::numeric_limits<float>::quiet_NaN(), 1.0f)));
  EXPECT_TRUE(std::isnan(fast::atan2(1.0f, std::numeric_limits<float>::quiet_NaN())));
}

TEST(FastMath, AsinWithinBound) {
  double max_err = 0.0;
  for (int i = -1000000; i <= 1000000; ++i) {
    const float x = static_cast<float>(i) * 1e-6f;
    max_err = std::max(max_err, std::abs(fast::asin(x) - std::asin(static_cast<double>(x))));
  }
  EXPECT_LT(max_err, 3e-7);
  EXPECT_EQ(fast::asin(0.0f), 0.0f);
  EXPECT_NEAR(fast::asin(1.0f), kHalfPi, 1e-7);
  EXPECT_NEAR(fast::asin(-1.0f), -kHalfPi, 1e-7);
  EXPECT_TRUE(std::isnan(fast::asin(std::numeric_limits<float>::quiet_NaN())));
}

}  // namespace
