/* classes.c - cell and brick classes under one set of boundaries (see classes.h). */
#include "classes.h"

#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { ST_EMPTY = 0, ST_FILLING = 1, ST_READY = 2 };

static unsigned long long material_mask(const mat_set *ms) {
    unsigned long long m = 0;
    for (int k = 0; k <= ms->nb; k++)
        if (ms->slot_mat[k] != MAT_GAP) m |= 1ull << k;
    return m;
}

int cls_matches(const cls_table *c, const vol *v, const mat_set *ms) {
    if (!c || c->v != v || c->nb != ms->nb || c->material_slots != material_mask(ms)) return 0;
    for (int k = 0; k < ms->nb; k++)
        if (c->bd[k] != ms->bd[k]) return 0;
    return 1;
}

static int slot_f(const cls_table *c, float v) {
    int k = 0;
    while (k < c->nb && c->b[k] < v) k++;
    return k;
}

/* A brick's kind for the distances: its material slot, one kind for every blank slot, and mixed
 * bricks a kind of their own (distance 0). */
#define KIND_BLANK 0xFE
static unsigned char kind_of(const cls_table *c, unsigned char cls) {
    if (cls == CLS_MIXED) return CLS_MIXED;
    return (c->material_slots >> cls & 1) ? cls : KIND_BLANK;
}

/* The Chebyshev distance from each brick that is not mixed to the nearest brick of another kind,
 * capped at 255: two raster passes over the 26-neighbourhood, where a neighbour of the same
 * kind offers its distance + 1 and one of another kind offers 1. Exact: every brick closer to b
 * than its nearest brick of another kind is of b's kind, so the shortest chessboard paths stay
 * in b's region and the passes find them as they find them in open space. A pass looks at the
 * 13 neighbours it has already visited; a brick off the grid's border reaches them by fixed
 * index offsets, with no bounds to test. The passes run serially in cls_new, before the first
 * frame of a new material set (every step of a transfer-function drag) can start: on the CT,
 * cls_new took 73 M instructions with the tests and 31 M without (callgrind), 3.8 and 2.2 ms
 * at best over 120 calls. Four running minima instead of one chain were slower. */
#define NEIGH 13
static void distances(cls_table *c) {
    int bx = c->bx, by = c->by, bz = c->bz;
    unsigned char *d = c->dist;
    size_t nb = (size_t)bx * by * bz;
    unsigned char *kind = malloc(nb);
    if (!kind) { /* no leaps: every distance 1 is always safe */
        for (size_t i = 0; i < nb; i++) d[i] = c->brick[i] == CLS_MIXED ? 0 : 1;
        return;
    }
    for (size_t i = 0; i < nb; i++) {
        kind[i] = kind_of(c, c->brick[i]);
        d[i] = kind[i] == CLS_MIXED ? 0 : 255;
    }
    /* The forward pass's 13 neighbours (the backward pass's are their mirror images). */
    int nd[NEIGH][3], n = 0;
    long off[NEIGH];
    for (int dk = -1; dk <= 0; dk++)
        for (int dj = -1; dj <= 1; dj++)
            for (int di = -1; di <= 1; di++) {
                if (dk == 0 && (dj > 0 || (dj == 0 && di >= 0))) continue;
                nd[n][0] = di, nd[n][1] = dj, nd[n][2] = dk;
                off[n++] = ((long)dk * by + dj) * bx + di;
            }
    for (int pass = 0; pass < 2; pass++) {
        int s = pass ? -1 : 1;
        for (int kk = 0; kk < bz; kk++) {
            int k = pass ? bz - 1 - kk : kk;
            for (int jj = 0; jj < by; jj++) {
                int j = pass ? by - 1 - jj : jj;
                /* All 13 neighbours on the grid: j and i off the border, k past the first layer
                 * of the pass. */
                int inner_jk = j >= 1 && j <= by - 2 && (pass ? k <= bz - 2 : k >= 1);
                for (int ii = 0; ii < bx; ii++) {
                    int i = pass ? bx - 1 - ii : ii;
                    size_t idx = ((size_t)k * by + j) * bx + i;
                    int best = d[idx];
                    if (best <= 1) continue;
                    unsigned char kd = kind[idx];
                    if (inner_jk && i >= 1 && i <= bx - 2) {
                        for (int m = 0; m < NEIGH; m++) {
                            size_t q = idx + (size_t)(s * off[m]);
                            int v = kind[q] == kd ? d[q] + 1 : 1;
                            best = v < best ? v : best;
                        }
                    } else {
                        for (int m = 0; m < NEIGH; m++) {
                            int ni = i + s * nd[m][0], nj = j + s * nd[m][1], nk = k + s * nd[m][2];
                            if (ni < 0 || nj < 0 || nk < 0 || ni >= bx || nj >= by || nk >= bz)
                                continue;
                            size_t q = ((size_t)nk * by + nj) * bx + ni;
                            int v = kind[q] == kd ? d[q] + 1 : 1;
                            best = v < best ? v : best;
                        }
                    }
                    d[idx] = (unsigned char)best;
                }
            }
        }
    }
    free(kind);
}

/* The bricks that are not blank but touch a blank one (any of their 26 neighbours) or the grid's
 * border, into c->edge: a ray's first brick that is not blank, and its last, are among them (it
 * enters the first from a blank brick, through a face, an edge or a corner, or from outside;
 * likewise it leaves the last). The blank bricks are dilated by one along x, then y, then z (byte
 * loops the compiler vectorises), and the edge is what the dilation reaches of the rest. Counted
 * first, so that the list takes no more than it holds. Returns -1 when out of memory. */
static int edge_bricks(cls_table *c) {
    int bx = c->bx, by = c->by, bz = c->bz;
    size_t nb = (size_t)bx * by * bz, sy = (size_t)bx, sz = (size_t)bx * by;
    unsigned char *blank = malloc(nb), *a = malloc(nb), *t = malloc(nb);
    if (!blank || !a || !t) {
        free(blank), free(a), free(t);
        return -1;
    }
    for (size_t i = 0; i < nb; i++) blank[i] = kind_of(c, c->brick[i]) == KIND_BLANK;
    /* Along x (a row's ends apart, so that the inner loop has no tests), then y, then z. */
    for (size_t r = 0; r < nb; r += sy) {
        const unsigned char *b = blank + r;
        unsigned char *o = t + r;
        o[0] = b[0] | (bx > 1 ? b[1] : 0);
        for (int i = 1; i + 1 < bx; i++) o[i] = b[i - 1] | b[i] | b[i + 1];
        if (bx > 1) o[bx - 1] = b[bx - 2] | b[bx - 1];
    }
    for (int k = 0; k < bz; k++)
        for (int j = 0; j < by; j++) {
            const unsigned char *m = t + k * sz + j * sy, *lo = j > 0 ? m - sy : m;
            const unsigned char *hi = j + 1 < by ? m + sy : m;
            unsigned char *o = a + k * sz + j * sy;
            for (int i = 0; i < bx; i++) o[i] = lo[i] | m[i] | hi[i];
        }
    for (int k = 0; k < bz; k++) {
        const unsigned char *m = a + k * sz, *lo = k > 0 ? m - sz : m;
        const unsigned char *hi = k + 1 < bz ? m + sz : m;
        unsigned char *o = t + k * sz;
        for (size_t q = 0; q < sz; q++) o[q] = lo[q] | m[q] | hi[q];
    }
    /* t: a blank brick within one; the grid's border counts as blank beyond it. */
    for (int k = 0; k < bz; k++)
        for (int j = 0; j < by; j++) {
            unsigned char *o = t + k * sz + j * sy;
            if (k == 0 || j == 0 || k == bz - 1 || j == by - 1) {
                memset(o, 1, (size_t)bx);
            } else {
                o[0] = o[bx - 1] = 1;
            }
        }
    size_t n = 0;
    for (size_t q = 0; q < nb; q++) n += !blank[q] && t[q];
    c->edge = malloc((n ? n : 1) * sizeof *c->edge);
    if (c->edge)
        for (size_t q = 0; q < nb; q++)
            if (!blank[q] && t[q]) c->edge[c->nedge++] = (uint32_t)q;
    free(blank), free(a), free(t);
    if (!c->edge) return -1;
    c->bytes += n * sizeof *c->edge;
    return 0;
}

cls_table *cls_new(const vol *v, const mat_set *ms, char err[256]) {
    cls_table *c = calloc(1, sizeof *c);
    if (!c) goto oom;
    c->v = v;
    c->nb = ms->nb;
    memcpy(c->bd, ms->bd, sizeof c->bd);
    memcpy(c->b, ms->b, sizeof c->b);
    c->material_slots = material_mask(ms);
    c->bx = v->bricks.bx, c->by = v->bricks.by, c->bz = v->bricks.bz;
    size_t nb = (size_t)c->bx * c->by * c->bz; /* <= samples: no overflow */
    c->brick = malloc(nb);
    c->dist = malloc(nb);
    c->state = calloc(nb, sizeof *c->state);
    c->cell = malloc(nb * CLS_CELLS);
    if (!c->brick || !c->dist || !c->state || !c->cell) goto oom;
    c->bytes = sizeof *c + nb * (2 + sizeof *c->state + CLS_CELLS);
    if (v->type != VOL_F32) {
        /* Only the range the samples span (a CT's 4000 values, not 65536). */
        int off = (int)v->vmin, n = (int)v->vmax - off + 1;
        c->slot_lo = off;
        if (!(c->slot_of = malloc((size_t)n))) goto oom;
        for (int i = 0; i < n; i++) c->slot_of[i] = (unsigned char)mat_slot(ms, (float)(i + off));
        c->bytes += (size_t)n;
    }
    for (int k = 0; k < 3; k++) c->occ_lo[k] = 1e300, c->occ_hi[k] = -1e300;
    double sp[3] = {v->sx, v->sy, v->sz};
    int ncell[3] = {v->nx - 1, v->ny - 1, v->nz - 1};
    size_t bi = 0;
    for (int k = 0; k < c->bz; k++)
        for (int j = 0; j < c->by; j++)
            for (int i = 0; i < c->bx; i++, bi++) {
                int s0 = mat_slot(ms, v->bricks.min[bi]), s1 = mat_slot(ms, v->bricks.max[bi]);
                c->brick[bi] = s0 == s1 ? (unsigned char)s0 : CLS_MIXED;
                if (s0 == s1 && ms->slot_mat[s0] == MAT_GAP) continue; /* blank */
                int b[3] = {i, j, k};
                for (int a = 0; a < 3; a++) {
                    int lo = b[a] * VOL_BRICK, hi = lo + VOL_BRICK;
                    if (hi > ncell[a]) hi = ncell[a];
                    if (lo * sp[a] < c->occ_lo[a]) c->occ_lo[a] = lo * sp[a];
                    if (hi * sp[a] > c->occ_hi[a]) c->occ_hi[a] = hi * sp[a];
                }
            }
    distances(c);
    if (edge_bricks(c)) goto oom;
    return c;
oom:
    cls_free(c);
    snprintf(err, 256, "out of memory for the cell classes of a %dx%dx%d volume", v->nx, v->ny,
             v->nz);
    return NULL;
}

void cls_free(cls_table *c) {
    if (!c) return;
    free(c->brick);
    free(c->dist);
    free(c->state);
    free(c->cell);
    free(c->slot_of);
    free(c->edge);
    free(c);
}

/* The class of every cell of brick bi into out[cls_cell_index]: the slots of each cell's min and
 * max corner, which, the slot being monotone in the value, are the least and the greatest of
 * its corners' slots. So each of the brick's (VOL_BRICK + 1)^3 samples is given its slot once
 * (an edge brick's missing samples repeat the last; integer samples through the table, floats
 * through the float boundaries), and the cells' least and greatest slots come from min and max
 * filters of width 2 along x, then y, then z over those bytes, flat over rows padded to RW
 * bytes: byte loops of fixed length that the compiler vectorises. 1.7x fewer instructions than
 * the same filters over the values with two lookups per cell (callgrind, the bricks the CT and
 * the MRI scenes of bench/scenes fill at 200^2: 52.7 M -> 31.0 M and 176 M -> 103 M), most of
 * what is left the samples' slots. */
#define NS    (VOL_BRICK + 1)
#define RW    8         /* a row of slots, padded */
#define PLANE (NS * RW) /* a plane of rows */
/* The filters' lengths, multiples of 16 (no scalar tail for the vectoriser), each covering what
 * the next one reads: the x filter's output up to PLANE * NS + 8 (read by y at +RW), y's up to
 * 4 * PLANE + PLANE (read by z at +PLANE). */
#define XN 224
#define YN 208
#define ZN (VOL_BRICK * PLANE)
#define FILL(T, SLOT)                                                                              \
    do {                                                                                           \
        const T *base = (const T *)v->data + i0;                                                   \
        unsigned char *o = sl;                                                                     \
        for (int k = 0; k < NS; k++)                                                               \
            for (int j = 0; j < NS; j++, o += RW) {                                                \
                const T *row = base + zoff[k] + yoff[j];                                           \
                if (in == VOL_BRICK) {                                                             \
                    unsigned char s0 = SLOT(row[0]), s1 = SLOT(row[1]), s2 = SLOT(row[2]);         \
                    unsigned char s3 = SLOT(row[3]), s4 = SLOT(row[4]);                            \
                    o[0] = s0, o[1] = s1, o[2] = s2, o[3] = s3, o[4] = s4;                         \
                } else                                                                             \
                    for (int i = 0; i < NS; i++) o[i] = (unsigned char)SLOT(row[i < in ? i : in]); \
            }                                                                                      \
    } while (0)
#define SLOT_INT(x) slot_of[(int)(x)-slot_lo]
#define SLOT_F32(x) slot_f(c, (x))

static void classify(const cls_table *c, size_t bi, unsigned char *out) {
    const vol *v = c->v;
    int bxi = (int)(bi % (size_t)c->bx), byi = (int)(bi / (size_t)c->bx % (size_t)c->by);
    int bzi = (int)(bi / ((size_t)c->bx * c->by));
    int i0 = bxi * VOL_BRICK, j0 = byi * VOL_BRICK, k0 = bzi * VOL_BRICK;
    /* The cells of this brick that exist (an edge brick has fewer). */
    int in = v->nx - 1 - i0 < VOL_BRICK ? v->nx - 1 - i0 : VOL_BRICK;
    int jn = v->ny - 1 - j0 < VOL_BRICK ? v->ny - 1 - j0 : VOL_BRICK;
    int kn = v->nz - 1 - k0 < VOL_BRICK ? v->nz - 1 - k0 : VOL_BRICK;
    /* In locals: a store of a byte may alias anything, and would have the table's pointer
     * reloaded for every sample. */
    const unsigned char *slot_of = c->slot_of;
    int slot_lo = c->slot_lo;
    unsigned char sl[XN + 16] = {0}, xl[XN], xh[XN], yl[YN], yh[YN], cl[ZN];
    size_t yoff[NS], zoff[NS]; /* the sample rows' offsets (an edge brick repeats the last) */
    for (int j = 0; j < NS; j++) yoff[j] = (size_t)(j0 + j < v->ny ? j0 + j : v->ny - 1) * v->nx;
    for (int k = 0; k < NS; k++)
        zoff[k] = (size_t)(k0 + k < v->nz ? k0 + k : v->nz - 1) * v->nx * v->ny;
    switch (v->type) {
    case VOL_U8:
        FILL(uint8_t, SLOT_INT);
        break;
    case VOL_U16:
        FILL(uint16_t, SLOT_INT);
        break;
    case VOL_I16:
        FILL(int16_t, SLOT_INT);
        break;
    default:
        FILL(float, SLOT_F32);
        break;
    }
    /* Byte p of a filter's output stands for the cell (or edge, or face) at p: garbage where a
     * row's padding takes part, which no cell reads. */
    for (int p = 0; p < XN; p++) {
        unsigned char a = sl[p], b = sl[p + 1];
        xl[p] = a < b ? a : b, xh[p] = a < b ? b : a;
    }
    for (int p = 0; p < YN; p++) {
        unsigned char a = xl[p], b = xl[p + RW], c2 = xh[p], d = xh[p + RW];
        yl[p] = a < b ? a : b, yh[p] = c2 < d ? d : c2;
    }
    for (int p = 0; p < ZN; p++) {
        unsigned char a = yl[p], b = yl[p + PLANE], c2 = yh[p], d = yh[p + PLANE];
        unsigned char mn = a < b ? a : b, mx = c2 < d ? d : c2;
        cl[p] = mn == mx ? mn : CLS_MIXED;
    }
    if (in == VOL_BRICK && jn == VOL_BRICK && kn == VOL_BRICK) {
        for (int k = 0; k < VOL_BRICK; k++)
            for (int j = 0; j < VOL_BRICK; j++)
                memcpy(out + (k * VOL_BRICK + j) * VOL_BRICK, cl + k * PLANE + j * RW, VOL_BRICK);
        return;
    }
    memset(out, CLS_MIXED, CLS_CELLS);
    for (int k = 0; k < kn; k++)
        for (int j = 0; j < jn; j++)
            memcpy(out + (k * VOL_BRICK + j) * VOL_BRICK, cl + k * PLANE + j * RW, (size_t)in);
}
#undef FILL
#undef SLOT_INT
#undef SLOT_F32
#undef NS
#undef RW
#undef PLANE
#undef XN
#undef YN
#undef ZN

const unsigned char *cls_fill_brick(cls_table *c, size_t bi, unsigned char tmp[CLS_CELLS]) {
    unsigned char expect = ST_EMPTY;
    if (atomic_compare_exchange_strong_explicit(&c->state[bi], &expect, ST_FILLING,
                                                memory_order_acquire, memory_order_acquire)) {
        classify(c, bi, c->cell + bi * CLS_CELLS);
        atomic_store_explicit(&c->state[bi], ST_READY, memory_order_release);
        return c->cell + bi * CLS_CELLS;
    }
    if (expect == ST_READY) return c->cell + bi * CLS_CELLS;
    classify(c, bi, tmp); /* another thread is filling it: do not wait */
    return tmp;
}

/* ---- cls_set ---- */

typedef struct set_item {
    cls_table *t;
    int refs;
    uint64_t used; /* LRU clock */
} set_item;

struct cls_set {
    pthread_mutex_t mu;
    const vol *v;
    set_item it[CLS_SET_MAX];
    int n;
    uint64_t clock;
    size_t bytes;
};

cls_set *cls_set_new(const vol *v) {
    cls_set *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    if (pthread_mutex_init(&s->mu, NULL) != 0) {
        free(s);
        return NULL;
    }
    s->v = v;
    return s;
}

void cls_set_free(cls_set *s) {
    if (!s) return;
    for (int i = 0; i < s->n; i++) cls_free(s->it[i].t);
    pthread_mutex_destroy(&s->mu);
    free(s);
}

/* Under s->mu: the item holding a table matching ms, or -1. */
static int set_find(cls_set *s, const mat_set *ms) {
    for (int i = 0; i < s->n; i++)
        if (cls_matches(s->it[i].t, s->v, ms)) return i;
    return -1;
}

/* Under s->mu: frees unreferenced tables, oldest first, while more than keep are unreferenced
 * (or, with keep < 0, while the set is full). Returns the bytes freed. */
static size_t set_trim(cls_set *s, int keep) {
    size_t freed = 0;
    for (;;) {
        int idle = 0, lru = -1;
        for (int i = 0; i < s->n; i++)
            if (s->it[i].refs == 0) {
                idle++;
                if (lru < 0 || s->it[i].used < s->it[lru].used) lru = i;
            }
        if (lru < 0 || (keep >= 0 ? idle <= keep : s->n < CLS_SET_MAX)) return freed;
        freed += cls_bytes(s->it[lru].t);
        s->bytes -= cls_bytes(s->it[lru].t);
        cls_free(s->it[lru].t);
        s->it[lru] = s->it[--s->n];
    }
}

cls_table *cls_set_acquire(cls_set *s, const mat_set *ms, size_t *added, size_t *freed,
                           char err[256]) {
    *added = *freed = 0;
    pthread_mutex_lock(&s->mu);
    int i = set_find(s, ms);
    if (i >= 0) {
        s->it[i].refs++;
        s->it[i].used = ++s->clock;
        cls_table *t = s->it[i].t;
        pthread_mutex_unlock(&s->mu);
        return t;
    }
    pthread_mutex_unlock(&s->mu);
    cls_table *t = cls_new(s->v, ms, err); /* milliseconds: not under the lock */
    if (!t) return NULL;
    pthread_mutex_lock(&s->mu);
    if ((i = set_find(s, ms)) >= 0) { /* another thread built it meanwhile */
        s->it[i].refs++;
        s->it[i].used = ++s->clock;
        cls_table *u = s->it[i].t;
        pthread_mutex_unlock(&s->mu);
        cls_free(t);
        return u;
    }
    *freed = set_trim(s, -1);
    if (s->n == CLS_SET_MAX) { /* every table in use */
        pthread_mutex_unlock(&s->mu);
        cls_free(t);
        snprintf(err, 256, "more than %d material sets in use on one volume at once", CLS_SET_MAX);
        return NULL;
    }
    s->it[s->n++] = (set_item){t, 1, ++s->clock};
    s->bytes += cls_bytes(t);
    pthread_mutex_unlock(&s->mu);
    *added = cls_bytes(t);
    return t;
}

size_t cls_set_release(cls_set *s, cls_table *t, int keep) {
    if (!s || !t) return 0;
    pthread_mutex_lock(&s->mu);
    for (int i = 0; i < s->n; i++)
        if (s->it[i].t == t) {
            if (s->it[i].refs > 0) s->it[i].refs--;
            s->it[i].used = ++s->clock;
            break;
        }
    size_t freed = set_trim(s, keep < 0 ? 0 : keep);
    pthread_mutex_unlock(&s->mu);
    return freed;
}

size_t cls_set_bytes(cls_set *s) {
    if (!s) return 0;
    pthread_mutex_lock(&s->mu);
    size_t b = s->bytes;
    pthread_mutex_unlock(&s->mu);
    return b;
}
