/* pool.c - the worker pool behind server/job (docs/DESIGN.md "One request, end to end"): a
 * fixed set of pthreads that run the tiles of every job in flight, shared by time (each job's
 * virtual clock, pool.h) so one large frame does not hold up the small ones queued after it.
 *
 * One mutex guards everything mutable: the run list, the job counters and the stop flag. A job
 * sits on the run list exactly while it has tasks to hand out (not cancelled, next < ntasks),
 * in submission order; a worker scans it for the smallest virtual clock (O(jobs), bounded by
 * max_jobs, next to a tile of milliseconds).
 * A task is taken and finished under the lock (two short critical sections per task, cheap
 * next to a tile of about a millisecond); fn and done always run with no lock held, so they may
 * call back into the pool (pool_cancel from a task is how an abandoned request stops). */
#include "pool.h"

#include <assert.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "clock.h"

/* More threads than this is a configuration mistake, not a wish: refuse it rather than try to
 * create them. */
#define POOL_MAX_THREADS 4096

typedef struct worker_slot {
    struct pool *pool;
    int index;
} worker_slot;

struct pool {
    pthread_mutex_t mu;
    pthread_cond_t work;   /* signalled when the run list gains a job, or on stop */
    pool_job *head, *tail; /* run list: jobs with tasks to hand out */
    int njobs;             /* submitted and not yet complete */
    int heavy_running;     /* tasks of POOL_HEAVY jobs running now */
    int heavy_cap;         /* most of those at once: threads - 1, at least 1 */
    int max_jobs;          /* 0 = no limit */
    int stop;
    int threads;
    pthread_t *tids;
    worker_slot *workers;
};

static void set_err(char *err, const char *fmt, const char *what, int code) {
    if (err) snprintf(err, 256, fmt, what, code);
}

/* With p->mu held. */
static int has_tasks(const pool_job *j) {
    return !j->cancelled && j->next < j->ntasks;
}

/* With p->mu held. Takes j, which follows prev on the run list (prev NULL: j is the head), off
 * it. */
static void unlink_after(pool *p, pool_job *prev, pool_job *j) {
    if (prev)
        prev->link = j->link;
    else
        p->head = j->link;
    if (p->tail == j) p->tail = prev;
    j->link = NULL;
}

/* With p->mu held. Unlinks j from the run list if it is there. O(run list), which is bounded
 * by max_jobs and only walked on cancel. */
static void unlink_job(pool *p, pool_job *j) {
    pool_job *prev = NULL;
    for (pool_job *q = p->head; q; prev = q, q = q->link)
        if (q == j) {
            unlink_after(p, prev, j);
            return;
        }
}

/* With p->mu held. Decides completion at most once: both a worker finishing the last running
 * task and pool_cancel can get here, and `completed` is what keeps done from running twice.
 * A job without tasks to hand out is already off the run list (the worker that took its last
 * task or cancel_locked took it off). Returns 1 when the caller must run done, unlocked. */
static int try_complete(pool *p, pool_job *j) {
    if (j->completed || j->running > 0 || has_tasks(j)) return 0;
    assert(j->finished + j->skipped == j->ntasks);
    j->completed = 1;
    p->njobs--;
    assert(p->njobs >= 0);
    return 1;
}

/* With p->mu held. Cancels j; returns 1 when the caller must run done. */
static int cancel_locked(pool *p, pool_job *j) {
    if (j->cancelled || j->completed) return 0;
    if (j->next < j->ntasks) unlink_job(p, j);
    j->skipped = j->ntasks - j->next;
    j->cancelled = 1;
    return try_complete(p, j);
}

/* With p->mu held, for a job try_complete or cancel_locked has just completed: runs its done
 * with the lock released (done may submit, cancel or free), then takes the lock again. From
 * the unlock on, j may already be freed or resubmitted by its owner: done and its argument are
 * read first. */
static void run_done_unlocked(pool *p, pool_job *j) {
    pool_done_fn done = j->done;
    void *arg = j->arg;
    pthread_mutex_unlock(&p->mu);
    if (done) done(arg);
    pthread_mutex_lock(&p->mu);
}

/* With p->mu held. The job a free worker serves next: the smallest virtual clock among the
 * jobs with tasks (the first in submission order among equals), heavy ones only while fewer
 * than heavy_cap heavy tasks run. *prev gets its predecessor on the run list. NULL: none. */
static pool_job *pick(pool *p, pool_job **prev) {
    pool_job *best = NULL, *q_prev = NULL;
    for (pool_job *q = p->head; q; q_prev = q, q = q->link) {
        if ((q->flags & POOL_HEAVY) && p->heavy_running >= p->heavy_cap) continue;
        if (!best || q->vclock_ns < best->vclock_ns) {
            best = q;
            *prev = q_prev;
        }
    }
    return best;
}

static void *worker_main(void *arg) {
    worker_slot *w = arg;
    pool *p = w->pool;
    pthread_mutex_lock(&p->mu);
    for (;;) {
        pool_job *j = NULL, *prev = NULL;
        while (!p->stop && !(j = pick(p, &prev))) pthread_cond_wait(&p->work, &p->mu);
        if (p->stop) break;

        assert(has_tasks(j));
        int task = j->next++;
        j->running++;
        int heavy = (j->flags & POOL_HEAVY) != 0;
        if (heavy) p->heavy_running++;
        assert(p->heavy_running <= p->heavy_cap);
        if (j->next == j->ntasks) unlink_after(p, prev, j); /* its last task handed out */
        pool_task_fn fn = j->fn;
        void *fn_arg = j->arg;
        pthread_mutex_unlock(&p->mu);

        long long t0 = clk_now_ns();
        fn(fn_arg, task, w->index);
        long long ran = clk_now_ns() - t0;

        pthread_mutex_lock(&p->mu);
        j->vclock_ns += ran > 0 ? ran : 0;
        if (heavy) {
            p->heavy_running--;
            /* A heavy job may have been waiting for this slot. */
            pthread_cond_signal(&p->work);
        }
        j->running--;
        j->finished++;
        assert(j->running >= 0 && j->finished + j->skipped <= j->ntasks);
        if (try_complete(p, j)) run_done_unlocked(p, j);
    }
    pthread_mutex_unlock(&p->mu);
    return NULL;
}

/* Stops and joins the first n workers. */
static void stop_workers(pool *p, int n) {
    pthread_mutex_lock(&p->mu);
    p->stop = 1;
    pthread_cond_broadcast(&p->work);
    pthread_mutex_unlock(&p->mu);
    for (int i = 0; i < n; i++) pthread_join(p->tids[i], NULL);
}

pool *pool_new(int threads, int max_jobs, char err[256]) {
    if (threads <= 0) {
        long n = sysconf(_SC_NPROCESSORS_ONLN);
        threads = n < 1 ? 1 : n > POOL_MAX_THREADS ? POOL_MAX_THREADS : (int)n;
    }
    if (threads > POOL_MAX_THREADS) {
        set_err(err, "pool: %s %d (at most 4096)", "threads", threads);
        return NULL;
    }
    if (max_jobs < 0) {
        set_err(err, "pool: %s %d (0 = no limit)", "max_jobs", max_jobs);
        return NULL;
    }
    pool *p = calloc(1, sizeof *p);
    if (p) {
        p->tids = calloc((size_t)threads, sizeof *p->tids);
        p->workers = calloc((size_t)threads, sizeof *p->workers);
    }
    if (!p || !p->tids || !p->workers) {
        if (p) {
            free(p->tids);
            free(p->workers);
        }
        free(p);
        set_err(err, "pool: %s (%d threads)", "out of memory", threads);
        return NULL;
    }
    p->threads = threads;
    p->max_jobs = max_jobs;
    p->heavy_cap = threads > 1 ? threads - 1 : 1;
    int rc = pthread_mutex_init(&p->mu, NULL);
    if (rc == 0) {
        rc = pthread_cond_init(&p->work, NULL);
        if (rc) pthread_mutex_destroy(&p->mu);
    }
    if (rc) {
        free(p->tids);
        free(p->workers);
        free(p);
        set_err(err, "pool: mutex/condvar init: %s (%d)", strerror(rc), rc);
        return NULL;
    }

    /* Workers start with every signal blocked (the mask is inherited), so asynchronous signals
     * such as SIGINT/SIGTERM go to the server's own threads, never to one rendering a tile. */
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    int started = 0;
    for (; started < threads; started++) {
        p->workers[started].pool = p;
        p->workers[started].index = started;
        rc = pthread_create(&p->tids[started], NULL, worker_main, &p->workers[started]);
        if (rc) break;
    }
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    if (rc) {
        stop_workers(p, started);
        set_err(err, "pool: pthread_create: %s (%d)", strerror(rc), rc);
        pthread_cond_destroy(&p->work);
        pthread_mutex_destroy(&p->mu);
        free(p->tids);
        free(p->workers);
        free(p);
        return NULL;
    }
    return p;
}

void pool_free(pool *p) {
    if (!p) return;
    stop_workers(p, p->threads);
    /* The workers are gone, so nothing is running: every job left on the run list completes
     * the moment it is cancelled, and its done runs here. A done that submits is refused
     * (stop is set), so the loop ends. */
    pthread_mutex_lock(&p->mu);
    while (p->head) {
        pool_job *j = p->head;
        if (cancel_locked(p, j)) run_done_unlocked(p, j);
    }
    pthread_mutex_unlock(&p->mu);
    pthread_cond_destroy(&p->work);
    pthread_mutex_destroy(&p->mu);
    free(p->tids);
    free(p->workers);
    free(p);
}

int pool_threads(const pool *p) {
    return p ? p->threads : 0;
}

int pool_submit(pool *p, pool_job *job, int ntasks, pool_task_fn fn, pool_done_fn done, void *arg) {
    return pool_submit_flags(p, job, ntasks, fn, done, arg, 0);
}

int pool_submit_flags(pool *p, pool_job *job, int ntasks, pool_task_fn fn, pool_done_fn done,
                      void *arg, unsigned flags) {
    if (!p || !job || !fn || ntasks < 1) return -1;
    pthread_mutex_lock(&p->mu);
    if (p->stop || p->njobs == INT_MAX || (p->max_jobs > 0 && p->njobs >= p->max_jobs)) {
        pthread_mutex_unlock(&p->mu);
        return -1;
    }
    /* Filled under the lock: the workers read these fields under it. */
    job->fn = fn;
    job->done = done;
    job->arg = arg;
    job->ntasks = ntasks;
    job->next = job->running = job->finished = job->skipped = 0;
    job->cancelled = job->completed = 0;
    job->flags = flags;
    /* Its clock starts level with the earliest job waiting: it neither jumps the queue of
     * time nor owes the time the others have had. */
    job->vclock_ns = 0;
    for (pool_job *q = p->head; q; q = q->link)
        if (q == p->head || q->vclock_ns < job->vclock_ns) job->vclock_ns = q->vclock_ns;
    job->link = NULL;
    job->pool = p;
    if (p->tail)
        p->tail->link = job;
    else
        p->head = job;
    p->tail = job;
    p->njobs++;
    /* A single task needs a single worker; more can keep everyone busy. */
    if (ntasks == 1)
        pthread_cond_signal(&p->work);
    else
        pthread_cond_broadcast(&p->work);
    pthread_mutex_unlock(&p->mu);
    return 0;
}

void pool_cancel(pool_job *job) {
    if (!job || !job->pool) return;
    pool *p = job->pool;
    pthread_mutex_lock(&p->mu);
    int run_done = cancel_locked(p, job);
    pool_done_fn done = job->done;
    void *arg = job->arg;
    pthread_mutex_unlock(&p->mu);
    /* Nothing was running, so no worker will finish this job: done is ours to run. */
    if (run_done && done) done(arg);
}

int pool_jobs(pool *p) {
    if (!p) return 0;
    pthread_mutex_lock(&p->mu);
    int n = p->njobs;
    pthread_mutex_unlock(&p->mu);
    return n;
}

/* pool_run's waiter lives on the caller's stack; the job does too, which is fine because the
 * pool lets go of a job once done has been called, and done is the last thing that touches
 * this struct before the caller wakes. */
typedef struct run_wait {
    pool_job job;
    pool_task_fn fn;
    void *arg;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int done;
} run_wait;

static void run_task(void *arg, int task, int worker) {
    run_wait *r = arg;
    r->fn(r->arg, task, worker);
}

static void run_done(void *arg) {
    run_wait *r = arg;
    pthread_mutex_lock(&r->mu);
    r->done = 1;
    /* Signalled with the lock held: the waiter cannot return (and destroy r) before we
     * unlock. */
    pthread_cond_signal(&r->cv);
    pthread_mutex_unlock(&r->mu);
}

int pool_run(pool *p, int ntasks, pool_task_fn fn, void *arg) {
    if (!p || !fn || ntasks < 1) return -1;
    run_wait r;
    memset(&r, 0, sizeof r);
    r.fn = fn;
    r.arg = arg;
    if (pthread_mutex_init(&r.mu, NULL)) return -1;
    if (pthread_cond_init(&r.cv, NULL)) {
        pthread_mutex_destroy(&r.mu);
        return -1;
    }
    int rc = pool_submit(p, &r.job, ntasks, run_task, run_done, &r);
    if (rc == 0) {
        pthread_mutex_lock(&r.mu);
        while (!r.done) pthread_cond_wait(&r.cv, &r.mu); /* no deadline: the CLI's own wait */
        pthread_mutex_unlock(&r.mu);
        /* Tasks dropped means pool_free cancelled the job: not every task ran. */
        if (r.job.skipped > 0) rc = -1;
    }
    pthread_cond_destroy(&r.cv);
    pthread_mutex_destroy(&r.mu);
    return rc;
}
