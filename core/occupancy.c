/* occupancy.c - the per-frame map of where rays can meet what is not blank (occupancy.h). */
#include "occupancy.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A world length's relative rounding margin, and the pixels a rectangle is widened by: the
 * projection below and cam_ray compute the same geometry in other orders. */
#define OCC_REL    1e-9
#define OCC_PIXELS 0.5

void occ_init(occ_map *m, const cls_table *t, const cam *c) {
    memset(m, 0, sizeof *m);
    int worth = t && t->nedge > 0 && (double)c->width * c->height >= (double)t->nedge;
    atomic_init(&m->state, worth ? OCC_TODO : OCC_OFF);
    if (!worth) return;
    m->cls = t, m->c = *c;
    m->bw = (c->width + OCC_BLOCK - 1) / OCC_BLOCK, m->bh = (c->height + OCC_BLOCK - 1) / OCC_BLOCK;
}

void occ_destroy(occ_map *m) {
    free(m->lo);
    free(m->hi);
    m->lo = m->hi = NULL;
    atomic_store(&m->state, OCC_OFF);
}

static double dot3(const double a[3], const double b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* 1 when the camera's eye lies in the volume's box (renderer space), or within a hair of it. */
static int eye_inside(const cam *c, const vol *v) {
    double q[3], ext[3];
    vol_extent(v, ext);
    cam_to_space(c, c->eye, q);
    int in = 1;
    for (int k = 0; k < 3; k++) {
        double tol = OCC_REL * (ext[0] + ext[1] + ext[2]);
        in = in && q[k] >= -tol && q[k] <= ext[k] + tol;
    }
    return in;
}

/* The image-plane coordinates (a right, b up) of a sphere's extent: [a0, a1] x [b0, b1] as
 * cam_ray's a and b; 0 when the sphere reaches the eye's plane (perspective), which then covers
 * every pixel. x, y, z: the centre along right, up and the view direction from the eye. */
static int extent(const cam *c, double x, double y, double z, double R, double ab[4]) {
    if (c->projection == CAM_ORTHO) {
        ab[0] = x - R, ab[1] = x + R, ab[2] = y - R, ab[3] = y + R;
        return 1;
    }
    double zn = z - R, zf = z + R;
    if (!(zn > R * 1e-6)) return 0;
    /* x/z over the sphere's bounding box: its extremes are at the box's corners. */
    ab[0] = fmin((x - R) / zn, (x - R) / zf), ab[1] = fmax((x + R) / zn, (x + R) / zf);
    ab[2] = fmin((y - R) / zn, (y - R) / zf), ab[3] = fmax((y + R) / zn, (y + R) / zf);
    return 1;
}

/* Returns -1 when out of memory. */
static int build(occ_map *m) {
    const cls_table *t = m->cls;
    const vol *v = t->v;
    const cam *c = &m->c;
    int width = c->width, height = c->height, bw = m->bw;
    size_t nb = (size_t)m->bw * m->bh;
    m->lo = malloc(nb * sizeof *m->lo);
    m->hi = malloc(nb * sizeof *m->hi);
    if (!m->lo || !m->hi) return -1;
    /* Every ray's first brick that is not blank is an edge brick, entered from a blank one or
     * from outside, unless the ray starts inside what is not blank: a perspective eye inside
     * the volume. Its rays then get no lower bound (their last such brick is still an edge
     * brick: they leave it into a blank one or out of the volume). */
    double start = c->projection == CAM_PERSPECTIVE && eye_inside(c, v) ? 0 : INFINITY;
    for (size_t b = 0; b < nb; b++) m->lo[b] = start, m->hi[b] = -INFINITY;
    /* A brick's sphere: around the centre of a whole brick (an edge brick of the grid is
     * smaller and lies inside it), of the radius of the whole brick's longest diagonal in the
     * world (the placement may shear). */
    double sp[3] = {v->sx, v->sy, v->sz}, R = 0;
    for (int s = 0; s < 4; s++) {
        double h[3] = {(s & 1 ? -0.5 : 0.5) * VOL_BRICK * sp[0],
                       (s & 2 ? -0.5 : 0.5) * VOL_BRICK * sp[1], 0.5 * VOL_BRICK * sp[2]},
               w[3];
        for (int k = 0; k < 3; k++)
            w[k] = c->mapped ? c->d[k][0] * h[0] + c->d[k][1] * h[1] + c->d[k][2] * h[2] : h[k];
        R = fmax(R, sqrt(dot3(w, w)));
    }
    R *= 1 + OCC_REL;
    /* Image-plane units to pixels: i = (a / sa + 0.5) W - 0.5 and j = (0.5 - b / sb) H - 0.5,
     * sa, sb the plane's width and height (orthographic) or 2 t aspect and 2 t (perspective). */
    int ortho = c->projection == CAM_ORTHO;
    double sa = ortho ? c->w : 2 * c->t * c->aspect, sb = ortho ? c->h : 2 * c->t;
    for (size_t e = 0; e < t->nedge; e++) {
        size_t bi = t->edge[e];
        int ix = (int)(bi % (size_t)t->bx), iy = (int)(bi / (size_t)t->bx % (size_t)t->by);
        int iz = (int)(bi / ((size_t)t->bx * t->by));
        double q[3] = {(ix + 0.5) * VOL_BRICK * sp[0], (iy + 0.5) * VOL_BRICK * sp[1],
                       (iz + 0.5) * VOL_BRICK * sp[2]},
               p[3], d[3];
        cam_to_world(c, q, p);
        for (int k = 0; k < 3; k++) d[k] = p[k] - c->eye[k];
        double x = dot3(d, c->right), y = dot3(d, c->up), z = dot3(d, c->fwd);
        /* The ray parameter over the sphere: along the view (orthographic), or the distance
         * from the eye (perspective). */
        double mid = ortho ? z : sqrt(dot3(d, d)), slack = OCC_REL * (fabs(mid) + R);
        double tlo = mid - R - slack, thi = mid + R + slack;
        if (!ortho && tlo < 0) tlo = 0;
        double ab[4];
        int i0 = 0, i1 = width - 1, j0 = 0, j1 = height - 1;
        if (extent(c, x, y, z, R, ab)) {
            double fi0 = (ab[0] / sa + 0.5) * width - 0.5 - OCC_PIXELS;
            double fi1 = (ab[1] / sa + 0.5) * width - 0.5 + OCC_PIXELS;
            double fj0 = (0.5 - ab[3] / sb) * height - 0.5 - OCC_PIXELS;
            double fj1 = (0.5 - ab[2] / sb) * height - 0.5 + OCC_PIXELS;
            if (!(fi1 >= 0 && fj1 >= 0 && fi0 <= width - 1 && fj0 <= height - 1)) continue;
            i0 = fi0 > 0 ? (int)ceil(fi0) : 0, i1 = fi1 < width - 1 ? (int)floor(fi1) : width - 1;
            j0 = fj0 > 0 ? (int)ceil(fj0) : 0, j1 = fj1 < height - 1 ? (int)floor(fj1) : height - 1;
            if (i0 > i1 || j0 > j1) continue;
        }
        for (int bj = j0 / OCC_BLOCK; bj <= j1 / OCC_BLOCK; bj++) {
            double *lo = m->lo + (size_t)bj * bw, *hi = m->hi + (size_t)bj * bw;
            for (int bk = i0 / OCC_BLOCK; bk <= i1 / OCC_BLOCK; bk++) {
                lo[bk] = tlo < lo[bk] ? tlo : lo[bk];
                hi[bk] = thi > hi[bk] ? thi : hi[bk];
            }
        }
    }
    return 0;
}

const occ_map *occ_ready(occ_map *m) {
    int s = atomic_load_explicit(&m->state, memory_order_acquire);
    if (s == OCC_READY) return m;
    if (s != OCC_TODO || !atomic_compare_exchange_strong(&m->state, &s, OCC_BUILDING)) return NULL;
    int ok = build(m) == 0;
    atomic_store_explicit(&m->state, ok ? OCC_READY : OCC_OFF, memory_order_release);
    return ok ? m : NULL;
}
