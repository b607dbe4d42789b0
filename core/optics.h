/* optics.h - what the fast renderers (coherent, fixed) evaluate at a point: the optical model's
 * colour and extinction at a value, the gradient of the data, and Blinn-Phong shading.
 *
 * Gradients are those of render.h's rc_shading: central differences of the samples (one-sided
 * at the volume's faces), per world unit, interpolated trilinearly inside a cell from its 8
 * corners. optics_cell_gradients() computes a cell's 8 corner gradients from the samples around
 * it (the 4x4x4 neighbourhood) once per cell visit (the coherent path keeps a tile's recent
 * cells' in its scratch, for the next ray through them); optics_gradient() interpolates them
 * at a point of the cell. Computed on the fly, not kept in a gradient volume, which would cost
 * 6 to 12 bytes per sample (a 512^3 volume: 0.8 to 1.6 GB); a cell visit reads the
 * neighbourhood once for all the points it evaluates.
 *
 * The reference renderer (reference.c) has its own versions of all of this, by design.
 * Pure functions; thread-safe. */
#ifndef COHRAY_OPTICS_H
#define COHRAY_OPTICS_H

#include <math.h>

#include "materials.h"
#include "render.h"
#include "volume.h"

/* -ln(1 - a) for a in [0, 1): interpolated in a table of OPTICS_WTAB steps over [0, 1)
 * (relative error below 2e-8 up to a = 0.9, 2e-5 at 0.99), log1p beyond its last step. The
 * table is built once per process (thread-safe). */
#define OPTICS_WTAB 4096
const double *optics_wtab(void);

static inline double optics_w(const double *tab, double a) {
    double x = a * OPTICS_WTAB;
    int i = (int)x;
    if (i >= OPTICS_WTAB - 1 || i < 0) return -log1p(-a);
    return tab[i] + (x - i) * (tab[i + 1] - tab[i]);
}

/* Colour and extinction (per world unit) of the model at value v, in slot k (mat_slot_d(ms, v),
 * given by the caller who usually knows it), with the gradient-opacity factor gf (1: none).
 * Opacity a (per unit distance; materials: per world unit) in *opacity if not NULL. wtab: the
 * table of optics_wtab() for speed, or NULL for log1p itself. */
static inline void optics_at(const mat_set *ms, int k, double v, double gf, float rgb[3], double *w,
                             double *opacity, const double *wtab) {
    int m = ms->slot_mat[k];
    double a;
    if (m == MAT_GAP) {
        rgb[0] = rgb[1] = rgb[2] = 0;
        *w = 0;
        if (opacity) *opacity = 0;
        return;
    }
    double d = ms->from_tf ? ms->unit_distance : 1;
    if (m >= 0) {
        rgb[0] = ms->m[m].color[0], rgb[1] = ms->m[m].color[1], rgb[2] = ms->m[m].color[2];
        if (gf == 1 && !opacity) {
            *w = ms->m[m].extinction;
            return;
        }
        a = -expm1(-ms->m[m].extinction * d);
    } else {
        const mat_ramp *r = &ms->ramp[k];
        double u = (v - r->v0) * r->inv;
        u = u < 0 ? 0 : u > 1 ? 1 : u;
        /* In float, the colours' own precision, and into locals first (a store through rgb
         * might alias the ramp's colours and force them to be reloaded). */
        float uf = (float)u, c0 = r->c0[0] + (r->c1[0] - r->c0[0]) * uf;
        float c1 = r->c0[1] + (r->c1[1] - r->c0[1]) * uf;
        float c2 = r->c0[2] + (r->c1[2] - r->c0[2]) * uf;
        rgb[0] = c0, rgb[1] = c1, rgb[2] = c2;
        a = r->a0 + (r->a1 - r->a0) * u;
    }
    a *= gf;
    if (opacity) *opacity = a;
    if (a > MAT_OPACITY_MAX) a = MAT_OPACITY_MAX;
    double wd = wtab ? optics_w(wtab, a) : -log1p(-a);
    *w = d == 1 ? wd : wd / d; /* no division at the usual unit distance */
}

/* The 8 corner gradients of cell c (its corner k at c + (k&1, k>>1&1, k>>2&1)), world units. */
void optics_cell_gradients(const vol *v, const int c[3], double g[8][3]);

/* The gradient at cell-local point p in [0,1]^3 from the cell's corner gradients. */
static inline void optics_gradient(const double g[8][3], const double p[3], double out[3]) {
    double x = p[0], y = p[1], z = p[2];
    for (int k = 0; k < 3; k++) {
        double a = g[0][k] + x * (g[1][k] - g[0][k]), b = g[2][k] + x * (g[3][k] - g[2][k]);
        double c = g[4][k] + x * (g[5][k] - g[4][k]), d = g[6][k] + x * (g[7][k] - g[6][k]);
        double e = a + y * (b - a), f = c + y * (d - c);
        out[k] = e + z * (f - e);
    }
}

/* The specular power p as optics_pow takes it: p itself when a whole number in [1, 256] (the
 * usual powers), else 0. Once per frame (rc_frame.spec_ipow), not per node. */
static inline int optics_power_int(double p) {
    return p == (double)(int)p && p >= 1 && p <= 256 ? (int)p : 0;
}

/* x^p for x in [0, 1], ip = optics_power_int(p): by squaring when ip > 0, which is exact to
 * rounding and several times cheaper than pow. */
static inline double optics_pow(double x, double p, int ip) {
    if (ip > 0) {
        double r = 1, b = x;
        while (ip) {
            if (ip & 1) r *= b;
            b *= b;
            ip >>= 1;
        }
        return r;
    }
    return pow(x, p);
}

/* Blinn-Phong with a headlight along unit direction l (toward the eye): colour c shaded by the
 * gradient g into out; ip = optics_power_int(sh->power). Not clamped: light emitted above 1 (a
 * specular highlight) is light, the pixel is clamped when it is stored; a clamp here would put
 * a kink into the integrand wherever the shaded colour crosses 1. A zero gradient is lit
 * head-on. */
static inline void optics_shade(const rc_shading *sh, int ip, const double g[3], const double l[3],
                                const float c[3], float out[3]) {
    double n2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2], nl = 1;
    if (n2 > 0) nl = fabs(g[0] * l[0] + g[1] * l[1] + g[2] * l[2]) / sqrt(n2);
    if (nl > 1) nl = 1;
    /* The headlight's half vector is the light itself: n.h = n.l. */
    double spec = sh->specular > 0 ? sh->specular * optics_pow(nl, sh->power, ip) : 0;
    double lit = sh->ambient + sh->diffuse * nl;
    float r = (float)(c[0] * lit + spec), g1 = (float)(c[1] * lit + spec);
    float b = (float)(c[2] * lit + spec);
    out[0] = r, out[1] = g1, out[2] = b;
}

#endif
