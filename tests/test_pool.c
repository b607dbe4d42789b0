/* test_pool.c - server/pool: every task runs exactly once on a valid worker, done runs once
 * after the last task, small jobs are not starved by large ones, cancel (from outside and from
 * inside a task), the max_jobs limit, pool_free with jobs still queued, and heavy jobs holding at
 * most threads - 1 workers so a light one runs beside them. Waits use condvars
 * with a deadline, so a pool bug fails a check instead of hanging the test run. */
#include "../server/pool.h"

#include "check.h"

#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "latch.h"

/* ---- exactly once, valid worker indices, done after the last task ---- */

#define MAX_WORKERS 64

typedef struct count_job {
    pool_job job;
    int ntasks, threads;
    atomic_int *runs;             /* per task */
    atomic_int busy[MAX_WORKERS]; /* per worker: 1 while a task runs on it */
    atomic_int bad_worker, overlap, ended;
    long sleep_us;
    /* filled by done */
    latch *done_latch;
    atomic_int done_calls;
    int ended_at_done, finished_at_done, skipped_at_done;
} count_job;

static void count_init(count_job *c, int ntasks, int threads, long sleep) {
    memset(c, 0, sizeof *c);
    c->ntasks = ntasks;
    c->threads = threads;
    c->sleep_us = sleep;
    c->runs = calloc((size_t)ntasks, sizeof *c->runs);
}

static void count_task(void *arg, int task, int w) {
    count_job *c = arg;
    if (task < 0 || task >= c->ntasks) {
        atomic_fetch_add(&c->bad_worker, 1000000); /* out-of-range task: fails loudly below */
        return;
    }
    atomic_fetch_add(&c->runs[task], 1);
    if (w < 0 || w >= c->threads || w >= MAX_WORKERS) {
        atomic_fetch_add(&c->bad_worker, 1);
    } else if (atomic_exchange(&c->busy[w], 1) != 0) {
        atomic_fetch_add(&c->overlap, 1); /* two tasks at once on one worker index */
    }
    if (c->sleep_us) sleep_us(c->sleep_us);
    if (w >= 0 && w < c->threads && w < MAX_WORKERS) atomic_store(&c->busy[w], 0);
    atomic_fetch_add(&c->ended, 1);
}

static void count_done(void *arg) {
    count_job *c = arg;
    c->ended_at_done = atomic_load(&c->ended);
    c->finished_at_done = c->job.finished;
    c->skipped_at_done = c->job.skipped;
    atomic_fetch_add(&c->done_calls, 1);
    if (c->done_latch) latch_add(c->done_latch);
}

static int runs_exactly_once(const count_job *c) {
    for (int i = 0; i < c->ntasks; i++)
        if (atomic_load(&c->runs[i]) != 1) return 0;
    return 1;
}

static void test_exactly_once(void) {
    const int thread_counts[] = {1, 2, 3, 8};
    for (size_t k = 0; k < sizeof thread_counts / sizeof *thread_counts; k++) {
        int t = thread_counts[k];
        char err[256] = "";
        pool *p = pool_new(t, 0, err);
        CHECK(p != NULL, "pool_new(%d): %s", t, err);
        if (!p) continue;
        CHECK(pool_threads(p) == t, "threads %d, asked %d", pool_threads(p), t);

        /* pool_run: blocking, every task once, valid worker, no overlap per worker. */
        const int sizes[] = {1, 2, 7, 1000};
        for (size_t s = 0; s < sizeof sizes / sizeof *sizes; s++) {
            count_job c;
            count_init(&c, sizes[s], t, sizes[s] < 100 ? 200 : 0);
            int rc = pool_run(p, c.ntasks, count_task, &c);
            CHECK(rc == 0, "pool_run threads %d ntasks %d: %d", t, c.ntasks, rc);
            CHECK(runs_exactly_once(&c), "threads %d ntasks %d: a task ran != once", t, c.ntasks);
            CHECK(atomic_load(&c.ended) == c.ntasks, "pool_run returned after %d of %d tasks",
                  atomic_load(&c.ended), c.ntasks);
            CHECK(atomic_load(&c.bad_worker) == 0, "threads %d: %d bad worker indices", t,
                  atomic_load(&c.bad_worker));
            CHECK(atomic_load(&c.overlap) == 0, "threads %d: worker index used twice at once", t);
            free(c.runs);
        }

        /* pool_submit with done: once, after every task has ended. */
        latch dl;
        latch_init(&dl);
        count_job c;
        count_init(&c, 500, t, 0);
        c.done_latch = &dl;
        CHECK(pool_submit(p, &c.job, c.ntasks, count_task, count_done, &c) == 0, "submit");
        CHECK(latch_wait(&dl, 1), "threads %d: done never ran", t);
        sleep_us(2000); /* room for a wrong second call */
        CHECK(atomic_load(&c.done_calls) == 1, "done ran %d times", atomic_load(&c.done_calls));
        CHECK(c.ended_at_done == c.ntasks, "done ran after %d of %d tasks", c.ended_at_done,
              c.ntasks);
        CHECK(c.finished_at_done == c.ntasks && c.skipped_at_done == 0, "finished %d skipped %d",
              c.finished_at_done, c.skipped_at_done);
        CHECK(runs_exactly_once(&c), "submit, threads %d: a task ran != once", t);
        CHECK(atomic_load(&c.bad_worker) == 0, "bad worker index");
        CHECK(pool_jobs(p) == 0, "pool_jobs %d after all done", pool_jobs(p));
        /* Cancel losing the race with completion (storage still alive): a no-op. */
        pool_cancel(&c.job);
        CHECK(atomic_load(&c.done_calls) == 1 && pool_jobs(p) == 0,
              "cancel after completion: done %d times, pool_jobs %d", atomic_load(&c.done_calls),
              pool_jobs(p));
        free(c.runs);
        latch_destroy(&dl);

        /* done may be NULL. */
        count_init(&c, 20, t, 0);
        CHECK(pool_submit(p, &c.job, c.ntasks, count_task, NULL, &c) == 0, "submit, no done");
        pool_free(p); /* joins; the job may be cut short, but what ran ran once */
        int ran = 0, over = 0;
        for (int i = 0; i < c.ntasks; i++) {
            int r = atomic_load(&c.runs[i]);
            ran += r;
            over += r > 1;
        }
        CHECK(over == 0 && ran == atomic_load(&c.ended),
              "no-done job: %d tasks ran more than once, %d ran, %d ended", over, ran,
              atomic_load(&c.ended));
        free(c.runs);
    }
}

/* ---- a job wakes every idle worker: N tasks on N workers all run at once ---- */

typedef struct meet {
    latch arrived;
    int n;
    atomic_int missed;
} meet;

static void meet_task(void *arg, int task, int w) {
    (void)task;
    (void)w;
    meet *m = arg;
    latch_add(&m->arrived);
    /* Wait (bounded) for the others: only possible if they run concurrently. */
    struct timespec dl;
    clock_gettime(CLOCK_REALTIME, &dl);
    dl.tv_sec += 2;
    pthread_mutex_lock(&m->arrived.mu);
    int rc = 0;
    while (m->arrived.n < m->n && rc == 0)
        rc = pthread_cond_timedwait(&m->arrived.cv, &m->arrived.mu, &dl);
    if (m->arrived.n < m->n) atomic_fetch_add(&m->missed, 1);
    pthread_mutex_unlock(&m->arrived.mu);
}

static void test_parallel(void) {
    const int t = 4;
    char err[256] = "";
    pool *p = pool_new(t, 0, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;
    sleep_us(10000); /* let every worker go idle first */
    meet m;
    memset(&m, 0, sizeof m);
    latch_init(&m.arrived);
    m.n = t;
    CHECK(pool_run(p, t, meet_task, &m) == 0, "pool_run");
    CHECK(atomic_load(&m.missed) == 0, "%d of %d tasks never saw all %d workers busy at once",
          atomic_load(&m.missed), t, t);
    latch_destroy(&m.arrived);
    pool_free(p);
}

/* ---- done calls back into the pool: a chain of jobs, each submitted by the last's done ---- */

typedef struct chain {
    pool *p;
    pool_job job;
    int left;         /* jobs still to submit */
    int jobs_in_done; /* pool_jobs seen from done, should be 0 (this one is complete) */
    atomic_int tasks;
    latch dl;
} chain;

static void chain_task(void *arg, int task, int w) {
    (void)task;
    (void)w;
    chain *c = arg;
    atomic_fetch_add(&c->tasks, 1);
}

static void chain_done(void *arg) {
    chain *c = arg;
    int n = pool_jobs(c->p);
    if (n > c->jobs_in_done) c->jobs_in_done = n;
    /* Resubmitting the same pool_job from its own done is allowed: the pool let go of it. */
    if (c->left > 0 && (c->left--, pool_submit(c->p, &c->job, 3, chain_task, chain_done, c) == 0))
        return;
    latch_add(&c->dl);
}

static void test_done_reenters(void) {
    char err[256] = "";
    chain c;
    memset(&c, 0, sizeof c);
    c.p = pool_new(2, 1, err); /* max_jobs 1: the finished job must already be out of the count */
    CHECK(c.p != NULL, "pool_new: %s", err);
    if (!c.p) return;
    latch_init(&c.dl);
    c.left = 9;
    CHECK(pool_submit(c.p, &c.job, 3, chain_task, chain_done, &c) == 0, "submit chain");
    CHECK(latch_wait(&c.dl, 1), "chain did not finish");
    CHECK(c.left == 0 && atomic_load(&c.tasks) == 30, "chain: %d left, %d tasks", c.left,
          atomic_load(&c.tasks));
    CHECK(c.jobs_in_done == 0, "pool_jobs %d inside done", c.jobs_in_done);
    latch_destroy(&c.dl);
    pool_free(c.p);
}

/* ---- several submitting threads at once ---- */

#define SUBMITTERS 4
#define JOBS_EACH  40

typedef struct submitter {
    pool *p;
    int id;
    int failures;
} submitter;

static void *submitter_main(void *arg) {
    submitter *s = arg;
    latch dl;
    latch_init(&dl);
    count_job jobs[JOBS_EACH / 2];
    int submitted = 0;
    for (int i = 0; i < JOBS_EACH; i++) {
        int ntasks = 1 + (s->id * 31 + i * 17) % 60;
        if (i % 2 == 0) { /* half blocking, half asynchronous */
            count_job c;
            count_init(&c, ntasks, pool_threads(s->p), 0);
            if (pool_run(s->p, ntasks, count_task, &c) != 0 || !runs_exactly_once(&c) ||
                atomic_load(&c.bad_worker))
                s->failures++;
            free(c.runs);
        } else {
            count_job *c = &jobs[submitted];
            count_init(c, ntasks, pool_threads(s->p), 0);
            c->done_latch = &dl;
            if (pool_submit(s->p, &c->job, ntasks, count_task, count_done, c) == 0)
                submitted++;
            else
                s->failures++;
        }
    }
    if (!latch_wait(&dl, submitted)) s->failures += 1000;
    for (int i = 0; i < submitted; i++) {
        if (!runs_exactly_once(&jobs[i]) || atomic_load(&jobs[i].done_calls) != 1 ||
            jobs[i].ended_at_done != jobs[i].ntasks || atomic_load(&jobs[i].bad_worker))
            s->failures++;
        free(jobs[i].runs);
    }
    latch_destroy(&dl);
    return NULL;
}

static void test_concurrent_submitters(void) {
    char err[256] = "";
    pool *p = pool_new(3, 0, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;
    pthread_t th[SUBMITTERS];
    submitter s[SUBMITTERS];
    for (int i = 0; i < SUBMITTERS; i++) {
        s[i] = (submitter){p, i, 0};
        pthread_create(&th[i], NULL, submitter_main, &s[i]);
    }
    for (int i = 0; i < SUBMITTERS; i++) {
        pthread_join(th[i], NULL);
        CHECK(s[i].failures == 0, "submitter %d: %d failures", i, s[i].failures);
    }
    CHECK(pool_jobs(p) == 0, "pool_jobs %d after all done", pool_jobs(p));
    pool_free(p);
}

/* ---- fairness: a small job does not wait behind a large one ---- */

typedef struct fair {
    atomic_int large_ended;
    int large_at_small_done; /* large tasks ended when the small job completed */
    int small_before_large;
    atomic_int large_done;
    latch dl;
} fair;

static void large_task(void *arg, int task, int w) {
    (void)task;
    (void)w;
    fair *f = arg;
    sleep_us(1000);
    atomic_fetch_add(&f->large_ended, 1);
}
static void large_done(void *arg) {
    fair *f = arg;
    atomic_store(&f->large_done, 1);
    latch_add(&f->dl);
}
static void small_task(void *arg, int task, int w) {
    (void)arg;
    (void)task;
    (void)w;
    sleep_us(1000);
}
static void small_done(void *arg) {
    fair *f = arg;
    f->large_at_small_done = atomic_load(&f->large_ended);
    f->small_before_large = !atomic_load(&f->large_done);
    latch_add(&f->dl);
}

static void test_fairness(void) {
    const int thread_counts[] = {1, 2};
    for (int k = 0; k < 2; k++) {
        int t = thread_counts[k];
        char err[256] = "";
        pool *p = pool_new(t, 0, err);
        CHECK(p != NULL, "pool_new: %s", err);
        if (!p) continue;
        fair f;
        memset(&f, 0, sizeof f);
        latch_init(&f.dl);
        pool_job large, small;
        CHECK(pool_submit(p, &large, 200, large_task, large_done, &f) == 0, "submit large");
        CHECK(pool_submit(p, &small, 4, small_task, small_done, &f) == 0, "submit small");
        CHECK(latch_wait(&f.dl, 2), "fairness jobs did not complete");
        CHECK(f.small_before_large, "threads %d: small job completed after the large one", t);
        /* Round-robin gives the small job every other task: it is done after a handful of the
         * large job's 200; 50% would mean it waited in line. */
        CHECK(f.large_at_small_done < 100, "threads %d: small job done after %d of 200 large", t,
              f.large_at_small_done);
        CHECK(t != 1 || f.large_at_small_done <= 20,
              "one thread: small job done after %d large tasks (round-robin gives ~4)",
              f.large_at_small_done);
        latch_destroy(&f.dl);
        pool_free(p);
    }
}

/* ---- cancel ---- */

/* Tasks that block on a gate until the test opens it. */
typedef struct gate_job {
    pool_job job;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int open;
    latch started;
    latch dl;
    atomic_int done_calls;
    pthread_t done_thread;
    int finished_at_done, skipped_at_done;
} gate_job;

static void gate_init(gate_job *g) {
    memset(g, 0, sizeof *g);
    pthread_mutex_init(&g->mu, NULL);
    pthread_cond_init(&g->cv, NULL);
    latch_init(&g->started);
    latch_init(&g->dl);
}
static void gate_destroy(gate_job *g) {
    pthread_cond_destroy(&g->cv);
    pthread_mutex_destroy(&g->mu);
    latch_destroy(&g->started);
    latch_destroy(&g->dl);
}
static void gate_open(gate_job *g) {
    pthread_mutex_lock(&g->mu);
    g->open = 1;
    pthread_cond_broadcast(&g->cv);
    pthread_mutex_unlock(&g->mu);
}
static void gate_task(void *arg, int task, int w) {
    (void)task;
    (void)w;
    gate_job *g = arg;
    latch_add(&g->started);
    pthread_mutex_lock(&g->mu);
    while (!g->open) pthread_cond_wait(&g->cv, &g->mu);
    pthread_mutex_unlock(&g->mu);
}
static void gate_done(void *arg) {
    gate_job *g = arg;
    g->done_thread = pthread_self();
    g->finished_at_done = g->job.finished;
    g->skipped_at_done = g->job.skipped;
    atomic_fetch_add(&g->done_calls, 1);
    latch_add(&g->dl);
}

static void *open_later(void *arg) {
    sleep_us(50000);
    gate_open(arg);
    return NULL;
}

static void test_cancel(void) {
    char err[256] = "";
    pool *p = pool_new(2, 0, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;

    /* Two tasks running (both workers blocked), 48 queued: cancel twice, done waits for the
     * running ones, then runs once. */
    gate_job g;
    gate_init(&g);
    CHECK(pool_submit(p, &g.job, 50, gate_task, gate_done, &g) == 0, "submit gated");
    CHECK(latch_wait(&g.started, 2), "gated tasks did not start");
    pool_cancel(&g.job);
    pool_cancel(&g.job);
    CHECK(atomic_load(&g.done_calls) == 0, "done ran while tasks were still running");
    CHECK(pool_jobs(p) == 1, "pool_jobs %d while the cancelled job runs", pool_jobs(p));
    gate_open(&g);
    CHECK(latch_wait(&g.dl, 1), "cancelled job never completed");
    CHECK(atomic_load(&g.done_calls) == 1, "done ran %d times", atomic_load(&g.done_calls));
    CHECK(g.finished_at_done == 2 && g.skipped_at_done == 48, "finished %d skipped %d",
          g.finished_at_done, g.skipped_at_done);
    CHECK(latch_get(&g.started) == 2, "%d tasks started after cancel", latch_get(&g.started));
    pool_cancel(&g.job); /* after done, storage alive: nothing happens */
    CHECK(atomic_load(&g.done_calls) == 1, "cancel after done called done again");
    CHECK(pool_jobs(p) == 0, "pool_jobs %d", pool_jobs(p));
    gate_destroy(&g);

    /* Slow tasks, cancelled after a few have ended. */
    latch dl;
    latch_init(&dl);
    count_job c;
    count_init(&c, 100, 2, 2000);
    c.done_latch = &dl;
    CHECK(pool_submit(p, &c.job, c.ntasks, count_task, count_done, &c) == 0, "submit slow");
    double give_up = now_s() + 10; /* the test may poll; the pool may not */
    while (atomic_load(&c.ended) < 4 && now_s() < give_up) sleep_us(500);
    pool_cancel(&c.job);
    CHECK(latch_wait(&dl, 1), "cancelled slow job never completed");
    sleep_us(5000);
    CHECK(atomic_load(&c.done_calls) == 1, "done ran %d times", atomic_load(&c.done_calls));
    CHECK(c.finished_at_done + c.skipped_at_done == c.ntasks, "finished %d + skipped %d != %d",
          c.finished_at_done, c.skipped_at_done, c.ntasks);
    CHECK(c.skipped_at_done > 0 && c.finished_at_done >= 4, "finished %d skipped %d",
          c.finished_at_done, c.skipped_at_done);
    CHECK(c.ended_at_done == c.finished_at_done, "done ran with %d ended, %d finished",
          c.ended_at_done, c.finished_at_done);
    int ran = 0;
    for (int i = 0; i < c.ntasks; i++) ran += atomic_load(&c.runs[i]);
    CHECK(ran == c.finished_at_done, "%d tasks ran, %d finished", ran, c.finished_at_done);
    free(c.runs);
    latch_destroy(&dl);
    pool_free(p);

    /* Nothing running: done runs on the cancelling thread, before pool_cancel returns. */
    p = pool_new(1, 0, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;
    gate_job block, queued;
    gate_init(&block);
    gate_init(&queued);
    CHECK(pool_submit(p, &block.job, 1, gate_task, gate_done, &block) == 0, "submit block");
    CHECK(latch_wait(&block.started, 1), "blocking task did not start");
    CHECK(pool_submit(p, &queued.job, 10, gate_task, gate_done, &queued) == 0, "submit queued");
    CHECK(pool_jobs(p) == 2, "pool_jobs %d, want 2", pool_jobs(p));
    pool_cancel(&queued.job);
    CHECK(atomic_load(&queued.done_calls) == 1, "done did not run inside pool_cancel");
    CHECK(atomic_load(&queued.done_calls) == 1 && pthread_equal(queued.done_thread, pthread_self()),
          "done of an idle cancelled job ran on another thread");
    CHECK(queued.finished_at_done == 0 && queued.skipped_at_done == 10, "finished %d skipped %d",
          queued.finished_at_done, queued.skipped_at_done);
    CHECK(pool_jobs(p) == 1, "pool_jobs %d, want 1", pool_jobs(p));
    gate_open(&block);
    CHECK(latch_wait(&block.dl, 1), "blocking job never completed");
    CHECK(latch_get(&queued.started) == 0, "a task of the cancelled job ran");
    pool_free(p);
    gate_destroy(&block);
    gate_destroy(&queued);
}

/* Every task from index 5 on cancels its own job, twice: many concurrent cancels from inside. */
static void self_cancel_task(void *arg, int task, int w) {
    count_job *c = arg;
    count_task(arg, task, w);
    if (task >= 5) {
        pool_cancel(&c->job);
        pool_cancel(&c->job);
    }
}

static void test_cancel_inside(void) {
    const int thread_counts[] = {1, 2, 4};
    for (int k = 0; k < 3; k++) {
        int t = thread_counts[k];
        char err[256] = "";
        pool *p = pool_new(t, 0, err);
        CHECK(p != NULL, "pool_new: %s", err);
        if (!p) continue;
        latch dl;
        latch_init(&dl);
        count_job c;
        count_init(&c, 100, t, 200);
        c.done_latch = &dl;
        CHECK(pool_submit(p, &c.job, c.ntasks, self_cancel_task, count_done, &c) == 0, "submit");
        CHECK(latch_wait(&dl, 1), "threads %d: self-cancelled job never completed", t);
        sleep_us(2000);
        CHECK(atomic_load(&c.done_calls) == 1, "done ran %d times", atomic_load(&c.done_calls));
        CHECK(c.finished_at_done + c.skipped_at_done == c.ntasks, "finished %d + skipped %d",
              c.finished_at_done, c.skipped_at_done);
        CHECK(c.finished_at_done >= 6 && c.skipped_at_done > 0,
              "threads %d: finished %d skipped %d", t, c.finished_at_done, c.skipped_at_done);
        CHECK(pool_jobs(p) == 0, "pool_jobs %d", pool_jobs(p));
        /* The pool still works afterwards. */
        count_job d;
        count_init(&d, 30, t, 0);
        CHECK(pool_run(p, d.ntasks, count_task, &d) == 0 && runs_exactly_once(&d),
              "pool_run after self-cancel");
        free(d.runs);
        free(c.runs);
        latch_destroy(&dl);
        pool_free(p);
    }
}

/* Many short jobs, cancelled while they race to finish: cancel before, during and after
 * completion must keep done to exactly one call. Job storage lives until the end. */
static void test_cancel_race(void) {
    enum { N = 300 };
    char err[256] = "";
    pool *p = pool_new(4, 0, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;
    latch dl;
    latch_init(&dl);
    count_job *c = calloc(N, sizeof *c);
    int bad = 0;
    for (int i = 0; i < N; i++) {
        count_init(&c[i], 1 + i % 8, 4, 0);
        c[i].done_latch = &dl;
        if (pool_submit(p, &c[i].job, c[i].ntasks, count_task, count_done, &c[i]) != 0) bad++;
        if (i % 3 == 0) pool_cancel(&c[i].job);
        if (i >= 5 && i % 3 == 1) pool_cancel(&c[i - 5].job);
    }
    CHECK(bad == 0, "%d submits refused", bad);
    CHECK(latch_wait(&dl, N), "only %d of %d jobs completed", latch_get(&dl), N);
    int twice = 0, sum = 0, overrun = 0;
    for (int i = 0; i < N; i++) {
        twice += atomic_load(&c[i].done_calls) != 1;
        sum += c[i].finished_at_done + c[i].skipped_at_done != c[i].ntasks;
        for (int k = 0; k < c[i].ntasks; k++) overrun += atomic_load(&c[i].runs[k]) > 1;
        free(c[i].runs);
    }
    CHECK(twice == 0, "%d jobs did not see done exactly once", twice);
    CHECK(sum == 0, "%d jobs with finished + skipped != ntasks", sum);
    CHECK(overrun == 0, "%d tasks ran more than once", overrun);
    CHECK(pool_jobs(p) == 0, "pool_jobs %d", pool_jobs(p));
    free(c);
    latch_destroy(&dl);
    pool_free(p);
}

/* ---- max_jobs ---- */

static void test_max_jobs(void) {
    char err[256] = "";
    pool *p = pool_new(1, 2, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;
    gate_job a, b, extra;
    gate_init(&a);
    gate_init(&b);
    gate_init(&extra);
    CHECK(pool_submit(p, &a.job, 1, gate_task, gate_done, &a) == 0, "submit a");
    CHECK(pool_submit(p, &b.job, 3, gate_task, gate_done, &b) == 0, "submit b");
    CHECK(pool_submit(p, &extra.job, 1, gate_task, gate_done, &extra) == -1,
          "third job accepted with max_jobs 2");
    CHECK(pool_run(p, 1, gate_task, &extra) == -1, "pool_run accepted with max_jobs 2");
    CHECK(pool_jobs(p) == 2, "pool_jobs %d, want 2", pool_jobs(p));
    gate_open(&a);
    gate_open(&b);
    CHECK(latch_wait(&a.dl, 1) && latch_wait(&b.dl, 1), "jobs did not complete");
    CHECK(pool_jobs(p) == 0, "pool_jobs %d after done", pool_jobs(p));
    /* Room again. */
    count_job c;
    count_init(&c, 10, 1, 0);
    CHECK(pool_run(p, c.ntasks, count_task, &c) == 0 && runs_exactly_once(&c),
          "pool_run after refusal");
    free(c.runs);
    gate_open(&extra);
    CHECK(pool_submit(p, &extra.job, 1, gate_task, gate_done, &extra) == 0, "submit after refusal");
    CHECK(latch_wait(&extra.dl, 1), "job after refusal did not complete");

    /* Invalid input is refused, not crashed on. */
    pool_job j;
    CHECK(pool_submit(p, &j, 0, count_task, NULL, NULL) == -1, "ntasks 0 accepted");
    CHECK(pool_submit(p, &j, -5, count_task, NULL, NULL) == -1, "ntasks -5 accepted");
    CHECK(pool_submit(p, &j, 1, NULL, NULL, NULL) == -1, "NULL fn accepted");
    CHECK(pool_submit(NULL, &j, 1, count_task, NULL, NULL) == -1, "NULL pool accepted");
    CHECK(pool_run(p, 0, count_task, NULL) == -1, "pool_run ntasks 0 accepted");
    CHECK(pool_jobs(p) == 0, "pool_jobs %d after refusals", pool_jobs(p));
    pool_free(p);
    gate_destroy(&a);
    gate_destroy(&b);
    gate_destroy(&extra);
}

/* ---- pool_free with jobs queued ---- */

static void test_free_queued(void) {
    char err[256] = "";
    pool *p = pool_new(1, 0, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;
    gate_job a, b, c;
    gate_init(&a);
    gate_init(&b);
    gate_init(&c);
    CHECK(pool_submit(p, &a.job, 1, gate_task, gate_done, &a) == 0, "submit a");
    CHECK(latch_wait(&a.started, 1), "a did not start");
    CHECK(pool_submit(p, &b.job, 10, gate_task, gate_done, &b) == 0, "submit b");
    CHECK(pool_submit(p, &c.job, 5, gate_task, gate_done, &c) == 0, "submit c");
    gate_open(&b);
    gate_open(&c);
    /* a's task blocks the only worker until after pool_free has set stop. */
    pthread_t opener;
    pthread_create(&opener, NULL, open_later, &a);
    double t0 = now_s();
    pool_free(p);
    double dt = now_s() - t0;
    pthread_join(opener, NULL);
    CHECK(dt >= 0.04, "pool_free returned after %.3f s, before the running task ended", dt);
    CHECK(atomic_load(&a.done_calls) == 1 && a.finished_at_done == 1,
          "running job: done %d finished %d", atomic_load(&a.done_calls), a.finished_at_done);
    CHECK(!pthread_equal(a.done_thread, pthread_self()),
          "running job's done ran on pool_free's thread");
    gate_job *q[2] = {&b, &c};
    for (int i = 0; i < 2; i++) {
        gate_job *g = q[i];
        int n = i == 0 ? 10 : 5;
        CHECK(atomic_load(&g->done_calls) == 1, "queued job %d: done ran %d times", i,
              atomic_load(&g->done_calls));
        CHECK(g->finished_at_done == 0 && g->skipped_at_done == n,
              "queued job %d: finished %d skipped %d", i, g->finished_at_done, g->skipped_at_done);
        CHECK(pthread_equal(g->done_thread, pthread_self()),
              "queued job %d: done not on pool_free's thread", i);
    }
    gate_destroy(&a);
    gate_destroy(&b);
    gate_destroy(&c);
}

/* ---- construction ---- */

static void test_new(void) {
    char err[256] = "";
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    pool *p = pool_new(0, 0, err);
    CHECK(p != NULL, "pool_new(0): %s", err);
    CHECK(pool_threads(p) == (ncpu < 1 ? 1 : ncpu), "pool_new(0): %d threads, %ld cores",
          pool_threads(p), ncpu);
    pool_free(p);
    p = pool_new(-3, 0, err);
    CHECK(p != NULL && pool_threads(p) == (ncpu < 1 ? 1 : ncpu), "pool_new(-3)");
    pool_free(p);

    err[0] = 0;
    p = pool_new(1000000, 0, err);
    CHECK(p == NULL && err[0], "pool_new(1000000 threads) accepted");
    pool_free(p);
    err[0] = 0;
    p = pool_new(2, -1, err);
    CHECK(p == NULL && err[0], "pool_new(max_jobs -1) accepted");
    pool_free(p);
    pool_free(NULL);
    CHECK(pool_jobs(NULL) == 0 && pool_threads(NULL) == 0, "NULL pool accessors");
    pool_cancel(NULL);

    /* An idle pool is freed promptly and no thread spins while idle. */
    p = pool_new(4, 0, err);
    CHECK(p != NULL, "pool_new(4): %s", err);
    clock_t c0 = clock();
    sleep_us(100000);
    double cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
    CHECK(cpu < 0.05, "idle pool used %.3f s of CPU in 0.1 s", cpu);
    pool_free(p);
}

/* ---- heavy jobs leave a worker free; jobs share by time ---- */

typedef struct heavy_job {
    pool_job job;
    atomic_int *running, *peak; /* heavy tasks running now, and the most at once */
    latch *dl;
} heavy_job;

static void heavy_task(void *arg, int task, int w) {
    (void)task;
    (void)w;
    heavy_job *h = arg;
    int now = atomic_fetch_add(h->running, 1) + 1;
    int pk = atomic_load(h->peak);
    while (now > pk && !atomic_compare_exchange_weak(h->peak, &pk, now)) {
    }
    sleep_us(20000);
    atomic_fetch_sub(h->running, 1);
}
static void heavy_done(void *arg) {
    latch_add(((heavy_job *)arg)->dl);
}

typedef struct light_job {
    pool_job job;
    atomic_int *heavy_running;
    atomic_int ran_beside; /* tasks that ran while heavy ones held threads - 1 workers */
    latch *dl;
} light_job;

static void light_task(void *arg, int task, int w) {
    (void)task;
    (void)w;
    light_job *l = arg;
    if (atomic_load(l->heavy_running) > 0) atomic_fetch_add(&l->ran_beside, 1);
    sleep_us(1000);
}
static void light_done(void *arg) {
    latch_add(((light_job *)arg)->dl);
}

static void test_heavy(void) {
    const int threads[] = {1, 3};
    for (int k = 0; k < 2; k++) {
        char err[256] = "";
        pool *p = pool_new(threads[k], 0, err);
        CHECK(p != NULL, "pool_new: %s", err);
        if (!p) continue;
        atomic_int running, peak;
        atomic_init(&running, 0);
        atomic_init(&peak, 0);
        latch dl;
        latch_init(&dl);
        heavy_job h[3];
        for (int i = 0; i < 3; i++) {
            h[i] = (heavy_job){.running = &running, .peak = &peak, .dl = &dl};
            CHECK(pool_submit_flags(p, &h[i].job, 8, heavy_task, heavy_done, &h[i], POOL_HEAVY) ==
                      0,
                  "submit heavy");
        }
        light_job l = {.heavy_running = &running, .dl = &dl};
        atomic_init(&l.ran_beside, 0);
        sleep_us(5000);
        CHECK(pool_submit(p, &l.job, 10, light_task, light_done, &l) == 0, "submit light");
        CHECK(latch_wait(&dl, 4), "heavy and light jobs did not complete");
        int cap = threads[k] > 1 ? threads[k] - 1 : 1;
        CHECK(atomic_load(&peak) == cap, "threads %d: heavy tasks ran %d at once, want %d",
              threads[k], atomic_load(&peak), cap);
        /* With a worker kept free the light job runs beside the heavy ones, not after them. */
        CHECK(threads[k] == 1 || atomic_load(&l.ran_beside) == 10,
              "threads %d: %d of 10 light tasks ran beside the heavy ones", threads[k],
              atomic_load(&l.ran_beside));
        latch_destroy(&dl);
        pool_free(p);
    }
}

int main(void) {
    double t0 = now_s();
    test_new();
    test_exactly_once();
    test_parallel();
    test_done_reenters();
    test_concurrent_submitters();
    test_fairness();
    test_cancel();
    test_cancel_inside();
    test_cancel_race();
    test_max_jobs();
    test_free_queued();
    test_heavy();
    printf("test_pool: %.2f s\n", now_s() - t0);
    return CHECK_DONE();
}
