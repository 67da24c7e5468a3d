// libFuzzer target: BVH text → parse_bvh_motion → rest positions, the first and last frames'
// poses, a retarget with the built-in CMU map and with auto_bvh_map's (built-in or inferred from
// the hierarchy); then parse_bvh (the reader of our own exports).
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include <farm/sim/bvh.h>
#include <farm/sim/mocap.h>

#include "motion_checks.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto m = farm::sim::parse_bvh_motion(text, "fuzz.bvh");
  if (m.ok()) {
    farm::fuzz::pose_ends(*m);
    if (m->frames <= 256) (void)farm::sim::retarget(*m, *farm::sim::builtin_bvh_map("cmu"), "fuzz");
    auto map = farm::sim::auto_bvh_map(*m);  // a built-in map, else one inferred
    if (map.ok() && m->frames <= 256) (void)farm::sim::retarget(*m, *map, "fuzz");
  }
  (void)farm::sim::parse_bvh(text, "fuzz.bvh");
  return 0;
}
