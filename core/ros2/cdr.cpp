#include "core/ros2/cdr.h"

#include <cstdio>

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "CdrWriter and the little-endian CdrReader path copy host-order scalars");

namespace superodom::ros2 {

CdrReader::CdrReader(const uint8_t* data, size_t size) : data_(data), size_(size) {
  if (size < 4) {
    throw CdrError("CDR data of " + std::to_string(size) +
                   " bytes is shorter than its 4-byte encapsulation header");
  }
  // Representation identifier: {0x00, 0x00} CDR_BE, {0x00, 0x01} CDR_LE (XCDR1). The others
  // (parameter lists 0x0002/0x0003, XCDR2 0x0006..0x000b) lay structs out differently.
  if (data[0] != 0x00 || data[1] > 0x01) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "0x%02x%02x", data[0], data[1]);
    throw CdrError(std::string("unsupported CDR encapsulation ") + buf +
                   " (XCDR1 CDR_LE 0x0001 or CDR_BE 0x0000 expected)");
  }
  big_endian_ = data[1] == 0x00;
}

void CdrReader::fail(const std::string& what) const {
  throw CdrError(what + " at CDR byte " + std::to_string(pos_) + " of " + std::to_string(size_));
}

void CdrReader::need(size_t n) const {
  if (n > size_ - pos_) {
    fail("data ends: " + std::to_string(n) + " bytes needed, " + std::to_string(size_ - pos_) +
         " left");
  }
}

void CdrReader::align(size_t n) {
  // Alignment counts from the first byte after the encapsulation header (offset 4).
  const size_t rel = pos_ - 4;
  const size_t pad = (n - rel % n) % n;
  need(pad);
  pos_ += pad;
}

uint8_t CdrReader::u8() {
  need(1);
  return data_[pos_++];
}

std::string CdrReader::string() {
  const uint32_t len = u32();
  need(len);
  const char* p = reinterpret_cast<const char*>(data_ + pos_);
  pos_ += len;
  if (len == 0) return std::string();  // some writers leave out the NUL of an empty string
  if (p[len - 1] != '\0') {
    pos_ -= len;
    fail("string of length " + std::to_string(len) + " is not NUL-terminated");
  }
  return std::string(p, len - 1);
}

const uint8_t* CdrReader::bytes(uint32_t& count) {
  count = u32();
  need(count);
  const uint8_t* p = data_ + pos_;
  pos_ += count;
  return p;
}

uint32_t CdrReader::sequenceLength(size_t min_element_size) {
  const uint32_t n = u32();
  if (min_element_size > 0 && n > (size_ - pos_) / min_element_size) {
    fail("sequence of " + std::to_string(n) + " elements of at least " +
         std::to_string(min_element_size) + " bytes cannot fit in the " +
         std::to_string(size_ - pos_) + " bytes left");
  }
  return n;
}

void CdrReader::f64Array(double* out, size_t n) {
  if (n == 0) return;
  if (big_endian_) {
    for (size_t k = 0; k < n; ++k) out[k] = f64();
    return;
  }
  align(8);
  need(8 * n);
  std::memcpy(out, data_ + pos_, 8 * n);
  pos_ += 8 * n;
}

void CdrReader::bytesArray(uint8_t* out, size_t n) {
  need(n);
  std::memcpy(out, data_ + pos_, n);
  pos_ += n;
}

CdrWriter::CdrWriter() { buf_ = {0x00, 0x01, 0x00, 0x00}; }

void CdrWriter::string(const std::string& s) {
  u32(static_cast<uint32_t>(s.size() + 1));
  buf_.insert(buf_.end(), s.begin(), s.end());
  buf_.push_back(0);
}

void CdrWriter::bytes(const uint8_t* data, size_t n) {
  u32(static_cast<uint32_t>(n));
  buf_.insert(buf_.end(), data, data + n);
}

void CdrWriter::f64Array(const double* v, size_t n) {
  align(8);
  const size_t at = buf_.size();
  buf_.resize(at + 8 * n);
  std::memcpy(buf_.data() + at, v, 8 * n);
}

}  // namespace superodom::ros2
