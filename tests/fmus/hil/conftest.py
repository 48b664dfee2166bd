"""Fixtures of the HIL tests."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="module")
def hil_key(tmp_path_factory):
    """Both ends read the key of protocol version 2 from $ESCMRAC_HIL_KEY_FILE (children inherit it).

    For the modules of HIL runs (``pytestmark = pytest.mark.usefixtures("hil_key")``): one key per module.
    """
    from escmrac.fmus.hil import protocol as proto

    path = proto.make_key(tmp_path_factory.mktemp("key") / "hil.key")
    old = os.environ.get(proto.KEY_ENV)
    os.environ[proto.KEY_ENV] = str(path)
    yield path
    if old is None:
        del os.environ[proto.KEY_ENV]
    else:
        os.environ[proto.KEY_ENV] = old
