"""Golden payloads: every message of the current VERSION decodes and re-encodes byte-identically."""

import pytest

from schemas import REGISTRY
from schemas.codec import decode, decode_body, encode, encoding_for
from tests.contract.examples import EXAMPLES, GOLDEN_DIR, golden_path

SCHEMAS = sorted(REGISTRY.values(), key=lambda c: c.SCHEMA)


def test_every_registered_message_has_an_example():
    assert set(REGISTRY.values()) == set(EXAMPLES)


@pytest.mark.parametrize("cls", SCHEMAS, ids=lambda c: c.SCHEMA)
def test_golden_payload_decodes_and_reencodes_identically(cls):
    golden = golden_path(cls).read_bytes()
    msg = decode(golden, encoding_for(cls), cls)
    assert msg == EXAMPLES[cls]
    assert encode(msg)[0] == golden


@pytest.mark.parametrize("cls", SCHEMAS, ids=lambda c: c.SCHEMA)
def test_example_encoding_names_schema_and_version(cls):
    _payload, encoding = encode(EXAMPLES[cls])
    assert encoding == f"application/msgpack;{cls.SCHEMA}/{cls.VERSION}"
    assert decode_body(_payload, cls) == EXAMPLES[cls]


LEGACY = sorted((GOLDEN_DIR / "legacy").glob("*.msgpack"))


@pytest.mark.parametrize("path", LEGACY, ids=lambda p: p.name)
def test_payloads_of_earlier_revisions_still_decode(path):
    """A payload from before an optional field was added (same VERSION) decodes with the defaults."""
    schema, version = path.name.split(".v")[0], int(path.name.split(".v")[1].split(".")[0])
    cls = REGISTRY[schema]
    assert cls.VERSION == version
    msg = decode(path.read_bytes(), encoding_for(cls), cls)
    assert isinstance(msg, cls)
