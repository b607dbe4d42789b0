/* test_histogram.c - core/histogram.c: the histogram vol_finish keeps and coarser ones summed
 * from it, against a count made here in exact rational arithmetic (integer samples) or by a
 * plain loop (floats), on every sample type, constant volumes and the extremes of the range. */
#include "../core/histogram.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#define RNG_SEED 0x5157u
#include "rng.h"

/* Bin of x among `bins` over [lo, hi] by exact integer arithmetic: floor((x-lo)*bins/(hi-lo)). */
static int exact_bin(long long x, long long lo, long long hi, int bins) {
    if (hi == lo) return 0;
    long long b = (x - lo) * bins / (hi - lo);
    return b >= bins ? bins - 1 : (int)b;
}

static vol *random_vol(vol_type t, int nx, int ny, int nz, long long lo, long long hi) {
    char err[256];
    vol *v = vol_new(nx, ny, nz, t, 1, 1, 1, err);
    if (!v) return NULL;
    size_t n = (size_t)nx * ny * nz;
    for (size_t i = 0; i < n; i++) {
        long long x = lo + (long long)(rng_u64() % (uint64_t)(hi - lo + 1));
        vol_set(v, i, (double)x);
    }
    /* The extremes are present, so the range is exactly [lo, hi]. */
    vol_set(v, 0, (double)lo);
    vol_set(v, n - 1, (double)hi);
    if (vol_finish(v, err) != 0) {
        vol_free(v);
        return NULL;
    }
    return v;
}

static void test_integer_types(int nx, int ny, int nz) {
    struct {
        vol_type t;
        long long lo, hi;
    } cases[] = {{VOL_U8, 0, 255},       {VOL_U8, 10, 200},        {VOL_U16, 0, 65535},
                 {VOL_I16, -1024, 3071}, {VOL_I16, -32768, 32767}, {VOL_F32, -7, 1000},
                 {VOL_U8, 3, 4}};
    static uint64_t want[VOL_HIST_BINS], got[VOL_HIST_BINS];
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        vol *v = random_vol(cases[c].t, nx, ny, nz, cases[c].lo, cases[c].hi);
        CHECK(v && v->hist, "case %zu: volume with a histogram", c);
        if (!v) continue;
        CHECK(v->vmin == cases[c].lo && v->vmax == cases[c].hi, "case %zu: range %g..%g", c,
              v->vmin, v->vmax);
        size_t n = (size_t)nx * ny * nz;
        for (int bins = 1; bins <= VOL_HIST_BINS; bins *= (n > 100000 ? 8 : 2)) {
            memset(want, 0, sizeof want);
            for (size_t i = 0; i < n; i++)
                want[exact_bin((long long)vol_at(v, i), cases[c].lo, cases[c].hi, bins)]++;
            int rc = bins == VOL_HIST_BINS ? (memcpy(got, v->hist, sizeof got), 0)
                                           : vol_hist_rebin(v->hist, VOL_HIST_BINS, got, bins);
            CHECK(rc == 0, "rebin to %d", bins);
            int same = 1;
            uint64_t total = 0;
            for (int b = 0; b < bins; b++) {
                same &= got[b] == want[b];
                total += got[b];
            }
            CHECK(same && total == n, "case %zu (%s %lld..%lld), %d bins: matches the exact count",
                  c, vol_type_name(cases[c].t), cases[c].lo, cases[c].hi, bins);
            /* A direct histogram with that many bins agrees with the rebinned one. */
            static uint64_t direct[VOL_HIST_BINS];
            CHECK(vol_histogram(v, direct, bins) == 0 &&
                      memcmp(direct, got, (size_t)bins * sizeof *got) == 0,
                  "case %zu, %d bins: direct == rebinned", c, bins);
        }
        /* The extremes: the first bin holds lo, the last bin hi. */
        CHECK(v->hist[0] >= 1 && v->hist[VOL_HIST_BINS - 1] >= 1, "case %zu: ends counted", c);
        vol_free(v);
    }
}

static void test_edges(void) {
    char err[256];
    vol *v = vol_new(3, 3, 3, VOL_F32, 1, 1, 1, err);
    for (int i = 0; i < 27; i++) ((float *)v->data)[i] = 42.5f;
    CHECK(vol_finish(v, err) == 0, "constant volume: %s", err);
    CHECK(v->hist[0] == 27, "constant volume: all in bin 0 (%llu)", (unsigned long long)v->hist[0]);
    uint64_t out[8];
    CHECK(vol_hist_rebin(v->hist, VOL_HIST_BINS, out, 8) == 0 && out[0] == 27 && out[7] == 0,
          "constant rebinned");
    CHECK(vol_hist_rebin(v->hist, VOL_HIST_BINS, out, 0) == -1, "0 bins refused");
    CHECK(vol_hist_rebin(v->hist, VOL_HIST_BINS, out, 3) == -1, "3 does not divide 4096");
    CHECK(vol_histogram(v, out, 0) == -1, "vol_histogram 0 bins refused");
    uint64_t *big = malloc((VOL_HIST_BINS + 1) * sizeof *big);
    CHECK(vol_histogram(v, big, VOL_HIST_BINS + 1) == -1, "more than VOL_HIST_BINS refused");
    free(big);
    vol_free(v);
    /* Floats spanning tiny and huge magnitudes: every sample lands in some bin. */
    v = vol_new(4, 2, 2, VOL_F32, 1, 1, 1, err);
    float xs[16] = {-3e38f, 3e38f, 0, 1e-30f, -1e-30f, 1, -1, 2e38f, -2e38f, 5, 6, 7, 8, 9, 10, 11};
    memcpy(v->data, xs, sizeof xs);
    CHECK(vol_finish(v, err) == 0, "wide floats: %s", err);
    uint64_t total = 0;
    for (int b = 0; b < VOL_HIST_BINS; b++) total += v->hist[b];
    CHECK(total == 16 && v->hist[0] == 1 && v->hist[VOL_HIST_BINS - 1] == 1,
          "wide floats: 16 counted, one in each end bin (%llu)", (unsigned long long)total);
    vol_free(v);
}

/* vol_finish's brick grid against the min and max over each brick's samples taken here, on
 * odd sizes of every type (the last brick partial), and its value range. */
static void test_bricks(void) {
    static const int dims[][3] = {{13, 11, 7}, {5, 9, 6}, {64, 3, 17}, {2, 2, 2}};
    for (int t = 0; t < 4; t++)
        for (size_t d = 0; d < sizeof dims / sizeof *dims; d++) {
            vol *v = random_vol((vol_type)t, dims[d][0], dims[d][1], dims[d][2],
                                t == VOL_I16 ? -2000 : 0, t == VOL_U8 ? 255 : 3000);
            CHECK(v != NULL, "volume");
            if (!v) continue;
            const vol_bricks *b = &v->bricks;
            long bad = 0;
            float lo = INFINITY, hi = -INFINITY;
            for (int bk = 0; bk < b->bz; bk++)
                for (int bj = 0; bj < b->by; bj++)
                    for (int bi = 0; bi < b->bx; bi++) {
                        float mn = INFINITY, mx = -INFINITY;
                        for (int k = bk * VOL_BRICK; k <= (bk + 1) * VOL_BRICK && k < v->nz; k++)
                            for (int j = bj * VOL_BRICK; j <= (bj + 1) * VOL_BRICK && j < v->ny;
                                 j++)
                                for (int i = bi * VOL_BRICK; i <= (bi + 1) * VOL_BRICK && i < v->nx;
                                     i++) {
                                    float x = vol_at(v, vol_index(v, i, j, k));
                                    mn = x < mn ? x : mn, mx = x > mx ? x : mx;
                                }
                        size_t at = ((size_t)bk * b->by + bj) * b->bx + bi;
                        bad += b->min[at] != mn || b->max[at] != mx;
                        lo = mn < lo ? mn : lo, hi = mx > hi ? mx : hi;
                    }
            CHECK(bad == 0 && v->vmin == lo && v->vmax == hi,
                  "%s %dx%dx%d: %ld bricks off, range %g..%g (want %g..%g)",
                  vol_type_name((vol_type)t), v->nx, v->ny, v->nz, bad, v->vmin, v->vmax, lo, hi);
            vol_free(v);
        }
    /* A NaN is refused, naming its sample. */
    char err[256];
    vol *v = vol_new(9, 5, 4, VOL_F32, 1, 1, 1, err);
    if (v) {
        ((float *)v->data)[vol_index(v, 7, 3, 2)] = NAN;
        CHECK(vol_finish(v, err) != 0 && strstr(err, "(7, 3, 2)"), "NaN: %s", err);
        vol_free(v);
    }
}

int main(void) {
    test_integer_types(13, 11, 7);
    /* Over 2^20 samples: integer types are counted through a table of values. */
    test_integer_types(128, 96, 90);
    test_bricks();
    test_edges();
    return CHECK_DONE();
}
