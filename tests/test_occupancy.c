/* test_occupancy.c - the per-frame map of where rays can meet what is not blank
 * (core/occupancy.c).
 *
 * For random volumes (blobs in empty space, some reaching the volume's faces; every sample type;
 * unplaced and placed: rotated, sheared, mirrored), random cameras (both projections, zoom, an
 * eye inside the volume) and image sizes that are not multiples of the block: every pixel's
 * ray is walked brick by brick here (walk.h, the clipped box), and the first brick that is not
 * blank must begin at or after its block's lower bound and the last must end at or before its
 * upper bound. No tolerance: a bound that cuts a brick off is a wrong image. Then the images
 * (composite, and for one frame in six the shaded isosurface, whose classes make the bricks the
 * surface may pass through the ones that are not blank) with and without the map must be equal
 * (the walk starts later on the same bricks; seen
 * bit-identical, held to 1e-6 since the walk's parameters are sums that may round differently
 * from another start). A map that prunes nothing would pass both: the test also requires that
 * it moves the start of an eighth of the rays from an eye outside that meet something (these
 * volumes are small: a brick's sphere is a good part of the blank space in front; on the CT the
 * map takes out 60 % of the blank brick steps). Two threads rendering one frame's tiles at once
 * (one builds the map, the other starts without it) give the one thread's image. */
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "../core/clip.h"
#include "../core/render.h"
#include "../core/walk.h"
#include "check.h"

#define RNG_SEED 0x0cc0ba11ull
#include "rng.h"

/* Blobs in empty space; the first blob's centre (grid units) into at, where an eye inside the
 * volume is put so that it starts inside what is not blank (with big, that blob is large). */
static vol *blobs(vol_type t, int n, int placed, int big, double at[3]) {
    char err[256];
    vol *v = vol_new(n + irange(0, 5), n + irange(0, 5), n + irange(0, 5), t, urange(0.5, 2),
                     urange(0.5, 2), urange(0.5, 2), err);
    if (!v) return NULL;
    double c[4][3], r[4];
    for (int b = 0; b < 4; b++) {
        c[b][0] = urange(0, v->nx), c[b][1] = urange(0, v->ny), c[b][2] = urange(0, v->nz);
        r[b] = urange(2, n / 3.0);
    }
    if (big) r[0] = n / 3.0;
    for (int k = 0; k < 3; k++) at[k] = c[0][k];
    size_t idx = 0;
    for (int k = 0; k < v->nz; k++)
        for (int j = 0; j < v->ny; j++)
            for (int i = 0; i < v->nx; i++, idx++) {
                double x = 0;
                for (int b = 0; b < 4; b++) {
                    double dx = i - c[b][0], dy = j - c[b][1], dz = k - c[b][2];
                    x += 200 * exp(-(dx * dx + dy * dy + dz * dz) / (r[b] * r[b]));
                }
                vol_set(v, idx, x > 250 ? 250 : x);
            }
    if (vol_finish(v, err)) {
        vol_free(v);
        return NULL;
    }
    if (placed) {
        double a = urange(0, 6.28), m[3][3] = {{cos(a) * v->sx, -sin(a) * v->sy, 0.4 * v->sz},
                                               {sin(a) * v->sx, cos(a) * v->sy, 0},
                                               {0, 0.2 * v->sy, v->sz}};
        if (placed == 2)
            for (int k = 0; k < 3; k++) m[k][0] = -m[k][0]; /* mirrored */
        double o[3] = {urange(-30, 30), urange(-30, 30), urange(-30, 30)};
        if (vol_orient_set(v, m, o, 0, err)) fprintf(stderr, "orient: %s\n", err);
    }
    return v;
}

/* One material over (lo, 250]. */
static void one_material(mat_set *ms, double lo, double w) {
    char err[256];
    mat m = {lo, 250, {1, 0.8f, 0.6f}, w};
    if (mat_set_init(ms, &m, 1, err)) fprintf(stderr, "materials: %s\n", err);
}

static int blank(const cls_table *c, size_t bi) {
    unsigned b = c->brick[bi];
    return b != CLS_MIXED && !(c->material_slots >> b & 1);
}

/* Pixel (i, j)'s ray against the map: 1 when a bound cuts off a brick that is not blank.
 * *front gets the blank walk in front that the map saves (0 when it meets nothing). */
static int pixel_wrong(const rc_frame *f, int i, int j, double *front, int *meets) {
    const vol *v = f->v;
    const cls_table *c = f->cls;
    double org[3], dir[3], lo[3] = {0, 0, 0}, hi[3], t0, t1, sp[3] = {v->sx, v->sy, v->sz};
    vol_extent(v, hi);
    cam_ray(&f->camera, i, j, org, dir);
    *front = 0;
    *meets = 0;
    if (!clip_ray(org, dir, lo, hi, &t0, &t1) || !(t0 < t1)) return 0;
    walk_ray r;
    walk_ray_set(&r, org, dir, sp);
    walk w;
    int blo[3] = {0, 0, 0}, bhi[3] = {c->bx - 1, c->by - 1, c->bz - 1};
    walk_begin(&w, &r, t0, VOL_BRICK, blo, bhi);
    double first = INFINITY, last = -INFINITY;
    for (;;) {
        int ax = walk_axis(&w);
        double te = w.tn[ax] < t1 ? w.tn[ax] : t1;
        size_t bi = ((size_t)w.c[2] * c->by + w.c[1]) * c->bx + w.c[0];
        if (te > w.t && !blank(c, bi)) {
            first = w.t < first ? w.t : first;
            last = te;
        }
        if (te >= t1 || !walk_next(&w, ax)) break;
    }
    if (!(first <= last)) return 0;
    *meets = 1;
    const occ_map *m = &f->occ;
    size_t b = (size_t)(j / OCC_BLOCK) * m->bw + (size_t)(i / OCC_BLOCK);
    *front = m->lo[b] - t0 > 0 ? m->lo[b] - t0 : 0;
    return !(m->lo[b] <= first && m->hi[b] >= last);
}

static double image_diff(rc_frame *f) {
    size_t n = (size_t)f->width * f->height * 4;
    float *a = calloc(n, sizeof(float)), *b = calloc(n, sizeof(float));
    rc_scratch *s = rc_scratch_new();
    rc_stats st = {0};
    double d = INFINITY;
    if (a && b && s) {
        rc_render_tile(f, 0, f->height, a, &st, s);
        occ_destroy(&f->occ); /* the same frame without the map */
        rc_render_tile(f, 0, f->height, b, &st, s);
        d = 0;
        for (size_t k = 0; k < n; k++) d = fmax(d, fabs((double)a[k] - b[k]));
    }
    free(a), free(b), rc_scratch_free(s);
    return d;
}

static void test_bounds(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    long rays = 0, met = 0, met_out = 0, cut = 0, wrong_all = 0;
    double worst_img = 0;
    int built = 0, cases = 0;
    for (int it = 0; it < 48; it++) {
        double at[3];
        vol *v = blobs(types[it % 4], 24 + 4 * (it % 5), it % 3, it % 8 == 3, at);
        CHECK(v != NULL, "volume %d", it);
        if (!v) continue;
        double b0 = urange(20, 80), b1 = b0 + urange(10, 80);
        mat m[2] = {{b0, b1, {0.9f, 0.6f, 0.3f}, urange(0.01, 0.3)},
                    {b1 + urange(5, 20), 250, {1, 1, 0.9f}, urange(0.1, 1)}};
        mat_set ms;
        char err[256];
        if (mat_set_init(&ms, m, 1 + it % 2, err)) fprintf(stderr, "materials: %s\n", err);
        cam_params cp;
        cam_params_default(&cp);
        cp.projection = it % 2 ? CAM_PERSPECTIVE : CAM_ORTHO;
        cp.azimuth = urange(-180, 180), cp.elevation = urange(-85, 85), cp.roll = urange(0, 360);
        cp.zoom = urange(0.5, 3), cp.fov = urange(10, 70);
        cam_params_set_volume(&cp, v);
        int inside = it % 8 == 7 || it % 8 == 3;
        if (inside) {
            /* An eye inside the volume: in a blob (inside what is not blank, where no edge
             * brick lies around it), or anywhere in the box. */
            double ext[3], q[3], p[3], sp[3] = {v->sx, v->sy, v->sz};
            vol_extent(v, ext);
            for (int k = 0; k < 3; k++)
                q[k] = it % 8 == 3 ? at[k] * sp[k] : ext[k] * urange(0.3, 0.7);
            for (int k = 0; k < 3; k++)
                p[k] = cp.space.mapped ? cp.space.origin[k] + cp.space.d[k][0] * q[0] +
                                             cp.space.d[k][1] * q[1] + cp.space.d[k][2] * q[2]
                                       : q[k];
            cp.projection = CAM_PERSPECTIVE;
            cp.explicit_eye = 1, cp.up_default = 1;
            memcpy(cp.eye, p, sizeof p);
            for (int k = 0; k < 3; k++) cp.center[k] = p[k] + urange(-1, 1);
        }
        rc_options o;
        rc_options_default(&o);
        o.min_transmittance = 0;
        if (it % 6 == 5) {
            /* The isosurface: its classes make every brick the surface may pass through "not
             * blank", and the walk starts on the side the bricks before the first such lie. */
            o.mode = RC_MODE_ISO;
            o.iso = urange(30, 150);
            o.shading.on = 1;
        }
        /* Some large enough that a pixel is small against the bounds' margins. */
        int big = it % 4 == 3, W = (big ? 150 : 33) + irange(0, 30),
            H = (big ? 120 : 27) + irange(0, 30);
        rc_frame f;
        if (rc_frame_init(&f, v, &cp, &ms, &o, W, H, err)) {
            CHECK(0, "case %d: frame: %s", it, err);
            vol_free(v);
            continue;
        }
        cases++;
        if (occ_ready(&f.occ)) {
            built++;
            long wrong = 0;
            for (int j = 0; j < H; j++)
                for (int i = 0; i < W; i++) {
                    double front;
                    int meets;
                    wrong += pixel_wrong(&f, i, j, &front, &meets);
                    rays++, met += meets;
                    /* How much the map saves, where it may: an eye outside the volume. */
                    if (!inside) met_out += meets, cut += front > 0;
                }
            CHECK(wrong == 0, "case %d (%s, placed %d): %ld rays' bricks outside their bounds", it,
                  cp.projection == CAM_ORTHO ? "ortho" : "persp", it % 3, wrong);
            wrong_all += wrong;
            double d = image_diff(&f);
            CHECK(d <= 1e-6, "case %d: the image with the map differs by %.3g", it, d);
            worst_img = fmax(worst_img, d);
        }
        rc_frame_destroy(&f);
        vol_free(v);
    }
    CHECK(built >= cases * 3 / 4, "the map was built for only %d of %d frames", built, cases);
    CHECK(met > rays / 10, "only %ld of %ld rays meet what is not blank (vacuous)", met, rays);
    CHECK(cut > met_out / 8,
          "the map moved the start of only %ld of the %ld rays from outside that meet something",
          cut, met_out);
    printf("occupancy: %d frames (%d with a map), %ld rays, %ld meet bricks; of the %ld from an "
           "eye outside, %ld start later; %ld cut off; image difference %.2g\n",
           cases, built, rays, met, met_out, cut, wrong_all, worst_img);
}

/* Two threads render one frame's tiles at once: one builds the map in its first tile while the
 * other renders without it (make tsan runs this under ThreadSanitizer); the image is the one
 * thread's. */
typedef struct half {
    rc_frame *f;
    float *rgba;
    int first;
} half;

static void *render_half(void *p) {
    half *h = p;
    rc_scratch *s = rc_scratch_new();
    rc_stats st = {0};
    for (int y = h->first * 4; s && y < h->f->height; y += 8)
        rc_render_tile(h->f, y, y + 4, h->rgba, &st, s);
    rc_scratch_free(s);
    return NULL;
}

static void test_threads(void) {
    char err[256];
    double at[3];
    vol *v = blobs(VOL_I16, 48, 1, 0, at);
    mat_set ms;
    one_material(&ms, 30, 0.05);
    cam_params cp;
    cam_params_default(&cp);
    cp.projection = CAM_PERSPECTIVE, cp.azimuth = 33, cp.elevation = 21;
    if (v) cam_params_set_volume(&cp, v);
    rc_options o;
    rc_options_default(&o);
    enum { W = 160, H = 120 };
    size_t n = (size_t)W * H * 4;
    float *one = calloc(n, sizeof(float)), *two = calloc(n, sizeof(float));
    double d = INFINITY;
    for (int run = 0; v && one && two && run < 2; run++) {
        rc_frame f;
        if (rc_frame_init(&f, v, &cp, &ms, &o, W, H, err)) {
            CHECK(0, "frame: %s", err);
            break;
        }
        CHECK(atomic_load(&f.occ.state) == OCC_TODO, "no map to build for a %dx%d frame", W, H);
        half h[2] = {{&f, run ? two : one, 0}, {&f, run ? two : one, 1}};
        if (run == 0) {
            render_half(&h[0]), render_half(&h[1]);
        } else {
            pthread_t t[2];
            int ok = pthread_create(&t[0], NULL, render_half, &h[0]) == 0;
            ok = ok && pthread_create(&t[1], NULL, render_half, &h[1]) == 0;
            CHECK(ok, "pthread_create");
            if (ok) pthread_join(t[0], NULL), pthread_join(t[1], NULL);
            d = 0;
            for (size_t k = 0; k < n; k++) d = fmax(d, fabs((double)one[k] - two[k]));
        }
        rc_frame_destroy(&f);
    }
    CHECK(d <= 1e-6, "two threads' image differs from one thread's by %.3g", d);
    free(one), free(two);
    vol_free(v);
}

/* Frames that do not build a map: too few pixels for the edge bricks, and the modes that do not
 * walk the classes' blank bricks (they still render, without it). */
static void test_not_built(void) {
    char err[256];
    double at[3];
    vol *v = blobs(VOL_U8, 40, 0, 0, at);
    mat_set ms;
    one_material(&ms, 40, 0.1);
    cam_params cp;
    cam_params_default(&cp);
    rc_options o;
    rc_options_default(&o);
    rc_frame f;
    CHECK(v && rc_frame_init(&f, v, &cp, &ms, &o, 2, 2, err) == 0 && !occ_ready(&f.occ) &&
              f.cls->nedge > 4,
          "a 2x2 frame built a map for %zu edge bricks", v && f.cls ? f.cls->nedge : 0);
    if (v) rc_frame_destroy(&f);
    o.mode = RC_MODE_MIP;
    CHECK(v && rc_frame_init(&f, v, &cp, &ms, &o, 64, 64, err) == 0 && !occ_ready(&f.occ),
          "a MIP frame built a map");
    if (v) rc_frame_destroy(&f);
    vol_free(v);
}

int main(void) {
    test_bounds();
    test_threads();
    test_not_built();
    return CHECK_DONE();
}
