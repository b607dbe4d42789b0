/* test_nrrd.c - nrrd_load against NRRD files this test writes itself (in a mkdtemp directory,
 * removed at the end; no binary fixtures in git) with volfile.h's writer or, for the layouts and
 * broken files it does not make, headers by hand: samples serialized byte by byte in the
 * endianness the header states, gzip through zlib. Checks dims, spacing, type and every sample
 * of each good file, and that each bad one fails cleanly with an error naming it. */
#include "../core/nrrd_load.h"
#include "check.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "tmpdir.h"
#include "volfile.h"

/* ---- good files ---- */

enum { ATTACHED, DETACHED, DETACHED_ABS };

typedef struct {
    const char *name; /* header file name; a detached file's data goes to name + ".raw[.gz]" */
    sio_type t;
    int big, gzip, layout;
    const char *dims;  /* "dimension: ..\nsizes: ..\n" (NULL: 3-D, n) */
    int n[3];          /* the volume it should become */
    const char *extra; /* spacing lines etc. */
    double s[3];       /* expected spacing */
} good_case;

/* clang-format off */
static const good_case goods[] = {
    {"u8.nrrd", SIO_U8, 0, 0, ATTACHED, NULL, {5, 4, 3}, "spacings: 0.5 1 2\n", {0.5, 1, 2}},
    {"u8_nospacing.nrrd", SIO_U8, 0, 0, ATTACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"u8_nan.nrrd", SIO_U8, 0, 0, ATTACHED, NULL, {5, 4, 3}, "spacings: nan 3 nan\n", {1, 3, 1}},
    {"u16_le.nrrd", SIO_U16, 0, 0, ATTACHED, NULL, {5, 4, 3}, "spacings: 1.5 1.5 4\n", {1.5, 1.5, 4}},
    {"u16_be.nrrd", SIO_U16, 1, 0, ATTACHED, NULL, {5, 4, 3}, "spacings: 1.5 1.5 4\n", {1.5, 1.5, 4}},
    {"i16_le_gz.nrrd", SIO_I16, 0, 1, ATTACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"i16_be_gz.nrrd", SIO_I16, 1, 1, ATTACHED, NULL, {5, 4, 3}, "spacings: 0.25 0.25 0.25\n",
     {0.25, 0.25, 0.25}},
    {"f32_le.nhdr", SIO_F32, 0, 0, DETACHED, NULL, {5, 4, 3},
     "space: right-anterior-superior\nspace directions: (0.5,0,0) (0,-2,0) (0,0,3)\n",
     {0.5, 2, 3}},
    {"f32_be.nhdr", SIO_F32, 1, 0, DETACHED_ABS, NULL, {5, 4, 3},
     "space dimension: 3\nspace directions: (0.6,0.8,0) (0,0,-1.5) (-4,3,12)\n", {1, 1.5, 13}},
    {"f32_le_gz.nhdr", SIO_F32, 0, 1, DETACHED, NULL, {5, 4, 3}, "spacings: 2 2 1\n", {2, 2, 1}},
    {"f32_be_gz.nhdr", SIO_F32, 1, 1, DETACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"u8_gz.nhdr", SIO_U8, 0, 1, DETACHED, NULL, {5, 4, 3}, "spacings: 1 2 3\n", {1, 2, 3}},
    {"u16_gz.nhdr", SIO_U16, 1, 1, DETACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"i16_raw.nhdr", SIO_I16, 0, 0, DETACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"i8.nrrd", SIO_I8, 0, 0, ATTACHED, NULL, {5, 4, 3}, "spacings: 1 1 2\n", {1, 1, 2}},
    {"i8_gz.nhdr", SIO_I8, 0, 1, DETACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"f64_le.nrrd", SIO_F64, 0, 0, ATTACHED, NULL, {5, 4, 3}, "spacings: 0.1 0.2 0.3\n",
     {0.1, 0.2, 0.3}},
    {"f64_be_gz.nrrd", SIO_F64, 1, 1, ATTACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"i32.nrrd", SIO_I32, 1, 0, ATTACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"u32.nrrd", SIO_U32, 0, 0, ATTACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"i64.nrrd", SIO_I64, 0, 1, ATTACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    {"u64.nrrd", SIO_U64, 1, 0, ATTACHED, NULL, {5, 4, 3}, "", {1, 1, 1}},
    /* Larger and odd-sized, so gzip and endian swaps run over more than one buffer's worth. */
    {"big_i16_be_gz.nrrd", SIO_I16, 1, 1, ATTACHED, NULL, {67, 45, 23},
     "spacings: 0.7 0.7 1.25\n", {0.7, 0.7, 1.25}},
    {"big_f32_be.nhdr", SIO_F32, 1, 0, DETACHED, NULL, {33, 65, 17}, "", {1, 1, 1}},
    /* 4-D with an axis of size 1: dropped, the rest maps in order. */
    {"lead1.nrrd", SIO_U16, 0, 0, ATTACHED, "dimension: 4\nsizes: 1 5 4 3\n", {5, 4, 3},
     "spacings: nan 0.5 1 2\n", {0.5, 1, 2}},
    {"lead1_dirs.nrrd", SIO_F32, 0, 0, ATTACHED, "dimension: 4\nsizes: 1 5 4 3\n", {5, 4, 3},
     "kinds: scalar space space space\nspace: RAS\n"
     "space directions: none (2,0,0) (0,3,0) (0,0,4)\n", {2, 3, 4}},
    {"trail1.nrrd", SIO_U8, 0, 0, ATTACHED, "dimension: 4\nsizes: 5 4 3 1\n", {5, 4, 3},
     "spacings: 3 2 1 nan\n", {3, 2, 1}},
};
/* clang-format on */

/* Writes the case's file(s) with volfile.h. Returns the original values, caller frees. */
static double *write_good(const good_case *c) {
    double *vals;
    uint8_t *bytes =
        vf_make_samples(c->t, (size_t)c->n[0] * c->n[1] * c->n[2], c->big, 0, 1, &vals);
    if (!bytes) return NULL;
    vf_samples s = {c->t, {c->n[0], c->n[1], c->n[2]}, {1, 1, 1}, c->big, bytes};
    vf_nrrd_opts o = {.big_endian = c->big,
                      .gzip = c->gzip,
                      .detached = c->layout != ATTACHED,
                      .absolute = c->layout == DETACHED_ABS,
                      .axes = c->dims,
                      .fields = c->extra};
    int rc = vf_nrrd(c->name, &s, &o);
    free(bytes);
    if (rc != 0) {
        free(vals);
        return NULL;
    }
    return vals;
}

static void expect_fail(const char *name, const char *want_in_err) {
    char p[256], err[256];
    memset(err, 0, sizeof err);
    path_in(p, name);
    vol *v = nrrd_load(p, NULL, err);
    CHECK(v == NULL, "%s: loaded, should have failed", name);
    vol_free(v);
    CHECK(err[0] != '\0', "%s: empty error", name);
    CHECK(strstr(err, name) != NULL, "%s: error does not name the file: \"%s\"", name, err);
    if (want_in_err)
        CHECK(strstr(err, want_in_err) != NULL, "%s: error \"%s\" lacks \"%s\"", name, err,
              want_in_err);
}

static void write_text(const char *name, const char *text) {
    CHECK(write_bytes(name, "wb", text, strlen(text)) == 0, "write %s", name);
}

/* Spacing from `space directions` is a vector norm, which may round. */
static const double SP_TOL = 1e-12;

static void test_good(void) {
    for (size_t ci = 0; ci < sizeof goods / sizeof goods[0]; ci++) {
        const good_case *c = &goods[ci];
        double *vals = write_good(c);
        CHECK(vals != NULL, "%s: could not write the test file", c->name);
        if (!vals) continue;
        char p[256], err[256] = "";
        path_in(p, c->name);
        vol *v = nrrd_load(p, NULL, err);
        CHECK(v != NULL, "%s: %s", c->name, err);
        if (v) vf_check_volume(c->name, v, c->n, c->s, SP_TOL, c->t, vals);
        vol_free(v);
        free(vals);
    }
}

/* n samples of type t in the given byte order; vals gets the originals. Caller frees both. */
static uint8_t *make_samples(sio_type t, size_t n, int big, double **vals) {
    return vf_make_samples(t, n, big, 1, 3, vals);
}

static void load_and_check(const char *name, const int n[3], const double sp[3], sio_type t,
                           const double *vals) {
    char p[256], err[256] = "";
    path_in(p, name);
    vol *v = nrrd_load(p, NULL, err);
    CHECK(v != NULL, "%s: %s", name, err);
    if (v) vf_check_volume(name, v, n, sp, SP_TOL, t, vals);
    vol_free(v);
}

/* `line skip` and `byte skip` (teem positions the file; inside a gzip stream we skip), gzip
 * streams made of several members or followed by junk, and the encodings and layouts that go
 * through teem's own reader (hex, ascii, a LIST of slice files). */
static void test_skips_and_fallbacks(void) {
    const int n[3] = {5, 4, 3};
    const double one[3] = {1, 1, 1};
    const size_t cnt = 60;
    double *vals;
    char junk[64];
    memset(junk, 'j', sizeof junk);

    uint8_t *b = make_samples(SIO_U16, cnt, 1, &vals);
    CHECK(b != NULL, "samples");
    if (!b) return;
    /* Detached raw: two text lines, then 13 bytes, then the data. */
    write_text("skip.nhdr", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                            "encoding: raw\nendian: big\nline skip: 2\nbyte skip: 13\n"
                            "data file: skip.raw\n");
    write_bytes("skip.raw", "wb", "a text line\nanother one\n", 24);
    write_bytes("skip.raw", "ab", junk, 13);
    write_bytes("skip.raw", "ab", b, cnt * 2);
    load_and_check("skip.nhdr", n, one, SIO_U16, vals);
    /* byte skip: -1, the data is the last bytes of the file. */
    write_text("skipend.nhdr", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                               "encoding: raw\nendian: big\nbyte skip: -1\n"
                               "data file: skipend.raw\n");
    write_bytes("skipend.raw", "wb", junk, 50);
    write_bytes("skipend.raw", "ab", b, cnt * 2);
    load_and_check("skipend.nhdr", n, one, SIO_U16, vals);
    /* Attached raw with a byte skip. */
    write_text("skip_att.nrrd", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                                "encoding: raw\nendian: big\nbyte skip: 7\n\n");
    write_bytes("skip_att.nrrd", "ab", junk, 7);
    write_bytes("skip_att.nrrd", "ab", b, cnt * 2);
    load_and_check("skip_att.nrrd", n, one, SIO_U16, vals);

    /* gzip: byte skip counts decompressed bytes. */
    uint8_t *pre = malloc(10 + cnt * 2 + 100);
    if (pre) {
        memcpy(pre, junk, 10);
        memcpy(pre + 10, b, cnt * 2);
        memset(pre + 10 + cnt * 2, 0x5a, 100); /* extra decompressed bytes are ignored */
        write_text("skip_gz.nrrd", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                                   "encoding: gzip\nendian: big\nbyte skip: 10\n\n");
        vf_write_gz("skip_gz.nrrd", "ab", pre, 10 + cnt * 2 + 100);
        load_and_check("skip_gz.nrrd", n, one, SIO_U16, vals);
        free(pre);
    }
    /* Two gzip members, split mid-sample, then junk after the end of the stream. */
    write_text("concat_gz.nrrd", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                                 "encoding: gzip\nendian: big\n\n");
    vf_write_gz("concat_gz.nrrd", "ab", b, 51);
    vf_write_gz("concat_gz.nrrd", "ab", b + 51, cnt * 2 - 51);
    write_bytes("concat_gz.nrrd", "ab", junk, 20);
    load_and_check("concat_gz.nrrd", n, one, SIO_U16, vals);
    /* Detached gzip too, with a line skip before the stream. */
    write_text("skip_gz.nhdr", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                               "encoding: gzip\nendian: big\nline skip: 1\n"
                               "data file: skip_gz.raw.gz\n");
    write_bytes("skip_gz.raw.gz", "wb", "# a comment line\n", 17);
    vf_write_gz("skip_gz.raw.gz", "ab", b, cnt * 2);
    load_and_check("skip_gz.nhdr", n, one, SIO_U16, vals);

    /* A LIST of slice files: read by teem. */
    write_text("list.nhdr", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                            "encoding: raw\nendian: big\nspacings: 1 1 2.5\n"
                            "data file: LIST\nlist0.raw\nlist1.raw\nlist2.raw\n");
    write_bytes("list0.raw", "wb", b, 40);
    write_bytes("list1.raw", "wb", b + 40, 40);
    write_bytes("list2.raw", "wb", b + 80, 40);
    const double sp[3] = {1, 1, 2.5};
    load_and_check("list.nhdr", n, sp, SIO_U16, vals);
    /* ... and a LIST whose last slice is short fails like any other. */
    write_bytes("list2.raw", "wb", b + 80, 30);
    expect_fail("list.nhdr", "cannot read");

    /* Hex encoding: read by teem. */
    char *hex = malloc(cnt * 5 + 64);
    if (hex) {
        size_t o = (size_t)sprintf(hex, "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 5 4 3\n"
                                        "encoding: hex\nendian: big\n\n");
        for (size_t i = 0; i < cnt * 2; i++) o += (size_t)sprintf(hex + o, "%02x", b[i]);
        hex[o++] = '\n';
        write_bytes("hex.nrrd", "wb", hex, o);
        load_and_check("hex.nrrd", n, one, SIO_U16, vals);
        free(hex);
    }
    free(b);
    free(vals);

    /* i8 and f64 through teem's reader too (the conversions on that path). */
    b = make_samples(SIO_I8, cnt, 0, &vals);
    if (b) {
        write_text("list_i8.nhdr", "NRRD0004\ntype: int8\ndimension: 3\nsizes: 5 4 3\n"
                                   "encoding: raw\ndata file: list_i8_%d.raw 0 2 1\n");
        write_bytes("list_i8_0.raw", "wb", b, 20);
        write_bytes("list_i8_1.raw", "wb", b + 20, 20);
        write_bytes("list_i8_2.raw", "wb", b + 40, 20);
        load_and_check("list_i8.nhdr", n, one, SIO_I8, vals);
        free(b);
        free(vals);
    }
    b = make_samples(SIO_F64, cnt, 0, &vals);
    if (b) {
        write_text("list_f64.nhdr", "NRRD0004\ntype: double\ndimension: 3\nsizes: 5 4 3\n"
                                    "encoding: raw\nendian: little\n"
                                    "data file: list_f64_%03d.raw 1 3 1\n");
        write_bytes("list_f64_001.raw", "wb", b, 160);
        write_bytes("list_f64_002.raw", "wb", b + 160, 160);
        write_bytes("list_f64_003.raw", "wb", b + 320, 160);
        load_and_check("list_f64.nhdr", n, one, SIO_F64, vals);
        free(b);
        free(vals);
    }
}

/* An ASCII-encoded NRRD is valid too; teem parses it. */
static void test_ascii(void) {
    const char *h = "NRRD0001\ntype: short\ndimension: 3\nsizes: 2 2 2\nencoding: ascii\n\n"
                    "-3 -2 -1 0\n1 2 3 30000\n";
    CHECK(write_bytes("ascii.nrrd", "wb", h, strlen(h)) == 0, "write ascii.nrrd");
    char p[256], err[256] = "";
    path_in(p, "ascii.nrrd");
    vol *v = nrrd_load(p, NULL, err);
    CHECK(v != NULL, "ascii.nrrd: %s", err);
    if (v) {
        const float want[8] = {-3, -2, -1, 0, 1, 2, 3, 30000};
        int ok = v->type == VOL_I16 && v->nx == 2 && v->ny == 2 && v->nz == 2;
        for (int i = 0; ok && i < 8; i++) ok = vol_at(v, i) == want[i];
        CHECK(ok, "ascii.nrrd: wrong contents");
        vol_free(v);
    }
}

/* ---- bad files ---- */

static void test_bad(void) {
    uint8_t filler[4096];
    memset(filler, 7, sizeof filler);

    /* Detached raw data file shorter than the header says. */
    write_text("trunc.nhdr", "NRRD0004\ntype: float\ndimension: 3\nsizes: 5 4 3\n"
                             "encoding: raw\nendian: little\ndata file: trunc.raw\n");
    write_bytes("trunc.raw", "wb", filler, 100);
    expect_fail("trunc.nhdr", "cannot read");

    /* Attached raw: the header claims more samples than follow. */
    write_text("lies.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 50 40 30\n"
                            "encoding: raw\n\n");
    write_bytes("lies.nrrd", "ab", filler, 60);
    expect_fail("lies.nrrd", "cannot read");

    /* Attached gzip: a whole stream, but of fewer bytes than the header claims. */
    write_text("lies_gz.nrrd", "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 8 8 8\n"
                               "encoding: gzip\nendian: little\n\n");
    vf_write_gz("lies_gz.nrrd", "ab", filler, 1000);
    expect_fail("lies_gz.nrrd", "cannot read");

    /* Attached gzip stream cut in the middle. */
    size_t glen = 0;
    uint8_t src[2048];
    for (size_t i = 0; i < sizeof src; i++) src[i] = (uint8_t)(i * 7919 >> 3);
    uint8_t *gz = vf_deflate(src, sizeof src, 1, &glen);
    CHECK(gz != NULL, "gzip in memory");
    if (gz) {
        write_text("cut_gz.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 16 16 8\n"
                                  "encoding: gzip\n\n");
        write_bytes("cut_gz.nrrd", "ab", gz, glen / 2);
        expect_fail("cut_gz.nrrd", "cannot read");
        /* Detached, the same cut stream. */
        write_text("cut_gz.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 16 16 8\n"
                                  "encoding: gzip\ndata file: cut_gz.raw.gz\n");
        write_bytes("cut_gz.raw.gz", "wb", gz, glen / 2);
        expect_fail("cut_gz.nhdr", "cannot read");
        free(gz);
    }

    /* A gzip magic number followed by garbage. */
    uint8_t junk[256];
    for (size_t i = 0; i < sizeof junk; i++) junk[i] = (uint8_t)(i * 37 + 5);
    junk[0] = 0x1f, junk[1] = 0x8b;
    write_text("junk_gz.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\n"
                               "encoding: gzip\n\n");
    write_bytes("junk_gz.nrrd", "ab", junk, sizeof junk);
    expect_fail("junk_gz.nrrd", "cannot read");

    /* Data that is not gzip at all under encoding: gzip. */
    write_text("not_gz.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\n"
                              "encoding: gzip\n\n");
    write_bytes("not_gz.nrrd", "ab", filler, 64);
    expect_fail("not_gz.nrrd", "gzip");

    /* teem formats numbered data file names with sprintf() from the header's own format into
     * a buffer sized by the format: these must be refused before teem sees them. */
    write_text("fmt_wide.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                                "encoding: raw\ndata file: x%0300d.raw 1 2 1\n");
    expect_fail("fmt_wide.nhdr", "only one %d");
    write_text("fmt_str.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                               "encoding: raw\ndata file: x%d%s.raw 1 2 1\n");
    expect_fail("fmt_str.nhdr", "only one %d");
    write_text("fmt_two.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                               "encoding: raw\ndatafile: x%d_%d.raw 1 2 1\n");
    expect_fail("fmt_two.nhdr", "only one %d");

    /* A loader must never read the server's standard input. */
    write_text("stdin.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                             "encoding: raw\ndata file: -\n");
    expect_fail("stdin.nhdr", "standard input");
    write_text("stdin_list.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                                  "encoding: raw\ndata file: LIST\nlist0.raw\n-\n");
    expect_fail("stdin_list.nhdr", "standard input");

    /* Dimensions. */
    write_text("flat.nrrd", "NRRD0004\ntype: uint8\ndimension: 2\nsizes: 4 4\nencoding: raw\n\n");
    write_bytes("flat.nrrd", "ab", filler, 16);
    expect_fail("flat.nrrd", "2-D data, need 3-D");
    write_text("line.nrrd", "NRRD0004\ntype: uint8\ndimension: 1\nsizes: 4\nencoding: raw\n\n");
    write_bytes("line.nrrd", "ab", filler, 4);
    expect_fail("line.nrrd", "1-D data, need 3-D");
    write_text("vec4.nrrd", "NRRD0004\ntype: uint8\ndimension: 4\nsizes: 2 4 4 4\n"
                            "encoding: raw\n\n");
    write_bytes("vec4.nrrd", "ab", filler, 128);
    expect_fail("vec4.nrrd", "4-D data (sizes 2 4 4 4)");
    write_text("thin.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 1\nencoding: raw\n\n");
    write_bytes("thin.nrrd", "ab", filler, 16);
    expect_fail("thin.nrrd", "axis 2 has size 1");
    write_text("wide.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 100000 100000 100000\n"
                            "encoding: raw\n\n");
    expect_fail("wide.nrrd", "axis 0 has size 100000");
    write_text("huge.nrrd", "NRRD0004\ntype: float\ndimension: 3\nsizes: 16384 16384 16384\n"
                            "encoding: raw\nendian: little\n\n");
    expect_fail("huge.nrrd", "more than");

    /* Spacing. */
    write_text("negsp.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                             "spacings: 1 -1 1\nencoding: raw\n\n");
    write_bytes("negsp.nrrd", "ab", filler, 8);
    expect_fail("negsp.nrrd", "axis 1: spacing -1");
    write_text("zerosp.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                              "spacings: 1 0 1\nencoding: raw\n\n");
    write_bytes("zerosp.nrrd", "ab", filler, 8);
    expect_fail("zerosp.nrrd", "cannot read"); /* teem itself refuses a zero spacing */
    write_text("zerodir.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\n"
                               "space directions: (1,0,0) (0,1,0) (0,0,0)\nencoding: raw\n\n");
    write_bytes("zerodir.nrrd", "ab", filler, 8);
    expect_fail("zerodir.nrrd", "axis 2: spacing 0 (from space directions)");
    write_text("bigdir.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: RAS\n"
                              "space directions: (1e300,1e300,0) (0,1,0) (0,0,1)\n"
                              "encoding: raw\n\n");
    write_bytes("bigdir.nrrd", "ab", filler, 8);
    expect_fail("bigdir.nrrd", "axis 0: spacing inf");

    /* Sample values. */
    uint8_t buf[8 * 8];
    for (int i = 0; i < 8; i++) vf_put(buf + 4 * i, SIO_F32, i == 5 ? NAN : i, 0);
    write_text("nan.nrrd", "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
                           "endian: little\n\n");
    write_bytes("nan.nrrd", "ab", buf, 32);
    expect_fail("nan.nrrd", "sample (1, 0, 1)");
    for (int i = 0; i < 8; i++) vf_put(buf + 8 * i, SIO_F64, i == 6 ? INFINITY : i, 1);
    write_text("inf64.nrrd", "NRRD0004\ntype: double\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
                             "endian: big\n\n");
    write_bytes("inf64.nrrd", "ab", buf, 64);
    expect_fail("inf64.nrrd", "sample (0, 1, 1)");
    for (int i = 0; i < 8; i++) vf_put(buf + 8 * i, SIO_F64, i == 3 ? -1e300 : i, 0);
    write_text("range64.nrrd", "NRRD0004\ntype: double\ndimension: 3\nsizes: 2 2 2\n"
                               "encoding: raw\nendian: little\n\n");
    write_bytes("range64.nrrd", "ab", buf, 64);
    expect_fail("range64.nrrd", "outside the f32 range");

    /* Types a volume cannot hold. */
    write_text("block.nrrd", "NRRD0004\ntype: block\nblock size: 3\ndimension: 3\n"
                             "sizes: 2 2 2\nencoding: raw\nendian: little\n\n");
    write_bytes("block.nrrd", "ab", filler, 24);
    expect_fail("block.nrrd", "not supported");

    /* Not NRRD, or broken NRRD. */
    expect_fail("missing.nrrd", "cannot open");
    write_text("garbage.nrrd", "hello, world\nthis is not a volume\n");
    expect_fail("garbage.nrrd", "not a NRRD file");
    write_text("numbers.nrrd", "1 2 3\n4 5 6\n"); /* teem would read this as a 2-D text file */
    expect_fail("numbers.nrrd", "not a NRRD file");
    write_text("empty.nrrd", "");
    expect_fail("empty.nrrd", "not a NRRD file");
    write_bytes("binary.nrrd", "wb", filler, sizeof filler);
    expect_fail("binary.nrrd", "not a NRRD file");
    write_text("badfield.nrrd", "NRRD0004\nthis is not a field\n\n");
    expect_fail("badfield.nrrd", "cannot read");
    write_text("badmagic.nrrd", "NRRD9999\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                                "encoding: raw\n\n");
    expect_fail("badmagic.nrrd", "not a NRRD file");
    write_text("nosizes.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nencoding: raw\n\n");
    expect_fail("nosizes.nrrd", "cannot read");
    write_text("badsizes.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 -2 2\n"
                                "encoding: raw\n\n");
    expect_fail("badsizes.nrrd", "cannot read");
    write_text("noendian.nrrd", "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\n"
                                "encoding: raw\n\n");
    write_bytes("noendian.nrrd", "ab", filler, 32);
    expect_fail("noendian.nrrd", "cannot read");
    write_text("nodata.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                              "encoding: raw\ndata file: nowhere.raw\n");
    expect_fail("nodata.nhdr", "cannot read");
    write_text("headeronly.nrrd", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                                  "encoding: raw\n");
    expect_fail("headeronly.nrrd", "cannot read");

    /* A directory. */
    char d[256];
    path_in(d, "adir.nrrd");
    CHECK(mkdir(d, 0700) == 0, "mkdir %s", d);
    expect_fail("adir.nrrd", NULL);
    rmdir(d);

    char err[256] = "";
    CHECK(nrrd_load("", NULL, err) == NULL && err[0], "empty path");
    err[0] = '\0';
    CHECK(nrrd_load(NULL, NULL, err) == NULL && err[0], "NULL path");
}

/* ---- threads: biff is global, nrrd_load must not care ---- */

static void test_threads(void) {
    const int n[3] = {67, 45, 23};
    vf_check_threads(nrrd_load, "big_i16_be_gz.nrrd", n, "lies.nrrd", "cannot read", 25);
}

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray_nrrd_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_good();
    test_ascii();
    test_skips_and_fallbacks();
    test_bad();
    test_threads();
    tmpdir_remove_made();
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
