/* tmpdir.h - the loader tests' scratch directory: files written into a mkdtemp directory are
 * tracked by name so the test can remove them (and the directory) at the end. The test makes
 * the directory itself (mkdtemp on tmpdir) and removes what `made` lists. Header-only. */
#ifndef COHRAY_TEST_TMPDIR_H
#define COHRAY_TEST_TMPDIR_H

#include <stdio.h>
#include <string.h>
#include <unistd.h>

static char tmpdir[64];
static char made[256][96]; /* names created in tmpdir, removed at the end */
static int nmade;

static inline void path_in(char out[256], const char *name) {
    snprintf(out, 256, "%.63s/%.180s", tmpdir, name);
}

static inline void track(const char *name) {
    for (int i = 0; i < nmade; i++)
        if (strcmp(made[i], name) == 0) return;
    if (nmade < 256) snprintf(made[nmade++], sizeof made[0], "%.95s", name);
}

/* Writes (mode "wb") or appends ("ab") len bytes to tmpdir/name. Returns 0 or -1. */
static inline int write_bytes(const char *name, const char *mode, const void *data, size_t len) {
    char p[256];
    path_in(p, name);
    track(name);
    FILE *f = fopen(p, mode);
    if (!f) return -1;
    size_t w = len ? fwrite(data, 1, len, f) : 0;
    return (fclose(f) == 0 && w == len) ? 0 : -1;
}

/* Removes every file and directory the list names (in the order made, so a directory listed
 * after its files goes after them) and empties the list. */
static inline void tmpdir_remove_made(void) {
    for (int i = 0; i < nmade; i++) {
        char p[256];
        path_in(p, made[i]);
        if (unlink(p) != 0) rmdir(p);
    }
    nmade = 0;
}

#endif
