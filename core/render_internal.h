/* render_internal.h - what the tile renderer (render.c) shares with the coherent traversal
 * (coherent.c) and the reference (reference.c): nothing outside core/ uses it. */
#ifndef COHRAY_RENDER_INTERNAL_H
#define COHRAY_RENDER_INTERNAL_H

#include "coherence.h"
#include "integrate.h"
#include "render.h"
#include "walk.h"

#define RC_GRAD_SIZE 4096 /* a power of two */

/* A worker's scratch (rc_scratch_new): the tile's coherence table, and a brick's cell classes
 * when another thread is filling the shared ones. */
struct rc_scratch {
    coh_table coh;
    unsigned char cells[CLS_CELLS];
    /* Corner gradients of the cells varying pieces were shaded in, in shading space
     * (coherent.c): a direct-mapped table keyed by cell, valid for the tile's coh epoch, so
     * the next ray through a cell (the left neighbour, the row above) reuses its gradients
     * instead of gathering the 4x4x4 samples again. gepoch: the epoch last seen (a wrap of the
     * counter clears the table). Kept as a piece reads them: by component (G[a][corner], what
     * the gradient's cubics are built from) and with the largest magnitude. */
    uint32_t gepoch;
    struct rc_grad {
        uint64_t cell;
        uint32_t epoch;
        double gmax; /* the largest corner gradient's magnitude */
        double G[3][8];
    } grad[RC_GRAD_SIZE];
    /* MIP and MinIP (modes.c): where, in grid units, the worker's last ray found its extreme.
     * Any point seeds the next ray (its value where this ray passes nearest is one the ray
     * reaches), so it is never invalid, only a better or worse seed. */
    double ext_at[3];
};

/* One ray of a tile: what its algorithm reads and writes. */
typedef struct ray_ctx {
    const rc_frame *f;
    const walk_ray *r;
    const double *dir; /* the ray's unit direction, world units (the headlight is -dir) */
    double l[3];       /* the headlight in shading space (rc_shade_light) */
    integ *I;
    rc_stats *st;
    rc_scratch *scratch;
} ray_ctx;

/* How a slot is integrated (rc_frame.slot_kind): not at all, in closed form as one material, or
 * as a varying piece by quadrature (a transfer-function ramp; with shading or gradient opacity,
 * every slot that is not a gap). */
enum { KIND_GAP = 0, KIND_FLAT = 1, KIND_VARY = 2 };

/* A ramp whose opacity reaches this is watched for its extinction's pole (rc_frame.slot_pole):
 * below it, 1 - a stays within a factor 2 of its smallest over the whole ramp. */
#define RC_POLE_OPACITY 0.5

/* The tangent of the cone within which a shaded part's normal is taken by one rule unchecked
 * (coherent.c, SHADE_GENTLE): a frame's constant, rc_frame.shade_cone. */
double rc_shade_cone(const rc_shading *sh);

/* The coherent algorithm along the ray's clipped interval [t0, t1] (coherent.c). Returns 1 when
 * the ray terminated early. */
int rc_coherent_ray(ray_ctx *x, double t0, double t1);

/* The single-value modes (modes.c). rc_extreme_ray: the ray's largest value (sign +1) or
 * smallest (sign -1) into *best, which holds the extreme so far (-inf / +inf at first); 1 when
 * nothing further along can change it. rc_average_ray: the mean of the value over [t0, t1]
 * (t0 < t1), within the bounds of the values along it. rc_iso_ray: the first t where the value
 * crosses the iso value, NaN for none. rc_fixed_ray: the fixed-step algorithm in
 * any mode: composite integrates into x->I (returns 1 when it terminated early); the others put
 * their value (the extreme, the average, the hit's t, NaN for none) in *value. rc_value_pixel /
 * rc_iso_pixel: a pixel from a value (NaN: the background) / from an isosurface hit at t. */
int rc_extreme_ray(ray_ctx *x, double t0, double t1, int sign, double *best);
double rc_average_ray(ray_ctx *x, double t0, double t1);
double rc_iso_ray(ray_ctx *x, double t0, double t1);
int rc_fixed_ray(ray_ctx *x, double t0, double t1, double *value);
/* The four ray functions built again for x86-64-v3 (modes.c's second build, Makefile): the same
 * results, bit for bit, for a CPU that runs them (rc_frame.simd at RC_SIMD_AVX2 or above). */
int rc_extreme_ray_v3(ray_ctx *x, double t0, double t1, int sign, double *best);
double rc_average_ray_v3(ray_ctx *x, double t0, double t1);
double rc_iso_ray_v3(ray_ctx *x, double t0, double t1);
int rc_fixed_ray_v3(ray_ctx *x, double t0, double t1, double *value);
void rc_value_pixel(const rc_frame *f, double v, float out[4]);
void rc_iso_pixel(const rc_frame *f, const walk_ray *r, const double dir[3], double t,
                  float out[4]);

/* Shading space: where shading and gradient opacity take the gradient and the headlight (toward
 * the eye, from the ray's direction dir): the world for a placement that is not a rotation
 * (render.h gmap), else the renderer's space as it is (a rotation keeps n.l and |g|).
 * rc_shade_grad maps a gradient there in place; rc_shade_light gives the headlight, once per
 * ray (ray_ctx.l). */
static inline void rc_shade_grad(const rc_frame *f, double g[3]) {
    if (!f->gmap) return;
    double h[3] = {g[0], g[1], g[2]};
    for (int k = 0; k < 3; k++) g[k] = f->gm[k][0] * h[0] + f->gm[k][1] * h[1] + f->gm[k][2] * h[2];
}

static inline void rc_shade_light(const rc_frame *f, const double dir[3], double l[3]) {
    for (int k = 0; k < 3; k++)
        l[k] = f->gmap ? -(f->dm[k][0] * dir[0] + f->dm[k][1] * dir[1] + f->dm[k][2] * dir[2])
                       : -dir[k];
}

/* The exact reference renderer for rows [y0, y1) (reference.c). */
void rc_reference_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st);

#endif
