"""The master takes any FMU: String, Integer and Boolean connections and start values.

Two small FMUs are built here the way a third party builds them (plain ``pythonfmu`` slaves,
``pythonfmu``'s own builder, nothing of escmrac), connected by an SSD with String, Integer and
Boolean connectors, and run through ``escmrac run`` with the default recording. Each FMU must
give what fmpy gives when it is driven alone with the same inputs; the String passes through
unchanged and is recorded as text (CSV and NPZ), as asked with ``--record`` too.
"""

from __future__ import annotations

import csv
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from escmrac import cli

H = 0.1
STEPS = 10

#: Counts its steps and labels them: String, Integer and Boolean outputs, a String parameter.
LABELER = """
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, String


class Labeler(Fmi2Slave):
    author = "a third party"
    description = "labels its steps"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.prefix = "step "
        self.count = 0
        self.even = True
        self.label = "none yet"
        self.register_variable(String("prefix", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.tunable))
        self.register_variable(Integer("count", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("even", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(String("label", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        self.count += 1
        self.even = self.count % 2 == 0
        self.label = f"{self.prefix}{self.count} \\u00e9"  # not only ASCII
        return True
"""

#: Uses what it is given: String, Integer and Boolean inputs; passes the String on.
CONSUMER = """
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String


class Consumer(Fmi2Slave):
    author = "a third party"
    description = "uses a label, a count and a flag"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.text = ""
        self.n = 0
        self.flag = False
        self.gain = 2
        self.y = 0.0
        self.length = 0
        self.echo = ""
        self.flipped = False
        self.register_variable(String("text", causality=Fmi2Causality.input,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(Integer("n", causality=Fmi2Causality.input,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.input,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(Integer("gain", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("length", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(String("echo", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("flipped", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        self.length = len(self.text)
        self.echo = self.text
        self.flipped = not self.flag
        self.y = self.gain * self.n + (0.5 * self.length if self.flag else 0.0)
        return True
"""

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="labels">
  <ssd:System name="labels">
    <ssd:Elements>
      <ssd:Component name="Labeler" source="resources/Labeler.fmu">
        <ssd:Connectors>
          <ssd:Connector name="count" kind="output"><ssc:Integer/></ssd:Connector>
          <ssd:Connector name="even" kind="output"><ssc:Boolean/></ssd:Connector>
          <ssd:Connector name="label" kind="output"><ssc:String/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="labeler">
                <ssv:Parameters>
                  <ssv:Parameter name="prefix"><ssv:String value="k = "/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="Consumer" source="resources/Consumer.fmu">
        <ssd:Connectors>
          <ssd:Connector name="text" kind="input"><ssc:String/></ssd:Connector>
          <ssd:Connector name="n" kind="input"><ssc:Integer/></ssd:Connector>
          <ssd:Connector name="flag" kind="input"><ssc:Boolean/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="length" kind="output"><ssc:Integer/></ssd:Connector>
          <ssd:Connector name="echo" kind="output"><ssc:String/></ssd:Connector>
          <ssd:Connector name="flipped" kind="output"><ssc:Boolean/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="Labeler" startConnector="label"
                      endElement="Consumer" endConnector="text"/>
      <ssd:Connection startElement="Labeler" startConnector="count" endElement="Consumer" endConnector="n"/>
      <ssd:Connection startElement="Labeler" startConnector="even" endElement="Consumer" endConnector="flag"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="{stop}"/>
</ssd:SystemStructureDescription>
"""


@pytest.fixture(scope="module")
def labels_ssp(tmp_path_factory) -> Path:
    from pythonfmu.builder import FmuBuilder

    src = tmp_path_factory.mktemp("third_party_src")
    fmus = tmp_path_factory.mktemp("third_party_fmus")
    for name, text in (("Labeler", LABELER), ("Consumer", CONSUMER)):
        script = src / f"{name.lower()}.py"
        script.write_text(textwrap.dedent(text))
        FmuBuilder.build_FMU(script, dest=fmus)
    ssp = tmp_path_factory.mktemp("third_party_ssp") / "labels.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD.format(stop=STEPS * H))
        for name in ("Labeler", "Consumer"):
            zf.write(fmus / f"{name}.fmu", f"resources/{name}.fmu")
    return ssp


def _slave(path: Path, name: str):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(path)
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=extract(path),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    return slave, {v.name: v.valueReference for v in md.modelVariables}


def fmpy_reference(ssp: Path, tmp: Path) -> dict[str, list]:
    """Each FMU driven alone through fmpy: the Labeler with its parameter, the Consumer with the
    Labeler's outputs at the start of each step (the Labeler's outputs have no direct
    feedthrough, so the master's Gauss-Seidel rule steps the Consumer first: docs/master.md)."""
    with zipfile.ZipFile(ssp) as zf:
        zf.extractall(tmp)
    lab, lv = _slave(tmp / "resources" / "Labeler.fmu", "Labeler")
    con, cv = _slave(tmp / "resources" / "Consumer.fmu", "Consumer")
    rows: dict[str, list] = {
        k: []
        for k in (
            "Labeler.count",
            "Labeler.even",
            "label",
            "Consumer.y",
            "Consumer.length",
            "Consumer.flipped",
            "echo",
        )
    }
    for s in (lab, con):
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    lab.setString([lv["prefix"]], ["k = "])

    def exchange():
        (count,) = lab.getInteger([lv["count"]])
        (even,) = lab.getBoolean([lv["even"]])
        (label,) = lab.getString([lv["label"]])
        label = label.decode("utf-8")  # fmpy: bytes out, str in
        con.setInteger([cv["n"]], [count])
        con.setBoolean([cv["flag"]], [even])
        con.setString([cv["text"]], [label])
        return count, even, label

    def sample(count, even, label):
        rows["Labeler.count"].append(count)
        rows["Labeler.even"].append(even)
        rows["label"].append(label)
        rows["Consumer.y"].append(con.getReal([cv["y"]])[0])
        rows["Consumer.length"].append(con.getInteger([cv["length"]])[0])
        rows["Consumer.flipped"].append(con.getBoolean([cv["flipped"]])[0])
        (echo,) = con.getString([cv["echo"]])
        rows["echo"].append(echo.decode() if isinstance(echo, bytes) else echo)

    exchange()
    for s in (lab, con):
        s.exitInitializationMode()
    sample(*exchange())
    for k in range(STEPS):
        exchange()
        con.doStep(k * H, H)
        lab.doStep(k * H, H)
        sample(*exchange())
    for s in (lab, con):
        s.terminate()
        s.freeInstance()
    return rows


def test_string_integer_boolean_ports_run_and_agree_with_fmpy(labels_ssp, tmp_path):
    out = tmp_path / "run"
    assert (
        cli.main(["run", str(labels_ssp), "--step-size", str(H), "--output", str(out), "--quiet", "--csv"])
        == 0
    )
    with open(out / "results.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == STEPS + 1
    want = fmpy_reference(labels_ssp, tmp_path / "fmpy")
    for name in ("Labeler.count", "Labeler.even", "Consumer.y", "Consumer.length", "Consumer.flipped"):
        got = np.array([float(row[name]) for row in table])
        assert np.array_equal(got, np.array(want[name], dtype=float)), name
    # the label reached the Consumer unchanged (one step later: it is stepped first)
    assert want["label"][-1] == f"k = {STEPS} \u00e9" and want["echo"][-1] == want["label"][-2]
    assert [int(float(r["Consumer.length"])) for r in table] == [0] + [len(s) for s in want["label"][:-1]]
    # the Strings are recorded as text: the CSV's cells and the NPZ's columns
    assert [r["Labeler.label"] for r in table] == want["label"]
    assert [r["Consumer.echo"] for r in table] == want["echo"]
    with np.load(out / "results.npz") as npz:
        assert npz["Labeler.label"].tolist() == want["label"]


def test_string_values_pass_through_the_execution_unchanged(labels_ssp):
    from escmrac.masters.cosim.execution import Execution
    from escmrac.masters.structure import reader

    with reader.open_system(labels_ssp) as system:
        ex = Execution(
            system,
            step_size=H,
            stop_time=STEPS * H,
            record=["Consumer.y"],
            start_values={"Labeler.prefix": "étape "},
        )
        try:
            ex.initialize()
            for _ in range(3):
                ex.step()
            assert ex.value("Labeler.label") == "étape 3 \u00e9"
        finally:
            ex.close()


def test_recording_a_string_on_request(labels_ssp, tmp_path):
    code = cli.main(
        [
            "run",
            str(labels_ssp),
            "--step-size",
            str(H),
            "--output",
            str(tmp_path),
            "--quiet",
            "--record",
            "Consumer.y",
            "Consumer.echo",
            "--csv",
        ]
    )
    assert code == 0
    with open(tmp_path / "results.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == ["time", "Consumer.y", "Consumer.echo"]
    assert table[-1]["Consumer.echo"] == f"k = {STEPS - 1} \u00e9"
