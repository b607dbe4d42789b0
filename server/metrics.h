/* metrics.h - the server's counters: requests by status, latency percentiles, renders, tiles.
 *
 * Everything /api/stats and /metrics report that is not the cache's or the pool's own. Updates
 * take one mutex (a few per request, none per tile); latency percentiles come from a histogram
 * of logarithmic buckets (1/16 octave, so a percentile is within ~4.5 % of the true value) over
 * the whole uptime, plus the exact maximum. Thread-safe. */
#ifndef COHRAY_METRICS_H
#define COHRAY_METRICS_H

#include <stdint.h>

#include "../core/render.h"

typedef struct metrics metrics;

metrics *metrics_new(void); /* NULL when out of memory */
void metrics_free(metrics *m);

/* One HTTP request answered with `status` after `latency_ms`. */
void metrics_request(metrics *m, int status, double latency_ms);
/* One render finished (cancelled: the client left; its skipped tiles were not rendered). */
void metrics_render(metrics *m, const rc_stats *s, int tiles_rendered, int tiles_skipped,
                    double render_ms, int cancelled);

#define METRICS_STATUS_MAX 16
typedef struct metrics_snapshot {
    double uptime_s;
    uint64_t requests;
    int nstatus;                         /* distinct statuses seen, up to METRICS_STATUS_MAX */
    int status[METRICS_STATUS_MAX];      /* e.g. 200, 400, 503 */
    uint64_t status_count[METRICS_STATUS_MAX];
    double latency_p50_ms, latency_p90_ms, latency_p99_ms, latency_max_ms;
    uint64_t renders, renders_cancelled;
    uint64_t tiles_rendered, tiles_skipped;
    double tiles_per_second;             /* tiles rendered / uptime */
    double render_ms_total;
    rc_stats totals;                     /* counters summed over all renders */
} metrics_snapshot;

void metrics_get(metrics *m, metrics_snapshot *out);

#endif
