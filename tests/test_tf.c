/* test_tf.c - transfer functions (core/tf.h): tf_build's slots, tf_eval, tf_gradient_factor and
 * the error messages.
 *
 * Slots: hand-made functions whose every slot is known (gaps, including one where the colour
 * varies at opacity 0; materials; ramps between steps; the clamped ends as materials reaching to
 * +-DBL_MAX), then random functions with steps and repeated values, where each slot must be what
 * the functions do on it. tf_eval is held against a direct evaluation of the two piecewise-linear
 * functions written from their definition (segments (x_j, x_j+1], clamped beyond the ends, so a
 * value at a step takes the value from below), at every control value, one ulp either side,
 * midpoints, random values and far outside. Functions made of constant pieces must give the very
 * slots the same materials give (mat_set_init), which bit-identical images rest on. */
#include "../core/materials.h"
#include "../core/tf.h"
#include "check.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define RNG_SEED 0x5DEECE66D1234567ull
#include "rng.h"

/* ---- building descriptions ------------------------------------------------------------------ */

static tf_desc T;

/* T from "v r g b" colour points and "v a" opacity points, unit distance 1, no gradient. */
static void tf_set(int nc, const double (*c)[4], int no, const double (*o)[2]) {
    memset(&T, 0, sizeof T);
    T.ncolor = nc;
    for (int i = 0; i < nc; i++) {
        T.color_v[i] = c[i][0];
        for (int k = 0; k < 3; k++) T.color[i][k] = (float)c[i][k + 1];
    }
    T.nopacity = no;
    for (int i = 0; i < no; i++) {
        T.opacity_v[i] = o[i][0];
        T.opacity[i] = o[i][1];
    }
    T.unit_distance = 1;
}

/* ---- the direct evaluation ------------------------------------------------------------------ */

/* f(v) for the piecewise-linear f through (x[i], y[i]): y[0] up to x[0], y[n-1] beyond x[n-1],
 * and on each segment (x[j], x[j+1]] of positive length the line between its ends. A step (two
 * points at one value) is a segment of length 0, never chosen: at the step the value is the one
 * from below. */
static double ref_pl(const double *x, const double *y, int n, double v) {
    if (v <= x[0]) return y[0];
    for (int j = 0; j + 1 < n; j++)
        if (x[j] < v && v <= x[j + 1]) {
            double t = (v - x[j]) / (x[j + 1] - x[j]);
            return y[j] + (y[j + 1] - y[j]) * t;
        }
    return y[n - 1];
}

static double ref_opacity(const tf_desc *t, double v) {
    return ref_pl(t->opacity_v, t->opacity, t->nopacity, v);
}

static double ref_color(const tf_desc *t, int c, double v) {
    double y[MAT_MAX];
    for (int i = 0; i < t->ncolor; i++) y[i] = t->color[i][c];
    return ref_pl(t->color_v, y, t->ncolor, v);
}

/* tf_eval(ms, v) against the definition: opacity and extinction always, the colour where
 * anything is emitted (a gap reports black). Returns the number of mismatches. */
static int eval_mismatch(const mat_set *ms, const tf_desc *t, double v, int verbose) {
    float rgb[3];
    double a, w;
    tf_eval(ms, v, rgb, &a, &w);
    double ra = ref_opacity(t, v), rw = -log1p(-ra) / t->unit_distance;
    int bad = !(fabs(a - ra) <= 1e-12) || !(fabs(w - rw) <= 1e-9 * (1 + rw));
    if (ra > 0)
        for (int c = 0; c < 3; c++) bad |= !(fabs(rgb[c] - ref_color(t, c, v)) <= 2e-7);
    if (bad && verbose)
        fprintf(stderr,
                "  v %.17g: opacity %.17g want %.17g, extinction %.17g want %.17g, rgb "
                "%g %g %g want %g %g %g\n",
                v, a, ra, w, rw, rgb[0], rgb[1], rgb[2], ref_color(t, 0, v), ref_color(t, 1, v),
                ref_color(t, 2, v));
    return bad;
}

/* ---- hand-made functions -------------------------------------------------------------------- */

static void test_slots(void) {
    char err[256] = "";
    mat_set ms;
    /* Boundaries 10, 20, 50, 60, 70, 90; slots:
     *   (-inf, 10]  opacity 0 (clamped)             gap
     *   (10, 20]    opacity 0, red                  gap
     *   (20, 50]    0.5 after the step at 20, red   material
     *   (50, 60]    0.5 -> 0.3 (from below at 60)   ramp
     *   (60, 70]    0.1 after the step at 60, red   material
     *   (70, 90]    0.1, blue after the step at 70  material
     *   (90, inf)   0.1, blue (clamped)             material to DBL_MAX */
    static const double c1[][4] = {{50, 1, 0, 0}, {70, 1, 0, 0}, {70, 0, 0, 1}};
    static const double o1[][2] = {{10, 0},   {20, 0},   {20, 0.5}, {50, 0.5},
                                   {60, 0.3}, {60, 0.1}, {90, 0.1}};
    tf_set(3, c1, 7, o1);
    CHECK(tf_build(&ms, &T, err) == 0, "build: %s", err);
    static const double bd[] = {10, 20, 50, 60, 70, 90};
    CHECK(ms.nb == 6 && ms.from_tf == 1 && ms.unit_distance == 1, "nb %d", ms.nb);
    for (int k = 0; k < 6 && k < ms.nb; k++)
        CHECK(ms.bd[k] == bd[k] && ms.b[k] == (float)bd[k], "bd[%d] %g", k, ms.bd[k]);
    static const int want[] = {MAT_GAP, MAT_GAP, 0, MAT_RAMP, 1, 2, 3};
    for (int k = 0; k <= 6; k++)
        CHECK(ms.slot_mat[k] == want[k], "slot %d: %d, want %d", k, ms.slot_mat[k], want[k]);
    CHECK(ms.n == 4, "materials %d", ms.n);
    CHECK(ms.m[0].lo == 20 && ms.m[0].hi == 50 && ms.m[0].color[0] == 1 && ms.m[0].color[2] == 0,
          "m0 (20, 50] red");
    CHECK(ms.m[0].extinction == -log1p(-0.5), "m0 extinction %.17g", ms.m[0].extinction);
    CHECK(ms.m[1].lo == 60 && ms.m[1].hi == 70 && ms.m[1].color[0] == 1, "m1 (60, 70] red");
    CHECK(ms.m[2].lo == 70 && ms.m[2].hi == 90 && ms.m[2].color[2] == 1 && ms.m[2].color[0] == 0,
          "m2 (70, 90] blue");
    CHECK(ms.m[3].lo == 90 && ms.m[3].hi == DBL_MAX, "m3 (90, DBL_MAX]");
    CHECK(ms.m[1].extinction == -log1p(-0.1) && ms.m[3].extinction == -log1p(-0.1),
          "extinction 0.1");
    const mat_ramp *r = &ms.ramp[3];
    CHECK(r->v0 == 50 && r->v1 == 60 && r->a0 == 0.5 && r->a1 == 0.3, "ramp (50, 60]: %g %g", r->a0,
          r->a1);
    CHECK(r->c0[0] == 1 && r->c1[0] == 1 && r->c0[2] == 0, "ramp colour red");
    /* Classification of values at and around the steps. */
    CHECK(mat_of(&ms, 20) == MAT_GAP && mat_of(&ms, 20.001) == 0, "step at 20: below");
    CHECK(mat_of(&ms, 60) == MAT_RAMP && mat_of(&ms, 60.5) == 1, "step at 60");
    CHECK(mat_of(&ms, 1e300) == 3 && mat_of(&ms, -1e300) == MAT_GAP, "far ends");

    /* Non-zero opacity at the ends: materials from -DBL_MAX and to DBL_MAX; the ramp between. */
    static const double c2[][4] = {{0, 0.25, 0.5, 0.75}};
    static const double o2[][2] = {{0, 0.2}, {10, 0.4}};
    tf_set(1, c2, 2, o2);
    T.unit_distance = 4;
    CHECK(tf_build(&ms, &T, err) == 0, "build: %s", err);
    CHECK(ms.nb == 2 && ms.n == 2, "nb %d n %d", ms.nb, ms.n);
    CHECK(ms.slot_mat[0] == 0 && ms.slot_mat[1] == MAT_RAMP && ms.slot_mat[2] == 1, "slots");
    CHECK(ms.m[0].lo == -DBL_MAX && ms.m[0].hi == 0 && ms.m[1].lo == 10 && ms.m[1].hi == DBL_MAX,
          "clamped ends");
    CHECK(ms.m[0].extinction == -log1p(-0.2) / 4 && ms.m[1].extinction == -log1p(-0.4) / 4,
          "extinction per unit distance 4");
    CHECK(ms.m[0].color[1] == 0.5f && ms.ramp[1].c0[2] == 0.75f && ms.ramp[1].c1[0] == 0.25f,
          "constant colour");
    CHECK(ms.ramp[1].a0 == 0.2 && ms.ramp[1].a1 == 0.4, "ramp");
    CHECK(ms.unit_distance == 4, "unit distance");

    /* Ramps that start and end at steps. */
    static const double c3[][4] = {{0, 1, 1, 1}};
    static const double o3[][2] = {{0, 0}, {10, 0.8}, {10, 0.2}, {20, 0.6}, {20, 0}};
    tf_set(1, c3, 5, o3);
    CHECK(tf_build(&ms, &T, err) == 0, "build: %s", err);
    CHECK(ms.nb == 3 && ms.slot_mat[1] == MAT_RAMP && ms.slot_mat[2] == MAT_RAMP &&
              ms.slot_mat[0] == MAT_GAP && ms.slot_mat[3] == MAT_GAP && ms.n == 0,
          "two ramps between gaps");
    CHECK(ms.ramp[1].a0 == 0 && ms.ramp[1].a1 == 0.8, "(0, 10]: 0 -> 0.8 (from below)");
    CHECK(ms.ramp[2].a0 == 0.2 && ms.ramp[2].a1 == 0.6, "(10, 20]: 0.2 (from above) -> 0.6");

    /* A colour step inside constant opacity: two materials. A colour ramp at opacity 0: a gap. */
    static const double c4[][4] = {{0, 1, 1, 1}, {10, 1, 1, 1}, {10, 0, 0, 0}, {20, 0, 1, 0}};
    static const double o4[][2] = {{-5, 0}, {0, 0}, {0, 0.5}, {20, 0.5}};
    tf_set(4, c4, 4, o4);
    CHECK(tf_build(&ms, &T, err) == 0, "build: %s", err);
    CHECK(ms.nb == 4 && ms.slot_mat[1] == MAT_GAP && ms.slot_mat[2] == 0 &&
              ms.slot_mat[3] == MAT_RAMP && ms.slot_mat[4] == 1,
          "slots %d %d %d %d", ms.slot_mat[1], ms.slot_mat[2], ms.slot_mat[3], ms.slot_mat[4]);
    CHECK(ms.m[0].color[0] == 1 && ms.m[0].lo == 0 && ms.m[0].hi == 10, "white (0, 10]");
    CHECK(ms.ramp[3].c0[0] == 0 && ms.ramp[3].c1[1] == 1 && ms.ramp[3].a0 == 0.5,
          "colour ramp (10, 20]");
    static const double c5[][4] = {{0, 0, 0, 0}, {10, 1, 1, 1}};
    static const double o5[][2] = {{0, 0}, {10, 0}, {10, 0.5}};
    tf_set(2, c5, 3, o5);
    CHECK(tf_build(&ms, &T, err) == 0, "build: %s", err);
    CHECK(ms.slot_mat[1] == MAT_GAP, "opacity 0 while the colour ramps: a gap, not %d",
          ms.slot_mat[1]);
    CHECK(ms.ramp[1].c1[0] == 1, "the gap keeps its colours in ramp[]");

    /* One point each: the clamped constants either side of the one boundary. */
    static const double c6[][4] = {{3, 0.5, 0.5, 0.5}};
    static const double o6[][2] = {{3, 0.25}};
    tf_set(1, c6, 1, o6);
    CHECK(tf_build(&ms, &T, err) == 0, "build: %s", err);
    CHECK(ms.nb == 1 && ms.n == 2 && ms.slot_mat[0] == 0 && ms.slot_mat[1] == 1, "constant");

    /* Gradient opacity: copied, and its factor piecewise linear and clamped. */
    tf_set(1, c6, 1, o6);
    T.ngrad = 3;
    T.grad_g[0] = 1, T.grad_g[1] = 3, T.grad_g[2] = 7;
    T.grad_f[0] = 0.5, T.grad_f[1] = 1, T.grad_f[2] = 0;
    CHECK(tf_build(&ms, &T, err) == 0, "build: %s", err);
    CHECK(ms.ngrad == 3 && ms.grad_g[2] == 7 && ms.grad_f[0] == 0.5, "copied");
    CHECK(tf_gradient_factor(&ms, 0) == 0.5 && tf_gradient_factor(&ms, 1) == 0.5 &&
              tf_gradient_factor(&ms, 2) == 0.75 && tf_gradient_factor(&ms, 3) == 1 &&
              tf_gradient_factor(&ms, 5) == 0.5 && tf_gradient_factor(&ms, 100) == 0,
          "factor");
    T.ngrad = 0;
    CHECK(tf_build(&ms, &T, err) == 0 && tf_gradient_factor(&ms, 5) == 1, "no gradient: 1");
    /* Materials have no gradient opacity either. */
    mat m1 = {0, 1, {1, 1, 1}, 1};
    CHECK(mat_set_init(&ms, &m1, 1, err) == 0 && tf_gradient_factor(&ms, 5) == 1, "materials");
}

/* ---- random functions ----------------------------------------------------------------------- */

/* n ascending values with some steps (two points at one value), from a small grid so that the
 * two functions share values too. */
static void random_values(double *v, int n) {
    double x = urange(-50, 50);
    for (int i = 0; i < n; i++) {
        int step = i > 0 && (i < 2 || v[i - 1] != v[i - 2]) && urand() < 0.25;
        if (!step && i > 0) x += irange(1, 4) * (urand() < 0.3 ? 0.1 : 2.5);
        v[i] = x;
    }
}

static void random_tf(tf_desc *t) {
    memset(t, 0, sizeof *t);
    t->ncolor = irange(1, 8);
    t->nopacity = irange(1, 10);
    random_values(t->color_v, t->ncolor);
    random_values(t->opacity_v, t->nopacity);
    for (int i = 0; i < t->ncolor; i++)
        for (int c = 0; c < 3; c++)
            t->color[i][c] = urand() < 0.2 ? (float)irange(0, 1) : (float)urand();
    /* Opacity: zero runs (gaps), repeated values (materials), and ramps. */
    for (int i = 0; i < t->nopacity; i++) {
        double u = urand();
        t->opacity[i] = u < 0.3 ? 0 : u < 0.5 && i > 0 ? t->opacity[i - 1] : 0.999 * urand();
    }
    /* Colour constant at times, so material slots appear. */
    if (urand() < 0.3)
        for (int i = 1; i < t->ncolor; i++) memcpy(t->color[i], t->color[0], sizeof t->color[0]);
    t->unit_distance = urand() < 0.5 ? 1 : urange(0.1, 10);
}

static void test_random(void) {
    int bad = 0, slots_bad = 0, evals = 0;
    for (int it = 0; it < 2000; it++) {
        random_tf(&T);
        mat_set ms;
        char err[256];
        if (tf_build(&ms, &T, err)) {
            CHECK(0, "random tf %d rejected: %s", it, err);
            continue;
        }
        /* Values to try: every boundary, one ulp either side, midpoints, random, far out. */
        double vs[1024];
        int nv = 0;
        for (int k = 0; k < ms.nb; k++) {
            vs[nv++] = ms.bd[k];
            vs[nv++] = nextafter(ms.bd[k], -INFINITY);
            vs[nv++] = nextafter(ms.bd[k], INFINITY);
            if (k + 1 < ms.nb) vs[nv++] = 0.5 * (ms.bd[k] + ms.bd[k + 1]);
        }
        for (int i = 0; i < 40; i++) vs[nv++] = urange(ms.bd[0] - 10, ms.bd[ms.nb - 1] + 10);
        vs[nv++] = -1e300;
        vs[nv++] = 1e300;
        for (int i = 0; i < nv; i++) {
            int b = eval_mismatch(&ms, &T, vs[i], bad < 5);
            bad += b;
            evals++;
        }
        /* Each slot is what the functions do on it: a gap where the opacity is 0 throughout, a
         * material where both are constant (its colour and extinction those constants), else a
         * ramp between the functions' limits at the slot's ends. */
        for (int k = 0; k <= ms.nb; k++) {
            double lo = k > 0 ? ms.bd[k - 1] : ms.bd[0] - 100;
            double hi = k < ms.nb ? ms.bd[k] : ms.bd[ms.nb - 1] + 100;
            int zero = 1, flat = 1;
            double a_first = ref_opacity(&T, hi), c_first[3];
            for (int c = 0; c < 3; c++) c_first[c] = ref_color(&T, c, hi);
            for (int s = 1; s <= 16; s++) {
                double v = s == 16 ? hi : lo + (hi - lo) * s / 16.0; /* in (lo, hi] */
                if (v > hi) v = hi;
                double a = ref_opacity(&T, v);
                zero &= a == 0;
                flat &= fabs(a - a_first) <= 1e-15;
                for (int c = 0; c < 3; c++) flat &= fabs(ref_color(&T, c, v) - c_first[c]) <= 1e-7;
            }
            int m = ms.slot_mat[k], ok;
            if (zero)
                ok = m == MAT_GAP;
            else if (flat)
                ok = m >= 0 && m < ms.n && ms.m[m].color[0] == (float)c_first[0] &&
                     ms.m[m].color[1] == (float)c_first[1] &&
                     ms.m[m].color[2] == (float)c_first[2] &&
                     fabs(ms.m[m].extinction - (-log1p(-a_first) / T.unit_distance)) <=
                         1e-12 * (1 + ms.m[m].extinction) &&
                     ms.m[m].lo == (k > 0 ? lo : -DBL_MAX) &&
                     ms.m[m].hi == (k < ms.nb ? hi : DBL_MAX);
            else
                ok = m == MAT_RAMP && ms.ramp[k].v0 == lo && ms.ramp[k].v1 == hi;
            if (!ok && slots_bad < 5)
                fprintf(stderr, "  tf %d slot %d (%g, %g]: slot_mat %d, zero %d flat %d\n", it, k,
                        lo, hi, m, zero, flat);
            slots_bad += !ok;
        }
        /* Float boundaries: the largest float <= each boundary. */
        for (int k = 0; k < ms.nb; k++)
            slots_bad +=
                !((double)ms.b[k] <= ms.bd[k] && (double)nextafterf(ms.b[k], INFINITY) > ms.bd[k]);
    }
    CHECK(bad == 0, "tf_eval differs from the definition at %d of %d values", bad, evals);
    CHECK(slots_bad == 0, "%d slots not what the functions do there", slots_bad);

    /* The gradient factor against the same definition. */
    int gbad = 0;
    for (int it = 0; it < 500; it++) {
        tf_desc t;
        random_tf(&t);
        t.ngrad = irange(1, MAT_MAX);
        double g = urange(0, 2);
        for (int i = 0; i < t.ngrad; i++) {
            t.grad_g[i] = g;
            t.grad_f[i] = urand() < 0.2 ? irange(0, 1) : urand();
            g += urange(0.01, 3);
        }
        mat_set ms;
        char err[256];
        if (tf_build(&ms, &t, err)) {
            CHECK(0, "gradient tf rejected: %s", err);
            continue;
        }
        for (int i = 0; i < 50; i++) {
            double x = i < t.ngrad ? t.grad_g[i] : urange(0, g + 1);
            double want = ref_pl(t.grad_g, t.grad_f, t.ngrad, x);
            gbad += !(fabs(tf_gradient_factor(&ms, x) - want) <= 1e-15);
        }
    }
    CHECK(gbad == 0, "%d gradient factors differ from the definition", gbad);
}

/* ---- constant pieces are materials ---------------------------------------------------------- */

/* Random materials given by opacity (as the request's "opacity" does: w = -ln(1 - a)), some
 * touching, some with gaps, and the transfer function with the same constant pieces: steps at
 * each range's ends, the colour whatever it likes in the gaps (it runs from one material's
 * colour to the next's). */
static void test_as_materials(void) {
    int differ = 0;
    for (int it = 0; it < 1000; it++) {
        mat m[8];
        double a[8];
        int n = irange(1, 8);
        double x = urange(-100, 100);
        for (int i = 0; i < n; i++) {
            if (i == 0 || urand() < 0.6) x += urange(0.5, 20); /* a gap before it */
            m[i].lo = x;
            x += urand() < 0.2 ? 0x1p-30 : urange(0.001, 50);
            m[i].hi = x;
            for (int c = 0; c < 3; c++) m[i].color[c] = (float)urand();
            a[i] = urand() < 0.1 ? 0 : 0.999 * urand();
            m[i].extinction = mat_extinction_from_opacity(a[i]);
        }
        memset(&T, 0, sizeof T);
        T.unit_distance = 1;
        for (int i = 0; i < n; i++) {
            int touch_lo = i > 0 && m[i - 1].hi == m[i].lo;
            int touch_hi = i + 1 < n && m[i + 1].lo == m[i].hi;
            if (!touch_lo) {
                T.opacity_v[T.nopacity] = m[i].lo;
                T.opacity[T.nopacity++] = 0;
            }
            T.opacity_v[T.nopacity] = m[i].lo;
            T.opacity[T.nopacity++] = a[i];
            T.opacity_v[T.nopacity] = m[i].hi;
            T.opacity[T.nopacity++] = a[i];
            if (!touch_hi) {
                T.opacity_v[T.nopacity] = m[i].hi;
                T.opacity[T.nopacity++] = 0;
            }
            for (int e = 0; e < 2; e++) {
                T.color_v[T.ncolor] = e ? m[i].hi : m[i].lo;
                memcpy(T.color[T.ncolor++], m[i].color, sizeof m[i].color);
            }
        }
        mat_set sm, st;
        char err[256];
        if (mat_set_init(&sm, m, n, err) || tf_build(&st, &T, err)) {
            CHECK(0, "set %d rejected: %s", it, err);
            continue;
        }
        /* A material of opacity 0 is a gap in the transfer function: compare the materials
         * that absorb; gaps by slot. */
        int d = sm.nb != st.nb;
        for (int k = 0; !d && k < sm.nb; k++) d |= sm.bd[k] != st.bd[k] || sm.b[k] != st.b[k];
        for (int k = 0; !d && k <= sm.nb; k++) {
            int x = sm.slot_mat[k], y = st.slot_mat[k];
            if (x >= 0 && sm.m[x].extinction == 0) x = MAT_GAP;
            if (x == MAT_GAP || y == MAT_GAP) {
                d |= x != y;
                continue;
            }
            d |= x < 0 || y < 0 || sm.m[x].lo != st.m[y].lo || sm.m[x].hi != st.m[y].hi ||
                 memcmp(sm.m[x].color, st.m[y].color, sizeof sm.m[x].color) != 0 ||
                 sm.m[x].extinction != st.m[y].extinction;
        }
        /* Without zero-opacity materials the sets match index for index. */
        int zero = 0;
        for (int i = 0; i < n; i++) zero |= a[i] == 0;
        if (!zero) {
            d |= sm.n != st.n;
            for (int k = 0; !d && k <= sm.nb; k++) d |= sm.slot_mat[k] != st.slot_mat[k];
        }
        if (d && differ < 3) fprintf(stderr, "  set %d (%d materials) differs\n", it, n);
        differ += d;
    }
    CHECK(differ == 0, "%d of 1000 constant transfer functions differ from their materials",
          differ);
}

/* ---- errors --------------------------------------------------------------------------------- */

static void expect_error(int line, const char *want) {
    mat_set ms;
    char err[256] = "";
    int rc = tf_build(&ms, &T, err);
    CHECK(rc == -1, "line %d: accepted", line);
    CHECK(strncmp(err, want, strlen(want)) == 0, "line %d: \"%s\" does not start with \"%s\"", line,
          err, want);
}
#define ERR(want) expect_error(__LINE__, want)

static void test_errors(void) {
    static const double c[][4] = {{0, 1, 1, 1}, {10, 0, 0, 0}, {20, 1, 0, 0}};
    static const double o[][2] = {{0, 0}, {10, 0.5}, {20, 0.2}};
#define RESET() tf_set(3, c, 3, o)
    RESET();
    mat_set ms;
    char err[256];
    CHECK(tf_build(&ms, &T, err) == 0, "the base is fine: %s", err);

    RESET(), T.ncolor = 0, ERR("transfer_function.color: need 1 to 32 control points, got 0");
    RESET(), T.nopacity = MAT_MAX + 1, ERR("transfer_function.opacity: need 1 to 32");
    RESET(), T.nopacity = -1, ERR("transfer_function.opacity: need 1 to 32");
    RESET(), T.color_v[1] = NAN, ERR("transfer_function.color[1]: the value must be finite");
    RESET(), T.opacity_v[2] = INFINITY, ERR("transfer_function.opacity[2]: the value must be");
    RESET(), T.color_v[2] = 5, ERR("transfer_function.color[2]: values must not decrease");
    RESET(), T.opacity_v[1] = -1, ERR("transfer_function.opacity[1]: values must not decrease");
    RESET(), T.color_v[1] = 0, T.color_v[2] = 0,
             ERR("transfer_function.color[2]: at most two points at one value");
    RESET(), T.color[1][2] = 1.5f, ERR("transfer_function.color[1]: r, g, b must be in [0, 1]");
    RESET(), T.color[0][0] = NAN, ERR("transfer_function.color[0]: r, g, b");
    RESET(), T.opacity[2] = 1, ERR("transfer_function.opacity[2]: the opacity must be in [0, 1)");
    RESET(), T.opacity[0] = -0.01, ERR("transfer_function.opacity[0]: the opacity");
    RESET(), T.opacity[1] = NAN, ERR("transfer_function.opacity[1]: the opacity");
    RESET(), T.unit_distance = 0, ERR("transfer_function.unit_distance must be finite and > 0");
    RESET(), T.unit_distance = -1, ERR("transfer_function.unit_distance");
    RESET(), T.unit_distance = INFINITY, ERR("transfer_function.unit_distance");
    RESET(), T.unit_distance = NAN, ERR("transfer_function.unit_distance");
    RESET(), T.ngrad = MAT_MAX + 1, ERR("gradient_opacity: need 1 to 32 control points");
    RESET(), T.ngrad = -2, ERR("gradient_opacity: need 1 to 32 control points");
    RESET(), T.ngrad = 2, T.grad_g[0] = 1, T.grad_g[1] = 1, T.grad_f[0] = T.grad_f[1] = 1,
             ERR("gradient_opacity[1]: gradient magnitudes must be >= 0 and increase");
    RESET(), T.ngrad = 1, T.grad_g[0] = -1, T.grad_f[0] = 1, ERR("gradient_opacity[0]: gradient");
    RESET(), T.ngrad = 1, T.grad_g[0] = NAN, T.grad_f[0] = 1, ERR("gradient_opacity[0]: gradient");
    RESET(), T.ngrad = 1, T.grad_g[0] = 0, T.grad_f[0] = 1.5,
             ERR("gradient_opacity[0]: the factor must be in [0, 1]");
    RESET(), T.ngrad = 1, T.grad_g[0] = 0, T.grad_f[0] = NAN, ERR("gradient_opacity[0]: the");
    /* The colour is checked before the opacity, each function's points before its values. */
    RESET(), T.color_v[2] = 5, T.opacity[0] = 2, ERR("transfer_function.color[2]");
#undef RESET
}

int main(void) {
    test_slots();
    test_random();
    test_as_materials();
    test_errors();
    return CHECK_DONE();
}
