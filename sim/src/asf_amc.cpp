// The ASF/AMC (Acclaim) reader and read_capture() (farm/sim/mocap.h; conventions in sim/README.md,
// "ASF/AMC"). The skeleton becomes BvhJoints placed at bone starts with the bone's `axis` as the
// joint's axis, so bvh_pose() gives Acclaim's forward kinematics.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <exception>
#include <filesystem>
#include <string>
#include <string_view>
#include <system_error>
#include <unordered_map>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include <farm/base/io.h>
#include <farm/sim/mocap.h>

#include "bvh_text.h"

namespace farm::sim {
namespace {

namespace fs = std::filesystem;
using bvh_text_detail::iequals;
using bvh_text_detail::parse_double;
using bvh_text_detail::parse_int;
using bvh_text_detail::quote;

constexpr double kInchM = 0.0254;

// One non-empty line split on whitespace; a token starting with '#' comments out the rest.
struct Line {
  int number = 0;
  std::vector<std::string_view> tokens;
};

// Lines of a text ending in LF, CRLF, a lone CR or any mix.
class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}

  // The next line with at least one token; false at the end.
  bool next(Line& out) {
    while (pos_ < text_.size()) {
      ++line_;
      std::size_t end = pos_;
      while (end < text_.size() && text_[end] != '\n' && text_[end] != '\r') ++end;
      const std::string_view body = text_.substr(pos_, end - pos_);
      pos_ = end;
      if (pos_ < text_.size()) {
        const bool crlf = text_[pos_] == '\r' && pos_ + 1 < text_.size() && text_[pos_ + 1] == '\n';
        pos_ += crlf ? 2 : 1;
      }
      out.number = line_;
      out.tokens.clear();
      std::size_t i = 0;
      while (i < body.size()) {
        if (body[i] == ' ' || body[i] == '\t' || body[i] == '\f' || body[i] == '\v') {
          ++i;
          continue;
        }
        if (body[i] == '#') break;
        const std::size_t b = i;
        while (i < body.size() && body[i] != ' ' && body[i] != '\t' && body[i] != '\f' &&
               body[i] != '\v')
          ++i;
        out.tokens.push_back(body.substr(b, i - b));
      }
      if (!out.tokens.empty()) return true;
    }
    return false;
  }

  [[nodiscard]] int line() const { return line_; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  int line_ = 0;
};

Mat3 axis_rotation(int axis, double rad) {
  return axis == 0 ? rotation_x(rad) : axis == 1 ? rotation_y(rad) : rotation_z(rad);
}

// "XYZ" → {0, 1, 2}; false unless a permutation of X, Y, Z (any case).
bool parse_order(std::string_view s, std::array<int, 3>& out) {
  if (s.size() != 3) return false;
  std::array<bool, 3> seen{};
  for (int i = 0; i < 3; ++i) {
    const char c = static_cast<char>(s[static_cast<std::size_t>(i)] & ~0x20);
    if (c < 'X' || c > 'Z' || seen[c - 'X']) return false;
    seen[c - 'X'] = true;
    out[i] = c - 'X';
  }
  return true;
}

// Rotation by angles (x, y, z) about the fixed axes applied in `order`: XYZ gives Rz·Ry·Rx.
Mat3 fixed_axes(const Vec3& rad, const std::array<int, 3>& order) {
  Mat3 m(1.0);
  for (int a : order) m = axis_rotation(a, rad[a]) * m;
  return m;
}

BvhChannel rotation_channel(int axis) {
  return static_cast<BvhChannel>(static_cast<int>(BvhChannel::kXrotation) + axis);
}
BvhChannel position_channel(int axis) {
  return static_cast<BvhChannel>(static_cast<int>(BvhChannel::kXposition) + axis);
}

// One AMC value of a bone: the channel it drives.
struct Dof {
  bool rotation = true;
  int axis = 0;
};

struct Bone {
  std::string name;
  int line = 0;  // of `begin`
  Vec3 direction{0.0};
  double length = 0;
  Vec3 axis_angles{0.0};
  std::array<int, 3> axis_order{0, 1, 2};
  std::vector<Dof> dofs;
  bool has_name = false, has_direction = false, has_length = false, has_axis = false;
  int parent = -2;  // -1: the root; -2: not (yet) in the hierarchy
  std::vector<int> children;
};

// Where each AMC value of a joint goes on the BvhMotion frame.
struct Target {
  int joint = -1;
  std::vector<int> slot;      // AMC value i → index in the frame
  std::vector<bool> angular;  // AMC value i is an angle (converted to degrees)
};

class Parser {
 public:
  Parser(std::string_view asf_source, std::string_view amc_source, const AsfReadOptions& options)
      : asf_(asf_source), amc_(amc_source), options_(options) {}

  Result<BvhMotion> run(std::string_view asf_text, std::string_view amc_text) {
    if (Status s = parse_asf(asf_text); !s.ok()) return s.error();
    BvhMotion m;
    m.source = std::string(amc_);
    m.format = "ASF/AMC";
    if (Status s = build_joints(m); !s.ok()) return s.error();
    if (Status s = parse_amc(amc_text, m); !s.ok()) return s.error();
    m.fps = options_.fps;
    if (options_.scale_m > 0) {
      m.scale_m = options_.scale_m;
      m.unit = "given";
    } else {
      m.scale_m = kInchM / length_unit_;
      m.unit = fmt::format("ASF :units length {:g} (1/{:g} inch)", length_unit_, length_unit_);
    }
    const std::vector<Vec3> rest = bvh_rest_positions(m);
    double lo = rest[0].y, hi = rest[0].y;
    for (std::size_t j = 0; j < m.joints.size(); ++j) {
      lo = std::min(lo, rest[j].y);
      hi = std::max(hi, rest[j].y);
      if (m.joints[j].has_end_site) {
        lo = std::min(lo, rest[j].y + m.joints[j].end_site.y);
        hi = std::max(hi, rest[j].y + m.joints[j].end_site.y);
      }
    }
    m.rest_height_units = hi - lo;
    return m;
  }

 private:
  [[nodiscard]] Error asf_error(int line, std::string message) const {
    return fail(fmt::format("{}:{}", asf_, line), std::move(message));
  }
  [[nodiscard]] Error amc_error(int line, std::string message) const {
    return fail(fmt::format("{}:{}", amc_, line), std::move(message));
  }

  // `count` numbers after the keyword (tokens[1…]); `what` names them in messages.
  Status numbers(const Line& l, int count, std::string_view what, double* out,
                 bool extra_allowed = false) {
    const int have = static_cast<int>(l.tokens.size()) - 1;
    if (have < count || (!extra_allowed && have > count))
      return asf_error(l.number, fmt::format("{} expects {} number(s), found {}", what, count,
                                             have < count ? fmt::format("{}", have)
                                                          : quote(l.tokens[count + 1])));
    for (int i = 0; i < count; ++i)
      if (!parse_double(l.tokens[static_cast<std::size_t>(i) + 1], out[i]))
        return asf_error(l.number, fmt::format("{}: expected a finite number, found {}", what,
                                               quote(l.tokens[static_cast<std::size_t>(i) + 1])));
    return Ok{};
  }

  [[nodiscard]] double angle_rad(double v) const { return asf_degrees_ ? deg_to_rad(v) : v; }

  Status parse_asf(std::string_view text) {
    if (text.size() > kAsfMaxBytes)
      return fail(std::string(asf_),
                  fmt::format("{} bytes is more than the {}-byte limit of an ASF "
                              "file",
                              text.size(), kAsfMaxBytes));
    LineReader lines(text);
    Line l;
    std::string_view section;
    Bone* bone = nullptr;
    bool in_hierarchy = false, hierarchy_done = false, seen_bonedata = false, in_limits = false;
    while (lines.next(l)) {
      const std::string_view key = l.tokens[0];
      if (key.starts_with(':')) {
        if (bone != nullptr)
          return asf_error(l.number, fmt::format("{} inside the bone '{}' opened at line {} (no "
                                                 "'end')",
                                                 key, bone->name, bone->line));
        if (in_hierarchy)
          return asf_error(l.number, fmt::format("{} inside :hierarchy (no 'end')", key));
        static constexpr std::array<std::string_view, 9> kSections{
            ":version",  ":name",      ":units", ":documentation", ":root",
            ":bonedata", ":hierarchy", ":skin",  ":comment"};
        if (std::find(kSections.begin(), kSections.end(), key) == kSections.end())
          return asf_error(l.number, fmt::format("unknown section {} (:version, :name, :units, "
                                                 ":documentation, :root, :bonedata, :hierarchy)",
                                                 quote(key)));
        section = key;
        if (section == ":bonedata") seen_bonedata = true;
        if (section == ":root") seen_root_ = true;
        if (section == ":hierarchy") {
          if (hierarchy_done) return asf_error(l.number, "a second :hierarchy");
          hierarchy_done = true;
        }
        continue;
      }
      if (section.empty())
        return asf_error(
            l.number,
            fmt::format("expected a section such as :units or :root, found {}", quote(key)));
      if (section == ":units") {
        if (key == "mass") {
          double v = 0;
          if (Status s = numbers(l, 1, "units mass", &v); !s.ok()) return s;
        } else if (key == "length") {
          double v = 0;
          if (Status s = numbers(l, 1, "units length", &v); !s.ok()) return s;
          if (!(v > 0))
            return asf_error(l.number, fmt::format("units length {} must be > 0 (1/length inch "
                                                   "per unit)",
                                                   l.tokens[1]));
          length_unit_ = v;
        } else if (key == "angle") {
          if (l.tokens.size() != 2 ||
              (!iequals(l.tokens[1], "deg") && !iequals(l.tokens[1], "rad")))
            return asf_error(l.number,
                             fmt::format("units angle: expected deg or rad, found {}",
                                         l.tokens.size() > 1 ? quote(l.tokens[1]) : "nothing"));
          asf_degrees_ = iequals(l.tokens[1], "deg");
        } else {
          return asf_error(
              l.number, fmt::format("unknown :units entry {} (mass, length, angle)", quote(key)));
        }
      } else if (section == ":root") {
        if (Status s = parse_root_line(l); !s.ok()) return s;
      } else if (section == ":bonedata") {
        if (key == "begin") {
          if (bone != nullptr)
            return asf_error(l.number,
                             fmt::format("'begin' inside the bone opened at line {}", bone->line));
          if (static_cast<int>(bones_.size()) >= kAsfMaxBones)
            return asf_error(l.number,
                             fmt::format("more than {} bones (the reader's limit)", kAsfMaxBones));
          bones_.emplace_back();
          bone = &bones_.back();
          bone->line = l.number;
          in_limits = false;
        } else if (bone == nullptr) {
          return asf_error(l.number,
                           fmt::format("expected 'begin' of a bone, found {}", quote(key)));
        } else if (key == "end") {
          if (Status s = finish_bone(*bone, l.number); !s.ok()) return s;
          bone = nullptr;
        } else if (in_limits && key.starts_with('(')) {
          continue;  // a further limits line; limits are not used
        } else {
          in_limits = false;
          if (Status s = parse_bone_line(*bone, l, in_limits); !s.ok()) return s;
        }
      } else if (section == ":hierarchy") {
        if (key == "begin" && !in_hierarchy) {
          in_hierarchy = true;
        } else if (!in_hierarchy) {
          return asf_error(l.number,
                           fmt::format("expected 'begin' after :hierarchy, found {}", quote(key)));
        } else if (key == "end") {
          in_hierarchy = false;
        } else {
          if (Status s = parse_hierarchy_line(l); !s.ok()) return s;
        }
      }
      // :version, :name, :documentation, :skin and :comment lines are free text.
    }
    const int last = lines.line();
    if (bone != nullptr)
      return asf_error(last, fmt::format("the file ends inside the bone opened at line {} (no "
                                         "'end')",
                                         bone->line));
    if (in_hierarchy) return asf_error(last, "the file ends inside :hierarchy (no 'end')");
    if (!seen_root_) return asf_error(last, "no :root section");
    if (!seen_bonedata) return asf_error(last, "no :bonedata section");
    if (!hierarchy_done) return asf_error(last, "no :hierarchy section");
    for (const Bone& b : bones_)
      if (b.parent == -2)
        return asf_error(b.line, fmt::format("bone '{}' is not in the :hierarchy", b.name));
    return Ok{};
  }

  Status parse_root_line(const Line& l) {
    const std::string_view key = l.tokens[0];
    if (key == "order") {
      root_dofs_.clear();
      std::array<bool, 6> seen{};
      for (std::size_t i = 1; i < l.tokens.size(); ++i) {
        const std::string_view t = l.tokens[i];
        const bool ok = t.size() == 2 &&
                        (t[0] == 'T' || t[0] == 't' || t[0] == 'R' || t[0] == 'r') &&
                        ((t[1] & ~0x20) >= 'X' && (t[1] & ~0x20) <= 'Z');
        if (!ok)
          return asf_error(
              l.number, fmt::format("root order: expected TX TY TZ RX RY RZ, found {}", quote(t)));
        const Dof d{t[0] == 'R' || t[0] == 'r', (t[1] & ~0x20) - 'X'};
        const int k = (d.rotation ? 3 : 0) + d.axis;
        if (seen[k]) return asf_error(l.number, fmt::format("root order lists {} twice", t));
        seen[k] = true;
        root_dofs_.push_back(d);
      }
    } else if (key == "axis") {
      if (l.tokens.size() != 2 || !parse_order(l.tokens[1], root_axis_order_))
        return asf_error(l.number,
                         fmt::format("root axis: expected an order such as XYZ, found {}",
                                     l.tokens.size() > 1 ? quote(l.tokens[1]) : "nothing"));
    } else if (key == "position") {
      double v[3];
      if (Status s = numbers(l, 3, "root position", v); !s.ok()) return s;
      root_position_ = Vec3(v[0], v[1], v[2]);
    } else if (key == "orientation") {
      double v[3];
      if (Status s = numbers(l, 3, "root orientation", v); !s.ok()) return s;
      root_orientation_ = Vec3(v[0], v[1], v[2]);
    } else {
      return asf_error(l.number, fmt::format("unknown :root entry {} (order, axis, position, "
                                             "orientation)",
                                             quote(key)));
    }
    return Ok{};
  }

  Status parse_bone_line(Bone& b, const Line& l, bool& in_limits) {
    const std::string_view key = l.tokens[0];
    const std::string owner = b.has_name ? fmt::format("bone '{}'", b.name) : "bone";
    if (key == "id") {
      int id = 0;
      if (l.tokens.size() != 2 || !parse_int(l.tokens[1], id))
        return asf_error(l.number,
                         fmt::format("{} id: expected an integer, found {}", owner,
                                     l.tokens.size() > 1 ? quote(l.tokens[1]) : "nothing"));
    } else if (key == "name") {
      if (l.tokens.size() != 2)
        return asf_error(l.number, fmt::format("bone name: expected one word, found {} words",
                                               l.tokens.size() - 1));
      const std::string_view n = l.tokens[1];
      if (n == "root") return asf_error(l.number, "bone name 'root' is reserved for the root");
      for (const Bone& other : bones_)
        if (&other != &b && other.has_name && other.name == n)
          return asf_error(l.number, fmt::format("bone name {} is used twice (first at line {})",
                                                 quote(n), other.line));
      b.name = std::string(n);
      b.has_name = true;
    } else if (key == "direction") {
      double v[3];
      if (Status s = numbers(l, 3, owner + " direction", v); !s.ok()) return s;
      const Vec3 d(v[0], v[1], v[2]);
      if (!(glm::length(d) > 0))
        return asf_error(l.number, fmt::format("{} direction is (0, 0, 0)", owner));
      b.direction = glm::normalize(d);
      b.has_direction = true;
    } else if (key == "length") {
      double v = 0;
      if (Status s = numbers(l, 1, owner + " length", &v); !s.ok()) return s;
      if (v < 0) return asf_error(l.number, fmt::format("{} length {} is negative", owner, v));
      b.length = v;
      b.has_length = true;
    } else if (key == "axis") {
      double v[3];
      if (Status s = numbers(l, 3, owner + " axis", v, true); !s.ok()) return s;
      if (l.tokens.size() != 5 || !parse_order(l.tokens[4], b.axis_order))
        return asf_error(
            l.number, fmt::format("{} axis: expected 3 angles and an order such as XYZ, found {}",
                                  owner, l.tokens.size() > 4 ? quote(l.tokens[4]) : "no order"));
      b.axis_angles = Vec3(v[0], v[1], v[2]);
      b.has_axis = true;
    } else if (key == "dof") {
      b.dofs.clear();
      std::array<bool, 3> seen{};
      for (std::size_t i = 1; i < l.tokens.size(); ++i) {
        const std::string_view t = l.tokens[i];
        if (iequals(t, "tx") || iequals(t, "ty") || iequals(t, "tz") || iequals(t, "l"))
          return asf_error(l.number,
                           fmt::format("{} dof {}: bone translations and stretches are not "
                                       "supported (only rx, ry, rz)",
                                       owner, quote(t)));
        if (!(iequals(t, "rx") || iequals(t, "ry") || iequals(t, "rz")))
          return asf_error(l.number,
                           fmt::format("{} dof: expected rx, ry or rz, found {}", owner, quote(t)));
        const int axis = (t[1] & ~0x20) - 'X';
        if (seen[axis]) return asf_error(l.number, fmt::format("{} dof lists {} twice", owner, t));
        seen[axis] = true;
        b.dofs.push_back(Dof{true, axis});
      }
    } else if (key == "limits") {
      in_limits = true;  // parsed for shape only: limits are not used
    } else if (key == "bodymass" || key == "cofmass") {
      // Dynamics properties, not used.
    } else {
      return asf_error(l.number, fmt::format("unknown {} entry {} (id, name, direction, length, "
                                             "axis, dof, limits)",
                                             owner, quote(key)));
    }
    return Ok{};
  }

  Status finish_bone(Bone& b, int end_line) {
    const auto missing = [&](std::string_view what) {
      return asf_error(end_line,
                       fmt::format("the bone opened at line {}{} has no {}", b.line,
                                   b.has_name ? fmt::format(" ('{}')", b.name) : "", what));
    };
    if (!b.has_name) return missing("name");
    if (!b.has_direction) return missing("direction");
    if (!b.has_length) return missing("length");
    if (!b.has_axis) return missing("axis");
    return Ok{};
  }

  // -1 for "root", the bone index, or -2.
  [[nodiscard]] int bone_index(std::string_view name) const {
    if (name == "root") return -1;
    for (std::size_t i = 0; i < bones_.size(); ++i)
      if (bones_[i].name == name) return static_cast<int>(i);
    return -2;
  }

  Status parse_hierarchy_line(const Line& l) {
    const int parent = bone_index(l.tokens[0]);
    if (parent == -2)
      return asf_error(l.number, fmt::format("hierarchy: parent {} is not a bone of :bonedata",
                                             quote(l.tokens[0])));
    if (l.tokens.size() < 2)
      return asf_error(l.number,
                       fmt::format("hierarchy: {} lists no children", quote(l.tokens[0])));
    for (std::size_t i = 1; i < l.tokens.size(); ++i) {
      const int child = bone_index(l.tokens[i]);
      if (child == -1) return asf_error(l.number, "hierarchy: the root cannot be a child");
      if (child == -2)
        return asf_error(l.number, fmt::format("hierarchy: child {} is not a bone of :bonedata",
                                               quote(l.tokens[i])));
      Bone& c = bones_[static_cast<std::size_t>(child)];
      if (c.parent != -2)
        return asf_error(l.number, fmt::format("hierarchy: bone '{}' has a second parent ('{}')",
                                               c.name, l.tokens[0]));
      // A cycle would make the child an ancestor of its parent.
      for (int a = parent; a >= 0; a = bones_[static_cast<std::size_t>(a)].parent)
        if (a == child)
          return asf_error(l.number, fmt::format("hierarchy: '{}' under '{}' makes a cycle", c.name,
                                                 l.tokens[0]));
      c.parent = parent;
      (parent < 0 ? root_children_ : bones_[static_cast<std::size_t>(parent)].children)
          .push_back(child);
    }
    return Ok{};
  }

  Status build_joints(BvhMotion& m) {
    // The root: position channels, then the rotations in reverse `order`, so that
    // R(channels) = R(last)·…·R(first) (fixed axes in the listed order).
    BvhJoint root;
    root.name = "root";
    root.offset = root_position_;
    root.axis = fixed_axes(Vec3(angle_rad(root_orientation_.x), angle_rad(root_orientation_.y),
                                angle_rad(root_orientation_.z)),
                           root_axis_order_);
    root.line = 0;
    Target rt;
    rt.joint = 0;
    int translations = 0;
    for (const Dof& d : root_dofs_)
      if (!d.rotation) ++translations;
    const int rotations = static_cast<int>(root_dofs_.size()) - translations;
    for (const Dof& d : root_dofs_)
      if (!d.rotation) root.channels.push_back(position_channel(d.axis));
    for (auto it = root_dofs_.rbegin(); it != root_dofs_.rend(); ++it)
      if (it->rotation) root.channels.push_back(rotation_channel(it->axis));
    int t = 0, r = 0;
    for (const Dof& d : root_dofs_) {
      rt.slot.push_back(d.rotation ? translations + rotations - 1 - r++ : t++);
      rt.angular.push_back(d.rotation);
    }
    root.first_value = 0;
    m.value_count = static_cast<int>(root.channels.size());
    m.joints.push_back(std::move(root));
    targets_.assign(bones_.size() + 1, Target{});
    targets_[0] = std::move(rt);

    // Bones depth-first in hierarchy order; an explicit stack (no recursion on file data).
    std::vector<std::pair<int, int>> stack;  // (bone, parent joint)
    for (auto it = root_children_.rbegin(); it != root_children_.rend(); ++it)
      stack.emplace_back(*it, 0);
    while (!stack.empty()) {
      const auto [bi, parent_joint] = stack.back();
      stack.pop_back();
      const Bone& b = bones_[static_cast<std::size_t>(bi)];
      BvhJoint j;
      j.name = b.name;
      j.parent = parent_joint;
      j.line = b.line;
      j.offset = b.parent < 0 ? Vec3(0.0)
                              : bones_[static_cast<std::size_t>(b.parent)].length *
                                    bones_[static_cast<std::size_t>(b.parent)].direction;
      j.axis = fixed_axes(
          Vec3(angle_rad(b.axis_angles.x), angle_rad(b.axis_angles.y), angle_rad(b.axis_angles.z)),
          b.axis_order);
      j.first_value = m.value_count;
      Target tg;
      tg.joint = static_cast<int>(m.joints.size());
      const int n = static_cast<int>(b.dofs.size());
      for (int i = n - 1; i >= 0; --i)
        j.channels.push_back(rotation_channel(b.dofs[static_cast<std::size_t>(i)].axis));
      for (int i = 0; i < n; ++i) {
        tg.slot.push_back(n - 1 - i);
        tg.angular.push_back(true);
      }
      if (b.children.empty()) {
        j.has_end_site = true;
        j.end_site = b.length * b.direction;
      }
      m.value_count += n;
      const int me = static_cast<int>(m.joints.size());
      m.joints.push_back(std::move(j));
      targets_[static_cast<std::size_t>(bi) + 1] = std::move(tg);
      for (auto it = b.children.rbegin(); it != b.children.rend(); ++it)
        stack.emplace_back(*it, me);
    }
    for (const Target& tg : targets_)
      by_name_.emplace(m.joints[static_cast<std::size_t>(tg.joint)].name, &tg - targets_.data());
    return Ok{};
  }

  Status parse_amc(std::string_view text, BvhMotion& m) {
    if (text.size() > kAmcMaxBytes)
      return fail(std::string(amc_),
                  fmt::format("{} bytes is more than the {}-byte limit of an AMC "
                              "file",
                              text.size(), kAmcMaxBytes));
    bool degrees = asf_degrees_;
    LineReader lines(text);
    Line l;
    const std::size_t per = static_cast<std::size_t>(m.value_count);
    std::vector<int> seen(targets_.size(), -1);  // frame index that set each target
    int frame = -1;                              // index of the current frame
    int number = 0, frame_line = 0;              // its number and line in the file
    std::size_t base = 0;
    auto close_frame = [&]() -> Status {
      if (frame < 0) return Ok{};
      for (std::size_t i = 0; i < targets_.size(); ++i)
        if (seen[i] != frame && !targets_[i].slot.empty())
          return amc_error(frame_line,
                           fmt::format("frame {} has no line for bone '{}' ({} value(s))", number,
                                       m.joints[static_cast<std::size_t>(targets_[i].joint)].name,
                                       targets_[i].slot.size()));
      return Ok{};
    };
    while (lines.next(l)) {
      const std::string_view key = l.tokens[0];
      if (key.starts_with(':')) {
        if (frame >= 0)
          return amc_error(l.number, fmt::format("header keyword {} after the first frame", key));
        if (iequals(key, ":DEGREES")) {
          degrees = true;
        } else if (iequals(key, ":RADIANS")) {
          degrees = false;
        } else if (!iequals(key, ":FULLY-SPECIFIED")) {
          return amc_error(l.number, fmt::format("unknown header keyword {} (:FULLY-SPECIFIED, "
                                                 ":DEGREES, :RADIANS)",
                                                 quote(key)));
        }
        continue;
      }
      int n = 0;
      if (l.tokens.size() == 1 && parse_int(key, n)) {
        if (Status s = close_frame(); !s.ok()) return s;
        if (frame >= 0 && n != number + 1)
          return amc_error(
              l.number, fmt::format("frame {} follows frame {} (line {}): frames must be numbered "
                                    "consecutively",
                                    n, number, frame_line));
        if (frame + 1 >= kAmcMaxFrames)
          return amc_error(l.number,
                           fmt::format("more than {} frames (the reader's limit)", kAmcMaxFrames));
        ++frame;
        number = n;
        frame_line = l.number;
        base = m.values.size();
        m.values.resize(base + per, 0.0);
        continue;
      }
      const auto it = by_name_.find(key);
      if (it == by_name_.end()) {
        if (l.tokens.size() == 1 && frame < 0)
          return amc_error(l.number, fmt::format("expected a frame number, found {}", quote(key)));
        return amc_error(l.number, fmt::format("unknown bone {} (not in {})", quote(key), asf_));
      }
      if (frame < 0)
        return amc_error(l.number,
                         fmt::format("bone {} before the first frame number", quote(key)));
      const std::size_t ti = it->second;
      const Target& tg = targets_[ti];
      if (seen[ti] == frame)
        return amc_error(l.number,
                         fmt::format("frame {}: a second line for bone '{}'", number, key));
      seen[ti] = frame;
      const std::size_t want = tg.slot.size();
      if (l.tokens.size() - 1 != want)
        return amc_error(l.number,
                         fmt::format("frame {}: bone '{}' has {} value(s), expected {} (its dof)",
                                     number, key, l.tokens.size() - 1, want));
      const BvhJoint& j = m.joints[static_cast<std::size_t>(tg.joint)];
      for (std::size_t i = 0; i < want; ++i) {
        double v = 0;
        if (!parse_double(l.tokens[i + 1], v))
          return amc_error(l.number, fmt::format("frame {}: bone '{}' value {}: expected a finite "
                                                 "number, found {}",
                                                 number, key, i + 1, quote(l.tokens[i + 1])));
        if (tg.angular[i] && !degrees) v = rad_to_deg(v);
        m.values[base + static_cast<std::size_t>(j.first_value + tg.slot[i])] = v;
      }
    }
    if (Status s = close_frame(); !s.ok()) return s;
    if (frame < 0) return amc_error(std::max(lines.line(), 1), "no frames");
    m.frames = frame + 1;
    return Ok{};
  }

  std::string_view asf_, amc_;
  AsfReadOptions options_;
  double length_unit_ = 1.0;
  bool asf_degrees_ = true;
  bool seen_root_ = false;
  std::vector<Dof> root_dofs_;
  std::array<int, 3> root_axis_order_{0, 1, 2};
  Vec3 root_position_{0.0}, root_orientation_{0.0};
  std::vector<Bone> bones_;
  std::vector<int> root_children_;
  std::vector<Target> targets_;  // [0] the root, [1 + bone] the bones
  std::unordered_map<std::string_view, std::size_t> by_name_;
};

Result<std::string> read_limited(const fs::path& path, std::size_t limit, std::string_view kind) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (!ec && size > limit)
    return fail(path.string(), fmt::format("{} bytes is more than the {}-byte limit of an {} file",
                                           size, limit, kind));
  return read_file(path);
}

std::string lower(std::string s) {
  for (char& c : s)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return s;
}

}  // namespace

Result<BvhMotion> parse_asf_amc(std::string_view asf_text, std::string_view asf_source,
                                std::string_view amc_text, std::string_view amc_source,
                                const AsfReadOptions& options) {
  if (!(options.fps > 0 && options.fps <= kMaxFps))
    return fail(std::string(amc_source),
                fmt::format("fps = {} is outside (0, {}]", options.fps, kMaxFps));
  if (options.scale_m < 0 || !std::isfinite(options.scale_m))
    return fail(std::string(amc_source),
                fmt::format("scale {} m per unit must be > 0 (or 0 to take it from the ASF)",
                            options.scale_m));
  try {
    return Parser(asf_source, amc_source, options).run(asf_text, amc_text);
  } catch (const std::exception& e) {
    // Only allocation can throw here; keep it from crossing the API.
    return fail(std::string(amc_source), fmt::format("cannot parse ASF/AMC: {}", e.what()));
  }
}

Result<BvhMotion> read_asf_amc(const fs::path& asf_path, const fs::path& amc_path,
                               const AsfReadOptions& options) {
  Result<std::string> asf = read_limited(asf_path, kAsfMaxBytes, "ASF");
  if (!asf.ok()) return asf.error();
  Result<std::string> amc = read_limited(amc_path, kAmcMaxBytes, "AMC");
  if (!amc.ok()) return amc.error();
  return parse_asf_amc(*asf, asf_path.string(), *amc, amc_path.string(), options);
}

Result<fs::path> find_asf_for_amc(const fs::path& amc_path) {
  const std::string stem = amc_path.stem().string();
  const fs::path dir = amc_path.parent_path().empty() ? fs::path(".") : amc_path.parent_path();
  std::string subject;
  if (stem.starts_with("HDM_")) {
    const std::size_t u = stem.find('_', 4);
    if (u != std::string::npos) subject = stem.substr(0, u);
  } else if (const std::size_t u = stem.find('_'); u != std::string::npos && u > 0) {
    subject = stem.substr(0, u);
  }
  std::error_code ec;
  if (!subject.empty()) {
    const fs::path p = amc_path.parent_path() / (subject + ".asf");
    if (fs::is_regular_file(p, ec)) return p;
  }
  std::vector<fs::path> found;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (lower(it->path().extension().string()) == ".asf" && it->is_regular_file(ec))
      found.push_back(amc_path.parent_path() / it->path().filename());
  if (found.size() == 1) return found.front();
  return fail(amc_path.string(),
              fmt::format("cannot tell which ASF skeleton goes with it ({}{} .asf file(s) in {}); "
                          "give it with --asf FILE",
                          subject.empty() ? "" : fmt::format("no {}.asf, ", subject), found.size(),
                          dir.string()));
}

Result<BvhMotion> read_capture(const fs::path& path, const CaptureReadOptions& options) {
  const std::string ext = lower(path.extension().string());
  if (ext == ".bvh") return read_bvh_motion(path, options.bvh);
  if (ext == ".amc") {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return fail(path.string(), "no such file (the AMC motion)");
    fs::path asf = options.asf_path;
    if (asf.empty()) {
      Result<fs::path> found = find_asf_for_amc(path);
      if (!found.ok()) return found.error();
      asf = *found;
    }
    if (!fs::is_regular_file(asf, ec)) return fail(asf.string(), "no such file (the ASF skeleton)");
    return read_asf_amc(asf, path, options.asf);
  }
  return fail(path.string(), fmt::format("unknown capture format {} (.bvh, or .amc with its .asf)",
                                         ext.empty() ? "(no extension)" : quote(ext)));
}

}  // namespace farm::sim
