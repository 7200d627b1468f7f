/* Path assembly and the closed-form wraps (sphere, cylinder). See shoulder.h.
 *
 * Each function here is a row-by-row transcription of its numpy reference:
 * sh_wrap_sphere / sh_wrap_cylinder of shoulder.wrapping.wrap_sphere / wrap_cylinder
 * (through the shared 2-D problem of a cord round a circle, _wrap_circle), and
 * sh_paths of shoulder.muscles._evaluate followed by line_coordinates. The comments
 * give the formulas; docs/wrapping.md and the module docstrings derive them.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "shoulder.h"

#ifndef SH_SOURCE_HASH
#define SH_SOURCE_HASH "unknown"
#endif

#define T_CLAMP 1e-3 /* shoulder.wrapping.T_CLAMP */

const char *sh_source_hash(void) { return SH_SOURCE_HASH; }

/* ---------------------------------------------------------------- small vector helpers */

static inline double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static inline double norm3(const double *a) { return sqrt(dot3(a, a)); }

static inline void cross3(const double *a, const double *b, double *out)
{
    double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2], z = a[0] * b[1] - a[1] * b[0];
    out[0] = x, out[1] = y, out[2] = z;
}

/* v / |v|, a zero vector staying zero (the reference's _unit); returns |v|. */
static inline double unit3(const double *v, double *out)
{
    double n = norm3(v), d = n > 0.0 ? n : 1.0;
    out[0] = v[0] / d, out[1] = v[1] / d, out[2] = v[2] / d;
    return n;
}

/* out = R x + t (R row-major 3x3). */
static inline void affine(const double *R, const double *x, const double *t, double *out)
{
    for (int i = 0; i < 3; i++) out[i] = R[3 * i] * x[0] + R[3 * i + 1] * x[1] + R[3 * i + 2] * x[2] + t[i];
}

/* out = Rᵀ (x − t). */
static inline void affine_inv(const double *R, const double *x, const double *t, double *out)
{
    double d[3] = {x[0] - t[0], x[1] - t[1], x[2] - t[2]};
    for (int i = 0; i < 3; i++) out[i] = R[i] * d[0] + R[3 + i] * d[1] + R[6 + i] * d[2];
}

static inline double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* The point of PS nearest the origin in the metric where the segment runs pm -> sm (dim 2 or 3),
 * its parameter clamped to [T_CLAMP, 1 - T_CLAMP] (the reference's _nearest_on_segment). */
static void nearest_on_segment(const double *p, const double *s, const double *pm, const double *sm, int dim, double *out)
{
    double dd = 0.0, pd = 0.0;
    for (int i = 0; i < dim; i++) {
        double d = sm[i] - pm[i];
        dd += d * d, pd += pm[i] * d;
    }
    double t = clip(-pd / (dd > 0.0 ? dd : 1.0), T_CLAMP, 1.0 - T_CLAMP);
    for (int i = 0; i < 3; i++) out[i] = p[i] + t * (s[i] - p[i]);
}

/* ---------------------------------------------------------------- the circle in 2-D */

typedef struct {
    double theta;       /* wrap angle (rad); the cord wraps where theta > 0 */
    double t1[2], t2[2]; /* tangent points */
    double l1, l2;      /* straight parts from p and to s */
} circle_wrap;

static inline double cross2(const double *a, const double *b) { return a[0] * b[1] - a[1] * b[0]; }
static inline double dot2(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1]; }

/* A cord from p to s round the circle of radius r at the origin. side (unit, or zero for none)
 * points to the allowed side; the wall is the ray from the circle along -side.
 *   theta = |Δ| - α_p - α_s,  α = acos(r / |x|),  T1 = r rot(p̂, ±α_p),  T2 = r rot(ŝ, ∓α_s),
 * Δ the signed angle swept from p to s: the shorter one without a side (a tie goes counter-clockwise),
 * the one that does not cross the wall with a side. */
static circle_wrap wrap_circle(const double *p, const double *s, double r, const double *side)
{
    circle_wrap w;
    double dp = sqrt(p[0] * p[0] + p[1] * p[1]), ds = sqrt(s[0] * s[0] + s[1] * s[1]);
    double delta;
    if (side[0] != 0.0 || side[1] != 0.0) {
        delta = atan2(cross2(side, s), dot2(side, s)) - atan2(cross2(side, p), dot2(side, p));
    } else {
        delta = atan2(cross2(p, s), dot2(p, s));
        if (delta <= -M_PI) delta = M_PI;
    }
    double alpha_p = dp > 0.0 ? acos(clip(r / dp, 0.0, 1.0)) : 0.0;
    double alpha_s = ds > 0.0 ? acos(clip(r / ds, 0.0, 1.0)) : 0.0;
    w.theta = fabs(delta) - alpha_p - alpha_s;
    double sense = delta < 0.0 ? -1.0 : 1.0;
    double np_ = dp > 0.0 ? dp : 1.0, ns = ds > 0.0 ? ds : 1.0;
    double ph[2] = {p[0] / np_, p[1] / np_}, sh[2] = {s[0] / ns, s[1] / ns};
    double c = cos(sense * alpha_p), sn = sin(sense * alpha_p);
    w.t1[0] = r * (c * ph[0] - sn * ph[1]), w.t1[1] = r * (sn * ph[0] + c * ph[1]);
    c = cos(-sense * alpha_s), sn = sin(-sense * alpha_s);
    w.t2[0] = r * (c * sh[0] - sn * sh[1]), w.t2[1] = r * (sn * sh[0] + c * sh[1]);
    w.l1 = sqrt(fmax(dp * dp - r * r, 0.0));
    w.l2 = sqrt(fmax(ds * ds - r * r, 0.0));
    return w;
}

/* A segment that does not wrap: its straight length, and both tangent points at the point of P -> S
 * nearest the obstacle's centre (its axis, for dims = 2), as the reference reports them. */
static void straight_row(const double *p, const double *s, int dims, double *length, double *t1, double *t2, double *arc)
{
    double d[3] = {s[0] - p[0], s[1] - p[1], s[2] - p[2]};
    *length = norm3(d);
    *arc = 0.0;
    nearest_on_segment(p, s, p, s, dims, t1);
    memcpy(t2, t1, 3 * sizeof(double));
}

/* ---------------------------------------------------------------- sphere */

/* e1 = p̂ and e2 in the plane (0, p, s) toward s; where p, s and the origin are collinear the plane
 * contains the hint if it has a component normal to e1, else the coordinate axis least aligned with p. */
static void plane_basis(const double *p, const double *s, const double *hint, double *e1, double *e2)
{
    unit3(p, e1);
    double k = dot3(s, e1);
    double sp[3] = {s[0] - k * e1[0], s[1] - k * e1[1], s[2] - k * e1[2]};
    double n_perp = unit3(sp, e2);
    if (n_perp <= 1e-12 * fmax(norm3(s), 1e-300)) {
        int a = 0;
        for (int i = 1; i < 3; i++)
            if (fabs(e1[i]) < fabs(e1[a])) a = i;
        double axis[3] = {0.0, 0.0, 0.0};
        axis[a] = 1.0;
        double ka = axis[a] * e1[a];
        double fa[3] = {axis[0] - ka * e1[0], axis[1] - ka * e1[1], axis[2] - ka * e1[2]};
        double kh = dot3(hint, e1);
        double fh[3] = {hint[0] - kh * e1[0], hint[1] - kh * e1[1], hint[2] - kh * e1[2]};
        double hu[3];
        if (unit3(fh, hu) > 1e-9) {
            memcpy(e2, hu, sizeof hu);
        } else {
            unit3(fa, e2);
        }
    }
}

static void sphere_row(const double *p, const double *s, double r, int64_t side_axis, double side_sign, double tol,
                       double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside)
{
    double side3[3] = {0.0, 0.0, 0.0};
    if (side_axis >= 0) side3[side_axis] = side_sign;
    double e1[3], e2[3];
    plane_basis(p, s, side3, e1, e2);
    double p2[2] = {norm3(p), 0.0}, s2[2] = {dot3(s, e1), dot3(s, e2)};
    double side2[2] = {dot3(side3, e1), dot3(side3, e2)};
    double n_side = sqrt(side2[0] * side2[0] + side2[1] * side2[1]);
    if (n_side > 1e-9) {
        side2[0] /= n_side, side2[1] /= n_side;
    } else {
        side2[0] = side2[1] = 0.0;
    }
    circle_wrap w = wrap_circle(p2, s2, r, side2);
    *inside = norm3(p) < r - tol || norm3(s) < r - tol;
    *wraps = w.theta > 0.0 && !*inside;
    if (*wraps) {
        *arc = r * w.theta;
        *length = w.l1 + *arc + w.l2;
        for (int i = 0; i < 3; i++) {
            t1[i] = w.t1[0] * e1[i] + w.t1[1] * e2[i];
            t2[i] = w.t2[0] * e1[i] + w.t2[1] * e2[i];
        }
    } else {
        straight_row(p, s, 3, length, t1, t2, arc);
    }
}

void sh_wrap_sphere(int64_t n, const double *p, const double *s, const double *radius,
                    const int64_t *side_axis, const double *side_sign, double surface_tol,
                    double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside)
{
    for (int64_t i = 0; i < n; i++)
        sphere_row(p + 3 * i, s + 3 * i, radius[i], side_axis[i], side_sign[i], surface_tol,
                   length + i, t1 + 3 * i, t2 + 3 * i, arc + i, wraps + i, inside + i);
}

/* ---------------------------------------------------------------- cylinder */

/* The circle problem in the cross-section; on the surface a helix, so that the rise s_z - p_z is
 * shared between l1, rθ and l2 in proportion to their planar lengths. */
static void cylinder_row(const double *p, const double *s, double r, int64_t side_axis, double side_sign, double tol,
                         double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside)
{
    double side2[2] = {0.0, 0.0};
    if (side_axis >= 0) side2[side_axis] = side_sign;
    circle_wrap w = wrap_circle(p, s, r, side2);
    *inside = sqrt(p[0] * p[0] + p[1] * p[1]) < r - tol || sqrt(s[0] * s[0] + s[1] * s[1]) < r - tol;
    *wraps = w.theta > 0.0 && !*inside;
    if (*wraps) {
        double planar_arc = r * w.theta, planar = w.l1 + planar_arc + w.l2;
        double rise = s[2] - p[2];
        double z1 = p[2] + rise * w.l1 / planar, z2 = p[2] + rise * (w.l1 + planar_arc) / planar;
        *arc = hypot(planar_arc, z2 - z1);
        *length = hypot(w.l1, z1 - p[2]) + *arc + hypot(w.l2, s[2] - z2);
        t1[0] = w.t1[0], t1[1] = w.t1[1], t1[2] = z1;
        t2[0] = w.t2[0], t2[1] = w.t2[1], t2[2] = z2;
    } else {
        straight_row(p, s, 2, length, t1, t2, arc);
    }
}

void sh_wrap_cylinder(int64_t n, const double *p, const double *s, const double *radius,
                      const int64_t *side_axis, const double *side_sign, double surface_tol,
                      double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside)
{
    for (int64_t i = 0; i < n; i++)
        cylinder_row(p + 3 * i, s + 3 * i, radius[i], side_axis[i], side_sign[i], surface_tol,
                     length + i, t1 + 3 * i, t2 + 3 * i, arc + i, wraps + i, inside + i);
}

/* ---------------------------------------------------------------- paths */

/* Add ±(u, x × u) for a unit force along a straight part a -> b to the lines of (bundle, body). */
static inline void add_line(double *W, int64_t n_bodies, int64_t bundle, int64_t body, const double *x, const double *u, double sign)
{
    double m[3];
    cross3(x, u, m);
    double *w = W + 6 * (bundle * n_bodies + body);
    for (int i = 0; i < 3; i++) w[i] += sign * u[i], w[3 + i] += sign * m[i];
}

/* A straight part from a (on body_a) to b (on body_b): dL/dq gains uᵀ(J_b − J_a), i.e. line coordinates
 * +(u, b × u) on body_b and −(u, a × u) on body_a (shoulder.muscles.line_coordinates). */
static void add_part(double *W, int64_t n_bodies, int64_t bundle, const double *a, int64_t body_a, const double *b, int64_t body_b)
{
    double d[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double n = norm3(d), u[3] = {0.0, 0.0, 0.0};
    if (n > 1e-12) u[0] = d[0] / n, u[1] = d[1] / n, u[2] = d[2] / n;
    add_line(W, n_bodies, bundle, body_b, b, u, 1.0);
    add_line(W, n_bodies, bundle, body_a, a, u, -1.0);
}

/* The world frame (Rw, tw) of wrap row j of obstacle block o: its body's placement times its own. */
static void obstacle_frame(const sh_path_model *m, int o, int64_t j, const double *body_R, const double *body_t,
                           double *Rw, double *tw)
{
    int64_t body = m->row_body[o][j];
    const double *Rb = body_R + 9 * body, *Ro = m->row_rotation[o] + 9 * j;
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) Rw[3 * r + c] = Rb[3 * r] * Ro[c] + Rb[3 * r + 1] * Ro[3 + c] + Rb[3 * r + 2] * Ro[6 + c];
    affine(Rb, m->row_translation[o] + 3 * j, body_t + 3 * body, tw);
}

int64_t sh_paths(const sh_path_model *m, const double *body_H, sh_path_out *out)
{
    /* The rotations and translations out of the homogeneous matrices. */
    if (m->n_bodies > SH_MAX_BODIES) return -1;
    double body_R[9 * SH_MAX_BODIES], body_t[3 * SH_MAX_BODIES];
    for (int64_t b = 0; b < m->n_bodies; b++)
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++) body_R[9 * b + 3 * r + c] = body_H[16 * b + 4 * r + c];
            body_t[3 * b + r] = body_H[16 * b + 4 * r + 3];
        }
    /* World path points P = R_b p_local + t_b and the straight lengths of every segment. */
    for (int64_t i = 0; i < m->n_points; i++) {
        int64_t b = m->point_body[i];
        affine(body_R + 9 * b, m->point_local + 3 * i, body_t + 3 * b, out->points + 3 * i);
    }
    for (int64_t k = 0; k < m->n_segments; k++) {
        const double *A = out->points + 3 * m->segment_start[k], *B = A + 3;
        double d[3] = {B[0] - A[0], B[1] - A[1], B[2] - A[2]};
        out->segment_length[k] = norm3(d);
    }
    if (out->W) memset(out->W, 0, (size_t)(6 * m->n_bundles * m->n_bodies) * sizeof(double));

    /* The wrapped segments, one block per obstacle type: the end points into the obstacle's frame,
     * the wrap, the tangent points back into the world. Scratch per row: a, b, t1, t2 (obstacle frame),
     * length, arc. */
    int64_t failed = 0;
    double *work = out->work;
    for (int o = 0; o < 3; o++) {
        int64_t k = m->n_rows[o];
        if (k == 0) continue;
        double *a = work, *b = a + 3 * k, *t1 = b + 3 * k, *t2 = t1 + 3 * k, *len = t2 + 3 * k, *arc = len + k;
        work += 14 * k;
        double Rw[9], tw[3];
        for (int64_t j = 0; j < k; j++) {
            obstacle_frame(m, o, j, body_R, body_t, Rw, tw);
            const double *A = out->points + 3 * m->segment_start[m->row_segment[o][j]];
            affine_inv(Rw, A, tw, a + 3 * j);
            affine_inv(Rw, A + 3, tw, b + 3 * j);
        }
        if (o == 0)
            sh_wrap_sphere(k, a, b, m->row_size[0], m->row_side_axis[0], m->row_side_sign[0], m->surface_tol,
                           len, t1, t2, arc, out->wraps[0], out->inside[0]);
        else if (o == 1)
            sh_wrap_cylinder(k, a, b, m->row_size[1], m->row_side_axis[1], m->row_side_sign[1], m->surface_tol,
                             len, t1, t2, arc, out->wraps[1], out->inside[1]);
        else
            failed += sh_wrap_ellipsoid(k, a, b, m->row_size[2], m->ellipsoid_tol, m->surface_tol, m->ellipsoid_nodes,
                                        m->ellipsoid_max_iter, out->ellipsoid_z, out->ellipsoid_hinv,
                                        len, t1, t2, arc, out->wraps[2], out->inside[2]);
        for (int64_t j = 0; j < k; j++) {
            int64_t body = m->row_body[o][j], seg = m->row_segment[o][j];
            obstacle_frame(m, o, j, body_R, body_t, Rw, tw);
            double *T = out->tangents[o] + 6 * j;
            affine(Rw, t1 + 3 * j, tw, T);
            affine(Rw, t2 + 3 * j, tw, T + 3);
            out->segment_length[seg] = len[j];
            if (out->W) {
                /* A wrapped segment is two straight parts, A -> T1 and T2 -> B, with the tangent points
                 * fixed on the obstacle's body (the arc drops out of the derivative). */
                int64_t i0 = m->segment_start[seg], bundle = m->segment_bundle[seg];
                const double *A = out->points + 3 * i0;
                add_part(out->W, m->n_bodies, bundle, A, m->point_body[i0], T, body);
                add_part(out->W, m->n_bodies, bundle, T + 3, body, A + 3, m->point_body[i0 + 1]);
            }
        }
    }

    /* Bundle lengths (in segment order, as numpy's bincount) and the straight segments' lines. */
    for (int64_t i = 0; i < m->n_bundles; i++) out->length[i] = 0.0;
    for (int64_t k = 0; k < m->n_segments; k++) out->length[m->segment_bundle[k]] += out->segment_length[k];
    if (out->W) {
        /* Which segments are wrapped: marked in the scratch after the rows (one byte each would do;
         * a double keeps the scratch one array). */
        double *wrapped = work;
        for (int64_t k = 0; k < m->n_segments; k++) wrapped[k] = 0.0;
        for (int o = 0; o < 3; o++)
            for (int64_t j = 0; j < m->n_rows[o]; j++) wrapped[m->row_segment[o][j]] = 1.0;
        for (int64_t k = 0; k < m->n_segments; k++) {
            if (wrapped[k] != 0.0) continue;
            int64_t i0 = m->segment_start[k];
            const double *A = out->points + 3 * i0;
            add_part(out->W, m->n_bodies, m->segment_bundle[k], A, m->point_body[i0], A + 3, m->point_body[i0 + 1]);
        }
    }
    return failed;
}
