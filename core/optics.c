/* optics.c - a cell's corner gradients from the samples around it (see optics.h). */
#include "optics.h"

/* d/dx at sample (i, j, k) along axis a: central difference, one-sided at the faces. */
static double diff(const vol *v, int i, int j, int k, int a) {
    int n[3] = {v->nx, v->ny, v->nz}, p[3] = {i, j, k}, lo[3] = {i, j, k}, hi[3] = {i, j, k};
    double sp[3] = {v->sx, v->sy, v->sz};
    lo[a] = p[a] > 0 ? p[a] - 1 : p[a];
    hi[a] = p[a] < n[a] - 1 ? p[a] + 1 : p[a];
    double fhi = vol_at(v, vol_index(v, hi[0], hi[1], hi[2]));
    double flo = vol_at(v, vol_index(v, lo[0], lo[1], lo[2]));
    return (fhi - flo) / ((hi[a] - lo[a]) * sp[a]);
}

void optics_cell_gradients(const vol *v, const int c[3], double g[8][3]) {
    for (int q = 0; q < 8; q++) {
        int i = c[0] + (q & 1), j = c[1] + (q >> 1 & 1), k = c[2] + (q >> 2 & 1);
        for (int a = 0; a < 3; a++) g[q][a] = diff(v, i, j, k, a);
    }
}
