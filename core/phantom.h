/* phantom.h - procedural test volumes, generated in memory at any size.
 *
 * An n^3 phantom (2 <= n <= 1024, spacing 1) puts sample (i, j, k) at the normalized point
 * u = (i, j, k) / (n - 1) in [0,1]^3.
 * PH_TANGENT  the paper's figure 2: in the cube [0.1, 0.9]^3 (value 60), sphere A at
 *             (0.3, 0.5, 0.5) and sphere B at (0.7, 0.5, 0.5), radius 0.2 each (150, 220),
 *             tangent at x = 0.5.
 * PH_NESTED   the paper's figure 3: in the same cube, a sphere of radius 0.35 (150) holding
 *             one of radius 0.18 (220), both centred at (0.5, 0.5, 0.5).
 * PH_ML       the Marschner-Lobb test signal over [-1,1]^3 (x = 2u - 1 ...), fM = 6,
 *             alpha = 0.25: f32, values in [0,1].
 * The sphere scenes are u8, 0 outside. Each shape's occupancy ramps linearly across its surface
 * over 1.5 samples, occ = clamp(0.5 - sd * (n-1) / 1.5, 0, 1) for the signed distance sd in
 * normalized units, so the trilinear surfaces are smooth, not staircases; shapes are painted in
 * order, v += (value - v) * occ, and the sample is round(v). core/phantom.c has the exact spec;
 * tests/test_phantom.c re-derives it.
 * Returns a finished volume (vol_finish done) owned by the caller, or NULL with err. */
#ifndef COHRAY_PHANTOM_H
#define COHRAY_PHANTOM_H

#include "volume.h"

typedef enum { PH_TANGENT = 0, PH_NESTED, PH_ML } ph_kind;

vol *ph_new(ph_kind kind, int n, char err[256]);
/* Only the slices k0..k1 (0 <= k0 < k1 <= n-1) of the same n^3 phantom, as an n x n x
 * (k1-k0+1) volume whose samples are exactly those slices of ph_new's (a slab for sort-last
 * rendering, core/sortlast.h, generated without the rest). */
vol *ph_new_slab(ph_kind kind, int n, int k0, int k1, char err[256]);

/* Parses "phantom:NAME[:N]" (NAME tangent, nested, ml; N default 128, 2..1024).
 * Returns 1 if s names a phantom (and fills kind, n), 0 if s is not a phantom spec, -1 (err
 * filled) when it starts with "phantom:" but is malformed. */
int ph_parse(const char *s, ph_kind *kind, int *n, char err[256]);

#endif
