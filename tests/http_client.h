/* http_client.h - the HTTP client and the server start and stop that tests/test_server.c and
 * bench/latency.c share: a small HTTP/1.1 client over plain POSIX sockets (one exchange per
 * connection; Content-Length, chunked or to the end of stream; interim 1xx answers skipped) and
 * cohray-server started as a child process on port 0, its port read from its first stdout line.
 * Self-contained on purpose, so the server is judged by the bytes on the wire with no code shared
 * with it. Header-only (static functions); every wait is bounded by a deadline.
 *
 * Memory: an hc_resp owns its head and body (hc_resp_free). Thread-safe: the functions touch
 * only their arguments (hc_server_* the struct given). */
#ifndef COHRAY_HTTP_CLIENT_H
#define COHRAY_HTTP_CLIENT_H

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* ---- clock and buffers ---- */

static double hc_now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec / 1e6;
}

static void hc_sleep_ms(double ms) {
    struct timespec t = {(time_t)(ms / 1000), (long)(fmod(ms, 1000) * 1e6)};
    while (nanosleep(&t, &t) != 0 && errno == EINTR) {
    }
}

typedef struct hc_buf {
    char *p;
    size_t n, cap;
} hc_buf;

/* Keeps a NUL after the data so text bodies can be searched as strings. */
static int hc_buf_add(hc_buf *b, const void *d, size_t n) {
    if (b->n + n + 1 > b->cap) {
        size_t c = b->cap ? b->cap : 4096;
        while (c < b->n + n + 1) c *= 2;
        char *q = realloc(b->p, c);
        if (!q) return -1;
        b->p = q;
        b->cap = c;
    }
    if (n) memcpy(b->p + b->n, d, n);
    b->n += n;
    b->p[b->n] = 0;
    return 0;
}

typedef struct hc_resp {
    int status; /* 0: no response (err says why) */
    char *head; /* status line and headers, NUL-terminated */
    char *body; /* NUL-terminated one past len */
    size_t len;
    double ms;   /* wall time of the exchange */
    int interim; /* 1xx responses skipped before it */
    char err[160];
} hc_resp;

static void hc_resp_free(hc_resp *r) {
    free(r->head);
    free(r->body);
    memset(r, 0, sizeof *r);
}

/* Value of header `name` (case-insensitive) into out; 1 if present. */
static int hc_header(const hc_resp *r, const char *name, char *out, size_t n) {
    if (!r->head) return 0;
    size_t nl = strlen(name);
    for (const char *l = strstr(r->head, "\r\n"); l; l = strstr(l, "\r\n")) {
        l += 2;
        if (!strncasecmp(l, name, nl) && l[nl] == ':') {
            const char *v = l + nl + 1;
            while (*v == ' ' || *v == '\t') v++;
            size_t vl = strcspn(v, "\r\n");
            while (vl && (v[vl - 1] == ' ' || v[vl - 1] == '\t')) vl--;
            if (out && n) {
                if (vl >= n) vl = n - 1;
                memcpy(out, v, vl);
                out[vl] = 0;
            }
            return 1;
        }
    }
    return 0;
}

/* ---- sockets and one exchange ---- */

static int hc_wait_fd(int fd, short ev, double deadline) {
    for (;;) {
        double left = deadline - hc_now_ms();
        if (left <= 0) return 0;
        struct pollfd p = {fd, ev, 0};
        int r = poll(&p, 1, (int)left + 1);
        if (r > 0) return 1;
        if (r < 0 && errno != EINTR) return -1;
    }
}

static int hc_tcp_connect(int port, double deadline, char *err, size_t errn) {
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd < 0) {
        snprintf(err, errn, "socket: %s", strerror(errno));
        return -1;
    }
    struct sockaddr_in a = {0};
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, (struct sockaddr *)&a, sizeof a) != 0) {
        if (errno != EINPROGRESS) {
            snprintf(err, errn, "connect: %s", strerror(errno));
            close(fd);
            return -1;
        }
        int e = 0;
        socklen_t el = sizeof e;
        if (hc_wait_fd(fd, POLLOUT, deadline) != 1 ||
            getsockopt(fd, SOL_SOCKET, SO_ERROR, &e, &el) != 0 || e) {
            snprintf(err, errn, "connect: %s", e ? strerror(e) : "timed out");
            close(fd);
            return -1;
        }
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    return fd;
}

static int hc_send_all(int fd, const void *d, size_t n, double deadline) {
    const char *p = d;
    while (n) {
        ssize_t w = send(fd, p, n, MSG_NOSIGNAL);
        if (w > 0) {
            p += w;
            n -= (size_t)w;
        } else if (w < 0 && (errno == EAGAIN || errno == EINTR)) {
            if (hc_wait_fd(fd, POLLOUT, deadline) != 1) return -1;
        } else {
            return -1;
        }
    }
    return 0;
}

/* Decodes a chunked body in place; 1 when complete, 0 when more bytes are needed, -1 bad. */
static int hc_dechunk(const char *src, size_t n, hc_buf *out) {
    size_t i = 0;
    out->n = 0;
    for (;;) {
        const char *crlf = memmem(src + i, n - i, "\r\n", 2);
        if (!crlf) return 0;
        char *e;
        unsigned long sz = strtoul(src + i, &e, 16);
        if (e == src + i) return -1;
        i = (size_t)(crlf - src) + 2;
        if (sz == 0) { /* trailers end with an empty line */
            return memmem(src + i - 2, n - i + 2, "\r\n\r\n", 4) ? 1 : 0;
        }
        if (n - i < sz + 2) return 0;
        hc_buf_add(out, src + i, sz);
        i += sz + 2;
    }
}

/* Reads one response (headers, then Content-Length bytes, a chunked body, or up to EOF). */
static void hc_read_resp(int fd, hc_resp *r, double deadline, int head_only) {
    hc_buf b = {0};
    size_t hend = 0, clen = 0;
    int have_clen = 0, chunked = 0, eof = 0;
    char tmp[65536];
    for (;;) {
        if (hend) {
            size_t got = b.n - hend;
            if (head_only || r->status == 204 || r->status == 304) break;
            if (have_clen && got >= clen) break;
            if (chunked) {
                hc_buf d = {0};
                int c = hc_dechunk(b.p + hend, got, &d);
                free(d.p);
                if (c != 0) break;
            }
        }
        if (eof) break;
        ssize_t k = recv(fd, tmp, sizeof tmp, 0);
        if (k > 0) {
            hc_buf_add(&b, tmp, (size_t)k);
        } else if (k == 0) {
            eof = 1;
        } else if (errno == EAGAIN || errno == EINTR) {
            int w = hc_wait_fd(fd, POLLIN, deadline);
            if (w != 1) {
                snprintf(r->err, sizeof r->err, "%s after %zu bytes",
                         w == 0 ? "timed out" : "poll failed", b.n);
                break;
            }
            continue;
        } else {
            if (!hend || !(have_clen || chunked))
                snprintf(r->err, sizeof r->err, "recv: %s after %zu bytes", strerror(errno), b.n);
            eof = 1;
        }
        if (!hend && b.p) {
            char *e = strstr(b.p, "\r\n\r\n");
            int st1 = 0;
            if (e && sscanf(b.p, "HTTP/1.%*d %d", &st1) == 1 && st1 >= 100 && st1 < 200) {
                /* An interim response (100 Continue): skip it, the real one follows. */
                size_t skip = (size_t)(e - b.p) + 4;
                memmove(b.p, b.p + skip, b.n - skip + 1);
                b.n -= skip;
                r->interim++;
                e = strstr(b.p, "\r\n\r\n");
            }
            if (e) {
                hend = (size_t)(e - b.p) + 4;
                r->head = strndup(b.p, hend - 2);
                int st = 0;
                if (sscanf(b.p, "HTTP/1.%*d %d", &st) == 1) r->status = st;
                char v[64];
                if (hc_header(r, "Content-Length", v, sizeof v)) {
                    have_clen = 1;
                    clen = strtoul(v, NULL, 10);
                }
                if (hc_header(r, "Transfer-Encoding", v, sizeof v) && strcasestr(v, "chunked"))
                    chunked = 1;
            }
        }
    }
    if (!hend) {
        if (!r->err[0]) snprintf(r->err, sizeof r->err, "no response headers (%zu bytes)", b.n);
        r->status = 0;
        free(b.p);
        return;
    }
    size_t got = b.n - hend;
    hc_buf body = {0};
    if (chunked) {
        if (hc_dechunk(b.p + hend, got, &body) != 1) {
            snprintf(r->err, sizeof r->err, "truncated chunked body");
            r->status = 0;
        }
    } else {
        if (have_clen && got < clen) {
            snprintf(r->err, sizeof r->err, "body %zu of %zu bytes", got, clen);
            r->status = 0;
        }
        hc_buf_add(&body, b.p + hend, have_clen && got > clen ? clen : got);
    }
    if (!body.p) hc_buf_add(&body, "", 0);
    r->body = body.p;
    r->len = body.n;
    free(b.p);
}

/* One exchange on its own connection (Connection: close). extra: more header lines
 * ("Name: v\r\n..."); with a Transfer-Encoding header among them the body is sent as given
 * (the caller framed it). Returns 0 when a response came (r->status), -1 otherwise (r->err). */
static int hc_exchange(int port, const char *method, const char *path, const char *extra,
                       const void *body, size_t blen, hc_resp *r, double timeout_ms) {
    memset(r, 0, sizeof *r);
    double t0 = hc_now_ms(), deadline = t0 + timeout_ms;
    int fd = hc_tcp_connect(port, deadline, r->err, sizeof r->err);
    if (fd < 0) return -1;
    char head[2048];
    int framed = extra && strcasestr(extra, "Transfer-Encoding");
    int hl = snprintf(head, sizeof head,
                      "%s %s HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nConnection: close\r\n%s", method,
                      path, port, extra ? extra : "");
    if (body && !framed)
        hl += snprintf(head + hl, sizeof head - (size_t)hl,
                       "Content-Type: application/json\r\nContent-Length: %zu\r\n", blen);
    hl += snprintf(head + hl, sizeof head - (size_t)hl, "\r\n");
    /* A send error is not final: a server refusing a body (413) may answer and close before
     * reading it all, and the answer is what we judge. */
    if (hc_send_all(fd, head, (size_t)hl, deadline) == 0 && body && blen)
        hc_send_all(fd, body, blen, deadline);
    hc_read_resp(fd, r, deadline, !strcmp(method, "HEAD"));
    close(fd);
    r->ms = hc_now_ms() - t0;
    return r->status ? 0 : -1;
}

/* ---- the server process ---- */

typedef struct hc_server {
    pid_t pid;
    int port;
    int out_fd;
    pthread_t drain;
    int draining;
    char log[320]; /* its stderr, and its stdout after the first line */
} hc_server;

/* Copies the server's stdout (after the first line) into its log, so a chatty server never
 * blocks on a full pipe. */
static void *hc_drain_main(void *arg) {
    hc_server *s = arg;
    int fd = open(s->log, O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
    char b[4096];
    for (;;) {
        ssize_t n = read(s->out_fd, b, sizeof b);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        if (fd >= 0) {
            ssize_t w = write(fd, b, (size_t)n);
            (void)w;
        }
    }
    if (fd >= 0) close(fd);
    return NULL;
}

/* Starts argv[0] (cohray-server, with "--listen 127.0.0.1:0" among argv) with its stderr, and
 * its stdout after the first line, in `log`, and waits up to timeout_ms for the first stdout
 * line, which must name the port. Returns 0 with s->port, or -1 with err. The child dies with
 * the caller (PR_SET_PDEATHSIG) and runs in its own process group. */
static int hc_server_start(hc_server *s, const char *const *argv, const char *log,
                           double timeout_ms, char err[256]) {
    memset(s, 0, sizeof *s);
    s->pid = -1;
    s->out_fd = -1;
    snprintf(s->log, sizeof s->log, "%s", log);
    const char *path = argv[0];
    int pfd[2];
    if (pipe2(pfd, O_CLOEXEC) != 0) {
        snprintf(err, 256, "pipe: %s", strerror(errno));
        return -1;
    }
    int lfd = open(s->log, O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
    pid_t pid = fork();
    if (pid == 0) {
        /* Only async-signal-safe calls here. The server must not outlive a crashed test, and
         * gets SIGPIPE's default back (we ignore it) so it is tested as a user starts it. */
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        setpgid(0, 0); /* its own group: a hung server is killed with whatever it started */
        struct sigaction sa;
        memset(&sa, 0, sizeof sa);
        sa.sa_handler = SIG_DFL;
        sigaction(SIGPIPE, &sa, NULL);
        dup2(pfd[1], 1);
        if (lfd >= 0) dup2(lfd, 2);
        execv(path, (char *const *)argv);
        _exit(127);
    }
    close(pfd[1]);
    if (lfd >= 0) close(lfd);
    if (pid < 0) {
        close(pfd[0]);
        snprintf(err, 256, "fork: %s", strerror(errno));
        return -1;
    }
    s->pid = pid;
    s->out_fd = pfd[0];

    /* The first stdout line names the port; a server that buffers it (stdout to a pipe is
     * fully buffered unless flushed) fails here. */
    char line[512];
    size_t n = 0;
    double deadline = hc_now_ms() + timeout_ms;
    int ok = 0;
    while (n < sizeof line - 1) {
        if (hc_wait_fd(s->out_fd, POLLIN, deadline) != 1) break;
        ssize_t k = read(s->out_fd, line + n, 1);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) break;
        if (line[n] == '\n') {
            ok = 1;
            break;
        }
        n++;
    }
    line[n] = 0;
    int port = 0;
    const char *pre = "cohray-server listening on http://127.0.0.1:";
    if (ok && !strncmp(line, pre, strlen(pre))) {
        char *e;
        port = (int)strtol(line + strlen(pre), &e, 10);
        if (strcmp(e, "/") != 0) port = 0;
    }
    if (!(port > 0 && port < 65536))
        snprintf(err, 256, "first stdout line \"%.160s\" (%s)", line,
                 ok ? "not the contract's form" : "none within the timeout");
    if (pthread_create(&s->drain, NULL, hc_drain_main, s) == 0) s->draining = 1;
    if (port <= 0) {
        /* Killing it closes the pipe, so the drain thread ends and can be joined before the
         * caller's struct goes away. */
        kill(-s->pid, SIGKILL);
        waitpid(s->pid, NULL, 0);
        s->pid = -1;
        if (s->draining) pthread_join(s->drain, NULL);
        s->draining = 0;
        close(s->out_fd);
        s->out_fd = -1;
        return -1;
    }
    s->port = port;
    return 0;
}

/* SIGTERM, then waits up to timeout_ms. Returns the exit status (128 + signal when killed by
 * one), or -1 when it hung (then SIGKILL). */
static int hc_server_stop(hc_server *s, double timeout_ms) {
    int rc = -2;
    if (s->pid > 0) {
        kill(s->pid, SIGTERM);
        double deadline = hc_now_ms() + timeout_ms;
        int st;
        for (;;) {
            pid_t w = waitpid(s->pid, &st, WNOHANG);
            if (w == s->pid) {
                rc = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
                break;
            }
            if (hc_now_ms() > deadline) {
                kill(-s->pid, SIGKILL);
                waitpid(s->pid, &st, 0);
                rc = -1;
                break;
            }
            hc_sleep_ms(20);
        }
        s->pid = -1;
    }
    if (s->draining) pthread_join(s->drain, NULL);
    s->draining = 0;
    if (s->out_fd > 0) close(s->out_fd);
    s->out_fd = -1;
    return rc;
}

#endif
