/* split.h - split points: where the value along a ray inside one cell crosses a material
 * boundary.
 *
 * Inside a cell the trilinear value along the ray is a cubic in the ray parameter s (DESIGN.md
 * "The math"). split_plan() finds the cubic's monotone pieces (between the roots of its
 * derivative) and, from the values at the piece ends alone, which boundaries are crossed, in
 * order and in which direction: the cell's "signature". No crossing means the ray sees one
 * material through the cell, exactly. split_solve() then finds each crossing's root in its
 * monotone bracket by safeguarded Newton, started from a seed when a neighbouring ray gives one
 * (the paper's reuse of split points, made exact) or from the secant otherwise.
 * split_bisect() is the paper's own method, kept for comparison: bisection of the segment with
 * trilinear values, merging samples closer than the tolerance e.
 *
 * All functions are pure (no allocation, no globals) and thread-safe. */
#ifndef COHRAY_SPLIT_H
#define COHRAY_SPLIT_H

#include <math.h>

#include "materials.h"

/* Most crossings one cell segment can hold: 3 monotone pieces x every boundary. */
#define SPLIT_MAX (3 * 2 * MAT_MAX)

typedef struct split_cubic {
    double c0, c1, c2, c3; /* f(s) = c0 + c1 s + c2 s^2 + c3 s^3 */
} split_cubic;

static inline double split_eval(const split_cubic *q, double s) {
    return (q->c0 + s * q->c1) + (s * s) * (q->c2 + s * q->c3);
}
static inline double split_deriv(const split_cubic *q, double s) {
    return q->c1 + s * (2 * q->c2 + s * 3 * q->c3);
}

/* The cubic along x(s) = p[0] + u[0] s (likewise y, z) through the cell with corners
 * c[x + 2y + 4z] (any trilinear field: samples, a gradient component); p in cell-local
 * coordinates, u per unit s. It is built the way the trilinear value is evaluated, by lerps - along
 * x, then y, then z - with polynomials in s in place of numbers, not by expanding A + Bx + ... +
 * Hxyz. Its constant term is then exactly the nested-lerp value at the entry point, and a lerp
 * between equal samples stays exactly constant: a ray in a face or along an edge whose samples sit
 * on a material boundary sees exactly the boundary value, not a rounding hair above or below it
 * (which would flip the material of the whole segment).
 * With `ends` (a constant), a coordinate exactly 1 (the ray in the cell's far face: the volume's
 * last sample plane, whose cells are the ones below it; or entering through that face) takes
 * its lerp from the far end, G1 + (G1 - G0)(p - 1), the same polynomial, whose constant term is
 * then G1 exactly: G0 + (G1 - G0) 1 rounds to a hair off G1, which decides the side of a boundary
 * that the face's samples sit on. Elsewhere, and without it, the near end's formula. */
__attribute__((always_inline)) static inline void split_cubic_lerps(const double c[8],
                                                                    const double p[3],
                                                                    const double u[3],
                                                                    split_cubic *q, int ends) {
    int xe = ends && p[0] == 1, ye = ends && p[1] == 1, ze = ends && p[2] == 1;
    double X0 = xe ? 0 : p[0], X1 = u[0], Y0 = ye ? 0 : p[1], Y1 = u[1];
    double Z0 = ze ? 0 : p[2], Z1 = u[2];
    double h[2][3]; /* per z face: the quadratic after the x and y lerps */
    for (int z = 0; z < 2; z++) {
        double g[2][2]; /* per y edge: the linear poly after the x lerp */
        for (int y = 0; y < 2; y++) {
            double lo = c[2 * y + 4 * z], hi = c[1 + 2 * y + 4 * z], d = hi - lo;
            g[y][0] = (xe ? hi : lo) + d * X0;
            g[y][1] = d * X1;
        }
        double D0 = g[1][0] - g[0][0], D1 = g[1][1] - g[0][1];
        h[z][0] = (ye ? g[1][0] : g[0][0]) + D0 * Y0;
        h[z][1] = (ye ? g[1][1] : g[0][1]) + D0 * Y1 + D1 * Y0;
        h[z][2] = D1 * Y1;
    }
    double D0 = h[1][0] - h[0][0], D1 = h[1][1] - h[0][1], D2 = h[1][2] - h[0][2];
    q->c0 = (ze ? h[1][0] : h[0][0]) + D0 * Z0;
    q->c1 = (ze ? h[1][1] : h[0][1]) + D0 * Z1 + D1 * Z0;
    q->c2 = (ze ? h[1][2] : h[0][2]) + D1 * Z1 + D2 * Z0;
    q->c3 = D2 * Z1;
}

/* A gradient component's cubic: the near end's formula (a hair at a far face decides no side
 * there, and the test at 1 was 2 % of the shaded presets' instructions). */
__attribute__((always_inline)) static inline void
split_cubic_from_cell_d(const double c[8], const double p[3], const double u[3], split_cubic *q) {
    split_cubic_lerps(c, p, u, q, 0);
}

/* The value's cubic, for float corners (the samples; widening to double is exact): exact at
 * both ends. */
__attribute__((always_inline)) static inline void
split_cubic_from_cell(const float c[8], const double p[3], const double u[3], split_cubic *q) {
    double d[8];
    for (int k = 0; k < 8; k++) d[k] = c[k];
    split_cubic_lerps(d, p, u, q, 1);
}

/* A cell-local coordinate within SPLIT_SNAP of a face of the cell, put on it. Where a ray
 * enters or leaves a cell the coordinate across that face is 0 or 1 up to the rounding of
 * p0 + t v - c; on it, the nested lerps below (and the cubic's constant term) give a face whose
 * corners are equal exactly their value: a plateau's, a transfer function's step's, an
 * iso-value's. Off it by a hair, they give that value a hair above or below, which decides a
 * step's side. 1e-9 of a cell moves the point by far less than anything the image shows. */
#define SPLIT_SNAP 1e-9
static inline double split_snap(double p) {
    return fabs(p) <= SPLIT_SNAP ? 0 : fabs(p - 1) <= SPLIT_SNAP ? 1 : p;
}

/* a + (b - a) p, and with `ends` b itself at p = 1, where the formula rounds to a hair off b
 * (a = 884.6..., b = -1024: 1 ulp above). */
__attribute__((always_inline)) static inline double split_lerp(double a, double b, double p,
                                                               int ends) {
    return ends && p == 1 ? b : a + (b - a) * p;
}

/* The trilinear value at cell-local p of corners c, by the nested lerps of
 * split_cubic_from_cell's constant term (along x, then y, then z); with `ends` (a constant)
 * each exact at both ends, so that a face whose corners are equal has their value exactly on
 * both its sides, the far one (p = 1, a snapped exit, where the cubic rounds) as well as the
 * near. */
__attribute__((always_inline)) static inline double split_lerps(const float c[8], const double p[3],
                                                                int ends) {
    double g[4];
    for (int e = 0; e < 4; e++) g[e] = split_lerp(c[2 * e], c[2 * e + 1], p[0], ends);
    double h0 = split_lerp(g[0], g[1], p[1], ends), h1 = split_lerp(g[2], g[3], p[1], ends);
    return split_lerp(h0, h1, p[2], ends);
}

/* The value on a cell's faces and at its ends (exact there), and inside it (a point off its
 * faces, where the test at 1 would only cost: 19 % of the average mode's instructions). */
static inline double split_lerp_value(const float c[8], const double p[3]) {
    return split_lerps(c, p, 1);
}
static inline double split_lerp_inside(const float c[8], const double p[3]) {
    return split_lerps(c, p, 0);
}

typedef struct split_crossing {
    double a, b;    /* monotone bracket holding the root */
    double fa, fb;  /* the cubic at a and b */
    short boundary; /* index into mat_set.bd */
    signed char up; /* 1: value rises through it (slot boundary -> boundary+1), 0: falls */
} split_crossing;

typedef struct split_plan {
    int slot_in, slot_out; /* slots at s = 0 and s = L */
    int n;                 /* crossings, in ray order */
    split_crossing x[SPLIT_MAX];
} split_plan;

/* The common case of a complex cell decided without roots: 1 when the cubic stays in one slot
 * on [0, L], with *slot that slot (the slot of f(0)); 0 when it may cross a boundary (then
 * split_plan_make decides). The cubic's Bernstein coefficients on [0, L] bound it (their convex
 * hull holds the curve); the hull is widened by a rounding margin so that "one slot" is never
 * claimed where split_plan_make would find a crossing. */
#define SPLIT_HULL_MARGIN 1e-9 /* relative to the values' magnitude and spread */
static inline int split_one_slot(const split_cubic *q, double L, const mat_set *ms, int *slot) {
    double a1 = q->c1 * L, a2 = q->c2 * (L * L), a3 = q->c3 * (L * L * L);
    double b0 = q->c0, b1 = b0 + a1 * (1.0 / 3), b2 = b1 + (a1 + a2) * (1.0 / 3);
    double b3 = b0 + a1 + a2 + a3;
    double lo = b0 < b1 ? b0 : b1, hi = b0 < b1 ? b1 : b0;
    lo = b2 < lo ? b2 : lo, hi = b2 > hi ? b2 : hi;
    lo = b3 < lo ? b3 : lo, hi = b3 > hi ? b3 : hi;
    double margin = SPLIT_HULL_MARGIN * (fabs(b0) + (hi - lo) + 1);
    lo -= margin;
    hi += margin;
    int k = 0;
    while (k < ms->nb && ms->bd[k] < lo) k++;
    if (k < ms->nb && ms->bd[k] < hi) return 0;
    *slot = k;
    return 1;
}

/* 1 when the cubic is monotone on [0, L] by the cheap test: its derivative has one strict sign
 * at both ends and at the parabola's vertex (when that lies inside). 0 says nothing: the
 * derivative's roots then decide (split_plan_make). */
static inline int split_monotone(const split_cubic *q, double L) {
    double a = q->c1, b = 2 * q->c2, c = 3 * q->c3;
    double d0 = a, d1 = a + L * (b + L * c);
    if (!((d0 > 0 && d1 > 0) || (d0 < 0 && d1 < 0))) return 0;
    if (c == 0) return 1; /* linear derivative: monotone between same-sign ends */
    double v = -b / (2 * c);
    if (!(v > 0 && v < L)) return 1;
    double dv = a + v * (b + v * c);
    return (dv > 0) == (d0 > 0) && dv != 0;
}

/* Plans the segment s in [0, L]. Returns the number of crossings (plan->n). */
int split_plan_make(const split_cubic *q, double L, const mat_set *ms, split_plan *plan);

/* The same with the value at s = L given (fL: the exact value on the face the segment leaves
 * by, split_lerp_value at the split_snap'ped exit, where the cubic's value rounds): the plan's
 * last side is fL's. */
int split_plan_make_to(const split_cubic *q, double L, double fL, const mat_set *ms,
                       split_plan *plan);

/* Newton stops when its step is below SPLIT_TOL of the root's bracket: the step just taken
 * then leaves a simple root off by about the square of that (1e-12 of the bracket), a double
 * root (tangency, where Newton is only linear) by about that. A segment length off by 1e-6 of
 * a cell changes a pixel by less than 1e-6 of the extinction: far below 1/255, and a ray holds
 * far fewer than a thousand such roots. */
#define SPLIT_TOL 1e-6

/* The root of q = v in crossing c's bracket, unseeded: what split_solve finds for it. */
double split_root(const split_cubic *q, double v, const split_crossing *c);

/* Solves every crossing of `plan`: s[i] is the root of crossing i, ascending. seeds (NULL: none)
 * holds one starting guess per crossing. Returns the Newton iterations spent. */
int split_solve(const split_cubic *q, const mat_set *ms, const split_plan *plan,
                const double *seeds, double *s);

/* The paper's bisection splitting on [0, L] with merge tolerance e (> 0): samples at the ends
 * and midpoints, an interval whose ends lie in different slots is halved until shorter than e
 * and split at its midpoint. Fills s[] (ascending) and to[] (the slot after each split), sets
 * *slot_in; returns the number of splits (at most max). Misses crossings that re-cross inside
 * one sampled interval: that is the paper's method's error, and why it is only a comparison. */
int split_bisect(const split_cubic *q, double L, const mat_set *ms, double e, double *s, int *to,
                 int max, int *slot_in);

/* The Bernstein coefficients of cubic q on [a, a + h]: b[0] = q(a), b[3] = q(a + h). */
static inline void split_bernstein(const split_cubic *q, double a, double h, double b[4]) {
    double d0 = split_eval(q, a), d1 = split_deriv(q, a) * h;
    double d2 = (q->c2 + 3 * q->c3 * a) * h * h, d3 = q->c3 * h * h * h;
    b[0] = d0, b[1] = d0 + d1 / 3, b[2] = d0 + (2 * d1 + d2) / 3, b[3] = d0 + d1 + d2 + d3;
}

/* The Bernstein hull of cubic q on [a, a + h]: the curve lies in [*lo, *hi] there (up to
 * rounding). */
static inline void split_hull(const split_cubic *q, double a, double h, double *lo, double *hi) {
    double b[4];
    split_bernstein(q, a, h, b);
    double b0 = b[0], b1 = b[1], b2 = b[2], b3 = b[3];
    double l01 = b0 < b1 ? b0 : b1, l23 = b2 < b3 ? b2 : b3;
    double h01 = b0 < b1 ? b1 : b0, h23 = b2 < b3 ? b3 : b2;
    *lo = l01 < l23 ? l01 : l23, *hi = h01 < h23 ? h23 : h01;
}

/* Where cubic q changes sign in (a, b), ascending: the roots of its monotone pieces whose ends
 * lie on different sides of 0 ("below" is <= 0, as in split_solve), none at once when the hull
 * on [a, b] keeps to one side. A touching (double) root whose minimum rounds to the other side
 * shows as two roots at one point. Returns how many (0..3). */
int split_sign_changes(const split_cubic *q, double a, double b, double r[3]);

/* |g(s)|^2 = sum_k g[k](s)^2, a polynomial of degree 6, as its Bernstein coefficients on
 * [a, b] (B[0] = |g(a)|^2, B[6] = |g(b)|^2; the curve lies within their hull). */
void split_sq_bernstein(const split_cubic g[3], double a, double b, double B[7]);

/* Where the polynomial of degree n (<= 6) with Bernstein coefficients B on [a, b] crosses v,
 * ascending, at most max of them: Bernstein subdivision isolates each crossing (a piece whose
 * coefficients minus v change sign once holds exactly one), then it is refined to 1e-12 of
 * b - a. "Below" is <= v. A touch that does not cross is not a crossing; two crossings closer
 * than 1e-12 of b - a may show as neither. Returns how many. */
int split_bernstein_crossings(const double *B, int n, double v, double a, double b, double *r,
                              int max);

/* Roots of a + b s + c s^2 in the open interval (lo, hi), ascending. Returns how many (0..2). */
int split_quadratic_roots(double a, double b, double c, double lo, double hi, double r[2]);

#endif
