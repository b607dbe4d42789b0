/* sample_io.c - sample data helpers shared by the file loaders (see sample_io.h). */
#include "sample_io.h"

#include <errno.h>
#include <limits.h>
#include <stdlib.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <string.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

static const size_t sizes[] = {1, 1, 2, 2, 4, 4, 8, 8, 4, 8};
static const vol_type types[] = {VOL_U8,  VOL_I16, VOL_U16, VOL_I16, VOL_F32,
                                 VOL_F32, VOL_F32, VOL_F32, VOL_F32, VOL_F32};

size_t sio_size(sio_type t) {
    return (unsigned)t <= SIO_F64 ? sizes[t] : 0;
}
vol_type sio_volume_type(sio_type t) {
    return (unsigned)t <= SIO_F64 ? types[t] : VOL_F32;
}

static const char *const names[] = {"u8",  "i8",  "u16", "i16", "u32",
                                    "i32", "u64", "i64", "f32", "f64"};
const char *sio_type_name(sio_type t) {
    return (unsigned)t <= SIO_F64 ? names[t] : "?";
}
int sio_type_parse(const char *s, sio_type *out) {
    for (int t = 0; t <= SIO_F64; t++)
        if (s && !strcmp(s, names[t])) {
            *out = (sio_type)t;
            return 0;
        }
    return -1;
}

void sio_fail(char err[256], const char *path, const char *fmt, ...) {
    size_t len = strlen(path);
    int w = len > 120 ? snprintf(err, 256, "...%s: ", path + len - 117)
                      : snprintf(err, 256, "%s: ", path);
    if (w < 0 || w >= 256) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err + w, 256 - (size_t)w, fmt, ap);
    va_end(ap);
}

int sio_check_count(const int n[3], const char *path, char err[256]) {
    size_t xy = (size_t)n[0] * (size_t)n[1]; /* each <= 2^14: no overflow */
    if ((size_t)n[2] <= VOL_MAX_SAMPLES / xy) return 0;
    sio_fail(err, path, "%dx%dx%d samples, more than the %zu a volume may hold", n[0], n[1], n[2],
             (size_t)VOL_MAX_SAMPLES);
    return -1;
}

int sio_under(const char *root, const char *path) {
    size_t n = strlen(root);
    if (n == 1 && root[0] == '/') return path[0] == '/' && path[1] != '\0';
    return strncmp(path, root, n) == 0 && path[n] == '/';
}

int sio_inside(const char *header, const char *name, int dir_only, char err[256]) {
    char dir[PATH_MAX], full[PATH_MAX];
    const char *slash = strrchr(header, '/');
    if (slash)
        snprintf(dir, sizeof dir, "%.*s", slash > header ? (int)(slash - header) : 1, header);
    else
        snprintf(dir, sizeof dir, ".");
    int n = name[0] == '/' ? snprintf(full, sizeof full, "%s", name)
                           : snprintf(full, sizeof full, "%s/%s", dir, name);
    if (n < 0 || (size_t)n >= sizeof full) {
        sio_fail(err, header, "data file name too long");
        return -1;
    }
    if (dir_only) *strrchr(full, '/') = '\0'; /* full has a '/': dir/name or an absolute name */
    char *root = realpath(dir, NULL), *real = realpath(full[0] ? full : "/", NULL);
    int rc = 0;
    if (root && !real && errno == ENOENT) {
        /* Missing: nothing can be read through it; the loader's open says so in its words. */
    } else if (!root || !real) {
        sio_fail(err, header, "data file %.100s: %s", name, strerror(errno));
        rc = -1;
    } else {
        if (!(sio_under(root, real) || (dir_only && strcmp(real, root) == 0))) {
            sio_fail(err, header,
                     "data file %.100s lies outside the header's directory (a header may only "
                     "use files beside or below it)",
                     name);
            rc = -1;
        }
    }
    free(root);
    free(real);
    return rc;
}

int sio_host_big_endian(void) {
    const uint16_t one = 1;
    uint8_t first;
    memcpy(&first, &one, 1);
    return first == 0;
}

void sio_swap(uint8_t *p, size_t count, size_t size) {
    for (size_t i = 0; i < count; i++, p += size)
        for (size_t a = 0, b = size - 1; a < b; a++, b--) {
            uint8_t t = p[a];
            p[a] = p[b], p[b] = t;
        }
}

int sio_read_exact(FILE *f, uint8_t *dst, size_t want, vol_progress *prog, char why[160]) {
    enum { PIECE = 1 << 24 }; /* 16 MiB: progress granularity, and few system calls */
    if (!f) {
        snprintf(why, 160, "no data file open");
        return -1;
    }
    size_t got = 0;
    int fd = fileno(f);
    off_t at = ftello(f);
    struct stat st;
    if (fd >= 0 && at >= 0 && fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) {
        /* A regular file: read(2) at the position stdio is at, straight into dst in large
         * pieces (stdio would copy through its buffer when dst or the offset is not aligned),
         * with the kernel told to read ahead; stdio is then moved past what was read. */
        posix_fadvise(fd, at, (off_t)want, POSIX_FADV_SEQUENTIAL);
        int err = 0;
        while (got < want) {
            size_t ask = want - got < PIECE ? want - got : PIECE;
            ssize_t r = pread(fd, dst + got, ask, at + (off_t)got);
            if (r < 0 && errno == EINTR) continue;
            if (r < 0) err = errno;
            if (r <= 0) break;
            got += (size_t)r;
            vol_progress_add(prog, (uint64_t)r);
        }
        fseeko(f, at + (off_t)got, SEEK_SET);
        if (got == want) return 0;
        if (err)
            snprintf(why, 160, "read error: %s", strerror(err));
        else
            snprintf(why, 160, "truncated: it ends after %zu of %zu bytes", got, want);
        return -1;
    }
    while (got < want) {
        size_t ask = want - got < PIECE ? want - got : PIECE;
        size_t r = fread(dst + got, 1, ask, f);
        got += r;
        vol_progress_add(prog, r);
        if (r < ask) break;
    }
    if (got == want) return 0;
    if (ferror(f))
        snprintf(why, 160, "read error: %s", strerror(errno));
    else
        snprintf(why, 160, "truncated: it ends after %zu of %zu bytes", got, want);
    return -1;
}

#define WIDEN(src_t, dst_t)                                                                        \
    do {                                                                                           \
        const src_t *s_ = src;                                                                     \
        dst_t *d_ = v->data;                                                                       \
        for (size_t i_ = 0; i_ < count; i_++) d_[i_] = (dst_t)s_[i_];                              \
    } while (0)

int sio_convert(const void *src, sio_type t, vol *v, const char *path, char err[256]) {
    size_t count = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
    switch (t) {
    case SIO_U8:
    case SIO_U16:
    case SIO_I16:
    case SIO_F32:
        if (src != v->data) memcpy(v->data, src, v->bytes);
        return 0;
    case SIO_I8:
        WIDEN(int8_t, int16_t);
        return 0;
    case SIO_U32:
        WIDEN(uint32_t, float);
        return 0;
    case SIO_I32:
        WIDEN(int32_t, float);
        return 0;
    case SIO_U64:
        WIDEN(uint64_t, float);
        return 0;
    case SIO_I64:
        WIDEN(int64_t, float);
        return 0;
    case SIO_F64: {
        /* NaN and inf pass through to vol_finish(), which rejects them. */
        const double *s = src;
        float *d = v->data;
        for (size_t i = 0; i < count; i++) {
            if (isfinite(s[i]) && fabs(s[i]) > FLT_MAX) {
                size_t nx = (size_t)v->nx, ny = (size_t)v->ny;
                sio_fail(err, path, "sample (%zu, %zu, %zu) = %g is outside the f32 range", i % nx,
                         i / nx % ny, i / (nx * ny), s[i]);
                return -1;
            }
            d[i] = (float)s[i];
        }
        return 0;
    }
    }
    sio_fail(err, path, "internal: unknown sample type %d", (int)t);
    return -1;
}
