/* camera.h - the view: turns a pixel into a world-space ray, exactly as DESIGN.md "Camera" says.
 *
 * cam_params is what a request gives (angles or an explicit eye/center/up); cam_setup() turns it,
 * with the volume's box and the image size, into a cam whose rays the renderers read. A cam is a
 * plain value: copy it freely, read it from any thread. */
#ifndef COHRAY_CAMERA_H
#define COHRAY_CAMERA_H

typedef enum { CAM_ORTHO = 0, CAM_PERSPECTIVE } cam_projection;

typedef struct cam_params {
    cam_projection projection;
    double azimuth, elevation, roll; /* degrees */
    double zoom;                     /* > 0 */
    double fov;                      /* vertical field of view, degrees, (0, 180); perspective */
    int explicit_eye;                /* 1: use eye/center/up below instead of the angles */
    double eye[3], center[3], up[3];
} cam_params;

typedef struct cam {
    cam_projection projection;
    int width, height;
    double eye[3];   /* perspective: the eye; orthographic: the centre of the image plane */
    double fwd[3];   /* unit view direction */
    double right[3]; /* unit */
    double up[3];    /* unit */
    /* orthographic: view width and height (h = 2R/zoom, w = h*W/H); perspective: t =
     * tan(F/(2 zoom)) and W/H. Rays are computed from these in the order DESIGN.md writes the
     * formulas, so that an independent implementation of them gets the same doubles: a ray
     * that lies exactly in a sample plane there lies exactly in it here. */
    double w, h, t, aspect;
    double half_w, half_h; /* orthographic: w/2, h/2; perspective: t*W/H, t */
} cam;

/* Sets defaults: orthographic, angles 0, zoom 1, fov 30. */
void cam_params_default(cam_params *p);

/* Builds the camera for a box [0,ext] and a W x H image. Returns 0, or -1 with err filled
 * (degenerate eye/center/up, bad zoom or fov, bad size). */
int cam_setup(cam *c, const cam_params *p, const double ext[3], int width, int height,
              char err[256]);

/* The ray through the centre of pixel (i, j), i from the left, j from the top. dir is unit. */
void cam_ray(const cam *c, double i, double j, double org[3], double dir[3]);

#endif
