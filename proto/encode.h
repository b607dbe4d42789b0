/* encode.h - image encoding and decoding in memory (OpenImageIO behind a C interface).
 *
 * enc_encode() turns a linear float RGBA framebuffer into the bytes of a file: PNG (8-bit RGBA,
 * straight alpha), JPEG (8-bit RGB, quality 1..100), EXR (32-bit float RGBA, unrounded) or raw
 * (width*height*4 little-endian f32, no header, without OpenImageIO). 8-bit values are
 * round(255*clamp(v,0,1)), no gamma (core/image.h). enc_decode() reads any of these back to
 * float RGBA (for tests and tools). Both are thread-safe; returned buffers are malloc'd and owned
 * by the caller (free()). */
#ifndef COHRAY_ENCODE_H
#define COHRAY_ENCODE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum { ENC_PNG = 0, ENC_JPEG, ENC_EXR, ENC_RAW } enc_format;

/* Returns 0 and sets *out and *out_len, or -1 with err filled. quality (1..100) is used by
 * JPEG only; the other formats ignore it. */
int enc_encode(enc_format fmt, const float *rgba, int width, int height, int quality,
               unsigned char **out, size_t *out_len, char err[256]);

/* Decodes an in-memory PNG/JPEG/EXR (format detected from the bytes) into a malloc'd float RGBA
 * buffer (*rgba, width*height*4; 8-bit channels come back as v/255; a missing alpha is 1).
 * ENC_RAW needs the size: pass fmt_hint = ENC_RAW and *width, *height set; any other hint
 * (-1, ENC_PNG, ENC_JPEG, ENC_EXR) detects the format from the bytes. Returns 0 or -1. */
int enc_decode(const unsigned char *data, size_t len, int fmt_hint, float **rgba, int *width,
               int *height, char err[256]);

/* Writes bytes to a file. Returns 0 or -1. */
int enc_write_file(const char *path, const unsigned char *data, size_t len, char err[256]);

#ifdef __cplusplus
}
#endif
#endif
