/* test_clip.c - Cyrus-Beck clipping (core/clip.h) against its contract and a brute-force check.
 *
 * Cases: plain hits and misses, grazing rays (an edge, a corner, a face touched at one point:
 * zero length, so 0 by contract), axis-parallel rays with zero direction components (inside and
 * outside the slab, and lying exactly in a face plane: the face belongs to the box), rays starting
 * inside (t0 = 0), boxes behind the origin, denormal direction components, and random rays whose
 * clipped interval is compared with a fine sampling of inside-ness along the ray. */
#include "../core/clip.h"
#include "check.h"

#include <float.h>
#include <stdint.h>

#define RNG_SEED 0x243F6A8885A308D3ull
#include "rng.h"

static const double LO[3] = {0, 0, 0}, HI[3] = {2, 3, 4};

/* Exact cases: every value below is a small binary fraction and every 1/dir and product is exact
 * (or, for 1/3 below, rounds back to the exact value), so the expected parameters hold to the
 * last bit: tolerance 0. */
static void test_exact_hits(void) {
    double t0 = -1, t1 = -1;
    /* Straight through along +x. */
    CHECK(clip_ray((double[]){-1, 1, 1}, (double[]){1, 0, 0}, LO, HI, &t0, &t1) == 1, "hit +x");
    CHECK(t0 == 1 && t1 == 3, "+x: [%g, %g], want [1, 3]", t0, t1);
    /* Along -z with a non-unit direction (clip_ray does not need unit directions). */
    CHECK(clip_ray((double[]){1, 1, 6}, (double[]){0, 0, -2}, LO, HI, &t0, &t1) == 1, "hit -z");
    CHECK(t0 == 1 && t1 == 3, "-z: [%g, %g], want [1, 3]", t0, t1);
    /* Diagonal: enters through x = 0 at t = 1 (y = 1, z = 1), leaves through x = 2 at t = 3
     * (y = 3: the exit is on the edge x = 2, y = 3). */
    CHECK(clip_ray((double[]){-1, 0, 0}, (double[]){1, 1, 1}, LO, HI, &t0, &t1) == 1, "diag");
    CHECK(t0 == 1 && t1 == 3, "diag: [%g, %g], want [1, 3]", t0, t1);
    /* The main diagonal of the box, through two corners. */
    CHECK(clip_ray((double[]){-2, -3, -4}, (double[]){2, 3, 4}, LO, HI, &t0, &t1) == 1,
          "corner to corner");
    CHECK(t0 == 1 && t1 == 2, "corner to corner: [%g, %g], want [1, 2]", t0, t1);
    /* Negative components on every axis. */
    CHECK(clip_ray((double[]){3, 4, 5}, (double[]){-1, -1, -1}, LO, HI, &t0, &t1) == 1,
          "all negative");
    CHECK(t0 == 1 && t1 == 3, "all negative: [%g, %g], want [1, 3]", t0, t1);
}

static void test_misses(void) {
    double t0 = 7, t1 = 7;
    CHECK(clip_ray((double[]){-1, 5, 1}, (double[]){1, 0, 0}, LO, HI, &t0, &t1) == 0,
          "passes above the box");
    CHECK(clip_ray((double[]){-1, -1, 1}, (double[]){1, -1, 0}, LO, HI, &t0, &t1) == 0,
          "moves away diagonally");
    /* Would enter the x slab after leaving the y slab. */
    CHECK(clip_ray((double[]){-5, 0, 1}, (double[]){1, 1, 0}, LO, HI, &t0, &t1) == 0,
          "slabs do not overlap");
    CHECK(t0 == 7 && t1 == 7, "a miss leaves t0, t1 alone");
}

/* Grazing: the ray meets the closed box in a single point. Contract: 0. */
static void test_grazing(void) {
    double t0, t1;
    /* Touches the edge x = 0, y = 0 at t = 1 and is outside on both sides. */
    CHECK(clip_ray((double[]){-1, 1, 2}, (double[]){1, -1, 0}, LO, HI, &t0, &t1) == 0,
          "edge graze");
    /* Touches the edge x = 2, y = 3 from outside. */
    CHECK(clip_ray((double[]){1, 4, 1}, (double[]){1, -1, 0}, LO, HI, &t0, &t1) == 0,
          "edge graze at the far edge");
    /* Touches the corner (0, 0, 4) only. */
    CHECK(clip_ray((double[]){-1, 1, 5}, (double[]){1, -1, -1}, LO, HI, &t0, &t1) == 0,
          "corner graze");
    /* Starts on a face and leaves at once: the piece inside has length 0. */
    CHECK(clip_ray((double[]){0, 1, 1}, (double[]){-1, 0, 0}, LO, HI, &t0, &t1) == 0,
          "starts on the face x = 0 moving out");
    CHECK(clip_ray((double[]){2, 1, 1}, (double[]){1, 0.5, 0}, LO, HI, &t0, &t1) == 0,
          "starts on the face x = 2 moving out");
    /* Starts on a corner moving out. */
    CHECK(clip_ray((double[]){2, 3, 4}, (double[]){1, 1, 1}, LO, HI, &t0, &t1) == 0,
          "starts on a corner moving out");
}

/* Zero direction components: the origin decides for all t. */
static void test_axis_parallel(void) {
    double t0, t1;
    CHECK(clip_ray((double[]){1, 1, -5}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 1,
          "inside both slabs");
    CHECK(t0 == 5 && t1 == 9, "z ray: [%g, %g], want [5, 9]", t0, t1);
    CHECK(clip_ray((double[]){5, 1, -5}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 0,
          "outside the x slab");
    CHECK(clip_ray((double[]){1, -0.5, -5}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 0,
          "outside the y slab");
    /* Lying exactly in a face plane: the face belongs to the box (clip.c), the piece has length
     * 4 > 0, so it is a hit. */
    CHECK(clip_ray((double[]){0, 1, -5}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 1,
          "in the face plane x = 0");
    CHECK(t0 == 5 && t1 == 9, "face x = 0: [%g, %g]", t0, t1);
    CHECK(clip_ray((double[]){2, 1, -5}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 1,
          "in the face plane x = 2");
    CHECK(clip_ray((double[]){1, 3, 10}, (double[]){0, 0, -1}, LO, HI, &t0, &t1) == 1,
          "in the face plane y = 3");
    CHECK(t0 == 6 && t1 == 10, "face y = 3: [%g, %g]", t0, t1);
    /* Along an edge (two zero components, both on a face). */
    CHECK(clip_ray((double[]){0, 3, -1}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 1,
          "along the edge x = 0, y = 3");
    CHECK(t0 == 1 && t1 == 5, "edge: [%g, %g]", t0, t1);
    /* A hair outside the face plane: a miss. */
    CHECK(clip_ray((double[]){nextafter(0, -1), 1, -5}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 0,
          "one ulp outside x = 0");
    CHECK(clip_ray((double[]){nextafter(2, 3), 1, -5}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 0,
          "one ulp outside x = 2");
    /* Negative zero is zero. */
    CHECK(clip_ray((double[]){1, 1, -5}, (double[]){-0.0, -0.0, 1}, LO, HI, &t0, &t1) == 1,
          "-0 components");
    CHECK(t0 == 5 && t1 == 9, "-0: [%g, %g]", t0, t1);
}

/* A ray starting inside gets t0 = 0 exactly; a box behind the origin is a miss. */
static void test_inside_and_behind(void) {
    double t0 = -1, t1 = -1;
    CHECK(clip_ray((double[]){1, 1, 1}, (double[]){1, 0, 0}, LO, HI, &t0, &t1) == 1, "inside");
    CHECK(t0 == 0 && t1 == 1, "inside: [%g, %g], want [0, 1]", t0, t1);
    CHECK(clip_ray((double[]){1, 1, 1}, (double[]){0, 0, -0.5}, LO, HI, &t0, &t1) == 1,
          "inside, -z");
    CHECK(t0 == 0 && t1 == 2, "inside -z: [%g, %g], want [0, 2]", t0, t1);
    /* Starting on a face moving in: t0 = 0. */
    CHECK(clip_ray((double[]){0, 1, 1}, (double[]){1, 0, 0}, LO, HI, &t0, &t1) == 1,
          "on the face moving in");
    CHECK(t0 == 0 && t1 == 2, "face in: [%g, %g]", t0, t1);
    CHECK(clip_ray((double[]){5, 1, 1}, (double[]){1, 0, 0}, LO, HI, &t0, &t1) == 0,
          "box behind, +x");
    CHECK(clip_ray((double[]){-3, -3, -3}, (double[]){-1, -1, -1}, LO, HI, &t0, &t1) == 0,
          "box behind, diagonal");
    CHECK(clip_ray((double[]){1, 1, 9}, (double[]){0, 0, 1}, LO, HI, &t0, &t1) == 0,
          "box behind, axis-parallel");
}

/* Denormal and tiny nonzero components: 1/dir overflows to infinity. Inside the slab the ray is a
 * hit with finite, ordered parameters; outside it (by a normal amount) a miss. */
static void test_tiny_components(void) {
    double t0 = NAN, t1 = NAN;
    double tiny[] = {DBL_TRUE_MIN, -DBL_TRUE_MIN, 1e-300, -1e-300, DBL_MIN, 1e-160};
    for (int i = 0; i < 6; i++) {
        double d = tiny[i];
        int h = clip_ray((double[]){-1, 1, 1}, (double[]){1, d, 0}, LO, HI, &t0, &t1);
        CHECK(h == 1 && t0 == 1 && t1 == 3, "tiny y component %g inside the slab: %d [%g, %g]", d,
              h, t0, t1);
        h = clip_ray((double[]){-1, -1, 1}, (double[]){1, d, 0}, LO, HI, &t0, &t1);
        CHECK(h == 0, "tiny y component %g outside the slab: %d", d, h);
        /* In the face plane y = 0 (0 * inf is NaN inside clip_ray): whatever the answer, a hit
         * must come with ordered, finite parameters. */
        h = clip_ray((double[]){-1, 0, 1}, (double[]){1, d, 0}, LO, HI, &t0, &t1);
        CHECK(!h || (isfinite(t0) && isfinite(t1) && t0 <= t1), "tiny %g in the face: [%g, %g]", d,
              t0, t1);
    }
}

/* Brute force: sample org + t dir at N + 1 equal steps over [0, Tmax] (Tmax beyond the farthest
 * corner) and test inside-ness of the closed box.
 *
 * Tolerance: the true entry lies between the last outside sample and the first inside one, so
 * |t0 - first inside sample| <= h (h = Tmax / N), likewise for t1; the inside test of a sample can
 * only be wrong within rounding of the boundary (~1e-15 relative), covered by a 1e-9 * h slack.
 * A piece shorter than h may fall between samples: then clip_ray may hit while no sample is
 * inside, but only with t1 - t0 <= h. On top of the sampling, the exact endpoints are checked
 * directly: the points at t0 and t1 are in the box within 1e-12 of its size, on a face unless
 * t0 = 0 (starting inside), and the midpoint is inside. */
static int inside(const double p[3], const double lo[3], const double hi[3], double eps) {
    for (int k = 0; k < 3; k++)
        if (p[k] < lo[k] - eps || p[k] > hi[k] + eps) return 0;
    return 1;
}
static int on_face(const double p[3], const double lo[3], const double hi[3], double eps) {
    for (int k = 0; k < 3; k++)
        if (fabs(p[k] - lo[k]) <= eps || fabs(p[k] - hi[k]) <= eps) return 1;
    return 0;
}

static void test_random_brute(void) {
    const int N = 20000, RAYS = 3000;
    int hits = 0, brute_hits = 0, inside_starts = 0, bad = 0;
    for (int r = 0; r < RAYS; r++) {
        double lo[3], hi[3], org[3], dir[3], size = 0;
        for (int k = 0; k < 3; k++) {
            lo[k] = urange(-5, 5);
            hi[k] = lo[k] + urange(0.1, 6);
            size = fmax(size, hi[k] - lo[k]);
        }
        for (int k = 0; k < 3; k++) {
            double c = 0.5 * (lo[k] + hi[k]);
            org[k] = c + urange(-2, 2) * size;
            if (r % 4 == 1) org[k] = urange(lo[k], hi[k]); /* every 4th ray starts inside */
        }
        /* Aim at a random point near the box so that most rays are hits or near misses. */
        double n2 = 0;
        for (int k = 0; k < 3; k++) {
            double target = urange(lo[k] - 0.3 * size, hi[k] + 0.3 * size);
            dir[k] = target - org[k];
        }
        /* Every 5th ray: a zero component (an axis-parallel slab test). */
        if (r % 5 == 0) dir[r / 5 % 3] = 0;
        if (r % 7 == 0) dir[r / 7 % 3] = -dir[r / 7 % 3]; /* some point away */
        for (int k = 0; k < 3; k++) n2 += dir[k] * dir[k];
        if (n2 == 0) continue;
        for (int k = 0; k < 3; k++) dir[k] /= sqrt(n2);
        /* Farthest corner distance bounds where the ray can still be inside. */
        double far = 0;
        for (int k = 0; k < 3; k++) {
            double d = fmax(fabs(org[k] - lo[k]), fabs(org[k] - hi[k]));
            far += d * d;
        }
        double Tmax = sqrt(far) * 1.01, h = Tmax / N;
        double first = -1, last = -1;
        for (int i = 0; i <= N; i++) {
            double t = Tmax * i / N, p[3];
            for (int k = 0; k < 3; k++) p[k] = org[k] + t * dir[k];
            if (inside(p, lo, hi, 0)) {
                if (first < 0) first = t;
                last = t;
            }
        }
        double t0 = NAN, t1 = NAN;
        int hit = clip_ray(org, dir, lo, hi, &t0, &t1);
        hits += hit;
        brute_hits += first >= 0;
        double slack = h * (1 + 1e-9);
        if (first >= 0) {
            CHECK(hit, "ray %d: samples inside from %g to %g but clip_ray misses", r, first, last);
            if (!hit) {
                bad++;
                continue;
            }
            if (fabs(t0 - first) > slack || fabs(t1 - last) > slack) bad++;
            CHECK(fabs(t0 - first) <= slack, "ray %d: t0 %.17g vs first inside sample %.17g (h %g)",
                  r, t0, first, h);
            CHECK(fabs(t1 - last) <= slack, "ray %d: t1 %.17g vs last inside sample %.17g (h %g)",
                  r, t1, last, h);
        } else if (hit) {
            CHECK(t1 - t0 <= slack, "ray %d: clip_ray hits [%g, %g] but no sample is inside", r, t0,
                  t1);
        }
        if (hit) {
            double eps = 1e-12 * (size + fabs(org[0]) + fabs(org[1]) + fabs(org[2]));
            double p0[3], p1[3], pm[3];
            for (int k = 0; k < 3; k++) {
                p0[k] = org[k] + t0 * dir[k];
                p1[k] = org[k] + t1 * dir[k];
                pm[k] = org[k] + 0.5 * (t0 + t1) * dir[k];
            }
            CHECK(t0 >= 0 && t0 < t1, "ray %d: ordered [%g, %g]", r, t0, t1);
            CHECK(inside(p0, lo, hi, eps) && inside(p1, lo, hi, eps) && inside(pm, lo, hi, eps),
                  "ray %d: entry, exit and midpoint in the box", r);
            CHECK(on_face(p1, lo, hi, eps), "ray %d: exit on a face", r);
            if (t0 > 0)
                CHECK(on_face(p0, lo, hi, eps), "ray %d: entry on a face", r);
            else {
                inside_starts++;
                CHECK(inside(org, lo, hi, 0), "ray %d: t0 = 0 only from inside", r);
            }
        }
    }
    /* The generator must have produced a useful mix, or the comparison proves little. */
    CHECK(brute_hits > RAYS / 3 && hits - brute_hits < RAYS / 100, "mix: %d hits, %d brute hits",
          hits, brute_hits);
    CHECK(inside_starts > RAYS / 8, "rays starting inside: %d", inside_starts);
    CHECK(bad == 0, "%d rays disagree with the brute force", bad);
}

int main(void) {
    test_exact_hits();
    test_misses();
    test_grazing();
    test_axis_parallel();
    test_inside_and_behind();
    test_tiny_components();
    test_random_brute();
    return CHECK_DONE();
}
