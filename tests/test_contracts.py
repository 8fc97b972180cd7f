"""The contract modules stay leaves: the input spec and the batch import no torch, inference and evaluation no
training code (each checked in a fresh interpreter)."""

from __future__ import annotations

import subprocess
import sys


def _loaded(modules: list[str]) -> set[str]:
    code = "import sys\n" + "".join(f"import {m}\n" for m in modules) + "print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_contract_leaves_import_no_torch_and_nothing_of_tridentnet_but_errors():
    loaded = _loaded(["tridentnet.input_spec", "tridentnet.batch"])
    assert "torch" not in loaded
    assert {m for m in loaded if m.startswith("tridentnet.")} <= {
        "tridentnet.errors",
        "tridentnet.input_spec",
        "tridentnet.batch",
    }


def test_inference_and_evaluation_import_no_training_code():
    loaded = _loaded(["tridentnet.inference", "tridentnet.evaluation.runner", "tridentnet.viz.visualize"])
    assert not [m for m in loaded if m.startswith("tridentnet.train")]
