"""SSP 1.0: the export validates against the standard's schema, an exported system runs back
to the same numbers, and an SSP made elsewhere is read with the scenario's checks."""

from __future__ import annotations

import os
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cam_cosim
from cam_cosim.cli import main
from cam_cosim.scenario.ssp import SSD_NAME, read_ssp_document

pytestmark = pytest.mark.integration

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
STOP = 0.05


@pytest.fixture(scope="module")
def case_b(session_cache):
    return cam_cosim.load_scenario(SCENARIOS / "rigid" / "case_b.toml", variants=["fntsmc_leso_hand"])


@pytest.fixture(scope="module")
def exported(case_b, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "case_b.ssp"
    cam_cosim.export_ssp(case_b.variant("fntsmc_leso_hand"), out)
    return out


def _ssd(path: Path) -> str:
    with zipfile.ZipFile(path) as zf:
        return zf.read(SSD_NAME).decode()


def _repack(src: Path, dst: Path, ssd: str, extra: dict[str, bytes] | None = None) -> Path:
    """``src`` with its SSD replaced by ``ssd`` (and ``extra`` members added)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename != SSD_NAME:
                zout.writestr(info, zin.read(info))
        zout.writestr(SSD_NAME, ssd)
        for name, data in (extra or {}).items():
            zout.writestr(name, data)
    return dst


def test_the_export_is_valid_ssp_1_0_by_the_standard_schema(exported):
    etree = pytest.importorskip("lxml.etree")
    import fmpy
    schema_dir = Path(fmpy.__file__).parent / "ssp" / "schema"
    schema = etree.XMLSchema(etree.parse(str(schema_dir / "SystemStructureDescription.xsd")))
    text = _ssd(exported)
    assert schema.validate(etree.fromstring(text.encode())), schema.error_log
    # The schema is really applied: a connector of an unknown kind is refused.
    broken = text.replace('kind="input"', 'kind="sideways"', 1)
    assert not schema.validate(etree.fromstring(broken.encode()))
    # What it holds: 7 components, 14 connections, the base step in the OSP annotation.
    assert text.count("<ssd:Component ") == 7
    assert text.count("<ssd:Connection ") == 14
    assert 'baseStepSize="0.0001"' in text and 'numWorkerThreads="0"' in text
    assert 'unit="rad"' in text and "<ssv:ParameterSet" in text
    with zipfile.ZipFile(exported) as zf:
        fmus = [n for n in zf.namelist() if n.startswith("resources/")]
    assert len(fmus) == 4       # one copy per FMU, shared by the instances that use it


def test_fmpys_reader_reads_the_export(exported):
    from fmpy.ssp.ssd import read_ssd
    ssd = read_ssd(str(exported))
    assert [e.name for e in ssd.system.elements] == list(
        cam_cosim.load_scenario(exported).system.instances)
    assert len(ssd.system.connections) == 14


def test_an_exported_variant_runs_back_to_the_same_numbers_and_metrics(case_b, exported):
    toml_run = cam_cosim.run(case_b, "fntsmc_leso_hand", stop=STOP)
    ssp = cam_cosim.load_scenario(exported)
    assert list(ssp.variants) == ["base"]
    # The annotation carries the variant's label and each instance's role.
    assert ssp.labels["base"] == case_b.labels["fntsmc_leso_hand"] == "FNTSMC-LESO (hand)"
    roles = {n: i.role for n, i in ssp.system.instances.items()}
    assert roles == {"arm": "plant", "ref1": "references", "ref2": "references",
                     "dist1": "disturbance", "dist2": "disturbance", "ctrl1": "control",
                     "ctrl2": "control"}
    ssp_run = cam_cosim.run(ssp, stop=STOP)
    assert toml_run.complete and ssp_run.complete
    # Our annotation carries [record], [metrics], [plots] and [paper]: the SSP run records
    # what the TOML run records, and measures it the same, number for number.
    assert toml_run.data.dtype.names == ssp_run.data.dtype.names
    for name in toml_run.data.dtype.names:
        assert np.array_equal(toml_run.data[name], ssp_run.data[name]), name
    assert np.max(np.abs(toml_run.data["arm.q1"])) > 0   # the arm moved
    assert toml_run.metrics["errors"] and toml_run.metrics["torques"]
    np.testing.assert_equal(ssp_run.metrics, toml_run.metrics)
    system = case_b.variant("fntsmc_leso_hand").system
    assert ssp.system.metrics == system.metrics and ssp.system.plots == system.plots
    assert ssp.system.record == system.record
    # The paper's values of the exported variant, now beside the SSP's only one.
    mine = [(v.metric, v.value) for v in case_b.system.paper.values
            if "fntsmc_leso_hand" in v.variants]
    assert mine and [(v.metric, v.value, v.variants) for v in ssp.system.paper.values] == \
        [(m, x, ("base",)) for m, x in mine]
    assert ssp.system.paper.figures == system.paper.figures


def test_the_package_has_the_mode_the_umask_gives(exported):
    mask = os.umask(0o022)
    os.umask(mask)
    assert exported.stat().st_mode & 0o777 == 0o666 & ~mask


def test_check_and_run_accept_an_ssp_and_export_wants_a_variant(exported, cli_cache,
                                                                  tmp_path, capsys):
    assert main(["check", str(exported)]) == 0
    assert "7 instances, 14 connections" in capsys.readouterr().out
    assert main(["run", str(exported), "--stop", "1.01", "--no-plots",
                 "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "base.csv").is_file()
    assert (tmp_path / "r" / "resolved" / "base.toml").is_file()
    page = (tmp_path / "r" / "report.html").read_text()
    assert "<td>control</td><td>ctrl1</td>" in page and "<td>other</td>" not in page
    assert "FNTSMC-LESO (hand)" in page
    capsys.readouterr()
    out = tmp_path / "x.ssp"
    assert main(["export", str(SCENARIOS / "rigid" / "case_b.toml"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--variant" in err and "fntsmc_leso_hand" in err and not out.exists()
    assert main(["export", str(SCENARIOS / "rigid" / "case_b.toml"), "--variant", "pid_hand",
                 "-o", str(tmp_path / "x.txt")]) == 2
    assert ".ssp" in capsys.readouterr().err


def test_parameters_from_an_ssv_file_are_bound(exported, tmp_path, session_cache):
    text = _ssd(exported)
    # Move ctrl1's inline parameter set into resources/ctrl1.ssv.
    m = re.search(r'(<ssd:Component name="ctrl1".*?)<ssd:ParameterBinding>\s*'
                  r'<ssd:ParameterValues>\s*(<ssv:ParameterSet.*?</ssv:ParameterSet>)\s*'
                  r'</ssd:ParameterValues>\s*</ssd:ParameterBinding>', text, re.S)
    assert m
    pset = re.sub(r'(name="mbar">\s*<ssv:Real value=)"0.029"', r'\1"0.031"', m.group(2))
    assert "0.031" in pset
    ssv = ('<?xml version="1.0" encoding="UTF-8"?>\n' + pset.replace(
        "<ssv:ParameterSet", '<ssv:ParameterSet xmlns:ssv='
        '"http://ssp-standard.org/SSP1/SystemStructureParameterValues"', 1)).encode()
    text = text[:m.start()] + m.group(1) + \
        '<ssd:ParameterBinding source="resources/ctrl1.ssv"/>' + text[m.end():]
    path = _repack(exported, tmp_path / "ssv.ssp", text, {"resources/ctrl1.ssv": ssv})
    doc, problems = read_ssp_document(path)
    assert problems == []
    assert doc["instances"]["ctrl1"]["parameters"]["mbar"] == 0.031
    assert doc["instances"]["ctrl2"]["parameters"]["mbar"] != 0.031
    cam_cosim.load_scenario(path)       # and it resolves


def _problems(path: Path) -> str:
    with pytest.raises(cam_cosim.InputError) as info:
        cam_cosim.load_scenario(path)
    return str(info.value)


def test_an_ssp_outside_the_subset_is_refused_naming_every_element(exported, tmp_path,
                                                                     session_cache):
    text = _ssd(exported)
    text = text.replace("<ssd:Elements>", '<ssd:Elements><ssd:System name="inner"/>', 1)
    text = text.replace("<ssd:Connections>", "<ssd:SignalDictionaries/><ssd:Connections>", 1)
    text = re.sub(r'<osp:FixedStepAlgorithm[^>]*/>', "", text)
    text = re.sub(r'<cam:Algorithm[^>]*/>', "", text)
    message = _problems(_repack(exported, tmp_path / "bad.ssp", text))
    assert "ssd:System" in message and "nested systems" in message
    assert "ssd:SignalDictionaries" in message
    assert "no step size" in message and "baseStepSize" in message
    assert str(tmp_path / "bad.ssp") in message


def test_an_ssp_gets_the_scenarios_checks(exported, tmp_path, session_cache):
    text = _ssd(exported).replace('startConnector="dq_ref"', 'startConnector="no_such"', 1)
    text = re.sub(r'(name="mbar">\s*<ssv:Real value=)"0.029"', r'\1"-1.0"', text, count=1)
    message = _problems(_repack(exported, tmp_path / "bad.ssp", text))
    assert "no_such" in message and "mbar" in message


@pytest.mark.parametrize("member", ["../evil.txt", "/abs.txt", "a\\b.txt"])
def test_a_hostile_archive_is_refused_and_nothing_escapes(exported, tmp_path, member,
                                                          session_cache):
    path = _repack(exported, tmp_path / "hostile.ssp", _ssd(exported), {member: b"x"})
    message = _problems(path)
    assert "hostile.ssp" in message
    assert not (tmp_path / "evil.txt").exists() and not Path("/abs.txt").exists()


def test_xml_with_entities_is_refused(exported, tmp_path, session_cache):
    text = _ssd(exported).replace(
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>', 1)
    assert "document type declaration" in _problems(
        _repack(exported, tmp_path / "dtd.ssp", text))


def test_a_component_whose_fmu_is_outside_the_package_is_refused(exported, tmp_path,
                                                                 session_cache):
    outside = tmp_path / "outside.fmu"
    outside.write_bytes(b"")
    text = _ssd(exported).replace('source="resources/CamManipulator.fmu"',
                                  'source="../outside.fmu"', 1)
    message = _problems(_repack(exported, tmp_path / "out.ssp", text))
    assert "../outside.fmu" in message and "inside the package" in message
    assert os.path.exists(outside)


def test_each_variant_gets_a_resolved_file_complete_on_its_own(session_cache, tmp_path):
    scenario = cam_cosim.load_scenario(SCENARIOS / "rigid" / "case_b.toml", stop=1.002,
                                       variants=["ladrc_hand", "pid_hand"])
    cam_cosim.run_scenario(scenario, tmp_path / "r", plots=False, echo=lambda s: None)
    for name in ("ladrc_hand", "pid_hand"):
        own = cam_cosim.load_scenario(tmp_path / "r" / "resolved" / f"{name}.toml")
        assert list(own.variants) == ["base"] and not own.system.variants
        expected = scenario.variant(name).system
        assert own.system.instances == expected.instances, name
        assert own.system.connections == expected.connections
