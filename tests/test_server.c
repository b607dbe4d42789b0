/* test_server.c - cohray-server end to end, over plain HTTP on 127.0.0.1, against the contract
 * in README "HTTP API": renders via POST and GET match cohray-render byte for byte, concurrent
 * requests match sequential ones, one load per volume however many ask at once, LRU eviction
 * that spares volumes in use, cancellation when the client leaves, 503 on a full queue, a
 * graceful SIGTERM, 4xx errors naming the field, and the volume / stats / metrics / CORS routes.
 *
 * The test starts the servers itself ($COHRAY_BIN/cohray-server, default bin/) on port 0 and
 * reads the port from the first stdout line; each server's stdout and stderr go to a log in
 * the test's temp dir, whose tail is printed when a check failed. Self-contained on purpose: a
 * small HTTP/1.1 client (tests/http_client.h, shared with bench/latency.c), a small JSON reader
 * and base64, so the test judges the server's bytes with no code shared with it. Every wait is
 * bounded; CHECK runs on the main thread only (check.h's counters are not atomic). */
#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <arpa/inet.h>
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
#include "http_client.h"

typedef hc_resp resp;
typedef hc_buf buf;

/* ---- clock, buffers, files ------------------------------------------------------------- */

static double g_scale = 1.0; /* timeouts grow under sanitizers (COHRAY_SANITIZED) */
static const char *g_bin = "bin";
static char g_tmp[256];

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
    while ((r = fread(tmp, 1, sizeof tmp, f)) > 0) hc_buf_add(&b, tmp, r);
    fclose(f);
    if (!b.p) hc_buf_add(&b, "", 0);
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

/* Every response must carry Access-Control-Allow-Origin: * (README); counted from any thread,
 * checked once at the end on the main thread. */
static pthread_mutex_t g_cors_mu = PTHREAD_MUTEX_INITIALIZER;
static int g_cors_missing, g_responses;
static char g_cors_first[256];

static double g_http_timeout_ms = 90000;

/* One exchange on its own connection. extra: more header lines ("Name: v\r\n..."); with a
 * Transfer-Encoding header among them the body is sent as given (the caller framed it). */
static int http_ex(int port, const char *method, const char *path, const char *extra,
                   const void *body, size_t blen, resp *r) {
    hc_exchange(port, method, path, extra, body, blen, r, g_http_timeout_ms);
    if (r->status) {
        char v[64];
        pthread_mutex_lock(&g_cors_mu);
        g_responses++;
        if (!hc_header(r, "Access-Control-Allow-Origin", v, sizeof v) || strcmp(v, "*")) {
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

typedef hc_server server;

/* Server logs to print when something failed. */
static char g_logs[8][320];
static int g_nlogs;

/* Starts cohray-server with the common flags and `extra` (NULL-terminated). Returns 0 with
 * s->port, or -1 (a failed check names why). */
static int server_start(server *s, const char *name, const char *threads, const char *data_dir,
                        const char *const *extra) {
    char path[512], log[320], err[256] = "";
    snprintf(path, sizeof path, "%s/cohray-server", g_bin);
    snprintf(log, sizeof log, "%s/server-%s.log", g_tmp, name);
    if (g_nlogs < 8) snprintf(g_logs[g_nlogs++], sizeof g_logs[0], "%s", log);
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
    /* Renders here are slow under sanitizers on a busy machine: no deadline unless a test sets
     * its own (a later flag wins). */
    argv[a++] = "--max-render-s";
    argv[a++] = "3600";
    for (int i = 0; extra && extra[i] && a < 47; i++) argv[a++] = extra[i];
    argv[a] = NULL;
    int rc = hc_server_start(s, argv, log, 20000 * g_scale, err);
    CHECK(rc == 0, "server %s: %s", name, err);
    return rc;
}

/* SIGTERM, then waits up to timeout_ms. Returns the exit status (128 + signal when killed by
 * one), or -1 when it hung (then SIGKILL). */
static int server_stop(server *s, double timeout_ms) {
    return hc_server_stop(s, timeout_ms);
}

/* Server logs to print when something failed. */
static char g_logs[8][320];
static int g_nlogs;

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
    double deadline = hc_now_ms() + 120000 * g_scale;
    int st;
    for (;;) {
        if (waitpid(pid, &st, WNOHANG) == pid) return WIFEXITED(st) ? WEXITSTATUS(st) : 128;
        if (hc_now_ms() > deadline) {
            kill(pid, SIGKILL);
            waitpid(pid, &st, 0);
            return -1;
        }
        hc_sleep_ms(10);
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
    hc_resp_free(&r);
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
    hc_resp_free(&t->r);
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
    CHECK(hc_header(&r, "Content-Type", v, sizeof v) && !strncmp(v, "application/octet-stream", 24),
          "raw Content-Type \"%s\"", hc_header(&r, "Content-Type", v, sizeof v) ? v : "(none)");
    CHECK(cli && n == cn && !memcmp(img, cli, n),
          "POST raw differs from cohray-render (%zu vs %zu bytes)", n, cn);
    int hs = hc_header(&r, "X-Cohray-Stats", v, sizeof v);
    CHECK(hs && strstr(v, "\"rays\"") && js_valid(v), "X-Cohray-Stats \"%.300s\"",
          hs ? v : "(none)");
    CHECK(js_numd(v, "rays") == q.w * q.h, "X-Cohray-Stats rays %g", js_numd(v, "rays"));
    const char *miss = hs ? missing_stat(v) : "all";
    CHECK(!miss, "X-Cohray-Stats lacks %s", miss);
    CHECK(hc_header(&r, "Access-Control-Expose-Headers", v, sizeof v) &&
              strcasestr(v, "X-Cohray-Stats"),
          "Access-Control-Expose-Headers missing X-Cohray-Stats");
    free(img);
    hc_resp_free(&r);

    /* GET raw, materials in the compact form: identical bytes again (tolerance 0). */
    st = render(port, &q, 1, &r, &img, &n);
    CHECK(st == 200, "GET raw: %d %s %.300s", st, r.err, r.body ? r.body : "");
    CHECK(cli && n == cn && !memcmp(img, cli, n),
          "GET raw differs from cohray-render (%zu vs %zu bytes)", n, cn);
    free(img);
    hc_resp_free(&r);

    /* response "json", both routes: the base64 image decodes to the CLI's bytes (tolerance 0). */
    q.json = 1;
    for (int via_get = 0; via_get < 2; via_get++) {
        st = render(port, &q, via_get, &r, &img, &n);
        const char *how = via_get ? "GET" : "POST";
        CHECK(st == 200 && js_valid(r.body), "%s json: %d %s %.300s", how, st, r.err,
              r.body ? r.body : "");
        CHECK(hc_header(&r, "Content-Type", v, sizeof v) && !strncmp(v, "application/json", 16),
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
        hc_resp_free(&r);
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
        CHECK(hc_header(&ra, "Content-Type", v, sizeof v) && !strcmp(v, mimes[f]),
              "%s Content-Type \"%s\"", fmts[f], v);
        free(a);
        free(b);
        hc_resp_free(&ra);
        hc_resp_free(&rb);
    }
    q.format = "exr";
    st = render(port, &q, 0, &r, &img, &n);
    CHECK(st == 200 && image_looks_right(&q, img, n), "POST exr: %d, %zu bytes", st, n);
    CHECK(hc_header(&r, "Content-Type", v, sizeof v) && !strcmp(v, "image/x-exr"),
          "exr Content-Type \"%s\"", v);
    free(img);
    hc_resp_free(&r);
}

/* The volume routes, health, stats, metrics, CORS preflight. */
/* POST /api/volumes/{id}/render (the route a balancer hashes on): the same image bytes as POST
 * /api/render with the volume in the body; the path supplies the volume when the body has none;
 * a body naming another volume is a 400 naming "volume"; other methods are 405. */
static void test_id_route(int port) {
    static const char body[] = "\"width\": 24, \"height\": 16, \"materials\": [{\"range\": "
                               "[30, 255], \"color\": [1, 0.5, 0.2], \"extinction\": 0.05}]";
    char with[512], without[512], other[512];
    snprintf(with, sizeof with, "{\"volume\": \"phantom:ml:32\", %s}", body);
    snprintf(without, sizeof without, "{%s}", body);
    snprintf(other, sizeof other, "{\"volume\": \"phantom:tangent:32\", %s}", body);
    resp a, b, c, d, e;
    http_post(port, "/api/render", with, &a);
    http_post(port, "/api/volumes/phantom:ml:32/render", without, &b);
    http_post(port, "/api/volumes/phantom%3Aml%3A32/render", with, &c);
    CHECK(
        a.status == 200 && b.status == 200 && c.status == 200 && a.len == b.len && a.len == c.len &&
            memcmp(a.body, b.body, a.len) == 0 && memcmp(a.body, c.body, a.len) == 0,
        "id route: %d %d %d, %zu %zu %zu bytes", a.status, b.status, c.status, a.len, b.len, c.len);
    char st[4096] = "";
    CHECK(hc_header(&b, "X-Cohray-Stats", st, sizeof st), "id route: no X-Cohray-Stats header");
    http_post(port, "/api/volumes/phantom:ml:32/render", other, &d);
    CHECK(d.status == 400 && is_error_json(&d, "volume"), "id route, other volume: %d %.200s",
          d.status, d.body ? d.body : d.err);
    http_ex(port, "GET", "/api/volumes/phantom:ml:32/render", NULL, NULL, 0, &e);
    CHECK(e.status == 405 && is_error_json(&e, NULL), "GET on the id route: %d", e.status);
    hc_resp_free(&a);
    hc_resp_free(&b);
    hc_resp_free(&c);
    hc_resp_free(&d);
    hc_resp_free(&e);
}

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
    hc_resp_free(&r);

    /* The test's own NRRD: unloaded (dims null), then loaded with its dims and value range. */
    http_get(port, "/api/volumes/small", &r);
    CHECK(r.status == 200 && js_str_is(r.body, "id", "small") && js_bool(r.body, "loaded") == 0 &&
              js_type(r.body, "dims") == 'z',
          "GET /api/volumes/small: %d %.300s", r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);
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
    hc_resp_free(&r);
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
    hc_resp_free(&r);
    /* Rendered from a named view; its stats carry the placement. A named view of a volume
     * without patient axes is a 400 saying so. */
    static const char vfmt[] = "{\"volume\": \"%s\", \"width\": 16, \"height\": 16, "
                               "\"camera\": {\"view\": \"left\"}, \"materials\": [{\"range\": "
                               "[50, 255], \"color\": [1, 1, 1], \"extinction\": 0.1}]}";
    char vb[512];
    snprintf(vb, sizeof vb, vfmt, "placed");
    http_ex(port, "POST", "/api/render", "Content-Type: application/json\r\n", vb, strlen(vb), &r);
    char stats[4096] = "";
    CHECK(r.status == 200 && hc_header(&r, "X-Cohray-Stats", stats, sizeof stats) &&
              js_str_is(stats, "volume.orientation.axes", "RAS") &&
              js_type(stats, "volume.warnings") == 'a',
          "render placed, view left: %d %.300s", r.status, stats);
    hc_resp_free(&r);
    snprintf(vb, sizeof vb, vfmt, "small");
    http_ex(port, "POST", "/api/render", "Content-Type: application/json\r\n", vb, strlen(vb), &r);
    CHECK(r.status == 400 && r.body && strstr(r.body, "camera.view") &&
              strstr(r.body, "patient orientation"),
          "view on an unplaced volume: %d %.300s", r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_get(port, "/api/volumes", &r);
    const char *e = js_find_id(r.body, "volumes", "small");
    CHECK(e && js_bool(e, "loaded") == 1, "/api/volumes: small not loaded after load");
    hc_resp_free(&r);
    http_ex(port, "DELETE", "/api/volumes/small", NULL, NULL, 0, &r);
    CHECK(r.status == 200, "DELETE /api/volumes/small: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_get(port, "/api/volumes/small", &r);
    CHECK(r.status == 200 && js_bool(r.body, "loaded") == 0, "small after DELETE: %d %.200s",
          r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);
    /* 404: not loaded, and unknown. */
    http_ex(port, "DELETE", "/api/volumes/small", NULL, NULL, 0, &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "DELETE not loaded: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_ex(port, "DELETE", "/api/volumes/nosuch", NULL, NULL, 0, &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "DELETE unknown: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_get(port, "/api/volumes/nosuch", &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "GET unknown volume: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);

    http_get(port, "/api/health", &r);
    CHECK(r.status == 200 && js_str_is(r.body, "status", "ok") &&
              js_type(r.body, "uptime_s") == 'n' && js_numd(r.body, "threads") == 2 &&
              js_type(r.body, "jobs") == 'n',
          "GET /api/health: %d %.200s", r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);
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
    hc_resp_free(&r);
    const char *opts[] = {"/api/render", "/api/volumes/phantom:ml", "/anything"};
    for (int i = 0; i < 3; i++) {
        http_ex(port, "OPTIONS", opts[i],
                "Origin: http://example.org\r\nAccess-Control-Request-Method: POST\r\n", NULL, 0,
                &r);
        char v[64];
        CHECK(r.status == 204 && hc_header(&r, "Access-Control-Allow-Origin", v, sizeof v) &&
                  !strcmp(v, "*"),
              "OPTIONS %s: %d %s", opts[i], r.status, r.err);
        hc_resp_free(&r);
    }
}

/* Every malformed request: its 4xx and the field named; the server keeps serving. */
/* GET /api/volumes/{id}/slice on small.nrrd (16³ u8, sample n = 10 + 7n mod 191): raw values
 * against a trilinear evaluation made here, the PNG's header, and 4xx errors naming the field. */
static double small_sample(int i, int j, int k) {
    int n = (k * 16 + j) * 16 + i;
    return 10 + n * 7 % 191;
}

static double small_trilinear(double x, double y, double z) {
    double p[3] = {x, y, z}, f[3];
    int c[3];
    for (int a = 0; a < 3; a++) {
        c[a] = p[a] >= 15 ? 14 : (int)p[a];
        f[a] = p[a] - c[a];
    }
    double s = 0;
    for (int d = 0; d < 8; d++) {
        int dx = d & 1, dy = d >> 1 & 1, dz = d >> 2;
        s += (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]) *
             small_sample(c[0] + dx, c[1] + dy, c[2] + dz);
    }
    return s;
}

static uint32_t be32(const unsigned char *p) {
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}

static void test_slice_route(int port) {
    resp r;
    char v[512];
    /* axis y at 3.25: columns along x (16 samples on 21 pixels), rows along z (on 11). */
    http_get(port, "/api/volumes/small/slice?axis=y&index=3.25&width=21&height=11&format=raw", &r);
    int ok = r.status == 200 && r.len == 21 * 11 * 4;
    CHECK(ok, "raw slice: %d, %zu bytes (want 924) %.200s", r.status, r.len,
          r.body ? r.body : r.err);
    double worst = 0;
    if (ok) {
        for (int row = 0; row < 11; row++)
            for (int col = 0; col < 21; col++) {
                const unsigned char *b = (const unsigned char *)r.body + 4 * (row * 21 + col);
                uint32_t u = (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 |
                             (uint32_t)b[3] << 24;
                float f;
                memcpy(&f, &u, 4);
                double want = small_trilinear(col * 15.0 / 20, 3.25, row * 15.0 / 10);
                if (fabs(f - want) > worst) worst = fabs(f - want);
            }
    }
    /* Tolerance 1e-4: float32 output of values below 256 (an ulp is 2^-16 there). */
    CHECK(ok && worst <= 1e-4, "raw slice vs trilinear here: worst error %g (tol 1e-4)", worst);
    CHECK(hc_header(&r, "X-Cohray-Slice", v, sizeof v) && js_valid(v) &&
              js_str_is(v, "axis", "y") && js_numd(v, "index") == 3.25 &&
              js_numd(v, "width") == 21 && js_numd(v, "height") == 11 && js_str_is(v, "u", "x") &&
              js_str_is(v, "v", "z"),
          "X-Cohray-Slice: %s", v);
    CHECK(hc_header(&r, "Access-Control-Expose-Headers", v, sizeof v) &&
              strcasestr(v, "X-Cohray-Slice"),
          "X-Cohray-Slice exposed to pages: %s", v);
    hc_resp_free(&r);

    /* PNG, defaults: 16x16 (unit spacing), the middle slice, one grey channel, 8 bits. */
    http_get(port, "/api/volumes/small/slice?axis=z&window=100&level=60", &r);
    const unsigned char *p = (const unsigned char *)r.body;
    CHECK(r.status == 200 && r.len > 33 && !memcmp(p, "\x89PNG\r\n\x1a\n", 8) &&
              !memcmp(p + 12, "IHDR", 4) && be32(p + 16) == 16 && be32(p + 20) == 16 &&
              p[24] == 8 && p[25] == 0,
          "PNG slice: %d, %zu bytes, a 16x16 8-bit grey PNG", r.status, r.len);
    CHECK(hc_header(&r, "Content-Type", v, sizeof v) && !strcmp(v, "image/png"),
          "PNG slice type %s", v);
    CHECK(hc_header(&r, "X-Cohray-Slice", v, sizeof v) && js_numd(v, "index") == 7.5 &&
              js_numd(v, "window") == 100 && js_numd(v, "level") == 60,
          "PNG slice header (middle index 7.5, window 100, level 60): %s", v);
    hc_resp_free(&r);

    static const struct {
        const char *q;
        int status;
        const char *field;
    } bad[] = {{"small/slice?axis=z&index=15.5", 400, "index"},
               {"small/slice?axis=x&index=-1", 400, "index"},
               {"small/slice?index=3", 400, "axis"},
               {"small/slice?axis=q", 400, "axis"},
               {"small/slice?axis=z&width=abc", 400, "width"},
               {"small/slice?axis=z&height=5000", 400, "height"},
               {"small/slice?axis=z&window=0", 400, "window"},
               {"small/slice?axis=z&format=exr", 400, "format"},
               {"small/slice?axis=z&bogus=1", 400, "bogus"},
               {"nosuch/slice?axis=z", 404, "volume"}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char path[200];
        snprintf(path, sizeof path, "/api/volumes/%s", bad[i].q);
        http_get(port, path, &r);
        CHECK(r.status == bad[i].status && is_error_json(&r, bad[i].field),
              "%s: want %d naming %s, got %d %.200s", path, bad[i].status, bad[i].field, r.status,
              r.body ? r.body : r.err);
        hc_resp_free(&r);
    }
}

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
        hc_resp_free(&r);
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
    hc_resp_free(&r);
    buf ch = {0};
    for (int i = 0; i < 8; i++) {
        char line[16];
        int ll = snprintf(line, sizeof line, "400\r\n");
        hc_buf_add(&ch, line, (size_t)ll);
        hc_buf_add(&ch, big + i * 1024, 1024);
        hc_buf_add(&ch, "\r\n", 2);
    }
    hc_buf_add(&ch, "0\r\n\r\n", 5);
    http_ex(port, "POST", "/api/render",
            "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n", ch.p, ch.n, &r);
    CHECK(r.status == 413 && is_error_json(&r, NULL), "8 KB chunked body: %d %s %.200s", r.status,
          r.err, r.body ? r.body : "");
    hc_resp_free(&r);
    free(ch.p);
    free(big);

    /* Routes and methods. */
    http_get(port, "/api/nosuchroute", &r);
    CHECK(r.status == 404 && is_error_json(&r, NULL), "unknown route: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_ex(port, "PUT", "/api/render", NULL, ok, strlen(ok), &r);
    CHECK(r.status == 405 && is_error_json(&r, NULL), "PUT /api/render: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_ex(port, "POST", "/api/health", NULL, "{}", 2, &r);
    CHECK(r.status == 405 && is_error_json(&r, NULL), "POST /api/health: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);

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
        hc_resp_free(&r);
    }
    http_get(port, "/api/render?volume=phantom:tangent:64&width=32&height=32&materials=30,100,1",
             &r);
    char *f = js_strdup(r.body, "field");
    CHECK(r.status == 400 && f && !strncmp(f, "materials", 9),
          "GET short materials: %d field \"%s\"", r.status, f ? f : "");
    free(f);
    hc_resp_free(&r);
    http_get(port, "/api/render?volume=phantom:tangent:64&width=32&height=32", &r);
    CHECK(r.status == 400 && is_error_json(&r, "materials"), "GET without materials: %d %.200s",
          r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);

    http_get(port, "/api/health", &r);
    CHECK(r.status == 200, "health after the malformed requests: %d %s", r.status, r.err);
    hc_resp_free(&r);
#undef CASE
#undef SUBST
}

/* A client evicting the mix's volumes in a loop; st[] counts its answers (st[0]: other). */
typedef struct evictor {
    int port;
    volatile int stop;
    int st[512];
} evictor;

static void *evict_main(void *arg) {
    evictor *e = arg;
    static const char *const paths[] = {"/api/volumes/phantom:tangent:64",
                                        "/api/volumes/phantom:nested:64",
                                        "/api/volumes/phantom:ml:48", "/api/volumes/small"};
    for (int i = 0; !__atomic_load_n(&e->stop, __ATOMIC_SEQ_CST) && i < 100000; i++) {
        resp r;
        http_ex(e->port, "DELETE", paths[i % 4], NULL, NULL, 0, &r);
        int s = r.status;
        e->st[s == 200 || s == 404 || s == 409 ? s : 0]++;
        hc_resp_free(&r);
    }
    return NULL;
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
        hc_resp_free(&r);
    }
    CHECK(seq_ok, "sequential mix");
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, N);
    pthread_t th[N];
    for (int i = 0; i < N; i++) {
        t[i].start = &bar;
        pthread_create(&th[i], NULL, task_main, &t[i]);
    }
    /* Meanwhile another client keeps evicting the volumes being rendered from: in use they
     * answer 409, and no render may fail or change for it. */
    evictor ev = {port, 0, {0}};
    pthread_t evt;
    pthread_create(&evt, NULL, evict_main, &ev);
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
    __atomic_store_n(&ev.stop, 1, __ATOMIC_SEQ_CST);
    pthread_join(evt, NULL);
    CHECK(ev.st[0] == 0 && ev.st[409] > 0,
          "evictions during the mix: %d x 409, %d x 200, %d x 404, "
          "%d other",
          ev.st[409], ev.st[200], ev.st[404], ev.st[0]);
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
    double deadline = hc_now_ms() + 5000;
    int fd = hc_tcp_connect(port, deadline, err, sizeof err);
    CHECK(fd >= 0, "connect: %s", err);
    if (fd < 0) return;
    int hl = snprintf(
        head, sizeof head,
        "POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        "Content-Length: %zu\r\n\r\n",
        strlen(json));
    hc_send_all(fd, head, (size_t)hl, deadline);
    hc_send_all(fd, json, strlen(json), deadline);
    hc_sleep_ms(100);
    double t_close = hc_now_ms();
    close(fd);
    double c1 = c0, k1 = k0;
    char *s1 = NULL;
    while (hc_now_ms() - t_close < 20000 * g_scale) {
        free(s1);
        s1 = get_stats(port);
        if (!s1) break;
        c1 = js_numd(s1, "renders.cancelled");
        k1 = js_numd(s1, "tiles.skipped");
        if (c1 > c0 && k1 > k0) break;
        hc_sleep_ms(100);
    }
    CHECK(c0 >= 0 && c1 > c0 && k1 > k0,
          "after a disconnect: renders.cancelled %g -> %g, tiles.skipped %g -> %g: %.400s", c0, c1,
          k0, k1, s1 ? s1 : "");
    printf("disconnect: cancelled within %.0f ms of the close, %g tiles skipped\n",
           hc_now_ms() - t_close, k1 - k0);
    free(s1);
    resp r;
    http_get(port, "/api/health", &r);
    CHECK(r.status == 200, "health after a disconnect: %d %s", r.status, r.err);
    hc_resp_free(&r);
}

/* Is volume id loaded (1), not (0), or missing (-1), per GET /api/volumes; refs into *refs. */
static int vol_loaded(int port, const char *id, double *refs) {
    resp r;
    http_get(port, "/api/volumes", &r);
    const char *e = r.status == 200 ? js_find_id(r.body, "volumes", id) : NULL;
    int l = e ? js_bool(e, "loaded") : -1;
    if (refs) *refs = e ? js_numd(e, "refs") : -1;
    hc_resp_free(&r);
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
    hc_resp_free(&r);
    st = render(s.port, &qb, 0, &r, &img, &n);
    CHECK(st == 200, "render B: %d %.200s", st, r.body ? r.body : r.err);
    free(img);
    hc_resp_free(&r);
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
    double refs = 0, t0 = hc_now_ms();
    int held = 0;
    while (hc_now_ms() - t0 < 20000 * g_scale && !__atomic_load_n(&slow.done, __ATOMIC_SEQ_CST)) {
        if (vol_loaded(s.port, A, &refs) == 1 && refs >= 1) {
            held = 1;
            break;
        }
        hc_sleep_ms(20);
    }
    CHECK(held, "A never showed loaded with a reference during its render (refs %g)", refs);
    http_ex(s.port, "DELETE", "/api/volumes/phantom:ml:96", NULL, NULL, 0, &r);
    CHECK(r.status == 409 && is_error_json(&r, NULL), "DELETE of A in use: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    /* The budget holds for volumes in use too: B cannot be loaded next to A now, so it is
     * refused with 503 and Retry-After (try again), and A stays. */
    st = render(s.port, &qb, 0, &r, &img, &n);
    char ra[32] = "";
    CHECK(st == 503 && hc_header(&r, "Retry-After", ra, sizeof ra) && is_error_json(&r, "") &&
              strstr(r.body, "cache is full"),
          "render B while A is in use: want 503 (cache full), got %d %.200s", st,
          r.body ? r.body : r.err);
    free(img);
    hc_resp_free(&r);
    int still_running = !__atomic_load_n(&slow.done, __ATOMIC_SEQ_CST);
    int a_loaded = vol_loaded(s.port, A, &refs);
    CHECK(still_running,
          "the slow render of A ended before B was asked for: the in-use check proves nothing");
    CHECK(a_loaded == 1 || !still_running, "A evicted while its render runs (refs %g)", refs);
    pthread_join(th, NULL);
    CHECK(slow.r.status == 200 && image_looks_right(&slow.q, slow.img, slow.n),
          "slow render of A: %d %s %.200s", slow.r.status, slow.r.err,
          slow.r.body ? slow.r.body : "");
    /* A released: B now loads, evicting it. */
    st = render(s.port, &qb, 0, &r, &img, &n);
    CHECK(st == 200, "render B once A is released: %d %.200s", st, r.body ? r.body : r.err);
    free(img);
    hc_resp_free(&r);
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
    hc_resp_free(&r);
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
            good503 += hc_header(&t[i].r, "Retry-After", v, sizeof v) && atoi(v) >= 1 &&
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
    hc_resp_free(&r);
    rq q = {"phantom:tangent:64", 32, 32, NULL, 0, 0, 0, 1, MAT_SPHERES, NULL, "png", 0, 0};
    unsigned char *img;
    size_t n;
    int st = render(s.port, &q, 0, &r, &img, &n);
    CHECK(st == 200, "render after 503s: %d", st);
    free(img);
    hc_resp_free(&r);
    int rc = server_stop(&s, 30000 * g_scale);
    CHECK(rc == 0, "queue server exit status %d", rc);
}

/* SIGTERM with renders in flight: they complete (raw, exactly W·H·16 bytes), then the process
 * exits 0. */
static int write_text(const char *dir, const char *name, const char *text);

static void test_sigterm(void) {
    /* A shutdown timeout far beyond the renders' time, however busy the machine (sanitizers,
     * other work): what is tested is that renders in flight finish, not how fast. */
    char cfg[600];
    snprintf(cfg, sizeof cfg, "%s/long-stop.json", g_tmp);
    write_text(g_tmp, "long-stop.json", "{\"shutdown_timeout_s\": 300}");
    server s;
    const char *extra[] = {"--config", cfg, NULL};
    if (server_start(&s, "sigterm", "2", g_tmp, extra) != 0) return;
    resp r;
    http_ex(s.port, "POST", "/api/volumes/phantom:tangent:64/load", NULL, NULL, 0, &r);
    CHECK(r.status == 200, "preload: %d", r.status);
    hc_resp_free(&r);
    enum { N = 3 };
    task t[N];
    memset(t, 0, sizeof t);
    pthread_t th[N];
    for (int i = 0; i < N; i++) {
        /* ~0.2 s each at 256² reference on 2 idle threads, so the three stay well inside the
         * server's shutdown timeout (10 s by default) even on a machine busy with other work;
         * raw so "a full image" is an exact size. */
        int side = 256;
        t[i].q = (rq){"phantom:tangent:64", side,        side,  NULL, 15.0 * i, 20, 0, 1,
                      MAT_SPHERES,          "reference", "raw", 0,    0};
        t[i].port = s.port;
        pthread_create(&th[i], NULL, task_main, &t[i]);
    }
    /* Accepted = the server counts them as jobs (health "jobs"); bounded, and the renders take
     * far longer than this wait. */
    double t0 = hc_now_ms(), jobs = 0;
    while (hc_now_ms() - t0 < 5000 * g_scale) {
        http_get(s.port, "/api/health", &r);
        jobs = js_numd(r.body, "jobs");
        hc_resp_free(&r);
        if (jobs >= N) break;
        hc_sleep_ms(10);
    }
    CHECK(jobs >= N, "health jobs reached %g, not %d, before SIGTERM", jobs, N);
    double t_term = hc_now_ms();
    int rc = server_stop(&s, 60000 * g_scale);
    for (int i = 0; i < N; i++) {
        pthread_join(th[i], NULL);
        CHECK(t[i].r.status == 200 && image_looks_right(&t[i].q, t[i].img, t[i].n),
              "in-flight render %d across SIGTERM: %d %s, %zu bytes", i, t[i].r.status, t[i].r.err,
              t[i].n);
        task_free(&t[i]);
    }
    CHECK(rc == 0, "exit status after SIGTERM %d (-1: hung)", rc);
    printf("sigterm: exited %.0f ms after the signal\n", hc_now_ms() - t_term);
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
    char p[4096];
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
    double deadline = hc_now_ms() + 20000 * g_scale;
    while (pid > 0 && hc_now_ms() < deadline) {
        if (waitpid(pid, &st, WNOHANG) == pid) {
            done = 1;
            break;
        }
        hc_sleep_ms(20);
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
        hc_resp_free(&r);

        http_get(s.port, "/api/volumes/rawvol", &r);
        CHECK(r.status == 200 && js_bool(r.body, "loaded") == 0 &&
                  js_type(r.body, "load_progress.bytes_read") == 'n',
              "rawvol listed, not loaded, with load_progress: %d %.300s", r.status,
              r.body ? r.body : r.err);
        hc_resp_free(&r);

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
        hc_resp_free(&r);
        http_get(s.port, "/api/volumes/rawvol/histogram", &r);
        CHECK(r.status == 200 && js_numd(r.body, "bins") == 256 && js_type(r.body, "counts[255]") &&
                  js_numd(r.body, "samples") == n,
              "histogram default 256 bins: %d %.200s", r.status, r.body ? r.body : r.err);
        hc_resp_free(&r);
        const char *bad[] = {"bins=3", "bins=0", "bins=8192", "bins=16x", "bins=", "bins=-4"};
        for (int i = 0; i < 6; i++) {
            char path[128];
            snprintf(path, sizeof path, "/api/volumes/rawvol/histogram?%s", bad[i]);
            http_get(s.port, path, &r);
            CHECK(r.status == 400 && is_error_json(&r, "bins"), "histogram %s: %d %.200s", bad[i],
                  r.status, r.body ? r.body : r.err);
            hc_resp_free(&r);
        }
        http_get(s.port, "/api/volumes/nosuch/histogram", &r);
        CHECK(r.status == 404 && is_error_json(&r, "volume"), "histogram of unknown: %d %.200s",
              r.status, r.body ? r.body : r.err);
        hc_resp_free(&r);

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
        hc_resp_free(&r);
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

/* ---- hostile clients, limits and faults (issue: the server under hostile load) ---- */

/* A raw connection from source address `src` (NULL: any) to 127.0.0.1:port; -1 on failure. */
static int tcp_connect_from(int port, const char *src, double deadline) {
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd < 0) return -1;
    if (src) {
        struct sockaddr_in b = {0};
        b.sin_family = AF_INET;
        inet_pton(AF_INET, src, &b.sin_addr);
        if (bind(fd, (struct sockaddr *)&b, sizeof b) != 0) {
            close(fd);
            return -1;
        }
    }
    struct sockaddr_in a = {0};
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, (struct sockaddr *)&a, sizeof a) != 0 && errno != EINPROGRESS) {
        close(fd);
        return -1;
    }
    if (hc_wait_fd(fd, POLLOUT, deadline) != 1) {
        close(fd);
        return -1;
    }
    return fd;
}

/* Waits until the server closes fd (reads and drops what comes). Returns ms until the end of
 * stream or reset, or -1 when it stayed open until the deadline. */
static double wait_closed(int fd, double deadline) {
    double t0 = hc_now_ms();
    char b[65536];
    while (hc_now_ms() < deadline) {
        if (hc_wait_fd(fd, POLLIN, deadline) != 1) break;
        ssize_t k = recv(fd, b, sizeof b, 0);
        if (k == 0 || (k < 0 && errno != EAGAIN && errno != EINTR)) return hc_now_ms() - t0;
    }
    return -1;
}

/* Sends a request head (and body) on a fresh connection without reading: returns the fd. */
static int send_request(int port, const char *method, const char *path, const char *extra,
                        const char *body) {
    char err[160], head[2048];
    double deadline = hc_now_ms() + 5000 * g_scale;
    int fd = hc_tcp_connect(port, deadline, err, sizeof err);
    if (fd < 0) return -1;
    size_t bl = body ? strlen(body) : 0;
    int hl = snprintf(head, sizeof head,
                      "%s %s HTTP/1.1\r\nHost: 127.0.0.1:%d\r\n%sContent-Length: %zu\r\n\r\n",
                      method, path, port, extra ? extra : "", bl);
    if (hc_send_all(fd, head, (size_t)hl, deadline) ||
        (bl && hc_send_all(fd, body, bl, deadline))) {
        close(fd);
        return -1;
    }
    return fd;
}

static double stat_of(int port, const char *path) {
    char *s = get_stats(port);
    double v = js_numd(s, path);
    free(s);
    return v;
}

/* The worst request the server accepts: 8192² at the smallest fixed step phantom:tangent
 * allows (RC_MAX_STEPS per ray), materials no ray terminates early in: minutes of work. */
static const char *WORST_JSON =
    "{\"volume\":\"phantom:tangent\",\"width\":8192,\"height\":8192,\"algorithm\":\"fixed\","
    "\"step\":0.0017,\"materials\":[{\"range\":[254,255],\"color\":[1,1,1],"
    "\"extinction\":0.0001}]}";

/* Deadlines, cancellation inside a tile, fairness next to the worst request, frame memory. */
static void test_limits(void) {
    server s;
    const char *extra[] = {"--frame-budget-mib", "1400", "--max-render-s", "30", NULL};
    if (server_start(&s, "limits", "2", g_tmp, extra) != 0) return;
    resp r;
    unsigned char *img;
    size_t n;
    rq small = {"phantom:tangent", 128, 128, NULL, 30, 20, 0, 1, MAT_SPHERES, NULL, "png", 0, 0};
    int st = render(s.port, &small, 0, &r, &img, &n); /* loads the volume */
    CHECK(st == 200, "small render: %d", st);
    free(img);
    hc_resp_free(&r);
    double usual = 1e9;
    for (int i = 0; i < 5; i++) {
        render(s.port, &small, 0, &r, &img, &n);
        if (r.ms < usual) usual = r.ms;
        free(img);
        hc_resp_free(&r);
    }

    /* timeout_ms: a render past it stops and answers 504 with the stats so far. */
    const char *slow = "{\"volume\":\"phantom:tangent\",\"width\":1024,\"height\":1024,"
                       "\"algorithm\":\"reference\",\"timeout_ms\":200,\"materials\":"
                       "[{\"range\":[30,100],\"color\":[1,1,1],\"extinction\":0.02}]}";
    http_post(s.port, "/api/render", slow, &r);
    CHECK(r.status == 504 && is_error_json(&r, "timeout_ms") &&
              js_type(r.body, "stats.rays") == 'n' &&
              js_numd(r.body, "stats.rays") < 1024.0 * 1024 &&
              js_numd(r.body, "stats.tiles.count") > 0,
          "timeout_ms 200: want 504 with partial stats, got %d %.300s", r.status,
          r.body ? r.body : r.err);
    printf("limits: timeout_ms 200 answered 504 after %.0f ms (%g of %d rays)\n", r.ms,
           js_numd(r.body, "stats.rays"), 1024 * 1024);
    hc_resp_free(&r);
    http_post(s.port, "/api/render",
              "{\"volume\":\"phantom:tangent\",\"width\":8,\"height\":8,\"timeout_ms\":0,"
              "\"materials\":[{\"range\":[30,100],\"color\":[1,1,1],\"extinction\":0.02}]}",
              &r);
    CHECK(r.status == 400 && is_error_json(&r, "timeout_ms"), "timeout_ms 0: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);

    /* Frame memory: 1400 MiB holds one 8192² PNG (1 GiB of floats and its PNG) but not two;
     * 8192² raw as JSON (frame, raw, base64, body: ~4.7 GiB) can never fit. */
    http_post(s.port, "/api/render",
              "{\"volume\":\"phantom:tangent\",\"width\":8192,\"height\":8192,\"format\":\"raw\","
              "\"response\":\"json\",\"materials\":[{\"range\":[30,100],\"color\":[1,1,1],"
              "\"extinction\":0.02}]}",
              &r);
    CHECK(r.status == 413 && is_error_json(&r, "width") && strstr(r.body, "MiB"),
          "8192² raw json over the frame budget: want 413 naming width, got %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);

    /* The worst request in flight: small renders still get their turn (one worker is kept
     * for the others), a second 8192² is refused for memory, and closing its connection
     * stops it inside its current tile. */
    int big = send_request(s.port, "POST", "/api/render", "Content-Type: application/json\r\n",
                           WORST_JSON);
    CHECK(big >= 0, "sending the worst request");
    double t0 = hc_now_ms(), jobs = 0;
    while (hc_now_ms() - t0 < 5000 * g_scale) {
        http_get(s.port, "/api/health", &r);
        jobs = js_numd(r.body, "jobs");
        hc_resp_free(&r);
        if (jobs >= 1) break;
        hc_sleep_ms(10);
    }
    CHECK(jobs >= 1, "the worst request never started");
    hc_sleep_ms(300); /* into its tiles */
    double worst_small = 0;
    int small_ok = 0;
    for (int i = 0; i < 10; i++) {
        st = render(s.port, &small, 0, &r, &img, &n);
        small_ok += st == 200 && image_looks_right(&small, img, n);
        if (r.ms > worst_small) worst_small = r.ms;
        free(img);
        hc_resp_free(&r);
    }
    http_get(s.port, "/api/health", &r);
    double jobs_after = js_numd(r.body, "jobs");
    hc_resp_free(&r);
    CHECK(small_ok == 10 && jobs_after >= 1,
          "next to the worst request: %d of 10 small renders ok, it still running: %g", small_ok,
          jobs_after);
    printf("limits: 128² next to the worst request: worst %.1f ms of 10 (alone %.1f ms)\n",
           worst_small, usual);
    http_post(s.port, "/api/render",
              "{\"volume\":\"phantom:tangent\",\"width\":8192,\"height\":8192,"
              "\"materials\":[{\"range\":[30,100],\"color\":[1,1,1],\"extinction\":0.02}]}",
              &r);
    char ra[32];
    CHECK(r.status == 503 && hc_header(&r, "Retry-After", ra, sizeof ra) && is_error_json(&r, ""),
          "second 8192² while one is in flight: want 503 (frame memory), got %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    double c0 = stat_of(s.port, "renders.cancelled");
    double t_close = hc_now_ms();
    if (big >= 0) close(big);
    double c1 = c0;
    while (hc_now_ms() - t_close < 20000 * g_scale && c1 <= c0) {
        hc_sleep_ms(2);
        c1 = stat_of(s.port, "renders.cancelled");
    }
    double cancel_ms = hc_now_ms() - t_close;
    CHECK(c1 == c0 + 1, "the worst request was not cancelled after its client left (%g -> %g)", c0,
          c1);
    http_get(s.port, "/api/health", &r);
    CHECK(r.status == 200 && js_numd(r.body, "jobs") == 0, "jobs after the cancel: %.200s",
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    printf("limits: the worst request cancelled %.0f ms after its client closed\n", cancel_ms);

    /* A client that half-closes after its request still gets its answer (one interim
     * 100 Continue first, to tell it from a client that left). */
    const char *half = "{\"volume\":\"phantom:tangent\",\"width\":512,\"height\":512,"
                       "\"algorithm\":\"reference\",\"format\":\"raw\",\"materials\":"
                       "[{\"range\":[30,100],\"color\":[1,1,1],\"extinction\":0.02}]}";
    int hf =
        send_request(s.port, "POST", "/api/render", "Content-Type: application/json\r\n", half);
    if (hf >= 0) {
        shutdown(hf, SHUT_WR);
        memset(&r, 0, sizeof r);
        hc_read_resp(hf, &r, hc_now_ms() + 60000 * g_scale, 0);
        close(hf);
        CHECK(r.status == 200 && r.len == 512u * 512 * 16 && r.interim >= 1,
              "half-closed client: want 200 with %u bytes after a 100, got %d, %zu bytes, %d "
              "interim %s",
              512u * 512 * 16, r.status, r.len, r.interim, r.err);
        hc_resp_free(&r);
    }
    int rc = server_stop(&s, 30000 * g_scale);
    CHECK(rc == 0, "limits server exit status %d", rc);
}

/* Slow clients: a dribbled header, a short body, too many sockets from one address, a reader
 * that never reads; and a FIFO among the static files. */
static void test_slow_clients(void) {
    char web[600], p[700];
    snprintf(web, sizeof web, "%s/web", g_tmp);
    mkdir(web, 0755);
    write_text(web, "index.html", "<p>hi</p>");
    snprintf(p, sizeof p, "%s/fifo.html", web);
    CHECK(mkfifo(p, 0644) == 0, "mkfifo %s: %s", p, strerror(errno));
    server s;
    const char *extra[] = {"--request-timeout-s",
                           "1",
                           "--send-timeout-s",
                           "1",
                           "--max-connections-per-ip",
                           "8",
                           "--web-dir",
                           web,
                           NULL};
    if (server_start(&s, "slow", "2", g_tmp, extra) != 0) return;
    resp r;
    /* A header one byte at a time: cut at the request deadline, not kept alive by each byte. */
    double deadline = hc_now_ms() + 20000 * g_scale;
    int fd = tcp_connect_from(s.port, NULL, deadline);
    const char *req = "GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: aaaaaaaaaaaaaaaa";
    double t0 = hc_now_ms(), closed_ms = -1;
    for (size_t i = 0; fd >= 0 && i < strlen(req) && hc_now_ms() < deadline; i++) {
        if (send(fd, req + i, 1, MSG_NOSIGNAL) != 1) {
            closed_ms = hc_now_ms() - t0;
            break;
        }
        hc_sleep_ms(200);
        char b;
        ssize_t k = recv(fd, &b, 1, MSG_DONTWAIT);
        if (k == 0 || (k < 0 && errno != EAGAIN)) {
            closed_ms = hc_now_ms() - t0;
            break;
        }
    }
    if (fd >= 0) close(fd);
    CHECK(closed_ms > 0, "a header sent a byte every 200 ms was never cut");
    printf("slow: a dribbled header was cut after %.0f ms (request timeout 1 s)\n", closed_ms);

    /* A Content-Length longer than the body: closed at the deadline, not held for minutes. */
    fd = tcp_connect_from(s.port, NULL, deadline);
    if (fd >= 0) {
        const char *shortb = "POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
                             "application/json\r\nContent-Length: 100\r\n\r\n{\"volume\":";
        hc_send_all(fd, shortb, strlen(shortb), deadline);
        double ms = wait_closed(fd, hc_now_ms() + 10000 * g_scale);
        close(fd);
        CHECK(ms >= 0, "a body shorter than its Content-Length kept its connection open");
        printf("slow: a short body was cut after %.0f ms\n", ms);
    }

    /* Per-address cap: 20 sockets from 127.0.0.2, at most 8 kept; 127.0.0.1 still served. */
    int fds[20], kept = 0;
    for (int i = 0; i < 20; i++) fds[i] = tcp_connect_from(s.port, "127.0.0.2", deadline);
    hc_sleep_ms(200);
    for (int i = 0; i < 20; i++) {
        if (fds[i] < 0) continue;
        char b;
        ssize_t k = recv(fds[i], &b, 1, MSG_DONTWAIT);
        kept += k < 0 && errno == EAGAIN; /* still open */
    }
    http_get(s.port, "/api/health", &r);
    CHECK(r.status == 200, "health from 127.0.0.1 with 20 sockets open from 127.0.0.2: %d %s",
          r.status, r.err);
    hc_resp_free(&r);
    CHECK(kept <= 8, "%d of 20 sockets from one address kept open (cap 8)", kept);
    for (int i = 0; i < 20; i++)
        if (fds[i] >= 0) close(fds[i]);

    /* A reader that takes nothing: its 16 MiB answer is dropped at the send timeout. */
    char body[512];
    snprintf(body, sizeof body,
             "{\"volume\":\"phantom:tangent:32\",\"width\":1024,\"height\":1024,\"format\":\"raw\","
             "\"materials\":[{\"range\":[30,100],\"color\":[1,1,1],\"extinction\":0.02}]}");
    fd = send_request(s.port, "POST", "/api/render", "Content-Type: application/json\r\n", body);
    if (fd >= 0) {
        int small_buf = 4096;
        setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &small_buf, sizeof small_buf);
        hc_sleep_ms(3000 * g_scale);
        memset(&r, 0, sizeof r);
        hc_read_resp(fd, &r, hc_now_ms() + 10000 * g_scale, 0);
        close(fd);
        CHECK(r.status == 0 && strstr(r.err, "body"),
              "a reader that took nothing for 3 s got its whole answer (%d, %s)", r.status, r.err);
        hc_resp_free(&r);
    }

    /* A FIFO in the web directory: 404 at once, the HTTP thread not blocked. */
    http_get(s.port, "/fifo.html", &r);
    CHECK(r.status == 404, "FIFO under the web dir: %d %s", r.status, r.err);
    hc_resp_free(&r);
    http_get(s.port, "/api/health", &r);
    CHECK(r.status == 200, "health after the FIFO: %d %s", r.status, r.err);
    hc_resp_free(&r);
    int rc = server_stop(&s, 30000 * g_scale);
    CHECK(rc == 0, "slow-clients server exit status %d", rc);
    unlink(p);
    snprintf(p, sizeof p, "%s/index.html", web);
    unlink(p);
    rmdir(web);
}

/* NUL bytes, Host, origins, the admin token, and no server paths in what clients see. */
static void test_who_may(void) {
    char cfg[600];
    snprintf(cfg, sizeof cfg, "%s/token.json", g_tmp);
    write_text(g_tmp, "token.json",
               "{\"admin_token\": \"s3cret-token-0123456789\", \"hosts\": [\"cohray.test\"]}");
    server s;
    const char *extra[] = {"--config", cfg, NULL};
    if (server_start(&s, "who", "2", g_tmp, extra) != 0) return;
    resp r;
    char b[1024];
    snprintf(b, sizeof b,
             "/api/render?volume=phantom:tangent:32&width=6%%004&height=8&materials=%s",
             MATS[0].query);
    http_get(s.port, b, &r);
    CHECK(r.status == 400 && is_error_json(&r, "width"), "%%00 in width: %d %.200s", r.status,
          r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_ex(s.port, "DELETE", "/api/volumes/small%00x",
            "Authorization: Bearer s3cret-token-0123456789\r\n", NULL, 0, &r);
    CHECK(r.status == 400 && is_error_json(&r, "volume"), "%%00 in a volume id: %d %.200s",
          r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);
    /* Host: loopback names, IP literals and the configured names only. */
    const struct {
        const char *host;
        int status;
    } hosts[] = {{"evil.example", 403}, {"localhost", 200}, {"cohray.test", 200},
                 {"127.0.0.1", 200},    {"[::1]", 200},     {"cohray.test.evil", 403}};
    for (size_t i = 0; i < sizeof hosts / sizeof hosts[0]; i++) {
        char head[256];
        snprintf(head, sizeof head,
                 "GET /api/health HTTP/1.1\r\nHost: %s:%d\r\nConnection: close\r\n\r\n",
                 hosts[i].host, s.port);
        char err[160];
        int fd = hc_tcp_connect(s.port, hc_now_ms() + 5000 * g_scale, err, sizeof err);
        memset(&r, 0, sizeof r);
        if (fd >= 0) {
            hc_send_all(fd, head, strlen(head), hc_now_ms() + 5000 * g_scale);
            hc_read_resp(fd, &r, hc_now_ms() + 10000 * g_scale, 0);
            close(fd);
        }
        CHECK(r.status == hosts[i].status, "Host %s: want %d, got %d %.200s", hosts[i].host,
              hosts[i].status, r.status, r.body ? r.body : r.err);
        hc_resp_free(&r);
    }
    /* State-changing routes: the token, and no other origin; their preflight allows neither. */
    http_ex(s.port, "POST", "/api/volumes/small/load", NULL, NULL, 0, &r);
    char v[128];
    CHECK(r.status == 401 && hc_header(&r, "WWW-Authenticate", v, sizeof v) &&
              is_error_json(&r, ""),
          "load without the token: %d %.200s", r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_ex(s.port, "DELETE", "/api/volumes/small",
            "Authorization: Bearer s3cret-token-012345678X\r\n", NULL, 0, &r);
    CHECK(r.status == 401, "evict with a wrong token: %d", r.status);
    hc_resp_free(&r);
    http_ex(s.port, "POST", "/api/volumes/small/load",
            "Authorization: Bearer s3cret-token-0123456789\r\nOrigin: http://evil.example\r\n",
            NULL, 0, &r);
    CHECK(r.status == 403, "load with the token from another origin: %d", r.status);
    hc_resp_free(&r);
    http_ex(s.port, "POST", "/api/volumes/small/load",
            "Authorization: Bearer s3cret-token-0123456789\r\n", NULL, 0, &r);
    CHECK(r.status == 200 && js_bool(r.body, "loaded") == 1, "load with the token: %d %.200s",
          r.status, r.body ? r.body : r.err);
    hc_resp_free(&r);
    http_ex(s.port, "OPTIONS", "/api/volumes/small",
            "Origin: http://evil.example\r\nAccess-Control-Request-Method: DELETE\r\n", NULL, 0,
            &r);
    CHECK(r.status == 204 && hc_header(&r, "Access-Control-Allow-Methods", v, sizeof v) &&
              !strstr(v, "DELETE") && !strstr(v, "POST"),
          "preflight of DELETE allows it: %d \"%s\"", r.status, v);
    hc_resp_free(&r);
    /* No server paths: sources are names in the data directory, load errors too. */
    http_get(s.port, "/api/volumes", &r);
    CHECK(r.status == 200 && !strstr(r.body, g_tmp) &&
              js_str_is(js_find_id(r.body, "volumes", "small"), "source", "small.nrrd"),
          "/api/volumes shows a server path: %.300s", r.body ? r.body : r.err);
    hc_resp_free(&r);
    int rc = server_stop(&s, 30000 * g_scale);
    CHECK(rc == 0, "token server exit status %d", rc);
}

/* Faults: a file truncated, replaced or removed while it loads, allocation failures in a load,
 * a job's setup and an encoding; SIGTERM during a load and with 20 renders in flight. */
static void test_faults(void) {
    char dir[600], p[700], q[700];
    snprintf(dir, sizeof dir, "%s/faults", g_tmp);
    mkdir(dir, 0755);
    /* Three copies of the 16³ NRRD the main server uses. */
    size_t n = 0;
    snprintf(p, sizeof p, "%s/small.nrrd", g_tmp);
    unsigned char *nrrd = read_file(p, &n);
    const char *names[] = {"trunc.nrrd", "swap.nrrd", "gone.nrrd", "other.nrrd"};
    for (int i = 0; i < 4; i++) {
        snprintf(q, sizeof q, "%s/%s", dir, names[i]);
        CHECK(nrrd && write_file(q, nrrd, n) == 0, "writing %s", q);
    }
    free(nrrd);
    setenv("COHRAY_FAULT_LOAD_DELAY_MS", "400", 1);
    setenv("COHRAY_FAULT_ALLOC", "load:1,job:1,encode:1", 1);
    server s;
    int started = server_start(&s, "faults", "2", dir, NULL);
    unsetenv("COHRAY_FAULT_LOAD_DELAY_MS");
    unsetenv("COHRAY_FAULT_ALLOC");
    if (started != 0) return;
    resp r;
    unsigned char *img;
    size_t in;
    /* Allocation failures: the first job setup and the first encoding fail (500, a message),
     * then the same request succeeds: nothing was left half-made. */
    rq q1 = {"phantom:tangent:32", 32, 32, NULL, 0, 0, 0, 1, MAT_SPHERES, NULL, "png", 0, 0};
    int st = render(s.port, &q1, 0, &r, &img, &in);
    CHECK(st == 500 && is_error_json(&r, "volume") && strstr(r.body, "out of memory"),
          "a load without memory: want 500 naming the volume, got %d %.200s", st,
          r.body ? r.body : r.err);
    free(img);
    hc_resp_free(&r);
    st = render(s.port, &q1, 0, &r, &img, &in);
    CHECK(st == 500 && is_error_json(&r, "") && strstr(r.body, "out of memory"),
          "job setup without memory: want 500, got %d %.200s", st, r.body ? r.body : r.err);
    free(img);
    hc_resp_free(&r);
    st = render(s.port, &q1, 0, &r, &img, &in);
    CHECK(st == 500 && is_error_json(&r, NULL), "encoding without memory: want 500, got %d %.200s",
          st, r.body ? r.body : r.err);
    free(img);
    hc_resp_free(&r);
    st = render(s.port, &q1, 0, &r, &img, &in);
    CHECK(st == 200 && image_looks_right(&q1, img, in), "the same render after the faults: %d", st);
    free(img);
    hc_resp_free(&r);

    /* Truncated while it loads (the load waits 400 ms before reading): 500 naming the volume,
     * no path. */
    rq qt = {"trunc", 16, 16, NULL, 0, 0, 0, 1, MAT_SMALL, NULL, "png", 0, 0};
    task t;
    memset(&t, 0, sizeof t);
    t.port = s.port;
    t.q = qt;
    pthread_t th;
    pthread_create(&th, NULL, task_main, &t);
    hc_sleep_ms(150);
    snprintf(q, sizeof q, "%s/trunc.nrrd", dir);
    CHECK(truncate(q, 80) == 0, "truncate: %s", strerror(errno));
    pthread_join(th, NULL);
    CHECK(t.r.status == 500 && is_error_json(&t.r, "volume") && !strstr(t.r.body, dir),
          "truncated while loading: want 500 naming the volume without a path, got %d %.300s",
          t.r.status, t.r.body ? t.r.body : t.r.err);
    task_free(&t);
    /* Replaced while it loads: the new file's volume, or an error; never a crash. */
    memset(&t, 0, sizeof t);
    t.port = s.port;
    t.q = qt;
    t.q.volume = "swap";
    pthread_create(&th, NULL, task_main, &t);
    hc_sleep_ms(150);
    snprintf(p, sizeof p, "%s/other.nrrd", dir);
    snprintf(q, sizeof q, "%s/swap.nrrd", dir);
    CHECK(rename(p, q) == 0, "rename: %s", strerror(errno));
    pthread_join(th, NULL);
    CHECK(t.r.status == 200 || (t.r.status == 500 && is_error_json(&t.r, "volume")),
          "replaced while loading: %d %.300s", t.r.status, t.r.body ? t.r.body : t.r.err);
    task_free(&t);
    /* The data directory gone: catalog volumes fail cleanly, phantoms still render. */
    for (int i = 0; i < 4; i++) {
        snprintf(q, sizeof q, "%s/%s", dir, names[i]);
        unlink(q);
    }
    CHECK(rmdir(dir) == 0, "rmdir %s: %s", dir, strerror(errno));
    qt.volume = "gone";
    st = render(s.port, &qt, 0, &r, &img, &in);
    CHECK(st == 500 && is_error_json(&r, "volume") && !strstr(r.body, g_tmp),
          "a volume whose directory is gone: %d %.300s", st, r.body ? r.body : r.err);
    free(img);
    hc_resp_free(&r);
    http_get(s.port, "/api/volumes", &r);
    CHECK(r.status == 200, "/api/volumes with the data dir gone: %d", r.status);
    hc_resp_free(&r);
    st = render(s.port, &q1, 0, &r, &img, &in);
    CHECK(st == 200, "a phantom with the data dir gone: %d", st);
    free(img);
    hc_resp_free(&r);

    /* SIGTERM during a load: a graceful stop lets the load and its render finish (within
     * shutdown_timeout_s), the client gets its image, the server exits 0. */
    memset(&t, 0, sizeof t);
    t.port = s.port;
    t.q = q1;
    t.q.volume = "phantom:ml:40";
    pthread_create(&th, NULL, task_main, &t);
    hc_sleep_ms(150);
    double t_term = hc_now_ms();
    int rc = server_stop(&s, 30000 * g_scale);
    double exit_ms = hc_now_ms() - t_term;
    pthread_join(th, NULL);
    CHECK(rc == 0 && t.r.status == 200 && image_looks_right(&t.q, t.img, t.n),
          "SIGTERM during a load: exit %d, the client got %d %.200s", rc, t.r.status,
          t.r.status == 200 ? ""
          : t.r.body        ? t.r.body
                            : t.r.err);
    printf("faults: SIGTERM during a load: exited %.0f ms after the signal\n", exit_ms);
    task_free(&t);
}

/* SIGTERM with 20 renders in flight: each client gets a whole answer, 200 or 503; exit 0. */
static void test_sigterm_busy(void) {
    char cfg[600];
    snprintf(cfg, sizeof cfg, "%s/short.json", g_tmp);
    write_text(g_tmp, "short.json", "{\"shutdown_timeout_s\": 1}");
    server s;
    const char *extra[] = {"--config", cfg, NULL};
    if (server_start(&s, "sigterm20", "2", g_tmp, extra) != 0) return;
    resp r;
    http_ex(s.port, "POST", "/api/volumes/phantom:tangent/load", NULL, NULL, 0, &r);
    hc_resp_free(&r);
    enum { N = 20 };
    task *t = calloc(N, sizeof *t);
    pthread_t th[N];
    for (int i = 0; i < N; i++) {
        t[i].q = (rq){"phantom:tangent",
                      768,
                      768,
                      NULL,
                      9.0 * i,
                      20,
                      0,
                      1,
                      MAT_SPHERES,
                      i % 2 ? "reference" : "fixed",
                      "raw",
                      0,
                      0};
        t[i].port = s.port;
        pthread_create(&th[i], NULL, task_main, &t[i]);
    }
    double t0 = hc_now_ms(), jobs = 0;
    while (hc_now_ms() - t0 < 10000 * g_scale && jobs < N) {
        http_get(s.port, "/api/health", &r);
        jobs = js_numd(r.body, "jobs");
        hc_resp_free(&r);
        hc_sleep_ms(10);
    }
    CHECK(jobs >= N, "health jobs reached %g of %d before SIGTERM", jobs, N);
    double t_term = hc_now_ms();
    int rc = server_stop(&s, 60000 * g_scale);
    double exit_ms = hc_now_ms() - t_term;
    int n200 = 0, n503 = 0;
    for (int i = 0; i < N; i++) {
        pthread_join(th[i], NULL);
        if (t[i].r.status == 200 && image_looks_right(&t[i].q, t[i].img, t[i].n))
            n200++;
        else if (t[i].r.status == 503 && is_error_json(&t[i].r, ""))
            n503++;
        else
            fprintf(stderr, "sigterm20 request %d: %d %s\n", i, t[i].r.status, t[i].r.err);
        task_free(&t[i]);
    }
    free(t);
    CHECK(rc == 0 && n200 + n503 == N, "SIGTERM with %d in flight: exit %d, %d x 200, %d x 503", N,
          rc, n200, n503);
    printf("sigterm20: exit %d after %.0f ms (shutdown_timeout_s 1): %d x 200, %d x 503\n", rc,
           exit_ms, n200, n503);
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
    double t_start = hc_now_ms();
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
        hc_buf_add(&b, h, strlen(h));
        for (int i = 0; i < 4096; i++) {
            unsigned char v = (unsigned char)(10 + i * 7 % 191);
            hc_buf_add(&b, &v, 1);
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
        hc_buf c = {0};
        hc_buf_add(&c, hp, strlen(hp));
        for (int i = 0; i < 4096; i++) {
            unsigned char v = (unsigned char)(10 + i * 7 % 191);
            hc_buf_add(&c, &v, 1);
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
        } tests[] = {{"render routes", test_render_routes}, {"id route", test_id_route},
                     {"volume routes", test_volume_routes}, {"errors", test_errors},
                     {"slice route", test_slice_route},     {"concurrent mix", test_concurrent_mix},
                     {"single load", test_single_load},     {"disconnect", test_disconnect}};
        for (size_t i = 0; i < sizeof tests / sizeof tests[0]; i++) {
            double t0 = hc_now_ms();
            int f0 = check_fail;
            tests[i].fn(s.port);
            printf("%-16s %s (%.1f s)\n", tests[i].name, check_fail > f0 ? "FAILED" : "ok",
                   (hc_now_ms() - t0) / 1000);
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
               {"catalog", test_catalog},
               {"limits", test_limits},
               {"slow clients", test_slow_clients},
               {"who may", test_who_may},
               {"faults", test_faults},
               {"sigterm busy", test_sigterm_busy}};
    for (size_t i = 0; i < sizeof own / sizeof own[0]; i++) {
        double t0 = hc_now_ms();
        int f0 = check_fail;
        own[i].fn();
        printf("%-16s %s (%.1f s)\n", own[i].name, check_fail > f0 ? "FAILED" : "ok",
               (hc_now_ms() - t0) / 1000);
    }
    CHECK(g_responses > 0 && g_cors_missing == 0,
          "%d of %d responses lack Access-Control-Allow-Origin: * (first: %s)", g_cors_missing,
          g_responses, g_cors_first);
    printf("test_server: %.1f s\n", (hc_now_ms() - t_start) / 1000);
    if (check_fail) dump_logs();
    rm_tmp();
    return CHECK_DONE();
}
