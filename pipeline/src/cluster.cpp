#include <farm/pipeline/cluster.h>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <set>
#include <string_view>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <farm/base/io.h>

#include "dataset.h"

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace detail;

// One word for /bin/sh: single-quoted, embedded quotes closed and escaped.
std::string sh_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'')
      out += "'\\''";
    else
      out += c;
  }
  return out + "'";
}

// The program `name` (a path, or a name looked up on PATH); empty when not found.
std::string find_program(const std::string& name) {
  if (name.find('/') != std::string::npos)
    return ::access(name.c_str(), X_OK) == 0 ? name : std::string();
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/bin:/bin";
  std::size_t start = 0;
  while (start <= dirs.size()) {
    std::size_t end = dirs.find(':', start);
    if (end == std::string::npos) end = dirs.size();
    const fs::path candidate = fs::path(dirs.substr(start, end - start)) / name;
    if (end > start && ::access(candidate.c_str(), X_OK) == 0) return candidate.string();
    start = end + 1;
  }
  return {};
}

// Runs argv (no shell), returns its standard output; an Error with its stderr tail when it fails.
Result<std::string> run_capture(const std::vector<std::string>& argv) {
  std::string cmd;
  for (const std::string& a : argv) {
    if (!cmd.empty()) cmd += ' ';
    cmd += sh_quote(a);
  }
  cmd += " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return fail(argv[0], "cannot start");
  std::string out;
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = ::pclose(p);
  if (st == -1 || !WIFEXITED(st) || WEXITSTATUS(st) != 0) {
    while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
    const std::size_t nl = out.rfind('\n');
    return fail(argv[0], fmt::format("'{}' failed (status {}): {}", cmd, WEXITSTATUS(st),
                                     nl == std::string::npos ? out : out.substr(nl + 1)));
  }
  return out;
}

// The job id from `sbatch --parsable` ("123" or "123;cluster").
Result<std::string> parse_job_id(const std::string& out, const std::string& sbatch) {
  std::string id = out.substr(0, out.find_first_of(";\n"));
  if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos)
    return fail(sbatch, fmt::format("unexpected output of --parsable: '{}'", out));
  return id;
}

// "0-3", or "1,3" for a subset; "%K" appended when the parallelism is limited.
std::string array_list(const std::vector<int>& tasks, int shards, int parallel) {
  std::string s;
  if (static_cast<int>(tasks.size()) == shards) {
    s = fmt::format("0-{}", shards - 1);
  } else {
    for (int t : tasks) {
      if (!s.empty()) s += ',';
      s += std::to_string(t);
    }
  }
  if (parallel > 0) s += fmt::format("%{}", parallel);
  return s;
}

bool all_digits(std::string_view s) {
  return !s.empty() && s.find_first_not_of("0123456789") == std::string_view::npos;
}

// True when valid(field, index) holds for every `sep`-separated field of s (index from 0).
template <class Valid>
bool every_field(std::string_view s, char sep, Valid valid) {
  for (int i = 0;; ++i) {
    const std::size_t end = s.find(sep);
    if (!valid(s.substr(0, end), i)) return false;
    if (end == std::string_view::npos) return true;
    s.remove_prefix(end + 1);
  }
}

// Slurm's time formats: "M", "M:S", "H:M:S", "D-H", "D-H:M", "D-H:M:S", UNLIMITED, INFINITE.
bool slurm_time(std::string_view s) {
  if (s == "UNLIMITED" || s == "INFINITE") return true;
  const std::size_t dash = s.find('-');
  if (dash != std::string_view::npos) {
    if (!all_digits(s.substr(0, dash))) return false;
    s.remove_prefix(dash + 1);
  }
  // Up to three groups; all but the first of one or two digits.
  return every_field(s, ':', [](std::string_view g, int i) {
    return i <= 2 && all_digits(g) && (i == 0 || g.size() <= 2);
  });
}

// A size: digits with an optional K, M, G or T.
bool slurm_size(std::string_view s) {
  if (!s.empty() && std::string_view("KMGT").find(s.back()) != std::string_view::npos)
    s.remove_suffix(1);
  return all_digits(s);
}

// A partition, account or QOS name, or a comma-separated list of them.
bool slurm_names(std::string_view s) {
  return every_field(s, ',', [](std::string_view n, int) {
    return !n.empty() && std::all_of(n.begin(), n.end(), [](char c) {
      return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '+' ||
             c == '-';
    });
  });
}

Status check_word(const char* flag, const std::string& v, bool (*valid)(std::string_view),
                  const char* what) {
  if (!v.empty() && !valid(v)) return fail(flag, fmt::format("'{}' is not {}", v, what));
  return Ok{};
}

std::string sbatch_header(const SlurmArgs& a, const std::string& job_name) {
  std::string h =
      fmt::format("#SBATCH --job-name={}\n#SBATCH --cpus-per-task={}\n", job_name, a.cpus_per_task);
  if (!a.partition.empty()) h += fmt::format("#SBATCH --partition={}\n", a.partition);
  if (!a.time.empty()) h += fmt::format("#SBATCH --time={}\n", a.time);
  if (!a.mem.empty()) h += fmt::format("#SBATCH --mem={}\n", a.mem);
  if (!a.account.empty()) h += fmt::format("#SBATCH --account={}\n", a.account);
  if (!a.qos.empty()) h += fmt::format("#SBATCH --qos={}\n", a.qos);
  return h;
}

Status write_script(const fs::path& p, const std::string& text) {
  if (Status s = write_file_atomic(p, text); !s.ok()) return s;
  if (::chmod(p.c_str(), 0755) != 0) return fail(p.string(), "cannot make executable");
  return Ok{};
}

}  // namespace

Result<SlurmJobs> slurm_command(const SlurmArgs& a) {
  if (a.out_dir.empty()) return fail("--out", "required");
  if (a.shards < 1) return fail("--shards", fmt::format("{} must be >= 1", a.shards));
  if (a.cpus_per_task < 1)
    return fail("--cpus-per-task", fmt::format("{} must be >= 1", a.cpus_per_task));
  if (a.array_parallel < 0)
    return fail("--max-running", fmt::format("{} must be >= 0", a.array_parallel));
  // Slurm's own formats, checked here so that a typo fails now rather than in the queue.
  if (Status s =
          check_word("--time", a.time, slurm_time, "a Slurm time (MM, HH:MM:SS, D-HH:MM:SS)");
      !s.ok())
    return s.error();
  if (Status s = check_word("--mem", a.mem, slurm_size, "a Slurm size (e.g. 4000, 4G)"); !s.ok())
    return s.error();
  for (auto [flag, v] : {std::pair{"--partition", &a.partition}, std::pair{"--account", &a.account},
                         std::pair{"--qos", &a.qos}})
    if (Status s = check_word(flag, *v, slurm_names, "a Slurm name"); !s.ok()) return s.error();

  Result<CorpusSpec> spec = load_spec(a.spec);
  if (!spec.ok()) return spec.error();
  const std::vector<ClipPlan> plan = plan_clips(*spec);
  if (a.shards > static_cast<int>(plan.size()))
    return fail("--shards",
                fmt::format("{} is more than the spec's {} clips (tasks would have nothing to do)",
                            a.shards, plan.size()));
  std::string binary = a.actionfarm;
  if (binary.empty()) {
    std::error_code ec;
    binary = fs::read_symlink("/proc/self/exe", ec).string();
    if (ec) return fail("--actionfarm", "cannot find this program's path; give --actionfarm");
  } else if (::access(binary.c_str(), X_OK) != 0) {
    return fail("--actionfarm", fmt::format("'{}' is not an executable", binary));
  }
  std::string sbatch;
  if (a.submit) {
    sbatch = find_program(a.sbatch);
    if (sbatch.empty())
      return fail("--sbatch", fmt::format("'{}' not found (is Slurm's client installed and on "
                                          "PATH?); without --submit the scripts are only written",
                                          a.sbatch));
  }
  const fs::path dir = fs::absolute(a.out_dir).lexically_normal();
  if (Status s = open_dataset(*spec, plan, dir); !s.ok()) return s.error();
  const fs::path sdir = dir / "slurm";
  std::error_code ec;
  fs::create_directories(sdir / "logs", ec);
  if (ec) return fail("--out", fmt::format("cannot create '{}': {}", sdir.string(), ec.message()));

  SlurmJobs jobs;
  if (a.missing_only) {
    Result<DatasetStatus> st = dataset_status(dir.string(), a.shards, false);
    if (!st.ok()) return st.error();
    for (const ShardStatus& s : st->shards)
      if (s.done < s.planned) jobs.tasks.push_back(s.index);
  } else {
    for (int i = 0; i < a.shards; ++i) jobs.tasks.push_back(i);
  }

  const std::string spec_arg =
      a.spec.empty() ? std::string() : " --spec " + sh_quote(fs::absolute(a.spec).string());
  const std::string name = "af-" + (spec->name.empty() ? std::string("farm") : spec->name);
  const std::string farm_text = fmt::format(
      R"(#!/bin/bash
# actionfarm as a Slurm job array (written by `actionfarm slurm`): array task i renders the clips
# whose index is i mod {N} into the shared dataset folder. Every write is atomic and finished
# clips are kept, so a requeued, preempted or resubmitted task just resumes.
{header}#SBATCH --array=0-{last}
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output={logs}/farm-%A_%a.log
set -euo pipefail
exec {bin} farm{spec} --out {out} --shard "${{SLURM_ARRAY_TASK_ID}}/{N}" \
  --threads "${{SLURM_CPUS_PER_TASK:-{cpus}}}"
)",
      fmt::arg("N", a.shards), fmt::arg("header", sbatch_header(a, name)),
      fmt::arg("last", a.shards - 1), fmt::arg("logs", (sdir / "logs").string()),
      fmt::arg("bin", sh_quote(binary)), fmt::arg("spec", spec_arg),
      fmt::arg("out", sh_quote(dir.string())), fmt::arg("cpus", a.cpus_per_task));
  const std::string merge_text = fmt::format(
      R"(#!/bin/bash
# The merge job of `actionfarm slurm` (submitted with --dependency=afterok on the array): one
# manifest.jsonl and the COCO files from the shards' manifests, then the full verification.
# `merge` refuses (exit 1, listing the clips) when a clip of the plan is missing.
{header}#SBATCH --output={logs}/merge-%j.log
set -euo pipefail
{bin} merge {out} --out {out}
exec {bin} verify {out}
)",
      fmt::arg("header", sbatch_header(a, name + "-merge")),
      fmt::arg("logs", (sdir / "logs").string()), fmt::arg("bin", sh_quote(binary)),
      fmt::arg("out", sh_quote(dir.string())));
  jobs.farm_script = (sdir / "farm.sbatch").string();
  jobs.merge_script = (sdir / "merge.sbatch").string();
  if (Status s = write_script(jobs.farm_script, farm_text); !s.ok()) return s.error();
  if (Status s = write_script(jobs.merge_script, merge_text); !s.ok()) return s.error();

  std::vector<std::string> array_cmd = {
      sbatch.empty() ? a.sbatch : sbatch, "--parsable",
      "--array=" + array_list(jobs.tasks, a.shards, a.array_parallel), jobs.farm_script};
  std::vector<std::string> merge_cmd = {sbatch.empty() ? a.sbatch : sbatch, "--parsable",
                                        "--dependency=afterok:<array job>",
                                        "--kill-on-invalid-dep=yes", jobs.merge_script};
  if (jobs.tasks.empty()) merge_cmd.erase(merge_cmd.begin() + 2, merge_cmd.begin() + 4);
  auto line = [](const std::vector<std::string>& v) {
    std::string s;
    for (const std::string& w : v) {
      if (!s.empty()) s += ' ';
      s += w;
    }
    return s;
  };
  // The job record: what was submitted when, so `status` and the next `--missing` know N.
  Result<json> rec =
      fs::exists(sdir / "jobs.json") ? read_json(sdir / "jobs.json") : Result<json>(json::object());
  if (!rec.ok()) return rec.error();
  json record = *rec;
  record["format"] = "actionfarm.slurm_jobs";
  record["shards"] = a.shards;
  if (!record.contains("submissions")) record["submissions"] = json::array();
  if (a.submit) {
    if (!jobs.tasks.empty()) {
      Result<std::string> out = run_capture(array_cmd);
      if (!out.ok()) return out.error();
      Result<std::string> id = parse_job_id(*out, sbatch);
      if (!id.ok()) return id.error();
      jobs.array_job = *id;
      merge_cmd[2] = "--dependency=afterok:" + jobs.array_job;
    }
    Result<std::string> out = run_capture(merge_cmd);
    if (!out.ok()) return out.error();
    Result<std::string> id = parse_job_id(*out, sbatch);
    if (!id.ok()) return id.error();
    jobs.merge_job = *id;
    record["submissions"].push_back(
        {{"array_job", jobs.array_job}, {"merge_job", jobs.merge_job}, {"tasks", jobs.tasks}});
  }
  if (Status s = write_json(sdir / "jobs.json", record); !s.ok()) return s.error();
  jobs.sbatch_array = jobs.tasks.empty() ? std::string() : line(array_cmd);
  jobs.sbatch_merge = line(merge_cmd);
  return jobs;
}

Result<DatasetStatus> dataset_status(const std::string& dir_s, int shard_count, bool verify) {
  const fs::path dir = dir_s;
  if (shard_count < 0) return fail("--shards", fmt::format("{} must be >= 1", shard_count));
  Result<json> dataset = read_json(dir / "dataset.json");
  if (!dataset.ok()) return dataset.error();
  if ((*dataset).value("format", std::string()) != "actionfarm.dataset" ||
      !(*dataset)["clips"].is_array())
    return fail(dir_s, "not an actionfarm dataset (dataset.json format)");
  DatasetStatus st;
  st.name = (*dataset).value("name", std::string());
  st.spec_hash = (*dataset).value("spec_hash", std::string());
  std::vector<std::string> ids;
  for (const json& id : (*dataset)["clips"]) ids.push_back(id.get<std::string>());
  st.total = static_cast<int>(ids.size());

  // N: asked, else what `slurm` recorded, else the largest in the manifests' names, else 1.
  std::error_code ec;
  if (shard_count == 0 && fs::exists(dir / "slurm" / "jobs.json")) {
    Result<json> rec = read_json(dir / "slurm" / "jobs.json");
    if (rec.ok()) shard_count = (*rec).value("shards", 0);
  }
  if (shard_count == 0) {
    for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
      const std::string name = e.path().filename().string();
      int i = 0, n = 0;
      char tail = 0;
      if (std::sscanf(name.c_str(), "manifest.shard-%d-of-%d.jsonl%c", &i, &n, &tail) == 2 &&
          name == manifest_name(i, n))
        shard_count = std::max(shard_count, n);
    }
  }
  st.shard_count = std::max(1, shard_count);

  const std::map<int, json> entries = all_manifest_entries(dir, dir / "manifest.jsonl");
  const std::map<int, json> merged = read_manifest(dir / "manifest.jsonl");
  st.merged = true;
  for (int i = 0; i < st.shard_count; ++i) st.shards.push_back({i, 0, 0, {}});
  for (int i = 0; i < st.total; ++i) {
    ShardStatus& sh = st.shards[static_cast<std::size_t>(i % st.shard_count)];
    ++sh.planned;
    bool done = false;
    auto it = entries.find(i);
    if (it != entries.end() && it->second.value("id", std::string()) == ids[i] &&
        it->second.contains("files") && it->second["files"].is_object()) {
      done = true;
      for (auto f = it->second["files"].begin(); f != it->second["files"].end(); ++f)
        if (!fs::exists(dir / f.key(), ec)) done = false;
      if (done && verify && !entry_verifies(dir, it->second)) {
        done = false;
        st.failed.push_back(ids[i]);
      }
    }
    if (!merged.count(i)) st.merged = false;
    if (done) {
      ++sh.done;
      ++st.done;
    } else {
      sh.missing.push_back(ids[i]);
      st.missing.push_back(ids[i]);
    }
  }
  st.merged = st.merged && st.done == st.total;
  // Clips being written now (or left by a killed task): clips/.<id>.tmp-<host>-<pid>.
  std::vector<std::string> tmp;
  for (const fs::directory_entry& e : fs::directory_iterator(dir / "clips", ec)) {
    const std::string name = e.path().filename().string();
    const std::size_t at = name.find(".tmp-");
    if (name.rfind('.', 0) != 0 || at == std::string::npos) continue;
    const std::string who = name.substr(at + 5);
    const std::size_t dash = who.rfind('-');
    tmp.push_back(dash == std::string::npos
                      ? fmt::format("{} ({})", name.substr(1, at - 1), who)
                      : fmt::format("{} (host {}, pid {})", name.substr(1, at - 1),
                                    who.substr(0, dash), who.substr(dash + 1)));
  }
  std::sort(tmp.begin(), tmp.end());
  st.in_progress = tmp;
  return st;
}

}  // namespace farm::pipeline
