"""The public API: every name in ``fuzzytune.__all__`` resolves, lazily and to the right thing."""

from __future__ import annotations

import subprocess
import sys

import pytest

import fuzzytune


@pytest.mark.parametrize("name", [n for n in fuzzytune.__all__ if n != "__version__"])
def test_every_public_name_resolves(name):
    """Each exported name imports and is a callable, a class or a module."""
    obj = getattr(fuzzytune, name)
    assert callable(obj) or isinstance(obj, type(fuzzytune)), name


def test_unknown_name_is_an_attribute_error():
    """A typo gives the usual AttributeError, naming the attribute."""
    with pytest.raises(AttributeError, match="no attribute 'sweeep'"):
        fuzzytune.sweeep  # noqa: B018


def test_import_is_lazy():
    """``import fuzzytune`` pulls in neither scikit-fuzzy, matplotlib, dask nor canopen."""
    code = (
        "import sys, fuzzytune; "
        "heavy = [m for m in ('skfuzzy', 'matplotlib', 'dask', 'canopen', 'scipy') "
        "if m in sys.modules]; print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_the_workflow_names_are_public():
    """The names the README and the style guide promise are exported."""
    assert {"load_rulebase", "RuleBase", "evaluate", "sweep", "tune", "freeze", "errors"} <= set(
        fuzzytune.__all__
    )


def test_the_old_spec_path_still_imports_with_a_deprecation_warning():
    """``fuzzytune.spec`` was renamed ``fuzzytune.rulebase``; the old path works for a release."""
    import subprocess
    import sys

    code = (
        "import warnings; warnings.simplefilter('error', DeprecationWarning)\n"
        "try:\n"
        "    import fuzzytune.spec.model\n"
        "except DeprecationWarning as w:\n"
        "    print('warned:', w)\n"
        "warnings.simplefilter('ignore')\n"
        "import fuzzytune.spec.model as old, fuzzytune.rulebase.model as new\n"
        "from fuzzytune.spec.validate import check\n"
        "import fuzzytune.rulebase.validate as v\n"
        "print(old is new, check is v.check)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "warned: fuzzytune.spec is deprecated" in out.stdout
    assert out.stdout.strip().endswith("True True")
