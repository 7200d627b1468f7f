/* The two passes of shoulder/csrc/pressure.c over a mesh, in quads of doubles: included there once per
 * vector unit, with
 *   VQ         the quad's type,
 *   QF(op)     its operations (set, load, store, add, sub, mul, div, sqrt, gt, min, and, any, sum),
 *   QNAME(fn)  the name of this unit's version of fn,
 *   QATTR      the attributes of its functions (the target instruction set), and
 *   QINLINE    those of the helpers, to be inlined into their loops.
 * The arithmetic is the same for every unit (see "quads of doubles" in pressure.c). */

/* The pressure and p' of a quad of nodes where `on`, zero elsewhere (strain ε = δ / h, capped). */
QINLINE void QNAME(quad_law)(const foundation *f, int linear, VQ delta, VQ on, VQ *p, VQ *dp)
{
    const VQ ec = QF(min)(QF(div)(delta, QF(set)(f->thickness)), QF(set)(MAX_STRAIN));
    if (linear) {
        *p = QF(and)(QF(mul)(QF(set)(f->k1), ec), on), *dp = QF(and)(QF(set)(f->k1), on);
        return;
    }
    double le[4], lo[4], lp[4] = {0.0, 0.0, 0.0, 0.0}, ld[4] = {0.0, 0.0, 0.0, 0.0};
    QF(store)(le, ec), QF(store)(lo, QF(and)(QF(set)(1.0), on));
    for (int l = 0; l < 4; l++)
        if (lo[l] != 0.0) hyperelastic(f, le[l], &lp[l], &ld[l]);
    *p = QF(load)(lp), *dp = QF(load)(ld);
}

/* Quad i of a row of the mesh: nodes i … i + 3, the missing ones of a last partial quad repeating
 * the last node (their lanes are masked off). */
QINLINE VQ QNAME(quad)(const double *row, int64_t i, int64_t m)
{
    if (i + 4 <= m) return QF(load)(row + i);
    double t[4];
    for (int l = 0; l < 4; l++) t[l] = row[i + l < m ? i + l : m - 1];
    return QF(load)(t);
}

/* The force at H, the law fixed (`linear`: no calls in the loop). Runs of BLOCK nodes whose ball
 * cannot reach the head are skipped; the others are listed, with p, A p' and |x − H| of their nodes
 * (f->p, f->w, f->d; off contact 0, 0 and |x − H| or |x − H|²: anything positive). */
QINLINE void QNAME(force_loop)(foundation *f, int linear, const double *H, double *force)
{
    const double *X = f->x[0], *Y = f->x[1], *Z = f->x[2], *U = f->u[0], *V = f->u[1], *W = f->u[2], *A = f->areas;
    const VQ zero = QF(set)(0.0), rh = QF(set)(f->head_radius);
    const VQ far2 = QF(set)(f->head_radius * f->head_radius * (1.0 + 1e-12)); /* |x − H|² beyond: δ < 0 for sure */
    const VQ H0 = QF(set)(H[0]), H1 = QF(set)(H[1]), H2 = QF(set)(H[2]);
    const double lanes[4] = {0.0, 1.0, 2.0, 3.0};
    double *P = f->p, *Wd = f->w, *D = f->d;
    VQ F0 = zero, F1 = zero, F2 = zero;
    const int64_t m = f->m;
    int64_t n_active = 0;
    for (int64_t b4 = 0; b4 < f->n_blocks; b4 += 4) {
        /* Four balls at once (the padding past the last reaches nothing): which can reach the head. */
        const VQ e0 = QF(sub)(QF(load)(f->ball_xyz[0] + b4), H0), e1 = QF(sub)(QF(load)(f->ball_xyz[1] + b4), H1);
        const VQ e2 = QF(sub)(QF(load)(f->ball_xyz[2] + b4), H2);
        const VQ near = QF(gt)(QF(load)(f->reach2 + b4), QF(add)(QF(add)(QF(mul)(e0, e0), QF(mul)(e1, e1)), QF(mul)(e2, e2)));
        if (!QF(any)(near)) continue;
        double reaches[4]; /* per ball: +0 if it cannot reach (else all ones, a NaN, or 1.0) */
        QF(store)(reaches, near);
        for (int64_t b = b4; b < b4 + 4; b++) {
            if (reaches[b - b4] == 0.0) continue;
            f->active[n_active++] = b;
            const int64_t i1 = (b + 1) * BLOCK < m ? (b + 1) * BLOCK : m;
            for (int64_t i = b * BLOCK; i < i1; i += 4) {
                const VQ x = QNAME(quad)(X, i, m), y = QNAME(quad)(Y, i, m), z = QNAME(quad)(Z, i, m);
                const VQ r0 = QF(sub)(x, H0), r1 = QF(sub)(y, H1), r2 = QF(sub)(z, H2);
                /* |x − H|² in the order numpy's einsum("ij,ij->i") sums it: (x² + z²) + y². */
                const VQ d2 = QF(add)(QF(add)(QF(mul)(r0, r0), QF(mul)(r2, r2)), QF(mul)(r1, r1));
                if (!QF(any)(QF(gt)(far2, d2))) { /* all clearly beyond r_H: no contact, no square root */
                    QF(store)(P + i, zero), QF(store)(Wd + i, zero), QF(store)(D + i, d2);
                    continue;
                }
                const VQ dist = QF(sqrt)(d2), delta = QF(sub)(rh, dist);
                VQ on = QF(gt)(delta, zero);
                if (i + 4 > m) on = QF(and)(on, QF(gt)(QF(set)((double)(m - i) - 0.5), QF(load)(lanes)));
                VQ pv = zero, dp = zero;
                if (QF(any)(on)) {
                    const VQ u = QNAME(quad)(U, i, m), v = QNAME(quad)(V, i, m), w = QNAME(quad)(W, i, m);
                    QNAME(quad_law)(f, linear, delta, on, &pv, &dp);
                    const VQ pa = QF(mul)(pv, QNAME(quad)(A, i, m));
                    F0 = QF(add)(F0, QF(mul)(pa, u)), F1 = QF(add)(F1, QF(mul)(pa, v)), F2 = QF(add)(F2, QF(mul)(pa, w));
                }
                /* (P, Wd and D have room for a last partial quad.) */
                QF(store)(P + i, pv), QF(store)(Wd + i, QF(mul)(QNAME(quad)(A, i, m), dp)), QF(store)(D + i, dist);
            }
        }
    }
    f->n_active = n_active;
    memcpy(f->at, H, sizeof f->at);
    force[0] = -QF(sum)(F0), force[1] = -QF(sum)(F1), force[2] = -QF(sum)(F2);
}

QATTR static void QNAME(force_linear)(foundation *f, const double *H, double *force) { QNAME(force_loop)(f, 1, H, force); }
QATTR static void QNAME(force_general)(foundation *f, const double *H, double *force) { QNAME(force_loop)(f, 0, H, force); }

/* ∂F/∂H (3×3, row-major) at the H of the last force pass: −Σ k u (x − H)ᵀ, k = A p' / (h |x − H|)
 * in the reference's order (0 off contact). */
QATTR static void QNAME(jacobian)(const foundation *f, double *J)
{
    const double *X = f->x[0], *Y = f->x[1], *Z = f->x[2], *U = f->u[0], *V = f->u[1], *W = f->u[2];
    const double *Wd = f->w, *D = f->d;
    const VQ zero = QF(set)(0.0), h = QF(set)(f->thickness);
    const VQ H0 = QF(set)(f->at[0]), H1 = QF(set)(f->at[1]), H2 = QF(set)(f->at[2]);
    VQ J00 = zero, J01 = zero, J02 = zero, J10 = zero, J11 = zero, J12 = zero, J20 = zero, J21 = zero, J22 = zero;
    const int64_t m = f->m;
    for (int64_t n = 0; n < f->n_active; n++) {
        const int64_t i0 = f->active[n] * BLOCK, i1 = i0 + BLOCK < m ? i0 + BLOCK : m;
        for (int64_t i = i0; i < i1; i += 4) {
            const VQ k = QF(div)(QF(load)(Wd + i), QF(mul)(h, QF(load)(D + i)));
            const VQ q0 = QF(mul)(QF(sub)(QNAME(quad)(X, i, m), H0), k);
            const VQ q1 = QF(mul)(QF(sub)(QNAME(quad)(Y, i, m), H1), k);
            const VQ q2 = QF(mul)(QF(sub)(QNAME(quad)(Z, i, m), H2), k);
            const VQ u = QNAME(quad)(U, i, m), v = QNAME(quad)(V, i, m), w = QNAME(quad)(W, i, m);
            J00 = QF(add)(J00, QF(mul)(u, q0)), J01 = QF(add)(J01, QF(mul)(u, q1)), J02 = QF(add)(J02, QF(mul)(u, q2));
            J10 = QF(add)(J10, QF(mul)(v, q0)), J11 = QF(add)(J11, QF(mul)(v, q1)), J12 = QF(add)(J12, QF(mul)(v, q2));
            J20 = QF(add)(J20, QF(mul)(w, q0)), J21 = QF(add)(J21, QF(mul)(w, q1)), J22 = QF(add)(J22, QF(mul)(w, q2));
        }
    }
    J[0] = -QF(sum)(J00), J[1] = -QF(sum)(J01), J[2] = -QF(sum)(J02);
    J[3] = -QF(sum)(J10), J[4] = -QF(sum)(J11), J[5] = -QF(sum)(J12);
    J[6] = -QF(sum)(J20), J[7] = -QF(sum)(J21), J[8] = -QF(sum)(J22);
}
