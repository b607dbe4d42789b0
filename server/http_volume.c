/* http_volume.c - the volume routes: GET /api/volumes[/{id}], POST .../load, GET .../histogram,
 * DELETE /api/volumes/{id}; and acquiring a volume for any asynchronous route (the slice's own
 * answer is in http_slice.c) (a load runs on
 * the pool while the connection is suspended). */
#include "http_internal.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../core/histogram.h"
#include "../proto/reply.h"

static void to_volume_info(const cache_info *ci, proto_volume_info *pi) {
    memset(pi, 0, sizeof *pi);
    pi->id = ci->id;
    pi->source = ci->source;
    pi->loaded = ci->loaded;
    pi->loading = ci->loading;
    pi->refs = ci->refs;
    pi->nx = ci->nx;
    pi->ny = ci->ny;
    pi->nz = ci->nz;
    pi->sx = ci->sx;
    pi->sy = ci->sy;
    pi->sz = ci->sz;
    pi->type = ci->type;
    pi->vmin = ci->vmin;
    pi->vmax = ci->vmax;
    pi->bytes = (double)ci->bytes;
    pi->load_ms = ci->load_ms;
    pi->load_done = (double)ci->load_done;
    pi->load_total = (double)ci->load_total;
    pi->place = ci->loaded ? &ci->place : NULL;
    pi->load_scanned = (double)ci->load_scanned, pi->load_scan_total = (double)ci->load_scan_total;
}

/* 200 with one catalog entry, or 404. held: the caller holds a reference it is about to
 * release, which the entry does not count (and which keeps the volume from being evicted before
 * the entry is read: POST .../load answers "loaded" for sure). */
struct MHD_Response *http_volume_entry(http_server *s, const char *id, int held,
                                       unsigned int *status) {
    cache_info ci;
    if (!id[0] || cache_get(s->cache, id, &ci)) {
        char msg[256];
        snprintf(msg, sizeof msg, "volume '%.*s': unknown volume (see GET /api/volumes)", 120, id);
        *status = MHD_HTTP_NOT_FOUND;
        return http_error_response(msg, "volume");
    }
    if (held && ci.refs > 0) ci.refs--;
    proto_volume_info pi;
    to_volume_info(&ci, &pi);
    *status = MHD_HTTP_OK;
    return http_json_response(proto_volume_json(&pi));
}

enum MHD_Result http_handle_volumes(req_ctx *c) {
    http_server *s = c->s;
    int cap = 64;
    cache_info *list = NULL;
    int n;
    /* The catalog can grow between the calls (a new phantom size): retry with room. */
    for (;;) {
        cache_info *nl = realloc(list, (size_t)cap * sizeof *list);
        if (!nl) {
            free(list);
            return http_reply_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "out of memory", "");
        }
        list = nl;
        n = cache_list(s->cache, list, cap);
        if (n <= cap) break;
        cap = n + 16;
    }
    proto_volume_info *pi = calloc(n > 0 ? (size_t)n : 1, sizeof *pi);
    char *body = NULL;
    if (pi) {
        for (int i = 0; i < n; i++) to_volume_info(&list[i], &pi[i]);
        body = proto_volumes_json(pi, n);
    }
    free(pi);
    free(list);
    return http_reply_ok(c, body, "application/json");
}

/* The histogram of a volume c holds, as the answer; releases the volume. Any thread. */
static void histogram_finish(req_ctx *c, const vol *v) {
    http_server *s = c->s;
    struct MHD_Response *r = NULL;
    unsigned int st = MHD_HTTP_OK;
    if (!http_is_detached(c)) {
        uint64_t *counts = malloc((size_t)c->bins * sizeof *counts);
        char *body = NULL;
        if (counts && vol_hist_rebin(v->hist, VOL_HIST_BINS, counts, c->bins) == 0)
            body = proto_histogram_json(c->id, vol_type_name(v->type), v->vmin, v->vmax, counts,
                                        c->bins);
        free(counts);
        if (body) {
            r = http_json_response(body);
        } else {
            r = http_code_response(CR_ENOMEM, "out of memory", "", NULL, &st);
        }
    }
    cache_release(s->cache, v);
    http_async_finish(c, st, r);
}

/* The asynchronous side holds the volume it asked for (a reference): answer by kind - the
 * catalog entry, the histogram, or the render. load_ms: how long the wait for it took. Called
 * from http_acquire (loaded already) and from volume_ready (on the loading worker). */
static void with_volume(req_ctx *c, const vol *v, double load_ms) {
    http_server *s = c->s;
    if (c->kind == A_LOAD) {
        unsigned int st = 0;
        struct MHD_Response *r = http_is_detached(c) ? NULL : http_volume_entry(s, c->id, 1, &st);
        cache_release(s->cache, v);
        http_async_finish(c, st, r);
    } else if (c->kind == A_HIST) {
        histogram_finish(c, v);
    } else if (c->kind == A_SLICE) {
        http_slice_finish(c, v);
    } else if (http_is_detached(c)) {
        cache_release(s->cache, v);
        http_async_finish(c, 0, NULL);
    } else {
        c->v = v;
        c->load_ms = load_ms;
        http_render_start(c);
    }
}

/* An acquire that failed: the answer its code maps to, naming the volume. */
static void acquire_failed(req_ctx *c, cr_code code, const char *err) {
    unsigned int st;
    struct MHD_Response *r = http_is_detached(c)
                                 ? NULL
                                 : http_code_response(code,
                                                      err && err[0] ? err
                                                                    : "volume: load "
                                                                      "failed",
                                                      code == CR_EBUSY ? "" : "volume", NULL, &st);
    http_async_finish(c, r ? st : 0, r);
}

/* The cache's answer for an acquire that had to wait (on the loading worker). */
static void volume_ready(void *user, const vol *v, cr_code code, const char *err) {
    req_ctx *c = user;
    if (!v) {
        acquire_failed(c, code, err);
        return;
    }
    with_volume(c, v, (clk_now() - c->t_load0) * 1e3);
}

/* Acquires c->id (or the request's volume) for the asynchronous side already begun. */
void http_acquire(req_ctx *c, const char *id) {
    http_server *s = c->s;
    char err[256] = "";
    cr_code code = CR_OK;
    const vol *v = NULL;
    c->t_load0 = clk_now();
    int rc = cache_acquire(s->cache, id, &v, volume_ready, c, &code, err);
    /* rc == 0: volume_ready continues on a worker, and c may already be gone. */
    if (rc == 1) {
        with_volume(c, v, 0);
    } else if (rc < 0) {
        if (!err[0]) snprintf(err, sizeof err, "volume '%.*s': cannot load it", 120, id);
        acquire_failed(c, code, err);
    }
}

enum MHD_Result http_with_volume_async(req_ctx *c, async_kind kind) {
    if (!c->id[0]) {
        unsigned int st;
        struct MHD_Response *r = http_volume_entry(c->s, "", 0, &st);
        return http_reply(c, st, r);
    }
    if (http_go_async(c, kind))
        return http_reply_code(c, CR_ESHUTDOWN, "server is shutting down", "");
    http_acquire(c, c->id);
    return MHD_YES;
}

enum MHD_Result http_handle_load(req_ctx *c) {
    return http_with_volume_async(c, A_LOAD);
}

/* GET /api/volumes/{id}/histogram[?bins=N]: loads the volume like a render would. */
enum MHD_Result http_handle_histogram(req_ctx *c) {
    const char *b = MHD_lookup_connection_value(c->conn, MHD_GET_ARGUMENT_KIND, "bins");
    c->bins = 256;
    if (b) {
        char *end;
        errno = 0;
        long n = strtol(b, &end, 10);
        if (!b[0] || *end || errno || n < 1 || n > VOL_HIST_BINS || (n & (n - 1)))
            return http_reply_error(c, MHD_HTTP_BAD_REQUEST,
                                    "bins must be a power of two in 1..4096 (default 256)", "bins");
        c->bins = (int)n;
    }
    return http_with_volume_async(c, A_HIST);
}

enum MHD_Result http_handle_evict(req_ctx *c) {
    char err[256] = "";
    cr_code rc = c->id[0] ? cache_evict(c->s->cache, c->id, err) : CR_ENOENT;
    if (rc == CR_OK) {
        unsigned int st;
        struct MHD_Response *r = http_volume_entry(c->s, c->id, 0, &st);
        return http_reply(c, st, r);
    }
    if (!err[0])
        snprintf(err, sizeof err, "volume '%.*s': unknown volume (see GET /api/volumes)", 120,
                 c->id);
    return http_reply_code(c, rc, err, "volume");
}
