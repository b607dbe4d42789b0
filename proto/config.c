/* config.c - the server's configuration file and --listen (see config.h).
 *
 * The file is JSON, read with cJSON (kept inside proto/ like all JSON). It comes from the
 * operator, not the network, but a typo in it should still stop the server with a message that
 * says where, so the checks mirror the request parser's: control characters and "\u0000" are
 * rejected (cJSON would read them as whitespace or cut the string), trailing bytes too, unknown
 * and repeated keys are errors, and numbers are checked through valuedouble (finite, whole, in
 * range). Syntax errors report the line, which matters in a file and not in a request body.
 * Everything is parsed into a copy that replaces *c only when all of it is good. */
#include "config.h"
#include "text.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../core/errmsg.h"

#define CONFIG_MAX_BYTES (1 << 20) /* a config file is a few hundred bytes */

void proto_config_default(proto_config *c) {
    memset(c, 0, sizeof *c);
    snprintf(c->listen_host, sizeof c->listen_host, "127.0.0.1");
    c->listen_port = 8080;
    c->threads = 0;
    c->cache_mib = 1024;
    snprintf(c->data_dir, sizeof c->data_dir, "data");
    snprintf(c->web_dir, sizeof c->web_dir, "web");
    c->tile_rows = 8;
    c->max_body_bytes = (size_t)1 << 20;
    c->max_queue = 64;
    c->shutdown_timeout_s = 10;
    c->max_phantom_n = 512;
    snprintf(c->presets_dir, sizeof c->presets_dir, "config/presets");
    c->max_render_s = 60;
    c->frame_budget_mib = 0;
    c->request_timeout_s = 30;
    c->send_timeout_s = 60;
    c->max_connections = 1000;
    c->max_connections_per_ip = 64;
}

/* ---- --listen ------------------------------------------------------------------------------ */

int proto_config_listen_parse(const char *s, char host[64], int *port, char err[256]) {
    char show[48];
    if (!s || !s[0])
        return errmsg_set(err, "listen address is empty (want host:port, e.g. 127.0.0.1:8080)");
    proto_sanitize(show, s);

    const char *h = s, *he, *colon; /* host is [h, he); colon before the port */
    if (s[0] == '[') {
        h = s + 1;
        he = strchr(h, ']');
        if (!he) return errmsg_set(err, "listen address \"%s\": missing ']'", show);
        if (he == h) return errmsg_set(err, "listen address \"%s\": empty IPv6 address", show);
        for (const char *p = h; p < he; p++)
            if (!strchr("0123456789abcdefABCDEF:.", *p))
                return errmsg_set(err, "listen address \"%s\": not an IPv6 address in brackets",
                                  show);
        if (!memchr(h, ':', (size_t)(he - h)))
            return errmsg_set(err, "listen address \"%s\": brackets are for IPv6 addresses", show);
        colon = he + 1;
        if (*colon != ':')
            return errmsg_set(err, "listen address \"%s\": want [ipv6]:port, e.g. [::1]:8080",
                              show);
    } else {
        colon = strrchr(s, ':');
        if (!colon)
            return errmsg_set(err, "listen address \"%s\": missing :port (e.g. 127.0.0.1:8080)",
                              show);
        he = colon;
        if (memchr(s, ':', (size_t)(he - s)))
            return errmsg_set(
                err, "listen address \"%s\": an IPv6 address goes in brackets ([::1]:8080)", show);
        if (he == s)
            return errmsg_set(
                err,
                "listen address \"%s\": missing host (127.0.0.1:%s for this machine only, "
                "0.0.0.0:%s for every interface)",
                show, colon + 1, colon + 1);
        for (const char *p = s; p < he; p++)
            if (!strchr("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.-", *p))
                return errmsg_set(err, "listen address \"%s\": host must be a name or an address",
                                  show);
    }
    if ((size_t)(he - h) >= 64)
        return errmsg_set(err, "listen address \"%s\": host longer than 63 characters", show);

    const char *ps = colon + 1;
    size_t pl = strlen(ps);
    if (pl == 0) return errmsg_set(err, "listen address \"%s\": missing port after ':'", show);
    if (pl > 5 || strspn(ps, "0123456789") != pl)
        return errmsg_set(err, "listen address \"%s\": port must be a number in 0..65535", show);
    long p = strtol(ps, NULL, 10);
    if (p > 65535)
        return errmsg_set(err, "listen address \"%s\": port must be a number in 0..65535", show);

    memcpy(host, h, (size_t)(he - h));
    host[he - h] = '\0';
    *port = (int)p;
    return 0;
}

/* ---- the file ------------------------------------------------------------------------------ */

/* The line (from 1) that byte `off` is on. */
static int line_of(const char *s, size_t off) {
    int line = 1;
    for (size_t i = 0; i < off; i++) line += s[i] == '\n';
    return line;
}

/* Raw control characters (cJSON takes them for whitespace) and, in strings, the escape \u0000
 * (cJSON would cut the string there). The \u0000 scan runs on text cJSON accepted. */
static int scan_text(const char *path, const char *s, size_t len, int after_parse, char err[256]) {
    if (!after_parse) {
        for (size_t i = 0; i < len; i++) {
            unsigned char ch = (unsigned char)s[i];
            if (ch < 0x20 && ch != '\t' && ch != '\n' && ch != '\r')
                return errmsg_set(err, "%s:%d: invalid JSON: control character 0x%02x", path,
                                  line_of(s, i), ch);
        }
        return 0;
    }
    int in_str = 0;
    for (size_t i = 0; i < len; i++) {
        if (!in_str) {
            in_str = s[i] == '"';
        } else if (s[i] == '"') {
            in_str = 0;
        } else if (s[i] == '\\' && i + 1 < len) {
            if (s[i + 1] == 'u' && i + 5 < len && strncmp(s + i + 2, "0000", 4) == 0)
                return errmsg_set(err, "%s:%d: strings must not contain \\u0000", path,
                                  line_of(s, i));
            i++;
        }
    }
    return 0;
}

/* "got 1.5", "got \"x\"", "got an array": the tail of the value errors. */
static void got(char out[64], const cJSON *v) {
    if (cJSON_IsNumber(v)) {
        snprintf(out, 64, "got %.15g", v->valuedouble);
    } else if (cJSON_IsString(v) && v->valuestring) {
        char s[48];
        proto_sanitize(s, v->valuestring);
        snprintf(out, 64, "got \"%s\"", s);
    } else {
        snprintf(out, 64, "got %s",
                 cJSON_IsBool(v)     ? "a boolean"
                 : cJSON_IsNull(v)   ? "null"
                 : cJSON_IsArray(v)  ? "an array"
                 : cJSON_IsObject(v) ? "an object"
                                     : "an invalid value");
    }
}

/* A whole number in [lo, hi], as a double (the callers store it as int or size_t). */
static int get_whole(const char *path, const cJSON *v, double lo, double hi, double *out,
                     char err[256]) {
    double d = cJSON_IsNumber(v) ? v->valuedouble : NAN;
    if (!isfinite(d) || d != floor(d) || d < lo || d > hi) {
        char g[64];
        got(g, v);
        return errmsg_set(err, "%s: %s must be a whole number in %.0f..%.0f (%s)", path, v->string,
                          lo, hi, g);
    }
    *out = d;
    return 0;
}

/* A non-empty string of fewer than cap bytes, without control characters, copied into out. */
static int get_dir(const char *path, const cJSON *v, char *out, size_t cap, char err[256]) {
    char g[64];
    if (!cJSON_IsString(v) || !v->valuestring) {
        got(g, v);
        return errmsg_set(err, "%s: %s must be a string (%s)", path, v->string, g);
    }
    size_t n = strlen(v->valuestring);
    if (n == 0) return errmsg_set(err, "%s: %s must not be empty", path, v->string);
    if (n >= cap)
        return errmsg_set(err, "%s: %s must be shorter than %zu bytes (got %zu)", path, v->string,
                          cap, n);
    for (size_t i = 0; i < n; i++)
        if ((unsigned char)v->valuestring[i] < 0x20 || v->valuestring[i] == 0x7f)
            return errmsg_set(err, "%s: %s must not contain control characters", path, v->string);
    memcpy(out, v->valuestring, n + 1);
    return 0;
}

/* [x, y, z] of finite numbers each > 0 (spacing) or of whole numbers in 2..16384 (dims). */
static int get_triple(const char *path, const char *where, const cJSON *v, int whole, double out[3],
                      char err[256]) {
    int ok = cJSON_IsArray(v) && cJSON_GetArraySize(v) == 3;
    for (int a = 0; ok && a < 3; a++) {
        const cJSON *x = cJSON_GetArrayItem(v, a);
        double d = cJSON_IsNumber(x) ? x->valuedouble : NAN;
        ok = isfinite(d) && (whole ? d == floor(d) && d >= 2 && d <= VOL_MAX_DIM : d > 0);
        out[a] = d;
    }
    if (ok) return 0;
    return errmsg_set(err, "%s: %s.%s must be %s", path, where, v->string,
                      whole ? "3 whole numbers in 2..16384 ([nx, ny, nz])"
                            : "3 finite numbers > 0 ([sx, sy, sz])");
}

/* One "volumes" entry (index i) into *e. */
static int get_volume(const char *path, int i, const cJSON *o, proto_volume_entry *e,
                      char err[256]) {
    static const char *const keys[] = {"id",   "path",   "spacing", "format",   "dims",
                                       "type", "endian", "offset",  "resample", "series"};
    enum { NKEYS = (int)(sizeof keys / sizeof *keys) };
    char where[32];
    snprintf(where, sizeof where, "volumes[%d]", i);
    memset(e, 0, sizeof *e);
    if (!cJSON_IsObject(o)) return errmsg_set(err, "%s: %s must be an object", path, where);
    const cJSON *val[NKEYS] = {0};
    for (const cJSON *it = o->child; it; it = it->next) {
        int k = -1;
        for (int j = 0; j < NKEYS; j++)
            if (it->string && !strcmp(it->string, keys[j])) k = j;
        char name[48];
        proto_sanitize(name, it->string ? it->string : "");
        if (k < 0)
            return errmsg_set(
                err,
                "%s: %s.%s: unknown key (known: id, path, spacing, format, dims, type, "
                "endian, offset, resample, series)",
                path, where, name);
        if (val[k]) return errmsg_set(err, "%s: %s.%s: given twice", path, where, name);
        val[k] = it;
    }
    for (int j = 0; j < 2; j++) {
        if (!val[j]) return errmsg_set(err, "%s: %s.%s is required", path, where, keys[j]);
        char *dst = j == 0 ? e->id : e->path;
        size_t cap = j == 0 ? sizeof e->id : sizeof e->path;
        char sub[64];
        snprintf(sub, sizeof sub, "%s.%s", where, keys[j]);
        cJSON tmp = *val[j];
        tmp.string = sub;
        if (get_dir(path, &tmp, dst, cap, err)) return -1;
    }
    if (val[2] && get_triple(path, where, val[2], 0, e->spacing, err)) return -1;
    if (val[8]) {
        if (!cJSON_IsBool(val[8]))
            return errmsg_set(err, "%s: %s.resample must be true or false", path, where);
        e->resample = cJSON_IsTrue(val[8]);
    }
    if (val[9]) {
        /* A SeriesNumber (a whole number) or a SeriesInstanceUID (a string): the entry's path
         * then names "PATH#series=ID". */
        char id[80] = "";
        if (cJSON_IsNumber(val[9]) && val[9]->valuedouble >= 0 && val[9]->valuedouble < 1e9 &&
            val[9]->valuedouble == floor(val[9]->valuedouble))
            snprintf(id, sizeof id, "%.0f", val[9]->valuedouble);
        else if (cJSON_IsString(val[9]) && strlen(val[9]->valuestring) <= 64 &&
                 val[9]->valuestring[0] &&
                 strspn(val[9]->valuestring, "0123456789.") == strlen(val[9]->valuestring))
            snprintf(id, sizeof id, "%s", val[9]->valuestring);
        else
            return errmsg_set(err,
                              "%s: %s.series must be a SeriesNumber (a whole number) or a "
                              "SeriesInstanceUID (a string of digits and dots)",
                              path, where);
        size_t used = strlen(e->path);
        if (used + strlen("#series=") + strlen(id) >= sizeof e->path)
            return errmsg_set(err, "%s: %s.path is too long with the series", path, where);
        snprintf(e->path + used, sizeof e->path - used, "#series=%s", id);
    }
    if (val[3]) {
        if (!cJSON_IsString(val[3]) || strcmp(val[3]->valuestring, "raw") != 0) {
            char g[64];
            got(g, val[3]);
            return errmsg_set(err,
                              "%s: %s.format must be \"raw\" (other formats are known by their "
                              "file; %s)",
                              path, where, g);
        }
        e->raw = 1;
    }
    if (!e->raw) {
        for (int j = 4; j < 8; j++)
            if (val[j])
                return errmsg_set(err, "%s: %s.%s is only for \"format\": \"raw\"", path, where,
                                  keys[j]);
        return 0;
    }
    double dims[3];
    if (!val[4]) return errmsg_set(err, "%s: %s.dims is required for a raw file", path, where);
    if (get_triple(path, where, val[4], 1, dims, err)) return -1;
    for (int a = 0; a < 3; a++) e->desc.dims[a] = (int)dims[a];
    if (!val[5] || !cJSON_IsString(val[5]) || sio_type_parse(val[5]->valuestring, &e->desc.type))
        return errmsg_set(err,
                          "%s: %s.type is required for a raw file: one of u8, i8, u16, i16, u32, "
                          "i32, u64, i64, f32, f64",
                          path, where);
    if (val[6]) {
        const char *s = cJSON_IsString(val[6]) ? val[6]->valuestring : "";
        if (strcmp(s, "little") && strcmp(s, "big"))
            return errmsg_set(err, "%s: %s.endian must be \"little\" or \"big\"", path, where);
        e->desc.big_endian = !strcmp(s, "big");
    } else if (sio_size(e->desc.type) > 1) {
        return errmsg_set(err, "%s: %s.endian is required for %s samples (\"little\" or \"big\")",
                          path, where, sio_type_name(e->desc.type));
    }
    if (val[7]) {
        double d = 0;
        char sub[64];
        snprintf(sub, sizeof sub, "%s.offset", where);
        cJSON tmp = *val[7];
        tmp.string = sub;
        if (get_whole(path, &tmp, 0, 9007199254740992.0, &d, err)) return -1;
        e->desc.offset = (uint64_t)d;
    }
    return 0;
}

static int get_volumes(const char *path, const cJSON *v, proto_config *c, char err[256]) {
    if (!cJSON_IsArray(v)) return errmsg_set(err, "%s: volumes must be an array of objects", path);
    int n = cJSON_GetArraySize(v);
    if (n > PROTO_MAX_VOLUMES)
        return errmsg_set(err, "%s: volumes has %d entries, at most %d are allowed", path, n,
                          PROTO_MAX_VOLUMES);
    int i = 0;
    for (const cJSON *it = v->child; it; it = it->next, i++) {
        if (get_volume(path, i, it, &c->volumes[i], err)) return -1;
        for (int j = 0; j < i; j++)
            if (!strcmp(c->volumes[j].id, c->volumes[i].id))
                return errmsg_set(err, "%s: volumes[%d].id \"%s\" is also volumes[%d]'s", path, i,
                                  c->volumes[i].id, j);
    }
    c->nvolumes = n;
    return 0;
}

static const char *const config_keys[] = {"listen",
                                          "threads",
                                          "cache_mib",
                                          "data_dir",
                                          "web_dir",
                                          "tile_rows",
                                          "max_body_bytes",
                                          "max_queue",
                                          "shutdown_timeout_s",
                                          "max_phantom_n",
                                          "presets_dir",
                                          "volumes",
                                          "max_render_s",
                                          "frame_budget_mib",
                                          "request_timeout_s",
                                          "send_timeout_s",
                                          "max_connections",
                                          "max_connections_per_ip",
                                          "admin_token",
                                          "hosts"};
#define NKEYS ((int)(sizeof config_keys / sizeof *config_keys))

/* A real number of seconds in [lo, hi]. */
static int get_seconds(const char *path, const cJSON *v, double lo, double hi, double *out,
                       char err[256]) {
    double d = cJSON_IsNumber(v) ? v->valuedouble : NAN;
    if (!isfinite(d) || d < lo || d > hi) {
        char g[64];
        got(g, v);
        return errmsg_set(err, "%s: %s must be a number of seconds in %g..%g (%s)", path, v->string,
                          lo, hi, g);
    }
    *out = d;
    return 0;
}

/* "admin_token": printable ASCII without spaces, long enough not to be guessed. */
static int get_token(const char *path, const cJSON *v, proto_config *c, char err[256]) {
    char g[64];
    if (!cJSON_IsString(v) || !v->valuestring) {
        got(g, v);
        return errmsg_set(err, "%s: admin_token must be a string (%s)", path, g);
    }
    size_t n = strlen(v->valuestring);
    if (n < 16 || n >= sizeof c->admin_token)
        return errmsg_set(err, "%s: admin_token must be 16..%zu characters (got %zu)", path,
                          sizeof c->admin_token - 1, n);
    for (size_t i = 0; i < n; i++)
        if (v->valuestring[i] <= 0x20 || v->valuestring[i] >= 0x7f)
            return errmsg_set(err, "%s: admin_token must be printable ASCII without spaces", path);
    snprintf(c->admin_token, sizeof c->admin_token, "%s", v->valuestring);
    return 0;
}

/* "hosts": names for the Host check. */
static int get_hosts(const char *path, const cJSON *v, proto_config *c, char err[256]) {
    if (!cJSON_IsArray(v)) return errmsg_set(err, "%s: hosts must be an array of names", path);
    int n = cJSON_GetArraySize(v);
    if (n > PROTO_MAX_HOSTS)
        return errmsg_set(err, "%s: hosts: at most %d names (got %d)", path, PROTO_MAX_HOSTS, n);
    int i = 0;
    for (const cJSON *h = v->child; h; h = h->next, i++) {
        size_t len = cJSON_IsString(h) && h->valuestring ? strlen(h->valuestring) : 0;
        if (len == 0 || len >= sizeof c->hosts[0])
            return errmsg_set(err, "%s: hosts[%d] must be a name of 1..255 bytes", path, i);
        for (size_t k = 0; k < len; k++) {
            unsigned char ch = (unsigned char)h->valuestring[k];
            if (ch <= 0x20 || ch >= 0x7f || ch == '/')
                return errmsg_set(err, "%s: hosts[%d] must be a host name or address", path, i);
        }
        snprintf(c->hosts[i], sizeof c->hosts[i], "%s", h->valuestring);
    }
    c->nhosts = n;
    return 0;
}

/* One member of the object into *c (k: its index in config_keys). */
static int apply(const char *path, int k, const cJSON *v, proto_config *c, char err[256]) {
    double d = 0;
    char g[64];
    switch (k) {
    case 0: {
        char e[256];
        if (!cJSON_IsString(v) || !v->valuestring) {
            got(g, v);
            return errmsg_set(err, "%s: listen must be a string \"host:port\" (%s)", path, g);
        }
        if (proto_config_listen_parse(v->valuestring, c->listen_host, &c->listen_port, e))
            return errmsg_set(err, "%s: listen: %s", path, e);
        return 0;
    }
    case 1:
        if (get_whole(path, v, 0, 1024, &d, err)) return -1;
        c->threads = (int)d;
        return 0;
    case 2:
        if (get_whole(path, v, 1, 1048576, &d, err)) return -1;
        c->cache_mib = (size_t)d;
        return 0;
    case 3:
        return get_dir(path, v, c->data_dir, sizeof c->data_dir, err);
    case 4:
        return get_dir(path, v, c->web_dir, sizeof c->web_dir, err);
    case 5:
        if (get_whole(path, v, 1, 8192, &d, err)) return -1;
        c->tile_rows = (int)d;
        return 0;
    case 6:
        if (get_whole(path, v, 1024, 1073741824.0, &d, err)) return -1;
        c->max_body_bytes = (size_t)d;
        return 0;
    case 7:
        if (get_whole(path, v, 1, 1000000, &d, err)) return -1;
        c->max_queue = (int)d;
        return 0;
    case 8:
        d = cJSON_IsNumber(v) ? v->valuedouble : NAN;
        if (!isfinite(d) || d < 0 || d > 86400) {
            got(g, v);
            return errmsg_set(err,
                              "%s: shutdown_timeout_s must be a number of seconds in 0..86400 (%s)",
                              path, g);
        }
        c->shutdown_timeout_s = d;
        return 0;
    case 9:
        if (get_whole(path, v, 2, 1024, &d, err)) return -1;
        c->max_phantom_n = (int)d;
        return 0;
    case 10:
        return get_dir(path, v, c->presets_dir, sizeof c->presets_dir, err);
    case 11:
        return get_volumes(path, v, c, err);
    case 12:
        return get_seconds(path, v, 0.1, 86400, &c->max_render_s, err);
    case 13:
        if (get_whole(path, v, 0, 1048576, &d, err)) return -1;
        c->frame_budget_mib = (size_t)d;
        return 0;
    case 14:
        return get_seconds(path, v, 1, 3600, &c->request_timeout_s, err);
    case 15:
        return get_seconds(path, v, 1, 86400, &c->send_timeout_s, err);
    case 16:
        if (get_whole(path, v, 1, 100000, &d, err)) return -1;
        c->max_connections = (int)d;
        return 0;
    case 17:
        if (get_whole(path, v, 1, 100000, &d, err)) return -1;
        c->max_connections_per_ip = (int)d;
        return 0;
    case 18:
        return get_token(path, v, c, err);
    case 19:
        return get_hosts(path, v, c, err);
    }
    return errmsg_set(err, "%s: internal error: key %d", path, k);
}

int proto_config_load(const char *path, proto_config *c, char err[256]) {
    err[0] = '\0';
    if (!path || !path[0]) return errmsg_set(err, "config file: no path given");
    size_t len = 0;
    char *buf = proto_read_file(path, CONFIG_MAX_BYTES, "a config file", &len, err);
    if (!buf) return -1;
    if (scan_text(path, buf, len, 0, err)) {
        free(buf);
        return -1;
    }
    const char *end = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(buf, len + 1, &end, 1);
    if (!root) {
        /* cJSON's position is where it gave up; for some errors (a trailing comma) that is the
         * end of the text, so there we name the last line with text and hedge. */
        size_t off = end && end >= buf && end <= buf + len ? (size_t)(end - buf) : len;
        if (off < len) {
            errmsg_set(err, "%s:%d: invalid JSON", path, line_of(buf, off));
        } else {
            size_t last = len;
            while (last > 0 && strchr(" \t\r\n", buf[last - 1])) last--;
            errmsg_set(err, "%s:%d: invalid JSON (%s)", path, line_of(buf, last ? last - 1 : 0),
                       last ? "at or before the end: a missing or extra ',', '}' or ']'?"
                            : "the file is empty");
        }
        free(buf);
        return -1;
    }
    int rc = scan_text(path, buf, len, 1, err);
    free(buf);
    if (rc) {
        cJSON_Delete(root);
        return -1;
    }
    if (!cJSON_IsObject(root)) {
        char g[64];
        got(g, root);
        cJSON_Delete(root);
        return errmsg_set(err, "%s: must hold a JSON object (%s)", path, g);
    }

    /* Keys first (unknown, repeated), then the values in the file's order into a copy. */
    proto_config tmp = *c;
    unsigned char seen[NKEYS] = {0};
    for (const cJSON *it = root->child; it && rc == 0; it = it->next) {
        const char *k = it->string ? it->string : "";
        int idx = -1;
        for (int i = 0; i < NKEYS; i++)
            if (strcmp(k, config_keys[i]) == 0) idx = i;
        char name[48];
        proto_sanitize(name, k);
        if (idx < 0)
            rc = errmsg_set(err, "%s: %s: unknown key (README \"Configuration\" lists the keys)",
                            path, name);
        else if (seen[idx]++)
            rc = errmsg_set(err, "%s: %s: given twice", path, name);
    }
    for (const cJSON *it = root->child; it && rc == 0; it = it->next) {
        int idx = 0;
        while (strcmp(it->string, config_keys[idx]) != 0) idx++; /* known: checked above */
        rc = apply(path, idx, it, &tmp, err);
    }
    cJSON_Delete(root);
    if (rc == 0) *c = tmp;
    return rc;
}
