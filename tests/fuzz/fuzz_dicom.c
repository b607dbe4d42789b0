/* fuzz_dicom.c - libFuzzer target for dicom_load (core/dicom_load.cpp): the input is one file of
 * a two-slice series (or a multi-frame file adding its frames; the seeds have both). The other
 * slice is a valid one (dw_fuzz_slice at z = 0, from tests/dicom_write.h), so an input that is
 * itself a compatible slice - the seeds are dw_fuzz_slice at z = 1 in each syntax - goes all the
 * way to a volume. An input that does not start with the Part-10 preamble and magic gets them put
 * in front: the magic check is trivial, and without this most mutations would stop there. Both
 * files live in a directory made once per process (mkdtemp in $TMPDIR or /tmp), removed at exit. */
#include "../../core/dicom_load.h"
#include "../dicom_write.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static char fuzz_dir[512], fuzz_input[600], fuzz_other[600];

static void fuzz_cleanup(void) {
    unlink(fuzz_input);
    unlink(fuzz_other);
    rmdir(fuzz_dir);
}

static void fuzz_setup(void) {
    const char *tmp = getenv("TMPDIR");
    if (!tmp || !*tmp) tmp = "/tmp";
    snprintf(fuzz_dir, sizeof fuzz_dir, "%s/cohray-fuzz-dicom-XXXXXX", tmp);
    if (!mkdtemp(fuzz_dir)) {
        perror("mkdtemp");
        abort();
    }
    snprintf(fuzz_input, sizeof fuzz_input, "%s/a.dcm", fuzz_dir);
    snprintf(fuzz_other, sizeof fuzz_other, "%s/b.dcm", fuzz_dir);
    int32_t px[64];
    dw_slice s = dw_fuzz_slice(DW_EXPLICIT_LE, 0, px);
    char err[256];
    if (dw_write_slice(fuzz_other, &s, err) != 0) {
        fprintf(stderr, "%s\n", err);
        abort();
    }
    atexit(fuzz_cleanup);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (!fuzz_dir[0]) fuzz_setup();
    FILE *f = fopen(fuzz_input, "wb");
    if (!f) abort();
    if (size < 132 || memcmp(data + 128, "DICM", 4) != 0) {
        static const uint8_t pre[128];
        if (fwrite(pre, 1, 128, f) != 128 || fwrite("DICM", 1, 4, f) != 4) abort();
    }
    if (size && fwrite(data, 1, size, f) != size) abort();
    if (fclose(f) != 0) abort();
    /* The last byte picks the entry: a plain load, a load that resamples an irregular series
     * (whatever positions the input holds), one series by UID, or the catalog's listing. */
    char err[256];
    int mode = size ? data[size - 1] % 4 : 0;
    if (mode == 3) {
        dicom_series ls[4];
        dicom_list_series(fuzz_dir, ls, 4, err);
        return 0;
    }
    dicom_opts o = {mode == 2 ? "1.2.826.0.1.3680043.2.1125.7.9" : NULL, mode == 1};
    vol *v = dicom_load_opts(fuzz_dir, &o, NULL, err);
    vol_free(v);
    return 0;
}
