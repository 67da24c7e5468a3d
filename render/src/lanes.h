#pragma once
// Four float lanes (a GCC/Clang vector extension: SSE on x86-64, NEON on arm64). IEEE +, −, ×, ÷
// and √ round a lane exactly as they round a lone float, so code written once for F = float and
// F = F4 gives every lane the scalar result bit for bit (the build has -ffp-contract=off).
#include <cmath>
#include <cstring>

#if defined(__SSE__)
#include <xmmintrin.h>
#endif

namespace farm::render {

using F4 = float __attribute__((vector_size(16)));

inline F4 sqrt_lanes(F4 x) {
#if defined(__SSE__)
  return _mm_sqrt_ps(x);
#else
  return F4{std::sqrt(x[0]), std::sqrt(x[1]), std::sqrt(x[2]), std::sqrt(x[3])};
#endif
}
inline float sqrt_lanes(float x) { return std::sqrt(x); }

/// Four consecutive floats (no alignment needed).
inline F4 load4(const float* p) {
  F4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

}  // namespace farm::render
