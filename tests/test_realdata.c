/* test_realdata.c - the two real volumes `make data` prepares (scripts/prepare-data.sh, from the
 * Debian packages invesalius-examples and mricron-data), checked against what their sources
 * say and carried through other formats without change.
 *
 * CT head (data/ct-head.nhdr + ct-head.raw, from Cranium.inv3): 256x256x108 i16 in Hounsfield
 * units; the shape, dtype, spacing and value range are checked against main.plist and every
 * sample against matrix.dat, both read here straight from the .inv3 (a gzip tar) and not through
 * prepare-data.sh's sed, so a wrong extraction fails. The raw file through the raw loader must
 * equal the NRRD. MRI head (data/mri-head.nii.gz, mricron's ch2): 181x217x181 u8, 1 mm; header
 * and samples read here with zlib alone and compared with nifti_load's volume.
 * Then each volume is written in other formats with volfile.h (CT as NIfTI-1 and MetaImage, MRI
 * as NRRD), loaded back through vol_load(), and must have identical samples, and a render of it
 * (a preset's camera and materials, config/presets/) must equal the original's bit for bit.
 * NIfTI-1 stores spacing as float32: the CT's 0.9570312 comes back rounded (checked), and the
 * render comparison loads it with the original spacing given (vol_load_opts.spacing).
 *
 * Missing data is a failure, not a skip: `make test` depends on `make data`. Runs from the
 * repository root (data/), or from $COHRAY_DATA. */
#include "../core/image.h"
#include "../core/load.h"
#include "../core/render.h"
#include "../core/tf.h"
#include "check.h"

#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include "tmpdir.h"
#include "volfile.h"

static const char *const INV3 = "/usr/share/doc/invesalius-examples/examples/Cranium.inv3";

static char datadir[128] = "data";

static void data_path(char out[256], const char *name) {
    snprintf(out, 256, "%.127s/%.100s", datadir, name);
}

/* The file must be there; if not, the one fix is `make data`. */
static int need(const char *path) {
    int ok = access(path, R_OK) == 0;
    CHECK(ok,
          "%s is missing: run `make data` (scripts/prepare-data.sh, which installs the Debian "
          "packages invesalius-examples and mricron-data and prepares data/)",
          path);
    return ok;
}

/* ---- the CT's source, read independently: a gzip tar holding main.plist and matrix.dat ---- */

typedef struct {
    char *plist;     /* NUL-terminated */
    uint8_t *matrix; /* the raw samples */
    size_t matrix_len;
} inv3;

static int read_all(gzFile g, void *dst, size_t len) {
    uint8_t *p = dst;
    while (len) {
        unsigned ask = len > (1u << 30) ? (1u << 30) : (unsigned)len;
        int r = gzread(g, p, ask);
        if (r <= 0) return -1;
        p += r, len -= (size_t)r;
    }
    return 0;
}

static int ends_with(const char *s, const char *suffix) {
    size_t n = strlen(s), m = strlen(suffix);
    return n >= m && strcmp(s + n - m, suffix) == 0;
}

/* The two members of the .inv3 (ustar: 512-byte headers, the size in octal at byte 124). */
static int read_inv3(const char *path, inv3 *out) {
    memset(out, 0, sizeof *out);
    gzFile g = gzopen(path, "rb");
    if (!g) return -1;
    uint8_t h[512];
    while (read_all(g, h, 512) == 0 && h[0] != 0) {
        char name[101], size_txt[13];
        memcpy(name, h, 100), name[100] = '\0';
        memcpy(size_txt, h + 124, 12), size_txt[12] = '\0';
        size_t size = (size_t)strtoull(size_txt, NULL, 8), padded = (size + 511) / 512 * 512;
        int regular = h[156] == '0' || h[156] == '\0';
        uint8_t *buf = NULL;
        if (regular && (ends_with(name, "/main.plist") || ends_with(name, "/matrix.dat"))) {
            buf = malloc(padded + 1);
            if (!buf || read_all(g, buf, padded) != 0) {
                free(buf);
                break;
            }
            buf[size] = '\0';
            if (ends_with(name, "/main.plist") && !out->plist)
                out->plist = (char *)buf;
            else if (!out->matrix)
                out->matrix = buf, out->matrix_len = size;
            else
                free(buf);
        } else if (padded && gzseek(g, (z_off_t)padded, SEEK_CUR) < 0) {
            break;
        }
    }
    gzclose(g);
    return out->plist && out->matrix ? 0 : -1;
}

/* The n numbers in <tag> elements after <key>key</key>; returns how many were found. */
static int plist_numbers(const char *plist, const char *key, const char *tag, double *out, int n) {
    char k[64], t[32];
    snprintf(k, sizeof k, "<key>%s</key>", key);
    snprintf(t, sizeof t, "<%s>", tag);
    const char *p = strstr(plist, k);
    if (!p) return 0;
    int got = 0;
    for (; got < n; got++) {
        const char *q = strstr(p, t);
        if (!q) break;
        p = q + strlen(t);
        out[got] = strtod(p, NULL);
    }
    return got;
}

/* ---- renders ---- */

typedef struct {
    const char *preset; /* where the camera and materials come from */
    double eye[3], center[3], up[3];
    mat m[3];
    int nm;
} view;

/* config/presets/ct-head-bone.json */
static const view CT_VIEW = {
    "ct-head-bone",
    {122, 650, 80},
    {122, 122, 80},
    {0, 0, 1},
    {{-500, -100, {0.95f, 0.7f, 0.6f}, 0.004}, {250, 3100, {1.0f, 0.97f, 0.9f}, 0.08}},
    2};
/* config/presets/mri-head.json */
static const view MRI_VIEW = {"mri-head",
                              {-250, 400, 72},
                              {90, 108, 72},
                              {0, 0, 1},
                              {{25, 60, {0.95f, 0.75f, 0.65f}, 0.015},
                               {95, 140, {0.9f, 0.85f, 0.8f}, 0.04},
                               {140, 255, {1.0f, 1.0f, 1.0f}, 0.3}},
                              3};

enum { W = 72, H = 64 };

/* The view of v, perspective, over a transparent background (so alpha shows what was hit).
 * NULL on failure (said). Caller frees. */
static float *render(const vol *v, const view *vw) {
    char err[256];
    cam_params cp;
    cam_params_default(&cp);
    cp.projection = CAM_PERSPECTIVE, cp.fov = 30, cp.explicit_eye = 1;
    memcpy(cp.eye, vw->eye, sizeof cp.eye);
    memcpy(cp.center, vw->center, sizeof cp.center);
    memcpy(cp.up, vw->up, sizeof cp.up);
    mat_set ms;
    rc_options o;
    rc_options_default(&o);
    o.background[3] = 0;
    rc_frame f;
    if (mat_set_init(&ms, vw->m, vw->nm, err) != 0 ||
        rc_frame_init(&f, v, &cp, &ms, &o, W, H, err) != 0) {
        CHECK(0, "%s: %s", vw->preset, err);
        return NULL;
    }
    float *img = calloc((size_t)W * H * 4, sizeof(float));
    rc_scratch *s = rc_scratch_new();
    rc_stats st = {0};
    if (img && s)
        for (int y = 0; y < H; y += 8) rc_render_tile(&f, y, y + 8, img, &st, s);
    rc_scratch_free(s);
    rc_frame_destroy(&f);
    return img;
}

/* The original's render, kept per view so each copy is compared with it. */
static float *render_of_original(const vol *v, const view *vw) {
    float *img = render(v, vw);
    if (!img) return NULL;
    size_t hit = 0;
    for (size_t i = 0; i < (size_t)W * H; i++) hit += img[i * 4 + 3] > 0.05f;
    /* An empty image would equal any other empty image: the comparison needs something seen. */
    CHECK(hit > (size_t)W * H / 10, "%s: only %zu of %d pixels show anything", vw->preset, hit,
          W * H);
    return img;
}

static void check_same_render(const char *what, const float *want, const vol *v, const view *vw) {
    float *img = render(v, vw);
    if (!img || !want) {
        free(img);
        return;
    }
    img_diff d;
    img_compare(want, img, (size_t)W * H, &d);
    CHECK(d.max_abs == 0 && memcmp(want, img, (size_t)W * H * 4 * sizeof(float)) == 0,
          "%s: render differs from the original's (max abs diff %g)", what, d.max_abs);
    free(img);
}

/* The shaded bone preset (config/presets/ct-head-shaded-bone.json: its camera, transfer
 * function and shading) on the real CT at 80x80, coherent without early termination against
 * the reference: max 1/255 over every channel, unclamped. Real data holds what random volumes
 * did not show: with the shaded parts checked to 2e-4 one pixel here was 1.22/255 off (the
 * reference itself converged: 8x its steps changed it by 2e-6); checked to 1e-5 it is 0.43. */
static void check_shaded_ct(const vol *ct) {
    enum { S = 80 };
    char err[256];
    tf_desc t;
    memset(&t, 0, sizeof t);
    static const double cv[4] = {-1000, -16, 641, 3071};
    static const float cc[4][3] = {
        {0, 0, 0}, {0.73f, 0.25f, 0.3f}, {0.91f, 0.82f, 0.55f}, {1, 1, 1}};
    static const double ov[4] = {-1000, -16, 641, 3071}, oa[4] = {0, 0, 0.72, 0.71};
    t.ncolor = t.nopacity = 4, t.unit_distance = 1;
    memcpy(t.color_v, cv, sizeof cv), memcpy(t.color, cc, sizeof cc);
    memcpy(t.opacity_v, ov, sizeof ov), memcpy(t.opacity, oa, sizeof oa);
    mat_set ms;
    CHECK(tf_build(&ms, &t, err) == 0, "tf_build: %s", err);
    cam_params cp;
    cam_params_default(&cp);
    cp.projection = CAM_PERSPECTIVE, cp.fov = 30, cp.explicit_eye = 1;
    memcpy(cp.eye, (double[3]){122, 650, 80}, sizeof cp.eye);
    memcpy(cp.center, (double[3]){122, 122, 80}, sizeof cp.center);
    memcpy(cp.up, (double[3]){0, 0, 1}, sizeof cp.up);
    float *img[2] = {calloc((size_t)S * S * 4, sizeof(float)),
                     calloc((size_t)S * S * 4, sizeof(float))};
    rc_scratch *s = rc_scratch_new();
    for (int a = 0; a < 2 && img[0] && img[1] && s; a++) {
        rc_options o;
        rc_options_default(&o);
        o.algorithm = a == 0 ? RC_COHERENT : RC_REFERENCE;
        o.min_transmittance = 0;
        o.shading = (rc_shading){1, 0.1, 0.9, 0.2, 10};
        rc_frame f;
        if (rc_frame_init(&f, ct, &cp, &ms, &o, S, S, err) != 0) {
            CHECK(0, "shaded CT: %s", err);
            break;
        }
        rc_stats st = {0};
        rc_render_tile(&f, 0, S, img[a], &st, s);
        rc_frame_destroy(&f);
    }
    img_diff d;
    if (img[0] && img[1]) {
        img_compare(img[0], img[1], (size_t)S * S, &d);
        CHECK(d.max_abs <= 1.0 / 255, "shaded CT bone preset: coherent %.3f/255 off the reference",
              d.max_abs * 255);
        printf("shaded CT bone preset %dx%d: coherent vs reference max %.3f/255, PSNR %.1f dB\n", S,
               S, d.max_abs * 255, d.psnr);
    }
    rc_scratch_free(s);
    free(img[0]);
    free(img[1]);
}

/* ---- a copy in another format ---- */

/* Loads tmpdir/name with the spacing given (NULL: the file's own). */
/* x rounded to float32 and back. Through a volatile: gcc 12 -O2 was seen dropping the plain
 * (double)(float) round trip here (stored.sx kept the unrounded value). */
static double to_f32(double x) {
    volatile float f = (float)x;
    return f;
}

static vol *load_copy(const char *name, const double *spacing) {
    char p[256], err[256] = "";
    path_in(p, name);
    vol_load_opts o = {NULL, NULL, {0, 0, 0}, 0};
    if (spacing) memcpy(o.spacing, spacing, sizeof o.spacing);
    vol *v = vol_load(p, &o, err);
    CHECK(v != NULL, "%s: %s", name, err);
    return v;
}

/* ---- CT ---- */

static void test_ct(void) {
    char nhdr[256], raw[256], err[256] = "";
    data_path(nhdr, "ct-head.nhdr");
    data_path(raw, "ct-head.raw");
    int have = need(nhdr) & need(raw) & need(INV3);
    if (!have) return;
    vol *ct = vol_load(nhdr, NULL, err);
    CHECK(ct != NULL, "%s", err);
    if (!ct) return;
    CHECK(ct->type == VOL_I16 && ct->nx == 256 && ct->ny == 256 && ct->nz == 108,
          "CT: %s %dx%dx%d, want i16 256x256x108", vol_type_name(ct->type), ct->nx, ct->ny, ct->nz);
    CHECK(fabs(ct->sx - 0.9570312) < 1e-9 && fabs(ct->sy - 0.9570312) < 1e-9 && ct->sz == 1.5,
          "CT: spacing %.17g %.17g %.17g, want 0.9570312 0.9570312 1.5", ct->sx, ct->sy, ct->sz);
    /* Hounsfield units: air at -1024 (what scanners store outside the body), bone past 1000. */
    CHECK(ct->vmin == -1024 && ct->vmax > 1000 && ct->vmax < 4096, "CT: range [%g, %g]", ct->vmin,
          ct->vmax);

    /* Against the source, read here. */
    inv3 src;
    CHECK(read_inv3(INV3, &src) == 0, "%s: no main.plist and matrix.dat in it", INV3);
    if (src.plist) {
        double shape[3] = {0}, sp[3] = {0}, range[2] = {0};
        CHECK(plist_numbers(src.plist, "shape", "integer", shape, 3) == 3, "main.plist: shape");
        CHECK(plist_numbers(src.plist, "spacing", "real", sp, 3) == 3, "main.plist: spacing");
        CHECK(plist_numbers(src.plist, "scalar_range", "integer", range, 2) == 2,
              "main.plist: scalar_range");
        CHECK(strstr(src.plist, "<key>dtype</key>") &&
                  strstr(strstr(src.plist, "<key>dtype</key>"), "<string>int16</string>"),
              "main.plist: dtype is not int16");
        /* shape is numpy's (z, y, x); spacing is (x, y, z). */
        CHECK(ct->nx == shape[2] && ct->ny == shape[1] && ct->nz == shape[0],
              "CT dims %dx%dx%d, main.plist shape %g %g %g (z y x)", ct->nx, ct->ny, ct->nz,
              shape[0], shape[1], shape[2]);
        CHECK(ct->sx == sp[0] && ct->sy == sp[1] && ct->sz == sp[2],
              "CT spacing %.17g %.17g %.17g, main.plist %.17g %.17g %.17g", ct->sx, ct->sy, ct->sz,
              sp[0], sp[1], sp[2]);
        /* The plist's range is the scanner's; this crop of it keeps the minimum. */
        CHECK(ct->vmin == range[0] && ct->vmax <= range[1],
              "CT range [%g, %g], main.plist scalar_range [%g, %g]", ct->vmin, ct->vmax, range[0],
              range[1]);
    }
    if (src.matrix) {
        int same = src.matrix_len == ct->bytes;
        const int16_t *s = ct->data;
        for (size_t i = 0; same && i < ct->bytes / 2; i++) /* little endian, x fastest */
            same = (int16_t)(uint16_t)(src.matrix[2 * i] | src.matrix[2 * i + 1] << 8) == s[i];
        CHECK(same, "CT samples differ from matrix.dat in %s (%zu bytes, volume %zu)", INV3,
              src.matrix_len, ct->bytes);
    }
    free(src.plist);
    free(src.matrix);

    /* The raw file the header points to, through the raw loader. */
    vol_raw_desc rd = {{256, 256, 108}, SIO_I16, 0, 0};
    vol_load_opts ro = {NULL, &rd, {ct->sx, ct->sy, ct->sz}, 0};
    vol *r = vol_load(raw, &ro, err);
    CHECK(r != NULL, "%s (raw): %s", raw, err);
    if (r) vf_check_same("CT raw vs NRRD", r, ct);
    vol_free(r);

    /* As NIfTI-1 and as MetaImage. */
    float *want = render_of_original(ct, &CT_VIEW);
    vf_samples s = vf_of_vol(ct);
    vf_nifti_hdr h = vf_nifti_hdr_of(&s, 1);
    char nii[96];
    CHECK(vf_nifti("ct", VF_NII_GZ, &h, &s, 0, nii) == 0, "write ct.nii.gz");
    vol *n = load_copy(nii, NULL);
    if (n) {
        vol stored = *ct; /* the CT as NIfTI-1 can state it: float32 pixdim */
        stored.sx = to_f32(ct->sx), stored.sy = to_f32(ct->sy), stored.sz = to_f32(ct->sz);
        CHECK(n->sx != ct->sx,
              "CT spacing %.17g survives float32: pick a volume where it "
              "does not, or this part tests nothing",
              ct->sx);
        vf_check_same("CT as NIfTI", n, &stored);
    }
    vol_free(n);
    n = load_copy(nii, (double[3]){ct->sx, ct->sy, ct->sz});
    if (n) {
        vf_check_same("CT as NIfTI, spacing given", n, ct);
        check_same_render("CT as NIfTI", want, n, &CT_VIEW);
    }
    vol_free(n);
    vf_mhd_opts mo = {.compress = VF_ZLIB};
    CHECK(vf_mhd("ct.mha", &s, &mo) == 0, "write ct.mha");
    vol *m = load_copy("ct.mha", NULL);
    if (m) {
        vf_check_same("CT as MetaImage", m, ct);
        check_same_render("CT as MetaImage", want, m, &CT_VIEW);
    }
    vol_free(m);
    free(want);
    check_shaded_ct(ct);
    vol_free(ct);
}

/* ---- MRI ---- */

static void test_mri(void) {
    char path[256], err[256] = "";
    data_path(path, "mri-head.nii.gz");
    if (!need(path)) return;
    vol *mri = vol_load(path, NULL, err);
    CHECK(mri != NULL, "%s", err);
    if (!mri) return;
    CHECK(mri->type == VOL_U8 && mri->nx == 181 && mri->ny == 217 && mri->nz == 181,
          "MRI: %s %dx%dx%d, want u8 181x217x181", vol_type_name(mri->type), mri->nx, mri->ny,
          mri->nz);
    CHECK(mri->sx == 1 && mri->sy == 1 && mri->sz == 1, "MRI: spacing %g %g %g, want 1 mm", mri->sx,
          mri->sy, mri->sz);
    CHECK(mri->vmin == 0 && mri->vmax > 200 && mri->vmax <= 255, "MRI: range [%g, %g]", mri->vmin,
          mri->vmax);

    /* The file read here with zlib: a little-endian NIfTI-1 header, then u8 samples. */
    gzFile g = gzopen(path, "rb");
    uint8_t hdr[352];
    int hdr_ok = g && gzread(g, hdr, sizeof hdr) == (int)sizeof hdr;
    CHECK(hdr_ok, "%s: cannot read its header with zlib", path);
    if (hdr_ok) {
        int16_t dim[8], datatype;
        float pixdim[8], vox_offset, slope;
        memcpy(dim, hdr + 40, sizeof dim);
        memcpy(&datatype, hdr + 70, 2);
        memcpy(pixdim, hdr + 76, sizeof pixdim);
        memcpy(&vox_offset, hdr + 108, 4);
        memcpy(&slope, hdr + 112, 4);
        CHECK(memcmp(hdr + 344, "n+1", 4) == 0 && dim[0] == 3 && dim[1] == mri->nx &&
                  dim[2] == mri->ny && dim[3] == mri->nz && datatype == DT_UINT8 &&
                  pixdim[1] == mri->sx && pixdim[2] == mri->sy && pixdim[3] == mri->sz &&
                  vox_offset == 352 && (slope == 0 || slope == 1),
              "%s: header (dim %d %d %d %d, datatype %d, pixdim %g %g %g, offset %g, slope %g) "
              "does not match the volume",
              path, dim[0], dim[1], dim[2], dim[3], datatype, pixdim[1], pixdim[2], pixdim[3],
              vox_offset, slope);
        uint8_t *b = malloc(mri->bytes);
        int read_ok = b && read_all(g, b, mri->bytes) == 0;
        CHECK(read_ok && memcmp(b, mri->data, mri->bytes) == 0,
              "%s: samples read with zlib differ from nifti_load's", path);
        free(b);
    }
    if (g) gzclose(g);

    /* As NRRD (gzip, big endian: both byte orders and an encoding on the way). */
    float *want = render_of_original(mri, &MRI_VIEW);
    vf_samples s = vf_of_vol(mri);
    vf_nrrd_opts no = {.gzip = 1, .big_endian = 1};
    CHECK(vf_nrrd("mri.nrrd", &s, &no) == 0, "write mri.nrrd");
    vol *n = load_copy("mri.nrrd", NULL);
    if (n) {
        vf_check_same("MRI as NRRD", n, mri);
        check_same_render("MRI as NRRD", want, n, &MRI_VIEW);
    }
    vol_free(n);
    free(want);
    vol_free(mri);
}

int main(void) {
    const char *d = getenv("COHRAY_DATA");
    if (d && *d) snprintf(datadir, sizeof datadir, "%.127s", d);
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray_realdata_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_ct();
    test_mri();
    tmpdir_remove_made();
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
