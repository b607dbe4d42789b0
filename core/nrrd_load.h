/* nrrd_load.h - NRRD volumes through teem's nrrd library.
 *
 * Attached and detached headers, raw and gzip encodings, both endians, spacing from `spacings`
 * or from the norms of `space directions`. Sample types u8, u16, i16 and f32 load as they are;
 * i8 becomes i16; i32, u32, i64, u64 and f64 become f32 (range kept, precision may not be).
 * Thread-safe (teem's nrrd calls used here keep no global state we touch).
 * Returns a finished volume owned by the caller, or NULL with err naming the file. */
#ifndef COHRAY_NRRD_LOAD_H
#define COHRAY_NRRD_LOAD_H

#include "volume.h"

vol *nrrd_load(const char *path, char err[256]);

#endif
