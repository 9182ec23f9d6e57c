#!/usr/bin/env python3
"""scipy's Levenberg–Marquardt beside probecal's solvers on the same touch log.

The log: the 180 calibration touches of `probecal simulate --per-plane 61
--calibration 60` (thesis §5.5.1, Table 5.4's protocol, seed 1), the first 60
of each plane. The problem: the aligned difference model of Eq. 5.10–5.12 for
the 23 parameters of §5.5 on the PUMA 560 probe model of Table 5.1, with the
two motions plane differences cannot see (a shift along z0 and a uniform scale
of the arm) left at nominal, as probecal's solver leaves them: 21 unknowns.

scipy side: `scipy.optimize.least_squares(method="lm")` with the residual and
its analytic Jacobian written here in numpy, vectorised over the touches (the
forward kinematics and the position columns of the special Jacobian, Eq.
3.30–3.33, 3.37). It is checked against the log (the nominal forward
kinematics of each touch's joints is the location the log recorded) and its
answer against probecal's (`probecal identify --solver lm`): the same residual,
the same tips after the similarity alignment the data cannot see.

probecal side: `cargo bench --bench identify -- aligned_difference_model` with
PROBECAL_BENCH_LOG naming the same log, in the same run, rounds interleaved.

Run from the repository root: `python3 scripts/bench/scipy_lm.py [--rounds 4]`.
It makes a virtual environment with numpy and scipy from the package registry
under target/bench-venv on first use.
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
VENV = os.path.join(ROOT, "target", "bench-venv")


def ensure_venv():
    """Re-runs this script inside a virtual environment that has scipy."""
    if os.environ.get("PROBECAL_BENCH_VENV") == "1":
        return
    py = os.path.join(VENV, "bin", "python")
    if not os.path.exists(py):
        subprocess.run([sys.executable, "-m", "venv", VENV], check=True)
        subprocess.run([py, "-m", "pip", "install", "--quiet", "numpy", "scipy"], check=True)
    env = dict(os.environ, PROBECAL_BENCH_VENV="1")
    os.execve(py, [py, os.path.abspath(__file__)] + sys.argv[1:], env)


ensure_venv()

import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

# Table 5.1 (src/kinematics/presets.rs): a, d, alpha of links 1-6, mm and rad;
# theta offsets and beta are zero; the probe TOOL is Trans(5, 0, 302.34).
A = np.array([0.0, 431.8, -20.32, 0.0, 0.0, 0.0])
D = np.array([0.0, 149.09, 0.0, 433.07, 0.0, 56.25])
ALPHA = np.array([-np.pi / 2, 0.0, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
TOOL = np.array([5.0, 0.0, 302.34])

# The 23 parameters of §5.5 in probecal's order (ParamSet::probe_position):
# per link a, d (beta for link 2), alpha (not link 6), theta.
PARAMS = []
for link in range(6):
    PARAMS.append(("a", link))
    PARAMS.append(("beta" if link == 1 else "d", link))
    if link != 5:
        PARAMS.append(("alpha", link))
    PARAMS.append(("theta", link))
NAMES = [f"{p}{link + 1}" for p, link in PARAMS]


def model(delta):
    """Link parameters of the nominal model plus errors `delta` (23)."""
    a, d, alpha = A.copy(), D.copy(), ALPHA.copy()
    theta, beta = np.zeros(6), np.zeros(6)
    for (p, link), v in zip(PARAMS, delta):
        {"a": a, "d": d, "alpha": alpha, "theta": theta, "beta": beta}[p][link] += v
    return a, d, alpha, theta, beta


def kinematics(q, delta, jacobian=True):
    """Tips (N×3) and, if asked, the position rows of the special Jacobian
    (N×3×23), by one pass along the chain (see src/kinematics/chain.rs)."""
    a, d, alpha, theta, beta = model(delta)
    n = q.shape[0]
    x = np.tile([1.0, 0.0, 0.0], (n, 1))
    y = np.tile([0.0, 1.0, 0.0], (n, 1))
    z = np.tile([0.0, 0.0, 1.0], (n, 1))
    o = np.zeros((n, 3))
    slots = []
    for i in range(6):
        c, s = np.cos(q[:, i] + theta[i])[:, None], np.sin(q[:, i] + theta[i])[:, None]
        u, v = x * c + y * s, y * c - x * s
        o_new = o + z * d[i] + u * a[i]
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        y_new, z_new = v * ca + z * sa, z * ca - v * sa
        cb, sb = np.cos(beta[i]), np.sin(beta[i])
        x_new, z_new = u * cb - z_new * sb, u * sb + z_new * cb
        slots.append((z, o, u, o_new, y_new))
        x, y, z, o = x_new, y_new, z_new, o_new
    tip = o + x * TOOL[0] + y * TOOL[1] + z * TOOL[2]
    if not jacobian:
        return tip, None
    cols = []
    for p, link in PARAMS:
        z_prev, o_prev, u, o_i, y_i = slots[link]
        cols.append({
            "theta": lambda: np.cross(z_prev, tip - o_prev),
            "d": lambda: z_prev,
            "a": lambda: u,
            "alpha": lambda: np.cross(u, tip - o_i),
            "beta": lambda: np.cross(y_i, tip - o_i),
        }[p]())
    return tip, np.stack(cols, axis=2)


def read_log(path, per_plane):
    """The first `per_plane` touches of each plane: joints (rad), recorded
    locations and the plane axis index of each group."""
    planes, groups = [], {}
    with open(path) as f:
        for line in f:
            rec = json.loads(line)
            if rec.get("kind") == "header":
                # Version 2 of the touch log names them features, version 1 planes.
                planes = rec["features"] if "features" in rec else rec["planes"]
            elif rec.get("kind") == "touch":
                groups.setdefault(rec["plane"], []).append(rec)
    out = []
    for spec in planes:
        touches = groups[spec["name"]][:per_plane]
        q = np.radians(np.array([t["joints_deg"] for t in touches]))
        loc = np.array([t["location"][:3] for t in touches])
        out.append(("xyz".index(spec["axis"]), q, loc))
    return out


class Touches:
    """All groups' joints in one array, so that one pass along the chain
    evaluates every touch (numpy's cost is per operation, not per touch)."""

    def __init__(self, groups):
        self.q = np.concatenate([q for _, q, _ in groups])
        self.pairs = []  # (axis, later touch indices, earlier touch indices)
        start = 0
        for axis, q, _ in groups:
            idx = np.arange(start, start + len(q))
            self.pairs.append((axis, idx[1:], idx[:-1]))
            start += len(q)


def residual_and_jacobian(touches, delta, jacobian=True):
    """ΔX of Eq. 5.10–5.12 (consecutive differences along each plane's axis)
    and, if asked, H, its exact derivative."""
    tip, j = kinematics(touches.q, delta, jacobian)
    r = np.concatenate([tip[b, axis] - tip[a, axis] for axis, b, a in touches.pairs])
    if not jacobian:
        return r, None
    return r, np.concatenate([j[b, axis, :] - j[a, axis, :] for axis, b, a in touches.pairs])


def determined_directions(touches):
    """Δρ = W z over the directions the data determine: the column-scaled
    parameters less the shift along z0 (d1) and the uniform scale of the arm
    (every length in proportion, the TOOL carried by a6 and d6)."""
    _, h = residual_and_jacobian(touches, np.zeros(len(PARAMS)))
    norms = np.linalg.norm(h, axis=0)
    s = np.maximum(norms, 1e-6 * norms.max())
    shift = np.array([1.0 if n == "d1" else 0.0 for n in NAMES])
    length = {"a": A, "d": D}
    scale = np.array([length[p][link] if p in length else 0.0 for p, link in PARAMS])
    scale[NAMES.index("a6")] += TOOL[0]
    scale[NAMES.index("d6")] += TOOL[2]
    g, _ = np.linalg.qr(np.stack([shift * s, scale * s], axis=1))
    hs = h / s
    hp = hs - (hs @ g) @ g.T
    _, sv, vt = np.linalg.svd(hp, full_matrices=False)
    keep = sv > 1e-10 * sv[0]
    return (vt[keep].T) / s[:, None]


def scipy_solve(touches):
    w = determined_directions(touches)

    def fun(z):
        return residual_and_jacobian(touches, w @ z, jacobian=False)[0]

    def jac(z):
        return residual_and_jacobian(touches, w @ z)[1] @ w

    r = least_squares(fun, np.zeros(w.shape[1]), jac=jac, method="lm", xtol=1e-12, ftol=1e-14, gtol=1e-15)
    return w @ r.x, r, w.shape[1]


def similarity_max(x, y):
    """Largest distance between point sets after the best similarity fit of x onto y."""
    cx, cy = x.mean(0), y.mean(0)
    u, sv, vt = np.linalg.svd((y - cy).T @ (x - cx) / len(x))
    dfix = np.diag([1, 1, np.sign(np.linalg.det(u) * np.linalg.det(vt))])
    r = u @ dfix @ vt
    s = np.sum(sv * np.diag(dfix)) / np.mean(np.sum((x - cx) ** 2, axis=1))
    return np.max(np.linalg.norm((x - cx) @ r.T * s + cy - y, axis=1))


UNITS = {"ns": 1e-9, "µs": 1e-6, "us": 1e-6, "ms": 1e-3, "s": 1.0}


def cargo_bench(log):
    """Medians (s) of the aligned difference model per solver from divan."""
    env = dict(os.environ, PROBECAL_BENCH_LOG=log)
    out = subprocess.run(["cargo", "bench", "--bench", "identify", "--", "aligned_difference_model"], cwd=ROOT, env=env, capture_output=True, text=True, check=True).stdout
    med = {}
    for line in out.splitlines():
        m = re.search(r"[├╰]─ (lm|rnn|svd)\s+(.*)$", line)
        if m:
            cells = [c.strip() for c in m.group(2).split("│")]
            value, unit = cells[2].split()
            med[m.group(1)] = float(value) * UNITS[unit]
    return med


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=30, help="scipy solves per round (median taken)")
    args = ap.parse_args()
    os.makedirs(os.path.join(ROOT, "target", "bench"), exist_ok=True)
    log = os.path.join(ROOT, "target", "bench", "simulate-61-60.jsonl")
    if os.path.exists(log):
        os.remove(log)  # simulate refuses to overwrite a log
    subprocess.run(["cargo", "run", "--quiet", "--release", "--bin", "probecal", "--", "simulate", "--per-plane", "61", "--calibration", "60", "--write-log", log], cwd=ROOT, check=True, capture_output=True)
    groups = read_log(log, 60)
    assert sum(len(q) for _, q, _ in groups) == 180
    touches = Touches(groups)

    # The numpy model is probecal's: nominal tips are the logged locations.
    fk_err = max(np.max(np.abs(kinematics(q, np.zeros(23), jacobian=False)[0] - loc)) for _, q, loc in groups)
    # And H is the derivative of ΔX (central differences at a perturbed model).
    rng = np.random.default_rng(1)
    at = rng.uniform(-1, 1, 23) * np.array([1.0 if n[0] in "ad" else 0.01 for n in NAMES])
    _, h = residual_and_jacobian(touches, at)
    fd = np.stack([(residual_and_jacobian(touches, at + e)[0] - residual_and_jacobian(touches, at - e)[0]) / (2 * e.sum()) for e in np.diag([1e-4 if n[0] in "ad" else 1e-6 for n in NAMES])], axis=1)
    fd_err = np.max(np.abs(fd - h)) / np.max(np.abs(h))

    # probecal's LM answer on the same touches (held out: the 61st of each plane).
    out = subprocess.run(["cargo", "run", "--quiet", "--release", "--bin", "probecal", "--", "identify", log, "--solver", "lm", "--model", "difference", "--holdout", "0.02", "--json"], cwd=ROOT, capture_output=True, text=True)
    ours = json.loads(out.stdout)["errors"]
    ours = np.array([ours[n] for n in NAMES])
    delta, res, unknowns = scipy_solve(touches)
    q_all = np.concatenate([q for _, q, _ in groups])
    tips_gap = similarity_max(kinematics(q_all, delta, False)[0], kinematics(q_all, ours, False)[0])
    rms = lambda d: np.sqrt(np.mean(residual_and_jacobian(touches, d, jacobian=False)[0] ** 2))  # noqa: E731
    print(f"log {os.path.relpath(log, ROOT)}: 180 touches; numpy FK vs logged locations {fk_err:.1e} mm; numpy H vs central differences {fd_err:.1e} (relative)")
    print(f"scipy least_squares(lm): {unknowns} unknowns, {res.nfev} residual and {res.njev} Jacobian evaluations, status {res.status}")
    print(f"residual RMS: scipy {rms(delta):.2e} mm, probecal lm {rms(ours):.2e} mm; tips after similarity alignment differ by {tips_gap:.1e} mm at most")

    print(f"\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; medians per round")
    print(f"{'round':>5} {'scipy lm':>10} {'rnn':>10} {'svd':>10} {'lm':>10} {'scipy/rnn':>10} {'scipy/svd':>10} {'scipy/lm':>10}")
    rows = []
    for k in range(args.rounds):
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            scipy_solve(touches)
            times.append(time.perf_counter() - t0)
        sp = float(np.median(times))
        med = cargo_bench(log)
        rows.append((sp, med))
        print(f"{k + 1:>5} {sp * 1e3:>8.2f}ms {med['rnn'] * 1e3:>8.3f}ms {med['svd'] * 1e3:>8.3f}ms {med['lm'] * 1e3:>8.3f}ms {sp / med['rnn']:>10.1f} {sp / med['svd']:>10.1f} {sp / med['lm']:>10.1f}")
    ratios = [sp / med["rnn"] for sp, med in rows]
    print(f"\nscipy LM / probecal RNN: median {np.median(ratios):.1f}×, worst {min(ratios):.1f}× over {args.rounds} rounds (load average now {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
