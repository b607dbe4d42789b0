/* test_optics.c - core/optics.c: a cell's corner gradients.
 *
 * optics_cell_gradients() has two forms, one for cells whose 4x4x4 neighbourhood lies inside
 * the volume and one that clamps indices at the border (one-sided differences there). Both are
 * held, bit for bit, to the definition written out here sample by sample: the central
 * difference (s[i+1] - s[i-1]) / (2 spacing) along each axis, one-sided over one spacing where
 * the neighbour lies outside. Exact equality is the bound: the renderers' exactness tests rely
 * on the coherent, fixed and isosurface paths all seeing the same gradients, and the interior
 * form is only a faster way of doing the same operations. Every cell of small random volumes
 * of each sample type, anisotropic spacings, sizes down to 2 samples on an axis. */
#include <stdint.h>
#include <stdlib.h>

#define RNG_SEED 0x0b71c5ull
#include "../core/optics.h"
#include "check.h"
#include "rng.h"

static double sample(const vol *v, int i, int j, int k) {
    return (double)vol_at(v, vol_index(v, i, j, k)); /* exact: every sample type fits a float */
}

/* The gradient at sample (i, j, k) by the definition. */
static void expected(const vol *v, int i, int j, int k, double g[3]) {
    int p[3] = {i, j, k}, n[3] = {v->nx, v->ny, v->nz};
    double sp[3] = {v->sx, v->sy, v->sz};
    for (int a = 0; a < 3; a++) {
        int lo[3] = {i, j, k}, hi[3] = {i, j, k};
        lo[a] = p[a] > 0 ? p[a] - 1 : 0;
        hi[a] = p[a] < n[a] - 1 ? p[a] + 1 : n[a] - 1;
        g[a] = (sample(v, hi[0], hi[1], hi[2]) - sample(v, lo[0], lo[1], lo[2])) *
               (1 / ((hi[a] - lo[a]) * sp[a]));
    }
}

static vol *random_vol(vol_type t, int nx, int ny, int nz) {
    char err[256];
    vol *v = vol_new(nx, ny, nz, t, urange(0.3, 2.5), urange(0.3, 2.5), urange(0.3, 2.5), err);
    if (!v) return NULL;
    double lo = t == VOL_I16 ? -3000 : 0, hi = t == VOL_U8 ? 255 : t == VOL_F32 ? 1 : 3000;
    size_t n = (size_t)nx * ny * nz;
    for (size_t s = 0; s < n; s++) {
        double x = urange(lo, hi);
        vol_set(v, s, t == VOL_F32 ? x : floor(x));
    }
    if (vol_finish(v, err)) {
        vol_free(v);
        return NULL;
    }
    return v;
}

int main(void) {
    const vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    const int dims[][3] = {{2, 2, 2}, {3, 2, 5}, {4, 4, 4}, {5, 6, 7}, {9, 3, 6}};
    for (int ti = 0; ti < 4; ti++)
        for (int di = 0; di < (int)(sizeof dims / sizeof *dims); di++) {
            vol *v = random_vol(types[ti], dims[di][0], dims[di][1], dims[di][2]);
            CHECK(v != NULL, "volume type %d dims %d", ti, di);
            if (!v) continue;
            int bad = 0, cells = 0, interior = 0;
            for (int k = 0; k + 1 < v->nz; k++)
                for (int j = 0; j + 1 < v->ny; j++)
                    for (int i = 0; i + 1 < v->nx; i++) {
                        int c[3] = {i, j, k};
                        double G[8][3];
                        optics_cell_gradients(v, c, G);
                        cells++;
                        interior += i >= 1 && i + 2 < v->nx && j >= 1 && j + 2 < v->ny && k >= 1 &&
                                    k + 2 < v->nz;
                        for (int q = 0; q < 8; q++) {
                            double e[3];
                            expected(v, i + (q & 1), j + (q >> 1 & 1), k + (q >> 2 & 1), e);
                            for (int a = 0; a < 3; a++)
                                if (G[q][a] != e[a]) {
                                    if (bad++ < 3)
                                        fprintf(stderr,
                                                "type %d dims %dx%dx%d cell %d,%d,%d corner %d "
                                                "axis %d: %.17g, expected %.17g\n",
                                                ti, v->nx, v->ny, v->nz, i, j, k, q, a, G[q][a],
                                                e[a]);
                                }
                        }
                    }
            CHECK(bad == 0, "type %d, %dx%dx%d: %d of %d cells' corner gradients differ", ti, v->nx,
                  v->ny, v->nz, bad, cells);
            /* Volumes of 4 or more samples on every axis have interior cells, so both forms
             * are held. */
            if (v->nx >= 4 && v->ny >= 4 && v->nz >= 4)
                CHECK(interior > 0, "%dx%dx%d has interior cells", v->nx, v->ny, v->nz);
            vol_free(v);
        }
    return CHECK_DONE();
}
