/* test_integrate.c - exact segment integration and compositing (core/integrate.h).
 *
 * integ_add/integ_end against a numerical quadrature of the emission-absorption equations
 * (dI = T c w ds, dT = -T w ds: DESIGN.md "Materials", a segment of length d in (c, w) adds
 * c (1 - e^{-w d}) T and multiplies T by e^{-w d}) on random piecewise-constant sequences;
 * merging (m, m, m is one segment; m, gap, m is m of the summed length); zero extinction adds
 * nothing; early termination (stops no earlier than the threshold, and what is left out is
 * bounded by the transmittance at the stop); the background per DESIGN.md "Pixels"; the inline
 * exponentials (integ_exp, integ_expm1) against libm's. */
#include "../core/integrate.h"
#include "check.h"

#include <stdint.h>
#include <string.h>

#define RNG_SEED 0x452821E638D01377ull
#include "rng.h"

static mat_set MS;
#define NM 6

static void setup(void) {
    mat m[NM] = {
        {0, 10, {1, 0.5f, 0.25f}, 0.7},  {10, 20, {0.2f, 0.9f, 0.1f}, 2.5},
        {20, 30, {0, 0, 0}, 1.0}, /* black absorber */
        {30, 40, {1, 1, 1}, 0},   /* zero extinction: invisible */
        {40, 50, {0.3f, 0.3f, 1}, 0.01}, {50, 60, {0.8f, 0.1f, 0.6f}, 40},
    };
    char err[256];
    CHECK(mat_set_init(&MS, m, NM, err) == 0, "materials: %s", err);
}

typedef struct seg {
    int m;
    double len;
} seg;

/* RK4 on y = (R, G, B, T): dy/ds = (T c w, -T w) with h chosen so that w h <= 1e-3.
 *
 * Tolerance 1e-9: RK4's local error is (w h)^5 / 120 <= 1e-17 of T per step, over at most
 * depth / (w h) = 1e3 x depth steps: ~1e-14 for the optical depths here (<= 40); rounding adds
 * ~1e-16 per step, ~1e-12 over the ~1e4-1e5 steps. 1e-9 is three orders above both, while a
 * wrong formula (e.g. c w d instead of c (1 - e^{-w d}), or a missed T factor) is off by O(0.1). */
static void quadrature(const seg *sg, int n, double rgb[3], double *T) {
    double y[4] = {0, 0, 0, 1};
    for (int i = 0; i < n; i++) {
        if (sg[i].m < 0) continue;
        const mat *m = &MS.m[sg[i].m];
        double w = m->extinction, c[3] = {m->color[0], m->color[1], m->color[2]};
        if (w == 0 || sg[i].len == 0) continue;
        int steps = (int)ceil(w * sg[i].len / 1e-3);
        double h = sg[i].len / steps;
        for (int k = 0; k < steps; k++) {
            double k1 = -w * y[3], k2 = -w * (y[3] + 0.5 * h * k1), k3 = -w * (y[3] + 0.5 * h * k2),
                   k4 = -w * (y[3] + h * k3);
            /* dI/ds = -c dT/ds: the same stages, scaled. */
            for (int a = 0; a < 3; a++) y[a] -= c[a] * h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
            y[3] += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
        }
    }
    for (int a = 0; a < 3; a++) rgb[a] = y[a];
    *T = y[3];
}

static const float BLACK[4] = {0, 0, 0, 1};

static void test_quadrature(void) {
    int bad = 0, badf = 0;
    double worst = 0;
    for (int it = 0; it < 300; it++) {
        seg sg[40];
        int n = irange(1, 40);
        for (int i = 0; i < n; i++) {
            sg[i].m = irange(-1, NM - 1);
            sg[i].len = irange(0, 9) ? urange(0, 1.5) : 0;
            if (sg[i].m == 5) sg[i].len *= 0.02; /* keep the dense one from ending every ray */
            /* Runs of one material, to exercise merging. */
            if (i && irange(0, 2) == 0) sg[i].m = sg[i - 1].m;
        }
        integ I;
        integ_begin(&I, &MS, 0); /* no early termination */
        for (int i = 0; i < n; i++) CHECK(integ_add(&I, sg[i].m, sg[i].len) == 0, "no stop");
        float out[4];
        integ_end(&I, BLACK, out);
        double rgb[3], T;
        quadrature(sg, n, rgb, &T);
        double err = fabs(I.T - T);
        for (int a = 0; a < 3; a++) err = fmax(err, fabs(I.rgb[a] - rgb[a]));
        worst = fmax(worst, err);
        if (err > 1e-9) bad++;
        /* The float pixel: the same values rounded to float (half an ulp of values <= 1:
         * 6e-8), alpha 1 over the opaque default background. */
        for (int a = 0; a < 3; a++)
            if (fabs(out[a] - rgb[a]) > 1.2e-7) badf++;
        if (out[3] != 1) badf++;
        /* Optical depth is the sum of w d. */
        double depth = 0;
        for (int i = 0; i < n; i++)
            if (sg[i].m >= 0) depth += MS.m[sg[i].m].extinction * sg[i].len;
        if (fabs(I.depth - depth) > 1e-12 * (1 + depth) || fabs(I.T - exp(-depth)) > 1e-13) bad++;
    }
    CHECK(bad == 0, "%d sequences differ from the quadrature by > 1e-9 (worst %g)", bad, worst);
    CHECK(badf == 0, "%d float pixels off", badf);
    printf("  quadrature: worst difference %.3g\n", worst);
}

/* Merging is exact by construction (the lengths add before the exponential), so the results must
 * be bit-identical to one segment of the summed length (summed in the same order), and one
 * exponential is taken. */
static void test_merging(void) {
    for (int it = 0; it < 200; it++) {
        int m = irange(0, NM - 1);
        double a = urange(0, 1), b = urange(0, 1), c = urange(0, 1);
        integ I, J, K;
        integ_begin(&I, &MS, 0);
        integ_begin(&J, &MS, 0);
        integ_begin(&K, &MS, 0);
        integ_add(&I, m, a);
        integ_add(&I, m, b);
        integ_add(&I, m, c);
        integ_add(&J, m, (a + b) + c);
        /* m, gap, m: the gap changes nothing, not even the merging. */
        integ_add(&K, m, a);
        integ_add(&K, -1, 5);
        integ_add(&K, -1, 0);
        integ_add(&K, m, b);
        integ_add(&K, m, c);
        float o1[4], o2[4], o3[4];
        integ_end(&I, BLACK, o1);
        integ_end(&J, BLACK, o2);
        integ_end(&K, BLACK, o3);
        CHECK(I.T == J.T && memcmp(I.rgb, J.rgb, sizeof I.rgb) == 0 && I.depth == J.depth,
              "m, m, m vs one segment: T %.17g vs %.17g", I.T, J.T);
        CHECK(K.T == J.T && memcmp(K.rgb, J.rgb, sizeof K.rgb) == 0, "m, gap, m vs one segment");
        CHECK(memcmp(o1, o2, sizeof o1) == 0 && memcmp(o3, o2, sizeof o3) == 0, "pixels equal");
        /* segments counts flushes of a pending segment of positive length (zero extinction
         * included: an exponential of 0). */
        unsigned want = (a + b) + c > 0 ? 1 : 0;
        CHECK(I.segments == want && K.segments == want,
              "one exponential for a run: %u, %u (want %u)", I.segments, K.segments, want);
    }
    /* Alternating materials take one exponential per change. */
    integ I;
    integ_begin(&I, &MS, 0);
    integ_add(&I, 0, 0.5);
    integ_add(&I, 0, 0.5);
    integ_add(&I, 1, 0.1);
    integ_add(&I, -1, 0.1);
    integ_add(&I, 1, 0.1);
    integ_add(&I, 0, 0.2);
    float o[4];
    integ_end(&I, BLACK, o);
    CHECK(I.segments == 3, "0 0 1 gap 1 0: %u exponentials, want 3", I.segments);
    /* A zero-length segment between two of one material splits nothing visible. */
    integ J;
    integ_begin(&J, &MS, 0);
    integ_add(&J, 0, 1);
    integ_add(&J, 1, 0);
    integ_add(&J, 0, 1);
    integ_end(&J, BLACK, o);
    integ K;
    integ_begin(&K, &MS, 0);
    integ_add(&K, 0, 2);
    integ_end(&K, BLACK, o);
    CHECK(fabs(J.T - K.T) < 1e-15 && fabs(J.rgb[0] - K.rgb[0]) < 1e-15,
          "zero-length other material: T %.17g vs %.17g", J.T, K.T);
}

/* Zero extinction: T stays 1 and nothing is added, whatever the colour and length; inside a
 * sequence it changes nothing (within rounding of the split product, 1e-15). */
static void test_zero_extinction(void) {
    integ I;
    integ_begin(&I, &MS, 1.0 / 512);
    for (int i = 0; i < 10; i++) CHECK(integ_add(&I, 3, 1e6) == 0, "w = 0 never stops a ray");
    float o[4];
    integ_end(&I, BLACK, o);
    CHECK(I.T == 1 && I.rgb[0] == 0 && I.rgb[1] == 0 && I.rgb[2] == 0 && I.depth == 0,
          "w = 0: T %g rgb %g %g %g", I.T, I.rgb[0], I.rgb[1], I.rgb[2]);
    CHECK(o[0] == 0 && o[1] == 0 && o[2] == 0 && o[3] == 1, "w = 0 pixel over black");
    for (int it = 0; it < 100; it++) {
        integ A, B;
        integ_begin(&A, &MS, 0);
        integ_begin(&B, &MS, 0);
        for (int i = 0; i < 10; i++) {
            int m = irange(0, NM - 1);
            if (m == 3) m = 0;
            double len = urange(0, 0.5);
            integ_add(&A, m, len);
            integ_add(&B, m, len);
            if (irange(0, 1)) integ_add(&B, 3, urange(0, 10)); /* invisible, interleaved */
        }
        integ_end(&A, BLACK, o);
        integ_end(&B, BLACK, o);
        CHECK(fabs(A.T - B.T) < 1e-15 && fabs(A.rgb[0] - B.rgb[0]) < 1e-15 &&
                  fabs(A.rgb[1] - B.rgb[1]) < 1e-15 && fabs(A.rgb[2] - B.rgb[2]) < 1e-15,
              "w = 0 interleaved changes the result");
    }
}

/* Early termination at tau: the ray stops at the first integ_add after which the optical depth
 * (flushed plus pending) reaches ln(1/tau), never earlier; at the stop T <= tau; the part the
 * stopped ray leaves out changes the pixel by at most T at the stop (colours <= 1): compared with
 * the full integration of the same sequence, each channel is lower by 0 .. T_stop, and with a
 * background the difference is within +-T_stop. Ties with the threshold are avoided (random
 * lengths); the "no earlier" comparison allows 1e-12 of rounding in the depth sum. */
static void test_early_termination(void) {
    int stopped = 0;
    const float bg[4] = {0.2f, 0.7f, 1.0f, 1.0f};
    for (int it = 0; it < 2000; it++) {
        double tau = irange(0, 1) ? 1.0 / 512 : urange(1e-4, 0.5);
        seg sg[60];
        int n = irange(1, 60);
        for (int i = 0; i < n; i++) sg[i] = (seg){irange(-1, NM - 1), urange(0, 0.6)};
        integ S, F;
        integ_begin(&S, &MS, tau);
        integ_begin(&F, &MS, 0);
        double depth = 0, stop = -log(tau);
        int at = -1;
        for (int i = 0; i < n; i++) {
            double before = depth;
            if (sg[i].m >= 0) depth += MS.m[sg[i].m].extinction * sg[i].len;
            integ_add(&F, sg[i].m, sg[i].len);
            if (at < 0) {
                int st = integ_add(&S, sg[i].m, sg[i].len);
                if (st) {
                    at = i;
                    CHECK(depth >= stop - 1e-12 * (1 + stop),
                          "stopped at depth %.17g before the threshold %.17g", depth, stop);
                    CHECK(S.T <= tau * (1 + 1e-12), "T %.17g at the stop > tau %.17g", S.T, tau);
                    CHECK(S.m == -1 && S.len == 0, "the stop flushes the pending segment");
                } else {
                    CHECK(depth < stop + 1e-12 * (1 + stop),
                          "did not stop at depth %.17g past the threshold %.17g", depth, stop);
                }
            }
            (void)before;
        }
        float os[4], of[4], os_bg[4], of_bg[4];
        integ Sb = S, Fb = F;
        integ_end(&S, BLACK, os);
        integ_end(&F, BLACK, of);
        integ_end(&Sb, bg, os_bg);
        integ_end(&Fb, bg, of_bg);
        if (at < 0) {
            CHECK(memcmp(os, of, sizeof os) == 0, "no stop: identical to the full run");
            continue;
        }
        stopped++;
        double Ts = S.T;
        for (int a = 0; a < 3; a++) {
            double d = F.rgb[a] - S.rgb[a];
            CHECK(d >= -1e-12 && d <= Ts * (1 + 1e-9) + 1e-12,
                  "channel %d: left out %.3g, T at stop %.3g", a, d, Ts);
            double db = (double)of_bg[a] - os_bg[a];
            CHECK(fabs(db) <= Ts + 2.4e-7, "channel %d with background: %.3g vs T %.3g", a, db, Ts);
        }
        /* The 8-bit promise of the default: within half a step of exact. */
        if (tau == 1.0 / 512)
            for (int a = 0; a < 3; a++)
                CHECK(fabs(of_bg[a] - os_bg[a]) * 255 <= 0.5 + 1e-4, "8-bit half step");
    }
    CHECK(stopped > 300, "enough rays stopped early: %d", stopped);
    /* One long dense segment: stops at once. T is kept as the product of (1 - a) factors, so it
     * is exact to an absolute 1e-16 (e^{-400} itself comes out as 0), while the optical depth,
     * which the stop test reads, is exact. */
    integ I;
    integ_begin(&I, &MS, 1.0 / 512);
    CHECK(integ_add(&I, 5, 10) == 1, "dense segment stops the ray");
    CHECK(I.T >= 0 && I.T <= 1.2e-16 && I.depth == 400, "T %g depth %g after the stop", I.T,
          I.depth);
    /* min_transmittance 0: never stops, even at depth 1e4. */
    integ_begin(&I, &MS, 0);
    CHECK(integ_add(&I, 5, 250) == 0 && I.stop == INFINITY, "tau = 0 never stops");
}

/* DESIGN.md "Pixels": rgb = accumulated colour + T x background rgb; alpha = 1 - T (1 - bg
 * alpha). Exact formulas evaluated in double then rounded to float: tolerance one float rounding
 * (6e-8 for values <= 1, doubled for the sum). */
static void test_background(void) {
    float o[4];
    integ I;
    /* Nothing hit: the background itself. */
    const float bgs[3][4] = {{0, 0, 0, 1}, {0.25f, 0.5f, 0.75f, 0.5f}, {1, 1, 1, 0}};
    for (int b = 0; b < 3; b++) {
        integ_begin(&I, &MS, 0);
        integ_end(&I, bgs[b], o);
        CHECK(o[0] == bgs[b][0] && o[1] == bgs[b][1] && o[2] == bgs[b][2] && o[3] == bgs[b][3],
              "empty ray over background %d: %g %g %g %g", b, o[0], o[1], o[2], o[3]);
    }
    /* One segment over each background. */
    for (int b = 0; b < 3; b++) {
        const mat *m = &MS.m[0];
        double d = 0.8, a = 1 - exp(-m->extinction * d), T = 1 - a;
        integ_begin(&I, &MS, 0);
        integ_add(&I, 0, d);
        integ_end(&I, bgs[b], o);
        for (int c = 0; c < 3; c++)
            CHECK_NEAR(o[c], m->color[c] * a + T * bgs[b][c], 1.2e-7, "one segment rgb");
        CHECK_NEAR(o[3], 1 - T * (1 - bgs[b][3]), 1.2e-7, "one segment alpha");
    }
    /* Default background opaque black: alpha 1 whatever the ray. */
    integ_begin(&I, &MS, 0);
    integ_add(&I, 4, 0.1);
    integ_end(&I, BLACK, o);
    CHECK(o[3] == 1, "opaque background: alpha %g", o[3]);
    /* Transparent background: alpha is the ray's opacity, and the colour is the accumulated
     * (opacity-weighted) colour, as DESIGN.md "Pixels" defines it. */
    const float clear[4] = {0, 0, 0, 0};
    integ_begin(&I, &MS, 0);
    integ_add(&I, 0, 0.8);
    integ_add(&I, 1, 0.3);
    integ_end(&I, clear, o);
    CHECK_NEAR(o[3], 1 - I.T, 1.2e-7, "transparent background alpha");
    CHECK_NEAR(o[0], I.rgb[0], 1.2e-7, "transparent background rgb");
    /* Two segments by hand: front one first (front to back). */
    const mat *m0 = &MS.m[0], *m1 = &MS.m[1];
    double a0 = 1 - exp(-m0->extinction * 0.8), a1 = 1 - exp(-m1->extinction * 0.3);
    for (int c = 0; c < 3; c++)
        CHECK_NEAR(I.rgb[c], m0->color[c] * a0 + (1 - a0) * m1->color[c] * a1, 1e-15,
                   "front to back");
    /* A black absorber in front hides what is behind and darkens the background. */
    integ_begin(&I, &MS, 0);
    integ_add(&I, 2, 1.5);
    integ_add(&I, 1, 0.3);
    integ_end(&I, bgs[2], o);
    double T2 = exp(-1.5);
    CHECK_NEAR(o[1], T2 * m1->color[1] * a1 + T2 * (1 - a1) * 1, 1.2e-7, "absorber in front");
}

/* integ_exp and integ_expm1 against libm over every scale of exponent the integration meets
 * (thin segments near 0, parts of optical depth up to a few, opaque rays to the underflow) and
 * their edges. 4 units in the last place: each is a few roundings of a series whose remainder is
 * below one; libm's own are within one. The worst a 2,000,000-point scan found: 1.4 (exp) and
 * 3.4 (expm1, next to the switch to the reduced argument at |y| = ln 2 / 2). */
static void test_exponentials(void) {
    const double ulp = 0x1p-52;
    double worst = 0, worst_m = 0, at = 0, at_m = 0;
    for (int i = 0; i < 2000000; i++) {
        int scale = i % 5;
        double y = scale == 0   ? -urand() * 0.5
                   : scale == 1 ? -urand() * 20
                   : scale == 2 ? -urand() * 708
                   : scale == 3 ? -pow(10, -urand() * 16)
                                : -0.34657359027997264 * urange(0.999, 1.001);
        double e = fabs(integ_exp(y) - exp(y)) / exp(y);
        double em = fabs(integ_expm1(y) - expm1(y)) / fabs(expm1(y));
        if (e > worst) worst = e, at = y;
        if (em > worst_m) worst_m = em, at_m = y;
    }
    CHECK(worst <= 4 * ulp, "integ_exp off by %.2f ulp at %.17g", worst / ulp, at);
    CHECK(worst_m <= 4 * ulp, "integ_expm1 off by %.2f ulp at %.17g", worst_m / ulp, at_m);
    CHECK(integ_exp(0) == 1 && integ_expm1(0) == 0, "e^0: %g, %g", integ_exp(0), integ_expm1(0));
    CHECK(integ_exp(-INFINITY) == 0 && integ_expm1(-INFINITY) == -1, "-inf: %g, %g",
          integ_exp(-INFINITY), integ_expm1(-INFINITY));
    CHECK(isnan(integ_exp(NAN)) && isnan(integ_expm1(NAN)), "NaN stays NaN");
    CHECK(integ_exp(-800) == 0 && integ_exp(-708) > 0, "underflow: %g, %g", integ_exp(-800),
          integ_exp(-708));
    CHECK_NEAR(integ_exp(1) / exp(1), 1, 4 * ulp, "a positive exponent");
    CHECK(integ_exp(709) == exp(709), "beyond the range: libm's");
}

int main(void) {
    setup();
    test_quadrature();
    test_merging();
    test_zero_extinction();
    test_early_termination();
    test_background();
    test_exponentials();
    return CHECK_DONE();
}
