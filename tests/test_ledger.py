"""The numbers ledger (pjnn_sym.ledger): rounding, the tolerance by which a recorded array is
kept, its file, and what it does to a build, its C and its certificate key."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from conftest import ROOT
from pjnn_sym import codegen, ledger, pipeline
from pjnn_sym.certify import certificate_key
from pjnn_sym.errors import ValidationError
from pjnn_sym.ledger import DIGITS, TOLERANCE, quantized, recording, rounded
from pjnn_sym.pipeline import build

NAME = "cart_pendulum"


def test_rounding_and_grid_are_those_of_ten_digits():
    assert rounded(np.array([1.23456789012345, -9.87654321098e-7])).tolist() == \
        [1.234567890, -9.876543211e-07]
    table = np.array([[12.068002115, 1.2e-5], [-3.0, 7.0e-12]])
    grid = quantized(table, axis=0)
    # column 0 on a grid of 1e-8 (peak 12), column 1 of 1e-14 (peak 1.2e-5)
    assert grid[0, 0] == pytest.approx(12.06800212, abs=4e-15)
    assert grid[1, 1] == pytest.approx(7.0e-12, abs=1e-27) and grid[0, 1] == 1.2e-5
    assert np.max(np.abs(grid - table) / np.array([1e-8, 1e-14])) <= 0.5 + 1e-6
    assert quantized(np.zeros(3)).tolist() == [0.0, 0.0, 0.0]


def test_a_value_on_a_rounding_boundary_flips_and_the_ledger_keeps_it():
    """Why rounding alone cannot give the same bytes: two values 2 ulp apart on either side of a
    boundary round to neighbouring grid points. With the first as the record, the second
    recomputation keeps the recorded value bit for bit."""
    boundary = 12.068002115  # halfway between two 10-digit values
    below, above = np.nextafter(boundary, 0.0), np.nextafter(boundary, 20.0)
    assert rounded(below)[()] != rounded(above)[()]
    with recording() as first:
        recorded = rounded(np.array([below, 3.0]), name="table")
    with recording({"table": recorded}) as second:
        again = rounded(np.array([above, 3.0]), name="table")
    assert np.array_equal(again, recorded) and not second.changed
    assert 0.5 < second.margins["table"] <= TOLERANCE  # the flip: just over half a unit
    assert first.entries["table"].tolist() == recorded.tolist()


def test_beyond_the_tolerance_the_array_is_recomputed_naming_the_value():
    unit = 10.0 ** (1 - DIGITS + 1)  # of a value of magnitude 10
    recorded = np.array([[10.5, 20.25], [30.0, 40.0]])
    near = recorded + 0.9 * TOLERANCE * unit * np.array([[1, -1], [1, 0]])
    far = near.copy()
    far[1, 0] += 3 * TOLERANCE * unit
    with recording({"t": recorded}) as led:
        assert np.array_equal(quantized(near, axis=0, name="t"), recorded)
    assert not led.changed
    with recording({"t": recorded}) as led:
        value = quantized(far, axis=0, name="t")
    assert not np.array_equal(value, recorded)
    assert led.changed == [f"t[1,0]: recorded 30.0, recomputed {float(far[1, 0])!r} (difference "
                           f"{abs(far[1, 0] - 30.0):.3g}, tolerance {unit:.3g}); 1 of 4 values "
                           "differ"]
    with recording({"t": recorded[:1]}) as led:
        quantized(near, axis=0, name="t")
    assert led.changed == ["t: shape [2, 2], recorded [1, 2]"]


def test_the_record_reads_back_exactly_and_a_malformed_one_is_refused(tmp_path):
    rng = np.random.default_rng(3)
    with recording() as led:
        quantized(rng.normal(size=(7, 3)), axis=0, name="a")
        rounded(rng.normal(size=4) * 1e-9, name="b")
    data = led.dump()
    back = ledger.parse(data)
    assert set(back) == {"a", "b"}
    assert all(np.array_equal(back[k], led.entries[k]) for k in back)
    assert ledger.Ledger(entries=back).dump() == data
    (tmp_path / ledger.LEDGER_FILE).write_bytes(data)
    assert set(ledger.load(tmp_path)) == {"a", "b"} and ledger.load(tmp_path / "none") == {}
    for bad, problem in ((b"{", "is not JSON"), (b'{"format": "x"}', "is not a"),
                         (json.dumps({"format": ledger.FORMAT, "digits": DIGITS, "numbers": {
                             "a": {"shape": [3], "values": [1.0]}}}).encode(),
                          "has a malformed entry 'a'")):
        with pytest.raises(ValidationError, match=f"numbers.json: {problem}"):
            ledger.parse(bad)


@pytest.fixture(scope="module")
def cart(designs):
    return designs[NAME]


def _shifted_lqr(monkeypatch, units: float, node: int | None = None) -> None:
    """Make the build's LQR solver return ``F_η`` moved by ``units`` of the reference table's
    grid for that column (at every node, alternating in sign, or at ``node`` only): what another
    machine's kernels and step sizes do to the costate."""
    solve = pipeline.solve_tracking

    def shifted(*args, **kwargs):
        solution = solve(*args, **kwargs)
        F_eta = np.array(solution.F_eta, dtype=float)
        grid = 10.0 ** (np.floor(np.log10(np.max(np.abs(F_eta), axis=0))) - DIGITS + 1)
        if node is None:
            F_eta = F_eta + units * grid * np.where(np.arange(len(F_eta)) % 2, 1.0, -1.0)[:, None]
        else:
            F_eta[node] += units * grid
        return dataclasses.replace(solution, F_eta=F_eta)

    monkeypatch.setattr(pipeline, "solve_tracking", shifted)


def test_tables_moved_within_the_tolerance_keep_the_bytes_and_the_key(cart, builds,
                                                                      monkeypatch):
    """The certificate does not die of a last bit. The committed build reproduces the committed
    key; with the LQR costate moved by 0.4 of a unit of the last kept digit at every node (what
    another machine recomputes), the build keeps the committed numbers and so the committed C
    and key; moved by 3 units at one node, the reference table is recomputed, naming that
    value, and the C and the key change."""
    committed = ROOT / "generated" / NAME
    record = ledger.load(committed)
    key = json.loads((committed / "manifest.json").read_text())["certificate"]["key"]
    b = builds[NAME]
    assert not b.numbers_changed and set(b.numbers) == set(record)
    assert certificate_key(b, codegen.generate(b)) == key

    _shifted_lqr(monkeypatch, 0.4)
    near = build(cart, record)
    assert not near.numbers_changed
    near_files = codegen.generate(near).files
    assert near_files[f"{NAME}.c"] == (committed / f"{NAME}.c").read_bytes()
    assert certificate_key(near, codegen.generate(near)) == key
    assert not np.array_equal(near.lqr.F_eta, b.lqr.F_eta)  # the computation did move

    monkeypatch.undo()
    _shifted_lqr(monkeypatch, 3.0, node=1234)
    far = build(cart, record)
    assert len(far.numbers_changed) == 1, far.numbers_changed
    assert far.numbers_changed[0].startswith("reference.table[1234,2]: recorded ")
    assert far.numbers_changed[0].endswith("1 of 26406 values differ")
    assert codegen.generate(far).files[f"{NAME}.c"] != near_files[f"{NAME}.c"]
    assert certificate_key(far, codegen.generate(far)) != key


def test_a_searched_entry_is_kept_within_its_precision_and_a_given_one_by_the_digit_rule():
    """``plan.dq0``'s rule: the entries a search chose (rtol > 0) are kept within rtol of their
    magnitude, the entries the design gave by the one-unit rule; a repeated rounding of the
    same name in one build returns the first, within the same per-entry tolerance."""
    recorded = np.array([-0.05742209657, 0.0])
    moved = np.array([-0.057422108166, 0.0])  # 2e-7 relative: two code paths' searches
    with recording({"dq0": recorded}) as led:
        kept = rounded(moved, name="dq0", rtol=np.array([1e-6, 0.0]))
        again = rounded(moved, name="dq0", rtol=np.array([1e-6, 0.0]))
    assert np.array_equal(kept, recorded) and np.array_equal(again, recorded) and not led.changed
    with recording({"dq0": recorded}) as led:
        rounded(np.array([-0.05742209657, 2e-7]), name="dq0", rtol=np.array([1e-6, 0.0]))
    assert led.changed and led.changed[0].startswith("dq0[1]: recorded 0.0")  # an edit shows
    with recording({"dq0": recorded}) as led:
        rounded(moved, name="dq0")  # without the search's precision: recomputed
    assert led.changed[0].startswith("dq0[0]")


def test_a_grid_whose_peak_crosses_a_power_of_ten_is_still_kept():
    recorded = quantized(np.array([10.0000000001, np.pi]))
    with recording({"x": recorded}) as led:
        value = quantized(np.array([9.9999999996, np.pi + 1e-12]), name="x")
    assert np.array_equal(value, recorded) and not led.changed


def test_non_finite_numbers_are_refused_by_name():
    with recording() as led, pytest.raises(ValueError, match="ledger entry 'bad': non-finite"):
        rounded(np.array([1.0, np.nan]), name="bad")
    assert "bad" not in led.entries
    with pytest.raises(ValueError):
        ledger.Ledger(entries={"x": np.array([np.inf])}).dump()
