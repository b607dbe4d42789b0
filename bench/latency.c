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
 * The HTTP client and the server's start and stop are tests/http_client.h, shared with
 * tests/test_server.c (plain POSIX sockets), so it measures the server as any HTTP client sees
 * it. */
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

#include "../tests/http_client.h"

#define THREADS 2      /* server worker threads */
#define RUN_MS  5000.0 /* time cap per configuration */
#define WARMUP  2
#define MAX_REQ 64 /* max(20, 4·16) */

/* One POST of body to /api/render on its own connection (tests/http_client.h); the stats
 * header into rp->stats. Returns 0 on a complete response. */
typedef struct reply {
    int status;
    size_t body_len;
    char stats[4096]; /* X-Cohray-Stats, "" when absent */
} reply;

static int post_render(int port, const char *body, reply *rp, double timeout_ms) {
    memset(rp, 0, sizeof *rp);
    hc_resp r;
    int rc = hc_exchange(port, "POST", "/api/render", NULL, body, strlen(body), &r, timeout_ms);
    if (rc == 0) {
        rp->status = r.status;
        rp->body_len = r.len;
        hc_header(&r, "X-Cohray-Stats", rp->stats, sizeof rp->stats);
    }
    hc_resp_free(&r);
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

static hc_server g_srv;
static char g_log[256];

static int start_server(const char *bin, const char *data_dir, int *port) {
    char path[512], threads[16], err[256] = "";
    snprintf(path, sizeof path, "%s/cohray-server", bin);
    snprintf(threads, sizeof threads, "%d", THREADS);
    /* --max-queue 64: the c = 16 runs measure queueing, not the default queue bound. */
    const char *argv[] = {path,    "--listen",    "127.0.0.1:0", "--threads",
                          threads, "--data-dir",  data_dir,      "--web-dir",
                          "web",   "--max-queue", "64",          NULL};
    if (hc_server_start(&g_srv, argv, g_log, 20000, err) != 0) {
        fprintf(stderr, "latency: %s: %s; log: %s\n", path, err, g_log);
        return -1;
    }
    *port = g_srv.port;
    return 0;
}

/* The server's CPU seconds so far (utime + stime from /proc), to show how many cores it
 * actually got: on a shared machine a run can be starved, and the throughput ratios mean
 * little then. NAN when unreadable. */
static double server_cpu_s(void) {
    char path[64], b[1024];
    snprintf(path, sizeof path, "/proc/%d/stat", (int)g_srv.pid);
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
    return g_srv.pid > 0 ? hc_server_stop(&g_srv, 30000) : -1;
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
        if (i >= r->total || hc_now_ms() - r->t0 > RUN_MS) break;
        reply rp;
        double t = hc_now_ms();
        int ok = post_render(r->port, r->body, &rp, 60000) == 0;
        sample *s = &r->s[i];
        s->ms = hc_now_ms() - t;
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
    r->t0 = hc_now_ms();
    for (int c = 0; c < res->conc; c++) pthread_create(&th[c], NULL, client_main, r);
    for (int c = 0; c < res->conc; c++) pthread_join(th[c], NULL);
    double wall = hc_now_ms() - r->t0;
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
