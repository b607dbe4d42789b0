/* pool.h - the worker pool that renders tiles: N pthreads, jobs of numbered tasks, fair.
 *
 * A job is `ntasks` calls of fn(arg, task, worker) (task 0..ntasks-1, worker 0..threads-1 so
 * the caller can keep per-worker scratch). Tasks of concurrent jobs share the workers by time,
 * not by count (start-time fair queuing): each job has a virtual clock, the nanoseconds its tasks
 * have run, which starts at the smallest clock of the jobs waiting when it is submitted; a free
 * worker takes the next task of the job whose clock is smallest (the oldest among equals). So a
 * small request never waits behind all the tiles of a large one, and a job of slow tiles gets
 * the time of a job of fast ones, not more. Jobs submitted with POOL_HEAVY (tasks that may run
 * long: volume loads, tiles over their cost budget) hold at most threads - 1 workers at once
 * (all of them on a one-thread pool), so one worker always serves the others. When the last task
 * of a job has finished (or been skipped by pool_cancel), `done(arg)` runs once, on the worker
 * that finished it (or on the thread of pool_cancel / pool_free, see there); once done has been
 * called the pool no longer touches the job, so done may free it. fn and done run with no pool
 * lock held: they may call pool_submit, pool_cancel and pool_jobs, but not pool_run or
 * pool_free (those would wait for the very worker that runs them).
 *
 * The pool_job struct is caller-owned storage (it must live until done has run); the pool only
 * links it in. All functions are thread-safe. The pool itself is owned by its creator:
 * pool_new() / pool_free(). Workers run with all signals blocked. */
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
    int next;     /* next task to hand out */
    int running;  /* tasks being run now */
    int finished; /* tasks run to completion */
    int skipped;  /* tasks dropped by pool_cancel */
    int cancelled;
    int completed;         /* done has been (or is being) called; guards against a second call */
    unsigned flags;        /* POOL_HEAVY */
    long long vclock_ns;   /* virtual clock: the time its tasks have run, from its start value */
    struct pool_job *link; /* run list */
    struct pool *pool;
} pool_job;

typedef struct pool pool;

/* threads <= 0: one per online core. max_jobs: most jobs queued or running at once (0 = no
 * limit); pool_submit refuses more. Returns NULL with err on failure. */
pool *pool_new(int threads, int max_jobs, char err[256]);
/* Stops the workers after the tasks being run finish (their jobs' done runs on the worker as
 * usual if that was the last task); jobs still queued are cancelled and their done callbacks
 * run from pool_free's thread. Submits during pool_free are refused. NULL safe. */
void pool_free(pool *p);
int pool_threads(const pool *p);

/* Queues a job. Returns 0, or -1 when the pool already holds max_jobs jobs (the caller answers
 * "busy") or ntasks < 1. done may be NULL. */
int pool_submit(pool *p, pool_job *job, int ntasks, pool_task_fn fn, pool_done_fn done, void *arg);
/* The same with flags: POOL_HEAVY for tasks that may run long (see above). */
#define POOL_HEAVY 1u
int pool_submit_flags(pool *p, pool_job *job, int ntasks, pool_task_fn fn, pool_done_fn done,
                      void *arg, unsigned flags);

/* Drops the job's tasks not yet started (counted in skipped, so finished + skipped == ntasks
 * at done); done still runs once the running ones end, on the worker that ends the last one.
 * If none is running, done runs right here, on the cancelling thread, before pool_cancel
 * returns: do not hold a lock that done takes. Safe from any thread, also from inside fn of the
 * same job, and more than once. Calling it once the job is complete (even after done) does
 * nothing, provided the job's storage is still alive and not resubmitted. */
void pool_cancel(pool_job *job);

/* Runs a job and waits for it: submit + block until done. Returns 0, or -1 if refused (or if
 * pool_free dropped some of its tasks meanwhile). The blocking convenience the CLI and the
 * benchmarks use; not from inside a task. */
int pool_run(pool *p, int ntasks, pool_task_fn fn, void *arg);

/* Jobs queued or running now (for stats and the server's queue limit). */
int pool_jobs(pool *p);

#endif
