/* cache.c - the volume cache and catalog behind cache.h (docs/DESIGN.md "One request, end to
 * end"): requests name a volume by id, the cache hands out a shared, reference-counted,
 * immutable vol, loading it at most once at a time on the worker pool so the HTTP thread never
 * reads a file or generates a phantom.
 *
 * One mutex guards every entry's state, the counters and the LRU clock. vol_load, vol_free and
 * the waiters' callbacks run without it: a load can take seconds and a callback may call back
 * into the cache (cache_release) or into the pool. An entry is never removed once in the
 * catalog (dynamic phantom entries only accumulate, bounded by the canonical spellings), so
 * pointers to entries stay valid until cache_free, which is what lets a load job live inside
 * its entry.
 *
 * A load is one pool job in two halves: the task runs vol_load into the entry's private result
 * fields, and the job's done callback publishes the result under the lock and tells the
 * waiters. Doing the publishing in done, not in the task, means a load cancelled by pool_free
 * (its task never runs, only done) still tells every waiter instead of leaving them hanging. */
#include "cache.h"

#include <assert.h>
#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "../core/classes.h"
#include "../core/errmsg.h"
#include "../core/dicom_load.h"
#include "../core/load.h"
#include "../core/sample_io.h"
#include "../core/phantom.h"
#include "clock.h"
#include "fault.h"

#define PH_PREFIX  "phantom:"
#define SOURCE_MAX 512

/* Must match ph_kind's order; used to spell canonical phantom ids. */
static const char *const ph_kind_names[] = {"tangent", "nested", "ml"};
static const char *const builtin_ids[] = {"phantom:tangent", "phantom:nested", "phantom:ml"};

typedef enum { ST_NONE = 0, ST_LOADING, ST_LOADED } entry_state;

typedef struct waiter {
    cache_ready_fn fn;
    void *user;
    struct waiter *next;
} waiter;

typedef struct entry {
    char id[CACHE_ID_MAX];
    char source[SOURCE_MAX];
    /* How the source is read: a catalog entry may describe a raw file or replace spacing.
     * Fixed once the entry is in the catalog (read unlocked by the load task). */
    vol_raw_desc raw;
    int has_raw;
    double spacing[3];
    int resample;          /* an irregular DICOM series is resampled (the config's "resample") */
    vol_progress progress; /* of the load in flight, or of the last one */
    size_t est_bytes;      /* while ST_LOADING: what the load reserved in the budget */
    size_t known_bytes;    /* the footprint the last load measured (0: not loaded yet) */
    struct cache *cache;
    entry_state state;
    vol *v;           /* while ST_LOADED */
    cls_set *classes; /* while ST_LOADED: the cell classes frames share (NULL: out of memory) */
    int refs;
    size_t bytes;   /* while ST_LOADED */
    uint64_t used;  /* LRU clock value of the last acquire/release */
    double load_ms; /* NaN until a load has finished */
    char error[256];
    waiter *wait_head, *wait_tail; /* while ST_LOADING, in arrival order */
    /* The load in flight. The task writes result_*, done reads them; the pool's own lock
     * orders the two, and nothing else touches these fields. */
    pool_job job;
    vol *result;
    double result_ms;
    char result_err[256];
} entry;

struct cache {
    pthread_mutex_t mu;
    pthread_cond_t idle; /* signalled when in_flight drops to 0 */
    pool *pool;
    size_t budget, bytes;
    size_t reserved; /* est_bytes of the loads in flight */
    char *root;      /* realpath of the data directory (NULL: none), cut from what users see */
    entry **ents;    /* builtins, then files in sorted order, then dynamic phantoms */
    int n, cap;
    int in_flight; /* loads submitted whose done has not finished */
    uint64_t clock;
    uint64_t hits, misses, loads, load_failures, evictions;
    int max_phantom_n; /* largest "phantom:NAME:N" accepted */
};

/* Samples, the two brick arrays, the histogram and the struct itself (its placement and
 * warnings). Saturates at SIZE_MAX instead of wrapping, which only makes the budget evict
 * harder. */
size_t vol_footprint(const vol *v) {
    size_t nb = 0, total = v->bytes + sizeof *v;
    if (v->bricks.bx > 0 && v->bricks.by > 0 && v->bricks.bz > 0) {
        size_t bx = (size_t)v->bricks.bx, by = (size_t)v->bricks.by, bz = (size_t)v->bricks.bz;
        if (bx > SIZE_MAX / by || bx * by > SIZE_MAX / bz) return SIZE_MAX;
        nb = bx * by * bz;
    }
    if (nb > SIZE_MAX / (2 * sizeof(float))) return SIZE_MAX;
    size_t bb = nb * 2 * sizeof(float) + (v->hist ? VOL_HIST_BINS * sizeof *v->hist : 0);
    return total > SIZE_MAX - bb ? SIZE_MAX : total + bb;
}

/* ---- the catalog ---- */

static entry *entry_new(cache *c, const char *id, const char *source) {
    entry *e = calloc(1, sizeof *e);
    if (!e) return NULL;
    snprintf(e->id, sizeof e->id, "%s", id);
    snprintf(e->source, sizeof e->source, "%s", source);
    e->cache = c;
    e->load_ms = NAN;
    return e;
}

/* Appends e (taking ownership). Returns 0, or -1 (e freed) when out of memory. */
static int catalog_add(cache *c, entry *e) {
    if (c->n == c->cap) {
        int cap = c->cap ? c->cap : 16;
        if (c->cap) {
            if (c->cap > INT_MAX / 2) {
                free(e);
                return -1;
            }
            cap = c->cap * 2;
        }
        entry **ne = realloc(c->ents, (size_t)cap * sizeof *ne);
        if (!ne) {
            free(e);
            return -1;
        }
        c->ents = ne;
        c->cap = cap;
    }
    c->ents[c->n++] = e;
    return 0;
}

static entry *find_id(cache *c, const char *id) {
    for (int i = 0; i < c->n; i++)
        if (strcmp(c->ents[i]->id, id) == 0) return c->ents[i];
    return NULL;
}

int cache_safe_name(const char *s) {
    if (!*s || *s == '.') return 0;
    for (; *s; s++) {
        char ch = *s;
        if (!((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
              ch == '.' || ch == '_' || ch == '-'))
            return 0;
    }
    return 1;
}

static int cmp_names(const void *a, const void *b) {
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* A series' part of its id: "NUMBER-description" (lower case, runs of anything but [a-z0-9]
 * as one '-'), or "series-K" when it has neither. */
static void series_suffix(const dicom_series *d, int k, char *out, size_t cap) {
    size_t n = 0;
    if (d->has_number) n = (size_t)snprintf(out, cap, "%ld", d->number);
    int dash = n > 0;
    for (const char *p = d->description; *p && n + 2 < cap && n < 40; p++) {
        char ch = *p >= 'A' && *p <= 'Z' ? (char)(*p - 'A' + 'a') : *p;
        if ((ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9')) {
            if (dash && n > 0) out[n++] = '-';
            out[n++] = ch;
            dash = 0;
        } else {
            dash = 1;
        }
    }
    if (n == 0) n = (size_t)snprintf(out, cap, "series-%d", k + 1);
    out[n < cap ? n : cap - 1] = '\0';
}

/* Under nothing (cache_new). A DICOM directory `real` holding more than one series becomes one
 * entry per series, "ID-NUMBER-description", whose source names the series by its UID
 * ("REAL#series=UID", core/load.h). Returns 1 when it added them, 0 when the directory holds
 * one series (or none that can be listed: the directory is then one entry, as before, and its
 * load says what is wrong), -1 when out of memory. */
static int add_series(cache *c, const char *id, const char *real) {
    enum { MAX_SERIES = 64 };
    dicom_series *ls = calloc(MAX_SERIES, sizeof *ls);
    if (!ls) return -1;
    char err[256];
    int n = dicom_list_series(real, ls, MAX_SERIES, err);
    if (n > MAX_SERIES) n = MAX_SERIES;
    int rc = 0;
    for (int k = 0; n > 1 && k < n && rc == 0; k++) {
        char suffix[64], sid[CACHE_ID_MAX], source[SOURCE_MAX];
        series_suffix(&ls[k], k, suffix, sizeof suffix);
        int w = snprintf(sid, sizeof sid, "%s-%s", id, suffix);
        if (w < 0 || (size_t)w >= sizeof sid) continue;
        for (int dup = 2; find_id(c, sid) && dup < 100; dup++)
            snprintf(sid, sizeof sid, "%.*s-%d", (int)sizeof sid - 8, id, dup);
        w = snprintf(source, sizeof source, "%s#series=%s", real, ls[k].uid);
        if (w < 0 || (size_t)w >= sizeof source || find_id(c, sid)) continue;
        entry *e = entry_new(c, sid, source);
        if (!e || catalog_add(c, e) != 0) rc = -1;
    }
    free(ls);
    return rc < 0 ? -1 : n > 1 ? 1 : 0;
}

/* Adds every supported file of dir (not recursive). Returns 0, or -1 with err. */
static int scan_dir(cache *c, const char *data_dir, char err[256]) {
    char *root = realpath(data_dir, NULL);
    if (!root) {
        errmsg_set(err, "cache: data directory %.200s: %s", data_dir, strerror(errno));
        return -1;
    }
    DIR *d = opendir(root);
    if (!d) {
        errmsg_set(err, "cache: data directory %.200s: %s", data_dir, strerror(errno));
        free(root);
        return -1;
    }
    char **names = NULL;
    size_t nn = 0, cap = 0;
    int rc = 0;
    struct dirent *de;
    while ((de = readdir(d))) {
        const char *name = de->d_name;
        if (!cache_safe_name(name)) continue;
        if (nn == cap) {
            size_t ncap = cap ? cap * 2 : 32;
            char **nb = ncap < SIZE_MAX / sizeof *nb ? realloc(names, ncap * sizeof *nb) : NULL;
            if (!nb) {
                rc = -1;
                break;
            }
            names = nb;
            cap = ncap;
        }
        if (!(names[nn] = strdup(name))) {
            rc = -1;
            break;
        }
        nn++;
    }
    closedir(d);
    if (rc) errmsg_set(err, "cache: out of memory scanning %.200s", data_dir);
    if (nn) qsort(names, nn, sizeof *names, cmp_names);

    /* A file is inside when its real path is root + "/" + something: a symlink may point
     * anywhere, and following it out would let a name reach a file the operator did not put
     * in the data directory. */
    int root_is_slash = root[0] == '/' && root[1] == '\0';
    for (size_t i = 0; i < nn && rc == 0; i++) {
        const char *name = names[i];
        char path[PATH_MAX];
        int pn = snprintf(path, sizeof path, "%s/%s", root_is_slash ? "" : root, name);
        if (pn < 0 || (size_t)pn >= sizeof path) continue;
        struct stat st;
        if (stat(path, &st) != 0 || !(S_ISREG(st.st_mode) || S_ISDIR(st.st_mode))) continue;
        int dir = S_ISDIR(st.st_mode);
        char id[CACHE_ID_MAX];
        /* A file's id drops the extension, and a compression suffix before it (x.nii.gz -> x);
         * a directory (a DICOM series, a stack of slices) is named as it is. */
        const char *dot = dir ? NULL : strrchr(name, '.');
        size_t idlen = dot ? (size_t)(dot - name) : strlen(name);
        if (dot && strcmp(dot, ".gz") == 0) {
            const char *d2 = memrchr(name, '.', idlen);
            if (d2) idlen = (size_t)(d2 - name);
        }
        if (idlen == 0 || idlen >= sizeof id) continue;
        memcpy(id, name, idlen);
        id[idlen] = '\0';
        if (find_id(c, id)) continue; /* an earlier name in sorted order has this id */

        char *real = realpath(path, NULL);
        if (!real) continue; /* dangling symlink or vanished meanwhile */
        /* The format check comes last: for a directory it reads the names inside. */
        if (sio_under(root, real) && strlen(real) < SOURCE_MAX && stat(real, &st) == 0 &&
            (S_ISREG(st.st_mode) || S_ISDIR(st.st_mode)) && vol_load_supported(real)) {
            /* A DICOM directory of several series: an entry for each (add_series). */
            int added = S_ISDIR(st.st_mode) && dicom_dir_probe(real) ? add_series(c, id, real) : 0;
            entry *e = added ? NULL : entry_new(c, id, real);
            if (added < 0 || (!added && (!e || catalog_add(c, e) != 0))) {
                errmsg_set(err, "cache: out of memory scanning %.200s", data_dir);
                rc = -1;
            }
        }
        free(real);
    }
    for (size_t i = 0; i < nn; i++) free(names[i]);
    free(names);
    free(root);
    return rc;
}

/* Under c->mu. Looks id up; a phantom spec not in the catalog yet is added when `add`.
 * Returns the entry, or NULL with err and *not_found (0 only when out of memory). */
static entry *lookup(cache *c, const char *id, int add, char err[256], int *not_found) {
    *not_found = 0;
    size_t len = strnlen(id, CACHE_ID_MAX);
    if (len < CACHE_ID_MAX) {
        entry *e = find_id(c, id);
        if (e) return e;
    }
    *not_found = 1; /* until an entry turns up */
    if (len >= CACHE_ID_MAX || strncmp(id, PH_PREFIX, strlen(PH_PREFIX)) != 0) {
        errmsg_set(err, "volume '%.100s': unknown volume (see GET /api/volumes)", id);
        return NULL;
    }
    ph_kind kind;
    int n;
    char perr[256];
    if (ph_parse(id, &kind, &n, perr) != 1) {
        /* ph_parse's own limit is the generator's (1024), which would mislead about this
         * server's: when the name is good and only the size is bad, say the server's range. */
        const char *name = id + strlen(PH_PREFIX);
        const char *colon = strchr(name, ':');
        char base[CACHE_ID_MAX];
        snprintf(base, sizeof base, "%.*s", colon ? (int)(colon - id) : 0, id);
        if (colon && ph_parse(base, &kind, &n, perr) == 1) {
            const char *d = colon + 1;
            errmsg_set(err, "volume '%.100s': phantom size %.20s%s must be a whole number in 2..%d",
                       id, d, strlen(d) > 20 ? "..." : "", c->max_phantom_n);
            return NULL;
        }
        errmsg_set(err, "volume '%.100s': %.140s", id, perr);
        return NULL;
    }
    if (n > c->max_phantom_n) {
        errmsg_set(err, "volume '%.100s': phantom size %d is over this server's limit (2..%d)", id,
                   n, c->max_phantom_n);
        return NULL;
    }
    /* One entry per distinct volume, whatever the spelling ("phantom:ml:064", "phantom:ml:128"):
     * this also bounds how many dynamic entries requests can create. */
    char canon[CACHE_ID_MAX];
    if (n == 128)
        snprintf(canon, sizeof canon, "%s", builtin_ids[kind]);
    else
        snprintf(canon, sizeof canon, PH_PREFIX "%s:%d", ph_kind_names[kind], n);
    entry *e = find_id(c, canon);
    if (e) {
        *not_found = 0;
        return e;
    }
    if (!add) {
        errmsg_set(err, "volume '%.100s': unknown volume (see GET /api/volumes)", id);
        return NULL;
    }
    *not_found = 0;
    e = entry_new(c, canon, canon);
    if (!e || catalog_add(c, e) != 0) {
        errmsg_set(err, "volume '%.100s': out of memory", id);
        return NULL;
    }
    return e;
}

/* ---- eviction ---- */

/* A volume taken out of the cache with its cell classes, to free once the lock is released
 * (freeing hundreds of MB is not free, and nobody can reach it any more). */
typedef struct unloaded {
    vol *v;
    cls_set *classes;
} unloaded;

static void unloaded_free(unloaded u) {
    cls_set_free(u.classes); /* before the volume it borrows */
    vol_free(u.v);
}

/* Under c->mu. Drops e's volume (and its classes) from the cache. */
static unloaded unload(cache *c, entry *e) {
    unloaded u = {e->v, e->classes};
    assert(e->refs == 0 && e->bytes <= c->bytes);
    c->bytes -= e->bytes;
    e->v = NULL;
    e->classes = NULL;
    e->bytes = 0;
    e->state = ST_NONE;
    c->evictions++;
    return u;
}

/* Volumes evicted under the lock, freed after it is released. */
typedef struct victims {
    unloaded *v;
    int n, cap;
    unloaded inline_v[8];
} victims;

static void victims_init(victims *vs) {
    vs->v = vs->inline_v;
    vs->n = 0;
    vs->cap = 8;
}

/* Returns 0, or -1 when out of memory (the caller stops evicting: the volume stays cached). */
static int victims_push(victims *vs, unloaded v) {
    if (vs->n == vs->cap) {
        if (vs->cap > INT_MAX / 2) return -1;
        int cap = vs->cap * 2;
        unloaded *nv = malloc((size_t)cap * sizeof *nv);
        if (!nv) return -1;
        memcpy(nv, vs->v, (size_t)vs->n * sizeof *nv);
        if (vs->v != vs->inline_v) free(vs->v);
        vs->v = nv;
        vs->cap = cap;
    }
    vs->v[vs->n++] = v;
    return 0;
}

static void victims_free(victims *vs) {
    for (int i = 0; i < vs->n; i++) unloaded_free(vs->v[i]);
    if (vs->v != vs->inline_v) free(vs->v);
}

/* Under c->mu. Evicts unreferenced volumes, least recently used first, while over budget.
 * A linear scan per victim: the catalog is small and evictions are rare next to loads. */
static void evict_over_budget(cache *c, victims *vs) {
    while (c->bytes > c->budget || c->reserved > c->budget - c->bytes) {
        entry *lru = NULL;
        for (int i = 0; i < c->n; i++) {
            entry *e = c->ents[i];
            if (e->state == ST_LOADED && e->refs == 0 && (!lru || e->used < lru->used)) lru = e;
        }
        if (!lru) return; /* everything left is in use */
        if (victims_push(vs, (unloaded){lru->v, lru->classes}) != 0) return;
        unload(c, lru);
    }
}

/* ---- loading ---- */

static void load_task(void *arg, int task, int worker) {
    (void)task;
    (void)worker;
    entry *e = arg;
    /* e->source never changes once the entry is in the catalog, so it is read unlocked. */
    double t0 = clk_now();
    e->result_err[0] = '\0';
    vol_progress_reset(&e->progress);
    vol_load_opts o = {.progress = &e->progress, .raw = e->has_raw ? &e->raw : NULL};
    memcpy(o.spacing, e->spacing, sizeof o.spacing);
    o.resample = e->resample;
    fault_load_pause();
    fault_begin(FAULT_LOAD);
    e->result = vol_load(e->source, &o, e->result_err);
    fault_end();
    e->result_ms = (clk_now() - t0) * 1e3;
    if (!e->result && !e->result_err[0])
        snprintf(e->result_err, sizeof e->result_err, "%.200s: load failed", e->source);
}

/* What loading e will take in the budget, before it is loaded: the footprint of its last load
 * if there was one; for a phantom exactly (n^3 samples: u8 for tangent and nested, f32 for ml,
 * plus bricks and histogram), for a file its bytes on disk and those of the files beside it that
 * share its name (a detached header's data file), for a directory the bytes of its files. A
 * compressed file is counted as stored, so the first load of one may find it larger (load_done
 * checks the real size again). */
static size_t estimate(cache *c, const entry *e) {
    if (e->known_bytes) return e->known_bytes;
    ph_kind kind;
    int n;
    char perr[256];
    if (!strncmp(e->source, PH_PREFIX, strlen(PH_PREFIX)) &&
        ph_parse(e->source, &kind, &n, perr) == 1) {
        size_t nn = (size_t)n, b = ((nn - 1) + VOL_BRICK - 1) / VOL_BRICK;
        return nn * nn * nn * (kind == PH_ML ? 4 : 1) + b * b * b * 2 * sizeof(float) +
               VOL_HIST_BINS * sizeof(uint64_t) + sizeof(vol); /* as vol_footprint */
    }
    (void)c;
    struct stat st;
    if (stat(e->source, &st) != 0) return 0;
    size_t total = 0;
    const char *slash = strrchr(e->source, '/');
    char dir[SOURCE_MAX];
    const char *stem = NULL;
    size_t stem_n = 0;
    if (S_ISDIR(st.st_mode)) {
        snprintf(dir, sizeof dir, "%s", e->source);
    } else {
        total = (size_t)st.st_size;
        if (!slash) return total;
        snprintf(dir, sizeof dir, "%.*s", (int)(slash - e->source), e->source);
        stem = slash + 1;
        const char *dot = strchr(stem, '.');
        stem_n = dot ? (size_t)(dot - stem) : strlen(stem);
    }
    DIR *d = opendir(dir);
    if (!d) return total;
    struct dirent *de;
    char path[SOURCE_MAX + 256];
    while ((de = readdir(d))) {
        if (de->d_name[0] == '.') continue;
        if (stem && (strncmp(de->d_name, stem, stem_n) || de->d_name[stem_n] != '.' ||
                     !strcmp(de->d_name, slash + 1)))
            continue;
        snprintf(path, sizeof path, "%s/%s", dir, de->d_name);
        struct stat fs;
        if (stat(path, &fs) == 0 && S_ISREG(fs.st_mode))
            total = total > SIZE_MAX - (size_t)fs.st_size ? SIZE_MAX : total + (size_t)fs.st_size;
    }
    closedir(d);
    return total;
}

#define MIB (1024.0 * 1024.0)

/* Under c->mu. Makes room for `need` more bytes: evicts unreferenced volumes (least recently used
 * first) while the loaded and reserved bytes and `need` are over the budget. Returns CR_OK,
 * CR_ETOOBIG (need alone is over the budget) or CR_EBUSY (volumes in use and loads in flight
 * leave no room now), with err. */
static cr_code make_room(cache *c, const char *id, size_t need, victims *vs, char err[256]) {
    if (need > c->budget) {
        errmsg_set(err,
                   "volume '%.100s': needs %.0f MiB, more than this server's volume cache budget "
                   "of %.0f MiB",
                   id, need / MIB, c->budget / MIB);
        return CR_ETOOBIG;
    }
    for (;;) {
        size_t held = c->bytes > SIZE_MAX - c->reserved ? SIZE_MAX : c->bytes + c->reserved;
        if (held <= c->budget && need <= c->budget - held) return CR_OK;
        entry *lru = NULL;
        for (int i = 0; i < c->n; i++) {
            entry *e = c->ents[i];
            if (e->state == ST_LOADED && e->refs == 0 && (!lru || e->used < lru->used)) lru = e;
        }
        if (!lru || victims_push(vs, (unloaded){lru->v, lru->classes}) != 0) {
            errmsg_set(err,
                       "volume '%.100s': the volume cache is full (%.0f MiB in use or loading of "
                       "%.0f MiB; this one needs %.0f MiB): try again",
                       id, held / MIB, c->budget / MIB, need / MIB);
            return CR_EBUSY;
        }
        unload(c, lru);
    }
}

/* msg with every mention of the data directory cut, so a path names the file inside it. */
static void scrub(const cache *c, char *msg) {
    if (!c->root) return;
    size_t rl = strlen(c->root);
    char *at;
    while (rl > 1 && (at = strstr(msg, c->root)) != NULL) {
        size_t skip = rl + (at[rl] == '/');
        memmove(at, at + skip, strlen(at + skip) + 1);
    }
}

static void load_done(void *arg) {
    entry *e = arg;
    cache *c = e->cache;
    /* skipped > 0: pool_free (or a cancel) dropped the job before the task ran. */
    vol *v = e->job.skipped > 0 ? NULL : e->result;
    cr_code code = CR_OK;
    char msg[256] = "";
    if (e->job.skipped > 0) {
        code = CR_ESHUTDOWN;
        snprintf(msg, sizeof msg, "volume '%.100s': load cancelled (server shutting down)", e->id);
    } else if (!v) {
        /* The loader's message names the file and then the reason: the whole of it goes to the
         * log, and to the client with the data directory cut (a name inside it, no path). */
        code = CR_EIO;
        fprintf(stderr, "cohray-server: volume '%s': %s\n", e->id, e->result_err);
        int l = snprintf(msg, sizeof msg, "volume '%.100s': ", e->id);
        if (l > 0 && (size_t)l < sizeof msg) {
            size_t k = strnlen(e->result_err, sizeof msg - (size_t)l - 1);
            memcpy(msg + l, e->result_err, k);
            msg[(size_t)l + k] = '\0';
        }
        scrub(c, msg);
    }
    e->result = NULL;

    victims vs;
    victims_init(&vs);
    vol *drop = NULL;
    pthread_mutex_lock(&c->mu);
    waiter *w = e->wait_head;
    int nwait = 0;
    for (waiter *q = w; q; q = q->next) nwait++;
    e->wait_head = e->wait_tail = NULL;
    assert(e->est_bytes <= c->reserved);
    c->reserved -= e->est_bytes;
    e->est_bytes = 0;
    if (e->job.skipped == 0) e->load_ms = e->result_ms;
    if (v) {
        /* The estimate was a guess for files: the real size must fit too, next to the volumes
         * in use, or the load is dropped and its waiters told why. */
        size_t fp = vol_footprint(v);
        e->known_bytes = fp;
        code = make_room(c, e->id, fp, &vs, msg);
        if (code != CR_OK) {
            drop = v;
            v = NULL;
            e->state = ST_NONE;
            snprintf(e->error, sizeof e->error, "%s", msg);
        }
    }
    if (v) {
        e->state = ST_LOADED;
        e->v = v;
        e->classes = cls_set_new(v); /* NULL: frames then build their own */
        e->bytes = vol_footprint(v);
        e->refs = nwait; /* one reference per waiter, handed over in its callback */
        e->used = ++c->clock;
        e->error[0] = '\0';
        c->bytes = c->bytes > SIZE_MAX - e->bytes ? SIZE_MAX : c->bytes + e->bytes;
        /* The new volume counts: with no waiters (a prefetch) it may be the one to go. */
        evict_over_budget(c, &vs);
        if (e->state != ST_LOADED) v = NULL;
    } else if (!drop) {
        e->state = ST_NONE;
        snprintf(e->error, sizeof e->error, "%s", msg);
        if (e->job.skipped == 0) c->load_failures++;
    }
    pthread_mutex_unlock(&c->mu);
    victims_free(&vs);
    vol_free(drop);

    while (w) {
        waiter *next = w->next;
        w->fn(w->user, v, v ? CR_OK : code, v ? NULL : msg);
        free(w);
        w = next;
    }

    /* Last touch of the entry and cache: once in_flight reaches 0, cache_free may proceed. */
    pthread_mutex_lock(&c->mu);
    assert(c->in_flight > 0);
    if (--c->in_flight == 0) pthread_cond_broadcast(&c->idle);
    pthread_mutex_unlock(&c->mu);
}

/* ---- the API ---- */

cache *cache_new(pool *p, const char *data_dir, size_t budget_bytes, char err[256]) {
    if (!p) {
        errmsg_set(err, "cache: no worker pool to load volumes on");
        return NULL;
    }
    cache *c = calloc(1, sizeof *c);
    if (!c) {
        errmsg_set(err, "cache: out of memory");
        return NULL;
    }
    int rc = pthread_mutex_init(&c->mu, NULL);
    if (rc == 0) {
        rc = pthread_cond_init(&c->idle, NULL);
        if (rc) pthread_mutex_destroy(&c->mu);
    }
    if (rc) {
        free(c);
        errmsg_set(err, "cache: mutex/condvar init: %s", strerror(rc));
        return NULL;
    }
    c->pool = p;
    c->budget = budget_bytes;
    c->max_phantom_n = CACHE_PHANTOM_MAX_N;
    for (size_t i = 0; i < sizeof builtin_ids / sizeof builtin_ids[0]; i++) {
        entry *e = entry_new(c, builtin_ids[i], builtin_ids[i]);
        if (!e || catalog_add(c, e) != 0) {
            errmsg_set(err, "cache: out of memory");
            cache_free(c);
            return NULL;
        }
    }
    if (data_dir && scan_dir(c, data_dir, err) != 0) {
        cache_free(c);
        return NULL;
    }
    if (data_dir) c->root = realpath(data_dir, NULL); /* NULL: nothing to cut */
    return c;
}

void cache_free(cache *c) {
    if (!c) return;
    pthread_mutex_lock(&c->mu);
    while (c->in_flight > 0) pthread_cond_wait(&c->idle, &c->mu);
    pthread_mutex_unlock(&c->mu);
    for (int i = 0; i < c->n; i++) {
        entry *e = c->ents[i];
        unloaded_free((unloaded){e->v, e->classes});
        for (waiter *w = e->wait_head; w;) { /* none once in_flight is 0; kept for safety */
            waiter *next = w->next;
            free(w);
            w = next;
        }
        free(e);
    }
    free(c->ents);
    free(c->root);
    pthread_cond_destroy(&c->idle);
    pthread_mutex_destroy(&c->mu);
    free(c);
}

int cache_acquire(cache *c, const char *id, const vol **out, cache_ready_fn fn, void *user,
                  cr_code *code, char err[256]) {
    cr_code code_local;
    if (!code) code = &code_local;
    *code = CR_OK;
    if (out) *out = NULL;
    if (!c || !id || !out) {
        *code = CR_EINVAL;
        errmsg_set(err, "cache_acquire: bad arguments");
        return -1;
    }
    /* Allocated before locking, so the lock is never held across malloc for nothing. */
    waiter *w = NULL;
    if (fn) {
        w = malloc(sizeof *w);
        if (!w) {
            *code = CR_ENOMEM;
            errmsg_set(err, "volume '%.100s': out of memory", id);
            return -1;
        }
        w->fn = fn;
        w->user = user;
        w->next = NULL;
    }

    victims vs;
    victims_init(&vs);
    pthread_mutex_lock(&c->mu);
    int not_found = 0;
    entry *e = lookup(c, id, 1, err, &not_found);
    if (!e) {
        pthread_mutex_unlock(&c->mu);
        free(w);
        *code = not_found ? CR_ENOENT : CR_ENOMEM;
        return -1;
    }
    if (e->state == ST_LOADED) {
        if (e->refs == INT_MAX) {
            pthread_mutex_unlock(&c->mu);
            free(w);
            *code = CR_EBUSY;
            errmsg_set(err, "volume '%.100s': too many references", e->id);
            return -1;
        }
        e->refs++;
        e->used = ++c->clock;
        c->hits++;
        *out = e->v;
        pthread_mutex_unlock(&c->mu);
        free(w);
        return 1;
    }
    if (e->state == ST_NONE) {
        /* The budget holds for volumes in use too: the load reserves its size first (evicting
         * what nobody uses), or is refused. */
        size_t need = estimate(c, e);
        cr_code rc = make_room(c, e->id, need, &vs, err);
        /* Submitted under our lock: the job's done needs that lock, so it cannot publish
         * before the entry is fully marked loading. The pool never calls us with its own lock
         * held, so the order cache -> pool cannot deadlock. Loads may run long: heavy. */
        if (rc == CR_OK &&
            (c->in_flight == INT_MAX ||
             pool_submit_flags(c->pool, &e->job, 1, load_task, load_done, e, POOL_HEAVY) != 0)) {
            rc = CR_EBUSY;
            errmsg_set(err, "volume '%.100s': server busy, cannot queue the load (try again)",
                       e->id);
        }
        if (rc != CR_OK) {
            pthread_mutex_unlock(&c->mu);
            victims_free(&vs);
            free(w);
            *code = rc;
            return -1;
        }
        e->state = ST_LOADING;
        e->est_bytes = need;
        c->reserved += need;
        c->in_flight++;
        c->loads++;
    }
    if (w) {
        if (e->wait_tail)
            e->wait_tail->next = w;
        else
            e->wait_head = w;
        e->wait_tail = w;
    }
    c->misses++;
    pthread_mutex_unlock(&c->mu);
    victims_free(&vs);
    return 0;
}

void cache_release(cache *c, const vol *v) {
    if (!c || !v) return;
    victims vs;
    victims_init(&vs);
    pthread_mutex_lock(&c->mu);
    for (int i = 0; i < c->n; i++) {
        entry *e = c->ents[i];
        if (e->state != ST_LOADED || e->v != v) continue;
        if (e->refs > 0) e->refs--; /* a release too many is ignored (cache.h) */
        e->used = ++c->clock;
        if (e->refs == 0) evict_over_budget(c, &vs);
        break;
    }
    pthread_mutex_unlock(&c->mu);
    victims_free(&vs);
}

/* Under c->mu: the loaded entry holding v, or NULL. */
static entry *entry_of(cache *c, const vol *v) {
    for (int i = 0; i < c->n; i++)
        if (c->ents[i]->state == ST_LOADED && c->ents[i]->v == v) return c->ents[i];
    return NULL;
}

/* Under c->mu: e's bytes, and the cache's, change by + added - freed. */
static void account(cache *c, entry *e, size_t added, size_t freed) {
    e->bytes += added;
    c->bytes += added;
    if (freed > e->bytes) freed = e->bytes; /* cannot happen: each table was counted */
    e->bytes -= freed;
    c->bytes -= freed;
}

cls_table *cache_classes(cache *c, const vol *v, const mat_set *ms, char err[256]) {
    if (!c || !v) return NULL;
    pthread_mutex_lock(&c->mu);
    entry *e = entry_of(c, v);
    cls_set *set = e ? e->classes : NULL;
    pthread_mutex_unlock(&c->mu);
    if (!set) return NULL;
    /* The caller holds a reference to v: the entry, and its set, stay loaded meanwhile. */
    size_t added, freed;
    cls_table *t = cls_set_acquire(set, ms, &added, &freed, err);
    victims vs;
    victims_init(&vs);
    pthread_mutex_lock(&c->mu);
    if ((e = entry_of(c, v)) != NULL) {
        account(c, e, added, freed);
        evict_over_budget(c, &vs); /* other volumes; this one is in use */
    }
    pthread_mutex_unlock(&c->mu);
    victims_free(&vs);
    return t;
}

void cache_classes_release(cache *c, const vol *v, cls_table *t) {
    if (!c || !v || !t) return;
    pthread_mutex_lock(&c->mu);
    entry *e = entry_of(c, v);
    cls_set *set = e ? e->classes : NULL;
    pthread_mutex_unlock(&c->mu);
    if (!set) return;
    size_t freed = cls_set_release(set, t, CACHE_CLASSES_KEEP);
    pthread_mutex_lock(&c->mu);
    if ((e = entry_of(c, v)) != NULL) account(c, e, 0, freed);
    pthread_mutex_unlock(&c->mu);
}

cr_code cache_evict(cache *c, const char *id, char err[256]) {
    if (!c || !id) {
        errmsg_set(err, "cache_evict: bad arguments");
        return CR_EINVAL;
    }
    int nf;
    pthread_mutex_lock(&c->mu);
    entry *e = lookup(c, id, 0, err, &nf);
    if (!e) {
        pthread_mutex_unlock(&c->mu);
        return CR_ENOENT;
    }
    if (e->state != ST_LOADED) {
        errmsg_set(err, "volume '%.100s': not loaded%s", e->id,
                   e->state == ST_LOADING ? " (loading)" : "");
        pthread_mutex_unlock(&c->mu);
        return CR_ENOENT;
    }
    if (e->refs > 0) {
        errmsg_set(err, "volume '%.100s': in use (%d references)", e->id, e->refs);
        pthread_mutex_unlock(&c->mu);
        return CR_EINUSE;
    }
    unloaded u = unload(c, e);
    pthread_mutex_unlock(&c->mu);
    unloaded_free(u);
    return CR_OK;
}

/* Under c->mu. */
static void fill_info(const cache *c, const entry *e, cache_info *out) {
    memset(out, 0, sizeof *out);
    snprintf(out->id, sizeof out->id, "%s", e->id);
    /* A file is shown by its name inside the data directory, never by its path. */
    size_t rl = c->root ? strlen(c->root) : 0;
    const char *src = e->source;
    if (rl && !strncmp(src, c->root, rl) && src[rl] == '/') src += rl + 1;
    snprintf(out->source, sizeof out->source, "%s", src);
    out->loaded = e->state == ST_LOADED;
    out->loading = e->state == ST_LOADING;
    out->refs = e->refs;
    out->sx = out->sy = out->sz = NAN;
    out->vmin = out->vmax = NAN;
    out->load_ms = e->load_ms;
    snprintf(out->error, sizeof out->error, "%s", e->error);
    out->need_bytes = e->known_bytes ? e->known_bytes : estimate((cache *)c, e);
    if (e->state == ST_LOADED) {
        const vol *v = e->v;
        out->nx = v->nx;
        out->ny = v->ny;
        out->nz = v->nz;
        out->sx = v->sx;
        out->sy = v->sy;
        out->sz = v->sz;
        out->type = vol_type_name(v->type);
        out->vmin = v->vmin;
        out->vmax = v->vmax;
        out->bytes = e->bytes;
        proto_volume_place_of(&out->place, v);
    }
    out->load_done = atomic_load(&e->progress.done);
    out->load_total = atomic_load(&e->progress.total);
    out->load_scanned = atomic_load(&e->progress.fin_done);
    out->load_scan_total = atomic_load(&e->progress.fin_total);
}

/* Under nothing: only before serving. A path inside the data directory, as scan_dir checks. */
int cache_add_entry(cache *c, const char *data_dir, const char *id, const char *path,
                    const vol_raw_desc *raw, const double spacing[3], char err[256]) {
    if (!c || !id || !path) {
        errmsg_set(err, "cache_add_entry: bad arguments");
        return -1;
    }
    if (!cache_safe_name(id) || strlen(id) >= CACHE_ID_MAX ||
        !strncmp(id, PH_PREFIX, strlen(PH_PREFIX))) {
        errmsg_set(err,
                   "volume entry '%.100s': id must be 1..%d of [A-Za-z0-9._-], not starting "
                   "with '.'",
                   id, CACHE_ID_MAX - 1);
        return -1;
    }
    if (!data_dir) {
        errmsg_set(err, "volume entry '%.100s': no data directory to find %.100s in", id, path);
        return -1;
    }
    char *root = realpath(data_dir, NULL);
    if (!root) {
        errmsg_set(err, "cache: data directory %.200s: %s", data_dir, strerror(errno));
        return -1;
    }
    char full[PATH_MAX], dir[PATH_MAX];
    int pn = snprintf(full, sizeof full, "%s/%s", root, path);
    /* "DIR#series=ID" (the config's "series"): the directory is what must lie inside. */
    const char *series = NULL;
    if (pn > 0 && (size_t)pn < sizeof full && vol_spec_series(full, dir, sizeof dir, &series))
        memcpy(full, dir, strlen(dir) + 1);
    char *real = pn > 0 && (size_t)pn < sizeof full ? realpath(full, NULL) : NULL;
    if (real && series) {
        size_t rl = strlen(real), sl = strlen(series);
        char *with = rl + sl + 9 < SOURCE_MAX ? malloc(rl + sl + 9) : NULL;
        if (with) snprintf(with, rl + sl + 9, "%s#series=%s", real, series);
        free(real);
        real = with;
        if (!real) errno = ENAMETOOLONG;
    }
    int rc = -1;
    struct stat st;
    if (path[0] == '/')
        errmsg_set(err, "volume entry '%.100s': path %.100s must be relative to the data directory",
                   id, path);
    else if (!real)
        errmsg_set(err, "volume entry '%.100s': %.100s in %.100s: %s", id, path, data_dir,
                   strerror(errno));
    else if (!sio_under(root, real))
        errmsg_set(err, "volume entry '%.100s': %.100s lies outside the data directory %.100s", id,
                   path, data_dir);
    else if (strlen(real) >= SOURCE_MAX || stat(series ? full : real, &st) != 0 ||
             !(S_ISREG(st.st_mode) || S_ISDIR(st.st_mode)))
        errmsg_set(err, "volume entry '%.100s': %.100s is not a file or directory", id, path);
    else if (series && !S_ISDIR(st.st_mode))
        errmsg_set(err,
                   "volume entry '%.100s': %.100s: a series is named, but this is no directory", id,
                   path);
    else if (!raw && !vol_load_supported(real))
        errmsg_set(err,
                   "volume entry '%.100s': %.100s: unknown format (give \"format\": \"raw\" "
                   "with dims and type for a headerless file)",
                   id, path);
    else
        rc = 0;
    if (rc == 0) {
        pthread_mutex_lock(&c->mu);
        entry *e = find_id(c, id);
        if (e && e->state != ST_NONE) {
            errmsg_set(err, "volume entry '%.100s': already loaded", id);
            rc = -1;
        } else if (!e) {
            e = entry_new(c, id, real);
            if (!e || catalog_add(c, e) != 0) {
                errmsg_set(err, "volume entry '%.100s': out of memory", id);
                e = NULL;
                rc = -1;
            }
        }
        if (e) { /* a scanned file of the same id takes the entry's description */
            snprintf(e->source, sizeof e->source, "%s", real);
            e->has_raw = raw != NULL;
            if (raw) e->raw = *raw;
            for (int a = 0; a < 3; a++) e->spacing[a] = spacing ? spacing[a] : 0;
        }
        pthread_mutex_unlock(&c->mu);
    }
    free(real);
    free(root);
    return rc;
}

int cache_entry_resample(cache *c, const char *id, int on, char err[256]) {
    if (!c || !id) {
        errmsg_set(err, "cache_entry_resample: bad arguments");
        return -1;
    }
    pthread_mutex_lock(&c->mu);
    entry *e = find_id(c, id);
    if (e) e->resample = on != 0;
    pthread_mutex_unlock(&c->mu);
    if (!e) errmsg_set(err, "volume entry '%.100s': no such entry", id);
    return e ? 0 : -1;
}

int cache_list(cache *c, cache_info *out, int max) {
    if (!c) return 0;
    pthread_mutex_lock(&c->mu);
    int n = c->n;
    for (int i = 0; out && i < n && i < max; i++) fill_info(c, c->ents[i], &out[i]);
    pthread_mutex_unlock(&c->mu);
    return n;
}

int cache_get(cache *c, const char *id, cache_info *out) {
    if (!c || !id || !out) return -1;
    char err[256];
    int nf;
    pthread_mutex_lock(&c->mu);
    entry *e = lookup(c, id, 0, err, &nf);
    if (e) fill_info(c, e, out);
    pthread_mutex_unlock(&c->mu);
    return e ? 0 : -1;
}

int cache_entry_spec(cache *c, const char *id, char *out, size_t n, char err[256]) {
    if (!c || !id || !out || n == 0) {
        errmsg_set(err, "cache_entry_spec: bad arguments");
        return -1;
    }
    int nf, rc = -1;
    pthread_mutex_lock(&c->mu);
    entry *e = lookup(c, id, 0, err, &nf);
    if (e && (e->has_raw || e->resample || e->spacing[0] > 0 || e->spacing[1] > 0 ||
              e->spacing[2] > 0)) {
        errmsg_set(
            err, "volume '%.100s': its catalog entry sets how to read it, which a spec cannot say",
            id);
    } else if (e && strlen(e->source) >= n) {
        errmsg_set(err, "volume '%.100s': its source is longer than %zu bytes", id, n - 1);
    } else if (e) {
        memcpy(out, e->source, strlen(e->source) + 1);
        rc = 0;
    }
    pthread_mutex_unlock(&c->mu);
    return rc;
}

void cache_get_stats(cache *c, cache_stats *s) {
    if (!s) return;
    memset(s, 0, sizeof *s);
    if (!c) return;
    pthread_mutex_lock(&c->mu);
    s->hits = c->hits;
    s->misses = c->misses;
    s->loads = c->loads;
    s->load_failures = c->load_failures;
    s->evictions = c->evictions;
    s->bytes = c->bytes;
    s->budget = c->budget;
    for (int i = 0; i < c->n; i++) s->entries_loaded += c->ents[i]->state == ST_LOADED;
    pthread_mutex_unlock(&c->mu);
}

void cache_set_max_phantom_n(cache *c, int n) {
    pthread_mutex_lock(&c->mu);
    c->max_phantom_n = n < 2 ? 2 : n > 1024 ? 1024 : n;
    pthread_mutex_unlock(&c->mu);
}
