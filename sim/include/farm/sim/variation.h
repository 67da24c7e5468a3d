#pragma once
/// \file
/// The living body: the variation mutation adds to a built action so that no two clips, cycles or
/// executions are the same and no part of the body is ever frozen (sim/README.md, "Variation").
/// Three passes, each keeping every actionlet whole and valid (Eq. 4–5: zero velocity at both
/// ends, monotone between them), C0/C1 at every junction and every joint limit:
/// - idle motion: a silence of a DOF or pelvis channel (a part of the body the action does not
///   use, or a pause) becomes a chain of small actionlets around the held value that returns to
///   it where the silence ends (breathing-scale trunk sway, head motion, soft knees, arms that
///   hang and drift, weight on one hip then the other);
/// - weight shifts and steps: where both legs and the pelvis are at rest, the weight moves from
///   one foot to the other and back (both hips ab/adduct together, the pelvis drops on the
///   unloaded side, whose knee softens), so the pelvis sways over the feet as a standing person's
///   does; some of these events are a small repositioning step instead (one foot forward or
///   back, the other beside it: the body moves 0.1–0.25 m);
/// - heading drift: the heading wanders instead of staying exactly constant (in locomotion a
///   "straight" walk curves; standing, the body turns a little on its feet);
/// - turning points: the value and the time of every junction between two whole actionlets or
///   silences moves by a small random amount, so every cycle of a periodic unit and every
///   execution of an actionlet differs (amplitude and timing jitter per actionlet).
/// Segments that are not whole actionlets or silences (transitions, blends, cut pieces) and the
/// root's translation are never changed.

#include <cstdint>

#include <farm/base/result.h>
#include <farm/sim/action.h>

namespace farm::sim {

/// How much variation to add. Every amount is scaled by `strength`.
struct VariationOptions {
  double strength = 1.0;            ///< [0, 1]; 0 returns the action unchanged
  double idle_scale = 1.0;          ///< multiplies the idle amplitudes (idle_amplitude_deg), [0, 3]
  double idle_min_hold_s = 0.6;     ///< silences at least this long get idle motion, [0.3, 60]
  double extreme_jitter = 0.1;      ///< relative jitter of a turning point's value, [0, 0.3]
  double extreme_jitter_deg = 1.0;  ///< plus this much absolute jitter (deg), [0, 5]
  double timing_jitter = 0.06;      ///< relative jitter of a turning point's time, [0, 0.3]
  double heading_drift_deg = 8.0;   ///< amplitude of the heading's wander in locomotion, [0, 30]
  double standing_turn_deg = 10.0;  ///< amplitude of the heading's wander otherwise, [0, 30]
  double weight_shift_deg = 4.0;    ///< largest hip ab/adduction of a weight shift, [0, 10]
  double step_probability = 0.35;   ///< share of those events that are a step instead, [0, 1]
  double step_deg = 7.0;  ///< largest hip flexion of a repositioning step, [0, 15] (~0.2 m)
  double gesture_probability = 0.4;  ///< chance that an arm left at rest gestures, [0, 1]
  bool locomotion = false;           ///< the action travels (heading_drift_deg applies)
};

/// Counts of what vary() changed.
struct VariationReport {
  int idle_actionlets = 0;  ///< actionlets added in place of silences
  int weight_shifts = 0;    ///< weight shifts added
  int steps = 0;            ///< repositioning steps added
  int gestures = 0;         ///< gestures of an arm the action leaves at rest
  int moved_points = 0;     ///< turning points whose value or time moved
};

/// Amplitude (deg) of the idle motion of channel c (a DOF 0..21 or a pelvis channel); 0 for the
/// root's translation and heading.
double idle_amplitude_deg(int channel);

/// Adds the variation to `action`. Every draw comes from
/// Pcg32(hash_mix(seed, Stream::kMotion, kVariationStream, pass, channel)) (the weight shifts,
/// which move several channels together, from pass 2 and channel 0; a resting arm's gestures
/// from pass 3 and channel 0; a leg's knee and ankle
/// jitter from its hip flexion's channel, so the three turn together; a leg that moves in step
/// with the other — the same silences and actionlets at the same times, as in a squat or a
/// jump — draws from the left leg's channels, so both legs keep moving together), so a channel's
/// idle motion and jitter do not depend on any other channel's draws and the same seed gives
/// bit-identical output.
/// Fails on options out of range; never returns an action outside the joint limits (checked).
Result<Action> vary(const Action& action, std::uint64_t seed, const VariationOptions& options,
                    VariationReport* report = nullptr);

/// The sub-stream tag of vary()'s draws inside Stream::kMotion.
inline constexpr std::uint64_t kVariationStream = 0x76617279;  // "vary"

}  // namespace farm::sim
