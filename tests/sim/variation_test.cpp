// The living body (variation.h), the pelvis channels and the performer's style (mutation.h):
// every guarantee of the authored vocabulary still holds after variation, and the variation is
// really there — idle parts move, cycles differ, the heading drifts, left-handed performers exist.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include <unistd.h>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <farm/base/rng.h>
#include <farm/sim/bvh.h>
#include <farm/sim/clip.h>
#include <farm/sim/mutation.h>
#include <farm/sim/variation.h>

#include "test_util.h"

namespace farm::sim {
namespace {

using test::built;

constexpr int kTiltChannel = kDofCount + static_cast<int>(RootChannel::kTilt);
constexpr int kObliquityChannel = kDofCount + static_cast<int>(RootChannel::kObliquity);
constexpr int kRotationChannel = kDofCount + static_cast<int>(RootChannel::kRotation);

// A database whose one action raises the right arm and waves while every other DOF rests: the
// fixture for the passes that act on resting parts, independent of how the vocabulary is authored.
const Database& resting_db() {
  static const Database db = [] {
    Result<Database> r = parse_database(R"({"format": "actionfarm.actions", "version": 1,
      "units": [{"name": "arm", "type": "limb", "channels": {
        "r_shoulder.abduction": {"start": 0, "segments": [{"silence_s": 0.3},
          {"amplitude": 120, "duration_s": 0.6}, {"silence_s": 2.0}, {"amplitude": -120, "duration_s": 0.6}]},
        "r_elbow.flexion": {"start": 0, "segments": [{"silence_s": 0.3}, {"amplitude": 90, "duration_s": 0.6},
          {"amplitude": -40, "duration_s": 0.25}, {"amplitude": 40, "duration_s": 0.25},
          {"amplitude": -40, "duration_s": 0.25}, {"amplitude": 40, "duration_s": 0.25},
          {"silence_s": 1.0}, {"amplitude": -90, "duration_s": 0.6}]}}}],
      "actions": [{"name": "gesture", "duration_s": 4.0, "units": [{"unit": "arm"}]},
                  {"name": "gesture_either", "duration_s": 4.0, "mirror_probability": 0.5,
                   "units": [{"unit": "arm"}]},
                  {"name": "gesture_right", "duration_s": 4.0, "mirror_probability": 0,
                   "units": [{"unit": "arm"}]}]})",
                                        "resting.json");
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().what());
    return r.ok() ? std::move(r).value() : Database{};
  }();
  return db;
}

Action resting_action() {
  Result<Action> a = build_action(resting_db(), resting_db().actions.at(0));
  EXPECT_TRUE(a.ok()) << (a.ok() ? "" : a.error().what());
  return a.ok() ? std::move(a).value() : Action{};
}

Mutated mutated(const std::string& name, std::uint64_t seed, const MutationOptions& o = {}) {
  const Database& db = name.rfind("gesture", 0) == 0 ? resting_db() : builtin_database();
  Result<Mutated> m = mutate(db, *db.find_action(name), seed, o);
  EXPECT_TRUE(m.ok()) << (m.ok() ? "" : m.error().what());
  return m.ok() ? std::move(m).value() : Mutated{};
}

double range_of(const Channel& ch, double t0, double t1) {
  double lo = 0, hi = 0;
  ch.range(t0, t1, lo, hi);
  return hi - lo;
}

TEST(Variation, StrengthZeroReturnsTheActionUnchanged) {
  Action a = built("wave");
  VariationOptions o;
  o.strength = 0;
  Result<Action> v = vary(a, 5, o);
  ASSERT_TRUE(v.ok());
  for (int c = 0; c < kChannelCount; ++c) {
    ASSERT_EQ(v->channel(c).segments.size(), a.channel(c).segments.size()) << channel_name(c);
    for (double t = 0; t <= a.duration_s; t += 0.01)
      EXPECT_EQ(v->channel(c).eval(t).value, a.channel(c).eval(t).value);
  }
}

TEST(Variation, BadOptionsAreErrors) {
  Action a = built("walk");
  auto bad = [&](auto set, const char* field) {
    VariationOptions o;
    set(o);
    Result<Action> v = vary(a, 1, o);
    ASSERT_FALSE(v.ok()) << field;
    EXPECT_NE(v.error().what().find(field), std::string::npos) << v.error().what();
  };
  bad([](VariationOptions& o) { o.strength = 1.5; }, "strength");
  bad([](VariationOptions& o) { o.idle_scale = -1; }, "idle_scale");
  bad([](VariationOptions& o) { o.idle_min_hold_s = 0.01; }, "idle_min_hold_s");
  bad([](VariationOptions& o) { o.timing_jitter = 0.5; }, "variation");
  bad([](VariationOptions& o) { o.gesture_probability = 1.5; }, "variation");
}

// An action longer than kMaxDurationS is refused by every step before it allocates for it: built
// from a description, varied (whose idle motion grows with the length) or compiled.
TEST(Variation, AnActionPastTheLongestDurationIsRefused) {
  ActionDesc d = *builtin_database().find_action("walk");
  d.duration_s = kMaxDurationS + 1;
  Result<Action> b = build_action(builtin_database(), d);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().what().find("(0, 600] s"), std::string::npos) << b.error().what();
  Action a = built("wave");
  a.duration_s = 1e9;
  Result<Action> v = vary(a, 1, VariationOptions{});
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.error().what().find("(0, 600] s"), std::string::npos) << v.error().what();
  Result<Clip> c = compile(a, CompileOptions{});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().what().find("(0, 600] s"), std::string::npos) << c.error().what();
  Result<Clip> fast = compile(built("wave"), CompileOptions{.fps = 1e6});
  ASSERT_FALSE(fast.ok());
  EXPECT_NE(fast.error().what().find("(0, 1000]"), std::string::npos) << fast.error().what();
}

// Idle parts are never frozen: while one arm waves the legs, the other arm, the trunk, the head
// and the pelvis move by a degree or more, but by no more than a relaxed stance does.
TEST(Variation, IdlePartsOfTheBodyMove) {
  Action a = resting_action();
  VariationReport rep;
  // Idle motion and weight shifts only (a step bends the swing knee by 28–40°, a gesture lifts
  // the free arm by 20–65°).
  Result<Action> v =
      vary(a, 42, VariationOptions{.step_probability = 0, .gesture_probability = 0}, &rep);
  ASSERT_TRUE(v.ok()) << v.error().what();
  EXPECT_GT(rep.idle_actionlets, 20);
  for (const char* dof : {"l_knee.flexion", "l_hip.abduction", "vl5.flexion", "skullbase.flexion",
                          "l_elbow.flexion", "l_shoulder.flexion"}) {
    const int d = find_dof(dof);
    EXPECT_EQ(range_of(a.dofs[d], 0, a.duration_s), 0.0) << dof << " is held in the fixture";
    const double r = range_of(v->dofs[d], 0, v->duration_s);
    EXPECT_GT(r, 0.5) << dof;
    // Hips and knees also take part in weight shifts (1.6 × 4° at the hips, ≤ 12° at the knee).
    const double shift = std::string(dof) == "l_knee.flexion"    ? 12.0
                         : std::string(dof) == "l_hip.abduction" ? 6.4
                                                                 : 0.0;
    EXPECT_LT(r, 2.0 * idle_amplitude_deg(d) + shift + 1e-9) << dof;
  }
  for (int c : {kTiltChannel, kObliquityChannel, kRotationChannel})
    EXPECT_GT(range_of(v->channel(c), 0, v->duration_s), 0.2) << channel_name(c);
}

// A mutated walk keeps the authored walk's even pace: the pelvis ground speed, smoothed over 0.1 s,
// varies inside each 1.2 s window by p90 − p10 ≈ 0.3 m/s as authored (real walkers 0.27–0.42);
// with the stride's velocity shapes swapped and jittered like a gesture's, the median over
// mutated walks was 0.72 m/s (a surge every step).
TEST(Variation, AMutatedWalkKeepsAnEvenPace) {
  const int pelvis = find_joint("sacroiliac");
  auto percentile = [](std::vector<double> v, double p) {
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(p * static_cast<double>(v.size() - 1))];
  };
  std::vector<double> variation;
  for (std::uint64_t seed = 0; seed < 12; ++seed) {
    Mutated m = mutated("walk", hash_mix({31, seed}));
    Result<Clip> clip = compile(m.action, CompileOptions{.fps = 30});
    ASSERT_TRUE(clip.ok());
    const int n = clip->frames;
    std::vector<Vec3> p(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k) {
      std::array<Vec3, kJointCount> pos;
      std::array<Mat3, kJointCount> rot;
      FkJob{clip->angles(k), clip->root[k], clip->height_m, pos, rot}.run();
      p[static_cast<std::size_t>(k)] = pos[static_cast<std::size_t>(pelvis)];
    }
    std::vector<double> speed(static_cast<std::size_t>(n), 0.0);
    for (int k = 1; k + 1 < n; ++k) {
      const Vec3 d = p[static_cast<std::size_t>(k + 1)] - p[static_cast<std::size_t>(k - 1)];
      speed[static_cast<std::size_t>(k)] = std::hypot(d.x, d.z) * 15.0;  // central, 30 fps
    }
    for (int w = 1; w + 36 < n; w += 18) {
      std::vector<double> smooth;
      for (int k = w + 1; k + 1 < w + 36; ++k)
        smooth.push_back((speed[static_cast<std::size_t>(k - 1)] +
                          speed[static_cast<std::size_t>(k)] +
                          speed[static_cast<std::size_t>(k + 1)]) /
                         3.0);
      variation.push_back(percentile(smooth, 0.9) - percentile(smooth, 0.1));
    }
  }
  EXPECT_LT(percentile(variation, 0.5), 0.5) << "median p90 − p10 of the walking speed, m/s";
  EXPECT_GT(percentile(variation, 0.9), percentile(variation, 0.1)) << "strides still differ";
}

// No two strides are the same: every extreme of the walking hip differs from the one a stride
// earlier, by less than the stride's own amplitude.
TEST(Variation, NoTwoCyclesAreIdentical) {
  Action a = built("walk");
  Result<Action> v = vary(a, 7, VariationOptions{.locomotion = true});
  ASSERT_TRUE(v.ok());
  const int hip = find_dof("l_hip.flexion");
  std::vector<double> ext, times;
  for (const Segment& s : v->dofs[hip].segments)
    if (s.is_whole_actionlet()) {
      ext.push_back(s.piece.start + s.piece.amplitude);
      times.push_back(s.end_s);
    }
  ASSERT_GT(ext.size(), 5u);
  for (std::size_t i = 2; i < ext.size(); ++i) {
    EXPECT_NE(ext[i], ext[i - 2]) << "extreme " << i;
    EXPECT_LT(std::abs(ext[i] - ext[i - 2]), 15.0) << "extreme " << i;
  }
  std::set<double> periods;
  for (std::size_t i = 2; i < times.size(); ++i) periods.insert(times[i] - times[i - 2]);
  EXPECT_GT(periods.size(), times.size() / 2) << "cycle durations vary";
}

TEST(Variation, HeadingDriftsWalkingAndTurnsALittleStanding) {
  const int yaw = kDofCount + static_cast<int>(RootChannel::kYaw);
  Action walk = built("walk");
  Result<Action> v = vary(walk, 3, VariationOptions{.locomotion = true});
  ASSERT_TRUE(v.ok());
  const double walking = range_of(v->channel(yaw), 0, v->duration_s);
  EXPECT_GT(walking, 1.0);
  EXPECT_LT(walking, 2 * 8.0 + 1e-9);
  Result<Action> w = vary(resting_action(), 3, VariationOptions{});
  ASSERT_TRUE(w.ok());
  const double standing = range_of(w->channel(yaw), 0, w->duration_s);
  EXPECT_GT(standing, 0.3);
  EXPECT_LT(standing, 2 * 10.0 + 1e-9);
  // A turn's authored heading is not touched.
  Action turn = built("turn_around");
  Result<Action> t = vary(turn, 3, VariationOptions{});
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->channel(yaw).segments.size(), turn.channel(yaw).segments.size());
}

// Standing still, the weight goes from one foot to the other: the pelvis sways over the feet by
// centimetres (quiet stance with weight shifts: several cm), while the feet stay planted.
TEST(Variation, WeightShiftsSwayThePelvisOverPlantedFeet) {
  Action a = resting_action();
  VariationReport rep;
  Result<Action> v = vary(a, 21, VariationOptions{.step_probability = 0}, &rep);
  ASSERT_TRUE(v.ok());
  EXPECT_GT(rep.weight_shifts, 0);
  Result<Clip> c = compile(*v, CompileOptions{.fps = 60});
  ASSERT_TRUE(c.ok());
  double lo = 1e9, hi = -1e9;
  for (const RootState& r : c->root) {
    lo = std::min(lo, r.position_m.x);
    hi = std::max(hi, r.position_m.x);
  }
  EXPECT_GT(hi - lo, 0.03);
  EXPECT_LT(hi - lo, 0.25);
  EXPECT_LT(contact_speed_p90(*c), kMaxContactSpeedMS);
  // Walking legs are not at rest: no weight shifts.
  Result<Action> w = vary(built("walk"), 21, VariationOptions{.locomotion = true}, &rep);
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(rep.weight_shifts, 0);
}

// Standing still, people also step: a foot swings off the ground (the knee bends, the foot clears
// the floor) and lands a step ahead or behind, the other follows beside it, and the body stands
// 0.1–0.25 m from where it began — both feet flat and planted whenever they carry the body.
TEST(Variation, StandingPerformersStep) {
  Action a = resting_action();
  VariationOptions o;
  o.step_probability = 1.0;
  int stepped = 0;
  for (std::uint64_t seed = 0; seed < 8; ++seed) {
    VariationReport rep;
    Result<Action> v = vary(a, seed, o, &rep);
    ASSERT_TRUE(v.ok()) << v.error().what();
    test::expect_smooth(*v, "stepping seed " + std::to_string(seed));
    if (rep.steps == 0) continue;
    ++stepped;
    Result<Clip> c = compile(*v, CompileOptions{.fps = 60});
    ASSERT_TRUE(c.ok());
    EXPECT_LT(contact_speed_p90(*c), kMaxContactSpeedMS) << "seed " << seed;
    double z_lo = 1e9, z_hi = -1e9, lift = 0;
    for (int f = 0; f < c->frames; ++f) {
      z_lo = std::min(z_lo, c->root[f].position_m.z);
      z_hi = std::max(z_hi, c->root[f].position_m.z);
      const std::array<Vec3, 4> feet = test::feet_world(*c, f);
      const double l = std::min(feet[0].y, feet[1].y), rr = std::min(feet[2].y, feet[3].y);
      lift = std::max(lift, std::max(l, rr));
    }
    EXPECT_GT(z_hi - z_lo, 0.05 * rep.steps) << "seed " << seed << ": the body moves";
    EXPECT_LT(z_hi - z_lo, 0.3 * rep.steps) << "seed " << seed;
    EXPECT_GT(lift, 0.03) << "seed " << seed << ": the swing foot clears the floor";
    // At the end both feet are flat: ankle = knee − hip flexion (as the rest pose had it).
    const double end = v->duration_s;
    for (const char* side : {"l", "r"}) {
      const auto at = [&](const char* j) {
        return v->dofs[find_dof(fmt::format("{}_{}", side, j))].eval(end).value -
               a.dofs[find_dof(fmt::format("{}_{}", side, j))].eval(end).value;
      };
      EXPECT_NEAR(at("ankle.flexion"), at("knee.flexion") - at("hip.flexion"), 3.0)
          << side << " seed " << seed;
    }
  }
  EXPECT_GE(stepped, 6);
  // Legs that an action moves do not step.
  VariationReport rep;
  ASSERT_TRUE(vary(built("walk"), 3, o, &rep).ok());
  EXPECT_EQ(rep.steps, 0);
}

// Legs that move in step (a squat: both feet planted) draw the same idle motion and jitter, so
// they stay in step after variation; drawn apart one knee bent before the other, a foot lifted
// and the pelvis swayed sideways.
TEST(Variation, LegsThatMoveInStepStayInStep) {
  const Action squat = built("squat");
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    Result<Action> v = vary(squat, seed, VariationOptions{});
    ASSERT_TRUE(v.ok()) << v.error().what();
    for (const char* joint : {"hip.flexion", "hip.abduction", "knee.flexion", "ankle.flexion"}) {
      const Channel& l = v->dofs[find_dof(std::string("l_") + joint)];
      const Channel& r = v->dofs[find_dof(std::string("r_") + joint)];
      double moved = 0;
      for (double t = 0; t <= squat.duration_s; t += 0.01) {
        ASSERT_NEAR(l.eval(t).value, r.eval(t).value, 1e-9) << joint << " seed " << seed;
        moved = std::max(moved,
                         std::abs(l.eval(t).value -
                                  squat.dofs[find_dof(std::string("l_") + joint)].eval(t).value));
      }
      if (std::string(joint) == "knee.flexion") {
        EXPECT_GT(moved, 1.0) << "the jitter is there";
      }
    }
  }
}

TEST(Variation, SameSeedSameMotionOtherSeedOtherMotion) {
  Action a = built("squat");
  Result<Action> x = vary(a, 11, {}), y = vary(a, 11, {}), z = vary(a, 12, {});
  ASSERT_TRUE(x.ok() && y.ok() && z.ok());
  Result<Clip> cx = compile(*x, {}), cy = compile(*y, {}), cz = compile(*z, {});
  ASSERT_TRUE(cx.ok() && cy.ok() && cz.ok());
  EXPECT_EQ(cx->angles_deg, cy->angles_deg);
  EXPECT_NE(cx->angles_deg, cz->angles_deg);
}

// Every guarantee of the authored vocabulary holds after mutation with variation: smooth (C0/C1
// everywhere), whole actionlets satisfy Eq. 4–5, joint and pelvis limits, feet on the ground and
// not skating.
class EveryMutatedAction : public ::testing::TestWithParam<std::string> {};

TEST_P(EveryMutatedAction, KeepsEveryGuarantee) {
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    const std::string what = GetParam() + " seed " + std::to_string(seed);
    Mutated m = mutated(GetParam(), hash_mix({77, seed}));
    test::expect_smooth(m.action, what);
    if (HasFailure()) return;
    int checked = 0;
    for (int c = 0; c < kChannelCount; ++c)
      for (const Segment& s : m.action.channel(c).segments) {
        if (!s.is_whole_actionlet()) continue;
        ++checked;
        ASSERT_EQ(s.eval(s.begin_s).rate, 0.0) << what;
        ASSERT_EQ(s.eval(s.end_s).rate, 0.0) << what;
        for (int i = 1; i < 20; ++i) {
          double t = s.begin_s + (s.end_s - s.begin_s) * i / 20.0;
          ASSERT_GT(s.eval(t).rate * s.piece.amplitude, 0.0) << what << " " << channel_name(c);
        }
      }
    EXPECT_GT(checked, 0);
    ASSERT_TRUE(check_limits(m.action, what).ok()) << check_limits(m.action, what).error().what();
    Result<Clip> clip = compile(m.action, CompileOptions{.fps = 60});
    ASSERT_TRUE(clip.ok());
    double lowest_overall = 1e9;
    for (int k = 0; k < clip->frames; ++k) {
      double lowest = 1e9;
      for (const Vec3& f : test::feet_world(*clip, k)) lowest = std::min(lowest, f.y);
      ASSERT_GE(lowest, -1e-9) << what << " frame " << k;
      lowest_overall = std::min(lowest_overall, lowest);
    }
    EXPECT_NEAR(lowest_overall, 0.0, 1e-9) << what;
    const std::vector<double> speeds = test::contact_speeds(*clip);
    ASSERT_FALSE(speeds.empty());
    EXPECT_LT(speeds[speeds.size() * 9 / 10], 0.3) << what << ": p90 contact speed, m/s";
  }
}

INSTANTIATE_TEST_SUITE_P(Builtin, EveryMutatedAction,
                         ::testing::ValuesIn(builtin_database().action_names()),
                         [](const auto& param_info) { return param_info.param; });

// Left-handed performers: with the mirror always drawn, the gesture is done by the left arm.
TEST(Style, MirroredPerformerUsesTheOtherSide) {
  MutationOptions o;
  o.mirror_probability = 1.0;
  Mutated m = mutated("gesture", 9, o);
  const int l = find_dof("l_shoulder.abduction"), r = find_dof("r_shoulder.abduction");
  EXPECT_GT(range_of(m.action.dofs[l], 0, m.action.duration_s), 60.0);
  EXPECT_LT(range_of(m.action.dofs[r], 0, m.action.duration_s), 15.0);
  // ... and a turn goes the other way.
  Mutated t = mutated("turn_around", 9, o);
  const Channel& yaw = t.action.channel(kDofCount + static_cast<int>(RootChannel::kYaw));
  EXPECT_LT(yaw.eval(t.action.duration_s).value, -90.0);
  // Over many seeds both sides occur at the default probability.
  int left = 0;
  for (std::uint64_t s = 0; s < 200; ++s) {
    Mutated w = mutated("gesture", s);
    left += range_of(w.action.dofs[l], 0, w.action.duration_s) > 60.0;
  }
  EXPECT_GT(left, 8);
  EXPECT_LT(left, 50);
}

// An action can say how often its performers use the other side (kicks are drilled with either
// leg): its own mirror_probability replaces the mutation's default (0.12).
TEST(Style, AnActionSaysHowOftenTheOtherSideLeads) {
  const int l = find_dof("l_shoulder.abduction");
  auto left_handed = [&](const std::string& action) {
    int n = 0;
    for (std::uint64_t s = 0; s < 60; ++s) {
      Mutated w = mutated(action, s);
      n += range_of(w.action.dofs[l], 0, w.action.duration_s) > 60.0;
    }
    return n;
  };
  // Bounds at ±3 standard deviations of the binomial counts (60 draws at 0.5 and at 0.12).
  const int either = left_handed("gesture_either");
  EXPECT_GT(either, 18);
  EXPECT_LT(either, 42);
  EXPECT_EQ(left_handed("gesture_right"), 0);
  EXPECT_LT(left_handed("gesture"), 16);
  EXPECT_EQ(builtin_database().find_action("kick")->mirror_probability, 0.5);
}

// An arm the action leaves at rest sometimes holds its hand in front of the belly instead of
// hanging: the elbow bends 75–100° and the forearm turns in across the body.
TEST(Style, AnUnusedArmIsSometimesHeldAtTheBelly) {
  const int elbow = find_dof("l_elbow.flexion"), rotation = find_dof("l_shoulder.rotation");
  MutationOptions o;
  o.variation.gesture_probability = 0;  // the held or hanging arm stays where the posture put it
  int held = 0;
  for (std::uint64_t s = 0; s < 60; ++s) {
    Mutated m = mutated("gesture_right", s, o);
    const double e = m.action.dofs[elbow].eval(1.0).value;
    if (e > 60.0) {
      ++held;
      EXPECT_GT(m.action.dofs[rotation].eval(1.0).value, 40.0) << "seed " << s;
    } else {
      EXPECT_LT(e, 30.0) << "seed " << s << ": a hanging arm's elbow is only softly bent";
    }
  }
  EXPECT_GT(held, 10);  // ±3 standard deviations of 60 draws at 0.35
  EXPECT_LT(held, 33);
}

// An arm the action leaves at rest gestures: it rises forward and out, its forearm beats and it
// comes back down to where it rested, each a whole actionlet; an arm the action uses is left
// exactly as it was (the gestures draw from their own stream).
TEST(Variation, AnArmAtRestGestures) {
  Action a = resting_action();
  const std::array<int, 4> free_arm{find_dof("l_shoulder.flexion"),
                                    find_dof("l_shoulder.abduction"),
                                    find_dof("l_shoulder.rotation"), find_dof("l_elbow.flexion")};
  VariationReport still_rep, rep;
  Result<Action> still = vary(a, 9, VariationOptions{.gesture_probability = 0}, &still_rep);
  Result<Action> v = vary(a, 9, VariationOptions{.gesture_probability = 1}, &rep);
  ASSERT_TRUE(still.ok() && v.ok());
  EXPECT_EQ(still_rep.gestures, 0);
  EXPECT_GE(rep.gestures, 1);
  EXPECT_LE(rep.gestures, 4);  // each at least 0.85 s, in 4 s
  const int sf = free_arm[0], el = free_arm[3];
  EXPECT_LT(range_of(still->dofs[sf], 0, a.duration_s), 2.0 * idle_amplitude_deg(sf) + 1e-9);
  EXPECT_GT(range_of(v->dofs[sf], 0, a.duration_s), 15.0);
  EXPECT_GT(range_of(v->dofs[el], 0, a.duration_s), 20.0);
  int gesture_actionlets = 0;
  for (int d : free_arm)
    for (const Segment& g : v->dofs[d].segments)
      if (g.unit.rfind("gesture", 0) == 0 && g.kind == SegmentKind::kActionlet) {
        ++gesture_actionlets;
        EXPECT_TRUE(g.is_whole_actionlet()) << dofs()[d].name << " at " << g.begin_s;
      }
  EXPECT_GT(gesture_actionlets, 8);
  // The waving arm is the action's own: bit-identical with and without the gestures.
  for (const char* n : {"r_shoulder.abduction", "r_elbow.flexion"})
    for (double t = 0; t <= a.duration_s; t += 0.01)
      EXPECT_EQ(v->dofs[find_dof(n)].eval(t).value, still->dofs[find_dof(n)].eval(t).value) << n;
  for (std::uint64_t seed = 0; seed < 8; ++seed) {
    Result<Action> g = vary(a, seed, VariationOptions{.gesture_probability = 1});
    ASSERT_TRUE(g.ok()) << g.error().what();
    test::expect_smooth(*g, fmt::format("gestures, seed {}", seed));
  }
}

// The performer's posture: resting DOFs take a persistent offset (soft knees with the hips and
// ankles following, so the feet stay flat), the same for the whole clip.
TEST(Style, PostureOffsetsTheRestingDofs) {
  MutationOptions o;
  o.variation.strength = 0;  // posture alone
  std::set<double> knees;
  const int knee = find_dof("l_knee.flexion"), hip = find_dof("l_hip.flexion"),
            ankle = find_dof("l_ankle.flexion");
  for (std::uint64_t s = 0; s < 20; ++s) {
    Mutated m = mutated("gesture", s, o);
    const double k = m.action.dofs[knee].eval(1.0).value;
    EXPECT_GE(k, 8.0);
    EXPECT_LE(k, 38.0);
    knees.insert(k);
    EXPECT_EQ(range_of(m.action.dofs[knee], 0, m.action.duration_s), 0.0);
    EXPECT_NEAR(m.action.dofs[hip].eval(1.0).value, m.desc.pose[hip], 1e-12);
    EXPECT_GE(m.action.dofs[ankle].eval(1.0).value, 0.0);
  }
  EXPECT_GT(knees.size(), 15u);
}

// Pelvis channels: the trunk and legs hang from the pelvis; a level pelvis gives the old FK.
TEST(Pelvis, TiltObliquityAndRotationTurnTheBody) {
  std::array<double, kDofCount> zero{};
  std::array<Vec3, kJointCount> p0, p1;
  std::array<Mat3, kJointCount> r0, r1;
  FkJob{zero, RootState{}, 1.75, p0, r0}.run();
  RootState tilted;
  tilted.tilt_deg = 20;
  FkJob{zero, tilted, 1.75, p1, r1}.run();
  const int neck = find_joint("skullbase"), lhip = find_joint("l_hip"), rhip = find_joint("r_hip");
  EXPECT_GT(p1[neck].z, p0[neck].z + 0.1);  // anterior tilt: the trunk leans forward
  RootState oblique;
  oblique.obliquity_deg = 10;
  FkJob{zero, oblique, 1.75, p1, r1}.run();
  EXPECT_GT(p1[lhip].y, p1[rhip].y + 0.02);  // left side up
  RootState turned;
  turned.rotation_deg = 15;
  FkJob{zero, turned, 1.75, p1, r1}.run();
  EXPECT_GT(p1[rhip].z, p1[lhip].z + 0.02);  // turned left: the right hip comes forward
  // The feet are put on the ground with the pelvis as it is: the lowest foot point of the
  // oblique pelvis's FK, which differs from the level one.
  FkJob job{zero, oblique, 1.75, p1, r1};
  job.run();
  std::array<Vec3, 4> feet;
  job.foot_positions(feet);
  double lowest = 1e9;
  for (const Vec3& f : feet) lowest = std::min(lowest, f.y);
  EXPECT_NEAR(lowest_foot_height_m(zero, 1.75, oblique), lowest, 1e-12);
  EXPECT_GT(std::abs(lowest - lowest_foot_height_m(zero, 1.75)), 0.001);
}

TEST(Pelvis, WalkingPelvisRotatesAndDropsWithTheStride) {
  Result<Clip> c = compile(built("walk"), CompileOptions{});
  ASSERT_TRUE(c.ok());
  double rot_lo = 1e9, rot_hi = -1e9, obl_lo = 1e9, obl_hi = -1e9;
  for (const RootState& r : c->root) {
    rot_lo = std::min(rot_lo, r.rotation_deg);
    rot_hi = std::max(rot_hi, r.rotation_deg);
    obl_lo = std::min(obl_lo, r.obliquity_deg);
    obl_hi = std::max(obl_hi, r.obliquity_deg);
  }
  // Normal gait: pelvic rotation and obliquity of about ±4° (Perry, "Gait Analysis").
  EXPECT_GT(rot_hi - rot_lo, 5.0);
  EXPECT_LT(rot_hi - rot_lo, 14.0);
  EXPECT_GT(obl_hi - obl_lo, 4.0);
  EXPECT_LT(obl_hi - obl_lo, 12.0);
}

TEST(Pelvis, MotionJsonAndBvhKeepThePelvis) {
  Mutated m = mutated("walk", 4);
  Result<Clip> c = compile(m.action, CompileOptions{});
  ASSERT_TRUE(c.ok());
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("farm_pelvis_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_motion_json(*c, dir / "m.json").ok());
  Result<Clip> back = read_motion_json(dir / "m.json");
  ASSERT_TRUE(back.ok()) << back.error().what();
  ASSERT_TRUE(write_bvh(*c, dir / "m.bvh").ok());
  Result<Clip> bvh = read_bvh(dir / "m.bvh");
  ASSERT_TRUE(bvh.ok()) << bvh.error().what();
  for (int k = 0; k < c->frames; k += 7) {
    EXPECT_NEAR(back->root[k].tilt_deg, c->root[k].tilt_deg, 1e-9);
    EXPECT_NEAR(back->root[k].obliquity_deg, c->root[k].obliquity_deg, 1e-9);
    EXPECT_NEAR(back->root[k].rotation_deg, c->root[k].rotation_deg, 1e-9);
    // BVH folds the pelvis rotation into the heading; the joints land in the same places.
    std::array<Vec3, kJointCount> pa, pb;
    std::array<Mat3, kJointCount> ra, rb;
    FkJob{c->angles(k), c->root[k], c->height_m, pa, ra}.run();
    FkJob{bvh->angles(k), bvh->root[k], bvh->height_m, pb, rb}.run();
    for (int j = 0; j < kJointCount; ++j) EXPECT_LT(glm::length(pa[j] - pb[j]), 1e-4) << k;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace farm::sim
