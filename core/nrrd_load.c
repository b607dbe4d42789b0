/* nrrd_load.c - NRRD files into volumes: teem parses the header, this file checks it and reads
 * the samples.
 *
 * Three steps. (1) Our own look at the header text (check_header_text): a clear message for a
 * missing or non-NRRD file, and a guard against a teem bug that a header can trigger (below).
 * (2) teem's nrrd library parses the header - every field, attached or detached, `line skip`
 * and `byte skip` included - and leaves the data file open at the first byte of data
 * (nio->skipData + nio->keepNrrdDataFileOpen). Sizes, type and spacing are checked before
 * anything is allocated, so a header cannot make us allocate what it likes. (3) Raw and gzip
 * samples in one file (attached or detached: nearly every NRRD there is) are read here,
 * straight into the volume, outside any lock. The rest - ascii, hex, bzip2, data split over
 * several files - goes through teem's own reader and is copied.
 *
 * Why not let teem read everything: teem's gzip reader leaks its zlib stream (~48 KB) on every
 * truncated or corrupt file, and its raw/ascii readers leak the open data FILE when a detached
 * data file is short (teem 1.12: the error returns skip the close); teem's error reporting
 * (biff) is process-global and not thread-safe, so every teem call here runs under one mutex,
 * and reading a large volume under it would serialize all loads; and reading through teem
 * costs a second buffer and a copy. The leaks remain on the rare fallback path only.
 *
 * Every teem call is made under teem_lock, and every biff message is taken and freed there. */
#include "nrrd_load.h"
#include "sample_io.h"

#include <errno.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <teem/nrrd.h>
#include <zlib.h>

static pthread_mutex_t teem_lock = PTHREAD_MUTEX_INITIALIZER;

/* What a volume takes from a NRRD header. */
typedef struct {
    unsigned ax[3]; /* the nrrd axes that become x, y, z */
    int n[3];
    double s[3];
    vol_type type;
    int nrrd_type;
    size_t nrrd_size; /* bytes per sample in the file */
    /* The placement from `space`, `space directions` and `space origin` (place_of). */
    int placed, known;       /* placed: m and origin apply; known: the space is anatomical */
    double m[3][3], o[3];    /* world <- index, in LPS when known */
    char note[VOL_WARN_LEN]; /* a warning for the volume ("": none) */
} nrrd_shape;

/* The header pass's result. */
typedef struct {
    nrrd_shape sh;
    FILE *data;      /* positioned at the data, ours to close; NULL: let teem read it */
    int gzip;        /* data is a gzip stream */
    int swap;        /* file endianness differs from ours */
    long gzip_skip;  /* `byte skip` inside the decompressed stream */
    char dname[128]; /* detached data file name, for messages; "" when attached */
} nrrd_header;

/* biff's text is one line per call level, outermost first, each "[nrrd] function: message".
 * The innermost levels say what was actually wrong, so they come first here; the function
 * names, and lines that only say that an inner call had trouble, are dropped. */
static void teem_reason(const char *biff, char *out, size_t cap) {
    const char *lines[64] = {0};
    size_t lens[64] = {0}, nl = 0;
    for (const char *p = biff; *p && nl < 64;) {
        size_t l = strcspn(p, "\n");
        lines[nl] = p, lens[nl] = l, nl++;
        p += l;
        if (*p == '\n') p++;
    }
    size_t used = 0, kept = 0;
    out[0] = '\0';
    for (size_t i = nl; i-- > 0 && kept < 2;) {
        const char *s = lines[i], *end = s + lens[i];
        if (s < end && *s == '[') { /* "[nrrd] " */
            const char *b = memchr(s, ']', (size_t)(end - s));
            if (b) s = b + 1;
        }
        while (s < end && *s == ' ') s++;
        const char *id = s; /* "function:" */
        while (id < end && (*id == '_' || (*id >= 'a' && *id <= 'z') ||
                            (*id >= 'A' && *id <= 'Z') || (*id >= '0' && *id <= '9')))
            id++;
        if (id > s && id < end && *id == ':') s = id + 1;
        while (s < end && *s == ' ') s++;
        while (end > s && (end[-1] == ' ' || end[-1] == ':' || end[-1] == '\r')) end--;
        size_t l = (size_t)(end - s);
        if (l == 0 || (l == 7 && strncmp(s, "trouble", 7) == 0) ||
            strncmp(s, "trouble reading", 15) == 0 ||
            strncmp(s, "finished reading header", 23) == 0)
            continue;
        int w = snprintf(out + used, cap - used, "%s%.*s", kept ? "; " : "", (int)l, s);
        if (w < 0 || (size_t)w >= cap - used) break; /* full; what is there is the best part */
        used += (size_t)w, kept++;
    }
    if (kept == 0) snprintf(out, cap, "teem gave no reason");
}

/* Takes biff's message for a failed call into reason. Caller holds teem_lock. */
static void teem_take_error(char reason[256]) {
    char *msg = biffGetDone(NRRD);
    teem_reason(msg ? msg : "", reason, 256);
    free(msg);
}

/* Our own names, so that error paths need no teem call (and no lock). */
static const char *teem_type_name(int t) {
    static const char *const names[] = {"unknown", "int8",  "uint8",  "int16", "uint16", "int32",
                                        "uint32",  "int64", "uint64", "float", "double", "block"};
    return t >= 0 && t < (int)(sizeof names / sizeof names[0]) ? names[t] : "unknown";
}

/* The NRRD sample type as sample_io's (which says what each loads as); -1 if unsupported. */
static int sio_of_nrrd(int t, sio_type *out) {
    switch (t) {
    case nrrdTypeUChar:
        *out = SIO_U8;
        return 0;
    case nrrdTypeChar:
        *out = SIO_I8;
        return 0;
    case nrrdTypeUShort:
        *out = SIO_U16;
        return 0;
    case nrrdTypeShort:
        *out = SIO_I16;
        return 0;
    case nrrdTypeUInt:
        *out = SIO_U32;
        return 0;
    case nrrdTypeInt:
        *out = SIO_I32;
        return 0;
    case nrrdTypeULLong:
        *out = SIO_U64;
        return 0;
    case nrrdTypeLLong:
        *out = SIO_I64;
        return 0;
    case nrrdTypeFloat:
        *out = SIO_F32;
        return 0;
    case nrrdTypeDouble:
        *out = SIO_F64;
        return 0;
    default:
        return -1;
    }
}

static int map_type(int t, vol_type *out, size_t *size) {
    sio_type st;
    if (sio_of_nrrd(t, &st) != 0) return -1;
    *out = sio_volume_type(st);
    *size = sio_size(st);
    return 0;
}

/* Spacing of one axis: the norm of its `space directions` vector when it has one (the direction
 * itself is the placement's, place_of), else its `spacings` entry, else 1. NaN in either field
 * is NRRD's "unknown", which counts as absent. */
static int axis_spacing(const Nrrd *nrrd, unsigned a, double *s, const char **from) {
    const NrrdAxisInfo *ai = &nrrd->axis[a];
    *s = 1.0, *from = "default";
    if (nrrd->spaceDim > 0 && !isnan(ai->spaceDirection[0])) {
        double ss = 0;
        for (unsigned d = 0; d < nrrd->spaceDim && d < NRRD_SPACE_DIM_MAX; d++)
            ss += ai->spaceDirection[d] * ai->spaceDirection[d];
        *s = sqrt(ss), *from = "space directions";
    } else if (!isnan(ai->spacing)) {
        *s = ai->spacing, *from = "spacings";
    }
    return isfinite(*s) && *s > 0 ? 0 : -1;
}

/* The placement: with a 3-D space (or a 3-D space with time, whose time components are
 * ignored) and a direction for each of the three axes, m's columns are the directions and o the
 * space origin (0 when not given). The anatomical spaces become LPS (RAS: x and y negated; LAS:
 * y negated); scanner-xyz and 3D-right-handed are taken as they are, and 3D-left-handed with x
 * negated (a left-handed frame shown in our right-handed world would be mirrored), all without
 * patient axes. No space, or an axis without a direction: no placement (plain spacing), with a
 * warning when some but not all axes have one. */
static void place_of(const Nrrd *nrrd, nrrd_shape *sh) {
    sh->placed = sh->known = 0;
    sh->note[0] = '\0';
    unsigned sd = nrrd->spaceDim;
    int sp = nrrd->space;
    int timed = sp == nrrdSpaceRightAnteriorSuperiorTime ||
                sp == nrrdSpaceLeftAnteriorSuperiorTime ||
                sp == nrrdSpaceLeftPosteriorSuperiorTime || sp == nrrdSpaceScannerXYZTime ||
                sp == nrrdSpace3DRightHandedTime || sp == nrrdSpace3DLeftHandedTime;
    if (!(sd == 3 || (sd == 4 && timed))) return;
    int have = 0;
    for (int c = 0; c < 3; c++) have += !isnan(nrrd->axis[sh->ax[c]].spaceDirection[0]);
    if (have != 3) {
        if (have)
            snprintf(sh->note, sizeof sh->note,
                     "only %d of the 3 axes have space directions: the placement is ignored", have);
        return;
    }
    double flip[3] = {1, 1, 1};
    if (sp == nrrdSpaceRightAnteriorSuperior || sp == nrrdSpaceRightAnteriorSuperiorTime)
        flip[0] = flip[1] = -1;
    else if (sp == nrrdSpaceLeftAnteriorSuperior || sp == nrrdSpaceLeftAnteriorSuperiorTime)
        flip[1] = -1;
    else if (sp == nrrdSpace3DLeftHanded || sp == nrrdSpace3DLeftHandedTime)
        flip[0] = -1;
    sh->known = (sp >= nrrdSpaceRightAnteriorSuperior && sp <= nrrdSpaceLeftPosteriorSuperiorTime);
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) sh->m[r][c] = flip[r] * nrrd->axis[sh->ax[c]].spaceDirection[r];
        double o = nrrd->spaceOrigin[r];
        sh->o[r] = isnan(o) ? 0 : flip[r] * o;
    }
    sh->placed = 1;
}

/* Checks a parsed header and says how it becomes a volume. 3-D data maps axis for axis; data
 * with more axes is accepted when dropping its size-1 axes leaves exactly three (a leading
 * one-component axis, a single time step), which does not change the memory layout. */
static int shape_of(const Nrrd *nrrd, const char *path, nrrd_shape *sh, char err[256]) {
    unsigned dim = nrrd->dim, na = 0;
    if (dim < 3 || dim > NRRD_DIM_MAX) {
        sio_fail(err, path, "%u-D data, need 3-D", dim);
        return -1;
    }
    for (unsigned a = 0; a < dim; a++)
        if (dim == 3 || nrrd->axis[a].size != 1) {
            if (na == 3) {
                na++;
                break;
            }
            sh->ax[na++] = a;
        }
    if (na != 3) {
        char sizes[128];
        size_t used = 0;
        sizes[0] = '\0';
        for (unsigned a = 0; a < dim && used < sizeof sizes; a++) {
            int w = snprintf(sizes + used, sizeof sizes - used, "%s%zu", a ? " " : "",
                             nrrd->axis[a].size);
            if (w < 0) break;
            used += (size_t)w;
        }
        sio_fail(err, path, "%u-D data (sizes %s), need 3-D (axes of size 1 aside)", dim, sizes);
        return -1;
    }
    for (int c = 0; c < 3; c++) {
        size_t n = nrrd->axis[sh->ax[c]].size;
        if (n < 2 || n > VOL_MAX_DIM) {
            sio_fail(err, path, "axis %u has size %zu, need 2..%d", sh->ax[c], n, VOL_MAX_DIM);
            return -1;
        }
        sh->n[c] = (int)n;
    }
    if (sio_check_count(sh->n, path, err) != 0) return -1;
    sh->nrrd_type = nrrd->type;
    if (map_type(nrrd->type, &sh->type, &sh->nrrd_size) != 0) {
        sio_fail(err, path, "sample type %s is not supported", teem_type_name(nrrd->type));
        return -1;
    }
    for (int c = 0; c < 3; c++) {
        const char *from;
        if (axis_spacing(nrrd, sh->ax[c], &sh->s[c], &from) != 0) {
            sio_fail(err, path, "axis %u: spacing %g (from %s) must be finite and > 0", sh->ax[c],
                     sh->s[c], from);
            return -1;
        }
    }
    place_of(nrrd, sh);
    if (sh->placed) {
        vol probe;
        memset(&probe, 0, sizeof probe);
        char perr[256];
        if (vol_orient_set(&probe, sh->m, sh->o, sh->known, perr) != 0) {
            sio_fail(err, path, "space directions / space origin: %s", perr + 13);
            return -1;
        }
    }
    return 0;
}

/* The header's placement and note onto the new volume v (checked by shape_of already). */
static int finish_place(const char *path, const nrrd_shape *sh, vol *v, char err[256]) {
    char perr[256];
    if (sh->placed && vol_orient_set(v, sh->m, sh->o, sh->known, perr) != 0) {
        sio_fail(err, path, "%s", perr);
        return -1;
    }
    if (sh->note[0]) vol_warn(v, "%s", sh->note);
    return 0;
}

/* The header pass: teem parses the header and leaves the data file open at the data. Fills
 * hd (hd->data NULL when teem must read the samples itself) or err. */
static int read_header(const char *path, nrrd_header *hd, char err[256]) {
    char reason[256];
    int rc = -1;
    FILE *data = NULL;
    memset(hd, 0, sizeof *hd);
    pthread_mutex_lock(&teem_lock);
    Nrrd *nrrd = nrrdNew();
    NrrdIoState *nio = nrrdIoStateNew();
    if (!nrrd || !nio) {
        sio_fail(err, path, "out of memory");
        goto out;
    }
    nio->skipData = AIR_TRUE;
    nio->keepNrrdDataFileOpen = AIR_TRUE;
    if (nrrdLoad(nrrd, path, nio) != 0) {
        teem_take_error(reason);
        sio_fail(err, path, "cannot read: %s", reason);
        /* An attached header's file is the data file, and nrrdLoad closed it on failure. */
        if (nio->dataFile && nio->dataFile != nio->headerFile && nio->dataFile != stdin)
            fclose(nio->dataFile);
        goto out;
    }
    if (biffCheck(NRRD)) free(biffGetDone(NRRD)); /* notes left by calls that succeeded */
    data = nio->dataFile;
    if (data == stdin) { /* `data file: -`: a loader must not read the process's stdin */
        sio_fail(err, path, "data file \"-\" (standard input) is not allowed");
        goto out;
    }
    for (unsigned i = 0; nio->dataFNArr && i < nio->dataFNArr->len; i++)
        if (nio->dataFN[i] && sio_inside(path, nio->dataFN[i], 0, err) != 0) {
            if (data) fclose(data);
            goto out;
        }
    if (nio->dataFNFormat && sio_inside(path, nio->dataFNFormat, 1, err) != 0) {
        if (data) fclose(data);
        goto out;
    }
    if (nio->dataFNArr && nio->dataFNArr->len == 1 && nio->dataFN[0])
        snprintf(hd->dname, sizeof hd->dname, "%s", nio->dataFN[0]);
    if (shape_of(nrrd, path, &hd->sh, err) != 0) {
        if (data) fclose(data);
        goto out;
    }
    int raw = nio->encoding == nrrdEncodingRaw;
    int gz = nio->encoding == nrrdEncodingGzip && nio->byteSkip >= 0 && !nio->dataFSkip;
    if (data && (raw || gz)) {
        hd->data = data;
        hd->gzip = gz;
        hd->gzip_skip = gz ? nio->byteSkip : 0;
        hd->swap = hd->sh.nrrd_size > 1 && nio->endian != airEndianUnknown &&
                   (nio->endian == airEndianBig) != sio_host_big_endian();
    } else if (data) {
        fclose(data);
    }
    rc = 0;
out:
    if (nio) nrrdIoStateNix(nio);
    nrrdNuke(nrrd);
    pthread_mutex_unlock(&teem_lock);
    return rc;
}

/* A gzip stream (or several, concatenated, as gzip allows), of which the first `skip`
 * decompressed bytes are dropped and the next `want` kept; whatever follows is ignored, as
 * teem does. Data that is not gzip is an error (teem would read it as it is). */
static int read_gzip(FILE *f, uint8_t *dst, size_t want, long skip, vol_progress *prog,
                     char why[160]) {
    enum { IN_SIZE = 1 << 16, SINK_SIZE = 1 << 12 };
    uint8_t *in = malloc(IN_SIZE + SINK_SIZE);
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    if (!in || inflateInit2(&zs, 15 + 16) != Z_OK) {
        free(in);
        snprintf(why, 160, "out of memory for gzip");
        return -1;
    }
    uint8_t *sink = in + IN_SIZE; /* where skipped bytes go */
    size_t got = 0, skipped = 0, uskip = (size_t)skip;
    int eof = 0;
    why[0] = '\0';
    while (skipped < uskip || got < want) {
        if (zs.avail_in == 0 && !eof) {
            size_t r = fread(in, 1, IN_SIZE, f);
            if (r < IN_SIZE && ferror(f)) {
                snprintf(why, 160, "read error: %s", strerror(errno));
                break;
            }
            eof = r < IN_SIZE;
            zs.next_in = in, zs.avail_in = (uInt)r;
        }
        int skipping = skipped < uskip;
        size_t room = skipping ? uskip - skipped : want - got;
        if (skipping && room > SINK_SIZE) room = SINK_SIZE;
        if (room > UINT_MAX) room = UINT_MAX;
        zs.next_out = skipping ? sink : dst + got;
        zs.avail_out = (uInt)room;
        int z = inflate(&zs, Z_NO_FLUSH);
        size_t made = room - zs.avail_out;
        *(skipping ? &skipped : &got) += made;
        if (!skipping) vol_progress_add(prog, made);
        if (z == Z_STREAM_END) {
            if (zs.avail_in == 0 && eof) break;
            inflateReset(&zs); /* another member may follow; garbage fails below */
        } else if (z == Z_OK || z == Z_BUF_ERROR) {
            if (zs.avail_in == 0 && eof && made == 0) break; /* input ended mid-stream */
        } else {
            snprintf(why, 160, "corrupt gzip stream: %s", zs.msg ? zs.msg : "zlib error");
            break;
        }
    }
    int ok = skipped == uskip && got == want;
    if (!ok && !why[0])
        snprintf(why, 160, "gzip stream ends after %zu of %zu bytes", got + skipped, want + uskip);
    inflateEnd(&zs);
    free(in);
    return ok ? 0 : -1;
}

/* The file's samples at src (host order) into the volume's type (sample_io.c's rules). A
 * size-1 axis dropped by shape_of() leaves the linear order as it is. */
static int convert_samples(const void *src, int nrrd_type, vol *v, const char *path,
                           char err[256]) {
    sio_type t;
    if (sio_of_nrrd(nrrd_type, &t) != 0) {
        sio_fail(err, path, "sample type %s is not supported", teem_type_name(nrrd_type));
        return -1;
    }
    return sio_convert(src, t, v, path, err);
}

/* Raw or gzip samples from hd->data into a new volume. Same-type samples go straight into
 * the volume's buffer; converted types pass through one temporary buffer. */
static vol *load_direct(const char *path, const nrrd_header *hd, int k0, int k1, vol_progress *prog,
                        char err[256]) {
    const nrrd_shape *sh = &hd->sh;
    char verr[256], why[160];
    vol *v = vol_new(sh->n[0], sh->n[1], k1 - k0 + 1, sh->type, sh->s[0], sh->s[1], sh->s[2], verr);
    if (!v) {
        sio_fail(err, path, "%s", verr);
        return NULL;
    }
    size_t count = (size_t)sh->n[0] * (size_t)sh->n[1] * (size_t)v->nz;
    /* Slices k0..k1 only (nrrd_load_slab): the bytes before them are skipped, sought past in a
     * raw file and decompressed into nothing in a gzip stream. */
    size_t before = (size_t)sh->n[0] * (size_t)sh->n[1] * (size_t)k0 * sh->nrrd_size;
    if (before && !hd->gzip && fseeko(hd->data, (off_t)before, SEEK_CUR) != 0) {
        sio_fail(err, path, "cannot seek to slice %d: %s", k0, strerror(errno));
        vol_free(v);
        return NULL;
    }
    int same = sh->nrrd_type == nrrdTypeUChar || sh->nrrd_type == nrrdTypeUShort ||
               sh->nrrd_type == nrrdTypeShort || sh->nrrd_type == nrrdTypeFloat;
    uint8_t *buf = same ? v->data : malloc(count * sh->nrrd_size);
    if (!buf) {
        sio_fail(err, path, "out of memory for %zu samples of %s", count,
                 teem_type_name(sh->nrrd_type));
        vol_free(v);
        return NULL;
    }
    size_t want = count * sh->nrrd_size; /* <= 2^32 * 8: fits */
    vol_progress_expect(prog, want);
    vol_progress_expect_finish(prog, (uint64_t)count * vol_type_size(sh->type));
    int rc = hd->gzip ? read_gzip(hd->data, buf, want, hd->gzip_skip + (long)before, prog, why)
                      : sio_read_exact(hd->data, buf, want, prog, why);
    if (rc != 0) {
        if (hd->dname[0])
            sio_fail(err, path, "cannot read data file %s: %s", hd->dname, why);
        else
            sio_fail(err, path, "cannot read data: %s", why);
    } else {
        if (hd->swap) sio_swap(buf, count, sh->nrrd_size);
        rc = convert_samples(buf, sh->nrrd_type, v, path, err);
    }
    if (!same) free(buf);
    if (rc == 0) rc = finish_place(path, sh, v, err);
    if (rc != 0) {
        vol_free(v);
        return NULL;
    }
    return v;
}

/* Everything else: teem reads the samples (under the lock), and they are copied. The header
 * is checked again, since the file may have changed since the header pass. */
static vol *load_teem(const char *path, char err[256]) {
    char reason[256];
    nrrd_shape sh;
    vol *v = NULL;
    pthread_mutex_lock(&teem_lock);
    Nrrd *nrrd = nrrdNew();
    if (!nrrd) {
        sio_fail(err, path, "out of memory");
    } else if (nrrdLoad(nrrd, path, NULL) != 0) {
        teem_take_error(reason);
        sio_fail(err, path, "cannot read: %s", reason);
    } else {
        if (biffCheck(NRRD)) free(biffGetDone(NRRD));
        if (shape_of(nrrd, path, &sh, err) == 0) {
            if (!nrrd->data ||
                nrrdElementNumber(nrrd) != (size_t)sh.n[0] * (size_t)sh.n[1] * (size_t)sh.n[2]) {
                sio_fail(err, path, "teem returned no data or a different sample count");
            } else {
                char verr[256];
                v = vol_new(sh.n[0], sh.n[1], sh.n[2], sh.type, sh.s[0], sh.s[1], sh.s[2], verr);
                if (!v) {
                    sio_fail(err, path, "%s", verr);
                } else if (convert_samples(nrrd->data, sh.nrrd_type, v, path, err) != 0 ||
                           finish_place(path, &sh, v, err) != 0) {
                    vol_free(v);
                    v = NULL;
                }
            }
        }
    }
    nrrdNuke(nrrd);
    pthread_mutex_unlock(&teem_lock);
    return v;
}

/* Longest header text we look at; a detached header listing thousands of slice files fits. */
#define HEADER_MAX ((size_t)16 << 20)

/* "data file", "datafile", "Data_File" ...: the field's key, before its ": " */
static int is_data_file_field(const char *line) {
    const char *want = "datafile";
    const char *c = strchr(line, ':');
    if (!c || c[1] == '=') return 0; /* not a field, or a key/value pair */
    for (const char *p = line; p < c; p++) {
        if (*p == ' ' || *p == '_' || *p == '-') continue;
        char l = (*p >= 'A' && *p <= 'Z') ? (char)(*p - 'A' + 'a') : *p;
        if (l != *want++) return 0;
    }
    return *want == '\0';
}

/* A `data file` format holds one %d, %Nd or %0Nd (N a single digit) and otherwise only %%. */
static int data_file_format_ok(const char *v) {
    int conversions = 0;
    for (const char *p = strchr(v, '%'); p; p = strchr(p, '%')) {
        if (p[1] == '%') {
            p += 2;
            continue;
        }
        p++;
        if (*p == '0') p++;
        if (*p >= '1' && *p <= '9') p++;
        if (*p != 'd' || ++conversions > 1) return 0;
        p++;
    }
    return 1;
}

/* Our own pass over the header text before teem parses it. It gives a clear message for a
 * missing or non-NRRD file, keeps teem's readers for other formats (text, PNM, VTK, ...) from
 * ever seeing one, and guards a teem bug: teem 1.12 builds numbered data file names with
 * sprintf() from the header's own format ("data file: slice%03d.raw 1 40 1") into a buffer
 * sized by the format's length, so "%0300d" overflows the heap and "%d%s" reads an argument
 * that is not there. Reads up to the blank line that ends an attached header, or to the end of
 * a detached one. */
static int check_header_text(const char *path, char err[256]) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        sio_fail(err, path, "cannot open: %s", strerror(errno));
        return -1;
    }
    char line[4096];
    size_t total = 0;
    int rc = 0, first = 1, in_list = 0;
    while (rc == 0 && fgets(line, sizeof line, f)) {
        size_t len = strlen(line);
        total += len;
        /* The whole magic, "NRRD000" and a version digit: on anything else teem falls back
         * to its plain-text reader (which also leaks on bad input, found by fuzzing). */
        if (first && !(strncmp(line, "NRRD000", 7) == 0 && line[7] >= '1' && line[7] <= '9')) {
            sio_fail(err, path, "not a NRRD file (it does not start with \"NRRD000N\")");
            rc = -1;
            break;
        }
        first = 0;
        int whole = len > 0 && line[len - 1] == '\n';
        if (!whole && !feof(f)) { /* a line longer than the buffer */
            if (is_data_file_field(line)) {
                sio_fail(err, path, "the data file field is too long");
                rc = -1;
                break;
            }
            int c;
            while ((c = fgetc(f)) != EOF && c != '\n') total++;
        } else {
            while (len > 0 && (line[len - 1] == '\n' || line[len - 1] == '\r')) line[--len] = 0;
            if (len == 0) break; /* end of the header */
            const char *value = NULL;
            if (in_list) {
                value = line; /* LIST: the rest of the header names one data file a line */
            } else if (is_data_file_field(line)) {
                value = strchr(line, ':') + 1;
                value += strspn(value, " \t");
                in_list = strncmp(value, "LIST", 4) == 0;
                if (!data_file_format_ok(value)) {
                    sio_fail(err, path,
                             "data file \"%.60s\": only one %%d, %%Nd or %%0Nd (N < 10) "
                             "is allowed in a file name format",
                             value);
                    rc = -1;
                }
            }
            /* "-" is teem's name for standard input, which a loader must never read */
            if (rc == 0 && value && (strcmp(value, "-") == 0 || strncmp(value, "- ", 2) == 0)) {
                sio_fail(err, path, "data file \"-\" (standard input) is not allowed");
                rc = -1;
            }
        }
        if (rc == 0 && total > HEADER_MAX) {
            sio_fail(err, path, "header is longer than %zu bytes", HEADER_MAX);
            rc = -1;
        }
    }
    if (rc == 0 && ferror(f)) {
        sio_fail(err, path, "cannot read: %s", strerror(errno));
        rc = -1;
    } else if (rc == 0 && first) {
        sio_fail(err, path, "not a NRRD file (it is empty)");
        rc = -1;
    }
    fclose(f);
    return rc;
}

vol *nrrd_load(const char *path, vol_progress *prog, char err[256]) {
    if (!path || !*path) {
        snprintf(err, 256, "nrrd_load: no file name");
        return NULL;
    }
    if (check_header_text(path, err) != 0) return NULL;

    nrrd_header hd;
    if (read_header(path, &hd, err) != 0) return NULL;
    vol *v;
    if (hd.data) {
        v = load_direct(path, &hd, 0, hd.sh.n[2] - 1, prog, err);
        fclose(hd.data);
    } else {
        v = load_teem(path, err);
    }
    if (!v) return NULL;
    char verr[256];
    if (vol_finish_watch(v, prog, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        vol_free(v);
        return NULL;
    }
    return v;
}

int nrrd_probe(const char *path, int dims[3], char err[256]) {
    if (!path || !*path) return snprintf(err, 256, "nrrd_probe: no file name"), -1;
    if (check_header_text(path, err) != 0) return -1;
    nrrd_header hd;
    if (read_header(path, &hd, err) != 0) return -1;
    if (hd.data) fclose(hd.data);
    for (int k = 0; k < 3; k++) dims[k] = hd.sh.n[k];
    return 0;
}

vol *nrrd_load_slab(const char *path, int k0, int k1, vol_progress *prog, char err[256]) {
    if (!path || !*path) return snprintf(err, 256, "nrrd_load_slab: no file name"), NULL;
    if (check_header_text(path, err) != 0) return NULL;
    nrrd_header hd;
    if (read_header(path, &hd, err) != 0) return NULL;
    if (!hd.data) {
        sio_fail(err, path, "a slab needs raw or gzip data in one file");
        return NULL;
    }
    vol *v = NULL;
    if (k0 < 0 || k1 >= hd.sh.n[2] || k1 - k0 < 1)
        sio_fail(err, path, "slab [%d, %d] outside its %d slices", k0, k1, hd.sh.n[2]);
    else
        v = load_direct(path, &hd, k0, k1, prog, err);
    fclose(hd.data);
    char verr[256];
    if (v && vol_finish_watch(v, prog, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        vol_free(v);
        return NULL;
    }
    return v;
}
