/* sortlast.c - slabs of a volume and the exact combination of their pixels (sortlast.h). */
#include "sortlast.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int sl_slab_of(int nz, const double s[3], const double whole_ext[3], int r, int n, sl_slab *out,
               char err[256]) {
    if (n < 1 || r < 0 || r >= n) {
        snprintf(err, 256, "part %d of %d: no such part", r, n);
        return -1;
    }
    if (nz - 1 < n) {
        snprintf(err, 256, "%d parts: the volume has only %d cells along z", n, nz - 1);
        return -1;
    }
    memset(out, 0, sizeof *out);
    out->own0 = (int)((long)r * (nz - 1) / n);
    out->own1 = (int)((long)(r + 1) * (nz - 1) / n);
    out->k0 = out->own0 > 0 ? out->own0 - 1 : 0;
    out->k1 = out->own1 < nz - 1 ? out->own1 + 1 : nz - 1;
    rc_part *p = &out->part;
    memcpy(p->whole_ext, whole_ext, sizeof p->whole_ext);
    p->offset[2] = out->k0 * s[2];
    p->hi[0] = whole_ext[0];
    p->hi[1] = whole_ext[1];
    p->lo[2] = (out->own0 - out->k0) * s[2];
    p->hi[2] = (out->own1 - out->k0) * s[2];
    return 0;
}

vol *sl_slab_volume(const vol *whole, int k0, int k1, char err[256]) {
    if (k0 < 0 || k1 >= whole->nz || k1 - k0 < 1) {
        snprintf(err, 256, "slab [%d, %d] outside the volume's %d samples", k0, k1, whole->nz);
        return NULL;
    }
    vol *v = vol_new(whole->nx, whole->ny, k1 - k0 + 1, whole->type, whole->sx, whole->sy,
                     whole->sz, err);
    if (!v) return NULL;
    size_t plane = (size_t)whole->nx * whole->ny * vol_type_size(whole->type);
    memcpy(v->data, (const char *)whole->data + plane * (size_t)k0, plane * (size_t)v->nz);
    if (vol_finish(v, err)) {
        vol_free(v);
        return NULL;
    }
    return v;
}

int sl_ascending(const rc_frame *f, int i, int j) {
    double org[3], dir[3];
    cam_ray(&f->camera, i, j, org, dir);
    return dir[2] > 0;
}

/* (C1, T1) o (C2, T2) = (C1 + T1 C2, T1 T2): front in acc, back in p (alpha = 1 - T). */
static void over(float acc[4], const float p[4]) {
    double t1 = 1 - (double)acc[3];
    for (int c = 0; c < 3; c++) acc[c] = (float)(acc[c] + t1 * p[c]);
    acc[3] = (float)(1 - t1 * (1 - (double)p[3]));
}

/* The mean over the parts' paths: each part's mean weighted by its path's length. The parts'
 * integrals were each the sum of their cells' (the cuts lie on cell planes), so this is the
 * whole path's mean up to rounding; parts that all took one value give it exactly (a plateau
 * stays at its value, as in the whole render). NaN when no part met the ray. */
static double path_mean(int n, const double *const *value, const double *const *path, long q) {
    double sum = 0, len = 0, one = NAN;
    int same = 1;
    for (int p = 0; p < n; p++) {
        double v = value[p][q], l = path[p][q];
        if (isnan(v) || !(l > 0)) continue;
        if (isnan(one)) one = v;
        same = same && v == one;
        sum += v * l, len += l;
    }
    if (!(len > 0)) return NAN;
    return same ? one : sum / len;
}

void sl_combine(const rc_frame *f, int n, const float *const *rgba, const float *const *depth,
                const double *const *value, const double *const *path, long first, long npix,
                float *acc) {
    rc_mode mode = f->opt.mode;
    for (long q = 0; q < npix; q++) {
        long g = first + q;
        float *a = acc + q * 4;
        if (mode == RC_MODE_MIP || mode == RC_MODE_MINIP) {
            double best = NAN;
            for (int p = 0; p < n; p++) {
                double v = value[p][q];
                if (isnan(v)) continue;
                if (isnan(best) || (mode == RC_MODE_MIP ? v > best : v < best)) best = v;
            }
            rc_value_color(f, best, a);
            continue;
        }
        if (mode == RC_MODE_AVERAGE) {
            rc_value_color(f, path_mean(n, value, path, q), a);
            continue;
        }
        if (mode == RC_MODE_ISO) {
            int win = -1;
            for (int p = 0; p < n; p++)
                if (!isnan(depth[p][q]) && (win < 0 || depth[p][q] < depth[win][q])) win = p;
            if (win < 0)
                memset(a, 0, 4 * sizeof *a);
            else
                memcpy(a, rgba[win] + q * 4, 4 * sizeof *a);
            continue;
        }
        int up = sl_ascending(f, (int)(g % f->width), (int)(g / f->width));
        memset(a, 0, 4 * sizeof *a);
        for (int k = 0; k < n; k++) over(a, rgba[up ? k : n - 1 - k] + q * 4);
    }
}

void sl_background(float *px, long npix, const float bg[4]) {
    for (long q = 0; q < npix; q++) {
        float *a = px + q * 4;
        double t = 1 - (double)a[3];
        for (int c = 0; c < 3; c++) a[c] = (float)(a[c] + t * bg[c]);
        a[3] = (float)(1 - t * (1 - bg[3]));
    }
}
