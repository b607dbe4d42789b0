/* test_presets.c - proto/presets.c: the shipped presets pass the request validation, the list
 * is in name order with ids and names, and each kind of broken preset file is refused with
 * the file named. */
#include "../proto/presets.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "check.h"
#include "tmpdir.h"

static void test_shipped(void) {
    char err[256] = "";
    char *j = proto_presets_json("config/presets", err);
    CHECK(j != NULL, "config/presets: %s", err);
    if (!j) return;
    const char *ids[] = {"\"id\":\"ct-head-bone\"", "\"id\":\"ct-head-skin\"",
                         "\"id\":\"mri-brain\"", "\"id\":\"mri-head\""};
    const char *prev = j;
    for (int i = 0; i < 4; i++) {
        const char *at = strstr(j, ids[i]);
        CHECK(at && at >= prev, "shipped preset %s listed in name order", ids[i]);
        if (at) prev = at;
    }
    CHECK(strstr(j, "\"name\":\"CT head: bone\"") != NULL, "names kept: %.200s", j);
    CHECK(strncmp(j, "{\"presets\":[{\"id\":", 18) == 0, "shape: %.60s", j);
    free(j);
}

static void refuse(const char *file, const char *text, const char *part) {
    char err[256] = "";
    write_bytes(file, "wb", text, strlen(text));
    char *j = proto_presets_json(tmpdir, err);
    CHECK(j == NULL && strstr(err, file) && strstr(err, part),
          "%s = %s: refused naming the file and \"%s\": %s", file, text, part, err);
    free(j);
    char p[256];
    path_in(p, file);
    unlink(p);
}

static void test_dir(void) {
    char err[256] = "";
#define M "\"materials\":[{\"range\":[1,2],\"color\":[1,1,1],\"opacity\":0.5}]"
    const char *b = "{\"volume\": \"phantom:ml\", \"name\": \"B\", " M "}";
    const char *a = "{\"volume\": \"phantom:tangent\", \"width\": 32, " M "}";
    write_bytes("b.json", "wb", b, strlen(b));
    write_bytes("a.json", "wb", a, strlen(a));
    write_bytes(".x.json", "wb", "broken", 6);
    write_bytes("readme.txt", "wb", "broken", 6);
    char *j = proto_presets_json(tmpdir, err);
    CHECK(j && !strcmp(j,
                       "{\"presets\":[{\"id\":\"a\",\"name\":\"a\",\"volume\":\"phantom:tangent\","
                       "\"width\":32," M
                       "},{\"id\":\"b\",\"name\":\"B\",\"volume\":\"phantom:ml\"," M "}]}"),
          "two presets, hidden and non-JSON files skipped, size kept only when given: %s",
          j ? j : err);
    free(j);
    refuse("c.json", "[1, 2]", "not a JSON object");
    refuse("c.json", "{\"volume\": \"x\", \"name\": 5, " M "}", "name must be a string");
    refuse("c.json", "{\"volume\": \"x\", \"id\": \"y\", " M "}", "id is the file's name");
    refuse("c.json", "{\"volume\": \"x\", \"camera\": {\"zoom\": 0}, " M "}", "camera.zoom");
    refuse("c.json", "{\"volume\": \"x\", \"colour\": 1, " M "}", "colour");
    refuse("c.json", "{\"volume\": \"x\", ", "not a JSON object");
    j = proto_presets_json("/nonexistent-presets", err);
    CHECK(!j && strstr(err, "/nonexistent-presets"), "missing dir: %s", err);
}

/* proto_preset_load: a shipped preset as a request (size lent, fields kept). */
static void test_load(void) {
    proto_request r;
    char err[256] = "";
    int rc = proto_preset_load("config/presets/mri-head.json", &r, err);
    CHECK(rc == 0, "mri-head.json: %s", err);
    if (rc == 0) {
        CHECK(!strcmp(r.volume, "mri-head") && r.nmat == 3 && r.width == 64 && r.height == 64,
              "mri-head preset: volume %s, %d materials, %dx%d", r.volume, r.nmat, r.width,
              r.height);
        /* In the patient frame (the MRI has patient axes): no eye, no up. */
        CHECK(!r.camera.explicit_eye && r.camera.azimuth == 49.34 && r.camera.fov == 30,
              "mri-head preset camera: azimuth %g fov %g", r.camera.azimuth, r.camera.fov);
    }
    rc = proto_preset_load("config/presets/mri-brain.json", &r, err);
    CHECK(rc == 0 && r.camera.view == CAM_VIEW_SUPERIOR && !r.camera.explicit_eye,
          "mri-brain.json: a named view (%s)", err);
    CHECK(proto_preset_load("/nonexistent.json", &r, err) == -1 && strstr(err, "nonexistent"),
          "missing preset: %s", err);
}

int main(void) {
    test_shipped();
    test_load();
    snprintf(tmpdir, sizeof tmpdir, "/tmp/cohray-test-presets-XXXXXX");
    if (!mkdtemp(tmpdir)) return 1;
    test_dir();
    tmpdir_remove_made();
    rmdir(tmpdir);
    return CHECK_DONE();
}
