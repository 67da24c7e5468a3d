#pragma once
// The dataset folder's files, shared by the farm (farm.cpp) and the cluster commands
// (cluster.cpp): dataset.json, provenance.json and the manifests (pipeline/README.md).
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include <farm/base/result.h>
#include <farm/pipeline/corpus.h>

namespace farm::pipeline::detail {

std::string sha256_file(const std::filesystem::path& p);
Result<nlohmann::json> read_json(const std::filesystem::path& p);
/// Atomic (temporary file, fsync, rename).
Status write_json(const std::filesystem::path& p, const nlohmann::json& j);
/// `manifest.jsonl` for one shard, else `manifest.shard-<i>-of-<n>.jsonl`.
std::string manifest_name(int i, int n);
/// Entries by clip index (a missing file: none; unreadable lines are skipped).
std::map<int, nlohmann::json> read_manifest(const std::filesystem::path& p);
Status write_manifest(const std::filesystem::path& p, const std::map<int, nlohmann::json>& entries);
/// The entry's files exist and hash as recorded.
bool entry_verifies(const std::filesystem::path& dir, const nlohmann::json& e);
/// The spec at `path` (empty: the embedded default), parsed and validated.
Result<CorpusSpec> load_spec(const std::string& path);
/// Creates DIR and DIR/clips, writes dataset.json (or checks that the one there is this spec's:
/// an Error naming both hashes when not) and provenance.json.
Status open_dataset(const CorpusSpec& spec, const std::vector<ClipPlan>& plan,
                    const std::filesystem::path& dir);
/// The entries of every manifest*.jsonl in DIR, `first` winning, then the others in name order.
std::map<int, nlohmann::json> all_manifest_entries(const std::filesystem::path& dir,
                                                   const std::filesystem::path& first);

}  // namespace farm::pipeline::detail
