// The ASF/AMC reader (analytic forward kinematics of small files written here, equivalence with
// the same motion as a BVH, units, malformed input), read_capture() and the ASF lookup, map
// inference (renamed and hint-free hierarchies, the Daz and Acclaim maps recovered), and the
// development set of ../shared/mocap-dev (every AMC reads and retargets with the auto map).

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <farm/base/io.h>
#include <farm/base/math.h>
#include <farm/sim/clip.h>
#include <farm/sim/mocap.h>
#include <farm/sim/skeleton.h>

namespace farm::sim {
namespace {

namespace fs = std::filesystem;

const fs::path kDev = fs::path(FARM_SOURCE_DIR) / ".." / "shared" / "mocap-dev";
const fs::path kWalk = fs::path(FARM_SOURCE_DIR) / ".." / "shared" / "assets-thirdparty" /
                       "mocap-cmu-walk-delfem2" / "walk.bvh";

#define SKIP_WITHOUT(path)                                                             \
  do {                                                                                 \
    if (!fs::exists(path)) {                                                           \
      std::printf("[  SKIPPED ] %s is absent (../shared)\n", (path).string().c_str()); \
      GTEST_SKIP() << (path).string() << " is absent (../shared)";                     \
    }                                                                                  \
  } while (false)

// A two-bone skeleton: `a` along +Z from the root, turned by axis 0 0 90 (so its rx turns about
// world +Y), `b` along +X from a's end with dof rz ry.
constexpr const char* kAsf = R"(# test skeleton
:version 1.10
:name test
:units
  mass 1.0
  length 1.0
  angle deg
:documentation
  free text
:root
  order TX TY TZ RX RY RZ
  axis XYZ
  position 0 0 0
  orientation 0 0 0
:bonedata
  begin
    id 1
    name a
    direction 0 0 1
    length 2
    axis 0 0 90 XYZ
    dof rx
    limits (-180 180)
  end
  begin
    id 2
    name b
    direction 1 0 0
    length 3
    axis 0 0 0 XYZ
    dof rz ry
    limits (-180 180)
           (-180 180)
  end
:hierarchy
  begin
    root a
    a b
  end
)";

constexpr const char* kAmc = R"(#!OML:ASF test.asf
:FULLY-SPECIFIED
:DEGREES
1
root 1 2 3 0 0 0
a 30
b 10 20
2
root 1 2 3 0 0 0
a 0
b 0 0
)";

std::string replaced(std::string s, const std::string& from, const std::string& to) {
  const std::size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

// 1-based line of the first occurrence of `needle`.
int line_of(const std::string& text, const std::string& needle) {
  const std::size_t at = text.find(needle);
  EXPECT_NE(at, std::string::npos) << needle;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(at), '\n'));
}

void expect_near(const Vec3& a, const Vec3& b, double tol, const std::string& what) {
  EXPECT_NEAR(a.x, b.x, tol) << what;
  EXPECT_NEAR(a.y, b.y, tol) << what;
  EXPECT_NEAR(a.z, b.z, tol) << what;
}

struct Pose {
  std::vector<Mat3> world;
  std::vector<Vec3> pos;
};

Pose pose(const BvhMotion& m, int k) {
  Pose p{std::vector<Mat3>(m.joints.size()), std::vector<Vec3>(m.joints.size())};
  bvh_pose(m, k, p.world, p.pos);
  return p;
}

BvhMotion parsed(const std::string& asf, const std::string& amc, const AsfReadOptions& o = {}) {
  Result<BvhMotion> m = parse_asf_amc(asf, "test.asf", amc, "test.amc", o);
  EXPECT_TRUE(m.ok()) << (m.ok() ? "" : m.error().what());
  return m.ok() ? std::move(m).value() : BvhMotion{};
}

// ---------------------------------------------------------------------------------------------
// Analytic.

TEST(AsfAmcReader, BoneAxesTurnTheDofsAndBonesStartAtTheirParentsEnd) {
  const BvhMotion m = parsed(kAsf, kAmc);
  ASSERT_EQ(m.joints.size(), 3u);
  EXPECT_EQ(m.joints[0].name, "root");
  EXPECT_EQ(m.joints[1].name, "a");
  EXPECT_EQ(m.joints[2].name, "b");
  EXPECT_EQ(m.frames, 2);
  EXPECT_EQ(m.fps, 120.0);
  EXPECT_EQ(m.format, "ASF/AMC");
  EXPECT_DOUBLE_EQ(m.scale_m, 0.0254);
  EXPECT_TRUE(m.joints[2].has_end_site);
  EXPECT_FALSE(m.joints[1].has_end_site);
  expect_near(m.joints[2].offset, Vec3(0, 0, 2), 1e-15, "b starts at a's end");

  const Pose p = pose(m, 0);
  // a: C = Rz(90), L = C·Rx(30)·Cᵀ = a 30° turn about C·x̂ = +Y.
  const Mat3 ry30 = rotation_y(deg_to_rad(30));
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(p.world[1][c][r], ry30[c][r], 1e-12);
  expect_near(p.pos[0], Vec3(1, 2, 3), 1e-12, "root");
  expect_near(p.pos[1], Vec3(1, 2, 3), 1e-12, "a starts at the root");
  const double s30 = std::sin(deg_to_rad(30)), c30 = std::cos(deg_to_rad(30));
  expect_near(p.pos[2], Vec3(1 + 2 * s30, 2, 3 + 2 * c30), 1e-12, "b = a's end");
  // b: dof rz ry → M = Ry(20)·Rz(10); its end = start + Ry(30)·Ry(20)·Rz(10)·(3, 0, 0).
  const double c10 = std::cos(deg_to_rad(10)), s10 = std::sin(deg_to_rad(10));
  const double c50 = std::cos(deg_to_rad(50)), s50 = std::sin(deg_to_rad(50));
  const Vec3 end = p.pos[2] + p.world[2] * m.joints[2].end_site;
  expect_near(end, Vec3(1 + 2 * s30 + 3 * c10 * c50, 2 + 3 * s10, 3 + 2 * c30 - 3 * c10 * s50),
              1e-12, "b's end");
  // Frame 2 is the rest pose: bones along their directions.
  const Pose q = pose(m, 1);
  expect_near(q.pos[2] + q.world[2] * m.joints[2].end_site, Vec3(4, 2, 5), 1e-12, "rest end");
}

TEST(AsfAmcReader, RootOrderAxisAndOrientationArePermutedAsWritten) {
  // order RZ TY RX TX TZ: translations by name, M = Rx·Rz; the root frame is turned by Ry(90)
  // (orientation 0 90 0), so its rx turns about world −Z and its rz about world +X.
  std::string asf = replaced(kAsf, "order TX TY TZ RX RY RZ", "order RZ TY RX TX TZ");
  asf = replaced(asf, "orientation 0 0 0", "orientation 0 90 0");
  const std::string amc =
      ":DEGREES\n1\nroot 40 2 25 1 3\na 0\nb 0 0\n";  // rz 40, ty 2, rx 25, tx 1, tz 3
  const BvhMotion m = parsed(asf, amc);
  const Pose p = pose(m, 0);
  expect_near(p.pos[0], Vec3(1, 2, 3), 1e-12, "root translation");
  const Mat3 c = rotation_y(deg_to_rad(90));
  const Mat3 want = c * rotation_x(deg_to_rad(25)) * rotation_z(deg_to_rad(40)) * glm::transpose(c);
  for (int i = 0; i < 3; ++i)
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(p.world[0][i][r], want[i][r], 1e-12);
}

TEST(AsfAmcReader, SameMotionAsABvhGivesTheSamePose) {
  // The skeleton of kAsf with zero axes, and the BVH with the same offsets; rotation channels in
  // the reverse of the dof order (fixed axes in dof order = BVH's listed order reversed).
  const std::string asf =
      replaced(replaced(kAsf, "axis 0 0 90 XYZ", "axis 0 0 0 XYZ"), "dof rx\n", "dof ry rx rz\n");
  const std::string bvh_head = R"(HIERARCHY
ROOT root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT a
  {
    OFFSET 0 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT b
    {
      OFFSET 0 0 2
      CHANNELS 2 Yrotation Zrotation
      End Site
      {
        OFFSET 3 0 0
      }
    }
  }
}
MOTION
)";
  std::string amc = ":DEGREES\n";
  std::string bvh = bvh_head + "Frames: 5\nFrame Time: 0.0083333\n";
  for (int k = 0; k < 5; ++k) {
    const double t[3] = {0.1 * k, 17.0 + k, -0.3 * k};
    const double r[3] = {10.0 + 7 * k, -20.0 + 11 * k, 35.0 - 13 * k};  // root rx ry rz
    const double a[3] = {5.0 * k, -40.0 + 9 * k, 70.0 - 17 * k};        // a ry rx rz
    const double b[2] = {-15.0 + 6 * k, 25.0 - 8 * k};                  // b rz ry
    amc += fmt::format("{}\nroot {} {} {} {} {} {}\na {} {} {}\nb {} {}\n", k + 1, t[0], t[1], t[2],
                       r[0], r[1], r[2], a[0], a[1], a[2], b[0], b[1]);
    bvh += fmt::format("{} {} {} {} {} {} {} {} {} {} {}\n", t[0], t[1], t[2], r[2], r[1], r[0],
                       a[2], a[1], a[0], b[1], b[0]);
  }
  const BvhMotion from_asf = parsed(asf, amc);
  BvhReadOptions o;
  o.scale_m = 0.0254;
  o.first_frame = FirstFrame::kKeep;
  Result<BvhMotion> from_bvh = parse_bvh_motion(bvh, "same.bvh", o);
  ASSERT_TRUE(from_bvh.ok()) << from_bvh.error().what();
  ASSERT_EQ(from_asf.frames, 5);
  ASSERT_EQ(from_bvh->frames, 5);
  EXPECT_EQ(from_asf.fps, from_bvh->fps);
  EXPECT_NEAR(from_asf.rest_height_units, from_bvh->rest_height_units, 1e-12);
  for (int k = 0; k < 5; ++k) {
    const Pose p = pose(from_asf, k), q = pose(*from_bvh, k);
    for (std::size_t j = 0; j < 3; ++j) {
      expect_near(p.pos[j], q.pos[j], 1e-12, fmt::format("frame {} joint {}", k, j));
      for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) EXPECT_NEAR(p.world[j][c][r], q.world[j][c][r], 1e-12);
    }
  }
}

TEST(AsfAmcReader, UnitsRadiansAndLineEndings) {
  AsfReadOptions o;
  o.fps = 60;
  const BvhMotion deg = parsed(kAsf, kAmc, o);
  EXPECT_EQ(deg.fps, 60.0);
  // length 0.45: 1/0.45 inch per unit (CMU, HDM05).
  const BvhMotion cmu = parsed(replaced(kAsf, "length 1.0", "length 0.45"), kAmc);
  EXPECT_NEAR(cmu.scale_m, 0.0254 / 0.45, 1e-15);
  EXPECT_NEAR(cmu.scale_m, 0.056444, 1e-6);
  EXPECT_NE(cmu.unit.find("length 0.45"), std::string::npos) << cmu.unit;
  o.scale_m = 0.01;
  EXPECT_EQ(parsed(kAsf, kAmc, o).scale_m, 0.01);
  // Radians in both files: axis from the ASF's angle unit, values from :RADIANS.
  const std::string asf_rad = replaced(replaced(kAsf, "angle deg", "angle rad"), "axis 0 0 90 XYZ",
                                       fmt::format("axis 0 0 {} XYZ", kPi / 2));
  const std::string amc_rad = replaced(
      replaced(replaced(kAmc, ":DEGREES", ":RADIANS"), "a 30", fmt::format("a {}", deg_to_rad(30))),
      "b 10 20", fmt::format("b {} {}", deg_to_rad(10), deg_to_rad(20)));
  const BvhMotion rad = parsed(asf_rad, amc_rad);
  // Without a header the AMC takes the ASF's unit.
  const BvhMotion rad2 = parsed(asf_rad, replaced(amc_rad, ":RADIANS\n", ""));
  const Pose p = pose(deg, 0), q = pose(rad, 0), r = pose(rad2, 0);
  for (std::size_t j = 0; j < 3; ++j) {
    expect_near(q.pos[j], p.pos[j], 1e-12, "radians");
    expect_near(r.pos[j], p.pos[j], 1e-12, "radians from the ASF");
  }
  // CRLF and mixed line endings.
  auto crlf = [](std::string s, int every) {
    std::string out;
    int n = 0;
    for (char c : s) {
      if (c == '\n' && (n++ % every) == 0) out += '\r';
      out += c;
    }
    return out;
  };
  for (int every : {1, 2, 3}) {
    const BvhMotion e = parsed(crlf(kAsf, every), crlf(kAmc, every));
    EXPECT_EQ(e.values, deg.values) << every;
    const Pose s = pose(e, 0);
    for (std::size_t j = 0; j < 3; ++j) expect_near(s.pos[j], p.pos[j], 0, "CRLF");
  }
}

struct BadCase {
  std::string asf, amc;
  std::string file;    // "test.asf" or "test.amc"
  std::string marker;  // the line the error must name
  std::string what;    // part of the message (names the value)
};

TEST(AsfAmcReader, MalformedInputNamesFileLineAndValue) {
  const std::string asf = kAsf, amc = kAmc;
  std::vector<BadCase> cases;
  auto asf_case = [&](const std::string& from, const std::string& to, const std::string& marker,
                      const std::string& what) {
    const std::string bad = replaced(asf, from, to);
    cases.push_back({bad, amc, "test.asf", marker, what});
  };
  auto amc_case = [&](const std::string& from, const std::string& to, const std::string& marker,
                      const std::string& what) {
    const std::string bad = replaced(amc, from, to);
    cases.push_back({asf, bad, "test.amc", marker, what});
  };
  asf_case("    a b\n", "", "  begin\n    id 2", "bone 'b' is not in the :hierarchy");
  asf_case("    a b\n", "    a c\n", "    a c", "child 'c' is not a bone of :bonedata");
  asf_case("    root a\n    a b\n", "    a b\n    b a\n", "    b a", "makes a cycle");
  asf_case("angle deg", "angle grad", "angle grad",
           "units angle: expected deg or rad, found 'grad'");
  asf_case("length 1.0", "length 0", "length 0", "units length 0 must be > 0");
  asf_case("length 1.0", "length x", "length x",
           "units length: expected a finite number, found 'x'");
  asf_case("dof rz ry", "dof rz ry l", "dof rz ry l", "dof 'l': bone translations");
  asf_case("dof rz ry", "dof rz tx", "dof rz tx", "dof 'tx': bone translations");
  asf_case("dof rz ry", "dof rz rw", "dof rz rw", "expected rx, ry or rz, found 'rw'");
  asf_case("direction 1 0 0", "direction 1 0", "direction 1 0", "direction expects 3 number(s)");
  asf_case("axis 0 0 0 XYZ", "axis 0 0 0 XYW", "axis 0 0 0 XYW", "found 'XYW'");
  asf_case("    name b", "    name a", "    name a\n    direction 1", "'a' is used twice");
  asf_case("order TX TY TZ RX RY RZ", "order TX TY TZ RX RY RQ", "order TX",
           "expected TX TY TZ RX RY RZ, found 'RQ'");
  asf_case(":hierarchy", ":hierarchi", ":hierarchi", "unknown section ':hierarchi'");
  asf_case("    length 3\n", "", "  end\n:hierarchy", "('b') has no length");
  amc_case("a 30", "c 30", "c 30", "unknown bone 'c'");
  amc_case("b 10 20", "b 10", "b 10", "bone 'b' has 1 value(s), expected 2");
  amc_case("b 10 20", "b 10 20 30", "b 10 20 30", "bone 'b' has 3 value(s), expected 2");
  amc_case("a 30", "a thirty", "a thirty", "value 1: expected a finite number, found 'thirty'");
  amc_case("2\nroot", "3\nroot", "3\nroot", "frame 3 follows frame 1");
  amc_case("a 0\n", "", "2\nroot", "frame 2 has no line for bone 'a'");
  amc_case("b 10 20\n", "b 10 20\na 1\n", "a 1", "frame 1: a second line for bone 'a'");
  amc_case(":DEGREES", ":GRADIANS", ":GRADIANS", "unknown header keyword ':GRADIANS'");
  for (const BadCase& c : cases) {
    Result<BvhMotion> m = parse_asf_amc(c.asf, "test.asf", c.amc, "test.amc");
    ASSERT_FALSE(m.ok()) << c.what;
    const std::string e = m.error().what();
    const std::string& text = c.file == "test.asf" ? c.asf : c.amc;
    const std::string where = fmt::format("{}:{}: ", c.file, line_of(text, c.marker));
    EXPECT_EQ(e.rfind(where, 0), 0u) << e << "\n  expected to start with " << where;
    EXPECT_NE(e.find(c.what), std::string::npos) << e << "\n  expected " << c.what;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
  // No frames; an empty AMC; options out of range.
  EXPECT_NE(
      parse_asf_amc(asf, "test.asf", ":DEGREES\n", "test.amc").error().what().find("no frames"),
      std::string::npos);
  AsfReadOptions o;
  o.fps = 0;
  EXPECT_NE(parse_asf_amc(asf, "test.asf", amc, "test.amc", o).error().what().find("fps = 0"),
            std::string::npos);
  o.fps = 1e6;  // above kMaxFps
  EXPECT_NE(parse_asf_amc(asf, "test.asf", amc, "test.amc", o).error().what().find("(0, 1000]"),
            std::string::npos);
}

TEST(AsfAmcReader, SizesAboveTheLimitsAreRefusedBeforeAllocating) {
  std::string asf = ":version 1\n:name big\n:root\n:bonedata\n";
  for (int i = 0; i <= kAsfMaxBones; ++i)
    asf += fmt::format("begin\nname b{}\ndirection 0 1 0\nlength 1\naxis 0 0 0 XYZ\nend\n", i);
  Result<BvhMotion> m = parse_asf_amc(asf, "big.asf", "1\n", "x.amc");
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().what().find(fmt::format("more than {} bones", kAsfMaxBones)),
            std::string::npos)
      << m.error().what();
  const std::string huge(kAsfMaxBytes + 1, ' ');
  m = parse_asf_amc(huge, "huge.asf", "1\n", "x.amc");
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.error().what().find("-byte limit of an ASF file"), std::string::npos)
      << m.error().what();
}

// ---------------------------------------------------------------------------------------------
// Finding the skeleton, reading by path.

TEST(AsfAmcCapture, FindsTheSkeletonBesideTheMotionOrAsksForIt) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("asf_find_{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir / "one");
  fs::create_directories(dir / "none");
  ASSERT_TRUE(write_file_atomic(dir / "07.asf", kAsf).ok());
  ASSERT_TRUE(write_file_atomic(dir / "HDM_bd.asf", kAsf).ok());
  ASSERT_TRUE(write_file_atomic(dir / "07_03.amc", kAmc).ok());
  ASSERT_TRUE(write_file_atomic(dir / "HDM_bd_squat1Reps_007_120.amc", kAmc).ok());
  ASSERT_TRUE(write_file_atomic(dir / "one" / "skeleton.asf", kAsf).ok());
  ASSERT_TRUE(write_file_atomic(dir / "one" / "take.amc", kAmc).ok());
  ASSERT_TRUE(write_file_atomic(dir / "none" / "take.amc", kAmc).ok());
  EXPECT_EQ(find_asf_for_amc(dir / "07_03.amc")->filename(), "07.asf");
  EXPECT_EQ(find_asf_for_amc(dir / "HDM_bd_squat1Reps_007_120.amc")->filename(), "HDM_bd.asf");
  EXPECT_EQ(find_asf_for_amc(dir / "one" / "take.amc")->filename(), "skeleton.asf");
  Result<fs::path> none = find_asf_for_amc(dir / "none" / "take.amc");
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().what().find("--asf FILE"), std::string::npos) << none.error().what();
  Result<BvhMotion> m = read_capture(dir / "07_03.amc");
  ASSERT_TRUE(m.ok()) << m.error().what();
  EXPECT_EQ(m->frames, 2);
  EXPECT_EQ(m->source, (dir / "07_03.amc").string());
  CaptureReadOptions o;
  o.asf_path = dir / "07.asf";
  EXPECT_TRUE(read_capture(dir / "none" / "take.amc", o).ok());
  Result<BvhMotion> bad = read_capture(dir / "07.asf");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().what().find("unknown capture format '.asf'"), std::string::npos)
      << bad.error().what();
  fs::remove_all(dir);
}

// ---------------------------------------------------------------------------------------------
// Map inference.

// `text` with every ROOT/JOINT name renamed by `names` (names not listed are kept).
std::string renamed_bvh(const std::string& text, const std::map<std::string, std::string>& names) {
  std::string out;
  std::size_t i = 0;
  while (i < text.size()) {
    std::size_t e = text.find('\n', i);
    if (e == std::string::npos) e = text.size();
    std::string line = text.substr(i, e - i);
    for (const char* kw : {"ROOT ", "JOINT "}) {
      const std::size_t k = line.find(kw);
      if (k == std::string::npos) continue;
      const std::size_t b = k + std::string(kw).size();
      std::size_t n = b;
      while (n < line.size() && line[n] != '\r' && line[n] != ' ') ++n;
      const auto it = names.find(line.substr(b, n - b));
      if (it != names.end()) line = line.substr(0, b) + it->second + line.substr(n);
    }
    out += line;
    if (e < text.size()) out += '\n';
    i = e + 1;
  }
  return out;
}

BvhMap renamed_map(const BvhMap& m, const std::map<std::string, std::string>& names) {
  BvhMap r = m;
  for (int o = 0; o < kJointCount; ++o) {
    if (const auto it = names.find(r.joints[o]); it != names.end()) r.joints[o] = it->second;
    std::string t = r.tips[o];
    const bool end = t.ends_with("/End");
    if (end) t.resize(t.size() - 4);
    if (const auto it = names.find(t); it != names.end())
      r.tips[o] = it->second + (end ? "/End" : "");
  }
  return r;
}

void expect_same_joints(const BvhMap& got, const BvhMap& want) {
  for (int o = 0; o < kJointCount; ++o) {
    EXPECT_EQ(got.joints[o], want.joints[o]) << joints()[o].name;
    if (joints()[o].name.ends_with("_ankle")) {
      EXPECT_EQ(got.tips[o], want.tips[o]) << "tip";
    }
  }
}

// 3ds Max-style names for the cgspeed MotionBuilder hierarchy: `Spine1` moves to another joint,
// so `--map cmu` no longer fits.
const std::map<std::string, std::string> kMaxNames{{"LowerBack", "Spine"},
                                                   {"Spine", "Spine1"},
                                                   {"Spine1", "Spine2"},
                                                   {"LHipJoint", "LeftHip"},
                                                   {"LeftUpLeg", "LeftThigh"},
                                                   {"LeftLeg", "LeftCalf"},
                                                   {"LeftToeBase", "LeftToe0"},
                                                   {"RHipJoint", "RightHip"},
                                                   {"RightUpLeg", "RightThigh"},
                                                   {"RightLeg", "RightCalf"},
                                                   {"RightToeBase", "RightToe0"},
                                                   {"LeftShoulder", "LeftClavicle"},
                                                   {"LeftArm", "LeftUpperArm"},
                                                   {"LeftForeArm", "LeftForearm"},
                                                   {"RightShoulder", "RightClavicle"},
                                                   {"RightArm", "RightUpperArm"},
                                                   {"RightForeArm", "RightForearm"}};

TEST(MocapMapInference, RecoversTheCmuMapUnderOtherNamesAndWithoutNames) {
  SKIP_WITHOUT(kWalk);
  Result<std::string> text = read_file(kWalk);
  ASSERT_TRUE(text.ok());
  Result<BvhMotion> original = parse_bvh_motion(*text, "walk.bvh");
  ASSERT_TRUE(original.ok());
  const BvhMap& cmu = *builtin_bvh_map("cmu");
  EXPECT_EQ(auto_bvh_map(*original)->name, "cmu");
  Result<BvhMap> inferred = infer_bvh_map(*original);
  ASSERT_TRUE(inferred.ok()) << inferred.error().what();
  expect_same_joints(*inferred, cmu);

  Result<BvhMotion> max = parse_bvh_motion(renamed_bvh(*text, kMaxNames), "walk_max.bvh");
  ASSERT_TRUE(max.ok()) << max.error().what();
  EXPECT_FALSE(bvh_map_fits(*max, cmu));
  Result<BvhMap> auto_max = auto_bvh_map(*max);
  ASSERT_TRUE(auto_max.ok()) << auto_max.error().what();
  EXPECT_EQ(auto_max->name, "inferred");
  expect_same_joints(*auto_max, renamed_map(cmu, kMaxNames));
  // The retargeted angles are those of the original names with the cmu map.
  Result<Retargeted> a = retarget(*original, cmu, "walk");
  Result<Retargeted> b = retarget(*max, *auto_max, "walk");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->clip.angles_deg, b->clip.angles_deg);

  // Names without any side hint: geometry alone (left = up × forward, forward from the feet).
  std::map<std::string, std::string> plain;
  for (std::size_t j = 0; j < original->joints.size(); ++j)
    plain[original->joints[j].name] = fmt::format("j{}", j);
  Result<BvhMotion> anon = parse_bvh_motion(renamed_bvh(*text, plain), "walk_anon.bvh");
  ASSERT_TRUE(anon.ok());
  Result<BvhMap> by_shape = infer_bvh_map(*anon);
  ASSERT_TRUE(by_shape.ok()) << by_shape.error().what();
  expect_same_joints(*by_shape, renamed_map(cmu, plain));

  // Left and right names swapped on a hierarchy whose geometry says otherwise: names win.
  std::map<std::string, std::string> swapped;
  for (const BvhJoint& j : original->joints) {
    std::string n = j.name;
    for (auto [from, to] :
         {std::pair{"Left", "Right"}, std::pair{"Right", "Left"}, std::pair{"LHip", "RHip"},
          std::pair{"RHip", "LHip"}, std::pair{"LThumb", "RThumb"}, std::pair{"RThumb", "LThumb"}})
      if (j.name.starts_with(from)) n = to + j.name.substr(std::string(from).size());
    swapped[j.name] = n;
  }
  Result<BvhMotion> mirrored = parse_bvh_motion(renamed_bvh(*text, swapped), "walk_lr.bvh");
  ASSERT_TRUE(mirrored.ok());
  EXPECT_EQ(infer_bvh_map(*mirrored)->joints[static_cast<std::size_t>(find_joint("l_hip"))],
            "LeftUpLeg");
}

TEST(MocapMapInference, RecoversTheDazAndAcclaimMaps) {
  const fs::path daz = kDev / "jump" / "13_39.bvh";
  const fs::path amc = kDev / "run" / "127_03.amc";
  SKIP_WITHOUT(daz);
  SKIP_WITHOUT(amc);
  Result<BvhMotion> d = read_capture(daz);
  ASSERT_TRUE(d.ok()) << d.error().what();
  EXPECT_EQ(auto_bvh_map(*d)->name, "daz");
  Result<BvhMap> di = infer_bvh_map(*d);
  ASSERT_TRUE(di.ok()) << di.error().what();
  expect_same_joints(*di, *builtin_bvh_map("daz"));
  Result<BvhMotion> a = read_capture(amc);
  ASSERT_TRUE(a.ok()) << a.error().what();
  EXPECT_EQ(auto_bvh_map(*a)->name, "acclaim");
  Result<BvhMap> ai = infer_bvh_map(*a);
  ASSERT_TRUE(ai.ok()) << ai.error().what();
  expect_same_joints(*ai, *builtin_bvh_map("acclaim"));
}

TEST(MocapMapInference, AHierarchyWithoutLimbsIsRefused) {
  const BvhMotion m = parsed(kAsf, kAmc);
  Result<BvhMap> r = infer_bvh_map(m);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("cannot infer a name map"), std::string::npos)
      << r.error().what();
  EXPECT_FALSE(auto_bvh_map(m).ok());
}

// ---------------------------------------------------------------------------------------------
// The development set.

double root_speed_m_s(const Clip& c, int k0, int k1) {
  const Vec3 d = c.root[static_cast<std::size_t>(k1)].position_m -
                 c.root[static_cast<std::size_t>(k0)].position_m;
  return std::hypot(d.x, d.z) * c.fps / (k1 - k0);
}

Retargeted dev_clip(const fs::path& file) {
  Result<BvhMotion> m = read_capture(file);
  EXPECT_TRUE(m.ok()) << (m.ok() ? "" : m.error().what());
  if (!m.ok()) return {};
  Result<BvhMap> map = auto_bvh_map(*m);
  EXPECT_TRUE(map.ok()) << (map.ok() ? "" : map.error().what());
  if (!map.ok()) return {};
  Result<Retargeted> r = retarget(*m, *map, file.stem().string());
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().what());
  return r.ok() ? std::move(r).value() : Retargeted{};
}

TEST(AsfAmcDevSet, EveryAmcReadsAndRetargetsWithAPlausibleStature) {
  SKIP_WITHOUT(kDev);
  int files = 0;
  for (const fs::directory_entry& e : fs::recursive_directory_iterator(kDev)) {
    if (e.path().extension() != ".amc") continue;
    ++files;
    const Retargeted r = dev_clip(e.path());
    const Clip& c = r.clip;
    ASSERT_GT(c.frames, 1) << e.path();
    const double speed = root_speed_m_s(c, 0, c.frames - 1);
    std::printf("  %-40s %5d frames, stature %.2f m, mean speed %.2f m/s, %d clamped\n",
                e.path().filename().string().c_str(), c.frames, c.height_m, speed,
                r.report.clamped_total);
    EXPECT_GT(c.height_m, 1.5) << e.path();
    EXPECT_LT(c.height_m, 2.05) << e.path();  // HDM05 'bk' measures 1.97 m
  }
  EXPECT_EQ(files, 40);
}

TEST(AsfAmcDevSet, RunRunsSquatBendsJumpRises) {
  SKIP_WITHOUT(kDev);
  // 127_03 runs from 1.75 s on (mocap-dev/README.md).
  const Clip run = dev_clip(kDev / "run" / "127_03.amc").clip;
  ASSERT_EQ(run.frames, 332);
  const int k0 = static_cast<int>(1.8 * run.fps), k1 = run.frames - 1;
  EXPECT_GT(root_speed_m_s(run, k0, k1), 2.0);
  const int hip = find_dof("l_hip.flexion"), knee = find_dof("l_knee.flexion");
  double hip_lo = 1e9, hip_hi = -1e9, knee_hi = -1e9;
  for (int k = k0; k <= k1; ++k) {
    const double h = run.angles_deg[static_cast<std::size_t>(k) * kDofCount + hip];
    hip_lo = std::min(hip_lo, h);
    hip_hi = std::max(hip_hi, h);
    knee_hi = std::max(knee_hi, run.angles_deg[static_cast<std::size_t>(k) * kDofCount + knee]);
  }
  std::printf("  127_03 running: hip flexion %.0f..%.0f deg, knee up to %.0f deg, %.2f m/s\n",
              hip_lo, hip_hi, knee_hi, root_speed_m_s(run, k0, k1));
  EXPECT_GT(hip_hi - hip_lo, 50.0);
  EXPECT_GT(knee_hi, 80.0);

  const Clip squat = dev_clip(kDev / "squat" / "HDM_bd_squat1Reps_007_120.amc").clip;
  double squat_knee = -1e9, drop = 0;
  for (int k = 0; k < squat.frames; ++k) {
    squat_knee =
        std::max(squat_knee, squat.angles_deg[static_cast<std::size_t>(k) * kDofCount + knee]);
    drop = std::max(
        drop, squat.root[0].position_m.y - squat.root[static_cast<std::size_t>(k)].position_m.y);
  }
  std::printf("  squat: knee up to %.0f deg, root drops %.2f m\n", squat_knee, drop);
  EXPECT_GT(squat_knee, 90.0);
  EXPECT_GT(drop, 0.3);

  // 49_03: standing 0–0.7 s, rebound jumps from 1.09 s (flights 0.33–0.38 s).
  const Clip jump = dev_clip(kDev / "jump" / "49_03.amc").clip;
  double stand = 0, top = -1e9;
  const int n_stand = static_cast<int>(0.5 * jump.fps);
  for (int k = 0; k < n_stand; ++k)
    stand += jump.root[static_cast<std::size_t>(k)].position_m.y / n_stand;
  for (int k = static_cast<int>(1.0 * jump.fps); k < static_cast<int>(3.7 * jump.fps); ++k)
    top = std::max(top, jump.root[static_cast<std::size_t>(k)].position_m.y);
  std::printf("  49_03: root %.2f m standing, %.2f m at the top of the jumps\n", stand, top);
  EXPECT_GT(top - stand, 0.15);

  // 29_01 walks ~1.9 m in 1.0–4.0 s, then turns about 176° while stepping.
  const Clip turn = dev_clip(kDev / "turn_around" / "29_01.amc").clip;
  const double walk =
      root_speed_m_s(turn, static_cast<int>(1.0 * turn.fps), static_cast<int>(4.0 * turn.fps));
  const double yaw = turn.root[static_cast<std::size_t>(6.5 * turn.fps)].yaw_deg -
                     turn.root[static_cast<std::size_t>(3.9 * turn.fps)].yaw_deg;
  std::printf("  29_01: walks %.2f m/s, turns %.0f deg\n", walk, yaw);
  EXPECT_GT(walk, 0.4);
  EXPECT_LT(walk, 1.2);
  EXPECT_GT(std::abs(yaw), 150.0);
}

}  // namespace
}  // namespace farm::sim
