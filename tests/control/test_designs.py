"""The name -> designer registry and the design cache's key."""

from pathlib import Path

import numpy as np
import pytest

from millsim.control import base, cache
from millsim.errors import SynthesisError
from millsim.physics.linearize import looper_model
from millsim.physics.trim import isolated_looper, trim_mill


@pytest.fixture(scope="module")
def looper4_model(paper_params):
    segment = isolated_looper(paper_params, 4)
    op = trim_mill(segment)
    return looper_model(segment, op.x, op.u)


@pytest.mark.parametrize("name", base.DESIGNERS)
def test_every_registered_name_designs_a_controller_of_that_name(name, looper4_model):
    controller = base.design_controller(name, looper4_model)
    assert controller.name == name and controller.K.shape == (2, 7)
    assert controller.sliding == (name in base.SLIDING_CONTROLLERS)
    live = [i for i in range(7) if not (name == "pid-angle-only" and i == 3)]  # p: a pure integrator it ignores
    closed = (looper4_model.A + looper4_model.B @ controller.K)[np.ix_(live, live)]
    assert np.linalg.eigvals(closed).real.max() < 0.0


def test_a_sliding_design_is_its_nominal_design_plus_the_sliding_term(looper4_model):
    nominal, sliding = (base.design_controller(n, looper4_model) for n in ("hinf", "ismc-hinf"))
    assert np.array_equal(nominal.K, sliding.K) and (nominal.sliding, sliding.sliding) == (False, True)
    assert (sliding.rho, sliding.epsilon) == (base.ControllerOptions().rho, base.ControllerOptions().epsilon)


def test_the_registry_is_read_only_and_names_its_entries_in_errors():
    with pytest.raises(TypeError):
        base.DESIGNERS["mine"] = base.DESIGNERS["hinf"]  # type: ignore[index]
    with pytest.raises(SynthesisError) as excinfo:
        base.check_controller_name("h-inf")
    assert str(excinfo.value) == f"controller: unknown name 'h-inf'; expected one of {', '.join(base.CONTROLLERS)}"


def test_a_plant_wide_name_is_a_controller_but_has_no_design_of_one_looper(looper4_model):
    assert set(base.PLANT_WIDE) <= set(base.CONTROLLERS) and not set(base.PLANT_WIDE) & set(base.DESIGNERS)
    assert base.check_controller_name("plant-h2hinf") == "plant-h2hinf"
    with pytest.raises(SynthesisError, match="'plant-hinf' is a plant-wide design"):
        base.design_controller("plant-hinf", looper4_model)


def test_the_cache_key_covers_every_control_module_and_the_solver_versions(monkeypatch, looper4_model):
    modules = sorted(p.name for p in Path(cache.__file__).parent.glob("*.py"))
    assert {"base.py", "hinf.py", "norms.py", "pid.py", "plantwide.py", "coupled.py", "structure.py"} <= set(modules)
    key = cache.content_key("hinf", (looper4_model.A,))
    version = cache._version
    monkeypatch.setattr(cache, "_version", lambda package: "another" if package == "cvxpy" else version(package))
    monkeypatch.setattr(cache, "_CODE_HASH", cache._design_code_hash())
    assert cache.content_key("hinf", (looper4_model.A,)) != key


def test_a_design_is_the_same_object_from_memory_and_an_equal_one_from_disk(looper4_model):
    first = base.design_controller("hinf", looper4_model)
    assert base.design_controller("hinf", looper4_model) is first
    cache._MEMORY.clear()
    again = base.design_controller("hinf", looper4_model)
    assert again is not first and np.array_equal(again.K, first.K) and again.gamma == first.gamma


def test_a_cached_document_this_code_cannot_read_is_designed_again(monkeypatch, looper4_model):
    first = base.design_controller("hinf", looper4_model)
    cache._MEMORY.clear()
    monkeypatch.setattr(cache, "_load_disk", lambda kind, key: {"name": "hinf"})  # an older layout
    again = base.design_controller("hinf", looper4_model)
    assert again is not first and np.allclose(again.K, first.K)
