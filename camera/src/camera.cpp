#include <farm/camera/camera.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>

#include <fmt/format.h>

#include <farm/base/check.h>
#include <farm/base/math.h>
#include <farm/base/result.h>

namespace farm::camera {
namespace {

constexpr int kMaxResolutionPx = 16384;
// Longest focal length, in multiples of the image's larger side: a field of view of 0.57°, a
// 2400 mm lens on a full-frame sensor.
constexpr double kMaxFocalPerSide = 100.0;

// Newton on the 2-D distortion map: quadratic convergence takes a handful of steps from the
// distorted point; the cap only matters for pathological coefficients.
constexpr int kUndistortMaxIterations = 100;
constexpr int kUndistortMaxHalvings = 40;
// Accepted residual |distort(x) − target|∞ in normalised coordinates (the contract in camera.h).
constexpr double kUndistortTolerance = 1e-12;
// Iterations stop early below this residual: polishing past the acceptance threshold keeps the
// pixel → ray → pixel round trip at the 1e-10 px level.
constexpr double kUndistortPolish = 1e-15;

// The fold check samples r_d(r) with this many steps per farthest-corner radius. A fold narrower
// than one step (1/4096 of the image half-diagonal) moves pixels by well under a pixel.
constexpr int kFoldStepsPerCornerRadius = 4096;
// Monotonic mappings grow like r⁷ or r³, so they reach the corner within a few corner radii; the
// cap bounds the scan for any coefficients.
constexpr int kFoldMaxSteps = 64 * kFoldStepsPerCornerRadius;

// look_at: eye and target closer than this are the same point; a view direction whose sine with
// +Y is below this has no well-defined roll reference.
constexpr double kMinViewDistanceM = 1e-9;
constexpr double kMinSinToUp = 1e-6;

// Below this rotation angle θ/sin θ and the Rodrigues coefficients use their Taylor series
// (truncation ≈ θ⁴/100 < 1e-18).
constexpr double kSmallAngleRad = 1e-4;

bool finite(Vec3 v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

// 1 + k1 r² + k2 r⁴ + k3 r⁶ (as cv::projectPoints groups it).
double radial_factor(const Distortion& d, double r2) {
  return 1 + d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
}

// Jacobian of Distortion::distort at xy: {∂xd/∂x, ∂xd/∂y (= ∂yd/∂x), ∂yd/∂y}.
std::array<double, 3> distort_jacobian(const Distortion& d, Vec2 xy) {
  const double x = xy.x, y = xy.y;
  const double r2 = x * x + y * y;
  const double c = radial_factor(d, r2);
  const double dc = d.k1 + 2 * d.k2 * r2 + 3 * d.k3 * r2 * r2;  // ∂c/∂(r²)
  const double jxx = c + 2 * x * x * dc + 2 * d.p1 * y + 6 * d.p2 * x;
  const double jxy = 2 * x * y * dc + 2 * d.p1 * x + 2 * d.p2 * y;
  const double jyy = c + 2 * y * y * dc + 6 * d.p1 * y + 2 * d.p2 * x;
  return {jxx, jxy, jyy};
}

double max_abs(Vec2 v) { return std::max(std::abs(v.x), std::abs(v.y)); }

// Row i, column j of a column-major GLM matrix.
double at(const Mat3& m, int i, int j) { return m[j][i]; }

Status check_finite(double v, const std::string& field, std::string_view what) {
  if (!std::isfinite(v)) return fail(field, fmt::format("{} {} must be finite", what, v));
  return Ok{};
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Distortion

Vec2 Distortion::distort(Vec2 xy) const {
  // Term for term the expression of cvProjectPoints2Internal (rational and thin-prism terms 0).
  const double x = xy.x, y = xy.y;
  const double r2 = x * x + y * y;
  const double cdist = radial_factor(*this, r2);
  const double a1 = 2 * x * y;
  const double a2 = r2 + 2 * x * x;
  const double a3 = r2 + 2 * y * y;
  return {x * cdist + p1 * a1 + p2 * a2, y * cdist + p1 * a3 + p2 * a1};
}

std::optional<Vec2> Distortion::undistort(Vec2 distorted) const {
  if (!std::isfinite(distorted.x) || !std::isfinite(distorted.y)) return std::nullopt;
  if (is_zero()) return distorted;
  Vec2 x = distorted;
  Vec2 residual = distort(x) - distorted;
  double err = max_abs(residual);
  for (int it = 0; it < kUndistortMaxIterations && err > kUndistortPolish; ++it) {
    const auto [jxx, jxy, jyy] = distort_jacobian(*this, x);
    const double det = jxx * jyy - jxy * jxy;
    if (!std::isfinite(det) || det == 0) return std::nullopt;
    const Vec2 step{(jyy * residual.x - jxy * residual.y) / det,
                    (jxx * residual.y - jxy * residual.x) / det};
    // Backtracking keeps Newton from jumping across a fold; no decrease at all means the
    // residual is at rounding level (or the iteration is stuck), and the test below decides.
    bool improved = false;
    double t = 1.0;
    for (int h = 0; h < kUndistortMaxHalvings; ++h, t *= 0.5) {
      const Vec2 candidate = x - t * step;
      const Vec2 r = distort(candidate) - distorted;
      const double e = max_abs(r);
      if (e < err) {
        x = candidate;
        residual = r;
        err = e;
        improved = true;
        break;
      }
    }
    if (!improved) break;
  }
  if (!(err <= kUndistortTolerance)) return std::nullopt;
  // A root where the map is not locally orientation-preserving lies beyond a fold: the pixel
  // is not the image of that direction in a real lens.
  const auto [jxx, jxy, jyy] = distort_jacobian(*this, x);
  if (!(jxx * jyy - jxy * jxy > 0)) return std::nullopt;
  return x;
}

// ---------------------------------------------------------------------------------------------
// Intrinsics

Result<Intrinsics> Intrinsics::from_focal_mm(double focal_mm, double sensor_width_mm, int width_px,
                                             int height_px, Vec2 principal_offset_px) {
  if (!std::isfinite(focal_mm) || focal_mm <= 0) {
    return fail("camera.focal_mm", fmt::format("focal length {} mm must be > 0", focal_mm));
  }
  if (!std::isfinite(sensor_width_mm) || sensor_width_mm <= 0) {
    return fail("camera.sensor_width_mm",
                fmt::format("sensor width {} mm must be > 0", sensor_width_mm));
  }
  if (!std::isfinite(principal_offset_px.x) || !std::isfinite(principal_offset_px.y)) {
    return fail("camera.principal_offset_px",
                fmt::format("principal point offset ({}, {}) px must be finite",
                            principal_offset_px.x, principal_offset_px.y));
  }
  Intrinsics in;
  in.width_px = width_px;
  in.height_px = height_px;
  in.fx_px = focal_mm / sensor_width_mm * width_px;
  in.fy_px = in.fx_px;
  in.cx_px = 0.5 * width_px + principal_offset_px.x;
  in.cy_px = 0.5 * height_px + principal_offset_px.y;
  if (Status s = in.validate("camera"); !s) return s.error();
  return in;
}

Status Intrinsics::validate(std::string_view context) const {
  const std::string ctx(context);
  if (width_px <= 0 || width_px > kMaxResolutionPx) {
    return fail(ctx + ".width_px",
                fmt::format("width {} px must be in (0, {}]", width_px, kMaxResolutionPx));
  }
  if (height_px <= 0 || height_px > kMaxResolutionPx) {
    return fail(ctx + ".height_px",
                fmt::format("height {} px must be in (0, {}]", height_px, kMaxResolutionPx));
  }
  const double max_focal = kMaxFocalPerSide * std::max(width_px, height_px);
  for (const auto& [value, name] : {std::pair{fx_px, "fx_px"}, std::pair{fy_px, "fy_px"}}) {
    if (Status s = check_finite(value, ctx + "." + name, "focal length"); !s) return s;
    if (value <= 0) {
      return fail(ctx + "." + name, fmt::format("focal length {} px must be > 0", value));
    }
    if (value > max_focal) {
      return fail(
          ctx + "." + name,
          fmt::format("focal length {} px is more than {} × the image's larger side ({} px)", value,
                      kMaxFocalPerSide, max_focal));
    }
  }
  if (Status s = check_finite(cx_px, ctx + ".cx_px", "principal point"); !s) return s;
  if (Status s = check_finite(cy_px, ctx + ".cy_px", "principal point"); !s) return s;
  // The principal point lies within one image size of the image (an off-axis lens shifts it;
  // farther than that is a unit or sign mistake).
  for (const auto& [value, size, name] :
       {std::tuple{cx_px, width_px, "cx_px"}, std::tuple{cy_px, height_px, "cy_px"}}) {
    if (value < -size || value > 2.0 * size) {
      return fail(ctx + "." + name,
                  fmt::format("principal point {} px is outside [−{}, {}] (one image size around "
                              "the image)",
                              value, size, 2 * size));
    }
  }
  const Distortion& d = distortion;
  for (const auto& [value, name] :
       {std::pair{d.k1, "k1"}, std::pair{d.k2, "k2"}, std::pair{d.p1, "p1"}, std::pair{d.p2, "p2"},
        std::pair{d.k3, "k3"}}) {
    if (Status s = check_finite(value, ctx + ".distortion." + name, "coefficient"); !s) return s;
  }

  // With no negative radial coefficient r_d' = 1 + 3k1 r² + 5k2 r⁴ + 7k3 r⁶ ≥ 1 everywhere.
  if (d.k1 >= 0 && d.k2 >= 0 && d.k3 >= 0) return Ok{};
  // The radial map must be strictly increasing over every radius the image shows. The farthest
  // corner has distorted radius rc; scanning until both r ≥ rc and r_d(r) ≥ rc covers barrel
  // (r_d < r, the corner's undistorted radius is beyond rc) and pincushion lenses alike.
  double rc = 0;
  for (double u : {0.0, static_cast<double>(width_px)}) {
    for (double v : {0.0, static_cast<double>(height_px)}) {
      rc = std::max(rc, std::hypot((u - cx_px) / fx_px, (v - cy_px) / fy_px));
    }
  }
  const double dr = rc / kFoldStepsPerCornerRadius;
  double prev_rd = 0;
  for (int i = 1; i <= kFoldMaxSteps; ++i) {
    const double r = i * dr;
    const double r2 = r * r;
    const double rd = r * radial_factor(d, r2);
    const double slope = 1 + 3 * d.k1 * r2 + 5 * d.k2 * r2 * r2 + 7 * d.k3 * r2 * r2 * r2;
    if (!(slope > 0) || !(rd > prev_rd)) {
      return fail(ctx + ".distortion",
                  fmt::format("radial distortion (k1 = {}, k2 = {}, k3 = {}) folds the image: "
                              "r_d(r) stops increasing at r = {:.6g} (r_d = {:.6g}) before the "
                              "farthest image corner (normalised radius {:.6g})",
                              d.k1, d.k2, d.k3, r, rd, rc));
    }
    if (r >= rc && rd >= rc) return Ok{};
    prev_rd = rd;
  }
  return fail(ctx + ".distortion",
              fmt::format("radial distortion (k1 = {}, k2 = {}, k3 = {}) compresses the image: "
                          "r_d reaches only {:.6g} at r = {:.6g}, short of the farthest corner "
                          "(normalised radius {:.6g})",
                          d.k1, d.k2, d.k3, prev_rd, kFoldMaxSteps * dr, rc));
}

Mat3 Intrinsics::K() const {
  Mat3 k(0.0);
  k[0][0] = fx_px;
  k[1][1] = fy_px;
  k[2][0] = cx_px;
  k[2][1] = cy_px;
  k[2][2] = 1.0;
  return k;
}

double Intrinsics::hfov_deg() const {
  return rad_to_deg(std::atan(cx_px / fx_px) + std::atan((width_px - cx_px) / fx_px));
}

// ---------------------------------------------------------------------------------------------
// Pose

Result<Pose> Pose::look_at(Vec3 eye, Vec3 target, double roll_deg) {
  if (!finite(eye)) {
    return fail("look_at.eye",
                fmt::format("eye ({}, {}, {}) m must be finite", eye.x, eye.y, eye.z));
  }
  if (!finite(target)) {
    return fail("look_at.target",
                fmt::format("target ({}, {}, {}) m must be finite", target.x, target.y, target.z));
  }
  if (!std::isfinite(roll_deg)) {
    return fail("look_at.roll_deg", fmt::format("roll {} deg must be finite", roll_deg));
  }
  const Vec3 view = target - eye;
  const double distance = glm::length(view);
  if (!(distance > kMinViewDistanceM)) {
    return fail("look_at.target",
                fmt::format("target ({}, {}, {}) m coincides with eye ({}, {}, {}) m", target.x,
                            target.y, target.z, eye.x, eye.y, eye.z));
  }
  const Vec3 z = view / distance;
  const Vec3 right = glm::cross(z, Vec3(0, 1, 0));  // x_cam before roll; |right| = sin(z, +Y)
  const double sin_to_up = glm::length(right);
  if (!(sin_to_up > kMinSinToUp)) {
    return fail("look_at.target",
                fmt::format("view direction ({:.6g}, {:.6g}, {:.6g}) from eye to target is "
                            "parallel to world up +Y, so image up is undefined",
                            z.x, z.y, z.z));
  }
  const Vec3 x0 = right / sin_to_up;
  const Vec3 y0 = glm::cross(z, x0);  // x × y = z (right-handed); y points down in the image
  // Positive roll turns x_cam toward y_cam (clockwise on screen, since y is down).
  const double roll = deg_to_rad(roll_deg);
  const double c = std::cos(roll), s = std::sin(roll);
  const Vec3 x = c * x0 + s * y0;
  const Vec3 y = -s * x0 + c * y0;
  Pose p;
  for (int j = 0; j < 3; ++j) {  // the rows of camera_from_world are the camera axes in world
    p.camera_from_world_R[j][0] = x[j];
    p.camera_from_world_R[j][1] = y[j];
    p.camera_from_world_R[j][2] = z[j];
  }
  p.camera_from_world_t = -(p.camera_from_world_R * eye);
  return p;
}

Vec3 Pose::center_world() const {
  return -(glm::transpose(camera_from_world_R) * camera_from_world_t);
}

Vec3 Pose::rvec() const {
  const Mat3& r = camera_from_world_R;
  // v = 2 sin θ · axis, from the antisymmetric part; cos θ from the trace.
  const Vec3 v{at(r, 2, 1) - at(r, 1, 2), at(r, 0, 2) - at(r, 2, 0), at(r, 1, 0) - at(r, 0, 1)};
  const double s = 0.5 * glm::length(v);
  const double c = 0.5 * (at(r, 0, 0) + at(r, 1, 1) + at(r, 2, 2) - 1.0);
  const double theta = std::atan2(s, c);
  if (c > 0) {
    // θ < π/2: v / (2 sin θ) is well conditioned; θ / sin θ by its series near 0.
    const double theta_over_sin =
        theta < kSmallAngleRad ? 1.0 + theta * theta / 6.0 : theta / std::sin(theta);
    return 0.5 * theta_over_sin * v;
  }
  // θ ≥ π/2: sin θ vanishes at π, so take the axis from the symmetric part,
  // (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·a·aᵀ, using its largest column, and the sign from v.
  int k = 0;
  for (int i = 1; i < 3; ++i) {
    if (at(r, i, i) > at(r, k, k)) k = i;
  }
  Vec3 col;
  for (int i = 0; i < 3; ++i) {
    col[i] = 0.5 * (at(r, i, k) + at(r, k, i)) - (i == k ? c : 0.0);
  }
  Vec3 axis = glm::normalize(col);
  if (glm::dot(axis, v) < 0) axis = -axis;
  return theta * axis;
}

Pose Pose::from_rvec_tvec(Vec3 rvec, Vec3 tvec) {
  const double theta = glm::length(rvec);
  // R = I + A·[r]× + B·[r]×², A = sin θ / θ, B = (1 − cos θ) / θ² = 2 sin²(θ/2) / θ².
  double a = 1.0, b = 0.5;
  if (theta < kSmallAngleRad) {
    a = 1.0 - theta * theta / 6.0;
    b = 0.5 - theta * theta / 24.0;
  } else {
    const double h = std::sin(0.5 * theta) / theta;
    a = std::sin(theta) / theta;
    b = 2.0 * h * h;
  }
  const Mat3 cross = cross_matrix(rvec);
  Pose p;
  p.camera_from_world_R = Mat3(1.0) + a * cross + b * (cross * cross);
  p.camera_from_world_t = tvec;
  return p;
}

// ---------------------------------------------------------------------------------------------
// Camera and projection

Projected Camera::project(Vec3 world) const {
  const Vec3 cam = pose.camera_from_world_R * world + pose.camera_from_world_t;
  Projected p;
  p.depth_m = cam.z;
  p.in_front = cam.z > 0;
  // As cv::projectPoints: a point in the camera plane (z = 0) is divided by 1.
  const double inv_z = cam.z != 0 ? 1.0 / cam.z : 1.0;
  const Vec2 d = intrinsics.distortion.distort({cam.x * inv_z, cam.y * inv_z});
  p.pixel = {d.x * intrinsics.fx_px + intrinsics.cx_px, d.y * intrinsics.fy_px + intrinsics.cy_px};
  p.in_frame = p.in_front && p.pixel.x >= 0 && p.pixel.x < intrinsics.width_px && p.pixel.y >= 0 &&
               p.pixel.y < intrinsics.height_px;
  return p;
}

std::optional<Vec3> Camera::ray_world(Vec2 pixel) const {
  const Vec2 distorted{(pixel.x - intrinsics.cx_px) / intrinsics.fx_px,
                       (pixel.y - intrinsics.cy_px) / intrinsics.fy_px};
  const std::optional<Vec2> xy = intrinsics.distortion.undistort(distorted);
  if (!xy) return std::nullopt;
  const Vec3 dir_cam = glm::normalize(Vec3(xy->x, xy->y, 1.0));
  return glm::transpose(pose.camera_from_world_R) * dir_cam;
}

Status ProjectJob::validate() const {
  if (camera == nullptr) return fail("project_job.camera", "no camera given");
  if (out.size() != points_world.size()) {
    return fail("project_job.out",
                fmt::format("{} output slots for {} points", out.size(), points_world.size()));
  }
  if (Status s = camera->intrinsics.validate("project_job.camera.intrinsics"); !s) return s;
  for (int i = 0; i < 3; ++i) {
    if (!finite(camera->pose.camera_from_world_R[i]) ||
        !std::isfinite(camera->pose.camera_from_world_t[i])) {
      return fail("project_job.camera.pose", "camera_from_world R or t is not finite");
    }
  }
  return Ok{};
}

void ProjectJob::run() const {
  FARM_CHECK(camera != nullptr && out.size() == points_world.size(),
             fmt::format("ProjectJob::run without validate(): camera {}, {} outputs for {} points",
                         camera != nullptr ? "set" : "null", out.size(), points_world.size()));
  for (std::size_t i = 0; i < points_world.size(); ++i) out[i] = camera->project(points_world[i]);
}

}  // namespace farm::camera
