/* load.h - one entry point for every volume source: a phantom spec, a file or a directory.
 *
 * vol_load() dispatches "phantom:NAME[:N]" to phantom.c, files by extension (.nrrd, .nhdr,
 * .mhd, .mha, .nii, .nii.gz, .hdr/.img, multi-page .tif/.tiff) and directories by what they
 * hold (DICOM slices, or PNG/TIFF slices) to their loader, and a file described by a
 * vol_raw_desc to the raw loader; new formats join here. Returns a finished volume owned by the
 * caller, or NULL with err (which names the source). Thread-safe when the loaders are (they
 * are; stack loads need stack_set_reader() called once before, see stack_load.h). */
#ifndef COHRAY_LOAD_H
#define COHRAY_LOAD_H

#include <stddef.h>
#include <stdint.h>

#include "progress.h"
#include "sample_io.h"
#include "volume.h"

/* A headerless file of samples, described by whoever lists it (the catalog's config entry). */
typedef struct vol_raw_desc {
    int dims[3];     /* samples per axis, x fastest in the file */
    sio_type type;   /* sample type in the file */
    int big_endian;  /* byte order in the file */
    uint64_t offset; /* bytes to skip before the first sample */
} vol_raw_desc;

typedef struct vol_load_opts {
    vol_progress *progress;  /* NULL: nobody watches */
    const vol_raw_desc *raw; /* non-NULL: the file is raw samples as described */
    double spacing[3];       /* all three > 0: replaces the source's spacing (stacks and raw
                                files carry none and default to 1); all 0: the source's own */
    int resample;            /* DICOM: resample a series too irregular for one grid (else it is
                                refused; dicom_load.h) */
} vol_load_opts;

/* opts may be NULL (no progress, the source's own spacing). A DICOM directory holding several
 * series is named with the one to load: "DIR#series=N" (its SeriesNumber) or
 * "DIR#series=UID" (its SeriesInstanceUID); a path that exists as written is never split. */
vol *vol_load(const char *spec, const vol_load_opts *opts, char err[256]);

/* 1 if vol_load() knows the file's format by its name (regular files) or by what the
 * directory holds (directories; "DIR#series=..." too), else 0. For catalog scans. */
int vol_load_supported(const char *path);

/* Splits "DIR#series=ID" into dir (at most cap bytes, NUL included) and *series (pointing into
 * spec): 1 when spec has that form and spec itself does not exist, else 0 (dir unchanged). */
int vol_spec_series(const char *spec, char *dir, size_t cap, const char **series);

#endif
