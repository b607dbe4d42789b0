/* test_server.c - cohray-server end to end, over plain HTTP on 127.0.0.1, against the contract
 * in README "HTTP API": renders via POST and GET match cohray-render byte for byte, concurrent
 * requests match sequential ones, one load per volume however many ask at once, LRU eviction
 * that spares volumes in use, cancellation when the client leaves, 503 on a full queue, a
 * graceful SIGTERM, 4xx errors naming the field, and the volume / stats / metrics / CORS routes.
 *
 * The test starts the servers itself ($COHRAY_BIN/cohray-server, default bin/) on port 0 and
 * reads the port from the first stdout line; each server's stdout and stderr go to a log in
 * the test's temp dir, whose tail is printed when a check failed. Self-contained on purpose: a
 * small HTTP/1.1 client (Content-Length or chunked, Connection: close), a small JSON reader and
 * base64, so the test judges the server's bytes with no code shared with it. Every wait is
 * bounded; CHECK runs on the main thread only (check.h's counters are not atomic). */
#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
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
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "check.h"

/* ---- clock, buffers, files ------------------------------------------------------------- */

static double g_scale = 1.0; /* timeouts grow under sanitizers (COHRAY_SANITIZED) */
static const char *g_bin = "bin";
static char g_tmp[256];

static double now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec / 1e6;
}

static void sleep_ms(double ms) {
    struct timespec t = {(time_t)(ms / 1000), (long)(fmod(ms, 1000) * 1e6)};
    while (nanosleep(&t, &t) != 0 && errno == EINTR) {
    }
}

typedef struct buf {
    char *p;
    size_t n, cap;
} buf;

/* Keeps a NUL after the data so text bodies can be searched as strings. */
static int buf_add(buf *b, const void *d, size_t n) {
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

static int write_file(const char *path, const void *d, size_t n) {
    FILE *f = fopen(path, "wb");
    if (!f) return -1;
    size_t w = fwrite(d, 1, n, f);
    return (fclose(f) == 0 && w == n) ? 0 : -1;
}

static unsigned char *read_file(const char *path, size_t *n) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    buf b = {0};
    char tmp[65536];
    size_t r;
    while ((r = fread(tmp, 1, sizeof tmp, f)) > 0) buf_add(&b, tmp, r);
    fclose(f);
    if (!b.p) buf_add(&b, "", 0);
    *n = b.n;
    return (unsigned char *)b.p;
}

/* ---- a small JSON reader ------------------------------------------------------------------
 * Enough to validate a whole document and fetch one value by a path like "cache.loads" or
 * "volumes[2].dims[0]". Keys are compared as raw bytes (ours are plain ASCII). */

static const char *js_ws(const char *p) {
    while (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r') p++;
    return p;
}

static const char *js_str_end(const char *p) { /* p at '"'; returns past the closing quote */
    for (p++; *p != '"'; p++) {
        if (!*p || (unsigned char)*p < 0x20) return NULL;
        if (*p == '\\') {
            p++;
            if (*p == 'u') {
                for (int i = 1; i <= 4; i++)
                    if (!isxdigit((unsigned char)p[i])) return NULL;
                p += 4;
            } else if (!*p || !strchr("\"\\/bfnrt", *p)) {
                return NULL;
            }
        }
    }
    return p + 1;
}

static const char *js_num_end(const char *p) {
    if (*p == '-') p++;
    if (!isdigit((unsigned char)*p)) return NULL;
    while (isdigit((unsigned char)*p)) p++;
    if (*p == '.') {
        p++;
        if (!isdigit((unsigned char)*p)) return NULL;
        while (isdigit((unsigned char)*p)) p++;
    }
    if (*p == 'e' || *p == 'E') {
        p++;
        if (*p == '+' || *p == '-') p++;
        if (!isdigit((unsigned char)*p)) return NULL;
        while (isdigit((unsigned char)*p)) p++;
    }
    return p;
}

/* Returns the end of the value at p (after leading whitespace), or NULL if it is not JSON. */
static const char *js_skip(const char *p, int depth) {
    p = js_ws(p);
    if (depth > 64) return NULL;
    switch (*p) {
    case '"':
        return js_str_end(p);
    case 't':
        return strncmp(p, "true", 4) ? NULL : p + 4;
    case 'f':
        return strncmp(p, "false", 5) ? NULL : p + 5;
    case 'n':
        return strncmp(p, "null", 4) ? NULL : p + 4;
    case '{':
    case '[': {
        char close = *p == '{' ? '}' : ']';
        p = js_ws(p + 1);
        if (*p == close) return p + 1;
        for (;;) {
            if (close == '}') {
                if (*p != '"' || !(p = js_str_end(p))) return NULL;
                p = js_ws(p);
                if (*p++ != ':') return NULL;
            }
            if (!(p = js_skip(p, depth + 1))) return NULL;
            p = js_ws(p);
            if (*p == close) return p + 1;
            if (*p++ != ',') return NULL;
            p = js_ws(p);
        }
    }
    default:
        return js_num_end(p);
    }
}

static int js_valid(const char *s) {
    const char *e = s ? js_skip(s, 0) : NULL;
    return e && *js_ws(e) == 0;
}

/* The value at `path` in json, or NULL. */
static const char *js_get(const char *json, const char *path) {
    if (!json) return NULL;
    const char *p = js_ws(json);
    const char *s = path;
    while (*s) {
        if (*s == '.') s++;
        if (*s == '[') {
            char *e;
            long idx = strtol(s + 1, &e, 10);
            if (*e != ']') return NULL;
            s = e + 1;
            if (*p != '[') return NULL;
            p = js_ws(p + 1);
            if (*p == ']') return NULL;
            for (long i = 0; i < idx; i++) {
                if (!(p = js_skip(p, 0))) return NULL;
                p = js_ws(p);
                if (*p != ',') return NULL;
                p = js_ws(p + 1);
            }
            continue;
        }
        size_t kl = strcspn(s, ".[");
        if (*p != '{') return NULL;
        p = js_ws(p + 1);
        for (;;) {
            if (*p != '"') return NULL;
            const char *ke = js_str_end(p);
            if (!ke) return NULL;
            int match = (size_t)(ke - p - 2) == kl && memcmp(p + 1, s, kl) == 0;
            p = js_ws(ke);
            if (*p != ':') return NULL;
            p = js_ws(p + 1);
            if (match) break;
            if (!(p = js_skip(p, 0))) return NULL;
            p = js_ws(p);
            if (*p != ',') return NULL;
            p = js_ws(p + 1);
        }
        s += kl;
    }
    return p;
}

/* 'o' object, 'a' array, 's' string, 'n' number, 'b' bool, 'z' null, 0 missing. */
static char js_type(const char *json, const char *path) {
    const char *p = js_get(json, path);
    if (!p) return 0;
    switch (*p) {
    case '{':
        return 'o';
    case '[':
        return 'a';
    case '"':
        return 's';
    case 't':
    case 'f':
        return 'b';
    case 'n':
        return 'z';
    default:
        return (*p == '-' || isdigit((unsigned char)*p)) ? 'n' : 0;
    }
}

static int js_num(const char *json, const char *path, double *v) {
    if (js_type(json, path) != 'n') return 0;
    *v = strtod(js_get(json, path), NULL);
    return 1;
}

/* Number or -1e300 when missing: for messages and comparisons that fail loudly. */
static double js_numd(const char *json, const char *path) {
    double v;
    return js_num(json, path, &v) ? v : -1e300;
}

static int js_bool(const char *json, const char *path) { /* 1, 0, or -1 */
    const char *p = js_get(json, path);
    if (!p) return -1;
    if (!strncmp(p, "true", 4)) return 1;
    if (!strncmp(p, "false", 5)) return 0;
    return -1;
}

/* A malloc'd copy of the string at path, escapes decoded (\uXXXX beyond ASCII as '?'). */
static char *js_strdup(const char *json, const char *path) {
    const char *p = js_get(json, path);
    if (!p || *p != '"') return NULL;
    const char *e = js_str_end(p);
    if (!e) return NULL;
    char *out = malloc((size_t)(e - p)), *o = out;
    if (!out) return NULL;
    for (p++; p < e - 1; p++) {
        if (*p != '\\') {
            *o++ = *p;
            continue;
        }
        p++;
        switch (*p) {
        case 'n':
            *o++ = '\n';
            break;
        case 't':
            *o++ = '\t';
            break;
        case 'r':
            *o++ = '\r';
            break;
        case 'b':
            *o++ = '\b';
            break;
        case 'f':
            *o++ = '\f';
            break;
        case 'u': {
            unsigned cp = (unsigned)strtoul((char[5]){p[1], p[2], p[3], p[4], 0}, NULL, 16);
            *o++ = cp < 0x80 ? (char)cp : '?';
            p += 4;
            break;
        }
        default:
            *o++ = *p;
        }
    }
    *o = 0;
    return out;
}

/* 1 when the string at path equals want. */
static int js_str_is(const char *json, const char *path, const char *want) {
    char *s = js_strdup(json, path);
    int ok = s && strcmp(s, want) == 0;
    free(s);
    return ok;
}

/* The element of json's `arr` array whose "id" is id (a pointer into json), or NULL. */
static const char *js_find_id(const char *json, const char *arr, const char *id) {
    char path[128];
    for (int i = 0; i < 10000; i++) {
        snprintf(path, sizeof path, "%s[%d]", arr, i);
        const char *e = js_get(json, path);
        if (!e) return NULL;
        if (js_str_is(e, "id", id)) return e;
    }
    return NULL;
}

/* ---- base64 -------------------------------------------------------------------------- */

static int b64_val(int c) {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
}

/* Standard alphabet with padding; NULL on any other byte. */
static unsigned char *b64_decode(const char *s, size_t *out_n) {
    size_t n = strlen(s);
    if (n % 4) return NULL;
    unsigned char *out = malloc(n / 4 * 3 + 1);
    if (!out) return NULL;
    size_t o = 0;
    for (size_t i = 0; i < n; i += 4) {
        int v[4];
        for (int k = 0; k < 4; k++) {
            v[k] = s[i + k] == '=' && i + 4 == n && k >= 2 ? -2 : b64_val(s[i + k]);
            if (v[k] == -1 || (k == 2 && v[2] == -2 && s[i + 3] != '=')) {
                free(out);
                return NULL;
            }
        }
        out[o++] = (unsigned char)(v[0] << 2 | v[1] >> 4);
        if (v[2] >= 0) out[o++] = (unsigned char)((v[1] & 15) << 4 | v[2] >> 2);
        if (v[3] >= 0) out[o++] = (unsigned char)((v[2] & 3) << 6 | v[3]);
    }
    *out_n = o;
    return out;
}

/* ---- HTTP client --------------------------------------------------------------------- */

typedef struct resp {
    int status; /* 0: no response (err says why) */
    char *head; /* status line and headers, NUL-terminated */
    char *body; /* NUL-terminated one past len */
    size_t len;
    double ms; /* wall time of the exchange */
    char err[160];
} resp;

static void resp_free(resp *r) {
    free(r->head);
    free(r->body);
    memset(r, 0, sizeof *r);
}

/* Value of header `name` (case-insensitive) into out; 1 if present. */
static int hdr(const resp *r, const char *name, char *out, size_t n) {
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

/* Every response must carry Access-Control-Allow-Origin: * (README); counted from any thread,
 * checked once at the end on the main thread. */
static pthread_mutex_t g_cors_mu = PTHREAD_MUTEX_INITIALIZER;
static int g_cors_missing, g_responses;
static char g_cors_first[256];

static int wait_fd(int fd, short ev, double deadline) {
    for (;;) {
        double left = deadline - now_ms();
        if (left <= 0) return 0;
        struct pollfd p = {fd, ev, 0};
        int r = poll(&p, 1, (int)left + 1);
        if (r > 0) return 1;
        if (r < 0 && errno != EINTR) return -1;
    }
}

static int tcp_connect(int port, double deadline, char *err, size_t errn) {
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
        if (wait_fd(fd, POLLOUT, deadline) != 1 ||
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

static int send_all(int fd, const void *d, size_t n, double deadline) {
    const char *p = d;
    while (n) {
        ssize_t w = send(fd, p, n, MSG_NOSIGNAL);
        if (w > 0) {
            p += w;
            n -= (size_t)w;
        } else if (w < 0 && (errno == EAGAIN || errno == EINTR)) {
            if (wait_fd(fd, POLLOUT, deadline) != 1) return -1;
        } else {
            return -1;
        }
    }
    return 0;
}

/* Decodes a chunked body in place; 1 when complete, 0 when more bytes are needed, -1 bad. */
static int dechunk(const char *src, size_t n, buf *out) {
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
        buf_add(out, src + i, sz);
        i += sz + 2;
    }
}

/* Reads one response (headers, then Content-Length bytes, a chunked body, or up to EOF). */
static void read_resp(int fd, resp *r, double deadline, int head_only) {
    buf b = {0};
    size_t hend = 0, clen = 0;
    int have_clen = 0, chunked = 0, eof = 0;
    char tmp[65536];
    for (;;) {
        if (hend) {
            size_t got = b.n - hend;
            if (head_only || r->status == 204 || r->status == 304) break;
            if (have_clen && got >= clen) break;
            if (chunked) {
                buf d = {0};
                int c = dechunk(b.p + hend, got, &d);
                free(d.p);
                if (c != 0) break;
            }
        }
        if (eof) break;
        ssize_t k = recv(fd, tmp, sizeof tmp, 0);
        if (k > 0) {
            buf_add(&b, tmp, (size_t)k);
        } else if (k == 0) {
            eof = 1;
        } else if (errno == EAGAIN || errno == EINTR) {
            int w = wait_fd(fd, POLLIN, deadline);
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
            if (e) {
                hend = (size_t)(e - b.p) + 4;
                r->head = strndup(b.p, hend - 2);
                int st = 0;
                if (sscanf(b.p, "HTTP/1.%*d %d", &st) == 1) r->status = st;
                char v[64];
                if (hdr(r, "Content-Length", v, sizeof v)) {
                    have_clen = 1;
                    clen = strtoul(v, NULL, 10);
                }
                if (hdr(r, "Transfer-Encoding", v, sizeof v) && strcasestr(v, "chunked"))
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
    buf body = {0};
    if (chunked) {
        if (dechunk(b.p + hend, got, &body) != 1) {
            snprintf(r->err, sizeof r->err, "truncated chunked body");
            r->status = 0;
        }
    } else {
        if (have_clen && got < clen) {
            snprintf(r->err, sizeof r->err, "body %zu of %zu bytes", got, clen);
            r->status = 0;
        }
        buf_add(&body, b.p + hend, have_clen && got > clen ? clen : got);
    }
    if (!body.p) buf_add(&body, "", 0);
    r->body = body.p;
    r->len = body.n;
    free(b.p);
}

static double g_http_timeout_ms = 90000;

/* One exchange on its own connection. extra: more header lines ("Name: v\r\n..."); with a
 * Transfer-Encoding header among them the body is sent as given (the caller framed it). */
static int http_ex(int port, const char *method, const char *path, const char *extra,
                   const void *body, size_t blen, resp *r) {
    memset(r, 0, sizeof *r);
    double t0 = now_ms(), deadline = t0 + g_http_timeout_ms;
    int fd = tcp_connect(port, deadline, r->err, sizeof r->err);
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
    if (send_all(fd, head, (size_t)hl, deadline) == 0 && body && blen)
        send_all(fd, body, blen, deadline);
    read_resp(fd, r, deadline, !strcmp(method, "HEAD"));
    close(fd);
    r->ms = now_ms() - t0;
    if (r->status) {
        char v[64];
        pthread_mutex_lock(&g_cors_mu);
        g_responses++;
        if (!hdr(r, "Access-Control-Allow-Origin", v, sizeof v) || strcmp(v, "*")) {
            if (!g_cors_missing++)
                snprintf(g_cors_first, sizeof g_cors_first, "%s %s -> %d", method, path, r->status);
        }
        pthread_mutex_unlock(&g_cors_mu);
    }
    return r->status ? 0 : -1;
}

static int http_get(int port, const char *path, resp *r) {
    return http_ex(port, "GET", path, NULL, NULL, 0, r);
}

static int http_post(int port, const char *path, const char *json, resp *r) {
    return http_ex(port, "POST", path, NULL, json, strlen(json), r);
}

/* ---- the server process -------------------------------------------------------------- */

typedef struct server {
    pid_t pid;
    int port;
    int out_fd;
    pthread_t drain;
    int draining;
    char log[320];
} server;

/* Server logs to print when something failed. */
static char g_logs[8][320];
static int g_nlogs;

/* Copies the server's stdout (after the first line) into its log, so a chatty server never
 * blocks on a full pipe. */
static void *drain_main(void *arg) {
    server *s = arg;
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

/* Starts cohray-server with the common flags and `extra` (NULL-terminated). Returns 0 with
 * s->port, or -1 (a failed check names why). */
static int server_start(server *s, const char *name, const char *threads, const char *data_dir,
                        const char *const *extra) {
    memset(s, 0, sizeof *s);
    s->pid = -1;
    char path[512];
    snprintf(path, sizeof path, "%s/cohray-server", g_bin);
    snprintf(s->log, sizeof s->log, "%s/server-%s.log", g_tmp, name);
    if (g_nlogs < 8) snprintf(g_logs[g_nlogs++], sizeof g_logs[0], "%s", s->log);
    const char *argv[48];
    int a = 0;
    argv[a++] = path;
    argv[a++] = "--listen";
    argv[a++] = "127.0.0.1:0";
    argv[a++] = "--threads";
    argv[a++] = threads;
    argv[a++] = "--data-dir";
    argv[a++] = data_dir;
    argv[a++] = "--web-dir";
    argv[a++] = "web";
    for (int i = 0; extra && extra[i] && a < 47; i++) argv[a++] = extra[i];
    argv[a] = NULL;

    int pfd[2];
    if (pipe2(pfd, O_CLOEXEC) != 0) {
        CHECK(0, "pipe: %s", strerror(errno));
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
        CHECK(0, "fork: %s", strerror(errno));
        return -1;
    }
    s->pid = pid;
    s->out_fd = pfd[0];

    /* The first stdout line names the port; a server that buffers it (stdout to a pipe is
     * fully buffered unless flushed) fails here. */
    char line[512];
    size_t n = 0;
    double deadline = now_ms() + 20000 * g_scale;
    int ok = 0;
    while (n < sizeof line - 1) {
        if (wait_fd(s->out_fd, POLLIN, deadline) != 1) break;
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
    CHECK(port > 0 && port < 65536, "server %s: first stdout line \"%s\" (%s)", name, line,
          ok ? "not the contract's form" : "none within the timeout");
    if (pthread_create(&s->drain, NULL, drain_main, s) == 0) s->draining = 1;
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
static int server_stop(server *s, double timeout_ms) {
    int rc = -2;
    if (s->pid > 0) {
        kill(s->pid, SIGTERM);
        double deadline = now_ms() + timeout_ms;
        int st;
        for (;;) {
            pid_t w = waitpid(s->pid, &st, WNOHANG);
            if (w == s->pid) {
                rc = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
                break;
            }
            if (now_ms() > deadline) {
                kill(-s->pid, SIGKILL);
                waitpid(s->pid, &st, 0);
                rc = -1;
                break;
            }
            sleep_ms(20);
        }
        s->pid = -1;
    }
    if (s->draining) pthread_join(s->drain, NULL);
    s->draining = 0;
    if (s->out_fd > 0) close(s->out_fd);
    s->out_fd = -1;
    return rc;
}

/* Runs cohray-render on a request file; returns its exit status (-1 if it hung). */
static int run_cli(const char *req, const char *out) {
    char path[512];
    snprintf(path, sizeof path, "%s/cohray-render", g_bin);
    pid_t pid = fork();
    if (pid == 0) {
        int nul = open("/dev/null", O_WRONLY);
        if (nul >= 0) dup2(nul, 1);
        execl(path, path, "--quiet", "--threads", "2", req, "-o", out, (char *)NULL);
        _exit(127);
    }
    if (pid < 0) return -1;
    double deadline = now_ms() + 120000 * g_scale;
    int st;
    for (;;) {
        if (waitpid(pid, &st, WNOHANG) == pid) return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
        if (now_ms() > deadline) {
            kill(pid, SIGKILL);
            waitpid(pid, &st, 0);
            return -1;
        }
        sleep_ms(10);
    }
}

/* ---- requests ------------------------------------------------------------------------ */

/* Materials in both forms; the numbers are the same text in both, so both parse (strtod) to
 * the same doubles and the renders must agree to the bit. */
typedef struct matdef {
    const char *json, *query;
} matdef;
static const matdef MATS[] = {
    {"[{\"range\":[30,100],\"color\":[0.2,0.4,1],\"extinction\":0.02},"
     "{\"range\":[100,255],\"color\":[1,0.9,0.6],\"opacity\":0.18}]",
     "30,100,0.2,0.4,1,w0.02;100,255,1,0.9,0.6,0.18"},
    {"[{\"range\":[0.5,1],\"color\":[1,0.8,0.6],\"extinction\":0.1}]", "0.5,1,1,0.8,0.6,w0.1"},
    {"[{\"range\":[50,150],\"color\":[0.9,0.5,0.2],\"extinction\":0.3}]",
     "50,150,0.9,0.5,0.2,w0.3"},
};
enum { MAT_SPHERES, MAT_ML, MAT_SMALL };

typedef struct rq {
    const char *volume;
    int w, h;
    const char *proj; /* NULL: the default (orthographic) */
    double az, el, roll, zoom;
    int mat;
    const char *algorithm; /* NULL: default */
    const char *format;    /* NULL: default png */
    int tile_rows;         /* 0: server default */
    int json;              /* response "json" */
} rq;

static void rq_json(const rq *q, char *o, size_t n) {
    int k =
        snprintf(o, n,
                 "{\"volume\":\"%s\",\"width\":%d,\"height\":%d,\"camera\":{\"projection\":\"%s\","
                 "\"azimuth\":%g,\"elevation\":%g,\"roll\":%g,\"zoom\":%g},\"materials\":%s",
                 q->volume, q->w, q->h, q->proj ? q->proj : "orthographic", q->az, q->el, q->roll,
                 q->zoom, MATS[q->mat].json);
    if (q->algorithm) k += snprintf(o + k, n - (size_t)k, ",\"algorithm\":\"%s\"", q->algorithm);
    if (q->format) k += snprintf(o + k, n - (size_t)k, ",\"format\":\"%s\"", q->format);
    if (q->tile_rows) k += snprintf(o + k, n - (size_t)k, ",\"tile_rows\":%d", q->tile_rows);
    if (q->json) k += snprintf(o + k, n - (size_t)k, ",\"response\":\"json\"");
    snprintf(o + k, n - (size_t)k, "}");
}

static void rq_query(const rq *q, char *o, size_t n) {
    int k = snprintf(o, n,
                     "/api/render?volume=%s&width=%d&height=%d&projection=%s&azimuth=%g"
                     "&elevation=%g&roll=%g&zoom=%g&materials=%s",
                     q->volume, q->w, q->h, q->proj ? q->proj : "orthographic", q->az, q->el,
                     q->roll, q->zoom, MATS[q->mat].query);
    if (q->algorithm) k += snprintf(o + k, n - (size_t)k, "&algorithm=%s", q->algorithm);
    if (q->format) k += snprintf(o + k, n - (size_t)k, "&format=%s", q->format);
    if (q->tile_rows) k += snprintf(o + k, n - (size_t)k, "&tile_rows=%d", q->tile_rows);
    if (q->json) snprintf(o + k, n - (size_t)k, "&response=json");
}

/* Renders q via POST (or GET); on 200 *img holds the image bytes (decoded from base64 for a
 * "json" response). Returns the status (0: no response). */
static int render(int port, const rq *q, int via_get, resp *r, unsigned char **img, size_t *n) {
    char req[4096];
    *img = NULL;
    *n = 0;
    if (via_get) {
        rq_query(q, req, sizeof req);
        http_get(port, req, r);
    } else {
        rq_json(q, req, sizeof req);
        http_post(port, "/api/render", req, r);
    }
    if (r->status != 200) return r->status;
    if (q->json) {
        char *s = js_strdup(r->body, "image");
        if (s) *img = b64_decode(s, n);
        free(s);
    } else {
        *img = malloc(r->len + 1);
        if (*img) memcpy(*img, r->body, r->len);
        *n = r->len;
    }
    return r->status;
}

/* Bytes an image of q must have (raw: exact size; others: its magic number). */
static int image_looks_right(const rq *q, const unsigned char *img, size_t n) {
    const char *f = q->format ? q->format : "png";
    if (!img) return 0;
    if (!strcmp(f, "raw")) return n == (size_t)q->w * (size_t)q->h * 16;
    if (!strcmp(f, "png")) {
        if (n < 33 || memcmp(img, "\x89PNG\r\n\x1a\n", 8) || memcmp(img + 12, "IHDR", 4)) return 0;
        uint32_t w =
            (uint32_t)img[16] << 24 | (uint32_t)img[17] << 16 | (uint32_t)img[18] << 8 | img[19];
        uint32_t h =
            (uint32_t)img[20] << 24 | (uint32_t)img[21] << 16 | (uint32_t)img[22] << 8 | img[23];
        return (int)w == q->w && (int)h == q->h && !memcmp(img + n - 8, "IEND", 4);
    }
    if (!strcmp(f, "jpeg") || !strcmp(f, "jpg"))
        return n > 4 && img[0] == 0xFF && img[1] == 0xD8 && img[n - 2] == 0xFF &&
               img[n - 1] == 0xD9;
    if (!strcmp(f, "exr")) return n > 4 && !memcmp(img, "\x76\x2f\x31\x01", 4);
    return 0;
}

/* The stats fields README "Stats" lists; the first missing one, or NULL. */
static const char *missing_stat(const char *st) {
    static const char *const keys[] = {
        "time_ms.queue", "time_ms.load",  "time_ms.render", "time_ms.encode",   "time_ms.total",
        "cpu_ms",        "threads",       "tiles.count",    "tiles.min_ms",     "tiles.median_ms",
        "tiles.max_ms",  "rays",          "rays_hit",       "early_terminated", "cells.blank",
        "cells.voxel",   "cells.complex", "bricks.skipped", "bricks.uniform",   "splits.computed",
        "splits.reused", "samples",       "segments"};
    for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++)
        if (js_type(st, keys[i]) != 'n') return keys[i];
    return NULL;
}

/* A JSON error body naming `field` (NULL: any field) - README: every error is JSON. */
static int is_error_json(const resp *r, const char *field) {
    if (!js_valid(r->body) || js_type(r->body, "error") != 's') return 0;
    if (!field) return 1;
    return js_str_is(r->body, "field", field);
}

/* GET /api/stats, checked to be JSON; returns the body (malloc'd) or NULL. */
static char *get_stats(int port) {
    resp r;
    http_get(port, "/api/stats", &r);
    char *s = NULL;
    if (r.status == 200 && js_valid(r.body)) s = strdup(r.body);
    CHECK(s, "GET /api/stats: %d %s %.200s", r.status, r.err, r.body ? r.body : "");
    resp_free(&r);
    return s;
}

/* A threaded request: the 32-way mix, the 8 first loads, the slow renders. */
typedef struct task {
    int port;
    rq q;
    int via_get;
    pthread_barrier_t *start;
    resp r;
    unsigned char *img;
    size_t n;
    volatile int done;
} task;

static void *task_main(void *arg) {
    task *t = arg;
    if (t->start) pthread_barrier_wait(t->start);
    render(t->port, &t->q, t->via_get, &t->r, &t->img, &t->n);
    __atomic_store_n(&t->done, 1, __ATOMIC_SEQ_CST);
    return NULL;
}

static void task_free(task *t) {
    resp_free(&t->r);
    free(t->img);
    t->img = NULL;
}

/* ---- the tests ----------------------------------------------------------------------- */

/* POST and GET against cohray-render on the same request. */
static void test_render_routes(int port) {
    /* Perspective with roll and zoom so every camera field travels through both routes; the
     * tile rows are fixed because split-point seeding is per tile (bytes depend on it). */
    rq q = {"phantom:tangent:64",
            96,
            80,
            "perspective",
            30,
            20,
            5,
            1.2,
            MAT_SPHERES,
            "coherent",
            "raw",
            8,
            0};
    char json[4096], path[512], out[512];
    rq_json(&q, json, sizeof json);
    snprintf(path, sizeof path, "%s/req.json", g_tmp);
    snprintf(out, sizeof out, "%s/cli.raw", g_tmp);
    write_file(path, json, strlen(json));
    int rc = run_cli(path, out);
    size_t cn = 0;
    unsigned char *cli = rc == 0 ? read_file(out, &cn) : NULL;
    CHECK(rc == 0 && cli && cn == (size_t)q.w * q.h * 16, "cohray-render: rc %d, %zu bytes", rc,
          cn);

    resp r;
    unsigned char *img;
    size_t n;
    char v[4096];

    /* POST raw: float32 RGBA, identical bytes to the CLI (tolerance 0). */
    int st = render(port, &q, 0, &r, &img, &n);
    CHECK(st == 200, "POST raw: %d %s %.300s", st, r.err, r.body ? r.body : "");
    CHECK(hdr(&r, "Content-Type", v, sizeof v) && !strncmp(v, "application/octet-stream", 24),
          "raw Content-Type \"%s\"", hdr(&r, "Content-Type", v, sizeof v) ? v : "(none)");
    CHECK(cli && n == cn && !memcmp(img, cli, n),
          "POST raw differs from cohray-render (%zu vs %zu bytes)", n, cn);
    int hs = hdr(&r, "X-Cohray-Stats", v, sizeof v);
    CHECK(hs && strstr(v, "\"rays\"") && js_valid(v), "X-Cohray-Stats \"%.300s\"",
          hs ? v : "(none)");
    CHECK(js_numd(v, "rays") == q.w * q.h, "X-Cohray-Stats rays %g", js_numd(v, "rays"));
    const char *miss = hs ? missing_stat(v) : "all";
    CHECK(!miss, "X-Cohray-Stats lacks %s", miss);
    CHECK(hdr(&r, "Access-Control-Expose-Headers", v, sizeof v) && strcasestr(v, "X-Cohray-Stats"),
          "Access-Control-Expose-Headers missing X-Cohray-Stats");
    free(img);
    resp_free(&r);

    /* GET raw, materials in the compact form: identical bytes again (tolerance 0). */
    st = render(port, &q, 1, &r, &img, &n);
    CHECK(st == 200, "GET raw: %d %s %.300s", st, r.err, r.body ? r.body : "");
    CHECK(cli && n == cn && !memcmp(img, cli, n),
          "GET raw differs from cohray-render (%zu vs %zu bytes)", n, cn);
    free(img);
    resp_free(&r);

    /* response "json", both routes: the base64 image decodes to the CLI's bytes (tolerance 0). */
    q.json = 1;
    for (int via_get = 0; via_get < 2; via_get++) {
        st = render(port, &q, via_get, &r, &img, &n);
        const char *how = via_get ? "GET" : "POST";
        CHECK(st == 200 && js_valid(r.body), "%s json: %d %s %.300s", how, st, r.err,
              r.body ? r.body : "");
        CHECK(hdr(&r, "Content-Type", v, sizeof v) && !strncmp(v, "application/json", 16),
              "%s json Content-Type \"%s\"", how, v);
        CHECK(cli && img && n == cn && !memcmp(img, cli, n),
              "%s json image differs from cohray-render (%zu vs %zu bytes)", how, n, cn);
        CHECK(js_str_is(r.body, "format", "raw"), "%s json format", how);
        CHECK(js_numd(r.body, "width") == q.w && js_numd(r.body, "height") == q.h,
              "%s json width/height", how);
        const char *sj = js_get(r.body, "stats");
        miss = sj ? missing_stat(sj) : "stats";
        CHECK(!miss, "%s json stats lack %s", how, miss);
        CHECK(js_numd(sj, "rays") == q.w * q.h, "%s json stats.rays", how);
        free(img);
        resp_free(&r);
    }
    q.json = 0;
    free(cli);

    /* PNG, JPEG: POST and GET give identical bytes (same pixels, same encoder: tolerance 0). */
    const char *fmts[] = {"png", "jpeg"}, *mimes[] = {"image/png", "image/jpeg"};
    for (int f = 0; f < 2; f++) {
        q.format = fmts[f];
        unsigned char *a, *b;
        size_t an, bn;
        resp ra, rb;
        int sa = render(port, &q, 0, &ra, &a, &an), sb = render(port, &q, 1, &rb, &b, &bn);
        CHECK(sa == 200 && sb == 200, "%s: POST %d GET %d %.200s", fmts[f], sa, sb,
              rb.body ? rb.body : "");
        CHECK(image_looks_right(&q, a, an), "%s POST image malformed (%zu bytes)", fmts[f], an);
        CHECK(a && b && an == bn && !memcmp(a, b, an), "%s: POST and GET differ (%zu vs %zu bytes)",
              fmts[f], an, bn);
        CHECK(hdr(&ra, "Content-Type", v, sizeof v) && !strcmp(v, mimes[f]),
              "%s Content-Type \"%s\"", fmts[f], v);
        free(a);
        free(b);
        resp_free(&ra);
        resp_free(&rb);
    }
    q.format = "exr";
    st = render(port, &q, 0, &r, &img, &n);
    CHECK(st == 200 && image_looks_right(&q, img, n), "POST exr: %d, %zu bytes", st, n);
    CHECK(hdr(&r, "Content-Type", v, sizeof v) && !strcmp(v, "image/x-exr"),
          "exr Content-Type \"%s\"", v);
    free(img);
    resp_free(&r);
}

/* The volume routes, health, stats, metrics, CORS preflight. */
static void test_volume_routes(int port) {
    resp r;
    http_get(port, "/api/volumes", &r);
    CHECK(r.status == 200 && js_valid(r.body), "GET /api/volumes: %d %.300s", r.status,
          r.body ? r.body : r.err);
    const char *ids[] = {"phantom:tangent", "phantom:nested", "phantom:ml", "small"};
    for (int i = 0; i < 4; i++) {
        const char *e = js_find_id(r.body, "volumes", ids[i]);
        CHECK(e, "/api/volumes lacks %s: %.400s", ids[i], r.body ? r.body : "");
        static const char *const keys[] = {"id",    "source", "loaded",  "loading",
                                           "refs",  "dims",   "spacing", "type",
                                           "range", "bytes",  "load_ms"};
        for (int k = 0; e && k < 11; k++)
            CHECK(js_type(e, keys[k]), "/api/volumes entry %s lacks \"%s\"", ids[i], keys[k]);
    }
    resp_free(&r);

    /* The test's own NRRD: unloaded (dims null), then loaded with its dims and value range. */
    http_get(port, "/api/volumes/small", &r);
    CHECK(r.status == 200 && js_str_is(r.body, "id", "small") && js_bool(r.body, "loaded") == 0 &&
              js_type(r.body, "dims") == 'z',
          "GET /api/volumes/small: %d %.300s", r.status, r.body ? r.body : r.err);
    resp_free(&r);
    http_ex(port, "POST", "/api/volumes/small/load", NULL, NULL, 0, &r);
    CHECK(r.status == 200 && js_bool(r.body, "loaded") == 1 && js_bool(r.body, "loading") == 0,
          "POST /api/volumes/small/load: %d %.300s", r.status, r.body ? r.body : r.err);
    CHECK(js_numd(r.body, "dims[0]") == 16 && js_numd(r.body, "dims[1]") == 16 &&
              js_numd(r.body, "dims[2]") == 16,
          "small dims: %.300s", r.body ? r.body : "");
    CHECK(js_numd(r.body, "range[0]") == 10 && js_numd(r.body, "range[1]") == 200,
          "small range: %.300s", r.body ? r.body : "");
    CHECK(js_numd(r.body, "bytes") >= 4096, "small bytes %g", js_numd(r.body, "bytes"));
    CHECK(js_type(r.body, "orientation") == 'o' && js_bool(r.body, "orientation.known") == 0 &&
              js_type(r.body, "orientation.axes") == 'z' &&
              js_numd(r.body, "orientation.index_to_world[0][0]") == 1 &&
              js_type(r.body, "warnings") == 'a',
          "small orientation: %.600s", r.body ? r.body : "");
    resp_free(&r);
    /* A placed volume: its index -> patient matrix (in LPS), axis code and world box. */
    http_ex(port, "POST", "/api/volumes/placed/load", NULL, NULL, 0, &r);
    CHECK(r.status == 200 && js_bool(r.body, "orientation.known") == 1 &&
              js_str_is(r.body, "orientation.axes", "RAS") &&
              js_str_is(r.body, "orientation.space", "LPS") &&
              js_numd(r.body, "orientation.index_to_world[0][0]") == -2 &&
              js_numd(r.body, "orientation.index_to_world[1][3]") == 15 &&
              js_numd(r.body, "orientation.index_to_world[2][2]") == 3 &&
              js_numd(r.body, "orientation.index_to_world[3][3]") == 1 &&
              js_numd(r.body, "orientation.world_box[0][0]") == -15 &&
              js_numd(r.body, "orientation.world_box[1][2]") == 55 &&
              js_numd(r.body, "spacing[2]") == 3,
          "placed: %d %.700s", r.status, r.body ? r.body : r.err);
    resp_free(&r);
    /* Rendered from a named view; its stats carry the placement. A named view of a volume
     * without patient axes is a 400 saying so. */
    static const char vfmt[] = "{\"volume\": \"%s\", \"width\": 16, \"height\": 16, "
                               "\"camera\": {\"view\": \"left\"}, \"materials\": [{\"range\": "
                               "[50, 255], \"color\": [1, 1, 1], \"extinction\": 0.1}]}";
    char vb[512];
    snprintf(vb, sizeof vb, vfmt, "placed");
    http_ex(port, "POST", "/api/render", "Content-Type: application/json\r\n", vb, strlen(vb), &r);
    char stats[4096] = "";
    CHECK(r.status == 200 && hdr(&r, "X-Cohray-Stats", stats, sizeof stats) &&
              js_str_is(stats, "volume.orientation.axes", "RAS") &&
              js_type(stats, "volume.warnings") == 'a',
          "render placed, view left: %d %.300s", r.status, stats);
    resp_free(&r);
    snprintf(vb, sizeof vb, vfmt, "small");
    http_ex(port, "POST", "/api/render", "Content-Type: application/json\r\n", vb, strlen(vb), &r);
    CHECK(r.status == 400 && r.body && strstr(r.body, "camera.view") &&
              strstr(r.body, "patient orientation"),
          "view on an unplaced volume: %d %.300s", r.status, r.body ? r.body : r.err);
    resp_free(&r);
    http_get(port, "/api/volumes", &r);
    const char *e = js_find_id(r.body, "volumes", "small");
    CHECK(e && js_bool(e, "loaded") == 1, "/api/volumes: small not loaded after load");
    resp_free(&r);
    http_ex(port, "DELETE", "/api/volumes/small", NULL, NULL, 0, &r);
    CHECK(r.status == 200, "DELETE /api/volumes/small: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);
    http_get(port, "/api/volumes/small", &r);
    CHECK(r.status == 200 && js_bool(r.body, "loaded") == 0, "small after DELETE: %d %.200s",
          r.status, r.body ? r.body : r.err);
    resp_free(&r);
    /* 404: not loaded, and unknown. */
    http_ex(port, "DELETE", "/api/volumes/small", NULL, NULL, 0, &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "DELETE not loaded: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);
    http_ex(port, "DELETE", "/api/volumes/nosuch", NULL, NULL, 0, &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "DELETE unknown: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);
    http_get(port, "/api/volumes/nosuch", &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "GET unknown volume: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);

    http_get(port, "/api/health", &r);
    CHECK(r.status == 200 && js_str_is(r.body, "status", "ok") &&
              js_type(r.body, "uptime_s") == 'n' && js_numd(r.body, "threads") == 2 &&
              js_type(r.body, "jobs") == 'n',
          "GET /api/health: %d %.200s", r.status, r.body ? r.body : r.err);
    resp_free(&r);
    char *st = get_stats(port);
    static const char *const skeys[] = {"cache.hits",      "cache.misses", "cache.loads",
                                        "cache.evictions", "cache.bytes",  "renders.cancelled",
                                        "tiles.skipped"};
    for (int k = 0; st && k < 7; k++)
        CHECK(js_type(st, skeys[k]) == 'n', "/api/stats lacks %s: %.400s", skeys[k], st);
    free(st);
    http_get(port, "/metrics", &r);
    CHECK(r.status == 200 && r.body && strstr(r.body, "cohray_requests_total"),
          "GET /metrics: %d %.200s", r.status, r.body ? r.body : r.err);
    resp_free(&r);
    const char *opts[] = {"/api/render", "/api/volumes/phantom:ml", "/anything"};
    for (int i = 0; i < 3; i++) {
        http_ex(port, "OPTIONS", opts[i],
                "Origin: http://example.org\r\nAccess-Control-Request-Method: POST\r\n", NULL, 0,
                &r);
        char v[64];
        CHECK(r.status == 204 && hdr(&r, "Access-Control-Allow-Origin", v, sizeof v) &&
                  !strcmp(v, "*"),
              "OPTIONS %s: %d %s", opts[i], r.status, r.err);
        resp_free(&r);
    }
}

/* Every malformed request: its 4xx and the field named; the server keeps serving. */
static void test_errors(int port) {
    char ok[2048], b[4096];
    rq q = {"phantom:tangent:64", 32, 32, NULL, 0, 0, 0, 1, MAT_SPHERES, NULL, NULL, 0, 0};
    rq_json(&q, ok, sizeof ok);
    /* The valid request with one field's text replaced. */
#define SUBST(from, to)                                                                            \
    do {                                                                                           \
        const char *at = strstr(ok, from);                                                         \
        snprintf(b, sizeof b, "%.*s%s%s", (int)(at - ok), ok, to, at + strlen(from));              \
    } while (0)
    struct {
        const char *what;
        int status;
        const char *field;
        char body[4096];
    } cases[10];
    int nc = 0;
#define CASE(w, s, f, txt)                                                                         \
    do {                                                                                           \
        cases[nc].what = w;                                                                        \
        cases[nc].status = s;                                                                      \
        cases[nc].field = f;                                                                       \
        snprintf(cases[nc].body, sizeof cases[nc].body, "%s", txt);                                \
        nc++;                                                                                      \
    } while (0)
    CASE("bad JSON", 400, "", "{\"volume\": \"phantom:tangent\", ");
    SUBST("phantom:tangent:64", "nosuchvolume");
    CASE("unknown volume", 404, "volume", b);
    SUBST("\"width\":32", "\"width\":32,\"algorithm\":\"fast\"");
    CASE("algorithm fast", 400, "algorithm", b);
    SUBST("\"width\":32", "\"width\":0");
    CASE("width 0", 400, "width", b);
    SUBST("\"width\":32", "\"width\":100000");
    CASE("width 100000", 400, "width", b);
    SUBST("\"azimuth\":0", "\"azimuth\":1e999"); /* JSON has no NaN; this overflows to inf */
    CASE("camera inf", 400, "camera.azimuth", b);
    snprintf(b, sizeof b, "{\"volume\":\"phantom:tangent:64\",\"width\":32,\"height\":32}");
    CASE("no materials", 400, "materials", b);
    SUBST("\"width\":32", "\"width\":32,\"colour\":1");
    CASE("unknown field", 400, "colour", b);
    for (int i = 0; i < nc; i++) {
        resp r;
        http_post(port, "/api/render", cases[i].body, &r);
        CHECK(r.status == cases[i].status && is_error_json(&r, cases[i].field),
              "%s: want %d field \"%s\", got %d %.300s", cases[i].what, cases[i].status,
              cases[i].field, r.status, r.body ? r.body : r.err);
        resp_free(&r);
    }

    /* Body over --max-body 4096: 8 KB with Content-Length, and 8 KB chunked (no length to
     * reject early, so the cap must hold while reading). */
    char *big = malloc(8192 + 64);
    int bn = snprintf(big, 64, "{\"volume\":\"phantom:tangent:64\",\"pad\":\"");
    memset(big + bn, 'x', 8192 - (size_t)bn - 2);
    memcpy(big + 8190, "\"}", 2);
    resp r;
    http_ex(port, "POST", "/api/render", NULL, big, 8192, &r);
    CHECK(r.status == 413 && is_error_json(&r, NULL), "8 KB body: %d %s %.200s", r.status, r.err,
          r.body ? r.body : "");
    resp_free(&r);
    buf ch = {0};
    for (int i = 0; i < 8; i++) {
        char line[16];
        int ll = snprintf(line, sizeof line, "400\r\n");
        buf_add(&ch, line, (size_t)ll);
        buf_add(&ch, big + i * 1024, 1024);
        buf_add(&ch, "\r\n", 2);
    }
    buf_add(&ch, "0\r\n\r\n", 5);
    http_ex(port, "POST", "/api/render",
            "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n", ch.p, ch.n, &r);
    CHECK(r.status == 413 && is_error_json(&r, NULL), "8 KB chunked body: %d %s %.200s", r.status,
          r.err, r.body ? r.body : "");
    resp_free(&r);
    free(ch.p);
    free(big);

    /* Routes and methods. */
    http_get(port, "/api/nosuchroute", &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "unknown route: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);
    http_ex(port, "PUT", "/api/render", NULL, ok, strlen(ok), &r);
    CHECK(r.status == 405 && is_error_json(&r, NULL), "PUT /api/render: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);
    http_ex(port, "POST", "/api/health", NULL, "{}", 2, &r);
    CHECK(r.status == 405 && is_error_json(&r, NULL), "POST /api/health: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);

    /* GET with a bad query parameter: 400 naming it. For zoom the field may be given as the
     * parameter or as its JSON path, so only "names zoom" is required. */
    char base[1024];
    snprintf(base, sizeof base, "/api/render?volume=phantom:tangent:64&height=32&materials=%s",
             MATS[0].query);
    struct {
        const char *extra, *field;
    } gq[] = {{"&width=abc", "width"},
              {"&width=32&zoom=0", NULL},
              {"&width=32&foo=1", "foo"},
              {"&width=32&algorithm=fast", "algorithm"}};
    for (int i = 0; i < 4; i++) {
        snprintf(b, sizeof b, "%s%s", base, gq[i].extra);
        http_get(port, b, &r);
        CHECK(r.status == 400 && is_error_json(&r, gq[i].field), "GET %s: %d %.200s", gq[i].extra,
              r.status, r.body ? r.body : r.err);
        if (!gq[i].field) {
            char *f = js_strdup(r.body, "field");
            CHECK(f && strstr(f, "zoom"), "GET zoom=0 names field \"%s\"", f ? f : "(none)");
            free(f);
        }
        resp_free(&r);
    }
    http_get(port, "/api/render?volume=phantom:tangent:64&width=32&height=32&materials=30,100,1",
             &r);
    char *f = js_strdup(r.body, "field");
    CHECK(r.status == 400 && f && !strncmp(f, "materials", 9),
          "GET short materials: %d field \"%s\"", r.status, f ? f : "");
    free(f);
    resp_free(&r);
    http_get(port, "/api/render?volume=phantom:tangent:64&width=32&height=32", &r);
    CHECK(r.status == 400 && is_error_json(&r, "materials"), "GET without materials: %d %.200s",
          r.status, r.body ? r.body : r.err);
    resp_free(&r);

    http_get(port, "/api/health", &r);
    CHECK(r.status == 200, "health after the malformed requests: %d %s", r.status, r.err);
    resp_free(&r);
#undef CASE
#undef SUBST
}

/* 32 mixed requests from 32 threads at once give the bytes they give one at a time. */
static void test_concurrent_mix(int port) {
    enum { N = 32 };
    static const char *const vols[] = {"phantom:tangent:64", "phantom:nested:64", "phantom:ml:48",
                                       "small"};
    static const int vmat[] = {MAT_SPHERES, MAT_SPHERES, MAT_ML, MAT_SMALL};
    static const char *const fmts[] = {"png", "jpeg", "raw", "exr"};
    static const int sizes[][2] = {{48, 48}, {64, 40}, {96, 96}, {128, 72}, {33, 65}, {160, 120}};
    task *t = calloc(N, sizeof *t);
    for (int i = 0; i < N; i++) {
        rq *q = &t[i].q;
        q->volume = vols[i % 4];
        q->mat = vmat[i % 4];
        q->w = sizes[i % 6][0];
        q->h = sizes[i % 6][1];
        q->proj = i % 3 == 0 ? "perspective" : "orthographic";
        q->az = i * 23 % 360;
        q->el = i * 7 % 60 - 30;
        q->roll = i % 5 * 10;
        q->zoom = 1 + i % 4 * 0.25;
        q->format = fmts[i / 4 % 4];
        q->algorithm = i % 8 == 7 ? "fixed" : NULL;
        q->json = i % 5 == 0;
        t[i].via_get = i % 3 == 1;
        t[i].port = port;
    }
    /* Sequential first: the reference bytes. */
    unsigned char *ref[N];
    size_t refn[N];
    int seq_ok = 1;
    for (int i = 0; i < N; i++) {
        resp r;
        int st = render(port, &t[i].q, t[i].via_get, &r, &ref[i], &refn[i]);
        if (st != 200 || !image_looks_right(&t[i].q, ref[i], refn[i])) {
            seq_ok = 0;
            CHECK(0, "sequential request %d (%s %s): %d %s %.200s", i, t[i].q.volume, t[i].q.format,
                  st, r.err, r.body ? r.body : "");
        }
        resp_free(&r);
    }
    CHECK(seq_ok, "sequential mix");
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, N);
    pthread_t th[N];
    for (int i = 0; i < N; i++) {
        t[i].start = &bar;
        pthread_create(&th[i], NULL, task_main, &t[i]);
    }
    int same = 0, ok = 0;
    for (int i = 0; i < N; i++) {
        pthread_join(th[i], NULL);
        ok += t[i].r.status == 200;
        /* Identical bytes (tolerance 0): each pixel depends only on the request, and the
         * encoders are deterministic. */
        int eq = t[i].r.status == 200 && ref[i] && t[i].img && t[i].n == refn[i] &&
                 !memcmp(t[i].img, ref[i], refn[i]);
        same += eq;
        if (!eq)
            fprintf(stderr,
                    "concurrent request %d (%s %s %dx%d%s): %d %s, %zu vs %zu bytes %.200s\n", i,
                    t[i].q.volume, t[i].q.format, t[i].q.w, t[i].q.h, t[i].via_get ? " GET" : "",
                    t[i].r.status, t[i].r.err, t[i].n, refn[i], t[i].r.body ? t[i].r.body : "");
        task_free(&t[i]);
        free(ref[i]);
    }
    pthread_barrier_destroy(&bar);
    CHECK(ok == N, "concurrent mix: %d of %d succeeded", ok, N);
    CHECK(same == N, "concurrent mix: %d of %d identical to sequential", same, N);
    free(t);
}

/* 8 first requests for one volume at once: exactly one load (the counter rises by 1, no
 * tolerance), and all get the same image (identical bytes, tolerance 0). */
static void test_single_load(int port) {
    enum { N = 8 };
    char *s0 = get_stats(port);
    double l0 = js_numd(s0, "cache.loads");
    task t[N];
    memset(t, 0, sizeof t);
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, N);
    pthread_t th[N];
    for (int i = 0; i < N; i++) {
        t[i].q =
            (rq){"phantom:nested:96", 64, 64, NULL, 40, 10, 0, 1, MAT_SPHERES, NULL, "png", 0, 0};
        t[i].port = port;
        t[i].start = &bar;
        pthread_create(&th[i], NULL, task_main, &t[i]);
    }
    int ok = 0, same = 0;
    for (int i = 0; i < N; i++) {
        pthread_join(th[i], NULL);
        ok += t[i].r.status == 200;
        same += t[i].r.status == 200 && t[i].n == t[0].n && t[0].img &&
                !memcmp(t[i].img, t[0].img, t[0].n);
    }
    CHECK(ok == N && same == N, "8 first requests: %d ok, %d identical (status of #0: %d %.200s)",
          ok, same, t[0].r.status, t[0].r.body ? t[0].r.body : t[0].r.err);
    for (int i = 0; i < N; i++) task_free(&t[i]);
    pthread_barrier_destroy(&bar);
    char *s1 = get_stats(port);
    double l1 = js_numd(s1, "cache.loads");
    CHECK(l0 >= 0 && l1 == l0 + 1, "cache.loads %g -> %g, want exactly one more", l0, l1);
    free(s0);
    free(s1);
}

/* A client that leaves mid-render: the rest of its tiles are skipped (counters only rise: any
 * increase of renders.cancelled and tiles.skipped within 20 s passes). */
static void test_disconnect(int port) {
    char *s0 = get_stats(port);
    double c0 = js_numd(s0, "renders.cancelled"), k0 = js_numd(s0, "tiles.skipped");
    free(s0);
    /* Reference at 1024² in 1-row tiles takes seconds on 2 cores, so after 100 ms almost all
     * of its 1024 tiles are still to come. */
    rq q = {"phantom:tangent:64", 1024,        1024,  NULL, 30, 20, 0, 1,
            MAT_SPHERES,          "reference", "png", 1,    0};
    char json[4096], head[256], err[160];
    rq_json(&q, json, sizeof json);
    double deadline = now_ms() + 5000;
    int fd = tcp_connect(port, deadline, err, sizeof err);
    CHECK(fd >= 0, "connect: %s", err);
    if (fd < 0) return;
    int hl = snprintf(
        head, sizeof head,
        "POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        "Content-Length: %zu\r\n\r\n",
        strlen(json));
    send_all(fd, head, (size_t)hl, deadline);
    send_all(fd, json, strlen(json), deadline);
    sleep_ms(100);
    double t_close = now_ms();
    close(fd);
    double c1 = c0, k1 = k0;
    char *s1 = NULL;
    while (now_ms() - t_close < 20000 * g_scale) {
        free(s1);
        s1 = get_stats(port);
        if (!s1) break;
        c1 = js_numd(s1, "renders.cancelled");
        k1 = js_numd(s1, "tiles.skipped");
        if (c1 > c0 && k1 > k0) break;
        sleep_ms(100);
    }
    CHECK(c0 >= 0 && c1 > c0 && k1 > k0,
          "after a disconnect: renders.cancelled %g -> %g, tiles.skipped %g -> %g: %.400s", c0, c1,
          k0, k1, s1 ? s1 : "");
    printf("disconnect: cancelled within %.0f ms of the close, %g tiles skipped\n",
           now_ms() - t_close, k1 - k0);
    free(s1);
    resp r;
    http_get(port, "/api/health", &r);
    CHECK(r.status == 200, "health after a disconnect: %d %s", r.status, r.err);
    resp_free(&r);
}

/* Is volume id loaded (1), not (0), or missing (-1), per GET /api/volumes; refs into *refs. */
static int vol_loaded(int port, const char *id, double *refs) {
    resp r;
    http_get(port, "/api/volumes", &r);
    const char *e = r.status == 200 ? js_find_id(r.body, "volumes", id) : NULL;
    int l = e ? js_bool(e, "loaded") : -1;
    if (refs) *refs = e ? js_numd(e, "refs") : -1;
    resp_free(&r);
    return l;
}

/* A budget that holds one 96³ f32 volume but not two: LRU eviction, never of one in use.
 * States are exact (loaded true/false, 409); images only need to be complete PNGs. */
static void test_eviction(void) {
    server s;
    /* phantom:ml:96 is 96³ f32 = 3.375 MiB plus bricks, ml:95 3.27 MiB: one fits 5 MiB, both
     * do not. */
    const char *extra[] = {"--cache-mib", "5", NULL};
    if (server_start(&s, "evict", "2", g_tmp, extra) != 0) return;
    const char *A = "phantom:ml:96", *B = "phantom:ml:95";
    rq qa = {A, 64, 64, NULL, 0, 0, 0, 1, MAT_ML, NULL, "png", 0, 0}, qb = qa;
    qb.volume = B;
    resp r;
    unsigned char *img;
    size_t n;
    char *s0 = get_stats(s.port);
    double e0 = js_numd(s0, "cache.evictions");
    free(s0);
    int st = render(s.port, &qa, 0, &r, &img, &n);
    CHECK(st == 200, "render A: %d %.200s", st, r.body ? r.body : r.err);
    free(img);
    resp_free(&r);
    st = render(s.port, &qb, 0, &r, &img, &n);
    CHECK(st == 200, "render B: %d %.200s", st, r.body ? r.body : r.err);
    free(img);
    resp_free(&r);
    char *s1 = get_stats(s.port);
    CHECK(js_numd(s1, "cache.evictions") >= e0 + 1, "cache.evictions %g -> %g after A, B", e0,
          js_numd(s1, "cache.evictions"));
    CHECK(js_numd(s1, "cache.bytes") <= 5 * 1048576.0, "cache.bytes %g over the 5 MiB budget",
          js_numd(s1, "cache.bytes"));
    free(s1);
    CHECK(vol_loaded(s.port, A, NULL) == 0, "A still loaded after B (want evicted)");
    CHECK(vol_loaded(s.port, B, NULL) == 1, "B not loaded after its render");

    /* A slow render holds A (reference at 1024², seconds); B meanwhile must not evict it. */
    task slow;
    memset(&slow, 0, sizeof slow);
    slow.port = s.port;
    slow.q = (rq){A, 1024, 1024, NULL, 30, 20, 0, 1, MAT_ML, "reference", "png", 0, 0};
    pthread_t th;
    pthread_create(&th, NULL, task_main, &slow);
    double refs = 0, t0 = now_ms();
    int held = 0;
    while (now_ms() - t0 < 20000 * g_scale && !__atomic_load_n(&slow.done, __ATOMIC_SEQ_CST)) {
        if (vol_loaded(s.port, A, &refs) == 1 && refs >= 1) {
            held = 1;
            break;
        }
        sleep_ms(20);
    }
    CHECK(held, "A never showed loaded with a reference during its render (refs %g)", refs);
    http_ex(s.port, "DELETE", "/api/volumes/phantom:ml:96", NULL, NULL, 0, &r);
    CHECK(r.status == 409 && is_error_json(&r, NULL), "DELETE of A in use: %d %.200s", r.status,
          r.body ? r.body : r.err);
    resp_free(&r);
    st = render(s.port, &qb, 0, &r, &img, &n);
    CHECK(st == 200, "render B while A is in use: %d %.200s", st, r.body ? r.body : r.err);
    free(img);
    resp_free(&r);
    int still_running = !__atomic_load_n(&slow.done, __ATOMIC_SEQ_CST);
    int a_loaded = vol_loaded(s.port, A, &refs);
    CHECK(still_running,
          "the slow render of A ended before B was rendered: the in-use check proves nothing");
    CHECK(a_loaded == 1 || !still_running, "A evicted while its render runs (refs %g)", refs);
    pthread_join(th, NULL);
    CHECK(slow.r.status == 200 && image_looks_right(&slow.q, slow.img, slow.n),
          "slow render of A: %d %s %.200s", slow.r.status, slow.r.err,
          slow.r.body ? slow.r.body : "");
    task_free(&slow);
    int rc = server_stop(&s, 30000 * g_scale);
    CHECK(rc == 0, "eviction server exit status %d", rc);
}

/* --max-queue 1 on one thread: concurrent slow renders overflow it and get 503. */
static void test_queue_full(void) {
    server s;
    const char *extra[] = {"--max-queue", "1", NULL};
    if (server_start(&s, "queue", "1", g_tmp, extra) != 0) return;
    resp r;
    /* Loaded first so that every request goes straight to the render queue. */
    http_ex(s.port, "POST", "/api/volumes/phantom:tangent:64/load", NULL, NULL, 0, &r);
    CHECK(r.status == 200, "preload: %d %.200s", r.status, r.body ? r.body : r.err);
    resp_free(&r);
    enum { N = 6 };
    task t[N];
    memset(t, 0, sizeof t);
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, N);
    pthread_t th[N];
    for (int i = 0; i < N; i++) {
        /* ~0.4 s each on one thread: all six arrive while the first renders. */
        t[i].q = (rq){"phantom:tangent:64", 256,         256,   NULL, 10.0 * i, 20, 0, 1,
                      MAT_SPHERES,          "reference", "png", 0,    0};
        t[i].port = s.port;
        t[i].start = &bar;
        pthread_create(&th[i], NULL, task_main, &t[i]);
    }
    int n503 = 0, n200 = 0, good503 = 0;
    for (int i = 0; i < N; i++) {
        pthread_join(th[i], NULL);
        char v[64];
        if (t[i].r.status == 503) {
            n503++;
            good503 += hdr(&t[i].r, "Retry-After", v, sizeof v) && atoi(v) >= 1 &&
                       is_error_json(&t[i].r, NULL);
        } else if (t[i].r.status == 200) {
            n200++;
        } else {
            fprintf(stderr, "queue test request %d: %d %s %.200s\n", i, t[i].r.status, t[i].r.err,
                    t[i].r.body ? t[i].r.body : "");
        }
        task_free(&t[i]);
    }
    pthread_barrier_destroy(&bar);
    CHECK(n503 >= 1 && n200 >= 1 && n503 + n200 == N, "full queue: %d x 200, %d x 503 of %d", n200,
          n503, N);
    CHECK(good503 == n503, "%d of %d 503s carry Retry-After and a JSON error", good503, n503);
    http_get(s.port, "/api/health", &r);
    CHECK(r.status == 200, "health after 503s: %d", r.status);
    resp_free(&r);
    rq q = {"phantom:tangent:64", 32, 32, NULL, 0, 0, 0, 1, MAT_SPHERES, NULL, "png", 0, 0};
    unsigned char *img;
    size_t n;
    int st = render(s.port, &q, 0, &r, &img, &n);
    CHECK(st == 200, "render after 503s: %d", st);
    free(img);
    resp_free(&r);
    int rc = server_stop(&s, 30000 * g_scale);
    CHECK(rc == 0, "queue server exit status %d", rc);
}

/* SIGTERM with renders in flight: they complete (raw, exactly W·H·16 bytes), then the process
 * exits 0. */
static void test_sigterm(void) {
    server s;
    if (server_start(&s, "sigterm", "2", g_tmp, NULL) != 0) return;
    resp r;
    http_ex(s.port, "POST", "/api/volumes/phantom:tangent:64/load", NULL, NULL, 0, &r);
    CHECK(r.status == 200, "preload: %d", r.status);
    resp_free(&r);
    enum { N = 3 };
    task t[N];
    memset(t, 0, sizeof t);
    pthread_t th[N];
    for (int i = 0; i < N; i++) {
        /* ~0.7 s each at 512² reference on 2 threads (256² under sanitizers, so the three stay
         * well inside the server's shutdown timeout, 10 s by default); raw so "a full image" is
         * an exact size. */
        int side = g_scale > 1 ? 256 : 512;
        t[i].q = (rq){"phantom:tangent:64", side,        side,  NULL, 15.0 * i, 20, 0, 1,
                      MAT_SPHERES,          "reference", "raw", 0,    0};
        t[i].port = s.port;
        pthread_create(&th[i], NULL, task_main, &t[i]);
    }
    /* Accepted = the server counts them as jobs (health "jobs"); bounded, and the renders take
     * far longer than this wait. */
    double t0 = now_ms(), jobs = 0;
    while (now_ms() - t0 < 5000 * g_scale) {
        http_get(s.port, "/api/health", &r);
        jobs = js_numd(r.body, "jobs");
        resp_free(&r);
        if (jobs >= N) break;
        sleep_ms(10);
    }
    CHECK(jobs >= N, "health jobs reached %g, not %d, before SIGTERM", jobs, N);
    double t_term = now_ms();
    int rc = server_stop(&s, 60000 * g_scale);
    for (int i = 0; i < N; i++) {
        pthread_join(th[i], NULL);
        CHECK(t[i].r.status == 200 && image_looks_right(&t[i].q, t[i].img, t[i].n),
              "in-flight render %d across SIGTERM: %d %s, %zu bytes", i, t[i].r.status, t[i].r.err,
              t[i].n);
        task_free(&t[i]);
    }
    CHECK(rc == 0, "exit status after SIGTERM %d (-1: hung)", rc);
    printf("sigterm: exited %.0f ms after the signal\n", now_ms() - t_term);
}

/* ---- the catalog from the config, presets, histograms, load progress ---- */

/* The raw volume test_catalog's config describes: 8x6x5 i16 big endian after 12 header bytes. */
#define RAW_NX 8
#define RAW_NY 6
#define RAW_NZ 5
static int16_t raw_value(int i) {
    return (int16_t)((i * 37) % 1001 - 300);
}

static int write_text(const char *dir, const char *name, const char *text) {
    char p[600];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    return write_file(p, text, strlen(text));
}

/* Runs cohray-server with a config expected to be refused: it must exit non-zero within the
 * timeout, and what it printed must contain `want`. */
static void server_refuses(const char *config, const char *want, const char *what) {
    char exe[512], log[600];
    snprintf(exe, sizeof exe, "%s/cohray-server", g_bin);
    snprintf(log, sizeof log, "%s/refused.log", g_tmp);
    pid_t pid = fork();
    if (pid == 0) {
        int fd = open(log, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fd >= 0) dup2(fd, 1), dup2(fd, 2);
        execl(exe, exe, "--config", config, "--listen", "127.0.0.1:0", "--data-dir", g_tmp,
              (char *)NULL);
        _exit(127);
    }
    int st = 0, done = 0;
    double deadline = now_ms() + 20000 * g_scale;
    while (pid > 0 && now_ms() < deadline) {
        if (waitpid(pid, &st, WNOHANG) == pid) {
            done = 1;
            break;
        }
        sleep_ms(20);
    }
    if (pid > 0 && !done) {
        kill(pid, SIGKILL);
        waitpid(pid, &st, 0);
    }
    size_t n = 0;
    char *out = (char *)read_file(log, &n);
    CHECK(done && WIFEXITED(st) && WEXITSTATUS(st) != 0 && out && strstr(out, want),
          "%s: the server should refuse to start saying \"%s\"; exited %d, printed: %.300s", what,
          want, done && WIFEXITED(st) ? WEXITSTATUS(st) : -1, out ? out : "");
    free(out);
    unlink(log);
}

static void test_catalog(void) {
    /* The raw file, its header bytes, and the histogram the server must give for it. */
    unsigned char raw[12 + 2 * RAW_NX * RAW_NY * RAW_NZ];
    memset(raw, 0xAB, 12);
    int n = RAW_NX * RAW_NY * RAW_NZ, lo = 1 << 30, hi = -(1 << 30);
    for (int i = 0; i < n; i++) {
        int16_t v = raw_value(i);
        raw[12 + 2 * i] = (unsigned char)((uint16_t)v >> 8);
        raw[12 + 2 * i + 1] = (unsigned char)((uint16_t)v & 0xff);
        if (v < lo) lo = v;
        if (v > hi) hi = v;
    }
    char p[700], pdir[600], cfg[600];
    snprintf(p, sizeof p, "%s/scan.bin", g_tmp);
    CHECK(write_file(p, raw, sizeof raw) == 0, "writing %s", p);
    snprintf(pdir, sizeof pdir, "%s/presets", g_tmp);
    CHECK(mkdir(pdir, 0755) == 0, "mkdir %s: %s", pdir, strerror(errno));
    write_text(pdir, "b-view.json",
               "{\"name\": \"Side view\", \"volume\": \"rawvol\", \"camera\": {\"azimuth\": 90},"
               " \"materials\": [{\"range\": [0, 500], \"color\": [1, 0.5, 0.2], "
               "\"opacity\": 0.3}]}");
    write_text(pdir, "a-top.json",
               "{\"volume\": \"phantom:tangent\", \"camera\": {\"elevation\": 90},"
               " \"materials\": [{\"range\": [100, 255], \"color\": [1, 1, 1], "
               "\"extinction\": 0.1}]}");
    write_text(pdir, ".hidden.json", "not json");
    write_text(pdir, "notes.txt", "not a preset");
    snprintf(cfg, sizeof cfg, "%s/catalog.json", g_tmp);
    char text[1024];
    snprintf(text, sizeof text,
             "{\"presets_dir\": \"%s\", \"volumes\": [{\"id\": \"rawvol\", \"path\": "
             "\"scan.bin\", \"format\": \"raw\", \"dims\": [%d, %d, %d], \"type\": \"i16\", "
             "\"endian\": \"big\", \"offset\": 12, \"spacing\": [0.5, 1, 2]}]}",
             pdir, RAW_NX, RAW_NY, RAW_NZ);
    write_text(g_tmp, "catalog.json", text);

    server s;
    const char *extra[] = {"--config", cfg, NULL};
    if (server_start(&s, "catalog", "2", g_tmp, extra) == 0) {
        resp r;
        http_get(s.port, "/api/presets", &r);
        CHECK(r.status == 200 && js_valid(r.body) && js_str_is(r.body, "presets[0].id", "a-top") &&
                  js_str_is(r.body, "presets[0].name", "a-top") &&
                  js_str_is(r.body, "presets[1].id", "b-view") &&
                  js_str_is(r.body, "presets[1].name", "Side view") &&
                  js_numd(r.body, "presets[1].camera.azimuth") == 90 &&
                  js_numd(r.body, "presets[1].materials[0].opacity") == 0.3 &&
                  !js_type(r.body, "presets[2]"),
              "GET /api/presets: the two presets in name order, named, fields kept: %d %.500s",
              r.status, r.body ? r.body : r.err);
        resp_free(&r);

        http_get(s.port, "/api/volumes/rawvol", &r);
        CHECK(r.status == 200 && js_bool(r.body, "loaded") == 0 &&
                  js_type(r.body, "load_progress.bytes_read") == 'n',
              "rawvol listed, not loaded, with load_progress: %d %.300s", r.status,
              r.body ? r.body : r.err);
        resp_free(&r);

        /* Histogram: loads the volume; counts match a count made here. */
        int bins = 16;
        uint64_t want[16] = {0};
        for (int i = 0; i < n; i++) {
            double x = ((double)raw_value(i) - lo) * (bins / (double)(hi - lo));
            int b = x <= 0 ? 0 : x >= bins - 1 ? bins - 1 : (int)x;
            want[b]++;
        }
        http_get(s.port, "/api/volumes/rawvol/histogram?bins=16", &r);
        int ok = r.status == 200 && js_valid(r.body) && js_numd(r.body, "bins") == 16 &&
                 js_numd(r.body, "lo") == lo && js_numd(r.body, "hi") == hi &&
                 js_numd(r.body, "samples") == n && js_str_is(r.body, "type", "i16");
        for (int b = 0; ok && b < bins; b++) {
            char key[32];
            snprintf(key, sizeof key, "counts[%d]", b);
            ok = js_numd(r.body, key) == (double)want[b];
        }
        CHECK(ok && !js_type(r.body, "counts[16]"),
              "histogram of rawvol (16 bins over [%d, %d], counted here): %d %.600s", lo, hi,
              r.status, r.body ? r.body : r.err);
        resp_free(&r);
        http_get(s.port, "/api/volumes/rawvol/histogram", &r);
        CHECK(r.status == 200 && js_numd(r.body, "bins") == 256 && js_type(r.body, "counts[255]") &&
                  js_numd(r.body, "samples") == n,
              "histogram default 256 bins: %d %.200s", r.status, r.body ? r.body : r.err);
        resp_free(&r);
        const char *bad[] = {"bins=3", "bins=0", "bins=8192", "bins=16x", "bins=", "bins=-4"};
        for (int i = 0; i < 6; i++) {
            char path[128];
            snprintf(path, sizeof path, "/api/volumes/rawvol/histogram?%s", bad[i]);
            http_get(s.port, path, &r);
            CHECK(r.status == 400 && is_error_json(&r, "bins"), "histogram %s: %d %.200s", bad[i],
                  r.status, r.body ? r.body : r.err);
            resp_free(&r);
        }
        http_get(s.port, "/api/volumes/nosuch/histogram", &r);
        CHECK(r.status == 404 && is_error_json(&r, "volume"), "histogram of unknown: %d %.200s",
              r.status, r.body ? r.body : r.err);
        resp_free(&r);

        /* Loaded now: the description's dims and spacing, every sample byte read. */
        http_get(s.port, "/api/volumes/rawvol", &r);
        CHECK(r.status == 200 && js_bool(r.body, "loaded") == 1 &&
                  js_numd(r.body, "dims[0]") == RAW_NX && js_numd(r.body, "dims[1]") == RAW_NY &&
                  js_numd(r.body, "dims[2]") == RAW_NZ && js_numd(r.body, "spacing[0]") == 0.5 &&
                  js_numd(r.body, "spacing[1]") == 1 && js_numd(r.body, "spacing[2]") == 2 &&
                  js_numd(r.body, "range[0]") == lo && js_numd(r.body, "range[1]") == hi &&
                  js_numd(r.body, "load_progress.bytes_read") == 2 * n &&
                  js_numd(r.body, "load_progress.bytes_total") == 2 * n &&
                  js_numd(r.body, "load_progress.fraction") == 1,
              "rawvol loaded as described, progress complete: %d %.400s", r.status,
              r.body ? r.body : r.err);
        resp_free(&r);
        int rc = server_stop(&s, 30000 * g_scale);
        CHECK(rc == 0, "catalog server exit status %d", rc);
    }

    /* Configs and presets the server must refuse at start-up, naming what is wrong. */
    struct {
        const char *config, *want;
    } refuse[] = {
        {"{\"volumes\": [{\"id\": \"x\", \"path\": \"..\"}]}", "outside"},
        {"{\"volumes\": [{\"id\": \"x\", \"path\": \"link-out\", \"format\": \"raw\", "
         "\"dims\": [2, 2, 2], \"type\": \"u8\"}]}",
         "outside"},
        {"{\"volumes\": [{\"id\": \"x\", \"path\": \"nothere.raw\", \"format\": \"raw\", "
         "\"dims\": [2, 2, 2], \"type\": \"u8\"}]}",
         "nothere.raw"},
        {"{\"volumes\": [{\"id\": \"x\", \"path\": \"scan.bin\", \"format\": \"raw\", "
         "\"dims\": [2, 2, 2], \"type\": \"i16\"}]}",
         "endian"},
        {"{\"volumes\": [{\"id\": \"x\", \"path\": \"scan.bin\"}]}", "unknown format"},
        {"{\"volumes\": [{\"id\": \"../x\", \"path\": \"scan.bin\", \"format\": \"raw\", "
         "\"dims\": [2, 2, 2], \"type\": \"u8\"}]}",
         "id must be"},
    };
    snprintf(p, sizeof p, "%s/link-out", g_tmp);
    CHECK(symlink("/etc/passwd", p) == 0, "symlink %s: %s", p, strerror(errno));
    for (size_t i = 0; i < sizeof refuse / sizeof refuse[0]; i++) {
        write_text(g_tmp, "refuse.json", refuse[i].config);
        snprintf(p, sizeof p, "%s/refuse.json", g_tmp);
        server_refuses(p, refuse[i].want, refuse[i].config);
    }
    write_text(pdir, "c-broken.json", "{\"volume\": \"x\", \"camera\": {\"zoom\": -1}}");
    snprintf(text, sizeof text, "{\"presets_dir\": \"%s\"}", pdir);
    write_text(g_tmp, "refuse.json", text);
    server_refuses(p, "c-broken.json", "a preset with a bad camera");
    const char *names[] = {"a-top.json", "b-view.json", ".hidden.json", "notes.txt",
                           "c-broken.json"};
    for (int i = 0; i < 5; i++) {
        snprintf(p, sizeof p, "%s/%s", pdir, names[i]);
        unlink(p);
    }
    rmdir(pdir);
}

static void dump_logs(void) {
    for (int i = 0; i < g_nlogs; i++) {
        size_t n;
        unsigned char *d = read_file(g_logs[i], &n);
        if (!d) continue;
        size_t from = n > 3000 ? n - 3000 : 0;
        fprintf(stderr, "---- %s (last %zu bytes)\n%s\n", g_logs[i], n - from, (char *)d + from);
        free(d);
    }
}

static void rm_tmp(void) {
    DIR *d = opendir(g_tmp);
    if (!d) return;
    struct dirent *e;
    char p[600];
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) {
            snprintf(p, sizeof p, "%s/%s", g_tmp, e->d_name);
            unlink(p);
        }
    closedir(d);
    rmdir(g_tmp);
}

int main(void) {
    signal(SIGPIPE, SIG_IGN); /* a server closing early must not kill the test */
    if (getenv("COHRAY_BIN") && *getenv("COHRAY_BIN")) g_bin = getenv("COHRAY_BIN");
    if (getenv("COHRAY_SANITIZED")) g_scale = 4;
    g_http_timeout_ms *= g_scale;
    double t_start = now_ms();
    char exe[512];
    snprintf(exe, sizeof exe, "%s/cohray-server", g_bin);
    if (access(exe, X_OK) != 0) {
        CHECK(0, "%s not found (build it first)", exe);
        return CHECK_DONE();
    }
    snprintf(g_tmp, sizeof g_tmp, "/tmp/cohray-test-server-XXXXXX");
    if (!mkdtemp(g_tmp)) {
        CHECK(0, "mkdtemp: %s", strerror(errno));
        return CHECK_DONE();
    }
    /* The data dir's one file: a 16³ u8 NRRD with values 10..200 (range checked later). */
    {
        const char *h = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 16 16 16\nencoding: raw\n\n";
        buf b = {0};
        buf_add(&b, h, strlen(h));
        for (int i = 0; i < 4096; i++) {
            unsigned char v = (unsigned char)(10 + i * 7 % 191);
            buf_add(&b, &v, 1);
        }
        char p[320];
        snprintf(p, sizeof p, "%s/small.nrrd", g_tmp);
        CHECK(write_file(p, b.p, b.n) == 0, "writing %s", p);
        free(b.p);
        /* And the same placed in patient space (RAS-stored axes, an origin). */
        const char *hp =
            "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 16 16 16\n"
            "space: right-anterior-superior\nspace directions: (2,0,0) (0,2,0) (0,0,3)\n"
            "space origin: (-15,-15,10)\nencoding: raw\n\n";
        buf c = {0};
        buf_add(&c, hp, strlen(hp));
        for (int i = 0; i < 4096; i++) {
            unsigned char v = (unsigned char)(10 + i * 7 % 191);
            buf_add(&c, &v, 1);
        }
        snprintf(p, sizeof p, "%s/placed.nrrd", g_tmp);
        CHECK(write_file(p, c.p, c.n) == 0, "writing %s", p);
        free(c.p);
    }

    server s;
    /* --max-queue 64: the 32-way test must not depend on the default queue bound; --max-body
     * 4096 for the 413 test (every other body here is < 1 KB). */
    const char *extra[] = {"--max-body", "4096", "--max-queue", "64", NULL};
    if (server_start(&s, "main", "2", g_tmp, extra) == 0) {
        struct {
            const char *name;
            void (*fn)(int);
        } tests[] = {{"render routes", test_render_routes},
                     {"volume routes", test_volume_routes},
                     {"errors", test_errors},
                     {"concurrent mix", test_concurrent_mix},
                     {"single load", test_single_load},
                     {"disconnect", test_disconnect}};
        for (size_t i = 0; i < sizeof tests / sizeof tests[0]; i++) {
            double t0 = now_ms();
            int f0 = check_fail;
            tests[i].fn(s.port);
            printf("%-16s %s (%.1f s)\n", tests[i].name, check_fail > f0 ? "FAILED" : "ok",
                   (now_ms() - t0) / 1000);
        }
        int rc = server_stop(&s, 30000 * g_scale);
        CHECK(rc == 0, "main server exit status %d (-1: hung after SIGTERM)", rc);
    }
    struct {
        const char *name;
        void (*fn)(void);
    } own[] = {{"eviction", test_eviction},
               {"queue full", test_queue_full},
               {"sigterm", test_sigterm},
               {"catalog", test_catalog}};
    for (size_t i = 0; i < sizeof own / sizeof own[0]; i++) {
        double t0 = now_ms();
        int f0 = check_fail;
        own[i].fn();
        printf("%-16s %s (%.1f s)\n", own[i].name, check_fail > f0 ? "FAILED" : "ok",
               (now_ms() - t0) / 1000);
    }
    CHECK(g_responses > 0 && g_cors_missing == 0,
          "%d of %d responses lack Access-Control-Allow-Origin: * (first: %s)", g_cors_missing,
          g_responses, g_cors_first);
    printf("test_server: %.1f s\n", (now_ms() - t_start) / 1000);
    if (check_fail) dump_logs();
    rm_tmp();
    return CHECK_DONE();
}
