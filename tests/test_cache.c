/* test_cache.c - server/cache: the catalog of a data directory this test writes itself (good,
 * truncated, unsupported, hidden, oddly named and symlinked files, in a mkdtemp directory
 * removed at the end), one load for many concurrent acquires, failures reported to every
 * waiter and retried, LRU eviction within the budget but never of a volume in use, the evict
 * codes, refused ids, a full pool, a pool freed with a load queued, and cache_free with loads
 * in flight. A "gate" job that occupies every worker makes the concurrent cases deterministic:
 * the load stays queued until the test opens the gate. Waits have a 10 s deadline, so a cache
 * bug fails a check instead of hanging the run. */
#include "../server/cache.h"

#include "../core/phantom.h"
#include "check.h"
#include "dicom_write.h"

#include <ftw.h>

#include <errno.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "latch.h"

/* ---- the gate: a job holding every worker until opened ---- */

typedef struct gate {
    pool_job job;
    latch started, done;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int open;
} gate;

static void gate_task(void *arg, int task, int worker) {
    (void)task;
    (void)worker;
    gate *g = arg;
    latch_add(&g->started);
    pthread_mutex_lock(&g->mu);
    while (!g->open) pthread_cond_wait(&g->cv, &g->mu);
    pthread_mutex_unlock(&g->mu);
}
static void gate_done(void *arg) {
    latch_add(&((gate *)arg)->done);
}

/* Occupies all `workers` of p; returns 1 once every one is inside the gate. */
static int gate_close(gate *g, pool *p, int workers) {
    memset(g, 0, sizeof *g);
    latch_init(&g->started);
    latch_init(&g->done);
    pthread_mutex_init(&g->mu, NULL);
    pthread_cond_init(&g->cv, NULL);
    if (pool_submit(p, &g->job, workers, gate_task, gate_done, g) != 0) return 0;
    return latch_wait(&g->started, workers);
}
static void gate_open(gate *g) {
    pthread_mutex_lock(&g->mu);
    g->open = 1;
    pthread_cond_broadcast(&g->cv);
    pthread_mutex_unlock(&g->mu);
}
/* Opens (if not yet) and waits for the gate job to finish, then frees its sync objects. */
static void gate_finish(gate *g) {
    gate_open(g);
    latch_wait(&g->done, 1);
    latch_destroy(&g->started);
    latch_destroy(&g->done);
    pthread_cond_destroy(&g->cv);
    pthread_mutex_destroy(&g->mu);
}

/* ---- what one acquire got ---- */

typedef struct slot {
    latch *l;
    const vol *v;
    char err[256];
    int calls;
} slot;

static void on_ready(void *user, const vol *v, cr_code code, const char *err) {
    (void)code;
    slot *s = user;
    s->v = v;
    snprintf(s->err, sizeof s->err, "%s", err ? err : "");
    s->calls++;
    latch_add(s->l); /* last: the test reads the slot once the latch says so */
}

/* Acquires id and waits for the volume; NULL on failure (err in s->err). */
static const vol *acquire_wait(cache *c, const char *id) {
    latch l;
    latch_init(&l);
    slot s = {&l, NULL, "", 0};
    const vol *v = NULL;
    cr_code nf = CR_OK;
    int r = cache_acquire(c, id, &v, on_ready, &s, &nf, s.err);
    if (r == 0) {
        if (!latch_wait(&l, 1)) fprintf(stderr, "acquire %s: callback never ran\n", id);
        v = s.v;
    } else if (r < 0) {
        fprintf(stderr, "acquire %s: %s\n", id, s.err);
    }
    latch_destroy(&l);
    return v;
}

static int is_loaded(cache *c, const char *id) {
    cache_info in;
    return cache_get(c, id, &in) == 0 && in.loaded;
}

/* Samples, the two brick arrays, the histogram and the struct (volume.h). */
static size_t footprint(const vol *v) {
    return v->bytes + sizeof *v +
           2 * (size_t)v->bricks.bx * (size_t)v->bricks.by * (size_t)v->bricks.bz * sizeof(float) +
           VOL_HIST_BINS * sizeof(uint64_t);
}

/* ---- the data directory ---- */

static char dir[64], outdir[64];
static char made[32][128]; /* paths to remove, in creation order */
static int nmade;

static void track(const char *path) {
    if (nmade < 32) snprintf(made[nmade++], sizeof made[0], "%s", path);
}

static int write_file(const char *d, const char *name, const void *a, size_t na, const void *b,
                      size_t nb) {
    char path[128];
    snprintf(path, sizeof path, "%s/%s", d, name);
    FILE *f = fopen(path, "wb");
    if (!f) return -1;
    int ok = fwrite(a, 1, na, f) == na && (nb == 0 || fwrite(b, 1, nb, f) == nb);
    ok = fclose(f) == 0 && ok;
    track(path);
    return ok ? 0 : -1;
}

static const char hdr8[] = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 8 8 8\nencoding: raw\n\n";

static int make_files(void) {
    snprintf(dir, sizeof dir, "/tmp/cohray-cache-XXXXXX");
    snprintf(outdir, sizeof outdir, "/tmp/cohray-cache-out-XXXXXX");
    if (!mkdtemp(dir) || !mkdtemp(outdir)) return -1;
    unsigned char s8[512];
    for (int i = 0; i < 512; i++) s8[i] = (unsigned char)(i & 255);
    unsigned char s16[4 * 5 * 6 * 2];
    for (int i = 0; i < 120; i++) {
        s16[2 * i] = (unsigned char)((1000 + i) & 255); /* little endian, 1000..1119 */
        s16[2 * i + 1] = (unsigned char)((1000 + i) >> 8);
    }
    static const char hdr16[] = "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 4 5 6\n"
                                "endian: little\nencoding: raw\ndata file: good16.raw\n";
    int rc = 0;
    rc |= write_file(dir, "good8.nrrd", hdr8, strlen(hdr8), s8, sizeof s8);
    rc |= write_file(dir, "good16.nhdr", hdr16, strlen(hdr16), NULL, 0);
    rc |= write_file(dir, "good16.raw", s16, sizeof s16, NULL, 0);  /* not a volume by itself */
    rc |= write_file(dir, "bad.nrrd", hdr8, strlen(hdr8), s8, 100); /* truncated */
    rc |= write_file(dir, "notes.txt", "hello\n", 6, NULL, 0);
    rc |= write_file(dir, ".hidden.nrrd", hdr8, strlen(hdr8), s8, sizeof s8);
    rc |= write_file(dir, "bad name.nrrd", hdr8, strlen(hdr8), s8, sizeof s8);
    /* One id from two names: "dup.NRRD" sorts first ('N' < 'n') and wins. */
    rc |= write_file(dir, "dup.NRRD", hdr8, strlen(hdr8), s8, sizeof s8);
    rc |= write_file(dir, "dup.nrrd", hdr8, strlen(hdr8), s8, sizeof s8);
    rc |= write_file(outdir, "x.nrrd", hdr8, strlen(hdr8), s8, sizeof s8);
    char p[128], t[128];
    snprintf(p, sizeof p, "%s/link.nrrd", dir); /* points out of the data dir */
    snprintf(t, sizeof t, "%s/x.nrrd", outdir);
    rc |= symlink(t, p);
    track(p);
    snprintf(p, sizeof p, "%s/alias.nrrd", dir); /* points inside: allowed */
    rc |= symlink("good8.nrrd", p);
    track(p);
    snprintf(p, sizeof p, "%s/dangle.nrrd", dir);
    rc |= symlink("nothing-here.nrrd", p);
    track(p);
    snprintf(p, sizeof p, "%s/subdir.nrrd", dir); /* a directory, not a file */
    rc |= mkdir(p, 0700);
    track(p);
    return rc ? -1 : 0;
}

static void remove_files(void) {
    for (int i = nmade - 1; i >= 0; i--) remove(made[i]);
    rmdir(dir);
    rmdir(outdir);
}

/* ---- the tests ---- */

static int find_info(const cache_info *in, int n, const char *id) {
    for (int i = 0; i < n; i++)
        if (strcmp(in[i].id, id) == 0) return i;
    return -1;
}

static void test_catalog(pool *p) {
    char err[256] = "";
    cache *c = cache_new(p, dir, SIZE_MAX, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) return;
    cache_info in[32];
    int n = cache_list(c, in, 32);
    const char *want[] = {"phantom:tangent", "phantom:nested", "phantom:ml", "alias", "bad", "dup",
                          "good16",          "good8"};
    CHECK(n == 8, "catalog has %d entries, want 8", n);
    for (int i = 0; i < 8 && i < n; i++)
        CHECK(strcmp(in[i].id, want[i]) == 0, "entry %d is '%s', want '%s'", i, in[i].id, want[i]);
    const char *absent[] = {"link",     "x",      ".hidden", "hidden",     "notes",
                            "bad name", "dangle", "subdir",  "good16.raw", "good8.nrrd"};
    for (size_t i = 0; i < sizeof absent / sizeof absent[0]; i++)
        CHECK(find_info(in, n, absent[i]) < 0, "'%s' must not be listed", absent[i]);
    int k = find_info(in, n, "dup");
    /* Sources are names inside the data directory, never paths. */
    CHECK(k >= 0 && strcmp(in[k].source, "dup.NRRD") == 0, "dup comes from %s",
          k >= 0 ? in[k].source : "?");
    k = find_info(in, n, "alias");
    CHECK(k >= 0 && strcmp(in[k].source, "good8.nrrd") == 0, "alias resolves to %s",
          k >= 0 ? in[k].source : "?");
    k = find_info(in, n, "phantom:ml");
    CHECK(k >= 0 && strcmp(in[k].source, "phantom:ml") == 0, "phantom source %s",
          k >= 0 ? in[k].source : "?");
    k = find_info(in, n, "good8");
    if (k >= 0) {
        cache_info *g = &in[k];
        CHECK(!g->loaded && !g->loading && g->refs == 0, "good8 idle before any acquire");
        CHECK(g->nx == 0 && g->bytes == 0 && g->type == NULL, "no dims before load");
        CHECK(isnan(g->vmin) && isnan(g->sx) && isnan(g->load_ms), "NaN before load");
        CHECK(g->error[0] == '\0', "no error before load");
    }
    CHECK(cache_list(c, in, 2) == 8, "cache_list returns the total even when max is smaller");
    CHECK(cache_get(c, "link", &in[0]) == -1, "symlink out of the dir is unknown");
    /* What cohray-render --data-dir loads for an id: the file's real path (an alias's target). */
    char spec[512], want_spec[600];
    snprintf(want_spec, sizeof want_spec, "/good8.nrrd");
    CHECK(cache_entry_spec(c, "good8", spec, sizeof spec, err) == 0 && spec[0] == '/' &&
              strlen(spec) > strlen(want_spec) &&
              !strcmp(spec + strlen(spec) - strlen(want_spec), want_spec),
          "good8's spec: %s", spec);
    char alias_spec[512];
    CHECK(cache_entry_spec(c, "alias", alias_spec, sizeof alias_spec, err) == 0 &&
              !strcmp(alias_spec, spec),
          "alias's spec %s, want %s", alias_spec, spec);
    CHECK(cache_entry_spec(c, "phantom:ml", spec, sizeof spec, err) == 0 &&
              !strcmp(spec, "phantom:ml"),
          "phantom's spec %s", spec);
    CHECK(cache_entry_spec(c, "link", spec, sizeof spec, err) == -1 && strstr(err, "unknown"),
          "link's spec: %s", err);
    CHECK(cache_entry_spec(c, "good8", spec, 4, err) == -1 && strstr(err, "longer than 3"),
          "a short buffer: %s", err);

    /* Load the good files; a second acquire of a loaded one completes at once. */
    const vol *v = acquire_wait(c, "good8");
    CHECK(v && v->nx == 8 && v->ny == 8 && v->nz == 8 && v->type == VOL_U8, "good8 loaded");
    if (v) CHECK(((const unsigned char *)v->data)[300] == 300 - 256, "good8 sample 300");
    const vol *v2 = NULL;
    cr_code nf = CR_EINVAL;
    int r = cache_acquire(c, "good8", &v2, on_ready, NULL, &nf, err);
    CHECK(r == 1 && v2 == v && nf == CR_OK,
          "loaded: acquire returns 1 at once with the same volume");
    cache_info g;
    CHECK(cache_get(c, "good8", &g) == 0, "cache_get good8");
    CHECK(g.loaded && !g.loading && g.refs == 2, "loaded=%d refs=%d", g.loaded, g.refs);
    CHECK(g.nx == 8 && g.type && strcmp(g.type, "u8") == 0, "info dims/type");
    CHECK(g.vmin == 0 && g.vmax == 255 && g.sx == 1, "info range %g..%g", g.vmin, g.vmax);
    CHECK(v && g.bytes == footprint(v) &&
              g.bytes == 512 + 2 * 8 * sizeof(float) + VOL_HIST_BINS * 8 + sizeof(vol),
          "bytes %zu", g.bytes);
    CHECK(g.load_ms >= 0, "load_ms %g", g.load_ms);
    cache_stats st;
    cache_get_stats(c, &st);
    CHECK(st.hits == 1 && st.misses == 1 && st.loads == 1 && st.load_failures == 0,
          "stats after hit: %llu hits %llu misses %llu loads", (unsigned long long)st.hits,
          (unsigned long long)st.misses, (unsigned long long)st.loads);
    CHECK(st.entries_loaded == 1 && st.bytes == g.bytes && st.budget == SIZE_MAX, "stats bytes %zu",
          st.bytes);
    cache_release(c, v);
    cache_release(c, v2);
    CHECK(cache_get(c, "good8", &g) == 0 && g.refs == 0 && g.loaded, "released, still cached");

    const vol *d = acquire_wait(c, "good16");
    CHECK(d && d->nx == 4 && d->ny == 5 && d->nz == 6 && d->type == VOL_U16,
          "detached header loads");
    if (d) CHECK(d->vmin == 1000 && d->vmax == 1119, "good16 range %g..%g", d->vmin, d->vmax);
    cache_release(c, d);
    const vol *a = acquire_wait(c, "alias");
    CHECK(a && a != v && a->nx == 8, "alias is its own entry");
    cache_release(c, a);
    const vol *du = acquire_wait(c, "dup");
    CHECK(du != NULL, "dup loads");
    cache_release(c, du);

    /* The truncated file: every waiter hears the error, nothing is cached, the next acquire
     * tries again. */
    gate gt;
    CHECK(gate_close(&gt, p, 2), "gate holds both workers");
    latch l;
    latch_init(&l);
    slot s[5];
    for (int i = 0; i < 5; i++) {
        s[i] = (slot){&l, NULL, "", 0};
        const vol *o = NULL;
        r = cache_acquire(c, "bad", &o, on_ready, &s[i], &nf, err);
        CHECK(r == 0, "bad acquire %d returns %d (%s)", i, r, err);
    }
    CHECK(cache_get(c, "bad", &g) == 0 && g.loading && !g.loaded, "bad is loading");
    cache_get_stats(c, &st);
    CHECK(st.loads == 5, "one load for 5 waiters: loads %llu (want 4+1)",
          (unsigned long long)st.loads);
    gate_finish(&gt);
    CHECK(latch_wait(&l, 5), "every waiter of the bad file called back");
    for (int i = 0; i < 5; i++)
        CHECK(s[i].calls == 1 && s[i].v == NULL && strstr(s[i].err, "bad") != NULL,
              "waiter %d: calls %d err '%s'", i, s[i].calls, s[i].err);
    cache_get_stats(c, &st);
    CHECK(st.load_failures == 1 && st.loads == 5, "failures %llu",
          (unsigned long long)st.load_failures);
    CHECK(cache_get(c, "bad", &g) == 0 && !g.loaded && !g.loading && g.error[0] != '\0',
          "bad not cached, error kept: '%s'", g.error);
    CHECK(acquire_wait(c, "bad") == NULL, "second acquire fails again");
    cache_get_stats(c, &st);
    CHECK(st.loads == 6 && st.load_failures == 2, "retried: loads %llu failures %llu",
          (unsigned long long)st.loads, (unsigned long long)st.load_failures);
    latch_destroy(&l);

    /* Ids that are not in the catalog and cannot be added. */
    struct {
        const char *id, *want;
    } bad_ids[] = {
        {"nope", "unknown volume"},
        {"good8.nrrd", "unknown volume"},
        {"link", "unknown volume"},
        {"../etc/passwd", "unknown volume"},
        {"", "unknown volume"},
        {"phantom:tangent:2000", "512"},
        {"phantom:tangent:513", "512"},
        {"phantom:ml:99999999999999999999", "512"},
        {"phantom:bogus", "unknown phantom"},
        {"phantom:tangent:", "whole number in 2..512"},
        {"phantom:tangent:1", "whole number in 2..512"},
        {"phantom:tangent:12x", "whole number in 2..512"},
    };
    for (size_t i = 0; i < sizeof bad_ids / sizeof bad_ids[0]; i++) {
        const vol *o = (const vol *)1;
        err[0] = '\0';
        nf = CR_OK;
        r = cache_acquire(c, bad_ids[i].id, &o, on_ready, NULL, &nf, err);
        CHECK(r == -1 && nf == CR_ENOENT && o == NULL && strstr(err, bad_ids[i].want),
              "'%s': r=%d nf=%d err '%s'", bad_ids[i].id, r, nf, err);
    }
    char longid[300];
    memset(longid, 'a', sizeof longid - 1);
    longid[sizeof longid - 1] = '\0';
    nf = CR_OK;
    r = cache_acquire(c, longid, &v2, on_ready, NULL, &nf, err);
    CHECK(r == -1 && nf == CR_ENOENT && strlen(err) < 256, "long id refused: %d", r);
    CHECK(cache_list(c, NULL, 0) == 8, "refused ids add nothing");

    /* Dynamic phantoms join the catalog, under one canonical id per volume. */
    const vol *ph = acquire_wait(c, "phantom:tangent:20");
    CHECK(ph && ph->nx == 20, "dynamic phantom loads");
    n = cache_list(c, in, 32);
    CHECK(n == 9 && find_info(in, n, "phantom:tangent:20") == 8, "dynamic id listed last");
    const vol *ph2 = NULL;
    r = cache_acquire(c, "phantom:tangent:020", &ph2, on_ready, NULL, &nf, err);
    CHECK(r == 1 && ph2 == ph, "phantom:tangent:020 is phantom:tangent:20 (r=%d)", r);
    CHECK(cache_list(c, NULL, 0) == 9, "no entry for another spelling");
    CHECK(cache_get(c, "phantom:tangent:128", &g) == 0 && strcmp(g.id, "phantom:tangent") == 0,
          "phantom:tangent:128 is the built-in");
    CHECK(cache_get(c, "phantom:nested:30", &g) == -1, "cache_get does not add entries");
    /* The server's limit (config max_phantom_n) applies to new dynamic ids. */
    cache_set_max_phantom_n(c, 24);
    r = cache_acquire(c, "phantom:nested:30", &ph2, on_ready, NULL, &nf, err);
    CHECK(r == -1 && nf == CR_ENOENT && strstr(err, "2..24") != NULL, "limit 24 refuses N = 30: %s",
          err);
    cache_set_max_phantom_n(c, CACHE_PHANTOM_MAX_N);
    cache_release(c, ph);
    cache_release(c, ph2);
    cache_release(c, NULL); /* ignored */
    cache_release(c, v);    /* good8 at refs 0: must not go negative */
    CHECK(cache_get(c, "good8", &g) == 0 && g.refs == 0, "refs stay at 0: %d", g.refs);

    cache_get_stats(c, &st);
    CHECK(st.entries_loaded == 5, "loaded: good8 good16 alias dup tangent:20 = %d",
          st.entries_loaded);
    cache_free(c); /* with five volumes loaded: ASan checks they are freed */
}

/* 16 threads ask for one unloaded volume at the same moment. */
typedef struct racer {
    cache *c;
    const char *id;
    pthread_barrier_t *bar;
    slot s;
    int r;
    const vol *direct;
} racer;

static void *race_main(void *arg) {
    racer *x = arg;
    cr_code nf;
    pthread_barrier_wait(x->bar);
    x->r = cache_acquire(x->c, x->id, &x->direct, on_ready, &x->s, &nf, x->s.err);
    if (x->r == 1) latch_add(x->s.l); /* counts as done for the waiting test */
    return NULL;
}

static void race(cache *c, const char *id, int gated, pool *p) {
    enum { N = 16 };
    racer x[N];
    pthread_t t[N];
    pthread_barrier_t bar;
    latch l;
    latch_init(&l);
    pthread_barrier_init(&bar, NULL, N);
    cache_stats st0, st;
    cache_get_stats(c, &st0);
    gate gt;
    if (gated) CHECK(gate_close(&gt, p, 2), "gate holds both workers");
    for (int i = 0; i < N; i++) {
        x[i] = (racer){c, id, &bar, {&l, NULL, "", 0}, -9, NULL};
        pthread_create(&t[i], NULL, race_main, &x[i]);
    }
    for (int i = 0; i < N; i++) pthread_join(t[i], NULL);
    if (gated) {
        cache_info g;
        CHECK(cache_get(c, id, &g) == 0 && g.loading && !g.loaded, "%s loading behind gate", id);
        for (int i = 0; i < N; i++) CHECK(x[i].r == 0, "gated racer %d: %d", i, x[i].r);
        gate_finish(&gt);
    }
    CHECK(latch_wait(&l, N), "%s: every racer got its volume", id);
    const vol *v = NULL;
    int ok = 1;
    for (int i = 0; i < N; i++) {
        const vol *got = x[i].r == 1 ? x[i].direct : x[i].s.v;
        if (x[i].r == 0 && x[i].s.calls != 1) ok = 0;
        if (x[i].r != 0 && x[i].r != 1) ok = 0;
        if (!got || (v && got != v)) ok = 0;
        if (!v) v = got;
    }
    CHECK(ok && v, "%s: all 16 got the same volume, callbacks once each", id);
    cache_get_stats(c, &st);
    CHECK(st.loads - st0.loads == 1, "%s: %llu loads for 16 acquires", id,
          (unsigned long long)(st.loads - st0.loads));
    CHECK(st.hits + st.misses - st0.hits - st0.misses == N, "%s: hits+misses = 16", id);
    cache_info g;
    CHECK(cache_get(c, id, &g) == 0 && g.loaded && g.refs == N, "%s: refs %d", id, g.refs);
    for (int i = 0; i < N; i++) cache_release(c, x[i].r == 1 ? x[i].direct : x[i].s.v);
    CHECK(cache_get(c, id, &g) == 0 && g.refs == 0 && g.loaded, "%s: all released", id);
    pthread_barrier_destroy(&bar);
    latch_destroy(&l);
}

static void test_concurrent(pool *p) {
    char err[256];
    cache *c = cache_new(p, NULL, SIZE_MAX, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) return;
    CHECK(cache_list(c, NULL, 0) == 3, "no data dir: the three phantoms");
    race(c, "phantom:nested:24", 1, p); /* all wait on one queued load */
    race(c, "phantom:ml:40", 0, p);     /* a real race: some may find it loaded */
    cache_stats st;
    cache_get_stats(c, &st);
    CHECK(st.loads == 2 && st.load_failures == 0, "two loads in all");
    cache_free(c);
}

static void test_eviction(pool *p) {
    char err[256];
    vol *t = ph_new(PH_TANGENT, 32, err);
    CHECK(t != NULL, "ph_new: %s", err);
    if (!t) return;
    size_t fp = footprint(t); /* tangent and nested are both u8 32^3: same footprint */
    vol_free(t);
    const char *A = "phantom:tangent:32", *B = "phantom:nested:32", *C = "phantom:ml:20";
    cache *c = cache_new(p, NULL, fp + fp / 2, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) return;
    cache_stats st;

    const vol *a = acquire_wait(c, A);
    cache_release(c, a);
    cache_get_stats(c, &st);
    CHECK(a && st.bytes == fp && st.evictions == 0, "A cached: %zu bytes", st.bytes);
    const vol *b = acquire_wait(c, B); /* over budget with A unreferenced: A goes */
    cache_get_stats(c, &st);
    CHECK(b && !is_loaded(c, A) && is_loaded(c, B) && st.evictions == 1 && st.bytes == fp,
          "B in, A evicted: evictions %llu bytes %zu", (unsigned long long)st.evictions, st.bytes);

    /* Holding B, load A: the budget holds for volumes in use too, so A is refused now (busy:
     * try again), with the sizes named, and nothing is loaded for it. */
    cache_stats before;
    cache_get_stats(c, &before);
    const vol *o2 = NULL;
    cr_code code = CR_OK;
    int r2 = cache_acquire(c, A, &o2, on_ready, NULL, &code, err);
    cache_get_stats(c, &st);
    CHECK(r2 == -1 && code == CR_EBUSY && strstr(err, "cache is full") && !is_loaded(c, A) &&
              st.loads == before.loads && st.bytes == fp,
          "A while B is in use: r=%d %s '%s' (loads %llu -> %llu)", r2, cr_code_name(code), err,
          (unsigned long long)before.loads, (unsigned long long)st.loads);
    CHECK(cache_evict(c, B, err) == CR_EINUSE && strstr(err, "in use"), "evict in use: %s", err);
    cache_release(c, b); /* now B may go */
    CHECK(is_loaded(c, B), "B unreferenced but within the budget: stays");
    a = acquire_wait(c, A); /* makes room by evicting the unreferenced B */
    cache_get_stats(c, &st);
    CHECK(a && is_loaded(c, A) && !is_loaded(c, B) && st.evictions == 2 && st.bytes == fp,
          "A loads once B is unreferenced: B evicted (evictions %llu)",
          (unsigned long long)st.evictions);
    cache_release(c, a);
    b = acquire_wait(c, B);
    CHECK(b && !is_loaded(c, A) && is_loaded(c, B), "then B again: A evicted");
    cache_release(c, b);
    CHECK(is_loaded(c, B), "B alone fits: stays");
    CHECK(cache_evict(c, A, err) == CR_ENOENT && strstr(err, "not loaded"), "evict not loaded: %s",
          err);
    /* Back to the state the codes below expect: A loaded once more, then evicted for B. */
    a = acquire_wait(c, A);
    cache_release(c, a);
    b = acquire_wait(c, B);
    cache_release(c, b);

    /* cache_evict codes. */
    CHECK(cache_evict(c, "nope", err) == CR_ENOENT, "evict unknown");
    CHECK(cache_evict(c, A, err) == CR_ENOENT && strstr(err, "not loaded"), "evict not loaded: %s",
          err);
    cache_get_stats(c, &before);
    CHECK(cache_evict(c, B, err) == CR_OK && !is_loaded(c, B), "evict B");
    cache_get_stats(c, &st);
    CHECK(st.evictions == before.evictions + 1 && st.bytes == 0 && st.entries_loaded == 0,
          "evict counted");
    CHECK(cache_evict(c, B, err) == CR_ENOENT, "evict twice -1");
    cache_free(c);

    /* LRU, not FIFO: A loaded first but used last survives C. */
    c = cache_new(p, NULL, 2 * fp + fp / 2, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) return;
    a = acquire_wait(c, A);
    b = acquire_wait(c, B);
    cache_release(c, a);
    cache_release(c, b);
    a = acquire_wait(c, A); /* touch A */
    cache_release(c, a);
    const vol *cc = acquire_wait(c, C); /* ml 20^3 f32: 33 KB, over 2.5 fp with A+B */
    cache_get_stats(c, &st);
    CHECK(cc && is_loaded(c, A) && !is_loaded(c, B) && is_loaded(c, C) && st.evictions == 1,
          "LRU evicts B, keeps recently used A");
    cache_release(c, cc);
    cache_free(c);

    /* A volume larger than the budget is refused up front, naming the budget and its size
     * (a phantom's size is known before it is generated): no load starts, prefetch or not. */
    c = cache_new(p, NULL, 100, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) return;
    const vol *o = NULL;
    cache_get_stats(c, &before);
    int rr = cache_acquire(c, A, &o, on_ready, NULL, &code, err);
    CHECK(rr == -1 && code == CR_ETOOBIG && strstr(err, "MiB") && strstr(err, "budget") &&
              !is_loaded(c, A),
          "over-budget volume refused: r=%d %s '%s'", rr, cr_code_name(code), err);
    rr = cache_acquire(c, B, &o, NULL, NULL, &code, err);
    cache_get_stats(c, &st);
    CHECK(rr == -1 && code == CR_ETOOBIG && st.loads == before.loads && st.bytes == 0,
          "over-budget prefetch refused too: r=%d loads %llu", rr, (unsigned long long)st.loads);
    cache_info g;
    CHECK(cache_get(c, A, &g) == 0 && g.need_bytes == fp, "need_bytes of A %zu, want %zu",
          g.need_bytes, fp);
    cache_free(c);
}

static void *pool_free_main(void *p) {
    pool_free(p);
    return NULL;
}

static void test_pool_limits(void) {
    char err[256];
    /* A full pool: the acquire fails with "busy" instead of waiting forever. */
    pool *p = pool_new(1, 1, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (!p) return;
    cache *c = cache_new(p, NULL, SIZE_MAX, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) {
        pool_free(p);
        return;
    }
    gate gt;
    CHECK(gate_close(&gt, p, 1), "gate fills the pool");
    const vol *o = NULL;
    cr_code nf = CR_EINVAL;
    int r = cache_acquire(c, "phantom:tangent:16", &o, on_ready, NULL, &nf, err);
    CHECK(r == -1 && nf == CR_EBUSY && strstr(err, "busy"), "full pool: r=%d nf=%d '%s'", r, nf,
          err);
    cache_info g;
    CHECK(cache_get(c, "phantom:tangent:16", &g) == 0 && !g.loading && !g.loaded,
          "refused load leaves the entry idle");
    cache_stats st;
    cache_get_stats(c, &st);
    CHECK(st.loads == 0 && st.misses == 0 && st.hits == 0, "refused acquire not counted");
    gate_finish(&gt);
    const vol *v = acquire_wait(c, "phantom:tangent:16");
    CHECK(v && v->nx == 16, "after the pool drains the load goes through");
    cache_release(c, v);

    /* pool_free with a load queued: the waiter hears "cancelled", nothing hangs. The pool
     * without a job limit, so the load queues behind the gate. */
    cache_free(c);
    pool_free(p);
    p = pool_new(1, 0, err);
    c = p ? cache_new(p, NULL, SIZE_MAX, err) : NULL;
    CHECK(c != NULL, "pool/cache: %s", err);
    if (!c) {
        pool_free(p);
        return;
    }
    CHECK(gate_close(&gt, p, 1), "gate holds the worker");
    latch l;
    latch_init(&l);
    slot s = {&l, NULL, "", 0};
    r = cache_acquire(c, "phantom:nested:16", &o, on_ready, &s, &nf, err);
    CHECK(r == 0, "queued behind the gate: %d", r);
    pthread_t th;
    pthread_create(&th, NULL, pool_free_main, p);
    sleep_ms(100); /* pool_free has set its stop flag: the worker will not take the load */
    gate_open(&gt);
    pthread_join(th, NULL);
    CHECK(latch_wait(&l, 1) && s.calls == 1 && s.v == NULL && strstr(s.err, "cancelled"),
          "cancelled load reported: calls %d '%s'", s.calls, s.err);
    CHECK(cache_get(c, "phantom:nested:16", &g) == 0 && !g.loading && !g.loaded,
          "cancelled load leaves the entry idle");
    latch_destroy(&l);
    CHECK(latch_get(&gt.done) == 1, "gate job done");
    gate_finish(&gt);
    cache_free(c);
}

static void test_free_in_flight(pool *p) {
    char err[256];
    cache *c = cache_new(p, NULL, SIZE_MAX, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) return;
    const vol *o = NULL;
    cr_code nf;
    CHECK(cache_acquire(c, "phantom:ml:48", &o, NULL, NULL, &nf, err) == 0, "prefetch");
    CHECK(cache_acquire(c, "phantom:tangent:48", &o, NULL, NULL, &nf, err) == 0, "prefetch");
    cache_free(c); /* waits for both loads, then frees them */
    CHECK(1, "cache_free with loads in flight returned");

    CHECK(cache_new(p, "/nonexistent/cohray", SIZE_MAX, err) == NULL && strstr(err, "nonexistent"),
          "missing data dir: %s", err);
    CHECK(cache_new(NULL, NULL, SIZE_MAX, err) == NULL, "no pool refused");
    cache_free(NULL);
}

/* The cell classes frames share: one table per boundary set, counted in the volume's bytes and
 * the budget, kept (up to CACHE_CLASSES_KEEP unused) until the volume goes, and gone with it;
 * a reloaded volume gets tables of its own. */
static void test_classes(pool *p) {
    char err[256];
    const char *A = "phantom:tangent:32";
    cache *c = cache_new(p, NULL, SIZE_MAX, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (!c) return;
    const vol *a = acquire_wait(c, A);
    CHECK(a != NULL, "acquire");
    if (!a) {
        cache_free(c);
        return;
    }
    cache_stats st;
    cache_get_stats(c, &st);
    size_t base = st.bytes;
    mat m1[1] = {{30, 120, {1, 1, 1}, 0.1}}, m2[1] = {{40, 120, {1, 1, 1}, 0.1}};
    mat_set s1, s2, s1b;
    mat_set_init(&s1, m1, 1, err);
    mat_set_init(&s2, m2, 1, err);
    m1[0].color[1] = 0.2f; /* another colour, the same boundaries */
    mat_set_init(&s1b, m1, 1, err);
    cls_table *t1 = cache_classes(c, a, &s1, err);
    cls_table *t1b = cache_classes(c, a, &s1b, err);
    cls_table *t2 = cache_classes(c, a, &s2, err);
    cache_get_stats(c, &st);
    CHECK(t1 && t1 == t1b && t2 && t2 != t1, "one table per boundary set");
    CHECK(t1 && t2 && st.bytes == base + cls_bytes(t1) + cls_bytes(t2),
          "tables counted in the budget: %zu = %zu + tables", st.bytes, base);
    cache_info in;
    CHECK(cache_get(c, A, &in) == 0 && in.bytes == st.bytes, "and in the volume's bytes");
    cache_classes_release(c, a, t1);
    cache_classes_release(c, a, t1b);
    cache_classes_release(c, a, t2);
    cache_get_stats(c, &st);
    CHECK(st.bytes == base + cls_bytes(t1) + cls_bytes(t2),
          "unused tables kept for the next frame");
    cache_release(c, a);
    CHECK(cache_evict(c, A, err) == CR_OK, "evict: %s", err);
    cache_get_stats(c, &st);
    CHECK(st.bytes == 0, "evicted with the volume: %zu bytes left", st.bytes);
    const vol *a2 = acquire_wait(c, A); /* reloaded */
    cls_table *t3 = a2 ? cache_classes(c, a2, &s1, err) : NULL;
    CHECK(t3 && t3->v == a2, "a reloaded volume's table is built for it");
    cache_classes_release(c, a2, t3);
    cache_release(c, a2);
    cache_free(c);
}

/* A DICOM directory of two series is two catalog entries, each loading its own series; a
 * config entry names a series ("DIR#series=N") and asks for resampling. */
static int rm_tree(const char *p, const struct stat *st, int flag, struct FTW *ftw) {
    (void)st, (void)flag, (void)ftw;
    return remove(p);
}

static void test_series(pool *p) {
    char root[64], study[128], gappy[128], err[256] = "";
    snprintf(root, sizeof root, "/tmp/cohray-cache-dicom-XXXXXX");
    CHECK(mkdtemp(root) != NULL, "mkdtemp");
    snprintf(study, sizeof study, "%s/study", root);
    snprintf(gappy, sizeof gappy, "%s/gappy", root);
    CHECK(mkdir(study, 0700) == 0 && mkdir(gappy, 0700) == 0, "mkdir");
    vol *a = vol_new(6, 5, 4, VOL_U8, 1, 1, 1.5, err), *b = vol_new(6, 5, 3, VOL_U8, 1, 1, 2, err);
    for (size_t i = 0; a && i < 120; i++) vol_set(a, i, (double)(i % 200));
    for (size_t i = 0; b && i < 90; i++) vol_set(b, i, (double)(199 - i % 200));
    dw_opts o;
    memset(&o, 0, sizeof o);
    o.series_uid = "1.2.3.30", o.series_number = 3, o.series_description = "AX T1+C";
    o.prefix = "a";
    CHECK(a && dw_write_series(study, a, &o, err) == 0, "%s", err);
    o.series_uid = "1.2.3.40", o.series_number = 4, o.series_description = "Sag T2";
    o.prefix = "b";
    CHECK(b && dw_write_series(study, b, &o, err) == 0, "%s", err);
    /* gappy: series 5 with a slice missing; series 6 beside it. */
    memset(&o, 0, sizeof o);
    o.series_uid = "1.2.3.50", o.series_number = 5, o.prefix = "g";
    CHECK(a && dw_write_series(gappy, a, &o, err) == 0, "%s", err);
    char gone[160];
    snprintf(gone, sizeof gone, "%s/g0002.dcm", gappy);
    CHECK(unlink(gone) == 0, "unlink");
    o.series_uid = "1.2.3.60", o.series_number = 6, o.prefix = "h";
    CHECK(b && dw_write_series(gappy, b, &o, err) == 0, "%s", err);

    cache *c = cache_new(p, root, SIZE_MAX, err);
    CHECK(c != NULL, "cache_new: %s", err);
    if (c) {
        cache_info in[16];
        int n = cache_list(c, in, 16);
        int i3 = find_info(in, n, "study-3-ax-t1-c"), i4 = find_info(in, n, "study-4-sag-t2");
        CHECK(i3 >= 0 && i4 >= 0 && find_info(in, n, "study") < 0,
              "series entries missing (%d entries)", n);
        if (i3 >= 0)
            CHECK(strcmp(in[i3].source, "study#series=1.2.3.30") == 0, "source %s", in[i3].source);
        const vol *v3 = acquire_wait(c, "study-3-ax-t1-c"), *v4 = acquire_wait(c, "study-4-sag-t2");
        CHECK(v3 && v3->nz == 4 && memcmp(v3->data, a->data, a->bytes) == 0, "series 3 loads");
        CHECK(v4 && v4->nz == 3 && memcmp(v4->data, b->data, b->bytes) == 0, "series 4 loads");
        cache_release(c, v3);
        cache_release(c, v4);
        /* A config entry for series 5, refused as it is, resampled when asked. */
        CHECK(cache_add_entry(c, root, "gap5", "gappy#series=5", NULL, NULL, err) == 0, "add: %s",
              err);
        const vol *g = acquire_wait(c, "gap5");
        CHECK(g == NULL, "the gappy series loaded without resample");
        cache_info gi;
        CHECK(cache_get(c, "gap5", &gi) == 0 && strstr(gi.error, "not evenly spaced") &&
                  strstr(gi.error, "g0001.dcm to g0003.dcm"),
              "gap5 error: %s", gi.error);
        CHECK(cache_entry_resample(c, "gap5", 1, err) == 0, "%s", err);
        char spec[512];
        CHECK(cache_entry_spec(c, "gap5", spec, sizeof spec, err) == -1 &&
                  strstr(err, "sets how to read it"),
              "gap5's spec (resampled): %s", err);
        CHECK(cache_entry_spec(c, "study-4-sag-t2", spec, sizeof spec, err) == 0 &&
                  strstr(spec, "/study#series=1.2.3.40"),
              "series 4's spec: %s", spec);
        vol *v4s = vol_load(spec, NULL, err);
        CHECK(v4s && v4s->nz == 3 && memcmp(v4s->data, b->data, b->bytes) == 0,
              "series 4 from its spec: %s", v4s ? "" : err);
        vol_free(v4s);
        g = acquire_wait(c, "gap5");
        CHECK(g && g->nz == 4 && g->nwarn >= 1, "gap5 resampled: %d slices", g ? g->nz : -1);
        CHECK(cache_get(c, "gap5", &gi) == 0 && gi.place.nwarn >= 1 &&
                  strstr(gi.place.warn[0], "resampled"),
              "gap5 warnings in the entry: %d", gi.place.nwarn);
        cache_release(c, g);
        CHECK(cache_add_entry(c, root, "bad", "study#series=7", NULL, NULL, err) == 0, "%s", err);
        CHECK(acquire_wait(c, "bad") == NULL, "series 7 loaded");
        CHECK(cache_add_entry(c, root, "nodir", "nothing#series=7", NULL, NULL, err) != 0,
              "a missing directory was accepted");
        cache_free(c);
    }
    vol_free(a);
    vol_free(b);
    nftw(root, rm_tree, 16, FTW_DEPTH | FTW_PHYS);
}

int main(void) {
    if (make_files() != 0) {
        fprintf(stderr, "cannot set up %s: %s\n", dir, strerror(errno));
        remove_files();
        return 1;
    }
    char err[256];
    pool *p = pool_new(2, 0, err);
    CHECK(p != NULL, "pool_new: %s", err);
    if (p) {
        test_catalog(p);
        test_concurrent(p);
        test_eviction(p);
        test_classes(p);
        test_free_in_flight(p);
        test_series(p);
        pool_free(p);
    }
    test_pool_limits();
    remove_files();
    return CHECK_DONE();
}
