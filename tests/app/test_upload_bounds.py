"""Uploads bounded before they are expanded (issue 23, item 1), over the CLI in a
subprocess and real HTTP against a server of its own: an XLSX of 260 kB whose one cell
expands to 256 MiB and a CSV header of 200,000 columns are refused with the limit named,
the memory of the process grows by less than 200 MB (peak RSS of the CLI from
``wait4``, the server's ``VmHWM`` from /proc) and the server answers the next request.
Also: huge cells never reach the page, activity and cup CSV fields over the csv module's
131,072 characters are a 422, and the parsers of uploaded text are linear (the time for
a doubled input, best of five, is less than three times the time for the input).
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.app.upload_bombs import REQUIRED, wide_csv, xlsx_bomb
from tests.conftest import HIPSTRESS, ROOT, LiveServer, csrf_from, running_server

MB = 1e6
#: Allowed growth of a process's peak memory for one refused upload [bytes].
GROWTH = 200 * MB
_HIP = "199.1,60.9,143.1,60.6,17.4,22.5,32"


@pytest.fixture(scope="module")
def bomb(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = xlsx_bomb(tmp_path_factory.mktemp("bomb") / "bomb.xlsx", cell_mib=256)
    assert path.stat().st_size < 300_000  # the file is small; its cell is not
    return path


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A server of this module only: its peak memory is this module's doing."""
    with running_server("sqlite", tmp_path_factory.mktemp("bounds")) as s:
        yield s


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _cli_peak(*args: str) -> tuple[int, str, int]:
    """Run ``hipstress ARGS``: exit code, standard error, peak RSS [bytes] (wait4)."""
    p = subprocess.Popen([HIPSTRESS, *args], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, env=_env())
    assert p.stderr is not None
    err = p.stderr.read().decode(errors="replace")
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return p.returncode, err, usage.ru_maxrss * 1024


def _proc(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no {field} in /proc/{pid}/status")


@pytest.fixture(scope="module")
def cli_baseline(tmp_path_factory: pytest.TempPathFactory) -> int:
    """Peak RSS of ``hipstress batch`` on a good file of two hips [bytes]."""
    d = tmp_path_factory.mktemp("base")
    (d / "ok.csv").write_text(",".join(REQUIRED) + f"\n{_HIP}\n{_HIP}\n")
    code, err, peak = _cli_peak("batch", str(d / "ok.csv"), "-o", str(d / "out.csv"),
                                "--no-progress")
    assert code == 0, err
    return peak


# ---------------------------------------------------------------------------- CLI


def test_cli_refuses_the_xlsx_bomb_within_bounds(bomb: Path, tmp_path: Path,
                                                 cli_baseline: int) -> None:
    code, err, peak = _cli_peak("batch", str(bomb), "-o", str(tmp_path / "out.csv"),
                                "--no-progress")
    assert code == 2, err
    assert "expands to more than 96 MiB in one part" in err, err
    assert len(err) < 1000
    assert peak - cli_baseline < GROWTH, (peak, cli_baseline)
    assert not (tmp_path / "out.csv").exists()


def test_cli_refuses_a_cell_past_excels_limit(tmp_path: Path, cli_baseline: int) -> None:
    small = xlsx_bomb(tmp_path / "cell.xlsx", cell_mib=8)  # inside the part limits
    code, err, peak = _cli_peak("batch", str(small), "-o", str(tmp_path / "out.csv"),
                                "--no-progress")
    assert code == 2, err
    assert "longer than 32,767 characters" in err, err
    assert peak - cli_baseline < GROWTH


def test_cli_refuses_a_header_of_200000_columns(tmp_path: Path, cli_baseline: int) -> None:
    path = tmp_path / "wide.csv"
    path.write_bytes(wide_csv(200_000))
    code, err, peak = _cli_peak("batch", str(path), "-o", str(tmp_path / "out.csv"),
                                "--no-progress")
    assert code == 2, err
    assert "200,000 columns; at most 256 are read" in err, err
    assert peak - cli_baseline < GROWTH


def test_cli_csv_field_over_the_csv_module_limit(tmp_path: Path) -> None:
    path = tmp_path / "long.csv"
    path.write_text(",".join(REQUIRED) + f'\n"{"9" * 200_000}",60.9,143.1,60.6,17.4,22.5,32\n')
    p = subprocess.run([HIPSTRESS, "batch", str(path), "-o", str(tmp_path / "o.csv"),
                        "--no-progress"], capture_output=True, text=True, env=_env())
    assert p.returncode == 2 and "longer than 32,767 characters" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_cli_activity_field_over_the_csv_module_limit(tmp_path: Path) -> None:
    path = tmp_path / "walk.csv"
    path.write_text(f"t,Fx,Fy,Fz\n0,{'1' * 200_000},2,3\n")
    p = subprocess.run([HIPSTRESS, "activity", str(path)], capture_output=True, text=True,
                       env=_env())
    assert p.returncode != 0 and "longer than 1,000 characters" in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


# --------------------------------------------------------------------------- HTTP


def _batch(c: Any, name: str, data: bytes) -> Any:
    token = csrf_from(c.get("/batch").text)
    return c.post("/batch", data={"csrf_token": token},
                  files={"file": (name, data, "application/octet-stream")}, timeout=120)


def test_page_refuses_the_xlsx_bomb_and_stays_small(server: LiveServer, bomb: Path) -> None:
    assert server.process is not None
    pid = server.process.pid
    with server.browser_client("clin") as c:
        assert _batch(c, "warm.csv", (",".join(REQUIRED) + f"\n{_HIP}\n").encode()
                      ).status_code == 200
        before = _proc(pid, "VmRSS")
        for _ in range(3):  # repeated: nothing of a refused file is kept
            r = _batch(c, "bomb.xlsx", bomb.read_bytes())
            assert r.status_code == 422, r.text[:300]
            assert "expands to more than 96 MiB in one part" in r.text
            assert len(r.content) < 100_000
        wide = _batch(c, "wide.csv", wide_csv(200_000))
        assert wide.status_code == 422 and "200,000 columns" in wide.text
        assert len(wide.content) < 100_000
        assert _proc(pid, "VmHWM") - before < GROWTH
        assert _proc(pid, "VmRSS") - before < GROWTH
        assert c.get("/batch").status_code == 200  # alive and answering
    assert server.process.poll() is None


def test_page_never_echoes_a_long_cell(server: LiveServer) -> None:
    ident = "Q" * 30_000
    bad = "Z" * 30_000
    text = (",".join(("identifier", "group", *REQUIRED)) + f"\n{ident},{'G' * 30_000},"
            f"{_HIP}\nok,a,{bad},60.9,143.1,60.6,17.4,22.5,32\n")
    with server.browser_client("clin") as c:
        r = _batch(c, "long.csv", text.encode())
        assert r.status_code == 200, r.text[:300]
        assert "Q" * 81 not in r.text and "G" * 81 not in r.text and "Z" * 41 not in r.text
        assert "Q" * 79 + "…" in r.text
        assert "must be a number in mm" in r.text


@pytest.mark.parametrize("page", ["/research/activity", "/research/cup"])
def test_activity_and_cup_field_over_the_csv_limit_is_422(server: LiveServer,
                                                         page: str) -> None:
    data = f"t,Fx,Fy,Fz\n0,{'1' * 200_000},2,3\n".encode()
    with server.browser_client("clin") as c:
        token = csrf_from(c.get(page).text)
        r = c.post(page, data={"csrf_token": token, "r_mm": "27"},
                   files={"file": ("walk.csv", data, "text/csv")})
        assert r.status_code == 422, r.text[:300]
        assert "longer than 1,000 characters" in r.text
        assert "1" * 1001 not in r.text


# ---------------------------------------------------------------------- linearity


def _best(f: Callable[[], Any], n: int = 5) -> float:
    """Best of ``n`` runs, the garbage collector paused (its full passes cost the size of
    the whole heap, which would blur the parser's own growth)."""
    import gc

    best = float("inf")
    for _ in range(n):
        gc.collect()
        gc.disable()
        try:
            t = time.perf_counter()
            f()
            best = min(best, time.perf_counter() - t)
        finally:
            gc.enable()
    return best


from app.services.batch import BatchFileError  # noqa: E402


def _ratio(make: Callable[[int], Any], parse: Callable[[Any], Any], size: int) -> float:
    """Time of ``parse(make(2 size))`` over that of ``parse(make(size))``, best of 5."""
    small, large = make(size), make(2 * size)

    def run(x: Any) -> Callable[[], Any]:
        def go() -> None:
            try:
                parse(x)
            except (ValueError, BatchFileError):
                pass  # a refusal is a result too: its cost is what is measured
        return go

    return _best(run(large)) / _best(run(small))


def _csv_rows(n: int) -> bytes:
    return (",".join(("identifier", *REQUIRED)) + "\n"
            + "".join(f"P{i},{_HIP}\n" for i in range(n))).encode()


def _xlsx_rows(n: int) -> bytes:
    import io

    from openpyxl import Workbook

    wb = Workbook(write_only=True)
    ws = wb.create_sheet()
    ws.append(["identifier", *REQUIRED])
    for i in range(n):
        ws.append([f"P{i}", 199.1, 60.9, 143.1, 60.6, 17.4, 22.5, 32.0])
    buf = io.BytesIO()
    wb.save(buf)
    return buf.getvalue()


def _header(n: int) -> bytes:  # distinct names: the duplicate check sees them all
    return wide_csv(n)


def _activity(n: int) -> str:
    return "t,Fx,Fy,Fz\n" + "".join(f"{i},1.5,2.5,3.5\n" for i in range(n))


def _nested(n: int) -> str:
    return "[" + ",".join(['{"a": "x[{", "b": [1, 2, {"c": null}]}'] * n) + "]"


def test_parsers_are_linear_in_their_input() -> None:
    from app.core.jsonbody import nesting_depth
    from app.services.activity import parse_csv
    from app.services.batch import read_table
    from app.services.batch.reading import _header as _check_header

    cases = {
        "batch csv rows": (_csv_rows, lambda d: read_table(d, "a.csv"), 20_000),
        "batch xlsx rows": (_xlsx_rows, lambda d: read_table(d, "a.xlsx"), 4_000),
        "batch csv header": (_header, lambda d: read_table(d, "a.csv"), 100_000),
        "header duplicate check": (lambda n: [*REQUIRED, *(f"c{i}" for i in range(n))],
                                   _check_header, 20_000),
        "activity csv": (_activity, parse_csv, 5_000),
        "json nesting check": (_nested, nesting_depth, 20_000),
    }
    ratios = {name: _ratio(make, parse, size) for name, (make, parse, size) in cases.items()}
    assert all(r < 3 for r in ratios.values()), ratios


# ------------------------------------------------------------- in-process bounds


def test_xlsx_rows_are_counted_while_streaming(tmp_path: Path, cli_baseline: int) -> None:
    """A sheet of 300,000 rows is refused at row 100,001, before the rest is read."""
    from tests.app.upload_bombs import xlsx_rows

    path = xlsx_rows(tmp_path / "rows.xlsx", 300_000)
    code, err, peak = _cli_peak("batch", str(path), "-o", str(tmp_path / "out.csv"),
                                "--no-progress")
    assert code == 2 and "more than 100,000 data rows" in err, err
    assert peak - cli_baseline < GROWTH, (peak, cli_baseline)


def test_xlsx_of_too_many_parts_is_refused_from_its_directory(tmp_path: Path) -> None:
    from app.services.batch import BatchFileError, read_table
    from tests.app.upload_bombs import xlsx_many_parts

    data = xlsx_many_parts(tmp_path / "parts.xlsx", 1200).read_bytes()
    with pytest.raises(BatchFileError, match="at most 1,000 are read"):
        read_table(data, "parts.xlsx")


def test_kept_runs_are_bounded_by_bytes() -> None:
    """Runs are kept for their downloads up to KEEP_BYTES together (a single larger run
    alone), not only up to KEEP_RUNS."""
    from app.services.batch import read_table, run_batch
    from app.web import batch as page

    run = run_batch(read_table((",".join(REQUIRED) + f"\n{_HIP}\n").encode()))
    assert 0 < page._run_bytes(run) < 10_000
    half = page.KEEP_BYTES // 2 + 1
    with page._LOCK:
        page._RUNS.clear()
    tokens = [page._keep(page._Kept(1, time.monotonic(), "a.csv", run, {}, {}, half))
              for _ in range(3)]
    with page._LOCK:
        assert list(page._RUNS) == tokens[2:]  # two halves are more than the budget
    big = page._keep(page._Kept(1, time.monotonic(), "b.csv", run, {}, {},
                                2 * page.KEEP_BYTES))
    with page._LOCK:
        assert list(page._RUNS) == [big]
        page._RUNS.clear()
