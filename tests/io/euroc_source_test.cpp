// EuRoC folder source on the real V1_01 micro dataset.
#include "core/io/euroc_source.h"

#include <gtest/gtest.h>

#include <zlib.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <vector>

#include "core/io/image_header.h"

#include "test_paths.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {
const std::string kRoot = test::dataDir() + "/euroc_v1_01_micro_kimera";

SourceConfig eurocConfig(const std::string& path) {
  SourceConfig c;
  c.type = "euroc";
  c.path = path;
  c.topics = {{"imu0", "imu"}, {"cam0", "cam0"}, {"cam1", "cam1"}};
  c.stereo_pairs = {{"cam0", "cam1"}};
  return c;
}

// A writable copy of the micro dataset with only the first `images` stereo pairs.
fs::path copyDataset(const std::string& name, size_t images) {
  const fs::path dst = test::scratchDir(name) / "mav0";
  for (const char* cam : {"cam0", "cam1"}) {
    fs::create_directories(dst / cam / "data");
    fs::copy_file(fs::path(kRoot) / "mav0" / cam / "sensor.yaml", dst / cam / "sensor.yaml");
    std::ifstream in(fs::path(kRoot) / "mav0" / cam / "data.csv");
    std::ofstream out(dst / cam / "data.csv");
    std::string line;
    size_t n = 0;
    while (std::getline(in, line) && n <= images) {
      out << line << "\n";
      if (line[0] != '#') {
        const std::string file = line.substr(line.find(',') + 1);
        fs::copy_file(fs::path(kRoot) / "mav0" / cam / "data" / file, dst / cam / "data" / file);
      }
      ++n;
    }
  }
  fs::create_directories(dst / "imu0");
  std::ifstream in(fs::path(kRoot) / "mav0/imu0/data.csv");
  std::ofstream out(dst / "imu0/data.csv");
  std::string line;
  for (int i = 0; i < 200 && std::getline(in, line); ++i) out << line << "\n";
  return dst;
}
}  // namespace

TEST(EurocSource, RealMicroDatasetStereoMergedAndImuComplete) {
  auto src = makeSource(eurocConfig(kRoot), {});
  EXPECT_EQ(src->sensors(), (std::vector<std::string>{"cam0", "imu"}));
  EXPECT_EQ(src->startTime(), 1403715273262142976LL);
  Measurement m;
  size_t imu = 0, frames = 0;
  sod_time_ns last = 0, first_frame = 0;
  while (src->next(m)) {
    ASSERT_GE(m.t, last);
    last = m.t;
    if (m.kind == SOD_MEAS_IMU) {
      if (imu == 0) {
        EXPECT_DOUBLE_EQ(m.imu.gyro[0], -0.0020943951023931952);
        EXPECT_DOUBLE_EQ(m.imu.acc[0], 9.0874956666666655);
      }
      ++imu;
    } else {
      ASSERT_EQ(m.kind, SOD_MEAS_IMAGE);
      ASSERT_EQ(m.images.size(), 2u);
      EXPECT_EQ(m.sensor, "cam0");
      for (const auto& v : m.images) {
        EXPECT_EQ(v.width, 752u);
        EXPECT_EQ(v.height, 480u);
        EXPECT_EQ(v.encoding, SOD_IMAGE_MONO8);
      }
      if (frames == 0) first_frame = m.t;
      ++frames;
    }
  }
  EXPECT_EQ(imu, 29120u);  // README: 29120 rows
  EXPECT_EQ(frames, 40u);  // 40 stereo pairs
  EXPECT_EQ(first_frame, 1403715273262142976LL);
  EXPECT_EQ(src->stats().unpaired_stereo, 0u);
  EXPECT_DOUBLE_EQ(src->progress(), 1.0);
}

TEST(EurocSource, ParentFolderAndDurationCrop) {
  SourceConfig cfg = eurocConfig(kRoot + "/mav0");
  cfg.duration_s = 0.5;
  auto src = makeSource(cfg, {});
  Measurement m;
  size_t frames = 0, imu = 0;
  while (src->next(m)) (m.kind == SOD_MEAS_IMAGE ? frames : imu)++;
  EXPECT_EQ(frames, 11u);  // 20 Hz, both ends included
  EXPECT_EQ(imu, 101u);    // 200 Hz
  // Every row looked at is accounted for, images skipped undecoded past the crop too.
  for (const auto& [name, st] : src->stats().streams)
    EXPECT_EQ(st.read, st.delivered + st.droppedTotal()) << name;
  const StreamStats& cam0 = src->stats().streams.at("cam0");
  EXPECT_EQ(cam0.delivered, 11u);
  EXPECT_EQ(cam0.read, 40u);  // every row of its data.csv
  EXPECT_EQ(cam0.dropped.at("outside_crop"), 29u);
}

TEST(EurocCalibration, CameraAndImuYaml) {
  const auto c = readEurocCamera(kRoot + "/mav0/cam0");
  EXPECT_EQ(c.width, 752u);
  EXPECT_EQ(c.height, 480u);
  EXPECT_DOUBLE_EQ(c.intrinsics[0], 458.654);
  EXPECT_DOUBLE_EQ(c.intrinsics[3], 248.375);
  EXPECT_EQ(c.camera_model, "pinhole");
  EXPECT_EQ(c.distortion_model, "radial-tangential");
  ASSERT_EQ(c.distortion.size(), 4u);
  EXPECT_DOUBLE_EQ(c.distortion[0], -0.28340811);
  EXPECT_DOUBLE_EQ(c.rate_hz, 20.0);
  EXPECT_NEAR(c.T_B_S.translation.x(), -0.0216401454975, 1e-12);
  const Eigen::Matrix3d R = c.T_B_S.rotation.toRotationMatrix();
  EXPECT_NEAR(R(0, 1), -0.999880929698, 1e-6);
  EXPECT_NEAR(R(1, 0), 0.999557249008, 1e-6);
  const ImuNoise n = readEurocImuNoise(kRoot + "/mav0/imu0");
  EXPECT_DOUBLE_EQ(n.gyro_noise_density, 1.6968e-04);
  EXPECT_DOUBLE_EQ(n.gyro_random_walk, 1.9393e-05);
  EXPECT_DOUBLE_EQ(n.acc_noise_density, 2.0e-3);
  EXPECT_DOUBLE_EQ(n.acc_random_walk, 3.0e-3);
  EXPECT_THROW(readEurocCamera(kRoot + "/mav0/imu0"), SourceError);  // no intrinsics
}

TEST(EurocSource, MalformedRowNamesFileAndLine) {
  const fs::path mav0 = copyDataset("euroc_bad_row", 3);
  { std::ofstream(mav0 / "imu0/data.csv", std::ios::app) << "1403715274262142976,0.1,0.2\n"; }
  try {
    makeSource(eurocConfig(mav0.string()), {});
    FAIL() << "expected SourceError";
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find("imu0/data.csv:201: expected 7 columns, got 3"),
              std::string::npos)
        << e.what();
  }
}

TEST(EurocSource, MissingImageNamesTheFile) {
  const fs::path mav0 = copyDataset("euroc_missing_image", 3);
  fs::remove(mav0 / "cam1/data/1403715273312143104.png");
  auto src = makeSource(eurocConfig(mav0.string()), {});
  Measurement m;
  try {
    while (src->next(m)) {
    }
    FAIL() << "expected SourceError";
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find("cam1/data/1403715273312143104.png"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(makeSource(eurocConfig("/nonexistent_euroc"), {}), SourceError);
}

namespace {

// Rewrites a camera CSV with its data rows in reverse order (the header line stays first).
void reverseRows(const fs::path& csv) {
  std::ifstream in(csv);
  std::vector<std::string> rows;
  std::string header, line;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#')
      header = line;
    else if (!line.empty())
      rows.push_back(line);
  }
  in.close();
  std::ofstream out(csv);
  out << header << "\n";
  for (auto it = rows.rbegin(); it != rows.rend(); ++it) out << *it << "\n";
}

size_t countFrames(Source& src) {
  Measurement m;
  size_t frames = 0;
  while (src.next(m)) frames += m.kind == SOD_MEAS_IMAGE;
  return frames;
}

}  // namespace

// cam0/cam1 CSVs written newest first: every frame but the first used to be dropped as out of
// order (exit 0, no frames). The rows are sorted now, with a warning among the source's events.
TEST(EurocSource, RowsInReverseOrderAreSortedWithAWarning) {
  const fs::path clean = copyDataset("euroc_forward", 6);
  const fs::path mav0 = copyDataset("euroc_reversed", 6);
  reverseRows(mav0 / "cam0/data.csv");
  reverseRows(mav0 / "cam1/data.csv");
  auto a = makeSource(eurocConfig(clean.string()), {});
  auto b = makeSource(eurocConfig(mav0.string()), {});
  const std::string events = [&] {
    std::string s;
    for (const auto& e : b->stats().events) s += e + "\n";
    return s;
  }();
  EXPECT_NE(events.find("warning: " + (mav0 / "cam0/data.csv").string() +
                        ": 5 of 6 rows have a stamp before the previous row's: sorted by stamp"),
            std::string::npos)
      << events;
  const size_t frames = countFrames(*a);
  EXPECT_GE(frames, 5u);
  EXPECT_EQ(countFrames(*b), frames);
  EXPECT_EQ(b->stats().dropped_out_of_order, 0u);
}

// An image name with '..' or an absolute path was followed out of the camera's data/ folder.
TEST(EurocSource, ImageNamesLeavingTheDataFolderAreRejected) {
  for (const std::string name : {"../../imu0/data.csv", "/etc/passwd", "sub/../../x.png"}) {
    const fs::path mav0 = copyDataset("euroc_dotdot", 3);
    {
      std::ofstream(mav0 / "cam0/data.csv", std::ios::app)
          << "1403715274262142976," << name << "\n";
    }
    try {
      makeSource(eurocConfig(mav0.string()), {});
      ADD_FAILURE() << "expected SourceError for " << name;
    } catch (const SourceError& e) {
      EXPECT_NE(std::string(e.what()).find("cam0/data.csv:5: image file name '" + name +
                                           "' leaves the camera's data/ folder"),
                std::string::npos)
          << e.what();
    }
  }
  // A folder name in source.topics is one name of mav0 too.
  const fs::path mav0 = copyDataset("euroc_dotdot_folder", 3);
  SourceConfig c = eurocConfig(mav0.string());
  c.topics = {{"imu0", "imu"}, {"../mav0/cam0", "cam0"}};
  c.stereo_pairs.clear();
  EXPECT_THROW(makeSource(c, {}), SourceError);
}

namespace {

// A valid 8-bit grayscale PNG of width x height, all black, written without ever holding or
// compressing the decoded image: every row (a filter byte and `width` zeros) deflates to the
// same bytes after a full flush (which resets the compressor), so the row's compressed form is
// repeated `height` times, and the zlib checksum of all rows is combined from one row's.
void writeBlackPng(const fs::path& file, uint32_t width, uint32_t height) {
  const std::vector<uint8_t> row(width + 1, 0);
  z_stream z{};
  ASSERT_EQ(deflateInit(&z, Z_BEST_COMPRESSION), Z_OK);
  std::vector<uint8_t> buf(2 * row.size() + 1024);
  const auto pass = [&](const uint8_t* in, size_t n, int flush) {
    z.next_in = const_cast<uint8_t*>(in);
    z.avail_in = static_cast<uInt>(n);
    z.next_out = buf.data();
    z.avail_out = static_cast<uInt>(buf.size());
    EXPECT_NE(deflate(&z, flush), Z_STREAM_ERROR);
    EXPECT_EQ(z.avail_in, 0u);
    return std::vector<uint8_t>(buf.data(), buf.data() + (buf.size() - z.avail_out));
  };
  const std::vector<uint8_t> first = pass(row.data(), row.size(), Z_FULL_FLUSH);  // + header
  const std::vector<uint8_t> again = pass(row.data(), row.size(), Z_FULL_FLUSH);
  std::vector<uint8_t> finish = pass(nullptr, 0, Z_FINISH);  // final block + checksum
  deflateEnd(&z);
  // The premise: a row after a full flush compresses to what the first row did, header aside.
  ASSERT_EQ(std::vector<uint8_t>(first.begin() + 2, first.end()), again);
  const uLong row_adler = adler32(adler32(0, nullptr, 0), row.data(), row.size());
  uLong adler = row_adler;
  for (uint32_t r = 1; r < height; ++r)
    adler = adler32_combine(adler, row_adler, static_cast<z_off_t>(row.size()));
  finish.resize(finish.size() - 4);
  for (int k = 3; k >= 0; --k) finish.push_back(static_cast<uint8_t>(adler >> (8 * k)));
  std::vector<uint8_t> idat = first;
  for (uint32_t r = 1; r < height; ++r) idat.insert(idat.end(), again.begin(), again.end());
  idat.insert(idat.end(), finish.begin(), finish.end());
  std::ofstream out(file, std::ios::binary);
  const auto be32 = [](uint32_t v) {
    return std::string{char(v >> 24), char(v >> 16), char(v >> 8), char(v)};
  };
  const auto chunk = [&](const std::string& type, const std::string& data) {
    const std::string td = type + data;
    const uint32_t crc = crc32(0, reinterpret_cast<const Bytef*>(td.data()), td.size());
    out << be32(static_cast<uint32_t>(data.size())) << td << be32(crc);
  };
  out << "\x89PNG\r\n\x1a\n";
  chunk("IHDR", be32(width) + be32(height) + std::string{8, 0, 0, 0, 0});
  chunk("IDAT", std::string(idat.begin(), idat.end()));
  chunk("IEND", "");
}

}  // namespace

// A 30000 x 30000 PNG (under 1 MB on disk) was decoded: 900 MB of pixels per frame. The header
// is read first now and the image refused, naming its size and the limit.
TEST(EurocSource, HugeImageIsRefusedBeforeDecoding) {
  const fs::path mav0 = copyDataset("euroc_huge_png", 3);
  const std::string victim = "1403715273312143104.png";
  writeBlackPng(mav0 / "cam1/data" / victim, 30000, 30000);
  EXPECT_LT(fs::file_size(mav0 / "cam1/data" / victim), 2u << 20);
  auto src = makeSource(eurocConfig(mav0.string()), {});
  try {
    countFrames(*src);
    FAIL() << "expected SourceError";
  } catch (const SourceError& e) {
    EXPECT_NE(std::string(e.what()).find(victim + ": PNG image of 30000 x 30000 px is not decoded"),
              std::string::npos)
        << e.what();
  }
}

// The PNG writer above makes images the source decodes (so the huge one is a real image too).
TEST(EurocSource, StreamedPngDecodes) {
  const fs::path mav0 = copyDataset("euroc_black_png", 3);
  writeBlackPng(mav0 / "cam1/data/1403715273312143104.png", 752, 480);
  auto src = makeSource(eurocConfig(mav0.string()), {});
  Measurement m;
  bool found = false;
  while (src->next(m)) {
    if (m.kind != SOD_MEAS_IMAGE || m.t != 1403715273312143104LL) continue;
    ASSERT_EQ(m.images.size(), 2u);
    const ImageData& right = m.images[1];
    EXPECT_EQ(right.width, 752u);
    EXPECT_EQ(right.height, 480u);
    EXPECT_TRUE(
        std::all_of(right.data.begin(), right.data.end(), [](uint8_t v) { return v == 0; }));
    found = true;
  }
  EXPECT_TRUE(found);
}

// The header reader on the formats it knows, and on what it must refuse.
TEST(ImageHeader, FormatsAndMalformedHeaders) {
  std::string why;
  const fs::path dir = test::scratchDir("image_header");
  writeBlackPng(dir / "a.png", 752, 480);
  auto h = readImageHeader((dir / "a.png").string(), why);
  ASSERT_TRUE(h) << why;
  EXPECT_EQ(h->format, "PNG");
  EXPECT_EQ(h->width, 752u);
  EXPECT_EQ(h->height, 480u);
  const std::string pgm = "P5\n# comment\n640 480\n255\n";
  h = parseImageHeader(reinterpret_cast<const uint8_t*>(pgm.data()), pgm.size(), why);
  ASSERT_TRUE(h) << why;
  EXPECT_EQ(h->width, 640u);
  EXPECT_EQ(h->height, 480u);
  // JPEG: SOI, an APP0 segment, then SOF0 with height 480 and width 752.
  const uint8_t jpg[] = {0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x04, 0x00, 0x00, 0xFF, 0xC0, 0x00,
                         0x0B, 0x08, 0x01, 0xE0, 0x02, 0xF0, 0x01, 0x01, 0x11, 0x00};
  h = parseImageHeader(jpg, sizeof jpg, why);
  ASSERT_TRUE(h) << why;
  EXPECT_EQ(h->format, "JPEG");
  EXPECT_EQ(h->width, 752u);
  EXPECT_EQ(h->height, 480u);
  const uint8_t garbage[] = {'G', 'I', 'F', '8', '9', 'a'};
  EXPECT_FALSE(parseImageHeader(garbage, sizeof garbage, why));
  EXPECT_NE(why.find("unknown image format"), std::string::npos);
  const uint8_t short_png[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n', 0, 0};
  EXPECT_FALSE(parseImageHeader(short_png, sizeof short_png, why));
}
