/* The ellipsoid wrap: a C port of shoulder.wrapping.wrap_ellipsoid. See shoulder.h.
 *
 * The method is the reference's (docs/wrapping.md, "The ellipsoid"); this file works
 * one row at a time instead of on stacked arrays, so the algebra is written out per
 * node, but the unknowns, the discretisation, the objective, the Newton safeguards and
 * the stopping rule are the same, and so are the results (to the Newton tolerance).
 *
 * Summary of the geometry. D = diag(radii) maps the unit sphere onto the ellipsoid, so in
 * the "mapped picture" P' = D⁻¹P, S' = D⁻¹S the obstacle is the unit ball and a segment
 * stays a segment. Take the frame e1 = P'/|P'|, e2 in the plane (0, P', S') toward S',
 * e3 = e1 × e2, and the spherical coordinates
 *
 *     w(λ, β) = (cos β cos λ, cos β sin λ, sin β)      (in that frame).
 *
 * The surface curve is x(t) = M w(λ(t), β(t)), t ∈ [0, 1], M = D [e1 e2 e3] (columns
 * m1, m2, m3), with λ linear in t (from λ1 to λ2) and β the polynomial interpolating its
 * values β_0 … β_{N-1} at the N Chebyshev–Lobatto nodes t_q. Its length is the
 * Clenshaw–Curtis sum Σ_q c_q |x'(t_q)|, x' = M (d w_λ + b w_β), d = λ2 − λ1, b = β'(t_q)
 * from the Chebyshev differentiation matrix.
 *
 * The ends: the tangent point T1 lies on P's horizon, the circle of points of the unit
 * sphere seen from P' at grazing incidence, w·P̂' = cos α_p with cos α_p = 1/|P'|. At an
 * angle μ round that circle, T1 = cos α_p e1 + sin α_p (cos μ e2 + sin μ e3), i.e.
 *
 *     λ1 = atan(tan α_p cos μ),   β_0 = asin(sin α_p sin μ),
 *
 * and alike at S (angle ν; measured from S' toward P', hence λ2 = φ − atan(tan α_s cos ν),
 * φ the longitude of S'). The straight parts are then tangent by construction (an affine
 * map keeps tangency) and never cut the ellipsoid. The unknowns are
 * z = (μ, ν, β_1 … β_{N-2}); z = 0 is the plane section through P, S and the centre.
 *
 * The straight part from P is T1 − P = M [(cos α_p − 1/cos α_p) e1 + sin α_p (cos μ e2 +
 * sin μ e3)] (in frame coordinates P' = e1/cos α_p), whose squared length is a quadratic
 * form m·G m in m = (1, cos μ, sin μ), G the Gram matrix of the three mapped vectors;
 * the same at S.
 *
 * Newton minimises the total length |T1 − P| + arc + |S − T2| in z with its analytic
 * gradient and Hessian: per node the integrand |V|, V = x'(t_q), is a function of four
 * local unknowns u = (λ_q, β_q, d, b_q), linear in y = (λ1, λ2, β_0 … β_{N-1}), and y is
 * z through the end maps above.
 */
#include <math.h>
#include <string.h>

#include "shoulder.h"

#define NMAX SH_MAX_NODES

/* Constants of the reference (shoulder/wrapping.py), same names. */
#define T_CLAMP 1e-3        /* straight rows: T1 = T2 = P + t (S − P), t in [T_CLAMP, 1 − T_CLAMP] */
#define WARM_MAX_STEP 0.1   /* rad: a warm row whose first step exceeds this restarts cold */
#define STALE_RATIO 0.1     /* a chord step must shrink at least this much per iteration */
#define WARM_FIRST_STEP 1e-4 /* rad: a first chord step beyond this switches to fresh Hessians */
#define STEP_CAP 0.3        /* rad: largest Newton step */
#define ARMIJO_FROM 1e-2    /* rad: steps beyond this are backtracked */
#define ARMIJO_TRIES 8

static const double PI = 3.14159265358979323846;

/* ------------------------------------------------------------------ Chebyshev tables */

typedef struct {
    int n;              /* nodes N */
    double t[NMAX];     /* Chebyshev–Lobatto nodes on [0, 1]: t[0] = 0, t[N-1] = 1 */
    double c[NMAX];     /* Clenshaw–Curtis weights on [0, 1] */
    double D[NMAX][NMAX]; /* d/dt at the nodes: (D f)_q = f'(t_q) for the interpolant of f */
} cheb_tables;

/* Trefethen's cheb and clencurt (Spectral Methods in MATLAB) on x = cos(πk/K), K = N − 1,
 * moved to t = (1 − x)/2 ∈ [0, 1]: d/dt = −2 d/dx and dt = −dx/2. */
static void cheb_init(cheb_tables *cb, int n)
{
    const int K = n - 1;
    double cosk[2 * NMAX]; /* cos(π m / K), m = 0 … 2K − 1 (all the cosines clencurt needs) */
    double x[NMAX], sgn[NMAX], w[NMAX];
    cb->n = n;
    for (int m = 0; m <= K; m++)
        cosk[m] = cos(PI * m / K);
    for (int m = K + 1; m < 2 * K; m++)
        cosk[m] = cosk[2 * K - m];
    for (int k = 0; k < n; k++) {
        x[k] = cosk[k];
        sgn[k] = ((k == 0 || k == K) ? 2.0 : 1.0) * ((k & 1) ? -1.0 : 1.0);
        cb->t[k] = (1.0 - x[k]) / 2.0;
    }
    /* Differentiation matrix: D_ij = (c_i/c_j)/(x_i − x_j) off the diagonal, and each row
     * sums to zero (the derivative of a constant), which fixes the diagonal. */
    for (int i = 0; i < n; i++) {
        double sum = 0.0;
        for (int j = 0; j < n; j++) {
            if (j == i)
                continue;
            double dij = sgn[i] / sgn[j] / (x[i] - x[j]);
            cb->D[i][j] = -2.0 * dij;
            sum += dij;
        }
        cb->D[i][i] = 2.0 * sum;
    }
    /* Clenshaw–Curtis weights: integrate the interpolant exactly (cosine series in θ). */
    for (int k = 0; k < n; k++)
        w[k] = 0.0;
    if (K % 2 == 0)
        w[0] = w[K] = 1.0 / ((double)K * K - 1.0);
    else
        w[0] = w[K] = 1.0 / ((double)K * K);
    for (int k = 1; k < K; k++) {
        double v = 1.0;
        if (K % 2 == 0) {
            for (int j = 1; j < K / 2; j++)
                v -= 2.0 * cosk[(2 * j * k) % (2 * K)] / (4.0 * j * j - 1.0);
            v -= cosk[(K * k) % (2 * K)] / ((double)K * K - 1.0);
        } else {
            for (int j = 1; j <= (K - 1) / 2; j++)
                v -= 2.0 * cosk[(2 * j * k) % (2 * K)] / (4.0 * j * j - 1.0);
        }
        w[k] = 2.0 * v / K;
    }
    for (int k = 0; k < n; k++)
        cb->c[k] = w[k] / 2.0;
}

/* ------------------------------------------------------------------ small vector helpers */

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* r = α a + β b + γ c */
static void comb3(double *r, double al, const double *a, double be, const double *b, double ga, const double *c)
{
    for (int i = 0; i < 3; i++)
        r[i] = al * a[i] + be * b[i] + ga * c[i];
}

/* ------------------------------------------------------------------ one wrapping row */

typedef struct {
    const cheb_tables *cb;
    double m[3][3];      /* m[j]: the frame axis e_{j+1} mapped by D (the columns of M) */
    double phi;          /* longitude of S' in the frame */
    double sa[2], ca[2], ta[2]; /* sin, cos, tan of the horizon angles α_p, α_s (0 where on the surface) */
    double G[2][3][3];   /* straight parts: |T1 − P|² = m·G[0] m, m = (1, cos μ, sin μ); G[1] for S */
    int frozen[2];       /* end on the surface: μ (ν) fixed at 0 */
} ell_row;

typedef struct {
    double length;       /* |T1 − P| + arc + |S − T2|, the straight parts from the quadratic forms */
    double arc;
    double t1[3], t2[3];
    double g[NMAX];      /* order ≥ 1: gradient in z */
    double H[NMAX][NMAX]; /* order 2: Hessian in z */
} ell_eval;

/* Gram matrix of the three vectors (u0, u1, u2) = (k0 a, k1 b, k2 c). */
static void gram3(double G[3][3], const double *a, const double *b, const double *c, double k0, double k1, double k2)
{
    double u[3][3];
    for (int i = 0; i < 3; i++) {
        u[0][i] = k0 * a[i];
        u[1][i] = k1 * b[i];
        u[2][i] = k2 * c[i];
    }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            G[i][j] = dot3(u[i], u[j]);
}

/* The row's constant data from the frame (e1, e2, e3), the radii, φ and the horizon angles. */
static void row_init(ell_row *r, const cheb_tables *cb, const double *a, const double e[3][3], double phi,
                     const double alpha[2], const int on[2])
{
    r->cb = cb;
    r->phi = phi;
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++)
            r->m[j][i] = a[i] * e[j][i];
    for (int k = 0; k < 2; k++) {
        r->frozen[k] = on[k];
        r->sa[k] = sin(alpha[k]);
        r->ca[k] = cos(alpha[k]);
        r->ta[k] = r->sa[k] / r->ca[k];
    }
    /* The end's own direction, the in-plane direction toward the other end, and e3, mapped
     * by M and scaled by (cos α − 1/cos α, sin α, sin α) = (−sin²α / cos α, sin α, sin α).
     * At P they are m1, m2, m3; at S (longitude φ) cos φ m1 + sin φ m2, sin φ m1 − cos φ m2, m3. */
    const double cp = cos(phi), sp = sin(phi);
    double own[3], toward[3];
    for (int i = 0; i < 3; i++) {
        own[i] = cp * r->m[0][i] + sp * r->m[1][i];
        toward[i] = sp * r->m[0][i] - cp * r->m[1][i];
    }
    double q0 = -r->sa[0] * r->sa[0] / r->ca[0], q1 = -r->sa[1] * r->sa[1] / r->ca[1];
    gram3(r->G[0], r->m[0], r->m[1], r->m[2], q0, r->sa[0], r->sa[0]);
    gram3(r->G[1], own, toward, r->m[2], q1, r->sa[1], r->sa[1]);
}

/* Length, arc and tangent points at z; with order ≥ 1 also the gradient, with order 2 the
 * Hessian (both in z, frozen entries decoupled: zero gradient, unit diagonal). */
static void row_eval(const ell_row *r, const double *z, int order, ell_eval *o)
{
    const cheb_tables *cb = r->cb;
    const int n = cb->n;
    const double *m1 = r->m[0], *m2 = r->m[1], *m3 = r->m[2];

    /* --- the ends: y entries (λ, β) as functions of ω = μ (k = 0) or ν (k = 1), with their
     * first and second derivatives, and the straight part e(ω) = √(m·G m). With
     * ρ² = 1 − sin²α sin²ω: dλ/dω = ∓ sin α cos α sin ω / ρ², dβ/dω = sin α cos ω / ρ,
     * d²λ/dω² = ∓ sin α cos α cos ω (ρ² + 2 sin²α sin²ω) / ρ⁴, d²β/dω² = −sin α cos²α sin ω / ρ³
     * (upper sign at P, where λ1 = atan(tan α cos ω); lower at S, where λ2 = φ − atan(…)). */
    double lam[2], beta[2], dl[2] = {0, 0}, db[2] = {0, 0}, d2l[2] = {0, 0}, d2b[2] = {0, 0};
    double e[2], de[2] = {0, 0}, d2e[2] = {0, 0};
    for (int k = 0; k < 2; k++) {
        const double so = sin(z[k]), co = cos(z[k]);
        const double sa = r->sa[k], ca = r->ca[k];
        const double ssa = sa * so, rho2 = 1.0 - ssa * ssa;
        const double sign = k == 0 ? -1.0 : 1.0;
        const double at = atan(r->ta[k] * co);
        lam[k] = k == 0 ? at : r->phi - at;
        beta[k] = asin(ssa);
        const double (*G)[3] = r->G[k];
        double Gm[3];
        for (int i = 0; i < 3; i++)
            Gm[i] = G[i][0] + G[i][1] * co + G[i][2] * so;
        const double E = Gm[0] + co * Gm[1] + so * Gm[2];
        e[k] = sqrt(fmax(E, 1e-300));
        if (order >= 1) {
            const double rho = sqrt(rho2);
            dl[k] = sign * sa * ca * so / rho2;
            db[k] = sa * co / rho;
            /* dm/dω = (0, −sin ω, cos ω): e' = (dm·G m)/e */
            de[k] = (-so * Gm[1] + co * Gm[2]) / e[k];
            if (order >= 2) {
                d2l[k] = sign * sa * ca * co * (rho2 + 2.0 * sa * sa * so * so) / (rho2 * rho2);
                d2b[k] = -sa * ca * ca * so / (rho2 * rho);
                /* (e²)'' / 2 = d²m·G m + dm·G dm, d²m = −m + (1, 0, 0); e'' = ((e²)''/2 − e'²)/e */
                const double dGd = so * so * G[1][1] - 2.0 * so * co * G[1][2] + co * co * G[2][2];
                d2e[k] = (Gm[0] - E + dGd - de[k] * de[k]) / e[k];
            }
        }
    }

    /* --- the nodes. β at the nodes: the ends from the maps above, the interior from z. */
    double bt[NMAX];
    bt[0] = beta[0];
    bt[n - 1] = beta[1];
    for (int j = 1; j < n - 1; j++)
        bt[j] = z[j + 1];
    const double d = lam[1] - lam[0];

    /* Per node: first derivatives of |V| in u = (λ, β, d, b) and (order 2) the ten entries of
     * its 4×4 Hessian. */
    double fl[NMAX], fbe[NMAX], fd[NMAX], fb[NMAX];
    double Hll[NMAX], Hlbe[NMAX], Hld[NMAX], Hlb[NMAX], Hbebe[NMAX], Hbed[NMAX], Hbeb[NMAX], Hdd[NMAX], Hdb[NMAX],
        Hbb[NMAX];
    double arc = 0.0;
    for (int q = 0; q < n; q++) {
        const double tq = cb->t[q];
        const double lq = (1.0 - tq) * lam[0] + tq * lam[1];
        double b = 0.0;
        for (int j = 0; j < n; j++)
            b += cb->D[q][j] * bt[j];
        const double cl = cos(lq), sl = sin(lq), cbq = cos(bt[q]), sbq = sin(bt[q]);
        /* In physical space, with h = M(cos λ, sin λ, 0) and k = M(−sin λ, cos λ, 0):
         *   M w = cos β h + sin β m3,   M w_λ = cos β k,   M w_β = −sin β h + cos β m3,
         *   M w_λλ = −cos β h,   M w_λβ = −sin β k,   M w_λλβ = sin β h,
         * and the third derivatives reduce to these (w_λλλ = w_λββ = −w_λ, w_ββ = −w). */
        double h[3], kv[3];
        for (int i = 0; i < 3; i++) {
            h[i] = cl * m1[i] + sl * m2[i];
            kv[i] = -sl * m1[i] + cl * m2[i];
        }
        double V[3];
        comb3(V, -b * sbq, h, d * cbq, kv, b * cbq, m3); /* V = d M w_λ + b M w_β */
        const double VV = dot3(V, V), speed = sqrt(VV);
        arc += cb->c[q] * speed;
        if (q == 0)
            comb3(o->t1, cbq, h, 0.0, kv, sbq, m3);
        if (q == n - 1)
            comb3(o->t2, cbq, h, 0.0, kv, sbq, m3);
        if (order == 0)
            continue;
        /* First derivatives of V in u. */
        double Vl[3], Vbe[3], Vd[3], Vb[3];
        comb3(Vl, -d * cbq, h, -b * sbq, kv, 0.0, m3);       /* d M w_λλ + b M w_λβ */
        comb3(Vbe, -b * cbq, h, -d * sbq, kv, -b * sbq, m3); /* d M w_λβ − b M w */
        comb3(Vd, 0.0, h, cbq, kv, 0.0, m3);                 /* M w_λ */
        comb3(Vb, -sbq, h, 0.0, kv, cbq, m3);                /* M w_β */
        const double inv = 1.0 / speed;
        /* ∂|V|/∂u_a = V̂·V_a */
        const double gl = dot3(V, Vl) * inv, gbe = dot3(V, Vbe) * inv, gd = dot3(V, Vd) * inv, gb = dot3(V, Vb) * inv;
        fl[q] = gl;
        fbe[q] = gbe;
        fd[q] = gd;
        fb[q] = gb;
        if (order == 1)
            continue;
        /* ∂²|V|/∂u_a∂u_b = (V_a·V_b − (V̂·V_a)(V̂·V_b))/|V| + V̂·V_ab, with
         * V_λλ = b M w_λλβ − d M w_λ,  V_λβ = d M w_λλβ − b M w_λ,  V_λd = M w_λλ,
         * V_λb = V_βd = M w_λβ,  V_ββ = −V,  V_βb = −M w,  V_dd = V_db = V_bb = 0. */
        double Vll[3], Vlbe[3], Vld[3], Vlb[3], Vbeb[3];
        comb3(Vll, b * sbq, h, -d * cbq, kv, 0.0, m3);
        comb3(Vlbe, d * sbq, h, -b * cbq, kv, 0.0, m3);
        comb3(Vld, -cbq, h, 0.0, kv, 0.0, m3);
        comb3(Vlb, 0.0, h, -sbq, kv, 0.0, m3);
        comb3(Vbeb, -cbq, h, 0.0, kv, -sbq, m3);
        Hll[q] = (dot3(Vl, Vl) - gl * gl + dot3(V, Vll)) * inv;
        Hlbe[q] = (dot3(Vl, Vbe) - gl * gbe + dot3(V, Vlbe)) * inv;
        Hld[q] = (dot3(Vl, Vd) - gl * gd + dot3(V, Vld)) * inv;
        Hlb[q] = (dot3(Vl, Vb) - gl * gb + dot3(V, Vlb)) * inv;
        Hbebe[q] = (dot3(Vbe, Vbe) - gbe * gbe) * inv - speed;
        Hbed[q] = (dot3(Vbe, Vd) - gbe * gd + dot3(V, Vlb)) * inv;
        Hbeb[q] = (dot3(Vbe, Vb) - gbe * gb + dot3(V, Vbeb)) * inv;
        Hdd[q] = (dot3(Vd, Vd) - gd * gd) * inv;
        Hdb[q] = (dot3(Vd, Vb) - gd * gb) * inv;
        Hbb[q] = (dot3(Vb, Vb) - gb * gb) * inv;
    }
    o->arc = arc;
    o->length = e[0] + arc + e[1];
    if (order == 0)
        return;

    /* --- gradient in y = (λ1, λ2, β_0 … β_{N-1}): the arc is Σ_q c_q f_q(u_q) with
     * λ_q = (1 − t_q) λ1 + t_q λ2, d = λ2 − λ1, β_q = β_q, b_q = Σ_j D_qj β_j. */
    const double *c = cb->c, *t = cb->t;
    double gy[NMAX + 2];
    double cfb[NMAX];
    gy[0] = gy[1] = 0.0;
    for (int q = 0; q < n; q++) {
        gy[0] += c[q] * ((1.0 - t[q]) * fl[q] - fd[q]);
        gy[1] += c[q] * (t[q] * fl[q] + fd[q]);
        cfb[q] = c[q] * fb[q];
    }
    for (int j = 0; j < n; j++) {
        double s = c[j] * fbe[j];
        for (int q = 0; q < n; q++)
            s += cfb[q] * cb->D[q][j];
        gy[2 + j] = s;
    }
    /* --- gradient in z: through the end maps (μ moves λ1 and β_0; ν moves λ2 and β_{N-1}),
     * plus the straight parts. */
    double *g = o->g;
    g[0] = dl[0] * gy[0] + db[0] * gy[2] + de[0];
    g[1] = dl[1] * gy[1] + db[1] * gy[n + 1] + de[1];
    for (int k = 2; k < n; k++)
        g[k] = gy[k + 1];
    if (order == 1) {
        for (int k = 0; k < 2; k++)
            if (r->frozen[k])
                g[k] = 0.0;
        return;
    }

    /* --- Hessian in y: Σ_q c_q A_qᵀ H4_q A_q, A_q = ∂u_q/∂y. The rows of A_q are
     * λ: (1 − t_q, t_q | 0),  β: (0, 0 | e_q),  d: (−1, 1 | 0),  b: (0, 0 | D_q·). */
    double Hy[NMAX + 2][NMAX + 2];
    double Hy00 = 0.0, Hy01 = 0.0, Hy11 = 0.0;
    double Pbe[2][NMAX], Pb[2][NMAX]; /* c_q (∂²f/∂(λ, d) ∂β) and (… ∂b) mapped onto λ1, λ2 */
    double cbb[NMAX];
    for (int q = 0; q < n; q++) {
        const double a0 = 1.0 - t[q], a1 = t[q]; /* ∂λ_q/∂(λ1, λ2); ∂d/∂(λ1, λ2) = (−1, 1) */
        const double cq = c[q];
        /* (λ1, λ2) block: c (a_λ a_λᵀ H_λλ + (a_λ a_dᵀ + a_d a_λᵀ) H_λd + a_d a_dᵀ H_dd) */
        Hy00 += cq * (a0 * a0 * Hll[q] - 2.0 * a0 * Hld[q] + Hdd[q]);
        Hy01 += cq * (a0 * a1 * Hll[q] + (a0 - a1) * Hld[q] - Hdd[q]);
        Hy11 += cq * (a1 * a1 * Hll[q] + 2.0 * a1 * Hld[q] + Hdd[q]);
        Pbe[0][q] = cq * (a0 * Hlbe[q] - Hbed[q]);
        Pbe[1][q] = cq * (a1 * Hlbe[q] + Hbed[q]);
        Pb[0][q] = cq * (a0 * Hlb[q] - Hdb[q]);
        Pb[1][q] = cq * (a1 * Hlb[q] + Hdb[q]);
        cbb[q] = cq * Hbb[q];
    }
    Hy[0][0] = Hy00;
    Hy[0][1] = Hy[1][0] = Hy01;
    Hy[1][1] = Hy11;
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < n; j++) {
            double s = Pbe[i][j];
            for (int q = 0; q < n; q++)
                s += Pb[i][q] * cb->D[q][j];
            Hy[i][2 + j] = Hy[2 + j][i] = s;
        }
    /* (β, β) block: diag(c H_ββ) + C_βb D + Dᵀ C_βb + Dᵀ diag(c H_bb) D, C_βb = diag(c H_βb). */
    for (int i = 0; i < n; i++)
        for (int j = i; j < n; j++) {
            double s = c[i] * Hbeb[i] * cb->D[i][j] + c[j] * Hbeb[j] * cb->D[j][i];
            if (i == j)
                s += c[i] * Hbebe[i];
            for (int q = 0; q < n; q++)
                s += cbb[q] * cb->D[q][i] * cb->D[q][j];
            Hy[2 + i][2 + j] = Hy[2 + j][2 + i] = s;
        }

    /* --- Hessian in z = Jᵀ Hy J (+ the end maps' curvature weighted by the y gradient, and
     * the straight parts' second derivatives on the diagonal). J's only non-trivial columns
     * are μ → (λ1, β_0) and ν → (λ2, β_{N-1}); z_k = β_{k-1} for k ≥ 2 (y index k + 1). */
    double (*H)[NMAX] = o->H;
    const int bS = n + 1; /* y index of β_{N-1} */
    for (int k = 2; k < n; k++)
        for (int l = k; l < n; l++)
            H[k][l] = H[l][k] = Hy[k + 1][l + 1];
    for (int l = 2; l < n; l++) {
        H[0][l] = H[l][0] = dl[0] * Hy[0][l + 1] + db[0] * Hy[2][l + 1];
        H[1][l] = H[l][1] = dl[1] * Hy[1][l + 1] + db[1] * Hy[bS][l + 1];
    }
    H[0][0] = dl[0] * dl[0] * Hy[0][0] + 2.0 * dl[0] * db[0] * Hy[0][2] + db[0] * db[0] * Hy[2][2]
              + gy[0] * d2l[0] + gy[2] * d2b[0] + d2e[0];
    H[1][1] = dl[1] * dl[1] * Hy[1][1] + 2.0 * dl[1] * db[1] * Hy[1][bS] + db[1] * db[1] * Hy[bS][bS]
              + gy[1] * d2l[1] + gy[bS] * d2b[1] + d2e[1];
    H[0][1] = H[1][0] = dl[0] * dl[1] * Hy[0][1] + dl[0] * db[1] * Hy[0][bS] + db[0] * dl[1] * Hy[2][1]
                        + db[0] * db[1] * Hy[2][bS];
    for (int k = 0; k < 2; k++)
        if (r->frozen[k]) {
            g[k] = 0.0;
            for (int l = 0; l < n; l++)
                H[k][l] = H[l][k] = 0.0;
            H[k][k] = 1.0;
        }
}

/* ------------------------------------------------------------------ linear algebra */

/* Cholesky H = L Lᵀ (lower triangle of L written, H untouched); 0 where H is not positive
 * definite (a pivot ≤ 0 or NaN), as LAPACK's test. */
static int cholesky(int n, const double H[][NMAX], double L[][NMAX])
{
    for (int j = 0; j < n; j++) {
        double s = H[j][j];
        for (int k = 0; k < j; k++)
            s -= L[j][k] * L[j][k];
        if (!(s > 0.0))
            return 0;
        const double ljj = sqrt(s), inv = 1.0 / ljj;
        L[j][j] = ljj;
        for (int i = j + 1; i < n; i++) {
            double v = H[i][j];
            for (int k = 0; k < j; k++)
                v -= L[i][k] * L[j][k];
            L[i][j] = v * inv;
        }
    }
    return 1;
}

/* x = −(L Lᵀ)⁻¹ g */
static void cholesky_step(int n, const double L[][NMAX], const double *g, double *x)
{
    for (int i = 0; i < n; i++) {
        double v = -g[i];
        for (int k = 0; k < i; k++)
            v -= L[i][k] * x[k];
        x[i] = v / L[i][i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double v = x[i];
        for (int k = i + 1; k < n; k++)
            v -= L[k][i] * x[k];
        x[i] = v / L[i][i];
    }
}

/* out (n×n, row-major, stride n) = (L Lᵀ)⁻¹ = L⁻ᵀ L⁻¹ */
static void cholesky_inverse(int n, const double L[][NMAX], double *out)
{
    double Li[NMAX][NMAX]; /* L⁻¹, lower triangular */
    for (int j = 0; j < n; j++) {
        Li[j][j] = 1.0 / L[j][j];
        for (int i = j + 1; i < n; i++) {
            double v = 0.0;
            for (int k = j; k < i; k++)
                v -= L[i][k] * Li[k][j];
            Li[i][j] = v / L[i][i];
        }
    }
    for (int i = 0; i < n; i++)
        for (int j = i; j < n; j++) {
            double v = 0.0;
            for (int k = j; k < n; k++) /* (L⁻ᵀ L⁻¹)_ij = Σ_k Li_ki Li_kj, k ≥ max(i, j) */
                v += Li[k][i] * Li[k][j];
            out[i * n + j] = out[j * n + i] = v;
        }
}

/* A symmetric matrix made positive definite by taking the absolute values of its
 * eigenvalues (floored at 1e-8 of the largest), inverted: out = V diag(1/|λ|) Vᵀ.
 * Eigen-decomposition by cyclic Jacobi rotations (n ≤ 32; this is the rare fallback
 * where the Cholesky test fails). */
static void abs_eigen_inverse(int n, const double H[][NMAX], double *out)
{
    double A[NMAX][NMAX], V[NMAX][NMAX], ev[NMAX];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            A[i][j] = 0.5 * (H[i][j] + H[j][i]);
            V[i][j] = i == j ? 1.0 : 0.0;
        }
    for (int sweep = 0; sweep < 60; sweep++) {
        double off = 0.0, diag = 0.0;
        for (int i = 0; i < n; i++) {
            diag += A[i][i] * A[i][i];
            for (int j = i + 1; j < n; j++)
                off += A[i][j] * A[i][j];
        }
        if (!(off > 1e-36 * diag)) /* converged (or NaN: give up) */
            break;
        for (int p = 0; p < n; p++)
            for (int q = p + 1; q < n; q++) {
                const double apq = A[p][q];
                if (apq == 0.0)
                    continue;
                /* The rotation in the (p, q) plane that zeroes A_pq: t = tan of its angle, the
                 * smaller root of t² + 2θt − 1 = 0, θ = (A_qq − A_pp)/(2 A_pq). */
                const double theta = (A[q][q] - A[p][p]) / (2.0 * apq);
                double tr;
                if (fabs(theta) > 1e150)
                    tr = 0.5 / theta;
                else
                    tr = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                const double cr = 1.0 / sqrt(tr * tr + 1.0), sr = tr * cr;
                for (int k = 0; k < n; k++) { /* A ← A R (columns p, q) */
                    const double akp = A[k][p], akq = A[k][q];
                    A[k][p] = cr * akp - sr * akq;
                    A[k][q] = sr * akp + cr * akq;
                }
                for (int k = 0; k < n; k++) { /* A ← Rᵀ A (rows p, q) */
                    const double apk = A[p][k], aqk = A[q][k];
                    A[p][k] = cr * apk - sr * aqk;
                    A[q][k] = sr * apk + cr * aqk;
                }
                for (int k = 0; k < n; k++) { /* V ← V R */
                    const double vkp = V[k][p], vkq = V[k][q];
                    V[k][p] = cr * vkp - sr * vkq;
                    V[k][q] = sr * vkp + cr * vkq;
                }
            }
    }
    double big = 0.0;
    for (int i = 0; i < n; i++) {
        ev[i] = fabs(A[i][i]);
        if (ev[i] > big)
            big = ev[i];
    }
    const double floor_ = 1e-8 * big + 1e-300;
    for (int i = 0; i < n; i++)
        ev[i] = 1.0 / (ev[i] > floor_ ? ev[i] : floor_);
    for (int i = 0; i < n; i++)
        for (int j = i; j < n; j++) {
            double v = 0.0;
            for (int k = 0; k < n; k++)
                v += V[i][k] * ev[k] * V[j][k];
            out[i * n + j] = out[j * n + i] = v;
        }
}

/* ------------------------------------------------------------------ Newton */

/* Largest |x_i|, NaN if any is NaN (as numpy's max). */
static double max_abs(int n, const double *x)
{
    double m = 0.0;
    for (int i = 0; i < n; i++) {
        const double v = fabs(x[i]);
        if (v > m || isnan(v))
            m = v;
        if (isnan(m))
            return m;
    }
    return m;
}

/* Newton from z (in/out) on one row; ev holds the evaluation at the returned iterate, hinv
 * (n×n, in/out) the iteration matrix. warm: z and hinv come from a previous call, and the
 * first steps use hinv as it is (the chord method). Returns 1 where the tolerance was met.
 *
 * The iteration matrix is either hinv itself (warm rows before they switch, or the
 * |eigenvalue| fallback, written there) or a Cholesky factor L of the latest Hessian, from
 * which hinv is formed once at the end. */
static int row_solve(const ell_row *r, double *z, double *hinv, int warm, double tol_angle, int64_t max_iter,
                     ell_eval *ev)
{
    const int n = r->cb->n;
    double L[NMAX][NMAX], dz[NMAX], zt[NMAX];
    int fresh = !warm; /* take a new Hessian at every iterate (cold rows from the start) */
    int factored = 0;  /* the iteration matrix is L (else hinv) */
    int converged = 0;
    double prev = INFINITY;
    ell_eval trial;
    for (int64_t it = 0;; it++) {
        row_eval(r, z, fresh ? 2 : 1, ev);
        if (it >= max_iter)
            break;
        if (fresh) {
            factored = cholesky(n, (const double (*)[NMAX])ev->H, L);
            if (!factored)
                abs_eigen_inverse(n, (const double (*)[NMAX])ev->H, hinv);
        }
        if (factored)
            cholesky_step(n, (const double (*)[NMAX])L, ev->g, dz);
        else
            for (int i = 0; i < n; i++) {
                double v = 0.0;
                for (int j = 0; j < n; j++)
                    v -= hinv[i * n + j] * ev->g[j];
                dz[i] = v;
            }
        for (int k = 0; k < 2; k++)
            if (r->frozen[k])
                dz[k] = 0.0;
        const double size = max_abs(n, dz);
        if (size < tol_angle) {
            converged = 1;
            break;
        }
        if (it == 0 && warm && !(size <= WARM_MAX_STEP)) {
            /* Too far from the previous solution (or a NaN step): back to the cold start with
             * fresh Hessians; this row loses one iteration, as in the reference. */
            for (int i = 0; i < n; i++)
                z[i] = 0.0;
            fresh = 1;
            prev = 0.0;
            continue;
        }
        /* A chord step is good to about (step)² × (change of the Hessian): beyond 1e-4 rad at
         * the first iterate, or where it shrinks by less than STALE_RATIO, take fresh Hessians. */
        if (!(size <= (it == 0 ? WARM_FIRST_STEP : STALE_RATIO * prev)))
            fresh = 1;
        prev = size;
        const double cap = fmin(1.0, STEP_CAP / fmax(size, 1e-300));
        for (int i = 0; i < n; i++)
            dz[i] *= cap;
        double alpha = 1.0;
        if (size > ARMIJO_FROM) {
            /* Armijo backtracking: halve until the length decreases by 1e-4 of the predicted
             * amount (plus rounding slack), at most 8 trials, else do not move. */
            double slope = 0.0;
            for (int i = 0; i < n; i++)
                slope += ev->g[i] * dz[i];
            int ok = 0;
            for (int k = 0; k < ARMIJO_TRIES; k++) {
                for (int i = 0; i < n; i++)
                    zt[i] = z[i] + alpha * dz[i];
                row_eval(r, zt, 0, &trial);
                if (trial.length <= ev->length + 1e-4 * alpha * slope + 1e-15) {
                    ok = 1;
                    break;
                }
                alpha *= 0.5;
            }
            if (!ok)
                alpha = 0.0;
        }
        for (int i = 0; i < n; i++)
            z[i] += alpha * dz[i];
    }
    if (factored)
        cholesky_inverse(n, (const double (*)[NMAX])L, hinv);
    return converged;
}

/* ------------------------------------------------------------------ the rows */

int64_t sh_wrap_ellipsoid(int64_t n, const double *p, const double *s, const double *radii,
                          double tol, double surface_tol, int64_t n_nodes, int64_t max_iter,
                          double *z, double *hinv,
                          double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside)
{
    const int N = (int)n_nodes;
    const int64_t NN = (int64_t)N * N;
    cheb_tables cb;
    int have_tables = 0;
    int64_t failed = 0;
    if (N < 3 || N > NMAX)
        return -1; /* the binding checks; never reached from Python */
    for (int64_t row = 0; row < n; row++) {
        const double *P = p + 3 * row, *S = s + 3 * row, *a = radii + 3 * row;
        double *zr = z + N * row, *hr = hinv + NN * row;
        double pm[3], sm[3];
        for (int i = 0; i < 3; i++) {
            pm[i] = P[i] / a[i];
            sm[i] = S[i] / a[i];
        }
        /* Radial distances to the surface: |X| (1 − 1/σ), σ = |D⁻¹X| (the surface is σ = 1). */
        const double sig_p = sqrt(dot3(pm, pm)), sig_s = sqrt(dot3(sm, sm));
        const double rp = sqrt(dot3(P, P)), rs = sqrt(dot3(S, S));
        const double phi_p = rp - rp / fmax(sig_p, 1e-300), phi_s = rs - rs / fmax(sig_s, 1e-300);
        const int in = phi_p < -surface_tol || phi_s < -surface_tol || sig_p < 0.5 || sig_s < 0.5;

        /* The plane section (0, P', S') and the wrap test: the mapped segment enters the unit
         * ball exactly when the longitude φ of S' seen from P' exceeds the two horizon angles. */
        double e[3][3];
        for (int i = 0; i < 3; i++)
            e[0][i] = pm[i] / (sig_p > 0.0 ? sig_p : 1.0);
        const double s1 = dot3(sm, e[0]);
        double sperp[3];
        for (int i = 0; i < 3; i++)
            sperp[i] = sm[i] - s1 * e[0][i];
        double s2 = sqrt(dot3(sperp, sperp));
        if (s2 <= 1e-12 * fmax(sig_s, 1e-300)) {
            /* P', the centre and S' collinear: the plane through the coordinate axis least
             * aligned with P' (the reference's _plane_basis without a hint). */
            const double np_ = sqrt(dot3(pm, pm));
            for (int i = 0; i < 3; i++)
                e[0][i] = np_ > 0.0 ? pm[i] / np_ : 0.0;
            int ax = 0;
            for (int i = 1; i < 3; i++)
                if (fabs(e[0][i]) < fabs(e[0][ax]))
                    ax = i;
            const double proj = e[0][ax];
            double f[3];
            for (int i = 0; i < 3; i++)
                f[i] = (i == ax ? 1.0 : 0.0) - proj * e[0][i];
            const double nf = sqrt(dot3(f, f));
            for (int i = 0; i < 3; i++)
                e[1][i] = nf > 0.0 ? f[i] / nf : f[i];
            s2 = dot3(sm, e[1]);
        } else {
            for (int i = 0; i < 3; i++)
                e[1][i] = sperp[i] / s2;
        }
        e[2][0] = e[0][1] * e[1][2] - e[0][2] * e[1][1];
        e[2][1] = e[0][2] * e[1][0] - e[0][0] * e[1][2];
        e[2][2] = e[0][0] * e[1][1] - e[0][1] * e[1][0];
        double phi = atan2(s2, s1);
        if (phi <= -PI)
            phi = PI;
        double alpha[2];
        alpha[0] = acos(fmin(fmax(1.0 / (sig_p > 0.0 ? sig_p : 1.0), 0.0), 1.0));
        alpha[1] = acos(fmin(fmax(1.0 / (sig_s > 0.0 ? sig_s : 1.0), 0.0), 1.0));
        const int w = (fabs(phi) - alpha[0] - alpha[1] > 0.0) && !in;
        inside[row] = (uint8_t)in;
        wraps[row] = (uint8_t)w;

        if (!w) {
            /* Straight: T1 = T2 = the point of PS nearest the centre in the metric |D⁻¹x|,
             * kept strictly inside PS. */
            double d[3];
            for (int i = 0; i < 3; i++)
                d[i] = sm[i] - pm[i];
            const double dd = dot3(d, d);
            double tt = -dot3(pm, d) / (dd > 0.0 ? dd : 1.0);
            tt = tt < T_CLAMP ? T_CLAMP : (tt > 1.0 - T_CLAMP ? 1.0 - T_CLAMP : tt);
            double ps[3];
            for (int i = 0; i < 3; i++) {
                ps[i] = S[i] - P[i];
                t1[3 * row + i] = t2[3 * row + i] = P[i] + tt * ps[i];
            }
            length[row] = sqrt(dot3(ps, ps));
            arc[row] = 0.0;
            for (int i = 0; i < N; i++)
                zr[i] = NAN;
            for (int64_t i = 0; i < NN; i++)
                hr[i] = NAN;
            continue;
        }

        if (!have_tables) {
            cheb_init(&cb, N);
            have_tables = 1;
        }
        /* Ends within surface_tol of the surface are on it: their horizon is the point itself. */
        int on[2] = {fabs(phi_p) <= surface_tol, fabs(phi_s) <= surface_tol};
        for (int k = 0; k < 2; k++)
            if (on[k])
                alpha[k] = 0.0;
        ell_row geo;
        row_init(&geo, &cb, a, (const double (*)[3])e, phi, alpha, on);

        /* Warm start where the previous state of the row is complete. */
        int warm = 1;
        for (int i = 0; i < N && warm; i++)
            warm = isfinite(zr[i]);
        for (int64_t i = 0; i < NN && warm; i++)
            warm = isfinite(hr[i]);
        if (warm) {
            for (int k = 0; k < 2; k++)
                if (on[k])
                    zr[k] = 0.0;
        } else {
            for (int i = 0; i < N; i++)
                zr[i] = 0.0;
        }
        const double amax = fmax(a[0], fmax(a[1], a[2]));
        ell_eval ev;
        if (!row_solve(&geo, zr, hr, warm, tol / amax, max_iter, &ev))
            failed++;
        /* The straight parts again, directly (the quadratic form loses digits near the surface). */
        double u1[3], u2[3];
        for (int i = 0; i < 3; i++) {
            u1[i] = ev.t1[i] - P[i];
            u2[i] = S[i] - ev.t2[i];
            t1[3 * row + i] = ev.t1[i];
            t2[3 * row + i] = ev.t2[i];
        }
        length[row] = sqrt(dot3(u1, u1)) + ev.arc + sqrt(dot3(u2, u2));
        arc[row] = ev.arc;
    }
    return failed;
}
