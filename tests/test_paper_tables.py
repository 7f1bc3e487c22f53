"""The UR5's parameters against the paper's Tables 1-4 (Boscariol, Caracciolo, Gasparetto,
Vidoni and Richiedei 2020, "Energy Optimization of Functionally Redundant Robots through Motion
Design"; the copy the project works from is ``shared/seed/boscariol2020-energy-functional-
redundancy-ur5.md`` beside the repository, docs/model.md).

The tables below are the paper's markdown rows, copied character for character; the tests parse
them and compare every number with ``jaxenergy.robot.ur5()`` exactly (the values are typed the
same way, so equality is exact in float64). Where the paper's copy is beside the checkout, a
test checks that each table here occurs in it verbatim. The link inertia tensors are not in the
paper (ur5's docstring: ros-industrial's cylinder approximations): they are checked for what
docs/model.md states, diagonal about each COM with the cylinder axis along DH y1, x2, x3, y4,
y5, z6.
"""

import math
import os
import re

import numpy as np
import pytest

from jaxenergy.robot import ur5
from paths import ROOT

# Table 1. Denavit-Hartenberg parameters of the UR5 robot.
TABLE_1 = """\
| Joint # | θ [rad] | a [m] | d [m] | α [rad] |
|---------|----------------|----------|----------|----------------|
| 1 | 0 | 0 | 0.089159 | $\\pi/2$ |
| 2 | 0 | -0.425 | 0 | 0 |
| 3 | 0 | -0.39225 | 0 | 0 |
| 4 | 0 | 0 | 0.10915 | $\\pi/2$ |
| 5 | 0 | 0 | 0.09465 | $-\\pi/2$ |
| 6 | 0 | 0 | 0.0823 | 0 |
"""

# Table 2. Mass properties of the UR5 robot.
TABLE_2 = """\
| Link # | Mass [kg] | Center of Mass Position [m] |
|--------|-----------|-----------------------------|
| 1 | 3.7 | [0, -0.02561, 0.00193] |
| 2 | 8.393 | [0.2125, 0, 0.11336] |
| 3 | 2.33 | [0.15, 0.0, 0.0265] |
| 4 | 1.219 | [0, -0.0018, 0.01634] |
| 5 | 1.219 | [0, 0.0018, 0.01634] |
| 6 | 0.1879 | [0, 0, -0.001159] |
"""

# Table 3. Estimated motor parameters.
TABLE_3 = """\
| Joint # | T_{cs} [Nm] | k_b [V/rad/s] | k_t [Nm/a] | R [Ω] | J_m [kg m ²] | T_C [Nm] | f_v [Nm s/rad] |
|---------|---------------|-----------------|--------------|------------------|----------------------------|----------------------|----------------------|
| 1 | 2.87 | 0.61 | 1.05 | 9.0 | 8.8×10^{-5} | 7.4×10^{-2} | 6.6×10^{-5} |
| 2 | 2.87 | 0.61 | 1.05 | 9.0 | 8.8×10^{-5} | 7.4×10^{-2} | 6.6×10^{-5} |
| 3 | 2.87 | 0.61 | 1.05 | 9.0 | 8.8×10^{-5} | 7.4×10^{-2} | 6.6×10^{-5} |
| 4 | 1.41 | 0.20 | 0.34 | 2.9 | 2.0×10^{-5} | 3.4×10^{-2} | 3.4×10^{-5} |
| 5 | 1.41 | 0.20 | 0.34 | 2.9 | 2.0×10^{-5} | 3.4×10^{-2} | 3.4×10^{-5} |
| 6 | 1.41 | 0.20 | 0.34 | 2.9 | 2.0×10^{-5} | 3.4×10^{-2} | 3.4×10^{-5} |
"""

# Table 4. Estimated reduction gears parameters: Coulomb friction torque, moment of inertia, average efficiency.
TABLE_4 = """\
| Joint # | T_C [Nm] | J_r [kg m ²] | η |
|---------|------------|----------------------------|--------|
| 1 | 0.069 | 1.07×10^{-4} | 0.75 |
| 2 | 0.069 | 1.07×10^{-4} | 0.75 |
| 3 | 0.069 | 1.07×10^{-4} | 0.75 |
| 4 | 0.029 | 0.19×10^{-4} | 0.75 |
| 5 | 0.029 | 0.19×10^{-4} | 0.75 |
| 6 | 0.029 | 0.19×10^{-4} | 0.75 |
"""

PAPER_COPIES = [os.path.join(ROOT, *up, "shared", "seed", "boscariol2020-energy-functional-redundancy-ur5.md")
                for up in ((), ("..",), ("..", ".."))]


def _rows(table: str) -> list:
    return [[c.strip() for c in line.strip("|").split("|")] for line in table.strip().splitlines()[2:]]


def _num(cell: str) -> float:
    """A table cell: ``0.089159``, ``1.07×10^{-4}``, ``$-\\pi/2$``."""
    cell = cell.strip("$ ")
    m = re.fullmatch(r"(-?)\\pi/(\d+)", cell)
    if m:
        return (-1 if m.group(1) else 1) * math.pi / int(m.group(2))
    m = re.fullmatch(r"([-0-9.]+)×10\^\{(-?\d+)\}", cell)
    if m:
        return float(f"{m.group(1)}e{m.group(2)}")
    return float(cell)


def test_table_1_dh_parameters():
    rows = _rows(TABLE_1)
    assert len(rows) == 6
    r = ur5()
    for field, col in (("dh_theta", 1), ("dh_a", 2), ("dh_d", 3), ("dh_alpha", 4)):
        assert np.asarray(getattr(r, field)).tolist() == [_num(row[col]) for row in rows], field


def test_table_2_masses_and_centres_of_mass():
    rows = _rows(TABLE_2)
    assert [row[0] for row in rows] == ["1", "2", "3", "4", "5", "6"]
    r = ur5()
    assert np.asarray(r.mass).tolist() == [_num(row[1]) for row in rows]
    com = [[_num(x) for x in row[2].strip("[]").split(",")] for row in rows]
    assert np.asarray(r.com).tolist() == com
    # the point-mass variant keeps Table 2 and drops only the inertia tensors
    p = ur5(point_masses=True)
    assert np.asarray(p.mass).tolist() == np.asarray(r.mass).tolist()
    assert np.asarray(p.com).tolist() == com and not np.asarray(p.inertia).any()


def test_link_inertias_are_the_documented_cylinders():
    """Not in Table 2: diagonal about the COM, the axial value on DH axis y1, x2, x3, y4, y5, z6,
    positive definite."""
    inertia = np.asarray(ur5().inertia)
    for i, axis in enumerate((1, 0, 0, 1, 1, 2)):
        d = np.diag(inertia[i])
        assert np.array_equal(inertia[i], np.diag(d)), i
        radial = [d[k] for k in range(3) if k != axis]
        assert radial[0] == radial[1] and d[axis] != radial[0] and np.all(d > 0), (i, d)


def test_table_3_motors_and_table_4_reducers():
    r = ur5()
    rows3, rows4 = _rows(TABLE_3), _rows(TABLE_4)
    assert len(rows3) == len(rows4) == 6
    for field, col in (("tau_cont", 1), ("motor_kb", 2), ("motor_kt", 3), ("motor_R", 4), ("motor_Jm", 5),
                       ("motor_Tc", 6), ("motor_fv", 7)):
        assert np.asarray(getattr(r, field)).tolist() == [_num(row[col]) for row in rows3], field
    for field, col in (("reducer_Tc", 1), ("reducer_Jr", 2), ("reducer_eta", 3)):
        assert np.asarray(getattr(r, field)).tolist() == [_num(row[col]) for row in rows4], field
    assert np.asarray(r.gear_ratio).tolist() == [100.0] * 6  # HFUS-2SH 100:1, Section 3


def test_tables_are_the_papers_verbatim():
    """Each table above occurs in the paper's copy, where the checkout has it beside it (the
    numbers are asserted above either way)."""
    copies = [p for p in PAPER_COPIES if os.path.exists(p)]
    if not copies:
        pytest.skip("the paper's copy (shared/seed/) is not beside this checkout")
    text = open(copies[0], encoding="utf-8").read()
    for name, table in (("1", TABLE_1), ("2", TABLE_2), ("3", TABLE_3), ("4", TABLE_4)):
        assert table.strip() in text, f"Table {name}"
