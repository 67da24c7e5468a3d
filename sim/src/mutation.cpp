#include <farm/sim/mutation.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <set>
#include <utility>

#include <fmt/format.h>

#include <farm/base/rng.h>
#include <farm/sim/clip.h>

namespace farm::sim {
namespace {

// Mirror-normalised channel key: left and right DOFs share amplitude scales so a mirrored unit
// and its pose stay consistent.
int norm_channel(int c) { return c < kDofCount ? std::min(c, mirror_dof(c)) : c; }

// The DOFs whose amplitudes scale together: left and right alike, and a leg's knee and ankle
// with its hip flexion. A flat foot on the ground needs ankle ≈ knee − hip flexion; scaling the
// three apart rolls the planted foot onto its heel or toe and the body slides with it (a squat
// or a jump travelled 0.3–0.5 m/s where real ones stay over their feet).
// The pelvis's anterior tilt scales with the hip flexion too: where an action tilts the pelvis
// with the feet planted, the hips take the tilt up (ankle = knee − hip flexion + tilt).
constexpr int kTiltChannel = kDofCount + static_cast<int>(RootChannel::kTilt);
int scale_channel(int c) {
  static const int l_hip = find_dof("l_hip.flexion");
  if (c == kTiltChannel) return norm_channel(l_hip);
  const int hip = leg_chain_hip(c);
  return norm_channel(hip >= 0 ? hip : c);
}

// Share of the velocity swaps and T jitter that a locomotion action's channels take.
constexpr double kGaitShare = 0.3;

// The largest amplitude factor k ≥ 1 that keeps a unit's channel — every value start·k,
// (start + Σ amplitudes)·k along the way — inside the channel's limits (1e300 for the root's
// translation and heading; 1 where the authored channel already reaches a limit).
double limit_factor(const ChannelDesc& ch) {
  double lo = -1e300, hi = 1e300;
  if (ch.channel < kDofCount) {
    lo = dofs()[ch.channel].min_deg;
    hi = dofs()[ch.channel].max_deg;
  } else if (ch.channel >= kTiltChannel) {
    hi = kPelvisLimitsDeg[static_cast<std::size_t>(ch.channel - kTiltChannel)];
    lo = -hi;
  } else {
    return 1e300;  // the root's translation and heading have no limits
  }
  double v = ch.start, cap = 1e300;
  auto bound = [&](double x) {
    if (x > 0) cap = std::min(cap, hi / x);
    if (x < 0) cap = std::min(cap, lo / x);
  };
  bound(v);
  for (const SegmentDesc& seg : ch.segments) {
    if (seg.kind != SegmentKind::kActionlet) continue;
    v += seg.amplitude;
    bound(v);
  }
  return std::max(cap, 1.0);
}

// The channel of unit d that drives channel c, or nullptr.
const ChannelDesc* find_channel(const UnitDesc& d, int c) {
  for (const ChannelDesc& ch : d.channels)
    if (ch.channel == c) return &ch;
  return nullptr;
}

// Makes actionlet `seg` (authored with T = authored_T) follow a hip flexion actionlet as drawn
// (`hip`, authored with T = hip_authored_T): it takes the hip's velocity shape, and its T moves by
// as much as the hip's did, so an authored lead over the hip is kept.
void follow_hip(SegmentDesc& seg, double authored_T, const SegmentDesc& hip,
                double hip_authored_T) {
  const double lead = authored_T - hip_authored_T;
  seg.shape = hip.shape;
  seg.T = lead == 0.0 ? hip.T : std::clamp(hip.T + lead, 0.1, 0.9);
}

// Makes a leg's knee and ankle actionlets follow (follow_hip) the hip flexion actionlet that spans
// the same time in the same unit, so that a swap or a T jitter drawn for the hip moves the three
// joints of the leg together (the foot stays flat where the authored one was) while an authored
// lead of the ankle and knee over the hip (a squat's knees going forward first) is kept.
void couple_leg_chains(UnitDesc& u, const UnitDesc& authored) {
  for (ChannelDesc& ch : u.channels) {
    const int hip = leg_chain_hip(ch.channel);
    if (hip < 0) continue;
    const ChannelDesc* h = find_channel(u, hip);
    const ChannelDesc* h0 = find_channel(authored, hip);
    const ChannelDesc* c0 = find_channel(authored, ch.channel);
    if (h == nullptr || h0 == nullptr || c0 == nullptr ||
        h0->segments.size() != h->segments.size() || c0->segments.size() != ch.segments.size())
      continue;
    double t = 0;
    for (std::size_t i = 0; i < ch.segments.size(); ++i) {
      SegmentDesc& seg = ch.segments[i];
      double th = 0;
      for (std::size_t k = 0; k < h->segments.size(); ++k) {
        const SegmentDesc& hs = h->segments[k];
        if (seg.kind == SegmentKind::kActionlet && hs.kind == SegmentKind::kActionlet &&
            std::abs(th - t) < 1e-6 && std::abs(hs.duration_s - seg.duration_s) < 1e-6)
          follow_hip(seg, c0->segments[i].T, hs, h0->segments[k].T);
        th += hs.duration_s;
      }
      t += seg.duration_s;
    }
  }
}

// Makes every actionlet of the pelvis's tilt follow (follow_hip) the hip flexion actionlet (of any
// unit of the action) that spans the same time, as couple_leg_chains() does for a knee and an
// ankle: a tilt the hips take up stays taken up after the draws, so the planted feet stay flat. A
// tilt unit placed more than once, or an actionlet without such a hip actionlet, keeps its own
// draws.
void couple_pelvis_tilt(Database& mutated, const Database& db, const ActionDesc& desc) {
  struct HipActionlet {
    double begin_s, duration_s, authored_T;
    const SegmentDesc* drawn;
  };
  std::vector<HipActionlet> hips;
  const int l_hip = find_dof("l_hip.flexion"), r_hip = find_dof("r_hip.flexion");
  for (const UnitDesc& u : mutated.units)
    for (const ChannelDesc& ch : u.channels) {
      if (ch.channel != l_hip && ch.channel != r_hip) continue;
      const ChannelDesc* a = find_channel(*db.find_unit(u.name), ch.channel);
      if (a == nullptr || a->segments.size() != ch.segments.size()) continue;
      for (const UnitUse& use : desc.uses) {
        if (use.unit != u.name) continue;
        double t = use.at_s;
        for (std::size_t i = 0; i < ch.segments.size(); ++i) {
          const SegmentDesc& s = a->segments[i];
          if (s.kind == SegmentKind::kActionlet)
            hips.push_back({t, s.duration_s, s.T, &ch.segments[i]});
          t += s.duration_s;
        }
      }
    }
  for (UnitDesc& u : mutated.units) {
    const UnitUse* use = nullptr;
    int uses = 0;
    for (const UnitUse& x : desc.uses)
      if (x.unit == u.name && uses++ == 0) use = &x;
    if (uses != 1) continue;
    for (ChannelDesc& ch : u.channels) {
      if (ch.channel != kTiltChannel) continue;
      const ChannelDesc* a = find_channel(*db.find_unit(u.name), ch.channel);
      if (a == nullptr || a->segments.size() != ch.segments.size()) continue;
      double t = use->at_s;
      for (std::size_t i = 0; i < ch.segments.size(); ++i) {
        const SegmentDesc& s = a->segments[i];
        if (s.kind == SegmentKind::kActionlet)
          for (const HipActionlet& h : hips)
            if (std::abs(h.begin_s - t) < 1e-6 && std::abs(h.duration_s - s.duration_s) < 1e-6) {
              follow_hip(ch.segments[i], s.T, *h.drawn, h.authored_T);
              break;
            }
        t += s.duration_s;
      }
    }
  }
}

struct Velocity {
  Shape shape;
  double T;
};

// Velocity functions of all actionlets in the database by (normalised channel, direction).
std::map<std::pair<int, int>, std::vector<Velocity>> velocity_pool(const Database& db) {
  std::map<std::pair<int, int>, std::vector<Velocity>> pool;
  for (const UnitDesc& u : db.units)
    for (const ChannelDesc& ch : u.channels)
      for (const SegmentDesc& s : ch.segments)
        if (s.kind == SegmentKind::kActionlet)
          pool[{norm_channel(ch.channel), s.amplitude > 0 ? 1 : -1}].push_back({s.shape, s.T});
  return pool;
}

double jitter(Pcg32& rng, double amount) { return amount * (2.0 * rng.uniform() - 1.0); }

// Sub-streams of Stream::kMotion besides the attempts (small integers) and vary()'s.
constexpr std::uint64_t kStyleStream = 0x7374796c;  // "styl"

// Midline DOFs that bend or turn to one side change sign when mirrored.
double mirror_sign(int d) { return mirror_dof(d) == d && dofs()[d].axis != Axis::kX ? -1.0 : 1.0; }

std::string mirror_name(const std::string& n) {
  std::string m = n;
  if (m.size() > 2 && m[1] == '_' && (m[0] == 'l' || m[0] == 'r')) m[0] = m[0] == 'l' ? 'r' : 'l';
  return m;
}

// The same action done with the other side of the body; false when a rule cannot be mirrored
// with one gain (a group that mixes sides or midline DOFs of both signs).
bool mirror_desc(ActionDesc& d) {
  for (const SyncDesc& s : d.sync)
    for (const std::string& n : {s.follower, s.leader})
      if (find_dof(n) < 0 && n.rfind("l_", 0) != 0 && n.rfind("r_", 0) != 0) return false;
  for (UnitUse& u : d.uses) u.mirror = !u.mirror;
  std::array<double, kDofCount> pose{};
  for (int k = 0; k < kDofCount; ++k) pose[k] = mirror_sign(k) * d.pose[mirror_dof(k)];
  d.pose = pose;
  for (SyncDesc& s : d.sync) {
    s.follower = mirror_name(s.follower);
    s.leader = mirror_name(s.leader);
    const int f = find_dof(s.follower), l = find_dof(s.leader);
    const double sf = f >= 0 ? mirror_sign(f) : 1.0, sl = l >= 0 ? mirror_sign(l) : 1.0;
    s.gain *= sf * sl;
    s.offset_deg *= sf;
  }
  return true;
}

// A DOF the built action never moves: every segment a generated silence.
bool at_rest(const Channel& ch) {
  for (const Segment& s : ch.segments)
    if (s.kind != SegmentKind::kSilence || !s.unit.empty()) return false;
  return true;
}

// Posture of one performer: offsets (deg) of the DOFs at rest, drawn once per clip. A relaxed
// stance has soft knees with the hips and ankles following (feet stay flat), a slight trunk lean,
// a head that is not exactly level and arms that hang a little out and bent. The knees are those
// of the dev set's standing performers (25–29° median while waving or turning, 33–43° at walking
// mid-stance, read from the captures' own skeletons, not only after retargeting).
void apply_posture(ActionDesc& d, const Action& authored, double scale, Pcg32& rng,
                   std::vector<MutationRecord>& records) {
  std::array<double, kDofCount> off{};
  auto dof = [](const char* n) { return find_dof(n); };
  const double knee = rng.uniform(10.0, 36.0);
  for (const char* side : {"l", "r"}) {
    const double k = std::max(0.0, knee + rng.uniform(-2.0, 2.0));
    off[dof(fmt::format("{}_knee.flexion", side).c_str())] += k;
    off[dof(fmt::format("{}_hip.flexion", side).c_str())] += 0.5 * k;
    off[dof(fmt::format("{}_ankle.flexion", side).c_str())] += 0.5 * k;
    off[dof(fmt::format("{}_shoulder.abduction", side).c_str())] += rng.uniform(1.0, 6.0);
    off[dof(fmt::format("{}_shoulder.flexion", side).c_str())] += rng.uniform(-3.0, 6.0);
    off[dof(fmt::format("{}_elbow.flexion", side).c_str())] += rng.uniform(3.0, 18.0);
  }
  off[dof("vl5.flexion")] += rng.uniform(-2.0, 6.0);
  off[dof("vl5.lateral")] += rng.uniform(-1.5, 1.5);
  off[dof("skullbase.flexion")] += rng.uniform(-4.0, 8.0);
  // An arm the action does not use is not always left hanging: about one performer in three
  // holds its hand in front of the belly (elbow bent 75–100°, the upper arm a little forward and
  // out and turned in 55–70° so the forearm lies across the belly), as the dev set's one-handed
  // wavers do with the other arm.
  int held = 0;
  for (const char* side : {"l", "r"}) {
    const std::array<int, 4> arm{dof(fmt::format("{}_shoulder.flexion", side).c_str()),
                                 dof(fmt::format("{}_shoulder.abduction", side).c_str()),
                                 dof(fmt::format("{}_shoulder.rotation", side).c_str()),
                                 dof(fmt::format("{}_elbow.flexion", side).c_str())};
    const bool resting =
        std::all_of(arm.begin(), arm.end(), [&](int k) { return at_rest(authored.dofs[k]); });
    const bool hold = rng.uniform() < 0.35;
    const std::array<double, 4> pose{rng.uniform(5.0, 20.0), rng.uniform(5.0, 15.0),
                                     rng.uniform(55.0, 70.0), rng.uniform(75.0, 100.0)};
    if (!resting || !hold) continue;
    for (std::size_t i = 0; i < arm.size(); ++i) off[arm[i]] += pose[i];
    ++held;
  }
  int changed = 0;
  for (int k = 0; k < kDofCount; ++k) {
    if (off[k] == 0.0 || !at_rest(authored.dofs[k])) continue;
    const DofInfo& info = dofs()[k];
    d.pose[k] = std::clamp(d.pose[k] + scale * off[k], info.min_deg, info.max_deg);
    ++changed;
  }
  records.push_back({fmt::format("posture: {} resting DOFs offset (knees {:.1f} deg{})", changed,
                                 scale * knee, held > 0 ? ", a hand held at the belly" : "")});
}

}  // namespace

Result<Mutated> mutate(const Database& db, const ActionDesc& desc, std::uint64_t seed,
                       const MutationOptions& opt) {
  if (!(opt.strength >= 0 && opt.strength <= 1))
    return fail("mutation.strength", fmt::format("{} is outside [0, 1]", opt.strength));
  if (!(opt.swap_probability >= 0 && opt.swap_probability <= 1))
    return fail("mutation.swap_probability",
                fmt::format("{} is outside [0, 1]", opt.swap_probability));
  if (!(opt.T_jitter >= 0 && opt.amplitude_jitter >= 0 && opt.amplitude_jitter < 1 &&
        opt.tempo_jitter >= 0 && opt.tempo_jitter < 1 && opt.phase_jitter_s >= 0))
    return fail("mutation", "jitters must be ≥ 0 (amplitude and tempo jitter < 1)");
  if (opt.max_attempts < 1)
    return fail("mutation.max_attempts", fmt::format("{} must be ≥ 1", opt.max_attempts));
  if (!(opt.posture_scale >= 0 && opt.posture_scale <= 2))
    return fail("mutation.posture_scale", fmt::format("{} is outside [0, 2]", opt.posture_scale));
  if (!(opt.mirror_probability >= 0 && opt.mirror_probability <= 1))
    return fail("mutation.mirror_probability",
                fmt::format("{} is outside [0, 1]", opt.mirror_probability));
  Result<Action> authored = build_action(db, desc);
  if (!authored.ok()) return authored.error();

  // The performer: which side leads and how they stand, drawn once (not per attempt).
  ActionDesc styled = desc;
  std::vector<MutationRecord> style_records;
  {
    Pcg32 rng(hash_mix({seed, static_cast<std::uint64_t>(Stream::kMotion), kStyleStream}));
    const double p =
        desc.mirror_probability >= 0 ? desc.mirror_probability : opt.mirror_probability;
    const bool mirrored = rng.uniform() < opt.strength * p;
    if (mirrored && mirror_desc(styled)) style_records.push_back({"mirrored (other side leads)"});
    if (opt.strength * opt.posture_scale > 0) {
      Result<Action> base = build_action(db, styled);
      if (!base.ok()) {
        styled = desc;  // a mirrored action that does not build is done as authored
        base = build_action(db, styled);
        style_records.clear();
      }
      if (base.ok())
        apply_posture(styled, *base, opt.strength * opt.posture_scale, rng, style_records);
    }
  }

  // A draw whose feet skate is redrawn like one that leaves a joint limit (a swing foot that
  // skims the ground after its knee's and hip's timing were jittered apart), unless the authored
  // action itself skates more.
  auto skate = [](const Action& a) {
    Result<Clip> c = compile(a, CompileOptions{.fps = 60});
    return c.ok() ? contact_speed_p90(*c) : 1e9;
  };
  const double skate_limit = std::max(kMaxContactSpeedMS, skate(*authored));
  const auto pool = velocity_pool(db);
  std::vector<std::string> used;
  for (const UnitUse& u : desc.uses)
    if (std::find(used.begin(), used.end(), u.unit) == used.end()) used.push_back(u.unit);

  // A factor that would carry an authored extreme past its joint's limit stops at the limit (for
  // every channel scaled with it): a squat's knee authored at 145° of 150 reaches its full depth
  // as often as real squatters do, where redrawing such draws left only the shallower ones (sim
  // median 124°, dev set 137–150°). cap[g] is the largest factor of scale group g.
  std::array<double, kChannelCount> cap;
  cap.fill(1e300);
  for (const std::string& name : used)
    for (const ChannelDesc& ch : db.find_unit(name)->channels) {
      const int g = scale_channel(ch.channel);
      cap[g] = std::min(cap[g], limit_factor(ch));
    }

  const int total_attempts = opt.max_attempts * 6;
  for (int attempt = 0; attempt < total_attempts; ++attempt) {
    // After max_attempts draws at full strength, halve it every max_attempts draws.
    double s = opt.strength * std::pow(0.5, attempt / opt.max_attempts);
    Pcg32 rng(hash_mix(
        {seed, static_cast<std::uint64_t>(Stream::kMotion), static_cast<std::uint64_t>(attempt)}));
    Mutated m;
    m.desc = styled;
    m.records = style_records;
    m.attempts = attempt + 1;
    double tempo = 1.0 + jitter(rng, s * opt.tempo_jitter);
    m.records.push_back({fmt::format("tempo x{:.4f}", tempo)});
    std::array<double, kChannelCount> scale;
    for (int c = 0; c < kChannelCount; ++c) scale[c] = 1.0;
    for (int c = 0; c < kChannelCount; ++c)
      if (norm_channel(c) == c) scale[c] = 1.0 + jitter(rng, s * opt.amplitude_jitter);
    for (int c = 0; c < kChannelCount; ++c) scale[c] = std::min(scale[c], cap[c]);
    for (int c = 0; c < kChannelCount; ++c) scale[c] = scale[scale_channel(c)];

    for (const std::string& name : used) {
      const UnitDesc& authored_unit = *db.find_unit(name);
      UnitDesc u = authored_unit;
      for (ChannelDesc& ch : u.channels) {
        double k = scale[ch.channel];
        ch.start *= k;
        // A walker's or runner's stride keeps its velocity shapes (kGaitShare of the swaps and
        // T jitter): a stance hip or pelvis given a kick's profile surges the pelvis each step.
        const double g = desc.locomotion ? kGaitShare : 1.0;
        for (std::size_t i = 0; i < ch.segments.size(); ++i) {
          SegmentDesc& seg = ch.segments[i];
          seg.duration_s *= tempo;
          if (seg.kind != SegmentKind::kActionlet) continue;
          seg.amplitude *= k;
          std::string where =
              fmt::format("units[{}].{}.segments[{}]", name, channel_name(ch.channel), i);
          if (rng.uniform() < g * s * opt.swap_probability) {
            auto it = pool.find({norm_channel(ch.channel), seg.amplitude > 0 ? 1 : -1});
            if (it != pool.end() && !it->second.empty()) {
              const Velocity& v =
                  it->second[rng.below(static_cast<std::uint32_t>(it->second.size()))];
              m.records.push_back(
                  {fmt::format("{} velocity {}(T={:.3f}) -> {}(T={:.3f})", where,
                               shape_name(seg.shape), seg.T, shape_name(v.shape), v.T)});
              seg.shape = v.shape;
              seg.T = v.T;
            }
          }
          double T = std::clamp(seg.T + jitter(rng, g * s * opt.T_jitter), 0.1, 0.9);
          seg.T = T;
        }
      }
      couple_leg_chains(u, authored_unit);
      m.units.units.push_back(std::move(u));
    }
    couple_pelvis_tilt(m.units, db, desc);
    for (int d = 0; d < kDofCount; ++d) m.desc.pose[d] *= scale[d];
    m.desc.duration_s *= tempo;
    for (UnitUse& u : m.desc.uses) u.at_s *= tempo;
    for (SyncDesc& sy : m.desc.sync)
      sy.phase_s = sy.phase_s * tempo + jitter(rng, s * opt.phase_jitter_s);

    // Resolve units from the mutated copies first, then the database.
    Database merged = m.units;
    for (const UnitDesc& u : db.units)
      if (!merged.find_unit(u.name)) merged.units.push_back(u);
    Result<Action> built = build_action(merged, m.desc);
    if (!built.ok()) continue;
    VariationOptions vo = opt.variation;
    vo.strength *= s;
    vo.locomotion = desc.locomotion;
    VariationReport vr;
    Result<Action> varied =
        vary(*built, hash_mix({seed, static_cast<std::uint64_t>(attempt)}), vo, &vr);
    if (!varied.ok() || skate(*varied) > skate_limit) continue;
    m.records.push_back({fmt::format(
        "variation: {} idle actionlets, {} weight shifts, {} steps, {} gestures, {} turning "
        "points moved",
        vr.idle_actionlets, vr.weight_shifts, vr.steps, vr.gestures, vr.moved_points)});
    m.action = std::move(varied).value();
    return m;
  }
  Mutated m;
  m.desc = desc;
  m.action = std::move(authored).value();
  m.attempts = total_attempts;
  m.records.push_back({"every draw left the joint limits: authored action kept"});
  return m;
}

}  // namespace farm::sim
