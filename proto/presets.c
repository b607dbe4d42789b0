/* presets.c - loads and checks the preset files (presets.h). Each file is parsed with cJSON,
 * its "name" taken off and the rest run through proto_request_parse, the same validation a
 * request gets; the list is built once at start-up. */
#include "presets.h"

#include <cjson/cJSON.h>
#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "request.h"
#include "text.h"

#define PRESET_MAX_BYTES (256 * 1024)
#define PRESET_MAX_FILES 256

static int cmp_str(const void *a, const void *b) {
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* The preset object o (its "name" already taken off) as a request, into *r: the image size
 * is the viewer's, so a missing one is lent for the check (and not added to the preset). */
static int as_request(const cJSON *o, const char *path, proto_request *r, char err[256]) {
    cJSON *chk = cJSON_Duplicate(o, 1);
    if (chk && !cJSON_GetObjectItemCaseSensitive(chk, "width"))
        cJSON_AddNumberToObject(chk, "width", 64);
    if (chk && !cJSON_GetObjectItemCaseSensitive(chk, "height"))
        cJSON_AddNumberToObject(chk, "height", 64);
    char *req = chk ? cJSON_PrintUnformatted(chk) : NULL;
    cJSON_Delete(chk);
    char perr[256], field[64];
    int bad = !req || proto_request_parse(req, strlen(req), r, perr, field) != 0;
    if (bad) snprintf(err, 256, "%.120s: %.130s", path, req ? perr : "out of memory");
    free(req);
    return bad ? -1 : 0;
}

/* The file at path as a preset object with its name detached into *name (NULL if it has none),
 * or NULL with err. */
static cJSON *read_preset(const char *path, cJSON **name, char err[256]) {
    *name = NULL;
    char *text = proto_read_file(path, PRESET_MAX_BYTES, "a preset", NULL, err);
    if (!text) return NULL;
    cJSON *o = cJSON_Parse(text);
    free(text);
    if (!cJSON_IsObject(o)) {
        snprintf(err, 256, "%.200s: not a JSON object", path);
        cJSON_Delete(o);
        return NULL;
    }
    *name = cJSON_DetachItemFromObjectCaseSensitive(o, "name");
    if (*name && !cJSON_IsString(*name)) {
        snprintf(err, 256, "%.200s: name must be a string", path);
    } else if (cJSON_GetObjectItemCaseSensitive(o, "id")) {
        snprintf(err, 256, "%.200s: id is the file's name and must not be given", path);
    } else {
        return o;
    }
    cJSON_Delete(*name);
    *name = NULL;
    cJSON_Delete(o);
    return NULL;
}

int proto_preset_load(const char *path, proto_request *r, char err[256]) {
    cJSON *name;
    cJSON *o = read_preset(path, &name, err);
    if (!o) return -1;
    int rc = as_request(o, path, r, err);
    cJSON_Delete(name);
    cJSON_Delete(o);
    return rc;
}

/* The preset in file `path` as the entry of the list (id set), or NULL with err. */
static cJSON *load_one(const char *path, const char *id, char err[256]) {
    cJSON *name;
    cJSON *o = read_preset(path, &name, err);
    if (!o) return NULL;
    proto_request *r = malloc(sizeof *r);
    if (!r || as_request(o, path, r, err) != 0) {
        if (!r) snprintf(err, 256, "%.200s: out of memory", path);
        free(r);
        cJSON_Delete(name);
        cJSON_Delete(o);
        return NULL;
    }
    free(r);
    /* id and name first: the order people read the list in. */
    cJSON *out = cJSON_CreateObject();
    if (out && cJSON_AddStringToObject(out, "id", id) &&
        cJSON_AddStringToObject(out, "name", name ? name->valuestring : id)) {
        for (cJSON *it = o->child; it;) {
            cJSON *next = it->next;
            cJSON_AddItemToObject(out, it->string, cJSON_DetachItemViaPointer(o, it));
            it = next;
        }
    } else {
        cJSON_Delete(out);
        out = NULL;
        snprintf(err, 256, "%.200s: out of memory", path);
    }
    cJSON_Delete(name);
    cJSON_Delete(o);
    return out;
}

char *proto_presets_json(const char *dir, char err[256]) {
    DIR *d = opendir(dir);
    if (!d) {
        snprintf(err, 256, "presets directory %.200s: %s", dir, strerror(errno));
        return NULL;
    }
    char *names[PRESET_MAX_FILES] = {0};
    int n = 0, rc = 0;
    struct dirent *de;
    while ((de = readdir(d)) && rc == 0) {
        size_t l = strlen(de->d_name);
        if (de->d_name[0] == '.' || l <= 5 || strcmp(de->d_name + l - 5, ".json")) continue;
        if (n == PRESET_MAX_FILES) {
            snprintf(err, 256, "presets directory %.200s: more than %d presets", dir,
                     PRESET_MAX_FILES);
            rc = -1;
        } else if (!(names[n++] = strdup(de->d_name))) {
            n--;
            snprintf(err, 256, "out of memory");
            rc = -1;
        }
    }
    closedir(d);
    qsort(names, (size_t)n, sizeof *names, cmp_str);
    cJSON *root = cJSON_CreateObject();
    cJSON *list = root ? cJSON_AddArrayToObject(root, "presets") : NULL;
    if (!list && rc == 0) {
        snprintf(err, 256, "out of memory");
        rc = -1;
    }
    for (int i = 0; i < n && rc == 0; i++) {
        char path[1024], id[256];
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        snprintf(id, sizeof id, "%.*s", (int)(strlen(names[i]) - 5), names[i]);
        cJSON *p = load_one(path, id, err);
        if (!p)
            rc = -1;
        else
            cJSON_AddItemToArray(list, p);
    }
    for (int i = 0; i < n; i++) free(names[i]);
    char *out = rc == 0 ? cJSON_PrintUnformatted(root) : NULL;
    if (rc == 0 && !out) snprintf(err, 256, "out of memory");
    cJSON_Delete(root);
    return out;
}
