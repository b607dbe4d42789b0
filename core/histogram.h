/* histogram.h - how a volume's sample values are distributed, for placing material ranges.
 *
 * Bins are equal-width over the volume's range [vmin, vmax] (vol_finish sets it): bin i of n
 * holds the samples with vmin + i*w <= value < vmin + (i+1)*w, w = (vmax - vmin)/n, and the last
 * bin also holds vmax. A constant volume has all its samples in bin 0. Pure functions of the
 * volume, thread-safe; the caller owns the counts array. */
#ifndef COHRAY_HISTOGRAM_H
#define COHRAY_HISTOGRAM_H

#include <stdint.h>

#include "volume.h"

/* Counts every sample of v (finished) into counts[0..bins-1], 1 <= bins <= VOL_HIST_BINS.
 * Returns 0, or -1 when bins is out of range. One pass over the samples. */
int vol_histogram(const vol *v, uint64_t *counts, int bins);

/* Sums fine[0..fine_bins-1] into out[0..bins-1]; bins must divide fine_bins. When fine_bins /
 * bins is a power of two the result is exactly a direct histogram with `bins` bins: the two bin
 * coordinates then differ by an exact power-of-two factor, and floor(floor(x*r)/r) = floor(x)
 * for integer r. Returns 0 or -1. */
int vol_hist_rebin(const uint64_t *fine, int fine_bins, uint64_t *out, int bins);

#endif
