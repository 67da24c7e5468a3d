#pragma once
/// \file
/// The farm: a corpus spec in, a labelled video dataset out (pipeline/README.md documents DIR),
/// resumable (finished clips are kept when their checksums verify) and shardable (clip index ≡ i
/// mod N), plus `merge` and `verify`.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <farm/base/result.h>

namespace farm::pipeline {

struct FarmArgs {
  std::string spec;  ///< corpus spec file; empty: the embedded default
  std::string out_dir = "actionfarm-out";
  int threads = 0;                       ///< 0: all cores
  int shard_index = 0, shard_count = 1;  ///< --shard i/N
  std::optional<int> only_clip;          ///< render just this clip index (replay)
  bool quiet = false;
  bool log_json = false;  ///< one JSON object per line instead of text
  /// Refuse to start when the clips left are estimated to need more than the free space.
  bool check_space = true;
};

/// What a farm run did.
struct FarmSummary {
  int planned = 0;  ///< clips of this shard
  int skipped = 0;  ///< already finished and verified
  int rendered = 0;
  int failed = 0;          ///< clips that failed (QA or I/O); listed on stderr
  bool disk_full = false;  ///< stopped at ENOSPC (finished clips kept; the CLI exits 2)
  std::int64_t frames = 0;
};

/// Runs the farm. Bad input (spec, paths, a DIR holding another spec's dataset) is an Error;
/// per-clip failures are counted in the summary (the caller exits 1).
Result<FarmSummary> run_farm(const FarmArgs& args);

/// Merges shard outputs (`inputs`, each a DIR written by `farm --shard`) into `out` (which may be
/// one of them): clips copied, one manifest, the COCO files. Errors when the inputs hold
/// different specs or when a clip of the plan is missing (all missing ids listed).
Status merge_datasets(const std::vector<std::string>& inputs, const std::string& out);

/// Verification of a finished DIR: checksums, labels (format, frame counts = video frames),
/// 2D labels reprojecting from 3D + camera (< 0.01 px), left/right consistency, non-blank frames.
/// Returns the problems found (empty = all good); an Error when DIR is not a dataset.
Result<std::vector<std::string>> verify_dataset(const std::string& dir);

}  // namespace farm::pipeline
