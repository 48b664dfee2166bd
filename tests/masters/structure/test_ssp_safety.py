"""Untrusted SSP input: zip-slip, XML entities/DTDs, oversized archives; temp folders always removed.

Each bad input must give one clear line naming the file, the element or entry, and the problem;
nothing may be written outside the extraction folder, and that folder must be gone afterwards.
"""

from __future__ import annotations

import stat
import tempfile
import zipfile
from pathlib import Path

import pytest

from escmrac.masters.structure.reader import SspError, check_system, open_system
from escmrac.masters.structure.safety import Limits, extract_archive, parse_xml

from tiny_ssd import tiny  # a small valid .ssd text


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """Route tempfile's default folder to an empty folder we can inspect."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def make_zip(path: Path, entries: dict[str, bytes], symlinks: dict[str, str] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
        for name, target in (symlinks or {}).items():
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, target)
    return path


def one_line_error(path, **kwargs) -> str:
    with pytest.raises(SspError) as err:
        with open_system(path, **kwargs):
            pass
    message = str(err.value)
    assert "\n" not in message
    return message


# -- zip-slip ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "evil",
    [
        "../evil.txt",
        "resources/../../evil.txt",
        "/tmp/evil.txt",
        "C:/evil.txt",
        "resources\\..\\..\\evil.txt",
    ],
)
def test_entry_escaping_the_extraction_folder(tmp_path, private_tmp, evil):
    archive = make_zip(tmp_path / "slip.ssp", {"SystemStructure.ssd": tiny().encode(), evil: b"owned"})
    message = one_line_error(archive)
    assert str(archive) in message and repr(evil) in message
    assert not (tmp_path / "evil.txt").exists() and not Path("/tmp/evil.txt").exists()
    assert list(private_tmp.iterdir()) == []  # extraction folder removed


def test_symlink_entry_is_refused(tmp_path, private_tmp):
    archive = make_zip(
        tmp_path / "link.ssp", {"SystemStructure.ssd": tiny().encode()}, {"resources/A.fmu": "/etc/passwd"}
    )
    assert "symbolic links are not allowed" in one_line_error(archive)
    assert list(private_tmp.iterdir()) == []


def test_entry_under_a_symlinked_folder_of_the_destination_is_refused(tmp_path):
    """Defence in depth: a destination that already holds a symlink (not one made by the archive)
    cannot redirect an entry out of it; nothing is written where the link points."""
    outside, dest = tmp_path / "outside", tmp_path / "dest"
    outside.mkdir()
    dest.mkdir()
    (dest / "resources").symlink_to(outside)
    archive = make_zip(
        tmp_path / "a.ssp", {"SystemStructure.ssd": tiny().encode(), "resources/x.txt": b"owned"}
    )
    with pytest.raises(SspError, match="'resources/x.txt': escapes the extraction folder"):
        extract_archive(archive, dest)
    assert list(outside.iterdir()) == [] and not (dest / "SystemStructure.ssd").exists()


def test_duplicate_entry_is_refused(tmp_path):
    path = tmp_path / "dup.ssp"
    with zipfile.ZipFile(path, "w") as zf, pytest.warns(UserWarning):
        zf.writestr("SystemStructure.ssd", tiny())
        zf.writestr("SystemStructure.ssd", "<x/>")
    assert "duplicate entry name" in one_line_error(path)


def test_an_entry_repeated_with_the_same_content_extracts_once(tmp_path):
    """The Reference FMUs' Roberts.fmu lists its extra/ folder twice: one file either way."""
    path = tmp_path / "twice.zip"
    with zipfile.ZipFile(path, "w") as zf, pytest.warns(UserWarning):
        for _ in range(2):
            zf.writestr("extra/", "")
            zf.writestr("extra/a.txt", "same")
    extract_archive(path, tmp_path / "out")
    assert (tmp_path / "out" / "extra" / "a.txt").read_text() == "same"


def test_not_a_zip(tmp_path, private_tmp):
    path = tmp_path / "plain.ssp"
    path.write_text(tiny())
    assert "not a valid zip archive" in one_line_error(path)
    assert list(private_tmp.iterdir()) == []


def test_archive_without_ssd(tmp_path):
    path = make_zip(tmp_path / "empty.ssp", {"resources/readme.txt": b"x"})
    assert "archive has no SystemStructure.ssd at its root" in one_line_error(path)


# -- sizes ---------------------------------------------------------------------------------------


def test_zip_bomb_stops_at_the_entry_limit(tmp_path, private_tmp):
    bomb = make_zip(
        tmp_path / "bomb.ssp", {"SystemStructure.ssd": tiny().encode(), "resources/A.fmu": bytes(3 * 2**20)}
    )
    assert bomb.stat().st_size < 20_000  # 3 MiB of zeros deflate to a few kB
    message = one_line_error(bomb, limits=Limits(entry_bytes=2**20))
    assert "'resources/A.fmu': decompresses to more than 1048576 bytes" in message
    assert list(private_tmp.iterdir()) == []


def test_total_size_limit(tmp_path):
    entries = {
        "SystemStructure.ssd": tiny().encode(),
        **{f"resources/{i}.bin": bytes(600_000) for i in range(3)},
    }
    archive = make_zip(tmp_path / "big.ssp", entries)
    assert "entries decompress to more than 1000000 bytes" in one_line_error(
        archive, limits=Limits(total_bytes=10**6)
    )


def test_archive_size_and_entry_count_limits(tmp_path):
    archive = make_zip(tmp_path / "many.ssp", {"SystemStructure.ssd": tiny().encode(), "a": b"1", "b": b"2"})
    assert "above the limit of 100" in one_line_error(archive, limits=Limits(archive_bytes=100))
    assert "3 entries, above the limit of 2" in one_line_error(archive, limits=Limits(entries=2))


def test_oversized_xml(tmp_path):
    path = tmp_path / "huge.ssd"
    path.write_text(tiny())
    assert "larger than the limit of 1000 bytes" in one_line_error(path, limits=Limits(xml_bytes=1000))


def test_extract_writes_only_inside_dest(tmp_path):
    archive = make_zip(tmp_path / "ok.zip", {"a/b/c.txt": b"c", "d.txt": b"d"})
    dest = tmp_path / "dest"
    dest.mkdir()
    extract_archive(archive, dest)
    assert sorted(p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()) == [
        "a/b/c.txt",
        "d.txt",
    ]


def test_temp_folder_removed_after_success_and_after_an_error(built_ssp, private_tmp):
    with open_system(built_ssp) as system:
        extracted = system.components["Plant"].fmu_path
        assert extracted.is_file() and private_tmp in extracted.parents
    assert list(private_tmp.iterdir()) == []
    with pytest.raises(RuntimeError):
        with open_system(built_ssp):
            raise RuntimeError("the caller fails inside the block")
    assert list(private_tmp.iterdir()) == []


# -- XML entities and DTDs -------------------------------------------------------------------------


def with_doctype(text: str, doctype: str) -> str:
    head, rest = text.split("\n", 1)
    return f"{head}\n{doctype}\n{rest}"


def test_external_entity_is_refused_and_never_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET")
    doctype = f'<!DOCTYPE ssd:SystemStructureDescription [<!ENTITY leak SYSTEM "file://{secret}">]>'
    text = with_doctype(tiny(), doctype).replace(
        '<ssd:System name="tiny">', '<ssd:System name="tiny" description="&leak;">'
    )
    path = tmp_path / "xxe.ssd"
    path.write_text(text)
    message = one_line_error(path)
    assert str(path) in message and "DOCTYPE/ENTITY declarations are not allowed" in message
    assert "TOP-SECRET" not in message


def test_entity_expansion_bomb_is_refused(tmp_path):
    lol = "".join(f'<!ENTITY l{i} "{"&l%d;" % (i - 1) * 10 if i else "lol"}">' for i in range(10))
    text = with_doctype(tiny(), f"<!DOCTYPE ssd:SystemStructureDescription [{lol}]>")
    path = tmp_path / "lol.ssd"
    path.write_text(text.replace('name="tiny">', 'name="tiny" description="&l9;">', 1))
    assert "not allowed" in one_line_error(path)


def test_doctype_is_refused_even_far_into_the_file():
    # A DOCTYPE after a long comment slips past the quick byte scan; the parsed tree's DTD is checked too.
    data = b'<?xml version="1.0"?>\n<!--' + b"x" * 70_000 + b'-->\n<!DOCTYPE a SYSTEM "a.dtd">\n<a/>'
    with pytest.raises(SspError, match="DOCTYPE declarations are not allowed"):
        parse_xml(data, "far.xml")


def test_entity_in_parameter_file_names_that_file(tmp_path):
    (tmp_path / "p.ssv").write_text(
        '<?xml version="1.0"?>\n<!DOCTYPE ssv:ParameterSet [<!ENTITY v "1">]>\n'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        'version="1.0" '
        'name="x"><ssv:Parameters><ssv:Parameter name="k"><ssv:Real value="&v;"/></ssv:Parameter>'
        "</ssv:Parameters></ssv:ParameterSet>\n"
    )
    text = tiny(
        a_extra='<ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv"/></ssd:ParameterBindings>'
    )
    path = tmp_path / "s.ssd"
    path.write_text(text)
    message = one_line_error(path)
    assert f"{tmp_path}/p.ssv" in message and "not allowed" in message


def test_doctype_in_an_fmu_model_description_is_a_problem(tmp_path, make_system):
    ssd = make_system()
    fmu = ssd.parent / "resources" / "Plant.fmu"
    with zipfile.ZipFile(fmu) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    md = entries["modelDescription.xml"].decode()
    entries["modelDescription.xml"] = with_doctype(
        md, '<!DOCTYPE fmiModelDescription [<!ENTITY e "x">]>'
    ).encode()
    make_zip(fmu, entries)
    with open_system(ssd) as system:
        problems = check_system(system)
    assert len(problems) == 1
    assert (
        "ssd:Component 'Plant'" in problems[0]
        and "modelDescription.xml" in problems[0]
        and "not allowed" in problems[0]
    )


def test_sources_must_stay_inside_the_archive(tmp_path, private_tmp):
    text = tiny().replace('source="resources/A.fmu"', 'source="resources/%2E%2E/%2E%2E/A.fmu"')
    archive = make_zip(tmp_path / "out.ssp", {"SystemStructure.ssd": text.encode()})
    with open_system(archive) as system:
        assert any("points outside the archive" in p for p in system.problems)
    assert list(private_tmp.iterdir()) == []


def test_the_default_limits_are_the_documented_ones():
    """docs/ssp.md ("Untrusted input"), typed in: archive 512 MiB, 4096 entries, one entry 256 MiB
    decompressed, all entries 1 GiB, one XML file 16 MiB."""
    from escmrac.masters.structure.safety import DEFAULT_LIMITS

    mib = 1024 * 1024
    assert (
        DEFAULT_LIMITS.archive_bytes,
        DEFAULT_LIMITS.entries,
        DEFAULT_LIMITS.entry_bytes,
        DEFAULT_LIMITS.total_bytes,
        DEFAULT_LIMITS.xml_bytes,
    ) == (512 * mib, 4096, 256 * mib, 1024 * mib, 16 * mib)
    assert Limits() == DEFAULT_LIMITS
    import inspect

    for reader in (open_system, extract_archive):  # what a run and `escmrac validate` use
        assert inspect.signature(reader).parameters["limits"].default == DEFAULT_LIMITS, reader
