#pragma once
/// \file
/// The farm on a cluster: `actionfarm slurm` writes (and submits) a Slurm job array of
/// `actionfarm farm --shard i/N` tasks plus a dependent merge + verify job; `actionfarm status`
/// reports what a dataset folder holds, shard by shard. pipeline/README.md ("Running on a
/// cluster") documents both; the shard contract itself is just an index and a count.
#include <string>
#include <vector>

#include <farm/base/result.h>

namespace farm::pipeline {

struct SlurmArgs {
  std::string spec;     ///< corpus spec file; empty: the embedded default
  std::string out_dir;  ///< the dataset folder (shared storage on a real cluster)
  int shards = 0;       ///< N: array tasks 0..N-1
  std::string partition, time, mem, account, qos;  ///< passed to sbatch when set
  int cpus_per_task = 2;
  int array_parallel = 0;     ///< at most this many tasks at once (`--array=…%K`); 0: no limit
  bool submit = false;        ///< call sbatch (else only write the scripts)
  bool missing_only = false;  ///< submit only the tasks whose shard has missing clips
  std::string sbatch = "sbatch";  ///< the sbatch program (name on PATH or a path)
  std::string actionfarm;         ///< the binary the tasks run; empty: this one
};

/// What `slurm` wrote and submitted.
struct SlurmJobs {
  std::string farm_script, merge_script;   ///< absolute paths
  std::vector<int> tasks;                  ///< array task ids submitted (or to submit)
  std::string array_job, merge_job;        ///< Slurm job ids (empty without --submit)
  std::string sbatch_array, sbatch_merge;  ///< the sbatch command lines
};

/// Validates the arguments and the spec, prepares DIR (dataset.json: a DIR holding another
/// spec's dataset is refused), writes DIR/slurm/farm.sbatch and DIR/slurm/merge.sbatch and,
/// with `submit`, submits both (the merge with --dependency=afterok on the array). Bad input is
/// an Error (the CLI exits 2).
Result<SlurmJobs> slurm_command(const SlurmArgs& args);

/// One shard's share of the plan.
struct ShardStatus {
  int index = 0;
  int planned = 0, done = 0;
  std::vector<std::string> missing;  ///< clip ids
};

/// What a dataset folder holds.
struct DatasetStatus {
  std::string name, spec_hash;
  int total = 0, done = 0;
  int shard_count = 1;                   ///< from --shards, DIR/slurm/job.json or the manifests
  std::vector<ShardStatus> shards;       ///< shard_count entries
  std::vector<std::string> missing;      ///< every missing clip id, in plan order
  std::vector<std::string> in_progress;  ///< "<clip id> (host, pid)" of temporary clip folders
  bool merged = false;              ///< manifest.jsonl lists every clip and the COCO files exist
  std::vector<std::string> failed;  ///< checksum mismatches (only with `verify`)
};

/// Reads DIR's dataset.json and manifests. `shard_count` 0: inferred. With `verify`, each finished
/// clip's files are hashed (slow on big datasets); else they must just exist.
Result<DatasetStatus> dataset_status(const std::string& dir, int shard_count, bool verify);

}  // namespace farm::pipeline
