/* coherent.c - the coherent algorithm along one ray: the paper's traversal, and ours beyond it.
 *
 * The ray (already clipped to the box of the bricks that are not blank) walks the brick grid
 * (walk.h at scale VOL_BRICK): a blank brick is passed - several at once when its distance says
 * the bricks around it are blank too (the walk restarts where the ray leaves them) -, a brick
 * in one material throughout is integrated whole. At a mixed brick the ray switches to a cell
 * walk (scale 1) that carries on across mixed bricks without restarting, reading each cell's
 * class from the shared table (classes.h) and tracking the sample index and the index into the
 * brick's class bytes by additions; it drops back to the brick walk where it enters a brick
 * that is not mixed. A blank or voxel cell is passed or integrated as one segment. A complex
 * cell builds the cubic along the ray: when its Bernstein hull lies in one slot the cell is
 * one segment (most complex cells, decided without roots); otherwise the monotone pieces tell
 * exactly which boundaries are crossed and Newton finds them (split.c), seeded by the
 * neighbouring ray's split points in that cell when its signature matches (coherence.h).
 * Segments go through integrate.h, which merges runs of one material and stops at the frame's
 * optical depth. */
#include <math.h>

#include "render_internal.h"
#include "split.h"

/* Integrates the segments of a split cell: slot `cur` up to s[0], then each split's new slot. */
static int integrate_splits(ray_ctx *x, int cur, const double *s, const int *to, int n, double L) {
    const mat_set *ms = &x->f->mats;
    double prev = 0;
    for (int i = 0; i < n; i++) {
        if (integ_add(x->I, ms->slot_mat[cur], s[i] - prev)) return 1;
        cur = to[i];
        prev = s[i];
    }
    return integ_add(x->I, ms->slot_mat[cur], L - prev);
}

/* A complex cell, exact splitting. t: ray parameter at cell entry, L: length in the cell. */
static int complex_exact(ray_ctx *x, uint64_t cell, const split_cubic *q, double t, double L) {
    const mat_set *ms = &x->f->mats;
    split_plan plan;
    if (split_plan_make(q, L, ms, &plan) == 0)
        return integ_add(x->I, ms->slot_mat[plan.slot_in], L); /* one material: rule 1, exact */
    double seeds[SPLIT_MAX], s[SPLIT_MAX];
    int to[SPLIT_MAX];
    const double *seed = NULL;
    coh_entry *e = x->f->opt.reuse ? coh_find(&x->scratch->coh, cell) : NULL;
    /* Rules 2 and 3: the neighbour's points seed ours only when it entered and left in the same
     * slots and crossed the same boundaries in the same order. */
    if (e && e->n == plan.n && e->slot_in == plan.slot_in && e->slot_out == plan.slot_out) {
        int i = 0;
        while (i < plan.n && e->code[i] == plan.x[i].boundary * 2 + plan.x[i].up) i++;
        if (i == plan.n) {
            for (i = 0; i < plan.n; i++) seeds[i] = e->t[i] - t;
            seed = seeds;
        }
    }
    split_solve(q, ms, &plan, seed, s);
    if (seed)
        x->st->splits_reused += (uint64_t)plan.n;
    else
        x->st->splits_computed += (uint64_t)plan.n;
    if (x->f->opt.reuse && plan.n <= COH_SEEDS) {
        e = coh_slot(&x->scratch->coh, cell);
        e->cell = cell;
        e->epoch = x->scratch->coh.epoch;
        e->slot_in = (signed char)plan.slot_in;
        e->slot_out = (signed char)plan.slot_out;
        e->n = (signed char)plan.n;
        for (int i = 0; i < plan.n; i++) {
            e->code[i] = (short)(plan.x[i].boundary * 2 + plan.x[i].up);
            e->t[i] = t + s[i];
        }
    }
    for (int i = 0; i < plan.n; i++)
        to[i] = plan.x[i].up ? plan.x[i].boundary + 1 : plan.x[i].boundary;
    return integrate_splits(x, plan.slot_in, s, to, plan.n, L);
}

/* A complex cell, the paper's bisection splitting, with its reuse: a neighbour's split point is
 * taken when the samples e/2 either side of it still show the same change of slot. */
static int complex_bisect(ray_ctx *x, uint64_t cell, const split_cubic *q, double t, double L) {
    const mat_set *ms = &x->f->mats;
    double e = x->f->opt.bisect_tol, s[SPLIT_MAX];
    int to[SPLIT_MAX], slot_in, n = -1;
    coh_entry *c = x->f->opt.reuse ? coh_find(&x->scratch->coh, cell) : NULL;
    if (c) {
        slot_in = mat_slot_d(ms, split_eval(q, 0));
        int slot_out = mat_slot_d(ms, split_eval(q, L));
        if (c->slot_in == slot_in && c->slot_out == slot_out) {
            int i, cur = slot_in;
            for (i = 0; i < c->n; i++) {
                double si = c->t[i] - t;
                if (!(si > 0 && si < L) || (i > 0 && si < s[i - 1])) break;
                if (mat_slot_d(ms, split_eval(q, si - 0.5 * e)) != cur ||
                    mat_slot_d(ms, split_eval(q, si + 0.5 * e)) != c->code[i])
                    break;
                s[i] = si;
                cur = to[i] = c->code[i];
            }
            if (i == c->n) {
                n = c->n;
                x->st->splits_reused += (uint64_t)n;
            }
        }
    }
    if (n < 0) {
        n = split_bisect(q, L, ms, e, s, to, SPLIT_MAX, &slot_in);
        x->st->splits_computed += (uint64_t)n;
    }
    if (x->f->opt.reuse && n <= COH_SEEDS) {
        c = coh_slot(&x->scratch->coh, cell);
        c->cell = cell;
        c->epoch = x->scratch->coh.epoch;
        c->slot_in = (signed char)slot_in;
        c->slot_out = (signed char)(n ? to[n - 1] : slot_in);
        c->n = (signed char)n;
        for (int i = 0; i < n; i++) c->code[i] = (short)to[i], c->t[i] = t + s[i];
    }
    return integrate_splits(x, slot_in, s, to, n, L);
}

/* The 8 corners of the cell whose first sample is at index b, in c[x + 2y + 4z]. One switch per
 * cell, not per sample. */
#define CORNERS_AT(T)                                                                              \
    do {                                                                                           \
        const T *p = (const T *)v->data + b;                                                       \
        c[0] = (float)p[0], c[1] = (float)p[1], c[2] = (float)p[sy], c[3] = (float)p[sy + 1];      \
        c[4] = (float)p[sz], c[5] = (float)p[sz + 1], c[6] = (float)p[sz + sy];                    \
        c[7] = (float)p[sz + sy + 1];                                                              \
    } while (0)

static inline void corners_at(const vol *v, size_t b, float c[8]) {
    size_t sy = (size_t)v->nx, sz = (size_t)v->nx * (size_t)v->ny;
    switch (v->type) {
    case VOL_U8:
        CORNERS_AT(uint8_t);
        return;
    case VOL_U16:
        CORNERS_AT(uint16_t);
        return;
    case VOL_I16:
        CORNERS_AT(int16_t);
        return;
    default:
        CORNERS_AT(float);
        return;
    }
}

/* A complex cell met along [w->t, w->t + len], its first sample at index id: the cubic along the
 * ray decides. The Bernstein hull settles most without roots (exact splitting only: the
 * paper's bisection keeps its own rules, reuse included). Returns 1 when the ray terminated. */
static int complex_cell(ray_ctx *x, const walk *w, size_t id, double len) {
    const walk_ray *r = x->r;
    x->st->cells_complex++;
    float c[8];
    corners_at(x->f->v, id, c);
    double p[3] = {r->p0[0] + w->t * r->v[0] - w->c[0], r->p0[1] + w->t * r->v[1] - w->c[1],
                   r->p0[2] + w->t * r->v[2] - w->c[2]};
    split_cubic q;
    split_cubic_from_cell(c, p, r->v, &q);
    if (x->f->opt.split != RC_SPLIT_EXACT) return complex_bisect(x, id, &q, w->t, len);
    int slot;
    if (split_one_slot(&q, len, &x->f->mats, &slot))
        return integ_add(x->I, x->f->mats.slot_mat[slot], len);
    return complex_exact(x, id, &q, w->t, len);
}

/* Outcome of a cell walk. */
enum { CELLS_END = 0, CELLS_STOP = 1, CELLS_BRICK = 2 };

/* The cell walk from parameter t in mixed brick b (index bi) until t1, the volume's end, early
 * termination, or the entry into a brick that is not mixed: then *t and b[] say where and which
 * (CELLS_BRICK). */
static int walk_cells(ray_ctx *x, double *t, int b[3], size_t bi, double t1) {
    cls_table *C = x->f->cls;
    const vol *v = x->f->v;
    const signed char *slot_mat = x->f->mats.slot_mat;
    int n[3] = {v->nx - 1, v->ny - 1, v->nz - 1}, lo[3], hi[3];
    for (int k = 0; k < 3; k++) {
        lo[k] = b[k] * VOL_BRICK;
        hi[k] = lo[k] + VOL_BRICK < n[k] ? lo[k] + VOL_BRICK - 1 : n[k] - 1;
    }
    walk w;
    walk_begin(&w, x->r, *t, 1.0, lo, hi); /* the entry cell, clamped into the brick */
    long ds[3], dl[3], db[3];
    for (int k = 0; k < 3; k++) {
        /* From here on the walk may leave the brick: its limits are the volume's. */
        if (w.step[k]) w.lim[k] = w.step[k] > 0 ? n[k] : -1;
    }
    ds[0] = w.step[0], ds[1] = w.step[1] * (long)v->nx, ds[2] = w.step[2] * (long)v->nx * v->ny;
    dl[0] = w.step[0], dl[1] = w.step[1] * VOL_BRICK, dl[2] = w.step[2] * VOL_BRICK * VOL_BRICK;
    db[0] = w.step[0], db[1] = w.step[1] * (long)C->bx, db[2] = w.step[2] * (long)C->bx * C->by;
    const unsigned char *cells = cls_brick_cells(C, bi, x->scratch->cells);
    long li = cls_cell_index(w.c[0], w.c[1], w.c[2]);
    size_t id = vol_index(v, w.c[0], w.c[1], w.c[2]);
    for (;;) {
        int ax = walk_axis(&w);
        double te = w.tn[ax] < t1 ? w.tn[ax] : t1;
        double len = te - w.t;
        if (len > 0) {
            unsigned k = cells[li];
            if (k != CLS_MIXED) {
                int m = slot_mat[k];
                if (m < 0) {
                    x->st->cells_blank++;
                } else {
                    x->st->cells_voxel++;
                    if (integ_add(x->I, m, len)) return CELLS_STOP;
                }
            } else if (complex_cell(x, &w, id, len)) {
                return CELLS_STOP;
            }
        }
        if (te >= t1) return CELLS_END;
        int old = w.c[ax];
        if (!walk_next(&w, ax)) return CELLS_END;
        id += (size_t)ds[ax];
        if ((w.c[ax] >> 2) == (old >> 2)) {
            li += dl[ax];
            continue;
        }
        /* Into the next brick along ax. */
        bi += (size_t)db[ax];
        if (C->brick[bi] != CLS_MIXED) {
            *t = w.t;
            for (int k = 0; k < 3; k++) b[k] = w.c[k] / VOL_BRICK;
            return CELLS_BRICK;
        }
        cells = cls_brick_cells(C, bi, x->scratch->cells);
        li = cls_cell_index(w.c[0], w.c[1], w.c[2]);
    }
}

/* Where the ray leaves the cube of bricks within Chebyshev distance d - 1 of brick c, all blank
 * (the brick's distance is d): per axis, the far face of that cube in the ray's direction. */
static double leap_exit(const walk_ray *r, const int c[3], int d) {
    double t = INFINITY;
    for (int k = 0; k < 3; k++) {
        if (r->v[k] == 0) continue;
        int face = r->v[k] > 0 ? c[k] + d : c[k] - d + 1;
        double tk = face * (double)VOL_BRICK * r->inv[k] + r->phase[k];
        if (tk < t) t = tk;
    }
    return t;
}

int rc_coherent_ray(ray_ctx *x, double t0, double t1) {
    const cls_table *C = x->f->cls;
    const signed char *slot_mat = x->f->mats.slot_mat;
    int lo[3] = {0, 0, 0}, hi[3] = {C->bx - 1, C->by - 1, C->bz - 1};
    walk w;
    walk_begin(&w, x->r, t0, VOL_BRICK, lo, hi);
    for (;;) {
        int ax = walk_axis(&w);
        double te = w.tn[ax] < t1 ? w.tn[ax] : t1;
        if (te > w.t) {
            size_t bi = ((size_t)w.c[2] * C->by + w.c[1]) * C->bx + w.c[0];
            unsigned cls = C->brick[bi];
            if (cls == CLS_MIXED) {
                x->st->bricks_complex++;
                double t = w.t;
                int b[3] = {w.c[0], w.c[1], w.c[2]};
                int out = walk_cells(x, &t, b, bi, t1);
                if (out != CELLS_BRICK) return out == CELLS_STOP;
                walk_start(&w, x->r, t, VOL_BRICK, b, lo, hi);
                continue;
            }
            if (slot_mat[cls] >= 0) {
                x->st->bricks_uniform++;
                if (integ_add(x->I, slot_mat[cls], te - w.t)) return 1;
            } else {
                x->st->bricks_skipped++;
                int d = C->dist[bi];
                if (d >= 2) {
                    double tx = leap_exit(x->r, w.c, d);
                    if (tx >= t1) return 0;
                    if (tx > te) {
                        x->st->bricks_leaps++;
                        walk_begin(&w, x->r, tx, VOL_BRICK, lo, hi);
                        continue;
                    }
                }
            }
        }
        if (te >= t1 || !walk_next(&w, ax)) return 0;
    }
}
