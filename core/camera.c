/* camera.c - DESIGN.md "Camera" turned into code: the view frame from angles or from an explicit
 * eye/center/up, and the ray through a pixel. Everything in double: the ray is the input every
 * algorithm shares, and the independent checks compute it the same way. */
#include "camera.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define DEG (M_PI / 180.0)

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
    double ctr[3] = {ext[0] / 2, ext[1] / 2, ext[2] / 2};
    double R = norm(ctr); /* half the box diagonal */
    double e[3], f[3], r[3], u[3];
    if (!p->explicit_eye) {
        double A = p->azimuth * DEG, E = p->elevation * DEG, Q = p->roll * DEG;
        if (!(isfinite(A) && isfinite(E) && isfinite(Q))) {
            snprintf(err, 256, "camera: azimuth, elevation and roll must be finite");
            return -1;
        }
        e[0] = cos(E) * sin(A), e[1] = sin(E), e[2] = cos(E) * cos(A);
        double u0[3] = {-sin(E) * sin(A), cos(E), -sin(E) * cos(A)}, r0[3];
        for (int k = 0; k < 3; k++) f[k] = -e[k];
        cross(f, u0, r0);
        for (int k = 0; k < 3; k++) {
            u[k] = cos(Q) * u0[k] + sin(Q) * r0[k];
            r[k] = cos(Q) * r0[k] - sin(Q) * u0[k];
        }
        for (int k = 0; k < 3; k++)
            c->eye[k] = p->projection == CAM_ORTHO ? ctr[k] + 2 * R * e[k]
                                                   : ctr[k] + e[k] * R / sin(p->fov * DEG / 2);
    } else {
        double d[3];
        for (int k = 0; k < 3; k++) {
            if (!(isfinite(p->eye[k]) && isfinite(p->center[k]) && isfinite(p->up[k]))) {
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
        cross(f, p->up, r);
        double rl = norm(r);
        if (!(rl > 1e-12 * (norm(p->up) + 1e-300))) {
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

void cam_ray(const cam *c, double i, double j, double org[3], double dir[3]) {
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
