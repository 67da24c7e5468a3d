// The general BVH reader (any hierarchy): farm/sim/mocap.h. parse_bvh() in bvh.cpp stays the
// strict reader of our own 15-joint files.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <exception>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include <farm/base/io.h>
#include <farm/sim/mocap.h>

#include "bvh_text.h"

namespace farm::sim {
namespace {

using namespace bvh_text_detail;

// 1 / Frame Time within this relative distance of an integer is that integer: cgspeed writes
// ".0083333" (120.0005 fps) and three.js ".00833333".
constexpr double kFpsSnap = 1e-4;
// Longest token quoted in an error message.
// Deepest hierarchy accepted (recursion guard).
constexpr int kMaxDepth = 256;
// T-pose detection (FirstFrame::kAuto): the first frame has at least this fraction of its
// rotation values at 0 (within kZeroDeg) and it is further from frame 1 than frame 1 is from
// frame 2 by kInsertedJumpRatio, with a jump of at least kInsertedJumpDeg.
constexpr double kZeroDeg = 1e-6;
constexpr double kZeroFraction = 0.6;
constexpr double kInsertedJumpRatio = 4.0;
constexpr double kInsertedJumpDeg = 10.0;

bool parse_channel(std::string_view s, BvhChannel& out) {
  static constexpr std::array<std::pair<std::string_view, BvhChannel>, 6> kNames{{
      {"Xposition", BvhChannel::kXposition},
      {"Yposition", BvhChannel::kYposition},
      {"Zposition", BvhChannel::kZposition},
      {"Xrotation", BvhChannel::kXrotation},
      {"Yrotation", BvhChannel::kYrotation},
      {"Zrotation", BvhChannel::kZrotation},
  }};
  for (const auto& [name, c] : kNames)
    if (iequals(s, name)) {
      out = c;
      return true;
    }
  return false;
}

bool is_rotation(BvhChannel c) { return c >= BvhChannel::kXrotation; }
int channel_axis(BvhChannel c) { return static_cast<int>(c) % 3; }

Mat3 axis_rotation_deg(int axis, double deg) {
  const double r = deg_to_rad(deg);
  return axis == 0 ? rotation_x(r) : axis == 1 ? rotation_y(r) : rotation_z(r);
}

class Reader : TokenCursor {
 public:
  Reader(std::string_view text, std::string_view source, const BvhReadOptions& options)
      : TokenCursor(text, source), options_(options) {}

  Result<BvhMotion> run() {
    BvhMotion m;
    m.source = std::string(source_);
    if (Status s = expect("HIERARCHY", "at the start of a BVH file"); !s.ok()) return s.error();
    const Token* root = next();
    if (root == nullptr) return error_at_end("expected ROOT, found the end of the file");
    if (root->text != "ROOT")
      return error_at(*root, fmt::format("expected ROOT, found {}", quote(root->text)));
    if (Status s = parse_joint(m, *root, -1, 0); !s.ok()) return s.error();
    const Token* motion = next();
    if (motion == nullptr) return error_at_end("the hierarchy ends but there is no MOTION section");
    if (motion->text != "MOTION")
      return error_at(*motion, fmt::format("expected MOTION after the hierarchy, found {}",
                                           quote(motion->text)));
    if (Status s = parse_motion(m, *motion); !s.ok()) return s.error();
    if (Status s = detect_scale(m); !s.ok()) return s.error();
    return m;
  }

 private:
  // A joint name: every token on the keyword's line (names with spaces exist in the wild).
  Status joint_name(const Token& keyword, std::string& out) {
    const Token* t = peek();
    if (t == nullptr || t->line != keyword.line || t->text == "{")
      return t == nullptr
                 ? error_at_end("expected a joint name, found the end of the file")
                 : error_at(*t, fmt::format("expected a joint name after {}", keyword.text));
    while (pos_ < tokens_.size() && tokens_[pos_].line == keyword.line &&
           tokens_[pos_].text != "{") {
      if (!out.empty()) out += ' ';
      out += tokens_[pos_].text;
      ++pos_;
    }
    return Ok{};
  }

  Status parse_joint(BvhMotion& m, const Token& keyword, int parent, int depth) {
    if (depth > kMaxDepth) return error_at(keyword, "joints nested too deeply");
    BvhJoint joint;
    joint.parent = parent;
    joint.line = keyword.line;
    if (Status s = joint_name(keyword, joint.name); !s.ok()) return s;
    for (const BvhJoint& j : m.joints)
      if (j.name == joint.name)
        return error_at(keyword, fmt::format("joint '{}' appears twice (first at line {})",
                                             joint.name, j.line));
    const std::string owner = fmt::format("joint '{}'", joint.name);
    if (Status s = expect("{", fmt::format("after {}", owner)); !s.ok()) return s;
    const int index = static_cast<int>(m.joints.size());
    m.joints.push_back(joint);
    bool has_offset = false, has_channels = false;
    for (;;) {
      const Token* t = next();
      if (t == nullptr)
        return error_at_end(
            fmt::format("the file ends inside {} (opened at line {})", owner, keyword.line));
      if (t->text == "}") break;
      if (t->text == "OFFSET") {
        if (has_offset) return error_at(*t, fmt::format("second OFFSET in {}", owner));
        has_offset = true;
        Vec3 o;
        if (Status s = offset(o, owner); !s.ok()) return s;
        m.joints[index].offset = o;
      } else if (t->text == "CHANNELS") {
        if (has_channels) return error_at(*t, fmt::format("second CHANNELS in {}", owner));
        has_channels = true;
        if (Status s = parse_channels(m, index, *t, owner); !s.ok()) return s;
      } else if (t->text == "JOINT") {
        if (Status s = parse_joint(m, *t, index, depth + 1); !s.ok()) return s;
      } else if (t->text == "End") {
        if (Status s = parse_end_site(m, index, *t, owner); !s.ok()) return s;
      } else {
        return error_at(*t, fmt::format("expected OFFSET, CHANNELS, JOINT, End Site or '}}' in "
                                        "{}, found {}",
                                        owner, quote(t->text)));
      }
    }
    const Token& close = tokens_[pos_ - 1];
    if (!has_offset) return error_at(close, fmt::format("{} has no OFFSET", owner));
    if (!has_channels) return error_at(close, fmt::format("{} has no CHANNELS", owner));
    return Ok{};
  }

  Status parse_channels(BvhMotion& m, int index, const Token& keyword, const std::string& owner) {
    const Token* count = next();
    if (count == nullptr)
      return error_at_end("expected the channel count after CHANNELS, found the end of the file");
    int n = 0;
    if (!parse_int(count->text, n) || n < 0 || n > 6)
      return error_at(*count, fmt::format("CHANNELS of {}: the count must be 0 to 6, found {}",
                                          owner, quote(count->text)));
    BvhJoint& j = m.joints[index];
    j.first_value = m.value_count;
    std::array<bool, 6> seen{};
    for (int i = 0; i < n; ++i) {
      const Token* t = peek();
      BvhChannel c{};
      if (t == nullptr || t->line != keyword.line || !parse_channel(t->text, c)) {
        const Token& at = t == nullptr ? end_ : *t;
        return error_at(at,
                        fmt::format("CHANNELS {} of {} names {} channel(s), expected {} "
                                    "(X/Y/Z position or rotation){}",
                                    n, owner, i, n,
                                    t == nullptr ? "" : fmt::format(", found {}", quote(t->text))));
      }
      ++pos_;
      if (seen[static_cast<int>(c)])
        return error_at(*t, fmt::format("CHANNELS of {} lists {} twice", owner, t->text));
      seen[static_cast<int>(c)] = true;
      j.channels.push_back(c);
    }
    if (const Token* t = peek(); t != nullptr && t->line == keyword.line) {
      BvhChannel c{};
      if (parse_channel(t->text, c))
        return error_at(*t, fmt::format("CHANNELS {} of {} is followed by more channel names than "
                                        "its count ({})",
                                        n, owner, quote(t->text)));
    }
    m.value_count += n;
    return Ok{};
  }

  Status parse_end_site(BvhMotion& m, int index, const Token& keyword, const std::string& owner) {
    if (Status s = expect("Site", "after 'End'"); !s.ok()) return s;
    // Some exporters name the End Site; skip the rest of the line.
    while (pos_ < tokens_.size() && tokens_[pos_].line == keyword.line && tokens_[pos_].text != "{")
      ++pos_;
    if (Status s = expect("{", fmt::format("after the End Site of {}", owner)); !s.ok()) return s;
    if (Status s = expect("OFFSET", fmt::format("in the End Site of {}", owner)); !s.ok()) return s;
    Vec3 o;
    if (Status s = offset(o, fmt::format("the End Site of {}", owner)); !s.ok()) return s;
    if (Status s = expect("}", fmt::format("to close the End Site of {}", owner)); !s.ok())
      return s;
    BvhJoint& j = m.joints[index];
    // A second End Site on one joint is legal but rare; the first gives the rest direction.
    if (!j.has_end_site) {
      j.has_end_site = true;
      j.end_site = o;
    }
    return Ok{};
  }

  Status parse_motion(BvhMotion& m, const Token& motion) {
    const Token* frames = next();
    if (frames == nullptr) return error_at_end("expected 'Frames:' after MOTION");
    if (frames->text != "Frames:")
      return error_at(*frames, fmt::format("expected 'Frames:' after MOTION (line {}), found {}",
                                           motion.line, quote(frames->text)));
    const Token* count = next();
    int n = 0;
    if (count == nullptr) return error_at_end("expected the frame count after 'Frames:'");
    if (!parse_int(count->text, n) || n < 1)
      return error_at(*count,
                      fmt::format("Frames: expected a count ≥ 1, found {}", quote(count->text)));
    if (Status s = expect("Frame", "(the 'Frame Time:' line)"); !s.ok()) return s;
    if (Status s = expect("Time:", "(the 'Frame Time:' line)"); !s.ok()) return s;
    const Token* dt_token = peek();
    double dt = 0;
    if (Status s = number("the frame time in seconds", dt); !s.ok()) return s;
    if (!(dt > 0))
      return error_at(*dt_token, fmt::format("Frame Time: {} s must be > 0", dt_token->text));
    if (!(dt >= 1.0 / kMaxFps))
      return error_at(*dt_token, fmt::format("Frame Time: {} s is below 1/{} s (at most {} fps)",
                                             dt_token->text, kMaxFps, kMaxFps));
    double fps = 1.0 / dt;
    if (std::abs(fps - std::round(fps)) <= kFpsSnap * fps) fps = std::round(fps);
    m.fps = fps;
    // At most kMaxDurationS of motion, checked before the frames are reserved and read.
    if (n > max_frames(fps))
      return error_at(*count, fmt::format("Frames: {} is more than {} s at {} fps ({} frames)", n,
                                          kMaxDurationS, fps, max_frames(fps)));

    const std::size_t per = static_cast<std::size_t>(m.value_count);
    std::vector<double> values;
    values.reserve(static_cast<std::size_t>(n) * per);
    for (int k = 0; k < n; ++k) {
      const Token* first = peek();
      if (first == nullptr)
        return error_at_end(
            fmt::format("the file is truncated: it ends after {} of the {} frames "
                        "announced at line {}",
                        k, n, count->line));
      const int line = first->line;
      int got = 0;
      while (pos_ < tokens_.size() && tokens_[pos_].line == line) {
        const Token& t = tokens_[pos_];
        if (got == m.value_count)
          return error_at(t, fmt::format("frame {} has more values than the {} channels of the "
                                         "hierarchy, found {}",
                                         k, m.value_count, quote(t.text)));
        double v = 0;
        if (!parse_double(t.text, v))
          return error_at(t, fmt::format("frame {}, value {} ({}): expected a finite number, "
                                         "found {}",
                                         k, got + 1, channel_label(m, got), quote(t.text)));
        values.push_back(v);
        ++got;
        ++pos_;
      }
      if (got < m.value_count) {
        const Token& last = tokens_[pos_ - 1];
        const Token after{{}, line, last.column + static_cast<int>(last.text.size())};
        const bool at_end = pos_ == tokens_.size();
        return error_at(after, fmt::format("frame {} has {} values, expected {} (one per channel; "
                                           "missing {} onwards){}",
                                           k, got, m.value_count, channel_label(m, got),
                                           at_end ? "; the file is truncated" : ""));
      }
    }
    if (const Token* t = peek(); t != nullptr)
      return error_at(*t, fmt::format("unexpected {} after the last of the {} frames announced at "
                                      "line {}",
                                      quote(t->text), n, count->line));
    m.frames = n;
    m.values = std::move(values);
    drop_inserted_first_frame(m);
    return Ok{};
  }

  // "LeftLeg Zrotation" for value index n of a frame line.
  static std::string channel_label(const BvhMotion& m, int n) {
    static constexpr std::array<std::string_view, 6> kNames{"Xposition", "Yposition", "Zposition",
                                                            "Xrotation", "Yrotation", "Zrotation"};
    for (const BvhJoint& j : m.joints) {
      const int i = n - j.first_value;
      if (i >= 0 && i < static_cast<int>(j.channels.size()))
        return fmt::format("{} {}", j.name, kNames[static_cast<int>(j.channels[i])]);
    }
    return "?";
  }

  void drop_inserted_first_frame(BvhMotion& m) const {
    bool skip = options_.first_frame == FirstFrame::kSkip;
    if (options_.first_frame == FirstFrame::kAuto && m.frames >= 3) {
      const std::size_t per = static_cast<std::size_t>(m.value_count);
      auto wrapped = [](double a) { return std::abs(std::remainder(a, 360.0)); };
      int rotations = 0, zeros = 0;
      double jump01 = 0, jump12 = 0;
      for (const BvhJoint& j : m.joints)
        for (std::size_t c = 0; c < j.channels.size(); ++c) {
          if (!is_rotation(j.channels[c])) continue;
          const std::size_t i = static_cast<std::size_t>(j.first_value) + c;
          ++rotations;
          if (std::abs(m.values[i]) <= kZeroDeg) ++zeros;
          jump01 = std::max(jump01, wrapped(m.values[per + i] - m.values[i]));
          jump12 = std::max(jump12, wrapped(m.values[2 * per + i] - m.values[per + i]));
        }
      skip = rotations > 0 && zeros >= kZeroFraction * rotations && jump01 >= kInsertedJumpDeg &&
             jump01 >= kInsertedJumpRatio * jump12;
    }
    if (!skip || m.frames < 2) return;
    m.values.erase(m.values.begin(), m.values.begin() + m.value_count);
    --m.frames;
    m.skipped_first_frame = true;
  }

  Status detect_scale(BvhMotion& m) {
    const std::vector<Vec3> rest = bvh_rest_positions(m);
    double lo = 0, hi = 0;
    bool first = true;
    auto take = [&](double y) {
      lo = first ? y : std::min(lo, y);
      hi = first ? y : std::max(hi, y);
      first = false;
    };
    for (std::size_t j = 0; j < m.joints.size(); ++j) {
      take(rest[j].y);
      if (m.joints[j].has_end_site) take(rest[j].y + m.joints[j].end_site.y);
    }
    m.rest_height_units = hi - lo;
    if (options_.scale_m > 0) {
      m.scale_m = options_.scale_m;
      m.unit = "given";
      return Ok{};
    }
    // Rest heights of adult humans (1.0–2.5 m) in each unit; the CMU ASF unit is
    // 1/0.45 inch = 0.05644 m (CMU mocap FAQ), and its rest skeletons are 15–45 units tall.
    struct Unit {
      double lo, hi, scale_m;
      const char* name;
    };
    static constexpr std::array<Unit, 5> kUnits{{{1.0, 2.5, 1.0, "metres"},
                                                 {15.0, 45.0, 2.54 / 100.0 / 0.45, "CMU units"},
                                                 {45.0, 100.0, 0.0254, "inches"},
                                                 {100.0, 250.0, 0.01, "centimetres"},
                                                 {1000.0, 2500.0, 0.001, "millimetres"}}};
    for (const Unit& u : kUnits)
      if (m.rest_height_units >= u.lo && m.rest_height_units <= u.hi) {
        m.scale_m = u.scale_m;
        m.unit = u.name;
        return Ok{};
      }
    return fail(std::string(source_),
                fmt::format("cannot tell the length unit from the rest height {:.4g} units (metres "
                            "1–2.5, CMU units 15–45, inches 45–100, cm 100–250, mm 1000–2500); "
                            "give the scale (metres per unit) explicitly",
                            m.rest_height_units));
  }

  BvhReadOptions options_;
};

}  // namespace

int BvhMotion::find(std::string_view name) const {
  for (std::size_t j = 0; j < joints.size(); ++j)
    if (joints[j].name == name) return static_cast<int>(j);
  return -1;
}

std::span<const double> BvhMotion::frame(int k) const {
  return {values.data() + static_cast<std::size_t>(k) * static_cast<std::size_t>(value_count),
          static_cast<std::size_t>(value_count)};
}

Result<BvhMotion> parse_bvh_motion(std::string_view text, std::string_view source,
                                   const BvhReadOptions& options) {
  if (options.scale_m < 0 || !std::isfinite(options.scale_m))
    return fail(std::string(source), fmt::format("scale {} m per unit must be > 0 (or 0 to "
                                                 "detect it)",
                                                 options.scale_m));
  try {
    return Reader(text, source, options).run();
  } catch (const std::exception& e) {
    // Only allocation can throw here; keep it from crossing the API.
    return fail(std::string(source), fmt::format("cannot parse BVH: {}", e.what()));
  }
}

Result<BvhMotion> read_bvh_motion(const std::filesystem::path& path,
                                  const BvhReadOptions& options) {
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  return parse_bvh_motion(*text, path.string(), options);
}

std::vector<Vec3> bvh_rest_positions(const BvhMotion& motion) {
  std::vector<Vec3> p(motion.joints.size());
  for (std::size_t j = 0; j < motion.joints.size(); ++j) {
    const BvhJoint& joint = motion.joints[j];
    p[j] =
        (joint.parent < 0 ? Vec3(0.0) : p[static_cast<std::size_t>(joint.parent)]) + joint.offset;
  }
  return p;
}

void bvh_pose(const BvhMotion& motion, int frame, std::span<Mat3> out_world_from_joint,
              std::span<Vec3> out_position) {
  const std::span<const double> v = motion.frame(frame);
  for (std::size_t j = 0; j < motion.joints.size(); ++j) {
    const BvhJoint& joint = motion.joints[j];
    Mat3 local(1.0);
    Vec3 translation = joint.offset;
    for (std::size_t c = 0; c < joint.channels.size(); ++c) {
      const double value = v[static_cast<std::size_t>(joint.first_value) + c];
      const BvhChannel ch = joint.channels[c];
      if (is_rotation(ch))
        local = local * axis_rotation_deg(channel_axis(ch), value);
      else
        translation[channel_axis(ch)] += value;
    }
    // ASF bones turn about their own axes; BVH joints skip this (identity) to stay bit-identical.
    if (joint.axis != Mat3(1.0)) local = joint.axis * local * glm::transpose(joint.axis);
    if (joint.parent < 0) {
      out_world_from_joint[j] = local;
      out_position[j] = translation;
    } else {
      const std::size_t p = static_cast<std::size_t>(joint.parent);
      out_world_from_joint[j] = out_world_from_joint[p] * local;
      out_position[j] = out_position[p] + out_world_from_joint[p] * translation;
    }
  }
}

Result<BvhMotion> cut_capture(const BvhMotion& motion, double begin_s, double end_s) {
  const std::string ctx = fmt::format("{}: span {}:{}", motion.source, begin_s, end_s);
  const double last_s = (motion.frames - 1) / motion.fps;
  if (!(begin_s >= 0) || !std::isfinite(begin_s) || !std::isfinite(end_s))
    return fail(ctx, "the span must be BEGIN:END seconds with BEGIN ≥ 0");
  if (!(end_s > begin_s)) return fail(ctx, "END must be after BEGIN");
  if (end_s > last_s + 0.5 / motion.fps)
    return fail(ctx, fmt::format("END is beyond the capture's last frame at {:.3f} s", last_s));
  const int first = static_cast<int>(std::ceil(begin_s * motion.fps - 1e-6));
  const int last =
      std::min(motion.frames - 1, static_cast<int>(std::floor(end_s * motion.fps + 1e-6)));
  if (last - first + 1 < 2)
    return fail(ctx,
                fmt::format("{} frame(s) in the span; need ≥ 2", std::max(0, last - first + 1)));
  // Every field of the capture but its frames (copying the values and replacing them costs a copy
  // of the file's numbers, small beside parsing them, and keeps a new field from being dropped).
  BvhMotion out = motion;
  out.frames = last - first + 1;
  const auto vc = static_cast<std::size_t>(motion.value_count);
  out.values.assign(motion.values.begin() + static_cast<std::ptrdiff_t>(first * vc),
                    motion.values.begin() + static_cast<std::ptrdiff_t>((last + 1) * vc));
  return out;
}

}  // namespace farm::sim
