// Exact Euclidean distance transform of binary maps, for the XLA FFI target in edt_ffi.cc.
//
// Contract (the same as attend_jax.obs.maps.distance_transform, the oracle in the tests): for an (H, W)
// bool map, out(i, j) = sqrtf(float(D2(i, j))) with D2 the exact integer squared distance from cell (i, j)
// to the nearest occupied cell; IEEE sqrt is correctly rounded, so this is the float32 the pure-JAX path
// computes.  A map without any occupied cell is filled with `empty_value`.  With `divide_by_w` every
// distance is then multiplied by the float32 1.0f / W: XLA's algebraic simplifier compiles the JAX path's
// `dist / jnp.float32(n)` into exactly that product (an IEEE division differs in the last bit for ~1/3 of
// the cells), and so does the numpy runtime twin (`* F32(1.0 / n)`); the empty fill is written unchanged.
//
// Algorithm (per map; separable, exact, int32 arithmetic), with Kr / Kc the numbers of occupied rows /
// columns:
//   * "columns first" (the default): g(i, j) = min |i - i'| down each column (two sweeps, vectorised across
//     columns); then per row i, D2(i, j) = min_c g(i, c)^2 + (j - c)^2 in one of two exact ways:
//       - offsets: best(j) = min over |d| <= D of g(i, j + d)^2 + d^2, widening D until
//         (D + 1)^2 >= max_j best(j) (every farther column adds at least that): cheap where the nearest
//         feature is near every cell of the row (dense maps);
//       - candidates: the min over the Kc occupied columns, each a broadcast plus a row of (j - c)^2
//         (sparse maps; taken when the offsets have not converged after 0.4 Kc steps);
//   * "rows first" when Kr * kRowsFirstRatio < Kc: h(r, j) = min |j - j'| along each of the Kr occupied
//     rows (two scalar sweeps), then D2(i, j) = min_r h(r, j)^2 + (i - r)^2, visiting r outward from i and
//     stopping once (i - r)^2 >= max_j D2(i, j).
// Every row loop runs over int32 vectors of kLanes lanes (GCC vector extensions: one AVX2 register, or two
// SSE2 registers in the portable build); the row width is padded to a multiple of kLanes.

#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace attend_edt {

typedef int32_t vi __attribute__((vector_size(32), aligned(4), may_alias));
typedef float vf __attribute__((vector_size(32), aligned(4), may_alias));
constexpr int kLanes = 8;

// larger than every 1-D distance of a map up to 2^20 cells a side; +1 per sweep step cannot overflow int32
constexpr int32_t kFar = 1 << 28;
// rows first only when the occupied rows are this many times fewer than the occupied columns (measured on
// env maps and random masks, scripts/bench_edt.py: the scalar row sweeps make rows first lose otherwise)
constexpr int kRowsFirstRatio = 2;
// widest map side: far^2 = (h + w)^2 plus a squared offset must fit int32
constexpr int kMaxSide = 16384;

#define EDT_INLINE static inline __attribute__((always_inline))

EDT_INLINE vi vload(const int32_t* p) { return *reinterpret_cast<const vi*>(p); }
EDT_INLINE vi vmin(vi a, vi b) { return a < b ? a : b; }
EDT_INLINE vi vmax(vi a, vi b) { return a > b ? a : b; }
EDT_INLINE vi vsplat(int32_t x) { return vi{} + x; }
EDT_INLINE int32_t hmax(vi x) {
  int32_t t = x[0];
  for (int l = 1; l < kLanes; ++l) t = std::max(t, x[l]);
  return t;
}

// Per-thread working memory for maps of one shape (reused across the maps of a batch).
struct Work {
  int h = 0, w = 0, nv = 0, wp = 0;  // map shape; nv vectors of kLanes cover a row, wp = nv * kLanes
  int32_t far = 0;                   // h + w: far^2 exceeds every squared distance of the map
  int g2_stride = 0;                 // 3 wp: row i of g2 holds its w values at [wp, wp + w), far^2 around
  std::vector<int32_t> g;            // (h, wp): column distances of the first pass (rows first: h^2)
  std::vector<int32_t> g2;           // (h, g2_stride): squared column distances, padded for shifted loads
  std::vector<int32_t> sq;           // (w, wp): sq[c * wp + j] = (j - c)^2
  std::vector<int32_t> tail;         // (kLanes,): -1 on the last vector's lanes < w, else 0
  std::vector<int32_t> best;         // (wp,): the output row (runtime-width kernel only)
  std::vector<int> cand;             // occupied row / column indices
  std::vector<uint8_t> col_any;      // (w,)
  std::vector<uint8_t> row_any;      // (h,)
  std::vector<float> stage_buf;      // the map being written, before it is streamed to the output
  float* stage = nullptr;            // 32-byte aligned, h * w + kLanes floats (whole-vector row stores)

  Work(int h_, int w_) : h(h_), w(w_), nv((w_ + kLanes - 1) / kLanes), wp(nv * kLanes) {
    far = h + w;
    g2_stride = 3 * wp;
    g.assign(static_cast<size_t>(h) * wp, 0);
    g2.assign(static_cast<size_t>(h) * g2_stride, far * far);
    sq.assign(static_cast<size_t>(w) * wp, 0);
    for (int c = 0; c < w; ++c)
      for (int j = 0; j < wp; ++j) sq[static_cast<size_t>(c) * wp + j] = (j - c) * (j - c);
    tail.assign(kLanes, 0);
    for (int l = 0; l < kLanes; ++l) tail[l] = (wp - kLanes + l) < w ? -1 : 0;
    best.assign(wp, 0);
    cand.reserve(std::max(h, w));
    col_any.assign(w, 0);
    row_any.assign(h, 0);
    stage_buf.assign(static_cast<size_t>(h) * w + 2 * kLanes, 0.0f);
    stage = stage_buf.data();
    while (reinterpret_cast<uintptr_t>(stage) % 32 != 0) ++stage;
  }
};

// Where a finished map goes: `sink(dst, src, fill, n)` writes n floats to dst, copied from src, or all
// equal to `fill` when src is null.  This is the plain one; edt_ffi.cc passes non-temporal x86 sinks.
struct PlainSink {
  void operator()(float* __restrict dst, const float* __restrict src, float fill, size_t n) const {
    if (src) {
      std::memcpy(dst, src, n * sizeof(float));
    } else {
      std::fill(dst, dst + n, fill);
    }
  }
};

// Row i of the staged map from the exact squared distances in b: whole vectors, the lanes past w landing
// on later rows (written afterwards) or in the stage's padding.
template <int NV>
EDT_INLINE void write_row(const vi* b, float* __restrict stage, int i, const Work& k, bool divide_by_w) {
  const int w = k.w, nv = NV > 0 ? NV : k.nv;
  const vf inv_w = vf{} + 1.0f / static_cast<float>(w);
  float* o = stage + static_cast<size_t>(i) * w;
  for (int q = 0; q < nv; ++q) {
    const vf x = __builtin_convertvector(b[q], vf);
    vf r;
    for (int l = 0; l < kLanes; ++l) r[l] = __builtin_sqrtf(x[l]);
    if (divide_by_w) r = r * inv_w;
    *reinterpret_cast<vf*>(o + q * kLanes) = r;
  }
}

template <int NV>
EDT_INLINE int32_t row_max(const vi* b, int nv_rt) {
  const int nv = NV > 0 ? NV : nv_rt;
  vi t = b[0];
  for (int q = 1; q < nv; ++q) t = vmax(t, b[q]);
  return hmax(t);
}

template <int NV>
EDT_INLINE void columns_first(const uint8_t* __restrict m, float* __restrict out, Work& k, bool divide_by_w,
                              bool offsets) {
  const int h = k.h, w = k.w, wp = k.wp, stride = k.g2_stride;
  const int nv = NV > 0 ? NV : k.nv;
  int32_t* __restrict g = k.g.data();
  vi b_local[NV > 0 ? NV : 1] = {};
  vi* b = NV > 0 ? b_local : reinterpret_cast<vi*>(k.best.data());
  for (int j = 0; j < w; ++j) g[j] = m[j] ? 0 : kFar;
  for (int i = 1; i < h; ++i) {
    const uint8_t* mi = m + static_cast<size_t>(i) * w;
    const int32_t* up = g + static_cast<size_t>(i - 1) * wp;
    int32_t* gi = g + static_cast<size_t>(i) * wp;
    for (int j = 0; j < w; ++j) gi[j] = mi[j] ? 0 : up[j] + 1;
  }
  // backward sweep, and the squares into the padded rows of g2 (an empty column is clamped to `far`, whose
  // square exceeds every real squared distance, so it never wins a minimum)
  const int32_t far = k.far;
  for (int i = h - 1; i >= 0; --i) {
    int32_t* gi = g + static_cast<size_t>(i) * wp;
    if (i < h - 1) {
      const int32_t* dn = g + static_cast<size_t>(i + 1) * wp;
      for (int j = 0; j < w; ++j) gi[j] = std::min(gi[j], dn[j] + 1);
    }
    int32_t* row = k.g2.data() + static_cast<size_t>(i) * stride + wp;
    for (int j = 0; j < w; ++j) {
      const int32_t v = std::min(gi[j], far);
      row[j] = v * v;
    }
  }
  const int* cand = k.cand.data();
  const int nc = static_cast<int>(k.cand.size());
  const int32_t* sq = k.sq.data();
  // offset steps tried before falling back to the nc candidates: a step costs about 2.5 candidates (two
  // shifted rows, and the max that tests convergence)
  const int max_offset = offsets ? std::min(w - 1, nc * 2 / 5) : 0;
  const vi tail = vload(k.tail.data());
  for (int i = 0; i < h; ++i) {
    const int32_t* row = k.g2.data() + static_cast<size_t>(i) * stride + wp;  // row[-wp .. 2 wp) readable
    bool done = false;
    if (max_offset >= 1) {
      // padded lanes j >= w start at 0 and stay 0 (min), so they never hold the max up
      for (int q = 0; q < nv; ++q) b[q] = vload(row + q * kLanes);
      b[nv - 1] &= tail;
      for (int d = 1;; ++d) {
        if (d * d >= row_max<NV>(b, nv)) {
          done = true;
          break;
        }
        if (d > max_offset) break;
        const vi dd = vsplat(d * d);
        for (int q = 0; q < nv; ++q)
          b[q] = vmin(b[q], vmin(vload(row + q * kLanes - d), vload(row + q * kLanes + d)) + dd);
      }
    }
    if (!done) {
      {
        const int c = cand[0];
        const vi v = vsplat(row[c]);
        const int32_t* sqc = sq + static_cast<size_t>(c) * wp;
        for (int q = 0; q < nv; ++q) b[q] = v + vload(sqc + q * kLanes);
      }
      for (int t = 1; t < nc; ++t) {
        const int c = cand[t];
        const vi v = vsplat(row[c]);
        const int32_t* sqc = sq + static_cast<size_t>(c) * wp;
        for (int q = 0; q < nv; ++q) b[q] = vmin(b[q], v + vload(sqc + q * kLanes));
      }
    }
    write_row<NV>(b, out, i, k, divide_by_w);
  }
}

template <int NV>
EDT_INLINE void rows_first(const uint8_t* __restrict m, float* __restrict out, Work& k, bool divide_by_w) {
  const int h = k.h, w = k.w, wp = k.wp;
  const int nv = NV > 0 ? NV : k.nv;
  int32_t* __restrict g = k.g.data();
  vi b_local[NV > 0 ? NV : 1] = {};
  vi* b = NV > 0 ? b_local : reinterpret_cast<vi*>(k.best.data());
  const int* cand = k.cand.data();
  const int nr = static_cast<int>(k.cand.size());
  // first pass, occupied rows only: squared distance along the row to its nearest occupied cell
  for (int t = 0; t < nr; ++t) {
    const int r = cand[t];
    const uint8_t* mr = m + static_cast<size_t>(r) * w;
    int32_t* gr = g + static_cast<size_t>(r) * wp;
    int32_t d = kFar;
    for (int j = 0; j < w; ++j) {
      d = mr[j] ? 0 : d + 1;
      gr[j] = d;
    }
    d = kFar;
    for (int j = w - 1; j >= 0; --j) {
      d = mr[j] ? 0 : d + 1;
      gr[j] = std::min(gr[j], d);
    }
    for (int j = 0; j < w; ++j) gr[j] *= gr[j];  // the row is occupied: every value <= (w - 1)^2
    for (int j = w; j < wp; ++j) gr[j] = 0;
  }
  int above = 0;  // cand[above] is the first occupied row >= i
  for (int i = 0; i < h; ++i) {
    while (above < nr && cand[above] < i) ++above;
    int lo = above - 1, hi = above;  // next candidates below / above, visited in order of |i - r|
    bool first = true;
    while (lo >= 0 || hi < nr) {
      int r;
      if (hi >= nr || (lo >= 0 && i - cand[lo] <= cand[hi] - i)) {
        r = cand[lo--];
      } else {
        r = cand[hi++];
      }
      const int32_t d2 = (i - r) * (i - r);
      const int32_t* gr = g + static_cast<size_t>(r) * wp;
      const vi dd = vsplat(d2);
      if (first) {
        for (int q = 0; q < nv; ++q) b[q] = vload(gr + q * kLanes) + dd;
        first = false;
      } else {
        // padded lanes hold the nearest row's d2, no more than the real lanes' max
        if (d2 >= row_max<NV>(b, nv)) break;  // every remaining row is at least as far: b is final
        for (int q = 0; q < nv; ++q) b[q] = vmin(b[q], vload(gr + q * kLanes) + dd);
      }
    }
    write_row<NV>(b, out, i, k, divide_by_w);
  }
}

// One (h, w) map; `m` is h * w bytes (0 / 1), `out` h * w floats.
template <int NV, class Sink>
EDT_INLINE void edt_map(const uint8_t* __restrict m, float* __restrict out, Work& k, float empty_value,
                        bool divide_by_w, const Sink& sink) {
  const int h = k.h, w = k.w;
  const size_t cells = static_cast<size_t>(h) * w;
  // most env maps are empty (no LIDAR hit, no detected person in the window): one pass over the map's
  // words settles those, and counts the occupied cells (bytes are 0 / 1: the multiply sums a word's bytes)
  int64_t occupied = 0;
  size_t c = 0;
  for (; c + 8 <= cells; c += 8) {
    uint64_t word;
    std::memcpy(&word, m + c, 8);
    occupied += static_cast<int64_t>((word * 0x0101010101010101ull) >> 56);
  }
  for (; c < cells; ++c) occupied += m[c] != 0;
  if (occupied == 0) {
    sink(out, nullptr, empty_value, cells);
    return;
  }
  uint8_t* col_any = k.col_any.data();
  uint8_t* row_any = k.row_any.data();
  std::memset(col_any, 0, w);
  int kr = 0;
  for (int i = 0; i < h; ++i) {
    const uint8_t* mi = m + static_cast<size_t>(i) * w;
    uint8_t row = 0;
    for (int j = 0; j < w; ++j) {
      col_any[j] |= mi[j];
      row |= mi[j];
    }
    row_any[i] = row != 0;
    kr += row != 0;
  }
  int kc = 0;
  for (int j = 0; j < w; ++j) kc += col_any[j] != 0;
  k.cand.clear();
  if (kr * kRowsFirstRatio >= kc) {
    for (int j = 0; j < w; ++j)
      if (col_any[j]) k.cand.push_back(j);
    // offsets pay when a row's farthest cell is near a feature: with the occupied cells spread evenly that
    // distance is about sqrt(cells / occupied) offsets, each costing ~2.5 candidates (measured on env maps
    // and random masks of 2-20 %, scripts/bench_edt.py): 2.5 sqrt(cells / occupied) < kc
    const bool offsets = 25 * static_cast<int64_t>(cells) < 4 * static_cast<int64_t>(kc) * kc * occupied;
    columns_first<NV>(m, k.stage, k, divide_by_w, offsets);
  } else {
    for (int i = 0; i < h; ++i)
      if (row_any[i]) k.cand.push_back(i);
    rows_first<NV>(m, k.stage, k, divide_by_w);
  }
  sink(out, k.stage, 0.0f, cells);
}

// A batch of n maps of one shape, contiguous.
template <int NV, class Sink>
EDT_INLINE void edt_maps(const uint8_t* m, float* out, int64_t n, Work& k, float empty_value, bool divide_by_w,
                         const Sink& sink) {
  const size_t cells = static_cast<size_t>(k.h) * k.w;
  for (int64_t b = 0; b < n; ++b)
    edt_map<NV>(m + b * cells, out + b * cells, k, empty_value, divide_by_w, sink);
}

// Dispatch on the vectors per row: compile-time kernels for w <= 64, the runtime-width one beyond.
template <class Sink = PlainSink>
EDT_INLINE void edt_batch(const uint8_t* m, float* out, int64_t n, Work& k, float empty_value, bool divide_by_w,
                          const Sink& sink = Sink()) {
  switch (k.nv) {
    case 1: return edt_maps<1>(m, out, n, k, empty_value, divide_by_w, sink);
    case 2: return edt_maps<2>(m, out, n, k, empty_value, divide_by_w, sink);
    case 3: return edt_maps<3>(m, out, n, k, empty_value, divide_by_w, sink);
    case 4: return edt_maps<4>(m, out, n, k, empty_value, divide_by_w, sink);
    case 5: return edt_maps<5>(m, out, n, k, empty_value, divide_by_w, sink);
    case 6: return edt_maps<6>(m, out, n, k, empty_value, divide_by_w, sink);
    case 7: return edt_maps<7>(m, out, n, k, empty_value, divide_by_w, sink);
    case 8: return edt_maps<8>(m, out, n, k, empty_value, divide_by_w, sink);
    default: return edt_maps<0>(m, out, n, k, empty_value, divide_by_w, sink);
  }
}

}  // namespace attend_edt
