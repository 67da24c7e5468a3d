#pragma once
/// \file
/// The corpus spec (pipeline/README.md documents every field; assets/specs/corpus.schema.json is
/// its JSON Schema) and the clip plan it expands into. A clip's every random draw is addressed by
/// (corpus seed, clip index, stream), so any clip can be regenerated alone.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <farm/base/result.h>
#include <farm/camera/sampling.h>
#include <farm/pipeline/camera_spec.h>

namespace farm::pipeline {

struct CorpusSpec {
  std::string name = "corpus";
  std::uint64_t seed = 0;
  std::vector<std::string> actions;                 ///< resolved ("all" expanded, in order)
  std::vector<std::vector<std::string>> sequences;  ///< each a clip "a+b+…"
  int clips_per_action = 1;
  double fps = 30.0;
  std::optional<double> duration_s;  ///< overrides the authored durations
  int max_frames = 0;                ///< 0: the whole action
  std::string database;              ///< action database (resolved path); empty: built in
  double mutation_strength = 1.0;
  bool first_clip_authored = true;
  camera::Distribution height_m = camera::Distribution::fixed(1.75);
  camera::Distribution girth = camera::Distribution::fixed(1.0);
  camera::Distribution shoulder_width = camera::Distribution::fixed(1.0);
  camera::Distribution arm_length = camera::Distribution::fixed(1.0);
  camera::Distribution leg_length = camera::Distribution::fixed(1.0);
  bool random_colors = false;
  CameraSpec camera;  ///< sampler and path (count, sweeps and seed unused)
  camera::Distribution sun_elevation_deg = camera::Distribution::fixed(50);
  camera::Distribution sun_azimuth_deg = camera::Distribution::fixed(30);
  camera::Distribution sun_irradiance = camera::Distribution::fixed(2.0);
  camera::Distribution sun_angle_deg = camera::Distribution::fixed(2.0);
  camera::Distribution turbidity = camera::Distribution::fixed(3.0);
  camera::Distribution sky_intensity = camera::Distribution::fixed(0.5);
  std::vector<std::string> env_maps;  ///< resolved paths; non-empty: one per clip replaces the sky
  camera::Distribution env_strength = camera::Distribution::fixed(1.0);
  bool ground = true;
  std::vector<std::string> ground_textures;  ///< resolved paths, one chosen per clip
  double ground_tile_m = 2.0;
  std::string backgrounds;  ///< resolved folder; empty: the sky
  camera::Distribution props = camera::Distribution::fixed(0);
  int width = 320, height = 240, spp = 16, bounces = 1;
  bool motion_blur = false;
  double shutter = 0.5;
  std::string tonemap = "filmic";
  double exposure_ev = 0.0;
  bool video = true, exr = false, png = false;
  bool lossless_video = false;     ///< clips/<id>/video.avi, FFV1 (exact 8-bit RGB)
  bool overlay_video = false;      ///< clips/<id>/overlay.mp4, the 2D skeleton drawn over the video
  std::string split_by = "ratio";  ///< ratio | camera_azimuth | body_height
  double ratio_train = 0.8, ratio_val = 0.1, ratio_test = 0.1;
  std::optional<std::pair<double, double>> holdout_range;
  std::string holdout_split = "test";
  std::string canonical;  ///< the spec as validated, re-serialised (sorted keys)
  std::string hash;       ///< SHA-256 of `canonical`, hex
};

/// The built-in default spec (assets/specs/default.json) and the JSON Schema.
std::string_view default_spec_text();
std::string_view corpus_schema_text();

/// Parses and validates a spec: JSON, then the JSON Schema (every violation listed with its
/// JSON pointer, "spec.json: /render/spp: …"), then the semantics (known actions, distributions
/// inside the ranges the libraries accept, split ratios summing to 1, files that exist). Paths
/// resolve relative to `base_dir`.
Result<CorpusSpec> parse_corpus_spec(std::string_view text, std::string_view source,
                                     const std::filesystem::path& base_dir);

/// One clip of the plan.
struct ClipPlan {
  int index = 0;
  std::string id;                  ///< "<action>_<index>" (6 digits), e.g. "walk_000003"
  std::string action;              ///< the action, or "a+b" for a sequence
  std::vector<std::string> parts;  ///< the actions composing it
  bool mutated = false;
  std::uint64_t seed = 0;  ///< hash_mix(corpus seed, index)
};
/// Every clip of the corpus, index order: for each action clips_per_action clips, then each
/// sequence clips_per_action clips.
std::vector<ClipPlan> plan_clips(const CorpusSpec& spec);

/// SHA-256 of bytes, lower-case hex.
std::string sha256_hex(std::string_view bytes);

}  // namespace farm::pipeline
