#include <farm/sim/skeleton.h>

#include <algorithm>
#include <array>
#include <string>

#include <fmt/format.h>
#include <glm/gtc/matrix_transform.hpp>

namespace farm::sim {
namespace {

// Segment proportions from Drillis & Contini (1966) as tabulated in D. A. Winter, "Biomechanics
// and Motor Control of Human Movement", 4th ed., Fig. 4.1 (fractions of standing height H):
// shoulder 0.818, elbow 0.630, wrist 0.485, hip (greater trochanter) 0.530, knee 0.285,
// ankle 0.039, shoulder width 0.259, hip width 0.191, foot length 0.152, hand length 0.108.
// clang-format off
constexpr std::array<JointInfo, kJointCount> kJoints{{
    // name          parent  offset from parent (×H)      first_dof dof_count
    {"sacroiliac",   -1, {0.0,    0.530,  0.0},    -1, 0},
    {"vl5",           0, {0.0,    0.050, -0.010},   0, 3},
    {"skullbase",     1, {0.0,    0.310,  0.010},   6, 1},
    {"l_shoulder",    1, {0.1295, 0.238,  0.0},     3, 3},
    {"l_elbow",       3, {0.0,   -0.188,  0.0},     7, 1},
    {"l_wrist",       4, {0.0,   -0.145,  0.0},    -1, 0},
    {"r_shoulder",    1, {-0.1295, 0.238, 0.0},     8, 3},
    {"r_elbow",       6, {0.0,   -0.188,  0.0},    11, 1},
    {"r_wrist",       7, {0.0,   -0.145,  0.0},    -1, 0},
    {"l_hip",         0, {0.052, -0.020,  0.0},    12, 3},
    {"l_knee",        9, {0.0,   -0.225,  0.0},    15, 1},
    {"l_ankle",      10, {0.0,   -0.246,  0.0},    16, 1},
    {"r_hip",         0, {-0.052, -0.020, 0.0},    17, 3},
    {"r_knee",       12, {0.0,   -0.225,  0.0},    20, 1},
    {"r_ankle",      13, {0.0,   -0.246,  0.0},    21, 1},
}};

// Ranges of motion: American Academy of Orthopaedic Surgeons, "Joint Motion: Method of Measuring
// and Recording" (1965), as tabulated in Norkin & White, "Measurement of Joint Motion", 5th ed.,
// except knee flexion and ankle dorsiflexion, whose AAOS values (135°, 20°) are active,
// non-weight-bearing ranges: loaded, in a deep squat or a lunge, people reach about 150° and 35°
// (Hemmerich et al., "Hip, knee, and ankle kinematics of high range of motion activities of daily
// living", J. Orthop. Res. 2006), and the dev set's squats and sit-downs do.
constexpr std::array<DofInfo, kDofCount> kDofs{{
    // name                    joint axis     sign  min    max    positive
    {"vl5.flexion",             1, Axis::kX, +1, -25,   80, "trunk bends forward"},
    {"vl5.lateral",             1, Axis::kZ, -1, -35,   35, "trunk bends to its left"},
    {"vl5.rotation",            1, Axis::kY, +1, -45,   45, "trunk turns to its left"},
    {"l_shoulder.flexion",      3, Axis::kX, -1, -60,  180, "arm forward and up"},
    {"l_shoulder.abduction",    3, Axis::kZ, +1, -30,  180, "arm out to the side"},
    {"l_shoulder.rotation",     3, Axis::kY, -1, -90,   70, "internal rotation"},
    {"skullbase.flexion",       2, Axis::kX, +1, -55,   45, "head nods forward"},
    {"l_elbow.flexion",         4, Axis::kX, -1,   0,  150, "forearm forward and up"},
    {"r_shoulder.flexion",      6, Axis::kX, -1, -60,  180, "arm forward and up"},
    {"r_shoulder.abduction",    6, Axis::kZ, -1, -30,  180, "arm out to the side"},
    {"r_shoulder.rotation",     6, Axis::kY, +1, -90,   70, "internal rotation"},
    {"r_elbow.flexion",         7, Axis::kX, -1,   0,  150, "forearm forward and up"},
    {"l_hip.flexion",           9, Axis::kX, -1, -30,  120, "thigh forward"},
    {"l_hip.abduction",         9, Axis::kZ, +1, -30,   45, "thigh out to the side"},
    {"l_hip.rotation",          9, Axis::kY, -1, -45,   45, "internal rotation"},
    {"l_knee.flexion",         10, Axis::kX, +1,   0,  150, "shank backward"},
    {"l_ankle.flexion",        11, Axis::kX, -1, -50,   35, "dorsiflexion (toes up)"},
    {"r_hip.flexion",          12, Axis::kX, -1, -30,  120, "thigh forward"},
    {"r_hip.abduction",        12, Axis::kZ, -1, -30,   45, "thigh out to the side"},
    {"r_hip.rotation",         12, Axis::kY, +1, -45,   45, "internal rotation"},
    {"r_knee.flexion",         13, Axis::kX, +1,   0,  150, "shank backward"},
    {"r_ankle.flexion",        14, Axis::kX, -1, -50,   35, "dorsiflexion (toes up)"},
}};
// clang-format on

constexpr std::array<FootPoint, 4> kFootPoints{{
    {11, {0.0, -0.039, -0.035}},  // left heel
    {11, {0.0, -0.039, 0.117}},   // left toe
    {14, {0.0, -0.039, -0.035}},  // right heel
    {14, {0.0, -0.039, 0.117}},   // right toe
}};

constexpr std::array<FootPoint, 5> kEndSites{{
    {2, {0.0, 0.110, 0.020}},    // head top
    {5, {0.0, -0.108, 0.0}},     // left hand
    {8, {0.0, -0.108, 0.0}},     // right hand
    {11, {0.0, -0.039, 0.117}},  // left toe
    {14, {0.0, -0.039, 0.117}},  // right toe
}};

constexpr std::array<int, 4> kLArm{3, 4, 5, 7};
constexpr std::array<int, 4> kRArm{8, 9, 10, 11};
constexpr std::array<int, 5> kLLeg{12, 13, 14, 15, 16};
constexpr std::array<int, 5> kRLeg{17, 18, 19, 20, 21};
constexpr std::array<int, 3> kTorso{0, 1, 2};
constexpr std::array<int, 1> kHead{6};
constexpr std::array<int, 8> kArms{3, 4, 5, 7, 8, 9, 10, 11};
constexpr std::array<int, 10> kLegs{12, 13, 14, 15, 16, 17, 18, 19, 20, 21};
constexpr std::array<int, 22> kBody{0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  10,
                                    11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21};
constexpr std::array<std::string_view, 9> kGroupNames{"l_arm", "r_arm", "l_leg", "r_leg", "torso",
                                                      "head",  "arms",  "legs",  "body"};

Vec3 axis_vector(Axis a) {
  switch (a) {
    case Axis::kX:
      return {1, 0, 0};
    case Axis::kY:
      return {0, 1, 0};
    case Axis::kZ:
      return {0, 0, 1};
  }
  return {1, 0, 0};
}

Mat3 axis_rotation(const Vec3& axis, double angle_rad) {
  return Mat3(glm::rotate(Mat4(1.0), angle_rad, axis));
}

}  // namespace

std::span<const JointInfo, kJointCount> joints() { return kJoints; }
std::span<const DofInfo, kDofCount> dofs() { return kDofs; }
std::span<const FootPoint, 4> foot_points() { return kFootPoints; }
std::span<const FootPoint, 5> end_sites() { return kEndSites; }

int find_joint(std::string_view name) {
  for (int j = 0; j < kJointCount; ++j)
    if (kJoints[j].name == name) return j;
  return -1;
}

int find_dof(std::string_view name) {
  for (int d = 0; d < kDofCount; ++d)
    if (kDofs[d].name == name) return d;
  return -1;
}

std::optional<Error> check_dof_range(int dof, double deg, const std::string& context,
                                     double slack_deg) {
  const DofInfo& info = kDofs[dof];
  if (deg >= info.min_deg - slack_deg && deg <= info.max_deg + slack_deg) return std::nullopt;
  return fail(context, fmt::format("{} = {:g} deg is outside its range [{:g}, {:g}] deg", info.name,
                                   deg, info.min_deg, info.max_deg));
}

int mirror_dof(int dof) {
  std::string_view n = kDofs[dof].name;
  if (n.size() < 2 || n[1] != '_' || (n[0] != 'l' && n[0] != 'r')) return dof;
  char other[64];
  std::size_t len = std::min<std::size_t>(n.size(), sizeof other);
  std::copy_n(n.data(), len, other);
  other[0] = n[0] == 'l' ? 'r' : 'l';
  return find_dof(std::string_view(other, len));
}

int leg_chain_hip(int dof) {
  static const std::array<int, kDofCount> hip = [] {
    std::array<int, kDofCount> h;
    h.fill(-1);
    for (const char* side : {"l", "r"}) {
      const std::string s(side);
      const int flexion = find_dof(s + "_hip.flexion");
      h[static_cast<std::size_t>(find_dof(s + "_knee.flexion"))] = flexion;
      h[static_cast<std::size_t>(find_dof(s + "_ankle.flexion"))] = flexion;
    }
    return h;
  }();
  return dof >= 0 && dof < kDofCount ? hip[static_cast<std::size_t>(dof)] : -1;
}

std::span<const int> dof_group(std::string_view name) {
  if (name == "l_arm") return kLArm;
  if (name == "r_arm") return kRArm;
  if (name == "l_leg") return kLLeg;
  if (name == "r_leg") return kRLeg;
  if (name == "torso") return kTorso;
  if (name == "head") return kHead;
  if (name == "arms") return kArms;
  if (name == "legs") return kLegs;
  if (name == "body") return kBody;
  return {};
}

std::span<const std::string_view> dof_group_names() { return kGroupNames; }

bool is_connected_limb(std::span<const int> dof_indices) {
  std::array<bool, kJointCount> used{};
  int count = 0;
  for (int d : dof_indices) {
    if (d < 0 || d >= kDofCount) return false;
    int j = kDofs[d].joint;
    if (!used[j]) ++count;
    used[j] = true;
  }
  if (count < 2) return false;
  // Connected iff exactly one used joint has no used parent.
  int roots = 0;
  for (int j = 0; j < kJointCount; ++j)
    if (used[j] && (kJoints[j].parent < 0 || !used[kJoints[j].parent])) ++roots;
  return roots == 1;
}

Mat3 joint_local_rotation(int joint, std::span<const double, kDofCount> angles_deg) {
  Mat3 r(1.0);
  const JointInfo& j = kJoints[joint];
  for (int k = 0; k < j.dof_count; ++k) {
    const DofInfo& d = kDofs[j.first_dof + k];
    r = r * axis_rotation(axis_vector(d.axis) * d.sign, deg_to_rad(angles_deg[j.first_dof + k]));
  }
  return r;
}

Mat3 pelvis_rotation(const RootState& root) {
  Mat3 r = axis_rotation({0, 1, 0}, deg_to_rad(root.yaw_deg + root.rotation_deg));
  // Exact identity when the pelvis is level keeps clips without pelvis motion bit-identical.
  if (root.tilt_deg != 0.0) r = r * axis_rotation({1, 0, 0}, deg_to_rad(root.tilt_deg));
  if (root.obliquity_deg != 0.0) r = r * axis_rotation({0, 0, 1}, deg_to_rad(root.obliquity_deg));
  return r;
}

void FkJob::run() const {
  Mat3 root_rot = pelvis_rotation(root);
  for (int j = 0; j < kJointCount; ++j) {
    const JointInfo& info = kJoints[j];
    Mat3 local = joint_local_rotation(j, angles_deg);
    if (info.parent < 0) {
      out_rotations[j] = root_rot * local;
      out_positions_m[j] = root.position_m;
    } else {
      out_rotations[j] = out_rotations[info.parent] * local;
      out_positions_m[j] = out_positions_m[info.parent] +
                           out_rotations[info.parent] * (info.offset_per_height * height_m);
    }
  }
}

void FkJob::foot_positions(std::span<Vec3, 4> out) const {
  for (int i = 0; i < 4; ++i) {
    const FootPoint& p = kFootPoints[i];
    out[i] = out_positions_m[p.joint] + out_rotations[p.joint] * (p.offset_per_height * height_m);
  }
}

double lowest_foot_height_m(std::span<const double, kDofCount> angles_deg, double height_m,
                            const RootState& pelvis) {
  std::array<Vec3, kJointCount> pos;
  std::array<Mat3, kJointCount> rot;
  RootState level;
  level.tilt_deg = pelvis.tilt_deg;
  level.obliquity_deg = pelvis.obliquity_deg;
  level.rotation_deg = pelvis.rotation_deg;
  FkJob job{angles_deg, level, height_m, pos, rot};
  job.run();
  std::array<Vec3, 4> feet;
  job.foot_positions(feet);
  double lowest = feet[0].y;
  for (const Vec3& f : feet) lowest = std::min(lowest, f.y);
  return lowest;
}

}  // namespace farm::sim
