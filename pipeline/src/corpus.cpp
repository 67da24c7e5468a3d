#include <farm/pipeline/corpus.h>

#include <openssl/evp.h>

#include <cmath>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validation_results.hpp>
#include <valijson/validator.hpp>

#include <farm/base/json.h>
#include <farm/base/rng.h>
#include <farm/sim/database.h>

namespace farm::pipeline {
namespace detail {
extern const std::string_view kDefaultSpec;
extern const std::string_view kCorpusSchema;
}  // namespace detail

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using camera::Distribution;

// "/render/spp" from valijson's context ["<root>", "[render]", "[spp]"].
std::string pointer(const std::vector<std::string>& context) {
  std::string p;
  for (std::size_t i = 1; i < context.size(); ++i) {
    std::string c = context[i];
    if (c.size() >= 2 && c.front() == '[' && c.back() == ']') c = c.substr(1, c.size() - 2);
    if (c.size() >= 2 && c.front() == '"' && c.back() == '"') c = c.substr(1, c.size() - 2);
    p += '/';
    p += c;
  }
  return p.empty() ? "/" : p;
}

Result<Distribution> distribution(const json& v, const std::string& ctx) {
  return parse_distribution(v.dump(), ctx);
}

Status within(const Distribution& d, const std::string& ctx, double lo, double hi) {
  if (d.min_value() < lo || d.max_value() > hi)
    return fail(ctx, fmt::format("values reach [{}, {}], outside [{}, {}]", d.min_value(),
                                 d.max_value(), lo, hi));
  return Ok{};
}

Result<std::string> existing(const fs::path& base, const std::string& p, const std::string& ctx,
                             bool directory) {
  const fs::path full = fs::path(p).is_absolute() ? fs::path(p) : base / p;
  std::error_code ec;
  if (directory ? !fs::is_directory(full, ec) : !fs::is_regular_file(full, ec))
    return fail(ctx, fmt::format("'{}' is not an existing {}", full.string(),
                                 directory ? "folder" : "file"));
  return full.string();
}

}  // namespace

std::string_view default_spec_text() { return detail::kDefaultSpec; }
std::string_view corpus_schema_text() { return detail::kCorpusSchema; }

std::string sha256_hex(std::string_view bytes) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  EVP_Digest(bytes.data(), bytes.size(), md, &n, EVP_sha256(), nullptr);
  std::string out;
  for (unsigned int i = 0; i < n; ++i) out += fmt::format("{:02x}", md[i]);
  return out;
}

Result<CorpusSpec> parse_corpus_spec(std::string_view text, std::string_view source,
                                     const fs::path& base_dir) {
  const std::string src(source);
  Result<json> parsed = parse_json(text, src);
  if (!parsed.ok()) return parsed.error();
  const json& doc = *parsed;
  // The schema first: every violation, with its JSON pointer.
  {
    const json schema_doc = json::parse(corpus_schema_text());
    valijson::Schema schema;
    valijson::SchemaParser parser;
    valijson::adapters::NlohmannJsonAdapter schema_adapter(schema_doc);
    parser.populateSchema(schema_adapter, schema);
    valijson::Validator validator;
    valijson::ValidationResults results;
    valijson::adapters::NlohmannJsonAdapter doc_adapter(doc);
    if (!validator.validate(schema, doc_adapter, &results)) {
      std::string all;
      std::set<std::string> seen;
      valijson::ValidationResults::Error e;
      while (results.popError(e)) {
        std::string line = fmt::format("{}: {}", pointer(e.context), e.description);
        if (!seen.insert(line).second) continue;
        if (!all.empty()) all += "; ";
        all += line;
      }
      return fail(src, fmt::format("does not match the corpus schema: {}", all));
    }
  }
  CorpusSpec s;
  auto ctx = [&](std::string_view field) { return fmt::format("{}: {}", src, field); };
  s.name = doc.value("name", std::string("corpus"));
  s.seed = doc.at("seed").get<std::uint64_t>();
  // The vocabulary.
  sim::Database custom;
  const sim::Database* db = &sim::builtin_database();
  if (doc.contains("database")) {
    Result<std::string> p = existing(base_dir, doc["database"], ctx("/database"), false);
    if (!p.ok()) return p.error();
    Result<sim::Database> d = sim::load_database(*p);
    if (!d.ok()) return d.error();
    custom = std::move(d).value();
    db = &custom;
    s.database = *p;
  }
  const std::vector<std::string> known = db->action_names();
  auto check_action = [&](const std::string& a, const std::string& where) -> Status {
    if (db->find_action(a) == nullptr) {
      std::string list;
      for (const std::string& k : known) {
        if (!list.empty()) list += ", ";
        list += k;
      }
      return fail(ctx(where), fmt::format("unknown action '{}' (known: {})", a, list));
    }
    return Ok{};
  };
  const json actions = doc.value("actions", json("all"));
  if (actions.is_string()) {
    s.actions = known;
  } else {
    for (std::size_t i = 0; i < actions.size(); ++i) {
      s.actions.push_back(actions[i].get<std::string>());
      if (Status st = check_action(s.actions.back(), fmt::format("/actions/{}", i)); !st.ok())
        return st.error();
    }
  }
  if (doc.contains("sequences"))
    for (std::size_t i = 0; i < doc["sequences"].size(); ++i) {
      std::vector<std::string> seq;
      for (std::size_t j = 0; j < doc["sequences"][i].size(); ++j) {
        seq.push_back(doc["sequences"][i][j].get<std::string>());
        if (Status st = check_action(seq.back(), fmt::format("/sequences/{}/{}", i, j)); !st.ok())
          return st.error();
      }
      s.sequences.push_back(std::move(seq));
    }
  if (s.actions.empty() && s.sequences.empty())
    return fail(ctx("/actions"), "no actions and no sequences: the corpus would be empty");
  s.clips_per_action = doc.value("clips_per_action", 1);
  s.fps = doc.value("fps", 30.0);
  if (doc.contains("duration_s")) s.duration_s = doc["duration_s"].get<double>();
  s.max_frames = doc.value("max_frames", 0);
  if (doc.contains("mutation")) {
    s.mutation_strength = doc["mutation"].value("strength", 1.0);
    s.first_clip_authored = doc["mutation"].value("first_clip_authored", true);
  }
  // Distributions with the ranges their consumers accept.
  struct Field {
    const char* group;
    const char* key;
    Distribution* out;
    double lo, hi;
  };
  const Field fields[] = {
      {"body", "height_m", &s.height_m, 1.0, 2.3},
      {"body", "girth", &s.girth, 0.7, 1.6},
      {"body", "shoulder_width", &s.shoulder_width, 0.8, 1.25},
      {"body", "arm_length", &s.arm_length, 0.85, 1.15},
      {"body", "leg_length", &s.leg_length, 0.85, 1.15},
      {"lighting", "sun_elevation_deg", &s.sun_elevation_deg, -10, 90},
      {"lighting", "sun_azimuth_deg", &s.sun_azimuth_deg, -360, 720},
      {"lighting", "sun_irradiance", &s.sun_irradiance, 0, 1e6},
      {"lighting", "sun_angle_deg", &s.sun_angle_deg, 0.01, 30},
      {"lighting", "turbidity", &s.turbidity, 1.7, 10},
      {"lighting", "sky_intensity", &s.sky_intensity, 1e-6, 1e6},
      {"lighting", "env_strength", &s.env_strength, 0, 1e6},
      {"scene", "props", &s.props, 0, 64},
  };
  for (const Field& f : fields) {
    if (!doc.contains(f.group) || !doc[f.group].contains(f.key)) continue;
    const std::string where = fmt::format("/{}/{}", f.group, f.key);
    Result<Distribution> d = distribution(doc[f.group][f.key], ctx(where));
    if (!d.ok()) return d.error();
    if (Status st = within(*d, ctx(where), f.lo, f.hi); !st.ok()) return st.error();
    *f.out = *d;
  }
  if (doc.contains("body")) s.random_colors = doc["body"].value("random_colors", false);
  // The camera: the camera spec's sampler and path.
  {
    json cams = {{"format", "actionfarm.cameras"}, {"version", 1}};
    if (doc.contains("camera")) {
      if (doc["camera"].contains("sampler")) cams["sampler"] = doc["camera"]["sampler"];
      if (doc["camera"].contains("path")) cams["path"] = doc["camera"]["path"];
    }
    json& sampler = cams["sampler"];
    if (!sampler.is_object()) sampler = json::object();
    if (sampler.contains("width_px") || sampler.contains("height_px"))
      return fail(ctx("/camera/sampler"), "the image size is /render/width and /render/height");
    s.width = doc.contains("render") ? doc["render"].value("width", 320) : 320;
    s.height = doc.contains("render") ? doc["render"].value("height", 240) : 240;
    sampler["width_px"] = s.width;
    sampler["height_px"] = s.height;
    Result<CameraSpec> c = parse_camera_spec(cams.dump(), fmt::format("{}: /camera", src));
    if (!c.ok()) return c.error();
    s.camera = std::move(c).value();
  }
  if (doc.contains("lighting") && doc["lighting"].contains("env_maps"))
    for (std::size_t i = 0; i < doc["lighting"]["env_maps"].size(); ++i) {
      Result<std::string> p = existing(base_dir, doc["lighting"]["env_maps"][i],
                                       ctx(fmt::format("/lighting/env_maps/{}", i)), false);
      if (!p.ok()) return p.error();
      s.env_maps.push_back(*p);
    }
  if (doc.contains("scene")) {
    const json& sc = doc["scene"];
    s.ground = sc.value("ground", true);
    s.ground_tile_m = sc.value("ground_tile_m", 2.0);
    if (sc.contains("ground_textures"))
      for (std::size_t i = 0; i < sc["ground_textures"].size(); ++i) {
        Result<std::string> p = existing(base_dir, sc["ground_textures"][i],
                                         ctx(fmt::format("/scene/ground_textures/{}", i)), false);
        if (!p.ok()) return p.error();
        s.ground_textures.push_back(*p);
      }
    if (sc.contains("backgrounds")) {
      Result<std::string> p =
          existing(base_dir, sc["backgrounds"], ctx("/scene/backgrounds"), true);
      if (!p.ok()) return p.error();
      s.backgrounds = *p;
    }
  }
  if (doc.contains("render")) {
    const json& r = doc["render"];
    s.spp = r.value("spp", 16);
    s.bounces = r.value("bounces", 1);
    s.motion_blur = r.value("motion_blur", false);
    s.shutter = r.value("shutter", 0.5);
    s.tonemap = r.value("tonemap", std::string("filmic"));
    s.exposure_ev = r.value("exposure_ev", 0.0);
  }
  if (doc.contains("outputs")) {
    const json& o = doc["outputs"];
    s.video = o.value("video", true);
    s.exr = o.value("exr", false);
    s.png = o.value("png", false);
    s.lossless_video = o.value("lossless_video", false);
    s.overlay_video = o.value("overlay_video", false);
    if (!s.video && !s.exr && !s.png && !s.lossless_video)
      return fail(ctx("/outputs"),
                  "video, lossless_video, exr and png are all false: nothing would be written");
  }
  if (doc.contains("splits")) {
    const json& sp = doc["splits"];
    s.split_by = sp["by"].get<std::string>();
    if (sp.contains("ratios")) {
      s.ratio_train = sp["ratios"].value("train", 0.0);
      s.ratio_val = sp["ratios"].value("val", 0.0);
      s.ratio_test = sp["ratios"].value("test", 0.0);
      const double sum = s.ratio_train + s.ratio_val + s.ratio_test;
      if (std::abs(sum - 1.0) > 1e-9)
        return fail(ctx("/splits/ratios"), fmt::format("the ratios sum to {}, not 1", sum));
    }
    if (sp.contains("holdout")) {
      const json& h = sp["holdout"];
      s.holdout_range =
          std::pair<double, double>(h["range"][0].get<double>(), h["range"][1].get<double>());
      s.holdout_split = h["split"].get<std::string>();
      if (!(s.holdout_range->first < s.holdout_range->second))
        return fail(ctx("/splits/holdout/range"), "expected [lo, hi] with lo < hi");
    }
    if (s.split_by != "ratio" && !s.holdout_range)
      return fail(ctx("/splits/holdout"),
                  fmt::format("splitting by {} needs a holdout range", s.split_by));
  }
  s.canonical = doc.dump();  // nlohmann sorts object keys: a canonical form
  s.hash = sha256_hex(s.canonical);
  return s;
}

std::vector<ClipPlan> plan_clips(const CorpusSpec& spec) {
  std::vector<ClipPlan> out;
  auto add = [&](const std::string& name, const std::vector<std::string>& parts) {
    for (int k = 0; k < spec.clips_per_action; ++k) {
      ClipPlan c;
      c.index = static_cast<int>(out.size());
      c.action = name;
      c.parts = parts;
      c.id = fmt::format("{}_{:06d}", name, c.index);
      c.mutated = !(spec.first_clip_authored && k == 0) && spec.mutation_strength > 0;
      c.seed = hash_mix({spec.seed, static_cast<std::uint64_t>(c.index)});
      out.push_back(std::move(c));
    }
  };
  for (const std::string& a : spec.actions) add(a, {a});
  for (const std::vector<std::string>& seq : spec.sequences) {
    std::string name;
    for (const std::string& a : seq) {
      if (!name.empty()) name += "+";
      name += a;
    }
    add(name, seq);
  }
  return out;
}

}  // namespace farm::pipeline
