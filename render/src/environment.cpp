#include <farm/render/environment.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <fmt/format.h>

#include <farm/base/math.h>
#include <farm/base/result.h>

#include "fast_math.h"
#include "lanes.h"

namespace farm::render {
namespace {

constexpr float kPiF = static_cast<float>(kPi);
constexpr float kInv4PiF = static_cast<float>(1.0 / (4.0 * kPi));
constexpr float kInv2Pi2F = static_cast<float>(1.0 / (2.0 * kPi * kPi));
// The largest float below 1: keeps a CDF search inside the table for u = 1 − ε.
constexpr float kOneMinusEpsilon = 0x1.fffffep-1f;

// Rec.709 / sRGB luminance weights (the Y row of the linear Rec.709 → XYZ matrix).
constexpr double kLumR = 0.2126, kLumG = 0.7152, kLumB = 0.0722;

// Mean of the bilinear reconstruction over one texel, per axis: the texel itself weighs 3/4 and
// each neighbour 1/8. Sampling this instead of the raw texel makes the density positive wherever
// the bilinear eval() is, so light-only estimates stay unbiased without an ad-hoc floor.
constexpr double kKernelSelf = 0.75, kKernelSide = 0.125;

constexpr int kMaxSkyWidth = 16384;
// Perez' 1/cos θ term: θ is clamped to where cos θ ≥ this, so the horizon stays finite.
constexpr double kMinCosTheta = 1e-3;
// Radiance = XYZ (kcd/m²) × this × intensity: a clear zenith lands around 0.1–1.
constexpr double kSkyRadiancePerKcd = 0.1;

double luminance(double r, double g, double b) { return kLumR * r + kLumG * g + kLumB * b; }

// The number of guide cells for a CDF over n intervals: a power of two (so that u · cells and
// g / cells are exact in float) near n, capped so that a huge map's guide stays small.
int guide_cells(int n) {
  int g = 1;
  while (g < n && g < 1024) g *= 2;
  return g;
}

// guide[g] = the upper_bound position (into cdf[0..n]) of g / cells, for g = 0..cells. For u in
// [g / cells, (g + 1) / cells), upper_bound(u) lies in [guide[g], guide[g + 1]] (it is monotone
// in u), so searching that range alone returns exactly what a search over the whole table does.
void build_guide(const float* cdf, int n, int cells, std::uint32_t* guide) {
  for (int g = 0; g <= cells; ++g) {
    const float u = static_cast<float>(g) / static_cast<float>(cells);
    guide[g] = static_cast<std::uint32_t>(std::upper_bound(cdf, cdf + n + 1, u) - cdf);
  }
}

// Index i with cdf[i] ≤ u < cdf[i + 1] for u in [0, 1) = [0, cdf[n]); zero-width intervals are
// never returned because upper_bound skips them.
int find_interval_guided(const float* cdf, int n, const std::uint32_t* guide, int cells, float u) {
  const auto g = std::min(static_cast<int>(u * static_cast<float>(cells)), cells - 1);
  const float* it = std::upper_bound(cdf + guide[g], cdf + guide[g + 1], u);
  const auto i = static_cast<int>(it - cdf) - 1;
  return std::clamp(i, 0, n - 1);
}

// Bilinear lookup at continuous pixel coordinates (texel centres at +0.5): wraps in x (the map
// is periodic in azimuth) and clamps in y (the poles have no neighbour across). A texel is four
// floats (RGB and a zero), interpolated in four lanes with the scalar operations per channel.
Vec3f bilinear(const std::vector<float>& rgbx, int w, int h, float x_px, float y_px) {
  const float fx = x_px - 0.5f, fy = y_px - 0.5f;
  // fx, fy are in [−0.5, w], [−0.5, h] (map_pixel clamps them).
  int x0 = fast::floor_int(fx), y0 = fast::floor_int(fy);
  const float tx = fx - static_cast<float>(x0), ty = fy - static_cast<float>(y0);
  if (x0 < 0) x0 += w;
  if (x0 >= w) x0 -= w;
  const int x1 = x0 + 1 == w ? 0 : x0 + 1;
  const int y1 = std::clamp(y0 + 1, 0, h - 1);
  y0 = std::clamp(y0, 0, h - 1);
  auto texel = [&](int x, int y) {
    return load4(&rgbx[(static_cast<std::size_t>(y) * w + x) * 4]);
  };
  const F4 top = (1.0f - tx) * texel(x0, y0) + tx * texel(x1, y0);
  const F4 bottom = (1.0f - tx) * texel(x0, y1) + tx * texel(x1, y1);
  const F4 v = (1.0f - ty) * top + ty * bottom;
  return Vec3f(v[0], v[1], v[2]);
}

// Continuous pixel coordinates of a map-frame direction (the convention in environment.h).
// False for a non-finite direction.
bool map_pixel(Vec3f d_map, int w, int h, float& x_px, float& y_px) {
  const float u = 0.5f + fast::atan2(d_map.z, d_map.x) * (0.5f / kPiF);
  const float t = 0.5f - fast::asin(std::clamp(d_map.y, -1.0f, 1.0f)) / kPiF;  // 1 − v
  if (std::isnan(u) || std::isnan(t)) return false;
  x_px = std::clamp(u, 0.0f, 1.0f) * static_cast<float>(w);
  y_px = std::clamp(t, 0.0f, 1.0f) * static_cast<float>(h);
  return true;
}

// ∫ over the sphere of each row's bilinear hat function, in units of dt (pixel rows) × sin θ,
// θ = π t / h: the exact solid-angle weight of each row's texels under eval().
std::vector<double> row_hat_weights(int h) {
  const double k = kPi / h;
  auto sin_integral = [k](double a, double b) { return (std::cos(k * a) - std::cos(k * b)) / k; };
  std::vector<double> g(static_cast<std::size_t>(h), 0.0);
  g[0] += sin_integral(0.0, 0.5);
  g[h - 1] += sin_integral(h - 0.5, h);
  for (int s = 0; s + 1 < h; ++s) {
    const double a = s + 0.5, b = a + 1.0;
    // ∫_a^b (t − a) sin(kt) dt.
    const double up = -std::cos(k * b) / k + (std::sin(k * b) - std::sin(k * a)) / (k * k);
    g[s] += sin_integral(a, b) - up;
    g[s + 1] += up;
  }
  return g;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Environment

Environment Environment::uniform(Vec3f rgb) {
  Environment env;
  env.uniform_ = true;
  env.uniform_rgb_ = rgb;
  env.mean_ = rgb;
  return env;
}

Result<Environment> Environment::from_image(const Image& equirect, float scale, float rotation_deg,
                                            std::string_view context) {
  const std::string ctx(context);
  const int w = equirect.width, h = equirect.height, c = equirect.channels;
  if (w <= 0 || h <= 0)
    return fail(ctx, fmt::format("environment image is empty ({} × {} px)", w, h));
  if (c < 3)
    return fail(ctx, fmt::format("environment image has {} channel(s); RGB needs at least 3", c));
  if (std::abs(w - 2 * h) > 1)
    return fail(ctx, fmt::format("environment image is {} × {} px; an equirectangular map needs "
                                 "width = 2 × height ± 1",
                                 w, h));
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  if (equirect.pixels.size() != n * static_cast<std::size_t>(c))
    return fail(ctx, fmt::format("environment image holds {} values; {} × {} × {} needs {}",
                                 equirect.pixels.size(), w, h, c, n * c));
  if (!std::isfinite(scale) || scale < 0)
    return fail(ctx + ".scale", fmt::format("scale {} must be finite and ≥ 0", scale));
  if (!std::isfinite(rotation_deg))
    return fail(ctx + ".rotation_deg", fmt::format("rotation {} deg is not finite", rotation_deg));

  Environment env;
  env.uniform_ = false;
  env.width_ = w;
  env.height_ = h;
  const double rotation_rad = deg_to_rad(static_cast<double>(rotation_deg));
  env.rotation_cos_ = static_cast<float>(std::cos(rotation_rad));
  env.rotation_sin_ = static_cast<float>(std::sin(rotation_rad));

  env.rgbx_.assign(n * 4, 0.0f);
  std::vector<double> lum(n);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * w + x;
      for (int ch = 0; ch < 3; ++ch) {
        const float value = equirect.at(x, y, ch);
        if (!std::isfinite(value) || value < 0)
          return fail(ctx, fmt::format("texel ({}, {}) channel {} is {}; radiance must be finite "
                                       "and ≥ 0",
                                       x, y, ch, value));
        const float scaled = value * scale;
        if (!std::isfinite(scaled))
          return fail(ctx, fmt::format("texel ({}, {}) channel {} = {} overflows with scale {}", x,
                                       y, ch, value, scale));
        env.rgbx_[i * 4 + ch] = scaled;
      }
      lum[i] = luminance(env.rgbx_[i * 4], env.rgbx_[i * 4 + 1], env.rgbx_[i * 4 + 2]);
    }
  }

  // Mean radiance: the exact integral of the bilinear reconstruction. Each column's hat
  // integrates to 1/w in u; each row's hat to g[y] in t against sin θ.
  const std::vector<double> g = row_hat_weights(h);
  double mean[3] = {0.0, 0.0, 0.0};
  for (int y = 0; y < h; ++y) {
    double row[3] = {0.0, 0.0, 0.0};
    for (int x = 0; x < w; ++x)
      for (int ch = 0; ch < 3; ++ch)
        row[ch] += env.rgbx_[(static_cast<std::size_t>(y) * w + x) * 4 + ch];
    for (int ch = 0; ch < 3; ++ch) mean[ch] += g[y] * row[ch];
  }
  const double mean_norm = kPi / (2.0 * w * h);
  env.mean_ =
      Vec3f(static_cast<float>(mean[0] * mean_norm), static_cast<float>(mean[1] * mean_norm),
            static_cast<float>(mean[2] * mean_norm));

  // Sampling function f = (luminance filtered by the texel-mean kernel) × sin θ(row centre).
  std::vector<double> f(n);
  std::vector<double> row_sum(static_cast<std::size_t>(h), 0.0);
  for (int y = 0; y < h; ++y) {
    const double sin_theta = std::sin(kPi * (y + 0.5) / h);
    const int ys[3] = {std::max(y - 1, 0), y, std::min(y + 1, h - 1)};
    for (int x = 0; x < w; ++x) {
      const int xs[3] = {x == 0 ? w - 1 : x - 1, x, x + 1 == w ? 0 : x + 1};
      double sum = 0.0;
      for (int j = 0; j < 3; ++j) {
        const double ky = j == 1 ? kKernelSelf : kKernelSide;
        for (int i = 0; i < 3; ++i) {
          const double kx = i == 1 ? kKernelSelf : kKernelSide;
          sum += ky * kx * lum[static_cast<std::size_t>(ys[j]) * w + xs[i]];
        }
      }
      f[static_cast<std::size_t>(y) * w + x] = sum * sin_theta;
      row_sum[y] += sum * sin_theta;
    }
  }
  double total = 0.0;
  for (double r : row_sum) total += r;

  env.row_cdf_.assign(static_cast<std::size_t>(h) + 1, 0.0f);
  env.col_cdf_.assign(static_cast<std::size_t>(h) * (w + 1), 0.0f);
  env.texel_pdf_.assign(n, 0.0f);
  env.func_integral_ = static_cast<float>(total / static_cast<double>(n));
  // An all-black map keeps uniform tables (so a search is still well-defined) and a zero
  // integral, which sample() and pdf() read as "no light".
  const bool black = !(total > 0.0);
  double acc = 0.0;
  for (int y = 0; y < h; ++y) {
    acc += row_sum[y];
    env.row_cdf_[y + 1] =
        black ? static_cast<float>(y + 1) / static_cast<float>(h) : static_cast<float>(acc / total);
    float* cdf = &env.col_cdf_[static_cast<std::size_t>(y) * (w + 1)];
    double col_acc = 0.0;
    for (int x = 0; x < w; ++x) {
      const double fx = f[static_cast<std::size_t>(y) * w + x];
      col_acc += fx;
      cdf[x + 1] = row_sum[y] > 0.0 ? static_cast<float>(col_acc / row_sum[y])
                                    : static_cast<float>(x + 1) / static_cast<float>(w);
      if (!black)
        env.texel_pdf_[static_cast<std::size_t>(y) * w + x] =
            static_cast<float>(fx * static_cast<double>(n) / total);
    }
    cdf[w] = 1.0f;
  }
  env.row_cdf_[h] = 1.0f;
  env.row_cells_ = guide_cells(h);
  env.col_cells_ = guide_cells(w);
  env.row_guide_.assign(static_cast<std::size_t>(env.row_cells_) + 1, 0u);
  env.col_guide_.assign(static_cast<std::size_t>(h) * (env.col_cells_ + 1), 0u);
  build_guide(env.row_cdf_.data(), h, env.row_cells_, env.row_guide_.data());
  for (int y = 0; y < h; ++y)
    build_guide(&env.col_cdf_[static_cast<std::size_t>(y) * (w + 1)], w, env.col_cells_,
                &env.col_guide_[static_cast<std::size_t>(y) * (env.col_cells_ + 1)]);
  return env;
}

Vec3f Environment::eval(Vec3f d) const {
  if (uniform_) return uniform_rgb_;
  // map_from_world = rotation_y(−rotation).
  const Vec3f d_map(rotation_cos_ * d.x - rotation_sin_ * d.z, d.y,
                    rotation_sin_ * d.x + rotation_cos_ * d.z);
  float x_px = 0.0f, y_px = 0.0f;
  if (!map_pixel(d_map, width_, height_, x_px, y_px)) return Vec3f(0.0f);
  return bilinear(rgbx_, width_, height_, x_px, y_px);
}

EnvSample Environment::sample(float u1, float u2) const {
  u1 = std::clamp(u1, 0.0f, kOneMinusEpsilon);
  u2 = std::clamp(u2, 0.0f, kOneMinusEpsilon);
  EnvSample s;
  if (uniform_) {
    const float y = 1.0f - 2.0f * u1;
    const float r = std::sqrt(std::max(0.0f, 1.0f - y * y));
    float sin_phi, cos_phi;
    fast::sincos_turns(u2, sin_phi, cos_phi);
    s.direction = Vec3f(r * cos_phi, y, r * sin_phi);
    s.radiance = uniform_rgb_;
    s.pdf = kInv4PiF;
    return s;
  }
  if (!(func_integral_ > 0.0f)) return s;  // all black: pdf 0, radiance 0

  // u1 picks the row on the marginal, u2 the column on that row's conditional.
  const int y = find_interval_guided(row_cdf_.data(), height_, row_guide_.data(), row_cells_, u1);
  const float dv = (u1 - row_cdf_[y]) / (row_cdf_[y + 1] - row_cdf_[y]);
  const float* cdf = &col_cdf_[static_cast<std::size_t>(y) * (width_ + 1)];
  const int x = find_interval_guided(
      cdf, width_, &col_guide_[static_cast<std::size_t>(y) * (col_cells_ + 1)], col_cells_, u2);
  const float du = (u2 - cdf[x]) / (cdf[x + 1] - cdf[x]);

  const float x_px = static_cast<float>(x) + std::min(du, kOneMinusEpsilon);
  const float y_px = static_cast<float>(y) + std::min(dv, kOneMinusEpsilon);
  // θ = π y_px / h, φ = 2π x_px / w − π, as turns.
  float sin_theta, cos_theta, sin_phi, cos_phi;
  fast::sincos_turns(0.5f * y_px / static_cast<float>(height_), sin_theta, cos_theta);
  fast::sincos_turns(x_px / static_cast<float>(width_) - 0.5f, sin_phi, cos_phi);
  const Vec3f d_map(sin_theta * cos_phi, cos_theta, sin_theta * sin_phi);
  // world_from_map = rotation_y(+rotation).
  s.direction = Vec3f(rotation_cos_ * d_map.x + rotation_sin_ * d_map.z, d_map.y,
                      -rotation_sin_ * d_map.x + rotation_cos_ * d_map.z);
  // The same bilinear value eval(direction) returns, without the round trip through atan2.
  s.radiance = bilinear(rgbx_, width_, height_, x_px, y_px);
  // The density of the sampled cell: equal to pdf(direction) except within rounding of a cell
  // edge. At the exact pole (sin θ = 0) the solid-angle density is unbounded; report 0 so the
  // caller discards that measure-zero sample.
  s.pdf = sin_theta > 0.0f
              ? texel_pdf_[static_cast<std::size_t>(y) * width_ + x] * kInv2Pi2F / sin_theta
              : 0.0f;
  return s;
}

float Environment::pdf(Vec3f d) const {
  if (uniform_) return kInv4PiF;
  if (!(func_integral_ > 0.0f)) return 0.0f;
  const Vec3f d_map(rotation_cos_ * d.x - rotation_sin_ * d.z, d.y,
                    rotation_sin_ * d.x + rotation_cos_ * d.z);
  float x_px = 0.0f, y_px = 0.0f;
  if (!map_pixel(d_map, width_, height_, x_px, y_px)) return 0.0f;
  const int x = std::min(static_cast<int>(x_px), width_ - 1);
  const int y = std::min(static_cast<int>(y_px), height_ - 1);
  const float cos_theta = std::clamp(d_map.y, -1.0f, 1.0f);
  const float sin_theta = std::sqrt(std::max(0.0f, 1.0f - cos_theta * cos_theta));
  if (!(sin_theta > 0.0f)) return 0.0f;
  return texel_pdf_[static_cast<std::size_t>(y) * width_ + x] * kInv2Pi2F / sin_theta;
}

Vec3f Environment::eval_pdf(Vec3f d, float& pdf_out) const {
  if (uniform_) {
    pdf_out = kInv4PiF;
    return uniform_rgb_;
  }
  pdf_out = 0.0f;
  const Vec3f d_map(rotation_cos_ * d.x - rotation_sin_ * d.z, d.y,
                    rotation_sin_ * d.x + rotation_cos_ * d.z);
  float x_px = 0.0f, y_px = 0.0f;
  if (!map_pixel(d_map, width_, height_, x_px, y_px)) return Vec3f(0.0f);
  if (func_integral_ > 0.0f) {
    const int x = std::min(static_cast<int>(x_px), width_ - 1);
    const int y = std::min(static_cast<int>(y_px), height_ - 1);
    const float cos_theta = std::clamp(d_map.y, -1.0f, 1.0f);
    const float sin_theta = std::sqrt(std::max(0.0f, 1.0f - cos_theta * cos_theta));
    if (sin_theta > 0.0f)
      pdf_out = texel_pdf_[static_cast<std::size_t>(y) * width_ + x] * kInv2Pi2F / sin_theta;
  }
  return bilinear(rgbx_, width_, height_, x_px, y_px);
}

Vec3f Environment::mean_radiance() const { return mean_; }

// ---------------------------------------------------------------------------------------------
// Sun and sky

Vec3f sun_direction(double elevation_deg, double azimuth_deg) {
  const double e = deg_to_rad(elevation_deg), a = deg_to_rad(azimuth_deg);
  return Vec3f(static_cast<float>(std::cos(e) * std::sin(a)), static_cast<float>(std::sin(e)),
               static_cast<float>(std::cos(e) * std::cos(a)));
}

namespace {

// Preetham, Shirley, Smits 1999, appendix A.2: Perez coefficients A..E = m[i][0]·T + m[i][1].
constexpr double kPerezY[5][2] = {
    {0.1787, -1.4630}, {-0.3554, 0.4275}, {-0.0227, 5.3251}, {0.1206, -2.5771}, {-0.0670, 0.3703}};
constexpr double kPerezX[5][2] = {{-0.0193, -0.2592},
                                  {-0.0665, 0.0008},
                                  {-0.0004, 0.2125},
                                  {-0.0641, -0.8989},
                                  {-0.0033, 0.0452}};
constexpr double kPerezYc[5][2] = {{-0.0167, -0.2608},
                                   {-0.0950, 0.0092},
                                   {-0.0079, 0.2102},
                                   {-0.0441, -1.6537},
                                   {-0.0109, 0.0529}};
// Zenith chromaticity: [T² T 1] · m · [θs³ θs² θs 1]ᵀ.
constexpr double kZenithX[3][4] = {{0.00166, -0.00375, 0.00209, 0.0},
                                   {-0.02903, 0.06377, -0.03202, 0.00394},
                                   {0.11693, -0.21196, 0.06052, 0.25886}};
constexpr double kZenithYc[3][4] = {{0.00275, -0.00610, 0.00317, 0.0},
                                    {-0.04214, 0.08970, -0.04153, 0.00516},
                                    {0.15346, -0.26756, 0.06670, 0.26688}};
// CIE XYZ → linear Rec.709 / sRGB primaries, D65 white (IEC 61966-2-1, Lindbloom's digits).
constexpr double kXyzToRgb[3][3] = {{3.2404542, -1.5371385, -0.4985314},
                                    {-0.9692660, 1.8760108, 0.0415560},
                                    {0.0556434, -0.2040259, 1.0572252}};

struct Perez {
  double a, b, c, d, e;
};

Perez perez_coefficients(const double (&m)[5][2], double t) {
  return {m[0][0] * t + m[0][1], m[1][0] * t + m[1][1], m[2][0] * t + m[2][1],
          m[3][0] * t + m[3][1], m[4][0] * t + m[4][1]};
}

// F(θ, γ) = (1 + A e^{B / cos θ}) (1 + C e^{D γ} + E cos² γ).
double perez(const Perez& p, double cos_theta, double gamma, double cos_gamma) {
  return (1.0 + p.a * std::exp(p.b / cos_theta)) *
         (1.0 + p.c * std::exp(p.d * gamma) + p.e * cos_gamma * cos_gamma);
}

double zenith_chromaticity(const double (&m)[3][4], double t, double theta_s) {
  const double tv[3] = {t * t, t, 1.0};
  const double sv[4] = {theta_s * theta_s * theta_s, theta_s * theta_s, theta_s, 1.0};
  double sum = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 4; ++j) sum += tv[i] * m[i][j] * sv[j];
  return sum;
}

struct SkyModel {
  Perez lum, cx, cy;      // Perez coefficients of Y, x, y
  double zenith[3];       // Y (kcd/m²), x, y at the zenith
  double denominator[3];  // F(0, θs) of Y, x, y
  double sun[3];          // unit direction to the (clamped) sun
  double scale;           // intensity × kSkyRadiancePerKcd
};

SkyModel sky_model(const SkyParams& p) {
  SkyModel m{};
  const double t = p.turbidity;
  // A sun below the horizon is evaluated at the horizon: the model was fitted for θs ≤ 90° only
  // (tan χ and the chromaticity polynomials leave their range beyond it).
  const double elevation_rad = deg_to_rad(std::max(p.sun_elevation_deg, 0.0));
  const double theta_s = kPi / 2 - elevation_rad;
  const double azimuth_rad = deg_to_rad(p.sun_azimuth_deg);
  m.sun[0] = std::cos(elevation_rad) * std::sin(azimuth_rad);
  m.sun[1] = std::sin(elevation_rad);
  m.sun[2] = std::cos(elevation_rad) * std::cos(azimuth_rad);
  m.lum = perez_coefficients(kPerezY, t);
  m.cx = perez_coefficients(kPerezX, t);
  m.cy = perez_coefficients(kPerezYc, t);
  const double chi = (4.0 / 9.0 - t / 120.0) * (kPi - 2.0 * theta_s);
  m.zenith[0] = (4.0453 * t - 4.9710) * std::tan(chi) - 0.2155 * t + 2.4192;
  m.zenith[1] = zenith_chromaticity(kZenithX, t, theta_s);
  m.zenith[2] = zenith_chromaticity(kZenithYc, t, theta_s);
  const double cos_s = std::cos(theta_s);
  m.denominator[0] = perez(m.lum, 1.0, theta_s, cos_s);
  m.denominator[1] = perez(m.cx, 1.0, theta_s, cos_s);
  m.denominator[2] = perez(m.cy, 1.0, theta_s, cos_s);
  m.scale = p.intensity * kSkyRadiancePerKcd;
  return m;
}

// Linear Rec.709 radiance toward unit direction d (d.y ≥ 0 expected; lower directions read as
// the horizon). Negative (out-of-gamut) components are clamped to 0: the sky is an emitter and a
// negative radiance would subtract light.
void sky_rgb(const SkyModel& m, const double d[3], double rgb[3]) {
  const double cos_theta = std::max(d[1], kMinCosTheta);
  const double cos_gamma =
      std::clamp(d[0] * m.sun[0] + d[1] * m.sun[1] + d[2] * m.sun[2], -1.0, 1.0);
  const double gamma = std::acos(cos_gamma);
  const double big_y =
      std::max(0.0, m.zenith[0] * perez(m.lum, cos_theta, gamma, cos_gamma) / m.denominator[0]);
  const double x = m.zenith[1] * perez(m.cx, cos_theta, gamma, cos_gamma) / m.denominator[1];
  const double y = m.zenith[2] * perez(m.cy, cos_theta, gamma, cos_gamma) / m.denominator[2];
  if (!(y > 0.0)) {
    rgb[0] = rgb[1] = rgb[2] = 0.0;
    return;
  }
  const double xyz[3] = {x / y * big_y, big_y, (1.0 - x - y) / y * big_y};
  for (int i = 0; i < 3; ++i) {
    const double v = kXyzToRgb[i][0] * xyz[0] + kXyzToRgb[i][1] * xyz[1] + kXyzToRgb[i][2] * xyz[2];
    rgb[i] = std::isfinite(v) ? std::max(v, 0.0) * m.scale : 0.0;
  }
}

Status validate(const SkyParams& p, int width, const std::string& ctx) {
  if (!(p.sun_elevation_deg >= -10.0 && p.sun_elevation_deg <= 90.0))
    return fail(ctx + ".sun_elevation_deg",
                fmt::format("sun elevation {} deg is outside [-10, 90]", p.sun_elevation_deg));
  if (!(p.sun_azimuth_deg >= 0.0 && p.sun_azimuth_deg < 360.0))
    return fail(ctx + ".sun_azimuth_deg",
                fmt::format("sun azimuth {} deg is outside [0, 360)", p.sun_azimuth_deg));
  if (!(p.turbidity >= 1.7 && p.turbidity <= 10.0))
    return fail(ctx + ".turbidity", fmt::format("turbidity {} is outside [1.7, 10]", p.turbidity));
  if (!(p.ground_albedo >= 0.0 && p.ground_albedo <= 1.0))
    return fail(ctx + ".ground_albedo",
                fmt::format("ground albedo {} is outside [0, 1]", p.ground_albedo));
  if (!(std::isfinite(p.intensity) && p.intensity > 0.0))
    return fail(ctx + ".intensity",
                fmt::format("intensity {} must be finite and > 0", p.intensity));
  if (width < 8 || width > kMaxSkyWidth || width % 2 != 0)
    return fail(ctx + ".width",
                fmt::format("width {} px must be even and in [8, {}]", width, kMaxSkyWidth));
  return Ok{};
}

}  // namespace

Result<Image> preetham_sky(const SkyParams& params, int width, std::string_view context) {
  const std::string ctx(context);
  if (Status s = validate(params, width, ctx); !s) return s.error();
  const SkyModel model = sky_model(params);
  const int height = width / 2;
  Image image(width, height, 3);

  // Below the horizon every row of a column is that column's horizon colour × albedo.
  std::vector<double> horizon(static_cast<std::size_t>(width) * 3);
  for (int x = 0; x < width; ++x) {
    const double phi = 2.0 * kPi * ((x + 0.5) / width - 0.5);
    const double d[3] = {std::cos(phi), 0.0, std::sin(phi)};
    sky_rgb(model, d, &horizon[static_cast<std::size_t>(x) * 3]);
  }
  for (int y = 0; y < height; ++y) {
    const double theta = kPi * (y + 0.5) / height;
    const double sin_theta = std::sin(theta), cos_theta = std::cos(theta);
    for (int x = 0; x < width; ++x) {
      double rgb[3];
      if (cos_theta >= 0.0) {
        const double phi = 2.0 * kPi * ((x + 0.5) / width - 0.5);
        const double d[3] = {sin_theta * std::cos(phi), cos_theta, sin_theta * std::sin(phi)};
        sky_rgb(model, d, rgb);
      } else {
        for (int c = 0; c < 3; ++c)
          rgb[c] = horizon[static_cast<std::size_t>(x) * 3 + c] * params.ground_albedo;
      }
      for (int c = 0; c < 3; ++c) image.at(x, y, c) = static_cast<float>(rgb[c]);
    }
  }
  return image;
}

}  // namespace farm::render
