/* test_walk.c - the incremental plane-family walker (core/walk.h) against a brute force.
 *
 * The walker is driven exactly as core/render.c drives it: clip_ray() gives [t0, t1];
 * walk_ray_set(); walk_begin() at t0 over units [lo, hi]; then walk_axis()/walk_next(), each visit
 * ending at min(tn[axis], t1), stopping when that reaches t1 or the walk leaves the range. Three
 * uses are checked: the cell walk over the whole grid (scale 1, lo = 0, hi = n - 2), the brick walk
 * (scale VOL_BRICK), and the two-level walk (bricks, then the cells of each brick between the
 * brick's entry and exit, walk_begin restricted to the brick: how coherent_ray + walk_cells use
 * the walker).
 *
 * The brute force shares nothing with the walker: every plane crossing t = (m s - o) / d of every
 * axis inside (t0, t1) is listed directly in world units, sorted, and the unit of each interval is
 * floor() of the world point at its midpoint, clamped into the grid. Intervals shorter than 1e-9
 * are ignored on both sides (a ray through an edge or a corner has zero-length visits, whose
 * order is arbitrary). The cells must match exactly, in order.
 *
 * The one convention both sides share: a direction component with |d / s| < WALK_TINY is zero
 * (walk.h: the walker treats it so by contract), and a point exactly on a plane of an axis along
 * which the ray does not move belongs to the unit above it (floor), clamped into the grid. */
#include "../core/camera.h"
#include "../core/clip.h"
#include "../core/volume.h"
#include "../core/walk.h"
#include "check.h"

#include <float.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define RNG_SEED 0x13198A2E03707344ull
#include "rng.h"

#define MAXV   8192
#define SLIVER 1e-9

typedef struct visit {
    int c[3];
    double ta, tb;
} visit;

/* ---- the walker, as render.c uses it ---- */

/* Appends the walker's visits of positive length over [t0, t1]; returns the count, or -1 when
 * the walk does not end within a generous bound (it must: every step moves one unit). */
static int walk_list(const walk_ray *r, double t0, double t1, double scale, const int lo[3],
                     const int hi[3], visit *out, int max) {
    walk w;
    walk_begin(&w, r, t0, scale, lo, hi);
    int n = 0, steps = 0;
    for (;;) {
        int ax = walk_axis(&w);
        double te = w.tn[ax] < t1 ? w.tn[ax] : t1;
        if (te > w.t) {
            if (n == max) return -1;
            out[n++] = (visit){{w.c[0], w.c[1], w.c[2]}, w.t, te};
        }
        if (te >= t1 || !walk_next(&w, ax)) break;
        if (++steps > 100000) return -1;
    }
    return n;
}

static int units(int cells, double scale) {
    return (int)ceil(cells / scale);
}

/* Bricks, then the cells of each brick from the brick's entry to its exit (render.c). */
static int walk_two_level(const walk_ray *r, double t0, double t1, const int ncell[3], visit *out,
                          int max) {
    int blo[3] = {0, 0, 0}, bhi[3];
    for (int k = 0; k < 3; k++) bhi[k] = units(ncell[k], VOL_BRICK) - 1;
    walk w;
    walk_begin(&w, r, t0, VOL_BRICK, blo, bhi);
    int n = 0, steps = 0;
    for (;;) {
        int ax = walk_axis(&w);
        double te = w.tn[ax] < t1 ? w.tn[ax] : t1;
        if (te > w.t) {
            int lo[3], hi[3];
            for (int k = 0; k < 3; k++) {
                lo[k] = w.c[k] * VOL_BRICK;
                hi[k] = lo[k] + VOL_BRICK < ncell[k] ? lo[k] + VOL_BRICK - 1 : ncell[k] - 1;
            }
            int m = walk_list(r, w.t, te, 1.0, lo, hi, out + n, max - n);
            if (m < 0) return -1;
            n += m;
        }
        if (te >= t1 || !walk_next(&w, ax)) break;
        if (++steps > 100000) return -1;
    }
    return n;
}

/* ---- the brute force ---- */

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Units of `scale` cells each, nunits per axis. dir is the flushed direction. */
static int brute_list(const double org[3], const double dir[3], const double sp[3], double scale,
                      const int nunits[3], double t0, double t1, visit *out, int max,
                      int crossed[3]) {
    static double ts[3 * 4096 + 2];
    int nt = 0;
    ts[nt++] = t0;
    for (int k = 0; k < 3; k++) {
        crossed[k] = 0;
        if (dir[k] == 0) continue;
        for (int m = 0; m <= nunits[k]; m++) {
            double t = (m * scale * sp[k] - org[k]) / dir[k];
            if (t > t0 && t < t1) ts[nt++] = t, crossed[k] = 1;
        }
    }
    ts[nt++] = t1;
    qsort(ts + 1, (size_t)nt - 2, sizeof(double), cmp_double);
    int n = 0;
    for (int i = 0; i + 1 < nt; i++) {
        double a = ts[i], b = ts[i + 1];
        if (!(b - a >= SLIVER)) continue;
        double tm = 0.5 * (a + b);
        visit v = {{0, 0, 0}, a, b};
        for (int k = 0; k < 3; k++) {
            double p = (org[k] + tm * dir[k]) / sp[k] / scale;
            double f = floor(p);
            v.c[k] = f < 0 ? 0 : f > nunits[k] - 1 ? nunits[k] - 1 : (int)f;
        }
        if (n == max) return -1;
        out[n++] = v;
    }
    return n;
}

static int keep_long(visit *v, int n) {
    int m = 0;
    for (int i = 0; i < n; i++)
        if (v[i].tb - v[i].ta >= SLIVER) v[m++] = v[i];
    return m;
}

/* ---- comparison ---- */

static visit WV[MAXV], BV[MAXV];

typedef struct stats {
    int rays, hits, mismatched, visits;
    double worst_dt;
} stats;

/* Rounding bound on the crossing parameters of axis k (walk: m*scale*inv + phase plus up to n
 * increments; brute: one subtraction and one division): a few ulps of the largest magnitude
 * involved, |p0 inv| + (units) |inv|, taken generously as 1e-13 of it. Added to the slivers a
 * dropped visit can leave (at most two adjacent at a corner: 2e-9, plus one for the rounding at
 * the 1e-9 threshold). */
static double tolerance(const walk_ray *r, const int crossed[3], const int ncell[3], double t1) {
    double big = 1 + fabs(t1);
    for (int k = 0; k < 3; k++)
        if (crossed[k] && r->inv[k] != 0)
            big = fmax(big, fabs(r->p0[k] * r->inv[k]) + (ncell[k] + 1) * fabs(r->inv[k]));
    return 3 * SLIVER + 1e-13 * big;
}

static int compare(const char *what, int id, const visit *w, int nw, const visit *b, int nb,
                   double tol, stats *st) {
    int ok = nw == nb;
    for (int i = 0; ok && i < nw; i++) {
        if (memcmp(w[i].c, b[i].c, sizeof w[i].c) != 0) ok = 0;
        double d = fmax(fabs(w[i].ta - b[i].ta), fabs(w[i].tb - b[i].tb));
        if (d > tol) ok = 0;
        if (d > st->worst_dt) st->worst_dt = d;
    }
    if (!ok) {
        st->mismatched++;
        if (st->mismatched <= 5) {
            fprintf(stderr, "%s ray %d: walker %d visits, brute force %d (tol %g)\n", what, id, nw,
                    nb, tol);
            for (int i = 0; i < nw || i < nb; i++) {
                if (i < nw)
                    fprintf(stderr, "  W (%d %d %d) [%.17g, %.17g]", w[i].c[0], w[i].c[1],
                            w[i].c[2], w[i].ta, w[i].tb);
                else
                    fprintf(stderr, "  W -");
                if (i < nb)
                    fprintf(stderr, "   B (%d %d %d) [%.17g, %.17g]\n", b[i].c[0], b[i].c[1],
                            b[i].c[2], b[i].ta, b[i].tb);
                else
                    fprintf(stderr, "   B -\n");
            }
        }
    }
    st->visits += nw;
    return ok;
}

/* ---- ray generation ---- */

typedef struct scene {
    int n[3];     /* samples */
    int ncell[3]; /* cells */
    double sp[3];
    double ext[3];
} scene;

static const double EXACT_SPACING[] = {0.5, 0.75, 1, 1.25, 2, 0.375};

static void make_scene(scene *s, int maxn, int exact) {
    for (int k = 0; k < 3; k++) {
        s->n[k] = irange(2, maxn);
        s->ncell[k] = s->n[k] - 1;
        s->sp[k] = exact ? EXACT_SPACING[irange(0, 5)] : urange(0.3, 2.0);
        s->ext[k] = s->ncell[k] * s->sp[k];
    }
}

/* A random ray of one of several kinds. Sets org, dir (as given to clip and walk_ray_set). */
static void make_ray(const scene *s, int kind, double org[3], double dir[3]) {
    double size = fmax(s->ext[0], fmax(s->ext[1], s->ext[2]));
    for (int k = 0; k < 3; k++) {
        if (kind % 3 == 0)
            org[k] = urange(0, s->ext[k]); /* inside */
        else
            org[k] = urange(-1.5 * size, s->ext[k] + 1.5 * size); /* mostly outside */
    }
    /* Aim at a point in or near the box. */
    double n2 = 0;
    for (int k = 0; k < 3; k++) {
        dir[k] = urange(-0.1 * size, s->ext[k] + 0.1 * size) - org[k];
        n2 += dir[k] * dir[k];
    }
    if (n2 == 0) dir[0] = 1, n2 = 1;
    for (int k = 0; k < 3; k++) dir[k] /= sqrt(n2);
    switch (kind % 7) {
    case 1: /* one zero component */
        dir[irange(0, 2)] = 0;
        break;
    case 2: /* two zero components: axis-aligned */
    {
        int a = irange(0, 2);
        for (int k = 0; k < 3; k++)
            if (k != a) dir[k] = 0;
        dir[a] = dir[a] >= 0 ? 1 : -1;
        break;
    }
    case 3: /* tiny components, both above and below WALK_TINY per grid unit */
    {
        static const double tiny[] = {1e-5, 1e-7, 1e-9, 1e-11, 5e-13, 1e-14, DBL_TRUE_MIN};
        int a = irange(0, 2);
        dir[a] = (rng_u64() & 1 ? 1 : -1) * tiny[irange(0, 6)];
        break;
    }
    default:
        break;
    }
    if (dir[0] == 0 && dir[1] == 0 && dir[2] == 0) dir[0] = 1;
}

/* The ray exactly on cell planes: origin on integer grid coordinates in the axes the ray does not
 * move along (exact spacings make m*s exact), direction axis-aligned or diagonal in a grid plane
 * (through edges, where crossings of two axes coincide). */
static void make_plane_ray(const scene *s, int kind, double org[3], double dir[3]) {
    for (int k = 0; k < 3; k++) {
        org[k] = irange(0, s->ncell[k]) * s->sp[k];
        dir[k] = 0;
    }
    int a = irange(0, 2), b = (a + 1 + irange(0, 1)) % 3;
    /* Along axis a, start outside or inside. */
    if (kind & 1) org[a] = (irange(0, 1) ? -1.5 : 1.5 + s->ncell[a]) * s->sp[a];
    dir[a] = org[a] > 0.5 * s->ext[a] ? -1 : 1;
    if (kind & 2) {
        /* Diagonal in the a-b plane: moves one grid unit of a per grid unit of b, so it passes
         * through edges (both crossings at the same t, up to rounding). */
        dir[a] *= s->sp[a];
        dir[b] = (irange(0, 1) ? 1 : -1) * s->sp[b];
    }
    if (kind & 4) dir[a] = -dir[a]; /* sometimes away from the middle: often a miss */
}

static void flush_dir(const double dir[3], const double sp[3], double out[3]) {
    for (int k = 0; k < 3; k++) out[k] = fabs(dir[k] / sp[k]) < WALK_TINY ? 0 : dir[k];
}

/* Runs all three walks on one ray. */
static void check_ray(const scene *s, const double org[3], const double dir[3], int id,
                      stats *cell_st, stats *brick_st, stats *two_st) {
    double lo[3] = {0, 0, 0}, t0, t1, fd[3];
    cell_st->rays++;
    if (!clip_ray(org, dir, lo, s->ext, &t0, &t1)) return;
    cell_st->hits++;
    walk_ray r;
    walk_ray_set(&r, org, dir, s->sp);
    flush_dir(dir, s->sp, fd);
    int crossed[3];

    /* Cells over the whole grid. */
    int clo[3] = {0, 0, 0}, chi[3] = {s->ncell[0] - 1, s->ncell[1] - 1, s->ncell[2] - 1};
    int nw = walk_list(&r, t0, t1, 1.0, clo, chi, WV, MAXV);
    CHECK(nw >= 0, "cell walk %d did not end", id);
    if (nw < 0) return;
    nw = keep_long(WV, nw);
    int nb = brute_list(org, fd, s->sp, 1.0, s->ncell, t0, t1, BV, MAXV, crossed);
    compare("cell", id, WV, nw, BV, nb, tolerance(&r, crossed, s->ncell, t1), cell_st);

    /* The two-level walk must give the same cells. */
    int n2 = walk_two_level(&r, t0, t1, s->ncell, WV, MAXV);
    CHECK(n2 >= 0, "two-level walk %d did not end", id);
    if (n2 >= 0) {
        n2 = keep_long(WV, n2);
        compare("two-level", id, WV, n2, BV, nb, tolerance(&r, crossed, s->ncell, t1), two_st);
    }

    /* Bricks. */
    int nbu[3], bhi[3];
    for (int k = 0; k < 3; k++) nbu[k] = units(s->ncell[k], VOL_BRICK), bhi[k] = nbu[k] - 1;
    nw = walk_list(&r, t0, t1, VOL_BRICK, clo, bhi, WV, MAXV);
    CHECK(nw >= 0, "brick walk %d did not end", id);
    if (nw < 0) return;
    nw = keep_long(WV, nw);
    nb = brute_list(org, fd, s->sp, VOL_BRICK, nbu, t0, t1, BV, MAXV, crossed);
    compare("brick", id, WV, nw, BV, nb, tolerance(&r, crossed, s->ncell, t1), brick_st);
}

static void report(const char *what, const stats *st) {
    CHECK(st->mismatched == 0, "%s walk: %d of %d hit rays differ from the brute force", what,
          st->mismatched, st->hits);
    printf("  %-9s %7d visits, worst |dt| %.3g\n", what, st->visits, st->worst_dt);
}

/* Random rays over random small grids (cells: sizes 2..12 samples; bricks: up to 5 bricks). */
static void test_random(void) {
    stats cs = {0}, bs = {0}, ts = {0};
    int id = 0;
    for (int g = 0; g < 2000; g++) {
        scene s;
        make_scene(&s, g % 2 ? 12 : 5 * VOL_BRICK + 3, g % 3 == 0);
        for (int i = 0; i < 60; i++, id++) {
            double org[3], dir[3];
            make_ray(&s, i, org, dir);
            check_ray(&s, org, dir, id, &cs, &bs, &ts);
        }
    }
    printf("  random: %d rays, %d hits\n", cs.rays, cs.hits);
    report("cells", &cs);
    report("two-level", &ts);
    report("bricks", &bs);
    CHECK(cs.hits > cs.rays / 2, "enough hits: %d of %d", cs.hits, cs.rays);
}

/* Rays exactly on cell planes and through edges. */
static void test_on_planes(void) {
    stats cs = {0}, bs = {0}, ts = {0};
    int id = 0;
    for (int g = 0; g < 1000; g++) {
        scene s;
        make_scene(&s, g % 2 ? 9 : 3 * VOL_BRICK + 2, 1);
        for (int i = 0; i < 40; i++, id++) {
            double org[3], dir[3];
            make_plane_ray(&s, i, org, dir);
            check_ray(&s, org, dir, id, &cs, &bs, &ts);
        }
    }
    printf("  on planes: %d rays, %d hits\n", cs.rays, cs.hits);
    report("cells/pl", &cs);
    report("two-lv/pl", &ts);
    report("bricks/pl", &bs);
    CHECK(cs.hits > cs.rays / 3, "enough plane hits: %d of %d", cs.hits, cs.rays);
}

/* Hand-made cases with known answers. Grid 4x4x4 samples (3 cells per axis), spacing 1. */
static void test_known(void) {
    scene s = {{4, 4, 4}, {3, 3, 3}, {1, 1, 1}, {3, 3, 3}};
    double lo[3] = {0, 0, 0}, t0, t1;
    int clo[3] = {0, 0, 0}, chi[3] = {2, 2, 2};
    walk_ray r;
    /* Along +x on the plane y = 1 and the plane z = 2: cells (0..2, 1, 2). */
    double o1[3] = {-1, 1, 2}, d1[3] = {1, 0, 0};
    CHECK(clip_ray(o1, d1, lo, s.ext, &t0, &t1) && t0 == 1 && t1 == 4, "known 1 clip");
    walk_ray_set(&r, o1, d1, s.sp);
    int n = keep_long(WV, walk_list(&r, t0, t1, 1, clo, chi, WV, MAXV));
    CHECK(n == 3, "known 1: %d visits", n);
    for (int i = 0; i < n && i < 3; i++)
        CHECK(WV[i].c[0] == i && WV[i].c[1] == 1 && WV[i].c[2] == 2 && WV[i].ta == 1 + i &&
                  WV[i].tb == 2 + i,
              "known 1 visit %d: (%d %d %d) [%g, %g]", i, WV[i].c[0], WV[i].c[1], WV[i].c[2],
              WV[i].ta, WV[i].tb);
    /* Along -x, starting inside exactly on the plane x = 2: the first cell is x = 1. */
    double o2[3] = {2, 0.5, 0.5}, d2[3] = {-1, 0, 0};
    CHECK(clip_ray(o2, d2, lo, s.ext, &t0, &t1) && t0 == 0 && t1 == 2, "known 2 clip");
    walk_ray_set(&r, o2, d2, s.sp);
    n = keep_long(WV, walk_list(&r, t0, t1, 1, clo, chi, WV, MAXV));
    CHECK(n == 2 && WV[0].c[0] == 1 && WV[1].c[0] == 0, "known 2: %d visits, first x %d", n,
          n ? WV[0].c[0] : -1);
    /* Along the top face y = 3 (clamped into the last cell row), moving -z. */
    double o3[3] = {0.5, 3, 5}, d3[3] = {0, 0, -1};
    CHECK(clip_ray(o3, d3, lo, s.ext, &t0, &t1) && t0 == 2 && t1 == 5, "known 3 clip");
    walk_ray_set(&r, o3, d3, s.sp);
    n = keep_long(WV, walk_list(&r, t0, t1, 1, clo, chi, WV, MAXV));
    CHECK(n == 3 && WV[0].c[1] == 2 && WV[0].c[2] == 2 && WV[2].c[2] == 0,
          "known 3: %d visits, first (%d %d %d)", n, WV[0].c[0], WV[0].c[1], WV[0].c[2]);
    /* Through the grid diagonal: crosses all three planes at once at t = 1, 2 (corners), so
     * every long visit is (i, i, i). */
    double o4[3] = {0, 0, 0}, d4[3] = {1, 1, 1};
    CHECK(clip_ray(o4, d4, lo, s.ext, &t0, &t1) && t0 == 0 && t1 == 3, "known 4 clip");
    walk_ray_set(&r, o4, d4, s.sp);
    n = keep_long(WV, walk_list(&r, t0, t1, 1, clo, chi, WV, MAXV));
    CHECK(n == 3, "known 4: %d long visits", n);
    for (int i = 0; i < n && i < 3; i++)
        CHECK(WV[i].c[0] == i && WV[i].c[1] == i && WV[i].c[2] == i, "known 4 visit %d", i);
}

int main(void) {
    test_known();
    test_random();
    test_on_planes();
    return CHECK_DONE();
}
