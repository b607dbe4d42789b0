/* reply.c - the JSON bodies of cohray-server's replies, cohray-render's batch result lines, and
 * base64 (see reply.h).
 *
 * Built with cJSON like stats.c: it escapes the strings (error messages quote user input, ids
 * come from file names) and writes non-finite numbers as null. */
#include "reply.h"
#include "encode.h"

#include <cjson/cJSON.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* cJSON's text copied into our own malloc, so "free() it" holds whatever allocator cJSON was
 * given (cJSON_InitHooks). Deletes root. */
static char *finish(cJSON *root, int bad) {
    char *txt = (!bad && root) ? cJSON_PrintUnformatted(root) : NULL;
    cJSON_Delete(root);
    char *out = txt ? strdup(txt) : NULL;
    cJSON_free(txt);
    return out;
}

/* The cJSON_Add* calls return NULL on failure; one flag collects them all. */
static void add_num(cJSON *o, const char *k, double v, int *bad) {
    if (!cJSON_AddNumberToObject(o, k, v)) *bad = 1;
}
static void add_str(cJSON *o, const char *k, const char *v, int *bad) {
    if (!(v ? cJSON_AddStringToObject(o, k, v) : cJSON_AddNullToObject(o, k))) *bad = 1;
}
static void add_bool(cJSON *o, const char *k, int v, int *bad) {
    if (!cJSON_AddBoolToObject(o, k, v ? 1 : 0)) *bad = 1;
}
static void add_null(cJSON *o, const char *k, int *bad) {
    if (!cJSON_AddNullToObject(o, k)) *bad = 1;
}
/* The render's stats (JSON text from proto_stats_json, or NULL: null) under "stats". */
static void add_stats(cJSON *o, const char *stats_json, int *bad) {
    cJSON *st = stats_json ? cJSON_Parse(stats_json) : NULL;
    if (!st) st = cJSON_CreateNull();
    if (!st || !cJSON_AddItemToObject(o, "stats", st)) {
        cJSON_Delete(st);
        *bad = 1;
    }
}
static void add_triple(cJSON *o, const char *k, double a, double b, double c, int n, int *bad) {
    double v[3] = {a, b, c};
    cJSON *arr = cJSON_CreateDoubleArray(v, n);
    if (!arr || !cJSON_AddItemToObject(o, k, arr)) {
        cJSON_Delete(arr);
        *bad = 1;
    }
}

char *proto_error_json(const char *msg, const char *field) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;
    add_str(root, "error", msg ? msg : "error", &bad);
    add_str(root, "field", field ? field : "", &bad);
    return finish(root, bad);
}

char *proto_batch_result_json(long line, const char *output, int volume_cached,
                              const char *stats_json, const char *error, const char *field) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;
    add_num(root, "line", (double)line, &bad);
    add_str(root, "output", output && *output ? output : NULL, &bad);
    if (error) {
        add_str(root, "error", error, &bad);
        add_str(root, "field", field ? field : "", &bad);
        return finish(root, bad);
    }
    add_bool(root, "volume_cached", volume_cached, &bad);
    add_stats(root, stats_json, &bad);
    return finish(root, bad);
}

/* scan_total < 0: no scan figures (a render's in_flight entry): the fraction is of the read. */
static void add_load_progress(cJSON *o, double done, double total, double scanned,
                              double scan_total, int *bad) {
    cJSON *p = cJSON_AddObjectToObject(o, "load_progress");
    if (!p) {
        *bad = 1;
        return;
    }
    add_num(p, "bytes_read", done, bad);
    add_num(p, "bytes_total", total, bad);
    double all = total, got = done;
    if (scan_total >= 0) {
        add_num(p, "bytes_scanned", scanned, bad);
        add_num(p, "scan_total", scan_total, bad);
        add_str(p, "stage",
                scan_total > 0 && scanned >= scan_total ? "done"
                : scan_total > 0 && done >= total       ? "scanning"
                                                        : "reading",
                bad);
        /* The scan's share counts once it is known; before, the read is all there is. */
        if (scan_total > 0) all += scan_total, got += scanned;
    }
    if (all > 0)
        add_num(p, "fraction", got >= all ? 1.0 : (double)(long)(got / all * 1e4) / 1e4, bad);
    else
        add_null(p, "fraction", bad);
}

static cJSON *volume_obj(const proto_volume_info *v, int *bad) {
    cJSON *o = cJSON_CreateObject();
    if (!o) {
        *bad = 1;
        return NULL;
    }
    add_str(o, "id", v->id ? v->id : "", bad);
    add_str(o, "source", v->source, bad);
    add_bool(o, "loaded", v->loaded, bad);
    add_bool(o, "loading", v->loading, bad);
    add_num(o, "refs", v->refs, bad);
    if (v->loaded) {
        add_triple(o, "dims", v->nx, v->ny, v->nz, 3, bad);
        add_triple(o, "spacing", v->sx, v->sy, v->sz, 3, bad);
        add_str(o, "type", v->type, bad);
        add_triple(o, "range", v->vmin, v->vmax, 0, 2, bad);
        add_num(o, "bytes", v->bytes, bad);
        add_num(o, "load_ms", v->load_ms, bad);
        proto_place_json(o, v->place, bad);
    } else {
        /* README: "dims and the rest are null until loaded". */
        static const char *const keys[] = {"dims", "spacing", "type", "range", "bytes", "load_ms"};
        for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++) add_null(o, keys[i], bad);
        proto_place_json(o, NULL, bad);
    }
    add_load_progress(o, v->load_done, v->load_total, v->load_scanned, v->load_scan_total, bad);
    return o;
}

char *proto_volume_json(const proto_volume_info *v) {
    int bad = 0;
    cJSON *root = volume_obj(v, &bad);
    return finish(root, bad);
}

char *proto_volumes_json(const proto_volume_info *v, int n) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;
    cJSON *arr = cJSON_AddArrayToObject(root, "volumes");
    if (!arr) bad = 1;
    for (int i = 0; arr && i < n; i++) {
        cJSON *o = volume_obj(&v[i], &bad);
        if (o && !cJSON_AddItemToArray(arr, o)) {
            cJSON_Delete(o);
            bad = 1;
        }
    }
    return finish(root, bad);
}

char *proto_health_json(double uptime_s, int threads, int jobs) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;
    add_str(root, "status", "ok", &bad);
    add_num(root, "uptime_s", uptime_s, &bad);
    add_num(root, "threads", threads, &bad);
    add_num(root, "jobs", jobs, &bad);
    return finish(root, bad);
}

/* width*height floats as base64 of little-endian float32, or NULL when out of memory. */
static char *depth_b64(const float *depth, int width, int height) {
    size_t n = (size_t)(width > 0 ? width : 0) * (size_t)(height > 0 ? height : 0);
    unsigned char *le = malloc(n ? 4 * n : 1);
    if (!le) return NULL;
    enc_f32_to_le(le, depth, n);
    char *b = proto_base64(le, 4 * n, NULL);
    free(le);
    return b;
}

char *proto_render_json(const char *b64, const char *format, int width, int height,
                        const float *depth, const char *stats_json) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;
    add_str(root, "image", b64 ? b64 : "", &bad);
    add_str(root, "format", format, &bad);
    add_num(root, "width", width, &bad);
    add_num(root, "height", height, &bad);
    if (depth) {
        char *d = depth_b64(depth, width, height);
        if (d)
            add_str(root, "depth", d, &bad);
        else
            bad = 1;
        free(d);
    }
    add_stats(root, stats_json, &bad);
    return finish(root, bad);
}

char *proto_in_flight_json(const proto_render_progress *p, int n) {
    int bad = 0;
    cJSON *root = cJSON_CreateArray();
    if (!root) return NULL;
    for (int i = 0; i < n && !bad; i++) {
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddItemToArray(root, o)) {
            cJSON_Delete(o);
            bad = 1;
            break;
        }
        add_num(o, "id", (double)p[i].id, &bad);
        add_str(o, "volume", p[i].volume, &bad);
        add_num(o, "width", p[i].width, &bad);
        add_num(o, "height", p[i].height, &bad);
        add_str(o, "state", p[i].loading ? "loading" : "rendering", &bad);
        add_num(o, "tiles_done", p[i].tiles_done, &bad);
        add_num(o, "tiles_total", p[i].tiles_total, &bad);
        add_num(o, "progress",
                p[i].tiles_total > 0 ? (double)p[i].tiles_done / p[i].tiles_total : 0, &bad);
        add_num(o, "elapsed_ms", (double)(long long)(p[i].elapsed_ms * 1000 + 0.5) / 1000, &bad);
        if (p[i].loading) add_load_progress(o, p[i].load_done, p[i].load_total, 0, -1, &bad);
    }
    return finish(root, bad);
}

char *proto_histogram_json(const char *id, const char *type, double lo, double hi,
                           const uint64_t *counts, int bins) {
    int bad = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) return NULL;
    add_str(root, "id", id ? id : "", &bad);
    add_str(root, "type", type, &bad);
    add_num(root, "lo", lo, &bad);
    add_num(root, "hi", hi, &bad);
    add_num(root, "bins", bins, &bad);
    cJSON *arr = cJSON_CreateArray();
    uint64_t total = 0;
    for (int i = 0; arr && i < bins; i++) {
        cJSON *n = cJSON_CreateNumber((double)counts[i]); /* exact below 2^53 */
        if (!n || !cJSON_AddItemToArray(arr, n)) {
            cJSON_Delete(n);
            bad = 1;
            break;
        }
        total += counts[i];
    }
    add_num(root, "samples", (double)total, &bad);
    if (!arr || !cJSON_AddItemToObject(root, "counts", arr)) {
        cJSON_Delete(arr);
        bad = 1;
    }
    return finish(root, bad);
}

char *proto_base64(const unsigned char *data, size_t len, size_t *out_len) {
    static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    if (len > (SIZE_MAX - 1) / 4 * 3 - 3) return NULL; /* the output size would overflow */
    size_t n = (len + 2) / 3 * 4;
    char *out = malloc(n + 1);
    if (!out) return NULL;
    size_t i = 0, o = 0;
    for (; i + 3 <= len; i += 3) {
        uint32_t v = (uint32_t)data[i] << 16 | (uint32_t)data[i + 1] << 8 | data[i + 2];
        out[o++] = tab[v >> 18];
        out[o++] = tab[(v >> 12) & 63];
        out[o++] = tab[(v >> 6) & 63];
        out[o++] = tab[v & 63];
    }
    if (len - i == 1) {
        uint32_t v = (uint32_t)data[i] << 16;
        out[o++] = tab[v >> 18];
        out[o++] = tab[(v >> 12) & 63];
        out[o++] = '=';
        out[o++] = '=';
    } else if (len - i == 2) {
        uint32_t v = (uint32_t)data[i] << 16 | (uint32_t)data[i + 1] << 8;
        out[o++] = tab[v >> 18];
        out[o++] = tab[(v >> 12) & 63];
        out[o++] = tab[(v >> 6) & 63];
        out[o++] = '=';
    }
    out[o] = '\0';
    if (out_len) *out_len = o;
    return out;
}
