/* errcode.c - names of the server's error codes (errcode.h). */
#include "errcode.h"

const char *cr_code_name(cr_code c) {
    static const char *const names[CR_CODE_COUNT] = {
        "OK",  "EINVAL", "ENOENT", "ENOMEM",     "EBUSY",     "ETIMEDOUT", "ETOOBIG",
        "EIO", "EINUSE", "EAUTH",  "EFORBIDDEN", "ESHUTDOWN", "ECANCELED"};
    return (unsigned)c < CR_CODE_COUNT ? names[c] : "?";
}
