#pragma once
/// \file
/// H.264 MP4 video over OpenCV's videoio (the only file that includes opencv2/videoio):
/// a deterministic writer and two readers for tests and previews.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <vector>

#include <farm/base/result.h>

namespace farm::pipeline {

/// H.264 MP4 writer over OpenCV's VideoWriter (FFmpeg backend, fourcc 'avc1', libx264): 8-bit
/// sRGB RGB frames in, yuv420p H.264 out at a fixed fps. Encoder settings are OpenCV's and cannot
/// be changed through OpenCV 4.6: CRF 23, x264 preset medium, High profile, 3 B-frames, keyint 250
/// (VIDEOWRITER_PROP_QUALITY is rejected by the FFmpeg backend).
///
/// Frames are written to a temporary sibling (".<name>.tmp-<pid>.mp4"); close() checks that the
/// container holds every frame written, fsyncs and renames onto the final path. Destroying an
/// unclosed writer removes the temporary file: there is never a truncated video under the final
/// name.
///
/// Odd sizes: yuv420p needs an even width and height (OpenCV would silently crop the last
/// column/row), so an odd width or height is padded by repeating the last column or row; the video
/// is then (width + 1) × height etc. Pixel coordinates of the written frames are unchanged.
///
/// Determinism: the same frames give a byte-identical file on every run, whatever the machine's
/// core count, the process's CPU affinity or the caller's TBB/OpenMP settings: x264 runs on one
/// thread, no hardware encoder is used, the MP4 carries no creation time, and x264's reads of
/// uninitialised memory (its AVX-512 code) are made repeatable by zero-filling new heap blocks
/// while x264 runs (see video.cpp). This holds for one set of FFmpeg/x264/OpenCV builds (Debian
/// 12: libavcodec 59, x264 core 164) on CPUs with the same SIMD level; x264's AVX2/AVX-512 and
/// SSE2 code paths produce different (equally valid) bytes.
///
/// Thread-safety: distinct writers may be used concurrently from different threads; one writer
/// must not be used from two threads at once. Two writers for the same path in one process at
/// the same time are refused. Process-wide side effect: while any writer is inside open(),
/// write(), close() or its destructor, glibc zero-fills every new heap block of the process
/// (mallopt(M_PERTURB)), and turns that off afterwards (also when the process had set it).
/// The two formats: H.264 in MP4 (the dataset's video.mp4) and lossless FFV1 in AVI (video.avi:
/// every 8-bit RGB value decodes exactly as written). Not Matroska: FFmpeg's Matroska muxer writes
/// a random SegmentUID and TrackUID (and CRCs over them) unless the caller sets the "bitexact"
/// flag, which OpenCV 4.6 cannot, so an .mkv would differ on every run; AVI has no such field.
enum class VideoCodec { kH264Mp4, kFfv1Avi };

class VideoWriter {
 public:
  /// Opens `path` (an MP4 whatever its extension) for width × height frames (each in [2, 16384] px)
  /// at `fps` frames per second, in [1, 1000]; OpenCV stores fps as a decimal fraction within 0.001
  /// of it (29.97 is 2997/100, and 30000/1001 also becomes 2997/100). Fails, naming `path`, on
  /// values out of range, a missing or unwritable directory, or when OpenCV's FFmpeg backend has no
  /// H.264 encoder; nothing is left on disk then.
  static Result<VideoWriter> open(const std::filesystem::path& path, int width, int height,
                                  double fps, VideoCodec codec = VideoCodec::kH264Mp4);

  VideoWriter(VideoWriter&&) noexcept;
  VideoWriter& operator=(VideoWriter&&) noexcept;
  /// Removes the temporary file unless close() succeeded.
  ~VideoWriter();

  /// One frame: exactly width × height × 3 bytes, RGB, rows top first, no padding between rows.
  /// Copied; the span may be reused after the call. Fails on a size mismatch or a closed writer.
  /// (OpenCV reports no encoding or I/O errors per frame; close() detects lost frames.)
  Status write(std::span<const std::uint8_t> rgb);

  /// Finishes the file: flushes the encoder, writes the MP4 index, checks that the file holds
  /// every frame written, fsyncs and renames it onto the final path. Fails (and removes the
  /// temporary file, leaving the final path untouched) when no frame was written, on an I/O
  /// failure or when called twice; errors name the path.
  Status close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  explicit VideoWriter(std::unique_ptr<Impl> impl);
};

/// What read_video_info() found in a video.
struct VideoInfo {
  int frames = 0;  ///< frames that decode (counted by decoding, not from the container header)
  int width = 0;   ///< px
  int height = 0;  ///< px
  double fps = 0;  ///< frames per second from the container
};

/// Decodes the whole video with OpenCV (FFmpeg backend) and returns its frame count, size and
/// fps; for tests and verification. Fails, naming `path`, when the file is missing or does not
/// open as a video. Thread-safe.
Result<VideoInfo> read_video_info(const std::filesystem::path& path);

/// Decodes frame `index` (0-based, decoding every frame before it rather than seeking) as
/// width × height × 3 RGB bytes, rows top first; for tests and previews. Fails, naming `path`,
/// when the file does not open or has no frame `index`. Thread-safe.
Result<std::vector<std::uint8_t>> read_video_frame(const std::filesystem::path& path, int index);

}  // namespace farm::pipeline
