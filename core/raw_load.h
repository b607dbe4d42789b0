/* raw_load.h - headerless sample files, described by whoever lists them (a catalog entry in
 * the config: dims, type, byte order, header bytes to skip; see load.h's vol_raw_desc).
 *
 * The file must hold at least offset + nx*ny*nz*size bytes (more is allowed: trailing bytes are
 * ignored, as the other loaders ignore them); fewer is "truncated". Types and conversions are
 * sample_io.h's. Spacing is 1 unless the caller replaces it (vol_load_opts.spacing). Thread-safe.
 * Returns a finished volume owned by the caller, or NULL with err naming the file. */
#ifndef COHRAY_RAW_LOAD_H
#define COHRAY_RAW_LOAD_H

#include "load.h"

vol *raw_load(const char *path, const vol_raw_desc *d, vol_progress *prog, char err[256]);

#endif
