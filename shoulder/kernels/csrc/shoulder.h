/* Compiled kernels of shoulder: muscle-path wrapping and path assembly, Hill forces, cartilage pressure.
 *
 * These are C ports of the numpy reference implementations in shoulder/wrapping.py,
 * shoulder/muscles.py, shoulder/hill.py and shoulder/pressure.py, with the same algorithms, conventions
 * and results (to rounding for the closed forms, to the Newton tolerance for the
 * ellipsoid, to rounding for the pressure and its force match). The
 * Python side (shoulder/native.py) builds this library, loads it with cffi (whose ABI mode
 * reads these declarations: this header is the one statement of the interface) and
 * tests every kernel against its reference.
 *
 * Conventions: arrays are C-contiguous doubles (int64 for indices, uint8 for
 * flags); points are rows of 3 (a pressure mesh's nodes: three rows of m, one per
 * coordinate); rotations are row-major 3x3. SI units (metres).
 */
#ifndef SHOULDER_KERNELS_H
#define SHOULDER_KERNELS_H

#include <stdint.h>

#ifndef M_PI /* strict C11 does not define it */
#define M_PI 3.14159265358979323846
#endif

#define SH_MAX_NODES 32 /* largest n_nodes of the ellipsoid's surface curve */

/* The hash of the sources this library was built from (set by the build). */
const char *sh_source_hash(void);

/* ---------------------------------------------------------------- wrapping
 * Each function wraps n segments P -> S over their obstacles, in the obstacle's
 * frame, exactly as its namesake in shoulder/wrapping.py: outputs length (n),
 * t1, t2 (n, 3), arc (n), wraps (n), inside (n). side_axis -1 means no side. */

void sh_wrap_sphere(int64_t n, const double *p, const double *s, const double *radius,
                    const int64_t *side_axis, const double *side_sign, double surface_tol,
                    double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside);

void sh_wrap_cylinder(int64_t n, const double *p, const double *s, const double *radius,
                      const int64_t *side_axis, const double *side_sign, double surface_tol,
                      double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside);

/* radii (n, 3). z (n, n_nodes) and hinv (n, n_nodes, n_nodes) are the warm start on
 * entry (a row with any NaN starts cold) and the solver state on exit (NaN where the
 * row does not wrap), as EllipsoidState in shoulder/wrapping.py. Newton stops at the
 * first iterate whose step is below tol / max(radii of the row) (rad). Returns the
 * number of wrapping rows that reached max_iter without meeting the tolerance. */
int64_t sh_wrap_ellipsoid(int64_t n, const double *p, const double *s, const double *radii,
                          double tol, double surface_tol, int64_t n_nodes, int64_t max_iter,
                          double *z, double *hinv,
                          double *length, double *t1, double *t2, double *arc, uint8_t *wraps, uint8_t *inside);

/* ---------------------------------------------------------------- paths
 * The constant description of a muscle set's paths (shoulder.muscles.MuscleSet):
 * point i is fixed in body point_body[i] at point_local[i]; segment k joins points
 * segment_start[k] and segment_start[k] + 1 of bundle segment_bundle[k]. Obstacle
 * block o (0 sphere, 1 cylinder, 2 ellipsoid) has n_rows[o] wrapped segments. */
typedef struct {
    int64_t n_bodies, n_points, n_segments, n_bundles;
    const int64_t *point_body;
    const double *point_local;
    const int64_t *segment_start;
    const int64_t *segment_bundle;
    int64_t n_rows[3];
    const int64_t *row_segment[3];
    const int64_t *row_body[3];
    const double *row_rotation[3];    /* (k, 3, 3): obstacle frame in its body */
    const double *row_translation[3]; /* (k, 3) */
    const double *row_size[3];        /* (k) radius, or (k, 3) radii for the ellipsoid */
    const int64_t *row_side_axis[3];  /* (k); unused for the ellipsoid */
    const double *row_side_sign[3];   /* (k) */
    double surface_tol, ellipsoid_tol;
    int64_t ellipsoid_nodes, ellipsoid_max_iter;
} sh_path_model;

/* Per-evaluation outputs and the ellipsoid's warm state (a workspace). W may be NULL. */
typedef struct {
    double *points;         /* (n_points, 3) world positions */
    double *segment_length; /* (n_segments) */
    double *length;         /* (n_bundles) */
    double *tangents[3];    /* (k, 2, 3) world tangent points T1, T2 */
    uint8_t *wraps[3];      /* (k) */
    uint8_t *inside[3];     /* (k) */
    double *ellipsoid_z;    /* (k2, nodes): in/out warm start */
    double *ellipsoid_hinv; /* (k2, nodes, nodes) */
    double *work;           /* scratch: 14 * (k0 + k1 + k2) + n_segments doubles */
    double *W;              /* (n_bundles, n_bodies, 6) line coordinates, or NULL */
} sh_path_out;

#define SH_MAX_BODIES 32

/* All paths at the body placements body_H (n_bodies, 4, 4), homogeneous matrices in the
 * world frame (Pinocchio's oMi), as shoulder.muscles._evaluate and line_coordinates.
 * Returns the number of ellipsoid rows that did not converge, or -1 if n_bodies
 * exceeds SH_MAX_BODIES. */
int64_t sh_paths(const sh_path_model *m, const double *body_H, sh_path_out *out);

/* ---------------------------------------------------------------- Hill forces
 * shoulder.hill.force_parts of n frames of nb bundles (lengths and their rates (n, nb)): the
 * active and passive coefficients (n, nb), F(a) = a·active + passive. Per bundle: L0 cos α0,
 * v_max L0 cos α0, F0 cos α0 and the tendon slack length (nb); c holds the curves' constants
 * in the order below (shoulder/hill.py defines them). Returns 0, or 1 + the index of the first
 * non-finite length or rate (the outputs are then incomplete). */

enum {
    SH_HILL_ACTIVE_WIDTH, SH_HILL_ACTIVE_CLIP, SH_HILL_FV_CURVATURE, SH_HILL_FV_PLATEAU, SH_HILL_FV_TOE_FROM,
    SH_HILL_FV_TOE_ZERO, SH_HILL_FV_TOE_GAIN, SH_HILL_FV_ECC_C, SH_HILL_PE_S, SH_HILL_PE_DEN, SH_HILL_PE_X_LIN,
    SH_HILL_N_CONSTANTS
};

int64_t sh_hill_force_parts(int64_t n, int64_t nb, const double *fibre_scale, const double *velocity_scale,
                            const double *f0_along, const double *slack, const double *c, const double *length,
                            const double *velocity, double *active, double *passive);

/* ---------------------------------------------------------------- cartilage pressure
 * The elastic foundation of shoulder.pressure on a cap mesh of m nodes: points and
 * normals (3, m), one row per coordinate (the transposes of CapMesh.points_m and
 * normals), from O; areas (m); balls ((m + 7) / 8, 4) from sh_pressure_balls, or NULL
 * (the kernel then computes them). law is one of SH_LAW_*, with its parameters k1, k2:
 * the confined modulus M (linear), C10 (neo-Hookean), α and β (exponential), Pa.
 * head_radius r_H and thickness h (both layers) in m. */
#define SH_LAW_LINEAR 0
#define SH_LAW_NEO_HOOKEAN 1
#define SH_LAW_EXPONENTIAL 2

#define SH_PRESSURE_BLOCK 8 /* nodes per pruning ball */

/* The pruning balls of a mesh: for each run of SH_PRESSURE_BLOCK nodes (the last may be
 * shorter), the centre (3) and radius (1) of a ball that holds them. The loops over the
 * nodes skip a run whose ball cannot reach the head (a sixth of a match's time: pressure.c). */
void sh_pressure_balls(int64_t m, const double *points, double *balls);

/* Outcomes of sh_pressure_evaluate and sh_pressure_match. */
#define SH_PRESSURE_CONVERGED 0  /* |F(H) − F| ≤ tolerance |F| (sh_pressure_evaluate: done) */
#define SH_PRESSURE_STRAIN 1     /* the force needs more than 90 % strain */
#define SH_PRESSURE_STALLED 2    /* the Newton iteration stalled or ran out of iterations */
#define SH_PRESSURE_NO_MEMORY -1 /* no room for the kernel's scratch */

/* shoulder.pressure._evaluate at the head centre H (3): pressure p (m), force (3) and
 * its Jacobian dF/dH J (3, 3). Returns 0 or SH_PRESSURE_NO_MEMORY. */
int64_t sh_pressure_evaluate(int64_t m, const double *points, const double *normals, const double *areas,
                             const double *balls, double head_radius, double thickness, int64_t law, double k1,
                             double k2, const double *H, double *p, double *force, double *J);

/* The force match of shoulder.pressure.contact_pressure(..., force_N=F) after its off-cap
 * check (F non-zero, on the cap; clearance = R − r_H > 0): the bracket at 90 % strain, the
 * 1-D Newton along −F/|F|, then Newton on H with tolerance and max_iterations as there.
 * Returns an SH_PRESSURE_* outcome; H (3) and force (3) are those of the last iterate,
 * iterations the Newton iterations when converged (else 0), p (m, or NULL) the pressure
 * of H when converged. */
int64_t sh_pressure_match(int64_t m, const double *points, const double *normals, const double *areas,
                          const double *balls, double head_radius, double thickness, int64_t law, double k1, double k2,
                          double clearance, const double *F, double tolerance, int64_t max_iterations,
                          double *H, int64_t *iterations, double *p, double *force);

/* The sums of shoulder.pressure._record for the pressure p (m) on the nodes points (3, m)
 * of areas (m): out (7) = Σ p A, Σ p A x (3), the peak pressure, the loaded area (p > 0)
 * and whether an outer node (outer[i] != 0) is loaded (1.0 or 0.0). */
void sh_pressure_summary(int64_t m, const double *points, const double *areas, const uint8_t *outer, const double *p,
                         double *out);

#endif
