"""The documentation speaks of the project alone and agrees with the code.

- No file of the repository (Markdown, Python, C, shell) points outside it: no ``../shared`` or
  ``../seed`` path, no document or script that the repository does not contain.
- Every relative link of every Markdown file resolves to a file or folder of the repository, every
  `#anchor` to a heading of its page, every `page.md, "Title"` to a section of that page, and every
  repository file a page names (tests/..., benchmarks/..., gearte_physics/...) exists.
- Every grid file a page shows is a valid grid (with the scenario count it states).
- Defaults stated in the CLIs' help texts and in docs/*.md equal the argparse defaults; the
  experiments table of docs/classifier.md and its ``--quick`` sentence equal ``classifier.experiments``.
- Every gear-cosim / gear-classify / gearte-demo command a page shows (code blocks and code spans)
  names subcommands and options that exist, and literal values among their choices.
- Facts the pages quote from the code: every dataset channel (docs/dataset.md), every signal and
  experiment (docs/classifier.md), the grid table's defaults and ranges (docs/batch.md), the import
  spec's keys and ranges (docs/measured.md), the default housing modes (docs/physics.md), GearPair's
  value-reference range in quoted messages; every fully qualified code name a page quotes
  (`cosim.batch.run_batch`) exists.
- No page tells its own history (where its text moved from, issue numbers).
- docs/architecture.md and the README list the import chain tests/test_install.py tests.
"""

import argparse
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SUFFIXES = (".md", ".py", ".c", ".sh")
SKIP_DIRS = {".venv", "build", "dist", ".git", "__pycache__", ".pytest_cache"}
#: Paths that leave the repository (built from parts so that this file does not name them itself).
OUTSIDE = ("../" + "shared", "../" + "seed")
#: Documents and scripts that exist only outside the repository; naming one sends a reader nowhere.
ABSENT = tuple(n + s for n, s in [("names", ".md"), ("rig-realism", ".md"), ("diagnosability", ".md"),
                                  ("fmi-notes", ".md"), ("heap_abort", ".sh"), ("fmi_cases", ".py"),
                                  ("fmi_misuse", ".py"), ("fmi_step_sizes", ".py"), ("fmi_params", ".py")])


def repo_files() -> list[Path]:
    """The repository's files: git's tracked files in a checkout, else every file (an sdist)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
        files = [ROOT / p for p in out.decode().split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in ROOT.rglob("*") if p.is_file()]
    return [p for p in files if p.is_file() and not SKIP_DIRS & set(p.relative_to(ROOT).parts[:-1])
            and not any(part.endswith(".egg-info") for part in p.relative_to(ROOT).parts)]


FILES = repo_files()
TEXT_FILES = [p for p in FILES if p.suffix in SUFFIXES and p.resolve() != Path(__file__).resolve()]
MARKDOWN = [p for p in FILES if p.suffix == ".md"]


def test_the_file_list_is_the_repository():
    names = {p.relative_to(ROOT).as_posix() for p in FILES}
    assert {"README.md", "docs/physics.md", "tests/conftest.py"} <= names
    assert len(TEXT_FILES) > 100


def test_no_reference_outside_the_repository():
    present = {p.name for p in FILES}
    needles = [re.escape(n) for n in OUTSIDE]
    needles += [r"(?<![\w-])" + re.escape(n) + r"(?!\w)" for n in ABSENT if n not in present]
    pattern = re.compile("|".join(needles))
    problems = []
    for p in TEXT_FILES:
        text = p.read_text(encoding="utf-8", errors="replace")
        for lineno, line in enumerate(text.splitlines(), 1):
            for m in pattern.finditer(line):
                problems.append(f"{p.relative_to(ROOT)}:{lineno}: {m.group(0)}")
    assert not problems, "references to files users do not have:\n" + "\n".join(problems)


LINK = re.compile(r"(?<!\!)\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)|!\[[^\]]*\]\(([^)\s]+)\)")


def relative_links(md: Path):
    text = md.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)            # code blocks are not links,
    text = re.sub(r"^(?: {4}|\t).*$", "", text, flags=re.M)       # nor indented code,
    text = re.sub(r"`[^`\n]*`", "", text)                         # nor code spans
    for m in LINK.finditer(text):
        target = m.group(1) or m.group(2)
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue                                                # URL, mail, in-page anchor
        yield target.split("#", 1)[0]


def test_every_relative_markdown_link_resolves():
    assert any(list(relative_links(md)) for md in MARKDOWN)        # the check sees links at all
    broken = [f"{md.relative_to(ROOT)}: {t}" for md in MARKDOWN for t in relative_links(md)
              if not (md.parent / t).exists()]
    assert not broken, "links to files that do not exist:\n" + "\n".join(broken)


# --------------------------------------------------------------------------- defaults


def _parsers() -> dict[str, argparse.ArgumentParser]:
    from classifier import cli as classify_cli
    from cosim import cli as cosim_cli
    from gearte_demo import cli as demo_cli

    out = {}

    def walk(p, name):
        out[name] = p
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sub, sp in a.choices.items():
                    walk(sp, f"{name} {sub}")

    walk(cosim_cli.build_parser(), "gear-cosim")
    walk(classify_cli.build_parser(), "gear-classify")
    walk(demo_cli.build_parser(), "gearte-demo")
    return out


def _options():
    """(command, option, argparse default, help) of every option that takes a value."""
    for name, p in _parsers().items():
        for a in p._actions:
            if a.option_strings and a.nargs != 0 and not isinstance(a, argparse._SubParsersAction):
                yield name, a.option_strings[-1], a.default, a.help or ""


def _same(stated: str, default) -> bool | None:
    """Does the stated default equal the argparse one? None when the text is no value to compare."""
    if default is None:
        return True if stated.lower() in ("none",) else None
    if isinstance(default, bool) or isinstance(default, (list, tuple)):
        return None
    if isinstance(default, (int, float)):
        try:
            return float(stated) == float(default)
        except ValueError:
            return None
    return stated == str(default)


STATED_IN_HELP = re.compile(r"\(default:? ([^\s,;:)]+)|\(([^\s,;:()]+)\)$|\(([^\s,;:()]+), ")


def test_help_texts_state_the_argparse_defaults():
    checked, wrong = 0, []
    for cmd, opt, default, text in _options():
        for m in STATED_IN_HELP.finditer(text.strip()):
            stated = next(g for g in m.groups() if g)
            same = _same(stated, default)
            if same is None:
                continue
            checked += 1
            if not same:
                wrong.append(f"{cmd} {opt}: help says {stated!r}, default is {default!r}")
    assert checked >= 20
    assert not wrong, "\n".join(wrong)


DOC_DEFAULT = re.compile(r"`(--[a-z][a-z0-9-]*)(?: ([^`\s]+))?` \((?:default:? )?([^\s,;:()]+)\)")


#: The command a page documents (an option stated there is that command's); other pages: every command.
DOC_COMMAND = {"classifier.md": "gear-classify", "demo.md": ("gearte-demo", "gear-cosim demo"),
               "batch.md": "gear-cosim batch", "batches.md": "gear-cosim batch",
               "rig.md": "gear-cosim simulate", "stiffness.md": "gear-cosim stiffness"}


def test_docs_state_the_argparse_defaults():
    """A doc that writes `--option` (VALUE) or `--option VALUE` (default) states that option's
    default; every command the page documents that has the option must agree."""
    by_option: dict[str, list[tuple[str, object]]] = {}
    for cmd, opt, default, _ in _options():
        by_option.setdefault(opt, []).append((cmd, default))
    checked, wrong = 0, []
    for md in sorted(ROOT.glob("docs/*.md")) + [ROOT / "README.md"]:
        for m in DOC_DEFAULT.finditer(md.read_text(encoding="utf-8")):
            opt, value, stated = m.groups()
            if stated == "default":                   # `--option VALUE` (default)
                stated = value
            if stated is None:
                continue
            if opt not in by_option:
                continue
            for cmd, default in by_option[opt]:
                if not cmd.startswith(DOC_COMMAND.get(md.name, "")):
                    continue
                same = _same(stated, default)
                if same is None:
                    continue
                checked += 1
                if not same:
                    wrong.append(f"{md.relative_to(ROOT)}: {opt} stated {stated!r}, {cmd} default {default!r}")
    assert checked >= 2
    assert not wrong, "\n".join(wrong)


def test_classifier_doc_experiments_table_matches_the_experiments():
    from classifier.experiments import EXPERIMENTS, QUICK, get_experiment

    text = (ROOT / "docs" / "classifier.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `([a-z0-9-]+)` \| ([^|]*) \|", text, flags=re.M)
    assert len(rows) >= 4
    for name, data in rows:
        seconds = float(re.findall(r"([0-9.]+) s\b", data)[-1])
        assert seconds == EXPERIMENTS[name].grid["duration_s"], (name, data)
    m = re.search(r"`--quick` versions \(short recordings, (\d+) windows per class, (\d+) epochs at lr "
                  r"([0-9.e-]+), one seed\)", text)
    assert m, "docs/classifier.md no longer states the --quick settings"
    for name in QUICK:
        q = get_experiment(name, quick=True)
        assert (q.windows_per_class, q.epochs, q.lr, q.repeats) == (int(m[1]), int(m[2]), float(m[3]), 1), name


@pytest.mark.parametrize("needle", ["(default 10)", "(default 600)"])
def test_the_stated_default_check_can_fail(needle):
    """The help-text check compares values, not just patterns: a wrong stated default is caught."""
    m = STATED_IN_HELP.search(f"some option {needle}")
    assert _same(next(g for g in m.groups() if g), 11.0) is False


def test_help_texts_point_to_documentation_a_wheel_user_can_reach():
    """A wheel carries no docs/ folder: every documentation page a --help text names is an address
    (cosim.DOCS_URL, the same as pyproject.toml's Project-URL "Documentation") of a page that exists."""
    from cosim import DOCS_URL
    from cosim._toml import tomllib

    urls = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["urls"]
    assert urls["Documentation"] == DOCS_URL
    pages = 0
    for name, p in _parsers().items():
        text = p.format_help().replace("\n", " ")
        text = re.sub(r"\s+", " ", text)
        for m in re.finditer(r"([\w:/.-]*)docs/([\w.-]+\.md)", text):
            assert m.group(1).startswith(DOCS_URL.removesuffix("docs")), f"{name}: {m.group(0)}"
            assert (ROOT / "docs" / m.group(2)).is_file(), f"{name}: {m.group(0)}"
            pages += 1
    assert pages >= 5


# --------------------------------------------------------------------------- commands a page shows

PROGRAMS = ("gear-cosim", "gear-classify", "gearte-demo")
#: a command of ours in a line: the program name, then its arguments up to the end of the command
COMMAND = re.compile(r"(?<![\w/.-])(gear-cosim|gear-classify|gearte-demo)(?=\s|$)([^`|;&]*)")
PAGES = sorted(ROOT.glob("docs/*.md")) + [ROOT / "README.md"]


def doc_commands(text: str) -> list[str]:
    """Every gear-cosim / gear-classify / gearte-demo command a page shows: in its code blocks (lines
    joined at a trailing backslash, shell comments dropped) and in its code spans."""
    out = []
    for block in re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S):
        for line in re.sub(r"\\\n\s*", " ", block).splitlines():
            out += [(m.group(1) + m.group(2)).split(" #")[0] for m in COMMAND.finditer(line)]
    prose = re.sub(r"```.*?```", "", text, flags=re.S)
    for span in re.findall(r"`([^`]+)`", prose):
        out += [m.group(1) + m.group(2) for m in COMMAND.finditer(re.sub(r"\s+", " ", span))]
    return out


def command_problem(cmd: str, parsers: dict[str, argparse.ArgumentParser]) -> str | None:
    """Why `cmd` is not a command our CLIs take (None if it is): an unknown subcommand or option, or a
    literal value outside an option's choices. Placeholders (DIR, N, `{a,b}`, `a|b`) and the brackets
    of a synopsis (`[--workers N]`) are accepted as they are; a line the command prints
    (`gear-cosim build-fmu: error: ...`) is no command."""
    import shlex

    try:
        toks = shlex.split(cmd.replace("[", " ").replace("]", " "), comments=True)
    except ValueError as e:
        return f"cannot be split into words: {e}"
    if len(toks) > 1 and toks[1].endswith(":"):
        return None
    name, positional = toks[0], 0
    i = 1
    while i < len(toks):
        t, p = toks[i], parsers[name]
        if t.startswith("-") and len(t) > 1:
            opt = t.split("=", 1)[0]
            acts = [a for a in p._actions if opt in a.option_strings]
            if not acts:
                return f"{name} has no option {opt}"
            if acts[0].nargs != 0:
                value = t.split("=", 1)[1] if "=" in t else (toks[i + 1] if i + 1 < len(toks) else None)
                choices = acts[0].choices                     # or the {a,b} of a metavar checked later
                if not choices and re.fullmatch(r"\{[\w,-]+\}", acts[0].metavar or ""):
                    choices = acts[0].metavar[1:-1].split(",")
                if (choices and value is not None and not re.search(r"[A-Z|{]", value)
                        and value not in choices):
                    return f"{name} {opt}: {value!r} is not one of {sorted(choices)}"
                i += "=" not in t
        else:
            subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
            if subs:
                if "/" in t and i == len(toks) - 1 and all(s in subs[0].choices for s in t.split("/")):
                    break                                   # `gear-classify train/evaluate/predict`
                if t not in subs[0].choices:
                    return f"{name} has no subcommand {t!r} ({', '.join(sorted(subs[0].choices))})"
                name = f"{name} {t}"
            else:
                choices = [a.choices for a in p._actions if not a.option_strings and a.choices]
                if choices and positional == 0 and not t.isupper() and t not in choices[0]:
                    return f"{name}: {t!r} is not one of {sorted(choices[0])}"
                positional += 1
        i += 1
    return None


def test_every_command_a_page_shows_exists_with_those_options():
    parsers = _parsers()
    seen, wrong = 0, []
    for md in PAGES:
        for cmd in doc_commands(md.read_text(encoding="utf-8")):
            seen += 1
            why = command_problem(cmd, parsers)
            if why:
                wrong.append(f"{md.relative_to(ROOT)}: `{cmd.strip()}`: {why}")
    assert seen >= 80, seen                                  # the extraction sees the pages' commands
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("text, why", [
    ("```bash\ngear-cosim simulate --speed 600 --out run.csv\n```", "no option --speed"),
    ("run `gear-cosim simulate --fmu-build python --out x.csv`", "'python' is not one of"),
    ("```\ngear-classify monitor compare --data D \\\n    --out X\n```", "no subcommand 'compare'"),
    ("`gear-classify experiment table8 --quick`", "'table8' is not one of"),
    ("```\ngear-cosim batch --grid g.toml --out D [--worker N]\n```", "no option --worker"),
    ("`gear-classify experiment table6 --quic`", "no option --quic"),       # an abbreviation: refused by the CLI
])
def test_the_command_check_can_fail(text, why):
    """Each kind of wrong command is caught: an unknown option (also inside a synopsis' brackets and
    after a line continuation), a value outside the choices, an unknown subcommand or experiment."""
    cmds = doc_commands(text)
    assert len(cmds) == 1
    assert why in (command_problem(cmds[0], _parsers()) or ""), cmds


def test_the_command_check_reads_messages_and_placeholders_as_such():
    parsers = _parsers()
    for ok in ("gear-cosim build-fmu: error: No space left on device (DIR/GearPair.fmu)",
               "gear-classify train/evaluate/predict/experiment",
               "gear-classify monitor check --baseline B --data D --out O [--scale own|pooled]",
               "gear-cosim batch --grid g.toml --out D [--fmu-build {native,pythonfmu}]",
               "gear-classify experiment NAME --quick"):
        assert command_problem(ok, parsers) is None, ok


def test_every_command_the_makefile_runs_exists_with_those_options():
    """The Makefile's targets run our commands as a user would (``$(VENV)/bin/gearte-demo``): each is held
    to the same check as the pages' commands, so none relies on an option abbreviation, which the
    CLIs refuse."""
    parsers = _parsers()
    lines = (ROOT / "Makefile").read_text(encoding="utf-8").replace("$(VENV)/bin/", "").splitlines()
    cmds = [m.group(1) + m.group(2) for ln in lines if ln.startswith("\t") for m in COMMAND.finditer(ln)]
    assert cmds, "the Makefile runs none of our commands any more: this check sees nothing"
    wrong = [f"Makefile: `{c.strip()}`: {command_problem(c, parsers)}" for c in cmds if command_problem(c, parsers)]
    assert not wrong, "\n".join(wrong)


# --------------------------------------------------------------------------- facts quoted from the code


def _backticked(text: str) -> set[str]:
    return set(re.findall(r"`([^`\s]+)`", text))


def test_the_dataset_page_names_every_channel_a_file_may_hold():
    from cosim import dataset as ds

    named = _backticked((ROOT / "docs" / "dataset.md").read_text(encoding="utf-8"))
    missing = sorted(set(ds.UNITS) - named)
    assert not missing, f"docs/dataset.md does not name the channels {missing}"


def test_the_classifier_page_names_every_signal_and_experiment():
    from classifier.experiments import EXPERIMENTS
    from classifier.signals import SIGNALS

    named = _backticked((ROOT / "docs" / "classifier.md").read_text(encoding="utf-8"))
    missing = sorted((set(SIGNALS) | set(EXPERIMENTS)) - named)
    assert not missing, f"docs/classifier.md does not name {missing}"


_SUPERSCRIPT = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹", "0123456789")


def _number(text: str) -> float | None:
    """A bound as the grid table writes it: 6000, 1e-6, 2³² (a power of two)."""
    text = text.strip()
    m = re.fullmatch(r"2([⁰¹²³⁴⁵⁶⁷⁸⁹]+)", text)
    if m:
        return float(2 ** int(m.group(1).translate(_SUPERSCRIPT)))
    try:
        return float(text)
    except ValueError:
        return None


def _grid_rows() -> dict[str, tuple[str, str]]:
    """docs/batch.md's grid table: key -> (allowed, default), `[options] k` as `options.k`."""
    text = (ROOT / "docs" / "batch.md").read_text(encoding="utf-8")
    rows = {}
    for key, allowed, default in re.findall(r"^\| `(?:\[options\] )?([\w\[\]]+)` \| [^|]* \| (.*?) \| ([^|]*) \|$",
                                            text.replace("\\|", "¦"), flags=re.M):
        opt = re.search(rf"^\| `\[options\] {re.escape(key)}`", text, flags=re.M)
        rows[("options." if opt else "") + key] = (allowed, default.strip())
    return rows


def test_the_grid_table_states_the_grid_defaults_and_ranges():
    """Every default and numeric range of docs/batch.md's grid table is the one cosim.batch applies
    (GRID_DEFAULTS, OPTION_DEFAULTS, DEFAULT_FMU_BUILD; cosim.limits.LIMITS, INTEGER_LIMITS)."""
    from cosim import batch, limits
    from cosim._toml import tomllib
    from cosim.fmus import DEFAULT_FMU_BUILD

    rows = _grid_rows()
    defaults = {**batch.GRID_DEFAULTS, **{f"options.{k}": v for k, v in batch.OPTION_DEFAULTS.items()},
                "fmu_build": DEFAULT_FMU_BUILD}
    checked, wrong = 0, []
    for key, value in defaults.items():
        assert key in rows, f"docs/batch.md's grid table has no row for {key}"
        m = re.match(r"`([^`]+)`", rows[key][1])
        assert m, f"{key}: no default stated ({rows[key][1]!r})"
        stated = tomllib.loads(f"v = {m.group(1)}")["v"]
        checked += 1
        if stated != value:
            wrong.append(f"{key}: the table says {stated!r}, the default is {value!r}")
    bounds = {k: (lo, hi, lo_in, hi_in) for k, (lo, hi, lo_in, hi_in, _) in limits.LIMITS.items()}
    bounds.update({k: (lo, hi, True, True) for k, (lo, hi) in batch.INTEGER_LIMITS.items()})
    for key, (lo, hi, lo_in, hi_in) in bounds.items():
        key = f"options.{key}" if key in batch.OPTION_KEYS else key
        m = re.match(r"([\[(])([^,\]]+), ([^\])]+)([\])])", rows[key][0])
        stated = m and (_number(m.group(2)), _number(m.group(3)))
        if not stated or None in stated:
            continue                                          # a bound in words (the preset's path)
        s_lo, s_hi = stated
        if m.group(4) == ")" and isinstance(hi, int):          # [0, 2³¹): integers below 2³¹
            s_hi, s_hi_in = s_hi - 1, True
        else:
            s_hi_in = m.group(4) == "]"
        checked += 1
        if (s_lo, s_hi, m.group(1) == "[", s_hi_in) != (lo, hi, lo_in, hi_in):
            wrong.append(f"{key}: the table says {m.group(0)}, cosim.batch allows "
                         f"{'[' if lo_in else '('}{lo:g}, {hi:g}{']' if hi_in else ')'}")
    assert checked >= 25, checked
    assert not wrong, "\n".join(wrong)


def test_quoted_value_reference_ranges_are_gearpairs():
    """A message quoted with GearPair's value references (`valid: 0..N`) has the N of the variable
    table of docs/fmu.md (which tests/test_fmu_gearpair.py holds to the built FMU), whose rows are the
    non-local variables; the FMU has one local variable more, `physics_package` (named on that page)."""
    fmu_page = (ROOT / "docs" / "fmu.md").read_text(encoding="utf-8")
    table = fmu_page[fmu_page.index("<!-- GearPair variables"):fmu_page.index("<!-- end of generated")]
    assert "`physics_package`" in fmu_page and "`physics_package`" not in table
    n_vars = len(re.findall(r"^\| `\w+` \|", table, flags=re.M)) + 1
    assert n_vars > 50
    quoted = [(md.name, int(n)) for md in PAGES for n in
              re.findall(r"of GearPair has it \(valid: 0\.\.(\d+)\)", md.read_text(encoding="utf-8"))]
    assert quoted, "no page quotes the value-reference message any more: drop this test"
    assert all(n == n_vars - 1 for _, n in quoted), (quoted, n_vars)


HISTORY = re.compile(r"Moved from the README|\bissues? #?\d+\b|\bissue-\d+\b", re.I)


def test_no_page_tells_its_own_history():
    """A page states what the project is now: no notes on where its text came from, no issue numbers;
    nor do the docstrings and comments of the packages a user reads with help() (cosim, classifier,
    gearte_demo, gearte), of the FMUs' sources (fmu_src: Python and C) and of the benchmarks."""
    sources = [p for p in FILES if p.suffix in (".py", ".c", ".h") and p.relative_to(ROOT).parts[0] in
               ("cosim", "classifier", "gearte_demo", "gearte", "fmu_src", "benchmarks")]
    assert len(sources) > 40
    found = [f"{p.relative_to(ROOT)}: {m.group(0)}" for p in PAGES + sources
             for m in HISTORY.finditer(p.read_text(encoding="utf-8"))]
    assert not found, "\n".join(found)
    assert HISTORY.search("the specimen parameters (issue 8)") and HISTORY.search("the issue-8 GearPair")


#: the import packages whose names a page may quote in full (`cosim.ssp.RIG_RESIDUAL_DRAG_NM`)
PACKAGES = ("gearte_physics", "gearte_fmi", "gearte_build", "gearte_export", "gearte_native", "cosim",
            "classifier", "gearte_demo")
#: last parts that make a dotted word a file name (`classifier.json`), not a Python name
FILE_SUFFIXES = {"json", "md", "py", "toml", "csv", "png", "npz", "txt", "so", "dll", "c", "h", "fmu",
                 "ssp", "sh", "exe", "patch"}
QUALIFIED = re.compile(r"(?<![\w./-])((?:%s)(?:\.\w+)+)" % "|".join(PACKAGES))


def unresolved_name(name: str) -> str | None:
    """Why the dotted `name` (package.module.attribute...) is no object of the code (None if it is)."""
    import importlib

    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for attr in parts[k:]:
            if not hasattr(obj, attr):
                return f"{'.'.join(parts[:k])} has no {'.'.join(parts[k:])}"
            obj = getattr(obj, attr)
        return None
    return "no such module"


def test_every_qualified_name_a_page_quotes_exists():
    """A page that names `cosim.batch.run_batch` or `gearte_physics.faults.FAULT_CLASS_FORMS` names a
    module, function, class or constant the code has (a rename leaves no page pointing at nothing)."""
    seen, wrong = 0, []
    for md in PAGES:
        text = md.read_text(encoding="utf-8")
        prose = re.sub(r"```.*?```", "", text, flags=re.S)
        spans = re.findall(r"`([^`]+)`", prose) + re.findall(r"```.*?```", text, flags=re.S)
        for name in {m.group(1) for s in spans for m in QUALIFIED.finditer(s)}:
            if name.rsplit(".", 1)[-1] in FILE_SUFFIXES:
                continue
            seen += 1
            why = unresolved_name(name)
            if why:
                wrong.append(f"{md.relative_to(ROOT)}: `{name}`: {why}")
    assert seen >= 100, seen
    assert not wrong, "\n".join(wrong)


def test_the_name_check_can_fail():
    assert unresolved_name("cosim.batch.run_batch") is None
    assert "has no run_batches" in unresolved_name("cosim.batch.run_batches")
    assert unresolved_name("cosim.no_such_module.x") == "cosim has no no_such_module.x"


def _bound(text: str) -> float | None:
    """A bound as measured.md writes it: 1e-3, −1e6, 2³¹ − 1, −2⁵³."""
    text = text.strip().replace("−", "-").replace(" ", "")
    m = re.fullmatch(r"(-?)2([⁰¹²³⁴⁵⁶⁷⁸⁹]+)(-1)?", text)
    if m:
        return (-1 if m.group(1) else 1) * 2 ** int(m.group(2).translate(_SUPERSCRIPT)) - (1 if m.group(3) else 0)
    try:
        return float(text)
    except ValueError:
        return None


def test_the_import_page_states_the_spec_keys_ranges():
    """Every key of docs/measured.md's spec table is a key of the import spec, and every numeric range
    it states is the one cosim.measured checks (RIG_KEYS)."""
    from cosim import measured

    text = (ROOT / "docs" / "measured.md").read_text(encoding="utf-8")
    table = text[text.index("| key | unit | range | meaning |"):]
    table = table[:table.index("\n\n")]
    allowed = set(measured.RIG_KEYS) | set(measured.RECORDING_KEYS)
    checked, wrong = 0, []
    for keys, rng in re.findall(r"^\| ((?:`\w+`(?:, )?)+) \| [^|]* \| ([^|]*) \|", table, flags=re.M):
        m = re.search(r"(−?[\w.⁰¹²³⁴⁵⁶⁷⁸⁹-]+(?: − 1)?)–(−?[\w.⁰¹²³⁴⁵⁶⁷⁸⁹-]+(?: − 1)?)", rng)
        for key in re.findall(r"`(\w+)`", keys):
            if key not in allowed:
                wrong.append(f"{key}: not a key of the import spec")
                continue
            if m and key in measured.RIG_KEYS:
                checked += 1
                stated = (_bound(m.group(1)), _bound(m.group(2)))
                if stated != tuple(measured.RIG_KEYS[key][1]):
                    wrong.append(f"{key}: the page says {m.group(0)}, cosim.measured allows {measured.RIG_KEYS[key][1]}")
    assert checked >= 15, checked
    assert not wrong, "\n".join(wrong)


def test_the_housing_modes_table_is_the_default_modes():
    """docs/physics.md's table of the default housing modes is gearte_physics.housing.DEFAULT_MODES."""
    from gearte_physics.housing import DEFAULT_MODES

    text = (ROOT / "docs" / "physics.md").read_text(encoding="utf-8")
    table = text[text.index("| mode | f (Hz) | ζ | m_r (kg) |"):]
    table = table[:table.index("\n\n")]
    rows = re.findall(r"^\| [^|]+ \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([^|]+) \| ([\d.]+) \|$", table, flags=re.M)
    stated = [(float(f), float(z), float(m), tuple(float(s.replace("−", "-")) for s in seats.split(",")),
               float(psi)) for f, z, m, seats, psi in rows]
    actual = [(md.frequency_Hz, md.damping_ratio, md.modal_mass_kg, tuple(md.participation),
               md.sensor_participation) for md in DEFAULT_MODES]
    assert stated == actual


# --------------------------------------------------------------------------- sections a page points to


def github_slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _headings(md: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", md.read_text(encoding="utf-8"), flags=re.S)
    return [h.strip() for h in re.findall(r"^#{1,6} (.+)$", text, flags=re.M)]


def test_every_section_a_page_points_to_exists():
    """A link `page.md#anchor` (or `#anchor`) names a heading of that page, and a reference written
    `page.md, "Title"` or `page.md "Title"` names a heading or a bold paragraph title there."""
    wrong, anchors, titles = [], 0, 0
    for md in MARKDOWN:
        text = md.read_text(encoding="utf-8")
        prose = re.sub(r"`[^`\n]*`", "", re.sub(r"```.*?```", "", text, flags=re.S))
        for target in re.findall(r"\]\(([^)\s]*#[^)\s]+)\)", prose):
            if re.match(r"[a-z][a-z0-9+.-]*:", target):
                continue
            page, anchor = target.split("#", 1)
            page = md.parent / page if page else md
            anchors += 1
            if anchor not in {github_slug(h) for h in _headings(page)}:
                wrong.append(f"{md.relative_to(ROOT)}: {target}: no such heading")
        for name, title in re.findall(r"([\w/-]+\.md)\)?,? (?:§\d+, )?\"([^\"]+)\"", text):
            page = next((c for c in (md.parent / name, ROOT / name, ROOT / "docs" / Path(name).name)
                         if c.is_file()), None)
            if page is None:
                continue                                   # the link test reports a missing page
            titles += 1
            title = re.sub(r"\s+", " ", title).lower().rstrip(".")
            known = [re.sub(r"\s+", " ", h).lower() for h in _headings(page)]
            known += [re.sub(r"\s+", " ", b).lower() for b in
                      re.findall(r"\*\*([^*]+?)\*\*", page.read_text(encoding="utf-8"))]
            if not any(title in k for k in known):
                wrong.append(f"{md.relative_to(ROOT)}: {name}, \"{title}\": no such section")
    assert anchors >= 3 and titles >= 10, (anchors, titles)
    assert not wrong, "\n".join(wrong)


def test_the_section_check_can_fail():
    assert github_slug("The export library: why gearte ships its own build") == \
        "the-export-library-why-gearte-ships-its-own-build"
    assert github_slug("C/C++ hosts (ecos, the cosim CLI, your own)") == "cc-hosts-ecos-the-cosim-cli-your-own"
    assert "the-compiled-step-kernel" in {github_slug(h) for h in _headings(ROOT / "docs" / "dynamics.md")}
    assert "no-such-section" not in {github_slug(h) for h in _headings(ROOT / "docs" / "dynamics.md")}


#: folders of the repository a page names files under (the physics packages also without fmu_src/)
REPO_FOLDERS = ("tests/", "benchmarks/", "cosim/", "classifier/", "fmu_src/", "gearte_demo/", "reference/",
                "docs/", "gearte/", "gearte_physics/", "gearte_native/", "gearte_build/", "gearte_export/",
                "gearte_fmi/", "_kernel/")
REPO_PATH = re.compile(r"(?<![\w/.-])((?:%s)[\w./-]*\w)" % "|".join(map(re.escape, REPO_FOLDERS)))


def missing_repo_paths(text: str) -> list[str]:
    """The repository paths `text` names (tests/test_x.py, gearte_physics/housing.py, ...) that do not
    exist; a path with a placeholder (<Model>, *, {a,b}) is a pattern, not checked."""
    out = []
    for p in {m.group(1) for m in REPO_PATH.finditer(text)}:
        if any(c in p for c in "<>*{"):
            continue
        where = [ROOT / p, ROOT / "fmu_src" / p, ROOT / "fmu_src" / "gearte_physics" / p]
        if not any(w.exists() for w in where):
            out.append(p)
    return sorted(out)


def test_every_repository_file_a_page_names_exists():
    wrong = [f"{md.relative_to(ROOT)}: {p}" for md in PAGES
             for p in missing_repo_paths(md.read_text(encoding="utf-8"))]
    assert not wrong, "files the pages name that the repository does not have:\n" + "\n".join(wrong)
    assert missing_repo_paths("see `tests/test_no_such_file.py` and gearte_physics/housing.py") == \
        ["tests/test_no_such_file.py"]


def test_every_grid_a_page_shows_is_a_valid_grid():
    """The grid files the pages show (```toml blocks and `cat > grid.toml` here-documents; not the
    import spec) pass cosim.batch's validation, and a stated scenario count is the grid's."""
    from cosim.batch import expand_grid
    from cosim._toml import tomllib

    grids = 0
    for md in PAGES:
        text = md.read_text(encoding="utf-8")
        for block in (re.findall(r"```toml\n(.*?)```", text, flags=re.S)
                      + re.findall(r"cat > [\w.-]+\.toml <<'EOF'\n(.*?)EOF", text, flags=re.S)):
            obj = tomllib.loads(block)
            if "rig" in obj or "recording" in obj:
                continue                                       # an import spec (docs/measured.md)
            grids += 1
            scenarios = expand_grid(obj)
            stated = re.search(r"= (\d+) scenarios", block)
            assert stated is None or int(stated.group(1)) == len(scenarios), (md.name, stated.group(0))
    assert grids >= 3


def _import_chain() -> tuple[str, ...]:
    """tests/test_install.py's CHAIN (the import order it tests), read without importing that module."""
    import ast

    tree = ast.parse((ROOT / "tests" / "test_install.py").read_text(encoding="utf-8"))
    node = next(n for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "CHAIN")
    return tuple(ast.literal_eval(node.value))


def test_the_pages_state_the_tested_import_chain():
    """docs/architecture.md's package table and the README's import arrow list the packages of the
    chain tests/test_install.py holds the imports to, in its order."""
    chain = _import_chain()
    arch = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    table = tuple(re.findall(r"^\| `(\w+)` \| `[\w/]+/` \|", arch, flags=re.M))
    assert table == chain, table
    words = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight", 9: "nine", 10: "ten"}
    assert f"{words[len(chain)]} import packages" in arch
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    arrow = re.search(r"Imports go one way: ((?:`\w+`(?: →\s+)?)+)", readme)
    assert arrow and tuple(re.findall(r"`(\w+)`", arrow.group(1))) == chain
