/* encode.h - image encoding and decoding behind a C interface: rendered frames in memory, and
 * the image files of slice stacks.
 *
 * enc_encode() turns a linear float RGBA framebuffer into the bytes of a file: PNG (8-bit RGBA,
 * straight alpha; libpng), JPEG (8-bit RGB, quality 1..100; libjpeg), EXR (32-bit float RGBA,
 * unrounded; OpenImageIO) or raw (width*height*4 little-endian f32, no header, no library);
 * enc_encode_depth() adds a depth buffer, which EXR carries as a Z channel.
 * 8-bit values are round(255*clamp(v,0,1)), no gamma (core/image.h). enc_decode() reads any of
 * these back to float RGBA (for tests and tools). Both are thread-safe; returned buffers are
 * malloc'd and owned by the caller (free()).
 *
 * enc_stack_reader() is the PNG/TIFF reader core/stack_load.c needs (register it once at
 * start-up: stack_set_reader(enc_stack_reader())); enc_write_slices() writes the files it reads
 * (for tests and tools).
 *
 * OpenImageIO lives in a shared module (cohray-image.so, beside the programs in bin/) that is
 * opened on first use: by EXR, enc_decode() of PNG/JPEG/EXR, enc_write_slices() of a TIFF and
 * the first stack file the reader opens. PNG, JPEG and raw output (and PNG slices) never open
 * it, so a program that writes only those starts without OpenImageIO's ~260 libraries. When the
 * module cannot be opened, those calls fail with an error naming the file and saying what to do;
 * the rest works. */
#ifndef COHRAY_ENCODE_H
#define COHRAY_ENCODE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#include "../core/volume.h"

struct stack_reader;

typedef enum { ENC_PNG = 0, ENC_JPEG, ENC_EXR, ENC_RAW } enc_format;

/* Returns 0 and sets *out and *out_len, or -1 with err filled. quality (1..100) is used by
 * JPEG only; the other formats ignore it. */
int enc_encode(enc_format fmt, const float *rgba, int width, int height, int quality,
               unsigned char **out, size_t *out_len, char err[256]);

/* enc_encode() with a depth buffer: depth holds width*height floats, row by row from the top
 * like rgba (the isosurface's distance along each ray; NaN where it hit nothing), or is NULL
 * (then exactly enc_encode()). EXR stores it as a fifth 32-bit float channel "Z" (channels R, G,
 * B, A, Z); PNG, JPEG and raw have no place for it and are written as without. */
int enc_encode_depth(enc_format fmt, const float *rgba, const float *depth, int width, int height,
                     int quality, unsigned char **out, size_t *out_len, char err[256]);

/* 8-bit grey rows (width*height bytes, rows from the top) into a PNG of one grey channel (the
 * slice route). Returns 0 and sets *out and *out_len, or -1 with err filled. */
int enc_encode_grey_png(const unsigned char *grey, int width, int height, unsigned char **out,
                        size_t *out_len, char err[256]);

/* n floats into 4n little-endian bytes (IEEE 754 binary32, NaN payloads kept): raw output and
 * the depth buffer of JSON replies. */
void enc_f32_to_le(unsigned char *dst, const float *src, size_t n);

/* Decodes an in-memory PNG/JPEG/EXR (format detected from the bytes) into a malloc'd float RGBA
 * buffer (*rgba, width*height*4; 8-bit channels come back as v/255; a missing alpha is 1).
 * ENC_RAW needs the size: pass fmt_hint = ENC_RAW and *width, *height set; any other hint
 * (-1, ENC_PNG, ENC_JPEG, ENC_EXR) detects the format from the bytes. Returns 0 or -1. */
int enc_decode(const unsigned char *data, size_t len, int fmt_hint, float **rgba, int *width,
               int *height, char err[256]);

/* The Z channel of an in-memory EXR (as enc_encode_depth() writes it) into a malloc'd buffer of
 * *width * *height floats, rows from the top. Returns 0, or -1 with err when the bytes are not
 * an EXR or it has no Z channel. */
int enc_decode_depth(const unsigned char *data, size_t len, float **depth, int *width, int *height,
                     char err[256]);

/* Opens the image module now (once per process; later calls return at once) instead of at
 * first use: a long-lived program calls it at start so that a broken install fails there.
 * Returns 0, or -1 with err ("cannot load the image module (run make, or set
 * COHRAY_IMAGE_MODULE ...): PATH: why"). Thread-safe. */
int enc_module_load(char err[256]);

/* The file the module is (or would be) opened from: $COHRAY_IMAGE_MODULE when set and not
 * empty, else the path fixed at build time (the build's $(BIN)/cohray-image.so). Static storage
 * or the environment's: do not free. */
const char *enc_module_path(void);

/* Writes bytes to a file. Returns 0 or -1. */
int enc_write_file(const char *path, const unsigned char *data, size_t len, char err[256]);

/* The stack_reader (core/stack_load.h) for PNG and TIFF files, by content (the signature), not
 * by name. A static table: valid for the whole run, and thread-safe in the way stack_reader
 * promises (one handle per load; OpenImageIO uses no helper threads for it). PNG: one page,
 * 1/2/4/8/16-bit as the file says (OpenImageIO widens depths under 8 to 8-bit samples and reports
 * the file's depth in bits), palettes expanded to RGB, truncated files refused before decoding.
 * TIFF: every directory of the main chain is a page (a chain that loops or runs past the end of
 * the file is an error); 8/16/32-bit integers, signed or not, half, float, double. */
const struct stack_reader *enc_stack_reader(void);

/* Writes `pages` images of width x height pixels with `channels` (1 grey, 2 grey+alpha, 3 RGB,
 * 4 RGBA; alpha straight) samples of `type` each to path, lossless: .png (one page; VOL_U8 or
 * VOL_U16) or .tif/.tiff (any number of pages, zip-compressed; VOL_U8, VOL_U16, VOL_I16 as
 * signed 16-bit, VOL_F32 as 32-bit float), by the name's extension in any case. data holds the
 * pages one after another, each row by row from the top, pixels interleaved, host byte order:
 * so a volume's samples (x fastest, then y, then z) are written as a multi-page TIFF with
 * enc_write_slices(path, v->nx, v->ny, v->nz, v->type, 1, v->data, err), and its slice k as a
 * PNG from (uint8_t *)v->data + k * nx * ny * vol_type_size(type). Overwrites path. Returns 0 or
 * -1 with err naming the file. Thread-safe. Pages cost time quadratic in their number (libtiff
 * walks the directory chain from the start to append each one): ~3 s for 2000 pages. */
int enc_write_slices(const char *path, int width, int height, int pages, vol_type type,
                     int channels, const void *data, char err[256]);

#ifdef __cplusplus
}
#endif
#endif
