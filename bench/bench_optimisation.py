"""Benchmark of the static-optimisation muscle models (issue 3).

One pass solves every criterion on both models (2 × 27 = 54 solves) and prints the time
of each solve, the total, and whether the targets hold (every linear criterion < 20 ms,
the whole table < 3 s). ``--repeat k`` runs k passes and also prints the best time of
each solve. The first pass is preceded by one untimed solve, so that imports and the
first call into HiGHS are not counted.

With ``--markdown docs/optimisation.md`` it also regenerates the comparison table of that
file (between the ``<!-- table:start -->`` and ``<!-- table:end -->`` markers) from the
pass: our values beside the published ones of hip-models.md §9, the solver path, and
for every criterion that is not provably global a check with 64 starting points.

Run: ``.venv/bin/python bench/bench_optimisation.py [--repeat 3] [--markdown PATH]``
"""

from __future__ import annotations

import os

# The problems are tiny (at most 30 unknowns): a multi-threaded OpenBLAS only adds
# contention on the 2-core machine (SLSQP suffers most). Export OPENBLAS_NUM_THREADS to
# override; the value used is printed.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import re  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from hipmodel.optimisation import (  # noqa: E402
    CRITERIA,
    MODELS,
    PUBLISHED_TABLE_5_1,
    OptimisationResult,
    equilibrium_problem,
    optimise,
)

LINEAR_TARGET_S = 0.020
TOTAL_TARGET_S = 3.0


def one_pass() -> tuple[list[OptimisationResult], list[float], float]:
    """Solve the whole table once; per-solve and total wall-clock times [s]."""
    results, times = [], []
    t_total = time.perf_counter()
    for model in MODELS:
        for criterion in CRITERIA:
            t0 = time.perf_counter()
            results.append(optimise(model, criterion))
            times.append(time.perf_counter() - t0)
    return results, times, time.perf_counter() - t_total


def fmt_row(values: tuple[float, ...]) -> str:
    return " | ".join(f"{v:.2f}" for v in values)


def markdown_table(results: list[OptimisationResult]) -> str:
    """Comparison table (markdown) generated from one pass."""
    lines = [
        "| model | criterion | R_x | R_y | R_z | \\|R\\| | S | published R_x, R_y, R_z, "
        "\\|R\\|, S | largest difference | optimum |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        ours = (*r.R_bw, r.R_bw_magnitude, r.synergism_index)
        pub = PUBLISHED_TABLE_5_1.get((r.model, r.criterion))
        if pub is None:
            pub_text, diff_text = "not in our hands (Daniel 2004 Tab. 5.1)", "–"
        else:
            pub_text = ", ".join(f"{v:.2f}" for v in pub)
            d = np.abs(np.subtract(ours, pub))
            diff_text = f"R {d[:4].max():.3f} W_B, S {d[4]:.3f}"
        if r.global_optimum:
            kind = f"global ({r.method})"
        else:
            deep = optimise(r.model, r.criterion, n_starts=64)
            same = abs(deep.objective - r.objective) <= 1e-7 * max(1.0, abs(r.objective))
            kind = (f"**local search**, best of {r.n_starts} starts ({r.method}); "
                    + ("64 starts give the same optimum" if same else
                       f"64 starts give {deep.objective:.6g} instead of {r.objective:.6g}"))
        lines.append(f"| {r.model} | `{r.criterion}` | {fmt_row(ours)} | {pub_text} | "
                     f"{diff_text} | {kind} |")
    return "\n".join(lines)


def my_sign_variant() -> str:
    """The My criteria with the opposite sign convention for the y moment (abductor
    moment positive): same feasible set, negated signs."""
    lines = ["| model | criterion | R_x | R_y | R_z | \\|R\\| | S |",
             "|---|---|---|---|---|---|---|"]
    for model in MODELS:
        p = equilibrium_problem(model)
        arms = p.moment_arms * [1.0, -1.0, 1.0]
        req = p.required_moment * [1.0, -1.0, 1.0]
        flipped = dataclasses.replace(p, moment_arms=arms, required_moment=req)
        for criterion in ("My_F_Mmax1", "My_F_Mmax2"):
            r = optimise(flipped, criterion)
            lines.append(f"| {model} | `{criterion}`, signs flipped | "
                         f"{fmt_row((*r.R_bw, r.R_bw_magnitude, r.synergism_index))} |")
    return "\n".join(lines)


def conventions() -> str:
    """The three published rows under neighbouring conventions: sign of the pelvic
    rotation and position of the centre of gravity."""
    variants = [("pelvis −0.5°, c = 0.505 l (used)", -0.5, 0.505),
                ("pelvis +0.5°, c = 0.505 l", 0.5, 0.505),
                ("pelvis 0°, c = 0.505 l", 0.0, 0.505),
                ("pelvis −0.5°, c = 0.5 l", -0.5, 0.5)]
    lines = ["| row | convention | R_x, R_y, R_z, \\|R\\|, S | largest difference |",
             "|---|---|---|---|"]
    for (model, criterion), pub in PUBLISHED_TABLE_5_1.items():
        for label, deg, cfrac in variants:
            p = equilibrium_problem(model, pelvic_rotation=np.radians(deg),
                                    cog_fraction=cfrac)
            r = optimise(p, criterion)
            ours = (*r.R_bw, r.R_bw_magnitude, r.synergism_index)
            d = np.abs(np.subtract(ours, pub))
            lines.append(f"| {model} `{criterion}` | {label} | "
                         + ", ".join(f"{v:.3f}" for v in ours)
                         + f" | R {d[:4].max():.3f} W_B, S {d[4]:.3f} |")
    return "\n".join(lines)


def write_markdown(path: Path, results: list[OptimisationResult], total: float) -> None:
    text = path.read_text()
    block = (
        "<!-- table:start (generated by bench/bench_optimisation.py --markdown; "
        "do not edit by hand) -->\n\n"
        f"{markdown_table(results)}\n\n"
        "Variant of the `My` criteria with the opposite sign of the y moment "
        "(not in the registry; for comparison with the published rows):\n\n"
        f"{my_sign_variant()}\n\n"
        "The three published rows under neighbouring conventions:\n\n"
        f"{conventions()}\n\n"
        f"The 54 solves of this table took {total:.2f} s in the generating run.\n\n"
        "<!-- table:end -->"
    )
    new, n = re.subn(r"<!-- table:start.*?<!-- table:end -->", lambda _: block, text,
                     flags=re.S)
    if n != 1:
        raise SystemExit(f"{path}: table markers not found")
    path.write_text(new)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3,
                    help="number of passes (default 3; the first is reported as is)")
    ap.add_argument("--markdown", type=Path, help="regenerate the table in this file")
    args = ap.parse_args()

    optimise("9", "F1")  # imports and first HiGHS call, untimed
    passes = [one_pass() for _ in range(max(1, args.repeat))]
    results, first, total = passes[0]
    best = np.min([p[1] for p in passes], axis=0)

    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'model':>5} {'criterion':<16} {'kind':<9} {'first [ms]':>10} {'best [ms]':>10}"
          f"  solver")
    keys = [(m, c) for m in MODELS for c in CRITERIA]
    for i, (model, criterion) in enumerate(keys):
        kind = CRITERIA[criterion].kind
        flag = "  > 20 ms" if kind == "linear" and first[i] >= LINEAR_TARGET_S else ""
        print(f"{model:>5} {criterion:<16} {kind:<9} {first[i] * 1e3:10.2f} "
              f"{best[i] * 1e3:10.2f}  {results[i].method}{flag}")
    linear = [i for i, (_, c) in enumerate(keys) if CRITERIA[c].kind == "linear"]
    lin_first = np.array([first[i] for i in linear])
    lin_best = np.array([best[i] for i in linear])
    print()
    print(f"solves: {len(results)} per pass, {len(passes)} pass(es)")
    print(f"linear criteria, first pass: max {lin_first.max() * 1e3:.2f} ms, mean "
          f"{lin_first.mean() * 1e3:.2f} ms, {int((lin_first >= LINEAR_TARGET_S).sum())} of "
          f"{len(linear)} at or above {LINEAR_TARGET_S * 1e3:.0f} ms")
    print(f"linear criteria, best of {len(passes)}: max {lin_best.max() * 1e3:.2f} ms "
          f"(target < {LINEAR_TARGET_S * 1e3:.0f} ms each)"
          + ("  ok" if lin_best.max() < LINEAR_TARGET_S else "  FAIL"))
    totals = [p[2] for p in passes]
    print(f"whole table: {total:.3f} s first pass, best {min(totals):.3f} s "
          f"(target < {TOTAL_TARGET_S:.0f} s)" + ("  ok" if total < TOTAL_TARGET_S else "  FAIL"))
    if args.markdown:
        write_markdown(args.markdown, results, total)
        print(f"wrote the comparison table into {args.markdown}")


if __name__ == "__main__":
    main()
