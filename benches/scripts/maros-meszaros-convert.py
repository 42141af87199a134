#!/usr/bin/env python3
"""Converts the Maros-Meszaros problems of qpbenchmark's "dense positive definite subset"
from their MAT files into the plain text format the Rust tests and benches read.

    python3 benches/scripts/maros-meszaros-convert.py DATA_DIR [OUT_DIR]

DATA_DIR is the `data/` folder of the public repository qpsolvers/maros_meszaros_qpbenchmark
(Apache-2.0); OUT_DIR defaults to tests/data/maros-meszaros/. Needs numpy and scipy.

The subset is chosen as that repository's maros_meszaros_dense_posdef.py chooses it:
- the MAT file holds `minimize 0.5 x'Px + q'x s.t. l <= A x <= u` with A = [C; I] (the last
  n rows are the bounds on x) and the infinity constant 1e20 (|value| > 9e19 is infinite);
- "dense": n <= 1000 and at most 1000 constraints counted as qpbenchmark counts them (each
  finite side of a two-sided row of C once, an equality row (u - l < 1e-10) once, and the n
  lower bounds);
- "positive definite": every eigenvalue of P (numpy.linalg.eigvals) above 0.

Output, one file NAME.txt per problem (0-based indices, floats as Python's repr, which
reads back to the same double; infinite bounds as inf / -inf):

    maros-meszaros NAME
    n N
    m M                      general rows (C), two-sided: l <= C x <= u
    P NNZ                    then NNZ lines `i j value`, both triangles (P is symmetric)
    q                        then N lines
    C NNZ                    then NNZ lines `i j value`
    l                        then M lines
    u                        then M lines
    lb                       then N lines
    ub                       then N lines

The list of the problems chosen is written to OUT_DIR/problems.txt, one name a line, with
n and m.
"""

import os
import sys

import numpy as np
import scipy.io as spio
import scipy.sparse as spa

INF = 9e19


def load(path):
    d = spio.loadmat(path)
    P = spa.csc_matrix(d["P"].astype(float))
    q = d["q"].T.flatten().astype(float)
    A = spa.csr_matrix(d["A"].astype(float))
    l = d["l"].T.flatten().astype(float)
    u = d["u"].T.flatten().astype(float)
    n = int(d["n"].T.flatten()[0])
    m = int(d["m"].T.flatten()[0])
    assert A.shape == (m, n), (path, A.shape, m, n)
    l[l < -INF] = -np.inf
    l[l > INF] = np.inf
    u[u > INF] = np.inf
    u[u < -INF] = -np.inf
    C = A[:-n]
    return P, q, C, l[:-n], u[:-n], l[-n:], u[-n:]


def count_constraints(n, l, u):
    """qpbenchmark's count: equality rows once, each finite side of the others once, and the
    n lower bounds (maros_meszaros.py, count_constraints and convert_problem_from_double_sided)."""
    eq = (u - l) < 1e-10
    ineq = ~eq
    return int(eq.sum()) + int(np.isfinite(u[ineq]).sum()) + int(np.isfinite(-l[ineq]).sum()) + n


def write_matrix(out, name, M):
    M = spa.coo_matrix(M)
    keep = M.data != 0.0
    out.write(f"{name} {int(keep.sum())}\n")
    for i, j, v in zip(M.row[keep], M.col[keep], M.data[keep]):
        out.write(f"{i} {j} {float(v)!r}\n")


def write_vector(out, name, v):
    out.write(f"{name}\n")
    for x in v:
        out.write(f"{float(x)!r}\n")


def main():
    if len(sys.argv) not in (2, 3):
        sys.stderr.write(__doc__)
        return 2
    data = sys.argv[1]
    here = os.path.dirname(os.path.abspath(__file__))
    out_dir = sys.argv[2] if len(sys.argv) == 3 else os.path.join(here, "..", "..", "tests", "data", "maros-meszaros")
    os.makedirs(out_dir, exist_ok=True)
    chosen = []
    for fname in sorted(os.listdir(data)):
        if not fname.endswith(".mat"):
            continue
        name = fname[:-4]
        P, q, C, l, u, lb, ub = load(os.path.join(data, fname))
        n = P.shape[0]
        if n > 1000 or count_constraints(n, l, u) > 1000:
            continue
        if not all(np.linalg.eigvals(P.toarray()) > 0):
            continue
        Pd = P.toarray()
        assert np.array_equal(Pd, Pd.T), name
        with open(os.path.join(out_dir, name + ".txt"), "w") as out:
            out.write(f"maros-meszaros {name}\n")
            out.write(f"n {n}\nm {C.shape[0]}\n")
            write_matrix(out, "P", P)
            write_vector(out, "q", q)
            write_matrix(out, "C", C)
            write_vector(out, "l", l)
            write_vector(out, "u", u)
            write_vector(out, "lb", lb)
            write_vector(out, "ub", ub)
        chosen.append((name, n, C.shape[0]))
    with open(os.path.join(out_dir, "problems.txt"), "w") as out:
        for name, n, m in chosen:
            out.write(f"{name} {n} {m}\n")
    print(f"{len(chosen)} problems written to {out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
