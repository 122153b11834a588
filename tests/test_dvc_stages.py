"""dvc.yaml's stages name what their outputs depend on: `dvc repro` reruns a stage whose code changed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from a2r.config import IngestConfig
from tests.deliveries import REPO

STAGES = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
# A fresh interpreter: the project's modules one flow imports, as files relative to the repository.
IMPORTED = (
    "import sys, pathlib, {module}{lazy}; root = pathlib.Path.cwd()\n"
    "print('\\n'.join(sorted(pathlib.Path(m.__file__).resolve().relative_to(root).as_posix() for n, m in list(sys.modules.items())\n"
    "      if n.split('.')[0] in ('a2r', 'flows', 'a2r_dcc') and getattr(m, '__file__', None))))"
)


# Modules a flow imports only when it meets them: the curve readers, by a delivery's extension.
LAZY = {"ingest": ("a2r.formats.anim", "a2r.formats.ma", "a2r.formats.keys_json"), "train": ()}


@pytest.mark.parametrize(("stage", "module"), [("ingest", "flows.ingest"), ("train", "flows.train")])
def test_a_stage_depends_on_every_module_its_flow_imports(stage: str, module: str) -> None:
    deps = STAGES[stage]["deps"]
    lazy = "".join(f", {name}" for name in LAZY[stage])
    run = subprocess.run(
        [sys.executable, "-c", IMPORTED.format(module=module, lazy=lazy)],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    )
    files = [f for f in run.stdout.split() if Path(f).name != "__init__.py"]  # the packages' own files hold no logic
    assert f"{module.replace('.', '/')}.py" in files
    uncovered = [f for f in files if not any(f == dep or f.startswith(dep + "/") for dep in deps)]
    assert uncovered == [], f"dvc.yaml's {stage} stage does not depend on {uncovered}"


def test_the_ingest_stage_tracks_exactly_the_settings_that_decide_acceptance() -> None:
    assert STAGES["ingest"]["params"] == [f"ingest.{name}" for name in IngestConfig.CHECKS]
