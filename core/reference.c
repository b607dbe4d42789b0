/* reference.c - the exact answer, computed the slowest safe way, for tests and accuracy tables.
 *
 * Shares nothing with the fast path but the camera (the convention) and the optical model's
 * slots (materials.h, tf.h): its own clipping (the box, the clip planes and the crop box), no
 * bricks, no walker (all plane crossings along the ray are listed and merged, each interval
 * between two crossings is one cell, found from its midpoint), no cubic expansion (the value is
 * the trilinear formula evaluated at the point; the cubic is only fitted through four values to
 * find where the value turns), roots by plain bisection to full double precision, a slot per
 * piece from the value at its midpoint, no merging of segments, no early termination; its own
 * evaluation of the transfer function's ramps, of the gradient (central differences at the
 * cell's corners, trilinear) and of the shading. Double precision throughout.
 *
 * Every mode: composite (a piece in one material: e^(-w d) exactly; a piece whose colour or
 * extinction varies: the midpoint rule on N and 2N equal steps, each step's transmittance
 * exact, combined by Richardson extrapolation, N from the piece's length), MIP / MinIP (the
 * value at every piece end and turning point), average (4-point Gauss-Legendre per cell: exact
 * for the cubic), isosurface (the first crossing, by bisection). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "render_internal.h"

#define SPLIT_REF_MAX (3 * 2 * MAT_MAX + 8)
#define REF_STEPS     96      /* midpoint steps per world unit of a varying piece (at least 16) */
#define REF_TAU_STEP  0.01    /* ... and at most this optical depth per step */
#define REF_STEPS_MAX 1000000 /* a bound on one piece's steps */

typedef struct ref_ray {
    double o[3], d[3];   /* the renderer's space: origin and direction (unit unless sheared) */
    double wo[3], wd[3]; /* the world's: origin and unit direction (the same t) */
    double sp[3];
    const vol *v;
    const rc_frame *f;
} ref_ray;

/* ---- clipping ---- */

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

/* The clip planes (keep (x - p).n >= 0) and the crop box, in the world, narrow [*t0, *t1]; 0
 * when empty. The world ray and the renderer's are one ray with one parameter t. */
static int ref_cut(const ref_ray *r, const rc_clip *cl, double *t0, double *t1) {
    double a = *t0, b = *t1;
    for (int i = 0; i < cl->nplanes; i++) {
        double num = 0, den = 0;
        for (int k = 0; k < 3; k++) {
            num += (r->wo[k] - cl->point[i][k]) * cl->normal[i][k];
            den += r->wd[k] * cl->normal[i][k];
        }
        /* num + t den >= 0 */
        if (den == 0) {
            if (num < 0) return 0;
        } else if (den > 0) {
            a = fmax(a, -num / den);
        } else {
            b = fmin(b, -num / den);
        }
    }
    if (cl->crop)
        for (int k = 0; k < 3; k++) {
            if (r->wd[k] == 0) {
                if (r->wo[k] < cl->crop_lo[k] || r->wo[k] > cl->crop_hi[k]) return 0;
                continue;
            }
            double ta = (cl->crop_lo[k] - r->wo[k]) / r->wd[k];
            double tb = (cl->crop_hi[k] - r->wo[k]) / r->wd[k];
            a = fmax(a, fmin(ta, tb));
            b = fmin(b, fmax(ta, tb));
        }
    if (!(a < b)) return 0;
    *t0 = a;
    *t1 = b;
    return 1;
}

/* ---- values, gradients and the optical model ---- */

/* The cell holding the midpoint of [ta, tb], and its corners. */
static void ref_cell_at(const ref_ray *r, double ta, double tb, int c[3], double s[8]) {
    const vol *v = r->v;
    int n[3] = {v->nx, v->ny, v->nz};
    double tm = 0.5 * (ta + tb);
    for (int k = 0; k < 3; k++) {
        double p = floor((r->o[k] + tm * r->d[k]) / r->sp[k]);
        c[k] = p < 0 ? 0 : p > n[k] - 2 ? n[k] - 2 : (int)p;
    }
    for (int i = 0; i < 8; i++)
        s[i] =
            vol_at(v, vol_index(v, c[0] + (i & 1), c[1] + ((i >> 1) & 1), c[2] + ((i >> 2) & 1)));
}

/* u + x (w - u), and w itself at x = 1, where that formula rounds to a hair off w. */
static double ref_lerp(double u, double w, double x) {
    return x == 1 ? w : u + x * (w - u);
}

/* Nested lerps at local point (x, y, z), not the sum of eight weighted corners: a lerp between
 * equal values returns that value exactly, and each lerp returns its ends exactly, so a ray
 * inside a face or along an edge whose samples sit exactly on a boundary stays on it, on the
 * face's far side (a coordinate of 1) as on its near (the weighted sum rounds to a hair either
 * way; a lerp at 1 did, on a face the ray leaves through: a random sweep's isosurface at a
 * plateau's value found its edge by chance). */
static double ref_lerp3(const double s[8], double x, double y, double z) {
    double a = ref_lerp(s[0], s[1], x), b = ref_lerp(s[2], s[3], x);
    double c0 = ref_lerp(s[4], s[5], x), d = ref_lerp(s[6], s[7], x);
    double e = ref_lerp(a, b, y), g = ref_lerp(c0, d, y);
    return ref_lerp(e, g, z);
}

/* Cell-local coordinates at ray parameter t. One within 1e-9 of a face is put on it: a ray
 * enters and leaves a cell on its faces, where the rounding of the coordinate across the face
 * would give a face of equal corners (a plateau's edge, an iso-value's) a value a hair above
 * or below theirs, and a transfer function's step at that value a side by chance. */
static void ref_local(const ref_ray *r, const int c[3], double t, double l[3]) {
    for (int k = 0; k < 3; k++) {
        double u = (r->o[k] + t * r->d[k]) / r->sp[k] - c[k];
        l[k] = fabs(u) <= 1e-9 ? 0 : fabs(u - 1) <= 1e-9 ? 1 : u;
    }
}

/* The value at ray parameter t, by the trilinear formula on cell c. */
static double ref_value(const ref_ray *r, const int c[3], const double s[8], double t) {
    double l[3];
    ref_local(r, c, t, l);
    return ref_lerp3(s, l[0], l[1], l[2]);
}

/* The data's gradient at the 8 corners of cell c: central differences of the samples
 * (one-sided at the volume's faces), per world unit of the renderer's space. */
static void ref_corner_gradients(const ref_ray *r, const int c[3], double cg[3][8]) {
    const vol *v = r->v;
    int n[3] = {v->nx, v->ny, v->nz};
    for (int i = 0; i < 8; i++) {
        int p[3] = {c[0] + (i & 1), c[1] + ((i >> 1) & 1), c[2] + ((i >> 2) & 1)};
        for (int a = 0; a < 3; a++) {
            int lo[3] = {p[0], p[1], p[2]}, hi[3] = {p[0], p[1], p[2]};
            if (p[a] > 0) lo[a]--;
            if (p[a] < n[a] - 1) hi[a]++;
            double fh = vol_at(v, vol_index(v, hi[0], hi[1], hi[2]));
            double fl = vol_at(v, vol_index(v, lo[0], lo[1], lo[2]));
            cg[a][i] = (fh - fl) / ((hi[a] - lo[a]) * r->sp[a]);
        }
    }
}

/* The gradient at parameter t in cell c from its corner gradients: trilinear between them. */
static void ref_gradient_in(const ref_ray *r, const int c[3], double cg[3][8], double t,
                            double g[3]) {
    double l[3];
    ref_local(r, c, t, l);
    double x = fmin(fmax(l[0], 0), 1), y = fmin(fmax(l[1], 0), 1), z = fmin(fmax(l[2], 0), 1);
    for (int a = 0; a < 3; a++) g[a] = ref_lerp3(cg[a], x, y, z);
}

/* The data's gradient at parameter t in cell c. */
static void ref_gradient(const ref_ray *r, const int c[3], double t, double g[3]) {
    double cg[3][8];
    ref_corner_gradients(r, c, cg);
    ref_gradient_in(r, c, cg, t, g);
}

/* The piecewise-linear gradient-opacity factor, clamped. */
static double ref_gfactor(const mat_set *ms, double g) {
    if (ms->ngrad == 0) return 1;
    if (g <= ms->grad_g[0]) return ms->grad_f[0];
    for (int i = 1; i < ms->ngrad; i++)
        if (g <= ms->grad_g[i])
            return ms->grad_f[i - 1] + (ms->grad_f[i] - ms->grad_f[i - 1]) *
                                           (g - ms->grad_g[i - 1]) /
                                           (ms->grad_g[i] - ms->grad_g[i - 1]);
    return ms->grad_f[ms->ngrad - 1];
}

/* The model's colour and opacity at value v in slot k, opacity per unit distance (materials:
 * per world unit), before gradient opacity and shading. */
static void ref_model(const mat_set *ms, int k, double v, double rgb[3], double *a) {
    int m = ms->slot_mat[k];
    if (m == MAT_GAP) {
        rgb[0] = rgb[1] = rgb[2] = 0;
        *a = 0;
    } else if (m >= 0) {
        for (int q = 0; q < 3; q++) rgb[q] = ms->m[m].color[q];
        *a = 1 - exp(-ms->m[m].extinction * (ms->from_tf ? ms->unit_distance : 1));
    } else {
        const mat_ramp *rp = &ms->ramp[k];
        double u = rp->v1 > rp->v0 ? fmin(fmax((v - rp->v0) / (rp->v1 - rp->v0), 0), 1) : 0;
        for (int q = 0; q < 3; q++) rgb[q] = rp->c0[q] * (1 - u) + rp->c1[q] * u;
        *a = rp->a0 * (1 - u) + rp->a1 * u;
    }
}

/* The gradient g of the renderer's space in the world, in place: the chain rule through
 * renderer <- world (the camera's inv), g_world = inv^T g. */
static void ref_world_gradient(const rc_frame *f, double g[3]) {
    const cam *c = &f->camera;
    if (!c->mapped) return;
    double h[3] = {g[0], g[1], g[2]};
    for (int k = 0; k < 3; k++)
        g[k] = c->inv[0][k] * h[0] + c->inv[1][k] * h[1] + c->inv[2][k] * h[2];
}

/* Headlight Blinn-Phong (render.h rc_shading), not clamped; g and d in the world. */
static void ref_shade(const rc_shading *sh, const double g[3], const double d[3], double rgb[3]) {
    double gn = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    double nl = gn > 0 ? fabs(g[0] * d[0] + g[1] * d[1] + g[2] * d[2]) / gn : 1;
    nl = fmin(nl, 1);
    double spec = sh->specular > 0 ? sh->specular * pow(nl, sh->power) : 0;
    for (int q = 0; q < 3; q++) rgb[q] = rgb[q] * (sh->ambient + sh->diffuse * nl) + spec;
}

/* Colour and extinction at parameter t (value val, slot k) with gradient opacity and shading;
 * the opacity (per unit distance, at most MAT_OPACITY_MAX) in *opacity when not NULL. */
static void ref_point(const ref_ray *r, const int c[3], int k, double val, double t, double rgb[3],
                      double *w, double *opacity) {
    const rc_frame *f = r->f;
    const mat_set *ms = &f->mats;
    double a, g[3] = {0, 0, 0};
    ref_model(ms, k, val, rgb, &a);
    if (ms->ngrad || f->opt.shading.on) {
        ref_gradient(r, c, t, g);
        ref_world_gradient(f, g);
    }
    if (ms->ngrad) a *= ref_gfactor(ms, sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]));
    a = fmin(a, MAT_OPACITY_MAX);
    if (opacity) *opacity = a;
    *w = -log(1 - a) / (ms->from_tf ? ms->unit_distance : 1);
    if (f->opt.shading.on) ref_shade(&f->opt.shading, g, r->wd, rgb);
}

/* ---- pieces of a cell ---- */

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Bisection for the point in [lo, hi] where "value <= v" changes. */
static double ref_bisect(const ref_ray *r, const int c[3], const double s[8], double v, double lo,
                         double hi) {
    double flo = ref_value(r, c, s, lo), fhi = ref_value(r, c, s, hi);
    /* An end exactly at v is the crossing (the value leaves v there, the bracket says on which
     * side): bisected, it came out where the coordinates stop being put on the face (ref_local,
     * 1e-9 inside), and a gradient that vanishes on the face had a direction there. */
    if (flo == v) return lo;
    if (fhi == v) return hi;
    int below_lo = flo <= v;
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

/* ta, the points in (ta, tb) where the value along the ray turns, and tb, ascending. Where the
 * value turns: fit the cubic through 4 equally spaced values (forward differences in
 * u = (t - ta) / h) and solve its derivative, a quadratic in u. */
static int ref_turns(const ref_ray *r, const int c[3], const double s[8], double ta, double tb,
                     double pts[4]) {
    double h = (tb - ta) / 3, y[4];
    for (int i = 0; i < 4; i++) y[i] = ref_value(r, c, s, ta + i * h);
    double d1 = y[1] - y[0], d2 = y[2] - 2 * y[1] + y[0], d3 = y[3] - 3 * y[2] + 3 * y[1] - y[0];
    double qa = d3 / 2, qb = d2 - d3, qc = d1 - d2 / 2 + d3 / 3;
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
    return np;
}

/* The smallest and largest of a cell's corners: the range its trilinear value lies in. */
static void ref_corner_range(const double s[8], double *lo, double *hi) {
    *lo = *hi = s[0];
    for (int i = 1; i < 8; i++) *lo = fmin(*lo, s[i]), *hi = fmax(*hi, s[i]);
}

/* 1 when the trilinear value in the cell of corners s can cross v: some value <= v and some
 * above, i.e. min corner <= v < max corner. An iso value at a plateau's value (the cell's
 * largest corner) is never crossed, whatever a rounding hair in the evaluated value says (the
 * isosurface: a random sweep found hits at such hairs over whole plateaus). */
static int ref_crossable(const double s[8], double v) {
    double lo, hi;
    ref_corner_range(s, &lo, &hi);
    return lo <= v && v < hi;
}

/* [ta, tb] cut where the value crosses any of the nb values bd (ascending cut points in out,
 * ta and tb included). */
static int ref_cuts(const ref_ray *r, const int c[3], const double s[8], double ta, double tb,
                    const double *bd, int nb, double *out, rc_stats *st) {
    double pts[4];
    int np = ref_turns(r, c, s, ta, tb, pts), n = 0;
    out[n++] = ta;
    for (int i = 0; i + 1 < np; i++) {
        double fa = ref_value(r, c, s, pts[i]), fb = ref_value(r, c, s, pts[i + 1]);
        for (int k = 0; k < nb && n < SPLIT_REF_MAX - 1; k++)
            if ((fa <= bd[k]) != (fb <= bd[k])) {
                out[n++] = ref_bisect(r, c, s, bd[k], pts[i], pts[i + 1]);
                st->splits_computed++;
            }
    }
    out[n++] = tb;
    qsort(out, (size_t)n, sizeof *out, cmp_double);
    return n;
}

typedef struct ref_acc {
    double T, rgb[3];
} ref_acc;

/* A piece [ta, tb] in one material: exact. */
static void ref_flat(ref_acc *a, const mat_set *ms, int m, double len) {
    if (!(len > 0)) return;
    double tr = exp(-ms->m[m].extinction * len);
    for (int c = 0; c < 3; c++) a->rgb[c] += a->T * (1 - tr) * ms->m[m].color[c];
    a->T *= tr;
}

/* A varying piece [ta, tb] in slot k on n midpoint steps: its emitted light e (for unit
 * transmittance in front) and optical depth. */
static void ref_steps(const ref_ray *r, const int c[3], const double s[8], int k, double ta,
                      double tb, int n, double e[3], double *tau) {
    double h = (tb - ta) / n, T = 1;
    e[0] = e[1] = e[2] = 0;
    *tau = 0;
    for (int i = 0; i < n; i++) {
        double t = ta + (i + 0.5) * h, rgb[3], w;
        ref_point(r, c, k, ref_value(r, c, s, t), t, rgb, &w, NULL);
        double tr = exp(-w * h);
        for (int q = 0; q < 3; q++) e[q] += T * (1 - tr) * rgb[q];
        T *= tr;
        *tau += w * h;
    }
}

/* 1 - a (a: the opacity per unit distance) at parameter t of a varying piece in slot k. */
static double ref_clear(const ref_ray *r, const int c[3], const double s[8], int k, double t) {
    double rgb[3], w, a;
    ref_point(r, c, k, ref_value(r, c, s, t), t, rgb, &w, &a);
    return 1 - a;
}

/* Where the opacity nears 1, w = -ln(1 - a) has a logarithmic pole, and midpoint steps with
 * Richardson's extrapolation (which assumes a smooth integrand) lose a few per cent of the
 * layer next to it: a random transfer function with a point at opacity 1 put the reference
 * 0.3/255 off fine fixed steps. So a piece whose 1 - a, at its ends and middle, spans more than
 * REF_POLE_RATIO is halved (the half toward the pole again and again, down to the opacity's
 * cap, where w is flat), each half integrated on its own scale. */
#define REF_POLE_RATIO 4.0
#define REF_POLE_DEPTH 60
static void ref_vary_smooth_at(const ref_ray *r, const int c[3], const double s[8], int k,
                               double ta, double tb, ref_acc *a, int depth) {
    if (!(tb > ta)) return;
    double tm = 0.5 * (ta + tb);
    if (depth < REF_POLE_DEPTH && tm > ta && tm < tb) {
        double x0 = ref_clear(r, c, s, k, ta), x1 = ref_clear(r, c, s, k, tm);
        double x2 = ref_clear(r, c, s, k, tb);
        double lo = fmin(x0, fmin(x1, x2)), hi = fmax(x0, fmax(x1, x2));
        if (hi > REF_POLE_RATIO * lo) {
            ref_vary_smooth_at(r, c, s, k, ta, tm, a, depth + 1);
            ref_vary_smooth_at(r, c, s, k, tm, tb, a, depth + 1);
            return;
        }
    }
    int n = (int)ceil((tb - ta) * REF_STEPS);
    if (n < 16) n = 16;
    double e1[3], e2[3], t1, t2;
    ref_steps(r, c, s, k, ta, tb, n, e1, &t1);
    if (t1 > n * REF_TAU_STEP) {
        /* Too coarse for the extinction: a ramp or a step to an opacity near 1 (-ln(1 - a)
         * reaches 14 per unit distance) made steps of 96 per unit 2/255 off where a ray enters
         * the layer, against the coherent path and fine fixed steps, which agreed. */
        double m = ceil(t1 / REF_TAU_STEP);
        n = m < REF_STEPS_MAX ? (int)m : REF_STEPS_MAX;
        ref_steps(r, c, s, k, ta, tb, n, e1, &t1);
    }
    ref_steps(r, c, s, k, ta, tb, 2 * n, e2, &t2);
    /* The midpoint rule's error goes as the step squared: extrapolate it away. */
    double tau = (4 * t2 - t1) / 3;
    for (int q = 0; q < 3; q++) a->rgb[q] += a->T * (4 * e2[q] - e1[q]) / 3;
    a->T *= exp(-tau);
}

static void ref_vary_smooth(const ref_ray *r, const int c[3], const double s[8], int k, double ta,
                            double tb, ref_acc *a) {
    ref_vary_smooth_at(r, c, s, k, ta, tb, a, 0);
}

/* The functions of t whose sign changes are kinks of a varying piece's integrand, at parameter
 * t of cell c (corner gradients cg), the gradient g in the world: i < ngrad, |g|^2 - g_i^2
 * (the gradient-opacity factor, piecewise linear in |g|, has a kink at each g_i); with
 * shading, i = ngrad: g . d, the ray's direction (|n . l| has a kink at a silhouette). */
static double ref_kink(const ref_ray *r, const int c[3], double cg[3][8], int i, double t) {
    const mat_set *ms = &r->f->mats;
    double g[3];
    ref_gradient_in(r, c, cg, t, g);
    ref_world_gradient(r->f, g);
    if (i < ms->ngrad)
        return g[0] * g[0] + g[1] * g[1] + g[2] * g[2] - ms->grad_g[i] * ms->grad_g[i];
    return g[0] * r->wd[0] + g[1] * r->wd[1] + g[2] * r->wd[2];
}

/* A varying piece [ta, tb] in slot k. With gradient opacity or shading, the integrand has kinks
 * that the midpoint sums would smooth over (a narrow band of the factor is a bump in the
 * opacity a few steps wide; a silhouette a crease in the light): the piece is first cut at the
 * sign changes of ref_kink's functions (polynomials in t of degree 6 and 3), found on
 * REF_KINK_SCAN points per world unit (at least 64) and bisected. Two sign changes closer than
 * a scan step can be missed: a bump narrower than 1/REF_KINK_SCAN. */
#define REF_KINK_SCAN 512
static void ref_vary(const ref_ray *r, const int c[3], const double s[8], int k, double ta,
                     double tb, ref_acc *a) {
    const mat_set *ms = &r->f->mats;
    if (!(tb > ta)) return;
    int nk = ms->ngrad + (r->f->opt.shading.on ? 1 : 0);
    if (nk == 0) {
        ref_vary_smooth(r, c, s, k, ta, tb, a);
        return;
    }
    double cg[3][8];
    ref_corner_gradients(r, c, cg);
    int n = (int)ceil((tb - ta) * REF_KINK_SCAN);
    if (n < 64) n = 64;
    double h = (tb - ta) / n, from = ta, prev[MAT_MAX + 1];
    for (int i = 0; i < nk; i++) prev[i] = ref_kink(r, c, cg, i, ta);
    for (int j = 1; j <= n; j++) {
        double t = j == n ? tb : ta + j * h, cut[MAT_MAX + 1];
        int nc = 0;
        for (int i = 0; i < nk; i++) {
            double d = ref_kink(r, c, cg, i, t);
            if ((prev[i] <= 0) != (d <= 0)) {
                /* Bisect to the double's resolution. */
                double lo = ta + (j - 1) * h, hi = t;
                int below = prev[i] <= 0;
                for (int it = 0; it < 100; it++) {
                    double m = 0.5 * (lo + hi);
                    if (m <= lo || m >= hi) break;
                    if ((ref_kink(r, c, cg, i, m) <= 0) == below)
                        lo = m;
                    else
                        hi = m;
                }
                cut[nc++] = 0.5 * (lo + hi);
            }
            prev[i] = d;
        }
        if (nc > 1) qsort(cut, (size_t)nc, sizeof *cut, cmp_double);
        for (int i = 0; i < nc; i++) {
            if (cut[i] <= from) continue;
            ref_vary_smooth(r, c, s, k, from, cut[i], a);
            from = cut[i];
        }
    }
    ref_vary_smooth(r, c, s, k, from, tb, a);
}

/* ---- the modes, per cell interval ---- */

/* Composite: split where the value crosses a boundary, integrate each piece. */
static void ref_composite_cell(const ref_ray *r, double ta, double tb, ref_acc *acc, rc_stats *st) {
    const rc_frame *f = r->f;
    const mat_set *ms = &f->mats;
    int vary_all = f->opt.shading.on || ms->ngrad > 0;
    int c[3];
    double s[8], mn, mx;
    ref_cell_at(r, ta, tb, c, s);
    ref_corner_range(s, &mn, &mx);
    int k0 = mat_slot_d(ms, mn);
    if (k0 == mat_slot_d(ms, mx)) {
        int m = ms->slot_mat[k0];
        if (m == MAT_GAP) {
            st->cells_blank++;
            return;
        }
        st->cells_voxel++;
        if (m >= 0 && !vary_all)
            ref_flat(acc, ms, m, tb - ta);
        else
            ref_vary(r, c, s, k0, ta, tb, acc);
        return;
    }
    st->cells_complex++;
    double cut[SPLIT_REF_MAX];
    int n = ref_cuts(r, c, s, ta, tb, ms->bd, ms->nb, cut, st);
    for (int i = 0; i + 1 < n; i++) {
        double a = cut[i], b = cut[i + 1];
        if (!(b > a)) continue;
        int k = mat_slot_d(ms, ref_value(r, c, s, 0.5 * (a + b))), m = ms->slot_mat[k];
        st->segments++;
        if (m == MAT_GAP) continue;
        if (m >= 0 && !vary_all)
            ref_flat(acc, ms, m, b - a);
        else
            ref_vary(r, c, s, k, a, b, acc);
    }
}

/* MIP / MinIP: the extreme at the ends and turning points (sign +1 max, -1 min). */
static void ref_extreme_cell(const ref_ray *r, double ta, double tb, int sign, double *best) {
    int c[3];
    double s[8], pts[4];
    ref_cell_at(r, ta, tb, c, s);
    int np = ref_turns(r, c, s, ta, tb, pts);
    double lo, hi;
    ref_corner_range(s, &lo, &hi);
    for (int i = 0; i < np; i++) {
        /* Within the corners' range, where the trilinear value lies: rounding must not lift a
         * plateau's value a hair past a transfer function's step at that value. */
        double v = fmax(lo, fmin(hi, ref_value(r, c, s, pts[i])));
        if (sign * v > sign * *best) *best = v;
    }
}

/* Average: the integral of the value over the cell interval (4-point Gauss-Legendre: exact for
 * the cubic). */
static double ref_integral_cell(const ref_ray *r, double ta, double tb, double range[2]) {
    static const double x[4] = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563,
                                0.8611363115940526};
    static const double w[4] = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461,
                                0.3478548451374538};
    int c[3];
    double s[8], sum = 0, m = 0.5 * (ta + tb), h = 0.5 * (tb - ta);
    double lo, hi;
    ref_cell_at(r, ta, tb, c, s);
    ref_corner_range(s, &lo, &hi);
    range[0] = fmin(range[0], lo), range[1] = fmax(range[1], hi);
    for (int i = 0; i < 4; i++) sum += w[i] * ref_value(r, c, s, m + h * x[i]);
    return sum * h;
}

/* Isosurface: the first crossing of iso in the cell interval, or NaN. */
static double ref_iso_cell(const ref_ray *r, double ta, double tb, double iso, rc_stats *st) {
    int c[3];
    double s[8], pts[4];
    ref_cell_at(r, ta, tb, c, s);
    int np = ref_turns(r, c, s, ta, tb, pts);
    for (int i = 0; i + 1 < np; i++) {
        double fa = ref_value(r, c, s, pts[i]), fb = ref_value(r, c, s, pts[i + 1]);
        if ((fa <= iso) != (fb <= iso) && ref_crossable(s, iso)) {
            st->splits_computed++;
            return ref_bisect(r, c, s, iso, pts[i], pts[i + 1]);
        }
    }
    return NAN;
}

/* The model's colour c and opacity a at value v (materials: 1 - e^(-w) per world unit), as the
 * single-value modes show it: c a over the background. */
static void ref_value_pixel(const rc_frame *f, double v, float *px) {
    const float *bg = f->opt.background;
    double rgb[3], a;
    if (isnan(v)) {
        for (int q = 0; q < 4; q++) px[q] = q < 3 ? bg[q] : bg[3];
        return;
    }
    ref_model(&f->mats, mat_slot_d(&f->mats, v), v, rgb, &a);
    for (int q = 0; q < 3; q++) px[q] = (float)(rgb[q] * a + (1 - a) * bg[q]);
    px[3] = (float)(1 - (1 - a) * (1 - bg[3]));
}

/* The isosurface's colour at the hit: the model's colour at iso (white when the model is
 * empty there), shaded when shading is on; opaque. */
static void ref_iso_pixel(const ref_ray *r, double t, float *px) {
    const rc_frame *f = r->f;
    const mat_set *ms = &f->mats;
    double rgb[3] = {1, 1, 1}, a;
    if (ms->nb > 0) {
        double c0[3];
        int k = mat_slot_d(ms, f->opt.iso);
        ref_model(ms, k, f->opt.iso, c0, &a);
        if (ms->slot_mat[k] != MAT_GAP) {
            memcpy(rgb, c0, sizeof rgb);
        } else if (ms->from_tf) { /* the colour of a clear part of a transfer function */
            const mat_ramp *rp = &ms->ramp[k];
            double u =
                rp->v1 > rp->v0 ? fmin(fmax((f->opt.iso - rp->v0) / (rp->v1 - rp->v0), 0), 1) : 0;
            for (int q = 0; q < 3; q++) rgb[q] = rp->c0[q] * (1 - u) + rp->c1[q] * u;
        }
    }
    if (f->opt.shading.on) {
        int c[3];
        double s[8], g[3];
        ref_cell_at(r, t, t, c, s);
        ref_gradient(r, c, t, g);
        ref_world_gradient(f, g);
        ref_shade(&f->opt.shading, g, r->wd, rgb);
    }
    for (int q = 0; q < 3; q++) px[q] = (float)rgb[q];
    px[3] = 1;
}

void rc_reference_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st) {
    const vol *v = f->v;
    int n[3] = {v->nx, v->ny, v->nz};
    size_t cap = 0;
    double *ts = NULL;
    const float *bg = f->opt.background;
    rc_mode mode = f->opt.mode;
    double diag = 0; /* the box's diagonal: a path no longer than RC_THIN of it misses */
    for (int k = 0; k < 3; k++) {
        double e = (n[k] - 1) * (k == 0 ? v->sx : k == 1 ? v->sy : v->sz);
        diag += e * e;
    }
    double thin = RC_THIN * sqrt(diag);
    for (int j = y0; j < y1; j++)
        for (int i = 0; i < f->width; i++) {
            ref_ray r = {{0}, {0}, {0}, {0}, {v->sx, v->sy, v->sz}, v, f};
            cam_ray(&f->camera, i, j, r.o, r.d);
            cam_ray_world(&f->camera, i, j, r.wo, r.wd);
            ref_acc acc = {1, {0, 0, 0}};
            double t0, t1, best = mode == RC_MODE_MINIP ? INFINITY : -INFINITY, sum = 0;
            double range[2] = {INFINITY, -INFINITY};
            double hit = NAN;
            size_t nt = 0;
            st->rays++;
            if (!ref_clip(&r, &t0, &t1)) goto out;
            st->rays_hit++;
            if (!ref_cut(&r, &f->opt.clip, &t0, &t1) || !(t1 - t0 > thin)) goto out;
            /* Every plane crossing inside (t0, t1), then sorted: the cell intervals. */
            size_t need = (size_t)n[0] + n[1] + n[2] + 2;
            if (need > cap) {
                double *nts = realloc(ts, need * sizeof *ts);
                if (!nts) { /* out of memory: leave the pixel as background */
                    free(ts);
                    ts = NULL;
                    cap = 0;
                    goto out;
                }
                ts = nts;
                cap = need;
            }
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
            for (size_t q = 0; q + 1 < nt; q++) {
                double a = ts[q], b = ts[q + 1];
                if (!(b > a)) continue;
                switch (mode) {
                case RC_MODE_MIP:
                    ref_extreme_cell(&r, a, b, 1, &best);
                    break;
                case RC_MODE_MINIP:
                    ref_extreme_cell(&r, a, b, -1, &best);
                    break;
                case RC_MODE_AVERAGE:
                    sum += ref_integral_cell(&r, a, b, range);
                    break;
                case RC_MODE_ISO:
                    hit = ref_iso_cell(&r, a, b, f->opt.iso, st);
                    break;
                default:
                    ref_composite_cell(&r, a, b, &acc, st);
                    break;
                }
                if (mode == RC_MODE_ISO && !isnan(hit)) break;
                /* What is left to add is below T (a colour, with a specular highlight, below a
                 * few): at 1e-12 nothing the images hold, however many 1/255 steps, can change.
                 * Without it an opaque model with min_transmittance 0 integrated every step of
                 * 0.01 in optical depth through the whole volume (a random case: 105 s). */
                if (mode == RC_MODE_COMPOSITE && acc.T < 1e-12) break;
            }
        out:;
            float *px = rgba + ((size_t)j * f->width + i) * 4;
            if (f->depth) f->depth[(size_t)j * f->width + i] = (float)hit;
            switch (mode) {
            case RC_MODE_MIP:
            case RC_MODE_MINIP:
                ref_value_pixel(f, isinf(best) ? NAN : best, px);
                break;
            case RC_MODE_AVERAGE: {
                /* The mean within the corners' range of the cells crossed (ref_extreme_cell's
                 * reason: a constant path's mean must be that constant exactly). */
                double mean = nt ? sum / (t1 - t0) : NAN;
                if (range[0] <= range[1]) mean = fmax(range[0], fmin(range[1], mean));
                ref_value_pixel(f, mean, px);
                break;
            }
            case RC_MODE_ISO:
                if (isnan(hit))
                    ref_value_pixel(f, NAN, px);
                else
                    ref_iso_pixel(&r, hit, px);
                break;
            default:
                for (int c = 0; c < 3; c++) px[c] = (float)(acc.rgb[c] + acc.T * bg[c]);
                px[3] = (float)(1 - acc.T * (1 - bg[3]));
                break;
            }
        }
    free(ts);
}
