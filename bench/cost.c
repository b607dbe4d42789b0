/* cost.c - where the coherent renderer's time goes, per scene (make bench).
 *
 * Each scene is a render request (a file, or a preset with the volume file it names by id);
 * it is rendered with the coherent algorithm on one worker thread and on two, alternately, and
 * the table gives the medians, the 2-thread scaling, the work counters (rays, brick steps,
 * cell visits by class, split points, segments) and the cost per unit of work: CPU ns per ray
 * that met the box, per brick step, per cell visit and per complex cell (each the one-thread
 * CPU time divided by that count: they overlap, a change shows where it acted). Also the
 * fixed-step algorithm at step 0.5 and its ratio to coherent, the figure "coherent beats
 * simple ray casting" rests on.
 *
 * usage: cost [--runs R] [--size N] [--json FILE] [--fixed 0|1] REQUEST.json... [--preset P.json VOLUME]...
 * Volumes in a request are paths (the CLI's convention). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../core/load.h"
#include "../core/render.h"
#include "../proto/presets.h"
#include "../proto/request.h"
#include "../server/job.h"
#include "../server/pool.h"

typedef struct scene {
    char name[128];
    proto_request *req;
    vol *v;
} scene;

typedef struct tile_run {
    rc_frame *f;
    float *rgba;
    int rows;
    rc_scratch **scratch;
    rc_stats *tile_stats;
    double *tile_cpu; /* thread CPU ms per tile: robust to other load on the machine */
} tile_run;

static double thread_cpu_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void tile_task(void *arg, int task, int worker) {
    tile_run *r = arg;
    int y0 = task * r->rows;
    double c0 = thread_cpu_ms();
    rc_render_tile(r->f, y0, y0 + r->rows, r->rgba, &r->tile_stats[task], r->scratch[worker]);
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

/* One frame on pool p (scratch per worker kept across frames, as the server does); returns wall
 * ms, fills the summed counters and, if cpu is not NULL, the CPU ms summed over the tiles. */
static double render_once(pool *p, rc_frame *f, float *rgba, rc_scratch **scratch, rc_stats *sum,
                          double *cpu) {
    int rows = 8, ntiles = (f->height + rows - 1) / rows;
    rc_stats *ts = calloc((size_t)ntiles, sizeof *ts);
    double *tc = calloc((size_t)ntiles, sizeof *tc);
    tile_run tr = {f, rgba, rows, scratch, ts, tc};
    double t0 = job_now();
    pool_run(p, ntiles, tile_task, &tr);
    double ms = (job_now() - t0) * 1e3;
    memset(sum, 0, sizeof *sum);
    double c = 0;
    for (int i = 0; i < ntiles; i++) rc_stats_add(sum, &ts[i]), c += tc[i];
    if (cpu) *cpu = c;
    free(ts), free(tc);
    return ms;
}

static int g_size; /* --size: every scene's width and height */

static int load_scene(scene *s, const char *req_path, const char *vol_path) {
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
    s->req->width = s->req->height = g_size;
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

int main(int argc, char **argv) {
    int runs = 7, do_fixed = 1, ns = 0;
    g_size = 512;
    const char *json_path = "bench/out/cost.json";
    scene sc[32];
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--runs") && i + 1 < argc)
            runs = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--size") && i + 1 < argc)
            g_size = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--json") && i + 1 < argc)
            json_path = argv[++i];
        else if (!strcmp(argv[i], "--fixed") && i + 1 < argc)
            do_fixed = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--preset") && i + 2 < argc) {
            if (ns < 32 && load_scene(&sc[ns], argv[i + 1], argv[i + 2]) == 0) ns++;
            i += 2;
        } else if (argv[i][0] == '-') {
            fprintf(stderr, "usage: cost [--runs R] [--size N] [--json FILE] [--fixed 0|1] REQUEST.json... "
                            "[--preset P.json VOLUME]...\n");
            return 2;
        } else if (ns < 32 && load_scene(&sc[ns], argv[i], NULL) == 0)
            ns++;
    }
    if (runs < 1 || ns == 0 || g_size < 16 || g_size > 4096) {
        fprintf(stderr, "cost: need --runs >= 1, --size in 16..4096 and at least one scene\n");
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
    fprintf(j, "{\"runs\": %d, \"scenes\": [\n", runs);
    printf("cohray coherent cost per unit of work, median of %d runs (1 thread and 2, "
           "alternating)\n",
           runs);
    double worst_scaling = 1e9, worst_fixed = 1e9;
    for (int s = 0; s < ns; s++) {
        proto_request *r = sc[s].req;
        size_t npx = (size_t)r->width * r->height;
        float *rgba = malloc(npx * 4 * sizeof(float));
        rc_options o = r->opt;
        o.algorithm = RC_COHERENT;
        cam_params_set_volume(&r->camera, sc[s].v); /* the volume's world, as server/job.c */
        rc_frame f;
        if (rc_frame_init(&f, sc[s].v, &r->camera, &r->mats, &o, r->width, r->height, err)) {
            fprintf(stderr, "cost: %s: %s\n", sc[s].name, err);
            return 1;
        }
        double *t1 = calloc((size_t)runs, sizeof(double)), *t2 = calloc((size_t)runs, sizeof(double));
        double *ratio = calloc((size_t)runs, sizeof(double));
        rc_stats st;
        render_once(p2, &f, rgba, scratch, &st, NULL); /* warm-up: caches, page faults */
        double *cpu = calloc((size_t)runs, sizeof(double));
        for (int k = 0; k < runs; k++) {
            t1[k] = render_once(p1, &f, rgba, scratch, &st, &cpu[k]);
            t2[k] = render_once(p2, &f, rgba, scratch, &st, NULL);
            ratio[k] = t1[k] / t2[k];
        }
        double m1 = median(t1, runs), m2 = median(t2, runs), sc2 = median(ratio, runs);
        double mc = median(cpu, runs);
        free(cpu);
        rc_frame_destroy(&f);
        double fixed_ms = 0, fixed_ratio = 0;
        if (do_fixed) {
            o.algorithm = RC_FIXED;
            o.step = 0.5;
            rc_stats fs;
            if (rc_frame_init(&f, sc[s].v, &r->camera, &r->mats, &o, r->width, r->height, err) ==
                0) {
                int fr = runs < 3 ? runs : 3;
                for (int k = 0; k < fr; k++) t1[k] = render_once(p2, &f, rgba, scratch, &fs, NULL);
                fixed_ms = median(t1, fr);
                fixed_ratio = fixed_ms / m2;
                rc_frame_destroy(&f);
            }
        }
        double hit = (double)st.rays_hit, bsteps = (double)(st.bricks_skipped + st.bricks_uniform +
                                                              st.bricks_complex);
        double cells = (double)(st.cells_blank + st.cells_voxel + st.cells_complex);
        double ns1 = mc * 1e6;
        printf("\n%s (%s %dx%d)\n", sc[s].name,
               r->camera.projection == CAM_ORTHO ? "orthographic" : "perspective", r->width,
               r->height);
        printf("  time: 1 thread %.1f ms (CPU %.1f ms), 2 threads %.1f ms, scaling %.2f", m1, mc,
               m2, sc2);
        if (do_fixed) printf("; fixed 0.5 (2 threads) %.1f ms = %.2fx coherent", fixed_ms, fixed_ratio);
        printf("\n  work: %llu rays, %llu hit, %llu early-terminated; brick steps %.0f "
               "(blank %llu, uniform %llu, complex %llu); cells %.0f (blank %llu, voxel %llu, "
               "complex %llu); splits %llu (reused %llu); segments %llu\n",
               (unsigned long long)st.rays, (unsigned long long)st.rays_hit,
               (unsigned long long)st.early_terminated, bsteps,
               (unsigned long long)st.bricks_skipped, (unsigned long long)st.bricks_uniform,
               (unsigned long long)st.bricks_complex, cells, (unsigned long long)st.cells_blank,
               (unsigned long long)st.cells_voxel, (unsigned long long)st.cells_complex,
               (unsigned long long)(st.splits_computed + st.splits_reused),
               (unsigned long long)st.splits_reused, (unsigned long long)st.segments);
        printf("  cost (1-thread CPU ns per unit): ray %.0f, brick step %.1f, cell visit %.1f, "
               "complex cell %.1f, split point %.1f\n",
               hit ? ns1 / hit : 0, bsteps ? ns1 / bsteps : 0, cells ? ns1 / cells : 0,
               st.cells_complex ? ns1 / (double)st.cells_complex : 0,
               st.splits_computed + st.splits_reused
                   ? ns1 / (double)(st.splits_computed + st.splits_reused)
                   : 0);
        fprintf(j,
                "  {\"scene\": \"%s\", \"ms_1\": %.3f, \"cpu_ms_1\": %.3f, \"ms_2\": %.3f, \"scaling\": %.3f, "
                "\"fixed_half_ms\": %.3f, \"fixed_half_over_coherent\": %.3f, \"rays\": %llu, "
                "\"rays_hit\": %llu, \"brick_steps\": %.0f, \"bricks_blank\": %llu, "
                "\"bricks_uniform\": %llu, \"bricks_complex\": %llu, \"cells_blank\": %llu, "
                "\"cells_voxel\": %llu, \"cells_complex\": %llu, \"splits\": %llu, "
                "\"splits_reused\": %llu, \"segments\": %llu}%s\n",
                sc[s].name, m1, mc, m2, sc2, fixed_ms, fixed_ratio, (unsigned long long)st.rays,
                (unsigned long long)st.rays_hit, bsteps, (unsigned long long)st.bricks_skipped,
                (unsigned long long)st.bricks_uniform, (unsigned long long)st.bricks_complex,
                (unsigned long long)st.cells_blank, (unsigned long long)st.cells_voxel,
                (unsigned long long)st.cells_complex,
                (unsigned long long)(st.splits_computed + st.splits_reused),
                (unsigned long long)st.splits_reused, (unsigned long long)st.segments,
                s == ns - 1 ? "" : ",");
        if (sc2 < worst_scaling) worst_scaling = sc2;
        if (do_fixed && fixed_ratio < worst_fixed) worst_fixed = fixed_ratio;
        free(t1), free(t2), free(ratio), free(rgba);
    }
    fprintf(j, "], \"min_scaling\": %.3f, \"min_fixed_half_over_coherent\": %.3f}\n",
            worst_scaling, do_fixed ? worst_fixed : 0);
    fclose(j);
    printf("\nover all scenes: 2-thread scaling >= %.2f (target 1.85)", worst_scaling);
    if (do_fixed) printf("; fixed 0.5 / coherent >= %.2f (target 2)", worst_fixed);
    printf("\n  JSON: %s\n", json_path);
    rc_scratch_free(scratch[0]), rc_scratch_free(scratch[1]);
    pool_free(p1), pool_free(p2);
    for (int s = 0; s < ns; s++) vol_free(sc[s].v), free(sc[s].req);
    return 0;
}
