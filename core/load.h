/* load.h - one entry point for every volume source: a phantom spec or a file path.
 *
 * vol_load() dispatches "phantom:NAME[:N]" to phantom.c and files by extension (.nrrd, .nhdr,
 * .mhd, .mha, .nii, .nii.gz, .hdr/.img) to their loader; new formats join here. Returns a finished volume owned by the caller, or
 * NULL with err (which names the source). Thread-safe when the loaders are. */
#ifndef COHRAY_LOAD_H
#define COHRAY_LOAD_H

#include "volume.h"

vol *vol_load(const char *spec, char err[256]);

/* 1 if vol_load() knows the file's format by its name, else 0 (for catalog scans). */
int vol_load_supported(const char *path);

#endif
