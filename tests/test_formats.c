/* test_formats.c - one volume, every format: the same volumes (each volume type, odd sizes,
 * anisotropic non-unit spacing, random samples from rng.h plus each type's extremes) written as
 * NRRD, NIfTI, MetaImage and raw files (volfile.h) in their layouts, encodings and byte orders,
 * as DICOM series (tests/dicom_write.h; u8, u16, i16) and as image stacks (proto/encode.h's
 * enc_write_slices: multi-page TIFF for every type, PNG directories for u8 and u16), and loaded
 * back through vol_load(), the one entry point the server uses. Each load must give the volume
 * that was written: type, dims, every sample bit for bit, range, bricks, histogram, and the
 * spacing exactly as the file states it: as written, except where the format cannot hold it
 * (NIfTI-1 stores pixdim as float32, so the spacing is the written one rounded to float; DICOM
 * stores decimal strings of at most 16 characters, and z is the mean gap between slice
 * positions; NIfTI-2, NRRD and MetaImage are exact; raw files and stacks carry none, and get the
 * original's through vol_load_opts.spacing). Also per format: vol_load_opts.progress ends with
 * done == total == the bytes the loader reads (the samples' bytes; DICOM: its files' sizes);
 * vol_load_opts.spacing replaces the spacing, and a triple with a zero, negative, NaN or
 * infinite entry is refused before anything is read.
 *
 * A new format joins by adding a kind to `fmt_kind`, a row to `fmts` and a case to write_as()
 * (and to as_stored() and expected_progress() where its spacing or progress differ). */
#define RNG_SEED 0x243f6a8885a308d3ull

#include "../core/load.h"
#include "../core/stack_load.h"
#include "../proto/encode.h"
#include "check.h"
#include "rng.h"

#include <dirent.h>
#include <float.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "dicom_write.h"
#include "tmpdir.h"
#include "volfile.h"

/* ---- the volumes ---- */

typedef struct {
    vol_type type;
    int n[3];
    double s[3];
} vol_case;

/* clang-format off */
static const vol_case cases[] = {
    {VOL_U8, {5, 7, 3}, {0.37, 1.9, 2.25}},
    {VOL_U16, {5, 7, 3}, {0.5, 0.25, 4}},        /* spacing exact in float32 too */
    {VOL_I16, {17, 2, 9}, {1.1, 0.9, 3.3}},
    {VOL_F32, {13, 11, 6}, {0.1, 0.2, 0.3}},
    {VOL_U8, {2, 2, 2}, {1e-3, 250, 7}},         /* the smallest volume */
    /* Larger and odd-sized: inflate and byte swaps run over more than one buffer's worth. */
    {VOL_I16, {67, 45, 23}, {0.7, 0.7, 1.25}},
    {VOL_F32, {33, 65, 17}, {0.95703119999999997, 0.95703119999999997, 1.5}},
    {VOL_U16, {31, 3, 70}, {2.5, 1.0 / 3.0, 0.8}},
};
/* clang-format on */

/* Random samples over the type's whole range (f32: both signs, magnitudes 2^-40..2^40), then
 * the extremes at the first, last and a middle sample: the values most likely to be clipped,
 * sign-flipped or byte-swapped wrong. */
static vol *make_vol(const vol_case *c) {
    char err[256];
    vol *v = vol_new(c->n[0], c->n[1], c->n[2], c->type, c->s[0], c->s[1], c->s[2], err);
    if (!v) {
        CHECK(0, "vol_new: %s", err);
        return NULL;
    }
    size_t n = (size_t)c->n[0] * c->n[1] * c->n[2];
    for (size_t i = 0; i < n; i++) switch (c->type) {
        case VOL_U8:
            vol_set(v, i, irange(0, 255));
            break;
        case VOL_U16:
            vol_set(v, i, irange(0, 65535));
            break;
        case VOL_I16:
            vol_set(v, i, irange(-32768, 32767));
            break;
        default:
            vol_set(v, i, urange(-1, 1) * ldexp(1, irange(-40, 40)));
            break;
        }
    static const double lo[] = {0, 0, -32768}, hi[] = {255, 65535, 32767};
    if (c->type != VOL_F32) {
        vol_set(v, 0, lo[c->type]);
        vol_set(v, n - 1, hi[c->type]);
        vol_set(v, n / 2, c->type == VOL_I16 ? -1 : 1);
    } else {
        const float ext[] = {-FLT_MAX, FLT_MAX, FLT_TRUE_MIN, -FLT_TRUE_MIN, -0.0f, FLT_MIN, 1.0f};
        const size_t at[] = {0, n - 1, n / 2, 1, 2, n / 3, n - 2};
        for (int k = 0; k < 7; k++) ((float *)v->data)[at[k]] = ext[k];
    }
    if (vol_finish(v, err) != 0) {
        CHECK(0, "vol_finish: %s", err);
        vol_free(v);
        return NULL;
    }
    return v;
}

/* ---- the formats ---- */

typedef enum { NRRD, NIFTI, MHD, RAW, DICOM, STACK } fmt_kind;

#define ALL_TYPES     0xf
#define INTEGER_TYPES ((1 << VOL_U8) | (1 << VOL_U16) | (1 << VOL_I16))
#define PNG_TYPES     ((1 << VOL_U8) | (1 << VOL_U16))

typedef struct {
    const char *name; /* in messages and file names */
    fmt_kind kind;
    unsigned types;   /* the volume types it holds, a bit per vol_type */
    int big;          /* byte order in the file (DICOM: the syntax says) */
    int packed;       /* NRRD: gzip encoding; NIfTI: gzipped file(s); MetaImage: zlib */
    int detached;     /* NRRD: .nhdr + data file; NIfTI: .hdr/.img pair; MetaImage: .mhd + data;
                         stack: a directory of PNG slices (else one multi-page TIFF) */
    int version;      /* NIfTI: 1 or 2 */
    size_t offset;    /* raw: header bytes to skip */
    dw_syntax syntax; /* DICOM: transfer syntax */
} fmt;

/* clang-format off */
static const fmt fmts[] = {
    {"nrrd", NRRD, ALL_TYPES, 0, 0, 0, 0, 0, 0},
    {"nrrd_gz_be", NRRD, ALL_TYPES, 1, 1, 0, 0, 0, 0},
    {"nhdr_be", NRRD, ALL_TYPES, 1, 0, 1, 0, 0, 0},
    {"nhdr_gz", NRRD, ALL_TYPES, 0, 1, 1, 0, 0, 0},
    {"nii", NIFTI, ALL_TYPES, 0, 0, 0, 1, 0, 0},
    {"nii_gz_be", NIFTI, ALL_TYPES, 1, 1, 0, 1, 0, 0},
    {"pair", NIFTI, ALL_TYPES, 0, 0, 1, 1, 0, 0},
    {"pair_gz_be", NIFTI, ALL_TYPES, 1, 1, 1, 1, 0, 0},
    {"nii2_be", NIFTI, ALL_TYPES, 1, 0, 0, 2, 0, 0},
    {"mha", MHD, ALL_TYPES, 0, 0, 0, 0, 0, 0},
    {"mhd_be", MHD, ALL_TYPES, 1, 0, 1, 0, 0, 0},
    {"mha_z_be", MHD, ALL_TYPES, 1, 1, 0, 0, 0, 0},
    {"mhd_z", MHD, ALL_TYPES, 0, 1, 1, 0, 0, 0},
    {"raw", RAW, ALL_TYPES, 0, 0, 0, 0, 0, 0},
    {"raw_be_skip", RAW, ALL_TYPES, 1, 0, 0, 0, 100, 0},
    {"dicom", DICOM, INTEGER_TYPES, 0, 0, 1, 0, 0, DW_EXPLICIT_LE},
    {"dicom_be", DICOM, INTEGER_TYPES, 0, 0, 1, 0, 0, DW_EXPLICIT_BE},
    {"dicom_rle", DICOM, INTEGER_TYPES, 0, 0, 1, 0, 0, DW_RLE},
    {"dicom_jpeg", DICOM, INTEGER_TYPES, 0, 0, 1, 0, 0, DW_JPEG_LOSSLESS},
    {"tiff", STACK, ALL_TYPES, 0, 0, 0, 0, 0, 0},
    {"png_dir", STACK, PNG_TYPES, 0, 0, 1, 0, 0, 0},
};
/* clang-format on */

/* Files written by someone else's writer (straight to a path) are tracked afterwards: each
 * file of directory `dir`, then the directory, so that they are removed in that order. */
static void track_dir(const char *dir, int count, const char *fmt_name) {
    for (int k = 0; k < count; k++) {
        char name[128];
        snprintf(name, sizeof name, fmt_name, dir, k);
        track(name);
    }
    track(dir);
}

static int make_dir(const char *name) {
    char p[256];
    path_in(p, name);
    return mkdir(p, 0700);
}

/* Writes v as f under tmpdir/base...; spec gets what to load, *rd the raw description. */
static int write_as(const fmt *f, const vol *v, const char *base, char spec[256],
                    vol_raw_desc *rd) {
    vf_samples s = vf_of_vol(v);
    char name[96], err[256] = "";
    int rc = -1;
    switch (f->kind) {
    case NRRD: {
        snprintf(name, sizeof name, "%.60s.%s", base, f->detached ? "nhdr" : "nrrd");
        vf_nrrd_opts o = {.big_endian = f->big, .gzip = f->packed, .detached = f->detached};
        rc = vf_nrrd(name, &s, &o);
        break;
    }
    case NIFTI: {
        vf_nifti_hdr h = vf_nifti_hdr_of(&s, f->version);
        int layout =
            f->detached ? (f->packed ? VF_PAIR_GZ : VF_PAIR) : (f->packed ? VF_NII_GZ : VF_NII);
        rc = vf_nifti(base, layout, &h, &s, f->big, name);
        break;
    }
    case MHD: {
        snprintf(name, sizeof name, "%.60s.%s", base, f->detached ? "mhd" : "mha");
        vf_mhd_opts o = {.big_endian = f->big,
                         .detached = f->detached,
                         .compress = f->packed ? VF_ZLIB : VF_RAW};
        rc = vf_mhd(name, &s, &o);
        break;
    }
    case RAW: {
        snprintf(name, sizeof name, "%.60s.raw", base);
        rc = vf_raw(name, &s, f->big, f->offset);
        vol_raw_desc d = {{v->nx, v->ny, v->nz}, s.type, f->big, f->offset};
        *rd = d;
        break;
    }
    case DICOM: {
        snprintf(name, sizeof name, "%.60s", base);
        char dir[256];
        path_in(dir, name);
        dw_opts o;
        memset(&o, 0, sizeof o);
        o.syntax = f->syntax;
        rc = make_dir(name) == 0 ? dw_write_series(dir, v, &o, err) : -1;
        track_dir(name, v->nz, "%s/im%04d.dcm");
        break;
    }
    case STACK: {
        if (!f->detached) {
            snprintf(name, sizeof name, "%.60s.tif", base);
            char p[256];
            path_in(p, name);
            track(name);
            rc = enc_write_slices(p, v->nx, v->ny, v->nz, v->type, 1, v->data, err);
            break;
        }
        snprintf(name, sizeof name, "%.60s", base);
        rc = make_dir(name);
        /* Unpadded numbers: only natural order ("z2" before "z10") stacks them right. */
        size_t slice = (size_t)v->nx * v->ny * vol_type_size(v->type);
        for (int k = 0; rc == 0 && k < v->nz; k++) {
            char p[256], png[128];
            snprintf(png, sizeof png, "%s/z%d.png", name, k);
            path_in(p, png);
            rc = enc_write_slices(p, v->nx, v->ny, 1, v->type, 1,
                                  (const uint8_t *)v->data + (size_t)k * slice, err);
        }
        track_dir(name, v->nz, "%s/z%d.png");
        break;
    }
    }
    if (rc != 0 && err[0]) fprintf(stderr, "%s: %s\n", base, err);
    path_in(spec, name);
    return rc;
}

/* What a load of f reports as read: the samples' bytes in the file (every format here stores
 * the volume's own type), except DICOM, which counts its files whole. */
static uint64_t expected_progress(const fmt *f, const vol *v, const char *spec) {
    if (f->kind != DICOM) return v->bytes;
    uint64_t sum = 0;
    DIR *d = opendir(spec);
    struct dirent *e;
    while (d && (e = readdir(d)) != NULL) {
        char p[512];
        struct stat st;
        snprintf(p, sizeof p, "%s/%s", spec, e->d_name);
        if (e->d_name[0] != '.' && stat(p, &st) == 0 && S_ISREG(st.st_mode))
            sum += (uint64_t)st.st_size;
    }
    if (d) closedir(d);
    return sum;
}

/* The number as a DICOM decimal string holds it (dicom_write.h writes at most 16 characters). */
static double as_ds(double x) {
    char s[24];
    dw_ds1(s, x);
    return strtod(s, NULL);
}

/* The volume f's header can hold: NIfTI-1 pixdim is float32; DICOM's PixelSpacing and slice
 * positions are decimal strings, and z is the mean gap between the first and last positions
 * (dicom_write.h puts slice k at k * sz along z). */
/* x rounded to float32. Through a volatile: GCC 12.2 -O2 vectorizes the round trip of two
 * neighbouring struct fields into a copy that drops the rounding (seen on w.sx, w.sy below). */
static double as_f32(double x) {
    volatile float f = (float)x;
    return f;
}

static vol as_stored(const fmt *f, const vol *v) {
    vol w = *v; /* shares v's samples: only read */
    if (f->kind == NIFTI && f->version == 1)
        w.sx = as_f32(v->sx), w.sy = as_f32(v->sy), w.sz = as_f32(v->sz);
    if (f->kind == DICOM) {
        w.sx = as_ds(v->sx), w.sy = as_ds(v->sy);
        w.sz = (as_ds((v->nz - 1) * v->sz) - as_ds(0)) / (v->nz - 1);
    }
    return w;
}

/* ---- the comparison ---- */

static void check_format(const vol *src, const fmt *f, int ci) {
    char base[64], what[96], spec[256], err[256] = "";
    snprintf(base, sizeof base, "c%d_%s_%s", ci, vol_type_name(src->type), f->name);
    snprintf(what, sizeof what, "case %d (%s %dx%dx%d) as %s", ci, vol_type_name(src->type),
             src->nx, src->ny, src->nz, f->name);
    vol_raw_desc rd;
    int wrote = write_as(f, src, base, spec, &rd) == 0;
    CHECK(wrote, "%s: could not write %s", what, spec);
    if (!wrote) return;
    const vol_raw_desc *raw = f->kind == RAW ? &rd : NULL;
    int no_spacing = f->kind == RAW || f->kind == STACK;
    if (!raw) CHECK(vol_load_supported(spec), "%s: vol_load_supported(%s) = 0", what, spec);

    /* As written, watched. Raw files and stacks have no spacing: whoever lists them gives it. */
    vol_progress prog;
    vol_progress_reset(&prog);
    vol_load_opts o = {&prog, raw, {0, 0, 0}, 0};
    if (no_spacing) memcpy(o.spacing, (double[3]){src->sx, src->sy, src->sz}, sizeof o.spacing);
    vol *v = vol_load(spec, &o, err);
    CHECK(v != NULL, "%s: %s", what, err);
    if (v) {
        vol want = as_stored(f, src);
        vf_check_same(what, v, &want);
        uint64_t done = atomic_load(&prog.done), total = atomic_load(&prog.total);
        uint64_t expect = expected_progress(f, src, spec);
        CHECK(done == total && total == expect, "%s: progress %llu of %llu, want %llu of %llu",
              what, (unsigned long long)done, (unsigned long long)total, (unsigned long long)expect,
              (unsigned long long)expect);
        /* Then the scan (range, bricks, histogram) over every sample byte: the whole load. */
        uint64_t sd = atomic_load(&prog.fin_done), sn = atomic_load(&prog.fin_total);
        CHECK(sd == sn && sn == v->bytes && vol_progress_fraction(&prog) == 1,
              "%s: scan progress %llu of %llu, want %zu", what, (unsigned long long)sd,
              (unsigned long long)sn, v->bytes);
    }
    vol_free(v);

    /* Spacing replaced: the samples stay, the spacing is exactly the one given. */
    vol_load_opts r = {NULL, raw, {2.5, 0.125, 1e-3}, 0};
    err[0] = '\0';
    v = vol_load(spec, &r, err);
    CHECK(v != NULL, "%s, spacing replaced: %s", what, err);
    if (v) {
        CHECK(v->sx == 2.5 && v->sy == 0.125 && v->sz == 1e-3,
              "%s: replaced spacing is %.17g %.17g %.17g", what, v->sx, v->sy, v->sz);
        CHECK(v->bytes == src->bytes && memcmp(v->data, src->data, src->bytes) == 0,
              "%s: samples differ with the spacing replaced", what);
    }
    vol_free(v);
    /* Without a spacing a raw file or a stack is 1, 1, 1. */
    if (no_spacing) {
        vol_load_opts u = {NULL, raw, {0, 0, 0}, 0};
        v = vol_load(spec, &u, err);
        CHECK(v && v->sx == 1 && v->sy == 1 && v->sz == 1, "%s: no spacing given: %s", what,
              v ? "not 1 1 1" : err);
        vol_free(v);
    }

    /* Refused: any zero, negative, NaN or infinite entry (all zero means "the source's"). */
    static const double bad[][3] = {{0, 1, 1},        {1, 0, 0},         {1, -1, 1},
                                    {-2, -2, -2},     {NAN, 1, 1},       {1, 1, NAN},
                                    {INFINITY, 1, 1}, {1, -INFINITY, 1}, {-0.0, 0, 1}};
    for (size_t b = 0; b < sizeof bad / sizeof bad[0]; b++) {
        vol_progress bp;
        vol_progress_reset(&bp);
        vol_load_opts q = {&bp, raw, {bad[b][0], bad[b][1], bad[b][2]}, 0};
        memset(err, 0, sizeof err);
        v = vol_load(spec, &q, err);
        CHECK(v == NULL && strstr(err, spec) && strstr(err, "spacing") &&
                  atomic_load(&bp.done) == 0,
              "%s: spacing %g %g %g: %s \"%s\" (read %llu bytes)", what, bad[b][0], bad[b][1],
              bad[b][2], v ? "loaded" : "error", err, (unsigned long long)atomic_load(&bp.done));
        vol_free(v);
    }
}

/* ---- containment: a header may only use data files beside or below it ---- */

static char outdir[64]; /* a second temp dir: "outside" */

static void expect_refused(const char *name, const char *what) {
    char p[256], err[256] = "";
    path_in(p, name);
    vol *v = vol_load(p, NULL, err);
    CHECK(!v && strstr(err, "outside") && strstr(err, name), "%s (%s): refused as outside: %s",
          name, what, err);
    vol_free(v);
}

static void test_containment(void) {
    snprintf(outdir, sizeof outdir, "/tmp/cohray_formats_out_XXXXXX");
    if (!mkdtemp(outdir)) {
        CHECK(0, "mkdtemp %s", outdir);
        return;
    }
    uint8_t eight[8] = {1, 2, 3, 4, 5, 6, 7, 8};
    char secret[128], p[256], hdr[512];
    snprintf(secret, sizeof secret, "%s/secret.raw", outdir);
    FILE *f = fopen(secret, "wb");
    CHECK(f && fwrite(eight, 1, 8, f) == 8 && fclose(f) == 0, "write %s", secret);
    const char *base = strrchr(outdir, '/') + 1;
    const char *nh = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n";

    snprintf(hdr, sizeof hdr, "%sdata file: ../%s/secret.raw\n", nh, base);
    write_bytes("dotdot.nhdr", "wb", hdr, strlen(hdr));
    expect_refused("dotdot.nhdr", "NRRD, .. out");
    snprintf(hdr, sizeof hdr, "%sdata file: %s\n", nh, secret);
    write_bytes("abs.nhdr", "wb", hdr, strlen(hdr));
    expect_refused("abs.nhdr", "NRRD, absolute path out");
    path_in(p, "link.raw");
    track("link.raw");
    CHECK(symlink(secret, p) == 0, "symlink %s", p);
    snprintf(hdr, sizeof hdr, "%sdata file: link.raw\n", nh);
    write_bytes("link.nhdr", "wb", hdr, strlen(hdr));
    expect_refused("link.nhdr", "NRRD, symlink out");
    snprintf(hdr, sizeof hdr, "%sdata file: ../%s/s%%d.raw 1 2 1\n",
             "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n", base);
    write_bytes("pattern.nhdr", "wb", hdr, strlen(hdr));
    char sn[2][128];
    for (int k = 0; k < 2; k++) { /* the numbered files exist out there */
        snprintf(sn[k], sizeof sn[k], "%s/s%d.raw", outdir, k + 1);
        FILE *g = fopen(sn[k], "wb");
        CHECK(g && fwrite(eight, 1, 4, g) == 4 && fclose(g) == 0, "write %s", sn[k]);
    }
    expect_refused("pattern.nhdr", "NRRD, numbered files out");
    unlink(sn[0]);
    unlink(sn[1]);
    /* Below the header is fine, and so is an absolute path that leads inside. */
    path_in(p, "sub");
    CHECK(mkdir(p, 0755) == 0, "mkdir %s", p);
    write_bytes("sub/d.raw", "wb", eight, 8);
    snprintf(hdr, sizeof hdr, "%sdata file: sub/d.raw\n", nh);
    write_bytes("below.nhdr", "wb", hdr, strlen(hdr));
    char err[256] = "";
    path_in(p, "below.nhdr");
    vol *v = vol_load(p, NULL, err);
    CHECK(v && v->vmax == 8, "a data file below the header loads: %s", err);
    vol_free(v);
    path_in(p, "sub/d.raw");
    snprintf(hdr, sizeof hdr, "%sdata file: %s\n", nh, p);
    write_bytes("absin.nhdr", "wb", hdr, strlen(hdr));
    path_in(p, "absin.nhdr");
    v = vol_load(p, NULL, err);
    CHECK(v != NULL, "an absolute path inside loads: %s", err);
    vol_free(v);

    const char *mh = "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"
                     "ElementDataFile = link.raw\n";
    write_bytes("link.mhd", "wb", mh, strlen(mh));
    expect_refused("link.mhd", "MetaImage, symlink out");

    /* A NIfTI pair whose .img is a symlink out (it loads while the .img is a file). */
    vol *src = vol_new(2, 2, 2, VOL_U8, 1, 1, 1, err);
    memcpy(src->data, eight, 8);
    vol_finish(src, err);
    vf_samples smp = vf_of_vol(src);
    vf_nifti_hdr h = vf_nifti_hdr_of(&smp, 1);
    char name[96];
    CHECK(vf_nifti("pair", VF_PAIR, &h, &smp, 0, name) == 0, "write pair.hdr/.img");
    path_in(p, name);
    v = vol_load(p, NULL, err);
    CHECK(v != NULL, "pair loads: %s", err);
    vol_free(v);
    char img[256], moved[160];
    path_in(img, "pair.img");
    snprintf(moved, sizeof moved, "%s/pair.img", outdir);
    CHECK(rename(img, moved) == 0 && symlink(moved, img) == 0, "pair.img -> %s", moved);
    expect_refused(name, "NIfTI pair, .img symlink out");
    vol_free(src);
    unlink(moved);
    unlink(secret);
    rmdir(outdir);
    tmpdir_remove_made();
    path_in(p, "sub");
    rmdir(p);
}

int main(void) {
    stack_set_reader(enc_stack_reader());
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray_formats_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    for (size_t ci = 0; ci < sizeof cases / sizeof cases[0]; ci++) {
        vol *src = make_vol(&cases[ci]);
        if (!src) continue;
        for (size_t fi = 0; fi < sizeof fmts / sizeof fmts[0]; fi++)
            if (fmts[fi].types & (1u << src->type)) {
                check_format(src, &fmts[fi], (int)ci);
                tmpdir_remove_made(); /* tmpdir.h tracks 256 names: one format's at a time */
            }
        vol_free(src);
    }
    test_containment();
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
