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
#include "optics.h"
#include "render_internal.h"

void rc_options_default(rc_options *o) {
    memset(o, 0, sizeof *o);
    o->algorithm = RC_COHERENT;
    o->split = RC_SPLIT_EXACT;
    o->step = 0.5;
    o->bisect_tol = 0.01;
    o->min_transmittance = RC_DEFAULT_MIN_TRANSMITTANCE;
    /* Measured: with Newton started from the cubic Hermite guess of its own bracket, a
     * neighbour's split point saves less than the table lookups and the cache lines they cost
     * (make bench: 2-3 % more cycles on the CT and MRI scenes with it). Available, not default. */
    o->reuse = 0;
    o->background[3] = 1;
    o->shading.ambient = 0.1; /* VTK's defaults; off until on is set */
    o->shading.diffuse = 0.7;
    o->shading.specular = 0.2;
    o->shading.power = 10;
}

static const char *const alg_names[] = {"coherent", "fixed", "reference"};
static const char *const mode_names[] = {"composite", "mip", "minip", "average", "isosurface"};

const char *rc_mode_name(rc_mode m) {
    return (unsigned)m < 5 ? mode_names[m] : "?";
}
int rc_mode_parse(const char *s, rc_mode *out) {
    for (int i = 0; i < 5; i++)
        if (strcmp(s, mode_names[i]) == 0) return *out = (rc_mode)i, 0;
    return -1;
}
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
    a->pieces += s->pieces;
}

int rc_frame_init(rc_frame *f, const vol *v, const cam_params *cp, const mat_set *mats,
                  const rc_options *opt, int width, int height, char err[256]) {
    return rc_frame_init_shared(f, v, cp, mats, opt, width, height, NULL, err);
}

/* The frame's clipping in the renderer's space and its gradient map (render.h), from the
 * camera's placement. A world plane (x - P).n >= 0 holds at x = origin + D q exactly when
 * (q - inv (P - origin)).(D^T n) >= 0. */
static void map_plane(rc_frame *f, const double P[3], const double n[3]) {
    const cam *c = &f->camera;
    double *q = f->clip_point[f->nclip], *m = f->clip_normal[f->nclip];
    f->nclip++;
    if (!c->mapped) {
        memcpy(q, P, 3 * sizeof *q);
        memcpy(m, n, 3 * sizeof *m);
        return;
    }
    cam_to_space(c, P, q);
    for (int k = 0; k < 3; k++) m[k] = c->d[0][k] * n[0] + c->d[1][k] * n[1] + c->d[2][k] * n[2];
}

static void frame_space(rc_frame *f, const rc_clip *cl) {
    const cam *c = &f->camera;
    f->nclip = 0;
    for (int i = 0; i < cl->nplanes; i++) map_plane(f, cl->point[i], cl->normal[i]);
    if (cl->crop && !c->mapped) {
        f->crop = 1;
        memcpy(f->crop_lo, cl->crop_lo, sizeof f->crop_lo);
        memcpy(f->crop_hi, cl->crop_hi, sizeof f->crop_hi);
    } else if (cl->crop) {
        for (int k = 0; k < 3; k++) {
            double n[3] = {0, 0, 0};
            n[k] = 1;
            map_plane(f, cl->crop_lo, n);
            n[k] = -1;
            map_plane(f, cl->crop_hi, n);
        }
    }
    f->gmap = 0;
    if (!c->mapped) return;
    double e = 0; /* how far D^T D is from the identity */
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double s = 0;
            for (int k = 0; k < 3; k++) s += c->d[k][a] * c->d[k][b];
            e = fmax(e, fabs(s - (a == b)));
        }
    if (e <= 1e-12) return;
    f->gmap = 1;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) f->gm[a][b] = c->inv[b][a], f->dm[a][b] = c->d[a][b];
}

static int frame_init(rc_frame *f, const vol *v, const rc_part *part, const cam_params *cp,
                      const mat_set *mats, const rc_options *opt, int width, int height,
                      cls_table *cls, char err[256]);

int rc_frame_init_shared(rc_frame *f, const vol *v, const cam_params *cp, const mat_set *mats,
                         const rc_options *opt, int width, int height, cls_table *cls,
                         char err[256]) {
    return frame_init(f, v, NULL, cp, mats, opt, width, height, cls, err);
}

int rc_frame_init_part(rc_frame *f, const vol *v, const rc_part *part, const cam_params *cp,
                       const mat_set *mats, const rc_options *opt, int width, int height,
                       char err[256]) {
    memset(f, 0, sizeof *f);
    if (opt->algorithm != RC_COHERENT) {
        snprintf(err, 256, "algorithm: a part of a volume renders with coherent only");
        return -1;
    }
    for (int k = 0; k < 3; k++)
        if (!(isfinite(part->whole_ext[k]) && isfinite(part->offset[k]) &&
              part->lo[k] <= part->hi[k])) {
            snprintf(err, 256, "internal: a part's box must be finite, lo <= hi");
            return -1;
        }
    return frame_init(f, v, part, cp, mats, opt, width, height, NULL, err);
}

/* A part's camera: the whole's rays, in v's renderer space (whole = offset + v's): the placement
 * world <- whole is p = origin + d q, so world <- v has origin + d offset. Without a placement
 * the map is the identity with that origin, which moves each ray's origin by -offset only. */
static void part_space(cam *c, const double off[3]) {
    if (!c->mapped) {
        c->mapped = 1;
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) c->d[a][b] = c->inv[a][b] = a == b;
        memcpy(c->origin, off, sizeof c->origin);
        return;
    }
    for (int k = 0; k < 3; k++)
        c->origin[k] += c->d[k][0] * off[0] + c->d[k][1] * off[1] + c->d[k][2] * off[2];
}

static int frame_init(rc_frame *f, const vol *v, const rc_part *part, const cam_params *cp,
                      const mat_set *mats, const rc_options *opt, int width, int height,
                      cls_table *cls, char err[256]) {
    memset(f, 0, sizeof *f);
    if (!v || !cp || !mats || !opt) {
        /* A model with no materials is an empty mat_set (nb 0), not NULL. */
        snprintf(err, 256, "internal: a frame needs a volume, camera, material set and options");
        return -1;
    }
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
    if ((unsigned)opt->mode > RC_MODE_ISO) {
        snprintf(err, 256, "mode: unknown (%d)", (int)opt->mode);
        return -1;
    }
    if (opt->mode == RC_MODE_ISO && !isfinite(opt->iso)) {
        snprintf(err, 256, "iso must be a finite number");
        return -1;
    }
    const rc_shading *sh = &opt->shading;
    if (sh->on && !(sh->ambient >= 0 && sh->diffuse >= 0 && sh->specular >= 0 &&
                    isfinite(sh->ambient + sh->diffuse + sh->specular) && sh->power > 0 &&
                    isfinite(sh->power))) {
        snprintf(err, 256,
                 "shading: ambient, diffuse and specular must be >= 0, "
                 "specular_power > 0, all finite");
        return -1;
    }
    const rc_clip *cl = &opt->clip;
    if (cl->nplanes < 0 || cl->nplanes > RC_CLIP_MAX) {
        snprintf(err, 256, "clip_planes: at most %d planes", RC_CLIP_MAX);
        return -1;
    }
    for (int i = 0; i < cl->nplanes; i++) {
        double n2 = 0;
        for (int k = 0; k < 3; k++) {
            if (!isfinite(cl->point[i][k]) || !isfinite(cl->normal[i][k])) n2 = NAN;
            n2 += cl->normal[i][k] * cl->normal[i][k];
        }
        if (!(n2 > 0)) {
            snprintf(err, 256,
                     "clip_planes[%d]: point and normal must be finite, the normal "
                     "nonzero",
                     i);
            return -1;
        }
    }
    for (int k = 0; cl->crop && k < 3; k++)
        if (!(isfinite(cl->crop_lo[k]) && isfinite(cl->crop_hi[k]) &&
              cl->crop_lo[k] < cl->crop_hi[k])) {
            snprintf(err, 256, "crop: need finite lo < hi on each axis");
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
    if (part) memcpy(ext, part->whole_ext, sizeof ext);
    if (cam_setup(&f->camera, cp, ext, width, height, err) != 0) return -1;
    if (part) {
        part_space(&f->camera, part->offset);
        f->part = 1;
        memcpy(f->part_lo, part->lo, sizeof f->part_lo);
        memcpy(f->part_hi, part->hi, sizeof f->part_hi);
    }
    frame_space(f, cl);
    f->v = v;
    f->mats = *mats;
    /* Composite: transparent slots side by side are one (the isosurface keeps them: it colours
     * its surface by the transfer function even where it is clear). */
    if (opt->mode == RC_MODE_COMPOSITE) mat_merge_gaps(&f->mats);
    f->opt = *opt;
    f->width = width;
    f->height = height;
    f->stop_depth = integ_stop_depth(opt->min_transmittance);
    if (opt->shading.on && opt->min_transmittance > 0) {
        /* Shaded light may exceed 1: the rest of a ray can change a pixel by T times the
         * brightest emitted colour, so the ray goes on until that is below the threshold. */
        double e = opt->shading.ambient + opt->shading.diffuse + opt->shading.specular;
        if (e > 1) f->stop_depth = integ_stop_depth(opt->min_transmittance / e);
    }
    double box[3];
    vol_extent(v, box);
    f->thin = RC_THIN * sqrt(box[0] * box[0] + box[1] * box[1] + box[2] * box[2]);
    f->simd = rc_simd_detect();
    f->wtab = optics_wtab();
    f->spec_ipow = optics_power_int(opt->shading.power);
    f->shade_cone = rc_shade_cone(&opt->shading);
    int vary_all = opt->shading.on || f->mats.ngrad > 0;
    for (int k = 0; k <= f->mats.nb; k++) {
        int m = f->mats.slot_mat[k];
        f->slot_kind[k] = m == MAT_GAP ? KIND_GAP : m >= 0 && !vary_all ? KIND_FLAT : KIND_VARY;
        f->slot_pole[k] =
            m == MAT_RAMP && fmax(f->mats.ramp[k].a0, f->mats.ramp[k].a1) >= RC_POLE_OPACITY;
    }
    for (int c = 0; c < 256; c++)
        f->brick_cells[c] = c == CLS_MIXED || (c <= f->mats.nb && f->slot_kind[c] == KIND_VARY);
    /* The cell classes: of the optical model (composite), of the surface (isosurface); the
     * other modes walk the volume's own brick min/max. */
    if (opt->algorithm != RC_COHERENT || !rc_uses_classes(opt->mode)) return 0;
    rc_traversal_model(mats, opt, &f->cls_model);
    if (cls && !cls_matches(cls, v, &f->cls_model)) {
        snprintf(err, 256, "internal: the cell classes given were built for other materials");
        return -1;
    }
    if (cls) {
        f->cls = cls;
    } else {
        if (!(f->cls = cls_new(v, &f->cls_model, err))) return -1;
        f->own_cls = 1;
    }
    /* Composite and isosurface on a whole volume: the first tile builds the occupancy map (a
     * frame too small for it, or out of memory for it, walks from the occupied box, or the
     * box, instead). */
    occ_init(&f->occ, !part ? f->cls : NULL, &f->camera);
    return 0;
}

int rc_uses_classes(rc_mode mode) {
    return mode == RC_MODE_COMPOSITE || mode == RC_MODE_ISO;
}

void rc_traversal_model(const mat_set *mats, const rc_options *opt, mat_set *out) {
    if (opt->mode != RC_MODE_ISO) {
        *out = *mats;
        mat_merge_gaps(out);
        return;
    }
    /* One boundary, the iso value: a cell is "complex" exactly when the surface may pass
     * through it; both sides are gaps, so the brick walk leaps over either. */
    memset(out, 0, sizeof *out);
    out->nb = 1;
    out->bd[0] = opt->iso;
    float b = (float)opt->iso;
    if ((double)b > opt->iso) b = nextafterf(b, -INFINITY);
    out->b[0] = b;
    out->slot_mat[0] = out->slot_mat[1] = MAT_GAP;
}

rc_simd rc_simd_detect(void) {
    __builtin_cpu_init();
    /* The AVX2 level is x86-64-v3, which modes.c's second build needs. Clang 14 (the fuzz
     * builds) does not know that name, nor F16C, LZCNT or MOVBE, which every CPU with the four
     * it does know also has. */
#ifdef __clang__
    int v3 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("bmi") &&
             __builtin_cpu_supports("bmi2") && __builtin_cpu_supports("fma");
#else
    int v3 = __builtin_cpu_supports("x86-64-v3");
#endif
    if (!v3) return RC_SIMD_BASE;
    return __builtin_cpu_supports("avx512f") ? RC_SIMD_AVX512 : RC_SIMD_AVX2;
}

void rc_frame_destroy(rc_frame *f) {
    occ_destroy(&f->occ);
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

/* The frame's clip planes (keep (x - point).normal >= 0) and crop box, in the renderer's space,
 * narrow [*t0, *t1] of the ray org + t dir. Returns 0 when nothing is left. */
static int clip_cut(const rc_frame *f, const double org[3], const double dir[3], double *t0,
                    double *t1) {
    for (int i = 0; i < f->nclip; i++) {
        double num = 0, den = 0;
        for (int k = 0; k < 3; k++) {
            num += (org[k] - f->clip_point[i][k]) * f->clip_normal[i][k];
            den += dir[k] * f->clip_normal[i][k];
        }
        if (den == 0) {
            if (num < 0) return 0;
        } else if (den > 0) {
            double t = -num / den;
            if (t > *t0) *t0 = t;
        } else {
            double t = -num / den;
            if (t < *t1) *t1 = t;
        }
    }
    if (f->crop) {
        double a, b;
        if (!clip_ray(org, dir, f->crop_lo, f->crop_hi, &a, &b)) return 0;
        if (a > *t0) *t0 = a;
        if (b < *t1) *t1 = b;
    }
    return *t0 < *t1;
}

/* modes.c's ray function `name` for frame f: its x86-64-v3 build where the CPU runs it. */
#define MODES(f, name) ((f)->simd >= RC_SIMD_AVX2 ? name##_v3 : name)

/* One ray of a frame in its mode, into px (and its depth). */
static void render_ray(const rc_frame *f, const occ_map *om, int i, int j, const double org[3],
                       const double dir[3], float *px, float *depth, double *vout, double *pout,
                       rc_stats *st, rc_scratch *s) {
    const vol *v = f->v;
    double sp[3] = {v->sx, v->sy, v->sz}, lo[3] = {0, 0, 0}, hi[3], t0 = 0, t1 = 0;
    double value = NAN;
    vol_extent(v, hi);
    rc_mode mode = f->opt.mode;
    walk_ray r;
    integ I;
    integ_begin_depth(&I, &f->mats, f->stop_depth);
    ray_ctx x = {f, &r, dir, {0, 0, 0}, &I, st, s};
    st->rays++;
    int in = clip_ray(org, dir, lo, hi, &t0, &t1);
    if (in) st->rays_hit++;
    if (in && (f->nclip || f->crop)) in = clip_cut(f, org, dir, &t0, &t1);
    if (in && f->part) {
        double a, b;
        in = clip_ray(org, dir, f->part_lo, f->part_hi, &a, &b);
        if (in && a > t0) t0 = a;
        if (in && b < t1) t1 = b;
        in = in && t0 < t1;
    }
    in = in && t1 - t0 > f->thin;
    if (in) {
        /* Only for a ray that meets the volume: on the CT's orthographic views two rays in
         * three miss it. */
        walk_ray_set(&r, org, dir, sp);
        rc_shade_light(f, dir, x.l);
        int stop = 0;
        if (f->opt.algorithm == RC_FIXED) {
            stop = MODES(f, rc_fixed_ray)(&x, t0, t1, &value) && mode == RC_MODE_COMPOSITE;
        } else if (mode == RC_MODE_MIP || mode == RC_MODE_MINIP) {
            int sign = mode == RC_MODE_MIP ? 1 : -1;
            value = sign * -INFINITY;
            stop = MODES(f, rc_extreme_ray)(&x, t0, t1, sign, &value);
            if (isinf(value)) value = NAN;
        } else if (mode == RC_MODE_AVERAGE) {
            value = MODES(f, rc_average_ray)(&x, t0, t1);
            if (pout) *pout = t1 - t0;
        } else {
            /* Composite: only the box of the bricks that are not blank can change the pixel,
             * and within it the occupancy map's interval. The isosurface is not clipped to that
             * box (which side of iso the ray comes from is a brick's class outside it, and a
             * crossing can lie exactly on its face), only to the map's interval: the bricks in
             * front of its first brick the surface may pass through (mixed) lie all on one
             * side, as two bricks on either side cannot touch (they share samples), so the
             * walk starts on the side it would have reached there. */
            double o0, o1;
            if (mode == RC_MODE_ISO) {
                double a = t0, b = t1;
                if (om) occ_clip(om, i, j, &a, &b);
                if (a < b) value = MODES(f, rc_iso_ray)(&x, a, b);
            } else if (clip_ray(org, dir, f->cls->occ_lo, f->cls->occ_hi, &o0, &o1)) {
                o0 = o0 > t0 ? o0 : t0;
                o1 = o1 < t1 ? o1 : t1;
                if (om) occ_clip(om, i, j, &o0, &o1);
                if (o0 < o1) stop = rc_coherent_ray(&x, o0, o1);
            }
        }
        if (stop) st->early_terminated++;
    }
    if (mode == RC_MODE_COMPOSITE) {
        integ_end(&I, f->opt.background, px);
        st->segments += I.segments;
    } else if (mode == RC_MODE_ISO) {
        if (isnan(value))
            rc_value_pixel(f, NAN, px);
        else
            rc_iso_pixel(f, &r, dir, value, px);
        if (depth) *depth = (float)value;
    } else {
        rc_value_pixel(f, value, px);
        if (vout) *vout = value;
    }
}

void rc_value_color(const rc_frame *f, double v, float out[4]) {
    rc_value_pixel(f, v, out);
}

/* Has the caller asked the tile to stop? One relaxed load per ray: nothing next to a ray. */
static int cancelled(const rc_frame *f) {
    return f->cancel && atomic_load_explicit(f->cancel, memory_order_relaxed);
}

/* The tile's rows into rgba; counters into *st, which is the tile's own local copy: the
 * caller's stats of neighbouring tiles share cache lines, and counting into them from two
 * threads at once (one increment per cell) would bounce those lines between the cores.
 * Returns the rows rendered in full (fewer when f->cancel was raised). */
static int render_rows(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st,
                       rc_scratch *s) {
    if (f->opt.algorithm == RC_REFERENCE) {
        /* A row at a time, so that a cancel waits for one row at most. */
        for (int j = y0; j < y1; j++) {
            if (cancelled(f)) return j - y0;
            rc_reference_tile(f, j, j + 1, rgba, st);
        }
        return y1 - y0;
    }
    const cam *c = &f->camera;
    const occ_map *om = occ_ready((occ_map *)&f->occ); /* the map's own state is atomic */
    coh_reset(&s->coh);
    /* Every ray comes from the camera formula itself, not from the previous ray plus a
     * constant: summed increments drift in the last bits, and a ray that the formula puts
     * exactly in a sample plane (axis-aligned views, data whose values sit on a material
     * boundary) must stay exactly in it, or its material can flip for the whole ray. Along the
     * ray, the plane crossings are still additions (walk.h). */
    for (int j = y0; j < y1; j++) {
        float *row = rgba + (size_t)j * f->width * 4;
        float *drow = f->depth ? f->depth + (size_t)j * f->width : NULL;
        rc_mode m = f->opt.mode;
        int valued = m == RC_MODE_MIP || m == RC_MODE_MINIP || m == RC_MODE_AVERAGE;
        double *vrow = f->value && valued ? f->value + (size_t)j * f->width : NULL;
        double *prow = f->path && m == RC_MODE_AVERAGE ? f->path + (size_t)j * f->width : NULL;
        for (int i = 0; i < f->width; i++) {
            if (cancelled(f)) return j - y0;
            double org[3], dir[3];
            cam_ray(c, i, j, org, dir);
            if (prow) prow[i] = 0; /* a ray that meets nothing has no path */
            render_ray(f, om, i, j, org, dir, row + (size_t)i * 4, drow ? drow + i : NULL,
                       vrow ? vrow + i : NULL, prow ? prow + i : NULL, st, s);
        }
    }
    return y1 - y0;
}

int rc_render_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st, rc_scratch *s) {
    if (y0 < 0) y0 = 0;
    if (y1 > f->height) y1 = f->height;
    if (y1 <= y0) return 0;
    rc_stats local;
    memset(&local, 0, sizeof local);
    int rows = render_rows(f, y0, y1, rgba, &local, s);
    rc_stats_add(st, &local);
    return rows;
}
