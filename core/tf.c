/* tf.c - transfer functions into slots (see tf.h). */
#include "tf.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

/* Points ascending in value, each finite; the message names the function and the point. */
static int check_points(const double *v, int n, const char *what, char err[256]) {
    if (n < 1 || n > MAT_MAX) {
        snprintf(err, 256, "transfer_function.%s: need 1 to %d control points, got %d", what,
                 MAT_MAX, n);
        return -1;
    }
    for (int i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            snprintf(err, 256, "transfer_function.%s[%d]: the value must be finite", what, i);
            return -1;
        }
        if (i > 0 && v[i] < v[i - 1]) {
            snprintf(err, 256, "transfer_function.%s[%d]: values must not decrease (%g after %g)",
                     what, i, v[i], v[i - 1]);
            return -1;
        }
        /* Three points at one value would make a step with no meaning for the middle one. */
        if (i > 1 && v[i] == v[i - 2]) {
            snprintf(err, 256, "transfer_function.%s[%d]: at most two points at one value (%g)",
                     what, i, v[i]);
            return -1;
        }
    }
    return 0;
}

/* Piecewise-linear f through (x[i], y[i]) at v, clamped; at a step, the value from above (the
 * last point at v). */
static double pl_right(const double *x, const double *y, int n, double v) {
    if (v >= x[n - 1]) return y[n - 1];
    if (v < x[0]) return y[0];
    for (int i = n - 1; i > 0; i--)
        if (x[i - 1] <= v) {
            if (x[i - 1] == v) return y[i - 1]; /* the last point at v (x[i] > v) */
            return y[i - 1] + (y[i] - y[i - 1]) * (v - x[i - 1]) / (x[i] - x[i - 1]);
        }
    return y[0];
}

/* The limit from below at a control value: the first point at that value. */
static double pl_left(const double *x, const double *y, int n, double v) {
    if (v <= x[0]) return y[0];
    for (int i = 1; i < n; i++)
        if (x[i] >= v) {
            if (x[i] == v) return y[i]; /* the first point at v */
            return y[i - 1] + (y[i] - y[i - 1]) * (v - x[i - 1]) / (x[i] - x[i - 1]);
        }
    return y[n - 1];
}

static double opacity_at(const tf_desc *t, double v, int side) {
    return side < 0 ? pl_left(t->opacity_v, t->opacity, t->nopacity, v)
                    : pl_right(t->opacity_v, t->opacity, t->nopacity, v);
}

static float color_at(const tf_desc *t, int c, double v, int side) {
    double y[MAT_MAX];
    for (int i = 0; i < t->ncolor; i++) y[i] = t->color[i][c];
    return (float)(side < 0 ? pl_left(t->color_v, y, t->ncolor, v)
                            : pl_right(t->color_v, y, t->ncolor, v));
}

/* Largest float <= d (the float boundaries, as materials.c keeps them). */
static float float_down(double d) {
    float f = (float)d;
    if ((double)f > d) f = nextafterf(f, -INFINITY);
    return f;
}

int tf_build(mat_set *ms, const tf_desc *t, char err[256]) {
    if (check_points(t->color_v, t->ncolor, "color", err) ||
        check_points(t->opacity_v, t->nopacity, "opacity", err))
        return -1;
    for (int i = 0; i < t->ncolor; i++)
        for (int c = 0; c < 3; c++)
            if (!(t->color[i][c] >= 0 && t->color[i][c] <= 1)) {
                snprintf(err, 256, "transfer_function.color[%d]: r, g, b must be in [0, 1]", i);
                return -1;
            }
    for (int i = 0; i < t->nopacity; i++)
        if (!(t->opacity[i] >= 0 && t->opacity[i] <= 1)) {
            snprintf(err, 256, "transfer_function.opacity[%d]: the opacity must be in [0, 1]", i);
            return -1;
        }
    if (!(isfinite(t->unit_distance) && t->unit_distance > 0)) {
        snprintf(err, 256, "transfer_function.unit_distance must be finite and > 0");
        return -1;
    }
    if (t->ngrad) {
        if (t->ngrad < 0 || t->ngrad > MAT_MAX) {
            snprintf(err, 256, "gradient_opacity: need 1 to %d control points", MAT_MAX);
            return -1;
        }
        for (int i = 0; i < t->ngrad; i++) {
            if (!(isfinite(t->grad_g[i]) && t->grad_g[i] >= 0) ||
                (i > 0 && t->grad_g[i] <= t->grad_g[i - 1])) {
                snprintf(err, 256,
                         "gradient_opacity[%d]: gradient magnitudes must be >= 0 and increase", i);
                return -1;
            }
            if (!(t->grad_f[i] >= 0 && t->grad_f[i] <= 1)) {
                snprintf(err, 256, "gradient_opacity[%d]: the factor must be in [0, 1]", i);
                return -1;
            }
        }
    }
    memset(ms, 0, sizeof *ms);
    ms->from_tf = 1;
    ms->unit_distance = t->unit_distance;
    /* Boundaries: the union of both functions' control values. */
    double all[2 * MAT_MAX];
    int na = 0;
    for (int i = 0; i < t->ncolor; i++) all[na++] = t->color_v[i];
    for (int i = 0; i < t->nopacity; i++) all[na++] = t->opacity_v[i];
    for (int i = 1; i < na; i++) /* insertion sort: na <= 64 */
        for (int j = i; j > 0 && all[j] < all[j - 1]; j--) {
            double s = all[j];
            all[j] = all[j - 1];
            all[j - 1] = s;
        }
    for (int i = 0; i < na; i++)
        if (ms->nb == 0 || all[i] != ms->bd[ms->nb - 1]) ms->bd[ms->nb++] = all[i];
    if (ms->nb < 1) { /* cannot happen: each function has a point */
        snprintf(err, 256, "transfer_function: no control points");
        return -1;
    }
    for (int k = 0; k < ms->nb; k++) ms->b[k] = float_down(ms->bd[k]);
    /* Slot k holds (bd[k-1], bd[k]]; the outer two reach to -inf and +inf (the functions are
     * clamped there). Its ends: from above at bd[k-1], from below at bd[k]. */
    int nb = ms->nb;
    for (int k = 0; k <= nb; k++) {
        double lo = ms->bd[k > 0 ? k - 1 : 0];
        double hi = ms->bd[k < nb ? k : nb - 1];
        int outer = k == 0 || k == ms->nb;
        mat_ramp r;
        r.v0 = lo, r.v1 = hi;
        r.inv = mat_ramp_inv(lo, hi);
        r.a0 = outer ? opacity_at(t, lo, k == 0 ? -1 : 1) : opacity_at(t, lo, 1);
        r.a1 = outer ? r.a0 : opacity_at(t, hi, -1);
        for (int c = 0; c < 3; c++) {
            r.c0[c] = outer ? color_at(t, c, lo, k == 0 ? -1 : 1) : color_at(t, c, lo, 1);
            r.c1[c] = outer ? r.c0[c] : color_at(t, c, hi, -1);
        }
        int flat = r.a0 == r.a1 && r.c0[0] == r.c1[0] && r.c0[1] == r.c1[1] && r.c0[2] == r.c1[2];
        /* Opacity 0 throughout is a gap whatever the colour does there (materials.h): nothing
         * is emitted or absorbed, and empty-space skipping must see it as blank. */
        if (r.a0 == 0 && r.a1 == 0) {
            ms->slot_mat[k] = MAT_GAP;
        } else if (flat) {
            /* A material, integrated in closed form; its extinction the way materials.c takes
             * an opacity per unit length, scaled to the unit distance. */
            mat *m = &ms->m[ms->n];
            m->lo = k == 0 ? -DBL_MAX : lo;
            m->hi = k == ms->nb ? DBL_MAX : hi;
            memcpy(m->color, r.c0, sizeof m->color);
            m->extinction =
                mat_extinction_from_opacity(r.a0 < MAT_OPACITY_MAX ? r.a0 : MAT_OPACITY_MAX) /
                t->unit_distance;
            ms->slot_mat[k] = (signed char)ms->n++;
        } else {
            ms->slot_mat[k] = MAT_RAMP;
        }
        ms->ramp[k] = r;
    }
    ms->ngrad = t->ngrad;
    memcpy(ms->grad_g, t->grad_g, sizeof ms->grad_g);
    memcpy(ms->grad_f, t->grad_f, sizeof ms->grad_f);
    return 0;
}

void tf_eval(const mat_set *ms, double v, float rgb[3], double *opacity, double *extinction) {
    int k = mat_slot_d(ms, v), m = ms->slot_mat[k];
    if (m == MAT_GAP) {
        rgb[0] = rgb[1] = rgb[2] = 0;
        *opacity = *extinction = 0;
        return;
    }
    if (m >= 0) {
        memcpy(rgb, ms->m[m].color, 3 * sizeof(float));
        *extinction = ms->m[m].extinction;
        *opacity = ms->from_tf ? -expm1(-*extinction * ms->unit_distance) : -expm1(-*extinction);
        return;
    }
    const mat_ramp *r = &ms->ramp[k];
    double u = r->v1 > r->v0 ? (v - r->v0) / (r->v1 - r->v0) : 0;
    u = u < 0 ? 0 : u > 1 ? 1 : u;
    for (int c = 0; c < 3; c++) rgb[c] = (float)(r->c0[c] + (r->c1[c] - r->c0[c]) * u);
    *opacity = r->a0 + (r->a1 - r->a0) * u;
    double a = *opacity < MAT_OPACITY_MAX ? *opacity : MAT_OPACITY_MAX;
    *extinction = -log1p(-a) / ms->unit_distance;
}

double tf_gradient_factor(const mat_set *ms, double g) {
    if (ms->ngrad == 0) return 1;
    return pl_right(ms->grad_g, ms->grad_f, ms->ngrad, g); /* magnitudes increase: no steps */
}
