#include <farm/sim/database.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <farm/base/json.h>
#include <farm/base/math.h>

namespace farm::sim {
namespace {

using nlohmann::json;

// Strict reading of one JSON object: every key must be taken, or `finish` reports it.
class ObjectReader {
 public:
  ObjectReader(const json& j, std::string ctx) : j_(j), ctx_(std::move(ctx)) {}

  [[nodiscard]] bool is_object() const { return j_.is_object(); }
  [[nodiscard]] const std::string& ctx() const { return ctx_; }
  [[nodiscard]] std::string field(std::string_view key) const {
    return fmt::format("{}.{}", ctx_, key);
  }
  bool has(std::string_view key) const { return j_.contains(std::string(key)); }

  const json* take(std::string_view key) {
    auto it = j_.find(std::string(key));
    if (it == j_.end()) return nullptr;
    taken_.insert(std::string(key));
    return &*it;
  }

  std::optional<Error> number(std::string_view key, double& out, bool required) {
    const json* v = take(key);
    if (v == nullptr) {
      if (required) return fail(field(key), "missing (a number is required)");
      return std::nullopt;
    }
    if (!v->is_number())
      return fail(field(key), fmt::format("expected a number, got {}", v->dump()));
    out = v->get<double>();
    if (!std::isfinite(out)) return fail(field(key), "not a finite number");
    return std::nullopt;
  }

  std::optional<Error> string(std::string_view key, std::string& out, bool required) {
    const json* v = take(key);
    if (v == nullptr) {
      if (required) return fail(field(key), "missing (a string is required)");
      return std::nullopt;
    }
    if (!v->is_string())
      return fail(field(key), fmt::format("expected a string, got {}", v->dump()));
    out = v->get<std::string>();
    return std::nullopt;
  }

  std::optional<Error> boolean(std::string_view key, bool& out) {
    const json* v = take(key);
    if (v == nullptr) return std::nullopt;
    if (!v->is_boolean())
      return fail(field(key), fmt::format("expected true or false, got {}", v->dump()));
    out = v->get<bool>();
    return std::nullopt;
  }

  std::optional<Error> finish() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!taken_.count(it.key())) return fail(field(it.key()), "unknown key");
    return std::nullopt;
  }

 private:
  const json& j_;
  std::string ctx_;
  std::set<std::string> taken_;
};

#define FARM_TRY(expr)                              \
  do {                                              \
    if (auto farm_err_ = (expr)) return *farm_err_; \
  } while (false)

int parse_channel_name(std::string_view name) {
  int d = find_dof(name);
  if (d >= 0) return d;
  int r = find_root_channel(name);
  return r >= 0 ? kDofCount + r : -1;
}

std::string channel_units(int c) { return is_angle_channel(c) ? "deg" : "m"; }

std::optional<Error> parse_segment(const json& j, const std::string& ctx, SegmentDesc& out) {
  if (!j.is_object()) return fail(ctx, fmt::format("expected an object, got {}", j.dump()));
  ObjectReader r(j, ctx);
  if (r.has("silence_s")) {
    out.kind = SegmentKind::kSilence;
    FARM_TRY(r.number("silence_s", out.duration_s, true));
    if (Status s = check_duration(out.duration_s, r.field("silence_s")); !s.ok()) return s.error();
    return r.finish();
  }
  out.kind = SegmentKind::kActionlet;
  FARM_TRY(r.number("amplitude", out.amplitude, true));
  FARM_TRY(r.number("duration_s", out.duration_s, true));
  FARM_TRY(r.number("T", out.T, false));
  std::string shape = "half_sine";
  FARM_TRY(r.string("shape", shape, false));
  if (!parse_shape(shape, out.shape))
    return fail(r.field("shape"),
                fmt::format("unknown shape '{}' (half_sine, minimum_jerk)", shape));
  if (Status s = check_duration(out.duration_s, r.field("duration_s")); !s.ok()) return s.error();
  if (!(out.T > 0 && out.T < 1))
    return fail(r.field("T"), fmt::format("T = {} is outside (0, 1)", out.T));
  if (out.amplitude == 0)
    return fail(r.field("amplitude"), "an actionlet needs a non-zero amplitude (use silence_s)");
  return r.finish();
}

// Checks the values a channel passes through (actionlets are monotone, so the boundaries are the
// extremes) against the DOF's range of motion.
std::optional<Error> check_channel_limits(const ChannelDesc& ch, const std::string& ctx) {
  const int pelvis = ch.channel - kDofCount - static_cast<int>(RootChannel::kTilt);
  if (ch.channel >= kDofCount && pelvis < 0) return std::nullopt;
  double v = ch.start;
  auto bad = [&](double value, const std::string& where) -> std::optional<Error> {
    if (pelvis < 0) return check_dof_range(ch.channel, value, where, 1e-9);
    const double lim = kPelvisLimitsDeg[static_cast<std::size_t>(pelvis)];
    if (std::abs(value) <= lim + 1e-9) return std::nullopt;
    return fail(where, fmt::format("{} = {} deg is outside its range [{}, {}] deg",
                                   channel_name(ch.channel), value, -lim, lim));
  };
  FARM_TRY(bad(v, ctx + ".start"));
  for (std::size_t i = 0; i < ch.segments.size(); ++i) {
    v += ch.segments[i].amplitude;
    FARM_TRY(bad(v, fmt::format("{}.segments[{}]", ctx, i)));
  }
  return std::nullopt;
}

std::optional<Error> parse_unit(const json& j, const std::string& ctx, UnitDesc& out) {
  if (!j.is_object()) return fail(ctx, "expected an object");
  ObjectReader r(j, ctx);
  out.context = ctx;
  FARM_TRY(r.string("name", out.name, true));
  std::string type;
  FARM_TRY(r.string("type", type, true));
  if (type == "joint")
    out.type = UnitType::kJoint;
  else if (type == "limb")
    out.type = UnitType::kLimb;
  else if (type == "group")
    out.type = UnitType::kGroup;
  else
    return fail(r.field("type"), fmt::format("unknown unit type '{}' (joint, limb, group)", type));
  FARM_TRY(r.boolean("periodic", out.periodic));
  std::string description;
  FARM_TRY(r.string("description", description, false));
  const json* chans = r.take("channels");
  if (chans == nullptr || !chans->is_object() || chans->empty())
    return fail(r.field("channels"), "missing or empty (an object of channel name → joint action)");
  for (auto it = chans->begin(); it != chans->end(); ++it) {
    std::string cctx = fmt::format("{}.channels.{}", ctx, it.key());
    ChannelDesc ch;
    ch.channel = parse_channel_name(it.key());
    if (ch.channel < 0)
      return fail(cctx, fmt::format("unknown DOF or root channel '{}'", it.key()));
    if (!it->is_object()) return fail(cctx, "expected an object");
    ObjectReader cr(*it, cctx);
    FARM_TRY(cr.number("start", ch.start, false));
    const json* segs = cr.take("segments");
    if (segs == nullptr || !segs->is_array() || segs->empty())
      return fail(cr.field("segments"), "missing or empty (an array of actionlets and silences)");
    for (std::size_t i = 0; i < segs->size(); ++i) {
      SegmentDesc s;
      FARM_TRY(parse_segment((*segs)[i], fmt::format("{}.segments[{}]", cctx, i), s));
      ch.segments.push_back(s);
    }
    FARM_TRY(cr.finish());
    FARM_TRY(check_channel_limits(ch, cctx));
    if (out.periodic) {
      double net = 0;
      for (const SegmentDesc& s : ch.segments) net += s.amplitude;
      if (std::abs(net) > 1e-9)
        return fail(cctx, fmt::format("a periodic joint action must return to its start; net "
                                      "amplitude is {:g} {}",
                                      net, channel_units(ch.channel)));
    }
    out.channels.push_back(std::move(ch));
  }
  // Periodic units: every channel has the same period.
  if (out.periodic) {
    auto len = [](const ChannelDesc& c) {
      double s = 0;
      for (const SegmentDesc& d : c.segments) s += d.duration_s;
      return s;
    };
    double p = len(out.channels.front());
    for (const ChannelDesc& c : out.channels)
      if (std::abs(len(c) - p) > 1e-9)
        return fail(fmt::format("{}.channels.{}", ctx, channel_name(c.channel)),
                    fmt::format("period {:g} s differs from the unit's period {:g} s", len(c), p));
  }
  if (out.type != UnitType::kGroup) {
    std::vector<int> d;
    for (const ChannelDesc& c : out.channels)
      if (c.channel < kDofCount) d.push_back(c.channel);
    std::set<int> joints_used;
    for (int x : d) joints_used.insert(dofs()[x].joint);
    if (out.type == UnitType::kJoint && joints_used.size() != 1)
      return fail(r.field("type"), "a joint unit drives the DOFs of exactly one joint");
    if (out.type == UnitType::kLimb && !is_connected_limb(d))
      return fail(r.field("type"),
                  "a limb unit drives ≥2 physically connected joints (e.g. l_shoulder + l_elbow)");
  }
  return r.finish();
}

std::optional<Error> parse_action(const json& j, const std::string& ctx, ActionDesc& out) {
  if (!j.is_object()) return fail(ctx, "expected an object");
  ObjectReader r(j, ctx);
  out.context = ctx;
  FARM_TRY(r.string("name", out.name, true));
  FARM_TRY(r.string("description", out.description, false));
  FARM_TRY(r.number("duration_s", out.duration_s, true));
  if (Status s = check_duration(out.duration_s, r.field("duration_s")); !s.ok()) return s.error();
  FARM_TRY(r.boolean("locomotion", out.locomotion));
  if (r.has("mirror_probability")) {
    FARM_TRY(r.number("mirror_probability", out.mirror_probability, true));
    if (!(out.mirror_probability >= 0 && out.mirror_probability <= 1))
      return fail(r.field("mirror_probability"),
                  fmt::format("{} is outside [0, 1]", out.mirror_probability));
  }
  if (const json* pose = r.take("pose")) {
    if (!pose->is_object())
      return fail(r.field("pose"), "expected an object of DOF name → degrees");
    for (auto it = pose->begin(); it != pose->end(); ++it) {
      std::string pctx = fmt::format("{}.pose.{}", ctx, it.key());
      int d = find_dof(it.key());
      if (d < 0) return fail(pctx, fmt::format("unknown DOF '{}'", it.key()));
      if (!it->is_number()) return fail(pctx, fmt::format("expected degrees, got {}", it->dump()));
      double v = it->get<double>();
      if (auto e = check_dof_range(d, v, pctx)) return *e;
      out.pose[d] = v;
    }
  }
  const json* uses = r.take("units");
  if (uses != nullptr) {
    if (!uses->is_array()) return fail(r.field("units"), "expected an array");
    for (std::size_t i = 0; i < uses->size(); ++i) {
      std::string uctx = fmt::format("{}.units[{}]", ctx, i);
      if (!(*uses)[i].is_object()) return fail(uctx, "expected an object");
      ObjectReader ur((*uses)[i], uctx);
      UnitUse u;
      FARM_TRY(ur.string("unit", u.unit, true));
      FARM_TRY(ur.number("at_s", u.at_s, false));
      FARM_TRY(ur.boolean("mirror", u.mirror));
      FARM_TRY(ur.number("scale", u.scale, false));
      if (!(u.scale > 0))
        return fail(ur.field("scale"), fmt::format("scale {} must be > 0", u.scale));
      FARM_TRY(ur.finish());
      out.uses.push_back(u);
    }
  }
  if (const json* sync = r.take("sync")) {
    if (!sync->is_array()) return fail(r.field("sync"), "expected an array");
    for (std::size_t i = 0; i < sync->size(); ++i) {
      std::string sctx = fmt::format("{}.sync[{}]", ctx, i);
      if (!(*sync)[i].is_object()) return fail(sctx, "expected an object");
      ObjectReader sr((*sync)[i], sctx);
      SyncDesc s;
      FARM_TRY(sr.string("follower", s.follower, true));
      FARM_TRY(sr.string("leader", s.leader, true));
      FARM_TRY(sr.number("sh", s.sh, false));
      FARM_TRY(sr.number("phase_s", s.phase_s, false));
      FARM_TRY(sr.number("gain", s.gain, false));
      FARM_TRY(sr.number("offset_deg", s.offset_deg, false));
      if (!(s.sh > 0)) return fail(sr.field("sh"), fmt::format("sh = {} must be > 0", s.sh));
      FARM_TRY(sr.finish());
      out.sync.push_back(s);
    }
  }
  return r.finish();
}

// Resolves a sync endpoint to DOF indices (a DOF name or a group name).
std::vector<int> resolve_dofs(std::string_view name) {
  int d = find_dof(name);
  if (d >= 0) return {d};
  auto g = dof_group(name);
  return {g.begin(), g.end()};
}

// The unit channel as placed in the action (absolute time axis).
Channel place_channel(const ChannelDesc& ch, const UnitUse& use, bool periodic, double sign,
                      const std::string& unit, const std::string& action) {
  Channel out;
  double scale = use.scale * sign;
  double v = ch.start * scale;
  out.rest = v;
  out.periodic = periodic;
  double t = use.at_s;
  for (const SegmentDesc& s : ch.segments) {
    Segment seg;
    seg.kind = s.kind;
    seg.begin_s = t;
    seg.end_s = t + s.duration_s;
    seg.unit = unit;
    seg.action = action;
    seg.piece.t0 = t;
    seg.piece.t1 = t + s.duration_s;
    seg.piece.start = v;
    if (s.kind == SegmentKind::kActionlet) {
      seg.piece.kind = PieceKind::kProfile;
      seg.piece.amplitude = s.amplitude * scale;
      seg.piece.shape = s.shape;
      seg.piece.T = s.T;
    }
    v += seg.piece.amplitude;
    t = seg.end_s;
    out.segments.push_back(std::move(seg));
  }
  return out;
}

}  // namespace

std::string_view unit_type_name(UnitType t) {
  switch (t) {
    case UnitType::kJoint:
      return "joint";
    case UnitType::kLimb:
      return "limb";
    case UnitType::kGroup:
      return "group";
  }
  return "joint";
}

double UnitDesc::duration_s() const {
  double longest = 0;
  for (const ChannelDesc& c : channels) {
    double s = 0;
    for (const SegmentDesc& d : c.segments) s += d.duration_s;
    longest = std::max(longest, s);
  }
  return longest;
}

const UnitDesc* Database::find_unit(std::string_view name) const {
  for (const UnitDesc& u : units)
    if (u.name == name) return &u;
  return nullptr;
}

const ActionDesc* Database::find_action(std::string_view name) const {
  for (const ActionDesc& a : actions)
    if (a.name == name) return &a;
  return nullptr;
}

std::vector<std::string> Database::action_names() const {
  std::vector<std::string> out;
  for (const ActionDesc& a : actions) out.push_back(a.name);
  return out;
}

Result<Database> parse_database(std::string_view text, std::string_view source) {
  std::string src(source);
  Result<json> parsed = parse_json(text, src);
  if (!parsed.ok()) return parsed.error();
  json j = std::move(parsed).value();
  if (!j.is_object()) return fail(src, "expected a JSON object at the top level");
  ObjectReader r(j, src);
  std::string format;
  if (auto e = r.string("format", format, true)) return *e;
  if (format != "actionfarm.actions")
    return fail(r.field("format"),
                fmt::format("expected \"actionfarm.actions\", got \"{}\"", format));
  double version = 0;
  if (auto e = r.number("version", version, true)) return *e;
  if (version != kDatabaseVersion)
    return fail(r.field("version"), fmt::format("version {} is not supported (this build reads {})",
                                                version, kDatabaseVersion));
  std::string description;
  if (auto e = r.string("description", description, false)) return *e;
  Database db;
  if (const json* units = r.take("units")) {
    if (!units->is_array()) return fail(r.field("units"), "expected an array");
    for (std::size_t i = 0; i < units->size(); ++i) {
      UnitDesc u;
      if (auto e = parse_unit((*units)[i], fmt::format("{}: units[{}]", src, i), u)) return *e;
      if (db.find_unit(u.name))
        return fail(u.context + ".name", fmt::format("duplicate unit name '{}'", u.name));
      db.units.push_back(std::move(u));
    }
  }
  if (const json* actions = r.take("actions")) {
    if (!actions->is_array()) return fail(r.field("actions"), "expected an array");
    for (std::size_t i = 0; i < actions->size(); ++i) {
      ActionDesc a;
      if (auto e = parse_action((*actions)[i], fmt::format("{}: actions[{}]", src, i), a))
        return *e;
      if (db.find_action(a.name))
        return fail(a.context + ".name", fmt::format("duplicate action name '{}'", a.name));
      db.actions.push_back(std::move(a));
    }
  }
  if (auto e = r.finish()) return *e;
  return db;
}

Result<Database> load_database(const std::filesystem::path& path) {
  std::error_code ec;
  std::vector<std::filesystem::path> files;
  if (std::filesystem::is_directory(path, ec)) {
    for (const auto& entry : std::filesystem::directory_iterator(path, ec))
      if (entry.path().extension() == ".json") files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    if (files.empty()) return fail(path.string(), "directory holds no *.json action database");
  } else {
    files.push_back(path);
  }
  Database all;
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    if (!in) return fail(f.string(), "cannot open for reading");
    std::stringstream ss;
    ss << in.rdbuf();
    Result<Database> db = parse_database(ss.str(), f.string());
    if (!db.ok()) return db.error();
    for (UnitDesc& u : db->units) {
      if (all.find_unit(u.name))
        return fail(u.context + ".name", fmt::format("duplicate unit name '{}'", u.name));
      all.units.push_back(std::move(u));
    }
    for (ActionDesc& a : db->actions) {
      if (all.find_action(a.name))
        return fail(a.context + ".name", fmt::format("duplicate action name '{}'", a.name));
      all.actions.push_back(std::move(a));
    }
  }
  return all;
}

Result<Action> build_action(const Database& db, const ActionDesc& desc) {
  if (Status s = check_duration(desc.duration_s,
                                desc.context.empty() ? desc.name : desc.context + ".duration_s");
      !s.ok())
    return s.error();
  Action out;
  out.name = desc.name;
  out.duration_s = desc.duration_s;
  for (int d = 0; d < kDofCount; ++d) out.dofs[d].rest = desc.pose[d];
  std::array<bool, kChannelCount> driven{};
  std::array<std::string, kChannelCount> driver;

  for (std::size_t i = 0; i < desc.uses.size(); ++i) {
    const UnitUse& use = desc.uses[i];
    std::string uctx = fmt::format("{}.units[{}]", desc.context, i);
    const UnitDesc* unit = db.find_unit(use.unit);
    if (unit == nullptr) return fail(uctx + ".unit", fmt::format("unknown unit '{}'", use.unit));
    if (use.at_s < 0 || use.at_s >= desc.duration_s)
      return fail(uctx + ".at_s", fmt::format("at_s = {} s is outside the action [0, {}) s",
                                              use.at_s, desc.duration_s));
    for (const ChannelDesc& ch : unit->channels) {
      int c = ch.channel;
      double sign = 1.0;
      if (use.mirror) {
        // Midline DOFs that bend or turn to one side change sign; the rest swap sides.
        if (c < kDofCount && mirror_dof(c) == c && dofs()[c].axis != Axis::kX) sign = -1.0;
        if (c < kDofCount)
          c = mirror_dof(c);
        else if (c == kDofCount + static_cast<int>(RootChannel::kLateral) ||
                 c == kDofCount + static_cast<int>(RootChannel::kYaw) ||
                 c == kDofCount + static_cast<int>(RootChannel::kObliquity) ||
                 c == kDofCount + static_cast<int>(RootChannel::kRotation))
          sign = -1.0;
      }
      std::string cname(channel_name(c));
      Channel placed = place_channel(ch, use, unit->periodic, sign, unit->name, desc.name);
      Channel& target = out.channel(c);
      if (!driven[c]) {
        // Until the unit starts the DOF rests at the pose (a periodic unit runs throughout).
        if (!unit->periodic && use.at_s > 0 && c < kDofCount &&
            std::abs(placed.rest - desc.pose[c]) > 1e-9)
          return fail(uctx, fmt::format("unit '{}' starts {} at {:g} but the action's pose holds "
                                        "it at {:g} (C0 broken at t={} s)",
                                        unit->name, cname, placed.rest, desc.pose[c], use.at_s));
        if (!unit->periodic && use.at_s > 0) {
          Channel lead = Channel{placed.rest, {}, false}.window(0.0, use.at_s);
          for (Segment& s : lead.segments) s.action = desc.name;
          for (Segment& s : placed.segments) lead.segments.push_back(std::move(s));
          placed.segments = std::move(lead.segments);
        }
        target = std::move(placed);
      } else {
        if (target.periodic || unit->periodic)
          return fail(uctx,
                      fmt::format("{} is already driven by '{}'; a periodic unit cannot share "
                                  "a channel",
                                  cname, driver[c]));
        double end = target.end_s();
        if (use.at_s < end - 1e-9)
          return fail(uctx + ".at_s",
                      fmt::format("unit '{}' starts {} at {} s, before '{}' ends at {} s",
                                  unit->name, cname, use.at_s, driver[c], end));
        double held = target.segments.back().eval(end).value;
        if (c < kDofCount && std::abs(held - placed.rest) > 1e-9)
          return fail(uctx, fmt::format("unit '{}' starts {} at {:g} but '{}' left it at {:g} "
                                        "(C0 broken at t={} s)",
                                        unit->name, cname, placed.rest, driver[c], held, use.at_s));
        if (c >= kDofCount) placed = placed.mapped(1.0, 0.0, 1.0, held - placed.rest);
        if (use.at_s > end) {
          Channel gap = Channel{held, {}, false}.window(end, use.at_s);
          for (Segment& s : gap.segments) target.segments.push_back(std::move(s));
        }
        for (Segment& s : placed.segments) target.segments.push_back(std::move(s));
      }
      driven[c] = true;
      driver[c] = unit->name;
    }
  }

  // Synchronisation rules, in order (a follower may lead a later rule).
  for (std::size_t i = 0; i < desc.sync.size(); ++i) {
    const SyncDesc& s = desc.sync[i];
    std::string sctx = fmt::format("{}.sync[{}]", desc.context, i);
    std::vector<int> f = resolve_dofs(s.follower);
    std::vector<int> l = resolve_dofs(s.leader);
    if (f.empty())
      return fail(sctx + ".follower", fmt::format("unknown DOF or group '{}'", s.follower));
    if (l.empty())
      return fail(sctx + ".leader", fmt::format("unknown DOF or group '{}'", s.leader));
    if (f.size() != l.size())
      return fail(sctx, fmt::format("follower '{}' has {} DOFs but leader '{}' has {}", s.follower,
                                    f.size(), s.leader, l.size()));
    for (std::size_t k = 0; k < f.size(); ++k) {
      if (driven[f[k]])
        return fail(sctx + ".follower",
                    fmt::format("{} is already driven by '{}'", dofs()[f[k]].name, driver[f[k]]));
      Channel m = out.dofs[l[k]].mapped(s.sh, s.phase_s, s.gain, s.offset_deg);
      for (Segment& seg : m.segments) seg.unit = seg.unit.empty() ? "sync" : seg.unit + "@sync";
      out.dofs[f[k]] = std::move(m);
      driven[f[k]] = true;
      driver[f[k]] = "sync:" + s.leader;
    }
  }

  // Make every channel explicit over [0, duration] (periodic ones unrolled).
  for (int c = 0; c < kChannelCount; ++c) {
    Channel& ch = out.channel(c);
    ch = ch.window(0.0, desc.duration_s);
    for (Segment& s : ch.segments)
      if (s.action.empty()) s.action = desc.name;
  }
  out.labels.push_back({desc.name, 0.0, desc.duration_s});
  Status limits = check_limits(out, desc.context);
  if (!limits.ok()) return limits.error();
  return out;
}

}  // namespace farm::sim
