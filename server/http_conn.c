/* http_conn.c - connections and deadlines: every limit that needs a clock (README "Limits").
 *
 * libmicrohttpd closes idle connections by itself, but not one that sends a byte now and then,
 * nor a reader that takes one now and then, and it does not poll suspended connections at all.
 * So each connection is tracked from libmicrohttpd's "started" notice to its "closed" one (its
 * socket context, with our own duplicate of the socket), in one of three phases (http_internal.h)
 * that the HTTP thread moves it through; and one watch thread, every WATCH_PERIOD_S:
 *
 *   - renders in flight: past its deadline, a render's cancel flag is raised with CR_ETIMEDOUT
 *     (its tiles stop at their next ray; render_done answers 504 with the stats so far); one
 *     still waiting for its volume is answered 504 at once. Its client gone, the flag is raised
 *     with CR_ECANCELED. "Gone" is read from the suspended socket with poll(): an error or hang-up
 *     is gone; an end of stream (the client shut its sending side) may be a client that
 *     half-closed after its request and still reads, so an HTTP/1.1 client is sent an interim
 *     "100 Continue" once, which a client that still reads skips (RFC 9110 15.2) and a closed
 *     socket answers with a reset, seen on the next look. An HTTP/1.0 client cannot be sent one:
 *     its end of stream is taken as gone.
 *   - every 100 ms, connections: one whose request (header and body) has not all arrived within
 *     request_timeout_s of the phase's start (the connection, or the previous answer), or whose
 *     answer the client has not taken within send_timeout_s, is shut down (shutdown(2) on our
 *     duplicate: libmicrohttpd then sees the socket end and closes it on its own thread).
 *
 * Lock order: the watch thread takes s->mu or s->conn_mu, never both, and calls nothing that
 * takes another lock while holding one (answers are made and given after unlocking). */
#include "http_internal.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#define CONN_PERIOD_S 0.1
#define EARLY_BATCH   64

void http_conn_notify(void *cls, struct MHD_Connection *conn, void **socket_context,
                      enum MHD_ConnectionNotificationCode toe) {
    http_server *s = cls;
    if (toe == MHD_CONNECTION_NOTIFY_STARTED) {
        conn_track *t = calloc(1, sizeof *t);
        if (!t) return; /* untracked: only libmicrohttpd's idle timeout applies to it */
        const union MHD_ConnectionInfo *ci =
            MHD_get_connection_info(conn, MHD_CONNECTION_INFO_CONNECTION_FD);
        t->fd = ci ? fcntl(ci->connect_fd, F_DUPFD_CLOEXEC, 0) : -1;
        atomic_init(&t->phase, P_READ);
        atomic_init(&t->since_ns, clk_now_ns());
        pthread_mutex_lock(&s->conn_mu);
        t->next = s->conns;
        if (s->conns) s->conns->prev = t;
        s->conns = t;
        s->nconns++;
        pthread_mutex_unlock(&s->conn_mu);
        *socket_context = t;
    } else if (toe == MHD_CONNECTION_NOTIFY_CLOSED) {
        conn_track *t = *socket_context;
        if (!t) return;
        pthread_mutex_lock(&s->conn_mu);
        if (t->prev)
            t->prev->next = t->next;
        else
            s->conns = t->next;
        if (t->next) t->next->prev = t->prev;
        s->nconns--;
        pthread_mutex_unlock(&s->conn_mu);
        if (t->fd >= 0) close(t->fd);
        free(t);
        *socket_context = NULL;
    }
}

void http_conn_phase(conn_track *ct, conn_phase p) {
    if (!ct) return;
    atomic_store(&ct->since_ns, clk_now_ns());
    atomic_store(&ct->phase, (int)p);
}

/* With s->mu held, c suspended and not detached (libmicrohttpd keeps its socket open): has the
 * client gone away? */
static int client_gone(req_ctx *c) {
    if (c->fd < 0) return 0;
    struct pollfd p = {c->fd, POLLIN | POLLRDHUP, 0};
    if (poll(&p, 1, 0) <= 0) return 0;
    if (p.revents & (POLLERR | POLLHUP | POLLNVAL)) return 1;
    if (!(p.revents & POLLRDHUP)) return 0; /* data (a pipelined request): still there */
    if (c->http10) return 1;
    if (!c->probed) {
        static const char probe[] = "HTTP/1.1 100 Continue\r\n\r\n";
        c->probed = 1;
        ssize_t w = send(c->fd, probe, sizeof probe - 1, MSG_NOSIGNAL | MSG_DONTWAIT);
        if (w < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) return 1;
    }
    return 0;
}

typedef struct early {
    req_ctx *c;
    cr_code why;
} early;

/* One look at the renders in flight. */
static void watch_renders(http_server *s, double now) {
    early list[EARLY_BATCH];
    int n = 0;
    int hard = atomic_load(&s->hard_stop);
    pthread_mutex_lock(&s->mu);
    for (req_ctx *c = s->pending; c; c = c->next) {
        if (c->kind != A_RENDER || c->detached || atomic_load(&c->why)) continue;
        cr_code why = CR_OK;
        if (hard)
            why = CR_ESHUTDOWN;
        else if (now >= c->deadline)
            why = CR_ETIMEDOUT;
        else if (c->cs == C_SUSPENDED && client_gone(c))
            why = CR_ECANCELED;
        if (why == CR_OK) continue;
        atomic_store(&c->why, (int)why);
        atomic_store(&c->cancel, 1);
        /* Still waiting for its volume: nothing will look at the flag soon, answer now. */
        if (c->acquiring && why != CR_ESHUTDOWN && n < EARLY_BATCH) {
            c->refs++;
            list[n++] = (early){c, why};
        }
    }
    pthread_mutex_unlock(&s->mu);
    for (int i = 0; i < n; i++) {
        req_ctx *c = list[i].c;
        unsigned int st = 0;
        struct MHD_Response *r = NULL;
        if (list[i].why == CR_ETIMEDOUT) {
            char msg[256];
            snprintf(msg, sizeof msg, "deadline of %.0f ms passed while the volume was loading",
                     (c->deadline - c->t_accept) * 1e3);
            r = http_code_response(CR_ETIMEDOUT, msg, c->req.timeout_ms ? "timeout_ms" : "", NULL,
                                   &st);
        } else {
            /* Its client left before it began: a cancelled render all the same. */
            rc_stats none;
            memset(&none, 0, sizeof none);
            metrics_render(s->metrics, &none, 0, 0, 0, 1);
        }
        http_answer_early(c, st, r);
        http_ctx_unref(c);
    }
}

/* One look at the connections' phases. */
static void watch_conns(http_server *s, double now) {
    long long now_ns = (long long)(now * 1e9);
    int cut_read = 0, cut_send = 0;
    pthread_mutex_lock(&s->conn_mu);
    for (conn_track *t = s->conns; t; t = t->next) {
        if (t->cut || t->fd < 0) continue;
        double age = (double)(now_ns - atomic_load(&t->since_ns)) * 1e-9;
        int ph = atomic_load(&t->phase);
        if (ph == P_READ && age > s->request_timeout_s)
            cut_read++;
        else if (ph == P_SEND && age > s->send_timeout_s)
            cut_send++;
        else
            continue;
        shutdown(t->fd, SHUT_RDWR);
        t->cut = 1;
    }
    pthread_mutex_unlock(&s->conn_mu);
    if (cut_read)
        fprintf(stderr,
                "cohray-server: closed %d connection%s whose request did not arrive within "
                "%g s\n",
                cut_read, cut_read == 1 ? "" : "s", s->request_timeout_s);
    if (cut_send)
        fprintf(stderr,
                "cohray-server: closed %d connection%s whose answer was not taken within %g s\n",
                cut_send, cut_send == 1 ? "" : "s", s->send_timeout_s);
}

static void *watch_main(void *arg) {
    http_server *s = arg;
    double next_conn = 0;
    while (!atomic_load(&s->watch_stop)) {
        double now = clk_now();
        watch_renders(s, now);
        if (now >= next_conn) {
            watch_conns(s, now);
            next_conn = now + CONN_PERIOD_S;
        }
        struct timespec ts = {0, (long)(WATCH_PERIOD_S * 1e9)};
        nanosleep(&ts, NULL);
    }
    return NULL;
}

int http_watch_start(http_server *s, char err[256]) {
    atomic_store(&s->watch_stop, 0);
    int rc = pthread_create(&s->watch, NULL, watch_main, s);
    if (rc) {
        snprintf(err, 256, "http: cannot start the watch thread: %s", strerror(rc));
        return -1;
    }
    s->watch_started = 1;
    return 0;
}

void http_watch_stop(http_server *s) {
    if (!s->watch_started) return;
    atomic_store(&s->watch_stop, 1);
    pthread_join(s->watch, NULL);
    s->watch_started = 0;
}
