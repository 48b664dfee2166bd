"""Every FMU the build writes has its own GUID / instantiationToken: the fingerprint of its
modelDescription without the token (escmrac.fmus.slaves.base.model_fingerprint), so the Python,
native FMI 2.0 and native FMI 3.0 variants of one model differ and a host that caches FMUs by
GUID (libcosim) never runs one in place of another."""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree as ET

from escmrac.fmus.slaves.base import model_fingerprint


def _token(path) -> tuple[str, ET.Element]:
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return root.get("guid") or root.get("instantiationToken"), root


def _every_fmu(built_fmus, native_fmus) -> dict[str, object]:
    fmus = {f"python/{name}": path for name, path in built_fmus.items()}
    fmus.update({f"native/fmi{version}/{name}": path for (name, version), path in native_fmus.items()})
    return fmus


def test_no_two_fmus_of_the_build_share_a_guid(built_fmus, native_fmus):
    fmus = _every_fmu(built_fmus, native_fmus)
    owners: dict[str, list[str]] = {}
    for label, path in fmus.items():
        owners.setdefault(_token(path)[0], []).append(label)
    shared = {token: labels for token, labels in owners.items() if len(labels) > 1}
    assert not shared, shared
    assert len(owners) == len(fmus) > len(native_fmus) >= 16  # 8 models, FMI 2.0 and 3.0


def test_each_guid_is_the_fingerprint_of_its_model_description(built_fmus, native_fmus):
    for label, path in _every_fmu(built_fmus, native_fmus).items():
        token, root = _token(path)
        assert token == model_fingerprint(root), label


def test_the_fingerprint_changes_with_any_attribute_but_not_with_the_token_or_the_date(native_fmus):
    token, root = _token(native_fmus[("Plant", 2)])
    root.set("guid", "{00000000-0000-0000-0000-000000000000}")
    root.set("generationDateAndTime", "2000-01-01T00:00:00Z")
    assert model_fingerprint(root) == token
    root.find("CoSimulation").set("canHandleVariableCommunicationStepSize", "true")
    assert model_fingerprint(root) != token
