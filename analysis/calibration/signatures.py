"""What the residual's structure says: signatures of missing torque terms, each with its size and significance.

The shooting residual (an angle error that accumulates over a window) hides *where* a torque is
missing. The equation error does not: on the slides from rest, the integral form of the equation of
motion (:func:`.idim.idim_ls`),

    J φ̇(t) − p₀ + c Δφ + f s (t − t₀) − ∫ (T_drive − T_load + T_model effects) dτ = ε(t),

is linear in any further torque term g(φ, φ̇, t) one cares to test: its running integral ∫ g dτ is one
more column. A *family* of such columns is a signature:

* ``harmonic k``: sin kφ, cos kφ — a torque periodic in the angle, k per revolution; the scan over
  k = 1 … :data:`MAX_HARMONIC` is a spectrum of the equation error over angle (a vane motor's ripple is
  at 5, an unbalance at 1, a gear mesh at its tooth count);
* ``friction harmonic k``: s·sin kφ, s·cos kφ — a dry friction that varies with the angle;
* ``constant``: a constant torque (an offset, or — the same term on a rigid shaft — a dry friction
  stronger in one direction of motion);
* ``speed^0.5``, ``speed^2``, ``low speed``: s|φ̇|^½, s φ̇², s·exp(−(φ̇/v)²) — friction laws other
  than Coulomb + viscous;
* ``drift``, ``friction drift``: t, s·t — a torque or a friction that changes over the record;
* the drive's lag, dT/dt (−τ·dT/dt to first order in a lag τ), is a column of the baseline: it is a
  property of how the torque was recorded (half a sample for a held torque), estimated with J, c, f and
  reported with the start values (:mod:`.idim`).

The families are taken in by forward stepwise regression, strongest first (:data:`MAX_STEPS`); each
is judged by its columns' coefficients when they join the baseline (J, c, f, the drive's lag and the
slides' momenta): a Wald test with a cluster-robust covariance, each slide a cluster
(:func:`_cluster_wald_p`), and the drop in the equation error's sum of squares it brings. Reported: the
size (torque amplitude of the fitted term, N m), the share of the error it explains and the p-value;
significant when p < :data:`ALPHA` and the share ≥ :data:`MIN_SHARE`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from analysis.calibration import idim as _idim
from analysis.calibration.residuals import correlation_time
from benchctl.sim.effects import signature_families
from benchctl.sim.effects.torque_ripple import N_PER_REV

MAX_HARMONIC = 12
"""Highest harmonic per revolution scanned. The slides of a record move through a few radians at
5–50 rad/s; above about 12 per revolution a harmonic's torque averages out within the speed
difference's ±2 ms."""

ALPHA = 1e-4
"""Significance level of one family's test. About 30 families are tested per analysis; 1e-4 keeps the
chance of one false signature on a clean record near 0.3 %."""

MIN_SHARE = 0.02
"""Smallest share of the equation error a signature must explain to be reported as structure (2 %):
with tens of thousands of samples a term too small to matter can still be significant."""

MAX_STEPS = 6
"""At most this many signatures are taken in, strongest first (forward stepwise regression: once the
strongest is in the baseline, the others are judged on what it leaves, so a large offset does not
make every harmonic look significant through their overlap with it)."""

RIPPLE_HARMONIC = N_PER_REV
"""The vane motor's own ripple harmonic (5 vanes, thesis §3.2.1): the library's ``torque_ripple``."""


def _families(phi: np.ndarray, om: np.ndarray, t: np.ndarray, T: np.ndarray, omega_ref: float) -> dict:
    s = np.sign(om)
    tm = t - np.mean(t)
    fam = {
        "constant": ([np.ones_like(phi)], "a constant torque (an offset, or a dry friction stronger in one direction)")
    }
    for k in range(1, MAX_HARMONIC + 1):
        fam[f"harmonic {k}"] = ([np.sin(k * phi), np.cos(k * phi)], f"a torque periodic in the angle, {k} per rev")
        fam[f"friction harmonic {k}"] = (
            [s * np.sin(k * phi), s * np.cos(k * phi)],
            f"a dry friction varying with the angle, {k} per rev",
        )
    v = max(omega_ref, 1e-9)
    fam["speed^0.5"] = ([s * np.sqrt(np.abs(om) / v) * v], "sign(φ̇)·|φ̇|^0.5")
    fam["speed^2"] = ([s * (om / v) ** 2 * v], "sign(φ̇)·φ̇²")
    fam["low speed"] = ([s * np.exp(-((om / (0.25 * v)) ** 2))], "a friction excess at low speed (Stribeck)")
    fam["drift"] = ([tm], "a torque drifting over the record (time)")
    fam["friction drift"] = ([s * tm], "a dry friction drifting over the record (time)")
    return fam


def model_torque(problem, fit: dict | None, phi: np.ndarray, om: np.ndarray) -> np.ndarray:
    """The torque of a fit's effects at each sample (what the model adds to the drive while sliding).

    Parameters
    ----------
    problem : MechanicsProblem
        The problem (:class:`.mechanics_problem.MechanicsProblem`) whose ``md.rows`` gives the fit's
        kernel parameters.
    fit : dict or None
        A fit result (``effects``, ``theta``); None, or a fit without effects, adds nothing.
    phi : numpy.ndarray
        Shaft angle [rad] at each sample, shape (N,).
    om : numpy.ndarray
        Shaft speed [rad/s], shape (N,); its sign sets the direction of the friction terms (0: none).

    Returns
    -------
    numpy.ndarray
        Torque [N m] towards +φ, shape (N,): offset, ripple and periodic torque, minus the effects' dry
        friction (position-dependent, Stribeck excess, Coulomb kinetic excess, the excess towards +φ).
    """
    from analysis.calibration.mechanics import KP, NV

    out = np.zeros_like(phi)
    if not fit or not fit.get("effects"):
        return out
    P = problem.md.rows(fit["theta"], tuple(fit["effects"]))[0]
    s = np.sign(om)
    out += P[KP["offset"]]
    out += P[KP["rip_s"]] * np.sin(NV * phi) + P[KP["rip_c"]] * np.cos(NV * phi)
    out += P[KP["per_s"]] * np.sin(P[KP["per_n"]] * phi) + P[KP["per_c"]] * np.cos(P[KP["per_n"]] * phi)
    out -= s * (P[KP["pf_s"]] * np.sin(P[KP["pf_n"]] * phi) + P[KP["pf_c"]] * np.cos(P[KP["pf_n"]] * phi))
    vs = P[KP["str_v"]]
    if vs > 0:
        out -= s * (P[KP["str_s"]] - P[KP["str_k"]]) * np.exp(-((om / vs) ** 2))
    out -= s * P[KP["coul_k"]]
    out -= np.where(s > 0, P[KP["asym"]], 0.0)
    return out


def analyse(problem, fit: dict | None) -> dict:
    """Signatures in the equation error of ``fit`` (None: the nominal model, eq. 3.15 alone).

    Parameters
    ----------
    problem : MechanicsProblem
        The problem (:class:`.mechanics_problem.MechanicsProblem`): its record ``md`` (angle [rad], drive
        torque [N m], sample interval [s], set-up load), ``scales.speed`` [rad/s] and ``segments``
        (the whole record as one segment when it has none).
    fit : dict or None
        A fit result (``effects``, ``theta``) whose effects' torques are taken off the drive; None:
        the nominal model.

    Returns
    -------
    dict
        ``families``: name -> {size, unit, coef, share, p, significant, what} (each family's test against
        the baseline of the step it was last judged in; ``coef`` the least-squares coefficients of its
        columns' running integrals in the equation error, in N m, which are minus the missing torque's
        coefficients: a missing ``a sin kφ + b cos kφ`` gives ``coef`` ``[-a, -b]``); ``significant``: the families taken in, in order;
        ``n``, ``n_eff``, ``slides``; ``baseline``: the baseline's own J [kg m²], c [N m s], f [N m]. With
        fewer than five slides from rest, ``families`` and ``significant`` are empty and ``baseline``
        is absent.
    """
    md = problem.md
    dt = md.dt
    phi = md.phi
    T = md.torque
    n = len(phi)
    segs = getattr(problem, "segments", [(0, n)])
    h = max(1, int(round(_idim.SPEED_HALF_S / dt)))
    om_all = np.zeros(n)
    for s0, s1 in segs:
        seg = phi[s0:s1]
        idx = np.arange(len(seg))
        lo = np.maximum(idx - h, 0)
        hi = np.minimum(idx + h, len(seg) - 1)
        om_all[s0:s1] = (seg[hi] - seg[lo]) / (np.maximum(hi - lo, 1) * dt)
    fr = md.setup_friction
    kin = fr.get("prony_k", 0.0) + fr.get("nps_k", 0.0)
    spring = fr.get("nps_spring", 0.0)
    Tm = model_torque(problem, fit, phi, om_all)
    fams = _families(phi, om_all, md.t, T, problem.scales.speed)
    fams["lagged input"] = (None, "the drive torque acting later than it was measured (dT/dt)")  # baseline
    episodes = _idim.slide_episodes(phi, dt, segs)
    if len(episodes) < 5:
        return {"families": {}, "significant": [], "n": 0, "n_eff": 0.0, "slides": len(episodes)}
    rows_b, rows_y, cols = [], [], {k: [] for k in fams}
    E = len(episodes)
    grp_parts: list[np.ndarray] = []
    for e, (j0, j1) in enumerate(episodes):
        seg_end = next(s1 for s0, s1 in segs if s0 <= j0 < s1)
        idx = np.arange(j0 + 1, j1 + 1)
        lo = np.maximum(idx - h, j0)
        hi = np.minimum(idx + h, seg_end - 1)
        om = (phi[hi] - phi[lo]) / ((hi - lo) * dt)
        sgn = float(np.sign(phi[j1] - phi[j0]))
        tt = (idx - j0) * dt

        def run_int(g):
            g = g[j0 : j1 + 1]
            return np.cumsum(0.5 * (g[:-1] + g[1:]) * dt)

        b = np.zeros((len(idx), 3 + E))
        b[:, 0], b[:, 1], b[:, 2], b[:, 3 + e] = om, phi[idx] - phi[j0], sgn * tt, -1.0
        rows_b.append(b)
        grp_parts.append(np.full(len(idx), e))
        rows_y.append(run_int(T + Tm) - (kin * sgn + spring) * tt)
        for k, (gs, _) in fams.items():
            if gs is None:
                cols[k].append(np.column_stack([T[idx] - T[j0]]))
            else:
                cols[k].append(np.column_stack([run_int(g) for g in gs]))
    A0 = np.concatenate(rows_b)
    y = np.concatenate(rows_y)
    grp = np.concatenate(grp_parts)
    # the baseline: eq. (3.15) refitted here, with the drive's lag as the data's own (see .idim), and for a
    # fitted model its effects' torques taken off the drive: what is left is what the model's effects do not
    # explain (J, c, f are refitted: the shooting fit's values, held, leave a small misfit of the speed terms
    # that a speed-law family would pick up on clean records)
    A0 = np.column_stack([A0, np.concatenate(cols["lagged input"])])
    del fams["lagged input"]
    N = len(y)
    # the baseline's own J, c, f: the sliding friction of the slides with the model's effects taken off
    base_theta = np.linalg.lstsq(A0, y, rcond=None)[0][:3]
    chosen: list[str] = []
    out: dict = {}
    base = A0
    for _ in range(MAX_STEPS):
        Q, _ = np.linalg.qr(base)
        r0 = y - Q @ (Q.T @ y)
        sse0 = float(r0 @ r0)
        if not chosen:
            sse_nominal = sse0
            tau = correlation_time(r0)
        best = None
        for k, (_, what) in fams.items():
            if k in chosen:
                continue
            X = np.concatenate(cols[k])
            Xr = X - Q @ (Q.T @ X)
            if not np.any(np.abs(Xr) > 1e-300):
                continue
            coef, *_ = np.linalg.lstsq(Xr, r0, rcond=None)
            r1 = r0 - Xr @ coef
            sse1 = float(r1 @ r1)
            drop = max(0.0, sse0 - sse1)
            pval = _cluster_wald_p(Xr, coef, r1, grp)
            share = drop / sse_nominal if sse_nominal > 0 else 0.0
            if k == "lagged input":
                size, unit = float(coef[0]), "s"  # the lag τ: ∫T(t − τ) ≈ ∫T − τ (T(t) − T(t₀))
            else:
                size = float(math.hypot(*coef)) if X.shape[1] == 2 else float(abs(coef[0]))
                unit = "N m"
            row = {
                "size": size,
                "unit": unit,
                "coef": [float(c) for c in coef],
                "share": share,
                "p": pval,
                "significant": bool(pval < ALPHA and share >= MIN_SHARE),
                "what": what,
            }
            if k not in out or not out[k].get("chosen"):
                out[k] = row
            if row["significant"] and (best is None or row["share"] > out[best]["share"]):
                best = k
        if best is None:
            break
        out[best]["chosen"] = True
        chosen.append(best)
        base = np.column_stack([base, np.concatenate(cols[best])])
    return {
        "families": out,
        "significant": chosen,
        "n": int(N),
        "n_eff": float(max(10.0, N / tau)),
        "slides": E,
        "baseline": {"J": float(base_theta[0]), "c": float(base_theta[1]), "f": float(base_theta[2])},
    }


def _cluster_wald_p(X: np.ndarray, coef: np.ndarray, r: np.ndarray, grp: np.ndarray) -> float:
    """p-value of ``coef`` = 0 by a Wald test with a cluster-robust covariance, the slides as clusters
    (K.-Y. Liang and S. L. Zeger, "Longitudinal data analysis using generalized linear models",
    Biometrika 73(1):13–22, 1986; the sandwich ``B M B`` with ``B = (XᵀX)⁻¹`` and ``M`` the sum over slides
    of the outer products of ``Xᵀr``). The equation error of one slide is a running integral — its
    samples are far from independent, and the white part of the speed's quantisation noise hides that
    from a correlation time — while different slides are independent; with G slides the statistic over
    the p columns is referred to F(p, G − 1)."""
    G = int(grp.max()) + 1 if len(grp) else 0
    p = X.shape[1]
    if G <= p + 1:
        return 1.0
    S = np.zeros((G, p))
    np.add.at(S, grp, X * r[:, None])
    B = np.linalg.pinv(X.T @ X)
    V = B @ (S.T @ S) @ B * (G / (G - 1.0))
    try:
        w = float(coef @ np.linalg.solve(V, coef))
    except np.linalg.LinAlgError:
        return 1.0
    return float(stats.f.sf(w / p, p, G - 1))


def proposals(sig: dict) -> list[str]:
    """The generic candidates without a harmonic that the signatures call for: ``asymmetric_friction``
    when a constant torque is significant in the sliding equation (on slides alone it is the same term
    as an offset; the break-aways, which the shooting fit sees, tell the two apart where the static level
    differs from the sliding one).

    Parameters
    ----------
    sig : dict
        A result of :func:`analyse`.

    Returns
    -------
    list of str
        ``["asymmetric_friction"]`` or an empty list.
    """
    return ["asymmetric_friction"] if sig.get("families", {}).get("constant", {}).get("significant") else []


def harmonics_for(sig: dict) -> dict:
    """The harmonics at which to propose the generic candidates: ``periodic_torque`` at the strongest
    significant torque harmonic other than the vane motor's own (:data:`RIPPLE_HARMONIC`, the library's
    ``torque_ripple``), ``position_friction`` at the strongest significant friction harmonic.

    Parameters
    ----------
    sig : dict
        A result of :func:`analyse`; the families taken in (``significant``) count, the strongest by
        ``share``.

    Returns
    -------
    dict
        ``periodic_torque`` and/or ``position_friction`` to a harmonic per revolution (int); empty when
        neither is called for.
    """
    out = {}
    fam = sig.get("families", {})
    tor = [k for k in sig.get("significant", []) if k.startswith("harmonic ") and int(k.split()[-1]) != RIPPLE_HARMONIC]
    fri = [k for k in sig.get("significant", []) if k.startswith("friction harmonic ")]
    if tor:
        out["periodic_torque"] = int(max(tor, key=lambda k: fam[k]["share"]).split()[-1])
    if fri:
        out["position_friction"] = int(max(fri, key=lambda k: fam[k]["share"]).split()[-1])
    return out


#: signatures that an effect of the model accounts for
#: (the library effects' own :attr:`~benchctl.sim.effects.base.Effect.families`, and the generic
#: candidates': an asymmetric friction is a constant torque while sliding, a periodic torque at 5 the ripple)
EXPLAINED_BY = {
    fam: effects
    + {"constant": ("asymmetric_friction",), f"harmonic {RIPPLE_HARMONIC}": ("periodic_torque",)}.get(fam, ())
    for fam, effects in signature_families().items()
}


def unexplained(sig: dict, effects: tuple[str, ...], harmonics: dict) -> list[dict]:
    """The significant signatures of the final model's equation error that no effect in it accounts for,
    as ``{signature, what, share, size, unit, p, text}``.

    Parameters
    ----------
    sig : dict
        A result of :func:`analyse` on the final model.
    effects : tuple of str
        The final model's effects.
    harmonics : dict
        The harmonics of the generic candidates (:func:`harmonics_for`): a ``harmonic k`` or ``friction
        harmonic k`` signature is accounted for by ``periodic_torque`` or ``position_friction`` at that k.

    Returns
    -------
    list of dict
        One entry per unexplained signature, in the order they were taken in; ``size`` in ``unit``
        (N m), ``share`` a fraction of the baseline's equation error before any family was taken in.
    """
    out = []
    for k in sig.get("significant", []):
        v = sig["families"][k]
        by = EXPLAINED_BY.get(k, ())
        if k.startswith("harmonic ") and harmonics.get("periodic_torque") == int(k.split()[-1]):
            by = by + ("periodic_torque",)
        if k.startswith("friction harmonic ") and harmonics.get("position_friction") == int(k.split()[-1]):
            by = by + ("position_friction",)
        if any(e in effects for e in by):
            continue
        out.append(
            {
                "signature": k,
                "what": v["what"],
                "share": v["share"],
                "size": v["size"],
                "unit": v["unit"],
                "p": v["p"],
                "text": f"residual correlates with {v['what']}, {100 * v['share']:.0f} % of the equation error",
            }
        )
    return out
