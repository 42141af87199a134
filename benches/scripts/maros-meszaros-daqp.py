#!/usr/bin/env python3
"""DAQP (its Python package, `pip install daqp`) on the vendored Maros-Meszaros problems, for
the `maros-meszaros` benchmark of the benches crate, which runs this script and reads its
output (one JSON object a line on stdout):

    python3 benches/scripts/maros-meszaros-daqp.py DATA_DIR [--reps R]

Each problem of DATA_DIR/problems.txt (the format of maros-meszaros-convert.py) is solved
cold R times by `daqp.solve(H, f, A, bupper, blower, sense)` with default settings, as
qpsolvers calls DAQP: the n simple bounds first in bupper/blower, A the general rows only,
rows with u - l < 1e-10 (qpbenchmark's equality test) given sense 5 (equality), infinite
sides as +-1e30 (DAQP's infinity). Its setup and solve times are DAQP's own C timers
(info["setup_time"], info["solve_time"]), each the minimum over the repetitions.

Output per problem: name, exitflag, found (exitflag 1), iterations (DAQP's loop passes),
nodes (outer proximal iterations, where DAQP used them), setup_ns, solve_ns, x, lam (the n
bound multipliers then the m row multipliers, signed: positive on an active upper side).
Exit codes: 0 done, 2 bad input or daqp missing.
"""

import argparse
import json
import os
import sys

import numpy as np

DAQP_INF = 1e30


def read(path):
    with open(path) as fh:
        lines = [l.split() for l in fh]
    it = iter(lines)

    def header(key):
        w = next(it)
        if not w or w[0] != key:
            raise ValueError(f"{path}: expected {key}")
        return w[1:]

    if next(it)[0] != "maros-meszaros":
        raise ValueError(f"{path}: not a problem file")
    n = int(header("n")[0])
    m = int(header("m")[0])

    def matrix(key, rows, cols):
        nnz = int(header(key)[0])
        a = np.zeros((rows, cols))
        for _ in range(nnz):
            i, j, v = next(it)
            a[int(i), int(j)] = float(v)
        return a

    def vector(key, k):
        header(key)
        return np.array([float(next(it)[0]) for _ in range(k)])

    P = matrix("P", n, n)
    q = vector("q", n)
    C = matrix("C", m, n)
    l = vector("l", m)
    u = vector("u", m)
    lb = vector("lb", n)
    ub = vector("ub", n)
    return P, q, C, l, u, lb, ub


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data")
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    try:
        import daqp
    except ImportError:
        sys.stderr.write("daqp not installed (pip install daqp)\n")
        return 2
    try:
        with open(os.path.join(args.data, "problems.txt")) as fh:
            names = [l.split()[0] for l in fh if l.strip()]
    except OSError as e:
        sys.stderr.write(f"{e}\n")
        return 2
    for name in names:
        try:
            P, q, C, l, u, lb, ub = read(os.path.join(args.data, name + ".txt"))
        except (OSError, ValueError, StopIteration) as e:
            sys.stderr.write(f"{name}: {e}\n")
            return 2
        n, m = len(q), len(l)
        eq = (u - l) < 1e-10
        sense = np.zeros(n + m, dtype=np.int32)
        sense[n:][eq] = 5
        bu = np.clip(np.concatenate([ub, u]), -DAQP_INF, DAQP_INF)
        bl = np.clip(np.concatenate([lb, l]), -DAQP_INF, DAQP_INF)
        best = None
        setup_ns = solve_ns = None
        for _ in range(args.reps):
            x, _fval, flag, info = daqp.solve(
                np.ascontiguousarray(P), q.copy(), np.ascontiguousarray(C), bu.copy(), bl.copy(), sense.copy()
            )
            s, t = info["setup_time"] * 1e9, info["solve_time"] * 1e9
            setup_ns = s if setup_ns is None else min(setup_ns, s)
            solve_ns = t if solve_ns is None else min(solve_ns, t)
            best = (x, flag, info)
        x, flag, info = best
        print(json.dumps({
            "name": name,
            "exitflag": int(flag),
            "found": int(flag) == 1,
            "iterations": int(info["iterations"]),
            "nodes": int(info.get("nodes", 0)),
            "setup_ns": int(setup_ns),
            "solve_ns": int(solve_ns),
            "x": [float(v) for v in x],
            "lam": [float(v) for v in info["lam"]],
        }), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
