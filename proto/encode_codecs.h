/* encode_codecs.h - what proto/encode.c calls behind proto/encode.h: the PNG and JPEG writers
 * (libpng in encode_png.c, libjpeg in encode_jpeg.c, linked into every program) and the table
 * of the image module (OpenImageIO in encode_oiio.cpp, built as a shared module opened with
 * dlopen on first use). Not for other callers: they use proto/encode.h, which validates every
 * argument before any of these functions sees it.
 *
 * Memory: every *out buffer is malloc'd and handed to the caller (free()). Thread-safety: every
 * function here is thread-safe (no globals; each call owns its codec state). Errors: -1 with a
 * one-line message in err[256] (why[160] for the stack reader), 0 on success. */
#ifndef COHRAY_ENCODE_CODECS_H
#define COHRAY_ENCODE_CODECS_H

#include <stddef.h>
#include <stdint.h>

#include "../core/volume.h"

#ifdef __cplusplus
extern "C" {
#endif

struct stack_reader;

/* Largest side enc_encode writes and enc_decode reads; JPEG's own limit (libjpeg's
 * JPEG_MAX_DIMENSION) is 65500. */
#define ENC_MAX_DIM      65535
#define ENC_MAX_DIM_JPEG 65500

/* Rows of pixels, top first, into a PNG: nch 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA (straight
 * alpha), bits 8 (uint8_t samples) or 16 (uint16_t, host byte order). zlib level 1, the SUB
 * filter on every row and an oFFs chunk of (0, 0) pixels, so that a frame's bytes are the ones
 * OpenImageIO 2.4 wrote for the same pixels (tests/test_encode.c holds their hashes). */
int enc_png_write(const void *pixels, int width, int height, int nch, int bits, unsigned char **out,
                  size_t *out_len, char err[256]);

/* 8-bit RGB rows into a baseline JPEG of quality 1..100: 4:4:4 from quality 90 up, else 4:2:0;
 * JFIF density 1:1 and an empty Exif block, as OpenImageIO 2.4 wrote them. */
int enc_jpeg_write(const uint8_t *rgb, int width, int height, int quality, unsigned char **out,
                   size_t *out_len, char err[256]);

/* ---- the image module ----------------------------------------------------------------------
 * The shared module exports one function, ENC_MODULE_SYMBOL, returning a static table. abi must
 * equal ENC_MODULE_ABI: a module left from an older build is refused with a message saying to
 * rebuild. The fuzz build links encode_oiio.cpp into the program instead (COHRAY_IMAGE_STATIC)
 * and calls the same function directly. */
#define ENC_MODULE_ABI    2
#define ENC_MODULE_SYMBOL "cohray_image_module"

typedef struct enc_module {
    int abi;
    /* 32-bit float RGBA (width*height*4, straight alpha) into an EXR, with a fifth channel Z
     * from depth (width*height floats) when depth is not NULL: zip at zlib level 1, no capture
     * date, so the same pixels give the same bytes. Arguments already validated. */
    int (*encode_exr)(const float *rgba, const float *depth, int width, int height,
                      unsigned char **out, size_t *out_len, char err[256]);
    /* A PNG, JPEG or EXR in memory (the bytes decide which) into float RGBA, as enc_decode()
     * promises; data is non-NULL with len > 0, the pointers non-NULL. */
    int (*decode)(const unsigned char *data, size_t len, float **rgba, int *width, int *height,
                  char err[256]);
    /* The Z channel of an EXR in memory into a malloc'd float buffer, as enc_decode_depth()
     * promises; data is non-NULL with len > 0, the pointers non-NULL. */
    int (*decode_depth)(const unsigned char *data, size_t len, float **depth, int *width,
                        int *height, char err[256]);
    /* The PNG/TIFF reader of image stacks (core/stack_load.h); a static table. */
    const struct stack_reader *stack;
    /* enc_write_slices() of a .tif/.tiff once its arguments are checked: `pages` pages,
     * zip-compressed; type is VOL_U8, VOL_U16, VOL_I16 or VOL_F32. */
    int (*write_tiff)(const char *path, int width, int height, int pages, vol_type type,
                      int channels, const void *data, char err[256]);
} enc_module;

const enc_module *cohray_image_module(void);

#ifdef __cplusplus
}
#endif
#endif
