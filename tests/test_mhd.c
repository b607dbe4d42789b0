/* test_mhd.c - mhd_load against MetaImage files this test writes itself (in a mkdtemp directory,
 * removed at the end; no binary fixtures in git): good files through volfile.h's writer
 * (samples serialized byte by byte in the byte order the header states, compressed data through
 * zlib's compress2 or a gzip stream, which MetaIO also reads), broken ones by hand. Checks dims,
 * spacing, type and every sample of each good file; that the same volume written as NRRD loads
 * through nrrd_load to identical samples; that each bad file fails cleanly with an error naming
 * it; and that loads in parallel threads do not disturb each other. */
#include "../core/mhd_load.h"
#include "../core/nrrd_load.h"
#include "check.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "tmpdir.h"
#include "volfile.h"

static void write_text(const char *name, const char *mode, const char *text) {
    CHECK(write_bytes(name, mode, text, strlen(text)) == 0, "write %s", name);
}

/* n samples of type t in the given byte order; vals gets the originals. Caller frees both. */
static uint8_t *make_samples(sio_type t, size_t n, int big, double **vals) {
    return vf_make_samples(t, n, big, 0, 1, vals);
}

/* ---- good files ---- */

enum { SEPARATE, LOCAL };
enum { RAW, ZLIB_SIZED, ZLIB_UNSIZED, GZIP_SIZED };

typedef struct {
    const char *name; /* header file; a separate data file is name + ".raw" or ".zraw" */
    sio_type t;
    int big, comp, layout;
    int n[3];
    int skip;          /* HeaderSize: 0 none, > 0 that many junk bytes first, -1: junk, data last */
    int ndims4;        /* write NDims = 4 with a last size of 1 */
    const char *extra; /* spacing and other lines, before ElementType */
    double s[3];       /* expected spacing */
    const char *msb_key;
} good_case;

/* clang-format off */
static const good_case goods[] = {
    {"uchar.mhd", SIO_U8, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0, "ElementSpacing = 0.5 1 2\n",
     {0.5, 1, 2}, NULL},
    {"uchar.mha", SIO_U8, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"char.mha", SIO_I8, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "ElementSize = 2 3 4\n", {2, 3, 4}, NULL},
    {"ushort_le.mhd", SIO_U16, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0,
     "ElementSpacing = 1.5 1.5 4\nElementSize = 9 9 9\n", {1.5, 1.5, 4}, NULL},
    {"ushort_be.mhd", SIO_U16, 1, RAW, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"short_be.mha", SIO_I16, 1, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "ElementByteOrderMSB"},
    {"short_z.mha", SIO_I16, 0, ZLIB_SIZED, LOCAL, {5, 4, 3}, 0, 0,
     "ElementSpacing = 0.25 0.25 0.25\n", {0.25, 0.25, 0.25}, NULL},
    {"short_z.mhd", SIO_I16, 1, ZLIB_SIZED, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"uint.mhd", SIO_U32, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"uint_be_z.mha", SIO_U32, 1, ZLIB_UNSIZED, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"int.mha", SIO_I32, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"int_be.mhd", SIO_I32, 1, RAW, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "ElementByteOrderMSB"},
    {"float.mhd", SIO_F32, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0, "ElementSpacing = 0.1 0.2 0.3\n",
     {0.1, 0.2, 0.3}, NULL},
    {"float_be_z.mhd", SIO_F32, 1, ZLIB_UNSIZED, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"double.mha", SIO_F64, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"double_be_gz.mha", SIO_F64, 1, GZIP_SIZED, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    /* HeaderSize: skip N bytes of a separate file; -1: the data is the file's last bytes. */
    {"skip.mhd", SIO_U16, 1, RAW, SEPARATE, {5, 4, 3}, 37, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"skipend.mhd", SIO_F32, 0, RAW, SEPARATE, {5, 4, 3}, -1, 0, "", {1, 1, 1}, NULL},
    {"skip_z.mhd", SIO_I16, 0, ZLIB_SIZED, SEPARATE, {5, 4, 3}, 11, 0, "", {1, 1, 1}, NULL},
    {"skipend_z.mha", SIO_I16, 0, ZLIB_SIZED, LOCAL, {5, 4, 3}, -1, 0, "", {1, 1, 1}, NULL},
    {"skip_local.mha", SIO_U8, 0, RAW, LOCAL, {5, 4, 3}, 600, 0, "", {1, 1, 1}, NULL},
    /* NDims 4 with one time step; placement keys (a synonym repeating a value is fine); keys
     * in any case. */
    {"t1.mha", SIO_U16, 0, RAW, LOCAL, {5, 4, 3}, 0, 1,
     "ElementSpacing = 0.5 1 2 7\nOffset = 10 -20 30 0\n"
     "TransformMatrix = 0 1 0 0 1 0 0 0 0 0 1 0 0 0 0 1\nCenterOfRotation = 0 0 0 0\n"
     "AnatomicalOrientation = RAI?\nPosition = 10 -20 30 0\n", {0.5, 1, 2}, NULL},
    {"lower.mhd", SIO_I16, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0,
     "elementspacing = 3 2 1\nCOMMENT = any text = with equals\nName = x\n", {3, 2, 1}, NULL},
    /* Larger and odd-sized: inflate and byte swaps run over more than one buffer's worth. */
    {"big_z.mha", SIO_I16, 1, ZLIB_SIZED, LOCAL, {67, 45, 23}, 0, 0,
     "ElementSpacing = 0.7 0.7 1.25\n", {0.7, 0.7, 1.25}, "BinaryDataByteOrderMSB"},
    {"big_float_z.mhd", SIO_F32, 0, ZLIB_UNSIZED, SEPARATE, {131, 97, 29}, 0, 0, "", {1, 1, 1},
     NULL},
};
/* clang-format on */

/* The case's samples (in its byte order) for volfile.h; *bytes to free. vals (if not NULL)
 * gets the originals. */
static vf_samples samples_of(const good_case *c, uint8_t **bytes, double **vals) {
    *bytes = make_samples(c->t, (size_t)c->n[0] * c->n[1] * c->n[2], c->big, vals);
    vf_samples s = {c->t, {c->n[0], c->n[1], c->n[2]}, {c->s[0], c->s[1], c->s[2]}, c->big, *bytes};
    return s;
}

/* Writes the case's file(s). Returns the original values, caller frees. */
static double *write_good(const good_case *c) {
    double *vals;
    uint8_t *bytes;
    vf_samples s = samples_of(c, &bytes, &vals);
    if (!bytes) return NULL;
    vf_mhd_opts o = {.big_endian = c->big,
                     .detached = c->layout == SEPARATE,
                     .compress = c->comp == RAW          ? VF_RAW
                                 : c->comp == GZIP_SIZED ? VF_GZIP
                                                         : VF_ZLIB,
                     .unsized = c->comp == ZLIB_UNSIZED,
                     .header_size = c->skip,
                     .ndims4 = c->ndims4,
                     .msb_key = c->msb_key,
                     .fields = c->extra};
    int rc = vf_mhd(c->name, &s, &o);
    free(bytes);
    if (rc != 0) {
        free(vals);
        return NULL;
    }
    return vals;
}

/* The same samples as an attached raw NRRD, in the same byte order. */
static int write_nrrd_twin(const good_case *c, const char *name) {
    uint8_t *bytes;
    vf_samples s = samples_of(c, &bytes, NULL);
    if (!bytes) return -1;
    vf_nrrd_opts o = {.big_endian = c->big};
    int rc = vf_nrrd(name, &s, &o);
    free(bytes);
    return rc;
}

static void test_good(void) {
    for (size_t ci = 0; ci < sizeof goods / sizeof goods[0]; ci++) {
        const good_case *c = &goods[ci];
        double *vals = write_good(c);
        CHECK(vals != NULL, "%s: could not write the test file", c->name);
        if (!vals) continue;
        char p[256], err[256] = "";
        path_in(p, c->name);
        vol *v = mhd_load(p, NULL, err);
        CHECK(v != NULL, "%s: %s", c->name, err);
        if (v) vf_check_volume(c->name, v, c->n, c->s, 0, c->t, vals);
        free(vals);

        char twin[128], tp[256], terr[256] = "";
        snprintf(twin, sizeof twin, "%s.nrrd", c->name);
        CHECK(write_nrrd_twin(c, twin) == 0, "%s: could not write", twin);
        path_in(tp, twin);
        vol *t = nrrd_load(tp, NULL, terr);
        CHECK(t != NULL, "%s: %s", twin, terr);
        if (v && t) vf_check_same(twin, t, v);
        vol_free(t);
        vol_free(v);
    }
}

/* Layout details a good file may have: CRLF lines, a data file in a subdirectory, trailing
 * bytes after the data (ignored, documented), unknown keys after ElementDataFile. */
static void test_layouts(void) {
    const int n[3] = {5, 4, 3};
    const double one[3] = {1, 1, 1};
    double *vals;
    uint8_t *b = make_samples(SIO_I16, 60, 0, &vals);
    CHECK(b != NULL, "samples");
    if (!b) return;
    char p[256], err[256];

    write_text("crlf.mha", "wb",
               "ObjectType = Image\r\nNDims = 3\r\nDimSize = 5 4 3\r\nElementType = MET_SHORT\r\n"
               "ElementDataFile = LOCAL\r\n");
    write_bytes("crlf.mha", "ab", b, 120);
    path_in(p, "crlf.mha");
    vol *v = mhd_load(p, NULL, err);
    CHECK(v != NULL, "crlf.mha: %s", err);
    if (v) vf_check_volume("crlf.mha", v, n, one, 0, SIO_I16, vals);
    vol_free(v);

    char sub[256];
    path_in(sub, "sub");
    CHECK(mkdir(sub, 0700) == 0, "mkdir sub");
    write_text(
        "sub.mhd", "wb",
        "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\nElementDataFile = sub/./d.raw\n"
        "this line is after the header and ignored\n");
    write_bytes("sub/d.raw", "wb", b, 120);
    write_bytes("sub/d.raw", "ab", "trailing junk", 13);
    track("sub"); /* after sub/d.raw: removed after it */
    path_in(p, "sub.mhd");
    v = mhd_load(p, NULL, err);
    CHECK(v != NULL, "sub.mhd: %s", err);
    if (v) vf_check_volume("sub.mhd", v, n, one, 0, SIO_I16, vals);
    vol_free(v);
    free(b);
    free(vals);
}

/* ---- bad files ---- */

static void expect_fail(const char *name, const char *want_in_err) {
    char p[256], err[256];
    memset(err, 0, sizeof err);
    path_in(p, name);
    vol *v = mhd_load(p, NULL, err);
    if (getenv("TEST_MHD_VERBOSE")) printf("%s\n", err); /* to read the messages */
    CHECK(v == NULL, "%s: loaded, should have failed", name);
    vol_free(v);
    CHECK(err[0] != '\0', "%s: empty error", name);
    CHECK(strncmp(err, p, strlen(p)) == 0 && strncmp(err + strlen(p), ": ", 2) == 0,
          "%s: error does not start with the file: \"%s\"", name, err);
    if (want_in_err)
        CHECK(strstr(err, want_in_err) != NULL, "%s: error \"%s\" lacks \"%s\"", name, err,
              want_in_err);
}

/* A LOCAL file: the usual header for a 5x4x3 volume with `keys` before ElementType, then
 * `len` data bytes. */
static void write_local(const char *name, const char *keys, const char *type, const void *data,
                        size_t len) {
    char h[1024];
    snprintf(h, sizeof h,
             "ObjectType = Image\nNDims = 3\nDimSize = 5 4 3\n%sElementType = %s\n"
             "ElementDataFile = LOCAL\n",
             keys, type);
    write_text(name, "wb", h);
    if (len) CHECK(write_bytes(name, "ab", data, len) == 0, "write %s", name);
}

/* A header whose text is given whole (no data). */
static void expect_header_fail(const char *name, const char *text, const char *want) {
    write_text(name, "wb", text);
    expect_fail(name, want);
}

static void test_bad(void) {
    double *vals;
    uint8_t *b = make_samples(SIO_I16, 60, 0, &vals);
    CHECK(b != NULL, "samples");
    if (!b) return;
    free(vals);
    const char *H = "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n";
    char h[1024];

    /* Truncated data: separate, LOCAL, and a header that lies about the dims. */
    snprintf(h, sizeof h, "%sElementDataFile = short.raw\n", H);
    write_text("short.mhd", "wb", h);
    write_bytes("short.raw", "wb", b, 119);
    expect_fail("short.mhd", "truncated");
    write_local("short.mha", "", "MET_SHORT", b, 100);
    expect_fail("short.mha", "truncated");
    expect_header_fail("lies.mhd",
                       "NDims = 3\nDimSize = 5 4 4\nElementType = MET_SHORT\n"
                       "ElementDataFile = short.raw\n",
                       "truncated");
    write_local("headeronly.mha", "", "MET_SHORT", NULL, 0);
    expect_fail("headeronly.mha", "truncated");
    snprintf(h, sizeof h, "%sHeaderSize = 500\nElementDataFile = short.raw\n", H);
    expect_header_fail("skippast.mhd", h, "truncated");
    snprintf(h, sizeof h, "%sHeaderSize = -1\nElementDataFile = short.raw\n", H);
    expect_header_fail("skipend_short.mhd", h, "truncated");
    write_local("skip_inside.mha", "HeaderSize = 10\n", "MET_SHORT", b, 120);
    expect_fail("skip_inside.mha", "inside the header");

    /* Sizes. */
    expect_header_fail("dim_overflow.mhd",
                       "NDims = 3\nDimSize = 99999999999999999999 4 4\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "DimSize");
    expect_header_fail("dim_huge.mhd",
                       "NDims = 3\nDimSize = 16384 16384 16384\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "more than");
    expect_header_fail("dim_big.mhd",
                       "NDims = 3\nDimSize = 16385 2 2\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "2..16384");
    expect_header_fail("dim_neg.mhd",
                       "NDims = 3\nDimSize = 5 -4 3\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "DimSize");
    expect_header_fail("dim_one.mhd",
                       "NDims = 3\nDimSize = 5 1 3\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "2..16384");
    expect_header_fail("dim_count.mhd",
                       "NDims = 3\nDimSize = 5 4\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "DimSize");
    expect_header_fail("dim_extra.mhd",
                       "NDims = 3\nDimSize = 5 4 3 2\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "DimSize");
    expect_header_fail("dim_text.mhd",
                       "NDims = 3\nDimSize = 5 4x 3\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "DimSize");
    expect_header_fail("ndims2.mhd",
                       "NDims = 2\nDimSize = 5 4\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "NDims = 2");
    expect_header_fail("ndims5.mhd",
                       "NDims = 5\nDimSize = 5 4 3 1 1\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "NDims = 5");
    expect_header_fail("ndims4.mhd",
                       "NDims = 4\nDimSize = 5 4 3 2\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "time steps");
    expect_header_fail("ndims_x.mhd",
                       "NDims = three\nDimSize = 5 4 3\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "NDims");

    /* Compressed data. */
    size_t zl;
    uint8_t *more = calloc(1, 121);
    uint8_t *z = more ? vf_deflate(more, 121, 0, &zl) : NULL; /* one byte too many */
    CHECK(z != NULL, "deflate");
    if (z) {
        snprintf(h, sizeof h, "CompressedData = True\nCompressedDataSize = %zu\n", zl);
        write_local("z_past.mha", h, "MET_SHORT", z, zl);
        expect_fail("z_past.mha", "expands past");
        write_local("z_past_unsized.mha", "CompressedData = True\n", "MET_SHORT", z, zl);
        expect_fail("z_past_unsized.mha", "expands past");
        free(z);
    }
    free(more);
    /* A bomb: 64 MiB of zeros in ~64 KiB, for a 2x2x2 header. */
    size_t bomb_n = (size_t)64 << 20;
    uint8_t *zeros = calloc(1, bomb_n);
    z = zeros ? vf_deflate(zeros, bomb_n, 0, &zl) : NULL;
    free(zeros);
    CHECK(z != NULL, "deflate bomb");
    if (z) {
        write_text("bomb.mha", "wb",
                   "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"
                   "CompressedData = True\nElementDataFile = LOCAL\n");
        write_bytes("bomb.mha", "ab", z, zl);
        expect_fail("bomb.mha", "expands past");
        free(z);
    }
    z = vf_deflate(b, 120, 0, &zl);
    CHECK(z != NULL, "deflate");
    if (z) {
        snprintf(h, sizeof h, "CompressedData = True\nCompressedDataSize = %zu\n", zl);
        write_local("z_cut.mha", h, "MET_SHORT", z, zl / 2);
        expect_fail("z_cut.mha", "truncated");
        write_local("z_cut_unsized.mha", "CompressedData = True\n", "MET_SHORT", z, zl - 3);
        expect_fail("z_cut_unsized.mha", "truncated");
        snprintf(h, sizeof h, "CompressedData = True\nCompressedDataSize = %zu\n", zl / 2);
        write_local("z_size_short.mha", h, "MET_SHORT", z, zl); /* the size cuts the stream */
        expect_fail("z_size_short.mha", "truncated");
        snprintf(h, sizeof h, "%sCompressedData = True\nElementDataFile = z_cut.zraw\n", H);
        write_text("z_cut.mhd", "wb", h);
        write_bytes("z_cut.zraw", "wb", z, zl - 1);
        expect_fail("z_cut.mhd", "truncated");
        uint8_t junk[200];
        memcpy(junk, z, zl < 200 ? zl : 200);
        for (size_t i = 2; i < zl && i < 200; i++) junk[i] ^= 0x5a;
        write_local("z_corrupt.mha", "CompressedData = True\n", "MET_SHORT", junk,
                    zl < 200 ? zl : 200);
        expect_fail("z_corrupt.mha", NULL);
        write_local("z_raw.mha", "CompressedData = True\n", "MET_SHORT", b, 120); /* not zlib */
        expect_fail("z_raw.mha", "corrupt");
        free(z);
    }
    z = vf_deflate(b, 100, 0, &zl); /* a whole stream, but of fewer bytes */
    if (z) {
        write_local("z_few.mha", "CompressedData = True\n", "MET_SHORT", z, zl);
        expect_fail("z_few.mha", "holds 100 of");
        free(z);
    }
    write_local("z_end_nosize.mha", "CompressedData = True\nHeaderSize = -1\n", "MET_SHORT", b,
                120);
    expect_fail("z_end_nosize.mha", "CompressedDataSize");

    /* Types and values. */
    static const char *const bad_types[] = {"MET_LONG",   "MET_ULONG_LONG", "MET_FLOAT_ARRAY",
                                            "MET_STRING", "MET_FOO",        "float"};
    for (size_t i = 0; i < sizeof bad_types / sizeof bad_types[0]; i++) {
        char name[64];
        snprintf(name, sizeof name, "type%zu.mha", i);
        write_local(name, "", bad_types[i], b, 120);
        expect_fail(name, "ElementType");
    }
    uint8_t dbl[60 * 8];
    for (size_t i = 0; i < 60; i++) vf_put(dbl + 8 * i, SIO_F64, i == 17 ? 1e300 : 1.0, 0);
    write_local("f32_range.mha", "", "MET_DOUBLE", dbl, sizeof dbl);
    expect_fail("f32_range.mha", "outside the f32 range");
    uint8_t flt[60 * 4];
    for (size_t i = 0; i < 60; i++) vf_put(flt + 4 * i, SIO_F32, i == 5 ? NAN : 2.0, 0);
    write_local("nan.mha", "", "MET_FLOAT", flt, sizeof flt);
    expect_fail("nan.mha", NULL);

    /* Keys and their values. */
    write_local("ascii.mha", "BinaryData = False\n", "MET_SHORT", b, 120);
    expect_fail("ascii.mha", "BinaryData");
    write_local("bool.mha", "BinaryDataByteOrderMSB = Maybe\n", "MET_SHORT", b, 120);
    expect_fail("bool.mha", "BinaryDataByteOrderMSB");
    write_local("msb_disagree.mha", "BinaryDataByteOrderMSB = True\nElementByteOrderMSB = False\n",
                "MET_SHORT", b, 120);
    expect_fail("msb_disagree.mha", "disagree");
    write_local("channels.mha", "ElementNumberOfChannels = 3\n", "MET_SHORT", b, 120);
    expect_fail("channels.mha", "ElementNumberOfChannels");
    write_local("mesh.mha", "ObjectType = Mesh\n", "MET_SHORT", b, 120);
    expect_fail("mesh.mha", "given twice"); /* write_local already wrote ObjectType */
    expect_header_fail("mesh.mhd",
                       "ObjectType = Mesh\nNDims = 3\nDimSize = 5 4 3\n"
                       "ElementType = MET_SHORT\nElementDataFile = short.raw\n",
                       "ObjectType");
    write_local("sp_zero.mha", "ElementSpacing = 1 0 1\n", "MET_SHORT", b, 120);
    expect_fail("sp_zero.mha", "ElementSpacing 1");
    write_local("sp_neg.mha", "ElementSize = 1 1 -2\n", "MET_SHORT", b, 120);
    expect_fail("sp_neg.mha", "ElementSize 2");
    write_local("sp_nan.mha", "ElementSpacing = nan 1 1\n", "MET_SHORT", b, 120);
    expect_fail("sp_nan.mha", "ElementSpacing 0");
    write_local("sp_count.mha", "ElementSpacing = 1 1\n", "MET_SHORT", b, 120);
    expect_fail("sp_count.mha", "ElementSpacing");
    write_local("hs_bad.mha", "HeaderSize = -2\n", "MET_SHORT", b, 120);
    expect_fail("hs_bad.mha", "HeaderSize");
    write_local("cs_bad.mha", "CompressedData = True\nCompressedDataSize = lots\n", "MET_SHORT", b,
                120);
    expect_fail("cs_bad.mha", "CompressedDataSize");
    expect_header_fail("no_dims.mhd",
                       "NDims = 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = short.raw\n",
                       "no DimSize");
    expect_header_fail("no_type.mhd",
                       "NDims = 3\nDimSize = 5 4 3\n"
                       "ElementDataFile = short.raw\n",
                       "no ElementType");
    expect_header_fail("no_ndims.mhd",
                       "DimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = short.raw\n",
                       "no NDims");
    expect_header_fail("no_datafile.mhd", "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n",
                       "no ElementDataFile");
    expect_header_fail("nokey.mhd", "NDims = 3\n = 5\nElementDataFile = short.raw\n", "no key");

    /* The data file's name and kind. */
    expect_header_fail("dotdot.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = ../short.raw\n",
                       "..");
    expect_header_fail("dotdot2.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = sub/../../x.raw\n",
                       "..");
    expect_header_fail("dotdot3.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = sub\\..\\x.raw\n",
                       "..");
    char abs_raw[256];
    path_in(abs_raw, "short.raw");
    snprintf(h, sizeof h, "%sElementDataFile = %s\n", H, abs_raw);
    expect_header_fail("absolute.mhd", h, "absolute");
    expect_header_fail("list.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = LIST\ns0.raw\ns1.raw\ns2.raw\n",
                       "LIST");
    expect_header_fail("list2.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = LIST 2D\ns0.raw\n",
                       "LIST");
    expect_header_fail("pattern.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = slice%03d.raw 1 3 1\n",
                       "pattern");
    expect_header_fail("missing.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = nothere.raw\n",
                       "nothere.raw");
    expect_header_fail("datadir.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile = sub\n",
                       "not a regular file");
    expect_header_fail("empty_df.mhd",
                       "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                       "ElementDataFile =\n",
                       "empty");
    char fifo[256];
    path_in(fifo, "fifo.raw");
    if (mkfifo(fifo, 0600) == 0) {
        track("fifo.raw");
        expect_header_fail("fifo.mhd",
                           "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                           "ElementDataFile = fifo.raw\n",
                           "not a regular file");
    }

    /* Not a MetaImage header at all. */
    expect_fail("does_not_exist.mhd", "cannot open");
    expect_header_fail("empty.mhd", "", "empty");
    expect_header_fail("text.mhd", "hello world\nthis is not a header\n", "Key = Value");
    uint8_t garbage[4096];
    uint32_t s = 12345;
    for (size_t i = 0; i < sizeof garbage; i++) {
        s = s * 1103515245u + 12345u;
        garbage[i] = (uint8_t)(s >> 16);
    }
    write_bytes("garbage.mha", "wb", garbage, sizeof garbage);
    expect_fail("garbage.mha", NULL);
    /* A NRRD file handed to the wrong loader. */
    expect_header_fail("nrrd.mhd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n",
                       "Key = Value");
    /* A header over the cap: 70 KB of comments before anything useful. */
    size_t big = 70000;
    char *longh = malloc(big + 1);
    if (longh) {
        for (size_t i = 0; i < big; i++) longh[i] = (i % 50 == 49) ? '\n' : 'c';
        memcpy(longh, "Comment = ", 10);
        for (size_t i = 50; i + 10 < big; i += 50) memcpy(longh + i, "Comment = ", 10);
        longh[big] = '\0';
        write_text("long.mhd", "wb", longh);
        write_text("long.mhd", "ab",
                   "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\n"
                   "ElementDataFile = short.raw\n");
        expect_fail("long.mhd", "longer than");
        free(longh);
    }
    free(b);
}

/* ---- threads: no global state, loads overlap ---- */

static void test_threads(void) {
    const int n[3] = {67, 45, 23};
    vf_check_threads(mhd_load, "big_z.mha", n, "short.mha", "truncated", 20);
}

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray_mhd_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_good();
    test_layouts();
    test_bad();
    test_threads();
    tmpdir_remove_made();
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
