/* Hill-type muscle forces: shoulder.hill.force_parts compiled. See shoulder.h.
 *
 * For bundle i of frame k, with x = (L − L_s)/(L0 cos α0) − 1 and Ṽ = L̇/(v_max L0 cos α0):
 *
 *     active  = F0 cos α0 · fL(x) · fV(Ṽ),   fL = exp(−min(x², clip²)/γ)
 *     passive = F0 cos α0 · fPE(x)
 *
 * fV: Ṽ > 0 the eccentric hyperbola 1 + (F_len − 1)(1 − c/(Ṽ + c)); Ṽ_toe ≤ Ṽ ≤ 0 Hill's
 * (1 + Ṽ)/(1 − Ṽ/A_f); below, the toe A (max(Ṽ, Ṽ_0) − Ṽ_0)². fPE: 0 for x ≤ 0, then
 * (e^{s x} − 1 − s x)/D, and its tangent beyond x_lin. The constants come from shoulder/hill.py
 * (the curves' one definition), in the order of SH_HILL_*; the operations are those of its numpy
 * code, in its order, so the two agree to the last bit but for exp and expm1 (libm's and numpy's
 * may differ by an ulp).
 */
#include <math.h>

#include "shoulder.h"

int64_t sh_hill_force_parts(int64_t n, int64_t nb, const double *fibre_scale, const double *velocity_scale,
                            const double *f0_along, const double *slack, const double *c, const double *length,
                            const double *velocity, double *active, double *passive)
{
    const double gamma = c[SH_HILL_ACTIVE_WIDTH], clip2 = c[SH_HILL_ACTIVE_CLIP] * c[SH_HILL_ACTIVE_CLIP];
    const double af = c[SH_HILL_FV_CURVATURE], rise = c[SH_HILL_FV_PLATEAU] - 1.0, toe_from = c[SH_HILL_FV_TOE_FROM];
    const double toe_zero = c[SH_HILL_FV_TOE_ZERO], toe_gain = c[SH_HILL_FV_TOE_GAIN], ecc = c[SH_HILL_FV_ECC_C];
    const double s = c[SH_HILL_PE_S], den = c[SH_HILL_PE_DEN], x_lin = c[SH_HILL_PE_X_LIN];
    for (int64_t k = 0; k < n * nb; k++) {
        const int64_t i = k % nb;
        const double x = (length[k] - slack[i]) / fibre_scale[i] - 1.0;
        const double v = velocity[k] / velocity_scale[i];
        if (!isfinite(x) || !isfinite(v)) return k + 1; /* the caller's validating path names it */
        const double x2 = x * x;
        const double fl = exp((x2 < clip2 ? x2 : clip2) / -gamma);
        double fv;
        if (v > 0.0) {
            fv = 1.0 + rise * (1.0 - ecc / (v + ecc));
        } else if (v >= toe_from) {
            fv = (1.0 + v) / (1.0 - v / af);
        } else {
            const double u = (v > toe_zero ? v : toe_zero) - toe_zero;
            fv = toe_gain * u * u;
        }
        double pe = 0.0;
        if (x > 0.0) {
            const double sx = s * (x < x_lin ? x : x_lin), e = expm1(sx);
            pe = (e - sx) / den;
            if (x > x_lin) pe = pe + s * e / den * (x - x_lin);
        }
        active[k] = fl * f0_along[i] * fv;
        passive[k] = pe * f0_along[i];
    }
    return 0;
}
