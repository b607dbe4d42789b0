/* test_split.c - split points (core/split.h): the cubic along a ray in a cell, the derivative's
 * roots, the plan (monotone pieces and crossings) and the safeguarded Newton solve against a
 * brute-force scan of the trilinear value, seeding, constant and touching cubics, and the paper's
 * bisection.
 *
 * The brute force shares nothing with split.c: the value is the trilinear formula evaluated at the
 * point (lerps, not the cubic), the slot is counted from this file's own boundary list. */
#include "../core/split.h"
#include "check.h"

#include <float.h>
#include <signal.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#define RNG_SEED 0x082EFA98EC4E6C89ull
#include "rng.h"

/* Trilinear value at local (x, y, z), by lerps (the textbook form, not the A..H expansion). */
static double trilinear(const float c[8], double x, double y, double z) {
    double a = c[0] + x * ((double)c[1] - c[0]), b = c[2] + x * ((double)c[3] - c[2]);
    double d = c[4] + x * ((double)c[5] - c[4]), e = c[6] + x * ((double)c[7] - c[6]);
    double ab = a + y * (b - a), de = d + y * (e - d);
    return ab + z * (de - ab);
}

static double max_abs(const float c[8]) {
    double m = 0;
    for (int i = 0; i < 8; i++) m = fmax(m, fabs(c[i]));
    return m;
}

static void random_corners(float c[8], int kind) {
    for (int i = 0; i < 8; i++) {
        switch (kind % 5) {
        case 0:
            c[i] = (float)urange(0, 100);
            break;
        case 1:
            c[i] = (float)irange(0, 100);
            break; /* integer data */
        case 2:
            c[i] = (float)((((i ^ (i >> 1) ^ (i >> 2)) & 1) ? 100 : 0));
            break; /* saddle */
        case 3:
            c[i] = (float)urange(35, 60);
            break; /* near boundaries */
        default:
            c[i] = (float)urange(-70000, 70000);
            break; /* wide range */
        }
    }
    if (kind % 5 == 2) c[irange(0, 7)] = (float)urange(0, 100);
}

/* A random segment inside the unit cell: from P to Q, parameter s in [0, L], u = (Q - P) / L. */
static double random_segment(double p[3], double u[3]) {
    double q[3], L = urange(0.05, 4);
    for (int k = 0; k < 3; k++) {
        p[k] = urand();
        q[k] = urand();
    }
    /* Often from face to face, as the walker's cells are entered and left. */
    if (irange(0, 1)) {
        p[irange(0, 2)] = irange(0, 1);
        q[irange(0, 2)] = irange(0, 1);
    }
    for (int k = 0; k < 3; k++) u[k] = (q[k] - p[k]) / L;
    return L;
}

/* ---- the cubic ---- */

/* split_cubic_from_cell reproduces the trilinear interpolant along the ray. Tolerance 1e-12
 * relative to the largest corner: both sides are sums of a few dozen products of numbers bounded
 * by 8 max|c| and 1 (the local coordinates), so each carries ~1e-15 relative rounding; 1e-12
 * leaves three orders of margin, while any wrong coefficient shows at O(1). The derivative is
 * checked against a central difference (h = 1e-5: truncation h^2 |f'''| / 6 <= 1e-10 max|c|
 * relative, rounding 1e-16 / h = 1e-11). */
static void test_cubic_from_cell(void) {
    int bad = 0, badd = 0;
    double worst = 0;
    for (int it = 0; it < 20000; it++) {
        float c[8];
        double p[3], u[3];
        random_corners(c, it);
        double L = random_segment(p, u);
        split_cubic q;
        split_cubic_from_cell(c, p, u, &q);
        double scale = max_abs(c) + 1;
        for (int j = 0; j <= 8; j++) {
            double s = L * j / 8;
            double f = trilinear(c, p[0] + u[0] * s, p[1] + u[1] * s, p[2] + u[2] * s);
            double err = fabs(split_eval(&q, s) - f) / scale;
            worst = fmax(worst, err);
            if (err > 1e-12) bad++;
            double h = 1e-5;
            double fp =
                trilinear(c, p[0] + u[0] * (s + h), p[1] + u[1] * (s + h), p[2] + u[2] * (s + h));
            double fm =
                trilinear(c, p[0] + u[0] * (s - h), p[1] + u[1] * (s - h), p[2] + u[2] * (s - h));
            double umax = fmax(fabs(u[0]), fmax(fabs(u[1]), fabs(u[2]))) + 1;
            if (fabs(split_deriv(&q, s) - (fp - fm) / (2 * h)) > 1e-8 * scale * umax * umax * umax)
                badd++;
        }
    }
    CHECK(bad == 0, "cubic differs from the trilinear value at %d points (worst %g)", bad, worst);
    CHECK(badd == 0, "derivative differs from the central difference at %d points", badd);
    /* The corner order c[x + 2y + 4z]: along each axis from the origin corner the value goes to
     * the corner at 1 on that axis. */
    float c[8];
    for (int i = 0; i < 8; i++) c[i] = (float)(i * i + 1);
    for (int i = 0; i < 8; i++) {
        double p[3] = {0, 0, 0}, u[3] = {i & 1, (i >> 1) & 1, (i >> 2) & 1};
        split_cubic q;
        split_cubic_from_cell(c, p, u, &q);
        CHECK_NEAR(split_eval(&q, 1), c[i], 1e-12, "corner along the diagonal to it");
    }
}

/* ---- the quadratic ---- */

/* Hand cases hold exactly (binary fractions through the stable formula) or to 1e-15 relative. */
static void test_quadratic(void) {
    double r[2] = {NAN, NAN};
    int n;
    /* (s - 0.25)(s - 0.75) = 0.1875 - s + s^2. */
    n = split_quadratic_roots(0.1875, -1, 1, 0, 1, r);
    CHECK(n == 2 && r[0] == 0.25 && r[1] == 0.75, "two roots: %d %g %g", n, r[0], r[1]);
    /* Open interval: a root on an end is not inside. */
    n = split_quadratic_roots(0.1875, -1, 1, 0.25, 1, r);
    CHECK(n == 1 && r[0] == 0.75, "root on lo excluded: %d %g", n, r[0]);
    n = split_quadratic_roots(0.1875, -1, 1, 0, 0.75, r);
    CHECK(n == 1 && r[0] == 0.25, "root on hi excluded: %d %g", n, r[0]);
    n = split_quadratic_roots(0.1875, -1, 1, 0.3, 0.7, r);
    CHECK(n == 0, "both roots outside: %d", n);
    /* Ascending with c < 0: -(s - 0.2)(s - 0.6). */
    n = split_quadratic_roots(-0.12, 0.8, -1, 0, 1, r);
    CHECK(n == 2 && fabs(r[0] - 0.2) < 1e-15 && fabs(r[1] - 0.6) < 1e-15 && r[0] < r[1],
          "c < 0: %d %.17g %.17g", n, r[0], r[1]);
    /* c = 0: linear, -0.5 + 2 s. */
    n = split_quadratic_roots(-0.5, 2, 0, 0, 1, r);
    CHECK(n == 1 && r[0] == 0.25, "linear: %d %g", n, r[0]);
    n = split_quadratic_roots(-0.5, 2, 0, 0.5, 1, r);
    CHECK(n == 0, "linear root outside: %d", n);
    /* c = 0 and b = 0: constant, no roots even when it is zero everywhere. */
    CHECK(split_quadratic_roots(3, 0, 0, -10, 10, r) == 0, "constant");
    CHECK(split_quadratic_roots(0, 0, 0, -10, 10, r) == 0, "zero polynomial");
    /* b = 0: -0.25 + s^2 -> -0.5, 0.5. */
    n = split_quadratic_roots(-0.25, 0, 1, -1, 1, r);
    CHECK(n == 2 && r[0] == -0.5 && r[1] == 0.5, "b = 0: %d %g %g", n, r[0], r[1]);
    n = split_quadratic_roots(0.25, 0, 1, -1, 1, r);
    CHECK(n == 0, "b = 0, no real roots: %d", n);
    /* Double root: (s - 0.5)^2, reported once. */
    n = split_quadratic_roots(0.25, -1, 1, 0, 1, r);
    CHECK(n == 1 && r[0] == 0.5, "double root: %d %g", n, r[0]);
    /* Double root at 0 (a = b = 0). */
    n = split_quadratic_roots(0, 0, 2, -1, 1, r);
    CHECK(n == 1 && r[0] == 0, "double root at 0: %d %g", n, r[0]);
    /* a = 0: s (s - 0.5). */
    n = split_quadratic_roots(0, -0.5, 1, -1, 1, r);
    CHECK(n == 2 && r[0] == 0 && r[1] == 0.5, "a = 0: %d %g %g", n, r[0], r[1]);
    /* No real roots. */
    CHECK(split_quadratic_roots(1, 0, 1, -10, 10, r) == 0, "s^2 + 1");
    CHECK(split_quadratic_roots(1, 1, 1, -10, 10, r) == 0, "s^2 + s + 1");
    /* Cancellation: 1 + 1e8 s + s^2 has roots -1e-8 (to 1e-16 relative: -1.0000000000000000e-8)
     * and -1e8; the naive formula loses the small one entirely. */
    n = split_quadratic_roots(1, 1e8, 1, -1e9, 1e9, r);
    CHECK(n == 2 && fabs(r[0] + 1e8) <= 1e-7 && fabs(r[1] + 1e-8) <= 1e-22,
          "cancellation: %d %.17g %.17g", n, r[0], r[1]);
    /* Random well-separated roots: 1e-12 relative (conditioning ~ (r1 + r2) / |r1 - r2| <= 1e3
     * times the 1e-16 rounding of the coefficients and the formula). */
    int bad = 0;
    for (int i = 0; i < 20000; i++) {
        double r1 = urange(-5, 5), r2 = urange(-5, 5),
               k = urange(0.1, 10) * (irange(0, 1) ? 1 : -1);
        if (fabs(r1 - r2) < 0.01) continue;
        double lo = fmin(r1, r2), hi = fmax(r1, r2);
        n = split_quadratic_roots(k * r1 * r2, -k * (r1 + r2), k, -6, 6, r);
        if (n != 2 || fabs(r[0] - lo) > 1e-12 * (1 + fabs(lo)) * 1e3 ||
            fabs(r[1] - hi) > 1e-12 * (1 + fabs(hi)) * 1e3)
            bad++;
    }
    CHECK(bad == 0, "random quadratics: %d wrong", bad);
}

/* ---- plan and solve against a scan ---- */

/* Materials with boundaries in [0, 100] (and one not a float: 33.3), plus wide ones for the wide
 * corner range. */
static mat_set MS;
static double BD[2 * MAT_MAX];
static int NBD;

static void setup_materials(void) {
    mat m[5] = {{20, 33.3, {1, 0, 0}, 1},
                {33.3, 55, {0, 1, 0}, 2},
                {70, 90, {0, 0, 1}, 3},
                {-30000, -1000, {1, 1, 0}, 1},
                {5000, 5001, {0, 1, 1}, 1}};
    char err[256];
    CHECK(mat_set_init(&MS, m, 5, err) == 0, "materials: %s", err);
    /* The boundaries, from the ranges, by hand: */
    double b[] = {-30000, -1000, 20, 33.3, 55, 70, 90, 5000, 5001};
    NBD = 9;
    memcpy(BD, b, sizeof b);
}

static int slot_of(double v) {
    int k = 0;
    while (k < NBD && BD[k] < v) k++;
    return k;
}

typedef struct xing {
    int boundary, up;
    double a, b; /* scan: the step holding it; solver: a = b = the root */
} xing;

#define NSCAN 100000
#define MAXX  64

/* The crossings seen by a scan of N + 1 points: between two points whose slots differ by d,
 * |d| boundaries are crossed in that step, in order. */
static int scan(const float c[8], const double p[3], const double u[3], double L, xing *x,
                int *slot_in, int *slot_out) {
    int n = 0, sa = -1;
    double sprev = 0;
    for (int j = 0; j <= NSCAN; j++) {
        double s = L * j / NSCAN;
        int sb = slot_of(trilinear(c, p[0] + u[0] * s, p[1] + u[1] * s, p[2] + u[2] * s));
        if (j == 0) {
            *slot_in = sb;
        } else if (sb > sa) {
            for (int k = sa; k < sb && n < MAXX; k++) x[n++] = (xing){k, 1, sprev, s};
        } else if (sb < sa) {
            for (int k = sa - 1; k >= sb && n < MAXX; k--) x[n++] = (xing){k, 0, sprev, s};
        }
        sa = sb;
        sprev = s;
    }
    *slot_out = sa;
    return n;
}

/* Drops adjacent pairs of one boundary crossed both ways closer than `gap` (a cubic touching
 * or nearly touching a boundary: a scan with step h cannot tell such a pair from none). */
static int drop_close_pairs(xing *x, int n, double gap) {
    int m = 0;
    for (int i = 0; i < n; i++) {
        if (i + 1 < n && x[i].boundary == x[i + 1].boundary && x[i].up != x[i + 1].up &&
            x[i + 1].b - x[i].a < gap) {
            i++;
            continue;
        }
        x[m++] = x[i];
    }
    return m;
}

typedef struct solve_stats {
    int cases, crossings, excused, bad_count, bad_root, bad_residual, bad_seed, bad_order;
    int max_crossings, iters, seeded_iters, seeded, exact_iters, exact_slow, near_slow;
    int worst_iters;
} solve_stats;

/* One segment: plan + solve vs the scan, then the seeds.
 *
 * Counts must match unless two roots of one boundary lie within 3 scan steps (h = L / 1e5) of
 * each other: then the case is excused, and both lists must still agree once such pairs are
 * dropped from both. Each root must lie in the scan step holding its crossing, widened by one
 * step on each side (the scan's slot at a point within rounding of a boundary can go either way).
 * Each root's residual |f(s) - v| must be below 1e-9 of the value scale max|c| + 1: the root is
 * found to ~SPLIT_TOL^2 = 1e-12 of its bracket (a simple root: the last Newton step was below
 * SPLIT_TOL) and f is evaluated to ~1e-15 of the scale, so 1e-9 is ample,
 * while a root off by more than ~1e-9 scale / |f'| in s shows.
 *
 * Seeds: the roots found with seeds near the root, at either bracket end, outside the bracket,
 * NaN and infinite must equal the unseeded ones within 1e-9 (each run stops within ~1e-12 of the
 * bracket of the same root: a simple root is then exact to far better than 1e-9. At a double root
 * Newton is linear and two runs may stop up to SPLIT_TOL of the bracket apart: the random cells
 * here give none that close to tangency, which this check would show). */
static void check_segment(const float c[8], const double p[3], const double u[3], double L,
                          solve_stats *st, int verbose) {
    split_cubic q;
    split_cubic_from_cell(c, p, u, &q);
    split_plan plan;
    int n = split_plan_make(&q, L, &MS, &plan);
    double s[SPLIT_MAX];
    st->iters += split_solve(&q, &MS, &plan, NULL, s);
    st->cases++;
    st->crossings += n;
    if (n > st->max_crossings) st->max_crossings = n;
    double h = L / NSCAN, scale = max_abs(c) + 1;

    xing bx[MAXX], sx[SPLIT_MAX];
    int si = -1, so = -1;
    int nb = scan(c, p, u, L, bx, &si, &so);
    for (int i = 0; i < n; i++) sx[i] = (xing){plan.x[i].boundary, plan.x[i].up, s[i], s[i]};

    CHECK(plan.slot_in == si && plan.slot_out == so, "slots in/out %d %d, scan %d %d", plan.slot_in,
          plan.slot_out, si, so);
    for (int i = 0; i < n; i++) {
        const split_crossing *x = &plan.x[i];
        double v = MS.bd[x->boundary];
        if (!(s[i] >= x->a && s[i] <= x->b && s[i] >= 0 && s[i] <= L)) st->bad_root++;
        if (i && s[i] < s[i - 1]) st->bad_order++;
        if (fabs(split_eval(&q, s[i]) - v) > 1e-9 * scale) st->bad_residual++;
        /* The boundary index means the same in MS.bd as in this file's list. */
        if (MS.bd[x->boundary] != BD[x->boundary]) st->bad_root++;
    }
    int nbk = nb, nsk = n;
    if (nb != n) {
        nbk = drop_close_pairs(bx, nb, 3 * h);
        nsk = drop_close_pairs(sx, n, 3 * h);
        if (nsk != n) st->excused++;
    }
    int ok = nbk == nsk;
    for (int i = 0; ok && i < nbk; i++)
        ok = bx[i].boundary == sx[i].boundary && bx[i].up == sx[i].up && sx[i].a >= bx[i].a - h &&
             sx[i].a <= bx[i].b + h;
    if (!ok) {
        if (nb == n)
            st->bad_root++;
        else
            st->bad_count++;
        if (verbose && st->bad_count + st->bad_root < 6) {
            fprintf(stderr, "segment: plan %d crossings, scan %d (after dropping pairs %d, %d)\n",
                    n, nb, nsk, nbk);
            for (int i = 0; i < n; i++)
                fprintf(stderr, "  solver b%d %s %.12g\n", sx[i].boundary, sx[i].up ? "up" : "dn",
                        s[i]);
            for (int i = 0; i < nb; i++)
                fprintf(stderr, "  scan   b%d %s [%.12g, %.12g]\n", bx[i].boundary,
                        bx[i].up ? "up" : "dn", bx[i].a, bx[i].b);
        }
    }

    /* Seeds. */
    if (n > 0) {
        double seeds[SPLIT_MAX], s2[SPLIT_MAX];
        for (int kind = 0; kind < 8; kind++) {
            for (int i = 0; i < n; i++) {
                const split_crossing *x = &plan.x[i];
                switch (kind) {
                case 0:
                    seeds[i] = s[i];
                    break; /* exact */
                case 1:
                    seeds[i] = s[i] + urange(-1e-4, 1e-4) * (x->b - x->a);
                    break; /* near */
                case 2:
                    seeds[i] = x->a;
                    break; /* far: bracket ends */
                case 3:
                    seeds[i] = x->b;
                    break;
                case 4:
                    seeds[i] = x->a + 0.999 * (x->b - x->a);
                    break; /* far, inside */
                case 5:
                    seeds[i] = irange(0, 1) ? x->a - 1 : x->b + 3;
                    break; /* outside */
                case 6:
                    seeds[i] = NAN;
                    break;
                default:
                    seeds[i] = irange(0, 1) ? INFINITY : -INFINITY;
                    break;
                }
            }
            split_solve(&q, &MS, &plan, seeds, s2);
            if (kind <= 1) /* Iterations per root: one crossing at a time. */
                for (int i = 0; i < n; i++) {
                    split_plan one = plan;
                    double r1;
                    one.n = 1;
                    one.x[0] = plan.x[i];
                    int it = split_solve(&q, &MS, &one, &seeds[i], &r1);
                    if (kind == 0) st->exact_iters += it, st->exact_slow += it > 2;
                    if (kind == 1) st->seeded_iters += it, st->seeded++, st->near_slow += it > 4;
                    if (it > st->worst_iters) st->worst_iters = it;
                }
            for (int i = 0; i < n; i++)
                if (!(fabs(s2[i] - s[i]) <= 1e-9)) {
                    st->bad_seed++;
                    if (verbose && st->bad_seed < 4)
                        fprintf(stderr, "seed kind %d crossing %d: %.17g vs %.17g\n", kind, i,
                                s2[i], s[i]);
                }
        }
    }
}

static void test_plan_solve_random(void) {
    solve_stats st = {0};
    for (int it = 0; it < 400; it++) {
        float c[8];
        double p[3], u[3];
        random_corners(c, it);
        double L = random_segment(p, u);
        check_segment(c, p, u, L, &st, 1);
    }
    CHECK(st.bad_count == 0, "%d segments: crossing count differs from the scan", st.bad_count);
    CHECK(st.bad_root == 0, "%d roots outside their bracket/scan step", st.bad_root);
    CHECK(st.bad_residual == 0, "%d roots with a large residual", st.bad_residual);
    CHECK(st.bad_order == 0, "%d roots out of order", st.bad_order);
    CHECK(st.bad_seed == 0, "%d seeded roots differ from unseeded ones", st.bad_seed);
    CHECK(st.crossings > st.cases && st.max_crossings >= 4,
          "the cases must hold crossings: %d over %d segments, at most %d", st.crossings, st.cases,
          st.max_crossings);
    CHECK(st.excused * 20 < st.cases, "excused (touching) cases %d of %d", st.excused, st.cases);
    /* Cost of seeding (DESIGN.md: "the neighbour's split point is then a seed that converges in
     * one or two Newton steps"): an exact seed (the root itself) must be accepted in one or two
     * iterations, and a seed within 1e-4 of the bracket needs two quadratic steps (1e-4 -> 1e-8
     * -> 1e-16) plus the one that sees the step below tolerance: <= 4. (Regression: see
     * test_seed_converged - a converged step that rounded onto the bracket end used to be
     * rejected, and the solver bisected the whole bracket, ~40 iterations.) */
    CHECK(st.exact_slow == 0 && st.near_slow == 0,
          "seeds: %d of %d exactly seeded roots take > 2 iterations, %d near-seeded > 4 "
          "(worst %d)",
          st.exact_slow, st.seeded, st.near_slow, st.worst_iters);
    printf("  plan/solve: %d segments, %d crossings (max %d per segment), %d excused, "
           "%.2f Newton iterations per root unseeded, %.2f seeded near, %.2f seeded exactly "
           "(%d exact-seeded roots > 2 iterations, worst %d)\n",
           st.cases, st.crossings, st.max_crossings, st.excused,
           st.crossings ? (double)st.iters / st.crossings : 0,
           st.seeded ? (double)st.seeded_iters / st.seeded : 0,
           st.seeded ? (double)st.exact_iters / st.seeded : 0, st.exact_slow, st.worst_iters);
}

/* Segments made to be hard: rays grazing the saddle of a checkerboard cell, rays along which the
 * value wiggles around one boundary (three crossings of one boundary in one segment). */
static void test_plan_solve_hard(void) {
    solve_stats st = {0};
    for (int it = 0; it < 150; it++) {
        float c[8];
        /* Saddle with the boundary 55 in the middle. */
        for (int i = 0; i < 8; i++)
            c[i] =
                (float)(((i ^ (i >> 1) ^ (i >> 2)) & 1) ? 55 + urange(5, 40) : 55 - urange(5, 40));
        double p[3], u[3], L = urange(0.5, 2);
        /* Through the middle region, along a near-diagonal: the cubic term is largest there. */
        for (int k = 0; k < 3; k++) {
            double a = urange(0, 0.1), b = urange(0.9, 1);
            if (irange(0, 1)) {
                double t = a;
                a = b;
                b = t;
            }
            p[k] = a;
            u[k] = (b - a) / L;
        }
        check_segment(c, p, u, L, &st, 1);
    }
    CHECK(st.bad_count == 0 && st.bad_root == 0 && st.bad_residual == 0 && st.bad_order == 0 &&
              st.bad_seed == 0,
          "hard segments: count %d root %d residual %d order %d seed %d", st.bad_count, st.bad_root,
          st.bad_residual, st.bad_order, st.bad_seed);
    CHECK(st.max_crossings >= 3, "hard segments reach 3 crossings: %d", st.max_crossings);
    printf("  hard: %d segments, %d crossings (max %d), %d excused\n", st.cases, st.crossings,
           st.max_crossings, st.excused);
}

/* Regression (fixed in split.c): solve_one used to reject a converged iterate. When x is the root
 * to the last ulp but f(x) - v is a rounding residue of the "above" sign, x becomes the bracket end
 * hi; the Newton step g/f' is below half an ulp, so xn == x == hi, the safeguard "!(xn > lo && xn <
 * hi)" fires and replaces it by the midpoint of the whole bracket; from there every Newton step of
 * this concave piece overshoots onto hi again, so the solver bisects the bracket down to 1e-12 of
 * its width: 40 iterations instead of 1, seeded or not. Convergence is now tested first. The root
 * is still right (within 1e-12 of the bracket), only the cost is wrong; it hits ~0.1-5% of roots
 * depending on the data (measured above), and exactly the reuse case the seeds are for. A cubic
 * from the random cells above (values ~5e4, boundary 33.3, bracket [0, 1.539]): */
static void test_seed_converged(void) {
    split_cubic q = {-48966.665161589277, 43529.11011160916, 878.01280430510087,
                     -174.68702719178714};
    /* Its crossing of 33.3 (MS.bd[3]) upwards, alone: the plan holds 9, this is one of them. */
    split_plan full, plan = {0};
    int nf = split_plan_make(&q, 1.5389875796943586, &MS, &full), n = 0;
    for (int i = 0; i < nf; i++)
        if (full.x[i].boundary == 3 && full.x[i].up) plan.x[n++] = full.x[i];
    plan.n = n;
    CHECK(n == 1 && MS.bd[3] == 33.3 && plan.x[0].a == 0 && plan.x[0].b == 1.5389875796943586,
          "converged-seed case: %d crossings of 33.3 in [%g, %g]", n, n ? plan.x[0].a : 0,
          n ? plan.x[0].b : 0);
    if (n != 1) return;
    double r0, r1, r2;
    int it0 = split_solve(&q, &MS, &plan, NULL, &r0);
    int it1 = split_solve(&q, &MS, &plan, &r0, &r1);
    /* The true root: this file's bisection to full precision. */
    double lo = plan.x[0].a, hi = plan.x[0].b;
    for (int i = 0; i < 200; i++) {
        double m = 0.5 * (lo + hi);
        if (m <= lo || m >= hi) break;
        if (split_eval(&q, m) <= 33.3)
            lo = m;
        else
            hi = m;
    }
    CHECK(fabs(r0 - lo) < 1e-11 && fabs(r1 - lo) < 1e-11, "roots %.17g %.17g vs %.17g", r0, r1, lo);
    CHECK(it1 <= 2,
          "seeded with its own root %.17g the solve takes %d iterations (want <= 2; unseeded %d)",
          r0, it1, it0);
    /* The seed one ulp either side: the same. */
    double s2 = nextafter(r0, 0);
    int it2 = split_solve(&q, &MS, &plan, &s2, &r2);
    CHECK(it2 <= 2, "seeded one ulp below its root: %d iterations (want <= 2)", it2);
}

/* ---- constant and touching cubics ---- */

static void test_constant_and_touching(void) {
    split_plan plan;
    double s[SPLIT_MAX];
    float c[8];
    double p[3] = {0.2, 0.3, 0.4}, u[3] = {0.3, 0.2, 0.1};
    split_cubic q;
    /* Constant cell: no crossings, the value's slot throughout. */
    for (int i = 0; i < 8; i++) c[i] = 50;
    split_cubic_from_cell(c, p, u, &q);
    CHECK(q.c1 == 0 && q.c2 == 0 && q.c3 == 0, "constant cell gives a constant cubic");
    CHECK(split_plan_make(&q, 1, &MS, &plan) == 0 && plan.slot_in == slot_of(50) &&
              plan.slot_out == slot_of(50),
          "constant 50: %d crossings", plan.n);
    /* Constant exactly on a boundary (55 = hi of (33.3, 55]): the lower slot, no crossing. */
    for (int i = 0; i < 8; i++) c[i] = 55;
    split_cubic_from_cell(c, p, u, &q);
    CHECK(split_plan_make(&q, 1, &MS, &plan) == 0 && plan.slot_in == slot_of(55) &&
              MS.slot_mat[plan.slot_in] == 2 /* (33.3, 55], sorted index 2 */,
          "constant on a boundary: %d crossings, slot %d", plan.n, plan.slot_in);
    /* Constant along the ray but not in the cell: value x + y, ray along x - y. */
    float cl[8] = {0, 50, 50, 100, 0, 50, 50, 100};
    double pl[3] = {0.1, 0.4, 0.5}, ul[3] = {0.4, -0.4, 0.3};
    split_cubic_from_cell(cl, pl, ul, &q);
    CHECK(split_plan_make(&q, 1, &MS, &plan) == 0 && plan.slot_in == slot_of(25),
          "constant along the ray: %d crossings", plan.n);

    /* Touching a boundary from below (f = v - (s - 1/2)^2, v = 70, the lo of (70, 90]): the value
     * reaches v, which is still the slot below (ranges are open below), so nothing is crossed.
     * All coefficients are exact binary fractions and f(1/2) = v exactly. */
    split_cubic tb = {70 - 0.25, 1, -1, 0};
    CHECK(split_eval(&tb, 0.5) == 70, "touch value exact");
    CHECK(split_plan_make(&tb, 1, &MS, &plan) == 0 && plan.slot_in == slot_of(69),
          "touching from below: %d crossings", plan.n);
    /* The same with a cubic term: f = v - (s - 1/2)^2 (s + 1/2) = v - 1/8 + s/4 + s^2/2 - s^3,
     * <= v on [0, 1] with equality only at 1/2, where f' = 0 (f' = 1/4 + s - 3 s^2, roots 1/2
     * and -1/6, computed exactly). */
    split_cubic tc = {70 - 0.125, 0.25, 0.5, -1};
    CHECK(split_eval(&tc, 0.5) == 70, "cubic touch value exact");
    CHECK(split_plan_make(&tc, 1, &MS, &plan) == 0, "cubic touching from below: %d crossings",
          plan.n);
    /* Touching from above (f = v + (s - 1/2)^2): the value is in the material except at the one
     * point s = 1/2, where it equals v (the slot below). Either no crossing, or a pair around 1/2
     * with the slot below between them. How close they are is set by rounding, not by the
     * solver: near a double root f(s) - v = (s - 1/2)^2 is below the rounding of evaluating f
     * (~ulp(70) = 1.4e-14) for |s - 1/2| < sqrt(1.4e-14) = 1.2e-7, so the computed f equals v
     * there and the best any solver can do is a pair ~2.4e-7 apart. Tolerance 1e-6 either side;
     * the slot below gets a length of the same order (harmless: it is one point exactly). */
    split_cubic ta = {70 + 0.25, -1, 1, 0};
    int n = split_plan_make(&ta, 1, &MS, &plan);
    split_solve(&ta, &MS, &plan, NULL, s);
    CHECK(n == 0 || (n == 2 && fabs(s[0] - 0.5) < 1e-6 && fabs(s[1] - 0.5) < 1e-6 && s[0] <= s[1] &&
                     split_eval(&ta, 0.5 * (s[0] + s[1])) <= 70),
          "touching from above: %d crossings %.17g %.17g", n, n ? s[0] : 0, n > 1 ? s[1] : 0);
    /* Touching at an end of the segment (f = v + s^2 on [0, 1]): f(0) = v is the slot below,
     * then the material: one crossing at 0. */
    split_cubic te = {70, 0, 1, 0};
    n = split_plan_make(&te, 1, &MS, &plan);
    split_solve(&te, &MS, &plan, NULL, s);
    CHECK(n == 1 && plan.x[0].up == 1 && s[0] < 1e-6, "starting on a boundary: %d, %g", n,
          n ? s[0] : -1);
    /* A near touch that does cross (f = v + 1e-6 - (s - 1/2)^2): two roots 2e-3 apart. */
    split_cubic tn = {70 + 1e-6 - 0.25, 1, -1, 0};
    n = split_plan_make(&tn, 1, &MS, &plan);
    split_solve(&tn, &MS, &plan, NULL, s);
    CHECK(n == 2 && fabs(s[0] - (0.5 - 1e-3)) < 1e-9 && fabs(s[1] - (0.5 + 1e-3)) < 1e-9,
          "near touch: %d %.17g %.17g", n, n ? s[0] : 0, n > 1 ? s[1] : 0);
}

/* ---- bisection ---- */

/* Increasing-root bisection with this file's own code: the root of f = v on [a, b], f monotone,
 * to full precision. */
static double ref_root(const split_cubic *q, double v, double a, double b, int up) {
    for (int i = 0; i < 200; i++) {
        double m = 0.5 * (a + b);
        if (m <= a || m >= b) break;
        if ((split_eval(q, m) <= v) == (up != 0))
            a = m;
        else
            b = m;
    }
    return 0.5 * (a + b);
}

/* A monotone segment crossing well-separated boundaries: split_bisect must find every crossing,
 * each split within e/2 of the root (the final interval has length <= e and brackets the root:
 * its midpoint is within e/2), with the slot after it, in order. Roots are >= 0.05 L apart and
 * e <= 0.01 L, so no final interval holds two. */
static void test_bisect(void) {
    int bad = 0, cases = 0, found = 0;
    for (int it = 0; it < 3000; it++) {
        double L = urange(0.1, 3);
        /* f' = c1 + 2 c2 s + 3 c3 s^2 > 0 on [0, L]: choose c1 > 0 and check. */
        split_cubic q = {urange(-10, 10), urange(0.5, 50), urange(-10, 10) / L,
                         urange(-10, 10) / (L * L)};
        if (irange(0, 1)) q.c1 = -q.c1, q.c2 = -q.c2, q.c3 = -q.c3; /* decreasing */
        double r[2];
        if (split_quadratic_roots(q.c1, 2 * q.c2, 3 * q.c3, -1e-9, L + 1e-9, r) != 0) continue;
        int up = q.c1 > 0;
        /* Boundaries at the values the cubic takes at chosen, separated positions. */
        int nr = irange(1, 4);
        double pos[4], vals[4];
        for (int i = 0; i < nr; i++) pos[i] = L * (0.1 + 0.2 * i + urange(0, 0.1));
        for (int i = 0; i < nr; i++) vals[i] = split_eval(&q, pos[i]);
        /* Ascending values for the materials: alternate material/gap. */
        double asc[4];
        for (int i = 0; i < nr; i++) asc[i] = up ? vals[i] : vals[nr - 1 - i];
        mat m[4];
        int nm = 0;
        for (int i = 0; i < nr; i += 2) {
            double hi = i + 1 < nr ? asc[i + 1] : asc[i] + 1e6;
            m[nm++] = (mat){asc[i], hi, {1, 1, 1}, 1};
        }
        mat_set ms;
        char err[256];
        if (mat_set_init(&ms, m, nm, err) != 0) continue;
        cases++;
        double e = L * (irange(0, 1) ? 1e-2 : 1e-7);
        double s[SPLIT_MAX];
        int to[SPLIT_MAX], slot_in;
        int n = split_bisect(&q, L, &ms, e, s, to, SPLIT_MAX, &slot_in);
        int want_in = mat_slot_d(&ms, split_eval(&q, 0));
        if (slot_in != want_in || n != nr) {
            bad++;
            continue;
        }
        for (int i = 0; i < n; i++) {
            int b = up ? i : nr - 1 - i; /* boundary index crossed i-th */
            double root = ref_root(&q, ms.bd[b], pos[i] - 0.05 * L, pos[i] + 0.05 * L, up);
            int want_to = up ? b + 1 : b;
            if (fabs(s[i] - root) > 0.5 * e * (1 + 1e-9) || to[i] != want_to ||
                (i && s[i] <= s[i - 1]))
                bad++;
            found++;
        }
    }
    CHECK(bad == 0, "split_bisect: %d wrong over %d monotone segments", bad, cases);
    CHECK(cases > 1000 && found > 2 * cases, "bisect cases %d, crossings %d", cases, found);
    /* The first halving always happens (split.h: "samples at the ends and midpoints"): a bump
     * whose ends are in one slot but whose middle is in another is found. f = 60 - 40 (s - 1/2)^2
     * on [0, 1], boundary 55 (hi of (33.3, 55]): f(0) = f(1) = 50, f(1/2) = 60; roots at
     * 1/2 -+ sqrt(1/8). e = 1e-6: splits within e/2 of them. */
    {
        split_cubic bump = {60 - 10, 40, -40, 0};
        double sb[8];
        int tb[8], sib;
        int nbump = split_bisect(&bump, 1, &MS, 1e-6, sb, tb, 8, &sib);
        double r0 = 0.5 - sqrt(0.125), r1 = 0.5 + sqrt(0.125);
        CHECK(nbump == 2 && fabs(sb[0] - r0) <= 5e-7 && fabs(sb[1] - r1) <= 5e-7 &&
                  tb[0] == slot_of(56) && tb[1] == slot_of(50) && sib == slot_of(50),
              "bump: %d splits %.9g %.9g", nbump, nbump ? sb[0] : 0, nbump > 1 ? sb[1] : 0);
        /* The paper's known miss (split.h): a bump inside a sampled interval whose end samples
         * agree is not seen. f = 50 + 160 s (1/2 - s): f(0) = f(1/2) = 50, peak 60 at 1/4 (two
         * crossings of 55), f(1) = -30 (two crossings, of 33.3 and 20, in [1/2, 1]). Bisection
         * refines only [1/2, 1]: it reports the two crossings there and none of the bump's,
         * while the exact plan finds all four. */
        split_cubic hidden = {50, 80, -160, 0};
        nbump = split_bisect(&hidden, 1, &MS, 1e-6, sb, tb, 8, &sib);
        split_plan hp;
        split_plan_make(&hidden, 1, &MS, &hp);
        CHECK(nbump == 2 && sb[0] > 0.5 && hp.n == 4,
              "hidden bump: %d splits, first %g (the documented miss), exact plan %d", nbump,
              nbump ? sb[0] : -1, hp.n);
    }
    /* `max` bounds what is written. */
    split_cubic q = {0, 100, 0, 0};
    double s[3] = {-1, -1, -1};
    int to[3], si;
    int n = split_bisect(&q, 1, &MS, 1e-3, s, to, 2, &si);
    CHECK(n == 2 && s[2] == -1, "max respected: %d", n);
}

/* split_bisect with a merge tolerance e below the spacing of doubles near the crossing never
 * reaches an interval of length <= e: the midpoint of two adjacent doubles is one of them, and
 * bisect_rec recurses on the same interval forever (stack overflow). e = 1e-17 on a segment of
 * length 1, or e = 1e-14 on a segment of length 1000, is enough; split.h and rc_frame_init only
 * require e > 0 (and proto accepts any bisect_tol > 0). Run in a child process so that the crash
 * is a failed check, not a dead test binary. */
static int bisect_survives(double L, double e, char how[64]) {
    fflush(NULL);
    snprintf(how, 64, "fork failed");
    pid_t pid = fork();
    if (pid < 0) return -1;
    if (pid == 0) {
        /* The child's crash report (a sanitizer's, if any) would bury the result: silence it. */
        if (!freopen("/dev/null", "w", stderr)) _exit(4);
        alarm(10);
        mat m = {0.5, 2, {1, 1, 1}, 1};
        mat_set ms;
        char err[256];
        if (mat_set_init(&ms, &m, 1, err) != 0) _exit(3);
        split_cubic q = {0, 1.0 / (0.7 * L) * 0.5 * 1.7, 0, 0}; /* crosses 0.5 at s = 0.41 L */
        double s[8];
        int to[8], si;
        int n = split_bisect(&q, L, &ms, e, s, to, 8, &si);
        _exit(n == 1 && fabs(s[0] - L * 0.7 / 1.7) <= fmax(e, 4 * DBL_EPSILON * L) ? 0 : 2);
    }
    int status = 0;
    if (waitpid(pid, &status, 0) != pid) return -1;
    if (WIFSIGNALED(status))
        snprintf(how, 64, "killed by signal %d", WTERMSIG(status));
    else
        snprintf(how, 64, "exit status %d", WEXITSTATUS(status));
    return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

static void test_bisect_tiny_tolerance(void) {
    char how[64];
    CHECK(bisect_survives(1, 1e-3, how) == 1, "split_bisect L = 1, e = 1e-3: %s", how);
    CHECK(bisect_survives(1, 1e-15, how) == 1, "split_bisect L = 1, e = 1e-15: %s", how);
    /* Regression: these used to crash (infinite recursion in bisect_rec once the interval was
     * two adjacent doubles: stack overflow, SIGSEGV). */
    CHECK(bisect_survives(1, 1e-17, how) == 1,
          "split_bisect L = 1, e = 1e-17 (below one ulp of the crossing) does not return: %s", how);
    CHECK(bisect_survives(1000, 1e-14, how) == 1,
          "split_bisect L = 1000, e = 1e-14 (below one ulp of the crossing) does not return: %s",
          how);
}

/* split_sign_changes (the shaded pieces' cuts where g.l changes sign): on random cubics with
 * one to three real roots placed in [0, L] (and some outside, some double), against a scan of
 * 1e5 steps. Every sign change the scan sees is reported, in order, inside the scan step that
 * holds it (widened by a step: a root within rounding of a step's end can fall either side),
 * with |q(r)| below 1e-9 of the scale; none is reported where the scan sees none, except within
 * 3 steps of the other root of a pair: a touching (double) root whose minimum rounds to <= 0
 * shows as two sign changes at one point, a cut that changes nothing where it is used. */
static void test_sign_changes(void) {
    int bad = 0, cases = 0, roots = 0;
    enum { NS = 100000 };
    for (int it = 0; it < 3000; it++) {
        double L = urange(0.2, 2.5), r[3];
        int nr = irange(1, 3);
        for (int i = 0; i < nr; i++) r[i] = urange(-0.3 * L, 1.3 * L);
        int dbl = nr == 2 && irange(0, 3) == 0; /* a touching root: (s - r0)^2 */
        if (dbl) r[1] = r[0];
        double k = urange(0.1, 50) * (irange(0, 1) ? 1 : -1);
        /* q = k (s - r0) ... (s - r[nr - 1]), of degree nr */
        split_cubic q = {k, 0, 0, 0};
        for (int i = 0; i < nr; i++) {
            split_cubic m = {-r[i] * q.c0, q.c0 - r[i] * q.c1, q.c1 - r[i] * q.c2,
                             q.c2 - r[i] * q.c3};
            q = m;
        }
        double got[3];
        int n = split_sign_changes(&q, 0, L, got);
        double h = L / NS, scale = fabs(k) * 10 + 1;
        int want = 0, ok = 1;
        double prev = split_eval(&q, 0);
        double seen[8];
        for (int j = 1; j <= NS && want < 8; j++) {
            double f = split_eval(&q, j * h);
            if ((prev <= 0) != (f <= 0)) seen[want++] = j * h;
            prev = f;
        }
        if (n != want && !(want == 0 && n == 2 && fabs(got[1] - got[0]) < 3 * h)) ok = 0;
        for (int i = 0; ok && i < n && i < want; i++) {
            if (!(fabs(got[i] - seen[i]) <= 2 * h) || fabs(split_eval(&q, got[i])) > 1e-9 * scale ||
                (i > 0 && got[i] < got[i - 1]))
                ok = 0;
        }
        if (!ok && bad < 3)
            printf("  sign changes: case %d L %g roots %g %g %g (dbl %d): got %d (%.12g %.12g), "
                   "scan %d\n",
                   it, L, r[0], nr > 1 ? r[1] : 0, nr > 2 ? r[2] : 0, dbl, n, got[0],
                   n > 1 ? got[1] : 0, want);
        bad += !ok;
        cases++;
        roots += n;
    }
    printf("  sign changes: %d cubics, %d roots reported\n", cases, roots);
    CHECK(bad == 0, "split_sign_changes disagrees with the scan on %d of %d cubics", bad, cases);
    /* Fixed cases: a touching root alone, a minimum just above zero, a line, a constant. */
    double got[3];
    split_cubic touch = {0.25, -1, 1, 0}; /* (s - 0.5)^2: nothing, or one point twice */
    int nt = split_sign_changes(&touch, 0, 1, got);
    CHECK(nt == 0 || (nt == 2 && fabs(got[0] - 0.5) < 1e-6 && fabs(got[1] - 0.5) < 1e-6),
          "a touching root: %d", nt);
    split_cubic above = {0.25 + 1e-3, -1, 1, 0}; /* clear of zero */
    CHECK(split_sign_changes(&above, 0, 1, got) == 0, "a minimum above zero is no sign change");
    split_cubic lin = {-0.5, 1, 0, 0};
    CHECK(split_sign_changes(&lin, 0, 1, got) == 1 && fabs(got[0] - 0.5) < 1e-12, "linear: %g",
          got[0]);
    split_cubic cst = {2, 0, 0, 0};
    CHECK(split_sign_changes(&cst, 0, 1, got) == 0, "a constant has no sign change");
}

/* |g|^2 of three cubics in Bernstein form (split_sq_bernstein) and its crossings of a value
 * (split_bernstein_crossings), against direct evaluation and a fine scan: random cubics of
 * random roots, and narrow dips, where |g|^2 passes below the value and back within 1e-4 of the
 * segment, which the gradient-opacity cuts must not miss. */
static double bern_at(const double B[7], double u) {
    double t[7];
    memcpy(t, B, sizeof t);
    for (int r = 1; r <= 6; r++)
        for (int i = 0; i <= 6 - r; i++) t[i] += u * (t[i + 1] - t[i]);
    return t[0];
}

static double sq_at(const split_cubic g[3], double s) {
    double S = 0;
    for (int k = 0; k < 3; k++) S += split_eval(&g[k], s) * split_eval(&g[k], s);
    return S;
}

static void test_bernstein_crossings(void) {
    int bad_form = 0, bad = 0, cases = 0, found = 0;
    enum { NS = 200000 };
    for (int it = 0; it < 1500; it++) {
        split_cubic g[3];
        for (int k = 0; k < 3; k++)
            g[k] = (split_cubic){urange(-3, 3), urange(-6, 6), urange(-6, 6), urange(-4, 4)};
        double a = urange(-0.5, 0.5), b = a + urange(0.1, 2), B[7];
        if (it % 3 == 0) { /* a narrow dip: |g|^2 = c^2 + k^2 (s - m)^2 near m */
            double m = urange(a + 0.1 * (b - a), b - 0.1 * (b - a)), k = urange(5, 50);
            g[0] = (split_cubic){-k * m, k, 0, 0};
            g[1] = (split_cubic){urange(0.5, 2), 0, 0, 0};
            g[2] = (split_cubic){0, 0, 0, 0};
        }
        split_sq_bernstein(g, a, b, B);
        for (int j = 0; j <= 8; j++) {
            double u = j / 8.0, want = sq_at(g, a + u * (b - a));
            if (fabs(bern_at(B, u) - want) > 1e-9 * (1 + want)) bad_form++;
        }
        double v;
        if (it % 3 == 0) { /* just above the dip's floor: two crossings 2e-5..4e-4 apart */
            double c = g[1].c0, w = urange(1e-5, 2e-4) * (b - a), k = g[0].c1;
            v = c * c + k * k * w * w;
        } else {
            v = sq_at(g, urange(a, b));
        }
        double got[12];
        int n = split_bernstein_crossings(B, 6, v, a, b, got, 12);
        double h = (b - a) / NS, prev = sq_at(g, a) - v, seen[12];
        int want = 0;
        for (int j = 1; j <= NS && want < 12; j++) {
            double f = sq_at(g, a + j * h) - v;
            if ((prev <= 0) != (f <= 0)) seen[want++] = a + j * h;
            prev = f;
        }
        int ok = n == want;
        for (int i = 0; ok && i < n; i++)
            if (!(fabs(got[i] - seen[i]) <= 2 * h) || (i > 0 && got[i] < got[i - 1])) ok = 0;
        if (!ok && bad < 3)
            printf("  bernstein crossings: case %d [%g, %g] v %g: got %d (%.9g %.9g), scan %d "
                   "(%.9g %.9g)\n",
                   it, a, b, v, n, n ? got[0] : 0, n > 1 ? got[1] : 0, want, want ? seen[0] : 0,
                   want > 1 ? seen[1] : 0);
        bad += !ok;
        cases++;
        found += n;
    }
    printf("  bernstein crossings: %d polynomials, %d crossings\n", cases, found);
    CHECK(bad_form == 0, "split_sq_bernstein differs from |g|^2 at %d points", bad_form);
    CHECK(bad == 0, "split_bernstein_crossings disagrees with the scan on %d of %d", bad, cases);
    /* A touch that does not cross, and a value outside the range. */
    split_cubic t3[3] = {{-0.5, 1, 0, 0}, {0, 0, 0, 0}, {0, 0, 0, 0}}; /* (s - 0.5)^2 */
    double B[7], got[4];
    split_sq_bernstein(t3, 0, 1, B);
    int nt = split_bernstein_crossings(B, 6, 0, 0, 1, got, 4);
    CHECK(nt == 0 || (nt == 2 && fabs(got[0] - 0.5) < 1e-6 && fabs(got[1] - 0.5) < 1e-6),
          "a touch: %d", nt);
    CHECK(split_bernstein_crossings(B, 6, 2, 0, 1, got, 4) == 0, "a value above the range");
    /* Coefficients that overflowed (alternating infinities, NaN) end, within max. */
    double inf[7] = {INFINITY, -INFINITY, INFINITY, -INFINITY, INFINITY, -INFINITY, INFINITY};
    double nan7[7] = {NAN, 1, NAN, -1, NAN, 1, NAN};
    CHECK(split_bernstein_crossings(inf, 6, 0, 0, 1, got, 4) <= 4 &&
              split_bernstein_crossings(nan7, 6, 0, 0, 1, got, 4) <= 4,
          "overflowed coefficients");
    nt = split_bernstein_crossings(B, 6, 0.04, 0, 1, got, 4);
    CHECK(nt == 2 && fabs(got[0] - 0.3) < 1e-10 && fabs(got[1] - 0.7) < 1e-10,
          "(s - 0.5)^2 = 0.04: %d (%g %g)", nt, got[0], got[1]);
}

/* The exact face values: split_lerp_value is bit for bit the cubic's constant term (the same
 * nested lerps) inside the cell, and both are a far face's value exactly; split_snap puts a
 * coordinate within 1e-9 of 0 or 1 on it and leaves others; on a face of equal corners the value is
 * theirs exactly; split_plan_make_to's plan ends on the side of the value it is given, not the
 * cubic's rounding there. */
static void test_face_values(void) {
    int bad = 0;
    for (int it = 0; it < 2000; it++) {
        float c[8];
        random_corners(c, it);
        double p[3], u[3] = {urange(-1, 1), urange(-1, 1), urange(-1, 1)};
        for (int k = 0; k < 3; k++) p[k] = urange(0, 1);
        split_cubic q;
        split_cubic_from_cell(c, p, u, &q);
        bad += split_lerp_value(c, p) != q.c0;
    }
    CHECK(bad == 0, "split_lerp_value differs from the cubic's constant term in %d cases", bad);
    /* A ray in a far face (coordinate 1 along axis a, not moving along it) whose four corners
     * are all V, the other four random: the value, and the whole cubic, are V exactly (the
     * lerps at 1 from their far end). The near end's g0 + (g1 - g0) 1 rounds a hair off V in
     * some of these (counted: the cases are not vacuous). */
    int off = 0, rounds = 0;
    for (int it = 0; it < 2000; it++) {
        int a = it % 3, bit = 1 << a;
        float c[8], V = it % 2 ? -1024.0f : 55.0f;
        random_corners(c, it);
        for (int k = 0; k < 8; k++)
            if (k & bit) c[k] = V;
        double p[3], u[3];
        for (int k = 0; k < 3; k++) p[k] = urange(0, 1), u[k] = urange(-1, 1);
        p[a] = 1, u[a] = 0;
        split_cubic q;
        split_cubic_from_cell(c, p, u, &q);
        off += q.c0 != V || q.c1 != 0 || q.c2 != 0 || q.c3 != 0 || split_lerp_value(c, p) != V;
        /* The near end's formula along axis a, after exact lerps along the others. */
        double lo[8], pw[3] = {p[0], p[1], p[2]};
        pw[a] = 0;
        for (int k = 0; k < 8; k++) lo[k] = c[k & ~bit];
        float lf[8];
        for (int k = 0; k < 8; k++) lf[k] = (float)lo[k];
        double g0 = split_lerp_value(lf, pw);
        rounds += g0 + (V - g0) * 1.0 != V;
    }
    printf("  a ray in a far face of equal corners: %d of 2000 off its value (the near end's "
           "formula: %d)\n",
           off, rounds);
    CHECK(off == 0, "a ray in a far face of equal corners: %d of 2000 cubics not exactly its value",
          off);
    CHECK(rounds > 0, "no case where the near end's formula rounds: the check above is vacuous");
    CHECK(split_snap(1e-10) == 0 && split_snap(-1e-10) == 0 && split_snap(1 - 1e-10) == 1 &&
              split_snap(1 + 1e-10) == 1 && split_snap(1e-8) == 1e-8 && split_snap(0.5) == 0.5,
          "split_snap");
    /* A face x = 1 of corners all 55 (a boundary), the far ones 10: reached a hair off x = 1 the
     * value is 55 plus or minus a hair; on it, 55. */
    float f[8] = {10, 55, 10, 55, 10, 55, 10, 55};
    double on[3] = {split_snap(1 - 3e-16), 0.3, 0.7};
    CHECK(split_lerp_value(f, on) == 55, "a face of equal corners: %.17g", split_lerp_value(f, on));
    /* The cubic 55 - (s - 1)^2 ... rising to 55 + 1e-13 at L = 1: the plan with fL = 55 ends in
     * 55's slot (55 is below), the plain one above it. */
    split_cubic r = {54, 2 + 1e-13, -1, 0};
    split_plan a, b;
    split_plan_make(&r, 1, &MS, &a);
    split_plan_make_to(&r, 1, 55, &MS, &b);
    CHECK(
        a.slot_out == slot_of(55 + 1e-13) && b.slot_out == slot_of(55) && a.slot_out != b.slot_out,
        "split_plan_make_to: slot_out %d (plain %d), want %d", b.slot_out, a.slot_out, slot_of(55));
}

int main(void) {
    setup_materials();
    test_sign_changes();
    test_bernstein_crossings();
    test_face_values();
    test_cubic_from_cell();
    test_quadratic();
    test_plan_solve_random();
    test_plan_solve_hard();
    test_seed_converged();
    test_constant_and_touching();
    test_bisect();
    test_bisect_tiny_tolerance();
    return CHECK_DONE();
}
