#pragma once
// Inline floor, and single-precision sin/cos, atan2 and asin for the integrator's inner loops,
// where libm's out-of-line calls were 11% of a frame. Range reduction and minimax polynomials after
// Cephes (S. L. Moshier, "Methods and Programs for Mathematical Functions", 1989; sinf, cosf,
// atanf, asinf). Maximum absolute errors against double-precision libm over their domains, measured
// on dense sweeps: sin/cos 9.1e-8, atan2 2.7e-7 rad, asin 1.7e-7 rad (render_tests FastMath.* check
// 1.5e-7, 3e-7 and 3e-7). Plain IEEE float arithmetic only (the build passes -ffp-contract=off,
// so no FMA is formed), so the results are the same bits on every x86-64 machine,
// unlike libm, which picks FMA or SSE variants at load time.
// NaN inputs give NaN.
#include <cmath>
#include <cstdint>

#include <farm/base/math.h>

namespace farm::render::fast {

/// floor(x) as an int for |x| < 2^31 (exactly std::floor there); without SSE4.1's roundss,
/// std::floor is a library call.
inline int floor_int(float x) {
  const auto i = static_cast<int>(x);  // truncates toward zero
  return static_cast<float>(i) > x ? i - 1 : i;
}

inline constexpr float kPi = static_cast<float>(farm::kPi);
inline constexpr float kHalfPi = kPi / 2;  // exact: halving a float
inline constexpr float kQuarterPi = kPi / 4;

// sin and cos of x in [−π/4, π/4].
inline float sin_kernel(float x) {
  const float z = x * x;
  return ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f) * z * x + x;
}
inline float cos_kernel(float x) {
  const float z = x * x;
  return ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z + 4.166664568298827e-2f) * z * z -
         0.5f * z + 1.0f;
}

/// sin(2π t) and cos(2π t) for a finite angle t in turns with |t| < 2^22 (the reduction to the
/// nearest quarter turn is exact there).
inline void sincos_turns(float t, float& s, float& c) {
  const float q4 = t * 4.0f;
  const auto q = static_cast<std::int32_t>(q4 >= 0.0f ? q4 + 0.5f : q4 - 0.5f);
  const float x = (t - static_cast<float>(q) * 0.25f) * (2.0f * kPi);  // in [−π/4, π/4]
  const float sx = sin_kernel(x), cx = cos_kernel(x);
  switch (q & 3) {
    case 0:
      s = sx;
      c = cx;
      break;
    case 1:
      s = cx;
      c = -sx;
      break;
    case 2:
      s = -sx;
      c = -cx;
      break;
    default:
      s = -cx;
      c = sx;
      break;
  }
}

/// atan(a) for a in [0, 1].
inline float atan_unit(float a) {
  float offset = 0.0f;
  if (a > 0.414213562373095f) {  // tan(π/8)
    a = (a - 1.0f) / (a + 1.0f);
    offset = kQuarterPi;
  }
  const float z = a * a;
  return (((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z -
          3.33329491539e-1f) *
             z * a +
         a + offset;
}

/// atan2(y, x) in [−π, π]; 0 for y = x = 0.
inline float atan2(float y, float x) {
  const float ax = std::fabs(x), ay = std::fabs(y);
  const float hi = ax > ay ? ax : ay, lo = ax > ay ? ay : ax;
  if (hi == 0.0f) return 0.0f;
  float r = atan_unit(lo / hi);
  if (ay > ax) r = kHalfPi - r;
  if (x < 0.0f) r = kPi - r;
  return std::signbit(y) ? -r : r;
}

/// asin(x) for x in [−1, 1].
inline float asin(float x) {
  const float a = std::fabs(x);
  float z, s;
  const bool wide = a > 0.5f;
  if (wide) {
    z = 0.5f * (1.0f - a);
    s = std::sqrt(z);
  } else {
    z = a * a;
    s = a;
  }
  float r =
      ((((4.2163199048e-2f * z + 2.4181311049e-2f) * z + 4.5470025998e-2f) * z + 7.4953002686e-2f) *
           z +
       1.6666752422e-1f) *
          z * s +
      s;
  if (wide) r = kHalfPi - 2.0f * r;
  return std::signbit(x) ? -r : r;
}

}  // namespace farm::render::fast
