/* Cartilage contact pressure: a C port of the force match of shoulder.pressure. See shoulder.h.
 *
 * sh_pressure_evaluate is shoulder.pressure._evaluate (the elastic foundation at one head
 * centre H: pressure, force and its exact Jacobian); sh_pressure_match is the force match of
 * contact_pressure(..., force_N=F) after its off-cap check: the bracket at 90 % strain, the
 * safeguarded 1-D Newton along u = −F/|F|, then _newton on the three coordinates of H;
 * sh_pressure_summary is the sums of _record. Same algorithm, same constants, same stopping
 * rules as the numpy reference. The pressures are the reference's to rounding (the linear law's
 * bit for bit, with numpy's order of |x − H|²); the sums run node by node, in another order than
 * numpy's BLAS, so forces and Jacobians agree to rounding and the Newton iterates to the last digits.
 *
 * The foundation, for node i at x_i (from O) with unit normal u_i and area A_i:
 *
 *     δ_i = r_H − |x_i − H|,  ε_i = min(δ_i / h, 0.9),  p_i = p(ε_i)   (δ_i > 0; else p_i = 0)
 *     F = −Σ p_i A_i u_i,  ∂F/∂H = −Σ A_i p'(ε_i) / (h |x_i − H|) u_i (x_i − H)ᵀ
 *
 * with the layer laws of CartilageLayers.pressure (λ = 1 − ε, ' = d/dε):
 *
 *     linear       p = M ε,                      p' = M
 *     neo-Hookean  p = 2 C10 (λ⁻² − λ),          p' = 2 C10 (2 λ⁻³ + 1)
 *     exponential  p = −2 (A αβ E − B αβ / 2),   p' = 2 αβ (A' E + A E' − B' / 2),
 *                  A = λ − λ⁻², B = λ − λ⁻³, E = exp(β (2/λ + λ² − 3)).
 *
 * Speed. A force match costs six to ten evaluations of the foundation and one Jacobian fewer (one
 * that runs out of Newton iterations: 165-180 and 64), each a plain loop over the nodes. The loops
 * do no more than they must:
 * - the nodes go in runs of BLOCK, each in a ball (sh_pressure_balls): a run whose ball is farther
 *   than r_H + its radius from H is skipped whole;
 * - a node clearly beyond r_H skips the square root;
 * - the force pass lists the nodes in contact (with p, A p' and |x − H|), so the Jacobian and the
 *   pressure go over those alone, and the Jacobian is computed only where the iteration uses it
 *   (not at rejected line-search points, not at the converged one);
 * - the bracket's top is the 1-D Newton's first point, which is the 3-D Newton's start where the
 *   1-D iteration converges: each point is evaluated once.
 * Both tests pay: the 51 matches of the 100-frame clearance abduction of
 * docs/stability_and_pressure.md ("Speed"; 1135 force passes, 592 Jacobians, some 350 of the
 * 1728 nodes in contact) take 3.6-3.7 ms, 4.4 ms without the balls, 4.2 ms without the test
 * before the square root, 6.8 ms without either (medians of a C loop over them). Most of what
 * is left is the square root and the division δ / h of each node in contact.
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "shoulder.h"

/* Constants of the reference (shoulder/pressure.py). */
#define MAX_STRAIN 0.9  /* _MAX_STRAIN: the strain is capped here, and the bracket ends here */
#define BRACKET_ITER 60 /* 1-D safeguarded Newton along u */
#define BRACKET_TOL 1e-3 /* ... to this relative force magnitude */
#define STEP_CAP 0.25   /* the 3-D Newton step is at most this many layer thicknesses */
#define HALVINGS 30     /* line search: halve the step until the residual falls */

#define SVD_SWEEPS 30 /* one-sided Jacobi sweeps of the 3×3 least squares (it needs ≤ 6) */
#define BLOCK SH_PRESSURE_BLOCK /* nodes per ball of the pruning test */

/* ---------------------------------------------------------------- the foundation */

typedef struct {
    int64_t m;
    const double *x[3]; /* node positions, one row per coordinate */
    const double *u[3]; /* unit normals */
    const double *areas;
    const double *balls; /* per run of BLOCK nodes: the centre (3) and radius (1) of a ball holding them */
    int64_t n_blocks;
    double head_radius, thickness;
    int64_t law;
    double k1, k2;
    /* The last force_pass: its H, and the n_on nodes in contact there (δ > 0), with their p, A p' and |x − H|. */
    double at[3];
    int64_t n_on, *on;
    double *p, *w, *d;
    void *memory; /* on, p, w, d (and the balls if computed here): one allocation */
} foundation;

static inline double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static inline double norm3(const double *a) { return sqrt(dot3(a, a)); }

/* p(ε) and dp/dε of one strain ε ≤ MAX_STRAIN of the hyperelastic laws (CartilageLayers.pressure). */
static void hyperelastic(const foundation *f, double ec, double *p, double *dp)
{
    const double lam = 1.0 - ec;
    if (f->law == SH_LAW_NEO_HOOKEAN) {
        const double c2 = 2.0 * f->k1;
        *p = c2 * (pow(lam, -2.0) - lam);
        *dp = c2 * (2.0 * pow(lam, -3.0) + 1.0);
        return;
    }
    const double beta = f->k2, ab = f->k1 * beta, lam2 = lam * lam;
    const double A = lam - pow(lam, -2.0), dA = 1.0 + 2.0 * pow(lam, -3.0);
    const double E = exp(beta * (2.0 / lam + lam2 - 3.0));
    const double dE = E * beta * (-2.0 / lam2 + 2.0 * lam);
    const double B = lam - pow(lam, -3.0), dB = 1.0 + 3.0 * pow(lam, -4.0);
    *p = -2.0 * (A * ab * E - B * ab / 2.0);
    *dp = 2.0 * ab * (dA * E + A * dE - dB / 2.0);
}

void sh_pressure_balls(int64_t m, const double *points, double *balls)
{
    for (int64_t b = 0; b < (m + BLOCK - 1) / BLOCK; b++) {
        const int64_t i0 = b * BLOCK, i1 = i0 + BLOCK < m ? i0 + BLOCK : m;
        double *ball = balls + 4 * b, rad2 = 0.0;
        for (int j = 0; j < 3; j++) {
            double s = 0.0;
            for (int64_t i = i0; i < i1; i++) s += points[j * m + i];
            ball[j] = s / (double)(i1 - i0);
        }
        for (int64_t i = i0; i < i1; i++) {
            const double d[3] = {points[i] - ball[0], points[m + i] - ball[1], points[2 * m + i] - ball[2]};
            if (dot3(d, d) > rad2) rad2 = dot3(d, d);
        }
        ball[3] = sqrt(rad2);
    }
}

/* f for the mesh and law, with its scratch and the pruning balls (computed here if balls is NULL);
 * 0 if out of memory. */
static int foundation_init(foundation *f, int64_t m, const double *points, const double *normals, const double *areas,
                           const double *balls, double head_radius, double thickness, int64_t law, double k1, double k2)
{
    f->m = m, f->areas = areas;
    for (int j = 0; j < 3; j++) f->x[j] = points + j * m, f->u[j] = normals + j * m;
    f->head_radius = head_radius, f->thickness = thickness;
    f->law = law, f->k1 = k1, f->k2 = k2;
    f->n_blocks = (m + BLOCK - 1) / BLOCK;
    f->memory = malloc((size_t)(3 * m + (balls ? 0 : 4 * f->n_blocks)) * sizeof(double) + (size_t)m * sizeof(int64_t));
    if (!f->memory) return 0;
    f->p = f->memory, f->w = f->p + m, f->d = f->w + m;
    f->on = (int64_t *)(f->d + m);
    f->n_on = 0;
    if (!balls) {
        double *own = (double *)(f->on + m);
        sh_pressure_balls(m, points, own);
        balls = own;
    }
    f->balls = balls;
    return 1;
}

/* The force (3) at H; in f, the nodes in contact, for jacobian_pass and pressure_out. */
static void force_pass(foundation *f, const double *H, double *force)
{
    const double *X = f->x[0], *Y = f->x[1], *Z = f->x[2], *U = f->u[0], *V = f->u[1], *W = f->u[2], *A = f->areas;
    const double H0 = H[0], H1 = H[1], H2 = H[2], rh = f->head_radius, h = f->thickness, M = f->k1;
    const double far2 = rh * rh * (1.0 + 1e-12); /* |x − H|² beyond this: δ < 0 for sure */
    const int linear = f->law == SH_LAW_LINEAR;
    int64_t *on = f->on, n = 0;
    double *P = f->p, *Wp = f->w, *D = f->d, F0 = 0.0, F1 = 0.0, F2 = 0.0;
    for (int64_t b = 0; b < f->n_blocks; b++) {
        /* No node of a ball whose centre is farther than r_H + its radius from H touches the head; the
         * enlargement (1e-9 relative) covers the rounding of the ball and of the nodes' own test. */
        const double *ball = f->balls + 4 * b, e[3] = {ball[0] - H0, ball[1] - H1, ball[2] - H2};
        const double reach = (rh + ball[3]) * (1.0 + 1e-9) + 1e-12;
        if (dot3(e, e) >= reach * reach) continue;
        const int64_t end = (b + 1) * BLOCK < f->m ? (b + 1) * BLOCK : f->m;
        for (int64_t i = b * BLOCK; i < end; i++) {
            const double r0 = X[i] - H0, r1 = Y[i] - H1, r2 = Z[i] - H2;
            const double d2 = (r0 * r0 + r2 * r2) + r1 * r1; /* in the order of numpy's einsum("ij,ij->i") */
            if (d2 >= far2) continue; /* clearly beyond r_H: no square root */
            const double dist = sqrt(d2), delta = rh - dist;
            if (!(delta > 0.0)) continue;
            const double strain = delta / h, ec = strain < MAX_STRAIN ? strain : MAX_STRAIN;
            double p, dp;
            if (linear) p = M * ec, dp = M;
            else hyperelastic(f, ec, &p, &dp);
            const double pa = p * A[i];
            F0 += pa * U[i], F1 += pa * V[i], F2 += pa * W[i];
            on[n] = i, P[n] = p, Wp[n] = A[i] * dp, D[n] = dist;
            n++;
        }
    }
    f->n_on = n;
    f->at[0] = H0, f->at[1] = H1, f->at[2] = H2;
    force[0] = -F0, force[1] = -F1, force[2] = -F2;
}

/* ∂F/∂H (3×3, row-major) at the H of the last force_pass: −Σ u qᵀ over its nodes in contact,
 * q = k (x − H), k = A p' / (h |x − H|), as the reference computes them. */
static void jacobian_pass(const foundation *f, double *J)
{
    const double *X = f->x[0], *Y = f->x[1], *Z = f->x[2], *U = f->u[0], *V = f->u[1], *W = f->u[2];
    const double H0 = f->at[0], H1 = f->at[1], H2 = f->at[2], h = f->thickness;
    double J00 = 0.0, J01 = 0.0, J02 = 0.0, J10 = 0.0, J11 = 0.0, J12 = 0.0, J20 = 0.0, J21 = 0.0, J22 = 0.0;
    for (int64_t n = 0; n < f->n_on; n++) {
        const int64_t i = f->on[n];
        const double k = f->w[n] / (h * f->d[n]);
        const double q0 = (X[i] - H0) * k, q1 = (Y[i] - H1) * k, q2 = (Z[i] - H2) * k;
        J00 += U[i] * q0, J01 += U[i] * q1, J02 += U[i] * q2;
        J10 += V[i] * q0, J11 += V[i] * q1, J12 += V[i] * q2;
        J20 += W[i] * q0, J21 += W[i] * q1, J22 += W[i] * q2;
    }
    J[0] = -J00, J[1] = -J01, J[2] = -J02;
    J[3] = -J10, J[4] = -J11, J[5] = -J12;
    J[6] = -J20, J[7] = -J21, J[8] = -J22;
}

/* The pressure (m) of the last force_pass. */
static void pressure_out(const foundation *f, double *p)
{
    memset(p, 0, (size_t)f->m * sizeof(double));
    for (int64_t n = 0; n < f->n_on; n++) p[f->on[n]] = f->p[n];
}

/* ---------------------------------------------------------------- the force match */

/* The least-squares solution x of J x = b of least norm (numpy.linalg.lstsq with rcond=None:
 * singular values at or below 3 ε σ_max count as zero), by one-sided Jacobi: rotate the columns of
 * A = J (accumulating V) until they are orthogonal, A = U Σ, then x = V Σ⁺ Uᵀ b. */
static void lstsq3(const double *J, const double *b, double *x)
{
    double A[3][3], V[3][3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}; /* A[c]: column c */
    for (int c = 0; c < 3; c++)
        for (int r = 0; r < 3; r++) A[c][r] = J[3 * r + c];
    for (int sweep = 0; sweep < SVD_SWEEPS; sweep++) {
        int rotated = 0;
        for (int pc = 0; pc < 2; pc++)
            for (int qc = pc + 1; qc < 3; qc++) {
                const double al = dot3(A[pc], A[pc]), be = dot3(A[qc], A[qc]), ga = dot3(A[pc], A[qc]);
                if (!(fabs(ga) > DBL_EPSILON * sqrt(al * be))) continue;
                rotated = 1;
                const double zeta = (be - al) / (2.0 * ga);
                const double t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                const double cs = 1.0 / sqrt(1.0 + t * t), sn = cs * t;
                for (int r = 0; r < 3; r++) {
                    const double ap = A[pc][r], aq = A[qc][r];
                    A[pc][r] = cs * ap - sn * aq, A[qc][r] = sn * ap + cs * aq;
                    const double vp = V[pc][r], vq = V[qc][r];
                    V[pc][r] = cs * vp - sn * vq, V[qc][r] = sn * vp + cs * vq;
                }
            }
        if (!rotated) break;
    }
    double sigma[3], smax = 0.0;
    for (int c = 0; c < 3; c++) {
        sigma[c] = norm3(A[c]);
        if (sigma[c] > smax) smax = sigma[c];
    }
    x[0] = x[1] = x[2] = 0.0;
    for (int c = 0; c < 3; c++) {
        if (!(sigma[c] > 3.0 * DBL_EPSILON * smax)) continue;
        const double w = dot3(A[c], b) / (sigma[c] * sigma[c]); /* (u_c · b) / σ_c, u_c = A[c] / σ_c */
        for (int r = 0; r < 3; r++) x[r] += w * V[c][r];
    }
}

static int64_t match(foundation *f, double clearance, const double *F, double tolerance, int64_t max_iterations,
                     double *H, int64_t *iterations, double *p, double *force)
{
    const double h = f->thickness, magnitude = norm3(F);
    const double u[3] = {-F[0] / magnitude, -F[1] / magnitude, -F[2] / magnitude};
    double J[9];
    *iterations = 0;

    /* The bracket [0, 0.9 h] of the overlap s along u: the force at its top must reach |F|. */
    double lo = 0.0, hi = MAX_STRAIN * h, s = hi;
    for (int j = 0; j < 3; j++) H[j] = u[j] * (clearance + hi);
    force_pass(f, H, force);
    if (norm3(force) < magnitude) return SH_PRESSURE_STRAIN;

    /* Safeguarded Newton on |F(u (c + s))| = |F| in [lo, hi]. Its first point is the bracket's top,
     * evaluated above; H and force (and f's record) always hold the last point evaluated. */
    int at_s = 1;
    for (int it = 0; it < BRACKET_ITER; it++) {
        if (it > 0) {
            for (int j = 0; j < 3; j++) H[j] = u[j] * (clearance + s);
            force_pass(f, H, force);
        }
        at_s = 1;
        const double nf = norm3(force), g = nf - magnitude;
        if (fabs(g) <= BRACKET_TOL * magnitude) break;
        if (g < 0) lo = s;
        else hi = s;
        jacobian_pass(f, J);
        const double Ju[3] = {J[0] * u[0] + J[1] * u[1] + J[2] * u[2], J[3] * u[0] + J[4] * u[1] + J[5] * u[2],
                              J[6] * u[0] + J[7] * u[1] + J[8] * u[2]};
        const double slope = dot3(force, Ju) / fmax(nf, 1e-300);
        const double s_new = slope > 0 ? s - g / slope : 0.5 * (lo + hi);
        s = (lo < s_new && s_new < hi) ? s_new : 0.5 * (lo + hi);
        at_s = 0;
    }
    if (!at_s) { /* the iterations ran out: the start is the last s, not yet evaluated */
        for (int j = 0; j < 3; j++) H[j] = u[j] * (clearance + s);
        force_pass(f, H, force);
    }

    /* Newton on H until |F(H) − F| ≤ tolerance |F|: steps of at most STEP_CAP h, halved until the
     * residual falls (HALVINGS times at most). The Jacobian is needed only where a step starts. */
    double r[3] = {force[0] - F[0], force[1] - F[1], force[2] - F[2]};
    for (int64_t iteration = 1; iteration <= max_iterations; iteration++) {
        const double nr = norm3(r);
        if (nr <= tolerance * magnitude) {
            *iterations = iteration;
            if (p) pressure_out(f, p);
            return SH_PRESSURE_CONVERGED;
        }
        jacobian_pass(f, J);
        const double minus_r[3] = {-r[0], -r[1], -r[2]};
        double step[3], Hs[3], Fs[3];
        lstsq3(J, minus_r, step);
        const double ns = norm3(step);
        if (ns > STEP_CAP * h) {
            const double scale = STEP_CAP * h / ns;
            for (int j = 0; j < 3; j++) step[j] *= scale;
        }
        int descent = 0;
        for (int k = 0; k < HALVINGS && !descent; k++) {
            for (int j = 0; j < 3; j++) Hs[j] = H[j] + step[j];
            force_pass(f, Hs, Fs);
            const double e[3] = {Fs[0] - F[0], Fs[1] - F[1], Fs[2] - F[2]};
            if (norm3(e) < nr) descent = 1;
            else
                for (int j = 0; j < 3; j++) step[j] *= 0.5;
        }
        if (!descent) return SH_PRESSURE_STALLED; /* H, force: the last iterate (f's record: a rejected point) */
        memcpy(H, Hs, sizeof Hs), memcpy(force, Fs, sizeof Fs);
        for (int j = 0; j < 3; j++) r[j] = force[j] - F[j];
    }
    return SH_PRESSURE_STALLED;
}

/* ---------------------------------------------------------------- entry points */

int64_t sh_pressure_evaluate(int64_t m, const double *points, const double *normals, const double *areas,
                             const double *balls, double head_radius, double thickness, int64_t law, double k1,
                             double k2, const double *H, double *p, double *force, double *J)
{
    foundation f;
    if (!foundation_init(&f, m, points, normals, areas, balls, head_radius, thickness, law, k1, k2))
        return SH_PRESSURE_NO_MEMORY;
    force_pass(&f, H, force);
    jacobian_pass(&f, J);
    pressure_out(&f, p);
    free(f.memory);
    return 0;
}

int64_t sh_pressure_match(int64_t m, const double *points, const double *normals, const double *areas,
                          const double *balls, double head_radius, double thickness, int64_t law, double k1, double k2,
                          double clearance, const double *F, double tolerance, int64_t max_iterations,
                          double *H, int64_t *iterations, double *p, double *force)
{
    foundation f;
    if (!foundation_init(&f, m, points, normals, areas, balls, head_radius, thickness, law, k1, k2))
        return SH_PRESSURE_NO_MEMORY;
    const int64_t status = match(&f, clearance, F, tolerance, max_iterations, H, iterations, p, force);
    free(f.memory);
    return status;
}

void sh_pressure_summary(int64_t m, const double *points, const double *areas, const uint8_t *outer, const double *p,
                         double *out)
{
    double total = 0.0, g0 = 0.0, g1 = 0.0, g2 = 0.0, peak = 0.0, area = 0.0;
    int edge = 0;
    for (int64_t i = 0; i < m; i++) {
        const double pi = p[i];
        if (pi == 0.0) continue;
        const double pa = pi * areas[i];
        total += pa;
        g0 += pa * points[i], g1 += pa * points[m + i], g2 += pa * points[2 * m + i];
        if (pi > peak) peak = pi;
        if (pi > 0.0) {
            area += areas[i];
            if (outer[i]) edge = 1;
        }
    }
    out[0] = total, out[1] = g0, out[2] = g1, out[3] = g2;
    out[4] = peak, out[5] = area, out[6] = edge;
}
