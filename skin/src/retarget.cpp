#include <farm/skin/retarget.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string_view>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <farm/base/check.h>
#include <farm/base/io.h>
#include <farm/base/json.h>

namespace farm::skin {
namespace {

using json = nlohmann::json;

// ---------------------------------------------------------------------------------------------
// Small geometry helpers.

Vec3 origin(const Mat4& m) { return Vec3(m[3]); }

Mat4 compose(const Mat3& linear, const Vec3& t) {
  Mat4 m(linear);
  m[3] = glm::dvec4(t, 1.0);
  return m;
}

bool finite(double x) { return std::isfinite(x); }
bool finite(const Vec3& v) { return finite(v.x) && finite(v.y) && finite(v.z); }
bool finite(const Mat3& m) { return finite(m[0]) && finite(m[1]) && finite(m[2]); }

// Smallest rotation taking unit vector `from` onto unit vector `to`; `fallback_axis` (unit, not
// parallel to `from`) is used for opposite vectors.
Mat3 swing(const Vec3& from, const Vec3& to, const Vec3& fallback_axis) {
  Vec3 k = glm::cross(from, to);
  double c = glm::dot(from, to);
  double s = glm::length(k);
  if (s < 1e-12) {
    if (c > 0.0) return Mat3(1.0);
    Vec3 a = glm::normalize(fallback_axis - glm::dot(fallback_axis, from) * from);
    return 2.0 * glm::outerProduct(a, a) - Mat3(1.0);  // 180° about a
  }
  const Mat3 kx = cross_matrix(k);
  return Mat3(1.0) + kx + kx * kx * (1.0 / (1.0 + c));
}

// Orthonormal basis (columns) from a primary and a secondary direction (TRIAD).
bool triad(const Vec3& primary, const Vec3& secondary, Mat3& out) {
  if (glm::length(primary) < 1e-12) return false;
  Vec3 e1 = glm::normalize(primary);
  Vec3 t = secondary - glm::dot(secondary, e1) * e1;
  if (glm::length(t) < 1e-9 * glm::length(secondary) || glm::length(t) < 1e-12) return false;
  Vec3 e2 = glm::normalize(t);
  out = Mat3(e1, e2, glm::cross(e1, e2));
  return true;
}

// ---------------------------------------------------------------------------------------------
// The skeleton's zero pose and its sites.

enum class SiteKind { kOther, kHead, kHand, kFoot };

SiteKind site_kind(std::string_view name) {
  if (name == "head_top") return SiteKind::kHead;
  if (name.find("hand") != std::string_view::npos) return SiteKind::kHand;
  if (name.find("toe") != std::string_view::npos || name.find("heel") != std::string_view::npos)
    return SiteKind::kFoot;
  return SiteKind::kOther;
}

struct SkeletonInfo {
  std::vector<Vec3> zero;  // zero-pose positions per stature, root at the origin
  std::vector<std::vector<int>> children;
  std::vector<int> hand_site;  // per joint: index of a hand site, -1
  std::vector<int> toe_site;   // per joint: index of a toe site (else heel), -1
  std::vector<int> feet;       // joints carrying toe/heel sites
  std::vector<int> hips;       // the root's children on the way to each foot
  int head = -1;               // joint of head_top
  int head_site = -1;
  double min_site_y = 0.0;  // lowest foot site (else joint) in the zero pose, per stature
};

SkeletonInfo skeleton_info(const Skeleton& s) {
  SkeletonInfo k;
  const int n = s.size();
  k.zero.assign(n, Vec3(0.0));
  k.children.assign(n, {});
  k.hand_site.assign(n, -1);
  k.toe_site.assign(n, -1);
  for (int j = 1; j < n; ++j) {
    k.zero[j] = k.zero[s.parents[j]] + s.offsets_per_height[j];
    k.children[s.parents[j]].push_back(j);
  }
  bool any_foot = false;
  k.min_site_y = std::numeric_limits<double>::infinity();
  for (int i = 0; i < static_cast<int>(s.sites.size()); ++i) {
    const Skeleton::Site& site = s.sites[i];
    switch (site_kind(site.name)) {
      case SiteKind::kHead:
        k.head = site.joint;
        k.head_site = i;
        break;
      case SiteKind::kHand:
        k.hand_site[site.joint] = i;
        break;
      case SiteKind::kFoot: {
        const bool toe = site.name.find("toe") != std::string::npos;
        if (k.toe_site[site.joint] < 0 || toe) k.toe_site[site.joint] = i;
        if (std::find(k.feet.begin(), k.feet.end(), site.joint) == k.feet.end())
          k.feet.push_back(site.joint);
        k.min_site_y = std::min(k.min_site_y, (k.zero[site.joint] + site.offset_per_height).y);
        any_foot = true;
        break;
      }
      case SiteKind::kOther:
        break;
    }
  }
  if (!any_foot)
    for (const Vec3& z : k.zero) k.min_site_y = std::min(k.min_site_y, z.y);
  for (int f : k.feet) {
    int j = f;
    while (j > 0 && s.parents[j] != 0) j = s.parents[j];
    if (j > 0 && std::find(k.hips.begin(), k.hips.end(), j) == k.hips.end()) k.hips.push_back(j);
  }
  return k;
}

// ---------------------------------------------------------------------------------------------
// The rig's hierarchy.

struct RigInfo {
  std::vector<Mat4> bind;  // world ← joint at bind
  std::vector<std::vector<int>> children;
  std::vector<int> depth;
};

bool is_ancestor(const SkinnedMesh& mesh, int ancestor, int joint) {
  for (int j = mesh.joints[joint].parent; j >= 0; j = mesh.joints[j].parent)
    if (j == ancestor) return true;
  return false;
}

Result<RigInfo> rig_info(const SkinnedMesh& mesh, const std::string& ctx) {
  RigInfo g;
  const int n = static_cast<int>(mesh.joints.size());
  if (n == 0) return fail(ctx, "the mesh has no joints");
  bool all_identity = true;
  for (const RigJoint& j : mesh.joints) all_identity = all_identity && j.inverse_bind == Mat4(1.0);
  g.bind.resize(n);
  g.children.assign(n, {});
  g.depth.assign(n, 0);
  for (int r = 0; r < n; ++r) {
    const RigJoint& j = mesh.joints[r];
    if (j.parent >= r)
      return fail(ctx + ": joints[" + std::to_string(r) + "]",
                  fmt::format("parent {} does not precede the joint", j.parent));
    if (j.parent >= 0) {
      g.children[j.parent].push_back(r);
      g.depth[r] = g.depth[j.parent] + 1;
    }
    if (all_identity) {
      // No inverseBindMatrices: the node rest transforms are the bind pose.
      g.bind[r] = (j.parent < 0 ? mesh.world_from_skeleton : g.bind[j.parent]) * j.rest_local;
    } else {
      const double det = glm::determinant(Mat3(j.inverse_bind));
      if (!std::isfinite(det) || std::abs(det) < 1e-18)
        return fail(ctx + ": joints[" + std::to_string(r) + "] (" + j.name + ")",
                    "inverse bind matrix is not invertible");
      g.bind[r] = mesh.world_from_mesh * glm::inverse(j.inverse_bind);
    }
  }
  return g;
}

// ---------------------------------------------------------------------------------------------
// Posing: shared by PoseJob::run() and the map builder's zero pose.

void pose_into(const RetargetMap& m, std::span<const Mat3> rotations, const Vec3& pelvis,
               std::span<Mat4> world) {
  for (int r : m.order) {
    const int s = m.sim_joint[r];
    const int a = m.anchor[r];
    if (s >= 0) {
      const Vec3 o = a < 0 ? pelvis : Vec3(world[a] * m.anchor_from_joint[r][3]);
      world[r] = compose(rotations[s] * m.zero_linear[r], o);
    } else {
      world[r] = world[a] * m.anchor_from_joint[r];
    }
  }
}

Vec3 pelvis_target(const RetargetMap& m, const AnatomicalPose& pose) {
  const double s = m.scale_for(pose.height_m);
  const Vec3 root_zero(0.0, m.root_height_per_height * pose.height_m, 0.0);
  return m.pelvis_zero + s * (pose.root_position_m - root_zero);
}

// ---------------------------------------------------------------------------------------------
// Head surface points (ground truth of the face), in the anatomical head frame, rig units.

void head_points(RetargetMap& m, const SkinnedMesh& mesh, const Skeleton& sk,
                 const SkeletonInfo& info, const RigInfo& rig) {
  m.head_joint = info.head;
  m.head_points_on_mesh = false;
  if (info.head < 0) return;
  // Proportions (units of the skullbase → head top height h) used when the rig has no head mesh.
  const double stature = m.rig_hip_height / std::max(m.hip_height_per_height, 1e-9);
  const Vec3 top_site =
      info.head_site >= 0 ? sk.sites[info.head_site].offset_per_height * stature : Vec3(0.0);
  const double h0 = std::max(top_site.y, 1e-9);
  m.head_points = {top_site,
                   Vec3(0.0, 0.15, 0.60) * h0,
                   Vec3(0.17, 0.39, 0.50) * h0,
                   Vec3(-0.17, 0.39, 0.50) * h0,
                   Vec3(0.42, 0.34, 0.05) * h0,
                   Vec3(-0.42, 0.34, 0.05) * h0};
  const int rh = m.rig_joint[info.head];
  if (rh < 0 || mesh.weights.size() != mesh.positions.size() ||
      mesh.joint_ids.size() != mesh.positions.size())
    return;
  std::vector<char> in_head(mesh.joints.size(), 0);
  for (int r = 0; r < static_cast<int>(mesh.joints.size()); ++r)
    in_head[r] = r == rh || is_ancestor(mesh, rh, r);
  const Mat3 c = m.rest_correction[info.head];
  const Vec3 p_head = origin(rig.bind[rh]);
  std::vector<Vec3> o;  // head vertices above the skullbase, anatomical head frame
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    double w = 0.0;
    for (int i = 0; i < 4; ++i)
      if (mesh.joint_ids[v][i] < in_head.size() && in_head[mesh.joint_ids[v][i]])
        w += mesh.weights[v][i];
    if (w < 0.5) continue;
    const Vec3 p = Vec3(mesh.world_from_mesh * glm::dvec4(Vec3(mesh.positions[v]), 1.0));
    const Vec3 q = c * (p - p_head);
    if (q.y > 0.0) o.push_back(q);
  }
  if (o.size() < 30) return;
  Vec3 top = o[0];
  Vec3 mean(0.0);
  for (const Vec3& q : o) {
    if (q.y > top.y) top = q;
    mean += q;
  }
  mean /= static_cast<double>(o.size());
  const double h = top.y;
  double half_width = 0.0;
  for (const Vec3& q : o)
    if (q.y > 0.2 * h && q.y < 0.6 * h) half_width = std::max(half_width, std::abs(q.x - mean.x));
  if (h <= 0.0 || half_width <= 0.0) return;
  // The extreme vertex along `dir` among those near height `y` (and near `x` when `dx` > 0).
  auto extreme = [&](double y, double x, double dx, const Vec3& dir, Vec3& out) {
    bool found = false;
    double best = -std::numeric_limits<double>::infinity();
    for (const Vec3& q : o) {
      if (std::abs(q.y - y) > 0.08 * h) continue;
      if (dx > 0.0 && std::abs(q.x - x) > dx) continue;
      const double d = glm::dot(q, dir);
      if (d > best) {
        best = d;
        out = q;
        found = true;
      }
    }
    return found;
  };
  std::array<Vec3, 6> pts = m.head_points;
  pts[0] = top;
  bool ok = extreme(0.15 * h, mean.x, 0.15 * half_width, Vec3(0, 0, 1), pts[1]);
  ok = ok && extreme(0.39 * h, mean.x + 0.3 * half_width, 0.12 * half_width, Vec3(0, 0, 1), pts[2]);
  ok = ok && extreme(0.39 * h, mean.x - 0.3 * half_width, 0.12 * half_width, Vec3(0, 0, 1), pts[3]);
  ok = ok && extreme(0.34 * h, 0.0, 0.0, Vec3(1, 0, 0), pts[4]);
  ok = ok && extreme(0.34 * h, 0.0, 0.0, Vec3(-1, 0, 0), pts[5]);
  if (!ok) return;
  m.head_points = pts;
  m.head_points_on_mesh = true;
}

// ---------------------------------------------------------------------------------------------
// Everything derived from rig_joint (and the given corrections): see the header's file comment.

Status finalize(RetargetMap& m, const SkinnedMesh& mesh, const Skeleton& sk,
                const std::vector<char>& given, const std::string& ctx) {
  if (Status st = sk.validate(); !st.ok()) return st.error();
  Result<RigInfo> rig_r = rig_info(mesh, ctx);
  if (!rig_r.ok()) return rig_r.error();
  const RigInfo& rig = *rig_r;
  const SkeletonInfo info = skeleton_info(sk);
  const int ns = sk.size();
  const int nr = static_cast<int>(mesh.joints.size());
  FARM_CHECK(static_cast<int>(m.rig_joint.size()) == ns && static_cast<int>(given.size()) == ns,
             "map sized for another skeleton");
  m.rest_correction.resize(ns, Mat3(1.0));

  m.sim_joint.assign(nr, -1);
  for (int s = 0; s < ns; ++s) {
    const int r = m.rig_joint[s];
    if (r < -1 || r >= nr)
      return fail(ctx + ": " + sk.names[s], fmt::format("rig joint {} out of range", r));
    if (r < 0) continue;
    if (m.sim_joint[r] >= 0)
      return fail(ctx + ": " + sk.names[s],
                  fmt::format("rig joint \"{}\" is already mapped to {}", mesh.joints[r].name,
                              sk.names[m.sim_joint[r]]));
    m.sim_joint[r] = s;
  }
  const int pelvis = m.rig_joint[0];
  if (pelvis < 0) return fail(ctx + ": " + sk.names[0], "the skeleton root needs a rig joint");

  // Facing alignment F from the hips and the head (TRIAD).
  const int l_hip = sk.find("l_hip");
  const int r_hip = sk.find("r_hip");
  const int head = info.head >= 0 ? info.head : ns - 1;
  auto rig_pos = [&](int s) { return origin(rig.bind[m.rig_joint[s]]); };
  Mat3 facing(1.0);
  if (l_hip >= 0 && r_hip >= 0 && m.rig_joint[l_hip] >= 0 && m.rig_joint[r_hip] >= 0 &&
      m.rig_joint[head] >= 0) {
    Mat3 rig_basis, anat_basis;
    const Vec3 rig_mid = 0.5 * (rig_pos(l_hip) + rig_pos(r_hip));
    const Vec3 anat_mid = 0.5 * (info.zero[l_hip] + info.zero[r_hip]);
    if (!triad(rig_pos(l_hip) - rig_pos(r_hip), rig_pos(head) - rig_mid, rig_basis))
      return fail(ctx, "the rig's hips and head do not span a body frame (coincident joints?)");
    if (!triad(info.zero[l_hip] - info.zero[r_hip], info.zero[head] - anat_mid, anat_basis))
      return fail("skeleton", "the hips and head do not span a body frame");
    facing = anat_basis * glm::transpose(rig_basis);
  } else if (std::count(given.begin(), given.end(), 1) < ns) {
    return fail(ctx, "l_hip, r_hip and the head need rig joints to align the body's facing");
  }

  // Rest corrections C = A · F.
  for (int s = 0; s < ns; ++s) {
    const int r = m.rig_joint[s];
    if (given[s] || r < 0) continue;
    const Vec3 p = origin(rig.bind[r]);
    Mat3 a(1.0);
    const std::vector<int>& kids = info.children[s];
    if (s == 0) {
      // The pelvis keeps the rig's carriage: facing only.
    } else if (!kids.empty()) {
      int c = kids[0];
      for (int k : kids)
        if (glm::length(sk.offsets_per_height[k]) > glm::length(sk.offsets_per_height[c])) c = k;
      const Vec3 d_anat = sk.offsets_per_height[c];
      if (m.rig_joint[c] >= 0) {
        const Vec3 d_rig = facing * (rig_pos(c) - p);
        if (glm::length(d_rig) > 1e-9 && glm::length(d_anat) > 1e-12)
          a = swing(glm::normalize(d_rig), glm::normalize(d_anat), Vec3(0, 0, 1));
      }
    } else if (info.hand_site[s] >= 0) {
      if (rig.children[r].empty()) {
        m.rest_correction[s] = m.rest_correction[sk.parents[s]];  // the hand continues the forearm
        continue;
      }
      Vec3 mean(0.0);
      for (int k : rig.children[r]) mean += origin(rig.bind[k]);
      mean /= static_cast<double>(rig.children[r].size());
      const Vec3 d_rig = facing * (mean - p);
      const Vec3 d_anat = sk.sites[info.hand_site[s]].offset_per_height;
      if (glm::length(d_rig) > 1e-9 && glm::length(d_anat) > 1e-12)
        a = swing(glm::normalize(d_rig), glm::normalize(d_anat), Vec3(0, 0, 1));
    } else if (info.toe_site[s] >= 0) {
      // Feet rest flat: only the toe heading is aligned (about the vertical).
      Vec3 best(0.0);
      for (int k : rig.children[r]) {
        Vec3 d = facing * (origin(rig.bind[k]) - p);
        d.y = 0.0;
        if (glm::length(d) > glm::length(best)) best = d;
      }
      Vec3 t = sk.sites[info.toe_site[s]].offset_per_height;
      t.y = 0.0;
      if (glm::length(best) > 1e-9 && glm::length(t) > 1e-12)
        a = rotation_y(std::atan2(t.x, t.z) - std::atan2(best.x, best.z));
    }
    m.rest_correction[s] = a * facing;
  }
  for (int s = 0; s < ns; ++s)
    if (m.rig_joint[s] < 0) m.rest_correction[s] = Mat3(1.0);

  // Anchors: the rig parent, unless a mapped joint's rig parent chain does not contain the rig
  // joint of its skeleton parent (IK rigs); joints without a mapped ancestor follow the pelvis.
  m.bind_world = rig.bind;
  m.anchor.assign(nr, -1);
  m.anchor_from_joint.assign(nr, Mat4(1.0));
  m.zero_linear.assign(nr, Mat3(1.0));
  for (int r = 0; r < nr; ++r) {
    if (r == pelvis) continue;
    const int parent = mesh.joints[r].parent;
    const int s = m.sim_joint[r];
    int a = pelvis;
    if (s >= 0) {
      int rp = -1;
      for (int sp = sk.parents[s]; sp >= 0 && rp < 0; sp = sk.parents[sp]) rp = m.rig_joint[sp];
      if (parent >= 0 && (rp < 0 || rp == parent || is_ancestor(mesh, rp, parent)))
        a = parent;
      else if (rp >= 0)
        a = rp;
    } else {
      bool mapped_above = false;
      for (int j = parent; j >= 0 && !mapped_above; j = mesh.joints[j].parent)
        mapped_above = m.sim_joint[j] >= 0;
      if (mapped_above) a = parent;
    }
    m.anchor[r] = a;
    m.anchor_from_joint[r] = glm::inverse(rig.bind[a]) * rig.bind[r];
  }
  for (int r = 0; r < nr; ++r)
    if (m.sim_joint[r] >= 0)
      m.zero_linear[r] = m.rest_correction[m.sim_joint[r]] * Mat3(rig.bind[r]);

  // Evaluation order: breadth-first from the pelvis over the anchor tree; a joint not reached sits
  // on a cycle of anchors.
  std::vector<std::vector<int>> anchored(nr);
  for (int r = 0; r < nr; ++r)
    if (m.anchor[r] >= 0) anchored[m.anchor[r]].push_back(r);
  m.order.clear();
  m.order.reserve(nr);
  m.order.push_back(pelvis);
  for (std::size_t i = 0; i < m.order.size(); ++i)
    for (int k : anchored[m.order[i]]) m.order.push_back(k);
  if (static_cast<int>(m.order.size()) != nr) {
    std::vector<char> seen(nr, 0);
    for (int r : m.order) seen[r] = 1;
    int bad = 0;
    while (seen[bad]) ++bad;
    return fail(ctx + ": " + mesh.joints[bad].name,
                "the map contradicts the rig's hierarchy (a skeleton parent maps below its child)");
  }

  // Skeleton heights, the zero pose with the legs straightened, and the lift that keeps the
  // rig's ankles at their bind height.
  m.skeleton_parents = sk.parents;
  m.skeleton_offsets_per_height = sk.offsets_per_height;
  m.root_height_per_height = -info.min_site_y;
  double hip_y = 0.0;
  for (int h : info.hips) hip_y += info.zero[h].y;
  m.hip_height_per_height = info.hips.empty()
                                ? m.root_height_per_height
                                : hip_y / static_cast<double>(info.hips.size()) - info.min_site_y;
  m.pelvis_zero = origin(rig.bind[pelvis]);
  std::vector<Mat3> identity(ns, Mat3(1.0));
  std::vector<Mat4> zero(nr);
  pose_into(m, identity, m.pelvis_zero, zero);
  double lift = 0.0;
  int feet = 0;
  for (int f : info.feet)
    if (m.rig_joint[f] >= 0) {
      lift += origin(rig.bind[m.rig_joint[f]]).y - origin(zero[m.rig_joint[f]]).y;
      ++feet;
    }
  if (feet > 0) lift /= feet;
  m.pelvis_zero.y += lift;
  double rig_hip = 0.0;
  int hips = 0;
  for (int h : info.hips)
    if (m.rig_joint[h] >= 0) {
      rig_hip += origin(zero[m.rig_joint[h]]).y + lift;
      ++hips;
    }
  m.rig_hip_height = hips > 0 ? rig_hip / hips : m.pelvis_zero.y;
  if (!(m.rig_hip_height > 0.0))
    return fail(ctx, fmt::format("the rig's hips are {} above the ground (y = 0 at bind); set "
                                 "\"scale\" in a map file",
                                 m.rig_hip_height));

  // COCO joints and the head's surface points.
  constexpr std::array<const char*, 12> kCocoJoints = {
      "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist",
      "l_hip",      "r_hip",      "l_knee",  "r_knee",  "l_ankle", "r_ankle"};
  m.coco_joint.fill(-1);
  for (int i = 0; i < 12; ++i) m.coco_joint[5 + i] = sk.find(kCocoJoints[i]);
  head_points(m, mesh, sk, info, rig);
  return Ok{};
}

// ---------------------------------------------------------------------------------------------
// guess_map: names first, then structure.

std::vector<std::string> tokens(std::string_view name) {
  std::vector<std::string> out;
  std::string cur;
  auto alnum = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0; };
  auto upper = [](char c) { return std::isupper(static_cast<unsigned char>(c)) != 0; };
  auto lower = [](char c) { return std::islower(static_cast<unsigned char>(c)) != 0; };
  auto digit = [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; };
  for (std::size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    if (!alnum(c)) {
      if (!cur.empty()) out.push_back(std::move(cur));
      cur.clear();
      continue;
    }
    if (!cur.empty()) {
      const char prev = name[i - 1];
      const bool split = (lower(prev) && upper(c)) || (digit(prev) != digit(c)) ||
                         (upper(prev) && upper(c) && i + 1 < name.size() && lower(name[i + 1]));
      if (split) {
        out.push_back(std::move(cur));
        cur.clear();
      }
    }
    cur += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  if (!cur.empty()) out.push_back(std::move(cur));
  return out;
}

enum class Part {
  kNone,
  kHand,
  kPalm,
  kForearm,
  kUpperArm,
  kClavicle,
  kArm,
  kFoot,
  kShin,
  kThigh,
  kSidedHip,
  kLeg,
  kHead,
  kNeck,
};

struct NameClass {
  Part part = Part::kNone;
  int side = 0;  // +1 left, -1 right, 0 midline
};

NameClass classify(std::string_view name) {
  const std::vector<std::string> t = tokens(name);
  std::string flat;
  for (const std::string& s : t) flat += s;
  auto has = [&](std::initializer_list<std::string_view> words) {
    for (const std::string& s : t)
      for (std::string_view w : words)
        if (s == w) return true;
    return false;
  };
  auto starts = [&](std::initializer_list<std::string_view> words) {
    for (const std::string& s : t)
      for (std::string_view w : words)
        if (std::string_view(s).substr(0, w.size()) == w) return true;
    return false;
  };
  auto contains = [&](std::initializer_list<std::string_view> words) {
    for (std::string_view w : words)
      if (flat.find(w) != std::string::npos) return true;
    return false;
  };
  NameClass c;
  const bool left = has({"l", "left"});
  const bool right = has({"r", "right"});
  c.side = left == right ? 0 : (left ? 1 : -1);
  if (has({"end",   "nub",        "tip",     "top",    "twist", "roll",   "pole",   "target",
           "ik",    "ctrl",       "control", "eye",    "eyes",  "jaw",    "tongue", "teeth",
           "hair",  "tail",       "breast",  "weapon", "prop",  "helper", "socket", "corrective",
           "thumb", "index",      "middle",  "ring",   "pinky", "little", "finger", "fingers",
           "digit", "metacarpal", "toe",     "toes",   "ball"}) ||
      starts({"finger", "toe"}))
    return c;
  if (has({"palm"}))
    c.part = Part::kPalm;
  else if (has({"hand", "wrist"}))
    c.part = Part::kHand;
  else if (contains({"forearm", "lowerarm"}) || has({"elbow", "ulna", "radius"}))
    c.part = Part::kForearm;
  else if (contains({"upperarm", "uparm"}) || has({"shldr", "humerus", "bicep"}))
    c.part = Part::kUpperArm;
  else if (has({"clavicle", "collar", "shoulder", "clav"}))
    c.part = Part::kClavicle;
  else if (has({"arm"}))
    c.part = Part::kArm;
  else if (has({"foot", "ankle"}))
    c.part = Part::kFoot;
  else if (contains({"lowerleg"}) || has({"shin", "calf", "knee", "tibia", "crus"}))
    c.part = Part::kShin;
  else if (contains({"upleg", "upperleg"}) || has({"thigh", "femur"}))
    c.part = Part::kThigh;
  else if (has({"hip", "hips"}) && c.side != 0)
    c.part = Part::kSidedHip;
  else if (has({"leg"}))
    c.part = Part::kLeg;
  else if (has({"head", "skull", "skullbase", "cranium"}))
    c.part = Part::kHead;
  else if (has({"neck"}))
    c.part = Part::kNeck;
  if (c.side == 0 && c.part != Part::kHead && c.part != Part::kNeck) c.part = Part::kNone;
  if (c.side != 0 && (c.part == Part::kHead || c.part == Part::kNeck)) c.part = Part::kNone;
  return c;
}

// The 15 roles in the sim's H-Anim names.
constexpr std::array<const char*, 15> kRoles = {
    "sacroiliac", "vl5",   "skullbase", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow",
    "r_wrist",    "l_hip", "l_knee",    "l_ankle",    "r_hip",   "r_knee",  "r_ankle"};
enum Role {
  kSacro,
  kVl5,
  kSkull,
  kLSh,
  kLEl,
  kLWr,
  kRSh,
  kREl,
  kRWr,
  kLHip,
  kLKn,
  kLAn,
  kRHip,
  kRKn,
  kRAn
};

using Roles = std::array<int, 15>;

int lowest_common_ancestor(const SkinnedMesh& mesh, int a, int b) {
  std::vector<char> up(mesh.joints.size(), 0);
  for (int j = a; j >= 0; j = mesh.joints[j].parent) up[j] = 1;
  for (int j = b; j >= 0; j = mesh.joints[j].parent)
    if (up[j]) return j;
  return -1;
}

// The child of `top` on the way down to `joint` (-1 if `joint` is not below `top`).
int child_toward(const SkinnedMesh& mesh, int top, int joint) {
  for (int j = joint; j >= 0; j = mesh.joints[j].parent)
    if (mesh.joints[j].parent == top) return j;
  return -1;
}

Roles guess_by_name(const SkinnedMesh& mesh, const RigInfo& rig) {
  Roles out;
  out.fill(-1);
  const int n = static_cast<int>(mesh.joints.size());
  std::vector<NameClass> cls(n);
  for (int r = 0; r < n; ++r) cls[r] = classify(mesh.joints[r].name);
  // Joints of one part and side, shallowest first.
  auto list = [&](Part p, int side) {
    std::vector<int> v;
    for (int r = 0; r < n; ++r)
      if (cls[r].part == p && cls[r].side == side) v.push_back(r);
    std::stable_sort(v.begin(), v.end(), [&](int a, int b) { return rig.depth[a] < rig.depth[b]; });
    return v;
  };
  auto first = [](const std::vector<int>& v) { return v.empty() ? -1 : v[0]; };
  auto below = [&](int joint, int top) {
    return joint >= 0 && top >= 0 && is_ancestor(mesh, top, joint);
  };
  for (int side : {1, -1}) {
    const bool l = side > 0;
    // Arm.
    const std::vector<int> generic = list(Part::kArm, side);
    int upper = first(list(Part::kUpperArm, side));
    int elbow = first(list(Part::kForearm, side));
    int wrist = first(list(Part::kHand, side));
    if (upper < 0 && !generic.empty()) {
      upper = generic[0];
      if (elbow < 0 && generic.size() >= 2) elbow = generic[1];
      if (wrist < 0 && generic.size() >= 3 && elbow == generic[1]) wrist = generic[2];
    }
    if (upper < 0 && elbow >= 0) {
      const std::vector<int> clav = list(Part::kClavicle, side);
      for (int c : clav)
        if (mesh.joints[elbow].parent == c) upper = c;
    }
    if (wrist < 0) wrist = first(list(Part::kPalm, side));
    if (below(elbow, upper) && below(wrist, elbow)) {
      out[l ? kLSh : kRSh] = upper;
      out[l ? kLEl : kREl] = elbow;
      out[l ? kLWr : kRWr] = wrist;
    }
    // Leg.
    const std::vector<int> legs = list(Part::kLeg, side);
    int hip = first(list(Part::kThigh, side));
    if (hip < 0) hip = first(list(Part::kSidedHip, side));
    if (hip < 0) hip = first(legs);
    int knee = first(list(Part::kShin, side));
    if (knee < 0)
      for (int g : legs)
        if (knee < 0 && below(g, hip)) knee = g;
    int ankle = first(list(Part::kFoot, side));
    if (ankle < 0)
      for (int g : legs)
        if (ankle < 0 && below(g, knee)) ankle = g;
    if (below(knee, hip) && ankle >= 0) {
      out[l ? kLHip : kRHip] = hip;
      out[l ? kLKn : kRKn] = knee;
      out[l ? kLAn : kRAn] = ankle;
    }
  }
  // Midline.
  int head = first(list(Part::kHead, 0));
  if (head < 0) {
    const std::vector<int> necks = list(Part::kNeck, 0);
    if (!necks.empty()) head = necks.back();  // CesiumMan: neck_joint_2 is the head
  }
  if (out[kLHip] >= 0 && out[kRHip] >= 0) {
    const int pelvis = lowest_common_ancestor(mesh, out[kLHip], out[kRHip]);
    if (pelvis >= 0 && head >= 0 && head != pelvis) {
      const int vl5 = child_toward(mesh, pelvis, head);
      if (vl5 >= 0 && vl5 != head) {
        out[kSacro] = pelvis;
        out[kVl5] = vl5;
        out[kSkull] = head;
      }
    }
  }
  return out;
}

// The structural guess for rigs whose names say nothing (RiggedFigure).
Roles guess_by_structure(const SkinnedMesh& mesh, const RigInfo& rig, std::string& why) {
  Roles out;
  out.fill(-1);
  const int n = static_cast<int>(mesh.joints.size());
  std::vector<Vec3> p(n);
  for (int r = 0; r < n; ++r) p[r] = origin(rig.bind[r]);
  double y_min = std::numeric_limits<double>::infinity();
  double y_max = -y_min;
  for (const Vec3& q : p) {
    y_min = std::min(y_min, q.y);
    y_max = std::max(y_max, q.y);
  }
  double top = y_max;
  for (const Vec3f& v : mesh.positions) {
    const Vec3 w = Vec3(mesh.world_from_mesh * glm::dvec4(Vec3(v), 1.0));
    top = std::max(top, w.y);
    y_min = std::min(y_min, w.y);
  }
  const double height = std::max(top, y_max) - y_min;
  if (!(height > 0.0)) {
    why = "the rig has no vertical extent";
    return out;
  }
  // Extent of every subtree (children after parents, so accumulate backwards).
  std::vector<double> sub_min(n), sub_max(n);
  for (int r = 0; r < n; ++r) sub_min[r] = sub_max[r] = p[r].y;
  for (int r = n - 1; r >= 0; --r)
    if (int q = mesh.joints[r].parent; q >= 0) {
      sub_min[q] = std::min(sub_min[q], sub_min[r]);
      sub_max[q] = std::max(sub_max[q], sub_max[r]);
    }
  auto deepest_leaf = [&](int start, auto score) {  // the joint of the subtree maximising score
    int best = start;
    for (int r = start; r < n; ++r)
      if ((r == start || is_ancestor(mesh, start, r)) && score(r) > score(best)) best = r;
    return best;
  };
  auto path = [&](int top_joint, int bottom) {  // top_joint … bottom
    std::vector<int> v;
    for (int j = bottom; j >= 0 && j != top_joint; j = mesh.joints[j].parent) v.push_back(j);
    v.push_back(top_joint);
    std::reverse(v.begin(), v.end());
    return v;
  };
  // The two consecutive longest segments of a path: (start, middle, end) joints.
  auto limb = [&](const std::vector<int>& v, int& a, int& b, int& c) {
    double best = -1.0;
    for (std::size_t i = 2; i + 1 < v.size(); ++i) {
      const double len = glm::length(p[v[i]] - p[v[i - 1]]) + glm::length(p[v[i + 1]] - p[v[i]]);
      if (len > best) {
        best = len;
        a = v[i - 1];
        b = v[i];
        c = v[i + 1];
      }
    }
    return best > 0.0;
  };
  // Pelvis: the shallowest joint with two subtrees reaching far below it and one above.
  int pelvis = -1;
  std::vector<int> legs;
  int spine = -1;
  std::vector<int> by_depth(n);
  for (int r = 0; r < n; ++r) by_depth[r] = r;
  std::stable_sort(by_depth.begin(), by_depth.end(),
                   [&](int a, int b) { return rig.depth[a] < rig.depth[b]; });
  for (int r : by_depth) {
    if (pelvis >= 0) break;
    std::vector<int> down;
    int up = -1;
    for (int c : rig.children[r]) {
      if (sub_min[c] < p[r].y - 0.25 * height) down.push_back(c);
      if (sub_max[c] > p[r].y + 0.1 * height && (up < 0 || sub_max[c] > sub_max[up])) up = c;
    }
    if (down.size() >= 2 && up >= 0) {
      std::stable_sort(down.begin(), down.end(),
                       [&](int a, int b) { return sub_min[a] < sub_min[b]; });
      pelvis = r;
      legs = {down[0], down[1]};
      spine = up;
    }
  }
  if (pelvis < 0) {
    why = "no joint with two legs below it and a spine above";
    return out;
  }
  // Chest: the shallowest joint of the spine with two lateral subtrees.
  int chest = -1;
  std::vector<int> arms;
  int neck = -1;
  for (int r : by_depth) {
    if (chest >= 0) break;
    if (r != spine && !is_ancestor(mesh, spine, r)) continue;
    std::vector<std::pair<double, int>> lateral;
    for (int c : rig.children[r]) {
      const int far = deepest_leaf(c, [&](int j) {
        const Vec3 d = p[j] - p[r];
        return std::hypot(d.x, d.z);
      });
      const Vec3 d = p[far] - p[r];
      lateral.emplace_back(std::hypot(d.x, d.z), c);
    }
    std::stable_sort(lateral.begin(), lateral.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    if (lateral.size() >= 3 && lateral[1].first > 0.06 * height) {
      chest = r;
      arms = {lateral[0].second, lateral[1].second};
      for (int c : rig.children[r])
        if (c != arms[0] && c != arms[1] && (neck < 0 || sub_max[c] > sub_max[neck])) neck = c;
    }
  }
  if (chest < 0 || neck < 0) {
    why = "no chest joint with two arms and a neck";
    return out;
  }
  // Forward from the feet (ankle → farthest child), else +Z; left = up × forward.
  std::array<std::array<int, 3>, 2> leg_roles{}, arm_roles{};
  for (int i = 0; i < 2; ++i) {
    const int low = deepest_leaf(legs[i], [&](int j) { return -p[j].y; });
    if (!limb(path(pelvis, low), leg_roles[i][0], leg_roles[i][1], leg_roles[i][2])) {
      why = "a leg has fewer than three joints";
      return out;
    }
    const int far = deepest_leaf(arms[i], [&](int j) { return glm::length(p[j] - p[chest]); });
    if (!limb(path(chest, far), arm_roles[i][0], arm_roles[i][1], arm_roles[i][2])) {
      why = "an arm has fewer than three joints";
      return out;
    }
  }
  Vec3 forward(0.0);
  for (int i = 0; i < 2; ++i) {
    const int ankle = leg_roles[i][2];
    Vec3 best(0.0);
    for (int c : rig.children[ankle]) {
      Vec3 d = p[c] - p[ankle];
      d.y = 0.0;
      if (glm::length(d) > glm::length(best)) best = d;
    }
    forward += best;
  }
  if (glm::length(forward) < 0.02 * height) forward = Vec3(0, 0, 1);
  const Vec3 left = glm::cross(Vec3(0, 1, 0), glm::normalize(forward));
  const int ll = glm::dot(p[leg_roles[0][0]], left) >= glm::dot(p[leg_roles[1][0]], left) ? 0 : 1;
  const int la = glm::dot(p[arm_roles[0][0]], left) >= glm::dot(p[arm_roles[1][0]], left) ? 0 : 1;
  out[kLHip] = leg_roles[ll][0];
  out[kLKn] = leg_roles[ll][1];
  out[kLAn] = leg_roles[ll][2];
  out[kRHip] = leg_roles[1 - ll][0];
  out[kRKn] = leg_roles[1 - ll][1];
  out[kRAn] = leg_roles[1 - ll][2];
  out[kLSh] = arm_roles[la][0];
  out[kLEl] = arm_roles[la][1];
  out[kLWr] = arm_roles[la][2];
  out[kRSh] = arm_roles[1 - la][0];
  out[kREl] = arm_roles[1 - la][1];
  out[kRWr] = arm_roles[1 - la][2];
  // Head: the neck path's joint nearest 40% of the way from the shoulders to the top (the sim's
  // skullbase sits there: shoulders 0.818, skullbase 0.89, head top 1.0 of the stature).
  const std::vector<int> neck_path = path(chest, deepest_leaf(neck, [&](int j) { return p[j].y; }));
  const double shoulders = 0.5 * (p[out[kLSh]].y + p[out[kRSh]].y);
  const double target = shoulders + 0.4 * (top - shoulders);
  int head = neck_path[1];
  for (std::size_t i = 1; i < neck_path.size(); ++i)
    if (std::abs(p[neck_path[i]].y - target) < std::abs(p[head].y - target)) head = neck_path[i];
  out[kSacro] = pelvis;
  out[kVl5] = spine;
  out[kSkull] = head;
  if (spine == head) out[kVl5] = -1;
  return out;
}

Result<RetargetMap> map_from_roles(const Roles& roles, const SkinnedMesh& mesh, const Skeleton& sk,
                                   std::string source) {
  RetargetMap m;
  m.rig_joint.assign(sk.size(), -1);
  std::string missing;
  for (int s = 0; s < sk.size(); ++s) {
    int role = -1;
    for (int i = 0; i < 15; ++i)
      if (sk.names[s] == kRoles[i]) role = i;
    m.rig_joint[s] = role >= 0 ? roles[role] : -1;
    if (m.rig_joint[s] < 0) missing += (missing.empty() ? "" : ", ") + sk.names[s];
  }
  if (!missing.empty()) return fail("", "unmatched sim joints: " + missing);
  m.source = std::move(source);
  std::vector<char> given(sk.size(), 0);
  if (Status st = finalize(m, mesh, sk, given, "guess_map: " + mesh.name); !st.ok())
    return st.error();
  return m;
}

}  // namespace

// -----------------------------------------------------------------------------------------------

double RetargetMap::scale_for(double height_m) const {
  if (scale > 0.0) return scale;
  return rig_hip_height / (hip_height_per_height * height_m);
}

Result<RetargetMap> identity_map(const SkinnedMesh& mesh, const Skeleton& skeleton) {
  if (Status st = skeleton.validate(); !st.ok()) return st.error();
  RetargetMap m;
  m.source = "identity";
  m.rig_joint.assign(skeleton.size(), -1);
  std::string missing;
  for (int s = 0; s < skeleton.size(); ++s) {
    for (int r = 0; r < static_cast<int>(mesh.joints.size()); ++r)
      if (mesh.joints[r].name == skeleton.names[s]) m.rig_joint[s] = r;
    if (m.rig_joint[s] < 0) missing += (missing.empty() ? "" : ", ") + skeleton.names[s];
  }
  if (!missing.empty()) return fail("identity_map: " + mesh.name, "no rig joint named " + missing);
  std::vector<char> given(skeleton.size(), 0);
  if (Status st = finalize(m, mesh, skeleton, given, "identity_map: " + mesh.name); !st.ok())
    return st.error();
  return m;
}

Result<RetargetMap> guess_map(const SkinnedMesh& mesh, const Skeleton& skeleton) {
  if (Status st = skeleton.validate(); !st.ok()) return st.error();
  Result<RigInfo> rig = rig_info(mesh, "guess_map: " + mesh.name);
  if (!rig.ok()) return rig.error();
  Result<RetargetMap> by_name = map_from_roles(guess_by_name(mesh, *rig), mesh, skeleton, "guess");
  if (by_name.ok()) return by_name;
  std::string why;
  const Roles structure = guess_by_structure(mesh, *rig, why);
  Result<RetargetMap> by_structure =
      why.empty() ? map_from_roles(structure, mesh, skeleton, "guess (structure)")
                  : Result<RetargetMap>(fail("", why));
  if (by_structure.ok()) return by_structure;
  return fail("guess_map: " + mesh.name,
              fmt::format("by name: {}; by structure: {}", by_name.error().what(),
                          by_structure.error().what()));
}

Result<RetargetMap> load_map(const std::filesystem::path& path, const SkinnedMesh& mesh,
                             const Skeleton& skeleton) {
  const std::string file = path.string();
  if (Status st = skeleton.validate(); !st.ok()) return st.error();
  Result<std::string> text = read_file(path);
  if (!text.ok()) return text.error();
  Result<json> parsed = parse_json(*text, file);
  if (!parsed.ok()) return parsed.error();
  const json& j = *parsed;
  if (!j.is_object()) return fail(file, "expected a JSON object at the top level");
  for (auto it = j.begin(); it != j.end(); ++it)
    if (it.key() != "format" && it.key() != "version" && it.key() != "joints" &&
        it.key() != "rest_corrections" && it.key() != "scale" && it.key() != "description")
      return fail(file + ": " + it.key(), "unknown key");
  if (!j.contains("format") || !j["format"].is_string() ||
      j["format"].get<std::string>() != "actionfarm.retarget")
    return fail(file + ": format", "expected \"actionfarm.retarget\"");
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"].get<int>() != 1)
    return fail(file + ": version",
                fmt::format("expected 1, got {}", j.value("version", json()).dump()));
  if (j.contains("description") && !j["description"].is_string())
    return fail(file + ": description", "expected a string");
  if (!j.contains("joints") || !j["joints"].is_object())
    return fail(file + ": joints", "expected an object {sim joint: rig joint}");

  RetargetMap m;
  m.source = file;
  m.rig_joint.assign(skeleton.size(), -1);
  const json& joints = j["joints"];
  for (auto it = joints.begin(); it != joints.end(); ++it)
    if (skeleton.find(it.key()) < 0)
      return fail(file + ": joints." + it.key(), "not a joint of the skeleton");
  const int nr = static_cast<int>(mesh.joints.size());
  for (int s = 0; s < skeleton.size(); ++s) {
    const std::string ctx = file + ": joints." + skeleton.names[s];
    if (!joints.contains(skeleton.names[s]))
      return fail(file + ": joints",
                  "missing sim joint " + skeleton.names[s] + " (give a rig joint name or null)");
    const json& v = joints[skeleton.names[s]];
    if (v.is_null()) continue;
    if (!v.is_string()) return fail(ctx, "expected a rig joint name, \"#<index>\" or null");
    const std::string name = v.get<std::string>();
    int found = -1;
    if (name.size() > 1 && name[0] == '#' && std::all_of(name.begin() + 1, name.end(), [](char c) {
          return std::isdigit(static_cast<unsigned char>(c)) != 0;
        })) {
      const long idx = std::strtol(name.c_str() + 1, nullptr, 10);
      if (idx >= nr)
        return fail(ctx, fmt::format("rig joint {} out of range (the skin has {})", name, nr));
      found = static_cast<int>(idx);
    } else {
      for (int r = 0; r < nr; ++r)
        if (mesh.joints[r].name == name) {
          if (found >= 0) return fail(ctx, "rig joint name \"" + name + "\" is ambiguous");
          found = r;
        }
      if (found < 0) return fail(ctx, "no rig joint named \"" + name + "\"");
    }
    m.rig_joint[s] = found;
  }
  if (m.rig_joint[0] < 0)
    return fail(file + ": joints." + skeleton.names[0], "the skeleton root needs a rig joint");

  std::vector<char> given(skeleton.size(), 0);
  std::vector<Mat3> corrections(skeleton.size(), Mat3(1.0));
  if (j.contains("rest_corrections")) {
    const json& rc = j["rest_corrections"];
    if (!rc.is_object()) return fail(file + ": rest_corrections", "expected an object");
    for (auto it = rc.begin(); it != rc.end(); ++it) {
      const std::string ctx = file + ": rest_corrections." + it.key();
      const int s = skeleton.find(it.key());
      if (s < 0) return fail(ctx, "not a joint of the skeleton");
      const json& q = it.value();
      if (!q.is_array() || q.size() != 4 ||
          !std::all_of(q.begin(), q.end(), [](const json& x) { return x.is_number(); }))
        return fail(ctx, "expected a quaternion [w, x, y, z]");
      glm::dquat quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                      q[3].get<double>());
      const double len = glm::length(quat);
      if (!std::isfinite(len) || std::abs(len - 1.0) > 1e-3)
        return fail(ctx, fmt::format("|q| = {} is not a unit quaternion", len));
      corrections[s] = glm::mat3_cast(quat / len);
      given[s] = 1;
    }
  }
  if (j.contains("scale")) {
    if (!j["scale"].is_number() || !(j["scale"].get<double>() > 0.0) ||
        !std::isfinite(j["scale"].get<double>()))
      return fail(file + ": scale", "expected a number > 0 (rig units per sim metre)");
    m.scale = j["scale"].get<double>();
  }
  m.rest_correction = corrections;
  if (Status st = finalize(m, mesh, skeleton, given, file); !st.ok()) return st.error();
  return m;
}

// -----------------------------------------------------------------------------------------------

Status PoseJob::validate() const {
  if (mesh == nullptr) return fail("PoseJob.mesh", "is null");
  if (map == nullptr) return fail("PoseJob.map", "is null");
  if (pose == nullptr) return fail("PoseJob.pose", "is null");
  const std::size_t n = mesh->joints.size();
  if (map->sim_joint.size() != n || map->anchor.size() != n || map->anchor_from_joint.size() != n ||
      map->zero_linear.size() != n || map->order.size() != n)
    return fail("PoseJob.map",
                fmt::format("built for {} rig joints, the mesh has {}", map->sim_joint.size(), n));
  if (map->rest_correction.size() != map->rig_joint.size() ||
      map->skeleton_parents.size() != map->rig_joint.size())
    return fail("PoseJob.map", "not finalised (built by identity_map, guess_map or load_map?)");
  if (pose->world_rotations.size() != map->rig_joint.size())
    return fail("PoseJob.pose.world_rotations",
                fmt::format("{} rotations for a skeleton of {} joints",
                            pose->world_rotations.size(), map->rig_joint.size()));
  if (!(pose->height_m > 0.0) || !std::isfinite(pose->height_m))
    return fail("PoseJob.pose.height_m", fmt::format("{} is not > 0", pose->height_m));
  if (!finite(pose->root_position_m)) return fail("PoseJob.pose.root_position_m", "not finite");
  for (std::size_t s = 0; s < pose->world_rotations.size(); ++s)
    if (!finite(pose->world_rotations[s]))
      return fail(fmt::format("PoseJob.pose.world_rotations[{}]", s), "not finite");
  if (out_joint_world.size() != n)
    return fail("PoseJob.out_joint_world",
                fmt::format("{} entries, need {}", out_joint_world.size(), n));
  if (out_skin.size() != n)
    return fail("PoseJob.out_skin", fmt::format("{} entries, need {}", out_skin.size(), n));
  return Ok{};
}

void PoseJob::run() const {
  pose_into(*map, pose->world_rotations, pelvis_target(*map, *pose), out_joint_world);
  for (std::size_t r = 0; r < mesh->joints.size(); ++r)
    out_skin[r] = out_joint_world[r] * mesh->joints[r].inverse_bind;
}

GroundTruth ground_truth(const SkinnedMesh& mesh, const RetargetMap& map,
                         const AnatomicalPose& pose, std::span<const Mat4> joint_world) {
  const std::size_t ns = map.rig_joint.size();
  FARM_CHECK(joint_world.size() == mesh.joints.size() && pose.world_rotations.size() == ns &&
                 map.skeleton_parents.size() == ns,
             fmt::format("ground_truth: {} joint transforms for {} rig joints, {} rotations for {} "
                         "skeleton joints",
                         joint_world.size(), mesh.joints.size(), pose.world_rotations.size(), ns));
  GroundTruth gt;
  gt.joints_world.resize(ns);
  gt.rotations = pose.world_rotations;
  const double stature = map.scale_for(pose.height_m) * pose.height_m;
  for (std::size_t s = 0; s < ns; ++s) {
    const int r = map.rig_joint[s];
    const int parent = map.skeleton_parents[s];
    if (r >= 0)
      gt.joints_world[s] = origin(joint_world[r]);
    else if (parent >= 0)
      gt.joints_world[s] =
          gt.joints_world[parent] +
          pose.world_rotations[parent] * (map.skeleton_offsets_per_height[s] * stature);
  }
  if (map.head_joint >= 0) {
    const Vec3 base = gt.joints_world[map.head_joint];
    const Mat3& rot = pose.world_rotations[map.head_joint];
    gt.head_top = base + rot * map.head_points[0];
    for (int i = 0; i < 5; ++i) gt.coco[i] = base + rot * map.head_points[i + 1];
  }
  for (int i = 5; i < 17; ++i)
    if (map.coco_joint[i] >= 0) gt.coco[i] = gt.joints_world[map.coco_joint[i]];
  return gt;
}

}  // namespace farm::skin
