// Image dimensions from a file's header, read before the image is decoded: a 30000 x 30000 PNG
// is a few kilobytes on disk and 900 MB once decoded, so the size is checked first. Knows the
// formats camera datasets are stored in: PNG, JPEG, binary and ASCII PGM/PPM, BMP.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

namespace superodom {

struct ImageHeader {
  std::string format;  // "PNG", "JPEG", "PNM", "BMP"
  uint64_t width = 0, height = 0;
};

// Largest image a source decodes: 16384 px a side and 64 Mi pixels (a 64 MiB mono8 frame).
constexpr uint64_t kMaxImageSide = 16384;
constexpr uint64_t kMaxImagePixels = 64ull << 20;

// Parses the header at the start of `bytes` (the first bytes of a file; JPEG may need more than
// the first kilobytes when large metadata precedes the frame header, see readImageHeader).
// nullopt with `why` set when the format is unknown or the header is malformed.
std::optional<ImageHeader> parseImageHeader(const uint8_t* bytes, size_t size, std::string& why);

// Reads the header of the image file `path` (at most the first 1 MiB). nullopt with `why` set
// when the file cannot be read, the format is unknown or the header is malformed.
std::optional<ImageHeader> readImageHeader(const std::string& path, std::string& why);

}  // namespace superodom
