/* materials.h - the optical model: what each data value emits and absorbs.
 *
 * The paper's "visible data sets": each material owns the value range (lo, hi] (open below,
 * closed above), a colour in [0,1]^3 and an extinction w >= 0 per world unit. Ranges do not
 * overlap; values in no range are transparent. mat_set_init() sorts the ranges and derives the
 * sorted boundary values: the boundaries cut the value axis into "slots" (slot k holds the
 * values v with b[k-1] < v <= b[k]), each slot being one material or a gap. Whether a value
 * interval [a, b] holds one material throughout is then "slot(a) == slot(b)" (DESIGN.md: corners
 * in gaps can still straddle one).
 *
 * A transfer function (tf.h) is the same model with more kinds of slot: its control values are
 * the boundaries, and inside a slot its colour and opacity are linear in the value, so a slot
 * is a gap (opacity 0 throughout), a material (colour and opacity constant: integrated exactly
 * as one) or a ramp (they vary: integrated by quadrature). The renderer sees slots only.
 *
 * A mat_set is a plain value, read-only after init, safe to share between threads. */
#ifndef COHRAY_MATERIALS_H
#define COHRAY_MATERIALS_H

#include <float.h>

#define MAT_MAX   32                /* materials in a request; control points per function */
#define MAT_SLOTS (2 * MAT_MAX + 1) /* slots of the widest model (2 * MAT_MAX boundaries) */

/* A transfer function's opacity may be 1 (VTK's "opaque"); its extinction is then that of
 * 1 - 2^-20: the light through one unit distance is 1e-6 of what went in. */
#define MAT_OPACITY_MAX (1 - 0x1p-20)

/* slot_mat values other than a material index. */
#define MAT_GAP  (-1) /* transparent */
#define MAT_RAMP (-2) /* a transfer-function piece that varies: ramp[slot] */

typedef struct mat {
    double lo, hi;     /* range (lo, hi] */
    float color[3];    /* linear RGB in [0,1] */
    double extinction; /* w per world unit, >= 0, finite */
} mat;

/* A slot of a transfer function whose colour and opacity are linear in the value between its
 * bounds: opacity a per unit_distance and colour c at v0 (the slot's lower bound, approached
 * from above) and v1 (its upper bound). */
typedef struct mat_ramp {
    double v0, v1;
    double inv; /* mat_ramp_inv(v0, v1): the nodes multiply by it */
    double a0, a1;
    float c0[3], c1[3];
} mat_ramp;

/* 1 / (v1 - v0); 0 where v1 <= v0 (the value then sits at v0), and at most DBL_MAX (a slot
 * narrower than 1e-308). */
static inline double mat_ramp_inv(double v0, double v1) {
    double inv = v1 > v0 ? 1 / (v1 - v0) : 0;
    return inv <= DBL_MAX ? inv : DBL_MAX;
}

typedef struct mat_set {
    int n; /* materials, sorted by lo */
    mat m[MAT_SLOTS];
    int nb;                 /* distinct boundary values */
    double bd[2 * MAT_MAX]; /* sorted ascending */
    /* bd rounded down to float: for every float v, v > b[k] exactly when v > bd[k], so corner
     * values (floats) classify the same in float as in double. */
    float b[2 * MAT_MAX];
    signed char slot_mat[MAT_SLOTS]; /* slot -> material index, MAT_GAP or MAT_RAMP */
    /* Transfer functions (tf.h) only; zero for materials: */
    int from_tf;              /* 1: built by tf_build */
    mat_ramp ramp[MAT_SLOTS]; /* by slot, where slot_mat is MAT_RAMP */
    double unit_distance;     /* opacity a is per this many world units: w = -ln(1 - a) / d */
    /* Gradient opacity (VTK semantics): opacity times the piecewise-linear factor of the
     * gradient magnitude, clamped beyond the end points; ngrad 0: none. */
    int ngrad;
    double grad_g[MAT_MAX], grad_f[MAT_MAX];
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

/* Material index of value v, or MAT_GAP / MAT_RAMP. */
static inline int mat_of(const mat_set *s, double v) {
    return s->slot_mat[mat_slot_d(s, v)];
}

/* Drops every boundary between two gap slots (a transfer function's colour points inside a
 * transparent range make them): the slots they separate are both transparent, and a cell that
 * spans one is then blank, not complex with crossings to solve for nothing. Materials are left
 * as they are; the model means the same at every value. */
void mat_merge_gaps(mat_set *s);

/* Extinction from an opacity per unit length (VTK "unit distance"): w = -ln(1 - a), a in [0,1). */
double mat_extinction_from_opacity(double a);

#endif
