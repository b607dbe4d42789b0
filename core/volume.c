/* volume.c - allocation, value range and the brick min/max grid of a volume.
 *
 * The brick grid is what empty-space skipping reads: brick (a, b, c) covers cells
 * [a*VOL_BRICK, (a+1)*VOL_BRICK) per axis, and its interval spans every sample those cells
 * touch (one sample more than the cells per axis), so it bounds the trilinear value anywhere in
 * the brick. */
#include "volume.h"

#include "histogram.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const type_names[] = {"u8", "u16", "i16", "f32"};

const char *vol_type_name(vol_type t) {
    return (unsigned)t < 4 ? type_names[t] : "?";
}

int vol_type_parse(const char *s, vol_type *out) {
    for (int i = 0; i < 4; i++)
        if (strcmp(s, type_names[i]) == 0) {
            *out = (vol_type)i;
            return 0;
        }
    return -1;
}

size_t vol_type_size(vol_type t) {
    switch (t) {
    case VOL_U8:
        return 1;
    case VOL_U16:
    case VOL_I16:
        return 2;
    default:
        return 4;
    }
}

vol *vol_new(int nx, int ny, int nz, vol_type type, double sx, double sy, double sz,
             char err[256]) {
    if (nx < 2 || ny < 2 || nz < 2 || nx > VOL_MAX_DIM || ny > VOL_MAX_DIM || nz > VOL_MAX_DIM) {
        snprintf(err, 256, "dimensions %dx%dx%d: each must be in 2..%d", nx, ny, nz, VOL_MAX_DIM);
        return NULL;
    }
    if (!(isfinite(sx) && isfinite(sy) && isfinite(sz) && sx > 0 && sy > 0 && sz > 0)) {
        snprintf(err, 256, "spacing %g %g %g: each must be finite and > 0", sx, sy, sz);
        return NULL;
    }
    if ((unsigned)type > VOL_F32) {
        snprintf(err, 256, "unknown sample type %d", (int)type);
        return NULL;
    }
    /* Each factor is <= 2^14, so the product of two fits; check the third against the cap. */
    size_t n = (size_t)nx * (size_t)ny;
    if ((size_t)nz > VOL_MAX_SAMPLES / n) {
        snprintf(err, 256, "dimensions %dx%dx%d: more than %zu samples", nx, ny, nz,
                 (size_t)VOL_MAX_SAMPLES);
        return NULL;
    }
    n *= (size_t)nz;
    vol *v = calloc(1, sizeof *v);
    if (!v) goto oom;
    v->nx = nx, v->ny = ny, v->nz = nz;
    v->sx = sx, v->sy = sy, v->sz = sz;
    v->type = type;
    v->bytes = n * vol_type_size(type);
    v->data = calloc(n, vol_type_size(type));
    if (!v->data) {
        free(v);
        goto oom;
    }
    return v;
oom:
    snprintf(err, 256, "out of memory for a %dx%dx%d %s volume", nx, ny, nz, vol_type_name(type));
    return NULL;
}

void vol_free(vol *v) {
    if (!v) return;
    free(v->data);
    free(v->bricks.min);
    free(v->bricks.max);
    free(v->hist);
    free(v);
}

void vol_extent(const vol *v, double ext[3]) {
    ext[0] = (v->nx - 1) * v->sx;
    ext[1] = (v->ny - 1) * v->sy;
    ext[2] = (v->nz - 1) * v->sz;
}

/* One switch per cell, not per sample: this sits in the renderers' inner loop. */
#define CORNERS(T)                                                                                 \
    do {                                                                                           \
        const T *p = (const T *)v->data + b;                                                       \
        c[0] = (float)p[0], c[1] = (float)p[1];                                                    \
        c[2] = (float)p[sy], c[3] = (float)p[sy + 1];                                              \
        c[4] = (float)p[sz], c[5] = (float)p[sz + 1];                                              \
        c[6] = (float)p[sz + sy], c[7] = (float)p[sz + sy + 1];                                    \
    } while (0)

void vol_cell_corners(const vol *v, int i, int j, int k, float c[8]) {
    size_t sy = (size_t)v->nx, sz = (size_t)v->nx * (size_t)v->ny;
    size_t b = vol_index(v, i, j, k);
    switch (v->type) {
    case VOL_U8:
        CORNERS(uint8_t);
        break;
    case VOL_U16:
        CORNERS(uint16_t);
        break;
    case VOL_I16:
        CORNERS(int16_t);
        break;
    default:
        CORNERS(float);
        break;
    }
}

/* Min and max along x of each row of samples, per brick column, are folded into the brick
 * arrays; one pass over the samples in memory order. */
int vol_finish(vol *v, char err[256]) {
    int cx = v->nx - 1, cy = v->ny - 1, cz = v->nz - 1; /* cells per axis */
    vol_bricks *b = &v->bricks;
    b->bx = (cx + VOL_BRICK - 1) / VOL_BRICK;
    b->by = (cy + VOL_BRICK - 1) / VOL_BRICK;
    b->bz = (cz + VOL_BRICK - 1) / VOL_BRICK;
    size_t nb = (size_t)b->bx * b->by * b->bz;
    free(b->min);
    free(b->max);
    b->min = malloc(nb * sizeof(float));
    b->max = malloc(nb * sizeof(float));
    if (!b->min || !b->max) {
        snprintf(err, 256, "out of memory for %zu bricks", nb);
        return -1;
    }
    for (size_t i = 0; i < nb; i++) b->min[i] = INFINITY, b->max[i] = -INFINITY;
    float vmin = INFINITY, vmax = -INFINITY;
    size_t idx = 0;
    for (int k = 0; k < v->nz; k++) {
        /* A sample on a brick boundary plane belongs to the bricks on both sides. */
        int bk0 = k / VOL_BRICK, bk1 = (k > 0 && k % VOL_BRICK == 0) ? bk0 - 1 : bk0;
        if (bk0 >= b->bz) bk0 = b->bz - 1;
        for (int j = 0; j < v->ny; j++) {
            int bj0 = j / VOL_BRICK, bj1 = (j > 0 && j % VOL_BRICK == 0) ? bj0 - 1 : bj0;
            if (bj0 >= b->by) bj0 = b->by - 1;
            for (int a = 0; a < b->bx; a++) {
                int i0 = a * VOL_BRICK, i1 = i0 + VOL_BRICK; /* samples i0..i1 inclusive */
                if (i1 > cx) i1 = cx;
                float mn = INFINITY, mx = -INFINITY;
                for (int i = i0; i <= i1; i++) {
                    float s = vol_at(v, idx + (size_t)i);
                    if (!isfinite(s)) {
                        snprintf(err, 256, "sample (%d, %d, %d) is not a finite number", i, j, k);
                        return -1;
                    }
                    if (s < mn) mn = s;
                    if (s > mx) mx = s;
                }
                for (int bk = bk1; bk <= bk0; bk++)
                    for (int bj = bj1; bj <= bj0; bj++) {
                        size_t bi = ((size_t)bk * b->by + bj) * b->bx + a;
                        if (mn < b->min[bi]) b->min[bi] = mn;
                        if (mx > b->max[bi]) b->max[bi] = mx;
                    }
                if (mn < vmin) vmin = mn;
                if (mx > vmax) vmax = mx;
            }
            idx += (size_t)v->nx;
        }
    }
    v->vmin = vmin;
    v->vmax = vmax;
    free(v->hist);
    if (!(v->hist = malloc(VOL_HIST_BINS * sizeof *v->hist))) {
        snprintf(err, 256, "out of memory for the histogram");
        return -1;
    }
    vol_histogram(v, v->hist, VOL_HIST_BINS);
    return 0;
}
