// Motion capture: the general BVH reader (third-party CMU and Daz files, small files written here,
// malformed input), retargeting (our own export round trip, the CMU walk looks like a walk),
// segmentation and fitting (known actionlets recovered; the CMU walk re-synthesised), and the
// captured action units (they parse, build and mutate).

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <glm/gtc/matrix_transform.hpp>

#include <farm/base/math.h>
#include <farm/base/rng.h>
#include <farm/sim/bvh.h>
#include <farm/sim/channel.h>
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

// ../shared/assets-thirdparty/README.md lists the facts asserted here.
const fs::path kAssets = fs::path(FARM_SOURCE_DIR) / ".." / "shared" / "assets-thirdparty";
const fs::path kWalk = kAssets / "mocap-cmu-walk-delfem2" / "walk.bvh";
const fs::path kPirouette = kAssets / "mocap-cmu-pirouette" / "pirouette.bvh";

#define SKIP_WITHOUT(path)                                                           \
  do {                                                                               \
    if (!fs::exists(path)) {                                                         \
      std::printf("[  SKIPPED ] %s is absent (../shared/assets-thirdparty)\n",       \
                  (path).string().c_str());                                          \
      GTEST_SKIP() << (path).string() << " is absent (../shared/assets-thirdparty)"; \
    }                                                                                \
  } while (false)

double dof_at(const Clip& c, int k, int d) {
  return c.angles_deg[static_cast<std::size_t>(k) * kDofCount + d];
}

std::vector<double> series(const Clip& c, int d) {
  std::vector<double> s(static_cast<std::size_t>(c.frames));
  for (int k = 0; k < c.frames; ++k) s[static_cast<std::size_t>(k)] = dof_at(c, k, d);
  return s;
}

double correlation(const std::vector<double>& a, const std::vector<double>& b) {
  double ma = 0, mb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ma += a[i] / static_cast<double>(a.size());
    mb += b[i] / static_cast<double>(b.size());
  }
  double ab = 0, aa = 0, bb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ab += (a[i] - ma) * (b[i] - mb);
    aa += (a[i] - ma) * (a[i] - ma);
    bb += (b[i] - mb) * (b[i] - mb);
  }
  return ab / std::sqrt(aa * bb);
}

Retargeted retargeted(const fs::path& file, const char* map) {
  Result<BvhMotion> m = read_bvh_motion(file);
  EXPECT_TRUE(m.ok()) << (m.ok() ? "" : m.error().what());
  if (!m.ok()) return {};
  const BvhMap* bm = builtin_bvh_map(map);
  EXPECT_NE(bm, nullptr) << map;
  if (bm == nullptr) return {};
  Result<Retargeted> r = retarget(*m, *bm, file.stem().string());
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().what());
  return r.ok() ? std::move(r).value() : Retargeted{};
}

// ---------------------------------------------------------------------------------------------
// Third-party files.

TEST(MocapReader, ParsesCmuNamingWithItsInsertedTPose) {
  SKIP_WITHOUT(kWalk);
  Result<BvhMotion> m = read_bvh_motion(kWalk);
  ASSERT_TRUE(m.ok()) << m.error().what();
  EXPECT_EQ(m->joints.size(), 31u);
  EXPECT_EQ(m->value_count, 96);
  EXPECT_TRUE(m->skipped_first_frame);
  EXPECT_EQ(m->frames, 343);  // 344 in the file, the first is the converter's T-pose
  EXPECT_EQ(m->fps, 120.0);
  EXPECT_EQ(m->unit, "CMU units");
  EXPECT_NEAR(m->scale_m, 0.0254 / 0.45, 1e-12);
  EXPECT_NEAR(m->rest_height_units, 25.2, 0.05);
  ASSERT_GE(m->find("LeftUpLeg"), 0);
  const BvhJoint& leg = m->joints[static_cast<std::size_t>(m->find("LeftUpLeg"))];
  ASSERT_EQ(leg.channels.size(), 3u);
  EXPECT_EQ(leg.channels[0], BvhChannel::kZrotation);
  EXPECT_EQ(leg.channels[1], BvhChannel::kYrotation);
  EXPECT_EQ(leg.channels[2], BvhChannel::kXrotation);
  EXPECT_EQ(m->joints[0].channels.size(), 6u);

  BvhReadOptions keep;
  keep.first_frame = FirstFrame::kKeep;
  Result<BvhMotion> all = read_bvh_motion(kWalk, keep);
  ASSERT_TRUE(all.ok()) << all.error().what();
  EXPECT_EQ(all->frames, 344);
  EXPECT_FALSE(all->skipped_first_frame);
  EXPECT_EQ(all->frame(1)[5], m->frame(0)[5]);
}

TEST(MocapReader, ParsesDazNamingInCentimetres) {
  SKIP_WITHOUT(kPirouette);
  Result<BvhMotion> m = read_bvh_motion(kPirouette);
  ASSERT_TRUE(m.ok()) << m.error().what();
  EXPECT_EQ(m->joints.size(), 43u);
  EXPECT_EQ(m->value_count, 132);
  EXPECT_EQ(m->unit, "centimetres");
  EXPECT_EQ(m->fps, 120.0);
  const BvhJoint& thigh = m->joints[static_cast<std::size_t>(m->find("lThigh"))];
  ASSERT_EQ(thigh.channels.size(), 3u);
  EXPECT_EQ(thigh.channels[1], BvhChannel::kXrotation);  // Zrot Xrot Yrot
  Retargeted r = retargeted(kPirouette, "daz");
  ASSERT_GT(r.clip.frames, 0);
  EXPECT_GT(r.report.height_m, 1.5);
  EXPECT_LT(r.report.height_m, 1.95);
  // A pirouette turns: more than one and a half revolutions over the clip.
  EXPECT_GT(std::abs(r.clip.root.back().yaw_deg - r.clip.root.front().yaw_deg), 540.0);
  for (int k = 0; k < r.clip.frames; ++k)
    for (int d = 0; d < kDofCount; ++d) {
      ASSERT_GE(dof_at(r.clip, k, d), dofs()[d].min_deg);
      ASSERT_LE(dof_at(r.clip, k, d), dofs()[d].max_deg);
    }
}

TEST(MocapRetarget, CmuWalkLooksLikeAWalk) {
  SKIP_WITHOUT(kWalk);
  Retargeted r = retargeted(kWalk, "cmu");
  ASSERT_EQ(r.clip.frames, 343);
  const Clip& c = r.clip;
  EXPECT_GT(r.report.height_m, 1.6);
  EXPECT_LT(r.report.height_m, 1.95);
  for (const char* side : {"l", "r"}) {
    const std::vector<double> knee = series(c, find_dof(fmt::format("{}_knee.flexion", side)));
    const std::vector<double> hip = series(c, find_dof(fmt::format("{}_hip.flexion", side)));
    const auto [klo, khi] = std::minmax_element(knee.begin(), knee.end());
    const auto [hlo, hhi] = std::minmax_element(hip.begin(), hip.end());
    std::printf("%s knee %.1f..%.1f deg, hip %.1f..%.1f deg\n", side, *klo, *khi, *hlo, *hhi);
    // Normal gait (Winter 2009, Fig. 4.x): knee ≈ 0–10° at heel strike to 60–70° in swing, hip
    // ≈ +30° at heel strike to −10..−20° at toe-off.
    EXPECT_LT(*klo, 15.0) << side;
    EXPECT_GT(*khi, 50.0) << side;
    EXPECT_LT(*khi, 80.0) << side;
    EXPECT_GT(*hhi, 20.0) << side;
    EXPECT_LT(*hhi, 40.0) << side;
    EXPECT_LT(*hlo, -10.0) << side;
    EXPECT_GT(*hlo, -30.0) << side;
  }
  // The legs alternate, and each arm swings with the opposite leg.
  EXPECT_LT(correlation(series(c, find_dof("l_hip.flexion")), series(c, find_dof("r_hip.flexion"))),
            -0.5);
  // The body travels forward (+Z, where it faces) at a walking speed, the pelvis at hip height.
  const double dz = c.root.back().position_m.z - c.root.front().position_m.z;
  const double speed = dz / ((c.frames - 1) / c.fps);
  EXPECT_GT(speed, 0.8);
  EXPECT_LT(speed, 1.8);
  for (const RootState& s : c.root) {
    EXPECT_GT(s.position_m.y, 0.45 * r.report.height_m);
    EXPECT_LT(s.position_m.y, 0.6 * r.report.height_m);
  }
}

// ---------------------------------------------------------------------------------------------
// Small files written here.

// Root with ZYX rotation (cgspeed's root order is Z Y X), a child with ZXY (Daz order), an End
// Site, CRLF line endings.
std::string small_bvh(const std::vector<std::array<double, 9>>& frames, const char* eol) {
  std::string s = fmt::format(
      "HIERARCHY{0}ROOT Hips{0}{{{0}\tOFFSET 0 0 0{0}"
      "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation{0}"
      "\tJOINT Chest{0}\t{{{0}\t\tOFFSET 0 10 0{0}\t\tCHANNELS 3 Zrotation Xrotation Yrotation{0}"
      "\t\tEnd Site{0}\t\t{{{0}\t\t\tOFFSET 0 5 1{0}\t\t}}{0}\t}}{0}}}{0}"
      "MOTION{0}Frames: {1}{0}Frame Time: 0.0333333{0}",
      eol, frames.size());
  for (const auto& f : frames) {
    for (std::size_t i = 0; i < f.size(); ++i) s += fmt::format("{}{}", i ? " " : "", f[i]);
    s += eol;
  }
  return s;
}

Mat3 rot(const Vec3& axis, double deg) {
  return Mat3(glm::rotate(Mat4(1.0), deg_to_rad(deg), axis));
}

TEST(MocapReader, SmallFileWithZyxAndZxyOrdersAndCrlf) {
  const std::vector<std::array<double, 9>> frames{{1, 2, 3, 30, -20, 10, 15, 25, -35},
                                                  {4, 5, 6, -60, 45, 5, -10, 70, 20}};
  for (const char* eol : {"\r\n", "\n", "\r"}) {
    Result<BvhMotion> m = parse_bvh_motion(small_bvh(frames, eol), "small.bvh");
    ASSERT_TRUE(m.ok()) << m.error().what();
    ASSERT_EQ(m->frames, 2);
    EXPECT_EQ(m->fps, 30.0);
    ASSERT_EQ(m->joints.size(), 2u);
    EXPECT_TRUE(m->joints[1].has_end_site);
    EXPECT_EQ(m->joints[1].end_site, Vec3(0, 5, 1));
    std::vector<Mat3> w(2);
    std::vector<Vec3> p(2);
    for (int k = 0; k < 2; ++k) {
      bvh_pose(*m, k, w, p);
      const auto& f = frames[static_cast<std::size_t>(k)];
      // BVH: rotations apply in the listed order, R = R(c1) · R(c2) · R(c3) (intrinsic).
      const Mat3 root = rot({0, 0, 1}, f[3]) * rot({0, 1, 0}, f[4]) * rot({1, 0, 0}, f[5]);
      const Mat3 chest = root * rot({0, 0, 1}, f[6]) * rot({1, 0, 0}, f[7]) * rot({0, 1, 0}, f[8]);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
          EXPECT_NEAR(w[0][i][j], root[i][j], 1e-12);
          EXPECT_NEAR(w[1][i][j], chest[i][j], 1e-12);
        }
      EXPECT_NEAR(glm::length(p[0] - Vec3(f[0], f[1], f[2])), 0.0, 1e-12);
      EXPECT_NEAR(glm::length(p[1] - (p[0] + root * Vec3(0, 10, 0))), 0.0, 1e-12);
    }
  }
}

TEST(MocapReader, InsertedTPoseIsSkippedOnlyWhenAskedOrDetected) {
  std::vector<std::array<double, 9>> frames{{0, 0, 0, 0, 0, 0, 0, 0, 0},
                                            {1, 2, 3, 30, -20, 10, 15, 25, -35},
                                            {1, 2, 3, 31, -21, 11, 16, 26, -34}};
  const std::string text = small_bvh(frames, "\r\n");
  BvhReadOptions o;
  o.scale_m = 0.1;
  Result<BvhMotion> a = parse_bvh_motion(text, "t.bvh", o);
  ASSERT_TRUE(a.ok()) << a.error().what();
  EXPECT_TRUE(a->skipped_first_frame);
  EXPECT_EQ(a->frames, 2);
  EXPECT_EQ(a->unit, "given");
  o.first_frame = FirstFrame::kKeep;
  Result<BvhMotion> b = parse_bvh_motion(text, "t.bvh", o);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->frames, 3);
  // A first frame that continues the motion is kept by kAuto.
  frames[0] = {1, 2, 3, 29, -19, 9, 14, 24, -36};
  o.first_frame = FirstFrame::kAuto;
  Result<BvhMotion> c = parse_bvh_motion(small_bvh(frames, "\n"), "t.bvh", o);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->frames, 3);
  o.first_frame = FirstFrame::kSkip;
  Result<BvhMotion> d = parse_bvh_motion(small_bvh(frames, "\n"), "t.bvh", o);
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->frames, 2);
}

TEST(MocapReader, UnitOfAnUnusualHeightMustBeGiven) {
  // The small file is 16 units tall: read as CMU units; scaled ×1000 it fits no human unit.
  std::string text = small_bvh({{0, 0, 0, 1, 2, 3, 4, 5, 6}}, "\n");
  Result<BvhMotion> cmu = parse_bvh_motion(text, "s.bvh");
  ASSERT_TRUE(cmu.ok()) << cmu.error().what();
  EXPECT_EQ(cmu->unit, "CMU units");
  std::string big = text;
  big.replace(big.find("OFFSET 0 10 0"), 13, "OFFSET 0 9000 0");
  Result<BvhMotion> bad = parse_bvh_motion(big, "big.bvh");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().what().find("give the scale"), std::string::npos) << bad.error().what();
  BvhReadOptions o;
  o.scale_m = 0.0002;
  EXPECT_TRUE(parse_bvh_motion(big, "big.bvh", o).ok());
}

struct Malformed {
  const char* what;
  std::string text;
  int line;
  const char* needle;
};

TEST(MocapReader, MalformedFilesGiveAnErrorNamingTheLine) {
  const std::string good =
      small_bvh({{1, 2, 3, 4, 5, 6, 7, 8, 9}, {1, 2, 3, 4, 5, 6, 7, 8, 9}}, "\r\n");
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string s = good;
    s.replace(s.find(from), from.size(), to);
    return s;
  };
  // Lines: 1 HIERARCHY, 2 ROOT, 3 {, 4 OFFSET, 5 CHANNELS 6, 6 JOINT, 7 {, 8 OFFSET, 9 CHANNELS 3,
  // 10 End Site, 11 {, 12 OFFSET, 13 }, 14 }, 15 }, 16 MOTION, 17 Frames, 18 Frame Time, 19–20.
  const std::vector<Malformed> cases{
      {"missing MOTION", good.substr(0, good.find("MOTION")), 16, "no MOTION section"},
      {"MOTION misspelt", replaced("MOTION", "MOTON"), 16, "expected MOTION"},
      {"too few channel names",
       replaced("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation"), 10,
       "names 2 channel(s), expected 3"},
      {"too many channel names", replaced("CHANNELS 3 Zrotation", "CHANNELS 2 Zrotation"), 9,
       "more channel names than its count"},
      {"bad channel count", replaced("CHANNELS 3", "CHANNELS x"), 9, "the count must be 0 to 6"},
      {"frame with too few values", replaced("7 8 9\r\n1", "7 8\r\n1"), 19,
       "has 8 values, expected 9"},
      {"frame with too many values", replaced("7 8 9\r\n1", "7 8 9 10\r\n1"), 19,
       "more values than the 9 channels"},
      {"non-numeric value", replaced("4 5 6 7", "4 5 six 7"), 19, "found 'six'"},
      {"non-numeric offset", replaced("OFFSET 0 10 0", "OFFSET 0 ten 0"), 8,
       "expected the y offset of joint 'Chest'"},
      {"truncated in the frames", good.substr(0, good.rfind("1 2 3")), 20, "truncated"},
      {"truncated mid-frame", good.substr(0, good.rfind(" 5 6")), 20, "truncated"},
      {"truncated in the hierarchy", good.substr(0, good.find("End Site")), 10,
       "the file ends inside joint 'Chest'"},
      {"zero frame time", replaced("0.0333333", "0"), 18, "must be > 0"},
      // Rates and lengths past kMaxFps and kMaxDurationS, refused before anything is reserved.
      {"frame time of 1e-300 s", replaced("0.0333333", "1e-300"), 18, "at most 1000 fps"},
      {"two billion frames", replaced("Frames: 2", "Frames: 2000000000"), 17,
       "more than 600 s at 30 fps"},
  };
  for (const Malformed& c : cases) {
    Result<BvhMotion> m = parse_bvh_motion(c.text, "bad.bvh");
    ASSERT_FALSE(m.ok()) << c.what;
    const std::string e = m.error().what();
    EXPECT_NE(e.find(fmt::format("bad.bvh:{}:", c.line)), std::string::npos) << c.what << ": " << e;
    EXPECT_NE(e.find(c.needle), std::string::npos) << c.what << ": " << e;
    EXPECT_EQ(e.find('\n'), std::string::npos) << c.what << ": one line: " << e;
  }
}

// ---------------------------------------------------------------------------------------------
// Maps.

TEST(MocapMap, ShippedMapsLoadAndBadMapsAreRefused) {
  for (std::string_view n : builtin_bvh_map_names()) EXPECT_NE(builtin_bvh_map(n), nullptr) << n;
  EXPECT_EQ(builtin_bvh_map("nope"), nullptr);
  for (const char* file : {"cmu.json", "daz.json"}) {
    Result<BvhMap> m = load_bvh_map(fs::path(FARM_SOURCE_DIR) / "assets" / "mocap" / file);
    ASSERT_TRUE(m.ok()) << m.error().what();
    EXPECT_EQ(m->joints[find_joint("l_knee")],
              std::string(file) == "cmu.json" ? "LeftLeg" : "lShin");
  }
  const std::string head = R"({"format": "actionfarm.bvh_map", "version": 1, )";
  struct Case {
    std::string json;
    const char* needle;
  };
  const std::vector<Case> cases{
      {head + R"("joints": {"sacroiliac": "Hips"}})", "joints.vl5: missing"},
      {head + R"("joints": {"pelvis": "Hips"}})", "'pelvis' is not one of our 15 joints"},
      {head + R"("joints": {}, "extra": 1})", "extra: unknown key"},
      {R"({"format": "other", "version": 1, "joints": {}})", "expected \"actionfarm.bvh_map\""},
      {head + R"("joints": {"sacroiliac": 3}})", "expected a BVH joint name"},
  };
  for (const Case& c : cases) {
    Result<BvhMap> m = parse_bvh_map(c.json, "m.json");
    ASSERT_FALSE(m.ok()) << c.json;
    EXPECT_NE(m.error().what().find(c.needle), std::string::npos) << m.error().what();
  }
  // A map naming a joint the file lacks.
  BvhMap cmu = *builtin_bvh_map("cmu");
  Result<BvhMotion> small =
      parse_bvh_motion(small_bvh({{0, 0, 0, 1, 2, 3, 4, 5, 6}}, "\n"), "s.bvh");
  ASSERT_TRUE(small.ok());
  Result<Retargeted> r = retarget(*small, cmu, "x");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("'Spine1' is not a joint of s.bvh"), std::string::npos)
      << r.error().what();
}

// ---------------------------------------------------------------------------------------------
// Our export → general reader → retarget.

Clip compiled(const std::string& name, double fps) {
  Action a = test::built(name);
  CompileOptions o;
  o.fps = fps;
  o.height_m = 1.62;
  Result<Clip> c = compile(a, o);
  EXPECT_TRUE(c.ok()) << name << ": " << (c.ok() ? "" : c.error().what());
  return c.ok() ? std::move(c).value() : Clip{};
}

void expect_round_trip(const Clip& want, const std::string& what) {
  Result<BvhMotion> m = parse_bvh_motion(bvh_text(want), what);
  ASSERT_TRUE(m.ok()) << m.error().what();
  EXPECT_FALSE(m->skipped_first_frame) << what;
  EXPECT_EQ(m->unit, "metres");
  Result<Retargeted> r = retarget(*m, *builtin_bvh_map("actionfarm"), what);
  ASSERT_TRUE(r.ok()) << r.error().what();
  const Clip& got = r->clip;
  ASSERT_EQ(got.frames, want.frames);
  EXPECT_EQ(got.fps, want.fps);
  EXPECT_NEAR(got.height_m, want.height_m, 1e-9);
  EXPECT_EQ(r->report.clamped_total, 0);
  double worst = 0, worst_m = 0;
  for (std::size_t i = 0; i < want.angles_deg.size(); ++i)
    worst = std::max(worst, std::abs(got.angles_deg[i] - want.angles_deg[i]));
  for (int k = 0; k < want.frames; ++k) {
    worst_m = std::max(worst_m, glm::length(got.root[static_cast<std::size_t>(k)].position_m -
                                            want.root[static_cast<std::size_t>(k)].position_m));
    // The pelvis comes back as heading (its rotation folded in), tilt and obliquity.
    const RootState &g = got.root[static_cast<std::size_t>(k)],
                    &w = want.root[static_cast<std::size_t>(k)];
    EXPECT_NEAR(g.yaw_deg + g.rotation_deg, w.yaw_deg + w.rotation_deg, test::kMocapRoundTripDeg)
        << what << " frame " << k;
    EXPECT_NEAR(g.tilt_deg, w.tilt_deg, test::kMocapRoundTripDeg) << what << " frame " << k;
    EXPECT_NEAR(g.obliquity_deg, w.obliquity_deg, test::kMocapRoundTripDeg)
        << what << " frame " << k;
  }
  EXPECT_LT(worst, test::kMocapRoundTripDeg) << what;
  EXPECT_LT(worst_m, test::kMocapRoundTripM) << what;
}

TEST(MocapRetarget, OurBvhExportReadsBackToIdenticalAngles) {
  for (const char* name : {"walk", "run", "kick", "turn_around", "squat"})
    expect_round_trip(compiled(name, 30.0), name);
  // Random in-range poses away from the Euler singularity of the 3-DOF joints (middle angle ±90°).
  Pcg32 rng(hash_mix({91, static_cast<std::uint64_t>(Stream::kMotion)}));
  Clip c;
  c.name = "random";
  c.fps = 24;
  c.frames = 60;
  c.height_m = 1.9;
  for (int k = 0; k < c.frames; ++k) {
    for (const DofInfo& d : dofs()) {
      const bool middle = joints()[d.joint].dof_count == 3 && d.axis == Axis::kZ;
      const double lo = middle ? std::max(d.min_deg, -80.0) : d.min_deg;
      const double hi = middle ? std::min(d.max_deg, 80.0) : d.max_deg;
      c.angles_deg.push_back(rng.uniform(lo, hi));
    }
    RootState r;
    r.position_m = Vec3(rng.uniform(-5.0, 5.0), rng.uniform(0.5, 1.2), rng.uniform(-5.0, 5.0));
    r.yaw_deg = rng.uniform(-170.0, 170.0);
    c.root.push_back(r);
  }
  c.rates_deg_s.assign(c.angles_deg.size(), 0.0);
  // The heading is unwrapped from frame to frame; keep successive frames within 180° of each other.
  for (int k = 1; k < c.frames; ++k)
    c.root[static_cast<std::size_t>(k)].yaw_deg =
        c.root[static_cast<std::size_t>(k - 1)].yaw_deg +
        std::remainder(c.root[static_cast<std::size_t>(k)].yaw_deg -
                           c.root[static_cast<std::size_t>(k - 1)].yaw_deg,
                       170.0);
  expect_round_trip(c, "random");
  // The strict reader of our own files still reads what the general one does.
  Result<Clip> strict = parse_bvh(bvh_text(c), "random");
  ASSERT_TRUE(strict.ok()) << strict.error().what();
}

// ---------------------------------------------------------------------------------------------
// Segmentation and fitting.

TEST(MocapSegmentation, ZeroPhaseFilterHasNoLagAndIsMinus3DbAtItsCutoff) {
  const double fps = 120, fc = 6;
  for (double f : {1.0, 6.0, 20.0}) {
    std::vector<double> x(1200);
    for (std::size_t k = 0; k < x.size(); ++k)
      x[k] = std::sin(2 * kPi * f * static_cast<double>(k) / fps);
    const std::vector<double> y = lowpass_zero_phase(x, fps, fc);
    // Gain and phase from the middle (away from the padding): project onto sin and cos.
    double s = 0, c = 0;
    for (std::size_t k = 300; k < 900; ++k) {
      const double t = 2 * kPi * f * static_cast<double>(k) / fps;
      s += y[k] * std::sin(t);
      c += y[k] * std::cos(t);
    }
    const double gain = 2 * std::hypot(s, c) / 600, phase = std::atan2(c, s);
    EXPECT_NEAR(phase, 0.0, 1e-3) << f << " Hz";
    if (f == 1.0) {
      EXPECT_NEAR(gain, 1.0, 0.01);
    } else if (f == 6.0) {
      EXPECT_NEAR(gain, std::sqrt(0.5), 0.03);
    } else {
      EXPECT_LT(gain, 0.05);
    }
  }
}

struct Known {
  bool actionlet;
  double amplitude, duration_s, T;
};

// A clip whose DOFs are made of known actionlets and silences, at 120 fps.
Clip synthetic(const std::array<std::vector<Known>, 2>& plan, const std::array<int, 2>& dof,
               const std::array<double, 2>& start, double duration_s) {
  Clip c;
  c.name = "synthetic";
  c.fps = 120;
  c.frames = static_cast<int>(std::floor(duration_s * c.fps)) + 1;
  c.angles_deg.assign(static_cast<std::size_t>(c.frames) * kDofCount, 0.0);
  c.rates_deg_s.assign(c.angles_deg.size(), 0.0);
  c.root.assign(static_cast<std::size_t>(c.frames), RootState{});
  for (int i = 0; i < 2; ++i) {
    Channel ch;
    ch.rest = start[i];
    double t = 0, v = start[i];
    for (const Known& k : plan[i]) {
      Segment s;
      s.kind = k.actionlet ? SegmentKind::kActionlet : SegmentKind::kSilence;
      s.begin_s = t;
      s.end_s = t + k.duration_s;
      s.piece.kind = k.actionlet ? PieceKind::kProfile : PieceKind::kHold;
      s.piece.t0 = t;
      s.piece.t1 = s.end_s;
      s.piece.start = v;
      s.piece.amplitude = k.actionlet ? k.amplitude : 0.0;
      s.piece.T = k.T;
      v += s.piece.amplitude;
      t = s.end_s;
      ch.segments.push_back(s);
    }
    for (int k = 0; k < c.frames; ++k)
      c.angles_deg[static_cast<std::size_t>(k) * kDofCount + dof[i]] = ch.eval(k / c.fps).value;
  }
  return c;
}

TEST(MocapSegmentation, KnownActionletsAreRecovered) {
  // Knee: reversals, a silence, different T; hip: a silence first, then reversals.
  const std::array<std::vector<Known>, 2> plan{{
      {{true, 40, 0.4037, 0.35},
       {true, -30, 0.5121, 0.6},
       {false, 0, 0.3043, 0},
       {true, 50, 0.4519, 0.5},
       {true, -55, 0.5533, 0.42},
       {false, 0, 0.4, 0},
       {true, 25, 0.3511, 0.3},
       {false, 0, 0.2, 0}},
      {{false, 0, 0.25, 0},
       {true, 35, 0.6013, 0.45},
       {true, -45, 0.7029, 0.55},
       {true, 20, 0.4502, 0.62},
       {false, 0, 0.3, 0},
       {true, -25, 0.5, 0.38},
       {false, 0, 0.4721, 0}},
  }};
  const std::array<int, 2> dof{find_dof("l_knee.flexion"), find_dof("l_hip.flexion")};
  double duration = 0;
  for (const auto& p : plan) {
    double d = 0;
    for (const Known& k : p) d += k.duration_s;
    duration = std::max(duration, d);
  }
  const Clip c = synthetic(plan, dof, {5.0, 10.0}, duration);
  Result<CaptureFit> fit = segment_and_fit(c);
  ASSERT_TRUE(fit.ok()) << fit.error().what();
  for (int i = 0; i < 2; ++i) {
    std::vector<Known> want;
    std::vector<double> bounds;
    double t = 0;
    for (const Known& k : plan[static_cast<std::size_t>(i)]) {
      if (k.actionlet) {
        want.push_back(k);
        bounds.push_back(t);
        bounds.push_back(t + k.duration_s);
      }
      t += k.duration_s;
    }
    std::vector<CapturedSegment> got;
    for (const CapturedSegment& s : fit->dofs[static_cast<std::size_t>(dof[i])])
      if (s.actionlet) got.push_back(s);
    ASSERT_EQ(got.size(), want.size()) << dofs()[dof[i]].name;
    for (std::size_t j = 0; j < got.size(); ++j) {
      const std::string what = fmt::format("{} actionlet {}", dofs()[dof[i]].name, j);
      EXPECT_NEAR(got[j].begin_s, bounds[2 * j], test::kMocapBoundaryS) << what;
      EXPECT_NEAR(got[j].end_s, bounds[2 * j + 1], test::kMocapBoundaryS) << what;
      EXPECT_NEAR(got[j].T, want[j].T, test::kMocapT) << what;
      EXPECT_NEAR(got[j].amplitude_deg, want[j].amplitude, 0.05) << what;
      // Eq. 4–5 hold for the fitted piece.
      EXPECT_GT(got[j].T, 0.0);
      EXPECT_LT(got[j].T, 1.0);
      EXPECT_GT(got[j].end_s, got[j].begin_s);
    }
    EXPECT_LT(fit->dof_rms_deg[dof[i]], test::kMocapSyntheticRmsDeg) << dofs()[dof[i]].name;
  }
  // A DOF that never moves is one silence.
  const auto& still = fit->dofs[static_cast<std::size_t>(find_dof("r_knee.flexion"))];
  ASSERT_EQ(still.size(), 1u);
  EXPECT_FALSE(still[0].actionlet);
  EXPECT_NEAR(still[0].end_s, (c.frames - 1) / c.fps, 1e-12);
}

TEST(MocapSegmentation, NoiseBelowTheDeadBandMakesNoMicroActionlets) {
  const std::array<std::vector<Known>, 2> plan{
      {{{true, 40, 0.5, 0.4}, {true, -40, 0.5, 0.6}}, {{false, 0, 1.0, 0}}}};
  const std::array<int, 2> dof{find_dof("l_knee.flexion"), find_dof("l_hip.flexion")};
  Clip c = synthetic(plan, dof, {5.0, 0.0}, 1.0);
  Pcg32 rng(hash_mix({7, static_cast<std::uint64_t>(Stream::kMotion)}));
  for (double& a : c.angles_deg) a += rng.uniform(-0.3, 0.3);
  Result<CaptureFit> fit = segment_and_fit(c);
  ASSERT_TRUE(fit.ok()) << fit.error().what();
  for (int d = 0; d < kDofCount; ++d) {
    int n = 0;
    for (const CapturedSegment& s : fit->dofs[static_cast<std::size_t>(d)]) n += s.actionlet;
    EXPECT_EQ(n, d == dof[0] ? 2 : 0) << dofs()[d].name;
  }
}

// Every actionlet of a fit: 0 < T < 1, positive duration, non-zero amplitude, and the smoothed
// data moves its way between its ends (no reversal beyond the dead band inside it: Eq. 4–5).
void expect_eq4_eq5(const Clip& c, const CaptureFit& fit, const SegmentOptions& opt) {
  for (int d = 0; d < kDofCount; ++d) {
    const std::vector<double> x = series(c, d);
    const std::vector<double> s = lowpass_zero_phase(x, c.fps, opt.cutoff_hz);
    double t = 0;
    for (const CapturedSegment& seg : fit.dofs[static_cast<std::size_t>(d)]) {
      EXPECT_NEAR(seg.begin_s, t, 1e-9) << dofs()[d].name << ": pieces are contiguous";
      t = seg.end_s;
      if (!seg.actionlet) continue;
      EXPECT_GT(seg.T, 0.0);
      EXPECT_LT(seg.T, 1.0);
      EXPECT_GT(seg.end_s, seg.begin_s);
      EXPECT_NE(seg.amplitude_deg, 0.0);
      const double dir = seg.amplitude_deg > 0 ? 1.0 : -1.0;
      double extreme = -1e300;
      const int k0 = static_cast<int>(std::ceil(seg.begin_s * c.fps));
      const int k1 = static_cast<int>(std::floor(seg.end_s * c.fps));
      for (int k = k0; k <= k1; ++k) {
        const double v = dir * s[static_cast<std::size_t>(k)];
        extreme = std::max(extreme, v);
        EXPECT_LT(extreme - v, opt.dead_band_deg + 1e-9)
            << dofs()[d].name << " reverses inside [" << seg.begin_s << ", " << seg.end_s << "]";
      }
    }
    EXPECT_NEAR(t, (c.frames - 1) / c.fps, 1e-9) << dofs()[d].name;
  }
}

TEST(MocapSegmentation, CmuWalkIsReSynthesisedWithinTheThreshold) {
  SKIP_WITHOUT(kWalk);
  Retargeted r = retargeted(kWalk, "cmu");
  ASSERT_GT(r.clip.frames, 0);
  const SegmentOptions opt;
  Result<CaptureFit> fit = segment_and_fit(r.clip, opt);
  ASSERT_TRUE(fit.ok()) << fit.error().what();
  std::printf("CMU walk: %d actionlets, RMS %.3f deg over all DOFs, %.3f deg over the legs\n",
              fit->actionlet_count(), fit->rms_deg, fit->legs_rms_deg);
  for (int d = 12; d < kDofCount; ++d)
    std::printf("  %-20s %.3f deg\n", std::string(dofs()[d].name).c_str(), fit->dof_rms_deg[d]);
  EXPECT_LT(fit->legs_rms_deg, test::kMocapWalkLegsRmsDeg);
  // About three gait cycles: 2 hip-flexion actionlets and 4 knee actionlets per cycle.
  for (const char* name : {"l_hip.flexion", "r_hip.flexion", "l_knee.flexion", "r_knee.flexion"}) {
    int n = 0;
    for (const CapturedSegment& s : fit->dofs[static_cast<std::size_t>(find_dof(name))])
      n += s.actionlet;
    const int per_cycle = std::string(name).find("knee") != std::string::npos ? 4 : 2;
    EXPECT_GE(n, 2 * per_cycle) << name;
    EXPECT_LE(n, 4 * per_cycle) << name;
  }
  expect_eq4_eq5(r.clip, *fit, opt);
  // Re-synthesis from the pieces reproduces the reported error.
  const Clip re = resynthesize(r.clip, *fit);
  double sq = 0;
  for (std::size_t i = 0; i < re.angles_deg.size(); ++i)
    sq += (re.angles_deg[i] - r.clip.angles_deg[i]) * (re.angles_deg[i] - r.clip.angles_deg[i]);
  EXPECT_NEAR(std::sqrt(sq / static_cast<double>(re.angles_deg.size())), fit->rms_deg, 1e-9);
}

TEST(MocapSegmentation, BadOptionsAreRefused) {
  Clip c = synthetic({{{{true, 10, 0.5, 0.5}}, {}}}, {0, 1}, {0.0, 0.0}, 0.5);
  for (auto change :
       {+[](SegmentOptions& o) { o.cutoff_hz = 0; }, +[](SegmentOptions& o) { o.cutoff_hz = 60; },
        +[](SegmentOptions& o) { o.dead_band_deg = -1; },
        +[](SegmentOptions& o) { o.rest_rate_deg_s = 0; },
        +[](SegmentOptions& o) { o.min_silence_s = 0; }}) {
    SegmentOptions o;
    change(o);
    EXPECT_FALSE(segment_and_fit(c, o).ok());
  }
  c.frames = 1;
  EXPECT_FALSE(segment_and_fit(c).ok());
}

// ---------------------------------------------------------------------------------------------
// Captured action units.

TEST(MocapUnits, CapturedUnitsParseBuildAndMutate) {
  SKIP_WITHOUT(kWalk);
  Retargeted r = retargeted(kWalk, "cmu");
  ASSERT_GT(r.clip.frames, 0);
  Result<CaptureFit> fit = segment_and_fit(r.clip);
  ASSERT_TRUE(fit.ok()) << fit.error().what();
  const Database made = captured_database(*fit, "walk", "walk_cmu", "CMU walk", true);
  const std::string text = database_json(made, "captured from walk.bvh");
  Result<Database> db = parse_database(text, "walk_cmu.json");
  ASSERT_TRUE(db.ok()) << db.error().what();
  // 6 body parts, heading, pelvis, and travel when the floor estimate leaves some flight.
  ASSERT_GE(db->units.size(), 8u);
  ASSERT_NE(db->find_unit("walk_cmu_pelvis"), nullptr);
  ASSERT_NE(db->find_action("walk"), nullptr);
  Result<Action> a = build_action(*db, *db->find_action("walk"));
  ASSERT_TRUE(a.ok()) << a.error().what();
  // The built action is the re-synthesis.
  for (int d = 0; d < kDofCount; ++d) {
    const Channel ch = fit->channel(d);
    for (int k = 0; k < r.clip.frames; k += 7)
      ASSERT_NEAR(a->dofs[d].eval(k / r.clip.fps).value, ch.eval(k / r.clip.fps).value, 1e-9)
          << dofs()[d].name << " frame " << k;
  }
  CompileOptions co;
  co.fps = 30;
  Result<Clip> clip = compile(*a, co);
  ASSERT_TRUE(clip.ok()) << clip.error().what();
  EXPECT_EQ(clip->frames,
            static_cast<int>(std::floor((r.clip.frames - 1) / r.clip.fps * 30 + 1e-9)) + 1);
  // Mutation draws velocity functions from the captured actionlets and stays in range.
  Database mixed = *db;
  for (const UnitDesc& u : builtin_database().units) mixed.units.push_back(u);
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    Result<Mutated> m = mutate(mixed, *db->find_action("walk"), seed);
    ASSERT_TRUE(m.ok()) << m.error().what();
    EXPECT_TRUE(check_limits(m->action, "mutated").ok());
    EXPECT_GT(m->records.size(), 1u);
  }
  // A mutation of the authored walk can take a captured velocity function.
  bool took_captured = false;
  const std::vector<double> captured_T = test::actionlet_Ts(*db);
  for (std::uint64_t seed = 0; seed < 20 && !took_captured; ++seed) {
    MutationOptions mo;
    mo.T_jitter = 0;
    mo.swap_probability = 1;
    Result<Mutated> m = mutate(mixed, *builtin_database().find_action("walk"), seed, mo);
    ASSERT_TRUE(m.ok()) << m.error().what();
    took_captured = test::actionlets_with_T(m->units, captured_T) > 0;
  }
  EXPECT_TRUE(took_captured);
}

}  // namespace
}  // namespace farm::sim
