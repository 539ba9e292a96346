import numpy as np
import pytest

from evofarm.common.ctrnn import CTRNNShape, output_bias


def test_locus_count_matches_the_connectivity():
    # 16/5/10: tau 15, hidden bias 5, inputs 15x16, hidden rows 5x15, output rows 10x5
    assert CTRNNShape(16, 5, 10).n_loci == 15 + 5 + 240 + 75 + 50
    assert CTRNNShape(16, 0, 10).n_loci == 10 + 0 + 160 + 0 + 0
    assert CTRNNShape(7, 5, 9).template("x").lo.size == CTRNNShape(7, 5, 9).n_loci


@pytest.mark.parametrize("shape", [(16, 5, 10), (16, 10, 10), (7, 0, 8), (14, 9, 8), (7, 5, 9)])
def test_connectivity_follows_the_seed(shape, rng):
    s = CTRNNShape(*shape)
    net = s.decode(s.template("x").random(rng).values, np.full(s.n_out, 0.5))
    h = s.n_hidden
    assert np.all(net.w[h:, h:] == 0.0), "outputs are not connected among themselves"
    if h:
        assert np.all(net.w[:h, :] != 0.0), "hidden neurons receive from every hidden and output neuron"
        assert np.all(net.w[h:, :h] != 0.0), "outputs receive from every hidden neuron"
    assert np.all(net.v != 0.0), "every input feeds every hidden and output neuron"


@pytest.mark.parametrize("shape", [(16, 5, 10), (16, 10, 10), (7, 0, 8)])
def test_zero_state_outputs_exactly_the_initial_positions(shape, rng):
    s = CTRNNShape(*shape)
    p_init = rng.uniform(0.05, 0.95, s.n_out)
    net = s.decode(s.template("x").random(rng).values, p_init)
    o = net.outputs()
    # servo mapping lo + (o+1)/2 (hi-lo) gives p_init relative to the range
    np.testing.assert_allclose((o + 1) / 2, p_init, rtol=0, atol=1e-12)


def test_zero_weights_and_zero_input_hold_the_initial_positions(rng):
    s = CTRNNShape(16, 5, 10)
    values = s.template("x").random(rng).values
    values[s.n_neurons + s.n_hidden :] = 0.0  # every weight zero, taus and hidden biases random
    p_init = rng.uniform(0.1, 0.9, s.n_out)
    net = s.decode(values, p_init)
    for _ in range(640):
        o = net.step(np.zeros(16))
    np.testing.assert_allclose(net.y, 0.0, rtol=0, atol=1e-15)  # r theta - r theta, in one product
    np.testing.assert_allclose((o + 1) / 2, p_init, atol=1e-12)


def test_euler_step_matches_the_formula_by_hand():
    # one hidden, one output, one input; genome order: tau(h,o), bias(h), v(h,o), w_h(h<-h, h<-o), w_o(o<-h)
    s = CTRNNShape(1, 1, 1)
    values = np.array([2.0, 4.0, 0.3, 0.5, -1.0, 1.5, 2.0, -0.7])
    net = s.decode(values, np.array([0.5]))  # output bias atanh(0) = 0
    net.set_state([0.2, -0.1])
    i = 0.8
    z_h, z_o = np.tanh(0.2 + 0.3), np.tanh(-0.1 + 0.0)
    dy_h = (-0.2 + 1.5 * z_h + 2.0 * z_o + 0.5 * i) / 2.0
    dy_o = (0.1 + -0.7 * z_h + -1.0 * i) / 4.0
    out = net.step(np.array([i]))
    np.testing.assert_allclose(net.y, [0.2 + dy_h, -0.1 + dy_o], rtol=1e-15)
    np.testing.assert_allclose(out, [np.tanh(-0.1 + dy_o)], rtol=1e-15)


def test_output_bias_is_finite_at_range_ends():
    b = output_bias(np.array([0.0, 1.0, 0.5]))
    assert np.all(np.isfinite(b)) and b[0] < -5 and b[1] > 5 and b[2] == 0.0


def test_decode_refuses_wrong_lengths(rng):
    s = CTRNNShape(3, 2, 2)
    with pytest.raises(ValueError, match="loci"):
        s.decode(np.zeros(s.n_loci + 1), np.full(2, 0.5))
    with pytest.raises(ValueError, match="initial positions"):
        s.decode(np.zeros(s.n_loci), np.full(3, 0.5))


def test_an_overflowing_state_turns_into_nan_that_the_evaluation_can_see(rng):
    # tau of 1e-300 makes the Euler step overflow; an infinite state must not hide behind
    # tanh's finite outputs (the evaluation treats a non-finite output as a failed simulation).
    s = CTRNNShape(3, 2, 2)
    values = s.template("x").random(rng).values
    values[: s.n_neurons] = 1e-300
    net = s.decode(values, np.full(2, 0.5))
    with np.errstate(over="ignore", invalid="ignore"):
        outs = [net.step(np.full(3, 0.5)).copy() for _ in range(5)]
    assert not np.isfinite(outs[-1]).all()
