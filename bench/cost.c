/* cost.c - where the coherent renderer's time goes, per scene (make bench).
 *
 * Each scene is a render request (a file, or a preset with the volume file it names by id);
 * it is rendered with the coherent algorithm on one worker thread and on two, alternately, and
 * the table gives the medians, the 2-thread scaling and the work counters (rays, brick steps,
 * cell visits by class, split points, segments). The cost per unit of work comes from the
 * tiles: every tile of every scene is one sample (its one-thread CPU time, median over the
 * runs; its counters), and a non-negative least-squares fit over all of them gives CPU ns per
 * ray, per ray that meets the box, per brick step, per blank, voxel and complex cell visit and
 * per split point; each scene's time is then split into those parts. Tiles differ a lot in
 * their mix of work, which is what determines the fit; its R^2 is printed. CPU time, not wall
 * time: other load on the machine slows a thread without charging it. Also the fixed-step
 * algorithm at step 0.5 and its ratio to coherent, the figure "coherent beats simple ray
 * casting" rests on.
 *
 * usage: cost [--runs R] [--size N] [--json FILE] [--fixed 0|1] [--baseline FILE]
 *             REQUEST.json... [--preset P.json VOLUME]...
 * Volumes in a request are paths (the CLI's convention); every scene is rendered at N x N
 * (default 512; --size applies to the scenes after it). --baseline: the JSON of an earlier run
 * (another build, say the commit before a change): each scene found in it by name gets the
 * ratio of its one-thread CPU time there to here (> 1: faster now). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cjson/cJSON.h>

#include "../core/load.h"
#include "../core/render.h"
#include "../proto/presets.h"
#include "../proto/request.h"
#include "../server/clock.h"
#include "../server/job.h"
#include "../server/pool.h"

#define ROWS       8 /* scanlines per tile, as the server's default */
#define MAX_SCENES 32

typedef struct scene {
    char name[128];
    proto_request *req;
    vol *v;
} scene;

typedef struct tile_run {
    rc_frame *f;
    float *rgba;
    rc_scratch **scratch;
    rc_stats *tile_stats;
    double *tile_cpu; /* thread CPU ms per tile */
} tile_run;

static double thread_cpu_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void tile_task(void *arg, int task, int worker) {
    tile_run *r = arg;
    int y0 = task * ROWS;
    double c0 = thread_cpu_ms();
    rc_render_tile(r->f, y0, y0 + ROWS, r->rgba, &r->tile_stats[task], r->scratch[worker]);
    r->tile_cpu[task] = thread_cpu_ms() - c0;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median(double *x, int n) {
    qsort(x, (size_t)n, sizeof *x, cmp_double);
    return n % 2 ? x[n / 2] : 0.5 * (x[n / 2 - 1] + x[n / 2]);
}

/* One frame on pool p (scratch per worker kept across frames, as the server does). Returns wall
 * ms; fills the summed counters, and each tile's counters and CPU ms. */
static double render_once(pool *p, rc_frame *f, float *rgba, rc_scratch **scratch, rc_stats *sum,
                          rc_stats *tile_st, double *tile_cpu) {
    int ntiles = (f->height + ROWS - 1) / ROWS;
    memset(tile_st, 0, (size_t)ntiles * sizeof *tile_st);
    tile_run tr = {f, rgba, scratch, tile_st, tile_cpu};
    double t0 = clk_now();
    pool_run(p, ntiles, tile_task, &tr);
    double ms = (clk_now() - t0) * 1e3;
    memset(sum, 0, sizeof *sum);
    for (int i = 0; i < ntiles; i++) rc_stats_add(sum, &tile_st[i]);
    return ms;
}

/* ---- the per-unit cost fit ---- */

enum { F_RAY, F_HIT, F_BRICK, F_BLANK, F_VOXEL, F_COMPLEX, F_SPLIT, NF };
static const char *const f_name[NF] = {"ray",        "ray meeting the box", "brick step",
                                       "blank cell", "voxel cell",          "complex cell",
                                       "split point"};
static const char *const f_key[NF] = {"ray",        "ray_hit",      "brick_step", "cell_blank",
                                      "cell_voxel", "cell_complex", "split_point"};

static void features(const rc_stats *s, double x[NF]) {
    x[F_RAY] = (double)s->rays;
    x[F_HIT] = (double)s->rays_hit;
    x[F_BRICK] = (double)(s->bricks_skipped + s->bricks_uniform + s->bricks_complex);
    x[F_BLANK] = (double)s->cells_blank;
    x[F_VOXEL] = (double)s->cells_voxel;
    x[F_COMPLEX] = (double)s->cells_complex;
    x[F_SPLIT] = (double)(s->splits_computed + s->splits_reused);
}

typedef struct samples {
    double (*x)[NF];
    double *y; /* CPU ns */
    int n, cap;
} samples;

static int add_sample(samples *S, const double x[NF], double y) {
    if (S->n == S->cap) {
        int cap = S->cap ? 2 * S->cap : 256;
        double(*nx)[NF] = realloc(S->x, (size_t)cap * sizeof *nx);
        if (!nx) return -1;
        S->x = nx;
        double *ny = realloc(S->y, (size_t)cap * sizeof *ny);
        if (!ny) return -1;
        S->y = ny;
        S->cap = cap;
    }
    memcpy(S->x[S->n], x, sizeof(double) * NF);
    S->y[S->n++] = y;
    return 0;
}

/* Least squares over the features in use (the normal equations, columns scaled to unit length,
 * Gauss-Jordan with partial pivoting). Returns 0, or -1 when singular. */
static int lsq(const samples *S, const int *use, double *coef) {
    double scale[NF], A[NF][NF + 1];
    int idx[NF] = {0}, m = 0;
    for (int k = 0; k < NF; k++)
        if (use[k]) idx[m++] = k;
    for (int a = 0; a < m; a++) {
        double ss = 0;
        for (int i = 0; i < S->n; i++) ss += S->x[i][idx[a]] * S->x[i][idx[a]];
        scale[a] = ss > 0 ? sqrt(ss) : 1;
    }
    for (int a = 0; a < m; a++) {
        for (int b = 0; b <= m; b++) A[a][b] = 0;
        for (int i = 0; i < S->n; i++) {
            double xa = S->x[i][idx[a]] / scale[a];
            for (int b = 0; b < m; b++) A[a][b] += xa * S->x[i][idx[b]] / scale[b];
            A[a][m] += xa * S->y[i];
        }
    }
    for (int c = 0; c < m; c++) {
        int piv = c;
        for (int r = c + 1; r < m; r++)
            if (fabs(A[r][c]) > fabs(A[piv][c])) piv = r;
        if (fabs(A[piv][c]) < 1e-12) return -1;
        for (int b = 0; b <= m; b++) {
            double t = A[c][b];
            A[c][b] = A[piv][b];
            A[piv][b] = t;
        }
        for (int r = 0; r < m; r++) {
            if (r == c) continue;
            double q = A[r][c] / A[c][c];
            for (int b = c; b <= m; b++) A[r][b] -= q * A[c][b];
        }
    }
    for (int k = 0; k < NF; k++) coef[k] = 0;
    for (int a = 0; a < m; a++) coef[idx[a]] = A[a][m] / A[a][a] / scale[a];
    return 0;
}

/* Non-negative least squares by elimination: a feature whose cost comes out negative (it moves
 * with others and the fit traded them off) is dropped and the rest refitted. R^2 in *r2. */
static void fit(const samples *S, double coef[NF], double *r2) {
    int use[NF];
    for (int k = 0; k < NF; k++) use[k] = 1;
    for (int round = 0; round < NF; round++) {
        if (lsq(S, use, coef) != 0) break;
        int worst = -1;
        for (int k = 0; k < NF; k++)
            if (use[k] && coef[k] < 0 && (worst < 0 || coef[k] < coef[worst])) worst = k;
        if (worst < 0) break;
        use[worst] = 0;
    }
    double mean = 0, ss = 0, se = 0;
    for (int i = 0; i < S->n; i++) mean += S->y[i];
    mean /= S->n ? S->n : 1;
    for (int i = 0; i < S->n; i++) {
        double pred = 0;
        for (int k = 0; k < NF; k++) pred += coef[k] * S->x[i][k];
        se += (S->y[i] - pred) * (S->y[i] - pred);
        ss += (S->y[i] - mean) * (S->y[i] - mean);
    }
    *r2 = ss > 0 ? 1 - se / ss : 0;
}

/* ---- scenes ---- */

static int load_scene(scene *s, const char *req_path, const char *vol_path, int size) {
    char err[256], field[64];
    s->req = malloc(sizeof *s->req);
    if (!s->req) return -1;
    if (vol_path) {
        if (proto_preset_load(req_path, s->req, err) != 0) goto bad;
    } else {
        FILE *fp = fopen(req_path, "rb");
        if (!fp) {
            snprintf(err, sizeof err, "cannot open %s", req_path);
            goto bad;
        }
        char buf[1 << 16];
        size_t n = fread(buf, 1, sizeof buf, fp);
        fclose(fp);
        if (proto_request_parse(buf, n, s->req, err, field) != 0) goto bad;
    }
    s->req->width = s->req->height = size;
    s->v = vol_load(vol_path ? vol_path : s->req->volume, NULL, err);
    if (!s->v) goto bad;
    const char *b = strrchr(req_path, '/');
    snprintf(s->name, sizeof s->name, "%s", b ? b + 1 : req_path);
    return 0;
bad:
    fprintf(stderr, "cost: %s: %s\n", req_path, err);
    free(s->req);
    return -1;
}

typedef struct result {
    double ms1, cpu1, ms2, scaling, fixed_ms, fixed_ratio;
    rc_stats st;
    int first, end; /* its tiles among the samples */
} result;

/* Renders scene s runs times on one thread and on two, alternately; its tiles join S. */
static int measure(const scene *s, pool *p1, pool *p2, rc_scratch **scratch, int runs, int do_fixed,
                   samples *S, result *res) {
    char err[256];
    const proto_request *r = s->req;
    int ntiles = (r->height + ROWS - 1) / ROWS;
    size_t npx = (size_t)r->width * r->height;
    float *rgba = malloc(npx * 4 * sizeof(float));
    double *t1 = calloc((size_t)runs, sizeof *t1), *t2 = calloc((size_t)runs, sizeof *t2);
    double *ratio = calloc((size_t)runs, sizeof *ratio), *cpu = calloc((size_t)runs, sizeof *cpu);
    double *tcpu = calloc((size_t)runs * ntiles, sizeof *tcpu), *tk = calloc((size_t)runs, 8);
    double *scratch_cpu = calloc((size_t)ntiles, sizeof *scratch_cpu);
    rc_stats *tst = calloc((size_t)ntiles, sizeof *tst), *tmp = calloc((size_t)ntiles, sizeof *tmp);
    int rc = -1;
    cam_params cp = r->camera;
    cam_params_set_volume(&cp, s->v); /* the volume's world, as server/job.c */
    rc_options o = r->opt;
    o.algorithm = RC_COHERENT;
    rc_frame f;
    if (!rgba || !t1 || !t2 || !ratio || !cpu || !tcpu || !tk || !scratch_cpu || !tst || !tmp) {
        fprintf(stderr, "cost: out of memory\n");
        goto out;
    }
    if (rc_frame_init(&f, s->v, &cp, &r->mats, &o, r->width, r->height, err)) {
        fprintf(stderr, "cost: %s: %s\n", s->name, err);
        goto out;
    }
    /* Warm-up: the cell classes get filled, the caches and pages warm. */
    render_once(p2, &f, rgba, scratch, &res->st, tmp, scratch_cpu);
    for (int k = 0; k < runs; k++) {
        t1[k] = render_once(p1, &f, rgba, scratch, &res->st, tst, tcpu + (size_t)k * ntiles);
        t2[k] = render_once(p2, &f, rgba, scratch, &res->st, tmp, scratch_cpu);
        ratio[k] = t1[k] / t2[k];
        cpu[k] = 0;
        for (int i = 0; i < ntiles; i++) cpu[k] += tcpu[(size_t)k * ntiles + i];
    }
    rc_frame_destroy(&f);
    res->ms1 = median(t1, runs), res->ms2 = median(t2, runs);
    res->scaling = median(ratio, runs), res->cpu1 = median(cpu, runs);
    res->first = S->n;
    for (int i = 0; i < ntiles; i++) {
        for (int k = 0; k < runs; k++) tk[k] = tcpu[(size_t)k * ntiles + i];
        double x[NF];
        features(&tst[i], x);
        if (add_sample(S, x, median(tk, runs) * 1e6)) goto out;
    }
    res->end = S->n;
    res->fixed_ms = res->fixed_ratio = 0;
    if (do_fixed) {
        o.algorithm = RC_FIXED;
        o.step = 0.5;
        rc_stats fs;
        if (rc_frame_init(&f, s->v, &cp, &r->mats, &o, r->width, r->height, err) == 0) {
            int fr = runs < 3 ? runs : 3;
            for (int k = 0; k < fr; k++)
                t1[k] = render_once(p2, &f, rgba, scratch, &fs, tmp, scratch_cpu);
            res->fixed_ms = median(t1, fr);
            res->fixed_ratio = res->fixed_ms / res->ms2;
            rc_frame_destroy(&f);
        }
    }
    rc = 0;
out:
    free(rgba), free(t1), free(t2), free(ratio), free(cpu), free(tcpu), free(tk);
    free(scratch_cpu), free(tst), free(tmp);
    return rc;
}

static void print_scene(const scene *s, const result *r, int do_fixed) {
    const rc_stats *st = &r->st;
    printf("\n%s (%s %dx%d)\n", s->name,
           s->req->camera.projection == CAM_ORTHO ? "orthographic" : "perspective", s->req->width,
           s->req->height);
    printf("  time: 1 thread %.1f ms (CPU %.1f ms), 2 threads %.1f ms, scaling %.2f", r->ms1,
           r->cpu1, r->ms2, r->scaling);
    if (do_fixed)
        printf("; fixed 0.5 (2 threads) %.1f ms = %.2fx coherent", r->fixed_ms, r->fixed_ratio);
    printf("\n  work: %llu rays, %llu hit, %llu early-terminated; brick steps %llu (blank %llu, "
           "uniform %llu, mixed %llu; %llu leaps); cells %llu (blank %llu, voxel %llu, complex "
           "%llu); splits %llu (reused %llu); segments %llu\n",
           (unsigned long long)st->rays, (unsigned long long)st->rays_hit,
           (unsigned long long)st->early_terminated,
           (unsigned long long)(st->bricks_skipped + st->bricks_uniform + st->bricks_complex),
           (unsigned long long)st->bricks_skipped, (unsigned long long)st->bricks_uniform,
           (unsigned long long)st->bricks_complex, (unsigned long long)st->bricks_leaps,
           (unsigned long long)(st->cells_blank + st->cells_voxel + st->cells_complex),
           (unsigned long long)st->cells_blank, (unsigned long long)st->cells_voxel,
           (unsigned long long)st->cells_complex,
           (unsigned long long)(st->splits_computed + st->splits_reused),
           (unsigned long long)st->splits_reused, (unsigned long long)st->segments);
}

/* The one-thread CPU ms of scene `name` in the cost JSON at path, or 0 when absent. */
static double baseline_cpu(const char *path, const char *name) {
    FILE *fp = path ? fopen(path, "rb") : NULL;
    if (!fp) return 0;
    static char buf[1 << 20];
    size_t n = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    buf[n] = 0;
    cJSON *root = cJSON_Parse(buf), *sc;
    double ms = 0;
    cJSON_ArrayForEach(sc, cJSON_GetObjectItem(root, "scenes")) {
        const cJSON *nm = cJSON_GetObjectItem(sc, "scene");
        const cJSON *c = cJSON_GetObjectItem(sc, "cpu_ms_1");
        if (cJSON_IsString(nm) && !strcmp(nm->valuestring, name) && cJSON_IsNumber(c))
            ms = c->valuedouble;
    }
    cJSON_Delete(root);
    return ms;
}

int main(int argc, char **argv) {
    int runs = 7, do_fixed = 1, ns = 0, size = 512;
    const char *json_path = "bench/out/cost.json", *base_path = NULL;
    scene sc[MAX_SCENES];
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--runs") && i + 1 < argc)
            runs = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--size") && i + 1 < argc)
            size = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--json") && i + 1 < argc)
            json_path = argv[++i];
        else if (!strcmp(argv[i], "--baseline") && i + 1 < argc)
            base_path = argv[++i];
        else if (!strcmp(argv[i], "--fixed") && i + 1 < argc)
            do_fixed = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--preset") && i + 2 < argc) {
            if (ns < MAX_SCENES && load_scene(&sc[ns], argv[i + 1], argv[i + 2], size) == 0) ns++;
            i += 2;
        } else if (argv[i][0] == '-') {
            fprintf(stderr, "usage: cost [--runs R] [--size N] [--json FILE] [--fixed 0|1] "
                            "[--baseline FILE] REQUEST.json... [--preset P.json VOLUME]...\n");
            return 2;
        } else if (ns < MAX_SCENES && load_scene(&sc[ns], argv[i], NULL, size) == 0) {
            ns++;
        }
        if (size < 16 || size > 4096) {
            fprintf(stderr, "cost: --size in 16..4096\n");
            return 2;
        }
    }
    if (runs < 1 || ns == 0) {
        fprintf(stderr, "cost: need --runs >= 1 and at least one scene\n");
        return 2;
    }
    char err[256];
    pool *p1 = pool_new(1, 0, err), *p2 = pool_new(2, 0, err);
    if (!p1 || !p2) {
        fprintf(stderr, "cost: %s\n", err);
        return 1;
    }
    FILE *j = fopen(json_path, "w");
    if (!j) {
        fprintf(stderr, "cost: cannot write %s\n", json_path);
        return 1;
    }
    rc_scratch *scratch[2] = {rc_scratch_new(), rc_scratch_new()};
    printf("cohray coherent renderer: time and work per scene, median of %d runs (1 thread and "
           "2, alternating)\n",
           runs);
    samples all = {0};
    result res[MAX_SCENES];
    double worst_scaling = 1e9, worst_fixed = 1e9;
    for (int s = 0; s < ns; s++) {
        if (measure(&sc[s], p1, p2, scratch, runs, do_fixed, &all, &res[s]) != 0) return 1;
        print_scene(&sc[s], &res[s], do_fixed);
        if (res[s].scaling < worst_scaling) worst_scaling = res[s].scaling;
        if (do_fixed && res[s].fixed_ratio < worst_fixed) worst_fixed = res[s].fixed_ratio;
    }
    double coef[NF], r2;
    fit(&all, coef, &r2);
    printf("\ncost per unit of work (one-thread CPU ns; a fit over the %d tiles of all scenes, "
           "R^2 %.3f):\n ",
           all.n, r2);
    for (int k = 0; k < NF; k++) printf(" %s %.1f%s", f_name[k], coef[k], k < NF - 1 ? "," : "\n");
    printf("where each scene's time goes (the fit's parts of its one-thread CPU time):\n");
    fprintf(j, "{\"runs\": %d, \"fit_r2\": %.4f, \"ns_per\": {", runs, r2);
    for (int k = 0; k < NF; k++)
        fprintf(j, "\"%s\": %.3f%s", f_key[k], coef[k], k < NF - 1 ? ", " : "},\n");
    fprintf(j, " \"scenes\": [\n");
    for (int s = 0; s < ns; s++) {
        const result *r = &res[s];
        double part[NF] = {0}, tot = 0;
        for (int i = r->first; i < r->end; i++)
            for (int k = 0; k < NF; k++) part[k] += coef[k] * all.x[i][k];
        for (int k = 0; k < NF; k++) tot += part[k];
        printf("  %-24s %7.1f ms, fit %7.1f ms:", sc[s].name, r->cpu1, tot * 1e-6);
        for (int k = 0; k < NF; k++)
            if (part[k] > 0) printf(" %s %.0f%%", f_key[k], tot > 0 ? 100 * part[k] / tot : 0);
        printf("\n");
        const rc_stats *st = &r->st;
        fprintf(j,
                "  {\"scene\": \"%s\", \"ms_1\": %.3f, \"cpu_ms_1\": %.3f, \"ms_2\": %.3f, "
                "\"scaling\": %.3f, \"fixed_half_ms\": %.3f, \"fixed_half_over_coherent\": %.3f, "
                "\"rays\": %llu, \"rays_hit\": %llu, \"bricks_blank\": %llu, "
                "\"bricks_uniform\": %llu, \"bricks_mixed\": %llu, \"leaps\": %llu, "
                "\"cells_blank\": %llu, \"cells_voxel\": %llu, \"cells_complex\": %llu, "
                "\"splits\": %llu, \"splits_reused\": %llu, \"segments\": %llu}%s\n",
                sc[s].name, r->ms1, r->cpu1, r->ms2, r->scaling, r->fixed_ms, r->fixed_ratio,
                (unsigned long long)st->rays, (unsigned long long)st->rays_hit,
                (unsigned long long)st->bricks_skipped, (unsigned long long)st->bricks_uniform,
                (unsigned long long)st->bricks_complex, (unsigned long long)st->bricks_leaps,
                (unsigned long long)st->cells_blank, (unsigned long long)st->cells_voxel,
                (unsigned long long)st->cells_complex,
                (unsigned long long)(st->splits_computed + st->splits_reused),
                (unsigned long long)st->splits_reused, (unsigned long long)st->segments,
                s == ns - 1 ? "" : ",");
    }
    fprintf(j, "], \"min_scaling\": %.3f, \"min_fixed_half_over_coherent\": %.3f}\n", worst_scaling,
            do_fixed ? worst_fixed : 0);
    fclose(j);
    if (base_path) {
        printf("\nagainst the baseline %s (its one-thread CPU ms / this run's):\n", base_path);
        for (int s = 0; s < ns; s++) {
            double b = baseline_cpu(base_path, sc[s].name);
            if (b > 0)
                printf("  %-24s %7.1f ms -> %7.1f ms: %.2fx\n", sc[s].name, b, res[s].cpu1,
                       b / res[s].cpu1);
            else
                printf("  %-24s not in the baseline\n", sc[s].name);
        }
    }
    printf("\nover all scenes: 2-thread scaling >= %.2f (target 1.85)", worst_scaling);
    if (do_fixed) printf("; fixed 0.5 / coherent >= %.2f (target 2)", worst_fixed);
    printf("\n  JSON: %s\n", json_path);
    free(all.x), free(all.y);
    rc_scratch_free(scratch[0]), rc_scratch_free(scratch[1]);
    pool_free(p1), pool_free(p2);
    for (int s = 0; s < ns; s++) vol_free(sc[s].v), free(sc[s].req);
    return 0;
}
