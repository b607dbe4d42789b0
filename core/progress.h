/* progress.h - how far a long job has got, readable from other threads while it runs.
 *
 * A loader adds the bytes of sample data it has read to `done` and sets `total` once it knows
 * how many it will read (0 while unknown); then vol_finish_watch() (volume.h) scans the samples
 * for the value range, the brick grid and the histogram, counting the sample bytes it has
 * scanned in `fin_done` of `fin_total` (the volume's bytes, announced as soon as a loader knows
 * them). The whole load is vol_progress_fraction(). The cache and the stats read the counters
 * at any time; each is atomic on its own (a reader may see done from a moment after total). The
 * struct belongs to whoever started the job; a NULL progress pointer means nobody is watching,
 * and every function here accepts it. */
#ifndef COHRAY_PROGRESS_H
#define COHRAY_PROGRESS_H

/* C++ (core/dicom_load.cpp) sees the same layout as std::atomic: both are the lock-free 64-bit
 * atomic, which is what C++23's <stdatomic.h> makes official. */
#ifdef __cplusplus
#include <atomic>
#include <cstdint>
typedef std::atomic<uint64_t> vol_counter;
using std::atomic_fetch_add;
using std::atomic_load;
using std::atomic_store;
static_assert(std::atomic<uint64_t>::is_always_lock_free, "progress counters must be lock-free");
extern "C" {
#else
#include <stdatomic.h>
#include <stdint.h>
typedef _Atomic uint64_t vol_counter;
#endif

typedef struct vol_progress {
    vol_counter done;      /* bytes read so far */
    vol_counter total;     /* bytes the load will read; 0 = not known yet */
    vol_counter fin_done;  /* sample bytes vol_finish has scanned */
    vol_counter fin_total; /* sample bytes it will scan; 0 = not known yet */
} vol_progress;

static inline void vol_progress_reset(vol_progress *p) {
    if (!p) return;
    atomic_store(&p->done, 0);
    atomic_store(&p->total, 0);
    atomic_store(&p->fin_done, 0);
    atomic_store(&p->fin_total, 0);
}
/* The volume's sample bytes, which the finishing scan will cover (once per load). */
static inline void vol_progress_expect_finish(vol_progress *p, uint64_t bytes) {
    if (p && atomic_load(&p->fin_total) == 0) atomic_store(&p->fin_total, bytes);
}
static inline void vol_progress_finished(vol_progress *p, uint64_t bytes) {
    if (p) atomic_fetch_add(&p->fin_done, bytes);
}
/* The whole load done, 0..1: reading and scanning, each byte counted once; -1 while nothing is
 * known. */
static inline double vol_progress_fraction(const vol_progress *p) {
    if (!p) return -1;
    uint64_t d = atomic_load(&p->done), t = atomic_load(&p->total);
    uint64_t fd = atomic_load(&p->fin_done), ft = atomic_load(&p->fin_total);
    if (t + ft == 0) return -1;
    double f = (double)(d + fd) / (double)(t + ft);
    return f > 1 ? 1 : f;
}
/* Adds `bytes` to the expected total (a loader of many files adds each as it learns it). */
static inline void vol_progress_expect(vol_progress *p, uint64_t bytes) {
    if (p) atomic_fetch_add(&p->total, bytes);
}
static inline void vol_progress_add(vol_progress *p, uint64_t bytes) {
    if (p) atomic_fetch_add(&p->done, bytes);
}

#ifdef __cplusplus
}
#endif
#endif
