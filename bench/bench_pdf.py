"""PDF report benchmark: the first report of a stored analysis in a fresh process, and
the reports after it, with today's implementation and the previous one side by side.

The previous implementation is ``app/services/reports.py``, ``static/css/report.css`` and
the drawing code ``app/figures/`` as of ``--ref`` (default ``b8c441f``, before issue 14
part 3), read with ``git show`` into a temporary directory and imported under other
names; the rest of the app (models, templates) is today's and shared by both. Every
sample is a fresh Python process (``--child``) on one SQLite database of stored analyses
with necrosis (the two-page report with four pictures); old and new processes alternate,
``--repeat`` times each, and the median of every figure is printed with the ratio
old/new.

Per report: pictures (``report_context``, which draws or loads them), HTML templating,
WeasyPrint's parse, style+layout (``render``) and paint+write (``write_pdf``), the total
wall time and the CPU time of the process (less disturbed by other load than the wall
time), and how many pages WeasyPrint laid out (2 = one pass over the two pages).

Scenarios: ``first`` = the first report after start-up (the app's warm-up has run, as the
lifespan does before a clinician can click), ``next`` = the first report of another
analysis in the same process, ``again`` = the same report once more (PDF cache). The new
implementation is measured twice: with no picture drawn yet, and after a restart with the
pictures drawn by an earlier process (``data_dir/figures``).

Usage::

    .venv/bin/python bench/bench_pdf.py [--repeat 3] [--ref b8c441f] [--json]
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
HIP_A: dict[str, Any] = {"l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6,
                         "x_mm": 17.4, "r_mm": 22.5, "ce_deg": 32.0, "weight_kg": 70.0}
PHASES = ("pictures", "template", "parse", "layout", "write", "total", "cpu")
SCENARIOS = ("first", "next", "again")
TARGET_FIRST_S = 0.3


# ----------------------------------------------------------------- parent: set-up


def _make_reference(ref: str, into: Path) -> Path:
    """The previous reports.py and report.css of ``ref`` under ``into``; returns the
    base directory (with ``static/css/report.css``) the old module prints with."""
    def show(path: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), "show", f"{ref}:{path}"],
                              check=True, capture_output=True, text=True).stdout

    (into / "reports_ref.py").write_text(show("app/services/reports.py"))
    # the pictures as that revision drew them, as a package of their own
    names = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", ref,
                            "app/figures/"], check=True, capture_output=True,
                           text=True).stdout.split()
    package = into / "bench_figures_ref"
    package.mkdir()
    for name in names:
        if name.endswith(".py"):
            (package / Path(name).name).write_text(
                show(name).replace("app.figures", "bench_figures_ref"))
    base = into / "base"
    (base / "static" / "css").mkdir(parents=True)
    (base / "static" / "css" / "report.css").write_text(show("static/css/report.css"))
    return base


def _make_database(path: Path, n: int) -> dict[str, Any]:
    """A SQLite database with one clinician, one patient and ``n`` stored analyses with
    necrosis (slightly different hips, so no two share pictures)."""
    sys.path.insert(0, str(ROOT))
    from app.core.db import Database
    from app.schemas.inputs import HipInputs
    from app.services import analyses, patients, users

    db = Database(f"sqlite:///{path}")
    db.migrate()
    with db.session() as s:
        user, _ = users.create_user(s, username="bench-clinician", role="clinician",
                                    password="figure-kestrel-29")
        p = patients.create_patient(s, patients.PatientData(identifier="BENCH-PDF-1",
                                                            side="right"), user=user)
        ids = []
        for i in range(n):
            values = {**HIP_A, "ce_deg": 32.0 - 0.5 * i,
                      "necrosis": {"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0}}
            ids.append(analyses.create_analysis(s, HipInputs(**values), user=user,
                                                patient_id=p.id).id)
        uid = user.id
    db.dispose()
    return {"db": str(path), "analyses": ids, "user": uid}


# ----------------------------------------------------------------- child: one process


def _child(args: argparse.Namespace) -> None:
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    sys.path.insert(0, str(ROOT))
    setup = json.loads(args.setup)
    import weasyprint
    import weasyprint.document
    import weasyprint.layout.page

    from app.core.db import Database
    from app.models import Analysis, User
    from app.web.render import make_templates

    if args.impl == "old":
        spec = importlib.util.spec_from_file_location("bench_reports_ref", args.module)
        assert spec is not None and spec.loader is not None
        reports: Any = importlib.util.module_from_spec(spec)
        sys.modules["bench_reports_ref"] = reports  # dataclasses look their module up
        spec.loader.exec_module(reports)
        sys.path.insert(0, str(Path(args.module).parent))
        figures_ref = importlib.import_module("bench_figures_ref")
        reports._figures_module = lambda: figures_ref
        base_dir = Path(args.base)
    else:
        from app.services import figure_cache
        from app.services import reports as new_reports

        reports = new_reports
        base_dir = ROOT
        figure_cache.configure(Path(args.data_dir))
    env = make_templates(str(ROOT / "templates")).env
    import_s = time.perf_counter() - t_start

    # Phase timers around WeasyPrint's own entry points (the module's code runs as is).
    acc: dict[str, float] = {}
    pages = {"n": 0}

    def timed(name: str, fn: Any) -> Any:
        def wrapper(*a: Any, **k: Any) -> Any:
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[name] = acc.get(name, 0.0) + time.perf_counter() - t
        return wrapper

    html_init = weasyprint.HTML.__init__
    html_render = weasyprint.HTML.render
    weasyprint.HTML.__init__ = timed("parse", html_init)
    # render() = styles + layout; write_pdf of the document = paint + PDF
    weasyprint.HTML.render = timed("layout", html_render)
    weasyprint.document.Document.write_pdf = timed(
        "write", weasyprint.document.Document.write_pdf)
    remake = weasyprint.layout.page.remake_page

    def counting(*a: Any, **k: Any) -> Any:
        pages["n"] += 1
        return remake(*a, **k)

    weasyprint.layout.page.remake_page = counting

    # in a thread of its own, as the lifespan starts it; the reports below run in this
    # (another) thread, as a request does in a worker thread
    kwargs = {"env": env} if "env" in inspect.signature(reports.warm_up).parameters else {}
    t = time.perf_counter()
    warm = threading.Thread(target=reports.warm_up, args=(base_dir,), kwargs=kwargs)
    warm.start()
    warm.join()
    warm_s = time.perf_counter() - t

    db = Database(f"sqlite:///{setup['db']}")
    out: dict[str, Any] = {"import": import_s, "warm_up": warm_s}
    plan = [("first", setup["analyses"][0]), ("next", setup["analyses"][1]),
            ("again", setup["analyses"][1])]
    for scenario, aid in plan:
        acc.clear()
        pages["n"] = 0
        with db.session() as s:
            a = s.get(Analysis, aid)
            user = s.get(User, setup["user"])
            cpu0 = time.process_time()
            t0 = time.perf_counter()
            ctx = reports.report_context(s, a, user)
            t1 = time.perf_counter()
            reports.report_html(env, ctx, for_pdf=True)
            t2 = time.perf_counter()
            # what the route serves (templates and WeasyPrint again; PDF cache for 'again')
            pdf = reports.report_pdf(env, s, a, user, base_dir=base_dir)
            t3 = time.perf_counter()
            cpu = time.process_time() - cpu0
        # report_pdf builds its context and HTML again: count those once, from above
        ctx_twice = (t3 - t2) - sum(acc.values())
        out[scenario] = {"pictures": t1 - t0, "template": t2 - t1,
                         "parse": acc.get("parse", 0.0), "layout": acc.get("layout", 0.0),
                         "write": acc.get("write", 0.0),
                         "total": (t1 - t0) + (t2 - t1) + sum(acc.values()),
                         "cpu": cpu, "pages_laid_out": pages["n"], "bytes": len(pdf),
                         "overhead_context_again": ctx_twice}
    db.dispose()
    out["process_cpu"] = time.process_time() - cpu_start
    print(json.dumps(out))


# ----------------------------------------------------------------- parent: compare


def _run(impl: str, setup: dict[str, Any], ref_dir: Path, base: Path, data_dir: Path) -> Any:
    cmd = [sys.executable, __file__, "--child", "--impl", impl, "--setup", json.dumps(setup),
           "--module", str(ref_dir / "reports_ref.py"), "--base", str(base),
           "--data-dir", str(data_dir)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(f"{impl} child failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def _median(samples: list[Any], *path: str) -> float:
    vals = []
    for s in samples:
        v = s
        for p in path:
            v = v[p]
        vals.append(float(v))
    return statistics.median(vals)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="fresh processes per variant")
    ap.add_argument("--ref", default="b8c441f", help="git revision of the old reports.py")
    ap.add_argument("--json", action="store_true", help="print the medians as JSON too")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--impl", help=argparse.SUPPRESS)
    ap.add_argument("--setup", help=argparse.SUPPRESS)
    ap.add_argument("--module", help=argparse.SUPPRESS)
    ap.add_argument("--base", help=argparse.SUPPRESS)
    ap.add_argument("--data-dir", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args)
        return

    tmp = Path(tempfile.mkdtemp(prefix="bench-pdf-"))
    try:
        base = _make_reference(args.ref, tmp)
        setup = _make_database(tmp / "hipstress.db", 2)
        variants: dict[str, list[Any]] = {"old": [], "new (not drawn yet)": [],
                                          "new (drawn before restart)": []}
        for i in range(args.repeat):
            empty = tmp / f"data-empty-{i}"
            kept = tmp / "data-kept"
            variants["old"].append(_run("old", setup, tmp, base, tmp / "unused"))
            variants["new (not drawn yet)"].append(_run("new", setup, tmp, base, empty))
            if i == 0:  # an earlier process drew the pictures of both analyses
                _run("new", setup, tmp, base, kept)
            variants["new (drawn before restart)"].append(_run("new", setup, tmp, base,
                                                               kept))
            shutil.rmtree(empty, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    load = os.getloadavg()
    print(f"PDF report benchmark · {args.repeat} fresh processes per variant, medians · "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} "
          f"CPUs · old = {args.ref}")
    medians: dict[str, Any] = {}
    for name, samples in variants.items():
        medians[name] = {"import": _median(samples, "import"),
                         "warm_up": _median(samples, "warm_up")}
        for sc in SCENARIOS:
            medians[name][sc] = {ph: _median(samples, sc, ph) for ph in PHASES}
            medians[name][sc]["pages_laid_out"] = _median(samples, sc, "pages_laid_out")
    header = f"{'':26s}" + "".join(f"{ph:>10s}" for ph in PHASES) + f"{'pages':>7s}"
    for sc in SCENARIOS:
        print(f"\n[{sc}] seconds per report (wall; cpu = CPU time of the process)")
        print(header)
        for name in variants:
            m = medians[name][sc]
            print(f"{name:26s}" + "".join(f"{m[ph]:10.3f}" for ph in PHASES)
                  + f"{m['pages_laid_out']:7.0f}")
        for name in list(variants)[1:]:
            o, n = medians["old"][sc], medians[name][sc]
            ratios = "".join(f"{(o[ph] / n[ph]) if n[ph] > 1e-4 else float('inf'):9.1f}×"
                             for ph in PHASES)
            print(f"{'old / ' + name[4:]:26s}" + ratios)
    print("\nstart-up (seconds): " + " · ".join(
        f"{name}: import {medians[name]['import']:.2f}, warm-up {medians[name]['warm_up']:.2f}"
        for name in variants))
    for name in list(variants)[1:]:
        first = medians[name]["first"]["total"]
        print(f"first report, {name}: {first:.3f} s "
              f"({'meets' if first < TARGET_FIRST_S else 'misses'} the {TARGET_FIRST_S} s "
              f"target on this machine now)")
    if args.json:
        print(json.dumps(medians, indent=1))


if __name__ == "__main__":
    main()
