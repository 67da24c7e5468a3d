// libFuzzer target: BVH text → parse_bvh_motion → rest positions, the first and last frames'
// poses and a retarget with the built-in CMU map; then parse_bvh (the reader of our own exports).
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <vector>

#include <farm/sim/bvh.h>
#include <farm/sim/mocap.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto m = farm::sim::parse_bvh_motion(text, "fuzz.bvh");
  if (m.ok()) {
    (void)farm::sim::bvh_rest_positions(*m);
    std::vector<farm::Mat3> r(m->joints.size());
    std::vector<farm::Vec3> p(m->joints.size());
    if (m->frames > 0) {
      farm::sim::bvh_pose(*m, 0, r, p);
      farm::sim::bvh_pose(*m, m->frames - 1, r, p);
    }
    if (m->frames <= 256) (void)farm::sim::retarget(*m, *farm::sim::builtin_bvh_map("cmu"), "fuzz");
  }
  (void)farm::sim::parse_bvh(text, "fuzz.bvh");
  return 0;
}
