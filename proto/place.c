/* place.c - a volume's placement and warnings as JSON (see place.h). */
#include "place.h"

#include <cjson/cJSON.h>
#include <string.h>

void proto_volume_place_of(proto_volume_place *p, const vol *v) {
    memset(p, 0, sizeof *p);
    p->known = v->orient.known;
    memcpy(p->m, v->orient.m, sizeof p->m);
    memcpy(p->origin, v->orient.origin, sizeof p->origin);
    vol_world_box(v, p->lo, p->hi);
    vol_orient_code(v, p->axes);
    p->nwarn = v->nwarn < VOL_WARN_MAX ? v->nwarn : VOL_WARN_MAX;
    /* Printable ASCII only: a warning quotes file names and DICOM text, which need not be
     * UTF-8, and the JSON must be. */
    for (int i = 0; i < p->nwarn; i++) {
        size_t k = 0;
        for (; k + 1 < VOL_WARN_LEN && v->warn[i][k]; k++) {
            unsigned char ch = (unsigned char)v->warn[i][k];
            p->warn[i][k] = ch >= 0x20 && ch < 0x7f ? (char)ch : '?';
        }
        p->warn[i][k] = '\0';
    }
}

static void add_item(cJSON *o, const char *k, cJSON *item, int *bad) {
    if (!item || !cJSON_AddItemToObject(o, k, item)) {
        cJSON_Delete(item);
        *bad = 1;
    }
}

/* A row of n doubles. */
static cJSON *row(const double *v, int n) {
    return cJSON_CreateDoubleArray(v, n);
}

void proto_place_json(cJSON *o, const proto_volume_place *p, int *bad) {
    if (!p) {
        if (!cJSON_AddNullToObject(o, "orientation") || !cJSON_AddNullToObject(o, "warnings"))
            *bad = 1;
        return;
    }
    cJSON *ori = cJSON_CreateObject();
    if (!ori) {
        *bad = 1;
        return;
    }
    if (!cJSON_AddBoolToObject(ori, "known", p->known)) *bad = 1;
    if (!(p->known ? cJSON_AddStringToObject(ori, "space", "LPS")
                   : cJSON_AddNullToObject(ori, "space")))
        *bad = 1;
    if (!(p->axes[0] ? cJSON_AddStringToObject(ori, "axes", p->axes)
                     : cJSON_AddNullToObject(ori, "axes")))
        *bad = 1;
    cJSON *mat = cJSON_CreateArray();
    for (int r = 0; mat && r < 4; r++) {
        double v[4] = {0, 0, 0, 1};
        if (r < 3) v[0] = p->m[r][0], v[1] = p->m[r][1], v[2] = p->m[r][2], v[3] = p->origin[r];
        cJSON *x = row(v, 4);
        if (!x || !cJSON_AddItemToArray(mat, x)) {
            cJSON_Delete(x);
            *bad = 1;
        }
    }
    add_item(ori, "index_to_world", mat, bad);
    cJSON *box = cJSON_CreateArray();
    cJSON *lo = row(p->lo, 3), *hi = row(p->hi, 3);
    if (!box || !lo || !hi || !cJSON_AddItemToArray(box, lo)) {
        cJSON_Delete(lo);
        cJSON_Delete(hi);
        *bad = 1;
    } else if (!cJSON_AddItemToArray(box, hi)) {
        cJSON_Delete(hi);
        *bad = 1;
    }
    add_item(ori, "world_box", box, bad);
    add_item(o, "orientation", ori, bad);
    cJSON *w = cJSON_CreateArray();
    for (int i = 0; w && i < p->nwarn; i++) {
        cJSON *s = cJSON_CreateString(p->warn[i]);
        if (!s || !cJSON_AddItemToArray(w, s)) {
            cJSON_Delete(s);
            *bad = 1;
        }
    }
    add_item(o, "warnings", w, bad);
}
