/* http_status.c - the status routes: GET /api/health, /api/stats, /metrics, /api/presets. */
#include "http_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "../proto/reply.h"

enum MHD_Result http_handle_health(req_ctx *c) {
    http_server *s = c->s;
    char *body =
        proto_health_json(clk_now() - s->t_start, pool_threads(s->pool), pool_jobs(s->pool));
    return http_reply_ok(c, body, "application/json");
}

/* The renders in flight with their progress, copied under the lock. Returns how many. */
static int in_flight(http_server *s, proto_render_progress **out) {
    pthread_mutex_lock(&s->mu);
    int n = 0;
    for (req_ctx *c = s->pending; c; c = c->next)
        if (c->kind == A_RENDER) n++;
    proto_render_progress *p = calloc(n > 0 ? (size_t)n : 1, sizeof *p);
    int k = 0;
    for (req_ctx *c = s->pending; p && c; c = c->next) {
        if (c->kind != A_RENDER) continue;
        proto_render_progress *e = &p[k++];
        e->id = c->render_id;
        snprintf(e->volume, sizeof e->volume, "%.*s", (int)sizeof e->volume - 1, c->req.volume);
        e->width = c->req.width;
        e->height = c->req.height;
        e->tiles_total = c->job_live ? c->job.ntiles : 0;
        e->tiles_done = c->job_live ? atomic_load(&c->job.tiles_done) : 0;
        e->loading = !c->job_live;
        e->elapsed_ms = (clk_now() - c->t_accept) * 1e3;
    }
    pthread_mutex_unlock(&s->mu);
    /* The cache's lock is taken after ours is released: never the two at once. */
    for (int i = 0; p && i < k; i++) {
        cache_info ci;
        if (p[i].loading && cache_get(s->cache, p[i].volume, &ci) == 0) {
            p[i].load_done = (double)ci.load_done;
            p[i].load_total = (double)ci.load_total;
        }
    }
    *out = p;
    return p ? k : 0;
}

/* server/cache.h's cache_stats has the same fields as proto's plain struct. */
static void cache_numbers(http_server *s, proto_cache_stats *out) {
    cache_stats cs;
    cache_get_stats(s->cache, &cs);
    memset(out, 0, sizeof *out);
    out->hits = cs.hits;
    out->misses = cs.misses;
    out->loads = cs.loads;
    out->load_failures = cs.load_failures;
    out->evictions = cs.evictions;
    out->bytes = cs.bytes;
    out->budget = cs.budget;
    out->entries_loaded = cs.entries_loaded;
}

enum MHD_Result http_handle_stats(req_ctx *c) {
    http_server *s = c->s;
    metrics_snapshot ms;
    metrics_get(s->metrics, &ms);
    proto_cache_stats cs;
    cache_numbers(s, &cs);
    proto_render_progress *fl = NULL;
    int nfl = in_flight(s, &fl);
    char *flj = fl ? proto_in_flight_json(fl, nfl) : NULL;
    free(fl);
    char *body = proto_server_stats_json(&ms, &cs, pool_jobs(s->pool), s->max_queue,
                                         pool_threads(s->pool), flj);
    free(flj);
    return http_reply_ok(c, body, "application/json");
}

enum MHD_Result http_handle_metrics(req_ctx *c) {
    http_server *s = c->s;
    metrics_snapshot ms;
    metrics_get(s->metrics, &ms);
    proto_cache_stats cs;
    cache_numbers(s, &cs);
    char *body = metrics_prometheus(&ms, &cs, pool_jobs(s->pool), pool_threads(s->pool));
    return http_reply_ok(c, body, "text/plain; version=0.0.4; charset=utf-8");
}

enum MHD_Result http_handle_presets(req_ctx *c) {
    char *body = strdup(c->s->presets ? c->s->presets : "{\"presets\":[]}");
    return http_reply_ok(c, body, "application/json");
}
