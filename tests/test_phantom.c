/* test_phantom.c - the phantoms against their spec (phantom.h, and the spec the benchmarks
 * re-derive): dims, type and range; every sample against a reference written here from the spec
 * alone; analytic values at known points; ph_parse's accept and reject cases. */
#include "../core/phantom.h"
#include "check.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* ---- the spec, written out again independently of core/phantom.c ---- */

static double ref_occ(double sd, int n) {
    double o = 0.5 - sd * (n - 1) / 1.5;
    return o < 0 ? 0 : o > 1 ? 1 : o;
}

/* Signed distance to the cube [0.1, 0.9]^3, formulated per face rather than from the centre. */
static double ref_cube_sd(const double p[3]) {
    double out2 = 0, in = 1e30;
    int inside = 1;
    for (int a = 0; a < 3; a++) {
        double below = 0.1 - p[a], above = p[a] - 0.9;
        double d = below > above ? below : above; /* > 0 outside this slab */
        if (d > 0) out2 += d * d, inside = 0;
        if (-d < in) in = -d;
    }
    return inside ? -in : sqrt(out2);
}

static double ref_sphere_sd(const double p[3], double cx, double cy, double cz, double r) {
    return sqrt((p[0] - cx) * (p[0] - cx) + (p[1] - cy) * (p[1] - cy) + (p[2] - cz) * (p[2] - cz)) -
           r;
}

static double ref_sphere_scene(ph_kind kind, int n, int i, int j, int k) {
    double p[3] = {(double)i / (n - 1), (double)j / (n - 1), (double)k / (n - 1)};
    double v = 60 * ref_occ(ref_cube_sd(p), n);
    if (kind == PH_TANGENT) {
        v += (150 - v) * ref_occ(ref_sphere_sd(p, 0.3, 0.5, 0.5, 0.2), n);
        v += (220 - v) * ref_occ(ref_sphere_sd(p, 0.7, 0.5, 0.5, 0.2), n);
    } else {
        v += (150 - v) * ref_occ(ref_sphere_sd(p, 0.5, 0.5, 0.5, 0.35), n);
        v += (220 - v) * ref_occ(ref_sphere_sd(p, 0.5, 0.5, 0.5, 0.18), n);
    }
    return round(v);
}

static double ref_ml(int n, int i, int j, int k) {
    double x = 2.0 * i / (n - 1) - 1, y = 2.0 * j / (n - 1) - 1, z = 2.0 * k / (n - 1) - 1;
    double fm = 6, alpha = 0.25, r = sqrt(x * x + y * y);
    double rho_r = cos(2 * M_PI * fm * cos(M_PI * r / 2));
    return (1 - sin(M_PI * z / 2) + alpha * (1 + rho_r)) / (2 * (1 + alpha));
}

static float at(const vol *v, int i, int j, int k) {
    return vol_at(v, vol_index(v, i, j, k));
}

/* Every sample against the reference. u8 samples may differ by one where the exact value is a
 * rounding tie (v = m + 0.5 exactly, as at the tangent point for odd n): there the last bit of a
 * different but equally valid evaluation order decides; such samples must be very rare. */
static void check_all_samples(const vol *v, ph_kind kind, int n) {
    long off = 0, bad = 0;
    double worst = 0;
    for (int k = 0; k < n; k++)
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double got = at(v, i, j, k);
                double want =
                    kind == PH_ML ? ref_ml(n, i, j, k) : ref_sphere_scene(kind, n, i, j, k);
                double d = fabs(got - want);
                if (d > worst) worst = d;
                if (kind == PH_ML ? d > 1e-6 : d > 1)
                    bad++;
                else if (kind != PH_ML && d > 0)
                    off++;
            }
    CHECK(bad == 0, "kind %d n %d: %ld samples off the spec (worst %g)", (int)kind, n, bad, worst);
    CHECK(off <= 2, "kind %d n %d: %ld samples one off (only rounding ties may be)", (int)kind, n,
          off);
}

static void test_shapes(void) {
    const ph_kind kinds[3] = {PH_TANGENT, PH_NESTED, PH_ML};
    const int sizes[4] = {2, 3, 33, 64};
    char err[256];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 4; b++) {
            int n = sizes[b];
            err[0] = '\0';
            vol *v = ph_new(kinds[a], n, err);
            CHECK(v != NULL, "ph_new(%d, %d): %s", (int)kinds[a], n, err);
            if (!v) continue;
            CHECK(v->nx == n && v->ny == n && v->nz == n, "dims %dx%dx%d for n %d", v->nx, v->ny,
                  v->nz, n);
            CHECK(v->sx == 1 && v->sy == 1 && v->sz == 1, "spacing %g %g %g", v->sx, v->sy, v->sz);
            vol_type want = kinds[a] == PH_ML ? VOL_F32 : VOL_U8;
            CHECK(v->type == want, "type %s", vol_type_name(v->type));
            CHECK(v->bytes == (size_t)n * n * n * vol_type_size(want), "bytes %zu", v->bytes);
            CHECK(v->bricks.min != NULL && v->bricks.max != NULL, "vol_finish not done");
            if (kinds[a] == PH_ML) {
                CHECK(v->vmin >= 0 && v->vmax <= 1, "ML range [%g, %g]", v->vmin, v->vmax);
            } else if (n >= 33) {
                CHECK(v->vmin == 0 && v->vmax == 220, "kind %d range [%g, %g]", (int)kinds[a],
                      v->vmin, v->vmax);
            }
            check_all_samples(v, kinds[a], n);
            vol_free(v);
        }
}

static void test_known_values(void) {
    char err[256];
    /* n = 101: u = index / 100, so the centres are samples. */
    vol *t = ph_new(PH_TANGENT, 101, err);
    CHECK(t != NULL, "tangent 101: %s", err);
    if (t) {
        CHECK(at(t, 0, 0, 0) == 0, "corner %g", at(t, 0, 0, 0));
        CHECK(at(t, 100, 100, 100) == 0, "far corner %g", at(t, 100, 100, 100));
        CHECK(at(t, 5, 50, 50) == 0, "outside the cube by 5 samples: %g", at(t, 5, 50, 50));
        CHECK(at(t, 15, 15, 15) == 60, "deep in the cube: %g", at(t, 15, 15, 15));
        CHECK(at(t, 85, 85, 15) == 60, "deep in the cube: %g", at(t, 85, 85, 15));
        CHECK(at(t, 30, 50, 50) == 150, "centre of sphere A: %g", at(t, 30, 50, 50));
        CHECK(at(t, 70, 50, 50) == 220, "centre of sphere B: %g", at(t, 70, 50, 50));
        CHECK(at(t, 30, 62, 50) == 150, "inside sphere A: %g", at(t, 30, 62, 50));
        /* On the cube face x = 0.1 (away from the spheres) occupancy is 1/2. */
        CHECK(at(t, 10, 30, 30) == 30, "on the cube face: %g", at(t, 10, 30, 30));
        /* The ramp is 1.5 samples wide about the face: one sample out, occupancy
         * 0.5 - 1/1.5 clamps to 0; one sample in, 0.5 + 1/1.5 clamps to 1. */
        CHECK(at(t, 9, 30, 30) == 0, "one sample outside the face: %g", at(t, 9, 30, 30));
        CHECK(at(t, 11, 30, 30) == 60, "one sample inside the face: %g", at(t, 11, 30, 30));
        /* Tangent point: both sphere occupancies 1/2 over the cube: 60 -> 105 -> 162.5, a
         * rounding tie. */
        float tp = at(t, 50, 50, 50);
        CHECK(tp == 162 || tp == 163, "tangent point %g", tp);
        vol_free(t);
    }
    vol *s = ph_new(PH_NESTED, 101, err);
    CHECK(s != NULL, "nested 101: %s", err);
    if (s) {
        CHECK(at(s, 0, 0, 0) == 0, "corner %g", at(s, 0, 0, 0));
        CHECK(at(s, 15, 15, 15) == 60, "deep in the cube: %g", at(s, 15, 15, 15));
        CHECK(at(s, 50, 50, 50) == 220, "centre: %g", at(s, 50, 50, 50));
        CHECK(at(s, 50, 50, 76) == 150, "between the spheres: %g", at(s, 50, 50, 76));
        CHECK(at(s, 50, 50, 60) == 220, "inside the inner sphere: %g", at(s, 50, 50, 60));
        vol_free(s);
    }
    /* Default size, centres not on samples but deep inside. */
    vol *d = ph_new(PH_TANGENT, 128, err);
    CHECK(d != NULL, "tangent 128: %s", err);
    if (d) {
        CHECK(at(d, 0, 0, 0) == 0, "corner %g", at(d, 0, 0, 0));
        CHECK(at(d, 20, 20, 20) == 60, "deep in the cube %g", at(d, 20, 20, 20));
        CHECK(at(d, 38, 64, 64) == 150, "near centre A %g", at(d, 38, 64, 64));
        CHECK(at(d, 89, 64, 64) == 220, "near centre B %g", at(d, 89, 64, 64));
        vol_free(d);
    }
    vol *m = ph_new(PH_ML, 65, err);
    CHECK(m != NULL, "ml 65: %s", err);
    if (m) {
        /* Centre: x = y = z = 0, rho_r(0) = cos(12 pi) = 1: (1 - 0 + 0.25 * 2) / 2.5 = 0.6. */
        CHECK_NEAR(at(m, 32, 32, 32), 0.6, 1e-6, "ML centre");
        /* z = -1 (k = 0) on the axis: (1 + 1 + 0.5) / 2.5 = 1, the maximum. */
        CHECK_NEAR(at(m, 32, 32, 0), 1.0, 1e-6, "ML bottom of the axis");
        /* z = +1 (k = 64) on the axis: (1 - 1 + 0.5) / 2.5 = 0.2. */
        CHECK_NEAR(at(m, 32, 32, 64), 0.2, 1e-6, "ML top of the axis");
        /* (x, y, z) = (-0.6875, 0.25, 0.5625): the formula by hand. */
        double x = -0.6875, y = 0.25, z = 0.5625, r = sqrt(x * x + y * y);
        double want =
            (1 - sin(M_PI * z / 2) + 0.25 * (1 + cos(2 * M_PI * 6 * cos(M_PI * r / 2)))) / 2.5;
        CHECK_NEAR(at(m, 10, 40, 50), want, 1e-6, "ML at (10, 40, 50)");
        CHECK(m->vmax <= 1.0f && m->vmax > 0.99f, "ML max %g", m->vmax);
        CHECK(m->vmin >= 0.0f && m->vmin < 0.05f, "ML min %g", m->vmin);
        vol_free(m);
    }
}

static void test_deterministic(void) {
    char err[256];
    vol *a = ph_new(PH_TANGENT, 57, err), *b = ph_new(PH_TANGENT, 57, err);
    CHECK(a && b && a->bytes == b->bytes && memcmp(a->data, b->data, a->bytes) == 0,
          "two runs differ");
    vol_free(a);
    vol_free(b);
}

static void test_bad_args(void) {
    char err[256];
    const int bad[] = {-5, 0, 1, 1025, 100000};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        err[0] = '\0';
        vol *v = ph_new(PH_TANGENT, bad[i], err);
        CHECK(v == NULL && err[0], "n %d accepted", bad[i]);
        vol_free(v);
    }
    err[0] = '\0';
    vol *v = ph_new((ph_kind)7, 16, err);
    CHECK(v == NULL && err[0], "kind 7 accepted");
    vol_free(v);
}

static void test_parse(void) {
    struct {
        const char *s;
        int ret;
        ph_kind kind;
        int n;
    } cases[] = {
        {"phantom:tangent", 1, PH_TANGENT, 128},
        {"phantom:nested", 1, PH_NESTED, 128},
        {"phantom:ml", 1, PH_ML, 128},
        {"phantom:tangent:64", 1, PH_TANGENT, 64},
        {"phantom:nested:2", 1, PH_NESTED, 2},
        {"phantom:ml:1024", 1, PH_ML, 1024},
        {"phantom:ml:0256", 1, PH_ML, 256},
        {"phantom:", -1, 0, 0},
        {"phantom:foo", -1, 0, 0},
        {"phantom:tangentx", -1, 0, 0},
        {"phantom:Tangent", -1, 0, 0},
        {"phantom::64", -1, 0, 0},
        {"phantom:ml:", -1, 0, 0},
        {"phantom:ml:abc", -1, 0, 0},
        {"phantom:ml:64x", -1, 0, 0},
        {"phantom:ml:64:1", -1, 0, 0},
        {"phantom:ml:1", -1, 0, 0},
        {"phantom:ml:0", -1, 0, 0},
        {"phantom:ml:1025", -1, 0, 0},
        {"phantom:ml:-64", -1, 0, 0},
        {"phantom:ml:+64", -1, 0, 0},
        {"phantom:ml: 64", -1, 0, 0},
        {"phantom:ml:6.4", -1, 0, 0},
        {"phantom:ml:99999999999999999999999", -1, 0, 0},
        {"", 0, 0, 0},
        {"foo.nrrd", 0, 0, 0},
        {"/data/phantom:ml", 0, 0, 0},
        {"phantom", 0, 0, 0},
        {"phantomml", 0, 0, 0},
        {"Phantom:ml", 0, 0, 0},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        ph_kind kind = (ph_kind)99;
        int n = -99;
        char err[256] = "";
        int r = ph_parse(cases[i].s, &kind, &n, err);
        CHECK(r == cases[i].ret, "ph_parse(\"%s\") = %d, want %d (%s)", cases[i].s, r, cases[i].ret,
              err);
        if (cases[i].ret == 1 && r == 1)
            CHECK(kind == cases[i].kind && n == cases[i].n, "ph_parse(\"%s\"): kind %d n %d",
                  cases[i].s, (int)kind, n);
        if (cases[i].ret == -1)
            CHECK(err[0] != '\0' && strstr(err, cases[i].s) != NULL,
                  "ph_parse(\"%s\"): error \"%s\" should quote the spec", cases[i].s, err);
        if (cases[i].ret != 1)
            CHECK(kind == (ph_kind)99 && n == -99, "ph_parse(\"%s\") wrote its outputs",
                  cases[i].s);
    }
    ph_kind kind;
    int n;
    char err[256];
    CHECK(ph_parse(NULL, &kind, &n, err) == 0, "NULL is not a phantom spec");
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* Not a pass/fail check (sanitizer builds are slow), but the numbers are printed. */
static void report_speed(void) {
    const char *names[3] = {"tangent", "nested", "ml"};
    char err[256];
    for (int a = 0; a < 3; a++) {
        double t0 = now();
        vol *v = ph_new((ph_kind)a, 256, err);
        double t1 = now();
        CHECK(v != NULL, "%s 256: %s", names[a], err);
        printf("phantom:%s:256 in %.0f ms\n", names[a], (t1 - t0) * 1e3);
        vol_free(v);
    }
}

int main(void) {
    test_shapes();
    test_known_values();
    test_deterministic();
    test_bad_args();
    test_parse();
    report_speed();
    return CHECK_DONE();
}
