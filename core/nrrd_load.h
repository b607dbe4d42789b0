/* nrrd_load.h - NRRD volumes: teem's nrrd library parses the header, core/nrrd_load.c reads.
 *
 * Attached and detached headers; raw, gzip, ascii and hex encodings (bzip2 if teem has it);
 * both endians; `line skip`, `byte skip`; data in one file or split over several.
 * Shape: 3-D data; data with more axes loads when dropping its size-1 axes leaves three (a
 * leading one-component axis, a single time step). Each kept axis needs 2..VOL_MAX_DIM samples.
 * Spacing: the norm of the axis's `space directions` vector, else its `spacings` entry, else 1;
 * NaN ("unknown") counts as absent; a negative, zero or infinite spacing is an error.
 * Placement (volume.h vol_orient): with `space` (a 3-D space, or one with time whose time
 * components are ignored) and a direction for each of the three axes: the directions as the
 * index axes' steps and `space origin` (0 when absent); RAS, LAS and LPS (and their time
 * variants) become LPS patient space, scanner-xyz and 3D-right-handed are placed as they are
 * without patient axes, 3D-left-handed with x negated. Dependent directions are an error; some
 * axes without a direction give no placement and a warning.
 * Types: u8, u16, i16 and f32 load as they are; i8 becomes i16; i32, u32, i64, u64 and f64
 * become f32 (range kept, precision may not be; a finite f64 beyond the f32 range is an error).
 * A NaN or infinite sample is an error.
 * Data files: each must resolve (symlinks followed) to a file in the header's directory or
 * below it; a name with ".." or an absolute path leading elsewhere, or a symlink out, is refused,
 * so a header in the server's data directory cannot show a file from outside it as a volume.
 * `data file: -` (standard input) is refused too.
 * Thread-safe: teem's global error state is only touched under a mutex inside; raw and gzip
 * samples are read outside it, so loads run in parallel.
 * Returns a finished volume owned by the caller, or NULL with err naming the file. */
#ifndef COHRAY_NRRD_LOAD_H
#define COHRAY_NRRD_LOAD_H

#include "progress.h"
#include "volume.h"

vol *nrrd_load(const char *path, vol_progress *prog, char err[256]);

/* The samples per axis of a NRRD, from its header alone. 0, or -1 with err. */
int nrrd_probe(const char *path, int dims[3], char err[256]);
/* Only slices k0..k1 (0 <= k0 < k1 < nz) of a NRRD whose samples are raw or gzip in one file (an
 * attached or a detached header): a raw file is read from slice k0 on and no further than k1, a
 * gzip stream is decompressed up to k1. The volume's samples are exactly those slices of
 * nrrd_load's; its placement is the whole volume's as it is (origin at the whole's sample 0: a
 * part's frame takes the whole's camera space, core/sortlast.h). Other encodings: NULL, err. */
vol *nrrd_load_slab(const char *path, int k0, int k1, vol_progress *prog, char err[256]);

#endif
