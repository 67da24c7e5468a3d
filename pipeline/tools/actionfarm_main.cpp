// actionfarm: the command-line front end. Thin: parses arguments, calls the libraries, turns
// errors into one-line messages and exit codes (0 ok, 1 some work failed, 2 bad input).

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <nlohmann/json.hpp>

#include <farm/base/io.h>
#include <farm/base/rng.h>
#include <farm/camera/sampling.h>
#include <farm/pipeline/bridge.h>
#include <farm/pipeline/camera_spec.h>
#include <farm/pipeline/cluster.h>
#include <farm/pipeline/farm.h>
#include <farm/pipeline/plot.h>
#include <farm/pipeline/realism.h>
#include <farm/pipeline/render_command.h>
#include <farm/sim/bvh.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/mutation.h>
#include <farm/skin/gltf.h>
#include <farm/skin/humanoid.h>
#include <farm/skin/retarget.h>

#include "cli_common.h"

#include <glm/gtc/quaternion.hpp>

#include "mocap_cli.h"

namespace {

namespace fs = std::filesystem;
using namespace farm;
using cli::check_writable;
using cli::kExitBadInput;
using cli::kExitOk;
using cli::report;

struct MotionArgs {
  std::string action;
  std::string sequence;
  std::uint64_t seed = 0;
  double fps = 30.0;
  std::optional<double> duration_s;
  bool mutate = false;
  double strength = 1.0;
  std::string junction = "transition";
  double height_m = sim::kReferenceHeightM;
  std::string db_path;
  std::string out;
  std::string bvh;
  std::string plot;
  std::string sheet;
  std::string plot_dofs;
  std::string insert;
  std::string out_dir = "actionfarm-out";
  mocap_cli::MotionArgs mocap;  // --source, --captured, --from-bvh (mocap_cli.h)
};

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else if (c != ' ') {
      cur += c;
    }
  }
  if (!cur.empty() || !out.empty()) out.push_back(cur);
  return out;
}

// "--insert SOURCE:T_BEGIN:T_END@T_TARGET" (seconds).
struct InsertSpec {
  std::string source;
  double t_begin = 0, t_end = 0, t_target = 0;
};

Result<InsertSpec> parse_insert(const std::string& text) {
  auto bad = [&] {
    return fail("--insert",
                fmt::format("'{}' is not SOURCE:T_BEGIN:T_END@T_TARGET (seconds)", text));
  };
  std::size_t c1 = text.find(':');
  std::size_t c2 = c1 == std::string::npos ? c1 : text.find(':', c1 + 1);
  std::size_t at = c2 == std::string::npos ? c2 : text.find('@', c2 + 1);
  if (at == std::string::npos || c1 == 0) return bad();
  InsertSpec spec;
  spec.source = text.substr(0, c1);
  try {
    std::size_t used = 0;
    auto num = [&](std::size_t from, std::size_t to) {
      std::string part = text.substr(from, to - from);
      double v = std::stod(part, &used);
      if (used != part.size()) throw std::invalid_argument(part);
      return v;
    };
    spec.t_begin = num(c1 + 1, c2);
    spec.t_end = num(c2 + 1, at);
    spec.t_target = num(at + 1, text.size());
  } catch (const std::exception&) {
    return bad();
  }
  return spec;
}

// Builds one action of the vocabulary, mutated when asked; the seed addresses the draws.
Result<sim::Action> make_action(const sim::Database& db, const std::string& name,
                                const MotionArgs& a, std::uint64_t seed) {
  const sim::ActionDesc* desc = db.find_action(name);
  if (desc == nullptr) {
    std::string known;
    for (const std::string& n : db.action_names()) {
      known += known.empty() ? "" : ", ";
      known += n;
    }
    return fail("--action", fmt::format("unknown action '{}' (known: {})", name, known));
  }
  sim::ActionDesc d = *desc;
  if (a.duration_s) d.duration_s = *a.duration_s;
  if (!a.mutate) return sim::build_action(db, d);
  sim::MutationOptions mo;
  mo.strength = a.strength;
  Result<sim::Mutated> m = sim::mutate(db, d, seed, mo);
  if (!m.ok()) return m.error();
  return std::move(m->action);
}

struct Outputs {
  std::string json, bvh, plot, sheet;
};

Status write_outputs(const sim::Clip& clip, const Outputs& o, const std::vector<int>& plot_dofs) {
  if (Status s = sim::write_motion_json(clip, o.json); !s.ok()) return s;
  if (!o.bvh.empty())
    if (Status s = sim::write_bvh(clip, o.bvh); !s.ok()) return s;
  if (!o.plot.empty()) {
    pipeline::CurvePlotOptions po;
    po.dofs = plot_dofs;
    if (Status s = pipeline::plot_curves(clip, o.plot, po); !s.ok()) return s;
  }
  if (!o.sheet.empty())
    if (Status s = pipeline::plot_sheet(clip, o.sheet); !s.ok()) return s;
  return Ok{};
}

int run_motion(const MotionArgs& a) {
  if (!(a.fps > 0 && a.fps <= sim::kMaxFps))
    return report(fail("--fps", fmt::format("fps = {} is outside (0, {}]", a.fps, sim::kMaxFps)));
  if (a.duration_s && !(*a.duration_s > 0 && *a.duration_s <= sim::kMaxDurationS))
    return report(fail("--duration", fmt::format("duration = {} s is outside (0, {}] s",
                                                 *a.duration_s, sim::kMaxDurationS)));
  if (!(a.height_m > 0.5 && a.height_m < 2.5))
    return report(fail("--height", fmt::format("height = {} m is outside (0.5, 2.5)", a.height_m)));
  sim::JunctionStrategy strategy{};
  if (!sim::parse_junction_strategy(a.junction, strategy))
    return report(
        fail("--junction", fmt::format("unknown strategy '{}' (blend, transition)", a.junction)));

  std::optional<sim::Database> loaded;
  if (!a.db_path.empty()) {
    Result<sim::Database> r = sim::load_database(a.db_path);
    if (!r.ok()) return report(r.error());
    loaded = std::move(r).value();
  }
  const sim::Database& authored = loaded ? *loaded : sim::builtin_database();
  Result<std::optional<sim::Database>> mixed = mocap_cli::motion_database(a.mocap, authored);
  if (!mixed.ok()) return report(mixed.error());
  const sim::Database& db = *mixed ? **mixed : authored;

  std::vector<int> plot_dofs;
  for (const std::string& n : split(a.plot_dofs)) {
    int d = sim::find_dof(n);
    if (d < 0) return report(fail("--plot-dofs", fmt::format("unknown DOF '{}'", n)));
    plot_dofs.push_back(d);
  }
  if (!a.mocap.from_bvh.empty())
    return mocap_cli::run_from_bvh(a.mocap, {a.out, a.bvh, a.plot, a.sheet, plot_dofs});

  // Jobs: (name, actions to concatenate, outputs).
  struct Job {
    std::string name;
    std::vector<std::string> actions;
    Outputs out;
  };
  std::vector<Job> jobs;
  if (a.action.empty() && a.sequence.empty()) {
    // The embedded default: every action of the vocabulary and one sequence, into out_dir.
    if (!a.out.empty()) return report(fail("--out", "give --action or --sequence with --out"));
    std::error_code ec;
    fs::create_directories(a.out_dir, ec);
    if (ec)
      return report(
          fail("--out-dir", fmt::format("cannot create '{}': {}", a.out_dir, ec.message())));
    auto outputs = [&](const std::string& n) {
      std::string base = (fs::path(a.out_dir) / n).string();
      return Outputs{base + ".json", base + ".bvh", base + "_curves.png", base + "_sheet.png"};
    };
    for (const std::string& n : db.action_names()) jobs.push_back({n, {n}, outputs(n)});
    std::vector<std::string> seq;
    for (const char* n : {"walk", "run", "jump"})
      if (db.find_action(n)) seq.push_back(n);
    if (!seq.empty())
      jobs.push_back({"sequence_walk_run_jump", seq, outputs("sequence_walk_run_jump")});
  } else {
    if (!a.action.empty() && !a.sequence.empty())
      return report(fail("--sequence", "give either --action or --sequence, not both"));
    if (a.out.empty()) return report(fail("--out", "required with --action or --sequence"));
    if (!a.insert.empty() && a.action.empty())
      return report(fail("--insert", "needs --action (the target of the insertion)"));
    for (const auto& [flag, path] : {std::pair{"--out", a.out}, std::pair{"--bvh", a.bvh},
                                     std::pair{"--plot", a.plot}, std::pair{"--sheet", a.sheet}})
      if (Status s = check_writable(flag, path); !s.ok()) return report(s.error());
    std::vector<std::string> names = a.action.empty() ? split(a.sequence) : std::vector{a.action};
    for (const std::string& n : names)
      if (n.empty())
        return report(fail("--sequence", fmt::format("empty action name in '{}'", a.sequence)));
    jobs.push_back(
        {a.action.empty() ? a.sequence : a.action, names, {a.out, a.bvh, a.plot, a.sheet}});
  }

  for (const Job& job : jobs) {
    std::vector<sim::Action> parts;
    for (std::size_t i = 0; i < job.actions.size(); ++i) {
      std::uint64_t seed = hash_mix({a.seed, i});
      Result<sim::Action> act = make_action(db, job.actions[i], a, seed);
      if (!act.ok()) return report(act.error());
      parts.push_back(std::move(act).value());
    }
    sim::SpliceOptions so;
    so.strategy = strategy;
    sim::Action action;
    if (parts.size() == 1) {
      action = std::move(parts.front());
    } else {
      Result<sim::Action> seq = sim::sequence(parts, so);
      if (!seq.ok()) return report(seq.error());
      action = std::move(seq).value();
    }
    if (!a.insert.empty()) {
      Result<InsertSpec> spec = parse_insert(a.insert);
      if (!spec.ok()) return report(spec.error());
      Result<sim::Action> source = make_action(db, spec->source, a, hash_mix({a.seed, 1}));
      if (!source.ok()) return report(source.error());
      Result<sim::Action> joined =
          sim::insert(action, *source, spec->t_begin, spec->t_end, spec->t_target, so);
      if (!joined.ok()) return report(fail("--insert", joined.error().what()));
      action = std::move(joined).value();
    }
    sim::CompileOptions co;
    co.fps = a.fps;
    co.height_m = a.height_m;
    co.seed = a.seed;
    co.mutated = a.mutate;
    Result<sim::Clip> clip = sim::compile(action, co);
    if (!clip.ok()) return report(clip.error());
    if (Status s = write_outputs(*clip, job.out, plot_dofs); !s.ok()) return report(s.error());
    std::printf("%s: %d frames at %g fps (%.2f s), %zu segments -> %s\n", job.name.c_str(),
                clip->frames, clip->fps, action.duration_s, clip->segments.size(),
                job.out.json.c_str());
  }
  return kExitOk;
}

// ---- cameras ------------------------------------------------------------------------------

struct CamerasArgs {
  std::string motion;
  std::string action;
  std::string spec;
  std::string out_dir;
  std::uint64_t seed = 0;
  double fps = 30.0;
};

nlohmann::json camera_json(const camera::Camera& c) {
  const camera::Intrinsics& in = c.intrinsics;
  const camera::Distortion& d = in.distortion;
  Vec3 r = c.pose.rvec();
  Vec3 t = c.pose.camera_from_world_t;
  return {{"camera_matrix", {in.fx_px, 0.0, in.cx_px, 0.0, in.fy_px, in.cy_px, 0.0, 0.0, 1.0}},
          {"distortion_coefficients", {d.k1, d.k2, d.p1, d.p2, d.k3}},
          {"rvec", {r.x, r.y, r.z}},
          {"tvec", {t.x, t.y, t.z}}};
}

constexpr std::string_view kDefaultCameraSpec = R"({
  "format": "actionfarm.cameras", "version": 1, "seed": 0, "count": 4,
  "sampler": {"distance_m": {"uniform": [3.0, 5.5]}, "azimuth_deg": {"uniform": [-180, 180]},
              "elevation_deg": {"uniform": [0, 25]}, "focal_mm": {"uniform": [28, 60]},
              "width_px": 320, "height_px": 240, "margin_px": 8}
})";

int run_cameras(const CamerasArgs& a) {
  if (a.motion.empty() == a.action.empty())
    return report(fail("--motion", "give exactly one of --motion FILE or --action NAME"));
  if (a.out_dir.empty()) return report(fail("--out", "required (a directory)"));
  // The clip.
  sim::Clip clip;
  if (!a.motion.empty()) {
    Result<sim::Clip> c = sim::read_motion_json(a.motion);
    if (!c.ok()) return report(c.error());
    clip = std::move(c).value();
  } else {
    if (!(a.fps > 0 && a.fps <= sim::kMaxFps))
      return report(fail("--fps", fmt::format("fps = {} is outside (0, {}]", a.fps, sim::kMaxFps)));
    const sim::ActionDesc* d = sim::builtin_database().find_action(a.action);
    if (d == nullptr) return report(fail("--action", fmt::format("unknown action '{}'", a.action)));
    Result<sim::Action> act = sim::build_action(sim::builtin_database(), *d);
    if (!act.ok()) return report(act.error());
    sim::CompileOptions co;
    co.fps = a.fps;
    Result<sim::Clip> c = sim::compile(*act, co);
    if (!c.ok()) return report(c.error());
    clip = std::move(c).value();
  }
  // The spec.
  std::string spec_text(kDefaultCameraSpec);
  std::string spec_name = "builtin:cameras.json";
  if (!a.spec.empty()) {
    Result<std::string> t = read_file(a.spec);
    if (!t.ok()) return report(t.error());
    spec_text = std::move(t).value();
    spec_name = a.spec;
  }
  Result<pipeline::CameraSpec> spec = pipeline::parse_camera_spec(spec_text, spec_name);
  if (!spec.ok()) return report(spec.error());
  const std::uint64_t seed = a.seed != 0 ? a.seed : spec->seed;

  std::vector<Vec3> points, pelvis;
  pipeline::subject_points(clip, points, pelvis);
  const int npoints = static_cast<int>(points.size()) / clip.frames;
  camera::SubjectTrack subject{clip.frames, npoints, points, pelvis};

  // Rigs: sampled, or a sweep around the first sampled rig.
  struct Rig {
    camera::SampledRig rig;
    std::map<std::string, double> design;
  };
  std::vector<Rig> rigs;
  const camera::SamplerSpec& sp = spec->sampler;
  if (spec->grid.empty() && spec->lhs.empty()) {
    for (int i = 0; i < spec->count; ++i) {
      Result<camera::SampledRig> r =
          camera::sample_camera(sp, subject, hash_mix({seed, static_cast<std::uint64_t>(i)}));
      if (!r.ok()) return report(fail(spec_name + ": sampler", r.error().what()));
      rigs.push_back({std::move(r).value(), {}});
    }
  } else {
    Result<camera::SampledRig> base = camera::sample_camera(sp, subject, seed);
    if (!base.ok()) return report(fail(spec_name + ": sampler", base.error().what()));
    Result<std::vector<camera::DesignPoint>> design =
        spec->grid.empty()
            ? camera::latin_hypercube(spec->lhs, spec->lhs_n, *base, sp.width_px, sp.height_px,
                                      sp.sensor_width_mm, pelvis[0], seed)
            : camera::grid_sweep(spec->grid, *base, sp.width_px, sp.height_px, sp.sensor_width_mm,
                                 pelvis[0]);
    if (!design.ok()) return report(fail(spec_name + ": sweep", design.error().what()));
    for (camera::DesignPoint& p : *design) rigs.push_back({p.rig, p.coords});
  }

  // Per-frame cameras along the path, then labels.
  std::error_code ec;
  std::filesystem::create_directories(a.out_dir, ec);
  if (ec)
    return report(fail("--out", fmt::format("cannot create '{}': {}", a.out_dir, ec.message())));
  nlohmann::json out;
  out["format"] = "actionfarm.camera_labels";
  out["version"] = 1;
  out["clip"] = clip.name;
  out["fps"] = clip.fps;
  out["frames"] = clip.frames;
  out["seed"] = seed;
  out["points"] = pipeline::point_names();
  out["cameras"] = nlohmann::json::array();
  std::vector<pipeline::CameraView> views;
  for (std::size_t i = 0; i < rigs.size(); ++i) {
    Result<std::vector<camera::Camera>> path =
        camera::camera_path(rigs[i].rig, spec->path, subject, clip.fps,
                            hash_mix({seed, static_cast<std::uint64_t>(i)}));
    if (!path.ok()) return report(fail(spec_name + ": path", path.error().what()));
    const camera::SampledRig& r = rigs[i].rig;
    nlohmann::json cj{{"id", i},
                      {"rig",
                       {{"distance_m", r.distance_m},
                        {"azimuth_deg", r.azimuth_deg},
                        {"elevation_deg", r.elevation_deg},
                        {"roll_deg", r.roll_deg},
                        {"focal_mm", r.focal_mm}}},
                      {"attempts", r.attempts},
                      {"image_width", r.width_px},
                      {"image_height", r.height_px}};
    if (!rigs[i].design.empty()) cj["design"] = rigs[i].design;
    nlohmann::json frames = nlohmann::json::array();
    int framed = 0;
    for (int k = 0; k < clip.frames; ++k) {
      const camera::Camera& cam = (*path)[k];
      std::vector<camera::Projected> proj(npoints);
      camera::ProjectJob job{&cam, std::span<const Vec3>(points).subspan(k * npoints, npoints),
                             proj};
      job.run();
      nlohmann::json uv = nlohmann::json::array(), depth = nlohmann::json::array(),
                     in = nlohmann::json::array();
      bool all_in = true;
      for (const camera::Projected& p : proj) {
        uv.push_back({p.pixel.x, p.pixel.y});
        depth.push_back(p.depth_m);
        in.push_back(p.in_frame);
        all_in = all_in && p.in_frame;
      }
      framed += all_in;
      nlohmann::json fj = camera_json(cam);
      fj["frame"] = k;
      fj["points_2d"] = std::move(uv);
      fj["depth_m"] = std::move(depth);
      fj["in_frame"] = std::move(in);
      frames.push_back(std::move(fj));
    }
    cj["frames_fully_in_frame"] = framed;
    cj["frames"] = std::move(frames);
    out["cameras"].push_back(std::move(cj));
    std::string yml =
        (std::filesystem::path(a.out_dir) / fmt::format("camera_{:03d}.yml", i)).string();
    if (Status s = write_file_atomic(yml, camera::to_opencv_yaml((*path)[0])); !s.ok())
      return report(s.error());
    std::string caption = fmt::format("camera {}: az {:.0f}, el {:.0f}, {:.1f} m, {:.0f} mm", i,
                                      r.azimuth_deg, r.elevation_deg, r.distance_m, r.focal_mm);
    views.push_back({std::move(path).value(), caption});
  }
  std::string labels = (std::filesystem::path(a.out_dir) / "cameras.json").string();
  if (Status s = write_file_atomic(labels, out.dump(1) + "\n"); !s.ok()) return report(s.error());
  std::string png = (std::filesystem::path(a.out_dir) / "views.png").string();
  if (views.size() <= 64)
    if (Status s = pipeline::plot_views(clip, views, png); !s.ok()) return report(s.error());
  std::printf("%s: %zu cameras x %d frames -> %s\n", clip.name.c_str(), rigs.size(), clip.frames,
              labels.c_str());
  return kExitOk;
}

// ---- skin -----------------------------------------------------------------------------------

struct HumanoidArgs {
  skin::BodyShape shape;
  double voxel_m = 0.0;
  std::string out;
};

int run_make_humanoid(const HumanoidArgs& a) {
  if (Status s = check_writable("--out", a.out); !s.ok()) return report(s.error());
  skin::HumanoidOptions o;
  o.voxel_m = a.voxel_m;
  Result<skin::SkinnedMesh> mesh = skin::make_humanoid(pipeline::sim_skeleton(), a.shape, o);
  if (!mesh.ok()) return report(mesh.error());
  if (Status s = skin::save_glb(*mesh, a.out); !s.ok()) return report(s.error());
  std::printf("humanoid: %zu vertices, %zu triangles, %zu joints -> %s\n", mesh->positions.size(),
              mesh->indices.size() / 3, mesh->joints.size(), a.out.c_str());
  return kExitOk;
}

struct PoseArgs {
  std::string motion;
  int frame = 0;
  bool all_frames = false;
  std::string model;
  std::string map;
  bool dual_quaternion = false;
  bool normalize_weights = false;
  std::string out;
  std::string ground_truth;
};

int run_pose(const PoseArgs& a) {
  if (Status s = check_writable("--out", a.out); !s.ok()) return report(s.error());
  if (Status s = check_writable("--ground-truth", a.ground_truth); !s.ok())
    return report(s.error());
  Result<sim::Clip> clip = sim::read_motion_json(a.motion);
  if (!clip.ok()) return report(clip.error());
  if (!a.all_frames && (a.frame < 0 || a.frame >= clip->frames))
    return report(fail("--frame", fmt::format("frame {} is outside [0, {}) of {}", a.frame,
                                              clip->frames, a.motion)));
  const skin::Skeleton skeleton = pipeline::sim_skeleton();
  // The model: a rigged glTF, or our humanoid built on the spot (the embedded default).
  std::vector<std::string> warnings;
  skin::GltfLoadOptions lo;
  lo.normalize_weights = a.normalize_weights;
  Result<skin::SkinnedMesh> mesh = a.model.empty()
                                       ? skin::make_humanoid(skeleton, skin::BodyShape{})
                                       : skin::load_gltf(a.model, &warnings, lo);
  if (!mesh.ok()) return report(mesh.error());
  for (const std::string& w : warnings)
    std::fprintf(stderr, "actionfarm: warning: %s\n", w.c_str());
  Result<skin::RetargetMap> map = !a.map.empty()    ? skin::load_map(a.map, *mesh, skeleton)
                                  : a.model.empty() ? skin::identity_map(*mesh, skeleton)
                                                    : skin::guess_map(*mesh, skeleton);
  if (!map.ok()) return report(map.error());

  const std::size_t nj = mesh->joints.size();
  std::vector<Mat4> joint_world(nj), skin_m(nj);
  auto pose_frame = [&](int k, skin::AnatomicalPose& pose) -> Status {
    pose = pipeline::anatomical_pose(*clip, k);
    skin::PoseJob job{&*mesh, &*map, &pose, joint_world, skin_m};
    if (Status s = job.validate(); !s.ok()) return s;
    job.run();
    return Ok{};
  };
  nlohmann::json gt = nlohmann::json::array();
  auto record = [&](int k, const skin::AnatomicalPose& pose) {
    if (a.ground_truth.empty()) return;
    skin::GroundTruth g = skin::ground_truth(*mesh, *map, pose, joint_world);
    nlohmann::json joints = nlohmann::json::array(), coco = nlohmann::json::array(),
                   rel = nlohmann::json::array(), rots = nlohmann::json::array();
    const Vec3 pelvis = g.joints_world[0];
    for (const Vec3& p : g.joints_world) {
      joints.push_back({p.x, p.y, p.z});
      rel.push_back({p.x - pelvis.x, p.y - pelvis.y, p.z - pelvis.z});
    }
    for (const Mat3& r : g.rotations) {
      glm::dquat q = glm::normalize(glm::quat_cast(r));
      rots.push_back({q.w, q.x, q.y, q.z});
    }
    for (const Vec3& p : g.coco) coco.push_back({p.x, p.y, p.z});
    gt.push_back({{"frame", k},
                  {"joints_world", joints},
                  {"joints_pelvis_relative", rel},
                  {"rotations_wxyz", rots},
                  {"head_top", {g.head_top.x, g.head_top.y, g.head_top.z}},
                  {"coco17_world", coco}});
  };
  skin::AnatomicalPose pose;
  if (!a.all_frames) {
    if (Status s = pose_frame(a.frame, pose); !s.ok()) return report(s.error());
    std::vector<Vec3f> positions(mesh->positions.size()), normals(mesh->positions.size());
    std::vector<skin::DualQuatSkin> scratch(nj);
    skin::SkinningJob sj{&*mesh, skin_m, positions, normals, a.dual_quaternion, scratch};
    if (Status s = sj.validate(); !s.ok()) return report(s.error());
    sj.run();
    if (Status s = skin::save_posed_glb(*mesh, positions, normals, a.out); !s.ok())
      return report(s.error());
    record(a.frame, pose);
  } else {
    std::vector<glm::dquat> local(static_cast<std::size_t>(clip->frames) * nj);
    std::vector<Vec3> root_t(static_cast<std::size_t>(clip->frames));
    for (int k = 0; k < clip->frames; ++k) {
      if (Status s = pose_frame(k, pose); !s.ok()) return report(s.error());
      for (std::size_t j = 0; j < nj; ++j) {
        int parent = mesh->joints[j].parent;
        Mat4 parent_world = parent < 0 ? mesh->world_from_skeleton : joint_world[parent];
        Mat4 l = glm::inverse(parent_world) * joint_world[j];
        local[k * nj + j] = glm::normalize(glm::quat_cast(Mat3(l)));
        if (j == 0) root_t[k] = Vec3(l[3]);
      }
      record(k, pose);
    }
    if (Status s = skin::save_animation_glb(*mesh, clip->fps, local, root_t, a.out); !s.ok())
      return report(s.error());
  }
  if (!a.ground_truth.empty()) {
    nlohmann::json doc{{"format", "actionfarm.ground_truth"},
                       {"version", 1},
                       {"motion", a.motion},
                       {"joints", skeleton.names},
                       {"coco17",
                        {"nose", "l_eye", "r_eye", "l_ear", "r_ear", "l_shoulder", "r_shoulder",
                         "l_elbow", "r_elbow", "l_wrist", "r_wrist", "l_hip", "r_hip", "l_knee",
                         "r_knee", "l_ankle", "r_ankle"}},
                       {"frames", gt}};
    if (Status s = write_file_atomic(a.ground_truth, doc.dump(1) + "\n"); !s.ok())
      return report(s.error());
  }
  std::printf("%s: %s (%s map) -> %s\n", clip->name.c_str(),
              a.all_frames ? "animation" : fmt::format("frame {}", a.frame).c_str(),
              map->source.c_str(), a.out.c_str());
  return kExitOk;
}

int run_actions(const std::string& db_path, bool units) {
  std::optional<sim::Database> loaded;
  if (!db_path.empty()) {
    Result<sim::Database> r = sim::load_database(db_path);
    if (!r.ok()) return report(r.error());
    loaded = std::move(r).value();
  }
  const sim::Database& db = loaded ? *loaded : sim::builtin_database();
  if (units) {
    for (const sim::UnitDesc& u : db.units) {
      std::string channels, used_by;
      for (const sim::ChannelDesc& c : u.channels) {
        channels += channels.empty() ? "" : ",";
        channels += sim::channel_name(c.channel);
      }
      for (const sim::ActionDesc& d : db.actions)
        for (const sim::UnitUse& use : d.uses)
          if (use.unit == u.name && used_by.find(d.name) == std::string::npos) {
            used_by += used_by.empty() ? "" : ",";
            used_by += d.name;
          }
      std::printf("%-14s %-5s %-8s %5.2f s  used by %-28s %s\n", u.name.c_str(),
                  std::string(sim::unit_type_name(u.type)).c_str(), u.periodic ? "periodic" : "",
                  u.duration_s(), used_by.c_str(), channels.c_str());
    }
    return kExitOk;
  }
  for (const sim::ActionDesc& d : db.actions)
    std::printf("%-16s %5.2f s  %-10s %s\n", d.name.c_str(), d.duration_s,
                d.locomotion ? "locomotion" : "in place", d.description.c_str());
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"actionfarm: simulated human actions, rendered into labelled video"};
  app.require_subcommand(1);

  std::string actions_db;
  CLI::App* actions = app.add_subcommand("actions", "List the action vocabulary");
  actions->add_option("--db", actions_db, "Action database file or directory (default: built in)");
  bool list_units = false;
  actions->add_flag("--units", list_units,
                    "List the action units instead (type, period, users, channels)");

  MotionArgs m;
  CLI::App* motion = app.add_subcommand(
      "motion",
      "Simulate an action or a sequence into a motion JSON (+ BVH, plots). With neither "
      "--action nor --sequence: every action of the vocabulary into --out-dir");
  motion->add_option("--action", m.action, "Action name (see `actionfarm actions`)");
  motion->add_option("--sequence", m.sequence,
                     "Comma-separated actions to concatenate, e.g. walk,run,jump");
  motion->add_option("--seed", m.seed, "Seed of the mutation draws")->capture_default_str();
  motion->add_option("--fps", m.fps, "Frames per second")->capture_default_str();
  motion->add_option("--duration", m.duration_s, "Override the action's duration, seconds");
  motion->add_flag("--mutate", m.mutate, "Mutate the actions (paper §4) from --seed");
  motion->add_option("--strength", m.strength, "Mutation strength in [0, 1]")
      ->capture_default_str();
  motion->add_option("--junction", m.junction, "Junction repair: transition or blend")
      ->capture_default_str();
  motion->add_option("--height", m.height_m, "Body height in metres")->capture_default_str();
  motion->add_option("--db", m.db_path, "Action database file or directory (default: built in)");
  motion->add_option("--out", m.out, "Motion JSON to write");
  motion->add_option("--bvh", m.bvh, "Also write a BVH");
  motion->add_option("--plot", m.plot, "Also plot angle and velocity curves to this PNG");
  motion->add_option("--plot-dofs", m.plot_dofs,
                     "DOFs to plot, comma-separated (default: hips and knees)");
  motion->add_option("--sheet", m.sheet, "Also draw a stick-figure contact sheet to this PNG");
  motion->add_option("--insert", m.insert,
                     "Cut SOURCE:T_BEGIN:T_END from another action and paste it at T_TARGET "
                     "into --action (paper Table 2), e.g. wave:0.2:2.4@1.5");
  motion->add_option("--out-dir", m.out_dir, "Directory of the default run")->capture_default_str();
  mocap_cli::add_motion_options(*motion, m.mocap);
  mocap_cli::ImportArgs import_args;
  CLI::App* import_bvh = mocap_cli::add_import_bvh(app, import_args);

  CamerasArgs ca;
  CLI::App* cameras = app.add_subcommand(
      "cameras",
      "Sample, sweep and move cameras around a motion; write per-frame OpenCV cameras "
      "and projected 2D joints");
  cameras->add_option("--motion", ca.motion, "Motion JSON written by `actionfarm motion`");
  cameras->add_option("--action", ca.action, "Or simulate this vocabulary action");
  cameras->add_option("--fps", ca.fps, "Frames per second with --action")->capture_default_str();
  cameras->add_option("--spec", ca.spec, "Camera spec JSON (default: 4 random cameras)");
  cameras->add_option("--seed", ca.seed, "Override the spec's seed (0 keeps it)")
      ->capture_default_str();
  cameras->add_option("--out", ca.out_dir, "Output directory")->required();

  HumanoidArgs ha;
  CLI::App* humanoid = app.add_subcommand(
      "make-humanoid", "Generate the parametric humanoid (rigged with the sim skeleton) as .glb");
  humanoid->add_option("--height", ha.shape.height_m, "Stature, metres")->capture_default_str();
  humanoid->add_option("--girth", ha.shape.girth, "Radial scale (BMI-like)")->capture_default_str();
  humanoid->add_option("--shoulder-width", ha.shape.shoulder_width, "Shoulder span scale")
      ->capture_default_str();
  humanoid->add_option("--arm-length", ha.shape.arm_length, "Arm length scale")
      ->capture_default_str();
  humanoid->add_option("--leg-length", ha.shape.leg_length, "Leg length scale")
      ->capture_default_str();
  humanoid->add_option("--voxel", ha.voxel_m, "Marching-cubes cell, metres (0: automatic)")
      ->capture_default_str();
  humanoid->add_option("--out", ha.out, "Output .glb")->required();

  PoseArgs pa;
  CLI::App* pose = app.add_subcommand(
      "pose",
      "Pose a rigged glTF humanoid with a motion: a static posed .glb of one frame, or an "
      "animated .glb of all frames");
  pose->add_option("--motion", pa.motion, "Motion JSON")->required();
  pose->add_option("--frame", pa.frame, "Frame to pose")->capture_default_str();
  pose->add_flag("--all-frames", pa.all_frames, "Write the whole motion as a glTF animation");
  pose->add_option("--model", pa.model, "Rigged .gltf/.glb (default: our humanoid)");
  pose->add_option("--map", pa.map, "Retarget map JSON (default: guessed from joint names)");
  pose->add_flag("--dqs", pa.dual_quaternion, "Dual-quaternion skinning instead of linear blend");
  pose->add_flag("--normalize-weights", pa.normalize_weights,
                 "Renormalise skin weights that do not sum to 1 (default: an error)");
  pose->add_option("--ground-truth", pa.ground_truth, "Also write 3D joints and COCO-17 points");
  pose->add_option("--out", pa.out, "Output .glb")->required();

  pipeline::RenderArgs ra;
  std::optional<int> width, height;
  bool no_exr = false, no_png = false, no_ground = false;
  CLI::App* render = app.add_subcommand(
      "render",
      "Render a motion on a rigged body with the path tracer: EXR (RGBA + AOVs) and PNG "
      "per frame, labels.json");
  render->add_option("--motion", ra.motion, "Motion JSON")->required();
  render->add_option("--model", ra.model, "Rigged .gltf/.glb (default: our humanoid)");
  render->add_option("--map", ra.map, "Retarget map JSON (default: guessed from joint names)");
  render->add_flag("--normalize-weights", ra.normalize_weights, "Renormalise skin weights");
  render->add_option("--camera", ra.camera, "OpenCV camera YAML/JSON (default: sampled)");
  render->add_option("--camera-seed", ra.camera_seed, "Seed of the sampled camera")
      ->capture_default_str();
  render->add_option("--width", width, "Image width (default 320, or the camera file's)");
  render->add_option("--height", height, "Image height (default 240, or the camera file's)");
  render->add_option("--spp", ra.spp, "Samples per pixel")->capture_default_str();
  render->add_option("--bounces", ra.bounces, "Indirect bounces (0 = direct light only)")
      ->capture_default_str();
  render->add_option("--start", ra.first_frame, "First frame")->capture_default_str();
  render->add_option("--frames", ra.frame_count, "Number of frames (default: all)");
  render->add_option("--step", ra.frame_step, "Render every n-th frame")->capture_default_str();
  render->add_option("--threads", ra.threads, "Threads (0: all cores)")->capture_default_str();
  render->add_option("--seed", ra.seed, "Pixel-sampling seed")->capture_default_str();
  render->add_option("--sun-elevation", ra.sun_elevation_deg, "Sun elevation, degrees")
      ->capture_default_str();
  render->add_option("--sun-azimuth", ra.sun_azimuth_deg, "Sun azimuth from +Z toward +X, degrees")
      ->capture_default_str();
  render
      ->add_option("--sun", ra.sun_irradiance,
                   "Sun irradiance, W/m^2 (0: no sun; with --env-map only when given)")
      ->capture_default_str();
  render->add_option("--sun-angle", ra.sun_angle_deg, "Sun angular diameter, degrees")
      ->capture_default_str();
  render->add_option("--turbidity", ra.turbidity, "Sky turbidity [1.7, 10]")->capture_default_str();
  render->add_option("--sky-intensity", ra.sky_intensity, "Sky radiance scale")
      ->capture_default_str();
  render->add_option("--env-map", ra.env_map, "Equirectangular .exr/.hdr lighting (replaces sky)");
  render->add_option("--env-strength", ra.env_strength, "Environment map scale")
      ->capture_default_str();
  render->add_option("--env-rotation", ra.env_rotation_deg, "Environment rotation about +Y, deg")
      ->capture_default_str();
  render
      ->add_option("--background", ra.background,
                   "What camera rays see behind the body: sky, color:R,G,B, or a folder of "
                   "images (one picked by --seed)")
      ->capture_default_str();
  render->add_flag("--no-ground", no_ground, "No ground plane");
  render->add_option("--ground-texture", ra.ground_texture, "Image tiled over the ground plane");
  render->add_option("--ground-tile", ra.ground_tile_m, "Ground texture tile size, metres")
      ->capture_default_str();
  render
      ->add_option("--body-colors-seed", ra.body_colors_seed,
                   "Random skin and clothing colours from this seed (0: the model's)")
      ->capture_default_str();
  render->add_option("--props", ra.props, "Random box props around the subject (seeded by --seed)")
      ->capture_default_str();
  render->add_flag("--motion-blur", ra.motion_blur, "Motion blur over the shutter interval");
  render->add_option("--shutter", ra.shutter, "Shutter, fraction of the frame interval")
      ->capture_default_str();
  render->add_option("--aperture", ra.aperture_m, "Thin-lens radius, metres (0: pinhole)")
      ->capture_default_str();
  render->add_option("--focus", ra.focus_m, "Focus distance, metres (0: the subject)")
      ->capture_default_str();
  render->add_option("--tonemap", ra.tonemap, "PNG tone mapping: filmic or standard")
      ->capture_default_str();
  render->add_option("--exposure", ra.exposure_ev, "PNG exposure, EV")->capture_default_str();
  render->add_flag("--no-exr", no_exr, "Do not write EXR files");
  render->add_flag("--no-png", no_png, "Do not write PNG files");
  render->add_flag("--quiet", ra.quiet, "No per-frame log lines");
  render->add_option("--out", ra.out_dir, "Output directory")->required();

  pipeline::FarmArgs fa;
  std::string shard;
  std::optional<int> only;
  CLI::App* farm = app.add_subcommand(
      "farm",
      "The main job: a corpus spec in, a labelled video dataset out (resumable, shardable)");
  farm->add_option("--spec", fa.spec, "Corpus spec JSON (default: the embedded default spec)");
  farm->add_option("--out", fa.out_dir, "Dataset folder")->capture_default_str();
  farm->add_option("--threads", fa.threads, "Threads (0: all cores)")->capture_default_str();
  farm->add_option("--shard", shard, "i/N: render the clips with index = i mod N");
  farm->add_option("--only", only, "Render only this clip index (replay one clip)");
  farm->add_flag("--quiet", fa.quiet, "No progress output");
  farm->add_flag("--log-json", fa.log_json, "Progress as one JSON object per line");
  bool no_space_check = false;
  farm->add_flag("--no-space-check", no_space_check,
                 "Start even when the clips left are estimated not to fit on the disk");
  std::vector<std::string> merge_in;
  std::string merge_out;
  CLI::App* merge = app.add_subcommand("merge", "Merge shard outputs into one dataset");
  merge->add_option("inputs", merge_in, "Shard output folders")->required();
  merge->add_option("--out", merge_out, "Merged dataset folder (may be one of the inputs)")
      ->required();
  std::string verify_dir;
  CLI::App* verify = app.add_subcommand("verify", "Re-check a dataset: checksums, labels, QA");
  verify->add_option("dir", verify_dir, "Dataset folder")->required();
  pipeline::SlurmArgs sa;
  CLI::App* slurm = app.add_subcommand(
      "slurm", "Write (and --submit) a Slurm job array of farm shards plus a merge + verify job");
  slurm->add_option("--spec", sa.spec, "Corpus spec JSON (default: the embedded default spec)");
  slurm->add_option("--out", sa.out_dir, "Dataset folder (on storage every node sees)")->required();
  slurm->add_option("--shards", sa.shards, "N: array tasks 0..N-1")->required();
  slurm->add_option("--partition", sa.partition, "sbatch --partition");
  slurm->add_option("--time", sa.time, "sbatch --time per task (e.g. 02:00:00)");
  slurm->add_option("--cpus-per-task", sa.cpus_per_task, "sbatch --cpus-per-task (= --threads)")
      ->capture_default_str();
  slurm->add_option("--mem", sa.mem, "sbatch --mem per task (e.g. 4G)");
  slurm->add_option("--account", sa.account, "sbatch --account");
  slurm->add_option("--qos", sa.qos, "sbatch --qos");
  slurm
      ->add_option("--max-running", sa.array_parallel,
                   "At most this many array tasks at once (--array=...%K); 0: no limit")
      ->capture_default_str();
  slurm->add_flag("--submit", sa.submit, "Submit with sbatch and print the job ids");
  slurm->add_flag("--missing", sa.missing_only,
                  "Only the tasks whose shard has missing clips (after a failure or scancel)");
  slurm->add_option("--sbatch", sa.sbatch, "The sbatch program")->capture_default_str();
  slurm->add_option("--actionfarm", sa.actionfarm,
                    "The actionfarm binary the tasks run (default: this one)");
  std::string status_dir;
  int status_shards = 0;
  bool status_json = false, status_verify = false;
  CLI::App* status = app.add_subcommand(
      "status", "Clips done / missing per shard of a dataset folder (exit 1 while incomplete)");
  status->add_option("dir", status_dir, "Dataset folder")->required();
  status->add_option("--shards", status_shards, "N (default: from slurm/jobs.json or manifests)")
      ->capture_default_str();
  status->add_flag("--json", status_json, "One JSON object instead of text");
  status->add_flag("--verify", status_verify, "Hash every finished clip's files (slow)");

  pipeline::RealismOptions ro;
  std::string ro_real, ro_spans, ro_dataset, ro_db, ro_out = ro.out_dir.string();
  CLI::App* realism = app.add_subcommand(
      "realism",
      "How realistic the motion is: per-action statistics of synthetic vs real captures and a "
      "sim->real score (a classifier trained on synthetic windows, tested on real ones)");
  realism->add_option("--real", ro_real, "Folder of captures, one subfolder per action")
      ->required();
  realism->add_option("--spans", ro_spans,
                      "Spans of the action inside each capture (actionfarm.realism_spans JSON)");
  realism->add_option("--dataset", ro_dataset,
                      "A farm dataset folder as the synthetic side (default: simulate the "
                      "vocabulary)");
  realism
      ->add_option(
          "--clips-per-action", ro.clips_per_action,
          fmt::format("Simulated clips per action (1..{})", pipeline::kRealismMaxClipsPerAction))
      ->capture_default_str();
  realism->add_option("--seed", ro.seed, "Seed of the simulated clips and the classifier")
      ->capture_default_str();
  realism
      ->add_option("--window-s", ro.window_s,
                   fmt::format("Window length, seconds ({}..{}); stride half a window",
                               pipeline::kRealismMinWindowS, pipeline::kRealismMaxWindowS))
      ->capture_default_str();
  realism->add_option("--db", ro_db, "Action database file or directory (default: built in)");
  realism->add_option("--out", ro_out, "Report folder")->capture_default_str();
  realism->add_flag("--features", ro.features,
                    "Also write windows.csv: every window's classifier features (synthetic and "
                    "real), to train or inspect other models on the same windows");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }
  if (*actions) return run_actions(actions_db, list_units);
  if (*realism) {
    ro.real_dir = ro_real;
    ro.spans_file = ro_spans;
    ro.dataset_dir = ro_dataset;
    ro.out_dir = ro_out;
    sim::Database ro_database;
    if (!ro_db.empty()) {
      Result<sim::Database> d = sim::load_database(ro_db);
      if (!d.ok()) {
        std::fprintf(stderr, "actionfarm: %s\n", d.error().what().c_str());
        return kExitBadInput;
      }
      ro_database = std::move(d).value();
      ro.database = &ro_database;
    }
    Result<pipeline::RealismReport> r = pipeline::run_realism(ro);
    if (!r.ok()) return report(r.error());
    int flagged = 0;
    for (const pipeline::StatComparison& c : r->comparisons) flagged += c.flagged ? 1 : 0;
    int real_windows = 0;
    for (const auto& [a, n] : r->real_windows) real_windows += n;
    std::printf("realism: %zu classes, %d real windows, %zu file(s) skipped\n", r->classes.size(),
                real_windows, r->skipped.size());
    std::printf("realism: sim->real macro recall %.3f (chance %.3f), accuracy %.3f\n",
                r->macro_recall, 1.0 / static_cast<double>(r->classes.size()), r->accuracy);
    for (const std::string& c : r->classes)
      std::printf("  %-16s recall %.3f\n", c.c_str(), r->recall.at(c));
    std::printf("realism: %d action statistics outside the real p10-p90 -> %s/realism.md\n",
                flagged, ro_out.c_str());
    return kExitOk;
  }
  if (*import_bvh) return mocap_cli::run_import_bvh(import_args);
  if (*cameras) return run_cameras(ca);
  if (*humanoid) return run_make_humanoid(ha);
  if (*pose) return run_pose(pa);
  if (*farm) {
    if (!shard.empty()) {
      int i = -1, n = -1;
      char tail = 0;
      if (std::sscanf(shard.c_str(), "%d/%d%c", &i, &n, &tail) != 2)
        return report(fail("--shard", fmt::format("'{}' is not i/N", shard)));
      fa.shard_index = i;
      fa.shard_count = n;
    }
    fa.only_clip = only;
    fa.check_space = !no_space_check;
    Result<pipeline::FarmSummary> r = pipeline::run_farm(fa);
    if (!r.ok()) return report(r.error());
    if (!fa.quiet)
      std::printf("farm: %d clips (%d rendered, %d already done, %d failed), %lld frames -> %s\n",
                  r->planned, r->rendered, r->skipped, r->failed, static_cast<long long>(r->frames),
                  fa.out_dir.c_str());
    if (r->disk_full) return kExitBadInput;
    return r->failed > 0 ? 1 : kExitOk;
  }
  if (*merge) {
    if (Status s = pipeline::merge_datasets(merge_in, merge_out); !s.ok()) {
      std::fprintf(stderr, "actionfarm: error: %s\n", s.error().what().c_str());
      return 1;
    }
    std::printf("merge: %zu folder(s) -> %s\n", merge_in.size(), merge_out.c_str());
    return kExitOk;
  }
  if (*verify) {
    Result<std::vector<std::string>> r = pipeline::verify_dataset(verify_dir);
    if (!r.ok()) return report(r.error());
    for (const std::string& p : *r) std::fprintf(stderr, "verify: %s\n", p.c_str());
    std::printf("verify: %s: %zu problem(s)\n", verify_dir.c_str(), r->size());
    return r->empty() ? kExitOk : 1;
  }
  if (*slurm) {
    Result<pipeline::SlurmJobs> r = pipeline::slurm_command(sa);
    if (!r.ok()) return report(r.error());
    std::printf("slurm: wrote %s and %s\n", r->farm_script.c_str(), r->merge_script.c_str());
    if (!sa.submit) {
      if (!r->sbatch_array.empty()) std::printf("submit with:\n  %s\n", r->sbatch_array.c_str());
      std::printf("  %s\n", r->sbatch_merge.c_str());
    } else {
      if (!r->array_job.empty())
        std::printf("slurm: array job %s (%zu task(s)), merge job %s (afterok)\n",
                    r->array_job.c_str(), r->tasks.size(), r->merge_job.c_str());
      else
        std::printf("slurm: no shard has missing clips; merge job %s\n", r->merge_job.c_str());
    }
    return kExitOk;
  }
  if (*status) {
    Result<pipeline::DatasetStatus> r =
        pipeline::dataset_status(status_dir, status_shards, status_verify);
    if (!r.ok()) return report(r.error());
    const pipeline::DatasetStatus& st = *r;
    if (status_json) {
      nlohmann::json shards = nlohmann::json::array();
      for (const pipeline::ShardStatus& s : st.shards)
        shards.push_back(
            {{"index", s.index}, {"planned", s.planned}, {"done", s.done}, {"missing", s.missing}});
      std::printf("%s\n", nlohmann::json({{"name", st.name},
                                          {"spec_hash", st.spec_hash},
                                          {"total", st.total},
                                          {"done", st.done},
                                          {"shard_count", st.shard_count},
                                          {"shards", shards},
                                          {"missing", st.missing},
                                          {"in_progress", st.in_progress},
                                          {"checksum_failures", st.failed},
                                          {"merged", st.merged}})
                              .dump()
                              .c_str());
    } else {
      std::printf("%s: dataset '%s' (spec %s): %d/%d clips done, %zu missing%s\n",
                  status_dir.c_str(), st.name.c_str(), st.spec_hash.substr(0, 12).c_str(), st.done,
                  st.total, st.missing.size(), st.merged ? ", merged" : "");
      for (const pipeline::ShardStatus& s : st.shards) {
        std::string miss;
        for (std::size_t i = 0; i < s.missing.size() && i < 8; ++i) {
          if (!miss.empty()) miss += ", ";
          miss += s.missing[i];
        }
        if (s.missing.size() > 8) miss += fmt::format(", ... ({} more)", s.missing.size() - 8);
        std::printf("  shard %d/%d: %d/%d done%s%s\n", s.index, st.shard_count, s.done, s.planned,
                    miss.empty() ? "" : "; missing: ", miss.c_str());
      }
      for (const std::string& p : st.in_progress)
        std::printf("  in progress or left by a killed task: %s\n", p.c_str());
      for (const std::string& f : st.failed) std::printf("  checksum mismatch: %s\n", f.c_str());
    }
    return st.done == st.total && st.failed.empty() ? kExitOk : 1;
  }
  if (*render) {
    ra.width = width;
    ra.height = height;
    ra.exr = !no_exr;
    ra.png = !no_png;
    ra.ground = !no_ground;
    ra.sun_with_env_map = render->get_option("--sun")->count() > 0;
    if (Status s = pipeline::render_command(ra); !s.ok()) return report(s.error());
    return kExitOk;
  }
  return run_motion(m);
}
