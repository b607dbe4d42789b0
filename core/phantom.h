/* phantom.h - procedural test volumes, generated in memory at any size.
 *
 * PH_TANGENT  the paper's figure 2: two tangent spheres inside a cube.
 * PH_NESTED   the paper's figure 3: a sphere containing a smaller sphere, inside a cube.
 * PH_ML       the Marschner-Lobb test signal (f32, values in [0,1]).
 * The sphere scenes are u8 with values 0 (outside), 60 (cube), 150 / 220 (spheres), edges
 * smoothed over about one sample so the trilinear surfaces are not staircases. Spacing 1.
 * Returns a finished volume (vol_finish done) owned by the caller, or NULL with err. */
#ifndef COHRAY_PHANTOM_H
#define COHRAY_PHANTOM_H

#include "volume.h"

typedef enum { PH_TANGENT = 0, PH_NESTED, PH_ML } ph_kind;

vol *ph_new(ph_kind kind, int n, char err[256]);

/* Parses "phantom:NAME[:N]" (NAME tangent, nested, ml; N default 128, 2..1024).
 * Returns 1 if s names a phantom (and fills kind, n), 0 if s is not a phantom spec, -1 (err
 * filled) when it starts with "phantom:" but is malformed. */
int ph_parse(const char *s, ph_kind *kind, int *n, char err[256]);

#endif
