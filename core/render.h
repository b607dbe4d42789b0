/* render.h - one frame, rendered a tile (band of scanlines) at a time by one of three algorithms.
 *
 * rc_frame holds everything a render reads: the volume, the camera, the materials, the algorithm
 * and its knobs, and what is derived from them once per frame (each brick's class under these
 * materials). It is immutable after rc_frame_init(): any number of threads call
 * rc_render_tile() on one frame at once, each on its own rows, with its own rc_scratch (the
 * tile's coherence state) and its own rc_stats. No locks on the hot path.
 *
 * Algorithms (DESIGN.md "core contracts"):
 *   RC_COHERENT  the paper's method and ours beyond it: Cyrus-Beck clip, incremental plane-family
 *                traversal, blank/voxel bricks taken whole, cells classified blank/voxel/complex,
 *                complex cells split exactly (cubic roots) or by the paper's bisection, split
 *                points seeded from the neighbouring ray, exact segment integration.
 *   RC_FIXED     the paper's "simple ray casting": equal steps, trilinear value per step.
 *   RC_REFERENCE the exact answer the slow safe way: double precision, every cell, no coherence,
 *                no skipping, no early termination.
 *
 * Memory: rc_frame_init() allocates (the cell classes, coherent only); rc_frame_destroy() frees.
 * rc_scratch_new() returns memory the caller frees with rc_scratch_free() (NULL safe); reuse one
 * per thread. */
#ifndef COHRAY_RENDER_H
#define COHRAY_RENDER_H

#include <stdatomic.h>
#include <stdint.h>

#include "camera.h"
#include "classes.h"
#include "materials.h"
#include "occupancy.h"
#include "volume.h"

typedef enum { RC_COHERENT = 0, RC_FIXED, RC_REFERENCE } rc_algorithm;
/* The vector width the renderer's arithmetic runs at, the widest the CPU runs: any x86-64;
 * x86-64-v3 (AVX2, BMI2: the batch kernels' AVX2 and modes.c's second build); that and AVX-512F.
 * Every level computes the same operations in the same order (no fused multiply-add: the
 * Makefile's -ffp-contract=off), so the images are the same. */
typedef enum { RC_SIMD_BASE = 0, RC_SIMD_AVX2, RC_SIMD_AVX512 } rc_simd;
typedef enum { RC_SPLIT_EXACT = 0, RC_SPLIT_BISECT } rc_split;

/* Early termination default: a pixel changes by at most the transmittance left (colours <= 1),
 * and 1/512 < 1/510 keeps 8-bit output within half a step of exact. */
#define RC_DEFAULT_MIN_TRANSMITTANCE (1.0 / 512.0)

/* The fixed-step algorithm's limit on steps per ray (the box diagonal / step), so that no
 * request can ask for unbounded work. */
#define RC_MAX_STEPS (1 << 17)

/* What a ray reports. Composite: emission and absorption along it (materials or a transfer
 * function). MIP / MinIP: the largest / smallest value on it, coloured by the optical model at
 * that value (colour c, alpha its opacity a: the pixel is c a + (1 - a) background). Average:
 * the mean value over the ray's path in the volume (clipped), coloured the same way.
 * Isosurface: the first point where the value crosses `iso`, shaded, opaque. */
typedef enum {
    RC_MODE_COMPOSITE = 0,
    RC_MODE_MIP,
    RC_MODE_MINIP,
    RC_MODE_AVERAGE,
    RC_MODE_ISO
} rc_mode;

/* Blinn-Phong with a headlight (a directional light from the eye, both sides of a surface lit),
 * VTK's meaning: colour c becomes c (ambient + diffuse |n.l|) + specular |n.h|^power, n the
 * normalized gradient (central differences of the samples, trilinearly interpolated). Where the
 * gradient is zero there is no normal: the colour is c (ambient + diffuse) + specular, as if lit
 * head-on (VTK gives such points ambient only, which darkens homogeneous regions). The emitted
 * colour is not clamped (highlights above 1 are light; the pixel is clamped when stored), and
 * early termination allows for it: a ray stops once the transmittance times the brightest
 * colour the model can emit is below min_transmittance. */
typedef struct rc_shading {
    int on;
    double ambient, diffuse, specular, power; /* each >= 0; power > 0 */
} rc_shading;

/* Up to RC_CLIP_MAX planes keep the points x with (x - point) . normal >= 0; a crop box keeps
 * [lo, hi] per axis. World coordinates. Both cut each ray's interval exactly. */
#define RC_CLIP_MAX 6

/* A ray whose path through what is kept (the box, cut by the clip planes, the crop box and a
 * part's box) is no longer than RC_THIN times the box's diagonal misses. In exact arithmetic
 * a plane on a face of the box, or a crop box of zero width, leaves a path of length 0, which
 * misses (intervals are open); rounding leaves some rays a path of 1e-15 there, which a MIP, a
 * MinIP or an average would show at full strength, and the renderers round differently (the
 * reference cuts in the world, the others in their own space). A composite path that short
 * changes no pixel. Every renderer applies the same rule, each from its own numbers. */
#define RC_THIN 1e-9
typedef struct rc_clip {
    int nplanes;
    double point[RC_CLIP_MAX][3], normal[RC_CLIP_MAX][3]; /* normals nonzero (not unit) */
    int crop;                                             /* 1: crop_lo/crop_hi apply */
    double crop_lo[3], crop_hi[3];
} rc_clip;

typedef struct rc_options {
    rc_algorithm algorithm;
    rc_mode mode;
    double iso; /* RC_MODE_ISO: the value of the surface */
    rc_shading shading;
    rc_clip clip;
    rc_split split;
    double step;              /* RC_FIXED: step length in world units, > 0 */
    double bisect_tol;        /* RC_SPLIT_BISECT: merge tolerance e, world units, > 0 */
    double min_transmittance; /* early termination threshold, [0, 1); RC_REFERENCE ignores it */
    int reuse;                /* 1: seed split points from the neighbouring ray (coherent;
                                 default 0, see rc_options_default) */
    float background[4];      /* linear RGBA, each in [0,1] */
} rc_options;

void rc_options_default(rc_options *o);

typedef struct rc_frame {
    const vol *v; /* borrowed; must outlive the frame */
    cam camera;
    mat_set mats;
    rc_options opt;
    int width, height;
    /* Output (the caller's, may be NULL): RC_MODE_ISO writes each pixel's hit distance along its
     * ray (world units from the ray's origin: the eye, or the orthographic image plane), NaN
     * where the ray meets no surface; width*height floats, rows as rgba's. */
    float *depth;
    double stop_depth;  /* optical depth of early termination (integ_stop_depth) */
    double thin;        /* RC_THIN times the box's diagonal: a shorter path misses */
    rc_simd simd;       /* the widest this CPU runs (rc_simd_detect); a test may lower it */
    const double *wtab; /* optics_wtab(): -ln(1 - a) by table */
    int spec_ipow;      /* optics_power_int(opt.shading.power) */
    double shade_cone;  /* the shaded parts' unchecked cone (coherent.c), once per frame */
    /* opt.clip is given in the world (the camera's space); rc_frame_init maps it into the
     * renderer's: the planes, and the crop box as a box when the world is the renderer's space,
     * else as six more planes (a placed volume's box need not be aligned with the world's). */
    int nclip, crop;
    double clip_point[RC_CLIP_MAX + 6][3], clip_normal[RC_CLIP_MAX + 6][3];
    double crop_lo[3], crop_hi[3];
    /* A placement that is not a rotation (sheared, scaled): shading and gradient opacity take
     * the world's gradient gm g (gm = the transpose of renderer <- world) and the world's
     * direction dm dir (dm = world <- renderer). A rotation keeps lengths and dot products, so
     * gmap is 0 for it and for no placement. */
    int gmap;
    double gm[3][3], dm[3][3];
    /* Per slot: how it is integrated (render_internal.h KIND_*), and per brick class (a slot or
     * CLS_MIXED): 1 when a ray walks its cells. */
    unsigned char slot_kind[MAT_SLOTS];
    /* 1 for a transfer function's ramp whose opacity reaches RC_POLE_OPACITY: its extinction
     * -ln(1 - a) may near its pole at a = 1 (coherent.c near_pole). */
    unsigned char slot_pole[MAT_SLOTS];
    unsigned char brick_cells[256];
    /* RC_COHERENT in the modes that use them (rc_uses_classes): the cell classes of cls_model
     * (rc_traversal_model), borrowed from the caller (rc_frame_init_shared) or owned (own_cls).
     * NULL otherwise. */
    mat_set cls_model;
    cls_table *cls;
    int own_cls;
    /* Composite and isosurface with the classes, a whole volume: where each block of pixels'
     * rays can meet what is not blank (occupancy.h), built by the first tile; OCC_OFF
     * otherwise. */
    occ_map occ;
    /* Optional (NULL after rc_frame_init): set by the caller to a flag it may raise from any
     * thread while tiles run; rc_render_tile then stops at the next ray (coherent, fixed) or
     * row (reference) and reports how far it got. Borrowed; must outlive the frame's tiles. */
    const atomic_int *cancel;
    /* Optional outputs (the caller's, may be NULL), width*height doubles, rows as rgba's:
     * RC_MODE_MIP / RC_MODE_MINIP write each pixel's extreme value into value, RC_MODE_AVERAGE
     * its mean, NaN where the ray meets none; RC_MODE_AVERAGE writes into path the length of
     * the path (world units) the mean is taken over, 0 where none. Sort-last rendering
     * combines these across parts (core/sortlast.h). */
    double *value;
    double *path;
    /* A part of a larger volume (rc_frame_init_part): rays are cut to part_lo..part_hi. */
    int part;
    double part_lo[3], part_hi[3];
} rc_frame;

/* Counters of one tile (or, summed, of one frame). */
typedef struct rc_stats {
    uint64_t rays;                                    /* pixels rendered */
    uint64_t rays_hit;                                /* rays that met the box */
    uint64_t early_terminated;                        /* rays stopped at min_transmittance */
    uint64_t cells_blank, cells_voxel, cells_complex; /* cells visited, by class */
    uint64_t bricks_skipped;                          /* blank bricks passed whole */
    uint64_t bricks_uniform;                          /* one-material bricks integrated whole */
    uint64_t bricks_complex;                          /* bricks walked cell by cell */
    uint64_t bricks_leaps;                            /* leaps over several blank bricks at once */
    uint64_t splits_computed;                         /* split points found from scratch */
    uint64_t splits_reused; /* split points found from a neighbour's seed */
    uint64_t samples;       /* fixed-step samples */
    uint64_t segments;      /* homogeneous segments integrated (exp evaluations) */
    uint64_t pieces;        /* varying pieces integrated by quadrature */
} rc_stats;

void rc_stats_add(rc_stats *acc, const rc_stats *s);

/* Builds a frame. `cp` is set up against the volume's box and the image size. Returns 0, or -1
 * with err filled (bad camera, bad options). The materials are copied. */
int rc_frame_init(rc_frame *f, const vol *v, const cam_params *cp, const mat_set *mats,
                  const rc_options *opt, int width, int height, char err[256]);
/* The same with the cell classes a caller keeps across frames (a cache per volume and set of
 * boundaries): cls must be cls_matches() for v and rc_traversal_model(mats, opt) and outlive
 * the frame; NULL builds the frame's own (what rc_frame_init does). */
int rc_frame_init_shared(rc_frame *f, const vol *v, const cam_params *cp, const mat_set *mats,
                         const rc_options *opt, int width, int height, cls_table *cls,
                         char err[256]);
void rc_frame_destroy(rc_frame *f);

/* A part of a larger volume, for sort-last rendering (core/sortlast.h, cohray-mpi): v holds
 * some of the whole volume's samples, and the frame is the whole volume's frame restricted to
 * the part's own box. The camera is set up for the whole (its extent and cp's placement, which
 * the caller takes from the whole volume); rays are cast in the whole's renderer space shifted
 * by `offset` and cut to [lo, hi] in v's renderer space. Samples of v outside [lo, hi] (ghosts)
 * only feed gradients and the cells they close. */
typedef struct rc_part {
    double whole_ext[3]; /* the whole volume's extent, (n-1)*s per axis */
    double offset[3];    /* where v's sample (0,0,0) sits in the whole's renderer space */
    double lo[3], hi[3]; /* the part's own box, in v's renderer space */
} rc_part;
/* Like rc_frame_init for a part. Only the coherent algorithm (fixed steps would restart at each
 * cut; the reference has its own traversal) and the modes that combine exactly across parts
 * (composite, MIP, MinIP, isosurface); -1 with err naming "algorithm" or "mode" otherwise. */
int rc_frame_init_part(rc_frame *f, const vol *v, const rc_part *part, const cam_params *cp,
                       const mat_set *mats, const rc_options *opt, int width, int height,
                       char err[256]);
/* The pixel of value v (MIP / MinIP: the extreme, NaN for none) in frame f, as the frame's own
 * rays colour theirs. Thread-safe (reads f). */
void rc_value_color(const rc_frame *f, double v, float out[4]);

/* 1 when a coherent frame of this mode reads cell classes. */
int rc_uses_classes(rc_mode mode);
/* The model whose cell classes a coherent frame reads: the optical model itself, or for the
 * isosurface the single boundary at iso. A cache of classes is keyed by it. */
void rc_traversal_model(const mat_set *mats, const rc_options *opt, mat_set *out);

typedef struct rc_scratch rc_scratch;
rc_scratch *rc_scratch_new(void);
void rc_scratch_free(rc_scratch *s);

/* Renders rows [y0, y1) into rgba (the whole frame's width*height*4 floats, linear). A pixel is
 * DESIGN.md "Pixels": RGB = accumulated colour + transmittance x background RGB, alpha =
 * 1 - transmittance x (1 - background alpha); over a transparent background the RGB is thus the
 * colour premultiplied by alpha. Writes only those rows. Adds its counters to *st. The tile's
 * coherence state starts empty in `s`, so the result depends only on the frame and [y0, y1).
 * Returns the rows rendered in full: y1 - y0 (after clamping to the frame), or fewer when
 * f->cancel was raised meanwhile (the rows after those, a partial one included, are then
 * unfinished; the counters cover the rays that were cast). */
int rc_render_tile(const rc_frame *f, int y0, int y1, float *rgba, rc_stats *st, rc_scratch *s);

/* The widest rc_simd level this CPU supports. */
rc_simd rc_simd_detect(void);

const char *rc_mode_name(rc_mode m);
int rc_mode_parse(const char *s, rc_mode *out); /* "composite", "mip", ...; 0 or -1 */

const char *rc_algorithm_name(rc_algorithm a);
int rc_algorithm_parse(const char *s, rc_algorithm *out);
const char *rc_split_name(rc_split s);
int rc_split_parse(const char *s, rc_split *out);

#endif
