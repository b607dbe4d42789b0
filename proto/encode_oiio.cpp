/* encode_oiio.cpp - the image module: OpenImageIO behind the table of proto/encode_codecs.h,
 * built as the shared object cohray-image.so that proto/encode.c opens with dlopen on first use
 * (and linked in directly by the fuzz build). The project's one C++ file in proto/ and its one
 * file that calls OpenImageIO: EXR encoding (with an optional Z channel) and its Z channel read
 * back, decoding of PNG/JPEG/EXR in memory, and the PNG/TIFF files of image stacks (the
 * stack_reader core/stack_load.c uses, and the multi-page TIFF writer). PNG and JPEG encoding
 * and raw are not here (encode_png.c, encode_jpeg.c, encode.c): they must not pay for loading
 * OpenImageIO. encode.c checks every argument before a call gets here. The stack part explains
 * itself where it starts ("image stacks" below).
 *
 * Why it looks the way it does (docs/DEPENDENCIES.md "OpenImageIO 2.4.7" has the facts):
 * - Output goes to an in-memory Filesystem::IOVecOutput named by "oiio:ioproxy"; input comes
 *   from a Filesystem::IOMemReader, and the proxy is put into the open() config as well,
 *   because ImageInput::open ignores a separate proxy argument when a config is given.
 * - "oiio:UnassociatedAlpha" = 1 on write and on read: our pixels are straight alpha, and
 *   without it OIIO divides (write) or multiplies (read) colours by alpha.
 * - EXR is zip at zlib level 1 with an empty capDate, so the same pixels always give the same
 *   bytes.
 * - Decoding divides 8-bit values by 255 ourselves rather than trusting OIIO's uint8 -> float
 *   conversion to be exactly v/255, and refuses truncated PNG and JPEG before OIIO sees them
 *   (see the functions below for the OIIO and libjpeg behaviours that make this necessary).
 * - No exception crosses the C boundary: each entry point catches everything and reports it.
 * - No global mutable state: every call owns its ImageInput/ImageOutput, proxy and buffers, and
 *   OIIO's error text is read from the object (or OIIO::geterror(), which is per-thread). The
 *   table is a constant: the module is thread-safe as a whole. */
#include "encode_codecs.h"

#include <algorithm>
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

#include <fcntl.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include "../core/stack_load.h"

using OIIO::ImageInput;
using OIIO::ImageOutput;
using OIIO::ImageSpec;
using OIIO::TypeDesc;

namespace {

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

/* n = w*h pixels and n*16 bytes (float RGBA), overflow-checked. Dimensions already validated. */
bool pixel_count(int w, int h, size_t *n) {
    size_t sw = size_t(w), sh = size_t(h);
    if (sh != 0 && sw > SIZE_MAX / sh) return false;
    size_t p = sw * sh;
    if (p > SIZE_MAX / (4 * sizeof(float))) return false;
    *n = p;
    return true;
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

/* RGBA, or RGBA and Z (depth non-NULL: a fifth channel, interleaved here as OIIO wants). */
int encode_exr_impl(const float *rgba, const float *depth, int width, int height,
                    unsigned char **out, size_t *out_len, char *err) {
    std::vector<unsigned char> bytes;
    ImageSpec spec(width, height, depth ? 5 : 4, TypeDesc::FLOAT);
    spec.attribute("compression", ENC_EXR_COMPRESSION);
    /* OIIO stamps EXR with the wall clock (capDate) unless told otherwise; an empty one keeps
     * the bytes a pure function of the pixels (caching, ETags, tests). */
    spec.attribute("DateTime", "");
    if (!depth) {
        if (oiio_write("memory.exr", spec, rgba, bytes, err)) return -1;
        return give_bytes(bytes, out, out_len, err);
    }
    spec.channelnames = {"R", "G", "B", "A", "Z"};
    spec.alpha_channel = 3;
    spec.z_channel = 4;
    size_t n;
    if (!pixel_count(width, height, &n) || n > SIZE_MAX / (5 * sizeof(float))) {
        set_err(err, "encode exr: %dx%d pixels overflow size_t", width, height);
        return -1;
    }
    std::vector<float> px(n * 5);
    for (size_t i = 0; i < n; i++) {
        std::memcpy(&px[5 * i], rgba + 4 * i, 4 * sizeof(float));
        px[5 * i + 4] = depth[i];
    }
    if (oiio_write("memory.exr", spec, px.data(), bytes, err)) return -1;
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

/* The channel named "Z" of an EXR in memory. */
int decode_depth_impl(const unsigned char *data, size_t len, float **depth, int *width, int *height,
                      char *err) {
    const char *format = sniff(data, len);
    if (!format || std::strcmp(format, "openexr") != 0) {
        set_err(err, "decode depth: not an EXR image (only EXR carries a Z channel)");
        return -1;
    }
    OIIO::Filesystem::IOMemReader mem(data, len);
    OIIO::Filesystem::IOProxy *proxy = &mem;
    ImageSpec config;
    config.attribute("oiio:ioproxy", TypeDesc::PTR, &proxy);
    auto in = ImageInput::create(format, false, &config, proxy);
    if (!in) {
        set_err(err, "decode depth: no OpenImageIO reader: %s",
                first_line(OIIO::geterror()).c_str());
        return -1;
    }
    in->threads(1);
    ImageSpec spec;
    if (!in->open("memory", spec, config)) {
        set_err(err, "decode depth: %s", first_line(in->geterror()).c_str());
        return -1;
    }
    const int w = spec.width, h = spec.height;
    size_t n;
    if (spec.deep || w < 1 || h < 1 || w > ENC_MAX_DIM || h > ENC_MAX_DIM || spec.depth != 1 ||
        !pixel_count(w, h, &n) || n > ENC_MAX_DECODE_PIXELS) {
        set_err(err, "decode depth: unsupported image %dx%dx%d", w, h, spec.depth);
        return -1;
    }
    int z = -1;
    for (int c = 0; c < spec.nchannels && c < int(spec.channelnames.size()); c++)
        if (spec.channelnames[size_t(c)] == "Z") z = c;
    if (z < 0) {
        set_err(err, "decode depth: the EXR has no Z channel");
        return -1;
    }
    float *p = static_cast<float *>(std::malloc(n * sizeof(float)));
    if (!p) {
        set_err(err, "decode depth: out of memory (%zu pixels)", n);
        return -1;
    }
    if (!in->read_image(0, 0, z, z + 1, TypeDesc::FLOAT, p)) {
        set_err(err, "decode depth: %s", first_line(in->geterror()).c_str());
        std::free(p);
        return -1;
    }
    in->close();
    *depth = p;
    *width = w;
    *height = h;
    return 0;
}

int decode_impl(const unsigned char *data, size_t len, float **rgba, int *width, int *height,
                char *err) {
    *rgba = nullptr;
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

/* ---- image stacks: the stack_reader of core/stack_load.h, and the slice writer ----
 *
 * Why the reader looks the way it does (OpenImageIO 2.4.7 with libtiff 4.5.0, measured):
 * - seek_subimage(k) on a TIFF walks the directory chain from the start every time, even when
 *   stepping to k+1: counting 3000 pages that way took 5.8 s, reading them another 6 s. So the
 *   chain is walked once here (tiff_walk: also the place to refuse loops and directories past
 *   the end of the file), and page k is opened through a proxy that serves the file with the
 *   header's first-directory offset replaced by page k's: OpenImageIO sees a file whose first
 *   page is k. 3000 pages: 0.33 s.
 * - PNG files are checked to end with complete chunks up to IEND before OpenImageIO sees them,
 *   for the reason png_chunks_complete() gives, reading only the chunk headers.
 * - The proxy reads with pread on a descriptor of our own, opened O_NONBLOCK (a FIFO named
 *   x.png cannot hang the open) and checked to be a regular file.
 * - "oiio:UnassociatedAlpha" = 1: otherwise the grey of a grey+alpha slice comes back multiplied
 *   by alpha. threads(1): a load runs on one of the server's threads; OpenImageIO's own pool
 *   (global "threads", default: all cores) would only oversubscribe. */

/* More pages than a volume can have slices is an error; counting stops one past it. */
constexpr int STACK_MAX_PAGES = VOL_MAX_DIM + 1;

/* Exactly n bytes at off, or fewer at the end of the file / on an error. */
size_t pread_full(int fd, void *buf, size_t n, int64_t off) {
    size_t got = 0;
    while (got < n) {
        ssize_t r = ::pread(fd, static_cast<unsigned char *>(buf) + got, n - got,
                            off_t(off + int64_t(got)));
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        got += size_t(r);
    }
    return got;
}

/* A read-only IOProxy over a descriptor, where the bytes [patch_at, patch_at + patch_len) read
 * as patch[] instead of the file's (a TIFF page's offset in the header). */
class PageProxy final : public OIIO::Filesystem::IOProxy {
  public:
    PageProxy(int fd, int64_t size) : IOProxy("", Read), fd_(fd), size_(size) {}
    void patch(int64_t at, const unsigned char *bytes, size_t len) {
        patch_at_ = at;
        patch_len_ = len;
        std::memcpy(patch_, bytes, len);
    }
    const char *proxytype() const override { return "cohray-page"; }
    size_t read(void *buf, size_t n) override {
        size_t r = pread(buf, n, m_pos);
        m_pos += int64_t(r);
        return r;
    }
    size_t pread(void *buf, size_t n, int64_t off) override {
        if (off < 0 || off >= size_) return 0;
        size_t got = pread_full(fd_, buf, n, off);
        for (size_t i = 0; i < patch_len_; i++) {
            int64_t at = patch_at_ + int64_t(i);
            if (at >= off && at < off + int64_t(got))
                static_cast<unsigned char *>(buf)[at - off] = patch_[i];
        }
        return got;
    }
    size_t write(const void *, size_t) override { return 0; }
    size_t pwrite(const void *, size_t, int64_t) override { return 0; }
    size_t size() const override { return size_t(size_); }

  private:
    int fd_;
    int64_t size_;
    int64_t patch_at_ = 0;
    size_t patch_len_ = 0;
    unsigned char patch_[8] = {};
};

/* One open slice file: a stack_reader handle. */
struct StackFile {
    std::string path;
    int fd = -1;
    int64_t size = 0;
    bool tiff = false;
    bool tiff_be = false;             /* TIFF byte order "MM" */
    int64_t first_ifd_at = 0;         /* where the header holds the first directory's offset */
    size_t first_ifd_len = 0;         /* 4 (classic TIFF) or 8 (BigTIFF) */
    std::vector<uint64_t> ifds;       /* TIFF: each page's directory offset */
    std::unique_ptr<PageProxy> proxy; /* the selected page's; outlives `in` */
    std::unique_ptr<ImageInput> in;   /* the selected page, or null */
    int nchannels = 0;
    TypeDesc format;
    bool tiled = false;
    int ybegin = 0, yend = 0, z = 0; /* the selected page's scanlines */
    ~StackFile() {
        in.reset();
        proxy.reset();
        if (fd >= 0) ::close(fd);
    }
};

void set_why(char *why, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void set_why(char *why, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, 160, fmt, ap);
    va_end(ap);
}

uint64_t get_uint(const unsigned char *p, size_t n, bool be) {
    uint64_t v = 0;
    for (size_t i = 0; i < n; i++) v |= uint64_t(p[be ? n - 1 - i : i]) << (8 * i);
    return v;
}

void put_uint(unsigned char *p, size_t n, bool be, uint64_t v) {
    for (size_t i = 0; i < n; i++) p[be ? n - 1 - i : i] = (unsigned char)(v >> (8 * i));
}

/* The TIFF header and the chain of directories (pages), classic or BigTIFF, into f. Reads the
 * header, and per page its entry count and next-offset, nothing more. */
int tiff_walk(StackFile &f, const unsigned char *head, size_t head_len, char *why) {
    const bool be = head[0] == 'M';
    const unsigned version = unsigned(get_uint(head + 2, 2, be));
    size_t off_len, count_len, entry_len;
    uint64_t off;
    if (version == 42) {
        off_len = 4, count_len = 2, entry_len = 12;
        f.first_ifd_at = 4;
        off = get_uint(head + 4, 4, be);
    } else if (version == 43) {
        if (head_len < 16 || get_uint(head + 4, 2, be) != 8 || get_uint(head + 6, 2, be) != 0) {
            set_why(why, "broken BigTIFF header");
            return -1;
        }
        off_len = 8, count_len = 8, entry_len = 20;
        f.first_ifd_at = 8;
        off = get_uint(head + 8, 8, be);
    } else {
        set_why(why, "not a TIFF file (version %u, expected 42 or 43)", version);
        return -1;
    }
    f.tiff_be = be;
    f.first_ifd_len = off_len;
    const uint64_t size = uint64_t(f.size);
    std::vector<uint64_t> sorted; /* visited offsets, to find a loop */
    while (off != 0 && int(f.ifds.size()) < STACK_MAX_PAGES) {
        const size_t page = f.ifds.size();
        if (std::binary_search(sorted.begin(), sorted.end(), off)) {
            const size_t again =
                size_t(std::find(f.ifds.begin(), f.ifds.end(), off) - f.ifds.begin());
            set_why(why, "the directory after page %zu is page %zu's again: the chain loops",
                    page - 1, again);
            return -1;
        }
        unsigned char b[8];
        if (off > size || size - off < count_len ||
            pread_full(f.fd, b, count_len, int64_t(off)) != count_len) {
            set_why(why,
                    "truncated: page %zu's directory at byte %llu is past the end (%llu bytes)",
                    page, (unsigned long long)off, (unsigned long long)size);
            return -1;
        }
        const uint64_t n = get_uint(b, count_len, be);
        const uint64_t room = size - off - count_len;
        if (n > room / entry_len || room - n * entry_len < off_len ||
            pread_full(f.fd, b, off_len, int64_t(off + count_len + n * entry_len)) != off_len) {
            set_why(why,
                    "truncated: page %zu's directory at byte %llu (%llu entries) runs past "
                    "the end (%llu bytes)",
                    page, (unsigned long long)off, (unsigned long long)n, (unsigned long long)size);
            return -1;
        }
        f.ifds.push_back(off);
        sorted.insert(std::upper_bound(sorted.begin(), sorted.end(), off), off);
        off = get_uint(b, off_len, be);
    }
    if (f.ifds.empty()) {
        set_why(why, "a TIFF file without pages (the first directory offset is 0)");
        return -1;
    }
    return 0;
}

/* The PNG chunk check of png_chunks_complete(), on the file: chunk headers only. */
bool png_file_complete(int fd, int64_t size, int64_t *stop) {
    int64_t pos = 8;
    unsigned char h[8];
    while (size - pos >= 12 && pread_full(fd, h, 8, pos) == 8) {
        const uint64_t n = get_uint(h, 4, true);
        if (n > 0x7fffffffu || uint64_t(size - pos - 12) < n) break;
        if (!std::memcmp(h + 4, "IEND", 4)) return true;
        pos += 12 + int64_t(n);
    }
    *stop = pos;
    return false;
}

StackFile *stack_open_impl(const char *path, char *why) {
    auto f = std::make_unique<StackFile>();
    f->path = path;
    f->fd = ::open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (f->fd < 0) {
        set_why(why, "cannot open: %s", std::strerror(errno));
        return nullptr;
    }
    struct stat st;
    if (fstat(f->fd, &st) != 0) {
        set_why(why, "cannot stat: %s", std::strerror(errno));
        return nullptr;
    }
    if (!S_ISREG(st.st_mode)) {
        set_why(why, "not a regular file");
        return nullptr;
    }
    f->size = int64_t(st.st_size);
    unsigned char head[16] = {};
    const size_t got = pread_full(f->fd, head, sizeof head, 0);
    static const unsigned char png[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    if (got >= 8 && !std::memcmp(head, png, 8)) {
        int64_t stop = 0;
        if (!png_file_complete(f->fd, f->size, &stop)) {
            set_why(why, "truncated or malformed PNG (chunks stop at byte %lld of %lld, no IEND)",
                    (long long)stop, (long long)f->size);
            return nullptr;
        }
        return f.release();
    }
    if (got >= 8 && (!std::memcmp(head, "II", 2) || !std::memcmp(head, "MM", 2))) {
        f->tiff = true;
        if (tiff_walk(*f, head, got, why) != 0) return nullptr;
        return f.release();
    }
    if (got == 0)
        set_why(why, "empty file");
    else if (got < 8)
        set_why(why, "%zu bytes: too short for a PNG or TIFF file", got);
    else
        set_why(why, "not a PNG or TIFF file (first bytes %02x %02x %02x %02x)", head[0], head[1],
                head[2], head[3]);
    return nullptr;
}

int stack_page_impl(StackFile &f, int page, stack_image_info *info, char *why) {
    const int pages = f.tiff ? int(f.ifds.size()) : 1;
    if (page < 0 || page >= pages) {
        set_why(why, "no page %d (the file has %d)", page, pages);
        return -1;
    }
    f.in.reset();
    f.proxy = std::make_unique<PageProxy>(f.fd, f.size);
    if (f.tiff) {
        unsigned char b[8];
        put_uint(b, f.first_ifd_len, f.tiff_be, f.ifds[size_t(page)]);
        f.proxy->patch(f.first_ifd_at, b, f.first_ifd_len);
    }
    OIIO::Filesystem::IOProxy *proxy = f.proxy.get();
    ImageSpec config;
    config.attribute("oiio:ioproxy", TypeDesc::PTR, &proxy);
    config.attribute("oiio:UnassociatedAlpha", 1);
    const char *format = f.tiff ? "tiff" : "png";
    f.in = ImageInput::create(format, false, &config, proxy);
    if (!f.in) {
        set_why(why, "no OpenImageIO %s reader: %s", format, first_line(OIIO::geterror()).c_str());
        return -1;
    }
    f.in->threads(1);
    ImageSpec spec;
    if (!f.in->open(f.path, spec, config)) {
        set_why(why, "%s", first_line(f.in->geterror()).c_str());
        f.in.reset();
        return -1;
    }
    const char *bad = spec.deep ? "deep samples" : spec.depth != 1 ? "a 3-D image" : nullptr;
    TypeDesc fmt = spec.format;
    for (const TypeDesc &c : spec.channelformats)
        if (c != spec.channelformats[0]) bad = "channels of different sample types";
    if (!spec.channelformats.empty()) fmt = spec.channelformats[0];
    if (bad) {
        set_why(why, "%s: not supported", bad);
        f.in.reset();
        return -1;
    }
    info->width = spec.width;
    info->height = spec.height;
    info->pages = pages;
    info->channels = spec.nchannels;
    info->bytes = int(fmt.size());
    info->bits = spec.get_int_attribute("oiio:BitsPerSample", info->bytes * 8);
    info->is_float = fmt.is_floating_point();
    info->is_signed = !info->is_float && fmt.is_signed();
    f.nchannels = spec.nchannels;
    f.format = fmt;
    f.tiled = spec.tile_width > 0;
    f.ybegin = spec.y;
    f.yend = spec.y + spec.height;
    f.z = spec.z;
    return 0;
}

int stack_read_impl(StackFile &f, void *dst, char *why) {
    if (!f.in) {
        set_why(why, "no page selected");
        return -1;
    }
    if (!dst) {
        set_why(why, "NULL destination");
        return -1;
    }
    /* OpenImageIO 2.4.7 reports a TIFF strip cut short ("Read error at scanline ...; got 1200
     * bytes, expected 2400") through geterror() but read_image() returns true, with the rest
     * of the page zero: an error message after the read is a failed read. Messages left from
     * open() are dropped first. subimage 0: the proxy made the selected page the file's first.
     * Scanline images are read native (the type the page has, all channels, contiguous: what
     * stack_read promises): read_image() would first allocate a 64 MiB chunk buffer per call,
     * free without sanitizers but ~20 ms per page under AddressSanitizer. */
    (void)f.in->geterror();
    const bool ok = f.tiled ? f.in->read_image(0, 0, 0, f.nchannels, f.format, dst)
                            : f.in->read_native_scanlines(0, 0, f.ybegin, f.yend, f.z, dst);
    const std::string e = f.in->geterror();
    if (!ok || !e.empty()) {
        set_why(why, "cannot read the pixels: %s", first_line(e).c_str());
        return -1;
    }
    return 0;
}

/* The message for an exception that reached a stack_reader function (why is 160 bytes). */
void report_exception_why(char *why) {
    try {
        throw;
    } catch (const std::bad_alloc &) {
        set_why(why, "out of memory");
    } catch (const std::exception &e) {
        set_why(why, "%s", e.what());
    } catch (...) {
        set_why(why, "unknown C++ exception");
    }
}

int write_tiff_impl(const char *path, int width, int height, int pages, vol_type type, int channels,
                    const void *data, char *err) {
    TypeDesc td;
    switch (type) {
    case VOL_U8:
        td = TypeDesc::UINT8;
        break;
    case VOL_U16:
        td = TypeDesc::UINT16;
        break;
    case VOL_I16:
        td = TypeDesc::INT16;
        break;
    case VOL_F32:
        td = TypeDesc::FLOAT;
        break;
    default:
        set_err(err, "write %s: unknown sample type %d", path, int(type));
        return -1;
    }
    const size_t page_bytes = size_t(width) * size_t(height) * size_t(channels) * td.size();

    ImageSpec spec(width, height, channels, td);
    if (channels == 2 || channels == 4) {
        spec.alpha_channel = channels - 1;
        if (channels == 2) spec.channelnames = {"Y", "A"};
    } else {
        spec.alpha_channel = -1;
        if (channels == 1) spec.channelnames = {"Y"};
    }
    spec.attribute("oiio:UnassociatedAlpha", 1);
    spec.attribute("compression", "zip");
    auto out = ImageOutput::create("tiff");
    if (!out) {
        set_err(err, "write %s: no OpenImageIO writer: %s", path,
                first_line(OIIO::geterror()).c_str());
        return -1;
    }
    out->threads(1);
    if (pages > 1 && !out->supports("multiimage")) {
        set_err(err, "write %s: the TIFF writer cannot write several pages", path);
        return -1;
    }
    std::vector<ImageSpec> specs(size_t(pages), spec);
    if (!out->open(path, pages, specs.data())) {
        set_err(err, "write %s: %s", path, first_line(out->geterror()).c_str());
        return -1;
    }
    const unsigned char *p = static_cast<const unsigned char *>(data);
    for (int k = 0; k < pages; k++) {
        if (k > 0 && !out->open(path, spec, ImageOutput::AppendSubimage)) {
            set_err(err, "write %s: page %d: %s", path, k, first_line(out->geterror()).c_str());
            out->close();
            return -1;
        }
        if (!out->write_image(td, p + size_t(k) * page_bytes)) {
            set_err(err, "write %s: page %d: %s", path, k, first_line(out->geterror()).c_str());
            out->close();
            return -1;
        }
    }
    if (!out->close()) {
        set_err(err, "write %s: %s", path, first_line(out->geterror()).c_str());
        return -1;
    }
    return 0;
}

} // namespace

/* The module's entry points: C linkage for the table, and no exception crosses into C. */
extern "C" {
static int module_encode_exr(const float *rgba, const float *depth, int width, int height,
                             unsigned char **out, size_t *out_len, char err[256]) {
    err[0] = '\0';
    try {
        return encode_exr_impl(rgba, depth, width, height, out, out_len, err);
    } catch (...) {
        report_exception(err, "encode exr");
        return -1;
    }
}

static int module_decode(const unsigned char *data, size_t len, float **rgba, int *width,
                         int *height, char err[256]) {
    err[0] = '\0';
    try {
        return decode_impl(data, len, rgba, width, height, err);
    } catch (...) {
        report_exception(err, "decode");
        return -1;
    }
}

static int module_decode_depth(const unsigned char *data, size_t len, float **depth, int *width,
                               int *height, char err[256]) {
    err[0] = '\0';
    try {
        return decode_depth_impl(data, len, depth, width, height, err);
    } catch (...) {
        report_exception(err, "decode depth");
        return -1;
    }
}

static int module_write_tiff(const char *path, int width, int height, int pages, vol_type type,
                             int channels, const void *data, char err[256]) {
    err[0] = '\0';
    try {
        return write_tiff_impl(path, width, height, pages, type, channels, data, err);
    } catch (...) {
        report_exception(err, "write tiff");
        return -1;
    }
}
}

/* The stack_reader's functions: C linkage for the table, and no exception crosses into C. */
extern "C" {
static void *stack_reader_open(const char *path, char why[160]) {
    why[0] = '\0';
    try {
        if (!path || !*path) {
            set_why(why, "no file name");
            return nullptr;
        }
        return stack_open_impl(path, why);
    } catch (...) {
        report_exception_why(why);
        return nullptr;
    }
}

static int stack_reader_page(void *file, int page, stack_image_info *info, char why[160]) {
    why[0] = '\0';
    try {
        if (!file || !info) {
            set_why(why, "NULL file or info");
            return -1;
        }
        return stack_page_impl(*static_cast<StackFile *>(file), page, info, why);
    } catch (...) {
        report_exception_why(why);
        return -1;
    }
}

static int stack_reader_read(void *file, void *dst, char why[160]) {
    why[0] = '\0';
    try {
        if (!file) {
            set_why(why, "NULL file");
            return -1;
        }
        return stack_read_impl(*static_cast<StackFile *>(file), dst, why);
    } catch (...) {
        report_exception_why(why);
        return -1;
    }
}

static void stack_reader_close(void *file) {
    delete static_cast<StackFile *>(file);
}
}

static const stack_reader oiio_reader = {stack_reader_open, stack_reader_page, stack_reader_read,
                                         stack_reader_close};

static const enc_module oiio_module = {ENC_MODULE_ABI,      module_encode_exr, module_decode,
                                       module_decode_depth, &oiio_reader,      module_write_tiff};

/* The one symbol the module exports (the build hides every other: -fvisibility=hidden). */
extern "C" __attribute__((visibility("default"))) const enc_module *cohray_image_module(void) {
    return &oiio_module;
}
