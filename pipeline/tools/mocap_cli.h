#pragma once
// The motion-capture part of the actionfarm command line: `actionfarm import-bvh` and the
// `motion --from-bvh / --source captured / --captured` options (formats: sim/README.md, "Motion
// capture"). Errors are one line on stderr and exit code 2, like the rest of the CLI.

#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include <farm/base/result.h>
#include <farm/sim/database.h>

namespace farm::mocap_cli {

/// Options shared by import-bvh and motion --from-bvh: how the capture (.bvh, or .amc with its
/// .asf) is read and cut.
struct CaptureArgs {
  std::string map =
      "auto";            ///< auto, a built-in map name (cmu, daz, acclaim, actionfarm) or a file
  double scale_m = 0.0;  ///< metres per unit; 0 detects it (BVH) or takes the ASF's units
  std::string tpose = "auto";  ///< first frame of a BVH: auto, skip, keep
  std::string asf;             ///< the ASF skeleton of an .amc; empty = found beside it
  double amc_fps = 120.0;      ///< frame rate of an .amc (AMC files state none)
  double cutoff_hz = 6.0;
  double dead_band_deg = 2.0;
  std::string span;  ///< "BEGIN:END" seconds of the capture to keep; empty = all of it
};

/// `actionfarm import-bvh FILE --map … --action NAME --out FILE.json`.
struct ImportArgs {
  std::string file;
  std::string action;
  std::string out;
  std::string prefix;  ///< unit name prefix; default "<action>_<map>"
  bool verbose = false;
  CaptureArgs capture;
};

/// Adds the import-bvh subcommand to `app`; the returned subcommand tells whether it was chosen.
CLI::App* add_import_bvh(CLI::App& app, ImportArgs& args);
/// Runs import-bvh: 0 on success, 2 on bad input (one line on stderr, nothing written).
int run_import_bvh(const ImportArgs& args);

/// The motion subcommand's capture options.
struct MotionArgs {
  std::string source = "authored";  ///< where --action is looked up: authored or captured
  /// Captured database file or directory; empty = the captured units compiled into the binary
  /// (assets/actions/captured/*.json at build time).
  std::string captured;
  std::string from_bvh;  ///< retarget and fit this capture (.bvh or .amc) instead of simulating
  CaptureArgs capture;
};

/// Adds --source, --captured, --from-bvh and the capture options to the motion subcommand.
void add_motion_options(CLI::App& motion, MotionArgs& args);

/// The database `motion` should use: nullopt when no captured database is involved (use
/// `authored`); else the captured units merged with the authored ones (so that mutation draws
/// velocity functions from both) and the actions of --source. Errors name the flag and the path.
Result<std::optional<sim::Database>> motion_database(const MotionArgs& args,
                                                     const sim::Database& authored);

/// Outputs of motion --from-bvh (paths may be empty).
struct FromBvhOutputs {
  std::string json, bvh, plot, sheet;
  std::vector<int> plot_dofs;  ///< DOFs to compare (empty: hips and knees)
};

/// motion --from-bvh: the retargeted capture as a motion JSON / BVH (with the fitted actionlets as
/// its segments), a PNG comparing captured and re-synthesised angles and a stick-figure contact
/// sheet of the retargeted capture. Returns the exit code.
int run_from_bvh(const MotionArgs& args, const FromBvhOutputs& out);

}  // namespace farm::mocap_cli
