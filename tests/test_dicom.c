/* test_dicom.c - dicom_load against series this test writes itself with tests/dicom_write.h (a
 * hand-written encoder, independent of dcmtk) into a mkdtemp directory, one subdirectory per
 * series, all removed at the end. Checks that every syntax (explicit/implicit little endian,
 * explicit big endian, RLE, JPEG lossless), bit depth and signedness loads to the samples
 * written; that slices are ordered by position along the normal whatever the file names,
 * including a tilted orientation where sorting by z would be wrong; spacing; the rescale and
 * the type it leads to; every refused series gives NULL and a message naming the file and the
 * problem; the probe; progress; and two loads at once. */
#include "../core/dicom_load.h"
#include "../core/load.h"
#include "check.h"
#include "dicom_write.h"

#include <errno.h>
#include <ftw.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "tmpdir.h"

/* ---- scratch directories ---- */

/* tmpdir/name, created (a series directory). */
static const char *series_dir(const char *name) {
    static char p[8][256];
    static int next;
    char *out = p[next++ % 8];
    path_in(out, name);
    CHECK(mkdir(out, 0700) == 0 || errno == EEXIST, "mkdir %s", out);
    return out;
}

static void file_in(char out[512], const char *dir, const char *name) {
    snprintf(out, 512, "%s/%s", dir, name);
}

static void write_text_file(const char *dir, const char *name, const char *text) {
    char p[512];
    file_in(p, dir, name);
    FILE *f = fopen(p, "wb");
    CHECK(f != NULL, "create %s", p);
    if (!f) return;
    fputs(text, f);
    fclose(f);
}

static int rm_one(const char *p, const struct stat *st, int flag, struct FTW *ftw) {
    (void)st, (void)flag, (void)ftw;
    return remove(p);
}

static long long file_size(const char *p) {
    struct stat st;
    return stat(p, &st) == 0 ? (long long)st.st_size : -1;
}

/* ---- volumes ---- */

/* A volume with a spread of values in the type's range (both extremes included) or in
 * [lo, hi] when lo < hi; f32 gets lo + step * integer. */
static vol *make_vol(int nx, int ny, int nz, vol_type t, double lo, double hi, double step) {
    char err[256];
    vol *v = vol_new(nx, ny, nz, t, 0.7, 0.6, 1.25, err);
    CHECK(v != NULL, "vol_new: %s", err);
    if (!v) return NULL;
    if (lo >= hi) {
        lo = t == VOL_U8 ? 0 : t == VOL_U16 ? 0 : -32768;
        hi = t == VOL_U8 ? 255 : t == VOL_U16 ? 65535 : 32767;
    }
    size_t n = (size_t)nx * ny * nz;
    uint64_t span = (uint64_t)((hi - lo) / (step > 0 ? step : 1)) + 1;
    for (size_t i = 0; i < n; i++) {
        uint64_t h = (uint64_t)i * 2654435761u + 12345;
        uint64_t q = i == 0 ? 0 : i == 1 ? span - 1 : h % span;
        if (i % 11 == 5) q = (i / 11) % span; /* some runs of near values for RLE */
        double x = lo + (double)q * (step > 0 ? step : 1);
        vol_set(v, i, (double)x);
    }
    return v;
}

/* Loaded volume w against the original v: dims, type, spacing, every sample, range. */
static void check_loaded(const char *what, const vol *w, const vol *v, vol_type want_type,
                         const double sp[3]) {
    CHECK(w->nx == v->nx && w->ny == v->ny && w->nz == v->nz, "%s: dims %dx%dx%d, want %dx%dx%d",
          what, w->nx, w->ny, w->nz, v->nx, v->ny, v->nz);
    CHECK(w->type == want_type, "%s: type %s, want %s", what, vol_type_name(w->type),
          vol_type_name(want_type));
    CHECK_NEAR(w->sx, sp[0], 1e-9, what);
    CHECK_NEAR(w->sy, sp[1], 1e-9, what);
    CHECK_NEAR(w->sz, sp[2], 1e-9, what);
    CHECK(w->bricks.min != NULL, "%s: not finished", what);
    if (w->nx != v->nx || w->ny != v->ny || w->nz != v->nz) return;
    size_t n = (size_t)v->nx * v->ny * v->nz, bad = 0, first = 0;
    float lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < n; i++) {
        float a = vol_at(w, i), b = vol_at(v, i);
        if (a != b && bad++ == 0) first = i;
        if (b < lo) lo = b;
        if (b > hi) hi = b;
    }
    CHECK(bad == 0, "%s: %zu of %zu samples differ, first #%zu (%zu,%zu,%zu): %g vs %g", what, bad,
          n, first, first % v->nx, first / v->nx % v->ny, first / ((size_t)v->nx * v->ny),
          (double)vol_at(w, first), (double)vol_at(v, first));
    CHECK(w->vmin == lo && w->vmax == hi, "%s: range [%g, %g], want [%g, %g]", what, w->vmin,
          w->vmax, lo, hi);
}

static const double default_sp[3] = {0.7, 0.6, 1.25};

/* Writes v into a new directory `name` with o, loads it, checks against v. */
static void roundtrip(const char *name, const vol *v, const dw_opts *o, vol_type want,
                      const double sp[3]) {
    const char *dir = series_dir(name);
    char err[256] = "";
    CHECK(dw_write_series(dir, v, o, err) == 0, "%s: write: %s", name, err);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w != NULL, "%s: %s", name, err);
    if (w) check_loaded(name, w, v, want, sp ? sp : default_sp);
    vol_free(w);
}

/* ---- good series ---- */

static void test_syntaxes(void) {
    const vol_type types[] = {VOL_U8, VOL_U16, VOL_I16};
    for (int sx = DW_EXPLICIT_LE; sx <= DW_JPEG_LOSSLESS; sx++)
        for (int t = 0; t < 3; t++) {
            vol *v = make_vol(7, 5, 4, types[t], 0, 0, 1); /* odd plane: odd 8-bit length */
            if (!v) continue;
            dw_opts o;
            memset(&o, 0, sizeof o);
            o.syntax = (dw_syntax)sx;
            o.is_signed = types[t] == VOL_I16;
            char name[64];
            snprintf(name, sizeof name, "%s-%s", dw_syntax_name[sx], vol_type_name(types[t]));
            roundtrip(name, v, &o, types[t], NULL);
            vol_free(v);
        }
    /* Long rows with long runs: RLE runs and literals split at 128, JPEG differences of every
     * category up to 16 (0 -> 65535 jumps). */
    vol *v = make_vol(300, 6, 3, VOL_U16, 0, 0, 1);
    if (v) {
        uint16_t *d = v->data;
        for (size_t i = 0; i < 300 * 6 * 3; i++)
            if ((i / 150) % 2 == 0) d[i] = (uint16_t)((i / 150) * 1000);
        for (int sx = DW_EXPLICIT_LE; sx <= DW_JPEG_LOSSLESS; sx++) {
            dw_opts o;
            memset(&o, 0, sizeof o);
            o.syntax = (dw_syntax)sx;
            char name[64];
            snprintf(name, sizeof name, "runs-%s", dw_syntax_name[sx]);
            roundtrip(name, v, &o, VOL_U16, NULL);
        }
        vol_free(v);
    }
}

/* BitsStored 12 signed and unsigned, with junk in the bits that are not stored, and the stored
 * bits high in the word (HighBit 15). */
static void test_bits_stored(void) {
    vol *s12 = make_vol(6, 5, 3, VOL_I16, -2048, 2047, 1);
    vol *u12 = make_vol(6, 5, 3, VOL_U16, 0, 4095, 1);
    if (!s12 || !u12) goto out;
    for (int sx = DW_EXPLICIT_LE; sx <= DW_JPEG_LOSSLESS; sx++) {
        dw_opts o;
        memset(&o, 0, sizeof o);
        o.syntax = (dw_syntax)sx;
        o.bits_stored = 12;
        o.is_signed = 1;
        o.high_junk = sx == DW_JPEG_LOSSLESS ? 0 : 0xa000; /* JPEG codes only the 12 bits */
        char name[64];
        snprintf(name, sizeof name, "s12-%s", dw_syntax_name[sx]);
        roundtrip(name, s12, &o, VOL_I16, NULL);

        if (sx == DW_JPEG_LOSSLESS) continue; /* JPEG's precision is the low bits */
        memset(&o, 0, sizeof o);
        o.syntax = (dw_syntax)sx;
        o.bits_stored = 12;
        o.high_bit = 15;
        o.high_junk = 0x000b;
        snprintf(name, sizeof name, "u12hi-%s", dw_syntax_name[sx]);
        roundtrip(name, u12, &o, VOL_U16, NULL);

        o.is_signed = 1; /* the same bits read as signed: the top stored bit is the sign */
        o.high_junk = 0;
        snprintf(name, sizeof name, "s12hi-%s", dw_syntax_name[sx]);
        vol *sh = make_vol(6, 5, 3, VOL_I16, -2048, 2047, 1);
        if (sh) roundtrip(name, sh, &o, VOL_I16, NULL);
        vol_free(sh);
    }
    /* 8-bit signed widens to i16. */
    vol *s8 = make_vol(5, 4, 3, VOL_I16, -128, 127, 1);
    if (s8) {
        dw_opts o;
        memset(&o, 0, sizeof o);
        o.bits_stored = 8;
        o.is_signed = 1;
        /* dw_write_series uses 16-bit words for an i16 volume; write 8-bit slices by hand. */
        const char *dir = series_dir("s8");
        size_t plane = 20;
        int32_t st[20];
        char err[256] = "";
        for (int k = 0; k < 3; k++) {
            for (size_t i = 0; i < plane; i++) st[i] = (int32_t)vol_at(s8, k * plane + i);
            dw_slice s;
            memset(&s, 0, sizeof s);
            s.syntax = k == 1 ? DW_EXPLICIT_BE : DW_IMPLICIT_LE;
            s.rows = 4, s.cols = 5, s.bits_allocated = 8, s.is_signed = 1, s.stored = st;
            s.series_uid = "1.2.3.8";
            s.has_position = s.has_orientation = 1;
            s.position[2] = k * 1.25;
            s.orientation[0] = s.orientation[4] = 1;
            s.has_spacing = 1, s.spacing[0] = 0.6, s.spacing[1] = 0.7;
            char p[512], name[32];
            snprintf(name, sizeof name, "x%d.dcm", 2 - k);
            file_in(p, dir, name);
            CHECK(dw_write_slice(p, &s, err) == 0, "s8: %s", err);
        }
        vol *w = dicom_load(dir, NULL, err);
        CHECK(w != NULL, "s8: %s", err);
        if (w) check_loaded("s8", w, s8, VOL_I16, default_sp);
        vol_free(w);
    }
    vol_free(s8);
out:
    vol_free(s12);
    vol_free(u12);
}

/* File names (and InstanceNumbers) that do not follow positions. */
static void test_order(void) {
    enum { NZ = 9 };
    vol *v = make_vol(4, 3, NZ, VOL_I16, -500, 500, 1);
    if (!v) return;
    int shuffled[NZ] = {4, 0, 7, 2, 8, 1, 5, 3, 6}, reversed[NZ];
    for (int k = 0; k < NZ; k++) reversed[k] = NZ - 1 - k;
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.file_of = shuffled;
    o.origin[0] = -12.5, o.origin[1] = 40, o.origin[2] = -300;
    roundtrip("shuffled", v, &o, VOL_I16, NULL);
    o.file_of = reversed; /* the first file is the highest slice: positions descend by name */
    o.syntax = DW_IMPLICIT_LE;
    roundtrip("descending", v, &o, VOL_I16, NULL);

    /* Tilted: row (1,0,0), column (0,-0.5,0.866): normal (0,-0.866,-0.5), so z falls as the
     * slices go up along the normal and sorting by z alone would reverse them. */
    o.row[0] = 1;
    o.col[1] = -0.5, o.col[2] = 0.86602540378443865;
    o.file_of = shuffled;
    o.syntax = DW_EXPLICIT_BE;
    roundtrip("tilted", v, &o, VOL_I16, NULL);

    /* Fully oblique, origin far from 0. */
    double a = 0.3, b = -0.7;
    memset(o.row, 0, sizeof o.row), memset(o.col, 0, sizeof o.col);
    o.row[0] = cos(a), o.row[1] = sin(a);
    o.col[0] = -sin(a) * cos(b), o.col[1] = cos(a) * cos(b), o.col[2] = sin(b);
    o.origin[0] = 1234.5, o.origin[1] = -987.25, o.origin[2] = 555;
    o.file_of = reversed;
    roundtrip("oblique", v, &o, VOL_I16, NULL);
    vol_free(v);
}

/* Spacing: PixelSpacing row\column to y and x; z from positions, or the fallbacks. */
static void test_spacing(void) {
    char err[256];
    vol *v = vol_new(5, 4, 3, VOL_U8, 0.3, 2.5, 0.8, err);
    CHECK(v != NULL, "%s", err);
    if (!v) return;
    for (size_t i = 0; i < 60; i++) ((uint8_t *)v->data)[i] = (uint8_t)(i * 4);
    const double sp[3] = {0.3, 2.5, 0.8};
    roundtrip("spacing", v, NULL, VOL_U8, sp);

    /* No position or orientation: InstanceNumber orders, z spacing from SpacingBetweenSlices,
     * else SliceThickness, else 1; no PixelSpacing: 1. */
    const double between[3] = {2.0, 0, 0}, thick[3] = {3.0, 3.0, 0};
    const double want_z[3] = {2.0, 3.0, 1.0};
    for (int c = 0; c < 3; c++) {
        char name[32];
        snprintf(name, sizeof name, "inst%d", c);
        const char *dir = series_dir(name);
        int32_t st[20];
        for (int k = 0; k < 3; k++) {
            int file = (k * 2 + 1) % 3; /* names out of order */
            for (int i = 0; i < 20; i++) st[i] = ((uint8_t *)v->data)[k * 20 + i];
            dw_slice s;
            memset(&s, 0, sizeof s);
            s.rows = 4, s.cols = 5, s.bits_allocated = 8, s.stored = st;
            s.series_uid = "1.2.3.4";
            s.has_instance = 1, s.instance = 10 + 5 * k; /* gaps in numbering are fine */
            s.between = between[c], s.thickness = thick[c];
            char p[512], f[32];
            snprintf(f, sizeof f, "f%d.dcm", file);
            file_in(p, dir, f);
            CHECK(dw_write_slice(p, &s, err) == 0, "%s: %s", name, err);
        }
        vol *w = dicom_load(dir, NULL, err);
        CHECK(w != NULL, "%s: %s", name, err);
        const double wsp[3] = {1, 1, want_z[c]};
        if (w) check_loaded(name, w, v, VOL_U8, wsp);
        vol_free(w);
    }
    vol_free(v);
}

/* Rescale and the type it leads to. */
static void test_rescale(void) {
    dw_opts o;
    /* CT: unsigned stored, intercept -1024: i16. */
    vol *ct = make_vol(6, 5, 3, VOL_I16, -1024, 2976, 1);
    if (ct) {
        memset(&o, 0, sizeof o);
        o.slope = 1, o.intercept = -1024;
        roundtrip("ct-u16", ct, &o, VOL_I16, NULL);
        o.syntax = DW_JPEG_LOSSLESS;
        roundtrip("ct-u16-jpeg", ct, &o, VOL_I16, NULL);
    }
    vol_free(ct);
    /* Slope 0.5: f32. */
    vol *half = make_vol(6, 5, 3, VOL_F32, -100, 900, 0.5);
    if (half) {
        memset(&o, 0, sizeof o);
        o.slope = 0.5, o.intercept = -100;
        roundtrip("slope-half", half, &o, VOL_F32, NULL);
        o.syntax = DW_RLE;
        roundtrip("slope-half-rle", half, &o, VOL_F32, NULL);
    }
    vol_free(half);
    /* Unsigned 16-bit range with intercept -1024 fits neither i16 nor u16: f32, not clipped. */
    vol *wide = make_vol(6, 5, 3, VOL_F32, -1024, 64511, 1);
    if (wide) {
        memset(&o, 0, sizeof o);
        o.slope = 1, o.intercept = -1024;
        roundtrip("wide-f32", wide, &o, VOL_F32, NULL);
    }
    vol_free(wide);
    /* Signed stored + 32768 fits u16 only. */
    vol *up = make_vol(6, 5, 3, VOL_U16, 0, 65535, 1);
    if (up) {
        memset(&o, 0, sizeof o);
        o.slope = 1, o.intercept = 32768, o.is_signed = 1;
        roundtrip("signed-to-u16", up, &o, VOL_U16, NULL);
    }
    vol_free(up);
    /* An identity rescale written out keeps u8. */
    vol *u8 = make_vol(6, 5, 3, VOL_U8, 0, 0, 1);
    if (u8) {
        memset(&o, 0, sizeof o);
        o.slope = 1, o.intercept = 0;
        roundtrip("identity-u8", u8, &o, VOL_U8, NULL);
    }
    vol_free(u8);

    /* Per-slice rescale: slope and intercept differ by slice. */
    struct {
        const char *name;
        double slope[3], inter[3];
        vol_type want;
    } cases[] = {{"per-slice-f32", {1, 2, 0.25}, {0, -5, 3.5}, VOL_F32},
                 {"per-slice-int", {1, 1, 1}, {0, -1000, 10}, VOL_I16}};
    for (size_t c = 0; c < 2; c++) {
        const char *dir = series_dir(cases[c].name);
        char err[256] = "";
        vol *want = vol_new(5, 4, 3, VOL_F32, 1, 1, 2, err);
        CHECK(want != NULL, "%s", err);
        if (!want) continue;
        int32_t st[20];
        for (int k = 0; k < 3; k++) {
            for (int i = 0; i < 20; i++) {
                st[i] = (k * 37 + i * 13) % 256;
                ((float *)want->data)[k * 20 + i] =
                    (float)(st[i] * cases[c].slope[k] + cases[c].inter[k]);
            }
            dw_slice s;
            memset(&s, 0, sizeof s);
            s.rows = 4, s.cols = 5, s.bits_allocated = 8, s.stored = st;
            s.series_uid = "1.2.3.5";
            s.has_position = s.has_orientation = 1;
            s.position[2] = 2.0 * k;
            s.orientation[0] = s.orientation[4] = 1;
            s.has_rescale = 1, s.slope = cases[c].slope[k], s.intercept = cases[c].inter[k];
            char p[512], f[32];
            snprintf(f, sizeof f, "r%d.dcm", k);
            file_in(p, dir, f);
            CHECK(dw_write_slice(p, &s, err) == 0, "%s", err);
        }
        vol *w = dicom_load(dir, NULL, err);
        CHECK(w != NULL, "%s: %s", cases[c].name, err);
        const double sp[3] = {1, 1, 2};
        if (w) check_loaded(cases[c].name, w, want, cases[c].want, sp);
        vol_free(w);
        vol_free(want);
    }
}

/* ---- what the directory may hold besides the series ---- */

static void test_directory(void) {
    vol *v = make_vol(4, 3, 3, VOL_U8, 0, 0, 1);
    if (!v) return;
    const char *dir = series_dir("extras");
    char err[256] = "";
    CHECK(dw_write_series(dir, v, NULL, err) == 0, "%s", err);
    write_text_file(dir, "README", "not DICOM\n");
    write_text_file(dir, "short", "DICM");
    /* Another series, hidden and in a subdirectory: neither is read. */
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.series_uid = "9.9.9";
    o.prefix = ".hidden";
    CHECK(dw_write_series(dir, v, &o, err) == 0, "%s", err);
    char sub[512];
    file_in(sub, dir, "sub");
    CHECK(mkdir(sub, 0700) == 0, "mkdir %s", sub);
    o.prefix = "im";
    CHECK(dw_write_series(sub, v, &o, err) == 0, "%s", err);
    /* A link inside the directory to its README is fine (not DICOM, skipped). */
    char l[512];
    file_in(l, dir, "readme-link");
    CHECK(symlink("README", l) == 0, "symlink %s", l);

    vol_progress p;
    vol_progress_reset(&p);
    vol *w = dicom_load(dir, &p, err);
    CHECK(w != NULL, "extras: %s", err);
    if (w) check_loaded("extras", w, v, VOL_U8, default_sp);
    vol_free(w);
    long long sum = 0;
    for (int k = 0; k < 3; k++) {
        char f[512], n[32];
        snprintf(n, sizeof n, "im%04d.dcm", k);
        file_in(f, dir, n);
        sum += file_size(f);
    }
    CHECK(p.total == (uint64_t)sum && p.done == (uint64_t)sum,
          "progress total %llu done %llu, want both %lld (the three slice files)",
          (unsigned long long)p.total, (unsigned long long)p.done, sum);

    CHECK(dicom_dir_probe(dir) == 1, "probe extras");
    const char *none = series_dir("no-dicom");
    write_text_file(none, "README", "nothing here\n");
    CHECK(dicom_dir_probe(none) == 0, "probe of a directory without DICOM files");
    w = dicom_load(none, NULL, err);
    CHECK(!w && strstr(err, "no-dicom") && strstr(err, "0 DICOM files"), "no DICOM: %s", err);
    vol_free(w);
    const char *hidden = series_dir("only-hidden");
    o.prefix = ".x";
    CHECK(dw_write_series(hidden, v, &o, err) == 0, "%s", err);
    CHECK(dicom_dir_probe(hidden) == 0, "probe: hidden files are not DICOM slices");
    const char *nested = series_dir("only-nested");
    char nsub[512];
    file_in(nsub, nested, "deeper");
    CHECK(mkdir(nsub, 0700) == 0, "mkdir");
    CHECK(dw_write_series(nsub, v, NULL, err) == 0, "%s", err);
    CHECK(dicom_dir_probe(nested) == 0, "probe does not recurse");
    char afile[512];
    file_in(afile, dir, "im0000.dcm");
    CHECK(dicom_dir_probe(afile) == 0, "probe of a file");
    CHECK(dicom_dir_probe("/nonexistent/cohray-dicom") == 0, "probe of nothing");
    w = dicom_load("/nonexistent/cohray-dicom", NULL, err);
    CHECK(!w && strstr(err, "/nonexistent/cohray-dicom") && strstr(err, "cannot open"),
          "missing dir: %s", err);
    vol_free(w);

    /* A link to a file outside the directory: refused, and the probe does not read it. */
    const char *out = series_dir("link-out");
    CHECK(dw_write_series(out, v, NULL, err) == 0, "%s", err);
    char target[512], link[512];
    file_in(target, dir, "im0000.dcm");
    file_in(link, out, "im0099.dcm");
    CHECK(symlink(target, link) == 0, "symlink %s", link);
    w = dicom_load(out, NULL, err);
    CHECK(!w && strstr(err, "im0099.dcm") && strstr(err, "outside"), "link out: %s", err);
    vol_free(w);
    const char *only_link = series_dir("only-link-out");
    file_in(link, only_link, "a.dcm");
    CHECK(symlink(target, link) == 0, "symlink %s", link);
    CHECK(dicom_dir_probe(only_link) == 0, "probe: a link out of the directory is not read");
    vol_free(v);
}

/* ---- refused series ---- */

/* A plain slice k of a 5x4 u8 series in explicit LE. */
static int32_t plain_px[64 * 64];
static dw_slice plain(int k) {
    for (int i = 0; i < 64 * 64; i++) plain_px[i] = (i * 7 + 3) % 256;
    dw_slice s;
    memset(&s, 0, sizeof s);
    s.rows = 4, s.cols = 5, s.bits_allocated = 8, s.stored = plain_px;
    s.series_uid = "1.2.3.6";
    s.has_instance = 1, s.instance = k + 1;
    s.has_position = s.has_orientation = 1;
    s.position[0] = 1, s.position[1] = 2, s.position[2] = 1.5 * k;
    s.orientation[0] = s.orientation[4] = 1;
    s.has_spacing = 1, s.spacing[0] = s.spacing[1] = 0.5;
    return s;
}

static void put_slice(const char *dir, int k, const dw_slice *s) {
    char p[512], f[32], err[256];
    snprintf(f, sizeof f, "s%02d.dcm", k);
    file_in(p, dir, f);
    CHECK(dw_write_slice(p, s, err) == 0, "%s", err);
}

/* Loads dir, which must fail with an error naming `file` (NULL: the directory) and holding
 * `phrase`. */
static void expect_fail(const char *name, const char *dir, const char *file, const char *phrase) {
    char err[256] = "";
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w == NULL, "%s: loaded, but should fail", name);
    vol_free(w);
    const char *who = file ? file : strrchr(dir, '/') + 1;
    CHECK(strstr(err, who) != NULL, "%s: error does not name %s: %s", name, who, err);
    CHECK(strstr(err, phrase) != NULL, "%s: error lacks \"%s\": %s", name, phrase, err);
}

/* Three plain slices with slice `bad` replaced by what `edit` makes of it. */
typedef void (*edit_fn)(dw_slice *s);
static void bad_series(const char *name, int bad, edit_fn edit, const char *phrase, int names) {
    const char *dir = series_dir(name);
    for (int k = 0; k < 3; k++) {
        dw_slice s = plain(k);
        if (k == bad) edit(&s);
        put_slice(dir, k, &s);
    }
    char f[32];
    snprintf(f, sizeof f, "s%02d.dcm", bad);
    expect_fail(name, dir, names ? f : NULL, phrase);
}

static void e_size(dw_slice *s) {
    s->rows = 5, s->cols = 6;
}
static void e_spp(dw_slice *s) {
    s->samples_per_pixel = 3;
}
static void e_bits32(dw_slice *s) {
    s->bits_allocated = 32;
}
static void e_bits12(dw_slice *s) {
    s->bits_allocated = 12;
}
static void e_stored(dw_slice *s) {
    s->bits_stored = 9;
}
static void e_high(dw_slice *s) {
    s->bits_allocated = 16, s->bits_stored = 12, s->high_bit = 10;
}
static void e_rep(dw_slice *s) {
    s->is_signed = 2;
}
static void e_short(dw_slice *s) {
    s->pixel_bytes_cut = 7;
}
static void e_nopix(dw_slice *s) {
    s->no_pixel_data = 1;
}
static void e_norows(dw_slice *s) {
    s->rows = 1;
}
static void e_series(dw_slice *s) {
    s->series_uid = "1.2.3.99";
}
static void e_noseries(dw_slice *s) {
    s->series_uid = NULL;
}
static void e_dup(dw_slice *s) {
    s->position[2] = 0;
}
static void e_gap(dw_slice *s) {
    s->position[2] = 4.5;
} /* 0, 1.5, 4.5 */
static void e_orient(dw_slice *s) {
    s->orientation[0] = 0.98, s->orientation[1] = 0.198997;
}
static void e_frames(dw_slice *s) {
    s->frames = 2;
}
static void e_slope0(dw_slice *s) {
    s->has_rescale = 1, s->slope = 0;
}
static void e_spacing(dw_slice *s) {
    s->spacing[0] = 0.6;
}
static void e_nospacing(dw_slice *s) {
    s->has_spacing = 0;
}
static void e_j2k(dw_slice *s) {
    s->syntax = DW_RLE, s->xfer_uid = "1.2.840.10008.1.2.4.90";
}
static void e_badjpeg(dw_slice *s) {
    s->syntax = DW_RLE, s->xfer_uid = "1.2.840.10008.1.2.4.70";
}
static void e_badrle(dw_slice *s) {
    s->syntax = DW_JPEG_LOSSLESS, s->xfer_uid = "1.2.840.10008.1.2.5";
}
static void e_nogeom_noinst(dw_slice *s) {
    s->has_position = 0, s->has_instance = 0;
}

static void test_errors(void) {
    bad_series("e-size", 2, e_size, "6 x 5", 1);
    bad_series("e-size", 2, e_size, "5 x 4", 1);
    bad_series("e-spp", 1, e_spp, "SamplesPerPixel is 3", 1);
    bad_series("e-bits32", 0, e_bits32, "BitsAllocated is 32", 1);
    bad_series("e-bits12", 1, e_bits12, "BitsAllocated is 12", 1);
    bad_series("e-stored", 1, e_stored, "BitsStored is 9", 1);
    bad_series("e-high", 1, e_high, "HighBit is 10", 1);
    bad_series("e-rep", 1, e_rep, "PixelRepresentation is 2", 1);
    bad_series("e-short", 2, e_short, "PixelData holds 14 bytes", 1);
    bad_series("e-nopix", 1, e_nopix, "no PixelData", 1);
    bad_series("e-rows", 1, e_norows, "each must be 2..", 1);
    bad_series("e-series", 1, e_series, "holds 2 series", 0);
    bad_series("e-series", 1, e_series, "directory of its own", 0);
    bad_series("e-noseries", 2, e_noseries, "2 series", 0);
    bad_series("e-dup", 1, e_dup, "duplicate", 0);
    bad_series("e-dup", 1, e_dup, "s00.dcm", 0);
    bad_series("e-gap", 2, e_gap, "not evenly spaced", 0);
    bad_series("e-gap", 2, e_gap, "s01.dcm to s02.dcm is 3 apart", 0);
    bad_series("e-orient", 1, e_orient, "one orientation", 1);
    bad_series("e-frames", 0, e_frames, "NumberOfFrames is 2", 1);
    bad_series("e-slope0", 1, e_slope0, "RescaleSlope is 0", 1);
    bad_series("e-spacing", 1, e_spacing, "PixelSpacing", 1);
    bad_series("e-nospacing", 2, e_nospacing, "PixelSpacing (absent)", 1);
    bad_series("e-j2k", 1, e_j2k, "1.2.840.10008.1.2.4.90", 1);
    bad_series("e-badjpeg", 1, e_badjpeg, "cannot decode", 1);
    bad_series("e-badrle", 2, e_badrle, "cannot decode", 1);
    bad_series("e-order", 1, e_nogeom_noinst, "cannot order", 1);

    /* Instance numbers as the fallback order: equal ones are duplicates. */
    const char *dir = series_dir("e-dup-inst");
    for (int k = 0; k < 3; k++) {
        dw_slice s = plain(k);
        s.has_position = 0;
        s.instance = k == 2 ? 1 : k + 1;
        put_slice(dir, k, &s);
    }
    expect_fail("e-dup-inst", dir, NULL, "same InstanceNumber");

    /* A TEM marker (FF 01) before the JPEG frame header: dcmtk 3.6.7's precision scan never
     * moves past one (found by fuzz_dicom), so the loader refuses it before dcmtk decodes. */
    dir = series_dir("e-tem");
    for (int k = 0; k < 2; k++) {
        dw_slice t = plain(k);
        t.syntax = DW_JPEG_LOSSLESS;
        uint8_t *b;
        size_t len;
        char err[256], f[32], p[512];
        CHECK(dw_slice_bytes(&t, &b, &len, err) == 0, "%s", err);
        size_t at = 0;
        while (at + 3 < len && !(b[at] == 0xff && b[at + 1] == 0xd8 && b[at + 2] == 0xff)) at++;
        CHECK(at + 3 < len, "e-tem: the JPEG stream's SOI was found");
        if (k == 1 && at + 3 < len) b[at + 3] = 0x01; /* the marker after SOI becomes TEM */
        snprintf(f, sizeof f, "s%02d.dcm", k);
        file_in(p, dir, f);
        CHECK(dw_write_bytes(p, b, len, err) == 0, "%s", err);
        free(b);
    }
    expect_fail("e-tem", dir, NULL, "TEM marker");

    /* One slice. */
    dir = series_dir("e-one");
    dw_slice s = plain(0);
    put_slice(dir, 0, &s);
    expect_fail("e-one", dir, NULL, "at least 2 slices");

    /* More files than a volume has slices: refused while scanning, before any is parsed. */
    dir = series_dir("e-too-many");
    {
        uint8_t *b;
        size_t len;
        char err[256];
        dw_slice t = plain(0);
        CHECK(dw_slice_bytes(&t, &b, &len, err) == 0, "%s", err);
        int ok = 1;
        for (int k = 0; k <= VOL_MAX_DIM && ok; k++) {
            char p[512], f[32];
            snprintf(f, sizeof f, "m%05d.dcm", k);
            file_in(p, dir, f);
            ok = dw_write_bytes(p, b, len, err) == 0;
        }
        CHECK(ok, "e-too-many: %s", err);
        free(b);
        expect_fail("e-too-many", dir, NULL, "more than 16384 DICOM files");
    }

    /* Truncated files: inside PixelData, inside the header, right after the magic. */
    const size_t cuts[] = {0, 150, 200, 0};
    const char *what[] = {"pixels", "header", "meta", NULL};
    for (int c = 0; what[c]; c++) {
        char name[32];
        snprintf(name, sizeof name, "e-trunc-%s", what[c]);
        dir = series_dir(name);
        for (int k = 0; k < 3; k++) {
            dw_slice t = plain(k);
            if (k != 1) {
                put_slice(dir, k, &t);
                continue;
            }
            t.syntax = c == 0 ? DW_EXPLICIT_BE : DW_EXPLICIT_LE;
            uint8_t *b;
            size_t len;
            char err[256];
            CHECK(dw_slice_bytes(&t, &b, &len, err) == 0, "%s", err);
            size_t keep = cuts[c] ? cuts[c] : len - 9;
            if (c == 2) keep = 140;
            char p[512];
            file_in(p, dir, "s01.dcm");
            CHECK(dw_write_bytes(p, b, keep < len ? keep : len, err) == 0, "%s", err);
            free(b);
        }
        expect_fail(name, dir, "s01.dcm", c == 0 ? "truncated" : "");
    }
}

/* ---- two loads at once ---- */

typedef struct {
    const char *dir;
    const vol *want;
    int ok;
} job;

static void *load_job(void *arg) {
    job *j = arg;
    j->ok = 1;
    for (int i = 0; i < 4; i++) {
        char err[256];
        vol *w = dicom_load(j->dir, NULL, err);
        if (!w || w->bytes != j->want->bytes || memcmp(w->data, j->want->data, w->bytes) != 0)
            j->ok = 0;
        vol_free(w);
    }
    return NULL;
}

static void test_threads(void) {
    vol *a = make_vol(40, 30, 6, VOL_I16, 0, 0, 1), *b = make_vol(33, 20, 5, VOL_U8, 0, 0, 1);
    if (a && b) {
        dw_opts o;
        memset(&o, 0, sizeof o);
        o.syntax = DW_JPEG_LOSSLESS;
        o.is_signed = 1;
        const char *da = series_dir("thread-a"), *db = series_dir("thread-b");
        char err[256];
        CHECK(dw_write_series(da, a, &o, err) == 0, "%s", err);
        o.syntax = DW_RLE;
        o.is_signed = 0;
        CHECK(dw_write_series(db, b, &o, err) == 0, "%s", err);
        job ja = {da, a, 0}, jb = {db, b, 0};
        pthread_t ta, tb;
        CHECK(pthread_create(&ta, NULL, load_job, &ja) == 0, "thread");
        CHECK(pthread_create(&tb, NULL, load_job, &jb) == 0, "thread");
        pthread_join(ta, NULL);
        pthread_join(tb, NULL);
        CHECK(ja.ok && jb.ok, "parallel loads: a %d, b %d", ja.ok, jb.ok);
    }
    vol_free(a);
    vol_free(b);
}

/* ---- series as scanners write them ---- */

/* The warning of w holding `part`, or NULL. */
static const char *warning_with(const vol *w, const char *part) {
    for (int i = 0; i < w->nwarn; i++)
        if (strstr(w->warn[i], part)) return w->warn[i];
    return NULL;
}

/* A 6 x 5 x nz u8 volume with values (i * 7 + j * 3 + k * 11) % 256. */
static vol *small_vol(int nz, double sz) {
    char err[256];
    vol *v = vol_new(6, 5, nz, VOL_U8, 0.5, 0.75, sz, err);
    CHECK(v != NULL, "%s", err);
    if (!v) return NULL;
    for (int k = 0; k < nz; k++)
        for (int j = 0; j < 5; j++)
            for (int i = 0; i < 6; i++)
                vol_set(v, vol_index(v, i, j, k), (i * 7 + j * 3 + k * 11) % 256);
    return v;
}

/* Slice positions with rounding jitter (the MR series: four decimals, gaps
 * alternating 7.07088 and 6.97178): loaded on the least-squares grid, with a warning. */
static void test_jitter(void) {
    enum { N = 20 };
    vol *v = small_vol(N, 7.0);
    if (!v) return;
    double pos[N][3], z = -60.0;
    for (int k = 0; k < N; k++) {
        pos[k][0] = -10, pos[k][1] = 20;
        pos[k][2] = floor(z * 1e4 + 0.5) / 1e4; /* four decimals, as written */
        z += k % 2 ? 6.97178 : 7.07088;
    }
    /* The least-squares slope, computed here on its own. */
    double kb = (N - 1) / 2.0, zb = 0, sxy = 0, sxx = 0;
    for (int k = 0; k < N; k++) zb += pos[k][2] / N;
    for (int k = 0; k < N; k++) sxy += (k - kb) * (pos[k][2] - zb), sxx += (k - kb) * (k - kb);
    double slope = sxy / sxx;
    const char *dir = series_dir("jitter");
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.pos = (const double(*)[3])pos;
    char err[256] = "";
    CHECK(dw_write_series(dir, v, &o, err) == 0, "%s", err);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w != NULL, "jitter: %s", err);
    if (w) {
        CHECK(fabs(w->sz - slope) < 1e-9, "jitter: spacing %.9g, fitted %.9g", w->sz, slope);
        CHECK(w->bytes == v->bytes && memcmp(w->data, v->data, v->bytes) == 0, "jitter: samples");
        const char *m = warning_with(w, "jitter");
        CHECK(m != NULL, "jitter: no warning (%d warnings)", w->nwarn);
        if (m) CHECK(strstr(m, "1.4%") != NULL, "jitter: warning lacks the 1.4%%: %s", m);
        CHECK(w->orient.known && fabs(w->orient.m[2][2] - slope) < 1e-9 &&
                  fabs(w->orient.origin[2] - (zb - slope * kb)) < 1e-9,
              "jitter: placement z step %g origin %g", w->orient.m[2][2], w->orient.origin[2]);
    }
    vol_free(w);

    /* The same with SpacingBetweenSlices 2 written: the positions win, and it says so. */
    const char *dir2 = series_dir("jitter-between");
    for (int k = 0; k < N; k++) {
        int32_t st[30];
        for (int i = 0; i < 30; i++) st[i] = ((uint8_t *)v->data)[k * 30 + i];
        dw_slice sl;
        memset(&sl, 0, sizeof sl);
        sl.rows = 5, sl.cols = 6, sl.bits_allocated = 8, sl.stored = st;
        sl.series_uid = "1.2.3.40";
        sl.has_instance = 1, sl.instance = k + 1;
        sl.has_position = sl.has_orientation = 1;
        memcpy(sl.position, pos[k], sizeof pos[k]);
        sl.orientation[0] = sl.orientation[4] = 1;
        sl.has_spacing = 1, sl.spacing[0] = 0.75, sl.spacing[1] = 0.5;
        sl.between = 2, sl.thickness = 5;
        char p[512], f[32];
        snprintf(f, sizeof f, "mr%02d.dcm", k);
        file_in(p, dir2, f);
        CHECK(dw_write_slice(p, &sl, err) == 0, "%s", err);
    }
    w = dicom_load(dir2, NULL, err);
    CHECK(w != NULL, "jitter-between: %s", err);
    if (w) {
        CHECK(fabs(w->sz - slope) < 1e-9, "jitter-between: spacing %.9g", w->sz);
        CHECK(warning_with(w, "SpacingBetweenSlices (2)") != NULL, "jitter-between: no warning");
    }
    vol_free(w);
    vol_free(v);
}

/* A missing slice (a gap twice the others): refused naming both files, or resampled. */
static void test_missing_slice(void) {
    vol *v = small_vol(7, 1.25);
    if (!v) return;
    const char *dir = series_dir("missing");
    char err[256] = "";
    CHECK(dw_write_series(dir, v, NULL, err) == 0, "%s", err);
    char gone[512];
    file_in(gone, dir, "im0003.dcm");
    CHECK(unlink(gone) == 0, "unlink %s", gone);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w == NULL, "missing slice: loaded");
    vol_free(w);
    CHECK(strstr(err, "im0002.dcm to im0004.dcm is 2.5 apart") &&
              strstr(err, "usual gap is 1.25") && strstr(err, "resample"),
          "missing slice: %s", err);
    dicom_opts o = {NULL, 1};
    w = dicom_load_opts(dir, &o, NULL, err);
    CHECK(w != NULL, "missing slice, resampled: %s", err);
    if (w) {
        CHECK(w->nz == 7 && w->type == VOL_F32 && fabs(w->sz - 1.25) < 1e-12,
              "resampled: %d slices, %s, %g apart", w->nz, vol_type_name(w->type), w->sz);
        CHECK(warning_with(w, "resampled onto 7 slices") != NULL, "resampled: no warning");
        /* Slices 0..2 and 4..6 as they were, slice 3 halfway between 2 and 4. */
        size_t plane = 30, bad = 0;
        for (int k = 0; k < 7 && w->nz == 7; k++)
            for (size_t i = 0; i < plane; i++) {
                double want = k == 3 ? 0.5 * (vol_at(v, 2 * plane + i) + vol_at(v, 4 * plane + i))
                                     : vol_at(v, (size_t)k * plane + i);
                if (fabs(vol_at(w, (size_t)k * plane + i) - want) > 1e-4) bad++;
            }
        CHECK(bad == 0, "resampled: %zu samples off", bad);
    }
    vol_free(w);
    /* Through vol_load and the catalog's option. */
    vol_load_opts lo = {NULL, NULL, {0, 0, 0}, 1};
    w = vol_load(dir, &lo, err);
    CHECK(w && w->nz == 7, "vol_load resample: %s", w ? "" : err);
    vol_free(w);
    vol_free(v);
}

/* MONOCHROME1: higher stored values are darker; inverted on load within the stored range. */
static void test_monochrome1(void) {
    vol *v = small_vol(3, 1);
    if (!v) return;
    const char *dir = series_dir("mono1");
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.photometric = "MONOCHROME1";
    char err[256] = "";
    CHECK(dw_write_series(dir, v, &o, err) == 0, "%s", err);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w != NULL, "mono1: %s", err);
    if (w) {
        size_t bad = 0;
        for (size_t i = 0; i < 90; i++) bad += vol_at(w, i) != 255 - vol_at(v, i);
        CHECK(bad == 0 && w->type == VOL_U8, "mono1 u8: %zu samples not 255 - v", bad);
        CHECK(warning_with(w, "MONOCHROME1") != NULL, "mono1: no warning");
    }
    vol_free(w);
    /* 12 bits stored in 16, with a rescale: 4095 - v, then slope and intercept. */
    char e2[256];
    vol *u = vol_new(6, 5, 3, VOL_I16, 1, 1, 1, e2);
    for (size_t i = 0; u && i < 90; i++) vol_set(u, i, (double)((i * 97) % 4096) - 1024);
    const char *d2 = series_dir("mono1-12");
    memset(&o, 0, sizeof o);
    o.photometric = "MONOCHROME1";
    o.bits_stored = 12, o.slope = 1, o.intercept = -1024;
    CHECK(u && dw_write_series(d2, u, &o, err) == 0, "%s", err);
    w = dicom_load(d2, NULL, err);
    CHECK(w != NULL, "mono1-12: %s", err);
    size_t bad = 0;
    for (size_t i = 0; w && u && i < 90; i++)
        bad += vol_at(w, i) != 4095 - (vol_at(u, i) + 1024) - 1024;
    CHECK(w && bad == 0, "mono1 12-bit: %zu samples off", bad);
    vol_free(w);
    vol_free(u);
    /* Colour photometrics are refused by name. */
    const char *d3 = series_dir("palette");
    memset(&o, 0, sizeof o);
    o.photometric = "PALETTE COLOR";
    CHECK(dw_write_series(d3, v, &o, err) == 0, "%s", err);
    w = dicom_load(d3, NULL, err);
    CHECK(w == NULL && strstr(err, "PALETTE COLOR") && strstr(err, "im0000.dcm"), "palette: %s",
          err);
    vol_free(w);
    vol_free(v);
}

/* Multi-frame (enhanced) files: per-frame positions, frames in any order, shared or per-frame
 * orientation, an oblique grid, rescale in the functional groups; every syntax the writer has. */
static void test_multiframe(void) {
    char err[256] = "";
    vol *v = vol_new(7, 6, 5, VOL_I16, 0.6, 0.8, 1.1, err);
    CHECK(v != NULL, "%s", err);
    if (!v) return;
    for (size_t i = 0; i < 210; i++) vol_set(v, i, (double)((i * 37) % 3000) - 1024);
    static const int frame_of[5] = {3, 0, 4, 1, 2};
    const double c30 = cos(M_PI / 6), s30 = sin(M_PI / 6);
    for (int c = 0; c < 3; c++) {
        char name[32];
        snprintf(name, sizeof name, "multiframe%d", c);
        const char *dir = series_dir(name);
        dw_mf_opts o;
        memset(&o, 0, sizeof o);
        o.syntax = c == 0 ? DW_EXPLICIT_LE : c == 1 ? DW_IMPLICIT_LE : DW_EXPLICIT_BE;
        o.row[0] = c30, o.row[1] = s30, o.col[0] = -s30, o.col[1] = c30, o.col[2] = 0;
        if (c == 2) o.row[0] = 1, o.row[1] = 0, o.col[0] = 0, o.col[1] = 0, o.col[2] = -1;
        o.origin[0] = 5, o.origin[1] = -7, o.origin[2] = 100;
        o.slope = 1, o.intercept = -1024;
        o.frame_of = frame_of;
        o.orient_per_frame = c == 1;
        char p[512];
        file_in(p, dir, "enhanced.dcm");
        CHECK(dw_write_multiframe(p, v, &o, err) == 0, "%s: %s", name, err);
        vol *w = dicom_load(dir, NULL, err);
        CHECK(w != NULL, "%s: %s", name, err);
        if (w) {
            CHECK(w->nx == 7 && w->ny == 6 && w->nz == 5 && w->type == VOL_I16, "%s: shape", name);
            CHECK(w->bytes == v->bytes && memcmp(w->data, v->data, v->bytes) == 0, "%s: samples",
                  name);
            CHECK(fabs(w->sx - 0.6) < 1e-12 && fabs(w->sy - 0.8) < 1e-12 &&
                      fabs(w->sz - 1.1) < 1e-9,
                  "%s: spacing %g %g %g", name, w->sx, w->sy, w->sz);
            double r[3] = {o.row[0], o.row[1], o.row[2]}, cl[3] = {o.col[0], o.col[1], o.col[2]};
            double n[3] = {r[1] * cl[2] - r[2] * cl[1], r[2] * cl[0] - r[0] * cl[2],
                           r[0] * cl[1] - r[1] * cl[0]};
            double worst = 0;
            for (int q = 0; q < 3; q++) {
                worst = fmax(worst, fabs(w->orient.m[q][0] - r[q] * 0.6));
                worst = fmax(worst, fabs(w->orient.m[q][1] - cl[q] * 0.8));
                worst = fmax(worst, fabs(w->orient.m[q][2] - n[q] * 1.1));
                worst = fmax(worst, fabs(w->orient.origin[q] - o.origin[q]));
            }
            CHECK(w->orient.known && worst < 1e-9, "%s: placement off by %g", name, worst);
            CHECK(w->nwarn == 0, "%s: warnings: %s", name, w->nwarn ? w->warn[0] : "");
        }
        vol_free(w);
    }
    /* Refused: frames without a per-frame item each, a frame without a position. */
    const char *dir = series_dir("multiframe-bad");
    dw_mf_opts o;
    memset(&o, 0, sizeof o);
    o.per_frame_items = 4;
    char p[512];
    file_in(p, dir, "mf.dcm");
    CHECK(dw_write_multiframe(p, v, &o, err) == 0, "%s", err);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w == NULL && strstr(err, "mf.dcm") && strstr(err, "has 4 items"), "items: %s", err);
    vol_free(w);
    memset(&o, 0, sizeof o);
    o.no_position = 1;
    CHECK(dw_write_multiframe(p, v, &o, err) == 0, "%s", err);
    w = dicom_load(dir, NULL, err);
    CHECK(w == NULL && strstr(err, "frame 1 has no ImagePositionPatient"), "no position: %s", err);
    vol_free(w);
    vol_free(v);
}

/* Two series in one directory: refused without a choice (naming both), each loaded by its
 * SeriesNumber or UID, listed by dicom_list_series. */
static void test_two_series(void) {
    vol *a = small_vol(4, 1.5), *b = small_vol(3, 2.0);
    if (!a || !b) return;
    for (size_t i = 0; i < b->bytes; i++) ((uint8_t *)b->data)[i] ^= 0x5a;
    const char *dir = series_dir("two-series");
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.series_uid = "1.2.3.300", o.series_number = 3, o.series_description = "AX T1";
    o.prefix = "a";
    char err[256] = "";
    CHECK(dw_write_series(dir, a, &o, err) == 0, "%s", err);
    o.series_uid = "1.2.3.400", o.series_number = 4, o.series_description = "SAG T2";
    o.prefix = "b";
    CHECK(dw_write_series(dir, b, &o, err) == 0, "%s", err);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w == NULL && strstr(err, "holds 2 series") && strstr(err, "3 \"AX T1\" (4 images)") &&
              strstr(err, "4 \"SAG T2\" (3 images)") && strstr(err, "#series="),
          "two series: %s", err);
    vol_free(w);
    dicom_opts by_number = {"4", 0}, by_uid = {"1.2.3.300", 0}, none = {"7", 0};
    w = dicom_load_opts(dir, &by_number, NULL, err);
    CHECK(w && w->nz == 3 && memcmp(w->data, b->data, b->bytes) == 0, "series 4: %s",
          w ? "wrong samples" : err);
    vol_free(w);
    w = dicom_load_opts(dir, &by_uid, NULL, err);
    CHECK(w && w->nz == 4 && memcmp(w->data, a->data, a->bytes) == 0, "series uid: %s",
          w ? "wrong samples" : err);
    vol_free(w);
    w = dicom_load_opts(dir, &none, NULL, err);
    CHECK(w == NULL && strstr(err, "no image of series 7"), "series 7: %s", err);
    vol_free(w);
    char spec[600];
    snprintf(spec, sizeof spec, "%s#series=3", dir);
    CHECK(vol_load_supported(spec), "vol_load_supported(%s)", spec);
    w = vol_load(spec, NULL, err);
    CHECK(w && w->nz == 4, "vol_load %s: %s", spec, w ? "" : err);
    vol_free(w);
    dicom_series ls[4];
    int n = dicom_list_series(dir, ls, 4, err);
    CHECK(n == 2, "list: %d (%s)", n, err);
    if (n == 2)
        CHECK(ls[0].has_number && ls[0].number == 3 && !strcmp(ls[0].description, "AX T1") &&
                  ls[0].files == 4 && !strcmp(ls[0].uid, "1.2.3.300") && ls[1].number == 4 &&
                  ls[1].images == 3,
              "list: %ld %s %d; %ld %ld", ls[0].number, ls[0].description, ls[0].files,
              ls[1].number, ls[1].images);
    vol_free(a);
    vol_free(b);
}

/* Direction cosines written to a few decimals (not quite unit): the placement's axes are made
 * unit, so x and y spacing stay PixelSpacing's exactly. */
static void test_rounded_cosines(void) {
    vol *v = small_vol(3, 1.5);
    if (!v) return;
    const char *dir = series_dir("cosines");
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.row[0] = 0.99999, o.row[1] = 0.00447, o.col[0] = -0.00447, o.col[1] = 0.99999;
    char err[256] = "";
    CHECK(dw_write_series(dir, v, &o, err) == 0, "%s", err);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w && w->sx == 0.5 && w->sy == 0.75, "rounded cosines: spacing %g %g (%s)", w ? w->sx : 0,
          w ? w->sy : 0, err);
    if (w) {
        double l =
            sqrt(w->orient.m[0][0] * w->orient.m[0][0] + w->orient.m[1][0] * w->orient.m[1][0] +
                 w->orient.m[2][0] * w->orient.m[2][0]);
        CHECK(fabs(l - 0.5) < 1e-12, "rounded cosines: x step %.17g", l);
    }
    vol_free(w);
    vol_free(v);
}

/* A gantry tilt: every slice shifted sideways by the same amount: a sheared grid, placed as
 * the positions say, with a warning. */
static void test_tilt(void) {
    vol *v = small_vol(5, 2.0);
    if (!v) return;
    double pos[5][3];
    for (int k = 0; k < 5; k++) pos[k][0] = 0, pos[k][1] = 0.5 * k, pos[k][2] = 2.0 * k;
    const char *dir = series_dir("tilt");
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.pos = (const double(*)[3])pos;
    char err[256] = "";
    CHECK(dw_write_series(dir, v, &o, err) == 0, "%s", err);
    vol *w = dicom_load(dir, NULL, err);
    CHECK(w != NULL, "tilt: %s", err);
    if (w) {
        CHECK(warning_with(w, "sideways") && warning_with(w, "14.04 degrees"), "tilt: warning %s",
              w->nwarn ? w->warn[0] : "none");
        CHECK(fabs(w->orient.m[1][2] - 0.5) < 1e-12 && fabs(w->orient.m[2][2] - 2) < 1e-12 &&
                  fabs(w->sz - sqrt(4.25)) < 1e-12,
              "tilt: step (%g %g %g), sz %g", w->orient.m[0][2], w->orient.m[1][2],
              w->orient.m[2][2], w->sz);
    }
    vol_free(w);
    vol_free(v);
}

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray-dicom-XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_syntaxes();
    test_bits_stored();
    test_order();
    test_spacing();
    test_rescale();
    test_directory();
    test_errors();
    test_threads();
    test_jitter();
    test_missing_slice();
    test_monochrome1();
    test_multiframe();
    test_two_series();
    test_tilt();
    test_rounded_cosines();
    /* FTW_PHYS: links are removed, never followed. */
    nftw(tmpdir, rm_one, 16, FTW_DEPTH | FTW_PHYS);
    return CHECK_DONE();
}
