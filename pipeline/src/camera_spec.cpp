#include <farm/pipeline/camera_spec.h>

#include <cmath>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <farm/base/json.h>

namespace farm::pipeline {
namespace {

using camera::Distribution;
using nlohmann::json;

// Reads one JSON object strictly: finish() reports any key nobody took.
class Keys {
 public:
  Keys(const json& j, std::string ctx, std::string_view sep = ".")
      : j_(j), ctx_(std::move(ctx)), sep_(sep) {}
  std::string at(std::string_view k) const { return fmt::format("{}{}{}", ctx_, sep_, k); }
  const json* take(std::string_view k) {
    auto it = j_.find(std::string(k));
    if (it == j_.end()) return nullptr;
    taken_.insert(std::string(k));
    return &*it;
  }
  std::optional<Error> finish() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!taken_.count(it.key())) return fail(at(it.key()), "unknown key");
    return std::nullopt;
  }

 private:
  const json& j_;
  std::string ctx_;
  std::string_view sep_;
  std::set<std::string> taken_;
};

std::optional<Error> number(const json& v, const std::string& ctx, double& out) {
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    return fail(ctx, fmt::format("expected a finite number, got {}", v.dump()));
  out = v.get<double>();
  return std::nullopt;
}

std::optional<Error> integer(const json& v, const std::string& ctx, int& out) {
  if (!v.is_number_integer())
    return fail(ctx, fmt::format("expected an integer, got {}", v.dump()));
  out = v.get<int>();
  return std::nullopt;
}

std::optional<Error> pair(const json& v, const std::string& ctx, double& a, double& b) {
  if (!v.is_array() || v.size() != 2)
    return fail(ctx, fmt::format("expected [a, b], got {}", v.dump()));
  if (auto e = number(v[0], ctx + "[0]", a)) return e;
  return number(v[1], ctx + "[1]", b);
}

// A distribution: a number, {"uniform": [lo, hi]}, {"normal": [mean, sd], "clamp": [lo, hi]}
// or {"choice": [v, …]}.
std::optional<Error> distribution(const json& v, const std::string& ctx, Distribution& out) {
  if (v.is_number()) {
    double x = 0;
    if (auto e = number(v, ctx, x)) return e;
    out = Distribution::fixed(x);
  } else if (v.is_object()) {
    Keys k(v, ctx);
    if (const json* u = k.take("uniform")) {
      double lo = 0, hi = 0;
      if (auto e = pair(*u, ctx + ".uniform", lo, hi)) return e;
      out = Distribution::uniform(lo, hi);
    } else if (const json* n = k.take("normal")) {
      double mean = 0, sd = 0;
      if (n->is_array() && n->size() == 4) {
        // [mean, sd, lo, hi]: clamped to [lo, hi].
        double lo = 0, hi = 0;
        if (auto e = number((*n)[0], ctx + ".normal[0]", mean)) return e;
        if (auto e = number((*n)[1], ctx + ".normal[1]", sd)) return e;
        if (auto e = number((*n)[2], ctx + ".normal[2]", lo)) return e;
        if (auto e = number((*n)[3], ctx + ".normal[3]", hi)) return e;
        out = Distribution::normal(mean, sd, lo, hi);
      } else {
        if (auto e = pair(*n, ctx + ".normal", mean, sd)) return e;
        out = Distribution::normal(mean, sd);
      }
      if (const json* c = k.take("clamp")) {
        double lo = 0, hi = 0;
        if (auto e = pair(*c, ctx + ".clamp", lo, hi)) return e;
        out = Distribution::normal(mean, sd, lo, hi);
      }
    } else if (const json* c = k.take("choice")) {
      if (!c->is_array() || c->empty())
        return fail(ctx + ".choice", fmt::format("expected a non-empty array, got {}", c->dump()));
      std::vector<double> values;
      for (std::size_t i = 0; i < c->size(); ++i) {
        double x = 0;
        if (auto e = number((*c)[i], fmt::format("{}.choice[{}]", ctx, i), x)) return e;
        values.push_back(x);
      }
      out = Distribution::choice(std::move(values));
    } else {
      return fail(ctx, "expected a number or one of {\"uniform\"}, {\"normal\"}, {\"choice\"}");
    }
    if (auto e = k.finish()) return e;
  } else {
    return fail(ctx, fmt::format("expected a number or a distribution object, got {}", v.dump()));
  }
  Status s = out.validate(ctx);
  if (!s.ok()) return s.error();
  return std::nullopt;
}

std::optional<Error> parse_sampler(const json& j, const std::string& ctx, camera::SamplerSpec& s) {
  if (!j.is_object()) return fail(ctx, "expected an object");
  Keys k(j, ctx);
  const std::pair<const char*, Distribution*> dists[] = {
      {"distance_m", &s.distance_m},
      {"azimuth_deg", &s.azimuth_deg},
      {"elevation_deg", &s.elevation_deg},
      {"roll_deg", &s.roll_deg},
      {"focal_mm", &s.focal_mm},
      {"lookat_jitter_m", &s.lookat_jitter_m},
      {"principal_jitter_px", &s.principal_jitter_px},
      {"k1", &s.k1},
      {"k2", &s.k2},
      {"p1", &s.p1},
      {"p2", &s.p2}};
  for (const auto& [name, target] : dists)
    if (const json* v = k.take(name))
      if (auto e = distribution(*v, k.at(name), *target)) return e;
  if (const json* v = k.take("sensor_width_mm"))
    if (auto e = number(*v, k.at("sensor_width_mm"), s.sensor_width_mm)) return e;
  if (const json* v = k.take("width_px"))
    if (auto e = integer(*v, k.at("width_px"), s.width_px)) return e;
  if (const json* v = k.take("height_px"))
    if (auto e = integer(*v, k.at("height_px"), s.height_px)) return e;
  if (const json* v = k.take("margin_px"))
    if (auto e = number(*v, k.at("margin_px"), s.margin_px)) return e;
  if (const json* v = k.take("max_attempts"))
    if (auto e = integer(*v, k.at("max_attempts"), s.max_attempts)) return e;
  if (auto e = k.finish()) return e;
  Status st = s.validate();
  if (!st.ok()) {
    // The camera library names fields "camera.<field>"; point at this file's path instead.
    Error err = st.error();
    if (err.context.rfind("camera.", 0) == 0) err.context = ctx + err.context.substr(6);
    return err;
  }
  return std::nullopt;
}

std::optional<Error> parse_path(const json& j, const std::string& ctx, camera::PathSpec& p) {
  if (!j.is_object()) return fail(ctx, "expected an object");
  Keys k(j, ctx);
  std::string kind = "static";
  if (const json* v = k.take("kind")) {
    if (!v->is_string())
      return fail(k.at("kind"), fmt::format("expected a string, got {}", v->dump()));
    kind = v->get<std::string>();
  }
  using K = camera::PathSpec::Kind;
  const std::pair<const char*, K> kinds[] = {{"static", K::kStatic}, {"orbit", K::kOrbit},
                                             {"dolly", K::kDolly},   {"zoom", K::kZoom},
                                             {"follow", K::kFollow}, {"handheld", K::kHandheld}};
  bool found = false;
  for (const auto& [name, value] : kinds)
    if (kind == name) p.kind = value, found = true;
  if (!found)
    return fail(k.at("kind"), fmt::format("unknown path '{}' (static, orbit, dolly, zoom, follow, "
                                          "handheld)",
                                          kind));
  const std::pair<const char*, double*> fields[] = {{"orbit_deg_per_s", &p.orbit_deg_per_s},
                                                    {"dolly_m_per_s", &p.dolly_m_per_s},
                                                    {"zoom_mm_per_s", &p.zoom_mm_per_s},
                                                    {"shake_deg", &p.shake_deg},
                                                    {"shake_hz", &p.shake_hz}};
  for (const auto& [name, target] : fields)
    if (const json* v = k.take(name))
      if (auto e = number(*v, k.at(name), *target)) return e;
  if (auto e = k.finish()) return e;
  Status st = p.validate();
  if (!st.ok()) {
    Error err = st.error();
    if (err.context.rfind("camera.path", 0) == 0) err.context = ctx + err.context.substr(11);
    return err;
  }
  return std::nullopt;
}

std::optional<Error> parse_sweep(const json& j, const std::string& ctx, CameraSpec& out) {
  if (!j.is_object()) return fail(ctx, "expected an object");
  Keys k(j, ctx);
  const json* grid = k.take("grid");
  const json* lhs = k.take("latin_hypercube");
  if ((grid == nullptr) == (lhs == nullptr))
    return fail(ctx, "give exactly one of \"grid\" or \"latin_hypercube\"");
  if (grid != nullptr) {
    if (!grid->is_array() || grid->empty())
      return fail(ctx + ".grid", "expected a non-empty array of {\"name\", \"values\"}");
    for (std::size_t i = 0; i < grid->size(); ++i) {
      std::string actx = fmt::format("{}.grid[{}]", ctx, i);
      if (!(*grid)[i].is_object()) return fail(actx, "expected an object");
      Keys ak((*grid)[i], actx);
      camera::SweepAxis axis;
      const json* name = ak.take("name");
      if (name == nullptr || !name->is_string()) return fail(ak.at("name"), "missing (a string)");
      axis.name = name->get<std::string>();
      const json* values = ak.take("values");
      if (values == nullptr || !values->is_array() || values->empty())
        return fail(ak.at("values"), "missing or empty (an array of numbers)");
      for (std::size_t v = 0; v < values->size(); ++v) {
        double x = 0;
        if (auto e = number((*values)[v], fmt::format("{}.values[{}]", actx, v), x)) return e;
        axis.values.push_back(x);
      }
      if (auto e = ak.finish()) return e;
      out.grid.push_back(std::move(axis));
    }
  } else {
    std::string lctx = ctx + ".latin_hypercube";
    if (!lhs->is_object()) return fail(lctx, "expected {\"n\": N, \"axes\": [...]}");
    Keys lk(*lhs, lctx);
    const json* n = lk.take("n");
    if (n == nullptr) return fail(lk.at("n"), "missing (an integer)");
    if (auto e = integer(*n, lk.at("n"), out.lhs_n)) return e;
    if (out.lhs_n < 1) return fail(lk.at("n"), fmt::format("n = {} must be ≥ 1", out.lhs_n));
    const json* axes = lk.take("axes");
    if (axes == nullptr || !axes->is_array() || axes->empty())
      return fail(lk.at("axes"), "missing or empty (an array of {\"name\", \"range\"})");
    for (std::size_t i = 0; i < axes->size(); ++i) {
      std::string actx = fmt::format("{}.axes[{}]", lctx, i);
      if (!(*axes)[i].is_object()) return fail(actx, "expected an object");
      Keys ak((*axes)[i], actx);
      camera::LhsAxis axis;
      const json* name = ak.take("name");
      if (name == nullptr || !name->is_string()) return fail(ak.at("name"), "missing (a string)");
      axis.name = name->get<std::string>();
      const json* range = ak.take("range");
      if (range == nullptr) return fail(ak.at("range"), "missing ([lo, hi])");
      if (auto e = pair(*range, ak.at("range"), axis.lo, axis.hi)) return e;
      if (auto e = ak.finish()) return e;
      out.lhs.push_back(std::move(axis));
    }
    if (auto e = lk.finish()) return e;
  }
  return k.finish();
}

}  // namespace

Result<camera::Distribution> parse_distribution(std::string_view text, std::string_view context) {
  const std::string ctx(context);
  Result<json> parsed = parse_json(text, ctx);
  if (!parsed.ok()) return parsed.error();
  const json& j = *parsed;
  Distribution d;
  if (auto e = distribution(j, ctx, d)) return *e;
  return d;
}

Result<CameraSpec> parse_camera_spec(std::string_view text, std::string_view source) {
  std::string src(source);
  Result<json> parsed = parse_json(text, src);
  if (!parsed.ok()) return parsed.error();
  const json& j = *parsed;
  if (!j.is_object()) return fail(src, "expected a JSON object at the top level");
  CameraSpec spec;
  Keys k(j, src, ": ");
  auto at = [&](std::string_view key) { return k.at(key); };
  const json* format = k.take("format");
  if (format == nullptr || *format != "actionfarm.cameras")
    return fail(at("format"), "expected \"actionfarm.cameras\"");
  const json* version = k.take("version");
  if (version == nullptr || *version != 1) return fail(at("version"), "expected 1");
  if (const json* v = k.take("seed")) {
    if (!v->is_number_unsigned())
      return fail(at("seed"), fmt::format("expected an unsigned integer, got {}", v->dump()));
    spec.seed = v->get<std::uint64_t>();
  }
  if (const json* v = k.take("count")) {
    if (auto e = integer(*v, at("count"), spec.count)) return *e;
    if (spec.count < 1 || spec.count > 100000)
      return fail(at("count"), fmt::format("count = {} is outside [1, 100000]", spec.count));
  }
  if (const json* v = k.take("sampler"))
    if (auto e = parse_sampler(*v, at("sampler"), spec.sampler)) return *e;
  if (const json* v = k.take("sweep"))
    if (auto e = parse_sweep(*v, at("sweep"), spec)) return *e;
  if (const json* v = k.take("path"))
    if (auto e = parse_path(*v, at("path"), spec.path)) return *e;
  if (const json* v = k.take("description"); v != nullptr && !v->is_string())
    return fail(at("description"), "expected a string");
  if (auto e = k.finish()) return *e;
  return spec;
}

}  // namespace farm::pipeline
