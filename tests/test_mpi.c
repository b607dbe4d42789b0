/* test_mpi.c - cohray-mpi against cohray-render: the same requests rendered by one process and
 * sort-last over `mpirun -np 2` and `mpirun -np 4 --oversubscribe` (the machine has 2 cores),
 * both projections, composite (materials; a shaded transfer function), MIP, MinIP, the average
 * and the isosurface, and a NRRD placed in patient space (each rank reads its slab alone), compared
 * as raw linear floats (format "raw": W*H*4 float32).
 *
 * Tolerance 1/255 per channel (the bound; an 8-bit image then differs by at most one
 * step): the parts stop at min_transmittance each (1/512, never less exact than the whole ray),
 * and float rounding of the parts' pixels adds ~1e-6. test_sortlast.c checks the combination
 * itself to 2e-5. A batch (--batch) gives the single runs' bytes and reports a bad line. The worst
 * difference of each case is printed. As root (CI) mpirun needs
 * --allow-run-as-root; it is given when the uid is 0. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "check.h"

static const char *g_bin = "bin";

static float *read_raw(const char *path, size_t n) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    float *p = malloc(n * sizeof *p);
    size_t got = p ? fread(p, sizeof *p, n, f) : 0;
    char extra;
    int more = fread(&extra, 1, 1, f) == 1;
    fclose(f);
    if (got != n || more) {
        free(p);
        return NULL;
    }
    return p;
}

typedef struct scene {
    const char *name;
    const char *json; /* the request less width, height and format */
} scene;

int main(void) {
    if (getenv("COHRAY_BIN") && *getenv("COHRAY_BIN")) g_bin = getenv("COHRAY_BIN");
    char dir[] = "/tmp/cohray-test-mpi-XXXXXX";
    if (!mkdtemp(dir)) {
        CHECK(0, "mkdtemp: %s", strerror(errno));
        return CHECK_DONE();
    }
    /* As root (CI) mpirun refuses to start without --allow-run-as-root. Under make asan,
     * OpenMPI's own allocations kept until exit would fail every rank in LeakSanitizer: the
     * ranks run without leak checks there (test_sortlast.c covers the core's memory). */
    const char *root = getuid() == 0 ? "--allow-run-as-root " : "";
    if (getenv("COHRAY_SANITIZED")) setenv("ASAN_OPTIONS", "detect_leaks=0", 1);
    static const char mats[] = "\"materials\": [{\"range\": [0.2, 0.6], \"color\": [1, 0.5, 0.2], "
                               "\"opacity\": 0.15}, {\"range\": [0.6, 1], \"color\": [0.3, 0.6, "
                               "1], \"opacity\": 0.5}]";
    static const char tf[] = "\"transfer_function\": {\"color\": [[0, 0.1, 0.2, 1], [1, 1, 0.8, "
                             "0.3]], \"opacity\": [[0.1, 0], [1, 0.4]]}";
    char sc[10][1024];
    const char *names[10] = {"composite ortho",  "composite persp", "shaded tf persp",
                             "mip ortho",        "minip persp",     "isosurface ortho",
                             "isosurface persp", "composite side",  "placed nrrd persp",
                             "average persp"};
    snprintf(sc[0], 1024,
             "\"volume\": \"phantom:ml:40\", \"camera\": {\"azimuth\": 30, \"elevation\": 25}, %s",
             mats);
    snprintf(sc[1], 1024,
             "\"volume\": \"phantom:ml:40\", \"camera\": {\"projection\": \"perspective\", "
             "\"azimuth\": 80, \"elevation\": -10, \"zoom\": 1.3}, %s",
             mats);
    snprintf(sc[2], 1024,
             "\"volume\": \"phantom:tangent:40\", \"camera\": {\"projection\": \"perspective\", "
             "\"azimuth\": 200, \"elevation\": 40}, \"shading\": true, %s",
             tf);
    snprintf(sc[3], 1024,
             "\"volume\": \"phantom:ml:40\", \"mode\": \"mip\", \"camera\": {\"azimuth\": 10, "
             "\"elevation\": 60}, %s",
             tf);
    snprintf(sc[4], 1024,
             "\"volume\": \"phantom:nested:40\", \"mode\": \"minip\", \"camera\": {\"projection\": "
             "\"perspective\", \"azimuth\": -40}, %s",
             tf);
    snprintf(sc[5], 1024,
             "\"volume\": \"phantom:ml:40\", \"mode\": \"isosurface\", \"iso\": 0.5, \"shading\": "
             "true, \"camera\": {\"azimuth\": 45, \"elevation\": 30}");
    snprintf(sc[6], 1024,
             "\"volume\": \"phantom:tangent:40\", \"mode\": \"isosurface\", \"iso\": 0.4, "
             "\"shading\": true, \"camera\": {\"projection\": \"perspective\", \"azimuth\": 90, "
             "\"elevation\": 5}, %s",
             mats);
    /* A NRRD placed in patient space (sheared), read by each rank as its slab alone. */
    {
        char np[300];
        snprintf(np, sizeof np, "%s/placed.nrrd", dir);
        FILE *f = fopen(np, "wb");
        if (f) {
            fprintf(f, "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 24 22 26\nencoding: raw\n"
                       "space: right-anterior-superior\nspace directions: (1.2,0,0) (0,1,0.3) "
                       "(0.2,0,1.5)\nspace origin: (-10,5,20)\n\n");
            for (int k = 0; k < 26; k++)
                for (int j = 0; j < 22; j++)
                    for (int i = 0; i < 24; i++) {
                        double r = sqrt((i - 11.5) * (i - 11.5) + (j - 10.5) * (j - 10.5) +
                                        (k - 12.5) * (k - 12.5));
                        fputc(r < 10 ? (int)(200 - 15 * r + (i * 7 + j * 3 + k) % 20) : 0, f);
                    }
            fclose(f);
        }
        snprintf(sc[8], 1024,
                 "\"volume\": \"%s\", \"camera\": {\"projection\": \"perspective\", "
                 "\"azimuth\": 50, \"elevation\": 30}, \"shading\": true, \"materials\": "
                 "[{\"range\": [40, 120], \"color\": [1, 0.6, 0.3], \"opacity\": 0.1}, "
                 "{\"range\": [120, 255], \"color\": [0.9, 0.9, 1], \"opacity\": 0.6}]",
                 np);
    }
    snprintf(sc[9], 1024,
             "\"volume\": \"phantom:nested:40\", \"mode\": \"average\", \"camera\": "
             "{\"projection\": \"perspective\", \"azimuth\": 25, \"elevation\": 35}, %s",
             tf);
    /* Looking along the cut planes (rays in the planes z = const of the cuts). */
    snprintf(sc[7], 1024, "\"volume\": \"phantom:ml:40\", \"camera\": {\"azimuth\": 90}, %s", mats);
    const int W = 72, H = 56;
    const int nps[2] = {2, 4};
    for (int s = 0; s < 10; s++) {
        char req[1400], path[300], cmd[1400];
        snprintf(req, sizeof req, "{%s, \"width\": %d, \"height\": %d, \"format\": \"raw\"}", sc[s],
                 W, H);
        snprintf(path, sizeof path, "%s/req%d.json", dir, s);
        FILE *f = fopen(path, "w");
        if (f) fputs(req, f), fclose(f);
        snprintf(cmd, sizeof cmd, "%s/cohray-render %s -o %s/whole%d.raw >/dev/null", g_bin, path,
                 dir, s);
        int rc = system(cmd);
        char wpath[300];
        snprintf(wpath, sizeof wpath, "%s/whole%d.raw", dir, s);
        float *whole = rc == 0 ? read_raw(wpath, (size_t)W * H * 4) : NULL;
        CHECK(whole, "%s: cohray-render failed (%d): %s", names[s], rc, req);
        for (int k = 0; k < 2 && whole; k++) {
            snprintf(cmd, sizeof cmd,
                     "timeout 120 mpirun %s--oversubscribe --mca mpi_yield_when_idle 1 -np %d "
                     "%s/cohray-mpi %s -o %s/mpi%d_%d.raw >%s/mpi%d_%d.log 2>&1",
                     root, nps[k], g_bin, path, dir, s, nps[k], dir, s, nps[k]);
            rc = system(cmd);
            char mpath[300];
            snprintf(mpath, sizeof mpath, "%s/mpi%d_%d.raw", dir, s, nps[k]);
            float *m = rc == 0 ? read_raw(mpath, (size_t)W * H * 4) : NULL;
            CHECK(m, "%s, %d ranks: cohray-mpi failed (%d); see %s/mpi%d_%d.log", names[s], nps[k],
                  rc, dir, s, nps[k]);
            if (!m) continue;
            double worst = 0;
            long over = 0, lit = 0;
            for (size_t i = 0; i < (size_t)W * H * 4; i++) {
                double d = fabs((double)m[i] - whole[i]);
                worst = fmax(worst, d);
                over += d > 1.0 / 255;
                lit += i % 4 == 3 && whole[i] > 0.05f;
            }
            CHECK(over == 0, "%s, %d ranks: %ld channels off by more than 1/255 (worst %.4f)",
                  names[s], nps[k], over, worst);
            CHECK(lit > W * H / 20, "%s: only %ld pixels show anything (a vacuous case)", names[s],
                  lit);
            printf("mpi %-17s %d ranks: worst %.2e (%.3f/255)\n", names[s], nps[k], worst,
                   worst * 255);
            free(m);
        }
        free(whole);
    }
    /* A batch (rank 0 reads the lines): scenes 0 and 5 again, one bad line between them, on 2
     * ranks; the images must be the single runs' bytes (the same ranks render the same way). */
    {
        char path[300], cmd[1400];
        snprintf(path, sizeof path, "%s/batch.jsonl", dir);
        FILE *f = fopen(path, "w");
        if (f) {
            fprintf(f,
                    "{\"output\": \"%s/b0.raw\", \"request\": {%s, \"width\": %d, \"height\": %d, "
                    "\"format\": \"raw\"}}\n",
                    dir, sc[0], W, H);
            fprintf(f,
                    "{\"output\": \"%s/bx.raw\", \"request\": {%s, \"algorithm\": \"fixed\", "
                    "\"width\": %d, \"height\": %d}}\n",
                    dir, sc[0], W, H);
            fprintf(f,
                    "{\"output\": \"%s/b5.raw\", \"request\": {%s, \"width\": %d, \"height\": %d, "
                    "\"format\": \"raw\"}}\n",
                    dir, sc[5], W, H);
            fclose(f);
        }
        snprintf(cmd, sizeof cmd,
                 "timeout 120 mpirun %s--oversubscribe --mca mpi_yield_when_idle 1 -np 2 "
                 "%s/cohray-mpi --batch %s >%s/batch.out 2>%s/batch.log",
                 root, g_bin, path, dir, dir);
        int rc = system(cmd);
        CHECK(rc != 0, "a batch with a bad line exited 0");
        for (int k = 0; k < 2; k++) {
            char a[300], b[300];
            snprintf(a, sizeof a, "%s/b%d.raw", dir, k ? 5 : 0);
            snprintf(b, sizeof b, "%s/mpi%d_2.raw", dir, k ? 5 : 0);
            float *x = read_raw(a, (size_t)W * H * 4), *y = read_raw(b, (size_t)W * H * 4);
            CHECK(x && y && memcmp(x, y, (size_t)W * H * 4 * sizeof(float)) == 0,
                  "batch line %d: not the single run's image", k ? 3 : 1);
            free(x), free(y);
        }
        char out[300], text[4096] = "";
        snprintf(out, sizeof out, "%s/batch.out", dir);
        f = fopen(out, "r");
        if (f) text[fread(text, 1, sizeof text - 1, f)] = '\0', fclose(f);
        CHECK(strstr(text, "\"line\": 2") && strstr(text, "\"field\":\"request.algorithm\""),
              "batch: the bad line is not reported naming request.algorithm: %s", text);
    }
    char rm[400];
    snprintf(rm, sizeof rm, "rm -rf %s", dir);
    if (!check_fail && system(rm) != 0) fprintf(stderr, "could not remove %s\n", dir);
    return CHECK_DONE();
}
