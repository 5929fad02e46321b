"""The spray tests' shared scene: the benchmark's plate and its ray caster (built once per module)."""
import pytest

from hhr.spray import scenarios as S
from hhr.spray.raycast import EmbreeCaster


@pytest.fixture(scope="module")
def plate():
    return S.plate()


@pytest.fixture(scope="module")
def caster(plate):
    return EmbreeCaster(plate)
