/* test_nifti.c - nifti_load against NIfTI files this test writes itself (in a mkdtemp directory,
 * removed at the end; no binary fixtures in git) with volfile.h: nifti_1_header / nifti_2_header
 * structs filled by hand (byte-swapped for the big-endian cases), samples serialized byte by
 * byte, gzip through zlib; the broken files from the same pieces. Checks dims, spacing, type and
 * every sample (after scaling) of each good file, that the same volume written as NRRD gives
 * identical samples through nrrd_load, and that each bad file fails cleanly with an error naming
 * it. */
#include "../core/nifti_load.h"
#include "../core/nrrd_load.h"
#include "check.h"

#include <float.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "tmpdir.h"
#include "volfile.h"

/* ---- NIfTI files through volfile.h ---- */

/* The layouts the cases name: volfile.h's four, and three of them as NIfTI-2. */
enum { NII, NII_GZ, PAIR, PAIR_GZ, NII2, NII2_GZ, PAIR2 };

static int is_v2(int layout) {
    return layout == NII2 || layout == NII2_GZ || layout == PAIR2;
}

static int vf_layout(int layout) {
    static const int m[] = {VF_NII, VF_NII_GZ, VF_PAIR, VF_PAIR_GZ, VF_NII, VF_NII_GZ, VF_PAIR};
    return m[layout];
}

typedef vf_nifti_hdr hdr_spec;

/* The header bytes of s in the layout's NIfTI version; returns their count. */
static size_t make_header(const hdr_spec *s, int layout, int big, uint8_t out[548]) {
    hdr_spec h = *s;
    h.version = is_v2(layout) ? 2 : 1;
    return vf_nifti_header(&h, vf_layout(layout), big, out);
}

/* Header + data (already in the header's byte order): base "x" gives x.nii, x.nii.gz or
 * x.hdr + x.img (+ .gz). Returns 0 and the name to load in load_name. */
static int write_nifti(const char *base, int layout, const hdr_spec *s, int big,
                       const uint8_t *data, size_t len, char load_name[96]) {
    hdr_spec h = *s;
    h.version = is_v2(layout) ? 2 : 1;
    return vf_nifti_write(base, vf_layout(layout), &h, big, data, len, load_name);
}

/* ---- good files ---- */

typedef struct {
    const char *base;
    sio_type t;
    int layout, big;
    int n[4];         /* nx ny nz, and nt (0: a 3-D header) */
    double pixdim[3]; /* as stored; the spacing is the magnitude */
    double slope, inter;
    vol_type want; /* the type the volume should have */
} good_case;

/* clang-format off */
static const good_case goods[] = {
    {"u8", SIO_U8, NII, 0, {5, 4, 3, 0}, {0.5, 1, 2}, 0, 0, VOL_U8},
    {"u8_gz", SIO_U8, NII_GZ, 0, {5, 4, 3, 0}, {1, 2, 3}, 0, 0, VOL_U8},
    {"u8_pair", SIO_U8, PAIR, 0, {5, 4, 3, 0}, {0.7, 0.7, 1.25}, 0, 0, VOL_U8},
    {"u8_id", SIO_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, 0, VOL_U8},        /* identity */
    {"u8_nan", SIO_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, NAN, 5, VOL_U8},     /* NaN: none */
    {"u8_scaled", SIO_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 0.5, 10, VOL_F32},
    {"u8_shift", SIO_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, -1000, VOL_F32}, /* not u8 */
    {"i8", SIO_I8, NII, 0, {5, 4, 3, 0}, {1, -1.5, 2}, 0, 0, VOL_I16},
    {"i8_pair_gz", SIO_I8, PAIR_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_I16},
    {"i8_scaled", SIO_I8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 2, 1, VOL_I16},   /* fits i16 */
    {"i16", SIO_I16, NII, 0, {5, 4, 3, 0}, {0.25, 0.5, 4}, 0, 0, VOL_I16},
    {"i16_be", SIO_I16, NII, 1, {5, 4, 3, 0}, {-0.25, 0.5, 4}, 0, 0, VOL_I16},
    {"i16_be_gz", SIO_I16, NII_GZ, 1, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_I16},
    {"u16_shift", SIO_U16, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, -32768, VOL_F32}, /* not u16 */
    {"i8_ct", SIO_I8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, -1024, VOL_I16},   /* CT-like */
    {"i16_scaled", SIO_I16, NII_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0.125, -3.5, VOL_F32},
    {"u16", SIO_U16, PAIR, 1, {5, 4, 3, 0}, {2, 3, 4}, 0, 0, VOL_U16},
    {"u16_scaled", SIO_U16, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1.5, 0, VOL_F32},
    {"i32", SIO_I32, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"i32_be_scaled", SIO_I32, NII, 1, {5, 4, 3, 0}, {1, 1, 1}, 1e-3, 7, VOL_F32},
    {"u32", SIO_U32, NII_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"i64", SIO_I64, NII2, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"u64", SIO_U64, NII2, 1, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"f32", SIO_F32, NII, 0, {5, 4, 3, 0}, {0.9, 0.9, 3.3}, 0, 0, VOL_F32},
    {"f32_scaled_pair", SIO_F32, PAIR, 0, {5, 4, 3, 0}, {1, 1, 1}, -2, 0.25, VOL_F32},
    {"f64", SIO_F64, NII, 0, {5, 4, 3, 0}, {0.1, 0.2, 0.3}, 0, 0, VOL_F32},
    {"f64_be_gz", SIO_F64, NII_GZ, 1, {5, 4, 3, 0}, {1, 1, 1}, 3, -1, VOL_F32},
    /* NIfTI-2 */
    {"n2_u8", SIO_U8, NII2, 0, {5, 4, 3, 0}, {0.5, 1, 2}, 0, 0, VOL_U8},
    {"n2_i16_be", SIO_I16, NII2, 1, {5, 4, 3, 0}, {0.5, 0.75, 1}, 2, -100, VOL_F32},
    {"n2_f32_gz", SIO_F32, NII2_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"n2_f64_pair", SIO_F64, PAIR2, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    /* 4-D with one time point; larger and odd-sized. */
    {"t1", SIO_U16, NII, 0, {5, 4, 3, 1}, {1, 2, 3}, 0, 0, VOL_U16},
    {"big_i16_gz", SIO_I16, NII_GZ, 1, {67, 45, 23, 0}, {0.7, 0.7, 1.25}, 1, -1024, VOL_F32},
    {"big_u8_pair", SIO_U8, PAIR_GZ, 0, {33, 65, 17, 0}, {1, 1, 1}, 0, 0, VOL_U8},
};
/* clang-format on */

static hdr_spec spec_of(const good_case *c) {
    hdr_spec s;
    memset(&s, 0, sizeof s);
    s.dim[0] = c->n[3] ? 4 : 3;
    for (int i = 0; i < 3; i++) s.dim[i + 1] = c->n[i], s.pixdim[i + 1] = c->pixdim[i];
    for (int i = 4; i < 8; i++) s.dim[i] = 1, s.pixdim[i] = 1;
    s.pixdim[0] = -1; /* qfac, ignored */
    s.datatype = vf_nifti_datatype(c->t), s.bitpix = (int)sio_size(c->t) * 8;
    s.slope = c->slope, s.inter = c->inter;
    return s;
}

/* What nifti_load should make of a stored value: slope*raw+inter in double, then the volume
 * type. The header stores NIfTI-1 scaling as float. */
static double want_value(const good_case *c, double raw) {
    int v2 = is_v2(c->layout);
    double slope = v2 ? c->slope : (double)(float)c->slope;
    double inter = v2 ? c->inter : (double)(float)c->inter;
    double x = vf_held(c->t, raw);
    if (slope != 0 && !isnan(slope)) x = x * slope + inter;
    return c->want == VOL_F32 ? (double)(float)x : x;
}

/* |pixdim| as the header holds it: NIfTI-1 stores floats. */
static double stored_spacing(const good_case *c, int a) {
    int v2 = is_v2(c->layout);
    return fabs(v2 ? c->pixdim[a] : (double)(float)c->pixdim[a]);
}

/* A NRRD file of the expected volume: the raw type and values when unscaled (so nrrd_load does
 * the same conversion), the volume type and scaled values otherwise. */
static int write_nrrd(const char *name, const good_case *c, const double *raw, size_t n) {
    int scaled = c->slope != 0 && !isnan(c->slope) && !(c->slope == 1 && c->inter == 0);
    sio_type t = c->t;
    if (scaled) t = vf_sio_of(c->want);
    uint8_t *all = malloc(n * sio_size(t));
    if (!all) return -1;
    for (size_t i = 0; i < n; i++)
        vf_put(all + i * sio_size(t), t, scaled ? want_value(c, raw[i]) : raw[i], 0);
    vf_samples s = {t,
                    {c->n[0], c->n[1], c->n[2]},
                    {stored_spacing(c, 0), stored_spacing(c, 1), stored_spacing(c, 2)},
                    0,
                    all};
    int rc = vf_nrrd(name, &s, NULL);
    free(all);
    return rc;
}

static void check_good(const good_case *c) {
    size_t n = (size_t)c->n[0] * c->n[1] * c->n[2], sz = sio_size(c->t);
    double *raw = NULL;
    uint8_t *bytes = vf_make_samples(c->t, n, c->big, 0, 1, &raw);
    char name[96], p[256], err[256] = "";
    hdr_spec s = spec_of(c);
    int ok = bytes != NULL;
    ok = ok && write_nifti(c->base, c->layout, &s, c->big, bytes, n * sz, name) == 0;
    CHECK(ok, "%s: could not write the test file", c->base);
    if (!ok) goto out;
    path_in(p, name);
    vol *v = nifti_load(p, NULL, err);
    CHECK(v != NULL, "%s: %s", name, err);
    if (!v) goto out;
    CHECK(v->nx == c->n[0] && v->ny == c->n[1] && v->nz == c->n[2],
          "%s: dims %dx%dx%d, want %dx%dx%d", name, v->nx, v->ny, v->nz, c->n[0], c->n[1], c->n[2]);
    double sp[3];
    for (int a = 0; a < 3; a++) sp[a] = stored_spacing(c, a);
    CHECK(v->sx == sp[0] && v->sy == sp[1] && v->sz == sp[2],
          "%s: spacing %.9g %.9g %.9g, want %.9g %.9g %.9g", name, v->sx, v->sy, v->sz, sp[0],
          sp[1], sp[2]);
    CHECK(v->type == c->want, "%s: type %s, want %s", name, vol_type_name(v->type),
          vol_type_name(c->want));
    CHECK(v->bricks.min != NULL, "%s: not finished", name);
    if (v->nx == c->n[0] && v->ny == c->n[1] && v->nz == c->n[2]) {
        size_t bad = 0, first = 0;
        for (size_t i = 0; i < n; i++)
            if ((double)vol_at(v, i) != want_value(c, raw[i]) && bad++ == 0) first = i;
        CHECK(bad == 0, "%s: %zu samples differ, first #%zu: %.9g vs %.9g", name, bad, first,
              (double)vol_at(v, first), want_value(c, raw[first]));
        /* The same volume as NRRD. */
        char nname[96], np[256], nerr[256] = "";
        snprintf(nname, sizeof nname, "%.60s.nrrd", c->base);
        CHECK(write_nrrd(nname, c, raw, n) == 0, "%s: write", nname);
        path_in(np, nname);
        vol *w = nrrd_load(np, NULL, nerr);
        CHECK(w != NULL, "%s: %s", nname, nerr);
        if (w) vf_check_same(nname, w, v);
        vol_free(w);
    }
    vol_free(v);
out:
    free(raw);
    free(bytes);
}

static void test_good(void) {
    for (size_t i = 0; i < sizeof goods / sizeof goods[0]; i++) check_good(&goods[i]);
}

/* The pair may be loaded by either name; the .img name too. */
static void test_pair_names(void) {
    char p[256], err[256] = "";
    path_in(p, "u8_pair.img");
    vol *v = nifti_load(p, NULL, err);
    CHECK(v && v->nx == 5 && v->type == VOL_U8, "u8_pair.img: %s", err);
    vol_free(v);
    /* nifticlib would find x.nii.gz for a missing x.nii; we load only the named file. */
    path_in(p, "u8_gz.nii");
    err[0] = '\0';
    v = nifti_load(p, NULL, err);
    CHECK(v == NULL && strstr(err, "u8_gz.nii") && strstr(err, "cannot open"),
          "u8_gz.nii (missing): \"%s\"", err);
    vol_free(v);
}

/* ---- bad files ---- */

static void expect_fail(const char *name, const char *want_in_err) {
    char p[256], err[256];
    memset(err, 0, sizeof err);
    path_in(p, name);
    vol *v = nifti_load(p, NULL, err);
    CHECK(v == NULL, "%s: loaded, should have failed", name);
    vol_free(v);
    CHECK(err[0] != '\0', "%s: empty error", name);
    CHECK(strncmp(err, p, strlen(p)) == 0 && strncmp(err + strlen(p), ": ", 2) == 0,
          "%s: error does not start with the path: \"%s\"", name, err);
    if (want_in_err)
        CHECK(strstr(err, want_in_err) != NULL, "%s: error \"%s\" lacks \"%s\"", name, err,
              want_in_err);
}

/* A small header spec: 4x4x4 of type dt, and a file of it with `len` data bytes. */
static void bad_file(const char *base, int layout, hdr_spec s, size_t len, const char *want) {
    uint8_t *data = calloc(len ? len : 1, 1);
    char name[96];
    CHECK(data && write_nifti(base, layout, &s, 0, data, len, name) == 0, "write %s", base);
    free(data);
    expect_fail(name, want);
}

static hdr_spec small(int dt, int bitpix) {
    hdr_spec s;
    memset(&s, 0, sizeof s);
    s.dim[0] = 3, s.dim[1] = s.dim[2] = s.dim[3] = 4;
    for (int i = 4; i < 8; i++) s.dim[i] = 1;
    for (int i = 0; i < 8; i++) s.pixdim[i] = 1;
    s.datatype = dt, s.bitpix = bitpix;
    return s;
}

static void test_bad(void) {
    hdr_spec s = small(DT_INT16, 16);
    /* Truncated data: plain (size known before reading), gzip (found while reading), pair. */
    bad_file("trunc", NII, s, 100, "the file has");
    bad_file("trunc_gz", NII_GZ, s, 100, "ends after");
    bad_file("trunc_pair", PAIR, s, 127, "the file has");
    bad_file("trunc_n2", NII2, s, 0, "the file has");
    /* A gzip stream cut in the middle. */
    {
        uint8_t h[548], data[128 + 352];
        size_t hl = make_header(&s, NII, 0, h);
        memcpy(data, h, hl);
        for (size_t i = hl; i < sizeof data; i++) data[i] = (uint8_t)(i * 7);
        vf_write_file("cut.nii.gz", 1, data, sizeof data);
        char p[256];
        path_in(p, "cut.nii.gz");
        struct stat st;
        if (stat(p, &st) == 0) CHECK(truncate(p, st.st_size / 2 + 20) == 0, "truncate");
        expect_fail("cut.nii.gz", NULL);
    }
    /* A cut header. */
    {
        uint8_t h[548];
        make_header(&s, NII, 0, h);
        vf_write_file("cuthdr.nii", 0, h, 200);
        expect_fail("cuthdr.nii", "not a NIfTI");
    }
    /* The pair without its image. */
    {
        uint8_t h[548];
        size_t hl = make_header(&s, PAIR, 0, h);
        vf_write_file("noimg.hdr", 0, h, hl);
        expect_fail("noimg.hdr", "image file");
    }
    /* Dimensions. */
    hdr_spec d = s;
    d.dim[1] = 16384, d.dim[2] = 16384, d.dim[3] = 16384;
    bad_file("huge", NII, d, 0, "more than");
    d = s, d.dim[1] = (int64_t)1 << 40, d.dim[2] = (int64_t)1 << 40, d.dim[3] = (int64_t)1 << 40;
    bad_file("overflow_n2", NII2, d, 0, "dim[1] = 1099511627776");
    d = s, d.dim[2] = 32767, d.dim[1] = 32767;
    bad_file("wide", NII, d, 0, "dim[1] = 32767");
    d = s, d.dim[3] = 1;
    bad_file("thin", NII, d, 32, "dim[3] = 1");
    d = s, d.dim[2] = -4;
    bad_file("negdim", NII, d, 128, "dim[2] = -4");
    d = s, d.dim[0] = 2;
    bad_file("flat", NII, d, 32, "2-D image");
    d = s, d.dim[0] = 4, d.dim[4] = 3;
    bad_file("time3", NII, d, 384, "4-D image with dim[4] = 3");
    d = s, d.dim[0] = 5, d.dim[5] = 2;
    bad_file("vec5", NII2, d, 256, "5-D image with dim[5] = 2");
    d = s, d.dim[0] = 9;
    bad_file("dim9", NII, d, 128, "9-D");
    /* Spacing. */
    d = s, d.pixdim[2] = 0;
    bad_file("zerosp", NII, d, 128, "pixdim[2] = 0");
    d = s, d.pixdim[3] = NAN;
    bad_file("nansp", NII_GZ, d, 128, "pixdim[3] = nan");
    d = s, d.pixdim[1] = INFINITY;
    bad_file("infsp", NII2, d, 128, "pixdim[1] = inf");
    /* Types. */
    bad_file("complex", NII, small(DT_COMPLEX64, 64), 512, "complex64");
    bad_file("rgb", NII, small(DT_RGB24, 24), 192, "RGB24");
    bad_file("rgba", NII, small(DT_RGBA32, 32), 256, "RGBA32");
    bad_file("binary", NII, small(DT_BINARY, 1), 8, "not supported");
    bad_file("f128", NII2, small(DT_FLOAT128, 128), 1024, "float128");
    bad_file("dt999", NII, small(999, 8), 64, "not supported");
    /* Values. */
    {
        uint8_t b[64 * 8];
        char name[96];
        hdr_spec f = small(DT_FLOAT64, 64);
        for (int i = 0; i < 64; i++) vf_put(b + 8 * i, SIO_F64, i == 9 ? 1e300 : i, 0);
        CHECK(write_nifti("range64", NII, &f, 0, b, 512, name) == 0, "write");
        expect_fail(name, "sample (1, 2, 0) = 1e+300 is outside the f32 range");
        hdr_spec u = small(DT_UINT8, 8);
        u.slope = 1e38;
        memset(b, 200, 64);
        CHECK(write_nifti("range_scaled", NII, &u, 0, b, 64, name) == 0, "write");
        expect_fail(name, "(scaled) is outside the f32 range");
        hdr_spec g = small(DT_FLOAT32, 32);
        for (int i = 0; i < 64; i++) vf_put(b + 4 * i, SIO_F32, i == 5 ? NAN : i, 0);
        CHECK(write_nifti("nan", NII, &g, 0, b, 256, name) == 0, "write");
        expect_fail(name, "sample");
        hdr_spec q = small(DT_INT16, 16);
        q.slope = 1, q.inter = INFINITY;
        CHECK(write_nifti("infinter", NII2, &q, 0, b, 128, name) == 0, "write");
        expect_fail(name, "scaling must be finite");
    }
    /* Not NIfTI. */
    expect_fail("missing.nii", "cannot open");
    const char *text = "hello, world, this is not a volume at all\n";
    vf_write_file("garbage.nii", 0, text, strlen(text));
    expect_fail("garbage.nii", "not a NIfTI");
    uint8_t junk[1024];
    for (size_t i = 0; i < sizeof junk; i++) junk[i] = (uint8_t)(i * 37 + 11);
    vf_write_file("junk.nii", 0, junk, sizeof junk);
    expect_fail("junk.nii", "not a NIfTI");
    vf_write_file("junk.nii.gz", 1, junk, sizeof junk);
    expect_fail("junk.nii.gz", "not a NIfTI");
    vf_write_file("empty.nii", 0, "", 0);
    expect_fail("empty.nii", "not a NIfTI");
    junk[0] = 0x1f, junk[1] = 0x8b; /* a gzip magic, then nonsense */
    vf_write_file("badgz.nii.gz", 0, junk, sizeof junk);
    expect_fail("badgz.nii.gz", NULL);
    char dpath[256];
    path_in(dpath, "adir.nii");
    CHECK(mkdir(dpath, 0700) == 0, "mkdir");
    expect_fail("adir.nii", "not a regular file");
    rmdir(dpath);
    char err[256] = "";
    CHECK(nifti_load("", NULL, err) == NULL && err[0], "empty path");
    err[0] = '\0';
    CHECK(nifti_load(NULL, NULL, err) == NULL && err[0], "NULL path");
}

/* ---- a real file, when the Debian package is there ---- */

static void test_mricron(void) {
    const char *p = "/usr/share/mricron/templates/ch2.nii.gz";
    if (access(p, R_OK) != 0) {
        printf("test_nifti: %s absent (package mricron-data), skipped\n", p);
        return;
    }
    char err[256] = "";
    vol *v = nifti_load(p, NULL, err);
    CHECK(v != NULL, "%s", err);
    if (v)
        CHECK(v->nx == 181 && v->ny == 217 && v->nz == 181 && v->type == VOL_U8 && v->sx == 1 &&
                  v->sy == 1 && v->sz == 1 && v->vmax > v->vmin,
              "ch2: %dx%dx%d %s spacing %g %g %g", v->nx, v->ny, v->nz, vol_type_name(v->type),
              v->sx, v->sy, v->sz);
    vol_free(v);
}

/* ---- threads: nifticlib is called under a lock, loads overlap ---- */

static void test_threads(void) {
    const int n[3] = {67, 45, 23};
    vf_check_threads(nifti_load, "big_i16_gz.nii.gz", n, "trunc_gz.nii.gz", "ends after", 20);
}

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray_nifti_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_good();
    test_pair_names();
    test_bad();
    test_mricron();
    test_threads();
    tmpdir_remove_made();
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
