/* tf.h - transfer functions with VTK / ParaView semantics, turned into the renderer's slots.
 *
 * A transfer function maps a data value to a colour and an opacity: both piecewise linear
 * through their control points (value ascending; two points at one value make a step), clamped
 * beyond the first and last point. Opacity a is per `unit_distance` world units (VTK's
 * ScalarOpacityUnitDistance), so the extinction is w(v) = -ln(1 - a(v)) / unit_distance.
 * Optionally a gradient-opacity function (VTK's GradientOpacity): a factor in [0, 1] of the
 * gradient magnitude, piecewise linear and clamped, that multiplies the opacity.
 *
 * tf_build() turns one into a mat_set (materials.h): every control value becomes a boundary;
 * between two boundaries both functions are linear, so each slot is a gap, a material or a ramp.
 * At a step, the value itself belongs below (slots are (lo, hi]), as with materials: a function
 * made of constant pieces gives the very mat_set the same materials would.
 *
 * Plain values, no allocation; thread-safe. */
#ifndef COHRAY_TF_H
#define COHRAY_TF_H

#include "materials.h"

typedef struct tf_desc {
    int ncolor, nopacity, ngrad; /* control points: 1..MAT_MAX each (ngrad 0: none) */
    double color_v[MAT_MAX];
    float color[MAT_MAX][3]; /* linear RGB in [0, 1] */
    double opacity_v[MAT_MAX];
    double opacity[MAT_MAX]; /* in [0, 1) */
    double grad_g[MAT_MAX];  /* gradient magnitudes (data units per world unit), ascending */
    double grad_f[MAT_MAX];  /* factors in [0, 1] */
    double unit_distance;    /* > 0, finite */
} tf_desc;

/* Checks t and builds the slots into *ms. Returns 0, or -1 with err naming the part at fault
 * ("transfer_function.opacity[3]: values must not decrease"). */
int tf_build(mat_set *ms, const tf_desc *t, char err[256]);

/* The model at value v (within the slots, exactly as the renderer sees it): colour, opacity per
 * unit distance, and extinction per world unit. For a material slot made from materials (not a
 * transfer function) the opacity is 1 - e^(-w) per world unit. Gaps give zero. */
void tf_eval(const mat_set *ms, double v, float rgb[3], double *opacity, double *extinction);

/* The gradient-opacity factor for gradient magnitude g (1 when the model has none). */
double tf_gradient_factor(const mat_set *ms, double g);

#endif
