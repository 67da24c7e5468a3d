#pragma once
/// \file
/// Helpers shared by the sim tests.

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <farm/sim/action.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>

#include "tolerances.h"

namespace farm::sim::test {

/// The T of every actionlet of `db`'s units, sorted (to recognise where a mutation took them).
inline std::vector<double> actionlet_Ts(const Database& db) {
  std::vector<double> Ts;
  for (const UnitDesc& u : db.units)
    for (const ChannelDesc& ch : u.channels)
      for (const SegmentDesc& s : ch.segments)
        if (s.kind == SegmentKind::kActionlet) Ts.push_back(s.T);
  std::sort(Ts.begin(), Ts.end());
  return Ts;
}

/// How many actionlets of `db`'s units have a T of `sorted_Ts` (actionlet_Ts of another database).
inline int actionlets_with_T(const Database& db, const std::vector<double>& sorted_Ts) {
  int n = 0;
  for (const UnitDesc& u : db.units)
    for (const ChannelDesc& ch : u.channels)
      for (const SegmentDesc& s : ch.segments)
        n += s.kind == SegmentKind::kActionlet &&
             std::binary_search(sorted_Ts.begin(), sorted_Ts.end(), s.T);
  return n;
}

/// Builds a vocabulary action or fails the test.
inline Action built(const std::string& name) {
  const ActionDesc* d = builtin_database().find_action(name);
  EXPECT_NE(d, nullptr) << name;
  if (d == nullptr) return {};
  Result<Action> a = build_action(builtin_database(), *d);
  EXPECT_TRUE(a.ok()) << (a.ok() ? "" : a.error().what());
  return a.ok() ? std::move(a).value() : Action{};
}

/// World positions of the heel and toe points of both feet on frame k.
inline std::array<Vec3, 4> feet_world(const Clip& clip, int k) {
  std::array<Vec3, kJointCount> pos;
  std::array<Mat3, kJointCount> rot;
  FkJob job{clip.angles(k), clip.root[k], clip.height_m, pos, rot};
  job.run();
  std::array<Vec3, 4> feet;
  job.foot_positions(feet);
  return feet;
}

/// Ground speeds (m/s, sorted) of the feet while they carry the body: on each pair of successive
/// frames where a foot has a heel or toe point within 5 mm of the ground on both, the speed of its
/// slowest such point (the one it pivots about). An independent check of sim's
/// contact_speed_p90(), for the vocabulary's "feet do not skate" guarantee.
inline std::vector<double> contact_speeds(const Clip& clip) {
  std::vector<double> speeds;
  std::array<Vec3, 4> prev{};
  for (int k = 0; k < clip.frames; ++k) {
    std::array<Vec3, 4> feet = feet_world(clip, k);
    for (int foot = 0; k > 0 && foot < 2; ++foot) {
      double pivot = 1e9;
      for (int i = 2 * foot; i < 2 * foot + 2; ++i)
        if (feet[i].y < 0.005 && prev[i].y < 0.005)
          pivot =
              std::min(pivot, std::hypot(feet[i].x - prev[i].x, feet[i].z - prev[i].z) * clip.fps);
      if (pivot < 1e9) speeds.push_back(pivot);
    }
    prev = feet;
  }
  std::sort(speeds.begin(), speeds.end());
  return speeds;
}

/// C0/C1 at every segment boundary of every channel (analytic values and rates), and a
/// finite-difference scan at 3000 fps over the whole action: no jump in angle or in velocity.
inline void expect_smooth(const Action& a, const std::string& what) {
  for (int c = 0; c < kChannelCount; ++c) {
    const Channel& ch = a.channel(c);
    for (std::size_t i = 1; i < ch.segments.size(); ++i) {
      double t = ch.segments[i].begin_s;
      ASSERT_NEAR(ch.segments[i - 1].end_s, t, 1e-12) << what << " " << channel_name(c);
      Sample l = ch.segments[i - 1].eval(t);
      Sample r = ch.segments[i].eval(t);
      EXPECT_NEAR(l.value, r.value, kAngleDeg) << what << " C0 " << channel_name(c) << " t=" << t;
      EXPECT_NEAR(l.rate, r.rate, kRateDegS) << what << " C1 " << channel_name(c) << " t=" << t;
    }
    if (c >= kDofCount) continue;
    const double h = 1.0 / kFiniteDiffFps;
    int n = static_cast<int>(a.duration_s * kFiniteDiffFps);
    double prev = ch.eval(0).value;
    double prev_rate = 0;
    for (int k = 1; k <= n; ++k) {
      double v = ch.eval(k * h).value;
      double fd = (v - prev) / h;
      EXPECT_LT(std::abs(v - prev), kFdAngleStepDeg)
          << what << " " << channel_name(c) << " t=" << k * h;
      if (k > 1) {
        EXPECT_LT(std::abs(fd - prev_rate), kFdRateStepDegS)
            << what << " velocity jump " << channel_name(c) << " t=" << k * h;
      }
      prev = v;
      prev_rate = fd;
      if (::testing::Test::HasFailure()) return;
    }
  }
}

}  // namespace farm::sim::test
