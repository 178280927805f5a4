"""Output paths checked before any work starts: one clear line naming the option for a missing,
unwritable or non-folder place, or for a result folder that already holds something (a ValueError,
which the CLIs print as one line with exit status 2), and :func:`one_line` / :func:`run_command`,
how the CLIs print an error and choose their exit status."""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
from pathlib import Path
from typing import Callable, Iterable, Mapping

#: what a CLI says on Ctrl-C when its writes are atomic
INTERRUPTED_NOTHING_HALF_WRITTEN = "interrupted (Ctrl-C): nothing half-written was left"


def nearest_existing(path: Path) -> Path:
    """`path` itself if it exists, else its nearest existing parent (the folder a new path would go in)."""
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def refuse_empty_path(path: str | os.PathLike, option: str, error: type[ValueError] = ValueError) -> None:
    """Refuse an empty or blank `path` naming `option` (``Path("")`` is the current folder, one the user
    never named: ``--out "$UNSET"`` would write into it); `error` is the ValueError class raised."""
    if not str(os.fspath(path)).strip():
        raise error(f"{option} must be a path, got {os.fspath(path)!r}")


def fresh_beside(path: str | os.PathLike) -> Path:
    """The first of ``path-1``, ``path-2``, ... that does not exist (not even as a dangling link): where a
    result refused its place at the end of a long run is kept instead, beside it (never over anything)."""
    base = Path(os.path.normpath(os.fspath(path)))
    if base.name in ("", ".", ".."):
        base = Path(os.path.abspath(base))
    n = 1
    while os.path.lexists(f"{base}-{n}"):
        n += 1
    return Path(f"{base}-{n}")


def not_empty_message(option: str, path: str | os.PathLike, rerun: str | None = None) -> str:
    """The one line refusing an output folder that holds something (a result is never written over
    another); `rerun` names what a non-empty folder may hold instead (`check_output_dir`)."""
    also = f"; a folder holding {rerun} is rerun into" if rerun else ""
    return (f"{option} {str(os.fspath(path))!r} exists and is not empty: give a new folder (a result is never "
            f"overwritten{also})")


def check_output_dir(path: str | os.PathLike, option: str, _for: str | os.PathLike | None = None, *,
                     new: bool = False, rerun: tuple[str, Callable[[Path], bool]] | None = None) -> Path:
    """A folder that can be created (or is) and written to; it is not created here. An empty path
    is refused (``Path("")`` is the current folder: ``--out "$UNSET"`` would write into it).

    With `new`, the folder must also be absent or empty (a result is never overwritten), unless
    ``rerun = (what, holds)`` and ``holds(folder)`` is true: the folder holds `what` (e.g. "an
    earlier run of experiment table6"), which a rerun of the same command resumes or brings up to
    date (the documented way to remake a results page)."""
    refuse_empty_path(path, option)
    p = Path(path)
    shown = f"{option} {_for if _for is not None else p}"
    if p.is_symlink() and not p.exists():   # Path.exists follows it: the folder would be made in its place
        raise ValueError(f"{shown} is a symbolic link to {os.readlink(p)!r}, which does not exist")
    if _for is None and p.name == "..":   # 'x/..' with no x: the folder checked is not the one made (x)
        raise ValueError(f"{shown} must name the folder itself, not end in '..' (give {str(p.absolute().resolve())!r})")
    if p.exists() and not p.is_dir():
        raise ValueError(f"{shown}: {p} is not a folder" if _for is not None
                         else f"{shown} exists and is not a folder")
    base = nearest_existing(p.absolute())
    if not base.is_dir():
        raise ValueError(f"{shown}: {base} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f"{shown}: {base} is not writable")
    if new and p.is_dir() and any(p.iterdir()) and not (rerun is not None and rerun[1](p)):
        raise ValueError(not_empty_message(option, p, None if rerun is None else rerun[0]))
    return p


def check_output_file(path: str | os.PathLike, option: str, create_parent: bool = False) -> Path:
    """A file whose folder exists (or, with `create_parent`, can be created) and is writable; the
    file itself is not a folder. An empty path is refused, and one that names a folder by its form
    (``out/``, ``out/.``: `Path` drops the slash, and the file would be written as ``out``)."""
    refuse_empty_path(path, option)
    if os.path.basename(os.fspath(path)) in ("", ".", ".."):
        raise ValueError(f"{option} {os.fspath(path)!r} names a folder (it ends in a path separator or a dot), "
                         f"not a file")
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{option} {p} is a folder, not a file")
    if create_parent:
        check_output_dir(p.absolute().parent, option, _for=p)
        if p.exists() and not os.access(p, os.W_OK):
            raise ValueError(f"{option} {p} is not writable")
        return p
    parent = p.absolute().parent
    if not parent.exists():
        raise ValueError(f"{option} {p}: folder {parent} does not exist")
    if not parent.is_dir():
        raise ValueError(f"{option} {p}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {p}: folder {parent} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{option} {p} is not writable")
    return p



def is_inside(child: str | os.PathLike, parent: str | os.PathLike) -> bool:
    """Whether `child` is `parent` or lies below it (both resolved: links and '..' followed)."""
    try:
        Path(child).resolve().relative_to(Path(parent).resolve())
        return True
    except ValueError:
        return False


#: what each kind of input folder holds, the reason an output file may not go into it
DATASET_FOLDER_HOLDS = "a dataset folder holds only its manifest and recordings"
MODEL_FOLDER_HOLDS = "a saved model folder holds only its config.json and weights.pt"


def refuse_output_inside(path: str | os.PathLike, option: str,
                         inputs: Iterable[tuple[str, str | os.PathLike | None, str]]) -> None:
    """Refuse an output file `path` that would be written into a folder the command reads: each of
    `inputs` is ``(its option, its folder or None, what that folder holds)``. Written there, the output
    replaces or joins the input's own files (``predict --out DATASET/manifest.json`` destroyed the
    dataset with exit 0)."""
    for input_option, folder, holds in inputs:
        if folder is not None and is_inside(Path(path).absolute().parent, folder):
            raise ValueError(f"{option} {os.fspath(path)!r} must lie outside {input_option} "
                             f"{os.fspath(folder)!r} ({holds})")


def _same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    try:
        return os.path.samefile(a, b)          # also through hard links
    except OSError:                            # one of them does not exist (yet)
        return Path(a).absolute().resolve() == Path(b).absolute().resolve()


def refuse_output_onto_input(path: str | os.PathLike, option: str,
                             inputs: Mapping[str, str | os.PathLike | None]) -> None:
    """Refuse an output file `path` that is one of the files the command reads, `inputs` ({its option:
    its path or None}): written, it would replace its own input (``stiffness --fault-file f.json --csv
    f.json`` wrote the CSV over the fault file with exit 0)."""
    for input_option, other in inputs.items():
        if other is not None and str(os.fspath(other)).strip() and _same_file(path, other):
            raise ValueError(f"{option} {os.fspath(path)!r} is the file {input_option} reads: give the output a "
                             f"file of its own")

#: the packages whose loggers a CLI shows on stderr (library code logs, it never prints)
LOGGED_PACKAGES = ("cosim", "classifier", "gearte_build", "gearte_demo")


def is_negative_number(text: str) -> bool:
    """Whether `text` is a negative number as ``float()`` reads it (``-3``, ``-1e-300``, ``-.5E3``,
    ``-1_000``, ``-inf``, ``-nan``): on a command line a value, never an option. Argparse's own test
    (``-3``, ``-0.5``; Python 3.10 and 3.11) took ``--load-nm -1e-300`` for an option without a value
    ("expected one argument"), while ``--load-nm=-1e-300`` reached the range check."""
    if not text.startswith("-") or text.startswith("--"):
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


_EXTRAS_PROG = "_one_line_parser_extras_prog"
"""The namespace attribute where the (sub)command that left arguments unrecognized writes its prog."""
_EXTRAS_HINT = "_one_line_parser_extras_hint"
"""The namespace attribute where that (sub)command writes what an abbreviated option among them stands for."""


class OneLineParser(argparse.ArgumentParser):
    """A command's parser whose usage errors are one line on stderr, exit 2, as every other refusal (the
    usage is one ``--help`` away); its subcommands' parsers are of this class too (argparse's default).
    An unrecognized argument is told by the subcommand that left it (``gear-cosim stiffness: error:
    unrecognized arguments: --bogus (see gear-cosim stiffness --help)``), not by the top command, whose
    --help does not list the subcommand's options.

    Options are never abbreviated (``allow_abbrev=False``, for the subcommands too): ``--spee 600`` was
    taken as ``--speed-rpm 600``, so a typo or a later option sharing the prefix changed what ran. An
    abbreviation is refused as an unrecognized argument, saying which options it would have been.
    A negative number in any form ``float()`` reads (``-1e-300``, ``-inf``) is a value, not an option
    (`is_negative_number`): ``--load-nm -1e-300`` reaches the option's own range check."""

    def __init__(self, *args, allow_abbrev: bool = False, **kwargs):
        super().__init__(*args, allow_abbrev=allow_abbrev, **kwargs)
        self._args_given: list[str] = []

    def _parse_optional(self, arg_string):
        # None is argparse's "a positional, i.e. a value" (the same in Python 3.10 to 3.13): taken for a
        # negative number unless this parser has an option it could be (e.g. '-i' for '-inf', or '-1')
        if (is_negative_number(arg_string) and arg_string not in self._option_string_actions
                and arg_string[:2] not in self._option_string_actions
                and not self._has_negative_number_optionals):
            return None
        return super()._parse_optional(arg_string)

    def abbreviation_hint(self, args) -> str:
        """What the abbreviated options among `args` would have been (``"--spee is not --speed-rpm"``),
        '' when there is none: a long option of this parser that an argument, not itself an option, begins
        (of a parser with subcommands, an argument before the subcommand)."""
        hints = []
        commands = any(isinstance(a, argparse._SubParsersAction) for a in self._actions)
        for arg in args:
            if arg == "--" or (commands and not arg.startswith("-")):   # a subcommand's arguments are its own
                break
            name = arg.split("=", 1)[0]
            if not name.startswith("--") or len(name) < 3 or name in self._option_string_actions:
                continue
            full = sorted(o for o in self._option_string_actions if o.startswith(name))
            if full:
                hints.append(f"{name} is not {' or '.join(full)}")
        return f"options are never abbreviated: {'; '.join(hints)}; " if hints else ""

    def error(self, message):
        hint = self.abbreviation_hint(self._args_given)
        told = re.match(r"argument (\S+): (.*)", message, flags=re.S)
        if told and told.group(2).startswith(tuple(f"{o} " for o in told.group(1).split("/"))):
            message = told.group(2)   # "argument --seed: --seed must be ..." names the option once
        self.exit(2, f"{self.prog}: error: {message} ({hint}see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        self._args_given = list(sys.argv[1:] if args is None else args)
        namespace, extras = super().parse_known_args(args, namespace)
        if extras and not hasattr(namespace, _EXTRAS_PROG):   # the innermost parser that left them
            setattr(namespace, _EXTRAS_PROG, self.prog)
            setattr(namespace, _EXTRAS_HINT, self.abbreviation_hint(extras))
        return namespace, extras

    def parse_args(self, args=None, namespace=None):
        namespace, extras = self.parse_known_args(args, namespace)
        prog = vars(namespace).pop(_EXTRAS_PROG, self.prog)
        hint = vars(namespace).pop(_EXTRAS_HINT, "")
        if extras:
            self.exit(2, f"{prog}: error: unrecognized arguments: {' '.join(extras)} ({hint}see {prog} --help)\n")
        return namespace


class _CliFormatter(logging.Formatter):
    def __init__(self, prog: str):
        super().__init__()
        self.prog = prog

    def format(self, record: logging.LogRecord) -> str:
        kind = "" if record.levelno < logging.WARNING else f"{record.levelname.lower()}: "
        return f"{self.prog}: {kind}{record.getMessage()}"


class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever `sys.stderr` is when a record is emitted (a redirected or
    captured stderr included), not the stream of the moment it was made."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def configure_logging(prog: str, level: int = logging.INFO) -> None:
    """What a CLI does with the packages' log records: INFO and above on stderr, one line each,
    ``"<prog>: <message>"`` (``"<prog>: warning: ..."`` for warnings). Library users configure
    `logging` themselves; without that they see warnings only (Python's default)."""
    handler = _StderrHandler()
    handler.setFormatter(_CliFormatter(prog))
    for name in LOGGED_PACKAGES:
        logger = logging.getLogger(name)
        for h in [h for h in logger.handlers if getattr(h, "_gearte_cli", False)]:
            logger.removeHandler(h)
        handler._gearte_cli = True
        logger.addHandler(handler)
        logger.setLevel(level)
        logger.propagate = False


def one_line(exc: BaseException) -> str:
    """An error message on one line: a multi-line list ("grid is invalid:\n  a\n  b") becomes
    "grid is invalid: a; b"."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    if len(lines) > 1 and lines[0].endswith(":"):
        return lines[0] + " " + "; ".join(lines[1:])
    return "; ".join(lines) or type(exc).__name__


def told_as_option(message: str, names: dict[str, str]) -> str:
    """`message` with its first word, a parameter's name (``"lr must be > 0, got -1"``), told as the
    option `names` maps it to (``{"lr": "--lr"}``: ``"--lr must be > 0, got -1"``); unchanged otherwise."""
    key = message.split(" ", 1)[0]
    return names[key] + message[len(key):] if key in names else message


#: the optional packages a command may need, with the extra of pyproject.toml that installs them
OPTIONAL_PACKAGES = {"torch": "ml", "matplotlib": "cosim", "fmpy": "cosim", "pythonfmu": "cosim",
                     "tqdm": "cosim", "dask": "cosim", "distributed": "cosim", "platformdirs": "cosim",
                     "libcosimpy": "hosts", "ecospy": "hosts"}


def missing_package_message(exc: ModuleNotFoundError) -> str | None:
    """The one line for a command that needs an optional package that is not installed (None: the missing
    module is none of them, i.e. a defect, not an installation choice)."""
    top = (exc.name or "").split(".")[0]
    extra = OPTIONAL_PACKAGES.get(top)
    if extra is None:
        return None
    how = f"pip install -c constraints.txt 'gearte[{extra}]'"
    if top == "torch":   # PyPI's Linux wheels of torch are the CUDA build (~5 GB): the CPU one first
        how = ("pip install -c constraints.txt torch --index-url https://download.pytorch.org/whl/cpu, "
               f"then {how}")
    return f"this command needs {top}, which is not installed (the '{extra}' extra of gearte): {how}"


def run_command(prog: str, run: Callable[[], int | None],
                interrupted: str = INTERRUPTED_NOTHING_HALF_WRITTEN) -> int:
    """Run one CLI command and map its failures to one stderr line and an exit status (the CLIs of
    both packages): ValueError (bad input) 2; RuntimeError (a run that failed: an FMU error, a failed
    build) 1; OSError (the system refused a read or write: a full disk or device) 1; an optional package
    the command needs and the installation left out (`OPTIONAL_PACKAGES`) 1, saying how to install it;
    Ctrl-C 130 with ``interrupted``. ``prog`` names the command in the message (``"gear-cosim batch"``)."""
    try:
        return int(run() or 0)
    except ModuleNotFoundError as exc:
        msg = missing_package_message(exc)
        if msg is None:
            raise
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 1
    except ValueError as exc:  # bad input: one clear line, no traceback
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"{prog}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # the shell's status for SIGINT
        print(f"{prog}: {interrupted}", file=sys.stderr)
        return 130
