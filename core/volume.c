/* volume.c - allocation, value range and the brick min/max grid of a volume.
 *
 * The brick grid is what empty-space skipping reads: brick (a, b, c) covers cells
 * [a*VOL_BRICK, (a+1)*VOL_BRICK) per axis, and its interval spans every sample those cells
 * touch (one sample more than the cells per axis), so it bounds the trilinear value anywhere in
 * the brick. */
#include "volume.h"

#include "histogram.h"
#include "progress.h"

#include <sys/mman.h>

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const type_names[] = {"u8", "u16", "i16", "f32"};

const char *vol_type_name(vol_type t) {
    return (unsigned)t < 4 ? type_names[t] : "?";
}

int vol_type_parse(const char *s, vol_type *out) {
    for (int i = 0; i < 4; i++)
        if (strcmp(s, type_names[i]) == 0) {
            *out = (vol_type)i;
            return 0;
        }
    return -1;
}

size_t vol_type_size(vol_type t) {
    switch (t) {
    case VOL_U8:
        return 1;
    case VOL_U16:
    case VOL_I16:
        return 2;
    default:
        return 4;
    }
}

/* A large sample buffer is asked to be backed by transparent huge pages: a loader then writes
 * it at several times the speed (a 2 MiB page is one fault where 4 KiB pages are 512), and the
 * renderers' random reads miss the TLB less. Only the 2 MiB-aligned interior of calloc's
 * mapping; where THP is off (or "never") this does nothing. */
static void advise_huge(void *p, size_t bytes) {
#ifdef MADV_HUGEPAGE
    const uintptr_t huge = (uintptr_t)2 << 20;
    if (bytes < 4 * huge) return;
    uintptr_t a = ((uintptr_t)p + huge - 1) & ~(huge - 1),
              end = ((uintptr_t)p + bytes) & ~(huge - 1);
    if (end > a) madvise((void *)a, end - a, MADV_HUGEPAGE);
#else
    (void)p, (void)bytes;
#endif
}

vol *vol_new(int nx, int ny, int nz, vol_type type, double sx, double sy, double sz,
             char err[256]) {
    if (nx < 2 || ny < 2 || nz < 2 || nx > VOL_MAX_DIM || ny > VOL_MAX_DIM || nz > VOL_MAX_DIM) {
        snprintf(err, 256, "dimensions %dx%dx%d: each must be in 2..%d", nx, ny, nz, VOL_MAX_DIM);
        return NULL;
    }
    if (!(isfinite(sx) && isfinite(sy) && isfinite(sz) && sx > 0 && sy > 0 && sz > 0)) {
        snprintf(err, 256, "spacing %g %g %g: each must be finite and > 0", sx, sy, sz);
        return NULL;
    }
    if ((unsigned)type > VOL_F32) {
        snprintf(err, 256, "unknown sample type %d", (int)type);
        return NULL;
    }
    /* Each factor is <= 2^14, so the product of two fits; check the third against the cap. */
    size_t n = (size_t)nx * (size_t)ny;
    if ((size_t)nz > VOL_MAX_SAMPLES / n) {
        snprintf(err, 256, "dimensions %dx%dx%d: more than %zu samples", nx, ny, nz,
                 (size_t)VOL_MAX_SAMPLES);
        return NULL;
    }
    n *= (size_t)nz;
    vol *v = calloc(1, sizeof *v);
    if (!v) goto oom;
    v->nx = nx, v->ny = ny, v->nz = nz;
    v->sx = sx, v->sy = sy, v->sz = sz;
    v->orient.m[0][0] = sx, v->orient.m[1][1] = sy, v->orient.m[2][2] = sz;
    v->type = type;
    v->bytes = n * vol_type_size(type);
    v->data = calloc(n, vol_type_size(type));
    if (!v->data) {
        free(v);
        goto oom;
    }
    advise_huge(v->data, v->bytes);
    return v;
oom:
    snprintf(err, 256, "out of memory for a %dx%dx%d %s volume", nx, ny, nz, vol_type_name(type));
    return NULL;
}

void vol_free(vol *v) {
    if (!v) return;
    free(v->data);
    free(v->bricks.min);
    free(v->bricks.max);
    free(v->hist);
    free(v);
}

void vol_extent(const vol *v, double ext[3]) {
    ext[0] = (v->nx - 1) * v->sx;
    ext[1] = (v->ny - 1) * v->sy;
    ext[2] = (v->nz - 1) * v->sz;
}

int vol_orient_set(vol *v, const double m[3][3], const double origin[3], int known, char err[256]) {
    double len[3];
    for (int c = 0; c < 3; c++) {
        double ss = 0;
        for (int r = 0; r < 3; r++) {
            if (!isfinite(m[r][c])) {
                snprintf(err, 256, "orientation: axis %d direction is not finite", c);
                return -1;
            }
            ss += m[r][c] * m[r][c];
        }
        if (!isfinite(origin[c])) {
            snprintf(err, 256, "orientation: origin is not finite");
            return -1;
        }
        len[c] = sqrt(ss);
        if (!(len[c] > 0) || !isfinite(len[c])) {
            snprintf(err, 256, "orientation: axis %d has a step of length %g", c, len[c]);
            return -1;
        }
    }
    double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                 m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                 m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if (!(fabs(det) > 1e-6 * len[0] * len[1] * len[2])) {
        snprintf(err, 256,
                 "orientation: the index axes' directions are (nearly) dependent (determinant "
                 "%g): not a 3-D grid",
                 det);
        return -1;
    }
    /* + 0.0 turns a -0 (a flipped zero) into 0, so that the matrix reads as it should. */
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) v->orient.m[r][c] = m[r][c] + 0.0;
        v->orient.origin[r] = origin[r] + 0.0;
    }
    v->orient.known = known != 0;
    v->sx = len[0], v->sy = len[1], v->sz = len[2];
    int plain = origin[0] == 0 && origin[1] == 0 && origin[2] == 0;
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            if (m[r][c] != (r == c ? len[c] : 0)) plain = 0;
    v->orient.placed = !plain;
    return 0;
}

void vol_orient_respace(vol *v, const double s[3]) {
    double old[3] = {v->sx, v->sy, v->sz};
    for (int c = 0; c < 3; c++)
        for (int r = 0; r < 3; r++)
            v->orient.m[r][c] =
                r == c && !v->orient.placed ? s[c] : v->orient.m[r][c] / old[c] * s[c];
    v->sx = s[0], v->sy = s[1], v->sz = s[2];
}

void vol_world_box(const vol *v, double lo[3], double hi[3]) {
    const vol_orient *o = &v->orient;
    int n[3] = {v->nx - 1, v->ny - 1, v->nz - 1};
    for (int r = 0; r < 3; r++) lo[r] = hi[r] = o->origin[r];
    /* Each coordinate is origin + a sum over axes of a step times 0 or n: its extremes take
     * each axis' term at its own extreme. */
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            double t = o->m[r][c] * n[c];
            if (t < 0)
                lo[r] += t;
            else
                hi[r] += t;
        }
}

void vol_orient_code(const vol *v, char code[4]) {
    code[0] = '\0';
    if (!v->orient.known) return;
    static const char pos[3] = {'L', 'P', 'S'}, neg[3] = {'R', 'A', 'I'};
    int used[3] = {0, 0, 0}, world[3] = {-1, -1, -1};
    /* Greedy on the largest direction cosine first, so that two index axes never take one
     * patient axis (an oblique grid at 45 degrees). */
    for (int round = 0; round < 3; round++) {
        double best = -1;
        int bc = -1, br = -1;
        for (int c = 0; c < 3; c++) {
            if (world[c] >= 0) continue;
            double len =
                sqrt(v->orient.m[0][c] * v->orient.m[0][c] + v->orient.m[1][c] * v->orient.m[1][c] +
                     v->orient.m[2][c] * v->orient.m[2][c]);
            for (int r = 0; r < 3; r++) {
                double a = fabs(v->orient.m[r][c]) / len;
                if (!used[r] && a > best) best = a, bc = c, br = r;
            }
        }
        world[bc] = br;
        used[br] = 1;
    }
    for (int c = 0; c < 3; c++)
        code[c] = v->orient.m[world[c]][c] >= 0 ? pos[world[c]] : neg[world[c]];
    code[3] = '\0';
}

void vol_warn(vol *v, const char *fmt, ...) {
    if (v->nwarn == VOL_WARN_MAX) {
        v->nwarn_dropped++;
        snprintf(v->warn[VOL_WARN_MAX - 1], VOL_WARN_LEN, "(%d more warnings not shown)",
                 v->nwarn_dropped + 1);
        return;
    }
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(v->warn[v->nwarn++], VOL_WARN_LEN, fmt, ap);
    va_end(ap);
}

/* Min and max of each brick column's samples in one row (samples i0..i1 inclusive of column
 * a, i0 = 4a: a sample on a column boundary belongs to both), typed so that the loop is a
 * plain compare per sample. Floats are also checked for NaN and infinities (integers cannot
 * hold them): returns the first bad sample's x, or -1. */
#define ROW_MINMAX(T, FLOAT)                                                                       \
    do {                                                                                           \
        const T *p = (const T *)v->data + idx;                                                     \
        for (int a = 0; a < bx; a++) {                                                             \
            int i0 = a * VOL_BRICK, i1 = i0 + VOL_BRICK;                                           \
            if (i1 > cx) i1 = cx;                                                                  \
            T mn = p[i0], mx = p[i0];                                                              \
            for (int i = i0; i <= i1; i++) {                                                       \
                T s = p[i];                                                                        \
                if (FLOAT && !isfinite((float)s)) return i;                                        \
                mn = s < mn ? s : mn;                                                              \
                mx = s > mx ? s : mx;                                                              \
            }                                                                                      \
            rmn[a] = (float)mn, rmx[a] = (float)mx;                                                \
        }                                                                                          \
    } while (0)

static int row_minmax(const vol *v, size_t idx, int bx, int cx, float *rmn, float *rmx) {
    switch (v->type) {
    case VOL_U8:
        ROW_MINMAX(uint8_t, 0);
        break;
    case VOL_U16:
        ROW_MINMAX(uint16_t, 0);
        break;
    case VOL_I16:
        ROW_MINMAX(int16_t, 0);
        break;
    default:
        ROW_MINMAX(float, 1);
        break;
    }
    return -1;
}

int vol_finish(vol *v, char err[256]) {
    return vol_finish_watch(v, NULL, err);
}

/* One pass over the samples in memory order: each row's per-brick-column min and max (above)
 * go into the brick rows of the slice it belongs to (one, or two on a brick boundary), and each
 * slice's into the brick slabs it belongs to (likewise); then the histogram's pass, counted as
 * the second half of the scan. */
int vol_finish_watch(vol *v, vol_progress *prog, char err[256]) {
    if (prog) atomic_store(&prog->fin_total, (uint64_t)v->bytes); /* what a loader guessed, exact */
    uint64_t slab = (uint64_t)v->nx * (uint64_t)v->ny * vol_type_size(v->type), told = 0;
    int cx = v->nx - 1, cy = v->ny - 1, cz = v->nz - 1; /* cells per axis */
    vol_bricks *b = &v->bricks;
    b->bx = (cx + VOL_BRICK - 1) / VOL_BRICK;
    b->by = (cy + VOL_BRICK - 1) / VOL_BRICK;
    b->bz = (cz + VOL_BRICK - 1) / VOL_BRICK;
    size_t nb = (size_t)b->bx * b->by * b->bz, plane = (size_t)b->bx * b->by;
    free(b->min);
    free(b->max);
    b->min = malloc(nb * sizeof(float));
    b->max = malloc(nb * sizeof(float));
    /* Per row: the columns' min/max; per slice: its brick rows'. */
    float *rmn = malloc((size_t)b->bx * 2 * sizeof(float)), *rmx = rmn ? rmn + b->bx : NULL;
    float *smn = malloc(plane * 2 * sizeof(float)), *smx = smn ? smn + plane : NULL;
    if (!b->min || !b->max || !rmn || !smn) {
        free(rmn);
        free(smn);
        snprintf(err, 256, "out of memory for %zu bricks", nb);
        return -1;
    }
    for (size_t i = 0; i < nb; i++) b->min[i] = INFINITY, b->max[i] = -INFINITY;
    float vmin = INFINITY, vmax = -INFINITY;
    size_t idx = 0;
    int bx = b->bx, rc = 0;
    for (int k = 0; k < v->nz && rc == 0; k++) {
        for (size_t i = 0; i < plane; i++) smn[i] = INFINITY, smx[i] = -INFINITY;
        for (int j = 0; j < v->ny; j++, idx += (size_t)v->nx) {
            int bad = row_minmax(v, idx, bx, cx, rmn, rmx);
            if (bad >= 0) {
                snprintf(err, 256, "sample (%d, %d, %d) is not a finite number", bad, j, k);
                rc = -1;
                break;
            }
            /* A sample on a brick boundary plane belongs to the bricks on both sides. */
            int bj0 = j / VOL_BRICK, bj1 = (j > 0 && j % VOL_BRICK == 0) ? bj0 - 1 : bj0;
            if (bj0 >= b->by) bj0 = b->by - 1;
            for (int bj = bj1; bj <= bj0; bj++) {
                float *mn = smn + (size_t)bj * bx, *mx = smx + (size_t)bj * bx;
                for (int a = 0; a < bx; a++) {
                    mn[a] = rmn[a] < mn[a] ? rmn[a] : mn[a];
                    mx[a] = rmx[a] > mx[a] ? rmx[a] : mx[a];
                }
            }
        }
        if (rc) break;
        int bk0 = k / VOL_BRICK, bk1 = (k > 0 && k % VOL_BRICK == 0) ? bk0 - 1 : bk0;
        if (bk0 >= b->bz) bk0 = b->bz - 1;
        for (int bk = bk1; bk <= bk0; bk++) {
            float *mn = b->min + (size_t)bk * plane, *mx = b->max + (size_t)bk * plane;
            for (size_t i = 0; i < plane; i++) {
                mn[i] = smn[i] < mn[i] ? smn[i] : mn[i];
                mx[i] = smx[i] > mx[i] ? smx[i] : mx[i];
            }
        }
        for (size_t i = 0; i < plane; i++) {
            vmin = smn[i] < vmin ? smn[i] : vmin;
            vmax = smx[i] > vmax ? smx[i] : vmax;
        }
        /* Half of each slice's bytes for this pass, half for the histogram's. */
        uint64_t now = (uint64_t)(k + 1) * slab / 2;
        vol_progress_finished(prog, now - told);
        told = now;
    }
    free(rmn);
    free(smn);
    if (rc) return -1;
    v->vmin = vmin;
    v->vmax = vmax;
    free(v->hist);
    if (!(v->hist = malloc(VOL_HIST_BINS * sizeof *v->hist))) {
        snprintf(err, 256, "out of memory for the histogram");
        return -1;
    }
    vol_histogram(v, v->hist, VOL_HIST_BINS);
    vol_progress_finished(prog, v->bytes - told);
    return 0;
}
