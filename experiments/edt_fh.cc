// The native EDT kernel (attend_jax/obs/csrc/edt_kernel.h) against a Felzenszwalb-Huttenlocher row pass
// (lower envelope of parabolas, integer-exact, scalar) over the same column pass, on the same masks.
//
//   g++ -O3 -std=c++17 -march=native -fno-math-errno -Wno-psabi -Iattend_jax/obs/csrc experiments/edt_fh.cc -o edt_fh
//   ./edt_fh MASKS.bin COUNT [H W]      # raw uint8 masks, COUNT maps of H x W (default 50 x 50)
//   ./edt_fh random COUNT DENSITY       # COUNT random 50 x 50 masks
//
// MASKS.bin from experiments/dump_lm_maps.py (env maps; COUNT = 3 x batch).  Prints the best of 10 runs'
// process CPU time per map for each, and whether their float32 outputs agree bit for bit.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <random>
#include <vector>

#include "edt_kernel.h"

static void fh_map(const uint8_t* m, float* out, int h, int w, std::vector<int32_t>& g, std::vector<int>& v,
                   std::vector<int64_t>& zn, std::vector<int64_t>& zd) {
  const int32_t far = h + w;
  bool any = false;
  for (int c = 0; c < h * w; ++c) any |= m[c] != 0;
  if (!any) {
    std::fill(out, out + h * w, INFINITY);
    return;
  }
  for (int j = 0; j < w; ++j) g[j] = m[j] ? 0 : (1 << 28);
  for (int i = 1; i < h; ++i)
    for (int j = 0; j < w; ++j) g[i * w + j] = m[i * w + j] ? 0 : g[(i - 1) * w + j] + 1;
  for (int i = h - 2; i >= 0; --i)
    for (int j = 0; j < w; ++j) g[i * w + j] = std::min(g[i * w + j], g[(i + 1) * w + j] + 1);
  const int64_t inf = int64_t(1) << 40;
  for (int i = 0; i < h; ++i) {
    const int32_t* gi = g.data() + i * w;
    auto f = [&](int q) { const int64_t a = std::min(gi[q], far); return a * a; };
    int k = 0;  // envelope: parabolas v[0..k], v[t] lowest on [z[t], z[t+1]), z = zn / zd
    v[0] = 0, zn[0] = -inf, zd[0] = 1, zn[1] = inf, zd[1] = 1;
    for (int q = 1; q < w; ++q) {
      for (;;) {
        const int p = v[k];
        const int64_t num = (f(q) + int64_t(q) * q) - (f(p) + int64_t(p) * p), den = 2 * int64_t(q - p);
        if (num * zd[k] <= zn[k] * den) {  // the new parabola's crossing is left of z[k]: pop
          if (--k < 0) {
            k = 0, v[0] = q, zn[0] = -inf, zd[0] = 1, zn[1] = inf, zd[1] = 1;
            break;
          }
        } else {
          ++k, v[k] = q, zn[k] = num, zd[k] = den, zn[k + 1] = inf, zd[k + 1] = 1;
          break;
        }
      }
    }
    k = 0;
    for (int j = 0; j < w; ++j) {
      while (zn[k + 1] < int64_t(j) * zd[k + 1]) ++k;
      const int p = v[k];
      out[i * w + j] = std::sqrt(static_cast<float>(int64_t(j - p) * (j - p) + f(p)));
    }
  }
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MASKS.bin COUNT [H W] | random COUNT DENSITY\n", argv[0]);
    return 2;
  }
  const long n = std::atol(argv[2]);
  int h = 50, w = 50;
  std::vector<uint8_t> m;
  if (std::strcmp(argv[1], "random") == 0) {
    const double p = argc > 3 ? std::atof(argv[3]) : 0.02;
    std::mt19937 rng(0);
    std::bernoulli_distribution bit(p);
    m.resize(size_t(n) * h * w);
    for (auto& x : m) x = bit(rng);
  } else {
    if (argc > 4) h = std::atoi(argv[3]), w = std::atoi(argv[4]);
    m.resize(size_t(n) * h * w);
    FILE* fp = std::fopen(argv[1], "rb");
    if (!fp || std::fread(m.data(), 1, m.size(), fp) != m.size()) {
      std::fprintf(stderr, "error: %s: cannot read %ld maps of %d x %d\n", argv[1], n, h, w);
      return 2;
    }
    std::fclose(fp);
  }
  std::vector<float> a(m.size()), b(m.size());
  attend_edt::Work k(h, w);
  std::vector<int32_t> g(size_t(h) * w);
  std::vector<int> v(w + 1);
  std::vector<int64_t> zn(w + 2), zd(w + 2);
  double best_k = 1e9, best_f = 1e9;
  for (int rep = 0; rep < 10; ++rep) {
    clock_t c0 = std::clock();
    attend_edt::edt_batch(m.data(), a.data(), n, k, INFINITY, false);
    best_k = std::min(best_k, double(std::clock() - c0) / CLOCKS_PER_SEC);
    c0 = std::clock();
    for (long i = 0; i < n; ++i) fh_map(m.data() + size_t(i) * h * w, b.data() + size_t(i) * h * w, h, w, g, v, zn, zd);
    best_f = std::min(best_f, double(std::clock() - c0) / CLOCKS_PER_SEC);
  }
  std::printf("{\"maps\": %ld, \"kernel_us_per_map\": %.3f, \"fh_us_per_map\": %.3f, \"identical\": %s}\n", n,
              best_k / n * 1e6, best_f / n * 1e6, std::memcmp(a.data(), b.data(), a.size() * 4) == 0 ? "true" : "false");
  return 0;
}
