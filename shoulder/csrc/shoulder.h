/* Compiled kernels of shoulder: muscle-path wrapping and path assembly.
 *
 * These are C ports of the numpy reference implementations in shoulder/wrapping.py
 * and shoulder/muscles.py, with the same algorithms, conventions and results (to
 * rounding for the closed forms, to the Newton tolerance for the ellipsoid). The
 * Python side (shoulder/native.py) builds this library, loads it with ctypes and
 * tests every kernel against its reference.
 *
 * Conventions: arrays are C-contiguous doubles (int64 for indices, uint8 for
 * flags); points are rows of 3; rotations are row-major 3x3. SI units (metres).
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

#endif
