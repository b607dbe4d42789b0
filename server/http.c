/* http.c - cohray-server's HTTP front on libmicrohttpd (see http.h; the API is README.md
 * "HTTP API"; the files of the module are listed in http_internal.h): the daemon's life -
 * start, quiesce, stop, free - and the listening socket.
 *
 * The daemon runs one internal polling thread with epoll and suspend/resume (the mode
 * docs/DEPENDENCIES.md "libmicrohttpd" describes; thread-per-connection with suspend hangs).
 * Everything slow happens elsewhere:
 *
 *   access handler, first call   route and method; a Content-Length over the cap is answered
 *                                413 at once; the per-request context is made (http_route.c).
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
 * reference-counted under the server mutex (http_ctx.c). */
#include "http_internal.h"

#include <errno.h>
#include <netdb.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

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

/* x when given (> 0), else the default. */
static double or_default(double x, double d) {
    return x > 0 ? x : d;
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
    s->max_render_s = or_default(o->max_render_s, 60);
    s->request_timeout_s = or_default(o->request_timeout_s, 30);
    s->send_timeout_s = or_default(o->send_timeout_s, 60);
    s->t_start = clk_now();
    s->listen_fd = -1;
    atomic_init(&s->active, 0);
    atomic_init(&s->hard_stop, 0);
    atomic_init(&s->quiesced, 0);
    atomic_init(&s->watch_stop, 0);
    int rc = pthread_mutex_init(&s->mu, NULL);
    if (rc == 0 && (rc = pthread_mutex_init(&s->conn_mu, NULL)) != 0) pthread_mutex_destroy(&s->mu);
    if (rc) {
        snprintf(err, 256, "http: mutex init: %s", strerror(rc));
        free(s);
        return NULL;
    }
    s->sync_ok = 1;
    if ((rc = budget_init(&s->frames, o->frame_budget)) != 0) {
        snprintf(err, 256, "http: mutex init: %s", strerror(rc));
        http_free(s);
        return NULL;
    }
    s->frames_ok = 1;
    if (o->web_dir && o->web_dir[0]) s->web_real = realpath(o->web_dir, NULL);
    if ((o->presets_json && !(s->presets = strdup(o->presets_json))) || http_guard_init(s, o)) {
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
    if (http_watch_start(s, err)) {
        http_free(s);
        return NULL;
    }
    unsigned int flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL |
                         MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG;
    if (family == AF_INET6) flags |= MHD_USE_IPv6;
    unsigned int conns = o->max_connections > 0 ? (unsigned)o->max_connections : 1000;
    unsigned int per_ip = o->max_connections_per_ip > 0 ? (unsigned)o->max_connections_per_ip : 64;
    s->d = MHD_start_daemon(flags, (uint16_t)s->port, NULL, NULL, http_on_request, s,
                            MHD_OPTION_EXTERNAL_LOGGER, mhd_log, NULL, /* first, or ignored */
                            MHD_OPTION_LISTEN_SOCKET, s->listen_fd, MHD_OPTION_NOTIFY_COMPLETED,
                            http_on_completed, s, MHD_OPTION_NOTIFY_CONNECTION, http_conn_notify, s,
                            MHD_OPTION_UNESCAPE_CALLBACK, http_unescape, s,
                            MHD_OPTION_CONNECTION_LIMIT, conns, MHD_OPTION_PER_IP_CONNECTION_LIMIT,
                            per_ip, MHD_OPTION_CONNECTION_TIMEOUT,
                            (unsigned int)(s->request_timeout_s + 0.999), MHD_OPTION_END);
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
    http_watch_stop(s);
    /* Whatever still waits gets a 503 now (suspended connections must all be resumed before
     * the daemon stops), and renders still on the pool stop at their next ray. */
    atomic_store(&s->hard_stop, 1);
    pthread_mutex_lock(&s->mu);
    s->stopping = 1;
    for (req_ctx *c = s->pending; c; c = c->next) {
        int none = CR_OK;
        atomic_compare_exchange_strong(&c->why, &none, CR_ESHUTDOWN);
        atomic_store(&c->cancel, 1);
        if (c->detached || c->cs != C_SUSPENDED) continue;
        c->detached = 1;
        c->resp = http_busy_response("server is shutting down");
        c->status = MHD_HTTP_SERVICE_UNAVAILABLE;
        c->cs = C_RESUMED;
        metrics_request(s->metrics, MHD_HTTP_SERVICE_UNAVAILABLE, (clk_now() - c->t_accept) * 1e3);
        MHD_resume_connection(c->conn);
    }
    pthread_mutex_unlock(&s->mu);
    /* Let libmicrohttpd take them back and send those answers. */
    double end = clk_now() + STOP_FLUSH_S;
    for (;;) {
        pthread_mutex_lock(&s->mu);
        int parked = s->parked;
        pthread_mutex_unlock(&s->mu);
        if (parked == 0 || clk_now() > end) break;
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
    http_watch_stop(s);
    if (s->listen_fd >= 0) close(s->listen_fd);
    /* Contexts still pending here belong to an asynchronous side that never answered (the pool
     * and the cache are gone, so it never will): free them. */
    req_ctx *c = s->pending;
    while (c) {
        req_ctx *n = c->next;
        if (c->job_live) job_destroy(&c->job);
        c->job_live = 0;
        c->refs = 0;
        http_ctx_free(c);
        c = n;
    }
    if (s->frames_ok) budget_destroy(&s->frames);
    if (s->sync_ok) {
        pthread_mutex_destroy(&s->mu);
        pthread_mutex_destroy(&s->conn_mu);
    }
    free(s->hosts);
    free(s->web_real);
    free(s->presets);
    free(s);
}
