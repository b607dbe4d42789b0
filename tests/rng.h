/* rng.h - the tests' reproducible random numbers (xorshift64): define RNG_SEED, then include.
 * Header-only, one generator per test program. */
#ifndef COHRAY_TEST_RNG_H
#define COHRAY_TEST_RNG_H

#include <stdint.h>

#ifndef RNG_SEED
#error "define RNG_SEED before including rng.h"
#endif

static uint64_t rng_s = RNG_SEED;

static inline uint64_t rng_u64(void) {
    rng_s ^= rng_s << 13;
    rng_s ^= rng_s >> 7;
    rng_s ^= rng_s << 17;
    return rng_s;
}
/* Uniform in [0, 1). */
static inline double urand(void) {
    return (double)(rng_u64() >> 11) * 0x1p-53;
}
static inline double urange(double a, double b) {
    return a + (b - a) * urand();
}
/* Uniform whole number in [a, b]. */
static inline int irange(int a, int b) {
    return a + (int)(rng_u64() % (uint64_t)(b - a + 1));
}

#endif
