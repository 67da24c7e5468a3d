// libFuzzer target: an ASF skeleton and an AMC motion in one input, split at the first NUL byte
// (no NUL: the whole input is the ASF and the AMC is empty) → parse_asf_amc → rest positions,
// the first and last frames' poses, auto_bvh_map (a built-in map or one inferred from the
// hierarchy) and, when a map is found, a retarget (≤ 256 frames).
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include <farm/sim/mocap.h>

#include "motion_checks.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  const std::size_t nul = all.find('\0');
  const std::string_view asf = all.substr(0, nul);
  const std::string_view amc =
      nul == std::string_view::npos ? std::string_view{} : all.substr(nul + 1);
  auto m = farm::sim::parse_asf_amc(asf, "fuzz.asf", amc, "fuzz.amc");
  if (!m.ok()) return 0;
  farm::fuzz::pose_ends(*m);
  auto map = farm::sim::auto_bvh_map(*m);
  if (map.ok() && m->frames <= 256) (void)farm::sim::retarget(*m, *map, "fuzz");
  return 0;
}
