/* pool.h - the worker pool that renders tiles: N pthreads, jobs of numbered tasks, fair.
 *
 * A job is `ntasks` calls of fn(arg, task, worker) (task 0..ntasks-1, worker 0..threads-1 so
 * the caller can keep per-worker scratch). Tasks of concurrent jobs interleave round-robin: a
 * worker takes one task from the job at the head of the run list and moves that job to the
 * tail, so a small request never waits behind all the tiles of a large one. When the last task
 * of a job has finished (or been skipped by pool_cancel), `done(arg)` runs once, on the worker
 * that finished it; after done returns the pool no longer touches the job.
 *
 * The pool_job struct is caller-owned storage (it must live until done has run); the pool only
 * links it in. All functions are thread-safe. The pool itself is owned by its creator:
 * pool_new() / pool_free(). */
#ifndef COHRAY_POOL_H
#define COHRAY_POOL_H

#include <pthread.h>
#include <stdint.h>

typedef void (*pool_task_fn)(void *arg, int task, int worker);
typedef void (*pool_done_fn)(void *arg);

typedef struct pool_job {
    /* set by pool_submit; private to the pool */
    pool_task_fn fn;
    pool_done_fn done;
    void *arg;
    int ntasks;
    int next;      /* next task to hand out */
    int running;   /* tasks being run now */
    int finished;  /* tasks run to completion */
    int skipped;   /* tasks dropped by pool_cancel */
    int cancelled;
    struct pool_job *link; /* run list */
    struct pool *pool;
} pool_job;

typedef struct pool pool;

/* threads <= 0: one per online core. max_jobs: most jobs queued or running at once (0 = no
 * limit); pool_submit refuses more. Returns NULL with err on failure. */
pool *pool_new(int threads, int max_jobs, char err[256]);
/* Stops the workers after the tasks being run finish; queued jobs are cancelled (their done
 * callbacks run, from pool_free's thread). NULL safe. */
void pool_free(pool *p);
int pool_threads(const pool *p);

/* Queues a job. Returns 0, or -1 when the pool already holds max_jobs jobs (the caller answers
 * "busy") or ntasks < 1. done may be NULL. */
int pool_submit(pool *p, pool_job *job, int ntasks, pool_task_fn fn, pool_done_fn done,
                void *arg);

/* Drops the job's tasks not yet started; done still runs once the running ones end. Safe to
 * call from any thread, also from inside fn, and more than once; not after done has run. */
void pool_cancel(pool_job *job);

/* Runs a job and waits for it: submit + block until done. Returns 0, or -1 if refused. The
 * blocking convenience the CLI and the benchmarks use. */
int pool_run(pool *p, int ntasks, pool_task_fn fn, void *arg);

/* Jobs queued or running now (for stats and the server's queue limit). */
int pool_jobs(pool *p);

#endif
