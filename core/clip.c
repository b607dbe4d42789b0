/* clip.c - Cyrus-Beck against an axis-aligned box (see clip.h). */
#include "clip.h"

int clip_ray(const double org[3], const double dir[3], const double lo[3], const double hi[3],
             double *t0, double *t1) {
    double a = 0, b = 1e300;
    for (int k = 0; k < 3; k++) {
        if (dir[k] == 0) {
            /* Parallel to this slab: the origin decides, for every t. A ray lying in a face
             * plane is inside (the face belongs to the box). */
            if (org[k] < lo[k] || org[k] > hi[k]) return 0;
            continue;
        }
        double inv = 1.0 / dir[k];
        double ta = (lo[k] - org[k]) * inv, tb = (hi[k] - org[k]) * inv;
        if (ta > tb) {
            double s = ta;
            ta = tb;
            tb = s;
        }
        if (ta > a) a = ta;
        if (tb < b) b = tb;
    }
    if (!(a < b)) return 0;
    *t0 = a;
    *t1 = b;
    return 1;
}
