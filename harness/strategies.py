"""Random valid frames of stewart.dbc for the protocol tests (hypothesis, from the test
extra): each signal within its declared range on its raw grid, as the codec takes them."""

from __future__ import annotations

from hypothesis import strategies as st

from harness.signals import ADDRESSES, KINDS, specs, to_codec


def _value(spec) -> st.SearchStrategy:
    """One signal's wire number within its declared range (raw grid for integer signals)."""
    if spec.is_float:
        return st.floats(spec.minimum, spec.maximum, width=32)
    return st.integers(int(spec.raw_min), int(spec.raw_max)).map(
        lambda raw: spec.to_raw_scale.raw_to_scaled(raw, decode_choices=False)
    )


def signals_of(kind: str, node: int | None) -> st.SearchStrategy:
    """The signals of a valid frame of (kind, node), by snake_case name, as the codec takes them."""
    return st.fixed_dictionaries(
        {s.name: _value(s).map(lambda v, n=s.name: to_codec(kind, n, v)) for s in specs(kind, node)}
    )


@st.composite
def frames(draw, kinds=KINDS):
    """(kind, node, signals) of a valid frame of one of `kinds`."""
    kind, node = draw(st.sampled_from([a for a in ADDRESSES if a[0] in kinds]))
    return kind, node, draw(signals_of(kind, node))
