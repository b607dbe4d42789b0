/* coherence.h - a tile's neighbour-ray state: the split points last found in each cell.
 *
 * The paper reuses the split points of the neighbouring ray through the same cell when the
 * entry/exit materials and ranges match (its rules 1-3). Here a small direct-mapped table keyed
 * by cell holds, for the most recent ray that split that cell, its signature (slot at entry and
 * exit, and the boundaries crossed in order) and the ray parameters of its split points. In a
 * scanline the previous ray is the left neighbour; at the start of a row the entries of the row
 * above are still there. The table belongs to one tile: coh_reset() empties it in O(1) (an epoch
 * counter) when a tile starts, so a tile's result never depends on another tile or thread.
 *
 * Header-only. Not thread-safe: one table per worker thread. */
#ifndef COHRAY_COHERENCE_H
#define COHRAY_COHERENCE_H

#include <stdint.h>
#include <string.h>

#define COH_BITS  12
#define COH_SIZE  (1u << COH_BITS)
#define COH_SEEDS 6 /* cells with more split points are not remembered */

typedef struct coh_entry {
    uint64_t cell;  /* linear index of the cell's first sample */
    uint32_t epoch; /* valid when equal to the table's epoch */
    signed char slot_in, slot_out, n;
    short code[COH_SEEDS]; /* exact: boundary * 2 + up; bisect: the slot after the split */
    double t[COH_SEEDS];   /* ray parameters of the split points */
} coh_entry;

typedef struct coh_table {
    uint32_t epoch;
    coh_entry e[COH_SIZE];
} coh_table;

static inline void coh_reset(coh_table *c) {
    if (++c->epoch == 0) { /* wrapped: old entries could look valid again */
        memset(c->e, 0, sizeof c->e);
        c->epoch = 1;
    }
}

static inline coh_entry *coh_slot(coh_table *c, uint64_t cell) {
    return &c->e[(uint32_t)((cell * 0x9E3779B97F4A7C15ull) >> (64 - COH_BITS))];
}

/* The entry for `cell` if the table holds one from this tile, else NULL. */
static inline coh_entry *coh_find(coh_table *c, uint64_t cell) {
    coh_entry *e = coh_slot(c, cell);
    return (e->epoch == c->epoch && e->cell == cell) ? e : NULL;
}

#endif
