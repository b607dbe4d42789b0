/* phantom.c - the procedural test volumes of phantom.h, generated in memory.
 *
 * The paper's two sphere scenes and the Marschner-Lobb signal, to an exact spec that the tests
 * and benchmarks re-derive independently: sample (i, j, k) of an n^3 phantom sits at the
 * normalized point u = (i, j, k) / (n - 1) in [0,1]^3, spacing 1. Sphere-scene shapes are
 * composited from occupancies that ramp linearly over 1.5 samples across each surface, so the
 * trilinear interpolant has smooth surfaces rather than staircases. The same inputs always give
 * the same bytes: the generator runs in one thread, in double, in a fixed order. */
#include "phantom.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PH_MIN_N     2
#define PH_MAX_N     1024
#define PH_DEFAULT_N 128
#define PH_PREFIX    "phantom:"

/* Width, in samples, of the occupancy ramp across a surface. */
#define PH_RAMP 1.5

typedef struct {
    double c[3], r, value;
} ph_sphere;

/* The cube [0.1, 0.9]^3 holds both sphere scenes. */
#define PH_CUBE_LO    0.1
#define PH_CUBE_HI    0.9
#define PH_CUBE_VALUE 60.0

static const ph_sphere tangent_spheres[2] = {
    {{0.3, 0.5, 0.5}, 0.2, 150.0},
    {{0.7, 0.5, 0.5}, 0.2, 220.0},
};
static const ph_sphere nested_spheres[2] = {
    {{0.5, 0.5, 0.5}, 0.35, 150.0},
    {{0.5, 0.5, 0.5}, 0.18, 220.0},
};

/* Marschner-Lobb parameters (Marschner & Lobb 1994, the usual choice). */
#define ML_FM    6.0
#define ML_ALPHA 0.25

static double clamp01(double x) {
    return x < 0.0 ? 0.0 : x > 1.0 ? 1.0 : x;
}

/* sd is a signed distance in normalized units; scale = (n - 1) / PH_RAMP turns it into ramp
 * widths, so occupancy is 1/2 exactly on the surface. */
static double occupancy(double sd, double scale) {
    return clamp01(0.5 - sd * scale);
}

/* Signed distance to an axis-aligned box from per-axis q = |p - centre| - half extent:
 * Euclidean outside, the (negative) distance to the nearest face inside. */
static double box_sd(double qx, double qy, double qz) {
    double ox = qx > 0 ? qx : 0, oy = qy > 0 ? qy : 0, oz = qz > 0 ? qz : 0;
    double m = qx > qy ? qx : qy;
    if (qz > m) m = qz;
    if (m <= 0) return m; /* inside: sqrt(0) + m, without the sqrt */
    return sqrt(ox * ox + oy * oy + oz * oz);
}

/* Occupancy of a sphere at squared distance d2 from its centre. More than a sample inside or
 * outside the surface the ramp is clamped anyway (it is only 1.5 samples wide), so the bounds
 * lo2 / hi2 skip the square root for most samples without changing any result. */
typedef struct {
    double lo2, hi2, r, scale;
} ph_ball;

static ph_ball ball_of(double r, int n) {
    double m = 1.0 / (n - 1);
    ph_ball b = {r > m ? (r - m) * (r - m) : -1.0, (r + m) * (r + m), r, (n - 1) / PH_RAMP};
    return b;
}

static double ball_occupancy(const ph_ball *b, double d2) {
    if (d2 <= b->lo2) return 1.0;
    if (d2 >= b->hi2) return 0.0;
    return occupancy(sqrt(d2) - b->r, b->scale);
}

/* The cube first, then each sphere over what is there (a "paint over" with the occupancy as
 * coverage), so a sphere's interior holds its own value exactly. */
static void fill_spheres(vol *v, int n, int k0, const ph_sphere sph[2]) {
    const double inv = 1.0 / (n - 1), scale = (n - 1) / PH_RAMP;
    const double half = 0.5 * (PH_CUBE_HI - PH_CUBE_LO), mid = 0.5 * (PH_CUBE_HI + PH_CUBE_LO);
    const ph_ball b0 = ball_of(sph[0].r, n), b1 = ball_of(sph[1].r, n);
    uint8_t *out = v->data;
    size_t idx = 0;
    for (int k = k0; k < k0 + v->nz; k++) {
        double z = k * inv, qz = fabs(z - mid) - half;
        double dz0 = z - sph[0].c[2], dz1 = z - sph[1].c[2];
        for (int j = 0; j < n; j++) {
            double y = j * inv, qy = fabs(y - mid) - half;
            double dy0 = y - sph[0].c[1], dy1 = y - sph[1].c[1];
            double yz0 = dy0 * dy0 + dz0 * dz0, yz1 = dy1 * dy1 + dz1 * dz1;
            for (int i = 0; i < n; i++, idx++) {
                double x = i * inv, qx = fabs(x - mid) - half;
                double dx0 = x - sph[0].c[0], dx1 = x - sph[1].c[0];
                double val = PH_CUBE_VALUE * occupancy(box_sd(qx, qy, qz), scale);
                val += (sph[0].value - val) * ball_occupancy(&b0, dx0 * dx0 + yz0);
                val += (sph[1].value - val) * ball_occupancy(&b1, dx1 * dx1 + yz1);
                out[idx] = (uint8_t)round(val);
            }
        }
    }
}

/* rho(x,y,z) = (1 - sin(pi z / 2) + alpha (1 + cos(2 pi fM cos(pi r / 2)))) / (2 (1 + alpha)),
 * r = sqrt(x^2 + y^2), over [-1,1]^3. The z term and the radial term are separable, so each is
 * computed once per slice / per column instead of per sample. */
static int fill_ml(vol *v, int n, int k0, char err[256]) {
    const double inv = 1.0 / (n - 1), norm = 1.0 / (2.0 * (1.0 + ML_ALPHA));
    double *radial = malloc((size_t)n * (size_t)n * sizeof *radial);
    if (!radial) {
        snprintf(err, 256, "out of memory for a %d^3 Marschner-Lobb phantom", n);
        return -1;
    }
    for (int j = 0; j < n; j++) {
        double y = 2.0 * j * inv - 1.0;
        for (int i = 0; i < n; i++) {
            double x = 2.0 * i * inv - 1.0, r = sqrt(x * x + y * y);
            radial[(size_t)j * n + i] =
                ML_ALPHA * (1.0 + cos(2.0 * M_PI * ML_FM * cos(M_PI * r / 2.0)));
        }
    }
    float *out = v->data;
    size_t plane = (size_t)n * (size_t)n;
    for (int k = k0; k < k0 + v->nz; k++) {
        double z = 2.0 * k * inv - 1.0, zt = 1.0 - sin(M_PI * z / 2.0);
        float *o = out + (size_t)(k - k0) * plane;
        for (size_t p = 0; p < plane; p++) o[p] = (float)((zt + radial[p]) * norm);
    }
    free(radial);
    return 0;
}

vol *ph_new(ph_kind kind, int n, char err[256]) {
    return ph_new_slab(kind, n, 0, n - 1, err);
}

vol *ph_new_slab(ph_kind kind, int n, int k0, int k1, char err[256]) {
    if (n < PH_MIN_N || n > PH_MAX_N) {
        snprintf(err, 256, "phantom size %d: need %d..%d samples per axis", n, PH_MIN_N, PH_MAX_N);
        return NULL;
    }
    if (kind != PH_TANGENT && kind != PH_NESTED && kind != PH_ML) {
        snprintf(err, 256, "unknown phantom kind %d", (int)kind);
        return NULL;
    }
    if (k0 < 0 || k1 > n - 1 || k1 - k0 < 1) {
        snprintf(err, 256, "phantom slab [%d, %d]: need 0 <= k0 < k1 <= %d", k0, k1, n - 1);
        return NULL;
    }
    vol *v = vol_new(n, n, k1 - k0 + 1, kind == PH_ML ? VOL_F32 : VOL_U8, 1.0, 1.0, 1.0, err);
    if (!v) return NULL;
    if (kind == PH_ML) {
        if (fill_ml(v, n, k0, err) != 0) {
            vol_free(v);
            return NULL;
        }
    } else {
        fill_spheres(v, n, k0, kind == PH_TANGENT ? tangent_spheres : nested_spheres);
    }
    if (vol_finish(v, err) != 0) {
        vol_free(v);
        return NULL;
    }
    return v;
}

static const struct {
    const char *name;
    ph_kind kind;
} ph_names[] = {{"tangent", PH_TANGENT}, {"nested", PH_NESTED}, {"ml", PH_ML}};

/* The size is plain decimal digits only: no sign, no spaces, no trailing junk, so that a spec
 * names one volume in exactly one way (it is also a cache key). */
int ph_parse(const char *s, ph_kind *kind, int *n, char err[256]) {
    const size_t plen = strlen(PH_PREFIX);
    if (!s || strncmp(s, PH_PREFIX, plen) != 0) return 0;
    const char *name = s + plen;
    size_t nlen = strcspn(name, ":");
    int found = -1;
    for (size_t i = 0; i < sizeof ph_names / sizeof ph_names[0]; i++)
        if (strlen(ph_names[i].name) == nlen && strncmp(ph_names[i].name, name, nlen) == 0)
            found = (int)i;
    if (found < 0) {
        snprintf(err, 256, "\"%.100s\": unknown phantom \"%.*s\" (want tangent, nested or ml)", s,
                 (int)(nlen > 60 ? 60 : nlen), name);
        return -1;
    }
    int size = PH_DEFAULT_N;
    if (name[nlen] == ':') {
        const char *d = name + nlen + 1;
        long val = 0;
        size_t nd = 0;
        for (; d[nd] >= '0' && d[nd] <= '9'; nd++)
            if (val <= PH_MAX_N) val = val * 10 + (d[nd] - '0'); /* stops growing past the cap */
        if (nd == 0 || d[nd] != '\0' || val < PH_MIN_N || val > PH_MAX_N) {
            snprintf(err, 256, "\"%.100s\": phantom size \"%.40s\" must be an integer %d..%d", s, d,
                     PH_MIN_N, PH_MAX_N);
            return -1;
        }
        size = (int)val;
    }
    *kind = ph_names[found].kind;
    *n = size;
    return 1;
}
