#!/usr/bin/env python3
"""Derive every Sharp Kelvinlet from its definition and check the paper's printed forms.

Run from the repository root:  python3 kernels/derive/derive.py
(needs sympy >= 1.12 and mpmath; takes about a minute).

What it does, in order:
 1. Builds the six 3D and six 2D kernels from their *definitions*, never from the printed text:
    K = A I + B r r^T; the Laplacian of a radial (A, B) pair in d dimensions is
    (Lap A + 2B, Lap B + 4B'/r) with Lap f = f'' + (d-1) f'/r (checked below against a
    Cartesian Laplacian of the matrix entries); Laplacian kernels are -Lap K, bi-Laplacian
    kernels Lap^2 K (eq. 14); cusped kernels are the eps-convolution of eq. (8) with the
    monomial density of eq. (9), n = 1, 3, 5 in 3D and n = 0, 2, 4 in 2D.
 2. Compares each with the printed equation (3), (10), (15)-(18), (20)-(23), (25), (26), exactly,
    and prints which ones differ and how.
 3. Prints the 3D kernels in the variables used by the Rust code (q = 1/R1, s = 1/(R + R1),
    R = r/eps, R1 = sqrt(1 + R^2)), where every form is a short polynomial with no
    cancellation, and checks the compact A that the f32 brush uses for the cusped Laplacian
    kernels against the definitions.
 4. Writes kernels/src/kernels/series_2d.rs: the Taylor coefficients in s of the 2D cusped
    kernels (their tails cancel catastrophically in closed form).
 5. Writes kernels/tests/data/reference.csv: the verified forms evaluated with mpmath at 80
    digits, the table the Rust accuracy tests compare against.
 6. Checks the affine brushes (kernels/src/affine.rs): the gradient construction
    u_i = sum_jk d_k K_ij F_jk against its radial form, the gradient at the centre, the radial
    factors' coefficient tables the Rust code ships, and the 2017 closed forms of the
    Kelvinlet's twist and scale.
"""
import os, struct, sys
import sympy as sp
import mpmath

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
r, e, e0, a, b, u = sp.symbols("r epsilon epsilon0 a b u", positive=True)
R, R1, s = sp.symbols("R R1 s", positive=True)
x, y, z = sp.symbols("x y z", real=True)


def lap(f, d):
    return sp.diff(f, r, 2) + (d - 1) / r * sp.diff(f, r)


def lap_pair(K, d):
    A, B = K
    return (sp.simplify(lap(A, d) + 2 * B), sp.simplify(lap(B, d) + 4 * sp.diff(B, r) / r))


def check_pair_identity():
    """The radial Laplacian rule against a Cartesian Laplacian of K_xy and K_xx (3D)."""
    A = sp.Function("A")
    B = sp.Function("B")
    rr = sp.sqrt(x**2 + y**2 + z**2)
    for (i, j) in ((x, x), (x, y)):
        entry = (A(rr) if i == j else 0) + B(rr) * i * j
        cart = sum(sp.diff(entry, v, 2) for v in (x, y, z))
        LA, LB = lap_pair((A(r), B(r)), 3)
        rule = ((LA if i == j else 0) + LB * i * j).subs(r, rr)
        assert sp.simplify((cart - rule).doit()) == 0


def smooth_family(K0, d):
    L1 = lap_pair(K0, d)
    L2 = lap_pair(L1, d)
    return [K0, (-L1[0], -L1[1]), L2]


def convolve(K, n, d):
    """eq. (8) with eta(e; e0, n) = (n+1) e^n / e0^(n+1) on [0, e0]."""
    out = []
    for c in K:
        if d == 3:  # e de = du/2 with u = r^2 + e^2 turns every term into a power of u
            f = c * (n + 1) * e ** (n - 1) / e0 ** (n + 1) / 2
            f = sp.expand(sp.simplify(f.subs(e, sp.sqrt(u - r**2))))
            F = sp.integrate(f, (u, r**2, r**2 + e0**2))
        else:
            F = sp.integrate(sp.expand(c * (n + 1) * e**n / e0 ** (n + 1)), (e, 0, e0))
        out.append(sp.simplify(F))
    return out


re_ = sp.sqrt(r**2 + e**2)
K3 = smooth_family(((a - b) / re_ + a * e**2 / (2 * re_**3), b / re_**3), 3)
K2 = smooth_family((2 * (b - a) * sp.log(re_) + a * e**2 / re_**2, 2 * b / re_**2), 2)
C3 = [convolve(K, n, 3) for K, n in zip(K3, (1, 3, 5))]
C2 = [convolve(K, n, 2) for K, n in zip(K2, (0, 2, 4))]
NAMES = ["kelvinlet", "laplacian", "bilaplacian", "cusp", "cusp_laplacian", "cusp_bilaplacian"]
DERIVED = {3: K3 + C3, 2: K2 + C2}

# The printed forms, transcribed as printed (cusped ones write eps for eps0).
E = e0
rp = sp.sqrt(r**2 + E**2)
Rr, R1r = r / E, sp.sqrt((r / E) ** 2 + 1)
at = sp.atan(E / r)
PRINTED = {
    (3, "kelvinlet"): ((a - b) / rp + a / 2 * E**2 / rp**3, b / rp**3),
    (3, "laplacian"): ((15 * a * E**4 - 2 * b * rp**2 * (5 * E**2 + 2 * r**2)) / (2 * rp**7),
                       3 * b * (7 * E**2 + 2 * r**2) / rp**7),
    (3, "bilaplacian"): (105 * E**4 * (3 * a * (E**2 - 2 * r**2) - 2 * b * rp**2) / (2 * rp**11),
                         945 * b * E**4 / rp**11),
    (3, "cusp"): (a / E**2 * (r**2 / rp + 3 * rp - 4 * r) + 2 * b / E**2 * (r - rp),
                  2 * b / E**2 * (1 / r - 1 / rp)),
    (3, "cusp_laplacian"): (
        2 / (E**4 * rp**5) * ((15 * a - 10 * b) * E**6 + (90 * a - 88 * b) * E**4 * r**2
                              + 120 * E**2 * r**4 * (a - b) + 48 * (a - b) * r * (r**5 - rp**5)),
        -12 * b / (E**4 * r * rp**5) * (2 * E**2 * r**2 * (4 * rp - 5 * r) + 4 * r**4 * (rp - r)
                                         + E**4 * (4 * rp - 7 * r))),
    (3, "cusp_bilaplacian"): (
        9 / (E**5 * R1r**10) * (a * (-512 * Rr * R1r**10 + (((((512 * Rr**2 + 2304) * Rr**2 + 4032) * Rr**2
                                  + 3360) * Rr**2 + 1260) * Rr**2 + 105) * R1r)
                                + 2 * b * (128 * Rr * R1r**10 - R1r**3 * (35 + Rr**2 * (280 + Rr**2 * (560 + Rr**2 * (448 + 128 * Rr**2)))))),
        18 * b / (E**7 * Rr * R1r**9) * (128 * R1r**9 - Rr * (Rr**2 * (Rr**2 * (Rr**2 * (128 * Rr**2 + 576) + 1008) + 840) + 315))),
    (2, "kelvinlet"): (2 * (b - a) * sp.log(rp) + a * E**2 / rp**2, 2 * b / rp**2),
    (2, "laplacian"): (4 * (2 * a * E**4 - b * (2 * E**4 + 3 * E**2 * r**2 + r**4)) / rp**6,
                       8 * b * (3 * E**2 + r**2) / rp**6),
    (2, "bilaplacian"): (96 * E**4 * (a * (E**2 - 3 * r**2) - b * (E**2 + r**2)) / rp**10,
                         768 * b * E**4 / rp**10),
    (2, "cusp"): (2 * (b - a) * sp.log(rp) + (2 * b - 3 * a) * (r / E * at - 1), 2 * b * at / (E * r)),
    (2, "cusp_laplacian"): (3 / E**3 * (E**3 * (5 * a - 2 * b) / rp**2 + 5 * (3 * a - 2 * b) * (r * at - E)
                                        + 2 * a * E**5 / rp**4),
                            6 * b / E**3 * ((7 * E**3 + 5 * E * r**2) / rp**4 - 5 * at / r)),
    (2, "cusp_bilaplacian"): (5 / (E**5 * rp**8) * (96 * (a - b) * E**9 + r * (3 * a - 2 * b) * (
        279 * E**7 * r + 511 * E**5 * r**3 + 385 * E**3 * r**5 + 105 * E * r**7 - 105 * rp**8 * at)),
        10 * b / E**5 * (105 * at / r - E * (279 * E**6 + 511 * E**4 * r**2 + 385 * E**2 * r**4 + 105 * r**6) / rp**8)),
}


# The corrected forms documented in the crate docs, in the paper's style.
CORRECTED = {
    (3, "cusp_laplacian"): (
        2 / (E**4 * rp**5) * ((15 * a - 10 * b) * E**6 + (90 * a - 46 * b) * E**4 * r**2
                              + 60 * (2 * a - b) * E**2 * r**4 + 24 * (2 * a - b) * r * (r**5 - rp**5)),
        -PRINTED[(3, "cusp_laplacian")][1]),
    (2, "cusp_laplacian"): tuple(-c for c in PRINTED[(2, "cusp_laplacian")]),
}


def dimensionless(expr):
    return sp.simplify(expr.subs(e0, 1).subs(e, 1).subs(r, R))


def compare_printed():
    print("== printed forms against their definitions ==")
    for d in (3, 2):
        for name, K in zip(NAMES, DERIVED[d]):
            P = PRINTED[(d, name)]
            verdicts = []
            for part, derived, printed in (("A", K[0], P[0]), ("B", K[1], P[1])):
                dd = dimensionless(derived.subs(e, e0))
                pp = dimensionless(printed)
                diff = sp.simplify(pp - dd)
                if diff == 0:
                    verdicts.append(f"{part} ok")
                elif sp.simplify(pp + dd) == 0:
                    verdicts.append(f"{part} has the opposite overall sign")
                elif d == 2 and sp.simplify(sp.diff(diff, R)) == 0:
                    verdicts.append(f"{part} ok up to the constant {sp.simplify(diff)}")
                else:
                    verdicts.append(f"{part} WRONG: printed - derived = {sp.factor(diff)}")
            print(f"  {d}D {name:17s} " + "; ".join(verdicts))
            if (d, name) in CORRECTED:
                for derived, fixed in zip(K, CORRECTED[(d, name)]):
                    assert sp.simplify(dimensionless(fixed) - dimensionless(derived.subs(e, e0))) == 0
                print(f"  {d}D {name:17s} the corrected form in the crate docs equals the definition")
            if (d, name) == (3, "cusp_laplacian"):
                profile = dimensionless(K[0].subs(e, e0) + K[1].subs(e, e0) * r**2)
                assert sp.simplify(dimensionless(P[0]) - profile) == 0
                print(f"  {d}D {name:17s} the printed A is the profile A + B r^2 of the derived kernel")


def to_s(expr):
    """Rewrite a dimensionless expression in R, sqrt(1+R^2) in s = R1 - R = 1/(R + R1)."""
    X = dimensionless(expr).subs(sp.sqrt(R**2 + 1), R1)
    X = X.subs(sp.atan(1 / R), 2 * sp.atan(s)).subs(R, (1 - s**2) / (2 * s)).subs(R1, (1 + s**2) / (2 * s))
    return sp.factor(sp.simplify(X))


def print_3d_forms():
    print("== 3D kernels in s = 1/(R + R1) (A = (a*Aa + b*Ab)/eps^p, B r^2 = b*Br2/eps^p) ==")
    for name, (A, B) in zip(NAMES, DERIVED[3]):
        print(f"  {name}: Aa = {to_s(sp.diff(A, a))}; Ab = {to_s(sp.diff(A, b))}; "
              f"Br2 = {to_s(sp.diff(B, b) * r**2)}")


# The f32 brush's compact forms of the cusped Laplacian kernels (kernels/src/brush.rs,
# COMPACT_TERMS): polynomials in v = q^2, w = s^2 and t = s/R, times q. They follow from the
# stable forms by reducing every q^(2j+1) s^(2i) with j >= 1, i >= 2 through q (1 + s^2) = 2 s
# (and t s^2 through t (1 - s^2) = 2 s^2); their terms cancel in the far field, so they keep
# absolute (not relative) precision there, which is what a displacement needs.
v_, w_, t_ = sp.symbols("v w t", positive=True)
COMPACT = {
    # (Aa, Ab, B r^2 / (q R^2)) with B r^2 the b-part of the kernel's B times r^2
    "cusp_laplacian": (-6 * v_**2 - 12 * v_ + 48 * w_, 4 * v_ - 24 * w_,
                       48 * t_ - 24 * v_ - 12 * v_**2),
    "cusp_bilaplacian": (-315 * v_**4 - 180 * v_**3 - 288 * v_**2 - 576 * v_ + 2304 * w_,
                         90 * v_**3 + 144 * v_**2 + 288 * v_ - 1152 * w_, None),
}


def check_compact_forms():
    print("== the f32 brush's compact forms of the cusped Laplacian kernels ==")
    q_of_s = 2 * s / (1 + s**2)
    R_of_s = (1 - s**2) / (2 * s)
    subs = {v_: q_of_s**2, w_: s**2, t_: s / R_of_s}
    for name, (A, B) in zip(NAMES, DERIVED[3]):
        if name not in COMPACT:
            continue
        aa, ab, br2 = COMPACT[name]
        for part, stable, compact in (("Aa", to_s(sp.diff(A, a)), q_of_s * aa),
                                      ("Ab", to_s(sp.diff(A, b)), q_of_s * ab),
                                      ("Br2", to_s(sp.diff(B, b) * r**2),
                                       None if br2 is None else R_of_s**2 * q_of_s * br2)):
            if compact is None:
                continue
            diff = sp.simplify(compact.subs(subs) - stable)
            assert diff == 0, f"{name} {part}: the compact form differs by {diff}"
            print(f"  {name}: {part} compact form equals the definition")


SERIES_TERMS = 20  # in powers of s^2; s <= 0.236 (R >= 2) makes the truncation < 1e-24


def series_2d():
    """Taylor coefficients in s of the non-logarithmic parts of the 2D cusped kernels."""
    rows = []
    for name, (A, B) in zip(NAMES[3:], C2):
        parts = {"Aa": sp.diff(A, a), "Ab": sp.diff(A, b), "Br2": sp.diff(B, b) * r**2}
        for part, expr in parts.items():
            if name == "cusp" and part != "Br2":
                # drop the -(a-b) log(R^2+1) term: evaluated as log1p in Rust
                expr = sp.simplify(expr - (-1 if part == "Aa" else 1) * sp.log(r**2 + e0**2))
            X = to_s(expr.subs(e0, 1))
            ser = sp.series(X, s, 0, 2 * SERIES_TERMS + 2).removeO()
            poly = sp.Poly(sp.expand(ser), s)
            coeffs = [poly.coeff_monomial(s**k) for k in range(2 * SERIES_TERMS + 2)]
            odd = [c for k, c in enumerate(coeffs) if k % 2 == 1]
            even = [c for k, c in enumerate(coeffs) if k % 2 == 0]
            assert all(c == 0 for c in odd) or all(c == 0 for c in even), (name, part)
            parity = 0 if all(c == 0 for c in odd) else 1
            kept = even if parity == 0 else odd
            rows.append((name, part, parity, kept))
    path = os.path.join(ROOT, "kernels", "src", "kernels", "series_2d.rs")
    with open(path, "w") as f:
        f.write("// @generated by kernels/derive/derive.py: do not edit by hand.\n")
        f.write("//! Taylor coefficients in s = 1/(R + R1) of the 2D cusped kernels' non-logarithmic parts,\n")
        f.write("//! used for R >= 2 where the closed forms cancel. `PART = s^parity * sum c_k s^(2k)`.\n\n")
        for name, part, parity, kept in rows:
            const = f"{name}_{part}".upper()
            f.write(f"/// {name}, {part}: parity {parity}.\n")
            f.write(f"pub(super) const {const}: (u32, [f64; {len(kept)}]) = ({parity}, [\n")
            for c in kept:
                f.write(f"    {sp.Float(c, 30)},\n".replace("    -", "    -"))
            f.write("]);\n")
    print(f"== wrote {os.path.relpath(path, ROOT)} ==")


def reference_table():
    mpmath.mp.dps = 80
    # Every radius is exactly representable in f32, so the f32 test's input is the exact one.
    f32 = lambda v: struct.unpack("f", struct.pack("f", v))[0]
    grid = [0.0] + [f32(v) for v in sorted(set(
        [10.0 ** (k / 8.0) for k in range(-40, 25)]
        + [0.5, 1.0, 1.9999, 2.0, 2.0001, 2.5, 3.0, 4.0, 5.0, 7.5, 10.0, 20.0, 50.0, 100.0, 500.0, 1000.0]))]
    path = os.path.join(ROOT, "kernels", "tests", "data", "reference.csv")
    with open(path, "w") as f:
        f.write("# @generated by kernels/derive/derive.py from the forms derived from the definitions, mpmath 80 digits.\n")
        f.write("# eps = 1. A = a*Aa + b*Ab, B*r^2 = b*Br2; the 2D log terms use ln(r_eps) with eps = 1.\n")
        f.write("dim,kernel,R,Aa,Ab,Br2\n")
        for d in (3, 2):
            for name, (A, B) in zip(NAMES, DERIVED[d]):
                fs = [sp.lambdify(R, dimensionless(ex.subs(e, e0)), "mpmath")
                      for ex in (sp.diff(A, a), sp.diff(A, b), sp.diff(B, b) * r**2)]
                for Rv in grid:
                    vals = []
                    for k, fn in enumerate(fs):
                        if Rv == 0.0:
                            # limits at the origin; B r^2 -> 0 for every kernel
                            v = mpmath.mpf(0) if k == 2 else mpmath.limit(fn, 0)
                        else:
                            v = fn(mpmath.mpf(Rv))
                        vals.append(mpmath.nstr(v, 25, min_fixed=-30, max_fixed=30))
                    f.write(f"{d},{name},{Rv!r}," + ",".join(vals) + "\n")
    print(f"== wrote {os.path.relpath(path, ROOT)} ==")


# The affine brushes' radial factors (kernels/src/affine.rs, AFFINE_TERMS), in q = 1/R1 with
# eps = 1, for the smooth kernel of Laplacian order m: {power of q: coefficient}.
#   T:   the a-part of A'/r (its b-part is the b-part of B, so A'/r - B = a T exactly)
#   P1b: the b-part of A'/r + B (its a-part is T)
#   P2b: the b-part of B'/r (it has no a-part)
# so A'/r - B = a T, A'/r + B = a T + b P1b, B'/r = b P2b / eps^2 and A'/r + B' r + 4B =
# (a - 2b) T (world units: each over eps^(p+2), p = 1 + 2m).
AFFINE = [
    ({3: -1, 5: sp.Rational(-3, 2)}, {3: 2}, {5: -3}),
    ({9: sp.Rational(-105, 2)}, {5: 12, 7: 30}, {7: -30, 9: -105}),
    ({11: 2835, 13: sp.Rational(-10395, 2)}, {11: 1890}, {13: -10395}),
]


def check_affine():
    print("== affine brushes: u_i = sum_jk d_k K_ij F_jk ==")
    Af, Bf = sp.Function("A"), sp.Function("B")
    X = sp.Matrix([x, y, z])
    rr = sp.sqrt(x**2 + y**2 + z**2)
    F = sp.Matrix(3, 3, sp.symbols("f0:9", real=True))
    # the radial form against the definition, for arbitrary A(r), B(r)
    Kc = Af(rr) * sp.eye(3) + Bf(rr) * X * X.T
    u_def = sp.Matrix([sum(sp.diff(Kc[i, j], X[k]) * F[j, k] for j in range(3) for k in range(3))
                       for i in range(3)])
    Ap, Bp = sp.diff(Af(rr), x) * rr / x, sp.diff(Bf(rr), x) * rr / x  # A'(r), B'(r)
    u_rad = (Ap / rr) * F * X + (Bp / rr) * (X.T * F * X)[0] * X + Bf(rr) * F.T * X \
        + Bf(rr) * F.trace() * X
    assert sp.simplify(u_def - u_rad) == sp.zeros(3, 1)
    print("  u = (A'/r) F r + (B'/r)(r.F r) r + B F^T r + B tr(F) r for any radial A, B")
    qs = sp.symbols("q", positive=True)
    for m, (A, B) in enumerate(K3):
        A1, B1 = A.subs(e, 1), B.subs(e, 1)
        Adr, Bdr = sp.diff(A1, r) / r, sp.diff(B1, r) / r
        inq = lambda f: sp.expand(sp.simplify(sp.simplify(f).subs(r, sp.sqrt(1 / qs**2 - 1))))
        poly = lambda d: sum(c * qs**k for k, c in d.items())
        T, P1b, P2b = (poly(d) for d in AFFINE[m])
        assert sp.simplify(inq(Adr - B1) - a * T) == 0, (m, "twist factor")
        assert sp.simplify(inq(Adr + B1) - (a * T + b * P1b)) == 0, (m, "pinch factor")
        assert sp.simplify(inq(Bdr) - b * P2b) == 0, (m, "pinch r r^T factor")
        assert sp.simplify(inq(Adr + Bdr * r**2 + 4 * B1) - (a - 2 * b) * T) == 0, (m, "scale")
        # the gradient at the centre, from the Cartesian field of the actual kernel
        sub = {r: rr}
        Kx = A1.subs(sub) * sp.eye(3) + B1.subs(sub) * X * X.T
        u = sp.Matrix([sum(sp.diff(Kx[i, j], X[k]) * F[j, k] for j in range(3) for k in range(3))
                       for i in range(3)])
        grad = u.jacobian(X).subs({x: 0, y: 0, z: 0})
        alpha0 = sp.limit(Adr, r, 0)
        beta0 = B1.subs(r, 0)
        expect = alpha0 * F + beta0 * F.T + beta0 * F.trace() * sp.eye(3)
        assert sp.simplify(grad - expect) == sp.zeros(3, 3), (m, "gradient at the centre")
        assert sp.simplify(alpha0 - beta0 - a * T.subs(qs, 1)) == 0
        assert sp.simplify(alpha0 + beta0 - (a * T + b * P1b).subs(qs, 1)) == 0
        assert sp.simplify(alpha0 + 4 * beta0 - (a - 2 * b) * T.subs(qs, 1)) == 0
        print(f"  {NAMES[m]}: grad u(0) = ({alpha0}) F + ({beta0}) (F^T + tr F I); "
              f"twist factor a({T}), pinch a({T}) + b({P1b}), b({P2b}), scale (a - 2b)({T})")
    # 2017 closed forms of the plain Kelvinlet (eps kept): twist -a(1/re^3 + 3e^2/(2re^5)) q x r,
    # scale (2b - a)(1/re^3 + 3e^2/(2re^5)) r
    A, B = K3[0]
    Adr, Bdr = sp.diff(A, r) / r, sp.diff(B, r) / r
    closed = 1 / re_**3 + 3 * e**2 / (2 * re_**5)
    assert sp.simplify(Adr - B + a * closed) == 0
    assert sp.simplify(Adr + Bdr * r**2 + 4 * B - (2 * b - a) * closed) == 0
    print("  the Kelvinlet's twist and scale are the closed forms of de Goes & James 2017")


if __name__ == "__main__":
    check_pair_identity()
    compare_printed()
    print_3d_forms()
    check_compact_forms()
    check_affine()
    if "--no-write" not in sys.argv:
        series_2d()
        reference_table()
