/* stack_load.c - image stacks into volumes (what a stack is and what it becomes: stack_load.h).
 *
 * Three steps. (1) The slice files: the path itself, or the directory's matching entries,
 * filtered (hidden names, entries that are not regular files), checked (a symlink must stay
 * inside the directory) and put in natural order; their count is capped before any is opened.
 * (2) The first slice decides shape and sample type; the volume is allocated from it after the
 * overflow-checked count, and progress learns the total. (3) Every slice is described by the
 * reader and compared with the first before a byte is read (so a different shape can never
 * overrun the slab), then read straight into its z slab (grey) or through one slice of scratch
 * (grey+alpha, RGB(A): channel 0 is kept, after the R == G == B check), checked for non-finite
 * floats (vol_finish would say so too, but not which file) and added to progress.
 *
 * PNG and TIFF are not known here, only what the registered stack_reader reports: the rules
 * above hold for any reader, and core stays free of image libraries (proto/encode.cpp holds
 * the OpenImageIO one). */
#include "stack_load.h"
#include "sample_io.h"

#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

/* Set once at start-up by the program (stack_load.h); atomic so that the store and the loads
 * running on other threads are well defined. */
static _Atomic(const stack_reader *) registered;

void stack_set_reader(const stack_reader *r) {
    atomic_store(&registered, r);
}

static int ends_with(const char *s, const char *suffix) {
    size_t n = strlen(s), m = strlen(suffix);
    return n > m && strcasecmp(s + n - m, suffix) == 0;
}

static int is_tiff_name(const char *s) {
    return ends_with(s, ".tif") || ends_with(s, ".tiff");
}

/* A directory entry's name that makes it a slice (if it is a regular file). */
static int is_slice_name(const char *name) {
    return name[0] != '.' && (ends_with(name, ".png") || is_tiff_name(name));
}

/* dir/name into out; -1 when it does not fit. */
static int join(char *out, size_t cap, const char *dir, const char *name) {
    size_t l = strlen(dir);
    int w = snprintf(out, cap, "%s%s%s", dir, l && dir[l - 1] == '/' ? "" : "/", name);
    return w < 0 || (size_t)w >= cap ? -1 : 0;
}

int stack_probe(const char *path) {
    struct stat st;
    if (!path || stat(path, &st) != 0) return 0;
    if (!S_ISDIR(st.st_mode)) return S_ISREG(st.st_mode) && is_tiff_name(path);
    DIR *d = opendir(path);
    if (!d) return 0;
    int found = 0;
    char full[PATH_MAX];
    for (struct dirent *e; !found && (e = readdir(d)) != NULL;) {
        if (!is_slice_name(e->d_name)) continue;
        if (e->d_type == DT_REG)
            found = 1;
        else if (e->d_type == DT_LNK || e->d_type == DT_UNKNOWN)
            found = join(full, sizeof full, path, e->d_name) == 0 && stat(full, &st) == 0 &&
                    S_ISREG(st.st_mode);
    }
    closedir(d);
    return found;
}

/* ---- the slice files of a directory ---- */

typedef struct {
    char **names;
    int n, cap;
} name_list;

static void names_free(name_list *l) {
    for (int i = 0; i < l->n; i++) free(l->names[i]);
    free(l->names);
    l->names = NULL;
    l->n = l->cap = 0;
}

static int names_add(name_list *l, const char *name) {
    if (l->n == l->cap) {
        int cap = l->cap ? 2 * l->cap : 64;
        char **p = realloc(l->names, (size_t)cap * sizeof *p);
        if (!p) return -1;
        l->names = p, l->cap = cap;
    }
    if (!(l->names[l->n] = strdup(name))) return -1;
    l->n++;
    return 0;
}

/* Natural order: runs of digits compare by value (leading zeros aside), everything else byte by
 * byte; names that tie this way (s01, s1) fall back to strcmp so the order is total. */
static int natural_cmp(const char *a, const char *b) {
    while (*a && *b) {
        if (*a >= '0' && *a <= '9' && *b >= '0' && *b <= '9') {
            while (*a == '0') a++;
            while (*b == '0') b++;
            size_t la = 0, lb = 0;
            while (a[la] >= '0' && a[la] <= '9') la++;
            while (b[lb] >= '0' && b[lb] <= '9') lb++;
            if (la != lb) return la < lb ? -1 : 1;
            int c = memcmp(a, b, la);
            if (c) return c;
            a += la, b += lb;
        } else {
            if (*a != *b) return (unsigned char)*a < (unsigned char)*b ? -1 : 1;
            a++, b++;
        }
    }
    return *a ? 1 : *b ? -1 : 0;
}

static int name_order(const void *pa, const void *pb) {
    const char *a = *(const char *const *)pa, *b = *(const char *const *)pb;
    int c = natural_cmp(a, b);
    return c ? c : strcmp(a, b);
}

/* The directory's slice files, sorted. Symlinks are followed only to files inside the
 * directory: one leading out would let a catalog entry read any image on the machine. */
static int list_slices(const char *dir, name_list *l, char err[256]) {
    DIR *d = opendir(dir);
    if (!d) {
        sio_fail(err, dir, "cannot open the directory: %s", strerror(errno));
        return -1;
    }
    char *rdir = NULL;
    int rc = -1;
    char full[PATH_MAX];
    for (;;) {
        errno = 0;
        struct dirent *e = readdir(d);
        if (!e) {
            if (errno) {
                sio_fail(err, dir, "cannot read the directory: %s", strerror(errno));
                goto out;
            }
            break;
        }
        if (!is_slice_name(e->d_name)) continue;
        if (join(full, sizeof full, dir, e->d_name) != 0) {
            sio_fail(err, dir, "the path of %.60s is too long", e->d_name);
            goto out;
        }
        struct stat st;
        if (lstat(full, &st) != 0) {
            sio_fail(err, full, "cannot stat: %s", strerror(errno));
            goto out;
        }
        if (S_ISLNK(st.st_mode)) {
            if (stat(full, &st) != 0) {
                sio_fail(err, full, "broken symlink: %s", strerror(errno));
                goto out;
            }
            if (!rdir && !(rdir = realpath(dir, NULL))) {
                sio_fail(err, dir, "cannot resolve the directory: %s", strerror(errno));
                goto out;
            }
            char *rfile = realpath(full, NULL);
            if (!rfile) {
                sio_fail(err, full, "cannot resolve the symlink: %s", strerror(errno));
                goto out;
            }
            int in = sio_under(rdir, rfile);
            if (!in)
                sio_fail(err, full,
                         "a symlink to %.80s, outside the directory (slices must lie in it)",
                         rfile);
            free(rfile);
            if (!in) goto out;
        }
        if (!S_ISREG(st.st_mode)) continue; /* a subdirectory or device with a slice's name */
        if (l->n == VOL_MAX_DIM) {
            sio_fail(err, dir, "more than %d slice files (a volume has at most %d slices)",
                     VOL_MAX_DIM, VOL_MAX_DIM);
            goto out;
        }
        if (names_add(l, e->d_name) != 0) {
            sio_fail(err, dir, "out of memory for the file list");
            goto out;
        }
    }
    if (l->n > 1) qsort(l->names, (size_t)l->n, sizeof *l->names, name_order);
    rc = 0;
out:
    free(rdir);
    closedir(d);
    return rc;
}

/* ---- what a page holds ---- */

static const char *layout_name(int channels) {
    static const char *const names[] = {"grey", "grey+alpha", "RGB", "RGBA"};
    return channels >= 1 && channels <= 4 ? names[channels - 1] : NULL;
}

/* "64x48 16-bit grey", "64x48 32-bit float RGB", "64x48 16-bit signed 5-channel" */
static void describe(const stack_image_info *in, char out[72]) {
    const char *lay = layout_name(in->channels);
    char chans[24];
    if (!lay) snprintf(chans, sizeof chans, "%d-channel", in->channels);
    snprintf(out, 72, "%dx%d %d-bit %s%s", in->width, in->height, in->bits,
             in->is_float    ? "float "
             : in->is_signed ? "signed "
                             : "",
             lay ? lay : chans);
}

static int same_shape(const stack_image_info *a, const stack_image_info *b) {
    return a->width == b->width && a->height == b->height && a->channels == b->channels &&
           a->bytes == b->bytes && a->bits == b->bits && a->is_float == b->is_float &&
           a->is_signed == b->is_signed;
}

/* The volume type for a page's samples; -1 with why for the types we do not take. */
static int sample_type(const stack_image_info *in, vol_type *t, char why[160]) {
    if (in->is_float) {
        if (in->bytes == 4 && in->bits == 32) {
            *t = VOL_F32;
            return 0;
        }
        snprintf(why, 160, "%d-bit float samples are not supported (float slices must be 32-bit)",
                 in->bits);
        return -1;
    }
    if (in->bytes == 1 && in->bits == 8 && !in->is_signed) {
        *t = VOL_U8;
        return 0;
    }
    if (in->bytes == 2 && in->bits == 16) {
        *t = in->is_signed ? VOL_I16 : VOL_U16;
        return 0;
    }
    snprintf(why, 160,
             "%s%d-bit samples are not supported (8- or 16-bit integers, signed 16-bit, or 32-bit "
             "float)",
             in->is_signed ? "signed " : "", in->bits);
    return -1;
}

/* One sample as text, for messages. */
static void sample_text(const uint8_t *p, vol_type t, char out[16]) {
    switch (t) {
    case VOL_U8:
        snprintf(out, 16, "%u", (unsigned)p[0]);
        break;
    case VOL_U16: {
        uint16_t v;
        memcpy(&v, p, 2);
        snprintf(out, 16, "%u", (unsigned)v);
        break;
    }
    case VOL_I16: {
        int16_t v;
        memcpy(&v, p, 2);
        snprintf(out, 16, "%d", (int)v);
        break;
    }
    default: {
        float v;
        memcpy(&v, p, 4);
        snprintf(out, 16, "%g", (double)v);
        break;
    }
    }
}

/* Channel 0 of `channels`-channel pixels at src into dst; with 3 or more channels only when
 * R == G == B (bitwise) in every pixel. -1 with why naming the first pixel that differs. */
static int keep_grey(const uint8_t *src, uint8_t *dst, const stack_image_info *in, vol_type t,
                     char why[160]) {
    const size_t b = (size_t)in->bytes, px = (size_t)in->channels * b;
    const size_t n = (size_t)in->width * (size_t)in->height;
    for (size_t i = 0; i < n; i++, src += px, dst += b) {
        if (in->channels >= 3 &&
            (memcmp(src, src + b, b) != 0 || memcmp(src, src + 2 * b, b) != 0)) {
            char r[16], g[16], bl[16];
            sample_text(src, t, r);
            sample_text(src + b, t, g);
            sample_text(src + 2 * b, t, bl);
            snprintf(why, 160,
                     "colour slice: pixel (%d, %d) is R, G, B = %s, %s, %s; colour is not "
                     "scalar data (save the slices as greyscale)",
                     (int)(i % (size_t)in->width), (int)(i / (size_t)in->width), r, g, bl);
            return -1;
        }
        memcpy(dst, src, b);
    }
    return 0;
}

static int all_finite(const float *p, const stack_image_info *in, char why[160]) {
    const size_t n = (size_t)in->width * (size_t)in->height;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(p[i])) {
            snprintf(why, 160, "sample (%d, %d) is %g: samples must be finite",
                     (int)(i % (size_t)in->width), (int)(i / (size_t)in->width), (double)p[i]);
            return -1;
        }
    return 0;
}

/* "page 3: " for a multi-page file, "" for a file that is one slice. */
static const char *page_label(int multi, int page, char out[24]) {
    if (!multi) return "";
    snprintf(out, 24, "page %d: ", page);
    return out;
}

static const char *base_name(const char *p) {
    const char *s = strrchr(p, '/');
    return s ? s + 1 : p;
}

vol *stack_load(const char *path, vol_progress *prog, char err[256]) {
    if (!path || !*path) {
        snprintf(err, 256, "stack_load: no path");
        return NULL;
    }
    const stack_reader *rd = atomic_load(&registered);
    if (!rd || !rd->open || !rd->page || !rd->read || !rd->close) {
        sio_fail(err, path,
                 "no image reader registered (the program must call "
                 "stack_set_reader(enc_stack_reader()) at start-up)");
        return NULL;
    }
    struct stat st;
    if (stat(path, &st) != 0) {
        sio_fail(err, path, "cannot open: %s", strerror(errno));
        return NULL;
    }
    const int is_dir = S_ISDIR(st.st_mode);
    if (!is_dir && !S_ISREG(st.st_mode)) {
        sio_fail(err, path, "not a regular file or a directory");
        return NULL;
    }

    name_list names = {0};
    vol *v = NULL;
    void *fh = NULL;
    uint8_t *scratch = NULL;
    char fpath[PATH_MAX], why[160] = "", pl[24];
    if (is_dir) {
        if (list_slices(path, &names, err) != 0) goto fail;
        if (names.n == 0) {
            sio_fail(err, path, "no .png, .tif or .tiff slices in the directory");
            goto fail;
        }
        if (join(fpath, sizeof fpath, path, names.names[0]) != 0) {
            sio_fail(err, path, "the path of %.60s is too long", names.names[0]);
            goto fail;
        }
    } else if (snprintf(fpath, sizeof fpath, "%s", path) >= (int)sizeof fpath) {
        sio_fail(err, path, "path too long");
        goto fail;
    }
    const int nfiles = is_dir ? names.n : 1;
    const int multi = nfiles == 1; /* one file: its pages are the slices */

    /* The first slice decides the volume. */
    stack_image_info first;
    if (!(fh = rd->open(fpath, why)) || rd->page(fh, 0, &first, why) != 0) {
        sio_fail(err, fpath, "%s", why);
        goto fail;
    }
    if (!multi && first.pages != 1) {
        sio_fail(err, fpath,
                 "holds %d pages; in a directory of several slice files each must be one image "
                 "(load a multi-page TIFF by its own path)",
                 first.pages);
        goto fail;
    }
    const int nz = multi ? first.pages : nfiles;
    if (nz < 2) {
        if (is_dir)
            sio_fail(err, path,
                     "holds one slice file (%.80s, a single image): a volume needs at least 2 "
                     "slices",
                     names.names[0]);
        else
            sio_fail(err, path, "holds one image: a volume needs at least 2 slices");
        goto fail;
    }
    if (nz > VOL_MAX_DIM) {
        sio_fail(err, fpath, "%d pages or more, more than the %d slices a volume may have", nz,
                 VOL_MAX_DIM);
        goto fail;
    }
    if (first.width < 2 || first.height < 2 || first.width > VOL_MAX_DIM ||
        first.height > VOL_MAX_DIM) {
        sio_fail(err, fpath, "%s%dx%d pixels: slices need 2..%d per side", page_label(multi, 0, pl),
                 first.width, first.height, VOL_MAX_DIM);
        goto fail;
    }
    if (!layout_name(first.channels)) {
        sio_fail(err, fpath, "%s%d channels: slices must be grey, grey+alpha, RGB or RGBA",
                 page_label(multi, 0, pl), first.channels);
        goto fail;
    }
    vol_type t;
    if (sample_type(&first, &t, why) != 0) {
        sio_fail(err, fpath, "%s%s", page_label(multi, 0, pl), why);
        goto fail;
    }
    const int n[3] = {first.width, first.height, nz};
    if (sio_check_count(n, path, err) != 0) goto fail;
    char verr[256];
    if (!(v = vol_new(n[0], n[1], n[2], t, 1.0, 1.0, 1.0, verr))) {
        sio_fail(err, path, "%s", verr);
        goto fail;
    }
    /* <= 2^28 pixels * 4 channels * 4 bytes: no overflow in size_t (64-bit) */
    const size_t pixels = (size_t)n[0] * (size_t)n[1];
    const size_t slab = pixels * vol_type_size(t);
    if (first.channels > 1) {
        if (pixels > SIZE_MAX / (size_t)first.channels / (size_t)first.bytes ||
            !(scratch = malloc(pixels * (size_t)first.channels * (size_t)first.bytes))) {
            sio_fail(err, fpath, "out of memory for one %dx%d slice", n[0], n[1]);
            goto fail;
        }
    }
    vol_progress_expect(prog, v->bytes);
    vol_progress_expect_finish(prog, v->bytes);

    for (int k = 0; k < nz; k++) {
        const int page = multi ? k : 0;
        stack_image_info in = first;
        if (k > 0 && !multi) {
            rd->close(fh);
            fh = NULL;
            if (join(fpath, sizeof fpath, path, names.names[k]) != 0) {
                sio_fail(err, path, "the path of %.60s is too long", names.names[k]);
                goto fail;
            }
            if (!(fh = rd->open(fpath, why))) {
                sio_fail(err, fpath, "%s", why);
                goto fail;
            }
        }
        if (k > 0 && rd->page(fh, page, &in, why) != 0) {
            sio_fail(err, fpath, "%s%s", page_label(multi, page, pl), why);
            goto fail;
        }
        if (!multi && in.pages != 1) {
            sio_fail(err, fpath,
                     "holds %d pages; in a directory of several slice files each must be one "
                     "image (load a multi-page TIFF by its own path)",
                     in.pages);
            goto fail;
        }
        if (!same_shape(&in, &first)) {
            char a[72], b[72];
            describe(&in, a);
            describe(&first, b);
            if (multi)
                sio_fail(err, fpath, "page %d is %s, but page 0 is %s: all slices must match", page,
                         a, b);
            else
                sio_fail(err, fpath, "%s, but the first slice (%.60s) is %s: all slices must match",
                         a, base_name(names.names[0]), b);
            goto fail;
        }
        void *slice = (uint8_t *)v->data + (size_t)k * slab;
        if (rd->read(fh, scratch ? scratch : slice, why) != 0 ||
            (scratch && keep_grey(scratch, slice, &in, t, why) != 0) ||
            (t == VOL_F32 && all_finite(slice, &in, why) != 0)) {
            sio_fail(err, fpath, "%s%s", page_label(multi, page, pl), why);
            goto fail;
        }
        vol_progress_add(prog, slab);
    }
    rd->close(fh);
    fh = NULL;
    if (vol_finish_watch(v, prog, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        goto fail;
    }
    free(scratch);
    names_free(&names);
    return v;
fail:
    if (fh) rd->close(fh);
    free(scratch);
    names_free(&names);
    vol_free(v);
    return NULL;
}
