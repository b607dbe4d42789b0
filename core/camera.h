/* camera.h - the view: turns a pixel into a ray, exactly as DESIGN.md "Camera" says.
 *
 * cam_params is what a request gives (angles, a named view, or an explicit eye/center/up);
 * cam_setup() turns it, with the volume's box and the image size, into a cam whose rays the
 * renderers read. A cam is a plain value: copy it freely, read it from any thread.
 *
 * Two spaces. The renderers cast rays in their own space, where sample (i, j, k) sits at
 * (i sx, j sy, k sz) (the grid stays regular). The camera is set up in the volume's world
 * (volume.h vol_orient: for medical volumes the patient, LPS millimetres): the box whose centre
 * and half diagonal place the eye is the world bounding box of the volume, eye/center/up are
 * world points and directions, and for a volume with known patient axes the angles are measured
 * in the patient's frame (below). cam_ray maps each ray through the inverse of world <- renderer
 * space, so that a volume whose index axes are mirrored, permuted, oblique or sheared renders as
 * the patient is. The mapped direction is the image of the unit world direction, not unit: the
 * ray parameter t stays a world length, so the renderers' segment lengths (t differences) are
 * world lengths. A volume without a placement (cam_space.mapped == 0) maps nothing: its rays are
 * computed exactly as before there were two spaces.
 *
 * The patient frame of the angles (cam_space.patient): e = (cos E sin A, sin E, cos E cos A) and
 * up u0 are taken in the basis X = patient left, Y = superior, Z = anterior, so A = E = 0 looks
 * at the patient's face with superior up (and the patient's left on the image's right, as when
 * facing someone), A = 90 from the patient's left, E = 90 from above. A named view is a pair of
 * angles in that frame (anterior 0/0, posterior 180/0, left 90/0, right -90/0, superior 180/90
 * with anterior up, inferior 0/-90 with anterior up); azimuth, elevation and roll given with it
 * are added to its angles. Without patient axes the frame is the world's axes, as DESIGN.md
 * says, and a named view is refused. An explicit eye/center may leave out up: it is then the
 * frame's Y (superior for a patient; +y otherwise). */
#ifndef COHRAY_CAMERA_H
#define COHRAY_CAMERA_H

typedef enum { CAM_ORTHO = 0, CAM_PERSPECTIVE } cam_projection;

typedef enum {
    CAM_VIEW_NONE = 0,
    CAM_VIEW_ANTERIOR,
    CAM_VIEW_POSTERIOR,
    CAM_VIEW_LEFT,
    CAM_VIEW_RIGHT,
    CAM_VIEW_SUPERIOR,
    CAM_VIEW_INFERIOR
} cam_view;

/* The volume's world as the camera needs it (cam_params_set_volume fills it from a volume). */
typedef struct cam_space {
    int mapped;       /* 1: the world differs from the renderer's space: d and origin apply */
    int patient;      /* 1: the world is patient space (LPS): angles in the patient frame */
    double d[3][3];   /* world <- renderer space, p = origin + d q; d[row][col] */
    double origin[3]; /* world position of renderer-space 0 */
} cam_space;

typedef struct cam_params {
    cam_projection projection;
    double azimuth, elevation, roll; /* degrees */
    double zoom;                     /* > 0 */
    double fov;                      /* vertical field of view, degrees, (0, 180); perspective */
    int explicit_eye;                /* 1: use eye/center/up below instead of the angles */
    double eye[3], center[3], up[3];
    int up_default;  /* explicit eye: 1 = up not given, take the frame's Y (see above) */
    cam_view view;   /* a named view (patient volumes); the angles then add to its own */
    cam_space space; /* zero: the world is the renderer's space (no volume placement) */
} cam_params;

/* "anterior", ... -> the view (0), or -1 for any other name. cam_view_name(CAM_VIEW_NONE) is "". */
int cam_view_parse(const char *s, cam_view *out);
const char *cam_view_name(cam_view v);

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
    int mapped;            /* 1: rays are mapped into the renderer's space through inv below */
    double d[3][3];        /* world <- renderer space (cam_space.d) */
    double inv[3][3];      /* renderer space <- world (its inverse) */
    double origin[3];      /* cam_space.origin */
} cam;

/* Sets defaults: orthographic, angles 0, zoom 1, fov 30. */
void cam_params_default(cam_params *p);

/* Builds the camera for a renderer-space box [0,ext] placed in the world by p->space, and a W x H
 * image. Returns 0, or -1 with err filled (degenerate eye/center/up, bad zoom or fov, bad size, a
 * named view without patient axes, a singular placement). */
int cam_setup(cam *c, const cam_params *p, const double ext[3], int width, int height,
              char err[256]);

/* The ray through the centre of pixel (i, j), i from the left, j from the top, in the renderer's
 * space. dir is unit in the world; in the renderer's space it is unit too unless the placement
 * scales or shears (see the file comment). */
void cam_ray(const cam *c, double i, double j, double org[3], double dir[3]);

/* The same ray in the world, unmapped (tests, and whoever needs world positions). */
void cam_ray_world(const cam *c, double i, double j, double org[3], double dir[3]);

/* A point between the world (p) and the renderer's space (q), through the camera's placement
 * (the identity when it maps nothing): cam_to_space is what cam_ray does to a ray's origin,
 * cam_to_world its inverse. q and p may not alias. */
void cam_to_space(const cam *c, const double p[3], double q[3]);
void cam_to_world(const cam *c, const double q[3], double p[3]);

struct vol;
/* Fills p->space from volume v's placement (volume.h vol_orient): every frame of v is set up
 * with it (server/job.c, the benchmarks). A volume without one leaves the space zero. */
void cam_params_set_volume(cam_params *p, const struct vol *v);

#endif
