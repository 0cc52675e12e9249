"""FMU files: archive safety (check and extract), digest, model description, and the
extraction folders that killed processes leave behind."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time
import zipfile

import pytest

from cam_cosim.errors import FmuFileError
from cam_cosim.fmi import fmu_files
from cam_cosim.fmi.fmu_files import (check_archive, extract_fmu, fmu_digest, model_description,
                                     remove_stale_folders)


# --- extraction (no FMU needed) -----------------------------------------------------------


def make_zip(path, members, symlink=None):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
        if symlink is not None:
            info = zipfile.ZipInfo(symlink)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, "/etc/passwd")
    return path


@pytest.mark.parametrize("member, reason", [
    ("../evil.txt", "escapes"),
    ("resources/../../evil.txt", "escapes"),
    ("/etc/evil.txt", "absolute"),
    ("C:/evil.txt", "absolute"),
    ("resources\\evil.txt", "backslash"),
])
def test_unsafe_member_names_are_refused(tmp_path, member, reason):
    fmu = make_zip(tmp_path / "bad.fmu", {"modelDescription.xml": "<x/>", member: "x"})
    with pytest.raises(FmuFileError, match=reason) as info:
        extract_fmu(fmu)
    assert info.value.problems[0].file == str(fmu)
    assert not (tmp_path / "evil.txt").exists()


def test_symlink_member_is_refused(tmp_path):
    fmu = make_zip(tmp_path / "link.fmu", {"modelDescription.xml": "<x/>"},
                   symlink="resources/link")
    with pytest.raises(FmuFileError, match="symbolic link"):
        extract_fmu(fmu)


def test_not_a_zip_is_refused(tmp_path):
    fmu = tmp_path / "plain.fmu"
    fmu.write_text("hello")
    with pytest.raises(FmuFileError, match="not a readable ZIP"):
        extract_fmu(fmu)


def test_extracted_once_per_content(tmp_path):
    first = make_zip(tmp_path / "one.fmu", {"modelDescription.xml": "<a/>", "resources/r": "1"})
    same = tmp_path / "copy.fmu"
    same.write_bytes(first.read_bytes())
    other = make_zip(tmp_path / "two.fmu", {"modelDescription.xml": "<b/>"})
    d1 = extract_fmu(first)
    assert (d1 / "resources" / "r").read_text() == "1"
    assert extract_fmu(same) == d1 == extract_fmu(first)
    assert fmu_digest(same) == fmu_digest(first) != fmu_digest(other)
    assert extract_fmu(other) != d1
    assert extract_fmu(first, copy=1) not in (d1, extract_fmu(other))


@pytest.mark.parametrize("member", ["../evil.txt", "/etc/evil.txt"])
def test_reading_the_model_description_refuses_an_unsafe_archive(tmp_path, member):
    # What `run` would refuse to extract, `check` refuses too: the model description is
    # read only from an archive whose every member is safe.
    fmu = make_zip(tmp_path / "bad.fmu", {"modelDescription.xml": "<x/>", member: "x",
                                          "../second.txt": "y"})
    with pytest.raises(FmuFileError) as info:
        model_description(fmu)
    assert [p.key for p in info.value.problems] == [member, "../second.txt"]
    with pytest.raises(FmuFileError):
        check_archive(fmu)


_EXTRACT_AND_WAIT = """
import sys, time, zipfile
from cam_cosim.fmi.fmu_files import extract_fmu
print(extract_fmu(sys.argv[1]).parent, flush=True)
time.sleep(60)
"""


def _extracting_process(fmu):
    proc = subprocess.Popen([sys.executable, "-c", _EXTRACT_AND_WAIT, str(fmu)],
                            stdout=subprocess.PIPE, text=True)
    folder = proc.stdout.readline().strip()
    assert folder, "the child did not extract"
    return proc, folder


def test_folders_of_killed_processes_are_removed_and_live_ones_kept(tmp_path):
    fmu = make_zip(tmp_path / "one.fmu", {"modelDescription.xml": "<a/>"})
    killed, killed_folder = _extracting_process(fmu)
    alive, alive_folder = _extracting_process(fmu)
    try:
        killed.kill()   # SIGKILL: no atexit handler runs, the folder stays behind
        killed.wait(10)
        assert os.path.isdir(killed_folder)
        removed = [str(p) for p in remove_stale_folders()]
        assert killed_folder in removed and not os.path.exists(killed_folder)
        assert alive_folder not in removed and os.path.isdir(alive_folder)
    finally:
        alive.kill()
        alive.wait(10)
    # The next process to extract anything cleans up after the one just killed.
    later, later_folder = _extracting_process(fmu)
    try:
        assert not os.path.exists(alive_folder) and os.path.isdir(later_folder)
    finally:
        later.terminate()   # SIGTERM: Python exits without running atexit handlers
        later.wait(10)
        remove_stale_folders()
    assert not os.path.exists(later_folder)


def test_an_old_folder_without_a_lock_is_removed_a_young_one_kept(tmp_path):
    old = tmp_path / (fmu_files.FOLDER_PREFIX + "old")
    young = tmp_path / (fmu_files.FOLDER_PREFIX + "young")
    old.mkdir()
    young.mkdir()
    an_hour_ago = time.time() - 3600
    os.utime(old, (an_hour_ago, an_hour_ago))
    assert remove_stale_folders(tmp_path) == [old]
    assert young.is_dir()
