#pragma once
/// \file
/// The kinematic model: 15 joints and 22 rotational DOFs (Euler angles, degrees), independent of
/// body size, plus a separate root channel (pelvis position in metres and heading in degrees).
/// The full table with axes, Euler orders and ranges of motion is in sim/README.md.
///
/// Frames: glTF world (right-handed, +Y up, metres); the character faces +Z, its left is +X.
/// In the zero pose (all angles 0) the body stands in the anatomical position (arms hanging at
/// the sides) and every joint frame is parallel to the world frame.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include <farm/base/math.h>
#include <farm/base/result.h>

namespace farm::sim {

inline constexpr int kJointCount = 15;
inline constexpr int kDofCount = 22;

/// Principal axis of one DOF in its joint's local frame.
enum class Axis : std::uint8_t { kX = 0, kY = 1, kZ = 2 };

/// One joint of the skeleton. Joints are listed parent-first; joint 0 (sacroiliac) is the root.
struct JointInfo {
  std::string_view name;   ///< H-Anim (ISO/IEC 19774) joint name, e.g. "l_elbow"
  int parent;              ///< parent joint index, -1 for the root
  Vec3 offset_per_height;  ///< bind offset from the parent, in units of body height
  int first_dof;           ///< index of the first DOF of this joint in Y, -1 if none
  int dof_count;           ///< number of DOFs (0..3); the Euler order is the DOF order
};

/// One rotational DOF y_i. Positive angles are the anatomical motion named in `positive`.
struct DofInfo {
  std::string_view name;  ///< "<joint>.<motion>", e.g. "l_knee.flexion"
  int joint;              ///< joint index
  Axis axis;              ///< rotation axis in the joint frame
  double sign;            ///< +1 or -1: rotation about sign*axis by the angle
  double min_deg;         ///< anatomical range of motion (see sim/README.md for sources)
  double max_deg;
  std::string_view positive;  ///< what a positive angle does, e.g. "thigh forward"
};

/// A point of the foot used for ground contact (heel and toe of each foot).
struct FootPoint {
  int joint;               ///< ankle joint index
  Vec3 offset_per_height;  ///< offset from the ankle in units of body height
};

/// The joint table (15 entries, parent-first).
std::span<const JointInfo, kJointCount> joints();
/// The DOF table (22 entries), y0..y21.
std::span<const DofInfo, kDofCount> dofs();
/// Heel and toe of both feet (4 points).
std::span<const FootPoint, 4> foot_points();
/// End sites for BVH export and drawing: head top, hands, toes. Index into joints() and offset.
std::span<const FootPoint, 5> end_sites();

/// Joint index by name, or -1.
int find_joint(std::string_view name);
/// DOF index by name, or -1.
int find_dof(std::string_view name);
/// An error at `context`, "<dof> = <deg> deg is outside its range [min, max] deg", when `deg` is
/// outside DOF `dof`'s range of motion widened by `slack_deg` (or is NaN); nullopt inside it.
std::optional<Error> check_dof_range(int dof, double deg, const std::string& context,
                                     double slack_deg = 0.0);
/// The mirrored DOF (l_* ↔ r_*), itself for the midline DOFs (vl5, skullbase).
int mirror_dof(int dof);
/// The hip flexion DOF of the leg whose knee or ankle flexion `dof` is, or -1 for any other DOF:
/// the sagittal chain whose angles keep a planted foot flat (ankle ≈ knee − hip flexion), which
/// mutation and variation perturb as one.
int leg_chain_hip(int dof);

/// Named DOF groups used by limb units and synchronization ("l_arm", "r_leg", "torso", "head",
/// "arms", "legs", "body"). Returns an empty span for an unknown name.
std::span<const int> dof_group(std::string_view name);
/// All group names (for error messages and docs).
std::span<const std::string_view> dof_group_names();

/// True when the joints of `dof_indices` form one connected chain of ≥2 joints (a limb).
bool is_connected_limb(std::span<const int> dof_indices);

/// Reference body height in metres used for root positions when no other is given.
inline constexpr double kReferenceHeightM = 1.75;

/// Pelvis (root) state of one frame.
/// The pelvis orientation is world_from_pelvis = Ry(yaw + rotation) · Rx(tilt) · Rz(obliquity)
/// (the axes of the zero pose: X left, Y up, Z forward).
struct RootState {
  Vec3 position_m{0.0};        ///< sacroiliac position in world metres
  double yaw_deg = 0.0;        ///< heading about +Y; 0 faces +Z, positive turns toward +X (left)
  double tilt_deg = 0.0;       ///< pelvis anterior tilt about its +X (top of the pelvis forward)
  double obliquity_deg = 0.0;  ///< pelvis obliquity about its +Z (left side up)
  double rotation_deg = 0.0;   ///< pelvis rotation about +Y relative to the heading (to the left)
};

/// world_from_pelvis of a root state (see RootState).
Mat3 pelvis_rotation(const RootState& root);

/// Local rotation of one joint from its DOF angles (degrees), Euler order = DOF order,
/// intrinsic (R = R(dof0) · R(dof1) · R(dof2)).
Mat3 joint_local_rotation(int joint, std::span<const double, kDofCount> angles_deg);

/// Forward kinematics job on the reference skeleton scaled to `height_m`.
/// Writes world joint positions (metres) and world rotations; `run` allocates nothing.
struct FkJob {
  std::span<const double, kDofCount> angles_deg;
  RootState root;
  double height_m = kReferenceHeightM;
  std::span<Vec3, kJointCount> out_positions_m;
  std::span<Mat3, kJointCount> out_rotations;  ///< world_from_joint

  /// Positions of heel/toe points (metres) for the pose last computed by run(); precondition run().
  void foot_positions(std::span<Vec3, 4> out) const;
  void run() const;
};

/// Height of the lowest heel/toe point above the sacroiliac (negative, metres) for a pose with the
/// root at the origin and zero yaw, the pelvis turned as `pelvis` says (its position and yaw are
/// ignored). Used to put the feet on the ground.
double lowest_foot_height_m(std::span<const double, kDofCount> angles_deg, double height_m,
                            const RootState& pelvis = {});

}  // namespace farm::sim
