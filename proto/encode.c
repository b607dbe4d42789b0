/* encode.c - proto/encode.h: checks every argument, writes raw floats and files itself, PNG
 * (frames and slices) and JPEG through libpng and libjpeg (encode_png.c, encode_jpeg.c), and
 * everything else (EXR, decoding, TIFF slices, reading image stacks) through the image module,
 * a shared object built from encode_oiio.cpp around OpenImageIO that is opened with dlopen the
 * first time it is needed.
 *
 * Why a module: OpenImageIO's Debian build pulls in ~260 shared libraries, and resolving them
 * cost every start of every program ~0.6 s before main() ran. Now a program pays that only when
 * it asks for EXR, decodes an image or loads an image stack; cohray-render --help and a PNG or
 * JPEG render never load it. The server opens it at start (enc_module_load) so that a broken
 * install fails there, not on the first EXR.
 *
 * Where the module is: $COHRAY_IMAGE_MODULE when set (tests, a moved install), else the path
 * the build gave (COHRAY_IMAGE_MODULE_PATH: the absolute path of $(BIN)/cohray-image.so, so
 * bin/, build/tests/ and build-asan/ each find the module of their own build). The fuzz build
 * links the module's code into the program instead (COHRAY_IMAGE_STATIC).
 *
 * The module is opened once per process (pthread_once) and never closed; a failure to open it
 * is remembered and reported by every call that needs it. */
#include "encode.h"

#include <dlfcn.h>
#include <errno.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "../core/errmsg.h"
#include "../core/image.h"
#include "../core/stack_load.h"
#include "encode_codecs.h"

#ifndef COHRAY_IMAGE_MODULE_PATH
#define COHRAY_IMAGE_MODULE_PATH "cohray-image.so"
#endif

/* ---- the image module ----------------------------------------------------------------------- */

static pthread_once_t module_once = PTHREAD_ONCE_INIT;
static const enc_module *module; /* set once by module_open, NULL if it failed */
static char module_error[256];   /* why it failed */

const char *enc_module_path(void) {
    const char *env = getenv("COHRAY_IMAGE_MODULE");
    return env && *env ? env : COHRAY_IMAGE_MODULE_PATH;
}

static void module_open(void) {
#ifdef COHRAY_IMAGE_STATIC
    module = cohray_image_module();
#else
    const char *path = enc_module_path();
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    const enc_module *(*get)(void) = NULL;
    if (!h) {
        /* dlerror() names the file and says why (missing, or a library it needs). */
        snprintf(module_error, sizeof module_error,
                 "cannot load the image module (run make, or set COHRAY_IMAGE_MODULE to its "
                 "path): %s",
                 dlerror());
        return;
    }
    *(void **)&get = dlsym(h, ENC_MODULE_SYMBOL);
    const enc_module *m = get ? get() : NULL;
    if (!m || m->abi != ENC_MODULE_ABI) {
        snprintf(module_error, sizeof module_error,
                 "the image module %.120s is not this build's (%s): run make to rebuild it", path,
                 !get ? "no " ENC_MODULE_SYMBOL : "another version");
        dlclose(h);
        return;
    }
    module = m;
#endif
}

/* The module, or NULL with err (256 bytes; may be NULL) saying why and what to do. */
static const enc_module *need_module(char *err) {
    pthread_once(&module_once, module_open);
    if (!module) errmsg_set(err, "%s", module_error);
    return module;
}

int enc_module_load(char err[256]) {
    if (err) err[0] = '\0';
    return need_module(err) ? 0 : -1;
}

/* ---- encoding ---------------------------------------------------------------------------- */

static const char *fmt_name(enc_format fmt) {
    switch (fmt) {
    case ENC_PNG:
        return "png";
    case ENC_JPEG:
        return "jpeg";
    case ENC_EXR:
        return "exr";
    case ENC_RAW:
        return "raw";
    }
    return "?";
}

static int little_endian_host(void) {
    const uint32_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 1;
}

/* n = w*h pixels with n*16 bytes (float RGBA) within size_t. */
static int pixel_count(int w, int h, size_t *n) {
    size_t sw = (size_t)w, sh = (size_t)h;
    if (sh != 0 && sw > SIZE_MAX / sh) return -1;
    size_t p = sw * sh;
    if (p > SIZE_MAX / (4 * sizeof(float))) return -1;
    *n = p;
    return 0;
}

/* Float RGBA to little-endian bytes, or back: the swap is its own inverse. */
static void copy_f32_le(unsigned char *dst, const unsigned char *src, size_t nfloats) {
    if (little_endian_host()) {
        memcpy(dst, src, nfloats * 4);
        return;
    }
    for (size_t i = 0; i < nfloats; i++) {
        dst[4 * i + 0] = src[4 * i + 3];
        dst[4 * i + 1] = src[4 * i + 2];
        dst[4 * i + 2] = src[4 * i + 1];
        dst[4 * i + 3] = src[4 * i + 0];
    }
}

/* 8-bit PNG or JPEG: the values of core/image.h (round(255*clamp(v,0,1)), no gamma), so every
 * 8-bit output in the project rounds the same way. An opaque frame (the usual case: an opaque
 * background) goes to PNG as RGB: the same pixels to any reader, a quarter less to compress. */
static int encode_8bit(enc_format fmt, const float *rgba, int width, int height, size_t n,
                       int quality, unsigned char **out, size_t *out_len, char *err) {
    int nch = 3;
    if (fmt == ENC_PNG)
        for (size_t i = 0; i < n && nch == 3; i++)
            if (img_to_u8(rgba[i * 4 + 3]) != 255) nch = 4;
    uint8_t *u8 = malloc(n * (size_t)nch);
    if (!u8) {
        errmsg_set(err, "encode %s: out of memory (%zu pixels)", fmt_name(fmt), n);
        return -1;
    }
    img_to_u8_buf(rgba, n, nch, u8);
    char e[256];
    int rc = fmt == ENC_PNG ? enc_png_write(u8, width, height, nch, 8, out, out_len, e)
                            : enc_jpeg_write(u8, width, height, quality, out, out_len, e);
    free(u8);
    if (rc) errmsg_set(err, "%s", e);
    return rc;
}

void enc_f32_to_le(unsigned char *dst, const float *src, size_t n) {
    copy_f32_le(dst, (const unsigned char *)src, n);
}

int enc_encode_grey_png(const unsigned char *grey, int width, int height, unsigned char **out,
                        size_t *out_len, char err[256]) {
    if (err) err[0] = '\0';
    if (!out || !out_len || !grey) {
        errmsg_set(err, "encode png: NULL buffer");
        return -1;
    }
    *out = NULL;
    *out_len = 0;
    if (width < 1 || height < 1 || width > ENC_MAX_DIM || height > ENC_MAX_DIM) {
        errmsg_set(err, "encode png: image size %dx%d out of range (1..%d per side)", width, height,
                   ENC_MAX_DIM);
        return -1;
    }
    char e[256] = "";
    int rc = enc_png_write(grey, width, height, 1, 8, out, out_len, e);
    if (rc) errmsg_set(err, "%s", e);
    return rc;
}

int enc_encode(enc_format fmt, const float *rgba, int width, int height, int quality,
               unsigned char **out, size_t *out_len, char err[256]) {
    return enc_encode_depth(fmt, rgba, NULL, width, height, quality, out, out_len, err);
}

int enc_encode_depth(enc_format fmt, const float *rgba, const float *depth, int width, int height,
                     int quality, unsigned char **out, size_t *out_len, char err[256]) {
    if (err) err[0] = '\0';
    if (!out || !out_len) {
        errmsg_set(err, "encode: NULL output pointer");
        return -1;
    }
    *out = NULL;
    *out_len = 0;
    if (fmt != ENC_PNG && fmt != ENC_JPEG && fmt != ENC_EXR && fmt != ENC_RAW) {
        errmsg_set(err, "encode: unknown format %d", (int)fmt);
        return -1;
    }
    if (!rgba) {
        errmsg_set(err, "encode %s: NULL pixel buffer", fmt_name(fmt));
        return -1;
    }
    const int maxdim = fmt == ENC_JPEG ? ENC_MAX_DIM_JPEG : ENC_MAX_DIM;
    if (width < 1 || height < 1 || width > maxdim || height > maxdim) {
        errmsg_set(err, "encode %s: image size %dx%d out of range (1..%d per side)", fmt_name(fmt),
                   width, height, maxdim);
        return -1;
    }
    /* Quality means something only to JPEG; other formats ignore it (the server may pass its
     * default for every format). */
    if (fmt == ENC_JPEG && (quality < 1 || quality > 100)) {
        errmsg_set(err, "encode jpeg: quality %d out of range 1..100", quality);
        return -1;
    }
    size_t n;
    if (pixel_count(width, height, &n)) {
        errmsg_set(err, "encode %s: %dx%d pixels overflow size_t", fmt_name(fmt), width, height);
        return -1;
    }
    if (fmt == ENC_PNG || fmt == ENC_JPEG)
        return encode_8bit(fmt, rgba, width, height, n, quality, out, out_len, err);
    if (fmt == ENC_EXR) {
        char e[256];
        const enc_module *m = need_module(e);
        int rc = m ? m->encode_exr(rgba, depth, width, height, out, out_len, e) : -1;
        if (rc) errmsg_set(err, "%s", e);
        return rc;
    }
    /* Raw: straight into the caller's buffer, the format picked for speed. */
    const size_t len = n * 4 * sizeof(float);
    unsigned char *p = malloc(len);
    if (!p) {
        errmsg_set(err, "encode raw: out of memory (%zu bytes)", len);
        return -1;
    }
    copy_f32_le(p, (const unsigned char *)rgba, n * 4);
    *out = p;
    *out_len = len;
    return 0;
}

/* ---- decoding ------------------------------------------------------------------------------ */

static int decode_raw(const unsigned char *data, size_t len, float **rgba, int w, int h,
                      char *err) {
    if (w < 1 || h < 1 || w > ENC_MAX_DIM || h > ENC_MAX_DIM) {
        errmsg_set(err, "decode raw: image size %dx%d out of range (1..%d per side)", w, h,
                   ENC_MAX_DIM);
        return -1;
    }
    size_t n;
    if (pixel_count(w, h, &n)) {
        errmsg_set(err, "decode raw: %dx%d pixels overflow size_t", w, h);
        return -1;
    }
    size_t want = n * 4 * sizeof(float);
    if (len != want) {
        errmsg_set(err, "decode raw: %zu bytes, expected %zu for %dx%d float RGBA", len, want, w,
                   h);
        return -1;
    }
    float *p = malloc(want);
    if (!p) {
        errmsg_set(err, "decode raw: out of memory (%zu bytes)", want);
        return -1;
    }
    copy_f32_le((unsigned char *)p, data, n * 4);
    *rgba = p;
    return 0;
}

int enc_decode(const unsigned char *data, size_t len, int fmt_hint, float **rgba, int *width,
               int *height, char err[256]) {
    if (err) err[0] = '\0';
    if (!rgba || !width || !height) {
        errmsg_set(err, "decode: NULL output pointer");
        return -1;
    }
    *rgba = NULL;
    if (!data || len == 0) {
        errmsg_set(err, "decode: no input bytes");
        return -1;
    }
    if (fmt_hint == ENC_RAW) return decode_raw(data, len, rgba, *width, *height, err);
    /* Any other hint (a format or -1) leaves the choice to the bytes, as the header says. */
    if (fmt_hint < -1 || fmt_hint > ENC_RAW) {
        errmsg_set(err, "decode: unknown format hint %d", fmt_hint);
        return -1;
    }
    char e[256];
    const enc_module *m = need_module(e);
    int rc = m ? m->decode(data, len, rgba, width, height, e) : -1;
    if (rc) errmsg_set(err, "%s", e);
    return rc;
}

int enc_decode_depth(const unsigned char *data, size_t len, float **depth, int *width, int *height,
                     char err[256]) {
    if (err) err[0] = '\0';
    if (!depth || !width || !height) {
        errmsg_set(err, "decode depth: NULL output pointer");
        return -1;
    }
    *depth = NULL;
    if (!data || len == 0) {
        errmsg_set(err, "decode depth: no input bytes");
        return -1;
    }
    char e[256];
    const enc_module *m = need_module(e);
    int rc = m ? m->decode_depth(data, len, depth, width, height, e) : -1;
    if (rc) errmsg_set(err, "%s", e);
    return rc;
}

/* ---- files --------------------------------------------------------------------------------- */

int enc_write_file(const char *path, const unsigned char *data, size_t len, char err[256]) {
    if (err) err[0] = '\0';
    if (!path || !*path) {
        errmsg_set(err, "write: no file name");
        return -1;
    }
    if (!data && len) {
        errmsg_set(err, "write %s: NULL data", path);
        return -1;
    }
    FILE *f = fopen(path, "wb");
    if (!f) {
        errmsg_set(err, "write %s: %s", path, strerror(errno));
        return -1;
    }
    errno = 0;
    size_t put = len ? fwrite(data, 1, len, f) : 0;
    int e = errno;
    /* stdio buffers: a full disk often shows only at fclose. */
    int closed = fclose(f) == 0;
    if (put == len && !closed) e = errno;
    if (put != len || !closed) {
        /* What was written stays: removing the path could delete something that is not ours
         * (a device such as /dev/full, a FIFO, a symlink), and the caller has the error. */
        const char *why = strerror(e ? e : EIO);
        if (put != len)
            errmsg_set(err, "write %s: %s (%zu of %zu bytes written)", path, why, put, len);
        else
            errmsg_set(err, "write %s: %s (on close; %zu bytes)", path, why, len);
        return -1;
    }
    return 0;
}

static int name_ends(const char *s, const char *suffix) {
    size_t n = strlen(s), m = strlen(suffix);
    return n > m && strcasecmp(s + n - m, suffix) == 0;
}

int enc_write_slices(const char *path, int width, int height, int pages, vol_type type,
                     int channels, const void *data, char err[256]) {
    if (err) err[0] = '\0';
    if (!path || !*path) {
        errmsg_set(err, "write slices: no file name");
        return -1;
    }
    const int png = name_ends(path, ".png");
    if (!png && !name_ends(path, ".tif") && !name_ends(path, ".tiff")) {
        errmsg_set(err, "write %s: the name must end in .png, .tif or .tiff", path);
        return -1;
    }
    if (width < 1 || height < 1 || width > ENC_MAX_DIM || height > ENC_MAX_DIM) {
        errmsg_set(err, "write %s: image size %dx%d out of range (1..%d per side)", path, width,
                   height, ENC_MAX_DIM);
        return -1;
    }
    if (pages < 1 || (png && pages != 1)) {
        errmsg_set(err, "write %s: %d pages (%s)", path, pages,
                   png ? "a PNG holds exactly one; use .tif for several" : "need at least 1");
        return -1;
    }
    if (channels < 1 || channels > 4) {
        errmsg_set(err, "write %s: %d channels (1 grey, 2 grey+alpha, 3 RGB, 4 RGBA)", path,
                   channels);
        return -1;
    }
    if (type != VOL_U8 && type != VOL_U16 && type != VOL_I16 && type != VOL_F32) {
        errmsg_set(err, "write %s: unknown sample type %d", path, (int)type);
        return -1;
    }
    if (png && type != VOL_U8 && type != VOL_U16) {
        errmsg_set(err, "write %s: PNG holds 8- or 16-bit unsigned samples, not %s (use .tif)",
                   path, vol_type_name(type));
        return -1;
    }
    if (!data) {
        errmsg_set(err, "write %s: NULL data", path);
        return -1;
    }
    const size_t page_bytes =
        (size_t)width * (size_t)height * (size_t)channels * vol_type_size(type);
    if ((size_t)pages > SIZE_MAX / page_bytes) {
        errmsg_set(err, "write %s: %d pages of %zu bytes overflow size_t", path, pages, page_bytes);
        return -1;
    }
    char e[256];
    if (png) {
        /* libpng here (the frames' writer), no module: then the file. */
        unsigned char *b = NULL;
        size_t len = 0;
        if (enc_png_write(data, width, height, channels, type == VOL_U16 ? 16 : 8, &b, &len, e)) {
            errmsg_set(err, "write %s: %s", path, e);
            return -1;
        }
        int rc = enc_write_file(path, b, len, err);
        free(b);
        return rc;
    }
    const enc_module *m = need_module(e);
    int rc = m ? m->write_tiff(path, width, height, pages, type, channels, data, e) : -1;
    if (rc) errmsg_set(err, "%s", e);
    return rc;
}

/* ---- the stack reader ------------------------------------------------------------------------
 * A static table a program registers at start-up without loading anything: the module is opened
 * by the first open() (the first image stack a load meets), and the other functions only ever
 * see handles that open() made, so the module is there by then. */

static void *reader_open(const char *path, char why[160]) {
    char e[256];
    const enc_module *m = need_module(e);
    if (!m) snprintf(why, 160, "%.159s", e);
    return m ? m->stack->open(path, why) : NULL;
}

static int reader_page(void *file, int page, stack_image_info *info, char why[160]) {
    return module->stack->page(file, page, info, why);
}

static int reader_read(void *file, void *dst, char why[160]) {
    return module->stack->read(file, dst, why);
}

static void reader_close(void *file) {
    if (file) module->stack->close(file);
}

static const stack_reader reader = {reader_open, reader_page, reader_read, reader_close};

const struct stack_reader *enc_stack_reader(void) {
    return &reader;
}
