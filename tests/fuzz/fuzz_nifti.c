/* fuzz_nifti.c - libFuzzer target for nifti_load (core/nifti_load.c): the input is a .nii file. */
#include "../../core/nifti_load.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    char err[256];
    vol *v = nifti_load(fuzz_write(data, size, ".nii"), NULL, err);
    vol_free(v);
    return 0;
}
