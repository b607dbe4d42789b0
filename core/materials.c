/* materials.c - checks a set of materials and derives the sorted boundaries and slots that
 * classification reads (see materials.h). */
#include "materials.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

double mat_extinction_from_opacity(double a) {
    return -log1p(-a);
}

/* Largest float <= d, so float comparisons against it agree with double ones (materials.h). */
static float float_down(double d) {
    float f = (float)d;
    if ((double)f > d) f = nextafterf(f, -INFINITY);
    return f;
}

int mat_set_init(mat_set *s, const mat *m, int n, char err[256]) {
    if (n < 1 || n > MAT_MAX) {
        snprintf(err, 256, "materials: need 1 to %d materials, got %d", MAT_MAX, n);
        return -1;
    }
    int order[MAT_MAX];
    for (int i = 0; i < n; i++) {
        const mat *a = &m[i];
        if (!(isfinite(a->lo) && isfinite(a->hi) && a->lo < a->hi)) {
            snprintf(err, 256, "materials[%d].range: need finite lo < hi, got (%g, %g]", i, a->lo,
                     a->hi);
            return -1;
        }
        for (int c = 0; c < 3; c++)
            if (!(a->color[c] >= 0 && a->color[c] <= 1)) {
                snprintf(err, 256, "materials[%d].color: each component must be in [0, 1]", i);
                return -1;
            }
        if (!(isfinite(a->extinction) && a->extinction >= 0)) {
            snprintf(err, 256, "materials[%d].extinction must be finite and >= 0", i);
            return -1;
        }
        order[i] = i;
    }
    /* Insertion sort by lo: n <= MAT_MAX. */
    for (int i = 1; i < n; i++)
        for (int j = i; j > 0 && m[order[j]].lo < m[order[j - 1]].lo; j--) {
            int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    for (int i = 1; i < n; i++) {
        const mat *p = &m[order[i - 1]], *q = &m[order[i]];
        if (q->lo < p->hi) {
            snprintf(err, 256, "materials[%d].range (%g, %g] overlaps materials[%d].range (%g, %g]",
                     order[i], q->lo, q->hi, order[i - 1], p->lo, p->hi);
            return -1;
        }
    }
    memset(s, 0, sizeof *s);
    s->n = n;
    for (int i = 0; i < n; i++) s->m[i] = m[order[i]];
    /* Boundaries: every lo and hi, merged where one range ends where the next begins. */
    int nb = 0;
    for (int i = 0; i < n; i++) {
        if (nb == 0 || s->bd[nb - 1] != s->m[i].lo) s->bd[nb++] = s->m[i].lo;
        s->bd[nb++] = s->m[i].hi;
    }
    s->nb = nb;
    for (int k = 0; k < nb; k++) s->b[k] = float_down(s->bd[k]);
    /* Slot k (values in (bd[k-1], bd[k]]) is material i when (lo_i, hi_i] == that interval. */
    for (int k = 0; k <= nb; k++) {
        s->slot_mat[k] = -1;
        if (k == 0 || k == nb) continue;
        for (int i = 0; i < n; i++)
            if (s->m[i].lo == s->bd[k - 1] && s->m[i].hi == s->bd[k])
                s->slot_mat[k] = (signed char)i;
    }
    return 0;
}

void mat_merge_gaps(mat_set *s) {
    int k = 0;
    while (k < s->nb) {
        /* Boundary k separates slots k and k + 1. */
        if (s->slot_mat[k] == MAT_GAP && s->slot_mat[k + 1] == MAT_GAP) {
            /* Slot k + 1 goes; the merged slot keeps slot k's lower end and k+1's upper. */
            s->ramp[k].v1 = s->ramp[k + 1].v1;
            s->ramp[k].inv = mat_ramp_inv(s->ramp[k].v0, s->ramp[k].v1);
            for (int j = k; j + 1 < s->nb; j++) s->bd[j] = s->bd[j + 1], s->b[j] = s->b[j + 1];
            for (int j = k + 1; j < s->nb; j++) {
                s->slot_mat[j] = s->slot_mat[j + 1];
                s->ramp[j] = s->ramp[j + 1];
            }
            s->nb--;
        } else {
            k++;
        }
    }
}
