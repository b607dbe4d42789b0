/* job.h - one render request as a job of scanline tiles on the pool.
 *
 * job_init() builds the frame from a validated request and a loaded volume and cuts it into
 * tiles: `tile_rows` scanlines (the request's, else the caller's default), lowered so that no
 * tile's estimated cost exceeds JOB_TILE_BUDGET_MS (job_tile_rows: rays x the algorithm's cost
 * per ray), which is what keeps every tile short whatever the request, and so the pool fair to
 * small requests next to huge ones. The CLI and the server cut frames the same way, so their
 * images agree byte for byte. job_start() puts the tiles on the pool; each tile renders into
 * the job's framebuffer with the scratch of the worker thread that runs it (its coherence
 * table, reset per tile; allocated once per thread and kept for the thread's life, not per
 * request) and records its own time, CPU time and counters, so nothing on the hot path is
 * shared.
 *
 * When the last tile ends, the job's `on_done` callback runs on that worker (the server encodes
 * and resumes the connection there; the CLI just wakes up). job_cancel() raises the job's cancel
 * flag: tiles not started are skipped and the tiles running stop at their next ray (a row for
 * the reference algorithm; core/render.h), so a cancel takes effect within about a ray's time;
 * on_done still runs once. tiles_skipped then counts every tile not rendered in full.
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
#include "errcode.h"
#include "pool.h"

/* The estimated cost one tile may have (see job_tile_rows). */
#define JOB_TILE_BUDGET_MS 10.0

typedef struct job job;
typedef void (*job_done_fn)(job *j, void *user);

struct job {
    rc_frame frame;
    float *rgba;  /* width*height*4 linear floats, owned */
    float *depth; /* isosurface: width*height hit distances (NaN: none), owned; else NULL */
    int tile_rows, ntiles;
    int heavy;                 /* one row is over JOB_TILE_BUDGET_MS: submitted POOL_HEAVY */
    rc_stats *tile_stats;      /* per tile, owned */
    double *tile_ms;           /* per tile wall time, owned */
    double *tile_cpu_ms;       /* per tile thread CPU time, owned */
    int nthreads;              /* the pool's workers */
    atomic_int tiles_done;     /* tiles rendered in full */
    atomic_int tiles_skipped;  /* tiles not rendered in full (cancelled, or out of memory) */
    atomic_int cancel;         /* its own cancel flag ... */
    atomic_int *cancel_flag;   /* ... or the caller's (job_share_cancel): what tiles read */
    atomic_int scratch_failed; /* a worker had no scratch (out of memory) */
    double t_accept;           /* monotonic seconds: job_init */
    atomic_llong t_first_ns, t_last_ns; /* first tile start, last tile end */
    pool_job pj;
    job_done_fn on_done;
    void *user;
    /* job_wait() */
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int sync_ok; /* mu and cv were made (job_destroy frees them) */
    int finished;
};

/* The rows per tile for request r on volume v: the request's tile_rows (else default_rows,
 * else 8), lowered to keep width x rows x the cost of one ray under JOB_TILE_BUDGET_MS, at
 * least 1 and at most the height. The cost of a ray is estimated from the volume's size: cells
 * crossed (nx + ny + nz at most) for coherent and reference (about 30 times coherent's per
 * cell), steps (box diagonal / step) for fixed; measured on the 2-core machine, see
 * docs/DESIGN.md "Bounded work". */
int job_tile_rows(const vol *v, const proto_request *r, int default_rows);

/* Builds the frame (camera, materials, options from the request) for volume v and the tiles.
 * cls: the cell classes to share (classes.h; borrowed, must match v and the request's materials
 * and outlive the job), or NULL to build the frame's own. Returns CR_OK, CR_EINVAL (the request
 * does not fit the volume: err names why) or CR_ENOMEM, with err. Call job_destroy() after
 * either. */
cr_code job_init(job *j, const vol *v, const proto_request *r, int default_tile_rows,
                 int pool_threads, cls_table *cls, char err[256]);
void job_destroy(job *j);

/* Makes the job read its caller's cancel flag instead of its own (before job_start): the caller
 * may then stop it by raising the flag from any thread, also after on_done (the flag must
 * outlive the job). Tiles not yet started skip; those running stop at their next ray. */
void job_share_cancel(job *j, atomic_int *flag);

/* Queues the tiles. Returns 0, or -1 when the pool refuses (full queue). */
int job_start(job *j, pool *p, job_done_fn on_done, void *user);
/* Stops the job: tiles not started are skipped, running ones stop at their next ray. Safe from
 * any thread and more than once, but only before on_done has run (the job may be gone after). */
void job_cancel(job *j);

/* Waits up to timeout_s seconds (< 0: forever) for the job, on the monotonic clock. Returns 1
 * when finished. */
int job_wait(job *j, double timeout_s);

/* Fraction of tiles done, 0..1. */
double job_progress(job *j);

/* Sums the tile counters and fills the timing fields the job knows (queue, render, cpu,
 * threads, tiles, size, algorithm; tile min/median/max over the tiles rendered); the caller adds
 * load, encode and total. Call once, after the job finished (it compacts tile_ms). */
void job_summary(job *j, rc_stats *total, proto_timing *t);

#endif
