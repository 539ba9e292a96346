import numpy as np
import pytest

from evofarm.common.ctrnn import CTRNNShape
from evofarm.common.errors import ValidationError
from evofarm.common.genome import Genome, layout_id


@pytest.fixture
def template():
    return CTRNNShape(3, 2, 2).template(layout_id({"test": 1}))


def test_random_genome_is_uniform_within_bounds(template, rng):
    g = template.random(rng)
    assert len(g) == template.lo.size
    assert np.all(g.values >= g.lo) and np.all(g.values <= g.hi)
    many = np.array([template.random(rng).values for _ in range(400)])
    # tau loci are uniform on [1, 100]: mean 50.5, sd 28.6 -> the mean of 400 is within 5 sd (7.1)
    assert abs(many[:, 0].mean() - 50.5) < 7.2


def test_wire_and_plain_round_trips_are_exact(template, rng):
    g = template.random(rng)
    assert template.from_wire(g.to_wire()) == g
    assert template.from_wire(g.to_plain()) == g
    assert len(g.to_wire()["values"]) == 8 * len(g)
    assert np.frombuffer(g.to_wire()["values"], "<f8").tolist() == g.values.tolist()  # little-endian on any machine
    assert all(type(v) is float for v in g.to_plain()["values"])
    back = template.from_wire(g.to_wire())
    back.values[0] += 1.0  # the genome owns its values: the message's buffer is not shared
    assert template.from_wire(g.to_wire()) == g


def _bytes(values):
    return np.asarray(values, "<f8").tobytes()


@pytest.mark.parametrize(
    "mangle, message",
    [
        (lambda w: {**w, "values": w["values"][:-1]}, "loci"),
        (lambda w: {**w, "values": w["values"] + [0.0]}, "loci"),
        (lambda w: {**w, "layout": "other"}, "layout"),
        (lambda w: {**w, "values": [float("nan")] + w["values"][1:]}, "not finite"),
        (lambda w: {**w, "values": [float("inf")] + w["values"][1:]}, "not finite"),
        (lambda w: {**w, "values": [1000.0] + w["values"][1:]}, "outside"),
        (lambda w: {**w, "values": ["x"] + w["values"][1:]}, "numbers"),
        (lambda w: {**w, "values": [True] + w["values"][1:]}, "numbers"),
        (lambda w: {**w, "values": "abc"}, "list"),
        (lambda w: {**w, "values": _bytes(w["values"])[:-8]}, "bytes"),
        (lambda w: {**w, "values": _bytes(w["values"]) + b"x"}, "bytes"),
        (lambda w: {**w, "values": _bytes([float("nan")] + w["values"][1:])}, "not finite"),
        (lambda w: {**w, "values": _bytes(w["values"][:-1] + [-1e300])}, "outside"),
        (lambda w: {"values": w["values"]}, "layout"),
        (lambda w: [1, 2, 3], "map"),
    ],
)
def test_received_genome_is_validated(template, rng, mangle, message):
    wire = template.random(rng).to_plain()
    with pytest.raises(ValidationError, match=message):
        template.from_wire(mangle(wire))


def test_layout_id_depends_on_description_only():
    assert layout_id({"a": 1, "b": [1, 2]}) == layout_id({"b": [1, 2], "a": 1})
    assert layout_id({"a": 1}) != layout_id({"a": 2})


def test_a_genome_whose_bounds_do_not_match_its_values_is_refused():
    with pytest.raises(ValueError, match="values have 3 loci, lo 3, hi 2, mutable 3"):
        Genome(np.zeros(3), np.zeros(3), np.zeros(2), np.ones(3, bool), "x")
