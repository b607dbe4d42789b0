/* test_request.c - proto/request (JSON -> proto_request, and cohray-render's batch lines),
 * proto/stats (stats JSON) and the depth of proto/reply's render JSON.
 *
 * The parser is the system's front door, so beside the good paths every malformed field is
 * tried and must be rejected with its path in `field` and in the message; every prefix of a
 * valid body and a sweep of single-byte corruptions must be rejected or accepted without a
 * crash (run under ASan/UBSan by `make asan`). The stats JSON is parsed back with cJSON. */
#include <cjson/cJSON.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../proto/reply.h"
#include "../proto/request.h"
#include "../proto/stats.h"
#include "check.h"

static const char *EXAMPLE =
    "{\"volume\": \"phantom:tangent:128\", \"width\": 512, \"height\": 512,\n"
    " \"camera\": {\"projection\": \"perspective\", \"azimuth\": 30, \"elevation\": 20, \"roll\": "
    "0,"
    " \"zoom\": 1, \"fov\": 30},\n"
    " \"materials\": [{\"range\": [30, 100], \"color\": [0.2, 0.4, 1.0], \"extinction\": 0.02},\n"
    "               {\"range\": [100, 255], \"color\": [1.0, 0.9, 0.6], \"opacity\": 0.18}],\n"
    " \"background\": [0, 0, 0, 1], \"algorithm\": \"coherent\", \"split\": \"exact\",\n"
    " \"step\": 0.5, \"tile_rows\": 8, \"format\": \"png\", \"quality\": 90}";

static proto_request R; /* ~5 KB: static keeps the test's stack small */

static int parse(const char *json, char err[256], char field[64]) {
    return proto_request_parse(json, strlen(json), &R, err, field);
}

/* ---- building variants of a minimal valid body --------------------------------------------- */

/* The minimal body's top-level members, each "key": value. */
static const char *const BASE[][2] = {
    {"volume", "\"phantom:tangent:64\""},
    {"width", "64"},
    {"height", "48"},
    {"materials", "[{\"range\": [30, 100], \"color\": [1, 1, 1], \"extinction\": 0.1}]"},
};

/* The minimal body without member `omit` (NULL: none), with `extra` members appended. */
static void build(char *out, size_t cap, const char *omit, const char *extra) {
    size_t n = 0;
    n += (size_t)snprintf(out + n, cap - n, "{");
    int first = 1;
    for (size_t i = 0; i < sizeof BASE / sizeof *BASE; i++) {
        if (omit && strcmp(omit, BASE[i][0]) == 0) continue;
        n += (size_t)snprintf(out + n, cap - n, "%s\"%s\": %s", first ? "" : ", ", BASE[i][0],
                              BASE[i][1]);
        first = 0;
    }
    if (extra && extra[0])
        n += (size_t)snprintf(out + n, cap - n, "%s%s", first ? "" : ", ", extra);
    snprintf(out + n, cap - n, "}");
}

/* Expects `json` to be rejected with field == want, the field named in the message, and
 * (if given) `part` in the message too. */
static void reject_json(int line, const char *json, size_t len, const char *want,
                        const char *part) {
    char err[256] = "", field[64] = "?";
    int rc = proto_request_parse(json, len, &R, err, field);
    CHECK(rc == -1, "line %d: accepted: %.*s", line, (int)len, json);
    CHECK(strcmp(field, want) == 0, "line %d: field \"%s\", want \"%s\" (err: %s)", line, field,
          want, err);
    CHECK(err[0] != '\0', "line %d: empty message", line);
    if (want[0])
        CHECK(strstr(err, want) != NULL, "line %d: message does not name %s: %s", line, want, err);
    if (part)
        CHECK(strstr(err, part) != NULL, "line %d: message lacks \"%s\": %s", line, part, err);
}

/* BAD(omit, extra, field, part): the minimal body, changed, must fail on `field`. */
#define BAD(omit, extra, want, part)                                                               \
    do {                                                                                           \
        char b_[4096];                                                                             \
        build(b_, sizeof b_, omit, extra);                                                         \
        reject_json(__LINE__, b_, strlen(b_), want, part);                                         \
    } while (0)
/* BADJ(json, field, part): literal body. */
#define BADJ(json, want, part) reject_json(__LINE__, json, strlen(json), want, part)

static int accept_extra(int line, const char *omit, const char *extra) {
    char b[4096], err[256] = "", field[64] = "";
    build(b, sizeof b, omit, extra);
    int rc = parse(b, err, field);
    CHECK(rc == 0, "line %d: rejected (%s: %s): %s", line, field, err, b);
    return rc;
}
#define GOOD(omit, extra) accept_extra(__LINE__, omit, extra)

/* ---- good paths ---------------------------------------------------------------------------- */

static void test_example(void) {
    char err[256], field[64];
    int rc = parse(EXAMPLE, err, field);
    CHECK(rc == 0, "example rejected: %s (%s)", err, field);
    if (rc) return;
    CHECK(strcmp(R.volume, "phantom:tangent:128") == 0, "volume %s", R.volume);
    CHECK(R.width == 512 && R.height == 512, "size %dx%d", R.width, R.height);
    CHECK(R.camera.projection == CAM_PERSPECTIVE, "projection");
    CHECK_NEAR(R.camera.azimuth, 30, 0, "azimuth");
    CHECK_NEAR(R.camera.elevation, 20, 0, "elevation");
    CHECK_NEAR(R.camera.roll, 0, 0, "roll");
    CHECK_NEAR(R.camera.zoom, 1, 0, "zoom");
    CHECK_NEAR(R.camera.fov, 30, 0, "fov");
    CHECK(R.camera.explicit_eye == 0, "explicit_eye");
    CHECK(R.nmat == 2, "nmat %d", R.nmat);
    CHECK_NEAR(R.materials[0].lo, 30, 0, "m0 lo");
    CHECK_NEAR(R.materials[0].hi, 100, 0, "m0 hi");
    CHECK_NEAR(R.materials[0].color[0], 0.2f, 0, "m0 r");
    CHECK_NEAR(R.materials[0].color[1], 0.4f, 0, "m0 g");
    CHECK_NEAR(R.materials[0].color[2], 1.0f, 0, "m0 b");
    CHECK_NEAR(R.materials[0].extinction, 0.02, 0, "m0 extinction");
    CHECK_NEAR(R.materials[1].lo, 100, 0, "m1 lo");
    CHECK_NEAR(R.materials[1].hi, 255, 0, "m1 hi");
    CHECK_NEAR(R.materials[1].color[1], 0.9f, 0, "m1 g");
    CHECK_NEAR(R.materials[1].extinction, -log(0.82), 1e-15, "m1 extinction from opacity 0.18");
    CHECK(R.mats.n == 2, "mats.n %d", R.mats.n);
    CHECK(R.mats.nb == 3, "mats.nb %d (30, 100, 255)", R.mats.nb);
    CHECK(mat_of(&R.mats, 50) == 0 && mat_of(&R.mats, 100) == 0 && mat_of(&R.mats, 101) == 1 &&
              mat_of(&R.mats, 20) == -1,
          "material lookup");
    for (int i = 0; i < 3; i++) CHECK(R.opt.background[i] == 0.0f, "background[%d]", i);
    CHECK(R.opt.background[3] == 1.0f, "background alpha");
    CHECK(R.opt.algorithm == RC_COHERENT, "algorithm");
    CHECK(R.opt.split == RC_SPLIT_EXACT, "split");
    CHECK_NEAR(R.opt.step, 0.5, 0, "step");
    CHECK(R.tile_rows == 8, "tile_rows %d", R.tile_rows);
    CHECK(R.format == REQ_FMT_PNG && R.format_given == 1, "format");
    CHECK(R.quality == 90, "quality");
    CHECK(R.response == REQ_RESP_IMAGE, "response");

    /* The body need not be NUL-terminated: bytes past len are not read. */
    size_t n = strlen(EXAMPLE);
    char *buf = malloc(n + 8);
    memcpy(buf, EXAMPLE, n);
    memcpy(buf + n, "garbage!", 8); /* no NUL anywhere */
    rc = proto_request_parse(buf, n, &R, err, field);
    CHECK(rc == 0, "unterminated buffer rejected: %s", err);
    free(buf);
}

static void test_defaults(void) {
    char b[4096], err[256], field[64];
    build(b, sizeof b, NULL, NULL);
    int rc = parse(b, err, field);
    CHECK(rc == 0, "minimal body rejected: %s (%s)", err, field);
    if (rc) return;
    CHECK(R.camera.projection == CAM_ORTHO, "default projection");
    CHECK(R.camera.azimuth == 0 && R.camera.elevation == 0 && R.camera.roll == 0, "angles");
    CHECK(R.camera.zoom == 1 && R.camera.fov == 30, "zoom %g fov %g", R.camera.zoom, R.camera.fov);
    CHECK(R.camera.explicit_eye == 0, "explicit_eye");
    CHECK(R.opt.algorithm == RC_COHERENT && R.opt.split == RC_SPLIT_EXACT, "algorithm/split");
    CHECK_NEAR(R.opt.step, 0.5, 0, "default step");
    CHECK_NEAR(R.opt.bisect_tol, 0.01, 0, "default bisect_tol");
    CHECK_NEAR(R.opt.min_transmittance, RC_DEFAULT_MIN_TRANSMITTANCE, 0, "min_transmittance");
    CHECK(R.opt.reuse == 0, "default reuse (off: rc_options_default says why)");
    CHECK(R.opt.background[0] == 0 && R.opt.background[1] == 0 && R.opt.background[2] == 0 &&
              R.opt.background[3] == 1,
          "default background");
    CHECK(R.tile_rows == 0, "tile_rows not given -> 0");
    CHECK(R.format == REQ_FMT_PNG && R.format_given == 0, "default format");
    CHECK(R.quality == 90, "default quality");
    CHECK(R.response == REQ_RESP_IMAGE, "default response");

    /* proto_request_default() gives the same. */
    proto_request d;
    proto_request_default(&d);
    CHECK(d.camera.zoom == 1 && d.quality == 90 && d.format == REQ_FMT_PNG && d.tile_rows == 0 &&
              d.opt.reuse == 0 && d.opt.step == 0.5 && d.opt.background[3] == 1,
          "proto_request_default");
}

static void test_options(void) {
    if (GOOD(NULL, "\"algorithm\": \"fixed\", \"split\": \"bisect\", \"step\": 0.25, "
                   "\"bisect_tol\": 0.001, \"min_transmittance\": 0, \"reuse\": false, "
                   "\"response\": \"json\", \"mode\": \"composite\", \"format\": \"jpg\", "
                   "\"quality\": 1, \"tile_rows\": 48, \"background\": [1, 0.5, 0, 0]") == 0) {
        CHECK(R.opt.algorithm == RC_FIXED && R.opt.split == RC_SPLIT_BISECT, "algorithm/split");
        CHECK(R.opt.step == 0.25 && R.opt.bisect_tol == 0.001, "step/bisect_tol");
        CHECK(R.opt.min_transmittance == 0 && R.opt.reuse == 0, "min_transmittance/reuse");
        CHECK(R.response == REQ_RESP_JSON, "response json");
        CHECK(R.format == REQ_FMT_JPEG && R.format_given, "jpg -> jpeg");
        CHECK(R.quality == 1 && R.tile_rows == 48, "quality/tile_rows");
        CHECK(R.opt.background[0] == 1 && R.opt.background[1] == 0.5f && R.opt.background[3] == 0,
              "background");
    }
    if (GOOD(NULL, "\"algorithm\": \"reference\", \"reuse\": true, \"quality\": 100, "
                   "\"format\": \"exr\", \"min_transmittance\": 0.5, \"tile_rows\": 1") == 0) {
        CHECK(R.opt.algorithm == RC_REFERENCE && R.opt.reuse == 1, "reference");
        CHECK(R.format == REQ_FMT_EXR && R.quality == 100 && R.tile_rows == 1, "exr");
    }
    if (GOOD(NULL, "\"format\": \"raw\"") == 0) CHECK(R.format == REQ_FMT_RAW, "raw");
    if (GOOD(NULL, "\"format\": \"f32\"") == 0) CHECK(R.format == REQ_FMT_RAW, "f32 -> raw");
    /* The largest frame (BASE has width and height, so a literal body). */
    {
        char b[4096], err[256], field[64];
        snprintf(b, sizeof b,
                 "{\"volume\": \"v\", \"width\": 8192, \"height\": 8192, \"materials\": "
                 "[{\"range\": [0, 1], \"color\": [0, 0, 0], \"extinction\": 0}]}");
        CHECK(parse(b, err, field) == 0, "8192x8192 rejected: %s", err);
        CHECK(R.width == 8192 && R.height == 8192, "max size");
        CHECK(R.materials[0].extinction == 0, "extinction 0 allowed");
    }

    /* Explicit eye/center/up. */
    if (GOOD(NULL, "\"camera\": {\"projection\": \"orthographic\", \"eye\": [0, 0, 100], "
                   "\"center\": [1, 2, 3], \"up\": [0, 2, 0], \"zoom\": 2}") == 0) {
        CHECK(R.camera.explicit_eye == 1, "explicit_eye set");
        CHECK(R.camera.projection == CAM_ORTHO && R.camera.zoom == 2, "projection/zoom");
        CHECK(R.camera.eye[2] == 100 && R.camera.center[0] == 1 && R.camera.center[2] == 3,
              "eye/center");
        CHECK_NEAR(R.camera.up[1], 1, 1e-15, "up normalized");
    }

    /* Materials given out of order are fine; the set is sorted; the order kept in materials[]. */
    if (GOOD("materials", "\"materials\": [{\"range\": [100, 200], \"color\": [1, 0, 0], "
                          "\"opacity\": 0}, {\"range\": [-5, 10], \"color\": [0, 1, 0], "
                          "\"extinction\": 1e300}]") == 0) {
        CHECK(R.nmat == 2 && R.materials[0].lo == 100 && R.materials[1].lo == -5, "caller order");
        CHECK(R.mats.m[0].lo == -5 && R.mats.m[1].lo == 100, "set sorted");
        CHECK(R.materials[0].extinction == 0, "opacity 0 -> extinction 0");
    }
    /* Opacity just below 1 still gives a finite extinction. */
    if (GOOD("materials", "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], "
                          "\"opacity\": 0.9999999999999999}]") == 0)
        CHECK(isfinite(R.materials[0].extinction) && R.materials[0].extinction > 30,
              "opacity ~1 -> %g", R.materials[0].extinction);

    /* 32 materials is the maximum. */
    {
        char m[4096], extra[4200];
        size_t n = 0;
        for (int i = 0; i < MAT_MAX; i++)
            n +=
                (size_t)snprintf(m + n, sizeof m - n,
                                 "%s{\"range\": [%d, %d], \"color\": [0, 0, 0], \"extinction\": 1}",
                                 i ? ", " : "", i, i + 1);
        snprintf(extra, sizeof extra, "\"materials\": [%s]", m);
        if (GOOD("materials", extra) == 0) CHECK(R.nmat == MAT_MAX, "nmat %d", R.nmat);
    }
    /* Whitespace around the body is fine. */
    {
        char err[256], field[64];
        CHECK(parse(" \n\t{\"volume\":\"v\",\"width\":1,\"height\":1,\"materials\":[{\"range\":"
                    "[0,1],\"color\":[0,0,0],\"extinction\":1}]} \r\n",
                    err, field) == 0,
              "whitespace: %s", err);
    }
}

/* ---- transfer functions, modes, shading, clipping ------------------------------------------ */

/* A transfer function: two ramps and a step, as VTK would take it. */
#define TF_OK                                                                                      \
    "\"transfer_function\": {\"color\": [[0, 0, 0, 0], [100, 1, 0.5, 0.25], [200, 1, 1, 1]], "     \
    "\"opacity\": [[20, 0], [100, 0.5], [100, 0.25], [250, 0.9]]"

static void test_transfer_function(void) {
    const char *M = "materials";
    if (GOOD(M, TF_OK "}") == 0) {
        CHECK(R.has_tf == 1 && R.nmat == 0, "has_tf %d nmat %d", R.has_tf, R.nmat);
        CHECK(R.tf.ncolor == 3 && R.tf.nopacity == 4 && R.tf.ngrad == 0, "counts %d %d %d",
              R.tf.ncolor, R.tf.nopacity, R.tf.ngrad);
        CHECK(R.tf.color_v[1] == 100 && R.tf.color[1][0] == 1 && R.tf.color[1][1] == 0.5f &&
                  R.tf.color[1][2] == 0.25f,
              "color[1]");
        CHECK(R.tf.opacity_v[2] == 100 && R.tf.opacity[2] == 0.25 && R.tf.opacity[3] == 0.9,
              "opacity");
        CHECK(R.tf.unit_distance == 1, "unit_distance defaults to 1: %g", R.tf.unit_distance);
        CHECK(R.mats.from_tf == 1 && R.mats.unit_distance == 1, "built by tf_build");
        /* Boundaries: 0, 20, 100, 200, 250. */
        CHECK(R.mats.nb == 5 && R.mats.bd[0] == 0 && R.mats.bd[2] == 100 && R.mats.bd[4] == 250,
              "boundaries: nb %d", R.mats.nb);
        CHECK(R.mats.slot_mat[1] == MAT_GAP && R.mats.slot_mat[2] == MAT_RAMP, "slots");
        float rgb[3];
        double a, w;
        tf_eval(&R.mats, 60, rgb, &a, &w);
        CHECK_NEAR(a, 0.25, 1e-15, "opacity at 60");
        CHECK_NEAR(rgb[0], 0.6, 1e-6, "red at 60");
        tf_eval(&R.mats, 100, rgb, &a, &w);
        CHECK_NEAR(a, 0.5, 1e-15, "the step's value belongs below");
    }
    if (GOOD(M, TF_OK ", \"unit_distance\": 2.5}, \"gradient_opacity\": [[0, 0], [10, 1]]") == 0) {
        CHECK(R.tf.unit_distance == 2.5 && R.mats.unit_distance == 2.5, "unit_distance");
        CHECK(R.tf.ngrad == 2 && R.tf.grad_g[1] == 10 && R.tf.grad_f[1] == 1, "gradient points");
        CHECK(R.mats.ngrad == 2 && tf_gradient_factor(&R.mats, 5) == 0.5, "gradient factor");
    }
    /* One point each, a constant: one slot each side, and 32 points are the limit. */
    if (GOOD(M, "\"transfer_function\": {\"color\": [[5, 1, 1, 1]], \"opacity\": [[7, 0.5]]}") == 0)
        CHECK(R.mats.nb == 2 && R.mats.n == 3, "constant: nb %d n %d", R.mats.nb, R.mats.n);
    {
        char pts[2048], extra[2200];
        size_t n = 0;
        for (int i = 0; i < MAT_MAX; i++)
            n += (size_t)snprintf(pts + n, sizeof pts - n, "%s[%d, 0.5]", i ? ", " : "", i);
        snprintf(extra, sizeof extra,
                 "\"transfer_function\": {\"color\": [[0, 1, 1, 1]], \"opacity\": [%s]}", pts);
        if (GOOD(M, extra) == 0) CHECK(R.tf.nopacity == MAT_MAX, "32 points");
        snprintf(extra, sizeof extra,
                 "\"transfer_function\": {\"color\": [[0, 1, 1, 1]], \"opacity\": [%s, [99, 0]]}",
                 pts);
        BAD(M, extra, "transfer_function.opacity", "got 33");
    }

    /* One model, exactly. */
    BAD(NULL, TF_OK "}", "transfer_function", "cannot be combined with materials");
    BAD(M, NULL, "materials", "required");
    BAD(M, "\"gradient_opacity\": [[0, 1]]", "gradient_opacity", "needs a transfer_function");
    BAD(NULL, "\"gradient_opacity\": [[0, 1]]", "gradient_opacity", "needs a transfer_function");

    /* The object. */
    BAD(M, "\"transfer_function\": [[0, 1, 1, 1]]", "transfer_function", "object");
    BAD(M, "\"transfer_function\": {\"opacity\": [[0, 0.5]]}", "transfer_function.color",
        "transfer_function.color is required ([[v, r, g, b], ...])");
    BAD(M, "\"transfer_function\": {\"color\": [[0, 1, 1, 1]]}", "transfer_function.opacity",
        "transfer_function.opacity is required ([[v, a], ...])");
    BAD(M, TF_OK ", \"colour\": []}", "transfer_function.colour", "did you mean \"color\"");
    BAD(M, TF_OK ", \"unit_distance\": 1, \"unit_distance\": 2}", "transfer_function.unit_distance",
        "duplicate");
    BAD(M, TF_OK ", \"unit_distance\": 0}", "transfer_function.unit_distance", "> 0");
    BAD(M, TF_OK ", \"unit_distance\": -1}", "transfer_function.unit_distance", "> 0");
    BAD(M, TF_OK ", \"unit_distance\": 1e999}", "transfer_function.unit_distance", "finite");
    BAD(M, TF_OK ", \"unit_distance\": \"1\"}", "transfer_function.unit_distance", "number");

    /* The points: the array's shape, then each point's. */
#define TFC(c) "\"transfer_function\": {\"color\": " c ", \"opacity\": [[0, 0.5]]}"
#define TFO(o) "\"transfer_function\": {\"color\": [[0, 1, 1, 1]], \"opacity\": " o "}"
    BAD(M, TFC("[]"), "transfer_function.color", "1..32 points [v, r, g, b] (got 0)");
    BAD(M, TFC("{}"), "transfer_function.color", "got an object");
    BAD(M, TFC("[0, 1, 1, 1]"), "transfer_function.color[0]", "4 numbers");
    BAD(M, TFC("[[0, 1, 1, 1], [1, 1, 1]]"), "transfer_function.color[1]", "4 numbers (got 3)");
    BAD(M, TFC("[[0, 1, 1, 1, 1]]"), "transfer_function.color[0]", "got 5");
    BAD(M, TFC("[[0, 1, \"x\", 1]]"), "transfer_function.color[0]",
        "transfer_function.color[0][2] must be a finite number");
    BAD(M, TFC("[[1e999, 1, 1, 1]]"), "transfer_function.color[0]", "finite");
    BAD(M, TFC("[[0, 1, 1, 1], [1, 1.5, 1, 1]]"), "transfer_function.color[1]",
        "r must be in [0, 1] (got 1.5)");
    BAD(M, TFC("[[0, 1, 1, -0.25]]"), "transfer_function.color[0]", "b must be in [0, 1]");
    BAD(M, TFC("[[0, 1, 1, 1], [-1, 1, 1, 1]]"), "transfer_function.color[1]", "must not decrease");
    BAD(M, TFC("[[0, 1, 1, 1], [0, 1, 1, 1], [0, 0, 0, 0]]"), "transfer_function.color[2]",
        "at most two points");
    BAD(M, TFO("[[0, 0.5], [1, 1.5]]"), "transfer_function.opacity[1]",
        "a must be in [0, 1] (got 1.5)");
    BAD(M, TFO("[[0, -0.1]]"), "transfer_function.opacity[0]", "a must be in [0, 1]");
    BAD(M, TFO("[[0]]"), "transfer_function.opacity[0]", "2 numbers");
    BAD(M, TFO("[[0, 0.5], [null, 0.5]]"), "transfer_function.opacity[1]", "null");
    BAD(M, TFO("[[5, 0.5], [4, 0.5]]"), "transfer_function.opacity[1]", "must not decrease");
    BAD(M, TFO("\"0,0.5\""), "transfer_function.opacity", "got \"0,0.5\"");
#undef TFC
#undef TFO

    /* Gradient opacity. */
#define GO(g) TF_OK "}, \"gradient_opacity\": " g
    BAD(M, GO("[]"), "gradient_opacity", "1..32 points [g, factor] (got 0)");
    BAD(M, GO("[[0, 1], [1]]"), "gradient_opacity[1]", "2 numbers");
    BAD(M, GO("[[-1, 1]]"), "gradient_opacity[0]", "g must be in [0, inf]");
    BAD(M, GO("[[0, 1.5]]"), "gradient_opacity[0]", "factor must be in [0, 1]");
    BAD(M, GO("[[0, 0], [0, 1]]"), "gradient_opacity[1]", "increase");
    BAD(M, GO("[[2, 0], [1, 1]]"), "gradient_opacity[1]", "increase");
    BAD(M, GO("[[0, 1e999]]"), "gradient_opacity[0]", "finite");
    BAD(M, GO("0.5"), "gradient_opacity", "array");
#undef GO
}

/* Materials and the transfer function made of the same constant pieces (opacity, unit distance
 * 1) give the renderer the same slots, bit for bit: what bit-identical images rest on. */
static void same_slots(int line, const mat_set *a, const mat_set *b) {
    int d = a->nb != b->nb || a->n != b->n;
    for (int k = 0; !d && k < a->nb; k++) d |= a->bd[k] != b->bd[k] || a->b[k] != b->b[k];
    for (int k = 0; !d && k <= a->nb; k++) d |= a->slot_mat[k] != b->slot_mat[k];
    for (int i = 0; !d && i < a->n; i++)
        d |= a->m[i].lo != b->m[i].lo || a->m[i].hi != b->m[i].hi ||
             memcmp(a->m[i].color, b->m[i].color, sizeof a->m[i].color) != 0 ||
             a->m[i].extinction != b->m[i].extinction;
    CHECK(!d, "line %d: the transfer function's slots differ from the materials'", line);
}

static void test_tf_as_materials(void) {
    static const struct {
        const char *materials, *tf;
    } pairs[] = {
        /* Touching ranges: a step from one to the other. */
        {"[{\"range\": [30, 100], \"color\": [0.2, 0.4, 1.0], \"opacity\": 0.3}, "
         "{\"range\": [100, 255], \"color\": [1.0, 0.9, 0.6], \"opacity\": 0.18}]",
         "{\"color\": [[30, 0.2, 0.4, 1.0], [100, 0.2, 0.4, 1.0], [100, 1.0, 0.9, 0.6], "
         "[255, 1.0, 0.9, 0.6]], \"opacity\": [[30, 0], [30, 0.3], [100, 0.3], [100, 0.18], "
         "[255, 0.18], [255, 0]]}"},
        /* A gap between them, where the colour runs from one to the other at opacity 0. */
        {"[{\"range\": [-5, 10], \"color\": [0, 1, 0], \"opacity\": 0.9}, "
         "{\"range\": [20, 30], \"color\": [1, 0, 0.5], \"opacity\": 0.01}]",
         "{\"color\": [[-5, 0, 1, 0], [10, 0, 1, 0], [20, 1, 0, 0.5], [30, 1, 0, 0.5]], "
         "\"opacity\": [[-5, 0], [-5, 0.9], [10, 0.9], [10, 0], [20, 0], [20, 0.01], [30, 0.01], "
         "[30, 0]]}"},
    };
    for (size_t i = 0; i < sizeof pairs / sizeof *pairs; i++) {
        char b[4096], extra[2048], err[256], field[64];
        snprintf(extra, sizeof extra, "\"materials\": %s", pairs[i].materials);
        build(b, sizeof b, "materials", extra);
        if (parse(b, err, field)) {
            CHECK(0, "pair %zu: materials rejected: %s", i, err);
            continue;
        }
        mat_set m = R.mats;
        snprintf(extra, sizeof extra, "\"transfer_function\": %s", pairs[i].tf);
        build(b, sizeof b, "materials", extra);
        if (parse(b, err, field)) {
            CHECK(0, "pair %zu: transfer function rejected: %s", i, err);
            continue;
        }
        same_slots(__LINE__, &m, &R.mats);
    }
}

static void test_modes(void) {
    static const char *const names[] = {"composite", "mip", "minip", "average"};
    static const rc_mode modes[] = {RC_MODE_COMPOSITE, RC_MODE_MIP, RC_MODE_MINIP, RC_MODE_AVERAGE};
    for (int i = 0; i < 4; i++) {
        char extra[512];
        snprintf(extra, sizeof extra, "\"mode\": \"%s\"", names[i]);
        if (GOOD(NULL, extra) == 0) CHECK(R.opt.mode == modes[i], "mode %s", names[i]);
        /* With a transfer function too; without a model, no. */
        snprintf(extra, sizeof extra, "\"mode\": \"%s\", " TF_OK "}", names[i]);
        if (GOOD("materials", extra) == 0) CHECK(R.opt.mode == modes[i] && R.has_tf, "tf");
        snprintf(extra, sizeof extra, "\"mode\": \"%s\"", names[i]);
        BAD("materials", extra, "materials", "only mode \"isosurface\" may have neither");
        snprintf(extra, sizeof extra, "\"mode\": \"%s\", \"iso\": 50", names[i]);
        BAD(NULL, extra, "iso", "only for mode \"isosurface\"");
    }
    if (GOOD(NULL, NULL) == 0) CHECK(R.opt.mode == RC_MODE_COMPOSITE, "default mode");
    BAD(NULL, "\"iso\": 50", "iso", "(mode is \"composite\")");

    /* Isosurface: iso required; any model, or none. */
    if (GOOD(NULL, "\"mode\": \"isosurface\", \"iso\": -12.5") == 0)
        CHECK(R.opt.mode == RC_MODE_ISO && R.opt.iso == -12.5 && R.nmat == 1, "iso, materials");
    if (GOOD("materials", "\"mode\": \"isosurface\", \"iso\": 80, " TF_OK "}") == 0)
        CHECK(R.opt.iso == 80 && R.has_tf && R.mats.from_tf, "iso, transfer function");
    if (GOOD("materials", "\"mode\": \"isosurface\", \"iso\": 80") == 0) {
        CHECK(R.nmat == 0 && !R.has_tf, "no model");
        CHECK(R.mats.n == 0 && R.mats.nb == 0 && R.mats.slot_mat[0] == MAT_GAP && !R.mats.from_tf &&
                  mat_of(&R.mats, 80) == MAT_GAP,
              "the empty model");
    }
    BAD(NULL, "\"mode\": \"isosurface\"", "iso", "required");
    BAD(NULL, "\"mode\": \"isosurface\", \"iso\": \"80\"", "iso", "number");
    BAD(NULL, "\"mode\": \"isosurface\", \"iso\": 1e999", "iso", "finite");
    BAD(NULL, "\"mode\": \"isosurface\", \"iso\": null", "iso", "got null");
    BAD(NULL, "\"mode\": \"isosurface\", \"iso\": 1, " TF_OK "}", "transfer_function",
        "cannot be combined");
    BAD("materials", "\"mode\": \"isosurface\", \"iso\": 1, \"gradient_opacity\": [[0, 1]]",
        "gradient_opacity", "needs");
    BAD(NULL, "\"mode\": \"iso\"", "mode", "isosurface");
    BAD(NULL, "\"mode\": null", "mode", "got null");
}

static void test_shading(void) {
    if (GOOD(NULL, NULL) == 0)
        CHECK(R.opt.shading.on == 0 && R.opt.shading.ambient == 0.1 &&
                  R.opt.shading.diffuse == 0.7 && R.opt.shading.specular == 0.2 &&
                  R.opt.shading.power == 10,
              "default: off, VTK's coefficients");
    if (GOOD(NULL, "\"shading\": true") == 0)
        CHECK(R.opt.shading.on == 1 && R.opt.shading.ambient == 0.1 && R.opt.shading.power == 10,
              "true: VTK's defaults");
    if (GOOD(NULL, "\"shading\": false") == 0) CHECK(R.opt.shading.on == 0, "false");
    if (GOOD(NULL, "\"shading\": {}") == 0)
        CHECK(R.opt.shading.on == 1 && R.opt.shading.diffuse == 0.7, "{}: on, defaults");
    if (GOOD(NULL, "\"shading\": {\"ambient\": 0.3}") == 0)
        CHECK(R.opt.shading.on == 1 && R.opt.shading.ambient == 0.3 &&
                  R.opt.shading.diffuse == 0.7 && R.opt.shading.specular == 0.2 &&
                  R.opt.shading.power == 10,
              "one coefficient, the rest default");
    if (GOOD(NULL, "\"shading\": {\"ambient\": 0, \"diffuse\": 2, \"specular\": 0, "
                   "\"specular_power\": 0.5}") == 0)
        CHECK(R.opt.shading.on == 1 && R.opt.shading.ambient == 0 && R.opt.shading.diffuse == 2 &&
                  R.opt.shading.specular == 0 && R.opt.shading.power == 0.5,
              "all four");
    BAD(NULL, "\"shading\": 1", "shading", "true, false or an object");
    BAD(NULL, "\"shading\": \"on\"", "shading", "got \"on\"");
    BAD(NULL, "\"shading\": null", "shading", "got null");
    BAD(NULL, "\"shading\": [0.1, 0.7]", "shading", "got an array");
    BAD(NULL, "\"shading\": {\"ambient\": -0.1}", "shading.ambient", ">= 0");
    BAD(NULL, "\"shading\": {\"diffuse\": 1e999}", "shading.diffuse", "finite");
    BAD(NULL, "\"shading\": {\"specular\": \"0.2\"}", "shading.specular", "number");
    BAD(NULL, "\"shading\": {\"specular_power\": 0}", "shading.specular_power", "> 0");
    BAD(NULL, "\"shading\": {\"specular_power\": -1}", "shading.specular_power", "> 0");
    BAD(NULL, "\"shading\": {\"specularpower\": 5}", "shading.specularpower",
        "did you mean \"specular_power\"");
    BAD(NULL, "\"shading\": {\"on\": true}", "shading.on", "unknown field");
    BAD(NULL, "\"shading\": {\"ambient\": 0.1, \"ambient\": 0.2}", "shading.ambient", "duplicate");
}

static void test_clipping(void) {
    if (GOOD(NULL, "\"clip_planes\": [{\"point\": [1, 2, 3], \"normal\": [0, 0, -2]}]") == 0) {
        const rc_clip *cl = &R.opt.clip;
        CHECK(cl->nplanes == 1 && cl->crop == 0, "one plane");
        CHECK(cl->point[0][0] == 1 && cl->point[0][1] == 2 && cl->point[0][2] == 3, "point");
        CHECK(cl->normal[0][0] == 0 && cl->normal[0][1] == 0 && cl->normal[0][2] == -2,
              "normal as given (not unit)");
    }
    {
        char planes[1024], extra[1100];
        size_t n = 0;
        for (int i = 0; i <= RC_CLIP_MAX; i++)
            n += (size_t)snprintf(planes + n, sizeof planes - n,
                                  "%s{\"normal\": [%d, 1, 0], \"point\": [0, %d.5, 0]}",
                                  i ? ", " : "", i, i);
        snprintf(extra, sizeof extra, "\"clip_planes\": [%s]", planes);
        BAD(NULL, extra, "clip_planes", "1..6 planes {point, normal} (got 7)");
        *strrchr(planes, '{') = '\0';
        *strrchr(planes, ',') = '\0';
        snprintf(extra, sizeof extra, "\"clip_planes\": [%s]", planes);
        if (GOOD(NULL, extra) == 0)
            CHECK(R.opt.clip.nplanes == RC_CLIP_MAX && R.opt.clip.normal[5][0] == 5 &&
                      R.opt.clip.point[5][1] == 5.5,
                  "six planes, in order");
    }
    if (GOOD(NULL, "\"crop\": [-1, 1, 0, 0.5, 10, 20]") == 0) {
        const rc_clip *cl = &R.opt.clip;
        CHECK(cl->crop == 1 && cl->nplanes == 0, "crop");
        CHECK(cl->crop_lo[0] == -1 && cl->crop_hi[0] == 1 && cl->crop_lo[1] == 0 &&
                  cl->crop_hi[1] == 0.5 && cl->crop_lo[2] == 10 && cl->crop_hi[2] == 20,
              "crop box");
    }
    /* Clipping goes with every mode. */
    if (GOOD(NULL, "\"mode\": \"mip\", \"crop\": [0, 1, 0, 1, 0, 1], \"clip_planes\": "
                   "[{\"point\": [0, 0, 0], \"normal\": [1, 0, 0]}]") == 0)
        CHECK(R.opt.mode == RC_MODE_MIP && R.opt.clip.crop && R.opt.clip.nplanes == 1, "mip");

#define PL(p) "\"clip_planes\": [{\"point\": [0, 0, 0], \"normal\": [1, 0, 0]}, " p "]"
    BAD(NULL, "\"clip_planes\": []", "clip_planes", "got 0");
    BAD(NULL, "\"clip_planes\": {\"point\": [0, 0, 0], \"normal\": [1, 0, 0]}", "clip_planes",
        "got an object");
    BAD(NULL, PL("[0, 0, 0, 1, 0, 0]"), "clip_planes[1]", "object");
    BAD(NULL, PL("{\"normal\": [1, 0, 0]}"), "clip_planes[1].point", "required");
    BAD(NULL, PL("{\"point\": [1, 0, 0]}"), "clip_planes[1].normal", "required");
    BAD(NULL, PL("{\"point\": [0, 0], \"normal\": [1, 0, 0]}"), "clip_planes[1].point",
        "3 numbers");
    BAD(NULL, PL("{\"point\": [0, \"x\", 0], \"normal\": [1, 0, 0]}"), "clip_planes[1].point",
        "clip_planes[1].point[1]");
    BAD(NULL, PL("{\"point\": [0, 0, 0], \"normal\": [1e999, 0, 0]}"), "clip_planes[1].normal",
        "finite");
    BAD(NULL, PL("{\"point\": [0, 0, 0], \"normal\": [0, 0, 0]}"), "clip_planes[1].normal",
        "nonzero");
    BAD(NULL, PL("{\"point\": [0, 0, 0], \"normal\": [1e200, 0, 0]}"), "clip_planes[1].normal",
        "finite length");
    BAD(NULL, PL("{\"point\": [0, 0, 0], \"normal\": [1, 0, 0], \"offset\": 1}"),
        "clip_planes[1].offset", "unknown field");
    BAD(NULL, PL("{\"origin\": [0, 0, 0], \"normal\": [1, 0, 0]}"), "clip_planes[1].origin",
        "unknown field");
    BAD(NULL, PL("{\"point\": [0, 0, 0], \"point\": [0, 0, 0], \"normal\": [1, 0, 0]}"),
        "clip_planes[1].point", "duplicate");
#undef PL
    BAD(NULL, "\"crop\": [0, 1, 0, 1, 0]", "crop", "6 numbers");
    BAD(NULL, "\"crop\": [0, 1, 0, 1, 0, 1, 0]", "crop", "6 numbers");
    BAD(NULL, "\"crop\": [1, 1, 0, 1, 0, 1]", "crop", "x0 < x1 (got 1, 1)");
    BAD(NULL, "\"crop\": [0, 1, 2, 1, 0, 1]", "crop", "y0 < y1");
    BAD(NULL, "\"crop\": [0, 1, 0, 1, 5, -5]", "crop", "z0 < z1");
    BAD(NULL, "\"crop\": [0, 1, 0, 1e999, 0, 1]", "crop", "crop[3] must be a finite number");
    BAD(NULL, "\"crop\": \"all\"", "crop", "array");
}

/* ---- bad paths ----------------------------------------------------------------------------- */

static void test_body(void) {
    BADJ("", "", "empty");
    BADJ("   \n ", "", "empty");
    BADJ("{\"volume\": ", "", "invalid JSON");
    BADJ("{\"volume\" \"v\"}", "", "byte");
    BADJ("[1, 2]", "", "object");
    BADJ("\"hello\"", "", "object");
    BADJ("42", "", "object");
    BADJ("null", "", "object");
    BADJ("{\"volume\": NaN}", "", "invalid JSON");
    BADJ("{\"width\": 1,}", "", "invalid JSON");
    {
        char b[4096];
        build(b, sizeof b, NULL, NULL);
        strcat(b, " xyz");
        BADJ(b, "", "invalid JSON");
        /* The offset points at the garbage. */
        char want[32];
        snprintf(want, sizeof want, "byte %zu", strlen(b) - 3);
        BADJ(b, "", want);
        build(b, sizeof b, NULL, NULL);
        strcat(b, "}");
        BADJ(b, "", "invalid JSON");
        build(b, sizeof b, NULL, NULL);
        strcat(b, "{}");
        BADJ(b, "", "invalid JSON");
        /* An embedded NUL followed by garbage, inside len. */
        build(b, sizeof b, NULL, NULL);
        size_t n = strlen(b);
        memcpy(b + n, "\0xyz", 5);
        reject_json(__LINE__, b, n + 4, "", "control character");
        /* A control character cJSON would take for whitespace. */
        build(b, sizeof b, NULL, "\"step\":\x01 1");
        BADJ(b, "", "control character");
    }
    BADJ("{\"a\": 1}", "a", "unknown field");
    BAD("volume", "\"volume\": \"a\\u0000b\"", "", "\\u0000");
    BAD(NULL, "\"transfer\": []", "transfer", "did you mean \"transfer_function\"");
    /* Errors come in a fixed order, not the keys' order: unknown keys first. */
    BADJ("{\"width\": 0, \"bogus\": 1}", "bogus", "unknown field");
}

static void test_required(void) {
    BAD("volume", NULL, "volume", "required");
    BAD("width", NULL, "width", "required");
    BAD("height", NULL, "height", "required");
    BAD("materials", NULL, "materials", "required");
    BAD("volume", "\"volume\": \"\"", "volume", "empty");
    BAD("volume", "\"volume\": 5", "volume", "string");
    BAD("volume", "\"volume\": null", "volume", "string");
    BAD("volume", "\"volume\": \"a\\nb\"", "volume", "control");
    {
        char extra[700] = "\"volume\": \"";
        size_t n = strlen(extra);
        memset(extra + n, 'x', REQ_MAX_VOLUME);
        strcpy(extra + n + REQ_MAX_VOLUME, "\"");
        BAD("volume", extra, "volume", "shorter");
        /* REQ_MAX_VOLUME - 1 characters fit. */
        extra[n + REQ_MAX_VOLUME - 1] = '"';
        extra[n + REQ_MAX_VOLUME] = '\0';
        if (GOOD("volume", extra) == 0)
            CHECK(strlen(R.volume) == REQ_MAX_VOLUME - 1, "long volume kept whole");
    }
}

static void test_size(void) {
    BAD("width", "\"width\": 0", "width", "whole number");
    BAD("width", "\"width\": 100000", "width", "1..8192");
    BAD("width", "\"width\": 8193", "width", "got 8193");
    BAD("width", "\"width\": 1.5", "width", "got 1.5");
    BAD("width", "\"width\": \"512\"", "width", "whole number");
    BAD("width", "\"width\": 1e999", "width", "inf");
    BAD("width", "\"width\": -1e999", "width", "inf");
    BAD("width", "\"width\": 1e30", "width", "whole number"); /* valueint would say INT_MAX */
    BAD("width", "\"width\": -1", "width", NULL);
    BAD("width", "\"width\": true", "width", "boolean");
    BAD("width", "\"width\": null", "width", "null");
    BAD("width", "\"width\": [512]", "width", "array");
    BAD("height", "\"height\": -5", "height", "whole number");
    BAD("height", "\"height\": 0", "height", NULL);
    BAD("height", "\"height\": 4294967360", "height", NULL); /* wraps to 64 as uint32 */
    GOOD("width", "\"width\": 512.0");                       /* whole, if written with a fraction */
}

static void test_camera(void) {
    BAD(NULL, "\"camera\": 1", "camera", "object");
    BAD(NULL, "\"camera\": {\"zoom\": 0}", "camera.zoom", "> 0");
    BAD(NULL, "\"camera\": {\"zoom\": -1}", "camera.zoom", "> 0");
    BAD(NULL, "\"camera\": {\"zoom\": 1e999}", "camera.zoom", "finite");
    BAD(NULL, "\"camera\": {\"zoom\": \"2\"}", "camera.zoom", "number");
    BAD(NULL, "\"camera\": {\"fov\": 0}", "camera.fov", "(0, 180)");
    BAD(NULL, "\"camera\": {\"fov\": 180}", "camera.fov", "(0, 180)");
    BAD(NULL, "\"camera\": {\"fov\": -30}", "camera.fov", NULL);
    BAD(NULL, "\"camera\": {\"fov\": 1e999}", "camera.fov", "finite");
    BAD(NULL, "\"camera\": {\"projection\": \"fisheye\"}", "camera.projection", "fisheye");
    BAD(NULL, "\"camera\": {\"projection\": 1}", "camera.projection", "orthographic");
    BAD(NULL, "\"camera\": {\"azimuth\": 1e999}", "camera.azimuth", "finite");
    BAD(NULL, "\"camera\": {\"elevation\": -1e999}", "camera.elevation", "finite");
    BAD(NULL, "\"camera\": {\"roll\": \"x\"}", "camera.roll", "number");
    BAD(NULL, "\"camera\": {\"azim\": 30}", "camera.azim", "unknown field");
    BAD(NULL, "\"camera\": {\"azim\": 30}", "camera.azim", "azimuth"); /* the hint */
    BAD(NULL, "\"camera\": {\"Zoom\": 2}", "camera.Zoom", "unknown field");
    BAD(NULL, "\"camera\": {\"zoom\": 2, \"zoom\": 3}", "camera.zoom", "duplicate");
    /* eye/center (and up, which may be left out), and no angles or view. */
    BAD(NULL, "\"camera\": {\"eye\": [0, 0, 5]}", "camera.center", "required");
    if (GOOD(NULL, "\"camera\": {\"eye\": [0, 0, 5], \"center\": [0, 0, 0]}") == 0)
        CHECK(R.camera.explicit_eye && R.camera.up_default, "eye/center without up: up_default");
    if (GOOD(NULL, "\"camera\": {\"eye\": [0, 0, 5], \"center\": [0, 0, 0], \"up\": [0, 2, 0]}") ==
        0)
        CHECK(!R.camera.up_default && R.camera.up[1] == 1, "up given: kept, normalized");
    BAD(NULL, "\"camera\": {\"up\": [0, 1, 0]}", "camera.eye", "required");
    BAD(NULL, "\"camera\": {\"eye\": [0, 0, 5], \"center\": [0, 0, 0], \"view\": \"left\"}",
        "camera.view", "cannot be combined");
    /* Named views (patient volumes; cam_setup refuses them for others). */
    static const char *const views[] = {"anterior", "posterior", "left",
                                        "right",    "superior",  "inferior"};
    for (int i = 0; i < 6; i++) {
        char b[128];
        snprintf(b, sizeof b, "\"camera\": {\"view\": \"%s\", \"azimuth\": 10}", views[i]);
        if (GOOD(NULL, b) == 0)
            CHECK(R.camera.view == (cam_view)(CAM_VIEW_ANTERIOR + i) && R.camera.azimuth == 10 &&
                      strcmp(cam_view_name(R.camera.view), views[i]) == 0,
                  "view %s", views[i]);
    }
    BAD(NULL, "\"camera\": {\"view\": \"front\"}", "camera.view", "anterior, posterior");
    BAD(NULL, "\"camera\": {\"view\": 1}", "camera.view", "anterior");
    BAD(NULL,
        "\"camera\": {\"eye\": [0, 0, 5], \"center\": [0, 0, 0], \"up\": [0, 1, 0], "
        "\"azimuth\": 30}",
        "camera.azimuth", "cannot be combined");
    BAD(NULL,
        "\"camera\": {\"roll\": 0, \"eye\": [0, 0, 5], \"center\": [0, 0, 0], "
        "\"up\": [0, 1, 0]}",
        "camera.roll", "cannot be combined");
    BAD(NULL, "\"camera\": {\"eye\": [0, 0], \"center\": [0, 0, 0], \"up\": [0, 1, 0]}",
        "camera.eye", "3 numbers");
    BAD(NULL, "\"camera\": {\"eye\": [0, 0, \"5\"], \"center\": [0, 0, 0], \"up\": [0, 1, 0]}",
        "camera.eye", "camera.eye[2]");
    BAD(NULL, "\"camera\": {\"eye\": [0, 0, 5], \"center\": [0, 0, 1e999], \"up\": [0, 1, 0]}",
        "camera.center", "finite");
    BAD(NULL, "\"camera\": {\"eye\": [1, 2, 3], \"center\": [1, 2, 3], \"up\": [0, 1, 0]}",
        "camera.center", "differ");
    BAD(NULL, "\"camera\": {\"eye\": [0, 0, 5], \"center\": [0, 0, 0], \"up\": [0, 0, 0]}",
        "camera.up", "nonzero");
    BAD(NULL, "\"camera\": {\"eye\": [0, 0, 5], \"center\": [0, 0, 0], \"up\": [0, 0, -2]}",
        "camera.up", "parallel");
    BAD(NULL,
        "\"camera\": {\"eye\": [-1e308, 0, 0], \"center\": [1e308, 0, 0], "
        "\"up\": [0, 1, 0]}",
        "camera.center", "finite");
}

static void test_materials(void) {
    const char *M = "materials";
    BAD(M, "\"materials\": []", "materials", "1..32");
    BAD(M, "\"materials\": {}", "materials", "array");
    BAD(M, "\"materials\": [1]", "materials[0]", "object");
    {
        char m[4096], extra[4200];
        size_t n = 0;
        for (int i = 0; i <= MAT_MAX; i++)
            n +=
                (size_t)snprintf(m + n, sizeof m - n,
                                 "%s{\"range\": [%d, %d], \"color\": [0, 0, 0], \"extinction\": 1}",
                                 i ? ", " : "", i, i + 1);
        snprintf(extra, sizeof extra, "\"materials\": [%s]", m);
        BAD(M, extra, "materials", "got 33");
    }
#define MAT1 "{\"range\": [0, 10], \"color\": [1, 1, 1], \"extinction\": 1}, "
    BAD(M,
        "\"materials\": [" MAT1 "{\"range\": [20, 30], \"color\": [1, 1, 1], "
        "\"extinction\": 1, \"opacity\": 0.5}]",
        "materials[1]", "both");
    BAD(M, "\"materials\": [" MAT1 "{\"range\": [20, 30], \"color\": [1, 1, 1]}]", "materials[1]",
        "neither");
    BAD(M, "\"materials\": [{\"range\": [5, 5], \"color\": [1, 1, 1], \"extinction\": 1}]",
        "materials[0].range", "lo < hi");
    BAD(M, "\"materials\": [{\"range\": [6, 5], \"color\": [1, 1, 1], \"extinction\": 1}]",
        "materials[0].range", "lo < hi");
    BAD(M, "\"materials\": [{\"range\": [0, 1e999], \"color\": [1, 1, 1], \"extinction\": 1}]",
        "materials[0].range", "finite");
    BAD(M, "\"materials\": [{\"range\": [0], \"color\": [1, 1, 1], \"extinction\": 1}]",
        "materials[0].range", "2 numbers");
    BAD(M, "\"materials\": [{\"color\": [1, 1, 1], \"extinction\": 1}]", "materials[0].range",
        "required");
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"extinction\": 1}]", "materials[0].color",
        "required");
    BAD(M,
        "\"materials\": [" MAT1 "{\"range\": [50, 60], \"color\": [1, 1.5, 1], "
        "\"extinction\": 1}]",
        "materials[1].color", "[0, 1]");
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"color\": [-0.1, 0, 0], \"extinction\": 1}]",
        "materials[0].color", NULL);
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1], \"extinction\": 1}]",
        "materials[0].color", "3 numbers");
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"extinction\": -1}]",
        "materials[0].extinction", ">= 0");
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"extinction\": 1e999}]",
        "materials[0].extinction", "finite");
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"opacity\": 1}]",
        "materials[0].opacity", "[0, 1)");
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"opacity\": -0.1}]",
        "materials[0].opacity", "[0, 1)");
    BAD(M, "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"opacity\": \"0.5\"}]",
        "materials[0].opacity", "number");
    /* Overlap: the later material's range is the field; the earlier one is named too. */
    BAD(M,
        "\"materials\": [{\"range\": [30, 100], \"color\": [1, 1, 1], \"extinction\": 1}, "
        "{\"range\": [50, 60], \"color\": [1, 1, 1], \"extinction\": 1}]",
        "materials[1].range", "materials[0]");
    BAD(M,
        "\"materials\": [" MAT1 "{\"range\": [30, 100], \"color\": [1, 1, 1], \"extinction\": 1}, "
        "{\"range\": [99.5, 200], \"color\": [1, 1, 1], \"extinction\": 1}]",
        "materials[2].range", "overlaps materials[1]");
    BAD(M,
        "\"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"extinction\": 1, "
        "\"name\": \"bone\"}]",
        "materials[0].name", "unknown field");
    BAD(M,
        "\"materials\": [{\"range\": [0, 1], \"range\": [0, 2], \"color\": [1, 1, 1], "
        "\"extinction\": 1}]",
        "materials[0].range", "duplicate");
#undef MAT1
}

static void test_options_bad(void) {
    const char *M0 = "materials";
    BAD(NULL, "\"background\": [0, 0, 0]", "background", "4 numbers");
    BAD(NULL, "\"background\": [0, 0, 0, 1, 1]", "background", "4 numbers");
    BAD(NULL, "\"background\": [0, 0, 0, 2]", "background", "background[3]");
    BAD(NULL, "\"background\": [0, 0, -1, 1]", "background", "[0, 1]");
    BAD(NULL, "\"background\": \"black\"", "background", "array");
    BAD(NULL, "\"algorithm\": \"fast\"", "algorithm", "fast");
    BAD(NULL, "\"algorithm\": 1", "algorithm", "coherent");
    BAD(NULL, "\"split\": \"newton\"", "split", "exact");
    BAD(NULL, "\"step\": 0", "step", "> 0");
    BAD(NULL, "\"step\": -0.5", "step", "> 0");
    BAD(NULL, "\"step\": 1e999", "step", "finite");
    BAD(NULL, "\"step\": \"0.5\"", "step", "number");
    BAD(NULL, "\"bisect_tol\": 0", "bisect_tol", "> 0");
    BAD(NULL, "\"min_transmittance\": 1", "min_transmittance", "[0, 1)");
    BAD(NULL, "\"min_transmittance\": -0.1", "min_transmittance", "[0, 1)");
    BAD(NULL, "\"reuse\": 1", "reuse", "true or false");
    BAD(NULL, "\"reuse\": \"yes\"", "reuse", NULL);
    BAD(NULL, "\"tile_rows\": 0", "tile_rows", "1..48"); /* explicit 0 is an error */
    BAD(NULL, "\"tile_rows\": 49", "tile_rows", "1..48");
    BAD(NULL, "\"tile_rows\": 2.5", "tile_rows", NULL);
    BAD(NULL, "\"quality\": 0", "quality", "1..100");
    BAD(NULL, "\"quality\": 101", "quality", "1..100");
    BAD(NULL, "\"quality\": 50.5", "quality", NULL);
    BAD(NULL, "\"format\": \"gif\"", "format", "gif");
    BAD(NULL, "\"format\": \"PNG\"", "format", "png");
    BAD(NULL, "\"format\": null", "format", NULL);
    BAD(NULL, "\"response\": \"html\"", "response", "image, json");
    BAD(NULL, "\"mode\": \"MIP\"", "mode", "composite, mip, minip, average, isosurface");
    BAD(NULL, "\"mode\": 0", "mode", NULL);
    BAD(NULL, "\"colour\": [1, 1, 1]", "colour", "unknown field");
    BAD(NULL, "\"Width\": 64", "Width", "did you mean \"width\"");
    BAD(NULL, "\"widht\": 64", "widht", "did you mean \"width\"");
    BAD(NULL, "\"tile_row\": 8", "tile_row", "did you mean \"tile_rows\"");
    BAD(M0, "\"materials\": [{\"range\": [0, 1], \"colour\": [1, 1, 1], \"extinction\": 1}]",
        "materials[0].colour", "did you mean \"color\"");
    BAD(NULL, "\"width\": 64", "width", "duplicate");
    BAD(NULL, "\"step\": 0.5, \"step\": 0.5", "step", "duplicate");
    /* A long unknown key is cut in the message and the field, not overflowed. */
    {
        char extra[400] = "\"";
        memset(extra + 1, 'k', 300);
        strcpy(extra + 301, "\": 1");
        char b[4096], err[256], field[64];
        build(b, sizeof b, NULL, extra);
        CHECK(parse(b, err, field) == -1, "long key accepted");
        CHECK(strlen(field) < 64 && strncmp(field, "kkkk", 4) == 0, "long key field %s", field);
        CHECK(strstr(err, "unknown field") != NULL, "long key message %s", err);
    }
}

/* Every prefix of the example is incomplete JSON; every single-byte corruption must either
 * parse or be rejected with a message. Mostly a crash test (ASan/UBSan). */
static void test_robustness(void) {
    char err[256], field[64];
    size_t n = strlen(EXAMPLE);
    int bad_prefix = 0;
    for (size_t len = 0; len < n; len++) {
        char *b = malloc(len ? len : 1); /* exactly len bytes: ASan catches any overread */
        memcpy(b, EXAMPLE, len);
        if (proto_request_parse(b, len, &R, err, field) != -1 || field[0] || !err[0]) bad_prefix++;
        free(b);
    }
    CHECK(bad_prefix == 0, "%d prefixes not rejected as a body error", bad_prefix);

    static const char subst[] = {'"', '{', '}', '[',  ']', ',', ':',    '0',       '9',
                                 '-', 'e', '.', '\\', ' ', 'x', '\x7f', (char)0xff};
    int no_msg = 0, runs = 0;
    char *b = malloc(n);
    for (size_t i = 0; i < n; i++)
        for (size_t k = 0; k < sizeof subst; k++) {
            memcpy(b, EXAMPLE, n);
            b[i] = subst[k];
            err[0] = '\0';
            int rc = proto_request_parse(b, n, &R, err, field);
            if (rc != 0 && (!err[0] || strlen(field) >= 64)) no_msg++;
            runs++;
        }
    free(b);
    CHECK(no_msg == 0, "%d of %d corruptions rejected without a message", no_msg, runs);

    /* Deep nesting stays within cJSON's limit and fails cleanly. */
    size_t depth = 5000;
    char *deep = malloc(2 * depth);
    memset(deep, '[', depth);
    memset(deep + depth, ']', depth);
    CHECK(proto_request_parse(deep, 2 * depth, &R, err, field) == -1 && field[0] == '\0',
          "deep nesting");
    free(deep);
}

/* Parsing from several threads at once gives each its own answer (no shared state). */
typedef struct {
    int id, mismatches;
} thread_arg;

static void *parse_thread(void *p) {
    thread_arg *a = p;
    static const char *const bodies[] = {"\"step\": 0", "\"step\": 0.125",
                                         "\"camera\": {\"zoom\": -1}", "\"quality\": 55"};
    proto_request *r = malloc(sizeof *r);
    for (int it = 0; it < 300; it++) {
        int k = (a->id + it) % 4;
        char b[4096], err[256], field[64];
        build(b, sizeof b, NULL, bodies[k]);
        int rc = proto_request_parse(b, strlen(b), r, err, field);
        int ok = k == 0   ? rc == -1 && strcmp(field, "step") == 0
                 : k == 1 ? rc == 0 && r->opt.step == 0.125
                 : k == 2 ? rc == -1 && strcmp(field, "camera.zoom") == 0
                          : rc == 0 && r->quality == 55;
        if (!ok) a->mismatches++;
    }
    free(r);
    return NULL;
}

static void test_threads(void) {
    pthread_t th[4];
    thread_arg args[4];
    for (int i = 0; i < 4; i++) {
        args[i] = (thread_arg){i, 0};
        CHECK(pthread_create(&th[i], NULL, parse_thread, &args[i]) == 0, "thread %d", i);
    }
    for (int i = 0; i < 4; i++) {
        pthread_join(th[i], NULL);
        CHECK(args[i].mismatches == 0, "thread %d: %d wrong answers", i, args[i].mismatches);
    }
}

static void test_formats(void) {
    req_format f;
    static const struct {
        const char *s;
        req_format f;
        const char *name, *mime;
    } tab[] = {{"png", REQ_FMT_PNG, "png", "image/png"},
               {"jpeg", REQ_FMT_JPEG, "jpeg", "image/jpeg"},
               {"jpg", REQ_FMT_JPEG, "jpeg", "image/jpeg"},
               {"exr", REQ_FMT_EXR, "exr", "image/x-exr"},
               {"raw", REQ_FMT_RAW, "raw", "application/octet-stream"},
               {"f32", REQ_FMT_RAW, "raw", "application/octet-stream"}};
    for (size_t i = 0; i < sizeof tab / sizeof *tab; i++) {
        CHECK(proto_format_parse(tab[i].s, &f) == 0 && f == tab[i].f, "parse %s", tab[i].s);
        CHECK(strcmp(proto_format_name(tab[i].f), tab[i].name) == 0, "name of %s", tab[i].s);
        CHECK(strcmp(proto_format_mime(tab[i].f), tab[i].mime) == 0, "mime of %s", tab[i].s);
    }
    CHECK(proto_format_parse("gif", &f) == -1, "gif");
    CHECK(proto_format_parse("", &f) == -1, "empty");
    CHECK(proto_format_parse(NULL, &f) == -1, "NULL");
    /* The name parses back to the same format. */
    for (int k = REQ_FMT_PNG; k <= REQ_FMT_RAW; k++)
        CHECK(proto_format_parse(proto_format_name((req_format)k), &f) == 0 && (int)f == k,
              "name round trip %d", k);
}

/* ---- stats --------------------------------------------------------------------------------- */

static double num(const cJSON *o, const char *a, const char *b) {
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, a);
    if (b) v = cJSON_GetObjectItemCaseSensitive(v, b);
    return cJSON_IsNumber(v) ? v->valuedouble : NAN;
}

static void test_stats(void) {
    proto_timing t = {0};
    double tiles[] = {4.0, 1.5, 9.25, 2.0, 3.0};
    CHECK(proto_tile_summary(tiles, 5, &t) == 0, "summary");
    CHECK(t.tiles == 5 && t.tile_ms_min == 1.5 && t.tile_ms_median == 3.0 && t.tile_ms_max == 9.25,
          "odd summary %d %g %g %g", t.tiles, t.tile_ms_min, t.tile_ms_median, t.tile_ms_max);
    CHECK(tiles[0] == 4.0 && tiles[1] == 1.5, "input not reordered");
    proto_timing e = {0};
    CHECK(proto_tile_summary(tiles, 4, &e) == 0 && e.tile_ms_median == 3.0 &&
              e.tile_ms_min == 1.5 && e.tile_ms_max == 9.25,
          "even summary: median %g", e.tile_ms_median);
    proto_timing z = {.tiles = 7, .tile_ms_min = 1};
    CHECK(proto_tile_summary(NULL, 0, &z) == 0 && z.tiles == 0 && z.tile_ms_min == 0 &&
              z.tile_ms_median == 0 && z.tile_ms_max == 0,
          "empty summary");
    double one = 7.5;
    CHECK(proto_tile_summary(&one, 1, &z) == 0 && z.tile_ms_median == 7.5 && z.tile_ms_max == 7.5,
          "single tile");

    rc_stats s = {.rays = 262144,
                  .rays_hit = 200000,
                  .early_terminated = 1234,
                  .cells_blank = 1000000000007ull,
                  .cells_voxel = 22,
                  .cells_complex = 333,
                  .bricks_skipped = 4444,
                  .bricks_uniform = 55,
                  .splits_computed = 666,
                  .splits_reused = 7777,
                  .samples = 0,
                  .segments = 99999};
    t.queue_ms = 0.25;
    t.load_ms = 12.0004;   /* rounds to 12 */
    t.render_ms = 40.1236; /* rounds to 40.124 */
    t.encode_ms = 3.5;
    t.total_ms = 56.0;
    t.cpu_ms = 300.75;
    t.threads = 8;
    t.width = 512;
    t.height = 512;
    t.algorithm = "coherent";
    t.split = "exact";
    char *js = proto_stats_json(&s, &t);
    CHECK(js != NULL, "stats json");
    if (!js) return;
    CHECK(strchr(js, '\n') == NULL, "one line (fits an HTTP header): %s", js);
    cJSON *o = cJSON_Parse(js);
    CHECK(o != NULL && cJSON_IsObject(o), "stats JSON parses: %s", js);
    if (o) {
        CHECK(num(o, "width", NULL) == 512 && num(o, "height", NULL) == 512, "size");
        const cJSON *a = cJSON_GetObjectItemCaseSensitive(o, "algorithm");
        CHECK(cJSON_IsString(a) && strcmp(a->valuestring, "coherent") == 0, "algorithm");
        const cJSON *sp = cJSON_GetObjectItemCaseSensitive(o, "split");
        CHECK(cJSON_IsString(sp) && strcmp(sp->valuestring, "exact") == 0, "split");
        CHECK(num(o, "time_ms", "queue") == 0.25, "queue");
        CHECK(num(o, "time_ms", "load") == 12, "load %g", num(o, "time_ms", "load"));
        CHECK(num(o, "time_ms", "render") == 40.124, "render %g", num(o, "time_ms", "render"));
        CHECK(num(o, "time_ms", "encode") == 3.5, "encode");
        CHECK(num(o, "time_ms", "total") == 56, "total");
        CHECK(num(o, "cpu_ms", NULL) == 300.75, "cpu");
        CHECK(num(o, "threads", NULL) == 8, "threads");
        CHECK(num(o, "tiles", "count") == 5, "tiles.count");
        CHECK(num(o, "tiles", "min_ms") == 1.5, "tiles.min_ms");
        CHECK(num(o, "tiles", "median_ms") == 3, "tiles.median_ms");
        CHECK(num(o, "tiles", "max_ms") == 9.25, "tiles.max_ms");
        CHECK(num(o, "rays", NULL) == 262144, "rays");
        CHECK(num(o, "rays_hit", NULL) == 200000, "rays_hit");
        CHECK(num(o, "early_terminated", NULL) == 1234, "early_terminated");
        CHECK(num(o, "cells", "blank") == 1000000000007.0, "cells.blank exact: %.17g",
              num(o, "cells", "blank"));
        CHECK(num(o, "cells", "voxel") == 22, "cells.voxel");
        CHECK(num(o, "cells", "complex") == 333, "cells.complex");
        CHECK(num(o, "bricks", "skipped") == 4444, "bricks.skipped");
        CHECK(num(o, "bricks", "uniform") == 55, "bricks.uniform");
        CHECK(num(o, "splits", "computed") == 666, "splits.computed");
        CHECK(num(o, "splits", "reused") == 7777, "splits.reused");
        CHECK(num(o, "samples", NULL) == 0, "samples");
        CHECK(num(o, "segments", NULL) == 99999, "segments");
        int n = 0;
        for (const cJSON *it = o->child; it; it = it->next) n++;
        CHECK(n == 16, "top-level members %d", n);
    }
    cJSON_Delete(o);
    free(js);

    /* NULL names are left out; a non-finite time becomes null, still valid JSON. */
    t.algorithm = NULL;
    t.split = NULL;
    t.encode_ms = NAN;
    t.total_ms = INFINITY;
    js = proto_stats_json(&s, &t);
    o = js ? cJSON_Parse(js) : NULL;
    CHECK(o != NULL, "stats with NaN parses: %s", js ? js : "(null)");
    if (o) {
        CHECK(!cJSON_GetObjectItemCaseSensitive(o, "algorithm") &&
                  !cJSON_GetObjectItemCaseSensitive(o, "split"),
              "names omitted");
        const cJSON *tm = cJSON_GetObjectItemCaseSensitive(o, "time_ms");
        CHECK(cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(tm, "encode")), "NaN -> null");
        CHECK(cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(tm, "total")), "inf -> null");
    }
    cJSON_Delete(o);
    free(js);
}

/* What was rendered: the mode (iso for an isosurface), the optical model, shading, clipping,
 * from the request's frame options as job_summary() passes them. */
static void test_stats_render(void) {
    static const struct {
        const char *extra, *omit, *mode, *model;
        int shading, planes, crop;
        double iso;
    } cases[] = {
        {NULL, NULL, "composite", "materials", 0, 0, 0, 0},
        {"\"mode\": \"mip\", \"shading\": true, " TF_OK "}", "materials", "mip",
         "transfer_function", 1, 0, 0, 0},
        {"\"mode\": \"isosurface\", \"iso\": 42.5, \"crop\": [0, 1, 0, 1, 0, 1], \"clip_planes\": "
         "[{\"point\": [0, 0, 0], \"normal\": [0, 1, 0]}, {\"point\": [0, 0, 0], \"normal\": [1, "
         "0, 0]}]",
         "materials", "isosurface", "none", 0, 2, 1, 42.5},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        if (GOOD(cases[i].omit, cases[i].extra)) continue;
        proto_timing t = {0};
        rc_stats s = {0};
        proto_timing_describe(&t, &R.opt, &R.mats);
        char *js = proto_stats_json(&s, &t);
        cJSON *o = js ? cJSON_Parse(js) : NULL;
        CHECK(o != NULL, "case %zu: stats parse", i);
        if (o) {
            const cJSON *m = cJSON_GetObjectItemCaseSensitive(o, "mode");
            const cJSON *om = cJSON_GetObjectItemCaseSensitive(o, "optical_model");
            const cJSON *sh = cJSON_GetObjectItemCaseSensitive(o, "shading");
            const cJSON *cr = cJSON_GetObjectItemCaseSensitive(o, "crop");
            const cJSON *iso = cJSON_GetObjectItemCaseSensitive(o, "iso");
            CHECK(cJSON_IsString(m) && !strcmp(m->valuestring, cases[i].mode), "case %zu: mode", i);
            CHECK(cJSON_IsString(om) && !strcmp(om->valuestring, cases[i].model),
                  "case %zu: optical_model %s", i, cJSON_IsString(om) ? om->valuestring : "?");
            CHECK(cJSON_IsBool(sh) && cJSON_IsTrue(sh) == cases[i].shading, "case %zu: shading", i);
            CHECK(num(o, "clip_planes", NULL) == cases[i].planes, "case %zu: clip_planes", i);
            CHECK(cJSON_IsBool(cr) && cJSON_IsTrue(cr) == cases[i].crop, "case %zu: crop", i);
            if (cases[i].iso != 0)
                CHECK(cJSON_IsNumber(iso) && iso->valuedouble == cases[i].iso, "case %zu: iso", i);
            else
                CHECK(iso == NULL, "case %zu: iso only for isosurfaces", i);
        }
        cJSON_Delete(o);
        free(js);
    }
}

/* Standard base64 back to bytes (the test's own, to check proto_base64's output). */
static size_t unbase64(const char *s, unsigned char *out, size_t cap) {
    static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    size_t n = 0;
    uint32_t acc = 0;
    int bits = 0;
    for (; *s && *s != '='; s++) {
        const char *p = strchr(tab, *s);
        if (!p) return (size_t)-1;
        acc = acc << 6 | (uint32_t)(p - tab);
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            if (n < cap) out[n] = (unsigned char)(acc >> bits);
            n++;
        }
    }
    return n;
}

/* response "json": "depth" (after the image's size) when a depth buffer is given: base64 of
 * little-endian float32, NaN kept; absent otherwise. */
static void test_render_json_depth(void) {
    const float depth[6] = {1.5f, NAN, 0.0f, 1e30f, -0.0f, 123.25f};
    const char *stats = "{\"rays\":6}";
    char *js = proto_render_json("AAAA", "exr", 3, 2, depth, stats);
    cJSON *o = js ? cJSON_Parse(js) : NULL;
    CHECK(o != NULL, "render json parses: %s", js ? js : "(null)");
    const cJSON *d = o ? cJSON_GetObjectItemCaseSensitive(o, "depth") : NULL;
    CHECK(cJSON_IsString(d), "depth present");
    if (cJSON_IsString(d)) {
        unsigned char b[64];
        size_t n = unbase64(d->valuestring, b, sizeof b);
        CHECK(n == 24, "depth: %zu bytes, want 24", n);
        int bad = 0;
        for (int i = 0; i < 6 && n == 24; i++) {
            uint32_t u = (uint32_t)b[4 * i] | (uint32_t)b[4 * i + 1] << 8 |
                         (uint32_t)b[4 * i + 2] << 16 | (uint32_t)b[4 * i + 3] << 24,
                     w;
            memcpy(&w, &depth[i], 4);
            bad += u != w;
        }
        CHECK(bad == 0, "%d depth values differ", bad);
    }
    CHECK(o && num(o, "width", NULL) == 3 && num(o, "stats", "rays") == 6, "the rest as before");
    cJSON_Delete(o);
    free(js);
    js = proto_render_json("AAAA", "png", 3, 2, NULL, stats);
    o = js ? cJSON_Parse(js) : NULL;
    CHECK(o && !cJSON_GetObjectItemCaseSensitive(o, "depth"), "no depth without a buffer");
    cJSON_Delete(o);
    free(js);
}

/* One line of a cohray-render batch: {"output": FILE, "request": {...}}. The request inside is
 * held to the same validation as a body, its fields named under "request.". */
static void batch_reject(int line, const char *json, const char *want_field, const char *want_err) {
    char out[PROTO_PATH_MAX], err[256], field[64];
    proto_request r;
    int rc = proto_batch_line_parse(json, strlen(json), out, &r, err, field);
    CHECK(rc == -1, "line %d: accepted: %s", line, json);
    CHECK(!strcmp(field, want_field), "line %d: field '%s', want '%s' (%s)", line, field,
          want_field, err);
    CHECK(strstr(err, want_err) != NULL, "line %d: err '%s' lacks '%s'", line, err, want_err);
}

static void test_batch_line(void) {
    const char *req = "{\"volume\":\"phantom:ml:16\",\"width\":8,\"height\":4,\"materials\":"
                      "[{\"range\":[0.5,1],\"color\":[1,1,1],\"opacity\":0.5}]}";
    char line[1024], out[PROTO_PATH_MAX], err[256], field[64];
    proto_request r, direct;
    snprintf(line, sizeof line, " {\"output\": \"dir/a.png\", \"request\": %s}\r\n", req);
    int rc = proto_batch_line_parse(line, strlen(line), out, &r, err, field);
    CHECK(rc == 0 && !strcmp(out, "dir/a.png"), "batch line: rc %d out '%s' err %s", rc, out, err);
    CHECK(proto_request_parse(req, strlen(req), &direct, err, field) == 0, "direct: %s", err);
    CHECK(rc == 0 && memcmp(&r, &direct, sizeof r) == 0, "batch request differs from the body's");
    snprintf(line, sizeof line, "{\"request\": %s}", req);
    rc = proto_batch_line_parse(line, strlen(line), out, &r, err, field);
    CHECK(rc == 0 && out[0] == 0, "no output: rc %d out '%s' err %s", rc, out, err);

    batch_reject(__LINE__, "", "", "batch line is empty");
    batch_reject(__LINE__, "[1]", "", "batch line must be a JSON object");
    batch_reject(__LINE__, "{\"output\": \"a.png\"", "", "batch line: invalid JSON");
    batch_reject(__LINE__, "{\"output\": \"a.png\"}", "request", "request is required");
    batch_reject(__LINE__, "{\"request\": 5}", "request", "request must be a JSON object");
    snprintf(line, sizeof line, "{\"output\": 7, \"request\": %s}", req);
    batch_reject(__LINE__, line, "output", "output must be a string");
    snprintf(line, sizeof line, "{\"output\": \"\", \"request\": %s}", req);
    batch_reject(__LINE__, line, "output", "output must not be empty");
    snprintf(line, sizeof line, "{\"output\": \"a\\u0000.png\", \"request\": %s}", req);
    batch_reject(__LINE__, line, "", "must not contain \\u0000");
    snprintf(line, sizeof line, "{\"output\": \"a\x01.png\", \"request\": %s}", req);
    batch_reject(__LINE__, line, "", "control character 0x01");
    snprintf(line, sizeof line, "{\"outpt\": \"a.png\", \"request\": %s}", req);
    batch_reject(__LINE__, line, "outpt", "outpt: unknown field (did you mean \"output\"?)");
    snprintf(line, sizeof line, "{\"output\": \"a.png\", \"output\": \"b.png\", \"request\": %s}",
             req);
    batch_reject(__LINE__, line, "output", "output: duplicate field");
    batch_reject(__LINE__, "{\"request\": {\"volume\": \"phantom:ml\", \"width\": 0}}",
                 "request.width", "request.width must be");
    batch_reject(__LINE__,
                 "{\"request\": {\"volume\": \"phantom:ml\", \"width\": 8, \"height\": 8, "
                 "\"materials\": [{\"range\": [1, 0], \"color\": [1, 1, 1], \"opacity\": 0.5}]}}",
                 "request.materials[0].range", "request.materials[0].range");
    batch_reject(__LINE__, "{\"request\": {\"volume\": \"x\", \"widht\": 8}}", "request.widht",
                 "request.widht: unknown field");
    batch_reject(__LINE__, "{\"request\": []}", "request", "request must be a JSON object");
}

/* cohray-render's parse: a preset's name taken off, --size over the text's size; anything else as
 * the plain parse, strict as ever. */
static void cli_reject(int line, const char *json, int preset, int w, int h, const char *want_field,
                       const char *want) {
    char err[256], field[64];
    proto_request r;
    int rc = proto_request_parse_cli(json, strlen(json), preset, w, h, &r, err, field);
    CHECK(rc == -1 && !strcmp(field, want_field) && strstr(err, want),
          "line %d: rc %d field '%s' err '%s' (want '%s': '%s')", line, rc, field, err, want_field,
          want);
}

static void test_cli(void) {
    const char *body = "{\"volume\":\"phantom:ml:16\",\"width\":8,\"height\":4,\"materials\":"
                       "[{\"range\":[0.5,1],\"color\":[1,1,1],\"opacity\":0.5}]}";
    const char *preset = "{\"name\":\"Soft\",\"volume\":\"phantom:ml:16\",\"materials\":"
                         "[{\"range\":[0.5,1],\"color\":[1,1,1],\"opacity\":0.5}]}";
    char err[256], field[64];
    proto_request direct, r;
    CHECK(proto_request_parse(body, strlen(body), &direct, err, field) == 0, "direct: %s", err);
    int rc = proto_request_parse_cli(body, strlen(body), 0, 0, 0, &r, err, field);
    CHECK(rc == 0 && memcmp(&r, &direct, sizeof r) == 0, "no size, not a preset: rc %d %s", rc,
          err);
    rc = proto_request_parse_cli(preset, strlen(preset), 1, 8, 4, &r, err, field);
    CHECK(rc == 0 && memcmp(&r, &direct, sizeof r) == 0, "preset at 8x4: rc %d %s", rc, err);
    rc = proto_request_parse_cli(body, strlen(body), 0, 30, 20, &r, err, field);
    CHECK(rc == 0 && r.width == 30 && r.height == 20, "size over the body's: rc %d %dx%d %s", rc,
          r.width, r.height, err);
    rc = proto_request_parse_cli(body, strlen(body), 1, 0, 5, &r, err, field);
    CHECK(rc == 0 && r.width == 8 && r.height == 5, "a preset with a size, height given: %dx%d %s",
          r.width, r.height, err);
    cli_reject(__LINE__, preset, 1, 0, 0, "width", "width is required");
    cli_reject(__LINE__, preset, 0, 8, 4, "name", "name: unknown field");
    cli_reject(__LINE__, "{\"name\":3,\"volume\":\"phantom:ml\"}", 1, 8, 4, "name",
               "name must be a string");
    cli_reject(__LINE__, "{\"id\":\"x\",\"volume\":\"phantom:ml\"}", 1, 8, 4, "id",
               "id: unknown field");
    cli_reject(__LINE__, body, 0, 70000, 4, "width", "width must be");
    cli_reject(__LINE__, "{\"volume\":\"phantom:ml\",\"width\":8,\"width\":9}", 0, 8, 4, "width",
               "width: duplicate field");
    cli_reject(__LINE__, "{\"volume\":\"a\\u0000b\"}", 1, 8, 4, "", "must not contain \\u0000");
    cli_reject(__LINE__, "{\"name\":\"x\"} trailing", 1, 8, 4, "", "preset: invalid JSON");
    cli_reject(__LINE__, "[]", 1, 8, 4, "", "preset must be a JSON object");
    cli_reject(__LINE__, "[]", 0, 8, 4, "", "request body must be a JSON object");
    cli_reject(__LINE__, "{\"name\":\"a\",\"name\":\"b\",\"volume\":\"phantom:ml\"}", 1, 8, 4,
               "name", "name: duplicate field");
}

int main(void) {
    test_example();
    test_defaults();
    test_options();
    test_body();
    test_required();
    test_size();
    test_camera();
    test_materials();
    test_options_bad();
    test_transfer_function();
    test_tf_as_materials();
    test_modes();
    test_shading();
    test_clipping();
    test_robustness();
    test_threads();
    test_formats();
    test_stats();
    test_stats_render();
    test_render_json_depth();
    test_batch_line();
    test_cli();
    return CHECK_DONE();
}
