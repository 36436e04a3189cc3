// XLA FFI target "attend_jax_edt" (CPU): the exact EDT of a batch of binary maps (edt_kernel.h).
//
//   operand  mask (..., H, W) pred        every leading dimension is a batch of maps
//   result   (..., H, W) f32              per map as in edt_kernel.h
//   attrs    empty_value: f32             the fill of a map without occupied cells
//            divide_by_w: pred            divide every distance by float(W) (maps.ldm)
//
// attend_jax/obs/edt_ffi.py loads this library with ctypes and registers the handler symbol AttendJaxEdt;
// setup.py builds it.  The maps are split into chunks that the caller thread and XLA's intra-op thread
// pool take from a shared counter; the caller only waits for chunks that another thread has already
// taken (and is therefore running), so the call cannot deadlock on a busy pool.  The kernel is compiled
// twice, for AVX2 and for the baseline ISA, and picked once per process with __builtin_cpu_supports.

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "edt_kernel.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

using BatchFn = void (*)(const uint8_t*, float*, int64_t, int, int, float, bool);

void batch_portable(const uint8_t* m, float* out, int64_t n, int h, int w, float empty, bool div) {
  attend_edt::Work k(h, w);
  attend_edt::edt_batch(m, out, n, k, empty, div);
}

#if defined(__x86_64__) || defined(__i386__)
__attribute__((target("avx2"))) void batch_avx2(const uint8_t* m, float* out, int64_t n, int h, int w,
                                                  float empty, bool div) {
  attend_edt::Work k(h, w);
  attend_edt::edt_batch(m, out, n, k, empty, div);
}
#endif

BatchFn pick_kernel() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2")) return batch_avx2;
#endif
  return batch_portable;
}

const BatchFn kBatch = pick_kernel();

// maps per task: small enough to balance two threads over a few hundred maps, large enough that the
// per-task Work allocation (~50 KB at 50 x 50) is noise
constexpr int64_t kChunk = 64;

struct Job {
  const uint8_t* m;
  float* out;
  int64_t n, chunks;
  int h, w;
  float empty;
  bool div;
  std::atomic<int64_t> next{0};
  std::atomic<int64_t> done{0};
  std::mutex mu;
  std::condition_variable cv;
};

void work_on(Job& job) {
  const size_t cells = static_cast<size_t>(job.h) * job.w;
  for (;;) {
    const int64_t c = job.next.fetch_add(1);
    if (c >= job.chunks) return;
    const int64_t b0 = c * kChunk, nb = std::min(kChunk, job.n - b0);
    kBatch(job.m + b0 * cells, job.out + b0 * cells, nb, job.h, job.w, job.empty, job.div);
    if (job.done.fetch_add(1) + 1 == job.chunks) {
      std::lock_guard<std::mutex> lock(job.mu);
      job.cv.notify_all();
    }
  }
}

ffi::Error EdtImpl(ffi::ThreadPool pool, ffi::Buffer<ffi::PRED> mask, ffi::ResultBuffer<ffi::F32> out,
                   float empty_value, bool divide_by_w) {
  const auto dims = mask.dimensions();
  if (dims.size() < 2) return ffi::Error::InvalidArgument("attend_jax_edt: mask must have rank >= 2");
  const int64_t h = dims[dims.size() - 2], w = dims[dims.size() - 1];
  if (h < 1 || w < 1 || h > attend_edt::kMaxSide || w > attend_edt::kMaxSide)
    return ffi::Error::InvalidArgument("attend_jax_edt: map sides must be in [1, " +
                                       std::to_string(attend_edt::kMaxSide) + "], got " + std::to_string(h) +
                                       " x " + std::to_string(w));
  const int64_t n = static_cast<int64_t>(mask.element_count()) / (h * w);
  if (n == 0) return ffi::Error::Success();
  auto job = std::make_shared<Job>();
  job->m = reinterpret_cast<const uint8_t*>(mask.typed_data());
  job->out = out->typed_data();
  job->n = n;
  job->chunks = (n + kChunk - 1) / kChunk;
  job->h = static_cast<int>(h);
  job->w = static_cast<int>(w);
  job->empty = empty_value;
  job->div = divide_by_w;
  const int64_t helpers = std::min<int64_t>(pool.num_threads(), job->chunks) - 1;
  for (int64_t t = 0; t < helpers; ++t) pool.Schedule([job] { work_on(*job); });
  work_on(*job);
  std::unique_lock<std::mutex> lock(job->mu);
  job->cv.wait(lock, [&] { return job->done.load() == job->chunks; });
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(AttendJaxEdt, EdtImpl,
                              ffi::Ffi::Bind()
                                  .Ctx<ffi::ThreadPool>()
                                  .Arg<ffi::Buffer<ffi::PRED>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Attr<float>("empty_value")
                                  .Attr<bool>("divide_by_w"));
