#include <farm/pipeline/farm.h>

#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <tbb/global_control.h>
#include <nlohmann/json.hpp>

#include <farm/base/io.h>
#include <farm/base/json.h>
#include <farm/base/rng.h>
#include <farm/camera/sampling.h>
#include <farm/pipeline/bridge.h>
#include <farm/pipeline/corpus.h>
#include <farm/pipeline/plot.h>
#include <farm/pipeline/preview.h>
#include <farm/pipeline/render_bridge.h>
#include <farm/pipeline/video.h>
#include <farm/render/image_io.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/mutation.h>
#include <farm/skin/humanoid.h>

#include "clip_render.h"
#include "dataset.h"
#include "flow_qa.h"

#ifndef FARM_GIT_REVISION
#define FARM_GIT_REVISION "unknown"
#endif

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr const char* kVersion = "0.1.0";

// Split stream (not a library stream: only the farm draws it).
constexpr std::uint64_t kSplitStream = 101;

const char* const kCoco17[17] = {"nose",       "l_eye",      "r_eye",   "l_ear",   "r_ear",
                                 "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist",
                                 "r_wrist",    "l_hip",      "r_hip",   "l_knee",  "r_knee",
                                 "l_ankle",    "r_ankle"};
const char* const kH36m17[17] = {"pelvis",  "r_hip",      "r_knee",  "r_ankle", "l_hip",
                                 "l_knee",  "l_ankle",    "spine",   "thorax",  "neck_nose",
                                 "head",    "l_shoulder", "l_elbow", "l_wrist", "r_shoulder",
                                 "r_elbow", "r_wrist"};

}  // namespace

namespace detail {

std::string sha256_file(const fs::path& p) {
  Result<std::string> bytes = read_file(p);
  return bytes.ok() ? sha256_hex(*bytes) : std::string();
}

Result<json> read_json(const fs::path& p) {
  Result<std::string> text = read_file(p);
  if (!text.ok()) return text.error();
  return parse_json(*text, p.string());
}

Status write_json(const fs::path& p, const json& j) {
  return write_file_atomic(p, j.dump(1) + "\n");
}

std::string manifest_name(int i, int n) {
  return n == 1 ? std::string("manifest.jsonl")
                : fmt::format("manifest.shard-{}-of-{}.jsonl", i, n);
}

// Manifest entries by clip index, from one manifest file (missing file: none).
std::map<int, json> read_manifest(const fs::path& p) {
  std::map<int, json> out;
  std::ifstream in(p);
  std::string line;
  while (std::getline(in, line)) {
    json j = json::parse(line, nullptr, false);
    if (j.is_object() && j.contains("index")) out[j["index"].get<int>()] = j;
  }
  return out;
}

Status write_manifest(const fs::path& p, const std::map<int, json>& entries) {
  std::string text;
  for (const auto& [i, j] : entries) text += j.dump() + "\n";
  return write_file_atomic(p, text);
}

// The entry's files exist and hash as recorded.
bool entry_verifies(const fs::path& dir, const json& e) {
  if (!e.contains("files") || !e["files"].is_object()) return false;
  for (auto it = e["files"].begin(); it != e["files"].end(); ++it)
    if (sha256_file(dir / it.key()) != it.value().get<std::string>()) return false;
  return true;
}

}  // namespace detail

namespace {

using namespace detail;

// Keeps the first `frames` frames of a clip.
void truncate_clip(sim::Clip& c, int frames) {
  if (frames <= 0 || frames >= c.frames) return;
  c.frames = frames;
  c.angles_deg.resize(static_cast<std::size_t>(frames) * sim::kDofCount);
  c.rates_deg_s.resize(static_cast<std::size_t>(frames) * sim::kDofCount);
  c.root.resize(static_cast<std::size_t>(frames));
  const double end_s = frames / c.fps;
  std::vector<sim::SegmentRecord> segs;
  for (sim::SegmentRecord s : c.segments)
    if (s.begin_s < end_s) {
      s.end_s = std::min(s.end_s, end_s);
      segs.push_back(std::move(s));
    }
  c.segments = std::move(segs);
  std::vector<sim::FrameLabel> labels;
  for (sim::FrameLabel l : c.labels)
    if (l.begin_frame < frames) {
      l.end_frame = std::min(l.end_frame, frames);
      labels.push_back(std::move(l));
    }
  c.labels = std::move(labels);
}

std::string action_at(const sim::Clip& c, int frame, const std::string& fallback) {
  for (const sim::FrameLabel& l : c.labels)
    if (frame >= l.begin_frame && frame < l.end_frame) return l.action;
  return fallback;
}

struct ClipOutcome {
  json entry;           // manifest line
  std::string failure;  // non-empty: the clip failed (QA or I/O), not listed
  int frames = 0;
};

// Everything drawn for one clip.
struct ClipDraws {
  skin::BodyShape shape;
  camera::SampledRig rig;
  RenderArgs args;
  std::string split;
  int props = 0;
};

std::string pick_split(const CorpusSpec& spec, const ClipDraws& d, std::uint64_t clip_seed) {
  if (spec.split_by != "ratio" && spec.holdout_range) {
    const double v = spec.split_by == "camera_azimuth" ? d.rig.azimuth_deg : d.shape.height_m;
    if (v >= spec.holdout_range->first && v < spec.holdout_range->second) return spec.holdout_split;
  }
  Pcg32 rng(hash_mix({clip_seed, kSplitStream}));
  const double u = rng.uniform();
  if (spec.split_by != "ratio") {
    // The clips outside the held-out range are split between the other two by their ratios.
    const bool val_held = spec.holdout_split == "val";
    const double a = spec.ratio_train, b = val_held ? spec.ratio_test : spec.ratio_val;
    const std::string other = val_held ? "test" : "val";
    return (a + b) > 0 && u * (a + b) >= a ? other : "train";
  }
  if (u < spec.ratio_train) return "train";
  if (u < spec.ratio_train + spec.ratio_val) return "val";
  return "test";
}

// The sequence of an action list (one action: itself), mutated per part when asked.
Result<sim::Action> build_clip_action(const CorpusSpec& spec, const sim::Database& db,
                                      const ClipPlan& plan) {
  std::vector<sim::Action> parts;
  for (std::size_t i = 0; i < plan.parts.size(); ++i) {
    const sim::ActionDesc* desc = db.find_action(plan.parts[i]);
    if (desc == nullptr) return fail(plan.id, fmt::format("unknown action '{}'", plan.parts[i]));
    sim::ActionDesc d = *desc;
    if (spec.duration_s) d.duration_s = *spec.duration_s;
    if (!plan.mutated) {
      Result<sim::Action> a = sim::build_action(db, d);
      if (!a.ok()) return a.error();
      parts.push_back(std::move(a).value());
      continue;
    }
    sim::MutationOptions mo;
    mo.strength = spec.mutation_strength;
    Result<sim::Mutated> m = sim::mutate(
        db, d, hash_mix({plan.seed, static_cast<std::uint64_t>(Stream::kMotion), i}), mo);
    if (!m.ok()) return m.error();
    parts.push_back(std::move(m->action));
  }
  if (parts.size() == 1) return std::move(parts[0]);
  return sim::sequence(parts, sim::SpliceOptions{});
}

json vec3(const Vec3& p) { return {p.x, p.y, p.z}; }

class Farm {
 public:
  Farm(const CorpusSpec& spec, fs::path dir, const sim::Database& db)
      : spec_(spec), dir_(std::move(dir)), db_(db), skeleton_(sim_skeleton()) {}

  ClipOutcome render_clip(const ClipPlan& plan);

 private:
  Result<ClipDraws> draw(const ClipPlan& plan, const sim::Clip& clip,
                         std::vector<camera::Camera>& cams);
  const CorpusSpec& spec_;
  fs::path dir_;
  const sim::Database& db_;
  skin::Skeleton skeleton_;
};

Result<ClipDraws> Farm::draw(const ClipPlan& plan, const sim::Clip& clip,
                             std::vector<camera::Camera>& cams) {
  ClipDraws d;
  // Camera: sampled to keep the subject framed, then moved along the path.
  std::vector<Vec3> points, pelvis;
  subject_points(clip, points, pelvis);
  const int npoints = static_cast<int>(points.size()) / clip.frames;
  camera::SubjectTrack subject{clip.frames, npoints, points, pelvis};
  const std::uint64_t cseed = hash_mix({plan.seed, static_cast<std::uint64_t>(Stream::kCamera)});
  Result<camera::SampledRig> rig = camera::sample_camera(spec_.camera.sampler, subject, cseed);
  if (!rig.ok()) return fail(plan.id + ": camera", rig.error().what());
  d.rig = *rig;
  Result<std::vector<camera::Camera>> path =
      camera::camera_path(*rig, spec_.camera.path, subject, clip.fps, cseed);
  if (!path.ok()) return fail(plan.id + ": camera path", path.error().what());
  cams = std::move(path).value();
  // Lighting and scene.
  Pcg32 light(hash_mix({plan.seed, static_cast<std::uint64_t>(Stream::kLighting)}));
  RenderArgs& a = d.args;
  a.sun_elevation_deg = spec_.sun_elevation_deg.sample(light);
  a.sun_azimuth_deg =
      std::fmod(std::fmod(spec_.sun_azimuth_deg.sample(light), 360.0) + 360.0, 360.0);
  a.sun_irradiance = spec_.sun_irradiance.sample(light);
  a.sun_angle_deg = spec_.sun_angle_deg.sample(light);
  a.turbidity = spec_.turbidity.sample(light);
  a.sky_intensity = spec_.sky_intensity.sample(light);
  const double env_u = light.uniform(), rot_u = light.uniform();
  a.env_strength = spec_.env_strength.sample(light);
  if (!spec_.env_maps.empty()) {
    a.env_map = spec_.env_maps[std::min(
        spec_.env_maps.size() - 1,
        static_cast<std::size_t>(env_u * static_cast<double>(spec_.env_maps.size())))];
    a.env_rotation_deg = 360.0 * rot_u;
  }
  Pcg32 scene(hash_mix({plan.seed, static_cast<std::uint64_t>(Stream::kProps)}));
  d.props = static_cast<int>(std::lround(spec_.props.sample(scene)));
  a.props = d.props;
  const double tex_u = scene.uniform();
  a.ground = spec_.ground;
  if (!spec_.ground_textures.empty()) {
    a.ground_texture = spec_.ground_textures[std::min(
        spec_.ground_textures.size() - 1,
        static_cast<std::size_t>(tex_u * static_cast<double>(spec_.ground_textures.size())))];
    a.ground_tile_m = spec_.ground_tile_m;
  }
  a.background = spec_.backgrounds.empty() ? std::string("sky") : spec_.backgrounds;
  a.body_colors_seed = spec_.random_colors ? plan.seed : 0;
  a.spp = spec_.spp;
  a.bounces = spec_.bounces;
  a.motion_blur = spec_.motion_blur;
  a.shutter = spec_.shutter;
  a.tonemap = spec_.tonemap;
  a.exposure_ev = spec_.exposure_ev;
  a.seed = plan.seed;
  a.clip_index = static_cast<std::uint64_t>(plan.index);
  a.quiet = true;
  return d;
}

ClipOutcome Farm::render_clip(const ClipPlan& plan) {
  ClipOutcome out;
  auto failed = [&](const std::string& why) {
    out.failure = why;
    return out;
  };
  // Body shape first (the motion is simulated for this stature).
  skin::BodyShape shape;
  {
    Pcg32 body(hash_mix({plan.seed, static_cast<std::uint64_t>(Stream::kBody)}));
    shape.height_m = spec_.height_m.sample(body);
    shape.girth = spec_.girth.sample(body);
    shape.shoulder_width = spec_.shoulder_width.sample(body);
    shape.arm_length = spec_.arm_length.sample(body);
    shape.leg_length = spec_.leg_length.sample(body);
  }
  Result<sim::Action> action = build_clip_action(spec_, db_, plan);
  if (!action.ok()) return failed(action.error().what());
  sim::CompileOptions co;
  co.fps = spec_.fps;
  co.height_m = shape.height_m;
  co.seed = plan.seed;
  co.mutated = plan.mutated;
  Result<sim::Clip> clip_r = sim::compile(*action, co);
  if (!clip_r.ok()) return failed(clip_r.error().what());
  sim::Clip clip = std::move(clip_r).value();
  clip.name = plan.id;
  truncate_clip(clip, spec_.max_frames);
  if (clip.frames < 2) return failed(fmt::format("{}: only {} frames", plan.id, clip.frames));
  Result<skin::SkinnedMesh> mesh = skin::make_humanoid(skeleton_, shape);
  if (!mesh.ok()) return failed(mesh.error().what());
  Result<skin::RetargetMap> map = skin::identity_map(*mesh, skeleton_);
  if (!map.ok()) return failed(map.error().what());
  std::vector<camera::Camera> cams;
  Result<ClipDraws> draws = draw(plan, clip, cams);
  if (!draws.ok()) return failed(draws.error().what());
  draws->shape = shape;
  const std::string split = pick_split(spec_, *draws, plan.seed);

  // Everything is written into a hidden temporary folder, renamed into place when complete.
  char host[256] = {};
  if (::gethostname(host, sizeof host - 1) != 0) host[0] = 0;
  const fs::path tmp = dir_ / "clips" / fmt::format(".{}.tmp-{}-{}", plan.id, host, ::getpid());
  const fs::path final_dir = dir_ / "clips" / plan.id;
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(spec_.exr || spec_.png ? tmp / "frames" : tmp, ec);
  if (ec) return failed(fmt::format("{}: cannot create: {}", tmp.string(), ec.message()));
  std::optional<VideoWriter> video;
  if (spec_.video) {
    Result<VideoWriter> v =
        VideoWriter::open(tmp / "video.mp4", spec_.width, spec_.height, clip.fps);
    if (!v.ok()) return failed(v.error().what());
    video.emplace(std::move(v).value());
  }
  std::optional<VideoWriter> lossless, overlay;
  if (spec_.lossless_video) {
    Result<VideoWriter> v = VideoWriter::open(tmp / "video.avi", spec_.width, spec_.height,
                                              clip.fps, VideoCodec::kFfv1Avi);
    if (!v.ok()) return failed(v.error().what());
    lossless.emplace(std::move(v).value());
  }
  if (spec_.overlay_video) {
    Result<VideoWriter> v =
        VideoWriter::open(tmp / "overlay.mp4", spec_.width, spec_.height, clip.fps);
    if (!v.ok()) return failed(v.error().what());
    overlay.emplace(std::move(v).value());
  }
  const render::Tonemap tm =
      spec_.tonemap == "filmic" ? render::Tonemap::kFilmic : render::Tonemap::kStandard;
  std::vector<std::uint8_t> rgb8;
  json frames = json::array();
  std::string qa;
  FlowQa flow_qa;
  auto sink = [&](const FrameResult& f) -> Status {
    const render::FrameBuffers& fb = f.buffers;
    if (video || lossless || overlay)
      render::to_srgb8(fb.rgba, tm, static_cast<float>(spec_.exposure_ev), rgb8);
    if (video)
      if (Status s = video->write(rgb8); !s.ok()) return s;
    if (lossless)
      if (Status s = lossless->write(rgb8); !s.ok()) return s;
    const fs::path stem = tmp / "frames" / fmt::format("{:06d}", f.frame);
    const render::Metadata meta = {{"actionfarm:version", kVersion},
                                   {"actionfarm:clip", plan.id},
                                   {"actionfarm:frame", std::to_string(f.frame)},
                                   {"actionfarm:seed", std::to_string(f.pixel_seed)},
                                   {"actionfarm:spec_hash", spec_.hash}};
    if (Status s = write_frame_files(fb, stem.string(), spec_.exr, spec_.png, spec_.tonemap,
                                     spec_.exposure_ev, meta);
        !s.ok())
      return s;
    json fj = frame_labels(f);
    fj["action"] = action_at(clip, f.frame, plan.action);
    // Body mask: bbox and area from the alpha (body coverage) channel.
    const int w = fb.rgba.width, h = fb.rgba.height;
    int x0 = w, y0 = h, x1 = -1, y1 = -1, area = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        if (fb.rgba.at(x, y, 3) >= 0.5f) {
          ++area;
          x0 = std::min(x0, x);
          y0 = std::min(y0, y);
          x1 = std::max(x1, x);
          y1 = std::max(y1, y);
        }
    fj["bbox"] = area > 0 ? json{x0, y0, x1 - x0 + 1, y1 - y0 + 1} : json{0, 0, 0, 0};
    fj["area"] = area;
    // COCO-17 and Human3.6M-17 layouts (2D, 3D world, visibility).
    const skin::GroundTruth& gt = f.truth;
    const auto& J = gt.joints_world;
    auto joint = [&](const char* n) { return J[static_cast<std::size_t>(skeleton_.find(n))]; };
    std::array<Vec3, 17> h36 = {joint("sacroiliac"), joint("r_hip"),   joint("r_knee"),
                                joint("r_ankle"),    joint("l_hip"),   joint("l_knee"),
                                joint("l_ankle"),    Vec3(0.0),        Vec3(0.0),
                                gt.coco[0],          gt.head_top,      joint("l_shoulder"),
                                joint("l_elbow"),    joint("l_wrist"), joint("r_shoulder"),
                                joint("r_elbow"),    joint("r_wrist")};
    h36[8] = 0.5 * (joint("l_shoulder") + joint("r_shoulder"));  // thorax
    h36[7] = 0.5 * (joint("sacroiliac") + h36[8]);               // spine
    auto coco_vis = [&](int k) -> int {
      // Joints share the skeleton's visibility; face points are tested on the surface.
      const int sj = k < 5 ? -1 : skeleton_.find(kCoco17[k]);
      if (sj < 0) return f.face_visibility[static_cast<std::size_t>(k)];
      const Visibility v = f.visibility[static_cast<std::size_t>(sj)];
      return v == Visibility::kOutOfFrame ? 0 : v == Visibility::kVisible ? 2 : 1;
    };
    json c2 = json::array(), c3 = json::array(), cv = json::array(), h2 = json::array(),
         h3 = json::array();
    for (int k = 0; k < 17; ++k) {
      const camera::Projected p = f.camera.project(gt.coco[static_cast<std::size_t>(k)]);
      c2.push_back({p.pixel.x, p.pixel.y});
      c3.push_back(vec3(gt.coco[static_cast<std::size_t>(k)]));
      cv.push_back(coco_vis(k));
      const camera::Projected q = f.camera.project(h36[static_cast<std::size_t>(k)]);
      h2.push_back({q.pixel.x, q.pixel.y});
      h3.push_back(vec3(h36[static_cast<std::size_t>(k)]));
    }
    fj["coco17_2d"] = c2;
    fj["coco17_3d_world"] = c3;
    fj["coco17_visibility"] = cv;
    fj["h36m17_2d"] = h2;
    fj["h36m17_3d_world"] = h3;
    // QA on the frame as it is rendered.
    if (area == 0 && qa.empty()) qa = fmt::format("frame {}: no body pixel (blank frame)", f.frame);
    const Vec3 left = gt.rotations[0] * Vec3(1, 0, 0);
    if (glm::dot(joint("l_shoulder") - joint("r_shoulder"), left) <= 0 && qa.empty())
      qa = fmt::format("frame {}: the left shoulder is not on the body's left", f.frame);
    for (std::size_t j = 0; j < f.visibility.size() && qa.empty(); ++j) {
      if (f.visibility[j] != Visibility::kVisible) continue;
      const camera::Projected p = f.camera.project(J[j]);
      const int px = static_cast<int>(p.pixel.x), py = static_cast<int>(p.pixel.y);
      bool on_body = false;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int x = std::clamp(px + dx, 0, w - 1), y = std::clamp(py + dy, 0, h - 1);
          on_body = on_body || fb.rgba.at(x, y, 3) > 0.0f;
        }
      if (!on_body)
        qa = fmt::format("frame {}: {} is labelled visible but its pixel is not on the body",
                         f.frame, skeleton_.names[j]);
    }
    {
      std::vector<FlowQa::Vec2> uv;
      std::vector<bool> visible;
      for (std::size_t j = 0; j < J.size(); ++j) {
        uv.push_back(f.camera.project(J[j]).pixel);
        visible.push_back(f.visibility[j] == Visibility::kVisible);
      }
      flow_qa.add_frame(
          uv, visible, w, h, [&](int x, int y) { return fb.rgba.at(x, y, 3); },
          [&](int x, int y) { return FlowQa::Vec2(fb.flow.at(x, y, 0), fb.flow.at(x, y, 1)); });
    }
    if (overlay) {
      std::vector<std::array<double, 2>> uv;
      std::vector<std::string> vis;
      for (const json& p : fj["joints_2d"]) uv.push_back({p[0].get<double>(), p[1].get<double>()});
      for (const json& v : fj["visibility"]) vis.push_back(v.get<std::string>());
      if (Status s = draw_skeleton_rgb(rgb8, w, h, skeleton_.names, uv, vis); !s.ok()) return s;
      if (Status s = overlay->write(rgb8); !s.ok()) return s;
    }
    frames.push_back(std::move(fj));
    return Ok{};
  };
  RenderArgs a = draws->args;
  a.out_dir = tmp.string();
  a.first_frame = 0;
  a.frame_count = -1;
  a.frame_step = 1;
  PreparedInfo info;
  if (Status s = render_prepared(a, clip, *mesh, *map, cams, sink, &info); !s.ok()) {
    fs::remove_all(tmp, ec);
    return failed(s.error().what());
  }
  if (std::optional<std::string> f = flow_qa.failure(); f && qa.empty()) qa = *f;
  if (!qa.empty()) {
    fs::remove_all(tmp, ec);
    return failed(fmt::format("{}: QA: {}", plan.id, qa));
  }

  for (std::optional<VideoWriter>* v : {&video, &lossless, &overlay})
    if (*v)
      if (Status s = (*v)->close(); !s.ok()) {
        fs::remove_all(tmp, ec);
        return failed(s.error().what());
      }
  // The clip's labels.
  json segments = json::array();
  for (const sim::SegmentRecord& s : clip.segments)
    if (s.kind == "actionlet" || s.kind == "transition")
      segments.push_back({{"dof", s.channel},
                          {"kind", s.kind},
                          {"begin_s", s.begin_s},
                          {"end_s", s.end_s},
                          {"begin_frame", static_cast<int>(std::ceil(s.begin_s * clip.fps - 1e-9))},
                          {"end_frame", static_cast<int>(std::ceil(s.end_s * clip.fps - 1e-9))},
                          {"T", s.T},
                          {"amplitude_deg", s.amplitude},
                          {"action", s.action}});
  const camera::SampledRig& rig = draws->rig;
  json labels{{"format", "actionfarm.clip_labels"},
              {"version", 1},
              {"clip_id", plan.id},
              {"clip_index", plan.index},
              {"action", plan.action},
              {"mutated", plan.mutated},
              {"split", split},
              {"seed", plan.seed},
              {"spec_hash", spec_.hash},
              {"fps", clip.fps},
              {"frame_count", clip.frames},
              {"width", spec_.width},
              {"height", spec_.height},
              {"joints", skeleton_.names},
              {"coco17", std::vector<std::string>(std::begin(kCoco17), std::end(kCoco17))},
              {"h36m17", std::vector<std::string>(std::begin(kH36m17), std::end(kH36m17))},
              {"body",
               {{"height_m", shape.height_m},
                {"girth", shape.girth},
                {"shoulder_width", shape.shoulder_width},
                {"arm_length", shape.arm_length},
                {"leg_length", shape.leg_length},
                {"colors_seed", a.body_colors_seed}}},
              {"camera_rig",
               {{"distance_m", rig.distance_m},
                {"azimuth_deg", rig.azimuth_deg},
                {"elevation_deg", rig.elevation_deg},
                {"roll_deg", rig.roll_deg},
                {"focal_mm", rig.focal_mm}}},
              {"lighting",
               {{"sun_elevation_deg", a.sun_elevation_deg},
                {"sun_azimuth_deg", a.sun_azimuth_deg},
                {"sun_irradiance", info.sun_irradiance},
                {"sun_angle_deg", a.sun_angle_deg},
                {"turbidity", a.turbidity},
                {"sky_intensity", a.sky_intensity},
                {"environment", info.environment},
                {"background", info.background}}},
              {"props", draws->props},
              {"actionlets", segments},
              {"qa",
               {{"flow_moves", flow_qa.pairs()},
                {"flow_median_error_px", flow_qa.median_error()},
                {"flow_median_motion_px", flow_qa.median_motion()}}},
              {"frames", frames}};
  if (Status s = write_json(tmp / "labels.json", labels); !s.ok()) {
    fs::remove_all(tmp, ec);
    return failed(s.error().what());
  }
  // Checksums, then into place.
  json files = json::object();
  std::vector<fs::path> paths;
  for (const fs::directory_entry& e : fs::recursive_directory_iterator(tmp))
    if (e.is_regular_file()) paths.push_back(e.path());
  std::sort(paths.begin(), paths.end());
  for (const fs::path& p : paths)
    files[(fs::path("clips") / plan.id / fs::relative(p, tmp)).generic_string()] = sha256_file(p);
  fs::remove_all(final_dir, ec);
  fs::rename(tmp, final_dir, ec);
  if (ec) {
    fs::remove_all(tmp, ec);
    return failed(fmt::format("{}: cannot move into place: {}", final_dir.string(), ec.message()));
  }
  out.frames = clip.frames;
  out.entry = {
      {"id", plan.id},
      {"index", plan.index},
      {"action", plan.action},
      {"split", split},
      {"frames", clip.frames},
      {"labels", fmt::format("clips/{}/labels.json", plan.id)},
      {"video", spec_.video ? json(fmt::format("clips/{}/video.mp4", plan.id)) : json(nullptr)},
      {"video_lossless",
       spec_.lossless_video ? json(fmt::format("clips/{}/video.avi", plan.id)) : json(nullptr)},
      {"overlay",
       spec_.overlay_video ? json(fmt::format("clips/{}/overlay.mp4", plan.id)) : json(nullptr)},
      {"files", files}};
  return out;
}

// COCO keypoints files, one per split, from the labels of `entries` (index order).
Status write_coco(const fs::path& dir, const std::map<int, json>& entries) {
  std::map<std::string, json> images, annotations;
  std::map<std::string, int> next_image;
  for (const char* s : {"train", "val", "test"}) {
    images[s] = json::array();
    annotations[s] = json::array();
    next_image[s] = 1;
  }
  for (const auto& [index, e] : entries) {
    Result<json> labels = read_json(dir / e["labels"].get<std::string>());
    if (!labels.ok()) return labels.error();
    const std::string split = (*labels)["split"];
    const std::string id = (*labels)["clip_id"];
    for (const json& f : (*labels)["frames"]) {
      const int image_id = next_image[split]++;
      images[split].push_back({{"id", image_id},
                               {"file_name", fmt::format("clips/{}/video.mp4", id)},
                               {"clip_id", id},
                               {"frame_index", f["frame"]},
                               {"width", (*labels)["width"]},
                               {"height", (*labels)["height"]},
                               {"action", f["action"]}});
      json kp = json::array();
      int n = 0;
      for (int k = 0; k < 17; ++k) {
        const int v = f["coco17_visibility"][k];
        kp.push_back(v > 0 ? f["coco17_2d"][k][0].get<double>() : 0.0);
        kp.push_back(v > 0 ? f["coco17_2d"][k][1].get<double>() : 0.0);
        kp.push_back(v);
        n += v > 0;
      }
      annotations[split].push_back({{"id", image_id},
                                    {"image_id", image_id},
                                    {"category_id", 1},
                                    {"keypoints", kp},
                                    {"num_keypoints", n},
                                    {"bbox", f["bbox"]},
                                    {"area", f["area"]},
                                    {"iscrowd", 0}});
    }
  }
  // COCO's person skeleton (1-based keypoint indices).
  const json skeleton = json::parse(
      "[[16,14],[14,12],[17,15],[15,13],[12,13],[6,12],[7,13],[6,7],[6,8],[7,9],[8,10],[9,11],"
      "[2,3],[1,2],[1,3],[2,4],[3,5],[4,6],[5,7]]");
  fs::create_directories(dir / "annotations");
  for (const char* s : {"train", "val", "test"}) {
    json doc{
        {"info", {{"description", "actionfarm synthetic human actions"}, {"version", kVersion}}},
        {"images", images[s]},
        {"annotations", annotations[s]},
        {"categories",
         {{{"id", 1},
           {"name", "person"},
           {"supercategory", "person"},
           {"keypoints", std::vector<std::string>(std::begin(kCoco17), std::end(kCoco17))},
           {"skeleton", skeleton}}}}};
    if (Status st = write_file_atomic(
            dir / "annotations" / fmt::format("coco_keypoints_{}.json", s), doc.dump() + "\n");
        !st.ok())
      return st;
  }
  return Ok{};
}

// report/coverage.png: what the dataset covers, from the labels of `entries`.
Status write_report(const fs::path& dir, const std::map<int, json>& entries) {
  std::vector<std::string> actions;
  std::map<std::string, double> per_action, per_split = {{"train", 0}, {"val", 0}, {"test", 0}};
  std::vector<double> az, el, dist, focal, height, girth;
  std::vector<std::string> joints;
  std::vector<double> visible, seen;
  for (const auto& [index, e] : entries) {
    Result<json> lr = read_json(dir / e["labels"].get<std::string>());
    if (!lr.ok()) return lr.error();
    const json& l = *lr;
    const std::string a = l["action"];
    if (!per_action.count(a)) actions.push_back(a);
    per_action[a] += 1;
    per_split[l["split"].get<std::string>()] += 1;
    az.push_back(l["camera_rig"]["azimuth_deg"]);
    el.push_back(l["camera_rig"]["elevation_deg"]);
    dist.push_back(l["camera_rig"]["distance_m"]);
    focal.push_back(l["camera_rig"]["focal_mm"]);
    height.push_back(l["body"]["height_m"]);
    girth.push_back(l["body"]["girth"]);
    if (joints.empty()) {
      joints = l["joints"].get<std::vector<std::string>>();
      visible.assign(joints.size(), 0.0);
      seen.assign(joints.size(), 0.0);
    }
    for (const json& f : l["frames"])
      for (std::size_t j = 0; j < joints.size(); ++j) {
        seen[j] += 1;
        visible[j] += f["visibility"][j] == "visible" ? 1.0 : 0.0;
      }
  }
  auto range = [](const std::vector<double>& v, double pad) {
    double lo = *std::min_element(v.begin(), v.end()), hi = *std::max_element(v.begin(), v.end());
    if (hi - lo < 1e-9) {
      lo -= pad;
      hi += pad;
    }
    return std::pair<double, double>(lo, hi + 1e-9 * (hi - lo));
  };
  std::vector<BarPanel> panels;
  BarPanel pa{"clips per action", "", actions, {}, 12, 0, 1};
  for (const std::string& a : actions) pa.values.push_back(per_action[a]);
  panels.push_back(pa);
  panels.push_back({"clips per split",
                    "",
                    {"train", "val", "test"},
                    {per_split["train"], per_split["val"], per_split["test"]},
                    12,
                    0,
                    1});
  BarPanel vis{"fraction of frames a joint is visible", "", joints, {}, 12, 0, 1};
  for (std::size_t j = 0; j < joints.size(); ++j)
    vis.values.push_back(visible[j] / std::max(1.0, seen[j]));
  panels.push_back(vis);
  auto hist = [&](const char* title, const char* x, const std::vector<double>& v, double pad) {
    const auto [lo, hi] = range(v, pad);
    panels.push_back({title, x, {}, v, 12, lo, hi});
  };
  hist("camera azimuth", "deg", az, 10);
  hist("camera elevation", "deg", el, 5);
  hist("camera distance", "m", dist, 0.5);
  hist("focal length", "mm", focal, 5);
  hist("body height", "m", height, 0.05);
  hist("body girth", "", girth, 0.05);
  std::error_code ec;
  fs::create_directories(dir / "report", ec);
  return plot_panels(panels, fmt::format("dataset coverage: {} clips", entries.size()),
                     dir / "report" / "coverage.png");
}

// Bytes a clip will take on disk, from its frame count and the outputs asked for: rates measured
// on the default spec's renders (pipeline/README.md, "Disk space"), rounded up.
std::uint64_t estimate_clip_bytes(const CorpusSpec& spec, const sim::Database& db,
                                  const ClipPlan& plan) {
  double seconds = 0;
  for (const std::string& part : plan.parts) {
    const sim::ActionDesc* a = db.find_action(part);
    seconds += spec.duration_s ? *spec.duration_s : (a ? a->duration_s : 5.0);
  }
  double frames = std::ceil(seconds * spec.fps) + 1;
  if (spec.max_frames > 0) frames = std::min(frames, static_cast<double>(spec.max_frames));
  const double px = static_cast<double>(spec.width) * spec.height;
  double per_frame = 12e3;  // labels.json
  if (spec.video) per_frame += 0.1 * px;
  if (spec.overlay_video) per_frame += 0.1 * px;
  if (spec.lossless_video) per_frame += 1.6 * px;
  if (spec.exr) per_frame += 28.0 * px;
  if (spec.png) per_frame += 2.5 * px;
  return static_cast<std::uint64_t>(frames * per_frame);
}

std::string human_bytes(std::uint64_t b) {
  const double v = static_cast<double>(b);
  return v >= 1e9 ? fmt::format("{:.2f} GB", v / 1e9) : fmt::format("{:.1f} MB", v / 1e6);
}

}  // namespace

namespace detail {

json dataset_json(const CorpusSpec& spec, const std::vector<ClipPlan>& plan) {
  json ids = json::array();
  for (const ClipPlan& c : plan) ids.push_back(c.id);
  return {{"format", "actionfarm.dataset"},
          {"version", 1},
          {"name", spec.name},
          {"spec_hash", spec.hash},
          {"spec", json::parse(spec.canonical)},
          {"clips", ids}};
}

json provenance_json(const CorpusSpec& spec) {
  json assets = json::array();
  assets.push_back({{"asset", "builtin:assets/actions/vocabulary.json"},
                    {"licence", "actionfarm (project data)"}});
  auto add = [&](const std::string& p, const char* role) {
    assets.push_back(
        {{"asset", p}, {"role", role}, {"sha256", sha256_file(p)}, {"licence", "user-supplied"}});
  };
  if (!spec.database.empty()) add(spec.database, "action database");
  for (const std::string& p : spec.env_maps) add(p, "environment map");
  for (const std::string& p : spec.ground_textures) add(p, "ground texture");
  if (!spec.backgrounds.empty()) {
    std::vector<fs::path> files;
    for (const fs::directory_entry& e : fs::directory_iterator(spec.backgrounds))
      if (e.is_regular_file()) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) add(f.string(), "background");
  }
  return {{"tool", "actionfarm"},
          {"version", kVersion},
          {"git_revision", FARM_GIT_REVISION},
          {"spec_hash", spec.hash},
          {"spec", json::parse(spec.canonical)},
          {"body_model",
           "parametric humanoid generated per clip (skin::make_humanoid); shape in "
           "each clip's labels.json"},
          {"assets", assets}};
}

Result<CorpusSpec> load_spec(const std::string& path) {
  if (path.empty())
    return parse_corpus_spec(default_spec_text(), "builtin:default.json", fs::current_path());
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  return parse_corpus_spec(*text, path, fs::absolute(path).parent_path());
}

Status open_dataset(const CorpusSpec& spec, const std::vector<ClipPlan>& plan,
                    const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir / "clips", ec);
  if (ec) return fail("--out", fmt::format("cannot create '{}': {}", dir.string(), ec.message()));
  // One DIR, one spec.
  const fs::path dataset = dir / "dataset.json";
  if (fs::exists(dataset)) {
    Result<json> d = read_json(dataset);
    if (!d.ok()) return d.error();
    if ((*d).value("spec_hash", std::string()) != spec.hash)
      return fail("--out",
                  fmt::format("'{}' holds the dataset of another spec (hash {} ≠ {}); "
                              "use another folder",
                              dir.string(), (*d).value("spec_hash", std::string("?")), spec.hash));
  } else if (Status s = write_json(dataset, dataset_json(spec, plan)); !s.ok()) {
    return s.error();
  }
  return write_json(dir / "provenance.json", provenance_json(spec));
}

std::map<int, json> all_manifest_entries(const fs::path& dir, const fs::path& first) {
  std::map<int, json> out = read_manifest(first);
  std::vector<fs::path> files;
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("manifest", 0) == 0 && e.path().extension() == ".jsonl" && e.path() != first)
      files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files)
    for (auto& [i, j] : read_manifest(f)) out.emplace(i, std::move(j));
  return out;
}

}  // namespace detail

Result<FarmSummary> run_farm(const FarmArgs& args) {
  if (args.shard_count < 1)
    return fail("--shard", fmt::format("shard count {} must be >= 1", args.shard_count));
  if (args.shard_index < 0 || args.shard_index >= args.shard_count)
    return fail("--shard", fmt::format("shard index {} is outside [0, {})", args.shard_index,
                                       args.shard_count));
  if (args.threads < 0) return fail("--threads", fmt::format("{} must be >= 0", args.threads));
  Result<CorpusSpec> spec = load_spec(args.spec);
  if (!spec.ok()) return spec.error();
  sim::Database custom;
  const sim::Database* db = &sim::builtin_database();
  if (!spec->database.empty()) {
    Result<sim::Database> d = sim::load_database(spec->database);
    if (!d.ok()) return d.error();
    custom = std::move(d).value();
    db = &custom;
  }
  const std::vector<ClipPlan> plan = plan_clips(*spec);
  if (args.only_clip && (*args.only_clip < 0 || *args.only_clip >= static_cast<int>(plan.size())))
    return fail("--only", fmt::format("clip {} is outside [0, {})", *args.only_clip, plan.size()));
  const fs::path dir = args.out_dir;
  if (Status s = open_dataset(*spec, plan, dir); !s.ok()) return s.error();
  // Leftovers of a killed run of this shard (other shards may be writing into DIR right now).
  std::error_code ec;
  std::set<std::string> mine;
  for (const ClipPlan& c : plan)
    if (c.index % args.shard_count == args.shard_index) mine.insert(c.id);
  for (const fs::directory_entry& e : fs::directory_iterator(dir / "clips", ec)) {
    const std::string name = e.path().filename().string();
    const std::size_t tmp = name.find(".tmp-");
    if (name.rfind('.', 0) == 0 && tmp != std::string::npos && mine.count(name.substr(1, tmp - 1)))
      fs::remove_all(e.path(), ec);
  }

  std::unique_ptr<tbb::global_control> threads;
  if (args.threads > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<std::size_t>(args.threads));
  const fs::path manifest = dir / manifest_name(args.shard_index, args.shard_count);
  // Finished clips: this shard's manifest first, then any other (a merged manifest.jsonl, the
  // manifests of another shard count); entries found elsewhere are copied into this one.
  const std::map<int, json> known = all_manifest_entries(dir, manifest);
  std::map<int, json> entries;
  for (const ClipPlan& c : plan) {
    auto it = known.find(c.index);
    if (c.index % args.shard_count == args.shard_index && it != known.end() &&
        it->second.value("id", std::string()) == c.id)
      entries[c.index] = it->second;
  }
  FarmSummary sum;
  std::vector<const ClipPlan*> todo;
  for (const ClipPlan& c : plan) {
    if (c.index % args.shard_count != args.shard_index) continue;
    if (args.only_clip && c.index != *args.only_clip) continue;
    ++sum.planned;
    auto it = known.find(c.index);
    if (it != known.end() && it->second.value("id", std::string()) == c.id &&
        entry_verifies(dir, it->second)) {
      ++sum.skipped;
      continue;
    }
    entries.erase(c.index);
    todo.push_back(&c);
  }
  // Disk: refuse to start what cannot fit (finished clips stay; the estimate is documented).
  std::uint64_t need = 0;
  for (const ClipPlan* c : todo) need += estimate_clip_bytes(*spec, *db, *c);
  struct statvfs fs_info {};
  if (args.check_space && !todo.empty() && ::statvfs(dir.c_str(), &fs_info) == 0) {
    const std::uint64_t avail =
        static_cast<std::uint64_t>(fs_info.f_bavail) * static_cast<std::uint64_t>(fs_info.f_frsize);
    if (need > avail)
      return fail("--out",
                  fmt::format("the {} clip(s) left need about {}, and '{}' has {} free; "
                              "free space, use --shard, or --no-space-check",
                              todo.size(), human_bytes(need), dir.string(), human_bytes(avail)));
  }
  const bool tty = ::isatty(STDOUT_FILENO) != 0 && !args.log_json;
  auto log = [&](const std::string& text, const json& j) {
    if (args.quiet) return;
    if (args.log_json)
      std::printf("%s\n", j.dump().c_str());
    else if (tty)
      std::printf("\r\033[K%s", text.c_str());
    else
      std::printf("%s\n", text.c_str());
    std::fflush(stdout);
  };
  Farm farm(*spec, dir, *db);
  const auto t0 = std::chrono::steady_clock::now();
  int done = 0;
  bool disk_full = false;
  for (const ClipPlan* c : todo) {
    ClipOutcome o = farm.render_clip(*c);
    ++done;
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::string failure = o.failure;
    if (failure.empty()) {
      entries[c->index] = o.entry;
      if (Status s = write_manifest(manifest, entries); !s.ok()) {
        entries.erase(c->index);  // in place but not listed: rendered again on resume
        failure = s.error().what();
      }
    }
    if (!failure.empty()) {
      ++sum.failed;
      std::fprintf(stderr, "%sactionfarm: clip %d failed: %s (replay: actionfarm farm --only %d)\n",
                   tty ? "\n" : "", c->index, failure.c_str(), c->index);
      // A full disk fails every clip after it: stop, keeping what is finished.
      if (failure.find(std::strerror(ENOSPC)) != std::string::npos) {
        std::fprintf(stderr,
                     "actionfarm: the disk under '%s' is full: stopping after %d clip(s); "
                     "free space and run the same command again to resume\n",
                     dir.c_str(), sum.rendered);
        sum.failed += static_cast<int>(todo.size()) - done;
        disk_full = true;
        sum.disk_full = true;
        break;
      }
    } else {
      ++sum.rendered;
      sum.frames += o.frames;
    }
    const double fps = static_cast<double>(sum.frames) / std::max(1e-9, elapsed);
    const double eta =
        elapsed / done * static_cast<double>(todo.size() - static_cast<std::size_t>(done));
    const int bar = static_cast<int>(30.0 * (sum.skipped + done) / std::max(1, sum.planned));
    log(fmt::format("[{}{}] {}/{} clips, {:.1f} frames/s, ETA {:.0f} s, {}", std::string(bar, '#'),
                    std::string(30 - bar, '.'), sum.skipped + done, sum.planned, fps, eta, c->id),
        {{"event", "clip"},
         {"id", c->id},
         {"index", c->index},
         {"ok", failure.empty()},
         {"done", sum.skipped + done},
         {"total", sum.planned},
         {"frames_per_s", fps},
         {"eta_s", eta}});
  }
  if (tty && !args.quiet) std::printf("\n");
  // (After a full disk the last good manifest is on disk already.)
  if (Status s = write_manifest(manifest, entries); !s.ok() && !disk_full) return s.error();
  // A whole (unsharded) run writes the COCO files; shards leave them to `merge`.
  if (args.shard_count == 1 && !args.only_clip && !entries.empty() && !disk_full) {
    if (Status s = write_coco(dir, entries); !s.ok()) return s.error();
    if (Status s = write_report(dir, entries); !s.ok()) return s.error();
    if (Status s = write_contact_sheets(dir, dir / "preview"); !s.ok()) return s.error();
  }
  return sum;
}

Status merge_datasets(const std::vector<std::string>& inputs, const std::string& out) {
  if (inputs.empty()) return fail("merge", "no input folders");
  std::string hash;
  json dataset;
  std::map<int, json> entries;
  std::map<int, std::string> source;
  for (const std::string& in : inputs) {
    Result<json> d = read_json(fs::path(in) / "dataset.json");
    if (!d.ok()) return d.error();
    if (hash.empty()) {
      hash = (*d)["spec_hash"];
      dataset = *d;
    } else if ((*d)["spec_hash"] != hash) {
      return fail(in, fmt::format("holds another spec's dataset (hash {} ≠ {})",
                                  (*d)["spec_hash"].get<std::string>(), hash));
    }
    std::error_code ec;
    for (const fs::directory_entry& e : fs::directory_iterator(in, ec)) {
      const std::string name = e.path().filename().string();
      if (name.rfind("manifest", 0) != 0 || e.path().extension() != ".jsonl") continue;
      for (auto& [i, j] : read_manifest(e.path()))
        if (!entries.count(i) && entry_verifies(in, j)) {
          entries[i] = j;
          source[i] = in;
        }
    }
  }
  // Every clip of the plan must be there.
  std::vector<std::string> missing;
  const json& ids = dataset["clips"];
  for (std::size_t i = 0; i < ids.size(); ++i)
    if (!entries.count(static_cast<int>(i))) missing.push_back(ids[i].get<std::string>());
  if (!missing.empty()) {
    std::string list;
    for (const std::string& m : missing) {
      if (!list.empty()) list += ", ";
      list += m;
    }
    return fail("merge", fmt::format("{} clip(s) missing: {}", missing.size(), list));
  }
  const fs::path dst = out;
  std::error_code ec;
  fs::create_directories(dst / "clips", ec);
  if (ec) return fail(out, fmt::format("cannot create: {}", ec.message()));
  if (fs::exists(dst / "dataset.json")) {
    Result<json> d = read_json(dst / "dataset.json");
    if (!d.ok()) return d.error();
    if ((*d)["spec_hash"] != hash) return fail(out, "holds another spec's dataset");
  }
  for (const auto& [i, e] : entries) {
    const fs::path from = fs::path(source[i]) / "clips" / e["id"].get<std::string>();
    const fs::path to = dst / "clips" / e["id"].get<std::string>();
    if (fs::equivalent(fs::path(source[i]), dst, ec)) continue;
    fs::remove_all(to, ec);
    fs::copy(from, to, fs::copy_options::recursive, ec);
    if (ec) return fail(to.string(), fmt::format("cannot copy: {}", ec.message()));
  }
  if (Status s = write_json(dst / "dataset.json", dataset); !s.ok()) return s;
  if (!fs::exists(dst / "provenance.json"))
    fs::copy_file(fs::path(source.begin()->second) / "provenance.json", dst / "provenance.json",
                  ec);
  if (Status s = write_manifest(dst / "manifest.jsonl", entries); !s.ok()) return s;
  for (const fs::directory_entry& e : fs::directory_iterator(dst, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("manifest.shard-", 0) == 0) fs::remove(e.path(), ec);
  }
  if (Status s = write_coco(dst, entries); !s.ok()) return s;
  if (Status s = write_report(dst, entries); !s.ok()) return s;
  return write_contact_sheets(dst, dst / "preview");
}

Result<std::vector<std::string>> verify_dataset(const std::string& dir_s) {
  const fs::path dir = dir_s;
  Result<json> dataset = read_json(dir / "dataset.json");
  if (!dataset.ok()) return dataset.error();
  if ((*dataset).value("format", std::string()) != "actionfarm.dataset")
    return fail(dir_s, "not an actionfarm dataset (dataset.json format)");
  std::vector<std::string> problems;
  const std::map<int, json> entries = read_manifest(dir / "manifest.jsonl");
  const json& ids = (*dataset)["clips"];
  for (std::size_t i = 0; i < ids.size(); ++i)
    if (!entries.count(static_cast<int>(i)))
      problems.push_back(fmt::format("{}: not in manifest.jsonl", ids[i].get<std::string>()));
  for (const auto& [index, e] : entries) {
    const std::string id = e["id"];
    for (auto it = e["files"].begin(); it != e["files"].end(); ++it)
      if (sha256_file(dir / it.key()) != it.value().get<std::string>())
        problems.push_back(fmt::format("{}: checksum mismatch", it.key()));
    Result<json> labels = read_json(dir / e["labels"].get<std::string>());
    if (!labels.ok()) {
      problems.push_back(labels.error().what());
      continue;
    }
    const json& L = *labels;
    if (L.value("format", std::string()) != "actionfarm.clip_labels" ||
        L.value("version", 0) != 1) {
      problems.push_back(fmt::format("{}: labels.json format/version", id));
      continue;
    }
    const int nframes = L["frame_count"];
    if (static_cast<int>(L["frames"].size()) != nframes || e["frames"] != nframes)
      problems.push_back(
          fmt::format("{}: {} label frames, {} declared", id, L["frames"].size(), nframes));
    for (const char* key : {"video", "video_lossless", "overlay"}) {
      if (!e.contains(key) || e[key].is_null()) continue;
      Result<VideoInfo> v = read_video_info(dir / e[key].get<std::string>());
      if (!v.ok())
        problems.push_back(v.error().what());
      else if (v->frames != nframes)
        problems.push_back(
            fmt::format("{}: {} has {} frames, labels {}", id, key, v->frames, nframes));
    }
    const std::vector<std::string> names = L["joints"];
    // Flow QA again when the clip kept its EXR frames (the flow AOV): as the farm runs it.
    if (fs::exists(dir / "clips" / id / "frames" / "000000.exr")) {
      FlowQa flow_qa;
      for (const json& f : L["frames"]) {
        const int k = f["frame"];
        Result<render::ExrChannels> exr =
            render::read_exr(dir / "clips" / id / "frames" / fmt::format("{:06d}.exr", k));
        if (!exr.ok()) {
          problems.push_back(exr.error().what());
          break;
        }
        const auto at = [&](const char* ch) {
          return static_cast<int>(std::find(exr->names.begin(), exr->names.end(), ch) -
                                  exr->names.begin());
        };
        const int ca = at("A"), cx = at("flow.X"), cy = at("flow.Y");
        const render::Image& im = exr->image;
        if (cx >= im.channels || cy >= im.channels || ca >= im.channels) {
          problems.push_back(fmt::format("{} frame {}: EXR without A / flow.X / flow.Y", id, k));
          break;
        }
        std::vector<FlowQa::Vec2> uv;
        std::vector<bool> visible;
        for (std::size_t j = 0; j < names.size(); ++j) {
          uv.emplace_back(f["joints_2d"][j][0].get<double>(), f["joints_2d"][j][1].get<double>());
          visible.push_back(f["visibility"][j] == "visible");
        }
        flow_qa.add_frame(
            uv, visible, im.width, im.height, [&](int x, int y) { return im.at(x, y, ca); },
            [&](int x, int y) { return FlowQa::Vec2(im.at(x, y, cx), im.at(x, y, cy)); });
      }
      if (std::optional<std::string> bad = flow_qa.failure(); bad)
        problems.push_back(fmt::format("{}: {}", id, *bad));
    }
    auto find = [&](const char* n) {
      return static_cast<std::size_t>(std::find(names.begin(), names.end(), n) - names.begin());
    };
    for (const json& f : L["frames"]) {
      const int k = f["frame"];
      camera::Camera cam;
      const json& c = f["camera"];
      cam.intrinsics.width_px = c["width"];
      cam.intrinsics.height_px = c["height"];
      cam.intrinsics.fx_px = c["K"][0][0];
      cam.intrinsics.cx_px = c["K"][0][2];
      cam.intrinsics.fy_px = c["K"][1][1];
      cam.intrinsics.cy_px = c["K"][1][2];
      cam.intrinsics.distortion = {c["dist"][0], c["dist"][1], c["dist"][2], c["dist"][3],
                                   c["dist"][4]};
      for (int r = 0; r < 3; ++r)
        for (int q = 0; q < 3; ++q) cam.pose.camera_from_world_R[q][r] = c["R"][r][q].get<double>();
      cam.pose.camera_from_world_t = Vec3(c["t"][0], c["t"][1], c["t"][2]);
      double worst = 0;
      std::vector<Vec3> j3;
      for (std::size_t j = 0; j < f["joints_3d_world"].size(); ++j) {
        const json& p = f["joints_3d_world"][j];
        j3.emplace_back(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
        const camera::Projected pr = cam.project(j3.back());
        worst = std::max(worst,
                         glm::length(pr.pixel - camera::Vec2(f["joints_2d"][j][0].get<double>(),
                                                             f["joints_2d"][j][1].get<double>())));
      }
      if (worst > 0.01)
        problems.push_back(
            fmt::format("{} frame {}: 2D labels are {:.4f} px from the projection "
                        "of the 3D labels",
                        id, k, worst));
      // Left/right: the body faces along (left hip − right hip) × up, where its nose is.
      const Vec3 lh = j3[find("l_hip")], rh = j3[find("r_hip")], pelvis = j3[find("sacroiliac")];
      const Vec3 head = j3[find("skullbase")];
      const Vec3 forward = glm::cross(lh - rh, head - pelvis);
      const json& nose = f["coco17_3d_world"][0];
      const Vec3 n(nose[0].get<double>(), nose[1].get<double>(), nose[2].get<double>());
      if (glm::dot(n - head, forward) <= 0)
        problems.push_back(
            fmt::format("{} frame {}: left/right swapped (the nose is behind the "
                        "head for the hips' left-to-right order)",
                        id, k));
      if (f["area"].get<int>() == 0)
        problems.push_back(fmt::format("{} frame {}: blank (no body pixel)", id, k));
    }
  }
  return problems;
}

}  // namespace farm::pipeline
