/* test_classes.c - the cell classes (core/classes.c) and the tables frames share (cls_set).
 *
 * Classes: every brick's and every cell's class equals one computed here from its corners by
 * brute force; the Chebyshev distances (to the nearest brick of another kind) equal a
 * brute-force search over the brick grid; the
 * occupied box holds every brick that is not blank; the edge list holds exactly the bricks that
 * are not blank and touch a blank one or the border. Sharing: images rendered with a shared
 * table (cold, then warm) are bit-identical to images with the frame's own table; a table is
 * only reused for the same volume and the same boundaries and material slots (a colour or
 * extinction change reuses it, a moved boundary or another volume does not); two threads
 * rendering the same volume with different material sets at once both get the single-thread
 * images (make tsan runs this under ThreadSanitizer); the set drops unused tables beyond what
 * it keeps and counts its bytes. */
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "../core/classes.h"
#include "../core/phantom.h"
#include "../core/render.h"
#include "check.h"

#define RNG_SEED 0x5eed1234abcdull
#include "rng.h"

/* Blobs of varying size in empty space, so bricks are blank, uniform and mixed, and blank runs
 * of every length lie between them. */
static vol *blobs(vol_type t, int nx, int ny, int nz) {
    char err[256];
    vol *v = vol_new(nx, ny, nz, t, 1, 1.25, 0.8, err);
    if (!v) return NULL;
    double cx[6], cy[6], cz[6], r[6];
    for (int b = 0; b < 6; b++) {
        cx[b] = urange(0, nx), cy[b] = urange(0, ny), cz[b] = urange(0, nz);
        r[b] = urange(2, nx / 4.0);
    }
    size_t idx = 0;
    for (int k = 0; k < nz; k++)
        for (int j = 0; j < ny; j++)
            for (int i = 0; i < nx; i++, idx++) {
                double x = 0;
                for (int b = 0; b < 6; b++) {
                    double dx = i - cx[b], dy = j - cy[b], dz = k - cz[b];
                    double d = sqrt(dx * dx + dy * dy + dz * dz) / r[b];
                    if (d < 1) x += 200 * (1 - d);
                }
                x += urange(0, 6); /* noise near zero stays blank under the materials below */
                vol_set(v, idx, x > 250 ? 250 : x);
            }
    if (vol_finish(v, err) != 0) {
        vol_free(v);
        return NULL;
    }
    return v;
}

static void mats(mat_set *ms, double b0, double b1, double b2, float red) {
    char err[256];
    mat m[2] = {{b0, b1, {red, 0.5f, 0.3f}, 0.05}, {b1, b2, {1, 1, 0.9f}, 0.2}};
    if (mat_set_init(ms, m, 2, err)) fprintf(stderr, "mats: %s\n", err);
}

static int slot_of(const mat_set *ms, float v) {
    return mat_slot(ms, v);
}

/* ---- the table itself, against brute force ---- */

static void check_table(const vol *v, const mat_set *ms) {
    char err[256];
    cls_table *c = cls_new(v, ms, err);
    CHECK(c != NULL, "cls_new: %s", err);
    if (!c) return;
    int bad_brick = 0, bad_cell = 0, bad_dist = 0, bad_box = 0, bad_edge = 0, mixed = 0;
    size_t nedge = 0;
    unsigned char tmp[CLS_CELLS];
    int ncell[3] = {v->nx - 1, v->ny - 1, v->nz - 1};
    for (int bk = 0; bk < c->bz; bk++)
        for (int bj = 0; bj < c->by; bj++)
            for (int bi = 0; bi < c->bx; bi++) {
                size_t b = ((size_t)bk * c->by + bj) * c->bx + bi;
                /* The brick's class from its cells' corners. */
                float mn = INFINITY, mx = -INFINITY;
                for (int k = bk * 4; k <= bk * 4 + 4 && k < v->nz; k++)
                    for (int j = bj * 4; j <= bj * 4 + 4 && j < v->ny; j++)
                        for (int i = bi * 4; i <= bi * 4 + 4 && i < v->nx; i++) {
                            float s = vol_at(v, vol_index(v, i, j, k));
                            mn = s < mn ? s : mn;
                            mx = s > mx ? s : mx;
                        }
                int s0 = slot_of(ms, mn), s1 = slot_of(ms, mx);
                int want = s0 == s1 ? s0 : CLS_MIXED;
                if (c->brick[b] != want) bad_brick++;
                int blank = want != CLS_MIXED && ms->slot_mat[want] < 0;
                /* Distance: the nearest brick of another kind (material, blank, mixed), by
                 * brute force; 0 for a mixed brick. */
                int kind = want == CLS_MIXED ? -2 : ms->slot_mat[want]; /* -1: blank */
                int best = want == CLS_MIXED ? 0 : 255;
                for (int k = 0; best && k < c->bz; k++)
                    for (int j = 0; j < c->by; j++)
                        for (int i = 0; i < c->bx; i++) {
                            size_t o = ((size_t)k * c->by + j) * c->bx + i;
                            int oc = c->brick[o];
                            int ok = oc == CLS_MIXED ? -2 : ms->slot_mat[oc];
                            if (ok == kind) continue;
                            int d = abs(i - bi);
                            d = abs(j - bj) > d ? abs(j - bj) : d;
                            d = abs(k - bk) > d ? abs(k - bk) : d;
                            if (d < best) best = d;
                        }
                if (c->dist[b] != best) bad_dist++;
                /* The occupied box holds every brick that is not blank. */
                if (!blank) {
                    int bc[3] = {bi, bj, bk};
                    double sp[3] = {v->sx, v->sy, v->sz};
                    for (int a = 0; a < 3; a++) {
                        double lo = bc[a] * 4 * sp[a];
                        int hc = bc[a] * 4 + 4 < ncell[a] ? bc[a] * 4 + 4 : ncell[a];
                        if (lo < c->occ_lo[a] || hc * sp[a] > c->occ_hi[a]) bad_box++;
                    }
                }
                /* An edge brick: not blank, and a blank brick among its 26 neighbours or on
                 * the grid's border (c->edge is ascending: a binary search finds it). */
                int edge = 0;
                for (int dk = -1; !blank && dk <= 1; dk++)
                    for (int dj = -1; dj <= 1; dj++)
                        for (int di = -1; di <= 1; di++) {
                            int i = bi + di, j = bj + dj, k = bk + dk;
                            if (i < 0 || j < 0 || k < 0 || i >= c->bx || j >= c->by || k >= c->bz) {
                                edge = 1;
                                continue;
                            }
                            int oc = c->brick[((size_t)k * c->by + j) * c->bx + i];
                            edge |= oc != CLS_MIXED && ms->slot_mat[oc] < 0;
                        }
                size_t lo = 0, hi = c->nedge;
                while (lo < hi) {
                    size_t m = (lo + hi) / 2;
                    if (c->edge[m] < b)
                        lo = m + 1;
                    else
                        hi = m;
                }
                int listed = lo < c->nedge && c->edge[lo] == b;
                if (listed != edge) bad_edge++;
                nedge += edge;
                if (want != CLS_MIXED) continue;
                mixed++;
                const unsigned char *cells = cls_brick_cells(c, b, tmp);
                for (int k = bk * 4; k < bk * 4 + 4 && k < ncell[2]; k++)
                    for (int j = bj * 4; j < bj * 4 + 4 && j < ncell[1]; j++)
                        for (int i = bi * 4; i < bi * 4 + 4 && i < ncell[0]; i++) {
                            float cr[8];
                            vol_cell_corners(v, i, j, k, cr);
                            float cm = cr[0], cM = cr[0];
                            for (int q = 1; q < 8; q++) {
                                cm = cr[q] < cm ? cr[q] : cm;
                                cM = cr[q] > cM ? cr[q] : cM;
                            }
                            int a0 = slot_of(ms, cm), a1 = slot_of(ms, cM);
                            int cw = a0 == a1 ? a0 : CLS_MIXED;
                            if (cells[cls_cell_index(i, j, k)] != cw) bad_cell++;
                        }
            }
    CHECK(bad_brick == 0, "%d bricks classified wrongly", bad_brick);
    CHECK(bad_cell == 0, "%d cells classified wrongly (of %d mixed bricks)", bad_cell, mixed);
    CHECK(bad_dist == 0, "%d brick distances differ from the brute-force Chebyshev distance",
          bad_dist);
    CHECK(bad_box == 0, "%d bricks outside the occupied box", bad_box);
    CHECK(bad_edge == 0 && nedge == c->nedge && nedge > 0,
          "%d bricks wrongly in or out of the edge list (%zu listed, %zu by brute force)", bad_edge,
          c->nedge, nedge);
    CHECK(mixed > 0, "the volume must hold mixed bricks");
    cls_free(c);
}

static void test_tables(void) {
    vol_type types[4] = {VOL_U8, VOL_U16, VOL_I16, VOL_F32};
    for (int t = 0; t < 4; t++) {
        vol *v = blobs(types[t], 37 + t, 30, 26 - t); /* partial bricks at the far faces */
        CHECK(v != NULL, "volume");
        if (!v) continue;
        mat_set ms;
        mats(&ms, 20, 90.5, 250, 0.9f);
        check_table(v, &ms);
        vol_free(v);
    }
}

/* ---- frames with and without a shared table ---- */

static float *render(const vol *v, const mat_set *ms, const cam_params *cp, cls_table *cls) {
    char err[256];
    rc_options o;
    rc_options_default(&o);
    rc_frame f;
    int W = 48, H = 40;
    if (rc_frame_init_shared(&f, v, cp, ms, &o, W, H, cls, err)) {
        fprintf(stderr, "frame: %s\n", err);
        return NULL;
    }
    float *img = calloc((size_t)W * H * 4, sizeof(float));
    rc_scratch *s = rc_scratch_new();
    rc_stats st = {0};
    for (int y = 0; y < H; y += 4) rc_render_tile(&f, y, y + 4, img, &st, s);
    rc_scratch_free(s);
    rc_frame_destroy(&f);
    return img;
}

static int same(const float *a, const float *b) {
    return a && b && memcmp(a, b, 48 * 40 * 4 * sizeof(float)) == 0;
}

static void test_shared_frames(void) {
    vol *v = blobs(VOL_U8, 40, 36, 30);
    CHECK(v != NULL, "volume");
    if (!v) return;
    cls_set *set = cls_set_new(v);
    CHECK(set != NULL, "cls_set_new");
    mat_set ms;
    mats(&ms, 20, 90.5, 250, 0.9f);
    char err[256];
    int differ = 0;
    for (int view = 0; view < 6; view++) {
        cam_params cp;
        cam_params_default(&cp);
        cp.projection = view % 2 ? CAM_PERSPECTIVE : CAM_ORTHO;
        cp.azimuth = 37 * view, cp.elevation = 15 * view - 40, cp.zoom = 1 + 0.3 * view;
        float *own = render(v, &ms, &cp, NULL);
        size_t added, freed;
        cls_table *t = cls_set_acquire(set, &ms, &added, &freed, err);
        CHECK(t != NULL, "acquire: %s", err);
        CHECK(view == 0 ? added == cls_bytes(t) : added == 0,
              "view %d: a new table only the first time (added %zu)", view, added);
        float *a = render(v, &ms, &cp, t); /* first use of its bricks: filled now */
        float *b = render(v, &ms, &cp, t); /* warm */
        if (!same(own, a) || !same(own, b)) differ++;
        cls_set_release(set, t, 4);
        free(own), free(a), free(b);
    }
    CHECK(differ == 0, "%d views: shared table (cold or warm) differs from the frame's own",
          differ);

    /* Reuse only under the same key. */
    size_t added, freed;
    cls_table *t1 = cls_set_acquire(set, &ms, &added, &freed, err);
    mat_set recolour = ms;
    recolour.m[0].color[0] = 0.1f;
    recolour.m[1].extinction = 0.7;
    cls_table *t2 = cls_set_acquire(set, &recolour, &added, &freed, err);
    CHECK(t1 == t2 && added == 0, "a colour or extinction change keeps the table");
    mat_set moved;
    mats(&moved, 20, 91, 250, 0.9f);
    cls_table *t3 = cls_set_acquire(set, &moved, &added, &freed, err);
    CHECK(t3 && t3 != t1 && added == cls_bytes(t3), "a moved boundary gets a new table");
    {
        /* Boundaries 20, 60, 90.5, 250 both times; (60, 90.5] a gap in one, a material in the
         * other: blank bricks differ, so the tables must too. */
        mat a[2] = {{20, 60, {1, 0, 0}, 0.1}, {90.5, 250, {1, 1, 1}, 0.2}};
        mat b[3] = {
            {20, 60, {1, 0, 0}, 0.1}, {60, 90.5, {0, 1, 0}, 0.1}, {90.5, 250, {1, 1, 1}, 0.2}};
        mat_set ga, gb;
        mat_set_init(&ga, a, 2, err);
        mat_set_init(&gb, b, 3, err);
        cls_table *ta = cls_set_acquire(set, &ga, &added, &freed, err);
        CHECK(ta && ga.nb == gb.nb && !cls_matches(ta, v, &gb),
              "same boundaries, another material slot: no match");
        CHECK(!cls_matches(t1, v, &ga), "other boundaries do not match");
        cls_set_release(set, ta, 0);
    }
    vol *w = blobs(VOL_U8, 40, 36, 30);
    CHECK(w && !cls_matches(t1, w, &ms), "another volume (a reload) does not match");
    vol_free(w);
    size_t before = cls_set_bytes(set);
    CHECK(before == cls_bytes(t1) + cls_bytes(t3), "the set counts its tables: %zu", before);
    cls_set_release(set, t1, 4);
    cls_set_release(set, t2, 4);
    size_t dropped = cls_set_release(set, t3, 0); /* keep none unused */
    CHECK(dropped == before && cls_set_bytes(set) == 0,
          "releasing with keep 0 frees every unused table (%zu of %zu)", dropped, before);
    cls_set_free(set);
    vol_free(v);
}

/* ---- two threads, two material sets, one volume ---- */

typedef struct race_arg {
    const vol *v;
    cls_set *set;
    const mat_set *ms;
    const float *want[4];
    int bad;
} race_arg;

static void race_view(int view, cam_params *cp) {
    cam_params_default(cp);
    cp->projection = view % 2 ? CAM_PERSPECTIVE : CAM_ORTHO;
    cp->azimuth = 50 * view + 10, cp->elevation = 20 - 9 * view;
}

static void *race_thread(void *p) {
    race_arg *a = p;
    char err[256];
    for (int round = 0; round < 3; round++)
        for (int view = 0; view < 4; view++) {
            size_t added, freed;
            cls_table *t = cls_set_acquire(a->set, a->ms, &added, &freed, err);
            cam_params cp;
            race_view(view, &cp);
            float *img = render(a->v, a->ms, &cp, t);
            if (!t || !same(img, a->want[view])) a->bad++;
            free(img);
            cls_set_release(a->set, t, 1);
        }
    return NULL;
}

static void test_concurrent_sets(void) {
    vol *v = blobs(VOL_I16, 44, 40, 34);
    CHECK(v != NULL, "volume");
    if (!v) return;
    mat_set m1, m2;
    mats(&m1, 20, 90.5, 250, 0.9f);
    mats(&m2, 10, 60, 180, 0.4f);
    race_arg a[2] = {{v, NULL, &m1, {0}, 0}, {v, NULL, &m2, {0}, 0}};
    cls_set *set = cls_set_new(v);
    for (int i = 0; i < 2; i++) {
        a[i].set = set;
        for (int view = 0; view < 4; view++) {
            cam_params cp;
            race_view(view, &cp);
            a[i].want[view] = render(v, a[i].ms, &cp, NULL);
        }
    }
    pthread_t th[2];
    for (int i = 0; i < 2; i++) pthread_create(&th[i], NULL, race_thread, &a[i]);
    for (int i = 0; i < 2; i++) pthread_join(th[i], NULL);
    CHECK(a[0].bad == 0 && a[1].bad == 0,
          "concurrent frames with two material sets: %d and %d images differ", a[0].bad, a[1].bad);
    for (int i = 0; i < 2; i++)
        for (int view = 0; view < 4; view++) free((void *)a[i].want[view]);
    cls_set_free(set);
    vol_free(v);
}

/* Two threads filling the same bricks at once (one of them through its own buffer) see the
 * same classes. */
typedef struct fill_arg {
    cls_table *c;
    unsigned char *out; /* per brick, CLS_CELLS bytes (mixed bricks only) */
} fill_arg;

static void *fill_thread(void *p) {
    fill_arg *a = p;
    unsigned char tmp[CLS_CELLS];
    size_t nb = (size_t)a->c->bx * a->c->by * a->c->bz;
    for (size_t b = 0; b < nb; b++)
        if (a->c->brick[b] == CLS_MIXED)
            memcpy(a->out + b * CLS_CELLS, cls_brick_cells(a->c, b, tmp), CLS_CELLS);
    return NULL;
}

static void test_concurrent_fill(void) {
    vol *v = blobs(VOL_F32, 48, 44, 40);
    char err[256];
    mat_set ms;
    mats(&ms, 20, 90.5, 250, 0.9f);
    cls_table *c = v ? cls_new(v, &ms, err) : NULL;
    CHECK(c != NULL, "table");
    if (!c) {
        vol_free(v);
        return;
    }
    size_t n = (size_t)c->bx * c->by * c->bz * CLS_CELLS;
    fill_arg a[2] = {{c, calloc(n, 1)}, {c, calloc(n, 1)}};
    pthread_t th[2];
    for (int i = 0; i < 2; i++) pthread_create(&th[i], NULL, fill_thread, &a[i]);
    for (int i = 0; i < 2; i++) pthread_join(th[i], NULL);
    CHECK(memcmp(a[0].out, a[1].out, n) == 0,
          "two threads filling the same bricks see the same classes");
    free(a[0].out), free(a[1].out);
    cls_free(c);
    vol_free(v);
}

int main(void) {
    test_tables();
    test_shared_frames();
    test_concurrent_sets();
    test_concurrent_fill();
    return CHECK_DONE();
}
