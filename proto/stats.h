/* stats.h - the stats JSON every render reports (DESIGN.md "Stats every render reports").
 *
 * The server (and the CLI) collect two things per frame: the renderer's counters (rc_stats,
 * summed over the tiles) and the wall and CPU times around them (proto_timing, filled by the
 * job). proto_stats_json() turns both into one JSON object, the same text whether it goes into
 * an HTTP header (image responses), beside the base64 image (json responses) or to stdout.
 *
 * Shape (one line, no whitespace; times in milliseconds, rounded to microseconds):
 *   {"width":512,"height":512,"algorithm":"coherent","split":"exact",
 *    "mode":"composite","optical_model":"materials","shading":false,"clip_planes":0,
 *    "crop":false,
 *    "time_ms":{"queue":..,"load":..,"render":..,"encode":..,"total":..},
 *    "cpu_ms":..,"threads":8,
 *    "tiles":{"count":64,"min_ms":..,"median_ms":..,"max_ms":..},
 *    "rays":..,"rays_hit":..,"early_terminated":..,
 *    "cells":{"blank":..,"voxel":..,"complex":..},
 *    "bricks":{"skipped":..,"uniform":..},
 *    "splits":{"computed":..,"reused":..},
 *    "samples":..,"segments":..,
 *    "volume":{"dims":[..],"spacing":[..],"orientation":{..},"warnings":[..]}}
 * "algorithm" and "split" are left out when NULL, "mode" to "crop" when mode is NULL, "volume"
 * when t->volume is (its orientation and warnings as in place.h); mode "isosurface" adds
 * "iso":value after "mode". optical_model is "materials", "transfer_function" or "none" (an
 * isosurface without either). Counters are JSON numbers, exact up to 2^53.
 * A time that is not finite is written as null. Thread-safe; no globals.
 *
 * It also writes the server-wide stats of GET /api/stats (proto_server_stats_json, below). */
#ifndef COHRAY_STATS_H
#define COHRAY_STATS_H

#include <stddef.h>
#include <stdint.h>

#include "../core/render.h"

typedef struct proto_timing {
    /* Wall time of each phase, and of the whole request. */
    double queue_ms;  /* accepted -> first tile started (waiting for the pool) */
    double load_ms;   /* waiting for the volume (0 when the cache had it) */
    double render_ms; /* first tile started -> last tile finished */
    double encode_ms; /* image encoding */
    double total_ms;  /* accepted -> response ready */
    double cpu_ms;    /* CPU time summed over the tiles' threads */
    int threads;      /* worker threads that rendered tiles of this frame */
    int tiles;        /* tiles in the frame */
    double tile_ms_min, tile_ms_median, tile_ms_max; /* see proto_tile_summary() */
    /* What was rendered (proto_timing_describe()); mode NULL omits it all. */
    const char *mode;               /* rc_mode_name() */
    double iso;                     /* mode isosurface: the surface's value */
    const char *optical_model;      /* "materials", "transfer_function", "none" */
    int shading, clip_planes, crop; /* shading on; planes; a crop box */
    int width, height;
    const char *algorithm, *split; /* rc_algorithm_name() / rc_split_name(); NULL to omit */
    const vol *volume; /* the volume rendered (read while the JSON is made); NULL to omit */
} proto_timing;

/* Sets t->tiles = n and t->tile_ms_min/median/max from the n tile times in ms (the median of an
 * even count is the mean of the middle two; all 0 when n == 0). `ms` is not modified. Returns 0,
 * or -1 when out of memory (it sorts a copy; the fields are then left unchanged). */
int proto_tile_summary(const double *ms, int n, proto_timing *t);

/* Sets what was rendered (mode to crop) from a frame's options and optical model (a mat_set with
 * no boundaries is the empty model of an isosurface without one: "none"). */
void proto_timing_describe(proto_timing *t, const rc_options *o, const mat_set *m);

/* The stats JSON as a malloc'd NUL-terminated string (caller frees), or NULL when out of
 * memory. */
char *proto_stats_json(const rc_stats *s, const proto_timing *t);

/* ---- the server's stats (GET /api/stats) ---------------------------------------------------- */

/* The numbers the server's counters and its volume cache report, as plain structs. They live here,
 * not in server/, because proto turns them into JSON and dependencies point server -> proto ->
 * core: server/metrics.h names the first `metrics_snapshot` (a typedef), and server/cache.h's
 * cache_stats has the same fields as proto_cache_stats (it can become a typedef of it too). */
#define PROTO_STATUS_MAX 16
typedef struct proto_server_metrics {
    double uptime_s;   /* since the counters were made (monotonic clock) */
    uint64_t requests; /* HTTP requests answered */
    /* By status: the distinct statuses seen, ascending; status_other counts those beyond the
     * table or outside 100..599. */
    int nstatus;
    int status[PROTO_STATUS_MAX];
    uint64_t status_count[PROTO_STATUS_MAX];
    uint64_t status_other;
    /* Latency: nearest-rank percentiles (0 before any request), the exact maximum, the sum. */
    double latency_p50_ms, latency_p90_ms, latency_p99_ms;
    double latency_max_ms;
    double latency_sum_ms;
    /* Renders: completed (not cancelled) and cancelled (the client left) are disjoint; tiles,
     * time and totals count both (the work was done). */
    uint64_t renders, renders_cancelled;
    uint64_t tiles_rendered, tiles_skipped;
    double tiles_per_second; /* tiles rendered / uptime */
    double render_ms_total;  /* render wall time summed over the renders */
    rc_stats totals;         /* the renderer's counters summed over the renders */
} proto_server_metrics;

typedef struct proto_cache_stats {
    uint64_t hits, misses, loads, load_failures, evictions;
    size_t bytes, budget; /* bytes held now; the budget */
    int entries_loaded;
} proto_cache_stats;

/* The JSON for GET /api/stats, malloc'd (caller frees), or NULL when out of memory:
 *   {"uptime_s":..,"threads":..,
 *    "requests":{"total":..,"by_status":{"200":..,"404":..}},
 *    "latency_ms":{"p50":..,"p90":..,"p99":..,"max":..},
 *    "renders":{"completed":..,"cancelled":..,"render_ms":..},
 *    "tiles":{"rendered":..,"skipped":..,"per_second":..},
 *    "cache":{"hits":..,"misses":..,"loads":..,"load_failures":..,"evictions":..,"bytes":..,
 *             "budget":..,"loaded":..},
 *    "queue":{"jobs":..,"max":..},
 *    "totals":{"rays":..,"cells":{"blank":..,"voxel":..,"complex":..},
 *              "splits":{"computed":..,"reused":..}},
 *    "in_flight":[...]}
 * by_status lists each status seen (keys in ascending order) and "other" when status_other is
 * nonzero. Times in ms and rates are rounded to 3 decimals. in_flight_json is a JSON array made
 * by the caller (NULL: []); text that is not a JSON array is written as null, so one bad list
 * does not cost the whole answer. */
char *proto_server_stats_json(const proto_server_metrics *m, const proto_cache_stats *c,
                              int queue_jobs, int max_queue, int threads,
                              const char *in_flight_json);

#endif
