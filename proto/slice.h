/* slice.h - the parameters of GET /api/volumes/{id}/slice (README "HTTP API"), parsed from the
 * query and checked on their own; what depends on the volume (index within its axis, the
 * default size) is checked by core/slice.h once it is loaded.
 *
 * Thread-safe; no allocation. */
#ifndef COHRAY_PROTO_SLICE_H
#define COHRAY_PROTO_SLICE_H

typedef enum { SLICE_FMT_PNG = 0, SLICE_FMT_RAW } proto_slice_format;

typedef struct proto_slice_query {
    int axis;          /* 0, 1, 2 for x, y, z (the volume's index axes i, j, k) */
    int has_index;     /* 0: the middle of the axis */
    double index;      /* continuous index along the axis */
    int width, height; /* 0: not given (core/slice.h slice_default_size) */
    int has_window;    /* 0: the volume's whole value range */
    double window;     /* > 0 */
    int has_level;     /* 0: the middle of the value range */
    double level;      /* finite */
    proto_slice_format format;
} proto_slice_query;

/* Parses n query parameters (keys[i] = values[i]): axis (x, y or z; required), index (a number),
 * width and height (whole numbers in 1..max_dim), window (> 0), level, format (png or raw).
 * Returns 0, or -1 with err (naming the parameter) and field (its name; "" when the query as a
 * whole is at fault) filled: an unknown parameter, one given twice, a bad value. */
int proto_slice_parse_query(const char *const *keys, const char *const *values, int n, int max_dim,
                            proto_slice_query *q, char err[256], char field[64]);

/* The X-Cohray-Slice header of an answer: `{"axis": "z", "index": 54, "width": W, "height": H,
 * "window": w, "level": l, "u": "x", "v": "y"}` (u, v: the index axes along the image's columns
 * and rows). */
void proto_slice_header(char out[256], int axis, double index, int width, int height, double window,
                        double level);

#endif
