// The kinematic model: table invariants, zero pose, conventions of positive angles.

#include <set>
#include <string>

#include <gtest/gtest.h>

#include <farm/sim/skeleton.h>

namespace farm::sim {
namespace {

struct Posed {
  std::array<Vec3, kJointCount> p;
  std::array<Mat3, kJointCount> r;
};

Posed pose(const std::array<double, kDofCount>& angles, double height = 1.0) {
  Posed out;
  FkJob job{angles, RootState{}, height, out.p, out.r};
  job.run();
  return out;
}

TEST(Skeleton, TableShape) {
  EXPECT_EQ(joints().size(), 15u);
  EXPECT_EQ(dofs().size(), 22u);
  // The paper's two fixed facts.
  EXPECT_EQ(dofs()[3].name, "l_shoulder.flexion");
  EXPECT_EQ(dofs()[4].joint, find_joint("l_shoulder"));
  EXPECT_EQ(dofs()[5].joint, find_joint("l_shoulder"));
  EXPECT_EQ(dofs()[7].joint, find_joint("l_elbow"));
  int total = 0;
  std::set<std::string_view> names;
  for (int j = 0; j < kJointCount; ++j) {
    EXPECT_LT(joints()[j].parent, j) << "parent-first";
    names.insert(joints()[j].name);
    total += joints()[j].dof_count;
    for (int k = 0; k < joints()[j].dof_count; ++k)
      EXPECT_EQ(dofs()[joints()[j].first_dof + k].joint, j);
  }
  EXPECT_EQ(total, kDofCount);
  EXPECT_EQ(names.size(), 15u);
  for (const char* n :
       {"sacroiliac", "vl5", "skullbase", "l_shoulder", "l_elbow", "l_wrist", "l_hip", "l_knee",
        "l_ankle", "r_shoulder", "r_elbow", "r_wrist", "r_hip", "r_knee", "r_ankle"})
    EXPECT_GE(find_joint(n), 0) << n;
  for (const DofInfo& d : dofs()) {
    EXPECT_LE(d.min_deg, 0.0) << d.name;  // zero pose is inside every range
    EXPECT_GE(d.max_deg, 0.0) << d.name;
    EXPECT_EQ(mirror_dof(mirror_dof(find_dof(d.name))), find_dof(d.name));
  }
}

TEST(Skeleton, ZeroAnglesGiveTheBindPose) {
  std::array<double, kDofCount> zero{};
  Posed p = pose(zero);
  for (int j = 0; j < kJointCount; ++j) {
    // The root sits at the root position (the origin here); every other joint at its parent plus
    // its bind offset.
    Vec3 expected(0.0);
    for (int a = j; a > 0; a = joints()[a].parent) expected += joints()[a].offset_per_height;
    EXPECT_NEAR(glm::length(p.p[j] - expected), 0.0, 1e-12) << joints()[j].name;
    EXPECT_NEAR(glm::length(p.r[j][0] - Vec3(1, 0, 0)), 0.0, 1e-12);
  }
  // Drillis–Contini heights (fractions of stature) above the sole.
  double sole = lowest_foot_height_m(zero, 1.0);
  EXPECT_NEAR(p.p[find_joint("l_shoulder")].y - sole, 0.818, 1e-9);
  EXPECT_NEAR(p.p[find_joint("l_elbow")].y - sole, 0.630, 1e-9);
  EXPECT_NEAR(p.p[find_joint("l_wrist")].y - sole, 0.485, 1e-9);
  EXPECT_NEAR(p.p[find_joint("l_knee")].y - sole, 0.285, 1e-9);
  EXPECT_NEAR(p.p[find_joint("l_ankle")].y - sole, 0.039, 1e-9);
  EXPECT_GT(p.p[find_joint("l_shoulder")].x, 0.0) << "the character's left is +X";
}

// Positive angles do the anatomical motion named in the table.
TEST(Skeleton, PositiveAnglesMeanWhatTheTableSays) {
  auto moved = [](const char* dof, double deg, const char* joint) {
    std::array<double, kDofCount> a{};
    a[find_dof(dof)] = deg;
    return pose(a).p[find_joint(joint)] - pose({}).p[find_joint(joint)];
  };
  EXPECT_GT(moved("l_hip.flexion", 30, "l_knee").z, 0.05);  // thigh forward
  EXPECT_GT(moved("r_hip.flexion", 30, "r_knee").z, 0.05);
  EXPECT_LT(moved("l_knee.flexion", 60, "l_ankle").z, -0.05);       // shank backward
  EXPECT_GT(moved("l_shoulder.flexion", 90, "l_elbow").z, 0.1);     // arm forward
  EXPECT_GT(moved("l_shoulder.abduction", 90, "l_elbow").x, 0.1);   // left arm out to +X
  EXPECT_LT(moved("r_shoulder.abduction", 90, "r_elbow").x, -0.1);  // right arm out to −X
  EXPECT_GT(moved("l_hip.abduction", 30, "l_ankle").x, 0.1);
  EXPECT_LT(moved("r_hip.abduction", 30, "r_ankle").x, -0.1);
  EXPECT_GT(moved("vl5.flexion", 30, "skullbase").z, 0.1);   // trunk forward
  EXPECT_GT(moved("vl5.lateral", 20, "skullbase").x, 0.05);  // bends to its left
  EXPECT_GT(moved("vl5.rotation", 30, "r_shoulder").z,
            0.05);  // turning left brings the right shoulder forward
  // Internal rotation with the elbow bent swings the forearm toward the body.
  std::array<double, kDofCount> a{};
  a[find_dof("l_elbow.flexion")] = 90;
  double wrist_x = pose(a).p[find_joint("l_wrist")].x;
  a[find_dof("l_shoulder.rotation")] = 40;
  EXPECT_LT(pose(a).p[find_joint("l_wrist")].x, wrist_x - 0.05);
  a[find_dof("l_ankle.flexion")] = 15;  // dorsiflexion lifts the toes
  std::array<Vec3, 4> feet;
  Posed p = pose(a);
  FkJob job{a, RootState{}, 1.0, p.p, p.r};
  job.run();
  job.foot_positions(feet);
  EXPECT_GT(feet[1].y, feet[0].y);
}

TEST(Skeleton, LimbsAndGroups) {
  EXPECT_TRUE(is_connected_limb(dof_group("l_arm")));
  EXPECT_TRUE(is_connected_limb(dof_group("r_leg")));
  std::array<int, 2> disjoint{find_dof("l_elbow.flexion"), find_dof("r_elbow.flexion")};
  EXPECT_FALSE(is_connected_limb(disjoint));
  std::array<int, 1> single{find_dof("l_knee.flexion")};
  EXPECT_FALSE(is_connected_limb(single));
  EXPECT_TRUE(dof_group("tail").empty());
  EXPECT_EQ(mirror_dof(find_dof("l_knee.flexion")), find_dof("r_knee.flexion"));
  EXPECT_EQ(mirror_dof(find_dof("vl5.rotation")), find_dof("vl5.rotation"));
  // The legs' sagittal chains: knee and ankle flexion belong with their own side's hip flexion.
  for (const char* side : {"l", "r"}) {
    const std::string s(side);
    const int hip = find_dof(s + "_hip.flexion");
    EXPECT_EQ(leg_chain_hip(find_dof(s + "_knee.flexion")), hip) << side;
    EXPECT_EQ(leg_chain_hip(find_dof(s + "_ankle.flexion")), hip) << side;
  }
  int in_chain = 0;
  for (int d = 0; d < kDofCount; ++d) in_chain += leg_chain_hip(d) >= 0;
  EXPECT_EQ(in_chain, 4);
  EXPECT_EQ(leg_chain_hip(-1), -1);
  EXPECT_EQ(leg_chain_hip(kDofCount), -1);
}

TEST(Skeleton, HeightScalesPositionsNotAngles) {
  std::array<double, kDofCount> a{};
  a[find_dof("l_knee.flexion")] = 45;
  Posed small = pose(a, 1.5), tall = pose(a, 1.9);
  for (int j = 0; j < kJointCount; ++j) {
    EXPECT_NEAR(glm::length(tall.p[j] - small.p[j] * (1.9 / 1.5)), 0.0, 1e-12);
    EXPECT_NEAR(glm::length(tall.r[j][2] - small.r[j][2]), 0.0, 1e-12);
  }
}

}  // namespace
}  // namespace farm::sim
