/* volfile.h - the loader tests' volume files: one set of writers for NRRD, NIfTI-1/-2, MetaImage
 * and headerless raw files, the sample values the tests put in them, what a loader must make of
 * those values, the checks that compare a loaded volume with what was written, and one that
 * runs loads in parallel threads.
 *
 * Independence: every header is written as text or as a spec struct filled by hand and every
 * sample is serialized byte by byte in the byte order the header states; nothing here calls our
 * loaders, their libraries' writers (teem, nifticlib) or sample_io.c's conversion tables, so a
 * loader test compares the loader with a second, separate reading of the format. From
 * sample_io.h only the sio_type names and sio_size() are used; the volume type each file type
 * becomes is written out again here (vf_loaded_type) so that a wrong table there fails.
 * Files: written into tmpdir.h's scratch directory under the name given and tracked there;
 * tmpdir_remove_made() removes them. Deliberately broken files (headers that lie, streams cut
 * short) are the tests' own business: they build them from vf_put, vf_make_samples, vf_deflate
 * and the NIfTI header builder here, and write_bytes().
 * Header-only (static functions), for one test program at a time; not thread-safe (tmpdir.h's
 * list of files is global). Buffers returned are malloc'd and the caller frees them. Include
 * after check.h is fine; it includes check.h itself for the vf_check_* functions. */
#ifndef COHRAY_TEST_VOLFILE_H
#define COHRAY_TEST_VOLFILE_H

#include <math.h>
#include <nifti/nifti1.h>
#include <nifti/nifti2.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include "../core/progress.h"
#include "../core/sample_io.h"
#include "../core/volume.h"
#include "check.h"
#include "tmpdir.h"

_Static_assert(sizeof(nifti_1_header) == 348, "nifti_1_header is 348 bytes");
_Static_assert(sizeof(nifti_2_header) == 540, "nifti_2_header is 540 bytes");

/* ---- sample types and values ---- */

/* Samples as a writer takes them: n[0]*n[1]*n[2] of `type`, x fastest, in the byte order
 * `big_endian` says (a writer swaps them when the file's order differs). */
typedef struct vf_samples {
    sio_type type;
    int n[3];
    double spacing[3];
    int big_endian;
    const void *data;
} vf_samples;

static inline int vf_host_big(void) {
    const uint16_t one = 1;
    uint8_t first;
    memcpy(&first, &one, 1);
    return first == 0;
}

static inline size_t vf_count(const vf_samples *s) {
    return (size_t)s->n[0] * (size_t)s->n[1] * (size_t)s->n[2];
}

/* The volume type a loader makes of a file type (sample_io.h's rule, written again). */
static inline vol_type vf_loaded_type(sio_type t) {
    switch (t) {
    case SIO_U8:
        return VOL_U8;
    case SIO_U16:
        return VOL_U16;
    case SIO_I8:
    case SIO_I16:
        return VOL_I16;
    default:
        return VOL_F32;
    }
}

static inline sio_type vf_sio_of(vol_type t) {
    switch (t) {
    case VOL_U8:
        return SIO_U8;
    case VOL_U16:
        return SIO_U16;
    case VOL_I16:
        return SIO_I16;
    default:
        return SIO_F32;
    }
}

/* A volume's samples, ready for any writer (borrowed: v must outlive the result). */
static inline vf_samples vf_of_vol(const vol *v) {
    vf_samples s = {
        vf_sio_of(v->type), {v->nx, v->ny, v->nz}, {v->sx, v->sy, v->sz}, vf_host_big(), v->data};
    return s;
}

/* A spread of values per type, each exactly representable in it: extremes, negatives,
 * fractions, integers beyond f32's precision for the 32- and 64-bit types. */
static inline double vf_sample_value(sio_type t, size_t i) {
    uint64_t h = (uint64_t)i * 2654435761u + 12345;
    switch (t) {
    case SIO_U8:
        return (double)(h % 256);
    case SIO_I8:
        return (double)(int)(h % 256) - 128;
    case SIO_U16:
        return (double)(h % 65536);
    case SIO_I16:
        return (double)(int)(h % 65536) - 32768;
    case SIO_U32:
        return (double)(h % 4294967296u);
    case SIO_I32:
        return (double)(int64_t)(h % 4294967296u) - 2147483648.0;
    case SIO_U64:
        return (double)(h % 1000003) * 1e10;
    case SIO_I64:
        return ((double)(h % 2000001) - 1000000) * 1e9; /* up to ~1e15, exact */
    case SIO_F32:
        return (double)(float)(((double)(h % 20001) - 10000) * 0.0371);
    default:
        return ((double)(h % 20001) - 10000) * 1e-3 + 1e-9 * (double)(h % 7);
    }
}

/* The value a file of type t holds for v, as vf_put writes it (C's conversions). */
static inline double vf_held(sio_type t, double v) {
    switch (t) {
    case SIO_U8:
        return (double)(uint8_t)(uint64_t)v;
    case SIO_I8:
        return (double)(int8_t)(int64_t)v;
    case SIO_U16:
        return (double)(uint16_t)(uint64_t)v;
    case SIO_I16:
        return (double)(int16_t)(int64_t)v;
    case SIO_U32:
        return (double)(uint32_t)(uint64_t)v;
    case SIO_I32:
        return (double)(int32_t)(int64_t)v;
    case SIO_U64:
        return (double)(uint64_t)v;
    case SIO_I64:
        return (double)(int64_t)v;
    case SIO_F32:
        return (double)(float)v;
    default:
        return v;
    }
}

/* What an unscaled load makes of v: the held value as a float (exact for the types a volume
 * keeps; the wide integers and f64 round to nearest, as sample_io.h says). */
static inline float vf_loaded_value(sio_type t, double v) {
    return (float)vf_held(t, v);
}

/* The bits of one sample of `size` bytes at p, read in the byte order given. */
static inline uint64_t vf_get_bits(const uint8_t *p, size_t size, int big) {
    uint64_t u = 0;
    for (size_t k = 0; k < size; k++) u |= (uint64_t)p[big ? size - 1 - k : k] << (8 * k);
    return u;
}

/* The low `size` bytes of u at dst, most significant first when big. */
static inline void vf_put_bits(uint8_t *dst, uint64_t u, size_t size, int big) {
    for (size_t k = 0; k < size; k++) dst[big ? size - 1 - k : k] = (uint8_t)(u >> (8 * k));
}

/* v as a sample of type t at dst, in the byte order given. */
static inline void vf_put(uint8_t *dst, sio_type t, double v, int big) {
    uint64_t u;
    if (t == SIO_F32) {
        float f = (float)v;
        uint32_t w;
        memcpy(&w, &f, 4);
        u = w;
    } else if (t == SIO_F64) {
        memcpy(&u, &v, 8);
    } else if (t == SIO_U8 || t == SIO_U16 || t == SIO_U32 || t == SIO_U64) {
        u = (uint64_t)v;
    } else {
        u = (uint64_t)(int64_t)v;
    }
    vf_put_bits(dst, u, sio_size(t), big);
}

/* n samples of type t in the byte order given, sample i holding vf_sample_value(t, first +
 * i * step); *vals (when vals is not NULL) gets the values. NULL when out of memory. */
static inline uint8_t *vf_make_samples(sio_type t, size_t n, int big, size_t first, size_t step,
                                       double **vals) {
    size_t sz = sio_size(t);
    uint8_t *b = malloc(n * sz + 1); /* + 1: never malloc(0) */
    double *v = vals ? malloc(n * sizeof *v + 1) : NULL;
    if (!b || (vals && !v)) {
        free(b);
        free(v);
        if (vals) *vals = NULL;
        return NULL;
    }
    for (size_t i = 0; i < n; i++) {
        double x = vf_sample_value(t, first + i * step);
        if (v) v[i] = x;
        vf_put(b + i * sz, t, x, big);
    }
    if (vals) *vals = v;
    return b;
}

/* s's samples in the byte order given (a copy, swapped if s is in the other order). */
static inline uint8_t *vf_file_bytes(const vf_samples *s, int big, size_t *len) {
    size_t sz = sio_size(s->type), n = vf_count(s);
    uint8_t *b = malloc(n * sz + 1); /* + 1: never malloc(0) */
    if (!b) return NULL;
    const uint8_t *src = s->data;
    for (size_t i = 0; i < n; i++)
        vf_put_bits(b + i * sz, vf_get_bits(src + i * sz, sz, s->big_endian), sz, big);
    *len = n * sz;
    return b;
}

/* ---- files and streams ---- */

/* A gzip stream of len bytes written ("wb") or appended ("ab", a second member, e.g. after a
 * header) to tmpdir/name. Returns 0 or -1. */
static inline int vf_write_gz(const char *name, const char *mode, const void *data, size_t len) {
    char p[256];
    path_in(p, name);
    track(name);
    gzFile g = gzopen(p, mode);
    if (!g) return -1;
    int w = len ? gzwrite(g, data, (unsigned)len) : 0;
    return (gzclose(g) == Z_OK && (size_t)w == len) ? 0 : -1;
}

/* A whole file, plain or (gz) gzip. Returns 0 or -1. */
static inline int vf_write_file(const char *name, int gz, const void *data, size_t len) {
    return gz ? vf_write_gz(name, "wb", data, len) : write_bytes(name, "wb", data, len);
}

/* data as a zlib stream (compress2), or as a gzip stream when gz, in memory, for files that
 * need the compressed size first or a stream cut short. NULL on failure. */
static inline uint8_t *vf_deflate(const void *data, size_t len, int gz, size_t *out_len) {
    uLongf cap = compressBound((uLong)len) + 64;
    uint8_t *buf = malloc(cap);
    if (!buf) return NULL;
    if (!gz) {
        if (compress2(buf, &cap, data, (uLong)len, 6) != Z_OK) {
            free(buf);
            return NULL;
        }
        *out_len = cap;
        return buf;
    }
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    if (deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
        free(buf);
        return NULL;
    }
    zs.next_in = (Bytef *)data, zs.avail_in = (uInt)len;
    zs.next_out = buf, zs.avail_out = (uInt)cap;
    int r = deflate(&zs, Z_FINISH);
    *out_len = cap - zs.avail_out;
    deflateEnd(&zs);
    if (r != Z_STREAM_END) {
        free(buf);
        return NULL;
    }
    return buf;
}

/* ---- NRRD (NRRD0004: teem's format spec) ---- */

static inline const char *vf_nrrd_type(sio_type t) {
    static const char *const names[] = {"uint8", "int8",   "uint16", "int16", "uint32",
                                        "int32", "uint64", "int64",  "float", "double"};
    return (unsigned)t <= SIO_F64 ? names[t] : "?";
}

typedef struct vf_nrrd_opts {
    int big_endian;     /* the data's byte order (the endian field; 1-byte types have none) */
    int gzip;           /* encoding: gzip (else raw) */
    int detached;       /* 1: name is the header, the data goes to name + ".raw" (".raw.gz") */
    int absolute;       /* detached: the header names its data file by absolute path */
    const char *axes;   /* NULL: "dimension: 3\nsizes: nx ny nz\n"; else these lines */
    const char *fields; /* NULL: "spacings: sx sy sz\n" (%.17g: exact); else these lines */
} vf_nrrd_opts;

/* A NRRD file (or header + data file) of s. o may be NULL (attached, raw, little endian).
 * Returns 0 or -1. */
static inline int vf_nrrd(const char *name, const vf_samples *s, const vf_nrrd_opts *o) {
    static const vf_nrrd_opts plain;
    if (!o) o = &plain;
    char axes[128], fields[160], h[4096], dname[128], dpath[256];
    snprintf(axes, sizeof axes, "dimension: 3\nsizes: %d %d %d\n", s->n[0], s->n[1], s->n[2]);
    snprintf(fields, sizeof fields, "spacings: %.17g %.17g %.17g\n", s->spacing[0], s->spacing[1],
             s->spacing[2]);
    int w = snprintf(h, sizeof h,
                     "NRRD0004\n# written by tests/volfile.h\ntype: %s\n%s%s"
                     "encoding: %s\n",
                     vf_nrrd_type(s->type), o->axes ? o->axes : axes,
                     o->fields ? o->fields : fields, o->gzip ? "gzip" : "raw");
    if (w > 0 && sio_size(s->type) > 1 && (size_t)w < sizeof h)
        w +=
            snprintf(h + w, sizeof h - (size_t)w, "endian: %s\n", o->big_endian ? "big" : "little");
    snprintf(dname, sizeof dname, "%.100s.raw%s", name, o->gzip ? ".gz" : "");
    path_in(dpath, dname);
    if (w > 0 && (size_t)w < sizeof h)
        w += o->detached ? snprintf(h + w, sizeof h - (size_t)w, "data file: %s\n",
                                    o->absolute ? dpath : dname)
                         : snprintf(h + w, sizeof h - (size_t)w, "\n"); /* then the data */
    if (w <= 0 || (size_t)w >= sizeof h) return -1;
    size_t len;
    uint8_t *bytes = vf_file_bytes(s, o->big_endian, &len);
    if (!bytes) return -1;
    int rc = write_bytes(name, "wb", h, (size_t)w);
    const char *dst = o->detached ? dname : name, *mode = o->detached ? "wb" : "ab";
    if (rc == 0)
        rc = o->gzip ? vf_write_gz(dst, mode, bytes, len) : write_bytes(dst, mode, bytes, len);
    free(bytes);
    return rc;
}

/* ---- MetaImage (ITK MetaIO's key = value header) ---- */

static inline const char *vf_met_type(sio_type t) {
    static const char *const names[] = {"MET_UCHAR", "MET_CHAR",  "MET_USHORT",     "MET_SHORT",
                                        "MET_UINT",  "MET_INT",   "MET_ULONG_LONG", "MET_LONG_LONG",
                                        "MET_FLOAT", "MET_DOUBLE"};
    return (unsigned)t <= SIO_F64 ? names[t] : "?";
}

enum { VF_RAW = 0, VF_ZLIB, VF_GZIP };

typedef struct vf_mhd_opts {
    int big_endian;
    int detached;        /* 1: name is a .mhd header, the data goes to name + ".raw" (".zraw") */
    int compress;        /* VF_RAW, VF_ZLIB (compress2), VF_GZIP (a gzip stream; MetaIO reads
                            both) */
    int unsized;         /* compressed: leave out CompressedDataSize */
    int header_size;     /* 0: no HeaderSize; N > 0: HeaderSize = N and N junk bytes before the
                            data (LOCAL: the header padded to N bytes, as it counts from the
                            file's start); -1: HeaderSize = -1 and 23 junk bytes before the data */
    int ndims4;          /* NDims = 4 with a last DimSize of 1 */
    const char *msb_key; /* NULL: BinaryDataByteOrderMSB; or e.g. ElementByteOrderMSB */
    const char *fields;  /* NULL: "ElementSpacing = sx sy sz\n" (exact); else these lines,
                            written before ElementType */
} vf_mhd_opts;

/* A .mha (data LOCAL) or .mhd + data file of s. o may be NULL (LOCAL, raw, little endian).
 * Returns 0 or -1. */
static inline int vf_mhd(const char *name, const vf_samples *s, const vf_mhd_opts *o) {
    static const vf_mhd_opts plain;
    if (!o) o = &plain;
    size_t plen;
    uint8_t *bytes = vf_file_bytes(s, o->big_endian, &plen), *z = NULL;
    if (!bytes) return -1;
    const uint8_t *payload = bytes;
    if (o->compress != VF_RAW) {
        z = vf_deflate(bytes, plen, o->compress == VF_GZIP, &plen);
        payload = z;
    }
    char h[4096], fields[160], dname[128], junk[64];
    memset(junk, 'j', sizeof junk);
    snprintf(fields, sizeof fields, "ElementSpacing = %.17g %.17g %.17g\n", s->spacing[0],
             s->spacing[1], s->spacing[2]);
    size_t w =
        (size_t)snprintf(h, sizeof h,
                         "ObjectType = Image\nNDims = %d\nBinaryData = True\n"
                         "%s = %s\n",
                         o->ndims4 ? 4 : 3, o->msb_key ? o->msb_key : "BinaryDataByteOrderMSB",
                         o->big_endian ? "True" : "False");
    if (o->compress != VF_RAW && w < sizeof h) {
        w += (size_t)snprintf(h + w, sizeof h - w, "CompressedData = True\n");
        if (!o->unsized && w < sizeof h)
            w += (size_t)snprintf(h + w, sizeof h - w, "CompressedDataSize = %zu\n", plen);
    }
    if (o->header_size && w < sizeof h)
        w += (size_t)snprintf(h + w, sizeof h - w, "HeaderSize = %d\n",
                              o->header_size < 0 ? -1 : o->header_size);
    snprintf(dname, sizeof dname, "%.100s.%s", name, o->compress != VF_RAW ? "zraw" : "raw");
    if (w < sizeof h)
        w += (size_t)snprintf(
            h + w, sizeof h - w, "DimSize = %d %d %d%s\n%sElementType = %s\nElementDataFile = %s\n",
            s->n[0], s->n[1], s->n[2], o->ndims4 ? " 1" : "", o->fields ? o->fields : fields,
            vf_met_type(s->type), o->detached ? dname : "LOCAL");
    int rc = payload && w < sizeof h ? 0 : -1;
    const char *data_name = o->detached ? dname : name;
    if (rc == 0 && !o->detached && o->header_size > 0) {
        rc = (size_t)o->header_size < w || (size_t)o->header_size > sizeof h ? -1 : 0;
        if (rc == 0) memset(h + w, 'j', (size_t)o->header_size - w);
        w = (size_t)o->header_size;
    }
    if (rc == 0) rc = write_bytes(name, "wb", h, w);
    if (rc == 0 && o->detached) {
        rc = write_bytes(dname, "wb", "", 0);
        if (rc == 0 && o->header_size > 0)
            rc = (size_t)o->header_size > sizeof junk
                     ? -1
                     : write_bytes(dname, "ab", junk, (size_t)o->header_size);
    }
    if (rc == 0 && o->header_size < 0) rc = write_bytes(data_name, "ab", junk, 23);
    if (rc == 0) rc = write_bytes(data_name, "ab", payload, plen);
    free(z);
    free(bytes);
    return rc;
}

/* ---- NIfTI-1 and NIfTI-2 (the nifti1.h / nifti2.h header structs, filled by hand) ---- */

static inline int vf_nifti_datatype(sio_type t) {
    static const int dt[] = {DT_UINT8, DT_INT8,   DT_UINT16, DT_INT16,   DT_UINT32,
                             DT_INT32, DT_UINT64, DT_INT64,  DT_FLOAT32, DT_FLOAT64};
    return (unsigned)t <= SIO_F64 ? dt[t] : DT_UNKNOWN;
}

/* Single file (.nii), gzipped (.nii.gz), header/image pair (.hdr/.img), gzipped pair. */
enum { VF_NII = 0, VF_NII_GZ, VF_PAIR, VF_PAIR_GZ };

/* What the header says, in the wider NIfTI-2 types (NIfTI-1 stores dim as short, pixdim and
 * scaling as float: a value that does not fit is stored as C converts it). */
typedef struct vf_nifti_hdr {
    int version; /* 1 or 2 */
    int64_t dim[8];
    double pixdim[8];
    int datatype, bitpix;
    double slope, inter; /* scl_slope, scl_inter: slope 0 means no scaling */
    /* Orientation: xform 0 writes the fixed one below; 1 writes these (RAS, as NIfTI's). */
    int xform;
    int sform_code, qform_code;
    double srow[3][4];          /* sform rows */
    double quat[3], qoffset[3]; /* quatern_b, c, d and qoffset_x, y, z; qfac is pixdim[0] */
} vf_nifti_hdr;

/* The header of s as a 3-D image (pixdim = spacing, no scaling). */
static inline vf_nifti_hdr vf_nifti_hdr_of(const vf_samples *s, int version) {
    vf_nifti_hdr h;
    memset(&h, 0, sizeof h);
    h.version = version;
    h.dim[0] = 3;
    for (int i = 0; i < 3; i++) h.dim[i + 1] = s->n[i], h.pixdim[i + 1] = s->spacing[i];
    for (int i = 4; i < 8; i++) h.dim[i] = 1, h.pixdim[i] = 1;
    h.pixdim[0] = 1; /* qfac */
    h.datatype = vf_nifti_datatype(s->type), h.bitpix = (int)sio_size(s->type) * 8;
    return h;
}

static inline void vf_swap(void *p, size_t size, size_t count) {
    uint8_t *b = p;
    for (size_t i = 0; i < count; i++, b += size)
        for (size_t a = 0, z = size - 1; a < z; a++, z--) {
            uint8_t t = b[a];
            b[a] = b[z], b[z] = t;
        }
}

/* The header bytes (348 or 540, plus the 4-byte extension flag of a single file) in the byte
 * order given; returns their count. Without s->xform an orientation is written too (a qform
 * for NIfTI-1, a degenerate sform for NIfTI-2, which the loader skips with a warning): what the
 * loader makes of a file's orientation is tested in test_orient.c, and here the samples. */
static inline size_t vf_nifti_header(const vf_nifti_hdr *s, int layout, int big, uint8_t out[548]) {
    int single = layout == VF_NII || layout == VF_NII_GZ;
    int swap = (big != 0) != vf_host_big();
    memset(out, 0, 548);
    if (s->version != 2) {
        nifti_1_header h;
        memset(&h, 0, sizeof h);
        h.sizeof_hdr = 348;
        for (int i = 0; i < 8; i++) h.dim[i] = (short)s->dim[i], h.pixdim[i] = (float)s->pixdim[i];
        h.datatype = (short)s->datatype, h.bitpix = (short)s->bitpix;
        h.vox_offset = single ? 352 : 0;
        h.scl_slope = (float)s->slope, h.scl_inter = (float)s->inter;
        h.xyzt_units = NIFTI_UNITS_MM;
        h.qform_code = 1, h.quatern_b = 0.5f;
        if (s->xform) {
            h.qform_code = (short)s->qform_code, h.sform_code = (short)s->sform_code;
            h.quatern_b = (float)s->quat[0], h.quatern_c = (float)s->quat[1];
            h.quatern_d = (float)s->quat[2];
            h.qoffset_x = (float)s->qoffset[0], h.qoffset_y = (float)s->qoffset[1];
            h.qoffset_z = (float)s->qoffset[2];
            for (int c = 0; c < 4; c++)
                h.srow_x[c] = (float)s->srow[0][c], h.srow_y[c] = (float)s->srow[1][c],
                h.srow_z[c] = (float)s->srow[2][c];
        }
        memcpy(h.magic, single ? "n+1" : "ni1", 4);
        if (swap) {
            vf_swap(&h.sizeof_hdr, 4, 1), vf_swap(h.dim, 2, 8), vf_swap(h.pixdim, 4, 8);
            vf_swap(&h.datatype, 2, 1), vf_swap(&h.bitpix, 2, 1), vf_swap(&h.vox_offset, 4, 1);
            vf_swap(&h.scl_slope, 4, 1), vf_swap(&h.scl_inter, 4, 1);
            vf_swap(&h.qform_code, 2, 1), vf_swap(&h.sform_code, 2, 1);
            vf_swap(&h.quatern_b, 4, 6), vf_swap(h.srow_x, 4, 4), vf_swap(h.srow_y, 4, 4);
            vf_swap(h.srow_z, 4, 4);
        }
        memcpy(out, &h, 348);
        return single ? 352 : 348;
    }
    nifti_2_header h;
    memset(&h, 0, sizeof h);
    h.sizeof_hdr = 540;
    for (int i = 0; i < 8; i++) h.dim[i] = s->dim[i], h.pixdim[i] = s->pixdim[i];
    h.datatype = (int16_t)s->datatype, h.bitpix = (int16_t)s->bitpix;
    h.vox_offset = single ? 544 : 0;
    h.scl_slope = s->slope, h.scl_inter = s->inter;
    h.xyzt_units = NIFTI_UNITS_MM;
    h.sform_code = 1, h.srow_x[0] = 3;
    if (s->xform) {
        h.qform_code = s->qform_code, h.sform_code = s->sform_code;
        h.quatern_b = s->quat[0], h.quatern_c = s->quat[1], h.quatern_d = s->quat[2];
        h.qoffset_x = s->qoffset[0], h.qoffset_y = s->qoffset[1], h.qoffset_z = s->qoffset[2];
        for (int c = 0; c < 4; c++)
            h.srow_x[c] = s->srow[0][c], h.srow_y[c] = s->srow[1][c], h.srow_z[c] = s->srow[2][c];
    }
    memcpy(h.magic, single ? "n+2\0\r\n\032\n" : "ni2\0\r\n\032\n", 8);
    if (swap) {
        vf_swap(&h.sizeof_hdr, 4, 1), vf_swap(h.dim, 8, 8), vf_swap(h.pixdim, 8, 8);
        vf_swap(&h.datatype, 2, 1), vf_swap(&h.bitpix, 2, 1), vf_swap(&h.vox_offset, 8, 1);
        vf_swap(&h.scl_slope, 8, 1), vf_swap(&h.scl_inter, 8, 1);
        vf_swap(&h.qform_code, 4, 1), vf_swap(&h.sform_code, 4, 1);
        vf_swap(&h.quatern_b, 8, 6), vf_swap(h.srow_x, 8, 4), vf_swap(h.srow_y, 8, 4);
        vf_swap(h.srow_z, 8, 4);
    }
    memcpy(out, &h, 540);
    return single ? 544 : 540;
}

/* Header + len data bytes (already in the header's byte order) as the layout says: base "x"
 * gives x.nii, x.nii.gz, or x.hdr + x.img (each + .gz). load_name gets the name to load.
 * Returns 0 or -1. */
static inline int vf_nifti_write(const char *base, int layout, const vf_nifti_hdr *s, int big,
                                 const void *data, size_t len, char load_name[96]) {
    uint8_t h[548];
    size_t hl = vf_nifti_header(s, layout, big, h);
    int single = layout == VF_NII || layout == VF_NII_GZ;
    int gz = layout == VF_NII_GZ || layout == VF_PAIR_GZ;
    if (single) {
        snprintf(load_name, 96, "%.60s.nii%s", base, gz ? ".gz" : "");
        uint8_t *all = malloc(hl + len);
        if (!all) return -1;
        memcpy(all, h, hl);
        if (len) memcpy(all + hl, data, len);
        int rc = vf_write_file(load_name, gz, all, hl + len);
        free(all);
        return rc;
    }
    char img[96];
    snprintf(load_name, 96, "%.60s.hdr%s", base, gz ? ".gz" : "");
    snprintf(img, sizeof img, "%.60s.img%s", base, gz ? ".gz" : "");
    if (vf_write_file(load_name, gz, h, hl) != 0) return -1;
    return vf_write_file(img, gz, data, len);
}

/* s under header h (vf_nifti_hdr_of(s, ...), perhaps changed: scaling, more dims) in the byte
 * order given. Returns 0 or -1. */
static inline int vf_nifti(const char *base, int layout, const vf_nifti_hdr *h, const vf_samples *s,
                           int big, char load_name[96]) {
    size_t len;
    uint8_t *bytes = vf_file_bytes(s, big, &len);
    if (!bytes) return -1;
    int rc = vf_nifti_write(base, layout, h, big, bytes, len, load_name);
    free(bytes);
    return rc;
}

/* ---- raw: the samples alone, after `offset` junk bytes ---- */

static inline int vf_raw(const char *name, const vf_samples *s, int big, size_t offset) {
    size_t len;
    uint8_t *bytes = vf_file_bytes(s, big, &len);
    uint8_t *junk = calloc(offset ? offset : 1, 1);
    int rc = bytes && junk ? 0 : -1;
    if (rc == 0) memset(junk, 0xa5, offset);
    if (rc == 0) rc = write_bytes(name, "wb", junk, offset);
    if (rc == 0) rc = write_bytes(name, "ab", bytes, len);
    free(junk);
    free(bytes);
    return rc;
}

/* ---- checks (check.h) ---- */

/* A loaded volume against the values written: dims, spacing (within sp_tol; 0: exactly), the
 * type a load of file type t gives, finished, every sample (vf_loaded_value) and the range. */
static inline void vf_check_volume(const char *name, const vol *v, const int n[3],
                                   const double sp[3], double sp_tol, sio_type t,
                                   const double *vals) {
    CHECK(v->nx == n[0] && v->ny == n[1] && v->nz == n[2], "%s: dims %dx%dx%d, want %dx%dx%d", name,
          v->nx, v->ny, v->nz, n[0], n[1], n[2]);
    CHECK(fabs(v->sx - sp[0]) <= sp_tol && fabs(v->sy - sp[1]) <= sp_tol &&
              fabs(v->sz - sp[2]) <= sp_tol,
          "%s: spacing %.17g %.17g %.17g, want %.17g %.17g %.17g", name, v->sx, v->sy, v->sz, sp[0],
          sp[1], sp[2]);
    CHECK(v->type == vf_loaded_type(t), "%s: type %s, want %s (from %s)", name,
          vol_type_name(v->type), vol_type_name(vf_loaded_type(t)), sio_type_name(t));
    CHECK(v->bricks.min != NULL, "%s: not finished", name);
    if (v->nx != n[0] || v->ny != n[1] || v->nz != n[2]) return;
    size_t bad = 0, first = 0, count = (size_t)n[0] * n[1] * n[2];
    float vmin = INFINITY, vmax = -INFINITY;
    for (size_t i = 0; i < count; i++) {
        float want = vf_loaded_value(t, vals[i]);
        if (vol_at(v, i) != want && bad++ == 0) first = i;
        if (want < vmin) vmin = want;
        if (want > vmax) vmax = want;
    }
    CHECK(bad == 0, "%s: %zu samples differ, first #%zu: %.9g vs %.9g", name, bad, first,
          (double)vol_at(v, first), (double)vf_loaded_value(t, vals[first]));
    CHECK(v->vmin == vmin && v->vmax == vmax, "%s: range [%g, %g], want [%g, %g]", name, v->vmin,
          v->vmax, vmin, vmax);
}

/* Two volumes the same: type and dims, spacing exactly, every sample bit for bit, range, and
 * what vol_finish derives (brick grid, histogram: both finished, and from the same samples). */
static inline void vf_check_same(const char *what, const vol *got, const vol *want) {
    int shape = got->type == want->type && got->nx == want->nx && got->ny == want->ny &&
                got->nz == want->nz && got->bytes == want->bytes;
    CHECK(shape, "%s: %s %dx%dx%d, want %s %dx%dx%d", what, vol_type_name(got->type), got->nx,
          got->ny, got->nz, vol_type_name(want->type), want->nx, want->ny, want->nz);
    CHECK(got->sx == want->sx && got->sy == want->sy && got->sz == want->sz,
          "%s: spacing %.17g %.17g %.17g, want %.17g %.17g %.17g", what, got->sx, got->sy, got->sz,
          want->sx, want->sy, want->sz);
    CHECK(shape && memcmp(got->data, want->data, want->bytes) == 0, "%s: samples differ", what);
    CHECK(got->vmin == want->vmin && got->vmax == want->vmax,
          "%s: range [%.9g, %.9g], want "
          "[%.9g, %.9g]",
          what, got->vmin, got->vmax, want->vmin, want->vmax);
    size_t nb = (size_t)want->bricks.bx * want->bricks.by * want->bricks.bz;
    CHECK(shape && got->bricks.min && want->bricks.min && got->bricks.bx == want->bricks.bx &&
              got->bricks.by == want->bricks.by && got->bricks.bz == want->bricks.bz &&
              memcmp(got->bricks.min, want->bricks.min, nb * sizeof(float)) == 0 &&
              memcmp(got->bricks.max, want->bricks.max, nb * sizeof(float)) == 0,
          "%s: brick grids differ", what);
    CHECK(got->hist && want->hist &&
              memcmp(got->hist, want->hist, VOL_HIST_BINS * sizeof *want->hist) == 0,
          "%s: histograms differ", what);
}

/* ---- threads ---- */

typedef vol *(*vf_loader)(const char *path, vol_progress *prog, char err[256]);

typedef struct vf_thread_job {
    vf_loader load;
    const char *good, *bad, *bad_says;
    int n[3], rounds;
    int ok, failed_right; /* results */
} vf_thread_job;

static inline void *vf_load_many(void *arg) {
    vf_thread_job *j = arg;
    char good[256], bad[256], err[256];
    path_in(good, j->good);
    path_in(bad, j->bad);
    for (int i = 0; i < j->rounds; i++) {
        vol *v = j->load(good, NULL, err);
        if (v && v->nx == j->n[0] && v->ny == j->n[1] && v->nz == j->n[2]) j->ok++;
        vol_free(v);
        err[0] = '\0';
        v = j->load(bad, NULL, err);
        if (!v && strstr(err, j->bad) && strstr(err, j->bad_says)) j->failed_right++;
        vol_free(v);
    }
    return NULL;
}

/* Four threads, each loading tmpdir/good (n samples per axis) and tmpdir/bad (which must fail
 * with an error naming it and saying bad_says) `rounds` times: loads running at once must not
 * disturb each other, whatever global state the format's library keeps. */
static inline void vf_check_threads(vf_loader load, const char *good, const int n[3],
                                    const char *bad, const char *bad_says, int rounds) {
    pthread_t th[4];
    vf_thread_job jobs[4];
    int started = 0;
    for (int i = 0; i < 4; i++) {
        vf_thread_job j = {load, good, bad, bad_says, {n[0], n[1], n[2]}, rounds, 0, 0};
        jobs[i] = j;
    }
    for (int i = 0; i < 4; i++)
        if (pthread_create(&th[started], NULL, vf_load_many, &jobs[started]) == 0) started++;
    CHECK(started == 4, "started %d threads", started);
    for (int i = 0; i < started; i++) pthread_join(th[i], NULL);
    for (int i = 0; i < started; i++)
        CHECK(jobs[i].ok == rounds && jobs[i].failed_right == rounds,
              "thread %d: %d good, %d failed right of %d", i, jobs[i].ok, jobs[i].failed_right,
              rounds);
}

#endif
