/* metrics.h - the server's counters: requests by status, latency percentiles, renders, tiles.
 *
 * Everything /api/stats and /metrics report that is not the cache's or the pool's own. Updates
 * take one mutex (a few per request, none per tile); latency percentiles come from a histogram
 * of logarithmic buckets (1/16 octave, so a percentile is within ~4.5 % of the true value; 2.2 %
 * as done here) over the whole uptime, plus the exact maximum. Thread-safe.
 *
 * Precisely: buckets are 2^(1/16) (4.4 %) wide from 2^-10 ms (~1 us) to 2^26 ms (~19 h), with one
 * bucket below and one above; a percentile is the nearest-rank one (the ceil(q*n)-th smallest
 * latency), reported as its bucket's geometric centre, so within a factor 2^(1/32) (2.2 %) of
 * the true value, and clamped to the exact minimum and maximum (one distinct value is thus
 * reported exactly). Below 1 us the error is under 1 us; above 2^26 ms a percentile is reported
 * as the maximum. Uptime runs on CLOCK_MONOTONIC. A
 * latency that is negative or not finite counts as 0. */
#ifndef COHRAY_METRICS_H
#define COHRAY_METRICS_H

#include <stdint.h>

#include "../core/render.h"
#include "../proto/stats.h"

typedef struct metrics metrics;

metrics *metrics_new(void); /* NULL when out of memory */
void metrics_free(metrics *m);

/* One HTTP request answered with `status` after `latency_ms`. */
void metrics_request(metrics *m, int status, double latency_ms);
/* One render finished (cancelled: the client left; its skipped tiles were not rendered). A
 * cancelled render counts in renders_cancelled, not in renders; its tiles, time and counters
 * count like any other's (the work was done). */
void metrics_render(metrics *m, const rc_stats *s, int tiles_rendered, int tiles_skipped,
                    double render_ms, int cancelled);

/* What metrics_get() returns: a plain struct defined in proto/stats.h (as proto_server_metrics,
 * since proto writes it as JSON and dependencies point server -> proto), here under its own name.
 * Its comments say what each field counts. */
#define METRICS_STATUS_MAX PROTO_STATUS_MAX
typedef proto_server_metrics metrics_snapshot;

/* A consistent copy of every counter, taken under the mutex; the percentiles are computed from
 * the histogram here (O(buckets)), not on each request. */
void metrics_get(metrics *m, metrics_snapshot *out);

/* The Prometheus text exposition format 0.0.4 of a snapshot, the cache's numbers (server/cache.h's
 * cache_stats has the same fields: copy them over, or make it a typedef of proto_cache_stats),
 * the jobs queued and the worker threads: malloc'd (caller frees), or NULL when out of memory. For
 * GET /metrics, served as "text/plain; version=0.0.4; charset=utf-8". Metrics (all prefixed
 * cohray_): requests_total{status="200"} counter     request_latency_ms{quantile="0.5|0.9|0.99"}
 * summary request_latency_ms_sum, _count            request_latency_max_ms gauge (exact)
 *   renders_total, renders_cancelled_total    render_ms_total counter
 *   tiles_rendered_total, tiles_skipped_total counters
 *   cache_{hits,misses,loads,load_failures,evictions}_total counters
 *   cache_bytes, cache_budget_bytes, cache_entries_loaded, queue_jobs, threads,
 *   uptime_seconds gauges
 *   rays_total, cells_total{class="blank|voxel|complex"}, splits_total{kind="computed|reused"}
 *   counters */
char *metrics_prometheus(const metrics_snapshot *m, const proto_cache_stats *c, int queue_jobs,
                         int threads);

#endif
