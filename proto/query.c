/* query.c - GET /api/render's query parameters -> the request (proto_request_parse_query, see
 * request.h).
 *
 * The parameters are turned into the cJSON object the equivalent POST body would parse to -
 * numbers as numbers, anything that is not a number as a string, "x,y,z" as an array, the
 * ';'-separated lists (materials, control points, clip planes) as arrays of their items - and
 * that object goes through request.c's validation (req_validate), so the two forms cannot drift
 * apart and a bad value is reported by the same check with the same field path. Unknown and
 * repeated parameters are errors, with a hint when a name looks like a typo, a JSON path or a
 * JSON key. README "GET" documents the encoding. Thread-safe: no globals. */
#include "request.h"
#include "request_internal.h"
#include "text.h"

#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef enum { QK_STRING, QK_NUMBER, QK_BOOL, QK_VECTOR, QK_MATERIALS, QK_POINTS, QK_PLANES } qkind;

/* The object a parameter's value goes into: the request itself (0), "camera" (1), or one of
 * the others below; qgroups[] names them. */
#define QG_TF      2
#define QG_SHADING 3
static const char *const qgroups[] = {"", "camera", "transfer_function", "shading"};

/* Every parameter: its name, the object it goes into, and how its text becomes a JSON value. Its
 * key in that object is its name, less the "tf_" of the transfer function's parameters. Values
 * are converted in this order, whatever the order of the parameters, so the error reported does
 * not depend on it. */
/* clang-format off */
static const struct qparam {
    const char *key;
    int group;
    qkind kind;
} qparams[] = {
    {"volume", 0, QK_STRING},
    {"width", 0, QK_NUMBER},
    {"height", 0, QK_NUMBER},
    {"projection", 1, QK_STRING},
    {"azimuth", 1, QK_NUMBER},
    {"elevation", 1, QK_NUMBER},
    {"roll", 1, QK_NUMBER},
    {"zoom", 1, QK_NUMBER},
    {"fov", 1, QK_NUMBER},
    {"eye", 1, QK_VECTOR},
    {"center", 1, QK_VECTOR},
    {"up", 1, QK_VECTOR},
    {"view", 1, QK_STRING},
    {"materials", 0, QK_MATERIALS},
    {"background", 0, QK_VECTOR},
    {"mode", 0, QK_STRING},
    {"iso", 0, QK_NUMBER},
    {"tf_color", QG_TF, QK_POINTS},
    {"tf_opacity", QG_TF, QK_POINTS},
    {"tf_unit_distance", QG_TF, QK_NUMBER},
    {"gradient_opacity", 0, QK_POINTS},
    {"shading", 0, QK_BOOL},
    {"ambient", QG_SHADING, QK_NUMBER},
    {"diffuse", QG_SHADING, QK_NUMBER},
    {"specular", QG_SHADING, QK_NUMBER},
    {"specular_power", QG_SHADING, QK_NUMBER},
    {"clip_planes", 0, QK_PLANES},
    {"crop", 0, QK_VECTOR},
    {"algorithm", 0, QK_STRING},
    {"split", 0, QK_STRING},
    {"step", 0, QK_NUMBER},
    {"bisect_tol", 0, QK_NUMBER},
    {"min_transmittance", 0, QK_NUMBER},
    {"reuse", 0, QK_BOOL},
    {"tile_rows", 0, QK_NUMBER},
    {"format", 0, QK_STRING},
    {"quality", 0, QK_NUMBER},
    {"response", 0, QK_STRING},
    {"timeout_ms", 0, QK_NUMBER},
};
/* clang-format on */
#define NQPARAMS ((int)(sizeof qparams / sizeof *qparams))

/* Parameter i's key in its JSON object ("color" for tf_color). */
static const char *qparam_json(int i) {
    return qparams[i].group == QG_TF ? qparams[i].key + 3 : qparams[i].key;
}

/* The JSON path of parameter i: "camera.zoom", "transfer_function.color", "width". */
static void qparam_path(char out[64], int i) {
    req_path_key(out, qgroups[qparams[i].group], qparam_json(i));
}

/* A number if the text is one, else the text as a string: the validation then rejects it by the
 * field's own rule, naming the field and showing what was sent ("width must be a whole number
 * in 1..8192 (got \"12px\")"). NULL only when out of memory. */
static cJSON *q_number(const char *s) {
    double d;
    return proto_number_text(s, &d) == 0 ? cJSON_CreateNumber(d) : cJSON_CreateString(s);
}

/* Cuts s (modified) at each `sep` into at most max pieces; returns how many pieces there are
 * (possibly more than max, which are then not stored). "" is no pieces. */
static int q_split(char *s, char sep, char **piece, int max) {
    if (!s[0]) return 0;
    int n = 0;
    for (char *p = s;; n++) {
        char *q = strchr(p, sep);
        if (q) *q = '\0';
        if (n < max) piece[n] = p;
        if (!q) return n + 1;
        p = q + 1;
    }
}

/* Adds v to object o under k; false (and v freed) when v is NULL or cannot be added. */
static int q_add(cJSON *o, const char *k, cJSON *v) {
    if (v && cJSON_AddItemToObject(o, k, v)) return 1;
    cJSON_Delete(v);
    return 0;
}

/* One number of a list "x,y,z" (any count; the validation checks it), added to arr. Returns 0,
 * or -2 when out of memory. */
static int q_element(pctx *c, char *s, int idx, cJSON *arr) {
    (void)c, (void)idx;
    cJSON *e = q_number(s);
    if (e && cJSON_AddItemToArray(arr, e)) return 0;
    cJSON_Delete(e);
    return -2;
}

/* An array of the numbers pieces[from..to) as q_number()s; NULL when out of memory. */
static cJSON *q_array(char *const *pieces, int from, int to) {
    cJSON *a = cJSON_CreateArray();
    for (int i = from; a && i < to; i++)
        if (q_element(NULL, pieces[i], i, a)) {
            cJSON_Delete(a);
            a = NULL;
        }
    return a;
}

/* Item idx of list `list` (s, modified) cut at its commas into exactly 6 pieces; 0, or -1 with
 * the error set ("materials[1] must be 6 numbers <what> (got 5)"): which number is which depends
 * on the count, so it is checked here, the values by the validation. */
static int q_six(pctx *c, char *s, const char *list, int idx, const char *what, char *piece[6]) {
    int n = q_split(s, ',', piece, 6);
    if (n == 6) return 0;
    char path[64];
    snprintf(path, sizeof path, "%s[%d]", list, idx);
    return req_fail(c, path, "%s must be 6 numbers %s (got %d)", path, what, n);
}

/* One material "lo,hi,r,g,b,OPACITY" or "lo,hi,r,g,b,wEXTINCTION" (s is modified) ->
 * {"range": [lo, hi], "color": [r, g, b], "opacity" or "extinction": x}, added to arr (q_six).
 * Returns 0, -1 with the error set, or -2 when out of memory. */
static int q_material(pctx *c, char *s, int idx, cJSON *arr) {
    char *piece[6];
    if (q_six(c, s, "materials", idx, "lo,hi,r,g,b,opacity or lo,hi,r,g,b,wEXTINCTION", piece))
        return -1;
    /* The 'w' prefix: the paper's extinction w, not an opacity. A bad value is shown whole. */
    int ext = piece[5][0] == 'w';
    double d = 0;
    cJSON *x = !ext                                  ? q_number(piece[5])
               : proto_number_text(piece[5] + 1, &d) ? cJSON_CreateString(piece[5])
                                                     : cJSON_CreateNumber(d);
    cJSON *m = cJSON_CreateObject();
    if (!m) {
        cJSON_Delete(x);
        return -2;
    }
    /* && stops at the first failure, so the arrays are made only when they can be added; x,
     * made above, is freed by q_add() or here. */
    int ok = q_add(m, "range", q_array(piece, 0, 2)) && q_add(m, "color", q_array(piece, 2, 5));
    if (ok)
        ok = q_add(m, ext ? "extinction" : "opacity", x);
    else
        cJSON_Delete(x);
    if (!ok || !cJSON_AddItemToArray(arr, m)) {
        cJSON_Delete(m);
        return -2;
    }
    return 0;
}

/* "A;B;..." (sep ';') -> an array of item(A), item(B), ... (q_material, q_point, q_plane: each
 * adds its piece, modified, to the array); "x,y,z" (sep ',', q_element) -> an array of numbers.
 * "" stays a string, so the message shows it. Returns the value, or NULL with *rc = -1 (error
 * set) or -2 (out of memory). */
static cJSON *q_list(pctx *c, const char *s, char sep, int (*item)(pctx *, char *, int, cJSON *),
                     int *rc) {
    *rc = -2;
    if (!s[0]) return cJSON_CreateString(s);
    char *buf = strdup(s);
    cJSON *a = buf ? cJSON_CreateArray() : NULL;
    if (!a) {
        free(buf);
        return NULL;
    }
    int idx = 0;
    for (char *p = buf;; idx++) {
        char *q = strchr(p, sep);
        if (q) *q = '\0';
        int e = item(c, p, idx, a);
        if (e) {
            *rc = e;
            cJSON_Delete(a);
            a = NULL;
            break;
        }
        if (!q) break;
        p = q + 1;
    }
    free(buf);
    return a;
}

/* One control point "v,r,g,b" (any count; the validation checks it) -> an array of numbers,
 * added to arr. Returns 0, or -2 when out of memory. */
static int q_point(pctx *c, char *s, int idx, cJSON *arr) {
    (void)idx;
    int rc;
    cJSON *p = q_list(c, s, ',', q_element, &rc);
    if (p && cJSON_AddItemToArray(arr, p)) return 0;
    cJSON_Delete(p);
    return -2;
}

/* One clip plane "px,py,pz,nx,ny,nz" (s is modified) -> {"point": [px, py, pz], "normal":
 * [nx, ny, nz]}, added to arr (q_six). Returns 0, -1 with the error set, or -2 when out of
 * memory. */
static int q_plane(pctx *c, char *s, int idx, cJSON *arr) {
    char *piece[6];
    if (q_six(c, s, "clip_planes", idx, "px,py,pz,nx,ny,nz", piece)) return -1;
    cJSON *p = cJSON_CreateObject();
    if (p && q_add(p, "point", q_array(piece, 0, 3)) && q_add(p, "normal", q_array(piece, 3, 6)) &&
        cJSON_AddItemToArray(arr, p))
        return 0;
    cJSON_Delete(p);
    return -2;
}

/* The JSON value of parameter i's text (see q_list for *rc). */
static cJSON *q_value(pctx *c, int i, const char *s, int *rc) {
    *rc = -2;
    switch (qparams[i].kind) {
    case QK_STRING:
        return cJSON_CreateString(s);
    case QK_NUMBER:
        return q_number(s);
    case QK_BOOL:
        if (strcmp(s, "true") == 0 || strcmp(s, "1") == 0) return cJSON_CreateTrue();
        if (strcmp(s, "false") == 0 || strcmp(s, "0") == 0) return cJSON_CreateFalse();
        return cJSON_CreateString(s); /* "reuse must be true or false (got \"yes\")" */
    case QK_VECTOR:
        return q_list(c, s, ',', q_element, rc);
    case QK_MATERIALS:
        return q_list(c, s, ';', q_material, rc);
    case QK_POINTS:
        return q_list(c, s, ';', q_point, rc);
    case QK_PLANES:
        return q_list(c, s, ';', q_plane, rc);
    }
    return NULL;
}

/* Which parameter key k is, or an error naming it (with a hint when it looks like a typo of
 * one, or like a JSON path or key, or a typo of a path: "camera.zoom" -> "zoom",
 * "transfer_function.color" and "color" -> "tf_color", "transfer" -> "tf_color"). */
static int q_lookup(pctx *c, const char *k, int *idx) {
    for (int i = 0; i < NQPARAMS; i++)
        if (strcmp(k, qparams[i].key) == 0) {
            *idx = i;
            return 0;
        }
    const char *names[NQPARAMS], *paths[NQPARAMS];
    char pbuf[NQPARAMS][64];
    for (int i = 0; i < NQPARAMS; i++) {
        names[i] = qparams[i].key;
        qparam_path(pbuf[i], i);
        paths[i] = pbuf[i];
    }
    const char *hint = NULL, *dot = strrchr(k, '.');
    for (int i = 0; i < NQPARAMS && !hint; i++)
        if (strcmp(k, paths[i]) == 0 || strcmp(k, qparam_json(i)) == 0) hint = names[i];
    if (dot && !hint)
        for (int i = 0; i < NQPARAMS && !hint; i++)
            if (strcmp(dot + 1, names[i]) == 0) hint = names[i];
    if (!hint) hint = req_typo_hint(k, names, NQPARAMS);
    if (!hint) { /* close to a JSON path: "transfer" -> "tf_color" */
        const char *p = req_typo_hint(k, paths, NQPARAMS);
        for (int i = 0; p && i < NQPARAMS && !hint; i++)
            if (p == paths[i]) hint = names[i];
    }
    char name[48];
    proto_sanitize(name, k);
    if (hint) return req_fail(c, name, "%s: unknown parameter (did you mean \"%s\"?)", name, hint);
    return req_fail(c, name, "%s: unknown parameter", name);
}

/* The object of group g in root, made on first use, for parameter i. "shading" may already be
 * there as the boolean of shading=: true becomes the object (coefficients turn shading on, as
 * in JSON); false (or anything else) with a coefficient is a contradiction JSON cannot express,
 * so an error. NULL with *rc = -1 (error set) or -2 (out of memory). */
static cJSON *q_group(pctx *c, cJSON *root, int g, int i, int *rc) {
    const char *name = qgroups[g];
    cJSON *o = cJSON_GetObjectItemCaseSensitive(root, name);
    if (cJSON_IsObject(o)) return o;
    if (o && !cJSON_IsTrue(o)) {
        *rc = req_fail(c, name, "%s: cannot be %s when %s is given (leave it out, or give true)",
                       name, cJSON_IsFalse(o) ? "false" : "anything but true", qparams[i].key);
        return NULL;
    }
    cJSON_DeleteItemFromObjectCaseSensitive(root, name);
    if (!q_add(root, name, o = cJSON_CreateObject())) {
        *rc = -2;
        return NULL;
    }
    return o;
}

int proto_request_parse_query(const char *const *keys, const char *const *values, int n,
                              proto_request *r, char err[256], char field[64]) {
    pctx c = {err, field};
    err[0] = '\0';
    field[0] = '\0';
    proto_request_default(r);
    if (n < 0 || (n > 0 && !keys)) return req_fail(&c, "", "query: invalid parameter list");

    /* Keys first, in the order given: unknown and repeated ones are errors (a repeat is a
     * conflict we should not settle by picking one). */
    int given[NQPARAMS];
    for (int i = 0; i < NQPARAMS; i++) given[i] = -1;
    for (int j = 0; j < n; j++) {
        const char *k = keys[j] ? keys[j] : "";
        int idx = -1;
        if (!k[0]) return req_fail(&c, "", "query: parameter %d has an empty name", j + 1);
        if (q_lookup(&c, k, &idx)) return -1;
        if (given[idx] >= 0) {
            char path[64];
            qparam_path(path, idx);
            return req_fail(&c, path, "%s: parameter \"%s\" given twice", path, qparams[idx].key);
        }
        given[idx] = j;
    }

    /* The request object, as the JSON body would have it. */
    int rc = 0;
    cJSON *root = cJSON_CreateObject();
    if (!root) rc = -2;
    for (int i = 0; rc == 0 && i < NQPARAMS; i++) {
        if (given[i] < 0) continue;
        const char *s = values && values[given[i]] ? values[given[i]] : "";
        cJSON *parent = root;
        if (qparams[i].group && !(parent = q_group(&c, root, qparams[i].group, i, &rc))) break;
        int vrc = -2;
        cJSON *v = q_value(&c, i, s, &vrc);
        if (!v)
            rc = vrc;
        else if (!q_add(parent, qparam_json(i), v))
            rc = -2;
    }
    if (rc == 0) rc = req_validate(&c, root, r);
    if (rc == -2) req_fail(&c, "", "query: out of memory");
    cJSON_Delete(root);
    return rc < 0 ? -1 : 0;
}
