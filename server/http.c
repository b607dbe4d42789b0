/* http.c - cohray-server's routes on libmicrohttpd (see http.h; the API is README.md "HTTP API").
 *
 * The only file that includes libmicrohttpd. The daemon runs one internal polling thread with
 * epoll and suspend/resume (the mode shared/NOTES-deps.md verified with our own pool;
 * thread-per-connection with suspend hangs). Everything slow happens elsewhere:
 *
 *   access handler, first call   route and method; a Content-Length over the cap is answered
 *                                413 at once; the per-request context is made.
 *   body calls                   appended (render bodies) or counted and dropped (others), the
 *                                cap enforced here too because chunked bodies carry no length.
 *   final call                   fast routes answer right here. A render is parsed
 *                                (proto_request_parse / _query; 400 names the field), then the
 *                                connection is SUSPENDED before anything can complete on another
 *                                thread, then the volume is acquired (a load runs on the pool)
 *                                and the job is started. POST .../load works the same way.
 *   a worker                     the last tile's on_done encodes the image, builds the response,
 *                                releases the volume, records the metrics and resumes the
 *                                connection; the handler is called again and queues it.
 *
 * Request contexts are shared between the HTTP thread and the workers, so they are
 * reference-counted under the server mutex: one reference for libmicrohttpd (dropped in the
 * completion callback), one for the asynchronous side while a load or a render is pending
 * (dropped when it hands over its answer). Whoever drops the last one frees it. The mutex also
 * guards every suspend/resume decision, which is what makes a shutdown that answers the
 * still-waiting requests safe: a connection is resumed exactly once, and never after the daemon
 * has stopped (the completion callback and http_stop mark a context "detached" and the
 * asynchronous side then only cleans up).
 *
 * A suspended connection does not notice its client leaving; the job's should_stop hook peeks
 * at the socket before each tile instead, so an abandoned render skips its remaining tiles. */
#include "http.h"

#include <microhttpd.h>

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <netdb.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "../proto/encode.h"
#include "../core/histogram.h"
#include "../core/sample_io.h"
#include "../proto/reply.h"
#include "../proto/request.h"
#include "../proto/stats.h"
#include "job.h"

#define MAX_QUERY_ARGS 64
#define BODY_INITIAL   4096
/* A body over the cap is read on (and dropped) up to this many more bytes for its 413. */
#define DROP_LIMIT ((size_t)64 << 20)
/* How long http_stop lets the answers it just released go out before stopping the daemon. */
#define STOP_FLUSH_S 2.0
/* Idle keep-alive connections are closed after this (suspended ones never time out). */
#define CONNECTION_TIMEOUT_S 60

typedef enum {
    R_NOT_FOUND = 0, /* an unknown /api route */
    R_RENDER,
    R_VOLUMES,
    R_VOLUME,
    R_VOLUME_LOAD,
    R_VOLUME_HIST,
    R_PRESETS,
    R_HEALTH,
    R_STATS,
    R_METRICS,
    R_STATIC
} route;

enum { M_GET = 1, M_HEAD = 2, M_POST = 4, M_DELETE = 8, M_OPTIONS = 16, M_OTHER = 32 };

typedef enum { A_NONE = 0, A_RENDER, A_LOAD, A_HIST } async_kind;

/* Where the connection is, as far as suspend/resume goes (guarded by the server mutex). */
typedef enum {
    C_ACTIVE = 0, /* libmicrohttpd drives it */
    C_SUSPENDED,  /* waiting for the asynchronous side */
    C_RESUMED,    /* resumed with an answer in resp, the handler not yet called again */
    C_GONE        /* completed: libmicrohttpd has let go of it */
} conn_state;

typedef struct req_ctx req_ctx;

struct http_server {
    struct MHD_Daemon *d;
    int listen_fd;
    int port;
    pool *pool;
    cache *cache;
    metrics *metrics;
    int tile_rows;
    size_t max_body;
    int max_queue;
    char *web_real; /* realpath of the web directory, NULL when there is none */
    char *presets;  /* the GET /api/presets body */
    double t_start;

    pthread_mutex_t mu;
    req_ctx *pending;    /* contexts whose asynchronous side is still running */
    int parked;          /* contexts in C_SUSPENDED or C_RESUMED */
    int stopping;        /* http_stop has begun: suspend no more */
    atomic_int quiesced; /* no new connections; open ones are told to close */
    unsigned long long next_render_id;
    atomic_int active;    /* contexts libmicrohttpd still holds */
    atomic_int hard_stop; /* renders in flight skip their remaining tiles */
};

struct req_ctx {
    http_server *s;
    struct MHD_Connection *conn;
    route rt;
    int method;
    char *url;             /* R_STATIC only: the decoded path */
    char id[CACHE_ID_MAX]; /* R_VOLUME*: the id from the path ("" if too long) */
    int bins;              /* R_VOLUME_HIST: histogram bins asked for */
    double t_accept;       /* monotonic seconds when the headers were in */

    /* Body (HTTP thread only). */
    char *body;
    size_t len, cap, seen;
    size_t dropped; /* bytes read past the cap */
    int keep_body, too_large;

    /* Guarded by s->mu. */
    int refs;
    conn_state cs;
    int detached;              /* no answer from the asynchronous side is wanted any more */
    struct MHD_Response *resp; /* the answer for C_RESUMED (NULL: close the connection) */
    unsigned int status;
    req_ctx *prev, *next; /* s->pending */
    int job_live;         /* job initialised and not yet destroyed (for progress) */

    /* The asynchronous side (one thread at a time: the handler, then the workers in turn). */
    async_kind kind;
    unsigned long long render_id;
    proto_request req;
    const vol *v;
    cls_table *cls; /* the cache's cell classes for this render, or NULL */
    double t_load0, load_ms;
    job job;
    int fd; /* the client's socket, for should_stop */
    atomic_int client_gone;
};

/* ---------------------------------------------------------------- responses */

static const char OOM_JSON[] = "{\"error\":\"out of memory\",\"field\":\"\"}";

/* Every response carries the CORS headers (README "HTTP API"). */
static void add_common(struct MHD_Response *r) {
    MHD_add_response_header(r, "Access-Control-Allow-Origin", "*");
    MHD_add_response_header(r, "Access-Control-Expose-Headers", "X-Cohray-Stats");
}

/* Takes a malloc'd body; NULL (out of memory upstream) gives a fixed error body instead. */
static struct MHD_Response *body_response(char *body, const char *type) {
    struct MHD_Response *r;
    if (body) {
        r = MHD_create_response_from_buffer_with_free_callback(strlen(body), body, free);
        if (!r) free(body);
    } else {
        r = MHD_create_response_from_buffer(sizeof OOM_JSON - 1, (void *)OOM_JSON,
                                            MHD_RESPMEM_PERSISTENT);
        type = "application/json";
    }
    if (!r) return NULL;
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, type);
    add_common(r);
    return r;
}

static struct MHD_Response *json_response(char *body) {
    return body_response(body, "application/json");
}

static struct MHD_Response *error_response(const char *msg, const char *field) {
    return json_response(proto_error_json(msg, field));
}

/* 503 for a full queue: the client may simply try again. */
static struct MHD_Response *busy_response(const char *msg) {
    struct MHD_Response *r = error_response(msg, "");
    if (r) MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "1");
    return r;
}

static void record(req_ctx *c, unsigned int status) {
    metrics_request(c->s->metrics, (int)status, (job_now() - c->t_accept) * 1e3);
}

/* Queues an answer on the HTTP thread (resp not NULL) and lets go of it. */
static enum MHD_Result queue(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
    /* Stopping: keep-alive clients should move on rather than hold the shutdown up. */
    if (atomic_load(&c->s->quiesced))
        MHD_add_response_header(resp, MHD_HTTP_HEADER_CONNECTION, "close");
    enum MHD_Result ret = MHD_queue_response(c->conn, status, resp);
    MHD_destroy_response(resp);
    return ret;
}

/* Records and queues an answer on the HTTP thread. resp NULL (out of memory): close the
 * connection. */
static enum MHD_Result reply(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
    if (!resp) return MHD_NO;
    record(c, status);
    return queue(c, status, resp);
}

static enum MHD_Result reply_error(req_ctx *c, unsigned int status, const char *msg,
                                   const char *field) {
    return reply(c, status, error_response(msg, field));
}

/* 200 with a malloc'd body, or 500 when making it ran out of memory (body NULL). */
static enum MHD_Result reply_ok(req_ctx *c, char *body, const char *type) {
    if (!body) return reply_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "out of memory", "");
    return reply(c, MHD_HTTP_OK, body_response(body, type));
}

/* ---------------------------------------------------------------- contexts */

static void ctx_free(req_ctx *c) {
    if (c->resp) MHD_destroy_response(c->resp);
    free(c->body);
    free(c->url);
    free(c);
}

/* With s->mu held. */
static void pending_unlink(http_server *s, req_ctx *c) {
    if (c->prev)
        c->prev->next = c->next;
    else if (s->pending == c)
        s->pending = c->next;
    if (c->next) c->next->prev = c->prev;
    c->prev = c->next = NULL;
}

/* The asynchronous side begins: suspends the connection (before anything can finish on a
 * worker: a resume must never come before its suspend) and takes the second reference.
 * Returns -1 when the server is stopping (answer at once instead). HTTP thread. */
static int go_async(req_ctx *c, async_kind kind) {
    http_server *s = c->s;
    const union MHD_ConnectionInfo *ci =
        MHD_get_connection_info(c->conn, MHD_CONNECTION_INFO_CONNECTION_FD);
    c->fd = ci ? ci->connect_fd : -1;
    c->kind = kind;
    pthread_mutex_lock(&s->mu);
    if (s->stopping) {
        pthread_mutex_unlock(&s->mu);
        return -1;
    }
    c->refs++;
    c->cs = C_SUSPENDED;
    s->parked++;
    if (kind == A_RENDER) c->render_id = ++s->next_render_id;
    c->next = s->pending;
    if (s->pending) s->pending->prev = c;
    s->pending = c;
    MHD_suspend_connection(c->conn);
    pthread_mutex_unlock(&s->mu);
    return 0;
}

/* The asynchronous side's answer (any thread): hands resp to the connection and resumes it, or
 * drops it when nobody waits any more (the client left, or http_stop answered already). resp
 * NULL closes the connection. Drops the asynchronous reference: c may be gone after this. */
static void async_finish(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
    http_server *s = c->s;
    pthread_mutex_lock(&s->mu);
    pending_unlink(s, c);
    if (!c->detached && c->cs == C_SUSPENDED) {
        /* Recorded before the resume, so a client that reads /api/stats right after its
         * answer sees it counted. */
        if (resp) record(c, status);
        c->resp = resp;
        c->status = status;
        c->cs = C_RESUMED;
        resp = NULL;
        MHD_resume_connection(c->conn);
    }
    int left = --c->refs;
    pthread_mutex_unlock(&s->mu);
    /* From here on c may be freed by the HTTP thread, unless we held the last reference. */
    if (resp) MHD_destroy_response(resp);
    if (left == 0) ctx_free(c);
}

static int is_detached(req_ctx *c) {
    pthread_mutex_lock(&c->s->mu);
    int d = c->detached;
    pthread_mutex_unlock(&c->s->mu);
    return d;
}

/* ---------------------------------------------------------------- volumes */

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
static struct MHD_Response *volume_entry(http_server *s, const char *id, int held,
                                         unsigned int *status) {
    cache_info ci;
    if (!id[0] || cache_get(s->cache, id, &ci)) {
        char msg[256];
        snprintf(msg, sizeof msg, "volume '%.*s': unknown volume (see GET /api/volumes)", 120, id);
        *status = MHD_HTTP_NOT_FOUND;
        return error_response(msg, "volume");
    }
    if (held && ci.refs > 0) ci.refs--;
    proto_volume_info pi;
    to_volume_info(&ci, &pi);
    *status = MHD_HTTP_OK;
    return json_response(proto_volume_json(&pi));
}

static enum MHD_Result handle_volumes(req_ctx *c) {
    http_server *s = c->s;
    int cap = 64;
    cache_info *list = NULL;
    int n;
    /* The catalog can grow between the calls (a new phantom size): retry with room. */
    for (;;) {
        cache_info *nl = realloc(list, (size_t)cap * sizeof *list);
        if (!nl) {
            free(list);
            return reply_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "out of memory", "");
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
    return reply_ok(c, body, "application/json");
}

/* When a queueing failure is the pool being full, it is 503 (try again), not 500. */
static int pool_full(http_server *s) {
    return s->max_queue > 0 && pool_jobs(s->pool) >= s->max_queue;
}

static void render_start(req_ctx *c);

/* The histogram of a volume c holds, as the answer; releases the volume. Any thread. */
static void histogram_finish(req_ctx *c, const vol *v) {
    http_server *s = c->s;
    struct MHD_Response *r = NULL;
    unsigned int st = MHD_HTTP_OK;
    if (!is_detached(c)) {
        uint64_t *counts = malloc((size_t)c->bins * sizeof *counts);
        char *body = NULL;
        if (counts && vol_hist_rebin(v->hist, VOL_HIST_BINS, counts, c->bins) == 0)
            body = proto_histogram_json(c->id, vol_type_name(v->type), v->vmin, v->vmax, counts,
                                        c->bins);
        free(counts);
        if (body) {
            r = json_response(body);
        } else {
            st = MHD_HTTP_INTERNAL_SERVER_ERROR;
            r = error_response("out of memory", "");
        }
    }
    cache_release(s->cache, v);
    async_finish(c, st, r);
}

/* The asynchronous side holds the volume it asked for (a reference): answer by kind - the
 * catalog entry, the histogram, or the render. load_ms: how long the wait for it took. Called
 * from acquire (loaded already) and from volume_ready (on the loading worker). */
static void with_volume(req_ctx *c, const vol *v, double load_ms) {
    http_server *s = c->s;
    if (c->kind == A_LOAD) {
        unsigned int st = 0;
        struct MHD_Response *r = is_detached(c) ? NULL : volume_entry(s, c->id, 1, &st);
        cache_release(s->cache, v);
        async_finish(c, st, r);
    } else if (c->kind == A_HIST) {
        histogram_finish(c, v);
    } else if (is_detached(c)) {
        cache_release(s->cache, v);
        async_finish(c, 0, NULL);
    } else {
        c->v = v;
        c->load_ms = load_ms;
        render_start(c);
    }
}

/* The cache's answer for an acquire that had to wait (on the loading worker). */
static void volume_ready(void *user, const vol *v, const char *err) {
    req_ctx *c = user;
    if (!v) {
        async_finish(c, MHD_HTTP_INTERNAL_SERVER_ERROR,
                     error_response(err ? err : "volume: load failed", "volume"));
        return;
    }
    with_volume(c, v, (job_now() - c->t_load0) * 1e3);
}

/* Acquires c->id (or the request's volume) for the asynchronous side already begun. */
static void acquire(req_ctx *c, const char *id) {
    http_server *s = c->s;
    char err[256] = "";
    int not_found = 0;
    const vol *v = NULL;
    c->t_load0 = job_now();
    int rc = cache_acquire(s->cache, id, &v, volume_ready, c, &not_found, err);
    /* rc == 0: volume_ready continues on a worker, and c may already be gone. */
    if (rc == 1) {
        with_volume(c, v, 0);
    } else if (rc < 0) {
        if (!err[0]) snprintf(err, sizeof err, "volume '%.*s': cannot load it", 120, id);
        if (not_found)
            async_finish(c, MHD_HTTP_NOT_FOUND, error_response(err, "volume"));
        else if (pool_full(s))
            async_finish(c, MHD_HTTP_SERVICE_UNAVAILABLE, busy_response(err));
        else
            async_finish(c, MHD_HTTP_INTERNAL_SERVER_ERROR, error_response(err, "volume"));
    }
}

/* The routes that need c->id's volume loaded (POST .../load, GET .../histogram): 404 for an
 * id too long for the catalog, else the asynchronous side of `kind`. */
static enum MHD_Result with_volume_async(req_ctx *c, async_kind kind) {
    if (!c->id[0]) {
        unsigned int st;
        struct MHD_Response *r = volume_entry(c->s, "", 0, &st);
        return reply(c, st, r);
    }
    if (go_async(c, kind))
        return reply(c, MHD_HTTP_SERVICE_UNAVAILABLE, busy_response("server is shutting down"));
    acquire(c, c->id);
    return MHD_YES;
}

static enum MHD_Result handle_load(req_ctx *c) {
    return with_volume_async(c, A_LOAD);
}

/* GET /api/volumes/{id}/histogram[?bins=N]: loads the volume like a render would. */
static enum MHD_Result handle_histogram(req_ctx *c) {
    const char *b = MHD_lookup_connection_value(c->conn, MHD_GET_ARGUMENT_KIND, "bins");
    c->bins = 256;
    if (b) {
        char *end;
        errno = 0;
        long n = strtol(b, &end, 10);
        if (!b[0] || *end || errno || n < 1 || n > VOL_HIST_BINS || (n & (n - 1)))
            return reply_error(c, MHD_HTTP_BAD_REQUEST,
                               "bins must be a power of two in 1..4096 (default 256)", "bins");
        c->bins = (int)n;
    }
    return with_volume_async(c, A_HIST);
}

static enum MHD_Result handle_presets(req_ctx *c) {
    char *body = strdup(c->s->presets ? c->s->presets : "{\"presets\":[]}");
    return reply_ok(c, body, "application/json");
}

static enum MHD_Result handle_evict(req_ctx *c) {
    char err[256] = "";
    int rc = c->id[0] ? cache_evict(c->s->cache, c->id, err) : -1;
    if (rc == 0) {
        unsigned int st;
        struct MHD_Response *r = volume_entry(c->s, c->id, 0, &st);
        return reply(c, st, r);
    }
    if (!err[0])
        snprintf(err, sizeof err, "volume '%.*s': unknown volume (see GET /api/volumes)", 120,
                 c->id);
    return reply_error(c, rc == -2 ? MHD_HTTP_CONFLICT : MHD_HTTP_NOT_FOUND, err, "volume");
}

/* ---------------------------------------------------------------- renders */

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
        resp = json_response(body);
    } else {
        resp = MHD_create_response_from_buffer_with_free_callback(n, img, free);
        if (!resp) {
            free(img);
            return NULL;
        }
        MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE, proto_format_mime(r->format));
        add_common(resp);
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
        resp = error_response("out of memory while rendering", "");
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
            resp = error_response(err[0] ? err : "image encoding failed", "format");
        } else {
            t.encode_ms = (job_now() - te) * 1e3;
            t.total_ms = (job_now() - c->t_accept) * 1e3;
            char *stats = proto_stats_json(&total, &t);
            resp = image_response(c, img, n, stats);
            free(stats);
            status = MHD_HTTP_OK;
            if (!resp) {
                status = MHD_HTTP_INTERNAL_SERVER_ERROR;
                resp = error_response("out of memory", "");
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
    async_finish(c, status, resp);
}

/* The volume is in c->v: cut the frame into tiles and queue them. Handler or worker. */
static void render_start(req_ctx *c) {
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
        async_finish(c, oom ? MHD_HTTP_INTERNAL_SERVER_ERROR : MHD_HTTP_BAD_REQUEST,
                     error_response(err, ""));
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
        async_finish(c, MHD_HTTP_SERVICE_UNAVAILABLE,
                     busy_response("render queue full, try again"));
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

static enum MHD_Result handle_render(req_ctx *c) {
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
    if (rc) return reply_error(c, MHD_HTTP_BAD_REQUEST, err[0] ? err : "bad request", field);
    if (go_async(c, A_RENDER))
        return reply(c, MHD_HTTP_SERVICE_UNAVAILABLE, busy_response("server is shutting down"));
    acquire(c, c->req.volume);
    return MHD_YES;
}

/* ---------------------------------------------------------------- status routes */

static enum MHD_Result handle_health(req_ctx *c) {
    http_server *s = c->s;
    char *body =
        proto_health_json(job_now() - s->t_start, pool_threads(s->pool), pool_jobs(s->pool));
    return reply_ok(c, body, "application/json");
}

/* The renders in flight with their progress, copied under the lock. Returns how many. */
static int in_flight(http_server *s, proto_render_progress **out) {
    pthread_mutex_lock(&s->mu);
    int n = 0;
    for (req_ctx *c = s->pending; c; c = c->next)
        if (c->kind == A_RENDER) n++;
    proto_render_progress *p = calloc(n > 0 ? (size_t)n : 1, sizeof *p);
    int k = 0;
    for (req_ctx *c = s->pending; p && c; c = c->next) {
        if (c->kind != A_RENDER) continue;
        proto_render_progress *e = &p[k++];
        e->id = c->render_id;
        snprintf(e->volume, sizeof e->volume, "%.*s", (int)sizeof e->volume - 1, c->req.volume);
        e->width = c->req.width;
        e->height = c->req.height;
        e->tiles_total = c->job_live ? c->job.ntiles : 0;
        e->tiles_done = c->job_live ? atomic_load(&c->job.tiles_done) : 0;
        e->loading = !c->job_live;
        e->elapsed_ms = (job_now() - c->t_accept) * 1e3;
    }
    pthread_mutex_unlock(&s->mu);
    /* The cache's lock is taken after ours is released: never the two at once. */
    for (int i = 0; p && i < k; i++) {
        cache_info ci;
        if (p[i].loading && cache_get(s->cache, p[i].volume, &ci) == 0) {
            p[i].load_done = (double)ci.load_done;
            p[i].load_total = (double)ci.load_total;
        }
    }
    *out = p;
    return p ? k : 0;
}

/* server/cache.h's cache_stats has the same fields as proto's plain struct. */
static void cache_numbers(http_server *s, proto_cache_stats *out) {
    cache_stats cs;
    cache_get_stats(s->cache, &cs);
    memset(out, 0, sizeof *out);
    out->hits = cs.hits;
    out->misses = cs.misses;
    out->loads = cs.loads;
    out->load_failures = cs.load_failures;
    out->evictions = cs.evictions;
    out->bytes = cs.bytes;
    out->budget = cs.budget;
    out->entries_loaded = cs.entries_loaded;
}

static enum MHD_Result handle_stats(req_ctx *c) {
    http_server *s = c->s;
    metrics_snapshot ms;
    metrics_get(s->metrics, &ms);
    proto_cache_stats cs;
    cache_numbers(s, &cs);
    proto_render_progress *fl = NULL;
    int nfl = in_flight(s, &fl);
    char *flj = fl ? proto_in_flight_json(fl, nfl) : NULL;
    free(fl);
    char *body = proto_server_stats_json(&ms, &cs, pool_jobs(s->pool), s->max_queue,
                                         pool_threads(s->pool), flj);
    free(flj);
    return reply_ok(c, body, "application/json");
}

static enum MHD_Result handle_metrics(req_ctx *c) {
    http_server *s = c->s;
    metrics_snapshot ms;
    metrics_get(s->metrics, &ms);
    proto_cache_stats cs;
    cache_numbers(s, &cs);
    char *body = metrics_prometheus(&ms, &cs, pool_jobs(s->pool), pool_threads(s->pool));
    return reply_ok(c, body, "text/plain; version=0.0.4; charset=utf-8");
}

/* ---------------------------------------------------------------- static files */

static const char *content_type(const char *path) {
    static const struct {
        const char *ext, *type;
    } types[] = {
        {"html", "text/html; charset=utf-8"},
        {"htm", "text/html; charset=utf-8"},
        {"js", "text/javascript; charset=utf-8"},
        {"mjs", "text/javascript; charset=utf-8"},
        {"css", "text/css; charset=utf-8"},
        {"png", "image/png"},
        {"svg", "image/svg+xml"},
        {"json", "application/json"},
        {"ico", "image/x-icon"},
        {"txt", "text/plain; charset=utf-8"},
        {"jpg", "image/jpeg"},
        {"jpeg", "image/jpeg"},
        {"wasm", "application/wasm"},
    };
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash : path, '.');
    if (!dot) return NULL;
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++)
        if (!strcasecmp(dot + 1, types[i].ext)) return types[i].type;
    return NULL;
}

/* Opens the file a static path names, or returns -1 (answered 404: it does not exist, is not a
 * regular file of a served type, or lies outside the web directory). */
static int open_static(http_server *s, const char *url, const char **type, size_t *size) {
    if (!s->web_real || url[0] != '/') return -1;
    /* No ".." segment at all, even one that would stay inside: the path is a name, not a
     * walk. realpath below catches symlinks that lead out. */
    for (const char *p = url; *p;) {
        while (*p == '/') p++;
        const char *e = strchr(p, '/');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        if (n == 2 && p[0] == '.' && p[1] == '.') return -1;
        p += n;
    }
    char path[PATH_MAX], real[PATH_MAX];
    size_t ul = strlen(url);
    int w = snprintf(path, sizeof path, "%s%s%s", s->web_real, url,
                     url[ul - 1] == '/' ? "index.html" : "");
    if (w < 0 || (size_t)w >= sizeof path) return -1;
    if (!realpath(path, real)) return -1;
    if (!sio_under(s->web_real, real)) return -1;
    *type = content_type(real);
    if (!*type) return -1;
    int fd = open(real, O_RDONLY | O_CLOEXEC);
    if (fd < 0) return -1;
    struct stat st;
    if (fstat(fd, &st) || !S_ISREG(st.st_mode)) {
        close(fd);
        return -1;
    }
    *size = (size_t)st.st_size;
    return fd;
}

static enum MHD_Result not_found(req_ctx *c, const char *what) {
    char msg[256];
    snprintf(msg, sizeof msg, "not found: %.200s", what);
    return reply_error(c, MHD_HTTP_NOT_FOUND, msg, "");
}

static enum MHD_Result method_not_allowed(req_ctx *c, const char *allow) {
    char msg[256];
    snprintf(msg, sizeof msg, "method not allowed here (allowed: %s)", allow);
    struct MHD_Response *r = error_response(msg, "");
    if (r) MHD_add_response_header(r, MHD_HTTP_HEADER_ALLOW, allow);
    return reply(c, MHD_HTTP_METHOD_NOT_ALLOWED, r);
}

static enum MHD_Result handle_static(req_ctx *c) {
    const char *type = NULL;
    size_t size = 0;
    int fd = open_static(c->s, c->url, &type, &size);
    if (fd < 0) return not_found(c, c->url);
    if (!(c->method & (M_GET | M_HEAD))) {
        close(fd);
        return method_not_allowed(c, "GET, HEAD, OPTIONS");
    }
    struct MHD_Response *r = MHD_create_response_from_fd(size, fd); /* owns fd now */
    if (!r) {
        close(fd);
        return reply_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "cannot serve the file", "");
    }
    MHD_add_response_header(r, MHD_HTTP_HEADER_CONTENT_TYPE, type);
    /* The viewer changes with the server: revalidate rather than run a stale copy. */
    MHD_add_response_header(r, MHD_HTTP_HEADER_CACHE_CONTROL, "no-cache");
    add_common(r);
    return reply(c, MHD_HTTP_OK, r);
}

/* ---------------------------------------------------------------- routing */

static int method_bit(const char *m) {
    if (!strcmp(m, "GET")) return M_GET;
    if (!strcmp(m, "HEAD")) return M_HEAD;
    if (!strcmp(m, "POST")) return M_POST;
    if (!strcmp(m, "DELETE")) return M_DELETE;
    if (!strcmp(m, "OPTIONS")) return M_OPTIONS;
    return M_OTHER;
}

/* The route a decoded path names; fills c->id for the volume routes. */
static route route_of(req_ctx *c, const char *url) {
    static const char vol_prefix[] = "/api/volumes/";
    if (!strcmp(url, "/api/render")) return R_RENDER;
    if (!strcmp(url, "/api/volumes")) return R_VOLUMES;
    if (!strcmp(url, "/api/health")) return R_HEALTH;
    if (!strcmp(url, "/api/stats")) return R_STATS;
    if (!strcmp(url, "/api/presets")) return R_PRESETS;
    if (!strcmp(url, "/metrics")) return R_METRICS;
    if (!strncmp(url, vol_prefix, sizeof vol_prefix - 1)) {
        const char *id = url + sizeof vol_prefix - 1;
        size_t n = strlen(id);
        route r = R_VOLUME;
        if (n >= 5 && !strcmp(id + n - 5, "/load")) {
            n -= 5;
            r = R_VOLUME_LOAD;
        } else if (n >= 10 && !strcmp(id + n - 10, "/histogram")) {
            n -= 10;
            r = R_VOLUME_HIST;
        }
        /* An id too long for the catalog is unknown: leave it empty (answered 404). */
        if (n < CACHE_ID_MAX) {
            memcpy(c->id, id, n);
            c->id[n] = '\0';
        }
        return r;
    }
    if (!strcmp(url, "/api") || !strncmp(url, "/api/", 5)) return R_NOT_FOUND;
    return R_STATIC;
}

/* The methods each route takes, for the check and for the Allow header of a 405. */
static int route_methods(route r, const char **allow) {
    switch (r) {
    case R_RENDER:
        *allow = "GET, HEAD, POST, OPTIONS";
        return M_GET | M_HEAD | M_POST;
    case R_VOLUME:
        *allow = "GET, HEAD, DELETE, OPTIONS";
        return M_GET | M_HEAD | M_DELETE;
    case R_VOLUME_LOAD:
        *allow = "POST, OPTIONS";
        return M_POST;
    default:
        *allow = "GET, HEAD, OPTIONS";
        return M_GET | M_HEAD;
    }
}

static enum MHD_Result dispatch(req_ctx *c, const char *url) {
    if (c->too_large) {
        char msg[256];
        snprintf(msg, sizeof msg, "request body larger than %zu bytes", c->s->max_body);
        return reply_error(c, MHD_HTTP_CONTENT_TOO_LARGE, msg, "");
    }
    if (c->method == M_OPTIONS) {
        /* The CORS preflight, on any path. */
        struct MHD_Response *r =
            MHD_create_response_from_buffer(0, (void *)"", MHD_RESPMEM_PERSISTENT);
        if (!r) return MHD_NO;
        add_common(r);
        MHD_add_response_header(r, "Access-Control-Allow-Methods", "GET, POST, DELETE, OPTIONS");
        MHD_add_response_header(r, "Access-Control-Allow-Headers", "Content-Type");
        MHD_add_response_header(r, "Access-Control-Max-Age", "86400");
        return reply(c, MHD_HTTP_NO_CONTENT, r);
    }
    if (c->rt == R_NOT_FOUND) return not_found(c, url);
    if (c->rt == R_STATIC) return handle_static(c);
    const char *allow;
    if (!(route_methods(c->rt, &allow) & c->method)) return method_not_allowed(c, allow);
    switch (c->rt) {
    case R_RENDER:
        return handle_render(c);
    case R_VOLUMES:
        return handle_volumes(c);
    case R_VOLUME:
        if (c->method == M_DELETE) return handle_evict(c);
        {
            unsigned int st;
            struct MHD_Response *r = volume_entry(c->s, c->id, 0, &st);
            return reply(c, st, r);
        }
    case R_VOLUME_LOAD:
        return handle_load(c);
    case R_VOLUME_HIST:
        return handle_histogram(c);
    case R_PRESETS:
        return handle_presets(c);
    case R_HEALTH:
        return handle_health(c);
    case R_STATS:
        return handle_stats(c);
    case R_METRICS:
        return handle_metrics(c);
    default:
        return not_found(c, url);
    }
}

/* A body part: kept for POST /api/render, counted and dropped for everything else. Returns 0,
 * or -1 when the body went over the cap. */
static int take_body(req_ctx *c, const char *data, size_t n) {
    if (c->too_large) return -1;
    if (n > c->s->max_body - c->seen) {
        c->too_large = 1;
        free(c->body);
        c->body = NULL;
        c->len = c->cap = 0;
        return -1;
    }
    c->seen += n;
    if (!c->keep_body) return 0;
    if (c->len + n + 1 > c->cap) {
        size_t cap = c->cap ? c->cap : BODY_INITIAL;
        while (cap < c->len + n + 1) cap *= 2;
        char *nb = realloc(c->body, cap);
        if (!nb) return -2;
        c->body = nb;
        c->cap = cap;
    }
    memcpy(c->body + c->len, data, n);
    c->len += n;
    c->body[c->len] = '\0';
    return 0;
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *conn, const char *url,
                                  const char *method, const char *version, const char *upload_data,
                                  size_t *upload_data_size, void **con_cls) {
    (void)version;
    http_server *s = cls;
    req_ctx *c = *con_cls;
    if (!c) {
        /* First call: the headers are in. */
        c = calloc(1, sizeof *c);
        if (!c) return MHD_NO;
        c->s = s;
        c->conn = conn;
        c->t_accept = job_now();
        c->refs = 1; /* libmicrohttpd's, dropped in on_completed */
        c->fd = -1;
        atomic_init(&c->client_gone, 0);
        c->method = method_bit(method);
        c->rt = route_of(c, url);
        if (c->rt == R_STATIC && !(c->url = strdup(url))) {
            free(c);
            return MHD_NO;
        }
        c->keep_body = c->rt == R_RENDER && c->method == M_POST;
        *con_cls = c;
        atomic_fetch_add(&s->active, 1);
        const char *cl =
            MHD_lookup_connection_value(conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_CONTENT_LENGTH);
        if (cl) {
            char *end;
            errno = 0;
            unsigned long long v = strtoull(cl, &end, 10);
            if (errno == ERANGE || v > s->max_body) {
                c->too_large = 1;
                return dispatch(c, url); /* 413 before reading any of it */
            }
        }
        return MHD_YES;
    }
    pthread_mutex_lock(&s->mu);
    conn_state cs = c->cs;
    struct MHD_Response *resp = NULL;
    unsigned int status = 0;
    if (cs == C_RESUMED) {
        resp = c->resp;
        status = c->status;
        c->resp = NULL;
        c->cs = C_ACTIVE;
        s->parked--;
    }
    pthread_mutex_unlock(&s->mu);
    if (cs == C_RESUMED) {
        /* The asynchronous side's answer (recorded in the metrics when it was made). */
        if (!resp) return MHD_NO; /* the render was cancelled: its client is gone */
        return queue(c, status, resp);
    }
    if (*upload_data_size) {
        size_t n = *upload_data_size;
        *upload_data_size = 0;
        int rc = take_body(c, upload_data, n);
        if (rc == -2) return MHD_NO; /* out of memory: drop the connection */
        /* Over the cap (a chunked body has no Content-Length to check up front).
         * libmicrohttpd 0.9.75 cannot queue a response in the middle of a body (it reports
         * an internal error), so the rest is read and dropped and the final call answers 413;
         * a client that goes on sending far beyond is cut off. */
        if (rc == -1 && (c->dropped += n) > DROP_LIMIT) return MHD_NO;
        return MHD_YES;
    }
    return dispatch(c, url);
}

static void on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
                         enum MHD_RequestTerminationCode toe) {
    (void)conn;
    (void)toe;
    http_server *s = cls;
    req_ctx *c = *con_cls;
    if (!c) return;
    *con_cls = NULL;
    pthread_mutex_lock(&s->mu);
    if (c->cs == C_SUSPENDED || c->cs == C_RESUMED) s->parked--;
    /* Should a suspended connection ever be completed, the asynchronous side must not resume
     * it: it no longer exists. */
    c->detached = 1;
    c->cs = C_GONE;
    struct MHD_Response *resp = c->resp;
    c->resp = NULL;
    int left = --c->refs;
    pthread_mutex_unlock(&s->mu);
    atomic_store(&c->client_gone, 1); /* nobody to answer: a render still running stops */
    if (resp) MHD_destroy_response(resp);
    atomic_fetch_sub(&s->active, 1);
    if (left == 0) ctx_free(c);
}

/* ---------------------------------------------------------------- lifecycle */

/* libmicrohttpd's own messages, prefixed like ours. */
static void mhd_log(void *cls, const char *fmt, va_list ap) {
    (void)cls;
    char line[512];
    vsnprintf(line, sizeof line, fmt, ap);
    size_t n = strlen(line);
    while (n && line[n - 1] == '\n') line[--n] = '\0';
    fprintf(stderr, "cohray-server: libmicrohttpd: %s\n", line);
}

/* Our own listening socket, so a bad address or a busy port comes back as a message. */
static int open_listener(const char *host, int port, int *family, char err[256]) {
    struct addrinfo hints, *res = NULL;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    char ps[16];
    snprintf(ps, sizeof ps, "%d", port);
    int rc = getaddrinfo(host && host[0] ? host : NULL, ps, &hints, &res);
    if (rc) {
        snprintf(err, 256, "listen address %s: %s", host ? host : "", gai_strerror(rc));
        return -1;
    }
    int fd = -1, saved = 0;
    for (struct addrinfo *a = res; a; a = a->ai_next) {
        fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
        if (fd < 0) {
            saved = errno;
            continue;
        }
        int one = 1;
        setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
        if (bind(fd, a->ai_addr, a->ai_addrlen) == 0 && listen(fd, SOMAXCONN) == 0) {
            *family = a->ai_family;
            break;
        }
        saved = errno;
        close(fd);
        fd = -1;
    }
    freeaddrinfo(res);
    if (fd < 0) snprintf(err, 256, "cannot listen on %s:%d: %s", host, port, strerror(saved));
    return fd;
}

static int bound_port(int fd) {
    struct sockaddr_storage ss;
    socklen_t len = sizeof ss;
    if (getsockname(fd, (struct sockaddr *)&ss, &len)) return -1;
    if (ss.ss_family == AF_INET) return ntohs(((struct sockaddr_in *)&ss)->sin_port);
    if (ss.ss_family == AF_INET6) return ntohs(((struct sockaddr_in6 *)&ss)->sin6_port);
    return -1;
}

http_server *http_start(const http_options *o, pool *p, cache *c, metrics *m, char err[256]) {
    if (!o || !p || !c || !m) {
        snprintf(err, 256, "http_start: missing pool, cache or metrics");
        return NULL;
    }
    if (o->port < 0 || o->port > 65535) {
        snprintf(err, 256, "listen port %d out of range 0..65535", o->port);
        return NULL;
    }
    http_server *s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(err, 256, "out of memory");
        return NULL;
    }
    s->pool = p;
    s->cache = c;
    s->metrics = m;
    s->tile_rows = o->tile_rows > 0 ? o->tile_rows : 8;
    s->max_body = o->max_body;
    s->max_queue = o->max_queue;
    s->t_start = job_now();
    s->listen_fd = -1;
    atomic_init(&s->active, 0);
    atomic_init(&s->hard_stop, 0);
    atomic_init(&s->quiesced, 0);
    pthread_mutex_init(&s->mu, NULL);
    if (o->web_dir && o->web_dir[0]) s->web_real = realpath(o->web_dir, NULL);
    if (o->presets_json && !(s->presets = strdup(o->presets_json))) {
        snprintf(err, 256, "http: out of memory");
        http_free(s);
        return NULL;
    }

    int family = AF_INET;
    s->listen_fd = open_listener(o->host, o->port, &family, err);
    if (s->listen_fd < 0) {
        http_free(s);
        return NULL;
    }
    s->port = bound_port(s->listen_fd);
    unsigned int flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL |
                         MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG;
    if (family == AF_INET6) flags |= MHD_USE_IPv6;
    s->d = MHD_start_daemon(flags, (uint16_t)s->port, NULL, NULL, on_request, s,
                            MHD_OPTION_EXTERNAL_LOGGER, mhd_log, NULL, /* first, or ignored */
                            MHD_OPTION_LISTEN_SOCKET, s->listen_fd, MHD_OPTION_NOTIFY_COMPLETED,
                            on_completed, s, MHD_OPTION_CONNECTION_TIMEOUT,
                            (unsigned int)CONNECTION_TIMEOUT_S, MHD_OPTION_END);
    if (!s->d) {
        snprintf(err, 256, "libmicrohttpd failed to start on port %d", s->port);
        http_free(s);
        return NULL;
    }
    return s;
}

int http_port(const http_server *s) {
    return s ? s->port : -1;
}

void http_quiesce(http_server *s) {
    if (!s || !s->d || atomic_load(&s->quiesced)) return;
    atomic_store(&s->quiesced, 1);
    /* Returns our listening socket; libmicrohttpd no longer accepts on it (or closes it). */
    MHD_quiesce_daemon(s->d);
}

int http_active(http_server *s) {
    return s ? atomic_load(&s->active) : 0;
}

void http_stop(http_server *s) {
    if (!s || !s->d) return;
    http_quiesce(s);
    /* Whatever still waits gets a 503 now (suspended connections must all be resumed before
     * the daemon stops), and renders still on the pool skip their remaining tiles. */
    atomic_store(&s->hard_stop, 1);
    pthread_mutex_lock(&s->mu);
    s->stopping = 1;
    for (req_ctx *c = s->pending; c; c = c->next) {
        if (c->detached || c->cs != C_SUSPENDED) continue;
        c->detached = 1;
        c->resp = busy_response("server is shutting down");
        c->status = MHD_HTTP_SERVICE_UNAVAILABLE;
        c->cs = C_RESUMED;
        metrics_request(s->metrics, MHD_HTTP_SERVICE_UNAVAILABLE, (job_now() - c->t_accept) * 1e3);
        MHD_resume_connection(c->conn);
    }
    pthread_mutex_unlock(&s->mu);
    /* Let libmicrohttpd take them back and send those answers. */
    double end = job_now() + STOP_FLUSH_S;
    for (;;) {
        pthread_mutex_lock(&s->mu);
        int parked = s->parked;
        pthread_mutex_unlock(&s->mu);
        if (parked == 0 || job_now() > end) break;
        struct timespec ts = {0, 10 * 1000 * 1000};
        nanosleep(&ts, NULL);
    }
    MHD_stop_daemon(s->d); /* closes the remaining connections: on_completed for each */
    s->d = NULL;
    if (s->listen_fd >= 0) close(s->listen_fd);
    s->listen_fd = -1;
}

void http_free(http_server *s) {
    if (!s) return;
    if (s->d) http_stop(s);
    if (s->listen_fd >= 0) close(s->listen_fd);
    /* Contexts still pending here belong to an asynchronous side that never answered (the pool
     * and the cache are gone, so it never will): free them. */
    req_ctx *c = s->pending;
    while (c) {
        req_ctx *n = c->next;
        if (c->job_live) job_destroy(&c->job);
        ctx_free(c);
        c = n;
    }
    pthread_mutex_destroy(&s->mu);
    free(s->web_real);
    free(s->presets);
    free(s);
}
