// Deterministic random numbers for the simulator. The standard library's distributions are
// implementation-defined (libstdc++ and libc++ give different normals for the same engine), so
// the simulator carries its own generator and transforms: the same seed gives the same bag on
// every platform and compiler.
#pragma once

#include <cmath>
#include <cstdint>
#include <string_view>

namespace superodom::sim {

// SplitMix64 step (Steele, Lea, Flood 2014): used to expand one seed into generator states and to
// hash integers (texture lattices) without correlations between neighbouring inputs.
inline uint64_t splitMix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

inline uint64_t hash64(uint64_t x) {
  uint64_t s = x;
  return splitMix64(s);
}

// FNV-1a of a name, so every sensor gets its own stream: adding a sensor or changing how many
// numbers one sensor draws never changes the noise of another.
inline uint64_t hashName(std::string_view name) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (char c : name) {
    h ^= static_cast<uint8_t>(c);
    h *= 0x100000001b3ull;
  }
  return h;
}

// xoshiro256** (Blackman & Vigna 2018) with Box-Muller normals.
class Rng {
 public:
  explicit Rng(uint64_t seed, std::string_view stream = "") {
    uint64_t s = seed ^ hashName(stream);
    for (auto& w : s_) w = splitMix64(s);
  }

  uint64_t next() {
    const uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  // Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  bool bernoulli(double p) { return uniform() < p; }

  // Standard normal (Box-Muller; the second value of each pair is kept for the next call).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1 = uniform();
    while (u1 <= 0.0) u1 = uniform();
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double a = 6.283185307179586 * u2;
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }
  double normal(double sigma) { return sigma * normal(); }

 private:
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t s_[4];
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace superodom::sim
