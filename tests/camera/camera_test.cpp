// The camera model against OpenCV (cv::projectPoints, cv::undistortPoints, cv::Rodrigues,
// cv::FileStorage) and against its own analytic invariants.
//
// One pixel convention throughout: our image coordinates are continuous with pixel centres at
// integer + 0.5, K is written in those coordinates, and cv::projectPoints with that same K returns
// our pixels exactly (no ±0.5 anywhere in these comparisons).

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <farm/base/io.h>
#include <farm/base/math.h>
#include <farm/base/rng.h>
#include <farm/camera/camera.h>

namespace farm::camera {
namespace {

// ---------------------------------------------------------------------------------------------
// Tolerances of the camera tests, in one place.

constexpr double kRoundTripPx = 1e-4;       ///< pixel → ray → point → pixel
constexpr double kOpenCvPx = 1e-6;          ///< Camera::project vs cv::projectPoints
constexpr double kOpenCvNormalised = 1e-6;  ///< undistort vs cv::undistortPoints
constexpr double kAnalyticPx = 1e-9;        ///< closed-form image positions
constexpr double kRotationEntry = 1e-14;    ///< rotation matrices computed two ways
constexpr double kRvecRad = 1e-12;          ///< rvec(from_rvec_tvec(r)) − r
constexpr double kOpenCvRvecRad = 1e-9;  ///< vs cv::Rodrigues R → rvec, θ ∈ [1e-3, π − 1e-3]
constexpr double kUndistortResidual = 1e-12;  ///< the contract of Distortion::undistort

// ---------------------------------------------------------------------------------------------
// Helpers

cv::Matx33d cv_k(const Intrinsics& in) {
  return {in.fx_px, 0, in.cx_px, 0, in.fy_px, in.cy_px, 0, 0, 1};
}

cv::Mat cv_dist(const Distortion& d) {
  return (cv::Mat_<double>(1, 5) << d.k1, d.k2, d.p1, d.p2, d.k3);
}

cv::Vec3d cv_vec(Vec3 v) { return {v.x, v.y, v.z}; }

Vec3 unit_vector(Pcg32& rng) {
  for (;;) {
    const Vec3 v{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
    const double n = glm::length(v);
    if (n > 0.1 && n <= 1) return v / n;
  }
}

// Typical lens distortion of real cameras.
Distortion typical_distortion(Pcg32& rng) {
  return {rng.uniform(-0.2, 0.1), rng.uniform(-0.05, 0.05), rng.uniform(-1e-3, 1e-3),
          rng.uniform(-1e-3, 1e-3), rng.uniform(-0.01, 0.01)};
}

// A random valid look-at camera: 24–85 mm on a 36 mm sensor, a few resolutions, a jittered
// principal point, distance 2–8 m, elevation ±60°, roll ±30°.
Camera random_camera(Pcg32& rng, bool distorted) {
  const int sizes[][2] = {{320, 240}, {640, 480}, {1280, 720}};
  for (;;) {
    const auto& size = sizes[rng.below(3)];
    Result<Intrinsics> in = Intrinsics::from_focal_mm(rng.uniform(24, 85), 36, size[0], size[1],
                                                      {rng.uniform(-8, 8), rng.uniform(-8, 8)});
    EXPECT_TRUE(in.ok());
    if (!in.ok()) return {};
    if (distorted) in->distortion = typical_distortion(rng);
    if (!in->validate().ok()) continue;  // a rare fold with a wide lens: draw again
    const Vec3 target{rng.uniform(-1, 1), rng.uniform(0, 2), rng.uniform(-1, 1)};
    const double distance = rng.uniform(2, 8);
    const double az = rng.uniform(-kPi, kPi);
    const double el = deg_to_rad(rng.uniform(-60, 60));
    const Vec3 eye = target + distance * Vec3(std::cos(el) * std::sin(az), std::sin(el),
                                              std::cos(el) * std::cos(az));
    Result<Pose> pose = Pose::look_at(eye, target, rng.uniform(-30, 30));
    EXPECT_TRUE(pose.ok());
    if (!pose.ok()) return {};
    return {*in, *pose};
  }
}

Vec3 optical_axis_world(const Pose& p) {
  const Mat3& r = p.camera_from_world_R;
  return {r[0][2], r[1][2], r[2][2]};  // row 2 of camera_from_world
}

double max_abs_diff(const Mat3& a, const cv::Mat& b) {
  double m = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m = std::max(m, std::abs(a[j][i] - b.at<double>(i, j)));
  }
  return m;
}

double max_abs_diff(const Mat3& a, const Mat3& b) {
  double m = 0;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) m = std::max(m, std::abs(a[j][i] - b[j][i]));
  }
  return m;
}

std::string g17(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void report(std::string_view what, double value) {
  std::cout << "[ measured ] " << what << " = " << value << "\n";
  ::testing::Test::RecordProperty(std::string(what), std::to_string(value));
}

// A unique temporary file for the running test.
std::filesystem::path temp_file(std::string_view extension) {
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return std::filesystem::path(::testing::TempDir()) /
         ("farm_camera_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" +
          std::to_string(::getpid()) + std::string(extension));
}

// Expects an error whose context is exactly `context` and whose message contains `needle`.
template <class T>
void expect_error(const Result<T>& r, std::string_view context, std::string_view needle) {
  ASSERT_FALSE(r.ok()) << "expected an error at " << context;
  EXPECT_EQ(r.error().context, context) << r.error().what();
  EXPECT_NE(r.error().message.find(needle), std::string::npos)
      << "'" << needle << "' not in: " << r.error().what();
}

Intrinsics lens(double focal_mm, int w = 320, int h = 240) {
  Result<Intrinsics> in = Intrinsics::from_focal_mm(focal_mm, 36, w, h);
  EXPECT_TRUE(in.ok());
  return in.ok() ? *in : Intrinsics{};
}

// ---------------------------------------------------------------------------------------------
// Intrinsics

TEST(IntrinsicsTest, FromFocalMm50mmFullFrame) {
  Result<Intrinsics> in = Intrinsics::from_focal_mm(50, 36, 320, 240);
  ASSERT_TRUE(in.ok()) << in.error().what();
  EXPECT_NEAR(in->fx_px, 444.44, 0.005);
  EXPECT_DOUBLE_EQ(in->fx_px, 50.0 / 36.0 * 320.0);
  EXPECT_EQ(in->fy_px, in->fx_px);
  EXPECT_EQ(in->cx_px, 160.0);
  EXPECT_EQ(in->cy_px, 120.0);
  EXPECT_TRUE(in->distortion.is_zero());
  EXPECT_NEAR(in->hfov_deg(), rad_to_deg(2 * std::atan(18.0 / 50.0)), 1e-12);
}

TEST(IntrinsicsTest, FromFocalMmAppliesPrincipalOffset) {
  Result<Intrinsics> in = Intrinsics::from_focal_mm(35, 36, 640, 480, {3.5, -2.25});
  ASSERT_TRUE(in.ok()) << in.error().what();
  EXPECT_EQ(in->cx_px, 323.5);
  EXPECT_EQ(in->cy_px, 237.75);
  // Off-centre: the two half-angles differ but still add up to the edge-to-edge angle.
  EXPECT_NEAR(in->hfov_deg(),
              rad_to_deg(std::atan(323.5 / in->fx_px) + std::atan(316.5 / in->fx_px)), 1e-12);
}

TEST(IntrinsicsTest, FromFocalMmRejectsBadLens) {
  expect_error(Intrinsics::from_focal_mm(0, 36, 320, 240), "camera.focal_mm", "0 mm must be > 0");
  expect_error(Intrinsics::from_focal_mm(-5, 36, 320, 240), "camera.focal_mm", "-5");
  expect_error(Intrinsics::from_focal_mm(50, -1, 320, 240), "camera.sensor_width_mm", "-1");
  expect_error(Intrinsics::from_focal_mm(50, 36, 0, 240), "camera.width_px", "width 0 px");
  expect_error(Intrinsics::from_focal_mm(50, 36, 320, 240, {std::nan(""), 0}),
               "camera.principal_offset_px", "finite");
}

TEST(IntrinsicsTest, KIsColumnMajorWithPrincipalPointInThirdColumn) {
  Intrinsics in = lens(50);
  in.fy_px = 450;
  in.cy_px = 119;
  const Mat3 k = in.K();
  EXPECT_EQ(k[0][0], in.fx_px);
  EXPECT_EQ(k[1][1], 450.0);
  EXPECT_EQ(k[2][0], 160.0);
  EXPECT_EQ(k[2][1], 119.0);
  EXPECT_EQ(k[2][2], 1.0);
  EXPECT_EQ(k[0][1], 0.0);
  EXPECT_EQ(k[1][0], 0.0);
  EXPECT_EQ(k[0][2], 0.0);
  EXPECT_EQ(k[1][2], 0.0);
  // K · (x, y, 1) is the pixel of a normalised point.
  const Vec3 px = k * Vec3(0.1, -0.2, 1);
  EXPECT_NEAR(px.x, 160 + 0.1 * in.fx_px, 1e-12);
  EXPECT_NEAR(px.y, 119 - 0.2 * 450, 1e-12);
}

TEST(IntrinsicsTest, ValidateRejectsBadFocal) {
  Intrinsics in = lens(50);
  in.fx_px = 0;
  expect_error(in.validate(), "camera.fx_px", "focal length 0 px must be > 0");
  in.fx_px = -3;
  expect_error(in.validate(), "camera.fx_px", "focal length -3 px must be > 0");
  in.fx_px = 400;
  in.fy_px = -1;
  expect_error(in.validate("clips[3].camera"), "clips[3].camera.fy_px", "-1");
  // Absurd but finite values are refused too (issue 18: fx = 1e308 was accepted).
  in.fy_px = 400;
  in.fx_px = 1e308;
  expect_error(in.validate(), "camera.fx_px", "more than 100 × the image's larger side");
  in.fx_px = 100.0 * 320;  // the longest lens is fine
  EXPECT_TRUE(in.validate());
  in.cx_px = 1e9;
  expect_error(in.validate(), "camera.cx_px", "principal point 1000000000 px is outside");
}

TEST(IntrinsicsTest, ValidateRejectsBadResolution) {
  Intrinsics in = lens(50);
  in.width_px = 0;
  expect_error(in.validate(), "camera.width_px", "width 0 px");
  in.width_px = 20000;
  expect_error(in.validate(), "camera.width_px", "width 20000 px");
  in.width_px = 16385;
  expect_error(in.validate(), "camera.width_px", "16385");
  in.width_px = 16384;
  in.cx_px = 8192;
  EXPECT_TRUE(in.validate().ok());
  in.height_px = -2;
  expect_error(in.validate(), "camera.height_px", "height -2 px");
}

TEST(IntrinsicsTest, ValidateRejectsNonFinite) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  Intrinsics in = lens(50);
  in.fx_px = nan;
  expect_error(in.validate(), "camera.fx_px", "nan");
  in = lens(50);
  in.cy_px = inf;
  expect_error(in.validate(), "camera.cy_px", "inf");
  in = lens(50);
  in.distortion.k2 = nan;
  expect_error(in.validate(), "camera.distortion.k2", "nan");
}

TEST(IntrinsicsTest, ValidateRejectsFoldingDistortion) {
  // k1 = −0.6: r_d = r − 0.6 r³ peaks at r = 1/√1.8, r_d = 0.4969. An 18 mm lens (corner at
  // normalised radius 1.25) would need r_d to reach 1.25: the image folds.
  Intrinsics wide = lens(18);
  wide.distortion.k1 = -0.6;
  expect_error(wide.validate(), "camera.distortion", "folds");
  expect_error(wide.validate(), "camera.distortion", "-0.6");

  // The same coefficient on a lens whose corner stays inside the monotonic part is fine: the
  // check is about the radii the image shows. The corner is 200 px from the centre.
  const double r_peak_d = 2.0 / (3.0 * std::sqrt(1.8));
  Intrinsics tele = lens(50);
  tele.distortion.k1 = -0.6;
  tele.fx_px = tele.fy_px = 200 / (r_peak_d - 0.005);
  EXPECT_TRUE(tele.validate().ok()) << tele.validate().error().what();
  tele.fx_px = tele.fy_px = 200 / (r_peak_d + 0.005);
  expect_error(tele.validate(), "camera.distortion", "folds");

  // Pincushion that turns over: r_d = r(1 + 0.3 r² − 0.5 r⁴) has r_d' = 0 at r = 0.915 < 1.25.
  Intrinsics turning = lens(18);
  turning.distortion = {0.3, -0.5, 0, 0, 0};
  expect_error(turning.validate(), "camera.distortion", "folds");

  // Typical moderate barrel distortion on a normal lens validates.
  Intrinsics normal = lens(35, 640, 480);
  normal.distortion = {-0.2, 0.05, 1e-3, -5e-4, -0.01};
  EXPECT_TRUE(normal.validate().ok()) << normal.validate().error().what();
}

// ---------------------------------------------------------------------------------------------
// Distortion

TEST(DistortionTest, ZeroIsIdentity) {
  const Distortion d;
  EXPECT_TRUE(d.is_zero());
  const Vec2 p{0.3, -0.7};
  EXPECT_EQ(d.distort(p), p);
  ASSERT_TRUE(d.undistort(p).has_value());
  EXPECT_EQ(*d.undistort(p), p);
}

TEST(DistortionTest, DistortMatchesCvProjectPointsInNormalisedCoordinates) {
  // With K = I and the identity pose, cv::projectPoints returns distorted normalised points.
  Pcg32 rng(hash_mix({11}));
  double worst = 0;
  for (int c = 0; c < 20; ++c) {
    const Distortion d = typical_distortion(rng);
    std::vector<cv::Point3d> pts;
    for (int i = 0; i < 100; ++i)
      pts.emplace_back(rng.uniform(-0.8, 0.8), rng.uniform(-0.6, 0.6), 1);
    std::vector<cv::Point2d> cv_out;
    cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), cv::Matx33d::eye(), cv_dist(d),
                      cv_out);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Vec2 ours = d.distort({pts[i].x, pts[i].y});
      worst = std::max({worst, std::abs(ours.x - cv_out[i].x), std::abs(ours.y - cv_out[i].y)});
    }
  }
  report("max |distort - cv::projectPoints(K = I)| (normalised)", worst);
  EXPECT_LT(worst, 1e-15);
}

TEST(DistortionTest, UndistortInvertsDistort) {
  Pcg32 rng(hash_mix({12}));
  double worst_residual = 0, worst_x = 0;
  for (int c = 0; c < 50; ++c) {
    const Distortion d = typical_distortion(rng);
    for (int i = 0; i < 100; ++i) {
      const Vec2 x{rng.uniform(-0.8, 0.8), rng.uniform(-0.6, 0.6)};
      const Vec2 xd = d.distort(x);
      const std::optional<Vec2> back = d.undistort(xd);
      ASSERT_TRUE(back.has_value()) << "x = (" << x.x << ", " << x.y << ")";
      const Vec2 res = d.distort(*back) - xd;
      worst_residual = std::max({worst_residual, std::abs(res.x), std::abs(res.y)});
      worst_x = std::max({worst_x, std::abs(back->x - x.x), std::abs(back->y - x.y)});
    }
  }
  report("max undistort residual", worst_residual);
  report("max |undistort(distort(x)) - x|", worst_x);
  EXPECT_LE(worst_residual, kUndistortResidual);
  EXPECT_LT(worst_x, 1e-11);
}

TEST(DistortionTest, UndistortAgreesWithCvUndistortPoints) {
  Pcg32 rng(hash_mix({13}));
  double worst = 0;
  for (int c = 0; c < 20; ++c) {
    const Camera cam = random_camera(rng, /*distorted=*/true);
    const Intrinsics& in = cam.intrinsics;
    std::vector<cv::Point2d> px;
    for (int i = 0; i < 200; ++i) {
      px.emplace_back(rng.uniform(0, in.width_px), rng.uniform(0, in.height_px));
    }
    // OpenCV's default is 5 fixed-point iterations; let it converge.
    std::vector<cv::Point2d> cv_out;
    cv::undistortPoints(
        px, cv_out, cv_k(in), cv_dist(in.distortion), cv::noArray(), cv::noArray(),
        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 500, 1e-13));
    for (std::size_t i = 0; i < px.size(); ++i) {
      const Vec2 xd{(px[i].x - in.cx_px) / in.fx_px, (px[i].y - in.cy_px) / in.fy_px};
      const std::optional<Vec2> ours = in.distortion.undistort(xd);
      ASSERT_TRUE(ours.has_value());
      worst = std::max({worst, std::abs(ours->x - cv_out[i].x), std::abs(ours->y - cv_out[i].y)});
    }
  }
  report("max |undistort - cv::undistortPoints| (normalised)", worst);
  EXPECT_LT(worst, kOpenCvNormalised);
}

TEST(DistortionTest, UndistortFailsBeyondTheFold) {
  // r_d = r − 0.6 r³ never exceeds 0.4969: a distorted radius of 0.6 has no preimage.
  const Distortion d{-0.6, 0, 0, 0, 0};
  EXPECT_FALSE(d.undistort({0.6, 0}).has_value());
  EXPECT_FALSE(d.undistort({0.45, 0.3}).has_value());
  const std::optional<Vec2> inside = d.undistort({0.3, 0});
  ASSERT_TRUE(inside.has_value());
  EXPECT_LT(inside->x, 1 / std::sqrt(1.8));  // the root on the monotonic branch
  EXPECT_NEAR(d.distort(*inside).x, 0.3, kUndistortResidual);
  EXPECT_FALSE(d.undistort({std::nan(""), 0}).has_value());
}

// ---------------------------------------------------------------------------------------------
// Pose

TEST(PoseTest, LookAtTargetProjectsToPrincipalPoint) {
  Pcg32 rng(hash_mix({21}));
  for (int c = 0; c < 100; ++c) {
    const Camera cam = random_camera(rng, /*distorted=*/true);
    // random_camera's target is not stored; recover it along the axis and check both ways.
    const Vec3 eye = cam.pose.center_world();
    const Vec3 target = eye + 3.7 * optical_axis_world(cam.pose);
    const Projected p = cam.project(target);
    EXPECT_NEAR(p.pixel.x, cam.intrinsics.cx_px, kAnalyticPx);
    EXPECT_NEAR(p.pixel.y, cam.intrinsics.cy_px, kAnalyticPx);
    EXPECT_NEAR(p.depth_m, 3.7, 1e-12);
  }
  const Vec3 eye{1, 2, 3}, target{-0.5, 0.9, -2};
  Result<Pose> pose = Pose::look_at(eye, target, 17);
  ASSERT_TRUE(pose.ok());
  const Camera cam{lens(35), *pose};
  const Projected p = cam.project(target);
  EXPECT_NEAR(p.pixel.x, 160, kAnalyticPx);
  EXPECT_NEAR(p.pixel.y, 120, kAnalyticPx);
  EXPECT_NEAR(p.depth_m, glm::length(target - eye), 1e-12);
  EXPECT_TRUE(p.in_front);
  EXPECT_TRUE(p.in_frame);
}

TEST(PoseTest, LookAtIsARightHandedRotationCentredAtEye) {
  Pcg32 rng(hash_mix({22}));
  for (int c = 0; c < 100; ++c) {
    const Vec3 eye{rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-5, 5)};
    const Vec3 target = eye + rng.uniform(0.5, 10) * unit_vector(rng);
    Result<Pose> pose = Pose::look_at(eye, target, rng.uniform(-180, 180));
    ASSERT_TRUE(pose.ok()) << pose.error().what();
    const Mat3& r = pose->camera_from_world_R;
    EXPECT_LT(max_abs_diff(glm::transpose(r) * r, Mat3(1.0)), 1e-15);
    EXPECT_NEAR(glm::determinant(r), 1.0, 1e-15);
    const Vec3 c_world = pose->center_world();
    EXPECT_LT(glm::length(c_world - eye), 1e-13);
    EXPECT_LT(glm::length(optical_axis_world(*pose) - glm::normalize(target - eye)), 1e-15);
  }
}

TEST(PoseTest, LookAtWorldUpAppearsUpInTheImage) {
  const Vec3 target{0.2, 1.0, -0.3};
  for (double el : {-70.0, -20.0, 0.0, 10.0, 45.0, 80.0}) {
    for (double az : {-150.0, -90.0, 0.0, 33.0, 120.0, 180.0}) {
      const double e = deg_to_rad(el), a = deg_to_rad(az);
      const Vec3 eye =
          target + 4.0 * Vec3(std::cos(e) * std::sin(a), std::sin(e), std::cos(e) * std::cos(a));
      Result<Pose> pose = Pose::look_at(eye, target);
      ASSERT_TRUE(pose.ok()) << pose.error().what();
      const Camera cam{lens(50), *pose};
      // A point above the target is straight above the principal point in the image.
      const Projected up = cam.project(target + Vec3(0, 0.1, 0));
      EXPECT_LT(up.pixel.y, 120 - 1) << "el " << el << " az " << az;
      EXPECT_NEAR(up.pixel.x, 160, kAnalyticPx) << "el " << el << " az " << az;
      // x_cam is horizontal: image rows are level.
      const Mat3& r = pose->camera_from_world_R;
      EXPECT_NEAR(r[1][0], 0.0, 1e-15);  // row 0 (x_cam), world Y component
    }
  }
  // Looking along −Z from +Z: world +X is image right, world +Y is image up.
  Result<Pose> front = Pose::look_at({0, 1, 5}, {0, 1, 0});
  ASSERT_TRUE(front.ok());
  const Camera cam{lens(50), *front};
  EXPECT_GT(cam.project({0.5, 1, 0}).pixel.x, 160 + 1);
  EXPECT_LT(cam.project({0, 1.5, 0}).pixel.y, 120 - 1);
}

TEST(PoseTest, PositiveRollRotatesTheSceneCounterClockwise) {
  // The point to the right of the target sits on the principal row at roll 0. With roll θ it is
  // seen at image angle +θ counter-clockwise (measured with image up positive), i.e. moved up.
  for (double roll : {-40.0, -5.0, 10.0, 30.0, 90.0, 135.0}) {
    Result<Pose> pose = Pose::look_at({0, 1, 5}, {0, 1, 0}, roll);
    ASSERT_TRUE(pose.ok());
    const Camera cam{lens(50), *pose};
    const Vec2 p = cam.project({0.5, 1, 0}).pixel - Vec2(160, 120);
    EXPECT_NEAR(rad_to_deg(std::atan2(-p.y, p.x)), roll, 1e-9) << "roll " << roll;
    if (roll > 0 && roll < 180) {
      EXPECT_LT(p.y, 0) << "roll " << roll;
    }
    // x_cam turns toward y_cam: the camera's rolled x axis has a component along its unrolled y.
    Result<Pose> level = Pose::look_at({0, 1, 5}, {0, 1, 0});
    const Mat3& r = pose->camera_from_world_R;
    const Mat3& r0 = level->camera_from_world_R;
    const Vec3 x{r[0][0], r[1][0], r[2][0]}, y0{r0[0][1], r0[1][1], r0[2][1]};
    EXPECT_NEAR(glm::dot(x, y0), std::sin(deg_to_rad(roll)), 1e-15);
  }
}

TEST(PoseTest, LookAtRejectsDegenerateViews) {
  expect_error(Pose::look_at({1, 2, 3}, {1, 2, 3}), "look_at.target", "coincides with eye");
  expect_error(Pose::look_at({0, 5, 0}, {0, 0, 0}), "look_at.target", "parallel to world up");
  expect_error(Pose::look_at({0, -5, 0}, {0, 0, 0}), "look_at.target", "parallel to world up");
  expect_error(Pose::look_at({std::nan(""), 0, 0}, {0, 0, 0}), "look_at.eye", "finite");
  expect_error(Pose::look_at({0, 0, 5}, {0, 0, 0}, std::numeric_limits<double>::infinity()),
               "look_at.roll_deg", "finite");
  // Almost straight down is still a camera.
  EXPECT_TRUE(Pose::look_at({0, 5, 0}, {0.001, 0, 0}).ok());
}

TEST(PoseTest, RodriguesMatchesCvRodriguesAtAllAnglesIncludingNearZeroAndPi) {
  const double angles[] = {0,    1e-12,      1e-9,       1e-6,       1e-5,        9.9e-5,
                           1e-4, 1e-3,       0.1,        1.0,        kPi / 2,     2.0,
                           3.0,  kPi - 1e-3, kPi - 1e-6, kPi - 1e-9, kPi - 1e-12, kPi};
  Pcg32 rng(hash_mix({23}));
  double worst_r_cv = 0, worst_rvec = 0, worst_cv_rvec = 0, worst_cv_consumes = 0;
  for (double angle : angles) {
    for (int k = 0; k < 25; ++k) {
      const Vec3 r = angle * unit_vector(rng);
      const Mat3 ours = Pose::from_rvec_tvec(r, {}).camera_from_world_R;
      cv::Mat r_cv;
      cv::Rodrigues(cv_vec(r), r_cv);
      worst_r_cv = std::max(worst_r_cv, max_abs_diff(ours, r_cv));

      Pose p;
      p.camera_from_world_R = ours;
      const Vec3 back = p.rvec();
      const double err = angle < kPi ? glm::length(back - r)
                                     : std::min(glm::length(back - r), glm::length(back + r));
      worst_rvec = std::max(worst_rvec, err);
      EXPECT_LT(err, kRvecRad) << "angle " << angle;

      // OpenCV turns our rvec back into the same matrix.
      cv::Mat r_from_ours;
      cv::Rodrigues(cv_vec(back), r_from_ours);
      worst_cv_consumes = std::max(worst_cv_consumes, max_abs_diff(ours, r_from_ours));

      // cv::Rodrigues' own R → rvec is exact only away from 0 and π (it returns 0 below
      // θ ≈ 1e-5 and uses acos near π); compare where it is.
      if (angle >= 1e-3 && angle <= kPi - 1e-3) {
        cv::Vec3d rv_cv;
        cv::Rodrigues(r_cv, rv_cv);
        worst_cv_rvec =
            std::max(worst_cv_rvec, glm::length(back - Vec3(rv_cv[0], rv_cv[1], rv_cv[2])));
      }
    }
  }
  report("max |from_rvec_tvec R - cv::Rodrigues R|", worst_r_cv);
  report("max |rvec(R(r)) - r| (rad)", worst_rvec);
  report("max |rvec - cv::Rodrigues rvec| (rad, 1e-3..pi-1e-3)", worst_cv_rvec);
  report("max |cv::Rodrigues(our rvec) - R|", worst_cv_consumes);
  EXPECT_LT(worst_r_cv, kRotationEntry);
  EXPECT_LT(worst_cv_consumes, kRotationEntry);
  EXPECT_LT(worst_cv_rvec, kOpenCvRvecRad);
}

TEST(PoseTest, RvecOfLookAtReproducesTheRotation) {
  Pcg32 rng(hash_mix({24}));
  for (int c = 0; c < 200; ++c) {
    const Camera cam = random_camera(rng, false);
    const Pose back = Pose::from_rvec_tvec(cam.pose.rvec(), cam.pose.camera_from_world_t);
    EXPECT_LT(max_abs_diff(back.camera_from_world_R, cam.pose.camera_from_world_R), 1e-14);
  }
}

// ---------------------------------------------------------------------------------------------
// Camera

TEST(CameraTest, JointOnOpticalAxisProjectsToPrincipalPoint) {
  Pcg32 rng(hash_mix({31}));
  for (int c = 0; c < 100; ++c) {
    const Camera cam = random_camera(rng, /*distorted=*/true);
    for (double depth : {0.1, 1.0, 7.5, 250.0}) {
      const Vec3 joint = cam.pose.center_world() + depth * optical_axis_world(cam.pose);
      const Projected p = cam.project(joint);
      EXPECT_NEAR(p.pixel.x, cam.intrinsics.cx_px, kAnalyticPx);
      EXPECT_NEAR(p.pixel.y, cam.intrinsics.cy_px, kAnalyticPx);
      EXPECT_NEAR(p.depth_m, depth, 1e-12 * depth);
      EXPECT_TRUE(p.in_frame);
    }
  }
}

TEST(CameraTest, PixelRayPointPixelRoundTripCoversTheWholeImage) {
  const Distortion cases[] = {
      {},                                // pinhole
      {-0.2, 0.05, 1e-3, -5e-4, -0.01},  // barrel
      {0.1, -0.01, -8e-4, 6e-4, 0.002},  // pincushion
      {-0.12, 0.0, 0.0, 0.0, 0.0},       // k1 only
  };
  Result<Pose> pose = Pose::look_at({2.5, 1.6, 3.0}, {0, 1, 0}, 12);
  ASSERT_TRUE(pose.ok());
  double worst = 0, worst_unit = 0;
  for (const Distortion& d : cases) {
    Camera cam{lens(35, 640, 480), *pose};
    cam.intrinsics.cx_px += 3.25;
    cam.intrinsics.cy_px -= 1.5;
    cam.intrinsics.distortion = d;
    ASSERT_TRUE(cam.intrinsics.validate().ok()) << cam.intrinsics.validate().error().what();
    const Vec3 axis = optical_axis_world(cam.pose);
    const int nu = 40, nv = 30;  // the grid includes the four corners and all edges
    for (int j = 0; j <= nv; ++j) {
      for (int i = 0; i <= nu; ++i) {
        const Vec2 px{640.0 * i / nu, 480.0 * j / nv};
        const std::optional<Vec3> ray = cam.ray_world(px);
        ASSERT_TRUE(ray.has_value()) << px.x << ", " << px.y;
        worst_unit = std::max(worst_unit, std::abs(glm::length(*ray) - 1));
        for (double depth : {0.3, 2.5, 60.0}) {
          const Vec3 point = cam.pose.center_world() + (depth / glm::dot(*ray, axis)) * *ray;
          const Projected p = cam.project(point);
          EXPECT_NEAR(p.depth_m, depth, 1e-12 * depth);
          const double err = glm::length(p.pixel - px);
          worst = std::max(worst, err);
          EXPECT_LT(err, kRoundTripPx)
              << "pixel (" << px.x << ", " << px.y << ") depth " << depth << " k1 " << d.k1;
        }
      }
    }
  }
  report("max pixel -> ray -> point -> pixel error (px)", worst);
  EXPECT_LT(worst_unit, 1e-15);
}

TEST(CameraTest, ProjectAgreesWithCvProjectPoints) {
  Pcg32 rng(hash_mix({32}));
  double worst = 0;
  for (int c = 0; c < 60; ++c) {
    const Camera cam = random_camera(rng, /*distorted=*/true);
    const Mat3& r = cam.pose.camera_from_world_R;
    const Vec3& t = cam.pose.camera_from_world_t;
    // Points in front of the camera, spread over (and a little beyond) the field of view.
    std::vector<Vec3> world;
    std::vector<cv::Point3d> cv_world;
    for (int i = 0; i < 200; ++i) {
      const double z = rng.uniform(0.2, 30);
      const Vec3 cam_pt{rng.uniform(-0.6, 0.6) * z, rng.uniform(-0.45, 0.45) * z, z};
      const Vec3 w = glm::transpose(r) * (cam_pt - t);
      world.push_back(w);
      cv_world.emplace_back(w.x, w.y, w.z);
    }
    std::vector<cv::Point2d> cv_px;
    cv::projectPoints(cv_world, cv_vec(cam.pose.rvec()), cv_vec(t), cv_k(cam.intrinsics),
                      cv_dist(cam.intrinsics.distortion), cv_px);
    for (std::size_t i = 0; i < world.size(); ++i) {
      const Projected p = cam.project(world[i]);
      ASSERT_TRUE(p.in_front);
      worst = std::max({worst, std::abs(p.pixel.x - cv_px[i].x), std::abs(p.pixel.y - cv_px[i].y)});
    }
  }
  report("max |Camera::project - cv::projectPoints| (px)", worst);
  EXPECT_LT(worst, kOpenCvPx);
}

TEST(CameraTest, InFrontAndInFrameFlags) {
  // Identity pose, f = 128 px: X = ±1.25 at Z = 1 lands exactly on the image edges u = 0, 320.
  Camera cam{lens(50), Pose{}};
  cam.intrinsics.fx_px = cam.intrinsics.fy_px = 128;
  const Projected left = cam.project({-1.25, 0, 1});
  EXPECT_EQ(left.pixel.x, 0.0);
  EXPECT_TRUE(left.in_front);
  EXPECT_TRUE(left.in_frame);  // u = 0 is the left edge of pixel 0
  const Projected right = cam.project({1.25, 0, 1});
  EXPECT_EQ(right.pixel.x, 320.0);
  EXPECT_FALSE(right.in_frame);  // u = width is outside ([0, width))
  const Projected top = cam.project({0, -120.0 / 128.0, 1});
  EXPECT_EQ(top.pixel.y, 0.0);
  EXPECT_TRUE(top.in_frame);
  const Projected behind = cam.project({0, 0, -2});
  EXPECT_FALSE(behind.in_front);
  EXPECT_FALSE(behind.in_frame);
  EXPECT_EQ(behind.depth_m, -2.0);
  // The centre of pixel (0, 0) is at (0.5, 0.5).
  const std::optional<Vec3> ray = cam.ray_world({0.5, 0.5});
  ASSERT_TRUE(ray.has_value());
  const Projected centre = cam.project(*ray * 3.0);
  EXPECT_NEAR(centre.pixel.x, 0.5, kAnalyticPx);
  EXPECT_NEAR(centre.pixel.y, 0.5, kAnalyticPx);
}

TEST(CameraTest, RayWorldFailsWhereTheLensHasNoPreimage) {
  Camera cam{lens(50), Pose{}};
  cam.intrinsics.distortion.k1 = -0.6;  // r_d ≤ 0.497 → at most 221 px from the centre
  EXPECT_TRUE(cam.ray_world({160 + 150, 120}).has_value());
  EXPECT_FALSE(cam.ray_world({160 + 250, 120}).has_value());
}

TEST(CameraProjectJobTest, ValidateRejectsBadInputs) {
  const Camera cam{lens(50), Pose{}};
  std::vector<Vec3> pts(4, Vec3(0, 0, 2));
  std::vector<Projected> out(3);
  ProjectJob job{nullptr, pts, out};
  expect_error(job.validate(), "project_job.camera", "no camera");
  job.camera = &cam;
  expect_error(job.validate(), "project_job.out", "3 output slots for 4 points");
  out.resize(4);
  job.out = out;
  EXPECT_TRUE(job.validate().ok());
  Camera bad = cam;
  bad.intrinsics.fx_px = -1;
  job.camera = &bad;
  expect_error(job.validate(), "project_job.camera.intrinsics.fx_px", "-1");
  bad = cam;
  bad.pose.camera_from_world_t.y = std::nan("");
  expect_error(job.validate(), "project_job.camera.pose", "not finite");
}

TEST(CameraProjectJobTest, RunMatchesProjectPointByPoint) {
  Pcg32 rng(hash_mix({33}));
  const Camera cam = random_camera(rng, /*distorted=*/true);
  std::vector<Vec3> pts;
  for (int i = 0; i < 500; ++i) {
    pts.emplace_back(rng.uniform(-3, 3), rng.uniform(-1, 3), rng.uniform(-3, 3));
  }
  std::vector<Projected> out(pts.size());
  const ProjectJob job{&cam, pts, out};
  ASSERT_TRUE(job.validate().ok());
  job.run();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Projected p = cam.project(pts[i]);
    EXPECT_EQ(out[i].pixel, p.pixel);
    EXPECT_EQ(out[i].depth_m, p.depth_m);
    EXPECT_EQ(out[i].in_front, p.in_front);
    EXPECT_EQ(out[i].in_frame, p.in_frame);
  }
}

// ---------------------------------------------------------------------------------------------
// Serialisation

// Every field of `cam` as cv::FileStorage reads it from `path`, compared bit for bit.
void expect_file_storage_reads(const std::filesystem::path& path, const Camera& cam) {
  cv::FileStorage fs(path.string(), cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened()) << path;
  EXPECT_EQ(static_cast<int>(fs["image_width"]), cam.intrinsics.width_px);
  EXPECT_EQ(static_cast<int>(fs["image_height"]), cam.intrinsics.height_px);
  cv::Mat k, d, rvec, r, t;
  fs["camera_matrix"] >> k;
  fs["distortion_coefficients"] >> d;
  fs["rvec"] >> rvec;
  fs["R"] >> r;
  fs["tvec"] >> t;
  ASSERT_EQ(k.type(), CV_64F);
  ASSERT_EQ(k.rows, 3);
  ASSERT_EQ(k.cols, 3);
  const cv::Matx33d expect_k = cv_k(cam.intrinsics);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) EXPECT_EQ(k.at<double>(i, j), expect_k(i, j)) << i << "," << j;
  }
  ASSERT_EQ(d.total(), 5u);
  const Distortion& dist = cam.intrinsics.distortion;
  const double expect_d[] = {dist.k1, dist.k2, dist.p1, dist.p2, dist.k3};
  for (int i = 0; i < 5; ++i) EXPECT_EQ(d.at<double>(i), expect_d[i]) << i;
  ASSERT_EQ(rvec.total(), 3u);
  const Vec3 rv = cam.pose.rvec();
  for (int i = 0; i < 3; ++i) EXPECT_EQ(rvec.at<double>(i), rv[i]);
  ASSERT_EQ(r.rows, 3);
  ASSERT_EQ(r.cols, 3);
  EXPECT_EQ(max_abs_diff(cam.pose.camera_from_world_R, r), 0.0);
  ASSERT_EQ(t.total(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(t.at<double>(i), cam.pose.camera_from_world_t[i]);
}

void expect_same_camera(const Camera& a, const Camera& b) {
  EXPECT_EQ(a.intrinsics.width_px, b.intrinsics.width_px);
  EXPECT_EQ(a.intrinsics.height_px, b.intrinsics.height_px);
  EXPECT_EQ(a.intrinsics.fx_px, b.intrinsics.fx_px);
  EXPECT_EQ(a.intrinsics.fy_px, b.intrinsics.fy_px);
  EXPECT_EQ(a.intrinsics.cx_px, b.intrinsics.cx_px);
  EXPECT_EQ(a.intrinsics.cy_px, b.intrinsics.cy_px);
  const Distortion &da = a.intrinsics.distortion, &db = b.intrinsics.distortion;
  EXPECT_EQ(da.k1, db.k1);
  EXPECT_EQ(da.k2, db.k2);
  EXPECT_EQ(da.p1, db.p1);
  EXPECT_EQ(da.p2, db.p2);
  EXPECT_EQ(da.k3, db.k3);
  EXPECT_EQ(max_abs_diff(a.pose.camera_from_world_R, b.pose.camera_from_world_R), 0.0);
  EXPECT_EQ(a.pose.camera_from_world_t, b.pose.camera_from_world_t);
}

TEST(SerializeTest, YamlHasTheFileStorageLayout) {
  Pcg32 rng(hash_mix({41}));
  const Camera cam = random_camera(rng, true);
  const std::string y = to_opencv_yaml(cam);
  const std::string head =
      "%YAML:1.0\n---\nimage_width: " + std::to_string(cam.intrinsics.width_px) +
      "\nimage_height: " + std::to_string(cam.intrinsics.height_px) +
      "\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
      "   data: [ ";
  EXPECT_EQ(y.substr(0, head.size()), head) << y;
  for (const char* block : {"\ndistortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n",
                            "\nrvec: !!opencv-matrix\n   rows: 3\n   cols: 1\n",
                            "\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n",
                            "\ntvec: !!opencv-matrix\n   rows: 3\n   cols: 1\n"}) {
    EXPECT_NE(y.find(block), std::string::npos) << block << "\n" << y;
  }
  // Lines wrap as cv::FileStorage wraps them: before an element that would end past column 71
  // (so a line is at most 71 + " " or "," + " ]" long), continuations indented by 7.
  std::size_t pos = 0;
  while (pos < y.size()) {
    const std::size_t end = y.find('\n', pos);
    EXPECT_LE(end - pos, 74u) << y.substr(pos, end - pos);
    pos = end + 1;
  }
  EXPECT_NE(y.find(",\n       "), std::string::npos) << y;
  // 17 significant digits.
  EXPECT_NE(y.find(g17(cam.intrinsics.fx_px)), std::string::npos) << y;
}

TEST(SerializeTest, FileStorageReadsOurYaml) {
  Pcg32 rng(hash_mix({42}));
  for (int c = 0; c < 5; ++c) {
    const Camera cam = random_camera(rng, true);
    const std::filesystem::path path = temp_file(".yaml");
    ASSERT_TRUE(write_file_atomic(path, to_opencv_yaml(cam)).ok());
    expect_file_storage_reads(path, cam);
    std::filesystem::remove(path);
  }
}

TEST(SerializeTest, FileStorageReadsOurJson) {
  Pcg32 rng(hash_mix({43}));
  for (int c = 0; c < 5; ++c) {
    const Camera cam = random_camera(rng, true);
    const std::filesystem::path path = temp_file(".json");
    ASSERT_TRUE(write_file_atomic(path, to_opencv_json(cam)).ok());
    expect_file_storage_reads(path, cam);
    std::filesystem::remove(path);
  }
}

TEST(SerializeTest, OurYamlAndJsonRoundTripExactly) {
  Pcg32 rng(hash_mix({44}));
  for (int c = 0; c < 50; ++c) {
    const Camera cam = random_camera(rng, c % 2 == 0);
    for (const std::string& text : {to_opencv_yaml(cam), to_opencv_json(cam)}) {
      Result<Camera> back = parse_opencv_camera(text, "mem");
      ASSERT_TRUE(back.ok()) << back.error().what() << "\n" << text;
      expect_same_camera(*back, cam);
    }
  }
}

// Writes `cam` with cv::FileStorage the way OpenCV's calibration code does (distortion as a 1×5
// row, rvec/tvec as 3×1 columns) and parses the file with parse_opencv_camera.
void expect_we_read_file_storage(std::string_view extension) {
  Pcg32 rng(hash_mix({45}));
  for (int c = 0; c < 5; ++c) {
    const Camera cam = random_camera(rng, true);
    const std::filesystem::path path = temp_file(extension);
    {
      cv::FileStorage fs(path.string(), cv::FileStorage::WRITE);
      ASSERT_TRUE(fs.isOpened());
      cv::Mat r(3, 3, CV_64F);
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) r.at<double>(i, j) = cam.pose.camera_from_world_R[j][i];
      }
      fs << "image_width" << cam.intrinsics.width_px << "image_height" << cam.intrinsics.height_px
         << "camera_matrix" << cv::Mat(cv_k(cam.intrinsics)) << "distortion_coefficients"
         << cv_dist(cam.intrinsics.distortion) << "rvec" << cv::Mat(cv_vec(cam.pose.rvec())) << "R"
         << r << "tvec" << cv::Mat(cv_vec(cam.pose.camera_from_world_t));
    }
    Result<std::string> text = read_file(path);
    ASSERT_TRUE(text.ok()) << text.error().what();
    Result<Camera> back = parse_opencv_camera(*text, path.filename().string());
    ASSERT_TRUE(back.ok()) << back.error().what() << "\n" << *text;
    expect_same_camera(*back, cam);
    std::filesystem::remove(path);
  }
}

TEST(SerializeTest, WeReadFileStorageYaml) { expect_we_read_file_storage(".yaml"); }

TEST(SerializeTest, WeReadFileStorageJson) { expect_we_read_file_storage(".json"); }

TEST(SerializeTest, WeReadFileStorageIntrinsicsOnlyWithFourCoefficients) {
  for (const char* extension : {".yaml", ".json"}) {
    const std::filesystem::path path = temp_file(extension);
    {
      cv::FileStorage fs(path.string(), cv::FileStorage::WRITE);
      ASSERT_TRUE(fs.isOpened());
      fs << "image_width" << 640 << "image_height" << 480 << "camera_matrix"
         << cv::Mat(cv::Matx33d(500.25, 0, 321.5, 0, 499.75, 238.125, 0, 0, 1))
         << "distortion_coefficients" << std::vector<double>{-0.1, 0.01, 2e-4, -3e-4};
    }
    Result<std::string> text = read_file(path);
    ASSERT_TRUE(text.ok());
    Result<Camera> cam = parse_opencv_camera(*text, "intrinsics");
    ASSERT_TRUE(cam.ok()) << cam.error().what() << "\n" << *text;
    EXPECT_EQ(cam->intrinsics.fx_px, 500.25);
    EXPECT_EQ(cam->intrinsics.fy_px, 499.75);
    EXPECT_EQ(cam->intrinsics.cx_px, 321.5);
    EXPECT_EQ(cam->intrinsics.cy_px, 238.125);
    EXPECT_EQ(cam->intrinsics.distortion.k1, -0.1);
    EXPECT_EQ(cam->intrinsics.distortion.p2, -3e-4);
    EXPECT_EQ(cam->intrinsics.distortion.k3, 0.0);
    EXPECT_EQ(max_abs_diff(cam->pose.camera_from_world_R, Mat3(1.0)), 0.0);
    EXPECT_EQ(cam->pose.camera_from_world_t, Vec3(0.0));
    std::filesystem::remove(path);
  }
}

TEST(SerializeTest, YamlCommentsWrappedDataAndRvecOnly) {
  const std::string text =
      "%YAML:1.0\n"
      "---\n"
      "# lab camera 3\n"
      "image_width: 320   # px\n"
      "image_height: 240\n"
      "\n"
      "camera_matrix: !!opencv-matrix\n"
      "   rows: 3\n"
      "   cols: 3\n"
      "   dt: d\n"
      "   data: [ 4.0000000000000000e+02, 0., 1.6e+02,\n"
      "       0., 400., 120.,   # second row\n"
      "       0., 0., 1. ]\n"
      "distortion_coefficients: [ -0.1, 0.01, 0, 0, 0 ]\n"
      "rvec: !!opencv-matrix\n"
      "   rows: 1\n"
      "   cols: 3\n"
      "   dt: f\n"
      "   data: [ 0., 3.1415926535897931e+00, 0. ]\n"
      "tvec: [ 0, -1.5, 4. ]\n";
  Result<Camera> cam = parse_opencv_camera(text, "lab.yaml");
  ASSERT_TRUE(cam.ok()) << cam.error().what();
  EXPECT_EQ(cam->intrinsics.fx_px, 400.0);
  EXPECT_EQ(cam->intrinsics.cx_px, 160.0);
  EXPECT_EQ(cam->intrinsics.distortion.k1, -0.1);
  EXPECT_EQ(cam->pose.camera_from_world_t, Vec3(0, -1.5, 4));
  // rvec (0, π, 0): half a turn about y.
  EXPECT_NEAR(cam->pose.camera_from_world_R[0][0], -1.0, 1e-15);
  EXPECT_NEAR(cam->pose.camera_from_world_R[2][2], -1.0, 1e-15);
  EXPECT_NEAR(cam->pose.camera_from_world_R[1][1], 1.0, 1e-15);
}

TEST(SerializeTest, ParseErrorsNameTheField) {
  const std::string head = "%YAML:1.0\n---\nimage_width: 320\nimage_height: 240\n";
  const std::string k =
      "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
      "   data: [ 400., 0., 160., 0., 400., 120., 0., 0., 1. ]\n";
  const std::string pose =
      "rvec: [ 0, 0, 0 ]\nR: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
      "   data: [ 1, 0, 0, 0, 1, 0, 0, 0, 1 ]\ntvec: [ 0, 0, 0 ]\n";
  ASSERT_TRUE(parse_opencv_camera(head + k + pose, "cam.yaml").ok());
  const auto replaced = [&](std::string text, std::string_view from, std::string_view to) {
    const std::size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) text.replace(at, from.size(), to);
    return text;
  };
  struct Case {
    std::string text, context, needle;
  };
  const Case cases[] = {
      {"", "cam.yaml", "empty"},
      {head, "cam.yaml: camera_matrix", "missing"},
      {"%YAML:1.0\n---\nimage_height: 240\n" + k, "cam.yaml: image_width", "missing"},
      {replaced(head + k, "image_width: 320", "image_width: 320.5"), "cam.yaml: image_width",
       "integer"},
      {replaced(head + k, "image_width: 320", "image_width: wide"), "cam.yaml: image_width",
       "wide"},
      {head + k + "focal: 3\n", "cam.yaml: focal", "unknown key"},
      {head + k + "image_width: 321\n", "cam.yaml: image_width", "duplicate"},
      {replaced(head + k, "rows: 3", "rows: 2"), "cam.yaml: camera_matrix.data",
       "9 values for a 2×3 matrix"},
      {replaced(head + k, "dt: d", "dt: 3d"), "cam.yaml: camera_matrix.dt", "3d"},
      {replaced(head + k, "   dt: d\n", ""), "cam.yaml: camera_matrix", "needs rows, cols, dt"},
      {replaced(head + k, "   dt: d\n", "   dt: d\n   step: 1\n"), "cam.yaml: camera_matrix.step",
       "unknown key"},
      {replaced(head + k, "0., 400.", "0., 4x00."), "cam.yaml: camera_matrix.data[4]",
       "'4x00.' is not a number"},
      {replaced(head + k, " ]", ""), "cam.yaml: camera_matrix.data", "unterminated"},
      {replaced(head + k, "160., 0.", "160., 0.5"), "cam.yaml: camera_matrix", "K must be"},
      {replaced(head + k, "400., 0., 160.", "400., 1., 160."), "cam.yaml: camera_matrix", "skew"},
      {replaced(head + k, "400., 0., 160.", "-400., 0., 160."), "cam.yaml: intrinsics.fx_px",
       "-400"},
      {replaced(head + k, "400., 0., 160.", ".NaN, 0., 160."), "cam.yaml: camera_matrix.data[0]",
       "finite"},
      {head + k + "distortion_coefficients: [ -0.6, 0, 0, 0, 0 ]\n",
       "cam.yaml: intrinsics.distortion", "folds"},
      {head + k + "distortion_coefficients: [ -0.1, 0, 0, 0, 0, 0 ]\n",
       "cam.yaml: distortion_coefficients", "6 coefficients"},
      {head + k + "distortion_coefficients: [ -0.1, 0, 0, 0, 0, 0.5, 0, 0 ]\n",
       "cam.yaml: distortion_coefficients[5]", "0.5"},
      {head + k + replaced(pose, "1, 0, 0, 0, 1", "1, 0.1, 0, 0, 1"), "cam.yaml: R",
       "not a rotation"},
      {head + k + replaced(pose, "rvec: [ 0, 0, 0 ]", "rvec: [ 0, 0.1, 0 ]"), "cam.yaml: rvec",
       "disagree"},
      {head + k + "rvec: [ 0, 0, 0 ]\n", "cam.yaml: tvec", "missing"},
      {head + k + "tvec: [ 0, 0 ]\nrvec: [ 0, 0, 0 ]\n", "cam.yaml: tvec", "expected 3 values"},
      {head + k + "R: [ 1, 0, 0 ]\ntvec: [ 0, 0, 0 ]\n", "cam.yaml: R", "3×3"},
      {head + "camera_matrix:\n  - 1\n", "cam.yaml: camera_matrix", "not supported"},
      {"%TAG ! tag:x\n" + head, "cam.yaml", "unsupported directive"},
      {head + "  indented: 1\n" + k, "cam.yaml", "unexpected indentation"},
      {"{ \"image_width\": 320, ", "cam.yaml", "malformed JSON"},
      {R"({ "image_width": 320, "image_height": 240, "camera_matrix": { "type_id": "opencv-matrix",
           "rows": 3, "cols": 3, "dt": "d" } })",
       "cam.yaml: camera_matrix.data", "missing"},
      {R"({ "image_width": 320, "image_height": 240, "camera_matrix": { "type_id": "opencv-matrix",
           "rows": 3, "cols": 3, "dt": "d", "data": [ 400, 0, 160, 0, 400, 120, 0, 0, "1" ] } })",
       "cam.yaml: camera_matrix.data[8]", "not a number"},
      {R"({ "image_width": 320, "image_height": 240, "camera_matrix": { "rows": 3 } })",
       "cam.yaml: camera_matrix.type_id", "opencv-matrix"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    expect_error(parse_opencv_camera(c.text, "cam.yaml"), c.context, c.needle);
  }
  // Errors in YAML carry the line number.
  Result<Camera> r = parse_opencv_camera(head + k + "focal: 3\n", "cam.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("line 10"), std::string::npos) << r.error().what();
}

}  // namespace
}  // namespace farm::camera
