/* test_render.c - the three algorithms against each other on small volumes.
 *
 * The reference (reference.c) is checked against brute-force quadrature (fixed steps of 1/500
 * of a cell); the coherent renderer is checked against the reference over phantoms, random
 * volumes of every sample type, both projections and many cameras; reuse of split points and
 * tile height must not change the image. Tolerances are stated where they are used. */
#include <stdlib.h>
#include <string.h>

#include "../core/image.h"
#include "../core/phantom.h"
#include "../core/render.h"
#include "../core/tf.h"
#include "check.h"

static uint64_t rng = 88172645463325252ull;
static double rnd(void) {
    rng ^= rng << 13, rng ^= rng >> 7, rng ^= rng << 17;
    return (double)(rng >> 11) / 9007199254740992.0;
}

static float *render(const vol *v, const cam_params *cp, const mat_set *ms, const rc_options *o,
                     int w, int h, int tile_rows, rc_stats *st) {
    char err[256];
    rc_frame f;
    if (rc_frame_init(&f, v, cp, ms, o, w, h, err)) {
        fprintf(stderr, "frame: %s\n", err);
        return NULL;
    }
    float *img = calloc((size_t)w * h * 4, sizeof(float));
    rc_scratch *s = rc_scratch_new();
    rc_stats local = {0};
    for (int y = 0; y < h; y += tile_rows) rc_render_tile(&f, y, y + tile_rows, img, &local, s);
    if (st) *st = local;
    rc_scratch_free(s);
    rc_frame_destroy(&f);
    return img;
}

static double diff(const float *a, const float *b, int w, int h) {
    img_diff d;
    img_compare(a, b, (size_t)w * h, &d);
    return d.max_abs;
}

static vol *random_vol(vol_type t, int nx, int ny, int nz, double lo, double hi, int smooth) {
    char err[256];
    vol *v = vol_new(nx, ny, nz, t, 0.7 + rnd(), 0.7 + rnd(), 0.7 + rnd(), err);
    size_t n = (size_t)nx * ny * nz;
    for (size_t i = 0; i < n; i++) {
        double x = lo + (hi - lo) * rnd();
        if (smooth) { /* a blob: values fall off from the centre, plus noise */
            int a = (int)(i % nx), b = (int)(i / nx % ny), c = (int)(i / nx / ny);
            double dx = (a - nx / 2.0) / nx, dy = (b - ny / 2.0) / ny, dz = (c - nz / 2.0) / nz;
            double r = sqrt(dx * dx + dy * dy + dz * dz);
            x = lo + (hi - lo) * (1 - 1.6 * r) + 0.15 * (hi - lo) * (rnd() - 0.5);
            if (x < lo) x = lo;
            if (x > hi) x = hi;
        }
        vol_set(v, i, (double)x);
    }
    vol_finish(v, err);
    return v;
}

static void random_camera(cam_params *cp) {
    cam_params_default(cp);
    cp->projection = rnd() < 0.5 ? CAM_ORTHO : CAM_PERSPECTIVE;
    cp->azimuth = 360 * rnd() - 180;
    cp->elevation = 180 * rnd() - 90;
    cp->roll = 360 * rnd();
    cp->zoom = 0.7 + 1.5 * rnd();
    cp->fov = 15 + 50 * rnd();
}

static mat_set sphere_mats(void) {
    mat m[3] = {{30, 100, {0.2f, 0.4f, 1.0f}, 0.05},
                {100, 180, {1, 0.9f, 0.6f}, 0.2},
                {180, 255, {1, 0.2f, 0.2f}, 0.5}};
    mat_set ms;
    char err[256];
    mat_set_init(&ms, m, 3, err);
    return ms;
}

/* The reference against quadrature: fixed steps of 0.002 world units on a volume of unit-ish
 * spacing. The midpoint rule misclassifies at most one step per boundary crossing, so per
 * crossing the error is at most w * step (< 0.002 here); rays cross at most ~8 boundaries, so
 * 0.02 bounds it, and a wrong reference (a missed crossing, a wrong cell) errs by far more. */
static void test_reference_vs_quadrature(void) {
    vol *v = random_vol(VOL_U8, 9, 8, 7, 0, 255, 1);
    mat_set ms = sphere_mats();
    cam_params cp;
    cam_params_default(&cp);
    cp.azimuth = 20, cp.elevation = 35;
    rc_options o;
    rc_options_default(&o);
    o.min_transmittance = 0;
    o.algorithm = RC_REFERENCE;
    float *ref = render(v, &cp, &ms, &o, 24, 20, 4, NULL);
    o.algorithm = RC_FIXED;
    o.step = 0.002;
    float *quad = render(v, &cp, &ms, &o, 24, 20, 4, NULL);
    CHECK(diff(ref, quad, 24, 20) < 0.02, "reference vs quadrature: %g", diff(ref, quad, 24, 20));
    o.step = 0.5; /* and a coarse step is measurably worse, so the check has teeth */
    float *coarse = render(v, &cp, &ms, &o, 24, 20, 4, NULL);
    CHECK(diff(ref, coarse, 24, 20) > diff(ref, quad, 24, 20), "coarse step should be worse");
    free(ref), free(quad), free(coarse);
    vol_free(v);
}

/* Coherent (exact splits) against the reference with early termination off. Both are exact;
 * what separates them is rounding: the cubic expansion against direct trilinear evaluation
 * (~1e-12 relative), roots to 1e-12 of a cell, merged against separate exponentials, and the
 * float output (6e-8). 1e-5 leaves two orders of margin and is 400 times finer than one 8-bit
 * step, so any geometric mistake (a missed cell, a misplaced split) fails it. */
#define EXACT_TOL 1e-5

static void compare_coherent(const vol *v, const cam_params *cp, const mat_set *ms, int w, int h,
                             const char *what) {
    rc_options o;
    rc_options_default(&o);
    o.min_transmittance = 0;
    o.background[0] = 0.1f, o.background[1] = 0.2f, o.background[2] = 0.3f, o.background[3] = 0.5f;
    o.algorithm = RC_REFERENCE;
    float *ref = render(v, cp, ms, &o, w, h, h, NULL);
    o.algorithm = RC_COHERENT;
    rc_stats st;
    float *coh = render(v, cp, ms, &o, w, h, 4, &st);
    double e = diff(ref, coh, w, h);
    if (e > EXACT_TOL) { /* say where, and what a 0.001 step quadrature says there */
        img_diff dd;
        img_compare(ref, coh, (size_t)w * h, &dd);
        size_t px = dd.worst;
        o.algorithm = RC_FIXED;
        o.step = 0.001;
        float *fx = render(v, cp, ms, &o, w, h, h, NULL);
        fprintf(stderr,
                "worst pixel %zu (%zu,%zu): ref %.6f %.6f %.6f %.6f coh %.6f %.6f %.6f %.6f fixed "
                "%.6f %.6f %.6f %.6f\n",
                px, px % w, px / w, ref[px * 4], ref[px * 4 + 1], ref[px * 4 + 2], ref[px * 4 + 3],
                coh[px * 4], coh[px * 4 + 1], coh[px * 4 + 2], coh[px * 4 + 3], fx[px * 4],
                fx[px * 4 + 1], fx[px * 4 + 2], fx[px * 4 + 3]);
        free(fx);
        o.algorithm = RC_COHERENT;
    }
    CHECK(e <= EXACT_TOL, "%s: coherent vs reference max error %g (az %g el %g roll %g %s)", what,
          e, cp->azimuth, cp->elevation, cp->roll, cp->projection == CAM_ORTHO ? "ortho" : "persp");
    /* With the default early termination the error stays within the transmittance left. */
    o.min_transmittance = RC_DEFAULT_MIN_TRANSMITTANCE;
    float *early = render(v, cp, ms, &o, w, h, 4, NULL);
    e = diff(ref, early, w, h);
    CHECK(e <= RC_DEFAULT_MIN_TRANSMITTANCE + EXACT_TOL, "%s: early termination error %g", what, e);
    free(ref), free(coh), free(early);
}

static void test_phantoms(void) {
    char err[256];
    mat_set ms = sphere_mats();
    mat mml[2] = {{0.3, 0.5, {0.2f, 0.8f, 0.3f}, 0.8}, {0.5, 1.0, {0.9f, 0.9f, 0.9f}, 3.0}};
    mat_set msml;
    mat_set_init(&msml, mml, 2, err);
    ph_kind kinds[3] = {PH_TANGENT, PH_NESTED, PH_ML};
    for (int k = 0; k < 3; k++) {
        vol *v = ph_new(kinds[k], 24, err);
        CHECK(v != NULL, "phantom: %s", err);
        if (!v) continue;
        if (kinds[k] == PH_ML) v->sx = v->sy = v->sz = 1.0 / 12; /* small box, real extinctions */
        double angles[][3] = {{0, 0, 0}, {90, 0, 0}, {0, 90, 0}, {30, 20, 0}, {-135, -40, 25}};
        for (int p = 0; p < 2; p++)
            for (int a = 0; a < 5; a++) {
                cam_params cp;
                cam_params_default(&cp);
                cp.projection = p ? CAM_PERSPECTIVE : CAM_ORTHO;
                cp.azimuth = angles[a][0], cp.elevation = angles[a][1], cp.roll = angles[a][2];
                compare_coherent(v, &cp, kinds[k] == PH_ML ? &msml : &ms, 40, 32, "phantom");
            }
        vol_free(v);
    }
}

/* Random volumes of every type with several materials and gaps: many complex cells, many
 * boundaries per cell, random cameras (eye sometimes inside the box). */
static void test_random_volumes(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    double lo[4] = {0, 0, -1000, -1}, hi[4] = {255, 4000, 1000, 1};
    for (int t = 0; t < 4; t++)
        for (int rep = 0; rep < 6; rep++) {
            vol *v = random_vol(types[t], 5 + (int)(rnd() * 10), 5 + (int)(rnd() * 10),
                                5 + (int)(rnd() * 10), lo[t], hi[t], rep % 2);
            mat m[4];
            int n = 1 + (int)(rnd() * 4);
            double span = hi[t] - lo[t], at = lo[t] + span * 0.1 * rnd();
            for (int i = 0; i < n; i++) {
                double a = at + span * 0.05 * rnd(), b = a + span * (0.05 + 0.2 * rnd());
                if (rnd() < 0.3) a = at; /* touching ranges: a shared boundary */
                m[i] = (mat){a, b, {(float)rnd(), (float)rnd(), (float)rnd()}, 2.0 * rnd()};
                at = b;
            }
            mat_set ms;
            char err[256];
            CHECK(mat_set_init(&ms, m, n, err) == 0, "materials: %s", err);
            for (int c = 0; c < 3; c++) {
                cam_params cp;
                random_camera(&cp);
                if (c == 2 && cp.projection == CAM_PERSPECTIVE) { /* eye inside the box */
                    double ext[3];
                    vol_extent(v, ext);
                    cp.explicit_eye = 1;
                    for (int k = 0; k < 3; k++) {
                        cp.eye[k] = ext[k] * (0.3 + 0.4 * rnd());
                        cp.center[k] = ext[k] * rnd();
                        cp.up[k] = rnd() - 0.5;
                    }
                    cp.center[0] += 1; /* never equal to the eye */
                }
                compare_coherent(v, &cp, &ms, 24, 20, vol_type_name(types[t]));
            }
            vol_free(v);
        }
}

/* Blocks of constant value (5 samples wide, so their edges fall across brick boundaries):
 * many blank and one-material bricks, which the coherent walker passes in single jumps, mixed
 * with complex cells at the block edges. Exercises the jumps against the reference. */
static void test_brick_jumps(void) {
    char err[256];
    for (int rep = 0; rep < 4; rep++) {
        int n = 30 + rep * 7;
        vol *v = vol_new(n, n + 3, n - 4, VOL_U8, 1, 1.3, 0.8, err);
        uint8_t levels[4] = {0, 0, 70, 200};
        uint8_t *d = v->data;
        uint64_t seed = rng;
        for (int k = 0; k < v->nz; k++)
            for (int j = 0; j < v->ny; j++)
                for (int i = 0; i < v->nx; i++) {
                    uint64_t h = (uint64_t)(i / 5) * 73856093u ^ (uint64_t)(j / 5) * 19349663u ^
                                 (uint64_t)(k / 5) * 83492791u ^ seed;
                    h ^= h >> 13, h *= 0x9E3779B97F4A7C15ull, h ^= h >> 29;
                    d[vol_index(v, i, j, k)] = levels[h % 4];
                }
        vol_finish(v, err);
        mat m[2] = {{50, 100, {0.3f, 0.6f, 1.0f}, 0.05}, {100, 255, {1.0f, 0.8f, 0.3f}, 0.02}};
        mat_set ms;
        mat_set_init(&ms, m, 2, err);
        for (int c = 0; c < 4; c++) {
            cam_params cp;
            random_camera(&cp);
            if (c == 0) cp.azimuth = 0, cp.elevation = 0, cp.roll = 0; /* axis-aligned rays */
            compare_coherent(v, &cp, &ms, 40, 36, "brick jumps");
        }
        rc_options o;
        rc_options_default(&o);
        cam_params cp;
        cam_params_default(&cp);
        cp.azimuth = 33, cp.elevation = 21;
        rc_stats st;
        float *img = render(v, &cp, &ms, &o, 40, 36, 4, &st);
        CHECK(st.bricks_skipped > 0 && st.bricks_uniform > 0,
              "blocks: %llu bricks skipped, %llu uniform (want both > 0)",
              (unsigned long long)st.bricks_skipped, (unsigned long long)st.bricks_uniform);
        free(img);
        vol_free(v);
    }
}

/* Reuse on/off and the tile height change only which neighbour seeds a root; roots converge to
 * 1e-12 of a cell, so images agree far below 1e-5 (the bound for tile heights). */
static void test_reuse_and_tiles(void) {
    char err[256];
    vol *v = ph_new(PH_NESTED, 40, err);
    enum { W = 160, H = 120 }; /* about two rays per cell, so neighbours share cells */
    mat_set ms = sphere_mats();
    for (int p = 0; p < 2; p++) {
        cam_params cp;
        cam_params_default(&cp);
        cp.projection = p ? CAM_PERSPECTIVE : CAM_ORTHO;
        cp.azimuth = 25, cp.elevation = 15;
        rc_options o;
        rc_options_default(&o);
        o.reuse = 1;
        rc_stats on, off;
        float *a = render(v, &cp, &ms, &o, W, H, 8, &on);
        o.reuse = 0;
        float *b = render(v, &cp, &ms, &o, W, H, 8, &off);
        CHECK(diff(a, b, W, H) < 1e-6, "reuse on/off differ by %g", diff(a, b, W, H));
        CHECK(on.splits_reused > 0, "reuse on: no split point was reused");
        CHECK(off.splits_reused == 0, "reuse off: %llu reused",
              (unsigned long long)off.splits_reused);
        CHECK(on.splits_reused + on.splits_computed == off.splits_computed,
              "the same split points are found either way (%llu+%llu vs %llu)",
              (unsigned long long)on.splits_reused, (unsigned long long)on.splits_computed,
              (unsigned long long)off.splits_computed);
        o.reuse = 1;
        int rows[4] = {1, 3, 7, H};
        for (int r = 0; r < 4; r++) {
            float *c = render(v, &cp, &ms, &o, W, H, rows[r], NULL);
            CHECK(diff(a, c, W, H) < 1e-5, "tile rows %d differ by %g", rows[r], diff(a, c, W, H));
            free(c);
        }
        /* The bisection method too: its reuse test keeps the same tolerance e. */
        o.split = RC_SPLIT_BISECT;
        o.bisect_tol = 1e-3;
        o.min_transmittance = 0;
        float *bi = render(v, &cp, &ms, &o, W, H, 8, NULL);
        o.algorithm = RC_REFERENCE;
        float *ref = render(v, &cp, &ms, &o, W, H, 48, NULL);
        /* Bisection is not exact (it misses crossings that re-cross between samples), but on
         * these smooth spheres it stays within a few 8-bit steps. */
        CHECK(diff(bi, ref, W, H) < 0.05, "bisect vs reference %g", diff(bi, ref, W, H));
        free(a), free(b), free(bi), free(ref);
    }
    vol_free(v);
}

/* Frame validation: bad options are refused with a message naming them. */
static void test_frame_errors(void) {
    char err[256];
    vol *v = ph_new(PH_TANGENT, 16, err);
    mat_set ms = sphere_mats();
    cam_params cp;
    cam_params_default(&cp);
    rc_options o;
    rc_options_default(&o);
    rc_frame f;
    o.algorithm = RC_FIXED;
    o.step = 0;
    CHECK(rc_frame_init(&f, v, &cp, &ms, &o, 8, 8, err) != 0 && strstr(err, "step"), "step 0");
    o.step = 1e-9;
    CHECK(rc_frame_init(&f, v, &cp, &ms, &o, 8, 8, err) != 0 && strstr(err, "step"), "tiny step");
    rc_options_default(&o);
    o.min_transmittance = 1;
    CHECK(rc_frame_init(&f, v, &cp, &ms, &o, 8, 8, err) != 0 && strstr(err, "min_trans"), "tau");
    rc_options_default(&o);
    cp.zoom = 0;
    CHECK(rc_frame_init(&f, v, &cp, &ms, &o, 8, 8, err) != 0 && strstr(err, "zoom"), "zoom");
    vol_free(v);
}

/* Every vector width the CPU runs gives the same image, bit for bit: the batch kernels do the
 * scalar path's operations in the same order (no fused multiply-add), and so does modes.c's
 * x86-64-v3 build (rc_frame.simd picks it). Each sample type, each mode, the fixed algorithm
 * too (shaded: its gradients), both projections. */
static void test_simd_levels(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    rc_simd top = rc_simd_detect();
    int compared = 0, differ = 0, vdiffer = 0;
    for (int t = 0; t < 4; t++) {
        vol *v = random_vol(types[t], 17, 15, 13, 0, 200, 1);
        mat m[3] = {{20, 70, {0.3f, 0.9f, 0.2f}, 0.2},
                    {70, 120, {0.9f, 0.3f, 0.2f}, 0.5},
                    {120, 200, {1, 1, 1}, 1.5}};
        mat_set ms, ramp;
        char err[256];
        mat_set_init(&ms, m, 3, err);
        /* The single-value modes' colour by ramps, so that it follows the value (a material's
         * colour is one per range). */
        tf_desc td = {.ncolor = 3,
                      .color_v = {0, 90, 200},
                      .color = {{0, 0, 1}, {0, 1, 0}, {1, 0, 0}},
                      .nopacity = 2,
                      .opacity_v = {10, 200},
                      .opacity = {0.1, 0.9},
                      .unit_distance = 1};
        CHECK(tf_build(&ramp, &td, err) == 0, "tf: %s", err);
        for (int p = 0; p < 2 * 10; p++) {
            cam_params cp;
            cam_params_default(&cp);
            cp.projection = p % 2 ? CAM_PERSPECTIVE : CAM_ORTHO;
            cp.azimuth = 31 + 40 * t + 7 * p, cp.elevation = 22 - 11 * t;
            rc_options o;
            rc_options_default(&o);
            /* Each mode (the composite shaded with the fixed algorithm, the isosurface with
             * both), coherent and then fixed. */
            rc_mode modes[5] = {RC_MODE_COMPOSITE, RC_MODE_MIP, RC_MODE_MINIP, RC_MODE_AVERAGE,
                                RC_MODE_ISO};
            int mi = p / 2 % 5, fixed = p >= 10;
            o.mode = modes[mi];
            o.iso = 95.5;
            o.shading.on = o.mode == RC_MODE_ISO || (fixed && o.mode == RC_MODE_COMPOSITE);
            if (fixed) o.algorithm = RC_FIXED, o.step = 0.37;
            enum { W = 64, H = 48 };
            float *img[3] = {NULL, NULL, NULL};
            /* The MIP's and MinIP's extremes as doubles too (rc_frame.value): a difference in
             * the last bit of a value, which a colour may not show. */
            double *val[3] = {NULL, NULL, NULL};
            int extreme = o.mode == RC_MODE_MIP || o.mode == RC_MODE_MINIP;
            for (int level = 0; level <= (int)top; level++) {
                rc_frame f;
                const mat_set *fm =
                    o.mode == RC_MODE_COMPOSITE || o.mode == RC_MODE_ISO ? &ms : &ramp;
                if (rc_frame_init(&f, v, &cp, fm, &o, W, H, err)) {
                    CHECK(0, "frame: %s", err);
                    continue;
                }
                f.simd = (rc_simd)level;
                img[level] = calloc((size_t)W * H * 4, sizeof(float));
                if (extreme) f.value = val[level] = calloc((size_t)W * H, sizeof(double));
                rc_scratch *s = rc_scratch_new();
                rc_stats st = {0};
                for (int y = 0; y < H; y += 8) rc_render_tile(&f, y, y + 8, img[level], &st, s);
                rc_scratch_free(s);
                rc_frame_destroy(&f);
                if (level > 0) {
                    compared++;
                    if (memcmp(img[0], img[level], (size_t)W * H * 4 * sizeof(float))) differ++;
                    if (extreme && memcmp(val[0], val[level], (size_t)W * H * sizeof(double)))
                        vdiffer++;
                }
            }
            /* Something to compare: pixels that are not all the background. */
            int lit = 0;
            for (size_t i = 0; img[0] && i < (size_t)W * H * 4 && !lit; i++)
                lit = img[0][i] != img[0][i % 4];
            CHECK(lit, "type %d, case %d: the image is one colour", t, p);
            for (int level = 0; level < 3; level++) free(img[level]), free(val[level]);
        }
        vol_free(v);
    }
    CHECK(differ == 0, "%d of %d images differ between vector widths", differ, compared);
    CHECK(vdiffer == 0, "%d MIP or MinIP frames' values differ between vector widths", vdiffer);
    CHECK(compared == 4 * 2 * 10 * (int)top, "%d images compared", compared);
    if (top == RC_SIMD_BASE) fprintf(stderr, "NOTE this CPU has no AVX2: one width only\n");
}

/* A frame without a material set (or camera, options) is refused with a message, not a crash:
 * a model with no materials is an empty mat_set. */
static void test_frame_needs_materials(void) {
    char err[256] = "";
    vol *v = ph_new(PH_NESTED, 8, err);
    cam_params cp;
    cam_params_default(&cp);
    rc_options o;
    rc_options_default(&o);
    rc_frame f;
    CHECK(v && rc_frame_init(&f, v, &cp, NULL, &o, 4, 4, err) == -1 && err[0],
          "rc_frame_init with no material set: refused (%s)", err);
    vol_free(v);
}

int main(void) {
    test_frame_needs_materials();
    test_reference_vs_quadrature();
    test_phantoms();
    test_random_volumes();
    test_brick_jumps();
    test_reuse_and_tiles();
    test_simd_levels();
    test_frame_errors();
    return CHECK_DONE();
}
