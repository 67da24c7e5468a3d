// BVH export and import: round trips, BVH's channel product against joint_local_rotation, an
// independent BVH forward kinematics against FkJob, malformed inputs, and Blender's importer.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include <unistd.h>

#include <gtest/gtest.h>

#include <farm/base/math.h>
#include <farm/base/rng.h>
#include <farm/sim/bvh.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/skeleton.h>

namespace farm::sim {
namespace {

// BVH tolerances (tests/sim/tolerances.h is the intended home). Values are written with 10
// decimals, so a round trip is exact to 5e-11; the bounds below are the contract of bvh.h.
constexpr double kRoundTripAngleDeg = 1e-7;
constexpr double kRoundTripRootM = 1e-9;
constexpr double kRotationEntry = 1e-10;    // |ΔR| entries after rounding angles to 1e-10 deg
constexpr double kFkPositionM = 1e-9;       // independent BVH FK vs FkJob, double precision
constexpr double kBlenderPositionM = 1e-4;  // Blender's armatures are single precision

// ---------------------------------------------------------------------------------------------
// Clips.

std::vector<Clip> database_clips() {
  std::vector<Clip> clips;
  const Database& db = builtin_database();
  for (const char* name : {"walk", "turn_around", "jump"}) {
    const ActionDesc* desc = db.find_action(name);
    if (desc == nullptr) continue;
    Result<Action> action = build_action(db, *desc);
    EXPECT_TRUE(action.ok()) << name << ": " << action.error().what();
    if (!action.ok()) continue;
    CompileOptions opt;
    opt.fps = 30.0;
    Result<Clip> clip = compile(*action, opt);
    EXPECT_TRUE(clip.ok()) << name << ": " << clip.error().what();
    if (clip.ok()) clips.push_back(std::move(clip).value());
  }
  EXPECT_FALSE(clips.empty()) << "no walk/turn_around/jump action in the built-in database";
  return clips;
}

// Random in-range angles for all 22 DOFs and a random root on every frame.
Clip random_clip(std::uint64_t seed, int frames, double fps, double height_m) {
  Pcg32 rng(hash_mix({seed, static_cast<std::uint64_t>(Stream::kMotion)}));
  Clip c;
  c.name = "random";
  c.fps = fps;
  c.frames = frames;
  c.height_m = height_m;
  for (int k = 0; k < frames; ++k) {
    for (const DofInfo& d : dofs()) c.angles_deg.push_back(rng.uniform(d.min_deg, d.max_deg));
    RootState r;
    r.position_m = Vec3(rng.uniform(-20.0, 20.0), rng.uniform(0.3, 1.5), rng.uniform(-20.0, 20.0));
    r.yaw_deg = rng.uniform(-720.0, 720.0);
    c.root.push_back(r);
  }
  c.rates_deg_s.assign(c.angles_deg.size(), 0.0);
  return c;
}

void expect_same_motion(const Clip& want, const Clip& got, const std::string& what) {
  ASSERT_EQ(got.frames, want.frames) << what;
  ASSERT_EQ(got.angles_deg.size(), want.angles_deg.size()) << what;
  ASSERT_EQ(got.root.size(), want.root.size()) << what;
  EXPECT_EQ(got.rates_deg_s.size(), want.angles_deg.size()) << what;
  EXPECT_NEAR(got.height_m, want.height_m, 1e-9 * want.height_m) << what;
  double angle_err = 0.0;
  double root_err = 0.0;
  double yaw_err = 0.0;
  for (std::size_t i = 0; i < want.angles_deg.size(); ++i)
    angle_err = std::max(angle_err, std::abs(got.angles_deg[i] - want.angles_deg[i]));
  for (std::size_t k = 0; k < want.root.size(); ++k) {
    root_err = std::max(root_err, glm::length(got.root[k].position_m - want.root[k].position_m));
    // BVH carries the heading and the pelvis rotation as one Yrotation.
    const RootState &g = got.root[k], &w = want.root[k];
    yaw_err =
        std::max({yaw_err, std::abs(g.yaw_deg + g.rotation_deg - w.yaw_deg - w.rotation_deg),
                  std::abs(g.tilt_deg - w.tilt_deg), std::abs(g.obliquity_deg - w.obliquity_deg)});
  }
  EXPECT_LE(angle_err, kRoundTripAngleDeg) << what;
  EXPECT_LE(root_err, kRoundTripRootM) << what;
  EXPECT_LE(yaw_err, kRoundTripAngleDeg) << what;
}

// ---------------------------------------------------------------------------------------------
// An independent, deliberately naive reading of BVH text (standard semantics: a joint's local
// transform is translate(OFFSET + position channels) · R(channel 1) · R(channel 2) · R(channel 3)).

struct RefNode {
  std::string name;
  int parent = -1;
  int children = 0;
  Vec3 offset{0.0};
  std::vector<std::string> channels;
  int first_value = 0;
  bool has_end_site = false;
  Vec3 end_site{0.0};
};

struct RefBvh {
  std::vector<RefNode> nodes;
  int frames = 0;
  double frame_time = 0.0;
  std::vector<std::vector<double>> motion;
};

RefBvh read_reference(const std::string& text) {
  std::istringstream in(text);
  RefBvh b;
  std::vector<int> stack;
  bool in_end_site = false;
  int values = 0;
  std::string tok;
  while (in >> tok) {
    if (tok == "ROOT" || tok == "JOINT") {
      RefNode n;
      in >> n.name;
      n.parent = stack.empty() ? -1 : stack.back();
      if (n.parent >= 0) ++b.nodes[n.parent].children;
      b.nodes.push_back(n);
      stack.push_back(static_cast<int>(b.nodes.size()) - 1);
    } else if (tok == "End") {
      in >> tok;  // Site
      in_end_site = true;
      b.nodes[stack.back()].has_end_site = true;
    } else if (tok == "OFFSET") {
      Vec3 o;
      in >> o.x >> o.y >> o.z;
      (in_end_site ? b.nodes[stack.back()].end_site : b.nodes[stack.back()].offset) = o;
    } else if (tok == "CHANNELS") {
      int n = 0;
      in >> n;
      RefNode& node = b.nodes[stack.back()];
      node.first_value = values;
      for (int i = 0; i < n; ++i) {
        in >> tok;
        node.channels.push_back(tok);
      }
      values += n;
    } else if (tok == "}") {
      if (in_end_site)
        in_end_site = false;
      else
        stack.pop_back();
    } else if (tok == "MOTION") {
      break;
    }
  }
  in >> tok >> b.frames >> tok >> tok >> b.frame_time;  // Frames: n Frame Time: t
  for (int k = 0; k < b.frames; ++k) {
    std::vector<double> row(static_cast<std::size_t>(values));
    for (double& v : row) in >> v;
    b.motion.push_back(std::move(row));
  }
  return b;
}

// Right-handed rotation about a principal axis, written out (not via GLM's rotate).
Mat3 principal_rotation(char axis, double deg) {
  const double c = std::cos(deg_to_rad(deg));
  const double s = std::sin(deg_to_rad(deg));
  // GLM constructors take columns.
  switch (axis) {
    case 'X':
      return Mat3(Vec3(1, 0, 0), Vec3(0, c, s), Vec3(0, -s, c));
    case 'Y':
      return Mat3(Vec3(c, 0, -s), Vec3(0, 1, 0), Vec3(s, 0, c));
    default:
      return Mat3(Vec3(c, s, 0), Vec3(-s, c, 0), Vec3(0, 0, 1));
  }
}

// The product of a node's rotation channels in listed order, and its position channels.
void node_local(const RefNode& n, const std::vector<double>& row, Mat3& rotation, Vec3& position) {
  rotation = Mat3(1.0);
  position = n.offset;
  for (std::size_t i = 0; i < n.channels.size(); ++i) {
    const std::string& ch = n.channels[i];
    const double v = row[static_cast<std::size_t>(n.first_value) + i];
    const char axis = ch[0];
    if (ch.substr(1) == "rotation")
      rotation = rotation * principal_rotation(axis, v);
    else
      position[axis - 'X'] += v;
  }
}

// World joint positions (by node) and end-site positions (by node, when it has one).
void reference_fk(const RefBvh& b, int frame, std::vector<Vec3>& joints_m,
                  std::vector<Vec3>& end_sites_m) {
  std::vector<Mat3> rot(b.nodes.size());
  joints_m.assign(b.nodes.size(), Vec3(0.0));
  end_sites_m.assign(b.nodes.size(), Vec3(0.0));
  for (std::size_t i = 0; i < b.nodes.size(); ++i) {
    const RefNode& n = b.nodes[i];
    Mat3 local;
    Vec3 t;
    node_local(n, b.motion[static_cast<std::size_t>(frame)], local, t);
    if (n.parent < 0) {
      rot[i] = local;
      joints_m[i] = t;
    } else {
      rot[i] = rot[n.parent] * local;
      joints_m[i] = joints_m[n.parent] + rot[n.parent] * t;
    }
    if (n.has_end_site) end_sites_m[i] = joints_m[i] + rot[i] * n.end_site;
  }
}

double max_abs_diff(const Mat3& a, const Mat3& b) {
  double e = 0.0;
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) e = std::max(e, std::abs(a[c][r] - b[c][r]));
  return e;
}

// ---------------------------------------------------------------------------------------------
// Text helpers for malformed inputs.

int line_of(const std::string& text, std::size_t pos) {
  return 1 +
         static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(pos), '\n'));
}
int column_of(const std::string& text, std::size_t pos) {
  const std::size_t nl = text.rfind('\n', pos == 0 ? 0 : pos - 1);
  return static_cast<int>(nl == std::string::npos || pos == 0 ? pos + 1 : pos - nl);
}
std::string where(const std::string& text, std::size_t pos) {
  return "test.bvh:" + std::to_string(line_of(text, pos)) + ":" +
         std::to_string(column_of(text, pos));
}

// Position of the n-th (0-based) whitespace-separated value on line `line` (1-based).
std::size_t value_pos(const std::string& text, int line, int n) {
  std::size_t p = 0;
  for (int l = 1; l < line; ++l) p = text.find('\n', p) + 1;
  for (int i = 0;; ++i) {
    while (text[p] == ' ') ++p;
    if (i == n) return p;
    while (text[p] != ' ') ++p;
  }
}

std::size_t value_length(const std::string& text, std::size_t p) {
  return text.find_first_of(" \n", p) - p;
}

// Line of the first frame of a bvh_text (the line after "Frame Time:").
int first_frame_line(const std::string& text) {
  return line_of(text, text.find("Frame Time:")) + 1;
}

// A directory of this test process (other build trees may run these tests concurrently), removed
// at the end of the test unless it failed.
struct ScratchDir {
  std::filesystem::path path =
      std::filesystem::path(::testing::TempDir()) / ("farm_bvh_test_" + std::to_string(::getpid()));
  ScratchDir() { std::filesystem::create_directories(path); }
  ~ScratchDir() {
    std::error_code ec;
    if (!::testing::Test::HasFailure()) std::filesystem::remove_all(path, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
};

Clip one_frame_clip(std::uint64_t seed) { return random_clip(seed, 3, 30.0, kReferenceHeightM); }

// ---------------------------------------------------------------------------------------------
// (1) Round trips.

TEST(Bvh, RoundTripOfDatabaseActions) {
  for (const Clip& clip : database_clips()) {
    Result<Clip> back = parse_bvh(bvh_text(clip), clip.name);
    ASSERT_TRUE(back.ok()) << back.error().what();
    EXPECT_EQ(back->fps, clip.fps);
    expect_same_motion(clip, *back, clip.name);
  }
}

TEST(Bvh, RoundTripOfRandomClips) {
  struct Case {
    std::uint64_t seed;
    int frames;
    double fps;
    double height_m;
  };
  for (const Case& c : {Case{1, 40, 30.0, 1.75}, Case{2, 17, 29.97, 1.52}, Case{3, 5, 120.0, 2.03},
                        Case{4, 1, 24.0, 0.9}, Case{5, 0, 60.0, 1.8}}) {
    const Clip clip = random_clip(c.seed, c.frames, c.fps, c.height_m);
    Result<Clip> back = parse_bvh(bvh_text(clip), "random.bvh");
    ASSERT_TRUE(back.ok()) << back.error().what();
    EXPECT_NEAR(back->fps, c.fps, 1e-9 * c.fps) << "seed " << c.seed;
    if (c.fps == std::round(c.fps)) {
      EXPECT_EQ(back->fps, c.fps) << "seed " << c.seed;
    }
    expect_same_motion(clip, *back, "seed " + std::to_string(c.seed));
  }
}

TEST(Bvh, WriteAndReadAFile) {
  const Clip clip = random_clip(11, 12, 25.0, 1.68);
  const ScratchDir scratch;
  const std::filesystem::path path = scratch.path / "bvh_rt.bvh";
  Status w = write_bvh(clip, path);
  ASSERT_TRUE(w.ok()) << w.error().what();
  Result<Clip> back = read_bvh(path);
  ASSERT_TRUE(back.ok()) << back.error().what();
  EXPECT_EQ(back->name, "bvh_rt");
  EXPECT_EQ(back->fps, 25.0);
  expect_same_motion(clip, *back, path.string());
  std::filesystem::remove(path);

  Result<Clip> missing = read_bvh(path);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().what().find("bvh_rt.bvh"), std::string::npos);
}

TEST(Bvh, WriteRejectsNonFiniteValuesAndBadPaths) {
  Clip clip = random_clip(12, 3, 30.0, 1.75);
  clip.angles_deg[kDofCount + 15] = std::nan("");
  const ScratchDir scratch;
  Status s = write_bvh(clip, scratch.path / "nan.bvh");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("l_knee.flexion"), std::string::npos) << s.error().what();
  EXPECT_FALSE(std::filesystem::exists(scratch.path / "nan.bvh"));

  Status bad = write_bvh(random_clip(12, 3, 30.0, 1.75), "/nonexistent-dir/x/y.bvh");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().what().find("/nonexistent-dir/x/y.bvh"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// (2) BVH semantics reproduce our kinematics.

TEST(Bvh, ChannelProductEqualsJointLocalRotation) {
  const Clip clip = random_clip(21, 64, 30.0, 1.75);
  const RefBvh b = read_reference(bvh_text(clip));
  ASSERT_EQ(static_cast<int>(b.nodes.size()), kJointCount);
  for (int k = 0; k < clip.frames; ++k) {
    for (const RefNode& n : b.nodes) {
      const int j = find_joint(n.name);
      ASSERT_GE(j, 0) << n.name;
      Mat3 bvh_rotation;
      Vec3 t;
      node_local(n, b.motion[static_cast<std::size_t>(k)], bvh_rotation, t);
      Mat3 expected = joint_local_rotation(j, clip.angles(k));
      if (j == 0) expected = principal_rotation('Y', clip.root[k].yaw_deg) * expected;
      EXPECT_LE(max_abs_diff(bvh_rotation, expected), kRotationEntry)
          << "frame " << k << " joint " << n.name;
    }
  }
}

// Guards the product itself: a single DOF at 90° must move the child where the anatomy says.
TEST(Bvh, ChannelSignsGiveTheAnatomicalMotion) {
  Clip clip = random_clip(22, 1, 30.0, 1.75);
  std::fill(clip.angles_deg.begin(), clip.angles_deg.end(), 0.0);
  clip.root[0] = RootState{};
  clip.angles_deg[static_cast<std::size_t>(find_dof("l_shoulder.flexion"))] = 90.0;  // arm forward
  clip.angles_deg[static_cast<std::size_t>(find_dof("r_hip.abduction"))] = 45.0;  // thigh out (-X)
  const RefBvh b = read_reference(bvh_text(clip));
  std::vector<Vec3> pos, ends;
  reference_fk(b, 0, pos, ends);
  auto at = [&](std::string_view name) {
    for (std::size_t i = 0; i < b.nodes.size(); ++i)
      if (b.nodes[i].name == name) return pos[i];
    return Vec3(0.0);
  };
  const Vec3 upper_arm = at("l_elbow") - at("l_shoulder");
  EXPECT_GT(upper_arm.z, 0.99 * glm::length(upper_arm));  // faces +Z: forward
  const Vec3 thigh = at("r_knee") - at("r_hip");
  EXPECT_LT(thigh.x, -0.7 * glm::length(thigh));  // right is -X
}

TEST(Bvh, IndependentForwardKinematicsMatchesFkJob) {
  std::vector<Clip> clips = database_clips();
  clips.push_back(random_clip(31, 30, 30.0, 1.63));
  for (const Clip& clip : clips) {
    const RefBvh b = read_reference(bvh_text(clip));
    ASSERT_EQ(b.frames, clip.frames);
    EXPECT_NEAR(b.frame_time, 1.0 / clip.fps, 1e-14);
    double err = 0.0;
    for (int k = 0; k < clip.frames; ++k) {
      std::array<Vec3, kJointCount> pos;
      std::array<Mat3, kJointCount> rot;
      FkJob job{clip.angles(k), clip.root[k], clip.height_m, pos, rot};
      job.run();
      std::vector<Vec3> ref_pos, ref_ends;
      reference_fk(b, k, ref_pos, ref_ends);
      for (std::size_t i = 0; i < b.nodes.size(); ++i) {
        const int j = find_joint(b.nodes[i].name);
        err = std::max(err, glm::length(ref_pos[i] - pos[j]));
      }
      for (const FootPoint& e : end_sites()) {
        const Vec3 want = pos[e.joint] + rot[e.joint] * (e.offset_per_height * clip.height_m);
        for (std::size_t i = 0; i < b.nodes.size(); ++i)
          if (find_joint(b.nodes[i].name) == e.joint)
            err = std::max(err, glm::length(ref_ends[i] - want));
      }
    }
    EXPECT_LE(err, kFkPositionM) << clip.name;
  }
}

// A file whose 3-DOF joints list their rotation channels in another order is converted to the
// joint's Euler order: the parsed angles give the same rotation as the file.
TEST(Bvh, OtherChannelOrdersAreConverted) {
  const Clip clip = random_clip(41, 1, 30.0, 1.75);
  std::string text = bvh_text(clip);
  // vl5, l_shoulder, r_shoulder, l_hip, r_hip are XZY; rewrite them as ZXY, YXZ, ZYX, YZX, XYZ.
  const std::array<std::pair<const char*, const char*>, 5> joints_orders{{{"vl5", "ZXY"},
                                                                          {"l_shoulder", "YXZ"},
                                                                          {"r_shoulder", "ZYX"},
                                                                          {"l_hip", "YZX"},
                                                                          {"r_hip", "XYZ"}}};
  Pcg32 rng(99);
  const RefBvh before = read_reference(text);
  std::vector<double> row = before.motion[0];
  std::array<Mat3, 5> want;
  for (std::size_t i = 0; i < joints_orders.size(); ++i) {
    const auto& [name, order] = joints_orders[i];
    const std::size_t at = text.find(std::string("JOINT ") + name + "\n");
    ASSERT_NE(at, std::string::npos) << name;
    const std::size_t ch = text.find("CHANNELS 3 ", at) + 11;
    const std::size_t end = text.find('\n', ch);
    std::string list;
    for (int c = 0; c < 3; ++c) list += std::string(c ? " " : "") + order[c] + "rotation";
    text.replace(ch, end - ch, list);
    int node = 0;
    while (before.nodes[static_cast<std::size_t>(node)].name != name) ++node;
    const int first = before.nodes[static_cast<std::size_t>(node)].first_value;
    want[i] = Mat3(1.0);
    for (int c = 0; c < 3; ++c) {
      const double v = rng.uniform(-40.0, 40.0);
      row[static_cast<std::size_t>(first + c)] = v;
      want[i] = want[i] * principal_rotation(order[c], v);
    }
  }
  std::ostringstream line;
  line.precision(17);
  for (std::size_t i = 0; i < row.size(); ++i) line << (i ? " " : "") << row[i];
  const std::size_t motion = text.find('\n', text.find("Frame Time:")) + 1;
  text = text.substr(0, motion) + line.str() + "\n";

  Result<Clip> back = parse_bvh(text, "reordered.bvh");
  ASSERT_TRUE(back.ok()) << back.error().what();
  for (std::size_t i = 0; i < joints_orders.size(); ++i) {
    const int j = find_joint(joints_orders[i].first);
    EXPECT_LE(max_abs_diff(joint_local_rotation(j, back->angles(0)), want[i]), 1e-12)
        << joints_orders[i].first << " " << joints_orders[i].second;
  }
}

// A one-DOF joint listed in another order: a rotation about its DOF axis alone is accepted
// (Rz(180)·Ry(180) = Rx(180)); anything else is a non-zero rotation off the DOF axis.
TEST(Bvh, OtherChannelOrdersOfAOneDofJoint) {
  std::string text = bvh_text(random_clip(42, 1, 30.0, 1.75));
  const std::size_t at = text.find("JOINT l_knee\n");
  const std::size_t ch = text.find("CHANNELS 3 ", at) + 11;
  text.replace(ch, text.find('\n', ch) - ch, "Zrotation Yrotation Xrotation");
  const RefBvh b = read_reference(text);
  int first = 0;
  for (const RefNode& n : b.nodes)
    if (n.name == "l_knee") first = n.first_value;
  const int line = first_frame_line(text);
  auto with_values = [&](const char* z, const char* y, const char* x) {
    std::string t = text;
    // Replace from the last value so that earlier positions stay valid.
    const std::array<const char*, 3> values{z, y, x};
    for (int c = 2; c >= 0; --c) {
      const std::size_t p = value_pos(t, line, first + c);
      t.replace(p, value_length(t, p), values[static_cast<std::size_t>(c)]);
    }
    return t;
  };
  Result<Clip> ok = parse_bvh(with_values("180", "180", "30"), "knee.bvh");
  ASSERT_TRUE(ok.ok()) << ok.error().what();
  const Mat3 want =
      principal_rotation('Z', 180) * principal_rotation('Y', 180) * principal_rotation('X', 30);
  EXPECT_LE(max_abs_diff(joint_local_rotation(find_joint("l_knee"), ok->angles(0)), want), 1e-12);
  EXPECT_NEAR(ok->angles(0)[find_dof("l_knee.flexion")], -150.0, 1e-9);

  Result<Clip> bad = parse_bvh(with_values("10", "0", "30"), "knee.bvh");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().context.rfind("knee.bvh:" + std::to_string(line) + ":", 0), 0u)
      << bad.error().what();
  for (const char* part : {"l_knee", "Zrotation Yrotation Xrotation = 10 0 30", "Euler order XYZ"})
    EXPECT_NE(bad.error().message.find(part), std::string::npos) << bad.error().what();
}

// ---------------------------------------------------------------------------------------------
// (3) Malformed inputs: errors name the source, line and column.

TEST(Bvh, TruncatedFilesNameTheLineWhereTheyEnd) {
  const std::string text = bvh_text(random_clip(51, 6, 30.0, 1.75));
  for (std::size_t cut : {std::size_t{5}, std::size_t{300}, text.size() / 2, text.size() - 7,
                          text.rfind('\n', text.size() - 2) + 1}) {
    const std::string t = text.substr(0, cut);
    Result<Clip> r = parse_bvh(t, "test.bvh");
    ASSERT_FALSE(r.ok()) << "cut at " << cut;
    const std::string line = "test.bvh:" + std::to_string(line_of(t, t.size())) + ":";
    EXPECT_EQ(r.error().context.rfind(line, 0), 0u) << "cut at " << cut << ": " << r.error().what();
  }
  // Cut after whole frames: the message says how many of how many.
  const std::size_t last_line = text.rfind('\n', text.size() - 2) + 1;
  Result<Clip> r = parse_bvh(text.substr(0, last_line), "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("5 of the 6 frames"), std::string::npos) << r.error().what();
}

// A rate above kMaxFps or more than kMaxDurationS of frames is refused before any frame is read
// (a Frame Time of 1e-300 was read as 1e300 fps and passed on to cameras and render).
TEST(Bvh, RatesAndLengthsPastTheMaximaAreRefused) {
  const std::string text = bvh_text(random_clip(54, 6, 30.0, 1.75));
  const std::size_t ft = text.find("Frame Time:");
  ASSERT_NE(ft, std::string::npos);
  std::string fast = text;
  fast.replace(ft, text.find('\n', ft) - ft, "Frame Time: 1e-300");
  Result<Clip> r = parse_bvh(fast, "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("at most 1000 fps"), std::string::npos) << r.error().what();
  std::string lng = text;
  const std::size_t fr = text.find("Frames:");
  lng.replace(fr, text.find('\n', fr) - fr, "Frames: 2000000000");
  r = parse_bvh(lng, "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("more than 600 s at 30 fps"), std::string::npos)
      << r.error().what();
}

TEST(Bvh, WrongJointNameNamesTheToken) {
  const std::string text = bvh_text(one_frame_clip(52));
  for (const char* bad : {"l_kne", "r_knee"}) {  // unknown, and a known joint in the wrong place
    std::string t = text;
    const std::size_t at = t.find("JOINT l_knee") + 6;
    t.replace(at, 6, bad);
    Result<Clip> r = parse_bvh(t, "test.bvh");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().context, where(t, at)) << r.error().what();
    EXPECT_NE(r.error().message.find(bad), std::string::npos) << r.error().what();
    EXPECT_NE(r.error().message.find("l_knee"), std::string::npos) << r.error().what();
  }
  // A missing joint: the parent's closing brace reports it.
  std::string t = text;
  const std::size_t begin = t.find("\n        JOINT l_wrist\n") + 1;
  const std::size_t end = t.find("\n        }\n", begin) + 11;
  t.erase(begin, end - begin);
  Result<Clip> r = parse_bvh(t, "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("l_wrist"), std::string::npos) << r.error().what();
  EXPECT_EQ(r.error().context.rfind("test.bvh:" + std::to_string(line_of(t, begin)) + ":", 0), 0u)
      << r.error().what();
}

TEST(Bvh, BadNumbersNameLineColumnAndToken) {
  const std::string text = bvh_text(one_frame_clip(53));
  const int line = first_frame_line(text) + 1;  // the second frame
  for (const char* bad : {"1.2.3", "abc", "nan", "0x10", "--1", "inf"}) {
    std::string t = text;
    const std::size_t at = value_pos(t, line, 7);
    t.replace(at, value_length(t, at), bad);
    Result<Clip> r = parse_bvh(t, "test.bvh");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().context, where(t, at)) << r.error().what();
    EXPECT_NE(r.error().message.find(std::string("'") + bad + "'"), std::string::npos)
        << r.error().what();
    EXPECT_NE(r.error().message.find("frame 1"), std::string::npos) << r.error().what();
  }
  // A bad OFFSET number in the hierarchy.
  std::string t = text;
  const std::size_t at = t.find("OFFSET", t.find("JOINT l_elbow")) + 7;
  t.replace(at, 1, "x");
  Result<Clip> r = parse_bvh(t, "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().context, where(t, at)) << r.error().what();
  EXPECT_NE(r.error().message.find("l_elbow"), std::string::npos) << r.error().what();
}

TEST(Bvh, TooFewOrTooManyNumbersOnAFrameLine) {
  const std::string text = bvh_text(one_frame_clip(54));
  const int line = first_frame_line(text);
  {
    std::string t = text;
    const std::size_t eol = t.find('\n', value_pos(t, line, 0));
    const std::size_t last = t.rfind(' ', eol);
    t.erase(last, eol - last);  // drop the last value (r_ankle's last channel)
    Result<Clip> r = parse_bvh(t, "test.bvh");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().context.rfind("test.bvh:" + std::to_string(line) + ":", 0), 0u)
        << r.error().what();
    EXPECT_NE(r.error().message.find("47 values, expected 48"), std::string::npos)
        << r.error().what();
  }
  {
    std::string t = text;
    const std::size_t eol = t.find('\n', value_pos(t, line, 0));
    t.insert(eol, " 0");
    Result<Clip> r = parse_bvh(t, "test.bvh");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().context, where(t, eol + 1)) << r.error().what();
  }
  {
    std::string t = text + "0 0 0\n";  // a frame more than announced
    Result<Clip> r = parse_bvh(t, "test.bvh");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().context, where(t, text.size())) << r.error().what();
  }
}

TEST(Bvh, NonZeroChannelOffTheDofAxesIsAnError) {
  const std::string text = bvh_text(one_frame_clip(55));
  const RefBvh b = read_reference(text);
  int node = 0;
  while (b.nodes[static_cast<std::size_t>(node)].name != "l_knee") ++node;
  const RefNode& knee = b.nodes[static_cast<std::size_t>(node)];
  ASSERT_EQ(knee.channels[1], "Yrotation");
  const int line = first_frame_line(text) + 2;  // the third frame
  std::string t = text;
  const std::size_t at = value_pos(t, line, knee.first_value + 1);
  t.replace(at, value_length(t, at), "5.25");
  Result<Clip> r = parse_bvh(t, "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().context, where(t, at)) << r.error().what();
  for (const char* part : {"l_knee", "Yrotation", "5.25", "frame 2"})
    EXPECT_NE(r.error().message.find(part), std::string::npos) << part << ": " << r.error().what();

  // Below the 1e-6 deg tolerance it is read as zero.
  t = text;
  t.replace(at, value_length(t, at), "4e-7");
  EXPECT_TRUE(parse_bvh(t, "test.bvh").ok());
  // The root's Xrotation is the pelvis tilt: read inside its range, an error beyond it.
  t = text;
  const std::size_t tilt = value_pos(t, line, 4);  // root Xrotation
  t.replace(tilt, value_length(t, tilt), "-3");
  r = parse_bvh(t, "test.bvh");
  ASSERT_TRUE(r.ok()) << r.error().what();
  EXPECT_EQ(r->root[2].tilt_deg, -3.0);
  t = text;
  t.replace(tilt, value_length(t, tilt), "-35");
  r = parse_bvh(t, "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().context, where(t, tilt)) << r.error().what();
  EXPECT_NE(r.error().message.find("pelvis range"), std::string::npos) << r.error().what();
}

TEST(Bvh, StructuralErrorsNameWhatWasExpected) {
  const std::string text = bvh_text(one_frame_clip(56));
  struct Case {
    std::string from, to, expect;
  };
  const std::vector<Case> cases = {
      {"CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS Xrotation Zrotation Yrotation",
       "channel count"},
      {"CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 3 Xrotation Yrotation Wrotation",
       "channel name"},
      {"CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 2 Yrotation Zrotation",
       "no Xrotation channel"},
      {"HIERARCHY", "HIERARCH", "HIERARCHY"},
      {"ROOT sacroiliac", "ROOT hips", "sacroiliac"},
      {"Frames:", "Frames", "Frames:"},
      {"Frame Time:", "Frame Tim:", "Time:"},
      {"Frames: 3", "Frames: three", "frame count"},
      {"OFFSET 0 0 0", "OFFSET 0 0.1 0", "root OFFSET"},
      {"End Site", "End Sight", "Site"},
  };
  for (const Case& c : cases) {
    std::string t = text;
    const std::size_t at = t.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    t.replace(at, c.from.size(), c.to);
    Result<Clip> r = parse_bvh(t, "test.bvh");
    ASSERT_FALSE(r.ok()) << c.to;
    EXPECT_EQ(r.error().context.rfind("test.bvh:" + std::to_string(line_of(t, at)) + ":", 0), 0u)
        << c.to << ": " << r.error().what();
    EXPECT_NE(r.error().message.find(c.expect), std::string::npos)
        << c.to << ": " << r.error().what();
  }
  // Offsets that are not the actionfarm proportions.
  std::string t = text;
  const std::size_t at = t.find("OFFSET", t.find("JOINT l_knee"));
  t.replace(at + 9, 8, "-0.40000");  // y offset -0.39375 (0.225 × 1.75 m)
  Result<Clip> r = parse_bvh(t, "test.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("l_knee"), std::string::npos) << r.error().what();
}

TEST(Bvh, CrlfTabsAndExtraWhitespaceParseIdentically) {
  const Clip clip = random_clip(57, 9, 30.0, 1.81);
  const std::string text = bvh_text(clip);
  Result<Clip> lf = parse_bvh(text, "lf.bvh");
  ASSERT_TRUE(lf.ok()) << lf.error().what();
  std::string crlf, tabs;
  for (char ch : text) {
    if (ch == '\n') crlf += '\r';
    crlf += ch;
    tabs += ch == ' ' ? std::string("\t  ") : std::string(1, ch);
  }
  for (const std::string& t : {crlf, tabs, std::string("\n\n") + text + "\n\n"}) {
    Result<Clip> r = parse_bvh(t, "ws.bvh");
    ASSERT_TRUE(r.ok()) << r.error().what();
    EXPECT_EQ(r->frames, lf->frames);
    EXPECT_EQ(r->fps, lf->fps);
    EXPECT_EQ(r->height_m, lf->height_m);
    EXPECT_EQ(r->angles_deg, lf->angles_deg);
    for (int k = 0; k < clip.frames; ++k) {
      EXPECT_EQ(r->root[k].position_m, lf->root[k].position_m);
      EXPECT_EQ(r->root[k].yaw_deg, lf->root[k].yaw_deg);
    }
  }
  // Lines still count in a CRLF file.
  std::string bad = crlf;
  const std::size_t at = bad.find("JOINT l_knee") + 6;
  bad.replace(at, 6, "l_kne");
  Result<Clip> r = parse_bvh(bad, "crlf.bvh");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().context,
            "crlf.bvh:" + std::to_string(line_of(text, text.find("JOINT l_knee"))) + ":" +
                std::to_string(column_of(text, text.find("JOINT l_knee")) + 6));
}

TEST(Bvh, ArbitraryBytesNeverCrash) {
  const std::string text = bvh_text(one_frame_clip(58));
  Pcg32 rng(7);
  for (int i = 0; i < 300; ++i) {
    std::string t = text;
    const int edits = 1 + static_cast<int>(rng.below(4));
    for (int e = 0; e < edits; ++e) {
      const std::size_t p = rng.below(static_cast<std::uint32_t>(t.size()));
      t[p] = static_cast<char>(rng.below(256));
    }
    Result<Clip> r = parse_bvh(t, "fuzz.bvh");
    if (!r.ok()) {
      EXPECT_EQ(r.error().context.rfind("fuzz.bvh", 0), 0u) << r.error().what();
    }
  }
  EXPECT_FALSE(parse_bvh("", "empty.bvh").ok());
}

// ---------------------------------------------------------------------------------------------
// (4) Hierarchy.

TEST(Bvh, HierarchyHasOurJointsAndEndSitesOnEveryLeaf) {
  const Clip clip = random_clip(61, 2, 30.0, 1.9);
  const std::string text = bvh_text(clip);
  std::istringstream in(text);
  std::string tok;
  int roots = 0, joint_entries = 0, end_site_entries = 0;
  while (in >> tok && tok != "MOTION") {
    roots += tok == "ROOT";
    joint_entries += tok == "JOINT";
    end_site_entries += tok == "End";
  }
  EXPECT_EQ(roots, 1);
  EXPECT_EQ(roots + joint_entries, kJointCount);
  EXPECT_EQ(end_site_entries, 5);

  const RefBvh b = read_reference(text);
  ASSERT_EQ(static_cast<int>(b.nodes.size()), kJointCount);
  for (const RefNode& n : b.nodes) {
    const int j = find_joint(n.name);
    ASSERT_GE(j, 0) << n.name;
    const int parent = joints()[j].parent;
    EXPECT_EQ(parent < 0 ? std::string() : std::string(joints()[parent].name),
              n.parent < 0 ? std::string() : b.nodes[n.parent].name)
        << n.name;
    EXPECT_LE(glm::length(n.offset -
                          (parent < 0 ? Vec3(0.0) : joints()[j].offset_per_height * clip.height_m)),
              1e-10)
        << n.name;
    EXPECT_EQ(n.children == 0, n.has_end_site) << n.name << ": every leaf needs an End Site";
    EXPECT_EQ(n.channels.size(), parent < 0 ? 6u : 3u) << n.name;
    if (!n.has_end_site) continue;
    EXPECT_GT(glm::length(n.end_site), 0.0) << n.name;
    for (const FootPoint& e : end_sites()) {
      if (e.joint != j) continue;
      EXPECT_LE(glm::length(n.end_site - e.offset_per_height * clip.height_m), 1e-10) << n.name;
    }
  }
  EXPECT_NE(text.find("CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation"),
            std::string::npos);
  EXPECT_NE(
      text.find("JOINT l_wrist\n        {\n          OFFSET 0 -0.2755 0\n          CHANNELS 3 "
                "Zrotation Xrotation Yrotation"),
      std::string::npos)
      << text.substr(0, 2000);
}

// ---------------------------------------------------------------------------------------------
// Independent check: Blender's BVH importer (Debian blender 3.4) against our FK.

std::string json_vec(const Vec3& v) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "[%.17g, %.17g, %.17g]", v.x, v.y, v.z);
  return buf;
}

// Expected world positions (glTF/BVH frame, metres) of every joint and end site at `frames`.
std::string expected_json(const Clip& clip, const std::vector<int>& frames, double tolerance_m) {
  std::string out = "{\n \"tolerance_m\": " + std::to_string(tolerance_m) + ",\n \"frames\": [";
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const int k = frames[f];
    std::array<Vec3, kJointCount> pos;
    std::array<Mat3, kJointCount> rot;
    FkJob job{clip.angles(k), clip.root[k], clip.height_m, pos, rot};
    job.run();
    out += f ? ",\n  {" : "\n  {";
    out += "\"frame\": " + std::to_string(k) + ", \"joints\": {";
    for (int j = 0; j < kJointCount; ++j)
      out += (j ? ", \"" : "\"") + std::string(joints()[j].name) + "\": " + json_vec(pos[j]);
    out += "}, \"end_sites\": {";
    for (std::size_t e = 0; e < end_sites().size(); ++e) {
      const FootPoint& site = end_sites()[e];
      out += (e ? ", \"" : "\"") + std::string(joints()[site.joint].name) + "\": " +
             json_vec(pos[site.joint] + rot[site.joint] * (site.offset_per_height * clip.height_m));
    }
    out += "}}";
  }
  return out + "\n ]\n}\n";
}

TEST(Bvh, BlenderImportMatchesOurForwardKinematics) {
  if (std::system("command -v blender > /dev/null 2>&1") != 0) {
    std::printf("SKIPPED: blender not installed\n");
    GTEST_SKIP() << "SKIPPED: blender not installed";
  }
  const ScratchDir scratch;
  const std::filesystem::path& dir = scratch.path;
  std::vector<Clip> clips = database_clips();
  clips.push_back(random_clip(71, 8, 30.0, 1.7));
  for (const Clip& clip : clips) {
    const std::filesystem::path bvh = dir / (clip.name + ".bvh");
    const std::filesystem::path expected = dir / (clip.name + ".json");
    const std::filesystem::path log = dir / (clip.name + ".log");
    ASSERT_TRUE(write_bvh(clip, bvh).ok());
    std::vector<int> frames{0, clip.frames / 3, clip.frames / 2, clip.frames - 1};
    {
      std::ofstream out(expected);
      out << expected_json(clip, frames, kBlenderPositionM);
      ASSERT_TRUE(out.good());
    }
    const std::string cmd = "blender -b --factory-startup --python-exit-code 1 -P '" +
                            std::string(FARM_SOURCE_DIR) + "/tests/sim/blender_bvh_check.py' -- '" +
                            bvh.string() + "' '" + expected.string() + "' > '" + log.string() +
                            "' 2>&1";
    const int rc = std::system(cmd.c_str());
    std::ifstream in(log);
    const std::string output((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
    EXPECT_EQ(rc, 0) << cmd << "\n" << output;
    const std::size_t line = output.find("blender_bvh_check:");
    ASSERT_NE(line, std::string::npos) << output;
    std::printf("%s: %s\n", clip.name.c_str(),
                output.substr(line, output.find('\n', line) - line).c_str());
  }
}

}  // namespace
}  // namespace farm::sim
