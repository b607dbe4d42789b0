/* load.c - dispatch from a volume spec to the loader that reads it (see load.h). */
#include "load.h"

#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "mhd_load.h"
#include "nifti_load.h"
#include "nrrd_load.h"
#include "phantom.h"

static int ends_with(const char *s, const char *suffix) {
    size_t n = strlen(s), m = strlen(suffix);
    return n >= m && strcasecmp(s + n - m, suffix) == 0;
}

/* A NIfTI pair is listed once, by its .hdr. */
static int is_nifti(const char *path) {
    return ends_with(path, ".nii") || ends_with(path, ".nii.gz") || ends_with(path, ".hdr") ||
           ends_with(path, ".hdr.gz");
}

int vol_load_supported(const char *path) {
    return ends_with(path, ".nrrd") || ends_with(path, ".nhdr") || ends_with(path, ".mhd") ||
           ends_with(path, ".mha") || is_nifti(path);
}

vol *vol_load(const char *spec, char err[256]) {
    ph_kind kind;
    int n;
    int r = ph_parse(spec, &kind, &n, err);
    if (r < 0) return NULL;
    if (r > 0) return ph_new(kind, n, err);
    if (ends_with(spec, ".nrrd") || ends_with(spec, ".nhdr")) return nrrd_load(spec, err);
    if (ends_with(spec, ".mhd") || ends_with(spec, ".mha")) return mhd_load(spec, err);
    if (is_nifti(spec) || ends_with(spec, ".img") || ends_with(spec, ".img.gz"))
        return nifti_load(spec, err);
    snprintf(err, 256, "%s: unknown volume format (supported: phantom:tangent|nested|ml[:N], "
                       ".nrrd, .nhdr, .mhd, .mha, .nii, .nii.gz, .hdr/.img)", spec);
    return NULL;
}
