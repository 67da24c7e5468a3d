#include <farm/sim/variation.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include <fmt/format.h>

#include <farm/base/rng.h>

namespace farm::sim {
namespace {

constexpr int kTilt = kDofCount + static_cast<int>(RootChannel::kTilt);
constexpr int kYaw = kDofCount + static_cast<int>(RootChannel::kYaw);

// Idle amplitudes (deg) in DOF order y0..y21: the size of the sway a relaxed standing person
// shows over a few seconds (trunk and pelvis a few degrees, head and hanging arms a few, knees
// that soften and straighten; Winter, "Human balance and posture control during standing and
// walking", Gait & Posture 1995: quiet-stance sway of a few centimetres at the hip).
constexpr std::array<double, kDofCount> kIdleDeg{
    1.5, 3.0, 3.0,             // vl5 flexion, lateral, rotation
    3.0, 2.0, 3.0,             // l_shoulder flexion, abduction, rotation
    3.0,                       // skullbase flexion
    4.0,                       // l_elbow
    3.0, 2.0, 3.0, 4.0,        // r_shoulder ×3, r_elbow
    1.5, 1.2, 1.5, 4.0, 1.5,   // l_hip flexion, abduction, rotation, l_knee, l_ankle
    1.5, 1.2, 1.5, 4.0, 1.5};  // right leg
constexpr std::array<double, 3> kIdlePelvisDeg{3.0, 2.5, 4.0};  // tilt, obliquity, rotation

void limits_of(int c, double& lo, double& hi) {
  if (c < kDofCount) {
    lo = dofs()[c].min_deg;
    hi = dofs()[c].max_deg;
  } else if (c >= kTilt) {
    hi = kPelvisLimitsDeg[static_cast<std::size_t>(c - kTilt)];
    lo = -hi;
  } else {
    lo = -1e18;
    hi = 1e18;
  }
}

// A silence holding v over [b, e] (T < 0), or an actionlet from `from` to `to` with shape T,
// labelled like `like`.
Segment piece_segment(double b, double e, double from, double to, double T, const Segment& like) {
  Segment s;
  s.kind = T < 0 ? SegmentKind::kSilence : SegmentKind::kActionlet;
  s.begin_s = b;
  s.end_s = e;
  s.piece.kind = T < 0 ? PieceKind::kHold : PieceKind::kProfile;
  s.piece.t0 = b;
  s.piece.t1 = e;
  s.piece.start = from;
  if (T >= 0) {
    s.piece.amplitude = to - from;
    s.piece.shape = Shape::kHalfSine;
    s.piece.T = T;
  }
  s.unit = like.unit;
  s.action = like.action;
  return s;
}
Segment silence(double b, double e, double v, const Segment& like) {
  return piece_segment(b, e, v, v, -1.0, like);
}
Segment actionlet(double b, double e, double from, double to, double T, const Segment& like) {
  return piece_segment(b, e, from, to, T, like);
}
// From `from` to `to` over [b, e]: an actionlet with shape T, or a silence where they are equal.
Segment move_or_hold(double b, double e, double from, double to, double T, const Segment& like) {
  return std::abs(to - from) < 1e-9 ? silence(b, e, from, like)
                                    : actionlet(b, e, from, to, T, like);
}

// Share of the turning-point jitter that a locomotion action's channels take (pass 5).
constexpr double kGaitJitter = 0.3;

// A step's pieces keep their values and times: each landing has both feet flat only as drawn.
constexpr std::string_view kStepUnit = "step";

bool editable(const Segment& s) {
  if (s.unit == kStepUnit) return false;
  if (s.kind == SegmentKind::kSilence) return s.piece.kind == PieceKind::kHold;
  return s.is_whole_actionlet() && s.piece.kind == PieceKind::kProfile;
}

// Idle motion in place of the silence `hold`: holds and small actionlets around its value,
// returning to it at the end unless `free_end` (the silence ends the channel).
void idle_chain(const Segment& hold, bool free_end, double sigma, double lo, double hi,
                double pause_scale, Pcg32& rng, std::vector<Segment>& out, int& count) {
  const double b = hold.begin_s, e = hold.end_s, v = hold.piece.start;
  const std::string unit = hold.unit.empty() ? "idle" : hold.unit + "@idle";
  Segment like = hold;
  like.unit = unit;
  double t = b, cur = v;
  auto push_hold = [&](double t1) {
    if (t1 > t) out.push_back(silence(t, t1, cur, like));
    t = std::max(t, t1);
  };
  auto push_move = [&](double t1, double target) {
    out.push_back(actionlet(t, t1, cur, target, rng.uniform(0.35, 0.65), like));
    cur = target;
    t = t1;
    ++count;
  };
  constexpr double kReturnS = 0.6;  // time kept for the way back
  for (;;) {
    const double h = pause_scale * rng.uniform(0.05, 0.6);
    const double d = rng.uniform(0.5, 1.4);
    if (t + h + d + (free_end ? 0.0 : kReturnS) > e) break;
    const double target = std::clamp(v + sigma * rng.uniform(-1.0, 1.0), lo, hi);
    if (std::abs(target - cur) < 0.05) {
      push_hold(t + h + d);
      continue;
    }
    push_hold(t + h);
    push_move(t + d, target);
  }
  if (!free_end && cur != v) {
    const double d = std::min(e - t, rng.uniform(kReturnS, 1.0));
    push_hold(e - d);
    push_move(e, v);
  }
  push_hold(e);
}

// Moves the value and time of every junction inside runs of whole actionlets and silences.
void jitter_points(std::vector<Segment>& segs, double duration, double rel_value, double abs_value,
                   double rel_time, double lo, double hi, Pcg32& rng, int& moved) {
  std::size_t i = 0;
  while (i < segs.size()) {
    if (!editable(segs[i])) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < segs.size() && editable(segs[j])) ++j;
    // Run [i, j): boundaries k = 0..n at times tk, values vk.
    const std::size_t n = j - i;
    std::vector<double> tk(n + 1), vk(n + 1);
    for (std::size_t k = 0; k < n; ++k) {
      tk[k] = segs[i + k].begin_s;
      vk[k] = segs[i + k].piece.start;
    }
    tk[n] = segs[j - 1].end_s;
    vk[n] = segs[j - 1].piece.start + segs[j - 1].piece.amplitude;
    const bool free_end = j == segs.size() && std::abs(tk[n] - duration) < 1e-9;
    auto amp = [&](std::size_t k) {  // |amplitude| of segment k of the run (0 for silences)
      return std::abs(segs[i + k].piece.amplitude);
    };
    auto is_silence = [&](std::size_t k) { return segs[i + k].kind == SegmentKind::kSilence; };
    // Values: a boundary joined to the next by a silence shares its value, so groups of
    // boundaries move together; the first group is fixed, the last too unless the run ends the
    // channel. Each move is at most 0.3 of the smaller adjacent actionlet, so every actionlet
    // keeps its direction and at least 0.4 of its amplitude.
    std::vector<double> nv = vk;
    std::size_t k = 0;
    while (k <= n) {
      std::size_t g = k;
      while (g < n && is_silence(g)) ++g;  // boundaries k..g share a value
      const bool fixed = k == 0 || (g == n && !free_end);
      if (!fixed) {
        double adj_min = 1e300, adj_max = 0;
        if (k > 0) {
          adj_min = std::min(adj_min, amp(k - 1));
          adj_max = std::max(adj_max, amp(k - 1));
        }
        if (g < n) {
          adj_min = std::min(adj_min, amp(g));
          adj_max = std::max(adj_max, amp(g));
        }
        double d = rng.uniform(-1.0, 1.0) * (rel_value * adj_max + abs_value);
        d = std::clamp(d, -0.3 * adj_min, 0.3 * adj_min);
        const double v = std::clamp(vk[k] + d, lo, hi);
        if (v != vk[k]) ++moved;
        for (std::size_t q = k; q <= g; ++q) nv[q] = v;
      }
      k = g + 1;
    }
    // Times: interior boundaries move by at most rel_time (≤ 0.3) of the shorter neighbour.
    std::vector<double> nt = tk;
    for (std::size_t q = 1; q < n; ++q) {
      const double room = std::min(tk[q] - tk[q - 1], tk[q + 1] - tk[q]);
      nt[q] = tk[q] + rel_time * room * rng.uniform(-1.0, 1.0);
    }
    for (std::size_t q = 0; q < n; ++q) {
      const Segment& old = segs[i + q];
      segs[i + q] = old.kind == SegmentKind::kSilence
                        ? silence(nt[q], nt[q + 1], nv[q], old)
                        : actionlet(nt[q], nt[q + 1], nv[q], nv[q + 1], old.piece.T, old);
      segs[i + q].piece.shape = old.piece.shape;
    }
    i = j;
  }
}

// True when the channel is one silence over the whole action (a part of the body at rest).
bool resting(const Channel& ch) {
  return ch.segments.size() == 1 && ch.segments[0].kind == SegmentKind::kSilence &&
         ch.segments[0].piece.kind == PieceKind::kHold;
}

// Weight shifts and repositioning steps over [0, duration] on legs that rest. A weight shift: the
// pelvis drops on the unloaded side by 0.6·a, the hips ab/adduct together by 1.6·a (the list and
// a sideways lean of a; the feet stay planted, so the root solve moves the pelvis over the
// loaded foot) and the unloaded knee bends by 3–12° (where both hips' ab/adduction, both knees
// and the pelvis's obliquity rest). A step (where both hips' flexion, both knees and both ankles
// rest; each event with probability step_probability): one foot lifts flat (hip and knee flex by
// 14–20° and twice that, the ankle keeping the sole level) and swings to land ±a of hip flexion
// ahead or behind while the stance hip extends by a, so the pelvis travels over the stance foot;
// then the other foot swings up beside it while the first hip returns, carrying the pelvis over.
// The body ends standing ~2·leg·sin a (0.1–0.25 m) from where it began; every knee/hip/ankle
// pair keeps ankle = knee − hip flexion at each landing, so both feet are flat on the ground.
int add_weight_shifts(Action& out, double amplitude_deg, double step_probability, double step_deg,
                      Pcg32& rng, int& steps_added) {
  const int lhip = find_dof("l_hip.abduction"), rhip = find_dof("r_hip.abduction");
  const int lknee = find_dof("l_knee.flexion"), rknee = find_dof("r_knee.flexion");
  const int obl = kDofCount + static_cast<int>(RootChannel::kObliquity);
  const int lflex = find_dof("l_hip.flexion"), rflex = find_dof("r_hip.flexion");
  const int lankle = find_dof("l_ankle.flexion"), rankle = find_dof("r_ankle.flexion");
  constexpr std::size_t kAll = 9;
  const std::array<int, kAll> chans{lhip, rhip, lknee, rknee, obl, lflex, rflex, lankle, rankle};
  // A shift needs both hips' ab/adduction, both knees and the obliquity at rest; a step both
  // hips' flexion, both knees and both ankles.
  constexpr std::array<bool, kAll> in_shift{true,  true,  true,  true, true,
                                            false, false, false, false};
  constexpr std::array<bool, kAll> in_step{false, false, true, true, false, true, true, true, true};
  bool can_shift = true, can_step = step_probability > 0 && step_deg > 0;
  for (std::size_t i = 0; i < kAll; ++i) {
    const bool r = resting(out.channel(chans[i]));
    if (in_shift[i]) can_shift = can_shift && r;
    if (in_step[i]) can_step = can_step && r;
  }
  if (!can_shift && !can_step) return 0;
  std::array<bool, kAll> active{};
  for (std::size_t i = 0; i < kAll; ++i)
    active[i] = (can_shift && in_shift[i]) || (can_step && in_step[i]);
  std::array<double, kAll> rest{}, lo{}, hi{};
  std::array<std::vector<Segment>, kAll> segs;
  for (std::size_t i = 0; i < kAll; ++i) {
    if (!active[i]) continue;
    rest[i] = out.channel(chans[i]).segments[0].piece.start;
    limits_of(chans[i], lo[i], hi[i]);
  }
  const Segment like = [&] {
    Segment s = out.channel(lhip).segments[0];
    s.unit = "weight_shift";
    return s;
  }();
  Segment step_like = like;
  step_like.unit = std::string(kStepUnit);
  const double end = out.duration_s;
  double t = rng.uniform(0.1, 0.8);
  int count = 0, steps = 0;
  std::array<double, kAll> cur = rest;
  auto hold_to = [&](double t1) {
    for (std::size_t i = 0; i < kAll; ++i)
      if (active[i] && t1 > t) segs[i].push_back(silence(t, t1, cur[i], like));
    t = std::max(t, t1);
  };
  // Channel i from its current value to v (clamped to its range) over [t0, t1]: an actionlet
  // labelled like `label`, or a silence where v is the current value.
  auto piece = [&](std::size_t i, double t0, double t1, double v, double T, const Segment& label) {
    v = std::clamp(v, lo[i], hi[i]);
    segs[i].push_back(move_or_hold(t0, t1, cur[i], v, T, label));
    cur[i] = v;
  };
  // Every active channel to its target over [t, t1], with one T (a weight shift).
  auto move_to = [&](double t1, const std::array<double, kAll>& target) {
    const double T = rng.uniform(0.4, 0.6);
    for (std::size_t i = 0; i < kAll; ++i)
      if (active[i]) piece(i, t, t1, target[i], T, like);
    t = t1;
  };
  // One half of a step over d seconds: leg `sw` (0 left, 1 right) lifts its foot (a quarter of
  // d: hip and knee flex as 1 : 2, so the foot rises 2–6 cm straight up), swings it to hip offset
  // `swing_to` from its rest while the other leg's hip goes to offset `stance_to` (half of d),
  // and sets it down straight (the last quarter). Every ankle keeps its foot level throughout
  // (ankle = knee − hip flexion, offsets from the rest pose), so the swing foot never brushes the
  // floor while it moves — the root solve's soft contact would drag the body after it — and both
  // feet land flat.
  auto step_half = [&](double d, std::size_t sw, double swing_to, double stance_to, double lift) {
    const std::size_t st = 1 - sw;
    const std::size_t hip_sw = 5 + sw, hip_st = 5 + st, knee_sw = 2 + sw, ankle_sw = 7 + sw,
                      ankle_st = 7 + st;
    const double t0 = t, ta = t + 0.25 * d, tb = t + 0.75 * d, t1 = t + d;
    const double from = cur[hip_sw] - rest[hip_sw];
    lift = std::min(lift, hi[ankle_sw] - rest[ankle_sw] + std::min(from, swing_to));
    const double T = rng.uniform(0.4, 0.6);
    // Lift.
    piece(hip_sw, t0, ta, rest[hip_sw] + from + lift, 0.5, step_like);
    piece(knee_sw, t0, ta, rest[knee_sw] + 2.0 * lift, 0.5, step_like);
    piece(ankle_sw, t0, ta, rest[ankle_sw] + lift - from, 0.5, step_like);
    piece(hip_st, t0, ta, cur[hip_st], 0.5, step_like);
    piece(ankle_st, t0, ta, cur[ankle_st], 0.5, step_like);
    // Swing, the body carried over the stance foot.
    piece(hip_sw, ta, tb, rest[hip_sw] + swing_to + lift, T, step_like);
    piece(knee_sw, ta, tb, cur[knee_sw], T, step_like);
    piece(ankle_sw, ta, tb, rest[ankle_sw] + lift - swing_to, T, step_like);
    piece(hip_st, ta, tb, rest[hip_st] + stance_to, T, step_like);
    piece(ankle_st, ta, tb, rest[ankle_st] - stance_to, T, step_like);
    // Set down.
    piece(hip_sw, tb, t1, rest[hip_sw] + swing_to, 0.5, step_like);
    piece(knee_sw, tb, t1, rest[knee_sw], 0.5, step_like);
    piece(ankle_sw, tb, t1, rest[ankle_sw] - swing_to, 0.5, step_like);
    piece(hip_st, tb, t1, cur[hip_st], 0.5, step_like);
    piece(ankle_st, tb, t1, cur[ankle_st], 0.5, step_like);
    for (std::size_t i = 0; i < kAll; ++i)
      if (active[i] && i != hip_sw && i != hip_st && i != ankle_st && i != knee_sw && i != ankle_sw)
        segs[i].push_back(silence(t0, t1, cur[i], step_like));
    t = t1;
  };
  for (;;) {
    if (can_step && rng.uniform() < step_probability) {
      const std::size_t lead = rng.uniform() < 0.5 ? 0 : 1;
      const double a = step_deg * rng.uniform(0.5, 1.0) * (rng.uniform() < 0.7 ? 1.0 : -1.0);
      const double first = rng.uniform(0.45, 0.65), pause = rng.uniform(0.0, 0.15),
                   second = rng.uniform(0.45, 0.65), lift_a = rng.uniform(14.0, 20.0),
                   lift_b = rng.uniform(14.0, 20.0);
      if (t + first + pause + second > end) break;
      step_half(first, lead, a, -a, lift_a);
      hold_to(t + pause);
      step_half(second, 1 - lead, 0.0, 0.0, lift_b);
      ++steps;
      hold_to(t + rng.uniform(0.3, 1.5));
      continue;
    }
    const double out_s = rng.uniform(0.5, 0.9), stay_s = rng.uniform(0.3, 1.2),
                 back_s = rng.uniform(0.5, 0.9);
    if (t + out_s + stay_s + back_s > end) break;
    if (!can_shift) {  // the pelvis's list is the action's: stand still as long instead
      hold_to(t + out_s + stay_s + back_s);
      continue;
    }
    const double side = rng.uniform() < 0.5 ? 1.0 : -1.0;  // +1: the weight goes to the right
    const double a = amplitude_deg * rng.uniform(0.5, 1.0);
    std::array<double, kAll> shifted = rest;
    // The hips also take up the pelvis's list, so that the feet stay where they are and the
    // pelvis moves sideways by about leg length × sin(a).
    shifted[0] += side * 1.6 * a;                         // l_hip.abduction
    shifted[1] -= side * 1.6 * a;                         // r_hip.abduction
    shifted[side > 0 ? 2 : 3] += rng.uniform(3.0, 12.0);  // the unloaded knee softens
    shifted[4] -= side * 0.6 * a;                         // its side of the pelvis drops
    move_to(t + out_s, shifted);
    hold_to(t + stay_s);
    move_to(t + back_s, rest);
    ++count;
    hold_to(t + rng.uniform(0.3, 1.5));
  }
  hold_to(end);
  steps_added += steps;
  if (count == 0 && steps == 0) return 0;
  for (std::size_t i = 0; i < kAll; ++i) {
    if (!active[i]) continue;
    // The last hold may have been cut at the end of the action.
    segs[i].back().end_s = end;
    segs[i].back().piece.t1 = end;
    out.channel(chans[i]).segments = std::move(segs[i]);
  }
  return count;
}

// Gestures of an arm the action leaves at rest (its shoulder's three DOFs and its elbow each one
// silence over the whole action), with probability `probability` per arm: from 0.1–0.9 s on,
// until the action ends, the arm rises forward and out (shoulder flexion +20–65°, abduction
// +5–30°, rotation −10–+25°, elbow +25–75°, over 0.35–0.7 s), the forearm beats 0–3 times
// (elbow ∓15–35° and back, 0.2–0.4 s each way: pointing, beckoning, talking with the hand),
// stays 0–0.4 s and comes back down (0.4–0.8 s), then rests 0.1–1.2 s. People who wave, point or
// call with one hand do not hold the other dead still: the dev set's one-handed waver moves the
// other wrist by 0.1–0.3 of stature per 1.2 s at 0.35–0.8 stature/s; a forest told our waves
// from real ones by the stillness of the free arm alone.
int add_arm_gestures(Action& out, double probability, Pcg32& rng) {
  int count = 0;
  const double end = out.duration_s;
  for (const char* side : {"l", "r"}) {
    const std::array<int, 4> arm{find_dof(fmt::format("{}_shoulder.flexion", side).c_str()),
                                 find_dof(fmt::format("{}_shoulder.abduction", side).c_str()),
                                 find_dof(fmt::format("{}_shoulder.rotation", side).c_str()),
                                 find_dof(fmt::format("{}_elbow.flexion", side).c_str())};
    const bool go = rng.uniform() < probability;
    if (!go || !std::all_of(arm.begin(), arm.end(), [&](int k) { return resting(out.channel(k)); }))
      continue;
    std::array<double, 4> rest{}, cur{}, lo{}, hi{};
    std::array<std::vector<Segment>, 4> segs;
    for (std::size_t i = 0; i < arm.size(); ++i) {
      rest[i] = cur[i] = out.channel(arm[i]).segments[0].piece.start;
      limits_of(arm[i], lo[i], hi[i]);
    }
    Segment like = out.channel(arm[0]).segments[0];
    like.unit = "gesture";
    double t = 0.0;
    auto hold_to = [&](double t1) {
      for (std::size_t i = 0; i < arm.size(); ++i)
        if (t1 > t) segs[i].push_back(silence(t, t1, cur[i], like));
      t = std::max(t, t1);
    };
    // Every channel to its target over [t, t + d] with one T (a silence where it stays).
    auto move_to = [&](double d, const std::array<double, 4>& target) {
      const double T = rng.uniform(0.35, 0.65);
      for (std::size_t i = 0; i < arm.size(); ++i) {
        const double v = std::clamp(target[i], lo[i], hi[i]);
        segs[i].push_back(move_or_hold(t, t + d, cur[i], v, T, like));
        cur[i] = v;
      }
      t += d;
    };
    hold_to(rng.uniform(0.1, 0.9));
    for (;;) {
      const std::array<double, 4> up{
          rest[0] + rng.uniform(20.0, 65.0), rest[1] + rng.uniform(5.0, 30.0),
          rest[2] + rng.uniform(-10.0, 25.0), rest[3] + rng.uniform(25.0, 75.0)};
      const double rise = rng.uniform(0.35, 0.7), stay = rng.uniform(0.0, 0.4),
                   down = rng.uniform(0.4, 0.8);
      const int beats = static_cast<int>(rng.below(4));
      const double beat_deg = rng.uniform(15.0, 35.0), beat_s = rng.uniform(0.2, 0.4);
      if (t + rise + 2.0 * beats * beat_s + stay + down > end) break;
      move_to(rise, up);
      for (int b = 0; b < beats; ++b) {
        std::array<double, 4> beat = cur;
        beat[3] = cur[3] - beat_deg;
        const double back = cur[3];
        move_to(beat_s, beat);
        beat[3] = back;
        move_to(beat_s, beat);
      }
      hold_to(t + stay);
      move_to(down, rest);
      ++count;
      hold_to(std::min(end, t + rng.uniform(0.1, 1.2)));
    }
    hold_to(end);
    if (segs[0].empty()) continue;
    for (std::size_t i = 0; i < arm.size(); ++i) {
      segs[i].back().end_s = end;
      segs[i].back().piece.t1 = end;
      out.channel(arm[i]).segments = std::move(segs[i]);
    }
  }
  return count;
}

// True when leg DOF `dof` moves in step with its mirror: the same silences and actionlets at the
// same times (a squat, a jump's dip and take-off: both feet planted). Such legs draw their idle
// motion and jitter from the left side's streams, so that they keep moving together. Drawn
// apart, one knee bends before the other, the root solve keeps the lower foot planted, the other
// lifts and the pelvis sways sideways (real squats sway 0.002–0.015 m).
bool in_step(const Action& a, int dof) {
  const int other = mirror_dof(dof);
  if (other == dof || dofs()[dof].name.find("_hip.") == std::string_view::npos) return false;
  const std::vector<Segment>& p = a.channel(dof).segments;
  const std::vector<Segment>& q = a.channel(other).segments;
  if (p.size() != q.size()) return false;
  bool moves = false;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p[i].kind != q[i].kind || std::abs(p[i].begin_s - q[i].begin_s) > 1e-6 ||
        std::abs(p[i].end_s - q[i].end_s) > 1e-6)
      return false;
    moves = moves || p[i].kind == SegmentKind::kActionlet;
  }
  return moves;
}

// The channels whose streams draw channel c's idle motion (pass 0) and turning-point jitter
// (pass 1): its own, except that a leg's knee and ankle jitter from their hip flexion's, and a
// leg whose hip flexion moves in step with the other leg's (in_step) takes the left leg's.
std::array<int, 2> stream_channels(const Action& a, int c) {
  if (c >= kDofCount) return {c, c};
  const int hip = leg_chain_hip(c);
  const int key = hip >= 0 ? hip : c;
  if (!in_step(a, hip >= 0 ? hip : c)) return {c, key};
  return {std::min(c, mirror_dof(c)), std::min(key, mirror_dof(key))};
}

}  // namespace

double idle_amplitude_deg(int channel) {
  if (channel >= 0 && channel < kDofCount) return kIdleDeg[static_cast<std::size_t>(channel)];
  if (channel >= kTilt && channel < kChannelCount)
    return kIdlePelvisDeg[static_cast<std::size_t>(channel - kTilt)];
  return 0.0;
}

Result<Action> vary(const Action& action, std::uint64_t seed, const VariationOptions& o,
                    VariationReport* report) {
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  if (!in(o.strength, 0, 1))
    return fail("variation.strength", fmt::format("{} is outside [0, 1]", o.strength));
  if (!in(o.idle_scale, 0, 3))
    return fail("variation.idle_scale", fmt::format("{} is outside [0, 3]", o.idle_scale));
  if (!in(o.idle_min_hold_s, 0.3, 60))
    return fail("variation.idle_min_hold_s",
                fmt::format("{} s is outside [0.3, 60] s", o.idle_min_hold_s));
  if (!in(o.extreme_jitter, 0, 0.3) || !in(o.extreme_jitter_deg, 0, 5) ||
      !in(o.timing_jitter, 0, 0.3) || !in(o.heading_drift_deg, 0, 30) ||
      !in(o.standing_turn_deg, 0, 30) || !in(o.weight_shift_deg, 0, 10) ||
      !in(o.step_probability, 0, 1) || !in(o.step_deg, 0, 15) || !in(o.gesture_probability, 0, 1))
    return fail("variation", "jitters outside their ranges (sim/README.md, \"Variation\")");
  if (Status d = check_duration(action.duration_s, action.name); !d.ok()) return d.error();
  VariationReport local;
  VariationReport& rep = report ? *report : local;
  rep = {};
  if (o.strength == 0.0) return action;

  Action out = action;
  const double s = o.strength;
  if (o.weight_shift_deg > 0) {
    Pcg32 rng(
        hash_mix({seed, static_cast<std::uint64_t>(Stream::kMotion), kVariationStream, 2, 0}));
    rep.weight_shifts = add_weight_shifts(out, s * o.weight_shift_deg, o.step_probability,
                                          s * o.step_deg, rng, rep.steps);
  }
  if (o.gesture_probability > 0) {
    Pcg32 rng(
        hash_mix({seed, static_cast<std::uint64_t>(Stream::kMotion), kVariationStream, 3, 0}));
    rep.gestures = add_arm_gestures(out, s * o.gesture_probability, rng);
  }
  for (int c = 0; c < kChannelCount; ++c) {
    const bool yaw = c == kYaw;
    const double sigma =
        yaw ? (o.locomotion ? o.heading_drift_deg : o.standing_turn_deg) : idle_amplitude_deg(c);
    const bool jitter = c < kDofCount || c >= kTilt;
    if (sigma == 0.0 && !jitter) continue;
    Channel& ch = out.channel(c);
    const std::array<int, 2> streams = stream_channels(action, c);
    double lo = 0, hi = 0;
    limits_of(c, lo, hi);
    if (sigma > 0.0) {
      Pcg32 rng(hash_mix({seed, static_cast<std::uint64_t>(Stream::kMotion), kVariationStream, 0,
                          static_cast<std::uint64_t>(streams[0])}));
      std::vector<Segment> segs;
      for (std::size_t i = 0; i < ch.segments.size(); ++i) {
        const Segment& g = ch.segments[i];
        const bool long_hold = g.kind == SegmentKind::kSilence &&
                               g.piece.kind == PieceKind::kHold &&
                               g.end_s - g.begin_s >= o.idle_min_hold_s;
        // The heading only wanders where the whole channel is one hold (a straight walk).
        if (long_hold && (!yaw || ch.segments.size() == 1)) {
          const bool free_end = i + 1 == ch.segments.size() || yaw;
          idle_chain(g, free_end, s * o.idle_scale * sigma, lo, hi, yaw ? 0.3 : 1.0, rng, segs,
                     rep.idle_actionlets);
        } else {
          segs.push_back(g);
        }
      }
      ch.segments = std::move(segs);
    }
    if (jitter) {
      // A leg's knee and ankle draw from their hip flexion's stream: where the three turn
      // together (a squat, a jump's dip) they move together and the planted foot stays flat;
      // legs that move in step draw one stream (stream_channels).
      Pcg32 rng(hash_mix({seed, static_cast<std::uint64_t>(Stream::kMotion), kVariationStream, 1,
                          static_cast<std::uint64_t>(streams[1])}));
      // A stride varies as little as real gait does (stride-to-stride variability of a few per
      // cent); its legs and pelvis jittered like a gesture's, every step surged the pelvis.
      const double g = o.locomotion ? kGaitJitter : 1.0;
      jitter_points(ch.segments, out.duration_s, g * s * o.extreme_jitter,
                    g * s * o.extreme_jitter_deg, g * s * o.timing_jitter, lo, hi, rng,
                    rep.moved_points);
    }
  }
  Status limits = check_limits(out, action.name);
  if (!limits.ok()) return limits.error();
  return out;
}

}  // namespace farm::sim
