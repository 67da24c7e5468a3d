#pragma once
/// \file
/// The action database (authored data): reusable action units — joint actions, limb actions and
/// joint-group actions — and the vocabulary of actions built from them with synchronisation rules.
/// Stored as versioned JSON under assets/actions/ (format in sim/README.md). `build_action` is the
/// builder that validates an authored action and compiles it into an `Action`.

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <farm/base/result.h>
#include <farm/sim/action.h>
#include <farm/sim/profile.h>

namespace farm::sim {

/// Current database format version; files with another major version are refused.
inline constexpr int kDatabaseVersion = 1;

/// An authored actionlet or silence.
struct SegmentDesc {
  SegmentKind kind = SegmentKind::kSilence;  ///< kActionlet or kSilence
  double duration_s = 0.0;                   ///< > 0
  double amplitude = 0.0;                    ///< signed, deg (m for root translation)
  double T = 0.5;                            ///< 0 < T < 1
  Shape shape = Shape::kHalfSine;
};

/// The joint action of one channel inside a unit.
struct ChannelDesc {
  int channel = 0;     ///< 0..21 DOF, 22..25 root channel
  double start = 0.0;  ///< value at the unit's start
  std::vector<SegmentDesc> segments;
};

/// Kind of action unit.
enum class UnitType { kJoint, kLimb, kGroup };
std::string_view unit_type_name(UnitType t);

/// A reusable action unit.
struct UnitDesc {
  std::string name;
  UnitType type = UnitType::kJoint;
  bool periodic = false;  ///< segments describe one cycle, repeated for the whole action
  std::vector<ChannelDesc> channels;
  std::string context;  ///< "file: units[i]" for error messages
  /// Length of the unit (the longest channel), seconds.
  [[nodiscard]] double duration_s() const;
};

/// Placement of a unit in an action.
struct UnitUse {
  std::string unit;
  double at_s = 0.0;    ///< start time in the action (for a periodic unit: time of phase 0)
  bool mirror = false;  ///< apply to the other side (l_* ↔ r_*), lateral root channels negated
  double scale = 1.0;   ///< amplitude scale (start values and amplitudes), 0 < scale
};

/// Synchronisation rule (paper Eq. 6–7): follower(t) = gain · leader(sh · t + phase_s) + offset.
/// Follower and leader are DOF names or DOF groups of equal size ("r_leg" ← "l_leg").
struct SyncDesc {
  std::string follower;
  std::string leader;
  double sh = 1.0;
  double phase_s = 0.0;
  double gain = 1.0;
  double offset_deg = 0.0;
};

/// An authored action of the vocabulary.
struct ActionDesc {
  std::string name;
  std::string description;
  double duration_s = 0.0;
  bool locomotion =
      false;  ///< the action travels through space (informational, listed by `actions`)
  /// Chance that a mutated performer does the action with the other side of the body, [0, 1];
  /// < 0 (absent from the file): MutationOptions::mirror_probability.
  double mirror_probability = -1.0;
  std::array<double, kDofCount> pose{};  ///< rest angle of every DOF not driven by a unit
  std::vector<UnitUse> uses;
  std::vector<SyncDesc> sync;
  std::string context;
};

/// A loaded database: units and actions from one or more files.
struct Database {
  std::vector<UnitDesc> units;
  std::vector<ActionDesc> actions;

  [[nodiscard]] const UnitDesc* find_unit(std::string_view name) const;
  [[nodiscard]] const ActionDesc* find_action(std::string_view name) const;
  /// Names of all actions, in file order.
  [[nodiscard]] std::vector<std::string> action_names() const;
};

/// Parses one database file's JSON text; `source` names it in errors. Every key is consumed or
/// is an error; values are range-checked (durations > 0, 0 < T < 1, joint limits).
Result<Database> parse_database(std::string_view json_text, std::string_view source);
/// Loads a file, or every *.json in a directory (sorted by name) merged into one database.
/// Duplicate unit or action names are errors.
Result<Database> load_database(const std::filesystem::path& path);

/// Validates `desc` against `db` and compiles it into a continuous Action: units are placed,
/// synchronisation rules applied, continuity (C0) between successive units of one channel and
/// joint limits checked. Errors name the action, the unit, the DOF and the value.
Result<Action> build_action(const Database& db, const ActionDesc& desc);

/// The database compiled into the actionfarm binary (assets/actions/vocabulary.json).
const Database& builtin_database();

/// The captured action units compiled into the binary: every assets/actions/captured/*.json at
/// build time (CMU motion capture, assets/actions/captured/README.md), merged in file-name order;
/// empty when the build had none. Parsed once, on first use; thread-safe.
const Database& builtin_captured_database();

}  // namespace farm::sim
