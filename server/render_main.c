/* render_main.c - cohray-render: render requests from the command line, one or a batch.
 *
 * One request: reads the request JSON the server takes (a file or stdin), loads the volume,
 * renders it on the same tile pool the server uses, writes the image and prints the stats JSON.
 * A batch (--batch FILE|-): one {"output": FILE, "request": {...}} per line (README "Batch
 * mode"), all in one process on one pool, each volume loaded once and kept by its spec while the
 * volumes kept fit in --cache-mib; one result JSON line per request on stdout, in input order,
 * and a line that fails (bad JSON, a bad field, a volume that cannot load, an output that cannot
 * be written) is reported with its line number and field while the others still render.
 *
 * Start-up is cheap on purpose: PNG and JPEG are written through libpng and libjpeg, and
 * OpenImageIO (EXR, image stacks) is a module opened only when a request needs it
 * (proto/encode.h). Progress goes to stderr while a load or a render takes longer than half a
 * second, and for a batch that runs longer than that. Single-threaded apart from the pool and
 * the load thread; everything allocated here is freed before exit. */
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "../core/load.h"
#include "../core/stack_load.h"
#include "../proto/encode.h"
#include "../proto/reply.h"
#include "../proto/request.h"
#include "../proto/stats.h"
#include "cache.h"
#include "clock.h"
#include "job.h"
#include "pool.h"

#define MAX_REQUEST   (1 << 20) /* bytes of one request, or of one batch line */
#define DEFAULT_CACHE 1024      /* MiB of volumes a batch keeps between lines */

static void usage(FILE *f) {
    fprintf(
        f,
        "usage: cohray-render [options] [REQUEST.json | -]\n"
        "       cohray-render [options] --preset PRESET.json\n"
        "       cohray-render [options] --batch FILE|-\n"
        "Renders a cohray request (JSON, the body POST /api/render takes) and prints its\n"
        "stats as JSON. Reads stdin when REQUEST is - or missing.\n"
        "  -o FILE          write the image (format: the request's \"format\", else from\n"
        "                   FILE's extension .png .jpg .jpeg .exr .raw, else png)\n"
        "  --preset FILE    render a viewer preset (config/presets/*.json): a request\n"
        "                   with a \"name\" and mostly without a size (give --size)\n"
        "  --size WxH       the image size, over the request's or preset's own\n"
        "  --data-dir DIR   a \"volume\" that names no file is a volume id, as the server\n"
        "                   names the files of DIR (\"ct-head\" for ct-head.nhdr)\n"
        "  --batch FILE|-   render many requests in one process, one JSON object per line:\n"
        "                     {\"output\": \"a.png\", \"request\": {...}}\n"
        "                   (\"output\" optional, chosen as with -o; blank lines and lines\n"
        "                   starting with # are skipped). Prints one line per request:\n"
        "                     {\"line\":N,\"output\":..,\"volume_cached\":..,\"stats\":{..}}\n"
        "                   or {\"line\":N,\"output\":..,\"error\":..,\"field\":..}, the error\n"
        "                   also on stderr as FILE:N. Each volume is loaded once and kept\n"
        "                   (by its spec) while the kept volumes fit in --cache-mib.\n"
        "                   Exit status 1 if any line failed.\n"
        "  --cache-mib N    batch: memory for the volumes kept between lines (default %d)\n"
        "  --threads N      worker threads (default: one per core)\n"
        "  --tile-rows N    scanlines per tile when the request has no tile_rows (default 8)\n"
        "  --stats FILE     write the stats JSON (batch: the result lines) to FILE, not stdout\n"
        "  --quiet          no progress on stderr\n"
        "  -h, --help       this text\n"
        "OpenImageIO (EXR output, image stacks) is loaded only when needed, from\n"
        "%s (COHRAY_IMAGE_MODULE overrides).\n",
        DEFAULT_CACHE, enc_module_path());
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
    double start = clk_now();
    int shown = 0;
    double next = start + 0.5; /* a load that takes longer than this shows its progress */
    while (!atomic_load(&a->done)) {
        struct timespec ts = {0, 2 * 1000 * 1000};
        nanosleep(&ts, NULL);
        uint64_t d = atomic_load(&a->prog.done), n = atomic_load(&a->prog.total);
        uint64_t sd = atomic_load(&a->prog.fin_done), sn = atomic_load(&a->prog.fin_total);
        if (!quiet && n > 0 && clk_now() > next && !atomic_load(&a->done)) {
            next = clk_now() + 0.2;
            /* Then the scan for the value range, bricks and histogram (progress.h). */
            if (d >= n && sn > 0)
                fprintf(stderr, "\rloading: %.1f MiB read, scanning %.0f%%  ", n / 1048576.0,
                        100.0 * (double)sd / (double)sn);
            else
                fprintf(stderr, "\rloading: %.1f of %.1f MiB (%.0f%%)", d / 1048576.0,
                        n / 1048576.0, 100.0 * (double)d / (double)n);
            shown = 1;
        }
    }
    pthread_join(t, NULL);
    if (shown) fprintf(stderr, "\rloading: done%30s\n", "");
    vol *v = a->v;
    if (!v) snprintf(err, 256, "%s", a->err);
    free(a);
    /* What the loader accepted but a user should know, on stderr whatever --quiet says (the
     * stats' "volume.warnings" hold them too). */
    for (int i = 0; v && i < v->nwarn; i++)
        fprintf(stderr, "cohray-render: warning: %s: %s\n", spec, v->warn[i]);
    return v;
}

/* Renders req on v, writes the image to out (NULL: none) and returns the stats JSON (caller
 * frees), or NULL with err and field: "" for the render, "output" for the image file. t0 is
 * when the request's work began (before its load); load_ms what the load took. classes: v's
 * shared cell classes (a batch keeps them with the volume), or NULL for the frame's own. */
static char *render_request(pool *p, const proto_request *req, const vol *v, cls_set *classes,
                            const char *out, int tile_rows, int show_progress, double t0,
                            double load_ms, char err[256], char field[64]) {
    _Static_assert((int)REQ_FMT_RAW == (int)ENC_RAW && (int)REQ_FMT_JPEG == (int)ENC_JPEG,
                   "formats");
    field[0] = '\0';
    req_format fmt = req->format;
    if (out && !req->format_given && format_from_name(out, &fmt) != 0) fmt = REQ_FMT_PNG;
    job j;
    cls_table *cls = NULL;
    if (classes && req->opt.algorithm == RC_COHERENT && rc_uses_classes(req->opt.mode)) {
        size_t added, freed;
        char cerr[256];
        mat_set model;
        rc_traversal_model(&req->mats, &req->opt, &model);
        cls = cls_set_acquire(classes, &model, &added, &freed, cerr); /* NULL: own */
    }
    if (job_init(&j, v, req, tile_rows, pool_threads(p), cls, err)) {
        job_destroy(&j);
        cls_set_release(classes, cls, CACHE_CLASSES_KEEP);
        return NULL;
    }
    if (job_start(&j, p, NULL, NULL)) {
        snprintf(err, 256, "the pool refused the job");
        job_destroy(&j);
        cls_set_release(classes, cls, CACHE_CLASSES_KEEP);
        return NULL;
    }
    int shown = 0;
    double start = clk_now();
    while (!job_wait(&j, 0.2)) {
        if (show_progress && clk_now() - start > 0.5) {
            fprintf(stderr, "\rrendering: %d/%d tiles (%.0f%%)", atomic_load(&j.tiles_done),
                    j.ntiles, 100 * job_progress(&j));
            shown = 1;
        }
    }
    if (shown) fprintf(stderr, "\rrendering: %d/%d tiles (100%%)\n", j.ntiles, j.ntiles);
    rc_stats total;
    proto_timing t = {0};
    job_summary(&j, &total, &t);
    cls_set_release(classes, cls, CACHE_CLASSES_KEEP); /* the render is done with them */
    t.load_ms = load_ms;
    t.queue_ms = 0; /* the CLI queues nothing before the pool */
    double te = clk_now();
    if (out) {
        unsigned char *img = NULL;
        size_t img_len = 0;
        char e[256];
        int rc = enc_encode_depth((enc_format)fmt, j.rgba, j.depth, req->width, req->height,
                                  req->quality, &img, &img_len, e);
        if (rc) snprintf(err, 256, "%.100s: %.150s", out, e);
        /* enc_write_file's message starts "write FILE: ". */
        if (rc == 0 && (rc = enc_write_file(out, img, img_len, e)) != 0)
            snprintf(err, 256, "%s", e);
        free(img);
        if (rc) {
            snprintf(field, 64, "output");
            job_destroy(&j);
            return NULL;
        }
    }
    t.encode_ms = (clk_now() - te) * 1e3;
    t.total_ms = (clk_now() - t0) * 1e3;
    job_destroy(&j);
    char *json = proto_stats_json(&total, &t);
    if (!json) snprintf(err, 256, "out of memory");
    return json;
}

/* Where cohray-render finds volumes by id (--data-dir): the server's catalog of that directory,
 * scanned the first time a request names a volume that is no file (cache_new; it never loads
 * anything here). */
typedef struct vol_ids {
    const char *dir; /* NULL: volumes are paths and phantoms only */
    pool *p;
    cache *c; /* NULL until needed */
} vol_ids;

/* A "volume" that names no file or directory and could be an id, looked up as one: replaced by
 * the spec its entry loads from. Anything else (a path, a phantom, "DIR#series=3") goes to the
 * loader as it is. Returns 0, or -1 with err. */
static int resolve_volume(vol_ids *ids, char volume[REQ_MAX_VOLUME], char err[256]) {
    struct stat st;
    if (stat(volume, &st) == 0 || !cache_safe_name(volume)) return 0;
    if (!ids->dir) {
        if (strchr(volume, '.')) return 0; /* x.nrrd: the loader's "cannot open" says more */
        snprintf(err, 256, "%.180s: no such file (a volume id? --data-dir DIR finds those)",
                 volume);
        return -1;
    }
    char e[256];
    if (!ids->c && !(ids->c = cache_new(ids->p, ids->dir, 0, e))) {
        snprintf(err, 256, "%.60s: %.190s", volume, e);
        return -1;
    }
    char spec[REQ_MAX_VOLUME];
    cache_info info;
    if (cache_entry_spec(ids->c, volume, spec, sizeof spec, e) != 0) {
        if (cache_get(ids->c, volume, &info) == 0)
            snprintf(err, 256, "%.250s", e);
        else
            snprintf(err, 256, "%.100s: no such file, and no volume of %.100s has that id", volume,
                     ids->dir);
        return -1;
    }
    memcpy(volume, spec, strlen(spec) + 1);
    return 0;
}

static int render_one(pool *p, const char *in, int preset, const int size[2], vol_ids *ids,
                      const char *out, const char *stats_path, int tile_rows, int quiet) {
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
    int rc = proto_request_parse_cli(body, len, preset, size[0], size[1], &req, err, field);
    free(body);
    if (rc) {
        int no_size = !size[0] && (!strcmp(field, "width") || !strcmp(field, "height")) &&
                      strstr(err, " is required");
        fprintf(stderr, "cohray-render: bad %s: %s%s\n", preset ? "preset" : "request", err,
                no_size ? " (or give --size WxH)" : "");
        return 1;
    }
    if (resolve_volume(ids, req.volume, err)) {
        fprintf(stderr, "cohray-render: volume: %s\n", err);
        return 1;
    }
    double t0 = clk_now();
    vol *v = load_with_progress(req.volume, quiet, err);
    if (!v) {
        fprintf(stderr, "cohray-render: volume: %s\n", err);
        return 1;
    }
    double load_ms = (clk_now() - t0) * 1e3;
    int status = 1;
    char *json = render_request(p, &req, v, NULL, out, tile_rows, !quiet, t0, load_ms, err, field);
    if (!json) {
        fprintf(stderr, "cohray-render: %s\n", err);
    } else {
        FILE *sf = stats_path ? fopen(stats_path, "w") : stdout;
        if (!sf) {
            fprintf(stderr, "cohray-render: %s: cannot write: %m\n", stats_path);
        } else {
            fprintf(sf, "%s\n", json);
            if (sf != stdout) fclose(sf);
            status = 0;
        }
    }
    free(json);
    vol_free(v);
    return status;
}

/* ---- batch ------------------------------------------------------------------------------------
 */

/* The volumes a batch keeps, by spec (the request's "volume" as written, or the spec its id
 * resolved to with --data-dir), least recently used
 * first out once their footprint passes the budget. */
typedef struct kept {
    char spec[REQ_MAX_VOLUME];
    vol *v;
    cls_set *classes; /* its cell classes, shared by the lines that render it (NULL: none) */
    size_t bytes;
    unsigned long used; /* the table's clock when last used */
} kept;

typedef struct vol_table {
    kept *e;
    int n, cap;
    size_t bytes, budget;
    unsigned long clock;
    int loads; /* volumes loaded, for the summary */
} vol_table;

/* The kept volume for spec: kept already (*cached = 1, *load_ms = 0) or loaded now. Returns NULL
 * with err when it cannot load. The entry stays valid until the next table_trim(). */
static kept *table_get(vol_table *t, const char *spec, int quiet, int *cached, double *load_ms,
                       char err[256]) {
    t->clock++;
    for (int i = 0; i < t->n; i++)
        if (!strcmp(t->e[i].spec, spec)) {
            t->e[i].used = t->clock;
            *cached = 1;
            *load_ms = 0;
            return &t->e[i];
        }
    *cached = 0;
    if (t->n == t->cap) {
        int cap = t->cap ? 2 * t->cap : 8;
        kept *ne = realloc(t->e, (size_t)cap * sizeof *ne);
        if (!ne) return snprintf(err, 256, "out of memory"), NULL;
        t->e = ne;
        t->cap = cap;
    }
    double t0 = clk_now();
    vol *v = load_with_progress(spec, quiet, err);
    *load_ms = (clk_now() - t0) * 1e3;
    if (!v) return NULL;
    kept *k = &t->e[t->n++];
    snprintf(k->spec, sizeof k->spec, "%s", spec);
    k->v = v;
    k->classes = cls_set_new(v);
    k->bytes = vol_footprint(v);
    k->used = t->clock;
    t->bytes = t->bytes > SIZE_MAX - k->bytes ? SIZE_MAX : t->bytes + k->bytes;
    t->loads++;
    return k;
}

/* k's cell classes grew or shrank with a render: its bytes follow. */
static void table_recount(vol_table *t, kept *k) {
    size_t now = vol_footprint(k->v) + cls_set_bytes(k->classes);
    t->bytes = t->bytes - k->bytes + now;
    k->bytes = now;
}

/* Frees the least recently used volumes until the rest fit the budget. */
static void table_trim(vol_table *t) {
    while (t->bytes > t->budget && t->n > 0) {
        int old = 0;
        for (int i = 1; i < t->n; i++)
            if (t->e[i].used < t->e[old].used) old = i;
        cls_set_free(t->e[old].classes);
        vol_free(t->e[old].v);
        t->bytes -= t->e[old].bytes;
        t->e[old] = t->e[--t->n];
    }
}

static void table_free(vol_table *t) {
    for (int i = 0; i < t->n; i++) {
        cls_set_free(t->e[i].classes);
        vol_free(t->e[i].v);
    }
    free(t->e);
}

/* Reads one line (without its '\n') into *buf. Returns 1 with *len set, or 0 at the end of the
 * input. A line longer than MAX_REQUEST is read to its end but kept short: *too_long is set. */
static int read_line(FILE *f, char **buf, size_t *cap, size_t *len, int *too_long) {
    int c;
    size_t n = 0;
    *too_long = 0;
    while ((c = getc(f)) != EOF && c != '\n') {
        if (n >= MAX_REQUEST) {
            *too_long = 1;
            continue;
        }
        if (n + 1 >= *cap) {
            size_t nc = *cap ? 2 * *cap : 4096;
            char *nb = realloc(*buf, nc);
            if (!nb) {
                *too_long = 1;
                continue;
            }
            *buf = nb;
            *cap = nc;
        }
        (*buf)[n++] = (char)c;
    }
    if (c == EOF && n == 0 && !*too_long) return 0;
    if (*buf) (*buf)[n] = '\0';
    *len = n;
    return 1;
}

/* Blank lines and lines whose first non-blank character is '#' are not requests. */
static int is_request_line(const char *s, size_t len) {
    size_t i = 0;
    while (i < len && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r')) i++;
    return i < len && s[i] != '#';
}

/* Request lines in a regular file, counted ahead for the progress; -1 when not known (a pipe). */
static long count_requests(FILE *f) {
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) return -1;
    char *buf = NULL;
    size_t cap = 0, len = 0;
    int too_long;
    long n = 0;
    while (read_line(f, &buf, &cap, &len, &too_long))
        if (too_long || is_request_line(buf, len)) n++;
    free(buf);
    return fseek(f, 0, SEEK_SET) == 0 ? n : -1;
}

typedef struct batch {
    const char *name; /* the batch file as given, "stdin" for - */
    vol_ids *ids;
    FILE *results;
    pool *p;
    vol_table vols;
    int tile_rows, quiet;
    long total, done, failed;
    double start, next_progress;
    int progress_shown; /* a progress line is on stderr without its newline */
} batch;

static void progress(batch *b, int final) {
    if (b->quiet) return;
    double now = clk_now();
    if (!final && (now - b->start < 0.5 || now < b->next_progress)) return;
    if (final && !b->progress_shown) return;
    b->next_progress = now + 0.2;
    if (b->total >= 0)
        fprintf(stderr, "\rbatch: %ld/%ld lines (%.0f%%), %ld failed", b->done, b->total,
                b->total ? 100.0 * (double)b->done / (double)b->total : 100.0, b->failed);
    else
        fprintf(stderr, "\rbatch: %ld lines, %ld failed", b->done, b->failed);
    b->progress_shown = !final;
    if (final) fputc('\n', stderr);
}

/* A line that failed: stderr (FILE:LINE: message, with the field) and a result line. */
static void line_failed(batch *b, long line, const char *output, const char *err,
                        const char *field) {
    if (b->progress_shown) fputc('\n', stderr);
    b->progress_shown = 0;
    if (field && *field)
        fprintf(stderr, "cohray-render: %s:%ld: %s (field %s)\n", b->name, line, err, field);
    else
        fprintf(stderr, "cohray-render: %s:%ld: %s\n", b->name, line, err);
    char *json = proto_batch_result_json(line, output, 0, NULL, err, field);
    fprintf(b->results, "%s\n", json ? json : "{\"error\":\"out of memory\"}");
    free(json);
    b->failed++;
}

static void batch_line(batch *b, long line, const char *text, size_t len, int too_long) {
    char output[PROTO_PATH_MAX];
    char err[256], field[64];
    proto_request req;
    if (too_long) {
        snprintf(err, sizeof err, "batch line longer than %d bytes", MAX_REQUEST);
        line_failed(b, line, NULL, err, "");
        return;
    }
    if (proto_batch_line_parse(text, len, output, &req, err, field)) {
        line_failed(b, line, output, err, field);
        return;
    }
    double t0 = clk_now(), load_ms = 0;
    int cached = 0;
    kept *k = resolve_volume(b->ids, req.volume, err)
                  ? NULL
                  : table_get(&b->vols, req.volume, b->quiet, &cached, &load_ms, err);
    if (!k) {
        line_failed(b, line, output, err, "request.volume");
        return;
    }
    const char *out = output[0] ? output : NULL;
    char *stats =
        render_request(b->p, &req, k->v, k->classes, out, b->tile_rows, 0, t0, load_ms, err, field);
    table_recount(&b->vols, k);
    if (!stats) {
        line_failed(b, line, output, err, field);
    } else {
        char *json = proto_batch_result_json(line, output, cached, stats, NULL, NULL);
        fprintf(b->results, "%s\n", json ? json : "{\"error\":\"out of memory\"}");
        free(json);
        free(stats);
    }
    table_trim(&b->vols);
}

static int run_batch(pool *p, const char *path, vol_ids *ids, const char *stats_path, int tile_rows,
                     int quiet, size_t cache_bytes) {
    const int from_stdin = !strcmp(path, "-");
    FILE *f = from_stdin ? stdin : fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "cohray-render: %s: cannot open: %m\n", path);
        return 1;
    }
    batch b = {
        .name = from_stdin ? "stdin" : path, .ids = ids, .tile_rows = tile_rows, .quiet = quiet};
    b.vols.budget = cache_bytes;
    b.results = stats_path ? fopen(stats_path, "w") : stdout;
    if (!b.results) {
        fprintf(stderr, "cohray-render: %s: cannot write: %m\n", stats_path);
        if (f != stdin) fclose(f);
        return 1;
    }
    b.p = p;
    b.total = count_requests(f);
    b.start = clk_now();
    char *buf = NULL;
    size_t cap = 0, len = 0;
    int too_long;
    for (long line = 1; read_line(f, &buf, &cap, &len, &too_long); line++) {
        if (!too_long && !is_request_line(buf, len)) continue;
        batch_line(&b, line, buf, len, too_long);
        fflush(b.results); /* a reader on a pipe sees each result as it comes */
        b.done++;
        progress(&b, 0);
    }
    progress(&b, 1);
    int status = b.failed ? 1 : 0;
    if (ferror(f)) {
        fprintf(stderr, "cohray-render: %s: read error\n", b.name);
        status = 1;
    }
    if (!quiet && b.failed)
        fprintf(stderr, "cohray-render: %s: %ld of %ld requests failed\n", b.name, b.failed,
                b.done);
    free(buf);
    table_free(&b.vols);
    if (f != stdin) fclose(f);
    if (b.results != stdout && fclose(b.results) != 0) {
        fprintf(stderr, "cohray-render: %s: cannot write: %m\n", stats_path);
        status = 1;
    }
    return status;
}

/* "WxH" with each side a whole number in 1..REQ_MAX_SIDE (the request's own check of the pixel
 * count follows). */
static int parse_size(const char *s, int size[2]) {
    char w[16];
    const char *x = strchr(s, 'x');
    if (!x || x == s || (size_t)(x - s) >= sizeof w) return -1;
    memcpy(w, s, (size_t)(x - s));
    w[x - s] = '\0';
    return parse_int(w, 1, REQ_MAX_SIDE, &size[0]) || parse_int(x + 1, 1, REQ_MAX_SIDE, &size[1])
               ? -1
               : 0;
}

int main(int argc, char **argv) {
    const char *in = NULL, *out = NULL, *stats_path = NULL, *batch_path = NULL, *preset = NULL;
    int threads = 0, tile_rows = 8, quiet = 0, cache_mib = DEFAULT_CACHE, size[2] = {0, 0};
    vol_ids ids = {NULL, NULL, NULL};
    stack_set_reader(enc_stack_reader()); /* image stacks: the image module, through proto/ */
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "-o") && i + 1 < argc) {
            out = argv[++i];
        } else if (!strcmp(a, "--batch") && i + 1 < argc) {
            batch_path = argv[++i];
        } else if (!strcmp(a, "--cache-mib") && i + 1 < argc) {
            if (parse_int(argv[++i], 0, 1 << 24, &cache_mib)) {
                fprintf(stderr, "cohray-render: --cache-mib must be a whole number >= 0\n");
                return 2;
            }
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
        } else if (!strcmp(a, "--preset") && i + 1 < argc) {
            preset = argv[++i];
        } else if (!strcmp(a, "--size") && i + 1 < argc) {
            if (parse_size(argv[++i], size)) {
                fprintf(stderr,
                        "cohray-render: --size must be WIDTHxHEIGHT, each in 1..%d, e.g. "
                        "512x512\n",
                        REQ_MAX_SIDE);
                return 2;
            }
        } else if (!strcmp(a, "--data-dir") && i + 1 < argc) {
            struct stat st;
            ids.dir = argv[++i];
            if (stat(ids.dir, &st) != 0 || !S_ISDIR(st.st_mode)) {
                fprintf(stderr, "cohray-render: --data-dir %s: not a directory\n", ids.dir);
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
            fprintf(stderr, "cohray-render: more than one request file given (for many "
                            "requests, use --batch)\n");
            return 2;
        }
    }
    if (batch_path && (in || out || preset || size[0])) {
        fprintf(stderr, "cohray-render: --batch takes its requests and outputs from its lines; "
                        "give no REQUEST, --preset, --size or -o with it\n");
        return 2;
    }
    if (preset && in) {
        fprintf(stderr, "cohray-render: give a REQUEST or a --preset, not both\n");
        return 2;
    }
    char err[256];
    pool *p = pool_new(threads, 0, err);
    if (!p) {
        fprintf(stderr, "cohray-render: %s\n", err);
        return 1;
    }
    ids.p = p;
    int status = batch_path ? run_batch(p, batch_path, &ids, stats_path, tile_rows, quiet,
                                        (size_t)cache_mib << 20)
                            : render_one(p, preset ? preset : in, preset != NULL, size, &ids, out,
                                         stats_path, tile_rows, quiet);
    cache_free(ids.c);
    pool_free(p);
    return status;
}
