/* walk.h - incremental plane-family traversal of a grid along a ray (the paper's section 2).
 *
 * The ray is taken in grid units: P(t) = P0 + t V per axis, with sample i at coordinate i. The
 * crossings of one plane family are t_m = m * invV + phase (phase = -P0 * invV), so the next
 * crossing is the last one plus the constant |invV| (an addition per step: the paper's
 * "additions only" along a ray). (Across parallel rays the phase also differs by a constant, but
 * render.c computes each ray from the camera formula instead: summed increments drift in the
 * last bits, which matters for rays lying exactly in a sample plane.) The same walker runs on cells
 * (scale 1) and on bricks (scale VOL_BRICK): it visits the grid units between [t, t_end] in order,
 * each once, with the parameter interval the ray spends in it. Zero-length visits (a ray through an
 * edge) are possible and harmless.
 *
 * Header-only (static inline): the renderers' innermost loop. State is per ray. */
#ifndef COHRAY_WALK_H
#define COHRAY_WALK_H

#include <math.h>

/* |V| below this is treated as zero: the ray moves less than 1e-12 units per world unit, so its
 * coordinate on that axis is constant for all practical t, and 1/V would overflow. */
#define WALK_TINY 1e-12

/* floor() for values well inside int range, without a libm call (baseline x86-64 has no
 * rounding instruction): the walker is only started at points inside the clipped box. */
static inline int walk_floor(double x) {
    int i = (int)x;
    return i - (x < (double)i);
}

typedef struct walk_ray {
    double p0[3];    /* origin in grid units */
    double v[3];     /* direction in grid units per world unit (0 when |V| < WALK_TINY) */
    double inv[3];   /* 1/v, or 0 when v = 0 */
    double phase[3]; /* -p0 * inv */
} walk_ray;

static inline void walk_ray_set(walk_ray *r, const double org[3], const double dir[3],
                                const double spacing[3]) {
    for (int k = 0; k < 3; k++) {
        r->p0[k] = org[k] / spacing[k];
        double v = dir[k] / spacing[k];
        if (fabs(v) < WALK_TINY) v = 0;
        r->v[k] = v;
        r->inv[k] = v != 0 ? 1.0 / v : 0;
        r->phase[k] = -r->p0[k] * r->inv[k];
    }
}

typedef struct walk {
    int c[3];     /* current unit (cell or brick) */
    int step[3];  /* -1, 0, +1 */
    int lim[3];   /* the walk ends when c[k] would pass this (exclusive) */
    double tn[3]; /* parameter of the next crossing per axis (INFINITY when v = 0) */
    double dt[3]; /* |scale * inv| */
    double t;     /* parameter where the current unit starts */
} walk;

/* Starts a walk at parameter t in unit c (known to hold P(t), up to rounding) over units of
 * `scale` grid units, restricted to units [lo[k], hi[k]] per axis (inclusive). */
__attribute__((always_inline)) static inline void walk_start(walk *w, const walk_ray *r, double t,
                                                             double scale, const int c[3],
                                                             const int lo[3], const int hi[3]) {
    w->t = t;
    for (int k = 0; k < 3; k++) {
        w->c[k] = c[k];
        if (r->v[k] > 0) {
            w->step[k] = 1;
            w->lim[k] = hi[k] + 1;
            w->tn[k] = (c[k] + 1) * scale * r->inv[k] + r->phase[k];
            w->dt[k] = scale * r->inv[k];
        } else if (r->v[k] < 0) {
            w->step[k] = -1;
            w->lim[k] = lo[k] - 1;
            w->tn[k] = c[k] * scale * r->inv[k] + r->phase[k];
            w->dt[k] = -scale * r->inv[k];
        } else {
            w->step[k] = 0;
            w->lim[k] = 0x7fffffff;
            w->tn[k] = INFINITY;
            w->dt[k] = 0;
        }
    }
}

/* Starts a walk at parameter t over units of `scale` grid units, restricted to units
 * [lo[k], hi[k]] per axis (inclusive). The unit holding P(t) is found by floor, clamped into the
 * range, so entry points on a face land in the unit the ray is going into. */
__attribute__((always_inline)) static inline void
walk_begin(walk *w, const walk_ray *r, double t, double scale, const int lo[3], const int hi[3]) {
    int c[3];
    for (int k = 0; k < 3; k++) {
        double p = (r->p0[k] + t * r->v[k]) * (1.0 / scale);
        /* Clamp before converting: a point far outside must not overflow the int. */
        p = p < lo[k] - 1.0 ? lo[k] - 1.0 : p > hi[k] + 1.0 ? hi[k] + 1.0 : p;
        int f = walk_floor(p);
        c[k] = f < lo[k] ? lo[k] : f > hi[k] ? hi[k] : f;
        /* On a plane and moving down: the unit below is the one entered. */
        if (r->v[k] < 0 && c[k] > lo[k] && (double)c[k] == p) c[k]--;
    }
    walk_start(w, r, t, scale, c, lo, hi);
}

/* Of three axes' next crossings, the axis crossed first (ties to the lower axis, but 2 for
 * t0 <= t1, t2 < t0): the one choice every walk makes, array or locals. */
static inline int walk_pick(double t0, double t1, double t2) {
    return t0 <= t1 ? (t0 <= t2 ? 0 : 2) : (t1 <= t2 ? 1 : 2);
}

/* The axis whose plane the ray crosses next. */
static inline int walk_axis(const walk *w) {
    return walk_pick(w->tn[0], w->tn[1], w->tn[2]);
}

/* Moves to the next unit along `axis` (from walk_axis), whose crossing ends the current one.
 * Returns 0 when that leaves the range. */
__attribute__((always_inline)) static inline int walk_next(walk *w, int axis) {
    w->t = w->tn[axis];
    w->tn[axis] += w->dt[axis];
    w->c[axis] += w->step[axis];
    return w->c[axis] != w->lim[axis];
}

/* ---- a walk held in locals ----
 *
 * walk's arrays are indexed by the axis crossed, a value known only at run time, so a compiler
 * keeps them in memory: a store and a reload on every step's critical path. The hottest loops
 * copy a started walk into three walk_ax, one per axis, which stay in registers; they pick the
 * axis by walk_pick() as walk_axis() does and step as walk_next() does, with the same arithmetic,
 * so the units and parameters are the same. */
typedef struct walk_ax {
    double tn, dt; /* as walk.tn[k], walk.dt[k] */
    int c, step, lim;
} walk_ax;

static inline walk_ax walk_ax_of(const walk *w, int k) {
    return (walk_ax){w->tn[k], w->dt[k], w->c[k], w->step[k], w->lim[k]};
}

/* Steps along axis a (walk_pick's): *t becomes the crossing; 0 when that leaves the range. */
__attribute__((always_inline)) static inline int walk_ax_next(walk_ax *a, double *t) {
    *t = a->tn;
    a->tn += a->dt;
    a->c += a->step;
    return a->c != a->lim;
}

/* Where the ray leaves the cube of units within Chebyshev distance d - 1 of unit c (units of
 * `scale` grid units): per axis, the far face of that cube in the ray's direction. A leap over
 * units known to be of one kind to that distance (classes.h's brick distances). */
static inline double walk_leap_exit(const walk_ray *r, const int c[3], int d, double scale) {
    double t = INFINITY;
    for (int k = 0; k < 3; k++) {
        if (r->v[k] == 0) continue;
        int face = r->v[k] > 0 ? c[k] + d : c[k] - d + 1;
        double tk = face * scale * r->inv[k] + r->phase[k];
        if (tk < t) t = tk;
    }
    return t;
}

#endif
