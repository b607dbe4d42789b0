/* slice.h - 2D slices of a volume along one of its index axes, resampled exactly: every pixel is
 * the volume's trilinear interpolant (volume.h) at the pixel centre's continuous index, and
 * windowed to grey for display (window / level, as radiology viewers give them).
 *
 * The plane: `axis` 0, 1, 2 (index axis i, j or k) at continuous index `index` in
 * [0, n_axis - 1] (a fractional index is the linear blend of the two slices beside it, as the
 * trilinear interpolant is). Its in-plane axes (u, v) are the other two index axes in order:
 * axis 0 -> (j, k), axis 1 -> (i, k), axis 2 -> (i, j). Pixel column c (0..width-1) sits at
 * u = c (nu - 1) / (width - 1) and row r (0..height-1, row 0 first in memory) at
 * v = r (nv - 1) / (height - 1): the first and last pixels are on the first and last samples (a
 * side of 1 pixel sits at the middle). So with width = nu and height = nv the slice is the
 * samples themselves, unblended.
 *
 * Memory: callers own every buffer. Thread-safety: all functions only read the volume
 * (thread-safe on a finished volume). */
#ifndef COHRAY_SLICE_H
#define COHRAY_SLICE_H

#include <stddef.h>
#include <stdint.h>

#include "volume.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Largest side of a slice image. */
#define SLICE_MAX_DIM 2048

/* What slice_resample refuses (err filled too). */
#define SLICE_EAXIS  (-1) /* axis not 0..2 */
#define SLICE_EINDEX (-2) /* index not finite or outside [0, n_axis - 1] */
#define SLICE_ESIZE  (-3) /* width or height not in 1..SLICE_MAX_DIM */

/* The in-plane index axes (u, v) of a slice along axis (0..2). */
void slice_plane_axes(int axis, int *u, int *v);

/* The default image size of a slice along axis: square pixels of the smaller in-plane spacing,
 * the first and last samples on the first and last pixels (width = round(extent_u / p) + 1 and
 * the same for v), each side capped at SLICE_MAX_DIM (the other then scaled to keep the aspect).
 * The aspect alone for one side given: pass *w or *h nonzero to keep it and get the other. */
void slice_default_size(const vol *v, int axis, int *w, int *h);

/* Fills out[width * height] (row r's pixels at out[r * width ...]) with the trilinear values of
 * the plane described in the file comment. Returns 0, or SLICE_E* with err filled. */
int slice_resample(const vol *v, int axis, double index, int width, int height, float *out,
                   char err[256]);

/* Grey levels of values: round(255 * clamp((x - (level - window / 2)) / window, 0, 1)), window
 * > 0 (the caller checks). */
void slice_window(const float *x, size_t n, double window, double level, uint8_t *grey);

#ifdef __cplusplus
}
#endif
#endif
