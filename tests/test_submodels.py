"""The plant is assembled from submodels (pneuforce.model.submodels): each option adds exactly its own states, and
the assembly is small. The physics of each submodel is held by the physics tests (closed forms, balances)."""

import ast
import inspect

import pytest

from pneuforce.model import plant as plant_module
from pneuforce.model import submodels
from pneuforce.model.plant import PlantOptions, build_plant

BASE = ["Cv", "Cv_dot", "P1", "P2", "F_m", "F_m_dot"]


@pytest.mark.parametrize("options, added", [
    ({"loop": "open"}, []),
    ({"loop": "closed", "pade_order": 2}, ["q", "d1", "d2"]),
    ({"loop": "open", "chamber": "thermal"}, ["T1", "T2"]),
    ({"loop": "open", "chamber": "charge-discharge"}, []),
    ({"loop": "open", "line_segments": 2}, ["P1_l1", "P1_l2", "G1_l1", "G1_l2", "P2_l1", "P2_l2", "G2_l1", "G2_l2"]),
    ({"loop": "open", "regulated": True, "reservoir": True, "supply_segments": 1},
     ["P_sup", "P_res", "Ps_l1", "Gs_l1"]),
    ({"loop": "open", "compliant": True}, ["x_p", "v_p"]),
])
def test_each_option_adds_its_own_states(options, added):
    pl = build_plant(PlantOptions(**options))
    assert list(pl.state_names) == BASE + added
    assert pl.alg_names == (() if options.get("compliant") else ("F_e",))


def test_the_assembly_and_every_submodel_are_short():
    """The point of the split (issue 25): the assembly and each submodel fit on a screen (<= 80 lines)."""
    for fn in (*submodels.SUBMODELS, submodels.declare_states, submodels.outputs, plant_module.Plant._build):
        lines = inspect.getsource(fn).count("\n")
        assert lines <= 80, (fn.__name__, lines)
    # the plant module builds no physics of its own: no flow law or chamber equation is called there
    tree = ast.parse(inspect.getsource(plant_module))
    called = {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert not called & {"iso6358_mass_flow", "secant_charge_flow", "line_rates", "pi_law", "regulator_flows"}
