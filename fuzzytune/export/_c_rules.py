"""C99 text of the rule-base evaluator that :mod:`fuzzytune.export.c` generates.

The exact geometry is a C port of the engine's kernel (``fuzzytune/engines/_kernels.py``,
``docs/engine.md`` "The compiled kernel"): the same algorithm, statement for statement, so
the C agrees with the engine to round-off. ``@P@`` is replaced by the symbol prefix.
Every buffer is a file-scope static array sized when the code is generated (no allocation);
the evaluation is therefore not reentrant (one caller at a time).
"""

from __future__ import annotations

__all__ = ["RUNTIME", "EXTRAS", "sections"]

RUNTIME = r"""
/* ---- input membership functions (docs/rulefile.md formulas) ------------------------------ */
static double @P@logistic(double z)
{
    double e = exp(-fabs(z));
    return z >= 0.0 ? 1.0 / (1.0 + e) : e / (1.0 + e);
}

static double @P@s_curve(double x, double a, double b)
{
    double mid, t;
    if (x >= b) {
        return 1.0;
    }
    if (!(b > a) || x <= a) {
        return 0.0;
    }
    mid = 0.5 * (a + b);
    if (x <= mid) {
        t = (x - a) / (b - a);
        return 2.0 * t * t;
    }
    t = (x - b) / (b - a);
    return 1.0 - 2.0 * t * t;
}

static double @P@trap_curve(double x, double a, double b, double c, double d)
{
    if (x >= b && x <= c) {
        return 1.0;
    }
    if (b > a && x > a && x < b) {
        return (x - a) / (b - a);
    }
    if (d > c && x > c && x < d) {
        return (d - x) / (d - c);
    }
    return 0.0;
}

static double @P@clamp01(double y)
{
    return y < 0.0 ? 0.0 : (y > 1.0 ? 1.0 : y);
}

/* a point list p = x_1, y_1, x_2, y_2, ... of n points: linear between them, the end values
   outside, at a vertical step (equal x) the last point's y */
static double @P@pwl(const double *p, long n, double x)
{
    long lo = 0, hi = n, k;
    double x0, x1, y0, y1;
    if (n == 1) {
        return p[1];
    }
    if (x < p[0]) {
        return p[1];
    }
    if (x >= p[2 * (n - 1)]) {
        return p[2 * (n - 1) + 1];
    }
    while (lo < hi) { /* k = the number of points with px <= x */
        long mid = lo + (hi - lo) / 2;
        if (p[2 * mid] <= x) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    k = lo < 1 ? 1 : (lo > n - 1 ? n - 1 : lo);
    x0 = p[2 * (k - 1)];
    x1 = p[2 * k];
    y0 = p[2 * (k - 1) + 1];
    y1 = p[2 * k + 1];
    if (!(x1 > x0)) {
        return y1;
    }
    return y0 + (x - x0) / (x1 - x0) * (y1 - y0);
}

static double @P@mf(int kind, const double *p, long np, double x)
{
    double y = 0.0, z1, z2;
    switch (kind) {
    case 0: /* gauss */
        z1 = (x - p[0]) / p[1];
        y = exp(-0.5 * (z1 * z1));
        break;
    case 1: /* gauss2: left half times right half (top < 1 if mean1 > mean2) */
        y = 1.0;
        if (x < p[0]) {
            z1 = (x - p[0]) / p[1];
            y = exp(-0.5 * (z1 * z1));
        }
        if (x > p[2]) {
            z2 = (x - p[2]) / p[3];
            y *= exp(-0.5 * (z2 * z2));
        }
        break;
    case 2: /* trap */
        y = @P@trap_curve(x, p[0], p[1], p[2], p[3]);
        break;
    case 3: /* tri */
        y = @P@trap_curve(x, p[0], p[1], p[1], p[2]);
        break;
    case 4: /* gbell */
        y = 1.0 / (1.0 + pow(fabs((x - p[2]) / p[0]), 2.0 * p[1]));
        break;
    case 5: /* sigmoid */
        y = @P@logistic(p[1] * (x - p[0]));
        break;
    case 6: /* dsigmoid */
        z1 = p[1] * (x - p[0]);
        z2 = p[3] * (x - p[2]);
        y = fabs((z1 + z2) > 0.0 ? @P@logistic(-z2) - @P@logistic(-z1)
                                 : @P@logistic(z1) - @P@logistic(z2));
        break;
    case 7: /* psigmoid */
        y = @P@logistic(p[1] * (x - p[0])) * @P@logistic(p[3] * (x - p[2]));
        break;
    case 8: /* s */
        y = @P@s_curve(x, p[0], p[1]);
        break;
    case 9: /* z */
        y = 1.0 - @P@s_curve(x, p[0], p[1]);
        break;
    case 10: /* pi */
        z1 = @P@s_curve(x, p[0], p[1]);
        z2 = 1.0 - @P@s_curve(x, p[2], p[3]);
        y = z1 < z2 ? z1 : z2;
        break;
    case 11: /* pwl */
        y = @P@pwl(p, np / 2, x);
        break;
    case 12: /* concave (fuzzylite): 0.5 at the inflection, 1 from the end on */
        if (p[0] < p[1]) {
            y = x < p[1] ? (p[1] - p[0]) / (2.0 * p[1] - p[0] - x) : 1.0;
        } else {
            y = x > p[1] ? (p[0] - p[1]) / (p[0] - 2.0 * p[1] + x) : 1.0;
        }
        break;
    case 13: /* cosine (fuzzylite) */
        y = (x >= p[0] - 0.5 * p[1] && x <= p[0] + 0.5 * p[1])
                ? 0.5 * (1.0 + cos(2.0 / p[1] * @P@PI * (x - p[0])))
                : 0.0;
        break;
    case 14: /* spike (fuzzylite) */
        y = exp(-fabs(10.0 / p[1] * (x - p[0])));
        break;
    case 15: { /* semiellipse (fuzzylite) */
        double s = p[0] < p[1] ? p[0] : p[1], e = p[0] < p[1] ? p[1] : p[0];
        double r = 0.5 * (e - s), c = s + r, q;
        q = r * r - (x - c) * (x - c);
        y = (x >= s && x <= e) ? sqrt(q > 0.0 ? q : 0.0) / r : 0.0;
        break;
    }
    case 16: /* binary (fuzzylite): direction +1 or -1 */
        y = (p[1] > 0.0 ? x >= p[0] : x <= p[0]) ? 1.0 : 0.0;
        break;
    default: { /* 17: arc (fuzzylite): a quarter circle from 0 at start to 1 at end */
        double s = p[0], e = p[1], r = e - s, q = r * r - (x - e) * (x - e), arc;
        int between = s < e ? (s <= x && x <= e) : (e <= x && x <= s);
        int beyond = s < e ? x > e : x < e;
        arc = sqrt(q > 0.0 ? q : 0.0) / fabs(r);
        y = between ? arc : (beyond ? 1.0 : 0.0);
        break;
    }
    }
    if (y != y) {
        y = 0.0;
    }
    return @P@clamp01(y);
}

/* ---- the kernel's geometry ------------------------------------------------------------- */
/*@@PIECES@@*/
static double @P@min2(double a, double b)
{
    return a < b ? a : b;
}

static double @P@max2(double a, double b)
{
    return a > b ? a : b;
}

static double @P@segment_solve(double p0, double p1, double length, double rem)
{
    double disc, den, t;
    if (length <= 0.0) {
        return 0.0;
    }
    disc = p0 * p0 + 2.0 * (p1 - p0) * rem / length;
    if (disc < 0.0) {
        disc = 0.0;
    }
    den = p0 + sqrt(disc);
    t = den > 0.0 ? 2.0 * rem / den : 0.0;
    return @P@min2(@P@max2(t, 0.0), length);
}

static double @P@maximal(int method, const unsigned char *ok, const double *port, long n,
                         double span)
{
    double som = HUGE_VAL, lom = -HUGE_VAL, wsum = 0.0, msum = 0.0, length;
    long i, j, q, first, last;
    for (i = 0; i < n; ++i) {
        if (ok[i]) {
            som = @P@min2(som, port[2 * i]);
            lom = @P@max2(lom, port[2 * i + 1]);
        }
    }
    if (method == 3) {
        return som;
    }
    if (method == 4) {
        return lom;
    }
    i = 0;
    while (i < n) {
        if (!ok[i]) {
            ++i;
            continue;
        }
        first = i;
        last = i;
        length = port[2 * i + 1] - port[2 * i];
        j = i + 1;
        while (j < n) {
            if (!ok[j]) {
                ++j;
                continue;
            }
            if (port[2 * last + 1] != port[2 * j]) {
                break;
            }
            length += port[2 * j + 1] - port[2 * j];
            last = j;
            ++j;
        }
        if (length >= @P@TIE_XTOL * span) {
            for (q = first; q <= last; ++q) {
                if (ok[q]) {
                    double w = port[2 * q + 1] - port[2 * q];
                    wsum += w;
                    msum += w * 0.5 * (port[2 * q] + port[2 * q + 1]);
                }
            }
        }
        i = last + 1;
    }
    if (wsum > 0.0) {
        return msum / wsum;
    }
    return 0.5 * (som + lom);
}

/* linear pieces pc[i] = (u, v, yu, yv), i < g; NaN when empty */
static double @P@defuzz_pieces(int method, const double *pc, long g, double span,
                               unsigned char *ok, double *port)
{
    long i;
    double total = 0.0, top = 0.0, thr;
    if (method <= 1) {
        double half, cum, xl, xr;
        for (i = 0; i < g; ++i) {
            total += 0.5 * (pc[4 * i + 1] - pc[4 * i]) * (pc[4 * i + 2] + pc[4 * i + 3]);
        }
        if (!(total > 0.0)) {
            return NAN;
        }
        if (method == 0) {
            double moment = 0.0;
            for (i = 0; i < g; ++i) {
                double u = pc[4 * i], v = pc[4 * i + 1], yu = pc[4 * i + 2], yv = pc[4 * i + 3];
                moment += (v - u) * (u * (2.0 * yu + yv) + v * (yu + 2.0 * yv)) / 6.0;
            }
            return moment / total;
        }
        half = 0.5 * total;
        cum = 0.0;
        xl = pc[4 * (g - 1) + 1];
        for (i = 0; i < g; ++i) {
            double area = 0.5 * (pc[4 * i + 1] - pc[4 * i]) * (pc[4 * i + 2] + pc[4 * i + 3]);
            if (cum + area >= half) {
                xl = pc[4 * i] + @P@segment_solve(pc[4 * i + 2], pc[4 * i + 3],
                                                   pc[4 * i + 1] - pc[4 * i], half - cum);
                break;
            }
            cum += area;
        }
        cum = 0.0;
        xr = pc[0];
        for (i = g - 1; i >= 0; --i) {
            double area = 0.5 * (pc[4 * i + 1] - pc[4 * i]) * (pc[4 * i + 2] + pc[4 * i + 3]);
            if (cum + area >= half) {
                xr = pc[4 * i + 1] - @P@segment_solve(pc[4 * i + 3], pc[4 * i + 2],
                                                       pc[4 * i + 1] - pc[4 * i], half - cum);
                break;
            }
            cum += area;
        }
        return 0.5 * (xl + xr);
    }
    for (i = 0; i < g; ++i) {
        if (pc[4 * i + 1] > pc[4 * i]) {
            top = @P@max2(top, @P@max2(pc[4 * i + 2], pc[4 * i + 3]));
        }
    }
    if (!(top > 0.0)) {
        return NAN;
    }
    thr = top * (1.0 - @P@MAX_RTOL);
    for (i = 0; i < g; ++i) {
        double u = pc[4 * i], v = pc[4 * i + 1], length = v - u, f;
        double a = length > 0.0 ? pc[4 * i + 2] : 0.0;
        double b = length > 0.0 ? pc[4 * i + 3] : 0.0;
        int in_u = a >= thr, in_v = b >= thr;
        ok[i] = (unsigned char)(in_u || in_v);
        if (in_u) {
            port[2 * i] = u;
        } else {
            f = b != a ? (b - thr) / (b - a) : 0.0;
            port[2 * i] = v - length * @P@min2(@P@max2(f, 0.0), 1.0);
        }
        if (in_v) {
            port[2 * i + 1] = v;
        } else {
            f = a != b ? (a - thr) / (a - b) : 0.0;
            port[2 * i + 1] = u + length * @P@min2(@P@max2(f, 0.0), 1.0);
        }
    }
    return @P@maximal(method, ok, port, g, span);
}

/* the engine's sampled reading (fuzzytune/engines/sampled.py defuzzify_samples): centroid and
   bisector of the polyline through the samples y[0..r-1] at u[0..r-1], maxima as samples */
static double @P@defuzz_samples(int method, const double *u, const double *y, long r,
                                double *cum)
{
    long i, j;
    if (method <= 1) {
        double total = 0.0, moment = 0.0, half, left, right, f, c0, c1, d0, d1;
        cum[0] = 0.0;
        for (i = 0; i + 1 < r; ++i) {
            double dx = u[i + 1] - u[i], area = 0.5 * dx * (y[i] + y[i + 1]);
            total += area;
            cum[i + 1] = cum[i] + area;
            moment += dx * (u[i] * (2.0 * y[i] + y[i + 1]) + u[i + 1] * (y[i] + 2.0 * y[i + 1]));
        }
        if (!(total > 0.0)) {
            return NAN;
        }
        if (method == 0) {
            return moment / 6.0 / total;
        }
        half = 0.5 * cum[r - 1];
        for (i = 0; i < r && !(cum[i] >= half); ++i) {
        }
        if (i >= r) {
            i = 0; /* argmax of an all-false row */
        }
        i = i < 1 ? 1 : (i > r - 1 ? r - 1 : i);
        for (j = r - 1; j >= 0 && !(cum[j] <= half); --j) {
        }
        if (j < 0) {
            j = r - 1;
        }
        j = j < 0 ? 0 : (j > r - 2 ? r - 2 : j);
        c0 = cum[i - 1];
        c1 = cum[i];
        f = c1 > c0 ? (half - c0) / (c1 - c0) : 1.0;
        f = f < 0.0 ? 0.0 : (f > 1.0 ? 1.0 : f);
        left = u[i - 1] + f * (u[i] - u[i - 1]);
        d0 = cum[j];
        d1 = cum[j + 1];
        f = d1 > d0 ? (half - d0) / (d1 - d0) : 0.0;
        f = f < 0.0 ? 0.0 : (f > 1.0 ? 1.0 : f);
        right = u[j] + f * (u[j + 1] - u[j]);
        return 0.5 * (left + right);
    } else {
        double top = y[0], thr, sum = 0.0;
        long count = 0, first = -1, last = -1;
        for (i = 1; i < r; ++i) {
            top = y[i] > top ? y[i] : top;
        }
        if (!(top > 0.0)) {
            return NAN;
        }
        thr = top * (1.0 - @P@MAX_RTOL);
        for (i = 0; i < r; ++i) {
            if (y[i] >= thr) {
                if (first < 0) {
                    first = i;
                }
                last = i;
                sum += u[i];
                ++count;
            }
        }
        if (method == 3) {
            return u[first];
        }
        if (method == 4) {
            return u[last];
        }
        if (method == 5) { /* mom_first: the middle of the first run of maximal samples */
            for (j = first + 1; j < r && y[j] >= thr; ++j) {
            }
            return 0.5 * (u[first] + u[j - 1]);
        }
        return sum / (double)count;
    }
}

/*@@KERNEL@@*/
static void @P@sort(double *v, long n)
{
    long gap, i, j;
    for (gap = n / 2; gap > 0; gap /= 2) {
        for (i = gap; i < n; ++i) {
            double x = v[i];
            for (j = i; j >= gap && v[j - gap] > x; j -= gap) {
                v[j] = v[j - gap];
            }
            v[j] = x;
        }
    }
}

static double @P@log_c(const double *seg, long i)
{
    if (seg[8 * i + 7] < 0.5) {
        return seg[8 * i + 2];
    }
    return seg[8 * i + 6] > 0.0 ? log(seg[8 * i + 6]) : -HUGE_VAL;
}

static double @P@ipow(double z, double k)
{
    int n = (int)k, i;
    double p = 1.0;
    if (n > 8) {
        return pow(z, (double)n);
    }
    for (i = 0; i < n; ++i) {
        p *= z;
    }
    return p;
}

static double @P@mu_f(const double *fac, long q, double x)
{
    return @P@min2(@P@max2((x - fac[5 * q + 2]) * fac[5 * q + 1], fac[5 * q + 3]), fac[5 * q + 4]);
}

static double @P@probor_at(double x, double c0, double cp, int direct, long f0, long nsl,
                           const double *fac)
{
    long q;
    if (direct) {
        double p = cp;
        for (q = f0; q < f0 + nsl; ++q) {
            p *= @P@ipow(1.0 - @P@mu_f(fac, q, x), fac[5 * q]);
        }
        return 1.0 - p;
    } else {
        double s = c0;
        for (q = f0; q < f0 + nsl; ++q) {
            double mu = @P@mu_f(fac, q, x);
            if (mu >= 1.0) {
                return 1.0;
            }
            s += fac[5 * q] * log1p(-mu);
        }
        return -expm1(s);
    }
}

static double @P@probor_area(double x0, double length, double c0, double cp, int direct,
                             long f0, long nsl, const double *fac)
{
    double half = 0.5 * length, mid = x0 + half, total = 0.0;
    int i;
    for (i = 0; i < 6; ++i) {
        double x = mid + half * @P@GL_X[i];
        total += @P@GL_W[i] * @P@probor_at(x, c0, cp, direct, f0, nsl, fac);
    }
    return half * total;
}

static double @P@solve_probor(double start, double length, double rem, double sign, double c0,
                              double cp, int direct, long f0, long nsl, const double *fac)
{
    double lo_t = 0.0, hi_t = @P@max2(length, 0.0), t, tol;
    long step;
    t = 0.5 * hi_t;
    tol = 4e-16 * (fabs(start) + hi_t);
    for (step = 0; step < @P@BISECTION_STEPS; ++step) {
        double x0 = sign > 0.0 ? start : start - t, gval, slope, newton;
        int okn;
        gval = @P@probor_area(x0, t, c0, cp, direct, f0, nsl, fac) - rem;
        if (gval == 0.0) {
            break;
        }
        if (gval < 0.0) {
            lo_t = t;
        } else {
            hi_t = t;
        }
        slope = @P@probor_at(start + sign * t, c0, cp, direct, f0, nsl, fac);
        newton = slope > 0.0 ? t - gval / slope : -1.0;
        okn = newton >= lo_t && newton <= hi_t && step % 8 != 7;
        if (okn && fabs(newton - t) <= tol) {
            t = newton;
            break;
        }
        if (hi_t - lo_t <= tol) {
            t = 0.5 * (lo_t + hi_t);
            break;
        }
        t = okn ? newton : 0.5 * (lo_t + hi_t);
    }
    return start + sign * @P@min2(@P@max2(t, 0.0), @P@max2(length, 0.0));
}

static double @P@cut_probor(double inside, double outside, double thr, double span, double c0,
                            double cp, int direct, long f0, long nsl, const double *fac)
{
    double lo_x = @P@min2(inside, outside), hi_x = @P@max2(inside, outside);
    double a, b, fa, fb, tol;
    int side = 0;
    long it;
    if (nsl == 1 && fac[5 * f0 + 1] != 0.0 && c0 > -HUGE_VAL) {
        double mu = -expm1((log1p(-thr) - c0) / fac[5 * f0]), x, step;
        int k;
        mu = @P@min2(@P@max2(mu, fac[5 * f0 + 3]), fac[5 * f0 + 4]);
        x = @P@min2(@P@max2(fac[5 * f0 + 2] + mu / fac[5 * f0 + 1], lo_x), hi_x);
        step = 4e-16 * (span + fabs(x));
        for (k = 0; k < 64; ++k) {
            if (@P@probor_at(x, c0, cp, direct, f0, nsl, fac) >= thr) {
                return x;
            }
            x = inside > outside ? x + step : x - step;
            x = @P@min2(@P@max2(x, lo_x), hi_x);
            step *= 2.0;
        }
    }
    a = inside;
    b = outside;
    fa = @P@probor_at(a, c0, cp, direct, f0, nsl, fac) - thr;
    fb = @P@probor_at(b, c0, cp, direct, f0, nsl, fac) - thr;
    tol = 2e-16 * (span + fabs(a));
    for (it = 0; it < @P@BISECTION_STEPS; ++it) {
        double m, fm;
        if (fabs(b - a) <= tol) {
            break;
        }
        if (it % 8 == 7 || !(fa > fb)) {
            m = 0.5 * (a + b);
        } else {
            m = a + (b - a) * fa / (fa - fb);
            if (!(@P@min2(a, b) < m && m < @P@max2(a, b))) {
                m = 0.5 * (a + b);
            }
        }
        fm = @P@probor_at(m, c0, cp, direct, f0, nsl, fac) - thr;
        if (fm >= 0.0) {
            a = m;
            fa = fm;
            if (side == 1) {
                fb *= 0.5;
            }
            side = 1;
        } else {
            b = m;
            fb = fm;
            if (side == -1) {
                fa *= 0.5;
            }
            side = -1;
        }
    }
    return a;
}

static double @P@defuzz_probor(int method, long g, double span, double *seg, const double *fac,
                               unsigned char *ok, double *port, int direct)
{
    long i, q;
    double top = 0.0, thr;
    if (method <= 1) {
        double total = 0.0, moment = 0.0, half_total, cum, xl, xr;
        for (i = 0; i < g; ++i) {
            double u = seg[8 * i], v = seg[8 * i + 1], c0 = seg[8 * i + 2], length = v - u;
            long f0 = (long)seg[8 * i + 3], nsl = (long)seg[8 * i + 4];
            double area, mom;
            if (nsl == 0) {
                area = length * (direct ? (1.0 - seg[8 * i + 6]) : -expm1(c0));
                mom = area * 0.5 * (u + v);
            } else {
                double half = 0.5 * length, mid = u + half, degree = 0.0;
                int nodes, k, dir = seg[8 * i + 7] > 0.5;
                area = 0.0;
                mom = 0.0;
                for (q = f0; q < f0 + nsl; ++q) {
                    degree += fac[5 * q];
                }
                nodes = (int)ceil(0.5 * (degree + 2.0));
                nodes = nodes < 1 ? 1 : (nodes > 6 ? 6 : nodes);
                for (k = 0; k < nodes; ++k) {
                    double x = mid + half * @P@GL_NX[nodes - 1][k];
                    double f = @P@probor_at(x, c0, seg[8 * i + 6], dir, f0, nsl, fac);
                    area += @P@GL_NW[nodes - 1][k] * f;
                    mom += @P@GL_NW[nodes - 1][k] * f * x;
                }
                area *= half;
                mom *= half;
                direct = dir;
            }
            seg[8 * i + 5] = area;
            total += area;
            moment += mom;
        }
        if (direct && !(total >= 1e-5 * span)) {
            return HUGE_VAL;
        }
        if (!(total > 0.0)) {
            return NAN;
        }
        if (method == 0) {
            return moment / total;
        }
        half_total = 0.5 * total;
        cum = 0.0;
        xl = seg[8 * (g - 1) + 1];
        for (i = 0; i < g; ++i) {
            if (cum + seg[8 * i + 5] >= half_total) {
                xl = @P@solve_probor(seg[8 * i], seg[8 * i + 1] - seg[8 * i], half_total - cum, 1.0,
                                     @P@log_c(seg, i), seg[8 * i + 6], direct,
                                     (long)seg[8 * i + 3], (long)seg[8 * i + 4], fac);
                break;
            }
            cum += seg[8 * i + 5];
        }
        cum = 0.0;
        xr = seg[0];
        for (i = g - 1; i >= 0; --i) {
            if (cum + seg[8 * i + 5] >= half_total) {
                xr = @P@solve_probor(seg[8 * i + 1], seg[8 * i + 1] - seg[8 * i],
                                     half_total - cum, -1.0, @P@log_c(seg, i), seg[8 * i + 6],
                                     direct, (long)seg[8 * i + 3], (long)seg[8 * i + 4], fac);
                break;
            }
            cum += seg[8 * i + 5];
        }
        return 0.5 * (xl + xr);
    }
    for (i = 0; i < g; ++i) {
        double u = seg[8 * i], v = seg[8 * i + 1], c0 = seg[8 * i + 2], xm, fu, fv, fm;
        long f0 = (long)seg[8 * i + 3], nsl = (long)seg[8 * i + 4];
        if (!(v > u)) {
            continue;
        }
        xm = 0.5 * (u + v);
        if (seg[8 * i + 7] > 0.5) {
            fu = @P@probor_at(u, c0, seg[8 * i + 6], 1, f0, nsl, fac);
            fv = @P@probor_at(v, c0, seg[8 * i + 6], 1, f0, nsl, fac);
            fm = @P@probor_at(xm, c0, seg[8 * i + 6], 1, f0, nsl, fac);
        } else {
            fu = @P@probor_at(u, c0, seg[8 * i + 6], 0, f0, nsl, fac);
            fv = @P@probor_at(v, c0, seg[8 * i + 6], 0, f0, nsl, fac);
            fm = @P@probor_at(xm, c0, seg[8 * i + 6], 0, f0, nsl, fac);
        }
        seg[8 * i + 5] = fm;
        port[2 * (2 * i)] = fu;
        port[2 * (2 * i) + 1] = fv;
        top = @P@max2(top, @P@max2(fu, @P@max2(fv, fm)));
    }
    if (direct && !(top >= 1e-3)) {
        return HUGE_VAL;
    }
    if (!(top > 0.0)) {
        return NAN;
    }
    thr = top * (1.0 - @P@MAX_RTOL);
    for (i = 0; i < g; ++i) {
        double u = seg[8 * i], v = seg[8 * i + 1], c0 = @P@log_c(seg, i), fu, fv, fm, mid;
        long f0 = (long)seg[8 * i + 3], nsl = (long)seg[8 * i + 4];
        int in_u, in_v;
        if (!(v > u)) {
            ok[2 * i] = 0;
            ok[2 * i + 1] = 0;
            continue;
        }
        fu = port[2 * (2 * i)];
        fv = port[2 * (2 * i) + 1];
        fm = seg[8 * i + 5];
        in_u = fu >= thr;
        in_v = fv >= thr;
        mid = 0.5 * (u + v);
        if (in_u && in_v && fm >= thr) {
            ok[2 * i] = 1;
            port[2 * (2 * i)] = u;
            port[2 * (2 * i) + 1] = v;
            ok[2 * i + 1] = 0;
            continue;
        }
        ok[2 * i] = (unsigned char)in_u;
        port[2 * (2 * i)] = u;
        port[2 * (2 * i) + 1] = u;
        if (in_u) {
            port[2 * (2 * i) + 1] = @P@cut_probor(u, in_v ? mid : v, thr, span, c0,
                                                  seg[8 * i + 6], direct, f0, nsl, fac);
        }
        ok[2 * i + 1] = (unsigned char)in_v;
        port[2 * (2 * i + 1)] = v;
        port[2 * (2 * i + 1) + 1] = v;
        if (in_v) {
            port[2 * (2 * i + 1)] = @P@cut_probor(v, in_u ? mid : u, thr, span, c0,
                                                  seg[8 * i + 6], direct, f0, nsl, fac);
        }
    }
    return @P@maximal(method, ok, port, 2 * g, span);
}

/* One output of piecewise-linear terms (trap/tri/pwl), rules grouped per term (the kernel's
   defuzzify_points for one row). h[s] is the strength of pair s; the pairs of term t are
   offsets[t]..offsets[t+1]. The terms' lines on static interval kn are the piece-table entries
   iv[kn]..iv[kn+1]: pz[2e] = term, pz[2e+1] = zone; pl[6e..6e+5] = the line's foot f (where it
   is 0: mu = |x - f| slope), a plateau's height, the slope |dy/dx|, 1/slope (dx/dy), the line's
   min and max y (the kernel's piece_table). */
typedef struct {
    long nt, nk, total_k;
    const long *offsets;
    const long *iv, *pz;
    const double *pl;
    const double *knots;
    double lo, hi;
    int agg, method, prod;
    long *ti, *ent;
    double *wt, *lev, *pre, *pprod, *pc, *port, *seg, *fac, *ya, *yb;
    unsigned char *ok;
    long *active;
} @P@pieces_t;

#define @P@RISE 1
#define @P@FLAT 2
#define @P@FALL 3

static double @P@pieces(const @P@pieces_t *P, const double *h)
{
    const long nt = P->nt, nk = P->nk;
    const int agg = P->agg, prod = P->prod;
    const double span = P->hi - P->lo;
    const int grouped = (agg == 2 || agg == 3) && !prod;
    long *ti = P->ti, *active = P->active, *ent = P->ent;
    const long *iv = P->iv, *pz = P->pz;
    const double *pl = P->pl;
    double *wt = P->wt, *lev = P->lev, *pre = P->pre, *pprod = P->pprod;
    double *pc = P->pc, *port = P->port, *seg = P->seg, *fac = P->fac, *ya = P->ya, *yb = P->yb;
    unsigned char *ok = P->ok;
    long t, s, j, k, kn, q, pos, g, nf, na;
    int attempt, direct_row = agg == 3;
    double value = NAN;
    for (attempt = 0; attempt < 2; ++attempt) {
        pos = 0;
        for (t = 0; t < nt; ++t) {
            long s0 = P->offsets[t], s1 = P->offsets[t + 1], base;
            double acc, prod_acc;
            ti[5 * t] = pos;
            if (prod && agg == 3) {
                /* probor of scaled sets: every rule keeps its own factor 1 - h mu (no clip
                   points; the strengths are stored unsorted) */
                k = s1 - s0;
                for (s = 0; s < k; ++s) {
                    lev[pos + s] = h[s0 + s];
                }
                ti[5 * t + 1] = 0;
                ti[5 * t + 4] = k;
                pos += k;
                continue;
            }
            if (prod) {
                acc = agg == 2 ? 0.0 : h[s0];
                for (s = s0; s < s1; ++s) {
                    if (agg == 2) {
                        acc += h[s];
                    } else if (agg == 0) {
                        acc = @P@max2(acc, h[s]);
                    } else {
                        acc = @P@min2(acc, h[s]);
                    }
                }
                wt[t] = acc;
                ti[5 * t + 1] = 0;
                continue;
            }
            if (grouped) {
                k = s1 - s0;
                for (s = 0; s < k; ++s) {
                    lev[pos + s] = @P@min2(h[s0 + s], 1.0);
                }
                @P@sort(lev + pos, k);
            } else {
                k = 1;
                acc = h[s0];
                for (s = s0; s < s1; ++s) {
                    acc = agg == 0 ? @P@max2(acc, h[s]) : @P@min2(acc, h[s]);
                }
                lev[pos] = @P@min2(acc, 1.0);
            }
            ti[5 * t + 1] = k;
            base = pos + t;
            acc = 0.0;
            pre[base] = 0.0;
            pprod[base] = 1.0;
            prod_acc = 1.0;
            for (j = 0; j < k; ++j) {
                double lv = lev[pos + j];
                if (agg == 3) {
                    if (!direct_row) {
                        acc += lv < 1.0 ? log1p(-lv) : -HUGE_VAL;
                    }
                    prod_acc *= 1.0 - lv;
                    pprod[base + j + 1] = prod_acc;
                } else {
                    acc += lv;
                }
                pre[base + j + 1] = acc;
            }
            pos += k;
        }
        g = 0;
        nf = 0;
        for (kn = 0; kn < nk - 1; ++kn) {
            double x0 = P->knots[kn], x1 = P->knots[kn + 1], x;
            long p;
            if (!(x1 > x0)) {
                continue;
            }
            if (agg == 1 && iv[kn + 1] - iv[kn] < nt) {
                /* min over all rules: a term that is 0 here makes the aggregate 0 */
                pc[4 * g] = x0;
                pc[4 * g + 1] = x1;
                pc[4 * g + 2] = 0.0;
                pc[4 * g + 3] = 0.0;
                ++g;
                continue;
            }
            na = 0;
            for (p = iv[kn]; p < iv[kn + 1]; ++p) {
                double xl = pl[6 * p], yl = pl[6 * p + 1], wl = pl[6 * p + 3];
                long b0, z = pz[2 * p + 1];
                t = pz[2 * p];
                ent[t] = p;
                b0 = ti[5 * t];
                k = ti[5 * t + 1];
                j = 0;
                if (z == @P@RISE) {
                    while (j < k && xl + lev[b0 + j] * wl <= x0) {
                        ++j;
                    }
                } else if (z == @P@FLAT) {
                    if (yl >= 1.0) {
                        j = k;
                    } else {
                        while (j < k && lev[b0 + j] <= yl) {
                            ++j;
                        }
                    }
                } else {
                    while (j < k && xl - lev[b0 + j] * wl > x0) {
                        ++j;
                    }
                }
                ti[5 * t + 2] = z;
                ti[5 * t + 3] = j;
                active[na] = t;
                ++na;
            }
            x = x0;
            while (x < x1) {
                double e = x1;
                for (q = 0; q < na; ++q) {
                    const double *L;
                    t = active[q];
                    j = ti[5 * t + 3];
                    L = pl + 6 * ent[t];
                    if (ti[5 * t + 2] == @P@RISE && j < ti[5 * t + 1]) {
                        e = @P@min2(e, L[0] + lev[ti[5 * t] + j] * L[3]);
                    } else if (ti[5 * t + 2] == @P@FALL && j > 0) {
                        e = @P@min2(e, L[0] - lev[ti[5 * t] + j - 1] * L[3]);
                    }
                }
                if (e > x) {
                    if (agg == 3) {
                        double c0 = 0.0, cp = 1.0;
                        long f0 = nf;
                        for (q = 0; q < na; ++q) {
                            long z;
                            const double *L;
                            t = active[q];
                            L = pl + 6 * ent[t];
                            k = ti[5 * t + 1];
                            j = ti[5 * t + 3];
                            z = ti[5 * t + 2];
                            if (prod) {
                                /* a flat zone: constant factors 1 - h; a sloped one: one
                                   factor per rule, h folded into the slope and the clamp */
                                for (s = ti[5 * t]; s < ti[5 * t] + ti[5 * t + 4]; ++s) {
                                    double hv = lev[s];
                                    if (z == @P@FLAT) {
                                        double hy = hv * L[1];
                                        if (!direct_row) {
                                            c0 += hy < 1.0 ? log1p(-hy) : -HUGE_VAL;
                                        }
                                        cp *= 1.0 - hy;
                                    } else if (hv > 0.0) {
                                        fac[5 * nf] = 1.0;
                                        if (z == @P@RISE) {
                                            fac[5 * nf + 1] = L[2] * hv;
                                            fac[5 * nf + 2] = L[0];
                                        } else {
                                            fac[5 * nf + 1] = -L[2] * hv;
                                            fac[5 * nf + 2] = L[0];
                                        }
                                        fac[5 * nf + 3] = hv * L[4];
                                        fac[5 * nf + 4] = hv * L[5];
                                        ++nf;
                                    }
                                }
                                continue;
                            }
                            if (!direct_row) {
                                c0 += pre[ti[5 * t] + t + j];
                            }
                            cp *= pprod[ti[5 * t] + t + j];
                            if (k > j && z != @P@FLAT) {
                                fac[5 * nf] = (double)(k - j);
                                if (z == @P@RISE) {
                                    fac[5 * nf + 1] = L[2];
                                    fac[5 * nf + 2] = L[0];
                                } else {
                                    fac[5 * nf + 1] = -L[2];
                                    fac[5 * nf + 2] = L[0];
                                }
                                fac[5 * nf + 3] = j > 0 ? lev[ti[5 * t] + j - 1] : 0.0;
                                fac[5 * nf + 4] = j < k ? lev[ti[5 * t] + j] : 1.0;
                                ++nf;
                            } else if (k > j) {
                                /* a plateau below 1: the unclipped rules' constant share */
                                if (!direct_row) {
                                    c0 += (double)(k - j) * log1p(-L[1]);
                                }
                                cp *= @P@ipow(1.0 - L[1], (double)(k - j));
                            }
                        }
                        seg[8 * g] = x;
                        seg[8 * g + 1] = e;
                        seg[8 * g + 2] = c0;
                        seg[8 * g + 3] = (double)f0;
                        seg[8 * g + 4] = (double)(nf - f0);
                        seg[8 * g + 6] = cp;
                        seg[8 * g + 7] = direct_row ? 1.0 : 0.0;
                        ++g;
                    } else {
                        double s_u = 0.0, s_v = 0.0;
                        for (q = 0; q < na; ++q) {
                            double mlo, mhi, mu_u, mu_v, fu, fv;
                            const double *L;
                            long z;
                            t = active[q];
                            L = pl + 6 * ent[t];
                            z = ti[5 * t + 2];
                            k = ti[5 * t + 1];
                            j = ti[5 * t + 3];
                            mlo = j > 0 ? lev[ti[5 * t] + j - 1] : 0.0;
                            mhi = j < k ? lev[ti[5 * t] + j] : 1.0;
                            if (z == @P@RISE) {
                                mu_u = (x - L[0]) * L[2];
                                mu_v = (e - L[0]) * L[2];
                            } else if (z == @P@FALL) {
                                mu_u = (L[0] - x) * L[2];
                                mu_v = (L[0] - e) * L[2];
                            } else {
                                mu_u = L[1];
                                mu_v = L[1];
                            }
                            mu_u = @P@min2(@P@max2(mu_u, mlo), mhi);
                            mu_v = @P@min2(@P@max2(mu_v, mlo), mhi);
                            if (prod) {
                                fu = wt[t] * mu_u;
                                fv = wt[t] * mu_v;
                            } else {
                                double base = pre[ti[5 * t] + t + j];
                                fu = base + (double)(k - j) * mu_u;
                                fv = base + (double)(k - j) * mu_v;
                            }
                            s_u += fu;
                            s_v += fv;
                            ya[q] = fu;
                            yb[q] = fv;
                        }
                        if (agg == 2 || na <= 1) {
                            pc[4 * g] = x;
                            pc[4 * g + 1] = e;
                            if (agg == 2) {
                                pc[4 * g + 2] = s_u;
                                pc[4 * g + 3] = s_v;
                            } else if (na == 1) {
                                pc[4 * g + 2] = ya[0];
                                pc[4 * g + 3] = yb[0];
                            } else {
                                pc[4 * g + 2] = 0.0;
                                pc[4 * g + 3] = 0.0;
                            }
                            ++g;
                        } else {
                            double sgn = agg == 0 ? 1.0 : -1.0, tau = 0.0, start_val;
                            long cur = 0;
                            for (k = 1; k < na; ++k) {
                                double dk = sgn * (ya[k] - ya[cur]);
                                if (dk > 0.0 ||
                                    (dk == 0.0 &&
                                     sgn * ((yb[k] - ya[k]) - (yb[cur] - ya[cur])) > 0.0)) {
                                    cur = k;
                                }
                            }
                            start_val = ya[cur];
                            for (;;) {
                                double sc = yb[cur] - ya[cur], best_tau = 1.0, xs, xe, end_val;
                                long best = -1;
                                for (k = 0; k < na; ++k) {
                                    double sk, den, tk;
                                    if (k == cur) {
                                        continue;
                                    }
                                    sk = yb[k] - ya[k];
                                    den = sgn * (sk - sc);
                                    if (den <= 0.0) {
                                        continue;
                                    }
                                    tk = sgn * (ya[cur] - ya[k]) / den;
                                    if (tk > tau &&
                                        (tk < best_tau ||
                                         (tk == best_tau && best >= 0 &&
                                          sgn * (sk - (yb[best] - ya[best])) > 0.0))) {
                                        best_tau = tk;
                                        best = k;
                                    }
                                }
                                xs = x + tau * (e - x);
                                if (best < 0) {
                                    xe = e;
                                    end_val = yb[cur];
                                } else {
                                    xe = x + best_tau * (e - x);
                                    end_val = ya[cur] + best_tau * sc;
                                }
                                if (xe > xs) {
                                    pc[4 * g] = xs;
                                    pc[4 * g + 1] = xe;
                                    pc[4 * g + 2] = start_val;
                                    pc[4 * g + 3] = end_val;
                                    ++g;
                                }
                                if (best < 0) {
                                    break;
                                }
                                tau = best_tau;
                                cur = best;
                                start_val = end_val;
                            }
                        }
                    }
                    x = e;
                }
                for (q = 0; q < na; ++q) {
                    const double *L;
                    t = active[q];
                    L = pl + 6 * ent[t];
                    k = ti[5 * t + 1];
                    if (ti[5 * t + 2] == @P@RISE) {
                        while (ti[5 * t + 3] < k &&
                               L[0] + lev[ti[5 * t] + ti[5 * t + 3]] * L[3] <= x) {
                            ti[5 * t + 3] += 1;
                        }
                    } else if (ti[5 * t + 2] == @P@FALL) {
                        while (ti[5 * t + 3] > 0 &&
                               L[0] - lev[ti[5 * t] + ti[5 * t + 3] - 1] * L[3] <= x) {
                            ti[5 * t + 3] -= 1;
                        }
                    }
                }
            }
        }
        if (agg == 3) {
            value = @P@defuzz_probor(P->method, g, span, seg, fac, ok, port, direct_row);
            if (value == HUGE_VAL) {
                direct_row = 0;
                continue;
            }
        } else {
            value = @P@defuzz_pieces(P->method, pc, g, span, ok, port);
        }
        break;
    }
    return value;
}
"""


def sections() -> tuple[str, str, str, str]:
    """The runtime's four parts: memberships (always), linear-piece defuzzification (pieces
    outputs), sampled defuzzification (sampled outputs), the kernel (pieces outputs); unused
    static functions would not compile under ``-Werror``."""
    head, rest = RUNTIME.split("/*@@PIECES@@*/")
    pieces, kernel = rest.split("/*@@KERNEL@@*/")
    samples_at = pieces.index("/* the engine's sampled reading")
    return head, pieces[:samples_at], pieces[samples_at:], kernel


#: Version-3 helpers, each emitted only when an artifact uses it (an unused static function
#: would not compile under ``-Werror``): fuzzylite's hedges, its norms, Tsukamoto values.
#: The formulas are those of fuzzytune/frozen.py (and so of the engine), operation for
#: operation; none keeps state.
EXTRAS = {
    "hedge": r"""
/* fuzzylite's hedges (code: 0 any, 1 extremely, 2 not, 3 seldom, 4 somewhat, 5 very) and
   Octave's "power P" (6: y^P) */
static double @P@hedge(int code, double p, double y)
{
    switch (code) {
    case 0:
        return 1.0;
    case 1:
        return y <= 0.5 ? 2.0 * y * y : 1.0 - 2.0 * (1.0 - y) * (1.0 - y);
    case 2:
        return 1.0 - y;
    case 3:
        return y <= 0.5 ? sqrt(0.5 * y) : 1.0 - sqrt(0.5 * (1.0 - y));
    case 4:
        return sqrt(y);
    case 5:
        return y * y;
    default:
        return pow(y, p);
    }
}
""",
    "norm": r"""
/* fuzzylite's t-norms (0-6) and s-norms (7-14), fuzzytune/rulebase/norms.py */
static double @P@norm(int code, double a, double b)
{
    double s, q;
    switch (code) {
    case 0: /* min */
        return b < a ? b : a;
    case 1: /* prod */
        return a * b;
    case 2: /* bounded_difference */
        s = a + b - 1.0;
        return s > 0.0 ? s : 0.0;
    case 3: /* drastic_product */
        return (a > b ? a : b) == 1.0 ? (b < a ? b : a) : 0.0;
    case 4: /* einstein_product */
        return (a * b) / (2.0 - (a + b - a * b));
    case 5: /* hamacher_product */
        s = a + b;
        return s != 0.0 ? (a * b) / (s - a * b) : 0.0;
    case 6: /* nilpotent_minimum */
        return a + b > 1.0 ? (b < a ? b : a) : 0.0;
    case 7: /* max */
        return b > a ? b : a;
    case 8: /* probor */
        return a + b - a * b;
    case 9: /* bounded_sum */
        s = a + b;
        return s < 1.0 ? s : 1.0;
    case 10: /* drastic_sum */
        return (b < a ? b : a) == 0.0 ? (b > a ? b : a) : 1.0;
    case 11: /* einstein_sum */
        return (a + b) / (1.0 + a * b);
    case 12: /* hamacher_sum, 1 - (1 - a)(1 - b) / (1 - ab), clipped */
        s = a * b;
        q = s != 1.0 ? (1.0 - a) * (1.0 - b) / (1.0 - s) : 0.0;
        q = 1.0 - q;
        return q < 0.0 ? 0.0 : (q > 1.0 ? 1.0 : q);
    case 13: /* nilpotent_maximum */
        return a + b < 1.0 ? (b > a ? b : a) : 1.0;
    default: /* 14: normalized_sum */
        s = a + b;
        return s / (1.0 > s ? 1.0 : s);
    }
}
""",
    "tsukamoto": r"""
/* Tsukamoto: the point where a monotonic term (trap 2, sigmoid 5, s 8, z 9, concave 12,
   arc 17) takes the degree 0 < w <= 1; fl6: fuzzylite 5/6's formulas */
static double @P@tsukamoto(int kind, const double *p, double w, double lo, double hi, int fl6)
{
    double z, d, first, second, lo_root, hi_root;
    int up;
    switch (kind) {
    case 2:
        if (p[2] >= hi && p[1] > lo) {
            return p[0] + (p[1] - p[0]) * w;
        }
        return p[3] - (p[3] - p[2]) * w;
    case 5:
        z = p[0] + log(1.0 / w - 1.0) / -p[1];
        if (fl6) {
            up = p[1] >= 0.0;
            if (fabs(w - 1.0) < 1e-6) {
                z = up ? hi : lo;
            }
            if (fabs(w) < 1e-6) {
                z = up ? lo : hi;
            }
        }
        return z;
    case 8:
    case 9:
        d = p[1] - p[0];
        if (fl6) {
            lo_root = sqrt(w * d * d / 2.0);
            hi_root = sqrt(d * d * (w - 1.0) / -2.0);
            first = p[0] + (kind == 8 ? lo_root : hi_root);
            second = p[1] + (kind == 8 ? hi_root : lo_root);
            return fabs(w - @P@mf(kind, p, 2, first)) < fabs(w - @P@mf(kind, p, 2, second))
                       ? first
                       : second;
        }
        if (kind == 8) {
            return w <= 0.5 ? p[0] + d * sqrt(w / 2.0) : p[1] - d * sqrt((1.0 - w) / 2.0);
        }
        return w <= 0.5 ? p[1] - d * sqrt(w / 2.0) : p[0] + d * sqrt((1.0 - w) / 2.0);
    case 12:
        z = fl6 ? @P@mf(12, p, 2, w) : w;
        return (p[0] - p[1]) / z + 2.0 * p[1] - p[0];
    default: /* 17: arc */
        return p[1] + (p[0] < p[1] ? -1.0 : 1.0) * fabs(p[1] - p[0]) * sqrt(1.0 - w * w);
    }
}
""",
}
