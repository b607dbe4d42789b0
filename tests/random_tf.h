/* random_tf.h - a random piecewise-linear transfer function over [0, 250] for the tests that
 * hold the renderers to the reference on random scenes (test_modes, test_sortlast). Include
 * after rng.h: it draws from the test program's generator. Header-only. */
#ifndef COHRAY_TEST_RANDOM_TF_H
#define COHRAY_TEST_RANDOM_TF_H

#include <stdio.h>
#include <string.h>

#include "../core/tf.h"

/* Fills *ms; gradient 1 adds a gradient-opacity function. harsh 1 (the harsher scenes of
 * test_modes): one opacity point at 1, the ramps to it steep; 3..6 opacity points up to 0.6
 * elsewhere; unit distances from 0.3; a gradient-opacity factor falling from 1 at g = 0 to 0 and
 * rising again (a narrow bump in the opacity where |g| dips). harsh 0 draws what it always drew. */
static void random_tf_kind(mat_set *ms, int gradient, int harsh) {
    tf_desc t;
    memset(&t, 0, sizeof t);
    t.ncolor = irange(2, 5);
    t.nopacity = irange(harsh ? 3 : 2, 6);
    double v = urange(0, 40);
    for (int i = 0; i < t.ncolor; i++, v += urange(10, 80)) {
        t.color_v[i] = v;
        for (int c = 0; c < 3; c++) t.color[i][c] = (float)urand();
    }
    v = urange(10, 60);
    int opaque = harsh ? irange(1, t.nopacity - 1) : -1;
    for (int i = 0; i < t.nopacity; i++, v += urange(8, 60)) {
        t.opacity_v[i] = v;
        t.opacity[i] = i == opaque        ? MAT_OPACITY_MAX
                       : i == 0 && !harsh ? 0
                                          : urange(0, harsh ? 0.6 : 0.35);
    }
    t.unit_distance = urange(harsh ? 0.3 : 0.7, 3);
    if (gradient && harsh) {
        t.ngrad = 3;
        t.grad_g[0] = 0, t.grad_f[0] = 1;
        t.grad_g[1] = urange(0.3, 3), t.grad_f[1] = 0;
        t.grad_g[2] = urange(10, 30), t.grad_f[2] = urange(0, 0.5);
    } else if (gradient) {
        t.ngrad = 2;
        t.grad_g[0] = urange(0, 10), t.grad_g[1] = t.grad_g[0] + urange(5, 40);
        t.grad_f[0] = urange(0, 0.5), t.grad_f[1] = urange(0.5, 1);
    }
    char err[256];
    if (tf_build(ms, &t, err)) fprintf(stderr, "tf: %s\n", err);
}

static void random_tf(mat_set *ms, int gradient) {
    random_tf_kind(ms, gradient, 0);
}

#endif
