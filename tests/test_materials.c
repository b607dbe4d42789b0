/* test_materials.c - material sets and classification (core/materials.h), and the volume's brick
 * min/max grid and its argument checks (core/volume.h).
 *
 * Materials: mat_set_init sorts, merges touching boundaries, maps slots to materials (gaps -1),
 * and rejects bad input naming the material by the caller's index. Classification: a cell whose
 * corners span [min, max] is one material (or one gap) throughout exactly when slot(min) ==
 * slot(max); checked against a brute force written from the ranges alone, including corners all
 * in gaps that straddle a material and the (lo, hi] boundary cases. The float classification
 * (mat_slot on float corners against boundaries rounded down to float) must agree with the double
 * one on every float, for boundaries that are not floats.
 *
 * Volume: vol_finish's brick min/max is exactly the min/max of the samples the brick's cells
 * touch (so it bounds every trilinear value in the brick), on random volumes of every type with
 * sizes that are not multiples of VOL_BRICK; vol_new rejects bad dims, spacing, types and
 * oversize volumes with a message; vol_finish rejects non-finite samples. */
#include "../core/materials.h"
#include "../core/volume.h"
#include "check.h"

#include <float.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define RNG_SEED 0xA4093822299F31D0ull
#include "rng.h"

static mat M(double lo, double hi, float r, float g, float b, double w) {
    mat m = {lo, hi, {r, g, b}, w};
    return m;
}

/* ---- mat_set_init ---- */

static void test_sorting_and_slots(void) {
    char err[256] = "";
    mat_set s;
    /* Given out of order; (10, 20] and (20, 30] touch, (50, 60] stands alone. */
    mat in[3] = {M(50, 60, 0, 0, 1, 3), M(20, 30, 0, 1, 0, 2), M(10, 20, 1, 0, 0, 1)};
    CHECK(mat_set_init(&s, in, 3, err) == 0, "valid set rejected: %s", err);
    CHECK(s.n == 3, "n = %d", s.n);
    CHECK(s.m[0].lo == 10 && s.m[1].lo == 20 && s.m[2].lo == 50, "sorted by lo: %g %g %g",
          s.m[0].lo, s.m[1].lo, s.m[2].lo);
    CHECK(s.m[0].extinction == 1 && s.m[1].extinction == 2 && s.m[2].extinction == 3,
          "materials move with their ranges");
    /* Boundaries: 10, 20 (merged), 30, 50, 60. */
    double want[] = {10, 20, 30, 50, 60};
    CHECK(s.nb == 5, "nb = %d, want 5 (the touching boundary 20 merged)", s.nb);
    for (int k = 0; k < 5 && k < s.nb; k++) {
        CHECK(s.bd[k] == want[k], "bd[%d] = %g, want %g", k, s.bd[k], want[k]);
        CHECK(s.b[k] == (float)want[k], "b[%d] = %g", k, (double)s.b[k]);
    }
    /* Slots: (-inf,10] gap, (10,20] m0, (20,30] m1, (30,50] gap, (50,60] m2, (60,inf) gap. */
    int want_slot[] = {-1, 0, 1, -1, 2, -1};
    for (int k = 0; k <= 5; k++)
        CHECK(s.slot_mat[k] == want_slot[k], "slot_mat[%d] = %d, want %d", k, s.slot_mat[k],
              want_slot[k]);
    /* mat_of, with the (lo, hi] convention at every boundary. */
    struct {
        double v;
        int m;
    } cases[] = {{-1e30, -1},    {10, -1},
                 {10.000001, 0}, {15, 0},
                 {20, 0},        {20.0000001, 1},
                 {30, 1},        {30.5, -1},
                 {50, -1},       {nextafter(50, 51), 2},
                 {60, 2},        {nextafter(60, 61), -1},
                 {1e30, -1}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
        CHECK(mat_of(&s, cases[i].v) == cases[i].m, "mat_of(%.17g) = %d, want %d", cases[i].v,
              mat_of(&s, cases[i].v), cases[i].m);
}

static void test_single_and_many(void) {
    char err[256] = "";
    mat_set s;
    mat one = M(-5, 5, 0.5f, 0.5f, 0.5f, 0);
    CHECK(mat_set_init(&s, &one, 1, err) == 0, "one material: %s", err);
    CHECK(s.nb == 2 && s.slot_mat[0] == -1 && s.slot_mat[1] == 0 && s.slot_mat[2] == -1,
          "one material: nb %d", s.nb);
    /* MAT_MAX touching materials in reverse order: MAT_MAX + 1 boundaries. */
    mat many[MAT_MAX];
    for (int i = 0; i < MAT_MAX; i++) many[i] = M(MAT_MAX - i - 1, MAT_MAX - i, 0, 0, 0, 1);
    CHECK(mat_set_init(&s, many, MAT_MAX, err) == 0, "MAT_MAX materials: %s", err);
    CHECK(s.nb == MAT_MAX + 1, "touching chain: nb %d", s.nb);
    int ok = 1;
    for (int k = 1; k <= MAT_MAX; k++) ok &= s.slot_mat[k] == k - 1 && s.bd[k - 1] == k - 1;
    CHECK(ok && s.slot_mat[0] == -1 && s.slot_mat[MAT_MAX + 1] == -1, "touching chain slots");
    /* MAT_MAX disjoint materials: 2 MAT_MAX boundaries, gaps between. */
    for (int i = 0; i < MAT_MAX; i++) many[i] = M(3 * i, 3 * i + 1, 0, 0, 0, 1);
    CHECK(mat_set_init(&s, many, MAT_MAX, err) == 0, "disjoint MAT_MAX: %s", err);
    CHECK(s.nb == 2 * MAT_MAX, "disjoint chain: nb %d", s.nb);
    ok = 1;
    for (int k = 0; k <= 2 * MAT_MAX; k++) ok &= s.slot_mat[k] == (k % 2 ? k / 2 : -1);
    CHECK(ok, "disjoint chain slots alternate gap/material");
}

/* Every rejection names the material at fault by its index in the caller's order. */
static void expect_error(const mat *m, int n, const char *must1, const char *must2,
                         const char *what) {
    char err[256] = "";
    mat_set s;
    int rc = mat_set_init(&s, m, n, err);
    CHECK(rc == -1, "%s: accepted", what);
    CHECK(strstr(err, must1) != NULL, "%s: message \"%s\" lacks \"%s\"", what, err, must1);
    if (must2)
        CHECK(strstr(err, must2) != NULL, "%s: message \"%s\" lacks \"%s\"", what, err, must2);
}

static void test_errors(void) {
    mat ok = M(0, 1, 0, 0, 0, 1);
    mat a[4];
    /* Overlap: caller's indices 2 and 0 (sorted they are adjacent). */
    a[0] = M(0, 10, 0, 0, 0, 1), a[1] = M(50, 60, 0, 0, 0, 1), a[2] = M(5, 7, 0, 0, 0, 1);
    expect_error(a, 3, "materials[2]", "materials[0]", "overlap");
    /* Overlap found across a non-adjacent pair in the caller's order. */
    a[0] = M(100, 200, 0, 0, 0, 1), a[1] = M(0, 10, 0, 0, 0, 1), a[2] = M(150, 300, 0, 0, 0, 1);
    expect_error(a, 3, "materials[2]", "materials[0]", "overlap 2");
    /* Same lo. */
    a[0] = M(0, 10, 0, 0, 0, 1), a[1] = M(0, 5, 0, 0, 0, 1);
    expect_error(a, 2, "overlaps", NULL, "same lo");
    /* lo >= hi. */
    a[0] = ok, a[1] = M(5, 5, 0, 0, 0, 1);
    expect_error(a, 2, "materials[1]", "range", "lo == hi");
    a[1] = M(6, 5, 0, 0, 0, 1);
    expect_error(a, 2, "materials[1]", "range", "lo > hi");
    a[1] = M(NAN, 5, 0, 0, 0, 1);
    expect_error(a, 2, "materials[1]", "range", "lo NaN");
    a[1] = M(2, INFINITY, 0, 0, 0, 1);
    expect_error(a, 2, "materials[1]", "range", "hi inf");
    /* Colour out of [0, 1]. */
    a[1] = M(2, 3, 0, 1.5f, 0, 1);
    expect_error(a, 2, "materials[1]", "color", "colour > 1");
    a[1] = M(2, 3, 0, 0, -0.01f, 1);
    expect_error(a, 2, "materials[1]", "color", "colour < 0");
    a[1] = M(2, 3, NAN, 0, 0, 1);
    expect_error(a, 2, "materials[1]", "color", "colour NaN");
    /* Negative, infinite or NaN extinction. */
    a[1] = M(2, 3, 0, 0, 0, -1e-9);
    expect_error(a, 2, "materials[1]", "extinction", "negative extinction");
    a[1] = M(2, 3, 0, 0, 0, INFINITY);
    expect_error(a, 2, "materials[1]", "extinction", "infinite extinction");
    a[1] = M(2, 3, 0, 0, 0, NAN);
    expect_error(a, 2, "materials[1]", "extinction", "NaN extinction");
    /* Counts. */
    expect_error(a, 0, "materials", NULL, "no materials");
    mat big[MAT_MAX + 1];
    for (int i = 0; i <= MAT_MAX; i++) big[i] = M(2 * i, 2 * i + 1, 0, 0, 0, 1);
    expect_error(big, MAT_MAX + 1, "materials", NULL, "too many");
    /* Edge values accepted: colour 0 and 1, extinction 0, touching ranges. */
    char err[256];
    mat_set s;
    a[0] = M(0, 1, 0, 1, 1, 0), a[1] = M(1, 2, 1, 0, 0, 0);
    CHECK(mat_set_init(&s, a, 2, err) == 0, "edge values rejected: %s", err);
}

static void test_opacity(void) {
    CHECK(mat_extinction_from_opacity(0) == 0, "a = 0 -> w = 0");
    CHECK_NEAR(mat_extinction_from_opacity(0.5), log(2), 1e-15, "a = 0.5 -> ln 2");
    /* 1 - e^{-w} = a back again, to rounding. */
    for (double a = 1e-12; a < 1; a = a * 3 + 1e-3)
        CHECK_NEAR(-expm1(-mat_extinction_from_opacity(a)), a, 1e-15, "round trip");
}

/* ---- classification ---- */

/* Brute force from the ranges alone: values in [mn, mx] are all in one material, or all in no
 * material (then they lie in one gap, the interval being connected). */
static int brute_homogeneous(const mat *m, int n, double mn, double mx) {
    int meets = 0;
    for (int i = 0; i < n; i++) {
        if (m[i].lo < mn && mx <= m[i].hi) return 1; /* inside (lo, hi] */
        if (!(mx <= m[i].lo || mn > m[i].hi)) meets = 1;
    }
    return !meets;
}

static int homogeneous(const mat_set *s, float mn, float mx) {
    return mat_slot(s, mn) == mat_slot(s, mx);
}

static void test_classification_cases(void) {
    char err[256];
    mat_set s;
    mat m = M(30, 100, 1, 1, 1, 1);
    CHECK(mat_set_init(&s, &m, 1, err) == 0, "init: %s", err);
    struct {
        float mn, mx;
        int hom;
        const char *why;
    } cases[] = {
        {0, 20, 1, "all below, in the gap"},
        {120, 200, 1, "all above, in the gap"},
        {0, 200, 0, "corners in gaps straddling the material"},
        {20, 120, 0, "the same, closer"},
        {40, 90, 1, "inside the material"},
        {40, 100, 1, "max exactly hi belongs to the material"},
        {100, 100, 1, "exactly hi, a constant cell"},
        {30, 30, 1, "exactly lo, a constant cell, in the gap"},
        {30, 50, 0, "min exactly lo is in the gap below"},
        {20, 30, 1, "gap up to exactly lo"},
        {90, 100.0001f, 0, "just past hi"},
        {nextafterf(30, 31), 100, 1, "one float above lo to hi"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        CHECK(homogeneous(&s, cases[i].mn, cases[i].mx) == cases[i].hom, "[%g, %g] (%s): got %d",
              (double)cases[i].mn, (double)cases[i].mx, cases[i].why,
              homogeneous(&s, cases[i].mn, cases[i].mx));
        CHECK(brute_homogeneous(&m, 1, cases[i].mn, cases[i].mx) == cases[i].hom,
              "brute force disagrees with the case table at %zu", i);
    }
    /* Two touching materials: a cell spanning the shared boundary is complex even though both
     * sides are materials; one ending exactly on it is not. */
    mat two[2] = {M(0, 10, 1, 0, 0, 1), M(10, 20, 0, 1, 0, 1)};
    CHECK(mat_set_init(&s, two, 2, err) == 0, "init: %s", err);
    CHECK(!homogeneous(&s, 5, 15), "across a touching boundary");
    CHECK(homogeneous(&s, 5, 10), "up to a touching boundary");
    CHECK(homogeneous(&s, 10.5f, 20), "from above a touching boundary");
    CHECK(!homogeneous(&s, 10, 10.5f), "from exactly a touching boundary");
}

/* Random material sets and random corner intervals against the brute force. Corner values are
 * drawn near boundaries as well as at random, as floats (as vol_cell_corners gives them). */
static void test_classification_random(void) {
    int bad = 0, tested = 0, hom = 0;
    for (int set = 0; set < 500; set++) {
        mat m[8];
        int n = irange(1, 8);
        double x = urange(-100, 100);
        for (int i = 0; i < n; i++) {
            /* Touching about a third of the time; boundaries rarely floats. */
            double lo = (i && irange(0, 2) == 0) ? m[i - 1].hi : x + urange(0.01, 20);
            double hi = lo + urange(0.01, 30);
            m[i] = M(lo, hi, 0, 0, 0, 1);
            x = hi;
        }
        /* Shuffle: init must sort. */
        for (int i = n - 1; i > 0; i--) {
            int j = irange(0, i);
            mat t = m[i];
            m[i] = m[j];
            m[j] = t;
        }
        mat_set s;
        char err[256];
        if (mat_set_init(&s, m, n, err) != 0) {
            CHECK(0, "random set %d rejected: %s", set, err);
            continue;
        }
        for (int q = 0; q < 400; q++) {
            float v[2];
            for (int e = 0; e < 2; e++) {
                int kind = irange(0, 3);
                double b = s.bd[irange(0, s.nb - 1)];
                if (kind == 0)
                    v[e] = (float)urange(-120, x + 20);
                else if (kind == 1)
                    v[e] = (float)b; /* nearest float, either side */
                else if (kind == 2)
                    v[e] = nextafterf((float)b, irange(0, 1) ? INFINITY : -INFINITY);
                else
                    v[e] = (float)(b + urange(-0.5, 0.5));
                /* Often a narrow interval, as most cells are. */
                if (e == 1 && irange(0, 1)) v[1] = (float)(v[0] + urange(0, 3));
            }
            float mn = fminf(v[0], v[1]), mx = fmaxf(v[0], v[1]);
            int h = homogeneous(&s, mn, mx);
            int want = brute_homogeneous(m, n, mn, mx);
            hom += want;
            tested++;
            if (h != want) {
                bad++;
                if (bad < 5)
                    fprintf(stderr, "set %d: [%.9g, %.9g] classified %d, brute force %d\n", set,
                            (double)mn, (double)mx, h, want);
            }
            /* The single material of a homogeneous interval is the one of any value in it. */
            if (h) {
                int mm = s.slot_mat[mat_slot(&s, mn)];
                double mid = 0.5 * ((double)mn + mx);
                int w = -1;
                for (int i = 0; i < s.n; i++)
                    if (s.m[i].lo < mid && mid <= s.m[i].hi) w = i;
                if (mm != w) bad++;
            }
        }
    }
    CHECK(bad == 0, "%d of %d random intervals misclassified", bad, tested);
    CHECK(hom > tested / 5 && hom < tested * 4 / 5, "a useful mix: %d of %d homogeneous", hom,
          tested);
}

/* mat_slot(float v) == mat_slot_d((double)v) for every float v, for boundaries that are not
 * floats (100.3, -100.3, 1e-50 below the float range, 1e39 above it) and for ones that are. All
 * floats within 2000 ulps of each boundary are tried, plus random floats. Exact equality: the
 * float boundaries are rounded down so that the comparisons are the same (materials.h). */
static void test_float_double(void) {
    mat m[5] = {M(-100.3, -3.1, 0, 0, 0, 1), M(1e-50, 0.1, 0, 0, 0, 1), M(0.1, 100.3, 0, 0, 0, 1),
                M(256, 1e39, 0, 0, 0, 1), M(-1e300, -200.7, 0, 0, 0, 1)};
    mat_set s;
    char err[256];
    CHECK(mat_set_init(&s, m, 5, err) == 0, "init: %s", err);
    int bad = 0, tried = 0;
    for (int k = 0; k < s.nb; k++) {
        float f = (float)s.bd[k];
        if (!isfinite(f)) f = s.bd[k] > 0 ? FLT_MAX : -FLT_MAX;
        float lo = f, hi = f;
        for (int i = 0; i < 2000; i++)
            lo = nextafterf(lo, -INFINITY), hi = nextafterf(hi, INFINITY);
        for (float v = lo; v <= hi; v = nextafterf(v, INFINITY)) {
            tried++;
            if (mat_slot(&s, v) != mat_slot_d(&s, (double)v)) {
                bad++;
                if (bad < 5)
                    fprintf(stderr, "v = %.9g: float slot %d, double slot %d\n", (double)v,
                            mat_slot(&s, v), mat_slot_d(&s, (double)v));
            }
            if (v == FLT_MAX) break;
        }
    }
    for (int i = 0; i < 100000; i++) {
        uint32_t bits = (uint32_t)rng_u64();
        float v;
        memcpy(&v, &bits, sizeof v);
        if (isnan(v)) continue;
        tried++;
        bad += mat_slot(&s, v) != mat_slot_d(&s, (double)v);
    }
    CHECK(bad == 0, "float and double slots differ on %d of %d floats", bad, tried);
    /* The rounded-down boundary is a float <= the double one, and the next float is above it. */
    for (int k = 0; k < s.nb; k++)
        CHECK((double)s.b[k] <= s.bd[k] && (double)nextafterf(s.b[k], INFINITY) > s.bd[k],
              "b[%d] = %.9g is not the largest float <= %.17g", k, (double)s.b[k], s.bd[k]);
    /* The classic case: 100.3 is between two floats; the float just below 100.3 is in the
     * material (<= hi), the float just above is not. Material indices are in sorted order
     * (mat_set.m is sorted by lo): (0.1, 100.3] is s.m[3]. */
    float below = (float)100.3;
    if ((double)below > 100.3) below = nextafterf(below, 0);
    CHECK(s.m[3].hi == 100.3 && mat_of(&s, below) == 3 && s.slot_mat[mat_slot(&s, below)] == 3,
          "float below 100.3");
    CHECK(s.slot_mat[mat_slot(&s, nextafterf(below, INFINITY))] == -1, "float above 100.3");
}

/* ---- volumes ---- */

static void fill_random(vol *v) {
    size_t n = (size_t)v->nx * v->ny * v->nz;
    for (size_t i = 0; i < n; i++) {
        uint64_t r = rng_u64();
        switch (v->type) {
        case VOL_U8:
            ((uint8_t *)v->data)[i] = (uint8_t)r;
            break;
        case VOL_U16:
            ((uint16_t *)v->data)[i] = (uint16_t)r;
            break;
        case VOL_I16:
            ((int16_t *)v->data)[i] = (int16_t)(uint16_t)r;
            break;
        default:
            ((float *)v->data)[i] = (float)urange(-1000, 1000);
            break;
        }
    }
    /* A smooth blob now and then, so that some bricks are narrow. */
    if (irange(0, 1))
        for (int k = 0; k < v->nz; k++)
            for (int j = 0; j < v->ny; j++)
                for (int i = 0; i < v->nx / 2; i++) {
                    size_t idx = vol_index(v, i, j, k);
                    switch (v->type) {
                    case VOL_U8:
                        ((uint8_t *)v->data)[idx] = 7;
                        break;
                    case VOL_U16:
                        ((uint16_t *)v->data)[idx] = 7;
                        break;
                    case VOL_I16:
                        ((int16_t *)v->data)[idx] = -7;
                        break;
                    default:
                        ((float *)v->data)[idx] = 7.5f;
                        break;
                    }
                }
}

/* Brick (a, b, c) covers cells [a B, min((a+1) B, cells)) per axis: samples a B .. min((a+1) B,
 * cells) inclusive. Its min/max must be exactly those samples' min/max (volume.h: "the min and
 * max over the samples its cells touch"), which bounds every sample of every cell in it. Also
 * checked: trilinear values at random points of random cells of the brick lie in it. */
static void test_bricks(void) {
    static const vol_type types[] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    int vols = 0, bad = 0, bricks = 0;
    for (int t = 0; t < 4; t++)
        for (int rep = 0; rep < 25; rep++) {
            int nx = irange(2, 3 * VOL_BRICK + 3), ny = irange(2, 2 * VOL_BRICK + 2),
                nz = irange(2, 2 * VOL_BRICK + 3);
            if (rep == 0) nx = ny = nz = 2;
            if (rep == 1) nx = VOL_BRICK + 1, ny = 2 * VOL_BRICK + 1, nz = VOL_BRICK; /* exact */
            char err[256];
            vol *v = vol_new(nx, ny, nz, types[t], 1, 0.5, 2, err);
            CHECK(v != NULL, "vol_new %dx%dx%d: %s", nx, ny, nz, err);
            if (!v) continue;
            fill_random(v);
            CHECK(vol_finish(v, err) == 0, "vol_finish: %s", err);
            vols++;
            int cells[3] = {nx - 1, ny - 1, nz - 1}, nb[3];
            for (int k = 0; k < 3; k++) nb[k] = (cells[k] + VOL_BRICK - 1) / VOL_BRICK;
            CHECK(v->bricks.bx == nb[0] && v->bricks.by == nb[1] && v->bricks.bz == nb[2],
                  "brick counts %d %d %d for %dx%dx%d", v->bricks.bx, v->bricks.by, v->bricks.bz,
                  nx, ny, nz);
            float gmin = INFINITY, gmax = -INFINITY;
            for (int k = 0; k < nz; k++)
                for (int j = 0; j < ny; j++)
                    for (int i = 0; i < nx; i++) {
                        float s = vol_at(v, vol_index(v, i, j, k));
                        gmin = fminf(gmin, s), gmax = fmaxf(gmax, s);
                    }
            CHECK(v->vmin == gmin && v->vmax == gmax, "value range [%g, %g] vs [%g, %g]",
                  (double)v->vmin, (double)v->vmax, (double)gmin, (double)gmax);
            for (int c = 0; c < nb[2]; c++)
                for (int b = 0; b < nb[1]; b++)
                    for (int a = 0; a < nb[0]; a++) {
                        int lo[3] = {a * VOL_BRICK, b * VOL_BRICK, c * VOL_BRICK}, hi[3];
                        for (int k = 0; k < 3; k++)
                            hi[k] = lo[k] + VOL_BRICK < cells[k] ? lo[k] + VOL_BRICK : cells[k];
                        float mn = INFINITY, mx = -INFINITY;
                        for (int k = lo[2]; k <= hi[2]; k++)
                            for (int j = lo[1]; j <= hi[1]; j++)
                                for (int i = lo[0]; i <= hi[0]; i++) {
                                    float s = vol_at(v, vol_index(v, i, j, k));
                                    mn = fminf(mn, s), mx = fmaxf(mx, s);
                                }
                        size_t bi = ((size_t)c * nb[1] + b) * nb[0] + a;
                        float bmn = v->bricks.min[bi], bmx = v->bricks.max[bi];
                        bricks++;
                        if (bmn != mn || bmx != mx) {
                            bad++;
                            if (bad < 5)
                                fprintf(stderr,
                                        "%s %dx%dx%d brick (%d %d %d): [%g, %g], samples [%g, "
                                        "%g]\n",
                                        vol_type_name(types[t]), nx, ny, nz, a, b, c, (double)bmn,
                                        (double)bmx, (double)mn, (double)mx);
                        }
                        /* Corners of every cell of the brick, and trilinear values inside. */
                        for (int k = lo[2]; k < hi[2]; k++)
                            for (int j = lo[1]; j < hi[1]; j++)
                                for (int i = lo[0]; i < hi[0]; i++) {
                                    float cc[8];
                                    vol_cell_corners(v, i, j, k, cc);
                                    double x = urand(), y = urand(), z = urand(), f = 0;
                                    for (int q = 0; q < 8; q++) {
                                        if (cc[q] < bmn || cc[q] > bmx) bad++;
                                        f += cc[q] * (q & 1 ? x : 1 - x) * (q & 2 ? y : 1 - y) *
                                             (q & 4 ? z : 1 - z);
                                    }
                                    /* Convex combination: within [min, max] up to rounding
                                     * (1e-12 relative to the largest magnitude). */
                                    double tol = 1e-12 * (fabs(bmn) + fabs(bmx) + 1);
                                    if (f < bmn - tol || f > bmx + tol) bad++;
                                }
                    }
            vol_free(v);
        }
    CHECK(bad == 0, "%d brick bounds wrong over %d bricks of %d volumes", bad, bricks, vols);
}

/* Corner order c[x + 2y + 4z] and vol_index's x-fastest layout. */
static void test_corners(void) {
    char err[256];
    vol *v = vol_new(3, 4, 5, VOL_I16, 1, 1, 1, err);
    CHECK(v != NULL, "vol_new: %s", err);
    if (!v) return;
    for (int k = 0; k < 5; k++)
        for (int j = 0; j < 4; j++)
            for (int i = 0; i < 3; i++)
                ((int16_t *)v->data)[(k * 4 + j) * 3 + i] = (int16_t)(100 * k + 10 * j + i - 200);
    CHECK(v->bytes == 3 * 4 * 5 * 2, "bytes %zu", v->bytes);
    float c[8];
    vol_cell_corners(v, 1, 2, 3, c);
    int ok = 1;
    for (int q = 0; q < 8; q++)
        ok &= c[q] == 100 * (3 + (q >> 2 & 1)) + 10 * (2 + (q >> 1 & 1)) + (1 + (q & 1)) - 200;
    CHECK(ok, "corner order");
    vol_free(v);
    vol_free(NULL); /* NULL safe */
}

static void expect_vol_error(int nx, int ny, int nz, int type, double sx, double sy, double sz,
                             const char *must, const char *what) {
    char err[256] = "";
    vol *v = vol_new(nx, ny, nz, (vol_type)type, sx, sy, sz, err);
    CHECK(v == NULL, "%s: accepted", what);
    vol_free(v);
    CHECK(err[0] != 0 && strstr(err, must) != NULL, "%s: message \"%s\" lacks \"%s\"", what, err,
          must);
}

static void test_vol_new_errors(void) {
    expect_vol_error(1, 4, 4, VOL_U8, 1, 1, 1, "dimensions", "nx = 1");
    expect_vol_error(4, 0, 4, VOL_U8, 1, 1, 1, "dimensions", "ny = 0");
    expect_vol_error(4, 4, -3, VOL_U8, 1, 1, 1, "dimensions", "nz < 0");
    expect_vol_error(VOL_MAX_DIM + 1, 4, 4, VOL_U8, 1, 1, 1, "dimensions", "nx too big");
    expect_vol_error(4, 4, 4, VOL_U8, 0, 1, 1, "spacing", "sx = 0");
    expect_vol_error(4, 4, 4, VOL_U8, 1, -1, 1, "spacing", "sy < 0");
    expect_vol_error(4, 4, 4, VOL_U8, 1, 1, NAN, "spacing", "sz NaN");
    expect_vol_error(4, 4, 4, VOL_U8, INFINITY, 1, 1, "spacing", "sx inf");
    expect_vol_error(4, 4, 4, 7, 1, 1, 1, "type", "unknown type");
    expect_vol_error(4, 4, 4, -1, 1, 1, 1, "type", "negative type");
    /* 2^14 x 2^14 x 17 > 2^32 samples: refused before any allocation. */
    expect_vol_error(VOL_MAX_DIM, VOL_MAX_DIM, 17, VOL_U8, 1, 1, 1, "samples", "too many samples");
    expect_vol_error(VOL_MAX_DIM, VOL_MAX_DIM, VOL_MAX_DIM, VOL_F32, 1, 1, 1, "samples",
                     "far too many samples");
    /* The largest extent per axis is accepted when the total is small. */
    char err[256];
    vol *v = vol_new(VOL_MAX_DIM, 2, 2, VOL_U8, 1, 1, 1, err);
    CHECK(v != NULL, "VOL_MAX_DIM x 2 x 2 refused: %s", err);
    vol_free(v);
    /* vol_finish refuses non-finite samples, naming the sample. */
    v = vol_new(3, 3, 3, VOL_F32, 1, 1, 1, err);
    if (v) {
        ((float *)v->data)[vol_index(v, 2, 1, 0)] = NAN;
        CHECK(vol_finish(v, err) == -1 && strstr(err, "(2, 1, 0)"), "NaN sample: \"%s\"", err);
        ((float *)v->data)[vol_index(v, 2, 1, 0)] = 0;
        ((float *)v->data)[vol_index(v, 0, 2, 2)] = -INFINITY;
        CHECK(vol_finish(v, err) == -1 && strstr(err, "(0, 2, 2)"), "inf sample: \"%s\"", err);
        vol_free(v);
    }
    /* Type names round-trip. */
    for (int t = 0; t < 4; t++) {
        vol_type o;
        CHECK(vol_type_parse(vol_type_name((vol_type)t), &o) == 0 && (int)o == t, "type %d", t);
    }
    vol_type o;
    CHECK(vol_type_parse("f64", &o) == -1, "unknown type name accepted");
}

int main(void) {
    test_sorting_and_slots();
    test_single_and_many();
    test_errors();
    test_opacity();
    test_classification_cases();
    test_classification_random();
    test_float_double();
    test_bricks();
    test_corners();
    test_vol_new_errors();
    return CHECK_DONE();
}
