/* large.c - make bench: large volumes. How fast a volume loads (GB/s, from disk and from the
 * page cache), how long its finishing scan and cell classes take, how the render time of one
 * view grows with the volume (128^3 ... 512^3 ... 512x512x2048 i16, 1 GiB), and that the server
 * loads, renders and serves the largest one.
 *
 * The volumes are made here, never committed: the real CT of `make data` (data/ct-head.raw,
 * 256x256x108 i16) resampled trilinearly onto each size - the cubes hold the whole head, the
 * 512 x 512 x N ones are the head at twice the resolution in x and y and in z (216 slices of
 * 0.75 mm), tiled along z, every other copy mirrored so that the seams are smooth - written as
 * raw samples with a detached NRRD header into a scratch directory (bench/out/large/ by
 * default), removed at the end unless --keep. Without the CT a synthetic head (a shell of
 * "bone" around "tissue") stands in.
 *
 * Per volume: the load through vol_load (the NRRD loader, pread into the sample buffer), first
 * from disk (the file's pages dropped from the page cache with posix_fadvise after writing and
 * syncing it) and then warm, each split into reading and the finishing scan (range, bricks,
 * histogram: the progress counters say when the read ended); then the coherent render of one
 * view (orthographic from azimuth 90, elevation 10, 512 x 512, the CT's skin and bone
 * materials) on a 2-thread pool: the first frame, which also builds the cell classes, and the
 * median of 3 after; its work (rays, brick steps, cells by class) and the time per unit of it.
 * Last, cohray-server ($COHRAY_BIN, default bin/) is started on the scratch directory with
 * --cache-mib 4096 and renders the largest volume over HTTP; its X-Cohray-Stats and
 * /api/volumes entry are reported. JSON in bench/out/large.json.
 *
 * usage: large [--max N] [--dir DIR] [--keep] [--no-server]
 *   --max N: only volumes of at most N million samples (default: all; the 1 GiB one is 537). */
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
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "../core/load.h"
#include "../core/render.h"
#include "../server/pool.h"

#define THREADS 2
#define SIDE    512

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

/* ---- the volumes ---- */

typedef struct spec {
    const char *name;
    int n[3];
    int tiled; /* 512 x 512 x N: the head at 2x, tiled along z */
} spec;

static const spec SPECS[] = {
    {"cube128", {128, 128, 128}, 0},         {"cube256", {256, 256, 256}, 0},
    {"cube512", {512, 512, 512}, 0},         {"ct512x512x1000", {512, 512, 1000}, 1},
    {"ct512x512x2048", {512, 512, 2048}, 1},
};
#define NSPECS ((int)(sizeof SPECS / sizeof *SPECS))

/* The source: the CT, or a synthetic head of the same shape. */
static vol *source(char err[256], int *real) {
    vol_raw_desc rd = {{256, 256, 108}, SIO_I16, 0, 0};
    vol_load_opts o = {NULL, &rd, {0.9570312, 0.9570312, 1.5}, 0};
    vol *v = vol_load("data/ct-head.raw", &o, err);
    *real = v != NULL;
    if (v) return v;
    v = vol_new(256, 256, 108, VOL_I16, 0.9570312, 0.9570312, 1.5, err);
    if (!v) return NULL;
    for (int k = 0; k < 108; k++)
        for (int j = 0; j < 256; j++)
            for (int i = 0; i < 256; i++) {
                double x = (i - 128) / 100.0, y = (j - 128) / 115.0, z = (k - 54) / 60.0;
                double r = sqrt(x * x + y * y + z * z);
                double h = r > 1      ? -1000
                           : r > 0.92 ? 1200 + 300 * sin(20 * x)
                                      : 40 + 20 * cos(9 * y);
                vol_set(v, vol_index(v, i, j, k), h);
            }
    if (vol_finish(v, err) != 0) {
        vol_free(v);
        return NULL;
    }
    return v;
}

/* Trilinear value of the source at (fractional) sample coordinates. */
static double src_at(const vol *s, double x, double y, double z) {
    int n[3] = {s->nx, s->ny, s->nz};
    double q[3] = {x, y, z}, f[3];
    int c[3];
    for (int a = 0; a < 3; a++) {
        if (q[a] < 0) q[a] = 0;
        if (q[a] > n[a] - 1) q[a] = n[a] - 1;
        c[a] = (int)q[a];
        if (c[a] > n[a] - 2) c[a] = n[a] - 2;
        f[a] = q[a] - c[a];
    }
    float k[8];
    vol_cell_corners(s, c[0], c[1], c[2], k);
    double a = k[0] + f[0] * (k[1] - k[0]), b = k[2] + f[0] * (k[3] - k[2]);
    double d = k[4] + f[0] * (k[5] - k[4]), e = k[6] + f[0] * (k[7] - k[6]);
    double ab = a + f[1] * (b - a), de = d + f[1] * (e - d);
    return ab + f[2] * (de - ab);
}

/* Writes spec sp as DIR/NAME.raw + DIR/NAME.nhdr; the raw file's pages are dropped from the
 * page cache after it is synced, so the next read comes from the disk. */
static int make_volume(const char *dir, const spec *sp, const vol *s, double sp_out[3],
                       double *gen_s) {
    double t0 = now_s();
    size_t plane = (size_t)sp->n[0] * sp->n[1], bytes = plane * sp->n[2] * 2;
    int16_t *row = malloc(plane * 2);
    if (!row) return -1;
    double fx, fy, fz;
    if (!sp->tiled) { /* the whole head onto n^3 */
        fx = (s->nx - 1.0) / (sp->n[0] - 1), fy = (s->ny - 1.0) / (sp->n[1] - 1);
        fz = (s->nz - 1.0) / (sp->n[2] - 1);
    } else { /* twice the resolution, tiled along z */
        fx = (s->nx - 1.0) / (sp->n[0] - 1), fy = (s->ny - 1.0) / (sp->n[1] - 1), fz = 0.5;
    }
    sp_out[0] = s->sx * fx, sp_out[1] = s->sy * fy, sp_out[2] = s->sz * fz;
    char path[600];
    snprintf(path, sizeof path, "%s/%s.raw", dir, sp->name);
    int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
        free(row);
        return -1;
    }
    int rc = 0;
    int tile = 2 * (s->nz - 1); /* slices per head copy at 0.75 mm */
    for (int k = 0; k < sp->n[2] && rc == 0; k++) {
        double z;
        if (!sp->tiled) {
            z = k * fz;
        } else {
            int t = k / tile, in = k % tile;
            z = (t % 2 ? tile - in : in) * fz; /* every other copy mirrored: smooth seams */
        }
        for (int j = 0; j < sp->n[1]; j++)
            for (int i = 0; i < sp->n[0]; i++)
                row[(size_t)j * sp->n[0] + i] = (int16_t)lrint(src_at(s, i * fx, j * fy, z));
        size_t off = 0;
        while (off < plane * 2) {
            ssize_t w = write(fd, (char *)row + off, plane * 2 - off);
            if (w <= 0) {
                rc = -1;
                break;
            }
            off += (size_t)w;
        }
    }
    if (rc == 0 && fdatasync(fd) != 0) rc = -1;
    posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED);
    close(fd);
    free(row);
    snprintf(path, sizeof path, "%s/%s.nhdr", dir, sp->name);
    FILE *h = fopen(path, "w");
    if (!h) return -1;
    fprintf(h,
            "NRRD0004\n# made by bench/large.c from the CT of make data\ntype: int16\n"
            "dimension: 3\nsizes: %d %d %d\nspacings: %.17g %.17g %.17g\nendian: little\n"
            "encoding: raw\ndata file: %s.raw\n",
            sp->n[0], sp->n[1], sp->n[2], sp_out[0], sp_out[1], sp_out[2], sp->name);
    if (fclose(h) != 0) rc = -1;
    *gen_s = now_s() - t0;
    (void)bytes;
    return rc;
}

/* ---- loading ---- */

typedef struct load_arg {
    const char *path;
    vol_progress prog;
    vol *v;
    char err[256];
    int done;
} load_arg;

static void *load_main(void *p) {
    load_arg *a = p;
    vol_load_opts o = {&a->prog, NULL, {0, 0, 0}, 0};
    a->v = vol_load(a->path, &o, a->err);
    __atomic_store_n(&a->done, 1, __ATOMIC_RELEASE);
    return NULL;
}

typedef struct load_times {
    double total, read, scan; /* seconds */
} load_times;

/* Loads path, watching the progress to split the read from the scan. */
static vol *timed_load(const char *path, load_times *t, char err[256]) {
    load_arg *a = calloc(1, sizeof *a);
    if (!a) return NULL;
    a->path = path;
    pthread_t th;
    double t0 = now_s(), t_read = -1;
    if (pthread_create(&th, NULL, load_main, a) != 0) {
        free(a);
        return NULL;
    }
    while (!__atomic_load_n(&a->done, __ATOMIC_ACQUIRE)) {
        uint64_t d = atomic_load(&a->prog.done), n = atomic_load(&a->prog.total);
        if (t_read < 0 && n > 0 && d >= n) t_read = now_s();
        struct timespec ts = {0, 200000};
        nanosleep(&ts, NULL);
    }
    pthread_join(th, NULL);
    double t1 = now_s();
    if (t_read < 0) t_read = t1;
    t->total = t1 - t0, t->read = t_read - t0, t->scan = t1 - t_read;
    vol *v = a->v;
    if (!v) snprintf(err, 256, "%s", a->err);
    free(a);
    return v;
}

/* ---- rendering ---- */

typedef struct frame_job {
    rc_frame *f;
    float *rgba;
    rc_stats *st;
    rc_scratch **scratch;
    int rows;
} frame_job;

static void tile_task(void *arg, int task, int worker) {
    frame_job *j = arg;
    int y0 = task * j->rows;
    rc_render_tile(j->f, y0, y0 + j->rows, j->rgba, &j->st[task], j->scratch[worker]);
}

static double render_frame(pool *p, rc_frame *f, float *rgba, rc_scratch **scratch, rc_stats *sum) {
    enum { ROWS = 8, TILES = SIDE / ROWS };
    rc_stats st[TILES];
    memset(st, 0, sizeof st);
    frame_job j = {f, rgba, st, scratch, ROWS};
    double t0 = now_s();
    if (pool_run(p, TILES, tile_task, &j) != 0) return -1;
    double t = now_s() - t0;
    memset(sum, 0, sizeof *sum);
    for (int i = 0; i < TILES; i++) rc_stats_add(sum, &st[i]);
    return t;
}

static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* ---- the server ---- */

static pid_t g_pid = -1;

static int wait_fd(int fd, short ev, double deadline) {
    for (;;) {
        double left = deadline - now_s();
        if (left <= 0) return 0;
        struct pollfd p = {fd, ev, 0};
        int r = poll(&p, 1, (int)(left * 1000) + 1);
        if (r > 0) return 1;
        if (r < 0 && errno != EINTR) return -1;
    }
}

static int start_server(const char *bin, const char *dir, const char *log, int *port) {
    char path[512];
    snprintf(path, sizeof path, "%s/cohray-server", bin);
    int pfd[2];
    if (pipe2(pfd, O_CLOEXEC) != 0) return -1;
    int lfd = open(log, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    pid_t pid = fork();
    if (pid == 0) {
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        dup2(pfd[1], 1);
        if (lfd >= 0) dup2(lfd, 2);
        execl(path, path, "--listen", "127.0.0.1:0", "--threads", "2", "--data-dir", dir,
              "--web-dir", "web", "--cache-mib", "4096", (char *)NULL);
        _exit(127);
    }
    close(pfd[1]);
    if (lfd >= 0) close(lfd);
    if (pid < 0) return -1;
    g_pid = pid;
    char line[256];
    size_t n = 0;
    double deadline = now_s() + 20;
    while (n < sizeof line - 1 && wait_fd(pfd[0], POLLIN, deadline) == 1) {
        ssize_t k = read(pfd[0], line + n, 1);
        if (k <= 0 || line[n] == '\n') break;
        n++;
    }
    line[n] = 0;
    close(pfd[0]); /* the server prints little more; a closed pipe costs it nothing */
    const char *pre = "cohray-server listening on http://127.0.0.1:";
    *port = strncmp(line, pre, strlen(pre)) ? 0 : atoi(line + strlen(pre));
    return *port > 0 ? 0 : -1;
}

static void stop_server(void) {
    if (g_pid <= 0) return;
    kill(g_pid, SIGTERM);
    int st;
    double deadline = now_s() + 30;
    while (waitpid(g_pid, &st, WNOHANG) != g_pid) {
        if (now_s() > deadline) {
            kill(g_pid, SIGKILL);
            waitpid(g_pid, &st, 0);
            break;
        }
        struct timespec ts = {0, 20000000};
        nanosleep(&ts, NULL);
    }
    g_pid = -1;
}

/* One HTTP request (Connection: close); the whole response into *out (malloc'd, headers and
 * body), its status returned (-1 on failure). */
static int http(int port, const char *method, const char *path, const char *body, char **out,
                double timeout_s) {
    *out = NULL;
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) return -1;
    struct sockaddr_in a = {0};
    a.sin_family = AF_INET;
    a.sin_port = htons((uint16_t)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, (struct sockaddr *)&a, sizeof a) != 0) {
        close(fd);
        return -1;
    }
    char head[512];
    size_t bl = body ? strlen(body) : 0;
    int hl = snprintf(head, sizeof head,
                      "%s %s HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n"
                      "Content-Type: application/json\r\nContent-Length: %zu\r\n\r\n",
                      method, path, bl);
    if (send(fd, head, (size_t)hl, MSG_NOSIGNAL) != hl ||
        (bl && send(fd, body, bl, MSG_NOSIGNAL) != (ssize_t)bl)) {
        close(fd);
        return -1;
    }
    size_t n = 0, cap = 1 << 16;
    char *b = malloc(cap + 1);
    double deadline = now_s() + timeout_s;
    while (b && wait_fd(fd, POLLIN, deadline) == 1) {
        if (n == cap) {
            char *q = realloc(b, 2 * cap + 1);
            if (!q) break;
            b = q, cap *= 2;
        }
        ssize_t k = recv(fd, b + n, cap - n, 0);
        if (k <= 0) break;
        n += (size_t)k;
    }
    close(fd);
    if (!b) return -1;
    b[n] = 0;
    *out = b;
    int status = -1;
    sscanf(b, "HTTP/1.%*d %d", &status);
    return status;
}

/* The number after "key": in text (the first one), NAN when missing. */
static double num_after(const char *text, const char *key) {
    char k[80];
    snprintf(k, sizeof k, "\"%s\":", key);
    const char *p = text ? strstr(text, k) : NULL;
    return p ? strtod(p + strlen(k), NULL) : NAN;
}

/* ---- main ---- */

typedef struct result {
    const char *name;
    int n[3];
    double gb, gen_s;
    load_times cold, warm;
    double first_ms, render_ms, cls_mib;
    rc_stats st;
} result;

int main(int argc, char **argv) {
    double max_ms = 1e30;
    const char *dir = "bench/out/large";
    int keep = 0, server = 1;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--max") && i + 1 < argc)
            max_ms = atof(argv[++i]);
        else if (!strcmp(argv[i], "--dir") && i + 1 < argc)
            dir = argv[++i];
        else if (!strcmp(argv[i], "--keep"))
            keep = 1;
        else if (!strcmp(argv[i], "--no-server"))
            server = 0;
        else {
            fprintf(stderr, "usage: large [--max MILLION_SAMPLES] [--dir DIR] [--keep] "
                            "[--no-server]\n");
            return 2;
        }
    }
    mkdir("bench/out", 0755);
    if (mkdir(dir, 0755) != 0 && errno != EEXIST) {
        fprintf(stderr, "large: %s: %s\n", dir, strerror(errno));
        return 1;
    }
    char err[256];
    int real = 0;
    vol *src = source(err, &real);
    if (!src) {
        fprintf(stderr, "large: no source volume: %s\n", err);
        return 1;
    }
    pool *p = pool_new(THREADS, 0, err);
    rc_scratch *scratch[THREADS];
    for (int i = 0; i < THREADS; i++) scratch[i] = rc_scratch_new();
    float *rgba = malloc((size_t)SIDE * SIDE * 4 * sizeof(float));
    if (!p || !rgba) {
        fprintf(stderr, "large: %s\n", p ? "out of memory" : err);
        return 1;
    }
    mat m[2] = {{-500, 200, {0.9f, 0.6f, 0.5f}, 0.02}, {300, 4000, {1.0f, 1.0f, 0.95f}, 0.5}};
    mat_set ms;
    if (mat_set_init(&ms, m, 2, err) != 0) return 1;
    printf("large volumes (%s, i16): load from disk and warm, the finishing scan, one view "
           "(ortho az 90 el 10, %dx%d, coherent, %d threads)\n",
           real ? "the CT of make data resampled" : "a synthetic head", SIDE, SIDE, THREADS);
    printf("%-16s %8s %7s | %-25s | %-25s | %9s %9s %7s | %10s %8s %8s\n", "volume", "MiB",
           "make s", "load cold: s, GB/s (scan)", "load warm: s, GB/s (scan)", "1st ms", "frame ms",
           "cls MiB", "cells M", "ns/cell", "ms/Msmp");
    result res[NSPECS];
    int nres = 0, rc = 0;
    for (int si = 0; si < NSPECS; si++) {
        const spec *sp = &SPECS[si];
        double msamples = (double)sp->n[0] * sp->n[1] * sp->n[2] / 1e6;
        if (msamples > max_ms) continue;
        result *r = &res[nres];
        memset(r, 0, sizeof *r);
        r->name = sp->name;
        memcpy(r->n, sp->n, sizeof r->n);
        r->gb = msamples * 2e6 / 1e9;
        double spacing[3];
        if (make_volume(dir, sp, src, spacing, &r->gen_s) != 0) {
            fprintf(stderr, "large: cannot write %s in %s: %s\n", sp->name, dir, strerror(errno));
            rc = 1;
            break;
        }
        char path[600];
        snprintf(path, sizeof path, "%s/%s.nhdr", dir, sp->name);
        vol *v = timed_load(path, &r->cold, err);
        vol_free(v);
        v = timed_load(path, &r->warm, err);
        if (!v) {
            fprintf(stderr, "large: %s: %s\n", path, err);
            rc = 1;
            break;
        }
        cam_params cp;
        cam_params_default(&cp);
        cp.azimuth = 90, cp.elevation = 10;
        cam_params_set_volume(&cp, v);
        rc_options o;
        rc_options_default(&o);
        rc_frame f;
        double t0 = now_s();
        if (rc_frame_init(&f, v, &cp, &ms, &o, SIDE, SIDE, err) != 0) {
            fprintf(stderr, "large: %s: %s\n", sp->name, err);
            vol_free(v);
            rc = 1;
            break;
        }
        rc_stats st;
        /* The frame set-up (the brick classes) and the first frame (its cells' classes, filled
         * as rays first meet them) together. */
        render_frame(p, &f, rgba, scratch, &st);
        double first = now_s() - t0;
        double t[3];
        for (int k = 0; k < 3; k++) t[k] = render_frame(p, &f, rgba, scratch, &st);
        qsort(t, 3, sizeof *t, cmp_d);
        r->first_ms = first * 1e3, r->render_ms = t[1] * 1e3, r->st = st;
        r->cls_mib = (double)cls_bytes(f.cls) / 1048576;
        rc_frame_destroy(&f);
        vol_free(v);
        double cells = (double)(st.cells_blank + st.cells_voxel + st.cells_complex);
        printf("%-16s %8.0f %7.1f | %6.2f s %5.2f GB/s (%4.2f) | %6.2f s %5.2f GB/s (%4.2f) | "
               "%9.0f %9.1f %7.0f | %10.2f %8.1f %8.2f\n",
               sp->name, r->gb * 1e9 / 1048576, r->gen_s, r->cold.total, r->gb / r->cold.read,
               r->cold.scan, r->warm.total, r->gb / r->warm.read, r->warm.scan, r->first_ms,
               r->render_ms, r->cls_mib, cells / 1e6, cells > 0 ? r->render_ms * 1e6 / cells : 0,
               r->render_ms / msamples);
        fflush(stdout);
        nres++;
    }
    printf("GB/s is of the read alone (until the progress says every byte is in); (scan) is the "
           "finishing scan in s; 1st ms includes the cell classes; ns/cell is per cell visited; "
           "ms/Msmp per million samples.\n");

    /* The server: the largest volume loaded, rendered and served. */
    double srv_load = NAN, srv_render = NAN, srv_bytes = NAN;
    int srv_status = 0;
    if (server && nres > 0 && rc == 0) {
        const char *bin = getenv("COHRAY_BIN");
        if (!bin || !*bin) bin = "bin";
        char log[600];
        snprintf(log, sizeof log, "%s/server.log", dir);
        int port = 0;
        const char *id = res[nres - 1].name;
        if (start_server(bin, dir, log, &port) == 0) {
            char body[512], *out = NULL, path[256];
            snprintf(body, sizeof body,
                     "{\"volume\": \"%s\", \"width\": %d, \"height\": %d, \"camera\": "
                     "{\"azimuth\": 90, \"elevation\": 10}, \"materials\": [{\"range\": [-500, "
                     "200], \"color\": [0.9, 0.6, 0.5], \"extinction\": 0.02}, {\"range\": [300, "
                     "4000], \"color\": [1, 1, 0.95], \"extinction\": 0.5}], \"format\": "
                     "\"jpeg\"}",
                     id, SIDE, SIDE);
            double t0 = now_s();
            srv_status = http(port, "POST", "/api/render", body, &out, 600);
            double wall = now_s() - t0;
            srv_load = num_after(out, "load"), srv_render = num_after(out, "render");
            free(out);
            snprintf(path, sizeof path, "/api/volumes/%s", id);
            if (http(port, "GET", path, NULL, &out, 30) == 200) srv_bytes = num_after(out, "bytes");
            free(out);
            printf("server: POST /api/render %s -> %d in %.1f s (load %.0f ms, render %.0f ms); "
                   "the entry holds %.0f MiB (samples, bricks, histogram, cell classes)\n",
                   id, srv_status, wall, srv_load, srv_render, srv_bytes / 1048576);
            stop_server();
            if (srv_status != 200) rc = 1;
        } else {
            fprintf(stderr, "large: cohray-server did not start (log %s)\n", log);
            rc = 1;
        }
    }

    FILE *j = fopen("bench/out/large.json", "w");
    if (j) {
        fprintf(j, "{\"source\": \"%s\", \"volumes\": [\n", real ? "ct-head" : "synthetic");
        for (int i = 0; i < nres; i++) {
            const result *r = &res[i];
            double cells = (double)(r->st.cells_blank + r->st.cells_voxel + r->st.cells_complex);
            fprintf(j,
                    "  {\"name\": \"%s\", \"dims\": [%d, %d, %d], \"gb\": %.4f, "
                    "\"cold\": {\"s\": %.4f, \"read_s\": %.4f, \"scan_s\": %.4f, \"gb_s\": %.3f}, "
                    "\"warm\": {\"s\": %.4f, \"read_s\": %.4f, \"scan_s\": %.4f, \"gb_s\": %.3f}, "
                    "\"first_frame_ms\": %.2f, \"frame_ms\": %.2f, \"classes_mib\": %.1f, "
                    "\"rays_hit\": %llu, \"cells\": %.0f, \"bricks_skipped\": %llu}%s\n",
                    r->name, r->n[0], r->n[1], r->n[2], r->gb, r->cold.total, r->cold.read,
                    r->cold.scan, r->gb / r->cold.read, r->warm.total, r->warm.read, r->warm.scan,
                    r->gb / r->warm.read, r->first_ms, r->render_ms, r->cls_mib,
                    (unsigned long long)r->st.rays_hit, cells,
                    (unsigned long long)r->st.bricks_skipped, i + 1 < nres ? "," : "");
        }
        fprintf(j,
                "], \"server\": {\"status\": %d, \"load_ms\": %.1f, \"render_ms\": %.1f, "
                "\"bytes\": %.0f}}\n",
                srv_status, isfinite(srv_load) ? srv_load : -1,
                isfinite(srv_render) ? srv_render : -1, isfinite(srv_bytes) ? srv_bytes : -1);
        fclose(j);
    }
    if (!keep)
        for (int si = 0; si < NSPECS; si++) {
            char path[600];
            snprintf(path, sizeof path, "%s/%s.raw", dir, SPECS[si].name);
            unlink(path);
            snprintf(path, sizeof path, "%s/%s.nhdr", dir, SPECS[si].name);
            unlink(path);
        }
    for (int i = 0; i < THREADS; i++) rc_scratch_free(scratch[i]);
    free(rgba);
    pool_free(p);
    vol_free(src);
    return rc;
}
