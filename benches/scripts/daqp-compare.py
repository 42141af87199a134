#!/usr/bin/env python3
"""The heading (and surge) QPs of closed-loop runs: this project's solver against DAQP.

DAQP comes from its Python package (`pip install daqp`); ours is timed by the `qp-times`
binary of the benches crate on the same exported QP file (`plant simulate --dump-qp`), in
the same run of this script. One command:

    python3 benches/scripts/daqp-compare.py            # sharp, paper x MBD, SMPC; 20 reps

exports the sequences (`cargo run --release -p plant -- simulate ... --dump-qp FILE` into
out/daqp/), times both solvers per QP and prints the table; `--qp FILE` (repeatable) uses
given exports instead. Exit codes: 0 done (or skipped: daqp not installed, unless CI=true),
1 the solvers disagree beyond the tolerances or a solve failed, 2 bad input or a failed
export/build.

How each solver is run on a sequence (the same for both: the QPs in tick order, a fresh
solver per repetition, a QP's time its minimum over the repetitions):
- ours (`qp-times`, `benches::solvers::Ours`): set up once per Hessian (untimed; a setup
  clears the working set); per QP the timed work is `ActiveSetQp::solve` for the new f and
  bounds, warm-started from the previous QP's working set, its LDL' factor and multipliers.
- DAQP (`daqp.Model`): `setup(H, f, A, bupper, blower)` once per Hessian (untimed, a fresh
  model); per QP `update(f=, bupper=, blower=)` then `solve()`. DAQP's own warm start: the
  workspace keeps the previous solve's working set and its LDL' factor, and `update`
  without `sense` leaves them alone. Simple bounds go first in bupper/blower (n entries),
  A holds the m general rows only: lb <= x <= ub and lbA <= A x <= ubA, exactly the export.
  Default settings (primal_tol 1e-6, eps_prox automatic: off for a positive definite H).
  A QP's DAQP time is `solve`'s C time in the sequence (`info["solve_time"]`,
  clock_gettime inside daqp_solve: the wheel is built with PROFILING) plus the C work of
  `update`, which has no timer of its own and does the same fixed loops for every QP
  (v = R^-T f, d = scaled bounds + M v): the minimum wall time of the call from Python in
  a hot loop minus that of the same call on a one-variable model (the binding's cost).
  Both parts lean toward DAQP: the update is timed hot, and each part's minimum is taken
  separately. The Python interpreter runs between DAQP's solves (ours runs in a tight
  loop), which may evict some of DAQP's data. The summary also gives the ratios against
  DAQP's solve alone (its update left out), a lower bound of DAQP's time.
- Each round of repetitions starts with one untimed pass over the sequence, on both sides
  (a fresh process's first touch of its memory is not the solver's work).
- `--cold`: also both from the empty working set every QP (ours: `solve(.., warm=false)`;
  DAQP: `update(..., sense=zeros)`, which resets the workspace and activates nothing).

Iterations: ours counts working-set changes; DAQP's `iterations` counts its loop passes,
the last of which finds the iterate optimal (a QP whose unconstrained optimum is feasible
reports 1), so DAQP's working-set changes are about iterations - 1.

Agreement: per QP max |x_ours - x_daqp| <= --tol-x * (1 + max|x_ours|) and the largest
violation of a bound or row by either solution <= --tol-viol, else exit 1.
"""

import argparse
import gc
import json
import os
import shutil
import subprocess
import sys
import time

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
KEYS = ("controller", "tick", "H", "f", "A", "lbA", "ubA", "lb", "ub")


class BadInput(Exception):
    """Input the script refuses (exit 2)."""


def parse_args():
    p = argparse.ArgumentParser(
        description="This project's QP solver against DAQP (Python package) on exported QP sequences."
    )
    p.add_argument("--qp", action="append", default=[],
                   help="QP export file (JSON lines of `plant simulate --dump-qp`); repeatable. "
                        "Default: export the --scenario x --controller runs.")
    p.add_argument("--scenario", action="append", default=[],
                   help="built-in scenario or TOML file to export, each with every --controller, or "
                        "NAME:mbd / NAME:smpc for one (default: sharp, paper); repeatable")
    p.add_argument("--controller", action="append", default=[], choices=["mbd", "smpc"],
                   help="surge controller of the exported runs (default: mbd, smpc); repeatable")
    p.add_argument("--wcet", metavar="WCET_JSON",
                   help="also export the sweep's worst tick and most heading iterations "
                        "(their scenario files and controllers, from `wcet --json WCET_JSON`)")
    p.add_argument("--reps", type=int, default=20, help="repetitions per solver (a QP's time is its minimum)")
    p.add_argument("--rounds", type=int, default=2,
                   help="split the repetitions into this many rounds, ours and DAQP alternating")
    p.add_argument("--surge", action="store_true", help="also compare the surge QPs (n = 5)")
    p.add_argument("--cold", action="store_true", help="also time both from the empty working set")
    p.add_argument("--out", default=os.path.join(REPO, "out", "daqp"), help="directory of exports and results")
    p.add_argument("--json", help="write the summary and per-QP rows here (default: OUT/daqp-compare.json)")
    p.add_argument("--top", type=int, default=10, help="list this many QPs with the largest ours time")
    p.add_argument("--tol-x", type=float, default=1e-6,
                   help="max |x_ours - x_daqp| / (1 + max|x_ours|) allowed")
    p.add_argument("--tol-viol", type=float, default=1e-6, help="largest bound/row violation allowed")
    a = p.parse_args()
    if a.reps < 1 or a.rounds < 1:
        raise BadInput("--reps and --rounds must be at least 1")
    a.rounds = min(a.rounds, a.reps)
    a.runs = []  # (scenario, controller) pairs to export
    for sc in a.scenario or ([] if a.qp or a.wcet else ["sharp", "paper"]):
        name, _, c = sc.rpartition(":") if sc.endswith((":mbd", ":smpc")) else (sc, "", "")
        for ctrl in [c] if c else (a.controller or ["mbd", "smpc"]):
            a.runs.append((name, ctrl))
    if a.wcet:
        try:
            with open(a.wcet, encoding="utf-8") as fh:
                w = json.load(fh)
            picks = [w["worst_tick"], w["stages"]["heading_solve"]["iterations_max_at"]]
            for pick in picks:
                sc = w["scenarios"][pick["scenario"]]["file"]
                sc = sc if os.path.isabs(sc) else os.path.join(REPO, sc)
                if not os.path.isfile(sc):
                    raise BadInput(f"{a.wcet}: scenario file {sc} missing")
                a.runs.append((sc, pick["controller"]))
        except OSError as e:
            raise BadInput(f"{a.wcet}: {e}")
        except (ValueError, KeyError, TypeError) as e:
            raise BadInput(f"{a.wcet}: not the JSON of `wcet --json` ({e!r})")
    a.runs = list(dict.fromkeys(a.runs))
    return a


def import_daqp():
    """daqp and numpy, or None (with the reason) when not installed."""
    try:
        import numpy as np  # noqa: F401
        import daqp  # noqa: F401
    except ImportError as e:
        return None, None, str(e)
    return daqp, np, None


def run(cmd, what):
    print("daqp-compare: " + " ".join(cmd), file=sys.stderr)
    r = subprocess.run(cmd, cwd=REPO)
    if r.returncode != 0:
        raise BadInput(f"{what} failed (exit {r.returncode}): {' '.join(cmd)}")


def export(scenario, controller, out):
    """Runs the scenario closed-loop with the QP export on; returns the file."""
    stem = os.path.splitext(os.path.basename(scenario))[0]
    path = os.path.join(out, f"{stem}-{controller}.jsonl")
    run(["cargo", "run", "--release", "-q", "-p", "plant", "--", "simulate", "--scenario", scenario,
         "--controller", controller, "--out", os.path.join(out, f"run-{stem}-{controller}"),
         "--dump-qp", path], "export")
    return path


def load(path, np, controllers):
    """The QPs of the export, per controller, as numpy arrays; shapes checked."""
    seqs = {c: [] for c in controllers}
    with open(path, encoding="utf-8") as fh:
        for ln, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                q = json.loads(line)
            except json.JSONDecodeError as e:
                raise BadInput(f"{path}:{ln}: not JSON: {e}")
            if not isinstance(q, dict) or any(k not in q for k in KEYS):
                missing = [k for k in KEYS if not isinstance(q, dict) or k not in q]
                raise BadInput(f"{path}:{ln}: not a QP of the export (missing {', '.join(missing)})")
            if q["controller"] not in seqs:
                continue
            try:
                H = np.array(q["H"], dtype=float)
                A = np.array(q["A"], dtype=float)
                v = {k: np.array(q[k], dtype=float) for k in ("f", "lb", "ub", "lbA", "ubA")}
            except (ValueError, TypeError) as e:
                raise BadInput(f"{path}:{ln}: not numeric arrays of one shape: {e}")
            n = v["f"].shape[0] if v["f"].ndim == 1 else -1
            m = A.shape[0] if A.ndim == 2 else -1
            ok = (n > 0 and H.shape == (n, n) and A.ndim == 2 and A.shape[1] == n and m == n
                  and all(v[k].shape == (n,) for k in ("lb", "ub"))
                  and all(v[k].shape == (m,) for k in ("lbA", "ubA")))
            if not ok:
                raise BadInput(f"{path}:{ln}: wrong shape: H {H.shape}, f {v['f'].shape}, A {A.shape}, "
                               f"lb {v['lb'].shape}, ub {v['ub'].shape}, lbA {v['lbA'].shape}, "
                               f"ubA {v['ubA'].shape} (need n x n, n, m x n with m = n, n, n, m, m)")
            if not all(np.isfinite(x).all() for x in (H, A, *v.values())):
                raise BadInput(f"{path}:{ln}: non-finite data")
            seqs[q["controller"]].append({
                "tick": int(q["tick"]), "H": H, "A": np.ascontiguousarray(A), "f": v["f"],
                "lb": v["lb"], "ub": v["ub"], "lbA": v["lbA"], "ubA": v["ubA"],
                "bupper": np.concatenate([v["ub"], v["ubA"]]),
                "blower": np.concatenate([v["lb"], v["lbA"]]),
            })
    for c, s in seqs.items():
        if not s:
            raise BadInput(f"{path}: no {c} QPs")
        prev = None
        for q in s:
            q["new_setup"] = prev is None or not (np.array_equal(q["H"], prev["H"])
                                                  and np.array_equal(q["A"], prev["A"]))
            prev = q
    return seqs


def update_cost(daqp, np, q, cold, calls=20000, chunks=20):
    """DAQP's update (f, bupper, blower; with `cold` also sense) has no timer of its own and
    its C work does not depend on the data (v = R^-T f, d = scaled bounds + M v: fixed
    loops). Estimated as the minimum wall time of the call from Python on a model of this
    QP minus that of the same call on a one-variable model with one row (the binding's
    cost; its C work is a few multiplications), both in a hot loop, alternating in chunks.
    Returns (estimate, overhead) in ns. Hot: a lower bound of the work in the sequence."""
    big = daqp.Model()
    big.setup(q["H"], q["f"], q["A"], q["bupper"], q["blower"])
    small = daqp.Model()
    s_f, s_bu, s_bl = np.zeros(1), np.array([1.0, 1.0]), np.array([-1.0, -1.0])
    small.setup(np.eye(1), s_f, np.ones((1, 1)), s_bu, s_bl)
    cases = [(big, q["f"], q["bupper"], q["blower"], np.zeros(q["bupper"].shape[0], dtype=np.intc)),
             (small, s_f, s_bu, s_bl, np.zeros(2, dtype=np.intc))]
    best = [1 << 62, 1 << 62]
    clock = time.perf_counter_ns
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(chunks):
            for k, (m, f, bu, bl, sense) in enumerate(cases):
                for _ in range(calls // chunks):
                    if cold:
                        t0 = clock()
                        m.update(f=f, bupper=bu, blower=bl, sense=sense)
                        t1 = clock()
                    else:
                        t0 = clock()
                        m.update(f=f, bupper=bu, blower=bl)
                        t1 = clock()
                    best[k] = min(best[k], t1 - t0)
    finally:
        if gc_was:
            gc.enable()
    return max(0, best[0] - best[1]), best[1]


def daqp_pass(daqp, np, seq, cold):
    """One pass over the sequence with a fresh model per Hessian: per QP (update's wall time
    from Python in ns, solve's C time in ns, x, exitflag, iterations)."""
    out = []
    model = None
    clock = time.perf_counter_ns
    zeros = np.zeros(seq[0]["bupper"].shape[0], dtype=np.intc)
    for q in seq:
        if q["new_setup"]:
            model = daqp.Model()
            flag, _ = model.setup(q["H"], q["f"], q["A"], q["bupper"], q["blower"])
            if flag < 0:
                raise RuntimeError(f"daqp setup failed at tick {q['tick']} (exitflag {flag})")
        if cold:
            t0 = clock()
            model.update(f=q["f"], bupper=q["bupper"], blower=q["blower"], sense=zeros)
            t1 = clock()
        else:
            t0 = clock()
            model.update(f=q["f"], bupper=q["bupper"], blower=q["blower"])
            t1 = clock()
        x, _, flag, info = model.solve()
        out.append((t1 - t0, info["solve_time"] * 1e9, x, flag, info["iterations"]))
    return out


def time_daqp(daqp, np, seq, reps, cold, best):
    """Adds `reps` repetitions to best = {update, solve, first} (per-QP minima), after one
    untimed pass (as qp-times does)."""
    gc_was = gc.isenabled()
    gc.disable()
    try:
        daqp_pass(daqp, np, seq, cold)
        for _ in range(reps):
            r = daqp_pass(daqp, np, seq, cold)
            if best["first"] is None:
                best["first"] = r
                best["update"] = [o[0] for o in r]
                best["solve"] = [o[1] for o in r]
            else:
                best["update"] = [min(a, o[0]) for a, o in zip(best["update"], r)]
                best["solve"] = [min(a, o[1]) for a, o in zip(best["solve"], r)]
    finally:
        if gc_was:
            gc.enable()


def time_ours(path, out_json, reps, cold, surge):
    cmd = ["cargo", "run", "--release", "-q", "-p", "benches", "--bin", "qp-times", "--",
           "--qp", path, "--json", out_json, "--reps", str(reps)]
    if cold:
        cmd.append("--cold")
    if not surge:
        cmd.append("--heading-only")
    run(cmd, "qp-times")
    with open(out_json, encoding="utf-8") as fh:
        return json.load(fh)


def quantile(sorted_v, p):
    """Nearest rank, as benches::stats::quantile_sorted."""
    import math
    k = max(1, min(len(sorted_v), math.ceil(p * len(sorted_v))))
    return sorted_v[k - 1]


def violation(q, x, np):
    """The largest violation of a bound or row by x (0 if feasible)."""
    ax = q["A"] @ x
    return float(max(np.max(q["lb"] - x), np.max(x - q["ub"]), np.max(q["lbA"] - ax), np.max(ax - q["ubA"]), 0.0))


def summarize(name, controller, seq, ours_rows, dq, upd, overhead, args, np, cold=False):
    """Per-QP rows and the summary of one sequence."""
    key_ns, key_it = ("cold_ns", "cold_iterations") if cold else ("ours_ns", "iterations")
    rows = []
    worst_dx, worst_viol, failures = 0.0, 0.0, []
    for i, (q, o) in enumerate(zip(seq, ours_rows)):
        if o["tick"] != q["tick"]:
            raise BadInput(f"{name}: ours and the export differ at QP {i} (tick {o['tick']} vs {q['tick']})")
        d_ns = upd + dq["solve"][i]
        _, _, x, flag, it = dq["first"][i]
        row = {"index": i, "tick": q["tick"], "ours_ns": o[key_ns], "daqp_ns": d_ns,
               "daqp_solve_ns": dq["solve"][i], "daqp_update_wall_ns": dq["update"][i],
               "ours_iterations": o[key_it], "daqp_iterations": it, "daqp_exitflag": flag}
        if not cold:
            xo = np.array(o["x"])
            dx = float(np.max(np.abs(xo - x)) / (1.0 + np.max(np.abs(xo))))
            viol = max(violation(q, xo, np), violation(q, x, np))
            row.update({"dx": dx, "violation": viol})
            worst_dx, worst_viol = max(worst_dx, dx), max(worst_viol, viol)
            if flag != 1 or not o["solved"] or dx > args.tol_x or viol > args.tol_viol or not np.isfinite(dx):
                failures.append(row)
        rows.append(row)
    ours_t = sorted(r["ours_ns"] for r in rows)
    daqp_t = sorted(r["daqp_ns"] for r in rows)
    ratios = sorted(r["ours_ns"] / max(r["daqp_ns"], 1.0) for r in rows)
    solve_t = sorted(r["daqp_solve_ns"] for r in rows)
    ratios_solve = sorted(r["ours_ns"] / max(r["daqp_solve_ns"], 1.0) for r in rows)
    s = {
        "sequence": name, "controller": controller, "start": "cold" if cold else "warm", "qps": len(rows),
        "ours_median_us": quantile(ours_t, 0.5) / 1e3, "ours_p99_us": quantile(ours_t, 0.99) / 1e3,
        "ours_max_us": ours_t[-1] / 1e3,
        "daqp_median_us": quantile(daqp_t, 0.5) / 1e3, "daqp_p99_us": quantile(daqp_t, 0.99) / 1e3,
        "daqp_max_us": daqp_t[-1] / 1e3,
        "median_ratio": quantile(ratios, 0.5), "worst_ratio": ours_t[-1] / max(daqp_t[-1], 1.0),
        "ours_iterations_max": max(r["ours_iterations"] for r in rows),
        "daqp_iterations_max": max(r["daqp_iterations"] for r in rows),
        "daqp_update_us": upd / 1e3, "binding_overhead_ns": overhead,
        "daqp_update_wall_median_us": quantile(sorted(r["daqp_update_wall_ns"] for r in rows), 0.5) / 1e3,
        # DAQP's solve alone (its update left out): a lower bound of DAQP's per-QP time
        "daqp_solve_only_median_us": quantile(solve_t, 0.5) / 1e3, "daqp_solve_only_max_us": solve_t[-1] / 1e3,
        "median_ratio_solve_only": quantile(ratios_solve, 0.5),
        "worst_ratio_solve_only": ours_t[-1] / max(solve_t[-1], 1.0),
        "top": sorted(rows, key=lambda r: -r["ours_ns"])[: args.top],
        # ours needs at least 5 more working-set changes than DAQP (iterations - 1)
        "more_changes": [r for r in rows if r["ours_iterations"] >= r["daqp_iterations"] - 1 + 5],
    }
    if not cold:
        s.update({"max_dx_rel": worst_dx, "max_violation": worst_viol, "disagreements": len(failures),
                  "first_disagreements": failures[:5]})
    return s, rows


def machine():
    """CPU model, CPU count and load average, for the record."""
    model = "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"cpu_model": model, "cpus": os.cpu_count(), "loadavg": load}


def print_summary(summaries, args):
    print(f"\nHeading/surge QPs: ours vs DAQP, per-QP minimum over {args.reps} repetitions "
          f"({args.rounds} rounds, alternating), times in us")
    hdr = ("| sequence | QP | start | QPs | ours median | ours p99 | ours max | DAQP median | DAQP p99 | DAQP max "
           "| median ratio | worst ratio | iter max ours / DAQP | max dx (rel) | max viol |")
    print(hdr)
    print("|" + "|".join(["---"] * (hdr.count("|") - 1)) + "|")
    for s in summaries:
        dx = f"{s['max_dx_rel']:.1e}" if "max_dx_rel" in s else "-"
        vi = f"{s['max_violation']:.1e}" if "max_violation" in s else "-"
        print(f"| {s['sequence']} | {s['controller']} | {s['start']} | {s['qps']} | {s['ours_median_us']:.2f} | "
              f"{s['ours_p99_us']:.2f} | {s['ours_max_us']:.2f} | {s['daqp_median_us']:.2f} | "
              f"{s['daqp_p99_us']:.2f} | {s['daqp_max_us']:.2f} | {s['median_ratio']:.2f}x | "
              f"{s['worst_ratio']:.2f}x | {s['ours_iterations_max']} / {s['daqp_iterations_max']} | {dx} | {vi} |")
    print("\nDAQP's time = its solve (C timer, in the sequence) + its update's C work (hot loop, constant):")
    print("| sequence | QP | start | DAQP update us | DAQP solve-only median / max us "
          "| median ratio vs solve only | worst ratio vs solve only |")
    print("|---|---|---|---|---|---|---|")
    for s in summaries:
        print(f"| {s['sequence']} | {s['controller']} | {s['start']} | {s['daqp_update_us']:.2f} | "
              f"{s['daqp_solve_only_median_us']:.2f} / {s['daqp_solve_only_max_us']:.2f} | "
              f"{s['median_ratio_solve_only']:.2f}x | {s['worst_ratio_solve_only']:.2f}x |")
    for s in summaries:
        print(f"\n{s['sequence']} {s['controller']} {s['start']}: the {len(s['top'])} QPs with the largest ours time "
              f"(index/tick: ours us [changes] vs DAQP us [iterations])")
        print("  " + ", ".join(f"{r['index']}/{r['tick']}: {r['ours_ns'] / 1e3:.2f} [{r['ours_iterations']}] vs "
                               f"{r['daqp_ns'] / 1e3:.2f} [{r['daqp_iterations']}]" for r in s["top"]))
        mc = s["more_changes"]
        if mc:
            print(f"  ours >= 5 more working-set changes than DAQP's (iterations - 1) at {len(mc)} QPs "
                  "(index/tick ours:DAQP): " + ", ".join(
                      f"{r['index']}/{r['tick']} {r['ours_iterations']}:{r['daqp_iterations']}" for r in mc[:30])
                  + (" ..." if len(mc) > 30 else ""))


def main():
    try:
        args = parse_args()
        if args.qp and args.scenario:
            raise BadInput("--qp and --scenario exclude each other (files, or runs to export)")
        for f in args.qp:
            if not os.path.isfile(f):
                raise BadInput(f"{f}: no such file")
    except BadInput as e:
        print(f"daqp-compare: {e}", file=sys.stderr)
        return 2
    daqp, np, why = import_daqp()
    if daqp is None:
        if os.environ.get("CI", "").lower() == "true":
            print(f"daqp-compare: daqp not installed ({why}); CI=true: pip install daqp numpy", file=sys.stderr)
            return 1
        print("skipped: daqp not installed (pip install daqp)")
        return 0
    try:
        import importlib.metadata as md
        version = md.version("daqp")
    except Exception:  # noqa: BLE001
        version = "unknown"
    try:
        if shutil.which("cargo") is None:
            raise BadInput("cargo not on PATH (needed for the export and qp-times)")
        os.makedirs(args.out, exist_ok=True)
        files = [os.path.abspath(f) for f in args.qp]
        for sc, c in args.runs:
            files.append(export(sc, c, args.out))
        controllers = ["heading", "surge"] if args.surge else ["heading"]
        # Rounds of repetitions, ours and DAQP alternating.
        per_round = [args.reps // args.rounds + (1 if r < args.reps % args.rounds else 0) for r in range(args.rounds)]
        summaries, per_qp = [], {}
        for path in files:
            name = os.path.splitext(os.path.basename(path))[0]
            print(f"daqp-compare: {name}: reading {path}", file=sys.stderr)
            seqs = load(path, np, controllers)
            ours = None
            best = {(c, cold): {"update": None, "solve": None, "first": None}
                    for c in controllers for cold in ([False, True] if args.cold else [False])}
            for r, reps in enumerate(per_round):
                o = time_ours(path, os.path.join(args.out, f"{name}.ours.json"), reps, args.cold, args.surge)
                if ours is None:
                    ours = o
                else:
                    for c in controllers:
                        for a, b in zip(ours[c], o[c]):
                            a["ours_ns"] = min(a["ours_ns"], b["ours_ns"])
                            if args.cold:
                                a["cold_ns"] = min(a["cold_ns"], b["cold_ns"])
                for (c, cold), b in best.items():
                    time_daqp(daqp, np, seqs[c], reps, cold, b)
                print(f"daqp-compare: {name}: round {r + 1}/{len(per_round)} done", file=sys.stderr)
            for (c, cold), b in best.items():
                if len(ours.get(c, [])) != len(seqs[c]):
                    raise BadInput(f"{name}: {c}: qp-times gave {len(ours.get(c, []))} QPs, the export {len(seqs[c])}")
                upd, overhead = update_cost(daqp, np, seqs[c][0], cold)
                s, rows = summarize(name, c, seqs[c], ours[c], b, upd, overhead, args, np, cold)
                summaries.append(s)
                per_qp[f"{name}/{c}/{s['start']}"] = rows
    except BadInput as e:
        print(f"daqp-compare: {e}", file=sys.stderr)
        return 2
    print_summary(summaries, args)
    mach = machine()
    print(f"\nmachine: {mach['cpu_model']}, {mach['cpus']} CPUs, load average at the end "
          + (" ".join(f"{v:.2f}" for v in mach["loadavg"]) if mach["loadavg"] else "unknown"))
    out_json = args.json or os.path.join(args.out, "daqp-compare.json")
    with open(out_json, "w", encoding="utf-8") as fh:
        json.dump({"daqp_version": version, "machine": mach, "reps": args.reps, "rounds": args.rounds,
                   "tol_x": args.tol_x, "tol_viol": args.tol_viol,
                   "summaries": summaries, "per_qp": per_qp}, fh)
        fh.write("\n")
    print(f"\ndaqp {version}; wrote {out_json}")
    bad = [s for s in summaries if s.get("disagreements")]
    for s in bad:
        print(f"daqp-compare: {s['sequence']} {s['controller']}: {s['disagreements']} QPs disagree beyond "
              f"tol-x {args.tol_x:g} / tol-viol {args.tol_viol:g} or failed; first: "
              + ", ".join(f"tick {r['tick']} dx {r['dx']:.1e} viol {r['violation']:.1e} flag {r['daqp_exitflag']}"
                          for r in s["first_disagreements"]), file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
