/* http_slice.c - GET /api/volumes/{id}/slice: one axis-aligned slice of a volume, resampled
 * exactly (core/slice.h) and answered as a windowed grey PNG or as raw float32 values, with its
 * geometry in the X-Cohray-Slice header. The work is small (at most SLICE_MAX_DIM² trilinear
 * evaluations) and runs where the volume becomes available: the HTTP thread when it is loaded
 * already, else the loading worker. */
#include "http_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/slice.h"
#include "../proto/encode.h"

enum MHD_Result http_handle_slice(req_ctx *c) {
    http_query q = {0};
    char err[256] = "", field[64] = "";
    if (http_query_collect(c, &q)) {
        snprintf(err, sizeof err, "query: more than %d parameters", MAX_QUERY_ARGS);
        return http_reply_code(c, CR_EINVAL, err, "");
    }
    if (proto_slice_parse_query(q.keys, q.values, q.n, SLICE_MAX_DIM, &c->slice, err, field))
        return http_reply_code(c, CR_EINVAL, err, field);
    return http_with_volume_async(c, A_SLICE);
}

/* The answer for c's slice of v (NULL with *st and *r set to an error answer on failure). */
static struct MHD_Response *slice_answer(req_ctx *c, const vol *v, unsigned int *st) {
    const proto_slice_query *q = &c->slice;
    int n = q->axis == 0 ? v->nx : q->axis == 1 ? v->ny : v->nz;
    double index = q->has_index ? q->index : (n - 1) * 0.5;
    int w = q->width, h = q->height;
    slice_default_size(v, q->axis, &w, &h);
    double window = q->has_window ? q->window : (double)v->vmax - v->vmin;
    if (!(window > 0)) window = 1; /* a constant volume: any window shows it */
    double level = q->has_level ? q->level : 0.5 * ((double)v->vmin + v->vmax);
    size_t np = (size_t)w * (size_t)h; /* each side <= SLICE_MAX_DIM: no overflow */
    float *val = malloc(np * sizeof *val);
    if (!val) return http_code_response(CR_ENOMEM, "out of memory", "", NULL, st);
    char err[256] = "";
    int rc = slice_resample(v, q->axis, index, w, h, val, err);
    if (rc) {
        free(val);
        const char *field = rc == SLICE_EINDEX ? "index" : rc == SLICE_ESIZE ? "width" : "axis";
        return http_code_response(CR_EINVAL, err, field, NULL, st);
    }
    unsigned char *body = NULL;
    size_t len = 0;
    const char *type;
    if (q->format == SLICE_FMT_RAW) {
        body = malloc(np * 4);
        if (body) enc_f32_to_le(body, val, np);
        len = np * 4;
        type = "application/octet-stream";
    } else {
        unsigned char *grey = malloc(np);
        if (grey) {
            slice_window(val, np, window, level, grey);
            if (enc_encode_grey_png(grey, w, h, &body, &len, err)) body = NULL;
        }
        free(grey);
        type = "image/png";
    }
    free(val);
    if (!body) return http_code_response(CR_ENOMEM, err[0] ? err : "out of memory", "", NULL, st);
    struct MHD_Response *r = MHD_create_response_from_buffer_with_free_callback(len, body, free);
    if (!r) {
        free(body);
        return NULL;
    }
    char hdr[256];
    proto_slice_header(hdr, q->axis, index, w, h, window, level);
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, type);
    MHD_add_response_header(r, "X-Cohray-Slice", hdr);
    MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-store");
    http_add_common(r);
    *st = MHD_HTTP_OK;
    return r;
}

void http_slice_finish(req_ctx *c, const vol *v) {
    unsigned int st = 0;
    struct MHD_Response *r = http_is_detached(c) ? NULL : slice_answer(c, v, &st);
    cache_release(c->s->cache, v);
    http_async_finish(c, r ? st : 0, r);
}
