/* test_sortlast.c - sort-last rendering (core/sortlast.h): a volume cut into 1..6 slabs along z,
 * each slab rendered alone with rc_frame_init_part over a transparent background, the parts
 * combined with sl_combine and the background applied once, against the whole volume rendered
 * in one frame. Random volumes of every sample type, random cameras in both projections, placed
 * (rotated, sheared) and unplaced, transfer functions with and without shading and gradient
 * opacity, MIP, MinIP, average and isosurfaces. Slabs of phantoms and NRRDs read alone hold exactly
 * the whole's slices.
 *
 * Tolerances, and why:
 * - Composite without early termination: 2e-5 for plain transfer functions. The parts integrate
 *   the same segments, split at the cut planes (an exponential of a sum is the product of the
 *   exponentials); what differs is float rounding (each part's pixel is stored as float, T as
 *   1 - alpha). With shading or gradient opacity 5e-4: those pieces are integrated adaptively
 *   (a part against its halves, to 2e-4 over the transmittance in front, test_modes.c), and a cut
 *   moves where the pieces fall. Worst seen: 1.3e-4.
 * - Composite with the default early termination (1/512): 1/255, the bound: the whole
 *   ray stops once its transmittance is below 1/512, each part at its own (so the parts are
 *   never less exact); the pixels then differ by at most about 1/512 plus rounding.
 * - MIP / MinIP: 1e-5 (the extreme of the extremes is the extreme; the colour is computed once
 *   from the same double value).
 * - Average: 1e-5 on the colour and 1e-9 of the data's range on the mean (the parts' integrals
 *   are sums over their own cells, the cuts on cell planes: only rounding differs); a ray
 *   through a plateau keeps its value exactly.
 * - Isosurface: depths to 1e-6 of the box size and colours to 1e-4 on all but 0.5 % of the
 *   pixels: a ray grazing the surface (a double root), or a root on a cut plane, may be a hit
 *   in one rendering and a miss in the other by rounding (test_modes.c allows the same). */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include "../core/nrrd_load.h"
#include "../core/phantom.h"
#include "../core/render.h"
#include "../core/sortlast.h"
#include "../core/tf.h"
#include "check.h"

#define RNG_SEED 0x50f7a57ull
#include "rng.h"
#include "random_tf.h"

enum { W = 30, H = 24 };
#define NPIX ((long)W * H)

typedef struct out {
    float *rgba, *depth;
    double *value, *path;
} out;

static void out_free(out *o) {
    free(o->rgba), free(o->depth), free(o->value), free(o->path);
}

static int render_frame(rc_frame *f, out *o) {
    o->rgba = calloc((size_t)NPIX * 4, sizeof(float));
    o->depth = calloc((size_t)NPIX, sizeof(float));
    o->value = calloc((size_t)NPIX, sizeof(double));
    o->path = calloc((size_t)NPIX, sizeof(double));
    if (!o->rgba || !o->depth || !o->value || !o->path) return -1;
    f->depth = o->depth;
    f->value = o->value;
    f->path = o->path;
    rc_scratch *s = rc_scratch_new();
    rc_stats st = {0};
    for (int y = 0; y < H; y += 7) rc_render_tile(f, y, y + 7, o->rgba, &st, s);
    rc_scratch_free(s);
    return 0;
}

/* The whole volume in one frame. */
static int render_whole(const vol *v, const cam_params *cp, const mat_set *ms, const rc_options *o,
                        out *res) {
    char err[256];
    rc_frame f;
    if (rc_frame_init(&f, v, cp, ms, o, W, H, err)) {
        fprintf(stderr, "frame: %s\n", err);
        return -1;
    }
    int rc = render_frame(&f, res);
    rc_frame_destroy(&f);
    return rc;
}

/* The same in n slabs, combined; res->depth is the nearest part's for the isosurface, and
 * res->value the combined mean for the average. */
static int render_parts(const vol *v, const cam_params *cp, const mat_set *ms, const rc_options *o,
                        int n, out *res) {
    char err[256];
    double ext[3], sp[3] = {v->sx, v->sy, v->sz};
    vol_extent(v, ext);
    rc_options po = *o;
    memset(po.background, 0, sizeof po.background);
    out parts[8];
    const float *rgba[8], *depth[8];
    const double *value[8], *path[8];
    rc_frame f0;
    memset(&f0, 0, sizeof f0);
    int rc = 0;
    memset(parts, 0, sizeof parts);
    for (int r = 0; r < n && !rc; r++) {
        sl_slab sl;
        vol *sv = NULL;
        rc_frame f;
        rc = sl_slab_of(v->nz, sp, ext, r, n, &sl, err) ||
             !(sv = sl_slab_volume(v, sl.k0, sl.k1, err)) ||
             rc_frame_init_part(&f, sv, &sl.part, cp, ms, &po, W, H, err) ||
             render_frame(&f, &parts[r]);
        if (rc) fprintf(stderr, "part %d of %d: %s\n", r, n, err);
        rgba[r] = parts[r].rgba, depth[r] = parts[r].depth, value[r] = parts[r].value;
        path[r] = parts[r].path;
        if (!rc && r == 0)
            f0 = f;
        else if (!rc)
            rc_frame_destroy(&f);
        vol_free(sv);
    }
    if (!rc) {
        res->rgba = calloc((size_t)NPIX * 4, sizeof(float));
        res->depth = calloc((size_t)NPIX, sizeof(float));
        sl_combine(&f0, n, rgba, depth, value, path, 0, NPIX, res->rgba);
        sl_background(res->rgba, NPIX, o->background);
        if (o->mode == RC_MODE_AVERAGE) {
            /* The test's own weighting of the parts' means, and their paths' total. */
            res->value = calloc((size_t)NPIX, sizeof(double));
            res->path = calloc((size_t)NPIX, sizeof(double));
            for (long q = 0; res->value && res->path && q < NPIX; q++) {
                double sum = 0, len = 0;
                for (int r = 0; r < n; r++)
                    if (parts[r].path[q] > 0 && !isnan(parts[r].value[q]))
                        sum += parts[r].value[q] * parts[r].path[q], len += parts[r].path[q];
                res->value[q] = len > 0 ? sum / len : NAN;
                res->path[q] = len;
            }
            rc = !res->value || !res->path;
        }
        for (long q = 0; q < NPIX; q++) {
            float d = NAN;
            for (int r = 0; r < n; r++)
                if (!isnan(depth[r][q]) && !(d <= depth[r][q])) d = depth[r][q];
            res->depth[q] = d;
        }
        rc_frame_destroy(&f0);
    }
    for (int r = 0; r < n; r++) out_free(&parts[r]);
    return rc;
}

static vol *random_vol(vol_type t, int n, int placed) {
    char err[256];
    vol *v = vol_new(n, n - 2, n + 3, t, urange(0.7, 1.3), urange(0.7, 1.3), urange(0.7, 1.3), err);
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
    if (placed) {
        /* A rotation about z and a shear: the world is not the renderer's space. */
        double a = urange(0, 6.28), m[3][3] = {{cos(a) * v->sx, -sin(a) * v->sy, 0.3 * v->sz},
                                               {sin(a) * v->sx, cos(a) * v->sy, 0},
                                               {0, 0, v->sz}};
        double o[3] = {urange(-20, 20), urange(-20, 20), urange(-20, 20)};
        if (vol_orient_set(v, m, o, placed == 2, err)) fprintf(stderr, "orient: %s\n", err);
    }
    return v;
}

static void scene(vol **v, cam_params *cp, mat_set *ms, rc_options *o, int it) {
    static const vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    *v = random_vol(types[it % 4], 14 + it % 5, it % 3);
    cam_params_default(cp);
    cp->projection = it % 2 ? CAM_PERSPECTIVE : CAM_ORTHO;
    cp->azimuth = urange(-180, 180);
    cp->elevation = urange(-80, 80);
    cp->roll = urange(0, 360);
    cp->zoom = urange(0.8, 1.6);
    cp->fov = urange(20, 50);
    cam_params_set_volume(cp, *v);
    random_tf(ms, it % 4 == 3);
    rc_options_default(o);
    o->background[0] = 0.2f, o->background[1] = 0.1f, o->background[2] = 0.3f;
    o->background[3] = 1;
    o->shading.on = it % 3 == 1;
}

/* scene() unshaded in mode m, and the number of parts for case it. */
static int scene_in(vol **v, cam_params *cp, mat_set *ms, rc_options *o, int it, rc_mode m) {
    scene(v, cp, ms, o, it);
    o->shading.on = 0;
    o->mode = m;
    return 2 + it % 5;
}

static double maxdiff(const float *a, const float *b, long n) {
    double m = 0;
    for (long i = 0; i < n; i++) m = fmax(m, fabs((double)a[i] - b[i]));
    return m;
}

static void test_composite(void) {
    double worst_exact = 0, worst_term = 0;
    int cases = 0;
    for (int it = 0; it < 24; it++) {
        vol *v;
        cam_params cp;
        mat_set ms;
        rc_options o;
        scene(&v, &cp, &ms, &o, it);
        int n = 2 + it % 5;
        for (int term = 0; term < 2; term++) {
            o.min_transmittance = term ? RC_DEFAULT_MIN_TRANSMITTANCE : 0;
            out a = {0}, b = {0};
            int ok =
                render_whole(v, &cp, &ms, &o, &a) == 0 && render_parts(v, &cp, &ms, &o, n, &b) == 0;
            double e = ok ? maxdiff(a.rgba, b.rgba, NPIX * 4) : INFINITY;
            double tol = term ? 1.0 / 255 : o.shading.on || ms.ngrad > 0 ? 5e-4 : 2e-5;
            CHECK(e <= tol, "composite scene %d, %d parts, %s: %.3g", it, n,
                  term ? "early termination" : "exact", e);
            if (term)
                worst_term = fmax(worst_term, e);
            else
                worst_exact = fmax(worst_exact, e);
            out_free(&a), out_free(&b);
            cases++;
        }
        vol_free(v);
    }
    printf("sortlast composite: %d cases, worst %.2g (exact), %.4f = %.2f/255 (min_transmittance "
           "1/512)\n",
           cases, worst_exact, worst_term, worst_term * 255);
}

static void test_extremes(void) {
    double worst = 0;
    for (int it = 0; it < 16; it++) {
        vol *v;
        cam_params cp;
        mat_set ms;
        rc_options o;
        int n = scene_in(&v, &cp, &ms, &o, it, it % 2 ? RC_MODE_MINIP : RC_MODE_MIP);
        out a = {0}, b = {0};
        int ok =
            render_whole(v, &cp, &ms, &o, &a) == 0 && render_parts(v, &cp, &ms, &o, n, &b) == 0;
        double e = ok ? maxdiff(a.rgba, b.rgba, NPIX * 4) : INFINITY;
        CHECK(e <= 1e-5, "%s scene %d, %d parts: %.3g", rc_mode_name(o.mode), it, n, e);
        worst = fmax(worst, e);
        out_free(&a), out_free(&b);
        vol_free(v);
    }
    printf("sortlast MIP/MinIP: 16 cases, worst %.2g\n", worst);
}

/* The average: the parts' means weighted by their paths give the whole's. Besides the colours,
 * the parts' paths must add up to the whole's (each ray cut exactly at the slabs' planes) and
 * their weighted mean (render_parts) must be the whole's mean. */
static void test_average(void) {
    double worst = 0, worst_mean = 0, worst_path = 0;
    long met = 0;
    for (int it = 0; it < 16; it++) {
        vol *v;
        cam_params cp;
        mat_set ms;
        rc_options o;
        int n = scene_in(&v, &cp, &ms, &o, it, RC_MODE_AVERAGE);
        double ext[3];
        vol_extent(v, ext);
        double diag = sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
        out a = {0}, b = {0};
        int ok =
            render_whole(v, &cp, &ms, &o, &a) == 0 && render_parts(v, &cp, &ms, &o, n, &b) == 0;
        double e = ok ? maxdiff(a.rgba, b.rgba, NPIX * 4) : INFINITY;
        CHECK(e <= 1e-5, "average scene %d, %d parts: colour %.3g", it, n, e);
        worst = fmax(worst, e);
        double dpath = 0, dmean = 0;
        long hit = 0;
        for (long q = 0; ok && q < NPIX; q++) {
            /* NaN (a part's mean missing where the whole has one) fails, as fmax would not. */
            double dp = fabs(b.path[q] - a.path[q]), dm = fabs(b.value[q] - a.value[q]);
            dpath = !(dp <= dpath) ? dp : dpath;
            if (!(a.path[q] > 0)) continue;
            hit++;
            dmean = !(dm <= dmean) ? dm : dmean;
        }
        CHECK(ok && dpath <= 1e-9 * diag,
              "average scene %d: the parts' paths add up to the whole's within %.3g", it, dpath);
        CHECK(ok && dmean <= 1e-9 * 250, "average scene %d: the weighted mean is off by %.3g", it,
              dmean);
        CHECK(hit > NPIX / 10, "average scene %d: only %ld rays meet the volume (vacuous)", it,
              hit);
        worst_mean = fmax(worst_mean, dmean), worst_path = fmax(worst_path, dpath);
        met += hit;
        out_free(&a), out_free(&b);
        vol_free(v);
    }
    printf("sortlast average: 16 cases (%ld rays met), worst colour %.2g, mean %.2g, path %.2g\n",
           met, worst, worst_mean, worst_path);
}

static void test_iso(void) {
    int cases = 0;
    long bad_total = 0;
    for (int it = 0; it < 16; it++) {
        vol *v;
        cam_params cp;
        mat_set ms;
        rc_options o;
        scene(&v, &cp, &ms, &o, it);
        o.mode = RC_MODE_ISO;
        o.iso = urange(60, 160);
        int n = 2 + it % 5;
        double ext[3];
        vol_extent(v, ext);
        double size = sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
        out a = {0}, b = {0};
        int ok =
            render_whole(v, &cp, &ms, &o, &a) == 0 && render_parts(v, &cp, &ms, &o, n, &b) == 0;
        long bad = ok ? 0 : NPIX, hits = 0;
        for (long q = 0; ok && q < NPIX; q++) {
            int ha = !isnan(a.depth[q]), hb = !isnan(b.depth[q]);
            hits += ha;
            int same = ha == hb && (!ha || fabs((double)a.depth[q] - b.depth[q]) <= 1e-6 * size) &&
                       maxdiff(a.rgba + q * 4, b.rgba + q * 4, 4) <= 1e-4;
            bad += !same;
        }
        CHECK(bad <= NPIX / 200, "isosurface scene %d, %d parts: %ld of %ld pixels differ", it, n,
              bad, NPIX);
        CHECK(!ok || hits > 0, "isosurface scene %d: no surface seen (a vacuous case)", it);
        bad_total += bad;
        cases++;
        out_free(&a), out_free(&b);
        vol_free(v);
    }
    printf("sortlast isosurface: %d cases, %ld pixels differ in all\n", cases, bad_total);
}

/* The slabs tile the cells and overlap by one sample; what a part refuses. */
static void test_slabs(void) {
    char err[256];
    double s[3] = {1, 1, 2}, ext[3] = {9, 9, 18};
    int next = 0;
    for (int r = 0; r < 4; r++) {
        sl_slab sl;
        CHECK(sl_slab_of(10, s, ext, r, 4, &sl, err) == 0, "slab %d: %s", r, err);
        CHECK(sl.own0 == next && sl.own1 > sl.own0, "slab %d owns [%d, %d)", r, sl.own0, sl.own1);
        CHECK(sl.k0 == (r ? sl.own0 - 1 : 0) && sl.k1 == (r < 3 ? sl.own1 + 1 : 9),
              "slab %d holds [%d, %d]", r, sl.k0, sl.k1);
        CHECK(sl.part.lo[2] == (sl.own0 - sl.k0) * 2.0 && sl.part.offset[2] == sl.k0 * 2.0,
              "slab %d box", r);
        next = sl.own1;
    }
    CHECK(next == 9, "the slabs cover %d of 9 cells", next);
    sl_slab sl;
    CHECK(sl_slab_of(4, s, ext, 0, 4, &sl, err) == -1, "4 parts of 3 cells accepted");
    vol *v = ph_new(PH_ML, 16, err);
    sl_slab_of(v->nz, s, ext, 0, 2, &sl, err);
    vol *sv = sl_slab_volume(v, sl.k0, sl.k1, err);
    rc_frame f;
    cam_params cp;
    cam_params_default(&cp);
    rc_options o;
    rc_options_default(&o);
    o.algorithm = RC_REFERENCE;
    mat_set ms;
    random_tf(&ms, 0);
    CHECK(sv && rc_frame_init_part(&f, sv, &sl.part, &cp, &ms, &o, 8, 8, err) == -1 &&
              strstr(err, "algorithm"),
          "a reference part accepted");
    o.algorithm = RC_FIXED;
    CHECK(sv && rc_frame_init_part(&f, sv, &sl.part, &cp, &ms, &o, 8, 8, err) == -1 &&
              strstr(err, "algorithm"),
          "a fixed-step part accepted");
    /* A phantom's slab generated alone holds exactly the slices of the whole. */
    for (int kind = 0; kind < 3; kind++) {
        vol *w = ph_new((ph_kind)kind, 21, err), *a = ph_new_slab((ph_kind)kind, 21, 6, 13, err);
        vol *b = w ? sl_slab_volume(w, 6, 13, err) : NULL;
        CHECK(a && b && a->nz == 8 && a->bytes == b->bytes && !memcmp(a->data, b->data, a->bytes),
              "phantom %d: ph_new_slab differs from the whole's slices", kind);
        vol_free(w), vol_free(a), vol_free(b);
    }
    CHECK(ph_new_slab(PH_ML, 21, 5, 5, err) == NULL, "a slab of one slice accepted");
    vol_free(sv);
    vol_free(v);
}

/* nrrd_load_slab reads exactly the slices nrrd_load has, from raw and gzip data, attached and
 * detached, and keeps the whole's placement. */
static void test_nrrd_slab(void) {
    char dir[] = "/tmp/cohray-test-sortlast-XXXXXX", err[256];
    if (!mkdtemp(dir)) {
        CHECK(0, "mkdtemp");
        return;
    }
    enum { NX = 9, NY = 7, NZ = 12 };
    uint16_t data[NX * NY * NZ];
    for (int i = 0; i < NX * NY * NZ; i++) data[i] = (uint16_t)(i * 37 % 1000);
    const char *hdr = "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 9 7 12\nendian: little\n"
                      "space: right-anterior-superior\nspace directions: (1.5,0,0) (0,1,0) "
                      "(0,0.5,2)\nspace origin: (3,4,5)\n";
    char p[3][400];
    snprintf(p[0], sizeof p[0], "%s/att.nrrd", dir);
    snprintf(p[1], sizeof p[1], "%s/det.nhdr", dir);
    snprintf(p[2], sizeof p[2], "%s/gz.nhdr", dir);
    char raw[400], gzp[400];
    snprintf(raw, sizeof raw, "%s/det.raw", dir);
    snprintf(gzp, sizeof gzp, "%s/gz.raw.gz", dir);
    FILE *f = fopen(p[0], "wb");
    if (f) fprintf(f, "%sencoding: raw\n\n", hdr), fwrite(data, sizeof data, 1, f), fclose(f);
    f = fopen(p[1], "wb");
    if (f) fprintf(f, "%sencoding: raw\ndata file: det.raw\n", hdr), fclose(f);
    f = fopen(raw, "wb");
    if (f) fwrite(data, sizeof data, 1, f), fclose(f);
    f = fopen(p[2], "wb");
    if (f) fprintf(f, "%sencoding: gzip\ndata file: gz.raw.gz\n", hdr), fclose(f);
    gzFile g = gzopen(gzp, "wb");
    if (g) gzwrite(g, data, sizeof data), gzclose(g);
    for (int k = 0; k < 3; k++) {
        int dims[3] = {0, 0, 0};
        CHECK(nrrd_probe(p[k], dims, err) == 0 && dims[0] == NX && dims[1] == NY && dims[2] == NZ,
              "nrrd_probe %s: %s", p[k], err);
        vol *w = nrrd_load(p[k], NULL, err), *a = nrrd_load_slab(p[k], 4, 9, NULL, err);
        vol *b = w ? sl_slab_volume(w, 4, 9, err) : NULL;
        CHECK(a && b && a->nz == 6 && a->bytes == b->bytes && !memcmp(a->data, b->data, a->bytes),
              "%s: slab differs from the whole's slices (%s)", p[k], err);
        CHECK(a && w && !memcmp(&a->orient, &w->orient, sizeof a->orient),
              "%s: slab placed unlike the whole", p[k]);
        CHECK(nrrd_load_slab(p[k], 8, 12, NULL, err) == NULL, "%s: slab past the end accepted",
              p[k]);
        vol_free(w), vol_free(a), vol_free(b);
    }
    unlink(p[0]), unlink(p[1]), unlink(p[2]), unlink(raw), unlink(gzp), rmdir(dir);
}

int main(void) {
    test_slabs();
    test_nrrd_slab();
    test_composite();
    test_extremes();
    test_average();
    test_iso();
    return CHECK_DONE();
}
