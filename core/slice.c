/* slice.c - axis-aligned slices resampled with the volume's trilinear interpolant, and their
 * window / level mapping to grey (slice.h). */
#include "slice.h"

#include <math.h>
#include <stdio.h>

void slice_plane_axes(int axis, int *u, int *v) {
    *u = axis == 0 ? 1 : 0;
    *v = axis == 2 ? 1 : 2;
}

static int dim_of(const vol *v, int a) {
    return a == 0 ? v->nx : a == 1 ? v->ny : v->nz;
}

static double spacing_of(const vol *v, int a) {
    return a == 0 ? v->sx : a == 1 ? v->sy : v->sz;
}

/* round(x), clamped to 1..SLICE_MAX_DIM (x >= 0 finite or huge). */
static int side_of(double x) {
    if (!(x >= 1)) return 1;
    if (x >= SLICE_MAX_DIM) return SLICE_MAX_DIM;
    return (int)floor(x + 0.5);
}

void slice_default_size(const vol *v, int axis, int *w, int *h) {
    int a, b;
    slice_plane_axes(axis < 0 || axis > 2 ? 2 : axis, &a, &b);
    double eu = (dim_of(v, a) - 1) * spacing_of(v, a), ev = (dim_of(v, b) - 1) * spacing_of(v, b);
    if (*w > 0 && *h > 0) return;
    if (*w > 0) {
        *h = side_of((*w - 1) * ev / eu + 1);
        return;
    }
    if (*h > 0) {
        *w = side_of((*h - 1) * eu / ev + 1);
        return;
    }
    double p = fmin(spacing_of(v, a), spacing_of(v, b));
    double fw = eu / p + 1, fh = ev / p + 1;
    double scale = fmax(fw, fh) > SLICE_MAX_DIM ? (SLICE_MAX_DIM - 1) / (fmax(fw, fh) - 1) : 1;
    *w = side_of((fw - 1) * scale + 1);
    *h = side_of((fh - 1) * scale + 1);
}

/* A continuous index t in [0, n - 1] as its cell (0..n-2) and the fraction in it. */
static void cell_of(double t, int n, int *c, double *f) {
    int i = (int)floor(t);
    if (i > n - 2) i = n - 2;
    if (i < 0) i = 0;
    *c = i;
    *f = t - i;
}

/* The pixel's position along an in-plane axis of n samples shown on `side` pixels. */
static double pixel_pos(int p, int side, int n) {
    return side == 1 ? (n - 1) * 0.5 : (double)p * (n - 1) / (side - 1);
}

int slice_resample(const vol *v, int axis, double index, int width, int height, float *out,
                   char err[256]) {
    if (axis < 0 || axis > 2) {
        snprintf(err, 256, "axis must be x, y or z");
        return SLICE_EAXIS;
    }
    int n = dim_of(v, axis);
    if (!isfinite(index) || index < 0 || index > n - 1) {
        snprintf(err, 256, "index must be in [0, %d] for this volume's %c axis (got %g)", n - 1,
                 "xyz"[axis], index);
        return SLICE_EINDEX;
    }
    if (width < 1 || width > SLICE_MAX_DIM || height < 1 || height > SLICE_MAX_DIM) {
        snprintf(err, 256, "width and height must be in 1..%d (got %d x %d)", SLICE_MAX_DIM, width,
                 height);
        return SLICE_ESIZE;
    }
    int ua, va;
    slice_plane_axes(axis, &ua, &va);
    int nu = dim_of(v, ua), nv = dim_of(v, va);
    int cw;
    double fw;
    cell_of(index, n, &cw, &fw);
    for (int r = 0; r < height; r++) {
        int cv;
        double fv;
        cell_of(pixel_pos(r, height, nv), nv, &cv, &fv);
        for (int c = 0; c < width; c++) {
            int cu;
            double fu;
            cell_of(pixel_pos(c, width, nu), nu, &cu, &fu);
            int ijk[3];
            double f[3];
            ijk[axis] = cw, f[axis] = fw;
            ijk[ua] = cu, f[ua] = fu;
            ijk[va] = cv, f[va] = fv;
            float k8[8];
            vol_cell_corners(v, ijk[0], ijk[1], ijk[2], k8);
            /* Corners c[x + 2y + 4z]: blend along x, then y, then z. */
            double x00 = k8[0] + (k8[1] - k8[0]) * f[0], x10 = k8[2] + (k8[3] - k8[2]) * f[0];
            double x01 = k8[4] + (k8[5] - k8[4]) * f[0], x11 = k8[6] + (k8[7] - k8[6]) * f[0];
            double y0 = x00 + (x10 - x00) * f[1], y1 = x01 + (x11 - x01) * f[1];
            out[(size_t)r * (size_t)width + (size_t)c] = (float)(y0 + (y1 - y0) * f[2]);
        }
    }
    return 0;
}

void slice_window(const float *x, size_t n, double window, double level, uint8_t *grey) {
    double lo = level - window / 2;
    for (size_t i = 0; i < n; i++) {
        double g = (x[i] - lo) / window;
        g = g < 0 ? 0 : g > 1 ? 1 : g;
        grey[i] = (uint8_t)floor(255 * g + 0.5);
    }
}
