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
    vol_free(v);
    return CHECK_DONE();
}
