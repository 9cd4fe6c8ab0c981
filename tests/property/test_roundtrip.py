"""Every wire message survives encode -> decode unchanged, for many drawn values of every schema.

Each schema's test counts its successful round trips and checks that every field took more than one
value, so a strategy that always draws invalid (or always the same) messages fails instead of passing
without testing anything. The last tests break the codec on purpose and show the property catching it.
"""

from __future__ import annotations

from collections.abc import Callable

import msgpack
import pytest
from hypothesis import HealthCheck, Phase, given, settings

from schemas import REGISTRY
from schemas.base import Message
from schemas.codec import decode, encode
from schemas.perception import Observation
from tests.contract.examples import EXAMPLES
from tests.strategies import message_strategy, single_valued

SCHEMAS = sorted(REGISTRY.values(), key=lambda c: c.SCHEMA)
MIN_ROUNDTRIPS = 20
"""Successful round trips each schema must reach (the profiles draw 40 or 60 examples)."""

Encoder = Callable[[Message], tuple[bytes, str]]


def roundtrips(cls: type[Message], encoder: Encoder = encode, config: settings | None = None) -> list[Message]:
    """Round-trip drawn ``cls`` messages through ``encoder`` and ``decode``; the messages that came back equal."""
    done: list[Message] = []

    @given(msg=message_strategy(cls))
    def check(msg: Message) -> None:
        payload, encoding = encoder(msg)
        assert decode(payload, encoding, cls) == msg
        done.append(msg)

    (config(check) if config is not None else check)()
    return done


def stuck_fields(cls: type[Message], messages: list[Message]) -> list[str]:
    """Fields of ``cls`` that held a single value over ``messages`` although they may take several."""
    stuck = []
    for name, info in cls.model_fields.items():
        values = {repr(getattr(m, name)) for m in messages}
        if len(values) < 2 and not single_valued(info):
            stuck.append(name)
    return stuck


@pytest.mark.parametrize("cls", SCHEMAS, ids=lambda c: c.SCHEMA)
def test_roundtrip(cls):
    done = roundtrips(cls)
    assert len(done) >= MIN_ROUNDTRIPS, f"{cls.SCHEMA}: only {len(done)} round trips"
    assert stuck_fields(cls, done) == [], f"{cls.SCHEMA}: the strategy never varies these fields"


def test_every_schema_has_a_strategy_and_an_example():
    """The parametrisation covers the whole registry (a new schema is round-tripped without a new line here)."""
    assert {c.SCHEMA for c in SCHEMAS} == set(REGISTRY)
    assert set(REGISTRY.values()) <= set(EXAMPLES)


# --- tests of the test: a codec broken on purpose is caught ------------------------------------------------

_QUICK = settings(max_examples=40, phases=[Phase.generate], suppress_health_check=list(HealthCheck), database=None)


def _dropping(field: str) -> Encoder:
    """An encoder that loses ``field`` on the wire (the decoder then falls back to its default)."""
    def encoder(msg: Message) -> tuple[bytes, str]:
        payload, encoding = encode(msg)
        body = msgpack.unpackb(payload)
        body.pop(field, None)
        return msgpack.packb(body, use_bin_type=True), encoding  # type: ignore[return-value]
    return encoder


def test_a_codec_that_drops_an_optional_field_fails_the_roundtrip():
    with pytest.raises(AssertionError):
        roundtrips(Observation, _dropping("scan"), _QUICK)  # a default exists: decoding succeeds, the message differs


def test_a_codec_that_drops_a_required_field_fails_the_roundtrip():
    from schemas.codec import DecodeError

    with pytest.raises(DecodeError):
        roundtrips(Observation, _dropping("sector_free_m"), _QUICK)


def test_a_strategy_stuck_on_the_example_is_reported():
    example = EXAMPLES[Observation]
    assert set(stuck_fields(Observation, [example] * 30)) == set(Observation.model_fields)


def test_the_ci_profile_draws_the_same_examples_every_run():
    ci = settings.get_profile("ci")
    assert ci.derandomize and ci.max_examples >= MIN_ROUNDTRIPS
