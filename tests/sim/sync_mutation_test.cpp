// Synchronisation (Eq. 6–7), mutation (§4), determinism.

#include <cmath>
#include <functional>
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <farm/base/io.h>
#include <farm/base/rng.h>
#include <farm/sim/clip.h>
#include <farm/sim/mutation.h>

#include "test_util.h"

namespace farm::sim {
namespace {

using test::built;

// Smallest p in [lo, hi] with f(t + p) == f(t) for all sampled t.
double measured_period(const Channel& ch, double lo, double hi, double t0, double t1) {
  for (double p = lo; p <= hi; p += 0.001) {
    double worst = 0;
    for (double t = t0; t < t1; t += 0.01)
      worst = std::max(worst, std::abs(ch.eval(t + p).value - ch.eval(t).value));
    if (worst < 1e-6) return p;
  }
  return -1;
}

TEST(Sync, RunningKneeAndHipHaveEqualPeriodAndTheConfiguredPhase) {
  Action run = built("run");
  const ActionDesc* desc = builtin_database().find_action("run");
  double phase = 0;
  for (const SyncDesc& s : desc->sync)
    if (s.follower == "r_leg") phase = s.phase_s;
  ASSERT_GT(phase, 0);
  const Channel& lk = run.dofs[find_dof("l_knee.flexion")];
  const Channel& lh = run.dofs[find_dof("l_hip.flexion")];
  const Channel& rk = run.dofs[find_dof("r_knee.flexion")];
  const Channel& rh = run.dofs[find_dof("r_hip.flexion")];
  double pk = measured_period(lk, 0.3, 1.0, 0.0, 2.0);
  double ph = measured_period(lh, 0.3, 1.0, 0.0, 2.0);
  EXPECT_GT(pk, 0);
  EXPECT_NEAR(pk, ph, 1e-9);
  EXPECT_NEAR(measured_period(rk, 0.3, 1.0, 0.5, 2.5), pk, 1e-9);
  // Eq. 6: ℘_q(t) = ℘_p(sh·t + φ) with sh = 1.
  for (double t = 0.0; t + phase < run.duration_s; t += 0.005) {
    EXPECT_NEAR(rk.eval(t).value, lk.eval(t + phase).value, 1e-9) << "t=" << t;
    EXPECT_NEAR(rh.eval(t).value, lh.eval(t + phase).value, 1e-9) << "t=" << t;
    EXPECT_NEAR(rk.eval(t).rate, lk.eval(t + phase).rate, 1e-6) << "t=" << t;
  }
}

TEST(Sync, ArmsCounterSwingTheLegsWhileWalking) {
  Action walk = built("walk");
  const Channel& larm = walk.dofs[find_dof("l_shoulder.flexion")];
  const Channel& lleg = walk.dofs[find_dof("l_hip.flexion")];
  // Correlation of left arm and left leg is negative (they swing in opposition).
  double sa = 0, sl = 0, sal = 0, saa = 0, sll = 0;
  int n = 0;
  for (double t = 0; t < walk.duration_s; t += 0.01, ++n) {
    double a = larm.eval(t).value, l = lleg.eval(t).value;
    sa += a, sl += l, sal += a * l, saa += a * a, sll += l * l;
  }
  double cov = sal / n - sa / n * sl / n;
  double corr = cov / std::sqrt((saa / n - sa * sa / n / n) * (sll / n - sl * sl / n / n));
  EXPECT_LT(corr, -0.8);
}

TEST(Sync, TimeScaleAndPhaseAreExact) {
  Channel p;
  p.rest = 0;
  Segment s;
  s.kind = SegmentKind::kActionlet;
  s.begin_s = 0.5;
  s.end_s = 1.5;
  s.piece = Piece{PieceKind::kProfile, 0.5, 1.5, 10.0, 30.0, Shape::kHalfSine, 0.3};
  p.segments.push_back(s);
  Channel q = p.mapped(2.0, 0.25, 1.0, 0.0);
  for (double t = -1; t < 2; t += 0.01) {
    EXPECT_NEAR(q.eval(t).value, p.eval(2.0 * t + 0.25).value, 1e-12);
    EXPECT_NEAR(q.eval(t).rate, 2.0 * p.eval(2.0 * t + 0.25).rate, 1e-9);
  }
}

TEST(Mutation, JointLimitsHoldOverAThousandMutations) {
  const Database& db = builtin_database();
  int changed = 0;
  for (int i = 0; i < 1000; ++i) {
    const ActionDesc& desc = db.actions[i % db.actions.size()];
    Result<Mutated> m = mutate(db, desc, hash_mix({1234, static_cast<std::uint64_t>(i)}));
    ASSERT_TRUE(m.ok()) << m.error().what();
    ASSERT_TRUE(check_limits(m->action, desc.name).ok()) << desc.name << " sample " << i;
    Result<Clip> clip = compile(m->action, CompileOptions{.fps = 15});
    ASSERT_TRUE(clip.ok());
    for (int k = 0; k < clip->frames; ++k)
      for (int d = 0; d < kDofCount; ++d) {
        ASSERT_GE(clip->angles(k)[d], dofs()[d].min_deg) << desc.name << " " << i;
        ASSERT_LE(clip->angles(k)[d], dofs()[d].max_deg) << desc.name << " " << i;
      }
    changed += std::abs(m->action.duration_s - desc.duration_s) > 1e-9;
  }
  EXPECT_GT(changed, 900);  // mutation really changes things
}

// An amplitude drawn larger than the authored one stops at the joint's limit instead of being
// redrawn: an elbow authored to 145° (limit 150°) reaches 150° in about 40 % of the clips
// (factors 1.034–1.2 of 0.8–1.2) and never passes it. Redrawn, no clip would reach it.
TEST(Mutation, AnAmplitudeDrawnPastALimitStopsAtIt) {
  Result<Database> db = parse_database(R"({"format": "actionfarm.actions", "version": 1,
    "units": [{"name": "bend", "type": "joint", "channels": {"l_elbow.flexion": {"start": 0,
      "segments": [{"silence_s": 0.2}, {"amplitude": 145, "duration_s": 0.6},
                   {"amplitude": -145, "duration_s": 0.6}, {"silence_s": 0.2}]}}}],
    "actions": [{"name": "bend", "duration_s": 1.6, "mirror_probability": 0,
                 "units": [{"unit": "bend"}]}]})",
                                       "bend.json");
  ASSERT_TRUE(db.ok()) << db.error().what();
  MutationOptions o;
  o.variation.strength = 0;  // the amplitude factor alone
  o.posture_scale = 0;
  const int elbow = find_dof("l_elbow.flexion");
  int at_limit = 0;
  for (std::uint64_t s = 0; s < 60; ++s) {
    Result<Mutated> m = mutate(*db, db->actions[0], hash_mix({99, s}), o);
    ASSERT_TRUE(m.ok()) << m.error().what();
    EXPECT_EQ(m->attempts, 1) << "seed " << s << ": no draw is redrawn for the limit";
    double lo = 0, hi = 0;
    m->action.dofs[elbow].range(0, m->action.duration_s, lo, hi);
    EXPECT_LE(hi, 150.0 + 1e-9);
    EXPECT_GE(hi, 0.8 * 145.0 - 1e-9);
    at_limit += hi > 150.0 - 1e-6;
  }
  EXPECT_GT(at_limit, 12);  // binomial(60, 0.41): mean 25, 3σ 11.4
  EXPECT_LT(at_limit, 38);
}

TEST(Mutation, SwapsVelocityFunctionsAndPerturbsParameters) {
  const Database& db = builtin_database();
  const ActionDesc& walk = *db.find_action("walk");
  int swaps = 0;
  std::set<double> durations;
  for (std::uint64_t seed = 0; seed < 50; ++seed) {
    Result<Mutated> m = mutate(db, walk, seed);
    ASSERT_TRUE(m.ok());
    for (const MutationRecord& r : m->records)
      swaps += r.what.find("velocity") != std::string::npos;
    durations.insert(m->action.duration_s);
    test::expect_smooth(m->action, "mutated walk");
    if (HasFailure()) return;
  }
  EXPECT_GT(swaps, 10);
  EXPECT_GT(durations.size(), 40u);
}

// A leg's hip flexion, knee and ankle scale, swap and jitter together, so a foot the authored
// action keeps flat (ankle = knee − hip flexion + pelvis tilt, as the squat does from start to
// bottom) stays flat after mutation: scaled apart by the ±20% amplitude jitter the three would
// tilt the planted foot by up to ~15° at the bottom of the squat and the body would slide with it.
TEST(Mutation, ALegsHipKneeAndAnkleMoveTogether) {
  const Database& db = builtin_database();
  const int hip = find_dof("l_hip.flexion"), knee = find_dof("l_knee.flexion"),
            ankle = find_dof("l_ankle.flexion");
  const int tilt = kDofCount + static_cast<int>(RootChannel::kTilt);
  // The planted foot's pitch against the ground (0: flat; the thigh's pitch in space is the hip
  // flexion less the pelvis's anterior tilt).
  auto foot_pitch = [&](const Action& x, double t) {
    return x.channel(ankle).eval(t).value -
           (x.channel(knee).eval(t).value -
            (x.channel(hip).eval(t).value - x.channel(tilt).eval(t).value));
  };
  Action authored = built("squat");
  const double bottom = 1.0;  // s: the held bottom of the squat
  ASSERT_LT(authored.channel(tilt).eval(bottom).value, -5.0) << "the pelvis tucks under";
  ASSERT_NEAR(foot_pitch(authored, bottom), 0.0, 1.0);
  MutationOptions o;
  o.variation.strength = 0;  // the mutation's own draws only
  o.posture_scale = 0;
  double worst = 0, knee_min = 1e9, knee_max = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    Result<Mutated> m = mutate(db, *db.find_action("squat"), seed, o);
    ASSERT_TRUE(m.ok());
    const Action& x = m->action;
    for (double t = 0; t < 0.55 * x.duration_s; t += 0.01)
      worst = std::max(worst, std::abs(foot_pitch(x, t)));
    const double k = x.dofs[knee].eval(0.5 * x.duration_s).value;
    knee_min = std::min(knee_min, k);
    knee_max = std::max(knee_max, k);
  }
  EXPECT_LT(worst, 1.5) << "deg: the planted foot tilts";
  EXPECT_GT(knee_max - knee_min, 10.0) << "the squat depth really varies";
}

TEST(Mutation, StrengthZeroReproducesTheAuthoredAction) {
  const Database& db = builtin_database();
  MutationOptions o;
  o.strength = 0;
  Result<Mutated> m = mutate(db, *db.find_action("kick"), 99, o);
  ASSERT_TRUE(m.ok());
  Action a = built("kick");
  for (int d = 0; d < kDofCount; ++d)
    for (double t = 0; t < a.duration_s; t += 0.05)
      EXPECT_EQ(m->action.dofs[d].eval(t).value, a.dofs[d].eval(t).value);
}

TEST(Mutation, BadOptionsAreErrors) {
  const Database& db = builtin_database();
  MutationOptions o;
  o.strength = 1.5;
  Result<Mutated> m = mutate(db, db.actions.front(), 1, o);
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().what().find("1.5"), std::string::npos);
}

std::string motion_bytes(const std::string& action, std::uint64_t seed) {
  const Database& db = builtin_database();
  Result<Mutated> m = mutate(db, *db.find_action(action), seed);
  EXPECT_TRUE(m.ok());
  Result<Clip> clip = compile(m->action, CompileOptions{.fps = 30, .seed = seed, .mutated = true});
  EXPECT_TRUE(clip.ok());
  std::string path = ::testing::TempDir() + "/det_" + action + std::to_string(seed) + ".json";
  EXPECT_TRUE(write_motion_json(*clip, path).ok());
  Result<std::string> bytes = read_file(path);
  EXPECT_TRUE(bytes.ok());
  return bytes.ok() ? *bytes : "";
}

// Our own motion JSON is read back with errors that name the field, never exceptions, and a
// file describing more than kMaxDurationS of motion is refused before its frames are read.
TEST(MotionJson, BadFilesAreErrorsNamingTheField) {
  const nlohmann::json good = nlohmann::json::parse(motion_bytes("walk", 3));
  const std::string path = ::testing::TempDir() + "/bad_motion.json";
  auto expect = [&](const std::function<void(nlohmann::json&)>& change,
                    std::initializer_list<const char*> needles) {
    nlohmann::json j = good;
    change(j);
    ASSERT_TRUE(write_file_atomic(path, j.dump()).ok());
    Result<Clip> c = read_motion_json(path);
    ASSERT_FALSE(c.ok()) << *needles.begin();
    const std::string msg = c.error().what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    EXPECT_EQ(msg.find("[json.exception"), std::string::npos) << "no library internals: " << msg;
    for (const char* n : needles) EXPECT_NE(msg.find(n), std::string::npos) << n << " in " << msg;
  };
  expect([](nlohmann::json& j) { j["version"] = 2; }, {"version", "2 is not 1"});
  expect([](nlohmann::json& j) { j["colour"] = 1; }, {"colour", "unknown key"});
  expect([](nlohmann::json& j) { j["fps"] = 1e308; }, {"fps", "(0, 1000]"});
  expect([](nlohmann::json& j) { j["frames"] = 200000; }, {"frames", "200000", "600 s"});
  expect([](nlohmann::json& j) { j["angles_deg"][3][5] = "x"; },
         {"angles_deg[3][5]", "type must be number, but is string"});
  expect([](nlohmann::json& j) { j.erase("seed"); }, {"seed", "not found"});
  expect([](nlohmann::json& j) { j["root"][2] = 7; }, {"root[2]", "expected 4 or 7 values"});
  expect([](nlohmann::json& j) { j["labels"][0]["end_frame"] = "z"; },
         {"labels[0]", "type must be number"});
  // The good file itself reads back.
  ASSERT_TRUE(write_file_atomic(path, good.dump()).ok());
  EXPECT_TRUE(read_motion_json(path).ok());
}

TEST(Determinism, SameSeedSameBytesOtherSeedOtherBytes) {
  for (const char* a : {"walk", "punch", "clap"}) {
    std::string x = motion_bytes(a, 7);
    EXPECT_EQ(x, motion_bytes(a, 7)) << a;
    EXPECT_NE(x, motion_bytes(a, 8)) << a;
  }
}

TEST(Rng, StreamsAreAddressed) {
  Pcg32 a(hash_mix({1, 2, 3}));
  Pcg32 b(hash_mix({1, 2, 3}));
  Pcg32 c(hash_mix({1, 3, 2}));
  for (int i = 0; i < 100; ++i) {
    std::uint32_t x = a.next_u32();
    EXPECT_EQ(x, b.next_u32());
    EXPECT_NE(x, c.next_u32());
  }
  // Reference values pin the generator: changing it changes every dataset.
  Pcg32 ref(42, 54);
  EXPECT_EQ(ref.next_u32(), 0xa15c02b7u);
  EXPECT_EQ(ref.next_u32(), 0x7b47f409u);
  double lo = 1, hi = 0;
  for (int i = 0; i < 10000; ++i) {
    double u = a.uniform();
    lo = std::min(lo, u), hi = std::max(hi, u);
    EXPECT_LT(a.below(7), 7u);
  }
  EXPECT_LT(lo, 0.001);
  EXPECT_GT(hi, 0.999);
}

}  // namespace
}  // namespace farm::sim
