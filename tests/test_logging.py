"""Diagnostics go through ``logging`` (module loggers under ``taichi_sph``), which a command sends
to stderr; library code prints only where printing is its job; ``--quiet`` leaves the summary."""
import ast
import logging
from pathlib import Path

import pytest

from taichi_sph import logs

PACKAGE = Path(__file__).resolve().parents[1] / "taichi_sph"
TINY = ["--set", "numerics.dx=0.04", "--set", "time.t_end=0.05", "--set", "output.frame_interval=0.025"]

#: Where library code prints, and why: (module, function or "*").
PRINTS = {
    ("run.progress", "*"): "the progress line on stderr is what the class draws",
    ("run.loop", "_on_signal"): "a solver source (solver_digest): the note that a signal stops the run",
    ("workflows.validation.command", "configurations"): "validate --configurations: its errors and report line",
    ("runs.executor", "run_job"): "a sweep worker writes its case's log file through stdout",
    ("runs.sweep", "sweep"): "the sweep's summary table, to the stream it is given",
    ("runs.sweep", "_announce"): "the sweep's plan, to the stream it is given",
}


def _calls(tree):
    """(the enclosing function's name, call node) for every call in ``tree``."""
    def walk(node, fn):
        for ch in ast.iter_child_nodes(node):
            inner = ch.name if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)) else fn
            if isinstance(ch, ast.Call):
                yield fn, ch
            yield from walk(ch, inner)
    yield from walk(tree, "")


def test_library_code_prints_only_where_that_is_its_job():
    wrong = []
    for f in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(f.relative_to(PACKAGE).with_suffix("").parts)
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for fn, call in _calls(tree):
            if not (isinstance(call.func, ast.Name) and call.func.id == "print"):
                continue
            if fn == "main" or (module, fn) in PRINTS or (module, "*") in PRINTS:
                continue                                    # a command's own output
            wrong.append(f"{module}:{call.lineno} print() in {fn or 'the module'}")
        for node in ast.walk(tree):                         # log=print defaults: a note to stdout
            if isinstance(node, ast.arguments):
                for d in node.defaults + [d for d in node.kw_defaults if d is not None]:
                    if isinstance(d, ast.Name) and d.id == "print":
                        wrong.append(f"{module}:{d.lineno} a default of print")
    assert not wrong, "\n".join(wrong)


def test_configure_sends_info_to_stderr_and_quiet_keeps_warnings(capsys):
    log = logging.getLogger("taichi_sph.some.module")
    logs.configure()
    log.info("a note")
    log.warning("a warning")
    out = capsys.readouterr()
    assert out.out == "" and out.err == "a note\na warning\n"
    logs.configure(quiet=True)
    log.info("a note")
    log.warning("a warning")
    assert capsys.readouterr().err == "a warning\n"
    logs.configure()
    assert sum(isinstance(h, logs._Stderr) for h in logging.getLogger("taichi_sph").handlers) == 1


@pytest.mark.slow
def test_simulate_quiet_keeps_the_summary_only(ti_cpu, configs_dir, tmp_path, capsys):
    """A resumed run, loud and with --quiet: the progress and the note that the run resumes (info)
    are shown, and left out with --quiet; the summary line is printed either way."""
    from taichi_sph import simulate
    from taichi_sph.run import run
    from taichi_sph.scene.config import load_scene
    scene = str(configs_dir / "hydrostatic.toml")
    for flags, shown in (([], True), (["--quiet"], False)):
        out = tmp_path / f"resumed{len(flags)}"
        s = load_scene(scene, TINY[1::2])
        run(s, out, stop_after_steps=10, progress=False, log=lambda *a: None)
        capsys.readouterr()
        assert simulate.main([scene, "--out", str(out), "--resume"] + flags + TINY) == 0
        got = capsys.readouterr()
        assert "hydrostatic: finished" in got.out
        assert ("resuming hydrostatic at step" in got.err) is shown and ("step " in got.err) is shown, got.err
        if not shown:
            assert got.err == ""


def test_simulate_quiet_in_a_fresh_process_prints_no_taichi_banner(configs_dir, tmp_path):
    """From the command line --quiet leaves stdout to the summary: neither Taichi's version banner
    (printed when it is first imported) nor its 'Starting on arch' line."""
    import subprocess
    import sys
    res = subprocess.run([sys.executable, "-m", "taichi_sph.simulate", str(configs_dir / "hydrostatic.toml"),
                          "--out", str(tmp_path / "q"), "--quiet"] + TINY, capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert res.returncode == 0, res.stderr
    assert "[Taichi]" not in res.stdout + res.stderr, res.stdout
    assert res.stdout.startswith("hydrostatic: finished") and res.stderr == ""
