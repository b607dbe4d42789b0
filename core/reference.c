/* reference.c - the exact answer, computed the slowest safe way, for tests and accuracy tables.
 *
 * Shares nothing with the fast path but the camera (the convention) and the materials: its own
 * clipping, no bricks, no walker (all plane crossings along the ray are listed and merged, each
 * interval between two crossings is one cell, found from its midpoint), no cubic expansion (the
 * value is the trilinear formula evaluated at the point; the cubic is only fitted through four
 * values to find where the value turns), roots by plain bisection to full double precision, a
 * material per piece from the value at its midpoint, and no merging of segments, no early
 * termination. Double precision throughout. */
#include <math.h>
#include <stdlib.h>

#include "render_internal.h"

#define SPLIT_REF_MAX (3 * 2 * MAT_MAX)

typedef struct ref_ray {
    double o[3], d[3]; /* world origin and unit direction */
    double sp[3];
    const vol *v;
} ref_ray;

static int ref_clip(const ref_ray *r, double *t0, double *t1) {
    int n[3] = {r->v->nx, r->v->ny, r->v->nz};
    double a = 0, b = INFINITY;
    for (int k = 0; k < 3; k++) {
        double hi = (n[k] - 1) * r->sp[k];
        if (r->d[k] == 0) {
            if (r->o[k] < 0 || r->o[k] > hi) return 0;
            continue;
        }
        double ta = (0 - r->o[k]) / r->d[k], tb = (hi - r->o[k]) / r->d[k];
        if (ta > tb) {
            double s = ta;
            ta = tb;
            tb = s;
        }
        a = fmax(a, ta);
        b = fmin(b, tb);
    }
    if (!(a < b)) return 0;
    *t0 = a;
    *t1 = b;
    return 1;
}

/* The value at ray parameter t, by the trilinear formula on cell (ci, cj, ck). */
static double ref_value(const ref_ray *r, const int c[3], const double s[8], double t) {
    double l[3];
    for (int k = 0; k < 3; k++) l[k] = (r->o[k] + t * r->d[k]) / r->sp[k] - c[k];
    double x = l[0], y = l[1], z = l[2];
    /* Nested lerps, not the sum of eight weighted corners: a lerp between equal values returns
     * that value exactly, so a ray inside a face or along an edge whose samples sit exactly on
     * a material boundary stays on it (the weighted sum rounds to a hair above or below). */
    double a = s[0] + x * (s[1] - s[0]), b = s[2] + x * (s[3] - s[2]);
    double c0 = s[4] + x * (s[5] - s[4]), d = s[6] + x * (s[7] - s[6]);
    double e = a + y * (b - a), g = c0 + y * (d - c0);
    return e + z * (g - e);
}

typedef struct ref_acc {
    double T, rgb[3];
} ref_acc;

static void ref_segment(ref_acc *a, const mat_set *ms, int m, double len) {
    if (m < 0 || !(len > 0)) return;
    double tr = exp(-ms->m[m].extinction * len);
    for (int c = 0; c < 3; c++) a->rgb[c] += a->T * (1 - tr) * ms->m[m].color[c];
    a->T *= tr;
}

/* Bisection for the point in [lo, hi] where "value <= v" changes. */
static double ref_bisect(const ref_ray *r, const int c[3], const double s[8], double v, double lo,
                         double hi) {
    int below_lo = ref_value(r, c, s, lo) <= v;
    for (int it = 0; it < 200 && hi - lo > 0; it++) {
        double m = 0.5 * (lo + hi);
        if (m <= lo || m >= hi) break;
        if ((ref_value(r, c, s, m) <= v) == below_lo)
            lo = m;
        else
            hi = m;
    }
    return 0.5 * (lo + hi);
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* One cell interval [ta, tb]: split where the value crosses a boundary, integrate the pieces. */
static void ref_cell(const ref_ray *r, const mat_set *ms, double ta, double tb, ref_acc *acc,
                     rc_stats *st) {
    const vol *v = r->v;
    int n[3] = {v->nx, v->ny, v->nz}, c[3];
    double tm = 0.5 * (ta + tb);
    for (int k = 0; k < 3; k++) {
        double p = floor((r->o[k] + tm * r->d[k]) / r->sp[k]);
        c[k] = p < 0 ? 0 : p > n[k] - 2 ? n[k] - 2 : (int)p;
    }
    double s[8], mn = INFINITY, mx = -INFINITY;
    for (int i = 0; i < 8; i++) {
        size_t idx = vol_index(v, c[0] + (i & 1), c[1] + ((i >> 1) & 1), c[2] + ((i >> 2) & 1));
        s[i] = vol_at(v, idx);
        mn = fmin(mn, s[i]);
        mx = fmax(mx, s[i]);
    }
    if (mat_slot_d(ms, mn) == mat_slot_d(ms, mx)) {
        int m = ms->slot_mat[mat_slot_d(ms, mn)];
        if (m < 0)
            st->cells_blank++;
        else
            st->cells_voxel++;
        ref_segment(acc, ms, m, tb - ta);
        return;
    }
    st->cells_complex++;
    /* Where the value turns: fit the cubic through 4 equally spaced values (forward
     * differences in u = (t - ta) / h) and solve its derivative, a quadratic in u. */
    double h = (tb - ta) / 3, y[4];
    for (int i = 0; i < 4; i++) y[i] = ref_value(r, c, s, ta + i * h);
    double d1 = y[1] - y[0], d2 = y[2] - 2 * y[1] + y[0], d3 = y[3] - 3 * y[2] + 3 * y[1] - y[0];
    double qa = d3 / 2, qb = d2 - d3, qc = d1 - d2 / 2 + d3 / 3;
    double pts[64];
    int np = 0;
    pts[np++] = ta;
    /* Roots of qa u^2 + qb u + qc by the cancellation-free pair (q/qa, qc/q): when qa is
     * rounding noise (the cubic is really a quadratic or less), the textbook formula divides
     * noise by noise. */
    double disc = qb * qb - 4 * qa * qc, u[2];
    int nu = 0;
    if (qa != 0 && disc >= 0) {
        double q = -0.5 * (qb + copysign(sqrt(disc), qb));
        if (q != 0) u[nu++] = q / qa, u[nu++] = qc / q;
    } else if (qa == 0 && qb != 0) {
        u[nu++] = -qc / qb;
    }
    for (int i = 0; i < nu; i++)
        if (u[i] > 0 && u[i] < 3) pts[np++] = ta + u[i] * h;
    pts[np++] = tb;
    qsort(pts, (size_t)np, sizeof *pts, cmp_double);
    /* Split points: every boundary whose side differs between the ends of a monotone piece. */
    double sp[SPLIT_REF_MAX];
    int ns = 0;
    for (int i = 0; i + 1 < np; i++) {
        double fa = ref_value(r, c, s, pts[i]), fb = ref_value(r, c, s, pts[i + 1]);
        for (int k = 0; k < ms->nb && ns < SPLIT_REF_MAX; k++) {
            double b = ms->bd[k];
            if ((fa <= b) != (fb <= b)) {
                sp[ns++] = ref_bisect(r, c, s, b, pts[i], pts[i + 1]);
                st->splits_computed++;
            }
        }
    }
    // cppcheck-suppress uninitvar ; sp[0..ns) is written above, qsort reads no more
    qsort(sp, (size_t)ns, sizeof *sp, cmp_double);
    double prev = ta;
    for (int i = 0; i <= ns; i++) {
        double next = i < ns ? sp[i] : tb;
        if (next > prev) {
            double val = ref_value(r, c, s, 0.5 * (prev + next));
            ref_segment(acc, ms, mat_of(ms, val), next - prev);
            st->segments++;
        }
        prev = next > prev ? next : prev;
    }
}

void rc_reference_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st) {
    const vol *v = f->v;
    int n[3] = {v->nx, v->ny, v->nz};
    size_t cap = 0;
    double *ts = NULL;
    for (int j = y0; j < y1; j++)
        for (int i = 0; i < f->width; i++) {
            ref_ray r = {{0}, {0}, {v->sx, v->sy, v->sz}, v};
            cam_ray(&f->camera, i, j, r.o, r.d);
            ref_acc acc = {1, {0, 0, 0}};
            double t0, t1;
            st->rays++;
            if (ref_clip(&r, &t0, &t1)) {
                st->rays_hit++;
                /* Every plane crossing inside (t0, t1), then sorted: the cell intervals. */
                size_t need = (size_t)n[0] + n[1] + n[2] + 2;
                if (need > cap) {
                    double *nt = realloc(ts, need * sizeof *ts);
                    if (!nt) { /* out of memory: leave the pixel as background */
                        free(ts);
                        ts = NULL;
                        cap = 0;
                        goto out;
                    }
                    ts = nt;
                    cap = need;
                }
                size_t nt = 0;
                ts[nt++] = t0;
                for (int k = 0; k < 3; k++) {
                    if (r.d[k] == 0) continue;
                    for (int m = 0; m < n[k]; m++) {
                        double t = (m * r.sp[k] - r.o[k]) / r.d[k];
                        if (t > t0 && t < t1) ts[nt++] = t;
                    }
                }
                ts[nt++] = t1;
                qsort(ts, nt, sizeof *ts, cmp_double);
                for (size_t q = 0; q + 1 < nt; q++)
                    if (ts[q + 1] > ts[q]) ref_cell(&r, &f->mats, ts[q], ts[q + 1], &acc, st);
            }
        out:;
            float *px = rgba + ((size_t)j * f->width + i) * 4;
            const float *bg = f->opt.background;
            for (int c = 0; c < 3; c++) px[c] = (float)(acc.rgb[c] + acc.T * bg[c]);
            px[3] = (float)(1 - acc.T * (1 - bg[3]));
        }
    free(ts);
}
