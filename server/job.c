/* job.c - a render request as tiles on the pool (see job.h). */
#include "job.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

double job_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static long long now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static double thread_cpu_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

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

int job_init(job *j, const vol *v, const proto_request *r, int default_tile_rows, int pool_threads,
             cls_table *cls, char err[256]) {
    memset(j, 0, sizeof *j);
    pthread_mutex_init(&j->mu, NULL);
    pthread_cond_init(&j->cv, NULL);
    j->t_accept = job_now();
    /* The camera is set up in the volume's world (its patient space, when it has one). */
    cam_params cp = r->camera;
    cam_params_set_volume(&cp, v);
    if (rc_frame_init_shared(&j->frame, v, &cp, &r->mats, &r->opt, r->width, r->height, cls, err))
        return -1;
    int rows = r->tile_rows > 0 ? r->tile_rows : default_tile_rows;
    if (rows < 1) rows = 8;
    if (rows > r->height) rows = r->height;
    j->tile_rows = rows;
    j->ntiles = (r->height + rows - 1) / rows;
    size_t npx = (size_t)r->width * (size_t)r->height; /* <= REQ_MAX_PIXELS: no overflow */
    j->nthreads = pool_threads > 0 ? pool_threads : 1;
    j->rgba = malloc(npx * 4 * sizeof(float));
    j->tile_stats = calloc((size_t)j->ntiles, sizeof *j->tile_stats);
    j->tile_ms = calloc((size_t)j->ntiles, sizeof *j->tile_ms);
    j->tile_cpu_ms = calloc((size_t)j->ntiles, sizeof *j->tile_cpu_ms);
    if (!j->rgba || !j->tile_stats || !j->tile_ms || !j->tile_cpu_ms) {
        snprintf(err, 256, "out of memory for a %dx%d frame", r->width, r->height);
        return -1;
    }
    atomic_init(&j->tiles_done, 0);
    atomic_init(&j->tiles_skipped, 0);
    atomic_init(&j->t_first_ns, 0);
    atomic_init(&j->t_last_ns, 0);
    return 0;
}

void job_destroy(job *j) {
    rc_frame_destroy(&j->frame);
    free(j->rgba);
    free(j->tile_stats);
    free(j->tile_ms);
    free(j->tile_cpu_ms);
    pthread_mutex_destroy(&j->mu);
    pthread_cond_destroy(&j->cv);
    memset(j, 0, sizeof *j);
}

static void run_tile(void *arg, int task, int worker) {
    job *j = arg;
    if (j->should_stop && j->should_stop(j->user)) {
        /* This tile is dropped too; pool_cancel skips the ones not started. */
        atomic_fetch_add(&j->tiles_skipped, 1);
        pool_cancel(&j->pj);
        return;
    }
    long long start = now_ns(), zero = 0;
    atomic_compare_exchange_strong(&j->t_first_ns, &zero, start);
    (void)worker;
    rc_scratch *s = thread_scratch();
    int y0 = task * j->tile_rows, y1 = y0 + j->tile_rows;
    double cpu0 = thread_cpu_ms();
    if (s) {
        rc_render_tile(&j->frame, y0, y1, j->rgba, &j->tile_stats[task], s);
    } else {
        /* Out of memory for the coherence table: render nothing rather than crash; the
         * tile is counted as skipped so the stats show the frame is incomplete. */
        atomic_fetch_add(&j->tiles_skipped, 1);
    }
    j->tile_cpu_ms[task] = thread_cpu_ms() - cpu0;
    long long end = now_ns();
    j->tile_ms[task] = (double)(end - start) * 1e-6;
    long long last = atomic_load(&j->t_last_ns);
    while (end > last && !atomic_compare_exchange_weak(&j->t_last_ns, &last, end)) {
    }
    atomic_fetch_add(&j->tiles_done, 1);
}

static void job_finished(void *arg) {
    job *j = arg;
    int skipped = j->pj.skipped;
    if (skipped) atomic_fetch_add(&j->tiles_skipped, skipped);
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
    return pool_submit(p, &j->pj, j->ntiles, run_tile, job_finished, j);
}

void job_cancel(job *j) {
    pool_cancel(&j->pj);
}

int job_wait(job *j, double timeout_s) {
    pthread_mutex_lock(&j->mu);
    if (timeout_s < 0) {
        while (!j->finished) pthread_cond_wait(&j->cv, &j->mu);
    } else if (!j->finished) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        double end = ts.tv_sec + ts.tv_nsec * 1e-9 + timeout_s;
        ts.tv_sec = (time_t)end;
        ts.tv_nsec = (long)((end - (double)ts.tv_sec) * 1e9);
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
