"""The controller's plan store (agent.controller.plan_bank): rows by id, growth, reuse and shape
checks."""

from __future__ import annotations

import numpy as np
import pytest

from agent.controller.plan_bank import PlanBank


def test_store_read_grow_forget_and_reuse() -> None:
    bank = PlanBank(4, capacity=2)
    plans = np.arange(20.0).reshape(5, 4)
    bank.set_many([10, 11, 12, 13, 14], plans)  # grows past the capacity of 2
    assert len(bank) == 5
    rows = bank.rows([14, 99, 10])
    assert rows[1] == -1
    np.testing.assert_array_equal(bank.take(rows[[0, 2]]), plans[[4, 0]])
    got = bank.get(12)
    assert got is not None
    np.testing.assert_array_equal(got, plans[2])
    assert not got.flags.writeable  # a read-only snapshot
    bank.set_many([12, 13], plans[:2] + 100.0)  # a later step does not change it
    np.testing.assert_array_equal(got, plans[2])
    np.testing.assert_array_equal(bank.get(12), plans[0] + 100.0)  # type: ignore[arg-type]
    bank.forget(12)
    bank.forget(12345)
    assert bank.get(12) is None and len(bank) == 4
    bank.set(20, [1.0, 2.0, 3.0, 4.0])  # takes the freed row
    assert bank.rows([20])[0] == 2
    np.testing.assert_array_equal(bank.get(11), plans[1])  # type: ignore[arg-type]


def test_plan_of_the_wrong_length_is_refused() -> None:
    with pytest.raises(ValueError, match=r"plan_s_m must have shape \(4,\)"):
        PlanBank(4).set(1, np.zeros(3))
