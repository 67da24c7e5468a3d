#include <farm/pipeline/realism.h>

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <set>
#include <system_error>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/ml.hpp>

#include <farm/base/io.h>
#include <farm/base/json.h>
#include <farm/base/rng.h>
#include <farm/pipeline/corpus.h>
#include <farm/pipeline/plot.h>
#include <farm/sim/database.h>
#include <farm/sim/mocap.h>
#include <farm/sim/mutation.h>

#include "dataset.h"

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Joint indices of the 15-joint model (sim/README.md).
enum J : int {
  kPelvis = 0,
  kVl5 = 1,
  kSkullbase = 2,
  kLShoulder = 3,
  kLElbow = 4,
  kLWrist = 5,
  kRShoulder = 6,
  kRElbow = 7,
  kRWrist = 8,
  kLHip = 9,
  kLKnee = 10,
  kLAnkle = 11,
  kRHip = 12,
  kRKnee = 13,
  kRAnkle = 14
};

// Our leg (hip→knee + knee→ankle) as a fraction of stature (sim/README.md, Drillis & Contini).
constexpr double kLegPerStature = 0.471;
// Step detection: a step is an extreme of the fore–aft ankle separation beyond ±this × stature.
constexpr double kStepThresholdPerStature = 0.06;
// Hand oscillation: the wrist's lateral range must reach this (m) to have a frequency.
constexpr double kMinHandSwingM = 0.05;
constexpr double kHandFreqLoHz = 0.3, kHandFreqHiHz = 6.0, kHandFreqStepHz = 0.05;
constexpr int kForestTrees = 200;
constexpr int kForestDepth = 16;

enum S : int {
  kSpeed = 0,
  kSpeedVar,
  kHeadingChange,
  kPelvisRange,
  kPelvisOverAnkleMin,
  kSway,
  kStepLength,
  kCadence,
  kKneeMax,
  kSupportKnee,
  kTrunkLeanMax,
  kTrunkLeanMean,
  kStanceWidth,
  kWristAboveShoulder,
  kHandFreq,
  kWristDistMin,
  kWristDistMax,
  kArmElevation
};

constexpr std::array<StatInfo, kStatCount> kStats{{
    {"speed_m_s", "m/s", "mean ground (horizontal) speed of the pelvis, central differences"},
    {"speed_variation_m_s", "m/s", "p90 − p10 of the 0.1 s-smoothed pelvis ground speed"},
    {"heading_change_deg", "deg",
     "|heading at the last frame − heading at the first| (heading from the hip line, unwrapped)"},
    {"pelvis_height_range_m", "m",
     "max − min of the pelvis height (vertical bob, squat depth, flight)"},
    {"pelvis_over_ankle_min_m", "m",
     "min over frames of pelvis height above the lower ankle (squat / sit depth)"},
    {"lateral_sway_m", "m",
     "range of the pelvis along the window's mean left axis after removing its linear trend"},
    {"step_length_m", "m",
     "mean |fore–aft ankle separation| at its alternating extremes beyond ±0.06 stature "
     "(needs ≥ 2 steps)"},
    {"cadence_steps_min", "steps/min",
     "60 / mean time between those alternating extremes (needs ≥ 2 steps)"},
    {"knee_flexion_max_deg", "deg", "max over frames and legs of the thigh–shank angle"},
    {"support_knee_flexion_deg", "deg",
     "median over frames of the knee flexion of the leg whose ankle is lower"},
    {"trunk_lean_max_deg", "deg", "max angle of pelvis→skullbase from vertical"},
    {"trunk_lean_mean_deg", "deg", "mean angle of pelvis→skullbase from vertical"},
    {"stance_width_m", "m", "median |left–right ankle separation| across the heading"},
    {"wrist_above_shoulder_m", "m", "max over frames and hands of wrist height − shoulder height"},
    {"hand_frequency_hz", "Hz",
     "dominant frequency (Hann-windowed DFT, 0.3–6 Hz) of the lateral body-frame motion of the "
     "wrist that moves more, when it moves ≥ 0.05 m"},
    {"wrist_distance_min_m", "m", "min wrist–wrist distance"},
    {"wrist_distance_max_m", "m", "max wrist–wrist distance"},
    {"arm_elevation_max_deg", "deg",
     "max over frames and arms of the angle of shoulder→elbow from straight down"},
}};

// Statistics that are lengths (metres) or speeds (m/s): divided by stature in the features.
constexpr std::array<bool, kStatCount> kScaled{true, true,  false, true,  true,  true,
                                               true, false, false, false, false, false,
                                               true, true,  false, true,  true,  false};

double rad2deg(double r) { return r * 180.0 / std::numbers::pi; }

double angle_deg(const Vec3& a, const Vec3& b) {
  const double la = glm::length(a), lb = glm::length(b);
  if (!(la > 1e-12) || !(lb > 1e-12)) return 0.0;
  return rad2deg(std::acos(std::clamp(glm::dot(a, b) / (la * lb), -1.0, 1.0)));
}

// The body's left on the ground from the hip line (shoulders when the hips coincide).
Vec3 left_axis(const Vec3* p) {
  Vec3 l = p[kLHip] - p[kRHip];
  l.y = 0.0;
  if (glm::length(l) < 1e-9) {
    l = p[kLShoulder] - p[kRShoulder];
    l.y = 0.0;
  }
  const double n = glm::length(l);
  return n > 1e-12 ? l / n : Vec3(1.0, 0.0, 0.0);
}
// Forward = left × up (left +X, up +Y → forward +Z).
Vec3 forward_of(const Vec3& left) { return Vec3(-left.z, 0.0, left.x); }

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(std::floor(pos));
  const std::size_t j = std::min(v.size() - 1, i + 1);
  const double f = pos - static_cast<double>(i);
  return v[i] + (v[j] - v[i]) * f;
}

double knee_flexion(const Vec3* p, bool left) {
  const int h = left ? kLHip : kRHip, k = left ? kLKnee : kRKnee, a = left ? kLAnkle : kRAnkle;
  return angle_deg(p[k] - p[h], p[a] - p[k]);
}

}  // namespace

std::span<const StatInfo, kStatCount> realism_statistics() { return kStats; }

JointTrack track_from_clip(const sim::Clip& clip, std::string action, std::string source,
                           double fps) {
  JointTrack t;
  t.action = std::move(action);
  t.source = std::move(source);
  t.fps = fps;
  std::vector<Vec3> native(static_cast<std::size_t>(clip.frames) * sim::kJointCount);
  std::array<Mat3, sim::kJointCount> rot{};
  for (int k = 0; k < clip.frames; ++k) {
    sim::FkJob job{
        clip.angles(k), clip.root[static_cast<std::size_t>(k)], clip.height_m,
        std::span<Vec3, sim::kJointCount>(
            native.data() + static_cast<std::size_t>(k) * sim::kJointCount, sim::kJointCount),
        rot};
    job.run();
  }
  const double dur = (clip.frames - 1) / clip.fps;
  t.frames = static_cast<int>(std::floor(dur * fps + 1e-9)) + 1;
  t.positions_m.resize(static_cast<std::size_t>(t.frames) * sim::kJointCount);
  for (int k = 0; k < t.frames; ++k) {
    const double u = k / fps * clip.fps;
    const int i = std::min(clip.frames - 1, static_cast<int>(std::floor(u)));
    const int j = std::min(clip.frames - 1, i + 1);
    const double f = u - i;
    for (int q = 0; q < sim::kJointCount; ++q)
      t.positions_m[static_cast<std::size_t>(k) * sim::kJointCount + q] =
          native[static_cast<std::size_t>(i) * sim::kJointCount + q] * (1.0 - f) +
          native[static_cast<std::size_t>(j) * sim::kJointCount + q] * f;
  }
  return t;
}

double track_stature_m(const JointTrack& track) {
  double sum = 0.0;
  for (int k = 0; k < track.frames; ++k) {
    const Vec3* p = track.frame(k);
    sum += 0.5 * (glm::length(p[kLKnee] - p[kLHip]) + glm::length(p[kLAnkle] - p[kLKnee]) +
                  glm::length(p[kRKnee] - p[kRHip]) + glm::length(p[kRAnkle] - p[kRKnee]));
  }
  return sum / std::max(1, track.frames) / kLegPerStature;
}

std::array<double, kStatCount> window_statistics(const JointTrack& track, int begin, int end) {
  std::array<double, kStatCount> s{};
  const int n = end - begin;
  const double fps = track.fps;
  const double stature = track_stature_m(track);
  auto P = [&](int k) { return track.frame(begin + k); };

  // Heading frames per frame and the window's mean heading.
  std::vector<Vec3> left(static_cast<std::size_t>(n)), fwd(static_cast<std::size_t>(n));
  Vec3 mean_left(0.0);
  for (int k = 0; k < n; ++k) {
    left[k] = left_axis(P(k));
    fwd[k] = forward_of(left[k]);
    mean_left += left[k];
  }
  mean_left.y = 0.0;
  mean_left = glm::length(mean_left) > 1e-12 ? glm::normalize(mean_left) : left[0];

  // Pelvis ground speed (central differences) and its 0.1 s moving average.
  std::vector<double> speed(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const int a = std::max(0, k - 1), b = std::min(n - 1, k + 1);
    Vec3 d = P(b)[kPelvis] - P(a)[kPelvis];
    d.y = 0.0;
    speed[k] = glm::length(d) * fps / (b - a);
  }
  const int half = std::max(0, static_cast<int>(std::lround(0.1 * fps)) / 2);
  std::vector<double> smooth(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    double acc = 0.0;
    int c = 0;
    for (int q = std::max(0, k - half); q <= std::min(n - 1, k + half); ++q, ++c) acc += speed[q];
    smooth[k] = acc / c;
  }
  double mean_speed = 0.0;
  for (double v : speed) mean_speed += v;
  s[kSpeed] = mean_speed / n;
  s[kSpeedVar] = percentile(smooth, 0.9) - percentile(smooth, 0.1);

  // Heading change, unwrapped frame to frame.
  double heading = 0.0;
  for (int k = 1; k < n; ++k) {
    const double cross = left[k - 1].z * left[k].x - left[k - 1].x * left[k].z;
    heading += std::atan2(cross, glm::dot(left[k - 1], left[k]));
  }
  s[kHeadingChange] = std::abs(rad2deg(heading));

  // Pelvis heights and lateral sway.
  double ymin = 1e300, ymax = -1e300, over_min = 1e300;
  std::vector<double> lat(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const Vec3* p = P(k);
    ymin = std::min(ymin, p[kPelvis].y);
    ymax = std::max(ymax, p[kPelvis].y);
    over_min = std::min(over_min, p[kPelvis].y - std::min(p[kLAnkle].y, p[kRAnkle].y));
    lat[k] = glm::dot(p[kPelvis], mean_left);
  }
  s[kPelvisRange] = ymax - ymin;
  s[kPelvisOverAnkleMin] = over_min;
  {
    // Least-squares line through (k, lat[k]), then the range of the residual.
    double sk = 0, sl = 0, skk = 0, skl = 0;
    for (int k = 0; k < n; ++k) sk += k, sl += lat[k], skk += double(k) * k, skl += k * lat[k];
    const double den = n * skk - sk * sk;
    const double slope = den > 0 ? (n * skl - sk * sl) / den : 0.0;
    const double icpt = (sl - slope * sk) / n;
    double rmin = 1e300, rmax = -1e300;
    for (int k = 0; k < n; ++k) {
      const double r = lat[k] - (icpt + slope * k);
      rmin = std::min(rmin, r);
      rmax = std::max(rmax, r);
    }
    s[kSway] = rmax - rmin;
  }

  // Steps: alternating extremes of the fore–aft ankle separation beyond ±threshold.
  {
    const double thr = kStepThresholdPerStature * stature;
    std::vector<std::pair<int, double>> extremes;  // frame, |separation|
    int side = 0, best_k = -1;
    double best = 0.0;
    for (int k = 0; k < n; ++k) {
      const double d = glm::dot(P(k)[kLAnkle] - P(k)[kRAnkle], fwd[k]);
      const int sd = d > thr ? 1 : (d < -thr ? -1 : 0);
      if (sd != 0 && sd != side) {
        if (side != 0 && best_k >= 0) extremes.emplace_back(best_k, best);
        side = sd;
        best = 0.0;
        best_k = -1;
      }
      if (side != 0 && sd == side && std::abs(d) > best) best = std::abs(d), best_k = k;
    }
    // The last excursion counts when the separation has come back from it inside the window.
    if (side != 0 && best_k >= 0 && best_k < n - 1) {
      const double d_end = glm::dot(P(n - 1)[kLAnkle] - P(n - 1)[kRAnkle], fwd[n - 1]);
      if (std::abs(d_end) < best - thr) extremes.emplace_back(best_k, best);
    }
    if (extremes.size() >= 2) {
      double len = 0.0;
      for (const auto& e : extremes) len += e.second;
      s[kStepLength] = len / static_cast<double>(extremes.size());
      const double span_s = (extremes.back().first - extremes.front().first) / fps;
      s[kCadence] = span_s > 0 ? 60.0 * static_cast<double>(extremes.size() - 1) / span_s : kNaN;
    } else {
      s[kStepLength] = kNaN;
      s[kCadence] = kNaN;
    }
  }

  // Knees, trunk, stance, hands, arms.
  std::vector<double> support, stance;
  double knee_max = 0.0, lean_max = 0.0, lean_sum = 0.0, above = -1e300, wmin = 1e300,
         wmax = -1e300, elev = 0.0;
  std::array<std::vector<double>, 2> wrist_lat;
  for (int k = 0; k < n; ++k) {
    const Vec3* p = P(k);
    const double kl = knee_flexion(p, true), kr = knee_flexion(p, false);
    knee_max = std::max({knee_max, kl, kr});
    support.push_back(p[kLAnkle].y <= p[kRAnkle].y ? kl : kr);
    const double lean = angle_deg(p[kSkullbase] - p[kPelvis], Vec3(0.0, 1.0, 0.0));
    lean_max = std::max(lean_max, lean);
    lean_sum += lean;
    stance.push_back(std::abs(glm::dot(p[kLAnkle] - p[kRAnkle], left[k])));
    above = std::max({above, p[kLWrist].y - p[kLShoulder].y, p[kRWrist].y - p[kRShoulder].y});
    const double wd = glm::length(p[kLWrist] - p[kRWrist]);
    wmin = std::min(wmin, wd);
    wmax = std::max(wmax, wd);
    const Vec3 down(0.0, -1.0, 0.0);
    elev = std::max({elev, angle_deg(p[kLElbow] - p[kLShoulder], down),
                     angle_deg(p[kRElbow] - p[kRShoulder], down)});
    wrist_lat[0].push_back(glm::dot(p[kLWrist] - p[kPelvis], left[k]));
    wrist_lat[1].push_back(glm::dot(p[kRWrist] - p[kPelvis], left[k]));
  }
  s[kKneeMax] = knee_max;
  s[kSupportKnee] = percentile(support, 0.5);
  s[kTrunkLeanMax] = lean_max;
  s[kTrunkLeanMean] = lean_sum / n;
  s[kStanceWidth] = percentile(stance, 0.5);
  s[kWristAboveShoulder] = above;
  s[kWristDistMin] = wmin;
  s[kWristDistMax] = wmax;
  s[kArmElevation] = elev;
  {
    auto range = [](const std::vector<double>& v) {
      const auto [a, b] = std::minmax_element(v.begin(), v.end());
      return *b - *a;
    };
    const int h = range(wrist_lat[0]) >= range(wrist_lat[1]) ? 0 : 1;
    if (range(wrist_lat[h]) < kMinHandSwingM) {
      s[kHandFreq] = kNaN;
    } else {
      std::vector<double> x = wrist_lat[h];
      double mean = 0.0;
      for (double v : x) mean += v;
      mean /= n;
      for (int k = 0; k < n; ++k)
        x[k] = (x[k] - mean) * (0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * k / (n - 1)));
      double best_f = kNaN, best_p = -1.0;
      for (double f = kHandFreqLoHz; f <= kHandFreqHiHz + 1e-9; f += kHandFreqStepHz) {
        double re = 0.0, im = 0.0;
        for (int k = 0; k < n; ++k) {
          const double ph = 2.0 * std::numbers::pi * f * k / fps;
          re += x[k] * std::cos(ph);
          im -= x[k] * std::sin(ph);
        }
        const double pw = re * re + im * im;
        if (pw > best_p) best_p = pw, best_f = f;
      }
      s[kHandFreq] = best_f;
    }
  }
  return s;
}

int realism_feature_count() {
  return 2 * kStatCount + (sim::kJointCount - 1) * 3 * 3 + sim::kJointCount;
}

std::vector<std::string> realism_feature_names() {
  std::vector<std::string> n;
  for (const StatInfo& st : kStats) n.emplace_back(st.name);
  for (const StatInfo& st : kStats) n.push_back(std::string(st.name) + ".defined");
  for (int q = 1; q < sim::kJointCount; ++q)
    for (const char* axis : {"left", "up", "forward"})
      for (const char* what : {"mean", "std", "range"})
        n.push_back(fmt::format("{}.{}.{}", sim::joints()[q].name, axis, what));
  for (int q = 0; q < sim::kJointCount; ++q)
    n.push_back(fmt::format("{}.speed", sim::joints()[q].name));
  return n;
}

std::vector<float> window_features(const JointTrack& track, int begin, int end) {
  std::vector<float> f;
  f.reserve(static_cast<std::size_t>(realism_feature_count()));
  const double stature = track_stature_m(track);
  const std::array<double, kStatCount> s = window_statistics(track, begin, end);
  for (int i = 0; i < kStatCount; ++i) {
    const double v = std::isfinite(s[i]) ? (kScaled[i] ? s[i] / stature : s[i]) : 0.0;
    f.push_back(static_cast<float>(v));
  }
  for (int i = 0; i < kStatCount; ++i) f.push_back(std::isfinite(s[i]) ? 1.0f : 0.0f);
  const int n = end - begin;
  // Body-frame positions: origin at the pelvis, axes left / up / forward of each frame.
  for (int q = 1; q < sim::kJointCount; ++q) {
    for (int axis = 0; axis < 3; ++axis) {
      double sum = 0.0, sum2 = 0.0, lo = 1e300, hi = -1e300;
      for (int k = begin; k < end; ++k) {
        const Vec3* p = track.frame(k);
        const Vec3 l = left_axis(p);
        const Vec3 r = p[q] - p[kPelvis];
        const double v = (axis == 0   ? glm::dot(r, l)
                          : axis == 1 ? r.y
                                      : glm::dot(r, forward_of(l))) /
                         stature;
        sum += v;
        sum2 += v * v;
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
      const double mean = sum / n;
      f.push_back(static_cast<float>(mean));
      f.push_back(static_cast<float>(std::sqrt(std::max(0.0, sum2 / n - mean * mean))));
      f.push_back(static_cast<float>(hi - lo));
    }
  }
  for (int q = 0; q < sim::kJointCount; ++q) {
    double sum = 0.0;
    for (int k = begin + 1; k < end; ++k)
      sum += glm::length(track.frame(k)[q] - track.frame(k - 1)[q]) * track.fps;
    f.push_back(static_cast<float>(sum / std::max(1, n - 1) / stature));
  }
  return f;
}

Result<sim::Clip> load_real_clip(const std::filesystem::path& path) {
  Result<sim::BvhMotion> motion = sim::read_capture(path);
  if (!motion.ok()) return motion.error();
  if (motion->frames < 2) return fail(path.string(), "fewer than 2 frames");
  if (motion->frames / motion->fps > kRealismMaxClipS)
    return fail(path.string(), fmt::format("{:.1f} s is longer than the {} s limit",
                                           motion->frames / motion->fps, kRealismMaxClipS));
  Result<sim::BvhMap> map = sim::auto_bvh_map(*motion);
  if (!map.ok()) return map.error();
  Result<sim::Retargeted> r = sim::retarget(*motion, *map, path.parent_path().filename().string());
  if (!r.ok()) return r.error();
  return std::move(r->clip);
}

Result<RealismSpans> parse_realism_spans(std::string_view text, std::string_view source) {
  Result<json> parsed = parse_json(text, source);
  if (!parsed.ok()) return parsed.error();
  const json& j = *parsed;
  const std::string src(source);
  if (!j.is_object()) return fail(src, "expected a JSON object");
  for (const auto& [key, value] : j.items())
    if (key != "format" && key != "version" && key != "spans")
      return fail(src + ": " + key, "unknown key (expected format, version, spans)");
  if (!j.contains("format") || j["format"] != "actionfarm.realism_spans")
    return fail(src + ": format", fmt::format("{} is not \"actionfarm.realism_spans\"",
                                              j.contains("format") ? j["format"].dump() : "none"));
  if (!j.contains("version") || j["version"] != 1)
    return fail(
        src + ": version",
        fmt::format("version {} is not 1", j.contains("version") ? j["version"].dump() : "none"));
  if (!j.contains("spans") || !j["spans"].is_object())
    return fail(src + ": spans", "expected an object {\"<action>/<file>\": [[begin_s, end_s], …]}");
  RealismSpans out;
  for (const auto& [key, list] : j["spans"].items()) {
    const std::string ctx = fmt::format("{}: spans.{}", src, key);
    const std::size_t slash = key.find('/');
    if (slash == std::string::npos || slash == 0 || slash + 1 == key.size() ||
        key.find('/', slash + 1) != std::string::npos)
      return fail(ctx, fmt::format("key '{}' is not <action>/<file>", key));
    if (!list.is_array() || list.empty())
      return fail(ctx, "expected a non-empty list of [begin_s, end_s]");
    if (list.size() > static_cast<std::size_t>(kRealismMaxSpansPerFile))
      return fail(ctx, fmt::format("{} spans is more than the {} allowed", list.size(),
                                   kRealismMaxSpansPerFile));
    auto& spans = out.spans[key];
    for (std::size_t i = 0; i < list.size(); ++i) {
      const json& sp = list[i];
      const std::string c = fmt::format("{}[{}]", ctx, i);
      if (!sp.is_array() || sp.size() != 2 || !sp[0].is_number() || !sp[1].is_number())
        return fail(c, fmt::format("{} is not [begin_s, end_s]", sp.dump()));
      const double b = sp[0].get<double>(), e = sp[1].get<double>();
      if (!std::isfinite(b) || !std::isfinite(e) || b < 0.0 || !(b < e))
        return fail(c, fmt::format("[{}, {}] must have 0 <= begin_s < end_s", b, e));
      spans.emplace_back(b, e);
    }
  }
  return out;
}

Result<RealismSpans> load_realism_spans(const std::filesystem::path& path) {
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  return parse_realism_spans(*text, path.string());
}

namespace {

struct Window {
  int track = 0;
  int begin = 0;
  int end = 0;
};

struct Side {
  std::vector<JointTrack> tracks;
  std::vector<Window> windows;
};

// Windows of `len` frames, stride len / 2, over frames [b, e) of track `t`; a segment shorter
// than a window gives one window centred on it (moved inside the track); a track shorter than a
// window but at least half of one is one window of its own length; a shorter track gives none.
int add_windows(Side& side, int t, int b, int e, int len) {
  const int frames = side.tracks[static_cast<std::size_t>(t)].frames;
  if (frames < len) {
    if (frames < std::max(4, len / 2)) return 0;
    side.windows.push_back({t, 0, frames});
    return 1;
  }
  const int stride = std::max(1, len / 2);
  int added = 0;
  if (e - b < len) {
    const int start = std::clamp((b + e) / 2 - len / 2, 0, frames - len);
    side.windows.push_back({t, start, start + len});
    return 1;
  }
  for (int s = b; s + len <= e; s += stride, ++added) side.windows.push_back({t, s, s + len});
  return added;
}

struct Capture {
  std::string key;  // "<action>/<file>"
  std::string action;
  int frames = 0;
  int windows = 0;
  std::string status = "used";
};

const sim::Database& vocabulary(const RealismOptions& o) {
  return o.database != nullptr ? *o.database : sim::builtin_database();
}

// The sim side from the vocabulary: N mutated clips per action, made the way the farm
// makes a mutated clip (pipeline/src/farm.cpp, build_clip_action and Farm::render_clip): the
// motion mutated with hash_mix(clip seed, kMotion, 0), compiled at 30 fps for a body height drawn
// from the default spec's distribution with hash_mix(clip seed, kBody).
Result<Side> simulate_side(const RealismOptions& o, int len, const std::vector<std::string>& only) {
  Result<CorpusSpec> spec = detail::load_spec("");
  if (!spec.ok()) return spec.error();
  const sim::Database& db = vocabulary(o);
  const std::vector<std::string> names = db.action_names();
  Side side;
  for (std::size_t a = 0; a < names.size(); ++a) {
    if (!only.empty() && std::find(only.begin(), only.end(), names[a]) == only.end()) continue;
    const sim::ActionDesc* desc = db.find_action(names[a]);
    for (int c = 0; c < o.clips_per_action; ++c) {
      const std::uint64_t clip_seed =
          hash_mix({o.seed, static_cast<std::uint64_t>(a), static_cast<std::uint64_t>(c)});
      sim::MutationOptions mo;
      mo.strength = spec->mutation_strength;
      Result<sim::Mutated> m = sim::mutate(
          db, *desc, hash_mix({clip_seed, static_cast<std::uint64_t>(Stream::kMotion), 0}), mo);
      if (!m.ok()) return m.error();
      Pcg32 body(hash_mix({clip_seed, static_cast<std::uint64_t>(Stream::kBody)}));
      sim::CompileOptions co;
      co.fps = kRealismFps;
      co.height_m = spec->height_m.sample(body);
      co.seed = clip_seed;
      co.mutated = true;
      Result<sim::Clip> clip = sim::compile(m->action, co);
      if (!clip.ok()) return clip.error();
      side.tracks.push_back(
          track_from_clip(*clip, names[a], fmt::format("sim:{}#{}", names[a], c), kRealismFps));
      const int t = static_cast<int>(side.tracks.size()) - 1;
      add_windows(side, t, 0, side.tracks.back().frames, len);
    }
  }
  return side;
}

// A farm dataset: DIR/clips/<id>/labels.json, each run of frames with one action label (not
// "transition") a track, resampled to 30 fps.
Result<Side> dataset_side(const fs::path& dir, const sim::Database& db, int len) {
  std::error_code ec;
  const fs::path clips = dir / "clips";
  if (!fs::is_directory(clips, ec))
    return fail("--dataset",
                fmt::format("'{}' has no clips/ folder (not a dataset)", dir.string()));
  std::vector<fs::path> files;
  for (const fs::directory_entry& e : fs::directory_iterator(clips, ec)) {
    const std::string name = e.path().filename().string();
    if (name.empty() || name[0] == '.') continue;  // a clip being written
    if (fs::is_regular_file(e.path() / "labels.json", ec))
      files.push_back(e.path() / "labels.json");
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) return fail("--dataset", fmt::format("'{}' has no clips", dir.string()));
  Side side;
  for (const fs::path& f : files) {
    Result<json> jr = detail::read_json(f);
    if (!jr.ok()) return jr.error();
    const json& j = *jr;
    const std::string ctx = f.string();
    if (!j.is_object() || !j.contains("frames") || !j["frames"].is_array())
      return fail(ctx + ": frames", "expected a list of frames");
    if (!j.contains("fps") || !j["fps"].is_number() || !(j["fps"].get<double>() > 0))
      return fail(ctx + ": fps", "expected a number > 0");
    const double fps = j["fps"].get<double>();
    const json& frames = j["frames"];
    if (static_cast<double>(frames.size()) / fps > kRealismMaxClipS)
      return fail(ctx + ": frames",
                  fmt::format("{} frames is longer than {} s", frames.size(), kRealismMaxClipS));
    std::string run_action;
    std::vector<Vec3> run;
    auto flush = [&]() {
      const int n = static_cast<int>(run.size()) / sim::kJointCount;
      if (n >= 2 && db.find_action(run_action) != nullptr) {
        // Resample the run to 30 fps.
        JointTrack t;
        t.action = run_action;
        t.source = ctx;
        t.fps = kRealismFps;
        t.frames = static_cast<int>(std::floor((n - 1) / fps * kRealismFps + 1e-9)) + 1;
        for (int k = 0; k < t.frames; ++k) {
          const double u = k / kRealismFps * fps;
          const int i = std::min(n - 1, static_cast<int>(u)), i1 = std::min(n - 1, i + 1);
          for (int q = 0; q < sim::kJointCount; ++q)
            t.positions_m.push_back(
                run[static_cast<std::size_t>(i) * sim::kJointCount + q] * (1.0 - (u - i)) +
                run[static_cast<std::size_t>(i1) * sim::kJointCount + q] * (u - i));
        }
        side.tracks.push_back(std::move(t));
        add_windows(side, static_cast<int>(side.tracks.size()) - 1, 0, side.tracks.back().frames,
                    len);
      }
      run.clear();
    };
    for (std::size_t k = 0; k < frames.size(); ++k) {
      const json& fr = frames[k];
      const std::string fc = fmt::format("{}: frames[{}]", ctx, k);
      if (!fr.is_object() || !fr.contains("action") || !fr["action"].is_string())
        return fail(fc + ".action", "expected a string");
      if (!fr.contains("joints_3d_world") || !fr["joints_3d_world"].is_array() ||
          fr["joints_3d_world"].size() != static_cast<std::size_t>(sim::kJointCount))
        return fail(fc + ".joints_3d_world", "expected 15 × [x, y, z]");
      const std::string a = fr["action"].get<std::string>();
      if (a != run_action) {
        flush();
        run_action = a;
      }
      for (int q = 0; q < sim::kJointCount; ++q) {
        const json& p = fr["joints_3d_world"][static_cast<std::size_t>(q)];
        if (!p.is_array() || p.size() != 3 || !p[0].is_number() || !p[1].is_number() ||
            !p[2].is_number())
          return fail(fmt::format("{}.joints_3d_world[{}]", fc, q), "expected [x, y, z]");
        const Vec3 v(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
        if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
          return fail(fmt::format("{}.joints_3d_world[{}]", fc, q), "not finite");
        run.push_back(v);
      }
    }
    flush();
  }
  return side;
}

Result<Side> real_side(const RealismOptions& o, const RealismSpans* spans, int len,
                       std::vector<Capture>& captures,
                       std::vector<std::pair<std::string, std::string>>& skipped) {
  std::error_code ec;
  if (!fs::is_directory(o.real_dir, ec))
    return fail("--real", fmt::format("'{}' is not a directory", o.real_dir.string()));
  const sim::Database& db = vocabulary(o);
  std::vector<fs::path> folders;
  for (const fs::directory_entry& e : fs::directory_iterator(o.real_dir, ec))
    if (e.is_directory(ec)) folders.push_back(e.path());
  std::sort(folders.begin(), folders.end());
  Side side;
  std::set<std::string> keys;
  for (const fs::path& folder : folders) {
    const std::string action = folder.filename().string();
    if (db.find_action(action) == nullptr) {
      skipped.emplace_back(action + "/", "not an action of the vocabulary");
      continue;
    }
    std::vector<fs::path> files;
    for (const fs::directory_entry& e : fs::directory_iterator(folder, ec)) {
      const std::string ext = e.path().extension().string();
      if (e.is_regular_file(ec) && (ext == ".bvh" || ext == ".amc")) files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) {
      Capture cap;
      cap.key = action + "/" + f.filename().string();
      cap.action = action;
      keys.insert(cap.key);
      Result<sim::Clip> clip = load_real_clip(f);
      if (!clip.ok()) return clip.error();
      side.tracks.push_back(track_from_clip(*clip, action, cap.key, kRealismFps));
      const int t = static_cast<int>(side.tracks.size()) - 1;
      const JointTrack& tr = side.tracks.back();
      cap.frames = tr.frames;
      const double dur = (tr.frames - 1) / kRealismFps;
      std::vector<std::pair<double, double>> use{{0.0, dur}};
      if (spans != nullptr) {
        auto it = spans->spans.find(cap.key);
        if (it != spans->spans.end()) use = it->second;
      }
      for (std::size_t i = 0; i < use.size(); ++i) {
        if (use[i].first > dur)
          return fail(fmt::format("{}: spans.{}[{}]", o.spans_file.string(), cap.key, i),
                      fmt::format("[{}, {}] s starts after the capture's end ({:.2f} s)",
                                  use[i].first, use[i].second, dur));
        const int b = static_cast<int>(std::ceil(use[i].first * kRealismFps - 1e-9));
        const int e = std::min(
            tr.frames, static_cast<int>(std::floor(use[i].second * kRealismFps + 1e-9)) + 1);
        cap.windows += add_windows(side, t, b, e, len);
      }
      if (cap.windows == 0) {
        cap.status = "skipped: shorter than a window";
        skipped.emplace_back(cap.key, "shorter than a window");
      }
      captures.push_back(cap);
    }
  }
  if (keys.empty())
    return fail("--real",
                fmt::format("'{}' has no captures (<action>/*.bvh|*.amc)", o.real_dir.string()));
  if (spans != nullptr)
    for (const auto& [key, list] : spans->spans)
      if (keys.count(key) == 0)
        return fail(fmt::format("{}: spans.{}", o.spans_file.string(), key),
                    fmt::format("no capture '{}' in '{}'", key, o.real_dir.string()));
  return side;
}

std::string fmt_num(double v, int digits = 2) {
  return std::isfinite(v) ? fmt::format("{:.{}f}", v, digits) : "–";
}

json num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

}  // namespace

Result<RealismReport> run_realism(const RealismOptions& o) {
  // Options first, before anything is read or allocated.
  if (o.clips_per_action < 1 || o.clips_per_action > kRealismMaxClipsPerAction)
    return fail("--clips-per-action",
                fmt::format("{} is outside 1..{}", o.clips_per_action, kRealismMaxClipsPerAction));
  if (!(o.window_s >= kRealismMinWindowS && o.window_s <= kRealismMaxWindowS))
    return fail("--window-s", fmt::format("{} s is outside {}..{} s", o.window_s,
                                          kRealismMinWindowS, kRealismMaxWindowS));
  std::error_code ec;
  if (o.real_dir.empty()) return fail("--real", "a directory of captures is required");
  if (!fs::is_directory(o.real_dir, ec))
    return fail("--real", fmt::format("'{}' is not a directory", o.real_dir.string()));
  if (!o.dataset_dir.empty() && !fs::is_directory(o.dataset_dir, ec))
    return fail("--dataset", fmt::format("'{}' is not a directory", o.dataset_dir.string()));
  {
    fs::path parent = fs::absolute(o.out_dir, ec).parent_path();
    if (!fs::is_directory(parent, ec))
      return fail("--out", fmt::format("directory '{}' of '{}' does not exist", parent.string(),
                                       o.out_dir.string()));
    if (fs::exists(o.out_dir, ec) && !fs::is_directory(o.out_dir, ec))
      return fail("--out", fmt::format("'{}' is not a directory", o.out_dir.string()));
  }
  std::optional<RealismSpans> spans;
  if (!o.spans_file.empty()) {
    Result<RealismSpans> s = load_realism_spans(o.spans_file);
    if (!s.ok()) return s.error();
    spans = std::move(s).value();
  }
  const int len = static_cast<int>(std::lround(o.window_s * kRealismFps));

  RealismReport rep;
  std::vector<Capture> captures;
  Result<Side> real = real_side(o, spans ? &*spans : nullptr, len, captures, rep.skipped);
  if (!real.ok()) return real.error();
  if (real->windows.empty())
    return fail("--real", fmt::format("no usable capture windows in '{}'", o.real_dir.string()));
  Result<Side> ours = o.dataset_dir.empty() ? simulate_side(o, len, {})
                                            : dataset_side(o.dataset_dir, vocabulary(o), len);
  if (!ours.ok()) return ours.error();
  if (ours->windows.empty()) return fail("--dataset", "no synthetic windows");

  // Statistics and features of every window.
  auto compute = [&](const Side& side, std::vector<std::array<double, kStatCount>>& stats,
                     std::vector<std::vector<float>>& feats) {
    for (const Window& w : side.windows) {
      const JointTrack& t = side.tracks[static_cast<std::size_t>(w.track)];
      stats.push_back(window_statistics(t, w.begin, w.end));
      feats.push_back(window_features(t, w.begin, w.end));
    }
  };
  std::vector<std::array<double, kStatCount>> ours_stats, real_stats;
  std::vector<std::vector<float>> ours_feats, real_feats;
  compute(*ours, ours_stats, ours_feats);
  compute(*real, real_stats, real_feats);
  auto action_of = [](const Side& side, const Window& w) -> const std::string& {
    return side.tracks[static_cast<std::size_t>(w.track)].action;
  };
  for (const Window& w : ours->windows) ++rep.ours_windows[action_of(*ours, w)];
  for (const Window& w : real->windows) ++rep.real_windows[action_of(*real, w)];

  // Actions in vocabulary order.
  std::vector<std::string> actions;
  for (const std::string& a : vocabulary(o).action_names())
    if (rep.ours_windows.count(a) || rep.real_windows.count(a)) actions.push_back(a);
  for (const std::string& a : actions)
    if (rep.real_windows.count(a) && rep.ours_windows.count(a)) rep.classes.push_back(a);
  if (rep.classes.empty()) return fail("--real", "no action has both synthetic and real windows");

  for (const std::string& a : actions) {
    for (int i = 0; i < kStatCount; ++i) {
      std::vector<double> ov, rv;
      for (std::size_t w = 0; w < ours->windows.size(); ++w)
        if (action_of(*ours, ours->windows[w]) == a && std::isfinite(ours_stats[w][i]))
          ov.push_back(ours_stats[w][i]);
      for (std::size_t w = 0; w < real->windows.size(); ++w)
        if (action_of(*real, real->windows[w]) == a && std::isfinite(real_stats[w][i]))
          rv.push_back(real_stats[w][i]);
      StatComparison c;
      c.action = a;
      c.stat = std::string(kStats[i].name);
      c.ours_n = static_cast<int>(ov.size());
      c.real_n = static_cast<int>(rv.size());
      c.ours_median = percentile(ov, 0.5);
      c.ours_p10 = percentile(ov, 0.1);
      c.ours_p90 = percentile(ov, 0.9);
      c.real_median = percentile(rv, 0.5);
      c.real_p10 = percentile(rv, 0.1);
      c.real_p90 = percentile(rv, 0.9);
      c.flagged =
          !ov.empty() && !rv.empty() && (c.ours_median < c.real_p10 || c.ours_median > c.real_p90);
      rep.comparisons.push_back(c);
    }
  }

  // Classifier: trained on the synthetic windows of the classes, tested on the real windows.
  const int nf = realism_feature_count();
  auto class_of = [&](const std::string& a) {
    return static_cast<int>(std::find(rep.classes.begin(), rep.classes.end(), a) -
                            rep.classes.begin());
  };
  std::vector<int> train_rows;
  for (std::size_t w = 0; w < ours->windows.size(); ++w)
    if (class_of(action_of(*ours, ours->windows[w])) < static_cast<int>(rep.classes.size()))
      train_rows.push_back(static_cast<int>(w));
  const std::size_t nc = rep.classes.size();
  rep.confusion.assign(nc, std::vector<int>(nc, 0));
  try {
    cv::Mat samples(static_cast<int>(train_rows.size()), nf, CV_32F);
    cv::Mat responses(static_cast<int>(train_rows.size()), 1, CV_32S);
    for (std::size_t r = 0; r < train_rows.size(); ++r) {
      const std::vector<float>& f = ours_feats[static_cast<std::size_t>(train_rows[r])];
      std::copy(f.begin(), f.end(), samples.ptr<float>(static_cast<int>(r)));
      responses.at<int>(static_cast<int>(r)) =
          class_of(action_of(*ours, ours->windows[static_cast<std::size_t>(train_rows[r])]));
    }
    cv::Mat var_type(1, nf + 1, CV_8U, cv::Scalar(cv::ml::VAR_ORDERED));
    var_type.at<unsigned char>(nf) = cv::ml::VAR_CATEGORICAL;
    cv::Ptr<cv::ml::TrainData> data =
        cv::ml::TrainData::create(samples, cv::ml::ROW_SAMPLE, responses, cv::noArray(),
                                  cv::noArray(), cv::noArray(), var_type);
    cv::Ptr<cv::ml::RTrees> forest = cv::ml::RTrees::create();
    forest->setMaxDepth(kForestDepth);
    forest->setMinSampleCount(2);
    forest->setRegressionAccuracy(0);
    forest->setUseSurrogates(false);
    forest->setMaxCategories(16);
    forest->setCalculateVarImportance(true);
    forest->setActiveVarCount(0);
    forest->setTermCriteria(cv::TermCriteria(cv::TermCriteria::MAX_ITER, kForestTrees, 0.0));
    // Deterministic: the forest's bootstrap and feature draws come from OpenCV's global RNG,
    // seeded here; training and prediction run on this thread only.
    const int threads = cv::getNumThreads();
    cv::setNumThreads(1);
    cv::setRNGSeed(static_cast<int>(hash_mix({o.seed, 0x7265616cULL}) & 0x7fffffffULL));
    const bool trained = forest->train(data);
    int correct = 0, total = 0;
    if (trained) {
      for (std::size_t w = 0; w < real->windows.size(); ++w) {
        const int truth = class_of(action_of(*real, real->windows[w]));
        if (truth >= static_cast<int>(nc)) continue;
        cv::Mat row(1, nf, CV_32F, real_feats[w].data());
        const int pred = static_cast<int>(std::lround(forest->predict(row)));
        if (pred >= 0 && pred < static_cast<int>(nc)) ++rep.confusion[truth][pred];
        correct += pred == truth ? 1 : 0;
        ++total;
      }
    }
    cv::setNumThreads(threads);
    if (!trained) return fail("classifier", "cv::ml::RTrees did not train");
    const cv::Mat importance = forest->getVarImportance();
    if (importance.total() == static_cast<std::size_t>(nf)) {
      const std::vector<std::string> names = realism_feature_names();
      std::vector<std::pair<std::string, double>> all;
      for (int i = 0; i < nf; ++i)
        all.emplace_back(names[static_cast<std::size_t>(i)],
                         static_cast<double>(importance.at<float>(i)));
      std::stable_sort(all.begin(), all.end(),
                       [](const auto& a, const auto& b) { return a.second > b.second; });
      all.resize(std::min<std::size_t>(all.size(), kRealismTopFeatures));
      rep.top_features = std::move(all);
    }
    rep.accuracy = total > 0 ? double(correct) / total : 0.0;
  } catch (const cv::Exception& e) {
    return fail("classifier", std::string("OpenCV: ") + e.what());
  }
  double sum_recall = 0.0;
  for (std::size_t c = 0; c < nc; ++c) {
    int row = 0;
    for (int v : rep.confusion[c]) row += v;
    const double r = row > 0 ? double(rep.confusion[c][c]) / row : 0.0;
    rep.recall[rep.classes[c]] = r;
    sum_recall += r;
  }
  rep.macro_recall = sum_recall / static_cast<double>(nc);

  // Outputs, staged in a hidden folder of out_dir and moved in at the end (realism.json last).
  fs::create_directories(o.out_dir, ec);
  if (ec)
    return fail("--out", fmt::format("cannot create '{}': {}", o.out_dir.string(), ec.message()));
  static std::atomic<unsigned> counter{0};
  const fs::path stage = o.out_dir / fmt::format(".realism.tmp-{}-{}", ::getpid(), counter++);
  fs::create_directories(stage, ec);
  if (ec) return fail("--out", fmt::format("cannot create '{}': {}", stage.string(), ec.message()));
  auto abort_with = [&](const Error& e) -> Result<RealismReport> {
    std::error_code ignore;
    fs::remove_all(stage, ignore);
    return e;
  };
  std::vector<std::string> files;
  // Plots.
  if (o.plots) {
    for (int i = 0; i < kStatCount; ++i) {
      RangePlot p;
      p.title = fmt::format("{} ({}): ours vs real, p10–p90 bars, median line", kStats[i].name,
                            kStats[i].unit);
      p.y_label = fmt::format("{} ({})", kStats[i].name, kStats[i].unit);
      RangeSeries so{"ours (synthetic)", "{x4C72B0}", {}, {}, {}};
      RangeSeries sr{"real (capture)", "{xDD8452}", {}, {}, {}};
      for (const StatComparison& c : rep.comparisons) {
        if (c.stat != kStats[i].name) continue;
        p.categories.push_back(c.flagged ? c.action + " (!)" : c.action);
        so.lo.push_back(c.ours_p10);
        so.mid.push_back(c.ours_median);
        so.hi.push_back(c.ours_p90);
        sr.lo.push_back(c.real_p10);
        sr.mid.push_back(c.real_median);
        sr.hi.push_back(c.real_p90);
      }
      p.series = {so, sr};
      const std::string name = fmt::format("stat_{}.png", kStats[i].name);
      if (Status s = plot_ranges(p, stage / name); !s.ok()) return abort_with(s.error());
      files.push_back(name);
    }
    std::vector<int> flat;
    for (const auto& row : rep.confusion) flat.insert(flat.end(), row.begin(), row.end());
    if (Status s = plot_matrix(fmt::format("sim→real confusion (rows: real action, {} windows; "
                                           "macro recall {:.3f})",
                                           real->windows.size(), rep.macro_recall),
                               rep.classes, rep.classes, flat, stage / "confusion.png");
        !s.ok())
      return abort_with(s.error());
    files.push_back("confusion.png");
  }

  // realism.json
  json j;
  j["format"] = "actionfarm.realism";
  j["version"] = 1;
  j["options"] = {{"real", o.real_dir.string()},
                  {"spans", o.spans_file.string()},
                  {"dataset", o.dataset_dir.string()},
                  {"synthetic_source", o.dataset_dir.empty() ? "vocabulary" : "dataset"},
                  {"clips_per_action", o.clips_per_action},
                  {"seed", o.seed},
                  {"window_s", o.window_s},
                  {"window_frames", len},
                  {"stride_frames", std::max(1, len / 2)},
                  {"fps", kRealismFps}};
  json stats_def = json::array();
  for (const StatInfo& s : kStats)
    stats_def.push_back({{"name", s.name}, {"unit", s.unit}, {"definition", s.definition}});
  j["statistics"] = stats_def;
  j["windows"] = {{"ours", rep.ours_windows},
                  {"real", rep.real_windows},
                  {"ours_total", ours->windows.size()},
                  {"real_total", real->windows.size()}};
  json caps = json::array();
  for (const Capture& c : captures)
    caps.push_back({{"file", c.key},
                    {"action", c.action},
                    {"frames_30fps", c.frames},
                    {"windows", c.windows},
                    {"status", c.status}});
  j["captures"] = caps;
  json sk = json::array();
  for (const auto& [f, why] : rep.skipped) sk.push_back({{"file", f}, {"reason", why}});
  j["skipped"] = sk;
  json cmp = json::array();
  for (const StatComparison& c : rep.comparisons)
    cmp.push_back({{"action", c.action},
                   {"stat", c.stat},
                   {"ours_n", c.ours_n},
                   {"real_n", c.real_n},
                   {"ours_median", num(c.ours_median)},
                   {"ours_p10", num(c.ours_p10)},
                   {"ours_p90", num(c.ours_p90)},
                   {"real_median", num(c.real_median)},
                   {"real_p10", num(c.real_p10)},
                   {"real_p90", num(c.real_p90)},
                   {"flagged", c.flagged}});
  j["comparisons"] = cmp;
  j["classifier"] = {{"model", "cv::ml::RTrees"},
                     {"trees", kForestTrees},
                     {"max_depth", kForestDepth},
                     {"features", nf},
                     {"train_windows", train_rows.size()},
                     {"classes", rep.classes},
                     {"accuracy", rep.accuracy},
                     {"macro_recall", rep.macro_recall},
                     {"recall", rep.recall},
                     {"confusion", rep.confusion},
                     {"top_features", rep.top_features}};

  // realism.md
  std::string md;
  md += "# actionfarm realism report\n\n";
  md += fmt::format(
      "Synthetic: {} ({} windows); real: `{}` ({} windows){}; window {} s ({} "
      "frames at {} fps), stride {} frames.\n\n",
      o.dataset_dir.empty() ? fmt::format("built-in vocabulary, {} clips per action, seed {}",
                                          o.clips_per_action, o.seed)
                            : fmt::format("dataset `{}`", o.dataset_dir.string()),
      ours->windows.size(), o.real_dir.string(), real->windows.size(),
      o.spans_file.empty() ? "" : fmt::format(", spans `{}`", o.spans_file.string()), o.window_s,
      len, kRealismFps, std::max(1, len / 2));
  md += "## Sim→real classifier\n\n";
  md += fmt::format(
      "Random forest ({} trees, depth ≤ {}, {} features) trained on {} synthetic "
      "windows of the {} actions with real data, tested on the real windows.\n\n",
      kForestTrees, kForestDepth, nf, train_rows.size(), nc);
  md += fmt::format("**Macro recall {:.3f}** (chance {:.3f}), accuracy {:.3f}.\n\n",
                    rep.macro_recall, 1.0 / static_cast<double>(nc), rep.accuracy);
  md += "| real \\ predicted |";
  for (const std::string& c : rep.classes) md += " " + c + " |";
  md += " recall |\n|---|";
  for (std::size_t c = 0; c <= nc; ++c) md += "---|";
  md += "\n";
  for (std::size_t r = 0; r < nc; ++r) {
    md += "| " + rep.classes[r] + " |";
    for (std::size_t c = 0; c < nc; ++c) md += fmt::format(" {} |", rep.confusion[r][c]);
    md += fmt::format(" {:.3f} |\n", rep.recall[rep.classes[r]]);
  }
  if (!rep.top_features.empty()) {
    md +=
        "\nThe features the forest leans on most (variable importance, out-of-bag "
        "permutation):\n\n| feature | importance |\n|---|---|\n";
    for (const auto& [name, v] : rep.top_features) md += fmt::format("| {} | {:.4f} |\n", name, v);
  }
  md += "\n## Statistics per action (ours median vs real median [p10, p90]; ⚠ = ours outside)\n\n";
  for (const std::string& a : actions) {
    md += fmt::format("### {} (ours {} windows, real {} windows)\n\n", a, rep.ours_windows[a],
                      rep.real_windows[a]);
    md += "| statistic | unit | ours median [p10, p90] | real median [p10, p90] | |\n";
    md += "|---|---|---|---|---|\n";
    for (const StatComparison& c : rep.comparisons) {
      if (c.action != a) continue;
      const StatInfo* info = nullptr;
      for (const StatInfo& s : kStats)
        if (s.name == c.stat) info = &s;
      md += fmt::format("| {} | {} | {} [{}, {}] | {} [{}, {}] | {} |\n", c.stat, info->unit,
                        fmt_num(c.ours_median), fmt_num(c.ours_p10), fmt_num(c.ours_p90),
                        fmt_num(c.real_median), fmt_num(c.real_p10), fmt_num(c.real_p90),
                        c.flagged ? "⚠" : "");
    }
    md += "\n";
  }
  if (!rep.skipped.empty()) {
    md += "## Skipped\n\n";
    for (const auto& [f, why] : rep.skipped) md += fmt::format("- `{}`: {}\n", f, why);
    md += "\n";
  }
  md += "## Statistics\n\n";
  for (const StatInfo& s : kStats)
    md += fmt::format("- `{}` ({}): {}\n", s.name, s.unit, s.definition);

  if (Status s = write_file_atomic(stage / "realism.md", md); !s.ok()) return abort_with(s.error());
  files.push_back("realism.md");
  // windows.csv: one row per window, synthetic then real, the features in realism_feature_names()
  // order (the classifier's inputs).
  if (o.features) {
    auto field = [](const std::string& v) {
      if (v.find_first_of(",\"\n\r") == std::string::npos) return v;
      std::string q = "\"";
      for (char ch : v) q += ch == '"' ? std::string("\"\"") : std::string(1, ch);
      return q + "\"";
    };
    std::string csv = "side,action,source,begin_frame,end_frame";
    for (const std::string& n : realism_feature_names()) csv += "," + n;
    csv += "\n";
    auto rows = [&](const Side& side, const std::vector<std::vector<float>>& feats,
                    const char* tag) {
      for (std::size_t w = 0; w < side.windows.size(); ++w) {
        const Window& win = side.windows[w];
        const JointTrack& t = side.tracks[static_cast<std::size_t>(win.track)];
        csv += fmt::format("{},{},{},{},{}", tag, field(t.action), field(t.source), win.begin,
                           win.end);
        for (float v : feats[w]) csv += fmt::format(",{:.7g}", v);
        csv += "\n";
      }
    };
    rows(*ours, ours_feats, "sim");
    rows(*real, real_feats, "real");
    if (Status s = write_file_atomic(stage / "windows.csv", csv); !s.ok())
      return abort_with(s.error());
    files.push_back("windows.csv");
  } else {
    fs::remove(o.out_dir / "windows.csv", ec);  // a previous report's, not this one's
  }
  if (Status s = write_file_atomic(stage / "realism.json", j.dump(2) + "\n"); !s.ok())
    return abort_with(s.error());
  files.push_back("realism.json");
  // A previous report's realism.json goes first, so a half-moved report never looks complete.
  fs::remove(o.out_dir / "realism.json", ec);
  for (const std::string& f : files) {
    fs::rename(stage / f, o.out_dir / f, ec);
    if (ec)
      return abort_with(
          fail(o.out_dir.string(), fmt::format("cannot move {} into place: {}", f, ec.message())));
  }
  fs::remove_all(stage, ec);
  rep.written = files;
  return rep;
}

}  // namespace farm::pipeline
