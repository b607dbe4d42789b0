/* nifti_load.c - NIfTI-1/2 files into volumes: nifticlib parses the header, this file checks it
 * and reads the samples.
 *
 * Two steps. (1) Under nifti_lock, nifticlib reads the header twice over: nifti_read_header()
 * gives the fields as stored (byte-swapped to host order), which is what shape, type, spacing
 * and scaling are checked against - before anything is allocated, so a header cannot make us
 * allocate what it likes; nifti_image_read(path, 0) then resolves the image file (.img,
 * .img.gz), the data offset and the byte order, without reading data. (2) The samples are read
 * here, outside the lock, straight into the volume when no conversion is needed: stdio for
 * plain files (whose size is checked against the header first), zlib for .gz ones.
 *
 * Why not nifti_image_load(): it would run under the lock (nifticlib keeps global options and
 * is not written for threads), serializing all loads; it reads into its own buffer, costing a
 * copy; and our own read gives a message saying how short a file is. Why the raw header as
 * well as nifti_image: nifticlib replaces a zero or non-finite pixdim by 1 without a word, and
 * a volume with a made-up spacing is wrong in world units. */
#include "nifti_load.h"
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
#include <sys/stat.h>

#include <nifti2_io.h>
#include <zlib.h>

static pthread_mutex_t nifti_lock = PTHREAD_MUTEX_INITIALIZER;

/* What a volume takes from a NIfTI header. */
typedef struct {
    int n[3];
    double s[3];
    int dt;        /* NIfTI datatype code */
    size_t size;   /* bytes per sample in the file */
    vol_type type; /* the unscaled volume type */
    int scaled;    /* apply slope * raw + inter */
    double slope, inter;
    char *iname;    /* image file, malloc'd */
    int64_t offset; /* of the first sample in iname (decompressed bytes for .gz) */
    int swap;       /* file byte order differs from ours */
    /* The index -> patient transform (sform, else qform), in LPS; xform 0: none (method 1). */
    int xform;                  /* 0, or the NIfTI xform code of the one used */
    const char *xform_name;     /* "sform" or "qform" */
    double m[3][3], org[3];     /* LPS */
    int snap[3];                /* the axis' voxel size is pixdim's, to float precision */
    char note[2][VOL_WARN_LEN]; /* warnings for the volume ("" none) */
} nii_header;

/* Our own names, so that messages need no nifticlib call (and no lock). */
static const char *dt_name(int dt) {
    switch (dt) {
    case DT_BINARY:
        return "binary";
    case DT_UINT8:
        return "uint8";
    case DT_INT16:
        return "int16";
    case DT_INT32:
        return "int32";
    case DT_FLOAT32:
        return "float32";
    case DT_COMPLEX64:
        return "complex64";
    case DT_FLOAT64:
        return "float64";
    case DT_RGB24:
        return "RGB24";
    case DT_INT8:
        return "int8";
    case DT_UINT16:
        return "uint16";
    case DT_UINT32:
        return "uint32";
    case DT_INT64:
        return "int64";
    case DT_UINT64:
        return "uint64";
    case DT_FLOAT128:
        return "float128";
    case DT_COMPLEX128:
        return "complex128";
    case DT_COMPLEX256:
        return "complex256";
    case DT_RGBA32:
        return "RGBA32";
    default:
        return "unknown";
    }
}

/* NIfTI types a volume holds as they are, and the ones converted: i8 widens to i16 exactly; the
 * 32- and 64-bit types become f32, which keeps their range but not every value. */
static int map_type(int dt, vol_type *out, size_t *size) {
    sio_type t;
    switch (dt) {
    case DT_UINT8:
        t = SIO_U8;
        break;
    case DT_INT8:
        t = SIO_I8;
        break;
    case DT_INT16:
        t = SIO_I16;
        break;
    case DT_UINT16:
        t = SIO_U16;
        break;
    case DT_INT32:
        t = SIO_I32;
        break;
    case DT_UINT32:
        t = SIO_U32;
        break;
    case DT_INT64:
        t = SIO_I64;
        break;
    case DT_UINT64:
        t = SIO_U64;
        break;
    case DT_FLOAT32:
        t = SIO_F32;
        break;
    case DT_FLOAT64:
        t = SIO_F64;
        break;
    default:
        return -1;
    }
    /* The same rules as every loader (sample_io.h); scaling may widen further. */
    *out = sio_volume_type(t);
    *size = sio_size(t);
    return 0;
}

/* Checks the stored header fields and fills the shape, type, spacing and scaling of hd. */
static int check_fields(const char *path, const int64_t dim[8], const double pixdim[8], int dt,
                        nii_header *hd, char err[256]) {
    int64_t nd = dim[0];
    if (nd < 3 || nd > 7) {
        sio_fail(err, path, "%lld-D image (dim[0] = %lld), need 3-D", (long long)nd, (long long)nd);
        return -1;
    }
    for (int a = 4; a <= nd; a++)
        if (dim[a] != 1) {
            sio_fail(err, path,
                     "%lld-D image with dim[%d] = %lld; only 3-D data (or a single time "
                     "point) is supported",
                     (long long)nd, a, (long long)dim[a]);
            return -1;
        }
    for (int a = 0; a < 3; a++) {
        int64_t n = dim[a + 1];
        if (n < 2 || n > VOL_MAX_DIM) {
            sio_fail(err, path, "dim[%d] = %lld, need 2..%d samples per axis", a + 1, (long long)n,
                     VOL_MAX_DIM);
            return -1;
        }
        hd->n[a] = (int)n;
    }
    if (sio_check_count(hd->n, path, err) != 0) return -1;
    hd->dt = dt;
    if (map_type(dt, &hd->type, &hd->size) != 0) {
        sio_fail(err, path, "datatype %s (%d) is not supported", dt_name(dt), dt);
        return -1;
    }
    for (int a = 0; a < 3; a++) {
        double s = fabs(pixdim[a + 1]);
        if (!(isfinite(s) && s > 0)) {
            sio_fail(err, path, "pixdim[%d] = %g, a spacing must be finite and nonzero", a + 1,
                     pixdim[a + 1]);
            return -1;
        }
        hd->s[a] = s;
    }
    return 0;
}

/* NIfTI: a slope of 0 means no scaling; NaN is treated the same, as nifticlib and most readers
 * do. Slope 1 with inter 0 is the identity. */
static int set_scaling(const char *path, double slope, double inter, nii_header *hd,
                       char err[256]) {
    hd->scaled = 0;
    if (slope == 0 || isnan(slope) || (slope == 1 && inter == 0)) return 0;
    if (!isfinite(slope) || !isfinite(inter)) {
        sio_fail(err, path, "scl_slope %g, scl_inter %g: the scaling must be finite", slope, inter);
        return -1;
    }
    hd->scaled = 1, hd->slope = slope, hd->inter = inter;
    return 0;
}

/* The stored header into check_fields(), after swapping it to host order (nifti_read_header()
 * returns the bytes as they are); its scaling goes to *slope and *inter. Caller holds
 * nifti_lock. */
static int check_raw_header(const char *path, void *h, int nver, nii_header *hd, double *slope,
                            double *inter, char err[256]) {
    int64_t dim[8];
    double pixdim[8];
    if (nver == 1) {
        nifti_1_header *h1 = h;
        if (h1->sizeof_hdr != 348) swap_nifti_header(h1, 1);
        for (int i = 0; i < 8; i++) dim[i] = h1->dim[i], pixdim[i] = h1->pixdim[i];
        *slope = h1->scl_slope, *inter = h1->scl_inter;
        return check_fields(path, dim, pixdim, h1->datatype, hd, err);
    }
    if (nver == 2) {
        nifti_2_header *h2 = h;
        if (h2->sizeof_hdr != 540) swap_nifti_header(h2, 2);
        for (int i = 0; i < 8; i++) dim[i] = h2->dim[i], pixdim[i] = h2->pixdim[i];
        *slope = h2->scl_slope, *inter = h2->scl_inter;
        return check_fields(path, dim, pixdim, h2->datatype, hd, err);
    }
    sio_fail(err, path, "not a NIfTI-1 or NIfTI-2 file (no valid header size)");
    return -1;
}

/* The transform of nifti_image's 4x4 (RAS, as NIfTI's world is) into hd, in LPS: x and y
 * negated. 0, or -1 when it is not finite or degenerate (why is set). */
static int take_xform(const nifti_dmat44 *a, nii_header *hd, char why[120]) {
    double m[3][3], o[3];
    for (int r = 0; r < 3; r++) {
        double sg = r < 2 ? -1 : 1;
        for (int c = 0; c < 3; c++) m[r][c] = sg * a->m[r][c];
        o[r] = sg * a->m[r][3];
    }
    vol probe;
    memset(&probe, 0, sizeof probe);
    char err[256];
    if (vol_orient_set(&probe, m, o, 1, err) != 0) {
        snprintf(why, 120, "%.110s", err + (strncmp(err, "orientation: ", 13) == 0 ? 13 : 0));
        return -1;
    }
    memcpy(hd->m, m, sizeof m);
    memcpy(hd->org, o, sizeof o);
    return 0;
}

/* Chooses the transform: the sform when its code says it is one, else the qform, else none
 * (NIfTI's method 1: pixdim alone). One that is not finite or degenerate is skipped with a
 * warning. A chosen transform whose voxel size differs from pixdim is used, with a warning. */
static void choose_xform(const nifti_image *nim, nii_header *hd) {
    char why[120];
    hd->xform = 0;
    if (nim->sform_code > 0) {
        if (take_xform(&nim->sto_xyz, hd, why) == 0) {
            hd->xform = nim->sform_code, hd->xform_name = "sform";
        } else {
            snprintf(hd->note[0], VOL_WARN_LEN, "the sform (code %d) is unusable (%s): %s",
                     nim->sform_code, why, nim->qform_code > 0 ? "the qform is used" : "ignored");
        }
    }
    if (!hd->xform && nim->qform_code > 0) {
        /* The qform from the quaternion with our spacing (|pixdim|): nifticlib's own qto_xyz
         * takes a pixdim <= 0 as 1. */
        nifti_dmat44 q = nifti_quatern_to_dmat44(nim->quatern_b, nim->quatern_c, nim->quatern_d,
                                                 nim->qoffset_x, nim->qoffset_y, nim->qoffset_z,
                                                 hd->s[0], hd->s[1], hd->s[2], nim->qfac);
        if (take_xform(&q, hd, why) == 0)
            hd->xform = nim->qform_code, hd->xform_name = "qform";
        else
            snprintf(hd->note[1], VOL_WARN_LEN, "the qform (code %d) is unusable (%s): ignored",
                     nim->qform_code, why);
    }
    if (!hd->xform) return;
    double len[3];
    int differ = 0;
    for (int c = 0; c < 3; c++) {
        len[c] =
            sqrt(hd->m[0][c] * hd->m[0][c] + hd->m[1][c] * hd->m[1][c] + hd->m[2][c] * hd->m[2][c]);
        if (fabs(len[c] - hd->s[c]) > 1e-3 * hd->s[c]) differ = 1;
        /* A transform stored in float (srow, or the quaternion's rotation) has the voxel size
         * of pixdim only to float precision: then the spacing stays pixdim's exactly. */
        hd->snap[c] = fabs(len[c] - hd->s[c]) <= 1e-5 * hd->s[c];
    }
    if (differ && !hd->note[1][0])
        snprintf(hd->note[1], VOL_WARN_LEN,
                 "the %s's voxel size %g x %g x %g differs from pixdim %g x %g x %g: the %s is "
                 "used",
                 hd->xform_name, len[0], len[1], len[2], hd->s[0], hd->s[1], hd->s[2],
                 hd->xform_name);
}

/* The header pass, under the lock. Fills hd (hd->iname is ours to free) or err. */
static int read_header(const char *path, nii_header *hd, char err[256]) {
    int rc = -1, nver = 0;
    memset(hd, 0, sizeof *hd);
    pthread_mutex_lock(&nifti_lock);
    nifti_set_debug_level(0); /* no chatter on stderr; nifticlib has no other error channel */
    void *raw = nifti_read_header(path, &nver, 0);
    nifti_image *nim = NULL;
    if (!raw) {
        sio_fail(err, path, "not a NIfTI-1 or NIfTI-2 file, or its header is damaged or cut short");
        goto out;
    }
    double slope = 0, inter = 0;
    if (check_raw_header(path, raw, nver, hd, &slope, &inter, err) != 0) goto out;
    nim = nifti_image_read(path, 0);
    if (!nim) {
        sio_fail(err, path, "nifticlib cannot read the header");
        goto out;
    }
    /* nifti_read_header() and nifti_image_read() each open the file; it may have changed. */
    if (nim->datatype != hd->dt || nim->dim[1] != hd->n[0] || nim->dim[2] != hd->n[1] ||
        nim->dim[3] != hd->n[2]) {
        sio_fail(err, path, "the header changed while it was read");
        goto out;
    }
    if (nim->nifti_type == NIFTI_FTYPE_ASCII) {
        sio_fail(err, path, "NIfTI-ASCII files are not supported");
        goto out;
    }
    if (!nim->iname || nim->iname_offset < 0) {
        sio_fail(err, path, "no image file or a negative data offset");
        goto out;
    }
    /* The stored scaling: nifticlib turns a non-finite one into 0 (no scaling), which would
     * load wrong values without a word. ANALYZE 7.5 has no such fields; there nifticlib's
     * reading stands. */
    if (nim->nifti_type == NIFTI_FTYPE_ANALYZE) slope = nim->scl_slope, inter = nim->scl_inter;
    if (set_scaling(path, slope, inter, hd, err) != 0) goto out;
    if (nim->nifti_type != NIFTI_FTYPE_ANALYZE) choose_xform(nim, hd);
    hd->iname = strdup(nim->iname);
    if (!hd->iname) {
        sio_fail(err, path, "out of memory");
        goto out;
    }
    hd->offset = nim->iname_offset;
    hd->swap = hd->size > 1 && nim->byteorder != nifti_short_order();
    rc = 0;
out:
    if (nim) nifti_image_free(nim);
    free(raw);
    pthread_mutex_unlock(&nifti_lock);
    return rc;
}

static int ends_with_gz(const char *name) {
    size_t l = strlen(name);
    return l >= 3 && (strcmp(name + l - 3, ".gz") == 0 || strcmp(name + l - 3, ".GZ") == 0);
}

/* A plain image file: its size is checked against the header before anything is allocated
 * (so a short file costs no allocation); then exactly `want` bytes from the offset. Opens the
 * file into *fp for sio_read_exact(). */
static int open_plain(const nii_header *hd, size_t want, FILE **fp, char why[200]) {
    FILE *f = fopen(hd->iname, "rb");
    if (!f) {
        snprintf(why, 200, "cannot open: %s", strerror(errno));
        return -1;
    }
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) {
        snprintf(why, 200, "not a regular file");
        fclose(f);
        return -1;
    }
    /* want <= 2^32 * 8, so the sum only overflows for an absurd offset, refused first. */
    if (hd->offset > (int64_t)st.st_size || (uint64_t)(st.st_size - hd->offset) < want) {
        snprintf(why, 200, "the file has %lld bytes, the header needs %lld + %zu",
                 (long long)st.st_size, (long long)hd->offset, want);
        fclose(f);
        return -1;
    }
    if (fseeko(f, (off_t)hd->offset, SEEK_SET) != 0) {
        snprintf(why, 200, "cannot seek: %s", strerror(errno));
        fclose(f);
        return -1;
    }
    *fp = f;
    return 0;
}

/* A gzip image file: skip `offset` decompressed bytes, keep the next `want`. gzread() takes an
 * unsigned count, so big volumes go in pieces. */
static int read_gz(const char *name, int64_t offset, uint8_t *dst, size_t want, vol_progress *prog,
                   char why[200]) {
    gzFile g = gzopen(name, "rb");
    if (!g) {
        snprintf(why, 200, "cannot open: %s", errno ? strerror(errno) : "zlib error");
        return -1;
    }
    gzbuffer(g, 1 << 17);
    int rc = 0;
    if (offset > 0 && gzseek(g, (z_off_t)offset, SEEK_SET) != (z_off_t)offset) {
        int e;
        const char *m = gzerror(g, &e);
        snprintf(why, 200, "cannot reach the data at byte %lld: %s", (long long)offset,
                 e != Z_OK && m ? m : "the stream is shorter");
        rc = -1;
    }
    size_t got = 0;
    while (rc == 0 && got < want) {
        size_t chunk = want - got > (1u << 22) ? (1u << 22) : want - got; /* progress steps */
        int r = gzread(g, dst + got, (unsigned)chunk);
        if (r < 0) {
            int e;
            const char *m = gzerror(g, &e);
            snprintf(why, 200, "corrupt gzip data: %s", m ? m : "zlib error");
            rc = -1;
        } else if (r == 0) {
            snprintf(why, 200, "it ends after %zu of %zu bytes of data", got, want);
            rc = -1;
        } else {
            got += (size_t)r;
            vol_progress_add(prog, (uint64_t)r);
        }
    }
    gzclose(g);
    return rc;
}

/* Sample i of the file's type (host order) as a double: exact for every type but the 64-bit
 * integers beyond 2^53, which f32 could not hold anyway. */
static inline double raw_at(const void *src, int dt, size_t i) {
    switch (dt) {
    case DT_UINT8:
        return ((const uint8_t *)src)[i];
    case DT_INT8:
        return ((const int8_t *)src)[i];
    case DT_INT16:
        return ((const int16_t *)src)[i];
    case DT_UINT16:
        return ((const uint16_t *)src)[i];
    case DT_INT32:
        return ((const int32_t *)src)[i];
    case DT_UINT32:
        return ((const uint32_t *)src)[i];
    case DT_INT64:
        return (double)((const int64_t *)src)[i];
    case DT_UINT64:
        return (double)((const uint64_t *)src)[i];
    case DT_FLOAT32:
        return ((const float *)src)[i];
    default:
        return ((const double *)src)[i];
    }
}

/* Whether every scaled sample is an integer that type t holds. */
static int scaled_fits(const void *src, const nii_header *hd, size_t count, vol_type t) {
    double lo = t == VOL_U8 ? 0 : t == VOL_U16 ? 0 : -32768;
    double hi = t == VOL_U8 ? 255 : t == VOL_U16 ? 65535 : 32767;
    for (size_t i = 0; i < count; i++) {
        double d = raw_at(src, hd->dt, i) * hd->slope + hd->inter;
        if (!(d >= lo && d <= hi) || d != floor(d)) return 0;
    }
    return 1;
}

static void sample_at(const vol *v, size_t i, size_t ijk[3]) {
    size_t nx = (size_t)v->nx, ny = (size_t)v->ny;
    ijk[0] = i % nx, ijk[1] = i / nx % ny, ijk[2] = i / (nx * ny);
}

/* Samples of the file's type at src (host order) into the volume (whose type the caller chose).
 * NaN and infinities pass through to vol_finish(), which names them; a finite value beyond the
 * f32 range would become infinite and be reported as such, which it is not, so it is caught
 * here. */
static int convert(const void *src, const nii_header *hd, vol *v, const char *path, char err[256]) {
    size_t count = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
    double slope = hd->scaled ? hd->slope : 1, inter = hd->scaled ? hd->inter : 0;
    switch (v->type) {
    case VOL_U8:
        for (size_t i = 0; i < count; i++)
            ((uint8_t *)v->data)[i] = (uint8_t)(raw_at(src, hd->dt, i) * slope + inter);
        return 0;
    case VOL_U16:
        for (size_t i = 0; i < count; i++)
            ((uint16_t *)v->data)[i] = (uint16_t)(raw_at(src, hd->dt, i) * slope + inter);
        return 0;
    case VOL_I16:
        for (size_t i = 0; i < count; i++)
            ((int16_t *)v->data)[i] = (int16_t)(raw_at(src, hd->dt, i) * slope + inter);
        return 0;
    case VOL_F32:
        break;
    }
    float *d = v->data;
    for (size_t i = 0; i < count; i++) {
        double x = hd->scaled ? raw_at(src, hd->dt, i) * slope + inter : raw_at(src, hd->dt, i);
        if (isfinite(x) && fabs(x) > FLT_MAX) {
            size_t ijk[3];
            sample_at(v, i, ijk);
            sio_fail(err, path, "sample (%zu, %zu, %zu) = %g%s is outside the f32 range", ijk[0],
                     ijk[1], ijk[2], x, hd->scaled ? " (scaled)" : "");
            return -1;
        }
        d[i] = (float)x;
    }
    return 0;
}

/* Reads the samples of a checked header into a new volume. When the file's type is the
 * volume's and no scaling applies, the samples go straight into the volume's buffer; otherwise
 * through one temporary buffer. */
static vol *load_samples(const char *path, const nii_header *hd, vol_progress *prog,
                         char err[256]) {
    size_t count = (size_t)hd->n[0] * (size_t)hd->n[1] * (size_t)hd->n[2];
    size_t want = count * hd->size; /* <= 2^32 * 8: fits */
    char why[200], verr[256];
    int gz = ends_with_gz(hd->iname);
    FILE *f = NULL;
    if (!gz && open_plain(hd, want, &f, why) != 0) {
        sio_fail(err, path, "image file %s: %s", hd->iname, why);
        return NULL;
    }
    int same = !hd->scaled && (hd->dt == DT_UINT8 || hd->dt == DT_INT16 || hd->dt == DT_UINT16 ||
                               hd->dt == DT_FLOAT32);
    uint8_t *buf = same ? NULL : malloc(want);
    vol *v = NULL;
    if (!same && !buf) {
        sio_fail(err, path, "out of memory for %zu samples of %s", count, dt_name(hd->dt));
        goto fail;
    }
    /* The volume is made after the data is read when its type depends on the values. */
    if (same) {
        v = vol_new(hd->n[0], hd->n[1], hd->n[2], hd->type, hd->s[0], hd->s[1], hd->s[2], verr);
        if (!v) {
            sio_fail(err, path, "%s", verr);
            goto fail;
        }
    }
    uint8_t *dst = same ? v->data : buf;
    vol_progress_expect(prog, want);
    vol_progress_expect_finish(prog, (uint64_t)count * vol_type_size(hd->type));
    int rc = gz ? read_gz(hd->iname, hd->offset, dst, want, prog, why)
                : sio_read_exact(f, dst, want, prog, why);
    if (f) fclose(f);
    f = NULL;
    if (rc != 0) {
        sio_fail(err, path, "image file %s: %s", hd->iname, why);
        goto fail;
    }
    if (hd->swap) sio_swap(dst, count, hd->size);
    if (same) return v;
    vol_type t = hd->type;
    if (hd->scaled && t != VOL_F32 && !scaled_fits(buf, hd, count, t)) t = VOL_F32;
    v = vol_new(hd->n[0], hd->n[1], hd->n[2], t, hd->s[0], hd->s[1], hd->s[2], verr);
    if (!v) {
        sio_fail(err, path, "%s", verr);
        goto fail;
    }
    if (convert(buf, hd, v, path, err) != 0) goto fail;
    free(buf);
    return v;
fail:
    if (f) fclose(f);
    free(buf);
    vol_free(v);
    return NULL;
}

vol *nifti_load(const char *path, vol_progress *prog, char err[256]) {
    if (!path || !*path) {
        snprintf(err, 256, "nifti_load: no file name");
        return NULL;
    }
    /* The named file itself, not one nifticlib would find in its place. */
    struct stat st;
    if (stat(path, &st) != 0) {
        sio_fail(err, path, "cannot open: %s", strerror(errno));
        return NULL;
    }
    if (!S_ISREG(st.st_mode)) {
        sio_fail(err, path, "not a regular file");
        return NULL;
    }
    nii_header hd;
    if (read_header(path, &hd, err) != 0) {
        free(hd.iname);
        return NULL;
    }
    /* The image file of a pair sits beside its header by name, but may be a symlink out. */
    const char *ibase = strrchr(hd.iname, '/') ? strrchr(hd.iname, '/') + 1 : hd.iname;
    if (strcmp(hd.iname, path) != 0 && sio_inside(path, ibase, 0, err) != 0) {
        free(hd.iname);
        return NULL;
    }
    vol *v = load_samples(path, &hd, prog, err);
    free(hd.iname);
    if (!v) return NULL;
    char verr[256];
    /* Checked when it was chosen, so this cannot fail. */
    if (hd.xform && vol_orient_set(v, hd.m, hd.org, 1, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        vol_free(v);
        return NULL;
    }
    /* A transform stored in float (srow, or the quaternion's rotation) has the voxel size of
     * pixdim only to float precision: then the spacing stays pixdim's exactly. */
    double *sp[3] = {&v->sx, &v->sy, &v->sz};
    for (int c = 0; hd.xform && c < 3; c++)
        if (hd.snap[c]) *sp[c] = hd.s[c];
    for (int i = 0; i < 2; i++)
        if (hd.note[i][0]) vol_warn(v, "%s", hd.note[i]);
    if (vol_finish_watch(v, prog, verr) != 0) {
        sio_fail(err, path, "%s", verr);
        vol_free(v);
        return NULL;
    }
    return v;
}
