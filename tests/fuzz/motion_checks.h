#pragma once
// What the capture targets run on a motion that parsed: its rest positions and the poses of its
// first and last frames.
#include <vector>

#include <farm/sim/mocap.h>

namespace farm::fuzz {

inline void pose_ends(const sim::BvhMotion& m) {
  (void)sim::bvh_rest_positions(m);
  std::vector<Mat3> r(m.joints.size());
  std::vector<Vec3> p(m.joints.size());
  if (m.frames > 0) {
    sim::bvh_pose(m, 0, r, p);
    sim::bvh_pose(m, m.frames - 1, r, p);
  }
}

}  // namespace farm::fuzz
