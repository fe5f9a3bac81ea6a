#include "core/io/image_header.h"

#include <algorithm>
#include <fstream>
#include <vector>

namespace superodom {
namespace {

uint32_t be32(const uint8_t* p) {
  return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | uint32_t(p[3]);
}
uint32_t be16(const uint8_t* p) { return uint32_t(p[0]) << 8 | uint32_t(p[1]); }
uint32_t le32(const uint8_t* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}

// PNG (ISO/IEC 15948): the 8-byte signature, then the IHDR chunk: length, "IHDR", width and
// height as big-endian uint32.
std::optional<ImageHeader> png(const uint8_t* b, size_t n, std::string& why) {
  if (n < 24 || b[12] != 'I' || b[13] != 'H' || b[14] != 'D' || b[15] != 'R') {
    why = "PNG without an IHDR chunk";
    return std::nullopt;
  }
  return ImageHeader{"PNG", be32(b + 16), be32(b + 20)};
}

// JPEG (ITU T.81): segments after SOI; the frame header (SOFn: C0..CF except C4 DHT, C8 JPG and
// CC DAC) holds precision, height, width. Other segments are skipped by their length.
std::optional<ImageHeader> jpeg(const uint8_t* b, size_t n, std::string& why) {
  size_t p = 2;
  while (p + 4 <= n) {
    if (b[p] != 0xFF) {
      why = "JPEG segment does not start with a marker at byte " + std::to_string(p);
      return std::nullopt;
    }
    const uint8_t m = b[p + 1];
    if (m == 0xFF) {  // fill byte
      ++p;
      continue;
    }
    if (m == 0xD8 || m == 0x01 || (m >= 0xD0 && m <= 0xD7)) {  // no length
      p += 2;
      continue;
    }
    if (m == 0xD9 || m == 0xDA) break;  // end of image / start of scan before any frame
    const size_t len = be16(b + p + 2);
    if (len < 2) {
      why = "JPEG segment with length " + std::to_string(len);
      return std::nullopt;
    }
    if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) {
      if (p + 9 > n || len < 7) break;
      return ImageHeader{"JPEG", be16(b + p + 7), be16(b + p + 5)};
    }
    p += 2 + len;
  }
  why = "JPEG without a frame header in its first " + std::to_string(n) + " bytes";
  return std::nullopt;
}

// Netpbm P2/P3/P5/P6: the magic, then width and height as decimal text, with whitespace and
// '#' comments between tokens.
std::optional<ImageHeader> pnm(const uint8_t* b, size_t n, std::string& why) {
  size_t p = 2;
  uint64_t v[2] = {0, 0};
  for (uint64_t& x : v) {
    while (p < n) {
      if (b[p] == '#') {
        while (p < n && b[p] != '\n') ++p;
      } else if (b[p] == ' ' || b[p] == '\t' || b[p] == '\n' || b[p] == '\r') {
        ++p;
      } else {
        break;
      }
    }
    size_t digits = 0;
    while (p < n && b[p] >= '0' && b[p] <= '9' && digits < 12) {
      x = x * 10 + (b[p++] - '0');
      ++digits;
    }
    if (digits == 0 || digits == 12) {
      why = "PNM header without a valid width and height";
      return std::nullopt;
    }
  }
  return ImageHeader{"PNM", v[0], v[1]};
}

// BMP: "BM", the BITMAPINFOHEADER's width and height (signed; negative height = top-down) at
// bytes 18 and 22.
std::optional<ImageHeader> bmp(const uint8_t* b, size_t n, std::string& why) {
  if (n < 26) {
    why = "BMP header truncated";
    return std::nullopt;
  }
  const int32_t w = static_cast<int32_t>(le32(b + 18));
  const int32_t h = static_cast<int32_t>(le32(b + 22));
  const auto mag = [](int32_t x) { return x < 0 ? uint64_t(-int64_t(x)) : uint64_t(x); };
  return ImageHeader{"BMP", mag(w), mag(h)};
}

}  // namespace

std::optional<ImageHeader> parseImageHeader(const uint8_t* b, size_t n, std::string& why) {
  static const uint8_t kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (n >= 8 && std::equal(kPng, kPng + 8, b)) return png(b, n, why);
  if (n >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) return jpeg(b, n, why);
  if (n >= 2 && b[0] == 'P' && (b[1] == '2' || b[1] == '3' || b[1] == '5' || b[1] == '6'))
    return pnm(b, n, why);
  if (n >= 2 && b[0] == 'B' && b[1] == 'M') return bmp(b, n, why);
  why = "unknown image format (expected PNG, JPEG, PGM/PPM or BMP)";
  return std::nullopt;
}

std::optional<ImageHeader> readImageHeader(const std::string& path, std::string& why) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    why = "cannot open";
    return std::nullopt;
  }
  // 4 KiB hold every header but a JPEG's behind large metadata segments (EXIF, ICC: up to
  // 64 KiB each); only then is more read, up to 1 MiB.
  std::vector<uint8_t> head;
  for (size_t size : {size_t{4096}, size_t{1} << 20}) {
    const size_t had = head.size();
    head.resize(size);
    in.read(reinterpret_cast<char*>(head.data() + had), static_cast<std::streamsize>(size - had));
    head.resize(had + static_cast<size_t>(in.gcount()));
    why.clear();
    auto h = parseImageHeader(head.data(), head.size(), why);
    const bool jpeg_needs_more = !h && head.size() >= 3 && head[0] == 0xFF && head[1] == 0xD8 &&
                                 why.rfind("JPEG without a frame header", 0) == 0;
    if (h || !jpeg_needs_more || !in) return h;
  }
  return std::nullopt;
}

}  // namespace superodom
