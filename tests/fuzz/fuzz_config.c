/* fuzz_config.c - libFuzzer target for proto_config_load (proto/config.c): the input is a .json
 * config file. */
#include "../../proto/config.h"
#include "fuzz_file.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    proto_config c;
    char err[256];
    proto_config_default(&c);
    (void)proto_config_load(fuzz_write(data, size, ".json"), &c, err);
    return 0;
}
