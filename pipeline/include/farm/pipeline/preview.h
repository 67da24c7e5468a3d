#pragma once
/// \file
/// Contact sheets: a dataset's clips as PNG grids of video frames with the 2D skeleton drawn on.

#include <array>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <farm/base/result.h>

namespace farm::pipeline {

/// Layout of a contact sheet, in px. Each row is a caption band (kCaptionPx high) above a row of
/// tiles; tiles and rows are separated by kGapPx of background. A tile is the clip's frame at its
/// labelled size (labels.json "width" × "height"), scaled down (INTER_AREA, skeleton scaled
/// with it) to kMaxTileWidthPx wide when it is wider; all tiles of a sheet have the size of the
/// first clip's tile (other sizes are resized to it). So a sheet of R rows × C columns of
/// tw × th tiles is (C·tw + (C−1)·kGapPx) × (R·(kCaptionPx + th) + (R−1)·kGapPx).
struct ContactSheetLayout {
  static constexpr int kCaptionPx = 16;
  static constexpr int kGapPx = 2;
  static constexpr int kMaxTileWidthPx = 320;
};

/// Sheet background (gaps and caption bands) and caption text, RGB.
inline constexpr std::array<std::uint8_t, 3> kSheetBackgroundRgb = {32, 32, 32};
inline constexpr std::array<std::uint8_t, 3> kSheetCaptionRgb = {235, 235, 235};

/// Skeleton palette, RGB: left limbs warm, right limbs cool. A bone takes the colour of the limb
/// of its child joint; a joint dot takes the colour of its own limb (sacroiliac, vl5, skullbase,
/// the shoulders' and hips' parents: trunk).
inline constexpr std::array<std::uint8_t, 3> kLeftArmRgb = {255, 150, 0};   ///< orange
inline constexpr std::array<std::uint8_t, 3> kLeftLegRgb = {230, 30, 30};   ///< red
inline constexpr std::array<std::uint8_t, 3> kRightArmRgb = {0, 200, 255};  ///< sky blue
inline constexpr std::array<std::uint8_t, 3> kRightLegRgb = {40, 60, 255};  ///< blue
inline constexpr std::array<std::uint8_t, 3> kTrunkRgb = {60, 220, 60};     ///< green

/// Contact sheets for people who would rather look than read: for each action in
/// `dataset_dir/manifest.jsonl` one PNG `out_dir/<action>.png` (out_dir is created), a grid of
/// the action's first `max_clips` clips (rows, manifest order) × `frames_per_clip` frames
/// (columns, evenly spaced over the clip: column j shows frame round(j·(n−1)/(C−1)) of n, so the
/// first and last frames are always shown; a clip with fewer frames than columns repeats frames).
/// Each tile is the decoded video frame with the 2D skeleton (labels.json "joints_2d", pixel
/// centres at +0.5) drawn over it, anti-aliased: bones 2 px wide in the limb palette above,
/// visible joints as filled dots (radius 3 px), self_occluded / occluded_by_scene joints as
/// hollow circles (radius 4 px, 1 px line), out_of_frame joints not drawn, nor their bones.
/// Drawing is clipped to the tile. The caption band above each row reads
/// "<clip id>  <split>  frames a b c …".
///
/// Joints are found in labels.json "joints" by name (sacroiliac … r_ankle, 15 names; extra joints
/// are ignored). Each PNG carries tEXt metadata (Software, spec_hash and the clips' seeds from
/// their labels). Written atomically (write_file_atomic); the same dataset gives the same bytes.
///
/// Fails (naming the file, and the line or field) when max_clips or frames_per_clip is < 1, the
/// manifest is missing, empty or malformed, an action name is not a plain file name, a labels
/// file or video is missing or malformed, a frame does not decode at the labelled size, or a
/// write fails. Sheets already written stay. Not safe to run twice at once on one out_dir.
Status write_contact_sheets(const std::filesystem::path& dataset_dir,
                            const std::filesystem::path& out_dir, int max_clips = 6,
                            int frames_per_clip = 6);

/// Draws one frame's 2D skeleton over an RGB image (width × height × 3 bytes, rows top first) in
/// the contact sheets' style (palette, bones, filled dots for visible joints, rings for occluded
/// ones, nothing for out_of_frame). `names`, `uv_px` and `visibility` are parallel, as in
/// labels.json ("joints", a frame's "joints_2d" and "visibility"); the 15 joints are found by
/// name. Fails, naming the joint, when one is missing or a visibility is unknown.
Status draw_skeleton_rgb(std::vector<std::uint8_t>& rgb, int width, int height,
                         std::span<const std::string> names,
                         std::span<const std::array<double, 2>> uv_px,
                         std::span<const std::string> visibility);

}  // namespace farm::pipeline
