/* test_dicom.c - dicom_load against series this test writes itself with tests/dicom_write.h (a
 * hand-written encoder, independent of dcmtk) into a mkdtemp directory, one subdirectory per
 * series, all removed at the end. Checks that every syntax (explicit/implicit little endian,
 * explicit big endian, RLE, JPEG lossless), bit depth and signedness loads to the samples
 * written; that slices are ordered by position along the normal whatever the file names,
 * including a tilted orientation where sorting by z would be wrong; spacing; the rescale and
 * the type it leads to; every refused series gives NULL and a message naming the file and the
 * problem; the probe; progress; and two loads at once. */
#include "../core/dicom_load.h"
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
static void e_tilt(dw_slice *s) {
    s->position[1] += 0.3;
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
    bad_series("e-tilt", 2, e_tilt, "sideways", 0);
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
    /* FTW_PHYS: links are removed, never followed. */
    nftw(tmpdir, rm_one, 16, FTW_DEPTH | FTW_PHYS);
    return CHECK_DONE();
}
