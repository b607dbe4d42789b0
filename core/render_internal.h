/* render_internal.h - what render.c shares with reference.c: nothing outside core/ uses it. */
#ifndef COHRAY_RENDER_INTERNAL_H
#define COHRAY_RENDER_INTERNAL_H

#include "render.h"

/* The exact reference renderer for rows [y0, y1) (reference.c). */
void rc_reference_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st);

#endif
