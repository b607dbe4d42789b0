/* test_modes.c - transfer functions, shading, gradient opacity, MIP / MinIP / average,
 * isosurfaces and clipping: the coherent renderer against the reference, which implements each
 * of them independently (reference.c), on phantoms and random volumes of every sample type,
 * both projections, random cameras.
 *
 * Tolerances, and why (the coherent renderer here without early termination: its bound, 1/512,
 * comes on top and is tested in test_render.c; together they stay under the 1/255 target):
 * - Composite with ramps, shading or gradient opacity: max error <= 0.25/255. The coherent path
 *   integrates such pieces by 3-point Gauss-Legendre on parts of optical depth <= 0.25 (ramps)
 *   or adaptively (shading, gradient opacity: a part's rule against its halves', or where the
 *   shading is smooth against its 7-point Gauss-Kronrod extension, to 1e-5 over the
 *   transmittance in front); the reference by Richardson-extrapolated midpoint steps (96 per
 *   unit length, at most 0.01 of optical depth each) between the integrand's kinks (the
 *   factor's points, silhouettes), error ~1e-6. Over 60 random scenes per kind the worst seen was
 * 0.03/255 (ramps), 0.17/255 (shaded), 0.06/255 (gradient opacity).
 * - The same on harsher scenes (test_tf_harsh: plateaus, ramps up to an opacity of 1, a
 *   gradient-opacity factor that falls and rises, specular powers to 100): 0.5/255 shaded or
 *   with gradient opacity, 0.1/255 for ramps alone. Here the worst is 0.19, 0.04 and 0.02/255;
 *   before the checks they exercise (ramp_bends, the factor's kink splits, the cone on every
 *   unchecked part) it was 0.74, 1.08 and 0.13/255.
 * - MIP, MinIP, average: both are exact (the extreme at the cubic's ends and turning points; the
 *   integral of the cubic), so they agree to rounding: 1e-5.
 * - Isosurface: both find the first root exactly; a ray grazing the surface (a double root) may
 *   be a hit for one and a miss for the other by rounding, so up to 0.5 % of the pixels may
 *   differ; elsewhere colours agree to 1e-4 and depths to 1e-6 of the box size.
 * - A transfer function made of constant pieces renders bit-identically to the same materials.
 * - The fixed-step algorithm at step 0.05 is within a loose 0.1 of the reference in every
 *   mode: a check that it implements the same meaning, not an accuracy claim. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../core/image.h"
#include "../core/phantom.h"
#include "../core/render.h"
#include "../core/tf.h"
#include "check.h"

#define RNG_SEED 0x7a11ed5eedull
#include "rng.h"
#include "random_tf.h"

enum { W = 28, H = 22 };

/* The frame in tiles of `rows` rows on scratch s (NULL: a new one per tile). */
static float *render_on(const vol *v, const cam_params *cp, const mat_set *ms, const rc_options *o,
                        float *depth, rc_scratch *s, int rows) {
    char err[256];
    rc_frame f;
    if (rc_frame_init(&f, v, cp, ms, o, W, H, err)) {
        fprintf(stderr, "frame: %s\n", err);
        return NULL;
    }
    f.depth = depth;
    float *img = calloc((size_t)W * H * 4, sizeof(float));
    rc_stats st = {0};
    for (int y = 0; y < H; y += rows) {
        rc_scratch *t = s ? s : rc_scratch_new();
        rc_render_tile(&f, y, y + rows, img, &st, t);
        if (!s) rc_scratch_free(t);
    }
    rc_frame_destroy(&f);
    return img;
}

static float *render(const vol *v, const cam_params *cp, const mat_set *ms, const rc_options *o,
                     float *depth) {
    rc_scratch *s = rc_scratch_new();
    float *img = render_on(v, cp, ms, o, depth, s, 5);
    rc_scratch_free(s);
    return img;
}

static vol *random_vol(vol_type t, int n) {
    char err[256];
    vol *v = vol_new(n, n - 2, n + 1, t, urange(0.7, 1.3), urange(0.7, 1.3), urange(0.7, 1.3), err);
    size_t idx = 0;
    double cx = urange(0.3, 0.7), cy = urange(0.3, 0.7), cz = urange(0.3, 0.7);
    for (int k = 0; k < v->nz; k++)
        for (int j = 0; j < v->ny; j++)
            for (int i = 0; i < v->nx; i++, idx++) {
                double dx = (double)i / v->nx - cx, dy = (double)j / v->ny - cy,
                       dz = (double)k / v->nz - cz;
                double r = sqrt(dx * dx + dy * dy + dz * dz);
                double x = 200 * (1 - 1.8 * r) + urange(-25, 25);
                vol_set(v, idx, x < 0 ? 0 : x > 250 ? 250 : x);
            }
    vol_finish(v, err);
    return v;
}

static void random_camera(cam_params *cp) {
    cam_params_default(cp);
    cp->projection = urand() < 0.5 ? CAM_ORTHO : CAM_PERSPECTIVE;
    cp->azimuth = urange(-180, 180);
    cp->elevation = urange(-80, 80);
    cp->roll = urange(0, 360);
    cp->zoom = urange(0.8, 1.6);
    cp->fov = urange(20, 50);
}

static double maxdiff(const float *a, const float *b) {
    img_diff d;
    img_compare(a, b, (size_t)W * H, &d);
    return d.max_abs;
}

typedef struct tally {
    int cases;
    double worst;
} tally;

/* Coherent vs reference for one scene; returns the max error. Without early termination: what is
 * measured is the integration (termination's own bound, 1/512, is tested in test_render.c). */
static double vs_reference(const vol *v, const cam_params *cp, const mat_set *ms, rc_options o) {
    o.algorithm = RC_COHERENT;
    o.min_transmittance = 0;
    float *a = render(v, cp, ms, &o, NULL);
    o.algorithm = RC_REFERENCE;
    float *b = render(v, cp, ms, &o, NULL);
    double e = a && b ? maxdiff(a, b) : INFINITY;
    free(a), free(b);
    return e;
}

/* vs_reference shaded, from a random camera: specular as given, the power too unless 0 (then
 * VTK's default). */
static double shaded_vs_reference(const vol *v, const mat_set *ms, double specular, double power) {
    cam_params cp;
    random_camera(&cp);
    rc_options o;
    rc_options_default(&o);
    o.shading.on = 1;
    o.shading.specular = specular;
    if (power > 0) o.shading.power = power;
    return vs_reference(v, &cp, ms, o);
}

/* Harsher scenes than random_tf's, of the kinds a random sweep over small volumes once found
 * the coherent path off the reference by 1-10/255: a ramp up to an opacity of 1 (where
 * w = -ln(1 - a) bends like a logarithm's pole: the ramp check, ramp_bends), a gradient-opacity
 * factor that falls and rises again (a narrow bump in the opacity where |g| dips: the kink
 * splits), shading up to a power of 100 (the unchecked parts' cone), on a volume of plateaus
 * (zero gradient inside them). */
static vol *plateau_vol(vol_type t, int n) {
    char err[256];
    vol *v = random_vol(t, n);
    size_t count = (size_t)v->nx * v->ny * v->nz;
    for (size_t i = 0; i < count; i++) vol_set(v, i, 40 * floor(vol_at(v, i) / 40));
    vol_finish(v, err);
    return v;
}

/* 12 random scenes, each rendered with a transfer function alone, shaded, and with gradient
 * opacity, against the reference: the worst of each in t[0..2]. harsh: plateau volumes and
 * random_tf_kind's harsh functions, specular powers 100, 10, 40 and 1. */
static void tf_scenes(int harsh, tally t[3]) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    static const double power[2][4] = {{10, 1, 40, 128}, {100, 10, 40, 1}};
    for (int it = 0; it < 12; it++) {
        vol *v = (harsh ? plateau_vol : random_vol)(types[it % 4], 14 + it % 5);
        mat_set ms;
        cam_params cp;
        rc_options o;
        rc_options_default(&o);
        random_camera(&cp);
        random_tf_kind(&ms, 0, harsh);
        double e = vs_reference(v, &cp, &ms, o);
        t[0].cases++, t[0].worst = fmax(t[0].worst, e);
        /* Shading with VTK's defaults and with other coefficients: a power of 1 to 128 (the
         * highlight's lobe narrows as 1 / sqrt(power), and the rule's checks with it). */
        o.shading.on = 1;
        o.shading.power = power[harsh][it % 4];
        if (harsh) {
            o.shading.specular = 0.2 + 0.15 * (it % 5);
        } else {
            o.shading.specular = it < 4 ? 0.2 : 0.3 + 0.1 * (it % 5);
            o.shading.diffuse = it < 4 ? 0.7 : 0.5 + 0.05 * (it % 7);
        }
        e = vs_reference(v, &cp, &ms, o);
        t[1].cases++, t[1].worst = fmax(t[1].worst, e);
        rc_options_default(&o);
        random_tf_kind(&ms, 1, harsh);
        e = vs_reference(v, &cp, &ms, o);
        t[2].cases++, t[2].worst = fmax(t[2].worst, e);
        vol_free(v);
    }
}

static void test_tf_composite(void) {
    tally t[3] = {{0, 0}, {0, 0}, {0, 0}};
    tf_scenes(0, t);
    CHECK(t[0].worst <= 0.25 / 255, "transfer functions: worst error %g (%.2f/255)", t[0].worst,
          t[0].worst * 255);
    CHECK(t[1].worst <= 0.25 / 255, "shaded transfer functions: worst error %g (%.2f/255)",
          t[1].worst, t[1].worst * 255);
    CHECK(t[2].worst <= 0.25 / 255, "gradient opacity: worst error %g (%.2f/255)", t[2].worst,
          t[2].worst * 255);
    fprintf(stderr,
            "  composite vs reference, worst: tf %.3f/255, shaded %.3f/255, gradient "
            "opacity %.3f/255 (%d cases each)\n",
            t[0].worst * 255, t[1].worst * 255, t[2].worst * 255, t[0].cases);
}

static void test_tf_harsh(void) {
    tally t[3] = {{0, 0}, {0, 0}, {0, 0}};
    tf_scenes(1, t);
    CHECK(t[0].worst <= 0.1 / 255, "steep transfer functions: worst error %g (%.2f/255)",
          t[0].worst, t[0].worst * 255);
    CHECK(t[1].worst <= 0.5 / 255, "steep shaded transfer functions: worst error %g (%.2f/255)",
          t[1].worst, t[1].worst * 255);
    CHECK(t[2].worst <= 0.5 / 255, "falling gradient opacity: worst error %g (%.2f/255)",
          t[2].worst, t[2].worst * 255);
    fprintf(stderr,
            "  harsher composite vs reference, worst: tf %.3f/255, shaded %.3f/255, gradient "
            "opacity %.3f/255 (%d cases each)\n",
            t[0].worst * 255, t[1].worst * 255, t[2].worst * 255, t[0].cases);
}

/* Ramps into an opacity of 1 seen closely: w = -ln(1 - a) has a pole there, and near it a part
 * short against the layer (a ray crossing a cell near a corner) holds a lot of optical depth
 * in a shape no three-node rule follows. Noise volumes, two points at opacity 1 (one as the
 * last, so that the ramp ends there) with steep ramps between, cameras zoomed in (many short
 * cell segments per ray), both projections, with and without shading. The bound is the harsh
 * scenes', 0.1/255 (shaded 0.5/255); the worst seen is 0.04/255. Without near_pole (coherent.c)
 * these scenes reach 0.15/255, and without the reference's halving toward the pole 0.23/255; a
 * random sweep had found a pixel 1.3/255 off (bench/sweep.py, seed 1401559). */
static void test_tf_pole(void) {
    tally t[2] = {{0, 0}, {0, 0}};
    for (int it = 0; it < 16; it++) {
        vol *v = random_vol(it % 2 ? VOL_U8 : VOL_F32, 11 + it % 4);
        size_t n = (size_t)v->nx * v->ny * v->nz;
        char err[256];
        for (size_t i = 0; i < n; i++) vol_set(v, i, urange(0, 250) * 0.4 + vol_at(v, i) * 0.6);
        vol_finish(v, err);
        tf_desc d;
        memset(&d, 0, sizeof d);
        d.ncolor = 2;
        d.color_v[0] = 0, d.color_v[1] = 250;
        for (int c = 0; c < 3; c++) d.color[0][c] = (float)urand(), d.color[1][c] = (float)urand();
        double p = urange(20, 60);
        d.nopacity = 5;
        double ov[5] = {p, p + urange(5, 30), p + urange(35, 60), p + urange(65, 90), 250};
        double oa[5] = {0, 1, urange(0, 0.5), 1, urange(0.3, 0.9)};
        for (int i = 0; i < 5; i++) d.opacity_v[i] = ov[i], d.opacity[i] = oa[i];
        d.unit_distance = urange(0.5, 5);
        mat_set ms;
        if (tf_build(&ms, &d, err)) fprintf(stderr, "tf: %s\n", err);
        cam_params cp;
        random_camera(&cp);
        cp.zoom = urange(1.5, 3);
        rc_options o;
        rc_options_default(&o);
        double e = vs_reference(v, &cp, &ms, o);
        t[0].cases++, t[0].worst = fmax(t[0].worst, e);
        o.shading.on = 1;
        e = vs_reference(v, &cp, &ms, o);
        t[1].cases++, t[1].worst = fmax(t[1].worst, e);
        vol_free(v);
    }
    CHECK(t[0].worst <= 0.1 / 255, "ramps to opacity 1: worst error %g (%.2f/255)", t[0].worst,
          t[0].worst * 255);
    CHECK(t[1].worst <= 0.5 / 255, "shaded ramps to opacity 1: worst error %g (%.2f/255)",
          t[1].worst, t[1].worst * 255);
    fprintf(stderr,
            "  ramps to opacity 1 vs reference, worst: %.3f/255, shaded %.3f/255 (%d each)\n",
            t[0].worst * 255, t[1].worst * 255, t[0].cases);
}

/* Shaded materials: the material model with shading integrates the colour along the segment. */
static void test_shaded_materials(void) {
    char err[256];
    vol *v = ph_new(PH_NESTED, 20, err);
    mat m[3] = {{30, 100, {0.2f, 0.4f, 1.0f}, 0.05},
                {100, 180, {1.0f, 0.85f, 0.5f}, 0.2},
                {180, 255, {1.0f, 0.3f, 0.25f}, 0.6}};
    mat_set ms;
    mat_set_init(&ms, m, 3, err);
    double worst = 0;
    for (int it = 0; it < 4; it++)
        worst = fmax(worst, shaded_vs_reference(v, &ms, it % 2 ? 0.5 : 0, 0));
    CHECK(worst <= 0.25 / 255, "shaded materials: worst error %g (%.2f/255)", worst, worst * 255);
    fprintf(stderr, "  shaded materials vs reference, worst %.3f/255\n", worst * 255);
    vol_free(v);
}

/* A transfer function of constant pieces is the material model: the same image, bit for bit. */
static void test_tf_steps_equal_materials(void) {
    char err[256];
    vol *v = ph_new(PH_TANGENT, 24, err);
    mat m[2] = {{30, 100, {0.2f, 0.4f, 1.0f}, -log1p(-0.2)},
                {100, 255, {1, 0.9f, 0.6f}, -log1p(-0.5)}};
    mat_set mm, mt;
    mat_set_init(&mm, m, 2, err);
    tf_desc t;
    memset(&t, 0, sizeof t);
    double ov[6] = {30, 30, 100, 100, 255, 255}, oa[6] = {0, 0.2, 0.2, 0.5, 0.5, 0};
    for (int i = 0; i < 6; i++) t.opacity_v[i] = ov[i], t.opacity[i] = oa[i];
    t.nopacity = 6;
    double cv[4] = {100, 100, 255, 255};
    float cc[4][3] = {{0.2f, 0.4f, 1}, {1, 0.9f, 0.6f}, {1, 0.9f, 0.6f}, {0, 0, 0}};
    for (int i = 0; i < 4; i++) t.color_v[i] = cv[i], memcpy(t.color[i], cc[i], sizeof cc[i]);
    t.ncolor = 4;
    t.unit_distance = 1;
    CHECK(tf_build(&mt, &t, err) == 0, "tf_build: %s", err);
    int differ = 0;
    for (int it = 0; it < 6; it++) {
        cam_params cp;
        random_camera(&cp);
        rc_options o;
        rc_options_default(&o);
        o.algorithm = it % 3 == 2 ? RC_REFERENCE : RC_COHERENT;
        float *a = render(v, &cp, &mm, &o, NULL), *b = render(v, &cp, &mt, &o, NULL);
        if (!a || !b || memcmp(a, b, (size_t)W * H * 4 * sizeof(float))) differ++;
        free(a), free(b);
    }
    CHECK(differ == 0, "%d of 6 images differ between steps and materials", differ);
    vol_free(v);
}

/* The single-value modes: exact in both, so they agree to rounding. */
static void test_value_modes(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    double worst[3] = {0, 0, 0};
    rc_mode modes[3] = {RC_MODE_MIP, RC_MODE_MINIP, RC_MODE_AVERAGE};
    for (int it = 0; it < 8; it++) {
        vol *v = random_vol(types[it % 4], 14 + it % 4);
        mat_set ms;
        random_tf(&ms, 0);
        cam_params cp;
        random_camera(&cp);
        for (int m = 0; m < 3; m++) {
            rc_options o;
            rc_options_default(&o);
            o.mode = modes[m];
            worst[m] = fmax(worst[m], vs_reference(v, &cp, &ms, o));
        }
        vol_free(v);
    }
    CHECK(worst[0] <= 1e-5, "MIP: worst error %g", worst[0]);
    CHECK(worst[1] <= 1e-5, "MinIP: worst error %g", worst[1]);
    CHECK(worst[2] <= 1e-5, "average: worst error %g", worst[2]);
}

/* The average's cell walk runs on across bricks whose samples vary and hands back to the brick
 * walk at a brick of one value (modes.c, rc_average_ray). Volumes of one value in a slab, a
 * bar and a box, random elsewhere, so that rays cross both kinds of brick, in and out, along
 * sample planes (azimuth 0, 90, 180 at elevation 0) and obliquely: coherent vs reference to
 * 1e-5 (both exact), and the frames must have crossed both kinds (the stats' uniform and
 * varying bricks), each sample type. */
static void test_average_bricks(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    double worst = 0;
    uint64_t uniform = 0, varying = 0;
    for (int it = 0; it < 8; it++) {
        char err[256];
        int n = 21 + it % 3;
        vol *v =
            vol_new(n, n + 2, n - 1, types[it % 4], urange(0.8, 1.2), 1, urange(0.8, 1.2), err);
        double c = floor(urange(60, 180));
        size_t idx = 0;
        for (int k = 0; k < v->nz; k++)
            for (int j = 0; j < v->ny; j++)
                for (int i = 0; i < v->nx; i++, idx++) {
                    int flat = i <= 8 || (j >= 12 && k <= 8) || (i >= 12 && i <= 16 && k >= 12);
                    vol_set(v, idx, flat ? c : urange(0, 250));
                }
        vol_finish(v, err);
        mat_set ms;
        random_tf(&ms, 0);
        cam_params cp;
        random_camera(&cp);
        if (it < 3) cp.azimuth = 90 * it, cp.elevation = 0, cp.roll = 0;
        rc_options o;
        rc_options_default(&o);
        o.mode = RC_MODE_AVERAGE;
        worst = fmax(worst, vs_reference(v, &cp, &ms, o));
        rc_frame f;
        if (rc_frame_init(&f, v, &cp, &ms, &o, W, H, err) == 0) {
            float *img = calloc((size_t)W * H * 4, sizeof(float));
            rc_stats st = {0};
            rc_scratch *s = rc_scratch_new();
            rc_render_tile(&f, 0, H, img, &st, s);
            uniform += st.bricks_uniform, varying += st.bricks_complex;
            rc_scratch_free(s);
            free(img);
            rc_frame_destroy(&f);
        }
        vol_free(v);
    }
    CHECK(worst <= 1e-5, "average across uniform and varying bricks: worst error %g", worst);
    CHECK(uniform > 0 && varying > 0, "the frames crossed %llu uniform and %llu varying bricks",
          (unsigned long long)uniform, (unsigned long long)varying);
}

/* A transfer function's step at the volume's largest value: MIP and average never exceed it, so
 * no pixel may take the colour above the step, in either renderer; an isosurface at that value
 * is never crossed, so no pixel may hit (the reference hit 10 here, and 844 of a random case). A
 * plateau's value evaluated by the cubic (MIP) or a constant path's mean (average) must not round a
 * hair past it: the phantom "nested" (regions of one value each) and a random sweep showed pixels
 * 113/255 and 220/255 apart that way (the coherent renderer, then the reference). */
static void test_value_step(void) {
    char err[256];
    vol *v = ph_new(PH_NESTED, 24, err);
    double top = v->vmax;
    tf_desc t;
    memset(&t, 0, sizeof t);
    t.ncolor = 4, t.nopacity = 4;
    double cv[4] = {0, top, top, top + 100};
    for (int i = 0; i < 4; i++) {
        t.color_v[i] = t.opacity_v[i] = cv[i];
        t.color[i][0] = i < 2 ? 0.2f : 1.0f, t.color[i][1] = 0.5f, t.color[i][2] = 0.5f;
        t.opacity[i] = i < 2 ? 0.5 : 0.9;
    }
    t.unit_distance = 1;
    mat_set ms;
    CHECK(tf_build(&ms, &t, err) == 0, "tf_build: %s", err);
    int above[2] = {0, 0}, pixels = 0;
    for (int it = 0; it < 8; it++) {
        cam_params cp;
        random_camera(&cp);
        if (it < 3) cp.azimuth = 90 * it, cp.elevation = 0, cp.roll = 0; /* rays in sample planes */
        for (int m = 0; m < 4; m++) {
            rc_options o;
            rc_options_default(&o);
            o.mode = m & 1 ? RC_MODE_AVERAGE : RC_MODE_MIP;
            o.algorithm = m & 2 ? RC_REFERENCE : RC_COHERENT;
            float *img = render(v, &cp, &ms, &o, NULL);
            for (int i = 0; img && i < W * H; i++) above[m >> 1] += img[4 * i] > 0.5f;
            pixels += m < 2 ? W * H : 0;
            free(img);
        }
    }
    CHECK(above[0] == 0 && above[1] == 0,
          "MIP / average pixels coloured above the volume's largest value: %d of %d (coherent), "
          "%d (reference)",
          above[0], pixels, above[1]);
    /* Nor does the value cross an iso value equal to the largest: no surface at all. */
    int hits[2] = {0, 0};
    for (int it = 0; it < 6; it++) {
        cam_params cp;
        random_camera(&cp);
        for (int a = 0; a < 2; a++) {
            rc_options o;
            rc_options_default(&o);
            o.mode = RC_MODE_ISO;
            o.iso = top;
            o.algorithm = a ? RC_REFERENCE : RC_COHERENT;
            float *img = render(v, &cp, &ms, &o, NULL);
            for (int i = 0; img && i < W * H; i++) hits[a] += img[4 * i] > 0.01f;
            free(img);
        }
    }
    CHECK(hits[0] == 0 && hits[1] == 0,
          "isosurface at the volume's largest value: %d (coherent), %d (reference) pixels hit",
          hits[0], hits[1]);
    vol_free(v);
}

static void test_isosurface(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    int pixels = 0, mismatched = 0;
    double worst_col = 0, worst_depth = 0;
    for (int it = 0; it < 10; it++) {
        vol *v = random_vol(types[it % 4], 14 + it % 5);
        mat_set ms;
        random_tf(&ms, 0);
        cam_params cp;
        random_camera(&cp);
        rc_options o;
        rc_options_default(&o);
        o.mode = RC_MODE_ISO;
        o.iso = urange(60, 160);
        o.shading.on = it % 2;
        float da[W * H], db[W * H];
        o.algorithm = RC_COHERENT;
        float *a = render(v, &cp, &ms, &o, da);
        o.algorithm = RC_REFERENCE;
        float *b = render(v, &cp, &ms, &o, db);
        double ext[3];
        vol_extent(v, ext);
        double size = sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
        for (int p = 0; a && b && p < W * H; p++) {
            pixels++;
            if (isnan(da[p]) != isnan(db[p])) {
                mismatched++;
                continue;
            }
            if (!isnan(da[p])) worst_depth = fmax(worst_depth, fabs(da[p] - db[p]) / size);
            for (int c = 0; c < 4; c++)
                worst_col = fmax(worst_col, fabs(a[p * 4 + c] - b[p * 4 + c]));
        }
        free(a), free(b);
        vol_free(v);
    }
    CHECK(mismatched * 200 <= pixels, "isosurface: %d of %d pixels hit in one and not the other",
          mismatched, pixels);
    CHECK(worst_depth <= 1e-6, "isosurface: worst depth difference %g of the box", worst_depth);
    CHECK(worst_col <= 1e-4, "isosurface: worst colour difference %g", worst_col);
}

/* Clip planes and the crop box, in every mode. */
static void test_clipping(void) {
    vol *v = random_vol(VOL_U8, 18);
    double ext[3];
    vol_extent(v, ext);
    double worst[5] = {0};
    rc_mode modes[5] = {RC_MODE_COMPOSITE, RC_MODE_MIP, RC_MODE_MINIP, RC_MODE_AVERAGE,
                        RC_MODE_ISO};
    for (int it = 0; it < 5; it++) {
        mat_set ms;
        random_tf(&ms, 0);
        cam_params cp;
        random_camera(&cp);
        rc_options o;
        rc_options_default(&o);
        o.clip.nplanes = 2;
        for (int i = 0; i < 2; i++)
            for (int k = 0; k < 3; k++) {
                o.clip.point[i][k] = urange(0.3, 0.7) * ext[k];
                o.clip.normal[i][k] = urange(-1, 1);
            }
        o.clip.crop = 1;
        for (int k = 0; k < 3; k++)
            o.clip.crop_lo[k] = urange(0, 0.2) * ext[k],
            o.clip.crop_hi[k] = urange(0.7, 1) * ext[k];
        for (int m = 0; m < 5; m++) {
            o.mode = modes[m];
            o.iso = 120;
            double e = vs_reference(v, &cp, &ms, o);
            /* The isosurface may differ at grazing rays: that mode is checked for colour with
             * the same tolerance only where both agree on a hit, above; here a loose bound. */
            worst[m] = fmax(worst[m], e);
        }
    }
    CHECK(worst[0] <= 0.25 / 255, "clipped composite: worst error %g", worst[0]);
    CHECK(worst[1] <= 1e-5 && worst[2] <= 1e-5 && worst[3] <= 1e-5,
          "clipped MIP / MinIP / average: worst errors %g %g %g", worst[1], worst[2], worst[3]);
    vol_free(v);
}

/* A plane keeps the side its normal points to: a plane through the middle with normal +x shows
 * only the half x >= middle; with -x, the other half. */
static void test_clip_side(void) {
    char err[256];
    vol *v = vol_new(8, 8, 8, VOL_U8, 1, 1, 1, err);
    for (int k = 0; k < 8; k++)
        for (int j = 0; j < 8; j++)
            for (int i = 0; i < 8; i++) vol_set(v, vol_index(v, i, j, k), i < 4 ? 50 : 200);
    vol_finish(v, err);
    mat m[2] = {{20, 100, {1, 0, 0}, 0.5}, {100, 255, {0, 0, 1}, 0.5}};
    mat_set ms;
    mat_set_init(&ms, m, 2, err);
    cam_params cp;
    cam_params_default(&cp); /* looks down -z: x to the right */
    rc_options o;
    rc_options_default(&o);
    o.clip.nplanes = 1;
    o.clip.point[0][0] = 3.5, o.clip.point[0][1] = 3.5, o.clip.point[0][2] = 3.5;
    o.clip.normal[0][0] = 1;
    float *a = render(v, &cp, &ms, &o, NULL);
    o.clip.normal[0][0] = -1;
    float *b = render(v, &cp, &ms, &o, NULL);
    /* The box spans the image's middle columns: left of centre (small x) red in b only, right
     * of it (large x) blue in a only. */
    int left = (H / 2) * W + W / 2 - 3, right = (H / 2) * W + W / 2 + 3;
    CHECK(a && b && a[left * 4] < 0.01 && b[left * 4] > 0.2,
          "normal +x removes the left half, -x keeps it (%g %g)", a ? a[left * 4] : -1,
          b ? b[left * 4] : -1);
    CHECK(a && b && a[right * 4 + 2] > 0.2 && b[right * 4 + 2] < 0.01,
          "normal +x keeps the right half, -x removes it (%g %g)", a ? a[right * 4 + 2] : -1,
          b ? b[right * 4 + 2] : -1);
    free(a), free(b);
    vol_free(v);
}

/* A clip plane on a face of the box, or two planes through one point facing apart, keep a path
 * of length 0 (a crop box of zero width is refused):
 * every ray misses (RC_THIN), in every renderer and mode. Rounding used to leave some rays a
 * path of 1e-15 that a MIP, MinIP or average showed at full strength: a random sweep found
 * pixels 20-255/255 off the reference that way (19 of its 159 hardest cases). Each of the six
 * faces, and six zero slabs, in the three modes and the composite, random cameras of both
 * projections: no pixel may differ from the background. */
static void test_clip_face(void) {
    vol *v = random_vol(VOL_U8, 12);
    double ext[3];
    vol_extent(v, ext);
    mat_set ms;
    random_tf(&ms, 0);
    rc_mode modes[4] = {RC_MODE_MIP, RC_MODE_MINIP, RC_MODE_AVERAGE, RC_MODE_COMPOSITE};
    rc_algorithm algs[2] = {RC_COHERENT, RC_REFERENCE};
    int hit[2] = {0, 0}, pixels = 0;
    for (int it = 0; it < 12; it++) {
        cam_params cp;
        random_camera(&cp);
        rc_options o;
        rc_options_default(&o);
        o.min_transmittance = 0;
        int face = it % 6, axis = face / 2;
        if (it < 6) {
            /* The plane on the face, its normal out of the box: it keeps the face alone. */
            o.clip.nplanes = 1;
            for (int k = 0; k < 3; k++) o.clip.point[0][k] = 0.5 * ext[k];
            o.clip.point[0][axis] = face % 2 ? ext[axis] : 0;
            o.clip.normal[0][axis] = face % 2 ? urange(0.2, 2) : -urange(0.2, 2);
        } else {
            /* Two planes through one point with opposite normals: the slab between them has
             * no thickness. Through a sample plane (even faces), or oblique. */
            o.clip.nplanes = 2;
            for (int k = 0; k < 3; k++) {
                o.clip.point[0][k] = urange(0.3, 0.7) * ext[k];
                o.clip.normal[0][k] = face % 2 ? urange(-1, 1) : k == axis;
            }
            if (face % 2 == 0) o.clip.point[0][axis] = floor(o.clip.point[0][axis]);
            for (int k = 0; k < 3; k++)
                o.clip.point[1][k] = o.clip.point[0][k], o.clip.normal[1][k] = -o.clip.normal[0][k];
        }
        for (int m = 0; m < 4; m++)
            for (int a = 0; a < 2; a++) {
                o.mode = modes[m];
                o.algorithm = algs[a];
                float *img = render(v, &cp, &ms, &o, NULL);
                for (int i = 0; img && i < W * H; i++)
                    for (int c = 0; c < 4; c++)
                        if (img[4 * i + c] != o.background[c]) {
                            hit[a]++;
                            break;
                        }
                if (a == 0) pixels += W * H;
                free(img);
            }
    }
    CHECK(hit[0] == 0 && hit[1] == 0,
          "a path of length 0: %d (coherent) and %d (reference) of %d pixels are not background",
          hit[0], hit[1], pixels);
    vol_free(v);
}

/* The tangent phantom of size n under transfer function t, whose opacity and gradient-opacity
 * points are set here from (ov, oa) and (gg, gf) (n of each; an opacity of 1 is taken as
 * MAT_OPACITY_MAX), from camera cp, shaded or not: coherent vs reference. */
static double band_vs_reference(int size, tf_desc *t, int n, const double *ov, const double *oa,
                                const double *gg, const double *gf, const cam_params *cp,
                                int shaded) {
    char err[256];
    vol *v = ph_new(PH_TANGENT, size, err);
    t->nopacity = t->ngrad = n;
    for (int i = 0; i < n; i++) {
        t->opacity_v[i] = ov[i], t->opacity[i] = oa[i] < 1 ? oa[i] : MAT_OPACITY_MAX;
        t->grad_g[i] = gg[i], t->grad_f[i] = gf[i];
    }
    mat_set ms;
    CHECK(v && tf_build(&ms, t, err) == 0, "phantom / tf_build: %s", err);
    if (!v) return INFINITY;
    rc_options o;
    rc_options_default(&o);
    o.shading.on = shaded;
    double e = vs_reference(v, cp, &ms, o);
    vol_free(v);
    return e;
}

/* A narrow band of the gradient-opacity factor: a bump in the opacity where |g| passes through
 * it, a small fraction of a unit long on a ray. A random sweep found the reference 9.6/255 off
 * the coherent path here (on this phantom, transfer function and view), and fixed steps of
 * 0.004 agreeing with the coherent path: the reference's midpoint steps smoothed the bump
 * over. It now cuts a piece where |g| crosses a point of the factor. Within 0.5/255. */
static void test_grad_band(void) {
    tf_desc t;
    memset(&t, 0, sizeof t);
    static const double cv[3] = {63.53, 148, 155.15};
    static const float cc[3][3] = {
        {0.3628f, 0.3626f, 0.2312f}, {0.1864f, 0.9757f, 0.8297f}, {0.0227f, 0.6953f, 0.6556f}};
    static const double ov[4] = {0, 81, 124.57, 142.44}, oa[4] = {0.0629, 0.2135, 0.0765, 1};
    static const double gg[4] = {0.980886, 1.899952, 2.056429, 2.286543}, gf[4] = {0, 0.1669, 1, 0};
    t.ncolor = 3, t.unit_distance = 1;
    for (int i = 0; i < 3; i++) t.color_v[i] = cv[i], memcpy(t.color[i], cc[i], sizeof t.color[i]);
    cam_params cp;
    cam_params_default(&cp);
    cp.projection = CAM_ORTHO;
    cp.azimuth = -111.128, cp.elevation = -79.967, cp.roll = -15.139, cp.zoom = 1.658;
    double e = band_vs_reference(32, &t, 4, ov, oa, gg, gf, &cp, 0);
    printf("  narrow gradient-opacity band: coherent vs reference %.3f/255\n", e * 255);
    CHECK(e <= 0.5 / 255, "narrow gradient-opacity band: %g (%.2f/255)", e, e * 255);
}

/* A band of the gradient-opacity factor 0.12 wide (in |g|, on a phantom whose gradients reach
 * 30), shaded, from a random sweep: |g| passes through the band over a short stretch of a
 * part, where the part's nodes fall either side of it. The coherent path halved such parts a
 * few times and was 3.4/255 off the reference at the sweep's 49^2 (fixed steps of 0.002 agreed
 * with the reference, 0.4/255), 0.65/255 at this test's 28x22; it now cuts each piece exactly
 * where |g| crosses a point of the factor (factor_kinks): 0.04 and 0.001/255. Within 0.25/255,
 * which the old code fails. */
static void test_grad_band_cut(void) {
    tf_desc t;
    memset(&t, 0, sizeof t);
    t.ncolor = 1, t.unit_distance = 2.2048;
    t.color_v[0] = 179.197, t.color[0][0] = 0.6905f, t.color[0][1] = 0.5051f;
    t.color[0][2] = 0.1269f;
    static const double ov[3] = {44, 47, 150}, oa[3] = {0.9719, 0.5749, 0.6716};
    static const double gg[3] = {3.796755, 3.85449, 3.912225}, gf[3] = {0, 1, 0};
    cam_params cp;
    cam_params_default(&cp);
    cp.projection = CAM_ORTHO;
    cp.explicit_eye = 1;
    static const double eye[3] = {26.5755, 28.4920, 22.4714}, ctr[3] = {13.4000, 11.4037, 11.9777},
                        up[3] = {0.7242, 1.4742, -0.8514};
    memcpy(cp.eye, eye, sizeof eye), memcpy(cp.center, ctr, sizeof ctr);
    memcpy(cp.up, up, sizeof up);
    double e = band_vs_reference(23, &t, 3, ov, oa, gg, gf, &cp, 1);
    printf("  gradient-opacity band crossed in a part: coherent vs reference %.3f/255\n", e * 255);
    CHECK(e <= 0.25 / 255, "gradient-opacity band crossed in a part: %g (%.2f/255)", e, e * 255);
}

/* Shaded and nearly opaque: a transfer function of one opacity point at 1 (-ln(1 - a) is 14 per
 * unit distance), so that a pixel is the shaded colour of a thin layer where its ray enters,
 * on random volumes (smooth, and noise) and cameras. A random sweep found the reference
 * 1.5-2.5/255 off the coherent path and fine fixed steps (which agreed) on such scenes: 96
 * midpoint steps per unit were too coarse for that extinction, and it did not cut its pieces
 * at silhouettes, where the light has a crease. It now takes steps of at most 0.01 in optical depth
 * and cuts where g.d changes sign (4.2/255 here before, 0.02 now). Within 0.5/255. */
static void test_opaque_shaded(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    double worst = 0;
    char err[256];
    for (int it = 0; it < 16; it++) {
        vol *v = random_vol(types[it % 4], 10 + it % 3);
        if (it % 2) { /* noise, every sample its own: silhouettes everywhere */
            size_t count = (size_t)v->nx * v->ny * v->nz;
            for (size_t i = 0; i < count; i++) vol_set(v, i, urange(0, 250));
            vol_finish(v, err);
        }
        tf_desc t;
        memset(&t, 0, sizeof t);
        t.ncolor = t.nopacity = 1;
        t.color_v[0] = 0, t.color[0][0] = t.color[0][1] = t.color[0][2] = 1;
        t.opacity_v[0] = urange(0, 50), t.opacity[0] = MAT_OPACITY_MAX;
        t.unit_distance = it % 4 < 2 ? 1 : 0.3;
        mat_set ms;
        CHECK(tf_build(&ms, &t, err) == 0, "tf_build: %s", err);
        worst = fmax(worst, shaded_vs_reference(v, &ms, it % 3 ? 0.5 : 0.9, it % 3 ? 10 : 1));
        vol_free(v);
    }
    printf("  opaque shaded layers: coherent vs reference, worst %.3f/255\n", worst * 255);
    CHECK(worst <= 0.5 / 255, "opaque shaded layers: worst error %g (%.2f/255)", worst,
          worst * 255);
}

/* Nearly opaque with a narrow band of the gradient-opacity factor: the bump in the opacity is
 * short and, at an opacity of 1, holds a lot of optical depth. A random sweep found the coherent
 * path 1.01/255 off the reference (and fine fixed steps) there when it halved such parts only 3
 * times near the factor's points (0.56/255 here); pieces are now cut exactly where |g| crosses
 * them (factor_kinks). Random volumes and cameras, the band at random gradient magnitudes:
 * under 0.2/255 now; within 0.5/255. */
static void test_opaque_grad_band(void) {
    double worst = 0;
    char err[256];
    for (int it = 0; it < 12; it++) {
        vol *v = random_vol(it % 2 ? VOL_I16 : VOL_F32, 12);
        tf_desc t;
        memset(&t, 0, sizeof t);
        t.ncolor = t.nopacity = 1;
        t.color_v[0] = 0, t.color[0][0] = t.color[0][1] = t.color[0][2] = 1;
        t.opacity_v[0] = urange(40, 120), t.opacity[0] = MAT_OPACITY_MAX;
        t.unit_distance = 1;
        double g = urange(10, 60);
        t.ngrad = 4;
        t.grad_g[0] = g, t.grad_f[0] = 1;
        t.grad_g[1] = g + urange(0.3, 2), t.grad_f[1] = 0;
        t.grad_g[2] = g + urange(20, 40), t.grad_f[2] = urange(0, 0.3);
        t.grad_g[3] = t.grad_g[2] + urange(2, 10), t.grad_f[3] = 0;
        mat_set ms;
        CHECK(tf_build(&ms, &t, err) == 0, "tf_build: %s", err);
        cam_params cp;
        random_camera(&cp);
        rc_options o;
        rc_options_default(&o);
        worst = fmax(worst, vs_reference(v, &cp, &ms, o));
        vol_free(v);
    }
    printf("  opaque, narrow gradient-opacity bands: coherent vs reference, worst %.3f/255\n",
           worst * 255);
    CHECK(worst <= 0.5 / 255, "opaque gradient-opacity bands: worst error %g (%.2f/255)", worst,
          worst * 255);
}

/* MIP and MinIP on plateaus (values in steps of 40), with a transfer function's colour step at
 * a plateau's value: the extreme along a ray that leaves or meets a plateau on a cell's face is
 * exactly the plateau's value, and which side of the step it takes decides the pixel. The
 * renderers evaluated the value on the face a rounding hair off it (the coordinate across the
 * face is 0 or 1 only up to the rounding of p0 + t v - c), and a random sweep's 82 such cases
 * were up to 255/255 apart; both now put points within 1e-9 of a face on it (split_snap, and
 * the reference's own ref_local). Random cameras and axis-aligned ones (rays in the sample
 * planes' directions). The renderers must agree within 1/255. */
static void test_extreme_step_at_plateau(void) {
    double worst = 0;
    char err[256];
    for (int it = 0; it < 16; it++) {
        vol *v = plateau_vol(it % 2 ? VOL_I16 : VOL_U8, 10 + it % 3);
        double P = 40 * (1 + it % 4); /* a plateau's value */
        tf_desc t;
        memset(&t, 0, sizeof t);
        t.ncolor = 4, t.nopacity = 1, t.unit_distance = 1;
        static const float cc[4][3] = {
            {0.2f, 0.3f, 0.9f}, {0.2f, 0.3f, 0.9f}, {0.9f, 0.8f, 0.1f}, {1, 1, 1}};
        double cv[4] = {0, P, P, 250};
        for (int i = 0; i < 4; i++) t.color_v[i] = cv[i], memcpy(t.color[i], cc[i], sizeof cc[i]);
        t.opacity_v[0] = 0, t.opacity[0] = 0.8;
        mat_set ms;
        CHECK(tf_build(&ms, &t, err) == 0, "tf_build: %s", err);
        cam_params cp;
        random_camera(&cp);
        if (it % 4 >= 2) { /* along the axes */
            cp.azimuth = 90.0 * (it % 4), cp.elevation = it % 8 < 4 ? 0 : 90, cp.roll = 0;
        }
        rc_options o;
        rc_options_default(&o);
        o.mode = it % 2 ? RC_MODE_MIP : RC_MODE_MINIP;
        worst = fmax(worst, vs_reference(v, &cp, &ms, o));
        vol_free(v);
    }
    printf("  MIP / MinIP with a colour step at a plateau's value: worst %.3f/255\n", worst * 255);
    CHECK(worst <= 1.0 / 255, "extreme at a plateau's step: worst error %g (%.2f/255)", worst,
          worst * 255);
}

/* An isosurface at the data's smallest value, on the phantom "tangent" (0 around a cube of 60):
 * the surface is where the value leaves 0, and it often leaves it exactly on the face between a
 * cell of corners all 0 and the next, where neither cell alone sees a crossing and the cubic's
 * value at the face is a rounding hair either side. The coherent path now carries the side of
 * iso the ray is on from cell to cell (and walks the whole path, not only the box of the mixed
 * bricks, so that it knows it where it enters that box). Cameras outside and inside the volume:
 * 705 of 3,696 pixels were a hit in one renderer and not the other before that, 12 after it;
 * with the values where a ray enters and leaves a cell taken on the face exactly (split_snap,
 * split_plan_make_to; the reference's ref_local), the last of which was a ray that leaves the
 * volume on a face of zeros, 0. At most 1 in 2,000. */
/* The pixels of an isosurface at iso on v, with shading, in `frames` random cameras (odd ones
 * perspective, from an eye inside the volume when inside) that are a hit in one renderer and
 * not the other: added to *mismatched, the pixels compared to *pixels. */
static void iso_hit_mismatches(const vol *v, double iso, int frames, int inside, int *pixels,
                               int *mismatched) {
    mat_set ms;
    memset(&ms, 0, sizeof ms);
    for (int it = 0; it < frames; it++) {
        cam_params cp;
        random_camera(&cp);
        if (it % 2 && inside) {
            cp.explicit_eye = 1, cp.up_default = 1;
            cp.projection = CAM_PERSPECTIVE, cp.fov = 90;
            for (int k = 0; k < 3; k++) cp.eye[k] = urange(1, 21), cp.center[k] = 11;
            cp.eye[it % 3] = urange(19, 21.5); /* in the 0 around the cube */
        }
        rc_options o;
        rc_options_default(&o);
        o.mode = RC_MODE_ISO;
        o.iso = iso;
        o.shading.on = 1;
        float da[W * H], db[W * H];
        o.algorithm = RC_COHERENT;
        float *a = render(v, &cp, &ms, &o, da);
        o.algorithm = RC_REFERENCE;
        float *b = render(v, &cp, &ms, &o, db);
        CHECK(a && b, "isosurface at %g: a frame failed", iso);
        for (int p = 0; a && b && p < W * H; p++, (*pixels)++)
            *mismatched += isnan(da[p]) != isnan(db[p]);
        free(a), free(b);
    }
}

static void test_iso_at_min(void) {
    char err[256];
    vol *v = ph_new(PH_TANGENT, 23, err);
    CHECK(v != NULL, "phantom: %s", err);
    if (!v) return;
    int pixels = 0, mismatched = 0;
    iso_hit_mismatches(v, 0, 6, 1, &pixels, &mismatched);
    printf("  isosurface at the data's minimum: %d of %d pixels hit in one renderer only\n",
           mismatched, pixels);
    CHECK(mismatched * 2000 <= pixels,
          "isosurface at the minimum: %d of %d pixels differ in hitting", mismatched, pixels);
    vol_free(v);
}

/* The same at a plateau whose value is not 0, met from above: random values from 100 to 2999
 * (int16) or -60.3 to 2838.7 (float) in the first layers along y (int16) or z (float), a
 * plateau of -1024 (-511.7) in the last one or three, and iso at the plateau's value. A ray that
 * starts above iso crosses it where it passes into the plateau, on the face between the two (or
 * where it leaves the volume on a face of the plateau). A lerp a + (b - a) p at p = 1 gives b only
 * up to rounding (exactly when b is 0, a + -a, or a and b are samples, as along x), and after the
 * lerps along x, 884.6... + (-1024 - 884.6...) may land a hair above -1024: a ray leaving a cell on
 * a face of the plateau's corners saw a hair above iso there. The reference, which looks at each
 * cell alone, then missed the crossing; the coherent path, which carries the side from cell to
 * cell, only where the ray leaves the volume on that face (a random sweep: 18 of 1600 pixels, seed
 * 1460386 of bench/sweep.py). With the lerps exact at both ends (split_lerp, ref_lerp) the two
 * agree. */
static void test_iso_at_plateau(void) {
    char err[256];
    int pixels = 0, mismatched = 0;
    for (int it = 0; it < 4; it++) {
        vol_type t = it % 2 ? VOL_F32 : VOL_I16;
        double plateau = t == VOL_I16 ? -1024 : -511.7, lo = t == VOL_I16 ? 100 : -60.3;
        int layers = it < 2 ? 1 : 3; /* of the plateau: where a ray passes into it, or leaves */
        vol *v = vol_new(12, 10 + it, 11, t, 1, urange(0.8, 1.2), 1, err);
        CHECK(v != NULL, "volume: %s", err);
        if (!v) continue;
        size_t idx = 0;
        for (int k = 0; k < v->nz; k++)
            for (int j = 0; j < v->ny; j++)
                for (int i = 0; i < v->nx; i++, idx++)
                    vol_set(v, idx,
                            (it % 2 ? k < v->nz - layers : j < v->ny - layers)
                                ? floor(urange(0, 2900)) + lo
                                : plateau);
        if (vol_finish(v, err)) {
            CHECK(0, "volume: %s", err);
            vol_free(v);
            continue;
        }
        iso_hit_mismatches(v, (float)plateau, 6, 0, &pixels, &mismatched);
        vol_free(v);
    }
    printf("  isosurface at a plateau of -1024 or -511.7, from above: %d of %d pixels hit in one "
           "renderer only\n",
           mismatched, pixels);
    CHECK(mismatched * 2000 <= pixels,
          "isosurface at a plateau's value: %d of %d pixels differ in hitting", mismatched, pixels);
}

/* An isosurface at the smallest value, where that value is one layer (z = k0) between values
 * mirrored about it (s(i, j, k0 - d) = s(i, j, k0 + d), random above it): the surface is the
 * layer, and on it every corner's gradient vanishes (the central differences across it are
 * equal samples, those along it a constant), so its shading is the zero gradient's (README:
 * n.l taken as 1, ambient + diffuse + specular: 0.8 here, white). A ray meets the layer where
 * the value falls to iso exactly on a cell's face. Newton's tolerance put the coherent path's
 * hit up to 1e-7 of a cell off it, and the reference's bisection stopped 1e-9 off, where its
 * coordinates stop being put on the face: each shaded it by the hair's gradient there, whose
 * direction the corners off the layer decide (a random sweep: 39/255 between the two). Both
 * now take a bracket's end at iso exactly as the root, and the coherent path snaps the hit's
 * cell coordinates as the reference does: every hit is 0.8 to rounding. */
static void test_iso_vanishing_gradient(void) {
    char err[256];
    int hits = 0, pixels = 0;
    double worst = 0;
    for (int it = 0; it < 4; it++) {
        vol_type t = it % 2 ? VOL_F32 : VOL_I16;
        int nz = 11, k0 = 5;
        vol *v = vol_new(12, 10 + it, nz, t, 1, urange(0.8, 1.2), 1, err);
        CHECK(v != NULL, "volume: %s", err);
        if (!v) continue;
        for (int d = 0; d <= k0; d++)
            for (int j = 0; j < v->ny; j++)
                for (int i = 0; i < v->nx; i++) {
                    double x = d == 0 ? -300.5 : floor(urange(-200, 900)) + (it % 2 ? 0.25 : 0);
                    vol_set(v, vol_index(v, i, j, k0 - d), x);
                    vol_set(v, vol_index(v, i, j, k0 + d), x);
                }
        if (vol_finish(v, err)) {
            CHECK(0, "volume: %s", err);
            vol_free(v);
            continue;
        }
        mat_set ms;
        memset(&ms, 0, sizeof ms);
        for (int c = 0; c < 4; c++) {
            cam_params cp;
            random_camera(&cp);
            /* facing the layer (A = E = 0 looks along -z) */
            cp.azimuth = urange(-50, 50) + (c % 2 ? 180 : 0), cp.elevation = urange(-40, 40);
            cp.zoom = urange(1.5, 2.2);
            rc_options o;
            rc_options_default(&o);
            o.mode = RC_MODE_ISO;
            o.iso = t == VOL_I16 ? -300 : -300.5; /* int16 stores -300.5 as -300 */
            o.shading.on = 1;
            o.shading.ambient = 0.3, o.shading.diffuse = 0.4, o.shading.specular = 0.1;
            for (int alg = 0; alg < 2; alg++) {
                o.algorithm = alg ? RC_REFERENCE : RC_COHERENT;
                float depth[W * H];
                float *img = render(v, &cp, &ms, &o, depth);
                CHECK(img != NULL, "isosurface on a vanishing gradient: a frame failed");
                for (int p = 0; img && p < W * H; p++, pixels++) {
                    if (isnan(depth[p])) continue;
                    hits++;
                    for (int q = 0; q < 3; q++) worst = fmax(worst, fabs(img[4 * p + q] - 0.8));
                }
                free(img);
            }
        }
        vol_free(v);
    }
    printf("  isosurface on a layer of vanishing gradient: %d hits of %d pixels, worst %.5f off "
           "the zero gradient's shade\n",
           hits, pixels, worst);
    CHECK(hits * 4 >= pixels, "isosurface on a vanishing gradient: only %d hits of %d", hits,
          pixels);
    CHECK(worst <= 1e-6, "isosurface on a vanishing gradient: a hit %g off the shade 0.8", worst);
}

/* The fixed-step algorithm means the same in every mode (a loose check). */
static void test_fixed_modes(void) {
    vol *v = random_vol(VOL_I16, 16);
    mat_set ms;
    random_tf(&ms, 0);
    cam_params cp;
    random_camera(&cp);
    double worst = 0;
    rc_mode modes[4] = {RC_MODE_COMPOSITE, RC_MODE_MIP, RC_MODE_MINIP, RC_MODE_AVERAGE};
    for (int m = 0; m < 4; m++) {
        rc_options o;
        rc_options_default(&o);
        o.mode = modes[m];
        o.shading.on = m == 0;
        o.step = 0.05;
        o.algorithm = RC_FIXED;
        float *a = render(v, &cp, &ms, &o, NULL);
        o.algorithm = RC_REFERENCE;
        float *b = render(v, &cp, &ms, &o, NULL);
        worst = fmax(worst, a && b ? maxdiff(a, b) : INFINITY);
        free(a), free(b);
    }
    CHECK(worst <= 0.1, "fixed step 0.05 against the reference: worst %g", worst);
    vol_free(v);
}

/* MIP and MinIP start each ray from the value where it passes nearest the previous ray's
 * extreme on the worker (modes.c, rc_extreme_ray): a bound, never the answer unless the ray
 * reaches it. The image must not depend on which ray came before: tiles of one row with a new
 * scratch each, tiles of 5 on one scratch, and one scratch left by another volume's MIP (its
 * point outside this volume, or anywhere in it) give the same bits. */
static void test_extreme_seed(void) {
    int differ = 0, cases = 0;
    for (int it = 0; it < 6; it++) {
        vol *v = random_vol(it % 2 ? VOL_F32 : VOL_U8, 13 + it), *other = random_vol(VOL_I16, 30);
        mat_set ms;
        random_tf(&ms, 0);
        cam_params cp, cq;
        random_camera(&cp);
        random_camera(&cq);
        for (int m = 0; m < 2; m++, cases++) {
            rc_options o;
            rc_options_default(&o);
            o.mode = m ? RC_MODE_MINIP : RC_MODE_MIP;
            rc_scratch *s = rc_scratch_new();
            float *a = render_on(v, &cp, &ms, &o, NULL, NULL, 1);
            float *b = render_on(v, &cp, &ms, &o, NULL, s, 5);
            free(render_on(other, &cq, &ms, &o, NULL, s, 3)); /* leaves its own extremes */
            float *c = render_on(v, &cp, &ms, &o, NULL, s, 7);
            size_t bytes = (size_t)W * H * 4 * sizeof(float);
            differ += !a || !b || !c || memcmp(a, b, bytes) || memcmp(a, c, bytes);
            free(a), free(b), free(c);
            rc_scratch_free(s);
        }
        vol_free(v), vol_free(other);
    }
    CHECK(differ == 0, "%d of %d MIP/MinIP frames depend on the rays before them", differ, cases);
}

int main(void) {
    test_tf_steps_equal_materials();
    test_tf_composite();
    test_tf_harsh();
    test_tf_pole();
    test_shaded_materials();
    test_value_modes();
    test_value_step();
    test_average_bricks();
    test_extreme_seed();
    test_isosurface();
    test_iso_at_min();
    test_iso_at_plateau();
    test_iso_vanishing_gradient();
    test_extreme_step_at_plateau();
    test_clipping();
    test_clip_side();
    test_clip_face();
    test_grad_band();
    test_grad_band_cut();
    test_opaque_shaded();
    test_opaque_grad_band();
    test_fixed_modes();
    return CHECK_DONE();
}
