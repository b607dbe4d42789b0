/* clock.h - the one clock the server and the CLI read: monotonic seconds for every duration and
 * deadline, thread CPU time for the stats, and condition variables that wait on the monotonic
 * clock (a wall-clock step must not shorten or stretch a wait).
 *
 * Plain functions, no state: thread-safe. */
#ifndef COHRAY_CLOCK_H
#define COHRAY_CLOCK_H

#include <pthread.h>
#include <time.h>

/* CLOCK_MONOTONIC in seconds / nanoseconds. */
double clk_now(void);
long long clk_now_ns(void);
/* The calling thread's CPU time in milliseconds. */
double clk_thread_cpu_ms(void);

/* The absolute CLOCK_MONOTONIC time `after_s` seconds from now, for pthread_cond_timedwait on a
 * condition variable made by clk_cond_init. after_s is clamped to [0, 1e9]. */
struct timespec clk_deadline(double after_s);

/* pthread_cond_init with the monotonic clock. Returns 0 or the pthread error code. */
int clk_cond_init(pthread_cond_t *cv);

#endif
