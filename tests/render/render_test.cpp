// The renderer against analytic answers: depth, normals and silhouettes of a sphere and a quad,
// the furnace test, the sun's and a rect light's irradiance, flow, motion blur, depth of field,
// lens distortion, determinism across thread counts, the EXR written and read back, and the
// sampler's stratification and convergence rate.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <farm/render/image_io.h>
#include <farm/render/renderer.h>
#include <farm/render/scene.h>

#include "../../render/src/sampler.h"
#include "scene_util.h"

namespace farm::render {
namespace {

using test::add;
using test::axis_camera;
using test::quad_z;
using test::render;
using test::sphere;
using test::TriMesh;

Scene new_scene() {
  Result<Scene> s = Scene::create();
  EXPECT_TRUE(s.ok());
  return std::move(s).value();
}

Material lambert(float albedo) {
  Material m;
  m.base_color = Vec3f(albedo);
  m.specular = 0.0f;
  return m;
}

double mean_where(const Image& img, int c, const Image& mask, float threshold = 0.999f) {
  double sum = 0;
  int n = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      if (mask.at(x, y, 3) > threshold) {
        sum += img.at(x, y, c);
        ++n;
      }
  return n ? sum / n : 0.0;
}

TEST(Geometry, SphereDepthNormalsAndSilhouette) {
  const float r = 0.5f, D = 3.0f;
  const double f = 300;
  Scene scene = new_scene();
  const int mat = scene.add_material(lambert(0.5f));
  add(scene, sphere(Vec3f(0, 0, D), r), mat);
  ASSERT_TRUE(scene.commit().ok());
  const camera::Camera cam = axis_camera(160, 120, f);
  RenderSettings st;
  st.samples_per_pixel = 16;
  FrameBuffers fb;
  ASSERT_TRUE(render(scene, cam, st, fb).ok());
  // Depth and normal at every covered pixel centre against the exact sphere.
  int covered = 0;
  double worst_depth = 0, worst_normal_deg = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const Vec3 d = glm::normalize(Vec3((x + 0.5 - 80) / f, (y + 0.5 - 60) / f, 1.0));
      const double b = glm::dot(d, Vec3(0, 0, D));
      const double disc = b * b - (D * D - r * r);
      const float z = fb.depth.at(x, y);
      if (disc < 0.05) continue;  // skip the rim, where the tessellation differs most
      const double t = b - std::sqrt(disc);
      const Vec3 p = d * t;
      worst_depth = std::max(worst_depth, std::abs(z - p.z));
      const Vec3 n_exact = (p - Vec3(0, 0, D)) / static_cast<double>(r);
      const Vec3 n(fb.normal.at(x, y, 0), fb.normal.at(x, y, 1), fb.normal.at(x, y, 2));
      const double ang = std::acos(std::clamp(glm::dot(n, n_exact) / glm::length(n), -1.0, 1.0));
      worst_normal_deg = std::max(worst_normal_deg, ang * kDegPerRad);
      EXPECT_EQ(fb.part.at(x, y), 1.0f);
      EXPECT_EQ(fb.instance.at(x, y), 1.0f);
      ++covered;
    }
  EXPECT_GT(covered, 1000);
  EXPECT_LT(worst_depth, 2e-3);  // tessellation: r (1 − cos(π/96)) ≈ 2.7e-4 m, plus rounding
  EXPECT_LT(worst_normal_deg, 0.5);  // interpolated normals of a 96 × 192 sphere
  EXPECT_NEAR(fb.depth.at(80, 60), D - r, 1e-3);
  EXPECT_TRUE(std::isinf(fb.depth.at(0, 0)));
  EXPECT_EQ(fb.part.at(0, 0), 0.0f);
  // Silhouette: a disc of radius f r / sqrt(D² − r²), within one pixel row of its perimeter.
  const double R = f * r / std::sqrt(D * D - r * r);
  double area = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) area += fb.rgba.at(x, y, 3);
  EXPECT_NEAR(area, kPi * R * R, 2 * kPi * R) << "R = " << R;
  EXPECT_NEAR(area, kPi * R * R, 0.01 * kPi * R * R);  // and within 1%
}

TEST(Geometry, QuadDepthNormalAndArea) {
  const float s = 1.0f, D = 4.0f;
  const double f = 200;
  Scene scene = new_scene();
  add(scene, quad_z(0, 0, D, s), scene.add_material(lambert(0.5f)));
  ASSERT_TRUE(scene.commit().ok());
  const camera::Camera cam = axis_camera(128, 96, f);
  RenderSettings st;
  st.samples_per_pixel = 64;
  FrameBuffers fb;
  ASSERT_TRUE(render(scene, cam, st, fb).ok());
  const double side = f * s / D;  // 50 px
  double area = 0;
  int inside = 0;
  for (int y = 0; y < 96; ++y)
    for (int x = 0; x < 128; ++x) {
      area += fb.rgba.at(x, y, 3);
      if (fb.instance.at(x, y) == 1.0f) {
        ++inside;
        EXPECT_NEAR(fb.depth.at(x, y), D, 1e-5);  // Z along the axis, not the ray length
        EXPECT_NEAR(fb.normal.at(x, y, 2), -1.0f, 1e-6);
      }
    }
  EXPECT_NEAR(area, side * side, 0.5);  // box-filtered coverage of an axis-aligned square
  EXPECT_NEAR(inside, side * side, 4 * side);
}

TEST(Lighting, WhiteFurnaceConvexDirectOnly) {
  for (float albedo : {1.0f, 0.5f}) {
    Scene scene = new_scene();
    add(scene, sphere(Vec3f(0, 0, 3), 0.6f), scene.add_material(lambert(albedo)));
    scene.set_environment(Environment::uniform(Vec3f(1.0f)));
    ASSERT_TRUE(scene.commit().ok());
    RenderSettings st;
    st.samples_per_pixel = 64;
    st.max_bounces = 0;
    FrameBuffers fb;
    ASSERT_TRUE(render(scene, axis_camera(64, 48, 60), st, fb).ok());
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(mean_where(fb.rgba, c, fb.rgba), albedo, 0.005 * albedo);
    // The background is the environment itself.
    EXPECT_FLOAT_EQ(fb.rgba.at(0, 0, 0), 1.0f);
  }
}

TEST(Lighting, WhiteFurnaceConcaveConvergesWithBounces) {
  // Two interpenetrating spheres: light reflects between them, so only the full path sum gives
  // the environment back; with no bounces the crease is darker.
  Scene scene = new_scene();
  const int m = scene.add_material(lambert(1.0f));
  add(scene, sphere(Vec3f(-0.35f, 0, 3), 0.5f), m);
  add(scene, sphere(Vec3f(0.35f, 0, 3), 0.5f), m);
  scene.set_environment(Environment::uniform(Vec3f(1.0f)));
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 64;
  st.max_bounces = 48;
  FrameBuffers fb;
  ASSERT_TRUE(render(scene, axis_camera(80, 48, 60), st, fb).ok());
  EXPECT_NEAR(mean_where(fb.rgba, 1, fb.rgba), 1.0, 0.01);
  st.max_bounces = 0;
  ASSERT_TRUE(render(scene, axis_camera(80, 48, 60), st, fb).ok());
  EXPECT_LT(mean_where(fb.rgba, 1, fb.rgba), 0.99);
}

TEST(Lighting, SunIrradianceOnAFacingPlane) {
  // A Lambertian plane facing the sun reflects albedo · E / π.
  Scene scene = new_scene();
  add(scene, quad_z(0, 0, 3, 4), scene.add_material(lambert(0.6f)));
  Sun sun;
  sun.direction = Vec3f(0, 0, -1);
  sun.irradiance = Vec3f(2.0f, 1.0f, 0.5f);
  sun.angular_diameter_deg = 1.0f;
  scene.set_sun(sun);
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 4;
  st.max_bounces = 0;
  FrameBuffers fb;
  ASSERT_TRUE(render(scene, axis_camera(32, 32, 20), st, fb).ok());
  const float expect[3] = {2.0f, 1.0f, 0.5f};
  for (int c = 0; c < 3; ++c)
    EXPECT_NEAR(fb.rgba.at(16, 16, c), 0.6 * expect[c] / kPi, 1e-3 * expect[c]);
}

TEST(Lighting, RectLightIrradiance) {
  // A small emitter of radiance L and area A at height h above a Lambertian plane point:
  // E ≈ L A / h² (both cosines 1), so the point reflects albedo · L A / (π h²).
  Scene scene = new_scene();
  add(scene, quad_z(0, 0, 3, 4), scene.add_material(lambert(0.5f)));
  RectLight l;
  const float a = 0.05f, h = 1.0f;
  l.corner = Vec3f(-a / 2, -a / 2, 3 - h);
  l.edge_u = Vec3f(a, 0, 0);  // edge_u × edge_v = +Z: emitting toward the plane
  l.edge_v = Vec3f(0, a, 0);
  l.radiance = Vec3f(1000.0f);
  scene.add_rect_light(l);
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 256;
  st.max_bounces = 0;
  FrameBuffers fb;
  // The camera behind the light sees the plane point on the axis past the small light.
  ASSERT_TRUE(render(scene, axis_camera(33, 33, 10), st, fb).ok());
  const double expect = 0.5 * 1000.0 * a * a / (kPi * h * h);
  // Average a ring of pixels next to the light's image (irradiance varies by cos⁴ there).
  const float v = fb.rgba.at(16, 10, 0);
  const double ang = std::atan((16.5 - 10.5) / 10.0);  // the pixel's ray angle
  const double off = 3.0 * std::tan(ang);              // its offset on the plane
  const double c = h / std::sqrt(h * h + off * off);
  EXPECT_NEAR(v, expect * c * c * c * c, 0.05 * expect);
}

TEST(Flow, TranslatingQuadAndStaticBackground) {
  const double f = 100, D = 5;
  Scene scene = new_scene();
  const int id = add(scene, quad_z(0, 0, static_cast<float>(D), 1.0f),
                     scene.add_material(lambert(0.5f)), 1, 1, true);
  std::span<Vec3f> next = scene.next_positions(id);
  const TriMesh m = quad_z(0.2f, -0.1f, static_cast<float>(D), 1.0f);
  std::copy(m.positions.begin(), m.positions.end(), next.begin());
  scene.set_has_next_positions(id, true);
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 1;
  FrameBuffers fb;
  const camera::Camera cam = axis_camera(64, 64, f);
  ASSERT_TRUE(render(scene, cam, st, fb).ok());
  // World +x is image −u, world −y is image +v (axis_camera).
  EXPECT_NEAR(fb.flow.at(32, 32, 0), -0.2 * f / D, 1e-4);
  EXPECT_NEAR(fb.flow.at(32, 32, 1), 0.1 * f / D, 1e-4);
  EXPECT_NEAR(fb.flow.at(0, 0, 0), 0.0f, 1e-4);  // background, static camera
  EXPECT_NEAR(fb.flow.at(0, 0, 1), 0.0f, 1e-4);
  // A panning camera moves the background: rotate the next camera by a small yaw.
  camera::Camera next_cam = cam;
  next_cam.pose.camera_from_world_R = cam.pose.camera_from_world_R * rotation_y(deg_to_rad(1.0));
  ASSERT_TRUE(render(scene, cam, st, fb, &next_cam).ok());
  // A direction at infinity seen through pixel (2.5, 2.5) lands where the next camera projects
  // it (≈ f · (1 + tan²θ) · tan 1° ≈ 1.9 px away there).
  const std::optional<Vec3> ray = cam.ray_world({2.5, 2.5});
  ASSERT_TRUE(ray.has_value());
  const camera::Projected q = next_cam.project(*ray * 1e3);
  EXPECT_NEAR(fb.flow.at(2, 2, 0), q.pixel.x - 2.5, 2e-3);
  EXPECT_NEAR(fb.flow.at(2, 2, 1), q.pixel.y - 2.5, 2e-3);
  EXPECT_GT(std::abs(fb.flow.at(2, 2, 0)), 1.5f);
}

TEST(Camera, MotionBlurSmearsAMovingEdge) {
  Scene scene = new_scene();
  const int mat = scene.add_material(lambert(0.5f));
  const int id = add(scene, quad_z(0, 0, 4, 1.0f), mat, 1, 1, true, 2);
  const TriMesh moved = quad_z(-0.4f, 0, 4, 1.0f);  // moves toward image +u
  std::span<Vec3f> p1 = scene.positions(id, 1);
  std::copy(moved.positions.begin(), moved.positions.end(), p1.begin());
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 64;
  FrameBuffers fb;
  const camera::Camera cam = axis_camera(128, 64, 100);
  auto partial = [&] {
    int n = 0;
    for (int x = 0; x < 128; ++x) n += fb.rgba.at(x, 32, 3) > 0.05f && fb.rgba.at(x, 32, 3) < 0.95f;
    return n;
  };
  ASSERT_TRUE(render(scene, cam, st, fb).ok());
  EXPECT_LE(partial(), 2);  // sharp edges without blur
  st.motion_blur = true;
  ASSERT_TRUE(render(scene, cam, st, fb).ok());
  // Each edge smears over 0.4 m × 100 / 4 = 10 px.
  EXPECT_GE(partial(), 16);
  EXPECT_LE(partial(), 22);
  // The AOVs stay at shutter open (the frame's pose): the centre of the quad at time 0.
  EXPECT_EQ(fb.instance.at(64, 32), 1.0f);
}

TEST(Camera, DepthOfFieldBlursOnlyOutOfFocus) {
  Scene scene = new_scene();
  const int mat = scene.add_material(lambert(0.5f));
  add(scene, quad_z(0.5f, 0, 2, 1.0f), mat);   // in focus at 2 m (image left half)
  add(scene, quad_z(-0.5f, 0, 6, 1.0f), mat);  // out of focus at 6 m
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 128;
  st.aperture_radius_m = 0.05f;
  st.focus_distance_m = 2.0f;
  FrameBuffers fb;
  ASSERT_TRUE(render(scene, axis_camera(160, 80, 100), st, fb).ok());
  auto partial_rows = [&](int x0, int x1) {
    int n = 0;
    for (int y = 0; y < 80; ++y)
      for (int x = x0; x < x1; ++x) n += fb.rgba.at(x, y, 3) > 0.05f && fb.rgba.at(x, y, 3) < 0.95f;
    return n;
  };
  // Near quad: x_cam = −0.5 m at 2 m → u ∈ [80 − 50, 80]; edges sharp (≤ 1 px per row).
  const int near_partial = partial_rows(20, 80);
  // Far quad: u ∈ [80, 80 + 16.7]; circle of confusion 2 · 0.05 · 100 · (6 − 2)/(6 · 2) ≈ 3.3 px.
  const int far_partial = partial_rows(80, 110);
  EXPECT_LT(near_partial, far_partial / 2);
  EXPECT_GT(far_partial, 3 * 16);
}

TEST(Camera, DistortedSphereCentroidFollowsTheProjection) {
  camera::Distortion d;
  d.k1 = -0.25;
  d.k2 = 0.05;
  d.p1 = 0.002;
  const camera::Camera cam = axis_camera(160, 120, 120, d);
  const Vec3 centre(-1.5, 1.0, 3.0);  // off-axis: image upper right, where distortion bites
  Scene scene = new_scene();
  add(scene, sphere(Vec3f(centre), 0.08f, 48, 96), scene.add_material(lambert(0.5f)));
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 64;
  FrameBuffers fb;
  ASSERT_TRUE(render(scene, cam, st, fb).ok());
  double sx = 0, sy = 0, sw = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const double a = fb.rgba.at(x, y, 3);
      sx += a * (x + 0.5);
      sy += a * (y + 0.5);
      sw += a;
    }
  ASSERT_GT(sw, 10);
  const camera::Projected p = cam.project(centre);
  const camera::Camera pinhole = axis_camera(160, 120, 120);
  const camera::Projected q = pinhole.project(centre);
  EXPECT_NEAR(sx / sw, p.pixel.x, 0.3);
  EXPECT_NEAR(sy / sw, p.pixel.y, 0.3);
  EXPECT_GT(glm::length(p.pixel - q.pixel), 3.0);  // distortion moved it measurably
}

TEST(Determinism, SameBytesWithOneAndTwoThreads) {
  Scene scene = new_scene();
  const int m = scene.add_material(lambert(0.7f));
  add(scene, sphere(Vec3f(-0.35f, 0, 3), 0.5f), m);
  add(scene, sphere(Vec3f(0.35f, 0.2f, 3.2f), 0.5f), m, 2, 2);
  Sun sun;
  sun.direction = glm::normalize(Vec3f(0.3f, 1, -0.5f));
  sun.irradiance = Vec3f(3.0f);
  scene.set_sun(sun);
  scene.set_environment(Environment::uniform(Vec3f(0.3f, 0.4f, 0.6f)));
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 8;
  st.max_bounces = 2;
  st.seed = 1234;
  FrameBuffers a, b;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    ASSERT_TRUE(render(scene, axis_camera(96, 64, 80), st, a).ok());
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    ASSERT_TRUE(render(scene, axis_camera(96, 64, 80), st, b).ok());
  }
  EXPECT_EQ(0, std::memcmp(a.rgba.pixels.data(), b.rgba.pixels.data(), a.rgba.pixels.size() * 4));
  EXPECT_EQ(a.stats.total(), b.stats.total());
  // Another seed gives other noise.
  st.seed = 1235;
  ASSERT_TRUE(render(scene, axis_camera(96, 64, 80), st, b).ok());
  EXPECT_NE(0, std::memcmp(a.rgba.pixels.data(), b.rgba.pixels.data(), a.rgba.pixels.size() * 4));
  // And the files: the same bytes.
  const auto dir = std::filesystem::temp_directory_path() / "farm_render_det";
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_exr(a, dir / "a.exr", {{"actionfarm:seed", "1"}}).ok());
  ASSERT_TRUE(write_exr(a, dir / "b.exr", {{"actionfarm:seed", "1"}}).ok());
  auto bytes = [](const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  EXPECT_EQ(bytes(dir / "a.exr"), bytes(dir / "b.exr"));
  ASSERT_TRUE(write_png(a.rgba, dir / "a.png", Tonemap::kFilmic, 0.0f, {}).ok());
  ASSERT_TRUE(write_png(a.rgba, dir / "b.png", Tonemap::kFilmic, 0.0f, {}).ok());
  EXPECT_EQ(bytes(dir / "a.png"), bytes(dir / "b.png"));
  std::filesystem::remove_all(dir);
}

TEST(ImageIo, ExrChannelsReadBack) {
  Scene scene = new_scene();
  add(scene, sphere(Vec3f(0, 0, 3), 0.6f), scene.add_material(lambert(0.5f)), 7, 3);
  scene.set_environment(Environment::uniform(Vec3f(0.5f)));
  ASSERT_TRUE(scene.commit().ok());
  RenderSettings st;
  st.samples_per_pixel = 2;
  FrameBuffers fb;
  ASSERT_TRUE(render(scene, axis_camera(40, 30, 40), st, fb).ok());
  const auto dir = std::filesystem::temp_directory_path() / "farm_render_io";
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_exr(fb, dir / "f.exr", {{"actionfarm:seed", "42"}}).ok());
  Result<ExrChannels> e = read_exr(dir / "f.exr");
  ASSERT_TRUE(e.ok()) << e.error().what();
  const std::vector<std::string> want = {"R",   "G",   "B",    "A",        "Z",      "N.X",
                                         "N.Y", "N.Z", "part", "instance", "flow.X", "flow.Y"};
  for (const std::string& n : want)
    EXPECT_NE(std::find(e->names.begin(), e->names.end(), n), e->names.end()) << n;
  auto channel = [&](const std::string& n) {
    return static_cast<int>(std::find(e->names.begin(), e->names.end(), n) - e->names.begin());
  };
  int mismatches = 0;
  for (int y = 0; y < 30; ++y)
    for (int x = 0; x < 40; ++x) {
      mismatches += e->image.at(x, y, channel("G")) != fb.rgba.at(x, y, 1);
      mismatches += e->image.at(x, y, channel("A")) != fb.rgba.at(x, y, 3);
      mismatches += e->image.at(x, y, channel("Z")) != fb.depth.at(x, y);
      mismatches += e->image.at(x, y, channel("N.Z")) != fb.normal.at(x, y, 2);
      mismatches += e->image.at(x, y, channel("part")) != fb.part.at(x, y);
      mismatches += e->image.at(x, y, channel("instance")) != fb.instance.at(x, y);
    }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(fb.part.at(20, 15), 7.0f);
  EXPECT_EQ(fb.instance.at(20, 15), 3.0f);
  bool seed = false;
  for (const auto& [k, v] : e->metadata) seed = seed || (k == "actionfarm:seed" && v == "42");
  EXPECT_TRUE(seed);
  // No temporary file is left next to the frame.
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    files += entry.is_regular_file();
  EXPECT_EQ(files, 1);
  std::filesystem::remove_all(dir);
}

TEST(ImageIo, UnwritablePathIsAnErrorAndLeavesNothing) {
  FrameBuffers fb;
  fb.allocate(8, 8);
  Status s = write_exr(fb, "/nonexistent-dir/f.exr", {});
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().what().find("/nonexistent-dir/f.exr"), std::string::npos);
  Result<Image> r = read_image("/nonexistent-dir/env.exr");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("env.exr"), std::string::npos);
}

TEST(ImageIo, SrgbRoundTrip) {
  for (float v = 0.0f; v <= 1.0f; v += 0.01f)
    EXPECT_NEAR(linear_to_srgb(srgb_to_linear(v)), v, 1e-5);
  EXPECT_NEAR(srgb_to_linear(0.5f), 0.214f, 1e-3);
}

TEST(Validation, BadSettingsAndScenes) {
  Scene scene = new_scene();
  add(scene, quad_z(0, 0, 3, 1), scene.add_material(lambert(0.5f)));
  FrameBuffers fb;
  RenderSettings st;
  const camera::Camera cam = axis_camera(32, 32, 30);
  RenderJob job{&scene, &cam, nullptr, &st, &fb};
  EXPECT_NE(job.validate().error().what().find("not committed"), std::string::npos);
  ASSERT_TRUE(scene.commit().ok());
  EXPECT_NE(job.validate().error().what().find("allocate"), std::string::npos);
  fb.allocate(32, 32);
  st.samples_per_pixel = 0;
  EXPECT_NE(job.validate().error().what().find("render.spp"), std::string::npos);
  st.samples_per_pixel = 4;
  st.max_bounces = -1;
  EXPECT_NE(job.validate().error().what().find("render.bounces"), std::string::npos);
  st.max_bounces = 1;
  st.aperture_radius_m = 0.1f;
  EXPECT_NE(job.validate().error().what().find("focus_distance"), std::string::npos);
  st.aperture_radius_m = 0;
  EXPECT_TRUE(job.validate().ok());
  // Meshes.
  const std::uint32_t bad[3] = {0, 1, 9};
  MeshDesc d;
  d.indices = bad;
  d.vertex_count = 3;
  Result<int> r = scene.add_mesh(d, "m");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("m.indices[2]"), std::string::npos);
  // Non-finite vertices are caught at commit.
  Scene s2 = new_scene();
  const int id = add(s2, quad_z(0, 0, 3, 1), s2.add_material(lambert(0.5f)), 1, 1, true);
  s2.positions(id)[2].x = std::nanf("");
  Status c = s2.commit();
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().what().find("positions[2]"), std::string::npos);
  // Materials out of range.
  Material m = lambert(0.5f);
  m.roughness = 2.0f;
  Scene s3 = new_scene();
  add(s3, quad_z(0, 0, 3, 1), s3.add_material(m));
  EXPECT_NE(s3.commit().error().what().find("roughness"), std::string::npos);
}

TEST(Scene, DynamicMeshesAreRefittedNotRebuilt) {
  Scene scene = new_scene();
  const int id = add(scene, sphere(Vec3f(0, 0, 3), 0.5f, 24, 48), scene.add_material(lambert(0.5f)),
                     1, 1, true);
  ASSERT_TRUE(scene.commit().ok());
  EXPECT_EQ(scene.stats().rebuilds, 1u);
  for (int k = 1; k <= 3; ++k) {
    for (Vec3f& p : scene.positions(id)) p.x += 0.1f;
    ASSERT_TRUE(scene.commit().ok());
  }
  EXPECT_EQ(scene.stats().rebuilds, 1u);
  EXPECT_EQ(scene.stats().refits, 3u);
  // The refitted BVH finds the moved sphere (0.3 m to the right in world = image left).
  const Hit h = scene.intersect(Vec3f(0.3f, 0, 0), Vec3f(0, 0, 1), 0, 100);
  ASSERT_TRUE(h.hit);
  EXPECT_NEAR(h.distance, 2.5f, 1e-3);
  EXPECT_FALSE(scene.intersect(Vec3f(-0.3f, 0, 0), Vec3f(0, 0, 1), 0, 100).hit);
}

TEST(Sampler, FirstSixteenSamplesStratifyEveryDimensionPair) {
  // A (0, 2)-sequence: every 2^k-point prefix block is a (0, k, 2)-net, e.g. 16 points put one
  // point in each cell of the 4 × 4, 16 × 1 and 1 × 16 grids, for every scramble.
  for (std::uint64_t seed : {1ull, 99ull, 12345ull}) {
    for (int dim = 0; dim < 6; ++dim) {
      int cells4[16] = {}, cols[16] = {}, rows[16] = {};
      for (std::uint32_t i = 0; i < 16; ++i) {
        Sampler s(seed, i);
        Vec2f u;
        for (int d = 0; d <= dim; ++d) u = s.next2();
        const int cx = static_cast<int>(u.x * 4), cy = static_cast<int>(u.y * 4);
        ++cells4[cy * 4 + cx];
        ++cols[static_cast<int>(u.x * 16)];
        ++rows[static_cast<int>(u.y * 16)];
      }
      for (int c = 0; c < 16; ++c) {
        EXPECT_EQ(cells4[c], 1) << "seed " << seed << " dim " << dim;
        EXPECT_EQ(cols[c], 1);
        EXPECT_EQ(rows[c], 1);
      }
    }
  }
}

TEST(Sampler, GlossyShadingConvergesFasterThanMonteCarlo) {
  // A half-metallic glossy sphere (both BSDF lobes sampled often) under a sky graded from the
  // zenith to the horizon, one bounce. With every sampling decision drawn from the pixel's
  // stratified pairs, the error falls much faster than Monte Carlo's 1/sqrt(N): measured 10.8×
  // from 16 to 256 spp (sqrt(16) = 4 would be plain Monte Carlo). Choosing the BSDF lobe with a
  // dimension of its own hands each lobe a random subset of the pixel's net, and the ratio drops
  // to 4.9 (measured). The error of N spp is estimated from two renders with independent seeds.
  Image sky(64, 32, 3);
  for (int y = 0; y < 32; ++y)
    for (int x = 0; x < 64; ++x) {
      const float up = std::max(0.0f, 1.0f - (static_cast<float>(y) + 0.5f) / 16.0f);
      for (int c = 0; c < 3; ++c) sky.pixels[sky.index(x, y, c)] = 0.1f + 1.5f * up * up;
    }
  Result<Environment> env = Environment::from_image(sky, 1.0f, 0.0f, "test sky");
  ASSERT_TRUE(env.ok());
  Scene scene = new_scene();
  Material m;
  m.base_color = Vec3f(0.6f);
  m.metallic = 0.5f;
  m.roughness = 0.35f;
  add(scene, sphere(Vec3f(0, 0, 3), 0.9f), scene.add_material(m));
  scene.set_environment(std::move(env).value());
  ASSERT_TRUE(scene.commit().ok());
  const camera::Camera cam = axis_camera(48, 48, 60);
  auto error = [&](int spp) {
    FrameBuffers a, b;
    RenderSettings st;
    st.samples_per_pixel = spp;
    st.max_bounces = 1;
    st.seed = 11;
    EXPECT_TRUE(render(scene, cam, st, a).ok());
    st.seed = 12;
    EXPECT_TRUE(render(scene, cam, st, b).ok());
    double sum = 0;
    int n = 0;
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 48; ++x) {
        if (a.rgba.at(x, y, 3) < 0.999f || b.rgba.at(x, y, 3) < 0.999f) continue;
        for (int c = 0; c < 3; ++c) {
          const double d = a.rgba.at(x, y, c) - b.rgba.at(x, y, c);
          sum += d * d;
        }
        ++n;
      }
    EXPECT_GT(n, 1000);
    return std::sqrt(sum / (3.0 * n) / 2.0);
  };
  const double e16 = error(16), e256 = error(256);
  EXPECT_GT(e16 / e256, 8.0) << "16 spp error " << e16 << ", 256 spp error " << e256;
}

}  // namespace
}  // namespace farm::render
