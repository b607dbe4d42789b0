/* latch.h - the concurrency tests' helpers: sleeping, a monotonic clock, and a latch (a
 * counter other threads can wait on, with a 10 s bound so a bug fails instead of hanging).
 * Header-only. */
#ifndef COHRAY_TEST_LATCH_H
#define COHRAY_TEST_LATCH_H

#include <pthread.h>
#include <time.h>

static inline void sleep_us(long us) {
    struct timespec ts = {us / 1000000, (us % 1000000) * 1000};
    while (nanosleep(&ts, &ts) != 0) {
    }
}
static inline void sleep_ms(long ms) {
    sleep_us(ms * 1000);
}

static inline double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

typedef struct latch {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int n;
} latch;

static inline void latch_init(latch *l) {
    pthread_mutex_init(&l->mu, NULL);
    pthread_cond_init(&l->cv, NULL);
    l->n = 0;
}
static inline void latch_destroy(latch *l) {
    pthread_cond_destroy(&l->cv);
    pthread_mutex_destroy(&l->mu);
}
static inline void latch_add(latch *l) {
    pthread_mutex_lock(&l->mu);
    l->n++;
    pthread_cond_broadcast(&l->cv);
    pthread_mutex_unlock(&l->mu);
}
static inline int latch_get(latch *l) {
    pthread_mutex_lock(&l->mu);
    int n = l->n;
    pthread_mutex_unlock(&l->mu);
    return n;
}
/* Waits until the count reaches n or 10 s pass; returns 1 when reached. */
static inline int latch_wait(latch *l, int n) {
    struct timespec dl;
    clock_gettime(CLOCK_REALTIME, &dl);
    dl.tv_sec += 10;
    pthread_mutex_lock(&l->mu);
    int rc = 0;
    while (l->n < n && rc == 0) rc = pthread_cond_timedwait(&l->cv, &l->mu, &dl);
    int ok = l->n >= n;
    pthread_mutex_unlock(&l->mu);
    return ok;
}

#endif
