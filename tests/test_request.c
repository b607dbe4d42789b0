/* test_request.c - proto/request (JSON -> proto_request, and cohray-render's batch lines) and
 * proto/stats (stats JSON).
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
    CHECK(R.opt.reuse == 1, "default reuse");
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
              d.opt.reuse == 1 && d.opt.step == 0.5 && d.opt.background[3] == 1,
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
    BAD(NULL, "\"transfer\": []", "transfer", "not supported");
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
    BAD(NULL, "\"mode\": \"mip\"", "mode", "composite");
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
    test_robustness();
    test_threads();
    test_formats();
    test_stats();
    test_batch_line();
    return CHECK_DONE();
}
