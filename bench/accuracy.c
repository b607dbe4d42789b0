/* accuracy.c - the paper's table and ours: time and error of every algorithm against the
 * reference, per scene and projection, at 512x512 (make bench).
 *
 * For each scene: reference; fixed at steps 1, 0.5, 0.25, 0.125; coherent with exact splits;
 * coherent with the paper's bisection - each timed as the median of RUNS renders on the tile
 * pool, with max error and PSNR against the reference and the renderer's counters. Then the
 * headline ratios: coherent time / time of the fastest fixed step whose max error is no worse
 * (steps keep halving past 0.125 until one matches or the step reaches MIN_STEP), and
 * t(1 thread) / t(2 threads), from alternating one- and two-thread renders. Prints a table and
 * writes the same figures as JSON.
 *
 * usage: accuracy [--size N] [--runs R] [--json FILE] [--quick] [--no-phantoms]
 *                 [--preset PRESET.json VOLUME]... [VOLUME...]
 * VOLUME: extra volumes (files) to add as scenes, with materials spread over their range, seen
 * from azimuth 30, elevation 20 in both projections. --preset: the volume under a preset's
 * camera and materials (config/presets/), the view a user of the viewer gets. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/image.h"
#include "../core/load.h"
#include "../core/phantom.h"
#include "../core/render.h"
#include "../proto/presets.h"
#include "../proto/request.h"
#include "../server/clock.h"
#include "../server/job.h"
#include "../server/pool.h"

#define MIN_STEP (1.0 / 64)

typedef struct scene {
    char name[96];
    vol *v;
    mat_set ms;
    int has_cam;    /* a preset's camera, rendered instead of the two standard views */
    rc_options opt; /* the preset's options (mode, shading, clipping...); defaults otherwise */
    cam_params cam;
} scene;

typedef struct frame_run {
    rc_frame *f;
    float *rgba;
    int rows;
    rc_scratch **scratch;
    rc_stats *tile_stats;
} frame_run;

static void tile_task(void *arg, int task, int worker) {
    frame_run *r = arg;
    int y0 = task * r->rows;
    rc_render_tile(r->f, y0, y0 + r->rows, r->rgba, &r->tile_stats[task], r->scratch[worker]);
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

typedef struct result {
    double ms;  /* median wall time */
    img_diff d; /* against the reference */
    rc_stats st;
} result;

/* Renders `runs` times on pool p; keeps the image of the last run in rgba. */
static int time_frame(pool *p, rc_frame *f, float *rgba, int runs, result *res) {
    int rows = 8, ntiles = (f->height + rows - 1) / rows, nt = pool_threads(p);
    rc_scratch **scratch = calloc((size_t)nt, sizeof *scratch);
    rc_stats *ts = calloc((size_t)ntiles, sizeof *ts);
    double *times = calloc((size_t)runs, sizeof *times);
    if (!scratch || !ts || !times) return -1;
    for (int i = 0; i < nt; i++) scratch[i] = rc_scratch_new();
    frame_run fr = {f, rgba, rows, scratch, ts};
    for (int r = 0; r < runs; r++) {
        memset(ts, 0, (size_t)ntiles * sizeof *ts);
        double t0 = clk_now();
        pool_run(p, ntiles, tile_task, &fr);
        times[r] = (clk_now() - t0) * 1e3;
    }
    qsort(times, (size_t)runs, sizeof *times, cmp_double);
    res->ms = runs % 2 ? times[runs / 2] : 0.5 * (times[runs / 2 - 1] + times[runs / 2]);
    memset(&res->st, 0, sizeof res->st);
    for (int i = 0; i < ntiles; i++) rc_stats_add(&res->st, &ts[i]);
    for (int i = 0; i < nt; i++) rc_scratch_free(scratch[i]);
    free(scratch), free(ts), free(times);
    return 0;
}

static int run_one(pool *p, const scene *s, const cam_params *cp, const rc_options *o, int size,
                   int runs, const float *ref, float *img, result *res) {
    char err[256];
    rc_frame f;
    cam_params c = *cp; /* set up in the volume's world, as the server does (server/job.c) */
    cam_params_set_volume(&c, s->v);
    if (rc_frame_init(&f, s->v, &c, &s->ms, o, size, size, err)) {
        fprintf(stderr, "accuracy: %s: %s\n", s->name, err);
        return -1;
    }
    int rc = time_frame(p, &f, img, runs, res);
    rc_frame_destroy(&f);
    if (ref) img_compare(img, ref, (size_t)size * size, &res->d);
    return rc;
}

/* t(1 thread) / t(2 threads) of the coherent frame: the median of npairs alternating pairs, so
 * a burst of load elsewhere on the machine hits both sides of a ratio; the medians of each side
 * in *t1, *t2. warm: one frame for all renders, its cell classes filled by a render before the
 * pairs (the server's case while a user orbits: its class tables outlive the frame); cold: a
 * new frame per render, which fills its classes as its rays reach them (a new material set). */
static double scaling_pairs(pool *p1, pool *p2, const scene *s, const cam_params *cp,
                            const rc_options *o, int size, int npairs, int warm, float *img,
                            double *t1, double *t2) {
    double ratios[64] = {0}, t1s[64] = {0}, t2s[64] = {0};
    *t1 = *t2 = 0;
    rc_frame f;
    char err[256];
    cam_params c = *cp;
    cam_params_set_volume(&c, s->v);
    if (warm && rc_frame_init(&f, s->v, &c, &s->ms, o, size, size, err)) {
        fprintf(stderr, "accuracy: %s: %s\n", s->name, err);
        return 0;
    }
    result a, b;
    if (warm) time_frame(p2, &f, img, 1, &a);
    for (int r = 0; r < npairs; r++) {
        if (warm) {
            time_frame(p2, &f, img, 1, &a);
            time_frame(p1, &f, img, 1, &b);
        } else {
            run_one(p2, s, cp, o, size, 1, NULL, img, &a);
            run_one(p1, s, cp, o, size, 1, NULL, img, &b);
        }
        ratios[r] = b.ms / a.ms;
        t1s[r] = b.ms;
        t2s[r] = a.ms;
    }
    if (warm) rc_frame_destroy(&f);
    qsort(ratios, (size_t)npairs, sizeof *ratios, cmp_double);
    qsort(t1s, (size_t)npairs, sizeof *t1s, cmp_double);
    qsort(t2s, (size_t)npairs, sizeof *t2s, cmp_double);
    *t1 = t1s[npairs / 2], *t2 = t2s[npairs / 2];
    return ratios[npairs / 2];
}

static void print_row(FILE *out, const char *label, const result *r) {
    fprintf(out,
            "  %-18s %9.1f ms  max %7.4f (%5.2f/255)  PSNR %6.1f dB  cells b/v/c %9llu %9llu "
            "%8llu  bricks skip/unif %8llu %8llu  splits new/reused %7llu %7llu  samples %llu\n",
            label, r->ms, r->d.max_abs, r->d.max_abs * 255, r->d.psnr,
            (unsigned long long)r->st.cells_blank, (unsigned long long)r->st.cells_voxel,
            (unsigned long long)r->st.cells_complex, (unsigned long long)r->st.bricks_skipped,
            (unsigned long long)r->st.bricks_uniform, (unsigned long long)r->st.splits_computed,
            (unsigned long long)r->st.splits_reused, (unsigned long long)r->st.samples);
}

static void json_row(FILE *j, const char *label, double step, const result *r, int last) {
    fprintf(j,
            "      {\"algorithm\": \"%s\", \"step\": %g, \"ms\": %.3f, \"max_error\": %.6g, "
            "\"max_error_u8\": %.0f, \"psnr\": %.3f, \"cells_blank\": %llu, \"cells_voxel\": %llu, "
            "\"cells_complex\": %llu, \"bricks_skipped\": %llu, \"bricks_uniform\": %llu, "
            "\"splits_computed\": %llu, \"splits_reused\": %llu, \"samples\": %llu, "
            "\"segments\": %llu, \"early_terminated\": %llu}%s\n",
            label, step, r->ms, r->d.max_abs, r->d.max_u8, isinf(r->d.psnr) ? 999.0 : r->d.psnr,
            (unsigned long long)r->st.cells_blank, (unsigned long long)r->st.cells_voxel,
            (unsigned long long)r->st.cells_complex, (unsigned long long)r->st.bricks_skipped,
            (unsigned long long)r->st.bricks_uniform, (unsigned long long)r->st.splits_computed,
            (unsigned long long)r->st.splits_reused, (unsigned long long)r->st.samples,
            (unsigned long long)r->st.segments, (unsigned long long)r->st.early_terminated,
            last ? "" : ",");
}

static int add_phantom(scene *s, ph_kind k, const char *name) {
    char err[256];
    s->v = ph_new(k, 128, err);
    if (!s->v) {
        fprintf(stderr, "accuracy: %s\n", err);
        return -1;
    }
    snprintf(s->name, sizeof s->name, "%s", name);
    if (k == PH_ML) {
        /* ML in [0,1]: a green shell and a white core; extinctions per world unit of a 127-wide
         * box. */
        mat m[2] = {{0.35, 0.55, {0.2f, 0.8f, 0.3f}, 0.02},
                    {0.55, 1.0, {0.95f, 0.95f, 0.9f}, 0.08}};
        return mat_set_init(&s->ms, m, 2, err);
    }
    /* The paper's scenes: a faint cube, two denser spheres. */
    mat m[3] = {{30, 100, {0.2f, 0.4f, 1.0f}, 0.01},
                {100, 180, {1.0f, 0.85f, 0.5f}, 0.05},
                {180, 255, {1.0f, 0.3f, 0.25f}, 0.12}};
    return mat_set_init(&s->ms, m, 3, err);
}

static int add_file(scene *s, const char *path) {
    char err[256];
    s->v = vol_load(path, NULL, err);
    if (!s->v) {
        fprintf(stderr, "accuracy: %s\n", err);
        return -1;
    }
    const char *base = strrchr(path, '/');
    snprintf(s->name, sizeof s->name, "%s", base ? base + 1 : path);
    /* Two materials over the upper part of the value range: tissue-like and bone-like. */
    double lo = s->v->vmin, span = s->v->vmax - s->v->vmin, ext[3];
    vol_extent(s->v, ext);
    double diag = sqrt(ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]);
    mat m[2] = {{lo + 0.40 * span, lo + 0.55 * span, {0.9f, 0.6f, 0.5f}, 1.5 / diag},
                {lo + 0.55 * span, s->v->vmax, {1.0f, 1.0f, 0.95f}, 20.0 / diag}};
    return mat_set_init(&s->ms, m, 2, err);
}

/* A preset file's camera and materials (proto/presets.h) over the volume at path. */
static int add_preset(scene *s, const char *preset, const char *path) {
    char err[256];
    proto_request *r = malloc(sizeof *r);
    if (!r || proto_preset_load(preset, r, err) != 0) {
        fprintf(stderr, "accuracy: %s\n", r ? err : "out of memory");
        free(r);
        return -1;
    }
    s->v = vol_load(path, NULL, err);
    if (!s->v) {
        fprintf(stderr, "accuracy: %s\n", err);
        free(r);
        return -1;
    }
    const char *pb = strrchr(preset, '/'), *vb = strrchr(path, '/');
    snprintf(s->name, sizeof s->name, "%s, preset %s", vb ? vb + 1 : path, pb ? pb + 1 : preset);
    s->ms = r->mats;
    s->cam = r->camera;
    s->opt = r->opt;
    s->has_cam = 1;
    free(r);
    return 0;
}

int main(int argc, char **argv) {
    int size = 512, runs = 5, quick = 0, phantoms = 1;
    const char *json_path = "bench/out/accuracy.json";
    scene scenes[16];
    int ns = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--size") && i + 1 < argc)
            size = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--runs") && i + 1 < argc)
            runs = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--json") && i + 1 < argc)
            json_path = argv[++i];
        else if (!strcmp(argv[i], "--quick"))
            quick = 1;
        else if (!strcmp(argv[i], "--no-phantoms"))
            phantoms = 0;
        else if (!strcmp(argv[i], "--preset") && i + 2 < argc) {
            if (ns < 12 && add_preset(&scenes[ns], argv[i + 1], argv[i + 2]) == 0) ns++;
            i += 2;
        } else if (argv[i][0] == '-') {
            fprintf(stderr, "usage: accuracy [--size N] [--runs R] [--json FILE] [--quick] "
                            "[--no-phantoms] [--preset PRESET.json VOLUME]... [VOLUME...]\n");
            return 2;
        } else if (ns < 12 && add_file(&scenes[ns], argv[i]) == 0)
            ns++;
    }
    if (size < 16 || size > 4096 || runs < 1) {
        fprintf(stderr, "accuracy: --size in 16..4096, --runs >= 1\n");
        return 2;
    }
    /* The phantoms first, then the volumes given. */
    scene all[16];
    int n = 0;
    if (phantoms && add_phantom(&all[n], PH_TANGENT, "tangent spheres 128^3") == 0) n++;
    if (phantoms && add_phantom(&all[n], PH_NESTED, "nested spheres 128^3") == 0) n++;
    if (phantoms && add_phantom(&all[n], PH_ML, "Marschner-Lobb 128^3") == 0) n++;
    for (int i = 0; i < ns; i++) all[n++] = scenes[i];

    char err[256];
    pool *p2 = pool_new(2, 0, err), *p1 = pool_new(1, 0, err);
    if (!p1 || !p2) {
        fprintf(stderr, "accuracy: %s\n", err);
        return 1;
    }
    FILE *j = fopen(json_path, "w");
    if (!j) {
        fprintf(stderr, "accuracy: cannot write %s\n", json_path);
        return 1;
    }
    size_t npx = (size_t)size * size;
    float *ref = malloc(npx * 16), *img = malloc(npx * 16);
    double fixed_steps[4] = {1, 0.5, 0.25, 0.125};
    double worst_ratio_match = 0, worst_ratio_half = 0, worst_err = 0, min_scaling = 1e9,
           min_scaling_cold = 1e9;
    int all_faster_than_half = 1;
    fprintf(j, "{\"size\": %d, \"runs\": %d, \"threads\": %d, \"scenes\": [\n", size, runs,
            pool_threads(p2));
    printf("cohray accuracy and speed, %dx%d, median of %d runs, %d threads\n", size, size, runs,
           pool_threads(p2));
    for (int si = 0; si < n; si++)
        for (int proj = 0; proj < (all[si].has_cam ? 1 : 2); proj++) {
            scene *s = &all[si];
            cam_params cp;
            cam_params_default(&cp);
            cp.projection = proj ? CAM_PERSPECTIVE : CAM_ORTHO;
            cp.azimuth = 30, cp.elevation = 20;
            if (s->has_cam) cp = s->cam;
            int last = si == n - 1 && (proj == 1 || s->has_cam);
            rc_options o;
            rc_options_default(&o);
            if (s->has_cam) o = s->opt; /* the preset's mode, shading, clipping */
            result r;
            const char *pname = s->has_cam ? "the preset's camera"
                                : proj     ? "perspective fov 30 (azimuth 30, elevation 20)"
                                           : "orthographic (azimuth 30, elevation 20)";
            printf("\n%s, %s\n", s->name, pname);
            fprintf(j, "  {\"scene\": \"%s\", \"projection\": \"%s\", \"rows\": [\n", s->name,
                    s->has_cam ? "preset"
                    : proj     ? "perspective"
                               : "orthographic");
            o.algorithm = RC_REFERENCE;
            run_one(p2, s, &cp, &o, size, quick ? 1 : runs, NULL, ref, &r);
            memset(&r.d, 0, sizeof r.d);
            r.d.psnr = INFINITY;
            print_row(stdout, "reference", &r);
            json_row(j, "reference", 0, &r, 0);
            result fixed[16];
            double steps[16];
            int nf = 0;
            o.algorithm = RC_FIXED;
            for (int k = 0; k < 4; k++) {
                o.step = steps[nf] = fixed_steps[k];
                run_one(p2, s, &cp, &o, size, runs, ref, img, &fixed[nf]);
                char label[32];
                snprintf(label, sizeof label, "fixed %g", o.step);
                print_row(stdout, label, &fixed[nf]);
                json_row(j, "fixed", o.step, &fixed[nf], 0);
                nf++;
            }
            o.algorithm = RC_COHERENT;
            o.split = RC_SPLIT_BISECT;
            result bis, coh;
            run_one(p2, s, &cp, &o, size, runs, ref, img, &bis);
            print_row(stdout, "coherent bisect", &bis);
            json_row(j, "coherent-bisect", 0, &bis, 0);
            o.split = RC_SPLIT_EXACT;
            run_one(p2, s, &cp, &o, size, runs, ref, img, &coh);
            print_row(stdout, "coherent exact", &coh);
            /* Keep halving the fixed step until it matches the coherent error. */
            double step = 0.125;
            int matched = -1;
            for (int k = 0; k < nf; k++)
                if (fixed[k].d.max_abs <= coh.d.max_abs &&
                    (matched < 0 || fixed[k].ms < fixed[matched].ms))
                    matched = k;
            o.algorithm = RC_FIXED;
            while (matched < 0 && step / 2 >= MIN_STEP && nf < 16 && !quick) {
                step /= 2;
                o.step = steps[nf] = step;
                run_one(p2, s, &cp, &o, size, runs < 3 ? runs : 3, ref, img, &fixed[nf]);
                char label[32];
                snprintf(label, sizeof label, "fixed %g", step);
                print_row(stdout, label, &fixed[nf]);
                json_row(j, "fixed", step, &fixed[nf], 0);
                if (fixed[nf].d.max_abs <= coh.d.max_abs) matched = nf;
                nf++;
            }
            /* Threads: the same coherent frame on one thread and on two, alternately (see
             * scaling_pairs()), warm and cold. */
            o.algorithm = RC_COHERENT;
            int npairs = runs < 64 ? runs : 64;
            double t1w, t2w, t1c, t2c;
            double scaling = scaling_pairs(p1, p2, s, &cp, &o, size, npairs, 1, img, &t1w, &t2w);
            double scaling_cold =
                scaling_pairs(p1, p2, s, &cp, &o, size, npairs, 0, img, &t1c, &t2c);
            json_row(j, "coherent", 0, &coh, 1);
            double half = fixed[1].ms / coh.ms;
            if (half < 1) all_faster_than_half = 0;
            if (coh.d.max_abs > worst_err) worst_err = coh.d.max_abs;
            if (scaling < min_scaling) min_scaling = scaling;
            if (scaling_cold < min_scaling_cold) min_scaling_cold = scaling_cold;
            if (worst_ratio_half == 0 || half < worst_ratio_half) worst_ratio_half = half;
            printf("  -> coherent max error %.5f (%.2f/255); fixed 0.5 takes %.1fx coherent's time",
                   coh.d.max_abs, coh.d.max_abs * 255, half);
            double match_ratio;
            if (matched >= 0) {
                match_ratio = fixed[matched].ms / coh.ms;
                printf("; the fastest fixed step as accurate (%g) takes %.1fx\n", steps[matched],
                       match_ratio);
            } else {
                /* No step down to MIN_STEP matches: the ratio is at least the smallest's. */
                match_ratio = fixed[nf - 1].ms / coh.ms;
                printf("; no fixed step down to %g is as accurate (at %g: max error %.4f, "
                       "%.1fx the time): ratio > %.1fx\n",
                       steps[nf - 1], steps[nf - 1], fixed[nf - 1].d.max_abs, match_ratio,
                       match_ratio);
            }
            if (worst_ratio_match == 0 || match_ratio < worst_ratio_match)
                worst_ratio_match = match_ratio;
            printf("  -> t(1 thread) / t(2 threads) = %.2f (median of %d alternating pairs; "
                   "medians %.1f / %.1f ms); cold, each frame filling its cell classes: %.2f "
                   "(%.1f / %.1f ms)\n",
                   scaling, npairs, t1w, t2w, scaling_cold, t1c, t2c);
            fprintf(j,
                    "    ], \"fixed_half_over_coherent\": %.3f, \"matching_fixed_step\": %g, "
                    "\"matching_fixed_over_coherent\": %.3f, \"matched\": %s, "
                    "\"t1_over_t2\": %.3f, \"t1_over_t2_cold\": %.3f}%s\n",
                    half, matched >= 0 ? steps[matched] : steps[nf - 1], match_ratio,
                    matched >= 0 ? "true" : "false", scaling, scaling_cold, last ? "" : ",");
        }
    fprintf(
        j,
        "], \"summary\": {\"worst_coherent_max_error\": %.6g, \"min_fixed_half_over_coherent\": "
        "%.3f, \"min_matching_fixed_over_coherent\": %.3f, \"min_t1_over_t2\": %.3f, "
        "\"min_t1_over_t2_cold\": %.3f}}\n",
        worst_err, worst_ratio_half, worst_ratio_match, min_scaling, min_scaling_cold);
    fclose(j);
    printf("\nheadline over all scenes and projections:\n"
           "  coherent max error vs reference: %.5f = %.2f/255 (target <= 1/255)\n"
           "  fixed step 0.5 time / coherent time: >= %.2f (target > 1)%s\n"
           "  accurate-enough fixed step time / coherent time: >= %.1f (target >= 5)\n"
           "  t(1 thread) / t(2 threads): >= %.2f (target >= 1.85); cold frames: >= %.2f\n"
           "  JSON: %s\n",
           worst_err, worst_err * 255, worst_ratio_half, all_faster_than_half ? "" : " MISSED",
           worst_ratio_match, min_scaling, min_scaling_cold, json_path);
    free(ref), free(img);
    for (int i = 0; i < n; i++) vol_free(all[i].v);
    pool_free(p1), pool_free(p2);
    return 0;
}
