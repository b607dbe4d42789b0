/* test_metrics.c - server/metrics (counters, latency percentiles) and the two texts made from
 * them: the /api/stats JSON (proto/stats.c) and the Prometheus exposition (server/metrics.c).
 *
 * Percentiles are checked against the exact nearest-rank values of known distributions, within
 * the histogram's stated accuracy (a factor 2^(1/32)); the maximum must be exact. Four threads
 * update at once and every count must add up. The Prometheus text is parsed line by line the
 * way a scraper would, and the JSON is parsed back with cJSON. */
#include <cjson/cJSON.h>
#include <ctype.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../proto/stats.h"
#include "../server/metrics.h"
#include "check.h"

/* The accuracy metrics.h promises: within a factor 2^(1/32) (plus rounding). */
static const double TOL = 0.02190; /* 2^(1/32) - 1 = 0.021897... */

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The nearest-rank q-quantile of sorted v[0..n). */
static double exact_q(const double *v, int n, double q) {
    long r = (long)ceil(q * n - 1e-9);
    if (r < 1) r = 1;
    if (r > n) r = n;
    return v[r - 1];
}

/* Feeds v[0..n) (status 200) into fresh metrics and checks p50/p90/p99 and max against the
 * exact values. */
static void check_distribution(const char *what, double *v, int n) {
    metrics *m = metrics_new();
    CHECK(m != NULL, "metrics_new");
    if (!m) return;
    for (int i = 0; i < n; i++) metrics_request(m, 200, v[i]);
    metrics_snapshot s;
    metrics_get(m, &s);
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    const double qs[3] = {0.5, 0.9, 0.99};
    const double got[3] = {s.latency_p50_ms, s.latency_p90_ms, s.latency_p99_ms};
    for (int k = 0; k < 3; k++) {
        double want = exact_q(v, n, qs[k]);
        double rel = want > 0 ? fabs(got[k] - want) / want : fabs(got[k]);
        CHECK(rel <= TOL, "%s: p%g = %.9g, exact %.9g (rel. error %.4f > %.4f)", what, 100 * qs[k],
              got[k], want, rel, TOL);
    }
    CHECK(s.latency_max_ms == v[n - 1], "%s: max %.17g, exact %.17g", what, s.latency_max_ms,
          v[n - 1]);
    CHECK(s.requests == (uint64_t)n, "%s: requests %llu", what, (unsigned long long)s.requests);
    double sum = 0;
    for (int i = 0; i < n; i++) sum += v[i];
    CHECK(fabs(s.latency_sum_ms - sum) <= 1e-9 * sum, "%s: sum %.17g vs %.17g", what,
          s.latency_sum_ms, sum);
    metrics_free(m);
}

/* A small deterministic generator (splitmix64), so failures reproduce. */
static uint64_t rng = 0x9e3779b97f4a7c15u;
static double uniform01(void) {
    uint64_t z = (rng += 0x9e3779b97f4a7c15u);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9u;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebu;
    z ^= z >> 31;
    return (double)(z >> 11) / 9007199254740992.0;
}

static void test_percentiles(void) {
    static double v[20000];
    /* 1, 2, ..., 1000 ms: p50 = 500, p90 = 900, p99 = 990. */
    for (int i = 0; i < 1000; i++) v[i] = i + 1;
    check_distribution("uniform 1..1000", v, 1000);
    /* Log-uniform over 9 decades (10 us .. 10 s), random. */
    for (int i = 0; i < 20000; i++) v[i] = 0.01 * pow(10, 6 * uniform01());
    check_distribution("log-uniform", v, 20000);
    /* Exponential, mean 50 ms. */
    for (int i = 0; i < 10000; i++) v[i] = -50 * log(1 - uniform01());
    check_distribution("exponential", v, 10000);
    /* Two values: 99 fast, 1 slow; then 98 and 2. */
    for (int i = 0; i < 100; i++) v[i] = i < 99 ? 1.0 : 1000.0;
    check_distribution("99 x 1 ms + 1 x 1000 ms", v, 100);
    for (int i = 0; i < 100; i++) v[i] = i < 98 ? 1.0 : 1000.0;
    check_distribution("98 x 1 ms + 2 x 1000 ms", v, 100);
    /* Exactly at bucket edges (powers of two). */
    for (int i = 0; i < 30; i++) v[i] = ldexp(1, i - 10);
    check_distribution("powers of two", v, 30);
    /* Up to the top bucket (2^26 ms, ~19 h). */
    for (int i = 0; i < 1000; i++) v[i] = 6e7 * (i + 1) / 1000.0;
    check_distribution("up to 6e7 ms", v, 1000);

    metrics *m = metrics_new();
    if (!m) return;
    metrics_snapshot s;
    /* Beyond it, a percentile is the exact maximum (metrics.h). */
    for (int i = 0; i < 10; i++) metrics_request(m, 200, i < 5 ? 10 : 1e9 * i);
    metrics_get(m, &s);
    CHECK(fabs(s.latency_p50_ms - 10) <= 10 * TOL, "p50 %.9g", s.latency_p50_ms);
    CHECK(s.latency_p90_ms == 9e9 && s.latency_p99_ms == 9e9 && s.latency_max_ms == 9e9,
          "beyond the top bucket: %.9g %.9g %.9g", s.latency_p90_ms, s.latency_p99_ms,
          s.latency_max_ms);
    metrics_free(m);

    m = metrics_new();
    if (!m) return;
    /* Nothing yet: all zero. */
    metrics_get(m, &s);
    CHECK(s.requests == 0 && s.latency_p50_ms == 0 && s.latency_p99_ms == 0 &&
              s.latency_max_ms == 0 && s.nstatus == 0,
          "empty snapshot");
    /* One value: reported exactly (clamped to the exact min and max). */
    metrics_request(m, 200, 37.3);
    metrics_get(m, &s);
    CHECK(s.latency_p50_ms == 37.3 && s.latency_p90_ms == 37.3 && s.latency_p99_ms == 37.3 &&
              s.latency_max_ms == 37.3,
          "one value: %.17g %.17g %.17g %.17g", s.latency_p50_ms, s.latency_p90_ms,
          s.latency_p99_ms, s.latency_max_ms);
    metrics_free(m);

    /* Below a microsecond: within a microsecond. Negative and not finite count as 0. */
    m = metrics_new();
    if (!m) return;
    metrics_request(m, 200, 0);
    metrics_request(m, 200, 0.0002);
    metrics_request(m, 200, -5);
    metrics_request(m, 200, NAN);
    metrics_request(m, 200, INFINITY);
    metrics_get(m, &s);
    CHECK(s.requests == 5, "requests %llu", (unsigned long long)s.requests);
    CHECK(s.latency_max_ms == 0.0002, "max %.17g", s.latency_max_ms);
    CHECK(s.latency_p50_ms >= 0 && s.latency_p50_ms <= 0.001, "p50 %.17g", s.latency_p50_ms);
    CHECK(s.latency_sum_ms == 0.0002, "sum %.17g (bad values add 0)", s.latency_sum_ms);
    metrics_free(m);
}

static void test_status(void) {
    metrics *m = metrics_new();
    if (!m) return;
    static const int st[] = {404, 200, 200, 503, 200, 400, 404, 200, 500, 200, 413};
    for (size_t i = 0; i < sizeof st / sizeof *st; i++) metrics_request(m, st[i], 1);
    metrics_snapshot s;
    metrics_get(m, &s);
    CHECK(s.requests == 11, "requests");
    CHECK(s.nstatus == 6, "nstatus %d", s.nstatus);
    static const int want[] = {200, 400, 404, 413, 500, 503};
    static const uint64_t wantn[] = {5, 1, 2, 1, 1, 1};
    for (int i = 0; i < 6 && i < s.nstatus; i++)
        CHECK(s.status[i] == want[i] && s.status_count[i] == wantn[i],
              "status[%d] = %d x %llu, want %d x %llu (ascending)", i, s.status[i],
              (unsigned long long)s.status_count[i], want[i], (unsigned long long)wantn[i]);
    CHECK(s.status_other == 0, "no other");
    /* Outside 100..599, and beyond the table's 16 distinct statuses: "other". */
    metrics_request(m, 42, 1);
    metrics_request(m, 600, 1);
    for (int code = 201; code < 230; code++) metrics_request(m, code, 1);
    metrics_get(m, &s);
    CHECK(s.nstatus == METRICS_STATUS_MAX, "table full: %d", s.nstatus);
    CHECK(s.status_other == 2 + (29 - (METRICS_STATUS_MAX - 6)), "other %llu",
          (unsigned long long)s.status_other);
    uint64_t total = s.status_other;
    for (int i = 0; i < s.nstatus; i++) total += s.status_count[i];
    CHECK(total == s.requests, "statuses add up: %llu vs %llu", (unsigned long long)total,
          (unsigned long long)s.requests);
    for (int i = 1; i < s.nstatus; i++) CHECK(s.status[i - 1] < s.status[i], "ascending at %d", i);
    metrics_free(m);
}

static rc_stats some_stats(uint64_t k) {
    rc_stats s;
    memset(&s, 0, sizeof s);
    s.rays = 100 * k;
    s.cells_blank = 10 * k;
    s.cells_voxel = 20 * k;
    s.cells_complex = 3 * k;
    s.splits_computed = 7 * k;
    s.splits_reused = 11 * k;
    return s;
}

static void test_renders(void) {
    metrics *m = metrics_new();
    if (!m) return;
    rc_stats a = some_stats(1), b = some_stats(2);
    metrics_render(m, &a, 8, 0, 12.5, 0);
    metrics_render(m, &b, 3, 5, 4.0, 1);     /* cancelled */
    metrics_render(m, NULL, -1, -1, NAN, 0); /* nonsense counts as nothing */
    struct timespec ts = {0, 20 * 1000 * 1000};
    nanosleep(&ts, NULL);
    metrics_snapshot s;
    metrics_get(m, &s);
    CHECK(s.renders == 2 && s.renders_cancelled == 1, "renders %llu cancelled %llu",
          (unsigned long long)s.renders, (unsigned long long)s.renders_cancelled);
    CHECK(s.tiles_rendered == 11 && s.tiles_skipped == 5, "tiles %llu %llu",
          (unsigned long long)s.tiles_rendered, (unsigned long long)s.tiles_skipped);
    CHECK(s.render_ms_total == 16.5, "render_ms %.17g", s.render_ms_total);
    CHECK(s.totals.rays == 300 && s.totals.cells_blank == 30 && s.totals.cells_voxel == 60 &&
              s.totals.cells_complex == 9 && s.totals.splits_computed == 21 &&
              s.totals.splits_reused == 33,
          "totals");
    CHECK(s.uptime_s >= 0.019 && s.uptime_s < 60, "uptime %.6f", s.uptime_s);
    CHECK(fabs(s.tiles_per_second - 11 / s.uptime_s) <=
              1e-9 * s.tiles_per_second + 0.05 * s.tiles_per_second,
          "tiles_per_second %.6g vs %.6g", s.tiles_per_second, 11 / s.uptime_s);
    metrics_snapshot s2;
    metrics_get(m, &s2);
    CHECK(s2.uptime_s >= s.uptime_s, "uptime does not go back");
    metrics_free(m);
    metrics_free(NULL);
}

/* ---- four threads at once ----------------------------------------------------------------- */

#define NTHREADS   4
#define PER_THREAD 20000
static metrics *shared;

static void *hammer(void *arg) {
    int t = (int)(intptr_t)arg;
    rc_stats one = some_stats(1);
    for (int i = 0; i < PER_THREAD; i++) {
        int status = i % 10 == 0 ? 404 : i % 25 == 1 ? 503 : 200;
        metrics_request(shared, status, 1.0 + (i % 100) + t * 0.25);
        if (i % 100 == 0) metrics_render(shared, &one, 4, 1, 2.0, i % 200 == 0);
        if (i % 1000 == 0) {
            metrics_snapshot s;
            metrics_get(shared, &s); /* readers at the same time as writers */
        }
    }
    return NULL;
}

static void test_threads(void) {
    shared = metrics_new();
    if (!shared) return;
    pthread_t th[NTHREADS];
    for (int t = 0; t < NTHREADS; t++) pthread_create(&th[t], NULL, hammer, (void *)(intptr_t)t);
    for (int t = 0; t < NTHREADS; t++) pthread_join(th[t], NULL);
    metrics_snapshot s;
    metrics_get(shared, &s);
    uint64_t n = (uint64_t)NTHREADS * PER_THREAD;
    CHECK(s.requests == n, "requests %llu of %llu", (unsigned long long)s.requests,
          (unsigned long long)n);
    uint64_t n404 = 0, n503 = 0, n200 = 0;
    for (int i = 0; i < PER_THREAD; i++) {
        if (i % 10 == 0)
            n404++;
        else if (i % 25 == 1)
            n503++;
        else
            n200++;
    }
    CHECK(s.nstatus == 3 && s.status[0] == 200 && s.status[1] == 404 && s.status[2] == 503,
          "statuses");
    CHECK(s.status_count[0] == NTHREADS * n200 && s.status_count[1] == NTHREADS * n404 &&
              s.status_count[2] == NTHREADS * n503,
          "status counts %llu %llu %llu", (unsigned long long)s.status_count[0],
          (unsigned long long)s.status_count[1], (unsigned long long)s.status_count[2]);
    uint64_t renders = (uint64_t)NTHREADS * (PER_THREAD / 100);
    CHECK(s.renders + s.renders_cancelled == renders && s.renders_cancelled == renders / 2,
          "renders %llu + %llu", (unsigned long long)s.renders,
          (unsigned long long)s.renders_cancelled);
    CHECK(s.tiles_rendered == 4 * renders && s.tiles_skipped == renders, "tiles");
    CHECK(s.totals.rays == 100 * renders, "rays %llu", (unsigned long long)s.totals.rays);
    CHECK(s.latency_max_ms == 100 + (NTHREADS - 1) * 0.25, "max %.17g", s.latency_max_ms);
    /* The latencies: 1..100 (+ t/4), evenly: p50 ~ 50.x, p99 ~ 99.x. */
    CHECK(fabs(s.latency_p50_ms - 50.4) <= 51 * TOL, "p50 %.6g", s.latency_p50_ms);
    CHECK(fabs(s.latency_p99_ms - 99.4) <= 100 * TOL, "p99 %.6g", s.latency_p99_ms);
    metrics_free(shared);
}

/* ---- Prometheus text ---------------------------------------------------------------------- */

static int metric_name_ok(const char *s, size_t n) {
    if (n == 0 || !(isalpha((unsigned char)s[0]) || s[0] == '_' || s[0] == ':')) return 0;
    for (size_t i = 1; i < n; i++)
        if (!(isalnum((unsigned char)s[i]) || s[i] == '_' || s[i] == ':')) return 0;
    return 1;
}

#define MAXFAM 64
typedef struct family {
    char name[96];
    char type[16];
    int help, samples;
} family;

typedef struct prom {
    family fam[MAXFAM];
    int nfam;
    int bad_lines;
} prom;

static family *find_family(prom *p, const char *name) {
    for (int i = 0; i < p->nfam; i++)
        if (strcmp(p->fam[i].name, name) == 0) return &p->fam[i];
    return NULL;
}

/* The sample's value for `name` with exact label text `labels` ("" for none), or NAN. */
static double prom_value(const char *text, const char *name, const char *labels) {
    char want[256];
    snprintf(want, sizeof want, "%s%s ", name, labels);
    for (const char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
        if (strncmp(l, want, strlen(want)) == 0) return strtod(l + strlen(want), NULL);
    }
    return NAN;
}

/* Parses the exposition as a scraper would; every problem is a CHECK failure. */
static void parse_prom(const char *text, prom *p) {
    memset(p, 0, sizeof *p);
    size_t len = strlen(text);
    CHECK(len > 0 && text[len - 1] == '\n', "text ends with a newline");
    const char *l = text;
    int lineno = 0;
    while (*l) {
        const char *e = strchr(l, '\n');
        size_t n = e ? (size_t)(e - l) : strlen(l);
        char line[512];
        lineno++;
        if (n >= sizeof line) {
            CHECK(0, "line %d too long", lineno);
            p->bad_lines++;
            break;
        }
        memcpy(line, l, n);
        line[n] = '\0';
        l = e ? e + 1 : l + n;
        if (line[0] == '#') {
            char kw[8], name[96], rest[256];
            int k = sscanf(line, "# %7s %95s %255[^\n]", kw, name, rest);
            int ok = k == 3 && metric_name_ok(name, strlen(name)) &&
                     (strcmp(kw, "HELP") == 0 || strcmp(kw, "TYPE") == 0);
            CHECK(ok, "line %d: bad comment: %s", lineno, line);
            if (!ok) {
                p->bad_lines++;
                continue;
            }
            family *f = find_family(p, name);
            if (!f && p->nfam < MAXFAM) {
                f = &p->fam[p->nfam++];
                snprintf(f->name, sizeof f->name, "%s", name);
            }
            if (!f) continue;
            CHECK(f->samples == 0, "line %d: %s %s after its samples", lineno, kw, name);
            if (strcmp(kw, "HELP") == 0) {
                CHECK(!f->help, "line %d: second HELP for %s", lineno, name);
                f->help = 1;
            } else {
                CHECK(!f->type[0], "line %d: second TYPE for %s", lineno, name);
                CHECK(strcmp(rest, "counter") == 0 || strcmp(rest, "gauge") == 0 ||
                          strcmp(rest, "summary") == 0,
                      "line %d: type %s", lineno, rest);
                snprintf(f->type, sizeof f->type, "%.15s", rest);
            }
            continue;
        }
        CHECK(line[0] != '\0', "line %d: empty line", lineno);
        if (!line[0]) continue;
        /* name{labels} value */
        size_t nl = strcspn(line, "{ ");
        int ok = metric_name_ok(line, nl);
        const char *q = line + nl;
        if (ok && *q == '{') {
            q++;
            for (;;) {
                size_t ln = strcspn(q, "=");
                ok = ok && ln > 0 && metric_name_ok(q, ln) && strncmp(q, "__", 2) != 0 &&
                     q[ln] == '=' && q[ln + 1] == '"';
                if (!ok) break;
                q += ln + 2;
                while (*q && *q != '"') q += (*q == '\\' && q[1]) ? 2 : 1;
                if (*q != '"') {
                    ok = 0;
                    break;
                }
                q++;
                if (*q == ',') {
                    q++;
                    continue;
                }
                if (*q == '}') {
                    q++;
                    break;
                }
                ok = 0;
                break;
            }
        }
        ok = ok && *q == ' ';
        char *end = NULL;
        double v = ok ? strtod(q + 1, &end) : NAN;
        ok = ok && end && end != q + 1 && *end == '\0' && isfinite(v);
        CHECK(ok, "line %d: not `name{labels} finite-value`: %s", lineno, line);
        if (!ok) {
            p->bad_lines++;
            continue;
        }
        /* Its family: the name itself, or for a summary the name without _sum / _count. */
        char fname[96];
        snprintf(fname, sizeof fname, "%.*s", (int)nl, line);
        family *f = find_family(p, fname);
        if (!f) {
            size_t fl = strlen(fname);
            if (fl > 4 && strcmp(fname + fl - 4, "_sum") == 0)
                fname[fl - 4] = '\0';
            else if (fl > 6 && strcmp(fname + fl - 6, "_count") == 0)
                fname[fl - 6] = '\0';
            f = find_family(p, fname);
            if (f && strcmp(f->type, "summary") != 0) f = NULL;
        }
        CHECK(f && f->help && f->type[0], "line %d: %s has no HELP and TYPE before it", lineno,
              fname);
        if (f) f->samples++;
    }
}

static void fill_snapshot(metrics_snapshot *s, proto_cache_stats *c) {
    metrics *m = metrics_new();
    memset(s, 0, sizeof *s);
    memset(c, 0, sizeof *c);
    if (!m) return;
    for (int i = 0; i < 7; i++) metrics_request(m, 200, 10 + i);
    metrics_request(m, 404, 0.5);
    metrics_request(m, 404, 0.25);
    metrics_request(m, 503, 2000);
    rc_stats a = some_stats(3);
    metrics_render(m, &a, 16, 0, 40, 0);
    metrics_render(m, &a, 2, 14, 5, 1);
    metrics_get(m, s);
    metrics_free(m);
    c->hits = 12;
    c->misses = 3;
    c->loads = 2;
    c->load_failures = 1;
    c->evictions = 4;
    c->bytes = (size_t)5 << 30; /* beyond 32 bits */
    c->budget = (size_t)8 << 30;
    c->entries_loaded = 2;
}

static void test_prometheus(void) {
    metrics_snapshot s;
    proto_cache_stats c;
    fill_snapshot(&s, &c);
    char *text = metrics_prometheus(&s, &c, 3, 8);
    CHECK(text != NULL, "metrics_prometheus");
    if (!text) return;
    prom p;
    parse_prom(text, &p);
    CHECK(p.bad_lines == 0, "%d bad lines in:\n%s", p.bad_lines, text);
    for (int i = 0; i < p.nfam; i++) {
        CHECK(p.fam[i].help && p.fam[i].type[0], "%s lacks HELP or TYPE", p.fam[i].name);
        CHECK(p.fam[i].samples > 0, "%s has no samples", p.fam[i].name);
        size_t n = strlen(p.fam[i].name);
        if (strcmp(p.fam[i].type, "counter") == 0)
            CHECK(n > 6 && strcmp(p.fam[i].name + n - 6, "_total") == 0,
                  "counter %s does not end in _total", p.fam[i].name);
    }
    static const char *const names[] = {"cohray_requests_total",
                                        "cohray_request_latency_ms",
                                        "cohray_renders_total",
                                        "cohray_renders_cancelled_total",
                                        "cohray_tiles_rendered_total",
                                        "cohray_tiles_skipped_total",
                                        "cohray_cache_hits_total",
                                        "cohray_cache_misses_total",
                                        "cohray_cache_loads_total",
                                        "cohray_cache_load_failures_total",
                                        "cohray_cache_evictions_total",
                                        "cohray_cache_bytes",
                                        "cohray_cache_budget_bytes",
                                        "cohray_queue_jobs",
                                        "cohray_threads",
                                        "cohray_uptime_seconds",
                                        "cohray_rays_total",
                                        "cohray_cells_total",
                                        "cohray_splits_total"};
    for (size_t i = 0; i < sizeof names / sizeof *names; i++)
        CHECK(find_family(&p, names[i]) != NULL, "no metric %s", names[i]);

    CHECK(prom_value(text, "cohray_requests_total", "{status=\"200\"}") == 7, "200s");
    CHECK(prom_value(text, "cohray_requests_total", "{status=\"404\"}") == 2, "404s");
    CHECK(prom_value(text, "cohray_requests_total", "{status=\"503\"}") == 1, "503s");
    CHECK(prom_value(text, "cohray_request_latency_ms_count", "") == 10, "latency count");
    CHECK(prom_value(text, "cohray_request_latency_ms_sum", "") == s.latency_sum_ms, "latency sum");
    CHECK(prom_value(text, "cohray_request_latency_ms", "{quantile=\"0.5\"}") == s.latency_p50_ms,
          "p50 printed exactly (%%.17g)");
    CHECK(prom_value(text, "cohray_request_latency_ms", "{quantile=\"0.99\"}") == s.latency_p99_ms,
          "p99");
    CHECK(prom_value(text, "cohray_request_latency_max_ms", "") == 2000, "max");
    CHECK(prom_value(text, "cohray_renders_total", "") == 1, "renders");
    CHECK(prom_value(text, "cohray_renders_cancelled_total", "") == 1, "cancelled");
    CHECK(prom_value(text, "cohray_tiles_rendered_total", "") == 18, "tiles rendered");
    CHECK(prom_value(text, "cohray_tiles_skipped_total", "") == 14, "tiles skipped");
    CHECK(prom_value(text, "cohray_cache_bytes", "") == (double)((size_t)5 << 30), "cache bytes");
    CHECK(prom_value(text, "cohray_cache_budget_bytes", "") == (double)((size_t)8 << 30), "budget");
    CHECK(prom_value(text, "cohray_cache_load_failures_total", "") == 1, "load failures");
    CHECK(prom_value(text, "cohray_queue_jobs", "") == 3, "queue");
    CHECK(prom_value(text, "cohray_threads", "") == 8, "threads");
    CHECK(prom_value(text, "cohray_rays_total", "") == 600, "rays");
    CHECK(prom_value(text, "cohray_cells_total", "{class=\"blank\"}") == 60, "blank");
    CHECK(prom_value(text, "cohray_cells_total", "{class=\"voxel\"}") == 120, "voxel");
    CHECK(prom_value(text, "cohray_cells_total", "{class=\"complex\"}") == 18, "complex");
    CHECK(prom_value(text, "cohray_splits_total", "{kind=\"computed\"}") == 42, "computed");
    CHECK(prom_value(text, "cohray_splits_total", "{kind=\"reused\"}") == 66, "reused");
    CHECK(prom_value(text, "cohray_uptime_seconds", "") == s.uptime_s, "uptime");
    free(text);

    /* An empty snapshot (no requests yet) and a status beyond the table are still valid. */
    metrics_snapshot z;
    memset(&z, 0, sizeof z);
    z.status_other = 3;
    memset(&c, 0, sizeof c);
    text = metrics_prometheus(&z, &c, 0, 1);
    CHECK(text != NULL, "empty snapshot");
    if (text) {
        parse_prom(text, &p);
        CHECK(p.bad_lines == 0, "empty snapshot: %d bad lines", p.bad_lines);
        CHECK(prom_value(text, "cohray_requests_total", "{status=\"other\"}") == 3, "other");
        free(text);
    }
}

/* ---- /api/stats JSON ---------------------------------------------------------------------- */

static double jnum(const cJSON *o, const char *a, const char *b, const char *c) {
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, a);
    if (b) v = cJSON_GetObjectItemCaseSensitive(v, b);
    if (c) v = cJSON_GetObjectItemCaseSensitive(v, c);
    return cJSON_IsNumber(v) ? v->valuedouble : NAN;
}

static void test_stats_json(void) {
    metrics_snapshot s;
    proto_cache_stats c;
    fill_snapshot(&s, &c);
    char *js = proto_server_stats_json(&s, &c, 3, 64, 8, "[{\"id\":1,\"progress\":0.5}]");
    cJSON *o = js ? cJSON_Parse(js) : NULL;
    CHECK(o != NULL, "stats JSON parses: %s", js ? js : "(null)");
    if (o) {
        CHECK(fabs(jnum(o, "uptime_s", NULL, NULL) - s.uptime_s) <= 0.0005, "uptime_s");
        CHECK(jnum(o, "threads", NULL, NULL) == 8, "threads");
        CHECK(jnum(o, "requests", "total", NULL) == 10, "requests.total");
        CHECK(jnum(o, "requests", "by_status", "200") == 7, "by_status.200");
        CHECK(jnum(o, "requests", "by_status", "404") == 2, "by_status.404");
        CHECK(jnum(o, "requests", "by_status", "503") == 1, "by_status.503");
        const cJSON *bs = cJSON_GetObjectItemCaseSensitive(
            cJSON_GetObjectItemCaseSensitive(o, "requests"), "by_status");
        CHECK(cJSON_GetArraySize(bs) == 3 && !cJSON_GetObjectItemCaseSensitive(bs, "other"),
              "three statuses, no other");
        CHECK(fabs(jnum(o, "latency_ms", "p50", NULL) - s.latency_p50_ms) <= 0.0005, "p50");
        CHECK(fabs(jnum(o, "latency_ms", "p90", NULL) - s.latency_p90_ms) <= 0.0005, "p90");
        CHECK(fabs(jnum(o, "latency_ms", "p99", NULL) - s.latency_p99_ms) <= 0.0005, "p99");
        CHECK(jnum(o, "latency_ms", "max", NULL) == 2000, "max");
        CHECK(jnum(o, "renders", "completed", NULL) == 1, "renders.completed");
        CHECK(jnum(o, "renders", "cancelled", NULL) == 1, "renders.cancelled");
        CHECK(jnum(o, "renders", "render_ms", NULL) == 45, "renders.render_ms");
        CHECK(jnum(o, "tiles", "rendered", NULL) == 18, "tiles.rendered");
        CHECK(jnum(o, "tiles", "skipped", NULL) == 14, "tiles.skipped");
        CHECK(fabs(jnum(o, "tiles", "per_second", NULL) - s.tiles_per_second) <=
                  0.0005 + 1e-9 * s.tiles_per_second,
              "tiles.per_second");
        CHECK(jnum(o, "cache", "hits", NULL) == 12 && jnum(o, "cache", "misses", NULL) == 3 &&
                  jnum(o, "cache", "loads", NULL) == 2 &&
                  jnum(o, "cache", "load_failures", NULL) == 1 &&
                  jnum(o, "cache", "evictions", NULL) == 4 && jnum(o, "cache", "loaded", NULL) == 2,
              "cache counters");
        CHECK(jnum(o, "cache", "bytes", NULL) == (double)((size_t)5 << 30), "cache.bytes");
        CHECK(jnum(o, "cache", "budget", NULL) == (double)((size_t)8 << 30), "cache.budget");
        CHECK(jnum(o, "queue", "jobs", NULL) == 3 && jnum(o, "queue", "max", NULL) == 64, "queue");
        CHECK(jnum(o, "totals", "rays", NULL) == 600, "totals.rays");
        CHECK(jnum(o, "totals", "cells", "blank") == 60 &&
                  jnum(o, "totals", "cells", "voxel") == 120 &&
                  jnum(o, "totals", "cells", "complex") == 18,
              "totals.cells");
        CHECK(jnum(o, "totals", "splits", "computed") == 42 &&
                  jnum(o, "totals", "splits", "reused") == 66,
              "totals.splits");
        const cJSON *fl = cJSON_GetObjectItemCaseSensitive(o, "in_flight");
        CHECK(cJSON_IsArray(fl) && cJSON_GetArraySize(fl) == 1 &&
                  jnum(cJSON_GetArrayItem(fl, 0), "progress", NULL, NULL) == 0.5,
              "in_flight carried over");
        static const char *const top[] = {"uptime_s", "threads",  "requests", "latency_ms",
                                          "renders",  "tiles",    "cache",    "queue",
                                          "totals",   "in_flight"};
        int i = 0, n = 0;
        for (const cJSON *it = o->child; it; it = it->next, i++) {
            n++;
            CHECK(i < 10 && strcmp(it->string, top[i]) == 0, "member %d is %s", i, it->string);
        }
        CHECK(n == 10, "%d top-level members", n);
    }
    cJSON_Delete(o);
    free(js);

    /* in_flight: NULL -> [], not an array or not JSON -> null; the rest still there. */
    static const char *const fl_in[] = {NULL, "[]", "{}", "[1,", "[1] x", "nonsense"};
    static const int fl_array[] = {1, 1, 0, 0, 0, 0};
    for (int i = 0; i < 6; i++) {
        js = proto_server_stats_json(&s, &c, 0, 1, 1, fl_in[i]);
        o = js ? cJSON_Parse(js) : NULL;
        CHECK(o != NULL, "in_flight %s: parses", fl_in[i] ? fl_in[i] : "NULL");
        const cJSON *fl = cJSON_GetObjectItemCaseSensitive(o, "in_flight");
        if (fl_array[i])
            CHECK(cJSON_IsArray(fl) && cJSON_GetArraySize(fl) == 0, "in_flight %s -> []",
                  fl_in[i] ? fl_in[i] : "NULL");
        else
            CHECK(cJSON_IsNull(fl), "in_flight %s -> null", fl_in[i]);
        CHECK(jnum(o, "requests", "total", NULL) == 10, "in_flight %d: rest intact", i);
        cJSON_Delete(o);
        free(js);
    }

    /* status_other shows as "other". */
    s.status_other = 5;
    js = proto_server_stats_json(&s, &c, 0, 1, 1, NULL);
    o = js ? cJSON_Parse(js) : NULL;
    CHECK(jnum(o, "requests", "by_status", "other") == 5, "by_status.other");
    cJSON_Delete(o);
    free(js);
}

int main(void) {
    test_percentiles();
    test_status();
    test_renders();
    test_threads();
    test_prometheus();
    test_stats_json();
    return CHECK_DONE();
}
