/* camera.c - DESIGN.md "Camera" turned into code: the view frame from angles or from an explicit
 * eye/center/up, and the ray through a pixel. Everything in double: the ray is the input every
 * algorithm shares, and the independent checks compute it the same way. */
#include "camera.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "volume.h"

#define DEG (M_PI / 180.0)

static const char *const view_names[] = {"",      "anterior", "posterior", "left",
                                         "right", "superior", "inferior"};
/* Each named view's azimuth and elevation in the patient frame (camera.h). */
static const double view_angles[][2] = {{0, 0},   {0, 0},    {180, 0}, {90, 0},
                                        {-90, 0}, {180, 90}, {0, -90}};

int cam_view_parse(const char *s, cam_view *out) {
    for (int i = 1; i < (int)(sizeof view_names / sizeof *view_names); i++)
        if (strcmp(s, view_names[i]) == 0) {
            *out = (cam_view)i;
            return 0;
        }
    return -1;
}

const char *cam_view_name(cam_view v) {
    return (unsigned)v < sizeof view_names / sizeof *view_names ? view_names[v] : "?";
}

/* The patient frame in LPS: columns X = left, Y = superior, Z = anterior (right-handed). */
static const double patient_frame[3][3] = {{1, 0, 0}, {0, 0, -1}, {0, 1, 0}};

static void frame_apply(const double a[3], double o[3]) {
    double t[3];
    for (int r = 0; r < 3; r++)
        t[r] = patient_frame[r][0] * a[0] + patient_frame[r][1] * a[1] + patient_frame[r][2] * a[2];
    memcpy(o, t, sizeof t);
}

void cam_params_set_volume(cam_params *p, const struct vol *v) {
    memset(&p->space, 0, sizeof p->space);
    const vol_orient *o = &v->orient;
    p->space.patient = o->known;
    if (!o->placed) return;
    p->space.mapped = 1;
    double s[3] = {v->sx, v->sy, v->sz};
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) p->space.d[r][c] = o->m[r][c] / s[c];
        p->space.origin[r] = o->origin[r];
    }
}

/* sin and cos of an angle in degrees, exact at the multiples of 90: sin(180 * DEG) is 1.2e-16,
 * not 0, which tilts an axis-aligned view's rays off the axis by that much, enough to carry a ray
 * meant to lie in a plane of samples across it (and a boundary at those samples' value to the
 * other side). The angle is reduced to within 45 of a multiple of 90 first, exactly. */
static void sincos_deg(double deg, double *s, double *c) {
    double r = fmod(deg, 360.0); /* exact */
    if (r < 0) r += 360;
    int q = (int)floor(r / 90 + 0.5);
    double x = (r - 90.0 * q) * DEG, sx = sin(x), cx = cos(x);
    switch (q & 3) {
    case 0:
        *s = sx, *c = cx;
        break;
    case 1:
        *s = cx, *c = -sx;
        break;
    case 2:
        *s = -sx, *c = -cx;
        break;
    default:
        *s = -cx, *c = sx;
        break;
    }
}

/* inv = d^-1 by cofactors; -1 when d is singular (or not finite). */
static int invert3(const double d[3][3], double inv[3][3]) {
    double c[3][3];
    c[0][0] = d[1][1] * d[2][2] - d[1][2] * d[2][1];
    c[0][1] = d[1][2] * d[2][0] - d[1][0] * d[2][2];
    c[0][2] = d[1][0] * d[2][1] - d[1][1] * d[2][0];
    c[1][0] = d[0][2] * d[2][1] - d[0][1] * d[2][2];
    c[1][1] = d[0][0] * d[2][2] - d[0][2] * d[2][0];
    c[1][2] = d[0][1] * d[2][0] - d[0][0] * d[2][1];
    c[2][0] = d[0][1] * d[1][2] - d[0][2] * d[1][1];
    c[2][1] = d[0][2] * d[1][0] - d[0][0] * d[1][2];
    c[2][2] = d[0][0] * d[1][1] - d[0][1] * d[1][0];
    double det = d[0][0] * c[0][0] + d[0][1] * c[0][1] + d[0][2] * c[0][2];
    double scale = 0;
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) scale = fmax(scale, fabs(d[r][k]));
    if (!isfinite(det) || !(fabs(det) > 1e-9 * scale * scale * scale)) return -1;
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) inv[r][k] = c[k][r] / det;
    return 0;
}

void cam_params_default(cam_params *p) {
    memset(p, 0, sizeof *p);
    p->projection = CAM_ORTHO;
    p->zoom = 1.0;
    p->fov = 30.0;
}

static void cross(const double a[3], const double b[3], double o[3]) {
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}
static double dot(const double a[3], const double b[3]) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
static double norm(const double a[3]) {
    return sqrt(dot(a, a));
}

int cam_setup(cam *c, const cam_params *p, const double ext[3], int width, int height,
              char err[256]) {
    if (width < 1 || height < 1) {
        snprintf(err, 256, "image size %dx%d: both must be >= 1", width, height);
        return -1;
    }
    if (!(isfinite(p->zoom) && p->zoom > 0)) {
        snprintf(err, 256, "camera.zoom must be > 0");
        return -1;
    }
    if (p->projection == CAM_PERSPECTIVE && !(p->fov > 0 && p->fov < 180)) {
        snprintf(err, 256, "camera.fov must be in (0, 180) degrees");
        return -1;
    }
    memset(c, 0, sizeof *c);
    c->projection = p->projection;
    c->width = width;
    c->height = height;
    const cam_space *sp = &p->space;
    double ctr[3], R;
    if (sp->mapped) {
        if (invert3(sp->d, c->inv) != 0) {
            snprintf(err, 256, "the volume's placement in the world is singular");
            return -1;
        }
        c->mapped = 1;
        memcpy(c->d, sp->d, sizeof c->d);
        memcpy(c->origin, sp->origin, sizeof c->origin);
        /* The world box of the renderer's box [0, ext]: each coordinate's extremes take each
         * axis' term at its own extreme. */
        double lo[3], hi[3], half[3];
        for (int k = 0; k < 3; k++) {
            lo[k] = hi[k] = sp->origin[k];
            for (int a = 0; a < 3; a++) {
                double t = sp->d[k][a] * ext[a];
                if (t < 0)
                    lo[k] += t;
                else
                    hi[k] += t;
            }
            ctr[k] = 0.5 * (lo[k] + hi[k]);
            half[k] = 0.5 * (hi[k] - lo[k]);
        }
        R = norm(half);
    } else {
        for (int k = 0; k < 3; k++) ctr[k] = ext[k] / 2;
        R = norm(ctr); /* half the box diagonal */
    }
    if (p->view != CAM_VIEW_NONE) {
        if ((unsigned)p->view >= sizeof view_names / sizeof *view_names) {
            snprintf(err, 256, "camera.view: unknown view %d", (int)p->view);
            return -1;
        }
        if (p->explicit_eye) {
            snprintf(err, 256, "camera.view cannot be combined with camera.eye/center/up");
            return -1;
        }
        if (!sp->patient) {
            snprintf(err, 256,
                     "camera.view \"%s\" needs a volume with a patient orientation; this one has "
                     "none (use azimuth and elevation)",
                     view_names[p->view]);
            return -1;
        }
    }
    double e[3], f[3], r[3], u[3];
    if (!p->explicit_eye) {
        double A = p->azimuth, E = p->elevation, Q = p->roll;
        if (p->view != CAM_VIEW_NONE) A += view_angles[p->view][0], E += view_angles[p->view][1];
        if (!(isfinite(A) && isfinite(E) && isfinite(Q))) {
            snprintf(err, 256, "camera: azimuth, elevation and roll must be finite");
            return -1;
        }
        double sA, cA, sE, cE, sQ, cQ;
        sincos_deg(A, &sA, &cA);
        sincos_deg(E, &sE, &cE);
        sincos_deg(Q, &sQ, &cQ);
        e[0] = cE * sA, e[1] = sE, e[2] = cE * cA;
        double u0[3] = {-sE * sA, cE, -sE * cA}, r0[3];
        for (int k = 0; k < 3; k++) f[k] = -e[k];
        cross(f, u0, r0);
        for (int k = 0; k < 3; k++) {
            u[k] = cQ * u0[k] + sQ * r0[k];
            r[k] = cQ * r0[k] - sQ * u0[k];
        }
        if (sp->patient) { /* from the patient frame into the world (LPS) */
            frame_apply(e, e);
            frame_apply(f, f);
            frame_apply(u, u);
            frame_apply(r, r);
        }
        for (int k = 0; k < 3; k++)
            c->eye[k] = p->projection == CAM_ORTHO ? ctr[k] + 2 * R * e[k]
                                                   : ctr[k] + e[k] * R / sin(p->fov * DEG / 2);
    } else {
        double d[3], up[3] = {p->up[0], p->up[1], p->up[2]};
        if (p->up_default) {
            double y[3] = {0, 1, 0};
            if (sp->patient) frame_apply(y, y);
            memcpy(up, y, sizeof up);
        }
        for (int k = 0; k < 3; k++) {
            if (!(isfinite(p->eye[k]) && isfinite(p->center[k]) && isfinite(up[k]))) {
                snprintf(err, 256, "camera: eye, center and up must be finite");
                return -1;
            }
            d[k] = p->center[k] - p->eye[k];
        }
        double L = norm(d);
        if (!(L > 0)) {
            snprintf(err, 256, "camera.center must differ from camera.eye");
            return -1;
        }
        for (int k = 0; k < 3; k++) f[k] = d[k] / L;
        cross(f, up, r);
        double rl = norm(r);
        if (!(rl > 1e-12 * (norm(up) + 1e-300))) {
            if (p->up_default)
                snprintf(err, 256,
                         "camera.up (not given: %s) is parallel to the view direction; give "
                         "camera.up",
                         sp->patient ? "superior" : "+y");
            else
                snprintf(err, 256, "camera.up must not be zero or parallel to the view direction");
            return -1;
        }
        for (int k = 0; k < 3; k++) r[k] /= rl;
        cross(r, f, u);
        memcpy(c->eye, p->eye, sizeof c->eye);
        if (p->projection == CAM_ORTHO) {
            /* Orthographic rays see the whole box wherever the eye sits along the view line:
             * move the image plane to 2R in front of the box centre, as the angles do. */
            double back = 0;
            for (int k = 0; k < 3; k++) back += (ctr[k] - c->eye[k]) * f[k];
            for (int k = 0; k < 3; k++) c->eye[k] += (back - 2 * R) * f[k];
        }
    }
    memcpy(c->fwd, f, sizeof c->fwd);
    memcpy(c->right, r, sizeof c->right);
    memcpy(c->up, u, sizeof c->up);
    c->aspect = (double)width / height;
    if (p->projection == CAM_ORTHO) {
        c->h = 2 * R / p->zoom;
        c->w = c->h * width / height;
        c->half_h = c->h / 2;
        c->half_w = c->w / 2;
    } else {
        if (!(p->fov / p->zoom < 180)) {
            snprintf(err, 256,
                     "camera.fov / camera.zoom must be below 180 degrees (the view "
                     "angle; got %g / %g)",
                     p->fov, p->zoom);
            return -1;
        }
        c->t = tan(p->fov * DEG / (2 * p->zoom));
        c->half_h = c->t;
        c->half_w = c->t * c->aspect;
    }
    return 0;
}

void cam_ray_world(const cam *c, double i, double j, double org[3], double dir[3]) {
    if (c->projection == CAM_ORTHO) {
        double a = ((i + 0.5) / c->width - 0.5) * c->w, b = (0.5 - (j + 0.5) / c->height) * c->h;
        for (int k = 0; k < 3; k++) {
            org[k] = c->eye[k] + a * c->right[k] + b * c->up[k];
            dir[k] = c->fwd[k];
        }
    } else {
        double a = (2 * (i + 0.5) / c->width - 1) * c->t * c->aspect;
        double b = (1 - 2 * (j + 0.5) / c->height) * c->t;
        double d[3];
        for (int k = 0; k < 3; k++) d[k] = c->fwd[k] + a * c->right[k] + b * c->up[k];
        double L = norm(d);
        for (int k = 0; k < 3; k++) {
            org[k] = c->eye[k];
            dir[k] = d[k] / L;
        }
    }
}

void cam_to_space(const cam *c, const double p[3], double q[3]) {
    if (!c->mapped) {
        for (int k = 0; k < 3; k++) q[k] = p[k];
        return;
    }
    double o[3] = {p[0] - c->origin[0], p[1] - c->origin[1], p[2] - c->origin[2]};
    for (int k = 0; k < 3; k++)
        q[k] = c->inv[k][0] * o[0] + c->inv[k][1] * o[1] + c->inv[k][2] * o[2];
}

void cam_to_world(const cam *c, const double q[3], double p[3]) {
    for (int k = 0; k < 3; k++)
        p[k] = c->mapped ? c->origin[k] + c->d[k][0] * q[0] + c->d[k][1] * q[1] + c->d[k][2] * q[2]
                         : q[k];
}

void cam_ray(const cam *c, double i, double j, double org[3], double dir[3]) {
    cam_ray_world(c, i, j, org, dir);
    if (!c->mapped) return;
    double o[3] = {org[0], org[1], org[2]}, d[3] = {dir[0], dir[1], dir[2]};
    cam_to_space(c, o, org);
    for (int k = 0; k < 3; k++)
        dir[k] = c->inv[k][0] * d[0] + c->inv[k][1] * d[1] + c->inv[k][2] * d[2];
}
