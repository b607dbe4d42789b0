/* load.c - dispatch from a volume spec to the loader that reads it (see load.h). */
#include "load.h"

#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "nrrd_load.h"
#include "phantom.h"

static int ends_with(const char *s, const char *suffix) {
    size_t n = strlen(s), m = strlen(suffix);
    return n >= m && strcasecmp(s + n - m, suffix) == 0;
}

int vol_load_supported(const char *path) {
    return ends_with(path, ".nrrd") || ends_with(path, ".nhdr");
}

vol *vol_load(const char *spec, char err[256]) {
    ph_kind kind;
    int n;
    int r = ph_parse(spec, &kind, &n, err);
    if (r < 0) return NULL;
    if (r > 0) return ph_new(kind, n, err);
    if (vol_load_supported(spec)) return nrrd_load(spec, err);
    snprintf(err, 256, "%s: unknown volume format (supported: phantom:tangent|nested|ml[:N], "
                       ".nrrd, .nhdr)", spec);
    return NULL;
}
