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

#include "clip.h"
#include "render_internal.h"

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
    f->simd = rc_simd_detect();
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

rc_simd rc_simd_detect(void) {
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx512f")) return RC_SIMD_AVX512;
    if (__builtin_cpu_supports("avx2")) return RC_SIMD_AVX2;
    return RC_SIMD_BASE;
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

/* Has the caller asked the tile to stop? One relaxed load per ray: nothing next to a ray. */
static int cancelled(const rc_frame *f) {
    return f->cancel && atomic_load_explicit(f->cancel, memory_order_relaxed);
}

int rc_render_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st, rc_scratch *s) {
    if (y0 < 0) y0 = 0;
    if (y1 > f->height) y1 = f->height;
    if (y1 <= y0) return 0;
    if (f->opt.algorithm == RC_REFERENCE) {
        /* A row at a time, so that a cancel waits for one row at most. */
        for (int j = y0; j < y1; j++) {
            if (cancelled(f)) return j - y0;
            rc_reference_tile(f, j, j + 1, rgba, st);
        }
        return y1 - y0;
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
            if (cancelled(f)) return j - y0;
            cam_ray(c, i, j, org, dir);
            integ I;
            integ_begin_depth(&I, &f->mats, f->stop_depth);
            st->rays++;
            double t0, t1;
            if (clip_ray(org, dir, lo, hi, &t0, &t1)) {
                st->rays_hit++;
                walk_ray_set(&r, org, dir, sp);
                ray_ctx x = {f, &r, &I, st, s};
                int stop = 0;
                if (f->opt.algorithm == RC_FIXED) {
                    stop = fixed_ray(&x, t0, t1);
                } else if (clip_ray(org, dir, C->occ_lo, C->occ_hi, &t0, &t1)) {
                    /* Only the box of the bricks that are not blank can change the pixel. */
                    stop = rc_coherent_ray(&x, t0, t1);
                }
                if (stop) st->early_terminated++;
            }
            integ_end(&I, f->opt.background, row + (size_t)i * 4);
            st->segments += I.segments;
        }
    }
    return y1 - y0;
}
