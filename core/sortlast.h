/* sortlast.h - sort-last rendering of a volume cut into slabs along z (its slowest axis): which
 * samples each part holds, its frame, and the exact combination of the parts' pixels.
 *
 * A volume of nz samples has nz - 1 cells along z; part r of n owns the cells [a_r, b_r) with
 * a_r = r (nz-1) / n, so neighbouring parts share the sample plane at their cut (the one-sample
 * overlap a cell across the cut needs). A part also holds one ghost plane beyond each cut (when
 * the volume has one) so that gradients (central differences: shading, gradient opacity) are
 * those of the whole volume. Each part renders the whole image over a transparent background;
 * its rays are cut to its own slab (rc_frame_init_part).
 *
 * Combining, per pixel, in visibility order (the order the pixel's ray meets the slabs: up the
 * slabs when its direction in renderer space has dz > 0, down otherwise; a slab the ray misses
 * is the identity):
 *   composite      (C1, T1) o (C2, T2) = (C1 + T1 C2, T1 T2), with C the premultiplied colour
 *                  and T = 1 - alpha of a part's pixel (emission-absorption is exactly this);
 *   MIP / MinIP    the largest / smallest of the parts' values, then coloured once;
 *   average        the parts' means weighted by their paths' lengths (each part's integral
 *                  is the sum of its own cells', the cuts lying on cell planes), coloured once;
 *   isosurface     the part's pixel with the nearest hit (depth along the ray).
 * Then the background, once: RGB += T bg, alpha = 1 - T (1 - bg alpha) (DESIGN.md "Pixels").
 * The result equals the whole-volume render up to float rounding and early termination (each
 * part stops at min_transmittance of its own: never less exact than the whole).
 *
 * No MPI here (server/mpi_comm.c moves the buffers). All functions are thread-safe; memory is
 * the caller's unless said. */
#ifndef COHRAY_SORTLAST_H
#define COHRAY_SORTLAST_H

#include "render.h"

/* What part r of n holds. Samples [k0, k1] of the whole (ghosts included) go into the part's
 * volume; its own cells are [own0, own1) (whole's indices). */
typedef struct sl_slab {
    int k0, k1;     /* samples held */
    int own0, own1; /* cells owned */
    rc_part part;   /* for rc_frame_init_part, given the whole's spacing and extent */
} sl_slab;

/* Slab r of n of a whole volume of nx x ny x nz samples with spacing s. Returns 0, or -1 with
 * err filled (n < 1, r out of range, fewer cells than parts). */
int sl_slab_of(int nz, const double s[3], const double whole_ext[3], int r, int n, sl_slab *out,
               char err[256]);

/* A new volume of the whole's samples [k0, k1] along z (finished: range, bricks, histogram),
 * its placement unset (the frame takes the whole's). Caller frees with vol_free. NULL with err
 * filled when out of memory. For a loader that cannot read a slab alone. */
vol *sl_slab_volume(const vol *whole, int k0, int k1, char err[256]);

/* 1 when pixel (i, j) of frame f meets the slabs in increasing z (the ray's dz > 0 in the
 * renderer's space), 0 when in decreasing z. */
int sl_ascending(const rc_frame *f, int i, int j);

/* The parts' pixels combined in place into acc. n parts of npix pixels each: part p's RGBA in
 * rgba[p] (npix*4 floats, over a transparent background), for the isosurface its depth in
 * depth[p], for MIP / MinIP / average its values in value[p] and for the average its paths'
 * lengths in path[p] (rc_frame.value and .path; NULL where the mode has none); parts given in
 * slab order (p = 0 lowest z). The pixels are pixels first..first+npix-1 of f's image
 * (row-major), so that a compositor may take a band of rows. acc: npix*4 floats, premultiplied
 * over transparent. f is any part's frame (for the camera, the mode and the colours). */
void sl_combine(const rc_frame *f, int n, const float *const *rgba, const float *const *depth,
                const double *const *value, const double *const *path, long first, long npix,
                float *acc);

/* The background, once, over npix premultiplied pixels in place. */
void sl_background(float *px, long npix, const float bg[4]);

#endif
