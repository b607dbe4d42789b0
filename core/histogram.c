/* histogram.c - value histograms of a volume (histogram.h). The bin of a value is computed in
 * double as floor((value - vmin) * (bins / (vmax - vmin))), clamped to the last bin: the same
 * formula for every bin count, so rebinned and direct histograms agree. */
#include "histogram.h"

#include <stdlib.h>
#include <string.h>

/* Integer samples: each value counted once in a table over the type's range, then each value
 * present put in its bin by the formula above (the same bins as counting sample by sample, at a
 * table increment per sample). 0, or -1 when out of memory (the caller counts directly). */
#define COUNT_VALUES(T, LO, N)                                                                     \
    do {                                                                                           \
        uint64_t *tab = calloc((N), sizeof *tab);                                                  \
        if (!tab) return -1;                                                                       \
        const T *p = (const T *)v->data;                                                           \
        for (size_t i = 0; i < n; i++) tab[(long)p[i] - (LO)]++;                                   \
        for (long u = 0; u < (N); u++) {                                                           \
            if (!tab[u]) continue;                                                                 \
            double x = ((double)(u + (LO)) - lo) * scale;                                          \
            int b = x <= 0 ? 0 : x >= last ? bins - 1 : (int)x;                                    \
            counts[b] += tab[u];                                                                   \
        }                                                                                          \
        free(tab);                                                                                 \
        return 0;                                                                                  \
    } while (0)

static int count_values(const vol *v, size_t n, double lo, double scale, double last, int bins,
                        uint64_t *counts) {
    switch (v->type) {
    case VOL_U8:
        COUNT_VALUES(uint8_t, 0, 256);
    case VOL_U16:
        COUNT_VALUES(uint16_t, 0, 65536);
    case VOL_I16:
        COUNT_VALUES(int16_t, -32768, 65536);
    default:
        return -1;
    }
}

#define COUNT(T)                                                                                   \
    do {                                                                                           \
        const T *p = (const T *)v->data;                                                           \
        for (size_t i = 0; i < n; i++) {                                                           \
            double x = ((double)p[i] - lo) * scale;                                                \
            int b = x <= 0 ? 0 : x >= last ? bins - 1 : (int)x;                                    \
            counts[b]++;                                                                           \
        }                                                                                          \
    } while (0)

int vol_histogram(const vol *v, uint64_t *counts, int bins) {
    if (bins < 1 || bins > VOL_HIST_BINS) return -1;
    memset(counts, 0, (size_t)bins * sizeof *counts);
    size_t n = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
    double lo = v->vmin, span = (double)v->vmax - (double)v->vmin;
    double scale = span > 0 ? bins / span : 0, last = bins - 1;
    /* Small volumes are counted directly: the table costs more than it saves. */
    if (n >= ((size_t)1 << 20) && count_values(v, n, lo, scale, last, bins, counts) == 0) return 0;
    VOL_BY_TYPE(v->type, COUNT);
    return 0;
}

int vol_hist_rebin(const uint64_t *fine, int fine_bins, uint64_t *out, int bins) {
    if (bins < 1 || fine_bins < bins || fine_bins % bins) return -1;
    int run = fine_bins / bins;
    for (int i = 0; i < bins; i++) {
        uint64_t s = 0;
        for (int j = 0; j < run; j++) s += fine[i * run + j];
        out[i] = s;
    }
    return 0;
}
