/* stats.h - the stats JSON every render reports (DESIGN.md "Stats every render reports").
 *
 * The server (and the CLI) collect two things per frame: the renderer's counters (rc_stats,
 * summed over the tiles) and the wall and CPU times around them (proto_timing, filled by the
 * job). proto_stats_json() turns both into one JSON object, the same text whether it goes into
 * an HTTP header (image responses), beside the base64 image (json responses) or to stdout.
 *
 * Shape (one line, no whitespace; times in milliseconds, rounded to microseconds):
 *   {"width":512,"height":512,"algorithm":"coherent","split":"exact",
 *    "time_ms":{"queue":..,"load":..,"render":..,"encode":..,"total":..},
 *    "cpu_ms":..,"threads":8,
 *    "tiles":{"count":64,"min_ms":..,"median_ms":..,"max_ms":..},
 *    "rays":..,"rays_hit":..,"early_terminated":..,
 *    "cells":{"blank":..,"voxel":..,"complex":..},
 *    "bricks":{"skipped":..,"uniform":..},
 *    "splits":{"computed":..,"reused":..},
 *    "samples":..,"segments":..}
 * "algorithm" and "split" are left out when NULL. Counters are JSON numbers, exact up to 2^53.
 * A time that is not finite is written as null. Thread-safe; no globals. */
#ifndef COHRAY_STATS_H
#define COHRAY_STATS_H

#include "../core/render.h"

typedef struct proto_timing {
    /* Wall time of each phase, and of the whole request. */
    double queue_ms;  /* accepted -> first tile started (waiting for the pool) */
    double load_ms;   /* waiting for the volume (0 when the cache had it) */
    double render_ms; /* first tile started -> last tile finished */
    double encode_ms; /* image encoding */
    double total_ms;  /* accepted -> response ready */
    double cpu_ms;    /* CPU time summed over the tiles' threads */
    int threads;      /* worker threads that rendered tiles of this frame */
    int tiles;        /* tiles in the frame */
    double tile_ms_min, tile_ms_median, tile_ms_max; /* see proto_tile_summary() */
    int width, height;
    const char *algorithm, *split; /* rc_algorithm_name() / rc_split_name(); NULL to omit */
} proto_timing;

/* Sets t->tiles = n and t->tile_ms_min/median/max from the n tile times in ms (the median of an
 * even count is the mean of the middle two; all 0 when n == 0). `ms` is not modified. Returns 0,
 * or -1 when out of memory (it sorts a copy; the fields are then left unchanged). */
int proto_tile_summary(const double *ms, int n, proto_timing *t);

/* The stats JSON as a malloc'd NUL-terminated string (caller frees), or NULL when out of
 * memory. */
char *proto_stats_json(const rc_stats *s, const proto_timing *t);

#endif
