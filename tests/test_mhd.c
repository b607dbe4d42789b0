/* test_mhd.c - mhd_load against MetaImage files this test writes itself (in a mkdtemp directory,
 * removed at the end; no binary fixtures in git): headers by hand, samples serialized byte by
 * byte in the byte order the header states, compressed data through zlib's compress2 (and a
 * gzip stream, which MetaIO also reads). Checks dims, spacing, type and every sample of each
 * good file; that the same volume written as NRRD loads through nrrd_load to identical
 * samples; and that each bad file fails cleanly with an error naming it. */
#include "../core/mhd_load.h"
#include "../core/nrrd_load.h"
#include "check.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

/* ---- the temp directory and the files in it ---- */

#include "tmpdir.h"

static void write_text(const char *name, const char *mode, const char *text) {
    CHECK(write_bytes(name, mode, text, strlen(text)) == 0, "write %s", name);
}

/* zlib stream (compress2), or gzip when gz; caller frees. */
static uint8_t *deflate_bytes(const void *data, size_t len, int gz, size_t *out_len) {
    uLongf cap = compressBound((uLong)len) + 64;
    uint8_t *buf = malloc(cap);
    if (!buf) return NULL;
    if (!gz) {
        if (compress2(buf, &cap, data, (uLong)len, 6) != Z_OK) {
            free(buf);
            return NULL;
        }
        *out_len = cap;
        return buf;
    }
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    if (deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
        free(buf);
        return NULL;
    }
    zs.next_in = (Bytef *)data, zs.avail_in = (uInt)len;
    zs.next_out = buf, zs.avail_out = (uInt)cap;
    int r = deflate(&zs, Z_FINISH);
    *out_len = cap - zs.avail_out;
    deflateEnd(&zs);
    if (r != Z_STREAM_END) {
        free(buf);
        return NULL;
    }
    return buf;
}

/* ---- MetaImage element types and their bytes ---- */

typedef enum { T_UCHAR, T_CHAR, T_USHORT, T_SHORT, T_UINT, T_INT, T_FLOAT, T_DOUBLE } ttype;
static const char *const mname[] = {"MET_UCHAR", "MET_CHAR", "MET_USHORT", "MET_SHORT",
                                    "MET_UINT",  "MET_INT",  "MET_FLOAT",  "MET_DOUBLE"};
static const char *const nname[] = {"uint8",  "int8",  "uint16", "int16",
                                    "uint32", "int32", "float",  "double"};
static const size_t tsize[] = {1, 1, 2, 2, 4, 4, 4, 8};

/* A spread of values per type, exactly representable in the type: extremes, negatives,
 * fractions, values beyond f32's integer precision for the 32-bit integers. */
static double sample_value(ttype t, size_t i) {
    uint64_t h = (uint64_t)i * 2654435761u + 12345;
    switch (t) {
    case T_UCHAR:
        return (double)(h % 256);
    case T_CHAR:
        return (double)(int)(h % 256) - 128;
    case T_USHORT:
        return (double)(h % 65536);
    case T_SHORT:
        return (double)(int)(h % 65536) - 32768;
    case T_UINT:
        return (double)(h % 4294967296u);
    case T_INT:
        return (double)(int64_t)(h % 4294967296u) - 2147483648.0;
    case T_FLOAT:
        return (double)(float)(((double)(h % 20001) - 10000) * 0.0371);
    default:
        return ((double)(h % 20001) - 10000) * 1e-3 + 1e-9 * (double)(h % 7);
    }
}

static void put_sample(uint8_t *dst, ttype t, double v, int big) {
    uint64_t u = 0;
    switch (t) {
    case T_UCHAR:
    case T_USHORT:
    case T_UINT:
        u = (uint64_t)v;
        break;
    case T_CHAR:
    case T_SHORT:
    case T_INT:
        u = (uint64_t)(int64_t)v;
        break;
    case T_FLOAT: {
        float f = (float)v;
        uint32_t w;
        memcpy(&w, &f, 4);
        u = w;
        break;
    }
    case T_DOUBLE:
        memcpy(&u, &v, 8);
        break;
    }
    size_t n = tsize[t];
    for (size_t k = 0; k < n; k++) dst[big ? n - 1 - k : k] = (uint8_t)(u >> (8 * k));
}

/* What a loader should make of an original value. */
static float loaded_value(ttype t, double v) {
    switch (t) {
    case T_UINT:
        return (float)(uint32_t)v;
    case T_INT:
        return (float)(int32_t)v;
    default:
        return (float)v;
    }
}

static vol_type loaded_type(ttype t) {
    switch (t) {
    case T_UCHAR:
        return VOL_U8;
    case T_USHORT:
        return VOL_U16;
    case T_CHAR:
    case T_SHORT:
        return VOL_I16;
    default:
        return VOL_F32;
    }
}

/* n samples of type t in the given byte order; vals gets the originals. Caller frees both. */
static uint8_t *make_samples(ttype t, size_t n, int big, double **vals) {
    uint8_t *b = malloc(n * tsize[t]);
    *vals = malloc(n * sizeof **vals);
    if (!b || !*vals) {
        free(b);
        free(*vals);
        *vals = NULL;
        return NULL;
    }
    for (size_t i = 0; i < n; i++) {
        (*vals)[i] = sample_value(t, i);
        put_sample(b + i * tsize[t], t, (*vals)[i], big);
    }
    return b;
}

/* dims, spacing, type, range and every sample of a loaded volume against the originals. */
static void check_volume(const char *name, const vol *v, const int n[3], const double sp[3],
                         ttype t, const double *vals) {
    CHECK(v->nx == n[0] && v->ny == n[1] && v->nz == n[2], "%s: dims %dx%dx%d, want %dx%dx%d", name,
          v->nx, v->ny, v->nz, n[0], n[1], n[2]);
    CHECK(v->sx == sp[0] && v->sy == sp[1] && v->sz == sp[2],
          "%s: spacing %.17g %.17g %.17g, want %.17g %.17g %.17g", name, v->sx, v->sy, v->sz, sp[0],
          sp[1], sp[2]);
    CHECK(v->type == loaded_type(t), "%s: type %s, want %s", name, vol_type_name(v->type),
          vol_type_name(loaded_type(t)));
    CHECK(v->bricks.min != NULL, "%s: not finished", name);
    if (v->nx != n[0] || v->ny != n[1] || v->nz != n[2]) return;
    size_t bad = 0, first = 0, count = (size_t)n[0] * n[1] * n[2];
    float vmin = INFINITY, vmax = -INFINITY;
    for (size_t i = 0; i < count; i++) {
        float want = loaded_value(t, vals[i]);
        if (vol_at(v, i) != want && bad++ == 0) first = i;
        if (want < vmin) vmin = want;
        if (want > vmax) vmax = want;
    }
    CHECK(bad == 0, "%s: %zu samples differ, first #%zu: %.9g vs %.9g", name, bad, first,
          (double)vol_at(v, first), (double)loaded_value(t, vals[first]));
    CHECK(v->vmin == vmin && v->vmax == vmax, "%s: range [%g, %g], want [%g, %g]", name, v->vmin,
          v->vmax, vmin, vmax);
}

/* Identical volumes: dims, spacing, type and every sample bit for bit. */
static void check_same(const char *name, const vol *a, const vol *b) {
    CHECK(a->nx == b->nx && a->ny == b->ny && a->nz == b->nz && a->type == b->type &&
              a->sx == b->sx && a->sy == b->sy && a->sz == b->sz && a->bytes == b->bytes,
          "%s: MetaImage and NRRD volumes differ in shape, spacing or type", name);
    if (a->bytes == b->bytes)
        CHECK(memcmp(a->data, b->data, a->bytes) == 0, "%s: MetaImage and NRRD samples differ",
              name);
    CHECK(a->vmin == b->vmin && a->vmax == b->vmax, "%s: ranges differ", name);
}

/* ---- good files ---- */

enum { SEPARATE, LOCAL };
enum { RAW, ZLIB_SIZED, ZLIB_UNSIZED, GZIP_SIZED };

typedef struct {
    const char *name; /* header file; a separate data file is name + ".raw" or ".zraw" */
    ttype t;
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
    {"uchar.mhd", T_UCHAR, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0, "ElementSpacing = 0.5 1 2\n",
     {0.5, 1, 2}, NULL},
    {"uchar.mha", T_UCHAR, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"char.mha", T_CHAR, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "ElementSize = 2 3 4\n", {2, 3, 4}, NULL},
    {"ushort_le.mhd", T_USHORT, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0,
     "ElementSpacing = 1.5 1.5 4\nElementSize = 9 9 9\n", {1.5, 1.5, 4}, NULL},
    {"ushort_be.mhd", T_USHORT, 1, RAW, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"short_be.mha", T_SHORT, 1, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "ElementByteOrderMSB"},
    {"short_z.mha", T_SHORT, 0, ZLIB_SIZED, LOCAL, {5, 4, 3}, 0, 0,
     "ElementSpacing = 0.25 0.25 0.25\n", {0.25, 0.25, 0.25}, NULL},
    {"short_z.mhd", T_SHORT, 1, ZLIB_SIZED, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"uint.mhd", T_UINT, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"uint_be_z.mha", T_UINT, 1, ZLIB_UNSIZED, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"int.mha", T_INT, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"int_be.mhd", T_INT, 1, RAW, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "ElementByteOrderMSB"},
    {"float.mhd", T_FLOAT, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0, "ElementSpacing = 0.1 0.2 0.3\n",
     {0.1, 0.2, 0.3}, NULL},
    {"float_be_z.mhd", T_FLOAT, 1, ZLIB_UNSIZED, SEPARATE, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"double.mha", T_DOUBLE, 0, RAW, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1}, NULL},
    {"double_be_gz.mha", T_DOUBLE, 1, GZIP_SIZED, LOCAL, {5, 4, 3}, 0, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    /* HeaderSize: skip N bytes of a separate file; -1: the data is the file's last bytes. */
    {"skip.mhd", T_USHORT, 1, RAW, SEPARATE, {5, 4, 3}, 37, 0, "", {1, 1, 1},
     "BinaryDataByteOrderMSB"},
    {"skipend.mhd", T_FLOAT, 0, RAW, SEPARATE, {5, 4, 3}, -1, 0, "", {1, 1, 1}, NULL},
    {"skip_z.mhd", T_SHORT, 0, ZLIB_SIZED, SEPARATE, {5, 4, 3}, 11, 0, "", {1, 1, 1}, NULL},
    {"skipend_z.mha", T_SHORT, 0, ZLIB_SIZED, LOCAL, {5, 4, 3}, -1, 0, "", {1, 1, 1}, NULL},
    {"skip_local.mha", T_UCHAR, 0, RAW, LOCAL, {5, 4, 3}, 600, 0, "", {1, 1, 1}, NULL},
    /* NDims 4 with one time step; placement keys ignored; keys in any case. */
    {"t1.mha", T_USHORT, 0, RAW, LOCAL, {5, 4, 3}, 0, 1,
     "ElementSpacing = 0.5 1 2 7\nOffset = 10 -20 30 0\n"
     "TransformMatrix = 0 1 0 0 1 0 0 0 0 0 1 0 0 0 0 1\nCenterOfRotation = 0 0 0 0\n"
     "AnatomicalOrientation = RAI?\nPosition = 1 2 3 4\n", {0.5, 1, 2}, NULL},
    {"lower.mhd", T_SHORT, 0, RAW, SEPARATE, {5, 4, 3}, 0, 0,
     "elementspacing = 3 2 1\nCOMMENT = any text = with equals\nName = x\n", {3, 2, 1}, NULL},
    /* Larger and odd-sized: inflate and byte swaps run over more than one buffer's worth. */
    {"big_z.mha", T_SHORT, 1, ZLIB_SIZED, LOCAL, {67, 45, 23}, 0, 0,
     "ElementSpacing = 0.7 0.7 1.25\n", {0.7, 0.7, 1.25}, "BinaryDataByteOrderMSB"},
    {"big_float_z.mhd", T_FLOAT, 0, ZLIB_UNSIZED, SEPARATE, {131, 97, 29}, 0, 0, "", {1, 1, 1},
     NULL},
};
/* clang-format on */

/* The header text: every key but ElementDataFile (which the caller appends). */
static void header_text(const good_case *c, char *h, size_t cap, size_t csize) {
    int w =
        snprintf(h, cap, "ObjectType = Image\nNDims = %d\nBinaryData = True\n", c->ndims4 ? 4 : 3);
    if (c->msb_key)
        w += snprintf(h + w, cap - w, "%s = True\n", c->msb_key);
    else
        w += snprintf(h + w, cap - w, "BinaryDataByteOrderMSB = False\n");
    if (c->comp != RAW) {
        w += snprintf(h + w, cap - w, "CompressedData = True\n");
        if (c->comp != ZLIB_UNSIZED)
            w += snprintf(h + w, cap - w, "CompressedDataSize = %zu\n", csize);
    }
    if (c->skip) w += snprintf(h + w, cap - w, "HeaderSize = %d\n", c->skip < 0 ? -1 : c->skip);
    w += snprintf(h + w, cap - w, "DimSize = %d %d %d%s\n%sElementType = %s\n", c->n[0], c->n[1],
                  c->n[2], c->ndims4 ? " 1" : "", c->extra, mname[c->t]);
}

/* Writes the case's file(s). Returns the original values, caller frees. */
static double *write_good(const good_case *c) {
    size_t n = (size_t)c->n[0] * c->n[1] * c->n[2], sz = tsize[c->t];
    double *vals;
    uint8_t *bytes = make_samples(c->t, n, c->big, &vals);
    if (!bytes) return NULL;
    const uint8_t *payload = bytes;
    size_t plen = n * sz;
    uint8_t *z = NULL;
    if (c->comp != RAW) {
        z = deflate_bytes(bytes, plen, c->comp == GZIP_SIZED, &plen);
        payload = z;
    }
    char h[2048], dname[128];
    header_text(c, h, sizeof h, plen);
    snprintf(dname, sizeof dname, "%s.%s", c->name, c->comp != RAW ? "zraw" : "raw");
    char junk[64];
    memset(junk, 'j', sizeof junk);
    int rc = payload ? 0 : -1;
    const char *data_name = c->layout == LOCAL ? c->name : dname;
    if (rc == 0 && c->layout == LOCAL) {
        strcat(h, "ElementDataFile = LOCAL\n");
        size_t hl = strlen(h);
        if (c->skip > 0) { /* HeaderSize counts from the file's start: pad the header out */
            rc = (size_t)c->skip < hl || (size_t)c->skip > sizeof h ? -1 : 0;
            if (rc == 0) memset(h + hl, 'j', (size_t)c->skip - hl);
            hl = (size_t)c->skip;
        }
        if (rc == 0) rc = write_bytes(c->name, "wb", h, hl);
    } else if (rc == 0) {
        snprintf(h + strlen(h), sizeof h - strlen(h), "ElementDataFile = %s\n", dname);
        rc = write_bytes(c->name, "wb", h, strlen(h));
        if (rc == 0) rc = write_bytes(dname, "wb", "", 0);
        if (rc == 0 && c->skip > 0) rc = write_bytes(dname, "ab", junk, (size_t)c->skip);
    }
    if (rc == 0 && c->skip < 0) rc = write_bytes(data_name, "ab", junk, 23);
    if (rc == 0) rc = write_bytes(data_name, "ab", payload, plen);
    free(z);
    free(bytes);
    if (rc != 0) {
        free(vals);
        return NULL;
    }
    return vals;
}

/* The same samples as an attached raw NRRD, in the same byte order. */
static int write_nrrd_twin(const good_case *c, const char *name) {
    size_t n = (size_t)c->n[0] * c->n[1] * c->n[2];
    double *vals;
    uint8_t *bytes = make_samples(c->t, n, c->big, &vals);
    if (!bytes) return -1;
    char h[512];
    int w = snprintf(h, sizeof h,
                     "NRRD0004\ntype: %s\ndimension: 3\nsizes: %d %d %d\n"
                     "spacings: %.17g %.17g %.17g\nencoding: raw\n",
                     nname[c->t], c->n[0], c->n[1], c->n[2], c->s[0], c->s[1], c->s[2]);
    if (tsize[c->t] > 1) snprintf(h + w, sizeof h - w, "endian: %s\n", c->big ? "big" : "little");
    strcat(h, "\n");
    int rc = write_bytes(name, "wb", h, strlen(h));
    if (rc == 0) rc = write_bytes(name, "ab", bytes, n * tsize[c->t]);
    free(bytes);
    free(vals);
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
        vol *v = mhd_load(p, err);
        CHECK(v != NULL, "%s: %s", c->name, err);
        if (v) check_volume(c->name, v, c->n, c->s, c->t, vals);
        free(vals);

        char twin[128], tp[256], terr[256] = "";
        snprintf(twin, sizeof twin, "%s.nrrd", c->name);
        CHECK(write_nrrd_twin(c, twin) == 0, "%s: could not write", twin);
        path_in(tp, twin);
        vol *t = nrrd_load(tp, terr);
        CHECK(t != NULL, "%s: %s", twin, terr);
        if (v && t) check_same(c->name, v, t);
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
    uint8_t *b = make_samples(T_SHORT, 60, 0, &vals);
    CHECK(b != NULL, "samples");
    if (!b) return;
    char p[256], err[256];

    write_text("crlf.mha", "wb",
               "ObjectType = Image\r\nNDims = 3\r\nDimSize = 5 4 3\r\nElementType = MET_SHORT\r\n"
               "ElementDataFile = LOCAL\r\n");
    write_bytes("crlf.mha", "ab", b, 120);
    path_in(p, "crlf.mha");
    vol *v = mhd_load(p, err);
    CHECK(v != NULL, "crlf.mha: %s", err);
    if (v) check_volume("crlf.mha", v, n, one, T_SHORT, vals);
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
    v = mhd_load(p, err);
    CHECK(v != NULL, "sub.mhd: %s", err);
    if (v) check_volume("sub.mhd", v, n, one, T_SHORT, vals);
    vol_free(v);
    free(b);
    free(vals);
}

/* ---- bad files ---- */

static void expect_fail(const char *name, const char *want_in_err) {
    char p[256], err[256];
    memset(err, 0, sizeof err);
    path_in(p, name);
    vol *v = mhd_load(p, err);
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
    uint8_t *b = make_samples(T_SHORT, 60, 0, &vals);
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
    uint8_t *z = more ? deflate_bytes(more, 121, 0, &zl) : NULL; /* one byte too many */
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
    z = zeros ? deflate_bytes(zeros, bomb_n, 0, &zl) : NULL;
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
    z = deflate_bytes(b, 120, 0, &zl);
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
    z = deflate_bytes(b, 100, 0, &zl); /* a whole stream, but of fewer bytes */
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
    for (size_t i = 0; i < 60; i++) put_sample(dbl + 8 * i, T_DOUBLE, i == 17 ? 1e300 : 1.0, 0);
    write_local("f32_range.mha", "", "MET_DOUBLE", dbl, sizeof dbl);
    expect_fail("f32_range.mha", "outside the f32 range");
    uint8_t flt[60 * 4];
    for (size_t i = 0; i < 60; i++) put_sample(flt + 4 * i, T_FLOAT, i == 5 ? NAN : 2.0, 0);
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

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray_mhd_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_good();
    test_layouts();
    test_bad();
    for (int i = 0; i < nmade; i++) {
        char p[256];
        path_in(p, made[i]);
        if (unlink(p) != 0) rmdir(p);
    }
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
