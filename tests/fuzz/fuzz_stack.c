/* fuzz_stack.c - libFuzzer target for stack_load (core/stack_load.c) with the OpenImageIO reader
 * (proto/encode_oiio.cpp, linked in). The input is one image file, PNG or TIFF by its bytes,
 * written once per run as s1.tif in a temp directory that also holds s2.tif, a symlink to it; it is
 * then loaded twice: as a file (its pages are the slices: the TIFF directory walk, the page proxy,
 * pages that differ) and as the directory (two slices of one image each: a one-page PNG or TIFF is
 * read down to its pixels and the grey/colour checks).
 *
 * Much of what runs is OpenImageIO, libpng and libtiff, which are not instrumented: a bug of
 * theirs shows as a crash, not as a sanitizer report. Inputs whose first page claims a volume
 * of more than FUZZ_MAX_BYTES are skipped: a stack that large is a real allocation, not a bug,
 * and libFuzzer's -rss_limit_mb would report it as one. */
#include "../../core/stack_load.h"
#include "../../proto/encode.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

#define FUZZ_MAX_BYTES ((uint64_t)64 << 20)

static char dir[512], file[560], link2[560];

static void cleanup(void) {
    if (link2[0]) unlink(link2);
    if (file[0]) unlink(file);
    if (dir[0]) rmdir(dir);
}

static void setup(void) {
    const char *t = getenv("TMPDIR");
    snprintf(dir, sizeof dir, "%s/cohray-fuzz-stack-XXXXXX", t && *t ? t : "/tmp");
    if (!mkdtemp(dir)) {
        perror("mkdtemp");
        abort();
    }
    snprintf(file, sizeof file, "%s/s1.tif", dir);
    snprintf(link2, sizeof link2, "%s/s2.tif", dir);
    if (symlink("s1.tif", link2) != 0) {
        perror("symlink");
        abort();
    }
    atexit(cleanup);
    stack_set_reader(enc_stack_reader());
}

/* The bytes the first page's volume would take, as far as the reader can tell (0: it cannot).
 * In double: five ints multiplied may overflow 64 bits. */
static double claimed_bytes(const char *path) {
    const stack_reader *r = enc_stack_reader();
    char why[160];
    stack_image_info in;
    double bytes = 0;
    void *h = r->open(path, why);
    if (h && r->page(h, 0, &in, why) == 0)
        bytes =
            (double)in.width * in.height * in.channels * in.bytes * (in.pages > 1 ? in.pages : 2);
    r->close(h);
    return bytes;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (!dir[0]) setup();
    FILE *f = fopen(file, "wb");
    if (!f) {
        perror(file);
        abort();
    }
    if (size && fwrite(data, 1, size, f) != size) abort();
    if (fclose(f) != 0) abort();
    if (claimed_bytes(file) > (double)FUZZ_MAX_BYTES) return 0;
    char err[256];
    vol_free(stack_load(file, NULL, err));
    vol_free(stack_load(dir, NULL, err));
    return 0;
}
