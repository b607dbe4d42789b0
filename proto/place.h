/* place.h - what a loaded volume says about its world, as the server's and the CLI's JSON report
 * it (README "HTTP API" and "Stats"): its placement (volume.h vol_orient: index -> world, the
 * nearest patient axis code, the world box) and the loader's warnings.
 *
 * proto_volume_place is a plain copy (no pointers into the volume), so the cache can take it
 * under its lock and the reply be built after. proto_place_json() is shared by reply.c and
 * stats.c; it is the one place the shape is written:
 *   "orientation": {"known": bool, "space": "LPS" | null, "axes": "RAS" | null,
 *                   "index_to_world": [[m00, m01, m02, o0], [..], [..], [0, 0, 0, 1]],
 *                   "world_box": [[xlo, ylo, zlo], [xhi, yhi, zhi]]}
 *   "warnings": ["...", ...]
 * Thread-safe; no globals. */
#ifndef COHRAY_PLACE_H
#define COHRAY_PLACE_H

#include "../core/volume.h"

typedef struct proto_volume_place {
    int known;        /* the world is patient space (LPS) */
    double m[3][3];   /* world <- index */
    double origin[3]; /* world position of sample (0, 0, 0) */
    double lo[3], hi[3];
    char axes[4]; /* vol_orient_code; "" when not known */
    int nwarn;
    char warn[VOL_WARN_MAX][VOL_WARN_LEN];
} proto_volume_place;

void proto_volume_place_of(proto_volume_place *p, const vol *v);

struct cJSON;
/* Adds "orientation" and "warnings" (as above) to the cJSON object o; p NULL adds both as null.
 * Sets *bad when out of memory. */
void proto_place_json(struct cJSON *o, const proto_volume_place *p, int *bad);

#endif
