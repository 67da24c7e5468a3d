#pragma once
/// \file
/// Distant lighting: an equirectangular (latitude–longitude) radiance map with importance
/// sampling, and the analytic daylight sky that fills one.
///
/// Direction ↔ map convention (the same as Blender Cycles' "Equirectangular" environment
/// texture after Blender's glTF Y-up → Z-up import, so that an HDR lights a scene the same way in
/// both): for a unit world direction d (glTF world, +Y up),
///     u = 0.5 + atan2(d.z, d.x) / (2π)           (column: x_px = u · width)
///     v = 0.5 + asin(d.y) / π                     (row from the top: y_px = (1 − v) · height)
/// so the image centre (u = 0.5) looks along +X, u = 0.75 along +Z, u = 0.25 along −Z, the left
/// and right edges along −X; the top row is the zenith (+Y) and the bottom row the nadir. A
/// `rotation_deg` turns the map about +Y (positive = counter-clockwise seen from above, i.e. a
/// feature seen along +X moves toward −Z).
#include <cstdint>
#include <string_view>
#include <vector>

#include <farm/base/math.h>
#include <farm/base/result.h>
#include <farm/render/image.h>

namespace farm::render {

/// A direction sampled from the environment.
struct EnvSample {
  Vec3f direction{0.0f, 1.0f, 0.0f};  ///< unit, world, pointing away from the scene
  Vec3f radiance{0.0f};               ///< linear RGB, W·sr⁻¹·m⁻² (scene units)
  float pdf = 0.0f;                   ///< solid-angle density of `direction`, > 0
};

/// A radiance map with piecewise-constant importance sampling (marginal over rows, conditional
/// over columns, weighted by luminance × sin θ so that the density is proportional to the
/// radiance per solid angle of each texel). Immutable after build(); const members are
/// thread-safe and allocate nothing.
class Environment {
 public:
  /// A uniform environment of radiance `rgb` (the furnace test's light).
  static Environment uniform(Vec3f rgb);
  /// From an equirectangular image (≥ 3 channels; channels beyond RGB ignored) times `scale`,
  /// turned by `rotation_deg` about +Y. Errors ("<context>") on an empty image, fewer than 3
  /// channels, a width ≠ 2 × height ± 1, or a negative / non-finite texel (naming the pixel).
  static Result<Environment> from_image(const Image& equirect, float scale, float rotation_deg,
                                        std::string_view context);

  /// Radiance arriving from direction `d` (unit, world): bilinear lookup of the map.
  [[nodiscard]] Vec3f eval(Vec3f d) const;
  /// Importance sample from two uniforms in [0, 1).
  [[nodiscard]] EnvSample sample(float u1, float u2) const;
  /// Solid-angle density that sample() returns direction `d` (0 where the map is black).
  [[nodiscard]] float pdf(Vec3f d) const;
  /// eval(d) and pdf(d) together (one map lookup): returns the radiance, sets `pdf_out`.
  [[nodiscard]] Vec3f eval_pdf(Vec3f d, float& pdf_out) const;
  /// Mean radiance over the sphere (∫ L dω / 4π), linear RGB.
  [[nodiscard]] Vec3f mean_radiance() const;
  [[nodiscard]] bool is_uniform() const { return uniform_; }

 private:
  bool uniform_ = true;
  Vec3f uniform_rgb_{0.0f};
  int width_ = 0, height_ = 0;
  float rotation_cos_ = 1.0f, rotation_sin_ = 0.0f;  ///< of rotation_deg about +Y
  std::vector<float> rgbx_;     ///< width × height × 4: RGB and a zero (one 16-byte load a texel)
  std::vector<float> row_cdf_;  ///< height + 1
  std::vector<float> col_cdf_;  ///< height × (width + 1)
  std::vector<float> texel_pdf_;  ///< width × height, density per unit (u, v) area of each cell
  /// Guide tables of the CDFs (row_cells_ + 1, and height × (col_cells_ + 1) entries): the
  /// search range of a uniform in each of `cells` equal bins, so sample() searches a few
  /// entries instead of the whole row.
  std::vector<std::uint32_t> row_guide_, col_guide_;
  int row_cells_ = 1, col_cells_ = 1;
  float func_integral_ = 0.0f;  ///< ∫∫ sampling function du dv; 0 for an all-black map
  Vec3f mean_{0.0f};
};

/// Parameters of the analytic clear-sky model.
struct SkyParams {
  double sun_elevation_deg = 45.0;  ///< above the horizon, [−10, 90]
  double sun_azimuth_deg = 0.0;     ///< from +Z toward +X (clockwise seen from above), [0, 360)
  double turbidity = 3.0;           ///< Linke-style turbidity, [1.7, 10]
  double ground_albedo = 0.3;       ///< [0, 1], fills the lower hemisphere
  double intensity = 1.0;           ///< radiance scale, > 0
};

/// The unit direction toward the sun (world) for elevation/azimuth as in SkyParams.
Vec3f sun_direction(double elevation_deg, double azimuth_deg);

/// Bakes the Preetham et al. (1999) "A Practical Analytic Model for Daylight" sky (Perez
/// luminance distribution with the paper's turbidity coefficients, zenith luminance and
/// chromaticity, CIE xyY → linear Rec.709 RGB) into an equirectangular image of `width` × width/2,
/// without the sun disc (the renderer's sun light adds it). Below the horizon: the horizon
/// colour times `ground_albedo`. Radiance scaled so that the zenith luminance is
/// `intensity` × (zenith luminance in kcd/m² / 10). Errors name the field out of range
/// ("<context>.turbidity", …).
Result<Image> preetham_sky(const SkyParams& params, int width, std::string_view context);

}  // namespace farm::render
