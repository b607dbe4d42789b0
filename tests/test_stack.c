/* test_stack.c - stack_load (core/stack_load.c) with the OpenImageIO reader and the slice writer
 * of proto/encode.h (the image module, proto/encode_oiio.cpp; PNG slices through libpng), on stacks
 * this test writes itself in a mkdtemp directory (removed at the end; no binary fixtures in git).
 *
 * Good stacks come from known volumes: directories of 8- and 16-bit PNG and 16-bit TIFF slices
 * named so that only natural order puts them right (s1, s2, ..., s10, written in random order),
 * multi-page TIFF (u8, u16, i16, f32) by file and as a one-file directory, grey saved as RGB,
 * RGBA and grey+alpha (alpha 0 included: a premultiplying reader would zero the grey), and TIFF
 * files this test assembles byte by byte (classic and BigTIFF, both byte orders, so the reader
 * is not only checked against its own writer). Each must give back every sample exactly, with
 * progress done == total == the sample bytes. Bad stacks must fail with an error naming the
 * file (and page) at fault: no reader registered, mismatched slice shapes, colour slices,
 * truncated PNG and TIFF, a directory chain that loops, one slice, an empty directory, too many
 * slices, unsupported sample types, non-finite floats, symlinks leading out. Then parallel
 * loads, and (printed only) the time of a 2000-page TIFF. */
#include "../core/stack_load.h"
#include "../proto/encode.h"
#include "check.h"

#define RNG_SEED 0x57ac4ed5eedull
#include "rng.h"
#include "tmpdir.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

/* ---- scratch files ---- */

static void make_dir(const char *name) {
    char p[256];
    path_in(p, name);
    track(name);
    CHECK(mkdir(p, 0700) == 0, "mkdir %s: %s", p, strerror(errno));
}

static void make_symlink(const char *target, const char *name) {
    char p[256];
    path_in(p, name);
    track(name);
    CHECK(symlink(target, p) == 0, "symlink %s: %s", p, strerror(errno));
}

static void cut_file(const char *name, off_t len) {
    char p[256];
    path_in(p, name);
    CHECK(truncate(p, len) == 0, "truncate %s: %s", p, strerror(errno));
}

static off_t file_size(const char *name) {
    char p[256];
    struct stat st;
    path_in(p, name);
    return stat(p, &st) == 0 ? st.st_size : -1;
}

/* enc_write_slices into tmpdir/name. */
static void write_image(const char *name, int w, int h, int pages, vol_type t, int ch,
                        const void *data) {
    char p[256], err[256];
    path_in(p, name);
    track(name);
    int rc = enc_write_slices(p, w, h, pages, t, ch, data, err);
    CHECK(rc == 0, "enc_write_slices %s: %s", name, err);
}

/* ---- known volumes ---- */

/* nx*ny*nz samples of t: random over the type's range, with its extremes in the first samples
 * (and for f32 fractions, negatives and tiny values). */
static vol *make_vol(int nx, int ny, int nz, vol_type t) {
    char err[256];
    vol *v = vol_new(nx, ny, nz, t, 1, 1, 1, err);
    CHECK(v != NULL, "vol_new: %s", err);
    if (!v) return NULL;
    size_t n = (size_t)nx * ny * nz;
    for (size_t i = 0; i < n; i++) {
        uint64_t r = rng_u64();
        switch (t) {
        case VOL_U8:
            ((uint8_t *)v->data)[i] = i == 0 ? 0 : i == 1 ? 255 : (uint8_t)r;
            break;
        case VOL_U16:
            ((uint16_t *)v->data)[i] = i == 0 ? 0 : i == 1 ? 65535 : i == 2 ? 1 : (uint16_t)r;
            break;
        case VOL_I16:
            ((int16_t *)v->data)[i] = i == 0 ? -32768 : i == 1 ? 32767 : i == 2 ? -1 : (int16_t)r;
            break;
        case VOL_F32:
            ((float *)v->data)[i] = i == 0   ? -1e30f
                                    : i == 1 ? 3.4e38f
                                    : i == 2 ? 1e-30f
                                             : (float)urange(-1e4, 1e4);
            break;
        }
    }
    CHECK(vol_finish(v, err) == 0, "vol_finish: %s", err);
    return v;
}

static size_t slab_bytes(const vol *v) {
    return (size_t)v->nx * v->ny * vol_type_size(v->type);
}

static const uint8_t *slice_of(const vol *v, int k) {
    return (const uint8_t *)v->data + (size_t)k * slab_bytes(v);
}

/* The grey samples of n pixels (b bytes each) as ch channels: grey in every colour channel,
 * alpha (ch 2 or 4) cycling through 0, the maximum and values between. Caller frees. */
static uint8_t *with_channels(const uint8_t *grey, size_t n, size_t b, int ch) {
    uint8_t *p = malloc(n * b * (size_t)ch);
    if (!p) return NULL;
    for (size_t i = 0; i < n; i++) {
        uint8_t *o = p + i * b * (size_t)ch;
        int colour = ch >= 3 ? 3 : 1;
        for (int c = 0; c < colour; c++) memcpy(o + (size_t)c * b, grey + i * b, b);
        if (ch == 2 || ch == 4) {
            uint8_t *a = o + (size_t)(ch - 1) * b;
            unsigned k = (unsigned)(i % 3);
            if (b == 1) {
                a[0] = k == 0 ? 0 : k == 1 ? 255 : 100;
            } else if (b == 2) {
                uint16_t v = k == 0 ? 0 : k == 1 ? 65535 : 1000;
                memcpy(a, &v, 2);
            } else {
                float v = k == 0 ? 0.0f : k == 1 ? 1.0f : 0.25f;
                memcpy(a, &v, 4);
            }
        }
    }
    return p;
}

/* Every slice of v as dir/<pattern with k+1>, in random order, with ch channels. */
static void write_dir(const char *dir, const char *pattern, const vol *v, int ch) {
    int order[64];
    int nz = v->nz < 64 ? v->nz : 64;
    for (int k = 0; k < nz; k++) order[k] = k;
    for (int k = nz - 1; k > 0; k--) {
        int j = irange(0, k), t = order[k];
        order[k] = order[j], order[j] = t;
    }
    for (int i = 0; i < nz; i++) {
        int k = order[i];
        char file[64], name[96];
        snprintf(file, sizeof file, pattern, k + 1);
        snprintf(name, sizeof name, "%s/%s", dir, file);
        size_t n = (size_t)v->nx * v->ny;
        uint8_t *px = ch == 1 ? NULL : with_channels(slice_of(v, k), n, vol_type_size(v->type), ch);
        write_image(name, v->nx, v->ny, 1, v->type, ch, px ? px : slice_of(v, k));
        free(px);
    }
}

/* ---- loading ---- */

/* Loads tmpdir/name, which must succeed with progress done == total == the sample bytes. */
static vol *load_ok(const char *name) {
    char p[256], err[256] = "";
    path_in(p, name);
    vol_progress prog;
    vol_progress_reset(&prog);
    vol *v = stack_load(p, &prog, err);
    CHECK(v != NULL, "load %s: %s", name, err);
    if (v) {
        uint64_t done = atomic_load(&prog.done), total = atomic_load(&prog.total);
        CHECK(done == total && total == v->bytes, "%s: progress %llu of %llu, %zu sample bytes",
              name, (unsigned long long)done, (unsigned long long)total, v->bytes);
    }
    return v;
}

/* v must equal want: dims, type, spacing 1, every sample, value range. */
static void check_same(const vol *v, const vol *want, const char *what) {
    if (!v || !want) return;
    CHECK(v->nx == want->nx && v->ny == want->ny && v->nz == want->nz,
          "%s: dims %dx%dx%d, want %dx%dx%d", what, v->nx, v->ny, v->nz, want->nx, want->ny,
          want->nz);
    CHECK(v->type == want->type, "%s: type %s, want %s", what, vol_type_name(v->type),
          vol_type_name(want->type));
    CHECK(v->sx == 1 && v->sy == 1 && v->sz == 1, "%s: spacing %g %g %g", what, v->sx, v->sy,
          v->sz);
    if (v->bytes != want->bytes) return;
    size_t first = SIZE_MAX;
    for (size_t i = 0; i < v->bytes && first == SIZE_MAX; i++)
        if (((const uint8_t *)v->data)[i] != ((const uint8_t *)want->data)[i]) first = i;
    CHECK(first == SIZE_MAX, "%s: samples differ from byte %zu (sample %zu)", what, first,
          first / vol_type_size(v->type));
    CHECK(v->vmin == want->vmin && v->vmax == want->vmax, "%s: range %g..%g, want %g..%g", what,
          v->vmin, v->vmax, want->vmin, want->vmax);
}

static void load_same(const char *name, const vol *want) {
    vol *v = load_ok(name);
    check_same(v, want, name);
    vol_free(v);
}

/* Loading tmpdir/name must fail with an error holding each of the non-NULL strings. */
static void expect_fail(const char *name, const char *s1, const char *s2, const char *s3) {
    char p[256], err[256] = "";
    path_in(p, name);
    vol_progress prog;
    vol_progress_reset(&prog);
    vol *v = stack_load(p, &prog, err);
    CHECK(v == NULL, "%s: loaded, but should fail (%s)", name, s1);
    const char *need[3] = {s1, s2, s3};
    for (int i = 0; i < 3; i++)
        if (need[i])
            CHECK(strstr(err, need[i]) != NULL, "%s: error \"%s\" lacks \"%s\"", name, err,
                  need[i]);
    vol_free(v);
}

/* ---- TIFF files assembled by hand ---- */

typedef struct {
    int w, h;
    int bits;            /* 8, 12, 16, 32 or 64 */
    int sfmt;            /* SampleFormat: 1 unsigned, 2 signed, 3 float */
    const uint8_t *data; /* host-order samples (packed bytes for 12 bits) */
    size_t len;
    int tiled; /* 1: one 16x16 tile (w, h <= 16, whole bytes per sample) instead of a strip */
} tpage;

enum { TILE = 16 };

static void put_n(uint8_t *p, size_t n, int be, uint64_t v) {
    for (size_t i = 0; i < n; i++) p[be ? n - 1 - i : i] = (uint8_t)(v >> (8 * i));
}

static size_t stored_len(const tpage *p) {
    return p->tiled ? (size_t)TILE * TILE * ((size_t)p->bits / 8) : p->len;
}

/* A grey TIFF, classic or BigTIFF (big), byte order MM (be) or II, uncompressed, one strip (or
 * tile) per page. Each page's directory comes before its pixels, so a file cut inside the last
 * page's pixels keeps every directory. loop: the last directory points back to the first. */
static uint8_t *tiff_make(const tpage *pg, int n, int be, int big, int loop, size_t *out_len) {
    enum { NTAG = 10 };
    const size_t hdr = big ? 16 : 8, cnt = big ? 8 : 2, ent = big ? 20 : 12, nxt = big ? 8 : 4;
    size_t *at = malloc(sizeof(size_t) * (size_t)n);
    if (!at) return NULL;
    size_t total = hdr;
    for (int i = 0; i < n; i++) {
        at[i] = total;
        total += cnt + (NTAG + (size_t)pg[i].tiled) * ent + nxt;
        total += (stored_len(&pg[i]) + 1) & ~(size_t)1;
    }
    uint8_t *b = calloc(1, total);
    if (!b) {
        free(at);
        return NULL;
    }
    b[0] = b[1] = be ? 'M' : 'I';
    put_n(b + 2, 2, be, big ? 43 : 42);
    if (big) {
        put_n(b + 4, 2, be, 8);
        put_n(b + 8, 8, be, at[0]);
    } else {
        put_n(b + 4, 4, be, at[0]);
    }
    for (int i = 0; i < n; i++) {
        const tpage *p = &pg[i];
        const int ntag = NTAG + p->tiled;
        const size_t data_at = at[i] + cnt + (size_t)ntag * ent + nxt;
        const int off_type = big ? 16 : 4; /* LONG8 or LONG */
        const uint64_t w = (uint64_t)p->w, h = (uint64_t)p->h, len = stored_len(p);
        const struct {
            int tag, type;
            uint64_t v;
        } strip[NTAG] = {{256, 4, w},
                         {257, 4, h},
                         {258, 3, (uint64_t)p->bits},
                         {259, 3, 1},
                         {262, 3, 1},
                         {273, off_type, data_at},
                         {277, 3, 1},
                         {278, 4, h},
                         {279, off_type, len},
                         {339, 3, (uint64_t)p->sfmt}},
          tile[NTAG + 1] = {{256, 4, w},
                            {257, 4, h},
                            {258, 3, (uint64_t)p->bits},
                            {259, 3, 1},
                            {262, 3, 1},
                            {277, 3, 1},
                            {322, 3, TILE},
                            {323, 3, TILE},
                            {324, off_type, data_at},
                            {325, off_type, len},
                            {339, 3, (uint64_t)p->sfmt}},
          *e = p->tiled ? tile : strip;
        uint8_t *q = b + at[i];
        put_n(q, cnt, be, (uint64_t)ntag);
        q += cnt;
        for (int k = 0; k < ntag; k++, q += ent) {
            put_n(q, 2, be, (uint64_t)e[k].tag);
            put_n(q + 2, 2, be, (uint64_t)e[k].type);
            put_n(q + 4, big ? 8 : 4, be, 1);
            size_t vsize = e[k].type == 3 ? 2 : e[k].type == 4 ? 4 : 8;
            put_n(q + (big ? 12 : 8), vsize, be, e[k].v);
        }
        put_n(q, nxt, be, i + 1 < n ? at[i + 1] : loop ? at[0] : 0);
        size_t sb = p->bits % 8 == 0 ? (size_t)p->bits / 8 : 1;
        for (size_t k = 0; k < p->len; k += sb) {
            size_t to = k; /* in a tile, rows are TILE samples apart */
            if (p->tiled) to = (k / sb / (size_t)p->w * TILE + k / sb % (size_t)p->w) * sb;
            for (size_t j = 0; j < sb; j++)
                b[data_at + to + j] = p->data[k + (be ? sb - 1 - j : j)];
        }
    }
    free(at);
    *out_len = total;
    return b;
}

/* v's slices as pages of a hand-made TIFF at tmpdir/name (tiled: v at most 16x16). */
static void write_tiff_of(const char *name, const vol *v, int be, int big, int tiled) {
    tpage pg[16];
    int n = v->nz < 16 ? v->nz : 16;
    int bits = (int)vol_type_size(v->type) * 8;
    int sfmt = v->type == VOL_F32 ? 3 : v->type == VOL_I16 ? 2 : 1;
    for (int k = 0; k < n; k++)
        pg[k] = (tpage){v->nx, v->ny, bits, sfmt, slice_of(v, k), slab_bytes(v), tiled};
    size_t len = 0;
    uint8_t *b = tiff_make(pg, n, be, big, 0, &len);
    CHECK(b && write_bytes(name, "wb", b, len) == 0, "write %s", name);
    free(b);
}

/* ---- the tests ---- */

static void test_no_reader(void) {
    vol *v = make_vol(4, 3, 2, VOL_U8);
    make_dir("noreader");
    write_dir("noreader", "s%d.png", v, 1);
    stack_set_reader(NULL);
    expect_fail("noreader", "noreader", "no image reader registered", "stack_set_reader");
    stack_set_reader(enc_stack_reader());
    load_same("noreader", v);
    vol_free(v);
}

static void probe_is(const char *name, int want) {
    char p[256];
    path_in(p, name);
    CHECK(stack_probe(p) == want, "stack_probe(%s) should be %d", name, want);
}

static void test_probe(void) {
    uint8_t px[4] = {1, 2, 3, 4};
    make_dir("p_upper");
    write_image("p_upper/A.PNG", 2, 2, 1, VOL_U8, 1, px);
    probe_is("p_upper", 1);
    make_dir("p_tif");
    write_image("p_tif/a.Tiff", 2, 2, 1, VOL_U8, 1, px);
    probe_is("p_tif", 1);
    probe_is("p_tif/a.Tiff", 1);
    probe_is("p_upper/A.PNG", 0); /* a PNG file is no stack (it is one slice) */
    make_dir("p_empty");
    probe_is("p_empty", 0);
    make_dir("p_other");
    write_bytes("p_other/.hidden.png", "wb", "x", 1);
    write_bytes("p_other/notes.txt", "wb", "x", 1);
    write_bytes("p_other/a.jpg", "wb", "x", 1);
    write_bytes("p_other/png", "wb", "x", 1);
    make_dir("p_other/sub.png");
    probe_is("p_other", 0);
    make_symlink("../p_upper/A.PNG", "p_other/link.png");
    probe_is("p_other", 1); /* names and types only: load decides about the symlink */
    probe_is("p_missing", 0);
    probe_is("p_missing.tif", 0);
    write_bytes("p_file.nrrd", "wb", "x", 1);
    probe_is("p_file.nrrd", 0);
    CHECK(stack_probe(NULL) == 0, "stack_probe(NULL)");
}

static void test_png(void) {
    /* s1..s12: strcmp would put s10, s11, s12 before s2 */
    vol *v8 = make_vol(13, 7, 12, VOL_U8);
    make_dir("png8");
    write_dir("png8", "s%d.png", v8, 1);
    load_same("png8", v8);
    vol_free(v8);

    vol *v16 = make_vol(17, 9, 4, VOL_U16);
    make_dir("png16");
    write_dir("png16", "slice_%03d.PNG", v16, 1);
    load_same("png16", v16);

    /* the same samples as grey+alpha (alpha 0 in a third of the pixels) and RGBA */
    make_dir("png16ga");
    write_dir("png16ga", "a%d.png", v16, 2);
    load_same("png16ga", v16);
    make_dir("png16rgba");
    write_dir("png16rgba", "a%d.png", v16, 4);
    load_same("png16rgba", v16);
    vol_free(v16);

    vol *g = make_vol(6, 5, 3, VOL_U8);
    make_dir("pngrgb");
    write_dir("pngrgb", "g%d.png", g, 3);
    load_same("pngrgb", g);
    make_dir("pngga");
    write_dir("pngga", "g%d.png", g, 2);
    load_same("pngga", g);
    vol_free(g);
}

/* Names equal in natural order (a01, a1) fall back to strcmp; digit runs compare as numbers. */
static void test_order(void) {
    make_dir("order");
    const char *names[] = {"order/a1.png",  "order/a01.png", "order/a2.png",
                           "order/a10.png", "order/a9b.png", "order/b.png"};
    const int want_z[] = {1, 0, 2, 4, 3, 5}; /* a01 a1 a2 a9b a10 b */
    for (int i = 0; i < 6; i++) {
        uint8_t px[6];
        memset(px, 10 * (want_z[i] + 1), sizeof px);
        write_image(names[i], 3, 2, 1, VOL_U8, 1, px);
    }
    vol *v = load_ok("order");
    if (v) {
        CHECK(v->nz == 6, "order: nz %d", v->nz);
        for (int k = 0; k < 6 && k < v->nz; k++)
            CHECK(slice_of(v, k)[0] == 10 * (k + 1), "order: slice %d holds %d", k,
                  slice_of(v, k)[0]);
    }
    vol_free(v);
}

static void test_tiff(void) {
    vol *v16 = make_vol(6, 5, 3, VOL_U16);
    make_dir("tif16");
    write_dir("tif16", "t%d.tiff", v16, 1);
    load_same("tif16", v16);
    write_image("m16.tif", v16->nx, v16->ny, v16->nz, VOL_U16, 1, v16->data);
    load_same("m16.tif", v16);
    vol_free(v16);

    vol *v8 = make_vol(9, 4, 5, VOL_U8);
    make_dir("mdir");
    write_image("mdir/m.TIF", v8->nx, v8->ny, v8->nz, VOL_U8, 1, v8->data);
    load_same("mdir", v8); /* a directory holding one multi-page TIFF: its pages */
    vol_free(v8);

    vol *vi = make_vol(7, 6, 4, VOL_I16);
    write_image("mi16.tif", vi->nx, vi->ny, vi->nz, VOL_I16, 1, vi->data);
    load_same("mi16.tif", vi);
    vol_free(vi);

    vol *vf = make_vol(5, 8, 3, VOL_F32);
    write_image("mf.tiff", vf->nx, vf->ny, vf->nz, VOL_F32, 1, vf->data);
    load_same("mf.tiff", vf);
    uint8_t *rgb = with_channels(vf->data, (size_t)vf->nx * vf->ny * vf->nz, 4, 3);
    write_image("mfrgb.tif", vf->nx, vf->ny, vf->nz, VOL_F32, 3, rgb);
    load_same("mfrgb.tif", vf);
    free(rgb);
    vol_free(vf);

    /* by hand: both byte orders, classic and BigTIFF (the reader's header patch differs) */
    vol *h16 = make_vol(5, 4, 3, VOL_U16);
    write_tiff_of("hand_mm.tif", h16, 1, 0, 0);
    load_same("hand_mm.tif", h16);
    write_tiff_of("hand_big.tif", h16, 0, 1, 0);
    load_same("hand_big.tif", h16);
    vol_free(h16);
    vol *hi = make_vol(3, 3, 4, VOL_I16);
    write_tiff_of("hand_bigmm.tif", hi, 1, 1, 0);
    load_same("hand_bigmm.tif", hi);
    vol_free(hi);
    vol *hf = make_vol(4, 2, 2, VOL_F32);
    write_tiff_of("hand_f.tif", hf, 0, 0, 0);
    load_same("hand_f.tif", hf);
    vol_free(hf);
    /* tiled pages (10x7 in a 16x16 tile) take the reader's other path */
    vol *ht = make_vol(10, 7, 3, VOL_U16);
    write_tiff_of("hand_tiled.tif", ht, 1, 0, 1);
    load_same("hand_tiled.tif", ht);
    vol_free(ht);
}

static void test_mismatch(void) {
    uint8_t a[8 * 6], b[8 * 6 * 2];
    memset(a, 7, sizeof a);
    memset(b, 9, sizeof b);
    make_dir("mm_size");
    write_image("mm_size/s1.png", 8, 6, 1, VOL_U8, 1, a);
    write_image("mm_size/s2.png", 8, 6, 1, VOL_U8, 1, a);
    write_image("mm_size/s10.png", 8, 6, 1, VOL_U8, 1, a);
    write_image("mm_size/s3.png", 7, 6, 1, VOL_U8, 1, a);
    expect_fail("mm_size", "mm_size/s3.png: 7x6 8-bit grey", "first slice (s1.png) is 8x6 8-bit",
                "match");

    make_dir("mm_bits");
    write_image("mm_bits/s1.png", 8, 6, 1, VOL_U8, 1, a);
    write_image("mm_bits/s2.png", 8, 6, 1, VOL_U16, 1, b);
    write_image("mm_bits/s3.png", 8, 6, 1, VOL_U8, 1, a);
    expect_fail("mm_bits", "mm_bits/s2.png", "16-bit grey", "is 8x6 8-bit grey");

    make_dir("mm_chan");
    uint8_t rgb[8 * 6 * 3];
    memset(rgb, 7, sizeof rgb);
    write_image("mm_chan/s1.png", 8, 6, 1, VOL_U8, 1, a);
    write_image("mm_chan/s2.png", 8, 6, 1, VOL_U8, 3, rgb);
    expect_fail("mm_chan", "mm_chan/s2.png", "8x6 8-bit RGB", "8x6 8-bit grey");

    /* a page of another size inside one TIFF */
    uint16_t p0[25], p2[20];
    for (int i = 0; i < 25; i++) p0[i] = (uint16_t)(i * 1000);
    for (int i = 0; i < 20; i++) p2[i] = (uint16_t)i;
    tpage pg[3] = {{5, 5, 16, 1, (const uint8_t *)p0, sizeof p0, 0},
                   {5, 5, 16, 1, (const uint8_t *)p0, sizeof p0, 0},
                   {5, 4, 16, 1, (const uint8_t *)p2, sizeof p2, 0}};
    size_t len;
    uint8_t *t = tiff_make(pg, 3, 0, 0, 0, &len);
    CHECK(t && write_bytes("mm_page.tif", "wb", t, len) == 0, "write mm_page.tif");
    free(t);
    expect_fail("mm_page.tif", "mm_page.tif: page 2 is 5x4 16-bit grey", "page 0 is 5x5", NULL);
}

static void test_colour(void) {
    vol *g = make_vol(6, 5, 3, VOL_U8);
    make_dir("colour");
    write_dir("colour", "c%d.png", g, 3);
    size_t n = (size_t)g->nx * g->ny;
    uint8_t *px = with_channels(slice_of(g, 1), n, 1, 3);
    px[(1 * 6 + 4) * 3 + 1] ^= 0x40; /* G of pixel (4, 1) */
    write_image("colour/c2.png", g->nx, g->ny, 1, VOL_U8, 3, px);
    free(px);
    expect_fail("colour", "colour/c2.png: colour slice: pixel (4, 1)", "not scalar data", NULL);

    /* float RGB, B differs, in page 1 of a multi-page file */
    float f[2 * 3 * 2 * 3];
    for (int i = 0; i < 12; i++) f[3 * i] = f[3 * i + 1] = f[3 * i + 2] = 0.5f * (float)i;
    f[(6 + 2) * 3 + 2] = -1.0f;
    write_image("colour.tif", 2, 3, 2, VOL_F32, 3, f);
    expect_fail("colour.tif", "colour.tif: page 1: colour slice: pixel (0, 1)", "= 4, 4, -1", NULL);
    vol_free(g);
}

static void test_truncated(void) {
    vol *v = make_vol(40, 30, 3, VOL_U16);
    make_dir("trunc");
    write_dir("trunc", "s%d.png", v, 1);
    cut_file("trunc/s2.png", file_size("trunc/s2.png") / 2);
    expect_fail("trunc", "trunc/s2.png", "truncated", NULL);
    /* progress knew the total from the first slice, and counted the one slice read */
    char p[256], err[256];
    path_in(p, "trunc");
    vol_progress prog;
    vol_progress_reset(&prog);
    vol *none = stack_load(p, &prog, err);
    CHECK(!none && atomic_load(&prog.total) == v->bytes && atomic_load(&prog.done) == slab_bytes(v),
          "trunc: progress %llu of %llu after a failure at slice 1, want %zu of %zu",
          (unsigned long long)atomic_load(&prog.done), (unsigned long long)atomic_load(&prog.total),
          slab_bytes(v), v->bytes);
    vol_free(none);
    cut_file("trunc/s2.png", 5);
    expect_fail("trunc", "trunc/s2.png: 5 bytes: too short", NULL, NULL);
    cut_file("trunc/s2.png", 0);
    expect_fail("trunc", "trunc/s2.png", "empty file", NULL);

    /* pixels cut inside the last page, every directory intact */
    tpage pg[3];
    for (int k = 0; k < 3; k++) pg[k] = (tpage){40, 30, 16, 1, slice_of(v, k), slab_bytes(v), 0};
    size_t len;
    uint8_t *t = tiff_make(pg, 3, 0, 0, 0, &len);
    CHECK(t && write_bytes("trunc_px.tif", "wb", t, len) == 0, "write trunc_px.tif");
    cut_file("trunc_px.tif", (off_t)(len - slab_bytes(v) / 2));
    expect_fail("trunc_px.tif", "trunc_px.tif: page 2: cannot read the pixels", NULL, NULL);
    /* the chain: page 1's directory past the end */
    CHECK(write_bytes("trunc_ifd.tif", "wb", t, len) == 0, "write trunc_ifd.tif");
    cut_file("trunc_ifd.tif", (off_t)(8 + 2 + 10 * 12 + 4 + slab_bytes(v) + 20));
    expect_fail("trunc_ifd.tif", "trunc_ifd.tif: truncated: page 1's directory", NULL, NULL);
    free(t);
    /* a chain that loops back */
    t = tiff_make(pg, 3, 1, 0, 1, &len);
    CHECK(t && write_bytes("loop.tif", "wb", t, len) == 0, "write loop.tif");
    free(t);
    expect_fail("loop.tif", "loop.tif: the directory after page 2 is page 0's again", "loops",
                NULL);

    /* an OpenImageIO-written multi-page TIFF cut in half */
    write_image("trunc_oiio.tif", v->nx, v->ny, v->nz, VOL_U16, 1, v->data);
    cut_file("trunc_oiio.tif", file_size("trunc_oiio.tif") / 2);
    expect_fail("trunc_oiio.tif", "trunc_oiio.tif: ", NULL, NULL);

    write_bytes("text.tif", "wb", "hello, world\n", 13);
    expect_fail("text.tif", "text.tif: not a PNG or TIFF file", NULL, NULL);
    vol_free(v);
}

static void test_counts(void) {
    uint8_t px[12];
    memset(px, 3, sizeof px);
    make_dir("one");
    write_image("one/only.png", 4, 3, 1, VOL_U8, 1, px);
    expect_fail("one", "one: holds one slice file (only.png", "at least 2", NULL);
    write_image("one.tif", 4, 3, 1, VOL_U8, 1, px);
    expect_fail("one.tif", "one.tif: holds one image", "at least 2", NULL);
    make_dir("empty");
    expect_fail("empty", "empty: no .png, .tif or .tiff slices", NULL, NULL);
    make_dir("nothing");
    write_bytes("nothing/.s1.png", "wb", "x", 1);
    write_bytes("nothing/s2.jpg", "wb", "x", 1);
    expect_fail("nothing", "nothing: no .png", NULL, NULL);

    /* a multi-page TIFF among other slice files */
    make_dir("mixed");
    write_image("mixed/s1.png", 4, 3, 1, VOL_U8, 1, px);
    uint8_t two[24];
    memset(two, 5, sizeof two);
    write_image("mixed/s2.tif", 4, 3, 2, VOL_U8, 1, two);
    expect_fail("mixed", "mixed/s2.tif: holds 2 pages", "its own path", NULL);

    /* hidden files, other names, a subdirectory named like a slice: ignored */
    make_dir("ignored");
    write_image("ignored/s1.png", 4, 3, 1, VOL_U8, 1, px);
    write_image("ignored/s2.png", 4, 3, 1, VOL_U8, 1, px);
    write_bytes("ignored/.s0.png", "wb", "not an image", 12);
    write_bytes("ignored/readme.txt", "wb", "x", 1);
    make_dir("ignored/s3.png");
    vol *v = load_ok("ignored");
    CHECK(v && v->nz == 2, "ignored: %d slices, want 2", v ? v->nz : -1);
    vol_free(v);

    /* more pages than a volume may have slices: the reader stops counting at the cap */
    enum { NP = VOL_MAX_DIM + 1 };
    tpage *pg = malloc(sizeof *pg * NP);
    uint8_t four[4] = {1, 2, 3, 4};
    for (int i = 0; pg && i < NP; i++) pg[i] = (tpage){2, 2, 8, 1, four, 4, 0};
    size_t len = 0;
    uint8_t *t = pg ? tiff_make(pg, NP, 0, 0, 0, &len) : NULL;
    CHECK(t && write_bytes("many.tif", "wb", t, len) == 0, "write many.tif");
    free(t);
    free(pg);
    expect_fail("many.tif", "many.tif: 16385 pages or more", "16384", NULL);

    /* more slice files than a volume may have slices (never opened: empty files do) */
    char dir[256], p[300];
    path_in(dir, "manyfiles");
    CHECK(mkdir(dir, 0700) == 0, "mkdir %s", dir);
    for (int i = 0; i <= VOL_MAX_DIM; i++) {
        snprintf(p, sizeof p, "%s/f%05d.png", dir, i);
        FILE *f = fopen(p, "wb");
        if (f) fclose(f);
    }
    expect_fail("manyfiles", "manyfiles: more than 16384 slice files", NULL, NULL);
    for (int i = 0; i <= VOL_MAX_DIM; i++) {
        snprintf(p, sizeof p, "%s/f%05d.png", dir, i);
        unlink(p);
    }
    CHECK(rmdir(dir) == 0, "rmdir %s", dir);
}

static void test_types(void) {
    uint8_t raw[64];
    for (int i = 0; i < 64; i++) raw[i] = (uint8_t)(i * 7);
    struct {
        const char *name;
        int bits, sfmt;
        size_t len;
        const char *msg;
    } bad[] = {
        {"t12.tif", 12, 1, 6 * 2, "12-bit samples are not supported"}, /* 4x2 at 12 bits */
        {"t32.tif", 32, 1, 32, "32-bit samples are not supported"},
        {"t64f.tif", 64, 3, 64, "64-bit float samples are not supported"},
        {"ts8.tif", 8, 2, 8, "signed 8-bit samples are not supported"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        tpage pg[2] = {{4, 2, bad[i].bits, bad[i].sfmt, raw, bad[i].len, 0},
                       {4, 2, bad[i].bits, bad[i].sfmt, raw, bad[i].len, 0}};
        size_t len;
        uint8_t *t = tiff_make(pg, 2, 0, 0, 0, &len);
        CHECK(t && write_bytes(bad[i].name, "wb", t, len) == 0, "write %s", bad[i].name);
        free(t);
        char want[64];
        snprintf(want, sizeof want, "%s: page 0: ", bad[i].name);
        expect_fail(bad[i].name, want, bad[i].msg, NULL);
    }

    float f[2 * 2 * 3];
    for (int i = 0; i < 12; i++) f[i] = (float)i;
    f[4 + 3] = NAN; /* page 1, pixel (1, 1) */
    write_image("nan.tif", 2, 2, 3, VOL_F32, 1, f);
    expect_fail("nan.tif", "nan.tif: page 1: sample (1, 1) is nan", "finite", NULL);

    uint8_t thin[5 * 2];
    memset(thin, 1, sizeof thin);
    write_image("thin.tif", 1, 5, 2, VOL_U8, 1, thin);
    expect_fail("thin.tif", "thin.tif: page 0: 1x5 pixels", "2..16384", NULL);
}

static void test_symlinks(void) {
    uint8_t px[6] = {1, 2, 3, 4, 5, 6}, qx[6] = {9, 9, 9, 9, 9, 9};
    write_image("outside.png", 3, 2, 1, VOL_U8, 1, px);
    make_dir("links_out");
    write_image("links_out/s1.png", 3, 2, 1, VOL_U8, 1, px);
    write_image("links_out/s2.png", 3, 2, 1, VOL_U8, 1, px);
    make_symlink("../outside.png", "links_out/s3.png");
    expect_fail("links_out", "links_out/s3.png: a symlink to", "outside the directory", NULL);

    make_dir("links_in");
    write_image("links_in/s1.png", 3, 2, 1, VOL_U8, 1, px);
    write_image("links_in/s2.png", 3, 2, 1, VOL_U8, 1, qx);
    make_symlink("s1.png", "links_in/s3.png");
    vol *v = load_ok("links_in");
    CHECK(v && v->nz == 3 && !memcmp(slice_of(v, 2), px, 6) && !memcmp(slice_of(v, 1), qx, 6),
          "links_in: a symlink inside the directory is a slice");
    vol_free(v);

    make_dir("links_broken");
    write_image("links_broken/s1.png", 3, 2, 1, VOL_U8, 1, px);
    write_image("links_broken/s2.png", 3, 2, 1, VOL_U8, 1, px);
    make_symlink("gone.png", "links_broken/s3.png");
    expect_fail("links_broken", "links_broken/s3.png: broken symlink", NULL, NULL);
}

/* ---- parallel loads ---- */

typedef struct {
    const char *name;
    const vol *want;
    int ok;
} par_job;

static void *par_worker(void *arg) {
    par_job *j = arg;
    j->ok = 1;
    for (int r = 0; r < 4; r++) {
        char p[256], err[256];
        path_in(p, j->name);
        vol *v = stack_load(p, NULL, err);
        if (!v || v->bytes != j->want->bytes || memcmp(v->data, j->want->data, v->bytes) != 0)
            j->ok = 0;
        vol_free(v);
    }
    return NULL;
}

static void test_parallel(void) {
    enum { NT = 4 };
    vol *want[NT] = {make_vol(20, 10, 6, VOL_U8), make_vol(11, 12, 5, VOL_U16),
                     make_vol(9, 9, 7, VOL_I16), make_vol(8, 7, 6, VOL_F32)};
    make_dir("par0");
    write_dir("par0", "s%d.png", want[0], 1);
    make_dir("par1");
    write_dir("par1", "s%d.tif", want[1], 1);
    for (int i = 2; i < NT; i++) {
        char name[32];
        snprintf(name, sizeof name, "par%d.tif", i);
        write_image(name, want[i]->nx, want[i]->ny, want[i]->nz, want[i]->type, 1, want[i]->data);
    }
    par_job jobs[NT] = {{"par0", want[0], 0},
                        {"par1", want[1], 0},
                        {"par2.tif", want[2], 0},
                        {"par3.tif", want[3], 0}};
    pthread_t t[NT];
    int started[NT];
    for (int i = 0; i < NT; i++)
        started[i] = pthread_create(&t[i], NULL, par_worker, &jobs[i]) == 0;
    for (int i = 0; i < NT; i++) {
        if (started[i]) pthread_join(t[i], NULL);
        CHECK(started[i] && jobs[i].ok, "parallel load of %s", jobs[i].name);
        vol_free(want[i]);
    }
}

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

/* Many pages: every one in its place (each holds its own index), and the time printed. */
static void test_many_pages(void) {
    enum { NP = 2000 };
    uint16_t *px = malloc(sizeof *px * 4 * NP);
    if (!px) return;
    for (int k = 0; k < NP; k++)
        for (int i = 0; i < 4; i++) px[4 * k + i] = (uint16_t)(k * 4 + i);
    /* by hand: OpenImageIO (libtiff) takes ~3 s to write 2000 pages, walking the directory
     * chain from the start to append each one */
    tpage *pg = malloc(sizeof *pg * NP);
    for (int k = 0; pg && k < NP; k++)
        pg[k] = (tpage){2, 2, 16, 1, (const uint8_t *)(px + 4 * k), 8, 0};
    size_t len = 0;
    uint8_t *t = pg ? tiff_make(pg, NP, 0, 0, 0, &len) : NULL;
    CHECK(t && write_bytes("pages2000.tif", "wb", t, len) == 0, "write pages2000.tif");
    free(t);
    free(pg);
    double t0 = now_ms();
    vol *v = load_ok("pages2000.tif");
    double t1 = now_ms();
    CHECK(v && v->nz == NP && !memcmp(v->data, px, sizeof *px * 4 * NP),
          "pages2000.tif: pages out of place");
    printf("test_stack: a %d-page TIFF loads in %.0f ms\n", NP, t1 - t0);
    vol_free(v);
    free(px);
}

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray_stack_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return 1;
    }
    test_no_reader(); /* registers enc_stack_reader() */
    test_probe();
    test_png();
    test_order();
    test_tiff();
    test_mismatch();
    test_colour();
    test_truncated();
    test_counts();
    test_types();
    test_symlinks();
    test_parallel();
    test_many_pages();
    stack_set_reader(NULL);
    expect_fail("png8", "png8: no image reader registered", NULL, NULL);

    CHECK(nmade < 256, "tmpdir.h tracks at most 256 names; %d used", nmade);
    for (int i = nmade - 1; i >= 0; i--) { /* files before their directories */
        char p[256];
        path_in(p, made[i]);
        if (unlink(p) != 0) rmdir(p);
    }
    CHECK(rmdir(tmpdir) == 0, "temp dir %s left behind (unexpected files?)", tmpdir);
    return CHECK_DONE();
}
