/* test_raw.c - core/raw_load.c: headerless files as a catalog entry describes them. Samples of
 * each file type and byte order come back converted by sample_io's rules; every description
 * the file cannot satisfy is refused naming the file, before anything large is allocated. */
#include "../core/load.h"
#include "../core/raw_load.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "check.h"
#include "tmpdir.h"

/* i16 big endian 3x4x5 after a 7-byte header: value(i) = i*97 - 900. */
static void test_good(void) {
    uint8_t buf[7 + 2 * 60];
    memset(buf, 0xEE, 7);
    for (int i = 0; i < 60; i++) {
        uint16_t v = (uint16_t)(int16_t)(i * 97 - 900);
        buf[7 + 2 * i] = (uint8_t)(v >> 8), buf[8 + 2 * i] = (uint8_t)v;
    }
    write_bytes("be.raw", "wb", buf, sizeof buf);
    write_bytes("be-long.raw", "wb", buf, sizeof buf);
    write_bytes("be-long.raw", "ab", "trailing", 8);
    char p[256], err[256];
    vol_raw_desc d = {{3, 4, 5}, SIO_I16, 1, 7};
    for (int k = 0; k < 2; k++) {
        path_in(p, k ? "be-long.raw" : "be.raw");
        vol_progress prog = {0};
        vol_load_opts o = {.progress = &prog, .raw = &d, .spacing = {0.25, 0.5, 3}};
        vol *v = vol_load(p, &o, err);
        CHECK(v != NULL, "%s: %s", p, err);
        if (!v) continue;
        int same = v->type == VOL_I16 && v->nx == 3 && v->ny == 4 && v->nz == 5;
        for (int i = 0; same && i < 60; i++) same = ((int16_t *)v->data)[i] == i * 97 - 900;
        CHECK(same, "%s: i16 big endian samples after the header", p);
        CHECK(v->sx == 0.25 && v->sy == 0.5 && v->sz == 3, "spacing replaced");
        CHECK(prog.done == 120 && prog.total == 120, "progress %llu of %llu",
              (unsigned long long)prog.done, (unsigned long long)prog.total);
        vol_free(v);
    }
    /* No spacing given: 1, 1, 1. f64 little endian becomes f32. */
    double f[8] = {-1.5, 0, 2.25, 1e10, -3, 4, 5, 6};
    uint8_t le[64];
    for (int i = 0; i < 8; i++) {
        uint64_t u;
        memcpy(&u, &f[i], 8);
        for (int b = 0; b < 8; b++) le[8 * i + b] = (uint8_t)(u >> (8 * b));
    }
    write_bytes("f64.raw", "wb", le, sizeof le);
    path_in(p, "f64.raw");
    vol_raw_desc df = {{2, 2, 2}, SIO_F64, 0, 0};
    vol *v = raw_load(p, &df, NULL, err);
    CHECK(v && v->type == VOL_F32 && v->sx == 1 && v->sy == 1 && v->sz == 1, "f64: %s", err);
    int same = v != NULL;
    for (int i = 0; same && i < 8; i++) same = ((float *)v->data)[i] == (float)f[i];
    CHECK(same, "f64 -> f32 values");
    vol_free(v);
}

static void bad(const char *name, const vol_raw_desc *d, const char *part) {
    char p[256], err[256] = "";
    path_in(p, name);
    vol *v = raw_load(p, d, NULL, err);
    CHECK(!v && strstr(err, name) && strstr(err, part), "%s: refused with \"%s\": %s", name, part,
          err);
    vol_free(v);
}

static void test_bad(void) {
    uint8_t z[100] = {0};
    write_bytes("small.raw", "wb", z, sizeof z);
    vol_raw_desc d = {{5, 5, 5}, SIO_U8, 0, 0};
    bad("small.raw", &d, "truncated");
    d = (vol_raw_desc){{2, 5, 5}, SIO_U8, 0, 60};
    bad("small.raw", &d, "truncated");
    d = (vol_raw_desc){{2, 2, 2}, SIO_U8, 0, 1000};
    bad("small.raw", &d, "offset 1000");
    d = (vol_raw_desc){{1, 5, 5}, SIO_U8, 0, 0};
    bad("small.raw", &d, "dims[0] = 1");
    d = (vol_raw_desc){{5, 5, 20000}, SIO_U8, 0, 0};
    bad("small.raw", &d, "dims[2] = 20000");
    d = (vol_raw_desc){{16384, 16384, 16384}, SIO_F32, 0, 0};
    bad("small.raw", &d, "more than");
    d = (vol_raw_desc){{2, 2, 2}, (sio_type)99, 0, 0};
    bad("small.raw", &d, "sample type");
    bad("small.raw", NULL, "description");
    d = (vol_raw_desc){{2, 2, 2}, SIO_U8, 0, 0};
    bad("missing.raw", &d, "cannot open");
    /* NaN samples are refused (vol_finish). */
    float nan[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    nan[3] = 0.0f / 0.0f;
    write_bytes("nan.raw", "wb", nan, sizeof nan);
    d = (vol_raw_desc){{2, 2, 2}, SIO_F32, 0, 0};
    bad("nan.raw", &d, "not a finite");
    /* A directory is not a raw file. */
    char p[256], err[256];
    path_in(p, "sub");
    mkdir(p, 0755);
    d = (vol_raw_desc){{2, 2, 2}, SIO_U8, 0, 0};
    vol *v = raw_load(p, &d, NULL, err);
    CHECK(!v && strstr(err, "regular file"), "directory: %s", err);
    rmdir(p);
    /* vol_load refuses a bad spacing replacement whatever the format. */
    vol_load_opts o = {.spacing = {1, -1, 1}};
    v = vol_load("phantom:tangent:8", &o, err);
    CHECK(!v && strstr(err, "spacing"), "negative spacing: %s", err);
    o = (vol_load_opts){.spacing = {1, 0, 0}};
    v = vol_load("phantom:tangent:8", &o, err);
    CHECK(!v && strstr(err, "spacing"), "partial spacing: %s", err);
    o = (vol_load_opts){.spacing = {2, 2, 0.0 / 0.0}};
    v = vol_load("phantom:tangent:8", &o, err);
    CHECK(!v && strstr(err, "spacing"), "NaN spacing: %s", err);
    o = (vol_load_opts){.spacing = {2, 3, 4}};
    v = vol_load("phantom:tangent:8", &o, err);
    CHECK(v && v->sx == 2 && v->sy == 3 && v->sz == 4, "phantom with spacing: %s", err);
    vol_free(v);
}

int main(void) {
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray-test-raw-XXXXXX");
    if (!mkdtemp(tmpdir)) return 1;
    test_good();
    test_bad();
    tmpdir_remove_made();
    rmdir(tmpdir);
    return CHECK_DONE();
}
