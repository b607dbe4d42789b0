/* render_main.c - cohray-render: one render request from the command line.
 *
 * Reads the same request JSON the server takes (a file or stdin), loads the volume, renders it
 * on the same tile pool the server uses, writes the image and prints the stats JSON. Progress
 * goes to stderr while a render takes longer than half a second. */
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

#include "../core/load.h"
#include "../proto/encode.h"
#include "../proto/request.h"
#include "../proto/stats.h"
#include "../core/stack_load.h"
#include "job.h"
#include "pool.h"

#define MAX_REQUEST (1 << 20)

static void usage(FILE *f) {
    fprintf(f,
            "usage: cohray-render [options] [REQUEST.json | -]\n"
            "Renders a cohray request (JSON, the body POST /api/render takes) and prints its\n"
            "stats as JSON. Reads stdin when REQUEST is - or missing.\n"
            "  -o FILE          write the image (format: the request's \"format\", else from\n"
            "                   FILE's extension .png .jpg .jpeg .exr .raw, else png)\n"
            "  --threads N      worker threads (default: one per core)\n"
            "  --tile-rows N    scanlines per tile when the request has no tile_rows (default 8)\n"
            "  --stats FILE     write the stats JSON to FILE instead of stdout\n"
            "  --quiet          no progress on stderr\n"
            "  -h, --help       this text\n");
}

static char *read_all(FILE *f, size_t *len, char err[256]) {
    size_t cap = 4096, n = 0;
    char *buf = malloc(cap);
    if (!buf) return snprintf(err, 256, "out of memory"), NULL;
    for (;;) {
        if (n == cap) {
            if (cap >= MAX_REQUEST) {
                free(buf);
                snprintf(err, 256, "request larger than %d bytes", MAX_REQUEST);
                return NULL;
            }
            char *nb = realloc(buf, cap * 2);
            if (!nb) return free(buf), snprintf(err, 256, "out of memory"), NULL;
            buf = nb;
            cap *= 2;
        }
        size_t r = fread(buf + n, 1, cap - n, f);
        n += r;
        if (r == 0) break;
    }
    if (ferror(f)) {
        free(buf);
        snprintf(err, 256, "read error");
        return NULL;
    }
    *len = n;
    return buf;
}

static int format_from_name(const char *path, req_format *f) {
    const char *dot = strrchr(path, '.');
    if (!dot) return -1;
    return proto_format_parse(dot + 1, f);
}

static int parse_int(const char *s, int lo, int hi, int *out) {
    char *end;
    long v = strtol(s, &end, 10);
    if (*s == 0 || *end != 0 || v < lo || v > hi) return -1;
    *out = (int)v;
    return 0;
}

/* The load runs on its own thread so this one can show how far it has got. */
typedef struct load_arg {
    const char *spec;
    vol_progress prog;
    vol *v;
    char err[256];
    atomic_int done;
} load_arg;

static void *load_thread(void *p) {
    load_arg *a = p;
    vol_load_opts o = {.progress = &a->prog};
    a->v = vol_load(a->spec, &o, a->err);
    atomic_store(&a->done, 1);
    return NULL;
}

static vol *load_with_progress(const char *spec, int quiet, char err[256]) {
    load_arg *a = calloc(1, sizeof *a);
    pthread_t t;
    if (a) a->spec = spec;
    if (!a || pthread_create(&t, NULL, load_thread, a) != 0) {
        free(a);
        snprintf(err, 256, "%.200s: cannot start the load", spec);
        return NULL;
    }
    double start = job_now();
    int shown = 0;
    double next = start + 0.5; /* a load that takes longer than this shows its progress */
    while (!atomic_load(&a->done)) {
        struct timespec ts = {0, 2 * 1000 * 1000};
        nanosleep(&ts, NULL);
        uint64_t d = atomic_load(&a->prog.done), n = atomic_load(&a->prog.total);
        if (!quiet && n > 0 && job_now() > next && !atomic_load(&a->done)) {
            next = job_now() + 0.2;
            fprintf(stderr, "\rloading: %.1f of %.1f MiB (%.0f%%)", d / 1048576.0, n / 1048576.0,
                    100.0 * (double)d / (double)n);
            shown = 1;
        }
    }
    pthread_join(t, NULL);
    if (shown) fprintf(stderr, "\rloading: done%30s\n", "");
    vol *v = a->v;
    if (!v) snprintf(err, 256, "%s", a->err);
    free(a);
    return v;
}

int main(int argc, char **argv) {
    const char *in = NULL, *out = NULL, *stats_path = NULL;
    int threads = 0, tile_rows = 8, quiet = 0;
    stack_set_reader(enc_stack_reader()); /* image stacks: OpenImageIO, through proto/ */
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "-o") && i + 1 < argc) {
            out = argv[++i];
        } else if (!strcmp(a, "--threads") && i + 1 < argc) {
            if (parse_int(argv[++i], 1, 1024, &threads)) {
                fprintf(stderr, "cohray-render: --threads must be a whole number in 1..1024\n");
                return 2;
            }
        } else if (!strcmp(a, "--tile-rows") && i + 1 < argc) {
            if (parse_int(argv[++i], 1, 1 << 20, &tile_rows)) {
                fprintf(stderr, "cohray-render: --tile-rows must be a whole number >= 1\n");
                return 2;
            }
        } else if (!strcmp(a, "--stats") && i + 1 < argc) {
            stats_path = argv[++i];
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (a[0] == '-' && a[1] != 0) {
            fprintf(stderr, "cohray-render: unknown option %s (or missing value)\n", a);
            usage(stderr);
            return 2;
        } else if (!in) {
            in = a;
        } else {
            fprintf(stderr, "cohray-render: more than one request file given\n");
            return 2;
        }
    }
    char err[256] = "", field[64] = "";
    FILE *f = (!in || !strcmp(in, "-")) ? stdin : fopen(in, "rb");
    if (!f) {
        fprintf(stderr, "cohray-render: %s: cannot open: %m\n", in);
        return 1;
    }
    size_t len = 0;
    char *body = read_all(f, &len, err);
    if (f != stdin) fclose(f);
    if (!body) {
        fprintf(stderr, "cohray-render: %s: %s\n", in ? in : "stdin", err);
        return 1;
    }
    proto_request req;
    int rc = proto_request_parse(body, len, &req, err, field);
    free(body);
    if (rc) {
        fprintf(stderr, "cohray-render: bad request: %s\n", err);
        return 1;
    }
    _Static_assert((int)REQ_FMT_RAW == (int)ENC_RAW && (int)REQ_FMT_JPEG == (int)ENC_JPEG,
                   "formats");
    req_format fmt = req.format;
    if (out && !req.format_given && format_from_name(out, &fmt) != 0) fmt = REQ_FMT_PNG;

    double t0 = job_now();
    vol *v = load_with_progress(req.volume, quiet, err);
    if (!v) {
        fprintf(stderr, "cohray-render: volume: %s\n", err);
        return 1;
    }
    double load_ms = (job_now() - t0) * 1e3;
    pool *p = pool_new(threads, 0, err);
    if (!p) {
        fprintf(stderr, "cohray-render: %s\n", err);
        vol_free(v);
        return 1;
    }
    int status = 1;
    unsigned char *img = NULL;
    size_t img_len = 0;
    char *json = NULL;
    job j;
    if (job_init(&j, v, &req, tile_rows, pool_threads(p), NULL, err)) {
        fprintf(stderr, "cohray-render: %s\n", err);
        job_destroy(&j);
        goto done;
    }
    if (job_start(&j, p, NULL, NULL)) {
        fprintf(stderr, "cohray-render: the pool refused the job\n");
        job_destroy(&j);
        goto done;
    }
    int shown = 0;
    double start = job_now();
    while (!job_wait(&j, 0.2)) {
        if (!quiet && job_now() - start > 0.5) {
            fprintf(stderr, "\rrendering: %d/%d tiles (%.0f%%)", atomic_load(&j.tiles_done),
                    j.ntiles, 100 * job_progress(&j));
            shown = 1;
        }
    }
    if (shown) fprintf(stderr, "\rrendering: %d/%d tiles (100%%)\n", j.ntiles, j.ntiles);
    rc_stats total;
    proto_timing t = {0};
    job_summary(&j, &total, &t);
    t.load_ms = load_ms;
    t.queue_ms = 0; /* the CLI queues nothing before the pool */
    double te = job_now();
    if (out) {
        if (enc_encode((enc_format)fmt, j.rgba, req.width, req.height, req.quality, &img, &img_len,
                       err) ||
            enc_write_file(out, img, img_len, err)) {
            fprintf(stderr, "cohray-render: %s: %s\n", out, err);
            job_destroy(&j);
            goto done;
        }
    }
    t.encode_ms = (job_now() - te) * 1e3;
    t.total_ms = (job_now() - t0) * 1e3;
    job_destroy(&j);
    json = proto_stats_json(&total, &t);
    if (!json) {
        fprintf(stderr, "cohray-render: out of memory\n");
        goto done;
    }
    FILE *sf = stats_path ? fopen(stats_path, "w") : stdout;
    if (!sf) {
        fprintf(stderr, "cohray-render: %s: cannot write: %m\n", stats_path);
        goto done;
    }
    fprintf(sf, "%s\n", json);
    if (sf != stdout) fclose(sf);
    status = 0;
done:
    free(json);
    free(img);
    pool_free(p);
    vol_free(v);
    return status;
}
