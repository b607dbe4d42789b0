/* mhd_load.c - MetaImage (.mhd/.mha) files into volumes (format and decisions: mhd_load.h).
 *
 * Three steps. (1) The header: at most HEADER_MAX bytes are read and split into "Key = Value"
 * lines up to ElementDataFile; every value is checked, and sizes and type give the exact byte
 * count of the samples before anything is allocated, so a header cannot make us allocate what
 * it likes. (2) The data file is opened (the header's own file for LOCAL), checked to be a
 * regular file, and positioned by HeaderSize. (3) The samples are read - raw with fread, or
 * inflated with zlib into a buffer of exactly that size - swapped to host order, converted to
 * the volume's type and finished with vol_finish().
 *
 * MetaIO is C++ and reports through std::cerr, and its reader trusts the header's sizes, so
 * this is a reader of our own, in the style of nrrd_load.c. */
#include "mhd_load.h"
#include "sample_io.h"

#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include <zlib.h>

/* Longest header we read. Real headers are a few hundred bytes; the cap bounds the read of a
 * file that is not a MetaImage header at all. */
#define HEADER_MAX ((size_t)64 << 10)

/* ---- header text ---- */

/* The keys we act on (a duplicate of one is an error; MetaIO's synonyms count as one key:
 * TransformMatrix = Rotation = Orientation, Offset = Position = Origin). Every other key -
 * CenterOfRotation (which ITK ignores too), Comment, Name, ElementMin, ... - is skipped
 * unchecked, as MetaIO skips unknown keys. */
enum {
    K_OBJECTTYPE,
    K_NDIMS,
    K_DIMSIZE,
    K_SPACING,
    K_ELEMSIZE,
    K_ELEMTYPE,
    K_BINARY,
    K_MSB,
    K_ELEM_MSB,
    K_COMPRESSED,
    K_CSIZE,
    K_HEADERSIZE,
    K_CHANNELS,
    K_MATRIX,
    K_OFFSET,
    K_ANATOMY,
    K_DATAFILE,
    K_NKEYS
};
static const char *const key_names[K_NKEYS] = {"ObjectType",
                                               "NDims",
                                               "DimSize",
                                               "ElementSpacing",
                                               "ElementSize",
                                               "ElementType",
                                               "BinaryData",
                                               "BinaryDataByteOrderMSB",
                                               "ElementByteOrderMSB",
                                               "CompressedData",
                                               "CompressedDataSize",
                                               "HeaderSize",
                                               "ElementNumberOfChannels",
                                               "TransformMatrix",
                                               "Offset",
                                               "AnatomicalOrientation",
                                               "ElementDataFile"};
/* MetaIO's other spellings of a key (k, name). */
static const struct {
    int k;
    const char *name;
} key_synonyms[] = {{K_MATRIX, "Rotation"},
                    {K_MATRIX, "Orientation"},
                    {K_OFFSET, "Position"},
                    {K_OFFSET, "Origin"}};

/* What a volume takes from a header. */
typedef struct {
    const char *val[K_NKEYS]; /* values, NUL-terminated inside the header buffer; NULL: absent */
    int n[3];
    double s[3];
    int mtype; /* index into elem_types */
    int big, compressed, local;
    long long header_size; /* -1, or bytes to skip; 0 when absent */
    long long csize;       /* compressed bytes, or -1 when not given */
    long long data_at;     /* LOCAL: offset of the first byte after the header */
    /* The placement (TransformMatrix, Offset; ITK's world, LPS): placed 0 when neither given. */
    int placed, known;
    double m[3][3], o[3];
    char note[VOL_WARN_LEN]; /* a warning for the volume ("": none) */
} mhd_header;

typedef struct {
    const char *name;
    sio_type sio; /* the file's sample type (sample_io.h says what it loads as) */
} elem_type;
enum { M_UCHAR, M_CHAR, M_USHORT, M_SHORT, M_UINT, M_INT, M_FLOAT, M_DOUBLE };
static const elem_type elem_types[] = {
    {"MET_UCHAR", SIO_U8}, {"MET_CHAR", SIO_I8}, {"MET_USHORT", SIO_U16}, {"MET_SHORT", SIO_I16},
    {"MET_UINT", SIO_U32}, {"MET_INT", SIO_I32}, {"MET_FLOAT", SIO_F32},  {"MET_DOUBLE", SIO_F64}};

static int is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

/* MetaIO writes True/False; its reader takes the first letter, so T, F, 1 and 0 are also
 * accepted. Anything else is an error rather than a guess. */
static int parse_bool(const char *s, int *out) {
    if (strcasecmp(s, "true") == 0 || strcasecmp(s, "t") == 0 || strcmp(s, "1") == 0)
        *out = 1;
    else if (strcasecmp(s, "false") == 0 || strcasecmp(s, "f") == 0 || strcmp(s, "0") == 0)
        *out = 0;
    else
        return -1;
    return 0;
}

/* One whole integer in [lo, hi]. */
static int parse_ll(const char *s, long long lo, long long hi, long long *out) {
    char *end;
    errno = 0;
    long long v = strtoll(s, &end, 10);
    if (end == s || errno == ERANGE || v < lo || v > hi) return -1;
    while (is_space(*end)) end++;
    if (*end) return -1;
    *out = v;
    return 0;
}

/* Exactly `count` whitespace-separated numbers; integers in [lo, hi] when `ints`. */
static int parse_list(const char *s, int count, int ints, long long lo, long long hi, double *out) {
    const char *p = s;
    for (int i = 0; i < count; i++) {
        while (is_space(*p)) p++;
        if (!*p) return -1;
        char *end;
        errno = 0;
        if (ints) {
            long long v = strtoll(p, &end, 10);
            if (end == p || errno == ERANGE || v < lo || v > hi) return -1;
            out[i] = (double)v;
        } else {
            out[i] = strtod(p, &end);
            if (end == p) return -1;
        }
        if (*end && !is_space(*end)) return -1; /* "3x" or "1,2" */
        p = end;
    }
    while (is_space(*p)) p++;
    return *p ? -1 : 0;
}

/* Splits buf (len bytes, NUL-terminated at len) into lines up to ElementDataFile, filling
 * h->val. `complete`: buf holds the whole file (so a missing ElementDataFile is not just the
 * cap cutting it off). */
static int split_header(const char *path, char *buf, size_t len, int complete, mhd_header *h,
                        char err[256]) {
    size_t pos = 0;
    int line_no = 0;
    while (pos < len) {
        char *line = buf + pos;
        char *nl = memchr(line, '\n', len - pos);
        if (!nl) {
            if (!complete) {
                sio_fail(err, path, "header is longer than %zu bytes (or has no ElementDataFile)",
                         HEADER_MAX);
                return -1;
            }
            nl = buf + len; /* last line without a newline */
        }
        size_t next = (size_t)(nl - buf) + (nl < buf + len ? 1 : 0);
        line_no++;
        for (const char *q = line; q < nl; q++) /* text only (UTF-8 allowed in values) */
            if (((unsigned char)*q < 0x20 && !is_space(*q)) || *q == 0x7f) {
                sio_fail(err, path, "line %d holds binary bytes: not a MetaImage header", line_no);
                return -1;
            }
        *nl = '\0';
        char *p = line;
        while (is_space(*p)) p++;
        if (*p) {
            char *eq = strchr(p, '=');
            if (!eq) {
                char shown[41]; /* ASCII only: the line may be any bytes */
                size_t i = 0;
                for (; i < 40 && p[i]; i++) shown[i] = (unsigned char)p[i] < 0x80 ? p[i] : '?';
                shown[i] = '\0';
                sio_fail(err, path, "line %d (\"%s\") is not \"Key = Value\"%s", line_no, shown,
                         line_no == 1 ? ": not a MetaImage header" : "");
                return -1;
            }
            char *kend = eq;
            while (kend > p && is_space(kend[-1])) kend--;
            *kend = '\0';
            char *v = eq + 1;
            while (is_space(*v)) v++;
            char *vend = v + strlen(v);
            while (vend > v && is_space(vend[-1])) vend--;
            *vend = '\0';
            if (!*p) {
                sio_fail(err, path, "line %d has no key before '='", line_no);
                return -1;
            }
            int k = -1;
            for (int i = 0; i < K_NKEYS; i++)
                if (strcasecmp(p, key_names[i]) == 0) k = i;
            for (size_t i = 0; k < 0 && i < sizeof key_synonyms / sizeof *key_synonyms; i++)
                if (strcasecmp(p, key_synonyms[i].name) == 0) k = key_synonyms[i].k;
            if (k >= 0) {
                if (h->val[k] && (k == K_MATRIX || k == K_OFFSET || k == K_ANATOMY) &&
                    strcmp(h->val[k], v) == 0) {
                    /* the same placement twice (also under another of MetaIO's names) */
                } else if (h->val[k]) {
                    sio_fail(err, path, "%s is given twice%s", key_names[k],
                             strcasecmp(p, key_names[k]) ? " (under another of its names)" : "");
                    return -1;
                }
                h->val[k] = v;
                if (k == K_DATAFILE) { /* MetaIO stops here too: data (or nothing) follows */
                    h->data_at = (long long)next;
                    return 0;
                }
            }
            /* any other key is skipped (see key_names) */
        }
        pos = next;
    }
    if (!complete) {
        sio_fail(err, path, "header is longer than %zu bytes (or has no ElementDataFile)",
                 HEADER_MAX);
        return -1;
    }
    if (line_no == 0) {
        sio_fail(err, path, "empty file: not a MetaImage header");
        return -1;
    }
    sio_fail(err, path, "no ElementDataFile (it must end the header)");
    return -1;
}

/* MetaIO's letter for the patient direction an axis points toward: its anatomical orientation
 * names where the axis comes from ("RAI" is ITK's identity in LPS: x from right to left). */
static char metaio_letter(const double d[3]) {
    int k = 0;
    for (int r = 1; r < 3; r++)
        if (fabs(d[r]) > fabs(d[k])) k = r;
    static const char from_pos[3] = {'R', 'A', 'I'}, from_neg[3] = {'L', 'P', 'S'};
    return d[k] >= 0 ? from_pos[k] : from_neg[k];
}

/* The placement: TransformMatrix (ndims x ndims, each axis' direction after the other, as ITK
 * reads it; of a 4-D header the spatial 3 x 3 block), default identity; Offset (ndims numbers,
 * the world position of the first sample), default 0; each column scaled by its spacing. The
 * world is ITK's, LPS: patient axes are known when the header gives TransformMatrix or
 * AnatomicalOrientation. AnatomicalOrientation does not place anything (ITK reads it only
 * into its dictionary); when it disagrees with the matrix the volume says so in a warning. */
static int check_place(const char *path, mhd_header *h, int ndims, char err[256]) {
    const char *const *val = h->val;
    double d[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, o[4] = {0, 0, 0, 0};
    h->placed = h->known = 0;
    h->note[0] = '\0';
    if (val[K_MATRIX]) {
        double t[16];
        if (parse_list(val[K_MATRIX], ndims * ndims, 0, 0, 0, t) != 0) {
            sio_fail(err, path, "TransformMatrix = %.60s: need %d numbers", val[K_MATRIX],
                     ndims * ndims);
            return -1;
        }
        for (int a = 0; a < 3; a++)
            for (int r = 0; r < 3; r++) d[r][a] = t[a * ndims + r];
    }
    if (val[K_OFFSET] && parse_list(val[K_OFFSET], ndims, 0, 0, 0, o) != 0) {
        sio_fail(err, path, "Offset = %.60s: need %d numbers", val[K_OFFSET], ndims);
        return -1;
    }
    if (!val[K_MATRIX] && !val[K_OFFSET] && !val[K_ANATOMY]) return 0;
    for (int r = 0; r < 3; r++) {
        for (int a = 0; a < 3; a++) h->m[r][a] = d[r][a] * h->s[a];
        h->o[r] = o[r];
    }
    h->known = val[K_MATRIX] || val[K_ANATOMY];
    vol probe;
    memset(&probe, 0, sizeof probe);
    char perr[256];
    if (vol_orient_set(&probe, h->m, h->o, h->known, perr) != 0) {
        sio_fail(err, path, "TransformMatrix / Offset: %s", perr + 13);
        return -1;
    }
    h->placed = 1;
    if (val[K_ANATOMY]) {
        char code[4];
        for (int a = 0; a < 3; a++) {
            double col[3] = {d[0][a], d[1][a], d[2][a]};
            code[a] = metaio_letter(col);
        }
        code[3] = '\0';
        if (strcasecmp(val[K_ANATOMY], code) != 0) {
            char shown[8];
            snprintf(shown, sizeof shown, "%.7s", val[K_ANATOMY]);
            for (char *q = shown; *q; q++)
                if ((unsigned char)*q < 0x20 || (unsigned char)*q >= 0x7f) *q = '?';
            snprintf(h->note, sizeof h->note,
                     "AnatomicalOrientation %s disagrees with TransformMatrix (which is %s in "
                     "MetaIO's letters): the matrix is used",
                     shown, code);
        }
    }
    return 0;
}

/* Checks the values split_header() found and derives shape, type and layout. */
static int check_header(const char *path, mhd_header *h, char err[256]) {
    const char *const *val = h->val;
    if (val[K_OBJECTTYPE] && strcasecmp(val[K_OBJECTTYPE], "Image") != 0) {
        sio_fail(err, path, "ObjectType = %.40s: only Image is supported", val[K_OBJECTTYPE]);
        return -1;
    }
    static const int required[] = {K_NDIMS, K_DIMSIZE, K_ELEMTYPE};
    for (size_t i = 0; i < sizeof required / sizeof required[0]; i++)
        if (!val[required[i]]) {
            sio_fail(err, path, "no %s in the header", key_names[required[i]]);
            return -1;
        }
    long long nd;
    if (parse_ll(val[K_NDIMS], 0, INT_MAX, &nd) != 0) {
        sio_fail(err, path, "NDims = %.40s is not a number", val[K_NDIMS]);
        return -1;
    }
    if (nd != 3 && nd != 4) {
        sio_fail(err, path, "NDims = %lld: need 3-D data (or 4-D with one time step)", nd);
        return -1;
    }
    int ndims = (int)nd;
    double d[4];
    if (parse_list(val[K_DIMSIZE], ndims, 1, 0, LLONG_MAX, d) != 0) {
        sio_fail(err, path, "DimSize = %.60s: need %d non-negative integers", val[K_DIMSIZE],
                 ndims);
        return -1;
    }
    for (int c = 0; c < 3; c++) {
        if (d[c] < 2 || d[c] > VOL_MAX_DIM) {
            sio_fail(err, path, "DimSize %d is %.0f, need 2..%d", c, d[c], VOL_MAX_DIM);
            return -1;
        }
        h->n[c] = (int)d[c];
    }
    if (ndims == 4 && d[3] != 1) {
        sio_fail(err, path, "4-D data with %.0f time steps: only one is supported", d[3]);
        return -1;
    }
    if (sio_check_count(h->n, path, err) != 0) return -1;

    const char *skey = val[K_SPACING] ? key_names[K_SPACING] : key_names[K_ELEMSIZE];
    const char *sval = val[K_SPACING] ? val[K_SPACING] : val[K_ELEMSIZE];
    h->s[0] = h->s[1] = h->s[2] = 1.0;
    if (sval) {
        double s[4];
        if (parse_list(sval, ndims, 0, 0, 0, s) != 0) {
            sio_fail(err, path, "%s = %.60s: need %d numbers", skey, sval, ndims);
            return -1;
        }
        for (int c = 0; c < 3; c++) {
            if (!(isfinite(s[c]) && s[c] > 0)) {
                sio_fail(err, path, "%s %d is %g, must be finite and > 0", skey, c, s[c]);
                return -1;
            }
            h->s[c] = s[c];
        }
    }

    h->mtype = -1;
    for (int i = 0; i < (int)(sizeof elem_types / sizeof elem_types[0]); i++)
        if (strcasecmp(val[K_ELEMTYPE], elem_types[i].name) == 0) h->mtype = i;
    if (h->mtype < 0) {
        sio_fail(
            err, path,
            "ElementType = %.40s is not supported (MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, "
            "MET_UINT, MET_INT, MET_FLOAT, MET_DOUBLE)",
            val[K_ELEMTYPE]);
        return -1;
    }

    if (val[K_CHANNELS]) {
        long long ch;
        if (parse_ll(val[K_CHANNELS], 0, INT_MAX, &ch) != 0 || ch != 1) {
            sio_fail(err, path, "ElementNumberOfChannels = %.40s: only 1 is supported",
                     val[K_CHANNELS]);
            return -1;
        }
    }
    int binary = 1;
    if (val[K_BINARY] && parse_bool(val[K_BINARY], &binary) != 0) {
        sio_fail(err, path, "BinaryData = %.40s: need True or False", val[K_BINARY]);
        return -1;
    }
    if (!binary) {
        sio_fail(err, path, "BinaryData = False (text samples) is not supported");
        return -1;
    }
    int msb = 0, emsb = 0;
    if (val[K_MSB] && parse_bool(val[K_MSB], &msb) != 0) {
        sio_fail(err, path, "BinaryDataByteOrderMSB = %.40s: need True or False", val[K_MSB]);
        return -1;
    }
    if (val[K_ELEM_MSB] && parse_bool(val[K_ELEM_MSB], &emsb) != 0) {
        sio_fail(err, path, "ElementByteOrderMSB = %.40s: need True or False", val[K_ELEM_MSB]);
        return -1;
    }
    if (val[K_MSB] && val[K_ELEM_MSB] && msb != emsb) {
        sio_fail(err, path, "BinaryDataByteOrderMSB and ElementByteOrderMSB disagree");
        return -1;
    }
    h->big = msb || emsb;
    h->compressed = 0;
    if (val[K_COMPRESSED] && parse_bool(val[K_COMPRESSED], &h->compressed) != 0) {
        sio_fail(err, path, "CompressedData = %.40s: need True or False", val[K_COMPRESSED]);
        return -1;
    }
    h->csize = -1;
    if (val[K_CSIZE]) {
        if (parse_ll(val[K_CSIZE], 0, LLONG_MAX, &h->csize) != 0) {
            sio_fail(err, path, "CompressedDataSize = %.40s is not a byte count", val[K_CSIZE]);
            return -1;
        }
        /* 0 is MetaIO's "not given"; the size means nothing without compression */
        if (!h->compressed || h->csize == 0) h->csize = -1;
    }
    h->header_size = 0;
    if (val[K_HEADERSIZE] && parse_ll(val[K_HEADERSIZE], -1, LLONG_MAX, &h->header_size) != 0) {
        sio_fail(err, path, "HeaderSize = %.40s: need a byte count or -1", val[K_HEADERSIZE]);
        return -1;
    }
    if (h->header_size == -1 && h->compressed && h->csize < 0) {
        sio_fail(err, path, "HeaderSize = -1 with compressed data needs CompressedDataSize");
        return -1;
    }

    if (check_place(path, h, ndims, err) != 0) return -1;

    const char *df = val[K_DATAFILE];
    h->local = strcasecmp(df, "LOCAL") == 0;
    if (h->local) return 0;
    if (!*df) {
        sio_fail(err, path, "ElementDataFile is empty");
        return -1;
    }
    if (strcasecmp(df, "LIST") == 0 || strncasecmp(df, "LIST ", 5) == 0) {
        sio_fail(err, path, "ElementDataFile = LIST (one file per slice) is not supported");
        return -1;
    }
    if (strchr(df, '%')) {
        sio_fail(err, path, "ElementDataFile = %.60s: numbered file patterns are not supported",
                 df);
        return -1;
    }
    if (df[0] == '/' || df[0] == '\\') {
        sio_fail(err, path, "ElementDataFile %.60s is absolute; it must be relative to the header",
                 df);
        return -1;
    }
    for (const char *p = df; *p;) { /* no ".." component, with either separator */
        size_t l = strcspn(p, "/\\");
        if (l == 2 && p[0] == '.' && p[1] == '.') {
            sio_fail(err, path, "ElementDataFile %.60s leaves the header's directory (\"..\")", df);
            return -1;
        }
        p += l;
        if (*p) p++;
    }
    return 0;
}

/* ---- files ---- */

/* Opens path for reading if it is a regular file. O_NONBLOCK so that a FIFO cannot block the
 * open; it makes no difference to reads of a regular file. */
static FILE *open_regular(const char *path, long long *size, char why[160]) {
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        snprintf(why, 160, "cannot open: %s", strerror(errno));
        return NULL;
    }
    struct stat st;
    if (fstat(fd, &st) != 0) {
        snprintf(why, 160, "cannot stat: %s", strerror(errno));
        close(fd);
        return NULL;
    }
    if (!S_ISREG(st.st_mode)) {
        snprintf(why, 160, "not a regular file");
        close(fd);
        return NULL;
    }
    FILE *f = fdopen(fd, "rb");
    if (!f) {
        snprintf(why, 160, "cannot open: %s", strerror(errno));
        close(fd);
        return NULL;
    }
    *size = (long long)st.st_size;
    return f;
}

/* A zlib (or gzip: MetaIO's reader takes both) stream of at most `csize` bytes (-1: to the end
 * of the file) that must inflate to exactly `want` bytes, written to dst. Output beyond `want`
 * goes to a small sink only to be detected, never stored. Bytes after the stream's end are
 * ignored. */
static int read_zlib(FILE *f, long long csize, uint8_t *dst, size_t want, vol_progress *prog,
                     char why[160]) {
    enum { IN_SIZE = 1 << 16 };
    uint8_t *in = malloc(IN_SIZE);
    uint8_t sink[256];
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    if (!in || inflateInit2(&zs, 15 + 32) != Z_OK) {
        free(in);
        snprintf(why, 160, "out of memory for zlib");
        return -1;
    }
    unsigned long long left = csize < 0 ? ULLONG_MAX : (unsigned long long)csize;
    size_t got = 0;
    int eof = 0, ended = 0, short_file = 0, rc = -1;
    why[0] = '\0';
    for (;;) {
        if (zs.avail_in == 0 && !eof) {
            size_t ask = left < IN_SIZE ? (size_t)left : IN_SIZE;
            size_t r = ask ? fread(in, 1, ask, f) : 0;
            if (r < ask && ferror(f)) {
                snprintf(why, 160, "read error: %s", strerror(errno));
                break;
            }
            left -= r;
            if (r < ask && csize >= 0) short_file = 1; /* fewer than CompressedDataSize */
            eof = r < ask || left == 0;
            zs.next_in = in, zs.avail_in = (uInt)r;
        }
        int full = got == want;
        size_t room = full ? sizeof sink : want - got;
        if (room > UINT_MAX) room = UINT_MAX;
        zs.next_out = full ? sink : dst + got;
        zs.avail_out = (uInt)room;
        int z = inflate(&zs, Z_NO_FLUSH);
        size_t made = room - zs.avail_out;
        if (full && made > 0) {
            snprintf(why, 160, "compressed data expands past the header's size of %zu bytes", want);
            break;
        }
        if (!full) {
            got += made;
            vol_progress_add(prog, made);
        }
        if (z == Z_STREAM_END) {
            ended = 1;
            break;
        }
        if (z != Z_OK && z != Z_BUF_ERROR) {
            snprintf(why, 160, "corrupt compressed data: %s", zs.msg ? zs.msg : "zlib error");
            break;
        }
        if (zs.avail_in == 0 && eof && made == 0) break; /* input ended mid-stream */
    }
    if (ended && got == want)
        rc = 0;
    else if (ended)
        snprintf(why, 160, "compressed data holds %zu of the header's %zu bytes", got, want);
    else if (!why[0] && got == want) /* all the samples, but the stream's end (checksum) cut */
        snprintf(why, 160, "compressed data is truncated: the stream has no end%s",
                 short_file ? " (the file is shorter than CompressedDataSize)" : "");
    else if (!why[0])
        snprintf(why, 160, "compressed data is truncated: it stops after %zu of %zu bytes%s", got,
                 want, short_file ? " (the file is shorter than CompressedDataSize)" : "");
    inflateEnd(&zs);
    free(in);
    return rc;
}

/* The data file's name: ElementDataFile in the header's directory. */
static int data_path(const char *path, const char *df, char *out, size_t cap) {
    const char *slash = strrchr(path, '/');
    int w = slash ? snprintf(out, cap, "%.*s/%s", (int)(slash - path), path, df)
                  : snprintf(out, cap, "%s", df);
    return w < 0 || (size_t)w >= cap ? -1 : 0;
}

/* Reads the header at the start of f (size bytes long) into h; buf is HEADER_MAX + 1 bytes. */
static int read_header(const char *path, FILE *f, long long size, char *buf, mhd_header *h,
                       char err[256]) {
    size_t len = fread(buf, 1, HEADER_MAX, f);
    if (len < HEADER_MAX && ferror(f)) {
        sio_fail(err, path, "cannot read: %s", strerror(errno));
        return -1;
    }
    buf[len] = '\0';
    int complete = (long long)len == size || len < HEADER_MAX;
    if (split_header(path, buf, len, complete, h, err) != 0) return -1;
    return check_header(path, h, err);
}

vol *mhd_load(const char *path, vol_progress *prog, char err[256]) {
    if (!path || !*path) {
        snprintf(err, 256, "mhd_load: no file name");
        return NULL;
    }
    char why[160];
    long long hsize = 0;
    FILE *hf = open_regular(path, &hsize, why);
    if (!hf) {
        sio_fail(err, path, "%s", why);
        return NULL;
    }
    char *buf = malloc(HEADER_MAX + 1);
    if (!buf) {
        fclose(hf);
        sio_fail(err, path, "out of memory");
        return NULL;
    }
    mhd_header h;
    memset(&h, 0, sizeof h);
    vol *v = NULL;
    FILE *df = NULL;
    uint8_t *raw = NULL;
    char dname[4096];
    dname[0] = '\0';
    if (read_header(path, hf, hsize, buf, &h, err) != 0) goto out;

    /* The data file and where its samples start. */
    long long dsize = hsize, start;
    if (h.local) {
        df = hf, hf = NULL;
        start = h.data_at;
    } else {
        if (data_path(path, h.val[K_DATAFILE], dname, sizeof dname) != 0) {
            sio_fail(err, path, "ElementDataFile name is too long");
            goto out;
        }
        if (sio_inside(path, h.val[K_DATAFILE], 0, err) != 0) goto out;
        df = open_regular(dname, &dsize, why);
        if (!df) {
            sio_fail(err, path, "data file %.100s: %s", h.val[K_DATAFILE], why);
            goto out;
        }
        start = 0;
    }
    const elem_type *et = &elem_types[h.mtype];
    size_t count = (size_t)h.n[0] * (size_t)h.n[1] * (size_t)h.n[2];
    size_t want = count * sio_size(et->sio); /* <= 2^32 * 8: fits */
    const char *dlabel = h.local ? "data" : "data file";
    if (h.header_size > 0) {
        if (h.local && h.header_size < h.data_at) {
            sio_fail(err, path, "HeaderSize %lld points inside the header (%lld bytes)",
                     h.header_size, h.data_at);
            goto out;
        }
        start = h.header_size;
    } else if (h.header_size == -1) {
        long long tail = h.compressed ? h.csize : (long long)want;
        if (dsize - tail < start) {
            sio_fail(err, path,
                     "%s is truncated: HeaderSize = -1 needs %lld bytes, the file has %lld", dlabel,
                     tail, dsize - start);
            goto out;
        }
        start = dsize - tail;
    }
    if (start > dsize) {
        sio_fail(err, path, "%s is truncated: it has %lld bytes, the data starts at byte %lld",
                 dlabel, dsize, start);
        goto out;
    }
    if (fseeko(df, (off_t)start, SEEK_SET) != 0) {
        sio_fail(err, path, "cannot seek in the %s: %s", dlabel, strerror(errno));
        goto out;
    }

    char verr[256];
    v = vol_new(h.n[0], h.n[1], h.n[2], sio_volume_type(et->sio), h.s[0], h.s[1], h.s[2], verr);
    if (!v) {
        sio_fail(err, path, "%s", verr);
        goto out;
    }
    int same =
        h.mtype == M_UCHAR || h.mtype == M_USHORT || h.mtype == M_SHORT || h.mtype == M_FLOAT;
    uint8_t *dst = same ? v->data : (raw = malloc(want));
    if (!dst) {
        sio_fail(err, path, "out of memory for %zu samples of %s", count, et->name);
        goto fail_vol;
    }
    vol_progress_expect(prog, want);
    vol_progress_expect_finish(prog, (uint64_t)count * vol_type_size(v->type));
    int rc = h.compressed ? read_zlib(df, h.csize, dst, want, prog, why)
                          : sio_read_exact(df, dst, want, prog, why);
    if (rc != 0) {
        if (h.local)
            sio_fail(err, path, "%s", why);
        else
            sio_fail(err, path, "data file %.100s: %s", h.val[K_DATAFILE], why);
        goto fail_vol;
    }
    if (sio_size(et->sio) > 1 && h.big != sio_host_big_endian())
        sio_swap(dst, count, sio_size(et->sio));
    if (sio_convert(dst, et->sio, v, path, err) != 0) goto fail_vol;
    if (h.placed && vol_orient_set(v, h.m, h.o, h.known, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        goto fail_vol;
    }
    if (h.note[0]) vol_warn(v, "%s", h.note);
    if (vol_finish_watch(v, prog, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        goto fail_vol;
    }
    goto out;
fail_vol:
    vol_free(v);
    v = NULL;
out:
    free(raw);
    free(buf);
    if (df) fclose(df);
    if (hf) fclose(hf);
    return v;
}
