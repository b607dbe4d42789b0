/* fuzz_nrrd.c - libFuzzer target for nrrd_load (core/nrrd_load.c): the input is a .nrrd file. */
#include "../../core/nrrd_load.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    char err[256];
    vol *v = nrrd_load(fuzz_write(data, size, ".nrrd"), NULL, err);
    vol_free(v);
    return 0;
}
