/* modes.c - the single-value modes of the coherent algorithm: MIP, MinIP, average, isosurface.
 *
 * MIP / MinIP: the exact extreme of the trilinear value along the ray, per cell the cubic's
 * value at the segment's ends and at its derivative's roots. The bricks the ray crosses
 * (walk.h at scale VOL_BRICK) are gathered with the volume's brick min/max and taken best bound
 * first: a brick that cannot beat the extreme so far is passed whole, and a cell likewise by
 * its corners; the ray stops once the extreme is the volume's own.
 * Average: the exact integral of the cubic over every cell the ray crosses (the 2-point
 * Gauss-Legendre rule, exact for a cubic), a brick of one value throughout taken whole, divided
 * by the length of the ray's path.
 * Isosurface: the first root of v(s) - iso, exact: the frame's cell classes are those of the
 * single boundary iso (rc_traversal_model), so bricks and cells on one side of it are passed by
 * the brick walk's leaps, a complex cell's cubic is checked by its Bernstein hull and, where it
 * may cross, planned and solved as the composite path does (split.c).
 * The fixed-step algorithm's versions (samples at the steps' midpoints) are here too.
 *
 * Built twice (Makefile): as itself, for any x86-64, and with MODES_V3 for x86-64-v3 (AVX2,
 * BMI2), where its ray functions are named *_v3; render.c calls those when the CPU runs them
 * (rc_frame.simd). Both do the same operations in the same order (-ffp-contract=off: no fused
 * multiply-add), so the images are bit-identical; the second build at -O3, the first at -O2
 * (Makefile). */
#ifdef MODES_V3
#define rc_extreme_ray rc_extreme_ray_v3
#define rc_average_ray rc_average_ray_v3
#define rc_iso_ray     rc_iso_ray_v3
#define rc_fixed_ray   rc_fixed_ray_v3
#endif
#include <math.h>
#include <string.h>

#include "optics.h"
#include "render_internal.h"
#include "split.h"
#include "tf.h"

/* ---- shared pieces ---- */

static size_t brick_index(const vol_bricks *b, const int c[3]) {
    return ((size_t)c[2] * b->by + c[1]) * b->bx + c[0];
}

/* The cubic along the ray from parameter w->t of the cell w->c whose corners are c. */
static void cell_cubic_of(const ray_ctx *x, const walk *w, const float c[8], split_cubic *q) {
    const walk_ray *r = x->r;
    double p[3];
    for (int k = 0; k < 3; k++) p[k] = r->p0[k] + w->t * r->v[k] - w->c[k];
    split_cubic_from_cell(c, p, r->v, q);
}

/* The same, loading the corners. */
static void cell_cubic(const ray_ctx *x, const walk *w, float c[8], split_cubic *q) {
    vol_cell_corners(x->f->v, w->c[0], w->c[1], w->c[2], c);
    cell_cubic_of(x, w, c, q);
}

/* The cell-local coordinates in cell cc of ray r's point at parameter t, put on the faces it
 * lies on (split_snap) and into the cell: where a ray enters or leaves a cell, or meets a
 * surface on a face, the point is on the face exactly, not a rounding hair off it. */
static void cell_local(const walk_ray *r, const int cc[3], double t, double p[3]) {
    for (int k = 0; k < 3; k++) {
        double u = split_snap(r->p0[k] + t * r->v[k] - cc[k]);
        p[k] = u < 0 ? 0 : u > 1 ? 1 : u;
    }
}

/* The value at ray parameter t in cell cc (corners c) by the nested lerps at that point
 * (cell_local): where the ray enters or leaves a cell, the face's exact value, not the cubic's
 * rounding there. */
static double cell_value_at(const ray_ctx *x, const int cc[3], const float c[8], double t) {
    double p[3];
    cell_local(x->r, cc, t, p);
    return split_lerp_value(c, p);
}

/* The smallest and largest of a cell's corners, the range its trilinear value lies in: by a
 * tree of pairs (three levels, not a chain of seven), about half the instructions of the MIP's
 * cell loop. */
static inline void corner_range(const float c[8], float *lo, float *hi) {
    float l[4], h[4];
    for (int k = 0; k < 4; k++) {
        int a = 2 * k, b = a + 1;
        l[k] = c[a] < c[b] ? c[a] : c[b], h[k] = c[a] < c[b] ? c[b] : c[a];
    }
    float l01 = l[0] < l[1] ? l[0] : l[1], l23 = l[2] < l[3] ? l[2] : l[3];
    float h01 = h[0] > h[1] ? h[0] : h[1], h23 = h[2] > h[3] ? h[2] : h[3];
    *lo = l01 < l23 ? l01 : l23, *hi = h01 > h23 ? h01 : h23;
}

/* What every cell walk of one ray shares: walk_start's choices per axis, which depend on the
 * ray's direction alone, made once per ray so that a walk's start in a brick costs only its
 * entry cell and first crossings (brick_cell_walk, about an eighth of a MIP's instructions
 * when it took walk_begin's whole set-up per brick). */
typedef struct cell_walks {
    int step[3], last[3]; /* last: the volume's last cell per axis */
    double dt[3];
} cell_walks;

static void cell_walks_set(const ray_ctx *x, cell_walks *cw) {
    const vol *v = x->f->v;
    const walk_ray *r = x->r;
    int n[3] = {v->nx, v->ny, v->nz};
    for (int k = 0; k < 3; k++) {
        cw->step[k] = r->v[k] > 0 ? 1 : r->v[k] < 0 ? -1 : 0;
        cw->dt[k] = r->v[k] > 0 ? r->inv[k] : r->v[k] < 0 ? -r->inv[k] : 0;
        cw->last[k] = n[k] - 2;
    }
}

/* A cell walk over the cells of brick bc (an edge brick has fewer), from parameter t: the cells
 * and crossings of walk_begin at scale 1 restricted to the brick, by the same arithmetic. */
static void brick_cell_walk(const ray_ctx *x, const cell_walks *cw, const int bc[3], double t,
                            walk *w) {
    const walk_ray *r = x->r;
    w->t = t;
    for (int k = 0; k < 3; k++) {
        int lo = bc[k] * VOL_BRICK, hi = lo + VOL_BRICK - 1;
        hi = hi < cw->last[k] ? hi : cw->last[k];
        double p = r->p0[k] + t * r->v[k];
        p = p < lo - 1.0 ? lo - 1.0 : p > hi + 1.0 ? hi + 1.0 : p;
        int f = walk_floor(p), c = f < lo ? lo : f > hi ? hi : f;
        int s = cw->step[k];
        if (s < 0 && c > lo && (double)c == p) c--; /* on a plane, moving down */
        w->c[k] = c, w->step[k] = s, w->dt[k] = cw->dt[k];
        w->lim[k] = s > 0 ? hi + 1 : s < 0 ? lo - 1 : 0x7fffffff;
        w->tn[k] = s > 0   ? (c + 1) * 1.0 * r->inv[k] + r->phase[k]
                   : s < 0 ? c * 1.0 * r->inv[k] + r->phase[k]
                           : INFINITY;
    }
}

/* ---- MIP and MinIP ---- */

/* A brick the ray crosses along [t, te] that may beat the extreme, and its key in the heap of
 * a run: its bound (sign * its max) and the brick by index (a heap moves keys, 16 bytes, not
 * bricks). */
typedef struct ext_brick {
    double t, te;
    int c[3];
} ext_brick;

typedef struct ext_key {
    double bound;
    int i;
} ext_key;

/* Bricks gathered before their cells are walked: a ray through a 512^3 volume crosses at most
 * 3 * 128 of them; a longer ray is taken in runs of this many. */
#define EXT_RUN 512

/* The extreme so far, and where it was found when that is where the ray enters or leaves a
 * cell: such a value is taken again at the end by the nested lerps on that face
 * (cell_value_at), not the cubic's rounding there (a face of corners at one value, a
 * plateau's edge, is at that value exactly, and at a transfer function's step there the side
 * decides the colour). Once per ray: taken at every value that beat the extreme so far, it
 * cost 4 % of a MIP's instructions. Only values a hair from the extreme can change by it. */
typedef struct ext_best {
    double v;
    int face; /* 1: v is the cubic's at a cell's entry or exit, t in cell c */
    int c[3];
    double t;
} ext_best;

/* The cells of brick e: the extreme of the cubic of every cell whose corners can beat b->v. */
static void extreme_brick(ray_ctx *x, const cell_walks *cw, const ext_brick *e, int sign,
                          ext_best *b) {
    double sb = sign * b->v; /* in a local: the loop keeps it in a register */
    const vol *v = x->f->v;
    x->st->bricks_complex++;
    walk w;
    brick_cell_walk(x, cw, e->c, e->t, &w);
    for (;;) {
        int cx = walk_axis(&w);
        double ce = w.tn[cx] < e->te ? w.tn[cx] : e->te;
        double L = ce - w.t;
        if (L > 0) {
            float c[8];
            vol_cell_corners(v, w.c[0], w.c[1], w.c[2], c);
            float lo, hi;
            corner_range(c, &lo, &hi);
            float cm = sign > 0 ? hi : -lo; /* the largest of sign * c[k] */
            /* The cell's corners bound it: it may beat best. */
            if (cm > sb) {
                split_cubic q;
                cell_cubic_of(x, &w, c, &q);
                x->st->cells_complex++;
                double r[2], s[4] = {0, L};
                int n = 2 + split_quadratic_roots(q.c1, 2 * q.c2, 3 * q.c3, 0, L, r);
                if (n > 2) s[2] = r[0];
                if (n > 3) s[3] = r[1];
                for (int i = 0; i < n; i++) {
                    /* Within the corners' range, where the trilinear value lies: the cubic's
                     * rounding must not lift a plateau's value a hair past it. */
                    double sv = sign * split_eval(&q, s[i]);
                    sv = sv > cm ? cm : sv;
                    if (sv > sb) {
                        sb = sv;
                        b->face = i < 2;
                        b->c[0] = w.c[0], b->c[1] = w.c[1], b->c[2] = w.c[2];
                        b->t = w.t + s[i];
                    }
                }
            } else {
                x->st->cells_blank++;
            }
        }
        if (ce >= e->te || !walk_next(&w, cx)) break;
    }
    b->v = sign * sb;
}

/* Restores the max-heap of the run's keys by bound below position i. */
static void heap_down(ext_key *h, int n, int i) {
    ext_key e = h[i];
    for (;;) {
        int c = 2 * i + 1;
        if (c >= n) break;
        if (c + 1 < n && h[c + 1].bound > h[c].bound) c++;
        if (!(h[c].bound > e.bound)) break;
        h[i] = h[c];
        i = c;
    }
    h[i] = e;
}

/* The bricks of a run, highest bound first (a heap: a run holds every brick along the ray, of
 * which usually only the first few taken can beat the extreme), until none left can beat
 * b->v. Returns 1 when nothing can beat it any more. */
static int extreme_run(ray_ctx *x, const cell_walks *cw, const ext_brick *run, ext_key *key, int n,
                       int sign, ext_best *b, double top) {
    if (n == 0) return 0;
    /* The highest bound first, found by a scan: the extreme it gives usually rules out most of
     * the rest, which are dropped before the heap is built (building it over every brick of the
     * run was a seventh of a MIP's instructions). */
    int hi = 0;
    for (int i = 1; i < n; i++) hi = key[i].bound > key[hi].bound ? i : hi;
    ext_key k0 = key[0];
    key[0] = key[hi], key[hi] = k0;
    for (int heaped = 0; n > 0;) {
        if (!(key[0].bound > sign * b->v)) {
            x->st->bricks_skipped += (uint64_t)n;
            break;
        }
        extreme_brick(x, cw, &run[key[0].i], sign, b);
        if (sign * b->v >= top) return 1; /* the rest cannot change it */
        key[0] = key[--n];
        if (heaped) {
            heap_down(key, n, 0);
            continue;
        }
        int m = 0;
        for (int i = 0; i < n; i++)
            if (key[i].bound > sign * b->v) key[m++] = key[i];
        x->st->bricks_skipped += (uint64_t)(n - m);
        n = m;
        for (int i = n / 2 - 1; i >= 0; i--) heap_down(key, n, i);
        heaped = 1;
    }
    return 0;
}

/* cell_value_at for cell cc, held to its corners' range as the cell walk holds the cubic's. */
static double cell_value_held(const ray_ctx *x, const int cc[3], double t) {
    float c[8], lo, hi;
    vol_cell_corners(x->f->v, cc[0], cc[1], cc[2], c);
    corner_range(c, &lo, &hi);
    double v = cell_value_at(x, cc, c, t);
    return v < lo ? lo : v > hi ? hi : v;
}

/* b's extreme, taken again on its face (see ext_best). */
static double ext_value(ray_ctx *x, const ext_best *b) {
    return b->face ? cell_value_held(x, b->c, b->t) : b->v;
}

static int extreme_ray(ray_ctx *x, double t0, double t1, int sign, ext_best *b);

/* The value at the point of [t0, t1] nearest p (grid units): one the ray reaches, so a bound
 * the extreme can only beat (cell_value_held, in the cell that holds the point). */
static double value_nearest(const ray_ctx *x, const double p[3], double t0, double t1) {
    const walk_ray *r = x->r;
    const vol *v = x->f->v;
    double num = 0, den = 0;
    for (int k = 0; k < 3; k++) num += (p[k] - r->p0[k]) * r->v[k], den += r->v[k] * r->v[k];
    double t = den > 0 ? num / den : t0;
    t = t > t0 ? t : t0; /* also when t is NaN */
    t = t < t1 ? t : t1;
    int n[3] = {v->nx, v->ny, v->nz}, c[3];
    for (int k = 0; k < 3; k++) {
        double g = r->p0[k] + t * r->v[k];
        int i = walk_floor(g > 0 ? g : 0);
        c[k] = i < n[k] - 2 ? i : n[k] - 2;
    }
    return cell_value_held(x, c, t);
}

/* The extreme does not depend on the order the ray's cells are looked at, only on which cells
 * may hold it: the bricks are gathered first and walked from the highest max down, so the
 * extreme found early rules out the bricks (and cells) that cannot beat it, wherever they lie
 * along the ray. The search starts from the value where the ray passes nearest the point at
 * which the worker's previous ray (usually the neighbour to the left) found its extreme: on a
 * coherent image nearly the extreme itself, so that from the first brick on only cells that
 * can beat it build their cubic. A value the ray reaches is a lower bound of its extreme, so
 * nothing that holds the extreme is ruled out; when no cell beats it, it is the extreme. */
int rc_extreme_ray(ray_ctx *x, double t0, double t1, int sign, double *best) {
    double seed = value_nearest(x, x->scratch->ext_at, t0, t1);
    ext_best b = {.v = sign * seed > sign * *best ? seed : *best, .face = 0};
    double from = b.v;
    int stop = extreme_ray(x, t0, t1, sign, &b);
    if (b.v != from) /* found in a cell: the next ray's seed */
        for (int k = 0; k < 3; k++) x->scratch->ext_at[k] = x->r->p0[k] + b.t * x->r->v[k];
    *best = ext_value(x, &b);
    return stop;
}

static int extreme_ray(ray_ctx *x, double t0, double t1, int sign, ext_best *b) {
    const vol *v = x->f->v;
    const vol_bricks *B = &v->bricks;
    double top = sign > 0 ? v->vmax : -v->vmin; /* nothing beats the volume's own extreme */
    int lo[3] = {0, 0, 0}, hi[3] = {B->bx - 1, B->by - 1, B->bz - 1};
    ext_brick run[EXT_RUN];
    ext_key key[EXT_RUN];
    int n = 0;
    cell_walks cw;
    cell_walks_set(x, &cw);
    walk wb;
    walk_begin(&wb, x->r, t0, VOL_BRICK, lo, hi);
    /* The brick walk in locals (walk_ax), the brick's index kept by additions. */
    walk_ax a0 = walk_ax_of(&wb, 0), a1 = walk_ax_of(&wb, 1), a2 = walk_ax_of(&wb, 2);
    long db[3] = {wb.step[0], wb.step[1] * (long)B->bx, wb.step[2] * (long)B->bx * B->by};
    double t = wb.t;
    size_t bi = brick_index(B, wb.c);
    for (;;) {
        int ax = walk_pick(a0.tn, a1.tn, a2.tn);
        double tx = ax == 0 ? a0.tn : ax == 1 ? a1.tn : a2.tn;
        double te = tx < t1 ? tx : t1;
        double bound = sign > 0 ? B->max[bi] : -B->min[bi];
        if (te > t && bound > sign * b->v) {
            ext_brick *e = &run[n];
            e->t = t, e->te = te;
            e->c[0] = a0.c, e->c[1] = a1.c, e->c[2] = a2.c;
            key[n] = (ext_key){bound, n};
            if (++n == EXT_RUN) {
                if (extreme_run(x, &cw, run, key, n, sign, b, top)) return 1;
                n = 0;
            }
        } else if (te > t) {
            x->st->bricks_skipped++;
        }
        if (te >= t1) break;
        int in = ax == 0   ? walk_ax_next(&a0, &t)
                 : ax == 1 ? walk_ax_next(&a1, &t)
                           : walk_ax_next(&a2, &t);
        if (!in) break;
        bi += (size_t)db[ax];
    }
    return extreme_run(x, &cw, run, key, n, sign, b, top);
}

/* ---- average ---- */

/* The 2-point Gauss-Legendre nodes on [0, 1], (1 -+ 1/sqrt(3)) / 2: the rule is exact for a
 * cubic, which the trilinear value along a ray in a cell is. */
#define GL2_U0 0.21132486540518711775
#define GL2_U1 0.78867513459481288225

/* Widens the range [*lo, *hi] to hold [a, b]. */
static inline void widen(double *lo, double *hi, double a, double b) {
    *lo = a < *lo ? a : *lo;
    *hi = b > *hi ? b : *hi;
}

/* The mean of the trilinear value over [t0, t1]: per cell the 2-point rule at two nested lerps
 * (about half the instructions of the cubic's coefficients and hull), a uniform brick by its
 * value times its length. The cell walk runs on across bricks that are not uniform (a start per
 * brick was a seventh of the instructions) and hands back to the brick walk at a uniform one,
 * restarted in that brick (walk_start: the brick is known, so no floor can put it back in the
 * brick it left). */
double rc_average_ray(ray_ctx *x, double t0, double t1) {
    const vol *v = x->f->v;
    const vol_bricks *B = &v->bricks;
    const walk_ray *r = x->r;
    int lo[3] = {0, 0, 0}, hi[3] = {B->bx - 1, B->by - 1, B->bz - 1};
    int chi[3] = {v->nx - 2, v->ny - 2, v->nz - 2};
    /* The range of the bricks the path crosses (vlo, vhi) bounds the mean, so that it never
     * rounds past the volume's own extremes; the nodes' (nlo, nhi) says when every value taken
     * was one: the mean is then that value exactly (the rule is exact), so a constant path's
     * mean is its value, not a rounding hair off it, which across a transfer function's step
     * there would change the colour. */
    double sum = 0, vlo = INFINITY, vhi = -INFINITY, nlo = INFINITY, nhi = -INFINITY;
    uint64_t ncells = 0, nuniform = 0, nbricks = 0;
    cell_walks cw;
    cell_walks_set(x, &cw);
    walk wb;
    walk_begin(&wb, r, t0, VOL_BRICK, lo, hi);
    for (;;) {
        int ax = walk_axis(&wb);
        double te = wb.tn[ax] < t1 ? wb.tn[ax] : t1;
        size_t bi = brick_index(B, wb.c);
        if (te > wb.t && B->min[bi] != B->max[bi]) {
            nbricks++;
            widen(&vlo, &vhi, B->min[bi], B->max[bi]);
            walk w;
            brick_cell_walk(x, &cw, wb.c, wb.t, &w);
            for (int k = 0; k < 3; k++) /* on past the brick: the volume's limits */
                w.lim[k] = w.step[k] > 0 ? chi[k] + 1 : w.step[k] < 0 ? -1 : w.lim[k];
            int done = 0;
            for (;;) {
                int cx = walk_axis(&w);
                double ce = w.tn[cx] < t1 ? w.tn[cx] : t1;
                double L = ce - w.t;
                if (L > 0) {
                    float c[8];
                    vol_cell_corners(v, w.c[0], w.c[1], w.c[2], c);
                    double pa[3], pb[3];
                    for (int k = 0; k < 3; k++) {
                        double q = r->p0[k] + w.t * r->v[k] - w.c[k], d = L * r->v[k];
                        pa[k] = q + GL2_U0 * d, pb[k] = q + GL2_U1 * d;
                    }
                    double va = split_lerp_inside(c, pa), vb = split_lerp_inside(c, pb);
                    sum += 0.5 * L * (va + vb);
                    widen(&nlo, &nhi, va < vb ? va : vb, va < vb ? vb : va);
                    ncells++;
                }
                int old = w.c[cx];
                if (ce >= t1 || !walk_next(&w, cx)) {
                    done = 1;
                    break;
                }
                if (w.c[cx] / VOL_BRICK == old / VOL_BRICK) continue;
                int bc[3] = {w.c[0] / VOL_BRICK, w.c[1] / VOL_BRICK, w.c[2] / VOL_BRICK};
                size_t nb = brick_index(B, bc);
                if (B->min[nb] != B->max[nb]) {
                    nbricks++;
                    widen(&vlo, &vhi, B->min[nb], B->max[nb]);
                    continue;
                }
                walk_start(&wb, r, w.t, VOL_BRICK, bc, lo, hi);
                break;
            }
            if (!done) continue;
        } else {
            if (te > wb.t) {
                nuniform++;
                double u = B->min[bi];
                sum += u * (te - wb.t);
                widen(&vlo, &vhi, u, u);
                widen(&nlo, &nhi, u, u);
            }
            if (te < t1 && walk_next(&wb, ax)) continue;
        }
        x->st->cells_complex += ncells, x->st->bricks_uniform += nuniform;
        x->st->bricks_complex += nbricks;
        if (nlo > nhi) return 0; /* no piece of the path had a length */
        if (nlo == nhi) return nlo;
        double mean = sum / (t1 - t0);
        return mean < vlo ? vlo : mean > vhi ? vhi : mean;
    }
}

/* ---- isosurface ---- */

/* The ray moves to side `now` of iso (iso_cell's *side); 1 when that crosses it (a side was
 * known, and it was the other). */
static int iso_side(int *side, int now) {
    int crossed = *side >= 0 && now != *side;
    *side = now;
    return crossed;
}

/* The first crossing of the cubic q of the cell at w (length L) with the model's single
 * boundary, or NaN. *side: which side of it (slot 0: value <= iso, 1: above) the ray was on
 * before the cell, -1 where nothing came before it (the ray's entry); the side where it leaves
 * the cell on return. A cell that starts on the other side than the ray was is crossed where
 * it starts: the value passes iso exactly on the face between them (a cell of corners all
 * equal to iso, then one that rises from it; each cell alone sees no crossing, and the cubic's
 * value at the face is a rounding hair either side of iso). */
static double iso_cell(ray_ctx *x, const walk *w, double L, int *side) {
    const mat_set *ms = &x->f->cls_model;
    float c[8];
    split_cubic q;
    cell_cubic(x, w, c, &q);
    x->st->cells_complex++;
    int slot;
    if (split_one_slot(&q, L, ms, &slot)) return iso_side(side, slot) ? w->t : NAN;
    /* The sides where the ray enters and leaves the cell, exactly (cell_value_at): a face of
     * corners all at iso is at iso, "below", for this cell as for the next and at the ray's
     * last point. */
    q.c0 = cell_value_at(x, w->c, c, w->t);
    split_plan plan;
    split_plan_make_to(&q, L, cell_value_at(x, w->c, c, w->t + L), ms, &plan);
    int crossed = iso_side(side, plan.slot_in);
    *side = plan.slot_out;
    if (crossed) return w->t;
    if (plan.n == 0) return NAN;
    split_plan one = plan;
    one.n = 1; /* the first crossing only */
    double s;
    split_solve(&q, ms, &one, NULL, &s);
    x->st->splits_computed++;
    return w->t + s;
}

double rc_iso_ray(ray_ctx *x, double t0, double t1) {
    const cls_table *C = x->f->cls;
    const vol *v = x->f->v;
    int lo[3] = {0, 0, 0}, hi[3] = {C->bx - 1, C->by - 1, C->bz - 1};
    unsigned char tmp[CLS_CELLS];
    int side = -1; /* iso_cell's: the side of iso the ray is on, -1 before the first cell */
    cell_walks cw;
    cell_walks_set(x, &cw);
    walk wb;
    walk_begin(&wb, x->r, t0, VOL_BRICK, lo, hi);
    for (;;) {
        int ax = walk_axis(&wb);
        double te = wb.tn[ax] < t1 ? wb.tn[ax] : t1;
        if (te > wb.t) {
            size_t bi = brick_index(&v->bricks, wb.c);
            if (C->brick[bi] == CLS_MIXED) {
                x->st->bricks_complex++;
                const unsigned char *cells = cls_brick_cells((cls_table *)C, bi, tmp);
                walk w;
                brick_cell_walk(x, &cw, wb.c, wb.t, &w);
                for (;;) {
                    int cx = walk_axis(&w);
                    double ce = w.tn[cx] < te ? w.tn[cx] : te;
                    if (ce > w.t) {
                        unsigned k = cells[cls_cell_index(w.c[0], w.c[1], w.c[2])];
                        if (k == CLS_MIXED) {
                            double h = iso_cell(x, &w, ce - w.t, &side);
                            if (!isnan(h)) return h;
                        } else {
                            /* A cell on one side: crossed where it starts if the ray was on
                             * the other (see iso_cell). */
                            x->st->cells_blank++;
                            if (iso_side(&side, (int)k)) return w.t;
                        }
                    }
                    if (ce >= te || !walk_next(&w, cx)) break;
                }
            } else {
                /* One side of the surface throughout: its distance leaps over the bricks
                 * around it that are too. */
                x->st->bricks_skipped++;
                if (iso_side(&side, C->brick[bi])) return wb.t;
                int d = C->dist[bi];
                if (d >= 2) {
                    double tx = walk_leap_exit(x->r, wb.c, d, VOL_BRICK);
                    if (tx >= t1) return NAN;
                    if (tx > te) {
                        x->st->bricks_leaps++;
                        walk_begin(&wb, x->r, tx, VOL_BRICK, lo, hi);
                        continue;
                    }
                }
            }
        }
        if (te >= t1 || !walk_next(&wb, ax)) return NAN;
    }
}

/* ---- colours of the single-value modes ---- */

/* Once per pixel, not per cell: in the first build only. */
#ifndef MODES_V3
void rc_value_pixel(const rc_frame *f, double v, float out[4]) {
    const float *bg = f->opt.background;
    if (isnan(v)) {
        memcpy(out, bg, 4 * sizeof(float));
        return;
    }
    float rgb[3];
    double w, a;
    optics_at(&f->mats, mat_slot_d(&f->mats, v), v, 1, rgb, &w, &a, NULL);
    for (int k = 0; k < 3; k++) out[k] = (float)(rgb[k] * a + (1 - a) * bg[k]);
    out[3] = (float)(1 - (1 - a) * (1 - bg[3]));
}

void rc_iso_pixel(const rc_frame *f, const walk_ray *r, const double dir[3], double t,
                  float out[4]) {
    const mat_set *ms = &f->mats;
    float rgb[3] = {1, 1, 1}; /* no model: white */
    if (ms->nb > 0) {
        int k = mat_slot_d(ms, f->opt.iso);
        if (ms->slot_mat[k] != MAT_GAP) {
            double w;
            optics_at(ms, k, f->opt.iso, 1, rgb, &w, NULL, NULL);
        } else if (ms->from_tf) { /* a transfer function keeps its colour where it is clear */
            const mat_ramp *r = &ms->ramp[k];
            double u = r->v1 > r->v0 ? (f->opt.iso - r->v0) / (r->v1 - r->v0) : 0;
            u = u < 0 ? 0 : u > 1 ? 1 : u;
            for (int c = 0; c < 3; c++) rgb[c] = (float)(r->c0[c] + (r->c1[c] - r->c0[c]) * u);
        }
    }
    if (f->opt.shading.on) {
        const vol *v = f->v;
        int n[3] = {v->nx - 1, v->ny - 1, v->nz - 1}, c[3];
        double p[3], G[8][3], g[3];
        for (int k = 0; k < 3; k++) {
            c[k] = walk_floor(r->p0[k] + t * r->v[k]);
            c[k] = c[k] < 0 ? 0 : c[k] > n[k] - 1 ? n[k] - 1 : c[k];
        }
        /* On a face when within rounding of it: a hit there, on a face whose corners' gradients
         * vanish, has the gradient 0 (shaded as README says), not a hair's gradient whose
         * direction the far face's corners decide. */
        cell_local(r, c, t, p);
        optics_cell_gradients(v, c, G);
        optics_gradient(G, p, g);
        double l[3];
        rc_shade_grad(f, g);
        rc_shade_light(f, dir, l);
        optics_shade(&f->opt.shading, f->spec_ipow, g, l, rgb, rgb);
    }
    out[0] = rgb[0], out[1] = rgb[1], out[2] = rgb[2], out[3] = 1;
}
#endif

/* ---- the fixed-step versions ---- */

/* The trilinear value and, if G is not NULL, the gradient at grid point q (clamped into the
 * volume). */
static double fixed_sample(const vol *v, const double q[3], double g[3]) {
    int n[3] = {v->nx, v->ny, v->nz}, c[3];
    double fr[3];
    for (int k = 0; k < 3; k++) {
        double qk = q[k] < 0 ? 0 : q[k] > n[k] ? n[k] : q[k];
        int fl = walk_floor(qk);
        int i = fl < 0 ? 0 : fl > n[k] - 2 ? n[k] - 2 : fl;
        c[k] = i;
        fr[k] = q[k] - i;
        fr[k] = fr[k] < 0 ? 0 : fr[k] > 1 ? 1 : fr[k];
    }
    float s[8];
    vol_cell_corners(v, c[0], c[1], c[2], s);
    if (g) {
        double G[8][3];
        optics_cell_gradients(v, c, G);
        optics_gradient(G, fr, g);
    }
    double x = fr[0], y = fr[1], z = fr[2];
    double a = s[0] + x * (s[1] - s[0]), b = s[2] + x * (s[3] - s[2]);
    double d = s[4] + x * (s[5] - s[4]), e = s[6] + x * (s[7] - s[6]);
    double ab = a + y * (b - a), de = d + y * (e - d);
    return ab + z * (de - ab);
}

int rc_fixed_ray(ray_ctx *x, double t0, double t1, double *value) {
    const rc_frame *f = x->f;
    const vol *v = f->v;
    const mat_set *ms = &f->mats;
    double step = f->opt.step, nsteps = ceil((t1 - t0) / step);
    rc_mode mode = f->opt.mode;
    int vary = f->opt.shading.on || ms->ngrad > 0;
    double best = mode == RC_MODE_MINIP ? INFINITY : -INFINITY, sum = 0, prev = NAN, tprev = 0;
    for (double k = 0; k < nsteps; k++) {
        double ta = t0 + k * step, tb = ta + step < t1 ? ta + step : t1;
        double tm = 0.5 * (ta + tb), q[3], g[3];
        for (int a = 0; a < 3; a++) q[a] = x->r->p0[a] + tm * x->r->v[a];
        x->st->samples++;
        int need_g = mode == RC_MODE_COMPOSITE && vary;
        double val = fixed_sample(v, q, need_g ? g : NULL);
        switch (mode) {
        case RC_MODE_MIP:
            best = val > best ? val : best;
            break;
        case RC_MODE_MINIP:
            best = val < best ? val : best;
            break;
        case RC_MODE_AVERAGE:
            sum += val * (tb - ta);
            break;
        case RC_MODE_ISO:
            /* The first pair of samples on two sides: linear between them. */
            if (!isnan(prev) && (prev <= f->opt.iso) != (val <= f->opt.iso)) {
                *value = tprev + (tm - tprev) * (f->opt.iso - prev) / (val - prev);
                return 1;
            }
            prev = val, tprev = tm;
            break;
        default: {
            int slot = mat_slot_d(ms, val), m = ms->slot_mat[slot];
            if (!vary && m != MAT_RAMP) {
                if (integ_add(x->I, m, tb - ta)) return 1;
                break;
            }
            float rgb[3];
            double w, gf = 1;
            if (vary) rc_shade_grad(f, g);
            if (ms->ngrad)
                gf = tf_gradient_factor(ms, sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]));
            optics_at(ms, slot, val, gf, rgb, &w, NULL, f->wtab);
            if (f->opt.shading.on) optics_shade(&f->opt.shading, f->spec_ipow, g, x->l, rgb, rgb);
            double tau = w * (tb - ta), a = -expm1(-tau);
            double e[3] = {a * rgb[0], a * rgb[1], a * rgb[2]};
            if (integ_part(x->I, tau, e)) return 1;
            break;
        }
        }
    }
    if (mode == RC_MODE_MIP || mode == RC_MODE_MINIP) *value = isinf(best) ? NAN : best;
    if (mode == RC_MODE_AVERAGE) *value = t1 > t0 ? sum / (t1 - t0) : NAN;
    if (mode == RC_MODE_ISO) *value = NAN;
    return 0;
}
