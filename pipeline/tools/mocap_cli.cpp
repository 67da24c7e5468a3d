// actionfarm import-bvh and motion --from-bvh / --source captured (mocap_cli.h).

#include "mocap_cli.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include <farm/base/io.h>
#include <farm/pipeline/plot.h>
#include <farm/sim/bvh.h>
#include <farm/sim/clip.h>
#include <farm/sim/mocap.h>

#include "cli_common.h"

namespace farm::mocap_cli {
namespace {

namespace fs = std::filesystem;
using cli::check_writable;
using cli::kExitBadInput;
using cli::kExitOk;
using cli::report;

constexpr const char* kDefaultCaptured = "assets/actions/captured";

// ---------------------------------------------------------------------------------------------
// Reading, retargeting and fitting one BVH.

struct Captured {
  sim::BvhMotion motion;
  sim::BvhMap map;
  sim::Retargeted retargeted;
  sim::CaptureFit fit;
};

Result<sim::BvhMap> resolve_map(const std::string& name) {
  if (const sim::BvhMap* m = sim::builtin_bvh_map(name)) return *m;
  std::error_code ec;
  if (fs::is_regular_file(name, ec)) return sim::load_bvh_map(name);
  std::string known;
  for (std::string_view n : sim::builtin_bvh_map_names())
    known += fmt::format("{}{}", known.empty() ? "" : ", ", n);
  return fail("--map",
              fmt::format("'{}' is neither a built-in map ({}) nor a map file", name, known));
}

Status check_capture_args(const CaptureArgs& a) {
  if (!(a.scale_m >= 0) || !std::isfinite(a.scale_m))
    return fail("--scale", fmt::format("scale = {} m per unit must be > 0", a.scale_m));
  if (a.tpose != "auto" && a.tpose != "skip" && a.tpose != "keep")
    return fail("--tpose", fmt::format("'{}' is not auto, skip or keep", a.tpose));
  if (!(a.amc_fps > 0) || !std::isfinite(a.amc_fps))
    return fail("--amc-fps", fmt::format("fps = {} must be > 0", a.amc_fps));
  return Ok{};
}

// "BEGIN:END" in seconds.
Result<std::pair<double, double>> parse_span(const std::string& text) {
  const std::size_t colon = text.find(':');
  auto number = [](const std::string& t, double& out) {
    if (t.empty()) return false;
    char* end = nullptr;
    out = std::strtod(t.c_str(), &end);
    return end == t.c_str() + t.size() && std::isfinite(out);
  };
  double a = 0, b = 0;
  if (colon == std::string::npos || !number(text.substr(0, colon), a) ||
      !number(text.substr(colon + 1), b))
    return fail("--span", fmt::format("'{}' is not BEGIN:END in seconds (e.g. 1.09:3.66)", text));
  if (!(a >= 0 && b > a)) return fail("--span", fmt::format("'{}': need 0 ≤ BEGIN < END", text));
  return std::pair{a, b};
}

bool is_amc(const std::string& file) {
  std::string ext = fs::path(file).extension().string();
  for (char& ch : ext)
    if (ch >= 'A' && ch <= 'Z') ch = static_cast<char>(ch - 'A' + 'a');
  return ext == ".amc";
}

Result<Captured> capture(const std::string& file, const CaptureArgs& a, const std::string& action) {
  if (Status s = check_capture_args(a); !s.ok()) return s.error();
  std::optional<sim::BvhMap> named;
  if (a.map != "auto") {
    Result<sim::BvhMap> map = resolve_map(a.map);
    if (!map.ok()) return map.error();
    named = std::move(map).value();
  }
  if (!a.asf.empty() && !is_amc(file))
    return fail("--asf",
                fmt::format("'{}' is a skeleton for an .amc file; {} is not one", a.asf, file));
  sim::CaptureReadOptions ro;
  ro.bvh.scale_m = a.scale_m;
  ro.bvh.first_frame = a.tpose == "skip"   ? sim::FirstFrame::kSkip
                       : a.tpose == "keep" ? sim::FirstFrame::kKeep
                                           : sim::FirstFrame::kAuto;
  ro.asf.scale_m = a.scale_m;
  ro.asf.fps = a.amc_fps;
  ro.asf_path = a.asf;
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return fail(file, "no such file (the capture to import)");
  std::optional<std::pair<double, double>> span;
  if (!a.span.empty()) {
    Result<std::pair<double, double>> s = parse_span(a.span);
    if (!s.ok()) return s.error();
    span = *s;
  }
  Result<sim::BvhMotion> motion = sim::read_capture(file, ro);
  if (!motion.ok()) return motion.error();
  if (span) {
    motion = sim::cut_capture(*motion, span->first, span->second);
    if (!motion.ok()) return fail("--span", motion.error().what());
  }
  Result<sim::BvhMap> map = named ? Result<sim::BvhMap>(*named) : sim::auto_bvh_map(*motion);
  if (!map.ok()) return map.error();
  Result<sim::Retargeted> rt = sim::retarget(*motion, *map, action);
  if (!rt.ok()) return rt.error();
  sim::SegmentOptions so;
  so.cutoff_hz = a.cutoff_hz;
  so.dead_band_deg = a.dead_band_deg;
  Result<sim::CaptureFit> fit = sim::segment_and_fit(rt->clip, so);
  if (!fit.ok()) return fit.error();
  if (Status s = sim::fit_root_travel(rt->clip, *fit, so); !s.ok()) return s.error();
  return Captured{std::move(motion).value(), std::move(map).value(), std::move(rt).value(),
                  std::move(fit).value()};
}

std::string summary(const std::string& file, const Captured& c) {
  return fmt::format(
      "{}: {} frames at {:g} fps{}, {} ({:.5g} m/unit), stature {:.2f} m, map '{}'; {} actionlets; "
      "re-synthesis RMS {:.2f} deg ({:.2f} deg over the legs); {} samples clamped into range; "
      "flight {:.2f} m (compiled pelvis rise {:.2f} m); travel {:.2f} m captured, {:.2f} m from "
      "the feet, {:.2f} m compiled (path RMS {:.3f} m)",
      file, c.motion.frames, c.motion.fps,
      c.motion.skipped_first_frame ? " (inserted T-pose skipped)" : "", c.motion.unit,
      c.motion.scale_m, c.retargeted.report.height_m, c.map.name, c.fit.actionlet_count(),
      c.fit.rms_deg, c.fit.legs_rms_deg, c.retargeted.report.clamped_total,
      c.fit.travel.flight_max_m, c.fit.travel.rise_m, c.fit.travel.captured_m,
      c.fit.travel.solved_m, c.fit.travel.compiled_m, c.fit.travel.compiled_rms_m);
}

void add_capture_options(CLI::App& cmd, CaptureArgs& a) {
  cmd.add_option("--map", a.map,
                 "Name map: auto (the built-in map that fits, else inferred from the hierarchy), "
                 "cmu, daz, acclaim, actionfarm or a map JSON file")
      ->capture_default_str();
  cmd.add_option("--scale", a.scale_m,
                 "Metres per file unit (default: BVH detected from the height, ASF from :units)");
  cmd.add_option("--tpose", a.tpose, "Inserted T-pose first frame of a BVH: auto, skip or keep")
      ->capture_default_str();
  cmd.add_option("--asf", a.asf,
                 "ASF skeleton of an .amc file (default: NN.asf, HDM_xx.asf or the only .asf "
                 "beside it)");
  cmd.add_option("--amc-fps", a.amc_fps, "Frame rate of an .amc file (AMC states none)")
      ->capture_default_str();
  cmd.add_option("--cutoff", a.cutoff_hz, "Zero-phase low-pass cutoff for segmentation, Hz")
      ->capture_default_str();
  cmd.add_option("--dead-band", a.dead_band_deg,
                 "Smallest reversal that starts a new actionlet, degrees")
      ->capture_default_str();
  cmd.add_option("--span", a.span,
                 "BEGIN:END seconds of the capture to keep (after a skipped T-pose), e.g. "
                 "1.09:3.66");
}

bool valid_name(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_')) return false;
  return true;
}

Result<sim::Database> load_captured(const std::string& flag, const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    return fail(flag, fmt::format("'{}' does not exist; write a captured database with "
                                  "`actionfarm import-bvh FILE.bvh --map cmu --action NAME --out "
                                  "{}/NAME_cmu.json`",
                                  path, kDefaultCaptured));
  return sim::load_database(path);
}

}  // namespace

CLI::App* add_import_bvh(CLI::App& app, ImportArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "import-bvh",
      "Read a motion capture (BVH, or ASF/AMC), retarget it onto the 22-DOF model, cut every DOF "
      "into "
      "actionlets at its zero-velocity points, fit Eq. 1 and write them as action units");
  cmd->add_option("file", a.file, "Capture file: .bvh, or .amc (with --asf or its .asf beside it)")
      ->required();
  cmd->add_option("--action", a.action, "Name of the captured action (e.g. walk)")->required();
  cmd->add_option("--out", a.out, "Action database JSON to write")->required();
  cmd->add_option("--prefix", a.prefix, "Unit name prefix (default: <action>_<map>)");
  cmd->add_flag("--verbose", a.verbose, "Print every DOF's actionlets and fit errors");
  add_capture_options(*cmd, a.capture);
  return cmd;
}

int run_import_bvh(const ImportArgs& a) {
  if (!valid_name(a.action))
    return report(
        fail("--action", fmt::format("'{}' must be lower-case letters, digits and '_'", a.action)));
  if (!a.prefix.empty() && !valid_name(a.prefix))
    return report(
        fail("--prefix", fmt::format("'{}' must be lower-case letters, digits and '_'", a.prefix)));
  if (Status s = check_writable("--out", a.out); !s.ok()) return report(s.error());
  Result<Captured> c = capture(a.file, a.capture, a.action);
  if (!c.ok()) return report(c.error());
  const std::string prefix =
      a.prefix.empty() ? fmt::format("{}_{}", a.action, c->map.name) : a.prefix;
  const sim::Clip& clip = c->retargeted.clip;
  const Vec3 travel = clip.root.back().position_m - clip.root.front().position_m;
  const bool locomotion = std::hypot(travel.x, travel.z) > 0.25 * clip.height_m;
  const std::string source = fs::path(a.file).filename().string();
  const sim::Database db = sim::captured_database(
      c->fit, a.action, prefix,
      fmt::format("captured from {} (map '{}'), {} actionlets, re-synthesis RMS {:.2f} deg", source,
                  c->map.name, c->fit.actionlet_count(), c->fit.rms_deg),
      locomotion);
  const std::string text = sim::database_json(
      db, fmt::format("Action units captured by `actionfarm import-bvh {} --map {} --action {}`",
                      source, a.capture.map, a.action));
  // Never write what cannot be read back.
  Result<sim::Database> check = sim::parse_database(text, a.out);
  if (!check.ok()) return report(check.error());
  const sim::ActionDesc* built = check->find_action(a.action);
  if (Result<sim::Action> act = sim::build_action(*check, *built); !act.ok())
    return report(act.error());
  if (Status s = write_file_atomic(a.out, text); !s.ok()) return report(s.error());
  if (a.verbose) {
    for (int d = 0; d < sim::kDofCount; ++d) {
      std::printf("%-22s rms %.2f deg\n", std::string(sim::dofs()[d].name).c_str(),
                  c->fit.dof_rms_deg[static_cast<std::size_t>(d)]);
      for (const sim::CapturedSegment& s : c->fit.dofs[static_cast<std::size_t>(d)])
        if (s.actionlet)
          std::printf(
              "  [%.3f, %.3f] s  A %+.2f deg  T %.3f  velocity rms %.1f deg/s  angle rms "
              "%.2f deg\n",
              s.begin_s, s.end_s, s.amplitude_deg, s.T, s.fit_rms_deg_s, s.fit_rms_deg);
    }
  }
  std::printf("%s -> %s\n", summary(a.file, *c).c_str(), a.out.c_str());
  return kExitOk;
}

void add_motion_options(CLI::App& motion, MotionArgs& a) {
  motion
      .add_option("--source", a.source,
                  "Where --action is looked up: authored (the vocabulary / --db) or captured "
                  "(--captured)")
      ->capture_default_str();
  motion.add_option("--captured", a.captured,
                    fmt::format("Captured action database file or directory (default: the CMU "
                                "units of {} compiled into the binary); its actionlets also join "
                                "mutation",
                                kDefaultCaptured));
  motion.add_option("--from-bvh", a.from_bvh,
                    "Retarget and fit this capture (.bvh or .amc); --out/--bvh write it, --plot "
                    "compares "
                    "captured and re-synthesised angles");
  add_capture_options(motion, a.capture);
}

Result<std::optional<sim::Database>> motion_database(const MotionArgs& a,
                                                     const sim::Database& authored) {
  if (a.source != "authored" && a.source != "captured")
    return fail("--source", fmt::format("'{}' is not authored or captured", a.source));
  if (a.source == "authored" && a.captured.empty()) return std::optional<sim::Database>{};
  // Without --captured the units compiled into the binary are used, so this works from any
  // directory; --captured FILE|DIR replaces them.
  const std::string path = a.captured.empty() ? "builtin:captured" : a.captured;
  Result<sim::Database> captured = a.captured.empty()
                                       ? Result<sim::Database>(sim::builtin_captured_database())
                                       : load_captured("--captured", path);
  if (!captured.ok()) return captured.error();
  if (captured->actions.empty() && a.captured.empty())
    return fail(
        "--source captured",
        "this build has no captured units compiled in (assets/actions/captured/ was empty); "
        "give --captured FILE|DIR");
  sim::Database merged;
  merged.units = captured->units;
  for (const sim::UnitDesc& u : authored.units) {
    if (merged.find_unit(u.name))
      return fail("--captured",
                  fmt::format("unit '{}' of '{}' is also an authored unit", u.name, path));
    merged.units.push_back(u);
  }
  merged.actions = a.source == "captured" ? captured->actions : authored.actions;
  if (merged.actions.empty()) return fail("--captured", fmt::format("'{}' holds no actions", path));
  return std::optional<sim::Database>(std::move(merged));
}

int run_from_bvh(const MotionArgs& a, const FromBvhOutputs& o) {
  if (o.json.empty() && o.bvh.empty() && o.plot.empty() && o.sheet.empty())
    return report(fail("--from-bvh", "give at least one of --out, --bvh, --plot or --sheet"));
  for (const auto& [flag, path] : {std::pair{"--out", o.json}, std::pair{"--bvh", o.bvh},
                                   std::pair{"--plot", o.plot}, std::pair{"--sheet", o.sheet}})
    if (Status s = check_writable(flag, path); !s.ok()) return report(s.error());
  const std::string name = fs::path(a.from_bvh).stem().string();
  Result<Captured> c = capture(a.from_bvh, a.capture, name);
  if (!c.ok()) return report(c.error());
  const sim::Clip clip = sim::with_segments(c->retargeted.clip, c->fit);
  if (!o.json.empty())
    if (Status s = sim::write_motion_json(clip, o.json); !s.ok()) return report(s.error());
  if (!o.bvh.empty())
    if (Status s = sim::write_bvh(clip, o.bvh); !s.ok()) return report(s.error());
  if (!o.plot.empty()) {
    std::vector<int> dofs = o.plot_dofs;
    if (dofs.empty())
      for (const char* n : {"l_hip.flexion", "l_knee.flexion", "r_hip.flexion", "r_knee.flexion"})
        dofs.push_back(sim::find_dof(n));
    const std::string title = fmt::format(
        "{}: captured (map {}) vs re-synthesised from {} fitted actionlets, rms {:.2f} deg (legs "
        "{:.2f})",
        fs::path(a.from_bvh).filename().string(), c->map.name, c->fit.actionlet_count(),
        c->fit.rms_deg, c->fit.legs_rms_deg);
    const sim::Clip resynth = sim::resynthesize(c->retargeted.clip, c->fit);
    pipeline::CurvePlotOptions po;
    po.dofs = dofs;
    po.compare = &resynth;
    po.compare_label = "re-synthesised";
    po.title = title;
    po.height_px = 400 * static_cast<int>((dofs.size() + 1) / 2) + 100;
    if (Status s = pipeline::plot_curves(clip, o.plot, po); !s.ok()) return report(s.error());
  }
  if (!o.sheet.empty())
    if (Status s = pipeline::plot_sheet(clip, o.sheet); !s.ok()) return report(s.error());
  std::printf("%s\n", summary(a.from_bvh, *c).c_str());
  return kExitOk;
}

}  // namespace farm::mocap_cli
