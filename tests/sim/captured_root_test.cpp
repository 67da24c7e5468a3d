// Captured motion keeps what it captured: spans cut from a capture, root.up (flight) and the
// pelvis channels in the captured units, root.forward/lateral corrections so that the compiled
// captured action travels like the capture, and the captured units shipped in the binary
// (assets/actions/captured/). The dev-set cases skip with a printed reason when
// ../shared/mocap-dev is absent.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include <farm/base/math.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/mocap.h>
#include <farm/sim/mutation.h>
#include <farm/sim/skeleton.h>

#include "test_util.h"
#include "tolerances.h"

namespace farm::sim {
namespace {

namespace fs = std::filesystem;

const fs::path kDev = fs::path(FARM_SOURCE_DIR) / ".." / "shared" / "mocap-dev";

#define SKIP_WITHOUT(path)                                                                       \
  do {                                                                                           \
    if (!fs::exists(path)) {                                                                     \
      std::printf("[  SKIPPED ] %s is absent (../shared/mocap-dev)\n", (path).string().c_str()); \
      GTEST_SKIP() << (path).string() << " is absent (../shared/mocap-dev)";                     \
    }                                                                                            \
  } while (false)

struct Imported {
  Retargeted rt;
  CaptureFit fit;
};

// read_capture → cut_capture → auto map → retarget → segment_and_fit → fit_root_travel.
Result<Imported> import_span(const fs::path& file, double begin_s, double end_s) {
  Result<BvhMotion> m = read_capture(file);
  if (!m.ok()) return m.error();
  Result<BvhMotion> cut = cut_capture(*m, begin_s, end_s);
  if (!cut.ok()) return cut.error();
  Result<BvhMap> map = auto_bvh_map(*cut);
  if (!map.ok()) return map.error();
  Result<Retargeted> rt = retarget(*cut, *map, "captured");
  if (!rt.ok()) return rt.error();
  Result<CaptureFit> fit = segment_and_fit(rt->clip);
  if (!fit.ok()) return fit.error();
  if (Status s = fit_root_travel(rt->clip, *fit); !s.ok()) return s.error();
  return Imported{std::move(rt).value(), std::move(fit).value()};
}

// The captured units of `fit` built and compiled at the capture's rate and stature.
Result<Clip> compile_fit(const Imported& im) {
  const Database db = captured_database(im.fit, "captured", "cap", "", true);
  const std::string text = database_json(db, "test");
  Result<Database> back = parse_database(text, "captured.json");
  if (!back.ok()) return back.error();
  Result<Action> a = build_action(*back, back->actions.front());
  if (!a.ok()) return a.error();
  if (Status s = check_limits(*a, "captured"); !s.ok()) return s.error();
  CompileOptions co;
  co.fps = im.rt.clip.fps;
  co.height_m = im.rt.clip.height_m;
  return compile(*a, co);
}

double mean_height(const Clip& c, double from_s, double to_s) {
  double sum = 0;
  int n = 0;
  for (int k = static_cast<int>(from_s * c.fps); k <= static_cast<int>(to_s * c.fps); ++k) {
    sum += c.root[static_cast<std::size_t>(k)].position_m.y;
    ++n;
  }
  return sum / n;
}

double top_height(const Clip& c) {
  double top = -1e9;
  for (const RootState& r : c.root) top = std::max(top, r.position_m.y);
  return top;
}

double horizontal_travel(const Clip& c) {
  const Vec3 d = c.root.back().position_m - c.root.front().position_m;
  return std::hypot(d.x, d.z);
}

// Every root-channel segment that is a whole actionlet has zero velocity at both ends and the
// velocity of every channel is continuous at every junction (C0/C1).
void expect_whole_and_smooth(const Action& a) {
  for (int c = 0; c < kChannelCount; ++c) {
    const Channel& ch = a.channel(c);
    for (std::size_t i = 0; i < ch.segments.size(); ++i) {
      const Segment& s = ch.segments[i];
      if (s.is_whole_actionlet()) {
        EXPECT_NEAR(s.eval(s.begin_s).rate, 0.0, 1e-9) << channel_name(c);
        EXPECT_NEAR(s.eval(s.end_s).rate, 0.0, 1e-9) << channel_name(c);
      }
      if (i + 1 < ch.segments.size()) {
        const Segment& n = ch.segments[i + 1];
        EXPECT_NEAR(s.eval(s.end_s).value, n.eval(n.begin_s).value, 1e-6) << channel_name(c);
        EXPECT_NEAR(s.eval(s.end_s).rate, n.eval(n.begin_s).rate, 1e-6) << channel_name(c);
      }
    }
  }
}

// Feet never sink below the ground and touch it whenever root.up is 0.
void expect_feet_on_the_ground(const Clip& c, const Action& a) {
  int touching = 0, grounded = 0;
  for (int k = 0; k < c.frames; ++k) {
    const RootState& r = c.root[static_cast<std::size_t>(k)];
    const double lowest = r.position_m.y + lowest_foot_height_m(c.angles(k), c.height_m, r);
    ASSERT_GT(lowest, -1e-6) << "frame " << k;
    const double up = a.root[static_cast<int>(RootChannel::kUp)].eval(k / c.fps).value;
    if (up <= 0) {
      ++grounded;
      if (lowest < 1e-6) ++touching;
    } else {
      EXPECT_NEAR(lowest, up, 1e-6) << "frame " << k;
    }
  }
  EXPECT_EQ(touching, grounded);
}

TEST(CapturedRoot, SpansAreCutAndBadSpansRefused) {
  BvhMotion m;
  m.source = "x.bvh";
  m.value_count = 1;
  m.frames = 121;
  m.fps = 120;
  for (int k = 0; k < m.frames; ++k) m.values.push_back(k);
  Result<BvhMotion> c = cut_capture(m, 0.25, 0.5);
  ASSERT_TRUE(c.ok()) << c.error().what();
  EXPECT_EQ(c->frames, 31);
  EXPECT_EQ(c->frame(0)[0], 30.0);
  EXPECT_EQ(c->frame(30)[0], 60.0);
  EXPECT_TRUE(cut_capture(m, 0, 1.0).ok());
  for (auto [b, e, what] : {std::tuple{-1.0, 0.5, "BEGIN ≥ 0"}, std::tuple{0.5, 0.5, "after BEGIN"},
                            std::tuple{0.0, 2.0, "beyond the capture's last frame at 1.000 s"},
                            std::tuple{0.501, 0.505, "need ≥ 2"}}) {
    Result<BvhMotion> bad = cut_capture(m, b, e);
    ASSERT_FALSE(bad.ok()) << b << ":" << e;
    EXPECT_NE(bad.error().what().find("x.bvh: span"), std::string::npos) << bad.error().what();
    EXPECT_NE(bad.error().what().find(what), std::string::npos) << bad.error().what();
  }
}

// A captured jump flies: before, the root was solved from the feet alone and the pelvis stayed
// near standing height; with root.up it rises as the capture does.
void check_jump(const fs::path& file, double begin_s, double end_s, double min_rise_m) {
  Result<Imported> im = import_span(file, begin_s, end_s);
  ASSERT_TRUE(im.ok()) << im.error().what();
  const Clip& cap = im->rt.clip;
  Result<Clip> after = compile_fit(*im);
  ASSERT_TRUE(after.ok()) << after.error().what();
  Imported feet_only = *im;
  feet_only.fit.up.clear();
  feet_only.fit.forward.clear();
  feet_only.fit.lateral.clear();
  Result<Clip> before = compile_fit(feet_only);
  ASSERT_TRUE(before.ok()) << before.error().what();
  const double cap_rise = top_height(cap) - mean_height(cap, 0, 0.1);
  const double rise_before = top_height(*before) - mean_height(*before, 0, 0.1);
  const double rise_after = top_height(*after) - mean_height(*after, 0, 0.1);
  std::printf(
      "  %s [%g, %g] s: captured pelvis rises %.2f m (flight %.2f m above the floor); compiled "
      "from the feet %.2f m, with root.up %.2f m; root.up RMS %.3f m; legs RMS %.2f deg\n",
      file.filename().string().c_str(), begin_s, end_s, cap_rise, im->fit.travel.flight_max_m,
      rise_before, rise_after, im->fit.up_rms_m, im->fit.legs_rms_deg);
  EXPECT_GE(rise_after, min_rise_m);
  EXPECT_GT(rise_after, rise_before + 0.1);
  EXPECT_NEAR(rise_after, cap_rise, 0.15);
  EXPECT_LT(im->fit.up_rms_m, 0.03);
  EXPECT_LT(im->fit.legs_rms_deg, 2 * test::kMocapWalkLegsRmsDeg);
  const Database db = captured_database(im->fit, "captured", "cap", "", true);
  ASSERT_NE(db.find_unit("cap_travel"), nullptr);
  ASSERT_NE(db.find_unit("cap_pelvis"), nullptr);
  Result<Action> a = build_action(db, db.actions.front());
  ASSERT_TRUE(a.ok()) << a.error().what();
  expect_whole_and_smooth(*a);
  expect_feet_on_the_ground(*after, *a);
}

TEST(CapturedRoot, CmuJumpsFlyAsCaptured) {
  SKIP_WITHOUT(kDev);
  // A counter-movement jump (the pelvis rises ~0.5 m) and 49_03's rebound jumps, whose pelvis
  // rises only 0.26 m above standing in the capture itself.
  check_jump(kDev / "jump" / "13_39.bvh", 0.14, 1.86, 0.3);
  check_jump(kDev / "jump" / "49_03.amc", 0.0, 3.66, 0.2);
}

// A captured walk travels like the capture (within 10%) and keeps its feet planted.
TEST(CapturedRoot, CmuWalkTravelsLikeTheCapture) {
  SKIP_WITHOUT(kDev);
  // 07_01 is a known residual (sim/README.md, "Travel"): its floor estimate leaves 9 cm of
  // false flight, through which the solve carries its velocity; it is reported, not bounded.
  for (const char* name : {"05_01.bvh", "07_01.bvh"}) {
    const bool bounded = std::string(name) == "05_01.bvh";
    Result<Imported> im = import_span(kDev / "walk" / name, 0, 2.6);
    ASSERT_TRUE(im.ok()) << im.error().what();
    Result<Clip> c = compile_fit(*im);
    ASSERT_TRUE(c.ok()) << c.error().what();
    const double captured = horizontal_travel(im->rt.clip);
    const double compiled = horizontal_travel(*c);
    std::printf(
        "  walk %s: captured %.2f m, from the feet %.2f m, compiled %.2f m (path RMS %.3f m -> "
        "%.3f m); contact speed p90 %.3f m/s; flight %.3f m; legs RMS %.2f deg\n",
        name, captured, im->fit.travel.solved_m, compiled, im->fit.travel.solved_rms_m,
        im->fit.travel.compiled_rms_m, contact_speed_p90(*c), im->fit.travel.flight_max_m,
        im->fit.legs_rms_deg);
    if (bounded) {
      EXPECT_NEAR(compiled, captured, 0.1 * captured);
      EXPECT_LT(im->fit.travel.flight_max_m, 0.05);
    }
    EXPECT_LE(im->fit.travel.compiled_rms_m, im->fit.travel.solved_rms_m);
    EXPECT_NEAR(im->fit.travel.compiled_m, compiled, 1e-9);
    EXPECT_LT(im->fit.legs_rms_deg, test::kMocapWalkLegsRmsDeg);
    const Database db = captured_database(im->fit, "captured", "cap", "", true);
    Result<Action> a = build_action(db, db.actions.front());
    ASSERT_TRUE(a.ok()) << a.error().what();
    expect_whole_and_smooth(*a);
    expect_feet_on_the_ground(*c, *a);
  }
}

// The shipped captured units: every action builds, compiles inside its limits with its feet on
// the ground, and mutation mixes captured and authored actionlets.
TEST(CapturedRoot, ShippedCapturedUnitsBuildCompileAndMix) {
  const Database& cap = builtin_captured_database();
  if (cap.actions.empty()) {
    std::printf("[  SKIPPED ] no captured units compiled in (assets/actions/captured/)\n");
    GTEST_SKIP() << "no captured units compiled in";
  }
  for (const char* name : {"walk", "run", "jump", "jump_forward", "wave", "punch", "sit_down",
                           "stand_up", "turn_around"})
    EXPECT_NE(cap.find_action(name), nullptr) << name;
  for (const ActionDesc& d : cap.actions) {
    Result<Action> a = build_action(cap, d);
    ASSERT_TRUE(a.ok()) << a.error().what();
    ASSERT_TRUE(check_limits(*a, d.name).ok()) << d.name;
    CompileOptions co;
    co.fps = 60;
    Result<Clip> c = compile(*a, co);
    ASSERT_TRUE(c.ok()) << c.error().what();
    expect_feet_on_the_ground(*c, *a);
  }
  Database mixed = cap;
  for (const UnitDesc& u : builtin_database().units) mixed.units.push_back(u);
  const std::vector<double> captured_T = test::actionlet_Ts(cap);
  int took = 0;
  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    MutationOptions mo;
    mo.T_jitter = 0;
    mo.swap_probability = 1;
    Result<Mutated> m = mutate(mixed, *builtin_database().find_action("walk"), seed, mo);
    ASSERT_TRUE(m.ok()) << m.error().what();
    took += test::actionlets_with_T(m->units, captured_T);
    // And the captured walk mutates (its own and authored velocity functions).
    Result<Mutated> mc = mutate(mixed, *cap.find_action("walk"), seed);
    ASSERT_TRUE(mc.ok()) << mc.error().what();
    EXPECT_TRUE(check_limits(mc->action, "mutated captured walk").ok());
  }
  EXPECT_GT(took, 0);
}

}  // namespace
}  // namespace farm::sim
