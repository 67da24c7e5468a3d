#pragma once
/// \file
/// `actionfarm realism`: how realistic a corpus's motion is. Synthetic motion (the vocabulary
/// simulated the way the farm makes a mutated clip, or a farm dataset's 3D labels) and real motion
/// capture (retargeted onto the 15-joint model) are cut into the same windows; per window a set of
/// body-frame, heading-invariant statistics and a fixed-length feature vector are computed; the
/// statistics are compared per action (ours vs real medians and the real p10–p90), and a random
/// forest trained only on synthetic windows is tested on the real ones (the sim→real score).
/// Definitions, protocol and formats: pipeline/README.md, "realism".
///
/// Everything here is deterministic (addressed seeds, single-threaded training) and returns
/// errors as values; nothing throws across this API.

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <farm/base/math.h>
#include <farm/base/result.h>
#include <farm/sim/clip.h>
#include <farm/sim/database.h>
#include <farm/sim/skeleton.h>

namespace farm::pipeline {

/// Frame rate both sides are resampled to (frames per second).
inline constexpr double kRealismFps = 30.0;
/// Limits of the options, checked before anything is allocated.
inline constexpr int kRealismMaxClipsPerAction = 400;
inline constexpr double kRealismMinWindowS = 0.4;
inline constexpr double kRealismMaxWindowS = 10.0;
/// Longest capture or clip read (seconds); longer ones are an error naming the file.
inline constexpr double kRealismMaxClipS = 600.0;
/// Features listed in RealismReport::top_features.
inline constexpr int kRealismTopFeatures = 15;
/// Most spans per file in a spans file.
inline constexpr int kRealismMaxSpansPerFile = 1000;

/// One motion as our 15 joints' world positions (glTF world, +Y up, metres), one frame every
/// 1 / fps seconds, with its action label.
struct JointTrack {
  std::string action;
  std::string source;  ///< file, or "sim:<action>#<clip>", for messages and reports
  double fps = kRealismFps;
  int frames = 0;
  std::vector<Vec3> positions_m;  ///< frames × sim::kJointCount, frame-major, sim joint order

  /// The 15 positions of frame k (precondition 0 ≤ k < frames).
  [[nodiscard]] const Vec3* frame(int k) const {
    return positions_m.data() + static_cast<std::size_t>(k) * sim::kJointCount;
  }
};

/// Forward kinematics of every frame of `clip` (at its height), resampled linearly to `fps`
/// (frame k at k / fps, up to the clip's last frame). Precondition: a well-formed clip.
JointTrack track_from_clip(const sim::Clip& clip, std::string action, std::string source,
                           double fps = kRealismFps);

/// Stature estimated from the joints (mean over frames of hip→knee + knee→ankle, both legs,
/// divided by our leg's 0.471 of stature); used to normalise features. Precondition frames ≥ 1.
double track_stature_m(const JointTrack& track);

/// What one per-window statistic measures.
struct StatInfo {
  std::string_view name;  ///< e.g. "speed_m_s"
  std::string_view unit;  ///< "m/s", "deg", "Hz", …
  std::string_view definition;
};

/// Number of per-window statistics.
inline constexpr int kStatCount = 18;
/// The statistics, in the order window_statistics() returns them.
std::span<const StatInfo, kStatCount> realism_statistics();

/// The statistics of frames [begin, end) of `track` (definitions in realism_statistics() and the
/// README). A statistic that is undefined for the window (no steps, no hand oscillation) is NaN.
/// Preconditions: 0 ≤ begin, end ≤ track.frames, end − begin ≥ 4.
std::array<double, kStatCount> window_statistics(const JointTrack& track, int begin, int end);

/// Length of window_features().
int realism_feature_count();
/// Names of window_features()'s entries, in order: the statistics, "<stat>.defined", then
/// "<joint>.<left|up|forward>.<mean|std|range>" and "<joint>.speed".
std::vector<std::string> realism_feature_names();
/// The classifier's fixed-length feature vector of frames [begin, end): the statistics (lengths
/// and speeds divided by stature; NaN replaced by 0 with a "defined" indicator), then per non-root
/// joint the mean, standard deviation and range of its body-frame position (origin at the pelvis,
/// axes left / up / forward of the frame's heading) over stature, then per joint the mean speed
/// over stature (1/s). Invariant to translating the whole body and rotating it about +Y.
/// Preconditions as window_statistics().
std::vector<float> window_features(const JointTrack& track, int begin, int end);

/// A capture file read and retargeted onto the 15-joint model: sim::read_capture (`.bvh`, or
/// `.amc` with its subject's `.asf` beside it) and retarget with sim::auto_bvh_map (the built-in
/// map that fits the hierarchy, else one inferred from it). The one place that loads captures.
Result<sim::Clip> load_real_clip(const std::filesystem::path& path);

/// Time spans of the action inside capture files, keyed "<action>/<file name>".
struct RealismSpans {
  std::map<std::string, std::vector<std::pair<double, double>>> spans;  ///< [begin_s, end_s]
};
/// Parses `{"format": "actionfarm.realism_spans", "version": 1, "spans": {"walk/05_01.bvh":
/// [[0.5, 2.0], …], …}}`: every key consumed, 0 ≤ begin < end finite, at most
/// kRealismMaxSpansPerFile per file. Errors name `source` and the field.
Result<RealismSpans> parse_realism_spans(std::string_view text, std::string_view source);
/// Reads and parses a spans file.
Result<RealismSpans> load_realism_spans(const std::filesystem::path& path);

/// Options of run_realism() (the CLI's flags).
struct RealismOptions {
  std::filesystem::path real_dir;     ///< DIR/<action>/<capture files>
  std::filesystem::path spans_file;   ///< empty: whole files
  std::filesystem::path dataset_dir;  ///< empty: simulate the vocabulary
  /// The vocabulary simulated (and whose action names are the labels); nullptr: the built-in one.
  /// Not owned; must outlive run_realism().
  const sim::Database* database = nullptr;
  int clips_per_action = 40;  ///< simulated clips per action, 1..kRealismMaxClipsPerAction
  std::uint64_t seed = 1;     ///< seeds of the simulated clips and of the forest
  double window_s = 1.2;      ///< window length, kRealismMinWindowS..kRealismMaxWindowS
  std::filesystem::path out_dir = "actionfarm-realism";
  bool plots = true;  ///< write the PNGs (tests may skip them)
  /// Also write windows.csv: every window's classifier features, synthetic and real
  /// (pipeline/README.md, "realism"), to train or inspect other models on the same windows.
  bool features = false;
};

/// One statistic of one action: medians, the real p10–p90 and whether ours is outside.
struct StatComparison {
  std::string action;
  std::string stat;
  int ours_n = 0, real_n = 0;  ///< windows where the statistic is defined
  double ours_median = 0, ours_p10 = 0, ours_p90 = 0;
  double real_median = 0, real_p10 = 0, real_p90 = 0;
  bool flagged = false;  ///< both defined and ours_median outside [real_p10, real_p90]
};

/// What run_realism() found (everything also in realism.json).
struct RealismReport {
  std::vector<std::string> classes;  ///< actions with real windows (the classifier's classes)
  std::map<std::string, int> ours_windows, real_windows;     ///< per action
  std::vector<std::pair<std::string, std::string>> skipped;  ///< file, reason
  std::vector<StatComparison> comparisons;
  double accuracy = 0.0;
  double macro_recall = 0.0;                ///< mean recall over `classes`
  std::map<std::string, double> recall;     ///< per class
  std::vector<std::vector<int>> confusion;  ///< [true class][predicted class], `classes` order
  /// The features the forest leans on most (its variable importance, OpenCV's out-of-bag
  /// permutation measure), most important first: at most kRealismTopFeatures.
  std::vector<std::pair<std::string, double>> top_features;
  std::vector<std::string> written;  ///< files written into out_dir
};

/// Runs the whole report: reads and windows both sides, compares statistics, trains and tests the
/// classifier, writes realism.json, realism.md and the PNGs into out_dir (staged in a hidden
/// folder and moved in when everything is written, realism.json last). Errors (exit 2 in the
/// CLI): missing or empty directories, an unreadable capture, a malformed spans file, options out
/// of range, no real windows, an unwritable out_dir.
Result<RealismReport> run_realism(const RealismOptions& options);

}  // namespace farm::pipeline
