/* mpi_main.c - cohray-mpi: sort-last rendering of one volume over MPI ranks (core/sortlast.h).
 *
 *   mpirun -np N cohray-mpi [--threads T] [--repeat K] REQUEST.json -o OUT
 *
 * Rank 0 reads the request (the JSON cohray-render and the server take; "-" for stdin) and
 * broadcasts it. Rank r of N renders slab r of N of the volume along z (its own cells, the
 * shared sample plane at each cut and one ghost plane for gradients) over a transparent
 * background, the whole image. Compositing is direct send: the image is cut into N bands of
 * rows, rank b receives every rank's pixels of band b (one MPI_Alltoallv), combines them in each
 * pixel's visibility order with the emission-absorption operator (or the extreme, the mean
 * weighted by the parts' path lengths, or the nearest isosurface hit), applies the background once,
 * and rank 0 gathers the bands, encodes the image (the request's format, or the output's extension)
 * and prints one JSON line: ranks, the slowest rank's render time, the wait for the slowest part
 * (the slabs cost differently), the compositing time after it (exchange, combine, gather) and its
 * share of the frame, each the slowest rank's, medians over --repeat K frames.
 *
 * --batch FILE: one {"output", "request"} per line as cohray-render's batch, each rank keeping
 * its slab of the last volume for the next line. A phantom's slab is generated alone
 * (ph_new_slab), a NRRD's (raw or gzip) read alone (nrrd_load_slab). Not yet: any other file is
 * loaded whole on each rank, cut to its slab and the whole freed, and rank 0 does not serve
 * HTTP. Errors on any rank stop all
 * ranks together, with exit status 1. Memory: everything is freed before exit; MPI is behind
 * server/mpi_comm.h. */
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/load.h"
#include "../core/nrrd_load.h"
#include "../core/phantom.h"
#include "../core/sortlast.h"
#include "../proto/encode.h"
#include "../proto/reply.h"
#include "../proto/request.h"
#include "clock.h"
#include "mpi_comm.h"

#define MAX_REPEAT 100

typedef struct tile_run {
    const rc_frame *f;
    float *rgba;
    atomic_int next;
} tile_run;

static void *tile_thread(void *p) {
    tile_run *t = p;
    rc_scratch *s = rc_scratch_new();
    rc_stats st = {0};
    for (int y; s && (y = atomic_fetch_add(&t->next, 8)) < t->f->height;)
        rc_render_tile(t->f, y, y + 8, t->rgba, &st, s);
    rc_scratch_free(s);
    return NULL;
}

/* The frame's whole image on `threads` threads, bands of 8 rows. */
static void render_all(const rc_frame *f, float *rgba, int threads) {
    tile_run t = {f, rgba, 0};
    pthread_t th[64];
    int started = 0;
    for (int i = 1; i < threads && i < 64; i++)
        if (pthread_create(&th[started], NULL, tile_thread, &t) == 0) started++;
    tile_thread(&t);
    for (int i = 0; i < started; i++) pthread_join(th[i], NULL);
}

static char *read_file(const char *path, size_t *len, char err[256]) {
    FILE *f = strcmp(path, "-") ? fopen(path, "rb") : stdin;
    if (!f) return snprintf(err, 256, "%s: cannot open", path), NULL;
    size_t cap = 4096, n = 0;
    char *b = malloc(cap);
    while (b) {
        n += fread(b + n, 1, cap - n - 1, f);
        if (n < cap - 1) break;
        char *nb = cap < ((size_t)1 << 24) ? realloc(b, cap *= 2) : NULL;
        if (!nb) free(b);
        b = nb;
    }
    if (f != stdin) fclose(f);
    if (!b) return snprintf(err, 256, "%s: out of memory or over 16 MiB", path), NULL;
    b[n] = '\0';
    *len = n;
    return b;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

typedef struct bufs {
    float *rgba, *depth, *rrgba, *rdepth, *acc, *img;
    double *value, *rvalue, *path, *rpath;
} bufs;

/* One frame: render the part, exchange the bands, combine, gather on rank 0 (into b->img).
 * Times in *render_s and *comp_s (this rank's). */
static int frame(const rc_frame *f, const proto_request *req, int threads, bufs *b,
                 double *render_s, double *wait_s, double *comp_s, char err[256]) {
    int n = mc_size(), me = mc_rank(), W = req->width, H = req->height;
    double t0 = clk_now();
    render_all(f, b->rgba, threads);
    double tr = clk_now();
    /* Waiting for the slowest part (the slabs' costs differ) is not compositing. */
    if (!mc_all_ok(1)) return snprintf(err, 256, "another rank failed"), -1;
    double t1 = clk_now();
    *wait_s = t1 - tr;
    int sc[3][256], sd[3][256], rc_[3][256], rd[3][256];
    size_t el[3] = {4 * sizeof(float), sizeof(float), sizeof(double)}; /* rgba, depth, values */
    int y_me = (int)((long)me * H / n), rows_me = (int)((long)(me + 1) * H / n) - y_me;
    for (int p = 0; p < n; p++) {
        int y0 = (int)((long)p * H / n), rows = (int)((long)(p + 1) * H / n) - y0;
        for (int k = 0; k < 3; k++) {
            sc[k][p] = (int)(el[k] * (size_t)rows * W);
            sd[k][p] = (int)(el[k] * (size_t)y0 * W);
            rc_[k][p] = (int)(el[k] * (size_t)rows_me * W);
            rd[k][p] = (int)(el[k] * (size_t)p * rows_me * W);
        }
    }
    if (mc_alltoallv(b->rgba, sc[0], sd[0], b->rrgba, rc_[0], rd[0], err)) return -1;
    rc_mode m = req->opt.mode;
    if (m == RC_MODE_ISO && mc_alltoallv(b->depth, sc[1], sd[1], b->rdepth, rc_[1], rd[1], err))
        return -1;
    if ((m == RC_MODE_MIP || m == RC_MODE_MINIP || m == RC_MODE_AVERAGE) &&
        mc_alltoallv(b->value, sc[2], sd[2], b->rvalue, rc_[2], rd[2], err))
        return -1;
    if (m == RC_MODE_AVERAGE && mc_alltoallv(b->path, sc[2], sd[2], b->rpath, rc_[2], rd[2], err))
        return -1;
    const float *prgba[256], *pdepth[256];
    const double *pvalue[256], *ppath[256];
    long np = (long)rows_me * W;
    for (int p = 0; p < n; p++) {
        prgba[p] = b->rrgba + (size_t)p * np * 4;
        pdepth[p] = b->rdepth + (size_t)p * np;
        pvalue[p] = b->rvalue + (size_t)p * np;
        ppath[p] = b->rpath + (size_t)p * np;
    }
    sl_combine(f, n, prgba, pdepth, pvalue, ppath, (long)y_me * W, np, b->acc);
    sl_background(b->acc, np, req->opt.background);
    int gc[256], gd[256];
    for (int p = 0; p < n; p++) {
        int y0 = (int)((long)p * H / n), rows = (int)((long)(p + 1) * H / n) - y0;
        gc[p] = (int)(4 * sizeof(float) * (size_t)rows * W);
        gd[p] = (int)(4 * sizeof(float) * (size_t)y0 * W);
    }
    if (mc_gatherv(b->acc, (int)(np * 4 * sizeof(float)), b->img, gc, gd, 0, err)) return -1;
    *render_s = tr - t0;
    *comp_s = clk_now() - t1;
    return 0;
}

/* The slab a rank keeps, of the volume last asked for (a batch renders one volume many times). */
typedef struct slab_state {
    char spec[REQ_MAX_VOLUME];
    vol *sv;
    sl_slab sl;
    cam_space space; /* the whole volume's placement */
    double load_ms;
} slab_state;

static int is_nrrd(const char *spec) {
    size_t n = strlen(spec);
    return (n > 5 && !strcmp(spec + n - 5, ".nrrd")) || (n > 5 && !strcmp(spec + n - 5, ".nhdr"));
}

/* This rank's slab of spec: a phantom's slices are generated alone, a NRRD's read alone; any
 * other file is loaded whole, cut, and the whole freed (see the file comment). */
static int slab_get(slab_state *st, const char *spec, char err[256]) {
    if (st->sv && !strcmp(st->spec, spec)) {
        st->load_ms = 0;
        return 0;
    }
    vol_free(st->sv);
    st->sv = NULL;
    double t = clk_now();
    ph_kind kind;
    int pn = 0, ph = ph_parse(spec, &kind, &pn, err);
    if (ph < 0) return -1;
    cam_params cp;
    cam_params_default(&cp);
    if (ph == 1) {
        /* Spacing 1, no placement (phantom.h): the camera space stays zero. */
        double ext[3] = {pn - 1, pn - 1, pn - 1}, sp[3] = {1, 1, 1};
        if (sl_slab_of(pn, sp, ext, mc_rank(), mc_size(), &st->sl, err) == 0)
            st->sv = ph_new_slab(kind, pn, st->sl.k0, st->sl.k1, err);
    } else if (is_nrrd(spec)) {
        /* The header for the slices, then those slices alone; the slab carries the whole's
         * placement (nrrd_load.h), its spacing the whole's. */
        int dims[3];
        double one[3] = {1, 1, 1}, unit_ext[3] = {1, 1, 1};
        if (nrrd_probe(spec, dims, err) == 0 &&
            sl_slab_of(dims[2], one, unit_ext, mc_rank(), mc_size(), &st->sl, err) == 0)
            st->sv = nrrd_load_slab(spec, st->sl.k0, st->sl.k1, NULL, err);
        if (st->sv) {
            vol *sv = st->sv;
            double sp[3] = {sv->sx, sv->sy, sv->sz};
            double ext[3] = {(dims[0] - 1) * sp[0], (dims[1] - 1) * sp[1], (dims[2] - 1) * sp[2]};
            sl_slab_of(dims[2], sp, ext, mc_rank(), mc_size(), &st->sl, err);
            cam_params_set_volume(&cp, sv);
        }
    } else {
        vol *whole = vol_load(spec, NULL, err);
        if (!whole) return -1;
        cam_params_set_volume(&cp, whole);
        double ext[3], sp[3] = {whole->sx, whole->sy, whole->sz};
        vol_extent(whole, ext);
        if (sl_slab_of(whole->nz, sp, ext, mc_rank(), mc_size(), &st->sl, err) == 0)
            st->sv = sl_slab_volume(whole, st->sl.k0, st->sl.k1, err);
        vol_free(whole);
    }
    if (!st->sv) return -1;
    st->space = cp.space;
    snprintf(st->spec, sizeof st->spec, "%s", spec);
    st->load_ms = (clk_now() - t) * 1e3;
    return 0;
}

static void bufs_free(bufs *b) {
    free(b->rgba), free(b->depth), free(b->value), free(b->rrgba), free(b->rdepth);
    free(b->rvalue), free(b->path), free(b->rpath), free(b->acc), free(b->img);
    memset(b, 0, sizeof *b);
}

/* One request on every rank: slab, frame, `repeat` frames, then rank 0 writes `out` and prints
 * the timing JSON line. Returns 0 when every rank succeeded; err is this rank's message. */
static int run_request(slab_state *st, const proto_request *req, const char *out, int threads,
                       int repeat, char err[256]) {
    int me = mc_rank(), n = mc_size();
    err[0] = '\0';
    int ok = slab_get(st, req->volume, err) == 0;
    if (!mc_all_ok(ok)) return -1;
    rc_options po = req->opt;
    memset(po.background, 0, sizeof po.background);
    cam_params cp = req->camera;
    cp.space = st->space;
    rc_frame f;
    int have_frame = rc_frame_init_part(&f, st->sv, &st->sl.part, &cp, &req->mats, &po, req->width,
                                        req->height, err) == 0;
    size_t npix = (size_t)req->width * req->height;
    size_t band = ((size_t)req->height / n + 1) * req->width;
    bufs b = {0};
    if (have_frame) {
        b.rgba = calloc(npix * 4, sizeof(float));
        b.depth = calloc(npix, sizeof(float));
        b.value = calloc(npix, sizeof(double));
        b.rrgba = calloc(band * 4 * n, sizeof(float));
        b.rdepth = calloc(band * n, sizeof(float));
        b.rvalue = calloc(band * n, sizeof(double));
        b.path = calloc(npix, sizeof(double));
        b.rpath = calloc(band * n, sizeof(double));
        b.acc = calloc(band * 4, sizeof(float));
        if (me == 0) b.img = calloc(npix * 4, sizeof(float));
        f.depth = b.depth;
        f.value = b.value;
        f.path = b.path;
    }
    ok = have_frame && b.rgba && b.depth && b.value && b.rrgba && b.rdepth && b.rvalue && b.path &&
         b.rpath && b.acc && (me != 0 || b.img);
    if (have_frame && !ok)
        snprintf(err, 256, "out of memory for a %dx%d frame", req->width, req->height);
    double rs[MAX_REPEAT], cs[MAX_REPEAT], ts[MAX_REPEAT], ws[MAX_REPEAT];
    if (mc_all_ok(ok)) {
        for (int k = 0; k < repeat && ok; k++) {
            double r = 0, w = 0, c = 0, t = clk_now();
            ok = frame(&f, req, threads, &b, &r, &w, &c, err) == 0;
            rs[k] = mc_max(r);
            ws[k] = mc_max(w);
            cs[k] = mc_max(c);
            ts[k] = mc_max(clk_now() - t);
        }
        if (ok && me == 0) {
            req_format fmt = req->format;
            const char *dot = strrchr(out, '.');
            if (!req->format_given && (!dot || proto_format_parse(dot + 1, &fmt) != 0))
                fmt = REQ_FMT_PNG;
            unsigned char *img = NULL;
            size_t img_len = 0;
            ok = enc_encode((enc_format)fmt, b.img, req->width, req->height, req->quality, &img,
                            &img_len, err) == 0 &&
                 enc_write_file(out, img, img_len, err) == 0;
            free(img);
        }
    }
    ok = mc_all_ok(ok);
    if (ok && me == 0) {
        qsort(rs, repeat, sizeof *rs, cmp_double);
        qsort(ws, repeat, sizeof *ws, cmp_double);
        qsort(cs, repeat, sizeof *cs, cmp_double);
        qsort(ts, repeat, sizeof *ts, cmp_double);
        double r = rs[repeat / 2], w = ws[repeat / 2], c = cs[repeat / 2], t = ts[repeat / 2];
        printf("{\"output\": \"%s\", \"ranks\": %d, \"threads\": %d, \"frames\": %d, "
               "\"load_ms\": %.1f, \"frame_ms\": %.2f, \"render_ms\": %.2f, \"wait_ms\": %.2f, "
               "\"composite_ms\": %.2f, \"composite_share\": %.3f}\n",
               out, n, threads, repeat, st->load_ms, t * 1e3, r * 1e3, w * 1e3, c * 1e3,
               t > 0 ? c / t : 0);
        fflush(stdout);
    }
    if (have_frame) rc_frame_destroy(&f);
    bufs_free(&b);
    return ok ? 0 : -1;
}

/* Rank 0's text (a request, or a batch line) to every rank: its length, then its bytes.
 * *text is malloc'd on every rank; a length of ~0 from rank 0 means "no more". */
static int share_text(char **text, size_t *len, char err[256]) {
    unsigned long long l = mc_rank() == 0 ? (unsigned long long)*len : 0;
    if (mc_bcast(&l, sizeof l, 0, err)) return -1;
    if (l == ~0ull) return 1;
    int ok = 1;
    if (mc_rank() != 0) ok = (*text = malloc(l + 1)) != NULL;
    if (!mc_all_ok(ok)) return snprintf(err, 256, "out of memory"), -1;
    if (mc_bcast(*text, l, 0, err)) return -1;
    (*text)[l] = '\0';
    *len = l;
    return 0;
}

static void usage(FILE *f) {
    fprintf(f, "usage: mpirun -np N cohray-mpi [--threads T] [--repeat K] REQUEST.json -o OUT\n"
               "       mpirun -np N cohray-mpi [--threads T] --batch FILE\n"
               "Renders requests (cohray-render's JSON; - for stdin; a batch: one\n"
               "{\"output\": FILE, \"request\": {...}} per line) sort-last over the MPI ranks:\n"
               "rank r renders slab r of the volume along z, the parts are composited exactly by\n"
               "direct send, rank 0 writes each image and prints one timing JSON line for it.\n");
}

int main(int argc, char **argv) {
    char err[256] = "", field[64] = "";
    if (mc_init(&argc, &argv, err)) {
        fprintf(stderr, "cohray-mpi: %s\n", err);
        return 1;
    }
    int me = mc_rank(), threads = 1, repeat = 1;
    const char *in = NULL, *out = NULL, *batch = NULL;
    int ok = 1;
    for (int i = 1; i < argc && ok; i++) {
        if (!strcmp(argv[i], "-o") && i + 1 < argc)
            out = argv[++i];
        else if (!strcmp(argv[i], "--threads") && i + 1 < argc)
            threads = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--repeat") && i + 1 < argc)
            repeat = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--batch") && i + 1 < argc)
            batch = argv[++i];
        else if (!strcmp(argv[i], "-h") || !strcmp(argv[i], "--help")) {
            if (me == 0) usage(stdout);
            mc_finalize();
            return 0;
        } else if (!in)
            in = argv[i];
        else
            ok = 0;
    }
    if (!ok || !(batch ? !in && !out : in && out) || threads < 1 || threads > 64 || repeat < 1 ||
        repeat > MAX_REPEAT || mc_size() > 256) {
        if (me == 0) usage(stderr);
        mc_finalize();
        return 2;
    }
    slab_state st = {.spec = ""};
    int status = 0;
    if (!batch) {
        size_t len = 0;
        char *body = NULL;
        ok = me != 0 || (body = read_file(in, &len, err)) != NULL;
        proto_request req;
        if (mc_all_ok(ok) && share_text(&body, &len, err) == 0) {
            ok = proto_request_parse(body, len, &req, err, field) == 0;
            if (mc_all_ok(ok))
                status = run_request(&st, &req, out, threads, repeat, err) ? 1 : 0;
            else
                status = 1;
        } else {
            status = 1;
        }
        if (status && err[0])
            fprintf(stderr, "cohray-mpi: rank %d: %s%s%s\n", me, field, field[0] ? ": " : "", err);
        free(body);
    } else {
        /* Rank 0 reads the lines; a bad line is reported and skipped by all ranks alike. */
        FILE *f = me == 0 ? (strcmp(batch, "-") ? fopen(batch, "r") : stdin) : NULL;
        ok = me != 0 || f;
        if (!mc_all_ok(ok)) {
            if (me == 0) fprintf(stderr, "cohray-mpi: %s: cannot open\n", batch);
            status = 1;
        }
        char *line = NULL;
        size_t cap = 0;
        long lineno = 0;
        while (!status) {
            size_t len = ~(size_t)0;
            char *text = NULL;
            if (me == 0) {
                ssize_t got;
                do {
                    got = getline(&line, &cap, f);
                    lineno++;
                } while (got > 0 && strspn(line, " \t\r\n") == (size_t)got);
                if (got > 0) text = line, len = (size_t)got;
            }
            int r = share_text(&text, &len, err);
            if (r) {
                status = r < 0;
                break;
            }
            char output[PROTO_PATH_MAX];
            proto_request req;
            int good =
                proto_batch_line_parse(text, len, output, &req, err, field) == 0 && output[0];
            if (good)
                good = run_request(&st, &req, output, threads, repeat, err) == 0;
            else if (!err[0])
                snprintf(err, sizeof err, "output is required"),
                    snprintf(field, sizeof field, "output");
            if (!good && !field[0] &&
                (!strncmp(err, "mode:", 5) || !strncmp(err, "algorithm:", 10)))
                snprintf(field, sizeof field, "request.%.*s", (int)strcspn(err, ":"), err);
            if (!good && me == 0) {
                /* A failed line fails the run; the others still render. */
                char *j = proto_error_json(err, field);
                printf("{\"line\": %ld, \"result\": %s}\n", lineno, j ? j : "null");
                free(j);
            }
            if (!good) ok = 0;
            if (me != 0) free(text);
        }
        free(line);
        if (f && f != stdin) fclose(f);
        if (!ok) status = 1;
    }
    vol_free(st.sv);
    mc_finalize();
    return status;
}
