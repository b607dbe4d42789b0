/* test_nifti.c - nifti_load against NIfTI files this test writes itself (in a mkdtemp directory,
 * removed at the end; no binary fixtures in git): nifti_1_header / nifti_2_header structs filled
 * by hand (byte-swapped for the big-endian cases), samples serialized byte by byte, gzip through
 * zlib. Checks dims, spacing, type and every sample (after scaling) of each good file, that the
 * same volume written as NRRD gives identical samples through nrrd_load, and that each bad file
 * fails cleanly with an error naming it. */
#include "../core/nifti_load.h"
#include "../core/nrrd_load.h"
#include "check.h"

#include <float.h>
#include <nifti/nifti1.h>
#include <nifti/nifti2.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

_Static_assert(sizeof(nifti_1_header) == 348, "nifti_1_header is 348 bytes");
_Static_assert(sizeof(nifti_2_header) == 540, "nifti_2_header is 540 bytes");

/* ---- the temp directory and the files in it ---- */

#include "tmpdir.h"

/* Whole file, plain or (gz) gzip. */
static int write_file(const char *name, int gz, const void *data, size_t len) {
    char p[256];
    path_in(p, name);
    track(name);
    if (gz) {
        gzFile g = gzopen(p, "wb");
        if (!g) return -1;
        int w = len ? gzwrite(g, data, (unsigned)len) : 0;
        return (gzclose(g) == Z_OK && (size_t)w == len) ? 0 : -1;
    }
    return write_bytes(name, "wb", data, len);
}

/* ---- sample types ---- */

typedef enum { T_U8, T_I8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_F32, T_F64 } ttype;
static const int tdt[] = {DT_UINT8,  DT_INT8,  DT_INT16,  DT_UINT16,  DT_INT32,
                          DT_UINT32, DT_INT64, DT_UINT64, DT_FLOAT32, DT_FLOAT64};
static const char *const tnrrd[] = {"uint8",  "int8",  "int16",  "uint16", "int32",
                                    "uint32", "int64", "uint64", "float",  "double"};
static const size_t tsize[] = {1, 1, 2, 2, 4, 4, 8, 8, 4, 8};

/* A spread of values per type, exactly representable in it: extremes, negatives, fractions,
 * integers beyond f32's precision for the wide types. */
static double sample_value(ttype t, size_t i) {
    uint64_t h = (uint64_t)i * 2654435761u + 12345;
    switch (t) {
    case T_U8: return (double)(h % 256);
    case T_I8: return (double)(int)(h % 256) - 128;
    case T_I16: return (double)(int)(h % 65536) - 32768;
    case T_U16: return (double)(h % 65536);
    case T_I32: return (double)(int64_t)(h % 4294967296u) - 2147483648.0;
    case T_U32: return (double)(h % 4294967296u);
    case T_I64: return ((double)(h % 2000001) - 1000000) * 1e9;
    case T_U64: return (double)(h % 1000003) * 1e10;
    case T_F32: return (double)(float)(((double)(h % 20001) - 10000) * 0.0371);
    default: return ((double)(h % 20001) - 10000) * 1e-3 + 1e-9 * (double)(h % 7);
    }
}

/* Little-endian (or big) bytes of v as type t. */
static void put_sample(uint8_t *dst, ttype t, double v, int big) {
    uint64_t u = 0;
    if (t == T_F32) {
        float f = (float)v;
        uint32_t w;
        memcpy(&w, &f, 4);
        u = w;
    } else if (t == T_F64) {
        memcpy(&u, &v, 8);
    } else if (t == T_U64 || t == T_U32 || t == T_U16 || t == T_U8) {
        u = (uint64_t)v;
    } else {
        u = (uint64_t)(int64_t)v;
    }
    size_t n = tsize[t];
    for (size_t k = 0; k < n; k++) dst[big ? n - 1 - k : k] = (uint8_t)(u >> (8 * k));
}

/* The raw value as the file holds it, as a double the loader computes with. */
static double held_value(ttype t, double v) {
    switch (t) {
    case T_I64: return (double)(int64_t)v;
    case T_U64: return (double)(uint64_t)v;
    default: return v;
    }
}

/* ---- NIfTI headers by hand ---- */

enum { NII, NII_GZ, PAIR, PAIR_GZ, NII2, NII2_GZ, PAIR2 };

static void swap_n(void *p, size_t size, size_t count) {
    uint8_t *b = p;
    for (size_t i = 0; i < count; i++, b += size)
        for (size_t a = 0, z = size - 1; a < z; a++, z--) {
            uint8_t t = b[a];
            b[a] = b[z], b[z] = t;
        }
}

typedef struct {
    int64_t dim[8];
    double pixdim[8];
    int dt, bitpix;
    double slope, inter;
} hdr_spec;

/* The header bytes (348 or 540, plus the 4-byte extender for single files) into out;
 * returns their count. */
static size_t make_header(const hdr_spec *s, int layout, int big, uint8_t out[548]) {
    int v2 = layout == NII2 || layout == NII2_GZ || layout == PAIR2;
    int single = layout == NII || layout == NII_GZ || layout == NII2 || layout == NII2_GZ;
    memset(out, 0, 548);
    if (!v2) {
        nifti_1_header h;
        memset(&h, 0, sizeof h);
        h.sizeof_hdr = 348;
        for (int i = 0; i < 8; i++) h.dim[i] = (short)s->dim[i], h.pixdim[i] = (float)s->pixdim[i];
        h.datatype = (short)s->dt, h.bitpix = (short)s->bitpix;
        h.vox_offset = single ? 352 : 0;
        h.scl_slope = (float)s->slope, h.scl_inter = (float)s->inter;
        h.xyzt_units = NIFTI_UNITS_MM;
        h.qform_code = 1, h.quatern_b = 0.5f;/* present, and ignored */
        memcpy(h.magic, single ? "n+1" : "ni1", 4);
        if (big) {
            swap_n(&h.sizeof_hdr, 4, 1), swap_n(h.dim, 2, 8), swap_n(h.pixdim, 4, 8);
            swap_n(&h.datatype, 2, 1), swap_n(&h.bitpix, 2, 1), swap_n(&h.vox_offset, 4, 1);
            swap_n(&h.scl_slope, 4, 1), swap_n(&h.scl_inter, 4, 1);
            swap_n(&h.qform_code, 2, 1), swap_n(&h.quatern_b, 4, 1);
        }
        memcpy(out, &h, 348);
        return single ? 352 : 348;
    }
    nifti_2_header h;
    memset(&h, 0, sizeof h);
    h.sizeof_hdr = 540;
    for (int i = 0; i < 8; i++) h.dim[i] = s->dim[i], h.pixdim[i] = s->pixdim[i];
    h.datatype = (int16_t)s->dt, h.bitpix = (int16_t)s->bitpix;
    h.vox_offset = single ? 544 : 0;
    h.scl_slope = s->slope, h.scl_inter = s->inter;
    h.xyzt_units = NIFTI_UNITS_MM;
    h.sform_code = 1, h.srow_x[0] = 3; /* present, and ignored */
    memcpy(h.magic, single ? "n+2\0\r\n\032\n" : "ni2\0\r\n\032\n", 8);
    if (big) {
        swap_n(&h.sizeof_hdr, 4, 1), swap_n(h.dim, 8, 8), swap_n(h.pixdim, 8, 8);
        swap_n(&h.datatype, 2, 1), swap_n(&h.bitpix, 2, 1), swap_n(&h.vox_offset, 8, 1);
        swap_n(&h.scl_slope, 8, 1), swap_n(&h.scl_inter, 8, 1);
        swap_n(&h.sform_code, 4, 1), swap_n(h.srow_x, 8, 1);
    }
    memcpy(out, &h, 540);
    return single ? 544 : 540;
}

/* Writes header + data as the layout says: base "x" gives x.nii, x.nii.gz or x.hdr + x.img
 * (+ .gz). Returns 0 and the name to load in load_name. */
static int write_nifti(const char *base, int layout, const hdr_spec *s, int big,
                       const uint8_t *data, size_t len, char load_name[96]) {
    uint8_t h[548];
    size_t hl = make_header(s, layout, big, h);
    int single = layout == NII || layout == NII_GZ || layout == NII2 || layout == NII2_GZ;
    int gz = layout == NII_GZ || layout == NII2_GZ || layout == PAIR_GZ;
    if (single) {
        snprintf(load_name, 96, "%.60s.nii%s", base, gz ? ".gz" : "");
        uint8_t *all = malloc(hl + len);
        if (!all) return -1;
        memcpy(all, h, hl);
        if (len) memcpy(all + hl, data, len);
        int rc = write_file(load_name, gz, all, hl + len);
        free(all);
        return rc;
    }
    char img[96];
    snprintf(load_name, 96, "%.60s.hdr%s", base, gz ? ".gz" : "");
    snprintf(img, sizeof img, "%.60s.img%s", base, gz ? ".gz" : "");
    if (write_file(load_name, gz, h, hl) != 0) return -1;
    return write_file(img, gz, data, len);
}

/* ---- good files ---- */

typedef struct {
    const char *base;
    ttype t;
    int layout, big;
    int n[4];          /* nx ny nz, and nt (0: a 3-D header) */
    double pixdim[3];  /* as stored; the spacing is the magnitude */
    double slope, inter;
    vol_type want;     /* the type the volume should have */
} good_case;

/* clang-format off */
static const good_case goods[] = {
    {"u8", T_U8, NII, 0, {5, 4, 3, 0}, {0.5, 1, 2}, 0, 0, VOL_U8},
    {"u8_gz", T_U8, NII_GZ, 0, {5, 4, 3, 0}, {1, 2, 3}, 0, 0, VOL_U8},
    {"u8_pair", T_U8, PAIR, 0, {5, 4, 3, 0}, {0.7, 0.7, 1.25}, 0, 0, VOL_U8},
    {"u8_id", T_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, 0, VOL_U8},        /* identity */
    {"u8_nan", T_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, NAN, 5, VOL_U8},     /* NaN: none */
    {"u8_scaled", T_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 0.5, 10, VOL_F32},
    {"u8_shift", T_U8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, -1000, VOL_F32}, /* not u8 */
    {"i8", T_I8, NII, 0, {5, 4, 3, 0}, {1, -1.5, 2}, 0, 0, VOL_I16},
    {"i8_pair_gz", T_I8, PAIR_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_I16},
    {"i8_scaled", T_I8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 2, 1, VOL_I16},   /* fits i16 */
    {"i16", T_I16, NII, 0, {5, 4, 3, 0}, {0.25, 0.5, 4}, 0, 0, VOL_I16},
    {"i16_be", T_I16, NII, 1, {5, 4, 3, 0}, {-0.25, 0.5, 4}, 0, 0, VOL_I16},
    {"i16_be_gz", T_I16, NII_GZ, 1, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_I16},
    {"u16_shift", T_U16, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, -32768, VOL_F32}, /* not u16 */
    {"i8_ct", T_I8, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1, -1024, VOL_I16},   /* CT-like */
    {"i16_scaled", T_I16, NII_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0.125, -3.5, VOL_F32},
    {"u16", T_U16, PAIR, 1, {5, 4, 3, 0}, {2, 3, 4}, 0, 0, VOL_U16},
    {"u16_scaled", T_U16, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 1.5, 0, VOL_F32},
    {"i32", T_I32, NII, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"i32_be_scaled", T_I32, NII, 1, {5, 4, 3, 0}, {1, 1, 1}, 1e-3, 7, VOL_F32},
    {"u32", T_U32, NII_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"i64", T_I64, NII2, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"u64", T_U64, NII2, 1, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"f32", T_F32, NII, 0, {5, 4, 3, 0}, {0.9, 0.9, 3.3}, 0, 0, VOL_F32},
    {"f32_scaled_pair", T_F32, PAIR, 0, {5, 4, 3, 0}, {1, 1, 1}, -2, 0.25, VOL_F32},
    {"f64", T_F64, NII, 0, {5, 4, 3, 0}, {0.1, 0.2, 0.3}, 0, 0, VOL_F32},
    {"f64_be_gz", T_F64, NII_GZ, 1, {5, 4, 3, 0}, {1, 1, 1}, 3, -1, VOL_F32},
    /* NIfTI-2 */
    {"n2_u8", T_U8, NII2, 0, {5, 4, 3, 0}, {0.5, 1, 2}, 0, 0, VOL_U8},
    {"n2_i16_be", T_I16, NII2, 1, {5, 4, 3, 0}, {0.5, 0.75, 1}, 2, -100, VOL_F32},
    {"n2_f32_gz", T_F32, NII2_GZ, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    {"n2_f64_pair", T_F64, PAIR2, 0, {5, 4, 3, 0}, {1, 1, 1}, 0, 0, VOL_F32},
    /* 4-D with one time point; larger and odd-sized. */
    {"t1", T_U16, NII, 0, {5, 4, 3, 1}, {1, 2, 3}, 0, 0, VOL_U16},
    {"big_i16_gz", T_I16, NII_GZ, 1, {67, 45, 23, 0}, {0.7, 0.7, 1.25}, 1, -1024, VOL_F32},
    {"big_u8_pair", T_U8, PAIR_GZ, 0, {33, 65, 17, 0}, {1, 1, 1}, 0, 0, VOL_U8},
};
/* clang-format on */

static hdr_spec spec_of(const good_case *c) {
    hdr_spec s;
    memset(&s, 0, sizeof s);
    s.dim[0] = c->n[3] ? 4 : 3;
    for (int i = 0; i < 3; i++) s.dim[i + 1] = c->n[i], s.pixdim[i + 1] = c->pixdim[i];
    for (int i = 4; i < 8; i++) s.dim[i] = 1, s.pixdim[i] = 1;
    s.pixdim[0] = -1; /* qfac, ignored */
    s.dt = tdt[c->t], s.bitpix = (int)tsize[c->t] * 8;
    s.slope = c->slope, s.inter = c->inter;
    return s;
}

/* What nifti_load should make of a stored value: slope*raw+inter in double, then the volume
 * type. The header stores NIfTI-1 scaling as float. */
static double want_value(const good_case *c, double raw) {
    int v2 = c->layout == NII2 || c->layout == NII2_GZ || c->layout == PAIR2;
    double slope = v2 ? c->slope : (double)(float)c->slope;
    double inter = v2 ? c->inter : (double)(float)c->inter;
    double x = held_value(c->t, raw);
    if (slope != 0 && !isnan(slope)) x = x * slope + inter;
    return c->want == VOL_F32 ? (double)(float)x : x;
}

/* |pixdim| as the header holds it: NIfTI-1 stores floats. */
static double stored_spacing(const good_case *c, int a) {
    int v2 = c->layout == NII2 || c->layout == NII2_GZ || c->layout == PAIR2;
    return fabs(v2 ? c->pixdim[a] : (double)(float)c->pixdim[a]);
}

/* A NRRD file of the expected volume: the raw type and values when unscaled (so nrrd_load does
 * the same conversion), the volume type and scaled values otherwise. */
static int write_nrrd(const char *name, const good_case *c, const double *raw, size_t n) {
    int scaled = c->slope != 0 && !isnan(c->slope) && !(c->slope == 1 && c->inter == 0);
    ttype t = c->t;
    if (scaled) t = c->want == VOL_U8 ? T_U8 : c->want == VOL_U16 ? T_U16
                    : c->want == VOL_I16 ? T_I16 : T_F32;
    char h[512];
    int hl = snprintf(h, sizeof h,
                      "NRRD0004\ntype: %s\ndimension: 3\nsizes: %d %d %d\n"
                      "spacings: %.17g %.17g %.17g\nencoding: raw\nendian: little\n\n",
                      tnrrd[t], c->n[0], c->n[1], c->n[2], stored_spacing(c, 0),
                      stored_spacing(c, 1), stored_spacing(c, 2));
    uint8_t *all = malloc((size_t)hl + n * tsize[t]);
    if (!all) return -1;
    memcpy(all, h, (size_t)hl);
    for (size_t i = 0; i < n; i++)
        put_sample(all + hl + i * tsize[t], t, scaled ? want_value(c, raw[i]) : raw[i], 0);
    int rc = write_file(name, 0, all, (size_t)hl + n * tsize[t]);
    free(all);
    return rc;
}

static void check_good(const good_case *c) {
    size_t n = (size_t)c->n[0] * c->n[1] * c->n[2], sz = tsize[c->t];
    double *raw = malloc(n * sizeof *raw);
    uint8_t *bytes = malloc(n * sz);
    char name[96], p[256], err[256] = "";
    hdr_spec s = spec_of(c);
    int ok = raw && bytes;
    for (size_t i = 0; ok && i < n; i++) {
        raw[i] = sample_value(c->t, i);
        put_sample(bytes + i * sz, c->t, raw[i], c->big);
    }
    ok = ok && write_nifti(c->base, c->layout, &s, c->big, bytes, n * sz, name) == 0;
    CHECK(ok, "%s: could not write the test file", c->base);
    if (!ok) goto out;
    path_in(p, name);
    vol *v = nifti_load(p, err);
    CHECK(v != NULL, "%s: %s", name, err);
    if (!v) goto out;
    CHECK(v->nx == c->n[0] && v->ny == c->n[1] && v->nz == c->n[2],
          "%s: dims %dx%dx%d, want %dx%dx%d", name, v->nx, v->ny, v->nz, c->n[0], c->n[1],
          c->n[2]);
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
        vol *w = nrrd_load(np, nerr);
        CHECK(w != NULL, "%s: %s", nname, nerr);
        if (w) {
            int same = w->type == v->type && w->nx == v->nx && w->ny == v->ny &&
                       w->nz == v->nz && w->bytes == v->bytes &&
                       memcmp(w->data, v->data, v->bytes) == 0;
            CHECK(same, "%s: NRRD and NIfTI volumes differ (types %s, %s)", c->base,
                  vol_type_name(w->type), vol_type_name(v->type));
            CHECK(w->sx == v->sx && w->sy == v->sy && w->sz == v->sz,
                  "%s: NRRD spacing differs", c->base);
            CHECK(w->vmin == v->vmin && w->vmax == v->vmax, "%s: ranges differ", c->base);
        }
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
    vol *v = nifti_load(p, err);
    CHECK(v && v->nx == 5 && v->type == VOL_U8, "u8_pair.img: %s", err);
    vol_free(v);
    /* nifticlib would find x.nii.gz for a missing x.nii; we load only the named file. */
    path_in(p, "u8_gz.nii");
    err[0] = '\0';
    v = nifti_load(p, err);
    CHECK(v == NULL && strstr(err, "u8_gz.nii") && strstr(err, "cannot open"),
          "u8_gz.nii (missing): \"%s\"", err);
    vol_free(v);
}

/* ---- bad files ---- */

static void expect_fail(const char *name, const char *want_in_err) {
    char p[256], err[256];
    memset(err, 0, sizeof err);
    path_in(p, name);
    vol *v = nifti_load(p, err);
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
    s.dt = dt, s.bitpix = bitpix;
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
        write_file("cut.nii.gz", 1, data, sizeof data);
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
        write_file("cuthdr.nii", 0, h, 200);
        expect_fail("cuthdr.nii", "not a NIfTI");
    }
    /* The pair without its image. */
    {
        uint8_t h[548];
        size_t hl = make_header(&s, PAIR, 0, h);
        write_file("noimg.hdr", 0, h, hl);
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
        for (int i = 0; i < 64; i++) put_sample(b + 8 * i, T_F64, i == 9 ? 1e300 : i, 0);
        CHECK(write_nifti("range64", NII, &f, 0, b, 512, name) == 0, "write");
        expect_fail(name, "sample (1, 2, 0) = 1e+300 is outside the f32 range");
        hdr_spec u = small(DT_UINT8, 8);
        u.slope = 1e38;
        memset(b, 200, 64);
        CHECK(write_nifti("range_scaled", NII, &u, 0, b, 64, name) == 0, "write");
        expect_fail(name, "(scaled) is outside the f32 range");
        hdr_spec g = small(DT_FLOAT32, 32);
        for (int i = 0; i < 64; i++) put_sample(b + 4 * i, T_F32, i == 5 ? NAN : i, 0);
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
    write_file("garbage.nii", 0, text, strlen(text));
    expect_fail("garbage.nii", "not a NIfTI");
    uint8_t junk[1024];
    for (size_t i = 0; i < sizeof junk; i++) junk[i] = (uint8_t)(i * 37 + 11);
    write_file("junk.nii", 0, junk, sizeof junk);
    expect_fail("junk.nii", "not a NIfTI");
    write_file("junk.nii.gz", 1, junk, sizeof junk);
    expect_fail("junk.nii.gz", "not a NIfTI");
    write_file("empty.nii", 0, "", 0);
    expect_fail("empty.nii", "not a NIfTI");
    junk[0] = 0x1f, junk[1] = 0x8b; /* a gzip magic, then nonsense */
    write_file("badgz.nii.gz", 0, junk, sizeof junk);
    expect_fail("badgz.nii.gz", NULL);
    char dpath[256];
    path_in(dpath, "adir.nii");
    CHECK(mkdir(dpath, 0700) == 0, "mkdir");
    expect_fail("adir.nii", "not a regular file");
    rmdir(dpath);
    char err[256] = "";
    CHECK(nifti_load("", err) == NULL && err[0], "empty path");
    err[0] = '\0';
    CHECK(nifti_load(NULL, err) == NULL && err[0], "NULL path");
}

/* ---- a real file, when the Debian package is there ---- */

static void test_mricron(void) {
    const char *p = "/usr/share/mricron/templates/ch2.nii.gz";
    if (access(p, R_OK) != 0) {
        printf("test_nifti: %s absent (package mricron-data), skipped\n", p);
        return;
    }
    char err[256] = "";
    vol *v = nifti_load(p, err);
    CHECK(v != NULL, "%s", err);
    if (v)
        CHECK(v->nx == 181 && v->ny == 217 && v->nz == 181 && v->type == VOL_U8 && v->sx == 1 &&
                  v->sy == 1 && v->sz == 1 && v->vmax > v->vmin,
              "ch2: %dx%dx%d %s spacing %g %g %g", v->nx, v->ny, v->nz, vol_type_name(v->type),
              v->sx, v->sy, v->sz);
    vol_free(v);
}

/* ---- threads: nifticlib is called under a lock, loads overlap ---- */

typedef struct {
    int ok, bad;
} thread_result;

static void *load_many(void *arg) {
    thread_result *r = arg;
    char good[256], bad[256], err[256];
    path_in(good, "big_i16_gz.nii.gz");
    path_in(bad, "trunc_gz.nii.gz");
    for (int i = 0; i < 20; i++) {
        vol *v = nifti_load(good, err);
        if (v && v->nx == 67 && v->ny == 45 && v->nz == 23) r->ok++;
        vol_free(v);
        err[0] = '\0';
        v = nifti_load(bad, err);
        if (!v && strstr(err, "trunc_gz.nii.gz") && strstr(err, "ends after")) r->bad++;
        vol_free(v);
    }
    return NULL;
}

static void test_threads(void) {
    pthread_t th[4];
    thread_result res[4];
    memset(res, 0, sizeof res);
    int started = 0;
    for (int i = 0; i < 4; i++)
        if (pthread_create(&th[i], NULL, load_many, &res[i]) == 0) started++;
    CHECK(started == 4, "started %d threads", started);
    for (int i = 0; i < started; i++) pthread_join(th[i], NULL);
    for (int i = 0; i < started; i++)
        CHECK(res[i].ok == 20 && res[i].bad == 20, "thread %d: %d good, %d failed right", i,
              res[i].ok, res[i].bad);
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
    for (int i = 0; i < nmade; i++) {
        char p[256];
        path_in(p, made[i]);
        unlink(p);
    }
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
