/* job.h - one render request as a job of scanline tiles on the pool.
 *
 * job_init() builds the frame from a validated request and a loaded volume and cuts it into
 * tiles of `tile_rows` scanlines; job_start() puts the tiles on the pool; each tile renders
 * into the job's framebuffer with the scratch of the worker thread that runs it (its coherence
 * table, reset per tile; allocated once per thread and kept for the thread's life, not per
 * request) and records its own time, CPU time and counters, so nothing on the hot path is
 * shared.
 * When the last tile ends, the job's `on_done` callback runs on that worker (the server encodes
 * and resumes the connection there; the CLI just wakes up). A cancelled job skips the tiles not
 * yet started and still calls on_done once.
 *
 * The caller owns the job struct (job_init / job_destroy) and must keep it, and the volume,
 * alive until on_done has run. job_progress() and job_cancel() may be called from any thread. */
#ifndef COHRAY_JOB_H
#define COHRAY_JOB_H

#include <pthread.h>
#include <stdatomic.h>

#include "../core/render.h"
#include "../proto/request.h"
#include "../proto/stats.h"
#include "pool.h"

typedef struct job job;
typedef void (*job_done_fn)(job *j, void *user);

struct job {
    rc_frame frame;
    float *rgba;  /* width*height*4 linear floats, owned */
    float *depth; /* mode isosurface: width*height distances to the hit (NaN: none), else NULL */
    int tile_rows, ntiles;
    rc_stats *tile_stats; /* per tile, owned */
    double *tile_ms;      /* per tile wall time, owned */
    double *tile_cpu_ms;  /* per tile thread CPU time, owned */
    int nthreads;         /* the pool's workers */
    atomic_int tiles_done;
    atomic_int tiles_skipped;
    double t_accept;                    /* monotonic seconds: job_init */
    atomic_llong t_first_ns, t_last_ns; /* first tile start, last tile end */
    pool_job pj;
    job_done_fn on_done;
    void *user;
    /* Asked before each tile (may be NULL): nonzero cancels the job, e.g. because the client
     * went away. Runs on the worker, so it must be cheap and thread-safe. */
    int (*should_stop)(void *user);
    /* job_wait() */
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int finished;
};

/* Builds the frame (camera, materials, options from the request) for volume v. tile_rows: the
 * request's, else default_tile_rows. cls: the cell classes to share (classes.h; borrowed, must
 * match v and the request's materials and outlive the job), or NULL to build the frame's own.
 * Returns 0, or -1 with err. Call job_destroy() after either. */
int job_init(job *j, const vol *v, const proto_request *r, int default_tile_rows, int pool_threads,
             cls_table *cls, char err[256]);
void job_destroy(job *j);

/* Queues the tiles. Returns 0, or -1 when the pool refuses (full queue). Set j->should_stop
 * before this if wanted. */
int job_start(job *j, pool *p, job_done_fn on_done, void *user);
/* Skips the tiles not started. Only before on_done has run (the job may be gone after). */
void job_cancel(job *j);

/* Waits up to timeout_s seconds (< 0: forever) for the job. Returns 1 when finished. */
int job_wait(job *j, double timeout_s);

/* Fraction of tiles done, 0..1. */
double job_progress(job *j);

/* Sums the tile counters and fills the timing fields the job knows (queue, render, cpu,
 * threads, tiles, size, algorithm; tile min/median/max over the tiles rendered); the caller adds
 * load, encode and total. Call once, after the job finished (it compacts tile_ms). */
void job_summary(job *j, rc_stats *total, proto_timing *t);

/* Monotonic clock in seconds. */
double job_now(void);

#endif
