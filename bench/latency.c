/* latency.c - make bench: latency and throughput of cohray-server under load.
 *
 * Starts $COHRAY_BIN/cohray-server (default bin/) itself on 127.0.0.1 port 0 with 2 worker
 * threads, then for each scene (phantom:tangent; ct-head and mri-head when data/ has them),
 * size (256², 512²), format (PNG, JPEG) and concurrency (1, 4, 16) sends 2 warm-up requests
 * and then max(20, 4·concurrency) requests, or what fits in ~5 s, from `concurrency` client
 * threads, each request on its own connection (Connection: close; on loopback a connect costs
 * tens of microseconds, well under the figures measured). It prints p50/p90/p99 latency and
 * requests/s, and from the X-Cohray-Stats header the server's overhead beyond rendering
 * (time_ms.total - time_ms.render: queue, load, encode) against the render time, and the CPU
 * cores the server process got (its CPU time over the wall time: the machine may be shared);
 * then the two targets, and writes bench/out/latency.json.
 *
 * Self-contained like tests/test_server.c (plain POSIX sockets, a tiny JSON lookup), so it
 * measures the server as any HTTP client sees it. */
#include <ctype.h>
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
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define THREADS 2      /* server worker threads */
#define RUN_MS  5000.0 /* time cap per configuration */
#define WARMUP  2
#define MAX_REQ 64 /* max(20, 4·16) */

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

/* ---- HTTP: one request per connection ---------------------------------------------- */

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

typedef struct reply {
    int status;
    size_t body_len;
    char stats[4096]; /* X-Cohray-Stats, "" when absent */
} reply;

/* Case-insensitive header value from a NUL-terminated header block. */
static int find_header(const char *head, const char *name, char *out, size_t n) {
    size_t nl = strlen(name);
    for (const char *l = strstr(head, "\r\n"); l; l = strstr(l, "\r\n")) {
        l += 2;
        if (!strncasecmp(l, name, nl) && l[nl] == ':') {
            const char *v = l + nl + 1;
            while (*v == ' ') v++;
            size_t vl = strcspn(v, "\r\n");
            if (vl >= n) vl = n - 1;
            memcpy(out, v, vl);
            out[vl] = 0;
            return 1;
        }
    }
    return 0;
}

/* POSTs body to /api/render; reads the whole response (Content-Length, else to EOF; the
 * server's image responses carry a length). Returns 0 on a complete response. */
static int post_render(int port, const char *body, reply *rp, double timeout_ms) {
    memset(rp, 0, sizeof *rp);
    double deadline = now_ms() + timeout_ms;
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd < 0) return -1;
    struct sockaddr_in a = {0};
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    int rc = -1;
    char *b = NULL;
    if (connect(fd, (struct sockaddr *)&a, sizeof a) != 0) {
        int e = 0;
        socklen_t el = sizeof e;
        if (errno != EINPROGRESS || wait_fd(fd, POLLOUT, deadline) != 1 ||
            getsockopt(fd, SOL_SOCKET, SO_ERROR, &e, &el) != 0 || e)
            goto out;
    }
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    char head[512];
    size_t bl = strlen(body);
    int hl = snprintf(head, sizeof head,
                      "POST /api/render HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nConnection: close\r\n"
                      "Content-Type: application/json\r\nContent-Length: %zu\r\n\r\n",
                      port, bl);
    /* One buffer, one send: headers and body leave in the same segment. */
    size_t total = (size_t)hl + bl, sent = 0;
    char *req = malloc(total);
    if (!req) goto out;
    memcpy(req, head, (size_t)hl);
    memcpy(req + hl, body, bl);
    while (sent < total) {
        ssize_t w = send(fd, req + sent, total - sent, MSG_NOSIGNAL);
        if (w > 0)
            sent += (size_t)w;
        else if (w < 0 && (errno == EAGAIN || errno == EINTR)) {
            if (wait_fd(fd, POLLOUT, deadline) != 1) break;
        } else
            break;
    }
    free(req);
    if (sent < total) goto out;
    size_t n = 0, cap = 1 << 16, hend = 0, clen = 0;
    int have_clen = 0;
    b = malloc(cap + 1);
    if (!b) goto out;
    for (;;) {
        if (hend && have_clen && n - hend >= clen) break;
        if (n == cap) {
            char *q = realloc(b, cap * 2 + 1);
            if (!q) goto out;
            b = q;
            cap *= 2;
        }
        ssize_t k = recv(fd, b + n, cap - n, 0);
        if (k > 0) {
            n += (size_t)k;
            b[n] = 0;
        } else if (k == 0) {
            break;
        } else if (errno == EAGAIN || errno == EINTR) {
            if (wait_fd(fd, POLLIN, deadline) != 1) goto out;
            continue;
        } else {
            goto out;
        }
        if (!hend) {
            char *e = strstr(b, "\r\n\r\n");
            if (e) {
                hend = (size_t)(e - b) + 4;
                *e = 0; /* headers as a string; the body starts after the blank line */
                sscanf(b, "HTTP/1.%*d %d", &rp->status);
                char v[64];
                if (find_header(b, "Content-Length", v, sizeof v)) {
                    have_clen = 1;
                    clen = strtoul(v, NULL, 10);
                }
                find_header(b, "X-Cohray-Stats", rp->stats, sizeof rp->stats);
            }
        }
    }
    if (hend && (!have_clen || n - hend >= clen)) {
        rp->body_len = n - hend;
        rc = 0;
    }
out:
    free(b);
    close(fd);
    return rc;
}

/* The number at a dotted path ("time_ms.total") in a flat-enough JSON object: finds each key
 * in turn after the previous one (good for the stats object, whose keys are unique within
 * their parent). NAN when missing. */
static double stat_num(const char *json, const char *path) {
    const char *p = json;
    char key[64];
    while (*path) {
        size_t kl = strcspn(path, ".");
        if (kl + 3 >= sizeof key) return NAN;
        snprintf(key, sizeof key, "\"%.*s\"", (int)kl, path);
        p = strstr(p, key);
        if (!p) return NAN;
        p += strlen(key);
        while (isspace((unsigned char)*p)) p++;
        if (*p++ != ':') return NAN;
        path += kl;
        if (*path == '.') path++;
    }
    while (isspace((unsigned char)*p)) p++;
    char *e;
    double v = strtod(p, &e);
    return e == p ? NAN : v;
}

/* ---- the server ---------------------------------------------------------------------- */

static pid_t g_pid = -1;
static int g_out = -1;
static char g_log[256];

static void *drain_main(void *arg) {
    (void)arg;
    int fd = open(g_log, O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
    char b[4096];
    ssize_t n;
    while ((n = read(g_out, b, sizeof b)) > 0 || (n < 0 && errno == EINTR))
        if (n > 0 && fd >= 0) {
            ssize_t w = write(fd, b, (size_t)n);
            (void)w;
        }
    if (fd >= 0) close(fd);
    return NULL;
}

static int start_server(const char *bin, const char *data_dir, int *port) {
    char path[512];
    snprintf(path, sizeof path, "%s/cohray-server", bin);
    int pfd[2];
    if (pipe2(pfd, O_CLOEXEC) != 0) return -1;
    int lfd = open(g_log, O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
    char threads[16];
    snprintf(threads, sizeof threads, "%d", THREADS);
    pid_t pid = fork();
    if (pid == 0) {
        prctl(PR_SET_PDEATHSIG, SIGKILL); /* never outlive the bench */
        signal(SIGPIPE, SIG_DFL);
        dup2(pfd[1], 1);
        if (lfd >= 0) dup2(lfd, 2);
        /* --max-queue 64: the c = 16 runs measure queueing, not the default queue bound. */
        execl(path, path, "--listen", "127.0.0.1:0", "--threads", threads, "--data-dir", data_dir,
              "--web-dir", "web", "--max-queue", "64", (char *)NULL);
        _exit(127);
    }
    close(pfd[1]);
    if (lfd >= 0) close(lfd);
    if (pid < 0) return -1;
    g_pid = pid;
    g_out = pfd[0];
    char line[256];
    size_t n = 0;
    double deadline = now_ms() + 20000;
    while (n < sizeof line - 1 && wait_fd(g_out, POLLIN, deadline) == 1) {
        ssize_t k = read(g_out, line + n, 1);
        if (k <= 0) break;
        if (line[n] == '\n') break;
        n++;
    }
    line[n] = 0;
    const char *pre = "cohray-server listening on http://127.0.0.1:";
    *port = strncmp(line, pre, strlen(pre)) ? 0 : atoi(line + strlen(pre));
    pthread_t th;
    if (pthread_create(&th, NULL, drain_main, NULL) == 0) pthread_detach(th);
    if (*port <= 0) {
        fprintf(stderr, "latency: no \"%s...\" line from %s (got \"%s\"); log: %s\n", pre, path,
                line, g_log);
        return -1;
    }
    return 0;
}

/* The server's CPU seconds so far (utime + stime from /proc), to show how many cores it
 * actually got: on a shared machine a run can be starved, and the throughput ratios mean
 * little then. NAN when unreadable. */
static double server_cpu_s(void) {
    char path[64], b[1024];
    snprintf(path, sizeof path, "/proc/%d/stat", (int)g_pid);
    FILE *f = fopen(path, "r");
    if (!f) return NAN;
    size_t n = fread(b, 1, sizeof b - 1, f);
    fclose(f);
    b[n] = 0;
    char *p = strrchr(b, ')'); /* the command name may hold spaces */
    unsigned long ut, st;
    if (!p || sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %lu %lu", &ut, &st) != 2)
        return NAN;
    return (double)(ut + st) / (double)sysconf(_SC_CLK_TCK);
}

static int stop_server(void) {
    if (g_pid <= 0) return -1;
    kill(g_pid, SIGTERM);
    double deadline = now_ms() + 30000;
    int st;
    for (;;) {
        if (waitpid(g_pid, &st, WNOHANG) == g_pid)
            return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
        if (now_ms() > deadline) {
            kill(g_pid, SIGKILL);
            waitpid(g_pid, &st, 0);
            return -1;
        }
        sleep_ms(20);
    }
}

/* ---- one configuration --------------------------------------------------------------- */

typedef struct sample {
    double ms;                                /* client-side latency */
    double total, render, queue, encode, cpu; /* from X-Cohray-Stats (NAN if absent) */
    int status;
} sample;

typedef struct run {
    const char *body;
    int port, total;
    double t0;
    int next; /* atomic: next request index */
    sample s[MAX_REQ];
} run;

static void *client_main(void *arg) {
    run *r = arg;
    for (;;) {
        int i = __atomic_fetch_add(&r->next, 1, __ATOMIC_SEQ_CST);
        if (i >= r->total || now_ms() - r->t0 > RUN_MS) break;
        reply rp;
        double t = now_ms();
        int ok = post_render(r->port, r->body, &rp, 60000) == 0;
        sample *s = &r->s[i];
        s->ms = now_ms() - t;
        s->status = ok ? rp.status : 0;
        s->total = stat_num(rp.stats, "time_ms.total");
        s->render = stat_num(rp.stats, "time_ms.render");
        s->queue = stat_num(rp.stats, "time_ms.queue");
        s->encode = stat_num(rp.stats, "time_ms.encode");
        s->cpu = stat_num(rp.stats, "cpu_ms");
    }
    return NULL;
}

static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Nearest-rank percentile of n sorted values. */
static double pct(const double *v, int n, double p) {
    if (n <= 0) return NAN;
    int k = (int)ceil(p / 100.0 * n) - 1;
    return v[k < 0 ? 0 : k >= n ? n - 1 : k];
}

static double median_of(double *v, int n) {
    if (n <= 0) return NAN;
    qsort(v, (size_t)n, sizeof *v, cmp_d);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

typedef struct result {
    const char *scene, *format;
    int size, conc, n, errors;
    double p50, p90, p99, rps;
    double render_ms, total_ms, overhead_ms, queue_ms, encode_ms, cpu_ms,
        client_extra_ms; /* medians */
    double cores;        /* server CPU time / wall time over the measured requests */
} result;

static void run_config(int port, const char *body, result *res) {
    reply rp;
    for (int i = 0; i < WARMUP; i++) post_render(port, body, &rp, 120000);
    run *r = calloc(1, sizeof *r);
    r->body = body;
    r->port = port;
    r->total = res->conc * 4 > 20 ? res->conc * 4 : 20;
    pthread_t th[16];
    double cpu0 = server_cpu_s();
    r->t0 = now_ms();
    for (int c = 0; c < res->conc; c++) pthread_create(&th[c], NULL, client_main, r);
    for (int c = 0; c < res->conc; c++) pthread_join(th[c], NULL);
    double wall = now_ms() - r->t0;
    res->cores = (server_cpu_s() - cpu0) / (wall / 1000.0);
    int done = r->next < r->total ? r->next : r->total;
    /* Requests claimed after the time cap were never sent: their slots are zero. */
    double lat[MAX_REQ] = {0}, ren[MAX_REQ] = {0}, tot[MAX_REQ] = {0}, ovh[MAX_REQ] = {0},
           que[MAX_REQ] = {0}, enc[MAX_REQ] = {0}, ext[MAX_REQ] = {0}, cpu[MAX_REQ] = {0};
    int n = 0, ns = 0;
    res->errors = 0;
    for (int i = 0; i < done; i++) {
        sample *s = &r->s[i];
        if (s->ms == 0 && s->status == 0) continue;
        if (s->status != 200) {
            res->errors++;
            continue;
        }
        lat[n++] = s->ms;
        if (isfinite(s->total) && isfinite(s->render)) {
            ren[ns] = s->render;
            tot[ns] = s->total;
            ovh[ns] = s->total - s->render;
            que[ns] = isfinite(s->queue) ? s->queue : 0;
            enc[ns] = isfinite(s->encode) ? s->encode : 0;
            cpu[ns] = isfinite(s->cpu) ? s->cpu : NAN;
            ext[ns] = s->ms - s->total;
            ns++;
        }
    }
    qsort(lat, (size_t)n, sizeof *lat, cmp_d);
    res->n = n;
    res->p50 = pct(lat, n, 50);
    res->p90 = pct(lat, n, 90);
    res->p99 = pct(lat, n, 99);
    res->rps = wall > 0 ? n / (wall / 1000.0) : NAN;
    res->render_ms = median_of(ren, ns);
    res->total_ms = median_of(tot, ns);
    res->overhead_ms = median_of(ovh, ns);
    res->queue_ms = median_of(que, ns);
    res->encode_ms = median_of(enc, ns);
    res->cpu_ms = median_of(cpu, ns);
    res->client_extra_ms = median_of(ext, ns);
    free(r);
}

static void json_num(FILE *f, const char *k, double v, int last) {
    if (isfinite(v))
        fprintf(f, "\"%s\": %.4g%s", k, v, last ? "" : ", ");
    else
        fprintf(f, "\"%s\": null%s", k, last ? "" : ", ");
}

int main(void) {
    signal(SIGPIPE, SIG_IGN);
    const char *bin = getenv("COHRAY_BIN") && *getenv("COHRAY_BIN") ? getenv("COHRAY_BIN") : "bin";
    struct stat st;
    int have_ct = stat("data/ct-head.nhdr", &st) == 0;
    int have_mri = stat("data/mri-head.nii.gz", &st) == 0;
    char tmp[] = "/tmp/cohray-latency-XXXXXX";
    if (!mkdtemp(tmp)) {
        perror("latency: mkdtemp");
        return 1;
    }
    snprintf(g_log, sizeof g_log, "%s/server.log", tmp);
    int port;
    /* ct-head is served from data/; without it an empty dir keeps the server's catalog to the
     * phantoms. */
    if (start_server(bin, have_ct || have_mri ? "data" : tmp, &port) != 0) {
        stop_server();
        return 1;
    }

    struct scene {
        const char *name, *volume, *camera, *materials;
    } scenes[] = {
        {"tangent", "phantom:tangent",
         "{\"projection\":\"perspective\",\"azimuth\":30,\"elevation\":20}",
         "[{\"range\":[30,100],\"color\":[0.2,0.4,1],\"extinction\":0.02},"
         "{\"range\":[100,255],\"color\":[1,0.9,0.6],\"opacity\":0.18}]"},
        /* Frontal view, head up (eye on +y, up +z); skin-ish soft tissue and bone. */
        {"ct-head", "ct-head", "{\"projection\":\"orthographic\",\"azimuth\":180,\"elevation\":90}",
         "[{\"range\":[-400,200],\"color\":[0.9,0.7,0.6],\"extinction\":0.01},"
         "{\"range\":[300,3100],\"color\":[1,1,0.95],\"extinction\":0.5}]"},
        /* config/presets/mri-head.json's view and materials. */
        {"mri-head", "mri-head",
         "{\"projection\":\"perspective\",\"eye\":[-250,400,72],\"center\":[90,108,72],"
         "\"up\":[0,0,1],\"fov\":30}",
         "[{\"range\":[25,60],\"color\":[0.95,0.75,0.65],\"extinction\":0.015},"
         "{\"range\":[95,140],\"color\":[0.9,0.85,0.8],\"extinction\":0.04},"
         "{\"range\":[140,255],\"color\":[1,1,1],\"extinction\":0.3}]"},
    };
    /* The scenes whose data is there, in table order. */
    int use[3], nscenes = 0;
    use[nscenes++] = 0;
    if (have_ct) use[nscenes++] = 1;
    if (have_mri) use[nscenes++] = 2;
    const int sizes[] = {256, 512}, concs[] = {1, 4, 16};
    const char *fmts[] = {"png", "jpeg"};
    result res[3 * 2 * 2 * 3];
    int nr = 0;

    printf("cohray-server latency: %d worker threads, %s; each config: %d warm-up, then "
           "max(20, 4*c) requests or %.0f s\n",
           THREADS,
           have_ct && have_mri ? "phantom:tangent, ct-head and mri-head"
           : have_ct           ? "phantom:tangent and ct-head (no data/mri-head.nii.gz)"
           : have_mri          ? "phantom:tangent and mri-head (no data/ct-head.nhdr)"
                               : "phantom:tangent (no data/: run make data)",
           WARMUP, RUN_MS / 1000);
    printf("latency as the client sees it; render, overhd (total - render), queue: medians of the "
           "X-Cohray-Stats ms; cores: server CPU / wall\n");
    printf("%-8s %5s %-4s %3s %4s %4s %8s %8s %8s %8s %8s %8s %6s %8s %5s\n", "scene", "size",
           "fmt", "c", "n", "err", "p50_ms", "p90_ms", "p99_ms", "req/s", "render", "overhd",
           "ovh%", "queue", "cores");
    for (int u = 0; u < nscenes; u++)
        for (int si = 0, sc = use[u]; si < 2; si++)
            for (int fi = 0; fi < 2; fi++)
                for (int ci = 0; ci < 3; ci++) {
                    char body[2048];
                    snprintf(body, sizeof body,
                             "{\"volume\":\"%s\",\"width\":%d,\"height\":%d,\"camera\":%s,"
                             "\"materials\":%s,\"format\":\"%s\"}",
                             scenes[sc].volume, sizes[si], sizes[si], scenes[sc].camera,
                             scenes[sc].materials, fmts[fi]);
                    result *r = &res[nr++];
                    memset(r, 0, sizeof *r);
                    r->scene = scenes[sc].name;
                    r->format = fmts[fi];
                    r->size = sizes[si];
                    r->conc = concs[ci];
                    run_config(port, body, r);
                    printf("%-8s %5d %-4s %3d %4d %4d %8.1f %8.1f %8.1f %8.2f %8.1f %8.1f %5.1f%% "
                           "%8.1f %5.2f\n",
                           r->scene, r->size, r->format, r->conc, r->n, r->errors, r->p50, r->p90,
                           r->p99, r->rps, r->render_ms, r->overhead_ms,
                           100 * r->overhead_ms / r->render_ms, r->queue_ms, r->cores);
                    fflush(stdout);
                }
    int rc_stop = stop_server();

    /* Targets. Overhead: total - render (queue + load + encode + the server's own work) over
     * render, at 512² PNG, one client. Throughput: c = 16 against threads × the c = 1 rate
     * (as specified), and against the pool's CPU-bound ideal, threads / (cpu_ms + encode) of a
     * c = 1 request, since one c = 1 request already spreads its tiles over all threads (so
     * threads × the c = 1 rate counts the parallelism twice). */
    printf("\ntargets (2 worker threads)\n");
    FILE *f = fopen("bench/out/latency.json", "w");
    if (f) fprintf(f, "{\"threads\": %d, \"configs\": [\n", THREADS);
    for (int i = 0; i < nr; i++) {
        result *r = &res[i];
        if (f) {
            fprintf(f,
                    "  {\"scene\": \"%s\", \"size\": %d, \"format\": \"%s\", \"concurrency\": %d, "
                    "\"requests\": %d, \"errors\": %d, ",
                    r->scene, r->size, r->format, r->conc, r->n, r->errors);
            json_num(f, "p50_ms", r->p50, 0);
            json_num(f, "p90_ms", r->p90, 0);
            json_num(f, "p99_ms", r->p99, 0);
            json_num(f, "requests_per_s", r->rps, 0);
            json_num(f, "render_ms", r->render_ms, 0);
            json_num(f, "total_ms", r->total_ms, 0);
            json_num(f, "overhead_ms", r->overhead_ms, 0);
            json_num(f, "queue_ms", r->queue_ms, 0);
            json_num(f, "encode_ms", r->encode_ms, 0);
            json_num(f, "cpu_ms", r->cpu_ms, 0);
            json_num(f, "server_cores", r->cores, 0);
            json_num(f, "client_extra_ms", r->client_extra_ms, 1);
            fprintf(f, "}%s\n", i + 1 < nr ? "," : "");
        }
    }
    if (f) fprintf(f, "], \"targets\": [\n");
    int first = 1;
    for (int i = 0; i < nr; i++) {
        result *r = &res[i];
        if (r->conc == 1 && r->size == 512 && !strcmp(r->format, "png")) {
            double share = r->overhead_ms / r->render_ms;
            printf("overhead %-8s 512² png c=1: total - render = %.1f ms (encode %.1f) = %.1f %% "
                   "of render %.1f ms "
                   "(target <= 10 %%): %s\n",
                   r->scene, r->overhead_ms, r->encode_ms, 100 * share, r->render_ms,
                   share <= 0.10 ? "met" : "MISSED");
            printf("         %-8s client latency beyond the server's total: %.2f ms\n", r->scene,
                   r->client_extra_ms);
            if (f) {
                fprintf(f,
                        "%s  {\"target\": \"overhead\", \"scene\": \"%s\", \"share\": %.4g, "
                        "\"met\": %s}",
                        first ? "" : ",\n", r->scene, share, share <= 0.10 ? "true" : "false");
                first = 0;
            }
        }
        if (r->conc == 16) {
            const result *one = r - 2; /* same scene/size/format at c = 1 */
            double ideal = THREADS * one->rps, ratio = r->rps / ideal;
            /* cpu_ms sums the tiles' thread CPU time: the pool's work per request. */
            double cpu_ideal = THREADS * 1000.0 / (one->cpu_ms + one->encode_ms);
            printf("throughput %-8s %3d² %-4s c=16: %.2f req/s vs threads x c=1 rate %.2f = %.0f "
                   "%% (target >= 90 %%): %s;"
                   " vs CPU-bound ideal %.2f = %.0f %%\n",
                   r->scene, r->size, r->format, r->rps, ideal, 100 * ratio,
                   ratio >= 0.9 ? "met" : "MISSED", cpu_ideal, 100 * r->rps / cpu_ideal);
            if (r->cores < 0.9 * THREADS)
                printf("           (the server got %.2f cores at c=16, %.2f at c=1: the machine is "
                       "busy, the "
                       "ratio measures it more than the server)\n",
                       r->cores, one->cores);
            if (f) {
                fprintf(f,
                        "%s  {\"target\": \"throughput\", \"scene\": \"%s\", \"size\": %d, "
                        "\"format\": \"%s\", "
                        "\"rps\": %.4g, \"threads_x_c1_rps\": %.4g, \"ratio\": %.4g, \"met\": %s, "
                        "\"cpu_ideal_rps\": %.4g}",
                        first ? "" : ",\n", r->scene, r->size, r->format, r->rps, ideal, ratio,
                        ratio >= 0.9 ? "true" : "false", cpu_ideal);
                first = 0;
            }
        }
    }
    if (f) {
        fprintf(f, "\n]}\n");
        fclose(f);
        printf("wrote bench/out/latency.json\n");
    } else {
        perror("latency: bench/out/latency.json");
    }
    if (rc_stop != 0)
        fprintf(stderr, "latency: server exit status %d after SIGTERM (log %s)\n", rc_stop, g_log);
    int errors = 0;
    for (int i = 0; i < nr; i++) errors += res[i].errors;
    if (errors)
        fprintf(stderr, "latency: %d requests failed (log %s)\n", errors, g_log);
    else {
        unlink(g_log);
        rmdir(tmp);
    }
    return errors || rc_stop != 0;
}
