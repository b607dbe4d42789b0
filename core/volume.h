/* volume.h - an immutable regular 3D grid of scalar samples, and what is derived from it.
 *
 * A volume is built once (by a loader or a phantom generator), finished with vol_finish(), and
 * from then on only read: any number of threads may read one volume at once without locks.
 * Conventions (DESIGN.md "World space"): sample (i, j, k) sits at (i*sx, j*sy, k*sz), x fastest
 * in memory; the box is [0,(nx-1)sx] x [0,(ny-1)sy] x [0,(nz-1)sz]; between samples the value is
 * the trilinear interpolant of the cell's 8 corners. Values are in data units.
 *
 * Patient space (vol_orient): each volume also carries where its samples sit in the world of its
 * file - for medical formats the patient, in DICOM's patient coordinate system "LPS" (x toward
 * the patient's left, y posterior, z superior, millimetres): p = origin + m (i, j, k). The
 * renderer keeps the grid regular and casts rays in the space above; the camera is set up in the
 * world and maps each ray through the inverse (camera.h). Column a of m is the step of index axis
 * a, so its length is that axis' spacing (vol_orient_set keeps the two in step). A volume whose
 * file says nothing has m = diag(sx, sy, sz), origin 0 and known = 0: its world is the space
 * above, and it renders exactly as it did before volumes had orientations.
 *
 * Warnings (vol_warn): what a loader accepted but a user should know (slice positions that
 * jitter, a resampled series, MONOCHROME1 inverted, ...), reported with the volume.
 *
 * Memory: vol_new() returns a volume the caller owns and frees with vol_free() (NULL safe). The
 * sample buffer and the brick grid belong to the volume. */
#ifndef COHRAY_VOLUME_H
#define COHRAY_VOLUME_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum { VOL_U8 = 0, VOL_U16, VOL_I16, VOL_F32 } vol_type;

/* Largest accepted extent per axis and total sample count (guards allocations made from
 * user-given dimensions). */
#define VOL_MAX_DIM     16384
#define VOL_MAX_SAMPLES ((size_t)1 << 32)

/* Bricks: the cells are grouped into blocks of VOL_BRICK^3 cells; each brick stores the min and
 * max over the samples its cells touch (so a brick's interval bounds every trilinear value in
 * it). Built by vol_finish(). */
#define VOL_BRICK 4

/* vol_finish also counts the samples into this many equal-width bins over [vmin, vmax]
 * (histogram.h); coarser histograms sum runs of them (vol_hist_rebin). */
#define VOL_HIST_BINS 4096

typedef struct vol_bricks {
    int bx, by, bz;   /* brick counts per axis */
    float *min, *max; /* bx*by*bz each, x fastest */
} vol_bricks;

/* Where the samples sit in the world (see the file comment). */
typedef struct vol_orient {
    int known;      /* 1: the file named patient axes (the world is patient space, LPS); 0: not */
    int placed;     /* 1: m or origin differ from the plain spacing transform */
    double m[3][3]; /* world <- index: p = origin + m (i, j, k); m[row][col], column = index axis */
    double origin[3]; /* world position of sample (0, 0, 0) */
} vol_orient;

#define VOL_WARN_MAX 8   /* warnings kept per volume (the last says when more were dropped) */
#define VOL_WARN_LEN 240 /* bytes per warning, NUL included */

typedef struct vol {
    int nx, ny, nz;    /* samples per axis, each >= 2 */
    double sx, sy, sz; /* spacing, world units, each > 0 and finite */
    vol_type type;
    void *data;        /* nx*ny*nz samples of `type`, x fastest */
    size_t bytes;      /* size of data */
    float vmin, vmax;  /* value range, set by vol_finish() */
    vol_bricks bricks; /* set by vol_finish() */
    uint64_t *hist;    /* VOL_HIST_BINS counts (histogram.h), set by vol_finish() */
    vol_orient orient; /* world placement; vol_new sets the plain spacing transform */
    int nwarn;         /* warnings in warn[] (at most VOL_WARN_MAX) */
    int nwarn_dropped; /* warnings that did not fit */
    char warn[VOL_WARN_MAX][VOL_WARN_LEN];
} vol;

/* Allocates a volume with zeroed samples. Fails (returns NULL, fills err) on dims < 2 or
 * > VOL_MAX_DIM, a sample count over VOL_MAX_SAMPLES, bad spacing or out of memory. */
vol *vol_new(int nx, int ny, int nz, vol_type type, double sx, double sy, double sz, char err[256]);
void vol_free(vol *v);

/* Computes the value range, the brick grid and the histogram. Call once after the samples are
 * written.
 * Returns 0, or -1 (err filled) when out of memory or a sample is NaN/infinite. */
int vol_finish(vol *v, char err[256]);
/* The same, counting the sample bytes scanned in prog's fin_done (and setting fin_total to the
 * volume's bytes when it is not set yet); prog may be NULL. */
struct vol_progress;
int vol_finish_watch(vol *v, struct vol_progress *prog, char err[256]);

const char *vol_type_name(vol_type t);            /* "u8", "u16", "i16", "f32" */
int vol_type_parse(const char *s, vol_type *out); /* 0 on success, -1 if unknown */
size_t vol_type_size(vol_type t);

/* Runs M(T) with T the C type of samples of type t (float for VOL_F32): the one switch for code
 * written once per sample type as a macro (a cell's corners, the corner gradients, the
 * histogram's counts), so that the type is decided once per call, not per sample. */
#define VOL_BY_TYPE(t, M)                                                                          \
    do {                                                                                           \
        switch (t) {                                                                               \
        case VOL_U8:                                                                               \
            M(uint8_t);                                                                            \
            break;                                                                                 \
        case VOL_U16:                                                                              \
            M(uint16_t);                                                                           \
            break;                                                                                 \
        case VOL_I16:                                                                              \
            M(int16_t);                                                                            \
            break;                                                                                 \
        default:                                                                                   \
            M(float);                                                                              \
            break;                                                                                 \
        }                                                                                          \
    } while (0)

/* Value of one sample (no bounds check: callers pass valid indices). */
static inline float vol_at(const vol *v, size_t idx) {
    switch (v->type) {
    case VOL_U8:
        return (float)((const uint8_t *)v->data)[idx];
    case VOL_U16:
        return (float)((const uint16_t *)v->data)[idx];
    case VOL_I16:
        return (float)((const int16_t *)v->data)[idx];
    default:
        return ((const float *)v->data)[idx];
    }
}

/* Sets one sample of a volume not finished yet to x, converted as C converts to its type (the
 * caller keeps x in the type's range). For generators and tests. */
static inline void vol_set(vol *v, size_t idx, double x) {
    switch (v->type) {
    case VOL_U8:
        ((uint8_t *)v->data)[idx] = (uint8_t)x;
        break;
    case VOL_U16:
        ((uint16_t *)v->data)[idx] = (uint16_t)x;
        break;
    case VOL_I16:
        ((int16_t *)v->data)[idx] = (int16_t)x;
        break;
    default:
        ((float *)v->data)[idx] = (float)x;
        break;
    }
}

static inline size_t vol_index(const vol *v, int i, int j, int k) {
    return ((size_t)k * (size_t)v->ny + (size_t)j) * (size_t)v->nx + (size_t)i;
}

/* The 8 corner values of cell (i, j, k), 0 <= i < nx-1 etc., in the order c[x + 2y + 4z].
 * Inline, and one switch per cell, not per sample: the MIP's and the isosurface's cell walks
 * take it once per cell. */
#define VOL_CORNERS(T)                                                                             \
    do {                                                                                           \
        const T *p = (const T *)v->data + b;                                                       \
        c[0] = (float)p[0], c[1] = (float)p[1];                                                    \
        c[2] = (float)p[sy], c[3] = (float)p[sy + 1];                                              \
        c[4] = (float)p[sz], c[5] = (float)p[sz + 1];                                              \
        c[6] = (float)p[sz + sy], c[7] = (float)p[sz + sy + 1];                                    \
    } while (0)
static inline void vol_cell_corners(const vol *v, int i, int j, int k, float c[8]) {
    size_t sy = (size_t)v->nx, sz = (size_t)v->nx * (size_t)v->ny;
    size_t b = vol_index(v, i, j, k);
    VOL_BY_TYPE(v->type, VOL_CORNERS);
}
#undef VOL_CORNERS

/* Box extent in world units: (n-1)*s per axis. */
void vol_extent(const vol *v, double ext[3]);

/* Sets v's placement: m (world <- index, columns the index axes' steps) and origin, `known` as in
 * vol_orient; the spacing becomes the columns' lengths (the caller made the volume with them
 * already, or this changes them: only spacing places samples in the renderer's space). Refused
 * (-1, err filled, v unchanged): a value not finite, a column of length 0, or columns that are
 * (nearly) dependent (|det| below 1e-6 of the product of the lengths: a flat grid). */
int vol_orient_set(vol *v, const double m[3][3], const double origin[3], int known, char err[256]);

/* Scales the index axes' steps to new spacing s (the config's "spacing" replacing a file's),
 * keeping their directions and the origin. */
void vol_orient_respace(vol *v, const double s[3]);

/* The world box of the volume: the bounding box of its 8 corners (lo <= hi per axis). */
void vol_world_box(const vol *v, double lo[3], double hi[3]);

/* The nearest axis code of a volume with known patient axes: per index axis the letter of the
 * patient direction it points toward most (L/R, P/A, S/I; no letter twice), e.g. "LPS" for a
 * DICOM axial series, "RAS" for a NIfTI in the usual orientation. "" when not known. */
void vol_orient_code(const vol *v, char code[4]);

/* Appends a warning (printf format). Beyond VOL_WARN_MAX the last one says how many more came. */
void vol_warn(vol *v, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#ifdef __cplusplus
}
#endif
#endif
