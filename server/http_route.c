/* http_route.c - the access handler libmicrohttpd calls: route and method, the request body
 * (bounded), dispatch to the route's handler, and the completion callback. */
#include "http_internal.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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
        } else if (n >= 7 && !strcmp(id + n - 7, "/render")) {
            n -= 7;
            r = R_VOLUME_RENDER;
        } else if (n >= 6 && !strcmp(id + n - 6, "/slice")) {
            n -= 6;
            r = R_VOLUME_SLICE;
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
    case R_VOLUME_RENDER:
        *allow = "POST, OPTIONS";
        return M_POST;
    default:
        *allow = "GET, HEAD, OPTIONS";
        return M_GET | M_HEAD;
    }
}

static enum MHD_Result dispatch(req_ctx *c, const char *url) {
    http_conn_phase(c->ct, P_HANDLE); /* the request is in */
    if (c->too_large) {
        char msg[256];
        snprintf(msg, sizeof msg, "request body larger than %zu bytes", c->s->max_body);
        return http_reply_error(c, MHD_HTTP_CONTENT_TOO_LARGE, msg, "");
    }
    char msg[256], field[64];
    cr_code g = http_guard(c, msg, field);
    if (g != CR_OK) return http_reply_code(c, g, msg, field);
    if (c->method == M_OPTIONS) {
        /* The CORS preflight, on any path. Routes that change server state allow no other
         * origin: their preflight names only the reading methods, so a browser refuses. */
        struct MHD_Response *r =
            MHD_create_response_from_buffer(0, (void *)"", MHD_RESPMEM_PERSISTENT);
        if (!r) return MHD_NO;
        http_add_common(r);
        int mutating = c->rt == R_VOLUME || c->rt == R_VOLUME_LOAD;
        MHD_add_response_header(r, "Access-Control-Allow-Methods",
                                mutating ? "GET, HEAD, OPTIONS" : "GET, HEAD, POST, OPTIONS");
        MHD_add_response_header(r, "Access-Control-Allow-Headers", "Content-Type");
        MHD_add_response_header(r, "Access-Control-Max-Age", "86400");
        return http_reply(c, MHD_HTTP_NO_CONTENT, r);
    }
    if (c->rt == R_NOT_FOUND) return http_not_found(c, url);
    if (c->rt == R_STATIC) return http_handle_static(c);
    const char *allow;
    if (!(route_methods(c->rt, &allow) & c->method)) return http_method_not_allowed(c, allow);
    switch (c->rt) {
    case R_RENDER:
    case R_VOLUME_RENDER:
        return http_handle_render(c);
    case R_VOLUMES:
        return http_handle_volumes(c);
    case R_VOLUME:
        if (c->method == M_DELETE) return http_handle_evict(c);
        {
            unsigned int st;
            struct MHD_Response *r = http_volume_entry(c->s, c->id, 0, &st);
            return http_reply(c, st, r);
        }
    case R_VOLUME_LOAD:
        return http_handle_load(c);
    case R_VOLUME_HIST:
        return http_handle_histogram(c);
    case R_VOLUME_SLICE:
        return http_handle_slice(c);
    case R_PRESETS:
        return http_handle_presets(c);
    case R_HEALTH:
        return http_handle_health(c);
    case R_STATS:
        return http_handle_stats(c);
    case R_METRICS:
        return http_handle_metrics(c);
    default:
        return http_not_found(c, url);
    }
}

typedef struct query_fill {
    http_query *q;
    int overflow;
} query_fill;

static enum MHD_Result collect_arg(void *cls, enum MHD_ValueKind kind, const char *key,
                                   const char *value) {
    (void)kind;
    query_fill *f = cls;
    if (f->q->n == MAX_QUERY_ARGS) {
        f->overflow = 1;
        return MHD_NO;
    }
    f->q->keys[f->q->n] = key;
    f->q->values[f->q->n] = value ? value : ""; /* "?reuse" without "=": an empty value */
    f->q->n++;
    return MHD_YES;
}

int http_query_collect(req_ctx *c, http_query *q) {
    query_fill f = {q, 0};
    q->n = 0;
    MHD_get_connection_values(c->conn, MHD_GET_ARGUMENT_KIND, collect_arg, &f);
    return f.overflow ? -1 : 0;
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

enum MHD_Result http_on_request(void *cls, struct MHD_Connection *conn, const char *url,
                                const char *method, const char *version, const char *upload_data,
                                size_t *upload_data_size, void **con_cls) {
    http_server *s = cls;
    req_ctx *c = *con_cls;
    if (!c) {
        /* First call: the headers are in. */
        c = calloc(1, sizeof *c);
        if (!c) return MHD_NO;
        c->s = s;
        c->conn = conn;
        c->t_accept = clk_now();
        c->refs = 1; /* libmicrohttpd's, dropped in on_completed */
        c->fd = -1;
        c->method = method_bit(method);
        c->http10 = version && !strcmp(version, MHD_HTTP_VERSION_1_0);
        c->rt = route_of(c, url);
        if (!(c->url = strdup(url))) {
            free(c);
            return MHD_NO;
        }
        const union MHD_ConnectionInfo *ci =
            MHD_get_connection_info(conn, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
        c->ct = ci ? ci->socket_context : NULL;
        atomic_init(&c->cancel, 0);
        atomic_init(&c->why, CR_OK);
        c->keep_body = (c->rt == R_RENDER || c->rt == R_VOLUME_RENDER) && c->method == M_POST;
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
        return http_queue(c, status, resp);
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

void http_on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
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
    http_conn_phase(c->ct, P_READ); /* a keep-alive connection waits for its next request */
    c->ct = NULL;                   /* the connection's, gone with it */
    struct MHD_Response *resp = c->resp;
    c->resp = NULL;
    /* Nobody to answer: a render still running stops. (Before our reference goes: once it is
     * gone the asynchronous side may free c.) */
    int none = CR_OK;
    atomic_compare_exchange_strong(&c->why, &none, CR_ECANCELED);
    atomic_store(&c->cancel, 1);
    int left = --c->refs;
    pthread_mutex_unlock(&s->mu);
    if (resp) MHD_destroy_response(resp);
    atomic_fetch_sub(&s->active, 1);
    if (left == 0) http_ctx_free(c);
}
