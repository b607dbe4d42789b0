/* job.c - a render request as tiles on the pool (see job.h). */
#include "job.h"

#include <assert.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "clock.h"
#include "fault.h"

/* What one ray costs, in nanoseconds, as measured on the 2-core machine (docs/DESIGN.md
 * "Bounded work"): per cell a ray may cross (nx + ny + nz bounds that) for coherent and for
 * reference, per step for fixed, plus a constant per ray. Estimates: they size tiles, nothing
 * depends on them being exact. */
#define COST_RAY_NS       50.0
#define COST_COHERENT_NS  1.5
#define COST_REFERENCE_NS 30.0
#define COST_FIXED_NS     10.0

/* Each worker thread's scratch (the coherence table, ~330 KiB): made on the thread's first tile
 * and freed when the thread exits, so a request pays nothing for it. */
static pthread_key_t scratch_key;
static pthread_once_t scratch_once = PTHREAD_ONCE_INIT;
static int scratch_key_ok;

static void scratch_free(void *p) {
    rc_scratch_free(p);
}
static void scratch_key_make(void) {
    scratch_key_ok = pthread_key_create(&scratch_key, scratch_free) == 0;
}

/* The calling thread's scratch, or NULL when out of memory. */
static rc_scratch *thread_scratch(void) {
    pthread_once(&scratch_once, scratch_key_make);
    if (!scratch_key_ok) return NULL;
    rc_scratch *s = pthread_getspecific(scratch_key);
    if (!s && (s = rc_scratch_new()) && pthread_setspecific(scratch_key, s) != 0) {
        rc_scratch_free(s);
        s = NULL;
    }
    return s;
}

/* The estimated nanoseconds of one ray of r through v. */
static double ray_cost_ns(const vol *v, const proto_request *r) {
    double cells = (double)v->nx + v->ny + v->nz;
    switch (r->opt.algorithm) {
    case RC_FIXED: {
        double ext[3];
        vol_extent(v, ext);
        double diag = sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
        double steps = r->opt.step > 0 ? diag / r->opt.step : RC_MAX_STEPS;
        if (!(steps <= RC_MAX_STEPS)) steps = RC_MAX_STEPS;
        return COST_RAY_NS + COST_FIXED_NS * steps;
    }
    case RC_REFERENCE:
        return COST_RAY_NS + COST_REFERENCE_NS * cells;
    default:
        return COST_RAY_NS + COST_COHERENT_NS * cells;
    }
}

int job_tile_rows(const vol *v, const proto_request *r, int default_rows) {
    int rows = r->tile_rows > 0 ? r->tile_rows : default_rows;
    if (rows < 1) rows = 8;
    double row_ns = ray_cost_ns(v, r) * (r->width > 0 ? r->width : 1);
    double fit = floor(JOB_TILE_BUDGET_MS * 1e6 / row_ns);
    if (fit < rows) rows = fit < 1 ? 1 : (int)fit;
    if (rows > r->height) rows = r->height;
    return rows < 1 ? 1 : rows;
}

cr_code job_init(job *j, const vol *v, const proto_request *r, int default_tile_rows,
                 int pool_threads, cls_table *cls, char err[256]) {
    memset(j, 0, sizeof *j);
    int rc = pthread_mutex_init(&j->mu, NULL);
    if (rc == 0 && (rc = clk_cond_init(&j->cv)) != 0) pthread_mutex_destroy(&j->mu);
    if (rc) {
        snprintf(err, 256, "job: mutex/condvar init: %s", strerror(rc));
        return CR_ENOMEM;
    }
    j->sync_ok = 1;
    j->t_accept = clk_now();
    atomic_init(&j->tiles_done, 0);
    atomic_init(&j->tiles_skipped, 0);
    atomic_init(&j->cancel, 0);
    atomic_init(&j->scratch_failed, 0);
    atomic_init(&j->t_first_ns, 0);
    atomic_init(&j->t_last_ns, 0);
    /* The camera is set up in the volume's world (its patient space, when it has one). */
    cam_params cp = r->camera;
    cam_params_set_volume(&cp, v);
    fault_begin(FAULT_JOB);
    if (rc_frame_init_shared(&j->frame, v, &cp, &r->mats, &r->opt, r->width, r->height, cls, err)) {
        fault_end();
        /* The options and camera are checked before the coherent frame builds its cell
         * classes, and building those fails only for memory: the same frame as reference (no
         * classes) tells which it was. */
        rc_frame probe;
        rc_options o = r->opt;
        o.algorithm = RC_REFERENCE;
        char perr[256];
        if (r->opt.algorithm == RC_COHERENT &&
            rc_frame_init_shared(&probe, v, &cp, &r->mats, &o, r->width, r->height, NULL, perr) ==
                0) {
            rc_frame_destroy(&probe);
            return CR_ENOMEM;
        }
        return CR_EINVAL;
    }
    j->cancel_flag = &j->cancel;
    j->frame.cancel = j->cancel_flag;
    j->tile_rows = job_tile_rows(v, r, default_tile_rows);
    /* A row over the tile budget (fixed with a tiny step, reference at a great width) makes the
     * job heavy: its tiles leave one worker to everyone else (pool.h). */
    j->heavy = ray_cost_ns(v, r) * r->width > JOB_TILE_BUDGET_MS * 1e6;
    j->ntiles = (r->height + j->tile_rows - 1) / j->tile_rows;
    size_t npx = (size_t)r->width * (size_t)r->height; /* <= REQ_MAX_PIXELS: no overflow */
    j->nthreads = pool_threads > 0 ? pool_threads : 1;
    j->rgba = malloc(npx * 4 * sizeof(float));
    if (r->opt.mode == RC_MODE_ISO) {
        j->depth = malloc(npx * sizeof(float));
        if (!j->depth) {
            fault_end();
            snprintf(err, 256, "out of memory for a %dx%d depth image", r->width, r->height);
            return CR_ENOMEM;
        }
        j->frame.depth = j->depth;
    }
    j->tile_stats = calloc((size_t)j->ntiles, sizeof *j->tile_stats);
    j->tile_ms = calloc((size_t)j->ntiles, sizeof *j->tile_ms);
    j->tile_cpu_ms = calloc((size_t)j->ntiles, sizeof *j->tile_cpu_ms);
    fault_end();
    if (!j->rgba || !j->tile_stats || !j->tile_ms || !j->tile_cpu_ms) {
        snprintf(err, 256, "out of memory for a %dx%d frame", r->width, r->height);
        return CR_ENOMEM;
    }
    return CR_OK;
}

void job_destroy(job *j) {
    rc_frame_destroy(&j->frame);
    free(j->rgba);
    free(j->depth);
    free(j->tile_stats);
    free(j->tile_ms);
    free(j->tile_cpu_ms);
    if (j->sync_ok) {
        pthread_mutex_destroy(&j->mu);
        pthread_cond_destroy(&j->cv);
    }
    memset(j, 0, sizeof *j);
}

static void run_tile(void *arg, int task, int worker) {
    (void)worker;
    job *j = arg;
    if (atomic_load(j->cancel_flag)) {
        /* This tile is dropped too; pool_cancel skips the ones not started. */
        atomic_fetch_add(&j->tiles_skipped, 1);
        pool_cancel(&j->pj);
        return;
    }
    long long start = clk_now_ns(), zero = 0;
    atomic_compare_exchange_strong(&j->t_first_ns, &zero, start);
    rc_scratch *s = thread_scratch();
    int y0 = task * j->tile_rows, y1 = y0 + j->tile_rows;
    if (y1 > j->frame.height) y1 = j->frame.height;
    double cpu0 = clk_thread_cpu_ms();
    int full = 0;
    if (s) {
        int rows = rc_render_tile(&j->frame, y0, y1, j->rgba, &j->tile_stats[task], s);
        assert(rows >= 0 && rows <= y1 - y0);
        full = rows == y1 - y0;
        if (!full) atomic_fetch_add(&j->tiles_skipped, 1); /* cancelled inside */
    } else {
        /* Out of memory for the coherence table: render nothing rather than crash; the
         * tile is counted as skipped so the stats show the frame is incomplete. */
        atomic_store(&j->scratch_failed, 1);
        atomic_fetch_add(&j->tiles_skipped, 1);
    }
    j->tile_cpu_ms[task] = clk_thread_cpu_ms() - cpu0;
    long long end = clk_now_ns();
    j->tile_ms[task] = (double)(end - start) * 1e-6;
    long long last = atomic_load(&j->t_last_ns);
    while (end > last && !atomic_compare_exchange_weak(&j->t_last_ns, &last, end)) {
    }
    if (full) atomic_fetch_add(&j->tiles_done, 1);
}

static void job_finished(void *arg) {
    job *j = arg;
    int skipped = j->pj.skipped;
    if (skipped) atomic_fetch_add(&j->tiles_skipped, skipped);
    assert(atomic_load(&j->tiles_skipped) <= j->ntiles);
    job_done_fn cb = j->on_done;
    void *user = j->user;
    /* Signal the waiter first: on_done may free the job (the server does). */
    pthread_mutex_lock(&j->mu);
    j->finished = 1;
    pthread_cond_broadcast(&j->cv);
    pthread_mutex_unlock(&j->mu);
    if (cb) cb(j, user);
}

int job_start(job *j, pool *p, job_done_fn on_done, void *user) {
    j->on_done = on_done;
    j->user = user;
    unsigned flags = j->heavy ? POOL_HEAVY : 0;
    return pool_submit_flags(p, &j->pj, j->ntiles, run_tile, job_finished, j, flags);
}

void job_share_cancel(job *j, atomic_int *flag) {
    j->cancel_flag = flag;
    j->frame.cancel = flag;
}

void job_cancel(job *j) {
    if (j->cancel_flag) atomic_store(j->cancel_flag, 1);
    pool_cancel(&j->pj);
}

int job_wait(job *j, double timeout_s) {
    pthread_mutex_lock(&j->mu);
    if (timeout_s < 0) {
        while (!j->finished) pthread_cond_wait(&j->cv, &j->mu);
    } else if (!j->finished) {
        struct timespec ts = clk_deadline(timeout_s);
        while (!j->finished)
            if (pthread_cond_timedwait(&j->cv, &j->mu, &ts) == ETIMEDOUT) break;
    }
    int done = j->finished;
    pthread_mutex_unlock(&j->mu);
    return done;
}

double job_progress(job *j) {
    return j->ntiles ? (double)atomic_load(&j->tiles_done) / j->ntiles : 1.0;
}

void job_summary(job *j, rc_stats *total, proto_timing *t) {
    memset(total, 0, sizeof *total);
    double cpu = 0;
    for (int i = 0; i < j->ntiles; i++) {
        rc_stats_add(total, &j->tile_stats[i]);
        cpu += j->tile_cpu_ms[i];
    }
    long long first = atomic_load(&j->t_first_ns), last = atomic_load(&j->t_last_ns);
    double accept_ns = j->t_accept * 1e9;
    t->queue_ms = first ? ((double)first - accept_ns) * 1e-6 : 0;
    t->render_ms = first && last > first ? (double)(last - first) * 1e-6 : 0;
    t->cpu_ms = cpu;
    t->threads = j->nthreads;
    proto_timing_describe(t, &j->frame.opt, &j->frame.mats);
    t->width = j->frame.width;
    t->height = j->frame.height;
    t->algorithm = rc_algorithm_name(j->frame.opt.algorithm);
    t->split = j->frame.opt.algorithm == RC_COHERENT ? rc_split_name(j->frame.opt.split) : NULL;
    t->volume = j->frame.v; /* read while the stats are written, which the caller does first */
    /* Times of the tiles that were rendered (a skipped tile has no rays and no time). */
    int n = 0;
    for (int i = 0; i < j->ntiles; i++)
        if (j->tile_stats[i].rays > 0) j->tile_ms[n++] = j->tile_ms[i];
    proto_tile_summary(j->tile_ms, n, t);
    t->tiles = j->ntiles;
}
