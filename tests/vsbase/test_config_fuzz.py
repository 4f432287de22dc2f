"""Fuzzing the configuration loader on the real experiment configurations.

``from_mapping`` (a TOML table) and ``override`` (``--set`` items) must either
return a valid configuration or raise ParameterError — never another
exception — and a configuration they return must survive the trip through
``config.toml``.
"""

import datetime
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiments.circle import CircleConfig
from experiments.replay import ReplayConfig
from experiments.visual import SquareConfig, SquareFiveBarConfig
from vsbase.errors import ParameterError
from vsbase.params import dump_toml, from_mapping, override, parse_assignment, to_mapping, valid_keys

CONFIGS = [SquareConfig, SquareFiveBarConfig, CircleConfig, ReplayConfig]
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# what tomllib can hand us, and a little more (an API caller may pass anything)
scalars = st.one_of(
    st.booleans(), st.integers(), st.integers(-10, 10),
    st.sampled_from([10**400, -10**400, 2**63, -2**63 - 1, 2**64]),  # beyond float and int64
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e4, 1e4), st.text(max_size=12), st.none(),
    st.datetimes(min_value=datetime.datetime(1970, 1, 1), max_value=datetime.datetime(2100, 1, 1)),
    st.sampled_from(["true", "false", "none", "nan", "inf", "-1", "0", "1e400", "1,2", "(1, 2)", "[0.1]", ""]),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)
# strings as --set gives them: numbers written out, and arbitrary text
set_strings = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str),
                        st.sampled_from(["1" * 400, "9" * 5000, "1e309", "-0", "0x10", "1_000"]),
                        st.text(max_size=16),
                        st.lists(st.floats(-1.0, 1.0).map(repr), max_size=4).map(",".join))


def _key(cls):
    keys = valid_keys(cls)
    tables = sorted({k.split(".")[0] for k in keys if "." in k})
    return st.one_of(st.sampled_from(keys), st.sampled_from(keys), st.sampled_from(tables),
                     st.text(max_size=12), st.sampled_from(keys).map(lambda k: k + "x"),
                     st.sampled_from(keys).map(lambda k: k.upper()))


def _nest(items):
    """``{"camera.fps": 1}`` → ``{"camera": {"fps": 1}}`` (a clash keeps the first)."""
    out: dict = {}
    for key, value in items:
        node, parts = out, key.split(".")
        ok = True
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                ok = False
                break
        if ok and parts[-1] not in node:
            node[parts[-1]] = value
    return out


def _check_valid(cls, cfg):
    """A returned configuration is an instance of ``cls`` and round-trips through config.toml."""
    assert isinstance(cfg, cls)
    back = from_mapping(cls, tomllib.loads(dump_toml(to_mapping(cfg))))
    assert back == cfg


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
@FUZZ
@given(data=st.data())
def test_from_mapping_returns_a_valid_config_or_raises_parameter_error(cls, data):
    items = data.draw(st.lists(st.tuples(_key(cls), values), max_size=5))
    mapping = _nest(items)
    if data.draw(st.booleans()):  # sometimes a whole table replaced by garbage
        mapping[data.draw(st.sampled_from(sorted({k.split(".")[0] for k in valid_keys(cls)})))] = \
            data.draw(values)
    try:
        cfg = from_mapping(cls, mapping, base=cls())
    except ParameterError as exc:
        assert str(exc)  # a message, naming something
        return
    _check_valid(cls, cfg)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
@FUZZ
@given(data=st.data())
def test_override_returns_a_valid_config_or_raises_parameter_error(cls, data):
    n = data.draw(st.integers(1, 4))
    assignments = {data.draw(_key(cls)): data.draw(st.one_of(set_strings, values)) for _ in range(n)}
    try:
        cfg = override(cls(), assignments)
    except ParameterError as exc:
        msg = str(exc)
        # the message names one of the keys it was given (or the table / file)
        heads = [str(k).split(".")[0].lower() for k in assignments]
        assert any(h and h in msg.lower() for h in heads) or "unknown key" in msg
        return
    _check_valid(cls, cfg)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
@FUZZ
@given(data=st.data())
def test_one_table_value_of_any_type(cls, data):
    # one valid key given any TOML value: coerced and validated, or refused naming that key
    key = data.draw(st.sampled_from(valid_keys(cls)))
    value = data.draw(st.one_of(scalars, values))
    try:
        cfg = from_mapping(cls, _nest([(key, value)]), base=cls())
    except ParameterError as exc:
        assert key.split(".")[-1] in str(exc) or key.split(".")[0] in str(exc), (key, value, str(exc))
        return
    _check_valid(cls, cfg)


@FUZZ
@given(text=st.text(max_size=30))
def test_parse_assignment_never_crashes(text):
    try:
        key, value = parse_assignment(text)
    except ParameterError:
        return
    assert key and "=" in text


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
@FUZZ
@given(data=st.data())
def test_a_valid_value_for_one_key_is_accepted_or_refused_with_that_key(cls, data):
    # numbers near the defaults: whatever the outcome, an error names the key that was set
    key = data.draw(st.sampled_from(valid_keys(cls)))
    value = data.draw(st.one_of(st.floats(-1e3, 1e3).map(repr), st.integers(-5, 1000).map(str),
                                st.sampled_from(["true", "false"])))
    try:
        cfg = override(cls(), {key: value})
    except ParameterError as exc:
        msg = str(exc)
        assert key in msg or key.split(".")[-1] in msg, (key, value, msg)
        return
    _check_valid(cls, cfg)
