/* coherent.c - the coherent algorithm along one ray: the paper's traversal, and ours beyond it.
 *
 * The ray (already clipped to the box of the bricks that are not blank) walks the brick grid
 * (walk.h at scale VOL_BRICK): a blank brick is passed - several at once when its distance says
 * the bricks around it are blank too (the walk restarts where the ray leaves them) -, a brick
 * in one material throughout is integrated whole. At a mixed brick the ray switches to a cell
 * walk (scale 1) that carries on across mixed bricks without restarting, reading each cell's
 * class from the shared table (classes.h) and tracking the sample index and the index into the
 * brick's class bytes by additions; it drops back to the brick walk where it enters a brick
 * that is not mixed. A blank or voxel cell is passed or integrated as one segment. A complex
 * cell builds the cubic along the ray: when its Bernstein hull lies in one slot the cell is
 * one segment (most complex cells, decided without roots); otherwise the monotone pieces tell
 * exactly which boundaries are crossed and Newton finds them (split.c), seeded by the
 * neighbouring ray's split points in that cell when its signature matches (coherence.h).
 * Segments go through integrate.h, which merges runs of one material and stops at the frame's
 * optical depth. */
#include <math.h>
#include <string.h>

#include "optics.h"
#include "render_internal.h"
#include "split.h"
#include "tf.h"

/* Where a cell segment starts: the cell and the ray parameter at its entry; and what shading
 * and gradient opacity need of the cell along the ray, built by the first varying piece in it
 * (piece()) and taken by the others: a split cell has a piece per slot it crosses, and each
 * built the same corner gradients and cubics again. Copied out of the tile's gradient table,
 * not pointed into it: another cell may take that entry. */
typedef struct cell_at {
    int c[3];
    double t;
    int has_g;        /* 0 until then */
    double gmax;      /* the largest of the cell's corner gradients' magnitudes */
    split_cubic g[3]; /* the gradient's components along the cell segment */
} cell_at;

/* Not by an initializer, which would zero the cubics too (96 bytes per complex cell). */
static inline void cell_at_set(cell_at *ca, int c0, int c1, int c2, double t) {
    ca->c[0] = c0, ca->c[1] = c1, ca->c[2] = c2;
    ca->t = t;
    ca->has_g = 0;
}

/* ---- varying pieces ----
 *
 * A piece of a cell segment lies in one slot, where the colour and opacity are smooth functions
 * of the value (a transfer function is linear in it there), but they vary along the ray: with
 * the value (a ramp), the gradient (shading, gradient opacity), or both. It is integrated by
 * 3-point Gauss-Legendre on parts of optical depth at most PIECE_TAU (and, with shading or
 * gradient opacity, at most PIECE_LEN world units long and refined adaptively, see adapt()): the
 * part's optical depth from the nodes' extinctions, the attenuation up to each node from the
 * quadratic through them, and the emitted light sum_j W_j c_j w_j e^(-tau_j). The integrand is
 * smooth, so the error falls as the part's size to the sixth power; the bounds below keep a
 * pixel's error far below 1/255 (tests/test_modes.c holds it against the reference's fine
 * quadrature). */
#define PIECE_TAU 0.25
#define PIECE_LEN 1.0

static const double GL_U[3] = {0.1127016653792583, 0.5, 0.8872983346207417};
static const double GL_W[3] = {5.0 / 18, 8.0 / 18, 5.0 / 18};
/* GL_M[j][i]: the integral from 0 to GL_U[j] of the Lagrange basis of node i. */
static const double GL_M[3][3] = {{0.13888888888888887, -0.03597666752493888, 0.009789444015308322},
                                  {0.3002631949808645, 0.22222222222222227, -0.022485417203086805},
                                  {0.26798833376246933, 0.4804211119693833, 0.13888888888888906}};
/* The 7-point Gauss-Kronrod extension of that rule (its nodes 1, 3, 5 are GL_U), and GK_M[j][i]
 * likewise for its nodes: what a checked part (adapt()) adds to the 3 nodes it already has. */
static const double GK_U[7] = {0.019754365645989924, 0.1127016653792583, 0.28287812532659873, 0.5,
                               0.7171218746734013,   0.8872983346207417, 0.98024563435401};
static const double GK_W[7] = {0.0523281130132336,  0.1342440449341667, 0.2006987073879811,
                               0.22545826932923704, 0.2006987073879811, 0.1342440449341667,
                               0.0523281130132336};
static const double GK_M[7][7] = {
    {0.02407482278432497, -0.006518045402827215, 0.0035028854846705674, -0.002141159443946803,
     0.0013629822970230418, -0.0007864884128557555, 0.00025936833960101506},
    {0.058904120091671945, 0.06218065573888508, -0.012527431788942526, 0.006628190713364677,
     -0.004005308577993667, 0.002260345060078846, -0.0007389058578058326},
    {0.04838101817402541, 0.14983586468668367, 0.09672661772586501, -0.01780024380308901,
     0.008944586692471154, -0.004709766983403954, 0.0015000488340457066},
    {0.05485432833823764, 0.125808551238688, 0.22006288963143006, 0.11272913466461787,
     -0.019364182243443162, 0.00843549369547486, -0.0025262153250050767},
    {0.0508280641791905, 0.13895381191754286, 0.19175412069552333, 0.2432585131323144,
     0.10397208966213789, -0.015591819752537539, 0.003947094839208631},
    {0.053067018871033156, 0.1319836998740378, 0.20470401596597299, 0.21883007861590187,
     0.21322613917696032, 0.07206338919527511, -0.006576007078438195},
    {0.0520687446736261, 0.13503053334693504, 0.1993357250909611, 0.2275994287732459,
     0.19719582190337803, 0.1407620903369491, 0.028253290228910544},
};

/* A varying piece in the making: what every node of its quadrature needs besides its parameter
 * s along the cell segment. */
typedef struct piece_ctx {
    ray_ctx *x;
    const split_cubic *q; /* the value along the cell segment */
    int k;                /* its slot */
    int grad;             /* 1: with the gradient (shading, gradient opacity) */
    split_cubic g[3];     /* with grad: the gradient's components along the cell segment
                           * (the cell's, copied: one load less per node) */
    double l[3];          /* the headlight in shading space (the ray's, copied: one load
                           * less per node) */
    /* Shading alone (piece() cuts its spans where n.l changes sign): parts are tested by
     * shade_smooth with this margin and cone. */
    int smooth_test;
    double margin, cone;
} piece_ctx;

/* The corner gradients of cell ca in shading space (rc_shade_grad: interpolating the corners'
 * transformed gradients is transforming the interpolated one, the map being linear), from the
 * scratch's table when a ray of this tile has already shaded in that cell. */
static inline struct rc_grad *grad_entry(rc_scratch *s, uint64_t cell) {
    return &s->grad[(uint32_t)((cell * 0x9E3779B97F4A7C15ull) >> 52) & (RC_GRAD_SIZE - 1)];
}

static const struct rc_grad *cell_gradients(ray_ctx *x, const cell_at *ca) {
    rc_scratch *s = x->scratch;
    const rc_frame *f = x->f;
    uint32_t epoch = s->coh.epoch;
    if (epoch < s->gepoch) memset(s->grad, 0, sizeof s->grad); /* the epoch wrapped */
    s->gepoch = epoch;
    uint64_t cell = vol_index(f->v, ca->c[0], ca->c[1], ca->c[2]);
    struct rc_grad *e = grad_entry(s, cell);
    if (e->epoch != epoch || e->cell != cell) {
        double G[8][3];
        optics_cell_gradients(f->v, ca->c, G);
        double gmax2 = 0;
        for (int c = 0; c < 8; c++) {
            rc_shade_grad(f, G[c]);
            double g2 = G[c][0] * G[c][0] + G[c][1] * G[c][1] + G[c][2] * G[c][2];
            gmax2 = g2 > gmax2 ? g2 : gmax2;
            for (int a = 0; a < 3; a++) e->G[a][c] = G[c][a];
        }
        e->gmax = sqrt(gmax2);
        e->cell = cell;
        e->epoch = epoch;
    }
    return e;
}

/* Colour (shaded) and extinction at parameter s of the cell segment. */
static void piece_node(const piece_ctx *pc, double s, float rgb[3], double *w) {
    const rc_frame *f = pc->x->f;
    double v = split_eval(pc->q, s), g[3], gf = 1;
    if (pc->grad) {
        for (int a = 0; a < 3; a++) g[a] = split_eval(&pc->g[a], s);
        if (f->mats.ngrad)
            gf = tf_gradient_factor(&f->mats, sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]));
    }
    optics_at(&f->mats, pc->k, v, gf, rgb, w, NULL, f->wtab);
    if (f->opt.shading.on) optics_shade(&f->opt.shading, f->spec_ipow, g, pc->l, rgb, rgb);
}

/* A part's optical depth and emitted light. */
typedef struct part_sum {
    double tau, e[3];
} part_sum;

/* The values at a rule's nodes: colour and extinction. */
typedef struct rule_nodes {
    float c[7][3];
    double w[7];
} rule_nodes;

/* The n-point rule (nodes u, weights W, cumulative weights M, n x n) on [a, a + h] from its
 * node values: the part's optical depth from the nodes' extinctions, the attenuation up to
 * each node from the polynomial through them, the emitted light sum_j W_j c_j w_j e^(-tau_j). */
static inline part_sum rule_sum(int n, const double *W, const double *M, double h,
                                const rule_nodes *nd) {
    part_sum p = {0, {0, 0, 0}};
    for (int j = 0; j < n; j++) p.tau += W[j] * nd->w[j];
    p.tau *= h;
    for (int j = 0; j < n; j++) {
        double tj = 0;
        for (int i = 0; i < n; i++) tj += M[j * n + i] * nd->w[i];
        double kj = h * W[j] * nd->w[j] * integ_exp(-h * tj);
        p.e[0] += kj * nd->c[j][0], p.e[1] += kj * nd->c[j][1], p.e[2] += kj * nd->c[j][2];
    }
    return p;
}

/* 3-point Gauss-Legendre on the part [a, a + h]; its node values in *nd (nodes 0..2). */
static part_sum gl3(const piece_ctx *pc, double a, double h, rule_nodes *nd) {
    /* nd is written here, not read: cppcheck takes passing nd->c[j] for a read. */
    // cppcheck-suppress uninitvar
    for (int j = 0; j < 3; j++) piece_node(pc, a + GL_U[j] * h, nd->c[j], &nd->w[j]);
    return rule_sum(3, GL_W, &GL_M[0][0], h, nd);
}

/* 7-point Gauss-Kronrod on [a, a + h], given the part's gl3() nodes: 4 nodes more. */
static part_sum gk7(const piece_ctx *pc, double a, double h, const rule_nodes *g) {
    rule_nodes k;
    for (int j = 0; j < 7; j++) {
        if (j & 1) {
            memcpy(k.c[j], g->c[j / 2], sizeof k.c[j]);
            k.w[j] = g->w[j / 2];
        } else {
            piece_node(pc, a + GK_U[j] * h, k.c[j], &k.w[j]);
        }
    }
    return rule_sum(7, GK_W, &GK_M[0][0], h, &k);
}

/* Shaded or gradient-weighted parts: the shaded colour and the gradient factor are not smooth
 * everywhere (|n.l| at silhouettes, the factor's kinks, the normal where the gradient
 * vanishes), so a part's 3-point rule is checked and the part halved while the check
 * disagrees by more than PIECE_ADAPT_TOL (in optical depth and in light; the more accurate sum
 * is what is kept), to PIECE_DEPTH levels. Shading alone is first cut exactly where g.l changes
 * sign (piece()), which removes the silhouettes' kinks: on the three shaded presets the worst
 * error over twelve views at 96^2 fell from 0.81/255 to 0.45/255, and the nodes taken by 15 %.
 * Where shade_smooth() holds, the check is the rule's
 * 7-point Gauss-Kronrod extension (4 nodes more; the 7-point sum kept); elsewhere it is the
 * two halves' 3-point rules (6 nodes more; their sum kept): across a kink the Kronrod nodes
 * can agree with the rule by chance where the halves' do not (the CT bone preset at 80^2:
 * 3/255 off the reference at one pixel, against 1.2/255 with the halves). The light's
 * tolerance is divided by the transmittance in front of the part (at least 1/64 of it): what
 * the part adds reaches the pixel times that. 1e-5: at 2e-4 the estimates let one pixel of the
 * shaded CT bone preset at 80^2 through 1.2/255 off the reference (without early termination),
 * at 5e-5 one at 112^2 0.99/255; at 1e-5 the worst seen on the three shaded presets is 0.7/255,
 * for 10-20 % more time on them. */
#define PIECE_ADAPT_TOL 1e-5
#define PIECE_DEPTH     8
#define SHADE_MARGIN    0.05 /* of the cell's largest gradient: |g| kept clear of zero */
/* A part whose normal stays within a cone of tan(angle) SHADE_GENTLE / sqrt(power) (the
 * highlight's lobe is about 1 / sqrt(power) wide), and whose extinction does not bend
 * (ramp_bends), is taken by one rule unchecked: its 3-point rule's error is then far below the
 * check's tolerance. 0.8: 0.25 at VTK's default power 10, where the three shaded presets' worst
 * error over twelve views did not move and the instructions fell by 8-12 %. Short parts once
 * went unchecked on a gradient clear of zero alone; at a power of 100 that let a pixel 5.9/255
 * off the reference (a random volume and transfer function), so every part passes the cone. */
#define SHADE_GENTLE 0.8

double rc_shade_cone(const rc_shading *sh) {
    return SHADE_GENTLE / sqrt(sh->specular > 0 && sh->power > 1 ? sh->power : 1);
}

static int adapt(const piece_ctx *pc, double a, double h, part_sum g, const rule_nodes *gn,
                 int smooth, int depth) {
    integ *I = pc->x->I;
    part_sum k, l, r;
    rule_nodes ln, rn;
    if (smooth) {
        k = gk7(pc, a, h, gn);
    } else {
        l = gl3(pc, a, h / 2, &ln), r = gl3(pc, a + h / 2, h / 2, &rn);
        double tl = integ_exp(-l.tau);
        k.tau = l.tau + r.tau;
        for (int c = 0; c < 3; c++) k.e[c] = l.e[c] + tl * r.e[c];
    }
    double de = 0, T = I->T > 1.0 / 64 ? I->T : 1.0 / 64;
    for (int c = 0; c < 3; c++) {
        double d = fabs(k.e[c] - g.e[c]);
        de = d > de ? d : de;
    }
    int ok = fabs(k.tau - g.tau) <= PIECE_ADAPT_TOL && de * T <= PIECE_ADAPT_TOL;
    if (depth >= PIECE_DEPTH || ok) {
        if (smooth) return integ_part(I, k.tau, k.e);
        return integ_part(I, l.tau, l.e) || integ_part(I, r.tau, r.e);
    }
    if (smooth) l = gl3(pc, a, h / 2, &ln), r = gl3(pc, a + h / 2, h / 2, &rn);
    return adapt(pc, a, h / 2, l, &ln, smooth, depth + 1) ||
           adapt(pc, a + h / 2, h / 2, r, &rn, smooth, depth + 1);
}

/* The cubic sum_k e[k] g[k] of the gradient's component cubics. */
static split_cubic grad_along(const split_cubic g[3], const double e[3]) {
    split_cubic c = {0, 0, 0, 0};
    for (int k = 0; k < 3; k++) {
        c.c0 += e[k] * g[k].c0, c.c1 += e[k] * g[k].c1;
        c.c2 += e[k] * g[k].c2, c.c3 += e[k] * g[k].c3;
    }
    return c;
}

/* The gradient m at the middle of the part [a, a + h]; returns |m|^2. */
static double grad_mid(const piece_ctx *pc, double a, double h, double m[3]) {
    double A = 0;
    for (int k = 0; k < 3; k++) m[k] = split_eval(&pc->g[k], a + 0.5 * h), A += m[k] * m[k];
    return A;
}

/* How smooth the shaded colour is on the part [a, a + h] of a span where n.l keeps its sign
 * (piece() cuts the piece where g.l changes sign, so |n.l| has no kink inside): 0 when the
 * gradient may come near zero, where the normal has no direction; 1 when it keeps clear of
 * zero (by pc->margin); 2 when, moreover, the normal stays within the cone of tan(angle)
 * pc->cone (SHADE_GENTLE).
 * Shown along m, the gradient at the part's middle, and two directions u, v across it: |g| >=
 * g.m / |m|, and the normal's angle to m is at most atan(|g across m| / (g.m / |m|)); each
 * component is a cubic bounded by its Bernstein hull on the part. In squares and without
 * normalising (v = m x u, so |v|^2 = |m|^2 |u|^2): no square root or division, which sat on the
 * critical path of every part. */
static int shade_smooth(const piece_ctx *pc, double a, double h) {
    double m[3], lo, hi, A = grad_mid(pc, a, h, m), margin = pc->margin, cone = pc->cone;
    double mg2 = margin * margin;
    if (!(A > mg2)) return 0;
    split_cubic gm = grad_along(pc->g, m);
    split_hull(&gm, a, h, &lo, &hi);
    if (!(lo > 0 && lo * lo > mg2 * A)) return 0;
    /* u = m x (the axis least along m), v = m x u. */
    int k0 = fabs(m[0]) <= fabs(m[1]) ? (fabs(m[0]) <= fabs(m[2]) ? 0 : 2)
                                      : (fabs(m[1]) <= fabs(m[2]) ? 1 : 2);
    double ax[3] = {0, 0, 0}, u[3], v[3];
    ax[k0] = 1;
    u[0] = m[1] * ax[2] - m[2] * ax[1], u[1] = m[2] * ax[0] - m[0] * ax[2];
    u[2] = m[0] * ax[1] - m[1] * ax[0];
    v[0] = m[1] * u[2] - m[2] * u[1], v[1] = m[2] * u[0] - m[0] * u[2];
    v[2] = m[0] * u[1] - m[1] * u[0];
    double U = u[0] * u[0] + u[1] * u[1] + u[2] * u[2], ulo, uhi, vlo, vhi;
    split_cubic gu = grad_along(pc->g, u), gv = grad_along(pc->g, v);
    split_hull(&gu, a, h, &ulo, &uhi);
    split_hull(&gv, a, h, &vlo, &vhi);
    double mu = -ulo > uhi ? -ulo : uhi, mv = -vlo > vhi ? -vlo : vhi; /* max |.| */
    /* (mu / |u|)^2 + (mv / |v|)^2 <= cone^2 (lo / |m|)^2, times |m|^2 |u|^2 */
    return A * mu * mu + mv * mv <= cone * cone * lo * lo * U ? 2 : 1;
}

/* Where |g| crosses a point of the gradient-opacity factor on [sa, sb], into r (at most max),
 * unsorted: between them the factor is linear in |g|, which is smooth but where g vanishes.
 * The crossings are those of |g|^2, a polynomial of degree 6, found exactly
 * (split_bernstein_crossings); most pieces are ruled out by its Bernstein hull alone. */
static int factor_kinks(const piece_ctx *pc, double sa, double sb, double *r, int max) {
    const mat_set *ms = &pc->x->f->mats;
    double B[7];
    split_sq_bernstein(pc->g, sa, sb, B);
    double lo = B[0], hi = B[0];
    for (int i = 1; i < 7; i++) lo = B[i] < lo ? B[i] : lo, hi = B[i] > hi ? B[i] : hi;
    int n = 0;
    for (int i = 0; i < ms->ngrad && n < max; i++) {
        double v = ms->grad_g[i] * ms->grad_g[i];
        if (v >= lo && v < hi) n += split_bernstein_crossings(B, 6, v, sa, sb, r + n, max - n);
    }
    return n;
}

/* 1 when the extinctions at a part's three nodes (width h) bend by more than RAMP_BEND in
 * optical depth (their second difference times h): a rule of three nodes is exact for an
 * extinction linear along the part, and a ramp toward an opacity of 1, where w = -ln(1 - a)
 * grows like a logarithm's pole, bends most. Random transfer functions reaching an opacity of
 * 1 put single pixels 1.1-1.8/255 off the reference with the rule alone. */
#define RAMP_BEND 0.01
static int ramp_bends(const rule_nodes *nd, double h) {
    return fabs(nd->w[0] - 2 * nd->w[1] + nd->w[2]) * h > RAMP_BEND;
}

/* 1 when the part [a0, a0 + h] of a ramp comes near the pole of its extinction: w = -ln(1 - a)
 * grows without bound as the opacity a nears 1 (the ramp of a transfer function's point at
 * opacity 1), and a rule of three nodes, all inside the part, misses most of the layer where it
 * does. Measured with x = 1 - a over the part (a is linear in the value, the value within its
 * Bernstein hull): where x falls by more than POLE_RATIO across it, the pole lies within about
 * the part's own length of it, and the part is checked (adapt(), which halves it toward the
 * pole). Where x stays within that ratio, -ln x is smooth enough across the part for the rule.
 * ramp_bends() alone, a test of the bend times the part's length, let short parts near the
 * pole through: a random transfer function with a point at opacity 1 put a pixel 1.3/255 off a
 * fine fixed-step rendering (bench/sweep.py, seed 1401559), now 0.15/255. Only the ramps that
 * reach RC_POLE_OPACITY (rc_frame.slot_pole) pay for the hull. */
#define POLE_RATIO 2.0
static int near_pole(const piece_ctx *pc, double a0, double h) {
    const rc_frame *f = pc->x->f;
    if (!f->slot_pole[pc->k]) return 0;
    const mat_ramp *r = &f->mats.ramp[pc->k];
    double lo, hi;
    split_hull(pc->q, a0, h, &lo, &hi);
    double u0 = (lo - r->v0) * r->inv, u1 = (hi - r->v0) * r->inv;
    u0 = u0 < 0 ? 0 : u0 > 1 ? 1 : u0;
    u1 = u1 < 0 ? 0 : u1 > 1 ? 1 : u1;
    double x0 = 1 - (r->a0 + (r->a1 - r->a0) * u0), x1 = 1 - (r->a0 + (r->a1 - r->a0) * u1);
    double xmin = x0 < x1 ? x0 : x1, xmax = x0 < x1 ? x1 : x0;
    if (xmin < 1 - MAT_OPACITY_MAX) xmin = 1 - MAT_OPACITY_MAX; /* the opacity's cap */
    return xmax > POLE_RATIO * xmin;
}

/* One part [a0, a0 + h] of a varying piece (see piece_span). */
static int piece_part(piece_ctx *pc, double a0, double h) {
    ray_ctx *x = pc->x;
    int G = pc->grad;
    double tau_max = G ? 4 * PIECE_TAU : PIECE_TAU;
    rule_nodes nd; /* gl3 fills it */
    part_sum p = gl3(pc, a0, h, &nd);
    int m = p.tau > tau_max ? (int)ceil(p.tau / tau_max) : 1;
    if (m > 4096) m = 4096; /* a bound on the work; tau per part is then tau / 4096 */
    double hm = h / m;
    for (int j = 0; j < m; j++) {
        double a = a0 + j * hm;
        if (m > 1) p = gl3(pc, a, hm, &nd);
        if (!G) {
            /* A part whose extinction bends is checked as a smooth shaded part is; elsewhere
             * the rule alone is far inside the bound. */
            if (ramp_bends(&nd, hm) || near_pole(pc, a, hm) ? adapt(pc, a, hm, p, &nd, 1, 0)
                                                            : integ_part(x->I, p.tau, p.e))
                return 1;
            continue;
        }
        int smooth = pc->smooth_test ? shade_smooth(pc, a, hm) : 0;
        if (smooth == 2 && !ramp_bends(&nd, hm) && !near_pole(pc, a, hm)) {
            /* The normal within the cone: one rule, unchecked. */
            if (integ_part(x->I, p.tau, p.e)) return 1;
        } else if (adapt(pc, a, hm, p, &nd, smooth, 0)) {
            /* Checked, even where smooth (the highlight's power can vary fast): the check
             * usually passes at once, 7 nodes. */
            return 1;
        }
    }
    return 0;
}

/* The parts of [sa, sb] within a varying piece (see piece()); with pc->smooth_test, n.l keeps
 * its sign on [sa, sb]. Parts: with the gradient at most PIECE_LEN long (known before any
 * node), then each of optical depth at most tau_max by its own rule's estimate (adaptive
 * parts, with the gradient, start larger: adapt() splits them where the check fails). A part cut
 * again loses its 3 nodes; a piece longer than PIECE_LEN does not first pay for a rule over its
 * whole length. */
static int piece_span(piece_ctx *pc, double sa, double sb) {
    double L = sb - sa;
    if (!(L > 0)) return 0;
    int n = pc->grad && L > PIECE_LEN ? (int)ceil(L / PIECE_LEN) : 1;
    double h = L / n;
    for (int part = 0; part < n; part++)
        if (piece_part(pc, sa + part * h, h)) return 1;
    return 0;
}

/* The varying piece [sa, sb] of a cell segment in slot k. Returns 1 when the ray terminated. */
static int piece(ray_ctx *x, cell_at *ca, int k, const split_cubic *q, double sa, double sb) {
    const rc_frame *f = x->f;
    if (!(sb - sa > 0)) return 0;
    const walk_ray *r = x->r;
    /* Field by field: an initializer would zero the whole struct first (a rep stos of 176
     * bytes per piece); g is set below wherever grad is. */
    piece_ctx pc;
    pc.x = x, pc.q = q, pc.k = k, pc.grad = 0;
    pc.l[0] = x->l[0], pc.l[1] = x->l[1], pc.l[2] = x->l[2];
    pc.smooth_test = 0, pc.margin = pc.cone = 0;
    if (f->opt.shading.on || f->mats.ngrad) {
        if (!ca->has_g) {
            /* The trilinear gradient along the ray is a cubic per component, like the value:
             * built once per cell segment, each node then takes 3 Horner steps instead of 21
             * lerps. */
            double p0[3]; /* the cell-local entry point */
            for (int a = 0; a < 3; a++) p0[a] = r->p0[a] + ca->t * r->v[a] - ca->c[a];
            const struct rc_grad *e = cell_gradients(x, ca);
            for (int a = 0; a < 3; a++) split_cubic_from_cell_d(e->G[a], p0, r->v, &ca->g[a]);
            ca->gmax = e->gmax;
            ca->has_g = 1;
        }
        pc.grad = 1;
        memcpy(pc.g, ca->g, sizeof pc.g);
    }
    x->st->pieces++;
    if (!pc.grad) return piece_span(&pc, sa, sb);
    /* The piece is cut where the integrand has kinks that a rule of a few nodes integrates
     * badly, exactly, so that its spans are smooth:
     *   - shading: |n.l| has one where g.l changes sign (a silhouette; the checks found them
     *     only by halving, and most of a shaded frame's nodes went there). g.l along the ray is
     *     a combination of the components' cubics;
     *   - gradient opacity: the factor has one wherever |g| crosses one of its points, and |g|
     *     can dip past a point and back inside a short stretch: a narrow bump of opacity that
     *     every node can miss (a random case, opacity 0.79 and a narrow band of the factor:
     *     1.9/255 off the reference while parts were only halved near the points). */
    double cut[3 + 6 * MAT_MAX];
    int nc = 0;
    if (f->opt.shading.on) {
        split_cubic gl = grad_along(pc.g, pc.l);
        nc = split_sign_changes(&gl, sa, sb, cut);
    }
    if (f->mats.ngrad) {
        nc += factor_kinks(&pc, sa, sb, cut + nc, (int)(sizeof cut / sizeof *cut) - nc);
        for (int i = 1; i < nc; i++) /* few: insertion */
            for (int j = i; j > 0 && cut[j] < cut[j - 1]; j--) {
                double t = cut[j];
                cut[j] = cut[j - 1], cut[j - 1] = t;
            }
    } else if (f->opt.shading.on) {
        /* Shading alone: a span is smooth but where the gradient nears zero, which
         * shade_smooth tells (with a factor, every part is checked). */
        pc.smooth_test = 1;
        pc.margin = SHADE_MARGIN * ca->gmax;
        pc.cone = f->shade_cone;
    }
    double from = sa;
    for (int i = 0; i < nc; i++) {
        if (piece_span(&pc, from, cut[i])) return 1;
        from = cut[i];
    }
    return piece_span(&pc, from, sb);
}

/* The segment [sa, sb] of a cell segment in slot k, however its slot is integrated. */
static int slot_segment(ray_ctx *x, cell_at *ca, int k, const split_cubic *q, double sa,
                        double sb) {
    switch (x->f->slot_kind[k]) {
    case KIND_GAP:
        return 0;
    case KIND_FLAT:
        return integ_add(x->I, x->f->mats.slot_mat[k], sb - sa);
    default:
        return piece(x, ca, k, q, sa, sb);
    }
}

/* Integrates the segments of a split cell: slot `cur` up to s[0], then each split's new slot. */
static int integrate_splits(ray_ctx *x, cell_at *ca, const split_cubic *q, int cur, const double *s,
                            const int *to, int n, double L) {
    double prev = 0;
    for (int i = 0; i < n; i++) {
        if (slot_segment(x, ca, cur, q, prev, s[i])) return 1;
        cur = to[i];
        prev = s[i];
    }
    return slot_segment(x, ca, cur, q, prev, L);
}

/* A complex cell, exact splitting. ca: the cell and the ray parameter at its entry, L: length in
 * the cell. */
static int complex_exact(ray_ctx *x, uint64_t cell, cell_at *ca, const split_cubic *q, double L) {
    const mat_set *ms = &x->f->mats;
    double t = ca->t;
    split_plan plan;
    if (split_plan_make(q, L, ms, &plan) == 0)
        return slot_segment(x, ca, plan.slot_in, q, 0, L); /* one slot: rule 1, exact */
    double seeds[SPLIT_MAX], s[SPLIT_MAX];
    int to[SPLIT_MAX];
    const double *seed = NULL;
    coh_entry *e = x->f->opt.reuse ? coh_find(&x->scratch->coh, cell) : NULL;
    /* Rules 2 and 3: the neighbour's points seed ours only when it entered and left in the same
     * slots and crossed the same boundaries in the same order. */
    if (e && e->n == plan.n && e->slot_in == plan.slot_in && e->slot_out == plan.slot_out) {
        int i = 0;
        while (i < plan.n && e->code[i] == plan.x[i].boundary * 2 + plan.x[i].up) i++;
        if (i == plan.n) {
            for (i = 0; i < plan.n; i++) seeds[i] = e->t[i] - t;
            seed = seeds;
        }
    }
    split_solve(q, ms, &plan, seed, s);
    if (seed)
        x->st->splits_reused += (uint64_t)plan.n;
    else
        x->st->splits_computed += (uint64_t)plan.n;
    if (x->f->opt.reuse && plan.n <= COH_SEEDS) {
        e = coh_slot(&x->scratch->coh, cell);
        e->cell = cell;
        e->epoch = x->scratch->coh.epoch;
        e->slot_in = (signed char)plan.slot_in;
        e->slot_out = (signed char)plan.slot_out;
        e->n = (signed char)plan.n;
        for (int i = 0; i < plan.n; i++) {
            e->code[i] = (short)(plan.x[i].boundary * 2 + plan.x[i].up);
            e->t[i] = t + s[i];
        }
    }
    for (int i = 0; i < plan.n; i++)
        to[i] = plan.x[i].up ? plan.x[i].boundary + 1 : plan.x[i].boundary;
    return integrate_splits(x, ca, q, plan.slot_in, s, to, plan.n, L);
}

/* A complex cell, the paper's bisection splitting, with its reuse: a neighbour's split point is
 * taken when the samples e/2 either side of it still show the same change of slot. */
static int complex_bisect(ray_ctx *x, uint64_t cell, cell_at *ca, const split_cubic *q, double L) {
    const mat_set *ms = &x->f->mats;
    double t = ca->t;
    double e = x->f->opt.bisect_tol, s[SPLIT_MAX];
    int to[SPLIT_MAX], slot_in, n = -1;
    coh_entry *c = x->f->opt.reuse ? coh_find(&x->scratch->coh, cell) : NULL;
    if (c) {
        slot_in = mat_slot_d(ms, split_eval(q, 0));
        int slot_out = mat_slot_d(ms, split_eval(q, L));
        if (c->slot_in == slot_in && c->slot_out == slot_out) {
            int i, cur = slot_in;
            for (i = 0; i < c->n; i++) {
                double si = c->t[i] - t;
                if (!(si > 0 && si < L) || (i > 0 && si < s[i - 1])) break;
                if (mat_slot_d(ms, split_eval(q, si - 0.5 * e)) != cur ||
                    mat_slot_d(ms, split_eval(q, si + 0.5 * e)) != c->code[i])
                    break;
                s[i] = si;
                cur = to[i] = c->code[i];
            }
            if (i == c->n) {
                n = c->n;
                x->st->splits_reused += (uint64_t)n;
            }
        }
    }
    if (n < 0) {
        n = split_bisect(q, L, ms, e, s, to, SPLIT_MAX, &slot_in);
        x->st->splits_computed += (uint64_t)n;
    }
    if (x->f->opt.reuse && n <= COH_SEEDS) {
        c = coh_slot(&x->scratch->coh, cell);
        c->cell = cell;
        c->epoch = x->scratch->coh.epoch;
        c->slot_in = (signed char)slot_in;
        c->slot_out = (signed char)(n ? to[n - 1] : slot_in);
        c->n = (signed char)n;
        for (int i = 0; i < n; i++) c->code[i] = (short)to[i], c->t[i] = t + s[i];
    }
    return integrate_splits(x, ca, q, slot_in, s, to, n, L);
}

/* ---- complex cells in batches ----
 *
 * A complex cell's cubic and Bernstein hull are pure arithmetic on its corners and entry point:
 * the walk collects up to BATCH of them (with the segments between them, in ray order) and the
 * cubics are computed together, a vector loop that runs on the CPU's widest double lanes
 * (chosen at run time, rc_frame.simd); then the segments are integrated in order. The arithmetic is
 * the scalar path's, operation for operation (no fused multiply-add), so the images do not depend
 * on the CPU. A ray that terminates inside a batch has computed a few cubics for nothing. */
#define BATCH       32 /* complex cells whose cubics are computed together */
#define BATCH_ROUND 8  /* the widest vector's doubles; BATCH is a multiple */
#define PENDING     64 /* segments held back behind them */

typedef struct batch {
    int nv, nc;
    double depth;      /* optical depth of the queued material segments (complex cells add >= 0) */
    double room;       /* while complex cells are queued: the optical depth left to the stop */
    size_t es, sy, sz; /* the samples' size and their strides in y and z, bytes (per ray) */
    int grads;         /* pieces will look up the cells' corner gradients (shading, gradient
                        * opacity) */
    int what[PENDING]; /* >= 0: a segment of that material; < 0: complex cell -1 - what */
    double len[PENDING];
    /* Complex cells, by lane: */
    size_t id[BATCH];          /* first sample */
    double t[BATCH], L[BATCH]; /* ray parameter at entry, length in the cell */
    int32_t cell[3][BATCH];    /* its coordinates */
    /* The corners as loaded: integers (u8, u16, i16) as int32, f32 samples as their bits;
     * converted in the vector loop (a scalar int-to-double conversion per corner costs three
     * instructions, one of them only there to break a false dependency). */
    int32_t c[8][BATCH];
    double q[4][BATCH];             /* the cubic's coefficients */
    double lo[BATCH], hi[BATCH];    /* its Bernstein hull, widened by the rounding margin */
    int32_t klo[BATCH], khi[BATCH]; /* boundaries below lo and below hi: one slot if equal */
} batch;

/* a where m is 0, b where m is all ones: a select by bits, which GCC 12 vectorizes where it
 * takes a conditional for control flow (and then leaves the AVX2 kernels scalar). */
static inline double lane_pick(uint64_t m, double a, double b) {
    uint64_t ua, ub;
    memcpy(&ua, &a, sizeof ua);
    memcpy(&ub, &b, sizeof ub);
    uint64_t r = (ua & ~m) | (ub & m);
    double d;
    memcpy(&d, &r, sizeof d);
    return d;
}

/* The cubics (split_cubic_from_cell), hulls and slots (split_one_slot) of the lanes in use, for
 * the ray P(t) = p0 + t u (grid units); lanes past b->nc up to a whole vector hold stale
 * numbers, computed and ignored. `faces` (a constant): the ray may lie in a cell's far face
 * (the volume's last sample plane, where its cells are the ones below it), and a lerp at a
 * coordinate of exactly 1 is taken from its far end, as split_cubic_from_cell does; without
 * it, the near end's formula alone (bit for bit the same elsewhere), which the other rays take:
 * the selects, taken by every ray, cost 3-4 % of the instructions of a composite frame. */
__attribute__((always_inline)) static inline void batch_lanes(batch *b, const walk_ray *r,
                                                              const double *bd, int nb,
                                                              int corners_are_float, int faces) {
    /* The lanes in use, rounded up to whole vectors of the widest kind (a batch flushed at a
     * ray's end or termination is a third empty on the CT, on average). */
    int n = (b->nc + BATCH_ROUND - 1) / BATCH_ROUND * BATCH_ROUND;
    double X1 = r->v[0], Y1 = r->v[1], Z1 = r->v[2];
    double P0 = r->p0[0], P1 = r->p0[1], P2 = r->p0[2];
    for (int i = 0; i < n; i++) {
        double c[8];
        for (int k = 0; k < 8; k++) {
            float f;
            memcpy(&f, &b->c[k][i], sizeof f);
            c[k] = corners_are_float ? (double)f : (double)b->c[k][i];
        }
        /* The entry point in cell-local coordinates. */
        double t = b->t[i];
        double X0 = P0 + t * X1 - b->cell[0][i], Y0 = P1 + t * Y1 - b->cell[1][i];
        double Z0 = P2 + t * Z1 - b->cell[2][i];
        /* A coordinate exactly 1: that lerp from its far end (all ones), else its near. */
        uint64_t xe = -(uint64_t)(X0 == 1), ye = -(uint64_t)(Y0 == 1), ze = -(uint64_t)(Z0 == 1);
#define PICK(m, a, b) (faces ? lane_pick(m, a, b) : (a))
        double x0 = PICK(xe, X0, 0), y0 = PICK(ye, Y0, 0), z0 = PICK(ze, Z0, 0);
        /* x lerps of the four edges (y, z), as polynomials in s */
        double d00 = c[1] - c[0], d10 = c[3] - c[2], d01 = c[5] - c[4], d11 = c[7] - c[6];
        double g000 = PICK(xe, c[0], c[1]) + d00 * x0, g001 = d00 * X1;
        double g100 = PICK(xe, c[2], c[3]) + d10 * x0, g101 = d10 * X1;
        double g010 = PICK(xe, c[4], c[5]) + d01 * x0, g011 = d01 * X1;
        double g110 = PICK(xe, c[6], c[7]) + d11 * x0, g111 = d11 * X1;
        /* y lerps of the two faces z */
        double D00 = g100 - g000, D01 = g101 - g001;
        double h00 = PICK(ye, g000, g100) + D00 * y0, h02 = D01 * Y1;
        double h01 = PICK(ye, g001, g101) + D00 * Y1 + D01 * y0;
        double D10 = g110 - g010, D11 = g111 - g011;
        double h10 = PICK(ye, g010, g110) + D10 * y0, h12 = D11 * Y1;
        double h11 = PICK(ye, g011, g111) + D10 * Y1 + D11 * y0;
        /* z lerp */
        double E0 = h10 - h00, E1 = h11 - h01, E2 = h12 - h02;
        double q0 = PICK(ze, h00, h10) + E0 * z0, q1 = PICK(ze, h01, h11) + E0 * Z1 + E1 * z0;
        double q2 = PICK(ze, h02, h12) + E1 * Z1 + E2 * z0, q3 = E2 * Z1;
#undef PICK
        b->q[0][i] = q0, b->q[1][i] = q1, b->q[2][i] = q2, b->q[3][i] = q3;
        /* Bernstein coefficients on [0, L] */
        double L = b->L[i];
        double a1 = q1 * L, a2 = q2 * (L * L), a3 = q3 * (L * L * L);
        double b0 = q0, b1 = b0 + a1 * (1.0 / 3), b2 = b1 + (a1 + a2) * (1.0 / 3);
        double b3 = b0 + a1 + a2 + a3;
        double lo = b0 < b1 ? b0 : b1, hi = b0 < b1 ? b1 : b0;
        lo = b2 < lo ? b2 : lo, hi = b2 > hi ? b2 : hi;
        lo = b3 < lo ? b3 : lo, hi = b3 > hi ? b3 : hi;
        double margin = SPLIT_HULL_MARGIN * (fabs(b0) + (hi - lo) + 1);
        b->lo[i] = lo - margin;
        b->hi[i] = hi + margin;
        b->klo[i] = b->khi[i] = 0;
    }
    /* Boundaries below each end of the hull: boundary by boundary, lanes in the inner loop. */
    for (int k = 0; k < nb; k++)
        for (int i = 0; i < n; i++) {
            b->klo[i] += bd[k] < b->lo[i];
            b->khi[i] += bd[k] < b->hi[i];
        }
}

/* One kernel per vector width and corner kind, chosen by the frame (rc_frame.simd, from the
 * CPU at rc_frame_init). Plain dispatch, not target_clones: an ifunc resolver runs before the
 * sanitizers' runtimes are up and crashes the ASan and TSan builds. */
/* GCC vectorizes these loops at -O3 only; clang has no optimize attribute (it vectorizes them
 * at its -O2). */
#if defined(__clang__)
#define KERNEL_ATTRS(...) __attribute__((__VA_ARGS__ noinline))
#else
#define KERNEL_ATTRS(...) __attribute__((__VA_ARGS__ optimize("O3"), noinline))
#endif
#define BATCH_KERNEL(name, is_float, ...)                                                          \
    KERNEL_ATTRS(__VA_ARGS__)                                                                      \
    static void name(batch *b, const walk_ray *r, const double *bd, int nb) {                      \
        batch_lanes(b, r, bd, nb, is_float, 0);                                                    \
    }                                                                                              \
    KERNEL_ATTRS(__VA_ARGS__)                                                                      \
    static void name##_faces(batch *b, const walk_ray *r, const double *bd, int nb) {              \
        batch_lanes(b, r, bd, nb, is_float, 1);                                                    \
    }
BATCH_KERNEL(batch_int_avx512, 0, target("avx512f"), )
BATCH_KERNEL(batch_f32_avx512, 1, target("avx512f"), )
BATCH_KERNEL(batch_int_avx2, 0, target("avx2"), )
BATCH_KERNEL(batch_f32_avx2, 1, target("avx2"), )
BATCH_KERNEL(batch_int_base, 0, )
BATCH_KERNEL(batch_f32_base, 1, )

static void batch_cubics(const rc_frame *f, batch *b, const walk_ray *r) {
    int fl = f->v->type == VOL_F32;
    const double *bd = f->mats.bd;
    int nb = f->mats.nb;
    /* A ray in the volume's last sample plane along an axis it does not move along. */
    const vol *v = f->v;
    int faces = (r->v[0] == 0 && r->p0[0] == v->nx - 1) ||
                (r->v[1] == 0 && r->p0[1] == v->ny - 1) || (r->v[2] == 0 && r->p0[2] == v->nz - 1);
    switch (f->simd) {
    case RC_SIMD_AVX512:
        (faces ? (fl ? batch_f32_avx512_faces : batch_int_avx512_faces)
               : (fl ? batch_f32_avx512 : batch_int_avx512))(b, r, bd, nb);
        return;
    case RC_SIMD_AVX2:
        (faces ? (fl ? batch_f32_avx2_faces : batch_int_avx2_faces)
               : (fl ? batch_f32_avx2 : batch_int_avx2))(b, r, bd, nb);
        return;
    default:
        (faces ? (fl ? batch_f32_base_faces : batch_int_base_faces)
               : (fl ? batch_f32_base : batch_int_base))(b, r, bd, nb);
        return;
    }
}

/* The corners of every queued cell, by lane, from its first sample's index: loaded at flush
 * time, when the prefetches issued at push time have brought their rows in (a cell's corners
 * lie in two rows of two slices: four cache lines a ray going across the volume rarely shares
 * with its previous cell). One switch per batch. */
#define LOAD_CORNERS(T)                                                                            \
    do {                                                                                           \
        for (int i = 0; i < b->nc; i++) {                                                          \
            const T *s = (const T *)v->data + b->id[i];                                            \
            b->c[0][i] = (int32_t)s[0], b->c[1][i] = (int32_t)s[1];                                \
            b->c[2][i] = (int32_t)s[sy], b->c[3][i] = (int32_t)s[sy + 1];                          \
            b->c[4][i] = (int32_t)s[sz], b->c[5][i] = (int32_t)s[sz + 1];                          \
            b->c[6][i] = (int32_t)s[sz + sy], b->c[7][i] = (int32_t)s[sz + sy + 1];                \
        }                                                                                          \
    } while (0)

static void load_corners(const vol *v, batch *b) {
    size_t sy = (size_t)v->nx, sz = (size_t)v->nx * (size_t)v->ny;
    switch (v->type) {
    case VOL_U8:
        LOAD_CORNERS(uint8_t);
        return;
    case VOL_U16:
        LOAD_CORNERS(uint16_t);
        return;
    case VOL_I16:
        LOAD_CORNERS(int16_t);
        return;
    default:
        LOAD_CORNERS(uint32_t); /* the float bits */
        return;
    }
}

/* Lane i of a computed batch: one segment when its hull lies in one slot, else the plan. */
static int complex_done(ray_ctx *x, batch *b, int i, double len) {
    int k = b->klo[i];
    const unsigned char *kind = x->f->slot_kind;
    /* One slot without a varying colour (most complex cells): the segment alone. */
    if (b->khi[i] == k && kind[k] != KIND_VARY)
        return kind[k] == KIND_GAP ? 0 : integ_add(x->I, x->f->mats.slot_mat[k], len);
    split_cubic q = {b->q[0][i], b->q[1][i], b->q[2][i], b->q[3][i]};
    cell_at ca;
    cell_at_set(&ca, b->cell[0][i], b->cell[1][i], b->cell[2][i], b->t[i]);
    if (b->khi[i] == k) return slot_segment(x, &ca, k, &q, 0, len);
    if (b->khi[i] == k + 1 && !x->f->opt.reuse && split_monotone(&q, len)) {
        /* The common split cell: one boundary within the hull, the cubic monotone. It crosses
         * the boundary once or not at all, found from the ends; what split_plan_make and
         * split_solve would find, without their generality (a third of a split cell's cost). */
        double bd = x->f->mats.bd[k], fl = split_eval(&q, len);
        int s0 = k + (bd < q.c0), s1 = k + (bd < fl);
        if (s0 == s1) return slot_segment(x, &ca, s0, &q, 0, len);
        split_crossing c = {0, len, q.c0, fl, (short)k, (signed char)(s1 > s0)};
        double r = split_root(&q, bd, &c);
        r = r < 0 ? 0 : r; /* as split_solve */
        x->st->splits_computed++;
        return slot_segment(x, &ca, s0, &q, 0, r) || slot_segment(x, &ca, s1, &q, r, len);
    }
    return complex_exact(x, b->id[i], &ca, &q, len);
}

/* Computes the batch and integrates its segments in order; empties it. Returns 1 when the ray
 * terminated. */
static int batch_flush(ray_ctx *x, batch *b) {
    int stop = 0;
    if (b->nc) {
        load_corners(x->f->v, b);
        batch_cubics(x->f, b, x->r);
    }
    for (int v = 0; v < b->nv && !stop; v++) {
        int w = b->what[v];
        stop = w >= 0 ? integ_add(x->I, w, b->len[v]) : complex_done(x, b, -1 - w, b->len[v]);
    }
    b->nv = b->nc = 0;
    b->depth = 0;
    return stop;
}

/* A segment of material m (>= 0): integrated now when nothing waits, else queued. */
static inline int batch_segment(ray_ctx *x, batch *b, int m, double len) {
    if (b->nc == 0) return integ_add(x->I, m, len);
    b->what[b->nv] = m;
    b->len[b->nv++] = len;
    /* Once what is queued is sure to stop the ray, stop walking: flush. */
    b->depth += x->f->mats.m[m].extinction * len;
    return b->nv == PENDING || b->depth >= b->room ? batch_flush(x, b) : 0;
}

/* A complex cell, c, met along [t, t + len], its first sample at index id. Exact splitting
 * queues it in the batch; the paper's bisection (with its own rules, reuse included) takes it
 * at once. Returns 1 when the ray terminated. */
static int complex_cell(ray_ctx *x, batch *b, const int c[3], double t, size_t id, double len) {
    if (x->f->opt.split != RC_SPLIT_EXACT) {
        const walk_ray *r = x->r;
        const vol *v = x->f->v;
        float cv[8];
        vol_cell_corners(v, c[0], c[1], c[2], cv);
        double p[3];
        for (int k = 0; k < 3; k++) p[k] = r->p0[k] + t * r->v[k] - c[k];
        split_cubic q;
        split_cubic_from_cell(cv, p, r->v, &q);
        if (batch_flush(x, b)) return 1;
        cell_at ca;
        cell_at_set(&ca, c[0], c[1], c[2], t);
        return complex_bisect(x, id, &ca, &q, len);
    }
    int i = b->nc++;
    /* The ray stops once what is queued reaches this (batch_segment); while cells are queued
     * nothing is integrated, so it is taken once per batch, not per segment. */
    if (i == 0) b->room = x->I->stop - integ_depth(x->I);
    const char *s0 = (const char *)x->f->v->data + id * b->es;
    __builtin_prefetch(s0);
    __builtin_prefetch(s0 + b->sy);
    __builtin_prefetch(s0 + b->sz);
    __builtin_prefetch(s0 + b->sz + b->sy);
    if (b->grads) {
        /* Shaded: the cell's entry in the tile's table of corner gradients, which its pieces
         * look up at flush time (4 lines; a lookup that waited for them sat on the path to
         * the table's hit-or-miss branch). */
        const char *g = (const char *)grad_entry(x->scratch, id);
        for (size_t o = 0; o < sizeof(struct rc_grad); o += 64) __builtin_prefetch(g + o);
    }
    b->cell[0][i] = c[0], b->cell[1][i] = c[1], b->cell[2][i] = c[2];
    b->id[i] = id;
    b->t[i] = t;
    b->L[i] = len;
    b->what[b->nv] = -1 - i;
    b->len[b->nv++] = len;
    return b->nc == BATCH || b->nv == PENDING ? batch_flush(x, b) : 0;
}

/* Outcome of a cell walk. */
enum { CELLS_END = 0, CELLS_STOP = 1, CELLS_BRICK = 2 };

/* One axis of the cell walk, kept in locals (registers) rather than walk.h's arrays: indexed by
 * the axis, those went through memory on every step, a store and a reload on the loop's
 * critical path. The arithmetic is walk_start's and walk_next's, so the cells and parameters
 * are the same. It is walk.h's walk_ax with the index strides beside it, flat: with a walk_ax
 * nested in it the compiler's code for the loop took 1.3-1.7 % more instructions. */
typedef struct cell_axis {
    double tn, dt; /* the next crossing, and the step between crossings */
    int c, step, lim;
    long ds, dl, db; /* what a step adds to the sample, class-byte and brick indices */
} cell_axis;

/* What a ray's cell walks share: everything but where each starts, set once per ray (a ray
 * enters a mixed brick from a brick that is not mixed again and again where it crosses a thin
 * surface, and walk_begin's set-up per entry came to a quarter of the walk's instructions on
 * the CT). */
typedef struct cell_ray {
    cell_axis a[3]; /* all but tn and c */
    int n[3];       /* cells per axis */
    size_t nbricks; /* bricks in the class table */
} cell_ray;

static void cell_ray_set(cell_ray *cr, const walk_ray *r, const vol *v, const cls_table *C) {
    long ds[3] = {1, v->nx, (long)v->nx * v->ny}, dl[3] = {1, VOL_BRICK, VOL_BRICK * VOL_BRICK};
    long db[3] = {1, C->bx, (long)C->bx * C->by};
    cr->n[0] = v->nx - 1, cr->n[1] = v->ny - 1, cr->n[2] = v->nz - 1;
    cr->nbricks = (size_t)C->bx * C->by * C->bz;
    for (int k = 0; k < 3; k++) {
        int s = r->v[k] > 0 ? 1 : r->v[k] < 0 ? -1 : 0;
        /* The walk may leave the brick it starts in: its limits are the volume's. */
        double dt = s > 0 ? r->inv[k] : s < 0 ? -r->inv[k] : 0;
        int lim = s > 0 ? cr->n[k] : s < 0 ? -1 : 0x7fffffff;
        cr->a[k] = (cell_axis){0, dt, 0, s, lim, s * ds[k], s * dl[k], s * db[k]};
    }
}

/* Steps along axis a into the next cell: 0 inside the brick, 1 into another brick, 2 off the
 * volume. *t becomes the crossing. */
__attribute__((always_inline)) static inline int cell_step(cell_axis *a, double *t, size_t *id,
                                                           long *li, size_t *bi) {
    int old = a->c;
    *t = a->tn;
    a->tn += a->dt;
    a->c += a->step;
    if (a->c == a->lim) return 2;
    *id += (size_t)a->ds;
    if ((a->c >> 2) == (old >> 2)) {
        *li += a->dl;
        return 0;
    }
    *bi += (size_t)a->db;
    return 1;
}

/* The class bytes of the bricks a ray may enter next from brick bi (one step along each axis it
 * moves on), asked of the caches ahead: a brick's 64 bytes are one line the walk otherwise
 * waits for at its first cell (the CT's classes are 7 MB, beyond the core's own caches). */
static inline void prefetch_next_bricks(const cls_table *C, const cell_ray *cr, size_t bi) {
    for (int k = 0; k < 3; k++) {
        size_t nb = bi + (size_t)cr->a[k].db;
        if (nb < cr->nbricks) __builtin_prefetch(C->cell + nb * CLS_CELLS);
    }
}

/* The cell walk from parameter t in mixed brick b (index bi) until t1, the volume's end, early
 * termination, or the entry into a brick that is not mixed: then *t and bc[] say where and
 * which (CELLS_BRICK). Segments may still wait in the batch when it returns. */
static int walk_cells(ray_ctx *x, batch *bt, const cell_ray *cr, double *t, int bc[3], size_t bi,
                      double t1) {
    cls_table *C = x->f->cls;
    const walk_ray *r = x->r;
    const signed char *slot_mat = x->f->mats.slot_mat;
    const unsigned char *kind_of = x->f->slot_kind, *walk_in = x->f->brick_cells;
    cell_axis a0 = cr->a[0], a1 = cr->a[1], a2 = cr->a[2];
    cell_axis *A[3] = {&a0, &a1, &a2};
    double tc = *t; /* where the current cell starts */
    for (int k = 0; k < 3; k++) {
        /* The entry cell, clamped into the brick, and the next crossing: walk_begin's and
         * walk_start's arithmetic at scale 1. */
        int lo = bc[k] * VOL_BRICK, n = cr->n[k];
        int hi = lo + VOL_BRICK < n ? lo + VOL_BRICK - 1 : n - 1;
        double p = r->p0[k] + tc * r->v[k];
        p = p < lo - 1.0 ? lo - 1.0 : p > hi + 1.0 ? hi + 1.0 : p;
        int f = walk_floor(p), c = f < lo ? lo : f > hi ? hi : f;
        if (r->v[k] < 0 && c > lo && (double)c == p) c--;
        cell_axis *a = A[k];
        a->c = c;
        a->tn = a->step > 0   ? (c + 1) * 1.0 * r->inv[k] + r->phase[k]
                : a->step < 0 ? c * 1.0 * r->inv[k] + r->phase[k]
                              : INFINITY;
    }
    const unsigned char *cells = cls_brick_cells(C, bi, x->scratch->cells);
    prefetch_next_bricks(C, cr, bi);
    long li = cls_cell_index(a0.c, a1.c, a2.c);
    size_t id = vol_index(x->f->v, a0.c, a1.c, a2.c);
    /* The cells' counts in locals, added to the stats once per walk: an increment through
     * x->st was a load and a store per cell that the compiler could not keep in a register. */
    uint64_t nblank = 0, nvoxel = 0, ncomplex = 0;
    int out;
    for (;;) {
        /* walk_pick's choice, written out: through the call, GCC's code for this loop took
         * 1.3 % more instructions (CT ortho at 200²). */
        int ax = a0.tn <= a1.tn ? (a0.tn <= a2.tn ? 0 : 2) : (a1.tn <= a2.tn ? 1 : 2);
        double tx = ax == 0 ? a0.tn : ax == 1 ? a1.tn : a2.tn;
        double te = tx < t1 ? tx : t1;
        double len = te - tc;
        if (len > 0) {
            unsigned k = cells[li];
            int kind = k == CLS_MIXED ? KIND_VARY : kind_of[k];
            if (kind == KIND_GAP) {
                nblank++;
            } else if (kind == KIND_FLAT) {
                nvoxel++;
                if (batch_segment(x, bt, slot_mat[k], len)) {
                    out = CELLS_STOP;
                    break;
                }
            } else {
                int c[3] = {a0.c, a1.c, a2.c};
                ncomplex++;
                if (complex_cell(x, bt, c, tc, id, len)) { /* the cubic decides */
                    out = CELLS_STOP;
                    break;
                }
            }
        }
        if (te >= t1) {
            out = CELLS_END;
            break;
        }
        int moved = ax == 0   ? cell_step(&a0, &tc, &id, &li, &bi)
                    : ax == 1 ? cell_step(&a1, &tc, &id, &li, &bi)
                              : cell_step(&a2, &tc, &id, &li, &bi);
        if (moved == 0) continue;
        if (moved == 2) {
            out = CELLS_END;
            break;
        }
        /* Into the next brick along ax. */
        if (!walk_in[C->brick[bi]]) {
            *t = tc;
            bc[0] = a0.c / VOL_BRICK, bc[1] = a1.c / VOL_BRICK, bc[2] = a2.c / VOL_BRICK;
            out = CELLS_BRICK;
            break;
        }
        cells = cls_brick_cells(C, bi, x->scratch->cells);
        prefetch_next_bricks(C, cr, bi);
        li = cls_cell_index(a0.c, a1.c, a2.c);
    }
    x->st->cells_blank += nblank, x->st->cells_voxel += nvoxel, x->st->cells_complex += ncomplex;
    return out;
}

/* The least brick distance that a ray leaps from. A leap restarts the brick walk where it lands
 * (walk_begin: a floor and a clamp per axis, on the critical path), which costs about what 3-4
 * brick steps did, and from a distance of 2 or 3 it passes only 1 to 6 bricks. Measured against
 * leaping from 2 (bench/ab.py, 1 thread, 512²): CT ortho 0.95, CT perspective 0.95-0.96,
 * ct-head-bone 0.94, the MRI scenes 0.98-1.03 (noise); then from 6 no better than from 4. Once
 * the brick walk kept its state in registers (a brick step cheaper, a restart not), from 6
 * against 4, two runs: CT ortho 0.938 / 0.974, CT perspective 0.964 / 0.996, ct-head-bone
 * 0.980 / 0.939, the MRI scenes 0.98-1.00; from 8 about the same (0.96-0.98 on the CT). */
#define LEAP_MIN 6

/* The walk of rc_coherent_ray, leaving segments in the batch. The brick walk's per-axis state
 * is held in locals (walk.h's walk_ax) and the brick's index follows it by additions, as in the
 * cell walk: walk's arrays went through memory at every brick step, and the index took two
 * multiplications. A (re)start (walk_begin, walk_start: after a leap, after a cell walk) loads
 * them from a walk; the units and parameters are walk.h's. */
static int coherent_walk(ray_ctx *x, batch *bt, double t0, double t1) {
    const cls_table *C = x->f->cls;
    const signed char *slot_mat = x->f->mats.slot_mat;
    const unsigned char *walk_in = x->f->brick_cells;
    int lo[3] = {0, 0, 0}, hi[3] = {C->bx - 1, C->by - 1, C->bz - 1};
    cell_ray cr;
    cell_ray_set(&cr, x->r, x->f->v, C);
    uint64_t nskipped = 0, nuniform = 0, nmixed = 0, nleaps = 0;
    int out = 0;
    walk w;
    walk_begin(&w, x->r, t0, VOL_BRICK, lo, hi);
restart:;
    walk_ax a0 = walk_ax_of(&w, 0), a1 = walk_ax_of(&w, 1), a2 = walk_ax_of(&w, 2);
    long d0 = cr.a[0].db, d1 = cr.a[1].db, d2 = cr.a[2].db; /* a brick step along each axis */
    size_t bi = ((size_t)a2.c * C->by + a1.c) * C->bx + a0.c;
    double t = w.t;
    for (;;) {
        int ax = walk_pick(a0.tn, a1.tn, a2.tn);
        double tx = ax == 0 ? a0.tn : ax == 1 ? a1.tn : a2.tn;
        double te = tx < t1 ? tx : t1;
        if (te > t) {
            unsigned cls = C->brick[bi];
            if (walk_in[cls]) { /* mixed, or varying along the ray */
                nmixed++;
                int b[3] = {a0.c, a1.c, a2.c};
                double tc = t;
                int o = walk_cells(x, bt, &cr, &tc, b, bi, t1);
                if (o != CELLS_BRICK) {
                    out = o == CELLS_STOP;
                    break;
                }
                walk_start(&w, x->r, tc, VOL_BRICK, b, lo, hi);
                goto restart;
            }
            int m = slot_mat[cls]; /* a material, or MAT_GAP */
            if (m >= 0)
                nuniform++;
            else
                nskipped++;
            /* The bricks within distance - 1 are all of this brick's kind: one segment to
             * where the ray leaves them, when that passes enough bricks to pay for the walk's
             * restart there (LEAP_MIN). */
            int d = C->dist[bi];
            double tl = te;
            if (d >= LEAP_MIN) {
                int c[3] = {a0.c, a1.c, a2.c};
                tl = walk_leap_exit(x->r, c, d, VOL_BRICK);
            }
            if (tl > te) {
                nleaps++;
                if (tl > t1) tl = t1;
                if (m >= 0 && batch_segment(x, bt, m, tl - t)) {
                    out = 1;
                    break;
                }
                if (tl >= t1) break;
                walk_begin(&w, x->r, tl, VOL_BRICK, lo, hi);
                goto restart;
            }
            if (m >= 0 && batch_segment(x, bt, m, te - t)) {
                out = 1;
                break;
            }
        }
        if (te >= t1) break;
        int in = ax == 0   ? (bi += (size_t)d0, walk_ax_next(&a0, &t))
                 : ax == 1 ? (bi += (size_t)d1, walk_ax_next(&a1, &t))
                           : (bi += (size_t)d2, walk_ax_next(&a2, &t));
        if (!in) break;
    }
    rc_stats *st = x->st;
    st->bricks_skipped += nskipped, st->bricks_uniform += nuniform;
    st->bricks_complex += nmixed, st->bricks_leaps += nleaps;
    return out;
}

int rc_coherent_ray(ray_ctx *x, double t0, double t1) {
    const vol *v = x->f->v;
    batch bt;
    bt.nv = bt.nc = 0;
    bt.depth = 0;
    bt.es = vol_type_size(v->type);
    bt.sy = (size_t)v->nx * bt.es, bt.sz = bt.sy * (size_t)v->ny;
    bt.grads = x->f->opt.shading.on || x->f->mats.ngrad;
    if (coherent_walk(x, &bt, t0, t1)) return 1;
    return batch_flush(x, &bt);
}
