// The farm end to end on a tiny spec (2 actions × 2 clips × 8 frames at 64×48): every file,
// video frame counts read back with OpenCV, 2D labels against cv::projectPoints, the COCO files
// against labels.json, resume after a simulated crash, 2 shards + merge = one run, one thread =
// two threads, verify's QA, and bad specs.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <farm/pipeline/corpus.h>
#include <farm/pipeline/farm.h>
#include <farm/pipeline/video.h>

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr const char* kTinySpec = R"({
  "format": "actionfarm.corpus", "version": 1, "name": "tiny", "seed": 7,
  "actions": ["walk", "wave"], "clips_per_action": 2, "fps": 15, "max_frames": 8,
  "body": {"height_m": {"uniform": [1.6, 1.9]}, "random_colors": true},
  "camera": {"sampler": {"margin_px": 2}},
  "scene": {"props": {"uniform": [0, 2]}},
  "render": {"width": 64, "height": 48, "spp": 4},
  "splits": {"by": "ratio", "ratios": {"train": 0.5, "val": 0.25, "test": 0.25}}
})";

// Removes every folder temp_dir() made when the test program ends.
std::vector<fs::path>& made() {
  static std::vector<fs::path> dirs;
  return dirs;
}
class Cleanup : public ::testing::Environment {
 public:
  void TearDown() override {
    for (const fs::path& d : made()) fs::remove_all(d);
  }
};
[[maybe_unused]] ::testing::Environment* const kCleanup =
    ::testing::AddGlobalTestEnvironment(new Cleanup);

fs::path temp_dir(const std::string& name) {
  // Per process: ctest runs the cases of this file in parallel processes.
  const fs::path d = fs::temp_directory_path() / fmt::format("farm_test_{}_{}", name, ::getpid());
  fs::remove_all(d);
  fs::create_directories(d);
  made().push_back(d);
  return d;
}

std::string bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

json load(const fs::path& p) { return json::parse(bytes(p)); }

// Every regular file under `dir`, relative path → bytes.
std::map<std::string, std::string> tree(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const fs::directory_entry& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out[fs::relative(e.path(), dir).generic_string()] = bytes(e.path());
  return out;
}

void expect_same_tree(const fs::path& a, const fs::path& b) {
  const auto ta = tree(a), tb = tree(b);
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [k, v] : ta) {
    auto it = tb.find(k);
    ASSERT_NE(it, tb.end()) << k;
    EXPECT_TRUE(it->second == v) << k << " differs between " << a << " and " << b;
  }
}

FarmSummary farm(const fs::path& spec, const fs::path& out, int threads = 0, int shard = 0,
                 int shards = 1) {
  FarmArgs a;
  a.spec = spec.string();
  a.out_dir = out.string();
  a.threads = threads;
  a.shard_index = shard;
  a.shard_count = shards;
  a.quiet = true;
  Result<FarmSummary> r = run_farm(a);
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().what());
  return r.ok() ? *r : FarmSummary{};
}

struct Reference {
  fs::path root, spec, out;
};

const Reference& reference() {
  static const Reference* r = [] {
    auto* x = new Reference;
    x->root = temp_dir("ref");
    x->spec = x->root / "tiny.json";
    std::ofstream(x->spec) << kTinySpec;
    x->out = x->root / "out";
    const FarmSummary s = farm(x->spec, x->out, 2);
    EXPECT_EQ(s.planned, 4);
    EXPECT_EQ(s.rendered, 4);
    EXPECT_EQ(s.failed, 0);
    EXPECT_EQ(s.frames, 32);
    return x;
  }();
  return *r;
}

TEST(Farm, WritesEveryFileWithMatchingVideosAndLabels) {
  const Reference& r = reference();
  for (const char* f :
       {"dataset.json", "provenance.json", "manifest.jsonl",
        "annotations/coco_keypoints_train.json", "annotations/coco_keypoints_val.json",
        "annotations/coco_keypoints_test.json", "report/coverage.png", "preview/walk.png",
        "preview/wave.png"})
    EXPECT_TRUE(fs::is_regular_file(r.out / f)) << f;
  std::ifstream manifest(r.out / "manifest.jsonl");
  std::string line;
  int clips = 0;
  while (std::getline(manifest, line)) {
    const json e = json::parse(line);
    EXPECT_EQ(e["index"], clips);
    ++clips;
    const json labels = load(r.out / e["labels"].get<std::string>());
    EXPECT_EQ(labels["format"], "actionfarm.clip_labels");
    EXPECT_EQ(labels["frame_count"], 8);
    EXPECT_EQ(labels["frames"].size(), 8u);
    EXPECT_FALSE(labels["actionlets"].empty());
    Result<VideoInfo> v = read_video_info(r.out / e["video"].get<std::string>());
    ASSERT_TRUE(v.ok()) << v.error().what();
    EXPECT_EQ(v->frames, 8);
    EXPECT_EQ(v->width, 64);
    EXPECT_EQ(v->height, 48);
    // 2D labels = cv::projectPoints of the 3D labels with the frame's K, dist, R, t.
    for (const json& f : labels["frames"]) {
      const json& c = f["camera"];
      cv::Matx33d K, R;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
          K(i, j) = c["K"][i][j];
          R(i, j) = c["R"][i][j];
        }
      cv::Vec3d rvec, t(c["t"][0], c["t"][1], c["t"][2]);
      cv::Rodrigues(R, rvec);
      std::vector<double> dist = c["dist"];
      std::vector<cv::Point3d> p3;
      for (const json& p : f["joints_3d_world"]) p3.emplace_back(p[0], p[1], p[2]);
      std::vector<cv::Point2d> p2;
      cv::projectPoints(p3, rvec, t, K, dist, p2);
      for (std::size_t j = 0; j < p2.size(); ++j) {
        EXPECT_NEAR(p2[j].x, f["joints_2d"][j][0].get<double>(), 0.01);
        EXPECT_NEAR(p2[j].y, f["joints_2d"][j][1].get<double>(), 0.01);
      }
      EXPECT_EQ(f["visibility"].size(), 15u);
      EXPECT_GT(f["area"].get<int>(), 0);
    }
    // Every file listed with its checksum.
    for (auto it = e["files"].begin(); it != e["files"].end(); ++it)
      EXPECT_EQ(sha256_hex(bytes(r.out / it.key())), it.value().get<std::string>()) << it.key();
  }
  EXPECT_EQ(clips, 4);
}

// outputs.lossless_video / overlay_video: video.avi (FFV1) decodes to the frames the H.264 video
// approximates; overlay.mp4 equals the video except around the drawn skeleton, which is there.
TEST(Farm, LosslessAndOverlayVideos) {
  const fs::path root = temp_dir("extra");
  std::string text = kTinySpec;
  const std::string key = R"("render":)";
  text.replace(text.find(key), key.size(),
               R"("outputs": {"lossless_video": true, "overlay_video": true}, "render":)");
  std::ofstream(root / "spec.json") << text;
  const FarmSummary s = farm(root / "spec.json", root / "out", 2);
  ASSERT_EQ(s.rendered, 4);
  const json e = json::parse(bytes(root / "out" / "manifest.jsonl")
                                 .substr(0, bytes(root / "out" / "manifest.jsonl").find('\n')));
  ASSERT_TRUE(e["video_lossless"].is_string());
  ASSERT_TRUE(e["overlay"].is_string());
  EXPECT_TRUE(e["files"].contains(e["video_lossless"].get<std::string>()));
  EXPECT_TRUE(e["files"].contains(e["overlay"].get<std::string>()));
  const fs::path dir = root / "out";
  const json labels = load(dir / e["labels"].get<std::string>());
  const int w = labels["width"], h = labels["height"];
  auto mean_abs = [](const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
    double sum = 0;
    for (std::size_t i = 0; i < a.size(); ++i) sum += std::abs(int(a[i]) - int(b[i]));
    return sum / static_cast<double>(a.size());
  };
  for (int f : {0, 7}) {
    Result<std::vector<std::uint8_t>> lossless =
        read_video_frame(dir / e["video_lossless"].get<std::string>(), f);
    Result<std::vector<std::uint8_t>> lossy =
        read_video_frame(dir / e["video"].get<std::string>(), f);
    Result<std::vector<std::uint8_t>> over =
        read_video_frame(dir / e["overlay"].get<std::string>(), f);
    ASSERT_TRUE(lossless.ok() && lossy.ok() && over.ok());
    ASSERT_EQ(lossless->size(), std::size_t(w) * h * 3);
    EXPECT_LT(mean_abs(*lossless, *lossy), 8.0) << "frame " << f;
    // The overlay is the video but for the skeleton: a small part of the frame differs strongly,
    // and the pixels at the joints do.
    const json& fr = labels["frames"][f];
    double near_err = 0;
    int near_n = 0, changed = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        double d = 1e9;
        for (const json& p : fr["joints_2d"])
          d = std::min(d, std::hypot(x + 0.5 - p[0].get<double>(), y + 0.5 - p[1].get<double>()));
        const std::size_t i = (std::size_t(y) * w + x) * 3;
        double err = 0;
        for (int c = 0; c < 3; ++c) err += std::abs(int((*over)[i + c]) - int((*lossy)[i + c]));
        changed += err > 90 ? 1 : 0;
        if (d < 1.5) {
          near_err += err;
          ++near_n;
        }
      }
    ASSERT_GT(near_n, 0);
    EXPECT_GT(near_err / near_n, 60.0) << "frame " << f << ": no skeleton drawn at the joints";
    EXPECT_GT(changed, w * h / 200) << "frame " << f;
    EXPECT_LT(changed, w * h / 4) << "frame " << f << ": the overlay is not the video";
  }
  Result<std::vector<std::string>> problems = verify_dataset((root / "out").string());
  ASSERT_TRUE(problems.ok());
  EXPECT_TRUE(problems->empty()) << (problems->empty() ? "" : problems->front());
}

// The flow QA: the farm records it in labels.json; verify re-runs it on kept EXR frames and
// catches frames whose flow belongs to other frames (here: the EXR files in reverse order). An
// action done in place (a squat going down), so that the reversed frames still put the body under
// the labelled joints and the flow there can be judged.
TEST(Farm, VerifyChecksTheFlowOfKeptExrFrames) {
  const fs::path root = temp_dir("flow");
  std::ofstream(root / "spec.json") << R"({
    "format": "actionfarm.corpus", "version": 1, "name": "flow", "seed": 3,
    "actions": ["squat"], "clips_per_action": 1, "fps": 15, "max_frames": 12,
    "camera": {"sampler": {"margin_px": 4}}, "outputs": {"exr": true},
    "render": {"width": 160, "height": 120, "spp": 1, "bounces": 0}})";
  ASSERT_EQ(farm(root / "spec.json", root / "out", 2).rendered, 1);
  const fs::path clip = root / "out" / "clips" / "squat_000000";
  const json labels = load(clip / "labels.json");
  ASSERT_GE(labels["qa"]["flow_moves"].get<int>(), 20) << "too little motion to judge the flow";
  EXPECT_LT(labels["qa"]["flow_median_error_px"].get<double>(),
            0.5 * labels["qa"]["flow_median_motion_px"].get<double>());
  Result<std::vector<std::string>> clean = verify_dataset((root / "out").string());
  ASSERT_TRUE(clean.ok());
  EXPECT_TRUE(clean->empty()) << (clean->empty() ? "" : clean->front());
  const int n = labels["frame_count"];
  for (int k = 0; k < n; ++k)
    fs::rename(clip / "frames" / fmt::format("{:06d}.exr", k),
               clip / "frames" / fmt::format("r{:06d}.exr", n - 1 - k));
  for (int k = 0; k < n; ++k)
    fs::rename(clip / "frames" / fmt::format("r{:06d}.exr", k),
               clip / "frames" / fmt::format("{:06d}.exr", k));
  Result<std::vector<std::string>> bad = verify_dataset((root / "out").string());
  ASSERT_TRUE(bad.ok());
  bool flow_problem = false;
  for (const std::string& p : *bad)
    flow_problem =
        flow_problem || p.find("the flow does not follow the joints") != std::string::npos;
  EXPECT_TRUE(flow_problem) << bad->size() << " problems, none about the flow";
}

TEST(Farm, CocoKeypointsEqualTheLabels) {
  const Reference& r = reference();
  int images = 0;
  for (const char* split : {"train", "val", "test"}) {
    const json coco = load(r.out / fmt::format("annotations/coco_keypoints_{}.json", split));
    ASSERT_EQ(coco["categories"][0]["keypoints"].size(), 17u);
    ASSERT_EQ(coco["images"].size(), coco["annotations"].size());
    for (std::size_t i = 0; i < coco["images"].size(); ++i) {
      const json& img = coco["images"][i];
      const json& ann = coco["annotations"][i];
      EXPECT_EQ(ann["image_id"], img["id"]);
      const json labels = load(r.out / "clips" / img["clip_id"].get<std::string>() / "labels.json");
      EXPECT_EQ(labels["split"], split);
      const json& f = labels["frames"][img["frame_index"].get<int>()];
      for (int k = 0; k < 17; ++k) {
        const int v = f["coco17_visibility"][k];
        EXPECT_EQ(ann["keypoints"][3 * k + 2], v);
        if (v > 0) {
          EXPECT_EQ(ann["keypoints"][3 * k].get<double>(), f["coco17_2d"][k][0].get<double>());
          EXPECT_EQ(ann["keypoints"][3 * k + 1].get<double>(), f["coco17_2d"][k][1].get<double>());
        }
      }
      EXPECT_EQ(ann["bbox"], f["bbox"]);
      ++images;
    }
  }
  EXPECT_EQ(images, 32);
}

TEST(Farm, ResumeAfterACrashGivesTheSameBytes) {
  const Reference& r = reference();
  const fs::path dir = temp_dir("resume");
  fs::copy(r.out, dir / "out", fs::copy_options::recursive);
  // A crash while clip 2 was being written: its folder gone, a half-written temporary folder and
  // a truncated video of clip 3 left behind, the manifest without them.
  fs::remove_all(dir / "out/clips/wave_000002");
  fs::create_directories(dir / "out/clips/.wave_000002.tmp-99999");
  std::ofstream(dir / "out/clips/.wave_000002.tmp-99999/video.mp4") << "partial";
  fs::resize_file(dir / "out/clips/wave_000003/video.mp4", 100);
  std::ifstream in(dir / "out/manifest.jsonl");
  std::string a, b;
  std::getline(in, a);
  std::getline(in, b);
  in.close();
  std::ofstream(dir / "out/manifest.jsonl") << a << "\n" << b << "\n";
  fs::remove_all(dir / "out/annotations");
  const FarmSummary s = farm(r.spec, dir / "out", 1);
  EXPECT_EQ(s.skipped, 2);
  EXPECT_EQ(s.rendered, 2);
  expect_same_tree(r.out, dir / "out");
}

TEST(Farm, TwoShardsMergedEqualOneRun) {
  const Reference& r = reference();
  const fs::path dir = temp_dir("shards");
  EXPECT_EQ(farm(r.spec, dir / "s0", 1, 0, 2).rendered, 2);
  EXPECT_EQ(farm(r.spec, dir / "s1", 2, 1, 2).rendered, 2);
  // A merge with a shard missing is refused, naming the missing clips.
  Status partial = merge_datasets({(dir / "s0").string()}, (dir / "m0").string());
  ASSERT_FALSE(partial.ok());
  EXPECT_NE(partial.error().what().find("walk_000001"), std::string::npos);
  EXPECT_NE(partial.error().what().find("wave_000003"), std::string::npos);
  ASSERT_TRUE(
      merge_datasets({(dir / "s0").string(), (dir / "s1").string()}, (dir / "m").string()).ok());
  expect_same_tree(r.out, dir / "m");
}

TEST(Farm, VerifyPassesThenCatchesTampering) {
  const Reference& r = reference();
  Result<std::vector<std::string>> ok = verify_dataset(r.out.string());
  ASSERT_TRUE(ok.ok());
  EXPECT_TRUE(ok->empty()) << ok->front();
  const fs::path dir = temp_dir("verify");
  fs::copy(r.out, dir / "out", fs::copy_options::recursive);
  // Swap the left and right hips in one frame's 3D labels (and keep the file's checksum honest
  // so that only the QA can catch it); then corrupt another clip's video.
  const fs::path lp = dir / "out/clips/walk_000000/labels.json";
  json labels = load(lp);
  json& j3 = labels["frames"][3]["joints_3d_world"];
  std::swap(j3[9], j3[12]);
  std::ofstream(lp) << labels.dump(1) << "\n";
  std::ofstream(dir / "out/clips/wave_000002/video.mp4", std::ios::app) << "x";
  Result<std::vector<std::string>> bad = verify_dataset((dir / "out").string());
  ASSERT_TRUE(bad.ok());
  std::string all;
  for (const std::string& p : *bad) all += p + "\n";
  EXPECT_NE(all.find("clips/walk_000000/labels.json: checksum mismatch"), std::string::npos) << all;
  EXPECT_NE(all.find("walk_000000 frame 3: left/right swapped"), std::string::npos) << all;
  EXPECT_NE(all.find("walk_000000 frame 3: 2D labels"), std::string::npos) << all;
  EXPECT_NE(all.find("clips/wave_000002/video.mp4: checksum mismatch"), std::string::npos) << all;
}

TEST(Farm, RefusesAnotherSpecsFolderAndBadSpecs) {
  const Reference& r = reference();
  const fs::path dir = temp_dir("bad");
  const fs::path other = dir / "other.json";
  std::string text = kTinySpec;
  text.replace(text.find("\"seed\": 7"), 9, "\"seed\": 8");
  std::ofstream(other) << text;
  FarmArgs a;
  a.spec = other.string();
  a.out_dir = r.out.string();
  a.quiet = true;
  Result<FarmSummary> s = run_farm(a);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().what().find("another spec"), std::string::npos);
  // Schema errors come with JSON pointers; semantics with the field.
  auto parse = [](const std::string& t) { return parse_corpus_spec(t, "s.json", "."); };
  Result<CorpusSpec> e1 = parse(R"({"format": "actionfarm.corpus", "version": 1, "seed": 1,
                                    "render": {"spp": 0, "width": "wide"}})");
  ASSERT_FALSE(e1.ok());
  EXPECT_NE(e1.error().what().find("/render/spp"), std::string::npos) << e1.error().what();
  EXPECT_NE(e1.error().what().find("/render/width"), std::string::npos) << e1.error().what();
  Result<CorpusSpec> e2 = parse(R"({"format": "actionfarm.corpus", "version": 1, "seed": 1,
                                    "actions": ["moonwalk"]})");
  ASSERT_FALSE(e2.ok());
  EXPECT_NE(e2.error().what().find("unknown action 'moonwalk'"), std::string::npos);
  Result<CorpusSpec> e3 = parse(R"({"format": "actionfarm.corpus", "version": 1, "seed": 1,
                                    "body": {"girth": {"uniform": [0.5, 1.0]}}})");
  ASSERT_FALSE(e3.ok());
  EXPECT_NE(e3.error().what().find("/body/girth"), std::string::npos);
  Result<CorpusSpec> e4 = parse(R"({"format": "actionfarm.corpus", "version": 1, "seed": 1,
                                    "splits": {"by": "ratio", "ratios": {"train": 0.5}}})");
  ASSERT_FALSE(e4.ok());
  EXPECT_NE(e4.error().what().find("sum to 0.5"), std::string::npos);
  Result<CorpusSpec> e5 = parse(R"({"format": "actionfarm.corpus", "version": 1, "seed": 1,
                                    "lighting": {"env_maps": ["../nowhere.exr"]}})");
  ASSERT_FALSE(e5.ok());
  EXPECT_NE(e5.error().what().find("nowhere.exr"), std::string::npos);
  // The embedded default is valid.
  Result<CorpusSpec> d = parse_corpus_spec(default_spec_text(), "builtin", ".");
  ASSERT_TRUE(d.ok()) << d.error().what();
  EXPECT_EQ(plan_clips(*d).size(), 28u);
}

TEST(Farm, HoldsOutCamerasBySplit) {
  const fs::path dir = temp_dir("holdout");
  std::string text = kTinySpec;
  text.replace(
      text.find("\"splits\""), std::string::npos,
      R"("splits": {"by": "camera_azimuth", "holdout": {"range": [0, 180], "split": "test"}}})");
  std::ofstream(dir / "h.json") << text;
  farm(dir / "h.json", dir / "out", 2);
  int n = 0;
  for (const fs::directory_entry& e : fs::directory_iterator(dir / "out/clips")) {
    const json l = load(e.path() / "labels.json");
    const double az = l["camera_rig"]["azimuth_deg"];
    EXPECT_EQ(l["split"] == "test", az >= 0 && az < 180) << e.path() << " azimuth " << az;
    ++n;
  }
  EXPECT_EQ(n, 4);
}

}  // namespace
}  // namespace farm::pipeline
