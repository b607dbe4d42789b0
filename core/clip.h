/* clip.h - Cyrus-Beck clipping of a ray against the volume's box.
 *
 * For an axis-aligned box the Cyrus-Beck inequalities reduce to one slab per axis: the ray is
 * inside where every slab holds it. A direction component of zero keeps the ray inside or
 * outside that slab for all t, decided by the origin alone (no division by zero). Pure and
 * thread-safe. */
#ifndef COHRAY_CLIP_H
#define COHRAY_CLIP_H

/* Clips org + t*dir, t >= 0, to the box [lo, hi]. Returns 1 and sets [*t0, *t1] when the ray
 * meets the box along a piece of positive length (a ray starting inside gets *t0 = 0); returns
 * 0 for a miss, for a ray touching only an edge or a face (zero length), or for a box behind
 * the origin. */
int clip_ray(const double org[3], const double dir[3], const double lo[3], const double hi[3],
             double *t0, double *t1);

#endif
