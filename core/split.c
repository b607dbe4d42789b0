/* split.c - split points of a cubic along a ray in a cell (see split.h). */
#include "split.h"

#include <math.h>
#include <string.h>

int split_quadratic_roots(double a, double b, double c, double lo, double hi, double r[2]) {
    double t[2];
    int n = 0;
    if (c == 0) {
        if (b != 0) t[n++] = -a / b;
    } else {
        double disc = b * b - 4 * c * a;
        if (disc >= 0) {
            /* The stable pair: q/c and a/q never subtract nearly equal numbers. */
            double sq = sqrt(disc);
            double qq = -0.5 * (b + (b >= 0 ? sq : -sq));
            if (qq != 0) {
                t[n++] = qq / c;
                t[n++] = a / qq;
            } else {
                t[n++] = 0; /* b = 0 and disc = 0: a double root at 0 */
            }
        }
    }
    int m = 0;
    for (int i = 0; i < n; i++)
        if (t[i] > lo && t[i] < hi) r[m++] = t[i];
    if (m == 2 && r[0] > r[1]) {
        double s = r[0];
        r[0] = r[1];
        r[1] = s;
    }
    if (m == 2 && r[0] == r[1]) m = 1;
    return m;
}

/* The derivative's roots in (0, L), with the common case (split_monotone) decided without a
 * square root. */
static int turning_points(const split_cubic *q, double L, double r[2]) {
    if (split_monotone(q, L)) return 0;
    return split_quadratic_roots(q->c1, 2 * q->c2, 3 * q->c3, 0, L, r);
}

static inline int plan_make(const split_cubic *q, double L, double fL, const mat_set *ms,
                            split_plan *plan) {
    double p[4], f[4], r[2];
    int nr = turning_points(q, L, r);
    int np = 0;
    p[np++] = 0;
    for (int i = 0; i < nr; i++) p[np++] = r[i];
    p[np++] = L;
    for (int i = 0; i < np; i++) f[i] = split_eval(q, p[i]);
    if (!isnan(fL)) f[np - 1] = fL;
    int n = 0, sa = mat_slot_d(ms, f[0]);
    plan->slot_in = sa;
    for (int i = 0; i + 1 < np; i++) {
        int sb = mat_slot_d(ms, f[i + 1]);
        /* Slot k -> k+1 crosses boundary k upwards; k+1 -> k crosses it downwards. */
        if (sa < sb)
            for (int k = sa; k < sb && n < SPLIT_MAX; k++)
                plan->x[n++] = (split_crossing){p[i], p[i + 1], f[i], f[i + 1], (short)k, 1};
        else
            for (int k = sa - 1; k >= sb && n < SPLIT_MAX; k--)
                plan->x[n++] = (split_crossing){p[i], p[i + 1], f[i], f[i + 1], (short)k, 0};
        sa = sb;
    }
    plan->slot_out = sa;
    plan->n = n;
    return n;
}

int split_plan_make(const split_cubic *q, double L, const mat_set *ms, split_plan *plan) {
    return plan_make(q, L, NAN, ms, plan);
}

int split_plan_make_to(const split_cubic *q, double L, double fL, const mat_set *ms,
                       split_plan *plan) {
    return plan_make(q, L, fL, ms, plan);
}

/* The root of f(s) = v in [a, b], where f is monotone and changes side of v: safeguarded
 * Newton. "Below" means f <= v (the lower slot, ranges are closed above). Converges to a few
 * ulps of the cell segment, so the result does not depend on the seed in any visible way. */
static double solve_one(const split_cubic *q, double v, const split_crossing *c, double x,
                        int *iters) {
    double a = c->a, b = c->b;
    /* The value exactly v at the bracket's "below" end (f <= v there): the root is that end,
     * exactly. An isosurface at a plateau's value, left on a cell's face, is hit on the face,
     * where Newton's tolerance put it up to 1e-7 of a cell inside, and a gradient that
     * vanishes on the face shaded it by a direction it has only off it (a random sweep: 39/255
     * against the reference, which bisects to the face). */
    if (c->up ? c->fa == v : c->fb == v) return c->up ? a : b;
    double lo = a, hi = b; /* invariant: below at lo and above at hi when up, reversed else */
    double tol = SPLIT_TOL * (b - a) + 1e-300;
    if (!(x > lo && x < hi)) {
        /* No usable seed: the cubic Hermite interpolant of the inverse function s(f) through
         * the bracket ends, with slopes 1/f'; where f' vanishes at an end (a turning point) or
         * has the wrong sign, the secant. Either way a guess inside the bracket. */
        double h = c->fb - c->fa, t = (v - c->fa) / h;
        double da = split_deriv(q, a), db = split_deriv(q, b);
        if (da * h > 0 && db * h > 0) {
            double t2 = t * t, t3 = t2 * t;
            x = (2 * t3 - 3 * t2 + 1) * a + (t3 - 2 * t2 + t) * (h / da) + (3 * t2 - 2 * t3) * b +
                (t3 - t2) * (h / db);
        } else {
            x = a + t * (b - a);
        }
        if (!(x > lo && x < hi)) x = 0.5 * (a + b);
    }
    int up = c->up != 0;
    for (int it = 0; it < 100; it++) {
        (*iters)++;
        double g = split_eval(q, x) - v;
        /* Selects, not a branch: which side the iterate falls on is a coin toss. */
        int below = (g <= 0) == up;
        lo = below ? x : lo;
        hi = below ? hi : x;
        if (g == 0) return x;
        double d = split_deriv(q, x);
        double xn = (d != 0) ? x - g / d : 0.5 * (lo + hi);
        /* Converged: the step is below tolerance (x has just become a bracket end, so this
         * must be tested before the bracket check, or a found root is thrown away). */
        if (fabs(xn - x) <= tol && xn >= lo && xn <= hi) return xn;
        if (!(xn > lo && xn < hi)) xn = 0.5 * (lo + hi);
        if (hi - lo <= tol) return xn;
        x = xn;
    }
    return x;
}

double split_root(const split_cubic *q, double v, const split_crossing *c) {
    int iters = 0;
    return solve_one(q, v, c, NAN, &iters);
}

int split_sign_changes(const split_cubic *q, double a, double b, double r[3]) {
    double p[4], f[4], t[2], lo, hi;
    split_hull(q, a, b - a, &lo, &hi);
    if (lo > 0 || hi <= 0) return 0;
    int np = 0, n = 0, iters = 0;
    p[np++] = a;
    int nt = split_quadratic_roots(q->c1, 2 * q->c2, 3 * q->c3, a, b, t);
    for (int i = 0; i < nt; i++) p[np++] = t[i];
    p[np++] = b;
    for (int i = 0; i < np; i++) f[i] = split_eval(q, p[i]);
    for (int i = 0; i + 1 < np; i++) {
        /* As solve_one's sides: "below" is f <= 0. */
        int below0 = f[i] <= 0, below1 = f[i + 1] <= 0;
        if (below0 == below1) continue;
        split_crossing c = {p[i], p[i + 1], f[i], f[i + 1], 0, (signed char)below0};
        r[n++] = solve_one(q, 0, &c, NAN, &iters);
    }
    return n;
}

int split_solve(const split_cubic *q, const mat_set *ms, const split_plan *plan,
                const double *seeds, double *s) {
    int iters = 0;
    double prev = 0;
    for (int i = 0; i < plan->n; i++) {
        const split_crossing *c = &plan->x[i];
        double seed = seeds ? seeds[i] : NAN;
        double r = solve_one(q, ms->bd[c->boundary], c, seed, &iters);
        /* Roots of neighbouring boundaries in one piece can tie within rounding: keep order. */
        if (r < prev) r = prev;
        s[i] = prev = r;
    }
    return iters;
}

typedef struct bisect_ctx {
    const split_cubic *q;
    const mat_set *ms;
    double e;
    double *s;
    int *to;
    int n, max;
} bisect_ctx;

static void bisect_rec(bisect_ctx *b, double a, int sa, double c, int sc, int depth) {
    double m = 0.5 * (a + c);
    /* Shorter than e, or no double left between the ends (e below the spacing of doubles
     * there): this interval is as fine as it gets. */
    if (c - a <= b->e || !(m > a && m < c) || depth > 200) {
        if (sa != sc && b->n < b->max) {
            b->s[b->n] = 0.5 * (a + c);
            b->to[b->n++] = sc;
        }
        return;
    }
    /* The first halving always happens (the paper samples the midpoint); below that only an
     * interval whose end samples differ is refined. */
    if (sa == sc && depth > 0) return;
    int sm = mat_slot_d(b->ms, split_eval(b->q, m));
    bisect_rec(b, a, sa, m, sm, depth + 1);
    bisect_rec(b, m, sm, c, sc, depth + 1);
}

int split_bisect(const split_cubic *q, double L, const mat_set *ms, double e, double *s, int *to,
                 int max, int *slot_in) {
    bisect_ctx b = {q, ms, e, s, to, 0, max};
    int s0 = mat_slot_d(ms, split_eval(q, 0)), s1 = mat_slot_d(ms, split_eval(q, L));
    *slot_in = s0;
    bisect_rec(&b, 0, s0, L, s1, 0);
    return b.n;
}

void split_sq_bernstein(const split_cubic g[3], double a, double b, double B[7]) {
    /* The product of two cubics' Bernstein forms: B_k = sum_{i+j=k} C(3,i) C(3,j) / C(6,k)
     * b_i b_j (each component's b from split_bernstein). */
    static const double W[7][4] = {
        {1, 0, 0, 0},       {0.5, 0.5, 0, 0}, {0.2, 0.6, 0.2, 0}, {0.05, 0.45, 0.45, 0.05},
        {0, 0.2, 0.6, 0.2}, {0, 0, 0.5, 0.5}, {0, 0, 0, 1}};
    for (int k = 0; k < 7; k++) B[k] = 0;
    for (int c = 0; c < 3; c++) {
        double e[4];
        split_bernstein(&g[c], a, b - a, e);
        for (int k = 0; k < 7; k++) {
            int i0 = k > 3 ? k - 3 : 0, i1 = k < 3 ? k : 3;
            double sum = 0;
            for (int i = i0; i <= i1; i++) sum += W[k][i] * e[i] * e[k - i];
            B[k] += sum;
        }
    }
}

/* The Bernstein polynomial B (degree n) at u in [0, 1], by de Casteljau; with L and R (both or
 * neither), also the coefficients of its two parts, on [0, u] and [u, 1]. */
static double de_casteljau(const double *B, int n, double u, double *L, double *R) {
    double t[7];
    memcpy(t, B, (size_t)(n + 1) * sizeof *t);
    if (L) L[0] = t[0], R[n] = t[n];
    for (int r = 1; r <= n; r++) {
        for (int i = 0; i <= n - r; i++) t[i] += u * (t[i + 1] - t[i]);
        if (L) L[r] = t[0], R[n - r] = t[n - r];
    }
    return t[0];
}

/* The one crossing of 0 in (0, 1) of B, whose ends lie on either side: the Illinois variant of
 * regula falsi, which keeps the bracket and converges superlinearly. */
static double bern_root(const double *B, int n, double tol) {
    double lo = 0, hi = 1, flo = B[0], fhi = B[n];
    int side = 0;
    for (int it = 0; it < 100 && hi - lo > tol; it++) {
        double u = (lo * fhi - hi * flo) / (fhi - flo);
        if (!(u > lo && u < hi)) u = 0.5 * (lo + hi);
        double f = de_casteljau(B, n, u, NULL, NULL);
        if ((f <= 0) == (flo <= 0)) {
            lo = u, flo = f;
            if (side == -1) fhi *= 0.5;
            side = -1;
        } else {
            hi = u, fhi = f;
            if (side == 1) flo *= 0.5;
            side = 1;
        }
    }
    return 0.5 * (lo + hi);
}

/* Crossings of B (minus v already) on [a, b] into r[*m..max): subdivides while the
 * coefficients change side more than once. *budget bounds the pieces looked at: finite
 * coefficients isolate their crossings in a few levels (a touch takes one piece per level),
 * but coefficients that overflowed could keep both halves undecided at every level. */
static void bern_crossings(const double *B, int n, double a, double b, double tol, int *budget,
                           double *r, int *m, int max) {
    int V = 0;
    for (int i = 0; i < n; i++) V += (B[i] <= 0) != (B[i + 1] <= 0);
    if (V == 0 || *m >= max) return;
    int ends = (B[0] <= 0) != (B[n] <= 0);
    if (V == 1) {
        r[(*m)++] = a + (b - a) * bern_root(B, n, tol / (b - a));
        return;
    }
    if (b - a <= tol || --*budget <= 0) {
        if (ends) r[(*m)++] = 0.5 * (a + b);
        return;
    }
    double L[7], R[7];
    de_casteljau(B, n, 0.5, L, R);
    double mid = 0.5 * (a + b);
    bern_crossings(L, n, a, mid, tol, budget, r, m, max);
    bern_crossings(R, n, mid, b, tol, budget, r, m, max);
}

int split_bernstein_crossings(const double *B, int n, double v, double a, double b, double *r,
                              int max) {
    double C[7];
    for (int i = 0; i <= n; i++) C[i] = B[i] - v;
    int m = 0, budget = 512;
    if (b > a) bern_crossings(C, n, a, b, 1e-12 * (b - a), &budget, r, &m, max);
    return m;
}
