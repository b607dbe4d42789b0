/* request.h - the render request: JSON text (or query parameters) <-> a validated plain struct.
 *
 * proto_request_parse(), proto_request_parse_query() and proto_batch_line_parse() (a request
 * with its output file, one line of a cohray-render batch) are the only ways a request enters
 * the system (the CLI and the server call them, and all run one validation), so every check a
 * user's input needs lives here, and every error names the field at fault ("camera.zoom must be
 * > 0"). The struct holds no pointers: copy it freely. Parsing is thread-safe (no globals;
 * cJSON's global error pointer is not used). */
#ifndef COHRAY_REQUEST_H
#define COHRAY_REQUEST_H

#include <stddef.h>

#include "../core/camera.h"
#include "../core/materials.h"
#include "../core/render.h"
#include "../core/tf.h"

#define REQ_MAX_VOLUME     512
#define REQ_MAX_SIDE       8192 /* width and height limit */
#define REQ_MAX_PIXELS     ((long)8192 * 8192)
#define REQ_MAX_TIMEOUT_MS 86400000 /* a day */

typedef enum { REQ_FMT_PNG = 0, REQ_FMT_JPEG, REQ_FMT_EXR, REQ_FMT_RAW } req_format;
typedef enum { REQ_RESP_IMAGE = 0, REQ_RESP_JSON } req_response;

typedef struct proto_request {
    char volume[REQ_MAX_VOLUME]; /* "phantom:NAME[:N]" or a path / catalog id */
    int width, height;           /* 1..REQ_MAX_SIDE each */
    cam_params camera;
    int nmat;
    mat materials[MAT_MAX]; /* as given (validated by mat_set_init) */
    /* The optical model is materials (nmat > 0), a transfer function (has_tf; gradient_opacity
     * in tf.grad_*), or, for mode "isosurface" only, neither: then mats is the empty model (no
     * boundaries, nb = 0; its one slot a gap), the renderer's cue to shade the surface white. */
    int has_tf;
    tf_desc tf;     /* as given (validated by tf_build); zero unless has_tf */
    mat_set mats;   /* derived: mat_set_init() of the materials, or tf_build() of tf */
    rc_options opt; /* algorithm, split, step, background, mode, iso, shading, clip, ... */
    int tile_rows;  /* 1..height; 0 = not given (caller's default) */
    req_format format;
    int format_given; /* 1 if "format" was in the request */
    int quality;      /* JPEG 1..100, default 90 */
    req_response response;
    int timeout_ms; /* 1..REQ_MAX_TIMEOUT_MS: the client's deadline; 0 = not given (the server's) */
} proto_request;

/* Parses `len` bytes of JSON (need not be NUL-terminated). Returns 0, or -1 with `err` a message
 * naming the field and `field` the field's path ("camera.zoom", "materials[1].range"), "" when
 * the whole body is at fault. Unknown fields are errors (they are usually typos); so are
 * duplicate keys, trailing bytes after the JSON, control characters and "\u0000". On error *r
 * holds defaults and whatever was read before the fault: do not use it. */
int proto_request_parse(const char *json, size_t len, proto_request *r, char err[256],
                        char field[64]);

/* The same for POST /api/volumes/{id}/render: a body without "volume" takes `id`; a body whose
 * "volume" differs from `id` is an error naming "volume". Returns 0 or -1 like
 * proto_request_parse(). Thread-safe. */
int proto_request_parse_for(const char *json, size_t len, const char *id, proto_request *r,
                            char err[256], char field[64]);

/* cohray-render's single request: as proto_request_parse(), except that with `preset` the text
 * is a viewer preset (presets.h), whose "name" (a string) is taken off, and that width and
 * height > 0 set the image size over the text's own ("width is required" when neither gives
 * one). Returns 0 or -1 like proto_request_parse(). Thread-safe. */
int proto_request_parse_cli(const char *json, size_t len, int preset, int width, int height,
                            proto_request *r, char err[256], char field[64]);

/* One line of a cohray-render batch (README "Batch mode"): a JSON object
 *   {"output": "FILE", "request": {...}}
 * where "request" (required) is a request exactly as proto_request_parse() takes it and "output"
 * (optional; not empty, shorter than PROTO_PATH_MAX) the image file to write. The line passes the
 * same text checks as a request body and the request the same validation; unknown or duplicate
 * keys are errors at both levels. Errors name the field as it sits in the line: "output",
 * "request", "request.width", "request.materials[1].range" (err starts with that path, or with
 * "batch line" for the line as a whole). Returns 0 with output ("" when not given) and *r set,
 * or -1 like proto_request_parse(). Thread-safe. */
#define PROTO_PATH_MAX 4096
int proto_batch_line_parse(const char *json, size_t len, char output[PROTO_PATH_MAX],
                           proto_request *r, char err[256], char field[64]);

/* The same request from URL query parameters (GET /api/render?...), for <img src> and curl.
 * keys/values: n parameters, already URL-decoded, in the order given (a NULL value, or values
 * NULL, counts as "").
 * The parameters are turned into the JSON object the POST body would be, then checked by the
 * very same validation as proto_request_parse(), so both forms accept exactly the same requests
 * and name the same fields in errors ("camera.zoom", "materials[1].color", "width").
 *
 * Parameters: the top-level JSON fields by name (volume, width, height, algorithm, split, step,
 * bisect_tol, min_transmittance, tile_rows, format, quality, response, timeout_ms, mode, iso,
 * reuse = true, false, 1 or 0); the camera's fields flat (projection, azimuth, elevation,
 * roll, zoom, fov, view; eye, center and up as "x,y,z"); background as "r,g,b,a"; materials as
 *   lo,hi,r,g,b,OPACITY  or  lo,hi,r,g,b,wEXTINCTION   (';' between materials)
 * e.g. materials=30,100,0.2,0.4,1,w0.02;100,255,1,0.9,0.6,0.18. The transfer function's fields
 * with "tf_" in front: tf_color=v,r,g,b;v,r,g,b;...  tf_opacity=v,a;...  tf_unit_distance=d;
 * gradient_opacity=g,f;... ; shading=true|false|1|0 and the coefficients flat (ambient, diffuse,
 * specular, specular_power: any of them makes "shading" the object, as in JSON, so shading may
 * then only be left out or true); clip_planes=px,py,pz,nx,ny,nz;... ; crop=x0,x1,y0,y1,z0,z1.
 * A number must be all number
 * (digits, sign, '.', exponent; finite): "12px", " 5", "0x10", "inf" are errors. Unknown
 * parameters (`field` = the name as given; with a hint when one is close) and parameters given
 * twice (`field` = the JSON path) are errors. Returns 0 or -1 exactly like proto_request_parse().
 */
int proto_request_parse_query(const char *const *keys, const char *const *values, int n,
                              proto_request *r, char err[256], char field[64]);

/* Defaults for everything optional. */
void proto_request_default(proto_request *r);

const char *proto_format_name(req_format f);          /* "png", "jpeg", "exr", "raw" */
int proto_format_parse(const char *s, req_format *f); /* also "jpg", "f32"; 0 or -1 */
const char *proto_format_mime(req_format f);

#endif
