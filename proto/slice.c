/* slice.c - the query of GET /api/volumes/{id}/slice into a proto_slice_query (slice.h). */
#include "slice.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "text.h"

static const char *const names[] = {"axis",   "index", "width", "height",
                                    "window", "level", "format"};
#define NPARAM ((int)(sizeof names / sizeof names[0]))

static int fail(char err[256], char field[64], const char *name, const char *why, const char *got) {
    char g[48];
    proto_sanitize(g, got);
    snprintf(err, 256, "%s %s (got \"%s\")", name, why, g);
    snprintf(field, 64, "%s", name);
    return -1;
}

int proto_slice_parse_query(const char *const *keys, const char *const *values, int n, int max_dim,
                            proto_slice_query *q, char err[256], char field[64]) {
    memset(q, 0, sizeof *q);
    q->axis = -1;
    int seen[NPARAM] = {0};
    field[0] = '\0';
    for (int i = 0; i < n; i++) {
        const char *k = keys[i], *s = values[i] ? values[i] : "";
        int p = 0;
        while (p < NPARAM && strcmp(k, names[p])) p++;
        if (p == NPARAM) {
            char kk[48];
            proto_sanitize(kk, k);
            snprintf(err, 256,
                     "%s: unknown parameter (the slice takes axis, index, width, height, window, "
                     "level, format)",
                     kk);
            snprintf(field, 64, "%s", kk);
            return -1;
        }
        if (seen[p]++) {
            snprintf(err, 256, "%s given twice", names[p]);
            snprintf(field, 64, "%s", names[p]);
            return -1;
        }
        double d = 0;
        int num = proto_number_text(s, &d) == 0;
        switch (p) {
        case 0:
            if (strlen(s) != 1 || !strchr("xyz", s[0]))
                return fail(err, field, "axis", "must be x, y or z", s);
            q->axis = s[0] - 'x';
            break;
        case 1:
            if (!num) return fail(err, field, "index", "must be a number", s);
            q->has_index = 1, q->index = d;
            break;
        case 2:
        case 3:
            if (!num || d != floor(d) || d < 1 || d > max_dim) {
                char why[64];
                snprintf(why, sizeof why, "must be a whole number in 1..%d", max_dim);
                return fail(err, field, names[p], why, s);
            }
            *(p == 2 ? &q->width : &q->height) = (int)d;
            break;
        case 4:
            if (!num || !(d > 0)) return fail(err, field, "window", "must be a number > 0", s);
            q->has_window = 1, q->window = d;
            break;
        case 5:
            if (!num) return fail(err, field, "level", "must be a number", s);
            q->has_level = 1, q->level = d;
            break;
        default:
            if (!strcmp(s, "png")) {
                q->format = SLICE_FMT_PNG;
            } else if (!strcmp(s, "raw")) {
                q->format = SLICE_FMT_RAW;
            } else {
                return fail(err, field, "format", "must be png or raw", s);
            }
            break;
        }
    }
    if (q->axis < 0) {
        snprintf(err, 256, "axis is required (x, y or z)");
        snprintf(field, 64, "axis");
        return -1;
    }
    return 0;
}

void proto_slice_header(char out[256], int axis, double index, int width, int height, double window,
                        double level) {
    static const char *const uv[3] = {"yz", "xz", "xy"};
    int a = axis < 0 || axis > 2 ? 2 : axis;
    snprintf(out, 256,
             "{\"axis\": \"%c\", \"index\": %.17g, \"width\": %d, \"height\": %d, "
             "\"window\": %.17g, \"level\": %.17g, \"u\": \"%c\", \"v\": \"%c\"}",
             "xyz"[a], index, width, height, window, level, uv[a][0], uv[a][1]);
}
