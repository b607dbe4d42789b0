/* integrate.h - exact integration of homogeneous segments and front-to-back compositing.
 *
 * A segment of length d in material m (colour c, extinction w) adds c * (1 - e^{-w d}) times the
 * transmittance so far and multiplies the transmittance by e^{-w d} (DESIGN.md "Materials";
 * the paper's I = E/w (1 - T) with E = c w). Consecutive segments in one material are merged
 * before the exponential is taken (exact: the exponentials multiply), so a ray pays one exp per
 * change of material, not one per cell or step. Early termination: once the optical depth
 * passes ln(1/min_transmittance) the rest of the ray cannot change the pixel by more than that
 * transmittance, and the ray stops.
 *
 * Header-only (static inline): it sits in every algorithm's inner loop. State is per ray. */
#ifndef COHRAY_INTEGRATE_H
#define COHRAY_INTEGRATE_H

#include <math.h>

#include "materials.h"

/* e^y - 1 and e^y for the exponents of the inner loops (y <= 0: transmittances), inline: a
 * call to libm's exp through its errno wrapper cost about 60 instructions, and the shaded
 * pieces take several per part. y = k ln 2 + r with |r| <= ln 2 / 2 (ln 2 in two parts, Cody
 * and Waite, so k ln2_hi is exact), e^r - 1 by its Taylor series to degree 12 (the remainder is
 * below 2e-16 of e^r), times 2^k. Within a few units in the last place of libm's (checked by
 * tests/test_integrate.c over the range). Below y = -708 (2^k would be subnormal) e^y is taken
 * as 0, an error under 1e-307; NaN stays NaN, -inf gives 0 (and -1). Positive y beyond the
 * range goes to libm. */
static inline double integ_expm1_red(double r) {
    /* Estrin's scheme: the pairs, then the pairs of pairs, with r^2, r^4, r^8 beside them, a
     * chain of 5 multiply-adds on the critical path instead of Horner's 11 (the exponentials
     * of a shaded part's nodes and of every segment sit on the ray's dependent path). */
    double r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
    double a0 = 0.5 + r * (1.0 / 6), a1 = 1.0 / 24 + r * (1.0 / 120);
    double a2 = 1.0 / 720 + r * (1.0 / 5040), a3 = 1.0 / 40320 + r * (1.0 / 362880);
    double a4 = 1.0 / 3628800 + r * (1.0 / 39916800), a5 = 1.0 / 479001600;
    double b0 = a0 + r2 * a1, b1 = a2 + r2 * a3, b2 = a4 + r2 * a5;
    double p = (b0 + r4 * b1) + r8 * b2;
    return r + r2 * p;
}

/* 2^k (1 + e^r - 1) - 1 with k and r as above; only for -708 <= y <= 708. */
static inline double integ_exp_parts(double y, double *m) {
    const double shift = 0x1.8p52; /* adding it rounds to an integer (round to nearest) */
    double kd = y * 1.4426950408889634 + shift;
    kd -= shift;
    double r = y - kd * 6.93147180369123816490e-01; /* ln2_hi: k ln2_hi is exact */
    r -= kd * 1.90821492927058770002e-10;           /* ln2_lo */
    union {
        double d;
        unsigned long long u;
    } sc = {.u = (unsigned long long)((long long)kd + 1023) << 52};
    *m = integ_expm1_red(r);
    return sc.d;
}

static inline double integ_exp(double y) {
    if (!(y >= -708.0)) return y != y ? y : 0.0;
    if (y > 708.0) return exp(y);
    double m, s = integ_exp_parts(y, &m);
    return s + s * m;
}

static inline double integ_expm1(double y) {
    if (y > -0.34657359027997264 && y < 0.34657359027997264) return integ_expm1_red(y);
    if (!(y >= -708.0)) return y != y ? y : -1.0;
    if (y > 708.0) return expm1(y);
    double m, s = integ_exp_parts(y, &m);
    return (s - 1) + s * m;
}

typedef struct integ {
    double T;          /* transmittance so far (of flushed segments) */
    double rgb[3];     /* accumulated colour */
    double depth;      /* optical depth so far, -ln T */
    double stop;       /* optical depth at which the ray stops (INFINITY: never) */
    int m;             /* material of the pending segment, -1 for none */
    unsigned segments; /* exponentials taken */
    double len;        /* its length */
    const mat_set *ms;
} integ;

/* The optical depth at which a ray stops for a given min_transmittance (0: never). */
static inline double integ_stop_depth(double min_transmittance) {
    return min_transmittance > 0 ? -log(min_transmittance) : INFINITY;
}

/* Starts a ray that stops at optical depth `stop` (integ_stop_depth, computed once per frame). */
static inline void integ_begin_depth(integ *I, const mat_set *ms, double stop) {
    I->T = 1;
    I->rgb[0] = I->rgb[1] = I->rgb[2] = 0;
    I->depth = 0;
    I->stop = stop;
    I->m = -1;
    I->len = 0;
    I->segments = 0;
    I->ms = ms;
}

static inline void integ_begin(integ *I, const mat_set *ms, double min_transmittance) {
    integ_begin_depth(I, ms, integ_stop_depth(min_transmittance));
}

/* Integrates the pending segment. */
static inline void integ_flush(integ *I) {
    if (I->m >= 0 && I->len > 0) {
        const mat *m = &I->ms->m[I->m];
        double od = m->extinction * I->len;
        double a = -integ_expm1(-od); /* 1 - e^{-od}, accurate for thin segments */
        double k = I->T * a;
        I->rgb[0] += k * m->color[0];
        I->rgb[1] += k * m->color[1];
        I->rgb[2] += k * m->color[2];
        I->T *= 1 - a;
        I->depth += od;
        I->segments++;
    }
    I->m = -1;
    I->len = 0;
}

/* Adds a segment of length len in material m (-1: transparent). Returns 1 when the ray may stop
 * (early termination), 0 otherwise. A transparent segment changes nothing, not even the merging:
 * m, gap, m integrates exactly as one segment of m of the summed length. */
__attribute__((always_inline)) static inline int integ_add(integ *I, int m, double len) {
    if (m < 0) return 0;
    if (m != I->m) {
        integ_flush(I);
        I->m = m;
    }
    I->len += len;
    if (I->depth + I->ms->m[m].extinction * I->len >= I->stop) {
        integ_flush(I);
        return 1;
    }
    return 0;
}

/* Adds a part of optical depth tau whose emitted light, for a transmittance of 1 in front of
 * it, is e (RGB): a piece whose colour or extinction varies, integrated by the caller. The
 * pending material segment goes first. Returns 1 when the ray may stop. */
static inline int integ_part(integ *I, double tau, const double e[3]) {
    integ_flush(I);
    I->rgb[0] += I->T * e[0];
    I->rgb[1] += I->T * e[1];
    I->rgb[2] += I->T * e[2];
    I->T *= integ_exp(-tau);
    I->depth += tau;
    I->segments++;
    return I->depth >= I->stop;
}

/* The optical depth so far, the pending segment included. */
static inline double integ_depth(const integ *I) {
    return I->m >= 0 ? I->depth + I->ms->m[I->m].extinction * I->len : I->depth;
}

/* Flushes and writes the pixel: colour plus transmittance x background (DESIGN.md "Pixels"). */
static inline void integ_end(integ *I, const float bg[4], float out[4]) {
    integ_flush(I);
    out[0] = (float)(I->rgb[0] + I->T * bg[0]);
    out[1] = (float)(I->rgb[1] + I->T * bg[1]);
    out[2] = (float)(I->rgb[2] + I->T * bg[2]);
    out[3] = (float)(1 - I->T * (1 - bg[3]));
}

#endif
