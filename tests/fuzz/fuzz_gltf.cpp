// libFuzzer target: a .glb or .gltf file → load_gltf (strict, then renormalising weights) →
// SkinnedMesh::validate → guess_map onto the simulator's skeleton. tinygltf parses the container;
// everything after it (accessor ranges, skins, joints, weights, materials, textures) is ours.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include <farm/pipeline/bridge.h>
#include <farm/skin/gltf.h>
#include <farm/skin/retarget.h>

#include "input_file.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const farm::skin::Skeleton skeleton = farm::pipeline::sim_skeleton();
  const std::filesystem::path& path = farm::fuzz::write_input(data, size, ".glb");
  for (const bool normalize : {false, true}) {
    std::vector<std::string> warnings;
    farm::skin::GltfLoadOptions options;
    options.normalize_weights = normalize;
    auto mesh = farm::skin::load_gltf(path, &warnings, options);
    if (!mesh.ok()) continue;
    if (!mesh->validate("fuzz.glb").ok()) std::abort();  // load_gltf promises a valid mesh
    (void)farm::skin::guess_map(*mesh, skeleton);
  }
  return 0;
}
