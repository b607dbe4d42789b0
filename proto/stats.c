/* stats.c - builds the stats JSON from a frame's counters and timings (see stats.h).
 *
 * Built with cJSON (the one JSON library, kept inside proto/): it escapes strings, writes a
 * non-finite number as null, and prints whole doubles without a fraction, so counters read back
 * exactly (up to 2^53, far beyond any frame's count). */
#include "stats.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int proto_tile_summary(const double *ms, int n, proto_timing *t) {
    if (n <= 0 || !ms) {
        t->tiles = 0;
        t->tile_ms_min = t->tile_ms_median = t->tile_ms_max = 0;
        return 0;
    }
    double *v = malloc((size_t)n * sizeof *v);
    if (!v) return -1;
    memcpy(v, ms, (size_t)n * sizeof *v);
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    t->tiles = n;
    t->tile_ms_min = v[0];
    t->tile_ms_max = v[n - 1];
    t->tile_ms_median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
    free(v);
    return 0;
}

/* Milliseconds rounded to microseconds: more digits are noise and only lengthen the header. */
static double ms_round(double ms) {
    return isfinite(ms) ? round(ms * 1000.0) / 1000.0 : ms;
}

/* cJSON_Add*ToObject return NULL on failure; one flag collects them all. */
static void add_num(cJSON *o, const char *k, double v, int *bad) {
    if (!cJSON_AddNumberToObject(o, k, v)) *bad = 1;
}
static void add_ms(cJSON *o, const char *k, double v, int *bad) {
    add_num(o, k, ms_round(v), bad);
}
static void add_u64(cJSON *o, const char *k, uint64_t v, int *bad) {
    add_num(o, k, (double)v, bad);
}
static cJSON *add_obj(cJSON *o, const char *k, int *bad) {
    cJSON *c = cJSON_AddObjectToObject(o, k);
    if (!c) *bad = 1;
    return c;
}

char *proto_stats_json(const rc_stats *s, const proto_timing *t) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;

    add_num(root, "width", t->width, &bad);
    add_num(root, "height", t->height, &bad);
    if (t->algorithm && !cJSON_AddStringToObject(root, "algorithm", t->algorithm)) bad = 1;
    if (t->split && !cJSON_AddStringToObject(root, "split", t->split)) bad = 1;

    cJSON *tm = add_obj(root, "time_ms", &bad);
    if (tm) {
        add_ms(tm, "queue", t->queue_ms, &bad);
        add_ms(tm, "load", t->load_ms, &bad);
        add_ms(tm, "render", t->render_ms, &bad);
        add_ms(tm, "encode", t->encode_ms, &bad);
        add_ms(tm, "total", t->total_ms, &bad);
    }
    add_ms(root, "cpu_ms", t->cpu_ms, &bad);
    add_num(root, "threads", t->threads, &bad);

    cJSON *tl = add_obj(root, "tiles", &bad);
    if (tl) {
        add_num(tl, "count", t->tiles, &bad);
        add_ms(tl, "min_ms", t->tile_ms_min, &bad);
        add_ms(tl, "median_ms", t->tile_ms_median, &bad);
        add_ms(tl, "max_ms", t->tile_ms_max, &bad);
    }

    add_u64(root, "rays", s->rays, &bad);
    add_u64(root, "rays_hit", s->rays_hit, &bad);
    add_u64(root, "early_terminated", s->early_terminated, &bad);

    cJSON *cl = add_obj(root, "cells", &bad);
    if (cl) {
        add_u64(cl, "blank", s->cells_blank, &bad);
        add_u64(cl, "voxel", s->cells_voxel, &bad);
        add_u64(cl, "complex", s->cells_complex, &bad);
    }
    cJSON *br = add_obj(root, "bricks", &bad);
    if (br) {
        add_u64(br, "skipped", s->bricks_skipped, &bad);
        add_u64(br, "uniform", s->bricks_uniform, &bad);
    }
    cJSON *sp = add_obj(root, "splits", &bad);
    if (sp) {
        add_u64(sp, "computed", s->splits_computed, &bad);
        add_u64(sp, "reused", s->splits_reused, &bad);
    }
    add_u64(root, "samples", s->samples, &bad);
    add_u64(root, "segments", s->segments, &bad);

    char *txt = bad ? NULL : cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    /* A copy from our own malloc, so "caller frees with free()" holds whatever allocator cJSON
     * was given (cJSON_InitHooks). */
    char *out = txt ? strdup(txt) : NULL;
    cJSON_free(txt);
    return out;
}
