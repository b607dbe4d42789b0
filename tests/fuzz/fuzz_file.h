/* fuzz_file.h - shared by the file-loader fuzz targets: each input is written to one temp file
 * per process (created on first use with mkstemps in $TMPDIR or /tmp, with the extension the
 * loader dispatches on, removed at exit) and the loader is called on that path. */
#ifndef COHRAY_FUZZ_FILE_H
#define COHRAY_FUZZ_FILE_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char fuzz_path[512];

static void fuzz_unlink(void) {
    if (fuzz_path[0]) unlink(fuzz_path);
}

/* Writes data to the process's temp file (named once, with suffix ext); returns its path. */
static const char *fuzz_write(const uint8_t *data, size_t size, const char *ext) {
    if (!fuzz_path[0]) {
        const char *dir = getenv("TMPDIR");
        if (!dir || !*dir) dir = "/tmp";
        snprintf(fuzz_path, sizeof fuzz_path, "%s/cohray-fuzz-XXXXXX%s", dir, ext);
        int fd = mkstemps(fuzz_path, (int)strlen(ext));
        if (fd < 0) {
            perror("mkstemps");
            abort();
        }
        close(fd);
        atexit(fuzz_unlink);
    }
    FILE *f = fopen(fuzz_path, "wb");
    if (!f) {
        perror(fuzz_path);
        abort();
    }
    if (size && fwrite(data, 1, size, f) != size) abort();
    if (fclose(f) != 0) abort();
    return fuzz_path;
}

#endif
