#pragma once
/// \file
/// Plots of a compiled motion clip, drawn with MathGL (the only file that includes mgl2/).

#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <farm/base/result.h>
#include <farm/camera/camera.h>
#include <farm/sim/clip.h>

namespace farm::pipeline {

/// Options of plot_curves().
struct CurvePlotOptions {
  std::vector<int> dofs;  ///< DOF indices 0..21 to draw (empty: l/r hip and knee flexion)
  int width_px = 1200;    ///< image width, 200..8192
  int height_px = 800;    ///< image height, 150..8192
  /// A second clip drawn over every panel (thin red), e.g. the re-synthesis of a captured motion;
  /// same fps and frame count as the plotted clip. Its name in the legend: `compare_label`.
  const sim::Clip* compare = nullptr;
  std::string compare_label = "re-synthesised";
  std::string title;  ///< replaces the header line when not empty
};

/// Angle (deg) and angular velocity (deg/s, from clip.rates_deg_s) against time (s) of the chosen
/// DOFs (paper Fig. 3/5): two stacked panels per DOF, boundaries of the DOF's segments as dashed
/// lines, transitions and blends shaded ("silence" segments — holds found in captured motion —
/// shaded too), action labels as bands, and options.compare over it. Written to a PNG of
/// options.width_px × options.height_px atomically (temporary file beside `png`, then rename).
/// Fails (nothing written) on a malformed clip (sizes, non-finite values), a DOF index outside
/// 0..21, a size outside 200×150 .. 8192×8192 or too small for the panels, a missing or read-only
/// directory, or a failed write; the error names `png`. Thread-safe (MathGL use is serialised).
Status plot_curves(const sim::Clip& clip, const std::filesystem::path& png,
                   const CurvePlotOptions& options = {});

/// Layout of plot_sheet(): rows of at most kSheetFiguresPerRow figures (fewer when the poses are
/// so wide that a full row would shrink the figures by more than a quarter); each row is a
/// side-view strip and a front-view strip of kSheetStripPx under a kSheetHeaderPx title line.
/// The image is kSheetWidthPx × (kSheetHeaderPx + rows · 2 · kSheetStripPx) px.
inline constexpr int kSheetFiguresPerRow = 12;
inline constexpr int kSheetWidthPx = 1600;
inline constexpr int kSheetStripPx = 400;
inline constexpr int kSheetHeaderPx = 40;

/// A contact sheet of stick figures for looking at a motion: `frames_shown` evenly spaced frames
/// (first and last included; every frame when the clip has fewer), each drawn from FkJob in a
/// side view (looking along +X: world Z right, Y up) and a front view (looking along −Z: world X
/// right, Y up), all at one common scale, with bones to the parents, end sites (head top, hands,
/// toes), heels, a thin shoulder line, the ground line y = 0, left limbs blue, right limbs red,
/// and the frame, time and action label under each figure. The side view keeps true world Z when
/// the body travels at least a quarter of its height between shown frames on average, else it
/// adds a stated offset per figure; the front view centres figure i in slot i. Captions say which.
/// Written to a PNG atomically (temporary file beside `png`, then rename).
/// Fails (nothing written) on a malformed clip (sizes, non-finite values), frames_shown < 1, a
/// missing or read-only directory, or a failed write; the error names `png`. Thread-safe (MathGL
/// use is serialised).
Status plot_sheet(const sim::Clip& clip, const std::filesystem::path& png, int frames_shown = 12);

/// One camera's view of a clip: its per-frame cameras (one per clip frame) and a caption.
struct CameraView {
  std::vector<camera::Camera> cameras;
  std::string caption;
};

/// What each camera sees: one panel per view, the image rectangle at the camera's aspect ratio
/// with the projected skeleton of `frames_shown` evenly spaced frames (light to dark as time
/// goes on; points behind the camera are not drawn), up to 4 panels per row. Written atomically.
/// Fails on a malformed clip, a view whose camera count differs from the clip's frames, no views,
/// or an unwritable target; the error names `png`.
Status plot_views(const sim::Clip& clip, std::span<const CameraView> views,
                  const std::filesystem::path& png, int frames_shown = 5);

/// One panel of plot_panels(): a bar chart of `values` over `categories` (when categories is
/// non-empty, one bar each), or a histogram of `values` in `bins` equal bins over [lo, hi].
struct BarPanel {
  std::string title;
  std::string x_label;
  std::vector<std::string> categories;  ///< bar names; empty: a histogram of `values`
  std::vector<double> values;           ///< one per category, or the samples
  int bins = 12;
  double lo = 0.0, hi = 1.0;  ///< histogram range (values outside land in the end bins)
};

/// Panels in a grid of 3 columns under a title line, 1500 px wide, written atomically. Fails on
/// no panels, a panel whose categories and values differ in size, bins < 1, lo ≥ hi, or an
/// unwritable target; the error names `png`.
Status plot_panels(std::span<const BarPanel> panels, const std::string& title,
                   const std::filesystem::path& png);

/// One series of plot_ranges(): per category a range [lo, hi] drawn as a bar and a marker at
/// `mid` (NaN in all three: nothing drawn for that category).
struct RangeSeries {
  std::string label;        ///< legend entry
  std::string colour;       ///< MathGL colour, e.g. "{x4C72B0}"
  std::vector<double> lo;   ///< one per category
  std::vector<double> mid;  ///< one per category
  std::vector<double> hi;   ///< one per category
};

/// A range chart: categories along x, the series side by side in each category.
struct RangePlot {
  std::string title;
  std::string y_label;
  std::vector<std::string> categories;
  std::vector<RangeSeries> series;
};

/// Draws `plot` (1400 × 560 px) and writes it atomically. Fails on no categories, no series, a
/// series whose sizes differ from the categories', or an unwritable target; the error names `png`.
/// Thread-safe (MathGL use is serialised).
Status plot_ranges(const RangePlot& plot, const std::filesystem::path& png);

/// A confusion matrix: `counts` (rows × cols, row-major: true class by row, predicted by column)
/// as cells shaded by their share of the row, each with its count, row and column names on the
/// axes. Written atomically. Fails on empty names, a size mismatch, or an unwritable target; the
/// error names `png`. Thread-safe (MathGL use is serialised).
Status plot_matrix(const std::string& title, std::span<const std::string> rows,
                   std::span<const std::string> cols, std::span<const int> counts,
                   const std::filesystem::path& png);
}  // namespace farm::pipeline
