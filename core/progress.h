/* progress.h - how far a long job has got, readable from other threads while it runs.
 *
 * A loader adds the bytes of sample data it has read to `done` and sets `total` once it knows
 * how many it will read (0 while unknown); the cache and the stats read both at any time. Each
 * counter is atomic on its own (a reader may see done from a moment after total). The struct
 * belongs to whoever started the job; a NULL progress pointer means nobody is watching, and
 * every function here accepts it. */
#ifndef COHRAY_PROGRESS_H
#define COHRAY_PROGRESS_H

/* C++ (core/dicom_load.cpp) sees the same layout as std::atomic: both are the lock-free 64-bit
 * atomic, which is what C++23's <stdatomic.h> makes official. */
#ifdef __cplusplus
#include <atomic>
#include <cstdint>
typedef std::atomic<uint64_t> vol_counter;
using std::atomic_fetch_add;
using std::atomic_store;
static_assert(std::atomic<uint64_t>::is_always_lock_free, "progress counters must be lock-free");
extern "C" {
#else
#include <stdatomic.h>
#include <stdint.h>
typedef _Atomic uint64_t vol_counter;
#endif

typedef struct vol_progress {
    vol_counter done;  /* bytes read so far */
    vol_counter total; /* bytes the load will read; 0 = not known yet */
} vol_progress;

static inline void vol_progress_reset(vol_progress *p) {
    if (!p) return;
    atomic_store(&p->done, 0);
    atomic_store(&p->total, 0);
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
