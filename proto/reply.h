/* reply.h - the JSON bodies of cohray-server's replies (other than the stats), cohray-render's
 * batch result lines, and base64.
 *
 * server/http builds every JSON body through these functions: cJSON lives only in proto/, and
 * proto knows nothing of the server's structs (dependencies point server -> proto -> core), so
 * the server copies what it reports into the plain structs below first. Shapes are the ones in
 * README.md "HTTP API". Every function returns a malloc'd NUL-terminated string the caller
 * frees with free(), or NULL when out of memory. Thread-safe; no globals. */
#ifndef COHRAY_REPLY_H
#define COHRAY_REPLY_H

#include <stddef.h>
#include <stdint.h>

#include "place.h"

/* `{"error": msg, "field": field}`; field NULL or "" is written as "" (the request as a whole
 * is at fault, or the route). */
char *proto_error_json(const char *msg, const char *field);

/* One result line of a cohray-render batch (README "Batch mode"), for the request on input line
 * `line` (counted from 1) with its output file (NULL or "": written as null). A rendered one:
 *   {"line": N, "output": FILE, "volume_cached": bool, "stats": {...}}
 * with stats_json the text proto_stats_json() made (embedded as an object; null if it does not
 * parse) and volume_cached true when the volume was already loaded by an earlier line. A failed
 * one, when error is not NULL:
 *   {"line": N, "output": FILE, "error": msg, "field": field}
 * with field as the request parser named it ("request.width", "output"; NULL or "": ""). */
char *proto_batch_result_json(long line, const char *output, int volume_cached,
                              const char *stats_json, const char *error, const char *field);

/* One catalog entry, as GET /api/volumes reports it. The fields from nx on are only meaningful
 * when loaded is nonzero; they are written as null otherwise. */
typedef struct proto_volume_info {
    const char *id;     /* not NULL */
    const char *source; /* NULL: null */
    int loaded, loading, refs;
    int nx, ny, nz;
    double sx, sy, sz;
    const char *type; /* "u8", ...; NULL: null */
    double vmin, vmax;
    double bytes; /* samples + bricks */
    double load_ms;
    /* Sample bytes the load in flight (or the last one) has read, of how many (0: unknown). */
    double load_done, load_total;
    /* Sample bytes the finishing scan has covered, of how many (0: not begun). */
    double load_scanned, load_scan_total;
    /* Loaded: its placement and warnings (place.h); NULL: written as null. */
    const proto_volume_place *place;
} proto_volume_info;

/* `{"id": .., "source": .., "loaded": bool, "loading": bool, "refs": n, "dims": [nx,ny,nz],
 * "spacing": [sx,sy,sz], "type": .., "range": [min,max], "bytes": n, "load_ms": ms,
 * "orientation": {...}, "warnings": [...] (place.h),
 * "load_progress": {"bytes_read": n, "bytes_total": n, "bytes_scanned": n, "scan_total": n,
 * "stage": "reading" | "scanning" | "done", "fraction": 0..1 or null}}`: fraction is of the
 * whole load, each sample byte counted once read and once scanned. */
char *proto_volume_json(const proto_volume_info *v);
/* `{"volumes": [entry, ...]}`. */
char *proto_volumes_json(const proto_volume_info *v, int n);

/* `{"status": "ok", "uptime_s": .., "threads": .., "jobs": ..}` for GET /api/health. */
char *proto_health_json(double uptime_s, int threads, int jobs);

/* `{"image": b64, "format": format, "width": w, "height": h, "stats": {...}}` for a render
 * answered with response "json", and `"depth": b64` after "height" when depth is not NULL: the
 * width*height floats (rows from the top; NaN where a ray hit nothing) as little-endian float32,
 * in base64 like the image. stats_json is the text proto_stats_json() made; it is embedded as an
 * object (null if it does not parse). */
char *proto_render_json(const char *b64, const char *format, int width, int height,
                        const float *depth, const char *stats_json);

/* One render in flight, for GET /api/stats "in_flight". */
typedef struct proto_render_progress {
    unsigned long long id; /* the server's sequence number of the render */
    char volume[128];
    int width, height;
    int loading;                  /* 1: waiting for the volume; the tile counts are then 0 */
    double load_done, load_total; /* while loading: the volume's sample bytes read, of */
    int tiles_done, tiles_total;
    double elapsed_ms; /* since the request arrived */
} proto_render_progress;

/* `[{"id": n, "volume": .., "width": .., "height": .., "state": "loading" | "rendering",
 * "tiles_done": .., "tiles_total": .., "progress": 0..1, "elapsed_ms": ..}, ...]`, the
 * in_flight_json that proto_server_stats_json() takes; a loading entry also has
 * "load_progress" as in proto_volume_json. */
char *proto_in_flight_json(const proto_render_progress *p, int n);

/* `{"id": .., "type": .., "lo": vmin, "hi": vmax, "bins": n, "samples": total,
 * "counts": [n integers]}` for GET /api/volumes/{id}/histogram (core/histogram.h: bin i holds
 * lo + i*w <= value < lo + (i+1)*w, w = (hi - lo)/n, the last bin also hi). */
char *proto_histogram_json(const char *id, const char *type, double lo, double hi,
                           const uint64_t *counts, int bins);

/* Standard base64 (RFC 4648, with '=' padding, no line breaks) of len bytes. *out_len (may be
 * NULL) gets the length without the NUL. */
char *proto_base64(const unsigned char *data, size_t len, size_t *out_len);

#endif
