/* stats.c - builds the stats JSON from a frame's counters and timings, and the server-wide stats
 * JSON of GET /api/stats from the server's counters (see stats.h).
 *
 * Built with cJSON (the one JSON library, kept inside proto/): it escapes strings, writes a
 * non-finite number as null, and prints whole doubles without a fraction, so counters read back
 * exactly (up to 2^53, far beyond any frame's count). */
#include "stats.h"
#include "place.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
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

void proto_timing_describe(proto_timing *t, const rc_options *o, const mat_set *m) {
    t->mode = rc_mode_name(o->mode);
    t->iso = o->iso;
    t->optical_model = m->from_tf ? "transfer_function" : m->nb > 0 ? "materials" : "none";
    t->shading = o->shading.on != 0;
    t->clip_planes = o->clip.nplanes;
    t->crop = o->clip.crop != 0;
}

char *proto_stats_json(const rc_stats *s, const proto_timing *t) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;

    add_num(root, "width", t->width, &bad);
    add_num(root, "height", t->height, &bad);
    if (t->algorithm && !cJSON_AddStringToObject(root, "algorithm", t->algorithm)) bad = 1;
    if (t->split && !cJSON_AddStringToObject(root, "split", t->split)) bad = 1;
    if (t->mode) {
        if (!cJSON_AddStringToObject(root, "mode", t->mode)) bad = 1;
        if (strcmp(t->mode, rc_mode_name(RC_MODE_ISO)) == 0) add_num(root, "iso", t->iso, &bad);
        const char *m = t->optical_model ? t->optical_model : "none";
        if (!cJSON_AddStringToObject(root, "optical_model", m)) bad = 1;
        if (!cJSON_AddBoolToObject(root, "shading", t->shading)) bad = 1;
        add_num(root, "clip_planes", t->clip_planes, &bad);
        if (!cJSON_AddBoolToObject(root, "crop", t->crop)) bad = 1;
    }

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

    if (t->volume) {
        const vol *v = t->volume;
        cJSON *vo = add_obj(root, "volume", &bad);
        if (vo) {
            double dims[3] = {v->nx, v->ny, v->nz}, sp[3] = {v->sx, v->sy, v->sz};
            cJSON *d = cJSON_CreateDoubleArray(dims, 3), *p = cJSON_CreateDoubleArray(sp, 3);
            if (!d || !cJSON_AddItemToObject(vo, "dims", d)) cJSON_Delete(d), bad = 1;
            if (!p || !cJSON_AddItemToObject(vo, "spacing", p)) cJSON_Delete(p), bad = 1;
            proto_volume_place *pl = malloc(sizeof *pl);
            if (pl) {
                proto_volume_place_of(pl, v);
                proto_place_json(vo, pl, &bad);
                free(pl);
            } else {
                bad = 1;
            }
        }
    }

    char *txt = bad ? NULL : cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    /* A copy from our own malloc, so "caller frees with free()" holds whatever allocator cJSON
     * was given (cJSON_InitHooks). */
    char *out = txt ? strdup(txt) : NULL;
    cJSON_free(txt);
    return out;
}

/* ---- the server's stats -------------------------------------------------------------------- */

/* The caller's in-flight list, parsed (so what we emit is valid JSON whatever it holds), or []
 * for NULL, or null for text that is not one JSON array. NULL only when out of memory. */
static cJSON *in_flight_item(const char *json) {
    if (!json) return cJSON_CreateArray();
    const char *end = NULL;
    cJSON *a = cJSON_ParseWithOpts(json, &end, 1); /* 1: nothing may follow the array */
    if (a && cJSON_IsArray(a)) return a;
    cJSON_Delete(a);
    return cJSON_CreateNull();
}

char *proto_server_stats_json(const proto_server_metrics *m, const proto_cache_stats *c,
                              int queue_jobs, int max_queue, int threads,
                              const char *in_flight_json) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;

    add_ms(root, "uptime_s", m->uptime_s, &bad); /* 3 decimals: the same rounding suits s */
    add_num(root, "threads", threads, &bad);

    cJSON *rq = add_obj(root, "requests", &bad);
    if (rq) {
        add_u64(rq, "total", m->requests, &bad);
        cJSON *bs = add_obj(rq, "by_status", &bad);
        int n = m->nstatus < 0 ? 0 : m->nstatus > PROTO_STATUS_MAX ? PROTO_STATUS_MAX : m->nstatus;
        for (int i = 0; bs && i < n; i++) {
            char k[16];
            snprintf(k, sizeof k, "%d", m->status[i]);
            add_u64(bs, k, m->status_count[i], &bad);
        }
        if (bs && m->status_other) add_u64(bs, "other", m->status_other, &bad);
    }
    cJSON *lt = add_obj(root, "latency_ms", &bad);
    if (lt) {
        add_ms(lt, "p50", m->latency_p50_ms, &bad);
        add_ms(lt, "p90", m->latency_p90_ms, &bad);
        add_ms(lt, "p99", m->latency_p99_ms, &bad);
        add_ms(lt, "max", m->latency_max_ms, &bad);
    }
    cJSON *rn = add_obj(root, "renders", &bad);
    if (rn) {
        add_u64(rn, "completed", m->renders, &bad);
        add_u64(rn, "cancelled", m->renders_cancelled, &bad);
        add_ms(rn, "render_ms", m->render_ms_total, &bad);
    }
    cJSON *tl = add_obj(root, "tiles", &bad);
    if (tl) {
        add_u64(tl, "rendered", m->tiles_rendered, &bad);
        add_u64(tl, "skipped", m->tiles_skipped, &bad);
        add_ms(tl, "per_second", m->tiles_per_second, &bad);
    }
    cJSON *ca = add_obj(root, "cache", &bad);
    if (ca) {
        add_u64(ca, "hits", c->hits, &bad);
        add_u64(ca, "misses", c->misses, &bad);
        add_u64(ca, "loads", c->loads, &bad);
        add_u64(ca, "load_failures", c->load_failures, &bad);
        add_u64(ca, "evictions", c->evictions, &bad);
        add_u64(ca, "bytes", c->bytes, &bad);
        add_u64(ca, "budget", c->budget, &bad);
        add_num(ca, "loaded", c->entries_loaded, &bad);
    }
    cJSON *qu = add_obj(root, "queue", &bad);
    if (qu) {
        add_num(qu, "jobs", queue_jobs, &bad);
        add_num(qu, "max", max_queue, &bad);
    }
    cJSON *to = add_obj(root, "totals", &bad);
    if (to) {
        add_u64(to, "rays", m->totals.rays, &bad);
        cJSON *cl = add_obj(to, "cells", &bad);
        if (cl) {
            add_u64(cl, "blank", m->totals.cells_blank, &bad);
            add_u64(cl, "voxel", m->totals.cells_voxel, &bad);
            add_u64(cl, "complex", m->totals.cells_complex, &bad);
        }
        cJSON *sp = add_obj(to, "splits", &bad);
        if (sp) {
            add_u64(sp, "computed", m->totals.splits_computed, &bad);
            add_u64(sp, "reused", m->totals.splits_reused, &bad);
        }
    }
    cJSON *fl = in_flight_item(in_flight_json);
    if (!fl || !cJSON_AddItemToObject(root, "in_flight", fl)) {
        cJSON_Delete(fl);
        bad = 1;
    }

    char *txt = bad ? NULL : cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    char *out = txt ? strdup(txt) : NULL; /* ours to free(), as in proto_stats_json() */
    cJSON_free(txt);
    return out;
}
