/* http_ctx.c - request contexts: their references, the suspend/resume handshake between the
 * HTTP thread and the asynchronous side (loads, renders), and the server's list of contexts
 * whose asynchronous side is still running.
 *
 * Request contexts are shared between the HTTP thread and the workers, so they are
 * reference-counted under the server mutex: one reference for libmicrohttpd (dropped in the
 * completion callback), one for the asynchronous side while a load or a render is pending
 * (dropped when it hands over its answer). Whoever drops the last one frees it. The mutex also
 * guards every suspend/resume decision, which is what makes a shutdown that answers the
 * still-waiting requests safe: a connection is resumed exactly once, and never after the daemon
 * has stopped (the completion callback and http_stop mark a context "detached" and the
 * asynchronous side then only cleans up). */
#include "http_internal.h"

#include <assert.h>
#include <stdlib.h>

void http_ctx_free(req_ctx *c) {
    assert(c->refs == 0 && !c->job_live);
    if (c->resp) MHD_destroy_response(c->resp);
    if (c->reserved) budget_give(&c->s->frames, c->reserved);
    free(c->body);
    free(c->url);
    free(c);
}

void http_ctx_unref(req_ctx *c) {
    pthread_mutex_lock(&c->s->mu);
    assert(c->refs > 0);
    int left = --c->refs;
    pthread_mutex_unlock(&c->s->mu);
    if (left == 0) http_ctx_free(c);
}

int http_answer_early(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
    http_server *s = c->s;
    int taken = 0;
    pthread_mutex_lock(&s->mu);
    if (!c->detached && c->cs == C_SUSPENDED && !s->stopping) {
        assert(c->refs >= 2); /* libmicrohttpd's and the asynchronous side's */
        c->detached = 1;
        if (resp) http_record(c, status);
        c->resp = resp;
        c->status = status;
        c->cs = C_RESUMED;
        resp = NULL;
        taken = 1;
        MHD_resume_connection(c->conn);
    }
    pthread_mutex_unlock(&s->mu);
    if (resp) MHD_destroy_response(resp);
    return taken;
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
int http_go_async(req_ctx *c, async_kind kind) {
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
    assert(c->cs == C_ACTIVE && c->refs == 1);
    c->refs++;
    c->cs = C_SUSPENDED;
    c->acquiring = kind == A_RENDER;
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
void http_async_finish(req_ctx *c, unsigned int status, struct MHD_Response *resp) {
    http_server *s = c->s;
    pthread_mutex_lock(&s->mu);
    assert(c->refs >= 1);
    pending_unlink(s, c);
    if (!c->detached && c->cs == C_SUSPENDED) {
        /* Recorded before the resume, so a client that reads /api/stats right after its
         * answer sees it counted. */
        if (resp) http_record(c, status);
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
    if (left == 0) http_ctx_free(c);
}

int http_is_detached(req_ctx *c) {
    pthread_mutex_lock(&c->s->mu);
    int d = c->detached;
    pthread_mutex_unlock(&c->s->mu);
    return d;
}
