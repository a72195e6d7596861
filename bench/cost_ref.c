/* Compiled reference of toolkit.planning.PathCost.evaluate (formulation "penalty") for
 * bench/speed.py: the same arithmetic, one candidate at a time, plain loops, no
 * pre-filter (every segment against every obstacle).  Built by bench/speed.py with
 * `gcc -O3 -march=native -shared -fPIC`; loaded with ctypes.
 *
 * cost = L + beta * (sum_k max(R_k - d_k, 0) + out-of-box distance), L the length of
 * the sampled chord-length natural cubic spline through start, the n control points
 * and goal, q samples per knot interval, d_k the exact distance from the polyline to
 * centre k.  Returns the costs in out[P].
 */
#include <math.h>

void path_costs(int P, int n, const double *cp, const double *start, const double *goal, int q,
                int K, const double *cx, const double *cy, const double *R, const double *box,
                double beta, double *out)
{
    int m = n + 2, S = (m - 1) * q + 1;
    double y[2][64], h[64], M[2][64], c[64], d[64], px[4096], py[4096];
    for (int p = 0; p < P; p++) {
        for (int j = 0; j < 2; j++) {
            y[j][0] = start[j];
            y[j][m - 1] = goal[j];
            for (int i = 0; i < n; i++) y[j][i + 1] = cp[(p * n + i) * 2 + j];
        }
        double total = 0.0;
        for (int i = 0; i < m - 1; i++) {
            double dx = y[0][i + 1] - y[0][i], dy = y[1][i + 1] - y[1][i];
            h[i] = sqrt(dx * dx + dy * dy);
            total += h[i];
        }
        double floor_h = 1e-6 * (total > 1e-12 ? total : 1e-12);
        for (int i = 0; i < m - 1; i++) if (h[i] < floor_h) h[i] = floor_h;
        /* natural spline: tridiagonal system for the interior second derivatives (Thomas) */
        for (int j = 0; j < 2; j++) {
            M[j][0] = M[j][m - 1] = 0.0;
            int k = m - 2;
            for (int i = 0; i < k; i++) {
                double s0 = (y[j][i + 1] - y[j][i]) / h[i], s1 = (y[j][i + 2] - y[j][i + 1]) / h[i + 1];
                double diag = 2.0 * (h[i] + h[i + 1]), rhs = 6.0 * (s1 - s0);
                c[i] = diag;
                d[i] = rhs;
            }
            for (int i = 1; i < k; i++) {
                double w = h[i] / c[i - 1];
                c[i] -= w * h[i];
                d[i] -= w * d[i - 1];
            }
            for (int i = k - 1; i >= 0; i--) {
                double v = d[i] - (i + 1 < k ? h[i + 1] * M[j][i + 2] : 0.0);
                M[j][i + 1] = v / c[i];
            }
        }
        /* sample: q points per interval, power form in a = f h */
        int s = 0;
        for (int i = 0; i < m - 1; i++) {
            double hi = h[i];
            for (int t = 0; t < q; t++, s++) {
                double a = hi * t / q;
                double v[2];
                for (int j = 0; j < 2; j++) {
                    double c1 = (y[j][i + 1] - y[j][i]) / hi - hi * (2.0 * M[j][i] + M[j][i + 1]) / 6.0;
                    double c3 = (M[j][i + 1] - M[j][i]) / (6.0 * hi);
                    v[j] = y[j][i] + a * (c1 + a * (0.5 * M[j][i] + a * c3));
                }
                px[s] = v[0];
                py[s] = v[1];
            }
        }
        px[0] = start[0]; py[0] = start[1];
        px[S - 1] = goal[0]; py[S - 1] = goal[1];
        /* length, box, penetration */
        double L = 0.0, xlo = px[0], xhi = px[0], ylo = py[0], yhi = py[0];
        for (int i = 1; i < S; i++) {
            double dx = px[i] - px[i - 1], dy = py[i] - py[i - 1];
            L += sqrt(dx * dx + dy * dy);
            if (px[i] < xlo) xlo = px[i];
            if (px[i] > xhi) xhi = px[i];
            if (py[i] < ylo) ylo = py[i];
            if (py[i] > yhi) yhi = py[i];
        }
        double o = fmax(fmax(box[0] - xlo, xhi - box[1]), fmax(box[2] - ylo, yhi - box[3]));
        double pen = o > 0.0 ? o : 0.0;
        for (int k = 0; k < K; k++) {
            double best = INFINITY;
            for (int i = 0; i + 1 < S; i++) {
                double ax = px[i], ay = py[i], dx = px[i + 1] - ax, dy = py[i + 1] - ay;
                double wx = cx[k] - ax, wy = cy[k] - ay, dd = dx * dx + dy * dy;
                double t = dd > 0.0 ? (wx * dx + wy * dy) / dd : 0.0;
                t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
                double ex = wx - t * dx, ey = wy - t * dy, e2 = ex * ex + ey * ey;
                if (e2 < best) best = e2;
            }
            double depth = R[k] - sqrt(best);
            if (depth > 0.0) pen += depth;
        }
        out[p] = L + beta * pen;
    }
}
