/* test_encode.c - proto/encode: PNG, JPEG, EXR and raw round trips through memory, the 8-bit
 * clamping rule, the exact bytes of every format (golden hashes), the depth buffer (EXR's Z
 * channel), error reporting, concurrent use, and (printed only) the encode cost at 512x512.
 *
 * The test image mixes gradients with varied alpha, including alpha 0 pixels that still carry
 * colour: a premultiplying encoder or decoder would turn those to black (or divide by zero). */
#include "../proto/encode.h"
#include "../core/image.h"
#include "check.h"

#include <float.h>
#include <limits.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

/* Gradients in R and G, B a diagonal with a hard edge halfway across (like the boundary
 * between two materials), and alpha that cycles through 0 (with colour), 1, and
 * in-between values. Pixel centres, so a 1x1 image is well defined. */
static float *make_image(int w, int h) {
    float *p = malloc((size_t)w * h * 4 * sizeof(float));
    if (!p) return NULL;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float *o = p + 4 * ((size_t)y * w + x);
            float u = (x + 0.5f) / w, v = (y + 0.5f) / h;
            o[0] = u;
            o[1] = v;
            o[2] = 2 * x < w ? 0.5f * (u + v) : 0.9f - 0.6f * v; /* a hard colour edge */
            int k = (x + 2 * y) % 5;
            o[3] = k == 0 ? 0.0f : k == 1 ? 1.0f : (float)k / 5.0f * u + 0.1f;
        }
    return p;
}

/* Values outside [0, 1], the 8-bit rounding edges and non-finite values, cycled over the image;
 * alpha too, so the alpha channel is held to the same rule. */
static const float wild[] = {
    -1.0f,          -0.0f,         0.0f,     0.5f / 255.0f,   0.49f / 255.0f,
    0.51f / 255.0f, 1.0f / 255.0f, 0.5f,     127.5f / 255.0f, 254.5f / 255.0f,
    1.0f,           1.0000001f,    2.0f,     1e30f,           -1e30f,
    FLT_MIN,        NAN,           INFINITY, -INFINITY};
#define NWILD (sizeof wild / sizeof wild[0])

static float *make_wild(int w, int h) {
    float *p = malloc((size_t)w * h * 4 * sizeof(float));
    if (!p) return NULL;
    for (size_t i = 0; i < (size_t)w * h * 4; i++) p[i] = wild[(i * 5 + i / 7) % NWILD];
    return p;
}

static int same_bits(float a, float b) {
    return memcmp(&a, &b, sizeof a) == 0;
}

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

/* PNG is lossless and 8-bit, stored straight (no premultiplication) and without gamma, so the
 * decoded value must be exactly u8(v)/255 with u8 = round(255*clamp(v,0,1)): tolerance 0 steps.
 * Any difference means a conversion crept in (premultiplied alpha, sRGB, rounding). */
static void test_png(const char *name, const float *img, int w, int h) {
    unsigned char *bytes = NULL;
    size_t len = 0;
    char err[256];
    int rc = enc_encode(ENC_PNG, img, w, h, 0, &bytes, &len, err);
    CHECK(rc == 0 && bytes && len > 8, "%s %dx%d png encode: %s", name, w, h, err);
    if (rc) return;
    CHECK(memcmp(bytes, "\x89PNG\r\n\x1a\n", 8) == 0, "%s: png signature", name);
    float *dec = NULL;
    int dw = 0, dh = 0;
    rc = enc_decode(bytes, len, -1, &dec, &dw, &dh, err);
    CHECK(rc == 0 && dec, "%s png decode: %s", name, err);
    if (rc == 0) {
        CHECK(dw == w && dh == h, "%s: png size %dx%d, want %dx%d", name, dw, dh, w, h);
        size_t bad = 0, first = 0;
        for (size_t i = 0; i < (size_t)w * h * 4; i++) {
            float want = img_to_u8(img[i]) / 255.0f;
            if (!same_bits(dec[i], want) && bad++ == 0) first = i;
        }
        CHECK(bad == 0, "%s: %zu png channels differ; first [%zu] in %.9g -> %.9g, want %.9g", name,
              bad, first, img[first], dec[first], img_to_u8(img[first]) / 255.0f);
    }
    free(dec);
    free(bytes);
}

/* EXR (32-bit float, lossless compression) and raw keep every float bit: NaN, infinities, -0,
 * values outside [0, 1], and colour under alpha 0. */
static void test_exact(enc_format fmt, const char *name, const float *img, int w, int h) {
    const char *fname = fmt == ENC_EXR ? "exr" : "raw";
    unsigned char *bytes = NULL;
    size_t len = 0;
    char err[256];
    int rc = enc_encode(fmt, img, w, h, 50, &bytes, &len, err);
    CHECK(rc == 0 && bytes, "%s %dx%d %s encode: %s", name, w, h, fname, err);
    if (rc) return;
    if (fmt == ENC_RAW)
        CHECK(len == (size_t)w * h * 16, "%s: raw length %zu, want %zu", name, len,
              (size_t)w * h * 16);
    float *dec = NULL;
    int dw = fmt == ENC_RAW ? w : 0, dh = fmt == ENC_RAW ? h : 0;
    rc = enc_decode(bytes, len, fmt == ENC_RAW ? ENC_RAW : -1, &dec, &dw, &dh, err);
    CHECK(rc == 0 && dec, "%s %s decode: %s", name, fname, err);
    if (rc == 0) {
        CHECK(dw == w && dh == h, "%s: %s size %dx%d, want %dx%d", name, fname, dw, dh, w, h);
        size_t bad = 0, first = 0;
        for (size_t i = 0; i < (size_t)w * h * 4; i++)
            if (!same_bits(dec[i], img[i]) && bad++ == 0) first = i;
        CHECK(bad == 0, "%s: %zu %s floats differ; first [%zu] %.9g -> %.9g", name, bad, fname,
              first, img[first], dec[first]);
    }
    free(dec);
    free(bytes);
}

/* JPEG is lossy and has no alpha: decoded alpha must be 1 everywhere. Error is measured on RGB
 * against the 8-bit values that were encoded (PSNR with peak 1, and the mean in 8-bit steps).
 * Bounds, from measurements on this image with libjpeg-turbo 2.1 and some 5 dB of margin:
 * - q95 (full chroma, 4:4:4): measured 45-52 dB and 0.4-1.0 steps (the small sizes are mostly
 *   block edges); required >= 40 dB and <= 1.5 steps, for every size from 8x8 up.
 * - q85 (4:2:0, which blurs the hard B edge): measured 40.6-45.6 dB and 0.7-1.2 steps at 64x48
 *   and up; required >= 36 dB and <= 2 steps there.
 * Tight enough that a channel swap, a gamma curve, premultiplied colour or an ignored quality
 * (q1 measures 18-24 dB) fails. Images under 8x8 get only the size and alpha checks. */
static void test_jpeg(const char *name, const float *img, int w, int h, int q, int min_side,
                      double min_psnr, double max_mean) {
    unsigned char *bytes = NULL;
    size_t len = 0;
    char err[256];
    int rc = enc_encode(ENC_JPEG, img, w, h, q, &bytes, &len, err);
    CHECK(rc == 0 && bytes && len > 3, "%s %dx%d jpeg encode: %s", name, w, h, err);
    if (rc) return;
    CHECK(bytes[0] == 0xff && bytes[1] == 0xd8, "%s: jpeg SOI marker", name);
    float *dec = NULL;
    int dw = 0, dh = 0;
    rc = enc_decode(bytes, len, ENC_JPEG, &dec, &dw, &dh, err);
    CHECK(rc == 0 && dec, "%s jpeg decode: %s", name, err);
    if (rc == 0 && dw == w && dh == h) {
        double se = 0, ae = 0;
        size_t not_opaque = 0, n = (size_t)w * h;
        for (size_t i = 0; i < n; i++) {
            for (int c = 0; c < 3; c++) {
                double e = dec[4 * i + c] - img_to_u8(img[4 * i + c]) / 255.0;
                se += e * e;
                ae += fabs(e);
            }
            if (dec[4 * i + 3] != 1.0f) not_opaque++;
        }
        double rmse = sqrt(se / (3.0 * n));
        double psnr = rmse > 0 ? 20 * log10(1 / rmse) : INFINITY;
        double mean_steps = ae / (3.0 * n) * 255.0;
        CHECK(not_opaque == 0, "%s: %zu jpeg pixels with alpha != 1", name, not_opaque);
        if (w >= min_side && h >= min_side) {
            CHECK(psnr >= min_psnr, "%s %dx%d: jpeg q%d PSNR %.2f dB < %.1f", name, w, h, q, psnr,
                  min_psnr);
            CHECK(mean_steps <= max_mean, "%s %dx%d: jpeg q%d mean error %.3f steps > %.2f", name,
                  w, h, q, mean_steps, max_mean);
            printf("  jpeg q%d %dx%d: PSNR %.2f dB, mean error %.3f 8-bit steps\n", q, w, h, psnr,
                   mean_steps);
        }
    } else if (rc == 0) {
        CHECK(0, "%s: jpeg size %dx%d, want %dx%d", name, dw, dh, w, h);
    }
    free(dec);
    free(bytes);
}

/* The exact bytes, not only the pixels: every format's output is a pure function of the pixels,
 * and clients (caches, ETags, the tests of other tools) may rely on the bytes staying what they
 * are. The hashes (FNV-1a, 64-bit) were taken from the OpenImageIO 2.4.7 encoder on Debian 12
 * (libpng 1.6.39, libjpeg-turbo 2.1.5, OpenEXR 3.1.5, zlib 1.2.13), before PNG and JPEG moved
 * to libpng and libjpeg directly: a mismatch means an encoder setting (or a library upgrade)
 * changed the files. A failure prints the new hash. */
static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 0xcbf29ce484222325ull;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 0x100000001b3ull;
    return h;
}

static const struct golden {
    const char *image; /* "gradient", "wild" or "opaque" (the gradient with alpha 1) */
    int w, h;
    enc_format fmt;
    int quality;
    uint64_t hash;
    size_t len;
} goldens[] = {
    {"gradient", 1, 1, ENC_PNG, 90, 0xb51d3a59cc18409cull, 91},
    {"gradient", 1, 1, ENC_JPEG, 85, 0x7eef653581f0238aull, 653},
    {"gradient", 1, 1, ENC_JPEG, 95, 0x2bbd4a45a0c44b08ull, 651},
    {"gradient", 1, 1, ENC_JPEG, 1, 0x59539636bd030093ull, 653},
    {"gradient", 1, 1, ENC_EXR, 90, 0xe722694fed0556fcull, 381},
    {"gradient", 1, 1, ENC_RAW, 90, 0x6d16dff64a45c648ull, 16},
    {"wild", 1, 1, ENC_PNG, 90, 0x67cc80b655005ca0ull, 91},
    {"wild", 1, 1, ENC_JPEG, 85, 0x7e7072519d68373full, 658},
    {"wild", 1, 1, ENC_JPEG, 95, 0x05d1cf5d6b4c4c4eull, 656},
    {"wild", 1, 1, ENC_JPEG, 1, 0x798b128f6fec8fa3ull, 654},
    {"wild", 1, 1, ENC_EXR, 90, 0x6a8b08d773e85d7bull, 382},
    {"wild", 1, 1, ENC_RAW, 90, 0x96ab04e76d879307ull, 16},
    {"opaque", 1, 1, ENC_PNG, 90, 0x931beae553e15325ull, 90},
    {"opaque", 1, 1, ENC_JPEG, 85, 0x7eef653581f0238aull, 653},
    {"opaque", 1, 1, ENC_JPEG, 95, 0x2bbd4a45a0c44b08ull, 651},
    {"opaque", 1, 1, ENC_JPEG, 1, 0x59539636bd030093ull, 653},
    {"opaque", 1, 1, ENC_EXR, 90, 0x4a2c8afc5731ed51ull, 382},
    {"opaque", 1, 1, ENC_RAW, 90, 0x6ec9eef64bb77445ull, 16},
    {"gradient", 37, 13, ENC_PNG, 90, 0x778c36208d7f10ddull, 625},
    {"gradient", 37, 13, ENC_JPEG, 85, 0xa0a4a9af251bd2adull, 781},
    {"gradient", 37, 13, ENC_JPEG, 95, 0x36e2aa0243ab83a2ull, 967},
    {"gradient", 37, 13, ENC_JPEG, 1, 0x63290d611ea8d523ull, 672},
    {"gradient", 37, 13, ENC_EXR, 90, 0xa893e5444dbf6f16ull, 2526},
    {"gradient", 37, 13, ENC_RAW, 90, 0x4618647bfaefce62ull, 7696},
    {"wild", 37, 13, ENC_PNG, 90, 0xa65202c5c8100438ull, 303},
    {"wild", 37, 13, ENC_JPEG, 85, 0x3db41934fc1a1cb3ull, 1231},
    {"wild", 37, 13, ENC_JPEG, 95, 0x1493227e91e93d06ull, 2277},
    {"wild", 37, 13, ENC_JPEG, 1, 0xb44bf96eb96baef2ull, 725},
    {"wild", 37, 13, ENC_EXR, 90, 0xf092cdd5a127503eull, 1449},
    {"wild", 37, 13, ENC_RAW, 90, 0x19f8b9fd85f40626ull, 7696},
    {"opaque", 37, 13, ENC_PNG, 90, 0x43ecbf09761d48bcull, 338},
    {"opaque", 37, 13, ENC_JPEG, 85, 0xa0a4a9af251bd2adull, 781},
    {"opaque", 37, 13, ENC_JPEG, 95, 0x36e2aa0243ab83a2ull, 967},
    {"opaque", 37, 13, ENC_JPEG, 1, 0x63290d611ea8d523ull, 672},
    {"opaque", 37, 13, ENC_EXR, 90, 0x0627a63d7b8ae2cdull, 1883},
    {"opaque", 37, 13, ENC_RAW, 90, 0x6e165c4361696ba5ull, 7696},
    {"gradient", 64, 48, ENC_PNG, 90, 0x8fff09111a529ddbull, 1342},
    {"gradient", 64, 48, ENC_JPEG, 85, 0xbbabcf4bd373ee85ull, 1010},
    {"gradient", 64, 48, ENC_JPEG, 95, 0x75a3c73c5bddd58cull, 1520},
    {"gradient", 64, 48, ENC_JPEG, 1, 0xb4e82162e6d898c4ull, 706},
    {"gradient", 64, 48, ENC_EXR, 90, 0x4f34384fb9ab1f49ull, 6013},
    {"gradient", 64, 48, ENC_RAW, 90, 0x425e4b3d0af1e98aull, 49152},
    {"wild", 64, 48, ENC_PNG, 90, 0xad06a009b1679a70ull, 562},
    {"wild", 64, 48, ENC_JPEG, 85, 0x819190e9fc8d07ddull, 3192},
    {"wild", 64, 48, ENC_JPEG, 95, 0xeb933e4e168a70a2ull, 8735},
    {"wild", 64, 48, ENC_JPEG, 1, 0x3d3f8333c44acb19ull, 1045},
    {"wild", 64, 48, ENC_EXR, 90, 0x52730926118265eaull, 4230},
    {"wild", 64, 48, ENC_RAW, 90, 0x6a6ed0b028d0850eull, 49152},
    {"opaque", 64, 48, ENC_PNG, 90, 0x957b8db9ce8459a2ull, 676},
    {"opaque", 64, 48, ENC_JPEG, 85, 0xbbabcf4bd373ee85ull, 1010},
    {"opaque", 64, 48, ENC_JPEG, 95, 0x75a3c73c5bddd58cull, 1520},
    {"opaque", 64, 48, ENC_JPEG, 1, 0xb4e82162e6d898c4ull, 706},
    {"opaque", 64, 48, ENC_EXR, 90, 0x205e12b1b8864b7aull, 3740},
    {"opaque", 64, 48, ENC_RAW, 90, 0x297f783078e08596ull, 49152},
    {"gradient", 256, 256, ENC_PNG, 90, 0xf34611ea0c2e22e1ull, 62827},
    {"gradient", 256, 256, ENC_JPEG, 85, 0x55b80459abdf610bull, 4126},
    {"gradient", 256, 256, ENC_JPEG, 95, 0x347ef053e5f6792cull, 10345},
    {"gradient", 256, 256, ENC_JPEG, 1, 0x3a4726444c038a8eull, 1718},
    {"gradient", 256, 256, ENC_EXR, 90, 0xb17beb38edccada4ull, 65671},
    {"gradient", 256, 256, ENC_RAW, 90, 0x5b4e0f6e9b8e7228ull, 1048576},
    {"wild", 256, 256, ENC_PNG, 90, 0x48e9a774b243ca71ull, 5132},
    {"wild", 256, 256, ENC_JPEG, 85, 0xa382f9637c660b28ull, 54729},
    {"wild", 256, 256, ENC_JPEG, 95, 0x72f2a988c932e1eaull, 170699},
    {"wild", 256, 256, ENC_JPEG, 1, 0xbbe7a01b0a2db5eeull, 10153},
    {"wild", 256, 256, ENC_EXR, 90, 0x1e2a6efba429e9c3ull, 28897},
    {"wild", 256, 256, ENC_RAW, 90, 0x7aad6ebb20981a10ull, 1048576},
    {"opaque", 256, 256, ENC_PNG, 90, 0x830f86807364a3d4ull, 4187},
    {"opaque", 256, 256, ENC_JPEG, 85, 0x55b80459abdf610bull, 4126},
    {"opaque", 256, 256, ENC_JPEG, 95, 0x347ef053e5f6792cull, 10345},
    {"opaque", 256, 256, ENC_JPEG, 1, 0x3a4726444c038a8eull, 1718},
    {"opaque", 256, 256, ENC_EXR, 90, 0x0a821e9e378ec20bull, 27738},
    {"opaque", 256, 256, ENC_RAW, 90, 0x17ecaddcf61bf3bdull, 1048576},
};

static void test_golden(void) {
    static const int sizes[][2] = {{1, 1}, {37, 13}, {64, 48}, {256, 256}};
    static const char *const images[] = {"gradient", "wild", "opaque"};
    static const struct {
        enc_format fmt;
        int quality;
    } outs[] = {{ENC_PNG, 90}, {ENC_JPEG, 85}, {ENC_JPEG, 95},
                {ENC_JPEG, 1}, {ENC_EXR, 90},  {ENC_RAW, 90}};
    size_t k = 0, ngolden = sizeof goldens / sizeof goldens[0];
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++)
        for (int im = 0; im < 3; im++) {
            int w = sizes[s][0], h = sizes[s][1];
            float *img = im == 1 ? make_wild(w, h) : make_image(w, h);
            if (!img) continue;
            if (im == 2)
                for (size_t i = 0; i < (size_t)w * h; i++) img[4 * i + 3] = 1.0f;
            for (size_t o = 0; o < sizeof outs / sizeof outs[0]; o++, k++) {
                unsigned char *b = NULL;
                size_t len = 0;
                char err[256];
                int rc = enc_encode(outs[o].fmt, img, w, h, outs[o].quality, &b, &len, err);
                CHECK(rc == 0, "golden %s %dx%d format %d: %s", images[im], w, h, outs[o].fmt, err);
                uint64_t hash = rc == 0 ? fnv1a(b, len) : 0;
                const struct golden *g = k < ngolden ? &goldens[k] : NULL;
                CHECK(g && g->fmt == outs[o].fmt && g->w == w && g->h == h &&
                          g->quality == outs[o].quality && !strcmp(g->image, images[im]) &&
                          g->hash == hash && g->len == len,
                      "golden bytes changed; now {\"%s\", %d, %d, %d, %d, 0x%016llxull, %zu},",
                      images[im], w, h, outs[o].fmt, outs[o].quality, (unsigned long long)hash,
                      len);
                free(b);
            }
            free(img);
        }
    CHECK(k == ngolden, "golden table has %zu rows, the test makes %zu", ngolden, k);
}

/* The 8-bit rule on its own terms (not only "same as img_to_u8"): below 0 and NaN -> 0,
 * at or above 1 -> 255, halves round up. The rule applies to the float as stored: 0.9f is
 * 0.89999998, 255 times that is 229.49999 -> 229; 254.5f/255 is just below 254.5/255 -> 254
 * (rounding in float arithmetic would wrongly give 230 and 255). */
static void test_clamp_rule(void) {
    const float in[8][4] = {{-1.0f, -0.0f, NAN, -INFINITY},
                            {1.0f, 1.5f, 1e30f, INFINITY},
                            {0.5f / 255, 0.49f / 255, 0.51f / 255, 254.5f / 255},
                            {0.5f, 0.25f, 0.75f, 0.0f},
                            {0.2f, 0.4f, 0.6f, 0.0f},
                            {0.0f, 0.0f, 0.0f, 0.0f},
                            {1.0f, 0.0f, 1.0f, 0.5f},
                            {0.1f, 0.9f, 0.3f, 1.0f}};
    const unsigned char want[8][4] = {{0, 0, 0, 0},       {255, 255, 255, 255}, {1, 0, 1, 254},
                                      {128, 64, 191, 0},  {51, 102, 153, 0},    {0, 0, 0, 0},
                                      {255, 0, 255, 128}, {26, 229, 77, 255}};
    unsigned char *bytes = NULL;
    size_t len = 0;
    char err[256];
    int rc = enc_encode(ENC_PNG, &in[0][0], 4, 2, 0, &bytes, &len, err);
    CHECK(rc == 0, "clamp png encode: %s", err);
    if (rc) return;
    float *dec = NULL;
    int w = 0, h = 0;
    rc = enc_decode(bytes, len, ENC_PNG, &dec, &w, &h, err);
    CHECK(rc == 0 && w == 4 && h == 2, "clamp png decode: %s", err);
    if (rc == 0)
        for (int i = 0; i < 8; i++)
            for (int c = 0; c < 4; c++)
                CHECK(dec[4 * i + c] == want[i][c] / 255.0f,
                      "clamp pixel %d channel %d: in %g -> %g (%g steps), want %d", i, c, in[i][c],
                      dec[4 * i + c], dec[4 * i + c] * 255.0, want[i][c]);
    free(dec);
    free(bytes);
}

/* Grey and grey+alpha PNGs (ours never writes them, so hand-made): grey expands to R=G=B,
 * missing alpha is 1, and colour under alpha 0 survives the read (no premultiplication). */
/* 3x1 grey: 0, 128, 255. */
static const unsigned char png_grey_3x1[] = {
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48,
    0x44, 0x52, 0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x01, 0x08, 0x00, 0x00, 0x00,
    0x00, 0x3e, 0x8b, 0x4b, 0x68, 0x00, 0x00, 0x00, 0x0c, 0x49, 0x44, 0x41, 0x54, 0x78,
    0x9c, 0x63, 0x60, 0x68, 0xf8, 0x0f, 0x00, 0x02, 0x03, 0x01, 0x80, 0x24, 0x61, 0xf5,
    0x97, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82};
/* 2x1 grey+alpha: (10, alpha 0), (200, alpha 77). */
static const unsigned char png_greyalpha_2x1[] = {
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48,
    0x44, 0x52, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x01, 0x08, 0x04, 0x00, 0x00,
    0x00, 0x5e, 0x2b, 0xb7, 0x01, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x44, 0x41, 0x54, 0x78,
    0x9c, 0x63, 0xe0, 0x62, 0x38, 0xe1, 0x0b, 0x00, 0x02, 0x0a, 0x01, 0x20, 0x5b, 0x47,
    0x33, 0x98, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82};

static void test_grey(void) {
    char err[256];
    float *d = NULL;
    int w = 0, h = 0;
    int rc = enc_decode(png_grey_3x1, sizeof png_grey_3x1, -1, &d, &w, &h, err);
    CHECK(rc == 0 && w == 3 && h == 1, "grey png decode: %s", err);
    if (rc == 0) {
        const float g[3] = {0.0f, 128 / 255.0f, 1.0f};
        for (int i = 0; i < 3; i++)
            CHECK(d[4 * i] == g[i] && d[4 * i + 1] == g[i] && d[4 * i + 2] == g[i] &&
                      d[4 * i + 3] == 1.0f,
                  "grey pixel %d: %g %g %g %g", i, d[4 * i], d[4 * i + 1], d[4 * i + 2],
                  d[4 * i + 3]);
    }
    free(d);
    d = NULL;
    rc = enc_decode(png_greyalpha_2x1, sizeof png_greyalpha_2x1, -1, &d, &w, &h, err);
    CHECK(rc == 0 && w == 2 && h == 1, "grey+alpha png decode: %s", err);
    if (rc == 0) {
        const float g[2] = {10 / 255.0f, 200 / 255.0f}, a[2] = {0.0f, 77 / 255.0f};
        for (int i = 0; i < 2; i++)
            CHECK(d[4 * i] == g[i] && d[4 * i + 1] == g[i] && d[4 * i + 2] == g[i] &&
                      d[4 * i + 3] == a[i],
                  "grey+alpha pixel %d: %g %g %g %g", i, d[4 * i], d[4 * i + 1], d[4 * i + 2],
                  d[4 * i + 3]);
    }
    free(d);
}

/* The isosurface's depth: EXR carries it as a fifth float channel Z, bit for bit (NaN where a
 * ray hit nothing, and any other float), beside RGBA unchanged; the other formats write the same
 * bytes as without it, and so does EXR when depth is NULL. */
static void test_depth(int w, int h) {
    float *img = make_image(w, h);
    float *depth = malloc((size_t)w * h * sizeof(float));
    if (!img || !depth) {
        CHECK(0, "out of memory for %dx%d", w, h);
        free(img);
        free(depth);
        return;
    }
    for (size_t i = 0; i < (size_t)w * h; i++)
        depth[i] = i % 3 == 0 ? NAN : i % 7 == 1 ? wild[i % NWILD] : 10.0f + 0.25f * (float)i;
    char err[256];
    for (int f = ENC_PNG; f <= ENC_RAW; f++) {
        unsigned char *a = NULL, *b = NULL, *c = NULL;
        size_t la = 0, lb = 0, lc = 0;
        int ra = enc_encode((enc_format)f, img, w, h, 90, &a, &la, err);
        int rb = enc_encode_depth((enc_format)f, img, NULL, w, h, 90, &b, &lb, err);
        int rc = enc_encode_depth((enc_format)f, img, depth, w, h, 90, &c, &lc, err);
        CHECK(ra == 0 && rb == 0 && rc == 0, "format %d %dx%d: %s", f, w, h, err);
        CHECK(la == lb && a && b && memcmp(a, b, la) == 0, "format %d: NULL depth changes bytes",
              f);
        if (f != ENC_EXR)
            CHECK(la == lc && c && memcmp(a, c, la) == 0, "format %d: depth changes bytes", f);
        if (f == ENC_EXR && rc == 0) {
            CHECK(lc > la, "exr with Z is larger: %zu vs %zu", lc, la);
            float *rgba = NULL, *z = NULL;
            int dw = 0, dh = 0, zw = 0, zh = 0;
            int d1 = enc_decode(c, lc, -1, &rgba, &dw, &dh, err);
            CHECK(d1 == 0 && dw == w && dh == h, "exr+Z decodes as RGBA: %s", err);
            size_t bad = 0;
            for (size_t i = 0; d1 == 0 && i < (size_t)w * h * 4; i++)
                bad += !same_bits(rgba[i], img[i]);
            CHECK(bad == 0, "%dx%d: %zu RGBA floats changed by the Z channel", w, h, bad);
            int d2 = enc_decode_depth(c, lc, &z, &zw, &zh, err);
            CHECK(d2 == 0 && z && zw == w && zh == h, "Z decodes: %s", err);
            bad = 0;
            for (size_t i = 0; d2 == 0 && i < (size_t)w * h; i++) bad += !same_bits(z[i], depth[i]);
            CHECK(bad == 0, "%dx%d: %zu depth values changed", w, h, bad);
            free(rgba);
            free(z);
            /* The same pixels, the same bytes. */
            unsigned char *again = NULL;
            size_t lg = 0;
            CHECK(enc_encode_depth(ENC_EXR, img, depth, w, h, 90, &again, &lg, err) == 0 &&
                      lg == lc && memcmp(again, c, lc) == 0,
                  "exr+Z bytes are a function of the pixels");
            free(again);
            /* Without a Z channel, or not an EXR: an error. */
            z = (float *)1;
            CHECK(enc_decode_depth(a, la, &z, &zw, &zh, err) == -1 && z == NULL &&
                      strstr(err, "no Z channel"),
                  "exr without Z: %s", err);
        }
        if (f == ENC_PNG) {
            float *z = (float *)1;
            int zw = 0, zh = 0;
            CHECK(enc_decode_depth(a, la, &z, &zw, &zh, err) == -1 && z == NULL &&
                      strstr(err, "not an EXR"),
                  "png: %s", err);
        }
        free(a);
        free(b);
        free(c);
    }
    free(img);
    free(depth);
}

/* enc_f32_to_le: IEEE binary32, little-endian, NaN kept. */
static void test_f32_le(void) {
    const float v[3] = {1.0f, -2.0f, NAN};
    unsigned char b[12];
    enc_f32_to_le(b, v, 3);
    uint32_t nan_bits;
    memcpy(&nan_bits, &v[2], 4);
    const unsigned char want[8] = {0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00, 0xc0};
    CHECK(memcmp(b, want, 8) == 0, "1, -2 little-endian");
    uint32_t got =
        (uint32_t)b[8] | (uint32_t)b[9] << 8 | (uint32_t)b[10] << 16 | (uint32_t)b[11] << 24;
    CHECK(got == nan_bits, "NaN bits 0x%08x, want 0x%08x", got, nan_bits);
    char err[256];
    float *z = NULL;
    int w = 0, h = 0;
    CHECK(enc_decode_depth(NULL, 0, &z, &w, &h, err) == -1 && err[0], "no bytes: %s", err);
    CHECK(enc_decode_depth(b, 12, NULL, &w, &h, err) == -1 && err[0], "NULL out: %s", err);
}

/* Raw is little-endian f32 RGBA with no header, whatever the host. */
static void test_raw_layout(void) {
    const float px[4] = {1.0f, -2.0f, 0.5f, 0.0f};
    const unsigned char want[16] = {0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00, 0xc0,
                                    0x00, 0x00, 0x00, 0x3f, 0x00, 0x00, 0x00, 0x00};
    unsigned char *bytes = NULL;
    size_t len = 0;
    char err[256];
    int rc = enc_encode(ENC_RAW, px, 1, 1, 0, &bytes, &len, err);
    CHECK(rc == 0 && len == 16 && memcmp(bytes, want, 16) == 0, "raw layout: %s", err);
    free(bytes);
}

#define EXPECT_ENC_FAIL(fmt, img, w, h, q, what)                                                   \
    do {                                                                                           \
        unsigned char *o_ = (unsigned char *)1;                                                    \
        size_t l_ = 7;                                                                             \
        char e_[256] = "";                                                                         \
        int r_ = enc_encode(fmt, img, w, h, q, &o_, &l_, e_);                                      \
        CHECK(r_ == -1 && e_[0] && o_ == NULL && l_ == 0, "%s: rc %d err '%s'", what, r_, e_);     \
        if (r_ == 0)                                                                               \
            free(o_);                                                                              \
        else                                                                                       \
            printf("  expected error (%s): %s\n", what, e_);                                       \
    } while (0)

#define EXPECT_DEC_FAIL(data, len, hint, w0, h0, what)                                             \
    do {                                                                                           \
        float *p_ = NULL;                                                                          \
        int w_ = (w0), h_ = (h0);                                                                  \
        char e_[256] = "";                                                                         \
        int r_ = enc_decode(data, len, hint, &p_, &w_, &h_, e_);                                   \
        CHECK(r_ == -1 && e_[0] && p_ == NULL, "%s: rc %d err '%s'", what, r_, e_);                \
        if (r_ == 0)                                                                               \
            free(p_);                                                                              \
        else                                                                                       \
            printf("  expected error (%s): %s\n", what, e_);                                       \
    } while (0)

static void test_errors(const float *img) {
    EXPECT_ENC_FAIL(ENC_PNG, img, 0, 8, 0, "png width 0");
    EXPECT_ENC_FAIL(ENC_PNG, img, 8, 0, 0, "png height 0");
    EXPECT_ENC_FAIL(ENC_EXR, img, -3, 8, 0, "exr negative width");
    EXPECT_ENC_FAIL(ENC_RAW, img, 70000, 1, 0, "raw width 70000");
    EXPECT_ENC_FAIL(ENC_RAW, img, INT_MAX, INT_MAX, 0, "raw INT_MAX squared");
    EXPECT_ENC_FAIL(ENC_JPEG, img, 65501, 1, 90, "jpeg width 65501");
    EXPECT_ENC_FAIL(ENC_JPEG, img, 8, 8, 0, "jpeg quality 0");
    EXPECT_ENC_FAIL(ENC_JPEG, img, 8, 8, 101, "jpeg quality 101");
    EXPECT_ENC_FAIL(ENC_JPEG, img, 8, 8, -5, "jpeg quality -5");
    EXPECT_ENC_FAIL(ENC_PNG, NULL, 8, 8, 0, "png NULL pixels");
    EXPECT_ENC_FAIL(ENC_RAW, NULL, 8, 8, 0, "raw NULL pixels");
    EXPECT_ENC_FAIL((enc_format)7, img, 8, 8, 90, "unknown format");

    char err[256] = "";
    size_t len = 0;
    int rc = enc_encode(ENC_PNG, img, 8, 8, 0, NULL, &len, err);
    CHECK(rc == -1 && err[0], "NULL out pointer: rc %d", rc);
    /* err may be NULL: still an error code, and no crash. */
    unsigned char *o = NULL;
    rc = enc_encode(ENC_PNG, img, 0, 8, 0, &o, &len, NULL);
    CHECK(rc == -1 && o == NULL, "NULL err buffer: rc %d", rc);
    /* Quality is JPEG's alone; PNG, EXR and raw accept any value. */
    rc = enc_encode(ENC_PNG, img, 8, 8, 0, &o, &len, err);
    CHECK(rc == 0, "png ignores quality 0: %s", err);
    free(o);
    /* Quality 1 and 100 are in range, and the quality reaches the encoder. */
    unsigned char *q1 = NULL, *q100 = NULL;
    size_t l1 = 0, l100 = 0;
    rc = enc_encode(ENC_JPEG, img, 64, 64, 1, &q1, &l1, err);
    CHECK(rc == 0, "jpeg quality 1: %s", err);
    rc = enc_encode(ENC_JPEG, img, 64, 64, 100, &q100, &l100, err);
    CHECK(rc == 0, "jpeg quality 100: %s", err);
    CHECK(l1 < l100, "jpeg q1 %zu bytes should be smaller than q100 %zu", l1, l100);
    free(q1);
    free(q100);

    static const unsigned char garbage[] = "this is not an image, just some text bytes";
    EXPECT_DEC_FAIL(garbage, sizeof garbage, -1, 0, 0, "garbage bytes");
    EXPECT_DEC_FAIL(NULL, 100, -1, 0, 0, "NULL data");
    EXPECT_DEC_FAIL(garbage, 0, -1, 0, 0, "zero length");
    EXPECT_DEC_FAIL(garbage, sizeof garbage, 9, 0, 0, "unknown hint");
    static const unsigned char png_sig_junk[] = "\x89PNG\r\n\x1a\nnot really a png after all";
    EXPECT_DEC_FAIL(png_sig_junk, sizeof png_sig_junk, -1, 0, 0, "png signature then junk");
    static const unsigned char exr_magic_junk[] = "\x76\x2f\x31\x01junkjunkjunkjunkjunk";
    EXPECT_DEC_FAIL(exr_magic_junk, sizeof exr_magic_junk, -1, 0, 0, "exr magic then junk");
    static const unsigned char jpeg_soi_junk[] = "\xff\xd8\xff junk junk junk";
    EXPECT_DEC_FAIL(jpeg_soi_junk, sizeof jpeg_soi_junk, -1, 0, 0, "jpeg SOI then junk");

    /* Truncated and corrupted real files. A corrupted PNG makes libpng print one
     * "libpng error: ..." line to stderr (OIIO installs no handler of its own); expected.
     * JPEG has no checksum: corrupted entropy data decodes to wrong pixels without an error,
     * so for JPEG only truncation is checked. */
    unsigned char *b = NULL;
    size_t bl = 0;
    if (enc_encode(ENC_PNG, img, 64, 64, 0, &b, &bl, err) == 0) {
        EXPECT_DEC_FAIL(b, bl / 2, -1, 0, 0, "png cut in half");
        EXPECT_DEC_FAIL(b, 40, -1, 0, 0, "png cut after the header");
        EXPECT_DEC_FAIL(b, bl - 1, -1, 0, 0, "png missing its last byte");
        b[bl / 2] ^= 0x55;
        EXPECT_DEC_FAIL(b, bl, -1, 0, 0, "png with a flipped byte");
        free(b);
    }
    if (enc_encode(ENC_JPEG, img, 64, 64, 90, &b, &bl, err) == 0) {
        EXPECT_DEC_FAIL(b, bl * 2 / 3, -1, 0, 0, "jpeg cut at two thirds");
        EXPECT_DEC_FAIL(b, bl - 2, -1, 0, 0, "jpeg without its EOI marker");
        free(b);
    }
    if (enc_encode(ENC_EXR, img, 64, 64, 0, &b, &bl, err) == 0) {
        EXPECT_DEC_FAIL(b, bl / 2, -1, 0, 0, "exr cut in half");
        EXPECT_DEC_FAIL(b, bl - 1, -1, 0, 0, "exr missing its last byte");
        b[bl / 2] ^= 0x55;
        EXPECT_DEC_FAIL(b, bl, -1, 0, 0, "exr with a flipped byte");
        free(b);
    }

    /* Raw: the length must match the given size exactly. */
    if (enc_encode(ENC_RAW, img, 8, 8, 0, &b, &bl, err) == 0) {
        EXPECT_DEC_FAIL(b, bl - 1, ENC_RAW, 8, 8, "raw one byte short");
        EXPECT_DEC_FAIL(b, bl, ENC_RAW, 8, 9, "raw wrong height");
        EXPECT_DEC_FAIL(b, bl, ENC_RAW, 0, 8, "raw width 0");
        EXPECT_DEC_FAIL(b, bl, ENC_RAW, INT_MAX, INT_MAX, "raw huge size");
        free(b);
    }
    float *p = NULL;
    rc = enc_decode(garbage, sizeof garbage, -1, &p, NULL, NULL, err);
    CHECK(rc == -1 && err[0] && p == NULL, "decode NULL size pointers: rc %d", rc);
}

static void test_write_file(const float *img) {
    unsigned char *b = NULL;
    size_t bl = 0;
    char err[256];
    if (enc_encode(ENC_PNG, img, 16, 16, 0, &b, &bl, err) != 0) {
        CHECK(0, "write_file setup: %s", err);
        return;
    }
    char path[128];
    snprintf(path, sizeof path, "/tmp/cohray_test_encode_%ld.png", (long)getpid());
    int rc = enc_write_file(path, b, bl, err);
    CHECK(rc == 0, "write %s: %s", path, err);
    FILE *f = fopen(path, "rb");
    CHECK(f != NULL, "reopen %s", path);
    if (f) {
        unsigned char *back = malloc(bl + 1);
        size_t got = back ? fread(back, 1, bl + 1, f) : 0;
        CHECK(got == bl && memcmp(back, b, bl) == 0, "file holds %zu bytes, want %zu", got, bl);
        free(back);
        fclose(f);
    }
    remove(path);
    rc = enc_write_file("/nonexistent-dir-cohray/x.png", b, bl, err);
    CHECK(rc == -1 && strstr(err, "No such file"), "write to a missing directory: '%s'", err);
    if (rc) printf("  expected error (missing directory): %s\n", err);
    rc = enc_write_file(NULL, b, bl, err);
    CHECK(rc == -1 && err[0], "write NULL path: '%s'", err);
    rc = enc_write_file(path, NULL, 10, err);
    CHECK(rc == -1 && err[0], "write NULL data: '%s'", err);
    if (access("/dev/full", W_OK) == 0) {
        rc = enc_write_file("/dev/full", b, bl, err);
        CHECK(rc == -1 && err[0], "write to /dev/full: '%s'", err);
        if (rc) printf("  expected error (/dev/full): %s\n", err);
        /* A failed write must not unlink the path (it once removed the device node). */
        CHECK(access("/dev/full", F_OK) == 0, "/dev/full is gone after a failed write");
    }
    free(b);
}

/* Encoders and decoders run on pool workers at once: each thread encodes and decodes every
 * format and must get the same bytes and pixels as a lone call did. */
typedef struct {
    const float *img;
    int w, h;
    unsigned char *ref[4];
    size_t ref_len[4];
    int failures;
    char first[300]; /* what went wrong first, for the report */
} mt_job;

static void mt_fail(mt_job *j, int fmt, const char *what, const char *err) {
    if (j->failures++ == 0) snprintf(j->first, sizeof j->first, "format %d: %s %s", fmt, what, err);
}

static void *mt_worker(void *arg) {
    mt_job *j = arg;
    char err[256];
    for (int it = 0; it < 6; it++)
        for (int f = 0; f < 4; f++) {
            unsigned char *b = NULL;
            size_t bl = 0;
            if (enc_encode((enc_format)f, j->img, j->w, j->h, 90, &b, &bl, err) != 0) {
                mt_fail(j, f, "encode:", err);
            } else if (bl != j->ref_len[f] || memcmp(b, j->ref[f], bl) != 0) {
                mt_fail(j, f, "bytes differ from the single-threaded encode", "");
            } else {
                float *d = NULL;
                int w = j->w, h = j->h;
                if (enc_decode(b, bl, f == ENC_RAW ? ENC_RAW : -1, &d, &w, &h, err) != 0)
                    mt_fail(j, f, "decode:", err);
                else if (w != j->w || h != j->h)
                    mt_fail(j, f, "decoded size differs", "");
                free(d);
            }
            free(b);
        }
    return NULL;
}

static void test_threads(const float *img, int w, int h) {
    enum { NT = 6 };
    mt_job jobs[NT];
    unsigned char *ref[4] = {0};
    size_t ref_len[4] = {0};
    char err[256];
    for (int f = 0; f < 4; f++)
        if (enc_encode((enc_format)f, img, w, h, 90, &ref[f], &ref_len[f], err) != 0) {
            CHECK(0, "threads setup format %d: %s", f, err);
            for (int g = 0; g < f; g++) free(ref[g]);
            return;
        }
    pthread_t t[NT];
    int started = 0;
    for (int i = 0; i < NT; i++) {
        jobs[i] = (mt_job){.img = img, .w = w, .h = h};
        memcpy(jobs[i].ref, ref, sizeof ref);
        memcpy(jobs[i].ref_len, ref_len, sizeof ref_len);
        if (pthread_create(&t[i], NULL, mt_worker, &jobs[i]) == 0)
            started++;
        else
            break;
    }
    int failures = 0;
    const char *first = "";
    for (int i = 0; i < started; i++) {
        pthread_join(t[i], NULL);
        if (jobs[i].failures && !failures) first = jobs[i].first;
        failures += jobs[i].failures;
    }
    CHECK(started == NT && failures == 0,
          "%d threads started, %d failed encodes/decodes; first: %s", started, failures, first);
    for (int f = 0; f < 4; f++) free(ref[f]);
}

/* Information only: best of 5 encodes of a 512x512 frame per format, after a warm-up call
 * (the first call into OIIO builds its plugin catalogue). */
static void print_timings(void) {
    const int w = 512, h = 512;
    float *img = make_image(w, h);
    if (!img) return;
    const char *names[5] = {"png", "jpeg q85", "jpeg q95", "exr", "raw"};
    const enc_format fmts[5] = {ENC_PNG, ENC_JPEG, ENC_JPEG, ENC_EXR, ENC_RAW};
    const int quality[5] = {0, 85, 95, 0, 0};
    printf("encode 512x512 (best of 5):\n");
    for (int f = 0; f < 5; f++) {
        double best = 1e30;
        size_t len = 0;
        for (int rep = 0; rep < 6; rep++) {
            unsigned char *b = NULL;
            char err[256];
            double t0 = now_ms();
            int rc = enc_encode(fmts[f], img, w, h, quality[f], &b, &len, err);
            double t = now_ms() - t0;
            free(b);
            if (rc) {
                printf("  %s: %s\n", names[f], err);
                break;
            }
            if (rep > 0 && t < best) best = t;
        }
        printf("  %-8s %8.2f ms %9zu bytes\n", names[f], best, len);
    }
    free(img);
}

int main(void) {
    static const int sizes[][2] = {{1, 1}, {37, 13}, {13, 37}, {64, 48}, {256, 256}};
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
        int w = sizes[s][0], h = sizes[s][1];
        float *img = make_image(w, h), *wildimg = make_wild(w, h);
        if (!img || !wildimg) {
            CHECK(0, "out of memory for %dx%d", w, h);
            return CHECK_DONE();
        }
        test_png("gradient", img, w, h);
        test_png("wild", wildimg, w, h);
        test_exact(ENC_EXR, "gradient", img, w, h);
        test_exact(ENC_EXR, "wild", wildimg, w, h);
        test_exact(ENC_RAW, "gradient", img, w, h);
        test_exact(ENC_RAW, "wild", wildimg, w, h);
        test_jpeg("gradient", img, w, h, 95, 8, 40.0, 1.5);
        test_jpeg("gradient", img, w, h, 85, 48, 36.0, 2.0);
        free(img);
        free(wildimg);
    }
    test_golden();
    test_clamp_rule();
    test_grey();
    test_raw_layout();
    test_f32_le();
    test_depth(1, 1);
    test_depth(37, 13);
    test_depth(256, 256);

    float *img = make_image(64, 64);
    if (img) {
        test_errors(img);
        test_write_file(img);
        test_threads(img, 64, 64);
        free(img);
    }
    print_timings();
    return CHECK_DONE();
}
