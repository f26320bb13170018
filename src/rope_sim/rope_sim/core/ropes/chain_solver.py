"""Exact length projection of a chain of point masses (compiled kernels, see chain_kernels).

Why a direct solve: a chain under a heavy end mass is the worst case for the
iterative (Gauss-Seidel / Jacobi) solvers of game engines: their error decays
with the mass ratio and the node count, so a PinJoint chain stretches by
hundreds of percent at 60 Hz whatever the iteration count. The distance
constraints of a chain couple only neighbours, so the Newton system of the
whole chain, J·W·Jᵀ (+ compliance), is tridiagonal and symmetric positive
definite: an LDLᵀ solve (LAPACK ``dptsv``'s algorithm, in the kernel) gives it exactly in O(n).

With compliance (XPBD, Macklin et al. 2016) the same projection gives springs
whose stiffness does not depend on the time step or the iteration count, and
which stay stable at any stiffness: a stiff spring is just a constraint.
Repeating the projection with the gradients at the current iterate
(Gauss-Newton) treats the transverse ("geometric stiffness") direction
implicitly as well, which keeps long taut chains stable where a single
linearisation is not. Gauss-Newton converges only linearly, and slowly once a
substep moves the points by a good part of their spacing (long, fine chains:
200 points needed ~46 passes); so after GAUSS_NEWTON_PASSES unconverged passes
the projection switches to full Newton on the KKT system, geometric stiffness
included (a banded solve in segment space, quadratic convergence: ~7 passes at 200 points).

Swing energy: the closest-point projection loses a little of the swing every substep; the
straight rope's segment is projected along its start direction instead (SHAKE, ``project`` with
``z_start``) and a chain is turned about its anchor afterwards to keep its angular momentum
(``restore_swing``). A near-static Gauss-Newton result is re-aimed once onto the true closest
point (``_gauss_newton``). docs/design/ropes.md has the reasons and the measurements.

Chains use two-sided segments: a segment keeps its length both ways, but the
joints are free hinges, so the chain as a whole folds instead of pushing (as a
real chain does). Keeping every segment in the system keeps the Newton
iteration convergent: with one-sided segments the active set flips between
passes and a 24-point chain under a 100:1 end mass stretched by 20 % at 8
substeps x 2 passes, against 1e-6 two-sided (measured). The single-segment
straight rope is one-sided: a slack straight rope must not push.

The passes run as compiled kernels (chain_kernels, shake_kernels, motion_kernels; core/jit.py)
on the complex arrays viewed as interleaved float64 pairs; the functions here keep the complex
interface and the constants. With ``ROPE_SIM_JIT=0`` the same kernel source runs as Python.
"""
from __future__ import annotations

import numpy as np

from . import chain_kernels as ck
from . import motion_kernels as mk
from . import shake_kernels as sk

GAUSS_NEWTON_PASSES = 12  # cheap passes first; full Newton after that many unconverged ones
# A near-static chain (converged in this many passes) is re-aimed once so it rests on its true
# equilibrium (catenary deviation 1.1e-4 -> 1.2e-6 m at 60 Hz x 4 substeps); re-aiming every substep
# restarts their passes: 4x the full-Newton calls in the default scene (678 against 166 in
# 900 frames), and 2 passes instead of 1 still cost 13 % more passes, for no visible gain
REAIM_MAX_PASSES = 1

SHAKE_PASSES = 8  # Newton along the start directions converges quadratically: ~3 passes
SHAKE_MIN_COS = 0.2  # a segment turned further than ~78 degrees in one substep: closest point
SHAKE_STALL = 0.25  # a pass that shrinks the residual less than this much ends SHAKE


def _xy(z: np.ndarray) -> np.ndarray:
    """Complex positions as interleaved float64 (x, y) pairs: a view, no copy when contiguous."""
    if z.dtype == np.complex128 and z.flags.c_contiguous:
        return z.view(np.float64)
    return np.ascontiguousarray(z, dtype=np.complex128).view(np.float64)


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def project(z: np.ndarray, w: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray,
            lam: np.ndarray, iterations: int, tol: float,
            unilateral: bool = False, z_start: np.ndarray | None = None,
            min_cos: float = SHAKE_MIN_COS) -> tuple[np.ndarray, np.ndarray, int]:
    """Project predicted positions onto the length constraints, along the substep's start directions.

    With ``z_start`` (positions at the start of the substep) the corrections act along the
    segments' directions there, not at the corrected positions: this is SHAKE (Ryckaert et al.
    1977), the constrained Verlet step, which is symplectic and second order. The closest-point
    projection of position-based dynamics (directions at the result) removes a little of the
    swing's speed every substep: an undamped 6 m pendulum at 240 Hz lost 44 % of its energy in
    60 s that way, against 0.25 % with SHAKE (no drift, only the half-step velocity's offset;
    measured in a numpy model of the one pendulum).

    SHAKE's equations need not have an exact solution: a taut, nearly straight chain whose
    light points may move only along their old segments stalled at ~1e-6 m, a few 1e-6 of the
    spacing (measured; a least-squares solve found no better, 5e-7 m). So SHAKE runs while it
    converges (each pass Newton on the multipliers: a non-symmetric tridiagonal solve with
    partial pivoting, LAPACK ``dgtsv``'s algorithm), and the closest-point projection
    (``project_closest``) finishes from its iterate: a correction that small removes no
    measurable energy. If a segment turned too far in one substep (its cosine below
    ``min_cos``) or the solve breaks down, the closest-point projection starts over from ``z``.
    """
    if z_start is None or z_start.shape != z.shape:
        return project_closest(z, w, rest, alpha_t, lam, iterations, tol, unilateral)
    active = np.ones(rest.shape, dtype=bool)
    out, passes = sk.project(_xy(z), _xy(z_start), _f64(w), _f64(rest), _f64(alpha_t), lam, int(iterations),
                             float(tol), bool(unilateral), float(min_cos), SHAKE_PASSES, SHAKE_STALL, active)
    return out.view(np.complex128), active, passes


def project_closest(z: np.ndarray, w: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray,
                    lam: np.ndarray, iterations: int, tol: float,
                    unilateral: bool = False, exact: float = 0.0,
                    gn_passes: int = GAUSS_NEWTON_PASSES) -> tuple[np.ndarray, np.ndarray, int]:
    """Project node positions ``z`` onto the chain's length constraints (closest point).

    Positions are complex numbers x + iy (n+1,). ``w`` (n+1,) inverse
    masses (0 = fixed), ``rest`` (n,) segment rest lengths, ``alpha_t`` (n,)
    compliance / h² per segment (0 = inextensible), ``lam`` (n,) accumulated
    multipliers of this substep (tension·h², updated in place). Stops after
    ``iterations`` Newton passes or once every segment's residual is below
    ``tol`` (metres). ``unilateral`` segments act only while stretched or
    carrying tension. ``exact`` > 0 (metres; two-sided chains): solve to the true closest
    point, within that distance, by full Newton (a settling rope). ``gn_passes``: Gauss-Newton
    passes before full Newton (two-sided chains; see ``gauss_newton_share``). Returns (z,
    active mask, passes used).

    No warm start from the previous substep's multipliers: applied along this substep's
    directions they move a light point at a kink by w·λ·(kink angle), centimetres to metres
    (w·λ = 1.3 m for a 1 g point at 75 N), and the iteration then finds a folded chain
    (measured: the default scene's rope tore out to its maximum length within 20 frames).
    """
    if not unilateral and len(rest) > 1:
        return _gauss_newton(z, w, rest, alpha_t, lam, iterations, tol, exact, gn_passes)
    # one-sided segments (the straight rope), or a single segment: plain Gauss-Newton
    active = np.ones(rest.shape, dtype=bool)
    out, passes = sk.closest(_xy(z), _f64(w), _f64(rest), _f64(alpha_t), lam, int(iterations), float(tol),
                             bool(unilateral), active)
    return out.view(np.complex128), active, passes


def gauss_newton_share(iterations: int, gn_passes: int = GAUSS_NEWTON_PASSES) -> int:
    """Gauss-Newton passes before full Newton takes over, of a budget of ``iterations``.

    A small budget is shared: at most half of it goes to Gauss-Newton, so the quadratic full
    Newton gets the rest (2 substeps x 10 passes left a rigid rope stretched by 1.9 %).
    """
    return min(gn_passes, max(2, iterations // 2))


def _gauss_newton(z, w, rest, alpha_t, lam, iterations, tol, exact=0.0, gn_passes=GAUSS_NEWTON_PASSES):
    """``project_closest`` for a two-sided chain (chain_kernels.gauss_newton).

    Passes of the tridiagonal Gauss-Newton step until the lengths hold (Σr² < tol²), then a
    near-static result is re-aimed once: converged in length, each pass pushed along its own
    iterate's directions, so the result is not quite the closest point; the whole multiplier
    from the prediction along the final directions is (the closest point's condition). After
    ``gauss_newton_share`` unconverged passes full Newton (``_kkt_newton``) finishes.

    ``exact``: the closest point itself, by full Newton until the lengths and the closest
    point's condition both hold. A Gauss-Newton result is off the closest point, and in a nearly
    static chain that offset acts as a force: a hanging spring rope nudged 1e-9 m sideways
    held 0.85 of the avatar's weight, its light points buzzing at 0.7 m/s (measured).
    ``exact`` is how far (m) the result may be off the closest point: a displacement off by
    e each substep is a force m·e/h², so it scales with h² (a fixed 1e-6 of the spacing
    left a catenary 4.8e-6 of its sag off at 240 Hz x 4).
    """
    out, passes = ck.gauss_newton(_xy(z), _f64(w), _f64(rest), _f64(alpha_t), lam, int(iterations), float(tol),
                                  float(exact), int(gn_passes), REAIM_MAX_PASSES)
    return out.view(np.complex128), np.ones(rest.shape, dtype=bool), passes


def project_chain(z: np.ndarray, w: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray, lam: np.ndarray,
                  iterations: int, tol: float, exact: float, gn_passes: int) -> tuple[np.ndarray, int]:
    """``project_closest`` for a two-sided chain of at least two segments, for the chain rope's
    substep: float64 ``w``, ``rest``, ``alpha_t`` and contiguous complex ``z`` as the rope keeps
    them (no conversions, no active mask). Returns (z, passes)."""
    if len(rest) < 2:
        z, _, passes = project_closest(z, w, rest, alpha_t, lam, iterations, tol, exact=exact, gn_passes=gn_passes)
        return z, passes
    out, passes = ck.gauss_newton(_xy(z), w, rest, alpha_t, lam, iterations, tol, exact, gn_passes, REAIM_MAX_PASSES)
    return out.view(np.complex128), passes


def lengths_converged(z: np.ndarray, rest: np.ndarray, alpha_t: np.ndarray, lam: np.ndarray, tol: float) -> bool:
    """Whether every segment of ``z`` is within ``tol`` of its length (rest + compliance · force)."""
    return bool(np.abs(np.abs(z[1:] - z[:-1]) - rest - alpha_t * lam).max() < tol)


def _kkt_newton(z, z_pred, w, rest, alpha_t, lam, iterations, tol, passes, stationary=0.0):
    """Full Newton on  M(x − x*) + Jᵀλ = 0,  C(x) − α̃λ = 0  with the Hessian M + Σλ∇²C.

    For a segment ∇²C is (I − n·nᵀ)/l = t·tᵀ/l on its two nodes (t ⊥ n): the geometric
    stiffness that Gauss-Newton leaves out, rank one per segment. With a transverse multiplier
    μ = (λ/l)·T·dx per segment beside dλ, the nodes drop out (M is diagonal) and what is left
    is a system in segment space, (J; T)·W·(J; T)ᵀ + diag(α̃, l/λ), block tridiagonal in 2×2
    blocks and positive definite while every λ ≥ 0: a banded LDLᵀ (linalg_kernels.band_ldl_solve,
    3 sub-diagonals) on 2n unknowns: the same Newton step as the full (x, y, λ)
    system, with fewer unknowns and a symmetric solve. A compressed segment (λ < 0) makes it
    indefinite: its geometric stiffness is then dropped (a Gauss-Newton direction for that
    segment). Fixed nodes (w = 0) do not move. A step that does not reduce the residual max|r| +
    max|g| is halved, at most 3 times; then the projection stops at the best iterate so far
    (taking the last trial anyway once stretched a 200-point chain swinging into a block at 30
    Hz x 2 substeps to 2.9 times its length in one frame). ``stationary`` > 0: the closest
    point's condition too, as a
    displacement W·g (metres). Returns (z, active, passes + this call's passes), ``lam`` in place.
    """
    zc = np.array(z, dtype=np.complex128)  # (a copy: the caller's z is left as it was)
    used = ck.kkt_newton(zc.view(np.float64), _xy(z_pred), _f64(w), _f64(rest), _f64(alpha_t), lam,
                         int(iterations), float(tol), int(passes), float(stationary))
    return zc, np.ones(len(rest), dtype=bool), used


def damp(v: np.ndarray, z: np.ndarray, w: np.ndarray, b_h: np.ndarray) -> np.ndarray:
    """Implicit axial damping of the segments' stretch rate (complex velocities ``v``).

    ``b_h`` (n,) is h · b per segment (b in N·s/m). Solves
    (J·W·Jᵀ + (h·B)⁻¹) μ = J·v exactly, so any damping is stable; b → ∞
    removes the stretch rate entirely. Returns new velocities.
    """
    return mk.damp(_xy(v), _xy(z), _f64(w), _f64(b_h)).view(np.complex128)


def explicit_forces(z: np.ndarray, v: np.ndarray, rest: np.ndarray, k: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The prototype's spring law (two-sided Hooke springs plus relative-velocity damping).

    F_i = Σ_neighbours k (|d| − L)/|d| · d + b (v_j − v_i), d = r_j − r_i.
    Kept as the reference method: explicit in stiffness, so it is stable only
    while the step resolves the stiffest spring's period. Complex in and out.
    """
    return mk.explicit_forces(_xy(z), _xy(v), _f64(rest), _f64(k), _f64(b)).view(np.complex128)


def restore_swing(z: np.ndarray, z_start: np.ndarray, v_free: np.ndarray, m: np.ndarray, h: float) -> np.ndarray:
    """Turn the projected chain about its anchor ``z[0]`` to keep the swing's angular momentum.

    The length constraints and the anchor's reaction exert no torque about the anchor, so over a
    substep the chain's angular momentum about it changes only by what pymunk applied (gravity,
    contacts, the avatar's control), which is in the velocities ``v_free`` it left. With the
    substep's start positions ``z_start`` as lever arms that is SHAKE's discrete angular momentum,
    which the constrained Verlet step conserves exactly: Σ m (z_start − a) × (z − z_start)/h must
    equal Σ m (z_start − a) × v_free. The closest-point projection misses it by a little every
    substep (the chord of the swing is shorter than its arc), which over a minute of swinging
    took 44 % of a 6 m pendulum's energy at 240 Hz. A rigid rotation about the anchor keeps every
    segment's length, so it restores the swing without undoing the projection. ``m`` (n+1,) masses,
    0 where fixed; node 0 is the anchor. Turned by φ the momentum is Im(A·e^{iφ})/h with
    A = Σ m·conj(z_start − a)·(z − a), so the angle is exact: |A|·sin(arg A + φ) = h·W; of its
    two solutions the smaller turn, and none above 0.1 rad (a contact moved the chain, not the
    projection). An anchor on a kinematic body (a moving platform) moves at a velocity pymunk
    sets, ``v_free[0]``: the same holds in its frame (lever arms from where it started, velocities
    relative to it; a change of its velocity between substeps is, in that frame, a uniform kick
    pymunk's velocities already carry). Returns the turned positions (``z`` itself when it does
    not turn).
    """
    out, turned = mk.restore_swing(_xy(z), _xy(z_start), _xy(v_free), _f64(m), float(h))
    return out.view(np.complex128) if turned else z


def states_close(x: np.ndarray, v: np.ndarray, x_ref: np.ndarray, v_ref: np.ndarray, tol_x: float,
                 tol_v: float) -> bool:
    """Whether complex positions and velocities are within tol_x, tol_v of a reference (per
    coordinate; same lengths)."""
    return bool(mk.states_close(_xy(x), _xy(v), _xy(x_ref), _xy(v_ref), float(tol_x), float(tol_v)))


def state_summary(x: np.ndarray, v: np.ndarray) -> tuple:
    """(all finite, min x, max x, min y, max y, length along the points, largest speed) of complex
    positions and velocities, in one pass."""
    return mk.state_summary(_xy(x), _xy(v))


def projected_velocities(v: np.ndarray, z: np.ndarray, z_pred: np.ndarray, w: np.ndarray, h: float,
                         b_h: np.ndarray | None) -> np.ndarray:
    """v + (z − z_pred)/h, then ``damp`` with ``b_h`` unless it is None (complex arrays)."""
    damped = b_h is not None
    out = mk.projected_velocities(_xy(v), _xy(z), _xy(z_pred), _f64(w), float(h),
                                  _f64(b_h) if damped else _NO_DAMPING, damped)
    return out.view(np.complex128)


_NO_DAMPING = np.ones(1)
