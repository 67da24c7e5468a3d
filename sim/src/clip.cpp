#include <farm/sim/clip.h>

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <farm/base/io.h>
#include <farm/base/json.h>
#include <farm/base/math.h>

namespace farm::sim {
namespace {

using nlohmann::json;

std::string piece_shape(const Segment& s) {
  if (s.kind == SegmentKind::kBlend) return "blend";
  switch (s.piece.kind) {
    case PieceKind::kHold:
      return "hold";
    case PieceKind::kHermite:
      return "hermite";
    case PieceKind::kProfile:
      return std::string(shape_name(s.piece.shape));
  }
  return "hold";
}

// Flight height below which the body is on the ground (the stance foot is held fixed).
constexpr double kContactM = 1e-4;

// Feet points with the root at the origin (its heading and pelvis angles as given).
void feet_at(std::span<const double, kDofCount> angles, const RootState& root, double height_m,
             std::array<Vec3, 4>& feet) {
  std::array<Vec3, kJointCount> pos;
  std::array<Mat3, kJointCount> rot;
  FkJob job{angles, root, height_m, pos, rot};
  job.run();
  job.foot_positions(feet);
}

}  // namespace

Result<Clip> compile(const Action& action, const CompileOptions& opt) {
  if (!(opt.fps > 0 && opt.fps <= kMaxFps))
    return fail("fps", fmt::format("fps = {} is outside (0, {}]", opt.fps, kMaxFps));
  if (!(opt.height_m > 0))
    return fail("height_m", fmt::format("height {} m must be > 0", opt.height_m));
  if (Status d = check_duration(action.duration_s, action.name); !d.ok()) return d.error();
  Clip clip;
  clip.name = action.name;
  clip.fps = opt.fps;
  clip.height_m = opt.height_m;
  clip.seed = opt.seed;
  clip.mutated = opt.mutated;
  clip.frames = std::max(1, static_cast<int>(std::floor(action.duration_s * opt.fps + 1e-9)) + 1);
  clip.angles_deg.resize(static_cast<std::size_t>(clip.frames) * kDofCount);
  clip.rates_deg_s.resize(clip.angles_deg.size());
  clip.root.resize(clip.frames);

  // The root is integrated at a fixed internal rate, independent of fps, so that a clip's path
  // does not depend on how densely it is sampled.
  constexpr double kSubRate = 240.0;
  // Contact weights: a foot point this far above the lowest one carries e^-1 of its weight.
  constexpr double kContactSigmaM = 0.01;
  // ... and a point sliding this fast over the ground (m/s) carries e^-1 of its weight.
  constexpr double kSlipSpeedMS = 2.0;
  // The velocity carried through a flight phase is the stance velocity averaged with this time
  // constant: long enough that a crouch and its push-off cancel (a jump in place lands where it
  // took off), short enough to follow a run.
  constexpr double kMomentumTauS = 0.3;
  std::array<double, kDofCount> sub_angles{};
  auto pose_at = [&](double t, std::span<double, kDofCount> out) {
    for (int d = 0; d < kDofCount; ++d) {
      const DofInfo& info = dofs()[d];
      out[d] = std::clamp(action.dofs[d].eval(t).value, info.min_deg, info.max_deg);
    }
  };
  auto root_eval = [&](RootChannel c, double t) {
    return action.root[static_cast<int>(c)].eval(t).value;
  };
  // Heading and pelvis angles at t (position left at the origin).
  auto orientation_at = [&](double t) {
    RootState r;
    r.yaw_deg = root_eval(RootChannel::kYaw, t);
    r.tilt_deg = root_eval(RootChannel::kTilt, t);
    r.obliquity_deg = root_eval(RootChannel::kObliquity, t);
    r.rotation_deg = root_eval(RootChannel::kRotation, t);
    return r;
  };

  // One pass of the root solve, starting with ground velocity (vx0, vz0).
  auto solve = [&](double vx0, double vz0) {
    std::array<Vec3, 4> prev_feet{};
    double px = 0, pz = 0;
    double vx = vx0, vz = vz0;
    double prev_t = 0;
    pose_at(0.0, sub_angles);
    feet_at(sub_angles, orientation_at(0.0), opt.height_m, prev_feet);
    double prev_fwd = root_eval(RootChannel::kForward, 0.0);
    double prev_lat = root_eval(RootChannel::kLateral, 0.0);

    for (int k = 0; k < clip.frames; ++k) {
      double t_frame = std::min(k / opt.fps, action.duration_s);
      int substeps =
          k == 0 ? 0 : std::max(1, static_cast<int>(std::ceil((t_frame - prev_t) * kSubRate)));
      double t_start = prev_t;
      for (int i = 1; i <= substeps; ++i) {
        double t = i == substeps ? t_frame : t_start + (t_frame - t_start) * i / substeps;
        double dt = t - prev_t;
        pose_at(t, sub_angles);
        const RootState orient = orientation_at(t);
        double yaw = orient.yaw_deg;
        double fwd = root_eval(RootChannel::kForward, t);
        double lat = root_eval(RootChannel::kLateral, t);
        double up = root_eval(RootChannel::kUp, t);
        std::array<Vec3, 4> feet;
        feet_at(sub_angles, orient, opt.height_m, feet);
        // Authored displacement along the heading (forward = +Z turned by yaw, lateral = +X).
        double yr = deg_to_rad(yaw);
        double dfwd = fwd - prev_fwd;
        double dlat = lat - prev_lat;
        px += std::sin(yr) * dfwd + std::cos(yr) * dlat;
        pz += std::cos(yr) * dfwd - std::sin(yr) * dlat;
        if (up <= kContactM) {
          // On the ground the foot points in contact stay put and the body moves around them: this
          // carries a walk forward and keeps a kick's support foot planted. Contact is soft: a
          // point's weight falls off with its height above the lowest point and with its speed over
          // the ground (at the body's current velocity), so that a swinging foot that brushes low
          // is not mistaken for the stance foot, and heel/toe and left/right hand over smoothly.
          std::array<double, 4> score;
          double lowest = 1e9;
          for (int p = 0; p < 4; ++p)
            lowest = std::min(lowest, std::max(feet[p].y, prev_feet[p].y));
          double best = -1e300;
          for (int p = 0; p < 4; ++p) {
            double h = std::max(feet[p].y, prev_feet[p].y) - lowest;
            double gx = dt > 0 ? (feet[p].x - prev_feet[p].x) / dt + vx : 0.0;
            double gz = dt > 0 ? (feet[p].z - prev_feet[p].z) / dt + vz : 0.0;
            score[p] = -h / kContactSigmaM - (gx * gx + gz * gz) / (kSlipSpeedMS * kSlipSpeedMS);
            best = std::max(best, score[p]);
          }
          double wsum = 0, dx = 0, dz = 0;
          for (int p = 0; p < 4; ++p) {
            double w = std::exp(score[p] - best);
            wsum += w;
            dx += w * (feet[p].x - prev_feet[p].x);
            dz += w * (feet[p].z - prev_feet[p].z);
          }
          dx /= wsum;
          dz /= wsum;
          px -= dx;
          pz -= dz;
          if (dt > 0) {
            double a = dt / (kMomentumTauS + dt);
            vx += a * (-dx / dt - vx);
            vz += a * (-dz / dt - vz);
          }
        } else {
          // In flight the body keeps the horizontal velocity it took off with.
          px += vx * dt;
          pz += vz * dt;
        }
        prev_feet = feet;
        prev_fwd = fwd;
        prev_lat = lat;
        prev_t = t;
      }
      for (int d = 0; d < kDofCount; ++d) {
        Sample s = action.dofs[d].eval(t_frame);
        const DofInfo& info = dofs()[d];
        // Limits were checked exactly by the builder; clamp only the last-bit rounding.
        clip.angles_deg[k * kDofCount + d] = std::clamp(s.value, info.min_deg, info.max_deg);
        clip.rates_deg_s[k * kDofCount + d] = s.rate;
      }
      double up = std::max(0.0, root_eval(RootChannel::kUp, t_frame));
      RootState& root = clip.root[k];
      root = orientation_at(t_frame);
      double lowest = lowest_foot_height_m(clip.angles(k), opt.height_m, root);
      root.position_m = Vec3(px, -lowest + up, pz);
    }
  };
  // The body's velocity at t = 0 is not known until it has walked a little: a first pass measures
  // the mean velocity over the first second, the second pass starts with it, so that the stance
  // foot of the first steps is recognised as standing still.
  solve(0.0, 0.0);
  int probe = std::min(clip.frames - 1, static_cast<int>(std::floor(opt.fps)));
  double probe_s = probe / opt.fps;
  if (probe > 0 && action.root[static_cast<int>(RootChannel::kUp)].eval(0.0).value <= kContactM) {
    Vec3 d = clip.root[probe].position_m - clip.root[0].position_m;
    solve(d.x / probe_s, d.z / probe_s);
  }

  for (int c = 0; c < kChannelCount; ++c) {
    for (const Segment& s : action.channel(c).segments) {
      SegmentRecord r;
      r.channel = std::string(channel_name(c));
      r.kind = std::string(segment_kind_name(s.kind));
      r.begin_s = s.begin_s;
      r.end_s = s.end_s;
      r.shape = piece_shape(s);
      if (s.kind != SegmentKind::kBlend) {
        r.T = s.piece.kind == PieceKind::kProfile ? s.piece.T : 0.0;
        r.amplitude = s.piece.amplitude;
        r.fraction_begin = s.fraction_begin();
        r.fraction_end = s.fraction_end();
      }
      r.unit = s.unit;
      r.action = s.action;
      clip.segments.push_back(std::move(r));
    }
  }
  for (const Label& l : action.labels) {
    FrameLabel f;
    f.action = l.action;
    f.begin_frame =
        std::clamp(static_cast<int>(std::ceil(l.begin_s * opt.fps - 1e-9)), 0, clip.frames);
    f.end_frame = std::clamp(static_cast<int>(std::ceil(l.end_s * opt.fps - 1e-9)), 0, clip.frames);
    if (&l == &action.labels.back()) f.end_frame = clip.frames;
    if (f.end_frame > f.begin_frame) clip.labels.push_back(std::move(f));
  }
  return clip;
}

double contact_speed_p90(const Clip& clip) {
  constexpr double kTouchM = 0.005;
  std::vector<double> speeds;
  std::array<Vec3, 4> prev{};
  std::array<Vec3, kJointCount> pos;
  std::array<Mat3, kJointCount> rot;
  for (int k = 0; k < clip.frames; ++k) {
    FkJob job{clip.angles(k), clip.root[static_cast<std::size_t>(k)], clip.height_m, pos, rot};
    job.run();
    std::array<Vec3, 4> feet;
    job.foot_positions(feet);
    for (int foot = 0; k > 0 && foot < 2; ++foot) {
      double pivot = -1;
      for (int i = 2 * foot; i < 2 * foot + 2; ++i)
        if (feet[i].y < kTouchM && prev[i].y < kTouchM) {
          const double v = std::hypot(feet[i].x - prev[i].x, feet[i].z - prev[i].z) * clip.fps;
          pivot = pivot < 0 ? v : std::min(pivot, v);
        }
      if (pivot >= 0) speeds.push_back(pivot);
    }
    prev = feet;
  }
  if (speeds.empty()) return 0.0;
  const std::size_t at = speeds.size() * 9 / 10;
  std::nth_element(speeds.begin(), speeds.begin() + static_cast<std::ptrdiff_t>(at), speeds.end());
  return speeds[at];
}

Status write_motion_json(const Clip& clip, const std::filesystem::path& path) {
  json j;
  j["format"] = "actionfarm.motion";
  j["version"] = 1;
  j["name"] = clip.name;
  j["fps"] = clip.fps;
  j["frames"] = clip.frames;
  j["body_height_m"] = clip.height_m;
  j["seed"] = clip.seed;
  j["mutated"] = clip.mutated;
  json names = json::array();
  for (const DofInfo& d : dofs()) names.push_back(d.name);
  j["dof_names"] = names;
  json angles = json::array();
  json root = json::array();
  for (int k = 0; k < clip.frames; ++k) {
    json row = json::array();
    for (double a : clip.angles(k)) row.push_back(a);
    angles.push_back(std::move(row));
    const RootState& r = clip.root[k];
    root.push_back({r.position_m.x, r.position_m.y, r.position_m.z, r.yaw_deg, r.tilt_deg,
                    r.obliquity_deg, r.rotation_deg});
  }
  j["angles_deg"] = std::move(angles);
  j["root"] = std::move(root);
  json segs = json::array();
  for (const SegmentRecord& s : clip.segments) {
    json o{{"dof", s.channel}, {"kind", s.kind}, {"begin", s.begin_s}, {"end", s.end_s},
           {"shape", s.shape}, {"unit", s.unit}, {"action", s.action}};
    if (s.kind != "blend") {
      o["T"] = s.T;
      const bool metres =
          s.channel == "root.forward" || s.channel == "root.lateral" || s.channel == "root.up";
      o[metres ? "amplitude_m" : "amplitude_deg"] = s.amplitude;
      if (s.fraction_begin != 0.0 || s.fraction_end != 1.0)
        o["fraction"] = {s.fraction_begin, s.fraction_end};
    }
    segs.push_back(std::move(o));
  }
  j["segments"] = std::move(segs);
  json labels = json::array();
  for (const FrameLabel& l : clip.labels)
    labels.push_back(
        {{"action", l.action}, {"begin_frame", l.begin_frame}, {"end_frame", l.end_frame}});
  j["labels"] = std::move(labels);
  return write_file_atomic(path, j.dump(1) + "\n");
}

Result<Clip> read_motion_json(const std::filesystem::path& path) {
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  std::string src = path.string();
  Result<json> parsed = parse_json(*text, src);
  if (!parsed.ok()) return parsed.error();
  const json& j = *parsed;
  if (!j.is_object()) return fail(src, "expected a JSON object at the top level");
  if (!j.contains("format") || !j["format"].is_string() || j["format"] != "actionfarm.motion")
    return fail(src + ": format", "expected \"actionfarm.motion\"");
  static constexpr std::array<std::string_view, 13> kKeys{
      "format",  "version",   "name",       "fps",  "frames", "body_height_m", "seed",
      "mutated", "dof_names", "angles_deg", "root", "labels", "segments"};
  for (auto it = j.begin(); it != j.end(); ++it)
    if (std::find(kKeys.begin(), kKeys.end(), it.key()) == kKeys.end())
      return fail(fmt::format("{}: {}", src, it.key()), "unknown key");
  Clip c;
  // The field being read, for the error of a missing key or a value of the wrong type.
  std::string_view field = "version";
  int i1 = -1, i2 = -1;
  auto where = [&] {
    std::string w = fmt::format("{}: {}", src, field);
    if (i1 >= 0) w += fmt::format("[{}]", i1);
    if (i2 >= 0) w += fmt::format("[{}]", i2);
    return w;
  };
  try {
    if (j.at("version").get<int>() != 1)
      return fail(where(), fmt::format("{} is not 1", j.at("version").dump()));
    field = "name";
    c.name = j.at("name").get<std::string>();
    field = "fps";
    c.fps = j.at("fps").get<double>();
    if (!(c.fps > 0.0 && c.fps <= kMaxFps))
      return fail(where(), fmt::format("{} is outside (0, {}]", c.fps, kMaxFps));
    field = "frames";
    c.frames = j.at("frames").get<int>();
    // At most kMaxDurationS of motion, checked before the frames are read.
    if (c.frames < 1 || c.frames > max_frames(c.fps))
      return fail(where(), fmt::format("{} is outside [1, {}] ({} s at {} fps)", c.frames,
                                       max_frames(c.fps), kMaxDurationS, c.fps));
    field = "body_height_m";
    c.height_m = j.at("body_height_m").get<double>();
    if (!(c.height_m > 0.0) || !std::isfinite(c.height_m))
      return fail(where(), fmt::format("{} must be > 0", c.height_m));
    field = "seed";
    c.seed = j.at("seed").get<std::uint64_t>();
    field = "mutated";
    c.mutated = j.at("mutated").get<bool>();
    field = "dof_names";
    const json& names = j.at("dof_names");
    if (!names.is_array() || names.size() != kDofCount) return fail(where(), "expected 22 names");
    for (i1 = 0; i1 < kDofCount; ++i1)
      if (names[i1].get<std::string>() != dofs()[i1].name)
        return fail(where(), fmt::format("'{}' where '{}' was expected",
                                         names[i1].get<std::string>(), dofs()[i1].name));
    i1 = -1;
    field = "angles_deg";
    const json& angles = j.at("angles_deg");
    field = "root";
    const json& root = j.at("root");
    if (!angles.is_array() || !root.is_array() || static_cast<int>(angles.size()) != c.frames ||
        static_cast<int>(root.size()) != c.frames)
      return fail(src + ": angles_deg", fmt::format("expected {} frames", c.frames));
    c.angles_deg.reserve(static_cast<std::size_t>(c.frames) * kDofCount);
    c.root.reserve(static_cast<std::size_t>(c.frames));
    for (int k = 0; k < c.frames; ++k) {
      field = "angles_deg";
      i1 = k;
      if (!angles[k].is_array() || angles[k].size() != kDofCount)
        return fail(where(), "expected 22 angles");
      for (i2 = 0; i2 < kDofCount; ++i2) {
        // Every clip we write is clamped into the DOFs' ranges (compile(), retarget()).
        const double v = angles[k][i2].get<double>();
        if (auto e = check_dof_range(i2, v, where(), 1e-9)) return *e;
        c.angles_deg.push_back(v);
      }
      i2 = -1;
      field = "root";
      // Version 1 files written before the pelvis channels have 4 values per frame.
      if (!root[k].is_array() || (root[k].size() != 4 && root[k].size() != 7))
        return fail(where(), fmt::format("expected 4 or 7 values, found {}", root[k].size()));
      RootState r;
      r.position_m = Vec3(root[k].at(0).get<double>(), root[k].at(1).get<double>(),
                          root[k].at(2).get<double>());
      r.yaw_deg = root[k].at(3).get<double>();
      if (root[k].size() == 7) {
        r.tilt_deg = root[k].at(4).get<double>();
        r.obliquity_deg = root[k].at(5).get<double>();
        r.rotation_deg = root[k].at(6).get<double>();
        const std::array<double, 3> pel{r.tilt_deg, r.obliquity_deg, r.rotation_deg};
        for (int q = 0; q < 3; ++q)
          if (!(std::abs(pel[q]) <= kPelvisLimitsDeg[q] + 1e-9))
            return fail(fmt::format("{}: root[{}][{}]", src, k, 4 + q),
                        fmt::format("{} = {} deg is outside its range ±{} deg",
                                    channel_name(kDofCount + 4 + q), pel[q], kPelvisLimitsDeg[q]));
      }
      c.root.push_back(r);
    }
    field = "labels";
    i1 = 0;
    for (const json& l : j.at("labels")) {
      FrameLabel fl{l.at("action").get<std::string>(), l.at("begin_frame").get<int>(),
                    l.at("end_frame").get<int>()};
      if (fl.begin_frame < 0 || fl.end_frame <= fl.begin_frame || fl.end_frame > c.frames)
        return fail(where(), fmt::format("frames [{}, {}) are not a span of [0, {})",
                                         fl.begin_frame, fl.end_frame, c.frames));
      c.labels.push_back(std::move(fl));
      ++i1;
    }
    field = "segments";
    i1 = 0;
    for (const json& sj : j.at("segments")) {
      SegmentRecord r;
      r.channel = sj.at("dof").get<std::string>();
      r.kind = sj.at("kind").get<std::string>();
      r.begin_s = sj.at("begin").get<double>();
      r.end_s = sj.at("end").get<double>();
      r.shape = sj.at("shape").get<std::string>();
      r.unit = sj.at("unit").get<std::string>();
      r.action = sj.at("action").get<std::string>();
      r.T = sj.value("T", 0.0);
      r.amplitude = sj.contains("amplitude_deg") ? sj["amplitude_deg"].get<double>()
                                                 : sj.value("amplitude_m", 0.0);
      c.segments.push_back(std::move(r));
      ++i1;
    }
  } catch (const json::exception& e) {
    // nlohmann's own words without its "[json.exception.type_error.302] " prefix.
    std::string_view what = e.what();
    if (const std::size_t k = what.find("] "); what.starts_with("[json.") && k != what.npos)
      what.remove_prefix(k + 2);
    return fail(where(), fmt::format("malformed motion JSON: {}", what));
  }
  c.rates_deg_s.assign(c.angles_deg.size(), 0.0);
  return c;
}

}  // namespace farm::sim
