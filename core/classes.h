/* classes.h - the cells' classes under one set of material boundaries, built once and shared by
 * every frame that renders the volume with those boundaries.
 *
 * The paper classifies cells (blank / voxel / complex) as a preprocessing step; so does this.
 * A cell's class depends only on its 8 corners and the sorted boundary values (materials.h):
 * the slot of its smallest and largest corner. It does not depend on colours or extinctions, so
 * a viewer that orbits, or edits a colour, keeps the same classes. What is held:
 *   - per brick (VOL_BRICK^3 cells): the slot it lies in throughout, or CLS_MIXED; built at once;
 *   - per brick that is not mixed: the Chebyshev distance, in bricks, to the nearest brick of
 *     another kind (another material, blank, or mixed; capped at 255), so a ray crosses empty
 *     space, and space in one material, in a few leaps; built at once;
 *   - the box of the bricks that are not blank, that rays are clipped to, and the list of
 *     those of them that touch a blank brick or the border (where a ray can first enter, or
 *     last leave, what is not blank: core/occupancy.h projects them per frame);
 *   - per cell, the same slot-or-CLS_MIXED byte, stored brick by brick (the 64 cells of a brick
 *     in one cache line), filled lazily: the first ray to enter a mixed brick classifies its
 *     cells (a per-brick atomic state; a thread that finds another one filling the brick
 *     classifies it into its own buffer instead of waiting);
 *   - for integer volumes, the slot of every value in the volume's range.
 * "Blank" depends on which slots hold a material, so that is part of the key too.
 *
 * Memory: cls_new() returns a table the caller owns (cls_free, NULL safe); it borrows the volume,
 * which must outlive it. cls_bytes() is what it holds (all of it allocated at cls_new; the
 * per-cell part is touched brick by brick). Thread-safety: after cls_new, any number of threads
 * may call cls_brick_cells() and read the table at once; nothing else mutates it. */
#ifndef COHRAY_CLASSES_H
#define COHRAY_CLASSES_H

#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include "materials.h"
#include "volume.h"

#define CLS_MIXED 0xFF /* a brick or cell whose corners lie in more than one slot */
#define CLS_CELLS (VOL_BRICK * VOL_BRICK * VOL_BRICK)

typedef struct cls_table {
    const vol *v; /* borrowed */
    /* The key: the boundaries and which slots hold a material. */
    int nb;
    double bd[2 * MAT_MAX];
    float b[2 * MAT_MAX];              /* bd rounded down to float, as mat_set keeps them */
    unsigned long long material_slots; /* bit k: slot k holds a material */
    int bx, by, bz;                    /* the volume's brick grid */
    unsigned char *brick;              /* per brick: its slot, or CLS_MIXED */
    unsigned char *dist;               /* per brick: 0 when mixed, else distance (>= 1) */
    double occ_lo[3], occ_hi[3]; /* box of the bricks not blank, renderer space (lo > hi: none) */
    uint32_t *edge;              /* the bricks not blank that touch a blank one or the */
    size_t nedge;                /* border, by index, ascending */
    unsigned char *cell;         /* CLS_CELLS per brick, brick-major; see cls_cell_index */
    atomic_uchar *state;         /* per brick: cells not filled / being filled / ready */
    unsigned char *slot_of;      /* integer volumes: slot_of[value - slot_lo]; else NULL */
    int slot_lo;
    size_t bytes;
} cls_table;

/* Builds the brick classes, distances and occupied box for volume v under ms. Returns NULL with
 * err when out of memory. */
cls_table *cls_new(const vol *v, const mat_set *ms, char err[256]);
void cls_free(cls_table *c);

/* 1 when c was built for volume v and for boundaries and material slots equal to ms's. */
int cls_matches(const cls_table *c, const vol *v, const mat_set *ms);

static inline size_t cls_bytes(const cls_table *c) {
    return c ? c->bytes : 0;
}

/* Index of cell (i, j, k) (cell coordinates, each below the brick grid's end) among its brick's
 * CLS_CELLS bytes. */
static inline int cls_cell_index(int i, int j, int k) {
    return ((k & (VOL_BRICK - 1)) * VOL_BRICK + (j & (VOL_BRICK - 1))) * VOL_BRICK +
           (i & (VOL_BRICK - 1));
}

/* Fills brick bi's cells (see the file comment); returns them (the shared bytes, or tmp). */
const unsigned char *cls_fill_brick(cls_table *c, size_t bi, unsigned char tmp[CLS_CELLS]);

/* The CLS_CELLS class bytes of brick bi (a mixed brick), filled on first use. */
static inline const unsigned char *cls_brick_cells(cls_table *c, size_t bi,
                                                   unsigned char tmp[CLS_CELLS]) {
    if (atomic_load_explicit(&c->state[bi], memory_order_acquire) == 2)
        return c->cell + bi * CLS_CELLS;
    return cls_fill_brick(c, bi, tmp);
}

/* ---- the tables of one volume, shared by frames ----
 *
 * A cls_set keeps the tables built for one volume, by key, with a reference count each, so that
 * every frame with the same boundaries uses one table (the viewer orbiting, a batch of renders)
 * and unused tables are dropped least recently used first. Thread-safe (its own mutex); a new
 * table is built outside the lock, and if two threads build the same one at once the second is
 * dropped. The set borrows the volume; cls_set_free frees every table (none may be in use). */
typedef struct cls_set cls_set;

#define CLS_SET_MAX 16 /* tables one volume keeps at most (in use or not) */

cls_set *cls_set_new(const vol *v); /* NULL when out of memory */
void cls_set_free(cls_set *s);      /* NULL safe */

/* A table for ms, with a reference the caller gives back with cls_set_release. *added: bytes of
 * a table built for this call (0 when an existing one was reused); *freed: bytes of unused
 * tables dropped to make room. NULL with err when out of memory or when CLS_SET_MAX tables are all
 * in use (the caller then builds a table of its own). */
cls_table *cls_set_acquire(cls_set *s, const mat_set *ms, size_t *added, size_t *freed,
                           char err[256]);

/* Drops the reference; then frees unreferenced tables, least recently used first, until at most
 * `keep` of them remain. Returns the bytes freed. */
size_t cls_set_release(cls_set *s, cls_table *t, int keep);

size_t cls_set_bytes(cls_set *s); /* all tables held now */

#endif
