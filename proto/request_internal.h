/* request_internal.h - what request.c (the JSON body, batch lines) and query.c (the GET query
 * form, which becomes the body's cJSON object) share: the error context and the validation of
 * a request object. Internal to proto/: no other module includes it. Thread-safe: nothing here
 * keeps state. */
#ifndef COHRAY_REQUEST_INTERNAL_H
#define COHRAY_REQUEST_INTERNAL_H

#include <cjson/cJSON.h>

#include "request.h"

/* Where errors go: the caller's buffers. */
typedef struct pctx {
    char *err;   /* [256] */
    char *field; /* [64] */
} pctx;

/* Records an error for `path`: field = path, err = the formatted message (which, by convention,
 * starts with the path itself). Always returns -1 so callers can `return req_fail()`. */
int req_fail(pctx *c, const char *path, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* prefix + "." + key ("camera.zoom"), or just key at the top level. */
void req_path_key(char out[64], const char *prefix, const char *key);

/* The known key an unknown one was probably meant to be, or NULL: the same up to case or one
 * edit away ("widht" -> "width", "specularpower" -> "specular_power", not "specular"), one a
 * prefix of the other ("azim" -> "azimuth"), or two edits away. Returns one of keys. */
const char *req_typo_hint(const char *k, const char *const *keys, int nkeys);

/* Checks the request object root (a body's, or the one the query form builds) and fills r
 * (from proto_request_default()); 0, or -1 with the error in c. */
int req_validate(pctx *c, const cJSON *root, proto_request *r);

#endif
