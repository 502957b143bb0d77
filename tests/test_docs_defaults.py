"""The documented defaults agree with the code: agents/README.md, docs/ZOO_AND_SWEEPS.md and ``--help``
(train.py's and sweep.py's) against the values ``train.plan`` and ``sweep.parse_args`` resolve."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
import sys
from pathlib import Path
from typing import Any

import pytest

import train

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "agents" / "README.md", ROOT / "docs" / "ZOO_AND_SWEEPS.md"]
#: "`--flag` words (default X)" in the docs; X may name PPO and SAC values.
DOC_DEFAULT = re.compile(r"`(--[a-z][a-z-]*)`[^`()\n]*(?:\n[^`()\n]*)?\(default ([^)]*)\)")
NUMBER = re.compile(r"\d[\d ]*(?:\.\d+)?(?:e\d+)?")


def _number(text: str) -> float:
    return float(text.replace(" ", ""))


def code_defaults(tmp_path: Path) -> dict[str, dict[str, Any]]:
    """``{flag: {"ppo": value, "sac": value, "": value}}`` of every train.py option, as a new run resolves it
    with ``--algo ppo``, ``--algo sac`` and without ``--algo`` (``python train.py``)."""
    out: dict[str, dict[str, Any]] = {}
    for algo in ("ppo", "sac", ""):
        p = train.plan(train.parse_args([*(["--algo", algo] if algo else []), "--out", str(tmp_path / (algo or "x"))]))
        values = dict(p.settings)
        for f in dataclasses.fields(train.Args):
            if f.default is not None and f.default is not dataclasses.MISSING:
                values.setdefault(f.name, f.default)
        for name, value in values.items():
            out.setdefault("--" + name.replace("_", "-"), {})[algo] = value
    return out


def documented(text: str) -> list[tuple[str, str]]:
    return [(m.group(1), " ".join(m.group(2).split())) for m in DOC_DEFAULT.finditer(text)]


PER_ALGO = re.compile(r"(\d[\d ]*(?:\.\d+)?) (?:for )?\(?(PPO|SAC)\)?")


def _check(flag: str, doc: str, code: dict[str, Any], where: str) -> None:
    """``doc`` ("1 000 000 for PPO, 300 000 for SAC", "2", "`itae`") states ``code``'s values."""
    per_algo = {algo.lower(): _number(v) for v, algo in PER_ALGO.findall(doc)}
    if per_algo:
        assert per_algo == {k: float(v) for k, v in code.items() if k}, (where, flag, doc, code)
        return
    value = code[""]  # one value: what python train.py (no --algo) uses
    word = doc.split(";")[0].split(",")[0].strip().strip("`")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        found = NUMBER.search(word)
        assert found is not None and _number(found.group()) == float(value), (where, flag, doc, value)
    elif value is not None:  # None: a default made of other values (<out>/tb), stated in words
        words = {"": "none", False: "off", True: "on"}
        assert word == words.get(value, str(value)), (where, flag, doc, value)


def test_the_docs_state_the_code_defaults(tmp_path: Path) -> None:
    """Reproduction: agents/README.md said checkpoints every 20 000 steps, the code 1 000 000 / 300 000."""
    code = code_defaults(tmp_path)
    seen = []
    for path in DOCS:
        for flag, doc in documented(path.read_text()):
            if flag in code:
                _check(flag, doc, code[flag], path.name)
                seen.append(flag)
    assert {"--checkpoint-freq", "--keep-checkpoints"} <= set(seen), seen


def _field_docs() -> dict[str, str]:
    tree = ast.parse(inspect.getsource(train.Args))
    body = tree.body[0].body  # type: ignore[attr-defined]
    return {
        "--" + node.target.id.replace("_", "-"): " ".join(nxt.value.value.split())
        for node, nxt in zip(body, body[1:], strict=False)
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
    }


def _scalar(text: str) -> float | str:
    """A default as stated: a number, or a word (an env id)."""
    try:
        return float(text)
    except ValueError:
        return text


HELP_DEFAULT = re.compile(r"default (\S+?) \(PPO\), (\S+?) \(SAC\)|default (\S+?)(?=[;,)]|$| )")


def test_help_states_the_code_defaults(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Each option's --help text (its Args docstring) names the default the code uses, and --help shows it."""
    code = code_defaults(tmp_path)
    with pytest.raises(SystemExit):
        train.parse_args(["--help"])
    shown = " ".join(re.sub(r"[│╭╮╰╯─]", " ", capsys.readouterr().out).split())
    checked = []
    for flag, text in _field_docs().items():
        m = HELP_DEFAULT.search(text)
        if m is None or flag not in code or flag == "--out":
            continue
        if m.group(1):
            assert {"ppo": _scalar(m.group(1)), "sac": _scalar(m.group(2))} == {
                k: _scalar(str(v)) for k, v in code[flag].items() if k
            }, (flag, text)
            phrase = m.group(0)
        else:
            _check(flag, m.group(3), code[flag], "train.Args")
            phrase = m.group(0)
        assert phrase in shown, (flag, phrase)
        checked.append(flag)
    expected = {"--timesteps", "--seed", "--n-envs", "--eval-freq", "--n-eval-episodes", "--checkpoint-freq",
                "--keep-checkpoints", "--env-id", "--residual-scale", "--algo"}  # fmt: skip
    assert expected <= set(checked), sorted(expected - set(checked))


def test_the_sweep_docs_state_its_defaults_and_folders() -> None:
    sys.path.insert(0, str(ROOT))
    import sweep

    ns = sweep.parse_args([])
    text = " ".join((ROOT / "docs" / "ZOO_AND_SWEEPS.md").read_text().split())
    assert Path(ns.storage_path) == ROOT / "runs" / "sweeps"
    assert "(`<storage-path>/<name>`, default `runs/sweeps/<name>`)" in text
    assert f"best `--metric` (default `{ns.metric}`)" in text
    assert "in `<trial folder>/agent` and its TensorBoard logs in `<trial folder>/tb`" in text
    args = sweep.trial_args({}, Path("/trial"))
    assert (args.out, args.tb_dir) == ("/trial/agent", "/trial/tb")
    assert "`<storage-path>/<name>/results.csv` and `results.md`" in text
