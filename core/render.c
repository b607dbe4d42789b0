/* render.c - the frame, and the coherent and fixed-step tile renderers (the reference is in
 * reference.c, kept apart so that it shares no traversal or root-finding code with these).
 *
 * Coherent, per ray: clip to the box (clip.c); walk the brick grid (walk.h, scale VOL_BRICK);
 * a blank brick is passed whole, a brick holding one material throughout is integrated whole,
 * any other brick is walked cell by cell. A cell is classified by its corners' [min, max]
 * against the material slots: blank, voxel (one material: integrated as a segment), or complex:
 * then the cubic along the ray decides, exactly, whether the segment crosses a boundary at all
 * and where (split.c), seeded by the neighbouring ray's split points (coherence.h). Segments go
 * through integrate.h, which merges runs of one material and stops at min_transmittance.
 * Orthographic rays of a scanline share a direction: each ray's origin and plane-crossing phases
 * are the previous ray's plus constants. */
#include "render.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "classes.h"
#include "clip.h"
#include "coherence.h"
#include "integrate.h"
#include "render_internal.h"
#include "split.h"
#include "walk.h"

struct rc_scratch {
    coh_table coh;
    unsigned char cells[CLS_CELLS]; /* a brick's cell classes when another thread fills them */
};

void rc_options_default(rc_options *o) {
    memset(o, 0, sizeof *o);
    o->algorithm = RC_COHERENT;
    o->split = RC_SPLIT_EXACT;
    o->step = 0.5;
    o->bisect_tol = 0.01;
    o->min_transmittance = RC_DEFAULT_MIN_TRANSMITTANCE;
    o->reuse = 1;
    o->background[3] = 1;
}

static const char *const alg_names[] = {"coherent", "fixed", "reference"};
static const char *const split_names[] = {"exact", "bisect"};

const char *rc_algorithm_name(rc_algorithm a) {
    return (unsigned)a < 3 ? alg_names[a] : "?";
}
const char *rc_split_name(rc_split s) {
    return (unsigned)s < 2 ? split_names[s] : "?";
}

int rc_algorithm_parse(const char *s, rc_algorithm *out) {
    for (int i = 0; i < 3; i++)
        if (strcmp(s, alg_names[i]) == 0) return *out = (rc_algorithm)i, 0;
    return -1;
}
int rc_split_parse(const char *s, rc_split *out) {
    for (int i = 0; i < 2; i++)
        if (strcmp(s, split_names[i]) == 0) return *out = (rc_split)i, 0;
    return -1;
}

void rc_stats_add(rc_stats *a, const rc_stats *s) {
    a->rays += s->rays;
    a->rays_hit += s->rays_hit;
    a->early_terminated += s->early_terminated;
    a->cells_blank += s->cells_blank;
    a->cells_voxel += s->cells_voxel;
    a->cells_complex += s->cells_complex;
    a->bricks_skipped += s->bricks_skipped;
    a->bricks_uniform += s->bricks_uniform;
    a->bricks_complex += s->bricks_complex;
    a->bricks_leaps += s->bricks_leaps;
    a->splits_computed += s->splits_computed;
    a->splits_reused += s->splits_reused;
    a->samples += s->samples;
    a->segments += s->segments;
}

int rc_frame_init(rc_frame *f, const vol *v, const cam_params *cp, const mat_set *mats,
                  const rc_options *opt, int width, int height, char err[256]) {
    return rc_frame_init_shared(f, v, cp, mats, opt, width, height, NULL, err);
}

int rc_frame_init_shared(rc_frame *f, const vol *v, const cam_params *cp, const mat_set *mats,
                         const rc_options *opt, int width, int height, cls_table *cls,
                         char err[256]) {
    memset(f, 0, sizeof *f);
    if (opt->algorithm == RC_FIXED && !(isfinite(opt->step) && opt->step > 0)) {
        snprintf(err, 256, "step must be > 0 for the fixed algorithm");
        return -1;
    }
    if (opt->split == RC_SPLIT_BISECT && !(isfinite(opt->bisect_tol) && opt->bisect_tol > 0)) {
        snprintf(err, 256, "bisect_tol must be > 0");
        return -1;
    }
    if (!(opt->min_transmittance >= 0 && opt->min_transmittance < 1)) {
        snprintf(err, 256, "min_transmittance must be in [0, 1)");
        return -1;
    }
    for (int c = 0; c < 4; c++)
        if (!(opt->background[c] >= 0 && opt->background[c] <= 1)) {
            snprintf(err, 256, "background: each component must be in [0, 1]");
            return -1;
        }
    double ext[3];
    vol_extent(v, ext);
    double diag = sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
    if (opt->algorithm == RC_FIXED && diag / opt->step > RC_MAX_STEPS) {
        snprintf(err, 256,
                 "step %g is too small for this volume: at most %d steps per ray "
                 "(step >= %g)",
                 opt->step, RC_MAX_STEPS, diag / RC_MAX_STEPS);
        return -1;
    }
    if (cam_setup(&f->camera, cp, ext, width, height, err) != 0) return -1;
    f->v = v;
    f->mats = *mats;
    f->opt = *opt;
    f->width = width;
    f->height = height;
    f->stop_depth = integ_stop_depth(opt->min_transmittance);
    if (opt->algorithm != RC_COHERENT) return 0;
    if (cls && cls_matches(cls, v, mats)) {
        f->cls = cls;
        return 0;
    }
    if (cls) {
        snprintf(err, 256, "internal: the cell classes given were built for other materials");
        return -1;
    }
    if (!(f->cls = cls_new(v, mats, err))) return -1;
    f->own_cls = 1;
    return 0;
}

void rc_frame_destroy(rc_frame *f) {
    if (f->own_cls) cls_free(f->cls);
    f->cls = NULL;
    f->own_cls = 0;
}

rc_scratch *rc_scratch_new(void) {
    return calloc(1, sizeof(rc_scratch));
}
void rc_scratch_free(rc_scratch *s) {
    free(s);
}

/* Per-ray context of the coherent walk. */
typedef struct ray_ctx {
    const rc_frame *f;
    const walk_ray *r;
    integ *I;
    rc_stats *st;
    coh_table *coh;
    rc_scratch *scratch;
} ray_ctx;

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
    coh_entry *e = x->f->opt.reuse ? coh_find(x->coh, cell) : NULL;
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
        e = coh_slot(x->coh, cell);
        e->cell = cell;
        e->epoch = x->coh->epoch;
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
    coh_entry *c = x->f->opt.reuse ? coh_find(x->coh, cell) : NULL;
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
        c = coh_slot(x->coh, cell);
        c->cell = cell;
        c->epoch = x->coh->epoch;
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

/* A complex cell (its corners span more than one slot) met along [w->t, w->t + len]: the cubic
 * along the ray decides. Most are crossed without meeting a boundary, which the Bernstein hull
 * shows without roots (exact splitting only: the paper's bisection keeps its own rules, reuse
 * included). Returns 1 when the ray terminated. */
static int complex_cell(ray_ctx *x, const walk *w, double len) {
    const vol *v = x->f->v;
    const walk_ray *r = x->r;
    x->st->cells_complex++;
    size_t id = vol_index(v, w->c[0], w->c[1], w->c[2]);
    float c[8];
    corners_at(v, id, c);
    double p[3];
    for (int k = 0; k < 3; k++) p[k] = r->p0[k] + w->t * r->v[k] - w->c[k];
    split_cubic q;
    split_cubic_from_cell(c, p, r->v, &q);
    if (x->f->opt.split != RC_SPLIT_EXACT) return complex_bisect(x, id, &q, w->t, len);
    int slot;
    if (split_one_slot(&q, len, &x->f->mats, &slot))
        return integ_add(x->I, x->f->mats.slot_mat[slot], len);
    return complex_exact(x, id, &q, w->t, len);
}

/* Walks the cells of mixed brick bc (index bi) between t0 and t1, reading each cell's class
 * from the shared table (filled on first use); the index into the brick's class bytes moves
 * with the walk. Returns 1 when the ray terminated. */
static int walk_cells(ray_ctx *x, const int bc[3], size_t bi, double t0, double t1) {
    const vol *v = x->f->v;
    const signed char *slot_mat = x->f->mats.slot_mat;
    const unsigned char *cells = cls_brick_cells(x->f->cls, bi, x->scratch->cells);
    int n[3] = {v->nx - 1, v->ny - 1, v->nz - 1}, lo[3], hi[3];
    for (int k = 0; k < 3; k++) {
        lo[k] = bc[k] * VOL_BRICK;
        hi[k] = lo[k] + VOL_BRICK < n[k] ? lo[k] + VOL_BRICK - 1 : n[k] - 1;
    }
    walk w;
    walk_begin(&w, x->r, t0, 1.0, lo, hi);
    int li = cls_cell_index(w.c[0], w.c[1], w.c[2]);
    const int dli[3] = {w.step[0], w.step[1] * VOL_BRICK, w.step[2] * VOL_BRICK * VOL_BRICK};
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
                    if (integ_add(x->I, m, len)) return 1;
                }
            } else if (complex_cell(x, &w, len)) {
                return 1;
            }
        }
        if (te >= t1 || !walk_next(&w, ax)) return 0;
        li += dli[ax];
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

/* The coherent algorithm along one clipped ray [t0, t1]: a walk over the brick grid; a blank
 * brick is passed - several at once when its distance says the bricks around it are blank too
 * (the walk restarts where the ray leaves them) -, a one-material brick integrated whole, any
 * other walked cell by cell. (Measured: one continuous cell walker that jumps over blank bricks
 * by counting crossings costs fewer instructions but runs 10-30 % slower than this brick-level
 * walk, which steps over an empty brick with one addition.) Returns 1 when terminated early. */
static int coherent_ray(ray_ctx *x, double t0, double t1) {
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
                if (walk_cells(x, w.c, bi, w.t, te)) return 1;
            } else if (slot_mat[cls] >= 0) {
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

/* Trilinear value at grid point q (grid units), clamped into the volume. */
static double trilinear(const vol *v, const double q[3]) {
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
    double x = fr[0], y = fr[1], z = fr[2];
    double a = s[0] + x * (s[1] - s[0]), b = s[2] + x * (s[3] - s[2]);
    double d = s[4] + x * (s[5] - s[4]), e = s[6] + x * (s[7] - s[6]);
    double ab = a + y * (b - a), de = d + y * (e - d);
    return ab + z * (de - ab);
}

/* The fixed-step algorithm: steps of `step` from the entry, each integrated in the material of
 * the trilinear value at its midpoint (the last step is the remainder). */
static int fixed_ray(ray_ctx *x, double t0, double t1) {
    const vol *v = x->f->v;
    double step = x->f->opt.step;
    double span = t1 - t0;
    double nsteps = ceil(span / step);
    for (double k = 0; k < nsteps; k++) {
        double ta = t0 + k * step, tb = ta + step < t1 ? ta + step : t1;
        double tm = 0.5 * (ta + tb), q[3];
        for (int a = 0; a < 3; a++) q[a] = x->r->p0[a] + tm * x->r->v[a];
        x->st->samples++;
        if (integ_add(x->I, mat_of(&x->f->mats, trilinear(v, q)), tb - ta)) return 1;
    }
    return 0;
}

void rc_render_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st, rc_scratch *s) {
    if (y0 < 0) y0 = 0;
    if (y1 > f->height) y1 = f->height;
    if (f->opt.algorithm == RC_REFERENCE) {
        rc_reference_tile(f, y0, y1, rgba, st);
        return;
    }
    const vol *v = f->v;
    const cam *c = &f->camera;
    double sp[3] = {v->sx, v->sy, v->sz}, lo[3] = {0, 0, 0}, hi[3];
    vol_extent(v, hi);
    coh_reset(&s->coh);
    /* Every ray comes from the camera formula itself, not from the previous ray plus a
     * constant: summed increments drift in the last bits, and a ray that the formula puts
     * exactly in a sample plane (axis-aligned views, data whose values sit on a material
     * boundary) must stay exactly in it, or its material can flip for the whole ray. Along the
     * ray, the plane crossings are still additions (walk.h). */
    const cls_table *C = f->cls;
    for (int j = y0; j < y1; j++) {
        double org[3], dir[3];
        walk_ray r;
        float *row = rgba + (size_t)j * f->width * 4;
        for (int i = 0; i < f->width; i++) {
            cam_ray(c, i, j, org, dir);
            integ I;
            integ_begin_depth(&I, &f->mats, f->stop_depth);
            st->rays++;
            double t0, t1;
            if (clip_ray(org, dir, lo, hi, &t0, &t1)) {
                st->rays_hit++;
                walk_ray_set(&r, org, dir, sp);
                ray_ctx x = {f, &r, &I, st, &s->coh, s};
                int stop = 0;
                if (f->opt.algorithm == RC_FIXED) {
                    stop = fixed_ray(&x, t0, t1);
                } else if (clip_ray(org, dir, C->occ_lo, C->occ_hi, &t0, &t1)) {
                    /* Only the box of the bricks that are not blank can change the pixel. */
                    stop = coherent_ray(&x, t0, t1);
                }
                if (stop) st->early_terminated++;
            }
            integ_end(&I, f->opt.background, row + (size_t)i * 4);
            st->segments += I.segments;
        }
    }
}
