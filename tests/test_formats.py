"""The estimate message has one layout (sim/target_estimate.py, docs/dissertation.md#estimate-message):
no other module writes its widths as numbers or reads a message or a packet by numeric slices, and
its two forms carry an estimate as the layout says."""

from __future__ import annotations

import ast
import pathlib

import numpy as np
import pytest

from uav_pursuit_env.sim import target_estimate as te

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "uav_pursuit_env"
DEFINING = PACKAGE / "sim" / "target_estimate.py"

#: The layout's widths: the message, the packet part, the covariance's entries and its factor's.
WIDTHS = {te.ESTIMATE_MESSAGE_DIM, te.ESTIMATE_PACKET_DIM, te.TRACK_DIM**2, te.TRACK_DIM * (te.TRACK_DIM + 1) // 2}
#: Names under which messages and link packets travel through the code.
MESSAGE_NAMES = {"msg", "message", "messages", "packet", "packets", "factor"}


def _numeric(node: ast.AST | None) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) is int or (
        isinstance(node, ast.UnaryOp) and isinstance(node.operand, ast.Constant))


def literal_formats(path: pathlib.Path) -> list[str]:
    """The layout's widths written as numbers, and multi-axis subscripts of messages or packets whose
    last index is a number or a slice with a numeric bound (``msg[..., :9]``), as ``file:line: code``."""
    hits = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Constant) and type(node.value) is int and node.value in WIDTHS:
            hits.append(f"{path.name}:{node.lineno}: {node.value}")
        if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Tuple):
            value = node.value
            name = value.id if isinstance(value, ast.Name) else value.attr if isinstance(value, ast.Attribute) else None
            last = node.slice.elts[-1]
            bounds = [last.lower, last.upper] if isinstance(last, ast.Slice) else [last]
            if name in MESSAGE_NAMES and any(_numeric(b) for b in bounds):
                hits.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
    return hits


def test_no_message_width_or_slice_outside_the_layout():
    files = [p for p in PACKAGE.rglob("*.py") if p != DEFINING]
    files += list((ROOT / "baselines").rglob("*.py")) + [ROOT / "train.py"]
    hits = [h for p in files if p.exists() for h in literal_formats(p)]
    assert not hits, ("estimate-message widths or slices written as numbers (read them from "
                      "sim/target_estimate.py):\n" + "\n".join(hits))


def test_the_format_check_finds_literals(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text("def f(msg, packets, te):\n    n = 1 + 9 + 81\n"
                      "    return msg[..., :9], packets[..., 10:], msg[..., te.MESSAGE_MEAN], 54\n")
    hits = literal_formats(sample)
    assert len(hits) == 4 and "81" in hits[0] and "msg[..., :9]" in hits[1] and "10:" in hits[2] and "54" in hits[3]


def test_the_widths_follow_from_the_track_state():
    k = te.TRACK_DIM
    assert (te.TRACK_POSITION.stop, te.TRACK_VELOCITY.stop) == (te.TRACK_VELOCITY.start, te.TRACK_INPUT.start) == (3, 6)
    assert te.ESTIMATE_MESSAGE_DIM == k + k * (k + 1) // 2
    assert te.ESTIMATE_PACKET_DIM == 1 + k + k * k
    assert te.MESSAGE_MEAN_SCALE.shape == te.MESSAGE_SPREAD_SCALE.shape == (k,)


def _estimates(rng, shape):
    """Means and covariances well inside a message's range."""
    A = 0.1 * rng.normal(size=shape + (te.TRACK_DIM, te.TRACK_DIM))
    D = np.diag(te.MESSAGE_SPREAD_SCALE)
    P = D @ (A @ np.swapaxes(A, -1, -2) + 0.01 * np.eye(te.TRACK_DIM)) @ D
    return rng.uniform(-0.5, 0.5, shape + (te.TRACK_DIM,)) * te.MESSAGE_MEAN_SCALE, P


def test_a_packet_carries_an_estimate_bit_for_bit():
    rng = np.random.default_rng(3)
    mean, cov = _estimates(rng, (2, 3))
    held = np.array([[True, False, True], [False, True, True]])
    packets = te.pack_estimates(held, mean, cov)
    assert packets.shape == (2, 3, te.ESTIMATE_PACKET_DIM)
    got_held, got_mean, got_cov = te.unpack_estimates(packets)
    np.testing.assert_array_equal(got_held, held)
    np.testing.assert_array_equal(got_mean, mean)
    np.testing.assert_array_equal(got_cov, cov)


def test_a_message_holds_the_scaled_mean_and_factor_where_the_layout_says():
    rng = np.random.default_rng(4)
    mean, cov = _estimates(rng, (5,))
    msg = te.encode_estimate(mean, cov, np.ones(5, dtype=bool))
    np.testing.assert_allclose(msg[:, te.MESSAGE_MEAN] * te.MESSAGE_MEAN_SCALE, mean, rtol=1e-15)
    L = np.zeros((5, te.TRACK_DIM, te.TRACK_DIM))
    L[:, *np.tril_indices(te.TRACK_DIM)] = msg[:, te.MESSAGE_FACTOR]
    L = L * te.MESSAGE_SPREAD_SCALE[:, None]
    np.testing.assert_allclose(L @ np.swapaxes(L, -1, -2), cov, rtol=1e-6)


@pytest.mark.parametrize("extra", [0, 7])
def test_a_message_is_read_from_a_wider_channel(extra):
    rng = np.random.default_rng(5)
    mean, cov = _estimates(rng, (3,))
    msg = te.encode_estimate(mean, cov, np.ones(3, dtype=bool))
    wide = np.concatenate((msg, np.full((3, extra), 0.5)), axis=-1)
    for a, b in zip(te.decode_estimate(wide), te.decode_estimate(msg)):
        np.testing.assert_array_equal(a, b)
