#include <farm/pipeline/video.h>

#include <fcntl.h>
#include <fmt/format.h>
#include <malloc.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <exception>
#include <mutex>
#include <set>
#include <string>
#include <system_error>
#include <utility>

// OpenCV's headers trip our warnings (-Wconversion, C++20's deprecated enum arithmetic) when
// they are not included as system headers.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wdeprecated-enum-enum-conversion"
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#pragma GCC diagnostic pop

// How the output is made byte-identical (OpenCV 4.6.0 + FFmpeg 5.1 + x264 core 164, Debian 12),
// found by experiment on this 2-core AMD EPYC (AVX-512) VM:
//
// 1. Encoder threads. FFmpeg's libx264 wrapper defaults to threads=auto, and x264 then runs
//    1.5 × (CPUs in the *calling thread's* affinity mask, sched_getaffinity) frame threads, fixed
//    when the encoder opens: 3 here, 1 under `taskset -c 0`. The thread count changes the
//    bitstream (and is written into x264's SEI): for 64 frames of 320 × 240 the files differed
//    from byte 43 on (22786 vs 22451 bytes).
//    OpenCV 4.6 offers no way to set it: OPENCV_FFMPEG_WRITER_OPTIONS is parsed ("key;value|
//    key;value") but only consulted to pick a hardware encoder, and avcodec_open2() gets no
//    options, so "threads;1" or "crf;40" change nothing (checked: identical bytes). The
//    VideoWriter params accept only IS_COLOR, DEPTH and the HW_* keys; any other key
//    (VIDEOWRITER_PROP_QUALITY, NSTRIPES) makes open() fail ("unsupported parameters"), and
//    set(VIDEOWRITER_PROP_QUALITY) returns false.
//    So open() pins the calling thread to one CPU of its own mask while OpenCV opens x264, then
//    restores the mask: x264 chooses threads=1, lookahead_threads=1 and starts no threads. This is
//    per thread (no setenv). Checked: in-process pinning, `taskset -c 0`, `taskset -c 1` and
//    OMP_NUM_THREADS / OPENCV_FFMPEG_WRITER_OPTIONS variations all give one file.
// 2. Uninitialised memory. Even with one thread, about 1 encode in 300 (64 × 48) differed. With
//    libavcodec driven directly the same frames gave different bytes in 62 of 100 encodes at
//    64 × 48 and 21 of 100 at 320 × 240 (none at 128 × 96 or 640 × 480), with the yuv420p input
//    verified identical. x264's AVX-512 code reads heap memory it never wrote: restricting x264
//    to AVX2 ("asm=AVX2"), or disabling mbtree or the lookahead, removed it, and so did glibc's
//    M_PERTURB (a constant fill of every new allocation), with the output then depending on the
//    fill byte. OpenCV cannot pass x264 options, so every call that runs x264 (open, write,
//    close, destruction) holds a HeapFillScope: M_PERTURB on, new blocks zero-filled, while any
//    writer is inside x264 (a process-wide setting, so counted under a mutex; other threads'
//    malloc/free also fill meanwhile, a small cost). x264 and libavcodec allocate with 64-byte
//    memalign/posix_memalign, which in glibc 2.36 always goes through _int_malloc (filled), never
//    through the per-thread cache (not filled).
// 3. No hardware encoder (VIDEOWRITER_PROP_HW_ACCELERATION = NONE), so a machine with VAAPI/QSV
//    never takes another path.
// 4. The MP4 muxer writes creation/modification times of 0 (mvhd, tkhd, mdhd) unless the
//    "creation_time" metadata is set, which OpenCV never does; the encoder tag ("Lavf59.27.100")
//    and x264's SEI depend only on the library builds; the temporary file name is not stored.
// 5. Caller thread pools (TBB, OpenMP, cv::setNumThreads) reach neither x264 nor the BGR →
//    yuv420p conversion (swscale, single-threaded).
// Limits: byte identity holds for one set of library builds on CPUs with the same SIMD level.
// x264's SIMD paths are not bit-exact with each other: at 640 × 480 its AVX2/AVX-512 output
// differs from its SSE2/C output, so an AVX2-only machine writes other (equally valid) bytes.

#if defined(__SANITIZE_ADDRESS__)
// Under AddressSanitizer malloc does not go through glibc, so M_PERTURB (above) has no effect,
// and ASan fills only the first 4 KiB of each new block. Fill every block (with zeros), so that
// x264's reads of memory it never wrote see the same bytes in every run of a sanitized build too.
extern "C" const char* __asan_default_options() {
  return "max_malloc_fill_size=2147483647:malloc_fill_byte=0";
}
#endif

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;

constexpr int kMinSizePx = 2;
constexpr int kMaxSizePx = 16384;
// OpenCV stores fps as round(fps · 10^k) / 10^k for the smallest k that is within 0.001 of fps:
// at 0.001 or below the rate becomes 0 and x264 refuses to open ("the encoder timebase is not
// set"), and below 1 fps the rounding error is a sizeable fraction of the rate.
constexpr double kMinFps = 1.0;
constexpr double kMaxFps = 1000.0;
// FFmpeg's SIMD colour conversion may read a little past the end of the frame.
constexpr std::size_t kFrameSlackBytes = 64;

std::string os_reason(int err) { return std::error_code(err, std::generic_category()).message(); }

// Pins the calling thread to the first CPU of its affinity mask while alive, then restores it.
class SingleCpuPin {
 public:
  SingleCpuPin() = default;
  SingleCpuPin(const SingleCpuPin&) = delete;
  SingleCpuPin& operator=(const SingleCpuPin&) = delete;
  ~SingleCpuPin() {
    if (saved_ == nullptr) return;
    // Restoring the mask the thread had cannot fail for a valid mask; if it does, the thread only
    // stays on one CPU (slower, still correct).
    if (pinned_) (void)::sched_setaffinity(0, size_, saved_);
    CPU_FREE(saved_);
  }

  // Empty on success, else why the thread could not be pinned.
  std::string pin() {
    // sched_getaffinity() wants a mask at least as large as the kernel's; grow until it fits.
    for (int cpus = CPU_SETSIZE; cpus <= (1 << 22); cpus *= 2) {
      cpu_set_t* set = CPU_ALLOC(cpus);
      if (set == nullptr) return "out of memory";
      std::size_t size = CPU_ALLOC_SIZE(cpus);
      if (::sched_getaffinity(0, size, set) == 0) {
        saved_ = set;
        size_ = size;
        cpus_ = cpus;
        break;
      }
      int err = errno;
      CPU_FREE(set);
      if (err != EINVAL) return "sched_getaffinity: " + os_reason(err);
    }
    if (saved_ == nullptr) return "sched_getaffinity: CPU mask too large";
    int first = -1;
    for (int c = 0; c < cpus_ && first < 0; ++c) {
      if (CPU_ISSET_S(c, size_, saved_)) first = c;
    }
    if (first < 0) return "sched_getaffinity: empty CPU mask";
    cpu_set_t* one = CPU_ALLOC(cpus_);
    if (one == nullptr) return "out of memory";
    CPU_ZERO_S(size_, one);
    CPU_SET_S(first, size_, one);
    int rc = ::sched_setaffinity(0, size_, one);
    int err = errno;
    CPU_FREE(one);
    if (rc != 0) return "sched_setaffinity: " + os_reason(err);
    pinned_ = true;
    return {};
  }

 private:
  cpu_set_t* saved_ = nullptr;
  std::size_t size_ = 0;
  int cpus_ = 0;
  bool pinned_ = false;
};

// While alive, glibc fills every new heap block with zeros (M_PERTURB), so that x264's reads of
// memory it never wrote see the same bytes on every run (see the top of the file). Counted: the
// setting is process-wide and stays on while any writer is inside OpenCV.
class HeapFillScope {
 public:
  HeapFillScope() {
    std::lock_guard<std::mutex> lock(mutex());
    if (users()++ == 0) set(kZeroFill);
  }
  HeapFillScope(const HeapFillScope&) = delete;
  HeapFillScope& operator=(const HeapFillScope&) = delete;
  ~HeapFillScope() {
    std::lock_guard<std::mutex> lock(mutex());
    if (--users() == 0) set(0);
  }

 private:
  // glibc fills new blocks with (value ^ 0xff) and freed ones with value; 0 turns it off.
  static constexpr int kZeroFill = 0xff;
  static void set(int value) {
#ifdef __GLIBC__
    (void)::mallopt(M_PERTURB, value);
#else
    (void)value;
#endif
  }
  static std::mutex& mutex() {
    static std::mutex m;
    return m;
  }
  static int& users() {
    static int n = 0;
    return n;
  }
};

// Temporary files being written by live writers of this process: the temporary name carries only
// the pid, so two writers for one path would share it.
std::mutex g_active_mutex;
std::set<std::string>& active_temps() {
  static std::set<std::string> temps;
  return temps;
}

bool claim_temp(const std::string& temp) {
  std::lock_guard<std::mutex> lock(g_active_mutex);
  return active_temps().insert(temp).second;
}

void release_temp(const std::string& temp) {
  std::lock_guard<std::mutex> lock(g_active_mutex);
  active_temps().erase(temp);
}

fs::path temp_path_for(const fs::path& path, const char* ext) {
  return path.parent_path() /
         fmt::format(".{}.tmp-{}{}", path.filename().string(), static_cast<long>(::getpid()), ext);
}

// fsyncs a file or directory; 0 or the errno.
int fsync_path(const std::string& path, int flags) {
  int fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return errno;
  int err = ::fsync(fd) != 0 ? errno : 0;
  if (::close(fd) != 0 && err == 0) err = errno;
  return err;
}

// Opens `path` for decoding into `cap` (cv::VideoCapture is not safely movable: it has a virtual
// destructor and no move constructor).
Status open_capture(const fs::path& path, cv::VideoCapture& cap) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return fail(path.string(), "no such file");
  try {
    if (!cap.open(path.string(), cv::CAP_FFMPEG) || !cap.isOpened()) {
      return fail(path.string(), "does not open as a video (OpenCV FFmpeg backend)");
    }
  } catch (const std::exception& e) {
    return fail(path.string(), fmt::format("OpenCV failed to open the video: {}", e.what()));
  }
  return Ok{};
}

}  // namespace

struct VideoWriter::Impl {
  std::string path;  // final name
  std::string temp;  // absolute temporary name, claimed in active_temps()
  int width = 0, height = 0;
  int padded_width = 0, padded_height = 0;
  cv::VideoWriter writer;
  std::vector<std::uint8_t> bgr;  // one padded BGR frame (+ slack)
  int frames = 0;
  bool claimed = false;   // temp is in active_temps()
  bool finished = false;  // close() ran (successfully or not), or the file was never created

  ~Impl() {
    if (!finished) {
      try {
        HeapFillScope fill;  // the encoder still encodes its delayed frames
        writer.release();
      } catch (...) {  // NOLINT(bugprone-empty-catch): the file is removed either way
      }
      (void)::unlink(temp.c_str());
    }
    unclaim();
  }

  void unclaim() {
    if (claimed) release_temp(temp);
    claimed = false;
  }

  // Ends a failed close(): no temporary left, the final path untouched.
  Error discard(std::string message) {
    (void)::unlink(temp.c_str());
    return fail(path, std::move(message));
  }
};

VideoWriter::VideoWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
VideoWriter::VideoWriter(VideoWriter&&) noexcept = default;
VideoWriter& VideoWriter::operator=(VideoWriter&&) noexcept = default;
VideoWriter::~VideoWriter() = default;

Result<VideoWriter> VideoWriter::open(const std::filesystem::path& path, int width, int height,
                                      double fps, VideoCodec codec) {
  const std::string target = path.string();
  if (width < kMinSizePx || width > kMaxSizePx || height < kMinSizePx || height > kMaxSizePx) {
    return fail(target, fmt::format("video size {}x{} outside [{}, {}] px", width, height,
                                    kMinSizePx, kMaxSizePx));
  }
  if (!(fps >= kMinFps && fps <= kMaxFps)) {
    return fail(target, fmt::format("fps {} outside [{}, {}]", fps, kMinFps, kMaxFps));
  }
  if (path.filename().empty()) return fail(target, "not a file name");

  std::error_code ec;
  fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  if (!fs::is_directory(dir, ec)) {
    return fail(target, fmt::format("directory '{}' does not exist", dir.string()));
  }
  const bool ffv1 = codec == VideoCodec::kFfv1Avi;
  fs::path temp = fs::absolute(temp_path_for(path, ffv1 ? ".avi" : ".mp4"), ec);
  if (ec) return fail(target, "cannot resolve the path: " + ec.message());

  auto impl = std::make_unique<Impl>();
  impl->path = target;
  impl->temp = temp.string();
  if (!claim_temp(impl->temp)) {
    impl->finished = true;  // not ours: leave the other writer's file alone
    return fail(target, "already being written by another VideoWriter of this process");
  }
  impl->claimed = true;
  impl->width = width;
  impl->height = height;
  impl->padded_width = width + (width & 1);
  impl->padded_height = height + (height & 1);

  // Create the file ourselves: OpenCV reports an unwritable directory only as !isOpened(), the
  // same as a missing encoder.
  int fd = ::open(impl->temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    int err = errno;
    impl->finished = true;
    return fail(target, fmt::format("cannot write '{}': {}", impl->temp, os_reason(err)));
  }
  ::close(fd);

  const std::vector<int> params = {cv::VIDEOWRITER_PROP_HW_ACCELERATION,
                                   cv::VIDEO_ACCELERATION_NONE};
  bool opened = false;
  std::string why;
  {
    SingleCpuPin pin;  // see the comment at the top: x264 sizes its thread pool from this
    HeapFillScope fill;
    std::string pin_error = pin.pin();
    if (!pin_error.empty()) {
      return fail(target, "cannot pin the encoder to one CPU, needed for byte-identical H.264: " +
                              pin_error);
    }
    try {
      const int fourcc = ffv1 ? cv::VideoWriter::fourcc('F', 'F', 'V', '1')
                              : cv::VideoWriter::fourcc('a', 'v', 'c', '1');
      opened = impl->writer.open(impl->temp, cv::CAP_FFMPEG, fourcc, fps,
                                 cv::Size(impl->padded_width, impl->padded_height), params);
    } catch (const std::exception& e) {
      why = e.what();
    }
  }
  if (!opened || !impl->writer.isOpened()) {
    return fail(target, fmt::format("cannot open an {} encoder through OpenCV's FFmpeg backend "
                                    "(OpenCV without FFmpeg, or FFmpeg without {}?){}",
                                    ffv1 ? "FFV1 ('FFV1') AVI" : "H.264 ('avc1') MP4",
                                    ffv1 ? "FFV1" : "libx264", why.empty() ? "" : ": " + why));
  }
  impl->bgr.resize(static_cast<std::size_t>(impl->padded_width) * impl->padded_height * 3 +
                   kFrameSlackBytes);
  return VideoWriter(std::move(impl));
}

Status VideoWriter::write(std::span<const std::uint8_t> rgb) {
  if (!impl_) return fail("", "write() on a moved-from VideoWriter");
  Impl& m = *impl_;
  if (m.finished) return fail(m.path, "write() after close()");
  const std::size_t expected = static_cast<std::size_t>(m.width) * m.height * 3;
  if (rgb.size() != expected) {
    return fail(m.path, fmt::format("frame {} has {} bytes, expected {}x{}x3 = {}", m.frames,
                                    rgb.size(), m.width, m.height, expected));
  }
  const std::size_t src_row = static_cast<std::size_t>(m.width) * 3;
  const std::size_t dst_row = static_cast<std::size_t>(m.padded_width) * 3;
  for (int y = 0; y < m.height; ++y) {
    const std::uint8_t* s = rgb.data() + y * src_row;
    std::uint8_t* d = m.bgr.data() + y * dst_row;
    for (int x = 0; x < m.width; ++x, s += 3, d += 3) {
      d[0] = s[2];
      d[1] = s[1];
      d[2] = s[0];
    }
    if (m.padded_width > m.width) {  // repeat the last column
      d[0] = d[-3];
      d[1] = d[-2];
      d[2] = d[-1];
    }
  }
  if (m.padded_height > m.height) {  // repeat the last row
    std::copy_n(m.bgr.data() + (m.height - 1) * dst_row, dst_row,
                m.bgr.data() + m.height * dst_row);
  }
  try {
    cv::Mat frame(m.padded_height, m.padded_width, CV_8UC3, m.bgr.data(), dst_row);
    HeapFillScope fill;
    m.writer.write(frame);
  } catch (const std::exception& e) {
    return fail(m.path, fmt::format("frame {}: OpenCV failed to encode: {}", m.frames, e.what()));
  }
  ++m.frames;
  return Ok{};
}

Status VideoWriter::close() {
  if (!impl_) return fail("", "close() on a moved-from VideoWriter");
  Impl& m = *impl_;
  if (m.finished) return fail(m.path, "close() called twice");
  m.finished = true;
  // Every path below ends with the temporary renamed or removed.
  struct Unclaim {
    Impl& m;
    ~Unclaim() { m.unclaim(); }
  } unclaim{m};
  try {
    HeapFillScope fill;
    m.writer.release();
  } catch (const std::exception& e) {
    return m.discard(fmt::format("OpenCV failed to finish the video: {}", e.what()));
  }
  if (m.frames == 0) return m.discard("no frames written");

  // cv::VideoWriter::write() and release() report no errors (a full disk goes unnoticed), so
  // read the finished container's frame count back before the file gets its final name.
  int stored = -1;
  {
    cv::VideoCapture cap;
    if (Status st = open_capture(m.temp, cap); !st.ok()) {
      return m.discard("the finished video does not open: " + st.error().message);
    }
    stored = static_cast<int>(std::lround(cap.get(cv::CAP_PROP_FRAME_COUNT)));
  }
  if (stored != m.frames) {
    return m.discard(
        fmt::format("the finished video holds {} of the {} frames written (I/O "
                    "error or full disk?)",
                    stored, m.frames));
  }

  if (int err = fsync_path(m.temp, O_RDONLY); err != 0) {
    return m.discard("cannot flush: " + os_reason(err));
  }
  if (std::rename(m.temp.c_str(), m.path.c_str()) != 0) {
    int err = errno;
    return m.discard("cannot rename into place: " + os_reason(err));
  }
  // Makes the rename durable; the file is already complete under its name, so a failure here is
  // not reported.
  fs::path dir = fs::path(m.path).parent_path();
  (void)fsync_path(dir.empty() ? "." : dir.string(), O_RDONLY | O_DIRECTORY);
  return Ok{};
}

Result<VideoInfo> read_video_info(const std::filesystem::path& path) {
  cv::VideoCapture cap;
  if (Status st = open_capture(path, cap); !st.ok()) return st.error();
  VideoInfo info;
  try {
    cv::Mat frame;
    while (cap.grab()) {
      if (info.frames == 0) {
        if (!cap.retrieve(frame) || frame.empty()) {
          return fail(path.string(), "the first frame does not decode");
        }
        info.width = frame.cols;
        info.height = frame.rows;
      }
      ++info.frames;
    }
    info.fps = cap.get(cv::CAP_PROP_FPS);
  } catch (const std::exception& e) {
    return fail(path.string(), fmt::format("OpenCV failed to decode: {}", e.what()));
  }
  return info;
}

Result<std::vector<std::uint8_t>> read_video_frame(const std::filesystem::path& path, int index) {
  if (index < 0) return fail(path.string(), fmt::format("frame index {} is negative", index));
  cv::VideoCapture cap;
  if (Status st = open_capture(path, cap); !st.ok()) return st.error();
  try {
    for (int k = 0; k <= index; ++k) {
      if (!cap.grab()) {
        return fail(path.string(), fmt::format("no frame {}: the video has {} frames", index, k));
      }
    }
    cv::Mat bgr;
    if (!cap.retrieve(bgr) || bgr.empty()) {
      return fail(path.string(), fmt::format("frame {} does not decode", index));
    }
    if (bgr.type() != CV_8UC3) {
      return fail(path.string(), fmt::format("frame {} decodes to OpenCV type {}, not 8-bit BGR",
                                             index, bgr.type()));
    }
    std::vector<std::uint8_t> rgb(static_cast<std::size_t>(bgr.cols) * bgr.rows * 3);
    std::uint8_t* d = rgb.data();
    for (int y = 0; y < bgr.rows; ++y) {
      const std::uint8_t* s = bgr.ptr<std::uint8_t>(y);
      for (int x = 0; x < bgr.cols; ++x, s += 3, d += 3) {
        d[0] = s[2];
        d[1] = s[1];
        d[2] = s[0];
      }
    }
    return rgb;
  } catch (const std::exception& e) {
    return fail(path.string(), fmt::format("OpenCV failed to decode: {}", e.what()));
  }
}

}  // namespace farm::pipeline
