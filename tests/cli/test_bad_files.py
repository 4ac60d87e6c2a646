"""Every bad file a user hands to a command gets one clean line (issue 27 item 1).

A property test per file kind: mutated versions (truncations, byte flips, deleted entries or
lines, spliced and plain garbage) of a good vendor FMU (``swing``/``learn``/``experiment
--plant``), SSP mapping (``swing --mapping``), plan file (``experiment --plan``), campaign
file (``campaign``) and HIL endpoint text (``swing --plant hil --hil-endpoint``) are handed to
the command in-process (conftest.run_main). Every example must end in a non-zero exit and
exactly one stderr line, no traceback: the line names the bad file when the file is bad, and
``--out`` when the mutation left it usable (a byte flip in a zip timestamp, in a TOML
comment). ``--out`` is an existing *file*, which every command refuses right after reading
its inputs, so no example ever builds, plans or simulates anything. The FMU is a tiny
hand-made archive (a modelDescription.xml and a stand-in binary) that is never loaded.
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from pathlib import Path

import fmpy
import pytest
from conftest import run_main
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from fmu_src.model.tracking import PlanError
from rigs.campaign.spec import CampaignError, load_campaign
from rigs.hil import wire
from rigs.plan.plan_file import read_plan
from rigs.plants.mapping import MappingError, load_mapping

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures" / "vendor_plant"

MODEL_DESCRIPTION = b"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Tiny" guid="{6d3c1c9e-0000-4000-8000-1}">
  <CoSimulation modelIdentifier="Tiny"/>
  <ModelVariables>
    <ScalarVariable name="tau1" valueReference="0" causality="input"><Real start="0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
"""
BINARY = f"binaries/{fmpy.platform}/Tiny{fmpy.sharedLibraryExtension}"
MEMBERS = {"modelDescription.xml": MODEL_DESCRIPTION, BINARY: bytes(range(256)) * 64}

PLAN = ("# golfrig plan\n# format_version = 1\n# scenario.h = 0.001 [s]\n"
        "time [s],tau1 [N.m],tau2 [N.m],theta1 [rad],theta2 [rad],dtheta1 [rad/s],"
        "dtheta2 [rad/s]\n0.0,1,2,3,4,5,6\n0.001,1,2,3,4,5,6\n0.002,1,2,3,4,5,6\n").encode()

CAMPAIGN = b"""\
format_version = 1
name = "tiny"  # a comment

[base]
mode = "planned"
h = 0.001
t_end = 2.0

[axes]
v_x = [20.0, 22.0]

[requirements]
stop_peak_max = 300.0
"""

# no deadline: an example runs the CLI, and the first one in a process pays its imports
# (588 ms measured against hypothesis's 200 ms default: a flaky failure outside CI's profile)
SETTINGS = settings(suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow], deadline=None)


def _zip(members: dict) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


GOOD_FMU = _zip(MEMBERS)


def _flip(data: bytes, flips) -> bytes:
    b = bytearray(data)
    for pos, mask in flips:
        b[pos % len(b)] ^= mask
    return bytes(b)


def mutated(good: bytes, entries=None):
    """Mutations of ``good``: a truncation, 1 to 4 byte flips, garbage spliced in, plain
    garbage, and deleted entries: zip members (``entries``, a dict) or text lines."""
    n = len(good)
    deleted = (st.sets(st.sampled_from(sorted(entries)), min_size=1).map(
        lambda gone: _zip({k: v for k, v in entries.items() if k not in gone}))
        if entries else
        st.sets(st.integers(0, good.count(b"\n")), min_size=1).map(
            lambda gone: b"\n".join(x for i, x in enumerate(good.split(b"\n"))
                                    if i not in gone)))
    return st.one_of(
        st.integers(0, n - 1).map(lambda k: good[:k]),
        st.lists(st.tuples(st.integers(0, n - 1), st.integers(1, 255)), min_size=1,
                 max_size=4).map(lambda f: _flip(good, f)),
        st.tuples(st.integers(0, n), st.binary(min_size=1, max_size=64)).map(
            lambda t: good[:t[0]] + t[1] + good[t[0]:]),
        st.binary(max_size=256),
        deleted)


@pytest.fixture(scope="module")
def place():
    """A folder for the mutated files and the --out that every command refuses (a file)."""
    with tempfile.TemporaryDirectory(prefix="golfrig-bad-files-") as d:
        d = Path(d)
        (d / "out").write_text("not a folder")
        (d / "tiny.fmu").write_bytes(GOOD_FMU)
        yield d


def _one_clean_line(capsys, argv, names: str):
    rc, out, err = run_main(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc not in (0, None), (argv, rc, err)
    assert "Traceback" not in err + out, err
    assert len(lines) == 1, err
    assert names in lines[0], (names, err)
    return lines[0]


def _intact_fmu(path: Path) -> bool:
    """The FMU still holds the good members byte for byte (the flip hit a timestamp...)."""
    try:
        with zipfile.ZipFile(path) as zf:
            return zf.testzip() is None and all(zf.read(k) == v for k, v in MEMBERS.items())
    except Exception:  # noqa: BLE001 - any failure to read it back: it is damaged
        return False


def _reader_accepts(read, path, errors) -> bool:
    """True if the module's reader takes the file; False if it refuses it with its own
    error class (any other exception fails the test: the reader let something through)."""
    try:
        read(path)
    except errors:
        return False
    return True


def test_the_good_files_pass_their_readers(place):
    """The templates are good: what the mutations break is the mutation's doing."""
    assert _intact_fmu(place / "tiny.fmu")
    for name, data, read in (("m.ssd", (FIXTURES / "acme_arm.ssd").read_bytes(), load_mapping),
                             ("p.csv", PLAN, read_plan), ("c.toml", CAMPAIGN, load_campaign)):
        (place / name).write_bytes(data)
        read(place / name)


@pytest.mark.parametrize("command", ["swing", "learn", "experiment"])
@SETTINGS
@given(data=mutated(GOOD_FMU, MEMBERS))
# a member name with a control character (a flipped byte): echoed raw, the message was two
# lines (found by hypothesis_seeds.py, seed 10)
@example(data=_flip(GOOD_FMU, [(850, 98)]))
def test_bad_plant_fmu_one_line(place, capsys, command, data):
    f = place / "plant.fmu"
    f.write_bytes(data)
    argv = [command, "--plant", f, "--out", place / "out", "--fmu-dir", place / "fmus"]
    if command == "experiment":
        argv += ["--mapping", FIXTURES / "acme_arm.ssd"]
    _one_clean_line(capsys, argv, "--out" if _intact_fmu(f) else str(f))


@SETTINGS
@given(data=mutated((FIXTURES / "acme_arm.ssd").read_bytes()))
# an unknown encoding in the XML declaration: expat's LookupError ended the run with a
# traceback (found by hypothesis_seeds.py, seed 8)
@example(data=(FIXTURES / "acme_arm.ssd").read_bytes().replace(b'encoding="UTF-8"',
                                                                b'encoding="TTF-8"', 1))
def test_bad_mapping_one_line(place, capsys, data):
    f = place / "mapping.ssd"
    f.write_bytes(data)
    good = _reader_accepts(load_mapping, f, MappingError)
    _one_clean_line(capsys, ["swing", "--plant", place / "tiny.fmu", "--mapping", f, "--out",
                             place / "out", "--fmu-dir", place / "fmus"],
                    "--out" if good else str(f))


@SETTINGS
@given(data=mutated(PLAN))
# a vertical tab in a unit: echoed raw, str.splitlines() made the message two lines
@example(data=b"# golfrig plan\n#format_version=1\ntime [s],tau1 [N.m],tau2 [N.m],"
              b"theta1 [rad],theta2 [\x0b],,")
def test_bad_plan_file_one_line(place, capsys, data):
    f = place / "plan.csv"
    f.write_bytes(data)
    good = _reader_accepts(read_plan, f, PlanError)
    _one_clean_line(capsys, ["experiment", "--plan", f, "--out", place / "out", "--fmu-dir",
                             place / "fmus"], "--out" if good else str(f))


@SETTINGS
@given(data=mutated(CAMPAIGN))
def test_bad_campaign_file_one_line(place, capsys, data):
    f = place / "campaign.toml"
    f.write_bytes(data)
    good = _reader_accepts(load_campaign, f, CampaignError)
    _one_clean_line(capsys, ["campaign", f, "--out", place / "out", "--fmu-dir",
                             place / "fmus"], "--out" if good else str(f))


@SETTINGS
@given(text=st.one_of(st.text(max_size=40),
                      st.from_regex(r"\A[0-9.]{1,18}:-?[0-9]{0,7}\Z"),
                      st.just("127.0.0.1:47000").flatmap(
                          lambda g: st.integers(0, len(g) - 1).map(lambda k: g[:k]))))
def test_bad_hil_endpoint_one_line(place, capsys, text):
    try:  # an empty --hil-endpoint= is no endpoint: the run would start its own emulator
        good = not text or bool(wire.parse_endpoint(text, "--hil-endpoint"))
    except ValueError:
        good = False
    _one_clean_line(capsys, ["swing", "--plant", "hil", f"--hil-endpoint={text}", "--out",
                             place / "out", "--fmu-dir", place / "fmus"],
                    "--out" if good else "--hil-endpoint")


@pytest.mark.parametrize("content", [None, b"", b"short key\n", b"  \n\t "])
@pytest.mark.parametrize("command", ["swing", "hw-emulator"])
def test_bad_hil_key_file_one_line(place, capsys, command, content):
    f = place / f"bad-{command}.key"
    f.unlink(missing_ok=True)
    if content is not None:
        f.write_bytes(content)
    argv = (["swing", "--plant", "hil", "--hil-endpoint", "127.0.0.1:47000", "--hil-key", f,
             "--out", place / "out", "--fmu-dir", place / "fmus"] if command == "swing" else
            ["hw-emulator", "--key", f, "--duration", 0.01])
    line = _one_clean_line(capsys, argv, str(f))
    assert "key file" in line


def test_a_good_key_file_passes_to_the_next_check(place, capsys):
    f = place / "good.key"
    f.write_bytes(b"0123456789abcdef0123\n")
    _one_clean_line(capsys, ["swing", "--plant", "hil", "--hil-endpoint", "127.0.0.1:47000",
                             "--hil-key", f, "--out", place / "out", "--fmu-dir",
                             place / "fmus"], "--out")
    line = _one_clean_line(capsys, ["swing", "--plant", "hil", "--hil-key", f, "--out",
                                    place / "out", "--fmu-dir", place / "fmus"], "--hil-key")
    assert "--hil-endpoint" in line


@pytest.mark.parametrize("members, words", [
    ({"modelDescription.xml": MODEL_DESCRIPTION.replace(b'<CoSimulation modelIdentifier='
                                                        b'"Tiny"/>', b""), BINARY: b"x"},
     "no CoSimulation element"),
    ({"modelDescription.xml": MODEL_DESCRIPTION.replace(b' modelIdentifier="Tiny"', b""),
      BINARY: b"x"}, "modelDescription.xml"),
    ({"modelDescription.xml": MODEL_DESCRIPTION.replace(b'fmiVersion="2.0"',
                                                        b'fmiVersion="1.0"'), BINARY: b"x"},
     "fmiVersion"),
    ({"modelDescription.xml": MODEL_DESCRIPTION}, "no binary for this platform"),
    ({"modelDescription.xml": MODEL_DESCRIPTION[:200], BINARY: b"x"},
     "cannot read modelDescription.xml"),
    ({"modelDescription.xml": b"", BINARY: b"x"}, "cannot read modelDescription.xml"),
    ({BINARY: b"x"}, "no modelDescription.xml"),
])
def test_plant_fmu_without_what_the_master_needs_one_line(place, capsys, members, words):
    f = place / "incomplete.fmu"
    f.write_bytes(_zip(members))
    line = _one_clean_line(capsys, ["swing", "--plant", f, "--out", place / "out",
                                    "--fmu-dir", place / "fmus", "--no-check"], str(f))
    assert words in line and line.startswith("golfrig swing: --plant "), line


def test_a_folder_as_plant_fmu_one_line(place, capsys):
    d = place / "folder.fmu"
    d.mkdir(exist_ok=True)
    _one_clean_line(capsys, ["experiment", "--plant", d, "--mapping", FIXTURES / "acme_arm.ssd",
                             "--out", place / "out", "--fmu-dir", place / "fmus"], str(d))
