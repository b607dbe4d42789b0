/* encode_jpeg.c - JPEG files in memory through libjpeg (Debian's libjpeg-turbo): the project's one
 * file that calls libjpeg (see proto/encode_codecs.h). Every program links it: JPEG is the
 * viewer's preview format and libjpeg costs the loader next to nothing.
 *
 * The settings are the ones cohray's JPEGs have always had (OpenImageIO 2.4's JPEG writer made
 * them), so the bytes do not change: libjpeg's defaults, quality through jpeg_set_quality with
 * baseline tables, YCbCr with 4:4:4 from quality 90 up (libjpeg's default 4:2:0 halves colour
 * resolution whatever the quality, which smears the colour edges between materials: the rule
 * ImageMagick uses) and 4:2:0 below, a JFIF header with density 1:1 and no unit, and an APP1
 * block holding an empty Exif directory (OpenImageIO wrote one into every JPEG).
 * Errors: libjpeg's error_exit is replaced by one that formats the message into err and
 * longjmps back; its other messages (warnings, traces) are dropped instead of printed. The
 * bytes go to a destination of our own (a growing malloc'd buffer that stays ours whatever
 * happens), not jpeg_mem_dest, whose buffer is not the caller's to free after an error. */
#include "encode_codecs.h"

#include <setjmp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jpeglib.h>
#include <jerror.h>

typedef struct jpeg_ctx {
    struct jpeg_error_mgr mgr; /* first: libjpeg hands back a pointer to it */
    jmp_buf jump;
    char *err; /* [256] */
} jpeg_ctx;

/* The destination: mgr first (libjpeg hands back a pointer to it); buf[0, cap) is allocated and
 * libjpeg has filled it up to cap - mgr.free_in_buffer. */
typedef struct jpeg_out {
    struct jpeg_destination_mgr mgr;
    unsigned char *buf;
    size_t cap;
} jpeg_out;

static void on_error(j_common_ptr ci) {
    jpeg_ctx *c = (jpeg_ctx *)ci->err;
    char msg[JMSG_LENGTH_MAX];
    c->mgr.format_message(ci, msg);
    snprintf(c->err, 256, "encode jpeg: %s", msg);
    longjmp(c->jump, 1);
}

static void out_init(j_compress_ptr ci) {
    jpeg_out *o = (jpeg_out *)ci->dest;
    o->mgr.next_output_byte = o->buf;
    o->mgr.free_in_buffer = o->cap;
}

/* Called when the buffer is full (all of it): double it. */
static boolean out_grow(j_compress_ptr ci) {
    jpeg_out *o = (jpeg_out *)ci->dest;
    unsigned char *nb = o->cap <= SIZE_MAX / 2 ? realloc(o->buf, o->cap * 2) : NULL;
    if (!nb) ERREXIT1(ci, JERR_OUT_OF_MEMORY, 1);
    o->buf = nb;
    o->mgr.next_output_byte = nb + o->cap;
    o->mgr.free_in_buffer = o->cap;
    o->cap *= 2;
    return TRUE;
}

static void out_term(j_compress_ptr ci) {
    (void)ci;
}

static void on_message(j_common_ptr ci) {
    (void)ci;
}

/* "Exif\0\0", then a little-endian TIFF header whose one directory has no entries. */
static const unsigned char empty_exif[20] = {'E', 'x', 'i', 'f', 0, 0, 'I', 'I', 42, 0,
                                             8,   0,   0,   0,   0, 0, 0,   0,   0,  0};

int enc_jpeg_write(const uint8_t *rgb, int width, int height, int quality, unsigned char **out,
                   size_t *out_len, char err[256]) {
    err[0] = '\0';
    /* On the heap: libjpeg changes it between setjmp and longjmp, which C leaves indeterminate
     * for a local variable that is not volatile. */
    struct state {
        struct jpeg_compress_struct ci;
        jpeg_ctx ctx;
        jpeg_out dest;
    } *s = calloc(1, sizeof *s);
    if (s) s->dest.buf = malloc(s->dest.cap = 16384);
    if (!s || !s->dest.buf) {
        free(s);
        snprintf(err, 256, "encode jpeg: out of memory (libjpeg state)");
        return -1;
    }
    s->ci.err = jpeg_std_error(&s->ctx.mgr);
    s->ctx.mgr.error_exit = on_error;
    s->ctx.mgr.output_message = on_message;
    s->ctx.err = err;
    if (setjmp(s->ctx.jump)) {
        jpeg_destroy_compress(&s->ci);
        free(s->dest.buf);
        free(s);
        return -1;
    }
    jpeg_create_compress(&s->ci);
    s->dest.mgr.init_destination = out_init;
    s->dest.mgr.empty_output_buffer = out_grow;
    s->dest.mgr.term_destination = out_term;
    s->ci.dest = &s->dest.mgr;
    s->ci.image_width = (JDIMENSION)width;
    s->ci.image_height = (JDIMENSION)height;
    s->ci.input_components = 3;
    s->ci.in_color_space = JCS_RGB;
    jpeg_set_defaults(&s->ci);
    s->ci.write_JFIF_header = TRUE;
    s->ci.density_unit = 0;
    s->ci.X_density = 1;
    s->ci.Y_density = 1;
    jpeg_set_quality(&s->ci, quality, TRUE);
    jpeg_set_colorspace(&s->ci, JCS_YCbCr);
    const int sub = quality >= 90 ? 1 : 2; /* luma samples per chroma sample, each way */
    s->ci.comp_info[0].h_samp_factor = s->ci.comp_info[0].v_samp_factor = sub;
    for (int k = 1; k < 3; k++)
        s->ci.comp_info[k].h_samp_factor = s->ci.comp_info[k].v_samp_factor = 1;
    jpeg_start_compress(&s->ci, TRUE);
    jpeg_write_marker(&s->ci, JPEG_APP0 + 1, empty_exif, sizeof empty_exif);
    const size_t row = (size_t)width * 3;
    while (s->ci.next_scanline < s->ci.image_height) {
        /* libjpeg's row type is not const; it only reads the rows. */
        JSAMPROW r = (JSAMPROW)(uintptr_t)(rgb + (size_t)s->ci.next_scanline * row);
        jpeg_write_scanlines(&s->ci, &r, 1);
    }
    jpeg_finish_compress(&s->ci);
    *out = s->dest.buf;
    *out_len = s->dest.cap - s->dest.mgr.free_in_buffer;
    jpeg_destroy_compress(&s->ci);
    free(s);
    return 0;
}
