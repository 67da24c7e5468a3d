#pragma once
// For targets whose API reads a path: the input written to one file per process, rewritten for
// every input, under $TMPDIR (default /tmp).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace farm::fuzz {

inline const std::filesystem::path& write_input(const std::uint8_t* data, std::size_t size,
                                                const char* extension) {
  static const std::filesystem::path path = [extension] {
    const char* tmp = std::getenv("TMPDIR");
    return std::filesystem::path(tmp != nullptr ? tmp : "/tmp") /
           ("fuzz_input." + std::to_string(::getpid()) + extension);
  }();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  return path;
}

}  // namespace farm::fuzz
