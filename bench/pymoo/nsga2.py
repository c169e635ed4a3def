"""pymoo's NSGA-II on an enumerated problem table, for the front-recovery
benchmark: integer variables (one per search variable, its levels 0..N-1),
pymoo's integer set-up (random integer sampling, SBX and polynomial mutation
with rounding repair, duplicates eliminated), the table's objectives and its
violation as one inequality constraint. A level vector the table does not
hold (an excluded combination) is infeasible with a violation above every
real one; one that differs from a table row only in variables of a branch
arm not picked (names with "[") is looked up with those set to 0, as the
seeker canonicalises it. Every evaluation, in order, is written as
`seed,level,...` rows."""

import sys

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.operators.crossover.sbx import SBX
from pymoo.operators.mutation.pm import PM
from pymoo.operators.repair.rounding import RoundingRepair
from pymoo.operators.sampling.rnd import IntegerRandomSampling
from pymoo.optimize import minimize


def read_table(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
        counts = [int(c) for c in f.readline().strip().split(",")[1:]]
        n_var = len(counts)
        n_obj = len(header) - n_var - 1
        rows = {}
        for line in f:
            cells = line.strip().split(",")
            if len(cells) != n_var + n_obj + 1:
                continue
            x = tuple(int(c) for c in cells[:n_var])
            rows[x] = ([float(c) for c in cells[n_var:n_var + n_obj]], float(cells[-1]))
    return header[:n_var], counts, n_obj, rows


class TableProblem(Problem):
    def __init__(self, names, counts, n_obj, rows):
        self.rows = rows
        self.arm = [("[" in n) for n in names]
        finite = [f for f, v in rows.values() if all(np.isfinite(f))]
        self.worst = np.max(np.array(finite), axis=0)
        self.worst_violation = max(v for _, v in rows.values()) + 1.0
        self.log = []
        super().__init__(n_var=len(counts), n_obj=n_obj, n_ieq_constr=1,
                         xl=np.zeros(len(counts)), xu=np.array(counts) - 1, vtype=int)

    def lookup(self, x):
        r = self.rows.get(x)
        if r is None:
            y = tuple(0 if a else l for l, a in zip(x, self.arm))
            r = self.rows.get(y)
        return r

    def _evaluate(self, X, out, *args, **kwargs):
        F = np.empty((len(X), self.n_obj))
        G = np.empty((len(X), 1))
        for i, row in enumerate(X):
            x = tuple(int(round(v)) for v in row)
            self.log.append(x)
            r = self.lookup(x)
            if r is None or not all(np.isfinite(r[0])):
                F[i] = self.worst
                G[i, 0] = self.worst_violation
            else:
                F[i] = r[0]
                G[i, 0] = r[1]
        out["F"] = F
        out["G"] = G


def main():
    table, budget, population, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    seeds = [int(s) for s in sys.argv[5:]]
    names, counts, n_obj, rows = read_table(table)
    with open(out, "w") as f:
        for seed in seeds:
            problem = TableProblem(names, counts, n_obj, rows)
            algorithm = NSGA2(
                pop_size=population,
                sampling=IntegerRandomSampling(),
                crossover=SBX(prob=0.9, eta=15, vtype=float, repair=RoundingRepair()),
                mutation=PM(eta=20, vtype=float, repair=RoundingRepair()),
                eliminate_duplicates=True,
            )
            minimize(problem, algorithm, ("n_eval", budget), seed=seed, verbose=False)
            for x in problem.log[:budget]:
                f.write(f"{seed}," + ",".join(str(l) for l in x) + "\n")


if __name__ == "__main__":
    main()
