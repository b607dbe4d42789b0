/* metrics.c - the server's counters behind /api/stats and /metrics (see metrics.h).
 *
 * One mutex guards everything: a request takes it once, a render once, a snapshot once; tiles
 * never do (their counters arrive summed with the render). Latencies go into a fixed histogram
 * of log-spaced buckets, so memory and the cost of a snapshot do not grow with uptime, and
 * percentiles over the whole uptime stay within the bucket accuracy. The Prometheus text is
 * written here (the server's own format); the JSON twin lives in proto/stats.c with the other
 * JSON. */
#include "metrics.h"

#include <inttypes.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "clock.h"

/* Histogram: bucket b (0..NBUCKETS-1) holds [LAT_MIN * 2^(b/16), LAT_MIN * 2^((b+1)/16)) ms;
 * hist[0] is below LAT_MIN (and 0), hist[NBUCKETS + 1] at or above LAT_MIN * 2^OCTAVES. */
#define PER_OCTAVE 16
#define OCTAVES    36
#define LAT_MIN    (1.0 / 1024.0) /* ms: 2^-10, about 1 us */
#define NBUCKETS   (PER_OCTAVE * OCTAVES)

struct metrics {
    pthread_mutex_t mu;
    double t0; /* monotonic seconds at metrics_new() */
    uint64_t requests;
    int nstatus;
    int status[PROTO_STATUS_MAX]; /* ascending */
    uint64_t status_count[PROTO_STATUS_MAX];
    uint64_t status_other;
    uint64_t hist[NBUCKETS + 2];
    double lat_min, lat_max, lat_sum;
    uint64_t renders, renders_cancelled, tiles_rendered, tiles_skipped;
    double render_ms_total;
    rc_stats totals;
};

metrics *metrics_new(void) {
    metrics *m = calloc(1, sizeof *m);
    if (!m) return NULL;
    if (pthread_mutex_init(&m->mu, NULL)) {
        free(m);
        return NULL;
    }
    m->t0 = clk_now();
    return m;
}

void metrics_free(metrics *m) {
    if (!m) return;
    pthread_mutex_destroy(&m->mu);
    free(m);
}

/* The histogram slot of a latency (>= 0, finite). */
static int slot_of(double ms) {
    if (ms < LAT_MIN) return 0;
    double b = floor(PER_OCTAVE * log2(ms / LAT_MIN));
    if (b >= NBUCKETS) return NBUCKETS + 1;
    return 1 + (b < 0 ? 0 : (int)b); /* b < 0 only by rounding just above LAT_MIN */
}

/* The status's counter, inserted in order when new; NULL when the table is full. */
static uint64_t *status_slot(metrics *m, int status) {
    int i = 0;
    while (i < m->nstatus && m->status[i] < status) i++;
    if (i < m->nstatus && m->status[i] == status) return &m->status_count[i];
    if (m->nstatus == PROTO_STATUS_MAX) return NULL;
    memmove(&m->status[i + 1], &m->status[i], (size_t)(m->nstatus - i) * sizeof *m->status);
    memmove(&m->status_count[i + 1], &m->status_count[i],
            (size_t)(m->nstatus - i) * sizeof *m->status_count);
    m->status[i] = status;
    m->status_count[i] = 0;
    m->nstatus++;
    return &m->status_count[i];
}

void metrics_request(metrics *m, int status, double latency_ms) {
    if (!m) return;
    /* A clock glitch must not poison the maximum or the sum. */
    if (!(latency_ms >= 0) || !isfinite(latency_ms)) latency_ms = 0;
    int slot = slot_of(latency_ms);
    pthread_mutex_lock(&m->mu);
    uint64_t *sc = status >= 100 && status <= 599 ? status_slot(m, status) : NULL;
    if (sc)
        (*sc)++;
    else
        m->status_other++;
    if (m->requests == 0 || latency_ms < m->lat_min) m->lat_min = latency_ms;
    if (m->requests == 0 || latency_ms > m->lat_max) m->lat_max = latency_ms;
    m->requests++;
    m->lat_sum += latency_ms;
    m->hist[slot]++;
    pthread_mutex_unlock(&m->mu);
}

void metrics_render(metrics *m, const rc_stats *s, int tiles_rendered, int tiles_skipped,
                    double render_ms, int cancelled) {
    if (!m) return;
    if (!(render_ms >= 0) || !isfinite(render_ms)) render_ms = 0;
    pthread_mutex_lock(&m->mu);
    if (cancelled)
        m->renders_cancelled++;
    else
        m->renders++;
    m->tiles_rendered += tiles_rendered > 0 ? (uint64_t)tiles_rendered : 0;
    m->tiles_skipped += tiles_skipped > 0 ? (uint64_t)tiles_skipped : 0;
    m->render_ms_total += render_ms;
    if (s) rc_stats_add(&m->totals, s);
    pthread_mutex_unlock(&m->mu);
}

/* The nearest-rank q-quantile from the histogram (caller holds the mutex; requests > 0). */
static double percentile(const metrics *m, double q) {
    /* ceil(q n), less a hair so that 0.9 * 1000 (900.0000000000001 in floating point) is 900 */
    uint64_t rank = (uint64_t)ceil(q * (double)m->requests - 1e-9);
    if (rank < 1) rank = 1;
    if (rank > m->requests) rank = m->requests;
    uint64_t cum = 0;
    int s = 0;
    for (; s < NBUCKETS + 2; s++) {
        cum += m->hist[s];
        if (cum >= rank) break;
    }
    double v;
    if (s == 0)
        v = 0.5 * LAT_MIN;
    else if (s >= NBUCKETS + 1)
        v = m->lat_max;
    else
        v = LAT_MIN * exp2((s - 1 + 0.5) / PER_OCTAVE); /* the bucket's geometric centre */
    /* The true value lies within [min, max] too: clamping can only bring the estimate closer. */
    if (v < m->lat_min) v = m->lat_min;
    if (v > m->lat_max) v = m->lat_max;
    return v;
}

void metrics_get(metrics *m, metrics_snapshot *out) {
    memset(out, 0, sizeof *out);
    if (!m) return;
    double t = clk_now();
    pthread_mutex_lock(&m->mu);
    out->uptime_s = t > m->t0 ? t - m->t0 : 0;
    out->requests = m->requests;
    out->nstatus = m->nstatus;
    memcpy(out->status, m->status, sizeof out->status);
    memcpy(out->status_count, m->status_count, sizeof out->status_count);
    out->status_other = m->status_other;
    if (m->requests) {
        out->latency_p50_ms = percentile(m, 0.50);
        out->latency_p90_ms = percentile(m, 0.90);
        out->latency_p99_ms = percentile(m, 0.99);
        out->latency_max_ms = m->lat_max;
    }
    out->latency_sum_ms = m->lat_sum;
    out->renders = m->renders;
    out->renders_cancelled = m->renders_cancelled;
    out->tiles_rendered = m->tiles_rendered;
    out->tiles_skipped = m->tiles_skipped;
    out->render_ms_total = m->render_ms_total;
    out->totals = m->totals;
    pthread_mutex_unlock(&m->mu);
    out->tiles_per_second = out->uptime_s > 0 ? (double)out->tiles_rendered / out->uptime_s : 0;
}

/* ---- Prometheus text format 0.0.4 ---------------------------------------------------------- */

/* A growing text buffer; `bad` records an allocation failure, after which appends do nothing. */
typedef struct sbuf {
    char *p;
    size_t n, cap;
    int bad;
} sbuf;

static void sb_printf(sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void sb_printf(sbuf *b, const char *fmt, ...) {
    if (b->bad) return;
    for (;;) {
        va_list ap;
        va_start(ap, fmt);
        int k = vsnprintf(b->p + b->n, b->cap - b->n, fmt, ap);
        va_end(ap);
        if (k < 0) {
            b->bad = 1;
            return;
        }
        if ((size_t)k < b->cap - b->n) {
            b->n += (size_t)k;
            return;
        }
        size_t cap = 2 * b->cap + (size_t)k + 1;
        char *q = realloc(b->p, cap);
        if (!q) {
            b->bad = 1;
            return;
        }
        b->p = q;
        b->cap = cap;
    }
}

/* The # HELP and # TYPE lines that open a metric family. */
static void family(sbuf *b, const char *name, const char *type, const char *help) {
    sb_printf(b, "# HELP %s %s\n# TYPE %s %s\n", name, help, name, type);
}

/* One sample line; labels is "" or "{k=\"v\"}". Floats as %.17g (exact round trip), the
 * format's NaN / +Inf / -Inf otherwise. */
static void sample_f(sbuf *b, const char *name, const char *labels, double v) {
    if (isnan(v))
        sb_printf(b, "%s%s NaN\n", name, labels);
    else if (isinf(v))
        sb_printf(b, "%s%s %sInf\n", name, labels, v > 0 ? "+" : "-");
    else
        sb_printf(b, "%s%s %.17g\n", name, labels, v);
}
static void sample_u(sbuf *b, const char *name, const char *labels, uint64_t v) {
    sb_printf(b, "%s%s %" PRIu64 "\n", name, labels, v);
}

/* A family of one unlabelled counter or gauge. */
static void one_u(sbuf *b, const char *name, const char *type, const char *help, uint64_t v) {
    family(b, name, type, help);
    sample_u(b, name, "", v);
}
static void one_f(sbuf *b, const char *name, const char *type, const char *help, double v) {
    family(b, name, type, help);
    sample_f(b, name, "", v);
}

char *metrics_prometheus(const metrics_snapshot *m, const proto_cache_stats *c, int queue_jobs,
                         int threads) {
    sbuf b = {malloc(4096), 0, 4096, 0};
    if (!b.p) return NULL;
    b.p[0] = '\0';
    char lab[64];

    family(&b, "cohray_requests_total", "counter", "HTTP requests answered, by status.");
    int n = m->nstatus < 0 ? 0 : m->nstatus > PROTO_STATUS_MAX ? PROTO_STATUS_MAX : m->nstatus;
    for (int i = 0; i < n; i++) {
        snprintf(lab, sizeof lab, "{status=\"%d\"}", m->status[i]);
        sample_u(&b, "cohray_requests_total", lab, m->status_count[i]);
    }
    if (m->status_other)
        sample_u(&b, "cohray_requests_total", "{status=\"other\"}", m->status_other);

    /* A summary over the whole uptime: the quantiles from the histogram, _sum and _count. */
    family(&b, "cohray_request_latency_ms", "summary",
           "HTTP request latency in milliseconds since start (quantiles within 2.2 %).");
    sample_f(&b, "cohray_request_latency_ms", "{quantile=\"0.5\"}", m->latency_p50_ms);
    sample_f(&b, "cohray_request_latency_ms", "{quantile=\"0.9\"}", m->latency_p90_ms);
    sample_f(&b, "cohray_request_latency_ms", "{quantile=\"0.99\"}", m->latency_p99_ms);
    sample_f(&b, "cohray_request_latency_ms_sum", "", m->latency_sum_ms);
    sample_u(&b, "cohray_request_latency_ms_count", "", m->requests);
    one_f(&b, "cohray_request_latency_max_ms", "gauge",
          "Largest HTTP request latency in milliseconds since start (exact).", m->latency_max_ms);

    one_u(&b, "cohray_renders_total", "counter", "Renders completed (cancelled ones not counted).",
          m->renders);
    one_u(&b, "cohray_renders_cancelled_total", "counter",
          "Renders cancelled because the client went away.", m->renders_cancelled);
    one_f(&b, "cohray_render_ms_total", "counter",
          "Render wall time summed over all renders, milliseconds.", m->render_ms_total);
    one_u(&b, "cohray_tiles_rendered_total", "counter", "Tiles rendered.", m->tiles_rendered);
    one_u(&b, "cohray_tiles_skipped_total", "counter", "Tiles skipped by cancelled renders.",
          m->tiles_skipped);

    one_u(&b, "cohray_cache_hits_total", "counter", "Volume cache hits.", c->hits);
    one_u(&b, "cohray_cache_misses_total", "counter", "Volume cache misses.", c->misses);
    one_u(&b, "cohray_cache_loads_total", "counter", "Volume loads completed.", c->loads);
    one_u(&b, "cohray_cache_load_failures_total", "counter", "Volume loads failed.",
          c->load_failures);
    one_u(&b, "cohray_cache_evictions_total", "counter", "Volumes evicted from the cache.",
          c->evictions);
    one_u(&b, "cohray_cache_bytes", "gauge", "Bytes of volumes held by the cache.", c->bytes);
    one_u(&b, "cohray_cache_budget_bytes", "gauge", "The cache's memory budget in bytes.",
          c->budget);
    one_u(&b, "cohray_cache_entries_loaded", "gauge", "Volumes loaded in the cache.",
          c->entries_loaded > 0 ? (uint64_t)c->entries_loaded : 0);

    one_u(&b, "cohray_queue_jobs", "gauge", "Render jobs queued or running.",
          queue_jobs > 0 ? (uint64_t)queue_jobs : 0);
    one_u(&b, "cohray_threads", "gauge", "Worker threads.", threads > 0 ? (uint64_t)threads : 0);
    one_f(&b, "cohray_uptime_seconds", "gauge", "Seconds since the server started.", m->uptime_s);

    one_u(&b, "cohray_rays_total", "counter", "Rays (pixels) rendered.", m->totals.rays);
    family(&b, "cohray_cells_total", "counter", "Cells visited, by class.");
    sample_u(&b, "cohray_cells_total", "{class=\"blank\"}", m->totals.cells_blank);
    sample_u(&b, "cohray_cells_total", "{class=\"voxel\"}", m->totals.cells_voxel);
    sample_u(&b, "cohray_cells_total", "{class=\"complex\"}", m->totals.cells_complex);
    family(&b, "cohray_splits_total", "counter",
           "Split points, computed from scratch or reused from a neighbouring ray.");
    sample_u(&b, "cohray_splits_total", "{kind=\"computed\"}", m->totals.splits_computed);
    sample_u(&b, "cohray_splits_total", "{kind=\"reused\"}", m->totals.splits_reused);

    if (b.bad) {
        free(b.p);
        return NULL;
    }
    return b.p;
}
