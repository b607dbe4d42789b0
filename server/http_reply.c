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
    MHD_add_response_header(r, "Access-Control-Expose-Headers", "X-Cohray-Stats");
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

/* 503 for a full queue: the client may simply try again. */
struct MHD_Response *http_busy_response(const char *msg) {
    struct MHD_Response *r = http_error_response(msg, "");
    if (r) MHD_add_response_header(r, MHD_HTTP_HEADER_RETRY_AFTER, "1");
    return r;
}

void http_record(req_ctx *c, unsigned int status) {
    metrics_request(c->s->metrics, (int)status, (job_now() - c->t_accept) * 1e3);
}

/* Queues an answer on the HTTP thread (resp not NULL) and lets go of it. */
enum MHD_Result http_queue(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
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
