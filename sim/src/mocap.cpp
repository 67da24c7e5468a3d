// BVH name maps and retargeting onto the 22-DOF model (farm/sim/mocap.h; maths in sim/README.md,
// "Motion capture").

#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <glm/gtc/matrix_transform.hpp>
#include <nlohmann/json.hpp>

#include <farm/base/check.h>
#include <farm/base/io.h>
#include <farm/base/json.h>
#include <farm/sim/mocap.h>

namespace farm::sim {
namespace detail {
extern const std::string_view kMapCmu;
extern const std::string_view kMapDaz;
extern const std::string_view kMapAcclaim;
}  // namespace detail

namespace {

using json = nlohmann::json;

constexpr std::string_view kMapFormat = "actionfarm.bvh_map";
constexpr int kMapVersion = 1;
// The spine of the rest pose must point within acos(0.7) ≈ 45° of +Y.
constexpr double kUpCosine = 0.7;
// A heading is measured only when the pelvis forward axis leaves the vertical by this much.
constexpr double kHeadingMinHorizontal = 1e-3;

constexpr std::array<std::string_view, 4> kBuiltinNames{"cmu", "daz", "acclaim", "actionfarm"};

// ---------------------------------------------------------------------------------------------
// Maps.

Result<BvhMap> parse_map_json(const json& j, const std::string& src) {
  if (!j.is_object()) return fail(src, "expected a JSON object at the top level");
  BvhMap map;
  bool has_format = false, has_version = false, has_joints = false;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    const std::string field = fmt::format("{}: {}", src, key);
    if (key == "format") {
      if (!it->is_string() || it->get<std::string>() != kMapFormat)
        return fail(field, fmt::format("expected \"{}\", got {}", kMapFormat, it->dump()));
      has_format = true;
    } else if (key == "version") {
      if (!it->is_number() || it->get<double>() != kMapVersion)
        return fail(field, fmt::format("version {} is not supported (this build reads {})",
                                       it->dump(), kMapVersion));
      has_version = true;
    } else if (key == "description") {
      if (!it->is_string())
        return fail(field, fmt::format("expected a string, got {}", it->dump()));
    } else if (key == "joints" || key == "tips") {
      if (!it->is_object())
        return fail(field, fmt::format("expected an object of our joint → BVH joint name, got {}",
                                       it->dump()));
      const bool tips = key == "tips";
      has_joints = has_joints || !tips;
      for (auto e = it->begin(); e != it->end(); ++e) {
        const std::string ctx = fmt::format("{}.{}", field, e.key());
        const int ours = find_joint(e.key());
        if (ours < 0) return fail(ctx, fmt::format("'{}' is not one of our 15 joints", e.key()));
        if (!e->is_string() || e->get<std::string>().empty())
          return fail(ctx, fmt::format("expected a BVH joint name, got {}", e->dump()));
        if (tips) {
          if (joints()[ours].dof_count == 0)
            return fail(ctx, fmt::format("'{}' has no DOF; a tip is meaningless", e.key()));
          map.tips[ours] = e->get<std::string>();
        } else {
          map.joints[ours] = e->get<std::string>();
          map.contexts[ours] = ctx;
        }
      }
    } else {
      return fail(field, "unknown key (format, version, description, joints, tips)");
    }
  }
  if (!has_format) return fail(src + ": format", fmt::format("missing (\"{}\")", kMapFormat));
  if (!has_version) return fail(src + ": version", "missing (1)");
  if (!has_joints) return fail(src + ": joints", "missing");
  for (int o = 0; o < kJointCount; ++o)
    if (map.joints[o].empty())
      return fail(fmt::format("{}: joints.{}", src, joints()[o].name),
                  "missing: every one of our 15 joints needs a BVH joint");
  return map;
}

BvhMap identity_map() {
  BvhMap map;
  map.name = "actionfarm";
  for (int o = 0; o < kJointCount; ++o) {
    map.joints[o] = std::string(joints()[o].name);
    map.contexts[o] = fmt::format("builtin:actionfarm: joints.{}", joints()[o].name);
  }
  // Our export writes End Sites on the head, the hands and the toes.
  for (const FootPoint& e : end_sites())
    if (joints()[e.joint].dof_count > 0)
      map.tips[e.joint] = fmt::format("{}/End", joints()[e.joint].name);
  return map;
}

// ---------------------------------------------------------------------------------------------
// Rotations.

// The smallest rotation taking unit vector `from` to unit vector `to`.
Mat3 min_rotation(const Vec3& from, const Vec3& to) {
  const Vec3 axis = glm::cross(from, to);
  const double c = glm::dot(from, to);
  if (glm::length(axis) < 1e-12) {
    if (c > 0) return Mat3(1.0);
    // Half turn about any axis perpendicular to `from`.
    Vec3 p = std::abs(from.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0);
    p = glm::normalize(p - glm::dot(p, from) * from);
    return 2.0 * glm::outerProduct(p, p) - Mat3(1.0);
  }
  const Mat3 k = cross_matrix(axis);
  return Mat3(1.0) + k + k * k * (1.0 / (1.0 + c));
}

// Angles (rad) with m = R(order[0], t0) · R(order[1], t1) · R(order[2], t2), order a permutation
// of the axes 0..2 (the same decomposition as bvh.cpp).
std::array<double, 3> decompose(const Mat3& m, const std::array<int, 3>& order) {
  const int i = order[0], j = order[1], k = order[2];
  const double e = (j - i + 3) % 3 == 1 ? 1.0 : -1.0;
  auto at = [&](int row, int col) { return m[col][row]; };
  const double t1 = std::asin(std::clamp(e * at(i, k), -1.0, 1.0));
  const double t0 = std::atan2(-e * at(j, k), at(k, k));
  const double t2 = std::atan2(-e * at(i, j), at(i, i));
  return {t0, t1, t2};
}

Vec3 axis_unit(Axis a) {
  Vec3 v(0.0);
  v[static_cast<int>(a)] = 1.0;
  return v;
}

// Our zero-pose bone direction of joint j (toward its first child, else its End Site), unit.
Vec3 our_bone_direction(int j) {
  for (int c = 0; c < kJointCount; ++c)
    if (joints()[c].parent == j) return glm::normalize(joints()[c].offset_per_height);
  for (const FootPoint& e : end_sites())
    if (e.joint == j) return glm::normalize(e.offset_per_height);
  return {0, 1, 0};
}

int first_child(int j) {
  for (int c = 0; c < kJointCount; ++c)
    if (joints()[c].parent == j) return c;
  return -1;
}

// Below this bend a limb counts as straight and keeps the capture's own twist; the hinge plane
// takes over fully kTwistRampDeg later.
constexpr double kStraightDeg = 5.0;
constexpr double kTwistRampDeg = 10.0;

// A 3-DOF joint whose first child is a hinge (shoulder → elbow, hip → knee) is turned about its
// own bone so that the child bone lies in the hinge's plane: the capture's twist convention need
// not be anatomical, and a hinge cannot absorb the difference. World directions of both bones are
// then kept exactly; only the upper bone's twist changes.
template <class BoneWorld>
Mat3 twist_to_hinge(int o, const Mat3& target, const BoneWorld& bone_world,
                    const std::array<Mat3, kJointCount>& align,
                    const std::array<Vec3, kJointCount>& bone) {
  const std::string_view name = joints()[o].name;
  if (!name.ends_with("_shoulder") && !name.ends_with("_hip")) return target;
  const int child = first_child(o);
  const Vec3 a = glm::normalize(target * bone[o]);
  const Vec3 c = glm::normalize(bone_world(child) * align[child] * bone[child]);
  const Vec3 c_perp = c - glm::dot(c, a) * a;
  const double bend_deg = rad_to_deg(std::acos(std::clamp(glm::dot(c, a), -1.0, 1.0)));
  const double w = std::clamp((bend_deg - kStraightDeg) / kTwistRampDeg, 0.0, 1.0);
  if (w <= 0) return target;
  const DofInfo& d = dofs()[joints()[child].first_dof];
  Vec3 h = target * (axis_unit(d.axis) * d.sign);
  h = glm::normalize(h - glm::dot(h, a) * a);
  // Positive flexion turns the child bone toward n × bone, so the hinge axis wanted is a × c⊥.
  const Vec3 want = glm::normalize(glm::cross(a, c_perp));
  const double twist = std::atan2(glm::dot(a, glm::cross(h, want)), glm::dot(h, want));
  return Mat3(glm::rotate(Mat4(1.0), w * twist, a)) * target;
}

bool is_below(const BvhMotion& m, int joint, int ancestor) {
  for (int p = joint; p >= 0; p = m.joints[static_cast<std::size_t>(p)].parent)
    if (p == ancestor) return true;
  return false;
}

}  // namespace

Result<BvhMap> parse_bvh_map(std::string_view json_text, std::string_view source) {
  const std::string src(source);
  Result<json> parsed = parse_json(json_text, src);
  if (!parsed.ok()) return parsed.error();
  const json& j = *parsed;
  try {
    Result<BvhMap> map = parse_map_json(j, src);
    if (map.ok()) map->name = std::filesystem::path(src).stem().string();
    return map;
  } catch (const std::exception& e) {
    return fail(src, fmt::format("cannot read the map: {}", e.what()));
  }
}

Result<BvhMap> load_bvh_map(const std::filesystem::path& path) {
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  return parse_bvh_map(*text, path.string());
}

const BvhMap* builtin_bvh_map(std::string_view name) {
  static const std::array<BvhMap, 4> maps = [] {
    auto load = [](std::string_view text, const char* n) {
      Result<BvhMap> r = parse_bvh_map(text, fmt::format("builtin:{}.json", n));
      // The shipped maps are tested; failing here means the build embedded a broken file.
      FARM_CHECK(r.ok(), r.error().what());
      BvhMap m = std::move(r).value();
      m.name = n;
      return m;
    };
    return std::array<BvhMap, 4>{load(detail::kMapCmu, "cmu"), load(detail::kMapDaz, "daz"),
                                 load(detail::kMapAcclaim, "acclaim"), identity_map()};
  }();
  for (std::size_t i = 0; i < kBuiltinNames.size(); ++i)
    if (kBuiltinNames[i] == name) return &maps[i];
  return nullptr;
}

std::span<const std::string_view> builtin_bvh_map_names() { return kBuiltinNames; }

Result<Retargeted> retarget(const BvhMotion& motion, const BvhMap& map, std::string_view action) {
  const std::string src = motion.source;
  if (motion.frames < 1) return fail(src, "no frames");
  // BVH joint of each of ours, and the hierarchy check.
  std::array<int, kJointCount> bvh{};
  for (int o = 0; o < kJointCount; ++o) {
    bvh[o] = motion.find(map.joints[o]);
    if (bvh[o] < 0)
      return fail(map.contexts[o],
                  fmt::format("map '{}': '{}' is not a joint of {}", map.name, map.joints[o], src));
  }
  for (int o = 1; o < kJointCount; ++o) {
    const int p = joints()[o].parent;
    if (bvh[o] == bvh[p] || !is_below(motion, bvh[o], bvh[p]))
      return fail(map.contexts[o],
                  fmt::format("map '{}': '{}' is not below '{}' (joints.{}) in {}", map.name,
                              map.joints[o], map.joints[p], joints()[p].name, src));
  }

  const std::vector<Vec3> rest = bvh_rest_positions(motion);
  auto rest_at = [&](int b) { return rest[static_cast<std::size_t>(b)]; };

  // Rest heading: the character's left is from the right hip to the left hip; forward = left × up.
  const Vec3 left = rest_at(bvh[find_joint("l_hip")]) - rest_at(bvh[find_joint("r_hip")]);
  const Vec3 forward = glm::cross(Vec3(left.x, 0.0, left.z), Vec3(0, 1, 0));
  if (glm::length(forward) < 1e-9)
    return fail(src, "the rest pose has both hips at one horizontal place; cannot tell its facing");
  const double facing_deg = 90.0 * std::round(rad_to_deg(std::atan2(forward.x, forward.z)) / 90.0);
  const Mat3 world_from_bvh = rotation_y(deg_to_rad(-facing_deg));
  const Mat3 bvh_from_world = glm::transpose(world_from_bvh);
  const Vec3 spine = rest_at(bvh[find_joint("skullbase")]) - rest_at(bvh[0]);
  if (!(glm::length(spine) > 0) || spine.y < kUpCosine * glm::length(spine))
    return fail(src, fmt::format("the rest pose is not Y-up: from '{}' to '{}' is ({:.3g}, {:.3g}, "
                                 "{:.3g}) units",
                                 map.joints[0], map.joints[2], spine.x, spine.y, spine.z));

  // Stature: our hip→knee→ankle is 0.471 of it (skeleton.cpp); both legs averaged.
  double leg_units = 0;
  for (const char* side : {"l", "r"}) {
    const int hip = bvh[find_joint(fmt::format("{}_hip", side))];
    const int knee = bvh[find_joint(fmt::format("{}_knee", side))];
    const int ankle = bvh[find_joint(fmt::format("{}_ankle", side))];
    leg_units += 0.5 * (glm::length(rest_at(knee) - rest_at(hip)) +
                        glm::length(rest_at(ankle) - rest_at(knee)));
  }
  const double leg_per_height = -(joints()[find_joint("l_knee")].offset_per_height.y +
                                  joints()[find_joint("l_ankle")].offset_per_height.y);
  const double height_m = leg_units * motion.scale_m / leg_per_height;
  if (!(height_m > 0.3 && height_m < 3.0))
    return fail(src, fmt::format("the legs give a stature of {:.3g} m at {:.5g} m per unit ({}); "
                                 "is the scale right?",
                                 height_m, motion.scale_m, motion.unit));

  // Rest alignment: C maps our zero-pose bone direction onto the BVH rest bone direction.
  std::array<Mat3, kJointCount> align;
  std::array<Vec3, kJointCount> bone;
  for (int o = 0; o < kJointCount; ++o) {
    align[o] = Mat3(1.0);
    bone[o] = our_bone_direction(o);
    if (joints()[o].dof_count == 0) continue;
    Vec3 d(0.0);
    bool have = false;
    if (!map.tips[o].empty()) {
      std::string name = map.tips[o];
      const bool end = name.size() > 4 && name.ends_with("/End");
      if (end) name.resize(name.size() - 4);
      const int t = motion.find(name);
      if (t < 0 || !is_below(motion, t, bvh[o]) || (!end && t == bvh[o]))
        return fail(
            fmt::format("map '{}': tips.{}", map.name, joints()[o].name),
            fmt::format("'{}' is not a joint below '{}' in {}", map.tips[o], map.joints[o], src));
      const BvhJoint& tj = motion.joints[static_cast<std::size_t>(t)];
      if (end && !tj.has_end_site)
        return fail(fmt::format("map '{}': tips.{}", map.name, joints()[o].name),
                    fmt::format("'{}' has no End Site in {}", name, src));
      d = rest_at(t) + (end ? tj.end_site : Vec3(0.0)) - rest_at(bvh[o]);
      have = true;
    } else if (const int c = first_child(o); c >= 0) {
      d = rest_at(bvh[c]) - rest_at(bvh[o]);
      have = true;
    }
    if (have && glm::length(d) > 1e-9)
      align[o] = min_rotation(bone[o], glm::normalize(world_from_bvh * d));
  }

  Retargeted out;
  Clip& clip = out.clip;
  clip.name = std::string(action);
  clip.fps = motion.fps;
  clip.frames = motion.frames;
  clip.height_m = height_m;
  clip.angles_deg.assign(static_cast<std::size_t>(motion.frames) * kDofCount, 0.0);
  clip.root.resize(static_cast<std::size_t>(motion.frames));
  clip.labels.push_back({std::string(action), 0, motion.frames});
  out.report.height_m = height_m;
  out.report.facing_deg = facing_deg;

  const Vec3 hip_mid_offset = 0.5 *
                              (joints()[find_joint("l_hip")].offset_per_height +
                               joints()[find_joint("r_hip")].offset_per_height) *
                              height_m;
  std::vector<Mat3> world(motion.joints.size());
  std::vector<Vec3> pos(motion.joints.size());
  double yaw_deg = 0;
  for (int k = 0; k < motion.frames; ++k) {
    bvh_pose(motion, k, world, pos);
    auto bone_world = [&](int o) {
      return world_from_bvh * world[static_cast<std::size_t>(bvh[o])] * bvh_from_world;
    };
    // Heading from the pelvis forward axis; unwrapped so that a turn does not jump by 360°.
    const Vec3 f = bone_world(0) * Vec3(0, 0, 1);
    if (std::hypot(f.x, f.z) > kHeadingMinHorizontal) {
      const double y = rad_to_deg(std::atan2(f.x, f.z));
      yaw_deg = k == 0 ? y : y + 360.0 * std::round((yaw_deg - y) / 360.0);
    }
    RootState& root = clip.root[static_cast<std::size_t>(k)];
    root.yaw_deg = yaw_deg;
    {
      // The pelvis in the heading frame, Rx(tilt) · Rz(obliquity) (its rotation is the heading).
      const Mat3 m = glm::transpose(rotation_y(deg_to_rad(yaw_deg))) * bone_world(0);
      const Vec3 mz = m * Vec3(0, 0, 1);
      const double tilt = rad_to_deg(std::atan2(-mz.y, mz.z));
      const Mat3 n = glm::transpose(rotation_x(deg_to_rad(tilt))) * m;
      const double obliquity = rad_to_deg(std::atan2(n[0][1], n[0][0]));
      root.tilt_deg = std::clamp(tilt, -kPelvisLimitsDeg[0], kPelvisLimitsDeg[0]);
      root.obliquity_deg = std::clamp(obliquity, -kPelvisLimitsDeg[1], kPelvisLimitsDeg[1]);
      if (root.tilt_deg != tilt || root.obliquity_deg != obliquity) {
        ++out.report.pelvis_clamped;
        ++out.report.clamped_total;
      }
    }
    std::array<Mat3, kJointCount> realized;
    realized[0] = pelvis_rotation(root);
    const Vec3 mid = 0.5 * (pos[static_cast<std::size_t>(bvh[find_joint("l_hip")])] +
                            pos[static_cast<std::size_t>(bvh[find_joint("r_hip")])]);
    root.position_m = world_from_bvh * mid * motion.scale_m - realized[0] * hip_mid_offset;

    std::array<double, kDofCount> angles{};
    for (int o = 1; o < kJointCount; ++o) {
      const JointInfo& info = joints()[o];
      const Mat3& parent = realized[info.parent];
      if (info.dof_count == 0) {
        realized[o] = parent;
        continue;
      }
      Mat3 target = bone_world(o) * align[o];
      if (info.dof_count == 3) target = twist_to_hinge(o, target, bone_world, align, bone);
      const Mat3 local = glm::transpose(parent) * target;
      if (info.dof_count == 1) {
        // A hinge takes the angle of the child bone about its axis (twist of the child ignored).
        const DofInfo& d = dofs()[info.first_dof];
        const Vec3 n = axis_unit(d.axis) * d.sign;
        const Vec3 e = bone[o];
        Vec3 b = local * e;
        b -= glm::dot(b, n) * n;
        angles[info.first_dof] =
            rad_to_deg(std::atan2(glm::dot(n, glm::cross(e, b)), glm::dot(e, b)));
      } else {
        std::array<int, 3> order{};
        std::array<bool, 3> used{};
        for (int i = 0; i < info.dof_count; ++i) {
          order[i] = static_cast<int>(dofs()[info.first_dof + i].axis);
          used[order[i]] = true;
        }
        for (int i = info.dof_count, a = 0; i < 3; ++i) {
          while (used[a]) ++a;
          order[i] = a++;
        }
        const std::array<double, 3> t = decompose(local, order);
        for (int i = 0; i < info.dof_count; ++i)
          angles[info.first_dof + i] = rad_to_deg(t[i]) / dofs()[info.first_dof + i].sign;
      }
      for (int i = 0; i < info.dof_count; ++i) {
        const int dof = info.first_dof + i;
        const DofInfo& d = dofs()[dof];
        const double clamped = std::clamp(angles[dof], d.min_deg, d.max_deg);
        if (clamped != angles[dof]) {
          ++out.report.clamped[dof];
          ++out.report.clamped_total;
          out.report.worst_excess_deg[dof] =
              std::max(out.report.worst_excess_deg[dof], std::abs(clamped - angles[dof]));
        }
        angles[dof] = clamped;
      }
      realized[o] = parent * joint_local_rotation(o, angles);
    }
    std::copy(angles.begin(), angles.end(),
              clip.angles_deg.begin() + static_cast<std::ptrdiff_t>(k) * kDofCount);
  }
  // Rates by central differences (one-sided at the ends).
  clip.rates_deg_s.assign(clip.angles_deg.size(), 0.0);
  if (clip.frames > 1) {
    for (int k = 0; k < clip.frames; ++k) {
      const int a = std::max(0, k - 1), b = std::min(clip.frames - 1, k + 1);
      for (int d = 0; d < kDofCount; ++d)
        clip.rates_deg_s[static_cast<std::size_t>(k) * kDofCount + d] =
            (clip.angles_deg[static_cast<std::size_t>(b) * kDofCount + d] -
             clip.angles_deg[static_cast<std::size_t>(a) * kDofCount + d]) *
            clip.fps / (b - a);
    }
  }
  return out;
}

}  // namespace farm::sim
