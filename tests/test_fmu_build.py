"""Building the FMUs: identity from content, the platforms they carry, the build's manners.

- Two builds of the same sources (two caches, and ``build-fmu --out``) give the same GUIDs and the
  same sha256 of every FMU and of GearRig.ssp; a batch made with one copy resumes with the other.
- Every FMU's zip lists exactly the platforms docs/fmu.md names.
- The first cache build logs one notice; a full disk is one error line on stderr (after that
  notice), exit non-zero, and no partial file in the output folder or the cache.
"""

import errno
import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from cosim import batch, fmus
from cosim import dataset as ds

ROOT = Path(__file__).resolve().parents[1]
SYNTH = "cosim.batch:synthetic_rig"
FMUS = ("GearPair", "ServoMotor", "PowderBrake")
GEAR_COSIM = Path(sys.executable).with_name("gear-cosim")


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _guid(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml")).get("guid")


def _differing(a: Path, b: Path, out: Path, name: str) -> dict[str, list[str]]:
    """{folder: entries whose bytes differ from those in ``a``} (a failure's diagnosis)."""
    with zipfile.ZipFile(a / f"{name}.fmu") as za:
        ref = {n: za.read(n) for n in za.namelist()}
    diff = {}
    for f in (b, out):
        with zipfile.ZipFile(f / f"{name}.fmu") as z:
            diff[str(f)] = sorted(n for n in set(ref) | set(z.namelist())
                                  if n not in ref or n not in z.namelist() or z.read(n) != ref[n])
    return diff


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.name.endswith((".part", ".tmp")))


@pytest.fixture(scope="module", params=fmus.FMU_BUILDS)
def two_builds(request, tmp_path_factory):
    """The cache of one build (``native``, ``pythonfmu``) built in two cache folders from two working
    folders, and a ``build-fmu [--native] --out`` folder; the log records of the first cache build."""
    build = request.param
    base = tmp_path_factory.mktemp("builds")
    mp = pytest.MonkeyPatch()
    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    handler = Keep(level=logging.INFO)
    logger = logging.getLogger("cosim.fmus")
    old_level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    folders = []
    try:
        for name in ("cache_a", "cache_b"):
            work = base / f"work_{name}"
            work.mkdir()
            mp.chdir(work)
            mp.setenv(fmus.CACHE_ENV, str(base / name))
            folders.append(fmus.ensure_cached(build=build))
            if name == "cache_a":
                first = list(records)
                assert fmus.ensure_cached(build=build) == folders[0]          # complete: no second build
                again = records[len(first):]
        out = base / "out"
        fmus.build_fmus(out, build=build)
        folders.append(out)
    finally:
        mp.undo()
        logger.removeHandler(handler)
        logger.setLevel(old_level)
    return folders, first, again


def test_two_builds_give_the_same_guids_and_bytes(two_builds):
    import gearte_build

    (a, b, out), _, _ = two_builds
    assert a != b and a.parent.parent != b.parent.parent
    for name in FMUS:
        assert len({_sha(f / f"{name}.fmu") for f in (a, b, out)}) == 1, (name, _differing(a, b, out, name))
        guids = {_guid(f / f"{name}.fmu") for f in (a, b, out)}
        if fmus.fmu_set_build(a) == "native":
            # the GUID is the one derived from the native sources' stamp the binaries carry
            import gearte_native

            assert guids == {gearte_native.model_guid(name)}
            continue
        # the GUID is the one derived from the source hash the FMU was built from
        with zipfile.ZipFile(a / f"{name}.fmu") as z:
            built_from = json.loads(z.read("resources/gearte_build.json"))["source_sha256"]
        assert built_from == (a / f"{name}.fmu.sha256").read_text().strip()
        assert guids == {gearte_build.fmu_guid(name, built_from)}
    assert len({_guid(a / f"{n}.fmu") for n in FMUS}) == 3            # one GUID per FMU
    assert len({_sha(f / "GearRig.ssp") for f in (a, b, out)}) == 1


def test_the_archives_carry_no_build_time(two_builds):
    from gearte_export import ZIP_DATE

    (a, _, _), _, _ = two_builds
    for path in [a / f"{n}.fmu" for n in FMUS] + [a / "GearRig.ssp"]:
        with zipfile.ZipFile(path) as z:
            infos = z.infolist()
            assert {i.date_time for i in infos} == {ZIP_DATE}, path.name
            if path.suffix == ".fmu" and fmus.fmu_set_build(a) == "pythonfmu":   # (native: package.py's order)
                assert [i.filename for i in infos] == sorted(i.filename for i in infos)
            if path.suffix == ".fmu":
                md = z.read("modelDescription.xml")
                assert b"generationDateAndTime" not in md and str(a).encode() not in md


def test_the_first_cache_build_logs_one_notice(two_builds):
    (a, _, _), first, again = two_builds
    msgs = [r.getMessage() for r in first]
    words = "the FMUs" if fmus.fmu_set_build(a) == "pythonfmu" else "the native FMUs"
    assert len(msgs) == 1 and msgs[0].startswith(f"building {words} for gearte ") and str(a) in msgs[0]
    assert "once per version" in msgs[0] and again == []


def _scenarios():
    return batch.expand_grid({"fault": ["healthy", "crack"], "speed_rpm": 600, "load_Nm": 5.0,
                              "duration_s": 0.1})


def test_a_batch_made_with_one_build_resumes_with_the_other(two_builds, tmp_path):
    (a, b, out), _, _ = two_builds
    data = tmp_path / "D"
    first = batch.run_batch(_scenarios(), data, scenario=SYNTH, fmu_dir=a, progress=False, processes=False)
    assert first.n_done == 2 and first.n_kept == 0
    m = ds.read_manifest(data)
    assert m["fmu_sha256"] == {n: _sha(a / f"{n}.fmu") for n in FMUS}
    assert m["fmu_guids"] == {n: _guid(a / f"{n}.fmu") for n in FMUS}
    files = {p.name: p.read_bytes() for p in (data / ds.SCENARIO_DIR).glob("*.npz")}
    again = batch.run_batch(_scenarios(), data, scenario=SYNTH, fmu_dir=b, progress=False, processes=False)
    assert again.n_kept == 2 and again.n_done == 2                    # nothing rerun
    assert {p.name: p.read_bytes() for p in (data / ds.SCENARIO_DIR).glob("*.npz")} == files
    # a second grid merges with the third copy (build-fmu --out): same FMUs, no refusal
    extra = batch.expand_grid({"fault": "pitting", "speed_rpm": 600, "duration_s": 0.1})
    merged = batch.run_batch(extra, data, scenario=SYNTH, fmu_dir=out, progress=False, processes=False)
    assert merged.n_total == 3 and merged.n_done == 3


def test_other_fmu_bytes_rerun_and_an_old_manifest_is_compared_by_guid(two_builds, tmp_path):
    (a, _, _), _, _ = two_builds
    data = tmp_path / "D"
    batch.run_batch(_scenarios(), data, scenario=SYNTH, fmu_dir=a, progress=False, processes=False)
    # a manifest written before the checksums were recorded: the same GUIDs keep every scenario
    m = ds.read_manifest(data)
    del m["fmu_sha256"]
    (data / ds.MANIFEST_NAME).write_text(json.dumps(m))
    assert batch.run_batch(_scenarios(), data, scenario=SYNTH, fmu_dir=a, progress=False,
                           processes=False).n_kept == 2
    assert "fmu_sha256" in ds.read_manifest(data)
    # the same GUIDs in other bytes (a changed FMU): every scenario reruns
    other = tmp_path / "other"
    shutil.copytree(a, other)
    with zipfile.ZipFile(other / "GearPair.fmu", "a") as z:
        z.comment = b"changed"
    assert _guid(other / "GearPair.fmu") == _guid(a / "GearPair.fmu")
    res = batch.run_batch(_scenarios(), data, scenario=SYNTH, fmu_dir=other, progress=False, processes=False)
    assert res.n_kept == 0 and res.n_done == 2


def test_the_fmus_carry_exactly_the_documented_platforms(fmu_paths):
    from gearte_export import platforms

    text = (ROOT / "docs" / "fmu.md").read_text()
    section = text[text.index("### Platforms"):]
    section = section[:section.find("\n#", 1) % len(section)]
    documented = sorted(set(re.findall(r"carries \*\*one platform: `binaries/(\w+)/`\*\*", section)))
    assert documented == ["linux64"]
    for name in FMUS:
        with zipfile.ZipFile(fmu_paths[name]) as z:
            assert platforms(z.namelist()) == documented, name


# ------------------------------------------------------------------------------------ a full disk
FULL_DISK = r'''
import errno, os, shutil
_copyfile = shutil.copyfile
def copyfile(src, dst, *a, **k):
    if os.path.realpath(os.path.dirname(str(dst))).startswith(os.environ["GEARTE_TEST_FULL"]):
        with open(src, "rb") as f, open(dst, "wb") as g:
            g.write(f.read()[:1000])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return _copyfile(src, dst, *a, **k)
shutil.copyfile = copyfile
'''


def _gear_cosim(args, env, cwd):
    return subprocess.run([str(GEAR_COSIM), *args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=600)


@pytest.mark.parametrize("where", ["out", "cache"])
def test_a_full_disk_is_one_line_and_leaves_no_partial_file(tmp_path, where):
    # every write of an FMU into the target folder fails with ENOSPC after 1000 bytes (sitecustomize
    # in the build's processes: the CLI's and its build child's)
    patch = tmp_path / "patch"
    patch.mkdir()
    (patch / "sitecustomize.py").write_text(FULL_DISK)
    target = (tmp_path / "target").resolve()
    target.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("GEARTE_FMU_DIR",)}
    env.update(PYTHONPATH=str(patch), GEARTE_TEST_FULL=str(target), GEARTE_CACHE_DIR=str(target / "cache"))
    args = ["build-fmu", "--out", str(target / "fmus")] if where == "out" else ["build-fmu"]
    r = _gear_cosim(args, env, tmp_path)
    *notice, error = r.stderr.strip().splitlines()
    assert r.returncode == (1 if where == "out" else 2), r.stderr
    assert len(notice) == 1 and "building the FMUs for gearte" in notice[0], r.stderr
    assert "No space left on device" in error and f"{os.sep}GearPair.fmu" in error, r.stderr
    assert "Traceback" not in r.stderr
    assert _leftovers(target) == []
    assert not list(target.rglob("GearPair.fmu")) and not list(target.rglob("GearRig.ssp"))
    assert not list(target.rglob(".complete"))


def test_a_full_tmpfs_is_one_line_and_leaves_no_partial_file(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        env = {k: v for k, v in os.environ.items() if k != "GEARTE_FMU_DIR"}
        r = _gear_cosim(["build-fmu", "--out", str(mnt / "fmus")], env, tmp_path)
        *notice, error = r.stderr.strip().splitlines()
        assert r.returncode == 1 and len(notice) == 1 and "building the FMUs" in notice[0], r.stderr
        assert "No space left on device" in error and str(mnt / "fmus" / "GearPair.fmu") in error
        assert _leftovers(mnt) == [] and not list(mnt.rglob("*.fmu"))
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)

