// The k-nearest selections of DynamicOctreeMap's k-NN searches (internal to plugins/lidar; in a
// header of their own so that tests can hold them against each other).
//
// A search offers every candidate within the current bound to accept(p, d2) with its exact
// squared distance [m^2]; the selection keeps the k nearest, nearest first, and once it holds k
// it lowers bound2 to the k-th distance (the search prunes every box beyond it). Ties: the
// farthest held entry is evicted before a new one is placed, and a new entry goes after the held
// entries of equal distance, so the result depends only on the order of the offers.
#pragma once

#include "dynamic_octree_map.h"

#include <Eigen/Core>

#include <cstdint>
#include <limits>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace superodom {
namespace lidar {
namespace detail {

// k <= 32, with the candidates' points in a fixed pool and only their distances and pool slots
// kept sorted: an insertion moves 9 bytes per entry instead of a 32-byte Neighbor (once the
// largest single cost of a k-NN query in the LIO profile). The reference for Knn8Collector.
struct SmallKnnCollector {
  static constexpr int kMaxK = 32;
  int k;
  double bound2;
  int n = 0;
  double d2[kMaxK];     // ascending
  uint8_t slot[kMaxK];  // pool slot of the i-th nearest
  Eigen::Vector3d pool[kMaxK];
  SmallKnnCollector(int k_, double b) : k(k_), bound2(b) {}
  void reset(double b) {
    bound2 = b;
    n = 0;
  }
  double distance(int i) const { return d2[i]; }
  void accept(const Eigen::Vector3d& p, double d) {
    if (d > bound2) return;
    int s = n;
    if (n == k) s = slot[--n];  // the farthest leaves; its slot takes p
    pool[s] = p;
    int i = n++;
    while (i > 0 && d2[i - 1] > d) {
      d2[i] = d2[i - 1];
      slot[i] = slot[i - 1];
      --i;
    }
    d2[i] = d;
    slot[i] = static_cast<uint8_t>(s);
    if (n == k) bound2 = d2[k - 1];
  }
  // The n neighbours found, nearest first, into dst[0, n).
  void write(Neighbor* dst) const {
    for (int i = 0; i < n; ++i) dst[i] = Neighbor{pool[slot[i]], d2[i]};
  }
  void write(std::vector<Neighbor>* out) const {
    const size_t start = out->size();
    out->resize(start + static_cast<size_t>(n));
    write(out->data() + start);
  }
};

#if defined(__SSE2__)
// The same selection as SmallKnnCollector for k <= 8 (the ICP's k = 8 and k = 1), without a
// data-dependent branch per shifted entry: the insertion point comes from one 8-wide compare, and
// the sorted distances and their pool slots are shifted by masks. The store that ends
// SmallKnnCollector's insertion loop was the hottest instruction of the k-NN's leaf scan (perf on
// the 300-scan map benchmark: its mispredicted exits); this selection took 3-5 % off that
// benchmark's octree time (interleaved runs). The same entries in the same order as
// SmallKnnCollector for any sequence of offers (test_lidar_octree).
struct Knn8Collector {
  static constexpr int kCap = 8;
  int k;
  double bound2;
  int n = 0;
  alignas(16) double lane[kCap + 2];  // lane[0] = -inf; lane[1 + i]: the i-th nearest's squared
                                      // distance, ascending, +inf from n on
  uint64_t slots = 0;                 // byte i: pool slot of the i-th nearest
  Eigen::Vector3d pool[kCap];
  Knn8Collector(int k_, double b) : k(k_) { reset(b); }
  double distance(int i) const { return lane[1 + i]; }
  void reset(double b) {
    bound2 = b;
    n = 0;
    lane[0] = -std::numeric_limits<double>::infinity();
    for (int i = 1; i < kCap + 2; ++i) lane[i] = std::numeric_limits<double>::infinity();
  }
  int slot(int i) const { return static_cast<int>((slots >> (8 * i)) & 0xff); }
  void accept(const Eigen::Vector3d& p, double d) {
    if (d > bound2) return;
    int s = n;
    double* const d2 = lane + 1;
    if (n == k) {  // the farthest leaves first; its slot takes p
      s = slot(--n);
      d2[n] = std::numeric_limits<double>::infinity();
    }
    pool[s] = p;
    // Entries farther than d move up by one: per pair, new = cur > d ? (prev > d ? prev : d) : cur.
    const __m128d vd = _mm_set1_pd(d);
    __m128d out[kCap / 2];
    int farther = 0;  // bit i: d2[i] > d
    for (int g = 0; g < kCap / 2; ++g) {
      const __m128d cur = _mm_loadu_pd(d2 + 2 * g);
      const __m128d prev = _mm_loadu_pd(d2 + 2 * g - 1);
      const __m128d gt = _mm_cmpgt_pd(cur, vd), pgt = _mm_cmpgt_pd(prev, vd);
      const __m128d moved = _mm_or_pd(_mm_and_pd(pgt, prev), _mm_andnot_pd(pgt, vd));
      out[g] = _mm_or_pd(_mm_and_pd(gt, moved), _mm_andnot_pd(gt, cur));
      farther |= _mm_movemask_pd(gt) << (2 * g);
    }
    for (int g = 0; g < kCap / 2; ++g) _mm_storeu_pd(d2 + 2 * g, out[g]);
    const int pos = __builtin_ctz(static_cast<unsigned>(farther) | (1u << kCap));  // <= n < 8
    const uint64_t below = (uint64_t{1} << (8 * pos)) - 1;                         // bytes [0, pos)
    slots = (slots & below) | ((slots << 8) & ~(below | (uint64_t{0xff} << (8 * pos)))) |
            (static_cast<uint64_t>(s) << (8 * pos));
    if (++n == k) bound2 = d2[k - 1];
  }
  void write(Neighbor* dst) const {
    for (int i = 0; i < n; ++i) dst[i] = Neighbor{pool[slot(i)], distance(i)};
  }
  void write(std::vector<Neighbor>* out) const {
    const size_t start = out->size();
    out->resize(start + static_cast<size_t>(n));
    write(out->data() + start);
  }
};
#endif

}  // namespace detail
}  // namespace lidar
}  // namespace superodom
