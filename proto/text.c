/* text.c - see text.h. */
#include "text.h"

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
