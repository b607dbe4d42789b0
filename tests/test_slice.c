/* test_slice.c - core/slice.h (axis-aligned slices resampled with the trilinear interpolant, and
 * window / level) and proto/slice.h (the slice route's query), judged against evaluations made
 * here independently of slice.c: a multilinear function, which the trilinear interpolant
 * reproduces exactly, and a direct weighted sum of the 8 neighbours of random u16 data. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/slice.h"
#include "../proto/slice.h"
#include "check.h"
#define RNG_SEED 0x51ce11ULL
#include "rng.h"

/* A multilinear function of the continuous index: trilinear interpolation of its samples gives
 * it back exactly at every point (it is in the span of 1, x, y, z, xy, yz, xz, xyz). Its samples
 * at whole indices (small here) are exact in float32 (multiples of 1/16 below 2^10). */
static double mlin(double x, double y, double z) {
    return 1 + 2 * x - 3 * y + 0.5 * z + 0.25 * x * y - 0.125 * y * z + 0.375 * x * z +
           0.0625 * x * y * z;
}

/* The trilinear interpolant at (x, y, z) written as the weighted sum of the 8 samples around it
 * (not slice.c's nested blends). */
static double ref_trilinear(const vol *v, double p[3]) {
    int n[3] = {v->nx, v->ny, v->nz}, c[3];
    double f[3];
    for (int a = 0; a < 3; a++) {
        c[a] = (int)floor(p[a]);
        if (c[a] >= n[a] - 1) c[a] = n[a] - 2;
        f[a] = p[a] - c[a];
    }
    double s = 0;
    for (int dz = 0; dz < 2; dz++)
        for (int dy = 0; dy < 2; dy++)
            for (int dx = 0; dx < 2; dx++) {
                double w = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
                s += w * vol_at(v, vol_index(v, c[0] + dx, c[1] + dy, c[2] + dz));
            }
    return s;
}

/* The continuous index of pixel (col, row) of a slice along axis at index t, by slice.h's rule,
 * written out per axis. */
static void pixel_point(const vol *v, int axis, double t, int col, int row, int w, int h,
                        double p[3]) {
    int n[3] = {v->nx, v->ny, v->nz};
    int ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
    p[axis] = t;
    p[ua] = w == 1 ? (n[ua] - 1) / 2.0 : col * (n[ua] - 1) / (double)(w - 1);
    p[va] = h == 1 ? (n[va] - 1) / 2.0 : row * (n[va] - 1) / (double)(h - 1);
}

static vol *make_mlin(void) {
    char err[256];
    vol *v = vol_new(7, 5, 6, VOL_F32, 1, 2, 0.5, err);
    if (!v) return NULL;
    for (int k = 0; k < 6; k++)
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < 7; i++) vol_set(v, vol_index(v, i, j, k), mlin(i, j, k));
    if (vol_finish(v, err)) {
        vol_free(v);
        return NULL;
    }
    return v;
}

static void test_multilinear(void) {
    vol *v = make_mlin();
    CHECK(v != NULL, "making the multilinear volume");
    if (!v) return;
    char err[256];
    double worst = 0;
    int fails = 0;
    for (int trial = 0; trial < 60; trial++) {
        int axis = trial % 3, n = axis == 0 ? 7 : axis == 1 ? 5 : 6;
        double t = trial < 3 ? n - 1 : urange(0, n - 1); /* the last slice too */
        int w = irange(1, 40), h = irange(1, 40);
        float *out = malloc((size_t)w * h * sizeof *out);
        if (slice_resample(v, axis, t, w, h, out, err)) {
            fails++;
            free(out);
            continue;
        }
        for (int r = 0; r < h; r++)
            for (int c = 0; c < w; c++) {
                double p[3];
                pixel_point(v, axis, t, c, r, w, h, p);
                double want = mlin(p[0], p[1], p[2]);
                /* Tolerance: the answer is a float32 (half an ulp, 2^-24 relative) of a value
                 * computed in double from exact samples. */
                double e = fabs(out[r * w + c] - want) / fmax(1, fabs(want));
                if (e > worst) worst = e;
            }
        free(out);
    }
    CHECK(fails == 0, "%d slices refused", fails);
    CHECK(worst <= 1.2e-7,
          "multilinear function: worst relative error %.3g (tol 1.2e-7: float32 "
          "rounding)",
          worst);
    vol_free(v);
}

static void test_random_u16(void) {
    char err[256];
    vol *v = vol_new(9, 11, 8, VOL_U16, 0.7, 0.7, 2.5, err);
    CHECK(v != NULL, "vol_new: %s", err);
    if (!v) return;
    for (size_t i = 0; i < (size_t)9 * 11 * 8; i++) vol_set(v, i, (double)irange(0, 65535));
    CHECK(vol_finish(v, err) == 0, "vol_finish: %s", err);
    double worst = 0;
    for (int trial = 0; trial < 30; trial++) {
        int axis = trial % 3, n = axis == 0 ? 9 : axis == 1 ? 11 : 8;
        double t = urange(0, n - 1);
        int w = irange(2, 50), h = irange(2, 50);
        float *out = malloc((size_t)w * h * sizeof *out);
        CHECK(slice_resample(v, axis, t, w, h, out, err) == 0, "slice: %s", err);
        for (int r = 0; r < h; r++)
            for (int c = 0; c < w; c++) {
                double p[3];
                pixel_point(v, axis, t, c, r, w, h, p);
                double e = fabs(out[r * w + c] - ref_trilinear(v, p));
                if (e > worst) worst = e;
            }
        free(out);
    }
    /* Tolerance 2^-8: one float32 ulp at 2^16 (values up to 65535; the answer is a float32). */
    CHECK(worst <= 1.0 / 256, "random u16: worst error %.3g against the weighted sum (tol 2^-8)",
          worst);

    /* Whole index, one pixel per sample: the samples themselves, bit for bit. */
    for (int axis = 0; axis < 3; axis++) {
        int n[3] = {9, 11, 8}, ua = axis == 0 ? 1 : 0, va = axis == 2 ? 1 : 2;
        int idx = n[axis] / 2, w = n[ua], h = n[va], bad = 0;
        float *out = malloc((size_t)w * h * sizeof *out);
        CHECK(slice_resample(v, axis, idx, w, h, out, err) == 0, "slice: %s", err);
        for (int r = 0; r < h; r++)
            for (int c = 0; c < w; c++) {
                int ijk[3];
                ijk[axis] = idx, ijk[ua] = c, ijk[va] = r;
                if (out[r * w + c] != vol_at(v, vol_index(v, ijk[0], ijk[1], ijk[2]))) bad++;
            }
        CHECK(bad == 0, "axis %d index %d at its own size: %d pixels differ from the samples", axis,
              idx, bad);
        free(out);
    }
    vol_free(v);
}

static void test_refusals(void) {
    vol *v = make_mlin();
    if (!v) return;
    char err[256];
    float out[16];
    CHECK(slice_resample(v, 3, 0, 2, 2, out, err) == SLICE_EAXIS, "axis 3 refused");
    CHECK(slice_resample(v, -1, 0, 2, 2, out, err) == SLICE_EAXIS, "axis -1 refused");
    CHECK(slice_resample(v, 0, -0.001, 2, 2, out, err) == SLICE_EINDEX, "index < 0 refused");
    CHECK(slice_resample(v, 1, 4.0000001, 2, 2, out, err) == SLICE_EINDEX && strstr(err, "[0, 4]"),
          "index past ny-1 refused, naming the range: %s", err);
    CHECK(slice_resample(v, 2, NAN, 2, 2, out, err) == SLICE_EINDEX, "NaN index refused");
    CHECK(slice_resample(v, 2, 0, 0, 2, out, err) == SLICE_ESIZE, "width 0 refused");
    CHECK(slice_resample(v, 2, 0, 2, SLICE_MAX_DIM + 1, out, err) == SLICE_ESIZE,
          "height past the limit refused");
    CHECK(slice_resample(v, 1, 4, 2, 2, out, err) == 0, "the last slice (index ny-1) accepted");
    vol_free(v);
}

static void test_default_size(void) {
    char err[256];
    vol *v = vol_new(64, 64, 20, VOL_U8, 0.5, 0.5, 2, err);
    CHECK(v != NULL, "vol_new");
    if (!v) return;
    int w = 0, h = 0;
    slice_default_size(v, 2, &w, &h);
    CHECK(w == 64 && h == 64, "axial: %dx%d, want 64x64", w, h);
    w = h = 0;
    slice_default_size(v, 1, &w, &h); /* x by z: 31.5 mm by 38 mm at 0.5 mm */
    CHECK(w == 64 && h == 77, "coronal: %dx%d, want 64x77 (square 0.5 mm pixels)", w, h);
    w = 128, h = 0;
    slice_default_size(v, 0, &w, &h); /* y by z, width given: 127 * 38 / 31.5 + 1 = 154.2 */
    CHECK(w == 128 && h == 154, "sagittal at width 128: %dx%d, want 128x154", w, h);
    w = 0, h = 39;
    slice_default_size(v, 0, &w, &h); /* 38 * 31.5 / 38 + 1 = 32.5 -> 33 (round half up) */
    CHECK(w == 33 && h == 39, "sagittal at height 39: %dx%d, want 33x39", w, h);
    vol_free(v);
    v = vol_new(3000, 2, 2, VOL_U8, 1, 1, 1, err);
    CHECK(v != NULL, "vol_new 3000x2x2");
    if (!v) return;
    w = h = 0;
    slice_default_size(v, 2, &w, &h);
    CHECK(w == SLICE_MAX_DIM && h == 2, "capped: %dx%d, want %dx2", w, h, SLICE_MAX_DIM);
    vol_free(v);
}

static void test_window(void) {
    float x[] = {-5, 0, 25, 50, 100, 120, 49.9f};
    uint8_t g[7];
    slice_window(x, 7, 100, 50, g); /* [0, 100] onto 0..255 */
    uint8_t want[] = {0, 0, 64, 128, 255, 255, 127};
    int bad = 0;
    for (int i = 0; i < 7; i++) bad += g[i] != want[i];
    CHECK(bad == 0, "window 100 level 50: %d %d %d %d %d %d %d", g[0], g[1], g[2], g[3], g[4], g[5],
          g[6]);
    float y[] = {39, 40, 41};
    slice_window(y, 3, 2, 40, g); /* CT brain-like narrow window: [39, 41] */
    CHECK(g[0] == 0 && g[1] == 128 && g[2] == 255, "window 2 level 40: %d %d %d", g[0], g[1], g[2]);
}

/* One query through the parser: expect_ok, or the field it must name. */
static void query(const char *text, const char *field_want) {
    char buf[256], *keys[16], *vals[16];
    int n = 0;
    snprintf(buf, sizeof buf, "%s", text);
    for (char *s = strtok(buf, "&"); s && n < 16; s = strtok(NULL, "&")) {
        char *eq = strchr(s, '=');
        if (eq) *eq = '\0';
        keys[n] = s;
        vals[n++] = eq ? eq + 1 : "";
    }
    proto_slice_query q;
    char err[256] = "", field[64] = "";
    int rc = proto_slice_parse_query((const char *const *)keys, (const char *const *)vals, n,
                                     SLICE_MAX_DIM, &q, err, field);
    if (!field_want) {
        CHECK(rc == 0, "%s: refused: %s", text, err);
    } else {
        CHECK(rc == -1 && !strcmp(field, field_want) && strstr(err, field_want),
              "%s: want an error naming %s, got rc %d field '%s' err '%s'", text, field_want, rc,
              field, err);
    }
}

static void test_query(void) {
    proto_slice_query q;
    char err[256], field[64];
    const char *k[] = {"axis", "index", "width", "height", "window", "level", "format"};
    const char *v[] = {"y", "3.5", "100", "80", "400", "-40", "raw"};
    CHECK(proto_slice_parse_query(k, v, 7, SLICE_MAX_DIM, &q, err, field) == 0, "full: %s", err);
    CHECK(q.axis == 1 && q.has_index && q.index == 3.5 && q.width == 100 && q.height == 80 &&
              q.has_window && q.window == 400 && q.has_level && q.level == -40 &&
              q.format == SLICE_FMT_RAW,
          "full query parsed wrong");
    CHECK(proto_slice_parse_query(k, v, 1, SLICE_MAX_DIM, &q, err, field) == 0 && q.axis == 1 &&
              !q.has_index && !q.width && !q.has_window && q.format == SLICE_FMT_PNG,
          "axis alone: defaults");
    query("axis=z&index=0&format=png", NULL);
    query("index=3", "axis");
    query("axis=w", "axis");
    query("axis=xy", "axis");
    query("axis=z&index=abc", "index");
    query("axis=z&index=inf", "index");
    query("axis=z&index= 5", "index");
    query("axis=z&width=0", "width");
    query("axis=z&width=1.5", "width");
    query("axis=z&height=2049", "height");
    query("axis=z&window=0", "window");
    query("axis=z&window=-10", "window");
    query("axis=z&level=", "level");
    query("axis=z&format=jpeg", "format");
    query("axis=z&foo=1", "foo");
    query("axis=z&axis=x", "axis");
}

int main(void) {
    test_multilinear();
    test_random_u16();
    test_refusals();
    test_default_size();
    test_window();
    test_query();
    return CHECK_DONE();
}
