/* materials.h - the paper's "visible data sets": value ranges with a colour and an extinction.
 *
 * Each material owns the value range (lo, hi] (open below, closed above), a colour in [0,1]^3 and
 * an extinction w >= 0 per world unit. Ranges do not overlap; values in no range are
 * transparent. mat_set_init() sorts the ranges and derives the sorted boundary values: the
 * boundaries cut the value axis into "slots" (slot k holds the values v with b[k-1] < v <= b[k]),
 * each slot being one material or a gap. Whether a value interval [a, b] holds one material
 * throughout is then "slot(a) == slot(b)" (DESIGN.md: corners in gaps can still straddle one).
 * A mat_set is a plain value, read-only after init, safe to share between threads. */
#ifndef COHRAY_MATERIALS_H
#define COHRAY_MATERIALS_H

#define MAT_MAX 32

typedef struct mat {
    double lo, hi;     /* range (lo, hi] */
    float color[3];    /* linear RGB in [0,1] */
    double extinction; /* w per world unit, >= 0, finite */
} mat;

typedef struct mat_set {
    int n; /* materials, sorted by lo */
    mat m[MAT_MAX];
    int nb;                 /* distinct boundary values */
    double bd[2 * MAT_MAX]; /* sorted ascending */
    /* bd rounded down to float: for every float v, v > b[k] exactly when v > bd[k], so corner
     * values (floats) classify the same in float as in double. */
    float b[2 * MAT_MAX];
    signed char slot_mat[2 * MAT_MAX + 1]; /* slot -> material index, or -1 for a gap */
} mat_set;

/* Sorts and checks the materials (lo < hi, finite, colour in [0,1], w >= 0, no overlap) and
 * derives the boundaries. Returns 0, or -1 with err naming the material ("materials[2]: ...");
 * the index in the message is the caller's order. */
int mat_set_init(mat_set *s, const mat *m, int n, char err[256]);

/* The slot of value v: the number of boundaries strictly below v. */
static inline int mat_slot(const mat_set *s, float v) {
    int k = 0;
    while (k < s->nb && s->b[k] < v) k++;
    return k;
}
static inline int mat_slot_d(const mat_set *s, double v) {
    int k = 0;
    while (k < s->nb && s->bd[k] < v) k++;
    return k;
}

/* Material index of value v, or -1. */
static inline int mat_of(const mat_set *s, double v) {
    return s->slot_mat[mat_slot_d(s, v)];
}

/* Extinction from an opacity per unit length (VTK "unit distance"): w = -ln(1 - a), a in [0,1). */
double mat_extinction_from_opacity(double a);

#endif
