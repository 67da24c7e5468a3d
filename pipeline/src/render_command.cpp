#include <farm/pipeline/render_command.h>

#include "clip_render.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <tbb/global_control.h>
#include <tbb/parallel_pipeline.h>
#include <nlohmann/json.hpp>

#include <farm/base/io.h>
#include <farm/base/rng.h>
#include <farm/camera/sampling.h>
#include <farm/pipeline/bridge.h>
#include <farm/pipeline/render_bridge.h>
#include <farm/render/environment.h>
#include <farm/render/image_io.h>
#include <farm/render/renderer.h>
#include <farm/render/scene.h>
#include <farm/sim/clip.h>
#include <farm/skin/gltf.h>
#include <farm/skin/humanoid.h>
#include <farm/skin/retarget.h>

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;

Status range(const char* flag, double v, double lo, double hi) {
  if (!(v >= lo && v <= hi) || !std::isfinite(v))
    return fail(flag, fmt::format("{} is outside [{}, {}]", v, lo, hi));
  return Ok{};
}

Status validate(const RenderArgs& a) {
  if (a.motion.empty()) return fail("--motion", "required (a motion JSON)");
  if (a.out_dir.empty()) return fail("--out", "required (a directory)");
  if (a.spp < 1 || a.spp > 65536)
    return fail("--spp", fmt::format("{} is outside [1, 65536]", a.spp));
  if (a.bounces < 0 || a.bounces > 64)
    return fail("--bounces", fmt::format("{} is outside [0, 64]", a.bounces));
  if (a.width && (*a.width < 8 || *a.width > 16384))
    return fail("--width", fmt::format("{} is outside [8, 16384]", *a.width));
  if (a.height && (*a.height < 8 || *a.height > 16384))
    return fail("--height", fmt::format("{} is outside [8, 16384]", *a.height));
  if (a.width && a.height && static_cast<long long>(*a.width) * *a.height > 64LL * 1024 * 1024)
    return fail("--width", fmt::format("{}x{} is more than 64 Mpixel", *a.width, *a.height));
  if (a.first_frame < 0) return fail("--start", fmt::format("{} must be >= 0", a.first_frame));
  if (a.frame_step < 1) return fail("--step", fmt::format("{} must be >= 1", a.frame_step));
  if (a.threads < 0) return fail("--threads", fmt::format("{} must be >= 0", a.threads));
  if (a.props < 0 || a.props > 64)
    return fail("--props", fmt::format("{} is outside [0, 64]", a.props));
  if (Status s = range("--sun-elevation", a.sun_elevation_deg, -10, 90); !s.ok()) return s;
  if (Status s = range("--sun-azimuth", a.sun_azimuth_deg, 0, 360); !s.ok()) return s;
  if (Status s = range("--sun", a.sun_irradiance, 0, 1e6); !s.ok()) return s;
  if (Status s = range("--sun-angle", a.sun_angle_deg, 0.01, 30); !s.ok()) return s;
  if (Status s = range("--turbidity", a.turbidity, 1.7, 10); !s.ok()) return s;
  if (Status s = range("--sky-intensity", a.sky_intensity, 1e-6, 1e6); !s.ok()) return s;
  if (Status s = range("--env-strength", a.env_strength, 0, 1e6); !s.ok()) return s;
  if (Status s = range("--shutter", a.shutter, 0, 1); !s.ok()) return s;
  if (Status s = range("--aperture", a.aperture_m, 0, 1); !s.ok()) return s;
  if (Status s = range("--focus", a.focus_m, 0, 1e4); !s.ok()) return s;
  if (Status s = range("--exposure", a.exposure_ev, -20, 20); !s.ok()) return s;
  if (Status s = range("--ground-tile", a.ground_tile_m, 1e-3, 1e4); !s.ok()) return s;
  if (a.tonemap != "filmic" && a.tonemap != "standard")
    return fail("--tonemap", fmt::format("'{}' is not filmic or standard", a.tonemap));
  if (!a.exr && !a.png) return fail("--no-exr", "nothing to write (both --no-exr and --no-png)");
  return Ok{};
}

// The background: "sky", "color:R,G,B" (linear), or a folder of images (one chosen by seed).
struct BackgroundChoice {
  render::Background bg;
  std::unique_ptr<render::Image> image;
  std::string source = "sky";
};

Result<BackgroundChoice> choose_background(const RenderArgs& a) {
  BackgroundChoice c;
  if (a.background == "sky") return c;
  if (a.background.rfind("color:", 0) == 0) {
    float r = 0, g = 0, b = 0;
    char tail = 0;
    if (std::sscanf(a.background.c_str() + 6, "%f,%f,%f%c", &r, &g, &b, &tail) != 3 ||
        !(r >= 0 && g >= 0 && b >= 0) || !std::isfinite(r + g + b))
      return fail("--background",
                  fmt::format("'{}' is not color:R,G,B with values >= 0", a.background));
    c.bg.kind = render::BackgroundKind::kColor;
    c.bg.color = Vec3f(r, g, b);
    c.source = a.background;
    return c;
  }
  std::error_code ec;
  if (!fs::is_directory(a.background, ec))
    return fail("--background",
                fmt::format("'{}' is not sky, color:R,G,B or a folder of images", a.background));
  std::vector<fs::path> files;
  for (const fs::directory_entry& e : fs::directory_iterator(a.background, ec)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char ch) { return std::tolower(ch); });
    if (e.is_regular_file() &&
        (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".exr" || ext == ".hdr"))
      files.push_back(e.path());
  }
  if (files.empty())
    return fail("--background", fmt::format("no .png/.jpg/.exr/.hdr images in '{}'", a.background));
  std::sort(files.begin(), files.end());
  Pcg32 rng(hash_mix({a.seed, static_cast<std::uint64_t>(Stream::kBackground)}));
  const fs::path pick = files[rng.below(static_cast<std::uint32_t>(files.size()))];
  Result<render::Image> img = render::read_image(pick);
  if (!img.ok()) return img.error();
  if (img->channels < 3) return fail(pick.string(), "a background needs RGB");
  c.image = std::make_unique<render::Image>(std::move(img).value());
  c.bg.kind = render::BackgroundKind::kImage;
  c.bg.image = c.image.get();
  c.source = pick.string();
  return c;
}

}  // namespace

nlohmann::json camera_json(const camera::Camera& c) {
  const camera::Intrinsics& in = c.intrinsics;
  const camera::Distortion& d = in.distortion;
  const Mat3& R = c.pose.camera_from_world_R;
  nlohmann::json r = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) r.push_back({R[0][i], R[1][i], R[2][i]});
  const Vec3& t = c.pose.camera_from_world_t;
  return {{"K", {{in.fx_px, 0.0, in.cx_px}, {0.0, in.fy_px, in.cy_px}, {0.0, 0.0, 1.0}}},
          {"dist", {d.k1, d.k2, d.p1, d.p2, d.k3}},
          {"R", r},
          {"t", {t.x, t.y, t.z}},
          {"width", in.width_px},
          {"height", in.height_px}};
}

Status write_frame_files(const render::FrameBuffers& fb, const std::string& stem, bool exr,
                         bool png, const std::string& tonemap, double exposure_ev,
                         const render::Metadata& meta) {
  if (exr)
    if (Status s = render::write_exr(fb, stem + ".exr", meta); !s.ok()) return s;
  if (!png) return Ok{};
  const render::Tonemap tm =
      tonemap == "filmic" ? render::Tonemap::kFilmic : render::Tonemap::kStandard;
  if (Status s =
          render::write_png(fb.rgba, stem + ".png", tm, static_cast<float>(exposure_ev), meta);
      !s.ok())
    return s;
  return render::write_id_png(fb.part, stem + "_part.png", meta);
}

nlohmann::json frame_labels(const FrameResult& f) {
  const skin::GroundTruth& gt = f.truth;
  const camera::Camera& cam = f.camera;
  nlohmann::json j2 = nlohmann::json::array(), j3 = nlohmann::json::array(),
                 jc = nlohmann::json::array(), jv = nlohmann::json::array();
  for (std::size_t j = 0; j < gt.joints_world.size(); ++j) {
    const Vec3& p = gt.joints_world[j];
    const camera::Projected pr = cam.project(p);
    const Vec3 pc = cam.pose.camera_from_world_R * p + cam.pose.camera_from_world_t;
    j2.push_back({pr.pixel.x, pr.pixel.y});
    j3.push_back({p.x, p.y, p.z});
    jc.push_back({pc.x, pc.y, pc.z});
    jv.push_back(to_string(f.visibility[j]));
  }
  return {{"frame", f.frame},      {"camera", camera_json(cam)}, {"joints_2d", j2},
          {"joints_3d_world", j3}, {"joints_3d_camera", jc},     {"visibility", jv}};
}

Status render_prepared(const RenderArgs& a, const sim::Clip& clip, const skin::SkinnedMesh& mesh_in,
                       const skin::RetargetMap& map_in, std::span<const camera::Camera> cams,
                       const FrameSink& sink, PreparedInfo* info) {
  const skin::SkinnedMesh* mesh = &mesh_in;
  const skin::RetargetMap* map = &map_in;
  const skin::Skeleton skeleton = sim_skeleton();
  std::vector<Vec3> points, pelvis;
  subject_points(clip, points, pelvis);
  if (a.first_frame >= clip.frames)
    return fail("--start", fmt::format("frame {} is outside [0, {}) of {}", a.first_frame,
                                       clip.frames, clip.name));
  const int last = a.frame_count < 0
                       ? clip.frames
                       : std::min(clip.frames, a.first_frame + a.frame_count * a.frame_step);
  // The scene.
  Result<render::Scene> scene_r = render::Scene::create(a.threads);
  if (!scene_r.ok()) return scene_r.error();
  render::Scene& scene = *scene_r;
  BodyOptions bo;
  bo.motion_blur = a.motion_blur;
  if (a.body_colors_seed != 0)
    bo.base_color_override = random_body_colors(*mesh, a.body_colors_seed);
  Result<RenderBody> body_r = RenderBody::create(scene, *mesh, *map, bo);
  if (!body_r.ok()) return body_r.error();
  RenderBody& body = *body_r;
  if (a.ground) {
    render::Material g;
    g.base_color = Vec3f(0.35f, 0.33f, 0.30f);
    g.roughness = 0.9f;
    if (!a.ground_texture.empty()) {
      Result<render::Image> tex = render::read_image(a.ground_texture);
      if (!tex.ok()) return tex.error();
      if (tex->channels < 3) return fail("--ground-texture", a.ground_texture + " is not RGB");
      g.base_color = Vec3f(1.0f);
      g.texture = scene.add_texture(std::move(tex).value());
      g.uv_scale = static_cast<float>(1.0 / a.ground_tile_m);
    }
    const int gm = scene.add_material(g);
    render::Vec2f centre(static_cast<float>(pelvis[0].x), static_cast<float>(pelvis[0].z));
    if (Result<int> id = scene.add_ground_plane(0.0f, 200.0f, centre, gm); !id.ok())
      return id.error();
  }
  for (const BoxProp& p : random_props(a.props, pelvis, a.seed, cams[0].pose.center_world()))
    if (Status s = add_prop(scene, p); !s.ok()) return s;
  std::string env_source = "preetham";
  if (!a.env_map.empty()) {
    Result<render::Image> img = render::read_image(a.env_map);
    if (!img.ok()) return img.error();
    Result<render::Environment> env =
        render::Environment::from_image(*img, static_cast<float>(a.env_strength),
                                        static_cast<float>(a.env_rotation_deg), a.env_map);
    if (!env.ok()) return env.error();
    scene.set_environment(std::move(env).value());
    env_source = a.env_map;
  } else {
    render::SkyParams sky;
    sky.sun_elevation_deg = a.sun_elevation_deg;
    sky.sun_azimuth_deg = a.sun_azimuth_deg;
    sky.turbidity = a.turbidity;
    sky.intensity = a.sky_intensity;
    Result<render::Image> img = render::preetham_sky(sky, 128, "sky");
    if (!img.ok()) return img.error();
    Result<render::Environment> env = render::Environment::from_image(*img, 1.0f, 0.0f, "sky");
    if (!env.ok()) return env.error();
    scene.set_environment(std::move(env).value());
  }
  render::Sun sun;
  sun.direction = render::sun_direction(a.sun_elevation_deg, a.sun_azimuth_deg);
  sun.angular_diameter_deg = static_cast<float>(a.sun_angle_deg);
  sun.irradiance = Vec3f(static_cast<float>(a.sun_irradiance));
  // An HDR map carries its own sun (unless a sun is asked for); one below the horizon lights
  // nothing.
  if (a.sun_elevation_deg <= 0.0 || (!a.env_map.empty() && !a.sun_with_env_map))
    sun.irradiance = Vec3f(0.0f);
  scene.set_sun(sun);
  Result<BackgroundChoice> bg = choose_background(a);
  if (!bg.ok()) return bg.error();

  render::RenderSettings st;
  st.samples_per_pixel = a.spp;
  st.max_bounces = a.bounces;
  st.motion_blur = a.motion_blur;
  st.background = bg->bg;
  st.aperture_radius_m = static_cast<float>(a.aperture_m);
  const camera::Camera& c0 = cams[static_cast<std::size_t>(a.first_frame)];
  const Vec3 to_pelvis = pelvis[static_cast<std::size_t>(a.first_frame)] - c0.pose.center_world();
  const double subject_depth =
      glm::dot(to_pelvis, Vec3(c0.pose.camera_from_world_R[0][2], c0.pose.camera_from_world_R[1][2],
                               c0.pose.camera_from_world_R[2][2]));
  st.focus_distance_m = static_cast<float>(a.focus_m > 0 ? a.focus_m : subject_depth);
  // Stage 1 (serial, the render itself parallel over tiles): pose, skin, commit, render, and the
  // visibility queries that need this frame's scene. Stage 2 (serial, in order): the sink. Two
  // tokens, so stage 1 of frame k+1 runs while stage 2 handles frame k, each in its own slot.
  struct Slot {
    render::FrameBuffers fb;
    skin::GroundTruth gt;
    std::vector<Visibility> vis;
    std::array<int, 5> face{};
    double seconds = 0;
    std::uint64_t seed = 0;
    int frame = 0;
  };
  std::array<Slot, 2> slots;
  for (Slot& s : slots) s.fb.allocate(c0.intrinsics.width_px, c0.intrinsics.height_px);
  int next = a.first_frame;
  std::size_t issued = 0;
  std::optional<Error> error;
  auto render_stage = [&](tbb::flow_control& fc) -> Slot* {
    if (next >= last || error) {
      fc.stop();
      return nullptr;
    }
    Slot& s = slots[issued++ % slots.size()];
    const int k = next;
    next += a.frame_step;
    body.set_frame(scene, clip, k, static_cast<float>(a.shutter));
    if (Status st_c = scene.commit(); !st_c.ok()) {
      error = st_c.error();
      fc.stop();
      return nullptr;
    }
    const camera::Camera& cam = cams[static_cast<std::size_t>(k)];
    const camera::Camera& nxt = cams[static_cast<std::size_t>(std::min(k + 1, clip.frames - 1))];
    st.seed = hash_mix({a.seed, a.clip_index, static_cast<std::uint64_t>(Stream::kPixels),
                        static_cast<std::uint64_t>(k)});
    render::RenderJob job{&scene, &cam, &nxt, &st, &s.fb};
    if (Status v = job.validate(); !v.ok()) {
      error = v.error();
      fc.stop();
      return nullptr;
    }
    const auto t0 = std::chrono::steady_clock::now();
    job.run();
    s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    s.frame = k;
    s.seed = st.seed;
    s.gt = body.ground_truth();
    s.vis = joint_visibility(scene, cam, s.gt.joints_world, skeleton.parents, 1);
    for (std::size_t i = 0; i < s.face.size(); ++i) {
      const Vec3 p = s.gt.coco[i];
      if (!cam.project(p).in_frame) {
        s.face[i] = 0;
        continue;
      }
      const Vec3 c = cam.pose.center_world();
      const double dist = glm::length(p - c);
      const render::Hit hit =
          scene.intersect(Vec3f(c), Vec3f((p - c) / dist), 0.0f, static_cast<float>(dist), 0.0f);
      s.face[i] = (!hit.hit || dist - hit.distance < 0.03) ? 2 : 1;
    }
    return &s;
  };
  auto sink_stage = [&](Slot* s) {
    if (s == nullptr || error) return;
    const camera::Camera& cam = cams[static_cast<std::size_t>(s->frame)];
    const FrameResult fr{s->frame, s->fb, cam, s->gt, s->vis, s->face, s->seconds, s->seed};
    if (Status r = sink(fr); !r.ok()) error = r.error();
  };
  tbb::parallel_pipeline(
      slots.size(),
      tbb::make_filter<void, Slot*>(tbb::filter_mode::serial_in_order, render_stage) &
          tbb::make_filter<Slot*, void>(tbb::filter_mode::serial_in_order, sink_stage));
  if (error) return *error;
  if (info != nullptr) {
    info->environment = env_source;
    info->background = bg->source;
    info->sun_irradiance = sun.irradiance.x;
  }
  return Ok{};
}

Status render_command(const RenderArgs& a) {
  if (Status s = validate(a); !s.ok()) return s;
  Result<sim::Clip> clip_r = sim::read_motion_json(a.motion);
  if (!clip_r.ok()) return clip_r.error();
  const sim::Clip& clip = *clip_r;
  if (a.first_frame >= clip.frames)
    return fail("--start", fmt::format("frame {} is outside [0, {}) of {}", a.first_frame,
                                       clip.frames, a.motion));
  std::unique_ptr<tbb::global_control> threads;
  if (a.threads > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<std::size_t>(a.threads));

  // The body.
  const skin::Skeleton skeleton = sim_skeleton();
  std::vector<std::string> warnings;
  skin::GltfLoadOptions lo;
  lo.normalize_weights = a.normalize_weights;
  skin::BodyShape shape;
  shape.height_m = clip.height_m;
  Result<skin::SkinnedMesh> mesh = a.model.empty() ? skin::make_humanoid(skeleton, shape)
                                                   : skin::load_gltf(a.model, &warnings, lo);
  if (!mesh.ok()) return mesh.error();
  for (const std::string& w : warnings)
    std::fprintf(stderr, "actionfarm: warning: %s\n", w.c_str());
  Result<skin::RetargetMap> map = !a.map.empty()    ? skin::load_map(a.map, *mesh, skeleton)
                                  : a.model.empty() ? skin::identity_map(*mesh, skeleton)
                                                    : skin::guess_map(*mesh, skeleton);
  if (!map.ok()) return map.error();

  // The cameras, one per frame.
  std::vector<camera::Camera> cams;
  std::vector<Vec3> points, pelvis;
  subject_points(clip, points, pelvis);
  if (!a.camera.empty()) {
    Result<std::string> text = read_file(a.camera);
    if (!text.ok()) return text.error();
    Result<camera::Camera> c = camera::parse_opencv_camera(*text, a.camera);
    if (!c.ok()) return c.error();
    camera::Intrinsics& in = c->intrinsics;
    const int w = a.width.value_or(in.width_px), h = a.height.value_or(in.height_px);
    if (w != in.width_px || h != in.height_px) {
      // Same field of view at another resolution.
      const double sx = static_cast<double>(w) / in.width_px,
                   sy = static_cast<double>(h) / in.height_px;
      in.fx_px *= sx;
      in.cx_px *= sx;
      in.fy_px *= sy;
      in.cy_px *= sy;
      in.width_px = w;
      in.height_px = h;
      if (Status s = in.validate(a.camera); !s.ok()) return s;
    }
    cams.assign(static_cast<std::size_t>(clip.frames), *c);
  } else {
    camera::SamplerSpec sp;
    sp.distance_m = camera::Distribution::uniform(3.0, 5.5);
    sp.azimuth_deg = camera::Distribution::uniform(-180, 180);
    sp.elevation_deg = camera::Distribution::uniform(0, 25);
    sp.focal_mm = camera::Distribution::uniform(28, 60);
    sp.width_px = a.width.value_or(320);
    sp.height_px = a.height.value_or(240);
    sp.margin_px = std::min(8.0, 0.05 * std::min(sp.width_px, sp.height_px));
    const int npoints = static_cast<int>(points.size()) / clip.frames;
    camera::SubjectTrack subject{clip.frames, npoints, points, pelvis};
    const std::uint64_t cseed =
        hash_mix({a.camera_seed, static_cast<std::uint64_t>(Stream::kCamera)});
    Result<camera::SampledRig> rig = camera::sample_camera(sp, subject, cseed);
    if (!rig.ok()) return fail("--camera-seed", rig.error().what());
    Result<std::vector<camera::Camera>> path =
        camera::camera_path(*rig, camera::PathSpec{}, subject, clip.fps, cseed);
    if (!path.ok()) return fail("--camera-seed", path.error().what());
    cams = std::move(path).value();
  }

  std::error_code ec;
  fs::create_directories(a.out_dir, ec);
  if (ec || !fs::is_directory(a.out_dir))
    return fail("--out", fmt::format("cannot create '{}': {}", a.out_dir,
                                     ec ? ec.message() : "not a directory"));
  nlohmann::json frames = nlohmann::json::array();
  const auto t_start = std::chrono::steady_clock::now();
  std::uint64_t rays = 0;
  int rendered = 0;
  auto sink = [&](const FrameResult& f) -> Status {
    const render::FrameBuffers& fb = f.buffers;
    const int k = f.frame;
    rays += fb.stats.total();
    ++rendered;
    const render::Metadata meta = {{"actionfarm:version", "0.1.0"},
                                   {"actionfarm:motion", a.motion},
                                   {"actionfarm:frame", std::to_string(k)},
                                   {"actionfarm:seed", std::to_string(f.pixel_seed)},
                                   {"actionfarm:spp", std::to_string(a.spp)},
                                   {"actionfarm:bounces", std::to_string(a.bounces)}};
    const fs::path stem = fs::path(a.out_dir) / fmt::format("{:06d}", k);
    if (Status s =
            write_frame_files(fb, stem.string(), a.exr, a.png, a.tonemap, a.exposure_ev, meta);
        !s.ok())
      return s;
    nlohmann::json fj = frame_labels(f);
    fj["rays"] = fb.stats.total();
    frames.push_back(std::move(fj));
    if (!a.quiet)
      std::printf("frame %d: %.3f s, %.2f Mrays/s -> %s.exr\n", k, f.seconds,
                  static_cast<double>(fb.stats.total()) / f.seconds * 1e-6, stem.string().c_str());
    return Ok{};
  };
  PreparedInfo info;
  if (Status s = render_prepared(a, clip, *mesh, *map, cams, sink, &info); !s.ok()) return s;
  const double total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  std::vector<std::string> joint_names(skeleton.names.begin(), skeleton.names.end());
  nlohmann::json doc{
      {"format", "actionfarm.render_labels"},
      {"version", 1},
      {"motion", a.motion},
      {"clip", clip.name},
      {"fps", clip.fps},
      {"joints", joint_names},
      {"settings",
       {{"spp", a.spp},
        {"bounces", a.bounces},
        {"seed", a.seed},
        {"camera", a.camera.empty() ? fmt::format("seed {}", a.camera_seed) : a.camera},
        {"environment", info.environment},
        {"background", info.background},
        {"sun_elevation_deg", a.sun_elevation_deg},
        {"sun_azimuth_deg", a.sun_azimuth_deg},
        {"sun_irradiance", info.sun_irradiance},
        {"turbidity", a.turbidity},
        {"motion_blur", a.motion_blur},
        {"aperture_m", a.aperture_m},
        {"tonemap", a.tonemap},
        {"exposure_ev", a.exposure_ev}}},
      {"frames", frames}};
  if (Status s = write_file_atomic(fs::path(a.out_dir) / "labels.json", doc.dump(1) + "\n");
      !s.ok())
    return s;
  if (!a.quiet)
    std::printf("%s: %d frames in %.2f s (%.2f frames/s, %.2f Mrays/s) -> %s\n", clip.name.c_str(),
                rendered, total, rendered / total, static_cast<double>(rays) / total * 1e-6,
                a.out_dir.c_str());
  return Ok{};
}

}  // namespace farm::pipeline
