// Pipeline benchmarks: H.264 encoding through farm::pipeline::VideoWriter (320×240, 640×480), the
// per-frame stages of a farm clip at the default spec's settings (simulation, pose + skin, BVH
// refit, render, joint visibility, tone map + encode) and the per-clip setup, measured with the
// library's functions on clips of the default spec, and the whole farm (run_farm on the same
// clips of the embedded default spec) at 1 and 2 threads. tests/bench/README.md ("Pipeline and
// farm") combines them into the farm's time budget.
//
// The clips: every 5th clip of the embedded default spec (indices 0, 5, …, 25: authored and
// mutated clips of 6 actions). Their scenes are drawn from the spec the way the farm draws them
// (body shape, colours, camera, sun and sky, props), so the render and encode stages see the
// farm's content.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <farm/base/rng.h>
#include <farm/camera/sampling.h>
#include <farm/pipeline/bridge.h>
#include <farm/pipeline/corpus.h>
#include <farm/pipeline/farm.h>
#include <farm/pipeline/render_bridge.h>
#include <farm/pipeline/video.h>
#include <farm/render/environment.h>
#include <farm/render/image_io.h>
#include <farm/render/renderer.h>
#include <farm/render/scene.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/mutation.h>
#include <farm/skin/humanoid.h>

namespace {

using namespace farm;
namespace fs = std::filesystem;

// Clip indices of the embedded default spec used by every benchmark here.
constexpr int kClips[] = {0, 5, 10, 15, 20, 25};

template <class T>
T must(Result<T> r, const char* what) {
  if (!r.ok()) {
    std::fprintf(stderr, "pipeline_bench: %s: %s\n", what, r.error().what().c_str());
    std::exit(1);
  }
  return std::move(r).value();
}

const pipeline::CorpusSpec& default_spec() {
  static const pipeline::CorpusSpec spec = must(
      pipeline::parse_corpus_spec(pipeline::default_spec_text(), "default", fs::current_path()),
      "default spec");
  return spec;
}

const pipeline::ClipPlan& plan(int index) {
  static const std::vector<pipeline::ClipPlan> p = pipeline::plan_clips(default_spec());
  return p.at(static_cast<std::size_t>(index));
}

std::uint64_t stream(const pipeline::ClipPlan& c, Stream s) {
  return hash_mix({c.seed, static_cast<std::uint64_t>(s)});
}

skin::BodyShape body_shape(const pipeline::ClipPlan& c) {
  const pipeline::CorpusSpec& spec = default_spec();
  Pcg32 rng(stream(c, Stream::kBody));
  skin::BodyShape shape;
  shape.height_m = spec.height_m.sample(rng);
  shape.girth = spec.girth.sample(rng);
  shape.shoulder_width = spec.shoulder_width.sample(rng);
  shape.arm_length = spec.arm_length.sample(rng);
  shape.leg_length = spec.leg_length.sample(rng);
  return shape;
}

// The simulation of a farm clip: the action built (or mutated), compiled at the body's height
// and the spec's fps. The farm then keeps the first max_frames frames.
sim::Clip simulate(const pipeline::ClipPlan& c, double height_m) {
  const pipeline::CorpusSpec& spec = default_spec();
  const sim::Database& db = sim::builtin_database();
  const sim::ActionDesc* desc = db.find_action(c.parts.at(0));  // the default has no sequences
  sim::Action action;
  if (c.mutated) {
    sim::MutationOptions mo;
    mo.strength = spec.mutation_strength;
    action =
        must(sim::mutate(db, *desc,
                         hash_mix({c.seed, static_cast<std::uint64_t>(Stream::kMotion), 0}), mo),
             "mutate")
            .action;
  } else {
    action = must(sim::build_action(db, *desc), "build_action");
  }
  sim::CompileOptions co;
  co.fps = spec.fps;
  co.height_m = height_m;
  co.seed = c.seed;
  co.mutated = c.mutated;
  return must(sim::compile(action, co), "compile");
}

int kept_frames(const sim::Clip& clip) {
  const int max = default_spec().max_frames;
  return max > 0 ? std::min(clip.frames, max) : clip.frames;
}

// One farm clip ready to render: body, camera per frame, the scene (ground, props, sky, sun).
// Not movable once built (the body points at the mesh).
struct ClipScene {
  int index = 0;
  sim::Clip clip;
  int frames = 0;
  skin::SkinnedMesh mesh;
  skin::RetargetMap map;
  std::vector<camera::Camera> cams;
  std::unique_ptr<render::Scene> scene;
  std::unique_ptr<pipeline::RenderBody> body;
  render::RenderSettings settings;
  int committed = -1;  // frame the scene holds

  void set_frame(int k) {
    body->set_frame(*scene, clip, k);
    if (!scene->commit().ok()) std::abort();
    committed = k;
  }
  [[nodiscard]] std::uint64_t pixel_seed(int k) const {
    return hash_mix({plan(index).seed, static_cast<std::uint64_t>(index),
                     static_cast<std::uint64_t>(Stream::kPixels), static_cast<std::uint64_t>(k)});
  }
};

// Builds clip `index` of the default spec as the farm would (the camera sampled for w × h);
// `simulated`: its already simulated clip, else it is simulated here.
std::unique_ptr<ClipScene> make_clip(int index, int w, int h, const sim::Clip* simulated) {
  const pipeline::CorpusSpec& spec = default_spec();
  const pipeline::ClipPlan& c = plan(index);
  auto x = std::make_unique<ClipScene>();
  x->index = index;
  const skin::BodyShape shape = body_shape(c);
  x->clip = simulated != nullptr ? *simulated : simulate(c, shape.height_m);
  x->frames = kept_frames(x->clip);
  const skin::Skeleton skeleton = pipeline::sim_skeleton();
  x->mesh = must(skin::make_humanoid(skeleton, shape), "make_humanoid");
  x->map = must(skin::identity_map(x->mesh, skeleton), "identity_map");
  // Camera keeping the subject framed.
  std::vector<Vec3> points, pelvis;
  pipeline::subject_points(x->clip, points, pelvis);
  const int npoints = static_cast<int>(points.size()) / x->clip.frames;
  const camera::SubjectTrack subject{x->clip.frames, npoints, points, pelvis};
  camera::SamplerSpec sampler = spec.camera.sampler;
  sampler.width_px = w;
  sampler.height_px = h;
  const std::uint64_t cseed = stream(c, Stream::kCamera);
  const camera::SampledRig rig = must(camera::sample_camera(sampler, subject, cseed), "camera");
  x->cams = must(camera::camera_path(rig, spec.camera.path, subject, x->clip.fps, cseed), "path");
  // Lighting and props, drawn in the farm's order.
  Pcg32 light(stream(c, Stream::kLighting));
  render::SkyParams sky;
  sky.sun_elevation_deg = spec.sun_elevation_deg.sample(light);
  sky.sun_azimuth_deg =
      std::fmod(std::fmod(spec.sun_azimuth_deg.sample(light), 360.0) + 360.0, 360.0);
  const double irradiance = spec.sun_irradiance.sample(light);
  const double sun_angle = spec.sun_angle_deg.sample(light);
  sky.turbidity = spec.turbidity.sample(light);
  sky.intensity = spec.sky_intensity.sample(light);
  Pcg32 props_rng(stream(c, Stream::kProps));
  const int props = static_cast<int>(std::lround(spec.props.sample(props_rng)));
  // The scene.
  x->scene = std::make_unique<render::Scene>(must(render::Scene::create(), "scene"));
  pipeline::BodyOptions bo;
  if (spec.random_colors) bo.base_color_override = pipeline::random_body_colors(x->mesh, c.seed);
  x->body = std::make_unique<pipeline::RenderBody>(
      must(pipeline::RenderBody::create(*x->scene, x->mesh, x->map, bo), "body"));
  render::Material g;
  g.base_color = Vec3f(0.35f, 0.33f, 0.30f);
  g.roughness = 0.9f;
  (void)must(x->scene->add_ground_plane(
                 0.0f, 200.0f,
                 render::Vec2f(static_cast<float>(pelvis[0].x), static_cast<float>(pelvis[0].z)),
                 x->scene->add_material(g)),
             "ground");
  for (const pipeline::BoxProp& p :
       pipeline::random_props(props, pelvis, c.seed, x->cams[0].pose.center_world()))
    (void)must(pipeline::add_prop(*x->scene, p), "prop");
  x->scene->set_environment(
      must(render::Environment::from_image(must(render::preetham_sky(sky, 128, "sky"), "sky"), 1.0f,
                                           0.0f, "sky"),
           "environment"));
  render::Sun sun;
  sun.direction = render::sun_direction(sky.sun_elevation_deg, sky.sun_azimuth_deg);
  sun.angular_diameter_deg = static_cast<float>(sun_angle);
  sun.irradiance = Vec3f(static_cast<float>(sky.sun_elevation_deg > 0 ? irradiance : 0.0));
  x->scene->set_sun(sun);
  x->settings.samples_per_pixel = spec.spp;
  x->settings.max_bounces = spec.bounces;
  x->set_frame(0);  // the BVH build
  return x;
}

// The stage benchmarks' clips at the spec's size, built once.
ClipScene& farm_clip(int index) {
  static std::map<int, std::unique_ptr<ClipScene>> cache;
  std::unique_ptr<ClipScene>& x = cache[index];
  if (!x) x = make_clip(index, default_spec().width, default_spec().height, nullptr);
  return *x;
}

// Seconds per unit (an inverted rate, time / n; printed as e.g. "1.53ms").
benchmark::Counter per(double n) {
  return benchmark::Counter(n, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// ---- simulation: action built or mutated + compiled, per clip ----
void BM_Simulate(benchmark::State& state) {
  std::int64_t clips = 0, frames = 0;
  std::vector<double> heights;
  for (int i : kClips) heights.push_back(body_shape(plan(i)).height_m);
  for (auto _ : state)
    for (std::size_t j = 0; j < std::size(kClips); ++j) {
      const sim::Clip clip = simulate(plan(kClips[j]), heights[j]);
      benchmark::DoNotOptimize(clip.angles_deg.data());
      frames += kept_frames(clip);
      ++clips;
    }
  state.counters["s/clip"] = per(static_cast<double>(clips));
  state.counters["s/frame"] = per(static_cast<double>(frames));
}
BENCHMARK(BM_Simulate)->Unit(benchmark::kMillisecond)->UseRealTime();

// ---- per-clip setup: humanoid + retarget map, camera sampling, scene, BVH build ----
void BM_ClipSetup(benchmark::State& state) {
  std::vector<sim::Clip> clips;
  for (int i : kClips) clips.push_back(farm_clip(i).clip);
  std::int64_t n = 0, frames = 0;
  for (auto _ : state)
    for (std::size_t j = 0; j < std::size(kClips); ++j) {
      std::unique_ptr<ClipScene> x =
          make_clip(kClips[j], default_spec().width, default_spec().height, &clips[j]);
      frames += x->frames;
      ++n;
    }
  state.counters["s/clip"] = per(static_cast<double>(n));
  state.counters["s/frame"] = per(static_cast<double>(frames));
}
BENCHMARK(BM_ClipSetup)->Unit(benchmark::kMillisecond)->UseRealTime();

// ---- per frame, frames in order (as the farm poses them) ----
// range(0) = 0: pose + skin into the scene's buffers (RenderBody::set_frame); 1: + commit (refit).
void BM_SceneUpdate(benchmark::State& state) {
  const bool commit = state.range(0) != 0;
  std::size_t j = 0;
  int k = 0;
  std::int64_t frames = 0;
  for (auto _ : state) {
    ClipScene& x = farm_clip(kClips[j]);
    x.body->set_frame(*x.scene, x.clip, k);
    if (commit && !x.scene->commit().ok()) state.SkipWithError("commit failed");
    x.committed = commit ? k : -1;
    ++frames;
    if (++k == x.frames) {
      k = 0;
      j = (j + 1) % std::size(kClips);
    }
  }
  state.counters["s/frame"] = per(static_cast<double>(frames));
  state.counters["vertices"] = static_cast<double>(farm_clip(kClips[0]).mesh.positions.size());
}
BENCHMARK(BM_SceneUpdate)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("refit")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// ---- render: RenderJob::run at the spec's size, spp and bounces; range(0) threads ----
// One iteration = every 4th frame of every clip (48 frames); the scene update is not timed.
void BM_RenderFarmFrame(benchmark::State& state) {
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                              static_cast<std::size_t>(state.range(0)));
  render::FrameBuffers fb;
  fb.allocate(default_spec().width, default_spec().height);
  std::int64_t frames = 0;
  std::uint64_t rays = 0;
  for (auto _ : state)
    for (int i : kClips) {
      ClipScene& x = farm_clip(i);
      for (int k = 0; k < x.frames; k += 4) {
        state.PauseTiming();
        x.set_frame(k);
        render::RenderSettings st = x.settings;
        st.seed = x.pixel_seed(k);
        const camera::Camera& next =
            x.cams[static_cast<std::size_t>(std::min(k + 1, x.clip.frames - 1))];
        const render::RenderJob job{x.scene.get(), &x.cams[static_cast<std::size_t>(k)], &next, &st,
                                    &fb};
        if (!job.validate().ok()) state.SkipWithError("invalid job");
        state.ResumeTiming();
        job.run();
        rays += fb.stats.total();
        ++frames;
      }
    }
  state.counters["frames/s"] =
      benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["s/frame"] = per(static_cast<double>(frames));
  state.counters["Mrays/s"] =
      benchmark::Counter(static_cast<double>(rays) * 1e-6, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_RenderFarmFrame)
    ->Arg(1)
    ->Arg(2)
    ->ArgName("threads")
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// ---- joint visibility (15 rays) per frame, as the farm labels every frame ----
void BM_JointVisibility(benchmark::State& state) {
  ClipScene& x = farm_clip(kClips[0]);
  x.set_frame(10);
  const skin::Skeleton skeleton = pipeline::sim_skeleton();
  std::int64_t frames = 0;
  for (auto _ : state) {
    const std::vector<pipeline::Visibility> v = pipeline::joint_visibility(
        *x.scene, x.cams[10], x.body->ground_truth().joints_world, skeleton.parents, 1);
    benchmark::DoNotOptimize(v.data());
    ++frames;
  }
  state.counters["s/frame"] = per(static_cast<double>(frames));
}
BENCHMARK(BM_JointVisibility)->Unit(benchmark::kMicrosecond)->UseRealTime();

// ---- encoding ----
// Video content: range(2) = 0: the 32 frames of farm clip 25 (turn_around, mutated; the body
// covers 4% of the image, the median over the default's clips, which range 1-9%) rendered at
// w × h with the spec's 8 spp and 1 bounce, each frame with its own pose and pixel seed (so the
// render noise changes every frame, as in the farm), tone-mapped (filmic) to sRGB;
// 1: synthetic, a smooth gradient with a disc moving 2 px a frame and uniform per-pixel noise of
// ±6 levels redrawn every frame (the other kind of test content; x264's speed depends on it).
constexpr int kVideoClip = 25;
struct Video {
  std::vector<std::vector<std::uint8_t>> frames;
  std::vector<render::Image> linear;  // the renders (content 0) before tone mapping
  double body_fraction = 0;           // mean alpha (content 0)
};

const Video& video_content(int w, int h, int content) {
  static std::map<std::tuple<int, int, int>, Video> cache;
  Video& v = cache[{w, h, content}];
  if (!v.frames.empty()) return v;
  if (content == 0) {
    ClipScene* x = nullptr;
    std::unique_ptr<ClipScene> own;
    if (w == default_spec().width && h == default_spec().height) {
      x = &farm_clip(kVideoClip);
    } else {
      own = make_clip(kVideoClip, w, h, &farm_clip(kVideoClip).clip);
      x = own.get();
    }
    ClipScene& c = *x;
    render::FrameBuffers fb;
    fb.allocate(w, h);
    double alpha = 0;
    for (int k = 0; k < c.frames; ++k) {
      c.set_frame(k);
      render::RenderSettings st = c.settings;
      st.seed = c.pixel_seed(k);
      const render::RenderJob job{c.scene.get(), &c.cams[static_cast<std::size_t>(k)], nullptr, &st,
                                  &fb};
      if (!job.validate().ok()) std::abort();
      job.run();
      std::vector<std::uint8_t> rgb;
      render::to_srgb8(fb.rgba, render::Tonemap::kFilmic, 0.0f, rgb);
      v.frames.push_back(std::move(rgb));
      v.linear.push_back(fb.rgba);
      for (int y = 0; y < h; ++y)
        for (int px = 0; px < w; ++px) alpha += fb.rgba.at(px, y, 3);
    }
    v.body_fraction = alpha / (static_cast<double>(w) * h * c.frames);
  } else {
    Pcg32 rng(7);
    for (int k = 0; k < 32; ++k) {
      std::vector<std::uint8_t> rgb(static_cast<std::size_t>(w) * h * 3);
      const double cx = 0.3 * w + 2.0 * k, cy = 0.5 * h, r = 0.15 * h;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const bool disc = (x - cx) * (x - cx) + (y - cy) * (y - cy) < r * r;
          for (int ch = 0; ch < 3; ++ch) {
            double base = disc ? 200.0 - 60.0 * ch : 40.0 + 150.0 * y / h + 30.0 * ch * x / w;
            base += std::floor(rng.uniform() * 13.0) - 6.0;
            rgb[(static_cast<std::size_t>(y) * w + x) * 3 + ch] =
                static_cast<std::uint8_t>(std::clamp(base, 0.0, 255.0));
          }
        }
      v.frames.push_back(std::move(rgb));
    }
  }
  return v;
}

// One iteration = one farm-length clip: open, write every frame, close (flush, MP4 index, fsync,
// rename), as the farm writes a clip's video.
void BM_EncodeH264(benchmark::State& state) {
  const int w = static_cast<int>(state.range(0)), h = static_cast<int>(state.range(1));
  const Video& v = video_content(w, h, static_cast<int>(state.range(2)));
  const fs::path path = fs::temp_directory_path() / "pipeline_bench_video.mp4";
  const double fps = default_spec().fps;
  std::int64_t frames = 0;
  std::uintmax_t bytes = 0;
  for (auto _ : state) {
    Result<pipeline::VideoWriter> writer = pipeline::VideoWriter::open(path, w, h, fps);
    if (!writer.ok()) {
      state.SkipWithError(writer.error().what().c_str());
      break;
    }
    for (const std::vector<std::uint8_t>& f : v.frames)
      if (!writer->write(f).ok()) state.SkipWithError("write failed");
    if (!writer->close().ok()) state.SkipWithError("close failed");
    frames += static_cast<std::int64_t>(v.frames.size());
    bytes = fs::file_size(path);
  }
  fs::remove(path);
  state.counters["frames/s"] =
      benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["s/frame"] = per(static_cast<double>(frames));
  state.counters["kB/frame"] =
      static_cast<double>(bytes) / 1e3 / static_cast<double>(v.frames.size());
  if (state.range(2) == 0) state.counters["body%"] = 100.0 * v.body_fraction;
}
BENCHMARK(BM_EncodeH264)
    ->Args({320, 240, 0})
    ->Args({640, 480, 0})
    ->Args({320, 240, 1})
    ->Args({640, 480, 1})
    ->ArgNames({"w", "h", "synthetic"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The farm's tone map of a frame to the video's 8-bit sRGB (render::to_srgb8, filmic).
void BM_ToSrgb8(benchmark::State& state) {
  const Video& v = video_content(default_spec().width, default_spec().height, 0);
  std::vector<std::uint8_t> rgb;
  std::int64_t frames = 0;
  for (auto _ : state) {
    render::to_srgb8(v.linear[static_cast<std::size_t>(frames) % v.linear.size()],
                     render::Tonemap::kFilmic, 0.0f, rgb);
    benchmark::DoNotOptimize(rgb.data());
    ++frames;
  }
  state.counters["s/frame"] = per(static_cast<double>(frames));
}
BENCHMARK(BM_ToSrgb8)->Unit(benchmark::kMicrosecond)->UseRealTime();

// ---- the whole farm: run_farm on the embedded default spec, clips kClips (--only each, a
// fresh DIR per iteration), range(0) threads. Per clip: everything the farm does (simulation,
// humanoid, camera, scene, render, labels, QA, video, checksums, manifest); not the end-of-run
// COCO files, report and contact sheets, which a full run adds (README: the full run). ----
void BM_Farm(benchmark::State& state) {
  const fs::path dir = fs::temp_directory_path() / "pipeline_bench_farm";
  std::int64_t clips = 0, frames = 0;
  for (auto _ : state) {
    state.PauseTiming();
    fs::remove_all(dir);
    state.ResumeTiming();
    for (int i : kClips) {
      pipeline::FarmArgs a;
      a.out_dir = dir.string();
      a.threads = static_cast<int>(state.range(0));
      a.only_clip = i;
      a.quiet = true;
      Result<pipeline::FarmSummary> s = pipeline::run_farm(a);
      if (!s.ok() || s->failed != 0 || s->rendered != 1) {
        state.SkipWithError(s.ok() ? "a clip failed" : s.error().what().c_str());
        break;
      }
      frames += s->frames;
      ++clips;
    }
  }
  fs::remove_all(dir);
  state.counters["clips/h"] =
      benchmark::Counter(static_cast<double>(clips) * 3600.0, benchmark::Counter::kIsRate);
  state.counters["frames/s"] =
      benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["s/frame"] = per(static_cast<double>(frames));
}
BENCHMARK(BM_Farm)
    ->Arg(1)
    ->Arg(2)
    ->ArgName("threads")
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
