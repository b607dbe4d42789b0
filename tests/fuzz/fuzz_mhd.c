/* fuzz_mhd.c - libFuzzer target for mhd_load (core/mhd_load.c): the input is a .mha file. */
#include "../../core/mhd_load.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    char err[256];
    vol *v = mhd_load(fuzz_write(data, size, ".mha"), NULL, err);
    vol_free(v);
    return 0;
}
