#pragma once
// What every actionfarm subcommand shares: exit codes (0 ok, 1 some work failed, 2 bad input),
// the one-line error report, and the check that an output path can be written before any work.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>

#include <fmt/format.h>

#include <farm/base/result.h>

namespace farm::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitBadInput = 2;

// Prints "actionfarm: error: <context>: <message>" and returns kExitBadInput.
inline int report(const Error& e) {
  std::fprintf(stderr, "actionfarm: error: %s\n", e.what().c_str());
  return kExitBadInput;
}

// An output path must have an existing, writable parent directory; checked before any work so
// that a bad path leaves nothing behind.
inline Status check_writable(const std::string& flag, const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty()) return Ok{};
  fs::path parent = fs::path(path).parent_path();
  if (parent.empty()) parent = ".";
  std::error_code ec;
  if (!fs::is_directory(parent, ec))
    return fail(flag, fmt::format("directory '{}' of '{}' does not exist", parent.string(), path));
  if (::access(parent.c_str(), W_OK) != 0)
    return fail(flag, fmt::format("directory '{}' of '{}' is not writable", parent.string(), path));
  return Ok{};
}

}  // namespace farm::cli
