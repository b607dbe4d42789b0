/* request.c - the render request: JSON text (a body, a batch line) -> a validated proto_request
 * (see request.h); the query form's parameters reach the same validation through query.c.
 *
 * Every byte a user sends goes through here before anything else sees it, so the checks are
 * strict and the errors precise: each names the field at fault, both in `err` (which always
 * starts with the field's path, or "request body" for the body as a whole) and in `field`.
 *
 * How a body is read:
 *   1. A scan of the raw bytes rejects control characters (cJSON treats any byte <= 32, NUL
 *      included, as whitespace, so "{\"a\":1}\0junk" or "\x01" between tokens would slip by).
 *   2. cJSON parses a NUL-terminated copy with require_null_terminated, which rejects trailing
 *      garbage; the `end` pointer (not cJSON's global error pointer) gives the byte offset.
 *   3. A scan of the now well-formed text rejects the escape \u0000 (cJSON would silently cut
 *      the string there, so "width\u0000x" would read as "width").
 *   4. Each object's keys are checked first, against the list of known keys: unknown keys and
 *      duplicates (cJSON keeps both, and its lookups return the first) are errors. Then the
 *      values are checked in a fixed order, so the error reported does not depend on key order.
 *   5. Cross-field checks (tile_rows against height, eye/center/up together, the optical model
 *      against the mode), then mat_set_init() or tf_build() derives the material set.
 *
 * A batch line of cohray-render ({"output": FILE, "request": {...}}) goes through steps 1 to 3
 * as a whole, then its two keys are checked as in step 4 and its "request" object goes through
 * steps 4 and 5 like a body, with "request." in front of the field paths.
 *
 * Query parameters (GET /api/render) take a detour through the same code: query.c turns them
 * into the cJSON object the equivalent body would parse to, numbers as numbers and anything that
 * is not a number as a string, and that object goes through steps 4 and 5 above (req_validate,
 * request_internal.h). So the two forms cannot drift apart, and a bad value is reported by the
 * same check with the same field path.
 *
 * Numbers are always validated through valuedouble (finite, whole where needed, in range):
 * cJSON's valueint truncates and saturates. No globals: parsing is thread-safe, except that
 * cJSON itself stores a failed parse's position in a global it never reads back for us. */
#include "request.h"
#include "request_internal.h"
#include "text.h"

#include <cjson/cJSON.h>
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int req_fail(pctx *c, const char *path, const char *fmt, ...) {
    va_list ap;
    snprintf(c->field, 64, "%s", path);
    va_start(ap, fmt);
    vsnprintf(c->err, 256, fmt, ap);
    va_end(ap);
    return -1;
}

void req_path_key(char out[64], const char *prefix, const char *key) {
    size_t n = 0; /* by hand: truncation is fine here, and snprintf would draw warnings */
    for (const char *s = prefix; *s && n < 63; s++) out[n++] = *s;
    if (prefix[0] && n < 63) out[n++] = '.';
    for (const char *s = key; *s && n < 63; s++) out[n++] = *s;
    out[n] = '\0';
}

/* What a JSON value is, for "(got a string)". */
static const char *type_name(const cJSON *v) {
    if (cJSON_IsNumber(v)) return "a number";
    if (cJSON_IsString(v)) return "a string";
    if (cJSON_IsBool(v)) return "a boolean";
    if (cJSON_IsNull(v)) return "null";
    if (cJSON_IsArray(v)) return "an array";
    if (cJSON_IsObject(v)) return "an object";
    return "an invalid value";
}

/* "got 1.5" for numbers (inf for 1e999), "got \"mip\"" for strings, "got an array" otherwise:
 * the tail of most messages, so users see what they sent. */
#define GOT_LEN 64
static void got(char out[GOT_LEN], const cJSON *v) {
    if (cJSON_IsNumber(v)) {
        snprintf(out, GOT_LEN, "got %.15g", v->valuedouble);
    } else if (cJSON_IsString(v) && v->valuestring) {
        char s[48];
        proto_sanitize(s, v->valuestring);
        snprintf(out, GOT_LEN, "got \"%s\"", s);
    } else {
        snprintf(out, GOT_LEN, "got %s", type_name(v));
    }
}

/* ---- keys ---------------------------------------------------------------------------------- */

#define MAX_KEYS 32

/* Edit distance between a and b, counting a swap of neighbours as one edit (optimal string
 * alignment), case-insensitive; anything above 2 is reported as 3. Keys are short (cut at 40). */
static int edit_distance(const char *a, const char *b) {
    int la = (int)strlen(a), lb = (int)strlen(b);
    if (la > 40 || lb > 40 || abs(la - lb) > 2) return 3;
    int d[41][41];
    for (int i = 0; i <= la; i++) d[i][0] = i;
    for (int j = 0; j <= lb; j++) d[0][j] = j;
    for (int i = 1; i <= la; i++)
        for (int j = 1; j <= lb; j++) {
            int ca = tolower((unsigned char)a[i - 1]), cb = tolower((unsigned char)b[j - 1]);
            int v = d[i - 1][j - 1] + (ca != cb);
            if (d[i - 1][j] + 1 < v) v = d[i - 1][j] + 1;
            if (d[i][j - 1] + 1 < v) v = d[i][j - 1] + 1;
            if (i > 1 && j > 1 && ca == tolower((unsigned char)b[j - 2]) &&
                tolower((unsigned char)a[i - 2]) == cb && d[i - 2][j - 2] + 1 < v)
                v = d[i - 2][j - 2] + 1;
            d[i][j] = v;
        }
    return d[la][lb] > 2 ? 3 : d[la][lb];
}

const char *req_typo_hint(const char *k, const char *const *keys, int nkeys) {
    size_t kl = strlen(k);
    if (kl < 3) return NULL;
    for (int d = 0; d <= 1; d++)
        for (int i = 0; i < nkeys; i++)
            if (edit_distance(k, keys[i]) == d) return keys[i];
    for (int i = 0; i < nkeys; i++) {
        size_t nl = strlen(keys[i]);
        if (strncasecmp(k, keys[i], kl < nl ? kl : nl) == 0) return keys[i];
    }
    const char *best = NULL;
    int bd = kl >= 5 ? 2 : 1; /* two edits turn any short word into another */
    for (int i = 0; i < nkeys; i++) {
        int e = edit_distance(k, keys[i]);
        if (e <= bd) {
            best = keys[i];
            bd = e - 1; /* a later key must be strictly closer */
        }
    }
    return best;
}

/* Checks that every key of `obj` is one of `keys` and none repeats; unknown keys get a hint. */
static int check_keys(pctx *c, const cJSON *obj, const char *prefix, const char *const *keys,
                      int nkeys) {
    unsigned char seen[MAX_KEYS] = {0};
    for (const cJSON *it = obj->child; it; it = it->next) {
        const char *k = it->string ? it->string : "";
        int idx = -1;
        for (int i = 0; i < nkeys; i++)
            if (strcmp(k, keys[i]) == 0) {
                idx = i;
                break;
            }
        char name[48], path[64];
        proto_sanitize(name, k);
        req_path_key(path, prefix, name);
        if (idx < 0) {
            const char *hint = req_typo_hint(k, keys, nkeys);
            if (hint)
                return req_fail(c, path, "%s: unknown field (did you mean \"%s\"?)", path, hint);
            return req_fail(c, path, "%s: unknown field", path);
        }
        if (seen[idx]) return req_fail(c, path, "%s: duplicate field", path);
        seen[idx] = 1;
    }
    return 0;
}

/* The value of key `k` (case-sensitive; keys are unique once check_keys() has passed). */
static const cJSON *item(const cJSON *obj, const char *k) {
    return cJSON_GetObjectItemCaseSensitive(obj, k);
}

/* ---- values -------------------------------------------------------------------------------- */

/* A finite number. */
static int get_number(pctx *c, const cJSON *v, const char *path, double *out) {
    char g[GOT_LEN];
    if (!cJSON_IsNumber(v) || !isfinite(v->valuedouble)) {
        got(g, v);
        return req_fail(c, path, "%s must be a finite number (%s)", path, g);
    }
    *out = v->valuedouble;
    return 0;
}

/* A whole number in [lo, hi]. */
static int get_whole(pctx *c, const cJSON *v, const char *path, int lo, int hi, int *out) {
    char g[GOT_LEN];
    double d = cJSON_IsNumber(v) ? v->valuedouble : NAN;
    if (!cJSON_IsNumber(v) || !isfinite(d) || d != floor(d) || d < lo || d > hi) {
        got(g, v);
        return req_fail(c, path, "%s must be a whole number in %d..%d (%s)", path, lo, hi, g);
    }
    *out = (int)d;
    return 0;
}

/* A string from a closed set: *out = the index in `names`, or an error listing them. */
static int get_choice(pctx *c, const cJSON *v, const char *path, const char *const *names, int n,
                      const char *list, int *out) {
    char g[GOT_LEN];
    if (cJSON_IsString(v) && v->valuestring)
        for (int i = 0; i < n; i++)
            if (strcmp(v->valuestring, names[i]) == 0) {
                *out = i;
                return 0;
            }
    got(g, v);
    if (n == 1) return req_fail(c, path, "%s must be %s (%s)", path, list, g);
    return req_fail(c, path, "%s must be one of %s (%s)", path, list, g);
}

/* An array of exactly n finite numbers, each in [lo, hi]. Errors name the array as the field
 * and the element in the message ("background[3] must be in [0, 1] (got 2)"). */
static int get_vec(pctx *c, const cJSON *v, const char *path, int n, double lo, double hi,
                   double *out) {
    char g[GOT_LEN];
    if (!cJSON_IsArray(v) || cJSON_GetArraySize(v) != n) {
        if (cJSON_IsArray(v))
            snprintf(g, sizeof g, "got %d", cJSON_GetArraySize(v));
        else
            got(g, v);
        return req_fail(c, path, "%s must be an array of %d numbers (%s)", path, n, g);
    }
    int i = 0;
    for (const cJSON *e = v->child; e; e = e->next, i++) {
        if (!cJSON_IsNumber(e) || !isfinite(e->valuedouble)) {
            got(g, e);
            return req_fail(c, path, "%s[%d] must be a finite number (%s)", path, i, g);
        }
        double d = e->valuedouble;
        if (d < lo || d > hi) {
            got(g, e);
            return req_fail(c, path, "%s[%d] must be in [%g, %g] (%s)", path, i, lo, hi, g);
        }
        out[i] = d;
    }
    return 0;
}

/* ---- camera -------------------------------------------------------------------------------- */

static const char *const camera_keys[] = {"projection", "azimuth", "elevation", "roll", "zoom",
                                          "fov",        "eye",     "center",    "up",   "view"};

static double dot3(const double a[3], const double b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static int parse_camera(pctx *c, const cJSON *o, cam_params *p) {
    static const char *const proj[] = {"orthographic", "perspective"};
    const cJSON *v;
    int k = 0;
    if (!cJSON_IsObject(o)) {
        char g[GOT_LEN];
        got(g, o);
        return req_fail(c, "camera", "camera must be an object (%s)", g);
    }
    if (check_keys(c, o, "camera", camera_keys, (int)(sizeof camera_keys / sizeof *camera_keys)))
        return -1;

    if ((v = item(o, "projection"))) {
        if (get_choice(c, v, "camera.projection", proj, 2, "orthographic, perspective", &k))
            return -1;
        p->projection = k == 0 ? CAM_ORTHO : CAM_PERSPECTIVE;
    }
    if ((v = item(o, "azimuth")) && get_number(c, v, "camera.azimuth", &p->azimuth)) return -1;
    if ((v = item(o, "elevation")) && get_number(c, v, "camera.elevation", &p->elevation))
        return -1;
    if ((v = item(o, "roll")) && get_number(c, v, "camera.roll", &p->roll)) return -1;
    if ((v = item(o, "zoom"))) {
        if (get_number(c, v, "camera.zoom", &p->zoom)) return -1;
        if (!(p->zoom > 0))
            return req_fail(c, "camera.zoom", "camera.zoom must be > 0 (got %.15g)", p->zoom);
    }
    if ((v = item(o, "fov"))) {
        if (get_number(c, v, "camera.fov", &p->fov)) return -1;
        if (!(p->fov > 0 && p->fov < 180))
            return req_fail(c, "camera.fov", "camera.fov must be in (0, 180) degrees (got %.15g)",
                            p->fov);
    }

    /* A named view: a pair of angles in the patient's frame (camera.h); the angles given with
     * it turn the camera from there. Whether the volume has patient axes is known only once it
     * is loaded (cam_setup says so then). */
    static const char *const views[] = {"anterior", "posterior", "left",
                                        "right",    "superior",  "inferior"};
    const cJSON *view = item(o, "view");
    if (view) {
        if (get_choice(c, view, "camera.view", views, 6,
                       "anterior, posterior, left, right, superior, inferior", &k))
            return -1;
        p->view = (cam_view)(CAM_VIEW_ANTERIOR + k);
    }

    /* eye/center: both or neither, and up with them (optional: by default the frame's up,
     * superior for a patient); then no angles and no view (they would be ignored, which is
     * worse than an error). */
    const cJSON *eye = item(o, "eye"), *center = item(o, "center"), *up = item(o, "up");
    if (!eye && !center && !up) return 0;
    static const char *const vec_names[] = {"eye", "center"};
    const cJSON *vecs[2] = {eye, center};
    for (int i = 0; i < 2; i++) {
        if (vecs[i]) continue;
        char path[64];
        req_path_key(path, "camera", vec_names[i]);
        return req_fail(c, path,
                        "%s is required when any of camera.eye, camera.center, camera.up is given",
                        path);
    }
    static const char *const angle_names[] = {"azimuth", "elevation", "roll", "view"};
    for (int i = 0; i < 4; i++) {
        if (!item(o, angle_names[i])) continue;
        char path[64];
        req_path_key(path, "camera", angle_names[i]);
        return req_fail(c, path, "%s cannot be combined with camera.eye/center/up", path);
    }
    double e[3], ce[3], u[3] = {0, 0, 0};
    if (get_vec(c, eye, "camera.eye", 3, -HUGE_VAL, HUGE_VAL, e) ||
        get_vec(c, center, "camera.center", 3, -HUGE_VAL, HUGE_VAL, ce) ||
        (up && get_vec(c, up, "camera.up", 3, -HUGE_VAL, HUGE_VAL, u)))
        return -1;
    /* Degenerate views are caught here too (cam_setup() checks again) so the user learns which
     * field is wrong. */
    double f[3] = {ce[0] - e[0], ce[1] - e[1], ce[2] - e[2]};
    double fl = sqrt(dot3(f, f)), ul = sqrt(dot3(u, u));
    if (!(fl > 0) || !isfinite(fl))
        return req_fail(c, "camera.center",
                        "camera.center must differ from camera.eye by a finite nonzero distance");
    if (up) {
        if (!(ul > 0) || !isfinite(ul))
            return req_fail(c, "camera.up", "camera.up must be a finite nonzero vector");
        for (int i = 0; i < 3; i++) {
            f[i] /= fl;
            u[i] /= ul;
        }
        double x[3] = {f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2],
                       f[0] * u[1] - f[1] * u[0]};
        if (!(sqrt(dot3(x, x)) > 1e-9))
            return req_fail(c, "camera.up", "camera.up must not be parallel to the view direction");
    }
    p->up_default = !up;
    p->explicit_eye = 1;
    memcpy(p->eye, e, sizeof e);
    memcpy(p->center, ce, sizeof ce);
    memcpy(p->up, u, sizeof u); /* normalized: same direction, friendlier for cam_setup */
    return 0;
}

/* ---- materials ----------------------------------------------------------------------------- */

/* A message from core/ (mat_set_init, tf_build) starts with the path at fault ("materials[2].range
 * overlaps ...", "transfer_function.opacity[3]: ..."): that path becomes the field. A message
 * that does not start with `whole` is put under it ("materials: ..."). */
static int fail_core(pctx *c, const char *msg, const char *whole) {
    size_t w = strlen(whole);
    if (strncmp(msg, whole, w) != 0) return req_fail(c, whole, "%s: %s", whole, msg);
    char path[64];
    size_t k = strspn(msg, "abcdefghijklmnopqrstuvwxyz_.[]0123456789");
    if (k >= sizeof path) k = sizeof path - 1;
    memcpy(path, msg, k);
    path[k] = '\0';
    return req_fail(c, path, "%s", msg);
}

static const char *const material_keys[] = {"range", "color", "extinction", "opacity"};

static int parse_material(pctx *c, const cJSON *o, int idx, mat *m) {
    char pre[64], path[64], g[GOT_LEN];
    const cJSON *v;
    snprintf(pre, sizeof pre, "materials[%d]", idx);
    if (!cJSON_IsObject(o)) {
        got(g, o);
        return req_fail(c, pre, "%s must be an object (%s)", pre, g);
    }
    if (check_keys(c, o, pre, material_keys, (int)(sizeof material_keys / sizeof *material_keys)))
        return -1;

    double r[2], col[3];
    req_path_key(path, pre, "range");
    if (!(v = item(o, "range"))) return req_fail(c, path, "%s is required ([lo, hi])", path);
    if (get_vec(c, v, path, 2, -HUGE_VAL, HUGE_VAL, r)) return -1;
    if (!(r[0] < r[1]))
        return req_fail(c, path, "%s must have lo < hi (got [%.15g, %.15g])", path, r[0], r[1]);

    req_path_key(path, pre, "color");
    if (!(v = item(o, "color"))) return req_fail(c, path, "%s is required ([r, g, b])", path);
    if (get_vec(c, v, path, 3, 0.0, 1.0, col)) return -1;

    const cJSON *ext = item(o, "extinction"), *op = item(o, "opacity");
    if (!ext == !op)
        return req_fail(c, pre, "%s must have exactly one of extinction, opacity (has %s)", pre,
                        ext ? "both" : "neither");
    double w = 0;
    if (ext) {
        req_path_key(path, pre, "extinction");
        if (get_number(c, ext, path, &w)) return -1;
        if (!(w >= 0)) return req_fail(c, path, "%s must be >= 0 (got %.15g)", path, w);
    } else {
        double a = 0;
        req_path_key(path, pre, "opacity");
        if (get_number(c, op, path, &a)) return -1;
        if (!(a >= 0 && a < 1))
            return req_fail(c, path, "%s must be in [0, 1) (got %.15g)", path, a);
        w = mat_extinction_from_opacity(a);
        if (!isfinite(w) || w < 0) /* a just below 1 is fine (w ~ 37); guard anyway */
            return req_fail(c, path, "%s gives no finite extinction (got %.15g)", path, a);
    }
    m->lo = r[0];
    m->hi = r[1];
    for (int i = 0; i < 3; i++) m->color[i] = (float)col[i];
    m->extinction = w;
    return 0;
}

/* The length of array a, field `field`, of 1..max `what`; -1 (error set, naming the count or
 * what a holds instead) otherwise. */
static int array_count(pctx *c, const cJSON *a, const char *field, int max, const char *what) {
    int n = cJSON_IsArray(a) ? cJSON_GetArraySize(a) : -1;
    if (n >= 1 && n <= max) return n;
    char g[GOT_LEN];
    if (n >= 0)
        snprintf(g, sizeof g, "got %d", n);
    else
        got(g, a);
    return req_fail(c, field, "%s must be an array of 1..%d %s (%s)", field, max, what, g);
}

static int parse_materials(pctx *c, const cJSON *a, proto_request *r) {
    int n = array_count(c, a, "materials", MAT_MAX, "materials");
    if (n < 0) return -1;
    int i = 0;
    for (const cJSON *e = a->child; e; e = e->next, i++)
        if (parse_material(c, e, i, &r->materials[i])) return -1;
    r->nmat = n;

    /* Overlap, checked here (n <= MAT_MAX, so pairwise is cheap) so the error names the later
     * material's range as the field. Ranges are (lo, hi]: [30, 100] and [100, 255] touch but
     * do not overlap. */
    for (int j = 1; j < n; j++)
        for (int k = 0; k < j; k++) {
            const mat *x = &r->materials[j], *y = &r->materials[k];
            if (x->lo < y->hi && y->lo < x->hi) {
                char path[64];
                snprintf(path, sizeof path, "materials[%d].range", j);
                return req_fail(c, path, "%s (%.15g, %.15g] overlaps materials[%d] (%.15g, %.15g]",
                                path, x->lo, x->hi, k, y->lo, y->hi);
            }
        }

    char merr[256];
    if (mat_set_init(&r->mats, r->materials, n, merr)) return fail_core(c, merr, "materials");
    return 0;
}

/* ---- transfer functions --------------------------------------------------------------------- */

/* One column of a control point: its name in messages and its range [lo, hi], or [lo, hi) when
 * hi_open. */
typedef struct pcol {
    const char *name;
    double lo, hi;
    int hi_open;
} pcol;

/* An array of 1..MAT_MAX control points, each an array of ncol (<= 4) finite numbers within
 * their columns' ranges: "transfer_function.color": [[v, r, g, b], ...]; a NULL a is the field
 * missing, which is an error (every caller's field is required). Point i's column k goes to
 * out[i][k]. The array is the field for its own shape, point i ("...opacity[2]") for anything
 * wrong inside it. The order of the values is left to tf_build(). */
static int get_points(pctx *c, const cJSON *a, const char *path, const pcol *col, int ncol,
                      double out[][4], int *n) {
    char g[GOT_LEN], shape[48];
    size_t sl = 0;
    for (int k = 0; k < ncol; k++)
        sl += (size_t)snprintf(shape + sl, sizeof shape - sl, "%s%s", k ? ", " : "[", col[k].name);
    snprintf(shape + sl, sizeof shape - sl, "]");
    if (!a) return req_fail(c, path, "%s is required ([%s, ...])", path, shape);
    int m = cJSON_IsArray(a) ? cJSON_GetArraySize(a) : -1;
    if (m < 1 || m > MAT_MAX) {
        if (m >= 0)
            snprintf(g, sizeof g, "got %d", m);
        else
            got(g, a);
        return req_fail(c, path, "%s must be an array of 1..%d points %s (%s)", path, MAT_MAX,
                        shape, g);
    }
    int i = 0;
    for (const cJSON *e = a->child; e; e = e->next, i++) {
        char pp[64];
        snprintf(pp, sizeof pp, "%s[%d]", path, i);
        if (get_vec(c, e, pp, ncol, -HUGE_VAL, HUGE_VAL, out[i])) return -1;
        for (int k = 0; k < ncol; k++) {
            double d = out[i][k];
            if (d < col[k].lo || d > col[k].hi || (col[k].hi_open && d == col[k].hi))
                return req_fail(c, pp, "%s: %s must be in [%g, %g%c (got %.15g)", pp, col[k].name,
                                col[k].lo, col[k].hi, col[k].hi_open ? ')' : ']', d);
        }
    }
    *n = m;
    return 0;
}

static const char *const tf_keys[] = {"color", "opacity", "unit_distance"};

/* "transfer_function" (and "gradient_opacity", g: NULL when not given) into r->tf, built into
 * r->mats. */
static int parse_tf(pctx *c, const cJSON *o, const cJSON *g, proto_request *r) {
    static const pcol color[] = {
        {"v", -HUGE_VAL, HUGE_VAL, 0}, {"r", 0, 1, 0}, {"g", 0, 1, 0}, {"b", 0, 1, 0}};
    static const pcol opacity[] = {{"v", -HUGE_VAL, HUGE_VAL, 0}, {"a", 0, 1, 0}};
    static const pcol grad[] = {{"g", 0, HUGE_VAL, 0}, {"factor", 0, 1, 0}};
    char gt[GOT_LEN];
    double p[MAT_MAX][4];
    const cJSON *v;
    tf_desc *t = &r->tf;
    if (!cJSON_IsObject(o)) {
        got(gt, o);
        return req_fail(c, "transfer_function",
                        "transfer_function must be an object {color, opacity, unit_distance} (%s)",
                        gt);
    }
    if (check_keys(c, o, "transfer_function", tf_keys, (int)(sizeof tf_keys / sizeof *tf_keys)))
        return -1;
    if (get_points(c, item(o, "color"), "transfer_function.color", color, 4, p, &t->ncolor))
        return -1;
    for (int i = 0; i < t->ncolor; i++) {
        t->color_v[i] = p[i][0];
        for (int k = 0; k < 3; k++) t->color[i][k] = (float)p[i][k + 1];
    }
    if (get_points(c, item(o, "opacity"), "transfer_function.opacity", opacity, 2, p, &t->nopacity))
        return -1;
    for (int i = 0; i < t->nopacity; i++) {
        t->opacity_v[i] = p[i][0];
        t->opacity[i] = p[i][1];
    }
    t->unit_distance = 1;
    if ((v = item(o, "unit_distance"))) {
        if (get_number(c, v, "transfer_function.unit_distance", &t->unit_distance)) return -1;
        if (!(t->unit_distance > 0))
            return req_fail(c, "transfer_function.unit_distance",
                            "transfer_function.unit_distance must be > 0 (got %.15g)",
                            t->unit_distance);
    }
    if (g) {
        if (get_points(c, g, "gradient_opacity", grad, 2, p, &t->ngrad)) return -1;
        for (int i = 0; i < t->ngrad; i++) {
            t->grad_g[i] = p[i][0];
            t->grad_f[i] = p[i][1];
        }
    }
    char terr[256];
    if (tf_build(&r->mats, t, terr))
        return fail_core(c, terr,
                         strncmp(terr, "gradient_opacity", 16) == 0 ? "gradient_opacity"
                                                                    : "transfer_function");
    r->has_tf = 1;
    return 0;
}

/* ---- mode, model, shading, clipping ---------------------------------------------------------- */

/* "mode" and "iso" (required by isosurface, refused by the other modes) into *o. */
static int parse_mode(pctx *c, const cJSON *root, rc_options *o) {
    char g[GOT_LEN];
    const cJSON *v = item(root, "mode"), *iso = item(root, "iso");
    if (v && (!cJSON_IsString(v) || !v->valuestring || rc_mode_parse(v->valuestring, &o->mode))) {
        got(g, v);
        return req_fail(c, "mode",
                        "mode must be one of composite, mip, minip, average, isosurface (%s)", g);
    }
    if (o->mode != RC_MODE_ISO) {
        if (iso)
            return req_fail(c, "iso", "iso is only for mode \"isosurface\" (mode is \"%s\")",
                            rc_mode_name(o->mode));
        return 0;
    }
    if (!iso)
        return req_fail(c, "iso", "iso is required for mode \"isosurface\" (the surface's value)");
    return get_number(c, iso, "iso", &o->iso);
}

/* The optical model: exactly one of materials and transfer_function (gradient_opacity only with
 * the latter); an isosurface may have neither, and then gets the empty model (request.h). After
 * parse_mode(). */
static int parse_model(pctx *c, const cJSON *root, proto_request *r) {
    const cJSON *m = item(root, "materials"), *t = item(root, "transfer_function"),
                *g = item(root, "gradient_opacity");
    if (m && t)
        return req_fail(c, "transfer_function",
                        "transfer_function cannot be combined with materials (give one of them)");
    if (g && !t)
        return req_fail(c, "gradient_opacity",
                        "gradient_opacity needs a transfer_function (materials have none)");
    if (m) return parse_materials(c, m, r);
    if (t) return parse_tf(c, t, g, r);
    if (r->opt.mode != RC_MODE_ISO)
        return req_fail(c, "materials",
                        "materials is required (or transfer_function; only mode \"isosurface\" may "
                        "have neither)");
    memset(&r->mats, 0, sizeof r->mats);
    r->mats.slot_mat[0] = MAT_GAP;
    return 0;
}

static const char *const shading_keys[] = {"ambient", "diffuse", "specular", "specular_power"};

/* "shading": true (on, with the defaults), false (off), or an object of coefficients (on; those
 * not given keep their defaults). */
static int parse_shading(pctx *c, const cJSON *v, rc_shading *s) {
    char g[GOT_LEN];
    if (cJSON_IsBool(v)) {
        s->on = cJSON_IsTrue(v) ? 1 : 0;
        return 0;
    }
    if (!cJSON_IsObject(v)) {
        got(g, v);
        return req_fail(c, "shading",
                        "shading must be true, false or an object {ambient, diffuse, specular, "
                        "specular_power} (%s)",
                        g);
    }
    const int nk = (int)(sizeof shading_keys / sizeof *shading_keys);
    if (check_keys(c, v, "shading", shading_keys, nk)) return -1;
    double *dst[] = {&s->ambient, &s->diffuse, &s->specular, &s->power};
    for (int i = 0; i < nk; i++) {
        const cJSON *e = item(v, shading_keys[i]);
        char path[64];
        req_path_key(path, "shading", shading_keys[i]);
        if (!e) continue;
        if (get_number(c, e, path, dst[i])) return -1;
        int power = dst[i] == &s->power;
        if (power ? !(*dst[i] > 0) : !(*dst[i] >= 0))
            return req_fail(c, path, "%s must be %s (got %.15g)", path, power ? "> 0" : ">= 0",
                            *dst[i]);
    }
    s->on = 1;
    return 0;
}

static const char *const plane_keys[] = {"point", "normal"};

/* "clip_planes": 1..RC_CLIP_MAX objects {point, normal}, both required, the normal of nonzero
 * finite length. */
static int parse_clip_planes(pctx *c, const cJSON *a, rc_clip *cl) {
    int n = array_count(c, a, "clip_planes", RC_CLIP_MAX, "planes {point, normal}");
    if (n < 0) return -1;
    char g[GOT_LEN];
    int i = 0;
    for (const cJSON *o = a->child; o; o = o->next, i++) {
        char pre[64], path[64];
        snprintf(pre, sizeof pre, "clip_planes[%d]", i);
        if (!cJSON_IsObject(o)) {
            got(g, o);
            return req_fail(c, pre, "%s must be an object {point, normal} (%s)", pre, g);
        }
        if (check_keys(c, o, pre, plane_keys, 2)) return -1;
        double *dst[2] = {cl->point[i], cl->normal[i]};
        for (int k = 0; k < 2; k++) {
            const cJSON *v = item(o, plane_keys[k]);
            req_path_key(path, pre, plane_keys[k]);
            if (!v) return req_fail(c, path, "%s is required ([x, y, z])", path);
            if (get_vec(c, v, path, 3, -HUGE_VAL, HUGE_VAL, dst[k])) return -1;
        }
        double l = sqrt(dot3(cl->normal[i], cl->normal[i]));
        if (!(l > 0) || !isfinite(l))
            return req_fail(c, path, "%s must be a nonzero vector of finite length", path);
    }
    cl->nplanes = n;
    return 0;
}

/* "crop": [x0, x1, y0, y1, z0, z1], finite, each low end below its high end. */
static int parse_crop(pctx *c, const cJSON *v, rc_clip *cl) {
    double b[6];
    if (get_vec(c, v, "crop", 6, -HUGE_VAL, HUGE_VAL, b)) return -1;
    for (int k = 0; k < 3; k++) {
        if (!(b[2 * k] < b[2 * k + 1]))
            return req_fail(c, "crop", "crop must have %c0 < %c1 (got %.15g, %.15g)", "xyz"[k],
                            "xyz"[k], b[2 * k], b[2 * k + 1]);
        cl->crop_lo[k] = b[2 * k];
        cl->crop_hi[k] = b[2 * k + 1];
    }
    cl->crop = 1;
    return 0;
}

/* Shading and clipping: the fields that change how the model is seen, not what it is. */
static int parse_look(pctx *c, const cJSON *root, rc_options *o) {
    const cJSON *v;
    if ((v = item(root, "shading")) && parse_shading(c, v, &o->shading)) return -1;
    if ((v = item(root, "clip_planes")) && parse_clip_planes(c, v, &o->clip)) return -1;
    if ((v = item(root, "crop")) && parse_crop(c, v, &o->clip)) return -1;
    return 0;
}

/* ---- the body ------------------------------------------------------------------------------ */

/* clang-format off */
static const char *const top_keys[] = {
    "volume", "width", "height", "camera", "materials", "background", "mode", "algorithm",
    "split", "step", "bisect_tol", "min_transmittance", "reuse", "tile_rows", "format",
    "quality", "response", "transfer_function", "gradient_opacity", "iso", "shading",
    "clip_planes", "crop", "timeout_ms"};
/* clang-format on */

/* Step 1: raw control characters, which JSON allows only escaped inside strings and cJSON would
 * take for whitespace anywhere. */
static int scan_control(pctx *c, const char *what, const char *s, size_t len) {
    for (size_t i = 0; i < len; i++) {
        unsigned char ch = (unsigned char)s[i];
        if (ch < 0x20 && ch != ' ' && ch != '\t' && ch != '\n' && ch != '\r')
            return req_fail(c, "", "%s: invalid JSON: control character 0x%02x at byte %zu", what,
                            ch, i);
    }
    return 0;
}

/* Step 3: the escape \u0000 in any string. Runs on text cJSON accepted, so quotes and escapes
 * are well formed and a simple state machine suffices. */
static int scan_nul_escape(pctx *c, const char *what, const char *s, size_t len) {
    int in_str = 0;
    for (size_t i = 0; i < len; i++) {
        if (!in_str) {
            if (s[i] == '"') in_str = 1;
            continue;
        }
        if (s[i] == '"') {
            in_str = 0;
        } else if (s[i] == '\\' && i + 1 < len) {
            if (s[i + 1] == 'u' && i + 5 < len && strncmp(s + i + 2, "0000", 4) == 0)
                return req_fail(c, "", "%s: strings must not contain \\u0000 (byte %zu)", what, i);
            i++; /* skip the escaped character; \uXXXX's hex digits are plain characters */
        }
    }
    return 0;
}

/* Steps 4 and 5: the one validation of a request object, whichever form it came in (a JSON body,
 * or the object proto_request_parse_query() builds from query parameters). *r holds defaults. */
int req_validate(pctx *c, const cJSON *root, proto_request *r) {
    const cJSON *v;
    char g[GOT_LEN];
    int k = 0;
    if (!cJSON_IsObject(root)) {
        got(g, root);
        return req_fail(c, "", "request body must be a JSON object (%s)", g);
    }
    if (check_keys(c, root, "", top_keys, (int)(sizeof top_keys / sizeof *top_keys))) return -1;

    if (!(v = item(root, "volume"))) return req_fail(c, "volume", "volume is required");
    if (!cJSON_IsString(v) || !v->valuestring) {
        got(g, v);
        return req_fail(c, "volume", "volume must be a string (%s)", g);
    }
    size_t vl = strlen(v->valuestring);
    if (vl == 0) return req_fail(c, "volume", "volume must not be empty");
    if (vl >= REQ_MAX_VOLUME)
        return req_fail(c, "volume", "volume must be shorter than %d bytes (got %zu)",
                        REQ_MAX_VOLUME, vl);
    for (size_t i = 0; i < vl; i++)
        if ((unsigned char)v->valuestring[i] < 0x20 || v->valuestring[i] == 0x7f)
            return req_fail(c, "volume", "volume must not contain control characters");
    memcpy(r->volume, v->valuestring, vl + 1);

    if (!(v = item(root, "width"))) return req_fail(c, "width", "width is required");
    if (get_whole(c, v, "width", 1, REQ_MAX_SIDE, &r->width)) return -1;
    if (!(v = item(root, "height"))) return req_fail(c, "height", "height is required");
    if (get_whole(c, v, "height", 1, REQ_MAX_SIDE, &r->height)) return -1;
    if ((long)r->width * r->height > REQ_MAX_PIXELS)
        return req_fail(c, "width", "width x height must be at most %ld pixels", REQ_MAX_PIXELS);

    if ((v = item(root, "camera")) && parse_camera(c, v, &r->camera)) return -1;

    if (parse_mode(c, root, &r->opt) || parse_model(c, root, r)) return -1;

    if ((v = item(root, "background"))) {
        double bg[4];
        if (get_vec(c, v, "background", 4, 0.0, 1.0, bg)) return -1;
        for (int i = 0; i < 4; i++) r->opt.background[i] = (float)bg[i];
    }
    if ((v = item(root, "algorithm"))) {
        if (!cJSON_IsString(v) || !v->valuestring ||
            rc_algorithm_parse(v->valuestring, &r->opt.algorithm)) {
            got(g, v);
            return req_fail(c, "algorithm",
                            "algorithm must be one of coherent, fixed, reference (%s)", g);
        }
    }
    if ((v = item(root, "split"))) {
        if (!cJSON_IsString(v) || !v->valuestring ||
            rc_split_parse(v->valuestring, &r->opt.split)) {
            got(g, v);
            return req_fail(c, "split", "split must be one of exact, bisect (%s)", g);
        }
    }
    if ((v = item(root, "step"))) {
        if (get_number(c, v, "step", &r->opt.step)) return -1;
        if (!(r->opt.step > 0))
            return req_fail(c, "step", "step must be > 0 (got %.15g)", r->opt.step);
    }
    if ((v = item(root, "bisect_tol"))) {
        if (get_number(c, v, "bisect_tol", &r->opt.bisect_tol)) return -1;
        if (!(r->opt.bisect_tol > 0))
            return req_fail(c, "bisect_tol", "bisect_tol must be > 0 (got %.15g)",
                            r->opt.bisect_tol);
    }
    if ((v = item(root, "min_transmittance"))) {
        double t = 0;
        if (get_number(c, v, "min_transmittance", &t)) return -1;
        if (!(t >= 0 && t < 1))
            return req_fail(c, "min_transmittance",
                            "min_transmittance must be in [0, 1) (got %.15g)", t);
        r->opt.min_transmittance = t;
    }
    if ((v = item(root, "reuse"))) {
        if (!cJSON_IsBool(v)) {
            got(g, v);
            return req_fail(c, "reuse", "reuse must be true or false (%s)", g);
        }
        r->opt.reuse = cJSON_IsTrue(v) ? 1 : 0;
    }
    /* Explicit 0 is an error, not "the default": a client that sends a number means it. */
    if ((v = item(root, "tile_rows")) && get_whole(c, v, "tile_rows", 1, r->height, &r->tile_rows))
        return -1;
    if ((v = item(root, "format"))) {
        if (!cJSON_IsString(v) || !v->valuestring ||
            proto_format_parse(v->valuestring, &r->format)) {
            got(g, v);
            return req_fail(c, "format", "format must be one of png, jpeg, exr, raw (%s)", g);
        }
        r->format_given = 1;
    }
    if ((v = item(root, "quality")) && get_whole(c, v, "quality", 1, 100, &r->quality)) return -1;
    if ((v = item(root, "response"))) {
        static const char *const resp[] = {"image", "json"};
        if (get_choice(c, v, "response", resp, 2, "image, json", &k)) return -1;
        r->response = k == 0 ? REQ_RESP_IMAGE : REQ_RESP_JSON;
    }
    if ((v = item(root, "timeout_ms")) &&
        get_whole(c, v, "timeout_ms", 1, REQ_MAX_TIMEOUT_MS, &r->timeout_ms))
        return -1;
    return parse_look(c, root, &r->opt);
}

void proto_request_default(proto_request *r) {
    memset(r, 0, sizeof *r);
    cam_params_default(&r->camera);
    rc_options_default(&r->opt);
    r->tile_rows = 0;
    r->format = REQ_FMT_PNG;
    r->format_given = 0;
    r->quality = 90;
    r->response = REQ_RESP_IMAGE;
}

/* Steps 1 to 3: the JSON text (`len` bytes, need not be NUL-terminated) into a cJSON tree the
 * caller deletes, or NULL with the error. `what` names the text in messages ("request body"). */
static cJSON *parse_text(pctx *c, const char *what, const char *json, size_t len) {
    if (!json) len = 0;
    size_t i = 0;
    while (i < len && (json[i] == ' ' || json[i] == '\t' || json[i] == '\n' || json[i] == '\r'))
        i++;
    if (i == len) return req_fail(c, "", "%s is empty", what), NULL;
    if (scan_control(c, what, json, len)) return NULL;
    if (len == (size_t)-1) return req_fail(c, "", "%s is too large", what), NULL;

    /* cJSON wants a NUL-terminated buffer for require_null_terminated to reject trailing
     * garbage; the caller's bytes need not be. */
    char *buf = malloc(len + 1);
    if (!buf) return req_fail(c, "", "%s: out of memory", what), NULL;
    memcpy(buf, json, len);
    buf[len] = '\0';

    const char *end = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(buf, len + 1, &end, 1);
    if (!root) {
        size_t off = end && end >= buf && end <= buf + len ? (size_t)(end - buf) : 0;
        char near[48];
        proto_sanitize(near, buf + off);
        near[16] = '\0'; /* a short excerpt is enough to spot the place */
        if (!near[0])
            req_fail(c, "", "%s: invalid JSON at byte %zu (unexpected end)", what, off);
        else
            req_fail(c, "", "%s: invalid JSON at byte %zu (near \"%s\")", what, off, near);
        free(buf);
        return NULL;
    }
    int rc = scan_nul_escape(c, what, buf, len);
    free(buf);
    if (rc) {
        cJSON_Delete(root);
        return NULL;
    }
    return root;
}

/* What every parse starts with: no error yet, *r at its defaults, the text parsed (NULL with the
 * error in c when it is not JSON that may be read). */
static cJSON *parse_begin(pctx *c, proto_request *r, const char *what, const char *json,
                          size_t len) {
    c->err[0] = '\0';
    c->field[0] = '\0';
    proto_request_default(r);
    return parse_text(c, what, json, len);
}

int proto_request_parse(const char *json, size_t len, proto_request *r, char err[256],
                        char field[64]) {
    pctx c = {err, field};
    cJSON *root = parse_begin(&c, r, "request body", json, len);
    if (!root) return -1;
    int rc = req_validate(&c, root, r);
    cJSON_Delete(root);
    return rc;
}

/* The body of POST /api/volumes/{id}/render: the path's id supplies "volume" when the body has
 * none, and must agree with it when it has one. */
int proto_request_parse_for(const char *json, size_t len, const char *id, proto_request *r,
                            char err[256], char field[64]) {
    pctx c = {err, field};
    cJSON *root = parse_begin(&c, r, "request body", json, len);
    if (!root) return -1;
    int rc = 0;
    if (cJSON_IsObject(root) && !item(root, "volume") &&
        !cJSON_AddStringToObject(root, "volume", id ? id : ""))
        rc = req_fail(&c, "", "out of memory");
    if (!rc) rc = req_validate(&c, root, r);
    cJSON_Delete(root);
    if (!rc && strcmp(r->volume, id ? id : "") != 0)
        rc = req_fail(&c, "volume",
                      "volume \"%.100s\" in the body differs from the path's \"%.100s\"", r->volume,
                      id ? id : "");
    return rc;
}

/* cohray-render's request: a preset's "name" taken off, and the size from the command line set
 * over the text's own, before the one validation. */
int proto_request_parse_cli(const char *json, size_t len, int preset, int width, int height,
                            proto_request *r, char err[256], char field[64]) {
    pctx c = {err, field};
    cJSON *root = parse_begin(&c, r, preset ? "preset" : "request body", json, len);
    if (!root) return -1;
    int rc = 0, names = 0;
    char g[GOT_LEN];
    if (preset && !cJSON_IsObject(root)) {
        got(g, root);
        rc = req_fail(&c, "", "preset must be a JSON object (%s)", g);
    } else if (cJSON_IsObject(root)) {
        cJSON *name = preset ? cJSON_GetObjectItemCaseSensitive(root, "name") : NULL;
        for (const cJSON *it = root->child; preset && it; it = it->next)
            names += it->string && !strcmp(it->string, "name");
        if (names > 1)
            rc = req_fail(&c, "name", "name: duplicate field");
        else if (name && !cJSON_IsString(name))
            rc = req_fail(&c, "name", "name must be a string (the preset's title)");
        else if (name)
            cJSON_DeleteItemFromObjectCaseSensitive(root, "name");
        const char *key[2] = {"width", "height"};
        int val[2] = {width, height};
        for (int i = 0; i < 2 && !rc; i++) {
            if (val[i] <= 0) continue;
            cJSON_DeleteItemFromObjectCaseSensitive(root, key[i]);
            if (!cJSON_AddNumberToObject(root, key[i], val[i]))
                rc = req_fail(&c, "", "out of memory");
        }
    }
    if (!rc) rc = req_validate(&c, root, r);
    cJSON_Delete(root);
    return rc;
}

/* ---- batch lines ----------------------------------------------------------------------------- */

static const char *const batch_keys[] = {"output", "request"};

/* A batch line's object: "output" (optional) into output[], "request" validated into *r. */
static int validate_batch_line(pctx *c, const cJSON *root, char output[PROTO_PATH_MAX],
                               proto_request *r) {
    const cJSON *v;
    char g[GOT_LEN];
    if (!cJSON_IsObject(root)) {
        got(g, root);
        return req_fail(
            c, "", "batch line must be a JSON object {\"output\": FILE, \"request\": {...}} (%s)",
            g);
    }
    if (check_keys(c, root, "", batch_keys, 2)) return -1;
    if ((v = item(root, "output"))) {
        if (!cJSON_IsString(v) || !v->valuestring) {
            got(g, v);
            return req_fail(c, "output", "output must be a string, the image file to write (%s)",
                            g);
        }
        size_t n = strlen(v->valuestring);
        if (n == 0) return req_fail(c, "output", "output must not be empty");
        if (n >= PROTO_PATH_MAX)
            return req_fail(c, "output", "output must be shorter than %d bytes", PROTO_PATH_MAX);
        memcpy(output, v->valuestring, n + 1);
    }
    if (!(v = item(root, "request")))
        return req_fail(c, "request", "request is required (the render request object)");
    if (!cJSON_IsObject(v)) {
        got(g, v);
        return req_fail(c, "request", "request must be a JSON object (%s)", g);
    }
    if (req_validate(c, v, r) == 0) return 0;
    /* The request's own paths, under "request": the field as it sits in the line. */
    char f[64], e[256];
    snprintf(f, sizeof f, "%s", c->field);
    snprintf(e, sizeof e, "%s", c->err);
    req_path_key(c->field, "request", f);
    snprintf(c->err, 256, "request%s%.*s", f[0] ? "." : ": ", 240, e);
    return -1;
}

int proto_batch_line_parse(const char *json, size_t len, char output[PROTO_PATH_MAX],
                           proto_request *r, char err[256], char field[64]) {
    pctx c = {err, field};
    output[0] = '\0';
    cJSON *root = parse_begin(&c, r, "batch line", json, len);
    if (!root) return -1;
    int rc = validate_batch_line(&c, root, output, r);
    cJSON_Delete(root);
    return rc;
}

/* ---- formats ------------------------------------------------------------------------------- */

const char *proto_format_name(req_format f) {
    switch (f) {
    case REQ_FMT_PNG:
        return "png";
    case REQ_FMT_JPEG:
        return "jpeg";
    case REQ_FMT_EXR:
        return "exr";
    case REQ_FMT_RAW:
        return "raw";
    }
    return "unknown";
}

int proto_format_parse(const char *s, req_format *f) {
    static const struct {
        const char *name;
        req_format f;
    } tab[] = {{"png", REQ_FMT_PNG}, {"jpeg", REQ_FMT_JPEG}, {"jpg", REQ_FMT_JPEG},
               {"exr", REQ_FMT_EXR}, {"raw", REQ_FMT_RAW},   {"f32", REQ_FMT_RAW}};
    if (!s) return -1;
    for (size_t i = 0; i < sizeof tab / sizeof *tab; i++)
        if (strcmp(s, tab[i].name) == 0) {
            *f = tab[i].f;
            return 0;
        }
    return -1;
}

const char *proto_format_mime(req_format f) {
    switch (f) {
    case REQ_FMT_PNG:
        return "image/png";
    case REQ_FMT_JPEG:
        return "image/jpeg";
    case REQ_FMT_EXR:
        return "image/x-exr";
    case REQ_FMT_RAW:
        return "application/octet-stream";
    }
    return "application/octet-stream";
}
