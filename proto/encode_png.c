/* encode_png.c - PNG files in memory through libpng: the project's one file that calls libpng
 * (see proto/encode_codecs.h), for rendered frames and for the PNG slices enc_write_slices()
 * writes. Every program links it: a PNG is the common output and libpng costs the loader a few
 * milliseconds, OpenImageIO most of a second.
 *
 * The settings are the ones cohray's PNGs have always had, so the bytes do not change:
 * - zlib level 1 with the default strategy and the SUB filter on every row: libpng's defaults
 *   (level 6, adaptive filters) cost ~9x the time for ~20% smaller files, more than a render.
 * - an oFFs chunk of (0, 0) pixels: OpenImageIO wrote one into every PNG; it says nothing, but
 *   leaving it out would change every file.
 * - nothing else: no gamma, sRGB or text chunks (8-bit values are linear, DESIGN.md "Pixels").
 * Errors come back from libpng through its error callback, which records the message and
 * longjmps to the one setjmp below; warnings are dropped (libpng would print them). */
#include "encode_codecs.h"

#include <png.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

typedef struct png_ctx {
    unsigned char *buf;
    size_t len, cap;
    char *err; /* [256] */
} png_ctx;

static void on_error(png_structp png, png_const_charp msg) {
    png_ctx *c = png_get_error_ptr(png);
    if (!c->err[0]) snprintf(c->err, 256, "encode png: %s", msg);
    png_longjmp(png, 1);
}

static void on_warning(png_structp png, png_const_charp msg) {
    (void)png;
    (void)msg;
}

static void on_write(png_structp png, png_bytep data, size_t n) {
    png_ctx *c = png_get_io_ptr(png);
    if (n > c->cap - c->len) {
        size_t cap = c->cap ? c->cap : 4096;
        while (cap - c->len < n) {
            if (cap > SIZE_MAX / 2) png_error(png, "out of memory");
            cap *= 2;
        }
        unsigned char *nb = realloc(c->buf, cap);
        if (!nb) {
            snprintf(c->err, 256, "encode png: out of memory (%zu bytes)", cap);
            png_error(png, "out of memory");
        }
        c->buf = nb;
        c->cap = cap;
    }
    memcpy(c->buf + c->len, data, n);
    c->len += n;
}

static void on_flush(png_structp png) {
    (void)png;
}

int enc_png_write(const void *pixels, int width, int height, int nch, int bits, unsigned char **out,
                  size_t *out_len, char err[256]) {
    static const int color_type[5] = {0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA,
                                      PNG_COLOR_TYPE_RGB, PNG_COLOR_TYPE_RGB_ALPHA};
    err[0] = '\0';
    /* On the heap: the callbacks change it between setjmp and longjmp, which C leaves
     * indeterminate for a local variable that is not volatile. */
    png_ctx *c = calloc(1, sizeof *c);
    png_structp png =
        c ? png_create_write_struct(PNG_LIBPNG_VER_STRING, c, on_error, on_warning) : NULL;
    png_infop info = png ? png_create_info_struct(png) : NULL;
    if (!info) {
        png_destroy_write_struct(&png, NULL);
        free(c);
        snprintf(err, 256, "encode png: out of memory (libpng state)");
        return -1;
    }
    c->err = err;
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        free(c->buf);
        free(c);
        return -1;
    }
    png_set_write_fn(png, c, on_write, on_flush);
    png_set_compression_level(png, 1);
    png_set_compression_strategy(png, Z_DEFAULT_STRATEGY);
    png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
    png_set_IHDR(png, info, (png_uint_32)width, (png_uint_32)height, bits, color_type[nch],
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_set_oFFs(png, info, 0, 0, PNG_OFFSET_PIXEL);
    png_write_info(png, info);
    const uint16_t one = 1;
    if (bits == 16 && *(const unsigned char *)&one == 1) png_set_swap(png); /* PNG: big-endian */
    const size_t row = (size_t)width * (size_t)nch * (size_t)(bits / 8);
    for (int y = 0; y < height; y++) png_write_row(png, (png_const_bytep)pixels + (size_t)y * row);
    png_write_end(png, info);
    png_destroy_write_struct(&png, &info);
    *out = c->buf;
    *out_len = c->len;
    free(c);
    return 0;
}
