/* request.h - the render request: JSON text <-> a validated plain struct.
 *
 * proto_request_parse() is the only way a request enters the system (the CLI and the server both
 * call it), so every check a user's input needs lives here, and every error names the field at
 * fault ("camera.zoom must be > 0"). The struct holds no pointers: copy it freely. Parsing is
 * thread-safe (no globals; cJSON's global error pointer is not used). */
#ifndef COHRAY_REQUEST_H
#define COHRAY_REQUEST_H

#include <stddef.h>

#include "../core/camera.h"
#include "../core/materials.h"
#include "../core/render.h"

#define REQ_MAX_VOLUME 512
#define REQ_MAX_SIDE 8192 /* width and height limit */
#define REQ_MAX_PIXELS ((long)8192 * 8192)

typedef enum { REQ_FMT_PNG = 0, REQ_FMT_JPEG, REQ_FMT_EXR, REQ_FMT_RAW } req_format;
typedef enum { REQ_RESP_IMAGE = 0, REQ_RESP_JSON } req_response;

typedef struct proto_request {
    char volume[REQ_MAX_VOLUME]; /* "phantom:NAME[:N]" or a path / catalog id */
    int width, height;           /* 1..REQ_MAX_SIDE each */
    cam_params camera;
    int nmat;
    mat materials[MAT_MAX];      /* as given (validated by mat_set_init) */
    mat_set mats;                /* derived */
    rc_options opt;              /* algorithm, split, step, background, ... */
    int tile_rows;               /* 1..height; 0 = not given (caller's default) */
    req_format format;
    int format_given;            /* 1 if "format" was in the request */
    int quality;                 /* JPEG 1..100, default 90 */
    req_response response;
} proto_request;

/* Parses `len` bytes of JSON (need not be NUL-terminated). Returns 0, or -1 with `err` a message
 * naming the field and `field` the field's path ("camera.zoom", "materials[1].range"), "" when
 * the whole body is at fault. Unknown fields are errors (they are usually typos); so are
 * duplicate keys, trailing bytes after the JSON, control characters and "\u0000". On error *r
 * holds defaults and whatever was read before the fault: do not use it. */
int proto_request_parse(const char *json, size_t len, proto_request *r, char err[256],
                        char field[64]);

/* Defaults for everything optional. */
void proto_request_default(proto_request *r);

const char *proto_format_name(req_format f);        /* "png", "jpeg", "exr", "raw" */
int proto_format_parse(const char *s, req_format *f); /* also "jpg", "f32"; 0 or -1 */
const char *proto_format_mime(req_format f);

#endif
