#include <farm/pipeline/video.h>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <thread>
#include <vector>

namespace farm::pipeline {
namespace {

namespace fs = std::filesystem;

constexpr int kWidth = 64;
constexpr int kHeight = 48;
constexpr int kFrames = 24;
constexpr double kFps = 24.0;
constexpr int kSquarePx = 12;
constexpr int kSquareY = 18;
// H.264 at OpenCV's CRF 23 on this synthetic clip: measured mean absolute error 2.8 levels (worst
// frame 3.2); a wrong channel order or a shifted frame is far above this.
constexpr double kMaxMeanAbsError = 6.0;

int square_x(int frame) { return 4 + 2 * frame; }

// A horizontal/vertical gradient (low blue) with a bright square moving right by 2 px a frame.
std::vector<std::uint8_t> synthetic_frame(int frame, int width = kWidth, int height = kHeight) {
  std::vector<std::uint8_t> rgb(static_cast<std::size_t>(width) * height * 3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      std::uint8_t* p = &rgb[(static_cast<std::size_t>(y) * width + x) * 3];
      bool in_square = x >= square_x(frame) && x < square_x(frame) + kSquarePx && y >= kSquareY &&
                       y < kSquareY + kSquarePx;
      p[0] = in_square ? 245 : static_cast<std::uint8_t>(20 + 3 * x);
      p[1] = in_square ? 245 : static_cast<std::uint8_t>(30 + 4 * y);
      p[2] = in_square ? 245 : static_cast<std::uint8_t>(40 + frame);
    }
  }
  return rgb;
}

// A fresh empty directory per test, removed afterwards.
class VideoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ =
        fs::temp_directory_path() / fmt::format("farm_video_test_{}_{}", ::getpid(), info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::vector<std::string> listing() const {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_))
      names.push_back(e.path().filename().string());
    return names;
  }

  fs::path dir_;
};

Status write_clip(const fs::path& path, int frames = kFrames, int width = kWidth,
                  int height = kHeight) {
  Result<VideoWriter> w = VideoWriter::open(path, width, height, kFps);
  if (!w.ok()) return w.error();
  for (int f = 0; f < frames; ++f) {
    std::vector<std::uint8_t> rgb = synthetic_frame(f, width, height);
    if (Status s = w->write(rgb); !s.ok()) return s;
  }
  return w->close();
}

std::string bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

double mean_abs_error(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  if (a.size() != b.size() || a.empty()) return std::numeric_limits<double>::infinity();
  double sum = 0;
  for (std::size_t i = 0; i < a.size(); ++i) sum += std::abs(int(a[i]) - int(b[i]));
  return sum / static_cast<double>(a.size());
}

int cpus_in_affinity() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (::sched_getaffinity(0, sizeof set, &set) != 0) return -1;
  return CPU_COUNT(&set);
}

TEST_F(VideoTest, RoundTripCountSizeAndFps) {
  fs::path mp4 = dir_ / "clip.mp4";
  Status s = write_clip(mp4);
  ASSERT_TRUE(s.ok()) << s.error().what();
  Result<VideoInfo> info = read_video_info(mp4);
  ASSERT_TRUE(info.ok()) << info.error().what();
  EXPECT_EQ(info->frames, kFrames);
  EXPECT_EQ(info->width, kWidth);
  EXPECT_EQ(info->height, kHeight);
  EXPECT_NEAR(info->fps, kFps, 1e-3);
}

TEST_F(VideoTest, DecodedFramesAreCloseAndShowTheMovingSquare) {
  fs::path mp4 = dir_ / "clip.mp4";
  Status s = write_clip(mp4);
  ASSERT_TRUE(s.ok()) << s.error().what();
  for (int f : {0, 11, kFrames - 1}) {
    Result<std::vector<std::uint8_t>> got = read_video_frame(mp4, f);
    ASSERT_TRUE(got.ok()) << got.error().what();
    ASSERT_EQ(got->size(), std::size_t{kWidth * kHeight * 3});
    EXPECT_LT(mean_abs_error(*got, synthetic_frame(f)), kMaxMeanAbsError) << "frame " << f;
    // The square is the only place with high blue: its centroid locates it.
    double sx = 0, sy = 0, n = 0;
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        if ((*got)[(static_cast<std::size_t>(y) * kWidth + x) * 3 + 2] > 150) {
          sx += x;
          sy += y;
          n += 1;
        }
      }
    }
    ASSERT_GT(n, kSquarePx * kSquarePx / 2) << "frame " << f;
    EXPECT_NEAR(sx / n, square_x(f) + (kSquarePx - 1) / 2.0, 1.0) << "frame " << f;
    EXPECT_NEAR(sy / n, kSquareY + (kSquarePx - 1) / 2.0, 1.0) << "frame " << f;
  }
  // Frames differ: the decoder did not return one frame for every index.
  Result<std::vector<std::uint8_t>> first = read_video_frame(mp4, 0);
  Result<std::vector<std::uint8_t>> last = read_video_frame(mp4, kFrames - 1);
  ASSERT_TRUE(first.ok() && last.ok());
  EXPECT_GT(mean_abs_error(*first, *last), 2.0);
}

TEST_F(VideoTest, SameFramesGiveByteIdenticalFilesWithOneEncoderThread) {
  fs::path a = dir_ / "a.mp4";
  fs::path b = dir_ / "b.mp4";
  ASSERT_TRUE(write_clip(a).ok());
  ASSERT_TRUE(write_clip(b).ok());
  std::string bytes_a = bytes_of(a);
  ASSERT_FALSE(bytes_a.empty());
  EXPECT_TRUE(bytes_a == bytes_of(b));
  // x264 records its settings in the stream; one frame thread is what makes the bytes independent
  // of the core count.
  EXPECT_NE(bytes_a.find(" threads=1 "), std::string::npos);
  EXPECT_EQ(bytes_a.find("creation_time"), std::string::npos);
}

// FFV1 in AVI (the farm's optional lossless video.avi): every pixel decodes exactly as written,
// and the same frames give the same bytes (written once here, once from another thread).
TEST_F(VideoTest, LosslessFfv1DecodesExactlyAndIsByteIdentical) {
  auto write = [&](const fs::path& p) -> Status {
    Result<VideoWriter> w = VideoWriter::open(p, kWidth, kHeight, kFps, VideoCodec::kFfv1Avi);
    if (!w.ok()) return w.error();
    for (int f = 0; f < kFrames; ++f)
      if (Status s = w->write(synthetic_frame(f)); !s.ok()) return s;
    return w->close();
  };
  const fs::path a = dir_ / "a.avi", b = dir_ / "b.avi";
  Status sa = write(a);
  ASSERT_TRUE(sa.ok()) << sa.error().what();
  Status sb = Status(Ok{});
  std::thread t([&] { sb = write(b); });
  t.join();
  ASSERT_TRUE(sb.ok()) << sb.error().what();
  EXPECT_TRUE(bytes_of(a) == bytes_of(b));
  Result<VideoInfo> info = read_video_info(a);
  ASSERT_TRUE(info.ok()) << info.error().what();
  EXPECT_EQ(info->frames, kFrames);
  for (int f : {0, 7, kFrames - 1}) {
    Result<std::vector<std::uint8_t>> got = read_video_frame(a, f);
    ASSERT_TRUE(got.ok()) << got.error().what();
    EXPECT_TRUE(*got == synthetic_frame(f)) << "frame " << f << " is not lossless";
  }
}

TEST_F(VideoTest, BytesDoNotDependOnTheCallingThreadOrItsAffinity) {
  fs::path ref = dir_ / "ref.mp4";
  const int cpus_before = cpus_in_affinity();
  ASSERT_TRUE(write_clip(ref).ok());
  EXPECT_EQ(cpus_in_affinity(), cpus_before) << "open() must restore the thread's CPU mask";
  const std::string ref_bytes = bytes_of(ref);

  // Another thread, pinned to the last CPU it may use (a different one than open() picks when
  // the machine has several).
  Status pinned = fail("", "not run");
  std::thread t([&] {
    cpu_set_t set;
    CPU_ZERO(&set);
    if (::sched_getaffinity(0, sizeof set, &set) == 0) {
      int last = -1;
      for (int c = 0; c < CPU_SETSIZE; ++c) {
        if (CPU_ISSET(c, &set)) last = c;
      }
      cpu_set_t one;
      CPU_ZERO(&one);
      CPU_SET(last, &one);
      (void)::sched_setaffinity(0, sizeof one, &one);
    }
    pinned = write_clip(dir_ / "pinned.mp4");
  });
  t.join();
  ASSERT_TRUE(pinned.ok()) << pinned.error().what();
  EXPECT_TRUE(bytes_of(dir_ / "pinned.mp4") == ref_bytes);

  // Two writers at once on two threads.
  Status s1 = fail("", "not run"), s2 = fail("", "not run");
  std::thread t1([&] { s1 = write_clip(dir_ / "c1.mp4"); });
  std::thread t2([&] { s2 = write_clip(dir_ / "c2.mp4"); });
  t1.join();
  t2.join();
  ASSERT_TRUE(s1.ok()) << s1.error().what();
  ASSERT_TRUE(s2.ok()) << s2.error().what();
  EXPECT_TRUE(bytes_of(dir_ / "c1.mp4") == ref_bytes);
  EXPECT_TRUE(bytes_of(dir_ / "c2.mp4") == ref_bytes);
}

TEST_F(VideoTest, CloseLeavesOnlyTheFinalFile) {
  ASSERT_TRUE(write_clip(dir_ / "clip.mp4").ok());
  EXPECT_EQ(listing(), std::vector<std::string>{"clip.mp4"});
}

TEST_F(VideoTest, TemporaryFileWhileWritingThenFinalName) {
  fs::path mp4 = dir_ / "clip.mp4";
  Result<VideoWriter> w = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_TRUE(w.ok()) << w.error().what();
  ASSERT_TRUE(w->write(synthetic_frame(0)).ok());
  EXPECT_EQ(listing(), std::vector<std::string>{fmt::format(".clip.mp4.tmp-{}.mp4", ::getpid())});
  EXPECT_FALSE(fs::exists(mp4));
  ASSERT_TRUE(w->close().ok());
  EXPECT_EQ(listing(), std::vector<std::string>{"clip.mp4"});
}

TEST_F(VideoTest, DestroyedWithoutCloseLeavesNothingAndKeepsAnOlderFile) {
  {
    Result<VideoWriter> w = VideoWriter::open(dir_ / "clip.mp4", kWidth, kHeight, kFps);
    ASSERT_TRUE(w.ok()) << w.error().what();
    for (int f = 0; f < 5; ++f) ASSERT_TRUE(w->write(synthetic_frame(f)).ok());
  }
  EXPECT_TRUE(listing().empty());

  // A finished video under the name survives an abandoned rewrite untouched.
  fs::path mp4 = dir_ / "clip.mp4";
  ASSERT_TRUE(write_clip(mp4, 3).ok());
  const std::string before = bytes_of(mp4);
  {
    Result<VideoWriter> w = VideoWriter::open(mp4, kWidth, kHeight, kFps);
    ASSERT_TRUE(w.ok()) << w.error().what();
    ASSERT_TRUE(w->write(synthetic_frame(0)).ok());
  }
  EXPECT_EQ(listing(), std::vector<std::string>{"clip.mp4"});
  EXPECT_TRUE(bytes_of(mp4) == before);
}

TEST_F(VideoTest, MovedWriterKeepsWorkingAndMovedFromFails) {
  fs::path mp4 = dir_ / "clip.mp4";
  Result<VideoWriter> opened = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_TRUE(opened.ok()) << opened.error().what();
  VideoWriter w = std::move(opened).value();
  VideoWriter moved = std::move(w);
  EXPECT_FALSE(w.write(synthetic_frame(0)).ok());  // NOLINT(bugprone-use-after-move)
  EXPECT_FALSE(w.close().ok());                    // NOLINT(bugprone-use-after-move)
  for (int f = 0; f < 4; ++f) ASSERT_TRUE(moved.write(synthetic_frame(f)).ok());
  ASSERT_TRUE(moved.close().ok());
  Result<VideoInfo> info = read_video_info(mp4);
  ASSERT_TRUE(info.ok()) << info.error().what();
  EXPECT_EQ(info->frames, 4);
}

TEST_F(VideoTest, OddSizeIsPaddedByRepeatingTheLastColumnAndRow) {
  constexpr int kOddW = 63, kOddH = 47;
  fs::path mp4 = dir_ / "odd.mp4";
  ASSERT_TRUE(write_clip(mp4, 4, kOddW, kOddH).ok());
  Result<VideoInfo> info = read_video_info(mp4);
  ASSERT_TRUE(info.ok()) << info.error().what();
  EXPECT_EQ(info->frames, 4);
  EXPECT_EQ(info->width, kOddW + 1);
  EXPECT_EQ(info->height, kOddH + 1);
  Result<std::vector<std::uint8_t>> got = read_video_frame(mp4, 2);
  ASSERT_TRUE(got.ok()) << got.error().what();
  // Crop the decoded frame back to the written size and compare; the padding repeats its
  // neighbours.
  std::vector<std::uint8_t> written = synthetic_frame(2, kOddW, kOddH);
  std::vector<std::uint8_t> cropped;
  for (int y = 0; y < kOddH; ++y) {
    auto row = got->begin() + static_cast<std::ptrdiff_t>(y) * (kOddW + 1) * 3;
    cropped.insert(cropped.end(), row, row + kOddW * 3);
  }
  EXPECT_LT(mean_abs_error(cropped, written), kMaxMeanAbsError);
  std::vector<std::uint8_t> last_col, pad_col;
  for (int y = 0; y < kOddH; ++y) {
    for (int c = 0; c < 3; ++c) {
      last_col.push_back((*got)[(static_cast<std::size_t>(y) * (kOddW + 1) + kOddW - 1) * 3 + c]);
      pad_col.push_back((*got)[(static_cast<std::size_t>(y) * (kOddW + 1) + kOddW) * 3 + c]);
    }
  }
  EXPECT_LT(mean_abs_error(pad_col, last_col), kMaxMeanAbsError);
}

TEST_F(VideoTest, UnwritableDirectoryNamesThePath) {
  fs::path mp4 = dir_ / "missing" / "clip.mp4";
  Result<VideoWriter> w = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.error().context, mp4.string());
  EXPECT_NE(w.error().message.find("does not exist"), std::string::npos) << w.error().what();
  EXPECT_TRUE(listing().empty());

  if (::geteuid() != 0) {  // root writes into read-only directories
    fs::path ro = dir_ / "ro";
    fs::create_directory(ro);
    fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
    Result<VideoWriter> r = VideoWriter::open(ro / "clip.mp4", kWidth, kHeight, kFps);
    fs::permissions(ro, fs::perms::owner_all);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().context, (ro / "clip.mp4").string());
    EXPECT_TRUE(fs::is_empty(ro));
  }
}

TEST_F(VideoTest, WrongFrameSizeIsRefusedAndTheWriterStaysUsable) {
  fs::path mp4 = dir_ / "clip.mp4";
  Result<VideoWriter> w = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_TRUE(w.ok()) << w.error().what();
  std::vector<std::uint8_t> small(kWidth * kHeight * 3 - 3);
  Status s = w->write(small);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().context, mp4.string());
  EXPECT_NE(s.error().message.find("64x48x3"), std::string::npos) << s.error().what();
  EXPECT_FALSE(w->write({}).ok());
  ASSERT_TRUE(w->write(synthetic_frame(0)).ok());
  ASSERT_TRUE(w->close().ok());
  Result<VideoInfo> info = read_video_info(mp4);
  ASSERT_TRUE(info.ok()) << info.error().what();
  EXPECT_EQ(info->frames, 1);
}

TEST_F(VideoTest, BadSizeAndFpsAreRefused) {
  fs::path mp4 = dir_ / "clip.mp4";
  for (auto [w, h] : {std::pair{0, 48}, {1, 48}, {64, 1}, {-64, 48}, {16385, 48}, {64, 16385}}) {
    Result<VideoWriter> r = VideoWriter::open(mp4, w, h, kFps);
    ASSERT_FALSE(r.ok()) << w << "x" << h;
    EXPECT_EQ(r.error().context, mp4.string());
    EXPECT_NE(r.error().message.find(fmt::format("{}x{}", w, h)), std::string::npos)
        << r.error().what();
  }
  for (double fps :
       {0.0, -24.0, 0.001, 0.5, 1000.5, std::nan(""), std::numeric_limits<double>::infinity()}) {
    Result<VideoWriter> r = VideoWriter::open(mp4, kWidth, kHeight, fps);
    ASSERT_FALSE(r.ok()) << fps;
    EXPECT_NE(r.error().message.find("fps"), std::string::npos) << r.error().what();
  }
  EXPECT_TRUE(listing().empty());
  // The bounds themselves are accepted.
  Result<VideoWriter> lo = VideoWriter::open(dir_ / "lo.mp4", 2, 2, 1.0);
  EXPECT_TRUE(lo.ok()) << lo.error().what();
  Result<VideoWriter> hi = VideoWriter::open(dir_ / "hi.mp4", kWidth, kHeight, 1000.0);
  EXPECT_TRUE(hi.ok()) << hi.error().what();
}

TEST_F(VideoTest, CloseErrorsLeaveNothing) {
  fs::path mp4 = dir_ / "clip.mp4";
  Result<VideoWriter> empty = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_TRUE(empty.ok()) << empty.error().what();
  Status s = empty->close();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().context, mp4.string());
  EXPECT_TRUE(listing().empty());

  Result<VideoWriter> w = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_TRUE(w.ok()) << w.error().what();
  ASSERT_TRUE(w->write(synthetic_frame(0)).ok());
  ASSERT_TRUE(w->close().ok());
  EXPECT_FALSE(w->close().ok());
  EXPECT_FALSE(w->write(synthetic_frame(1)).ok());
  EXPECT_EQ(listing(), std::vector<std::string>{"clip.mp4"});
}

TEST_F(VideoTest, OnePathHasOneLiveWriter) {
  fs::path mp4 = dir_ / "clip.mp4";
  Result<VideoWriter> first = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_TRUE(first.ok()) << first.error().what();
  Result<VideoWriter> second = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().context, mp4.string());
  ASSERT_TRUE(first->write(synthetic_frame(0)).ok());
  ASSERT_TRUE(first->close().ok());
  Result<VideoWriter> third = VideoWriter::open(mp4, kWidth, kHeight, kFps);
  EXPECT_TRUE(third.ok()) << third.error().what();
}

TEST_F(VideoTest, ReaderErrorsNameThePath) {
  fs::path missing = dir_ / "missing.mp4";
  Result<VideoInfo> info = read_video_info(missing);
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.error().context, missing.string());

  fs::path junk = dir_ / "junk.mp4";
  std::ofstream(junk) << "not a video";
  Result<VideoInfo> bad = read_video_info(junk);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().context, junk.string());

  fs::path mp4 = dir_ / "clip.mp4";
  ASSERT_TRUE(write_clip(mp4, 3).ok());
  Result<std::vector<std::uint8_t>> past = read_video_frame(mp4, 3);
  ASSERT_FALSE(past.ok());
  EXPECT_EQ(past.error().context, mp4.string());
  EXPECT_FALSE(read_video_frame(mp4, -1).ok());
}

}  // namespace
}  // namespace farm::pipeline
