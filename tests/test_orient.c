/* test_orient.c - volumes placed in patient space render as the patient is.
 *
 * One field f (two Gaussian blobs of different sizes and heights, placed asymmetrically, zero
 * at the faces) is sampled on grids placed by four transforms - a mirrored one (one axis
 * flipped: left-handed), a permutation of the axes, an oblique rotation and a shear (a gantry
 * tilt, rotated) - and each grid is written with each format's orientation fields (NIfTI sform,
 * NIfTI qform where a qform can say it, NRRD space directions in LPS and in RAS, MetaImage
 * TransformMatrix/Offset, DICOM orientation and positions for the right-handed ones). Each file
 * is loaded (its placement must be the transform, its axis code the expected one) and rendered
 * with `reference` from several cameras; the image is compared with the reference image of the
 * same field sampled by hand on an axis-aligned grid over the same world box (the "resampled"
 * volume: placed by a translation only).
 *
 * Tolerances. For the mirror and the permutation the axis-aligned grid holds exactly the same
 * sample points (reordered), so both renders integrate the same trilinear field along the same
 * world rays: they may differ only by rounding (ray origins mapped through the inverse, float32
 * output, float32 placement in NIfTI-1): max 2e-4 in [0,1] (an 8-bit step is 3.9e-3; measured
 * ~1e-6). For the oblique and sheared grids no axis-aligned grid holds the same points, so the
 * two images differ by the interpolation error of f on two different grids, O(h^2) in the
 * field and so in most pixels, while a ray grazing a material boundary can change a lot for a
 * small shift of it (one pixel in a hundred or fewer): mean over pixels 2e-3 and the 99th
 * percentile 0.05 at spacing ~2 mm against a 1 mm grid (measured ~5e-4 and ~9e-3). That these
 * are interpolation error and not a wrong mapping is checked by refining both grids: the mean
 * must fall at least 2.5x when h halves (second order gives 4; measured 3.4-4), to half the
 * tolerances; a wrong mapping (mirrored, unmapped, mis-scaled) does not fall at all. And the
 * tolerance has teeth: the same volume rendered without its placement is checked to be off by
 * more than 10x the mean tolerance.
 *
 * Also: a mirrored volume is not mirrored on screen (anterior view: the blob at the patient's
 * left is on the image's right, the superior one on top, for the left-handed and the right-handed
 * file alike); the named views look from where they say; `up` defaults to superior; volumes
 * without a placement render bit-identically with and without cam_params_set_volume; a
 * non-unit ray direction keeps t a world length. */
#include "../core/camera.h"
#include "../core/dicom_load.h"
#include "../core/load.h"
#include "../core/render.h"
#include "../proto/encode.h"
#include "check.h"

#include <errno.h>
#include <ftw.h>
#include <math.h>
#include <nifti2_io.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "tmpdir.h"
#include "volfile.h"
#include "dicom_write.h"

#define W 48
#define H 48

/* ---- the field ---- */

/* Blob centres and widths, in world (LPS) millimetres relative to the grid's centre. */
typedef struct field {
    double c1[3], c2[3], s1, s2, a1, a2; /* centres, widths and heights */
    /* The window: zero on the faces of the grid it was made for (index coordinates u_k of a
     * point, from `inv`), so that whatever grid samples it, it is zero outside that box. */
    double inv[3][3], o[3], len[3];
} field;

static double field_at(const field *F, const double p[3]) {
    double d1 = 0, d2 = 0, win = 1;
    for (int k = 0; k < 3; k++) {
        d1 += (p[k] - F->c1[k]) * (p[k] - F->c1[k]);
        d2 += (p[k] - F->c2[k]) * (p[k] - F->c2[k]);
        double u = 0;
        for (int r = 0; r < 3; r++) u += F->inv[k][r] * (p[r] - F->o[r]);
        u /= F->len[k];
        if (u <= 0 || u >= 1) return 0;
        double x = 2 * u - 1, x8 = x * x * x * x * x * x * x * x;
        win *= (1 - x8) * (1 - x8); /* flat inside, zero with zero slope at the faces */
    }
    return win * (F->a1 * exp(-d1 / (2 * F->s1 * F->s1)) + F->a2 * exp(-d2 / (2 * F->s2 * F->s2)));
}

static mat_set MS;

static void materials_init(void) {
    mat m[2] = {{200, 500, {0.9f, 0.3f, 0.2f}, 0.08}, {500, 3000, {0.9f, 0.9f, 1.0f}, 0.25}};
    char err[256];
    CHECK(mat_set_init(&MS, m, 2, err) == 0, "materials: %s", err);
}

/* ---- placements ---- */

typedef struct placement {
    const char *name;
    int n[3];
    double m[3][3]; /* world (LPS) <- index */
    double o[3];
    int exact;        /* an axis-aligned grid holds the same points (flip, permutation) */
    int shear;        /* not orthogonal: no qform */
    const char *axes; /* vol_orient_code */
} placement;

static void rot(const double axis[3], double deg, double R[3][3]) {
    double l = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    double x = axis[0] / l, y = axis[1] / l, z = axis[2] / l, a = deg * M_PI / 180;
    double c = cos(a), s = sin(a), t = 1 - c;
    double r[3][3] = {{t * x * x + c, t * x * y - s * z, t * x * z + s * y},
                      {t * x * y + s * z, t * y * y + c, t * y * z - s * x},
                      {t * x * z - s * y, t * y * z + s * x, t * z * z + c}};
    memcpy(R, r, sizeof r);
}

static placement P[4];
static int NP;

static void placements_init(void) {
    /* Mirrored: x flipped (det < 0): index i runs toward the patient's right. */
    placement a = {
        "mirrored", {30, 26, 24}, {{-1.9, 0, 0}, {0, 2.1, 0}, {0, 0, 2.3}}, {40, -20, 5}, 1,
        0,          "RPS"};
    /* A permutation: i toward posterior, j superior, k left (right-handed). */
    placement b = {
        "permuted", {26, 24, 30}, {{0, 0, 1.9}, {2.1, 0, 0}, {0, 2.3, 0}}, {-25, -30, -60}, 1,
        0,          "PSL"};
    /* Oblique: rotated 30 degrees about (1, 2, 3). */
    placement c = {"oblique", {28, 26, 24}, {{0}}, {10, 20, 30}, 0, 0, "LPS"};
    double R[3][3], s[3] = {2.0, 2.2, 2.4};
    rot((double[3]){1, 2, 3}, 30, R);
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) c.m[r][k] = R[r][k] * s[k];
    /* Sheared: slices shifted sideways (a gantry tilt of ~16 degrees), rotated 20 about S. */
    placement d = {"sheared", {28, 26, 22}, {{0}}, {-5, 7, -9}, 0, 1, "LPS"};
    double S[3][3] = {{2.0, 0, 0}, {0, 2.2, 0.7}, {0, 0, 2.4}};
    rot((double[3]){0, 0, 1}, 20, R);
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++)
            d.m[r][k] = R[r][0] * S[0][k] + R[r][1] * S[1][k] + R[r][2] * S[2][k];
    P[0] = a, P[1] = b, P[2] = c, P[3] = d;
    NP = 4;
}

/* World position of sample (i, j, k) of grid p. */
static void world_of(const placement *p, double i, double j, double k, double w[3]) {
    for (int r = 0; r < 3; r++) w[r] = p->o[r] + p->m[r][0] * i + p->m[r][1] * j + p->m[r][2] * k;
}

/* The field of a placement: blobs at fixed fractions of its index box, so they sit well inside
 * whatever the transform (at least 3.5 sigma from every face). */
static void window_of(const placement *p, field *F) {
    const double(*m)[3] = p->m;
    double c[3][3];
    c[0][0] = m[1][1] * m[2][2] - m[1][2] * m[2][1];
    c[0][1] = m[0][2] * m[2][1] - m[0][1] * m[2][2];
    c[0][2] = m[0][1] * m[1][2] - m[0][2] * m[1][1];
    c[1][0] = m[1][2] * m[2][0] - m[1][0] * m[2][2];
    c[1][1] = m[0][0] * m[2][2] - m[0][2] * m[2][0];
    c[1][2] = m[0][2] * m[1][0] - m[0][0] * m[1][2];
    c[2][0] = m[1][0] * m[2][1] - m[1][1] * m[2][0];
    c[2][1] = m[0][1] * m[2][0] - m[0][0] * m[2][1];
    c[2][2] = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    double det = m[0][0] * c[0][0] + m[0][1] * c[1][0] + m[0][2] * c[2][0];
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) F->inv[r][k] = c[r][k] / det;
    memcpy(F->o, p->o, sizeof F->o);
    for (int k = 0; k < 3; k++) F->len[k] = p->n[k] - 1;
}

static field field_of(const placement *p) {
    field F;
    double w[3];
    world_of(p, 0.38 * (p->n[0] - 1), 0.42 * (p->n[1] - 1), 0.6 * (p->n[2] - 1), w);
    memcpy(F.c1, w, sizeof w);
    world_of(p, 0.64 * (p->n[0] - 1), 0.58 * (p->n[1] - 1), 0.4 * (p->n[2] - 1), w);
    memcpy(F.c2, w, sizeof w);
    F.s1 = 9.0, F.s2 = 6.0, F.a1 = 1600, F.a2 = 1300;
    window_of(p, &F);
    return F;
}

/* The samples of f on grid p, as i16 (DICOM needs integers; every format gets the same). */
static vol *sample_grid(const placement *p, const field *F, int placed) {
    char err[256];
    double len[3];
    for (int k = 0; k < 3; k++)
        len[k] = sqrt(p->m[0][k] * p->m[0][k] + p->m[1][k] * p->m[1][k] + p->m[2][k] * p->m[2][k]);
    vol *v = vol_new(p->n[0], p->n[1], p->n[2], VOL_I16, len[0], len[1], len[2], err);
    CHECK(v != NULL, "%s", err);
    if (!v) return NULL;
    for (int k = 0; k < p->n[2]; k++)
        for (int j = 0; j < p->n[1]; j++)
            for (int i = 0; i < p->n[0]; i++) {
                double w[3];
                world_of(p, i, j, k, w);
                vol_set(v, vol_index(v, i, j, k), floor(field_at(F, w) + 0.5));
            }
    if (placed) CHECK(vol_orient_set(v, p->m, p->o, 1, err) == 0, "%s", err);
    CHECK(vol_finish(v, err) == 0, "%s", err);
    return v;
}

/* The same field by hand on an axis-aligned grid over p's world box, `per_mm` samples per
 * millimetre or, for the exact placements, on p's own points reordered. */
static vol *resampled(const placement *p, const field *F, double h) {
    char err[256];
    double lo[3], hi[3];
    vol tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.nx = p->n[0], tmp.ny = p->n[1], tmp.nz = p->n[2];
    CHECK(vol_orient_set(&tmp, p->m, p->o, 1, err) == 0, "%s", err);
    vol_world_box(&tmp, lo, hi);
    int n[3];
    double s[3];
    if (p->exact) {
        /* World axis r is run by the index axis whose column points along it. */
        for (int r = 0; r < 3; r++)
            for (int k = 0; k < 3; k++)
                if (p->m[r][k] != 0) n[r] = p->n[k], s[r] = fabs(p->m[r][k]);
    } else {
        for (int r = 0; r < 3; r++) {
            n[r] = (int)ceil((hi[r] - lo[r]) / h) + 1;
            s[r] = (hi[r] - lo[r]) / (n[r] - 1);
        }
    }
    vol *v = vol_new(n[0], n[1], n[2], VOL_I16, s[0], s[1], s[2], err);
    CHECK(v != NULL, "%s", err);
    if (!v) return NULL;
    for (int k = 0; k < n[2]; k++)
        for (int j = 0; j < n[1]; j++)
            for (int i = 0; i < n[0]; i++) {
                double w[3] = {lo[0] + i * s[0], lo[1] + j * s[1], lo[2] + k * s[2]};
                vol_set(v, vol_index(v, i, j, k), floor(field_at(F, w) + 0.5));
            }
    double m[3][3] = {{s[0], 0, 0}, {0, s[1], 0}, {0, 0, s[2]}};
    CHECK(vol_orient_set(v, m, lo, 1, err) == 0, "%s", err);
    CHECK(vol_finish(v, err) == 0, "%s", err);
    return v;
}

/* ---- rendering ---- */

typedef struct camera_case {
    const char *name;
    cam_params cp;
} camera_case;

static camera_case CAMS[4];

static void cameras_init(void) {
    for (int i = 0; i < 4; i++) cam_params_default(&CAMS[i].cp);
    CAMS[0].name = "anterior";
    CAMS[0].cp.view = CAM_VIEW_ANTERIOR;
    CAMS[1].name = "persp az35 el20";
    CAMS[1].cp.projection = CAM_PERSPECTIVE, CAMS[1].cp.azimuth = 35, CAMS[1].cp.elevation = 20;
    CAMS[2].name = "superior roll 15";
    CAMS[2].cp.view = CAM_VIEW_SUPERIOR, CAMS[2].cp.roll = 15, CAMS[2].cp.zoom = 1.3;
    CAMS[3].name = "left, explicit eye";
    CAMS[3].cp.explicit_eye = 1, CAMS[3].cp.up_default = 1;
    CAMS[3].cp.projection = CAM_PERSPECTIVE;
}

/* The explicit camera looks at the volume's world centre from its left, a little above. */
static void aim(cam_params *cp, const vol *v) {
    if (!cp->explicit_eye) return;
    double lo[3], hi[3];
    vol_world_box(v, lo, hi);
    for (int k = 0; k < 3; k++) cp->center[k] = 0.5 * (lo[k] + hi[k]);
    double d = hi[0] - lo[0] + hi[1] - lo[1] + hi[2] - lo[2];
    cp->eye[0] = cp->center[0] + 1.2 * d, cp->eye[1] = cp->center[1] - 0.2 * d;
    cp->eye[2] = cp->center[2] + 0.3 * d;
}

/* The image of v with options o (W x H RGBA floats, caller frees); placed 0 ignores its
 * placement. */
static float *render_with(const vol *v, const cam_params *cp0, int placed, const rc_options *o0) {
    cam_params cp = *cp0;
    if (placed) cam_params_set_volume(&cp, v);
    aim(&cp, v);
    rc_options o = *o0;
    rc_frame f;
    char err[256];
    float *img = calloc((size_t)W * H * 4, sizeof(float));
    if (!img) return NULL;
    if (rc_frame_init(&f, v, &cp, &MS, &o, W, H, err) != 0) {
        CHECK(0, "rc_frame_init: %s", err);
        free(img);
        return NULL;
    }
    rc_scratch *s = rc_scratch_new();
    rc_stats st;
    memset(&st, 0, sizeof st);
    rc_render_tile(&f, 0, H, img, &st, s);
    rc_scratch_free(s);
    rc_frame_destroy(&f);
    return img;
}

/* The reference image of v, no shading or clipping. */
static float *render(const vol *v, const cam_params *cp, int placed) {
    rc_options o;
    rc_options_default(&o);
    o.algorithm = RC_REFERENCE;
    return render_with(v, cp, placed, &o);
}

/* COHRAY_ORIENT_DUMP=DIR writes the images the mirror test compares as PNG files there. */
static void dump(const float *img, const char *name) {
    const char *dir = getenv("COHRAY_ORIENT_DUMP");
    if (!dir || !img) return;
    unsigned char *png = NULL;
    size_t n = 0;
    char err[256], path[512];
    snprintf(path, sizeof path, "%s/%s.png", dir, name);
    if (enc_encode(ENC_PNG, img, W, H, 90, &png, &n, err) == 0) enc_write_file(path, png, n, err);
    free(png);
}

typedef struct diff {
    double max, mean, p99; /* over pixels, a pixel's error being its largest channel's */
} diff;

static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static diff compare(const float *a, const float *b) {
    diff d = {0, 0, 0};
    if (!a || !b) return (diff){1e9, 1e9, 1e9};
    static double px[W * H];
    for (size_t i = 0; i < (size_t)W * H; i++) {
        double e = 0;
        for (int c = 0; c < 4; c++) e = fmax(e, fabs((double)a[4 * i + c] - b[4 * i + c]));
        px[i] = e;
        d.max = fmax(d.max, e);
        d.mean += e / ((double)W * H);
    }
    qsort(px, (size_t)W * H, sizeof *px, cmp_d);
    d.p99 = px[(size_t)(0.99 * (W * H - 1))];
    return d;
}

/* ---- writing a placed grid in each format ---- */

enum { F_NIFTI_SFORM, F_NIFTI_QFORM, F_NRRD_LPS, F_NRRD_RAS, F_MHD, F_DICOM, NFORMATS };
static const char *const format_names[] = {"nifti-sform", "nifti-qform", "nrrd-lps",
                                           "nrrd-ras",    "mhd",         "dicom"};

static vf_samples samples_of(const vol *v) {
    vf_samples s = {SIO_I16, {v->nx, v->ny, v->nz}, {v->sx, v->sy, v->sz}, 0, v->data};
    s.big_endian = vf_host_big();
    return s;
}

static char made_dir[256];

static int rm_one(const char *p, const struct stat *st, int flag, struct FTW *ftw) {
    (void)st, (void)flag, (void)ftw;
    return remove(p);
}

/* Writes grid v (placement p) as format fmt; spec gets what to load. 0, or 1 when the format
 * cannot say this placement (a qform of a shear, DICOM of a mirror), -1 on failure. */
static int write_placed(int fmt, const placement *p, const vol *v, char spec[512]) {
    char base[64], name[96];
    snprintf(base, sizeof base, "%s-%s", p->name, format_names[fmt]);
    vf_samples s = samples_of(v);
    double det = p->m[0][0] * (p->m[1][1] * p->m[2][2] - p->m[1][2] * p->m[2][1]) -
                 p->m[0][1] * (p->m[1][0] * p->m[2][2] - p->m[1][2] * p->m[2][0]) +
                 p->m[0][2] * (p->m[1][0] * p->m[2][1] - p->m[1][1] * p->m[2][0]);
    switch (fmt) {
    case F_NIFTI_SFORM:
    case F_NIFTI_QFORM: {
        if (fmt == F_NIFTI_QFORM && p->shear) return 1;
        vf_nifti_hdr h = vf_nifti_hdr_of(&s, 1);
        h.xform = 1;
        /* NIfTI's world is RAS: x and y negated. */
        double ras[3][4];
        for (int r = 0; r < 3; r++) {
            double sg = r < 2 ? -1 : 1;
            for (int k = 0; k < 3; k++) ras[r][k] = sg * p->m[r][k];
            ras[r][3] = sg * p->o[r];
        }
        if (fmt == F_NIFTI_SFORM) {
            h.sform_code = 1; /* scanner */
            memcpy(h.srow, ras, sizeof ras);
        } else {
            h.qform_code = 1;
            nifti_dmat44 R;
            memset(&R, 0, sizeof R);
            for (int r = 0; r < 3; r++)
                for (int k = 0; k < 4; k++) R.m[r][k] = ras[r][k];
            R.m[3][3] = 1;
            double dx, dy, dz, qfac;
            nifti_dmat44_to_quatern(R, &h.quat[0], &h.quat[1], &h.quat[2], &h.qoffset[0],
                                    &h.qoffset[1], &h.qoffset[2], &dx, &dy, &dz, &qfac);
            h.pixdim[0] = qfac;
        }
        if (vf_nifti(base, VF_NII, &h, &s, vf_host_big(), name) != 0) return -1;
        path_in(spec, name);
        return 0;
    }
    case F_NRRD_LPS:
    case F_NRRD_RAS: {
        int ras = fmt == F_NRRD_RAS;
        double sg[3] = {ras ? -1 : 1, ras ? -1 : 1, 1};
        char fields[512];
        snprintf(fields, sizeof fields,
                 "space: %s\nspace directions: (%.17g,%.17g,%.17g) (%.17g,%.17g,%.17g) "
                 "(%.17g,%.17g,%.17g)\nspace origin: (%.17g,%.17g,%.17g)\n",
                 ras ? "right-anterior-superior" : "left-posterior-superior", sg[0] * p->m[0][0],
                 sg[1] * p->m[1][0], sg[2] * p->m[2][0], sg[0] * p->m[0][1], sg[1] * p->m[1][1],
                 sg[2] * p->m[2][1], sg[0] * p->m[0][2], sg[1] * p->m[1][2], sg[2] * p->m[2][2],
                 sg[0] * p->o[0], sg[1] * p->o[1], sg[2] * p->o[2]);
        snprintf(name, sizeof name, "%s.nrrd", base);
        vf_nrrd_opts o = {.big_endian = vf_host_big(), .fields = fields};
        if (vf_nrrd(name, &s, &o) != 0) return -1;
        path_in(spec, name);
        return 0;
    }
    case F_MHD: {
        char fields[512];
        double d[3][3];
        for (int k = 0; k < 3; k++) {
            double l = k == 0 ? v->sx : k == 1 ? v->sy : v->sz;
            for (int r = 0; r < 3; r++) d[r][k] = p->m[r][k] / l;
        }
        /* TransformMatrix lists each axis' direction after the other (as ITK reads it). */
        snprintf(fields, sizeof fields,
                 "TransformMatrix = %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n"
                 "Offset = %.17g %.17g %.17g\nElementSpacing = %.17g %.17g %.17g\n",
                 d[0][0], d[1][0], d[2][0], d[0][1], d[1][1], d[2][1], d[0][2], d[1][2], d[2][2],
                 p->o[0], p->o[1], p->o[2], v->sx, v->sy, v->sz);
        snprintf(name, sizeof name, "%s.mha", base);
        vf_mhd_opts o = {.big_endian = vf_host_big(), .fields = fields};
        if (vf_mhd(name, &s, &o) != 0) return -1;
        path_in(spec, name);
        return 0;
    }
    case F_DICOM: {
        if (det < 0) return 1; /* a DICOM series is right-handed by construction */
        snprintf(spec, 512, "%s/%s", made_dir, base);
        if (mkdir(spec, 0700) != 0 && errno != EEXIST) return -1;
        dw_opts o;
        memset(&o, 0, sizeof o);
        for (int r = 0; r < 3; r++) {
            o.row[r] = p->m[r][0] / v->sx;
            o.col[r] = p->m[r][1] / v->sy;
        }
        double(*pos)[3] = malloc((size_t)v->nz * sizeof *pos);
        if (!pos) return -1;
        for (int k = 0; k < v->nz; k++) world_of(p, 0, 0, k, pos[k]);
        o.pos = (const double(*)[3])pos;
        char err[256];
        int rc = dw_write_series(spec, v, &o, err);
        free(pos);
        CHECK(rc == 0, "dicom write: %s", err);
        return rc;
    }
    }
    return -1;
}

/* The loaded placement is p's (to float precision for NIfTI-1 and the DICOM strings). */
static void check_placement(const char *what, const vol *v, const placement *p) {
    double worst = 0, scale = 0;
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) {
            worst = fmax(worst, fabs(v->orient.m[r][k] - p->m[r][k]));
            scale = fmax(scale, fabs(p->m[r][k]));
        }
        worst = fmax(worst, fabs(v->orient.origin[r] - p->o[r]) / 100);
    }
    CHECK(v->orient.known && worst < 2e-5 * scale, "%s: placement off by %g", what, worst);
    char code[4];
    vol_orient_code(v, code);
    CHECK(strcmp(code, p->axes) == 0, "%s: axes %s, want %s", what, code, p->axes);
}

/* ---- the tests ---- */

/* Tolerances (see the file comment): exact placements to rounding; the others to the
 * interpolation error at spacing ~2 mm against the 1 mm resampled grid. */
#define EXACT_MAX   2e-4
#define INTERP_MEAN 2e-3
#define INTERP_P99  0.05

static void test_formats_render(void) {
    for (int pi = 0; pi < NP; pi++) {
        const placement *p = &P[pi];
        field F = field_of(p);
        vol *grid = sample_grid(p, &F, 0);
        vol *ref = resampled(p, &F, 1.0);
        if (!grid || !ref) continue;
        float *want[4];
        for (int c = 0; c < 4; c++) want[c] = render(ref, &CAMS[c].cp, 1);
        for (int fmt = 0; fmt < NFORMATS; fmt++) {
            char spec[512], what[160], err[256] = "";
            int w = write_placed(fmt, p, grid, spec);
            CHECK(w >= 0, "%s as %s: write failed", p->name, format_names[fmt]);
            if (w != 0) continue;
            vol *v = vol_load(spec, NULL, err);
            snprintf(what, sizeof what, "%s as %s", p->name, format_names[fmt]);
            CHECK(v != NULL, "%s: %s", what, err);
            if (!v) continue;
            check_placement(what, v, p);
            double worst_mean = 0, worst_p99 = 0, worst_max = 0;
            for (int c = 0; c < 4; c++) {
                float *got = render(v, &CAMS[c].cp, 1);
                diff d = compare(got, want[c]);
                if (p->exact)
                    CHECK(d.max <= EXACT_MAX, "%s, %s: max %.3g against the resampled volume", what,
                          CAMS[c].name, d.max);
                else
                    CHECK(d.mean <= INTERP_MEAN && d.p99 <= INTERP_P99,
                          "%s, %s: mean %.3g p99 %.3g against the resampled volume", what,
                          CAMS[c].name, d.mean, d.p99);
                worst_mean = fmax(worst_mean, d.mean), worst_p99 = fmax(worst_p99, d.p99);
                worst_max = fmax(worst_max, d.max);
                free(got);
            }
            if (fmt == 0)
                printf("%-9s vs resampled (4 cameras): mean %.2g p99 %.2g max %.2g\n", p->name,
                       worst_mean, worst_p99, worst_max);
            /* Teeth: without its placement the same volume is far off. */
            if (fmt == 0) {
                float *naive = render(v, &CAMS[1].cp, 0);
                diff d = compare(naive, want[1]);
                CHECK(d.mean > 10 * INTERP_MEAN, "%s: unplaced render only %.3g off", what, d.mean);
                free(naive);
            }
            vol_free(v);
        }
        for (int c = 0; c < 4; c++) free(want[c]);
        vol_free(grid);
        vol_free(ref);
    }
}

/* Shading, a clip plane and a crop box are in the world (the camera's space), whatever the
 * placement. (1) For the mirror and the permutation the resampled volume holds the same samples,
 * so the reference images of the placed and the resampled volume, shaded, clipped and cropped
 * by the same world plane and box, must agree to rounding (EXACT_MAX: the gradients are the
 * same central differences, reordered and negated along a mirrored axis). (2) For every
 * placement, the sheared one included (where shading needs the world gradient, inv^T g, not
 * the renderer's), the coherent renderer must agree with the reference, which clips the world
 * ray and shades with the world gradient by its own code: 2/255 (test_modes measures the
 * shaded worst case at 0.19/255). (3) Teeth: the crop and the plane cut (the images without
 * them differ by more than 0.1), and for the sheared grid shading with the renderer-space
 * gradient (the mistake) would be visible: checked by the coherent image of the sheared
 * volume against the reference with the placement's shear dropped being off. */
/* Pixels of img that show something (off the background by more than 0.02). */
static int showing(const float *img, const float bg[4]) {
    int n = 0;
    for (size_t i = 0; img && i < (size_t)W * H; i++)
        if (fabs(img[4 * i] - bg[0]) > 0.02 || fabs(img[4 * i + 1] - bg[1]) > 0.02 ||
            fabs(img[4 * i + 2] - bg[2]) > 0.02)
            n++;
    return n;
}

static void set_world_cuts(const vol *v, rc_options *o, int algorithm) {
    rc_options_default(o);
    o->algorithm = algorithm;
    o->shading = (rc_shading){1, 0.25, 0.7, 0.4, 12};
    double lo[3], hi[3];
    vol_world_box(v, lo, hi);
    o->clip.nplanes = 1;
    for (int k = 0; k < 3; k++) o->clip.point[0][k] = lo[k] + 0.55 * (hi[k] - lo[k]);
    o->clip.normal[0][0] = -1, o->clip.normal[0][1] = 0.5, o->clip.normal[0][2] = -0.3;
    o->clip.crop = 1;
    for (int k = 0; k < 3; k++) {
        o->clip.crop_lo[k] = lo[k] + (k == 1 ? 0.3 : 0.0) * (hi[k] - lo[k]) - 1;
        o->clip.crop_hi[k] = hi[k] + 1;
    }
}

static void test_world_cuts_and_shading(void) {
    for (int pi = 0; pi < NP; pi++) {
        const placement *p = &P[pi];
        field F = field_of(p);
        vol *v = sample_grid(p, &F, 1);
        vol *r = p->exact ? resampled(p, &F, 1.0) : NULL;
        if (!v || (p->exact && !r)) {
            vol_free(v);
            vol_free(r);
            continue;
        }
        double worst_ref = 0, worst_co = 0;
        for (int c = 0; c < 4; c++) {
            rc_options ro, co, plain;
            set_world_cuts(v, &ro, RC_REFERENCE);
            set_world_cuts(v, &co, RC_COHERENT);
            rc_options_default(&plain);
            plain.algorithm = RC_REFERENCE;
            plain.shading = ro.shading;
            float *want = render_with(v, &CAMS[c].cp, 1, &ro);
            float *got = render_with(v, &CAMS[c].cp, 1, &co);
            float *uncut = render_with(v, &CAMS[c].cp, 1, &plain);
            diff d = compare(got, want);
            CHECK(d.max <= 2.0 / 255, "%s, %s: coherent vs reference, shaded and cut: max %.3g",
                  p->name, CAMS[c].name, d.max);
            worst_co = fmax(worst_co, d.max);
            int n_cut = showing(want, ro.background), n_all = showing(uncut, ro.background);
            CHECK(n_cut > n_all / 5 && n_cut < n_all,
                  "%s, %s: the cuts keep %d of %d pixels showing: a cut that keeps part", p->name,
                  CAMS[c].name, n_cut, n_all);
            diff u = compare(uncut, want);
            CHECK(u.max > 0.1, "%s, %s: the world plane and crop cut nothing (max %.3g)", p->name,
                  CAMS[c].name, u.max);
            if (r) {
                rc_options rr;
                set_world_cuts(v, &rr, RC_REFERENCE); /* v's world box: the same cuts */
                float *same = render_with(r, &CAMS[c].cp, 1, &rr);
                diff e = compare(same, want);
                CHECK(e.max <= EXACT_MAX, "%s, %s: shaded and cut, placed vs resampled: max %.3g",
                      p->name, CAMS[c].name, e.max);
                worst_ref = fmax(worst_ref, e.max);
                free(same);
            }
            free(want);
            free(got);
            free(uncut);
        }
        printf("%-9s shaded, world plane and crop: coherent vs reference max %.2g", p->name,
               worst_co);
        if (r) printf(", placed vs resampled max %.2g", worst_ref);
        printf("\n");
        if (p->shear) {
            /* Teeth for the world gradient: the coherent frame with its gradient map switched
             * off (the renderer-space gradient and light: the mistake) is off the reference. */
            rc_options co, ro;
            set_world_cuts(v, &co, RC_COHERENT);
            set_world_cuts(v, &ro, RC_REFERENCE);
            co.clip.nplanes = ro.clip.nplanes = 0, co.clip.crop = ro.clip.crop = 0;
            float *want = render_with(v, &CAMS[0].cp, 1, &ro);
            cam_params cp = CAMS[0].cp;
            cam_params_set_volume(&cp, v);
            rc_frame f;
            char err[256];
            float *img = calloc((size_t)W * H * 4, sizeof(float));
            CHECK(img && rc_frame_init(&f, v, &cp, &MS, &co, W, H, err) == 0, "frame: %s", err);
            CHECK(f.gmap == 1, "the sheared placement sets the gradient map");
            f.gmap = 0;
            rc_scratch *sc = rc_scratch_new();
            rc_stats st;
            memset(&st, 0, sizeof st);
            rc_render_tile(&f, 0, H, img, &st, sc);
            rc_scratch_free(sc);
            rc_frame_destroy(&f);
            diff d = compare(img, want);
            CHECK(d.max > 4.0 / 255, "sheared: the renderer-space gradient is only %.3g off",
                  d.max);
            printf("sheared   shading without the world gradient: max %.2g (the check's teeth)\n",
                   d.max);
            free(img);
            free(want);
        }
        vol_free(v);
        vol_free(r);
    }
}

/* Oblique and sheared: the difference to the resampled volume is interpolation error, falling
 * as h^2 when both grids are refined. */
static void test_convergence(void) {
    for (int pi = 0; pi < NP; pi++) {
        placement p = P[pi];
        if (p.exact) continue;
        double mean[2] = {0, 0}, p99[2] = {0, 0};
        for (int level = 0; level < 2; level++) {
            placement q = p;
            if (level) { /* half the spacing, twice the samples over the same box */
                for (int k = 0; k < 3; k++) {
                    q.n[k] = 2 * p.n[k] - 1;
                    for (int r = 0; r < 3; r++) q.m[r][k] = p.m[r][k] / 2;
                }
            }
            field F = field_of(&p); /* the same field at both levels */
            vol *a = sample_grid(&q, &F, 1), *b = resampled(&q, &F, level ? 0.5 : 1.0);
            for (int c = 0; a && b && c < 4; c++) {
                float *x = render(a, &CAMS[c].cp, 1), *y = render(b, &CAMS[c].cp, 1);
                diff d = compare(x, y);
                mean[level] += d.mean / 4;
                p99[level] = fmax(p99[level], d.p99);
                free(x), free(y);
            }
            vol_free(a), vol_free(b);
        }
        printf("%-9s vs resampled, spacing h: mean %.3g p99 %.3g; h/2: mean %.3g p99 %.3g "
               "(mean falls %.2fx)\n",
               p.name, mean[0], p99[0], mean[1], p99[1], mean[0] / mean[1]);
        CHECK(mean[0] / mean[1] >= 2.5, "%s: the difference falls only %.2fx when h halves", p.name,
              mean[0] / mean[1]);
        CHECK(mean[1] <= INTERP_MEAN / 2 && p99[1] <= INTERP_P99 / 2,
              "%s at h/2: mean %.3g p99 %.3g", p.name, mean[1], p99[1]);
    }
}

/* A mirrored file is not mirrored on screen: the same patient as a left-handed and a
 * right-handed grid gives the same image, with the patient's left on the image's right in the
 * anterior view and superior on top. */
static void centroid(const float *img, int want_red, double *cx, double *cy) {
    double sx = 0, sy = 0, sw = 0;
    for (int j = 0; j < H; j++)
        for (int i = 0; i < W; i++) {
            const float *px = img + ((size_t)j * W + i) * 4;
            double red = px[0] - px[2]; /* the red material, not the white one */
            double wgt = want_red ? fmax(red, 0) : fmax(px[2] - 0.2, 0);
            sx += wgt * i, sy += wgt * j, sw += wgt;
        }
    *cx = sw > 0 ? sx / sw / W : -1, *cy = sw > 0 ? sy / sw / H : -1;
}

static void test_not_mirrored(void) {
    /* Patient content: a wide red blob high on the patient's left, a smaller one with a white
     * core low on the right. */
    placement right = {
        "upright", {30, 30, 30}, {{2, 0, 0}, {0, 2, 0}, {0, 0, 2}}, {-29, -29, -29}, 1, 0, "LPS"};
    placement left = right;
    left.name = "lefthanded";
    left.m[0][0] = -2, left.o[0] = 29, left.axes = "RPS"; /* i toward the right: mirrored */
    field F;
    F.c1[0] = 12, F.c1[1] = 0, F.c1[2] = 10, F.s1 = 8, F.a1 = 480;      /* left (+x), superior */
    F.c2[0] = -10, F.c2[1] = 0, F.c2[2] = -12, F.s2 = 2.5, F.a2 = 3000; /* a thin red shell */
    window_of(&right, &F);
    vol *a = sample_grid(&right, &F, 0), *b = sample_grid(&left, &F, 0);
    if (!a || !b) return;
    char sa[512], sb[512], err[256];
    CHECK(write_placed(F_NIFTI_SFORM, &right, a, sa) == 0, "write upright");
    CHECK(write_placed(F_NIFTI_SFORM, &left, b, sb) == 0, "write mirrored");
    vol *va = vol_load(sa, NULL, err), *vb = vol_load(sb, NULL, err);
    CHECK(va && vb, "load: %s", err);
    if (va && vb) {
        cam_params cp, flat;
        cam_params_default(&cp);
        cam_params_default(&flat);
        cp.view = CAM_VIEW_ANTERIOR;
        flat.elevation = 90; /* in index space, looking down j: what an unplaced view shows */
        float *ia = render(va, &cp, 1), *ib = render(vb, &cp, 1);
        float *na = render(va, &flat, 0), *nb = render(vb, &flat, 0);
        dump(ia, "upright-anterior"), dump(ib, "mirrored-anterior");
        dump(na, "upright-unplaced"), dump(nb, "mirrored-unplaced");
        diff d = compare(ia, ib);
        CHECK(d.max < EXACT_MAX, "mirrored and upright files differ on screen: max %.3g", d.max);
        double rx, ry, wx, wy;
        centroid(ib, 1, &rx, &ry);
        centroid(ib, 0, &wx, &wy);
        CHECK(rx > 0.55 && ry < 0.45,
              "the patient's left-superior blob is at (%.2f, %.2f), not right-top", rx, ry);
        CHECK(wx < 0.45 && wy > 0.55, "the right-inferior blob is at (%.2f, %.2f)", wx, wy);
        /* Teeth: in their index spaces the two files show mirror images of each other. */
        double ax, ay, bx, by;
        centroid(na, 1, &ax, &ay);
        centroid(nb, 1, &bx, &by);
        CHECK(fabs(ax + bx - 1) < 0.05 && fabs(ax - bx) > 0.15,
              "unplaced renders are not mirror images (red at x %.2f and %.2f)", ax, bx);
        free(ia), free(ib), free(na), free(nb);
    }
    vol_free(va), vol_free(vb), vol_free(a), vol_free(b);
}

/* The named views look from where they say, up defaults to superior. */
static void test_views(void) {
    char err[256];
    vol *v = vol_new(10, 12, 14, VOL_U8, 1, 1, 1, err);
    double m[3][3] = {{-1, 0, 0}, {0, -1, 0}, {0, 0, 1}}, o[3] = {5, 6, -7}; /* RAS-stored */
    CHECK(v && vol_orient_set(v, m, o, 1, err) == 0, "%s", err);
    if (!v) return;
    static const struct {
        cam_view view;
        double eye[3], up[3], right[3];
    } want[] = {
        {CAM_VIEW_ANTERIOR, {0, -1, 0}, {0, 0, 1}, {1, 0, 0}}, /* facing the patient */
        {CAM_VIEW_POSTERIOR, {0, 1, 0}, {0, 0, 1}, {-1, 0, 0}},
        {CAM_VIEW_LEFT, {1, 0, 0}, {0, 0, 1}, {0, 1, 0}}, /* face on the left */
        {CAM_VIEW_RIGHT, {-1, 0, 0}, {0, 0, 1}, {0, -1, 0}},
        {CAM_VIEW_SUPERIOR, {0, 0, 1}, {0, -1, 0}, {-1, 0, 0}}, /* nose up */
        {CAM_VIEW_INFERIOR, {0, 0, -1}, {0, -1, 0}, {1, 0, 0}}, /* radiological axial */
    };
    double ext[3];
    vol_extent(v, ext);
    for (size_t i = 0; i < sizeof want / sizeof *want; i++) {
        cam_params cp;
        cam_params_default(&cp);
        cp.view = want[i].view;
        cam_params_set_volume(&cp, v);
        cam c;
        CHECK(cam_setup(&c, &cp, ext, 8, 8, err) == 0, "%s: %s", cam_view_name(want[i].view), err);
        double e = 0;
        for (int k = 0; k < 3; k++) {
            e = fmax(e, fabs(-c.fwd[k] - want[i].eye[k]));
            e = fmax(e, fabs(c.up[k] - want[i].up[k]));
            e = fmax(e, fabs(c.right[k] - want[i].right[k]));
        }
        CHECK(e < 1e-12, "view %s: frame off by %g", cam_view_name(want[i].view), e);
    }
    /* Explicit eye without up: superior; along it: an error naming camera.up. */
    cam_params cp;
    cam_params_default(&cp);
    cp.explicit_eye = 1, cp.up_default = 1;
    cp.eye[0] = 100, cp.center[0] = 0;
    cam_params_set_volume(&cp, v);
    cam c;
    CHECK(cam_setup(&c, &cp, ext, 8, 8, err) == 0 && fabs(c.up[2] - 1) < 1e-12, "default up: %s",
          err);
    cp.eye[0] = 0, cp.eye[2] = 100;
    CHECK(cam_setup(&c, &cp, ext, 8, 8, err) != 0 && strstr(err, "camera.up") &&
              strstr(err, "superior"),
          "up along the view: %s", err);
    /* A volume without patient axes: views refused, angles as before. */
    vol *plain = vol_new(10, 12, 14, VOL_U8, 1, 1, 1, err);
    cam_params_default(&cp);
    cp.view = CAM_VIEW_LEFT;
    cam_params_set_volume(&cp, plain);
    CHECK(cam_setup(&c, &cp, ext, 8, 8, err) != 0 && strstr(err, "camera.view"),
          "view on plain: %s", err);
    vol_free(plain);
    vol_free(v);
}

/* A sheared placement maps a unit world direction to a non-unit one: t is still the world
 * length (the renderer integrates over t), and the mapped ray is the world ray. */
static void test_world_lengths(void) {
    char err[256];
    vol *v = vol_new(8, 8, 8, VOL_U8, 1, 1, 1, err);
    double m[3][3] = {{1.5, 0.4, 0.2}, {0, 0.8, 0.5}, {0.1, 0, 2.0}}, o[3] = {3, -4, 5};
    CHECK(v && vol_orient_set(v, m, o, 1, err) == 0, "%s", err);
    if (!v) return;
    double ext[3];
    vol_extent(v, ext);
    for (int proj = 0; proj < 2; proj++) {
        cam_params cp;
        cam_params_default(&cp);
        cp.projection = proj ? CAM_PERSPECTIVE : CAM_ORTHO;
        cp.azimuth = 23, cp.elevation = -31;
        cam_params_set_volume(&cp, v);
        cam c;
        CHECK(cam_setup(&c, &cp, ext, 16, 16, err) == 0, "%s", err);
        double worst = 0;
        for (int j = 0; j < 16; j += 5)
            for (int i = 0; i < 16; i += 5) {
                double ro[3], rd[3], wo[3], wd[3];
                cam_ray(&c, i, j, ro, rd);
                cam_ray_world(&c, i, j, wo, wd);
                for (double t = 0; t < 100; t += 33) {
                    /* world(renderer point at t) = world point at t */
                    for (int r = 0; r < 3; r++) {
                        double q = 0;
                        for (int k = 0; k < 3; k++)
                            q += (m[r][k] / (k == 0   ? v->sx
                                             : k == 1 ? v->sy
                                                      : v->sz)) *
                                 (ro[k] + t * rd[k]);
                        worst = fmax(worst, fabs(q + o[r] - (wo[r] + t * wd[r])));
                    }
                }
                double wl = sqrt(wd[0] * wd[0] + wd[1] * wd[1] + wd[2] * wd[2]);
                worst = fmax(worst, fabs(wl - 1));
            }
        CHECK(worst < 1e-9, "mapped rays off the world rays by %g", worst);
    }
    vol_free(v);
}

/* Volumes without a placement: cam_params_set_volume leaves the camera as it was, so every
 * algorithm renders bit for bit what it rendered before volumes had placements. */
static void test_unplaced_identical(void) {
    char err[256];
    const char *specs[] = {"phantom:tangent:40", "phantom:ml:33"};
    for (int si = 0; si < 2; si++) {
        vol *v = vol_load(specs[si], NULL, err);
        CHECK(v != NULL, "%s", err);
        if (!v) continue;
        CHECK(!v->orient.placed && !v->orient.known, "%s: placed", specs[si]);
        mat m[2] = {{60, 140, {0.2f, 0.5f, 1}, 0.05}, {140, 255, {1, 0.9f, 0.6f}, 0.2}};
        mat_set ms;
        CHECK(mat_set_init(&ms, m, 2, err) == 0, "%s", err);
        for (int alg = 0; alg < 3; alg++)
            for (int c = 0; c < 3; c++) {
                cam_params cp;
                cam_params_default(&cp);
                if (c == 0) cp.azimuth = 30, cp.elevation = 20;
                if (c == 1) cp.projection = CAM_PERSPECTIVE, cp.azimuth = -90, cp.roll = 10;
                if (c == 2) {
                    cp.explicit_eye = 1;
                    double e[3] = {100, 80, -60}, ce[3] = {20, 20, 20}, u[3] = {0, 1, 0};
                    memcpy(cp.eye, e, sizeof e), memcpy(cp.center, ce, sizeof ce);
                    memcpy(cp.up, u, sizeof u);
                }
                cam_params placed = cp;
                cam_params_set_volume(&placed, v);
                CHECK(memcmp(&placed, &cp, sizeof cp) == 0, "%s: set_volume changed the camera",
                      specs[si]);
                rc_options o;
                rc_options_default(&o);
                o.algorithm = (rc_algorithm)alg;
                float *a = calloc((size_t)W * H * 4, sizeof(float)),
                      *b = calloc((size_t)W * H * 4, sizeof(float));
                rc_frame f1, f2;
                if (a && b && rc_frame_init(&f1, v, &cp, &ms, &o, W, H, err) == 0 &&
                    rc_frame_init(&f2, v, &placed, &ms, &o, W, H, err) == 0) {
                    rc_scratch *s = rc_scratch_new();
                    rc_stats st;
                    memset(&st, 0, sizeof st);
                    rc_render_tile(&f1, 0, H, a, &st, s);
                    rc_render_tile(&f2, 0, H, b, &st, s);
                    CHECK(memcmp(a, b, (size_t)W * H * 4 * sizeof(float)) == 0,
                          "%s %s camera %d: images differ", specs[si],
                          rc_algorithm_name((rc_algorithm)alg), c);
                    rc_scratch_free(s);
                    rc_frame_destroy(&f1);
                    rc_frame_destroy(&f2);
                }
                free(a), free(b);
            }
        vol_free(v);
    }
}

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray-orient-XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    snprintf(made_dir, sizeof made_dir, "%s", tmpdir);
    materials_init();
    placements_init();
    cameras_init();
    test_views();
    test_world_lengths();
    test_unplaced_identical();
    test_formats_render();
    test_world_cuts_and_shading();
    test_convergence();
    test_not_mirrored();
    nftw(tmpdir, rm_one, 16, FTW_DEPTH | FTW_PHYS);
    return CHECK_DONE();
}
