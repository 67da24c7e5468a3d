#include <farm/sim/bvh.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <exception>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include <farm/base/check.h>
#include <farm/base/io.h>
#include <farm/base/math.h>
#include <farm/sim/action.h>
#include <farm/sim/skeleton.h>

#include "bvh_text.h"

namespace farm::sim {
namespace {

using namespace bvh_text_detail;

// Numbers are written in fixed notation (every BVH reader parses it; exponents are not universal)
// with trailing zeros trimmed. 10 decimals keep angles (deg) and positions (m) to 5e-11; the frame
// time gets 15 so that 1 / Frame Time gives the fps back to ~1e-13.
constexpr int kValueDecimals = 10;
constexpr int kFrameTimeDecimals = 15;
// 1 / Frame Time within this relative distance of an integer is that integer (30, not 30.0000003).
constexpr double kFpsSnap = 1e-9;
// A rotation channel that is not the axis of one of its joint's DOFs must be zero within this.
constexpr double kZeroChannelDeg = 1e-6;
// Offsets must be proportional to the reference skeleton within this fraction of the height.
constexpr double kOffsetTolerance = 1e-6;
// Length of the End Site written for a leaf joint that has none in end_sites() (× height).
constexpr double kDefaultEndSitePerHeight = 0.02;
// Longest token quoted in an error message.

// ---------------------------------------------------------------------------------------------
// The Euler order of every joint.

struct EulerOrder {
  std::array<Axis, 3> axes{};  // channel order; R = R(axes[0]) · R(axes[1]) · R(axes[2])
  std::array<int, 3> dof{};    // DOF index of each axis, -1 for an appended (always zero) axis
};

// The DOF axes in DOF order, then the missing axes in X, Y, Z order; ZXY for joints without DOFs.
EulerOrder euler_order(int joint) {
  const JointInfo& info = joints()[joint];
  EulerOrder o;
  if (info.dof_count == 0) {
    o.axes = {Axis::kZ, Axis::kX, Axis::kY};
    o.dof = {-1, -1, -1};
    return o;
  }
  int n = 0;
  std::array<bool, 3> used{};
  for (int k = 0; k < info.dof_count; ++k) {
    const int d = info.first_dof + k;
    o.axes[n] = dofs()[d].axis;
    o.dof[n] = d;
    used[static_cast<int>(dofs()[d].axis)] = true;
    ++n;
  }
  for (int a = 0; a < 3; ++a) {
    if (used[a]) continue;
    o.axes[n] = static_cast<Axis>(a);
    o.dof[n] = -1;
    ++n;
  }
  return o;
}

char axis_letter(Axis a) { return static_cast<char>('X' + static_cast<int>(a)); }

// Rotation by angle_rad about a principal axis (right-handed).
Mat3 axis_rotation(Axis a, double angle_rad) {
  const double c = std::cos(angle_rad);
  const double s = std::sin(angle_rad);
  Mat3 m(1.0);  // GLM is column-major: m[col][row]
  const int i = static_cast<int>(a);
  const int j = (i + 1) % 3;
  const int k = (i + 2) % 3;
  m[j][j] = c;
  m[k][j] = -s;
  m[j][k] = s;
  m[k][k] = c;
  return m;
}

// Angles (rad) with m = R(order[0], t0) · R(order[1], t1) · R(order[2], t2), order a permutation.
std::array<double, 3> decompose(const Mat3& m, const std::array<Axis, 3>& order) {
  const int i = static_cast<int>(order[0]);
  const int j = static_cast<int>(order[1]);
  const int k = static_cast<int>(order[2]);
  const double e = (j - i + 3) % 3 == 1 ? 1.0 : -1.0;  // +1 for the cyclic orders XYZ, YZX, ZXY
  auto at = [&](int row, int col) { return m[col][row]; };
  const double t1 = std::asin(std::clamp(e * at(i, k), -1.0, 1.0));
  const double t0 = std::atan2(-e * at(j, k), at(k, k));
  const double t2 = std::atan2(-e * at(i, j), at(i, i));
  return {t0, t1, t2};
}

// ---------------------------------------------------------------------------------------------
// Writing.

void append_number(std::string& out, double v, int decimals) {
  std::string s = fmt::format("{:.{}f}", v, decimals);
  if (s.find('.') != std::string::npos) {
    while (s.back() == '0') s.pop_back();
    if (s.back() == '.') s.pop_back();
  }
  if (s == "-0") s = "0";
  out += s;
}

void append_vec(std::string& out, const Vec3& v) {
  for (int c = 0; c < 3; ++c) {
    out += ' ';
    append_number(out, v[c], kValueDecimals);
  }
}

void indent(std::string& out, int depth) { out.append(static_cast<std::size_t>(2 * depth), ' '); }

const FootPoint* end_site_of(int joint) {
  for (const FootPoint& e : end_sites())
    if (e.joint == joint) return &e;
  return nullptr;
}

// Writes joint `j` and its subtree; appends the joints in file (depth-first) order to `order`.
void write_joint(std::string& out, int j, int depth, double height_m, std::vector<int>& order) {
  const JointInfo& info = joints()[j];
  order.push_back(j);
  indent(out, depth);
  out += info.parent < 0 ? "ROOT " : "JOINT ";
  out += info.name;
  out += '\n';
  indent(out, depth);
  out += "{\n";
  indent(out, depth + 1);
  out += "OFFSET";
  // The root's position channels are absolute (as Blender and most tools read them), so its
  // OFFSET is zero and no reader has to guess whether to add it.
  append_vec(out, info.parent < 0 ? Vec3(0.0) : info.offset_per_height * height_m);
  out += '\n';
  indent(out, depth + 1);
  if (info.parent < 0) {
    out += "CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n";
  } else {
    out += "CHANNELS 3";
    for (Axis a : euler_order(j).axes) {
      out += ' ';
      out += axis_letter(a);
      out += "rotation";
    }
    out += '\n';
  }
  bool leaf = true;
  for (int c = 0; c < kJointCount; ++c) {
    if (joints()[c].parent != j) continue;
    leaf = false;
    write_joint(out, c, depth + 1, height_m, order);
  }
  if (leaf) {
    const FootPoint* site = end_site_of(j);
    const Vec3 offset = site != nullptr ? site->offset_per_height * height_m
                                        : glm::normalize(info.offset_per_height) *
                                              kDefaultEndSitePerHeight * height_m;
    indent(out, depth + 1);
    out += "End Site\n";
    indent(out, depth + 1);
    out += "{\n";
    indent(out, depth + 2);
    out += "OFFSET";
    append_vec(out, offset);
    out += '\n';
    indent(out, depth + 1);
    out += "}\n";
  }
  indent(out, depth);
  out += "}\n";
}

// ---------------------------------------------------------------------------------------------
// Reading.

// What a CHANNELS entry refers to.
struct ChannelRef {
  bool position = false;
  Axis axis = Axis::kX;
};

struct JointRecord {
  bool seen = false;
  Token name;          // the name token (for messages)
  Vec3 offset{0.0};    // metres as read
  Token offset_token;  // the OFFSET keyword (for messages)
  bool has_offset = false;
  bool has_channels = false;
  int first_column = 0;  // index of the joint's first value on a frame line
  std::vector<ChannelRef> channels;
  std::vector<Token> channel_tokens;
  std::array<int, 3> position_slot{-1, -1, -1};  // value index of X/Y/Zposition, -1 if absent
  std::array<int, 3> rotation_slot{-1, -1, -1};  // value index of X/Y/Zrotation, -1 if absent
  bool same_order = true;  // the rotation channels are in the joint's Euler order
};

class Parser : TokenCursor {
 public:
  using TokenCursor::TokenCursor;

  Result<Clip> run() {
    if (Status s = expect("HIERARCHY", "at the start of a BVH file"); !s.ok()) return s.error();
    const Token* root = next();
    if (root == nullptr) return error_at_end("expected ROOT, found the end of the file");
    if (root->text != "ROOT")
      return error_at(*root, fmt::format("expected ROOT, found {}", quote(root->text)));
    if (Status s = parse_joint(-1, 0); !s.ok()) return s.error();
    if (Status s = check_all_joints(); !s.ok()) return s.error();

    Clip clip;
    if (Status s = parse_height(clip); !s.ok()) return s.error();
    if (Status s = parse_motion_header(clip); !s.ok()) return s.error();
    if (Status s = parse_frames(clip); !s.ok()) return s.error();
    clip.rates_deg_s.assign(clip.angles_deg.size(), 0.0);
    return clip;
  }

 private:
  // Parses the rest of a ROOT/JOINT block whose keyword was just read.
  Status parse_joint(int parent, int depth) {
    const Token* name = next();
    if (name == nullptr) return error_at_end("expected a joint name, found the end of the file");
    const int j = find_joint(name->text);
    if (j < 0 || joints()[j].parent != parent)
      return error_at(*name, fmt::format("unexpected joint {}{}, expected {}", quote(name->text),
                                         j < 0 ? " (not an actionfarm joint)" : " here",
                                         expected_children(parent)));
    JointRecord& rec = joints_[j];
    if (rec.seen)
      return error_at(*name, fmt::format("joint '{}' appears twice (first at line {})", name->text,
                                         rec.name.line));
    rec.seen = true;
    rec.name = *name;
    const std::string owner = fmt::format("joint '{}'", name->text);
    if (Status s = expect("{", fmt::format("after {}", owner)); !s.ok()) return s;

    for (;;) {
      const Token* t = next();
      if (t == nullptr)
        return error_at_end(
            fmt::format("the file ends inside {} (opened at line {})", owner, name->line));
      if (t->text == "}") break;
      if (t->text == "OFFSET") {
        if (rec.has_offset) return error_at(*t, fmt::format("second OFFSET in {}", owner));
        rec.has_offset = true;
        rec.offset_token = *t;
        if (Status s = offset(rec.offset, owner); !s.ok()) return s;
      } else if (t->text == "CHANNELS") {
        if (rec.has_channels) return error_at(*t, fmt::format("second CHANNELS in {}", owner));
        rec.has_channels = true;
        if (Status s = parse_channels(j, rec); !s.ok()) return s;
      } else if (t->text == "JOINT") {
        if (depth >= kJointCount) return error_at(*t, "joints nested too deeply");
        if (Status s = parse_joint(j, depth + 1); !s.ok()) return s;
      } else if (t->text == "End") {
        if (Status s = parse_end_site(owner); !s.ok()) return s;
      } else {
        return error_at(*t, fmt::format("expected OFFSET, CHANNELS, JOINT, End Site or '}}' in "
                                        "{}, found {}",
                                        owner, quote(t->text)));
      }
    }
    const Token& close = tokens_[pos_ - 1];
    if (!rec.has_offset) return error_at(close, fmt::format("{} has no OFFSET", owner));
    if (!rec.has_channels) return error_at(close, fmt::format("{} has no CHANNELS", owner));
    for (int c = 0; c < kJointCount; ++c) {
      if (joints()[c].parent == j && !joints_[c].seen)
        return error_at(
            close, fmt::format("{} closes without its child joint '{}'", owner, joints()[c].name));
    }
    return Ok{};
  }

  [[nodiscard]] std::string expected_children(int parent) const {
    if (parent < 0) return fmt::format("the root '{}'", joints()[0].name);
    std::string names;
    for (int c = 0; c < kJointCount; ++c) {
      if (joints()[c].parent != parent || joints_[c].seen) continue;
      if (!names.empty()) names += ", ";
      names += fmt::format("'{}'", joints()[c].name);
    }
    if (names.empty()) return fmt::format("no more children of '{}'", joints()[parent].name);
    return fmt::format("a child of '{}': {}", joints()[parent].name, names);
  }

  Status parse_channels(int j, JointRecord& rec) {
    const Token* count_token = next();
    if (count_token == nullptr)
      return error_at_end("expected the channel count after CHANNELS, found the end of the file");
    int count = 0;
    if (!parse_int(count_token->text, count) || count < 0 || count > 6)
      return error_at(*count_token,
                      fmt::format("expected the channel count (0 to 6) after CHANNELS of joint "
                                  "'{}', found {}",
                                  joints()[j].name, quote(count_token->text)));
    rec.first_column = value_count_;
    for (int c = 0; c < count; ++c) {
      const Token* t = next();
      if (t == nullptr)
        return error_at_end(
            fmt::format("expected {} channel names for joint '{}', found the end "
                        "of the file",
                        count, joints()[j].name));
      ChannelRef ref;
      bool known = false;
      for (int a = 0; a < 3 && !known; ++a) {
        const std::string letter(1, axis_letter(static_cast<Axis>(a)));
        if (iequals(t->text, letter + "position")) {
          ref = {true, static_cast<Axis>(a)};
          known = true;
        } else if (iequals(t->text, letter + "rotation")) {
          ref = {false, static_cast<Axis>(a)};
          known = true;
        }
      }
      if (!known)
        return error_at(*t, fmt::format("expected a channel name (Xposition … Zrotation) for "
                                        "joint '{}' ({} of {}), found {}",
                                        joints()[j].name, c + 1, count, quote(t->text)));
      std::array<int, 3>& slots = ref.position ? rec.position_slot : rec.rotation_slot;
      const int a = static_cast<int>(ref.axis);
      if (slots[a] >= 0)
        return error_at(
            *t, fmt::format("channel {} appears twice in joint '{}'", t->text, joints()[j].name));
      if (ref.position && joints()[j].parent >= 0)
        return error_at(*t, fmt::format("joint '{}' has a position channel; only the root '{}' "
                                        "may have one",
                                        joints()[j].name, joints()[0].name));
      slots[a] = value_count_++;
      rec.channels.push_back(ref);
      rec.channel_tokens.push_back(*t);
    }
    const Token& last = count == 0 ? *count_token : rec.channel_tokens.back();
    if (joints()[j].parent < 0) {
      for (int a = 0; a < 3; ++a)
        if (rec.position_slot[a] < 0)
          return error_at(last, fmt::format("the root '{}' has no {}position channel",
                                            joints()[j].name, axis_letter(static_cast<Axis>(a))));
      return Ok{};
    }
    const EulerOrder order = euler_order(j);
    for (int k = 0; k < 3; ++k) {
      const int d = order.dof[k];
      if (d >= 0 && rec.rotation_slot[static_cast<int>(order.axes[k])] < 0)
        return error_at(last,
                        fmt::format("joint '{}' has no {}rotation channel for its DOF '{}'",
                                    joints()[j].name, axis_letter(order.axes[k]), dofs()[d].name));
    }
    // Same order iff the rotation channels present appear in the relative order of the joint's
    // Euler order (an absent channel is the identity, so it does not matter where it would be).
    int k = 0;
    for (const ChannelRef& ref : rec.channels) {
      if (ref.position) continue;
      while (k < 3 && order.axes[k] != ref.axis) ++k;
      if (k == 3) {
        rec.same_order = false;
        break;
      }
    }
    return Ok{};
  }

  Status parse_end_site(const std::string& owner) {
    if (Status s = expect("Site", "after 'End'"); !s.ok()) return s;
    // Some writers put a name after "End Site"; ours do not, but it is harmless.
    const Token* t = peek();
    if (t != nullptr && t->text != "{") next();
    if (Status s = expect("{", fmt::format("after End Site of {}", owner)); !s.ok()) return s;
    if (Status s = expect("OFFSET", fmt::format("in End Site of {}", owner)); !s.ok()) return s;
    Vec3 site;
    if (Status s = offset(site, fmt::format("the End Site of {}", owner)); !s.ok()) return s;
    return expect("}", fmt::format("to close the End Site of {}", owner));
  }

  Status check_all_joints() {
    // Every joint's parent checked that its children are present; the root checked it is the
    // first, so all 15 are present here. Kept as a guard against a future table change.
    for (int j = 0; j < kJointCount; ++j)
      if (!joints_[j].seen)
        return error_at_end(fmt::format("joint '{}' is missing", joints()[j].name));
    return Ok{};
  }

  // Body height: the least-squares scale h of offset_j = h · offset_per_height_j over the 14
  // non-root joints; every offset must then match within kOffsetTolerance · h (the root's OFFSET
  // must be zero because its position channels are read as absolute).
  Status parse_height(Clip& clip) {
    const JointRecord& root = joints_[0];
    if (glm::length(root.offset) > 1e-9)
      return error_at(root.offset_token,
                      fmt::format("the root OFFSET must be 0 0 0 (its position channels are "
                                  "absolute), found {} {} {}",
                                  root.offset.x, root.offset.y, root.offset.z));
    double num = 0.0;
    double den = 0.0;
    for (int j = 1; j < kJointCount; ++j) {
      num += glm::dot(joints_[j].offset, joints()[j].offset_per_height);
      den += glm::dot(joints()[j].offset_per_height, joints()[j].offset_per_height);
    }
    const double h = num / den;
    if (!(h > 0.0) || !std::isfinite(h))
      return error_at(joints_[1].offset_token,
                      fmt::format("the joint offsets give a body height of {} m", h));
    // Report the joint that fits worst: the one that is off, not a neighbour the fit pulled along.
    int worst = 1;
    double worst_m = -1.0;
    for (int j = 1; j < kJointCount; ++j) {
      const double e = glm::length(joints_[j].offset - joints()[j].offset_per_height * h);
      if (e > worst_m) {
        worst_m = e;
        worst = j;
      }
    }
    if (worst_m > kOffsetTolerance * h) {
      const Vec3 expected = joints()[worst].offset_per_height * h;
      const Vec3& got = joints_[worst].offset;
      return error_at(joints_[worst].offset_token,
                      fmt::format("OFFSET {} {} {} of joint '{}' does not fit the actionfarm "
                                  "skeleton of height {:.9g} m (expected {:.9g} {:.9g} {:.9g})",
                                  got.x, got.y, got.z, joints()[worst].name, h, expected.x,
                                  expected.y, expected.z));
    }
    clip.height_m = h;
    return Ok{};
  }

  Status parse_motion_header(Clip& clip) {
    if (Status s = expect("MOTION", "after the hierarchy"); !s.ok()) return s;
    if (Status s = expect("Frames:", "after MOTION"); !s.ok()) return s;
    const Token* n = next();
    if (n == nullptr) return error_at_end("expected the frame count, found the end of the file");
    if (!parse_int(n->text, clip.frames) || clip.frames < 0)
      return error_at(*n, fmt::format("expected the frame count (an integer ≥ 0) after 'Frames:', "
                                      "found {}",
                                      quote(n->text)));
    frames_token_ = *n;
    if (Status s = expect("Frame", "after the frame count"); !s.ok()) return s;
    if (Status s = expect("Time:", "after 'Frame'"); !s.ok()) return s;
    double frame_time = 0.0;
    if (Status s = number("the frame time in seconds", frame_time); !s.ok()) return s;
    const Token& ft = tokens_[pos_ - 1];
    if (!(frame_time > 0.0))
      return error_at(ft, fmt::format("the frame time must be > 0 s, found {}", frame_time));
    if (!(frame_time >= 1.0 / kMaxFps))
      return error_at(ft, fmt::format("the frame time {} s is below 1/{} s (at most {} fps)",
                                      frame_time, kMaxFps, kMaxFps));
    double fps = 1.0 / frame_time;
    const double rounded = std::round(fps);
    if (rounded > 0.0 && std::abs(fps - rounded) <= kFpsSnap * rounded) fps = rounded;
    clip.fps = fps;
    // At most kMaxDurationS of motion (checked before any frame is read).
    if (clip.frames > max_frames(fps))
      return error_at(frames_token_,
                      fmt::format("Frames: {} is more than {} s at {} fps ({} frames)", clip.frames,
                                  kMaxDurationS, fps, max_frames(fps)));
    const Token* t = peek();
    if (t != nullptr && t->line == ft.line)
      return error_at(*t, fmt::format("unexpected {} after the frame time (frames start on the "
                                      "next line)",
                                      quote(t->text)));
    return Ok{};
  }

  Status parse_frames(Clip& clip) {
    // Reserve no more frames than the tokens left can fill (a hostile "Frames:" is not trusted).
    const std::size_t left = tokens_.size() - pos_;
    const std::size_t per_frame = static_cast<std::size_t>(std::max(value_count_, 1));
    const std::size_t frames =
        std::min(static_cast<std::size_t>(clip.frames), left / per_frame + 1);
    clip.angles_deg.reserve(frames * kDofCount);
    clip.root.reserve(frames);
    std::vector<double> values(static_cast<std::size_t>(value_count_));
    for (int k = 0; k < clip.frames; ++k) {
      const Token* first = peek();
      if (first == nullptr)
        return error_at_end(
            fmt::format("the file ends after {} of the {} frames announced at "
                        "line {}",
                        k, clip.frames, frames_token_.line));
      const int line = first->line;
      int n = 0;
      while (pos_ < tokens_.size() && tokens_[pos_].line == line) {
        const Token& t = tokens_[pos_];
        if (n == value_count_)
          return error_at(t, fmt::format("frame {} has more than the {} values of the hierarchy's "
                                         "channels, found {}",
                                         k, value_count_, quote(t.text)));
        if (!parse_double(t.text, values[static_cast<std::size_t>(n)]))
          return error_at(t, fmt::format("frame {}, value {} ({}): expected a finite number, "
                                         "found {}",
                                         k, n + 1, channel_label(n), quote(t.text)));
        ++n;
        ++pos_;
      }
      if (n < value_count_) {
        const Token& last = tokens_[pos_ - 1];
        Token after{{}, line, last.column + static_cast<int>(last.text.size())};
        return error_at(after, fmt::format("frame {} has {} values, expected {} (one per channel; "
                                           "missing {} onwards)",
                                           k, n, value_count_, channel_label(n)));
      }
      if (Status s = store_frame(clip, k, *first, values); !s.ok()) return s;
    }
    if (const Token* t = peek(); t != nullptr)
      return error_at(*t, fmt::format("unexpected {} after the last of the {} frames announced at "
                                      "line {}",
                                      quote(t->text), clip.frames, frames_token_.line));
    return Ok{};
  }

  // "l_knee Xrotation" for the value at index n of a frame line.
  [[nodiscard]] std::string channel_label(int n) const {
    for (int j = 0; j < kJointCount; ++j) {
      const JointRecord& rec = joints_[j];
      const int i = n - rec.first_column;
      if (i >= 0 && i < static_cast<int>(rec.channels.size()))
        return fmt::format("{} {}", joints()[j].name, rec.channel_tokens[i].text);
    }
    return "?";
  }

  // The token of value `slot` of the frame line just read (its values end at pos_).
  [[nodiscard]] const Token& value_token(int slot) const {
    return tokens_[pos_ - static_cast<std::size_t>(value_count_) + static_cast<std::size_t>(slot)];
  }

  Status store_frame(Clip& clip, int k, const Token& first, const std::vector<double>& values) {
    auto value = [&](int slot) { return slot < 0 ? 0.0 : values[static_cast<std::size_t>(slot)]; };
    const JointRecord& root = joints_[0];
    RootState r;
    for (int a = 0; a < 3; ++a) r.position_m[a] = value(root.position_slot[a]);
    // Our own files list the root's rotations as Y X Z, the pelvis order (heading, tilt,
    // obliquity); any other order can carry only the heading.
    const std::array<int, 3>& rs = root.rotation_slot;
    const bool pelvis_order =
        rs[0] >= 0 && rs[1] >= 0 && rs[2] >= 0 && rs[1] < rs[0] && rs[0] < rs[2];
    for (int a : {0, 2}) {
      const int slot = root.rotation_slot[a];
      if (!pelvis_order && std::abs(value(slot)) > kZeroChannelDeg)
        return error_at(
            value_token(slot),
            fmt::format("frame {}: root '{}' {}rotation = {} deg; with root rotations in an order "
                        "other than Y X Z only the heading (Yrotation) is supported, the others "
                        "must be 0",
                        k, joints()[0].name, axis_letter(static_cast<Axis>(a)), value(slot)));
    }
    r.yaw_deg = value(root.rotation_slot[1]);
    if (pelvis_order) {
      r.tilt_deg = value(rs[0]);
      r.obliquity_deg = value(rs[2]);
      const std::array<double, 2> pel{r.tilt_deg, r.obliquity_deg};
      for (int i = 0; i < 2; ++i)
        if (!(std::abs(pel[i]) <= kPelvisLimitsDeg[i] + 1e-9))
          return error_at(value_token(rs[i == 0 ? 0 : 2]),
                          fmt::format("frame {}: root '{}' {} = {} deg is outside the pelvis "
                                      "range ±{} deg",
                                      k, joints()[0].name,
                                      i == 0 ? "tilt (Xrotation)" : "obliquity (Zrotation)", pel[i],
                                      kPelvisLimitsDeg[i]));
    }
    clip.root.push_back(r);

    std::array<double, kDofCount> angles{};
    for (int j = 1; j < kJointCount; ++j) {
      const JointRecord& rec = joints_[j];
      const EulerOrder order = euler_order(j);
      // Values on the joint's Euler axes, in that order.
      std::array<double, 3> euler_deg{};
      int nonzero = 0;
      for (int a = 0; a < 3; ++a)
        if (std::abs(value(rec.rotation_slot[a])) > kZeroChannelDeg) ++nonzero;
      const bool direct = rec.same_order || nonzero <= 1;
      if (direct) {
        for (int i = 0; i < 3; ++i)
          euler_deg[i] = value(rec.rotation_slot[static_cast<int>(order.axes[i])]);
      } else {
        // Another order with several non-zero angles: the same rotation in the joint's order.
        Mat3 m(1.0);
        for (const ChannelRef& ref : rec.channels) {
          if (ref.position) continue;
          m = m * axis_rotation(ref.axis,
                                deg_to_rad(value(rec.rotation_slot[static_cast<int>(ref.axis)])));
        }
        const std::array<double, 3> t = decompose(m, order.axes);
        for (int i = 0; i < 3; ++i) euler_deg[i] = rad_to_deg(t[i]);
      }
      for (int i = 0; i < 3; ++i) {
        const int d = order.dof[i];
        if (d >= 0) {
          angles[d] = euler_deg[i] / dofs()[d].sign;
          continue;
        }
        if (std::abs(euler_deg[i]) <= kZeroChannelDeg) continue;
        const int slot = rec.rotation_slot[static_cast<int>(order.axes[i])];
        const Token at = direct && slot >= 0 ? value_token(slot) : first;
        std::string converted;
        if (!direct) {
          std::string names, values_deg, euler;
          for (std::size_t c = 0; c < rec.channels.size(); ++c) {
            if (rec.channels[c].position) continue;
            const char* sep = names.empty() ? "" : " ";
            names += fmt::format("{}{}", sep, rec.channel_tokens[c].text);
            values_deg += fmt::format("{}{}", sep, value(rec.first_column + static_cast<int>(c)));
          }
          for (Axis a : order.axes) euler += axis_letter(a);
          converted = fmt::format(" (its channels {} = {} converted to its Euler order {})", names,
                                  values_deg, euler);
        }
        return error_at(at, fmt::format("frame {}: joint '{}' {}rotation = {} deg{}, but that is "
                                        "not the axis of any of its DOFs (it must be 0 within {})",
                                        k, joints()[j].name, axis_letter(order.axes[i]),
                                        euler_deg[i], converted, kZeroChannelDeg));
      }
    }
    clip.angles_deg.insert(clip.angles_deg.end(), angles.begin(), angles.end());
    return Ok{};
  }

  std::array<JointRecord, kJointCount> joints_{};
  int value_count_ = 0;  // numbers per frame line
  Token frames_token_;
};

}  // namespace

std::string bvh_text(const Clip& clip) {
  FARM_CHECK(clip.frames >= 0 &&
                 clip.angles_deg.size() == static_cast<std::size_t>(clip.frames) * kDofCount &&
                 clip.root.size() == static_cast<std::size_t>(clip.frames),
             fmt::format("clip '{}': {} frames, {} angles, {} root states", clip.name, clip.frames,
                         clip.angles_deg.size(), clip.root.size()));
  std::string out = "HIERARCHY\n";
  std::vector<int> order;
  write_joint(out, 0, 0, clip.height_m, order);
  out += "MOTION\n";
  out += fmt::format("Frames: {}\n", clip.frames);
  out += "Frame Time: ";
  append_number(out, 1.0 / clip.fps, kFrameTimeDecimals);
  out += '\n';
  std::array<EulerOrder, kJointCount> euler;
  for (int j = 0; j < kJointCount; ++j) euler[j] = euler_order(j);
  for (int k = 0; k < clip.frames; ++k) {
    const RootState& r = clip.root[k];
    const std::span<const double, kDofCount> a = clip.angles(k);
    bool first = true;
    auto put = [&](double v) {
      if (!first) out += ' ';
      first = false;
      append_number(out, v, kValueDecimals);
    };
    for (int j : order) {
      if (joints()[j].parent < 0) {
        put(r.position_m.x);
        put(r.position_m.y);
        put(r.position_m.z);
        put(r.yaw_deg + r.rotation_deg);
        put(r.tilt_deg);
        put(r.obliquity_deg);
        continue;
      }
      for (int d : euler[j].dof) put(d < 0 ? 0.0 : dofs()[d].sign * a[d]);
    }
    out += '\n';
  }
  return out;
}

Status write_bvh(const Clip& clip, const std::filesystem::path& path) {
  const std::string where = path.string();
  if (clip.frames < 0 ||
      clip.angles_deg.size() != static_cast<std::size_t>(clip.frames) * kDofCount ||
      clip.root.size() != static_cast<std::size_t>(clip.frames))
    return fail(where,
                fmt::format("clip '{}' is inconsistent: {} frames, {} angles, {} root "
                            "states",
                            clip.name, clip.frames, clip.angles_deg.size(), clip.root.size()));
  if (!(clip.fps > 0.0) || !std::isfinite(clip.fps))
    return fail(where, fmt::format("clip '{}': fps = {} must be > 0", clip.name, clip.fps));
  if (!(clip.height_m > 0.0) || !std::isfinite(clip.height_m))
    return fail(where, fmt::format("clip '{}': height {} m must be > 0", clip.name, clip.height_m));
  for (std::size_t i = 0; i < clip.angles_deg.size(); ++i)
    if (!std::isfinite(clip.angles_deg[i]))
      return fail(where,
                  fmt::format("clip '{}': frame {} {} = {} is not finite", clip.name, i / kDofCount,
                              dofs()[i % kDofCount].name, clip.angles_deg[i]));
  for (int k = 0; k < clip.frames; ++k) {
    const RootState& r = clip.root[k];
    if (!std::isfinite(r.position_m.x) || !std::isfinite(r.position_m.y) ||
        !std::isfinite(r.position_m.z) || !std::isfinite(r.yaw_deg) || !std::isfinite(r.tilt_deg) ||
        !std::isfinite(r.obliquity_deg) || !std::isfinite(r.rotation_deg))
      return fail(where, fmt::format("clip '{}': frame {} root is not finite", clip.name, k));
  }
  return write_file_atomic(path, bvh_text(clip));
}

Result<Clip> parse_bvh(std::string_view text, std::string_view source) {
  try {
    return Parser(text, source).run();
  } catch (const std::exception& e) {
    // Only allocation can throw here; keep it from crossing the API.
    return fail(std::string(source), fmt::format("cannot parse BVH: {}", e.what()));
  }
}

Result<Clip> read_bvh(const std::filesystem::path& path) {
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  Result<Clip> clip = parse_bvh(*text, path.string());
  if (clip.ok()) clip->name = path.stem().string();
  return clip;
}

}  // namespace farm::sim
