"""The public surface of hipmodel is explicit and the package stays pure."""

import ast
from pathlib import Path

import hipmodel


def test_all_matches_public_names():
    public = {n for n in vars(hipmodel) if not n.startswith("_")}
    modules = {n for n in public if type(getattr(hipmodel, n)).__name__ == "module"}
    assert set(hipmodel.__all__) == public - modules
    for name in hipmodel.__all__:
        assert getattr(hipmodel, name) is not None


def test_hipmodel_imports_no_web_db_or_app():
    banned = {"app", "fastapi", "sqlalchemy", "starlette", "httpx", "viser", "jinja2", "alembic"}
    for path in Path(hipmodel.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            for n in names:
                assert n.split(".")[0] not in banned, f"{path.name} imports {n}"


def test_parameters_document_units_and_ranges():
    for name, p in hipmodel.PARAMETERS.items():
        assert p.minimum < p.maximum, name
        assert p.unit in {"mm", "deg", "kg", "BW"}, name
        assert name.endswith(("_mm", "_deg", "_kg", "_bw")), name
