/* optics.c - a cell's corner gradients from the samples around it (see optics.h). */
#include "optics.h"

#include <pthread.h>
#include <stddef.h>

/* The central differences at the corners of cell c: (s[+1] - s[-1]) / (2 spacing) along each
 * axis, one-sided (s[0] - s[-1] or s[+1] - s[0], over one spacing) where the neighbour lies
 * outside the volume (its index clamped). The samples are read straight from the volume
 * through per-axis offsets of the 4 indices around the cell (4x4x4 neighbourhood; only the 32
 * samples the differences need are touched). One switch per cell, not per sample. */
#define CORNER_GRADS(T)                                                                            \
    do {                                                                                           \
        const T *d = (const T *)v->data;                                                           \
        _Pragma("GCC unroll 8") for (int q = 0; q < 8; q++) {                                      \
            int i = 1 + (q & 1), j = 1 + (q >> 1 & 1), k = 1 + (q >> 2 & 1);                       \
            size_t at = o[2][k] + o[1][j] + o[0][i];                                               \
            g[q][0] =                                                                              \
                ((double)d[at - o[0][i] + o[0][i + 1]] - (double)d[at - o[0][i] + o[0][i - 1]]) *  \
                inv[0][q & 1];                                                                     \
            g[q][1] =                                                                              \
                ((double)d[at - o[1][j] + o[1][j + 1]] - (double)d[at - o[1][j] + o[1][j - 1]]) *  \
                inv[1][q >> 1 & 1];                                                                \
            g[q][2] =                                                                              \
                ((double)d[at - o[2][k] + o[2][k + 1]] - (double)d[at - o[2][k] + o[2][k - 1]]) *  \
                inv[2][q >> 2 & 1];                                                                \
        }                                                                                          \
    } while (0)

/* The same for a cell whose 4x4x4 neighbourhood lies inside the volume (no index clamped):
 * each difference is over two spacings, and the offsets are the strides. The same operations
 * in the same order, so the same gradients, for under half the instructions (callgrind, the
 * shaded MRI preset: about 230 per cell against 500; the general form's per-axis offset
 * tables cost more than the differences themselves). */
#define CORNER_GRADS_INTERIOR(T)                                                                   \
    do {                                                                                           \
        const T *d = (const T *)v->data + at0;                                                     \
        _Pragma("GCC unroll 8") for (int q = 0; q < 8; q++) {                                      \
            const T *s = d + (q & 1) + (q >> 1 & 1) * sy + (q >> 2 & 1) * sz;                      \
            g[q][0] = ((double)s[1] - (double)s[-1]) * i0;                                         \
            g[q][1] = ((double)s[sy] - (double)s[-(ptrdiff_t)sy]) * i1;                            \
            g[q][2] = ((double)s[sz] - (double)s[-(ptrdiff_t)sz]) * i2;                            \
        }                                                                                          \
    } while (0)

static void interior_gradients(const vol *v, const int c[3], double g[8][3]) {
    size_t sy = (size_t)v->nx, sz = (size_t)v->nx * (size_t)v->ny;
    size_t at0 = vol_index(v, c[0], c[1], c[2]);
    /* 1 / ((2 - 0) * spacing), as the general form's 1 / ((idx[2] - idx[0]) * sp). */
    double i0 = 1 / (2 * v->sx), i1 = 1 / (2 * v->sy), i2 = 1 / (2 * v->sz);
    VOL_BY_TYPE(v->type, CORNER_GRADS_INTERIOR);
}

void optics_cell_gradients(const vol *v, const int c[3], double g[8][3]) {
    if (c[0] >= 1 && c[0] + 2 < v->nx && c[1] >= 1 && c[1] + 2 < v->ny && c[2] >= 1 &&
        c[2] + 2 < v->nz) {
        interior_gradients(v, c, g);
        return;
    }
    int n[3] = {v->nx, v->ny, v->nz};
    size_t o[3][4], stride[3] = {1, (size_t)v->nx, (size_t)v->nx * (size_t)v->ny};
    double inv[3][2]; /* per axis, per corner side: 1 / the difference's span in world units */
    double sp[3] = {v->sx, v->sy, v->sz};
    for (int a = 0; a < 3; a++) {
        int idx[4];
        for (int q = 0; q < 4; q++) {
            int p = c[a] - 1 + q;
            idx[q] = p < 0 ? 0 : p > n[a] - 1 ? n[a] - 1 : p;
            o[a][q] = (size_t)idx[q] * stride[a];
        }
        /* Corner 0 sits at index 1, corner 1 at index 2: their neighbours at 0, 2 and 1, 3. */
        inv[a][0] = 1 / ((idx[2] - idx[0]) * sp[a]);
        inv[a][1] = 1 / ((idx[3] - idx[1]) * sp[a]);
    }
    VOL_BY_TYPE(v->type, CORNER_GRADS);
}

static double wtab[OPTICS_WTAB + 1];
static pthread_once_t wtab_once = PTHREAD_ONCE_INIT;

static void wtab_make(void) {
    for (int i = 0; i <= OPTICS_WTAB; i++) {
        double a = (double)i / OPTICS_WTAB;
        wtab[i] = i < OPTICS_WTAB ? -log1p(-a) : INFINITY;
    }
}

const double *optics_wtab(void) {
    pthread_once(&wtab_once, wtab_make);
    return wtab;
}
