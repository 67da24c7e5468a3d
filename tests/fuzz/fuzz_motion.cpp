// libFuzzer target: a motion JSON (`--motion FILE` of render, pose, cameras) → read_motion_json →
// the BVH export of the clip, read back by parse_bvh.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include <farm/sim/bvh.h>
#include <farm/sim/clip.h>

#include "input_file.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  auto clip = farm::sim::read_motion_json(farm::fuzz::write_input(data, size, ".json"));
  if (!clip.ok()) return 0;
  // What read_motion_json accepts, the rest of the program must handle: our own export of it
  // parses back.
  if (!farm::sim::parse_bvh(farm::sim::bvh_text(*clip), "fuzz.bvh").ok()) std::abort();
  return 0;
}
