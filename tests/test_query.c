/* test_query.c - proto_request_parse_query(): GET /api/render's query parameters.
 *
 * The query form must accept exactly what the JSON form accepts and produce the same request, so
 * the main check parses the same content both ways and compares the two structs field by field.
 * Then every parameter is sent malformed and must be rejected with its JSON path in `field` and
 * in the message; the compact materials form (with and without the 'w' prefix), repeated and
 * unknown parameters get their own cases, and mutated query strings must not crash (ASan). */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../proto/request.h"
#include "check.h"

static proto_request RJ, RQ; /* ~5 KB each: static keeps the stack small */

/* ---- a query string "a=1&b=2" as the HTTP layer hands it over (no URL decoding needed here) */

#define QMAX 64
typedef struct qargs {
    char buf[8192];
    const char *k[QMAX], *v[QMAX];
    int n;
} qargs;

/* Splits at '&' and the first '='; a parameter without '=' gets a NULL value (as from "?flag"). */
static void qsplit(qargs *q, const char *qs) {
    snprintf(q->buf, sizeof q->buf, "%s", qs);
    q->n = 0;
    if (!q->buf[0]) return;
    for (char *p = q->buf; p && q->n < QMAX;) {
        char *amp = strchr(p, '&');
        if (amp) *amp = '\0';
        char *eq = strchr(p, '=');
        if (eq) *eq = '\0';
        q->k[q->n] = p;
        q->v[q->n] = eq ? eq + 1 : NULL;
        q->n++;
        p = amp ? amp + 1 : NULL;
    }
}

static int parse_q(const char *qs, proto_request *r, char err[256], char field[64]) {
    static qargs q;
    qsplit(&q, qs);
    return proto_request_parse_query(q.k, q.v, q.n, r, err, field);
}

/* ---- field-by-field comparison -------------------------------------------------------------- */

static int ndiff;
#define SAME(what, a, b)                                                                           \
    do {                                                                                           \
        if ((a) != (b)) {                                                                          \
            ndiff++;                                                                               \
            fprintf(stderr, "  line %d: %s differs: %.17g vs %.17g\n", line, what, (double)(a),    \
                    (double)(b));                                                                  \
        }                                                                                          \
    } while (0)

static void same_mat(int line, const char *pre, int i, const mat *a, const mat *b) {
    char w[64];
    snprintf(w, sizeof w, "%s[%d].lo", pre, i);
    SAME(w, a->lo, b->lo);
    snprintf(w, sizeof w, "%s[%d].hi", pre, i);
    SAME(w, a->hi, b->hi);
    for (int k = 0; k < 3; k++) {
        snprintf(w, sizeof w, "%s[%d].color[%d]", pre, i, k);
        SAME(w, a->color[k], b->color[k]);
    }
    snprintf(w, sizeof w, "%s[%d].extinction", pre, i);
    SAME(w, a->extinction, b->extinction);
}

/* Every field of proto_request, the derived material set included. */
static void same_request(int line, const proto_request *a, const proto_request *b) {
    char w[64];
    ndiff = 0;
    if (strcmp(a->volume, b->volume) != 0) {
        ndiff++;
        fprintf(stderr, "  line %d: volume differs: %s vs %s\n", line, a->volume, b->volume);
    }
    SAME("width", a->width, b->width);
    SAME("height", a->height, b->height);
    const cam_params *ca = &a->camera, *cb = &b->camera;
    SAME("camera.projection", ca->projection, cb->projection);
    SAME("camera.azimuth", ca->azimuth, cb->azimuth);
    SAME("camera.elevation", ca->elevation, cb->elevation);
    SAME("camera.roll", ca->roll, cb->roll);
    SAME("camera.zoom", ca->zoom, cb->zoom);
    SAME("camera.fov", ca->fov, cb->fov);
    SAME("camera.explicit_eye", ca->explicit_eye, cb->explicit_eye);
    for (int k = 0; k < 3; k++) {
        snprintf(w, sizeof w, "camera.eye[%d]", k);
        SAME(w, ca->eye[k], cb->eye[k]);
        snprintf(w, sizeof w, "camera.center[%d]", k);
        SAME(w, ca->center[k], cb->center[k]);
        snprintf(w, sizeof w, "camera.up[%d]", k);
        SAME(w, ca->up[k], cb->up[k]);
    }
    SAME("nmat", a->nmat, b->nmat);
    for (int i = 0; i < a->nmat && i < MAT_MAX; i++)
        same_mat(line, "materials", i, &a->materials[i], &b->materials[i]);
    SAME("mats.n", a->mats.n, b->mats.n);
    for (int i = 0; i < a->mats.n && i < MAT_MAX; i++)
        same_mat(line, "mats.m", i, &a->mats.m[i], &b->mats.m[i]);
    SAME("mats.nb", a->mats.nb, b->mats.nb);
    for (int i = 0; i < a->mats.nb && i < 2 * MAT_MAX; i++) {
        snprintf(w, sizeof w, "mats.bd[%d]", i);
        SAME(w, a->mats.bd[i], b->mats.bd[i]);
        snprintf(w, sizeof w, "mats.b[%d]", i);
        SAME(w, a->mats.b[i], b->mats.b[i]);
    }
    for (int i = 0; i <= a->mats.nb && i <= 2 * MAT_MAX; i++) {
        snprintf(w, sizeof w, "mats.slot_mat[%d]", i);
        SAME(w, a->mats.slot_mat[i], b->mats.slot_mat[i]);
    }
    SAME("has_tf", a->has_tf, b->has_tf);
    const tf_desc *ta = &a->tf, *tb = &b->tf;
    SAME("tf.ncolor", ta->ncolor, tb->ncolor);
    SAME("tf.nopacity", ta->nopacity, tb->nopacity);
    SAME("tf.ngrad", ta->ngrad, tb->ngrad);
    SAME("tf.unit_distance", ta->unit_distance, tb->unit_distance);
    for (int i = 0; i < MAT_MAX; i++) {
        snprintf(w, sizeof w, "tf.color[%d]", i);
        SAME(w, ta->color_v[i], tb->color_v[i]);
        for (int k = 0; k < 3; k++) SAME(w, ta->color[i][k], tb->color[i][k]);
        snprintf(w, sizeof w, "tf.opacity[%d]", i);
        SAME(w, ta->opacity_v[i], tb->opacity_v[i]);
        SAME(w, ta->opacity[i], tb->opacity[i]);
        snprintf(w, sizeof w, "tf.grad[%d]", i);
        SAME(w, ta->grad_g[i], tb->grad_g[i]);
        SAME(w, ta->grad_f[i], tb->grad_f[i]);
    }
    SAME("mats.from_tf", a->mats.from_tf, b->mats.from_tf);
    SAME("mats.unit_distance", a->mats.unit_distance, b->mats.unit_distance);
    SAME("mats.ngrad", a->mats.ngrad, b->mats.ngrad);
    for (int i = 0; i <= a->mats.nb && i <= 2 * MAT_MAX; i++) {
        const mat_ramp *ra = &a->mats.ramp[i], *rb = &b->mats.ramp[i];
        snprintf(w, sizeof w, "mats.ramp[%d]", i);
        SAME(w, ra->v0, rb->v0);
        SAME(w, ra->v1, rb->v1);
        SAME(w, ra->a0, rb->a0);
        SAME(w, ra->a1, rb->a1);
        for (int k = 0; k < 3; k++) {
            SAME(w, ra->c0[k], rb->c0[k]);
            SAME(w, ra->c1[k], rb->c1[k]);
        }
    }
    SAME("opt.mode", a->opt.mode, b->opt.mode);
    SAME("opt.iso", a->opt.iso, b->opt.iso);
    const rc_shading *sa = &a->opt.shading, *sb = &b->opt.shading;
    SAME("opt.shading.on", sa->on, sb->on);
    SAME("opt.shading.ambient", sa->ambient, sb->ambient);
    SAME("opt.shading.diffuse", sa->diffuse, sb->diffuse);
    SAME("opt.shading.specular", sa->specular, sb->specular);
    SAME("opt.shading.power", sa->power, sb->power);
    const rc_clip *ca_ = &a->opt.clip, *cb_ = &b->opt.clip;
    SAME("opt.clip.nplanes", ca_->nplanes, cb_->nplanes);
    for (int i = 0; i < RC_CLIP_MAX; i++)
        for (int k = 0; k < 3; k++) {
            snprintf(w, sizeof w, "opt.clip.point[%d][%d]", i, k);
            SAME(w, ca_->point[i][k], cb_->point[i][k]);
            snprintf(w, sizeof w, "opt.clip.normal[%d][%d]", i, k);
            SAME(w, ca_->normal[i][k], cb_->normal[i][k]);
        }
    SAME("opt.clip.crop", ca_->crop, cb_->crop);
    for (int k = 0; k < 3; k++) {
        snprintf(w, sizeof w, "opt.clip.crop_lo[%d]", k);
        SAME(w, ca_->crop_lo[k], cb_->crop_lo[k]);
        snprintf(w, sizeof w, "opt.clip.crop_hi[%d]", k);
        SAME(w, ca_->crop_hi[k], cb_->crop_hi[k]);
    }
    SAME("opt.algorithm", a->opt.algorithm, b->opt.algorithm);
    SAME("opt.split", a->opt.split, b->opt.split);
    SAME("opt.step", a->opt.step, b->opt.step);
    SAME("opt.bisect_tol", a->opt.bisect_tol, b->opt.bisect_tol);
    SAME("opt.min_transmittance", a->opt.min_transmittance, b->opt.min_transmittance);
    SAME("opt.reuse", a->opt.reuse, b->opt.reuse);
    for (int k = 0; k < 4; k++) {
        snprintf(w, sizeof w, "opt.background[%d]", k);
        SAME(w, a->opt.background[k], b->opt.background[k]);
    }
    SAME("tile_rows", a->tile_rows, b->tile_rows);
    SAME("format", a->format, b->format);
    SAME("format_given", a->format_given, b->format_given);
    SAME("quality", a->quality, b->quality);
    SAME("response", a->response, b->response);
    CHECK(ndiff == 0, "line %d: %d fields differ between the JSON and the query request", line,
          ndiff);
    /* And whatever the list above misses (both start from proto_request_default's zeros). */
    CHECK(memcmp(a, b, sizeof *a) == 0, "line %d: the requests' bytes differ", line);
}

/* The JSON body and the query string must both parse, to equal requests. */
static void equal_forms(int line, const char *json, const char *qs) {
    char ej[256] = "", fj[64] = "", eq[256] = "", fq[64] = "";
    int rj = proto_request_parse(json, strlen(json), &RJ, ej, fj);
    int rq = parse_q(qs, &RQ, eq, fq);
    CHECK(rj == 0, "line %d: JSON rejected: %s", line, ej);
    CHECK(rq == 0, "line %d: query rejected: %s (field %s)", line, eq, fq);
    if (rj == 0 && rq == 0) same_request(line, &RJ, &RQ);
}
#define EQUAL(json, qs) equal_forms(__LINE__, json, qs)

static void test_equal(void) {
    /* The example request (config/demo.json): perspective, one material by extinction, one by
     * opacity. */
    EQUAL("{\"volume\": \"phantom:tangent:128\", \"width\": 512, \"height\": 512,"
          " \"camera\": {\"projection\": \"perspective\", \"azimuth\": 30, \"elevation\": 20,"
          " \"roll\": 0, \"zoom\": 1, \"fov\": 30},"
          " \"materials\": [{\"range\": [30, 100], \"color\": [0.2, 0.4, 1.0], \"extinction\": "
          "0.02}, {\"range\": [100, 255], \"color\": [1.0, 0.9, 0.6], \"opacity\": 0.18}],"
          " \"background\": [0, 0, 0, 1], \"algorithm\": \"coherent\", \"split\": \"exact\","
          " \"step\": 0.5, \"tile_rows\": 8, \"format\": \"png\", \"quality\": 90}",
          "volume=phantom:tangent:128&width=512&height=512&projection=perspective&azimuth=30"
          "&elevation=20&roll=0&zoom=1&fov=30"
          "&materials=30,100,0.2,0.4,1.0,w0.02;100,255,1.0,0.9,0.6,0.18"
          "&background=0,0,0,1&algorithm=coherent&split=exact&step=0.5&tile_rows=8&format=png"
          "&quality=90");
    /* The same with the parameters in another order. */
    EQUAL("{\"volume\": \"phantom:tangent:128\", \"width\": 512, \"height\": 512,"
          " \"camera\": {\"projection\": \"perspective\", \"azimuth\": 30, \"fov\": 30},"
          " \"materials\": [{\"range\": [30, 100], \"color\": [0.2, 0.4, 1.0], \"extinction\": "
          "0.02}, {\"range\": [100, 255], \"color\": [1.0, 0.9, 0.6], \"opacity\": 0.18}]}",
          "fov=30&materials=30,100,0.2,0.4,1.0,w0.02;100,255,1.0,0.9,0.6,0.18&height=512"
          "&azimuth=30&volume=phantom:tangent:128&projection=perspective&width=512");
    /* A named view with angles added to it. */
    EQUAL("{\"volume\": \"mri-head\", \"width\": 64, \"height\": 64,"
          " \"camera\": {\"view\": \"left\", \"elevation\": 10},"
          " \"materials\": [{\"range\": [30, 100], \"color\": [1, 1, 1], \"extinction\": 0.1}]}",
          "volume=mri-head&width=64&height=64&view=left&elevation=10"
          "&materials=30,100,1,1,1,w0.1");
    /* Every other field: explicit eye/center/up, the other choices, exponents, signs. */
    EQUAL("{\"volume\": \"ct-head\", \"width\": 300, \"height\": 200,"
          " \"camera\": {\"projection\": \"orthographic\", \"eye\": [0, -2.5e2, 100],"
          " \"center\": [1, 2, 3], \"up\": [0, 0, 7], \"zoom\": 2.25},"
          " \"materials\": [{\"range\": [-1000, -400.5], \"color\": [0, 0, 0], \"opacity\": 0},"
          " {\"range\": [300, 3000], \"color\": [1, 1, 0.95], \"extinction\": 1.5e-3}],"
          " \"background\": [1, 0.5, 0.25, 0], \"mode\": \"composite\", \"algorithm\": \"fixed\","
          " \"split\": \"bisect\", \"step\": 0.125, \"bisect_tol\": 0.001,"
          " \"min_transmittance\": 0, \"reuse\": false, \"tile_rows\": 200, \"format\": \"jpg\","
          " \"quality\": 75, \"response\": \"json\"}",
          "volume=ct-head&width=300&height=200&projection=orthographic&eye=0,-2.5e2,100"
          "&center=1,2,3&up=0,0,7&zoom=2.25"
          "&materials=-1000,-400.5,0,0,0,0;300,3000,1,1,0.95,w1.5e-3&background=1,0.5,0.25,0"
          "&mode=composite&algorithm=fixed&split=bisect&step=0.125&bisect_tol=0.001"
          "&min_transmittance=0&reuse=false&tile_rows=200&format=jpg&quality=75&response=json");
    /* The minimal request: everything else at its default. */
    EQUAL("{\"volume\": \"v\", \"width\": 1, \"height\": 1, \"materials\": [{\"range\": [0, 1],"
          " \"color\": [1, 1, 1], \"extinction\": 1}]}",
          "volume=v&width=1&height=1&materials=0,1,1,1,1,w1");
    /* reuse: true/false and 1/0. */
    const char *jr = "{\"volume\": \"v\", \"width\": 4, \"height\": 4, \"reuse\": %s,"
                     " \"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"opacity\": "
                     "0.5}]}";
    const char *qr = "volume=v&width=4&height=4&reuse=%s&materials=0,1,1,1,1,0.5";
    static const char *const reuse[][2] = {
        {"true", "true"}, {"true", "1"}, {"false", "false"}, {"false", "0"}};
    for (int i = 0; i < 4; i++) {
        char j[512], q[512];
        snprintf(j, sizeof j, jr, reuse[i][0]);
        snprintf(q, sizeof q, qr, reuse[i][1]);
        EQUAL(j, q);
    }
    /* Whole numbers written as 8e2, 800.0 are whole. */
    EQUAL("{\"volume\": \"v\", \"width\": 800, \"height\": 16, \"quality\": 100,"
          " \"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"opacity\": 0.5}]}",
          "volume=v&width=8e2&height=16.0&quality=1e2&materials=0,1,1,1,1,0.5");
    /* 32 materials (the maximum), alternating opacity and extinction. */
    {
        char j[8192] = "{\"volume\": \"v\", \"width\": 8, \"height\": 8, \"materials\": [";
        char q[8192] = "volume=v&width=8&height=8&materials=";
        for (int i = 0; i < MAT_MAX; i++) {
            size_t lj = strlen(j), lq = strlen(q);
            snprintf(j + lj, sizeof j - lj,
                     "%s{\"range\": [%d, %d.5], \"color\": [0.%d, 0.5, 1], \"%s\": 0.0%d}",
                     i ? ", " : "", 10 * i, 10 * i + 5, i % 10, i % 2 ? "extinction" : "opacity",
                     i % 10);
            snprintf(q + lq, sizeof q - lq, "%s%d,%d.5,0.%d,0.5,1,%s0.0%d", i ? ";" : "", 10 * i,
                     10 * i + 5, i % 10, i % 2 ? "w" : "", i % 10);
        }
        strcat(j, "]}");
        EQUAL(j, q);
        CHECK(RQ.nmat == MAT_MAX, "32 materials: nmat %d", RQ.nmat);
    }
    /* The 'w' prefix: extinction as given; without it, opacity a gives -ln(1 - a). */
    {
        char err[256], field[64];
        int rc = parse_q("volume=v&width=2&height=2&materials=30,100,0.2,0.4,1,w0.02;"
                         "100,255,1,0.9,0.6,0.18",
                         &RQ, err, field);
        CHECK(rc == 0, "compact materials rejected: %s", err);
        CHECK(RQ.nmat == 2, "nmat %d", RQ.nmat);
        CHECK(RQ.materials[0].lo == 30 && RQ.materials[0].hi == 100, "m0 range");
        CHECK(RQ.materials[0].color[0] == 0.2f && RQ.materials[0].color[1] == 0.4f &&
                  RQ.materials[0].color[2] == 1.0f,
              "m0 color");
        CHECK(RQ.materials[0].extinction == 0.02, "m0 extinction %.17g",
              RQ.materials[0].extinction);
        CHECK_NEAR(RQ.materials[1].extinction, -log(1 - 0.18), 1e-15, "m1 from opacity");
        CHECK(RQ.materials[1].color[1] == 0.9f, "m1 color");
    }
}

/* ---- malformed parameters ----------------------------------------------------------------- */

#define BASEQ "volume=v&width=64&height=48&materials=30,100,1,1,1,w0.1"

/* The query must be rejected with field == want, want in the message and (if given) part. */
static void reject_q(int line, const char *qs, const char *want, const char *part) {
    char err[256] = "", field[64] = "?";
    int rc = parse_q(qs, &RQ, err, field);
    CHECK(rc == -1, "line %d: accepted: %s", line, qs);
    CHECK(strcmp(field, want) == 0, "line %d: field \"%s\", want \"%s\" (err: %s) for %s", line,
          field, want, err, qs);
    CHECK(err[0] != '\0', "line %d: empty message", line);
    if (want[0])
        CHECK(strstr(err, want) != NULL, "line %d: message does not name %s: %s", line, want, err);
    if (part)
        CHECK(strstr(err, part) != NULL, "line %d: message lacks \"%s\": %s", line, part, err);
}
/* BADQ(extra, field, part): BASEQ plus extra parameters. BADL: a literal query. */
#define BADQ(extra, want, part) reject_q(__LINE__, BASEQ "&" extra, want, part)
#define BADL(qs, want, part)    reject_q(__LINE__, qs, want, part)
#define MAT                     "materials=30,100,1,1,1,w0.1"

static void test_numbers(void) {
    /* Each number parameter: junk, spaces, hex, inf/nan, overflow, empty, no value. */
    static const char *const junk[] = {"abc",   "12px", " 5",  "5 ",  "0x10", "inf", "-inf", "nan",
                                       "1e999", "",     "1,2", "--1", "1e",   "+",   "."};
    static const char *const keys[][2] = {{"width", "width"},
                                          {"height", "height"},
                                          {"azimuth", "camera.azimuth"},
                                          {"elevation", "camera.elevation"},
                                          {"roll", "camera.roll"},
                                          {"zoom", "camera.zoom"},
                                          {"fov", "camera.fov"},
                                          {"step", "step"},
                                          {"bisect_tol", "bisect_tol"},
                                          {"min_transmittance", "min_transmittance"},
                                          {"tile_rows", "tile_rows"},
                                          {"quality", "quality"}};
    for (size_t k = 0; k < sizeof keys / sizeof *keys; k++)
        for (size_t j = 0; j < sizeof junk / sizeof *junk; j++) {
            char qs[512];
            if (strcmp(keys[k][0], "width") == 0 || strcmp(keys[k][0], "height") == 0)
                snprintf(qs, sizeof qs, "volume=v&%s=%s&%s=8&" MAT, keys[k][0], junk[j],
                         strcmp(keys[k][0], "width") ? "width" : "height");
            else
                snprintf(qs, sizeof qs, BASEQ "&%s=%s", keys[k][0], junk[j]);
            reject_q(__LINE__, qs, keys[k][1], NULL);
        }
    /* No '=' at all: a NULL value counts as "". */
    BADQ("zoom", "camera.zoom", "number");
    /* The message shows what was sent. */
    BADQ("zoom=12px", "camera.zoom", "\"12px\"");
    BADL("volume=v&width=1.5&height=8&" MAT, "width", "whole");
    BADL("volume=v&width=0&height=8&" MAT, "width", "1..8192");
    BADL("volume=v&width=8193&height=8&" MAT, "width", "1..8192");
    BADL("volume=v&width=8&height=-1&" MAT, "height", "1..8192");
    BADQ("zoom=0", "camera.zoom", "> 0");
    BADQ("fov=180", "camera.fov", "(0, 180)");
    BADQ("step=0", "step", "> 0");
    BADQ("bisect_tol=-1", "bisect_tol", "> 0");
    BADQ("min_transmittance=1", "min_transmittance", "[0, 1)");
    BADQ("tile_rows=0", "tile_rows", "1..48");
    BADQ("tile_rows=49", "tile_rows", "1..48");
    BADQ("tile_rows=2.5", "tile_rows", "whole");
    BADQ("quality=101", "quality", "1..100");
    BADQ("quality=50.5", "quality", "whole");
}

static void test_strings(void) {
    BADL("volume=&width=8&height=8&" MAT, "volume", "empty");
    BADL("volume&width=8&height=8&" MAT, "volume", "empty");
    BADQ("projection=fisheye", "camera.projection", "fisheye");
    BADQ("algorithm=fast", "algorithm", "fast");
    BADQ("split=newton", "split", "exact");
    BADQ("format=gif", "format", "gif");
    BADQ("format=PNG", "format", "png");
    BADQ("response=html", "response", "image, json");
    BADQ("mode=MIP", "mode", "composite, mip, minip, average, isosurface");
    BADQ("transfer=0,0,0,0", "transfer", "did you mean \"tf_color\"");
    BADQ("reuse=yes", "reuse", "true or false");
    BADQ("reuse=TRUE", "reuse", "true or false");
    BADQ("reuse=2", "reuse", "true or false");
    BADQ("reuse=", "reuse", "true or false");
    /* Required fields. */
    BADL("width=8&height=8&" MAT, "volume", "required");
    BADL("volume=v&height=8&" MAT, "width", "required");
    BADL("volume=v&width=8&" MAT, "height", "required");
    BADL("volume=v&width=8&height=8", "materials", "required");
    BADL("", "volume", "required");
}

static void test_vectors(void) {
    const char *E = "eye=0,0,5&center=0,0,0&up=0,1,0";
    (void)E;
    BADQ("eye=0,0,5", "camera.center", "required");
    BADQ("eye=0,0,5&center=0,0,0&view=left", "camera.view", "cannot be combined");
    BADQ("view=front", "camera.view", "anterior");
    BADQ("eye=0,0&center=0,0,0&up=0,1,0", "camera.eye", "3 numbers");
    BADQ("eye=0,0,5,1&center=0,0,0&up=0,1,0", "camera.eye", "3 numbers");
    BADQ("eye=&center=0,0,0&up=0,1,0", "camera.eye", "3 numbers");
    BADQ("eye=0,x,5&center=0,0,0&up=0,1,0", "camera.eye", "camera.eye[1]");
    BADQ("eye=0,,5&center=0,0,0&up=0,1,0", "camera.eye", "camera.eye[1]");
    BADQ("eye=0,0,5&center=0,0,1e999&up=0,1,0", "camera.center", "camera.center[2]");
    BADQ("eye=1,2,3&center=1,2,3&up=0,1,0", "camera.center", "differ");
    BADQ("eye=0,0,5&center=0,0,0&up=0,0,0", "camera.up", "nonzero");
    BADQ("eye=0,0,5&center=0,0,0&up=0,0,-2", "camera.up", "parallel");
    BADQ("eye=0,0,5&center=0,0,0&up=0,1,0&azimuth=30", "camera.azimuth", "cannot be combined");
    BADQ("background=0,0,0", "background", "4 numbers");
    BADQ("background=0,0,0,1,1", "background", "4 numbers");
    BADQ("background=0,0,0,2", "background", "background[3]");
    BADQ("background=0,0,-1,1", "background", "[0, 1]");
    BADQ("background=black", "background", "4 numbers");
    BADQ("background=0,0,0,1,", "background", "4 numbers");
}

static void test_materials(void) {
#define MQ(m) "volume=v&width=8&height=8&materials=" m
    /* Wrong count: the material as a whole. */
    BADL(MQ("30,100,1,1,1"), "materials[0]", "6 numbers");
    BADL(MQ("30,100,1,1,1,0.5,7"), "materials[0]", "got 7");
    BADL(MQ("0,10,1,1,1,w1;30,100,1,1"), "materials[1]", "got 4");
    BADL(MQ("0,10,1,1,1,w1;"), "materials[1]", "got 0");
    BADL(MQ(";0,10,1,1,1,w1"), "materials[0]", "got 0");
    BADL(MQ(""), "materials", "1..32");
    /* Each number names its field. */
    BADL(MQ("x,100,1,1,1,0.5"), "materials[0].range", "materials[0].range[0]");
    BADL(MQ("30,100x,1,1,1,0.5"), "materials[0].range", "materials[0].range[1]");
    BADL(MQ("100,30,1,1,1,0.5"), "materials[0].range", "lo < hi");
    BADL(MQ("30,1e999,1,1,1,0.5"), "materials[0].range", "finite");
    BADL(MQ("0,10,1,1,1,w1;30,100,0.2,0.4,x,0.1"), "materials[1].color", "materials[1].color[2]");
    BADL(MQ("30,100,1.5,1,1,0.5"), "materials[0].color", "[0, 1]");
    BADL(MQ("30,100,1,w1,1,0.5"), "materials[0].color", "materials[0].color[1]");
    BADL(MQ("30,100,1,1,1,1"), "materials[0].opacity", "[0, 1)");
    BADL(MQ("30,100,1,1,1,-0.1"), "materials[0].opacity", "[0, 1)");
    BADL(MQ("30,100,1,1,1,0.5x"), "materials[0].opacity", "number");
    BADL(MQ("30,100,1,1,1,W0.5"), "materials[0].opacity", "number");
    BADL(MQ("30,100,1,1,1,"), "materials[0].opacity", "number");
    BADL(MQ("30,100,1,1,1,w-1"), "materials[0].extinction", ">= 0");
    BADL(MQ("30,100,1,1,1,wx"), "materials[0].extinction", "number");
    BADL(MQ("30,100,1,1,1,wx"), "materials[0].extinction", "(got \"wx\")");
    BADL(MQ("30,100,1,1,1,w"), "materials[0].extinction", "number");
    BADL(MQ("30,100,1,1,1,ww1"), "materials[0].extinction", "number");
    BADL(MQ("30,100,1,1,1,w1e999"), "materials[0].extinction", "finite");
    /* Overlap: the later material's range, as in JSON. */
    BADL(MQ("30,100,1,1,1,w1;50,60,1,1,1,w1"), "materials[1].range", "overlaps materials[0]");
    /* 33 materials. */
    {
        char q[4096] = MQ("");
        for (int i = 0; i <= MAT_MAX; i++) {
            size_t l = strlen(q);
            snprintf(q + l, sizeof q - l, "%s%d,%d,0,0,0,w1", i ? ";" : "", i, i + 1);
        }
        BADL(q, "materials", "got 33");
    }
#undef MQ
}

/* ---- transfer functions, modes, shading, clipping ------------------------------------------ */

#define JBASE "\"volume\": \"v\", \"width\": 8, \"height\": 8"
#define QBASE "volume=v&width=8&height=8"
#define JTF                                                                                        \
    "\"transfer_function\": {\"color\": [[0, 0, 0, 0], [100, 1, 0.5, 0.25], [100, 0.5, 0.5, "      \
    "0.5], [2e2, 1, 1, 1]], \"opacity\": [[20, 0], [100, 0.5], [250, 0.9]]"
#define QTF                                                                                        \
    "tf_color=0,0,0,0;100,1,0.5,0.25;100,0.5,0.5,0.5;2e2,1,1,1&tf_opacity=20,0;100,0.5;250,0.9"

static void test_features_equal(void) {
    /* A transfer function, with and without its optional parts. */
    EQUAL("{" JBASE ", " JTF "}}", QBASE "&" QTF);
    EQUAL("{" JBASE ", " JTF ", \"unit_distance\": 0.25}, \"gradient_opacity\": [[0, 0], [5, 1]]}",
          QBASE "&gradient_opacity=0,0;5,1&" QTF "&tf_unit_distance=0.25");
    CHECK(RQ.has_tf && RQ.tf.unit_distance == 0.25 && RQ.tf.ngrad == 2, "query tf");
    EQUAL("{" JBASE ", \"transfer_function\": {\"color\": [[-1e3, 0, 1, 0]], \"opacity\": [[5, "
          "0]]}}",
          QBASE "&tf_color=-1e3,0,1,0&tf_opacity=5,0");
    /* The modes; isosurface with each model and with none. */
    static const char *const modes[] = {"composite", "mip", "minip", "average"};
    for (int i = 0; i < 4; i++) {
        char j[512], q[512];
        snprintf(j, sizeof j, "{" JBASE ", \"mode\": \"%s\", " JTF "}}", modes[i]);
        snprintf(q, sizeof q, QBASE "&mode=%s&" QTF, modes[i]);
        EQUAL(j, q);
        snprintf(j, sizeof j,
                 "{" JBASE ", \"mode\": \"%s\", \"materials\": [{\"range\": [0, 1], \"color\": "
                 "[1, 1, 1], \"opacity\": 0.5}]}",
                 modes[i]);
        snprintf(q, sizeof q, QBASE "&mode=%s&materials=0,1,1,1,1,0.5", modes[i]);
        EQUAL(j, q);
    }
    EQUAL("{" JBASE ", \"mode\": \"isosurface\", \"iso\": -7.5}",
          QBASE "&mode=isosurface&iso=-7.5");
    EQUAL("{" JBASE ", \"mode\": \"isosurface\", \"iso\": 100, " JTF "}}",
          QBASE "&" QTF "&iso=100&mode=isosurface");
    EQUAL("{" JBASE ", \"mode\": \"isosurface\", \"iso\": 0.5, \"materials\": [{\"range\": [0, "
          "1], \"color\": [1, 0, 0], \"extinction\": 2}]}",
          QBASE "&mode=isosurface&iso=0.5&materials=0,1,1,0,0,w2");
    /* Shading: the boolean, the coefficients (alone, or with true). */
#define JM ", \"materials\": [{\"range\": [0, 1], \"color\": [1, 1, 1], \"opacity\": 0.5}]"
#define QM "&materials=0,1,1,1,1,0.5"
    EQUAL("{" JBASE JM ", \"shading\": true}", QBASE QM "&shading=true");
    EQUAL("{" JBASE JM ", \"shading\": true}", QBASE QM "&shading=1");
    EQUAL("{" JBASE JM ", \"shading\": false}", QBASE QM "&shading=0");
    EQUAL("{" JBASE JM ", \"shading\": false}", QBASE QM "&shading=false");
    EQUAL("{" JBASE JM ", \"shading\": {\"ambient\": 0.3}}", QBASE QM "&ambient=0.3");
    EQUAL("{" JBASE JM ", \"shading\": {\"diffuse\": 0.5, \"specular_power\": 64}}",
          QBASE QM "&specular_power=64&shading=true&diffuse=0.5");
    EQUAL("{" JBASE JM ", \"shading\": {\"ambient\": 0, \"diffuse\": 1, \"specular\": 0.5, "
          "\"specular_power\": 1e1}}",
          QBASE QM "&ambient=0&diffuse=1&specular=0.5&specular_power=1e1");
    CHECK(RQ.opt.shading.on && RQ.opt.shading.specular == 0.5 && RQ.opt.shading.power == 10,
          "query shading");
    /* Clipping. */
    EQUAL("{" JBASE JM ", \"clip_planes\": [{\"point\": [1, 2, 3], \"normal\": [0, 0, -1]}]}",
          QBASE QM "&clip_planes=1,2,3,0,0,-1");
    EQUAL("{" JBASE JM
          ", \"clip_planes\": [{\"point\": [0, 0, 0], \"normal\": [1, 0, 0]}, {\"point\": [5, 5, "
          "5], \"normal\": [-1, -1, 0]}], \"crop\": [0, 10, -2.5, 2.5, 1e1, 2e1]}",
          QBASE QM "&crop=0,10,-2.5,2.5,1e1,2e1&clip_planes=0,0,0,1,0,0;5,5,5,-1,-1,0");
    CHECK(RQ.opt.clip.nplanes == 2 && RQ.opt.clip.crop && RQ.opt.clip.crop_hi[2] == 20,
          "query clip");
    /* Everything at once. */
    EQUAL("{" JBASE ", \"mode\": \"mip\", " JTF ", \"unit_distance\": 3}, \"gradient_opacity\": "
          "[[1, 0.5]], \"shading\": {\"specular\": 0}, \"clip_planes\": [{\"point\": [0, 0, 0], "
          "\"normal\": [0, 1, 0]}], \"crop\": [0, 1, 0, 1, 0, 1]}",
          QBASE "&mode=mip&" QTF "&tf_unit_distance=3&gradient_opacity=1,0.5&specular=0"
                "&clip_planes=0,0,0,0,1,0&crop=0,1,0,1,0,1");
#undef JM
#undef QM
}

static void test_features_bad(void) {
#define QT(extra) QBASE "&" QTF "&" extra
    /* The transfer function's parameters name their JSON fields. */
    BADL(QBASE "&tf_opacity=0,0.5", "transfer_function.color", "required");
    BADL(QBASE "&tf_color=0,1,1,1", "transfer_function.opacity", "required");
    BADL(QBASE "&tf_unit_distance=2", "transfer_function.color", "required");
    BADL(QBASE "&tf_color=&tf_opacity=0,0.5", "transfer_function.color", "got \"\"");
    BADL(QBASE "&tf_color&tf_opacity=0,0.5", "transfer_function.color", "got \"\"");
    BADL(QBASE "&tf_color=0,1,1&tf_opacity=0,0.5", "transfer_function.color[0]",
         "4 numbers (got 3)");
    BADL(QBASE "&tf_color=0,1,1,1;&tf_opacity=0,0.5", "transfer_function.color[1]", "got \"\"");
    BADL(QBASE "&tf_color=0,1,1,1;;1,1,1,1&tf_opacity=0,0.5", "transfer_function.color[1]",
         "got \"\"");
    BADL(QBASE "&tf_color=0,1,x,1&tf_opacity=0,0.5", "transfer_function.color[0]",
         "transfer_function.color[0][2]");
    BADL(QBASE "&tf_color=0,1,1.5,1&tf_opacity=0,0.5", "transfer_function.color[0]",
         "g must be in [0, 1]");
    BADL(QBASE "&tf_color=5,1,1,1;4,1,1,1&tf_opacity=0,0.5", "transfer_function.color[1]",
         "must not decrease");
    BADL(QBASE "&tf_color=0,1,1,1&tf_opacity=0,1.5", "transfer_function.opacity[0]", "[0, 1]");
    BADL(QBASE "&tf_color=0,1,1,1&tf_opacity=0,0.5,1", "transfer_function.opacity[0]", "2 numbers");
    BADL(QT("tf_unit_distance=0"), "transfer_function.unit_distance", "> 0");
    BADL(QT("tf_unit_distance=inf"), "transfer_function.unit_distance", "number");
    BADL(QT("tf_unit_distance="), "transfer_function.unit_distance", "number");
    BADL(QT("gradient_opacity=0,1;0,0"), "gradient_opacity[1]", "increase");
    BADL(QT("gradient_opacity=-1,1"), "gradient_opacity[0]", "g must be");
    BADL(QT("gradient_opacity=0,2"), "gradient_opacity[0]", "factor must be");
    BADL(QT("gradient_opacity="), "gradient_opacity", "points");
    BADL(QT(MAT), "transfer_function", "cannot be combined with materials");
    BADQ("gradient_opacity=0,1", "gradient_opacity", "needs a transfer_function");
    BADL(QT("tf_color=0,1,1,1"), "transfer_function.color", "twice");
    /* Modes. */
    BADQ("mode=isosurface", "iso", "required");
    BADQ("iso=5", "iso", "only for mode");
    BADQ("mode=isosurface&iso=x", "iso", "number");
    BADQ("mode=isosurface&iso=", "iso", "number");
    BADL(QBASE "&mode=mip", "materials", "required");
    BADL(QBASE, "materials", "required");
    /* Shading: the coefficients' fields, and shading= against them. */
    BADQ("shading=yes", "shading", "true, false or an object");
    BADQ("shading=", "shading", "true, false or an object");
    BADQ("ambient=-1", "shading.ambient", ">= 0");
    BADQ("diffuse=1e999", "shading.diffuse", "finite");
    BADQ("specular=x", "shading.specular", "number");
    BADQ("specular_power=0", "shading.specular_power", "> 0");
    BADQ("shading=false&ambient=0.2", "shading", "cannot be false when ambient is given");
    BADQ("specular=0.2&shading=0", "shading", "cannot be false when specular is given");
    BADQ("shading=yes&diffuse=0.2", "shading", "anything but true");
    BADQ("ambient=0.1&ambient=0.2", "shading.ambient", "twice");
    /* Clipping. */
    BADQ("clip_planes=", "clip_planes", "1..6 planes");
    BADQ("clip_planes=0,0,0,1,0", "clip_planes[0]", "6 numbers px,py,pz,nx,ny,nz (got 5)");
    BADQ("clip_planes=0,0,0,1,0,0;1,1,1,1,1,1,1", "clip_planes[1]", "got 7");
    BADQ("clip_planes=0,0,0,1,0,0;", "clip_planes[1]", "got 0");
    BADQ("clip_planes=0,0,0,0,0,0", "clip_planes[0].normal", "nonzero");
    BADQ("clip_planes=0,x,0,1,0,0", "clip_planes[0].point", "clip_planes[0].point[1]");
    BADQ("clip_planes=0,0,0,1,0,1e999", "clip_planes[0].normal", "clip_planes[0].normal[2]");
    {
        char q[1024] = BASEQ "&clip_planes=";
        for (int i = 0; i <= RC_CLIP_MAX; i++) strcat(q, i ? ";0,0,0,1,0,0" : "0,0,0,1,0,0");
        BADL(q, "clip_planes", "got 7");
    }
    BADQ("crop=0,1,0,1,0", "crop", "6 numbers");
    BADQ("crop=0,1,1,0,0,1", "crop", "y0 < y1");
    BADQ("crop=0,1,0,1,0,x", "crop", "crop[5]");
    BADQ("crop=", "crop", "6 numbers");
    /* Names: JSON paths and keys point at the parameter. */
    BADQ("transfer_function.color=0,1,1,1", "transfer_function.color", "did you mean \"tf_color\"");
    BADQ("unit_distance=2", "unit_distance", "did you mean \"tf_unit_distance\"");
    BADQ("opacity=0,0.5", "opacity", "did you mean \"tf_opacity\"");
    BADQ("shading.ambient=0.1", "shading.ambient", "did you mean \"ambient\"");
    BADQ("specularpower=5", "specularpower", "did you mean \"specular_power\"");
    BADQ("clip_plane=0,0,0,1,0,0", "clip_plane", "did you mean \"clip_planes\"");
#undef QT
}

static void test_keys(void) {
    /* Unknown: named, with a hint when one is close. */
    BADQ("widht=64", "widht", "unknown parameter");
    BADQ("widht=64", "widht", "did you mean \"width\"");
    BADQ("Zoom=2", "Zoom", "did you mean \"zoom\"");
    BADQ("azim=30", "azim", "did you mean \"azimuth\"");
    BADQ("camera.zoom=2", "camera.zoom", "did you mean \"zoom\"");
    BADQ("colour=1", "colour", "unknown parameter");
    BADQ("camera={}", "camera", "unknown parameter");
    BADQ("x=1", "x", "unknown parameter");
    /* Given twice: the field's JSON path, even with the same value. */
    BADQ("width=64", "width", "twice");
    BADQ("zoom=2&zoom=2", "camera.zoom", "twice");
    BADQ("materials=0,1,1,1,1,w1", "materials", "twice");
    BADQ("reuse=1&reuse=0", "reuse", "twice");
    /* An empty name. */
    BADQ("=5", "", "empty name");
    /* A long unknown key is cut, not overflowed. */
    {
        char q[1024] = BASEQ "&";
        size_t l = strlen(q);
        memset(q + l, 'k', 300);
        strcpy(q + l + 300, "=1");
        char err[256], field[64];
        CHECK(parse_q(q, &RQ, err, field) == -1, "long key accepted");
        CHECK(strlen(field) < 64 && strncmp(field, "kkkk", 4) == 0, "long key field %s", field);
        CHECK(strstr(err, "unknown parameter") != NULL, "long key message %s", err);
    }
    /* Bad argument lists. */
    {
        char err[256], field[64];
        CHECK(proto_request_parse_query(NULL, NULL, 1, &RQ, err, field) == -1 && err[0],
              "NULL keys with n = 1");
        CHECK(proto_request_parse_query(NULL, NULL, -1, &RQ, err, field) == -1 && err[0], "n = -1");
        CHECK(proto_request_parse_query(NULL, NULL, 0, &RQ, err, field) == -1 &&
                  strcmp(field, "volume") == 0,
              "no parameters: volume is required (%s)", err);
        const char *k[] = {"volume", "width", "height", "materials"};
        CHECK(proto_request_parse_query(k, NULL, 4, &RQ, err, field) == -1 &&
                  strcmp(field, "volume") == 0,
              "NULL values: all empty (%s)", err);
        const char *nk[] = {"volume", NULL};
        const char *nv[] = {"v", "1"};
        CHECK(proto_request_parse_query(nk, nv, 2, &RQ, err, field) == -1 && err[0], "a NULL key");
    }
}

/* Mutations of a good query: each byte replaced by each of a few troublesome characters must be
 * accepted or rejected with a message, never crash; accepted ones must equal what the JSON form
 * of the same request gives (checked for the unmutated query in test_equal). */
static void test_robustness(void) {
    static const char *const good[] = {
        "volume=phantom:nested&width=32&height=24&projection=perspective"
        "&eye=0,1,5&center=0,0,0&up=0,1,0&fov=40"
        "&materials=30,100,0.2,0.4,1,w0.02;100,255,1,0.9,0.6,0.18"
        "&background=0,0,0,1&tile_rows=4&reuse=0",
        "volume=phantom:nested&width=32&height=24&mode=isosurface&iso=50"
        "&tf_color=0,1,1,1;50,0.5,0.5,0&tf_opacity=0,0;100,0.9&tf_unit_distance=2"
        "&gradient_opacity=0,0;9,1&shading=1&ambient=0.2&specular_power=8"
        "&clip_planes=0,0,0,1,0,0;1,2,3,0,-1,0&crop=0,9,0,9,-1,9"};
    static const char subst[] = {'&', '=', ',', ';', 'w', '.', 'e', '-', '9', 'x', '\0'};
    for (size_t g = 0; g < sizeof good / sizeof *good; g++) {
        size_t n = strlen(good[g]);
        int accepted = 0, rejected = 0, silent = 0;
        char q[512], err[256], field[64];
        for (size_t i = 0; i < n; i++)
            for (size_t s = 0; s < sizeof subst; s++) {
                memcpy(q, good[g], n + 1);
                q[i] = subst[s];
                err[0] = '\0';
                if (parse_q(q, &RQ, err, field) == 0)
                    accepted++;
                else if (err[0])
                    rejected++;
                else
                    silent++;
            }
        CHECK(silent == 0, "query %zu: %d rejections without a message", g, silent);
        CHECK(accepted > 0 && rejected > 0, "query %zu: mutations: %d accepted, %d rejected", g,
              accepted, rejected);
    }
}

/* Out of memory at each of cJSON's allocations in turn: an error saying so, never a crash or a
 * leak (LeakSanitizer checks the latter under `make asan`). */
static int alloc_left = -1; /* -1: unlimited */
static void *failing_malloc(size_t n) {
    if (alloc_left == 0) return NULL;
    if (alloc_left > 0) alloc_left--;
    return malloc(n);
}
static void test_out_of_memory(void) {
    static const char *const good[] = {
        "volume=v&width=8&height=8&zoom=2&eye=0,0,5&center=0,0,0&up=0,1,0"
        "&materials=30,100,0.2,0.4,1,w0.02;100,255,1,0.9,0.6,0.18&reuse=1",
        /* The transfer function's object, shading=true replaced by the object, the planes. */
        "volume=v&width=8&height=8&mode=mip&tf_color=0,1,1,1;5,0,0,0&tf_opacity=0,0;5,0.5"
        "&tf_unit_distance=2&gradient_opacity=0,1&shading=1&ambient=0.2&specular_power=4"
        "&clip_planes=0,0,0,1,0,0;1,1,1,0,1,0&crop=0,1,0,1,0,1"};
    cJSON_Hooks hooks = {failing_malloc, free};
    cJSON_InitHooks(&hooks);
    for (size_t g = 0; g < sizeof good / sizeof *good; g++) {
        int ok_at = -1, bad_msgs = 0;
        for (int k = 0; k < 500 && ok_at < 0; k++) {
            char err[256] = "", field[64];
            alloc_left = k;
            int rc = parse_q(good[g], &RQ, err, field);
            if (rc == 0)
                ok_at = k;
            else if (!strstr(err, "out of memory"))
                bad_msgs++;
        }
        alloc_left = -1;
        CHECK(ok_at > 10, "query %zu: succeeds once cJSON may allocate %d times", g, ok_at);
        CHECK(bad_msgs == 0, "query %zu: %d failures without \"out of memory\"", g, bad_msgs);
    }
    cJSON_InitHooks(NULL);
}

int main(void) {
    test_equal();
    test_numbers();
    test_strings();
    test_vectors();
    test_materials();
    test_features_equal();
    test_features_bad();
    test_keys();
    test_robustness();
    test_out_of_memory();
    return CHECK_DONE();
}
