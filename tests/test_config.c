/* test_config.c - proto/config: the server's defaults, config/cohray.json and --listen.
 *
 * The defaults, the shipped file (which must say the same as the defaults), a file setting every
 * field, and then every way a file can be wrong: each key with a bad value, an unknown key, a
 * repeated key, broken JSON (with its line), a missing file. Each error must name the file and
 * the key, and leave the config untouched. Then "host:port" parsing, good and bad. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../proto/config.h"
#include "check.h"

static char dir[64];
static char path[128];

/* Writes `text` (len bytes) to the test's file. */
static void write_file(const char *text, size_t len) {
    FILE *f = fopen(path, "wb");
    if (!f) {
        CHECK(0, "cannot write %s", path);
        return;
    }
    fwrite(text, 1, len, f);
    fclose(f);
}

static int same_config(const proto_config *a, const proto_config *b) {
    return strcmp(a->listen_host, b->listen_host) == 0 && a->listen_port == b->listen_port &&
           a->threads == b->threads && a->cache_mib == b->cache_mib &&
           strcmp(a->data_dir, b->data_dir) == 0 && strcmp(a->web_dir, b->web_dir) == 0 &&
           a->tile_rows == b->tile_rows && a->max_body_bytes == b->max_body_bytes &&
           a->max_queue == b->max_queue && a->shutdown_timeout_s == b->shutdown_timeout_s &&
           a->max_phantom_n == b->max_phantom_n;
}

static void test_defaults(void) {
    proto_config c;
    memset(&c, 0x5a, sizeof c);
    proto_config_default(&c);
    CHECK(strcmp(c.listen_host, "127.0.0.1") == 0 && c.listen_port == 8080, "listen %s:%d",
          c.listen_host, c.listen_port);
    CHECK(c.threads == 0, "threads %d", c.threads);
    CHECK(c.cache_mib == 1024, "cache_mib %zu", c.cache_mib);
    CHECK(strcmp(c.data_dir, "data") == 0 && strcmp(c.web_dir, "web") == 0, "dirs");
    CHECK(c.tile_rows == 8, "tile_rows %d", c.tile_rows);
    CHECK(c.max_body_bytes == 1048576, "max_body_bytes %zu", c.max_body_bytes);
    CHECK(c.max_queue == 64, "max_queue %d", c.max_queue);
    CHECK(c.shutdown_timeout_s == 10, "shutdown_timeout_s %g", c.shutdown_timeout_s);
    CHECK(c.max_phantom_n == 512, "max_phantom_n %d", c.max_phantom_n);

    /* The shipped file states the defaults. */
    proto_config f;
    char err[256];
    proto_config_default(&f);
    f.threads = 99; /* so that loading must set it back */
    int rc = proto_config_load("config/cohray.json", &f, err);
    CHECK(rc == 0, "config/cohray.json: %s", err);
    CHECK(rc == 0 && same_config(&c, &f), "config/cohray.json differs from the defaults");
}

static void test_full(void) {
    const char *text = "{\n"
                       "  \"listen\": \"[::1]:9090\",\n"
                       "  \"threads\": 3,\n"
                       "  \"cache_mib\": 2048,\n"
                       "  \"data_dir\": \"/srv/volumes\",\n"
                       "  \"web_dir\": \"/srv/web\",\n"
                       "  \"tile_rows\": 16,\n"
                       "  \"max_body_bytes\": 65536,\n"
                       "  \"max_queue\": 5,\n"
                       "  \"shutdown_timeout_s\": 2.5,\n"
                       "  \"max_phantom_n\": 1024\n"
                       "}\n";
    write_file(text, strlen(text));
    proto_config c;
    char err[256];
    proto_config_default(&c);
    int rc = proto_config_load(path, &c, err);
    CHECK(rc == 0, "full file rejected: %s", err);
    CHECK(strcmp(c.listen_host, "::1") == 0 && c.listen_port == 9090, "listen %s:%d", c.listen_host,
          c.listen_port);
    CHECK(c.threads == 3 && c.cache_mib == 2048, "threads/cache_mib");
    CHECK(strcmp(c.data_dir, "/srv/volumes") == 0 && strcmp(c.web_dir, "/srv/web") == 0, "dirs");
    CHECK(c.tile_rows == 16 && c.max_body_bytes == 65536 && c.max_queue == 5, "limits");
    CHECK(c.shutdown_timeout_s == 2.5 && c.max_phantom_n == 1024, "timeout/phantom");

    /* Every field is optional: {} changes nothing; one key changes one field. */
    proto_config before = c;
    write_file("{}", 2);
    CHECK(proto_config_load(path, &c, err) == 0 && same_config(&before, &c), "{}: %s", err);
    write_file("{\"threads\": 0}", 14);
    CHECK(proto_config_load(path, &c, err) == 0 && c.threads == 0 && c.max_queue == 5 &&
              c.listen_port == 9090,
          "one key: %s", err);
    /* Whole numbers may be written 1e3 or 8.0; the limits themselves are accepted. */
    const char *edge = "{\"threads\": 1024, \"cache_mib\": 1, \"tile_rows\": 8.0, "
                       "\"max_body_bytes\": 1e3, \"max_queue\": 1000000, "
                       "\"shutdown_timeout_s\": 0, \"max_phantom_n\": 2}";
    write_file(edge, strlen(edge));
    rc = proto_config_load(path, &c, err);
    CHECK(rc == -1, "max_body_bytes 1000 < 1024 accepted");
    edge = "{\"threads\": 1024, \"cache_mib\": 1, \"tile_rows\": 8.0, "
           "\"max_body_bytes\": 1024, \"max_queue\": 1000000, "
           "\"shutdown_timeout_s\": 0, \"max_phantom_n\": 2, \"listen\": \"localhost:0\"}";
    write_file(edge, strlen(edge));
    rc = proto_config_load(path, &c, err);
    CHECK(rc == 0, "limits rejected: %s", err);
    CHECK(c.threads == 1024 && c.cache_mib == 1 && c.tile_rows == 8 && c.max_body_bytes == 1024 &&
              c.max_queue == 1000000 && c.shutdown_timeout_s == 0 && c.max_phantom_n == 2 &&
              strcmp(c.listen_host, "localhost") == 0 && c.listen_port == 0,
          "limits");
}

/* `text` must be rejected with the file's path, `key` and `part` in the message, and the config
 * left as it was. */
static void reject_file(int line, const char *text, size_t len, const char *key, const char *part) {
    write_file(text, len);
    proto_config c, before;
    proto_config_default(&c);
    c.threads = 7;
    before = c;
    char err[256] = "";
    int rc = proto_config_load(path, &c, err);
    CHECK(rc == -1, "line %d: accepted: %s", line, text);
    CHECK(strstr(err, path) == err, "line %d: message does not start with the file: %s", line, err);
    if (key) CHECK(strstr(err, key) != NULL, "line %d: message lacks key %s: %s", line, key, err);
    if (part)
        CHECK(strstr(err, part) != NULL, "line %d: message lacks \"%s\": %s", line, part, err);
    CHECK(same_config(&before, &c), "line %d: config changed by a failed load", line);
}
#define BADF(text, key, part) reject_file(__LINE__, text, strlen(text), key, part)
/* BADV(key, value, part): {"max_queue": 5, KEY: VALUE} ({"threads": 1, ...} for max_queue): a
 * good value before the bad one must not be applied either. */
#define BADV(key, value, part)                                                                     \
    BADF(strcmp(key, "max_queue") ? "{\"max_queue\": 5, \"" key "\": " value "}"                   \
                                  : "{\"threads\": 1, \"" key "\": " value "}",                    \
         key, part)

static void test_bad_values(void) {
    BADV("listen", "8080", "string");
    BADV("listen", "\":8080\"", "missing host");
    BADV("listen", "\"localhost\"", "missing :port");
    BADV("listen", "\"localhost:99999\"", "0..65535");
    BADV("threads", "-1", "0..1024");
    BADV("threads", "1025", "0..1024");
    BADV("threads", "1.5", "whole");
    BADV("threads", "\"4\"", "got \"4\"");
    BADV("threads", "null", "got null");
    BADV("threads", "1e999", "whole");
    BADV("cache_mib", "0", "1..1048576");
    BADV("cache_mib", "1048577", "1..1048576");
    BADV("cache_mib", "true", "got a boolean");
    BADV("data_dir", "\"\"", "empty");
    BADV("data_dir", "1", "string");
    BADV("data_dir", "\"a\\nb\"", "control");
    BADV("web_dir", "[]", "string");
    BADV("web_dir", "\"\"", "empty");
    BADV("tile_rows", "0", "1..8192");
    BADV("tile_rows", "8193", "1..8192");
    BADV("max_body_bytes", "1023", "1024..1073741824");
    BADV("max_body_bytes", "1073741825", "1024..1073741824");
    BADV("max_queue", "0", "1..1000000");
    BADV("max_queue", "{}", "got an object");
    BADV("shutdown_timeout_s", "-1", "0..86400");
    BADV("shutdown_timeout_s", "86401", "0..86400");
    BADV("shutdown_timeout_s", "\"10s\"", "got \"10s\"");
    BADV("max_phantom_n", "1", "2..1024");
    BADV("max_phantom_n", "1025", "2..1024");
    {
        char text[1200] = "{\"data_dir\": \"";
        memset(text + strlen(text), 'd', 600);
        strcpy(text + strlen(text) - 0, "\"}");
        BADF(text, "data_dir", "shorter than 512");
    }
}

static void test_bad_files(void) {
    BADF("{\"threads\": 1, \"thread\": 2}", "thread", "unknown key");
    BADF("{\"Threads\": 2}", "Threads", "unknown key");
    BADF("{\"threads\": 1, \"threads\": 2}", "threads", "twice");
    BADF("[]", NULL, "JSON object");
    BADF("\"x\"", NULL, "JSON object");
    BADF("", NULL, ":1: invalid JSON (the file is empty)");
    BADF("   \n", NULL, "empty");
    BADF("{\n  \"threads\": 1,\n}\n", NULL, ":3: invalid JSON");
    BADF("{\n  \"threads\": 1\n", NULL, ":2: invalid JSON (at or before the end");
    BADF("{\n  \"threads\": tru\n}", NULL, ":2: invalid JSON");
    BADF("{\"threads\": 1} x", NULL, "invalid JSON");
    BADF("{\"threads\": 1}{}", NULL, "invalid JSON");
    BADF("{\"threads\":\x01 1}", NULL, "control character");
    BADF("{\"data_dir\": \"data\\u0000x\"}", NULL, "\\u0000");
    reject_file(__LINE__, "{\"threads\": 1}\0junk", 19, NULL, "control character");
    /* Too large to be a config file. */
    {
        size_t n = (1 << 20) + 10;
        char *big = malloc(n);
        if (big) {
            memset(big, ' ', n);
            big[0] = '{';
            big[n - 1] = '}';
            reject_file(__LINE__, big, n, NULL, "larger than");
            free(big);
        }
    }
    /* A missing file, and a directory. */
    proto_config c;
    char err[256];
    proto_config_default(&c);
    CHECK(proto_config_load("/nonexistent/cohray.json", &c, err) == -1 &&
              strstr(err, "/nonexistent/cohray.json") && strstr(err, "cannot open"),
          "missing file: %s", err);
    CHECK(proto_config_load(dir, &c, err) == -1 && strstr(err, dir), "a directory: %s", err);
    CHECK(proto_config_load("", &c, err) == -1 && err[0], "empty path");
    CHECK(proto_config_load(NULL, &c, err) == -1 && err[0], "NULL path");
}

/* ---- listen ------------------------------------------------------------------------------ */

static void good_listen(int line, const char *s, const char *host, int port) {
    char h[64] = "?", err[256] = "";
    int p = -7;
    int rc = proto_config_listen_parse(s, h, &p, err);
    CHECK(rc == 0, "line %d: \"%s\" rejected: %s", line, s, err);
    CHECK(strcmp(h, host) == 0 && p == port, "line %d: \"%s\" -> %s %d", line, s, h, p);
}
static void bad_listen(int line, const char *s, const char *part) {
    char h[64] = "unchanged", err[256] = "";
    int p = -7;
    int rc = proto_config_listen_parse(s, h, &p, err);
    CHECK(rc == -1, "line %d: \"%s\" accepted as %s %d", line, s ? s : "(null)", h, p);
    CHECK(err[0] != '\0', "line %d: no message", line);
    if (part) CHECK(strstr(err, part) != NULL, "line %d: \"%s\": %s", line, s, err);
    CHECK(strcmp(h, "unchanged") == 0 && p == -7, "line %d: outputs changed", line);
}
#define GOODL(s, h, p) good_listen(__LINE__, s, h, p)
#define BADL(s, part)  bad_listen(__LINE__, s, part)

static void test_listen(void) {
    GOODL("127.0.0.1:8080", "127.0.0.1", 8080);
    GOODL("localhost:0", "localhost", 0);
    GOODL("0.0.0.0:65535", "0.0.0.0", 65535);
    GOODL("render-1.example.com:80", "render-1.example.com", 80);
    GOODL("[::1]:8080", "::1", 8080);
    GOODL("[::]:8080", "::", 8080);
    GOODL("[2001:db8::1]:443", "2001:db8::1", 443);
    GOODL("[::ffff:127.0.0.1]:1", "::ffff:127.0.0.1", 1);
    GOODL("localhost:00080", "localhost", 80);
    {
        char s[80];
        memset(s, 'h', 63);
        strcpy(s + 63, ":1");
        char h[64], err[256];
        int p;
        CHECK(proto_config_listen_parse(s, h, &p, err) == 0 && strlen(h) == 63, "63-char host");
        memset(s, 'h', 64);
        strcpy(s + 64, ":1");
        BADL(s, "longer than 63");
    }
    BADL(":8080", "missing host");
    BADL(":8080", "0.0.0.0:8080");
    BADL("localhost", "missing :port");
    BADL("localhost:", "missing port");
    BADL("localhost:65536", "0..65535");
    BADL("localhost:123456", "0..65535");
    BADL("localhost:-1", "0..65535");
    BADL("localhost:+80", "0..65535");
    BADL("localhost:80x", "0..65535");
    BADL("localhost: 80", "0..65535");
    BADL("local host:80", "name or an address");
    BADL("local/host:80", "name or an address");
    BADL("::1:8080", "brackets");
    BADL("[::1]", "[::1]:8080");
    BADL("[::1]8080", "[::1]:8080");
    BADL("[]:80", "empty");
    BADL("[::1:80", "missing ']'");
    BADL("[abc]:80", "IPv6");
    BADL("[g::1]:80", "IPv6");
    BADL("[::1]:", "missing port");
    BADL("", "empty");
    BADL(NULL, "empty");
}

/* Catalog entries ("volumes") and the presets directory. */
static void test_volumes(void) {
    const char *text =
        "{\"presets_dir\": \"/srv/presets\", \"volumes\": [\n"
        " {\"id\": \"ct-raw\", \"path\": \"sub/ct.raw\", \"format\": \"raw\", \"dims\": [256, 256, "
        "108], \"type\": \"i16\", \"endian\": \"big\", \"offset\": 352, \"spacing\": [0.9, 0.9, "
        "1.5]},\n"
        " {\"id\": \"stack\", \"path\": \"slices\", \"spacing\": [1, 1, 2.5]},\n"
        " {\"id\": \"bytes\", \"path\": \"b.raw\", \"format\": \"raw\", \"dims\": [2, 3, 4], "
        "\"type\": \"u8\"},\n"
        " {\"id\": \"mr3\", \"path\": \"study\", \"series\": 3, \"resample\": true},\n"
        " {\"id\": \"mruid\", \"path\": \"study\", \"series\": \"1.2.840.99.7\"}\n]}\n";
    write_file(text, strlen(text));
    proto_config c;
    char err[256];
    proto_config_default(&c);
    CHECK(!strcmp(c.presets_dir, "config/presets") && c.nvolumes == 0, "defaults: %s %d",
          c.presets_dir, c.nvolumes);
    int rc = proto_config_load(path, &c, err);
    CHECK(rc == 0, "volumes config: %s", err);
    if (rc) return;
    CHECK(!strcmp(c.presets_dir, "/srv/presets"), "presets_dir %s", c.presets_dir);
    CHECK(c.nvolumes == 5, "nvolumes %d", c.nvolumes);
    CHECK(!strcmp(c.volumes[3].path, "study#series=3") && c.volumes[3].resample &&
              !strcmp(c.volumes[4].path, "study#series=1.2.840.99.7") && !c.volumes[4].resample,
          "series entries: %s %d, %s", c.volumes[3].path, c.volumes[3].resample, c.volumes[4].path);
    const proto_volume_entry *a = &c.volumes[0], *b = &c.volumes[1], *d = &c.volumes[2];
    CHECK(!strcmp(a->id, "ct-raw") && !strcmp(a->path, "sub/ct.raw") && a->raw &&
              a->desc.dims[0] == 256 && a->desc.dims[1] == 256 && a->desc.dims[2] == 108 &&
              a->desc.type == SIO_I16 && a->desc.big_endian == 1 && a->desc.offset == 352 &&
              a->spacing[0] == 0.9 && a->spacing[1] == 0.9 && a->spacing[2] == 1.5,
          "raw entry parsed");
    CHECK(!strcmp(b->id, "stack") && !b->raw && b->spacing[2] == 2.5, "spacing-only entry");
    CHECK(d->raw && d->desc.type == SIO_U8 && d->desc.big_endian == 0 && d->desc.offset == 0 &&
              d->spacing[0] == 0 && d->spacing[1] == 0 && d->spacing[2] == 0,
          "u8 raw entry needs no endian, spacing left to the file (0)");

    BADF("{\"volumes\": {}}", "volumes", "array");
    BADF("{\"volumes\": [3]}", "volumes[0]", "object");
    BADF("{\"volumes\": [{\"path\": \"x\"}]}", "volumes[0].id", "required");
    BADF("{\"volumes\": [{\"id\": \"x\"}]}", "volumes[0].path", "required");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"\"}]}", "volumes[0].path", "empty");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"colour\": 1}]}", "volumes[0].colour",
         "unknown key");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"id\": \"y\"}]}", "volumes[0].id",
         "twice");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"nrrd\"}]}",
         "volumes[0].format", "raw");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"dims\": [2, 2, 2]}]}",
         "volumes[0].dims", "only for");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"type\": "
         "\"u8\"}]}",
         "volumes[0].dims", "required");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"dims\": [2, 2, "
         "1], \"type\": \"u8\"}]}",
         "volumes[0].dims", "2..16384");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"dims\": [2, 2, "
         "2.5], \"type\": \"u8\"}]}",
         "volumes[0].dims", "whole");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"dims\": [2, 2, "
         "2]}]}",
         "volumes[0].type", "required");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"dims\": [2, 2, "
         "2], \"type\": \"int16\", \"endian\": \"big\"}]}",
         "volumes[0].type", "i16");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"dims\": [2, 2, "
         "2], \"type\": \"f32\"}]}",
         "volumes[0].endian", "required");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"dims\": [2, 2, "
         "2], \"type\": \"f32\", \"endian\": \"middle\"}]}",
         "volumes[0].endian", "little");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"format\": \"raw\", \"dims\": [2, 2, "
         "2], \"type\": \"u8\", \"offset\": -1}]}",
         "volumes[0].offset", "whole");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"resample\": 1}]}",
         "volumes[0].resample", "true or false");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"series\": 2.5}]}", "volumes[0].series",
         "SeriesNumber");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"series\": \"T1\"}]}",
         "volumes[0].series", "SeriesInstanceUID");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"spacing\": [1, 0, 1]}]}",
         "volumes[0].spacing", "> 0");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\", \"spacing\": [1, 1]}]}",
         "volumes[0].spacing", "3 finite");
    BADF("{\"volumes\": [{\"id\": \"x\", \"path\": \"p\"}, {\"id\": \"x\", \"path\": \"q\"}]}",
         "volumes[1].id", "volumes[0]");
    BADV("presets_dir", "\"\"", "empty");
    /* More entries than the struct holds. */
    char big[64 * 40 + 64];
    size_t n = (size_t)snprintf(big, sizeof big, "{\"volumes\": [");
    for (int i = 0; i <= PROTO_MAX_VOLUMES; i++)
        n += (size_t)snprintf(big + n, sizeof big - n, "%s{\"id\":\"v%d\",\"path\":\"p\"}",
                              i ? "," : "", i);
    snprintf(big + n, sizeof big - n, "]}");
    BADF(big, "volumes", "at most");
}

int main(void) {
    snprintf(dir, sizeof dir, "/tmp/cohray-test-config-XXXXXX");
    if (!mkdtemp(dir)) {
        perror("mkdtemp");
        return 1;
    }
    snprintf(path, sizeof path, "%s/cohray.json", dir);
    test_defaults();
    test_full();
    test_bad_values();
    test_bad_files();
    test_listen();
    test_volumes();
    unlink(path);
    rmdir(dir);
    return CHECK_DONE();
}
