/* encode.cpp - image encoding and decoding in memory: the project's one C++ file, an OpenImageIO
 * shim behind the C header proto/encode.h.
 *
 * Why it looks the way it does (NOTES-deps.md "OpenImageIO 2.4.7" has the measurements):
 * - Output goes to an in-memory Filesystem::IOVecOutput named by "oiio:ioproxy"; input comes
 *   from a Filesystem::IOMemReader, and the proxy is put into the open() config as well,
 *   because ImageInput::open ignores a separate proxy argument when a config is given.
 * - "oiio:UnassociatedAlpha" = 1 on write and on read: our pixels are straight alpha, and
 *   without it OIIO divides (write) or multiplies (read) PNG colours by alpha.
 * - PNG uses zlib level 1 with the SUB filter: the defaults cost ~9x the time for ~20% smaller
 *   files, more than a render takes.
 * - 8-bit values come from core/image.h (round(255*clamp(v,0,1)), no gamma), so every 8-bit
 *   output in the project rounds the same way; decoding divides by 255 ourselves rather than
 *   trusting OIIO's uint8 -> float conversion to be exactly v/255.
 * - JPEG keeps full chroma (4:4:4) from quality 90 up; EXR is zip at zlib level 1 with an empty
 *   capDate, so the same pixels always give the same bytes.
 * - Decoding refuses truncated PNG and JPEG before OIIO sees them (see the functions below for
 *   the OIIO and libjpeg behaviours that make this necessary).
 * - Raw f32 never touches OIIO.
 * - No exception crosses the C boundary: each entry point catches everything and reports it.
 * - No global mutable state: every call owns its ImageInput/ImageOutput, proxy and buffers, and
 *   OIIO's error text is read from the object (or OIIO::geterror(), which is per-thread). */
#include "encode.h"

#include <cerrno>
#include <cstdarg>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <string>
#include <system_error>
#include <vector>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

extern "C" {
#include "../core/image.h"
}

using OIIO::ImageInput;
using OIIO::ImageOutput;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

namespace {

/* Largest side we encode or decode. JPEG's own limit (libjpeg JPEG_MAX_DIMENSION) is 65500. */
constexpr int ENC_MAX_DIM = 65535;
constexpr int ENC_MAX_DIM_JPEG = 65500;
/* Largest image enc_decode() will allocate for (16384 x 8192, 2 GiB of float RGBA): a decoder
 * fed untrusted bytes must not let a 50-byte header claim 65535 x 65535 (68 GB). */
constexpr size_t ENC_MAX_DECODE_PIXELS = size_t(1) << 27;
/* EXR compression: lossless zip (16 scanlines per block) at zlib level 1, for the same reason
 * as PNG's level 1. Measured at 512x512 float RGBA: none 9 ms / 4.2 MB; zip:1 12-23 ms /
 * 0.3-0.9 MB; zip (level 4) 20-34 ms / 0.2-0.8 MB; piz 25 ms / 1.2-1.7 MB; zips slower and
 * larger. (pxr24 and b44 are lossy for float and out.) */
const char *const ENC_EXR_COMPRESSION = "zip:1";

void set_err(char *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void set_err(char *err, const char *fmt, ...) {
    if (!err) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, 256, fmt, ap);
    va_end(ap);
}

/* OIIO error strings may span lines; keep the first line so err stays one readable message. */
std::string first_line(std::string s) {
    size_t nl = s.find('\n');
    if (nl != std::string::npos) s.resize(nl);
    if (s.empty()) s = "unknown OpenImageIO error";
    return s;
}

const char *fmt_name(enc_format fmt) {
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

bool little_endian_host() {
    const uint32_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}

/* n = w*h pixels and n*16 bytes (float RGBA), overflow-checked. Dimensions already validated. */
bool pixel_count(int w, int h, size_t *n) {
    size_t sw = size_t(w), sh = size_t(h);
    if (sh != 0 && sw > SIZE_MAX / sh) return false;
    size_t p = sw * sh;
    if (p > SIZE_MAX / (4 * sizeof(float))) return false;
    *n = p;
    return true;
}

/* Copies float RGBA to little-endian bytes (or back: the swap is its own inverse). */
void copy_f32_le(unsigned char *dst, const unsigned char *src, size_t nfloats) {
    if (little_endian_host()) {
        std::memcpy(dst, src, nfloats * 4);
        return;
    }
    for (size_t i = 0; i < nfloats; i++) {
        dst[4 * i + 0] = src[4 * i + 3];
        dst[4 * i + 1] = src[4 * i + 2];
        dst[4 * i + 2] = src[4 * i + 1];
        dst[4 * i + 3] = src[4 * i + 0];
    }
}

/* Hands a std::vector's bytes to the C caller as a malloc'd buffer. */
int give_bytes(const std::vector<unsigned char> &v, unsigned char **out, size_t *out_len,
               char *err) {
    if (v.empty()) {
        set_err(err, "encoder produced no bytes");
        return -1;
    }
    unsigned char *p = static_cast<unsigned char *>(std::malloc(v.size()));
    if (!p) {
        set_err(err, "out of memory (%zu bytes for the encoded image)", v.size());
        return -1;
    }
    std::memcpy(p, v.data(), v.size());
    *out = p;
    *out_len = v.size();
    return 0;
}

/* Writes one image through OIIO into memory. data has spec's size and format, contiguous. */
int oiio_write(const char *fname, ImageSpec &spec, const void *data,
               std::vector<unsigned char> &bytes, char *err) {
    OIIO::Filesystem::IOVecOutput vec(bytes);
    OIIO::Filesystem::IOProxy *proxy = &vec;
    spec.attribute("oiio:ioproxy", TypeDesc::PTR, &proxy);
    spec.attribute("oiio:UnassociatedAlpha", 1);
    auto out = ImageOutput::create(fname, proxy);
    if (!out) {
        set_err(err, "no OpenImageIO writer for %s: %s", fname,
                first_line(OIIO::geterror()).c_str());
        return -1;
    }
    /* One encode runs per pool worker: OIIO's own helper threads would only oversubscribe. */
    out->threads(1);
    if (!out->open(fname, spec)) {
        set_err(err, "%s: open failed: %s", fname, first_line(out->geterror()).c_str());
        return -1;
    }
    bool ok = out->write_image(spec.format, data);
    /* close() flushes the trailer (PNG IEND, EXR offsets): its failure is a failure too. */
    bool closed = out->close();
    if (!ok || !closed) {
        set_err(err, "%s: write failed: %s", fname, first_line(out->geterror()).c_str());
        return -1;
    }
    return 0;
}

int encode_impl(enc_format fmt, const float *rgba, int width, int height, int quality,
                unsigned char **out, size_t *out_len, char *err) {
    if (!out || !out_len) {
        set_err(err, "encode: NULL output pointer");
        return -1;
    }
    *out = nullptr;
    *out_len = 0;
    if (fmt != ENC_PNG && fmt != ENC_JPEG && fmt != ENC_EXR && fmt != ENC_RAW) {
        set_err(err, "encode: unknown format %d", int(fmt));
        return -1;
    }
    if (!rgba) {
        set_err(err, "encode %s: NULL pixel buffer", fmt_name(fmt));
        return -1;
    }
    const int maxdim = fmt == ENC_JPEG ? ENC_MAX_DIM_JPEG : ENC_MAX_DIM;
    if (width < 1 || height < 1 || width > maxdim || height > maxdim) {
        set_err(err, "encode %s: image size %dx%d out of range (1..%d per side)", fmt_name(fmt),
                width, height, maxdim);
        return -1;
    }
    /* Quality means something only to JPEG; other formats ignore it (the server may pass its
     * default for every format). */
    if (fmt == ENC_JPEG && (quality < 1 || quality > 100)) {
        set_err(err, "encode jpeg: quality %d out of range 1..100", quality);
        return -1;
    }
    size_t n;
    if (!pixel_count(width, height, &n)) {
        set_err(err, "encode %s: %dx%d pixels overflow size_t", fmt_name(fmt), width, height);
        return -1;
    }

    std::vector<unsigned char> bytes;
    switch (fmt) {
    case ENC_RAW: {
        /* Straight into the caller's buffer: raw is the format picked for speed. */
        const size_t len = n * 4 * sizeof(float);
        unsigned char *p = static_cast<unsigned char *>(std::malloc(len));
        if (!p) {
            set_err(err, "encode raw: out of memory (%zu bytes)", len);
            return -1;
        }
        copy_f32_le(p, reinterpret_cast<const unsigned char *>(rgba), n * 4);
        *out = p;
        *out_len = len;
        return 0;
    }
    case ENC_PNG: {
        /* An opaque frame (the usual case: an opaque background) is written as RGB: the same
         * pixels to any reader (a PNG without alpha is opaque), a quarter less to compress. */
        bool opaque = true;
        for (size_t i = 0; i < n && opaque; i++) opaque = img_to_u8(rgba[i * 4 + 3]) == 255;
        const int nch = opaque ? 3 : 4;
        std::vector<uint8_t> u8(n * nch);
        img_to_u8_buf(rgba, n, nch, u8.data());
        ImageSpec spec(width, height, nch, TypeDesc::UINT8);
        spec.attribute("png:compressionLevel", 1);
        spec.attribute("png:filter", 16); /* PNG_FILTER_SUB */
        if (oiio_write("memory.png", spec, u8.data(), bytes, err)) return -1;
        break;
    }
    case ENC_JPEG: {
        std::vector<uint8_t> u8(n * 3);
        img_to_u8_buf(rgba, n, 3, u8.data());
        ImageSpec spec(width, height, 3, TypeDesc::UINT8);
        spec.attribute("Compression", "jpeg:" + std::to_string(quality));
        /* libjpeg's default 4:2:0 halves colour resolution whatever the quality, which smears
         * the colour edges between materials; from quality 90 up keep full chroma (the rule
         * ImageMagick uses). Measured at 512x512: ~1.3-2x the bytes and time of 4:2:0. */
        spec.attribute("jpeg:subsampling", quality >= 90 ? "4:4:4" : "4:2:0");
        if (oiio_write("memory.jpg", spec, u8.data(), bytes, err)) return -1;
        break;
    }
    case ENC_EXR: {
        ImageSpec spec(width, height, 4, TypeDesc::FLOAT);
        spec.attribute("compression", ENC_EXR_COMPRESSION);
        /* OIIO stamps EXR with the wall clock (capDate) unless told otherwise; an empty one
         * keeps the bytes a pure function of the pixels (caching, ETags, tests). */
        spec.attribute("DateTime", "");
        if (oiio_write("memory.exr", spec, rgba, bytes, err)) return -1;
        break;
    }
    }
    return give_bytes(bytes, out, out_len, err);
}

/* Format from the first bytes; nullptr when none of ours. */
const char *sniff(const unsigned char *d, size_t len) {
    static const unsigned char png[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    static const unsigned char jpg[3] = {0xff, 0xd8, 0xff};
    static const unsigned char exr[4] = {0x76, 0x2f, 0x31, 0x01};
    if (len >= 8 && !std::memcmp(d, png, 8)) return "png";
    if (len >= 3 && !std::memcmp(d, jpg, 3)) return "jpeg";
    if (len >= 4 && !std::memcmp(d, exr, 4)) return "openexr";
    return nullptr;
}

/* True when a PNG's chunks are all complete up to IEND. OIIO 2.4.7's PNG reader leaks its
 * error string (a longjmp out of its read callback skips the destructor) and libpng prints to
 * stderr when a read runs past the end, so truncated files are turned away before OIIO sees
 * them. Corruption inside complete chunks (CRC, zlib) is still left to libpng. */
bool png_chunks_complete(const unsigned char *d, size_t len, size_t *stop) {
    size_t pos = 8;
    while (len - pos >= 12) {
        const uint32_t n = uint32_t(d[pos]) << 24 | uint32_t(d[pos + 1]) << 16 |
                           uint32_t(d[pos + 2]) << 8 | uint32_t(d[pos + 3]);
        if (n > 0x7fffffffu || len - pos - 12 < n) break; /* PNG caps chunks at 2^31-1 */
        if (!std::memcmp(d + pos + 4, "IEND", 4)) return true;
        pos += 12 + size_t(n);
    }
    *stop = pos;
    return false;
}

int decode_raw(const unsigned char *data, size_t len, float **rgba, int w, int h, char *err) {
    if (w < 1 || h < 1 || w > ENC_MAX_DIM || h > ENC_MAX_DIM) {
        set_err(err, "decode raw: image size %dx%d out of range (1..%d per side)", w, h,
                ENC_MAX_DIM);
        return -1;
    }
    size_t n;
    if (!pixel_count(w, h, &n)) {
        set_err(err, "decode raw: %dx%d pixels overflow size_t", w, h);
        return -1;
    }
    size_t want = n * 4 * sizeof(float);
    if (len != want) {
        set_err(err, "decode raw: %zu bytes, expected %zu for %dx%d float RGBA", len, want, w, h);
        return -1;
    }
    float *p = static_cast<float *>(std::malloc(want));
    if (!p) {
        set_err(err, "decode raw: out of memory (%zu bytes)", want);
        return -1;
    }
    copy_f32_le(reinterpret_cast<unsigned char *>(p), data, n * 4);
    *rgba = p;
    return 0;
}

int decode_oiio(const unsigned char *data, size_t len, const char *format, float **rgba, int *width,
                int *height, char *err) {
    OIIO::Filesystem::IOMemReader mem(data, len);
    OIIO::Filesystem::IOProxy *proxy = &mem;
    ImageSpec config;
    config.attribute("oiio:ioproxy", TypeDesc::PTR, &proxy);
    config.attribute("oiio:UnassociatedAlpha", 1);
    /* Create by format name: the bytes decided the reader, so OIIO must not go on to try every
     * other plugin on data that failed the right one. */
    auto in = ImageInput::create(format, false, &config, proxy);
    if (!in) {
        set_err(err, "decode %s: no OpenImageIO reader: %s", format,
                first_line(OIIO::geterror()).c_str());
        return -1;
    }
    in->threads(1);
    ImageSpec spec;
    if (!in->open("memory", spec, config)) {
        set_err(err, "decode %s: %s", format, first_line(in->geterror()).c_str());
        return -1;
    }
    const int w = spec.width, h = spec.height, nch = spec.nchannels;
    if (spec.deep) {
        set_err(err, "decode %s: deep images are not supported", format);
        return -1;
    }
    if (w < 1 || h < 1 || w > ENC_MAX_DIM || h > ENC_MAX_DIM || nch < 1 || spec.depth != 1) {
        set_err(err, "decode %s: unsupported image %dx%dx%d with %d channels", format, w, h,
                spec.depth, nch);
        return -1;
    }
    size_t n;
    if (!pixel_count(w, h, &n) || n > ENC_MAX_DECODE_PIXELS) {
        set_err(err, "decode %s: %dx%d is larger than the %zu-pixel decode limit", format, w, h,
                ENC_MAX_DECODE_PIXELS);
        return -1;
    }
    /* Channels to read: grey (1), grey+alpha (2), or RGB first (OIIO orders R,G,B,A first) and
     * alpha wherever the spec says it is. */
    const int alpha = spec.alpha_channel >= 0 && spec.alpha_channel < nch ? spec.alpha_channel : -1;
    const bool grey = nch < 3;
    int nread = grey ? 1 : 3;
    if (alpha >= nread) nread = alpha + 1;
    if (alpha >= 0 && alpha < (grey ? 1 : 3)) {
        /* Alpha in a colour slot (e.g. a lone "A" channel): refuse rather than guess. */
        set_err(err, "decode %s: unsupported channel layout (alpha is channel %d of %d)", format,
                alpha, nch);
        return -1;
    }

    /* 8- and 16-bit integers are read as such and scaled here, so 8-bit values come back as
     * exactly (float)v / 255. Everything else (half, float, mixed EXR channels) as float. */
    TypeDesc rt = TypeDesc::FLOAT;
    float scale = 1.0f;
    if (spec.channelformats.empty() && spec.format == TypeDesc::UINT8) {
        rt = TypeDesc::UINT8;
        scale = 255.0f;
    } else if (spec.channelformats.empty() && spec.format == TypeDesc::UINT16) {
        rt = TypeDesc::UINT16;
        scale = 65535.0f;
    }
    std::vector<unsigned char> buf(n * size_t(nread) * rt.size());
    if (!in->read_image(0, 0, 0, nread, rt, buf.data())) {
        set_err(err, "decode %s: %s", format, first_line(in->geterror()).c_str());
        return -1;
    }
    in->close();

    float *p = static_cast<float *>(std::malloc(n * 4 * sizeof(float)));
    if (!p) {
        set_err(err, "decode %s: out of memory (%zu pixels)", format, n);
        return -1;
    }
    auto chan = [&](size_t i, int c) -> float {
        size_t k = i * size_t(nread) + size_t(c);
        if (rt == TypeDesc::UINT8) return float(buf[k]) / scale;
        if (rt == TypeDesc::UINT16) {
            uint16_t v;
            std::memcpy(&v, buf.data() + 2 * k, 2);
            return float(v) / scale;
        }
        float v;
        std::memcpy(&v, buf.data() + 4 * k, 4);
        return v;
    };
    for (size_t i = 0; i < n; i++) {
        float *o = p + 4 * i;
        if (grey) {
            o[0] = o[1] = o[2] = chan(i, 0);
        } else {
            o[0] = chan(i, 0);
            o[1] = chan(i, 1);
            o[2] = chan(i, 2);
        }
        o[3] = alpha >= 0 ? chan(i, alpha) : 1.0f;
    }
    *rgba = p;
    *width = w;
    *height = h;
    return 0;
}

int decode_impl(const unsigned char *data, size_t len, int fmt_hint, float **rgba, int *width,
                int *height, char *err) {
    if (!rgba || !width || !height) {
        set_err(err, "decode: NULL output pointer");
        return -1;
    }
    *rgba = nullptr;
    if (!data || len == 0) {
        set_err(err, "decode: no input bytes");
        return -1;
    }
    if (fmt_hint == ENC_RAW) return decode_raw(data, len, rgba, *width, *height, err);
    /* Any other hint (a format or -1) leaves the choice to the bytes, as the header says. */
    if (fmt_hint < -1 || fmt_hint > ENC_RAW) {
        set_err(err, "decode: unknown format hint %d", fmt_hint);
        return -1;
    }
    const char *format = sniff(data, len);
    if (!format) {
        set_err(err, "decode: not a PNG, JPEG or EXR image (first bytes %02x %02x %02x %02x)",
                data[0], len > 1 ? data[1] : 0, len > 2 ? data[2] : 0, len > 3 ? data[3] : 0);
        return -1;
    }
    size_t stop = 0;
    if (!std::strcmp(format, "png") && !png_chunks_complete(data, len, &stop)) {
        set_err(err, "decode png: truncated or malformed (chunks stop at byte %zu of %zu, no IEND)",
                stop, len);
        return -1;
    }
    if (!std::strcmp(format, "jpeg")) {
        /* libjpeg only warns on a truncated stream and pads it with grey, so OIIO reports
         * success: require the EOI marker at the end (trailing zero padding allowed). */
        size_t end = len;
        while (end > 2 && data[end - 1] == 0) end--;
        if (end < 4 || data[end - 2] != 0xff || data[end - 1] != 0xd9) {
            set_err(err, "decode jpeg: truncated (no end-of-image marker at the end)");
            return -1;
        }
    }
    return decode_oiio(data, len, format, rgba, width, height, err);
}

int write_file_impl(const char *path, const unsigned char *data, size_t len, char *err) {
    if (!path || !*path) {
        set_err(err, "write: no file name");
        return -1;
    }
    if (!data && len) {
        set_err(err, "write %s: NULL data", path);
        return -1;
    }
    FILE *f = std::fopen(path, "wb");
    if (!f) {
        int e = errno;
        set_err(err, "write %s: %s", path, std::generic_category().message(e).c_str());
        return -1;
    }
    errno = 0;
    size_t put = len ? std::fwrite(data, 1, len, f) : 0;
    int e = errno;
    /* stdio buffers: a full disk often shows only at fclose. */
    bool closed = std::fclose(f) == 0;
    if (put == len && !closed) e = errno;
    if (put != len || !closed) {
        /* What was written stays: removing the path could delete something that is not ours
         * (a device such as /dev/full, a FIFO, a symlink), and the caller has the error. */
        const std::string why = std::generic_category().message(e ? e : EIO);
        if (put != len)
            set_err(err, "write %s: %s (%zu of %zu bytes written)", path, why.c_str(), put, len);
        else
            set_err(err, "write %s: %s (on close; %zu bytes)", path, why.c_str(), len);
        return -1;
    }
    return 0;
}

/* The message for an exception that reached an entry point. */
void report_exception(char *err, const char *what) {
    try {
        throw;
    } catch (const std::bad_alloc &) {
        set_err(err, "%s: out of memory", what);
    } catch (const std::exception &e) {
        set_err(err, "%s: %s", what, e.what());
    } catch (...) {
        set_err(err, "%s: unknown C++ exception", what);
    }
}

} // namespace

extern "C" int enc_encode(enc_format fmt, const float *rgba, int width, int height, int quality,
                          unsigned char **out, size_t *out_len, char err[256]) {
    if (err) err[0] = '\0';
    try {
        return encode_impl(fmt, rgba, width, height, quality, out, out_len, err);
    } catch (...) {
        report_exception(err, "encode");
        return -1;
    }
}

extern "C" int enc_decode(const unsigned char *data, size_t len, int fmt_hint, float **rgba,
                          int *width, int *height, char err[256]) {
    if (err) err[0] = '\0';
    try {
        return decode_impl(data, len, fmt_hint, rgba, width, height, err);
    } catch (...) {
        report_exception(err, "decode");
        return -1;
    }
}

extern "C" int enc_write_file(const char *path, const unsigned char *data, size_t len,
                              char err[256]) {
    if (err) err[0] = '\0';
    try {
        return write_file_impl(path, data, len, err);
    } catch (...) {
        report_exception(err, "write");
        return -1;
    }
}
