/* cache.h - the shared volume cache and the catalog of what can be loaded.
 *
 * The catalog maps ids to sources: the built-in phantoms ("phantom:tangent", "phantom:nested",
 * "phantom:ml", each at its default size, and any "phantom:NAME:N" asked for) and every file a
 * loader supports (core/load.h) in the data directory, under its name without the extension
 * ("ct-head" for data/ct-head.nhdr). Nothing outside the data directory is ever opened: ids
 * are names, not paths.
 *
 * The cache holds loaded volumes by id, reference-counted. cache_acquire() on a loaded volume
 * takes a reference at once; on one not loaded it starts the one load (a task on the pool, never
 * on the caller's thread) and every other acquire of that id while it runs waits for the same
 * load: the callback of each waiter runs once, on the loading worker, with the volume (and a
 * reference) or with the load's error. A failed load is not cached: the next acquire tries
 * again. The memory budget holds for volumes in use too: a load reserves its size before it
 * starts (exact for phantoms, the bytes on disk for files, the measured size once loaded), and
 * is refused when that cannot fit next to the volumes in use and the loads in flight (evicting
 * unreferenced volumes, least recently used first, makes room; one with references is never
 * evicted). All functions are thread-safe. Users see no server paths: a file's source is its
 * name inside the data directory, and load errors have the directory cut (the full message
 * goes to stderr).
 *
 * Ids: a file's id is its name without the last extension; names other than [A-Za-z0-9._-],
 * hidden files, non-regular files and files whose real path (symlinks resolved, at
 * cache_new) lies outside the data directory are not listed; when two files give one id the
 * first in strcmp order wins. A directory of DICOM files holding several series is listed as
 * one entry per series, "DIR-NUMBER-description" (lower case, [a-z0-9-]; "DIR-series-K"
 * without number and description), each loading its series by UID ("DIR#series=UID"). Phantom specs
 * are canonical: "phantom:ml:064" and "phantom:ml:64" are one entry "phantom:ml:64",
 * "phantom:ml:128" is "phantom:ml"; a size above CACHE_PHANTOM_MAX_N is refused. The catalog of
 * files is read once, at cache_new. */
#ifndef COHRAY_CACHE_H
#define COHRAY_CACHE_H

#include <stddef.h>
#include <stdint.h>

#include "../core/classes.h"
#include "../core/load.h"
#include "../core/volume.h"
#include "errcode.h"
#include "../proto/place.h"
#include "pool.h"

#define CACHE_ID_MAX 128
/* Largest phantom a request may ask for (n^3 samples: 512 MB of f32 for "phantom:ml:512"). */
#define CACHE_PHANTOM_MAX_N 512 /* default; see cache_set_max_phantom_n */

typedef struct cache cache;

/* The bytes a loaded volume holds (samples, the brick min/max grid, the histogram, the struct
 * with its placement and warnings; the cell classes frames build are counted as they come,
 * cache_classes): what the budget counts (cohray-render's batch bounds its kept volumes the same
 * way). Saturates at SIZE_MAX. Thread-safe (reads v only). */
size_t vol_footprint(const vol *v);

/* Called once per acquire that did not complete at once: v is the volume with a reference the
 * caller now holds (release it with cache_release), or NULL and err says why. */
typedef void (*cache_ready_fn)(void *user, const vol *v, cr_code code, const char *err);

/* data_dir may be NULL (phantoms only). budget_bytes: memory for samples, bricks, histograms
 * and cell classes of the volumes kept and being loaded (SIZE_MAX: no limit). Cell classes made
 * for frames in flight may take a volume in use past it. The pool runs the loads (each a
 * one-task POOL_HEAVY job: it counts toward the pool's max_jobs). Returns NULL with err.
 * cache_free waits for loads in flight, then frees every volume. Shutdown order: no acquire
 * after pool_free (the pool is gone); freeing the pool first is fine (queued loads are then
 * cancelled and their waiters get an error). */
cache *cache_new(pool *p, const char *data_dir, size_t budget_bytes, char err[256]);
/* The largest N a dynamic "phantom:NAME:N" id may ask for (default CACHE_PHANTOM_MAX_N; clamped
 * to the generator's 2..1024). Call before serving. */
void cache_set_max_phantom_n(cache *c, int n);
void cache_free(cache *c); /* no acquire may be pending; NULL safe */

/* Returns: 1 = loaded, *out set, reference taken (fn is not called); 0 = loading, fn will be
 * called (with CR_OK and the volume, or a code and the error: CR_EIO the load failed, CR_EBUSY
 * or CR_ETOOBIG its measured size does not fit, CR_ESHUTDOWN the pool dropped it); -1 = refused,
 * err filled and *code: CR_ENOENT for every id the catalog does not hold and cannot add (also a
 * malformed or too large phantom spec), CR_ETOOBIG a volume larger than the whole budget,
 * CR_EBUSY the budget or the pool is full now (try again), CR_ENOMEM, CR_EINVAL bad arguments.
 * fn may be NULL: a prefetch, which starts the load (return 0) but takes no reference and is
 * told nothing.
 * Stats: hits count acquires that returned 1, misses those that returned 0 (the volume was not
 * ready: they started a load or joined one in flight), loads the loads started; so
 * misses - loads acquires were spared a load by sharing another's. A refused acquire counts in
 * none of them. */
int cache_acquire(cache *c, const char *id, const vol **out, cache_ready_fn fn, void *user,
                  cr_code *code, char err[256]);
void cache_release(cache *c, const vol *v); /* v from acquire or a callback; NULL safe */

/* The cell classes (core/classes.h) of loaded volume v under ms's boundaries, shared by every
 * frame that asks for the same ones: a reference the caller gives back with
 * cache_classes_release(), while it still holds its reference to v. Their memory counts in
 * v's bytes and the budget; unused sets beyond CACHE_CLASSES_KEEP per volume are dropped at
 * release, the rest go with the volume. NULL (err filled when out of memory) when v is not in
 * the cache or no table can be had: the frame then builds its own. */
#define CACHE_CLASSES_KEEP 4
cls_table *cache_classes(cache *c, const vol *v, const mat_set *ms, char err[256]);
void cache_classes_release(cache *c, const vol *v, cls_table *t); /* t may be NULL */

/* Evicts a volume now. Returns CR_OK, CR_ENOENT if unknown or not loaded, CR_EINUSE if in use
 * (err filled). */
cr_code cache_evict(cache *c, const char *id, char err[256]);

typedef struct cache_info {
    char id[CACHE_ID_MAX];
    char source[512];    /* the spec, or the file's name inside the data directory (no path) */
    int loaded, loading; /* state now */
    int refs;
    /* Known once loaded (zero/NaN before): */
    int nx, ny, nz;
    double sx, sy, sz;
    const char *type; /* vol_type_name, or NULL */
    double vmin, vmax;
    size_t bytes;      /* samples, bricks, histogram and the cell classes kept */
    double load_ms;    /* how long the last load took (also a failed one; NaN: none yet) */
    char error[256];   /* why the last load failed, "" if it did not */
    size_t need_bytes; /* what a load takes in the budget: measured, or estimated before one */
    /* Bytes of sample data the load in flight (or the last one) has read, of how many (0:
     * not known yet; phantoms, generated rather than read, report none). */
    uint64_t load_done, load_total;
    /* Sample bytes the finishing scan (range, bricks, histogram) has covered, of how many. */
    uint64_t load_scanned, load_scan_total;
    proto_volume_place place; /* once loaded: its placement in the world and its warnings */
} cache_info;

/* The catalog with each entry's state: fills up to max entries, returns how many there are. */
int cache_list(cache *c, cache_info *out, int max);
/* One entry. Returns 0, or -1 if the id is unknown. */
int cache_get(cache *c, const char *id, cache_info *out);

/* 1 when s is a name the catalog may hold (an id, or a file name in the data directory):
 * letters, digits, '.', '_' and '-', not starting with '.'. Names this restrictive can never
 * be paths or need escaping. Thread-safe. */
int cache_safe_name(const char *s);

/* The spec entry `id` loads from, into out (n bytes): a file's path, a DICOM series as
 * "DIR#series=UID", a phantom's spec (vol_load takes each). Returns 0, or -1 with err: an unknown
 * id, or an entry whose configuration says how to read it (raw layout, spacing, resampling).
 * For cohray-render --data-dir, which names volumes as the server does. Thread-safe. */
int cache_entry_spec(cache *c, const char *id, char *out, size_t n, char err[256]);

/* Adds a catalog entry from the configuration (before serving, on the thread that made the
 * cache): `path` is relative to data_dir and must resolve (symlinks and ".." followed) to a
 * file or directory inside it; "DIR#series=ID" names one series of a DICOM directory. raw (may be
 * NULL) describes a headerless file; spacing (may be NULL; all three 0 = the source's own) replaces
 * the source's spacing. An entry of the same id found by the scan takes this description (it must
 * not be loaded yet). Returns 0, or -1 with err naming the entry. */
int cache_add_entry(cache *c, const char *data_dir, const char *id, const char *path,
                    const vol_raw_desc *raw, const double spacing[3], char err[256]);

/* The entry's loads resample a DICOM series too irregular for one grid (on), or refuse it (off,
 * the default). Before serving, like cache_add_entry. Returns 0, or -1 if id is unknown. */
int cache_entry_resample(cache *c, const char *id, int on, char err[256]);

typedef struct cache_stats {
    /* hits, misses, loads: see cache_acquire. bytes: of the volumes loaded now. */
    uint64_t hits, misses, loads, load_failures, evictions;
    size_t bytes, budget;
    int entries_loaded;
} cache_stats;
void cache_get_stats(cache *c, cache_stats *s);

#endif
