// OMG CDR (XCDR1, the representation ROS 2 puts on the wire and in its bags) for the plain
// structs of ROS 2 messages.
//
// A serialized message starts with a 4-byte encapsulation header: 0x00 0x00 (CDR, big-endian)
// or 0x00 0x01 (CDR, little-endian), then two option bytes. Every primitive is aligned to its own
// size (1, 2, 4 or 8 bytes) counted from the first byte after that header. A string is a uint32
// length that includes the terminating NUL, then the bytes and the NUL; a sequence is a uint32
// element count, then the elements; a fixed array is its elements alone. Structs are their
// members in order, without padding of their own.
//
// CdrReader checks every read against the end of the buffer and every sequence length against
// what is left, so a corrupt or hostile buffer ends in a CdrError (with the byte offset), never
// in an out-of-bounds read or an allocation larger than the buffer. CdrWriter writes
// little-endian CDR.
#pragma once

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace superodom::ros2 {

class CdrError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class CdrReader {
 public:
  // `data` must outlive the reader. Throws CdrError for a missing or unsupported header.
  CdrReader(const uint8_t* data, size_t size);

  bool bigEndian() const { return big_endian_; }
  size_t offset() const { return pos_; }  // from the start of the buffer (header included)
  size_t remaining() const { return size_ - pos_; }

  uint8_t u8();
  int8_t i8() { return static_cast<int8_t>(u8()); }
  bool boolean() { return u8() != 0; }
  uint16_t u16() { return scalar<uint16_t>(); }
  int16_t i16() { return scalar<int16_t>(); }
  uint32_t u32() { return scalar<uint32_t>(); }
  int32_t i32() { return scalar<int32_t>(); }
  uint64_t u64() { return scalar<uint64_t>(); }
  int64_t i64() { return scalar<int64_t>(); }
  float f32() { return scalar<float>(); }
  double f64() { return scalar<double>(); }
  std::string string();
  // uint8[] / byte sequences: the count and a pointer into the buffer (no copy).
  const uint8_t* bytes(uint32_t& count);
  // Element count of a sequence whose elements are at least `min_element_size` bytes each:
  // a count that cannot fit in what is left is refused here, before anything is allocated.
  uint32_t sequenceLength(size_t min_element_size);
  void f64Array(double* out, size_t n);
  void bytesArray(uint8_t* out, size_t n);

  [[noreturn]] void fail(const std::string& what) const;

 private:
  template <typename T>
  T scalar() {
    align(sizeof(T));
    need(sizeof(T));
    T v;
    if (big_endian_) {
      uint8_t b[sizeof(T)];
      for (size_t k = 0; k < sizeof(T); ++k) b[k] = data_[pos_ + sizeof(T) - 1 - k];
      std::memcpy(&v, b, sizeof(T));
    } else {
      std::memcpy(&v, data_ + pos_, sizeof(T));
    }
    pos_ += sizeof(T);
    return v;
  }
  void align(size_t n);
  void need(size_t n) const;

  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 4;
  bool big_endian_ = false;
};

class CdrWriter {
 public:
  CdrWriter();  // writes the little-endian encapsulation header

  void u8(uint8_t v) { buf_.push_back(v); }
  void i8(int8_t v) { u8(static_cast<uint8_t>(v)); }
  void boolean(bool v) { u8(v ? 1 : 0); }
  void u16(uint16_t v) { scalar(v); }
  void i16(int16_t v) { scalar(v); }
  void u32(uint32_t v) { scalar(v); }
  void i32(int32_t v) { scalar(v); }
  void u64(uint64_t v) { scalar(v); }
  void i64(int64_t v) { scalar(v); }
  void f32(float v) { scalar(v); }
  void f64(double v) { scalar(v); }
  void string(const std::string& s);
  void bytes(const uint8_t* data, size_t n);  // uint8[]: count, then the bytes
  void f64Array(const double* v, size_t n);
  void bytesArray(const uint8_t* v, size_t n) { buf_.insert(buf_.end(), v, v + n); }
  // Makes room for `n` more bytes (large payloads).
  void reserve(size_t n) { buf_.reserve(buf_.size() + n); }

  const std::vector<uint8_t>& data() const { return buf_; }
  std::vector<uint8_t> take() { return std::move(buf_); }

 private:
  template <typename T>
  void scalar(T v) {
    align(sizeof(T));
    const size_t at = buf_.size();
    buf_.resize(at + sizeof(T));
    std::memcpy(buf_.data() + at, &v, sizeof(T));  // the host is little-endian
  }
  void align(size_t n) {
    while ((buf_.size() - 4) % n != 0) buf_.push_back(0);
  }

  std::vector<uint8_t> buf_;
};

}  // namespace superodom::ros2
