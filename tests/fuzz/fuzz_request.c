/* fuzz_request.c - libFuzzer target for proto_request_parse (proto/request.c): the input is the
 * request body, passed as is (not NUL-terminated: the parser must respect len). */
#include "../../proto/request.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    /* A copy in a buffer of exactly `size` bytes, so ASan catches any read past len. */
    char *copy = malloc(size ? size : 1);
    if (!copy) return 0;
    if (size) memcpy(copy, data, size);
    proto_request r;
    char err[256], field[64];
    (void)proto_request_parse(copy, size, &r, err, field);
    free(copy);
    return 0;
}
