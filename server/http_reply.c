/* http_reply.c - responses: JSON bodies and errors, the CORS headers every response carries,
 * and queueing an answer on the HTTP thread (with the request counted in the metrics). */
#include "http_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../proto/reply.h"

static const char OOM_JSON[] = "{\"error\":\"out of memory\",\"field\":\"\"}";

/* Every response carries the CORS headers (README "HTTP API"). */
void http_add_common(struct MHD_Response *r) {
    MHD_add_response_header(r, "Access-Control-Allow-Origin", "*");
    MHD_add_response_header(r, "Access-Control-Expose-Headers", "X-Cohray-Stats, X-Cohray-Slice");
}

/* Takes a malloc'd body; NULL (out of memory upstream) gives a fixed error body instead. */
struct MHD_Response *http_body_response(char *body, const char *type) {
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
    http_add_common(r);
    return r;
}

struct MHD_Response *http_json_response(char *body) {
    return http_body_response(body, "application/json");
}

struct MHD_Response *http_error_response(const char *msg, const char *field) {
    return http_json_response(proto_error_json(msg, field));
}

/* The one table from error codes to HTTP statuses. */
unsigned int http_status_of(cr_code code) {
    static const unsigned int status[CR_CODE_COUNT] = {
        [CR_OK] = MHD_HTTP_OK,
        [CR_EINVAL] = MHD_HTTP_BAD_REQUEST,
        [CR_ENOENT] = MHD_HTTP_NOT_FOUND,
        [CR_ENOMEM] = MHD_HTTP_INTERNAL_SERVER_ERROR,
        [CR_EBUSY] = MHD_HTTP_SERVICE_UNAVAILABLE,
        [CR_ETIMEDOUT] = MHD_HTTP_GATEWAY_TIMEOUT,
        [CR_ETOOBIG] = MHD_HTTP_CONTENT_TOO_LARGE,
        [CR_EIO] = MHD_HTTP_INTERNAL_SERVER_ERROR,
        [CR_EINUSE] = MHD_HTTP_CONFLICT,
        [CR_EAUTH] = MHD_HTTP_UNAUTHORIZED,
        [CR_EFORBIDDEN] = MHD_HTTP_FORBIDDEN,
        [CR_ESHUTDOWN] = MHD_HTTP_SERVICE_UNAVAILABLE,
        [CR_ECANCELED] = MHD_HTTP_INTERNAL_SERVER_ERROR, /* never sent: nobody is there */
    };
    return (unsigned)code < CR_CODE_COUNT ? status[code] : MHD_HTTP_INTERNAL_SERVER_ERROR;
}

/* {"error": msg, "field": field, "stats": {...}}: proto's error object with the stats spliced in
 * before its closing brace. */
static char *error_with_stats(const char *msg, const char *field, const char *stats) {
    char *e = proto_error_json(msg, field);
    if (!e || !stats) return e;
    size_t el = strlen(e), sl = strlen(stats);
    char *out = el > 1 && e[el - 1] == '}' ? malloc(el + sl + 16) : NULL;
    if (!out) return e;
    memcpy(out, e, el - 1);
    size_t k = el - 1;
    memcpy(out + k, ",\"stats\":", 9);
    k += 9;
    memcpy(out + k, stats, sl);
    k += sl;
    out[k++] = '}';
    out[k] = '\0';
    free(e);
    return out;
}

struct MHD_Response *http_code_response(cr_code code, const char *msg, const char *field,
                                        const char *stats, unsigned int *status) {
    *status = http_status_of(code);
    struct MHD_Response *r = http_json_response(error_with_stats(msg, field ? field : "", stats));
    if (r && (code == CR_EBUSY || code == CR_ESHUTDOWN))
        MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "1");
    if (r && code == CR_EAUTH) MHD_add_response_header(r, "WWW-Authenticate", "Bearer");
    return r;
}

enum MHD_Result http_reply_code(req_ctx *c, cr_code code, const char *msg, const char *field) {
    unsigned int st;
    struct MHD_Response *r = http_code_response(code, msg, field, NULL, &st);
    return http_reply(c, st, r);
}

/* 503 for a full queue: the client may simply try again. */
struct MHD_Response *http_busy_response(const char *msg) {
    struct MHD_Response *r = http_error_response(msg, "");
    if (r) MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "1");
    return r;
}

void http_record(req_ctx *c, unsigned int status) {
    metrics_request(c->s->metrics, (int)status, (clk_now() - c->t_accept) * 1e3);
}

/* Queues an answer on the HTTP thread (resp not NULL) and lets go of it. */
enum MHD_Result http_queue(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
    http_conn_phase(c->ct, P_SEND); /* from here the send timeout runs */
    /* Stopping: keep-alive clients should move on rather than hold the shutdown up. */
    if (atomic_load(&c->s->quiesced))
        MHD_add_response_header(resp, MHD_HTTP_HEADER_CONNECTION, "close");
    enum MHD_Result ret = MHD_queue_response(c->conn, status, resp);
    MHD_destroy_response(resp);
    return ret;
}

/* Records and queues an answer on the HTTP thread. resp NULL (out of memory): close the
 * connection. */
enum MHD_Result http_reply(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
    if (!resp) return MHD_NO;
    http_record(c, status);
    return http_queue(c, status, resp);
}

enum MHD_Result http_reply_error(req_ctx *c, unsigned int status, const char *msg,
                                 const char *field) {
    return http_reply(c, status, http_error_response(msg, field));
}

/* 200 with a malloc'd body, or 500 when making it ran out of memory (body NULL). */
enum MHD_Result http_reply_ok(req_ctx *c, char *body, const char *type) {
    if (!body) return http_reply_error(c, MHD_HTTP_INTERNAL_SERVER_ERROR, "out of memory", "");
    return http_reply(c, MHD_HTTP_OK, http_body_response(body, type));
}

enum MHD_Result http_not_found(req_ctx *c, const char *what) {
    char msg[256];
    snprintf(msg, sizeof msg, "not found: %.200s", what);
    return http_reply_error(c, MHD_HTTP_NOT_FOUND, msg, "");
}

enum MHD_Result http_method_not_allowed(req_ctx *c, const char *allow) {
    char msg[256];
    snprintf(msg, sizeof msg, "method not allowed here (allowed: %s)", allow);
    struct MHD_Response *r = http_error_response(msg, "");
    if (r) MHD_add_response_header(r, MHD_HTTP_HEADER_ALLOW, allow);
    return http_reply(c, MHD_HTTP_METHOD_NOT_ALLOWED, r);
}
