/* http_render.c - the render routes: POST /api/render (JSON body), GET /api/render (query) and
 * POST /api/volumes/{id}/render (the body, its volume named by the path),
 * parsed and validated by proto/, admitted against the frame memory budget, rendered as a job of
 * tiles on the pool, encoded and answered by the worker that finishes the last tile.
 *
 * A render stops early for three reasons, each raised by the watch thread (http_conn.c) or by
 * http_stop through the context's cancel flag, which the job's tiles read every ray: its
 * deadline (answered 504 with the stats so far), its client leaving (no answer: the connection
 * is closed), the server stopping (503). */
#include "http_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../proto/encode.h"
#include "../proto/reply.h"
#include "../proto/stats.h"
#include "fault.h"

/* A response's bytes stay counted in the frame budget until libmicrohttpd frees it (sent, or
 * dropped): its free callback gives them back. */
typedef struct held_buf {
    void *buf;
    budget *b;
    size_t n;
} held_buf;

static void held_free(void *cls) {
    held_buf *h = cls;
    free(h->buf);
    budget_give(h->b, h->n);
    free(h);
}

/* A response owning buf (n bytes), counted in c's reservation until freed. Takes buf. */
static struct MHD_Response *held_response(req_ctx *c, void *buf, size_t n) {
    held_buf *h = malloc(sizeof *h);
    struct MHD_Response *r = NULL;
    if (h) {
        *h = (held_buf){buf, &c->s->frames, n <= c->reserved ? n : c->reserved};
        r = MHD_create_response_from_buffer_with_free_callback_cls(n, buf, held_free, h);
        if (r) {
            c->reserved -= h->n; /* now the response's */
            return r;
        }
        free(h);
    }
    free(buf);
    return NULL;
}

/* The encoded image as the response the request asked for. Worker. Takes img. */
static struct MHD_Response *image_response(req_ctx *c, unsigned char *img, size_t n,
                                           const char *stats) {
    const proto_request *r = &c->req;
    struct MHD_Response *resp;
    if (r->response == REQ_RESP_JSON) {
        char *b64 = proto_base64(img, n, NULL);
        free(img);
        char *body = b64 ? proto_render_json(b64, proto_format_name(r->format), r->width, r->height,
                                             c->job.depth, stats)
                         : NULL;
        free(b64);
        if (!body) return NULL; /* the caller answers 500 */
        resp = held_response(c, body, strlen(body));
        if (resp) MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE, "application/json");
    } else {
        resp = held_response(c, img, n);
        if (resp)
            MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE,
                                    proto_format_mime(r->format));
    }
    if (resp) http_add_common(resp);
    if (resp && stats) MHD_add_response_header(resp, "X-Cohray-Stats", stats);
    return resp;
}

/* Gives back what a render held: the frame, the cell classes, the volume. */
static void render_release(req_ctx *c) {
    http_server *s = c->s;
    job_destroy(&c->job);
    cache_classes_release(s->cache, c->v, c->cls);
    cache_release(s->cache, c->v);
    c->cls = NULL;
    c->v = NULL;
}

/* Encodes the finished frame into the answer. Worker. */
static struct MHD_Response *encode_answer(req_ctx *c, job *j, rc_stats *total, proto_timing *t,
                                          unsigned int *status) {
    char err[256] = "";
    unsigned char *img = NULL;
    size_t n = 0;
    double te = clk_now();
    _Static_assert((int)REQ_FMT_PNG == (int)ENC_PNG && (int)REQ_FMT_JPEG == (int)ENC_JPEG &&
                       (int)REQ_FMT_EXR == (int)ENC_EXR && (int)REQ_FMT_RAW == (int)ENC_RAW,
                   "request and encoder formats match");
    fault_begin(FAULT_ENCODE);
    int rc = enc_encode_depth((enc_format)c->req.format, j->rgba, j->depth, c->req.width,
                              c->req.height, c->req.quality, &img, &n, err);
    struct MHD_Response *resp = NULL;
    if (rc == 0) {
        t->encode_ms = (clk_now() - te) * 1e3;
        t->total_ms = (clk_now() - c->t_accept) * 1e3;
        char *stats = proto_stats_json(total, t);
        resp = image_response(c, img, n, stats);
        free(stats);
    }
    fault_end();
    if (rc) {
        fprintf(stderr, "cohray-server: render %llu: encoding failed: %s\n", c->render_id, err);
        return http_code_response(CR_EIO, err[0] ? err : "image encoding failed", "format", NULL,
                                  status);
    }
    if (!resp)
        return http_code_response(CR_ENOMEM, "out of memory while encoding", "", NULL, status);
    *status = MHD_HTTP_OK;
    return resp;
}

/* on_done of the job, on the worker that finished (or skipped) the last tile. */
static void render_done(job *j, void *user) {
    req_ctx *c = user;
    http_server *s = c->s;
    rc_stats total;
    proto_timing t;
    memset(&t, 0, sizeof t);
    job_summary(j, &total, &t);
    t.load_ms = c->load_ms;
    int skipped = atomic_load(&j->tiles_skipped);
    int ntiles = j->ntiles;
    int rendered = ntiles - skipped;
    cr_code why = (cr_code)atomic_load(&c->why);
    unsigned int status = 0;
    struct MHD_Response *resp = NULL;
    if (why == CR_ETIMEDOUT) {
        /* Past its deadline: 504 with how far it got. */
        t.total_ms = (clk_now() - c->t_accept) * 1e3;
        char *stats = proto_stats_json(&total, &t);
        char msg[256];
        snprintf(msg, sizeof msg,
                 "render stopped at its deadline of %.0f ms (%d of %d tiles rendered)",
                 (c->deadline - c->t_accept) * 1e3, rendered, ntiles);
        resp = http_code_response(CR_ETIMEDOUT, msg, c->req.timeout_ms ? "timeout_ms" : "", stats,
                                  &status);
        free(stats);
    } else if (why == CR_ESHUTDOWN) {
        resp = http_code_response(CR_ESHUTDOWN, "server is shutting down", "", NULL, &status);
    } else if (why == CR_OK && atomic_load(&j->scratch_failed)) {
        resp = http_code_response(CR_ENOMEM, "out of memory while rendering", "", NULL, &status);
    } else if (why == CR_OK) {
        resp = encode_answer(c, j, &total, &t, &status);
    }
    double render_ms = t.render_ms;
    pthread_mutex_lock(&s->mu);
    c->job_live = 0;
    pthread_mutex_unlock(&s->mu);
    render_release(c);
    int cancelled = why == CR_ECANCELED;
    metrics_render(s->metrics, &total, rendered, skipped, render_ms, cancelled);
    /* Cancelled: resp is NULL, so the resumed connection is closed (its client is gone; the
     * library logs that as an "internal error", hence our own line first). */
    if (cancelled)
        fprintf(stderr,
                "cohray-server: render %llu cancelled, the client went away (%d of %d "
                "tiles skipped)\n",
                c->render_id, skipped, ntiles);
    http_async_finish(c, status, resp);
}

/* The volume is in c->v: cut the frame into tiles and queue them. Handler or worker. */
void http_render_start(req_ctx *c) {
    http_server *s = c->s;
    char err[256] = "";
    pthread_mutex_lock(&s->mu);
    c->acquiring = 0; /* from here the job's cancel flag stops it */
    pthread_mutex_unlock(&s->mu);
    /* The coherent algorithm reads the cell classes, shared through the cache by every frame
     * with the same material boundaries. None to be had (out of memory): the frame builds its
     * own, and says so if that fails too. */
    if (c->req.opt.algorithm == RC_COHERENT && rc_uses_classes(c->req.opt.mode)) {
        char cerr[256];
        mat_set model;
        rc_traversal_model(&c->req.mats, &c->req.opt, &model);
        c->cls = cache_classes(s->cache, c->v, &model, cerr);
    }
    cr_code rc = job_init(&c->job, c->v, &c->req, s->tile_rows, pool_threads(s->pool), c->cls, err);
    if (rc != CR_OK) {
        render_release(c);
        unsigned int st;
        /* Valid on its own but not for this volume (a step too small for its size): no one
         * field of the request is at fault. */
        struct MHD_Response *r = http_code_response(rc, err, "", NULL, &st);
        http_async_finish(c, st, r);
        return;
    }
    job_share_cancel(&c->job, &c->cancel);
    pthread_mutex_lock(&s->mu);
    c->job_live = 1;
    pthread_mutex_unlock(&s->mu);
    if (job_start(&c->job, s->pool, render_done, c)) {
        pthread_mutex_lock(&s->mu);
        c->job_live = 0;
        pthread_mutex_unlock(&s->mu);
        render_release(c);
        unsigned int st;
        struct MHD_Response *r =
            http_code_response(CR_EBUSY, "render queue full, try again", "", NULL, &st);
        http_async_finish(c, st, r);
    }
    /* Started: render_done answers, and c may already be gone. */
}

enum MHD_Result http_handle_render(req_ctx *c) {
    http_server *s = c->s;
    char err[256] = "", field[64] = "";
    int rc;
    if (c->rt == R_VOLUME_RENDER) {
        rc = proto_request_parse_for(c->body ? c->body : "", c->len, c->id, &c->req, err, field);
    } else if (c->method == M_POST) {
        rc = proto_request_parse(c->body ? c->body : "", c->len, &c->req, err, field);
    } else {
        http_query q = {0};
        if (http_query_collect(c, &q)) {
            snprintf(err, sizeof err, "query: more than %d parameters", MAX_QUERY_ARGS);
            rc = -1;
        } else {
            rc = proto_request_parse_query(q.keys, q.values, q.n, &c->req, err, field);
        }
    }
    free(c->body); /* parsed: the struct holds everything */
    c->body = NULL;
    if (rc) return http_reply_code(c, CR_EINVAL, err[0] ? err : "bad request", field);
    /* Its memory first: a frame that cannot fit now waits for nothing (503), one that can never
     * fit is told which dimension to lower (413). */
    size_t need = budget_frame_bytes(&c->req);
    cr_code bc = budget_take(&s->frames, need, err);
    if (bc != CR_OK)
        return http_reply_code(
            c, bc, err,
            bc == CR_ETOOBIG ? (c->req.width >= c->req.height ? "width" : "height") : "");
    c->reserved = need;
    double limit = s->max_render_s;
    if (c->req.timeout_ms > 0 && c->req.timeout_ms * 1e-3 < limit) limit = c->req.timeout_ms * 1e-3;
    c->deadline = c->t_accept + limit;
    if (http_go_async(c, A_RENDER))
        return http_reply_code(c, CR_ESHUTDOWN, "server is shutting down", "");
    http_acquire(c, c->req.volume);
    return MHD_YES;
}
