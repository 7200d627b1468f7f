/* Cartilage contact pressure: a C port of the force match of shoulder.pressure. See shoulder.h.
 *
 * sh_pressure_evaluate is shoulder.pressure._evaluate (the elastic foundation at one head
 * centre H: pressure, force and its exact Jacobian); sh_pressure_match is the force match of
 * contact_pressure(..., force_N=F) after its off-cap check: the bracket at 90 % strain, the
 * safeguarded 1-D Newton along u = −F/|F|, then _newton on the three coordinates of H;
 * sh_pressure_summary is the sums of _record. Same algorithm, same constants, same stopping
 * rules as the numpy reference. The pressures are the reference's to rounding (the linear law's
 * bit for bit, with numpy's order of |x − H|²); the sums run in another order than numpy's BLAS,
 * so forces and Jacobians agree to rounding and the Newton iterates to the last digits.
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
 * Speed. A force match costs some ten evaluations of the foundation, each a pass over the mesh,
 * so the passes are written for it (their loops are in pressure_lanes.h):
 * - the nodes go four at a time, each of four lanes summing its own nodes: one AVX register where
 *   the CPU has AVX (chosen at run time), else four doubles in plain C, with the same arithmetic,
 *   so that the results do not depend on the machine ("quads of doubles" below);
 * - runs of BLOCK nodes lying in a ball farther than r_H + its radius from H are skipped whole
 *   (they cannot touch the head), and quads clearly beyond r_H skip the square root;
 * - the force pass keeps what the Jacobian needs, and the Jacobian is computed only where the
 *   iteration uses it (not at rejected line-search points, not at the converged one);
 * - the bracket's top is the 1-D Newton's first point, which is the 3-D Newton's start where the
 *   1-D iteration converges: each point is evaluated once.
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
#define BLOCK SH_PRESSURE_BLOCK /* nodes per ball of the pruning test (8: two quads) */

/* ---------------------------------------------------------------- quads of doubles
 *
 * The passes take the nodes four at a time, lane l summing the nodes i ≡ l (mod 4), and add the lanes
 * at the end, (l0 + l1) + (l2 + l3). With AVX (chosen at run time, where the CPU has it) a quad is one
 * register; otherwise it is four doubles in plain C. Both do the same arithmetic lane by lane, so their
 * results are the same to the bit (tested): the machine changes the speed, not the result. Masks are
 * quads too, all ones (AVX) or 1.0 (plain C) where set; `and` keeps a lane where the mask is set, +0 elsewhere. */

typedef struct {
    double l[4];
} q4;

#define Q4_MAP2(name, op)                                                                                          \
    static inline q4 name(q4 a, q4 b) { return (q4){{op(a.l[0], b.l[0]), op(a.l[1], b.l[1]), op(a.l[2], b.l[2]), op(a.l[3], b.l[3])}}; }
#define ADD(x, y) ((x) + (y))
#define SUB(x, y) ((x) - (y))
#define MUL(x, y) ((x) * (y))
#define DIV(x, y) ((x) / (y))
#define GT(x, y) ((x) > (y) ? 1.0 : 0.0)
#define MIN(x, y) ((x) < (y) ? (x) : (y)) /* as minpd: y unless x < y */
#define AND(x, mask) ((mask) != 0.0 ? (x) : 0.0)
static inline q4 c_set(double a) { return (q4){{a, a, a, a}}; }
static inline q4 c_load(const double *a) { return (q4){{a[0], a[1], a[2], a[3]}}; }
static inline void c_store(double *a, q4 x) { a[0] = x.l[0], a[1] = x.l[1], a[2] = x.l[2], a[3] = x.l[3]; }
Q4_MAP2(c_add, ADD)
Q4_MAP2(c_sub, SUB)
Q4_MAP2(c_mul, MUL)
Q4_MAP2(c_div, DIV)
Q4_MAP2(c_gt, GT)
Q4_MAP2(c_min, MIN)
Q4_MAP2(c_and, AND)
#undef ADD
#undef SUB
#undef MUL
#undef DIV
#undef GT
#undef MIN
#undef AND
static inline q4 c_sqrt(q4 a) { return (q4){{sqrt(a.l[0]), sqrt(a.l[1]), sqrt(a.l[2]), sqrt(a.l[3])}}; }
static inline int c_any(q4 mask) { return mask.l[0] != 0.0 || mask.l[1] != 0.0 || mask.l[2] != 0.0 || mask.l[3] != 0.0; }
static inline double c_sum(q4 a) { return (a.l[0] + a.l[1]) + (a.l[2] + a.l[3]); }

#if defined(__GNUC__) && defined(__x86_64__) && !defined(SH_NO_AVX) /* -DSH_NO_AVX: plain C only */
#define HAVE_AVX 1
#include <immintrin.h>
#define AVX_FN __attribute__((target("avx")))
#define AVX_OP static inline __attribute__((target("avx"), always_inline))
AVX_OP __m256d a_set(double a) { return _mm256_set1_pd(a); }
AVX_OP __m256d a_load(const double *a) { return _mm256_loadu_pd(a); }
AVX_OP void a_store(double *a, __m256d x) { _mm256_storeu_pd(a, x); }
AVX_OP __m256d a_add(__m256d a, __m256d b) { return _mm256_add_pd(a, b); }
AVX_OP __m256d a_sub(__m256d a, __m256d b) { return _mm256_sub_pd(a, b); }
AVX_OP __m256d a_mul(__m256d a, __m256d b) { return _mm256_mul_pd(a, b); }
AVX_OP __m256d a_div(__m256d a, __m256d b) { return _mm256_div_pd(a, b); }
AVX_OP __m256d a_gt(__m256d a, __m256d b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
AVX_OP __m256d a_min(__m256d a, __m256d b) { return _mm256_min_pd(a, b); }
AVX_OP __m256d a_and(__m256d a, __m256d mask) { return _mm256_and_pd(a, mask); }
AVX_OP __m256d a_sqrt(__m256d a) { return _mm256_sqrt_pd(a); }
AVX_OP int a_any(__m256d mask) { return _mm256_movemask_pd(mask) != 0; }
AVX_OP double a_sum(__m256d a)
{
    double l[4];
    _mm256_storeu_pd(l, a);
    return (l[0] + l[1]) + (l[2] + l[3]);
}
#else
#define HAVE_AVX 0
#endif

/* ---------------------------------------------------------------- the foundation */

typedef struct {
    int64_t m;
    const double *x[3];  /* node positions, one row per coordinate */
    const double *u[3];  /* unit normals */
    const double *areas;
    double head_radius, thickness;
    int64_t law;
    double k1, k2;
    int64_t unit;  /* SH_UNIT_*: the passes' vector unit */
    int64_t n_blocks;
    const double *balls; /* per run of BLOCK nodes: the centre (3) and radius (1) of a ball holding them */
    double *ball_xyz[3]; /* the centres by coordinate, and */
    double *reach2;      /* (r_H + radius)², enlarged past rounding: rows of n_blocks rounded up to quads */
    /* The last force_pass, for jacobian_pass and pressure_out: */
    double at[3];      /* its H */
    int64_t n_active;  /* the blocks it did not skip, */
    int64_t *active;
    double *p, *w, *d; /* and per node of those (m + 3, for a last partial quad): p, A p' and |x − H| */
    void *memory;      /* reach2, p, w, d, active (and balls if computed here): one allocation */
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
    f->unit = sh_pressure_vector_unit(-1);
    const int64_t nb = f->n_blocks = (m + BLOCK - 1) / BLOCK, nq = 4 * ((nb + 3) / 4);
    f->memory = malloc((size_t)(4 * nq + (balls ? 0 : 4) * nb + 3 * (m + 3)) * sizeof(double) + (size_t)(nb + 1) * sizeof(int64_t));
    if (!f->memory) return 0;
    f->reach2 = f->memory;
    for (int j = 0; j < 3; j++) f->ball_xyz[j] = f->reach2 + (j + 1) * nq;
    f->p = f->reach2 + 4 * nq, f->w = f->p + m + 3, f->d = f->w + m + 3;
    f->active = (int64_t *)(f->d + m + 3);
    f->n_active = 0;
    if (!balls) {
        double *own = (double *)(f->active + nb + 1);
        sh_pressure_balls(m, points, own);
        balls = own;
    }
    f->balls = balls;
    /* No node of a ball whose centre is farther than r_H + radius from H touches the head; the
     * enlargement (1e-9 relative) covers the rounding of the balls and of the nodes' own test. */
    for (int64_t b = 0; b < nq; b++) { /* (past the last ball, up to a whole quad: balls that reach nothing) */
        const double reach = b < nb ? (head_radius + balls[4 * b + 3]) * (1.0 + 1e-9) + 1e-12 : 0.0;
        f->reach2[b] = b < nb ? reach * reach : -1.0;
        for (int j = 0; j < 3; j++) f->ball_xyz[j][b] = b < nb ? balls[4 * b + j] : 0.0;
    }
    return 1;
}

/* The passes, once per vector unit (pressure_lanes.h). */
#if defined(__GNUC__)
#define INLINE_ATTR __attribute__((always_inline))
#else
#define INLINE_ATTR
#endif

#define VQ q4
#define QF(op) c_##op
#define QNAME(fn) fn##_c
#define QATTR
#define QINLINE static inline INLINE_ATTR
#include "pressure_lanes.h"
#undef VQ
#undef QF
#undef QNAME
#undef QATTR
#undef QINLINE

#if HAVE_AVX
#define VQ __m256d
#define QF(op) a_##op
#define QNAME(fn) fn##_avx
#define QATTR AVX_FN
#define QINLINE AVX_OP
#include "pressure_lanes.h"
#undef VQ
#undef QF
#undef QNAME
#undef QATTR
#undef QINLINE
#endif

static int64_t forced_unit = -1; /* sh_pressure_vector_unit's choice; -1: the best the CPU has */

static int64_t best_unit(void)
{
#if HAVE_AVX
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx")) return SH_UNIT_AVX;
#endif
    return SH_UNIT_C;
}

int64_t sh_pressure_vector_unit(int64_t unit)
{
    if (unit >= 0) forced_unit = unit <= best_unit() ? unit : best_unit();
    return forced_unit >= 0 ? forced_unit : best_unit();
}

/* The force (3) at H, and in f what the Jacobian and the pressure of H need. */
static void force_pass(foundation *f, const double *H, double *force)
{
    const int linear = f->law == SH_LAW_LINEAR;
#if HAVE_AVX
    if (f->unit == SH_UNIT_AVX) {
        if (linear) force_linear_avx(f, H, force);
        else force_general_avx(f, H, force);
        return;
    }
#endif
    if (linear) force_linear_c(f, H, force);
    else force_general_c(f, H, force);
}

/* ∂F/∂H (3×3, row-major) at the H of the last force_pass. */
static void jacobian_pass(const foundation *f, double *J)
{
#if HAVE_AVX
    if (f->unit == SH_UNIT_AVX) {
        jacobian_avx(f, J);
        return;
    }
#endif
    jacobian_c(f, J);
}

/* The pressure (m) of the last force_pass. */
static void pressure_out(const foundation *f, double *p)
{
    memset(p, 0, (size_t)f->m * sizeof(double));
    for (int64_t n = 0; n < f->n_active; n++) {
        const int64_t i0 = f->active[n] * BLOCK, i1 = i0 + BLOCK < f->m ? i0 + BLOCK : f->m;
        memcpy(p + i0, f->p + i0, (size_t)(i1 - i0) * sizeof(double));
    }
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
