/* http_internal.h - what the files of cohray-server's HTTP front share (server/http*.c): the
 * server and request-context structs, the context's suspend/resume states, and the helpers each
 * file offers the others. Nothing outside server/http*.c includes it; like core/render_internal.h
 * it is the seam between the files of one module, not an API.
 *
 * The files, by concern:
 *   http.c          the daemon: start, quiesce, stop, free; the listening socket
 *   http_route.c    the access handler: routing, methods, bodies, completion
 *   http_reply.c    responses: JSON bodies, errors, the status a code maps to, queueing
 *   http_ctx.c      request contexts: references, suspend and resume, the pending list
 *   http_volume.c   the volume routes (list, entry, load, histogram, evict) and acquiring volumes
 *   http_slice.c    GET /api/volumes/{id}/slice: a 2D slice, resampled and windowed
 *   http_render.c   the render route: parse, job, encode, answer
 *   http_status.c   health, stats, metrics, presets
 *   http_static.c   the viewer's static files
 *   http_guard.c    who may do what: the Host check, the admin token, cross-origin and NUL
 *                   checks
 *   http_conn.c     connections and deadlines: the per-connection track, the watch thread
 *                   (request and send timeouts, render deadlines, clients that left)
 *
 * Threads: the HTTP thread (libmicrohttpd's one polling thread) runs the access handler and the
 * completion callback; pool workers run loads, tiles and render_done. What each field is
 * guarded by is said next to it. */
#ifndef COHRAY_HTTP_INTERNAL_H
#define COHRAY_HTTP_INTERNAL_H

#include <microhttpd.h>

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>

#include "../proto/request.h"
#include "../proto/slice.h"
#include "budget.h"
#include "clock.h"
#include "errcode.h"
#include "http.h"
#include "job.h"

#define MAX_QUERY_ARGS 64
#define BODY_INITIAL   4096
/* A body over the cap is read on (and dropped) up to this many more bytes for its 413. */
#define DROP_LIMIT ((size_t)64 << 20)
/* How long http_stop lets the answers it just released go out before stopping the daemon. */
#define STOP_FLUSH_S 2.0
/* How often the watch thread looks at renders in flight and at connections. */
#define WATCH_PERIOD_S 0.01

typedef enum {
    R_NOT_FOUND = 0, /* an unknown /api route */
    R_RENDER,
    R_VOLUMES,
    R_VOLUME,
    R_VOLUME_LOAD,
    R_VOLUME_HIST,
    R_VOLUME_RENDER, /* POST /api/volumes/{id}/render: a render whose volume is in the path */
    R_VOLUME_SLICE,
    R_PRESETS,
    R_HEALTH,
    R_STATS,
    R_METRICS,
    R_STATIC
} route;

enum { M_GET = 1, M_HEAD = 2, M_POST = 4, M_DELETE = 8, M_OPTIONS = 16, M_OTHER = 32 };

typedef enum { A_NONE = 0, A_RENDER, A_LOAD, A_HIST, A_SLICE } async_kind;

/* Where the connection is, as far as suspend/resume goes (guarded by the server mutex).
 * Transitions: ACTIVE -> SUSPENDED (http_go_async) -> RESUMED (the asynchronous side's answer,
 * an early answer of the watch thread, or http_stop) -> ACTIVE (the handler queues it); any ->
 * GONE (the completion callback). */
typedef enum {
    C_ACTIVE = 0, /* libmicrohttpd drives it */
    C_SUSPENDED,  /* waiting for the asynchronous side */
    C_RESUMED,    /* resumed with an answer in resp, the handler not yet called again */
    C_GONE        /* completed: libmicrohttpd has let go of it */
} conn_state;

/* What a connection is doing, for its deadlines (http_conn.c). */
typedef enum {
    P_READ = 0, /* waiting for a request's header and body: request_timeout_s */
    P_HANDLE,   /* the request is in, being answered (renders have their own deadline) */
    P_SEND      /* the answer is queued, the client is taking it: send_timeout_s */
} conn_phase;

/* One open connection, from libmicrohttpd's "started" notice to its "closed" one (its socket
 * context). fd is our own duplicate of the socket, so shutting it down from the watch thread
 * never races with libmicrohttpd closing (and the kernel reusing) its descriptor. */
typedef struct conn_track {
    struct conn_track *prev, *next; /* s->conns, under s->conn_mu */
    int fd;
    atomic_int phase;      /* conn_phase */
    atomic_llong since_ns; /* when the phase began (monotonic) */
    int cut;               /* shut down by the watch thread (under s->conn_mu) */
} conn_track;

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

    /* Limits (fixed after http_start). */
    double max_render_s, request_timeout_s, send_timeout_s;
    budget frames; /* memory for frames in flight */
    int frames_ok; /* frames was made */
    /* Who may do what (fixed after http_start). */
    char token[256]; /* the admin token, "" for none */
    size_t token_len;
    char (*hosts)[256]; /* names the Host header may carry besides loopback and IP literals */
    int nhosts;
    int any_host; /* "*" among them, or a wildcard listen address without names */

    int sync_ok; /* mu and conn_mu were made */
    pthread_mutex_t mu;
    req_ctx *pending;    /* contexts whose asynchronous side is still running */
    int parked;          /* contexts in C_SUSPENDED or C_RESUMED */
    int stopping;        /* http_stop has begun: suspend no more */
    atomic_int quiesced; /* no new connections; open ones are told to close */
    unsigned long long next_render_id;
    atomic_int active;    /* contexts libmicrohttpd still holds */
    atomic_int hard_stop; /* renders in flight stop now */

    /* Connections (http_conn.c), under conn_mu. */
    pthread_mutex_t conn_mu;
    conn_track *conns;
    int nconns;
    /* The watch thread (http_conn.c). */
    pthread_t watch;
    int watch_started;
    atomic_int watch_stop;
};

struct req_ctx {
    http_server *s;
    struct MHD_Connection *conn;
    conn_track *ct; /* its connection's track (NULL if none) */
    route rt;
    int method;
    int http10;              /* an HTTP/1.0 request (no interim responses) */
    char *url;               /* the decoded path */
    char id[CACHE_ID_MAX];   /* R_VOLUME*: the id from the path ("" if too long) */
    int bins;                /* R_VOLUME_HIST: histogram bins asked for */
    proto_slice_query slice; /* R_VOLUME_SLICE: the parameters */
    double t_accept;         /* monotonic seconds when the headers were in */
    double deadline;         /* A_RENDER: monotonic seconds after which it answers 504 */
    size_t reserved;         /* A_RENDER: bytes of s->frames this request holds */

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
    int probed;           /* the half-close probe was sent (http_conn.c) */
    int acquiring;        /* A_RENDER: waiting for its volume (http_go_async .. render start) */

    /* The asynchronous side (one thread at a time: the handler, then the workers in turn). */
    async_kind kind;
    unsigned long long render_id;
    proto_request req;
    const vol *v;
    cls_table *cls; /* the cache's cell classes for this render, or NULL */
    double t_load0, load_ms;
    job job;
    int fd;            /* the client's socket (libmicrohttpd's), while suspended */
    atomic_int cancel; /* the job's cancel flag: raised with a reason in why */
    atomic_int why;    /* CR_OK, or why the render is stopped: CR_ECANCELED (the client left),
                          CR_ETIMEDOUT (its deadline), CR_ESHUTDOWN */
};

/* ---- http_reply.c ---- */
void http_add_common(struct MHD_Response *r);
struct MHD_Response *http_body_response(char *body, const char *type);
struct MHD_Response *http_json_response(char *body);
struct MHD_Response *http_error_response(const char *msg, const char *field);
struct MHD_Response *http_busy_response(const char *msg);
/* The HTTP status of an error code (the one table: errcode.h's comments). */
unsigned int http_status_of(cr_code code);
/* The error answer for a code: its status, a JSON body naming the field, Retry-After on a
 * CR_EBUSY / CR_ESHUTDOWN; stats (may be NULL) is added as "stats". */
struct MHD_Response *http_code_response(cr_code code, const char *msg, const char *field,
                                        const char *stats, unsigned int *status);
enum MHD_Result http_reply_code(req_ctx *c, cr_code code, const char *msg, const char *field);
void http_record(req_ctx *c, unsigned int status);
enum MHD_Result http_queue(req_ctx *c, unsigned int status, struct MHD_Response *resp);
enum MHD_Result http_reply(req_ctx *c, unsigned int status, struct MHD_Response *resp);
enum MHD_Result http_reply_error(req_ctx *c, unsigned int status, const char *msg,
                                 const char *field);
enum MHD_Result http_reply_ok(req_ctx *c, char *body, const char *type);
enum MHD_Result http_not_found(req_ctx *c, const char *what);
enum MHD_Result http_method_not_allowed(req_ctx *c, const char *allow);

/* ---- http_ctx.c ---- */
void http_ctx_free(req_ctx *c);
/* Drops a reference taken under s->mu; frees c when it was the last. */
void http_ctx_unref(req_ctx *c);
/* Answers a suspended request now, before its asynchronous side is done (a deadline, a client
 * gone, shutdown): the side then only cleans up. resp NULL closes the connection. Any thread;
 * not with s->mu held. Returns 1 if this answer was taken, 0 if another came first. */
int http_answer_early(req_ctx *c, unsigned int status, struct MHD_Response *resp);
int http_go_async(req_ctx *c, async_kind kind);
void http_async_finish(req_ctx *c, unsigned int status, struct MHD_Response *resp);
int http_is_detached(req_ctx *c);

/* ---- http_volume.c ---- */
struct MHD_Response *http_volume_entry(http_server *s, const char *id, int held,
                                       unsigned int *status);
enum MHD_Result http_handle_volumes(req_ctx *c);
void http_acquire(req_ctx *c, const char *id);
enum MHD_Result http_handle_load(req_ctx *c);
enum MHD_Result http_handle_histogram(req_ctx *c);
enum MHD_Result http_handle_evict(req_ctx *c);

/* Starts the asynchronous side of a route that needs c->id's volume loaded (kind A_LOAD, A_HIST,
 * A_SLICE): 404 for an id too long for the catalog. */
enum MHD_Result http_with_volume_async(req_ctx *c, async_kind kind);

/* ---- http_slice.c ---- */
enum MHD_Result http_handle_slice(req_ctx *c);
/* Answers the slice c asked for from v, which c holds; releases v. Any thread. */
void http_slice_finish(req_ctx *c, const vol *v);

/* ---- http_render.c ---- */
void http_render_start(req_ctx *c);
enum MHD_Result http_handle_render(req_ctx *c);

/* ---- http_status.c ---- */
enum MHD_Result http_handle_health(req_ctx *c);
enum MHD_Result http_handle_stats(req_ctx *c);
enum MHD_Result http_handle_metrics(req_ctx *c);
enum MHD_Result http_handle_presets(req_ctx *c);

/* ---- http_static.c ---- */
enum MHD_Result http_handle_static(req_ctx *c);

/* ---- http_guard.c ---- */
/* The request's checks before its route runs: control bytes in the path or query, the Host,
 * and for state-changing routes the origin, the admin token or loopback. Returns CR_OK, or a
 * code with msg and field (the answer). */
cr_code http_guard(req_ctx *c, char msg[256], char field[64]);
/* 1 when the route changes server state (load, evict). */
int http_route_mutates(route r, int method);
/* libmicrohttpd's unescape callback: %XX decoded, %00 kept visible (as byte 0x01) so that
 * http_guard can refuse it instead of the string ending there. */
size_t http_unescape(void *cls, struct MHD_Connection *conn, char *s);
/* Fills s's Host rules from the options. Returns 0, or -1 (out of memory). */
int http_guard_init(http_server *s, const http_options *o);

/* ---- http_conn.c ---- */
void http_conn_notify(void *cls, struct MHD_Connection *conn, void **socket_context,
                      enum MHD_ConnectionNotificationCode toe);
/* The connection's phase changes (HTTP thread). ct may be NULL. */
void http_conn_phase(conn_track *ct, conn_phase p);
int http_watch_start(http_server *s, char err[256]);
void http_watch_stop(http_server *s);

/* ---- http_route.c ---- */
/* The query parameters of c's request, in order (pointers into libmicrohttpd's copy, valid for
 * the request). */
typedef struct http_query {
    const char *keys[MAX_QUERY_ARGS];
    const char *values[MAX_QUERY_ARGS];
    int n;
} http_query;
/* Fills q. Returns 0, or -1 when there are more than MAX_QUERY_ARGS. */
int http_query_collect(req_ctx *c, http_query *q);
enum MHD_Result http_on_request(void *cls, struct MHD_Connection *conn, const char *url,
                                const char *method, const char *version, const char *upload_data,
                                size_t *upload_data_size, void **con_cls);
void http_on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
                       enum MHD_RequestTerminationCode toe);

#endif
