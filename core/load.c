/* load.c - dispatch from a volume spec to the loader that reads it (see load.h). */
#include "load.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "dicom_load.h"
#include "mhd_load.h"
#include "nifti_load.h"
#include "nrrd_load.h"
#include "phantom.h"
#include "raw_load.h"
#include "stack_load.h"

static int ends_with(const char *s, const char *suffix) {
    size_t n = strlen(s), m = strlen(suffix);
    return n >= m && strcasecmp(s + n - m, suffix) == 0;
}

/* A NIfTI pair is listed once, by its .hdr. */
static int is_nifti(const char *path) {
    return ends_with(path, ".nii") || ends_with(path, ".nii.gz") || ends_with(path, ".hdr") ||
           ends_with(path, ".hdr.gz");
}

static int is_tiff(const char *path) {
    return ends_with(path, ".tif") || ends_with(path, ".tiff");
}

static int is_dir(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

#define SERIES_MARK "#series="

int vol_spec_series(const char *spec, char *dir, size_t cap, const char **series) {
    const char *m = strstr(spec, SERIES_MARK);
    if (!m) return 0;
    for (const char *n; (n = strstr(m + 1, SERIES_MARK));) m = n; /* the last one */
    struct stat st;
    if (stat(spec, &st) == 0) return 0; /* a name that holds the mark itself */
    size_t len = (size_t)(m - spec);
    if (len == 0 || len >= cap) return 0;
    memcpy(dir, spec, len);
    dir[len] = '\0';
    *series = m + strlen(SERIES_MARK);
    return 1;
}

int vol_load_supported(const char *path) {
    char dir[4096];
    const char *series;
    if (vol_spec_series(path, dir, sizeof dir, &series)) return is_dir(dir) && dicom_dir_probe(dir);
    if (is_dir(path)) return dicom_dir_probe(path) || stack_probe(path);
    return ends_with(path, ".nrrd") || ends_with(path, ".nhdr") || ends_with(path, ".mhd") ||
           ends_with(path, ".mha") || is_nifti(path) || is_tiff(path);
}

static vol *load_file(const char *spec, const vol_load_opts *o, char err[256]) {
    vol_progress *p = o ? o->progress : NULL;
    if (o && o->raw) return raw_load(spec, o->raw, p, err);
    ph_kind kind;
    int n;
    int r = ph_parse(spec, &kind, &n, err);
    if (r < 0) return NULL;
    if (r > 0) return ph_new(kind, n, err);
    if (ends_with(spec, ".nrrd") || ends_with(spec, ".nhdr")) return nrrd_load(spec, p, err);
    if (ends_with(spec, ".mhd") || ends_with(spec, ".mha")) return mhd_load(spec, p, err);
    if (is_nifti(spec) || ends_with(spec, ".img") || ends_with(spec, ".img.gz"))
        return nifti_load(spec, p, err);
    if (is_tiff(spec)) return stack_load(spec, p, err);
    dicom_opts dop = {NULL, o ? o->resample : 0};
    char dir[4096];
    if (vol_spec_series(spec, dir, sizeof dir, &dop.series)) {
        if (!is_dir(dir) || !dicom_dir_probe(dir)) {
            snprintf(err, 256, "%.180s: a series is named, but this is no directory of DICOM files",
                     dir);
            return NULL;
        }
        return dicom_load_opts(dir, &dop, p, err);
    }
    if (is_dir(spec)) {
        /* A directory holding DICOM files is a series, whatever else lies beside them. */
        if (dicom_dir_probe(spec)) return dicom_load_opts(spec, &dop, p, err);
        if (stack_probe(spec)) return stack_load(spec, p, err);
        snprintf(err, 256, "%.200s: directory holds no DICOM files and no PNG/TIFF slices", spec);
        return NULL;
    }
    snprintf(err, 256,
             "%.60s: unknown volume format (supported: phantom:tangent|nested|ml[:N], "
             ".nrrd, .nhdr, .mhd, .mha, .nii[.gz], .hdr/.img, .tif[f], a directory of "
             "DICOM or PNG/TIFF slices, raw described in the config)",
             spec);
    return NULL;
}

vol *vol_load(const char *spec, const vol_load_opts *o, char err[256]) {
    if (!spec) {
        snprintf(err, 256, "no volume named");
        return NULL;
    }
    const double *s = o ? o->spacing : NULL;
    int given = s && (s[0] != 0 || s[1] != 0 || s[2] != 0);
    int replace = given && s[0] > 0 && s[1] > 0 && s[2] > 0 && isfinite(s[0]) && isfinite(s[1]) &&
                  isfinite(s[2]);
    if (given && !replace) {
        snprintf(err, 256, "%.120s: spacing %.6g %.6g %.6g: must be three finite numbers > 0", spec,
                 s[0], s[1], s[2]);
        return NULL;
    }
    vol *v = load_file(spec, o, err);
    /* Spacing places the samples and nothing derived from them (bricks, range) depends on it;
     * the placement in the world keeps its directions and origin. */
    if (v && replace) vol_orient_respace(v, s);
    return v;
}
