/* http.h - cohray-server's HTTP front: the routes of README.md "HTTP API" on libmicrohttpd.
 *
 * server/http*.c are the only files that include libmicrohttpd (http_internal.h lists them). The
 * front owns the daemon (one internal polling thread, epoll, suspend/resume) and a watch thread
 * (deadlines), and glues the other modules together per docs/DESIGN.md "One request, end to
 * end": the access handler reads a bounded body, proto parses and validates it,
 * the cache provides the volume (a load runs on the pool while the connection is suspended), the
 * job renders the tiles on the pool, and the worker that finishes the last tile encodes the
 * image, builds the response and resumes the connection. Nothing heavy runs on the HTTP thread.
 *
 * The server borrows the pool, the cache and the metrics: they must outlive it. Shutdown is in
 * steps so the caller (main) can wait in between and react to a second signal:
 *   http_quiesce()   stop accepting connections (those open are served to the end);
 *   http_active()    poll until 0 (or a deadline): requests being handled, renders included;
 *   http_stop()      answer whatever is still waiting with 503, stop the daemon, close the
 *                    listening socket. Renders still on the pool are told to stop;
 *   pool_free(), cache_free()  their remaining callbacks into this module are harmless now;
 *   http_free()      last, once no pool task or cache callback can refer to the server. */
#ifndef COHRAY_HTTP_H
#define COHRAY_HTTP_H

#include <stddef.h>

#include "cache.h"
#include "metrics.h"
#include "pool.h"

typedef struct http_options {
    const char *host;         /* numeric address or name to listen on ("127.0.0.1", "::1", ...) */
    int port;                 /* 0: any free port (see http_port) */
    const char *web_dir;      /* static files for GET /; NULL or missing: those answer 404 */
    int tile_rows;            /* scanlines per tile when a request gives none */
    size_t max_body;          /* request bodies larger than this answer 413 */
    int max_queue;            /* the pool's job limit (0 = none), to tell "busy" from "broken" */
    const char *presets_json; /* the body of GET /api/presets (copied; NULL: an empty list) */
    /* Limits (README "Limits"; 0 = the default in brackets): */
    double max_render_s;        /* a render's deadline from its arrival [60] */
    double request_timeout_s;   /* for a request's header and body, and idle waits [30] */
    double send_timeout_s;      /* for the client to take its answer [60] */
    size_t frame_budget;        /* bytes for frames in flight [a quarter of the RAM] */
    int max_connections;        /* [1000] */
    int max_connections_per_ip; /* [64] */
    /* Who may do what (README "Who may do what"): */
    const char *admin_token;  /* NULL or "": state-changing routes from loopback only (copied) */
    const char (*hosts)[256]; /* nhosts extra names for the Host check, "*" = any (copied) */
    int nhosts;
} http_options;

typedef struct http_server http_server;

/* Starts serving. Returns NULL with err (bad address, port in use, ...). */
http_server *http_start(const http_options *o, pool *p, cache *c, metrics *m, char err[256]);

/* The port actually bound (the one asked for, or the one the kernel chose for 0). */
int http_port(const http_server *s);

void http_quiesce(http_server *s);
/* Requests between their first byte and their completion, suspended ones included (idle
 * keep-alive connections are not counted). */
int http_active(http_server *s);
void http_stop(http_server *s);
void http_free(http_server *s); /* NULL safe */

#endif
