// The built-in vocabulary: every action builds, is smooth, within limits, on the ground.

#include <algorithm>
#include <set>

#include <gtest/gtest.h>

#include <farm/sim/clip.h>
#include <farm/sim/database.h>

#include "test_util.h"

namespace farm::sim {
namespace {

TEST(Vocabulary, HasTheRequiredActions) {
  std::vector<std::string> names = builtin_database().action_names();
  for (const char* n : {"walk", "run", "jump", "jump_forward", "wave", "wave_two_hands", "squat",
                        "kick", "punch", "pick_up", "sit_down", "stand_up", "turn_around", "clap"})
    EXPECT_NE(std::find(names.begin(), names.end(), n), names.end()) << n;
  EXPECT_GE(names.size(), 12u);
}

TEST(Vocabulary, UnitsAreReusedAcrossActions) {
  // A unit library, not one blob per action: some units serve several actions or both sides.
  std::map<std::string, int> uses;
  for (const ActionDesc& a : builtin_database().actions)
    for (const UnitUse& u : a.uses) ++uses[u.unit];
  int reused = 0;
  for (const auto& [name, count] : uses) reused += count > 1;
  EXPECT_GE(reused, 5);
  std::set<UnitType> types;
  for (const UnitDesc& u : builtin_database().units) types.insert(u.type);
  EXPECT_EQ(types.size(), 3u) << "joint, limb and group units all present";
}

class EveryAction : public ::testing::TestWithParam<std::string> {};

TEST_P(EveryAction, IsSmoothEverywhere) {
  test::expect_smooth(test::built(GetParam()), GetParam());
}

TEST_P(EveryAction, WholeActionletsSatisfyEq4And5) {
  Action a = test::built(GetParam());
  int checked = 0;
  for (int c = 0; c < kChannelCount; ++c)
    for (const Segment& s : a.channel(c).segments) {
      if (!s.is_whole_actionlet()) continue;
      ++checked;
      EXPECT_EQ(s.eval(s.begin_s).rate, 0.0);
      EXPECT_EQ(s.eval(s.end_s).rate, 0.0);
      for (int i = 1; i < 50; ++i) {
        double t = s.begin_s + (s.end_s - s.begin_s) * i / 50.0;
        EXPECT_GT(s.eval(t).rate * s.piece.amplitude, 0.0) << channel_name(c) << " t=" << t;
      }
    }
  EXPECT_GT(checked, 0);
}

TEST_P(EveryAction, StaysOnTheGroundAndInsideTheLimits) {
  Action a = test::built(GetParam());
  EXPECT_TRUE(check_limits(a, GetParam()).ok());
  Result<Clip> clip = compile(a, CompileOptions{});
  ASSERT_TRUE(clip.ok()) << clip.error().what();
  double lowest_overall = 1e9;
  for (int k = 0; k < clip->frames; ++k) {
    std::array<Vec3, 4> feet = test::feet_world(*clip, k);
    double lowest = 1e9;
    for (const Vec3& f : feet) lowest = std::min(lowest, f.y);
    EXPECT_GE(lowest, -1e-9) << "frame " << k;  // never below the ground plane
    lowest_overall = std::min(lowest_overall, lowest);
    for (int d = 0; d < kDofCount; ++d) {
      EXPECT_GE(clip->angles(k)[d], dofs()[d].min_deg);
      EXPECT_LE(clip->angles(k)[d], dofs()[d].max_deg);
    }
  }
  EXPECT_NEAR(lowest_overall, 0.0, 1e-9);  // and standing on it
  EXPECT_EQ(clip->labels.front().begin_frame, 0);
  EXPECT_EQ(clip->labels.back().end_frame, clip->frames);
}

// Feet that carry the body do not slide: a foot with a point within 5 mm of the ground on two
// successive frames (60 fps) pivots about its slowest such point (heel or toe); that point moves
// less than 0.3 m/s over the ground in 90% of the samples (the rest are touch-down and lift-off
// instants).
TEST_P(EveryAction, FeetDoNotSkateOnTheGround) {
  Result<Clip> clip = compile(test::built(GetParam()), CompileOptions{.fps = 60});
  ASSERT_TRUE(clip.ok());
  const std::vector<double> speeds = test::contact_speeds(*clip);
  ASSERT_FALSE(speeds.empty());
  EXPECT_LT(speeds[speeds.size() * 9 / 10], 0.3) << "90th percentile of contact speeds, m/s";
}

INSTANTIATE_TEST_SUITE_P(Builtin, EveryAction,
                         ::testing::ValuesIn(builtin_database().action_names()),
                         [](const auto& param_info) { return param_info.param; });

// Locomotion: the stance foot carries the body; a walk goes forward at a human speed, a run
// faster, and a jump in place lands where it took off.
TEST(Vocabulary, TravelSpeedsArePlausible) {
  auto travel = [](const std::string& name) {
    Result<Clip> c = compile(test::built(name), CompileOptions{});
    EXPECT_TRUE(c.ok());
    const Vec3 d = c->root.back().position_m - c->root.front().position_m;
    return std::hypot(d.x, d.z) / (c->frames - 1) * c->fps;
  };
  double walk = travel("walk");
  double run = travel("run");
  EXPECT_GT(walk, 0.7);
  EXPECT_LT(walk, 1.8);
  EXPECT_GT(run, 2.0);
  EXPECT_LT(run, 5.0);
  EXPECT_LT(travel("jump") * 2.2, 0.15);
  EXPECT_GT(travel("jump_forward") * 2.2, 0.6);
}

TEST(Vocabulary, RootPathDoesNotDependOnFps) {
  Action a = test::built("walk");
  Result<Clip> c30 = compile(a, CompileOptions{.fps = 30});
  Result<Clip> c60 = compile(a, CompileOptions{.fps = 60});
  ASSERT_TRUE(c30.ok() && c60.ok());
  for (int k = 0; k < c30->frames; ++k) {
    const Vec3 d = c30->root[k].position_m - c60->root[2 * k].position_m;
    EXPECT_LT(glm::length(d), 0.02) << "frame " << k;
  }
}

}  // namespace
}  // namespace farm::sim
