/* test_job.c - a request rendered as tiles on the pool: thread count must not change a single
 * bit (each tile's result depends only on the frame and its rows), tile height may change
 * only which neighbour seeds a split point (< 1e-5), and a cancelled job ends cleanly. */
#include <stdlib.h>
#include <string.h>

#include "../core/image.h"
#include "../core/load.h"
#include "../server/job.h"
#include "check.h"

static const char *REQ =
    "{\"volume\": \"phantom:nested:48\", \"width\": 96, \"height\": 80,"
    " \"camera\": {\"projection\": \"%s\", \"azimuth\": 40, \"elevation\": 25, \"zoom\": 1.2},"
    " \"materials\": [{\"range\": [30, 100], \"color\": [0.2, 0.4, 1.0], \"extinction\": 0.05},"
    "  {\"range\": [100, 255], \"color\": [1.0, 0.9, 0.6], \"opacity\": 0.2}],"
    " \"algorithm\": \"%s\", \"tile_rows\": %d}";

static float *render(const vol *v, const char *proj, const char *alg, int rows, int threads,
                     rc_stats *st) {
    char body[1024], err[256], field[64];
    snprintf(body, sizeof body, REQ, proj, alg, rows);
    proto_request r;
    if (proto_request_parse(body, strlen(body), &r, err, field)) {
        fprintf(stderr, "request: %s\n", err);
        return NULL;
    }
    pool *p = pool_new(threads, 0, err);
    job j;
    float *out = NULL;
    if (p && job_init(&j, v, &r, 8, pool_threads(p), NULL, err) == 0 &&
        job_start(&j, p, NULL, NULL) == 0) {
        job_wait(&j, -1);
        out = malloc((size_t)r.width * r.height * 4 * sizeof(float));
        memcpy(out, j.rgba, (size_t)r.width * r.height * 4 * sizeof(float));
        proto_timing t = {0};
        job_summary(&j, st, &t);
        CHECK(t.tiles == j.ntiles && t.tile_ms_max >= t.tile_ms_min, "tile summary");
    }
    job_destroy(&j);
    pool_free(p);
    return out;
}

int main(void) {
    char err[256];
    vol *v = vol_load("phantom:nested:48", NULL, err);
    CHECK(v != NULL, "%s", err);
    const char *projs[2] = {"orthographic", "perspective"};
    const char *algs[3] = {"coherent", "fixed", "reference"};
    for (int p = 0; p < 2; p++)
        for (int a = 0; a < 3; a++) {
            rc_stats s1, s2, s3;
            float *one = render(v, projs[p], algs[a], 8, 1, &s1);
            float *two = render(v, projs[p], algs[a], 8, 2, &s2);
            float *four = render(v, projs[p], algs[a], 8, 4, &s3);
            CHECK(one && two && four, "render failed");
            if (!one || !two || !four) continue;
            size_t bytes = 96 * 80 * 4 * sizeof(float);
            CHECK(memcmp(one, two, bytes) == 0 && memcmp(one, four, bytes) == 0,
                  "%s %s: images differ between 1, 2 and 4 threads", projs[p], algs[a]);
            CHECK(memcmp(&s1, &s2, sizeof s1) == 0,
                  "%s %s: counters differ between 1 and 2 "
                  "threads",
                  projs[p], algs[a]);
            int rows[3] = {1, 5, 80};
            for (int r = 0; r < 3; r++) {
                rc_stats st;
                float *t = render(v, projs[p], algs[a], rows[r], 2, &st);
                img_diff d;
                img_compare(one, t, 96 * 80, &d);
                CHECK(d.max_abs < 1e-5, "%s %s: tile rows %d change the image by %g", projs[p],
                      algs[a], rows[r], d.max_abs);
                free(t);
            }
            free(one), free(two), free(four);
        }
    /* Cancel: a job cancelled at once skips tiles and still finishes. */
    {
        char body[1024], field[64];
        snprintf(body, sizeof body, REQ, "perspective", "reference", 1);
        proto_request r;
        proto_request_parse(body, strlen(body), &r, err, field);
        pool *p = pool_new(1, 0, err);
        job j;
        CHECK(job_init(&j, v, &r, 8, 1, NULL, err) == 0, "%s", err);
        CHECK(job_start(&j, p, NULL, NULL) == 0, "start");
        job_cancel(&j);
        CHECK(job_wait(&j, 10) == 1, "cancelled job did not finish");
        CHECK(atomic_load(&j.tiles_done) + atomic_load(&j.tiles_skipped) == j.ntiles,
              "done %d + skipped %d != %d", atomic_load(&j.tiles_done),
              atomic_load(&j.tiles_skipped), j.ntiles);
        job_destroy(&j);
        pool_free(p);
    }
    /* Tiles sized by cost: small frames keep their rows; the worst fixed request (8192 wide,
     * the smallest step) gets one row per tile and is heavy; a deadline-style cancel from a
     * shared flag stops a running job inside its tiles. */
    {
        char body[1024], field[64];
        proto_request r;
        snprintf(body, sizeof body, REQ, "orthographic", "coherent", 8);
        CHECK(proto_request_parse(body, strlen(body), &r, err, field) == 0, "%s", err);
        CHECK(job_tile_rows(v, &r, 8) == 8, "coherent 96 wide: %d rows", job_tile_rows(v, &r, 8));
        r.width = 8192;
        r.height = 8192;
        r.opt.algorithm = RC_FIXED;
        r.opt.step = 0.0005;
        CHECK(job_tile_rows(v, &r, 8) == 1, "fixed 8192 wide at step 0.0005: %d rows",
              job_tile_rows(v, &r, 8));
        r.opt.algorithm = RC_REFERENCE;
        int ref_rows = job_tile_rows(v, &r, 8);
        CHECK(ref_rows >= 1 && ref_rows < 8, "reference 8192 wide: %d rows", ref_rows);
        r.tile_rows = 3;
        r.width = 16;
        r.height = 2;
        CHECK(job_tile_rows(v, &r, 8) == 2, "rows capped by the height: %d",
              job_tile_rows(v, &r, 8));

        snprintf(body, sizeof body, REQ, "perspective", "reference", 1);
        CHECK(proto_request_parse(body, strlen(body), &r, err, field) == 0, "%s", err);
        pool *p = pool_new(2, 0, err);
        job j;
        atomic_int flag;
        atomic_init(&flag, 0);
        CHECK(job_init(&j, v, &r, 8, 2, NULL, err) == CR_OK, "%s", err);
        job_share_cancel(&j, &flag);
        CHECK(job_start(&j, p, NULL, NULL) == 0, "start");
        atomic_store(&flag, 1);
        CHECK(job_wait(&j, 10) == 1, "a job cancelled through its shared flag did not finish");
        CHECK(atomic_load(&j.tiles_done) + atomic_load(&j.tiles_skipped) == j.ntiles &&
                  atomic_load(&j.tiles_skipped) > 0,
              "shared cancel: done %d + skipped %d of %d", atomic_load(&j.tiles_done),
              atomic_load(&j.tiles_skipped), j.ntiles);
        job_destroy(&j);
        /* A request valid on its own but not for the volume is CR_EINVAL. */
        r.opt.algorithm = RC_FIXED;
        r.opt.step = 1e-9;
        CHECK(job_init(&j, v, &r, 8, 2, NULL, err) == CR_EINVAL && strstr(err, "step"),
              "too small a step: %s", err);
        job_destroy(&j);
        pool_free(p);
    }
    vol_free(v);
    return CHECK_DONE();
}
