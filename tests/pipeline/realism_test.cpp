#include <farm/pipeline/realism.h>

#include <algorithm>

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>

#include <farm/base/io.h>
#include <farm/base/rng.h>
#include <farm/sim/bvh.h>
#include <farm/sim/database.h>
#include <farm/sim/mutation.h>
#include <farm/sim/skeleton.h>

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;

int stat_index(std::string_view name) {
  for (int i = 0; i < kStatCount; ++i)
    if (realism_statistics()[i].name == name) return i;
  ADD_FAILURE() << "no statistic " << name;
  return 0;
}

// A standing clip (all angles 0 except `knee_deg` on the left knee) whose pelvis moves at
// `speed_m_s` along heading `yaw_deg`.
sim::Clip standing_clip(double speed_m_s, double yaw_deg, double knee_deg, int frames = 60) {
  sim::Clip c;
  c.fps = 30.0;
  c.frames = frames;
  c.height_m = 1.75;
  c.angles_deg.assign(static_cast<std::size_t>(frames) * sim::kDofCount, 0.0);
  c.rates_deg_s.assign(c.angles_deg.size(), 0.0);
  const int knee = sim::find_dof("l_knee.flexion");
  const double yaw = yaw_deg * 3.14159265358979323846 / 180.0;
  for (int k = 0; k < frames; ++k) {
    c.angles_deg[static_cast<std::size_t>(k) * sim::kDofCount + knee] = knee_deg;
    const double s = speed_m_s * k / c.fps;
    c.root.push_back({Vec3(s * std::sin(yaw), 0.95, s * std::cos(yaw)), yaw_deg});
  }
  return c;
}

// A mutated clip of `action` the way the farm makes one.
sim::Clip farm_clip(const std::string& action, std::uint64_t seed) {
  const sim::Database& db = sim::builtin_database();
  const sim::ActionDesc* desc = db.find_action(action);
  EXPECT_NE(desc, nullptr) << action;
  Result<sim::Mutated> m =
      sim::mutate(db, *desc, hash_mix({seed, static_cast<std::uint64_t>(Stream::kMotion), 0}));
  EXPECT_TRUE(m.ok()) << m.error().what();
  sim::CompileOptions co;
  co.fps = 30.0;
  co.height_m = 1.6 + 0.3 * Pcg32(seed).uniform();
  Result<sim::Clip> clip = sim::compile(m->action, co);
  EXPECT_TRUE(clip.ok()) << clip.error().what();
  return std::move(clip).value();
}

struct TempDir {
  fs::path path;
  TempDir() {
    char tmpl[] = "/tmp/realism_test_XXXXXX";
    path = ::mkdtemp(tmpl);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

TEST(RealismStats, PelvisSpeedIsTheRootSpeed) {
  for (double yaw : {0.0, 63.0, -140.0}) {
    const JointTrack t = track_from_clip(standing_clip(1.3, yaw, 0.0), "walk", "test");
    const auto s = window_statistics(t, 0, 36);
    EXPECT_NEAR(s[stat_index("speed_m_s")], 1.3, 1e-9) << yaw;
    EXPECT_NEAR(s[stat_index("speed_variation_m_s")], 0.0, 1e-9);
    EXPECT_NEAR(s[stat_index("heading_change_deg")], 0.0, 1e-9);
    EXPECT_NEAR(s[stat_index("pelvis_height_range_m")], 0.0, 1e-9);
    EXPECT_NEAR(s[stat_index("lateral_sway_m")], 0.0, 1e-9);
    EXPECT_TRUE(std::isnan(s[stat_index("cadence_steps_min")]));  // no steps
    EXPECT_TRUE(std::isnan(s[stat_index("hand_frequency_hz")]));  // hands still
  }
}

TEST(RealismStats, KneeAngleIsTheKneeFlexion) {
  const JointTrack t = track_from_clip(standing_clip(0.0, 20.0, 40.0), "squat", "test");
  const auto s = window_statistics(t, 0, 36);
  EXPECT_NEAR(s[stat_index("knee_flexion_max_deg")], 40.0, 1e-6);
  // The flexed leg's ankle is higher: the supporting leg is the straight right one.
  EXPECT_NEAR(s[stat_index("support_knee_flexion_deg")], 0.0, 1e-6);
  EXPECT_NEAR(s[stat_index("trunk_lean_max_deg")], 0.0, 1e-6);
  EXPECT_NEAR(s[stat_index("arm_elevation_max_deg")], 0.0, 1e-6);
  EXPECT_NEAR(track_stature_m(t), 1.75, 1e-3);
}

TEST(RealismStats, WalkHasStepsAndCadence) {
  const JointTrack t = track_from_clip(farm_clip("walk", 5), "walk", "test");
  ASSERT_GE(t.frames, 60);
  const auto s = window_statistics(t, 20, 56);
  EXPECT_GT(s[stat_index("speed_m_s")], 0.5);
  EXPECT_GT(s[stat_index("step_length_m")], 0.2);
  EXPECT_GT(s[stat_index("cadence_steps_min")], 60.0);
  EXPECT_LT(s[stat_index("cadence_steps_min")], 180.0);
}

TEST(RealismFeatures, InvariantToTranslationAndRotationAboutUp) {
  const JointTrack t = track_from_clip(farm_clip("wave", 7), "wave", "test");
  JointTrack moved = t;
  const double a = 1.1;  // rad
  for (Vec3& p : moved.positions_m) {
    const Vec3 r(std::cos(a) * p.x + std::sin(a) * p.z, p.y,
                 -std::sin(a) * p.x + std::cos(a) * p.z);
    p = r + Vec3(3.5, 0.25, -7.0);
  }
  const std::vector<float> f0 = window_features(t, 0, 36);
  const std::vector<float> f1 = window_features(moved, 0, 36);
  ASSERT_EQ(static_cast<int>(f0.size()), realism_feature_count());
  ASSERT_EQ(f0.size(), f1.size());
  for (std::size_t i = 0; i < f0.size(); ++i)
    EXPECT_NEAR(f0[i], f1[i], 1e-4 * (1.0 + std::abs(f0[i]))) << "feature " << i;
  const auto s0 = window_statistics(t, 0, 36), s1 = window_statistics(moved, 0, 36);
  for (int i = 0; i < kStatCount; ++i) {
    if (std::isfinite(s0[i])) {
      EXPECT_NEAR(s0[i], s1[i], 1e-6) << realism_statistics()[i].name;
    }
  }
}

TEST(RealismSpans, ParsesAndRejects) {
  Result<RealismSpans> ok = parse_realism_spans(
      R"({"format": "actionfarm.realism_spans", "version": 1,
          "spans": {"wave/14_25.amc": [[15.9, 16.9], [19.1, 22.0]]}})",
      "s.json");
  ASSERT_TRUE(ok.ok()) << ok.error().what();
  ASSERT_EQ(ok->spans.at("wave/14_25.amc").size(), 2u);
  EXPECT_DOUBLE_EQ(ok->spans.at("wave/14_25.amc")[1].second, 22.0);
  struct Case {
    const char* text;
    const char* expect;
  };
  const Case cases[] = {
      {R"({"format": "x", "version": 1, "spans": {}})", "s.json: format"},
      {R"({"format": "actionfarm.realism_spans", "version": 2, "spans": {}})", "s.json: version"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": [], "x": 1})",
       "s.json: x: unknown key"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": []})", "s.json: spans"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": {"walk": [[0, 1]]}})",
       "is not <action>/<file>"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": {"a/b": [[2, 1]]}})",
       "spans.a/b[0]: [2, 1] must have 0 <= begin_s < end_s"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": {"a/b": [[-1, 1]]}})",
       "spans.a/b[0]"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": {"a/b": [[0, 1, 2]]}})",
       "is not [begin_s, end_s]"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": {"a/b": []}})",
       "non-empty"},
      {R"({"format": "actionfarm.realism_spans", "version": 1, "spans": {)", "malformed JSON"},
  };
  for (const Case& c : cases) {
    Result<RealismSpans> r = parse_realism_spans(c.text, "s.json");
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_NE(r.error().what().find(c.expect), std::string::npos)
        << r.error().what() << " lacks " << c.expect;
  }
}

TEST(RealismCapture, MissingCapturesAreErrorsNamingTheFile) {
  Result<sim::Clip> r = load_real_clip("/nowhere/run/127_03.amc");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("127_03"), std::string::npos) << r.error().what();
  Result<sim::Clip> b = load_real_clip("/nowhere/walk/none.bvh");
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().what().find("none.bvh"), std::string::npos);
}

TEST(RealismRun, RejectsOptionsOutOfRange) {
  TempDir tmp;
  RealismOptions o;
  o.real_dir = tmp.path;
  o.out_dir = tmp.path / "out";
  o.clips_per_action = 0;
  Result<RealismReport> r = run_realism(o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("--clips-per-action"), std::string::npos);
  o.clips_per_action = 2;
  o.window_s = 100;
  r = run_realism(o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("--window-s"), std::string::npos);
  o.window_s = 1.2;
  r = run_realism(o);  // no captures
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("has no captures"), std::string::npos) << r.error().what();
  EXPECT_FALSE(fs::exists(o.out_dir / "realism.json"));
}

// Clips of other seeds than the training ones, exported to BVH like a capture folder.
void write_sim_captures(const fs::path& dir, const std::vector<std::string>& actions) {
  for (const std::string& a : actions) {
    fs::create_directories(dir / a);
    for (std::uint64_t s = 0; s < 2; ++s) {
      const sim::Clip c = farm_clip(a, 1000 + s);
      ASSERT_TRUE(sim::write_bvh(c, dir / a / fmt::format("sim_{}.bvh", s)).ok());
    }
  }
}

TEST(RealismRun, SimToSimRecallIsHigh) {
  TempDir tmp;
  const std::vector<std::string> actions = sim::builtin_database().action_names();
  write_sim_captures(tmp.path / "real", actions);
  RealismOptions o;
  o.real_dir = tmp.path / "real";
  o.out_dir = tmp.path / "out";
  o.clips_per_action = 8;
  o.plots = false;
  Result<RealismReport> r = run_realism(o);
  ASSERT_TRUE(r.ok()) << r.error().what();
  EXPECT_EQ(r->classes.size(), actions.size());
  EXPECT_GT(r->macro_recall, 0.8);
  std::printf("sim->sim macro recall %.3f, accuracy %.3f\n", r->macro_recall, r->accuracy);
  EXPECT_TRUE(fs::is_regular_file(o.out_dir / "realism.json"));
  EXPECT_TRUE(fs::is_regular_file(o.out_dir / "realism.md"));
  for (const fs::directory_entry& e : fs::directory_iterator(o.out_dir))
    EXPECT_EQ(e.path().filename().string().find(".realism.tmp"), std::string::npos);
}

TEST(RealismRun, TwoRunsGiveIdenticalJson) {
  TempDir tmp;
  write_sim_captures(tmp.path / "real", {"walk", "squat", "wave"});
  RealismOptions o;
  o.real_dir = tmp.path / "real";
  o.clips_per_action = 3;
  o.seed = 9;
  o.plots = false;  // the CLI test checks the PNGs
  o.out_dir = tmp.path / "a";
  ASSERT_TRUE(run_realism(o).ok());
  o.out_dir = tmp.path / "b";
  ASSERT_TRUE(run_realism(o).ok());
  Result<std::string> a = read_file(tmp.path / "a" / "realism.json");
  Result<std::string> b = read_file(tmp.path / "b" / "realism.json");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(*a, *b);
}

// --features writes every window's features, synthetic and real, in the forest's order; a run
// without it leaves no stale windows.csv of an earlier report beside the new one.
TEST(RealismRun, FeaturesFileHoldsEveryWindow) {
  TempDir tmp;
  write_sim_captures(tmp.path / "real", {"walk", "squat"});
  RealismOptions o;
  o.real_dir = tmp.path / "real";
  o.clips_per_action = 2;
  o.plots = false;
  o.features = true;
  o.out_dir = tmp.path / "out";
  Result<RealismReport> r = run_realism(o);
  ASSERT_TRUE(r.ok()) << r.error().what();
  Result<std::string> csv = read_file(o.out_dir / "windows.csv");
  ASSERT_TRUE(csv.ok());
  std::vector<std::string> lines;
  for (std::size_t at = 0; at < csv->size();) {
    const std::size_t nl = csv->find('\n', at);
    ASSERT_NE(nl, std::string::npos) << "every row ends with a newline";
    lines.push_back(csv->substr(at, nl - at));
    at = nl + 1;
  }
  int ours = 0, real = 0;
  for (const auto& [a, n] : r->ours_windows) ours += n;
  for (const auto& [a, n] : r->real_windows) real += n;
  ASSERT_EQ(lines.size(), static_cast<std::size_t>(1 + ours + real));
  const std::vector<std::string> names = realism_feature_names();
  std::string header = "side,action,source,begin_frame,end_frame";
  for (const std::string& n : names) header += "," + n;
  EXPECT_EQ(lines[0], header);
  int sim_rows = 0, real_rows = 0;
  for (std::size_t i = 1; i < lines.size(); ++i) {
    std::vector<std::string> f;
    std::size_t at = 0;
    for (;;) {
      const std::size_t c = lines[i].find(',', at);
      f.push_back(lines[i].substr(at, c == std::string::npos ? std::string::npos : c - at));
      if (c == std::string::npos) break;
      at = c + 1;
    }
    ASSERT_EQ(f.size(), 5 + names.size()) << "row " << i;
    sim_rows += f[0] == "sim";
    real_rows += f[0] == "real";
    if (f[0] == "real") {
      EXPECT_TRUE(f[1] == "walk" || f[1] == "squat") << f[1];
    } else {
      EXPECT_NE(sim::builtin_database().find_action(f[1]), nullptr) << f[1];
    }
    EXPECT_GT(std::stoi(f[4]), std::stoi(f[3]));
    for (std::size_t k = 5; k < f.size(); ++k)
      EXPECT_TRUE(std::isfinite(std::stod(f[k]))) << names[k - 5] << " row " << i;
  }
  EXPECT_EQ(sim_rows, ours);
  EXPECT_EQ(real_rows, real);
  o.features = false;
  ASSERT_TRUE(run_realism(o).ok());
  EXPECT_FALSE(fs::exists(o.out_dir / "windows.csv"));
}

TEST(RealismRun, DevSetEveryActionWithCaptures) {
  const fs::path dev = FARM_SOURCE_DIR "/../shared/mocap-dev";
  if (!fs::is_directory(dev)) GTEST_SKIP() << "no " << dev << " (the mocap dev set)";
  TempDir tmp;
  RealismOptions o;
  o.real_dir = dev;
  o.spans_file = FARM_SOURCE_DIR "/assets/realism/mocap_dev_spans.json";
  o.clips_per_action = 3;
  o.out_dir = tmp.path / "out";
  o.plots = false;
  Result<RealismReport> r = run_realism(o);
  ASSERT_TRUE(r.ok()) << r.error().what();
  // Every action but clap (no capture) has real windows: BVH and ASF/AMC captures alike.
  for (const std::string& a : sim::builtin_database().action_names())
    if (a != "clap") {
      EXPECT_GT(r->real_windows[a], 0) << a;
    }
  EXPECT_EQ(r->classes.size(), 13u);
  // The report says which features the forest leans on, most important first.
  ASSERT_EQ(r->top_features.size(), static_cast<std::size_t>(kRealismTopFeatures));
  for (std::size_t i = 1; i < r->top_features.size(); ++i)
    EXPECT_GE(r->top_features[i - 1].second, r->top_features[i].second);
  const std::vector<std::string> names = realism_feature_names();
  EXPECT_EQ(names.size(), static_cast<std::size_t>(realism_feature_count()));
  EXPECT_NE(std::find(names.begin(), names.end(), r->top_features[0].first), names.end());
  for (const auto& [f, why] : r->skipped) EXPECT_EQ(f, "clap/") << f << ": " << why;
  std::printf("dev set: macro recall %.3f over %zu classes\n", r->macro_recall, r->classes.size());
}

}  // namespace
}  // namespace farm::pipeline
