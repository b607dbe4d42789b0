/* http_render.c - the render route: POST /api/render (JSON body) and GET /api/render (query),
 * parsed and validated by proto/, rendered as a job of tiles on the pool, encoded and answered
 * by the worker that finishes the last tile. */
#include "http_internal.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include "../proto/encode.h"
#include "../proto/reply.h"
#include "../proto/stats.h"

/* The job's should_stop hook, before each tile on a worker: has the client gone away? A
 * suspended connection is not polled by libmicrohttpd, so peek at the socket: 0 bytes is an
 * orderly close, an error other than "nothing to read yet" a reset. Data (a pipelined
 * request) means the client is still there. */
static int render_should_stop(void *user) {
    req_ctx *c = user;
    if (atomic_load(&c->s->hard_stop)) return 1;
    if (atomic_load(&c->client_gone)) return 1;
    if (c->fd < 0) return 0;
    char b;
    ssize_t n = recv(c->fd, &b, 1, MSG_PEEK | MSG_DONTWAIT);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
        atomic_store(&c->client_gone, 1);
        return 1;
    }
    return 0;
}

/* The encoded image as the response the request asked for. Worker. */
static struct MHD_Response *image_response(req_ctx *c, unsigned char *img, size_t n,
                                           const char *stats) {
    const proto_request *r = &c->req;
    struct MHD_Response *resp;
    if (r->response == REQ_RESP_JSON) {
        char *b64 = proto_base64(img, n, NULL);
        free(img);
        char *body =
            b64 ? proto_render_json(b64, proto_format_name(r->format), r->width, r->height, stats)
                : NULL;
        free(b64);
        if (!body) return NULL; /* the caller answers 500 */
        resp = http_json_response(body);
    } else {
        resp = MHD_create_response_from_buffer_with_free_callback(n, img, free);
        if (!resp) {
            free(img);
            return NULL;
        }
        MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE, proto_format_mime(r->format));
        http_add_common(resp);
    }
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
    int cancelled = skipped > 0 && (atomic_load(&c->client_gone) || atomic_load(&s->hard_stop));
    unsigned int status = 0;
    struct MHD_Response *resp = NULL;
    if (!cancelled && skipped > 0) {
        /* Tiles skipped without a cancel: a worker ran out of memory for its scratch. */
        status = MHD_HTTP_INTERNAL_SERVER_ERROR;
        resp = http_error_response("out of memory while rendering", "");
    } else if (!cancelled) {
        char err[256] = "";
        unsigned char *img = NULL;
        size_t n = 0;
        double te = job_now();
        _Static_assert((int)REQ_FMT_PNG == (int)ENC_PNG && (int)REQ_FMT_JPEG == (int)ENC_JPEG &&
                           (int)REQ_FMT_EXR == (int)ENC_EXR && (int)REQ_FMT_RAW == (int)ENC_RAW,
                       "request and encoder formats match");
        if (enc_encode((enc_format)c->req.format, j->rgba, c->req.width, c->req.height,
                       c->req.quality, &img, &n, err)) {
            status = MHD_HTTP_INTERNAL_SERVER_ERROR;
            resp = http_error_response(err[0] ? err : "image encoding failed", "format");
        } else {
            t.encode_ms = (job_now() - te) * 1e3;
            t.total_ms = (job_now() - c->t_accept) * 1e3;
            char *stats = proto_stats_json(&total, &t);
            resp = image_response(c, img, n, stats);
            free(stats);
            status = MHD_HTTP_OK;
            if (!resp) {
                status = MHD_HTTP_INTERNAL_SERVER_ERROR;
                resp = http_error_response("out of memory", "");
            }
        }
    }
    double render_ms = t.render_ms;
    pthread_mutex_lock(&s->mu);
    c->job_live = 0;
    pthread_mutex_unlock(&s->mu);
    render_release(c);
    metrics_render(s->metrics, &total, rendered, skipped, render_ms, cancelled);
    /* Cancelled: resp is NULL, so the resumed connection is closed (its client is gone; the
     * library logs that as an "internal error", hence our own line first). */
    if (cancelled && !atomic_load(&s->hard_stop))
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
    /* The coherent algorithm reads the cell classes, shared through the cache by every frame
     * with the same material boundaries. None to be had (out of memory): the frame builds its
     * own, and says so if that fails too. */
    if (c->req.opt.algorithm == RC_COHERENT) {
        char cerr[256];
        c->cls = cache_classes(s->cache, c->v, &c->req.mats, cerr);
    }
    if (job_init(&c->job, c->v, &c->req, s->tile_rows, pool_threads(s->pool), c->cls, err)) {
        render_release(c);
        int oom = strstr(err, "out of memory") != NULL;
        http_async_finish(c, oom ? MHD_HTTP_INTERNAL_SERVER_ERROR : MHD_HTTP_BAD_REQUEST,
                          http_error_response(err, ""));
        return;
    }
    c->job.should_stop = render_should_stop;
    pthread_mutex_lock(&s->mu);
    c->job_live = 1;
    pthread_mutex_unlock(&s->mu);
    if (job_start(&c->job, s->pool, render_done, c)) {
        pthread_mutex_lock(&s->mu);
        c->job_live = 0;
        pthread_mutex_unlock(&s->mu);
        render_release(c);
        http_async_finish(c, MHD_HTTP_SERVICE_UNAVAILABLE,
                          http_busy_response("render queue full, try again"));
    }
    /* Started: render_done answers, and c may already be gone. */
}

typedef struct query_args {
    const char *keys[MAX_QUERY_ARGS];
    const char *values[MAX_QUERY_ARGS];
    int n, overflow;
} query_args;

static enum MHD_Result collect_arg(void *cls, enum MHD_ValueKind kind, const char *key,
                                   const char *value) {
    (void)kind;
    query_args *q = cls;
    if (q->n == MAX_QUERY_ARGS) {
        q->overflow = 1;
        return MHD_NO;
    }
    q->keys[q->n] = key;
    q->values[q->n] = value ? value : ""; /* "?reuse" without "=": an empty value */
    q->n++;
    return MHD_YES;
}

enum MHD_Result http_handle_render(req_ctx *c) {
    char err[256] = "", field[64] = "";
    int rc;
    if (c->method == M_POST) {
        rc = proto_request_parse(c->body ? c->body : "", c->len, &c->req, err, field);
    } else {
        query_args q;
        memset(&q, 0, sizeof q);
        MHD_get_connection_values(c->conn, MHD_GET_ARGUMENT_KIND, collect_arg, &q);
        if (q.overflow) {
            snprintf(err, sizeof err, "query: more than %d parameters", MAX_QUERY_ARGS);
            rc = -1;
        } else {
            rc = proto_request_parse_query(q.keys, q.values, q.n, &c->req, err, field);
        }
    }
    free(c->body); /* parsed: the struct holds everything */
    c->body = NULL;
    if (rc) return http_reply_error(c, MHD_HTTP_BAD_REQUEST, err[0] ? err : "bad request", field);
    if (http_go_async(c, A_RENDER))
        return http_reply(c, MHD_HTTP_SERVICE_UNAVAILABLE,
                          http_busy_response("server is shutting down"));
    http_acquire(c, c->req.volume);
    return MHD_YES;
}
