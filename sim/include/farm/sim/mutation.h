#pragma once
/// \file
/// Mutation (paper §4): unlimited variations of an authored action, both ways the paper names —
/// swapping an actionlet's velocity function for that of another actionlet of the same type from
/// the database, and perturbing the velocity-function parameters (T, amplitude, duration/tempo,
/// synchronisation phase) — always inside the joint limits, and bit-identical for the same seed.

#include <cstdint>
#include <string>
#include <vector>

#include <farm/base/result.h>
#include <farm/sim/database.h>
#include <farm/sim/variation.h>

namespace farm::sim {

/// How strongly to mutate. Every jitter is a uniform draw in ±(strength · value).
struct MutationOptions {
  double strength = 1.0;          ///< global scale in [0, 1]; 0 reproduces the authored action
  double T_jitter = 0.15;         ///< absolute jitter of T (kept inside [0.1, 0.9])
  double amplitude_jitter = 0.2;  ///< relative jitter of each channel's amplitudes
  double tempo_jitter = 0.12;     ///< relative jitter of the action's tempo (all durations)
  double phase_jitter_s = 0.04;   ///< jitter of synchronisation phases, seconds
  double swap_probability = 0.3;  ///< chance that an actionlet takes another's velocity function
  int max_attempts = 32;          ///< redraws before the perturbation is halved
  /// Performer style: posture offsets of the DOFs the action leaves at rest (soft knees, trunk
  /// lean, head, arm carry), drawn once per clip; scaled by strength. 0 disables.
  double posture_scale = 1.0;  ///< [0, 2]
  /// Chance that the performer does the action with the other hand / leg (the whole action is
  /// mirrored: left-handed waves, kicks, punches; turns to the other side), [0, 1]. An action's
  /// own `mirror_probability` (ActionDesc) replaces it for that action.
  double mirror_probability = 0.12;
  /// Idle motion, heading drift and per-actionlet jitter (variation.h); its strength is
  /// multiplied by `strength`.
  VariationOptions variation;
};

/// One change mutation made (for the motion JSON and for tests).
struct MutationRecord {
  std::string what;  ///< e.g. "units[walk_leg].l_knee.flexion.segments[2].T 0.50 -> 0.43"
};

/// A mutated action and what changed.
struct Mutated {
  ActionDesc desc;  ///< the mutated authored action
  Database units;   ///< mutated copies of the units it uses (same names)
  Action action;    ///< built and limit-checked
  std::vector<MutationRecord> records;
  int attempts = 0;  ///< draws needed to stay inside the joint limits
};

/// Mutates `desc` (whose units come from `db`) with all draws from Pcg32(hash_mix(seed, attempt)),
/// stream Stream::kMotion. Fails only when `desc` itself does not build or options are out of
/// range.
Result<Mutated> mutate(const Database& db, const ActionDesc& desc, std::uint64_t seed,
                       const MutationOptions& options = {});

}  // namespace farm::sim
