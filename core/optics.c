/* optics.c - a cell's corner gradients from the samples around it (see optics.h). */
#include "optics.h"

#include <pthread.h>

/* The 4x4x4 samples around cell c (the cell's own 2x2x2 and one more on each side, repeated at
 * the volume's faces) into s[k][j][i], and the central differences at the cell's corners from
 * them: (s[+1] - s[-1]) / (2 spacing), one-sided (s[0] - s[-1] or s[+1] - s[0], over one
 * spacing) where the neighbour lies outside. One switch per cell, not per sample. */
#define GATHER(T)                                                                                  \
    do {                                                                                           \
        const T *d = (const T *)v->data;                                                           \
        for (int k = 0; k < 4; k++)                                                                \
            for (int j = 0; j < 4; j++) {                                                          \
                const T *row = d + ((size_t)z[k] * v->ny + (size_t)y[j]) * (size_t)v->nx;          \
                for (int i = 0; i < 4; i++) s[k][j][i] = (double)row[x[i]];                        \
            }                                                                                      \
    } while (0)

void optics_cell_gradients(const vol *v, const int c[3], double g[8][3]) {
    int x[4], y[4], z[4], n[3] = {v->nx, v->ny, v->nz};
    int *idx[3] = {x, y, z};
    double den[3][2]; /* per axis, per corner side: the difference's span in world units */
    double sp[3] = {v->sx, v->sy, v->sz};
    for (int a = 0; a < 3; a++) {
        for (int q = 0; q < 4; q++) {
            int p = c[a] - 1 + q;
            idx[a][q] = p < 0 ? 0 : p > n[a] - 1 ? n[a] - 1 : p;
        }
        /* Corner 0 sits at index 1, corner 1 at index 2: their neighbours at 0, 2 and 1, 3. */
        den[a][0] = (idx[a][2] - idx[a][0]) * sp[a];
        den[a][1] = (idx[a][3] - idx[a][1]) * sp[a];
    }
    double s[4][4][4];
    switch (v->type) {
    case VOL_U8:
        GATHER(uint8_t);
        break;
    case VOL_U16:
        GATHER(uint16_t);
        break;
    case VOL_I16:
        GATHER(int16_t);
        break;
    default:
        GATHER(float);
        break;
    }
    for (int q = 0; q < 8; q++) {
        int i = 1 + (q & 1), j = 1 + (q >> 1 & 1), k = 1 + (q >> 2 & 1);
        g[q][0] = (s[k][j][i + 1] - s[k][j][i - 1]) / den[0][q & 1];
        g[q][1] = (s[k][j + 1][i] - s[k][j - 1][i]) / den[1][q >> 1 & 1];
        g[q][2] = (s[k + 1][j][i] - s[k - 1][j][i]) / den[2][q >> 2 & 1];
    }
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
