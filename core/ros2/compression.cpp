#include "core/ros2/compression.h"

#include <lz4frame.h>
#include <zlib.h>
#include <zstd.h>

#include <algorithm>
#include <limits>

namespace superodom::ros2 {

bool parseCompression(const std::string& name, Compression& out) {
  if (name.empty() || name == "none") {
    out = Compression::kNone;
  } else if (name == "zstd") {
    out = Compression::kZstd;
  } else if (name == "lz4") {
    out = Compression::kLz4;
  } else {
    return false;
  }
  return true;
}

const char* compressionName(Compression c) {
  switch (c) {
    case Compression::kZstd:
      return "zstd";
    case Compression::kLz4:
      return "lz4";
    case Compression::kNone:
    default:
      return "";
  }
}

struct Decompressor::Impl {
  ZSTD_DCtx* zstd = nullptr;
  LZ4F_dctx* lz4 = nullptr;
};

Decompressor::Decompressor() : impl_(std::make_unique<Impl>()) {}

Decompressor::~Decompressor() {
  if (impl_->zstd) ZSTD_freeDCtx(impl_->zstd);
  if (impl_->lz4) LZ4F_freeDecompressionContext(impl_->lz4);
}

void Decompressor::decompress(Compression c, const uint8_t* in, size_t in_size, uint8_t* out,
                              size_t out_size) {
  switch (c) {
    case Compression::kNone:
      if (in_size != out_size) {
        throw CompressionError("uncompressed data of " + std::to_string(in_size) + " bytes where " +
                               std::to_string(out_size) + " are announced");
      }
      std::copy(in, in + in_size, out);
      return;
    case Compression::kZstd: {
      if (!impl_->zstd) impl_->zstd = ZSTD_createDCtx();
      if (!impl_->zstd) throw CompressionError("cannot create a zstd context");
      const size_t r = ZSTD_decompressDCtx(impl_->zstd, out, out_size, in, in_size);
      if (ZSTD_isError(r)) throw CompressionError(std::string("zstd: ") + ZSTD_getErrorName(r));
      if (r != out_size) {
        throw CompressionError("zstd data decompresses to " + std::to_string(r) + " bytes, " +
                               std::to_string(out_size) + " announced");
      }
      return;
    }
    case Compression::kLz4: {
      if (!impl_->lz4) {
        if (LZ4F_isError(LZ4F_createDecompressionContext(&impl_->lz4, LZ4F_VERSION))) {
          throw CompressionError("cannot create an LZ4 context");
        }
      }
      LZ4F_resetDecompressionContext(impl_->lz4);
      size_t in_pos = 0, out_pos = 0;
      while (true) {
        size_t src = in_size - in_pos, dst = out_size - out_pos;
        const size_t r =
            LZ4F_decompress(impl_->lz4, out + out_pos, &dst, in + in_pos, &src, nullptr);
        if (LZ4F_isError(r)) throw CompressionError(std::string("lz4: ") + LZ4F_getErrorName(r));
        in_pos += src;
        out_pos += dst;
        if (r == 0) break;  // frame complete
        if (src == 0 && dst == 0) {
          throw CompressionError(out_pos == out_size
                                     ? "lz4 data decompresses to more bytes than announced (" +
                                           std::to_string(out_size) + ")"
                                     : "lz4 frame ends early (truncated or corrupt)");
        }
      }
      if (out_pos != out_size || in_pos != in_size) {
        throw CompressionError("lz4 data decompresses to " + std::to_string(out_pos) +
                               " bytes from " + std::to_string(in_pos) + " of " +
                               std::to_string(in_size) + " input bytes, " +
                               std::to_string(out_size) + " announced");
      }
      return;
    }
  }
  throw CompressionError("unknown compression");
}

std::vector<uint8_t> Decompressor::decompressZstd(const uint8_t* in, size_t in_size,
                                                  size_t max_size) {
  if (!impl_->zstd) impl_->zstd = ZSTD_createDCtx();
  if (!impl_->zstd) throw CompressionError("cannot create a zstd context");
  ZSTD_DCtx_reset(impl_->zstd, ZSTD_reset_session_only);
  std::vector<uint8_t> out;
  const unsigned long long known = ZSTD_getFrameContentSize(in, in_size);
  if (known != ZSTD_CONTENTSIZE_ERROR && known != ZSTD_CONTENTSIZE_UNKNOWN && known <= max_size) {
    out.reserve(static_cast<size_t>(known));
  }
  ZSTD_inBuffer ib{in, in_size, 0};
  std::vector<uint8_t> block(ZSTD_DStreamOutSize());
  size_t last = 1;
  while (true) {
    ZSTD_outBuffer ob{block.data(), block.size(), 0};
    last = ZSTD_decompressStream(impl_->zstd, &ob, &ib);
    if (ZSTD_isError(last)) throw CompressionError(std::string("zstd: ") + ZSTD_getErrorName(last));
    if (out.size() + ob.pos > max_size) {
      throw CompressionError("zstd data decompresses to more than " + std::to_string(max_size) +
                             " bytes");
    }
    out.insert(out.end(), block.data(), block.data() + ob.pos);
    // Done when the input is consumed and the decoder had nothing more to flush.
    if (ib.pos == ib.size && ob.pos < ob.size) break;
  }
  if (last != 0) throw CompressionError("zstd stream ends early (truncated)");
  return out;
}

std::vector<uint8_t> compress(Compression c, const uint8_t* in, size_t in_size, int level) {
  std::vector<uint8_t> out;
  switch (c) {
    case Compression::kNone:
      out.assign(in, in + in_size);
      return out;
    case Compression::kZstd: {
      out.resize(ZSTD_compressBound(in_size));
      const size_t r = ZSTD_compress(out.data(), out.size(), in, in_size, level);
      if (ZSTD_isError(r)) throw CompressionError(std::string("zstd: ") + ZSTD_getErrorName(r));
      out.resize(r);
      return out;
    }
    case Compression::kLz4: {
      LZ4F_preferences_t prefs{};
      prefs.frameInfo.contentSize = in_size;
      out.resize(LZ4F_compressFrameBound(in_size, &prefs));
      const size_t r = LZ4F_compressFrame(out.data(), out.size(), in, in_size, &prefs);
      if (LZ4F_isError(r)) throw CompressionError(std::string("lz4: ") + LZ4F_getErrorName(r));
      out.resize(r);
      return out;
    }
  }
  throw CompressionError("unknown compression");
}

uint32_t crc32Update(uint32_t crc, const uint8_t* data, size_t n) {
  // zlib takes uInt lengths: feed large buffers in pieces.
  uLong c = crc;
  while (n > 0) {
    const uInt k = static_cast<uInt>(std::min<size_t>(n, std::numeric_limits<uInt>::max() / 2));
    c = ::crc32(c, data, k);
    data += k;
    n -= k;
  }
  return static_cast<uint32_t>(c);
}

uint32_t crc32Combine(uint32_t crc_a, uint32_t crc_b, uint64_t length_b) {
  return static_cast<uint32_t>(::crc32_combine(crc_a, crc_b, static_cast<z_off_t>(length_b)));
}

}  // namespace superodom::ros2
