// libFuzzer target: corpus spec JSON → parse_corpus_spec → plan_clips; camera spec JSON →
// parse_camera_spec; BVH name map JSON → parse_bvh_map (the three JSON formats users write).
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>

#include <farm/pipeline/camera_spec.h>
#include <farm/pipeline/corpus.h>
#include <farm/sim/mocap.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto spec =
      farm::pipeline::parse_corpus_spec(text, "fuzz.json", std::filesystem::path("/nonexistent"));
  if (spec.ok() && spec->clips_per_action <= 1000) (void)farm::pipeline::plan_clips(*spec);
  (void)farm::pipeline::parse_camera_spec(text, "fuzz.json");
  (void)farm::sim::parse_bvh_map(text, "fuzz.json");
  return 0;
}
