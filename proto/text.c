/* text.c - see text.h. */
#include "text.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void proto_sanitize(char out[48], const char *s) {
    size_t i = 0;
    for (; i < 40 && s[i]; i++) {
        unsigned char ch = (unsigned char)s[i];
        out[i] = (ch >= 0x20 && ch < 0x7f && ch != '"' && ch != '\\') ? (char)ch : '?';
    }
    if (s[i]) {
        memcpy(out + i, "...", 3);
        i += 3;
    }
    out[i] = '\0';
}

char *proto_read_file(const char *path, size_t max, const char *what, size_t *len, char err[256]) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(err, 256, "%.200s: cannot open: %s", path, strerror(errno));
        return NULL;
    }
    char *buf = max < SIZE_MAX ? malloc(max + 1) : NULL;
    if (!buf) {
        fclose(f);
        snprintf(err, 256, "%.200s: out of memory", path);
        return NULL;
    }
    size_t n = fread(buf, 1, max + 1, f); /* one byte more tells a file that is too large */
    int rerr = ferror(f);
    fclose(f);
    if (rerr || n > max) {
        free(buf);
        if (rerr)
            snprintf(err, 256, "%.200s: read error", path);
        else
            snprintf(err, 256, "%.120s: larger than %zu bytes: not %.40s", path, max, what);
        return NULL;
    }
    buf[n] = '\0';
    if (len) *len = n;
    return buf;
}

int proto_number_text(const char *s, double *out) {
    if (!s[0] || strspn(s, "0123456789+-.eE") != strlen(s)) return -1;
    char *end = NULL;
    double d = strtod(s, &end);
    if (end == s || *end || !isfinite(d)) return -1;
    *out = d;
    return 0;
}
