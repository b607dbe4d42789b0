/* occupancy.h - per block of pixels, where along its rays a frame can meet anything that is not
 * blank: a lower bound of where each ray enters its first brick that is not blank, and an upper
 * bound of where it leaves its last.
 *
 * The composite walk clips each ray to the box of the bricks that are not blank (classes.h); a
 * ray still steps through the blank bricks between that box's faces and the object (on the CT's
 * views, 60 % of all blank brick steps lie in front of the first brick that is not blank and 20 %
 * behind the last). Per frame, every edge brick (classes.h: not blank, touching a blank one or
 * the border) is projected as the sphere around it: its pixels' bounding rectangle, widened,
 * takes the least distance of the sphere as a lower bound and the greatest as an upper bound, in
 * blocks of OCC_BLOCK x OCC_BLOCK pixels. A ray's first and last bricks that are not blank are
 * edge bricks that its pixel lies under (it enters the first from a blank brick or from outside
 * the volume, and leaves the last likewise), so its interval within [lo, hi] of its block holds
 * every brick that can change its pixel; the walk starts at lo and stops at hi. A ray that starts
 * inside what is not blank (a perspective eye inside the volume) has no first such brick to
 * enter: such a frame's rays get no lower bound, only the upper one. A clip plane or crop box
 * only moves a ray's start later along the same line, which keeps both bounds. Conservative by
 * construction (the sphere holds the brick, the rectangle holds the sphere's image); the tests
 * check it against an exact brick walk. The isosurface uses it too: under its classes the
 * bricks that are not blank are those the surface may pass through.
 *
 * Distances are the ray parameter of cam_ray (a world length): from the image plane along the
 * view direction for an orthographic camera, from the eye for a perspective one.
 *
 * Built, memory and all, by the frame's first tile (occ_ready), so that its cost is the render's
 * and the other workers do not wait: a tile that starts while another thread builds it renders
 * without it. Nothing is allocated before: a frame that cannot have it costs nothing, and a
 * failed allocation (the map is only a saving) leaves the rays to walk from the occupied box.
 *
 * Memory: the map is the frame's (occ_init, no allocation; occ_destroy frees what occ_ready
 * allocated). It borrows the classes and the volume, which must outlive it. occ_ready is
 * thread-safe; a map it returns is read-only. */
#ifndef COHRAY_OCCUPANCY_H
#define COHRAY_OCCUPANCY_H

#include <stdatomic.h>

#include "camera.h"
#include "classes.h"

#define OCC_BLOCK 4 /* pixels per block side */

typedef struct occ_map {
    atomic_int state;     /* OCC_OFF, or OCC_TODO -> OCC_BUILDING -> OCC_READY (or OCC_OFF) */
    const cls_table *cls; /* borrowed (and its volume) */
    cam c;                /* the frame's, image size included */
    int bw, bh;           /* blocks across and down */
    double *lo, *hi;      /* per block: bounds of the ray parameter (lo > hi: nothing to meet) */
} occ_map;

enum { OCC_OFF = 0, OCC_TODO, OCC_BUILDING, OCC_READY };

/* A map to be built for the rays of camera c through the volume of classes t; or, with t NULL,
 * none (OCC_OFF). Also OCC_OFF when not worth it: an image of fewer pixels than t has edge
 * bricks, where projecting them would cost more than the rays' blank steps. */
void occ_init(occ_map *m, const cls_table *t, const cam *c);
void occ_destroy(occ_map *m);

/* The built map (built now by the caller when no thread has started it), or NULL while another
 * thread builds it, or when there is none. */
const occ_map *occ_ready(occ_map *m);

/* Narrows [*t0, *t1] of pixel (i, j)'s ray by its block's bounds (a built map). */
static inline void occ_clip(const occ_map *m, int i, int j, double *t0, double *t1) {
    size_t b = (size_t)(j / OCC_BLOCK) * m->bw + (size_t)(i / OCC_BLOCK);
    if (m->lo[b] > *t0) *t0 = m->lo[b];
    if (m->hi[b] < *t1) *t1 = m->hi[b];
}

#endif
