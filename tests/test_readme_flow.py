"""The README's own flow, as a newcomer walks it: the commands of README.md's fenced ``bash`` and
``python`` blocks, read from the file (never copied here), run in order in an empty folder with a
fresh HOME and an empty cache, from the wheel installed into a fresh venv (`test_install.fresh_venv`:
the checkout is not on its path).

Only the block of ``make`` targets is left out: it works on a checkout, and CI runs ``make test``
itself. Each bash block runs as one ``bash -e -x`` script (the trace names the failing command); each
python block with the venv's python. Every command must exit 0, every file it is told to write
(``--out``, ``--csv``, ``--plot``, ``>``) must exist, and no block may print a traceback. What the
README says a command prints is checked here (`README_SAYS`), and nothing else it says is a number a
run printed.

``make wheel-flow WHEEL_PYTHON=python3.10`` runs this file against the wheel installed with its
dependencies into a fresh venv of that Python (GEARTE_FLOW_VENV, see `test_install.fresh_venv`).
"""

import json
import os
import re
import shlex
import subprocess
import time
from pathlib import Path

import pytest

from test_install import fresh_venv  # noqa: F401  (the module-scoped fixture: wheel + venv)

README = Path(__file__).resolve().parents[1] / "README.md"
FENCE = re.compile(r"^```(\w+)[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)
WRITES = ("--out", "--csv", "--plot")


def _train_accuracy_below_60(out: str) -> bool:
    """README: what `train` prints is an accuracy far below Table 6's 99-100 %, under 60 %."""
    m = re.search(r"^accuracy ([\d.]+) %", out, re.M)
    return m is not None and float(m.group(1)) < 60.0


#: (command of a README block, what the README says it prints, a check on that block's stdout + stderr)
README_SAYS = [
    ("gear-classify train", "an accuracy far below the 99-100 % of the paper's Table 6**, under 60 %",
     _train_accuracy_below_60),
    ("gear-classify train", "fewer when the recordings hold fewer (it says so",
     lambda out: re.search(r"gear-classify train: \d+ windows per class \(up to 500\): ", out) is not None),
    ("gear-cosim batch", "This grid is the one of the quick Table 6 run below (ten 3.1 s recordings)",
     lambda out: "10/10 done" in out),
]


def readme_blocks(text: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced ``bash``/``python`` block, in order, but the ``make`` block."""
    blocks = [(m.group(1), m.group(2)) for m in FENCE.finditer(text) if m.group(1) in ("bash", "python")]
    return [(lang, code) for lang, code in blocks
            if not (lang == "bash" and all(ln.split()[0] == "make" for ln in _commands(code)))]


def _commands(code: str) -> list[str]:
    """The command lines of a bash block (comments, blank lines and heredoc bodies left out)."""
    out, heredoc_end = [], None
    for line in code.splitlines():
        if heredoc_end is not None:
            if line.strip() == heredoc_end:
                heredoc_end = None
            continue
        stripped = line.split("#", 1)[0].strip()
        if not stripped:
            continue
        m = re.search(r"<<-?\s*['\"]?(\w+)['\"]?", stripped)
        if m:
            heredoc_end = m.group(1)
        out.append(stripped)
    return out


def written_paths(code: str) -> list[str]:
    """The files and folders a bash block's commands are told to write."""
    paths = []
    for cmd in _commands(code):
        words = shlex.split(cmd)
        for i, w in enumerate(words[:-1]):
            if w in WRITES or w == ">":
                paths.append(words[i + 1])
    return paths


def test_the_readme_blocks_are_found():
    """The parser sees the README's flow: the heredoc grid, batch, train, evaluate, predict, fmpy."""
    blocks = readme_blocks(README.read_text())
    text = "\n".join(code for _, code in blocks)
    assert any(lang == "python" for lang, _ in blocks)
    for word in ("cat > grid.toml <<'EOF'", "gear-cosim batch", "gear-classify train", "gear-classify evaluate",
                 "gear-classify predict", "gear-classify experiment", "gear-cosim build-fmu"):
        assert word in text, word
    assert "make demo" not in text
    heredoc = next(code for _, code in blocks if "<<'EOF'" in code)
    assert _commands(heredoc)[0].startswith("cat > grid.toml") and "fault = [" not in " ".join(_commands(heredoc))
    assert "predictions.csv" in written_paths("\n".join(code for lang, code in blocks if lang == "bash"))


def test_the_readme_flow_runs_from_the_wheel_in_an_empty_folder(fresh_venv, tmp_path):  # noqa: F811
    env_dir, _ = fresh_venv
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "GEARTE_FMU_DIR", "GEARTE_CACHE_DIR", "XDG_CACHE_HOME", "VIRTUAL_ENV")}
    env.update(HOME=str(home), PATH=f"{env_dir / 'bin'}{os.pathsep}{env['PATH']}", MPLBACKEND="Agg")
    t0, cpu0 = time.perf_counter(), os.times()
    timings = []
    printed = {}
    for k, (lang, code) in enumerate(readme_blocks(README.read_text())):
        cmd = ["bash", "-e", "-x", "-c", code] if lang == "bash" else [str(env_dir / "bin" / "python"), "-c", code]
        t = time.perf_counter()
        r = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
        timings.append((k, lang, round(time.perf_counter() - t, 1)))
        assert r.returncode == 0, f"README block {k} ({lang}) exit {r.returncode}:\n{code}\n" \
                                  f"--- stdout\n{r.stdout[-3000:]}\n--- stderr\n{r.stderr[-3000:]}"
        assert "Traceback" not in r.stdout + r.stderr, r.stderr[-3000:]
        printed[code] = r.stdout + r.stderr
        if lang == "bash":
            for p in written_paths(code):
                assert (work / p).exists(), f"README block {k}: {p} was not written"
    wall, cpu1 = time.perf_counter() - t0, os.times()
    cpu = (cpu1.children_user - cpu0.children_user) + (cpu1.children_system - cpu0.children_system)
    print(f"README flow: {wall:.0f} s wall, {cpu:.0f} s CPU; per block (index, language, wall s) {timings}")
    text = " ".join(README.read_text().split())
    for command, says, holds in README_SAYS:
        assert says in text, f"README no longer says {says!r}: update README_SAYS"
        out = next(o for code, o in printed.items() if command in code)
        assert holds(out), f"README says {command} prints {says!r}; it printed:\n{out[-3000:]}"
    # the FMUs were built on first use into the fresh HOME's cache (the default build's folder)
    from cosim import fmus

    sub = "fmu-native" if fmus.DEFAULT_FMU_BUILD == "native" else "fmu"
    assert list(home.glob(f".cache/gearte/{sub}/*/GearRig.ssp")), sorted(p.name for p in home.rglob("*"))[:20]


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file under `folder`, bytecode caches left out."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts}


def test_an_experiment_writes_under_the_working_directory_with_a_read_only_install(fresh_venv, tmp_path):  # noqa: F811
    """`gear-classify experiment` with no --out/--data-out: dataset and report under the folder it ran
    in, named relative to it; the install location (made read-only) is left as it was."""
    env_dir, _ = fresh_venv
    work = tmp_path / "work"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GEARTE_FMU_DIR", "VIRTUAL_ENV")}
    env["GEARTE_CACHE_DIR"] = str(tmp_path / "cache")
    site = Path(subprocess.run([str(env_dir / "bin" / "python"), "-c", "import classifier, pathlib; "
                                "print(pathlib.Path(classifier.__file__).parents[1])"], cwd=work, env=env,
                               capture_output=True, text=True, check=True).stdout.strip())
    assert site.is_relative_to(env_dir), site          # the installed copy, never the checkout
    packages = [site]      # the venv's own site-packages (its dependencies come through a .pth line)
    before = {p: _tree(p) for p in packages}
    modes = {q: q.stat().st_mode for p in packages for q in [p, *p.rglob("*")]}
    try:
        for p in modes:
            p.chmod(modes[p] & ~0o222)
        r = subprocess.run([str(env_dir / "bin" / "gear-classify"), "experiment", "table5", "--quick",
                            "--epochs", "1", "--scenario", "cosim.batch:synthetic_rig", "--workers", "1"],
                           cwd=work, env=env, capture_output=True, text=True)
    finally:
        for p, mode in modes.items():
            p.chmod(mode)
    assert r.returncode == 0, r.stderr[-3000:]
    assert {p: _tree(p) for p in packages} == before
    assert (work / "gearte-data" / "table5-quick" / "manifest.json").is_file()
    report = work / "gearte-reports" / "table5-quick"
    doc = json.loads((report / "results.json").read_text())
    assert doc["dataset"]["path"] == "gearte-data/table5-quick"
    assert "--out gearte-reports/table5-quick" in doc["command"]
    assert "`gearte-data/table5-quick`" in (report / "report.md").read_text()
    assert "wrote gearte-reports/table5-quick/report.md" in r.stdout
    assert str(site) not in r.stdout + (report / "report.md").read_text()
