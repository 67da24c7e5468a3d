#pragma once
// Per-pixel low-discrepancy samples: the first two dimensions of the Sobol' (0, 2)-sequence, with
// an independent shuffle of the sample index (nested uniform scrambling, after Burley 2020,
// "Practical Hash-based Owen Scrambling", JCGT 9(4)) and an independent random digital shift per
// dimension pair ("padding"). Both keep every 2^k-sample prefix a (0, k, 2)-net in every pair.
// A value depends only on (pixel seed, sample index, dimension), so pixels and samples can be
// evaluated in any order on any thread.
#include <cstddef>
#include <cstdint>

#include <farm/base/math.h>
#include <farm/base/rng.h>

namespace farm::render {

using Vec2f = glm::vec2;

constexpr std::uint32_t reverse_bits(std::uint32_t x) {
  x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
  x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
  x = ((x >> 4) & 0x0F0F0F0Fu) | ((x & 0x0F0F0F0Fu) << 4);
  x = ((x >> 8) & 0x00FF00FFu) | ((x & 0x00FF00FFu) << 8);
  return (x >> 16) | (x << 16);
}

// Laine–Karras style hash with Burley's constants: bit j of the result depends on bits ≤ j.
constexpr std::uint32_t laine_karras(std::uint32_t x, std::uint32_t seed) {
  x += seed;
  x ^= x * 0x6c50b47cu;
  x ^= x * 0xb82f1e52u;
  x ^= x * 0xc7afe638u;
  x ^= x * 0x8d22f6e6u;
  return x;
}

// Owen scrambling of a base-2 fraction (bits read from the most significant).
constexpr std::uint32_t nested_uniform_scramble(std::uint32_t x, std::uint32_t seed) {
  return reverse_bits(laine_karras(reverse_bits(x), seed));
}

// The first two Sobol' dimensions (van der Corput, and the x + 1 polynomial).
constexpr std::uint32_t sobol0(std::uint32_t i) { return reverse_bits(i); }
constexpr std::uint32_t sobol1(std::uint32_t i) {
  std::uint32_t r = 0;
  for (std::uint32_t v = 1u << 31; i != 0; i >>= 1, v ^= v >> 1)
    if (i & 1u) r ^= v;
  return r;
}

inline float to_unit(std::uint32_t x) { return static_cast<float>(x >> 8) * 0x1.0p-24f; }

// Sobol' dimension 1 of a 16-bit index, from two 256-entry tables (the generator is linear over
// GF(2), so the two bytes' contributions are XORed).
struct Sobol1Table {
  std::uint32_t lo[256], hi[256];
  constexpr Sobol1Table() : lo(), hi() {
    for (std::uint32_t b = 0; b < 256; ++b) {
      lo[b] = sobol1(b);
      hi[b] = sobol1(b << 8);
    }
  }
};
inline constexpr Sobol1Table kSobol1Table{};

// Bit reversal of a byte, as a table.
struct Reverse8Table {
  std::uint8_t r[256];
  constexpr Reverse8Table() : r() {
    for (std::uint32_t b = 0; b < 256; ++b) r[b] = static_cast<std::uint8_t>(reverse_bits(b) >> 24);
  }
};
inline constexpr Reverse8Table kReverse8{};

class Sampler {
 public:
  Sampler(std::uint64_t pixel_seed, std::uint32_t index)
      : seed_(pixel_seed), reversed_index_(reverse_bits(index)) {}
  // The next dimension pair.
  Vec2f next2() {
    const std::uint64_t h = mix64(seed_ + 0x9e3779b97f4a7c15ull * ++dim_);
    const std::uint64_t h2 = h * 0xbf58476d1ce4e5b9ull;
    // The scrambled index of a 2^k prefix is a constant plus a permutation of its low k bits;
    // the constant's contribution is itself a digital shift (Sobol' is linear), so 16 bits do.
    // With s = laine_karras(reverse_bits(index)), the scrambled index is reverse_bits(s) & 0xFFFF
    // and its van der Corput value reverse_bits(that) = s & 0xFFFF0000: the same bits as
    // nested_uniform_scramble() followed by sobol0(), without two of the three reversals.
    const std::uint32_t s = laine_karras(reversed_index_, static_cast<std::uint32_t>(h));
    // reverse_bits(s) & 0xFFFF: the top 16 bits of s reversed, a byte at a time.
    const std::uint32_t i = static_cast<std::uint32_t>(kReverse8.r[s >> 24]) |
                            static_cast<std::uint32_t>(kReverse8.r[(s >> 16) & 0xFFu]) << 8;
    const std::uint32_t x = (s & 0xFFFF0000u) ^ static_cast<std::uint32_t>(h >> 32);
    const std::uint32_t y = (kSobol1Table.lo[i & 0xFFu] ^ kSobol1Table.hi[i >> 8]) ^
                            static_cast<std::uint32_t>(h2 >> 32);
    return {to_unit(x), to_unit(y)};
  }
  float next1() { return next2().x; }
  // Passes over n dimension pairs, as n calls of next2() would.
  void skip(std::size_t n) { dim_ += n; }

 private:
  std::uint64_t seed_;
  std::uint32_t reversed_index_;  // reverse_bits(sample index), fixed per sample
  std::uint64_t dim_ = 0;
};

}  // namespace farm::render
